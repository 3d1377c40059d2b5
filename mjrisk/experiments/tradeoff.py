"""Distance against risk for every planner, over a range of bounds: the data of the frontier figure.

For each bound Delta, each planner's plan from the scene's fixed start is scored with one scorer: the fair
distance (`mjrisk.plan.paths.distance_to_goal`), the exact paper-way state risk, and the closed-loop risk
(`mjrisk.Planner.executor`: the policy conditioned on the plan's Delta' in the loop, or a waypoint tracker
for sampled plans and for IRA's and the reference planner's paths; noise from the evaluator's streams). The
planners:

- each group of trained runs (one `mjrisk.Planner` per seed): raw, certified ``"state"`` and
  certified ``"closed_loop"``;
- IRA and the reference planner ([`mjrisk.plan.frontier`][], warm-started from the certified state plans of every
  group and from IRA's waypoints), on point-mass scenes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mjrisk.experiments.evaluation import closed_loop_scores, score_in_env
from mjrisk.plan.closed_loop import waypoint_tracker

CERTIFY = {"raw": None, "certified (state)": "state", "certified (closed loop)": "closed_loop"}


def _row(env, positions, sigma, make_controller, start, *, rollouts, seed, delta, **fields) -> dict[str, Any]:
    score = score_in_env(env, positions, sigma=sigma)
    loop = closed_loop_scores(env, make_controller, start, sigma, rollouts, seed, delta)
    return {**fields, "seed": seed, "delta": float(delta), "distance": score["distance"], "success": score["success"],
            "risk_state": score["risk"], "risk_closed_loop": loop["risk_closed_loop"],
            "risk_closed_loop_se": loop["risk_closed_loop_se"]}


def tradeoff_rows(env_id: str, groups: dict[str, list], deltas: Sequence[float], *, rollouts: int = 500,
                  ira: bool = True, reference: bool = True, plan_options: dict[str, Any] | None = None,
                  ) -> list[dict[str, Any]]:
    """One row per (planner, seed, Delta): ``planner``, ``seed``, ``delta``, ``status``, ``conditioned_delta``,
    ``distance``, ``success``, ``risk_state``, ``risk_closed_loop`` (± ``risk_closed_loop_se``).

    ``groups`` maps a name to its runs' planners (one per seed). IRA and the reference planner run only where
    the vehicle is the point mass (and ``ira`` / ``reference`` are set). ``plan_options`` go to every
    `mjrisk.Planner.plan` call (e.g. ``max_rollouts``).
    """
    import gymnasium as gym

    env = gym.make(env_id).unwrapped
    first = next(iter(groups.values()))[0]
    sigma = float(first.meta["risk_noise_std"])
    point = env.vehicle.name == "point"
    rows: list[dict[str, Any]] = []
    for d in deltas:
        warm = []
        for name, planners in groups.items():
            for seed, planner in enumerate(planners):
                for variant, certify in CERTIFY.items():
                    plan = planner.plan(delta=float(d), certify=certify, **(plan_options or {}))
                    if certify == "state" and plan.certified:
                        warm.append(plan.positions)

                    def make(plan=plan, p=planner):
                        return p.executor(plan, rollouts=rollouts)

                    rows.append(_row(env, plan.positions, sigma, make, env.maze.start, rollouts=rollouts, seed=seed,
                                     delta=d, planner=f"{name}, {variant}", status=plan.status,
                                     conditioned_delta=plan.conditioned_delta))
        if not point:
            continue
        if ira:
            from mjrisk.plan.ira import plan_ira

            result = plan_ira(env.maze, float(d), sigma=sigma, radius=env.scene.radius, goal_radius=env.goal_radius)
            if result.success:
                warm.append(result.waypoints)
                rows.append(_row(env, result.waypoints, sigma, lambda wp=result.waypoints: waypoint_tracker(wp),
                                 env.maze.start, rollouts=rollouts, seed=0, delta=d, planner="IRA",
                                 status=result.status, conditioned_delta=float("nan")))
        if reference and warm:
            from mjrisk.plan.frontier import plan_reference

            ref = plan_reference(env.maze, float(d), warm, goal=env.goal, goal_radius=env.goal_radius, sigma=sigma,
                                 radius=env.scene.radius)
            if ref.success:
                rows.append(_row(env, ref.positions, sigma, lambda wp=ref.positions: waypoint_tracker(wp),
                                 env.maze.start, rollouts=rollouts, seed=0, delta=d, planner="reference (state)",
                                 status="checked", conditioned_delta=float("nan")))
    return rows


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (planner, Delta): mean risks over seeds, the mean distance over the seeds that reached the goal, and
    how many seeds' plans keep the bound under each measure (state risk, closed-loop point estimate). A
    certified planner is summarised over its certified plans only (``certified`` of ``seeds``); where none is,
    its figures are NaN: a plan that says "no certified plan" is not that planner's answer."""
    out = []
    keys = sorted({(r["planner"], r["delta"]) for r in rows}, key=lambda k: (k[0], k[1]))
    for planner, d in keys:
        everyone = [r for r in rows if r["planner"] == planner and r["delta"] == d]
        certifying = "certified (" in planner
        group = [r for r in everyone if r["status"] == "certified"] if certifying else everyone
        reached = [r["distance"] for r in group if r["success"] == 1.0]
        nan = float("nan")
        out.append({
            "planner": planner, "delta": d, "seeds": len(everyone), "certified": len(group) if certifying else None,
            "distance": float(np.mean(reached)) if reached else float("nan"),
            "risk_state": float(np.mean([r["risk_state"] for r in group])) if group else nan,
            "risk_closed_loop": float(np.mean([r["risk_closed_loop"] for r in group])) if group else nan,
            "within_state": sum(r["success"] == 1.0 and r["risk_state"] <= d for r in group),
            "within_closed_loop": sum(r["success"] == 1.0 and r["risk_closed_loop"] <= d for r in group)})
    return out
