"""Sweeps: a grid of config values x seeds, each trial one ordinary training run, scheduled by Ray Tune.

    mjrisk sweep one_obstacle --grid lambda_er=10,30,100 --seeds 0-2 --out sweeps/lambda [--address ADDR]

A trial is what ``mjrisk train CONFIG --set KEY=VALUE ... --seed S`` would run, in the run folder
``DIR/trials/NAME`` (the same ``config.toml``, ``progress.csv``, checkpoints and exact resume), so any trial
opens with [`mjrisk.Planner.load`][], ``mjrisk eval`` and ``mjrisk render``. Each trial reports every epoch
to Tune; a trial whose worker dies is restarted by Tune (``max_failures``) and resumes from its last
checkpoint, ending with the ``progress.csv`` of an uninterrupted run. ``--resume`` continues an interrupted
sweep: finished trials are kept, the others resume. When a trial has trained, it calibrates its policy
([`calibrate`][], written to ``calibration.json`` beside it), and the sweep writes ``DIR/sweep.csv`` (one
row per trial) and ``DIR/sweep.json`` (the rows and a summary grouped by the grid keys: mean and spread over
seeds).

Without an address Ray starts on this machine with the CPUs this process may use and is stopped at the end;
with one, the sweep joins that cluster (``ray start --head`` on one machine, ``ray start --address=HEAD:6379``
on the others) and leaves it running. A process that has already called ``ray.init`` keeps its session (an
address naming another cluster is refused, not ignored). Each trial gets ``cpus_per_trial`` CPUs and as many
torch threads.

Ray is an extra (``pip install "mjrisk[ray]"``): only [`sweep`][] imports it. A sweep folder has one
writer: ``DIR/.lock``, as a run folder's.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io
import ipaddress
import json
import os
import signal
import sys
import threading
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from mjrisk._io import FolderLock, atomic_write_text, csv_cell, is_number, strict_json, write_json
from mjrisk.learn.config import ConfigError, TrainConfig, parse_value, resolve_config, toml_value
from mjrisk.limits import MAX_SEEDS

#: The bounds at which a trial's policy is calibrated (the reproduction's).
CALIBRATION_DELTAS = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
SPEC_FILE = "sweep_spec.json"
#: The sweep's config, copied into its folder: trials on any node read it there, not from the driver's disk.
CONFIG_FILE = "sweep_config.toml"
#: Keys a grid may not vary: the seed has ``--seeds``; threads follow the CPUs Ray gives a trial.
RESERVED = ("seed", "threads")


class SweepError(RuntimeError):
    """A sweep cannot start or go on (bad grid, a folder holding another sweep, a failed trial)."""


# ---------------------------------------------------------------------- what to run
@dataclasses.dataclass(frozen=True)
class TrialSpec:
    """One trial: its folder name and the overrides of the sweep's config that make it."""

    name: str
    values: dict[str, Any]  # the grid keys' values and the seed

    @property
    def overrides(self) -> list[str]:
        return [f"{k}={toml_value(v)}" for k, v in self.values.items()]


def _split_top_level(text: str) -> list[str]:
    """``a,b,[1, 2],"x,y"`` -> ``["a", "b", "[1, 2]", '"x,y"']``: commas inside brackets or quotes stay."""
    parts, depth, quote, current = [], 0, None, []
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(current).strip())
            current = []
            continue
        current.append(ch)
    parts.append("".join(current).strip())
    return parts


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``["lambda_er=10,30,100", "constraint=penalty,lagrangian"]`` -> ``{key: [values]}`` (TOML values; bare
    words are strings). Keys must be config keys, each given once, none of [`RESERVED`][]."""
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key or not raw.strip():
            raise SweepError(f"--grid {item!r}: expected KEY=V1,V2,...")
        if key not in known:
            raise SweepError(f"--grid {item!r}: {key!r} is not a config key; known keys: {', '.join(sorted(known))}")
        if key in RESERVED:
            by = "--seeds" if key == "seed" else "the CPUs per trial"
            raise SweepError(f"--grid {item!r}: {key} is set by the sweep ({by})")
        if key in grid:
            raise SweepError(f"--grid {key} is given twice; list all its values in one --grid")
        values = [parse_value(v) for v in _split_top_level(raw)]
        if any(v == "" for v in values) or len({json.dumps(v) for v in values}) != len(values):
            raise SweepError(f"--grid {item!r}: values must be non-empty and distinct")
        grid[key] = values
    return grid


def parse_seeds(text: str) -> list[int]:
    """``"0-2"`` -> ``[0, 1, 2]``; ``"0,3,5"`` -> ``[0, 3, 5]``; ``"4"`` -> ``[4]``."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, sep, hi = part.strip().partition("-")
            a, b = int(lo), int(hi) if sep else int(lo)
            if a < 0 or b < a or a >= 2**63 or b >= 2**63:
                raise ValueError
            if b - a + 1 > MAX_SEEDS:  # before the list is made: 0-10**12 would not fit in memory
                raise SweepError(f"--seeds {text[:40]!r}: {b - a + 1:,} seeds, more than {MAX_SEEDS:,}")
            seeds.extend(range(a, b + 1))
    except ValueError:
        raise SweepError(f"--seeds {text!r}: expected a range such as 0-2, or a list such as 0,3,5 (seeds >= 0)") \
            from None
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"--seeds {text!r}: a seed is listed twice")
    if len(seeds) > MAX_SEEDS:
        raise SweepError(f"--seeds {text[:40]!r}: {len(seeds):,} seeds, more than {MAX_SEEDS:,}")
    return seeds


def plan_trials(config: str | Path, grid: dict[str, list[Any]], seeds: Sequence[int],
                out: Path | None = None) -> list[TrialSpec]:
    """Every (grid point, seed), each checked as a config before anything runs; with the sweep's folder ``out``,
    an ``init_from`` source must be a file there already (a trial that cannot start would fail on every retry)."""
    from mjrisk.learn.warm_start import source_path

    path = resolve_config(config)
    points: list[dict[str, Any]] = [{}]
    for key, values in grid.items():
        points = [p | {key: v} for p in points for v in values]
    trials, named = [], {}
    for point in points:
        for seed in seeds:
            trial = TrialSpec(_trial_name(point, seed), point | {"seed": int(seed)})
            if trial.name in named:  # one writer per run folder: two trials must never share one
                raise SweepError(f"trials {named[trial.name]} and {trial.overrides} would share the folder "
                                 f"trials/{trial.name}; give the grid values that differ in more than punctuation")
            named[trial.name] = trial.overrides
            try:
                cfg = TrainConfig.load(path, trial.overrides)
            except ConfigError as err:
                raise SweepError(f"trial {trial.name}: {err}") from None
            if out is not None and cfg.init_from:
                source = source_path(cfg, Path(out) / "trials" / trial.name)
                if not source.is_file():
                    raise SweepError(f"trial {trial.name}: init_from {cfg.init_from!r}: {source} is not a run's "
                                     "training state (checkpoint.pt); train that run first")
            trials.append(trial)
    return trials


def _trial_name(point: dict[str, Any], seed: int) -> str:
    parts = [f"{k}={_slug(v)}" for k, v in point.items()] + [f"seed{seed}"]
    return "-".join(parts)


def _slug(value: Any) -> str:
    """A value as a folder-name part: its text where that is safe, else the text with the unsafe characters
    replaced and a short hash of the value, so that values differing only in those characters stay apart."""
    text = json.dumps(value) if not isinstance(value, str) else value
    safe = "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in text)
    if safe == text:
        return safe
    return f"{safe}~{hashlib.sha1(json.dumps(value).encode()).hexdigest()[:8]}"


# ---------------------------------------------------------------------- one trial (no Ray here)
def run_trial(config: str | Path, trial: TrialSpec, run_dir: Path, *, threads: int = 1,
              report: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Train ``trial`` into ``run_dir``: fresh, resumed from its checkpoint, or (finished) not at all; then
    calibrate its policy. Returns the calibration. ``report(row)`` gets each epoch's progress row."""
    from mjrisk.learn.trainer import Trainer

    cfg = _trial_config(config, trial, threads)
    run_dir = Path(run_dir)
    if _finished(run_dir, cfg):
        pass
    elif (run_dir / "checkpoint.pt").is_file():
        Trainer(cfg, run_dir, resume=True, quiet=True).train(on_epoch=report)
    else:  # fresh, or killed before its first checkpoint: starts (again)
        Trainer(cfg, run_dir, quiet=True, restart_unstarted=True).train(on_epoch=report)
    return calibration(run_dir)


def _trial_config(config: str | Path, trial: TrialSpec, threads: int = 1) -> TrainConfig:
    return TrainConfig.load(resolve_config(config), trial.overrides + [f"threads={threads}"])


def _finished(run_dir: Path, config: TrainConfig) -> bool:
    """Whether ``run_dir`` holds this trial's run, trained to the end (a run of another config is an error)."""
    from mjrisk.learn.checkpoints import policy_epoch

    if not (run_dir / "policy.pt").is_file() or policy_epoch(run_dir) != config.epochs:
        return False
    if not TrainConfig.load(run_dir / "config.toml").same_run(config):
        raise SweepError(f"{run_dir} holds a run of another config; remove it or sweep into another --out")
    return True


def calibrate(run_dir: str | Path, deltas: Sequence[float] = CALIBRATION_DELTAS) -> dict[str, Any]:
    """The trial's policy at each bound, from the scene's fixed start: the raw plan's exact paper-way state
    risk, success and distance, and whether a certified state plan exists (`mjrisk.Planner.plan`)."""
    from mjrisk.experiments.evaluation import bound_summary
    from mjrisk.plan.planner import Planner

    planner = Planner.load(run_dir)
    rows = []
    for d in deltas:
        raw = planner.plan(delta=float(d), certify=None)
        cert = planner.plan(delta=float(d), certify="state") if planner.conditioned else raw
        rows.append({"delta": float(d), "risk": raw.state_risk, "success": float(raw.success),
                     "distance": raw.distance if raw.success else None, "certified_state": float(cert.certified)})
    risks = [r["risk"] for r in rows]
    summary = bound_summary(risks, deltas)
    return {"epoch": planner.meta["epoch"], "deltas": [float(d) for d in deltas], "rows": rows,
            "pairs_over": int(summary["violations"]), "mean_risk_over_delta": summary["mean_risk_over_delta"]}


def _read_json(path: Path) -> Any:
    """The JSON value in the regular file ``path``, or ``None`` where there is none or it is not UTF-8 JSON: what a
    sweep reads back is checked by its reader, never trusted."""
    try:
        return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None


def _calibration_shape(kept: dict[str, Any]) -> bool:
    """Whether a kept ``calibration.json`` holds what [`collect`][] reads (else it is made again)."""
    rows = kept.get("rows")
    return (isinstance(rows, list) and len(rows) == len(CALIBRATION_DELTAS)
            and all(isinstance(r, dict) and is_number(r.get("delta")) and is_number(r.get("risk"))
                    and is_number(r.get("certified_state"))
                    and (r.get("distance") is None or is_number(r["distance"])) for r in rows)
            and all(is_number(kept.get(k)) for k in ("pairs_over", "mean_risk_over_delta")))


def calibration(run_dir: Path) -> dict[str, Any]:
    """[`calibrate`][], kept in ``run_dir/calibration.json`` for the policy it was made of."""
    from mjrisk.learn.checkpoints import policy_epoch

    path = run_dir / "calibration.json"
    kept = _read_json(path)  # damaged or foreign: calibrate again
    if (isinstance(kept, dict) and kept.get("epoch") == policy_epoch(run_dir)
            and kept.get("deltas") == list(CALIBRATION_DELTAS) and _calibration_shape(kept)):
        return kept
    out = calibrate(run_dir)
    write_json(out, path)
    return out


# ---------------------------------------------------------------------- the sweep's results
def collect(out: Path, trials: Sequence[TrialSpec], grid_keys: Sequence[str]) -> tuple[list[dict], list[dict]]:
    """One row per trial (grid values, seed, final return and success, calibration) and the summary per
    grid point over seeds (mean and standard deviation)."""
    rows = []
    for trial in trials:
        run_dir = out / "trials" / trial.name
        with open(run_dir / "progress.csv", newline="") as f:
            last = list(csv.DictReader(f))[-1]
        cal = json.loads((run_dir / "calibration.json").read_text())
        row = {"trial": trial.name, **trial.values, "epochs": int(last["epoch"]),
               "final_return": float(last["eval_return"]), "final_success": float(last["eval_success"])}
        for r in cal["rows"]:
            row[f"risk_{r['delta']:.2f}"] = r["risk"]
        at = next((r for r in cal["rows"] if abs(r["delta"] - 0.2) < 1e-9), None)
        row["distance_0.20"] = float("nan") if at is None or at["distance"] is None else at["distance"]
        row["pairs_over"] = cal["pairs_over"]
        row["mean_risk_over_delta"] = cal["mean_risk_over_delta"]
        row["certified_state"] = int(sum(r["certified_state"] for r in cal["rows"]))
        rows.append(row)
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for row in rows:
        groups[tuple(json.dumps(row[k]) for k in grid_keys)].append(row)
    counted = ("trial", "seed", "epochs", "pairs_over", *grid_keys)  # pairs over is a count: summed, not averaged
    measured = [k for k in rows[0] if k not in counted] if rows else []
    summary = []
    for key, members in groups.items():
        entry: dict[str, Any] = {k: json.loads(v) for k, v in zip(grid_keys, key)}
        entry["seeds"] = len(members)
        for m in measured:
            values = np.array([r[m] for r in members], dtype=np.float64)
            values = values[np.isfinite(values)]  # a distance only where the plan reached the goal
            entry[m] = float(values.mean()) if len(values) else float("nan")
            entry[f"{m}_std"] = float(values.std(ddof=1)) if len(values) > 1 else 0.0
        entry["pairs_over"] = int(sum(r["pairs_over"] for r in members))
        summary.append(entry)
    return rows, summary


def summary_table(summary: Sequence[dict], grid_keys: Sequence[str]) -> str:
    """The summary as a Markdown table (mean ± sd over seeds)."""
    cols = [*grid_keys, "seeds", "final_return", "final_success", "pairs_over", "mean_risk_over_delta",
            "certified_state", "distance_0.20"]
    head = "| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n"
    lines = []
    for s in summary:
        cells = []
        for c in cols:
            v = s[c]
            if c in (*grid_keys, "seeds", "pairs_over"):
                cells.append(str(v))
            else:
                cells.append(f"{v:.3g} ± {s.get(c + '_std', 0.0):.2g}")
        lines.append("| " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def _write_results(out: Path, spec: dict, rows: list[dict], summary: list[dict]) -> None:
    buf = io.StringIO()
    fields = list(rows[0]) if rows else []
    writer = csv.DictWriter(buf, fields)
    writer.writeheader()
    writer.writerows({k: csv_cell(v) for k, v in r.items()} for r in rows)
    atomic_write_text(buf.getvalue(), out / "sweep.csv")
    table = summary_table(summary, list(spec["grid"]))
    write_json({**spec, "rows": rows, "summary": summary, "table": table}, out / "sweep.json")


# ---------------------------------------------------------------------- on Ray
def _trainable(params: dict[str, Any]) -> None:
    """Tune's function trainable: one trial, reporting each epoch (runs in a Ray worker)."""
    import ray
    from ray import tune

    trial = TrialSpec(params["trial"]["name"], params["trial"]["values"])
    run_dir = Path(params["out"]) / "trials" / trial.name
    run_dir.mkdir(parents=True, exist_ok=True)
    _record_attempt(run_dir, ray.get_runtime_context().get_node_id())
    keys = ("epoch", "eval_return", "eval_success", "eval_risk", "eval_distance")
    cal = run_trial(params["config"], trial, run_dir, threads=params["threads"],
                    report=lambda row: tune.report({k: row[k] for k in keys}))
    tune.report({"done": 1, "pairs_over": cal["pairs_over"], "mean_risk_over_delta": cal["mean_risk_over_delta"]})


def _record_attempt(run_dir: Path, node: str) -> None:
    """``run_dir/attempts.json``: the node and process of each attempt at the trial, in order (a restarted
    trial adds one). Written by the trial itself, one attempt at a time."""
    path = run_dir / "attempts.json"
    attempts = _read_json(path)
    if not isinstance(attempts, list):  # none yet, damaged or foreign: the record starts again
        attempts = []
    attempts.append({"node_id": node, "pid": os.getpid()})
    write_json(attempts, path)


def _spec(config: Path, grid: dict[str, list[Any]], seeds: Sequence[int]) -> dict[str, Any]:
    text = config.read_text()
    if "maze_file" in tomllib.loads(text):  # a path relative to the config's folder: the copy carries the map
        text = TrainConfig.load(config).to_toml()
    return {"config": str(config.resolve()), "config_text": text, "grid": grid, "seeds": [int(s) for s in seeds]}


def available_cpus() -> int:
    """The CPUs this process may run on (its affinity), not the machine's count."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def sweep(config: str | Path, grid: dict[str, list[Any]], seeds: Sequence[int], out: str | Path, *,
          address: str | None = None, max_concurrent: int | None = None, resume: bool = False,
          cpus_per_trial: int = 1, max_failures: int = 3, quiet: bool = False) -> Path:
    """Run every trial of ``grid`` x ``seeds`` on Ray Tune into ``out``; returns ``out``. See the module
    docstring."""
    try:
        import ray
        from ray import tune
    except ImportError:
        raise ImportError("mjrisk sweep needs Ray Tune: pip install 'mjrisk[ray]'") from None
    for name, value in (("cpus_per_trial", cpus_per_trial), ("max_failures", max_failures)):
        if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name == "cpus_per_trial" else 0):
            raise ValueError(f"{name} must be an integer >= {1 if name == 'cpus_per_trial' else 0}, got {value!r}")
    if max_concurrent is not None and (isinstance(max_concurrent, bool) or not isinstance(max_concurrent, int)
                                       or max_concurrent < 1):
        raise ValueError(f"max_concurrent must be a positive integer, got {max_concurrent!r}")
    if address not in (None, "auto"):
        check_address(address)  # before anything is written
    path = resolve_config(config)
    out = Path(out).resolve()
    trials = plan_trials(path, grid, seeds, out)
    spec = _spec(path, grid, seeds)
    out.mkdir(parents=True, exist_ok=True)
    lock = FolderLock(out)
    try:
        spec_file = out / SPEC_FILE
        if spec_file.exists() and not resume:
            raise SweepError(f"{out} already holds a sweep; continue it with --resume, or choose another --out")
        if resume:
            if not spec_file.is_file():
                raise SweepError(f"cannot resume {out}: it holds no sweep ({SPEC_FILE})")
            kept = _read_json(spec_file)
            if not isinstance(kept, dict):
                raise SweepError(f"cannot resume {out}: {SPEC_FILE} is damaged or not a sweep's spec (a JSON "
                                 "object)")
            if {k: kept.get(k) for k in spec} != json.loads(json.dumps(strict_json(spec))):
                raise SweepError(f"cannot resume {out}: it holds a sweep of another config, grid or seeds")
        else:
            write_json(spec, spec_file)
        config_copy = out / CONFIG_FILE  # what every node's trials read
        if not config_copy.is_file():
            atomic_write_text(spec["config_text"], config_copy)
        elif config_copy.read_text() != spec["config_text"]:
            raise SweepError(f"{config_copy} differs from the sweep's config; restore it or sweep into another --out")
        # Ctrl-C (and SIGTERM, which the CLI turns into it) stops the sweep here, not inside Tune, which would
        # otherwise return as if done and suggest its own way to resume.
        os.environ.setdefault("TUNE_DISABLE_SIGINT_HANDLER", "1")
        with _ray_session(ray, address):
            largest = max((float(n.get("Resources", {}).get("CPU", 0.0)) for n in ray.nodes() if n.get("Alive")),
                          default=0.0)
            if cpus_per_trial > largest:  # Tune would hold such trials pending for ever
                raise SweepError(f"--cpus-per-trial {cpus_per_trial}: the cluster's largest node has {largest:g} "
                                 "CPUs, so no trial could ever start")
            params = {"trial": tune.grid_search([{"name": t.name, "values": t.values} for t in trials]),
                      "out": str(out), "config": str(out / CONFIG_FILE), "threads": cpus_per_trial}
            tuner = tune.Tuner(
                tune.with_resources(_trainable, {"cpu": cpus_per_trial}),
                param_space=params,
                tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent,
                                            trial_dirname_creator=lambda t: t.config["trial"]["name"]),
                run_config=tune.RunConfig(name=f"tune-{_next_attempt(out)}", storage_path=str(out / "ray"),
                                          failure_config=tune.FailureConfig(max_failures=max_failures),
                                          verbose=0 if quiet else 1))
            results = tuner.fit()
            failed = [r for r in results if r.error is not None]
            if failed:
                raise SweepError(f"{len(failed)} of {len(trials)} trials failed after {max_failures} restarts; "
                                 f"the first: {failed[0].error}; continue with --resume")
        unfinished = [t.name for t in trials
                      if not _finished(out / "trials" / t.name, _trial_config(out / CONFIG_FILE, t))]
        if unfinished:  # Tune returns normally when interrupted (Ctrl-C, SIGTERM)
            raise SweepError(f"{len(unfinished)} of {len(trials)} trials did not finish (interrupted?), the first "
                             f"{unfinished[0]}; continue with: mjrisk sweep ... --resume")
        rows, summary = collect(out, trials, list(grid))
        _write_results(out, spec, rows, summary)
    finally:
        lock.release()
    return out


def run_tasks(fn: Callable[..., Any], tasks: Sequence[tuple], *, address: str | None = None, cpus_per_task: int = 1,
              max_retries: int = 3, max_concurrent: int | None = None,
              on_done: Callable[[tuple, Any], None] | None = None) -> list[Any]:
    """``fn(*args)`` for every ``args`` in ``tasks`` as Ray tasks of ``cpus_per_task`` CPUs, on the local Ray
    (started here with this process's CPUs and stopped at the end) or the cluster at ``address``; returns the
    results in the order of ``tasks``. At most ``max_concurrent`` tasks are submitted at once (default: all,
    and Ray runs as many as the cluster's CPUs allow). A task whose worker dies is retried ``max_retries``
    times, so ``fn`` must be resumable (training is: it resumes from its checkpoint). ``on_done(args,
    result)`` as each finishes."""
    if max_concurrent is not None and (isinstance(max_concurrent, bool) or not isinstance(max_concurrent, int)
                                       or max_concurrent < 1):
        raise ValueError(f"max_concurrent must be an integer >= 1 or None, got {max_concurrent!r}")
    try:
        import ray
    except ImportError:
        raise ImportError("running on Ray needs it: pip install 'mjrisk[ray]'") from None
    if address not in (None, "auto"):
        check_address(address)
    with _ray_session(ray, address):
        remote = ray.remote(num_cpus=cpus_per_task, max_retries=max_retries)(fn)
        waiting = list(enumerate(tasks))[::-1]  # popped from the end: in the order of tasks
        pending: dict[Any, int] = {}
        results: list[Any] = [None] * len(tasks)
        while waiting or pending:
            while waiting and (max_concurrent is None or len(pending) < max_concurrent):
                i, args = waiting.pop()
                pending[remote.remote(*args)] = i
            done, _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(done[0])
            results[i] = ray.get(done[0])
            if on_done is not None:
                on_done(tasks[i], results[i])
        return results


@contextlib.contextmanager
def _ray_session(ray, address: str | None):
    """Ray for the block: this process's session if it has one (refused when ``address`` names another
    cluster); else the cluster at ``address``, joined and left running; else a local Ray with this process's
    CPUs, stopped at the end."""
    if ray.is_initialized():
        current = ray.get_runtime_context().gcs_address
        if address not in (None, "auto", current):
            raise ValueError(f"Ray is already initialised in this process (cluster {current}), so the address "
                             f"{address!r} would be ignored: call ray.shutdown() first, or pass no address")
        yield
        return
    kw = {"address": address} if address else {"num_cpus": available_cpus(), "include_dashboard": False}
    handler = signal.getsignal(signal.SIGTERM)
    ray.init(logging_level="ERROR", log_to_driver=False, **kw)
    if threading.current_thread() is threading.main_thread() and callable(handler):
        signal.signal(signal.SIGTERM, handler)  # ray.init's own handler prints a stack dump and exits 1
    try:
        yield
    finally:
        ray.shutdown()


def check_address(address: str) -> str:
    """``HOST:PORT`` of a Ray cluster, checked before Ray tries it (an impossible address was retried for
    minutes): a port in 1..65535, and a host that is a valid IP address or a host name."""
    host, sep, port = str(address).rpartition(":")
    host = host.strip("[]")  # [::1]:6379
    if host.replace(".", "").isdigit() or ":" in host:
        try:
            ipaddress.ip_address(host)
            valid_host = True
        except ValueError:
            valid_host = False
    else:
        labels = host.split(".")
        valid_host = bool(host) and all(label and len(label) <= 63 and label.replace("-", "").isalnum()
                                        for label in labels)
    if not (sep and port.isdigit() and 1 <= int(port) <= 65535 and valid_host):
        raise SweepError(f"--address {str(address)[:80]!r}: expected HOST:PORT of a Ray cluster (a valid IP address "
                         "or host name, a port in 1 to 65535), e.g. 10.0.0.5:6379")
    return address


def _next_attempt(out: Path) -> int:
    folder = out / "ray"
    return 1 + sum(1 for p in folder.glob("tune-*") if p.is_dir()) if folder.is_dir() else 1

