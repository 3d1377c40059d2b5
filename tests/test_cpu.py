"""The thread governor: counts that follow the free CPUs, and results that do not depend on the count."""

import csv
import os
import subprocess
import sys

import pytest
import torch

from mjrisk import cpu
from mjrisk.config import ConfigError, TrainConfig
from mjrisk.trainer import DETERMINISTIC_FIELDS, Trainer

# The paper's network and batch sizes (MKL threads only products this large), few updates.
FULL_SIZE = dict(epochs=2, steps_per_epoch=50, updates_per_epoch=5, warmup_steps=256, eval_deltas=(0.2,),
                 checkpoint_every=1, buffer_size=1000)


def rows(run_dir):
    with open(run_dir / "progress.csv", newline="") as f:
        return [{k: r[k] for k in DETERMINISTIC_FIELDS} for r in csv.DictReader(f)]


def test_usable_cpus_follows_the_affinity_mask():
    assert 1 <= cpu.usable_cpus() <= len(os.sched_getaffinity(0))


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs 2 CPUs")
def test_a_run_gives_the_same_results_with_1_and_2_threads(tmp_path):
    one = Trainer(TrainConfig(**FULL_SIZE, threads=1), tmp_path / "one", quiet=True).train()
    two = Trainer(TrainConfig(**FULL_SIZE, threads=2), tmp_path / "two", quiet=True).train()
    assert rows(one) == rows(two)
    a, b = (torch.load(r / "policy.pt", weights_only=True)["state_dict"] for r in (one, two))
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs 2 CPUs")
def test_the_probe_detects_results_that_depend_on_the_thread_count():
    """Without MKL's strict mode, an update with 2 threads differs from one with 1: the probe must say so (and
    the governor then keeps one count)."""
    code = ("from mjrisk import cpu; g = cpu.ThreadGovernor(0); "
            "print(cpu.thread_invariant(2), g.fixed)")
    env = {**os.environ, "MKL_CBWR": "AUTO"}  # MKL's default kernels, chosen by thread count
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", str(cpu.usable_cpus())]
    assert cpu.thread_invariant(2)  # this process: the strict mode that mjrisk.cpu asks for


def test_pinned_threads_stay_pinned():
    governor = cpu.ThreadGovernor(1)
    assert governor.choose() == 1 and torch.get_num_threads() == 1


def test_auto_threads_leave_the_cpus_that_others_keep_busy(monkeypatch):
    clock = {"t": 0.0, "busy": 0.0, "own": 0.0}
    monkeypatch.setattr(cpu, "_busy_seconds", lambda: clock["busy"])
    monkeypatch.setattr(cpu.time, "monotonic", lambda: clock["t"])
    monkeypatch.setattr(cpu.time, "process_time", lambda: clock["own"])
    monkeypatch.setattr(cpu, "usable_cpus", lambda: 4)
    monkeypatch.setattr(cpu, "thread_invariant", lambda threads: True)
    governor = cpu.ThreadGovernor(0)
    before = torch.get_num_threads()
    try:
        assert governor.choose() == 4  # an idle machine
        clock.update(t=1.0, busy=3.0, own=1.0)  # others kept 2 CPUs busy during that second
        assert governor.choose() == 2
        clock.update(t=2.0, busy=7.0, own=4.5)  # 0.5 CPU of others
        assert governor.choose() == 4  # 3.5 CPUs free: 4 threads
        clock.update(t=3.0, busy=11.0, own=5.0)  # others took all 4 CPUs: still 1 thread
        assert governor.choose() == 1
    finally:
        torch.set_num_threads(before)


def test_threads_must_not_be_negative():
    with pytest.raises(ConfigError, match="threads"):
        TrainConfig(threads=-1)
