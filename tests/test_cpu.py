"""The thread governor: counts that follow the free CPUs, and results that do not depend on the count.

Whether results depend on the thread count is the hardware's answer, not the tests': MKL's default kernels on
some CPUs (the Intel Xeon this was written on) split products by thread count, its code path on others (an AMD
EPYC, or ``MKL_CBWR=COMPATIBLE`` anywhere) may not, and another BLAS may ignore the strict mode altogether. So the tests
below measure it directly (two real runs, with 1 and with n threads) and hold the probe and the governor to that
measurement, whichever it is. ``.ci/run`` runs this file again under each MKL mode.
"""

import ast
import csv
import os
import subprocess
import sys

import pytest
import torch

from mjrisk.learn import cpu
from mjrisk.learn.config import ConfigError, TrainConfig
from mjrisk.learn.trainer import DETERMINISTIC_FIELDS, Trainer

# The paper's network and batch sizes (MKL threads only products this large), few updates.
FULL_SIZE = dict(epochs=2, steps_per_epoch=50, updates_per_epoch=5, warmup_steps=256, eval_deltas=(0.2,),
                 checkpoint_every=1, buffer_size=1000)


def affinity() -> int:
    """CPUs this process may run on (the affinity mask; all of them where the platform has none)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def rows(run_dir):
    with open(run_dir / "progress.csv", newline="") as f:
        return [{k: r[k] for k in DETERMINISTIC_FIELDS} for r in csv.DictReader(f)]


def same_results(a, b) -> bool:
    """Whether two run folders hold the same results: progress rows and exported weights, bit for bit."""
    wa, wb = (torch.load(r / "policy.pt", weights_only=True)["state_dict"] for r in (a, b))
    return rows(a) == rows(b) and wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


def test_usable_cpus_follows_the_affinity_mask():
    assert 1 <= cpu.usable_cpus() <= affinity()


@pytest.mark.skipif(affinity() < 2, reason="needs 2 CPUs")
def test_a_run_gives_the_same_results_with_1_and_2_threads_where_the_probe_says_so(tmp_path):
    """In this process (the strict mode mjrisk.learn.cpu asks for, unless MKL_CBWR was set before): runs with 1 and 2
    threads agree exactly where the probe says results do not depend on the count, and differ where it says
    they do (there the governor keeps one count). Which it is, is the hardware's answer; the next test checks
    the probe against a fresh process's runs."""
    one = Trainer(TrainConfig(**FULL_SIZE, threads=1), tmp_path / "one", quiet=True).train()
    two = Trainer(TrainConfig(**FULL_SIZE, threads=2), tmp_path / "two", quiet=True).train()
    assert same_results(one, two) == cpu.thread_invariant(2)


# A fresh process under one MKL mode: the probe's answer and the governor's fixed count (as a run with threads = 0
# meets them, before its first product), then two real runs of the paper's sizes, with 1 and with n threads:
# the direct measurement, made without the probe.
_PROBE_AND_RUNS = """
import ast, sys
from pathlib import Path
from mjrisk.learn import cpu
from mjrisk.learn.config import TrainConfig
from mjrisk.learn.trainer import Trainer
out, n, size = Path(sys.argv[1]), int(sys.argv[2]), ast.literal_eval(sys.argv[3])
governor = cpu.ThreadGovernor(0)
print(cpu.thread_invariant(n), governor.fixed)
for threads in (1, n):
    Trainer(TrainConfig(**size, threads=threads), out / str(threads), quiet=True).train()
"""


@pytest.mark.skipif(affinity() < 2, reason="needs 2 CPUs")
@pytest.mark.parametrize("mkl_cbwr", [
    "AUTO",  # MKL's default kernels: chosen by thread count on some CPUs (an Intel Xeon), not on others
    "COMPATIBLE",  # MKL's generic code path, as it runs on some other CPUs: here the results may not depend on it
    None,  # this process's own mode: the strict mode mjrisk.learn.cpu asks for (AUTO,STRICT), unless set before
])
def test_the_probe_agrees_with_a_direct_measurement(tmp_path, mkl_cbwr):
    """The probe says results do not depend on the thread count exactly where two real runs with 1 and with n
    threads agree bit for bit, whichever way this machine answers; the governor keeps one count where they
    differ (or where it has a single CPU), and none where they agree."""
    cpus = cpu.usable_cpus()
    n = max(2, cpus)  # the count the governor's own probe compares with 1 (2 where it has one CPU, so never probes)
    env = {**os.environ, "MKL_CBWR": os.environ["MKL_CBWR"] if mkl_cbwr is None else mkl_cbwr}
    out = subprocess.run([sys.executable, "-c", _PROBE_AND_RUNS, str(tmp_path), str(n), repr(FULL_SIZE)],
                         env=env, capture_output=True, text=True, check=True)
    probed, fixed = (ast.literal_eval(w) for w in out.stdout.splitlines()[0].split())
    measured = same_results(tmp_path / "1", tmp_path / str(n))
    assert probed == measured, f"MKL_CBWR={env['MKL_CBWR']}: the probe says {probed}, two runs say {measured}"
    keeps_one = cpus == 1 or cpu._busy_seconds() is None or not measured
    assert fixed == (cpus if keeps_one else None)
    if mkl_cbwr is None:  # mjrisk.learn.cpu's strict mode took in this process as in a fresh one that starts with it
        assert cpu.thread_invariant(n) == measured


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
