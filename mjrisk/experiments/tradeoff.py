"""Distance against risk for every planner, over a range of bounds: the data of the frontier figure.

For each bound Delta, each planner's plan on one scene (a map, a start and a goal) is scored with one scorer: the fair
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

from mjrisk.experiments.evaluation import closed_loop_scores, score_path
from mjrisk.plan.closed_loop import waypoint_tracker
from mjrisk.sim.maze import as_maze

CERTIFY = {"raw": None, "certified (state)": "state", "certified (closed loop)": "closed_loop"}


def _row(scene: dict, positions, sigma, make_controller, *, rollouts, seed, delta, **fields) -> dict[str, Any]:
    env, maze = scene["env"], scene["maze"]
    score = score_path(maze, positions, goal=maze.goal, goal_radius=env.goal_radius, sigma=sigma,
                       radius=env.scene.radius)
    loop = closed_loop_scores(env, make_controller, maze.start, sigma, rollouts, seed, delta,
                              max_steps=scene["max_steps"], maze=maze, goal=maze.goal)
    return {**fields, "seed": seed, "delta": float(delta), "distance": score["distance"], "success": score["success"],
            "risk_state": score["risk"], "risk_closed_loop": loop["risk_closed_loop"],
            "risk_closed_loop_se": loop["risk_closed_loop_se"]}


def _scene(env, first, plan_options: dict[str, Any]) -> dict:
    """The table's one scene: the first planner's planning map with the start and goal ``plan_options`` give (the
    map's own where not), the env (its goal radius and vehicle), and the executions' step limit: ``plan_options``'
    ``max_steps``, else the planner's horizon on that map (`mjrisk.Planner.horizon`: 100 on the shipped maps)."""
    maze = as_maze(first.maze, "maze", start=plan_options.get("start"), goal=plan_options.get("goal"))
    steps = plan_options.get("max_steps") or first.horizon(maze.start, maze.goal)
    return {"env": env, "maze": maze, "max_steps": int(steps)}


def _same_scene(plan, scene: dict, name: str) -> None:
    """A plan of the table is of its scene (one answer, one map): its map's walls, its start and its goal."""
    table = scene["maze"]
    maze = plan.maze if plan.maze is not None else table
    if not (np.array_equal(maze.walls, table.walls) and np.allclose(plan.positions[0], table.start)
            and np.allclose(plan.goal, table.goal)):
        raise ValueError(f"tradeoff_rows: {name}'s plan is of another map, start or goal than the table's (the first "
                         f"planner's map {table.name!r} from {table.start} to {table.goal}): give every planner the "
                         "same map, and the start and goal by plan_options")


def tradeoff_rows(env_id: str, groups: dict[str, list], deltas: Sequence[float], *, rollouts: int = 500,
                  ira: bool = True, reference: bool = True, plan_options: dict[str, Any] | None = None,
                  ) -> list[dict[str, Any]]:
    """One row per (planner, seed, Delta): ``planner``, ``seed``, ``delta``, ``status``, ``conditioned_delta``,
    ``distance``, ``success``, ``risk_state``, ``risk_closed_loop`` (± ``risk_closed_loop_se``).

    ``groups`` maps a name to its runs' planners (one per seed). IRA and the reference planner run only where
    the vehicle is the point mass (and ``ira`` / ``reference`` are set). ``plan_options`` go to every
    `mjrisk.Planner.plan` call (e.g. ``max_rollouts``). One scene for every row: the first planner's planning map
    ([`maze`][mjrisk.Planner.maze]) from the start to the goal of ``plan_options`` (the map's own by default),
    where IRA and the reference planner plan too and every plan is scored, its executions as long as
    ``plan_options``' ``max_steps`` or the planner's horizon there; a planner whose plan is of another map, start
    or goal is a ``ValueError``.
    """
    import gymnasium as gym

    env = gym.make(env_id).unwrapped
    first = next(iter(groups.values()))[0]
    sigma = float(first.meta["risk_noise_std"])
    point = env.vehicle.name == "point"
    scene = _scene(env, first, dict(plan_options or {}))
    maze = scene["maze"]
    rows: list[dict[str, Any]] = []
    for d in deltas:
        warm = []
        for name, planners in groups.items():
            for seed, planner in enumerate(planners):
                for variant, certify in CERTIFY.items():
                    plan = planner.plan(delta=float(d), certify=certify, **(plan_options or {}))
                    _same_scene(plan, scene, f"{name} (seed {seed})")
                    if certify == "state" and plan.certified:
                        warm.append(plan.positions)

                    def make(plan=plan, p=planner):
                        return p.executor(plan, rollouts=rollouts)

                    rows.append(_row(scene, plan.positions, sigma, make, rollouts=rollouts, seed=seed,
                                     delta=d, planner=f"{name}, {variant}", status=plan.status,
                                     conditioned_delta=plan.conditioned_delta))
        if not point:
            continue
        if ira:
            from mjrisk.plan.ira import plan_ira

            result = plan_ira(maze, float(d), sigma=sigma, radius=env.scene.radius, goal_radius=env.goal_radius)
            if result.success:
                warm.append(result.waypoints)
                rows.append(_row(scene, result.waypoints, sigma, lambda wp=result.waypoints: waypoint_tracker(wp),
                                 rollouts=rollouts, seed=0, delta=d, planner="IRA", status=result.status,
                                 conditioned_delta=float("nan")))
        if reference and warm:
            from mjrisk.plan.frontier import plan_reference

            ref = plan_reference(maze, float(d), warm, goal=maze.goal, goal_radius=env.goal_radius, sigma=sigma,
                                 radius=env.scene.radius)
            if ref.success:
                rows.append(_row(scene, ref.positions, sigma, lambda wp=ref.positions: waypoint_tracker(wp),
                                 rollouts=rollouts, seed=0, delta=d, planner="reference (state)", status="checked",
                                 conditioned_delta=float("nan")))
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
