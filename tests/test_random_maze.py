"""Maps drawn per episode (mjrisk/RandomMaze-*-v0), what the vehicle perceives of them, and planning on a map the
policy never saw."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from mjrisk.learn.trainer import Trainer
from mjrisk.plan.planner import Planner
from mjrisk.sim.maze import Maze, MazeError, get_maze
from mjrisk.sim.mazegen import random_maze
from mjrisk.sim.perception import Lidar, Route
from tests.test_trainer import tiny


# ---------------------------------------------------------------------- perception
@pytest.mark.parametrize("family", ["rooms", "blocks", "corridors"])
def test_numpy_rays_read_what_mujoco_rays_read(family):
    env = gym.make("mjrisk/RandomMaze-Point-v0", maze=random_maze((10, 11), family, 3)).unwrapped
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, _ = env.reset(options={"start": env.maze.sample_free(rng, 0.1)})
        mj = obs[:env.lidar.rays]
        np_rays = env.lidar.numpy(env.position[None])[0]
        # float32 observation of readings up to 4: within a few float32 ulps of 4 (4 * 1.2e-7 each)
        assert np.allclose(mj, np_rays, rtol=0, atol=2e-6)
        batched = env.batch_observation(env.position[None], np.zeros(1), np.zeros(1), env.goal)[0]
        assert np.allclose(obs, batched, rtol=0, atol=2e-6)


def test_rays_moved_to_another_map_read_what_new_rays_read():
    a, b = random_maze((10, 10), "rooms", 1), random_maze((12, 9), "blocks", 2)
    moved, fresh = Lidar(a, rays=12, max_range=3.0).on(b), Lidar(b, rays=12, max_range=3.0)
    points = np.random.default_rng(0).uniform(0.0, b.shape, size=(200, 2))
    np.testing.assert_array_equal(moved.numpy(points), fresh.numpy(points))
    assert (moved.rays, moved.max_range) == (12, 3.0)


def test_rays_measure_the_distance_to_the_walls():
    maze = Maze.from_ascii(".....\n.....\n.....\n.....\n.....", start=(1.0, 2.5), goal=(4.0, 2.5))
    lidar = Lidar(maze, rays=4, max_range=10.0)
    # rays along +x, +y, -x, -y from (1, 2.5) in a 5 x 5 open map: the boundary at 4, 2.5, 1, 2.5
    assert lidar.numpy(np.array([[1.0, 2.5]]))[0] == pytest.approx([4.0, 2.5, 1.0, 2.5])
    assert Lidar(maze, rays=4, max_range=2.0).numpy(np.array([[1.0, 2.5]]))[0] == pytest.approx([2.0, 2.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="rays"):
        Lidar(maze, rays=2)
    with pytest.raises(ValueError, match="ray_range"):
        Lidar(maze, max_range=float("nan"))


def test_the_route_goes_around_walls_and_never_cuts_a_corner():
    maze = Maze.from_ascii("""
.....
.....
####.
.....
.....
""", start=(0.5, 0.5), goal=(4.5, 0.5))
    route = Route(maze, maze.goal, lookahead=1)
    # from (0, 0) the route runs to column 4, through the gap in row 2, and back: not through the wall row
    assert math.isinf(route.distance[2, 0]) and route.distance[0, 0] > 8.0
    assert route.geodesic(np.array([[0.5, 0.5]]))[0] > 2 * 4.0  # the straight line is 4
    assert route.geodesic_one(0.5, 0.5) == pytest.approx(route.geodesic(np.array([[0.5, 0.5]]))[0])
    # the diagonal from (1, 3) to (2, 4) would pass the wall's corner at (2, 4): the route steps to (1, 4) first
    assert route.waypoint(1.5, 3.5) == pytest.approx((1.5, 4.5))
    # inside the goal's cell, and in a cell beside it, the route is the straight line
    assert route.geodesic_one(4.2, 1.4) == pytest.approx(math.hypot(0.3, 0.9))
    rng = np.random.default_rng(1)
    for _ in range(200):  # the geodesic never undercuts the straight line
        p = maze.sample_free(rng, 0.1)
        assert route.geodesic_one(*p) >= math.hypot(p[0] - 4.5, p[1] - 0.5) - 1e-12


# ---------------------------------------------------------------------- the environment
@pytest.mark.parametrize("vehicle", ["Point", "Dubins"])
def test_random_maze_env_passes_the_checker(vehicle):
    env = gym.make(f"mjrisk/RandomMaze-{vehicle}-v0", render_mode="rgb_array", width=64, height=64)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=False)
    assert [str(w.message) for w in caught] == []


def test_each_reset_draws_a_map_reproducibly():
    env = gym.make("mjrisk/RandomMaze-Point-v0", maze_size=(8, 10)).unwrapped
    seen = []
    for seed in range(12):
        obs, _ = env.reset(seed=seed)
        assert env.observation_space.contains(obs)
        assert all(8 <= side <= 10 for side in env.maze.shape)
        assert env.maze.region_of(env.position) == env.maze.region_of(env.goal)
        seen.append((env.maze.to_ascii(), tuple(env.position), tuple(env.goal)))
    assert len(set(seen)) == 12
    again = gym.make("mjrisk/RandomMaze-Point-v0", maze_size=(8, 10)).unwrapped
    for seed, first in enumerate(seen):
        again.reset(seed=seed)
        assert (again.maze.to_ascii(), tuple(again.position), tuple(again.goal)) == first
    names = set()
    for seed in range(30):
        env.reset(seed=seed)
        names.add(env.maze.name.split("-")[0])
    assert names == {"rooms", "blocks", "corridors"}


def test_a_map_given_in_the_options_is_used_for_that_episode():
    env = gym.make("mjrisk/RandomMaze-Point-v0").unwrapped
    one = get_maze("OneObstacle")
    obs, _ = env.reset(seed=0, options={"maze": one})
    assert env.maze is one and tuple(env.position) == one.start and tuple(env.goal) == one.goal
    env.reset(seed=0, options={"maze": one, "goal": (8.0, 8.0)})
    assert tuple(env.goal) == (8.0, 8.0)
    env.reset(seed=1)
    assert env.maze is not one  # drawn again
    with pytest.raises(MazeError, match="must be a mjrisk.sim.maze.Maze or ASCII text"):
        env.reset(options={"maze": 7})


def test_the_reward_is_the_route_length_and_obs_holds_no_position():
    env = gym.make("mjrisk/RandomMaze-Point-v0", maze=get_maze("TwoRooms")).unwrapped
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros(2))
    assert reward == pytest.approx(-env.route(env.goal).geodesic_one(*env.position))
    assert env.observation_space.shape == (16 + 4,)  # rays, goal offset, route offset: no coordinates


def test_a_drawn_map_is_never_warned_of_but_a_given_one_is():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for vehicle in ("Point", "Dubins"):
            for size in ((5, 5), 8, 20):  # the map made at construction: its start may lie near a wall
                gym.make(f"mjrisk/RandomMaze-{vehicle}-v0", maze_size=size)
    with pytest.warns(UserWarning, match="has immediate risk"):
        gym.make("mjrisk/RandomMaze-Point-v0", maze="S...\n....\n...G")


def test_bad_arguments_name_themselves():
    for kwargs, message in (({"maze_size": (4, 9)}, "maze_size"), ({"maze_size": (9, 8)}, "maze_size"),
                            ({"maze_families": ("caves",)}, "maze_families"),
                            ({"maze_map": "S.x.G"}, "unknown character"),
                            ({"maze_map": "S...G", "maze": "S...G"}, "maze= or maze_map=, not both"),
                            ({"start": (1.5, 1.5)}, "only with maze_map="),
                            ({"lookahead": 0}, "lookahead"), ({"rays": 1}, "rays")):
        with pytest.raises((ValueError, TypeError), match=message):
            gym.make("mjrisk/RandomMaze-Point-v0", **kwargs)


def test_maze_map_keeps_one_map_and_draws_goals_on_it():
    text = get_maze("OneObstacle").to_ascii()
    env = gym.make("mjrisk/RandomMaze-Point-v0", maze_map=text, start=(2.0, 5.0), goal=(9.0, 5.0),
                   random_goal=True).unwrapped
    goals = set()
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        assert env.maze.to_ascii() == text and env.observation_space.contains(obs)
        goals.add(tuple(env.goal))
    assert len(goals) == 5  # drawn per episode, on the one map
    fixed = gym.make("mjrisk/RandomMaze-Point-v0", maze_map=text, start=(2.0, 5.0), goal=(9.0, 5.0),
                     random_start=False).unwrapped
    fixed.reset(seed=3)
    assert (tuple(fixed.position), tuple(fixed.goal)) == ((2.0, 5.0), (9.0, 5.0))


def test_a_policy_trained_on_one_perceived_map_plans_there_and_on_others(tmp_path):
    text = get_maze("OneObstacle").to_ascii()
    config = tiny(env_id="mjrisk/RandomMaze-Point-v0", maze_map=text, start=(2.0, 5.0), goal=(9.0, 5.0),
                  random_goal=True, epochs=1, checkpoint_every=1)
    planner = Planner.load(Trainer(config, tmp_path / "run", quiet=True).train())
    assert planner.map_conditioned and planner.random_goal and planner.meta["maze_map"] == text
    assert planner.maze.to_ascii() == text and planner.goal_note((8.0, 2.0)) == ""
    plan = planner.plan(goal=(8.0, 2.0), delta=0.2, samples=0, certify=None)
    assert plan.goal == (8.0, 2.0) and plan.positions[0].tolist() == [2.0, 5.0]
    two_rooms = get_maze("TwoRooms")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        planner.plan(maze=two_rooms, delta=0.2, samples=0, certify=None)
    env = planner.make_env(maze=planner.maze).unwrapped  # the map it plans on replaces the one its file carries
    assert env.maze is two_rooms


# ---------------------------------------------------------------------- training and planning on unseen maps
@pytest.fixture(scope="module")
def general_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("rm") / "run"
    config = tiny(env_id="mjrisk/RandomMaze-Point-v0", maze_size=(8, 9), epochs=1, checkpoint_every=1)
    return Trainer(config, run, quiet=True).train()


@pytest.fixture
def general(general_run):
    return Planner.load(general_run)


def test_a_map_conditioned_policy_plans_on_a_map_it_never_saw(general):
    assert general.map_conditioned and general.random_goal
    assert general.meta["maze_size"] == [8, 9]
    maze = get_maze("OneObstacle")
    with pytest.warns(UserWarning, match="outside the sides 8 to 9"):
        plan = general.plan(maze=maze, delta=0.2, samples=16)
    assert general.maze is maze and plan.positions[0].tolist() == list(maze.start)
    assert plan.certified == (plan.reason == "")
    if plan.certified:  # re-scored by the environment's exact risk
        assert plan.state_risk <= 0.2
    # goal and start of the caller's on that map
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = general.plan(start=(1.5, 1.5), goal=(9.5, 9.5), delta=0.3, samples=0, certify=None)
    assert plan.goal == (9.5, 9.5) and plan.positions[0].tolist() == [1.5, 1.5]
    with warnings.catch_warnings():  # a map as text without S and G, with the start and goal given
        warnings.simplefilter("ignore")
        plan = general.plan(maze=maze.to_ascii(), start=(1.5, 1.5), goal=(9.5, 9.5), delta=0.3, samples=0)
    assert plan.goal == (9.5, 9.5) and general.maze.to_ascii() == maze.to_ascii()


def test_planning_on_a_map_refuses_what_cannot_be_planned(general):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(MazeError, match="no route for the vehicle"):
            general.plan(maze="S.#.G\n..#..", delta=0.1)
        with pytest.raises(MazeError, match="goal .* inside wall"):
            general.plan(maze=get_maze("OneObstacle"), goal=(5.5, 5.5), delta=0.1)
        with pytest.raises(MazeError, match="unknown character"):
            general.plan(maze="S.x.G", delta=0.1)


def test_a_one_map_policy_refuses_another_map():
    with pytest.raises(ValueError, match="trained on one map"):
        Planner.pretrained("OneObstacle-Point").plan(maze=get_maze("TwoRooms"), delta=0.1)


def test_the_cli_plans_a_map_conditioned_policy_on_a_map_file(general_run, tmp_path, capsys):
    from mjrisk.cli import main

    (tmp_path / "map.txt").write_text(get_maze("TwoRooms").to_ascii().replace(".", "S", 1)[:-1] + "G")
    flags = ["--maze-map", str(tmp_path / "map.txt")]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the map is outside the sizes trained on
        assert main(["eval", str(general_run), *flags, "--deltas", "0.2", "--repeats", "1", "--rollouts", "20"]) == 0
        out = tmp_path / "v.gif"
        assert main(["render", "--policy", str(general_run), *flags, "--steps", "3", "--width", "64", "--height",
                     "64", "--out", str(out)]) == 0
    assert out.stat().st_size > 0
    capsys.readouterr()
    assert main(["eval", "--pretrained", "OneObstacle-Point", *flags]) == 2
    assert "trained on one map" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["RandomMaze-Point", "RandomMaze-Dubins"])
def test_the_shipped_map_conditioned_policies_plan_certified_on_unseen_maps(name):
    planner = Planner.pretrained(name)
    assert planner.map_conditioned and planner.random_goal
    rng = np.random.default_rng([0x74657374, 0])  # a stream of its own: neither training's nor the benchmark's
    certified = 0
    for i, family in enumerate(["rooms", "blocks", "corridors"] * 2):
        maze = random_maze((10, 10), family, rng, name=f"{family}-{i}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plan = planner.plan(maze=maze, delta=0.2)
        assert plan.certified == (plan.reason == "")
        if plan.certified:  # re-scored by the environment's exact risk, from its own states
            certified += 1
            assert plan.state_risk <= 0.2 and plan.success
    assert certified >= 4  # what each does on 200 held-out maps: results/generalize.json, generalize_dubins.json
