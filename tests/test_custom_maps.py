"""A map of the user's through the whole pipeline (config, training, policy file, planner, CLI), random goals,
and the reasons a plan gives when nothing is certified."""

import json
import os
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

import mjrisk
from mjrisk.cli import main
from mjrisk.learn.checkpoints import POLICY_FORMAT, CheckpointError, atomic_save
from mjrisk.learn.config import MAX_MAZE_FILE_BYTES, ConfigError, TrainConfig
from mjrisk.learn.trainer import Trainer
from mjrisk.plan.planner import Planner, _reason
from mjrisk.sim.maze import MAX_SIDE, MIN_SEPARATION, Maze, MazeError
from tests.test_trainer import TINY

MAP = """
..........
..........
..S.......
..........
....##....
....##....
..........
.......G..
..........
..........
"""

# Two regions: a full wall row splits the map, so no start above it reaches a goal below it.
SPLIT = """
.......
.......
.......
#######
.......
.......
.......
"""


def custom(**changes) -> TrainConfig:
    return TrainConfig(**{**TINY, "env_id": "mjrisk/Maze-Point-v0", "maze_map": MAP, **changes})


def write_config(folder, text: str):
    path = folder / "cfg.toml"
    path.write_text(text)
    return path


# ---------------------------------------------------------------------- config
def test_maze_file_is_read_into_the_config_relative_to_its_folder(tmp_path):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "room.txt").write_text(MAP)
    cfg = TrainConfig.load(write_config(tmp_path, 'env_id = "mjrisk/Maze-Point-v0"\nmaze_file = "maps/room.txt"\n'))
    assert cfg.maze_map == MAP and cfg.maze_file == ""  # the resolved config holds the map, not the path
    again = TrainConfig.from_toml(cfg.to_toml())
    assert again == cfg
    assert cfg.env_kwargs() == {"maze_map": MAP}


@pytest.mark.parametrize("text, message", [
    ('maze_map = "S.G"\n', "maze_map applies to mjrisk/Maze-*-v0"),
    ('env_id = "mjrisk/Maze-Point-v0"\n', "maze_map: mjrisk/Maze-Point-v0 needs a map"),
    ('env_id = "mjrisk/Maze-Point-v0"\nmaze_map = "S.x.G"\n', "unknown character 'x'"),
    ('env_id = "mjrisk/Maze-Point-v0"\nmaze_map = "S....."\n', "no 'G' cell and no goal="),
    ('env_id = "mjrisk/Maze-Point-v0"\nmaze_map = "S....G"\nstart = [0.5]\n', "start must be a pair"),
    ('env_id = "mjrisk/Maze-Point-v0"\nmaze_map = "S....G"\nmaze_file = "m.txt"\n', "not both"),
    ('env_id = "mjrisk/Maze-Point-v0"\nmaze_file = "missing.txt"\n', "is not a regular file"),
    ('start = [1.0, 1.0]\n', "start applies to mjrisk/Maze-*-v0"),
])
def test_bad_maps_in_a_config_name_the_key(tmp_path, text, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        TrainConfig.load(write_config(tmp_path, text))


def test_maze_file_that_is_not_a_map_file_is_refused(tmp_path):
    (tmp_path / "dir.txt").mkdir()
    (tmp_path / "bin.txt").write_bytes(b"\xff\xfe\x00")
    (tmp_path / "big.txt").write_text("." * (MAX_MAZE_FILE_BYTES + 1))
    for name, message in (("dir.txt", "not a regular file"), ("bin.txt", "not UTF-8"), ("big.txt", "larger than")):
        with pytest.raises(ConfigError, match=f"maze_file '{name}'.*{message}"):
            TrainConfig.load(write_config(tmp_path, f'env_id = "mjrisk/Maze-Point-v0"\nmaze_file = "{name}"\n'))
    if hasattr(os, "mkfifo"):  # a FIFO would block a reader forever
        os.mkfifo(tmp_path / "fifo.txt")
        with pytest.raises(ConfigError, match="not a regular file"):
            TrainConfig.load(write_config(tmp_path, 'env_id = "mjrisk/Maze-Point-v0"\nmaze_file = "fifo.txt"\n'))


def test_a_map_larger_than_max_side_is_refused():
    with pytest.raises(MazeError, match=f"2 rows and {MAX_SIDE + 2} columns; a map has 1 to {MAX_SIDE}"):
        Maze.from_ascii("S" + "." * MAX_SIDE + "G\n" + "." * (MAX_SIDE + 2))
    with pytest.raises(MazeError, match=f"1 to {MAX_SIDE} rows and columns"):
        Maze(name="big", walls=np.zeros((MAX_SIDE + 1, 3), bool), start=(0.5, 0.5), goal=(1.5, 1.5))


# ---------------------------------------------------------------------- training and planning on it
def test_a_custom_map_trains_and_its_policy_file_carries_the_map(tmp_path, capsys):
    run = Trainer(custom(epochs=1, checkpoint_every=1), tmp_path / "run", quiet=True).train()
    meta = json.loads(torch.load(run / "policy.pt", weights_only=True)["meta"])
    assert meta["env_id"] == "mjrisk/Maze-Point-v0" and meta["maze_map"] == MAP
    assert meta["random_goal"] is False and meta["trained_goal"] == [7.5, 7.5]  # the G cell's centre
    planner = Planner.load(run)  # needs nothing but the folder: no map file anywhere
    assert planner.make_env().unwrapped.maze.to_ascii() == Maze.from_ascii(MAP).to_ascii()
    plan = planner.plan(delta=0.2, samples=8)
    assert plan.positions[0].tolist() == [2.5, 2.5] and plan.goal == (7.5, 7.5)
    assert plan.status in ("certified", "no certified plan")
    assert plan.certified == (plan.reason == "")
    assert main(["eval", str(run), "--deltas", "0.2", "--repeats", "1", "--rollouts", "20"]) == 0
    capsys.readouterr()
    assert main(["ira", "--policy", str(run), "--deltas", "0.2", "--repeats", "1", "--rollouts", "20"]) in (0, 1)
    assert "  Delta 0.2: " in capsys.readouterr().err  # progress as each bound is done
    out = tmp_path / "v.gif"
    assert main(["render", "--policy", str(run), "--goal", "8", "2", "--steps", "3", "--width", "64", "--height",
                 "64", "--out", str(out), "--certify", "none"]) == 0
    assert out.stat().st_size > 0


def test_a_policy_file_with_a_tampered_map_is_refused(tmp_path):
    run = Trainer(custom(epochs=1, checkpoint_every=1), tmp_path / "run", quiet=True).train()
    blob = torch.load(run / "policy.pt", weights_only=True)
    meta = json.loads(blob["meta"])
    for key, value, message in (("maze_map", "S.?.G", "unknown character"), ("maze_map", 7, "must be a str"),
                                ("random_goal", "yes", "random_goal"), ("trained_goal", [1], "trained_goal")):
        bad = tmp_path / f"bad_{key}.pt"
        atomic_save({"format": POLICY_FORMAT, "state_dict": blob["state_dict"],
                     "meta": json.dumps({**meta, key: value})}, bad)
        with pytest.raises(CheckpointError, match=message):
            Planner.load(bad)


# ---------------------------------------------------------------------- random goals
def test_random_goals_are_reachable_and_apart_from_the_start():
    for random_start in (False, True):
        env = gym.make("mjrisk/Maze-Point-v0", maze_map=SPLIT, start=(1.5, 3.5), goal=(5.5, 3.5),
                       random_start=random_start, random_goal=True).unwrapped
        starts, goals = [], []
        for seed in range(40):
            env.reset(seed=seed)
            start, goal = env.position, env.goal
            assert env.maze.region_of(start) == env.maze.region_of(goal) >= 0
            assert np.hypot(*(start - goal)) > max(MIN_SEPARATION, env.goal_radius)
            env.maze.check_point(tuple(start), what="start", radius=env.scene.radius)
            env.maze.check_point(tuple(goal), what="goal", radius=env.scene.radius)
            starts.append(tuple(start))
            goals.append(tuple(goal))
        assert len(set(goals)) == 40
        assert (len(set(starts)) == 40) == random_start
        regions = {env.maze.region_of(g) for g in goals}
        assert regions == ({0, 1} if random_start else {env.maze.region_of(env.maze.start)})


def test_a_goal_given_in_the_options_wins_over_random_goal():
    env = gym.make("mjrisk/OneObstacle-Point-v0", random_goal=True).unwrapped
    env.reset(seed=0, options={"goal": (8.0, 8.0)})
    assert env.goal.tolist() == [8.0, 8.0]


def test_random_goal_is_a_config_key_and_reaches_the_policy_file(tmp_path):
    run = Trainer(custom(epochs=1, checkpoint_every=1, random_goal=True), tmp_path / "run", quiet=True).train()
    planner = Planner.load(run)
    assert planner.random_goal
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a random-goal policy asked for another goal: no warning
        plan = planner.plan(goal=(8.5, 1.5), delta=0.2, samples=0)
    assert plan.goal == (8.5, 1.5) and "trained for the goal" not in plan.reason


# ---------------------------------------------------------------------- what a plan says
def test_a_fixed_goal_policy_asked_for_another_goal_says_so():
    planner = Planner.pretrained("OneObstacle-Point")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert planner.plan(delta=0.1).reason == ""
        assert planner.plan(goal=(9.0, 5.0), delta=0.1).reason == ""  # its own goal, given explicitly
    with pytest.warns(UserWarning, match=r"trained for the goal \(9, 5\) alone"):
        plan = planner.plan(goal=(5.0, 9.0), delta=0.1)
    assert not plan.certified and not plan.success  # it drives into the obstacle
    assert plan.reason.startswith("goal not reached") and "trained for the goal (9, 5)" in plan.reason
    assert "no certified plan (goal not reached" in str(plan)


def test_reasons_name_what_failed():
    def path(success, clear):
        return {"success": success, "clear": clear}

    assert _reason([path(False, False)] * 3) == "goal not reached at any conditioning tried"
    assert _reason([path(True, False), path(False, False)]) == "touches a wall at every conditioning tried"
    assert _reason([path(True, True), path(True, False)]) == "over the bound at every conditioning tried"
    assert _reason([path(True, True)], tested=False) == ""
    assert _reason([path(False, False)], "note", tested=False) == "goal not reached; note"


def test_a_start_or_goal_of_high_risk_is_warned_of():
    with pytest.warns(UserWarning, match=r"the start \(0.5, 0.5\) has immediate risk 0.3"):
        gym.make("mjrisk/Maze-Point-v0", maze_map="S..#\n...#\n...G")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for env_id in [i for i in mjrisk.env_ids() if "Maze-" not in i]:  # the shipped maps: clear of walls
            gym.make(env_id)


# ---------------------------------------------------------------------- the CLI
def test_ira_refuses_what_it_cannot_plan_before_solving(capsys, tmp_path):
    assert main(["ira", "--env", "mjrisk/TwoRooms-Dubins-v0"]) == 2
    assert "point mass only" in capsys.readouterr().err
    assert main(["ira", "--env", "mjrisk/Maze-Point-v0"]) == 2
    assert "needs a map" in capsys.readouterr().err
    (tmp_path / "m.txt").write_text(MAP)
    assert main(["ira", "--env", "mjrisk/OneObstacle-Point-v0", "--maze-map", str(tmp_path / "m.txt")]) == 2
    assert "applies to mjrisk/Maze-*-v0" in capsys.readouterr().err


def test_a_sweep_copies_the_map_of_a_maze_file_not_its_path(tmp_path):
    from mjrisk.experiments.sweep import _spec

    (tmp_path / "room.txt").write_text(MAP)
    config = write_config(tmp_path, 'env_id = "mjrisk/Maze-Point-v0"\nmaze_file = "room.txt"\nepochs = 2\n')
    text = _spec(config, {}, [0])["config_text"]
    copied = TrainConfig.from_toml(text)  # read elsewhere (the sweep's folder, another node): no file needed
    assert copied.maze_map == MAP and copied.maze_file == "" and copied.epochs == 2
    plain = write_config(tmp_path, 'epochs = 3\n')
    assert _spec(plain, {}, [0])["config_text"] == "epochs = 3\n"  # other configs are copied as written


def test_random_goals_skip_regions_too_small_for_a_start():
    # A 1 x 2 pocket (row 0) beside a large room: a goal drawn there has no start MIN_SEPARATION away in it.
    text = "..#######\n#########\n.........\n.........\n.........\n........."
    env = gym.make("mjrisk/Maze-Point-v0", maze_map=text, start=(3.5, 1.5), goal=(4.5, 7.5), random_start=True,
                   random_goal=True).unwrapped
    for seed in range(60):
        env.reset(seed=seed)
        assert env.maze.region_of(env.position) == env.maze.region_of(env.goal) != env.maze.region_of((0.5, 0.5))
