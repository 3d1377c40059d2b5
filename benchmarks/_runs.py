"""A run's last agent, for the benchmarks that look inside a training run (probe_measures, critic_at_starts)."""

from __future__ import annotations

import contextlib
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from mjrisk.learn.config import TrainConfig
from mjrisk.learn.trainer import Trainer, make_env


@contextlib.contextmanager
def last_agent(run_dir: Path) -> Iterator[tuple[TrainConfig, Trainer, object]]:
    """``(config, trainer, env)``: the run's config, a trainer resumed from its checkpoint (the policy training
    left, not the averaged exported one) and an environment from the fixed start with the training noise (what
    the probes run). It works on a copy of the run folder, so the run is never written."""
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / run_dir.name
        shutil.copytree(run_dir, run)
        config = TrainConfig.load(run / "config.toml")
        trainer = Trainer(config, run, resume=True, quiet=True)
        yield config, trainer, make_env(config.replace(random_start=False), train=True)
