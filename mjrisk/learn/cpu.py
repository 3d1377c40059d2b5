"""The CPUs training may use, and a torch thread count that follows the ones the machine has free.

torch's intra-op threads wait for each other at the end of every operation, and an update is hundreds of small
operations. Beside another busy process, a thread that is descheduled holds its partner up for a whole time
slice: 4 epochs took 112 s of wall time with 2 threads on 2 cores next to other work, 57 s with 1. So
[`ThreadGovernor`][] sets the count before every epoch: the CPUs this process may use
([`usable_cpus`][]), less those that other processes kept busy during the previous epoch (``/proc/stat``).

A count that changes mid-run must not change the results. MKL picks its kernels by thread count (a run with 1
thread and one with 2 differ after the first update) unless it runs in its strict conditional numerical
reproducibility mode, which this module asks for (``MKL_CBWR=AUTO,STRICT``, unless the variable is set
already) on import, before the trainer's first matrix product. [`thread_invariant`][] checks that the mode
took: two updates of a small agent with 1 and with ``n`` threads must agree bit for bit. Where they don't (MKL
was initialised before, or another BLAS), the governor keeps one count for the whole run.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

os.environ.setdefault("MKL_CBWR", "AUTO,STRICT")

import torch  # noqa: E402

_CLOCK_TICKS = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def usable_cpus() -> int:
    """CPUs this process may run on: its affinity mask, capped by a cgroup v2 CPU quota (containers)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cpus = os.cpu_count() or 1
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            cpus = min(cpus, max(1, math.floor(int(quota) / int(period))))
    except (OSError, ValueError):
        pass
    return max(1, cpus)


def _busy_seconds() -> float | None:
    """CPU seconds the whole machine has spent busy since boot (``/proc/stat``: all but idle and iowait)."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    busy = sum(fields[:8]) - fields[3] - fields[4]  # user nice system idle iowait irq softirq steal
    return busy / _CLOCK_TICKS


class ThreadGovernor:
    """Chooses torch's intra-op thread count for the next stretch of work (an epoch).

    ``threads = N >= 1``: always N. ``threads = 0`` (auto): [`usable_cpus`][] less the CPUs other processes
    kept busy since the last call, at least 1; a fixed count where the machine's load can't be read, and a
    fixed count too where [`thread_invariant`][] says a change would alter the results.
    """

    def __init__(self, threads: int):
        self.cpus = usable_cpus()
        self.fixed = threads if threads > 0 else None
        self._mark = self._sample()  # the first choice sees the load during the check below
        if self.fixed is None and (self.cpus == 1 or _busy_seconds() is None or not thread_invariant(self.cpus)):
            self.fixed = self.cpus
        self.threads = self.fixed or self.cpus

    @staticmethod
    def _sample() -> tuple[float, float, float]:
        return time.monotonic(), _busy_seconds() or 0.0, time.process_time()

    def others_busy(self) -> float | None:
        """CPUs kept busy by other processes since the last reading; ``None`` (and no new reading) where that was
        under 50 ms ago, too short to tell."""
        now = self._sample()
        (t0, busy0, own0), (t1, busy1, own1) = self._mark, now
        if t1 - t0 < 0.05:
            return None
        self._mark = now
        return max(0.0, ((busy1 - busy0) - (own1 - own0)) / (t1 - t0))

    def choose(self) -> int:
        """Sets and returns the thread count for the next epoch."""
        others = None if self.fixed is not None else self.others_busy()
        if others is not None:
            self.threads = max(1, min(self.cpus, round(self.cpus - others)))
        torch.set_num_threads(self.threads)
        return self.threads


_INVARIANT: dict[tuple[int, tuple[int, ...], int], bool] = {}


def thread_invariant(threads: int, hidden: tuple[int, ...] = (256, 256), batch: int = 256) -> bool:
    """Whether two updates of a risk-SAC agent of these sizes give bit-identical weights with 1 and with
    ``threads`` torch threads in this process (cached; about 0.1 s; the global RNG is left as it was)."""
    key = (threads, tuple(hidden), batch)
    if key not in _INVARIANT:
        from mjrisk.learn.sac import Batch, RiskSAC

        before = torch.get_num_threads()
        states = []
        try:
            for n in (1, threads):
                torch.set_num_threads(n)
                with torch.random.fork_rng(devices=[]):
                    torch.manual_seed(0)
                    agent = RiskSAC(4, 2, conditioned=True, hidden=tuple(hidden))
                gen = torch.Generator().manual_seed(0)
                for _ in range(2):
                    rows = torch.rand(batch, 16, generator=gen)
                    agent.update(Batch(rows[:, :4], rows[:, 4:6] * 2 - 1, rows[:, 6] - 1, rows[:, 7:11],
                                       (rows[:, 11] < 0.1).float(), rows[:, 12], rows[:, 13], rows[:, 14] * 0.1,
                                       rows[:, 15], torch.ones(batch)), gen)
                states.append(torch.cat([p.detach().flatten() for p in agent.parameters()]))
        finally:
            torch.set_num_threads(before)
        _INVARIANT[key] = torch.equal(states[0], states[1])
    return _INVARIANT[key]
