"""Trainer throughput, measured in one run against SBX's SAC (JAX, XLA on the CPU) and SB3's SAC (torch).

    pip install -e ".[bench]" && python benchmarks/bench_trainer.py [--repeats 3] [--skip-full-run]

Every trainer runs the same sizes (two hidden layers of 256, batch 256, one gradient update per environment
step) on the same env (``mjrisk/OneObstacle-Point-v0``, random starts).

1. **Steady-state training rate** (environment steps + updates per second): the wall time of a 3,000-step run
   minus that of a 1,000-step run, so start-up and JIT compilation drop out. mjrisk's risk SAC (the paper's
   config: twin Q + risk critic + policy + temperature) and its plain SAC (``algo = "sac"``, like for like with
   the others) run their whole epoch loop (100 steps, 100 updates, then 3 evaluation episodes: work the others
   do not do); SB3 and SBX run ``learn()``. Targets: risk SAC >= SBX's rate; plain SAC >= 1.2x SBX's.
2. **Updates alone** (updates per second on a filled buffer): mjrisk's update, SB3's ``train(gradient_steps=1)``
   and SBX's ``train(gradient_steps=1)`` called once per update, as their training loops call them. A diagnostic,
   with the matrix-product roofline of one risk-SAC update (``_roofline.py``).
3. **Beside one busy process** (a Python busy loop): the steady-state rate of mjrisk's risk SAC with the default
   threads (``threads = 0``: following the free CPUs), and SBX's. Target: mjrisk's time at most 1.5x its idle time.
4. **The paper's full OneObstacle run** (``training/one_obstacle.toml``, 200 epochs, default threads). Target:
   at most 150 s.

Repeats are interleaved (mjrisk, SB3, SBX, mjrisk, ...) so that a noisy neighbour hits every trainer alike; the
median is reported. torch runs at ``--threads`` (default: the usable CPUs); XLA picks its own threads (all CPUs).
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
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import torch
from _report import finish, output_file
from _roofline import roofline

import mjrisk
from mjrisk.learn.config import TrainConfig, resolve_config
from mjrisk.learn.cpu import usable_cpus
from mjrisk.learn.trainer import Trainer

RESULTS = Path(__file__).resolve().parent.parent / "results" / "bench_trainer.json"
ENV_ID = "mjrisk/OneObstacle-Point-v0"
SHORT, LONG = 1000, 3000
SIZES = {"batch_size": 256, "learning_starts": 100, "buffer_size": 100_000, "learning_rate": 3e-4}


# ---------------------------------------------------------------------- one run of N environment steps
def mjrisk_config(algo: str, threads: int, steps: int) -> TrainConfig:
    overrides = [f"algo='{algo}'", f"threads={threads}", f"epochs={steps // 100}", "steps_per_epoch=100",
                 "updates_per_epoch=100", "warmup_steps=100"] + (["lambda_er=0.0"] if algo == "sac" else [])
    return TrainConfig.load(resolve_config("one_obstacle"), overrides)


def mjrisk_run(algo: str, threads: int) -> Callable[[int], None]:
    def run(steps: int) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            Trainer(mjrisk_config(algo, threads, steps), Path(tmp) / "run", quiet=True).train()
    return run


def _baseline(library: str):
    if library == "sbx":
        from sbx import SAC
    else:
        from stable_baselines3 import SAC
    env = gym.make(ENV_ID, random_start=True)
    kwargs = {} if library == "sbx" else {"device": "cpu"}
    return SAC("MlpPolicy", env, policy_kwargs={"net_arch": [256, 256]}, seed=0, verbose=0, **SIZES, **kwargs)


def baseline_run(library: str, threads: int) -> Callable[[int], None]:
    def run(steps: int) -> None:
        torch.set_num_threads(threads)
        _baseline(library).learn(steps)
    return run


def steady_rate(run: Callable[[int], None]) -> float:
    """Environment steps (each with one update) per second between a SHORT and a LONG run."""
    start = time.perf_counter()
    run(SHORT)
    short = time.perf_counter() - start
    start = time.perf_counter()
    run(LONG)
    return (LONG - SHORT) / (time.perf_counter() - start - short)


# ---------------------------------------------------------------------- updates alone
def mjrisk_updates_per_s(algo: str, updates: int, threads: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(mjrisk_config(algo, threads, 100), Path(tmp) / "run", quiet=True)
        trainer._collect(1000)
        trainer._update(20)  # warm-up
        start = time.perf_counter()
        trainer._update(updates)
        return updates / (time.perf_counter() - start)


def baseline_updates_per_s(library: str, updates: int, threads: int) -> float:
    torch.set_num_threads(threads)
    model = _baseline(library)
    model.learn(1000)
    for _ in range(20):  # warm-up (and SBX's compilation)
        model.train(gradient_steps=1, batch_size=256)
    start = time.perf_counter()
    for _ in range(updates):
        model.train(gradient_steps=1, batch_size=256)
    return updates / (time.perf_counter() - start)


def update_roofline(threads: int) -> dict:
    """The matrix-product roofline of one risk-SAC update at the benchmark's sizes."""
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(mjrisk_config("risk_sac", threads, 100), Path(tmp) / "run", quiet=True)
        trainer._collect(1000)
        trainer._update(20)
        return roofline(lambda: trainer._update(1))


# ---------------------------------------------------------------------- beside a busy process
def beside_busy(fn: Callable[[], float]) -> float:
    competitor = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)
        return fn()
    finally:
        competitor.kill()
        competitor.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--updates", type=int, default=300, help="updates of each updates-alone measurement")
    parser.add_argument("--threads", type=int, default=usable_cpus(), help="torch threads of the rates")
    parser.add_argument("--skip-busy", action="store_true")
    parser.add_argument("--skip-full-run", action="store_true")
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()
    t0 = time.perf_counter()

    def log(text: str) -> None:
        print(f"[{time.perf_counter() - t0:7.1f}s] {text}", file=sys.stderr, flush=True)

    trainers = {"mjrisk risk_sac": mjrisk_run("risk_sac", args.threads), "mjrisk sac": mjrisk_run("sac", args.threads),
                "sb3 SAC": baseline_run("sb3", args.threads), "sbx SAC (reference)": baseline_run("sbx", args.threads)}
    for run in trainers.values():  # warm-up: imports, first-call costs, JIT caches
        run(200)
    rates: dict[str, list[float]] = {k: [] for k in trainers}
    for r in range(args.repeats):
        for name, run in trainers.items():
            rates[name].append(steady_rate(run))
            log(f"repeat {r + 1}: {name} {rates[name][-1]:.1f} steps/s")
    ref = statistics.median(rates["sbx SAC (reference)"])
    sb3 = statistics.median(rates["sb3 SAC"])
    loop = [{"trainer": k, "steps_per_s": statistics.median(v), "ratio_to_sbx": statistics.median(v) / ref,
             "ratio_to_sb3": statistics.median(v) / sb3, "repeats": [round(x, 1) for x in v]}
            for k, v in rates.items()]

    alone: dict[str, list[float]] = {"mjrisk risk_sac": [], "mjrisk sac": [], "sb3 SAC": [], "sbx SAC (reference)": []}
    for _ in range(args.repeats):
        alone["mjrisk risk_sac"].append(mjrisk_updates_per_s("risk_sac", args.updates, args.threads))
        alone["mjrisk sac"].append(mjrisk_updates_per_s("sac", args.updates, args.threads))
        alone["sb3 SAC"].append(baseline_updates_per_s("sb3", args.updates, args.threads))
        alone["sbx SAC (reference)"].append(baseline_updates_per_s("sbx", args.updates, args.threads))
    ref_alone = statistics.median(alone["sbx SAC (reference)"])
    updates = [{"trainer": k, "updates_per_s": statistics.median(v), "ratio_to_sbx": statistics.median(v) / ref_alone,
                "repeats": [round(x, 1) for x in v]} for k, v in alone.items()]
    log("updates alone: " + ", ".join(f"{u['trainer']} {u['updates_per_s']:.1f}" for u in updates))

    command = " ".join(["python", "benchmarks/bench_trainer.py"] + sys.argv[1:])
    import jax
    import sbx
    import stable_baselines3

    result = {
        "command": command,
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
                    "usable_cpus": usable_cpus(), "cpu": _cpu_model(), "mkl_cbwr": os.environ.get("MKL_CBWR")},
        "versions": {"mjrisk": mjrisk.__version__, "torch": torch.__version__, "sbx": sbx.__version__,
                     "jax": jax.__version__, "stable_baselines3": stable_baselines3.__version__},
        "sizes": {"hidden": [256, 256], "batch": 256, "env": ENV_ID, "torch_threads": args.threads,
                  "steady_state": f"steps {SHORT} to {LONG}, one update per step"},
        "training_loop": loop, "updates_alone": updates,
    }
    by = {row["trainer"]: row for row in loop}
    result["targets"] = {
        "risk_sac_vs_sbx": {"target": ">= 1.0", "measured": round(by["mjrisk risk_sac"]["ratio_to_sbx"], 3),
                            "met": by["mjrisk risk_sac"]["ratio_to_sbx"] >= 1.0},
        "plain_sac_vs_sbx": {"target": ">= 1.2", "measured": round(by["mjrisk sac"]["ratio_to_sbx"], 3),
                             "met": by["mjrisk sac"]["ratio_to_sbx"] >= 1.2},
    }
    roof = update_roofline(args.threads)
    ours = updates[0]["updates_per_s"]
    result["roofline"] = {"gflop_per_update": round(roof["flops"] / 1e9, 4),
                          "fp32_products_ms_per_update": round(roof["fp32_s"] * 1e3, 3),
                          "risk_sac_fraction_of_fp32_roofline": round(ours * roof["fp32_s"], 3)}

    if not args.skip_busy:
        idle = by["mjrisk risk_sac"]["steps_per_s"]
        busy = beside_busy(lambda: steady_rate(mjrisk_run("risk_sac", 0)))
        idle_auto = steady_rate(mjrisk_run("risk_sac", 0))
        sbx_busy = beside_busy(lambda: steady_rate(baseline_run("sbx", args.threads)))
        result["beside_busy"] = {"mjrisk_risk_sac_default_threads_idle_steps_per_s": round(idle_auto, 1),
                                 "mjrisk_risk_sac_default_threads_busy_steps_per_s": round(busy, 1),
                                 "mjrisk_risk_sac_pinned_idle_steps_per_s": round(idle, 1),
                                 "sbx_busy_steps_per_s": round(sbx_busy, 1),
                                 "mjrisk_time_busy_over_idle": round(idle_auto / busy, 3)}
        result["targets"]["busy_over_idle_default_threads"] = {"target": "<= 1.5",
                                                               "measured": round(idle_auto / busy, 3),
                                                               "met": idle_auto / busy <= 1.5}
        log(f"beside a busy process: mjrisk {busy:.1f} steps/s (idle {idle_auto:.1f}), SBX {sbx_busy:.1f}")

    if not args.skip_full_run:
        config = TrainConfig.load(resolve_config("one_obstacle"))
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            Trainer(config, Path(tmp) / "run", quiet=True).train()
            seconds = time.perf_counter() - start
        result["full_one_obstacle_run_s"] = round(seconds, 1)
        result["targets"]["full_one_obstacle_run_s"] = {"target": "<= 150", "measured": round(seconds, 1),
                                                        "met": seconds <= 150}
        log(f"full training/one_obstacle.toml: {seconds:.1f} s")
    result["wall_time_s"] = round(time.perf_counter() - t0, 1)
    for row in loop:
        print(f"{row['trainer']:<22} {row['steps_per_s']:>7.1f} steps/s  {row['ratio_to_sbx']:>5.2f}x SBX  "
              f"{row['ratio_to_sb3']:>5.2f}x SB3")
    finish(result, args.out)


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


if __name__ == "__main__":
    main()
