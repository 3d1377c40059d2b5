"""A reference planner for the point mass: the shortest path of a fixed number of steps that keeps the bound.

It answers "how short can a plan that keeps Delta be?", the yardstick for the learned planner and IRA. The
decision variables are the states ``x_1 .. x_T`` after the (fixed) start; [`scipy.optimize.minimize`][]
(SLSQP) minimises the path length ``sum |x_t+1 - x_t|`` subject to

- the point mass's step box: ``|x_t+1 - x_t|_inf <= v_max`` (one step of 1 s at speed at most ``v_max``);
- the exact paper-way state risk: ``1 - prod_t (1 - r_b(x_t)) <= Delta`` ([`mjrisk.risk.ExactRisk`][]);
- every segment collision-free for the disc ([`mjrisk.risk.swept.segment_wall_distance`][] ``>= radius``), so
  that the path is one a vehicle can drive, not only states that are clear;
- the last state inside the goal region (just inside its circle, so the fair distance ends there).

SLSQP is local: the planner starts from given warm starts (a learned plan's states, IRA's waypoints), for each
also with one step fewer and one more, and keeps the shortest result that an independent check accepts (risk,
segments, steps and goal recomputed from the returned states). The result is therefore an upper bound on the
best distance reachable with this risk measure, and the learned planner's target.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np
from scipy.optimize import minimize

from mjrisk.plan.paths import distance_to_goal, goal_entry
from mjrisk.risk.state import ExactRisk, execution_risk
from mjrisk.risk.swept import segment_wall_distance, segments_touch_walls
from mjrisk.sim.maze import Maze, get_maze

GOAL_MARGIN = 1e-4  # the last state ends this fraction of the goal radius inside the circle
# The optimiser meets its constraints only to a tolerance; it aims this far inside them, and the check that
# accepts a result uses the exact constraints (risk <= Delta, clearance > radius).
RISK_MARGIN, CLEARANCE_MARGIN = 1e-6, 1e-6


@dataclasses.dataclass(frozen=True)
class ReferencePlan:
    """The reference planner's answer; ``positions`` is ``None`` where no warm start led to a checked plan."""

    positions: np.ndarray | None  # (T + 1, 2) from the start
    delta: float
    risk: float  # the exact state risk of the returned states
    distance: float  # to where the path crosses the goal circle (mjrisk.plan.paths)
    steps: int
    wall_time_s: float
    tried: int  # SLSQP solves

    @property
    def success(self) -> bool:
        return self.positions is not None


def _resample(path: np.ndarray, steps: int) -> np.ndarray:
    """``steps + 1`` points spaced evenly in arc length along the polyline ``path`` (start and end kept)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], steps + 1)
    return np.column_stack([np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])])


def plan_reference(maze: Maze | str, delta: float, warm_starts: Sequence[np.ndarray], *,
                   goal: Sequence[float] | None = None, goal_radius: float = 1.2, sigma: float = 0.5,
                   radius: float = 0.1, v_max: float = 1.0, max_iter: int = 300) -> ReferencePlan:
    """The shortest checked path from the warm starts' common first point (see the module docstring).

    ``warm_starts``: paths ``(n_k + 1, 2)`` from the start, e.g. learned plans or IRA waypoints; each is
    resampled to ``n_k - 1``, ``n_k`` and ``n_k + 1`` steps and optimised.
    """
    maze = get_maze(maze) if isinstance(maze, str) else maze
    if not 0.0 < delta < 1.0:
        raise ValueError(f"delta must be in (0, 1), got {delta!r}")
    if not warm_starts:
        raise ValueError("plan_reference needs at least one warm start")
    goal = np.asarray(maze.goal if goal is None else goal, dtype=np.float64)
    exact = ExactRisk(maze, radius=radius, sigma=sigma)
    h, w = maze.shape
    start = np.asarray(warm_starts[0][0], dtype=np.float64)
    t0 = time.perf_counter()
    best: tuple[float, np.ndarray, float] | None = None
    tried = 0
    for warm in warm_starts:
        warm = np.asarray(warm, dtype=np.float64)
        if not np.allclose(warm[0], start):
            raise ValueError("every warm start must begin at the same start")
        n = len(warm) - 1
        for steps in sorted({max(1, n - 1), n, n + 1}):
            tried += 1
            found = _solve(maze, exact, _resample(warm, steps), delta, goal, goal_radius, radius, v_max, h, w,
                           max_iter)
            if found is not None and (best is None or found[0] < best[0]):
                best = found
    elapsed = time.perf_counter() - t0
    if best is None:
        return ReferencePlan(None, delta, float("nan"), float("nan"), 0, elapsed, tried)
    distance, positions, risk = best
    return ReferencePlan(positions, delta, risk, distance, len(positions) - 1, elapsed, tried)


def _solve(maze, exact, init, delta, goal, goal_radius, radius, v_max, h, w, max_iter):
    start, steps = init[0], len(init) - 1
    inner = goal_radius * (1.0 - GOAL_MARGIN)

    def unpack(z):
        return np.vstack([start, z.reshape(steps, 2)])

    def length(z):
        d = np.diff(unpack(z), axis=0)
        return float(np.sum(np.sqrt(np.sum(d * d, axis=1) + 1e-12)))

    def risk_slack(z):
        return delta * (1.0 - RISK_MARGIN) - execution_risk(exact(z.reshape(steps, 2)))

    def segment_slack(z):
        p = unpack(z)
        return _signed_clearance(maze, p[:-1], p[1:]) - radius - CLEARANCE_MARGIN

    def goal_slack(z):
        return inner - float(np.hypot(*(z[-2:] - goal)))

    # |x_t+1 - x_t| <= v_max per axis, linear: D z + c within [-v_max, v_max].
    diff = np.zeros((2 * steps, 2 * steps))
    for t in range(steps):
        for k in range(2):
            diff[2 * t + k, 2 * t + k] = 1.0
            if t > 0:
                diff[2 * t + k, 2 * (t - 1) + k] = -1.0
    offset = np.zeros(2 * steps)
    offset[:2] = -start
    constraints = [
        {"type": "ineq", "fun": risk_slack},
        {"type": "ineq", "fun": segment_slack},
        {"type": "ineq", "fun": goal_slack},
        {"type": "ineq", "fun": lambda z: v_max - (diff @ z + offset), "jac": lambda z: -diff},
        {"type": "ineq", "fun": lambda z: v_max + (diff @ z + offset), "jac": lambda z: diff},
    ]
    m = radius + CLEARANCE_MARGIN
    bounds = [(m, h - m), (m, w - m)] * steps
    res = minimize(length, init[1:].ravel(), method="SLSQP", bounds=bounds, constraints=constraints,
                   options={"maxiter": max_iter, "ftol": 1e-9})
    return _checked(maze, exact, unpack(res.x), delta, goal, goal_radius, radius, v_max)


def _signed_clearance(maze: Maze, p: np.ndarray, q: np.ndarray, samples: int = 9) -> np.ndarray:
    """The segments' distance to the walls, negative where a segment enters a wall: minus the deepest of
    ``samples`` points along it, so that the optimiser sees which way is out."""
    dist = segment_wall_distance(maze, p, q)
    crossing = dist <= 0.0
    if crossing.any():
        t = np.linspace(0.0, 1.0, samples)
        pts = p[crossing, None, :] + t[None, :, None] * (q - p)[crossing, None, :]  # (C, samples, 2)
        depth = np.zeros(pts.shape[:2])
        for b in maze.wall_boxes():
            inside = np.minimum(np.minimum(pts[..., 0] - b.x0, b.x1 - pts[..., 0]),
                                np.minimum(pts[..., 1] - b.y0, b.y1 - pts[..., 1]))  # > 0 inside the box
            depth = np.maximum(depth, inside)
        dist = dist.copy()
        dist[crossing] = -np.maximum(depth.max(axis=1), 1e-9)
    return dist


def _checked(maze, exact, path, delta, goal, goal_radius, radius, v_max):
    """``(distance, path, risk)`` where the path passes every constraint recomputed from scratch, else ``None``."""
    entry = goal_entry(path, goal, goal_radius)
    if entry is None:
        return None
    path = path[: entry[0] + 1]
    risk = execution_risk(exact(path[1:]))
    steps_ok = np.all(np.abs(np.diff(path, axis=0)) <= v_max + 1e-9)
    clear = not segments_touch_walls(maze, path[:-1], path[1:], radius).any()
    if risk > delta or not steps_ok or not clear:
        return None
    return distance_to_goal(path, goal, goal_radius), path, risk
