"""What is refused before any work: noise below what the estimators resolve, statistics that mean nothing, sizes
past a documented ceiling, maps whose goal cannot be reached (issue 27, items 4 to 6)."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import mjrisk  # noqa: F401
from mjrisk.learn.config import ConfigError, TrainConfig, resolve_config
from mjrisk.limits import MAX_RISK_SAMPLES, MAX_STEPS, MIN_SIGMA
from mjrisk.plan.planner import Planner
from mjrisk.risk.state import ExactRisk, immediate_risk, make_estimator
from mjrisk.risk.swept import SweptRisk
from mjrisk.sim.maze import MazeError, get_maze


@pytest.fixture(scope="module")
def planner():
    return Planner.pretrained("OneObstacle-Point")


# ---------------------------------------------------------------------- noise the estimators resolve
@pytest.mark.parametrize("sigma", [1e-310, 1e-7, True, float("nan"), 0.0])
def test_noise_below_the_floor_is_refused_by_every_reader(sigma):
    with pytest.raises(ValueError, match="risk_noise_std"):
        gym.make("mjrisk/OneObstacle-Point-v0", risk_noise_std=sigma)
    with pytest.raises(ValueError, match="sigma"):
        make_estimator("OneObstacle", sigma=sigma)
    if not isinstance(sigma, bool):
        with pytest.raises(ConfigError, match="risk_noise_std"):
            TrainConfig.load(resolve_config("one_obstacle"), [f"risk_noise_std={sigma!r}"])


def test_the_closed_form_is_finite_at_the_floor_on_every_breakpoint_and_corner():
    maze = get_maze("TwoRooms")
    est = ExactRisk(maze, radius=0.1, sigma=MIN_SIGMA)
    xs, ys = np.meshgrid(est._xs, est._ys, indexing="ij")  # where the closed form's pieces meet
    points = np.concatenate([np.stack([xs.ravel(), ys.ravel()], 1), est._corners[:, :2]])
    assert np.isfinite(est(points)).all()
    assert all(np.isfinite(est.at(float(x), float(y))) for x, y in points[::7])
    assert ((est(points) >= 0) & (est(points) <= 1)).all()


# ---------------------------------------------------------------------- risk arguments
@pytest.mark.parametrize(("kwargs", "name"), [
    ({"radius": -1.0}, "radius"), ({"radius": float("nan")}, "radius"), ({"radius": 5.0}, "radius"),
    ({"radius": True}, "radius"), ({"method": "mc", "samples": 2.5}, "samples"),
    ({"method": "mc", "samples": True}, "samples"), ({"method": "mc", "samples": MAX_RISK_SAMPLES + 1}, "samples"),
])
def test_risk_queries_check_their_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        immediate_risk("OneObstacle", np.array([[2.0, 2.0]]), rng=np.random.default_rng(0), **kwargs)


def test_sample_counts_have_a_ceiling_everywhere_they_allocate():
    with pytest.raises(ValueError, match=r"risk_samples must be an integer in \[1, 1,000,000\]"):
        gym.make("mjrisk/OneObstacle-Point-v0", risk_samples=10**9)
    with pytest.raises(ValueError, match="risk_samples"):
        SweptRisk(get_maze("OneObstacle"), samples=10**9)


# ---------------------------------------------------------------------- plan arguments, before any rollout
@pytest.mark.parametrize(("kwargs", "name"), [
    ({"alpha": 1.0}, "alpha"), ({"alpha": 5.0}, "alpha"), ({"alpha": 20.0}, "alpha"), ({"alpha": -1}, "alpha"),
    ({"alpha": 0.0}, "alpha"), ({"alpha": True}, "alpha"),
    ({"samples": 10**9}, "samples"), ({"rollouts": 10**9}, "rollouts"), ({"max_rollouts": 10**9}, "max_rollouts"),
    ({"max_steps": 10**12}, "max_steps"), ({"max_evals": 10**6}, "max_evals"),
    ({"seed": -1}, "seed"), ({"seed": 2**70}, "seed"), ({"seed": 1.5}, "seed"),
])
def test_plan_refuses_statistics_and_sizes_that_mean_nothing(planner, kwargs, name):
    with pytest.raises(ValueError, match=f"^{name} "):
        planner.plan(delta=0.2, certify="closed_loop", **kwargs)


def test_the_largest_step_count_allowed_still_ends(planner):
    plan = planner.plan(goal=(0.5, 0.5), delta=0.2, max_steps=MAX_STEPS, certify=None)  # the goal is never reached
    assert len(plan.positions) <= MAX_STEPS + 1


# ---------------------------------------------------------------------- maps
def test_a_map_whose_goal_cannot_be_reached_from_its_start_is_refused():
    sealed = "S#...\n##...\n....G"
    with pytest.raises(MazeError, match=r"goal \(2.5, 4.5\) cannot be reached from start \(0.5, 0.5\)"):
        gym.make("mjrisk/Maze-Point-v0", maze_map=sealed)
    gym.make("mjrisk/Maze-Point-v0", maze_map=sealed, random_goal=True)  # goals drawn in the start's region


def test_random_starts_are_drawn_where_the_goal_can_be_reached():
    two_regions = "..#......\n..#......\n###......\n.........\n........G"
    env = gym.make("mjrisk/Maze-Point-v0", maze_map=two_regions, start=(4.5, 0.5), random_start=True).unwrapped
    goal_region = env.maze.region_of(env.maze.goal)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for seed in range(40):
            env.reset(seed=seed)
            assert env.maze.region_of(tuple(env.position)) == goal_region


# ---------------------------------------------------------------------- training on a risk that is not a number
def test_a_non_finite_risk_stops_training_with_the_cause_named(tmp_path):
    from mjrisk.learn.trainer import Trainer, TrainingError
    from tests.test_trainer import tiny

    trainer = Trainer(tiny(epochs=1), tmp_path / "run", quiet=True)

    class NotANumber:  # an estimator gone wrong (what sigma = 1e-310 did at breakpoints before the floor)
        def at(self, x, y):
            return float("nan")

    trainer.env.unwrapped.risk = NotANumber()
    with pytest.raises(TrainingError, match="returned risk nan"):
        trainer.train()


def test_progress_csv_leaves_what_was_never_measured_empty(tmp_path):
    import csv

    from mjrisk.learn.trainer import Trainer
    from tests.test_trainer import tiny

    run = Trainer(tiny(epochs=1, steps_per_epoch=5, warmup_steps=0, updates_per_epoch=0), tmp_path / "run",
                  quiet=True).train()
    text = (run / "progress.csv").read_text()
    (row,) = csv.DictReader(text.splitlines())
    assert "nan" not in text.lower()
    assert row["train_episodes"] == "0" and row["train_return"] == "" and row["loss_q"] == ""  # no episode, no update
    assert float(row["eval_return"]) < 0


# ---------------------------------------------------------------------- sizes on the command line and in configs
@pytest.mark.parametrize(("argv", "flag"), [
    (["eval", "--pretrained", "OneObstacle-Point", "--rollouts", "10000000"], "--rollouts"),
    (["eval", "--pretrained", "OneObstacle-Point", "--repeats", "1000000000"], "--repeats"),
    (["ira", "--rollouts", "10000000"], "--rollouts"), (["render", "--steps", "1000000"], "--steps"),
    (["render", "--width", "100000"], "--width"), (["train", "one_obstacle", "--seeds", "0-4", "--jobs", "100000"],
                                                   "--jobs"),
])
def test_command_line_counts_have_ceilings(argv, flag, capsys):
    from mjrisk.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"argument {flag}" in err[-1] and "an integer in [1," in err[-1]


@pytest.mark.parametrize(("seeds", "message"), [("0-1000000000000", "1,000,000,000,001 seeds, more than 1,000"),
                                                ("0-100000", "100,001 seeds"), ("0-999,1000-1001", "1,002 seeds")])
def test_seed_lists_have_a_ceiling_checked_before_the_list_is_made(seeds, message, capsys):
    from mjrisk.cli import main

    assert main(["train", "one_obstacle", "--seeds", seeds, "--out", "/nonexistent/x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


@pytest.mark.parametrize(("override", "key"), [("epochs=1e300", "epochs"), ("epochs=9223372036854775807", "epochs"),
                                               ("steps_per_epoch=10000000", "steps_per_epoch"),
                                               ("eval_deltas=" + repr([0.1] * 100), "eval_deltas")])
def test_config_sizes_have_ceilings(override, key):
    with pytest.raises(ConfigError, match=key):
        TrainConfig.load(resolve_config("one_obstacle"), [override])


def test_running_out_of_memory_is_one_line(monkeypatch, capsys):
    from mjrisk import cli

    def exhausted(args):
        raise MemoryError

    monkeypatch.setattr(cli, "_cmd_scenes", exhausted)
    assert cli.main(["scenes"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["mjrisk scenes: error: out of memory (a size asked for more than this machine has; lower the "
                   "counts)"]
