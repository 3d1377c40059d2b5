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


def distances_to_goal(paths: np.ndarray, steps: np.ndarray, goal: Sequence[float], goal_radius: float) -> np.ndarray:
    """[`distance_to_goal`][] of many paths at once: ``paths`` ``(R, T + 1, 2)``, of which path ``r`` is its
    first ``steps[r] + 1`` states; ``(R,)``."""
    p = np.asarray(paths, dtype=np.float64)
    steps = np.asarray(steps, dtype=np.int64)
    g = np.asarray(goal, dtype=np.float64)
    n = np.arange(p.shape[1])[None]
    valid = n <= steps[:, None]
    inside = (np.hypot(p[..., 0] - g[0], p[..., 1] - g[1]) < goal_radius) & valid
    enters = inside.any(axis=1)
    end = np.where(enters, np.argmax(inside, axis=1), steps + 1)  # the first state not counted whole
    seg = np.linalg.norm(np.diff(p, axis=1), axis=2)  # (R, T)
    before = np.where(n[:, 1:] < end[:, None], seg, 0.0).sum(axis=1)  # whole segments before the entering one
    rows = np.nonzero(enters & (end > 0))[0]
    if len(rows):
        e = end[rows]
        a, d = p[rows, e - 1] - g, p[rows, e] - p[rows, e - 1]
        qa, qb = np.einsum("ij,ij->i", d, d), 2.0 * np.einsum("ij,ij->i", a, d)
        qc = np.einsum("ij,ij->i", a, a) - goal_radius**2
        root = np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))
        t = np.where(qa > 0.0, (-qb - root) / (2.0 * np.where(qa > 0.0, qa, 1.0)), 0.0)
        before[rows] += np.clip(t, 0.0, 1.0) * np.sqrt(qa)
    before[np.nonzero(enters & (end == 0))[0]] = 0.0
    return before
