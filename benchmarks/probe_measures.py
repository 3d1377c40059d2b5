"""What the dual multipliers' probes measure, against how often they touch a wall (`training/README.md`).

    python benchmarks/probe_measures.py runs/two_rooms_dubins_swept_dual-seed1 [--probes 1000]
        [--deltas 0.05 0.1 0.2] [--out results/probe_measures.json]

Runs ``--probes`` probe episodes of a run's last agent (its checkpoint: the policy that the training's probes
run, from the fixed start with the training noise; the run folder is copied, never written) at each bound, and
reports for each:

- the probes' execution risk ``1 - prod(1 - r_t)`` (``dual_measure = "execution"``): mean and median;
- their first-touch sum (``dual_measure = "first_touch"``): mean and median;
- the fraction of probes that touched a wall, with its standard error: the closed-loop risk of the agent;
- the mean clipped relative error that the multipliers would see at ``dual_aim * Delta`` from the mean of
  ``k`` probes (``dual_probes = k``), bootstrapped from these probes, for k = 1, 4 and 8.

The target: the first-touch sum's mean is within 3 standard errors of the touch fraction (it is an unbiased
estimate of it where ``process_noise_std = risk_noise_std``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from _report import finish, output_file
from _runs import last_agent

from mjrisk.learn.trainer import evaluate_episode


def probe_rows(agent, norm, env, delta: float, probes: int, seed: int) -> np.ndarray:
    """``(probes, 3)``: each probe's execution risk, first-touch sum and whether it touched a wall."""
    rows = [evaluate_episode(agent, norm, env, delta, seed=seed + i) for i in range(probes)]
    return np.array([(r["eval_risk"], r["eval_first_touch"], r["eval_touched"]) for r in rows])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a run folder with checkpoint.pt (constraint = 'dual')")
    parser.add_argument("--probes", type=int, default=1000)
    parser.add_argument("--deltas", type=float, nargs="+", default=[0.05, 0.1, 0.2])
    parser.add_argument("--seed", type=int, default=7000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=output_file, default=Path("results/probe_measures.json"))
    args = parser.parse_args()
    if args.probes < 2:
        parser.error("--probes must be >= 2")
    if not (args.run / "checkpoint.pt").is_file():
        parser.error(f"{args.run} holds no checkpoint.pt")
    torch.set_num_threads(args.threads)
    with last_agent(args.run) as (config, trainer, env):
        rng = np.random.default_rng(0)
        rows, checks = [], []
        for delta in args.deltas:
            r = probe_rows(trainer.agent, trainer.norm, env, delta, args.probes, args.seed)
            execution, first_touch, touched = r.T
            aim = max(config.dual_aim * delta, 0.01)
            clipped = {}
            for k in (1, 4, 8):
                for name, values in (("execution", execution), ("first_touch", first_touch)):
                    means = rng.choice(values, size=(20_000, k)).mean(1)
                    clipped[f"{name}_k{k}"] = float(np.clip((means - aim) / aim, -1, 1).mean())
            se = float(touched.std(ddof=1) / np.sqrt(len(touched)))
            diff = first_touch - touched
            checks.append(abs(diff.mean()) <= 3 * diff.std(ddof=1) / np.sqrt(len(diff)))
            rows.append({"delta": delta, "aim": aim, "probes": args.probes,
                         "execution_mean": float(execution.mean()), "execution_median": float(np.median(execution)),
                         "first_touch_mean": float(first_touch.mean()),
                         "first_touch_median": float(np.median(first_touch)),
                         "touched": float(touched.mean()), "touched_se": se, "mean_clipped_error": clipped})
            print(f"delta {delta}: execution {execution.mean():.3f} (median {np.median(execution):.3f}), first touch "
                  f"{first_touch.mean():.3f} (median {np.median(first_touch):.3f}), touched {touched.mean():.3f} "
                  f"+- {se:.3f}; mean clipped error, 1 / 4 / 8 probes: execution "
                  + " / ".join(f"{clipped[f'execution_k{k}']:+.2f}" for k in (1, 4, 8)))
    command = [str(args.run), "--probes", str(args.probes), "--deltas", *map(str, args.deltas),
               "--seed", str(args.seed)]
    result = {"command": "python benchmarks/probe_measures.py " + " ".join(command),
              "run": str(args.run), "epoch": trainer.epoch, "rows": rows,
              "targets": {"first-touch sum's mean within 3 se of the touch fraction, every Delta": {
                  "target": "all", "measured": f"{sum(checks)} of {len(checks)}", "met": all(checks)}}}
    finish(result, args.out)


if __name__ == "__main__":
    main()
