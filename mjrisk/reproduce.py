"""``mjrisk reproduce``: train with the paper's configs (or reuse the runs already in ``OUT/runs``), then write
the paper's tables, calibration, figures and rollout videos into ``OUT``.

Full mode trains every config with at least 3 seeds (5 for Fig. 2); ``--quick`` uses reduced budgets (fewer
epochs, seeds, repeats and rollouts) to finish in minutes, and every output it writes says it is a quick run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mjrisk.config import TrainConfig, resolve_config

TABLE_DELTAS = (0.1, 0.2, 0.3)
CALIBRATION_DELTAS = tuple(round(0.05 * k, 2) for k in range(1, 9))


@dataclasses.dataclass(frozen=True)
class Budget:
    """How much to train and evaluate."""

    quick: bool
    seeds: int  # seeds per table config
    fig2_seeds: int
    epochs: dict[str, int | None]  # per config; None: the config's own
    repeats: int  # planning-time repeats
    rollouts: int  # closed-loop Monte Carlo rollouts
    flytrap_starts: int

    @property
    def suffix(self) -> str:
        """What every figure title of a quick run says."""
        return " (quick run)" if self.quick else ""


FULL = Budget(False, 3, 5, {}, 20, 500, 20)
QUICK = Budget(True, 1, 2, {"one_obstacle": 15, "two_rooms_dubins": 15, "flytrap_big": 8,
                            "one_obstacle_fixed_delta": 8, "one_obstacle_sac": 8}, 3, 200, 6)


class Stages:
    """Progress through the stages with an ETA from the planned amount of work."""

    def __init__(self, total_units: float, stream=None):
        self.total, self.done, self.t0 = total_units, 0.0, time.perf_counter()
        self.stream = stream or sys.stderr

    def skip(self, units: float) -> None:
        """Take out of the plan work an earlier invocation already did (reused or resumed runs)."""
        self.total -= units

    def log(self, text: str, units: float = 0.0) -> None:
        self.done += units
        elapsed = time.perf_counter() - self.t0
        eta = f"{elapsed / self.done * max(self.total - self.done, 0.0):5.0f}s" if self.done > 0 else "    ?"
        self.stream.write(f"[reproduce {elapsed:6.0f}s, ETA {eta}] {text}\n")
        self.stream.flush()


def _config(name: str, seed: int, budget: Budget, threads: int | None) -> TrainConfig:
    overrides = [f"seed={seed}"]
    if budget.epochs.get(name) is not None:
        overrides.append(f"epochs={budget.epochs[name]}")
    if threads is not None:
        overrides.append(f"threads={threads}")
    return TrainConfig.load(resolve_config(name), overrides)


def _train(name: str, seed: int, out: Path, budget: Budget, stages: Stages | None,
           threads: int | None = None) -> Path:
    """Train one run, or reuse it when finished, or resume it when interrupted."""
    from mjrisk.trainer import Trainer

    stages = stages if stages is not None else Stages(1, stream=_Null())
    config, run, done = _run_status(name, seed, out, budget, threads)
    if done >= config.epochs:
        stages.skip(config.epochs)
        stages.log(f"reusing {run.name} ({done} epochs)")
        return run
    if done > 0:
        stages.skip(done)
        stages.log(f"resuming {run.name} at epoch {done}")
        Trainer(config, run, resume=True, quiet=True).train()
    else:
        stages.log(f"training {run.name}: {config.env_id}, {config.epochs} epochs")
        Trainer(config, run, quiet=True).train()
    stages.log(f"trained {run.name}", config.epochs - done)
    return run


def _run_status(name: str, seed: int, out: Path, budget: Budget,
                threads: int | None) -> tuple[TrainConfig, Path, int]:
    """The run's config, its directory and the epochs its last checkpoint holds (0: none; a run stopped before
    its first checkpoint is removed and starts again); a run of another config is an error."""
    from mjrisk.trainer import policy_epoch

    config = _config(name, seed, budget, threads)
    run = out / "runs" / f"{name}-seed{seed}"
    if not (run / "checkpoint.pt").exists():
        if run.exists():
            shutil.rmtree(run)  # no training state in it: nothing to resume, nothing lost
        return config, run, 0
    existing = TrainConfig.load(run / "config.toml")
    if not existing.same_run(config):
        differ = [k for k, v in config.to_dict().items() if k != "threads" and existing.to_dict()[k] != v]
        raise ValueError(f"{run} holds a run with another config (differs in {', '.join(differ)}); "
                         f"remove it or reproduce into another --out")
    return config, run, policy_epoch(run)  # written after the checkpoint: never ahead of it


def _mean_rows(per_seed: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Row by row over seeds: the mean of each figure; the distance's mean and sample std over the seeds whose
    path reached the goal (a failed path's length is no distance to the goal); the closed-loop risk's
    standard error of that mean; how many seeds' exact risk exceeds the bound; IRA's solver status."""
    rows = []
    for group in zip(*per_seed):
        delta = group[0]["delta"]
        row: dict[str, Any] = {"method": group[0]["method"], "delta": delta}
        for key in ("plan_time_s", "risk", "risk_exact", "risk_closed_loop", "risk_closed_loop_states", "success"):
            values = [g[key] for g in group if key in g]
            row[key] = float(np.mean(values)) if values else float("nan")
        reached = [g["distance"] for g in group if g.get("success") == 1.0]
        row["distance"] = float(np.mean(reached)) if reached else float("nan")
        row["distance_std"] = float(np.std(reached, ddof=1)) if len(reached) > 1 else 0.0
        se = [g["risk_closed_loop_se"] for g in group if "risk_closed_loop_se" in g]
        row["risk_closed_loop_se"] = float(np.sqrt(np.sum(np.square(se))) / len(se)) if se else float("nan")
        row["seeds_over_bound"] = int(sum(g["risk_exact"] > delta for g in group if "risk_exact" in g))
        if "status" in group[0]:
            row["status"] = ", ".join(sorted({g["status"] for g in group}))
        row["seeds"] = len(group)
        rows.append(row)
    return rows


def _table_md(title: str, rows: list[dict[str, Any]], quick: bool, paper: dict | None = None) -> str:
    lines = [f"# {title}" + (" (QUICK RUN: reduced budgets, not the paper's protocol)" if quick else ""), ""]
    lines.append("| method | Delta | distance | planning time [s] | risk (paper-way, MC 500) | risk (exact) "
                 "| seeds with exact risk > Delta | risk (closed loop) ± se | closed loop, states only | success "
                 "| seeds |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r.get("status", "optimal") != "optimal":
            lines.append(f"| {r['method']} | {r['delta']:.2f} | no plan: {r['status']} | | | | | | | "
                         f"{r['success']:.2f} | {r['seeds']} |")
            continue
        distance = "no success" if math.isnan(r["distance"]) else f"{r['distance']:.2f} ± {r['distance_std']:.2f}"
        lines.append(f"| {r['method']} | {r['delta']:.2f} | {distance} | {r['plan_time_s']:.4f} | "
                     f"{r['risk']:.3f} | {r['risk_exact']:.3f} | {r['seeds_over_bound']} of {r['seeds']} | "
                     f"{r['risk_closed_loop']:.3f} ± {r['risk_closed_loop_se']:.3f} | "
                     f"{r['risk_closed_loop_states']:.3f} | {r['success']:.2f} | "
                     f"{r['seeds']} |")
    lines += ["", "Distance: mean ± sample std over the seeds whose path reached the goal region. Closed loop: "
              "noisy executions touching a wall on the way; states only: executions from the same noise seed, "
              "tested only at the states reached, as the paper-way risk is."]
    if paper:
        lines += ["", "The paper's numbers, for comparison:", "", "| method | Delta | distance | time [s] | risk |",
                  "|---|---|---|---|---|"]
        for method, values in paper.items():
            for d, (dist, t, risk) in values.items():
                lines.append(f"| {method} | {d:.2f} | {dist:.2f} | {t} | {risk:.3f} |")
    return "\n".join(lines) + "\n"


PAPER_TABLE1 = {"IRA (paper)": {0.1: (8.20, 0.16, 0.024), 0.2: (8.04, 0.15, 0.051), 0.3: (7.93, 0.16, 0.071)},
                "risk SAC (paper)": {0.1: (8.04, 0.0128, 0.055), 0.2: (7.75, 0.0085, 0.125),
                                     0.3: (7.52, 0.0075, 0.242)}}
PAPER_TABLE2 = {"risk SAC (paper)": {0.1: (9.00, 0.0094, 0.076), 0.2: (8.00, 0.0071, 0.142),
                                     0.3: (8.00, 0.0072, 0.214)}}


def _write(out: Path, name: str, text: str) -> None:
    from mjrisk._io import atomic_write_text

    atomic_write_text(text, out / name)


def _sigma(runs: list[Path]) -> float:
    """The position noise sigma the runs were trained with (their risk model); they must agree."""
    from mjrisk.planner import Planner

    sigmas = {float(Planner.load(r).meta["risk_noise_std"]) for r in runs}
    if len(sigmas) != 1:
        raise ValueError(f"the runs were trained with different risk_noise_std: {sorted(sigmas)}")
    return sigmas.pop()


def _setup(budget: Budget, env_id: str, sigma: float) -> dict[str, Any]:
    return {"env": env_id, "sigma": sigma, "map_units": "1 cell = 1 unit", "quick": budget.quick,
            "repeats": budget.repeats, "rollouts": budget.rollouts, "process_noise_std_closed_loop": sigma,
            "risk_paper_way": "1 - prod(1 - r_b) over the path's states after the start, r_b by 500-sample MC"}


def _train_all(tasks: list[tuple[str, int]], out: Path, budget: Budget, stages: Stages, jobs: int) -> list[Path]:
    """Train every ``(config, seed)``; with ``jobs > 1``, that many at once, one torch thread each."""
    if jobs <= 1:
        return [_train(name, seed, out, budget, stages) for name, seed in tasks]
    import concurrent.futures as cf
    import multiprocessing as mp

    todo = []
    for name, seed in tasks:
        config, run, done = _run_status(name, seed, out, budget, 1)
        stages.skip(min(done, config.epochs))
        if done >= config.epochs:
            stages.log(f"reusing {run.name} ({done} epochs)")
        else:
            todo.append((name, seed, config.epochs - done))
    if not todo:
        return [out / "runs" / f"{name}-seed{seed}" for name, seed in tasks]
    stages.log(f"training {len(todo)} runs, {jobs} at a time")
    with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(_train, name, seed, out, budget, None, 1): (name, seed, left)
                   for name, seed, left in todo}
        for future in cf.as_completed(futures):
            name, seed, left = futures[future]
            if future.exception() is not None:
                pool.shutdown(wait=True, cancel_futures=True)  # the queued runs do not start
                raise future.exception()
            stages.log(f"trained {name}-seed{seed}", left)
    return [out / "runs" / f"{name}-seed{seed}" for name, seed in tasks]


class _Null:
    def write(self, text: str) -> None:
        pass

    def flush(self) -> None:
        pass


def write_table1(out: Path, one_obstacle_runs: list[Path], budget: Budget) -> list[dict[str, Any]]:
    """Table I: IRA vs risk SAC on OneObstacle (mean and std over the runs' seeds)."""
    from mjrisk.evaluation import evaluate_ira, evaluate_policy
    from mjrisk.planner import Planner

    sigma = _sigma(one_obstacle_runs)
    ira = evaluate_ira("mjrisk/OneObstacle-Point-v0", TABLE_DELTAS, repeats=budget.repeats, rollouts=budget.rollouts,
                       sigma=sigma)
    sac = [evaluate_policy(Planner.load(r), TABLE_DELTAS, repeats=budget.repeats, rollouts=budget.rollouts, seed=i)
           for i, r in enumerate(one_obstacle_runs)]
    rows = _mean_rows([ira]) + _mean_rows(sac)
    table = {"env": "mjrisk/OneObstacle-Point-v0", "setup": _setup(budget, "mjrisk/OneObstacle-Point-v0", sigma),
             "rows": rows}
    _write(out, "table1.json", json.dumps(table, indent=2) + "\n")
    _write(out, "table1.md", _table_md("Table I: OneObstacle, point mass", rows, budget.quick, PAPER_TABLE1))
    return rows


def write_table2(out: Path, dubins_runs: list[Path], budget: Budget) -> list[dict[str, Any]]:
    """Table II: risk SAC with the Dubins car on TwoRooms."""
    from mjrisk.evaluation import evaluate_policy
    from mjrisk.planner import Planner

    rows = _mean_rows([evaluate_policy(Planner.load(r), TABLE_DELTAS, repeats=budget.repeats,
                                       rollouts=budget.rollouts, seed=i) for i, r in enumerate(dubins_runs)])
    table = {"env": "mjrisk/TwoRooms-Dubins-v0", "setup": _setup(budget, "mjrisk/TwoRooms-Dubins-v0",
                                                                  _sigma(dubins_runs)), "rows": rows}
    _write(out, "table2.json", json.dumps(table, indent=2) + "\n")
    _write(out, "table2.md", _table_md("Table II: TwoRooms, Dubins car", rows, budget.quick, PAPER_TABLE2))
    return rows


def write_calibration(out: Path, runs_by_env: dict[str, list[Path]], budget: Budget) -> dict[str, Any]:
    """Achieved risk against Delta over the calibration grid, per environment: json and plot."""
    from mjrisk import figures
    from mjrisk.evaluation import bound_summary, calibration, critic_risk
    from mjrisk.planner import Planner

    cal: dict[str, Any] = {"quick": budget.quick, "deltas": list(CALIBRATION_DELTAS), "envs": {}}
    for env_id, runs in runs_by_env.items():
        risk = np.array([[row["risk"] for row in calibration(Planner.load(r), CALIBRATION_DELTAS)] for r in runs])
        critic = np.array([critic_risk(r, CALIBRATION_DELTAS) for r in runs])
        cal["envs"][env_id] = {
            "risk_mean": risk.mean(0).tolist(), "risk_std": risk.std(0).tolist(), "seeds": len(runs),
            "critic_risk_mean": critic.mean(0).tolist(), **bound_summary(risk, CALIBRATION_DELTAS)}
    _write(out, "calibration.json", json.dumps(cal, indent=2) + "\n")
    figures.calibration_plot(cal, out / "calibration.png", budget.suffix)
    return cal


def write_flytrap(out: Path, runs: list[Path], budget: Budget, delta: float = 0.2) -> dict[str, Any]:
    """Fig. 5 (the first run's paths from random starts) and ``fig5_flytrap_big.json``: success and exact
    risk from the same random starts, per seed and their mean."""
    from mjrisk import figures
    from mjrisk.evaluation import random_start_plans, random_start_summary
    from mjrisk.planner import Planner

    per_seed = [figures.flytrap_figure(Planner.load(runs[0]), out / "fig5_flytrap_big_paths.png", budget.suffix,
                                       starts=budget.flytrap_starts, delta=delta)]
    per_seed += [random_start_summary(random_start_plans(Planner.load(r), delta, starts=budget.flytrap_starts), delta)
                 for r in runs[1:]]
    result = {"env": "mjrisk/FlyTrapBig-Point-v0", "quick": budget.quick, "delta": delta,
              "starts": budget.flytrap_starts, "seeds": len(runs), "per_seed": per_seed,
              **{k: float(np.mean([p[k] for p in per_seed]))  # means over seeds
                 for k in ("success", "risk_exact_mean", "within_bound", "distance_mean")},
              "risk_exact_max": float(max(p["risk_exact_max"] for p in per_seed))}
    _write(out, "fig5_flytrap_big.json", json.dumps(result, indent=2) + "\n")
    return result


def reproduce(out: str | Path, *, quick: bool = False, jobs: int = 1) -> Path:
    """Run the whole reproduction into ``out``; returns it. ``jobs`` trains that many runs at once."""
    from mjrisk.planner import Planner

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    budget = QUICK if quick else FULL
    groups = {"one_obstacle": ("one_obstacle", budget.seeds), "two_rooms_dubins": ("two_rooms_dubins", budget.seeds),
              "flytrap_big": ("flytrap_big", budget.seeds),
              "fig2_risk": ("one_obstacle_fixed_delta", budget.fig2_seeds),
              "fig2_sac": ("one_obstacle_sac", budget.fig2_seeds)}
    tasks = [(name, seed) for name, count in groups.values() for seed in range(count)]
    units = sum(_config(name, seed, budget, None).epochs for name, seed in tasks)
    stages = Stages(units * 1.15)  # ~15 % for evaluation and figures
    trained = iter(_train_all(tasks, out, budget, stages, jobs))
    runs = {key: [next(trained) for _ in range(count)] for key, (_, count) in groups.items()}

    stages.log("table 1: OneObstacle, IRA vs risk SAC")
    write_table1(out, runs["one_obstacle"], budget)
    stages.log("table 2: TwoRooms, Dubins car", units * 0.03)
    write_table2(out, runs["two_rooms_dubins"], budget)
    stages.log("calibration", units * 0.03)
    write_calibration(out, {"mjrisk/OneObstacle-Point-v0": runs["one_obstacle"],
                            "mjrisk/TwoRooms-Dubins-v0": runs["two_rooms_dubins"]}, budget)

    from mjrisk import figures

    stages.log("figures", units * 0.03)
    figures.paths_figure("mjrisk/OneObstacle-Point-v0", Planner.load(runs["one_obstacle"][0]), TABLE_DELTAS,
                         out / "fig3_one_obstacle_paths.png", budget.suffix, ira=True)
    figures.paths_figure("mjrisk/TwoRooms-Dubins-v0", Planner.load(runs["two_rooms_dubins"][0]), TABLE_DELTAS,
                         out / "fig4_two_rooms_dubins_paths.png", budget.suffix)
    write_flytrap(out, runs["flytrap_big"], budget)
    figures.training_curves(runs["fig2_sac"], runs["fig2_risk"], out / "fig2_training_curves.png", budget.suffix)

    stages.log("videos", units * 0.03)
    import gymnasium as gym

    from mjrisk.policies import TrainedPolicy
    from mjrisk.rendering import record_rollout, write_video

    for key in ("one_obstacle", "two_rooms_dubins", "flytrap_big"):
        policy = TrainedPolicy(str(runs[key][0]), 0.2)
        env = gym.make(policy.planner.env_id, render_mode="rgb_array", width=320, height=320)
        frames, *_ = record_rollout(env, policy, seed=0)
        env.close()
        write_video(frames, out / f"{key}_rollout{'_quick' if quick else ''}.mp4", fps=4)
    stages.log(f"done: {out}", units * 0.03)
    return out
