"""Planning among moving obstacles on held-out scenes (issue 33): the certificate, fresh executions, a faster world.

    python benchmarks/bench_movers.py [--policy pretrained:RandomMaze-Point] [--scenes 200]
        [--deltas 0.05 0.1 0.2 0.3] [--reexecutions 2000] [--threads 1] [--out results/movers.json]

1. Scenes from a seed stream of their own (``default_rng([HELD_OUT_MOVERS, i])``, used by nothing else): a map drawn
   by :mod:`mjrisk.sim.mazegen` (family and side uniform over the policy's training families and sizes), a start
   and goal drawn on it, and 1 to 6 movers, each of a motion model drawn uniformly from the three (constant
   velocity, patrol between two points in sight of each other, random walk), a disc or a box, placed off the
   walls, the start and the goal.
2. On each scene and Delta: the learned planner's ``certify="closed_loop"`` plan among the movers (every execution
   with fresh vehicle noise, 0.5 per axis and step, and a fresh draw of every mover's motion; touches of walls and
   movers during each step). Every certified plan is executed again on ``--reexecutions`` fresh executions from
   another seed stream (``closed_loop.simulate`` called here, not through the certificate's search and tests) and
   must touch within Delta + 2 se. The same plans are executed among movers faster and noisier than their model
   (speeds and noise x2): no bound is claimed there; the row measures what happens.
3. The same maps and starts without movers: the certified rate of the same planner (the static planner's path).
4. With ``--classical``: the classical planners on the same scenes ([`mjrisk.plan.spacetime`][]: the space-time
   lattice's state certificate against the movers' predictions; [`mjrisk.plan.tracked`][]: its plans tracked, with a
   closed-loop certificate), each certified tracked plan executed again ``--reexecutions`` times here.
5. The baselines on the same scenes, scored by the same executions: IRA with time-indexed obstacles solved once
   (``--ira``; ``ceil(route length) + 3`` waypoints, at most 24), its waypoints tracked; and IRA re-solved every
   ``--rh-every`` steps from each execution's observed state and movers (a receding horizon of ``--rh-horizon``
   waypoints), on the first ``--rh-scenes`` scenes with ``--rh-executions`` executions each (one MILP per execution
   and decision: far slower), beside the learned planner's plan at the same Delta on those executions' scenes;
   ``--rh-planner spacetime`` re-plans the space-time lattice ([`mjrisk.plan.spacetime`][]: whole paths to the goal,
   waiting included) the same way instead, or beside it (``--rh-planner ira spacetime``).
   Planning time per decision: the learned policy's forward pass in the loop against one receding-horizon re-solve.

Risk measure everywhere: closed loop, touches of walls and movers between states counted, under the movers'
motion model. Rates come with 95 % Clopper-Pearson intervals. Planning times: one call each, torch at
``--threads``. Writes the JSON.
"""

from __future__ import annotations

import argparse
import math
import platform
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from _report import finish, output_file
from bench_generalize import rate

import mjrisk  # noqa: F401  (registers the ids)
from mjrisk.plan.closed_loop import simulate
from mjrisk.plan.planner import Planner
from mjrisk.sim.mazegen import FAMILIES, random_maze
from mjrisk.sim.movers import (
    Box,
    ConstantVelocity,
    Disc,
    MoverError,
    Movers,
    MoverSpec,
    Patrol,
    RandomWalk,
    sweep_touches_walls,
)

RESULTS = Path(__file__).resolve().parent.parent / "results" / "movers.json"
HELD_OUT_MOVERS = 0x6D6F7665  # "move": the scenes' seed stream, used by nothing else
DELTAS = (0.05, 0.1, 0.2, 0.3)
#: How much faster and noisier than their model the movers of the mismatch row are.
MISMATCH = 2.0


def draw_shape(rng: np.random.Generator):
    if rng.random() < 0.5:
        return Disc(float(rng.uniform(0.2, 0.4)))
    return Box(float(rng.uniform(0.15, 0.35)), float(rng.uniform(0.15, 0.35)))


def draw_model(rng: np.random.Generator, maze, shape):
    """A motion model of one of the three kinds, uniformly; a patrol between two free points in sight of each
    other for the shape (a random walk where none is found in 50 tries)."""
    kind = int(rng.integers(3))
    if kind == 0:
        lo = float(rng.uniform(0.05, 0.15))
        return ConstantVelocity(speed=(lo, lo + float(rng.uniform(0.0, 0.15))), accel_std=float(rng.uniform(0.0, 0.05)))
    if kind == 1:
        for _ in range(50):
            a = np.array(maze.sample_free(rng, shape.size + 0.05))
            b = np.array(maze.sample_free(rng, shape.size + 0.05))
            if np.hypot(*(b - a)) > 2.0 and not sweep_touches_walls(maze, shape, a[None], b[None])[0]:
                return Patrol(waypoints=(tuple(a), tuple(b)), speed=float(rng.uniform(0.1, 0.3)),
                              speed_std=float(rng.uniform(0.0, 0.05)), random_phase=True)
    return RandomWalk(step_std=float(rng.uniform(0.05, 0.15)))


def draw_scene(i: int, families, sizes) -> tuple | None:
    """Scene ``i``: ``(maze, movers)``, or ``None`` where its movers could not be placed."""
    rng = np.random.default_rng([HELD_OUT_MOVERS, i])
    family = families[int(rng.integers(len(families)))]
    side = int(rng.integers(sizes[0], sizes[1] + 1))
    maze = random_maze((side, side), family, rng, name=f"{family}-{side}-scene{i}")
    specs = []
    for _ in range(int(rng.integers(1, 7))):
        shape = draw_shape(rng)
        specs.append(MoverSpec(shape, draw_model(rng, maze, shape)))
    movers = Movers(specs)
    try:
        movers.reset(rng, maze, avoid=(maze.start, maze.goal), avoid_radius=1.2)
    except MoverError:
        return None
    return maze, movers


def scaled(spec: MoverSpec, factor: float) -> MoverSpec:
    """The same mover, ``factor`` times faster and noisier than its model."""
    m = spec.model
    if isinstance(m, ConstantVelocity):
        lo, hi = m.speed
        model = ConstantVelocity(speed=(lo * factor, hi * factor), accel_std=m.accel_std * factor)
    elif isinstance(m, Patrol):
        model = Patrol(waypoints=m.waypoints, speed=m.speed * factor, speed_std=m.speed_std * factor,
                       random_phase=m.random_phase)
    else:
        model = RandomWalk(step_std=m.step_std * factor)
    return MoverSpec(spec.shape, model)


def execute(planner: Planner, plan, maze, movers, n: int, seed: list[int]):
    """``n`` fresh executions of ``plan`` among ``movers`` (``closed_loop.simulate``'s rollouts)."""
    return simulate(maze, planner.executor(plan, rollouts=n), start=plan.positions[0], goal=plan.goal,
                    goal_radius=plan.goal_radius, sigma=0.5, vehicle=planner.vehicle, rollouts=n, max_steps=100,
                    rng=np.random.default_rng(seed), movers=movers)


def executions(planner: Planner, plan, maze, movers, n: int, seed: list[int]) -> dict:
    out = execute(planner, plan, maze, movers, n, seed)
    p = float(out.touched.mean())
    return {"touch": p, "se": math.sqrt(p * (1 - p) / n), "touch_mover": float(out.touched_mover.mean()),
            "reached": float(out.reached.mean())}


def ira_row(maze, movers, d: float, n: int, seed: list[int]) -> dict:
    """IRA solved once among the movers, its waypoints tracked through ``n`` fresh executions."""
    from mjrisk.plan.closed_loop import waypoint_tracker
    from mjrisk.plan.ira_movers import plan_ira_movers
    from mjrisk.sim.perception import Route

    waypoints = min(24, math.ceil(Route(maze, maze.goal).geodesic_one(*maze.start)) + 3)
    start = time.perf_counter()
    result = plan_ira_movers(maze, d, movers, n_waypoints=waypoints, time_limit=10.0)
    row = {"status": result.status, "plan_time_s": time.perf_counter() - start, "waypoints": waypoints}
    if result.success:
        out = simulate(maze, waypoint_tracker(result.waypoints), start=maze.start, goal=maze.goal,
                       goal_radius=1.2, sigma=0.5, rollouts=n, max_steps=100, rng=np.random.default_rng(seed),
                       movers=movers)
        row.update(touch=float(out.touched.mean()), reached=float(out.reached.mean()), distance=result.cost)
    return row


def classical_row(maze, movers, d: float, n: int, seed: list[int], scene: int) -> dict:
    """The classical planners among the movers: the space-time lattice's state certificate, and its plans tracked
    with a closed-loop certificate (mjrisk.plan.tracked), that plan executed ``n`` fresh times here."""
    from mjrisk.plan.closed_loop import waypoint_tracker
    from mjrisk.plan.spacetime import plan_spacetime
    from mjrisk.plan.tracked import EXTRA_STEPS, certify_tracked

    state = plan_spacetime(maze, d, movers)
    start = time.perf_counter()
    tracked = certify_tracked(maze, d, movers=movers, rollouts=500, seed=scene)
    row = {"state_certified": state.plan.certified, "state_distance": state.plan.distance,
           "state_time_s": state.plan.wall_time_s, "certified": tracked.plan.certified,
           "reason": tracked.plan.reason, "plan_time_s": time.perf_counter() - start}
    if tracked.plan.certified:
        plan = tracked.plan
        out = simulate(maze, waypoint_tracker(plan.positions), start=plan.positions[0], goal=plan.goal,
                       goal_radius=plan.goal_radius, sigma=0.5, rollouts=n,
                       max_steps=len(plan.positions) - 1 + EXTRA_STEPS, rng=np.random.default_rng(seed),
                       movers=movers)
        p = float(out.touched.mean())
        row.update(distance=plan.distance, touch=p, reached=float(out.reached.mean()),
                   held=p <= d + 2 * math.sqrt(d * (1 - d) / n))
    return row


#: The receding-horizon baselines: the planner re-solved in the loop (``--rh-planner``), by name.
RECEDING = ("ira", "spacetime")


def receding_controller_of(name: str, maze, d: float, movers, every: int, horizon: int):
    """The receding-horizon controller ``name`` (one of `RECEDING`): IRA with ``horizon`` waypoints, or the
    space-time lattice planning whole paths to the goal (its horizon from each re-plan's route)."""
    if name == "ira":
        from mjrisk.plan.ira_movers import receding_horizon_ira

        return receding_horizon_ira(maze, d, movers, replan_every=every, horizon=horizon)
    from mjrisk.plan.spacetime import receding_horizon_spacetime

    return receding_horizon_spacetime(maze, d, movers, replan_every=every)


def receding_rows(planner: Planner, scenes: list, d: float, executions_each: int, every: int, horizon: int,
                  name: str = "ira") -> dict:
    """A receding-horizon baseline (``name``) and the learned planner's closed-loop plan on the same scenes and
    executions: success (the goal reached, nothing touched) and the distance travelled to the goal by the
    executions that succeeded; the keys name the baseline (``receding_ira``, ``receding_spacetime``)."""
    from mjrisk.plan.paths import distances_to_goal

    def travelled(out, goal, radius) -> list[float]:
        ok = np.nonzero(out.reached)[0]
        return distances_to_goal(out.positions[ok], out.steps[ok], goal, radius).tolist() if len(ok) else []

    base, learned, times = [], [], []
    for i, maze, movers in scenes:
        controller = receding_controller_of(name, maze, d, movers, every, horizon)
        seed = [0x5E, i]
        out = simulate(maze, controller, start=maze.start, goal=maze.goal, goal_radius=1.2, sigma=0.5,
                       rollouts=executions_each, max_steps=100, rng=np.random.default_rng(seed), movers=movers)
        base.append({"scene": i, "touch": float(out.touched.mean()), "reached": float(out.reached.mean()),
                     "distances": travelled(out, maze.goal, 1.2)})
        times += controller.solve_times
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plan = planner.plan(maze=maze, movers=movers, delta=d, certify="closed_loop")
        row = {"scene": i, "certified": plan.certified}
        if plan.certified:
            out = execute(planner, plan, maze, movers, executions_each, seed)
            row.update(touch=float(out.touched.mean()), reached=float(out.reached.mean()),
                       distances=travelled(out, plan.goal, plan.goal_radius))
        learned.append(row)
        print(f"receding {name} at Delta {d:g}, scene {i}: success {base[-1]['reached']:.2f}, learned "
              f"{row.get('reached', 0.0):.2f}", flush=True)
    both = [(a, b) for a, b in zip(base, learned) if a["distances"] and b.get("distances")]
    key = f"receding_{name}"
    return {"delta": d, "baseline": name, "executions_each": executions_each, "replan_every": every,
            "horizon": horizon if name == "ira" else "the route's (planning_horizon)",
            key: base, "learned": learned,
            f"{key}_success": float(np.mean([r["reached"] for r in base])) if base else float("nan"),
            "learned_success": float(np.mean([r.get("reached", 0.0) for r in learned])) if learned else float("nan"),
            f"learned_over_{name}_distance_median": float(np.median(
                [np.median(b["distances"]) / np.median(a["distances"]) for a, b in both])) if both else float("nan"),
            "scenes_both_succeeded": len(both),
            f"{key}_decision_s_median": float(np.median(times)) if times else float("nan")}


def decision_seconds(planner: Planner, maze, movers, repeats: int = 200) -> float:
    """The learned policy's decision in the loop: one batched observation and forward pass, median of repeats."""
    planner.use_maze(maze)
    planner.use_movers(movers)  # the scene's: the rays and the tracker see its movers
    env = planner._planning_env()
    pos = np.array([maze.start])
    seen = (movers.positions, movers.velocities)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        planner.act(env.batch_observation(pos, np.zeros(1), np.zeros(1), maze.goal, movers=seen), 0.2)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", default="pretrained:RandomMaze-Point")
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--deltas", type=float, nargs="+", default=list(DELTAS))
    parser.add_argument("--reexecutions", type=int, default=2000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--ira", action="store_true", help="IRA solved once on every scene and Delta")
    parser.add_argument("--classical", action="store_true",
                        help="the classical planners among movers on every scene and Delta (plan/spacetime, tracked)")
    parser.add_argument("--rh-scenes", type=int, default=0, help="scenes of the receding-horizon IRA rows")
    parser.add_argument("--rh-executions", type=int, default=20)
    parser.add_argument("--rh-every", type=int, default=3)
    parser.add_argument("--rh-horizon", type=int, default=8)
    parser.add_argument("--rh-delta", type=float, nargs="+", default=[0.2],
                        help="the bounds of the receding-horizon rows (each a row of its own)")
    parser.add_argument("--rh-planner", nargs="+", choices=RECEDING, default=["ira"],
                        help="the planners re-solved in the loop: ira (--rh-horizon waypoints), spacetime (the "
                             "space-time lattice, whole paths to the goal)")
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    planner = Planner.from_spec(args.policy)
    families = tuple(planner.meta.get("maze_families") or FAMILIES)
    sizes = tuple(planner.meta.get("maze_size") or (8, 12))
    rows, skipped, t0, kept = [], 0, time.perf_counter(), []
    for i in range(args.scenes):
        scene = draw_scene(i, families, sizes)
        if scene is None:
            skipped += 1
            continue
        maze, movers = scene
        faster = movers.at([scaled(s, MISMATCH) for s in movers.specs])
        for d in args.deltas:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                start = time.perf_counter()
                plan = planner.plan(maze=maze, movers=movers, delta=d, certify="closed_loop")
                seconds = time.perf_counter() - start
                static = planner.plan(maze=maze, delta=d, certify="closed_loop")
            row = {"scene": i, "map": maze.name, "movers": len(movers.specs),
                   "kinds": [s.model.kind for s in movers.specs], "delta": d, "certified": plan.certified,
                   "reason": plan.reason, "plan_time_s": seconds, "static_certified": static.certified}
            if plan.certified:
                row.update(distance=plan.distance, risk_upper=plan.risk_upper,
                           fresh=executions(planner, plan, maze, movers, args.reexecutions, [0xF2E5, i,
                                                                                            round(d * 1e6)]),
                           faster=executions(planner, plan, maze, faster, args.reexecutions, [0xFA57, i,
                                                                                            round(d * 1e6)]))
                row["fresh"]["held"] = row["fresh"]["touch"] <= d + 2 * math.sqrt(d * (1 - d) / args.reexecutions)
            if args.ira:
                row["ira"] = ira_row(maze, movers, d, args.reexecutions, [0x1A, i, round(d * 1e6)])
            if args.classical:
                row["classical"] = classical_row(maze, movers, d, args.reexecutions, [0xC1, i, round(d * 1e6)], i)
            rows.append(row)
        if len(kept) < args.rh_scenes:
            kept.append((i, maze, movers))
        print(f"scene {i}: {len(movers.specs)} movers, certified at "
              f"{[r['delta'] for r in rows if r['scene'] == i and r['certified']]} ({time.perf_counter() - t0:.0f} s)",
              flush=True)
    certified = [r for r in rows if r["certified"]]
    by_delta = {str(d): rate([r["certified"] for r in rows if r["delta"] == d]) for d in args.deltas}
    held = [r["fresh"]["held"] for r in certified]
    faster = {str(d): [r["faster"]["touch"] for r in certified if r["delta"] == d] for d in args.deltas}
    summary = {
        "pairs": len(rows), "scenes_skipped": skipped,
        "certified_closed_loop": rate([r["certified"] for r in rows]), "by_delta": by_delta,
        "by_movers": {str(k): rate([r["certified"] for r in rows if r["movers"] == k]) for k in range(1, 7)},
        "reexecuted_within_delta_2se": rate(held),
        "faster_noisier_x2_mean_touch": {d: float(np.mean(v)) if v else float("nan") for d, v in faster.items()},
        "faster_noisier_x2_over_delta": {d: rate([t > float(d) for t in v]) for d, v in faster.items()},
        "static_certified_same_maps": rate([r["static_certified"] for r in rows]),
        "plan_time_s_median": float(np.median([r["plan_time_s"] for r in rows])) if rows else float("nan"),
    }
    if args.ira:
        solved = [r for r in rows if r["ira"]["status"] == "optimal"]
        summary["ira_solved_once"] = {
            "planned": rate([r["ira"]["status"] == "optimal" for r in rows]),
            "touch_within_delta_2se": rate([r["ira"]["touch"] <= r["delta"] + 2 * math.sqrt(
                r["delta"] * (1 - r["delta"]) / args.reexecutions) for r in solved]),
            "plan_time_s_median": float(np.median([r["ira"]["plan_time_s"] for r in rows])) if rows else math.nan}
    if args.classical:
        both = [r for r in rows if r["certified"] and r["classical"]["certified"]]
        cert = [r["classical"] for r in rows if r["classical"]["certified"]]
        summary["classical"] = {
            "tracked_certified_closed_loop": rate([r["classical"]["certified"] for r in rows]),
            "tracked_by_delta": {str(d): rate([r["classical"]["certified"] for r in rows if r["delta"] == d])
                                 for d in args.deltas},
            "tracked_reexecuted_within_delta_2se": rate([c["held"] for c in cert]),
            "spacetime_state_certified": rate([r["classical"]["state_certified"] for r in rows]),
            "learned_or_tracked_certified": rate([r["certified"] or r["classical"]["certified"] for r in rows]),
            "learned_over_tracked_distance_median": float(np.median(
                [r["distance"] / r["classical"]["distance"] for r in both])) if both else math.nan,
            "pairs_both_certified": len(both),
            "tracked_plan_time_s_median": float(np.median([r["classical"]["plan_time_s"] for r in rows])),
            "tracked_success_mean": float(np.mean([c["reached"] * (1 - c["touch"]) for c in cert])) if cert
            else math.nan}
    if kept:
        summary["receding_horizon"] = [receding_rows(planner, kept, d, args.rh_executions, args.rh_every,
                                                     args.rh_horizon, name) for name in args.rh_planner
                                       for d in args.rh_delta]
        summary["learned_decision_s_median"] = decision_seconds(planner, *kept[0][1:])
    share = summary["certified_closed_loop"]["rate"]
    result = {
        "command": "python benchmarks/bench_movers.py " + " ".join(
            f"--{k.replace('_', '-')}" if v is True else
            f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
            for k, v in vars(args).items() if k != "out" and v is not False) + f" --out {args.out}",
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
        "policy": args.policy, "risk_measure": "closed loop: touches of walls and movers during each step, vehicle "
        "noise 0.5 per axis and step, movers' motion drawn from their models", "summary": summary,
        "targets": {
            "certified_closed_loop_pairs": {"target": ">= 0.80", "measured": round(share, 4), "met": share >= 0.8},
            "every_certified_plan_held_on_fresh_executions": {
                "target": "all within Delta + 2 se", "measured": f"{sum(held)} of {len(held)}",
                "met": all(held)},
        },
        "ci95_note": "rates carry 95 % Clopper-Pearson intervals", "rows": rows,
    }
    finish(result, args.out)


if __name__ == "__main__":
    main()
