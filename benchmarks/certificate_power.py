"""What a closed-loop test costs and how often it passes, by its stage grid (`training/README.md`).

    python benchmarks/certificate_power.py [--reps 2000] [--out results/certificate_power.json]

One try of the closed-loop certificate (:mod:`mjrisk.plan.certify`) whose executions touch a wall with probability
``p``, tested against ``delta`` on 500 executions and retested where :func:`mjrisk.plan.certify.retest_stage` names
a later stage: touches are drawn as binomials, stage by stage (cumulative), as the planner's rescue draws them.
For each ``(delta, p)``, the fraction of ``--reps`` tests that pass and their mean executions, under two rules:

- ``quadrupling``: stages 500, 2,000, 8,000, 16,000, each test at level ``0.05 / (8 x 4)`` (the rule before the
  eighth session: ``max_evals = 8`` tries);
- ``doubling``: stages 500, 1,000, ... 16,000, each test at ``0.05 / (6 x 6)`` (:func:`mjrisk.plan.certify.
  search_tries` counts 6 tries for the planner's closed-loop search).

Target: at every ``(delta, p)`` the doubling grid passes no less often (within 2 standard errors) and needs no
more executions on average.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _report import finish, output_file

from mjrisk.plan.certify import clopper_pearson_upper, retest_stage, rollout_stages, search_tries

RESULTS = Path(__file__).resolve().parent.parent / "results" / "certificate_power.json"
CASES = {0.05: (0.02, 0.03, 0.04), 0.1: (0.03, 0.05, 0.07, 0.081, 0.09), 0.2: (0.1, 0.15, 0.18)}


def grids(rollouts: int = 500, max_rollouts: int = 16000) -> dict[str, tuple[list[int], int]]:
    """``{rule: (stages, tries)}``: the planner's (rollout_stages, search_tries), and the rule before it."""
    quadrupling = [rollouts]
    while quadrupling[-1] < max_rollouts:
        quadrupling.append(min(4 * quadrupling[-1], max_rollouts))
    return {"quadrupling": (quadrupling, 8),
            "doubling": (rollout_stages(rollouts, max_rollouts), search_tries(0.1, max_evals=8, resolution=0.1 / 16))}


def one_try(p: float, delta: float, stages: list[int], level: float, rng: np.random.Generator) -> tuple[bool, int]:
    """One try's test: whether it passes, and the executions it ran."""
    touches, done = int(rng.binomial(stages[0], p)), stages[0]
    while clopper_pearson_upper(touches, done, level) > delta:
        total = retest_stage(touches, done, stages, delta, level)
        if total is None:
            return False, done
        touches, done = touches + int(rng.binomial(total - done, p)), total
    return True, done


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reps", type=int, default=2000)
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()
    if args.reps < 2:
        parser.error("--reps must be >= 2")
    rows, checks = [], []
    for delta, ps in CASES.items():
        for p in ps:
            row = {"delta": delta, "p": p}
            for name, (stages, tries) in grids().items():
                rng = np.random.default_rng([round(delta * 1000), round(p * 1000)])  # the same draws per rule
                level = 0.05 / (tries * len(stages))
                runs = [one_try(p, delta, stages, level, rng) for _ in range(args.reps)]
                passed = np.array([r[0] for r in runs], dtype=float)
                row[name] = {"stages": stages, "level": level, "pass": float(passed.mean()),
                             "pass_se": float(passed.std(ddof=1) / np.sqrt(args.reps)),
                             "mean_executions": float(np.mean([r[1] for r in runs]))}
            q, d = row["quadrupling"], row["doubling"]
            checks.append(d["pass"] >= q["pass"] - 2 * np.hypot(d["pass_se"], q["pass_se"])
                          and d["mean_executions"] <= q["mean_executions"])
            rows.append(row)
            print(f"delta {delta}, p {p}: quadrupling pass {q['pass']:.3f}, {q['mean_executions']:.0f} executions; "
                  f"doubling pass {d['pass']:.3f}, {d['mean_executions']:.0f} executions")
    result = {"command": f"python benchmarks/certificate_power.py --reps {args.reps}", "rows": rows,
              "targets": {"doubling passes as often with no more executions, every (delta, p)": {
                  "target": "all", "measured": f"{sum(checks)} of {len(checks)}", "met": all(checks)}}}
    finish(result, args.out)


if __name__ == "__main__":
    main()
