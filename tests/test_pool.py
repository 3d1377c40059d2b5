"""Several runs at once: ``mjrisk train CONFIG --seeds``, and the pool under it."""

import csv

import pytest

from mjrisk import cli
from mjrisk.learn import pool
from mjrisk.learn.config import TrainConfig
from mjrisk.learn.trainer import DETERMINISTIC_FIELDS, Trainer

TINY = dict(epochs=3, steps_per_epoch=40, updates_per_epoch=10, warmup_steps=40, batch_size=32, hidden=(32, 32),
            eval_deltas=(0.1, 0.3), checkpoint_every=2, buffer_size=1000)


def rows(run_dir):
    with open(run_dir / "progress.csv", newline="") as f:
        return [{k: r[k] for k in DETERMINISTIC_FIELDS} for r in csv.DictReader(f)]


def test_train_seeds_writes_one_ordinary_run_per_seed(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TrainConfig(**TINY).to_toml())
    assert cli.main(["train", str(cfg), "--seeds", "0,2", "--jobs", "2", "--out", str(tmp_path / "runs")]) == 0
    printed = capsys.readouterr().out
    for seed in (0, 2):
        run = tmp_path / "runs" / f"tiny-seed{seed}"
        alone = Trainer(TrainConfig(**TINY, seed=seed), tmp_path / f"alone{seed}", quiet=True).train()
        assert rows(run) == rows(alone)  # the same run as one trained alone
        assert TrainConfig.load(run / "config.toml").seed == seed
        assert f"done: {run}/policy.pt" in printed
    # each is resumable as any run: a finished one has nothing left to do
    Trainer(TrainConfig.load(tmp_path / "runs" / "tiny-seed0" / "config.toml"), tmp_path / "runs" / "tiny-seed0",
            resume=True, quiet=True).train()
    assert len(rows(tmp_path / "runs" / "tiny-seed0")) == TINY["epochs"]


def test_train_seeds_refuses_before_training_anything(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TrainConfig(**TINY).to_toml())
    out = tmp_path / "runs"
    Trainer(TrainConfig(**{**TINY, "epochs": 1, "lr": 1e-3}, seed=1), out / "tiny-seed1", quiet=True).train()
    assert cli.main(["train", str(cfg), "--seeds", "0-1", "--out", str(out)]) == 2
    assert "tiny-seed1 holds a run of another config (it differs in lr)" in capsys.readouterr().err
    assert not (out / "tiny-seed0").exists()
    for argv, message in ((["--seeds", "0,1", "--seed", "3"], "drop --seed"),
                          (["--seeds", "1-0"], "--seeds '1-0'"),
                          (["--jobs", "2"], "--jobs applies to --seeds")):
        assert cli.main(["train", str(cfg), "--out", str(tmp_path / "x"), *argv]) == 2
        assert message in capsys.readouterr().err


def _fail_on_two(x):
    if x == 2:
        raise ValueError("two")
    return x * 10


def test_run_pool_returns_in_order_and_raises_the_first_failure():
    assert pool.run_pool(_fail_on_two, [(1,), (3,), (4,)], 2) == [10, 30, 40]
    with pytest.raises(ValueError, match="two"):
        pool.run_pool(_fail_on_two, [(1,), (2,), (3,)], 1)


_ORPHAN_PARENT = """
import os, sys, time
from mjrisk.learn import pool

def hang(path):
    with open(path, "w") as f:
        f.write(str(os.getpid()))
    time.sleep(120)

if __name__ == "__main__":
    pool.run_pool(hang, [(sys.argv[1],)], 1)
"""


def test_a_worker_ends_when_its_parent_is_killed(tmp_path):
    """A parent killed with no chance to stop its pool (SIGKILL) leaves no worker training on: each worker
    watches its parent and exits once it is gone."""
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "parent.py"
    script.write_text(_ORPHAN_PARENT)
    pid_file = tmp_path / "worker.pid"
    parent = subprocess.Popen([sys.executable, str(script), str(pid_file)], cwd=tmp_path)
    try:
        deadline = time.monotonic() + 60
        while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < deadline:
            time.sleep(0.1)
        worker = int(pid_file.read_text())
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            try:
                os.kill(worker, 0)  # still there (a zombie is reaped by init, not by us)
            except ProcessLookupError:
                break
            time.sleep(0.2)
        else:
            os.kill(worker, signal.SIGKILL)
            pytest.fail("the worker outlived its killed parent by 15 s")
    finally:
        if parent.poll() is None:
            parent.kill()


def test_seeds_with_pinned_threads_never_oversubscribe(tmp_path, capsys, monkeypatch):
    from mjrisk.learn.cpu import usable_cpus

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TrainConfig(**TINY).to_toml())
    cpus = usable_cpus()
    argv = ["train", str(cfg), "--seeds", "0-3", "--out", str(tmp_path / "runs"), "--set", f"threads={cpus}"]
    assert cli.main([*argv, "--jobs", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--jobs 2 with threads" in err[0] and "oversubscribe" in err[0]
    seen = {}
    monkeypatch.setattr(pool, "run_pool", lambda fn, calls, jobs, on_done=None: seen.update(jobs=jobs, calls=calls))
    assert cli.main(argv) == 0  # without --jobs: as many at once as the CPUs hold at that thread count
    assert seen["jobs"] == 1 and all(config.threads == cpus for config, _ in seen["calls"])
