"""Several training runs at once on one machine: a pool of processes, one run each, the CPUs split between them.

This is how ``mjrisk train --seeds`` and ``mjrisk reproduce --jobs`` train many runs. Measured on the 2-core
reference machine (``benchmarks/bench_seeds.py``, idle, the paper's sizes, medians of 5): two processes of one
thread each made 128.8 updates/s together, one process of two threads 87.7, and three agents batched into one
process's matrix products (every network an ensemble over agents, a prototype in the benchmark) 116.1. Each
product is already near its rate at these shapes, so batching agents saves only the per-operation overhead,
while two processes use both cores fully (two threads make one update only about 1.4x faster than one).
Each run's results do not depend on its thread count (`mjrisk.learn.cpu`), so a run trained in the pool is
bit-identical to the same run trained alone.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mjrisk.learn.config import TrainConfig
from mjrisk.learn.cpu import usable_cpus


def threads_per_job(jobs: int) -> int:
    """Torch threads for each of ``jobs`` runs sharing this process's CPUs."""
    return max(1, usable_cpus() // max(1, jobs))


def run_pool(fn: Callable[..., Any], calls: Sequence[tuple], jobs: int,
             on_done: Callable[[tuple, Any], None] | None = None) -> list[Any]:
    """``fn(*args)`` for every ``args`` in ``calls``, ``jobs`` at a time in fresh (spawned) processes; returns the
    results in the order of ``calls``. ``on_done(args, result)`` runs here as each finishes. The first failure
    cancels the calls not yet started, waits for the running ones, and is raised."""
    results: list[Any] = [None] * len(calls)
    with cf.ProcessPoolExecutor(max(1, jobs), mp_context=mp.get_context("spawn"), initializer=exit_with_parent,
                                initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(fn, *args): i for i, args in enumerate(calls)}
        for future in cf.as_completed(futures):
            if future.exception() is not None:
                pool.shutdown(wait=True, cancel_futures=True)
                raise future.exception()
            i = futures[future]
            results[i] = future.result()
            if on_done is not None:
                on_done(calls[i], results[i])
    return results


def exit_with_parent(parent: int, every_s: float = 1.0) -> None:
    """In a pool worker: end this process once ``parent`` is gone (killed, say, with no chance to stop its
    workers), instead of training on unseen. A run's files are written atomically, so a run ended mid-epoch
    resumes from its last checkpoint (``mjrisk train --resume``)."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def train_run(config: TrainConfig, run_dir: Path) -> Path:
    """Train ``config`` into ``run_dir`` (quietly, as a pool job): a new run, or the one there resumed or started
    again ([`mjrisk.learn.trainer.open_run`][])."""
    from mjrisk.learn.trainer import open_run

    return open_run(config, run_dir, quiet=True).train()
