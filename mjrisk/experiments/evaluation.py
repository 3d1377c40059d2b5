"""Scoring plans with one scorer: the paper's execution risk along a path, and risk calibration over bounds.

Every planner's path is scored by [`score_path`][], which uses [`mjrisk.risk.immediate_risk`][] on the
path's states and `mjrisk.plan.paths.distance_to_goal` for its length, so a learned policy and any other
planner are compared by the same code. Closed-loop figures come from [`mjrisk.plan.closed_loop`][].
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjrisk.plan.closed_loop import closed_loop_risk, waypoint_tracker
from mjrisk.plan.paths import distance_to_goal, goal_entry
from mjrisk.risk.state import execution_risk, immediate_risk
from mjrisk.sim.maze import Maze


def score_path(maze: Maze | str, positions: np.ndarray, *, goal: Sequence[float], goal_radius: float,
               sigma: float = 0.5, radius: float = 0.1, method: str = "exact", samples: int = 500,
               rng: np.random.Generator | None = None) -> dict[str, float]:
    """Distance until the path enters the goal region (to the point where it crosses the region's boundary,
    `mjrisk.plan.paths.distance_to_goal`), success, and the path's execution risk.

    ``positions`` ``(T + 1, 2)`` starts at the start state, which is given rather than planned and is not
    counted in the risk; the risk counts the states up to the first one inside the goal region.
    """
    p = np.asarray(positions, dtype=np.float64)
    entry = goal_entry(p, goal, goal_radius)
    end = entry[0] if entry is not None else len(p) - 1
    path = p[: end + 1]
    risks = immediate_risk(maze, path[1:], method=method, sigma=sigma, radius=radius, samples=samples, rng=rng) \
        if len(path) > 1 else np.zeros(0)
    return {"distance": distance_to_goal(p, goal, goal_radius), "success": float(entry is not None),
            "steps": float(end), "risk": execution_risk(risks)}


def score_in_env(env, positions: np.ndarray, *, sigma: float, **kwargs) -> dict[str, float]:
    """[`score_path`][] with the maze, goal region and vehicle radius of an (unwrapped) mjrisk env."""
    return score_path(env.maze, positions, goal=env.goal, goal_radius=env.goal_radius, sigma=sigma,
                      radius=env.scene.radius, **kwargs)


def calibration(planner, deltas: Sequence[float], certify: str | None = None, *,
                max_steps: int | None = None) -> list[dict[str, Any]]:
    """For each bound: the plan from the scene's fixed start, scored (exact risk). Raw by default (how well
    the trained policy itself holds its bound); ``certify`` and ``max_steps`` (default: from the map's route) as
    in `mjrisk.Planner.plan`, with the plan's ``certification`` status and ``conditioned_delta`` in each row."""

    env = planner.make_env().unwrapped
    rows = []
    for d in deltas:
        plan = planner.plan(delta=float(d), certify=certify, max_steps=max_steps)
        row = score_in_env(env, plan.positions, sigma=planner.meta["risk_noise_std"])
        rows.append({"delta": float(d), **row, "plan_time_s": plan.wall_time_s, "certification": plan.status,
                     "conditioned_delta": plan.conditioned_delta})
    return rows


def bound_summary(risk, deltas: Sequence[float]) -> dict[str, Any]:
    """Of execution risks ``(seeds, len(deltas))``: the Deltas where the mean over seeds exceeds the bound
    (``violations``), the same count per seed (a mean can hide a seed's), and the mean of mean-risk / Delta."""
    risk, d = np.atleast_2d(np.asarray(risk, dtype=np.float64)), np.asarray(deltas, dtype=np.float64)
    mean = risk.mean(0)
    return {"violations": int((mean > d).sum()), "violations_per_seed": (risk > d).sum(1).tolist(),
            "mean_risk_over_delta": float((mean / d).mean())}


def random_start_plans(planner, delta: float, *, starts: int = 20, seed: int = 0,
                       certify: str | None = None, max_steps: int | None = None) -> list[tuple[object, dict]]:
    """Plans from ``starts`` random free starts (seeded, outside the goal region) at one bound, each with its
    [`score_path`][] score (exact risk): a list of ``(plan, score)``. ``certify`` (default: the raw plans) and
    ``max_steps`` (default: from each start's route) as in `mjrisk.Planner.plan`."""

    env = planner.make_env().unwrapped
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(starts):
        start = env.maze.sample_free(rng, env.scene.radius, avoid=tuple(env.goal), avoid_radius=env.goal_radius)
        plan = planner.plan(start=start, delta=float(delta), certify=certify, max_steps=max_steps)
        out.append((plan, score_in_env(env, plan.positions, sigma=planner.meta["risk_noise_std"])
                    | {"certified": float(plan.certified)}))
    return out


def random_start_summary(scored: list[tuple[object, dict]], delta: float) -> dict[str, float]:
    """Success rate, mean and max exact risk, the fraction of paths within ``delta``, and the mean distance of
    the paths that reached the goal, of [`random_start_plans`][]' output."""
    risk = np.array([s["risk"] for _, s in scored])
    reached = [s["distance"] for _, s in scored if s["success"] == 1.0]
    return {"delta": float(delta), "starts": len(scored), "success": float(np.mean([s["success"] for _, s in scored])),
            "risk_exact_mean": float(risk.mean()), "risk_exact_max": float(risk.max()),
            "within_bound": float((risk <= delta).mean()),
            "certified": float(np.mean([s["certified"] for _, s in scored])),
            "distance_mean": float(np.mean(reached)) if reached else float("nan")}  # over the paths that reached


def critic_risk(run_dir, deltas: Sequence[float]) -> list[float]:
    """The run's own risk critic at the scene's fixed start: ``Q_er(s0, pi(s0, Delta))`` for each bound, with
    ``pi`` the exported policy (the averaged one of a ``policy_average`` run).

    Set beside the achieved risk ([`calibration`][]) it tells two failures apart: a critic that
    underestimates the risk (critic <= Delta < achieved), and a penalty too soft to hold the bound
    (Delta < critic, the critic seeing the violation the policy accepts). Needs the run's ``checkpoint.pt``.
    """
    import torch

    from mjrisk.learn.checkpoints import STATE_FORMAT, safe_load
    from mjrisk.learn.config import TrainConfig
    from mjrisk.learn.sac import RiskSAC
    from mjrisk.plan.planner import Planner

    run_dir = Path(run_dir)
    config = TrainConfig.load(run_dir / "config.toml")
    if not config.conditioned:
        raise ValueError(f"{run_dir} is a {config.algo!r} run: it has no risk critic")
    planner = Planner.load(run_dir)
    agent = RiskSAC.from_config(config, planner.meta["obs_dim"], planner.meta["act_dim"])
    agent.load_state_dict(safe_load(run_dir / "checkpoint.pt", STATE_FORMAT)["agent"])
    obs, _ = planner.make_env().unwrapped.reset(seed=0)
    x = planner.network_input(np.tile(obs, (len(deltas), 1)), np.asarray(deltas))
    with torch.no_grad():
        return agent.risk(x, agent.exported_policy.act(x)).double().tolist()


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


def closed_loop_scores(env, make_controller, start, sigma: float, rollouts: int, seed: int, delta: float, *,
                       max_steps: int = 100, maze=None, goal=None):
    """The closed-loop risk (swept, the figure reported) and, from the same noise seed, rollouts tested at the
    reached states only (``risk_closed_loop_states``, what the paper-way risk measures): their gap is the
    touches between states. ``make_controller()`` gives a fresh controller for each; each execution runs for at
    most ``max_steps``, on ``maze`` to ``goal`` (default: the env's), with the env's goal radius and vehicle."""
    maze = env.maze if maze is None else maze
    kw = {"start": start, "goal": env.goal if goal is None else goal, "goal_radius": env.goal_radius,
          "sigma": sigma, "vehicle": env.vehicle.name, "radius": env.scene.radius, "rollouts": rollouts,
          "max_steps": max_steps}
    out = closed_loop_risk(maze, make_controller(), rng=_rng(seed, delta, 1), **kw)
    states = closed_loop_risk(maze, make_controller(), swept=False, rng=_rng(seed, delta, 1), **kw)
    return out | {"risk_closed_loop_states": states["risk_closed_loop"]}


def _paper_way(env, positions: np.ndarray, sigma: float, rng: np.random.Generator) -> dict[str, float]:
    exact = score_in_env(env, positions, sigma=sigma)
    mc = score_in_env(env, positions, sigma=sigma, method="mc", samples=500, rng=rng)
    return {"distance": exact["distance"], "success": exact["success"], "steps": exact["steps"],
            "risk": mc["risk"], "risk_exact": exact["risk"]}


def evaluate_policy(planner, deltas: Sequence[float], *, repeats: int = 20, rollouts: int = 500,
                    seed: int = 0, certify: str | None = None, ceiling: float | None = None, on_row=None,
                    max_steps: int | None = None) -> list[dict[str, float]]:
    """Score a trained policy at each bound: path, planning time, paper-way and closed-loop risk.

    ``certify`` (``None``: the raw plans; ``"state"``, ``"closed_loop"``), ``ceiling`` and ``max_steps`` (default:
    from the map's route, `mjrisk.Planner.horizon`; the closed-loop executions run as long) as in
    `mjrisk.Planner.plan`. The
    closed loop executes the plan as its certificate speaks of it (`mjrisk.Planner.executor`: the policy
    conditioned on the plan's ``conditioned_delta``, or a tracker of a sampled plan's path), with noise from
    other streams than the certification's, so a certified plan is scored on fresh rollouts: ``seed`` and
    ``rollouts`` are the scoring's; the certificate is `mjrisk.Planner.plan`'s with its own defaults (seed 0, 500
    executions). ``on_row(row)`` is
    called as each bound's row is done (progress).
    """

    env = planner.make_env().unwrapped
    sigma = float(planner.meta["risk_noise_std"])
    method = "risk_sac" if planner.conditioned else "sac"
    if planner.meta.get("constraint", "penalty") != "penalty":
        method += f"_{planner.meta['constraint']}"
    steps = planner.horizon() if max_steps is None else max_steps
    rows = []
    for d in deltas:
        rng = _rng(seed, d)
        plan = planner.plan(delta=float(d), certify=certify, ceiling=ceiling, max_steps=max_steps)
        row = {"method": method if certify is None else f"{method}_certified_{certify}", "delta": float(d),
               "certify": certify or "none", "certification": plan.status, "reason": plan.reason,
               "conditioned_delta": plan.conditioned_delta}
        row.update(_paper_way(env, plan.positions, sigma, rng))
        row["plan_time_s"] = median_time(lambda d=d: planner.plan(delta=float(d), certify=certify, ceiling=ceiling,
                                                                  max_steps=max_steps), repeats)

        def make_controller(plan=plan):
            return planner.executor(plan, rollouts=rollouts)

        row.update(closed_loop_scores(env, make_controller, env.maze.start, sigma, rollouts, seed, d,
                                      max_steps=steps))
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def evaluate_ira(env_id: str, deltas: Sequence[float], *, repeats: int = 20, rollouts: int = 500, seed: int = 0,
                 sigma: float | None = None, env_kwargs: dict | None = None, on_row=None,
                 **ira_kwargs) -> list[dict[str, float]]:
    """Score IRA at each bound with the same scorer; its waypoints are also checked densely along each segment,
    and its closed-loop risk uses a tracker that steers to the next waypoint each step, each execution as long
    as the map's planning horizon (`mjrisk.plan.routes.planning_horizon`, 100 on the shipped maps) or the plan's
    waypoints and 20 steps more, whichever is longer. ``env_kwargs``: the map of a ``mjrisk/Maze-*-v0`` id
    (``maze_map``, ``start``, ``goal``) and the env's other keywords; ``sigma`` (default: the env's
    ``risk_noise_std``) is the noise IRA plans for and every score uses: a ``sigma`` other than the env's is a
    ``ValueError``. ``on_row(row)`` is called as each bound's row is done (progress)."""
    import gymnasium as gym

    from mjrisk.plan.ira import plan_ira
    from mjrisk.plan.routes import planning_horizon
    from mjrisk.plan.tracked import EXTRA_STEPS

    env = gym.make(env_id, **(env_kwargs or {})).unwrapped
    if env.vehicle.name != "point":
        raise ValueError(f"IRA plans for the point mass only, not {env_id}")
    if sigma is None:
        sigma = env.risk_noise_std
    elif float(sigma) != env.risk_noise_std:
        raise ValueError(f"sigma {sigma!r} is not the env's risk_noise_std {env.risk_noise_std!r}: IRA would plan "
                         "and be scored at another noise than the env's risk (give risk_noise_std in env_kwargs)")
    horizon = planning_horizon(env.maze)
    rows = []
    for d in deltas:
        rng = _rng(seed, d)
        kwargs = {"sigma": sigma, "radius": env.scene.radius, "goal_radius": env.goal_radius, **ira_kwargs}
        result = plan_ira(env.maze, float(d), **kwargs)
        row = {"method": "ira", "delta": float(d), "status": result.status, "iterations": result.iterations}
        if not result.success:
            rows.append(row | {"success": 0.0})
            if on_row is not None:
                on_row(rows[-1])
            continue
        wp = result.waypoints
        row.update(_paper_way(env, wp, sigma, rng))
        dense = np.concatenate([wp[i] + np.linspace(0, 1, 50)[:, None] * (wp[i + 1] - wp[i])
                                for i in range(len(wp) - 1)])
        row["segments_clear"] = float(not env.maze.disc_collides(dense, env.scene.radius).any())
        row["plan_time_s"] = median_time(lambda d=d, kw=kwargs: plan_ira(env.maze, float(d), **kw), repeats)

        row.update(closed_loop_scores(env, lambda wp=wp: waypoint_tracker(wp), wp[0], sigma, rollouts, seed, d,
                                      max_steps=max(horizon, len(wp) - 1 + EXTRA_STEPS)))
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows
