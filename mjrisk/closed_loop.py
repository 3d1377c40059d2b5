"""Closed loop: the policy (or any controller) executed under noise, all rollouts at once.

The paper-way risk scores the states of a planned path; a robot executes the plan with noise and sweeps the
space between states. :func:`closed_loop_risk` measures that: the fraction of noisy executions whose swept disc
touches a wall (:func:`mjrisk.swept.segments_touch_walls`), or, with ``swept=False``, that reach a state in
collision (what the paper-way risk measures). :func:`policy_controller` puts a trained planner in the loop.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjrisk.maze import Maze
from mjrisk.risk import ExactRisk
from mjrisk.swept import segments_touch_walls
from mjrisk.vehicles import DubinsCar, PointMass
from mjrisk.wrappers import remaining_budget


def closed_loop_risk(maze: Maze, controller, *, start: Sequence[float], goal: Sequence[float], goal_radius: float,
                     sigma: float, vehicle: str = "point", radius: float = 0.1, rollouts: int = 500,
                     max_steps: int = 100, swept: bool = True,
                     rng: np.random.Generator | None = None) -> dict[str, float]:
    """The fraction of ``rollouts`` noisy executions that touch a wall, with its standard error.

    All rollouts advance together. Each step the ``controller(indices (L,), positions (L, 2), headings (L,),
    speeds (L,), step) -> actions (L, A)`` acts on the ``L`` live rollouts; the vehicle moves by its kinematics
    plus a Gaussian displacement of std ``sigma`` per axis and step (as an environment's ``process_noise_std``;
    the evaluators pass the risk model's sigma, so the noise executed is the noise the risk bounds). A rollout
    ends at its first wall touch (exact swept-disc test), on reaching the goal region, or after ``max_steps``.
    ``swept=False`` tests the reached states only, which is what the paper-way risk measures; touches between
    states make the swept figure the larger one.
    """
    if vehicle not in ("point", "dubins"):
        raise ValueError(f"vehicle must be 'point' or 'dubins', got {vehicle!r}")
    rng = np.random.default_rng() if rng is None else rng
    pos = np.tile(np.asarray(start, dtype=np.float64), (rollouts, 1))
    car = DubinsCar
    theta, speed = np.full(rollouts, car.initial_theta), np.full(rollouts, car.initial_speed)
    live = np.ones(rollouts, dtype=bool)
    touched = np.zeros(rollouts, dtype=bool)
    reached = np.zeros(rollouts, dtype=bool)
    g = np.asarray(goal, dtype=np.float64)
    for step in range(max_steps):
        idx = np.nonzero(live)[0]
        if len(idx) == 0:
            break
        a = np.asarray(controller(idx, pos[idx], theta[idx], speed[idx], step), dtype=np.float64)
        if vehicle == "point":
            v = np.clip(a, PointMass.action_low, PointMass.action_high)
        else:
            a = np.clip(a, car.action_low, car.action_high)
            th = theta[idx] + a[:, 0]
            theta[idx] = np.arctan2(np.sin(th), np.cos(th))
            speed[idx] = np.clip(speed[idx] + a[:, 1], 0.0, car.max_speed)
            v = speed[idx, None] * np.stack([np.cos(theta[idx]), np.sin(theta[idx])], axis=1)
        new = pos[idx] + v + rng.normal(0.0, sigma, size=(len(idx), 2))
        hit = (segments_touch_walls(maze, pos[idx], new, radius) if swept
               else maze.disc_collides(new, radius))
        pos[idx] = new
        touched[idx[hit]] = True
        done = ~hit & (np.hypot(new[:, 0] - g[0], new[:, 1] - g[1]) < goal_radius)
        reached[idx[done]] = True
        live[idx[hit | done]] = False
    p = float(touched.mean())
    return {"risk_closed_loop": p, "risk_closed_loop_se": float(np.sqrt(p * (1 - p) / rollouts)),
            "touches": float(touched.sum()),
            "closed_loop_success": float(reached.mean()), "rollouts": float(rollouts)}


def policy_controller(planner, delta: float, *, goal: Sequence[float], vehicle: str, rollouts: int,
                      exact: ExactRisk | None = None):
    """A :func:`closed_loop_risk` controller that runs ``planner`` (a :class:`mjrisk.Planner`) conditioned on
    ``delta`` for ``rollouts`` rollouts. A policy trained with ``budget = "remaining"`` sees each rollout's
    remaining budget, updated with the exact immediate risk ``exact`` of each state reached."""
    remaining = np.full(rollouts, float(delta))
    g = np.asarray(goal, dtype=np.float64)
    follows_budget = planner.meta.get("budget") == "remaining"
    if follows_budget and exact is None:
        raise ValueError("a remaining-budget policy needs the exact risk estimator")

    def controller(idx, pos, theta, speed, step):
        if follows_budget and step > 0:
            remaining[idx] = remaining_budget(remaining[idx], exact(pos))
        parts = [pos] if vehicle == "point" else [pos, np.cos(theta)[:, None], np.sin(theta)[:, None],
                                                  speed[:, None]]
        obs = np.concatenate(parts + [np.tile(g, (len(pos), 1))], axis=1)
        return planner.act(obs, remaining[idx])
    return controller


def waypoint_tracker(waypoints: np.ndarray):
    """A :func:`closed_loop_risk` controller for the point mass that steers to the next waypoint each step
    (``waypoints`` ``(T + 1, 2)`` from the start), at most the action box: how a planned path (IRA's, the
    reference planner's) is executed in closed loop."""
    wp = np.asarray(waypoints, dtype=np.float64)

    def tracker(idx, pos, theta, speed, step):
        return np.clip(wp[min(step + 1, len(wp) - 1)] - pos, -1.0, 1.0)
    return tracker
