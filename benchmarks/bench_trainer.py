"""Trainer speed, measured in one run against Stable-Baselines3's SAC as the reference.

    pip install -e ".[bench]" && python benchmarks/bench_trainer.py [--updates 300] [--repeats 3] [--skip-full-run]

1. Gradient updates per second at the paper's sizes (two hidden layers of 256, batch 256, OneObstacle-Point):
   this trainer's risk-conditioned SAC (twin Q + risk critic + policy + temperature), its plain SAC
   (``algo = "sac"``, like for like with SB3), and SB3's SAC; same torch thread count, interleaved repeats.
   Target: at least 3x SB3's rate.
2. The roofline of one risk-SAC update (``_roofline.py``): its FLOPs counted from the shapes of its matrix
   products, and the time those products alone take here at the measured fp32 (and bf16) rate of each shape.
   Target: the update reaches at least 50 % of it.
3. The wall time of the full ``training/one_obstacle.toml`` run (default threads). Target: at most 90 s.
4. Graceful under load: ``--load-epochs`` epochs of that config idle and beside one busy process (a Python busy
   loop), with the default (``threads = 0``, following the free CPUs) and with threads pinned to every CPU.
   Target: the default beside the busy process takes at most 2.5x its idle time.
Writes ``results/bench_trainer.json``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import torch
from _report import finish, output_file
from _roofline import roofline

import mjrisk
from mjrisk.config import TrainConfig, resolve_config
from mjrisk.cpu import usable_cpus
from mjrisk.trainer import Trainer

RESULTS = Path(__file__).resolve().parent.parent / "results" / "bench_trainer.json"


def _trainer(algo: str, threads: int, tmp: str) -> Trainer:
    overrides = [f"algo='{algo}'", f"threads={threads}", "epochs=1"] + (["lambda_er=0.0"] if algo == "sac" else [])
    trainer = Trainer(TrainConfig.load(resolve_config("one_obstacle"), overrides), Path(tmp) / "run", quiet=True)
    trainer._collect(1000)
    trainer._update(20)  # warm-up
    return trainer


def ours_updates_per_s(algo: str, updates: int, threads: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        trainer = _trainer(algo, threads, tmp)
        start = time.perf_counter()
        trainer._update(updates)
        return updates / (time.perf_counter() - start)


def update_roofline(threads: int) -> dict:
    """The matrix-product roofline of one risk-SAC update at the benchmark's sizes."""
    with tempfile.TemporaryDirectory() as tmp:
        trainer = _trainer("risk_sac", threads, tmp)
        return roofline(lambda: trainer._update(1))


def epochs_seconds(epochs: int, threads: int, busy: bool) -> float:
    """Wall time of ``epochs`` epochs of the OneObstacle config (training only), optionally beside a busy loop."""
    competitor = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    try:
        time.sleep(0.5 if busy else 0.0)
        config = TrainConfig.load(resolve_config("one_obstacle"), [f"epochs={epochs}", f"threads={threads}"])
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            Trainer(config, Path(tmp) / "run", quiet=True).train()
            return time.perf_counter() - start
    finally:
        if competitor is not None:
            competitor.kill()
            competitor.wait()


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
    parser.add_argument("--threads", type=int, default=usable_cpus(), help="torch threads of the update rates")
    parser.add_argument("--load-epochs", type=int, default=20, help="epochs of the load test (0: skip it)")
    parser.add_argument("--skip-full-run", action="store_true")
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()

    rates: dict[str, list[float]] = {"mjrisk risk_sac": [], "mjrisk sac": [], "sb3 SAC (reference)": []}
    for _ in range(args.repeats):
        rates["mjrisk risk_sac"].append(ours_updates_per_s("risk_sac", args.updates, args.threads))
        rates["mjrisk sac"].append(ours_updates_per_s("sac", args.updates, args.threads))
        rates["sb3 SAC (reference)"].append(sb3_updates_per_s(args.updates, args.threads))
    ref = statistics.median(rates["sb3 SAC (reference)"])
    rows = [{"trainer": k, "updates_per_s": statistics.median(v), "ratio_to_sb3": statistics.median(v) / ref,
             "repeats": [round(x, 1) for x in v]} for k, v in rates.items()]
    command = (f"python benchmarks/bench_trainer.py --updates {args.updates} --repeats {args.repeats} "
               f"--threads {args.threads} --load-epochs {args.load_epochs}"
               + (" --skip-full-run" if args.skip_full_run else ""))
    result = {
        "command": command,
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
                    "usable_cpus": usable_cpus(), "mkl_cbwr": os.environ.get("MKL_CBWR")},
        "versions": {"mjrisk": mjrisk.__version__, "torch": torch.__version__},
        "sizes": {"hidden": [256, 256], "batch": 256, "env": "mjrisk/OneObstacle-Point-v0", "threads": args.threads},
        "updates": rows,
    }
    ratio = rows[0]["ratio_to_sb3"]
    result["targets"] = {"risk_sac_updates_vs_sb3": {"target": ">= 3", "measured": round(ratio, 3),
                                                      "met": ratio >= 3}}
    for row in rows:
        print(f"{row['trainer']:<24} {row['updates_per_s']:>8.1f} updates/s  {row['ratio_to_sb3']:>5.2f}x SB3")

    roof = update_roofline(args.threads)
    ours = rows[0]["updates_per_s"]
    fraction = ours * roof["fp32_s"]  # (roofline seconds per update) / (measured seconds per update)
    result["roofline"] = {
        "gflop_per_update": round(roof["flops"] / 1e9, 4),
        "fp32_products_ms_per_update": round(roof["fp32_s"] * 1e3, 3),
        "bf16_products_ms_per_update": round(roof["bf16_s"] * 1e3, 3),
        "fp32_roofline_updates_per_s": round(1 / roof["fp32_s"], 1),
        "bf16_roofline_updates_per_s": round(1 / roof["bf16_s"], 1),
        "risk_sac_fraction_of_fp32_roofline": round(fraction, 3),
        "sb3_x3_vs_fp32_roofline": round(3 * ref * roof["fp32_s"], 3),
        "products": roof["products"],
    }
    result["targets"]["risk_sac_fraction_of_roofline"] = {"target": ">= 0.5", "measured": round(fraction, 3),
                                                          "met": fraction >= 0.5}
    print(f"roofline: {roof['flops'] / 1e9:.3f} GFLOP/update; products alone {roof['fp32_s'] * 1e3:.2f} ms fp32 "
          f"({1 / roof['fp32_s']:.0f} updates/s), {roof['bf16_s'] * 1e3:.2f} ms bf16; risk SAC reaches "
          f"{fraction:.0%} of the fp32 roofline; 3x SB3 would be {3 * ref * roof['fp32_s']:.2f} x the roofline rate")

    if not args.skip_full_run:
        config = TrainConfig.load(resolve_config("one_obstacle"))
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            Trainer(config, Path(tmp) / "run", quiet=True).train()
            seconds = time.perf_counter() - start
        result["full_one_obstacle_run_s"] = seconds
        result["targets"]["full_one_obstacle_run_s"] = {"target": "<= 90", "measured": round(seconds, 1),
                                                        "met": seconds <= 90}
        print(f"full training/one_obstacle.toml: {seconds:.1f} s")

    if args.load_epochs:
        cpus = usable_cpus()
        pinned = f"pinned{cpus}"
        load = {f"{name}_{state}_s": epochs_seconds(args.load_epochs, threads, state == "busy")
                for name, threads in (("auto", 0), (pinned, cpus)) for state in ("idle", "busy")}
        slowdown = load["auto_busy_s"] / load["auto_idle_s"]
        result["load"] = {"epochs": args.load_epochs, **{k: round(v, 2) for k, v in load.items()},
                          "auto_busy_over_idle": round(slowdown, 3),
                          "pinned_busy_over_idle": round(load[f"{pinned}_busy_s"] / load[f"{pinned}_idle_s"], 3)}
        result["targets"]["busy_over_idle_default_threads"] = {"target": "<= 2.5", "measured": round(slowdown, 3),
                                                               "met": slowdown <= 2.5}
        print("load: " + ", ".join(f"{k} {v:.1f}" for k, v in load.items()))
    finish(result, args.out)


if __name__ == "__main__":
    main()
