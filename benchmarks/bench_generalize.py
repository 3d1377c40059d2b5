"""Planning on maps that training never saw: a map-conditioned policy against IRA, on the same maps.

    python benchmarks/bench_generalize.py --policy RUN_DIR [--maps 200] [--deltas 0.05 0.1 0.2 0.3] [--threads 1]
        [--random-goal-policy RUN_DIR] [--out results/generalize.json]

1. Held-out maps: map seeds of a stream of their own (``default_rng([HELD_OUT, i])``), the training sizes and
   families (the policy's metadata), family ``i mod 3``. Where ``--policy`` is a run folder, the maps its
   training drew (every reset of its training, evaluation and probe environments, replayed from its seed) are
   listed, and a held-out map whose walls equal one of them is skipped and counted. On each map a random start
   and goal; a map is kept where IRA plans between them at some Delta (up to ``--pair-tries`` pairs a map, then
   the map is dropped and counted): the issue's "a random start and goal on each that IRA can plan between".
   IRA gets ``ceil(route length) + 3`` waypoints (10 to 24).
2. On every kept map and Delta: IRA, the learned planner's certified "state" plan and certified "closed_loop"
   plan. Every certified plan is re-scored by other code: the state plan's exact paper-way risk by
   :func:`mjrisk.experiments.evaluation.score_path` (<= Delta), the closed-loop plan on ``--rescore-rollouts``
   fresh noisy executions (within Delta + 2 se). IRA's plans are scored by the same code.
3. Zero shot on the shipped mazes at the paper's start and goal; beside the per-map policies where mjrisk ships
   one (OneObstacle-Point, OneObstacle-Point-dual).
4. With ``--random-goal-policy``: that OneObstacle policy (``random_goal = true``) at random (start, goal) pairs.

Rates come with 95 % Clopper-Pearson intervals, overall and per family. Distances run to where the path enters
the goal circle (one scorer), compared only between plans that keep their bound under the measure named.
Planning times: one call each, in the same run, torch at ``--threads``. Writes the JSON and a figure beside it.
"""

from __future__ import annotations

import argparse
import csv
import math
import platform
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
from mjrisk.plan.closed_loop import closed_loop_risk, waypoint_tracker
from mjrisk.plan.ira import plan_ira
from mjrisk.plan.planner import Planner
from mjrisk.sim.maze import MAPS, get_maze
from mjrisk.sim.mazegen import FAMILIES, random_maze, sample_start_goal
from mjrisk.sim.perception import Route

RESULTS = Path(__file__).resolve().parent.parent / "results" / "generalize.json"
HELD_OUT = 0x68656C64  # "held": the held-out maps' seed stream, used by nothing else
DELTAS = (0.05, 0.1, 0.2, 0.3)
#: The per-map pretrained policies a zero-shot plan is set beside, by vehicle and map.
PER_MAP = {"point": {"OneObstacle": ("OneObstacle-Point", "OneObstacle-Point-dual")},
           "dubins": {"TwoRooms": ("TwoRooms-Dubins", "TwoRooms-Dubins-dual")}}
NO_IRA = {"ira_ok": False, "ira_status": "not run: IRA plans for the point mass"}


def clopper_pearson(k: int, n: int, level: float = 0.95) -> list[float]:
    """The two-sided ``level`` interval of a binomial rate ``k / n``."""
    if n == 0:
        return [float("nan"), float("nan")]
    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return [lo, hi]


def rate(flags: list[bool]) -> dict:
    k, n = int(sum(flags)), len(flags)
    return {"rate": k / n if n else float("nan"), "k": k, "n": n, "ci95": clopper_pearson(k, n)}


# ---------------------------------------------------------------------- the maps training drew
def training_maps(run_dir: Path) -> set[bytes] | None:
    """The walls of every map the run's training drew, replayed from its seed: the training env's resets (one
    per finished episode, and the one running), the evaluation env's reset and the dual probes' resets. ``None``
    where ``run_dir`` is not a run folder."""
    from mjrisk.learn.config import TrainConfig
    from mjrisk.learn.trainer import make_env

    if not (run_dir / "config.toml").is_file() or not (run_dir / "progress.csv").is_file():
        return None
    config = TrainConfig.load(run_dir / "config.toml")
    epoch = Planner.load(run_dir).meta["epoch"]
    with open(run_dir / "progress.csv", newline="") as f:
        episodes = sum(int(r["train_episodes"]) for r in csv.DictReader(f) if int(r["epoch"]) <= epoch)
    seen: set[bytes] = set()

    def add(env) -> None:
        m = env.unwrapped.maze
        seen.add(bytes(m.shape) + m.walls.tobytes())

    env = make_env(config, train=True)
    add(env)  # the map it was made with
    env.reset(seed=config.seed)
    add(env)
    for _ in range(episodes + 1):
        env.reset()
        add(env)
    evaluation = make_env(config, train=False)
    evaluation.reset(seed=config.seed)
    add(evaluation)
    if config.constraint == "dual":  # mjrisk.learn.trainer.Trainer._dual_step's probe seeds
        probe = make_env(config.replace(random_start=False), train=True)
        for e in range(epoch):
            rng = np.random.default_rng([config.seed, e])
            rng.uniform(size=config.dual_bins)
            for s in rng.integers(2**32, size=config.dual_bins * config.dual_probes):
                probe.reset(seed=int(s))
                add(probe)
    return seen


# ---------------------------------------------------------------------- scoring
def ira_waypoints(maze, start, goal) -> int:
    route = Route(maze, goal).geodesic_one(*start)
    return int(min(max(math.ceil(route) + 3, 10), 24))


def score_ira(maze, start, goal, delta, *, goal_radius, sigma, radius, rollouts, seed):
    t0 = time.perf_counter()
    result = plan_ira(maze, delta, start=start, goal=goal, n_waypoints=ira_waypoints(maze, start, goal),
                      sigma=sigma, radius=radius, goal_radius=goal_radius, time_limit=5.0, max_iter=15)
    row = {"ira_status": result.status, "ira_time_s": time.perf_counter() - t0, "ira_ok": result.success}
    if not result.success:
        return row
    wp = result.waypoints
    s = score_path(maze, wp, goal=goal, goal_radius=goal_radius, sigma=sigma, radius=radius)
    cl = closed_loop_risk(maze, waypoint_tracker(wp), start=start, goal=goal, goal_radius=goal_radius, sigma=sigma,
                          radius=radius, rollouts=rollouts, rng=np.random.default_rng([seed, 1]))
    return row | {"ira_distance": s["distance"], "ira_risk_state": s["risk"], "ira_success": s["success"],
                  "ira_risk_closed_loop": cl["risk_closed_loop"], "ira_risk_closed_loop_se": cl["risk_closed_loop_se"]}


def score_learned(planner, maze, start, goal, delta, *, rollouts, seed, closed_loop=True):
    """The certified state and closed-loop plans on ``maze``, each re-scored by other code."""
    env = planner._planning_env()
    sigma, radius, goal_radius = float(planner.meta["risk_noise_std"]), env.scene.radius, env.goal_radius
    raw = planner.plan(start=start, goal=goal, delta=delta, certify=None, maze=maze)  # the policy alone
    s = score_path(maze, raw.positions, goal=goal, goal_radius=goal_radius, sigma=sigma, radius=radius)
    row = {"raw_risk_state": s["risk"], "raw_success": s["success"],
           "raw_within": s["success"] == 1.0 and s["risk"] <= delta}
    for certify in ("state", "closed_loop") if closed_loop else ("state",):
        t0 = time.perf_counter()
        plan = planner.plan(start=start, goal=goal, delta=delta, certify=certify, maze=maze)
        key = "state" if certify == "state" else "cl"
        row |= {f"{key}_time_s": time.perf_counter() - t0, f"{key}_certified": plan.certified,
                f"{key}_reason": plan.reason}
        if not plan.certified:
            continue
        s = score_path(maze, plan.positions, goal=goal, goal_radius=goal_radius, sigma=sigma, radius=radius)
        row |= {f"{key}_distance": s["distance"], f"{key}_risk_state": s["risk"], f"{key}_success": s["success"]}
        if certify == "closed_loop":
            cl = closed_loop_risk(maze, planner.executor(plan, rollouts=rollouts), start=start, goal=goal,
                                  goal_radius=goal_radius, sigma=sigma, vehicle=env.vehicle.name, radius=radius,
                                  rollouts=rollouts, rng=np.random.default_rng([seed, 2]))
            row |= {"cl_rescored": cl["risk_closed_loop"], "cl_rescored_se": cl["risk_closed_loop_se"],
                    "cl_within": cl["risk_closed_loop"] <= delta + 2 * cl["risk_closed_loop_se"]}
        else:
            row["state_within"] = s["risk"] <= delta and s["success"] == 1.0
    return row


# ---------------------------------------------------------------------- the study
def held_out(planner, args, seen: set[bytes] | None, log):
    """Held-out maps with a start and goal IRA plans between, and what was skipped on the way. For the car, which
    IRA does not plan for, every held-out map with its own start and goal."""
    sizes = planner.meta.get("maze_size", [8, 12])
    families = planner.meta.get("maze_families", list(FAMILIES))
    env = planner._planning_env()
    kept, skipped = [], {"seen_in_training": 0, "ira_plans_no_pair": 0}
    i = args.first_seed
    while len(kept) < args.maps and i < args.first_seed + args.max_draws:
        rng = np.random.default_rng([HELD_OUT, i])
        family = families[i % len(families)]
        shape = tuple(int(rng.integers(sizes[0], sizes[1] + 1)) for _ in range(2))
        maze = random_maze(shape, family, rng, name=f"{family}-{i}")
        i += 1
        if seen is not None and bytes(maze.shape) + maze.walls.tobytes() in seen:
            skipped["seen_in_training"] += 1
            continue
        pair, ira_rows = (maze.start, maze.goal), None
        if env.vehicle.name != "point":
            kept.append((i - 1, family, maze, pair, {d: dict(NO_IRA) for d in args.deltas}))
            continue
        for _ in range(args.pair_tries):
            rows = {d: score_ira(maze, *pair, d, goal_radius=env.goal_radius, sigma=0.5, radius=env.scene.radius,
                                 rollouts=args.rollouts, seed=i) for d in args.deltas}
            if any(r["ira_ok"] for r in rows.values()):
                ira_rows = rows
                break
            pair = sample_start_goal(maze, rng, radius=env.scene.radius)
        if ira_rows is None:
            skipped["ira_plans_no_pair"] += 1
            continue
        kept.append((i - 1, family, maze, pair, ira_rows))
        log(f"map {len(kept)}/{args.maps}: {maze.name} {maze.shape}, IRA plans at "
            f"{sum(r['ira_ok'] for r in ira_rows.values())} of {len(args.deltas)} bounds")
    return kept, skipped | {"drawn": i - args.first_seed}


def summarise(rows: list[dict], deltas) -> dict:
    """Rates (where IRA finds a plan, and on every kept pair), distance ratios and planning times."""
    def block(sel):
        ira = [r for r in sel if r["ira_ok"]]
        out = {"pairs": len(sel), "ira_plans": len(ira), "raw_within_all_pairs": rate([r["raw_within"] for r in sel]),
               "state_certified_where_ira_plans": rate([r["state_certified"] for r in ira]),
               "cl_certified_where_ira_plans": rate([r.get("cl_certified", False) for r in ira]),
               "state_certified_all_pairs": rate([r["state_certified"] for r in sel]),
               "cl_certified_all_pairs": rate([r.get("cl_certified", False) for r in sel])}
        return out

    summary = {"all": block(rows)}
    for fam in FAMILIES:
        sel = [r for r in rows if r["family"] == fam]
        if sel:
            summary[fam] = block(sel)
    summary["by_delta"] = {str(d): block([r for r in rows if r["delta"] == d]) for d in deltas}
    both = [r for r in rows if r["ira_ok"] and r["state_certified"]]
    ratio = [r["state_distance"] / r["ira_distance"] for r in both]
    ira_keeps_cl = [r for r in rows if r["ira_ok"] and r.get("cl_certified")
                    and r["ira_risk_closed_loop"] <= r["delta"] + 2 * r["ira_risk_closed_loop_se"]]
    ratio_cl = [r["cl_distance"] / r["ira_distance"] for r in ira_keeps_cl]
    summary["distance_ratio_state"] = {"median": float(np.median(ratio)) if ratio else float("nan"), "n": len(ratio)}
    summary["distance_ratio_closed_loop"] = {"median": float(np.median(ratio_cl)) if ratio_cl else float("nan"),
                                             "n": len(ratio_cl), "where": "IRA within Delta + 2 se in closed loop"}
    timed = [r for r in rows if r["ira_ok"]]
    t_ira = float(np.median([r["ira_time_s"] for r in timed])) if timed else float("nan")
    t_state = float(np.median([r["state_time_s"] for r in timed])) if timed else float("nan")
    summary["planning_time"] = {"ira_median_s": t_ira, "state_median_s": t_state, "ira_over_state": t_ira / t_state,
                                "pairs": len(timed)}
    cert_state = [r for r in rows if r["state_certified"]]
    cert_cl = [r for r in rows if r.get("cl_certified")]
    summary["rescored"] = {"state_within": rate([r["state_within"] for r in cert_state]),
                           "cl_within_2se": rate([r["cl_within"] for r in cert_cl])}
    return summary


def zero_shot(planner, args, log) -> list[dict]:
    rows = []
    for name in MAPS:
        maze = get_maze(name)
        for d in args.deltas:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a map outside the trained sizes (FlyTrapBig) is warned of
                row = {"maze": name, "delta": d, **score_learned(planner, maze, maze.start, maze.goal, d,
                                                                 rollouts=args.rollouts, seed=7)}
            env = planner._planning_env()
            row |= score_ira(maze, maze.start, maze.goal, d, goal_radius=env.goal_radius, sigma=0.5,
                             radius=env.scene.radius, rollouts=args.rollouts, seed=7) \
                if env.vehicle.name == "point" else dict(NO_IRA)
            for per_map in PER_MAP[env.vehicle.name].get(name, ()):
                p = Planner.pretrained(per_map)
                plan = p.plan(delta=d)
                s = score_path(maze, plan.positions, goal=maze.goal, goal_radius=p._planning_env().goal_radius)
                row[f"per_map_{per_map}"] = s["distance"] if plan.certified else float("nan")
            rows.append(row)
            log(f"zero shot {name} Delta {d}: state {row['state_certified']}, closed loop {row['cl_certified']}")
    return rows


def random_goals(path: str, general, args) -> dict:
    """Random (start, goal) pairs on OneObstacle: the ``random_goal`` policy of ``path`` and, on the same pairs,
    the map-conditioned ``general`` planner, each certified plan re-scored; and whether IRA plans there."""
    planner = Planner.from_spec(path)
    env = planner._planning_env()
    rng = np.random.default_rng([HELD_OUT, 1])
    flags, general_flags, ira_flags, reasons = [], [], [], {}
    for _ in range(args.goal_pairs):
        start, goal = sample_start_goal(env.maze, rng, radius=env.scene.radius)
        for d in args.deltas:
            for who, p, out in ((path, planner, flags), ("general", general, general_flags)):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    plan = p.plan(start=start, goal=goal, delta=d, **({"maze": env.maze} if p is general else {}))
                s = score_path(env.maze, plan.positions, goal=goal, goal_radius=env.goal_radius)
                out.append(plan.certified and s["risk"] <= d)
                if not plan.certified:
                    why = plan.reason.split(" at ")[0]
                    reasons.setdefault(who, {}).setdefault(why, 0)
                    reasons[who][why] += 1
            ira_flags.append(plan_ira(env.maze, d, start=start, goal=goal, n_waypoints=ira_waypoints(
                env.maze, start, goal), time_limit=5.0, max_iter=15).success)
    return {"policy": path, "pairs": args.goal_pairs, "deltas": list(args.deltas),
            "certified_and_rescored": rate(flags), "map_conditioned_certified_and_rescored": rate(general_flags),
            "ira_plans": rate(ira_flags), "why_not_certified": reasons}


def figure(rows, summary, deltas, out: Path) -> None:
    """Left: by Delta and family, the certified rates on every kept pair (state solid, closed loop dashed) and
    the rate at which IRA plans (black); where IRA plans, every rate is in the JSON. Right: the distance ratio."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for fam, marker in zip(FAMILIES, ("o", "s", "^")):
        sel = [r for r in rows if r["family"] == fam]
        if not sel:
            continue

        def by_delta(key, sel=sel):
            return [np.mean([bool(r.get(key, False)) for r in sel if r["delta"] == d]) for d in deltas]
        n = len({r["map_seed"] for r in sel})
        a.plot(deltas, by_delta("state_certified"), "-", color="C0", marker=marker, label=f"{fam} ({n} maps), state")
        a.plot(deltas, by_delta("cl_certified"), "--", color="C1", marker=marker, label=f"{fam}, closed loop")
        a.plot(deltas, by_delta("ira_ok"), ":", color="k", marker=marker, label=f"{fam}, IRA plans")
    a.set(xlabel="Delta", ylabel="rate on every kept (map, Delta) pair", ylim=(0, 1.05),
          title="held-out maps: certified learned plans, and IRA")
    a.legend(fontsize=6, loc="lower right")
    ratio = [r["state_distance"] / r["ira_distance"] for r in rows if r["ira_ok"] and r["state_certified"]]
    if ratio:
        b.hist(ratio, bins=30, color="C0")
        b.axvline(1.0, color="k", lw=1)
        b.axvline(float(np.median(ratio)), color="C3", lw=1, label=f"median {np.median(ratio):.3f}")
        b.legend()
    b.set(xlabel="certified state plan distance / IRA's (same map and Delta)", ylabel="(map, Delta) pairs",
          title="distance where both plan")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def held_out_targets(s: dict) -> dict:
    """The issue's targets on the held-out maps, from :func:`summarise`'s summary ``s``."""
    return {
        "state_certified_where_ira_plans": {"target": ">= 0.90",
                                            "measured": s["all"]["state_certified_where_ira_plans"],
                                            "met": s["all"]["state_certified_where_ira_plans"]["rate"] >= 0.90},
        "cl_certified_where_ira_plans": {"target": ">= 0.75", "measured": s["all"]["cl_certified_where_ira_plans"],
                                         "met": s["all"]["cl_certified_where_ira_plans"]["rate"] >= 0.75},
        "rescored_within": {"target": "every certified plan", "measured": s["rescored"],
                            "met": s["rescored"]["state_within"]["k"] == s["rescored"]["state_within"]["n"]
                            and s["rescored"]["cl_within_2se"]["k"] == s["rescored"]["cl_within_2se"]["n"]},
        "distance_ratio_state": {"target": "median <= 1.0", "measured": s["distance_ratio_state"],
                                 "met": s["distance_ratio_state"]["median"] <= 1.0},
        "planning_time": {"target": "IRA / certified state >= 10 (medians)", "measured": s["planning_time"],
                          "met": s["planning_time"]["ira_over_state"] >= 10.0},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", required=True, help="a map-conditioned run folder, policy.pt or pretrained:NAME")
    parser.add_argument("--maps", type=int, default=200)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--max-draws", type=int, default=2000, help="held-out maps drawn at most")
    parser.add_argument("--pair-tries", type=int, default=3)
    parser.add_argument("--deltas", type=float, nargs="+", default=list(DELTAS))
    parser.add_argument("--rollouts", type=int, default=500, help="closed-loop executions of each re-score")
    parser.add_argument("--random-goal-policy", default=None)
    parser.add_argument("--goal-pairs", type=int, default=50)
    parser.add_argument("--no-zero-shot", action="store_true")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    t_start = time.perf_counter()

    def log(text: str) -> None:
        print(f"[{time.perf_counter() - t_start:7.1f}s] {text}", file=sys.stderr, flush=True)

    planner = Planner.from_spec(args.policy)
    if not planner.map_conditioned:
        parser.error(f"--policy {args.policy}: not a map-conditioned policy ({planner.env_id})")
    seen = None
    if args.maps and not args.policy.startswith("pretrained:"):
        seen = training_maps(Path(args.policy))
        log(f"training drew {len(seen) if seen is not None else 'an unknown number of'} distinct maps")
    kept, skipped = held_out(planner, args, seen, log) if args.maps else ([], {})
    rows = []
    for n, (i, family, maze, (start, goal), ira_rows) in enumerate(kept):
        for d in args.deltas:
            row = {"map_seed": i, "family": family, "shape": list(maze.shape), "delta": d, "start": list(start),
                   "goal": list(goal), **ira_rows[d]}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                row |= score_learned(planner, maze, start, goal, d, rollouts=args.rollouts, seed=i)
            rows.append(row)
        if (n + 1) % 10 == 0:
            log(f"planned on {n + 1} of {len(kept)} maps")
    summary = summarise(rows, args.deltas) if rows else None
    result = {
        "command": " ".join(["python", "benchmarks/bench_generalize.py"] + sys.argv[1:]),
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "threads": args.threads},
        "policy": args.policy, "policy_meta": {k: planner.meta[k] for k in ("env_id", "epoch", "maze_size")
                                               if k in planner.meta},
        "measures": {"state": "paper-way 1 - prod(1 - r_b) over the plan's states, exact closed-form r_b",
                     "closed_loop": "fraction of noisy executions (noise 0.5 per axis and step) whose swept disc "
                                    "touches a wall anywhere on the way"},
        "held_out": {"seed_stream": HELD_OUT, "kept_maps": len(kept), **skipped,
                     "training_maps_replayed": None if seen is None else len(seen)},
        "summary": summary, "rows": rows,
    }
    if not args.no_zero_shot:
        result["zero_shot"] = zero_shot(planner, args, log)
    if args.random_goal_policy:
        result["random_goals"] = random_goals(args.random_goal_policy, planner, args)
    result["targets"] = {} if summary is None else held_out_targets(summary)
    if "zero_shot" in result:
        zs = result["zero_shot"]
        result["targets"]["zero_shot"] = {"target": "certified (state) at every shipped maze and Delta",
                                          "measured": rate([r["state_certified"] for r in zs]),
                                          "met": all(r["state_certified"] for r in zs)}
        for name, policies in PER_MAP[planner.vehicle].items():  # certified state distances, where both certified
            for per_map in policies:
                ratios = [r["state_distance"] / r[f"per_map_{per_map}"] for r in zs
                          if r["maze"] == name and r["state_certified"] and r[f"per_map_{per_map}"] == r[
                              f"per_map_{per_map}"]]
                worst = max(ratios) if ratios else float("nan")
                result["targets"][f"zero_shot_distance_vs_{per_map}"] = {
                    "target": f"<= 1.05 at every Delta ({name}, certified state plans)",
                    "measured": {"ratios": ratios, "worst": worst}, "met": bool(ratios) and worst <= 1.05}
    if summary is not None and planner.vehicle != "point":  # the car: no IRA to compare with
        car = summary["all"]["state_certified_all_pairs"]
        result["targets"] = {"car_state_certified_all_pairs": {"target": ">= 0.80", "measured": car,
                                                               "met": car["rate"] >= 0.80},
                             **{k: v for k, v in result["targets"].items() if not k.endswith("where_ira_plans")
                                and k not in ("distance_ratio_state", "planning_time")}}
    if "random_goals" in result:
        for key in ("certified_and_rescored", "map_conditioned_certified_and_rescored"):
            rg = result["random_goals"][key]
            result["targets"][f"random_goals_{key}"] = {"target": ">= 0.95", "measured": rg, "met": rg["rate"] >= 0.95}
    result["wall_time_s"] = time.perf_counter() - t_start
    if rows:
        figure(rows, summary, args.deltas, args.out.with_suffix(".png"))
    finish(result, args.out)


if __name__ == "__main__":
    main()
