"""Sweeps (mjrisk.experiments.sweep): the grid, one trial as an ordinary run, and trials on a local Ray instance, with a
worker killed mid-run."""

import csv
import json
import os
import signal
import threading
import time

import pytest

from mjrisk.experiments.sweep import SweepError, TrialSpec, parse_grid, parse_seeds, plan_trials, run_trial
from mjrisk.learn.config import TrainConfig
from mjrisk.learn.trainer import DETERMINISTIC_FIELDS, Trainer

TINY = """env_id = "mjrisk/OneObstacle-Point-v0"
algo = "risk_sac"
epochs = {epochs}
steps_per_epoch = 40
updates_per_epoch = 10
warmup_steps = 40
batch_size = 32
hidden = [16, 16]
checkpoint_every = 1
eval_deltas = [0.2]
"""


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY.format(epochs=2))
    return path


def _progress(run_dir):
    with open(run_dir / "progress.csv", newline="") as f:
        return [{k: r[k] for k in DETERMINISTIC_FIELDS} for r in csv.DictReader(f)]


def _train_alone(config, overrides, run_dir):
    """What `mjrisk train CONFIG --set ...` writes, with one thread (a trial's)."""
    Trainer(TrainConfig.load(config, overrides + ["threads=1"]), run_dir, quiet=True).train()
    return _progress(run_dir)


# ---------------------------------------------------------------------- the grid
def test_grid_and_seeds_parse_and_refuse_what_they_cannot_run(tiny):
    assert parse_grid(["lambda_er=10,30", "hidden=[8, 8],[16, 16]", "constraint=penalty,lagrangian"]) == {
        "lambda_er": [10, 30], "hidden": [[8, 8], [16, 16]], "constraint": ["penalty", "lagrangian"]}
    assert parse_seeds("0-2") == [0, 1, 2] and parse_seeds("0,3,5") == [0, 3, 5] and parse_seeds("4") == [4]
    for bad, match in ((["lambda=1,2"], "not a config key"), (["seed=1,2"], "--seeds"), (["lambda_er"], "KEY="),
                       (["lambda_er=1,1"], "distinct"), (["lambda_er=1", "lambda_er=2"], "twice")):
        with pytest.raises(SweepError, match=match):
            parse_grid(bad)
    for bad in ("2-0", "x", "-1", "0,0"):
        with pytest.raises(SweepError, match="--seeds"):
            parse_seeds(bad)
    trials = plan_trials(tiny, parse_grid(["lambda_er=10,30"]), [0, 1])
    assert [t.name for t in trials] == ["lambda_er=10-seed0", "lambda_er=10-seed1", "lambda_er=30-seed0",
                                        "lambda_er=30-seed1"]
    assert trials[2].overrides == ["lambda_er=30", "seed=0"]
    with pytest.raises(SweepError, match="trial lambda_er=-1-seed0: .*lambda_er"):  # checked before any run
        plan_trials(tiny, parse_grid(["lambda_er=-1"]), [0])


def test_a_warm_start_source_that_is_not_there_is_refused_before_ray_starts(tiny, tmp_path):
    """Before: each such trial failed on every one of its three retries, 541 lines with 8 tracebacks."""
    with pytest.raises(SweepError, match="init_from 'a/b': .* is not a run's training state"):
        plan_trials(tiny, parse_grid(["init_from=a/b,a_b"]), [0], tmp_path / "sweep")
    source = tmp_path / "sweep" / "trials" / "src"
    source.mkdir(parents=True)
    (source / "checkpoint.pt").write_bytes(b"x")  # there: its content is checked when the trial starts
    assert len(plan_trials(tiny, parse_grid(["init_from=src"]), [0], tmp_path / "sweep")) == 1


def test_trial_folders_stay_apart_when_values_differ_only_in_punctuation(tiny, monkeypatch):
    from mjrisk.experiments import sweep as sweep_module

    names = {sweep_module._trial_name({"eval_deltas": v}, 0) for v in ([0.1, 0.2], [0.12], "a b", "a_b", "a/b")}
    assert len(names) == 5 and all("/" not in n and " " not in n for n in names)
    assert sweep_module._trial_name({"lambda_er": 10}, 3) == "lambda_er=10-seed3"  # safe text is kept as it is
    monkeypatch.setattr(sweep_module, "_slug", lambda value: "same")  # were two names ever to meet, say so
    with pytest.raises(SweepError, match="would share the folder trials/lambda_er=same-seed0"):
        plan_trials(tiny, parse_grid(["lambda_er=10,30"]), [0])


def test_a_trial_is_an_ordinary_run_and_resumes_from_where_it_was_killed(tiny, tmp_path):
    trial = TrialSpec("lambda_er=30-seed1", {"lambda_er": 30, "seed": 1})
    alone = _train_alone(tiny, trial.overrides, tmp_path / "alone")
    reported = []
    cal = run_trial(tiny, trial, tmp_path / "trial", report=reported.append)
    assert _progress(tmp_path / "trial") == alone and [r["epoch"] for r in reported] == [1, 2]
    assert len(cal["rows"]) == 8 and 0 <= cal["pairs_over"] <= 8
    assert json.loads((tmp_path / "trial" / "calibration.json").read_text()) == cal
    # Killed after its first epoch's checkpoint, the trial resumes and ends as the uninterrupted run.
    cfg = TrainConfig.load(tiny, trial.overrides + ["threads=1"])
    Trainer(cfg, tmp_path / "killed", quiet=True).train(stop_after=1)
    run_trial(tiny, trial, tmp_path / "killed")
    assert _progress(tmp_path / "killed") == alone
    # Killed before any checkpoint: nothing to resume from, so it starts again.
    (tmp_path / "early").mkdir()
    (tmp_path / "early" / "config.toml").write_text(cfg.to_toml())
    (tmp_path / "early" / "progress.csv").write_text(",".join(DETERMINISTIC_FIELDS) + "\n")
    run_trial(tiny, trial, tmp_path / "early")
    assert _progress(tmp_path / "early") == alone
    # Finished: kept as it is; a finished run of another config is not taken for this trial's.
    before = (tmp_path / "trial" / "progress.csv").stat().st_mtime_ns
    run_trial(tiny, trial, tmp_path / "trial")
    assert (tmp_path / "trial" / "progress.csv").stat().st_mtime_ns == before
    with pytest.raises(SweepError, match="another config"):
        run_trial(tiny, TrialSpec("lambda_er=10-seed1", {"lambda_er": 10, "seed": 1}), tmp_path / "trial")
    # What is not a regular file of ours is never removed to start again.
    (tmp_path / "odd").mkdir()
    (tmp_path / "odd" / "progress.csv").symlink_to(tmp_path / "trial" / "progress.csv")
    with pytest.raises(RuntimeError, match="not a regular file"):
        run_trial(tiny, trial, tmp_path / "odd")
    assert (tmp_path / "trial" / "progress.csv").stat().st_mtime_ns == before


# ---------------------------------------------------------------------- on Ray
@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    yield ray
    ray.shutdown()


def test_a_sweep_on_local_ray_writes_the_rows_of_ordinary_runs(local_ray, tiny, tmp_path):
    from mjrisk.experiments.sweep import sweep

    grid, out = parse_grid(["lambda_er=10,30"]), tmp_path / "sweep"
    sweep(tiny, grid, [0, 1], out, quiet=True)
    rows = list(csv.DictReader(open(out / "sweep.csv", newline="")))
    assert [(r["lambda_er"], r["seed"]) for r in rows] == [("10", "0"), ("10", "1"), ("30", "0"), ("30", "1")]
    for row in rows:
        trial = TrialSpec(row["trial"], {"lambda_er": int(row["lambda_er"]), "seed": int(row["seed"])})
        alone = _train_alone(tiny, trial.overrides, tmp_path / "alone" / trial.name)
        assert _progress(out / "trials" / trial.name) == alone  # every deterministic column
        assert float(row["final_return"]) == float(alone[-1]["eval_return"])
        for key in ("risk_0.05", "risk_0.40", "pairs_over", "certified_state"):
            assert row[key] != ""
    assert (out / "sweep_config.toml").read_text() == tiny.read_text()  # what the trials read, on any node
    summary = json.loads((out / "sweep.json").read_text())
    assert [s["lambda_er"] for s in summary["summary"]] == [10, 30] and summary["summary"][0]["seeds"] == 2
    assert "| lambda_er | seeds |" in summary["table"]
    with pytest.raises(SweepError, match="--resume"):  # the folder holds a sweep: one writer, no overwrite
        sweep(tiny, grid, [0, 1], out, quiet=True)
    with pytest.raises(SweepError, match="another config, grid or seeds"):
        sweep(tiny, grid, [0, 1, 2], out, resume=True, quiet=True)
    stamps = {p: p.stat().st_mtime_ns for p in (out / "trials").glob("*/progress.csv")}
    sweep(tiny, grid, [0, 1], out, resume=True, quiet=True)  # finished trials are kept
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    # Files read back are data, checked: a foreign calibration or attempts record is made again, a foreign
    # spec is a clear error naming it (before: an AttributeError, or a JSON message naming no file).
    from mjrisk.experiments.sweep import SPEC_FILE, _record_attempt, calibration

    run_dir = out / "trials" / rows[0]["trial"]
    kept = json.loads((run_dir / "calibration.json").read_text())
    no_certified = {**kept, "rows": [{k: v for k, v in r.items() if k != "certified_state"} for r in kept["rows"]]}
    for foreign in (b"[]", json.dumps({**kept, "rows": "none"}).encode(), json.dumps(no_certified).encode(), b"\x80"):
        (run_dir / "calibration.json").write_bytes(foreign)
        assert calibration(run_dir)["rows"] == kept["rows"]
    for foreign in (b"{}", b"\x80"):
        (run_dir / "attempts.json").write_bytes(foreign)
        _record_attempt(run_dir, "node")
        assert [a["node_id"] for a in json.loads((run_dir / "attempts.json").read_text())] == ["node"]
    for foreign in (b"[]", b"{", b"\x80"):
        (out / SPEC_FILE).write_bytes(foreign)
        with pytest.raises(SweepError, match=f"{SPEC_FILE} is damaged or not a sweep's spec"):
            sweep(tiny, grid, [0, 1], out, resume=True, quiet=True)


def test_a_trial_whose_worker_is_killed_restarts_and_ends_as_an_uninterrupted_run(local_ray, tmp_path):
    from mjrisk.experiments.sweep import sweep

    config = tmp_path / "six.toml"
    config.write_text(TINY.format(epochs=6))
    out = tmp_path / "sweep"
    run_dir = out / "trials" / "lambda_er=10-seed3"
    killed = []

    def kill_mid_run():
        deadline = time.time() + 300
        while time.time() < deadline:
            try:
                rows = len(_progress(run_dir))
                pid = json.loads((run_dir / "attempts.json").read_text())[0]["pid"]
            except (OSError, ValueError, KeyError, IndexError):
                rows = 0
            if 2 <= rows < 6:
                os.kill(pid, signal.SIGKILL)
                killed.append(rows)
                return
            time.sleep(0.05)

    watcher = threading.Thread(target=kill_mid_run)
    watcher.start()
    sweep(config, parse_grid(["lambda_er=10"]), [3], out, quiet=True)
    watcher.join()
    assert killed, "the worker was not killed mid-run"
    attempts = json.loads((run_dir / "attempts.json").read_text())
    assert len(attempts) == 2 and attempts[0]["pid"] != attempts[1]["pid"]  # restarted in a new worker
    assert _progress(run_dir) == _train_alone(config, ["lambda_er=10", "seed=3"], tmp_path / "alone")


def test_the_reproductions_training_on_ray_writes_what_the_process_pool_writes(local_ray, tmp_path):
    import mjrisk.experiments.reproduce as repro
    from tests.test_reproduce import TINY as BUDGET

    tasks = [("one_obstacle", 0), ("one_obstacle_sac", 1)]
    on_ray = repro._train_all(tasks, tmp_path / "ray", BUDGET, repro.Stages(2), 1, ray="local")
    pooled = repro._train_all(tasks, tmp_path / "pool", BUDGET, repro.Stages(2), 2)
    assert [r.name for r in on_ray] == [r.name for r in pooled] == ["one_obstacle-seed0", "one_obstacle_sac-seed1"]
    for a, b in zip(on_ray, pooled):
        assert _progress(a) == _progress(b) and TrainConfig.load(a / "config.toml").threads == 1


def test_more_cpus_per_trial_than_any_node_has_is_refused_not_left_pending(local_ray, tiny, tmp_path):
    from mjrisk.experiments.sweep import sweep

    with pytest.raises(SweepError, match="--cpus-per-trial 1000: the cluster's largest node has 2 CPUs"):
        sweep(tiny, parse_grid(["lambda_er=10"]), [0], tmp_path / "sweep", cpus_per_trial=1000, quiet=True)


def test_a_session_already_started_is_used_and_another_address_refused(local_ray):
    from mjrisk.experiments.sweep import run_tasks

    here = local_ray.get_runtime_context().gcs_address
    for address in (None, "auto", here):  # this process's session: no second one is started
        assert run_tasks(lambda x: -x, [(-1,), (-2,)], address=address) == [1, 2]
    assert local_ray.is_initialized()  # and it is left running for its owner
    with pytest.raises(ValueError, match="already initialised.*10.9.9.9:6379"):
        run_tasks(lambda x: -x, [(-1,)], address="10.9.9.9:6379")


def _meets_the_next(folder: str, i: int, wait: float) -> bool:
    """A task that says it has started; task 0 then waits up to ``wait`` seconds to see task 1 start."""
    open(os.path.join(folder, f"{i}.started"), "w").close()
    deadline = time.monotonic() + wait
    while i == 0 and time.monotonic() < deadline:
        if os.path.exists(os.path.join(folder, "1.started")):
            return True
        time.sleep(0.05)
    return False


def test_tasks_on_ray_run_at_most_max_concurrent_at_once(local_ray, tmp_path):
    from mjrisk.experiments.sweep import run_tasks

    capped, free = tmp_path / "capped", tmp_path / "free"
    capped.mkdir(), free.mkdir()
    # One at a time, task 1 is not submitted before task 0 has returned: task 0 never sees it start.
    assert run_tasks(_meets_the_next, [(str(capped), i, 3.0) for i in range(3)], max_concurrent=1)[0] is False
    # The control: uncapped, the cluster's two CPUs run tasks 0 and 1 together (however slowly workers start).
    assert run_tasks(_meets_the_next, [(str(free), i, 120.0) for i in range(3)])[0] is True


def test_max_concurrent_is_checked():
    from mjrisk.experiments.sweep import run_tasks

    with pytest.raises(ValueError, match="max_concurrent"):
        run_tasks(abs, [(1,)], max_concurrent=0)


@pytest.mark.parametrize("address", ["256.0.0.1:1", "host:0", "host", "a b:1", "10.0.0.5:99999"])
def test_an_impossible_address_is_refused_before_anything_is_written(address, tiny, tmp_path):
    from mjrisk.experiments.sweep import check_address, sweep

    with pytest.raises(SweepError, match="expected HOST:PORT"):
        check_address(address)
    pytest.importorskip("ray")
    with pytest.raises(SweepError, match="expected HOST:PORT"):
        sweep(tiny, parse_grid(["lambda_er=10"]), [0], tmp_path / "sweep", address=address, quiet=True)
    assert not (tmp_path / "sweep").exists()  # no sweep_spec.json left behind
    for fine in ("10.0.0.5:6379", "localhost:6379", "[::1]:6379", "head-1.example.org:6379"):
        assert check_address(fine) == fine


def test_sigterm_unwinds_a_sweep_like_ctrl_c(tmp_path):
    """Before: Ray's own SIGTERM handler printed a stack dump and exited 1."""
    import subprocess
    import sys

    pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    config = tmp_path / "slow.toml"
    config.write_text(TINY.format(epochs=200))
    proc = subprocess.Popen([sys.executable, "-m", "mjrisk.cli", "sweep", str(config), "--grid", "lambda_er=10",
                             "--seeds", "0", "--out", str(tmp_path / "sweep")], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((tmp_path / "sweep").glob("trials/*/progress.csv")):
        time.sleep(0.5)  # a trial is training: Ray and Tune are up
    proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "mjrisk sweep: interrupted", err
    assert "Traceback" not in err
