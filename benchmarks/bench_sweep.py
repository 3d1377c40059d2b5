"""The cost of Ray: the same training runs through the reproduction's process pool and as Ray tasks, side by
side on this machine, and what the full studies would take on N nodes.

    python benchmarks/bench_sweep.py [--runs 4] [--epochs 20] [--workers 2]

Both sides train ``--runs`` OneObstacle runs (the paper's config, ``--epochs`` epochs each, seeds 0, 1, ...)
``--workers`` at a time with one torch thread each, into fresh folders:
``mjrisk.experiments.reproduce._train_all`` with a process pool of ``--workers`` (the default), then with
``ray="local"`` (a local Ray started with ``--workers`` CPUs, one task per run,
:func:`mjrisk.experiments.sweep.run_tasks`). The two must write the same ``progress.csv`` (checked); the wall
times give Ray's overhead. From the measured seconds per epoch per CPU, the estimate for the full
reproduction (every training task of ``mjrisk reproduce``) and the lambda_er x seeds study (3 x 3 runs of
``one_obstacle``) on ``N`` nodes of ``--workers`` CPUs: ``epochs x s/epoch / (N x CPUs)``, times Ray's measured
overhead ratio, and never less than the longest single run (runs are not split). Writes
``results/bench_sweep.json``.
"""

from __future__ import annotations

import argparse
import csv
import platform
import tempfile
import time
from pathlib import Path

from _report import finish, output_file

import mjrisk.experiments.reproduce as repro
from mjrisk.learn.trainer import DETERMINISTIC_FIELDS

RESULTS = Path(__file__).resolve().parent.parent / "results"


def _rows(run: Path) -> list[dict]:
    with open(run / "progress.csv", newline="") as f:
        return [{k: r[k] for k in DETERMINISTIC_FIELDS} for r in csv.DictReader(f)]


def _study_epochs() -> dict[str, tuple[int, int]]:
    """(total epochs, the longest run's epochs) of the full reproduction and of the lambda_er x seeds study."""
    budget = repro.FULL
    tasks = [(n, s) for n in ("one_obstacle", "two_rooms_dubins", "flytrap_big", "one_obstacle_lagrangian",
                              "two_rooms_dubins_lagrangian") for s in range(budget.seeds)]
    tasks += [(n, s) for n in ("one_obstacle_fixed_delta", "one_obstacle_sac") for s in range(budget.fig2_seeds)]
    epochs = [repro._config(n, s, budget, None).epochs for n, s in tasks]
    lam = [repro._config("one_obstacle", s, budget, None).epochs for s in range(3)] * 3
    return {"full reproduction": (sum(epochs), max(epochs)), "lambda_er x seeds (3 x 3)": (sum(lam), max(lam))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=output_file, default=RESULTS / "bench_sweep.json")
    args = parser.parse_args()
    budget = repro.Budget(True, 1, 1, {"one_obstacle": args.epochs}, 1, 20, 1)
    tasks = [("one_obstacle", s) for s in range(args.runs)]
    walls = {}
    with tempfile.TemporaryDirectory() as tmp:
        for side, ray in (("process pool", None), ("ray", "local")):
            folder = Path(tmp) / side.replace(" ", "_")
            t0 = time.perf_counter()
            runs = repro._train_all(tasks, folder, budget, repro.Stages(1), args.workers, ray)
            walls[side] = time.perf_counter() - t0
            print(f"{side}: {args.runs} runs x {args.epochs} epochs, {args.workers} at a time: {walls[side]:.1f} s")
            if side == "process pool":
                reference = [_rows(r) for r in runs]
            elif [_rows(r) for r in runs] != reference:
                raise SystemExit("Ray's runs differ from the process pool's: not a fair comparison")
    overhead = walls["ray"] / walls["process pool"]
    s_per_epoch_cpu = walls["process pool"] * args.workers / (args.runs * args.epochs)
    estimates = {}
    for study, (epochs, longest) in _study_epochs().items():
        estimates[study] = {"epochs": epochs, "longest_run_epochs": longest, "hours_on_n_nodes": {
            str(n): round(max(epochs * s_per_epoch_cpu / (n * args.workers), longest * s_per_epoch_cpu / 1)
                          * overhead / 3600, 2) for n in (1, 2, 4, 8)}}
    result = {
        "command": f"python benchmarks/bench_sweep.py --runs {args.runs} --epochs {args.epochs} "
                   f"--workers {args.workers}",
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
        "wall_s": {k: round(v, 2) for k, v in walls.items()},
        "ray_over_pool": round(overhead, 3),
        "seconds_per_epoch_per_cpu": round(s_per_epoch_cpu, 3),
        "estimates": estimates,
        "note": "estimates: epochs x s/epoch/CPU / (nodes x CPUs per node) x Ray's overhead ratio, at least the "
                "longest run; nodes like this machine, idle",
        "targets": {"ray_and_pool_write_the_same_progress": {"target": "equal", "measured": "equal", "met": True}},
    }
    print(f"Ray / process pool wall time: {overhead:.3f}; {s_per_epoch_cpu:.2f} s per epoch per CPU")
    for study, e in estimates.items():
        print(f"{study}: {e['epochs']} epochs; hours on 1/2/4/8 nodes: {e['hours_on_n_nodes']}")
    finish(result, args.out)


if __name__ == "__main__":
    main()
