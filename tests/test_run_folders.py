"""Run folders that are always restartable or resumable (issue 27, items 2 and 3): the same ``mjrisk train``
command after a kill goes on, and resume reconciles ``progress.csv`` with the checkpoint or refuses, naming it."""

import csv

import pytest

from mjrisk import cli
from mjrisk.learn.config import TrainConfig
from mjrisk.learn.trainer import PROGRESS_FIELDS, Trainer, TrainingError, reconcile_progress
from tests.test_trainer import rows, tiny


def unstarted(tmp_path, name="run", **changes):
    """A run stopped after epoch 1, before its first checkpoint (every 5 epochs): config.toml and one row."""
    config = tiny(epochs=6, checkpoint_every=5, **changes)
    run = tmp_path / name
    Trainer(config, run, quiet=True).train(stop_after=1)
    assert not (run / "checkpoint.pt").exists() and len(rows(run)) == 1
    return config, run


def config_file(tmp_path, config):
    path = tmp_path / "tiny.toml"
    path.write_text(config.to_toml())
    return path


# ---------------------------------------------------------------------- restart or resume what is there
def test_the_same_command_restarts_a_run_stopped_before_its_first_checkpoint(tmp_path, capsys):
    config, run = unstarted(tmp_path)
    assert cli.main(["train", str(config_file(tmp_path, config)), "--out", str(run)]) == 0
    assert "stopped before its first checkpoint; starting it again" in capsys.readouterr().err
    alone = Trainer(config, tmp_path / "alone", quiet=True).train()
    assert rows(run) == rows(alone)


def test_resume_of_a_run_stopped_before_its_first_checkpoint_starts_it_again(tmp_path):
    config, run = unstarted(tmp_path)
    assert cli.main(["train", "--resume", str(run)]) == 0
    assert rows(run) == rows(Trainer(config, tmp_path / "alone", quiet=True).train())


def test_the_same_command_resumes_a_checkpointed_run_and_refuses_another_config(tmp_path, capsys):
    config = tiny(epochs=4, checkpoint_every=2)
    run = tmp_path / "run"
    Trainer(config, run, quiet=True).train(stop_after=3)  # checkpoint at 2, row 3 to redo
    path = config_file(tmp_path, config)
    assert cli.main(["train", str(path), "--out", str(run)]) == 0
    assert "resuming the run from its checkpoint" in capsys.readouterr().err
    assert rows(run) == rows(Trainer(config, tmp_path / "alone", quiet=True).train())
    assert cli.main(["train", str(path), "--out", str(run), "--set", "lr=1e-3", "--set", "gamma=0.9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds a run of another config (it differs in gamma, lr)" in err[0]


def test_a_rerun_of_seeds_finishes_the_unfinished_seeds(tmp_path):
    config = tiny(epochs=4, checkpoint_every=2)
    path, out = config_file(tmp_path, config), tmp_path / "runs"
    Trainer(config.replace(seed=0), out / "tiny-seed0", quiet=True).train()  # finished
    Trainer(config.replace(seed=1), out / "tiny-seed1", quiet=True).train(stop_after=3)  # killed after epoch 3
    Trainer(config.replace(seed=2, checkpoint_every=5, epochs=6), out / "tiny-seed2", quiet=True).train(stop_after=1)
    (out / "tiny-seed2" / "config.toml").write_text(config.replace(seed=2).to_toml())  # its config is this one
    (out / "tiny-seed2" / "checkpoint.pt").unlink(missing_ok=True)
    before = rows(out / "tiny-seed0")
    assert cli.main(["train", str(path), "--seeds", "0-2", "--jobs", "1", "--out", str(out)]) == 0
    assert rows(out / "tiny-seed0") == before
    for seed in (1, 2):
        alone = Trainer(config.replace(seed=seed), tmp_path / f"alone{seed}", quiet=True).train()
        assert rows(out / f"tiny-seed{seed}") == rows(alone)


def test_a_first_epoch_that_diverges_says_no_checkpoint_was_written(tmp_path):
    with pytest.raises(TrainingError, match="No checkpoint was written yet") as err:
        Trainer(tiny(epochs=6, checkpoint_every=5, lr=1e30, risk_lr=1e30), tmp_path / "run", quiet=True).train()
    assert "The last good checkpoint" not in str(err.value)


# ---------------------------------------------------------------------- progress.csv reconciled on resume
@pytest.fixture
def checkpointed(tmp_path):
    """A run checkpointed at epoch 2 that wrote row 3 before it stopped."""
    config = tiny(epochs=4, checkpoint_every=2)
    run = tmp_path / "run"
    Trainer(config, run, quiet=True).train(stop_after=3)
    return config, run


def resume(config, run):
    return Trainer(config, run, resume=True, quiet=True).train()


def test_a_torn_last_row_is_repaired(checkpointed, tmp_path):
    config, run = checkpointed
    progress = run / "progress.csv"
    progress.write_text(progress.read_text() + "1,,,,,,,,,,")  # a row torn by a kill
    resume(config, run)
    assert rows(run) == rows(Trainer(config, tmp_path / "alone", quiet=True).train())


@pytest.mark.parametrize(("damage", "message"), [
    (lambda lines: [], "does not begin with a progress.csv header"),
    (lambda lines: lines[:1], "holds the rows of epochs 1 to 0, the checkpoint is at epoch 2"),
    (lambda lines: ["epoch,x\n"] + lines[1:], "does not begin with a progress.csv header"),
    (lambda lines: lines[:1] + ["abc" + lines[1][1:]] + lines[2:], "line 2, is not epoch 1's row"),
    (lambda lines: lines[:1] + [lines[2], lines[1]] + lines[3:], "line 2, is not epoch 1's row"),
    (lambda lines: lines[:2] + [lines[2].rsplit(",", 3)[0] + "\n"] + lines[3:], "line 3, is not epoch 2's row"),
])
def test_progress_that_does_not_match_the_checkpoint_is_refused_naming_it(checkpointed, damage, message):
    config, run = checkpointed
    progress = run / "progress.csv"
    damaged = "".join(damage(progress.read_text().splitlines(keepends=True)))
    progress.write_text(damaged)
    with pytest.raises(TrainingError, match=message) as err:
        resume(config, run)
    assert str(progress) in str(err.value)
    assert progress.read_text() == damaged  # nothing repaired that is not a tail


def test_reconcile_keeps_exactly_the_checkpointed_rows(tmp_path):
    path = tmp_path / "progress.csv"
    header = ",".join(PROGRESS_FIELDS) + "\r\n"
    row = lambda e: ",".join([str(e), str(40 * e)] + ["0.5"] * (len(PROGRESS_FIELDS) - 2)) + "\r\n"  # noqa: E731
    path.write_text(header + row(1) + row(2) + row(3), newline="")
    reconcile_progress(path, 2)
    assert [r["epoch"] for r in csv.DictReader(path.read_text().splitlines())] == ["1", "2"]
    reconcile_progress(path, 2)  # nothing to do
    assert path.read_text().count("\n") == 3
    with pytest.raises(TrainingError, match="is not UTF-8"):
        path.write_bytes(header.encode() + b"\xff\xfe\n")
        reconcile_progress(path, 1)


def test_config_loaded_for_a_folder_is_the_one_compared(tmp_path):
    config, run = unstarted(tmp_path)
    assert TrainConfig.load(run / "config.toml").same_run(config)
