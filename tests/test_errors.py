"""Errors that are one line and name what was wrong (issue 27, item 7): env keywords, policy files whose metadata
does not describe their weights, seeds, outputs that cannot be written, frame rates, echoed values."""

import json
import subprocess
import sys
import warnings

import gymnasium as gym
import pytest
import torch

import mjrisk  # noqa: F401
from mjrisk.learn.checkpoints import POLICY_FORMAT, CheckpointError, atomic_save, safe_load
from mjrisk.plan.planner import PRETRAINED_DIR, Planner
from mjrisk.sim.maze import MazeError


# ---------------------------------------------------------------------- env keywords
@pytest.mark.parametrize(("kwargs", "message"), [
    ({"radius": 1e-6}, "radius must be a number in"), ({"radius": True}, "radius must be a number in"),
    ({"goal_radius": 1e15}, "goal_radius must be at most the map's extent"),
    ({"goal_radius": True}, "goal_radius must be a finite number"),
    ({"width": float("inf")}, "width must be an integer"), ({"width": "a"}, "width must be an integer"),
    ({"height": 0}, "height must be an integer"), ({"width": True}, "width must be an integer"),
])
def test_env_keywords_are_checked_naming_the_keyword(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("mjrisk/OneObstacle-Point-v0", **kwargs)


@pytest.mark.parametrize("start", [3, (1, 1, 1), "ab"])
def test_a_custom_maps_start_must_be_a_pair(start):
    with pytest.raises(MazeError, match="start must be a pair"):
        gym.make("mjrisk/Maze-Point-v0", maze_map="S...G", start=start)


# ---------------------------------------------------------------------- policy files
def rewritten(tmp_path, meta_change=None, weights=None):
    blob = safe_load(PRETRAINED_DIR / "OneObstacle-Point.pt", POLICY_FORMAT)
    meta = json.loads(blob["meta"]) | (meta_change or {})
    state = {k: (weights(v) if weights else v) for k, v in blob["state_dict"].items()}
    atomic_save(blob | {"meta": json.dumps(meta), "state_dict": state}, tmp_path / "policy.pt")
    return tmp_path


def test_metadata_that_names_another_environment_than_its_weights_fit_is_refused_at_load(tmp_path):
    with pytest.raises(CheckpointError, match="observations of 4 and actions of 2, but that environment has 7"):
        Planner.load(rewritten(tmp_path, {"env_id": "mjrisk/TwoRooms-Dubins-v0"}))


@pytest.mark.parametrize("value", [float("nan"), 1e38])
def test_weights_that_no_training_makes_are_refused_at_load(tmp_path, value):
    with pytest.raises(CheckpointError, match="weights of magnitude"):
        Planner.load(rewritten(tmp_path, weights=lambda t: torch.full_like(t, value)))


def test_a_negative_epoch_is_refused(tmp_path):
    with pytest.raises(CheckpointError, match="'epoch' must be >= 0"):
        Planner.load(rewritten(tmp_path, {"epoch": -5}))


# ---------------------------------------------------------------------- command line
@pytest.mark.parametrize("argv", [["eval", "--pretrained", "OneObstacle-Point", "--seed", "-1"],
                                  ["render", "--seed", "-1"], ["ira", "--seed", str(2**70)],
                                  ["train", "one_obstacle", "--seed", "-3"],
                                  ["render", "--fps", "1e-300"], ["render", "--fps", "1000"]])
def test_seeds_and_frame_rates_out_of_range_are_usage_errors_naming_the_flag(argv, capsys):
    from mjrisk.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert f"argument {argv[argv.index(next(a for a in argv if a in ('--seed', '--fps')))]}" in err[-1]


def test_an_out_folder_that_is_a_file_is_one_line_with_nothing_after_it(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    done = subprocess.run([sys.executable, "-m", "mjrisk.cli", "train", "one_obstacle", "--set", "epochs=1",
                           "--out", str(blocker / "run")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Exception ignored" not in done.stderr, done.stderr


def test_outputs_that_cannot_be_written_are_said_before_the_work(tmp_path, monkeypatch, capsys):
    import os

    from mjrisk.cli import main

    folder = tmp_path / "read-only"
    folder.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if str(p) == str(folder) else real(p, mode, **kw))
    for argv in (["eval", "--pretrained", "OneObstacle-Point", "--json", str(folder / "x.json")],
                 ["render", "--out", str(folder / "x.gif")]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "cannot be written" in err[0]


def test_a_huge_value_is_not_echoed_back_whole(capsys):
    from mjrisk.cli import main

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["render", "--env", "x" * 1_000_000, "--steps", "1"]) == 2
    err = capsys.readouterr().err
    assert len(err) < 1000 and "1,000,002 characters" in err


def test_a_reset_that_raised_leaves_the_env_usable():
    """gymnasium 1.4.0's passive checker broke every later first step after a first reset that raised."""
    import numpy as np

    for env_id in ("mjrisk/OneObstacle-Point-v0", "mjrisk/Maze-Point-v0", "mjrisk/RandomMaze-Point-v0"):
        kwargs = {"maze_map": "S.........\n.........G"} if "/Maze-" in env_id else {}
        env = gym.make(env_id, **kwargs)
        with pytest.raises(MazeError):
            env.reset(seed=0, options={"start": (-5.0, 0.5)})
        env.reset(seed=0)
        assert np.isfinite(env.step(env.action_space.sample())[1])
