"""Calibration of trained runs, grouped by one config key: how the defaults and the advice in
``training/README.md`` were chosen.

    # the risk critic's target (results/risk_target_calibration.json)
    mjrisk train one_obstacle --out runs/rt-bootstrap
    mjrisk train one_obstacle --set risk_target=mc --out runs/rt-mc
    python benchmarks/calibrate_runs.py --key risk_target runs/rt-bootstrap runs/rt-mc \\
        --out results/risk_target_calibration.json

    # the risk penalty's weight (results/lambda_calibration.json): a sweep's trials, with closed-loop figures
    mjrisk sweep one_obstacle --grid lambda_er=10,30,100 --seeds 0-2 --out sweeps/lambda
    python benchmarks/calibrate_runs.py --key lambda_er sweeps/lambda --out results/lambda_calibration.json

A sweep folder (``mjrisk sweep``) stands for its trials' run folders; its own ``sweep.json`` already has the
exact-risk calibration per trial, and this adds the closed-loop and critic figures.

For each run, at Delta in {0.05, 0.10, ..., 0.40} from the scene's fixed start (mjrisk.experiments.evaluation):
the exact execution risk of the planned path, its distance, the closed-loop Monte Carlo risk (500 noisy
rollouts; swept, and at the reached states only), and the run's own risk critic at the start
(``critic_risk``). Runs are grouped by environment and the value of ``--key``; each group reports the
mean over its seeds, the Deltas where the mean exact risk exceeds Delta (violations), the (seed, Delta)
pairs where a seed's exact risk does, and the mean of risk / Delta.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from _report import output_file

from mjrisk._io import write_json
from mjrisk.experiments.evaluation import bound_summary, critic_risk, evaluate_policy
from mjrisk.experiments.reproduce import CALIBRATION_DELTAS as DELTAS
from mjrisk.experiments.sweep import SPEC_FILE
from mjrisk.learn.config import TrainConfig
from mjrisk.plan.planner import Planner

FIELDS = ("risk_exact", "risk", "risk_closed_loop", "risk_closed_loop_states", "distance", "success")


def measure(run: Path, config: TrainConfig, rollouts: int) -> dict[str, list[float]]:
    """One run's figures; the evaluation's noise is seeded by the run's seed, so seeds do not share it."""
    rows = evaluate_policy(Planner.load(run), DELTAS, repeats=1, rollouts=rollouts, seed=config.seed)
    out = {key: [r[key] for r in rows] for key in FIELDS}
    out["critic"] = critic_risk(run, DELTAS) if config.conditioned else [float("nan")] * len(DELTAS)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--key", required=True, help="the config key that tells the groups apart")
    parser.add_argument("--out", type=output_file, required=True)
    parser.add_argument("--rollouts", type=int, default=500)
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.key not in TrainConfig.__dataclass_fields__:
        parser.error(f"--key {args.key!r} is not a config key")
    groups: dict[tuple[str, object], list[tuple[Path, int, dict]]] = defaultdict(list)
    runs = []
    for path in args.runs:  # a sweep folder (mjrisk sweep) stands for its trials' run folders
        runs += sorted(p for p in (path / "trials").iterdir() if p.is_dir()) if (path / SPEC_FILE).is_file() \
            else [path]
    for run in runs:
        config = TrainConfig.load(run / "config.toml")
        groups[(config.env_id, getattr(config, args.key))].append((run, config.seed,
                                                                    measure(run, config, args.rollouts)))

    def order(item):  # numbers by value, anything else by name
        env_id, value = item[0]
        return env_id, isinstance(value, str), value if isinstance(value, (int, float)) else str(value)

    summary = []
    for (env_id, value), members in sorted(groups.items(), key=order):
        mean = {key: np.mean([m[key] for _, _, m in members], axis=0) for key in (*FIELDS, "critic")}
        exact = bound_summary([m["risk_exact"] for _, _, m in members], DELTAS)
        entry = {"env": env_id, args.key: value, "seeds": sorted(s for _, s, _ in members),
                 "runs": [{"run": str(r), "seed": s, **m} for r, s, m in members],
                 **{f"{key}_mean": mean[key].tolist() for key in mean},
                 "violations": exact["violations"], "pairs_over": sum(exact["violations_per_seed"]),
                 "closed_loop_violations": bound_summary([m["risk_closed_loop"] for _, _, m in members],
                                                         DELTAS)["violations"],
                 "mean_risk_over_delta": exact["mean_risk_over_delta"]}
        summary.append(entry)
        print(f"{env_id}, {args.key} = {value}, seeds {entry['seeds']}")
        print("  delta        " + " ".join(f"{d:6.2f}" for d in DELTAS))
        for key, label in (("risk_exact", "risk (exact)"), ("critic", "critic"),
                           ("risk_closed_loop", "closed loop"), ("risk_closed_loop_states", "  states only"),
                           ("distance", "distance")):
            print(f"  {label:12s} " + " ".join(f"{v:6.3f}" for v in mean[key]))
        print(f"  violations {entry['violations']}/{len(DELTAS)}, (seed, delta) pairs over "
              f"{entry['pairs_over']}/{len(DELTAS) * len(members)} "
              f"(closed loop {entry['closed_loop_violations']}/{len(DELTAS)}), "
              f"mean risk/delta {entry['mean_risk_over_delta']:.2f}")
    write_json({"key": args.key, "deltas": DELTAS, "groups": summary}, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
