"""Planning and evaluation speed, measured in one run.

    python benchmarks/bench_eval.py [--run RUN_DIR | --run pretrained:NAME] [--repeats 20] [--threads 1]

1. Planning time of a trained policy against IRA (the whole iterative MILP), at Delta 0.1 / 0.2 / 0.3 on
   OneObstacle: medians of ``--repeats`` after a warm-up, for the raw plan (one deterministic rollout to the
   goal) and the certified plans (``certify="state"``: exact state risk checked, conditioning searched where it
   fails; ``certify="closed_loop"``: 500 noisy closed-loop executions per try, timed for each of
   ``--noise-seeds`` seeds of its tests' noise: how many executions a close test needs before it passes depends
   on the noise drawn, so one seed can be lucky; the median over seeds is compared). Targets: raw at least 100x
   faster than IRA; certified state <= 20 ms and at least 10x faster than IRA; certified closed loop faster
   than IRA (each at every Delta, ratios from the same run).
2. Closed-loop Monte Carlo evaluation of 500 noisy rollouts (all advancing together), for the policy and for
   IRA's tracker. Target: under 1 s.
Writes ``results/bench_eval.json``. The default policy is the shipped ``pretrained:OneObstacle-Point`` (the
paper's config, seed 0): a certified plan's cost depends on how many tries its search needs, so a trained
policy is measured, not an untrained one.
"""

from __future__ import annotations

import argparse
import platform
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from _report import finish, output_file

import mjrisk  # noqa: F401
from mjrisk.experiments.evaluation import median_time
from mjrisk.plan.closed_loop import closed_loop_risk
from mjrisk.plan.ira import plan_ira
from mjrisk.plan.planner import Planner

RESULTS = Path(__file__).resolve().parent.parent / "results" / "bench_eval.json"
DELTAS = (0.1, 0.2, 0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", default="pretrained:OneObstacle-Point")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads (set deliberately)")
    parser.add_argument("--noise-seeds", type=int, default=5,
                        help="seeds of the closed-loop certificate's noise, each timed (median over them compared)")
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()
    for flag, value in (("--repeats", args.repeats), ("--noise-seeds", args.noise_seeds)):
        if value < 1:
            parser.error(f"{flag} must be >= 1, got {value}")
    torch.set_num_threads(args.threads)
    planner = Planner.from_spec(args.run)
    env = gym.make("mjrisk/OneObstacle-Point-v0").unwrapped
    rows = []
    for d in DELTAS:
        ira_s = median_time(lambda d=d: plan_ira(env.maze, d), max(3, args.repeats // 4))
        row = {"delta": d, "ira_plan_s": ira_s}
        for name, certify, repeats in (("raw", None, args.repeats), ("certified_state", "state", args.repeats)):
            plan = planner.plan(delta=d, certify=certify)
            t = median_time(lambda d=d, c=certify: planner.plan(delta=d, certify=c), repeats)
            row[name] = {"plan_s": t, "speedup_vs_ira": ira_s / t, "status": plan.status,
                         "tries": len(plan.trials), "conditioned_delta": plan.conditioned_delta,
                         "steps": len(plan.actions)}
        seeds = []
        for seed in range(args.noise_seeds):
            plan = planner.plan(delta=d, certify="closed_loop", seed=seed)
            t = median_time(lambda d=d, s=seed: planner.plan(delta=d, certify="closed_loop", seed=s),
                            max(3, args.repeats // 4))
            seeds.append({"seed": seed, "plan_s": t, "status": plan.status, "tries": len(plan.trials),
                          "executions": sum(tr.rollouts for tr in plan.trials),
                          "conditioned_delta": plan.conditioned_delta, "steps": len(plan.actions)})
        t = float(np.median([x["plan_s"] for x in seeds]))
        slowest = max(x["plan_s"] for x in seeds)
        row["certified_closed_loop"] = {
            "plan_s": t, "speedup_vs_ira": ira_s / t, "slowest_seed_plan_s": slowest,
            "slowest_seed_speedup_vs_ira": ira_s / slowest, "status": seeds[0]["status"],
            "tries": seeds[0]["tries"], "conditioned_delta": seeds[0]["conditioned_delta"],
            "steps": seeds[0]["steps"], "certified_seeds": sum(x["status"] == "certified" for x in seeds),
            "by_seed": seeds}
        rows.append(row)
    wp = plan_ira(env.maze, 0.2).waypoints
    goal = env.goal

    def policy_controller(idx, pos, theta, speed, step):
        obs = np.concatenate([pos, np.tile(goal, (len(pos), 1))], axis=1)
        return planner.act(obs, 0.2)

    def tracker(idx, pos, theta, speed, step):
        return np.clip(wp[min(step + 1, len(wp) - 1)] - pos, -1.0, 1.0)

    loop = {}
    for name, controller, steps in (("policy", policy_controller, 100), ("ira_tracker", tracker, len(wp) - 1)):
        rng = np.random.default_rng(0)
        loop[name] = median_time(lambda c=controller, s=steps, r=rng: closed_loop_risk(
            env.maze, c, start=env.maze.start, goal=goal, goal_radius=env.goal_radius, sigma=0.5, rollouts=500,
            max_steps=s, rng=r), 5)
    def worst(name, key):
        return min(r[name][key] for r in rows) if key.startswith("speedup") else max(r[name][key] for r in rows)

    raw, state, closed = (worst(n, "speedup_vs_ira") for n in ("raw", "certified_state", "certified_closed_loop"))
    state_ms = worst("certified_state", "plan_s") * 1e3
    # the closed-loop times include answers of "no certified plan": how many were certified
    certified, pairs = sum(r["certified_closed_loop"]["certified_seeds"] for r in rows), len(rows) * args.noise_seeds
    result = {
        "command": f"python benchmarks/bench_eval.py --repeats {args.repeats} --run {args.run} "
                   f"--threads {args.threads} --noise-seeds {args.noise_seeds}",
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
        "planning": rows, "closed_loop_500_rollouts_s": loop,
        "targets": {"raw_vs_ira_planning_speedup": {"target": ">= 100", "measured": round(raw, 1),
                                                    "met": raw >= 100},
                    "certified_state_plan_ms": {"target": "<= 20", "measured": round(state_ms, 2),
                                                "met": state_ms <= 20},
                    "certified_state_vs_ira_speedup": {"target": ">= 10", "measured": round(state, 1),
                                                       "met": state >= 10},
                    "certified_closed_loop_vs_ira_speedup": {"target": "> 1", "measured": round(closed, 2),
                                                             "met": closed > 1,
                                                             "certified": f"{certified} of {pairs} (Delta, seed)"},
                    "closed_loop_500_rollouts_s": {"target": "< 1", "measured": round(max(loop.values()), 3),
                                                   "met": max(loop.values()) < 1.0}},
    }
    for r in rows:
        cells = ", ".join(f"{n} {r[n]['plan_s'] * 1e3:.1f} ms ({r[n]['status']}, {r[n]['tries']} tries, "
                          f"{r[n]['speedup_vs_ira']:.1f}x)" for n in ("raw", "certified_state",
                                                                      "certified_closed_loop"))
        c = r["certified_closed_loop"]
        print(f"Delta {r['delta']}: IRA {r['ira_plan_s'] * 1e3:.0f} ms; {cells}; closed loop by seed "
              + ", ".join(f"{x['plan_s'] * 1e3:.0f} ms ({x['executions']} executions)" for x in c["by_seed"])
              + f"; slowest {c['slowest_seed_speedup_vs_ira']:.2f}x")
    for k, v in loop.items():
        print(f"closed loop, 500 rollouts, {k}: {v:.3f} s")
    finish(result, args.out)


if __name__ == "__main__":
    main()
