import csv
import json
import math
import pickle

import numpy as np
import pytest
import torch

from mjrisk import cli
from mjrisk.learn.checkpoints import CheckpointError, UnsafeCheckpoint
from mjrisk.learn.config import TrainConfig
from mjrisk.learn.trainer import DETERMINISTIC_FIELDS, PROGRESS_FIELDS, Trainer, TrainingError
from mjrisk.plan.planner import Planner

TINY = dict(epochs=4, steps_per_epoch=40, updates_per_epoch=10, warmup_steps=40, batch_size=32, hidden=(32, 32),
            eval_deltas=(0.1, 0.3), checkpoint_every=2, buffer_size=1000)


def tiny(**changes):
    return TrainConfig(**{**TINY, **changes})


def rows(run_dir, fields=DETERMINISTIC_FIELDS):
    with open(run_dir / "progress.csv", newline="") as f:
        return [{k: r[k] for k in fields} for r in csv.DictReader(f)]


def test_tiny_run_writes_its_outputs(tmp_path):
    run = Trainer(tiny(), tmp_path / "run", quiet=True).train()
    assert sorted(p.name for p in run.iterdir() if not p.name.startswith("tb")) == [
        "checkpoint.pt", "config.toml", "policy.pt", "progress.csv"]  # no .lock: the writer removed it when done
    assert TrainConfig.load(run / "config.toml") == tiny()
    table = rows(run, PROGRESS_FIELDS)
    assert [int(r["epoch"]) for r in table] == [1, 2, 3, 4]
    assert [int(r["env_steps"]) for r in table] == [80, 120, 160, 200]
    assert [int(r["updates"]) for r in table] == [10, 20, 30, 40]
    for r in table:
        assert all(math.isfinite(float(r[k])) for k in PROGRESS_FIELDS if k not in ("train_return",))
        assert 0.0 <= float(r["eval_risk"]) <= 1.0 and 0.0 <= float(r["q_er_mean"]) <= 1.0
    blob = torch.load(run / "policy.pt", weights_only=True)
    meta = json.loads(blob["meta"])
    assert blob["format"] == "mjrisk-policy-v1" and meta["env_id"] == tiny().env_id
    assert meta["delta_range"] == [tiny().delta_low, tiny().delta_high]  # the certification search's ceiling
    assert not [p for p in run.iterdir() if p.name.startswith(".")]  # no temporaries, no lock


def test_same_seed_same_progress(tmp_path):
    a = Trainer(tiny(), tmp_path / "a", quiet=True).train()
    b = Trainer(tiny(), tmp_path / "b", quiet=True).train()
    c = Trainer(tiny(seed=1), tmp_path / "c", quiet=True).train()
    assert rows(a) == rows(b)
    assert rows(a) != rows(c)


@pytest.mark.parametrize("stop_after", [2, 3])  # 3: killed between checkpoints, the extra row is redone
@pytest.mark.parametrize("changes", [{}, {"risk_target": "mc", "budget": "remaining", "process_noise_std": 0.2},
                                     {"env_id": "mjrisk/TwoRooms-Dubins-v0", "algo": "sac", "lambda_er": 0.0}])
def test_resume_continues_exactly(tmp_path, stop_after, changes):
    config = tiny(**changes)
    full = Trainer(config, tmp_path / "full", quiet=True).train()
    part = Trainer(config, tmp_path / "part", quiet=True).train(stop_after=stop_after)
    assert len(rows(part)) == stop_after
    Trainer(config, part, resume=True, quiet=True).train()
    assert rows(part) == rows(full)


@pytest.mark.parametrize("changes", [{}, {"constraint": "dual", "policy_average": 2},
                                     {"buffer_size": 150}])  # 150: the buffer wraps in both runs
def test_a_run_extended_to_more_epochs_equals_one_trained_for_them(tmp_path, changes):
    """Resumed with more epochs, a finished run continues as if it had been configured for them from the start:
    the same rows and the same exported weights (its replay buffer grows into the longer run's)."""
    full = Trainer(tiny(epochs=6, **changes), tmp_path / "full", quiet=True).train()
    part = Trainer(tiny(epochs=4, **changes), tmp_path / "part", quiet=True).train()
    Trainer(tiny(epochs=6, **changes), part, resume=True, quiet=True).train()
    assert rows(part) == rows(full) and len(rows(full)) == 6
    a = torch.load(full / "policy.pt", weights_only=True)["state_dict"]
    b = torch.load(part / "policy.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert TrainConfig.load(part / "config.toml").epochs == 6  # the folder describes the longer run


def test_a_run_is_never_shortened_nor_resumed_with_other_changes(tmp_path):
    run = Trainer(tiny(epochs=4), tmp_path / "run", quiet=True).train()
    with pytest.raises(TrainingError, match="with 2 epochs: it was configured for 4"):
        Trainer(tiny(epochs=2), run, resume=True, quiet=True)
    with pytest.raises(TrainingError, match="another config"):
        Trainer(tiny(epochs=6, lr=1e-3), run, resume=True, quiet=True)


def test_a_buffer_that_overwrote_rows_cannot_grow():
    from mjrisk.learn.buffer import ReplayBuffer

    small = ReplayBuffer(3, 2, 2)
    for _ in range(4):  # the fourth row overwrote the first
        small.add(torch.zeros(small.width))
    with pytest.raises(ValueError, match="overwritten rows"):
        ReplayBuffer(10, 2, 2).load_state_dict(small.state_dict(), rows_added=4)
    grown = ReplayBuffer(10, 2, 2)
    exact = ReplayBuffer(3, 2, 2)
    for _ in range(3):
        exact.add(torch.ones(exact.width))
    grown.load_state_dict(exact.state_dict(), rows_added=3)
    assert (grown.size, grown.ptr) == (3, 3)


def test_resume_needs_a_training_state(tmp_path):
    with pytest.raises(TrainingError, match="no training state"):
        Trainer(tiny(), tmp_path / "empty", resume=True, quiet=True)
    Trainer(tiny(), tmp_path / "run", quiet=True).train(stop_after=2)
    with pytest.raises(TrainingError, match="another config"):
        Trainer(tiny(lr=1e-3), tmp_path / "run", resume=True, quiet=True)
    with pytest.raises(TrainingError, match="already holds a run"):
        Trainer(tiny(), tmp_path / "run", quiet=True)


def test_resume_with_another_thread_count(tmp_path):
    """threads is a performance setting: a run stopped with 2 threads goes on with 1."""
    Trainer(tiny(threads=2), tmp_path / "run", quiet=True).train(stop_after=2)
    Trainer(tiny(threads=1), tmp_path / "run", resume=True, quiet=True).train()
    assert len(rows(tmp_path / "run")) == tiny().epochs


def test_diverged_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    trainer = Trainer(tiny(), tmp_path / "run", quiet=True)
    trainer.train(stop_after=2)
    good = (tmp_path / "run" / "checkpoint.pt").read_bytes()
    real_update = trainer.agent.update

    def broken(batch, generator=None):
        out = real_update(batch, generator)
        out["loss_pi"] = torch.tensor(float("nan"))
        return out

    monkeypatch.setattr(trainer.agent, "update", broken)
    with pytest.raises(TrainingError, match="loss_pi became nan at epoch 3"):
        trainer.train()
    assert (tmp_path / "run" / "checkpoint.pt").read_bytes() == good
    assert len(rows(tmp_path / "run")) == 2


def test_a_crash_while_saving_leaves_the_previous_checkpoint(tmp_path, monkeypatch):
    trainer = Trainer(tiny(), tmp_path / "run", quiet=True)
    trainer.train(stop_after=2)
    good = (tmp_path / "run" / "checkpoint.pt").read_bytes()

    def dies_midway(obj, f, *args, **kwargs):
        f.write(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", dies_midway)
    with pytest.raises(KeyboardInterrupt):
        trainer.train()
    assert (tmp_path / "run" / "checkpoint.pt").read_bytes() == good
    assert not [p for p in (tmp_path / "run").iterdir() if p.name.startswith(".")]  # nor the lock


class _Evil:
    def __reduce__(self):
        return (open, ("/tmp/mjrisk-pwned", "w"))


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_files_that_need_unpickling_are_refused_not_executed(tmp_path):
    path = tmp_path / "policy.pt"
    with open(path, "wb") as f:
        pickle.dump({"format": "mjrisk-policy-v1", "payload": _Evil()}, f)
    with pytest.raises(UnsafeCheckpoint, match="refusing to load"):
        Planner.load(path)
    import os

    assert not os.path.exists("/tmp/mjrisk-pwned")
    torch.save({"format": "something-else"}, path)
    with pytest.raises(CheckpointError, match="not an mjrisk"):
        Planner.load(path)


def test_planner_plans_and_acts_in_batches(tmp_path):
    run = Trainer(tiny(), tmp_path / "run", quiet=True).train()
    planner = Planner.load(run)
    plan = planner.plan(delta=0.2)
    assert plan.positions.shape[1] == 2 and len(plan.actions) == len(plan.positions) - 1 == len(plan.risks)
    assert plan.positions[0] == pytest.approx([2.0, 5.0]) and plan.wall_time_s > 0
    assert isinstance(plan.success, bool) and plan.length >= 0
    obs = np.array([[2.0, 5.0, 9.0, 5.0], [3.0, 3.0, 9.0, 5.0], [7.0, 7.0, 9.0, 5.0]])
    a = planner.act(obs, np.array([0.1, 0.2, 0.3]))
    assert a.shape == (3, 2) and np.all(np.abs(a) <= 1.0)
    # One row and a batch of three go through different float32 kernels (MKL picks them by shape and CPU), which
    # may sum in another order; and act's conversion to the action box, low + (a + 1) * (high - low) / 2 in
    # float32, rounds a + 1 (near 1) to float32's spacing there, 6e-8 below 1 and 1.19e-7 (the epsilon) above,
    # whatever the action's own size: an action of 0.017 moved by 6e-8 on an AMD EPYC and under MKL_CBWR=COMPATIBLE,
    # 3.6e-6 of itself. So: a few ulps at the box's scale, 1 (4 eps = 4.8e-7), not a multiple of the action.
    assert planner.act(obs[:1], 0.1) == pytest.approx(a[:1], rel=1e-6, abs=4 * float(np.finfo(np.float32).eps))
    with pytest.raises(ValueError, match="delta"):
        planner.act(obs)
    again = Planner.load(run / "policy.pt").plan(start=(3.0, 3.0), delta=0.2)
    assert again.positions[0] == pytest.approx([3.0, 3.0])


def test_cli_train_resume_and_video(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TrainConfig(**TINY).to_toml())
    out = tmp_path / "run"
    assert cli.main(["train", str(cfg), "--out", str(out), "--set", "epochs=2", "--seed", "3",
                     "--video", str(tmp_path / "v.gif")]) == 0
    assert TrainConfig.load(out / "config.toml").seed == 3 and (tmp_path / "v.gif").exists()
    assert cli.main(["train", "--resume", str(tmp_path / "nowhere")]) == 2
    assert "no training state" in capsys.readouterr().err
    assert cli.main(["train", str(cfg), "--set", "lambda_er=-2", "--out", str(tmp_path / "x")]) == 2
    assert "lambda_er" in capsys.readouterr().err
    assert cli.main(["train", "--resume", str(out), "--set", "lr=0.01"]) == 2  # only epochs may change there
    assert "--set takes only epochs=N" in capsys.readouterr().err
    assert cli.main(["train", "--resume", str(out), "--out", str(tmp_path / "elsewhere")]) == 2  # was ignored
    assert "drop --out" in capsys.readouterr().err and not (tmp_path / "elsewhere").exists()
    assert cli.main(["train", "--resume", str(out), "--set", "epochs=3"]) == 0  # extended by one epoch
    assert TrainConfig.load(out / "config.toml").epochs == 3 and len(rows(out)) == 3


class _Stream:
    def __init__(self, tty):
        self.tty, self.text = tty, ""

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


@pytest.mark.parametrize("tty", [True, False])
def test_progress_bar_on_a_terminal_log_lines_otherwise(tty):
    from mjrisk.learn.trainer import Progress

    stream = _Stream(tty)
    bar = Progress(40, stream=stream)
    for epoch in range(1, 41):
        bar.update(epoch, {"eval_return": -10.0, "eval_success": 1.0, "eval_risk": 0.1})
    assert "ETA" in stream.text and "epoch 40/40" in stream.text
    if tty:
        assert "\r[" in stream.text and stream.text.endswith("\n")
    else:
        assert "\r" not in stream.text and stream.text.count("\n") == 21  # first epoch, every 2nd, last


def test_tensorboard_events_when_available(tmp_path, monkeypatch):
    from mjrisk.learn import trainer as trainer_module

    scalars = []

    class FakeWriter:
        def add_scalar(self, key, value, step):
            scalars.append((key, step))

        def close(self):
            scalars.append(("closed", -1))

    purges = []

    def writer(run_dir, purge_step=None):
        purges.append(purge_step)
        return FakeWriter()

    monkeypatch.setattr(trainer_module, "_tensorboard", writer)
    Trainer(tiny(epochs=2), tmp_path / "run", quiet=True).train()
    assert ("eval_risk", 2) in scalars and ("loss_q", 1) in scalars and scalars[-1] == ("closed", -1)
    # Killed after epoch 3 with its checkpoint at 2: the resumed run purges the killed run's events from 3 on.
    Trainer(tiny(), tmp_path / "part", quiet=True).train(stop_after=3)
    Trainer(tiny(), tmp_path / "part", resume=True, quiet=True).train()
    assert purges == [None, None, 3]


def test_pretrained_policies_ship_with_the_package(tmp_path, capsys):
    from mjrisk.plan.planner import PRETRAINED_DIR, pretrained_names

    assert "OneObstacle-Point" in pretrained_names()
    planner = Planner.pretrained("OneObstacle-Point")
    assert planner.env_id == "mjrisk/OneObstacle-Point-v0" and planner.conditioned
    blob = torch.load(PRETRAINED_DIR / "OneObstacle-Point.pt", weights_only=True)
    assert json.loads(blob["meta"])["epoch"] == 200  # the full config
    plan = planner.plan(delta=0.2)
    assert plan.success
    with pytest.raises(KeyError, match="shipped: .*OneObstacle-Point"):
        Planner.pretrained("Nope")
    assert cli.main(["eval", "--pretrained", "OneObstacle-Point", "--deltas", "0.2", "--repeats", "1",
                     "--rollouts", "50"]) == 0
    assert "0.2000" in capsys.readouterr().out
    out = tmp_path / "eval.json"
    for ceiling in ("0", "1"):  # never above Delta, and the whole input range: the swept policy uses its slack
        assert cli.main(["eval", "--pretrained", "OneObstacle-Point-swept", "--deltas", "0.2", "--repeats", "1",
                         "--rollouts", "50", "--certify", "closed_loop", "--ceiling", ceiling,
                         "--json", str(out)]) == 0
        row = json.loads(out.read_text())["rows"][0]
        assert (row["conditioned_delta"] > 0.2) == (ceiling == "1")  # measured: 0.2 passes with room to spare
    assert cli.main(["render", "--policy", "pretrained:OneObstacle-Point", "--out", str(tmp_path / "v.gif"),
                     "--width", "64", "--height", "64"]) == 0


def test_trained_policy_follows_the_remaining_budget_like_the_planner(tmp_path):
    """Videos (TrainedPolicy) and plans (Planner.plan) act alike for a remaining-budget policy."""
    import gymnasium as gym
    import numpy as np

    from mjrisk.plan.planner import Planner
    from mjrisk.plan.policies import TrainedPolicy

    run = Trainer(tiny(budget="remaining"), tmp_path / "run", quiet=True).train()
    plan = Planner.load(run).plan(delta=0.3, max_steps=6)
    policy, env = TrainedPolicy(str(run), 0.3), gym.make(tiny().env_id).unwrapped
    for _ in range(2):  # the second episode checks reset()
        obs, _ = env.reset(seed=0)
        policy.reset()
        actions = []
        for _ in range(len(plan.actions)):
            actions.append(policy(env, obs))
            obs, *_ = env.step(actions[-1])
        # The budget reaches the policy from two codings of the same risk (the env's info, ExactRisk.at): a float32
        # input one ulp apart moves an action by a few ulps of the action box's scale 1, whatever its size.
        np.testing.assert_allclose(actions, plan.actions, rtol=1e-6, atol=4 * float(np.finfo(np.float32).eps))
    assert policy._remaining != 0.3  # the budget did move
