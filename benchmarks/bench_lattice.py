"""The classical risk-bounded planner ([`mjrisk.plan.lattice`][]) beside the learned map planner and IRA, on
held-out maps of every family, and its cost as the map grows.

    python benchmarks/bench_lattice.py [--maps-per-family 10] [--sizes 8 32] [--deltas 0.05 0.1 0.2 0.3]
        [--policy pretrained:RandomMaze-Point] [--ira-time-limit 5] [--threads 1] [--out results/lattice.json]

1. Held-out maps: ``--maps-per-family`` maps of each family of ``mjrisk.sim.mazegen.ALL_FAMILIES`` (the three the
   shipped map planner was trained on and the ones it never saw), square, side drawn from ``--sizes``, each from
   a seed stream of its own (``default_rng([LATTICE_STREAM, family index, i])``, used by nothing else), with the
   map's own start and goal. No map is kept or dropped by what any planner does on it.
2. On every (map, Delta): the lattice planner, the learned planner's certified state plan (``--policy``), and IRA
   (``ceil(route) + 3`` waypoints, 10 to 40, ``--ira-time-limit`` per MILP). Every certified plan is re-scored
   here by [`mjrisk.experiments.evaluation.score_path`][] (exact paper-way state risk <= Delta, goal reached);
   IRA's by the same code. Risk measure of every figure: state (paper-way ``1 - prod(1 - r_b)``, exact ``r_b``).
3. Large maps: ``--large-per-family`` maps of each family at 40 x 40 (a stream of their own), Delta 0.2, the learned
   planner given no ``max_steps`` (its horizon from the route), beside the lattice planner.
4. Cost: the lattice planner on rooms maps of sides ``--cost-sides`` at Delta `COST_DELTA` (nodes, moves,
   searches, the lattice's build and search times, time per Dijkstra, the whole call's median of ``--repeats``).

Targets (issue 35): the lattice planner plans on >= 99 % of the (map, Delta) pairs where any planner's certified
plan exists; the learned planner's certified rate per family on those pairs (>= 97 %); the median distance of
certified learned plans <= 1.05x the lattice planner's on the same pairs; the learned planner >= 10x faster than the
lattice.
Writes the JSON.
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from _report import finish, output_file
from scipy.stats import beta

import mjrisk  # noqa: F401  (registers the ids)
from mjrisk.experiments.evaluation import score_path
from mjrisk.plan.ira import plan_ira
from mjrisk.plan.lattice import plan_lattice
from mjrisk.plan.planner import Planner
from mjrisk.sim.mazegen import ALL_FAMILIES, FAMILIES, random_maze
from mjrisk.sim.perception import Route

RESULTS = Path(__file__).resolve().parent.parent / "results" / "lattice.json"
LATTICE_STREAM = 0x6C617474  # "latt": this benchmark's maps, drawn by nothing else
DELTAS = (0.05, 0.1, 0.2, 0.3)
SIGMA, RADIUS, GOAL_RADIUS = 0.5, 0.1, 1.2
#: The large maps (issue 35: 40 x 40 plans without an argument), from a stream of their own, at one bound.
LARGE_SIDE, LARGE_DELTA, LARGE_STREAM = 40, 0.2, 40
#: The bound of the cost rows: tight enough that the multiplier search runs on most maps.
COST_DELTA = 0.02


def rate(flags: list[bool]) -> dict:
    """A rate with its 95 % Clopper-Pearson interval."""
    k, n = int(sum(flags)), len(flags)
    if n == 0:
        return {"k": 0, "n": 0, "rate": math.nan, "ci95": [math.nan, math.nan]}
    lo = 0.0 if k == 0 else float(beta.ppf(0.025, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(0.975, k + 1, n - k))
    return {"k": k, "n": n, "rate": k / n, "ci95": [lo, hi]}


def held_out_maps(per_family: int, sizes: tuple[int, int], stream: int = 0):
    for f, family in enumerate(ALL_FAMILIES):
        for i in range(per_family):
            rng = np.random.default_rng([LATTICE_STREAM, stream, f, i] if stream else [LATTICE_STREAM, f, i])
            side = int(rng.integers(sizes[0], sizes[1] + 1))
            yield family, i, random_maze((side, side), family, rng, name=f"{family}-{i}")


def rescored(maze, positions, delta) -> dict:
    s = score_path(maze, positions, goal=maze.goal, goal_radius=GOAL_RADIUS, sigma=SIGMA, radius=RADIUS)
    return {"distance": s["distance"], "risk_state": s["risk"],
            "within": bool(s["success"] == 1.0 and s["risk"] <= delta)}


def run_lattice(maze, delta) -> dict:
    result = plan_lattice(maze, delta, sigma=SIGMA, radius=RADIUS, goal_radius=GOAL_RADIUS)
    row = {"lattice_certified": result.plan.certified, "lattice_time_s": result.plan.wall_time_s,
           "lattice_reason": result.plan.reason, "lattice_nodes": result.nodes, "lattice_gap": result.dual_gap}
    if result.plan.certified:
        row |= {f"lattice_{k}": v for k, v in rescored(maze, result.plan.positions, delta).items()}
    return row


def run_learned(planner, maze, delta) -> dict:
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = planner.plan(delta=delta, certify="state", maze=maze)
    row = {"learned_certified": plan.certified, "learned_time_s": time.perf_counter() - t0,
           "learned_reason": plan.reason}
    if plan.certified:
        row |= {f"learned_{k}": v for k, v in rescored(maze, plan.positions, delta).items()}
    return row


def run_ira(maze, delta, time_limit: float) -> dict:
    route = Route(maze, maze.goal).geodesic_one(*maze.start)
    n = int(min(max(math.ceil(route) + 3, 10), 40))
    t0 = time.perf_counter()
    result = plan_ira(maze, delta, n_waypoints=n, sigma=SIGMA, radius=RADIUS, goal_radius=GOAL_RADIUS,
                      time_limit=time_limit, max_iter=15)
    row = {"ira_ok": result.success, "ira_status": result.status, "ira_time_s": time.perf_counter() - t0,
           "ira_waypoints": n}
    if result.success:
        row |= {f"ira_{k}": v for k, v in rescored(maze, result.waypoints, delta).items()}
    return row


def summarise(rows: list[dict]) -> dict:
    def block(sel):
        anyone = [r for r in sel if r.get("lattice_within") or r.get("learned_within") or r.get("ira_within")]
        both = [r for r in sel if r.get("lattice_within") and r.get("learned_within")]
        ratio = [r["learned_distance"] / r["lattice_distance"] for r in both if r["lattice_distance"] > 0]
        ira_both = [r for r in sel if r.get("lattice_within") and r.get("ira_within")]
        ira_ratio = [r["ira_distance"] / r["lattice_distance"] for r in ira_both if r["lattice_distance"] > 0]
        return {
            "pairs": len(sel), "pairs_any_certified": len(anyone),
            "lattice_where_any": rate([bool(r.get("lattice_within")) for r in anyone]),
            "learned_where_any": rate([bool(r.get("learned_within")) for r in anyone]),
            "ira_where_any": rate([bool(r.get("ira_within")) for r in anyone]),
            "lattice_all_pairs": rate([bool(r.get("lattice_within")) for r in sel]),
            "learned_all_pairs": rate([bool(r.get("learned_within")) for r in sel]),
            "ira_all_pairs": rate([bool(r.get("ira_within")) for r in sel]),
            "learned_over_lattice_distance_median": float(np.median(ratio)) if ratio else math.nan,
            "ira_over_lattice_distance_median": float(np.median(ira_ratio)) if ira_ratio else math.nan,
            "lattice_time_median_s": float(np.median([r["lattice_time_s"] for r in sel])) if sel else math.nan,
            "learned_time_median_s": float(np.median([r["learned_time_s"] for r in sel])) if sel else math.nan,
            "ira_time_median_s": float(np.median([r["ira_time_s"] for r in sel if "ira_time_s" in r]))
            if any("ira_time_s" in r for r in sel) else math.nan,
            "lattice_dual_gap_median": float(np.median([r["lattice_gap"] for r in sel if r["lattice_certified"]]))
            if any(r["lattice_certified"] for r in sel) else math.nan,
        }

    out = {"all": block(rows)}
    for family in ALL_FAMILIES:
        out[family] = block([r for r in rows if r["family"] == family])
    out["by_delta"] = {str(d): block([r for r in rows if r["delta"] == d]) for d in sorted({r["delta"] for r in rows})}
    rescored_flags = [r["lattice_within"] for r in rows if r["lattice_certified"]]
    out["lattice_certified_rescored_within"] = rate(rescored_flags)
    why = {}
    for r in rows:
        if not r["lattice_certified"]:
            key = r["lattice_reason"].split(" has state risk")[0].split(" (")[0]
            why[key] = why.get(key, 0) + 1
    out["lattice_no_plan_reasons"] = why
    return out


def cost(sides, repeats: int) -> list[dict]:
    rows = []
    for side in sides:
        rng = np.random.default_rng([LATTICE_STREAM, 99, side])
        maze = random_maze((side, side), "rooms", rng, name=f"rooms-{side}")
        times, result = [], None
        for _ in range(repeats):
            result = plan_lattice(maze, COST_DELTA, sigma=SIGMA, radius=RADIUS, goal_radius=GOAL_RADIUS)
            times.append(result.plan.wall_time_s)
        rows.append({"side": side, "nodes": result.nodes, "moves": result.edges, "searches": result.searches,
                     "build_time_s": result.build_time_s, "search_time_s": result.search_time_s,
                     "per_search_s": result.search_time_s / max(result.searches, 1),
                     "time_median_s": statistics.median(times), "certified": result.plan.certified})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--maps-per-family", type=int, default=10)
    parser.add_argument("--sizes", type=int, nargs=2, default=[8, 32])
    parser.add_argument("--deltas", type=float, nargs="+", default=list(DELTAS))
    parser.add_argument("--policy", default="pretrained:RandomMaze-Point")
    parser.add_argument("--no-ira", action="store_true")
    parser.add_argument("--ira-time-limit", type=float, default=5.0)
    parser.add_argument("--cost-sides", type=int, nargs="+", default=[8, 16, 24, 32, 40, 64])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--large-per-family", type=int, default=2,
                        help="maps of each family at 40 x 40 (no max_steps given: the horizon follows the route)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    t_start = time.perf_counter()
    planner = Planner.from_spec(args.policy)
    rows = []
    for family, i, maze in held_out_maps(args.maps_per_family, tuple(args.sizes)):
        for d in args.deltas:
            row = {"family": family, "map_index": i, "shape": list(maze.shape), "delta": d,
                   "start": list(maze.start), "goal": list(maze.goal), "map": maze.to_ascii()}
            row |= run_lattice(maze, d)
            row |= run_learned(planner, maze, d)
            if not args.no_ira:
                row |= run_ira(maze, d, args.ira_time_limit)
            rows.append(row)
        print(f"[{time.perf_counter() - t_start:7.1f}s] {maze.name} {maze.shape}: lattice "
              f"{sum(r['lattice_certified'] for r in rows[-len(args.deltas):])}/{len(args.deltas)}, learned "
              f"{sum(r['learned_certified'] for r in rows[-len(args.deltas):])}/{len(args.deltas)}, IRA "
              f"{sum(r.get('ira_ok', False) for r in rows[-len(args.deltas):])}/{len(args.deltas)}",
              file=sys.stderr, flush=True)
    large = []
    for family, i, maze in held_out_maps(args.large_per_family, (LARGE_SIDE, LARGE_SIDE), stream=LARGE_STREAM):
        row = {"family": family, "map_index": i, "shape": list(maze.shape), "delta": LARGE_DELTA,
               "map": maze.to_ascii()}
        row |= run_lattice(maze, LARGE_DELTA) | run_learned(planner, maze, LARGE_DELTA)
        row["learned_horizon"] = planner.horizon()
        large.append(row)
        print(f"[{time.perf_counter() - t_start:7.1f}s] {maze.name} {maze.shape} at Delta {LARGE_DELTA}: lattice "
              f"{row['lattice_certified']}, learned {row['learned_certified']} ({row['learned_reason']})",
              file=sys.stderr, flush=True)
    summary = summarise(rows)
    s = summary["all"]
    trained = [f for f in ALL_FAMILIES if f in FAMILIES]
    result = {
        "command": " ".join(["python", "benchmarks/bench_lattice.py"] + sys.argv[1:]),
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "threads": args.threads},
        "measure": "state: paper-way 1 - prod(1 - r_b) over a plan's states, exact closed-form r_b, sigma 0.5",
        "policy": args.policy, "policy_trained_families": planner.meta.get("maze_families", trained),
        "policy_trained_sizes": planner.meta.get("maze_size"),
        "seed_stream": LATTICE_STREAM, "summary": summary, "cost": cost(args.cost_sides, args.repeats),
        "rows": rows, "wall_time_s": time.perf_counter() - t_start,
    }
    if large:
        where = [r for r in large if r["lattice_certified"]]
        result["large_maps"] = {
            "side": LARGE_SIDE, "delta": LARGE_DELTA, "maps": len(large),
            "lattice_certified": rate([r["lattice_certified"] for r in large]),
            "learned_where_lattice": rate([bool(r.get("learned_within")) for r in where]),
            "learned_step_limit_reached": sum("step limit reached" in r["learned_reason"] for r in large),
            "rows": large}
    speed = s["lattice_time_median_s"] / s["learned_time_median_s"]
    result["targets"] = {
        "lattice_plans_where_any_certified": {"target": ">= 0.99", "measured": s["lattice_where_any"],
                                              "met": s["lattice_where_any"]["rate"] >= 0.99},
        "lattice_certified_rescored_within": {"target": "every one", "measured": summary[
            "lattice_certified_rescored_within"], "met": summary["lattice_certified_rescored_within"]["rate"] == 1.0},
        "learned_certified_every_family": {
            "target": ">= 0.97 of the pairs in every family where a certified plan exists (any planner's)",
            "measured": {f: summary[f]["learned_where_any"]["rate"] for f in ALL_FAMILIES},
            "met": all(summary[f]["learned_where_any"]["rate"] >= 0.97 for f in ALL_FAMILIES)},
        "learned_distance_vs_lattice": {"target": "median <= 1.05",
                                        "measured": s["learned_over_lattice_distance_median"],
                                        "met": s["learned_over_lattice_distance_median"] <= 1.05},
        "learned_faster_than_lattice": {"target": ">= 10x (median planning time)", "measured": speed,
                                        "met": speed >= 10.0},
    }
    if large:
        big = result["large_maps"]["learned_where_lattice"]
        result["targets"]["large_maps_learned_where_lattice"] = {
            "target": f"{LARGE_SIDE} x {LARGE_SIDE} maps plan without an argument and certify where the lattice does",
            "measured": big, "met": big["n"] > 0 and big["k"] == big["n"]}
    finish(result, args.out)


if __name__ == "__main__":
    main()
