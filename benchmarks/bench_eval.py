"""Planning and evaluation speed, measured in one run.

    python benchmarks/bench_eval.py [--run RUN_DIR] [--repeats 20]

1. Planning time of a trained policy (a full deterministic rollout to the goal) against IRA (the whole
   iterative MILP), at Delta 0.1 / 0.2 / 0.3 on OneObstacle: medians of ``--repeats`` after a warm-up.
   Target: the policy at least 100x faster.
2. Closed-loop Monte Carlo evaluation of 500 noisy rollouts (all advancing together), for the policy and for
   IRA's tracker. Target: under 1 s.
Writes ``results/bench_eval.json``. Without ``--run`` it trains ``one_obstacle`` briefly (an untrained-quality
policy has the same network, so the same planning cost per step; steps to the goal differ).
"""

from __future__ import annotations

import argparse
import platform
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
from _report import finish

import mjrisk  # noqa: F401
from mjrisk.closed_loop import closed_loop_risk
from mjrisk.evaluation import median_time
from mjrisk.ira import plan_ira
from mjrisk.planner import Planner

RESULTS = Path(__file__).resolve().parent.parent / "results" / "bench_eval.json"
DELTAS = (0.1, 0.2, 0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", type=Path, default=None)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    if args.run is None:
        from mjrisk.config import TrainConfig, resolve_config
        from mjrisk.trainer import Trainer

        args.run = Path(tempfile.mkdtemp()) / "run"
        Trainer(TrainConfig.load(resolve_config("one_obstacle"), ["epochs=20"]), args.run, quiet=True).train()
    planner = Planner.load(args.run)
    env = gym.make("mjrisk/OneObstacle-Point-v0").unwrapped
    rows = []
    for d in DELTAS:
        policy_s = median_time(lambda d=d: planner.plan(delta=d), args.repeats)
        ira_s = median_time(lambda d=d: plan_ira(env.maze, d), max(3, args.repeats // 4))
        rows.append({"delta": d, "policy_plan_s": policy_s, "ira_plan_s": ira_s, "speedup": ira_s / policy_s,
                     "policy_steps": len(planner.plan(delta=d).actions)})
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
    min_speedup = min(r["speedup"] for r in rows)
    result = {
        "command": f"python benchmarks/bench_eval.py --repeats {args.repeats}" + (f" --run {args.run}"),
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
        "planning": rows, "closed_loop_500_rollouts_s": loop,
        "targets": {"policy_vs_ira_planning_speedup": {"target": ">= 100", "measured": round(min_speedup, 1),
                                                        "met": min_speedup >= 100},
                    "closed_loop_500_rollouts_s": {"target": "< 1", "measured": round(max(loop.values()), 3),
                                                   "met": max(loop.values()) < 1.0}},
    }
    for r in rows:
        print(f"Delta {r['delta']}: policy {r['policy_plan_s'] * 1e3:.2f} ms ({r['policy_steps']} steps), "
              f"IRA {r['ira_plan_s'] * 1e3:.0f} ms, {r['speedup']:.0f}x")
    for k, v in loop.items():
        print(f"closed loop, 500 rollouts, {k}: {v:.3f} s")
    finish(result, args.out)


if __name__ == "__main__":
    main()
