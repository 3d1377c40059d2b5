"""A run that starts from another run's networks (``init_from``, :mod:`mjrisk.learn.warm_start`)."""

import pytest
import torch

from mjrisk.learn import warm_start
from mjrisk.learn.checkpoints import CheckpointError
from mjrisk.learn.config import ConfigError, TrainConfig
from mjrisk.learn.trainer import Trainer
from tests.test_trainer import tiny as tiny_run


def tiny(**changes):
    """test_trainer's tiny run, 2 epochs with a checkpoint each."""
    return tiny_run(**{"epochs": 2, "checkpoint_every": 1, **changes})


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A finished tiny run of the state risk model with the dual constraint, seed 3."""
    runs = tmp_path_factory.mktemp("runs")
    return Trainer(tiny(constraint="dual", seed=3, delta_low=0.0), runs / "src-seed3", quiet=True).train()


def weights(agent, prefix):
    return {k: v.clone() for k, v in agent.state_dict().items() if k.split(".")[0] == prefix}


def test_a_warm_run_starts_from_the_sources_networks_not_its_multipliers(source):
    src = torch.load(source / "checkpoint.pt", weights_only=True)["agent"]
    config = tiny(constraint="dual", risk_model="swept", process_noise_std=0.5, seed=3, policy_average=5,
                  init_from="src-seed{seed}")  # a sibling run, named by its folder
    trainer = Trainer(config, source.parent / "warm", quiet=True)
    state = trainer.agent.state_dict()
    for key in ("policy", "q", "q_target", "er", "er_target", "log_alpha"):
        assert any(k.split(".")[0] == key for k in state)
        for k, v in state.items():
            if k.split(".")[0] == key:
                assert torch.equal(v, src[k]), k
    for k, v in state.items():  # the source kept no average: the new one starts at the source's policy
        if k.startswith("policy_avg."):
            assert torch.equal(v, src["policy." + k[len("policy_avg."):]])
    assert not torch.equal(state["dual.value"], src["dual.value"])  # the multipliers start afresh
    assert torch.equal(state["dual.value"], torch.full_like(state["dual.value"], config.lambda_er))
    fresh = Trainer(config.replace(init_from=""), source.parent / "fresh", quiet=True).agent.state_dict()
    assert not torch.equal(fresh["policy.head.weight"], src["policy.head.weight"])  # a fresh run differs
    run = trainer.train()
    assert TrainConfig.load(run / "config.toml").init_from == "src-seed{seed}"


def test_a_warm_run_resumes_from_its_own_checkpoint(source, tmp_path):
    copy = tmp_path / "src"
    copy.mkdir()
    (copy / "checkpoint.pt").write_bytes((source / "checkpoint.pt").read_bytes())
    config = tiny(constraint="dual", seed=3, init_from=str(copy))  # an absolute path
    Trainer(config, tmp_path / "warm", quiet=True).train(stop_after=1)
    (copy / "checkpoint.pt").unlink()  # the source is read once, at the start
    trainer = Trainer(config, tmp_path / "warm", resume=True, quiet=True)
    assert trainer.epoch == 1
    trainer.train()


@pytest.mark.parametrize(("changes", "message"), [
    ({"env_id": "mjrisk/TwoRooms-Dubins-v0"}, "env_id"),
    ({"hidden": (16, 16)}, "hidden"),
    ({"risk_ensemble": 2}, "risk_ensemble"),
    ({"algo": "sac", "lambda_er": 0.0}, "algo"),
])
def test_a_source_of_other_networks_is_refused_by_name(source, tmp_path, changes, message):
    config = tiny(constraint="dual", seed=3, init_from=str(source), **changes)
    with pytest.raises(ConfigError, match=message):
        Trainer(config, tmp_path / "warm", quiet=True)
    assert not (tmp_path / "warm").exists()  # refused before the run's folder was made


def test_a_missing_or_foreign_source_is_refused(source, tmp_path):
    with pytest.raises(ConfigError, match="is not a run's training state"):
        Trainer(tiny(init_from="nowhere-seed{seed}"), tmp_path / "warm", quiet=True)
    assert not (tmp_path / "warm").exists()
    with pytest.raises(ConfigError, match=r"init_from '.*policy.pt': .*not an mjrisk training state \(checkpoint.pt\): "
                                          r"it is an mjrisk policy file \(policy.pt\)"):
        Trainer(tiny(init_from=str(source / "policy.pt")), tmp_path / "warm", quiet=True)


def test_the_seed_is_substituted_as_text_never_formatted(tmp_path):
    config = tiny(seed=7, init_from="{seed.__class__}/{seed}/{0}")
    assert warm_start.source_path(config, tmp_path / "run") == tmp_path / "{seed.__class__}" / "7" / "{0}"


def test_a_source_whose_agent_is_not_tensors_is_refused(source, tmp_path):
    from mjrisk.learn.checkpoints import atomic_save, safe_load

    state = safe_load(source / "checkpoint.pt", "mjrisk-train-state-v1")
    state["agent"] = {k: v.tolist() for k, v in state["agent"].items()}  # a well-formed file, the wrong contents
    atomic_save(state, tmp_path / "checkpoint.pt")
    with pytest.raises(CheckpointError, match="without a readable agent"):
        Trainer(tiny(constraint="dual", seed=3, init_from=str(tmp_path)), tmp_path / "warm", quiet=True)
