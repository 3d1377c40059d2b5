"""Path measures that every planner shares: the distance travelled to the goal region.

A plan reaches the goal when its path enters the goal disc; the distance counts the path up to the point where
it crosses the disc's boundary (interpolated on the segment that enters), not to the first state inside. A
planner whose last step lands just inside the disc and one whose path ends exactly on its edge (IRA) are then
measured alike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def goal_entry(positions: np.ndarray, goal: Sequence[float], goal_radius: float) -> tuple[int, np.ndarray] | None:
    """``(index of the first state inside the goal region, the point where the path enters it)``, or ``None``
    where the path never enters. A path that starts inside enters at its start."""
    p = np.asarray(positions, dtype=np.float64)
    g = np.asarray(goal, dtype=np.float64)
    inside = np.hypot(p[:, 0] - g[0], p[:, 1] - g[1]) < goal_radius
    if not inside.any():
        return None
    end = int(np.argmax(inside))
    if end == 0:
        return 0, p[0].copy()
    a, d = p[end - 1] - g, p[end] - p[end - 1]
    # |a + t d| = R on the entering segment: the smaller root, in [0, 1] since a is outside and a + d inside.
    qa, qb, qc = float(d @ d), 2.0 * float(a @ d), float(a @ a) - goal_radius**2
    t = (-qb - math.sqrt(max(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * qa) if qa > 0.0 else 0.0
    return end, p[end - 1] + min(max(t, 0.0), 1.0) * d


def distance_to_goal(positions: np.ndarray, goal: Sequence[float], goal_radius: float) -> float:
    """The length of the path until it enters the goal region (see the module docstring); the whole path's
    length where it never does."""
    p = np.asarray(positions, dtype=np.float64)
    entry = goal_entry(p, goal, goal_radius)
    if entry is not None:
        end, point = entry
        p = np.concatenate([p[:end], point[None]]) if end > 0 else p[:1]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
