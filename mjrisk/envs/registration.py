"""Gymnasium ids, registered on ``import mjrisk``."""

from __future__ import annotations

import gymnasium as gym

from mjrisk.sim.maze import MAPS

MAX_EPISODE_STEPS = 100
VEHICLE_IDS = {"Point": "point", "Dubins": "dubins"}


def env_ids() -> list[str]:
    """Every registered id: each shipped maze with each vehicle, the custom-maze ids, the random-maze ids."""
    ids = [f"mjrisk/{name}-{v}-v0" for name in MAPS for v in VEHICLE_IDS]
    return ids + [f"mjrisk/Maze-{v}-v0" for v in VEHICLE_IDS] + [f"mjrisk/RandomMaze-{v}-v0" for v in VEHICLE_IDS]


def draws_maps(env_id: str) -> bool:
    """Whether ``env_id`` draws a new map every episode (``mjrisk/RandomMaze-*-v0``): a policy trained there is
    map-conditioned and plans on any map."""
    return "/RandomMaze-" in env_id


def env_kwargs(env_id: str, *, maze_map: str = "", start=(), goal=(), maze_size=(), maze_families=()) -> dict:
    """The keywords beside ``env_id`` that make a run's or a policy's environment: the map of a ``Maze-*`` id, its
    start and goal where the map has no ``S`` / ``G``; the sizes and families a ``RandomMaze-*`` id draws maps
    from, or the one map it keeps (``maze_map``, perceived as a drawn map is). Checked here, once for every
    reader (a config, a policy file): a ``ValueError`` names the key at fault. Shipped mazes take none of them.
    Empty values are absent keys."""
    if not isinstance(maze_map, str):
        raise ValueError(f"maze_map must be a str of ASCII rows, got {type(maze_map).__name__}")
    points = {}
    for key, value in (("start", start), ("goal", goal)):
        value = tuple(value) if isinstance(value, (list, tuple)) else value
        if value == ():
            continue
        if not (isinstance(value, tuple) and len(value) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise ValueError(f"{key} must be a pair [x, y] of numbers (or absent), got {value!r}")
        points[key] = (float(value[0]), float(value[1]))
    drawn = {k: v for k, v in (("maze_size", maze_size), ("maze_families", maze_families)) if len(v)}
    if draws_maps(env_id):
        from mjrisk.envs.random_maze import check_families, check_size

        if maze_map.strip():  # one map, perceived as a drawn one is: trained there, it still plans anywhere
            if drawn:
                raise ValueError(f"{', '.join(drawn)} and maze_map: {env_id} draws maps of those sizes and families, "
                                 "or keeps the one map given; not both")
            from mjrisk.sim.maze import Maze

            Maze.from_ascii(maze_map, **points)
            return {"maze_map": maze_map, **points}
        if points:
            raise ValueError(f"{', '.join(points)} applies to {env_id} only with maze_map (one map of your own): "
                             "on the maps it draws, every episode draws its start and goal")
        out = {}
        if "maze_size" in drawn:
            out["maze_size"] = list(check_size(list(drawn["maze_size"])[0] if len(drawn["maze_size"]) == 1
                                               else tuple(drawn["maze_size"])))
        if "maze_families" in drawn:
            out["maze_families"] = list(check_families(tuple(drawn["maze_families"])))
        return out
    if drawn:
        raise ValueError(f"{', '.join(drawn)} applies to mjrisk/RandomMaze-*-v0 (maps drawn per episode), not {env_id}")
    if "/Maze-" not in env_id:
        given = [k for k, v in (("maze_map", maze_map), *points.items()) if v]
        if given:
            raise ValueError(f"{', '.join(given)} applies to mjrisk/Maze-*-v0 (a map of your own); {env_id} is a "
                             "shipped maze with its own map, start and goal")
        return {}
    if not maze_map.strip():
        raise ValueError(f"maze_map: {env_id} needs a map (maze_map, the ASCII text, or maze_file, a file of it)")
    from mjrisk.sim.maze import Maze

    Maze.from_ascii(maze_map, **points)  # a MazeError (a ValueError) names the row, column or point at fault
    return {"maze_map": maze_map, **points}


def register_envs() -> None:
    """Register every id. gymnasium's passive env checker is off for them: the full checker
    (``gymnasium.utils.env_checker.check_env``) passes on every id in the tests, and the passive one of gymnasium
    1.4.0 breaks an env whose first ``reset`` raised (a start inside a wall, say): it marks the reset checked
    before it runs, keeps no data, and every later first ``step`` raises ``TypeError: cannot unpack non-iterable
    NoneType object``, even after a good reset."""
    for v, vehicle in VEHICLE_IDS.items():
        for name in MAPS:
            env_id = f"mjrisk/{name}-{v}-v0"
            if env_id not in gym.registry:
                gym.register(id=env_id, entry_point="mjrisk.envs.env:MazeEnv", max_episode_steps=MAX_EPISODE_STEPS,
                             kwargs={"maze": name, "vehicle": vehicle}, disable_env_checker=True)
        for env_id, entry in ((f"mjrisk/Maze-{v}-v0", "mjrisk.envs.env:CustomMazeEnv"),
                              (f"mjrisk/RandomMaze-{v}-v0", "mjrisk.envs.random_maze:RandomMazeEnv")):
            if env_id not in gym.registry:
                gym.register(id=env_id, entry_point=entry, max_episode_steps=MAX_EPISODE_STEPS,
                             kwargs={"vehicle": vehicle}, disable_env_checker=True)
