"""Scoring plans with one scorer: the paper's execution risk along a path, and risk calibration over bounds.

Every planner's path is scored by :func:`score_path`, which uses :func:`mjrisk.risk.immediate_risk` on the
path's states, so a learned policy and any other planner are compared by the same code.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjrisk.maze import Maze
from mjrisk.risk import ExactRisk, execution_risk, immediate_risk
from mjrisk.vehicles import DubinsCar, PointMass
from mjrisk.wrappers import remaining_budget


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


def score_in_env(env, positions: np.ndarray, *, sigma: float, **kwargs) -> dict[str, float]:
    """:func:`score_path` with the maze, goal region and vehicle radius of an (unwrapped) mjrisk env."""
    return score_path(env.maze, positions, goal=env.goal, goal_radius=env.goal_radius, sigma=sigma,
                      radius=env.scene.radius, **kwargs)


def calibration(planner, deltas: Sequence[float]) -> list[dict[str, float]]:
    """For each bound: plan from the scene's fixed start and score the path (exact risk)."""
    import gymnasium as gym

    env = gym.make(planner.env_id).unwrapped
    rows = []
    for d in deltas:
        plan = planner.plan(delta=float(d))
        row = score_in_env(env, plan.positions, sigma=planner.meta["risk_noise_std"])
        rows.append({"delta": float(d), **row, "plan_time_s": plan.wall_time_s})
    return rows


def bound_summary(risk, deltas: Sequence[float]) -> dict[str, Any]:
    """Of execution risks ``(seeds, len(deltas))``: the Deltas where the mean over seeds exceeds the bound
    (``violations``), the same count per seed (a mean can hide a seed's), and the mean of mean-risk / Delta."""
    risk, d = np.atleast_2d(np.asarray(risk, dtype=np.float64)), np.asarray(deltas, dtype=np.float64)
    mean = risk.mean(0)
    return {"violations": int((mean > d).sum()), "violations_per_seed": (risk > d).sum(1).tolist(),
            "mean_risk_over_delta": float((mean / d).mean())}


def random_start_plans(planner, delta: float, *, starts: int = 20, seed: int = 0) -> list[tuple[object, dict]]:
    """Plans from ``starts`` random free starts (seeded, outside the goal region) at one bound, each with its
    :func:`score_path` score (exact risk): a list of ``(plan, score)``."""
    import gymnasium as gym

    env = gym.make(planner.env_id).unwrapped
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(starts):
        start = env.maze.sample_free(rng, env.scene.radius, avoid=tuple(env.goal), avoid_radius=env.goal_radius)
        plan = planner.plan(start=start, delta=float(delta))
        out.append((plan, score_in_env(env, plan.positions, sigma=planner.meta["risk_noise_std"])))
    return out


def random_start_summary(scored: list[tuple[object, dict]], delta: float) -> dict[str, float]:
    """Success rate, mean and max exact risk, the fraction of paths within ``delta``, and the mean distance of
    the paths that reached the goal, of :func:`random_start_plans`' output."""
    risk = np.array([s["risk"] for _, s in scored])
    reached = [s["distance"] for _, s in scored if s["success"] == 1.0]
    return {"delta": float(delta), "starts": len(scored), "success": float(np.mean([s["success"] for _, s in scored])),
            "risk_exact_mean": float(risk.mean()), "risk_exact_max": float(risk.max()),
            "within_bound": float((risk <= delta).mean()),
            "distance_mean": float(np.mean(reached)) if reached else float("nan")}  # over the paths that reached


def critic_risk(run_dir, deltas: Sequence[float]) -> list[float]:
    """The run's own risk critic at the scene's fixed start: ``Q_er(s0, pi(s0, Delta))`` for each bound.

    Set beside the achieved risk (:func:`calibration`) it tells two failures apart: a critic that
    underestimates the risk (critic <= Delta < achieved), and a penalty too soft to hold the bound
    (Delta < critic, the critic seeing the violation the policy accepts). Needs the run's ``checkpoint.pt``.
    """
    import gymnasium as gym
    import torch

    from mjrisk.config import TrainConfig
    from mjrisk.planner import Planner
    from mjrisk.sac import RiskSAC
    from mjrisk.trainer import STATE_FORMAT, safe_load

    run_dir = Path(run_dir)
    config = TrainConfig.load(run_dir / "config.toml")
    if not config.conditioned:
        raise ValueError(f"{run_dir} is a {config.algo!r} run: it has no risk critic")
    planner = Planner.load(run_dir)
    agent = RiskSAC(planner.meta["obs_dim"], planner.meta["act_dim"], conditioned=True, hidden=config.hidden)
    agent.load_state_dict(safe_load(run_dir / "checkpoint.pt", STATE_FORMAT)["agent"])
    obs, _ = gym.make(config.env_id).unwrapped.reset(seed=0)
    x = planner.network_input(np.tile(obs, (len(deltas), 1)), np.asarray(deltas))
    with torch.no_grad():
        return agent.risk(x, agent.policy.act(x)).double().tolist()


# ---------------------------------------------------------------------- closed-loop Monte Carlo risk
def segments_touch_walls(maze: Maze, p: np.ndarray, q: np.ndarray, radius: float) -> np.ndarray:
    """Whether a disc of ``radius`` moving straight from ``p`` to ``q`` (each ``(R, 2)``) touches a wall or
    leaves the map on the way: exact segment-to-box distances, ``(R,)`` bool."""
    h, w = maze.shape
    lo, hi = radius, np.array([h - radius, w - radius])
    hit = np.any((p < lo) | (p > hi) | (q < lo) | (q > hi), axis=1)  # the free map box is convex
    d = q - p
    for b in maze.wall_boxes():
        # Does the segment cross the box itself? (slab test)
        with np.errstate(divide="ignore", invalid="ignore"):
            t0x, t1x = (b.x0 - p[:, 0]) / d[:, 0], (b.x1 - p[:, 0]) / d[:, 0]
            t0y, t1y = (b.y0 - p[:, 1]) / d[:, 1], (b.y1 - p[:, 1]) / d[:, 1]
        inside_x = (p[:, 0] >= b.x0) & (p[:, 0] <= b.x1)
        inside_y = (p[:, 1] >= b.y0) & (p[:, 1] <= b.y1)
        enter = np.maximum(np.where(d[:, 0] == 0, np.where(inside_x, -np.inf, np.inf), np.minimum(t0x, t1x)),
                           np.where(d[:, 1] == 0, np.where(inside_y, -np.inf, np.inf), np.minimum(t0y, t1y)))
        leave = np.minimum(np.where(d[:, 0] == 0, np.inf, np.maximum(t0x, t1x)),
                           np.where(d[:, 1] == 0, np.inf, np.maximum(t0y, t1y)))
        crosses = (enter <= leave) & (leave >= 0.0) & (enter <= 1.0)
        # Otherwise the closest pair involves a segment end point or a box corner.
        best = np.minimum(_point_box(p, b), _point_box(q, b))
        len2 = np.maximum(np.sum(d * d, axis=1), 1e-300)
        for cx, cy in ((b.x0, b.y0), (b.x0, b.y1), (b.x1, b.y0), (b.x1, b.y1)):
            t = np.clip(((cx - p[:, 0]) * d[:, 0] + (cy - p[:, 1]) * d[:, 1]) / len2, 0.0, 1.0)
            best = np.minimum(best, np.hypot(p[:, 0] + t * d[:, 0] - cx, p[:, 1] + t * d[:, 1] - cy))
        hit |= crosses | (best <= radius)
    return hit


def _point_box(p: np.ndarray, b) -> np.ndarray:
    dx = np.maximum(np.maximum(b.x0 - p[:, 0], p[:, 0] - b.x1), 0.0)
    dy = np.maximum(np.maximum(b.y0 - p[:, 1], p[:, 1] - b.y1), 0.0)
    return np.hypot(dx, dy)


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
            "closed_loop_success": float(reached.mean()), "rollouts": float(rollouts)}


# ---------------------------------------------------------------------- one scorer for every planner
def median_time(fn, repeats: int) -> float:
    """The median wall time of ``fn()`` over ``repeats`` calls, after one warm-up call."""
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _rng(seed: int, delta: float, stream: int = 0) -> np.random.Generator:
    """One generator per (seed, bound, use): a bound's figures do not depend on which other bounds are scored."""
    return np.random.default_rng([seed, round(float(delta) * 1_000_000), stream])


def _closed_loop(env, make_controller, start, sigma: float, rollouts: int, seed: int, delta: float):
    """The closed-loop risk (swept, the figure reported) and, from the same noise seed, rollouts tested at the
    reached states only (``risk_closed_loop_states``, what the paper-way risk measures): their gap is the
    touches between states. ``make_controller()`` gives a fresh controller for each."""
    kw = {"start": start, "goal": env.goal, "goal_radius": env.goal_radius, "sigma": sigma,
          "vehicle": env.vehicle.name, "radius": env.scene.radius, "rollouts": rollouts}
    out = closed_loop_risk(env.maze, make_controller(), rng=_rng(seed, delta, 1), **kw)
    states = closed_loop_risk(env.maze, make_controller(), swept=False, rng=_rng(seed, delta, 1), **kw)
    return out | {"risk_closed_loop_states": states["risk_closed_loop"]}


def _paper_way(env, positions: np.ndarray, sigma: float, rng: np.random.Generator) -> dict[str, float]:
    exact = score_in_env(env, positions, sigma=sigma)
    mc = score_in_env(env, positions, sigma=sigma, method="mc", samples=500, rng=rng)
    return {"distance": exact["distance"], "success": exact["success"], "steps": exact["steps"],
            "risk": mc["risk"], "risk_exact": exact["risk"]}


def evaluate_policy(planner, deltas: Sequence[float], *, repeats: int = 20, rollouts: int = 500,
                    seed: int = 0) -> list[dict[str, float]]:
    """Score a trained policy at each bound: path, planning time, paper-way and closed-loop risk."""
    import gymnasium as gym

    env = gym.make(planner.env_id).unwrapped
    sigma = float(planner.meta["risk_noise_std"])
    exact = ExactRisk(env.maze, radius=env.scene.radius, sigma=sigma)
    goal = env.goal
    rows = []
    for d in deltas:
        rng = _rng(seed, d)
        plan = planner.plan(delta=float(d))
        row = {"method": "risk_sac" if planner.conditioned else "sac", "delta": float(d)}
        row.update(_paper_way(env, plan.positions, sigma, rng))
        row["plan_time_s"] = median_time(lambda d=d: planner.plan(delta=float(d)), repeats)

        def make_controller(d=d):
            remaining = np.full(rollouts, float(d))

            def controller(idx, pos, theta, speed, step):
                if planner.meta.get("budget") == "remaining" and step > 0:
                    remaining[idx] = remaining_budget(remaining[idx], exact(pos))
                obs = [pos] if env.vehicle.name == "point" else [pos, np.cos(theta)[:, None],
                                                                np.sin(theta)[:, None], speed[:, None]]
                obs = np.concatenate(obs + [np.tile(goal, (len(pos), 1))], axis=1)
                return planner.act(obs, remaining[idx])
            return controller

        row.update(_closed_loop(env, make_controller, env.maze.start, sigma, rollouts, seed, d))
        rows.append(row)
    return rows


def evaluate_ira(env_id: str, deltas: Sequence[float], *, repeats: int = 20, rollouts: int = 500, seed: int = 0,
                 sigma: float = 0.5, **ira_kwargs) -> list[dict[str, float]]:
    """Score IRA at each bound with the same scorer; its waypoints are also checked densely along each segment,
    and its closed-loop risk uses a tracker that steers to the next waypoint each step."""
    import gymnasium as gym

    from mjrisk.ira import plan_ira

    env = gym.make(env_id).unwrapped
    if env.vehicle.name != "point":
        raise ValueError(f"IRA plans for the point mass only, not {env_id}")
    rows = []
    for d in deltas:
        rng = _rng(seed, d)
        kwargs = {"sigma": sigma, "radius": env.scene.radius, "goal_radius": env.goal_radius, **ira_kwargs}
        result = plan_ira(env.maze, float(d), **kwargs)
        row = {"method": "ira", "delta": float(d), "status": result.status, "iterations": result.iterations}
        if not result.success:
            rows.append(row | {"success": 0.0})
            continue
        wp = result.waypoints
        row.update(_paper_way(env, wp, sigma, rng))
        dense = np.concatenate([wp[i] + np.linspace(0, 1, 50)[:, None] * (wp[i + 1] - wp[i])
                                for i in range(len(wp) - 1)])
        row["segments_clear"] = float(not env.maze.disc_collides(dense, env.scene.radius).any())
        row["plan_time_s"] = median_time(lambda d=d, kw=kwargs: plan_ira(env.maze, float(d), **kw), repeats)

        def tracker(idx, pos, theta, speed, step, wp=wp):
            return np.clip(wp[min(step + 1, len(wp) - 1)] - pos, -1.0, 1.0)

        row.update(_closed_loop(env, lambda tracker=tracker: tracker, wp[0], sigma, rollouts, seed, d))
        rows.append(row)
    return rows
