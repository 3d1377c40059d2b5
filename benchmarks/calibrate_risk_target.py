"""Compare the risk critic's targets by the calibration of the trained policies (how the default was chosen).

    mjrisk train one_obstacle --out runs/rt-bootstrap
    mjrisk train one_obstacle --set risk_target=mc --out runs/rt-mc
    python benchmarks/calibrate_risk_target.py runs/rt-bootstrap runs/rt-mc

For each run: plan from the fixed start at Delta in {0.05, 0.10, ..., 0.40}, score the path's exact execution
risk (mjrisk.evaluation.score_path), and report violations (risk > Delta), mean |risk - Delta| and the mean
achieved risk / Delta. Writes ``results/risk_target_calibration.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mjrisk._io import atomic_write_text
from mjrisk.config import TrainConfig
from mjrisk.evaluation import calibration
from mjrisk.planner import Planner

DELTAS = [round(0.05 * k, 2) for k in range(1, 9)]
RESULTS = Path(__file__).resolve().parent.parent / "results" / "risk_target_calibration.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    summary = []
    for run in args.runs:
        config = TrainConfig.load(run / "config.toml")
        rows = calibration(Planner.load(run), DELTAS)
        risk = np.array([r["risk"] for r in rows])
        delta = np.array(DELTAS)
        entry = {"run": str(run), "risk_target": config.risk_target, "seed": config.seed, "rows": rows,
                 "violations": int((risk > delta).sum()), "mean_abs_error": float(np.abs(risk - delta).mean()),
                 "mean_risk_over_delta": float((risk / delta).mean()),
                 "success": float(np.mean([r["success"] for r in rows]))}
        summary.append(entry)
        print(f"{run} (risk_target={config.risk_target}, seed {config.seed})")
        print("  delta  " + " ".join(f"{d:6.2f}" for d in DELTAS))
        print("  risk   " + " ".join(f"{r:6.3f}" for r in risk))
        print("  dist   " + " ".join(f"{r['distance']:6.2f}" for r in rows))
        print(f"  violations {entry['violations']}/8, mean |risk - delta| {entry['mean_abs_error']:.3f}, "
              f"mean risk/delta {entry['mean_risk_over_delta']:.2f}, success {entry['success']:.2f}")
    atomic_write_text(json.dumps({"deltas": DELTAS, "runs": summary}, indent=2) + "\n", args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
