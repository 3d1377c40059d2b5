"""Scoring plans with one scorer: the paper's execution risk along a path, and risk calibration over bounds.

Every planner's path is scored by :func:`score_path`, which uses :func:`mjrisk.risk.immediate_risk` on the
path's states, so a learned policy and any other planner are compared by the same code.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjrisk.maze import Maze
from mjrisk.risk import execution_risk, immediate_risk


def score_path(maze: Maze | str, positions: np.ndarray, *, goal: Sequence[float], goal_radius: float,
               sigma: float = 0.5, radius: float = 0.1, method: str = "exact", samples: int = 500,
               rng: np.random.Generator | None = None) -> dict[str, float]:
    """Distance until the goal region is first entered, success, and the path's execution risk.

    ``positions`` ``(T + 1, 2)`` starts at the start state, which is given rather than planned and is not
    counted in the risk; the path is cut where it first enters the goal region.
    """
    p = np.asarray(positions, dtype=np.float64)
    inside = np.hypot(p[:, 0] - goal[0], p[:, 1] - goal[1]) < goal_radius
    end = int(np.argmax(inside)) if inside.any() else len(p) - 1
    path = p[: end + 1]
    risks = immediate_risk(maze, path[1:], method=method, sigma=sigma, radius=radius, samples=samples, rng=rng) \
        if len(path) > 1 else np.zeros(0)
    return {"distance": float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))),
            "success": float(inside.any()), "steps": float(end), "risk": execution_risk(risks)}


def calibration(planner, deltas: Sequence[float]) -> list[dict[str, float]]:
    """For each bound: plan from the scene's fixed start and score the path (exact risk)."""
    import gymnasium as gym

    env = gym.make(planner.env_id).unwrapped
    rows = []
    for d in deltas:
        plan = planner.plan(delta=float(d))
        row = score_path(env.maze, plan.positions, goal=env.goal, goal_radius=env.goal_radius,
                         sigma=planner.meta["risk_noise_std"], radius=env.scene.radius)
        rows.append({"delta": float(d), **row, "plan_time_s": plan.wall_time_s})
    return rows
