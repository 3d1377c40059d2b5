import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mjrisk
from mjrisk.envs.env import MazeEnv
from mjrisk.sim.maze import MazeError

# S and G clear of the walls: a fixed start or goal of high immediate risk is warned of (tests/test_custom_maps.py).
CUSTOM_MAP = """
.........
.S..#....
....#....
.......G.
.........
"""


def _make(env_id, **kwargs):
    if "/Maze-" in env_id:
        kwargs.setdefault("maze_map", CUSTOM_MAP)
    return gym.make(env_id, **kwargs)


@pytest.mark.parametrize("env_id", mjrisk.env_ids())
def test_check_env_passes_without_warnings(env_id):
    env = _make(env_id, render_mode="rgb_array", width=64, height=64)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=False)
    assert [str(w.message) for w in caught] == []
    env.close()


# The map-conditioned ids observe rays and a route instead (tests/test_random_maze.py).
@pytest.mark.parametrize("env_id", [i for i in mjrisk.env_ids() if "/RandomMaze-" not in i])
def test_spaces_and_info(env_id):
    env = _make(env_id)
    obs, info = env.reset(seed=0)
    dubins = "Dubins" in env_id
    assert obs.dtype == np.float32 and obs.shape == ((7,) if dubins else (4,))
    assert env.observation_space.contains(obs)
    expected_high = [np.pi / 4, 0.5] if dubins else [1.0, 1.0]
    assert env.action_space.high == pytest.approx(expected_high)
    assert set(info) == {"risk", "collision", "distance_to_goal", "path_length", "is_success"}
    goal = env.unwrapped.goal
    assert obs[-2:] == pytest.approx(goal)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    pos = env.unwrapped.position
    assert reward == pytest.approx(-np.hypot(*(pos - goal)))
    assert info["distance_to_goal"] == pytest.approx(-reward)
    assert 0.0 <= info["risk"] <= 1.0 and isinstance(info["collision"], bool)
    if dubins:
        assert obs[2] ** 2 + obs[3] ** 2 == pytest.approx(1.0, abs=1e-6) and 0.0 <= obs[4] <= 1.0


def test_reaching_the_goal_terminates():
    env = gym.make("mjrisk/OneObstacle-Point-v0")
    env.reset(seed=0, options={"start": (6.5, 3.0)})
    _, _, terminated, _, info = env.step(np.array([1.0, 1.0]))
    assert info["distance_to_goal"] == pytest.approx(np.hypot(1.5, 1.0))  # 1.8 > 1.2
    assert not terminated and not info["is_success"]
    _, _, terminated, _, info = env.step(np.array([1.0, 1.0]))
    assert terminated and info["is_success"]


def test_terminated_flag_matches_goal_radius():
    env = gym.make("mjrisk/OneObstacle-Point-v0", goal_radius=0.3)
    env.reset(seed=0, options={"start": (8.0, 5.0)})
    _, _, terminated, _, _ = env.step(np.array([0.5, 0.0]))
    assert not terminated  # 0.5 away
    _, _, terminated, _, _ = env.step(np.array([0.4, 0.0]))
    assert terminated


def test_time_limit_truncates_at_100_steps():
    env = gym.make("mjrisk/OneObstacle-Point-v0")
    env.reset(seed=0)
    for t in range(100):
        _, _, terminated, truncated, _ = env.step(np.array([-1.0, 0.0]))  # away from the goal
        assert not terminated
        assert truncated == (t == 99)


def _rollout(env, seed, steps=60):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        out.append(np.concatenate([obs, [r, info["risk"], info["collision"], info["path_length"]]]))
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return np.concatenate(out)


@pytest.mark.parametrize("kwargs", [
    {},
    {"random_start": True, "process_noise_std": 0.3, "action_noise_std": 0.2},
    {"risk_method": "mc", "risk_samples": 100, "random_start": True},
    {"risk_model": "swept", "risk_samples": 100, "random_start": True},
])
@pytest.mark.parametrize("env_id", ["mjrisk/FourRooms-Point-v0", "mjrisk/TwoRooms-Dubins-v0"])
def test_same_seed_same_trajectory(env_id, kwargs):
    a = _rollout(gym.make(env_id, **kwargs), seed=3)
    b = _rollout(gym.make(env_id, **kwargs), seed=3)
    assert np.array_equal(a, b)
    if kwargs:
        c = _rollout(gym.make(env_id, **kwargs), seed=4)
        assert not np.array_equal(a, c)


def test_process_noise_moves_the_vehicle_and_walls_still_hold(rng):
    env = gym.make("mjrisk/OneObstacle-Point-v0", process_noise_std=0.5)
    env.reset(seed=1)
    maze = env.unwrapped.maze
    moved = []
    for _ in range(300):
        _, _, term, trunc, info = env.step(np.zeros(2))
        moved.append(info["path_length"])
        assert maze.clearance(env.unwrapped.position) >= 0.1 - 1e-9
        if term or trunc:
            env.reset()
    assert max(moved) > 0.5


def test_action_noise_perturbs_actions():
    quiet = gym.make("mjrisk/OneObstacle-Point-v0")
    noisy = gym.make("mjrisk/OneObstacle-Point-v0", action_noise_std=0.3)
    for env in (quiet, noisy):
        env.reset(seed=0)
        env.step(np.array([0.5, 0.0]))
    assert quiet.unwrapped.position == pytest.approx([2.5, 5.0])
    assert noisy.unwrapped.position != pytest.approx([2.5, 5.0])


def test_random_start_is_uniform_over_free_space():
    env = gym.make("mjrisk/TwoRooms-Point-v0", random_start=True)
    starts = np.array([env.reset(seed=s)[0][:2] for s in range(400)])
    maze = env.unwrapped.maze
    assert not maze.disc_collides(starts, 0.1).any()
    assert (starts[:, 0] < 5).mean() == pytest.approx(0.5, abs=0.1)  # both rooms
    assert len(np.unique(starts, axis=0)) == 400
    fixed = gym.make("mjrisk/TwoRooms-Point-v0")
    assert fixed.reset(seed=0)[0][:2] == pytest.approx([1.0, 5.0])


def test_reset_options_start_and_goal():
    env = gym.make("mjrisk/OneObstacle-Point-v0")
    obs, info = env.reset(options={"start": (3.0, 3.0), "goal": (8.0, 8.0)})
    assert obs == pytest.approx([3.0, 3.0, 8.0, 8.0])
    obs, _ = env.reset()
    assert obs == pytest.approx([2.0, 5.0, 9.0, 5.0])  # options apply to one episode
    with pytest.raises(MazeError, match=r"wall cell \(row 5, column 5\)"):
        env.reset(options={"start": (5.5, 5.5)})
    with pytest.raises(MazeError, match=r"goal .* wall cell \(row 5, column 4\)"):
        env.reset(options={"goal": (5.2, 4.5)})
    with pytest.raises(MazeError, match="within the vehicle radius"):
        env.reset(options={"start": (4.95, 5.5)})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"risk_bound": 0.1})


@pytest.mark.parametrize("action", [[np.nan, 0.0], [0.0, np.inf]])
def test_non_finite_actions_are_refused(action):
    env = gym.make("mjrisk/OneObstacle-Point-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(action))
    assert np.isfinite(env.unwrapped.position).all()


def test_wrong_action_shape_is_refused():
    env = gym.make("mjrisk/OneObstacle-Dubins-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.unwrapped.step(np.zeros(3))


def test_out_of_box_actions_are_clipped():
    a = gym.make("mjrisk/OneObstacle-Point-v0")
    b = gym.make("mjrisk/OneObstacle-Point-v0")
    a.reset(seed=0)
    b.reset(seed=0)
    a.step(np.array([5.0, -3.0]))
    b.step(np.array([1.0, -1.0]))
    assert a.unwrapped.position == pytest.approx(b.unwrapped.position)


def test_unknown_keyword_arguments_are_errors():
    with pytest.raises(TypeError, match="bogus"):
        gym.make("mjrisk/OneObstacle-Point-v0", bogus=1)
    with pytest.raises(ValueError, match="risk_method"):
        gym.make("mjrisk/OneObstacle-Point-v0", risk_method="guess")
    with pytest.raises(ValueError, match="process_noise_std"):
        gym.make("mjrisk/OneObstacle-Point-v0", process_noise_std=-1.0)
    with pytest.raises(TypeError, match="maze_map"):
        gym.make("mjrisk/Maze-Point-v0")


def test_custom_maze_env():
    env = gym.make("mjrisk/Maze-Dubins-v0", maze_map=CUSTOM_MAP)
    obs, _ = env.reset(seed=0)
    assert obs[:2] == pytest.approx([1.5, 1.5]) and obs[-2:] == pytest.approx([3.5, 7.5])
    with pytest.raises(MazeError, match="row 1, column 2: unknown character"):
        gym.make("mjrisk/Maze-Point-v0", maze_map="S..\n..x\n..G")
    direct = MazeEnv(maze_map=CUSTOM_MAP, vehicle="point")
    assert direct.maze.shape == (5, 9)


def test_risk_methods_agree_in_the_env():
    exact = gym.make("mjrisk/OneObstacle-Point-v0")
    mc = gym.make("mjrisk/OneObstacle-Point-v0", risk_method="mc", risk_samples=4000)
    r_exact = exact.reset(seed=0, options={"start": (4.5, 5.5)})[1]["risk"]
    r_mc = mc.reset(seed=0, options={"start": (4.5, 5.5)})[1]["risk"]
    assert r_mc == pytest.approx(r_exact, abs=4 * np.sqrt(r_exact * (1 - r_exact) / 4000) + 2e-3)


def test_risk_noise_std_changes_the_risk():
    low = gym.make("mjrisk/OneObstacle-Point-v0", risk_noise_std=0.2)
    high = gym.make("mjrisk/OneObstacle-Point-v0", risk_noise_std=1.0)
    start = {"start": (4.3, 5.5)}
    assert low.reset(options=start)[1]["risk"] < high.reset(options=start)[1]["risk"]


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs(mode):
    envs = gym.make_vec("mjrisk/OneObstacle-Point-v0", num_envs=3, vectorization_mode=mode,
                        random_start=True)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (3, 4) and len(np.unique(obs[:, :2], axis=0)) == 3
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert obs.shape == (3, 4) and rew.shape == (3,) and info["risk"].shape == (3,)
    envs.close()


def test_dubins_unobstructed_motion_follows_the_kinematics():
    env = gym.make("mjrisk/OneObstacle-Dubins-v0")
    env.reset(seed=0, options={"start": (2.0, 2.0)})
    x, y, theta, v = 2.0, 2.0, 0.0, 0.5
    for d_theta, d_v in [(0.3, 0.2), (-0.5, 0.3), (0.7, -0.4), (0.0, 0.0)]:
        obs, *_ = env.step(np.array([d_theta, d_v]))
        theta, v = theta + d_theta, min(max(v + d_v, 0.0), 1.0)
        x, y = x + v * np.cos(theta), y + v * np.sin(theta)
        assert obs[:5] == pytest.approx([x, y, np.cos(theta), np.sin(theta), v], abs=1e-6)


def _swept_risks(risk_method, samples, seed=0):
    env = gym.make("mjrisk/OneObstacle-Point-v0", risk_model="swept", risk_method=risk_method,
                   risk_samples=samples).unwrapped
    env.reset(seed=seed, options={"start": (3.5, 4.5)})
    starts, ends, risks = [], [], []
    for a in ([1.0, 0.3], [0.4, 1.0], [1.0, 1.0], [-0.2, 1.0]):
        p = env.position
        _, _, _, _, info = env.step(np.array(a))
        starts.append(p)
        ends.append(p + env.vehicle.velocity(*a))
        risks.append(info["risk"])
    return np.array(starts), np.array(ends), np.array(risks), env


def test_swept_risk_model_agrees_between_mujoco_and_numpy_and_with_a_fresh_estimate():
    from mjrisk.risk.swept import segments_touch_walls

    starts, ends, mj, env = _swept_risks("mc", 2000)
    _, _, npy, _ = _swept_risks("numpy", 2000)
    assert np.array_equal(mj, npy)  # the same noise samples, the same touches
    assert np.any((mj > 0.02) & (mj < 0.98))  # some motions pass near the obstacle
    rng = np.random.default_rng(7)
    for p, q, r in zip(starts, ends, mj):  # an independent estimate with the exact segment test
        e = rng.normal(0.0, 0.5, (20000, 2))
        fresh = segments_touch_walls(env.maze, np.broadcast_to(p, e.shape), q + e, env.scene.radius).mean()
        se = np.sqrt(r * (1 - r) / 2000 + fresh * (1 - fresh) / 20000)
        assert abs(r - fresh) <= 4 * se + 1e-3


def _first_touch_and_touched(process_noise_std, risk_noise_std, episodes=600):
    """Episodes of 4 steps past OneObstacle's wall from below: each one's sum of swept risks up to its first
    touch (``info["collision"]``), and whether it touched."""
    env = gym.make("mjrisk/OneObstacle-Point-v0", risk_model="swept", risk_samples=200,
                   process_noise_std=process_noise_std, risk_noise_std=risk_noise_std).unwrapped
    sums, touched = np.zeros(episodes), np.zeros(episodes)
    for i in range(episodes):
        env.reset(seed=i, options={"start": (3.0, 3.2)})
        for _ in range(4):
            _, _, _, _, info = env.step(np.array([1.0, 0.0]))
            if not touched[i]:
                sums[i] += info["risk"]
                touched[i] = info["collision"]
    return sums, touched


def test_the_swept_risk_up_to_the_first_touch_estimates_how_often_the_motion_touches():
    """With the executed noise equal to the risk's, ``r(s, a)`` is the probability that the step touches a wall,
    so the sum of a run's swept risks up to its first touch has the touch's probability as its mean (what the
    dual constraint's "first_touch" probes rely on). With other noise it does not: the test can fail."""
    sums, touched = _first_touch_and_touched(0.5, 0.5)
    diff = sums - touched
    assert 0.1 < touched.mean() < 0.5  # neither never nor always
    assert abs(diff.mean()) < 4 * diff.std() / np.sqrt(len(diff))
    for process, risk in ((0.25, 0.5), (0.5, 0.25)):  # the risk's noise is not the executed one
        sums, touched = _first_touch_and_touched(process, risk)
        diff = sums - touched
        assert abs(diff.mean()) > 4 * diff.std() / np.sqrt(len(diff))


def test_a_swept_step_is_at_least_as_risky_as_the_state_it_reaches():
    starts, ends, swept, env = _swept_risks("numpy", 4000)
    state = np.array([env.risk.at(*q) for q in ends])  # the exact r_b of each nominal end
    assert np.all(swept >= state - 4 * np.sqrt(state * (1 - state) / 4000) - 1e-3)
    assert np.any(swept > state + 0.02)  # and some motions cut what the states do not see


def test_risk_model_arguments_are_checked():
    with pytest.raises(ValueError, match="no closed form"):
        gym.make("mjrisk/OneObstacle-Point-v0", risk_model="swept", risk_method="exact")
    with pytest.raises(ValueError, match="risk_model"):
        gym.make("mjrisk/OneObstacle-Point-v0", risk_model="corner")
    with pytest.raises(ValueError, match="risk_method"):
        gym.make("mjrisk/OneObstacle-Point-v0", risk_method="numpy")
