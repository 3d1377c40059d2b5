"""``mjrisk reproduce``: train with the paper's configs (or reuse the runs already in ``OUT/runs``), then write
the paper's tables, calibration, figures and rollout videos into ``OUT``.

Full mode trains every config with at least 3 seeds (5 for Fig. 2); ``--quick`` uses reduced budgets (fewer
epochs, seeds, repeats and rollouts) to finish in minutes, and every output it writes says it is a quick run.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjrisk.experiments.tables import PAPER_TABLE1, PAPER_TABLE2, mean_rows, table_md
from mjrisk.learn.config import TrainConfig, resolve_config

TABLE_DELTAS = (0.1, 0.2, 0.3)
CALIBRATION_DELTAS = tuple(round(0.05 * k, 2) for k in range(1, 9))
CERTIFY = (None, "state", "closed_loop")  # the tables' policy rows: raw, then certified under each measure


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
    tradeoff_deltas: tuple[float, ...] = CALIBRATION_DELTAS  # the distance-vs-risk figure's bounds
    reference: bool = True  # the reference planner in that figure (tens of seconds per bound)

    @property
    def suffix(self) -> str:
        """What every figure title of a quick run says."""
        return " (quick run)" if self.quick else ""


FULL = Budget(False, 3, 5, {}, 20, 500, 20)
QUICK = Budget(True, 1, 2, {"one_obstacle": 15, "two_rooms_dubins": 15, "flytrap_big": 8,
                            "one_obstacle_fixed_delta": 8, "one_obstacle_sac": 8, "one_obstacle_dual": 15,
                            "one_obstacle_swept_dual": 15, "two_rooms_dubins_dual": 15}, 3, 200, 6, (0.1, 0.3))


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
    from mjrisk.learn.trainer import Trainer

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
    else:  # a run killed before its first checkpoint starts again, under its folder's lock
        stages.log(f"training {run.name}: {config.env_id}, {config.epochs} epochs")
        Trainer(config, run, quiet=True, restart_unstarted=True).train()
    stages.log(f"trained {run.name}", config.epochs - done)
    return run


def _run_status(name: str, seed: int, out: Path, budget: Budget,
                threads: int | None) -> tuple[TrainConfig, Path, int]:
    """The run's config, its directory and the epochs its last checkpoint holds (0: none; a run stopped before
    its first checkpoint starts again); a run of another config is an error."""
    from mjrisk.learn.trainer import policy_epoch

    config = _config(name, seed, budget, threads)
    run = out / "runs" / f"{name}-seed{seed}"
    if not (run / "checkpoint.pt").exists():
        return config, run, 0
    existing = TrainConfig.load(run / "config.toml")
    if not existing.same_run(config):
        differ = [k for k, v in config.to_dict().items() if k != "threads" and existing.to_dict()[k] != v]
        raise ValueError(f"{run} holds a run with another config (differs in {', '.join(differ)}); "
                         f"remove it or reproduce into another --out")
    return config, run, policy_epoch(run)  # written after the checkpoint: never ahead of it


def _write(out: Path, name: str, text: str) -> None:
    from mjrisk._io import atomic_write_text

    atomic_write_text(text, out / name)


def _write_json(out: Path, name: str, obj: Any) -> None:
    from mjrisk._io import write_json

    write_json(obj, out / name)


def _sigma(runs: list[Path]) -> float:
    """The position noise sigma the runs were trained with (their risk model); they must agree."""
    from mjrisk.plan.planner import Planner

    sigmas = {float(Planner.load(r).meta["risk_noise_std"]) for r in runs}
    if len(sigmas) != 1:
        raise ValueError(f"the runs were trained with different risk_noise_std: {sorted(sigmas)}")
    return sigmas.pop()


def _setup(budget: Budget, env_id: str, sigma: float) -> dict[str, Any]:
    return {"env": env_id, "sigma": sigma, "map_units": "1 cell = 1 unit", "quick": budget.quick,
            "repeats": budget.repeats, "rollouts": budget.rollouts, "process_noise_std_closed_loop": sigma,
            "risk_paper_way": "1 - prod(1 - r_b) over the path's states after the start, r_b by 500-sample MC"}


def _train_all(tasks: list[tuple[str, int]], out: Path, budget: Budget, stages: Stages, jobs: int | None,
               ray: str | None = None) -> list[Path]:
    """Train every ``(config, seed)``; with ``jobs > 1``, that many at once ([`mjrisk.learn.pool`][]); with ``ray``
    (``"local"`` or a cluster's address), as Ray tasks of one CPU each ([`mjrisk.experiments.sweep.run_tasks`][]), at
    most ``jobs`` at once (``None``: as many as the cluster's CPUs)."""
    if ray is None and (jobs is None or jobs <= 1):
        return [_train(name, seed, out, budget, stages) for name, seed in tasks]
    todo = []
    for name, seed in tasks:
        config, run, done = _run_status(name, seed, out, budget, 1)
        stages.skip(min(done, config.epochs))
        if done >= config.epochs:
            stages.log(f"reusing {run.name} ({done} epochs)")
        else:
            todo.append((name, seed, config.epochs - done))
    runs = [out / "runs" / f"{name}-seed{seed}" for name, seed in tasks]
    if not todo:
        return runs
    left = {(name, seed): epochs for name, seed, epochs in todo}

    def report(args: tuple, run: Path) -> None:
        stages.log(f"trained {run.name}", left[args[:2]])

    if ray is not None:
        from mjrisk.experiments.sweep import run_tasks

        at_once = "" if jobs is None else f", at most {jobs} at once"
        stages.log(f"training {len(todo)} runs as Ray tasks ({'this machine' if ray == 'local' else ray}{at_once})")
        run_tasks(_train, [(name, seed, out.resolve(), budget, None, 1) for name, seed, _ in todo],
                  address=None if ray == "local" else ray, max_concurrent=jobs, on_done=report)
    else:
        from mjrisk.learn.pool import run_pool, threads_per_job

        stages.log(f"training {len(todo)} runs, {jobs} at a time")
        run_pool(_train, [(name, seed, out, budget, None, threads_per_job(jobs)) for name, seed, _ in todo], jobs,
                 on_done=report)
    return runs


class _Null:
    def write(self, text: str) -> None:
        pass

    def flush(self) -> None:
        pass


def _policy_rows(runs: list[Path], budget: Budget) -> list[dict[str, Any]]:
    """The runs' rows, raw and certified under each measure (``CERTIFY``), combined over seeds."""
    from mjrisk.experiments.evaluation import evaluate_policy
    from mjrisk.plan.planner import Planner

    planners = [Planner.load(r) for r in runs]
    return [row for certify in CERTIFY for row in mean_rows([
        evaluate_policy(p, TABLE_DELTAS, repeats=budget.repeats, rollouts=budget.rollouts, seed=i, certify=certify)
        for i, p in enumerate(planners)])]


def write_table1(out: Path, one_obstacle_runs: list[Path], budget: Budget,
                 constrained_runs: Sequence[Path] = ()) -> list[dict[str, Any]]:
    """Table I: IRA vs risk SAC on OneObstacle (mean and std over the runs' seeds), and the constrained runs'
    rows where given."""
    from mjrisk.experiments.evaluation import evaluate_ira

    sigma = _sigma(one_obstacle_runs)
    ira = evaluate_ira("mjrisk/OneObstacle-Point-v0", TABLE_DELTAS, repeats=budget.repeats, rollouts=budget.rollouts,
                       sigma=sigma)
    rows = mean_rows([ira]) + _policy_rows(one_obstacle_runs, budget)
    if constrained_runs:
        rows += _policy_rows(list(constrained_runs), budget)
    table = {"env": "mjrisk/OneObstacle-Point-v0", "setup": _setup(budget, "mjrisk/OneObstacle-Point-v0", sigma),
             "rows": rows}
    _write_json(out, "table1.json", table)
    _write(out, "table1.md", table_md("Table I: OneObstacle, point mass", rows, budget.quick, PAPER_TABLE1))
    return rows


def write_table2(out: Path, dubins_runs: list[Path], budget: Budget,
                 constrained_runs: Sequence[Path] = ()) -> list[dict[str, Any]]:
    """Table II: risk SAC with the Dubins car on TwoRooms, and the constrained runs' rows where given."""
    rows = _policy_rows(dubins_runs, budget)
    if constrained_runs:
        rows += _policy_rows(list(constrained_runs), budget)
    table = {"env": "mjrisk/TwoRooms-Dubins-v0", "setup": _setup(budget, "mjrisk/TwoRooms-Dubins-v0",
                                                                  _sigma(dubins_runs)), "rows": rows}
    _write_json(out, "table2.json", table)
    _write(out, "table2.md", table_md("Table II: TwoRooms, Dubins car", rows, budget.quick, PAPER_TABLE2))
    return rows


def write_tradeoff(out: Path, groups_by_env: dict[str, dict[str, list[Path]]], budget: Budget) -> dict[str, Any]:
    """``tradeoff.json`` and ``tradeoff.png``: distance against state and closed-loop risk for every planner over
    ``budget.tradeoff_deltas`` ([`mjrisk.experiments.tradeoff`][])."""
    from mjrisk.experiments import figures
    from mjrisk.experiments.tradeoff import summarise, tradeoff_rows
    from mjrisk.plan.planner import Planner

    result: dict[str, Any] = {"quick": budget.quick, "deltas": list(budget.tradeoff_deltas),
                              "rollouts": budget.rollouts, "envs": {}}
    for env_id, groups in groups_by_env.items():
        planners = {name: [Planner.load(r) for r in runs] for name, runs in groups.items()}
        rows = tradeoff_rows(env_id, planners, budget.tradeoff_deltas, rollouts=budget.rollouts,
                             reference=budget.reference)
        result["envs"][env_id] = {"rows": rows, "summary": summarise(rows)}
    _write_json(out, "tradeoff.json", result)
    figures.tradeoff_plot({e: v["summary"] for e, v in result["envs"].items()}, out / "tradeoff.png", budget.suffix)
    return result


def write_calibration(out: Path, runs_by_env: dict[str, list[Path]], budget: Budget) -> dict[str, Any]:
    """Achieved risk against Delta over the calibration grid, per environment: json and plot."""
    from mjrisk.experiments import figures
    from mjrisk.experiments.evaluation import bound_summary, calibration, critic_risk
    from mjrisk.plan.planner import Planner

    cal: dict[str, Any] = {"quick": budget.quick, "deltas": list(CALIBRATION_DELTAS), "envs": {}}
    for env_id, runs in runs_by_env.items():
        risk = np.array([[row["risk"] for row in calibration(Planner.load(r), CALIBRATION_DELTAS)] for r in runs])
        critic = np.array([critic_risk(r, CALIBRATION_DELTAS) for r in runs])
        certified = [calibration(Planner.load(r), CALIBRATION_DELTAS, certify="state") for r in runs]
        cal["envs"][env_id] = {
            "risk_mean": risk.mean(0).tolist(), "risk_std": risk.std(0).tolist(), "seeds": len(runs),
            "critic_risk_mean": critic.mean(0).tolist(), **bound_summary(risk, CALIBRATION_DELTAS),
            "certified_state": {  # per seed and Delta: the certified plan's exact risk, or None where none is
                "risk": [[row["risk"] if row["certification"] == "certified" else None for row in rows]
                         for rows in certified],
                "conditioned_delta": [[row["conditioned_delta"] if row["certification"] == "certified" else None
                                       for row in rows] for rows in certified],
                "certified": [sum(rows[k]["certification"] == "certified" for rows in certified)
                              for k in range(len(CALIBRATION_DELTAS))]}}
    _write_json(out, "calibration.json", cal)
    figures.calibration_plot(cal, out / "calibration.png", budget.suffix)
    return cal


def write_flytrap(out: Path, runs: list[Path], budget: Budget, delta: float = 0.2) -> dict[str, Any]:
    """Fig. 5 (the first run's paths from random starts) and ``fig5_flytrap_big.json``: success and exact
    risk from the same random starts, per seed and their mean."""
    from mjrisk.experiments import figures
    from mjrisk.experiments.evaluation import random_start_plans, random_start_summary
    from mjrisk.plan.planner import Planner

    per_seed = [figures.flytrap_figure(Planner.load(runs[0]), out / "fig5_flytrap_big_paths.png", budget.suffix,
                                       starts=budget.flytrap_starts, delta=delta)]
    per_seed += [random_start_summary(random_start_plans(Planner.load(r), delta, starts=budget.flytrap_starts,
                                                         certify="state"), delta) for r in runs[1:]]
    result = {"env": "mjrisk/FlyTrapBig-Point-v0", "quick": budget.quick, "delta": delta, "certify": "state",
              "starts": budget.flytrap_starts, "seeds": len(runs), "per_seed": per_seed,
              **{k: float(np.mean([p[k] for p in per_seed]))  # means over seeds
                 for k in ("success", "risk_exact_mean", "within_bound", "certified", "distance_mean")},
              "risk_exact_max": float(max(p["risk_exact_max"] for p in per_seed))}
    _write_json(out, "fig5_flytrap_big.json", result)
    return result


def reproduce(out: str | Path, *, quick: bool = False, jobs: int | None = 1, ray: str | None = None) -> Path:
    """Run the whole reproduction into ``out``; returns it. ``jobs`` trains that many runs at once; ``ray``
    (``"local"`` or a Ray cluster's address) trains them as Ray tasks instead, at most ``jobs`` at once
    (``None``: as many as the cluster's CPUs). The outputs are the same. One process at a time writes ``out``
    ([`mjrisk._io.FolderLock`][]): a second is refused at once, naming the first."""
    try:  # the figures need it: say so before hours of training, not after
        import matplotlib  # noqa: F401
    except ImportError:
        raise ImportError("mjrisk reproduce writes figures with matplotlib: pip install 'mjrisk[repro]'") from None
    from mjrisk._io import FolderLock

    out = Path(out)
    made = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    lock = FolderLock(out)  # one writer of the tables and figures (each run's trainer locks its own folder)
    try:
        return _reproduce(out, quick, jobs, ray)
    finally:
        lock.release()
        if made and not any(out.iterdir()):  # a run that failed before writing anything leaves no folder behind
            out.rmdir()


def _reproduce(out: Path, quick: bool, jobs: int | None, ray: str | None) -> Path:
    from mjrisk.plan.planner import Planner

    budget = QUICK if quick else FULL
    groups = {"one_obstacle": ("one_obstacle", budget.seeds), "two_rooms_dubins": ("two_rooms_dubins", budget.seeds),
              "flytrap_big": ("flytrap_big", budget.seeds),
              "one_obstacle_dual": ("one_obstacle_dual", budget.seeds),
              "one_obstacle_swept_dual": ("one_obstacle_swept_dual", budget.seeds),
              "two_rooms_dubins_dual": ("two_rooms_dubins_dual", budget.seeds),
              "fig2_risk": ("one_obstacle_fixed_delta", budget.fig2_seeds),
              "fig2_sac": ("one_obstacle_sac", budget.fig2_seeds)}
    tasks = [(name, seed) for name, count in groups.values() for seed in range(count)]
    units = sum(_config(name, seed, budget, None).epochs for name, seed in tasks)
    stages = Stages(units * 1.15)  # ~15 % for evaluation and figures
    trained = iter(_train_all(tasks, out, budget, stages, jobs, ray))
    runs = {key: [next(trained) for _ in range(count)] for key, (_, count) in groups.items()}

    stages.log("table 1: OneObstacle, IRA vs risk SAC")
    write_table1(out, runs["one_obstacle"], budget, runs["one_obstacle_dual"])
    stages.log("table 2: TwoRooms, Dubins car", units * 0.03)
    write_table2(out, runs["two_rooms_dubins"], budget, runs["two_rooms_dubins_dual"])
    stages.log("distance against risk", units * 0.03)
    write_tradeoff(out, {"mjrisk/OneObstacle-Point-v0": {"paper": runs["one_obstacle"],
                                                          "dual": runs["one_obstacle_dual"],
                                                          "swept_dual": runs["one_obstacle_swept_dual"]},
                         "mjrisk/TwoRooms-Dubins-v0": {"paper": runs["two_rooms_dubins"],
                                                        "dual": runs["two_rooms_dubins_dual"]}}, budget)
    stages.log("calibration", units * 0.03)
    write_calibration(out, {"mjrisk/OneObstacle-Point-v0": runs["one_obstacle"],
                            "mjrisk/TwoRooms-Dubins-v0": runs["two_rooms_dubins"]}, budget)

    from mjrisk.experiments import figures

    stages.log("figures", units * 0.03)
    figures.paths_figure("mjrisk/OneObstacle-Point-v0", Planner.load(runs["one_obstacle"][0]), TABLE_DELTAS,
                         out / "fig3_one_obstacle_paths.png", budget.suffix, ira=True)
    figures.paths_figure("mjrisk/TwoRooms-Dubins-v0", Planner.load(runs["two_rooms_dubins"][0]), TABLE_DELTAS,
                         out / "fig4_two_rooms_dubins_paths.png", budget.suffix)
    write_flytrap(out, runs["flytrap_big"], budget)
    figures.training_curves(runs["fig2_sac"], runs["fig2_risk"], out / "fig2_training_curves.png", budget.suffix)

    stages.log("videos", units * 0.03)

    from mjrisk.envs.rendering import record_rollout, write_video
    from mjrisk.plan.policies import TrainedPolicy

    for key in ("one_obstacle", "two_rooms_dubins", "flytrap_big"):
        policy = TrainedPolicy(str(runs[key][0]), 0.2, certify="state")
        env = policy.planner.make_env(render_mode="rgb_array", width=320, height=320)
        frames, *_ = record_rollout(env, policy, seed=0, delta=0.2)
        env.close()
        write_video(frames, out / f"{key}_rollout{'_quick' if quick else ''}.mp4", fps=4)
    stages.log(f"done: {out}", units * 0.03)
    return out
