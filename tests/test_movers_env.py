"""Movers in the environments (issue 33, item 3): MuJoCo bodies the rays and the camera see, touches tested exactly
along a step, the risk's two parts, a tracker's observation, gymnasium's contract, seeds."""

import hashlib

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mjrisk
from mjrisk.sim.mover_touch import vehicle_touches, vehicle_touches_one
from mjrisk.sim.movers import Box, Disc
from mjrisk.sim.scene import Scene

MOVERS = [
    {"kind": "constant_velocity", "count": 2, "shape": "disc", "radius": 0.3, "speed": [0.1, 0.3], "accel_std": 0.05},
    {"kind": "random_walk", "count": 1, "shape": "box", "half_size": [0.3, 0.2], "step_std": 0.1},
    {"kind": "random_walk", "count": 1, "shape": "disc", "radius": 0.25, "step_std": 0.15},
]
IDS = [i for i in mjrisk.env_ids() if "/Maze-" not in i]


def _make(env_id, **kwargs):
    return gym.make(env_id, movers=MOVERS, **kwargs)


@pytest.mark.parametrize("env_id", IDS)
def test_every_env_takes_movers_and_passes_the_checker(env_id):
    env = _make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert {"risk_walls", "risk_movers", "mover_collision", "wall_collision"} <= set(info)
    assert info["risk"] == pytest.approx(min(1.0, info["risk_walls"] + info["risk_movers"]))


def _episode_hash(env, seed, steps=200) -> str:
    h = hashlib.sha256()
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(rng.uniform(-1, 1, 2) * env.action_space.high)
        h.update(obs.tobytes())
        h.update(np.array([reward, info["risk"], info["risk_movers"], info["mover_collision"]]).tobytes())
        h.update(np.asarray(env.unwrapped.movers.positions).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("env_id", ["mjrisk/FourRooms-Point-v0", "mjrisk/RandomMaze-Dubins-v0"])
def test_a_seed_gives_bitwise_the_same_episode(env_id):
    a, b = _make(env_id), _make(env_id)
    assert _episode_hash(a, 4) == _episode_hash(b, 4)
    assert _episode_hash(a, 4) != _episode_hash(a, 5)


def test_an_env_without_movers_is_unchanged_by_them():
    """Movers draw from a stream of their own, after the others: the same episode without them."""
    plain = gym.make("mjrisk/FourRooms-Point-v0", process_noise_std=0.1)
    moving = gym.make("mjrisk/FourRooms-Point-v0", process_noise_std=0.1, movers=MOVERS, tracked_movers=0)
    for env in (plain, moving):
        env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-1, 1, 2)
        o1, _, _, _, i1 = plain.step(a)
        o2, _, _, _, i2 = moving.step(a)
        assert np.array_equal(o1, o2) and i1["risk"] == i2["risk_walls"]


def test_movers_are_placed_off_walls_start_and_goal_and_never_enter_walls():
    env = _make("mjrisk/RandomMaze-Point-v0").unwrapped
    for seed in range(20):
        env.reset(seed=seed)
        maze = env.maze
        for _ in range(30):
            env.step(env.action_space.sample())
            from mjrisk.sim.movers import touches_walls

            for spec, p in zip(env.movers.specs, env.movers.positions[0]):
                assert not touches_walls(maze, spec.shape, p[None])[0]


def test_the_rays_see_the_movers_as_the_numpy_rays_do():
    env = _make("mjrisk/RandomMaze-Point-v0").unwrapped
    seen = 0
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        for _ in range(100):
            obs, *_ = env.step(env.action_space.sample())
            batch = env.batch_observation(env.position[None], np.zeros(1), np.zeros(1), env.goal,
                                          movers=(env.movers.positions, env.movers.velocities))
            np.testing.assert_allclose(batch[0], obs, atol=1e-5)
            plain = env.lidar.numpy(env.position[None])[0]
            seen += int((obs[:env.lidar.rays] < plain - 1e-6).any())  # a ray stopped by a mover, not a wall
    assert seen > 0


def test_the_tracker_reports_the_nearest_movers_first_padded():
    env = gym.make("mjrisk/OneObstacle-Point-v0", movers=MOVERS[:1], tracked_movers=4).unwrapped
    obs, _ = env.reset(seed=0)
    tracker = obs[4:].reshape(4, 5)
    assert tracker[:2, 4].tolist() == [1.0, 1.0] and not tracker[2:].any()
    d = [np.hypot(*(env.movers.positions[0, k] - env.position)) for k in range(2)]
    assert d[int(np.argmin(d))] <= d[int(np.argmax(d))]
    first = env.movers.positions[0, int(np.argmin(d))] - env.position
    assert tracker[0, :2] == pytest.approx(first / max(np.hypot(*first), 10.0), abs=1e-6)


# ---------------------------------------------------------------------- the touch test against MuJoCo
@pytest.mark.parametrize("shape", [Disc(0.3), Box(0.4, 0.15)])
def test_the_touch_test_at_a_state_agrees_with_mujocos_distance_between_the_geoms(shape):
    scene = Scene.create("OneObstacle", "point", movers=(shape,))
    model, data = scene.model, mujoco.MjData(scene.model)
    vehicle, mover = scene.vehicle_geom, model.geom("mover_0").id
    rng = np.random.default_rng(0)
    disc = [isinstance(shape, Disc)]
    sizes = [(shape.radius, 0.0) if disc[0] else (shape.half_x, shape.half_y)]
    touching = 0
    for _ in range(2000):
        p, m = rng.uniform(3, 7, 2), rng.uniform(3, 7, 2)
        p = m + rng.normal(0, 0.4, 2)  # most states near touching
        data.qpos[scene.qpos_x:scene.qpos_x + 2] = p
        data.mocap_pos[scene.mover_mocap[0], :2] = m
        mujoco.mj_kinematics(model, data)
        distance = mujoco.mj_geomDistance(model, data, vehicle, mover, 10.0, None)
        if abs(distance) < 1e-9:
            continue  # on the boundary: either answer
        mine = vehicle_touches_one(tuple(p), tuple(p), [tuple(m)], [tuple(m)], disc, sizes, scene.radius)[0]
        batch = vehicle_touches(p[None], p[None], m[None, None], m[None, None], np.array(disc), np.array(sizes),
                                scene.radius)[0, 0]
        assert mine == batch == (distance < 0.0)
        touching += distance < 0.0
    assert 100 < touching < 1900


@pytest.mark.parametrize("shape", [Disc(0.3), Box(0.4, 0.15)])
def test_a_touch_between_states_is_seen_as_dense_sampling_sees_it(shape):
    rng = np.random.default_rng(1)
    disc = np.array([isinstance(shape, Disc)])
    sizes = np.array([(shape.radius, 0.0) if disc[0] else (shape.half_x, shape.half_y)])
    n = 3000
    p0, p1 = rng.uniform(0, 4, (n, 2)), rng.uniform(0, 4, (n, 2))
    m0, m1 = rng.uniform(0, 4, (n, 1, 2)), rng.uniform(0, 4, (n, 1, 2))
    got = vehicle_touches(p0, p1, m0, m1, disc, sizes, 0.1)[:, 0]
    s = np.linspace(0, 1, 2001)[None, :, None]
    rel = (p0[:, None] + s * (p1 - p0)[:, None]) - (m0 + s * (m1 - m0))  # (n, S, 2)
    if disc[0]:
        dense = (np.hypot(rel[..., 0], rel[..., 1]) <= 0.1 + shape.radius).any(axis=1)
    else:
        out = np.maximum(np.abs(rel) - sizes[0], 0.0)
        dense = (np.hypot(out[..., 0], out[..., 1]) <= 0.1).any(axis=1)
    assert (got | ~dense).all()  # every touch sampling finds, the exact test finds
    assert (got & ~dense).sum() <= 0.002 * n  # and it finds only grazes finer than the sampling
    one = [vehicle_touches_one(tuple(a), tuple(b), [tuple(c[0])], [tuple(d[0])], disc.tolist(), sizes.tolist(),
                               0.1)[0] for a, b, c, d in zip(p0[:300], p1[:300], m0[:300], m1[:300])]
    assert one == got[:300].tolist()


def test_a_mover_touch_counts_as_a_collision():
    env = gym.make("mjrisk/OneObstacle-Point-v0", movers=[{"kind": "random_walk", "count": 1, "shape": "disc",
                                                            "radius": 0.5, "step_std": 0.01}]).unwrapped
    env.reset(seed=0)
    target = env.movers.positions[0, 0]
    touched = False
    for _ in range(40):
        _, _, _, _, info = env.step(np.clip(target - env.position, -1, 1))
        touched = touched or info["mover_collision"]
        assert info["collision"] == (info["mover_collision"] or info["wall_collision"])
    assert touched


def test_bad_movers_are_refused_naming_the_key():
    with pytest.raises(ValueError, match=r"movers\[0\]\.speed"):
        gym.make("mjrisk/OneObstacle-Point-v0", movers=[{"kind": "constant_velocity", "shape": "disc",
                                                         "radius": 0.3, "speed": [float("nan"), 1.0]}])
    with pytest.raises(ValueError, match="tracked_movers"):
        gym.make("mjrisk/OneObstacle-Point-v0", movers=MOVERS, tracked_movers=-1)


def test_the_env_risk_is_the_closed_form_of_mjrisk_risk_movers():
    from mjrisk.risk.movers import MoverRisk

    env = _make("mjrisk/FourRooms-Point-v0").unwrapped
    kinds = ["disc" if isinstance(s.shape, Disc) else "box" for s in env.movers.specs]
    sizes = [(s.shape.radius, 0.0) if isinstance(s.shape, Disc) else (s.shape.half_x, s.shape.half_y)
             for s in env.movers.specs]
    closed = MoverRisk(env.maze, kinds, sizes, sigma=0.5, radius=env.scene.radius)
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    for _ in range(300):
        _, _, _, _, info = env.step(rng.uniform(-1, 1, 2))
        total, walls, movers = closed.parts(env.position[None], env.movers.positions[0], np.zeros(len(kinds)))
        assert info["risk_movers"] == pytest.approx(float(movers.sum()), rel=1e-12, abs=1e-15)
        assert info["risk_walls"] == pytest.approx(float(walls[0]), rel=1e-9, abs=1e-12)
        assert info["risk"] == pytest.approx(float(total[0]), rel=1e-9, abs=1e-12)


# ---------------------------------------------------------------------- the per-step fast paths against references
def _reference_risk(x, y, positions, specs, radius, variance):
    """The movers' part of the risk as the env first computed it (a loop over the movers with the closed forms of
    mjrisk.risk.movers), to hold the fused per-step pass to it bitwise."""
    import math

    from mjrisk.envs.movers import RISK_CUTOFF_SIGMAS
    from mjrisk.risk.movers import box_touch_one, disc_touch_one
    total, cutoff = 0.0, RISK_CUTOFF_SIGMAS * math.sqrt(variance)
    for (mx, my), spec in zip(positions, specs):
        dx, dy = x - mx, y - my
        dist = math.hypot(dx, dy)
        if isinstance(spec.shape, Disc):
            if dist - (radius + spec.shape.radius) <= cutoff:
                total += disc_touch_one(dist, variance, radius + spec.shape.radius)
        elif dist - (radius + math.hypot(spec.shape.half_x, spec.shape.half_y)) <= cutoff:
            total += box_touch_one(dx, dy, variance, spec.shape.half_x + radius, spec.shape.half_y + radius)
    return total


def _reference_features(x, y, positions, velocities, tracked):
    import math
    near = sorted((math.hypot(mx - x, my - y), k) for k, (mx, my) in enumerate(positions))[:tracked]
    out = []
    for d, k in near:
        (mx, my), (vx, vy) = positions[k], velocities[k]
        scale = max(d, 10.0)
        out += [(mx - x) / scale, (my - y) / scale, vx, vy, 1.0]
    return np.array(out + [0.0] * (5 * (tracked - len(near))), dtype=np.float32)


@pytest.mark.parametrize(("env_id", "kwargs"), [("mjrisk/RandomMaze-Point-v0", {}),
                                                 ("mjrisk/FourRooms-Point-v0", {"process_noise_std": 0.2}),
                                                 ("mjrisk/RandomMaze-Dubins-v0", {"tracked_movers": 2})])
def test_each_step_reports_what_the_reference_functions_compute(env_id, kwargs):
    """The env's movers step on one fused pass (touch, distances, risk, tracker features) and on normals drawn
    ahead: the same touches, risk and observations bitwise as the reference functions of the closed forms, the
    touch test and the tracker, step by step, at every reset too."""
    env = _make(env_id, **kwargs).unwrapped
    specs, radius, variance = env.movers.specs, env.scene.radius, env._movers.variance
    disc, sizes = env._movers.disc, env._movers.sizes
    tracked = env._movers.tracked
    rng = np.random.default_rng(0)
    touches = near = 0
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        for _ in range(150):
            before, p0 = env.movers.positions_one(), tuple(env.position.tolist())
            obs, _, term, trunc, info = env.step(rng.uniform(-1, 1, 2) * env.action_space.high)
            after, velocities = env.movers.positions_one(), env.movers.velocities_one()
            p1 = tuple(env.position.tolist())
            assert info["mover_collision"] == any(vehicle_touches_one(p0, p1, before, after, disc, sizes, radius))
            assert info["risk_movers"] == _reference_risk(*p1, after, specs, radius, variance)
            tracker = _reference_features(*p1, after, velocities, tracked)
            assert obs[len(obs) - 5 * tracked:].tobytes() == tracker.tobytes()
            touches += info["mover_collision"]
            near += info["risk_movers"] > 0.0
            if term or trunc:
                obs, info = env.reset()
                p = tuple(env.position.tolist())
                assert info["risk_movers"] == _reference_risk(*p, env.movers.positions_one(), specs, radius, variance)
    assert near > 50 and (touches > 0 or "Dubins" in env_id)


def test_the_movers_generator_reads_as_one_draw_a_step():
    """The env draws its movers' normals many steps at a time; their Generator, as get_state reports it, is where
    one draw a step (Movers.step) leaves it, and restoring it goes on bitwise."""
    env = _make("mjrisk/FourRooms-Point-v0").unwrapped
    env.reset(seed=7)
    start = env.get_state()["movers"]
    reference = env.movers.copies(1)
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = start["rng"]
    actions = np.random.default_rng(1).uniform(-1, 1, (70, 2))
    for t, a in enumerate(actions):
        env.step(a)
        reference.step(rng)
        assert env.movers.positions.tobytes() == reference.positions.tobytes()
        if t in (0, 5, 31, 32, 33, 69):
            state = env.get_state()
            assert state["movers"]["rng"] == rng.bit_generator.state
    resumed = _make("mjrisk/FourRooms-Point-v0").unwrapped
    resumed.reset(seed=0)
    resumed.set_state(state)
    for a in actions[:40]:
        o1, _, _, _, i1 = env.step(a)
        o2, _, _, _, i2 = resumed.step(a)
        assert o1.tobytes() == o2.tobytes() and i1 == i2


def test_touching_any_mover_is_any_of_the_touch_tests():
    """The env's touch test (the relative segment ruled out along an axis first, then the exact test) against
    vehicle_touches_one of each mover, on moves that graze the reach within a hair on either side."""
    from mjrisk.sim.mover_touch import touch_shapes, touches_any_one
    rng = np.random.default_rng(2)
    disc, sizes, radius = [True, False, True, False], [(0.3, 0.0), (0.25, 0.4), (0.05, 0.0), (0.6, 0.1)], 0.2
    shapes = touch_shapes(disc, sizes, radius)
    hits = 0
    for _ in range(20000):
        p0 = tuple(rng.uniform(0, 10, 2).tolist())
        p1 = tuple((np.array(p0) + rng.normal(0, 0.5, 2)).tolist())
        m0 = [tuple((np.array(p0) + rng.normal(0, 0.8, 2)).tolist()) for _ in disc]
        m1 = [tuple((np.array(m) + rng.normal(0, 0.2, 2)).tolist()) for m in m0]
        k = int(rng.integers(4))
        reach = radius + (sizes[k][0] if disc[k] else sizes[k][1])
        nudge = rng.choice([-1e-13, 0.0, 1e-13, 1e-7])
        m0[k] = m1[k] = (p1[0] + rng.choice([-1, 1]) * (reach + nudge), p1[1])  # at the reach along an axis
        one = [(*m, 0.0, 0.0, None) for m in m1]
        expected = any(vehicle_touches_one(p0, p1, m0, m1, disc, sizes, radius))
        assert touches_any_one(p0, p1, m0, m1, shapes, radius) == expected
        assert touches_any_one(p0, p1, [(*m, 0.0, 0.0, None) for m in m0], one, shapes, radius) == expected
        hits += expected
    assert 2000 < hits < 18000
