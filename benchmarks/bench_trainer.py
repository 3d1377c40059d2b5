"""Trainer speed, measured in one run against Stable-Baselines3's SAC as the reference.

    pip install -e ".[bench]" && python benchmarks/bench_trainer.py [--updates 300] [--repeats 3] [--skip-full-run]

1. Gradient updates per second at the paper's sizes (two hidden layers of 256, batch 256, OneObstacle-Point):
   this trainer's risk-conditioned SAC (twin Q + risk critic + policy + temperature), its plain SAC
   (``algo = "sac"``, like for like with SB3), and SB3's SAC; same torch thread count, interleaved repeats.
   Target: at least 3x SB3's rate.
2. The wall time of the full ``training/one_obstacle.toml`` run. Target: under 3 minutes.
Writes ``results/bench_trainer.json``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import torch
from _report import finish

import mjrisk
from mjrisk.config import TrainConfig, resolve_config
from mjrisk.trainer import Trainer

RESULTS = Path(__file__).resolve().parent.parent / "results" / "bench_trainer.json"


def ours_updates_per_s(algo: str, updates: int, threads: int) -> float:
    overrides = [f"algo='{algo}'", f"threads={threads}", "epochs=1"] + (["lambda_er=0.0"] if algo == "sac" else [])
    config = TrainConfig.load(resolve_config("one_obstacle"), overrides)
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(config, Path(tmp) / "run", quiet=True)
        trainer._collect(1000)
        trainer._update(20)  # warm-up
        start = time.perf_counter()
        trainer._update(updates)
        return updates / (time.perf_counter() - start)


def sb3_updates_per_s(updates: int, threads: int) -> float:
    from stable_baselines3 import SAC

    torch.set_num_threads(threads)
    env = gym.make("mjrisk/OneObstacle-Point-v0", random_start=True)
    model = SAC("MlpPolicy", env, batch_size=256, learning_starts=100, buffer_size=100_000, learning_rate=3e-4,
                policy_kwargs={"net_arch": [256, 256]}, device="cpu", seed=0, verbose=0)
    model.learn(1000)
    model.train(gradient_steps=20, batch_size=256)  # warm-up
    start = time.perf_counter()
    model.train(gradient_steps=updates, batch_size=256)
    return updates / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=TrainConfig().threads)
    parser.add_argument("--skip-full-run", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()

    rates: dict[str, list[float]] = {"mjrisk risk_sac": [], "mjrisk sac": [], "sb3 SAC (reference)": []}
    for _ in range(args.repeats):
        rates["mjrisk risk_sac"].append(ours_updates_per_s("risk_sac", args.updates, args.threads))
        rates["mjrisk sac"].append(ours_updates_per_s("sac", args.updates, args.threads))
        rates["sb3 SAC (reference)"].append(sb3_updates_per_s(args.updates, args.threads))
    ref = statistics.median(rates["sb3 SAC (reference)"])
    rows = [{"trainer": k, "updates_per_s": statistics.median(v), "ratio_to_sb3": statistics.median(v) / ref,
             "repeats": [round(x, 1) for x in v]} for k, v in rates.items()]
    result = {
        "command": f"python benchmarks/bench_trainer.py --updates {args.updates} --repeats {args.repeats} "
                   f"--threads {args.threads}" + (" --skip-full-run" if args.skip_full_run else ""),
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
        "versions": {"mjrisk": mjrisk.__version__, "torch": torch.__version__},
        "sizes": {"hidden": [256, 256], "batch": 256, "env": "mjrisk/OneObstacle-Point-v0", "threads": args.threads},
        "updates": rows,
    }
    ratio = rows[0]["ratio_to_sb3"]
    result["targets"] = {"risk_sac_updates_vs_sb3": {"target": ">= 3", "measured": round(ratio, 3),
                                                      "met": ratio >= 3}}
    for row in rows:
        print(f"{row['trainer']:<24} {row['updates_per_s']:>8.1f} updates/s  {row['ratio_to_sb3']:>5.2f}x SB3")
    if not args.skip_full_run:
        config = TrainConfig.load(resolve_config("one_obstacle"), [f"threads={args.threads}"])
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            Trainer(config, Path(tmp) / "run", quiet=True).train()
            seconds = time.perf_counter() - start
        result["full_one_obstacle_run_s"] = seconds
        result["targets"]["full_one_obstacle_run_s"] = {"target": "< 180", "measured": round(seconds, 1),
                                                        "met": seconds < 180}
        print(f"full training/one_obstacle.toml: {seconds:.1f} s")
    finish(result, args.out)


if __name__ == "__main__":
    main()
