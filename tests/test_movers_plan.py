"""Plans and certificates among movers (issue 33, item 5): the closed loop draws every mover's motion anew for each
execution and counts touches during steps; a state plan is scored at each time against the movers' prediction."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import mjrisk
from mjrisk.plan.closed_loop import simulate
from mjrisk.risk.movers import predicted_risks
from mjrisk.risk.state import ExactRisk
from mjrisk.sim.maze import Maze, get_maze
from mjrisk.sim.mazegen import random_maze
from mjrisk.sim.movers import Movers

#: A corridor map with a mover patrolling across its middle.
CORRIDOR = Maze.from_ascii("""
###########
#S........#
#.........#
#.........#
#........G#
###########
""")
PATROL = [{"kind": "patrol", "shape": "disc", "radius": 0.45, "waypoints": [[1.6, 5.5], [4.4, 5.5]], "speed": 0.6,
           "speed_std": 0.05}]


def _movers(config, maze, seed=0):
    movers = Movers.from_config(config)
    movers.reset(np.random.default_rng(seed), maze, avoid=(maze.start, maze.goal), avoid_radius=1.2)
    return movers


@pytest.fixture(scope="module")
def planner():
    return mjrisk.Planner.pretrained("RandomMaze-Point")


def test_a_closed_loop_execution_touches_a_mover_the_static_world_lacks(planner):
    movers = _movers(PATROL, CORRIDOR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = planner.plan(maze=CORRIDOR, delta=0.5, certify=None)
    kw = dict(start=CORRIDOR.start, goal=plan.goal, goal_radius=plan.goal_radius, sigma=0.5, rollouts=400,
              max_steps=60)
    static = simulate(CORRIDOR, planner.executor(plan, rollouts=400), rng=np.random.default_rng(1), **kw)
    moving = simulate(CORRIDOR, planner.executor(plan, rollouts=400), rng=np.random.default_rng(1), movers=movers,
                      **kw)
    assert static.touched_mover is None and moving.touched_mover.any()
    assert moving.touched.mean() > static.touched.mean()
    assert (moving.touched_mover <= moving.touched).all()
    assert moving.movers.shape == (400, 61, 1, 2)
    assert np.array_equal(movers.positions[0], moving.movers[0, 0])  # every execution starts from the scene's


def test_certified_closed_loop_plans_among_movers_hold_on_fresh_executions(planner):
    held = 0
    for seed in range(8):  # scenes until two plans are certified (not every scene has one)
        rng = np.random.default_rng([0x6D6F76, seed])
        maze = random_maze((10, 10), "rooms", rng)
        movers = _movers([
            {"kind": "constant_velocity", "count": 2, "shape": "disc", "radius": 0.3, "speed": [0.05, 0.2],
             "accel_std": 0.02},
            {"kind": "random_walk", "count": 1, "shape": "box", "half_size": [0.3, 0.2], "step_std": 0.1}], maze,
            seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plan = planner.plan(maze=maze, movers=movers, delta=0.3, certify="closed_loop")
        if not plan.certified:
            assert plan.reason
            continue
        assert plan.measure == "closed_loop" and plan.risk_upper <= 0.3
        n = 2000
        fresh = simulate(maze, planner.executor(plan, rollouts=n), start=plan.positions[0], goal=plan.goal,
                         goal_radius=plan.goal_radius, sigma=0.5, rollouts=n, max_steps=100,
                         rng=np.random.default_rng([0xF2E5, seed]), movers=movers)
        assert fresh.touched.mean() <= 0.3 + 2 * np.sqrt(0.3 * 0.7 / n)
        with warnings.catch_warnings():  # the planner moves on to a world without movers ...
            warnings.simplefilter("ignore")
            planner.plan(maze=maze, delta=0.3, certify="closed_loop")
        executor = planner.executor(plan, rollouts=n)  # ... and the plan's executor still sees the plan's movers
        assert executor.sees_movers and plan.movers is movers
        again = simulate(maze, executor, start=plan.positions[0], goal=plan.goal, goal_radius=plan.goal_radius,
                         sigma=0.5, rollouts=n, max_steps=100, rng=np.random.default_rng([0xF2E5, seed]),
                         movers=movers)
        assert np.array_equal(again.touched, fresh.touched)
        held += 1
        if held == 2:
            break
    assert held == 2


def test_a_state_plan_among_movers_is_scored_at_each_time_against_their_prediction(planner):
    maze = get_maze("TwoRooms")
    movers = _movers([{"kind": "random_walk", "count": 2, "shape": "disc", "radius": 0.3, "step_std": 0.1}], maze)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = planner.plan(maze=maze, movers=movers, delta=0.3, certify="state")
    walls = ExactRisk(maze, radius=0.1, sigma=0.5)
    again = predicted_risks(walls, plan.positions[1:], movers, sigma=0.5, radius=0.1)
    np.testing.assert_allclose(plan.risks, again, rtol=1e-12)
    assert not np.allclose(plan.risks, walls(plan.positions[1:]))  # the movers count
    if plan.certified:
        assert 1 - np.prod(1 - again) <= 0.3


def test_movers_placed_on_another_map_are_refused(planner):
    movers = _movers(PATROL, CORRIDOR)
    with pytest.raises(ValueError, match="placed on another map"):
        planner.plan(maze=get_maze("TwoRooms"), movers=movers, delta=0.2)


def test_an_episode_can_start_from_movers_as_they_stand_without_moving_them():
    movers = _movers(PATROL, CORRIDOR)
    before = movers.positions.copy()
    env = gym.make("mjrisk/RandomMaze-Point-v0", maze=CORRIDOR, movers=PATROL).unwrapped
    env.reset(seed=0, options={"movers": movers})
    assert np.array_equal(env.movers.positions, before)
    env.step(np.zeros(2))
    assert not np.array_equal(env.movers.positions, before) and np.array_equal(movers.positions, before)
    with pytest.raises(ValueError, match="other shapes"):
        gym.make("mjrisk/RandomMaze-Point-v0", maze=CORRIDOR, movers=[{**PATROL[0], "radius": 0.3}]).reset(
            options={"movers": movers})


def test_render_draws_a_plan_among_the_movers_of_a_file(tmp_path):
    from mjrisk.cli import main

    (tmp_path / "m.toml").write_text('[[movers]]\nkind = "random_walk"\nshape = "disc"\nradius = 0.3\n'
                                     'step_std = 0.1\ncount = 2\n')
    (tmp_path / "map.txt").write_text(CORRIDOR.to_ascii().replace(".", "S", 1)[::-1].replace(".", "G", 1)[::-1])
    out = tmp_path / "v.gif"
    assert main(["render", "--policy", "pretrained:RandomMaze-Point", "--maze-map", str(tmp_path / "map.txt"),
                 "--movers", str(tmp_path / "m.toml"), "--certify", "closed_loop", "--steps", "4", "--width", "64",
                 "--height", "64", "--out", str(out)]) == 0
    assert out.stat().st_size > 0


@pytest.mark.parametrize(("text", "message"), [
    ('[[movers]]\nkind = "teleport"\nshape = "disc"\nradius = 0.3\n', r"movers\[0\]\.kind"),
    ('[[movers]]\nkind = "random_walk"\nshape = "disc"\nradius = 0.3\nstep_std = -1\n', r"movers\[0\]\.step_std"),
    ('import = "os"\n', "holds \\[\\[movers\\]\\] tables and nothing else"),
    ("not toml [", "not a TOML file"),
])
def test_a_bad_movers_file_is_one_line_naming_the_key(tmp_path, capsys, text, message):
    from mjrisk.cli import main

    (tmp_path / "m.toml").write_text(text)
    assert main(["render", "--movers", str(tmp_path / "m.toml"), "--out", str(tmp_path / "v.gif")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and __import__("re").search(message, err[0]), err


# ---------------------------------------------------------------------- training among movers
TRAIN_MOVERS = ({"kind": "random_walk", "count": 2, "shape": "disc", "radius": 0.25, "step_std": 0.1},)


def test_a_config_among_movers_round_trips_and_refuses_a_bad_table_naming_its_key(tmp_path):
    from mjrisk.learn.config import ConfigError, TrainConfig

    config = TrainConfig(env_id="mjrisk/RandomMaze-Point-v0", movers=TRAIN_MOVERS, tracked_movers=2)
    assert TrainConfig.from_toml(config.to_toml()) == config
    (tmp_path / "c.toml").write_text('env_id = "mjrisk/RandomMaze-Point-v0"\n'
                                     'movers = [{kind = "random_walk", shape = "disc", radius = -1, step_std = 0.1}]\n')
    with pytest.raises(ConfigError, match=r"movers\[0\]\.radius"):
        TrainConfig.load(tmp_path / "c.toml")
    with pytest.raises(ConfigError, match="tracked_movers"):
        TrainConfig.load(tmp_path / "c.toml", ["movers=[]", "tracked_movers=99"])


def test_a_policy_trained_among_movers_tracks_them_and_plans_among_others(tmp_path):
    from mjrisk.learn.config import TrainConfig
    from mjrisk.learn.trainer import Trainer

    config = TrainConfig(env_id="mjrisk/RandomMaze-Point-v0", movers=TRAIN_MOVERS, tracked_movers=2, epochs=1,
                         steps_per_epoch=40, updates_per_epoch=5, warmup_steps=40, batch_size=32, hidden=(32, 32),
                         eval_deltas=(0.2,), checkpoint_every=1, buffer_size=1000, constraint="dual")
    run = Trainer(config, tmp_path / "run", quiet=True).train()
    planner = mjrisk.Planner.load(run)
    assert planner.tracked_movers == 2 and planner.meta["trained_movers"][0]["kind"] == "random_walk"
    assert planner.make_env().observation_space.shape[0] == 16 + 4 + 2 * 5  # rays, goal, route, the tracker
    movers = _movers(PATROL, CORRIDOR)  # a scene's movers of another kind than it trained among
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = planner.plan(maze=CORRIDOR, movers=movers, delta=0.3, certify="closed_loop", max_evals=2)
        plain = planner.plan(maze=CORRIDOR, delta=0.3, certify=None)  # no movers: the tracker's slots are empty
        static = planner.plan(maze=CORRIDOR, delta=0.3, certify="closed_loop", max_evals=2)  # batched, no movers
    assert plan.status in ("certified", "no certified plan") and plain.positions.shape[1] == 2
    assert static.status in ("certified", "no certified plan")


def test_a_plan_refused_for_touching_a_mover_says_a_mover():
    from mjrisk.plan.planner import _reason

    mover = {"success": True, "clear": False, "touched_mover": True}
    wall = {"success": True, "clear": False, "touched_mover": False}
    assert _reason([mover, mover]) == "touches a mover at every conditioning tried"
    assert _reason([mover, wall]) == "touches a wall or a mover at every conditioning tried"
    assert _reason([wall, wall]) == "touches a wall at every conditioning tried"
