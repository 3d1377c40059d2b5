"""``device``: CPU everywhere; CUDA where a GPU is present (skipped otherwise), refused cleanly where not."""

import csv

import pytest
import torch

from mjrisk.learn.config import ConfigError, TrainConfig
from mjrisk.learn.trainer import DETERMINISTIC_FIELDS, Trainer, TrainingError
from mjrisk.plan.planner import Planner

TINY = dict(epochs=3, steps_per_epoch=40, updates_per_epoch=10, warmup_steps=40, batch_size=32, hidden=(32, 32),
            eval_deltas=(0.1, 0.3), checkpoint_every=2, buffer_size=1000)


def rows(run_dir):
    with open(run_dir / "progress.csv", newline="") as f:
        return [{k: r[k] for k in DETERMINISTIC_FIELDS} for r in csv.DictReader(f)]


def test_device_must_be_cpu_or_cuda():
    for bad in ("tpu", "cuda:x", "CPU"):
        with pytest.raises(ConfigError, match="device"):
            TrainConfig(device=bad)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_cuda_without_a_gpu_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(TrainingError, match="sees no CUDA device"):
        Trainer(TrainConfig(**TINY, device="cuda"), tmp_path / "run", quiet=True)
    assert not (tmp_path / "run").exists()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_a_cuda_run_trains_resumes_exactly_and_loads_on_the_cpu(tmp_path):
    config = TrainConfig(**TINY, device="cuda")
    full = Trainer(config, tmp_path / "full", quiet=True).train()
    part = Trainer(config, tmp_path / "part", quiet=True).train(stop_after=2)
    Trainer(config, part, resume=True, quiet=True).train()
    assert rows(part) == rows(full)
    assert Trainer(config, tmp_path / "again", quiet=True).train() and rows(tmp_path / "again") == rows(full)
    weights = torch.load(full / "policy.pt", weights_only=True)["state_dict"]
    assert all(w.device.type == "cpu" for w in weights.values())
    assert len(Planner.load(full).plan(delta=0.2, certify=None).positions) > 1
