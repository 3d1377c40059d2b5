"""Gymnasium ids, registered on ``import mjrisk``."""

from __future__ import annotations

import gymnasium as gym

from mjrisk.maze import MAPS

MAX_EPISODE_STEPS = 100
VEHICLE_IDS = {"Point": "point", "Dubins": "dubins"}


def env_ids() -> list[str]:
    """Every registered id: each shipped maze with each vehicle, then the custom-maze ids."""
    ids = [f"mjrisk/{name}-{v}-v0" for name in MAPS for v in VEHICLE_IDS]
    return ids + [f"mjrisk/Maze-{v}-v0" for v in VEHICLE_IDS]


def register_envs() -> None:
    for v, vehicle in VEHICLE_IDS.items():
        for name in MAPS:
            env_id = f"mjrisk/{name}-{v}-v0"
            if env_id not in gym.registry:
                gym.register(id=env_id, entry_point="mjrisk.env:MazeEnv", max_episode_steps=MAX_EPISODE_STEPS,
                             kwargs={"maze": name, "vehicle": vehicle})
        env_id = f"mjrisk/Maze-{v}-v0"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="mjrisk.env:CustomMazeEnv", max_episode_steps=MAX_EPISODE_STEPS,
                         kwargs={"vehicle": vehicle})
