"""Moving obstacles as a simulation concept (issue 33, :mod:`mjrisk.sim.movers`): reproducible motion that never
touches a wall, placement off the start, goal and walls, predictions that agree with the simulated spread, and
configs as checked data."""

import json
import math
import re

import numpy as np
import pytest

from mjrisk.limits import MAX_MOVER_NOISE, MAX_MOVER_SIZE, MAX_MOVER_SPEED, MAX_MOVERS, MAX_WAYPOINTS
from mjrisk.sim.maze import Maze, get_maze
from mjrisk.sim.mazegen import random_maze
from mjrisk.sim.movers import (
    Box,
    ConstantVelocity,
    Disc,
    MoverError,
    Movers,
    MoverSpec,
    MoverState,
    Patrol,
    RandomWalk,
    movers_from_config,
    movers_to_config,
    sweep_touches_walls,
    touches_walls,
)

SHAPES = (Disc(0.3), Box(0.35, 0.2))
#: A loop through FourRooms' doors: down column 1, across row 2, down column 8, back along row 9.
FOUR_ROOMS_LOOP = ((2.5, 1.5), (2.5, 8.5), (9.5, 8.5), (9.5, 1.5))


def _open_maze(side: int = 41) -> Maze:
    """A big empty room with a wall border."""
    rows = ["#" * side] + ["#" + "." * (side - 2) + "#" for _ in range(side - 2)] + ["#" * side]
    return Maze.from_ascii("\n".join(rows), name="open", start=(1.5, 1.5), goal=(side - 1.5, side - 1.5))


def _gap(maze: Maze, shape, p: np.ndarray) -> np.ndarray:
    """How far ``shape`` at each of ``p`` is from touching a wall or the map's edge (written apart from the
    module's tests): the maze's own clearance for a disc, the separation along x or y for a box."""
    p = p.reshape(-1, 2)
    if isinstance(shape, Disc):
        return maze.clearance(p) - shape.radius
    (h, w), hx, hy = maze.shape, shape.half_x, shape.half_y
    gap = np.minimum.reduce([p[:, 0] - hx, h - p[:, 0] - hx, p[:, 1] - hy, w - p[:, 1] - hy])
    for x0, y0, x1, y1 in maze.wall_boxes():
        apart_x = np.abs(p[:, 0] - 0.5 * (x0 + x1)) - hx - 0.5 * (x1 - x0)
        apart_y = np.abs(p[:, 1] - 0.5 * (y0 + y1)) - hy - 0.5 * (y1 - y0)
        gap = np.minimum(gap, np.maximum(apart_x, apart_y))
    return gap


def _clear_of_walls(maze: Maze, shape, p: np.ndarray) -> np.ndarray:
    return _gap(maze, shape, p) > 0


def _loop_on(maze: Maze, shape, seed: int, away=()) -> Patrol:
    """A patrol round three free cells' centres whose loop is clear for ``shape`` (drawn, then checked), starting
    1.5 or more from the start, the goal and the points ``away``."""
    rng = np.random.default_rng(seed)
    free = np.argwhere(~maze.walls) + 0.5
    for _ in range(5000):
        patrol = Patrol(waypoints=free[rng.choice(len(free), 3, replace=False)].tolist(), speed=0.45, speed_std=0.2)
        try:
            patrol.check(maze, shape, what="patrol")
        except MoverError:
            continue
        if all(math.dist(patrol.waypoints[0], point) > 1.5 for point in (maze.start, maze.goal, *away)):
            return patrol
    raise AssertionError("no clear loop found")


def _every_kind(maze: Maze, seed: int = 0) -> list[MoverSpec]:
    """Every kind in both shapes, fast and noisy so that they meet the walls often."""
    specs, starts = [], []
    for k, shape in enumerate(SHAPES):
        loop = FOUR_ROOMS_LOOP[k:] + FOUR_ROOMS_LOOP[:k]  # the second starts one waypoint on
        patrol = Patrol(loop, speed=0.45, speed_std=0.2) if maze.name == "FourRooms" else \
            _loop_on(maze, shape, seed + k, away=starts)
        starts.append(patrol.waypoints[0])
        specs += [MoverSpec(shape, ConstantVelocity(speed=(0.3, 0.9), accel_std=0.1)),
                  MoverSpec(shape, RandomWalk(step_std=0.3)), MoverSpec(shape, patrol)]
    return specs


def _run(specs, maze, seed: int, steps: int, n: int = 8) -> np.ndarray:
    movers, rng = Movers(specs), np.random.default_rng(seed)
    out = [movers.reset(rng, maze, n=n).positions]
    out += [movers.step(rng).positions for _ in range(steps)]
    return np.stack(out)  # (steps + 1, n, M, 2)


# ---------------------------------------------------------------------- reproducible
def test_the_same_seed_gives_the_same_motion_bitwise_and_another_seed_other_motion():
    maze = get_maze("FourRooms")
    specs = _every_kind(maze)
    a, b, c = (_run(specs, maze, seed, steps=200) for seed in (3, 3, 4))
    assert np.array_equal(a, b)
    for m in range(len(specs)):  # every mover's motion differs, the deterministic patrol's included (its speed)
        assert not np.array_equal(a[1:, :, m], c[1:, :, m])
    assert not np.array_equal(a[1:, 0], a[1:, 1])  # and the copies of one run are independent


# ---------------------------------------------------------------------- walls
@pytest.mark.parametrize("maze", [get_maze("FourRooms")] + [random_maze((10, 10), "rooms", s) for s in (0, 1, 2)],
                         ids=["FourRooms", "rooms-0", "rooms-1", "rooms-2"])
def test_no_mover_ever_touches_a_wall_or_leaves_the_map(maze):
    jumpers = [MoverSpec(Disc(0.05), RandomWalk(step_std=1.5)), MoverSpec(Box(0.05, 0.1), ConstantVelocity((1.5, 3)))]
    specs = _every_kind(maze, seed=7) + jumpers  # steps that would hop over a wall where only their ends were tested
    path = _run(specs, maze, seed=11, steps=2000)
    u = np.linspace(0, 1, 9)[:, None, None, None]
    for m, spec in enumerate(specs):
        assert _clear_of_walls(maze, spec.shape, path[:, :, m]).all(), spec
        if spec.model.placed:  # they move in straight lines: clear all along each step
            assert _clear_of_walls(maze, spec.shape, path[:-1, :, m] + u * np.diff(path[:, :, m], axis=0)).all(), spec
        step = np.hypot(*np.diff(path[:, :, m], axis=0).T)
        assert step.mean() > 0.1, spec  # they move...
        if spec.model.placed:
            assert (step == 0).mean() > 0.01, spec  # ...and are turned back by walls, often


@pytest.mark.parametrize("shape", SHAPES)
def test_a_swept_move_agrees_with_the_shape_tested_all_along_it(shape):
    maze, rng = get_maze("FourRooms"), np.random.default_rng(5)
    a = rng.uniform(0, 11, (3000, 2))
    b = a + rng.normal(0, 0.8, (3000, 2))
    swept = sweep_touches_walls(maze, shape, a, b)
    u = np.linspace(0, 1, 201)[:, None, None]
    along = ~_clear_of_walls(maze, shape, a + u * (b - a)).reshape(len(u), -1)
    assert not (along.any(axis=0) & ~swept).any()  # a touch anywhere on the way is seen
    assert np.array_equal(touches_walls(maze, shape, a) | touches_walls(maze, shape, b),
                          along[0] | along[-1])
    missed = swept & ~along.any(axis=0)  # where only the exact test sees a touch, it is a graze between samples
    gap = _gap(maze, shape, a + u * (b - a)).reshape(len(u), -1).min(axis=0)
    step = np.hypot(*(b - a).T) / (len(u) - 1)
    assert missed.mean() < 0.01 and (gap[missed] < step[missed]).all()
    # a move that jumps over a wall whole is refused although both its ends are free
    jump = np.array([[0.5, 4.4], [0.5, 6.6]])
    assert not touches_walls(maze, Disc(0.05), jump).any() and sweep_touches_walls(maze, Disc(0.05), *jump)


# ---------------------------------------------------------------------- placement
@pytest.mark.parametrize("maze", [get_maze("FourRooms"), random_maze((10, 10), "rooms", 3)], ids=lambda m: m.name)
def test_placement_keeps_off_the_start_goal_walls_and_the_movers_placed_before(maze):
    specs = [MoverSpec(s, k) for s in SHAPES for k in (ConstantVelocity(speed=(0.1, 0.2)), RandomWalk(step_std=0.1))]
    specs.append(MoverSpec(Disc(0.2), Patrol(_loop_on(maze, Disc(0.2), 1).waypoints, speed=0.3, random_phase=True)))
    state = Movers(specs).reset(np.random.default_rng(0), maze, avoid_radius=0.8, n=400)
    assert state.positions.shape == state.velocities.shape == (400, len(specs), 2)
    for m, spec in enumerate(specs):
        p = state.positions[:, m]
        assert _clear_of_walls(maze, spec.shape, p).all()
        for point in (maze.start, maze.goal):
            assert (np.hypot(*(p - point).T) > 0.8 + spec.shape.size).all()
        if spec.model.placed:
            assert (p.std(axis=0) > 1.0).all()  # spread over the map
        else:
            assert p.std(axis=0).max() > 0.1  # along its loop
        for k in range(m):
            assert not _overlap(spec.shape, p, specs[k].shape, state.positions[:, k]).any(), (m, k)


def _overlap(sa, a, sb, b) -> np.ndarray:
    """Written apart: sampled points of one shape inside the other (discs and boxes)."""
    def inside(shape, centre, q):
        if isinstance(shape, Disc):
            return np.hypot(*(q - centre).T) <= shape.radius
        return (np.abs(q - centre) <= (shape.half_x, shape.half_y)).all(axis=1)
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t)], 1) if isinstance(sa, Disc) else np.stack(
        [np.clip(1.5 * np.cos(t), -1, 1), np.clip(1.5 * np.sin(t), -1, 1)], 1)
    half = np.array([sa.radius] * 2 if isinstance(sa, Disc) else [sa.half_x, sa.half_y])
    return np.array([inside(sb, b[i], np.vstack([a[i] + ring * half, a[i]])).any() or inside(sa, a[i], b[i][None])[0]
                     for i in range(len(a))])


@pytest.mark.parametrize("shape", SHAPES)
def test_placement_is_uniform_over_the_free_space(shape):
    n, maze = 4000, _open_maze()
    p = Movers([MoverSpec(shape, RandomWalk(0.1))]).reset(np.random.default_rng(1), maze, avoid=(), n=n).positions[:, 0]
    lo, side = 1.0 + np.array(shape.half_extent), 39.0 - 2 * np.array(shape.half_extent)  # the centres' room
    cdf = (np.sort(p, axis=0) - lo) / side  # the uniform's CDF at the sorted draws, per axis
    ks = np.maximum(np.arange(1, n + 1)[:, None] / n - cdf, cdf - np.arange(n)[:, None] / n).max(axis=0)
    assert (ks < 1.63 / math.sqrt(n)).all(), ks  # Kolmogorov-Smirnov at 1 %


def test_a_patrol_is_placed_on_its_first_waypoint_and_refused_on_the_start():
    maze = get_maze("FourRooms")
    state = Movers([MoverSpec(Disc(0.3), Patrol(FOUR_ROOMS_LOOP, speed=0.4))]).reset(np.random.default_rng(0), maze,
                                                                                      n=5)
    assert (state.positions == FOUR_ROOMS_LOOP[0]).all()
    on_start = Patrol(((1.5, 1.5), (1.5, 4.5)), speed=0.4)
    with pytest.raises(MoverError, match=r"^movers\[1\] .*first waypoint.*avoid_radius"):
        Movers([MoverSpec(Disc(0.3), RandomWalk(0.1)), MoverSpec(Disc(0.3), on_start)]).reset(
            np.random.default_rng(0), maze, avoid_radius=0.5)


def test_a_mover_the_free_space_cannot_hold_is_refused_by_name():
    maze = get_maze("FourRooms")
    with pytest.raises(MoverError, match=r"^movers\[1\] .*free space is too small"):
        Movers([MoverSpec(Disc(0.3), RandomWalk(0.1)), MoverSpec(Disc(3.0), RandomWalk(0.1))]).reset(
            np.random.default_rng(0), maze)
    room = Maze.from_ascii("#####\n#...#\n#...#\n#...#\n#####", start=(2.5, 2.5), goal=(2.5, 2.5))
    with pytest.raises(MoverError, match=r"^movers\[1\] .*too small"):  # room for one, not for a second beside it
        Movers([MoverSpec(Box(1.3, 1.3), RandomWalk(0.1))] * 2).reset(np.random.default_rng(0), room, avoid=())


@pytest.mark.parametrize(("waypoints", "key"), [
    (((2.5, 1.5), (0.5, 5.5)), r"movers\[0\]\.waypoints\[1\] \(0\.5, 5\.5\) is not free"),  # a wall cell
    (((2.5, 1.5), (2.5, 10.9)), r"movers\[0\]\.waypoints\[1\]"),  # off the map for its radius
    (((0.5, 2.5), (0.5, 8.5)), r"movers\[0\]\.waypoints: the segment from waypoints\[0\]"),  # through a wall
    (((2.5, 1.5), (2.5, 8.5), (9.5, 4.5)), r"segment from waypoints\[1\] .* to waypoints\[2\]"),
    (((2.5, 1.5), (2.5, 8.5), (9.5, 8.5)), r"segment from waypoints\[2\] .* to waypoints\[0\]"),  # the closing one
])
def test_a_patrol_whose_loop_meets_a_wall_is_refused_naming_the_waypoint(waypoints, key):
    with pytest.raises(MoverError, match=key):
        Movers([MoverSpec(Disc(0.3), Patrol(waypoints, speed=0.3))]).reset(np.random.default_rng(0),
                                                                          get_maze("FourRooms"))


# ---------------------------------------------------------------------- the kinds
def test_constant_velocity_speeds_stay_in_their_range():
    maze, rng = get_maze("FourRooms"), np.random.default_rng(2)
    noisy, steady = ConstantVelocity(speed=(0.2, 0.6), accel_std=0.1), ConstantVelocity(speed=(0.2, 0.6))
    movers = Movers([MoverSpec(Disc(0.25), noisy), MoverSpec(Box(0.2, 0.3), steady)])
    s = movers.reset(rng, maze, n=2000)
    v0 = np.hypot(*s.velocities[:, 1].T)
    for m in (0, 1):
        speed = np.hypot(*s.velocities[:, m].T)
        assert speed.min() >= 0.2 and speed.max() <= 0.6 and speed.min() < 0.21 and speed.max() > 0.59
        assert abs(speed.mean() - 0.4) < 0.01
        assert (np.abs(s.velocities[:, m].mean(axis=0)) < 3 * 0.4 / math.sqrt(2 * 2000)).all()  # any direction
    stayed = 0
    for _ in range(300):
        before = s.positions
        s = movers.step(rng)
        speed = np.hypot(*s.velocities.transpose(2, 0, 1))
        assert speed[:, 0].max() <= 0.6 + 1e-12
        np.testing.assert_allclose(speed[:, 1], v0, rtol=1e-12)  # reflections keep a noiseless speed
        stayed += (s.positions[:, 1] == before[:, 1]).all(axis=1).sum()
    assert stayed > 1000  # walls were met


def test_constant_velocity_turns_back_the_components_that_meet_a_wall():
    maze = _open_maze()
    walled = Maze(name="one block", walls=maze.walls | (np.arange(41)[:, None] == 20) & (np.arange(41) == 20),
                  start=maze.start, goal=maze.goal)  # a wall cell [20, 21] x [20, 21]
    model = ConstantVelocity(speed=(0.1, 1.0))
    for where, p, v, after in [(maze, (1.6, 20.5), (-0.5, 0.2), (0.5, 0.2)),  # x alone meets the map's edge
                               (maze, (20.5, 39.5), (0.1, 0.7), (0.1, -0.7)),  # y alone
                               (maze, (1.6, 1.6), (-0.5, -0.5), (0.5, 0.5)),  # both alone: into a corner
                               (walled, (19.5, 19.5), (0.6, 0.6), (-0.6, -0.6))]:  # neither alone: a block's corner
        state = model.step(MoverState([p], [v]), np.random.default_rng(0), where, Disc(0.3 if where is maze else 0.1))
        assert state.positions[0].tolist() == list(p) and state.velocities[0].tolist() == list(after)
    free = model.step(MoverState([(10.5, 10.5)], [(0.5, 0.2)]), np.random.default_rng(0), maze, Disc(0.3))
    assert np.allclose(free.positions, [(11.0, 10.7)]) and free.velocities.tolist() == [[0.5, 0.2]]


def test_a_patrol_stays_on_its_loop_and_turns_at_each_waypoint():
    loop = ((2.5, 1.5), (2.5, 3.0), (2.5, 8.5), (9.5, 8.5), (9.5, 1.5))  # a short segment a step can pass whole
    patrol, maze = Patrol(loop, speed=1.713), get_maze("FourRooms")  # k * 1.713 never a multiple of 28 here
    state, rng = patrol.init(np.random.default_rng(0), 1), np.random.default_rng(0)
    a, b = np.array(loop), np.roll(np.array(loop), -1, axis=0)
    targets = []
    for k in range(1, 300):
        state = patrol.step(state, rng, maze, Disc(0.3))
        assert math.isclose(state.phase[0], math.fmod(k * 1.713, patrol.length), abs_tol=1e-9)
        u = np.clip(np.einsum("ki,ki->k", state.positions[0] - a, b - a) / np.einsum("ki,ki->k", b - a, b - a), 0, 1)
        assert np.hypot(*(a + u[:, None] * (b - a) - state.positions[0]).T).min() < 1e-9
        targets.append(int(patrol.target(state)[0]))
    assert set(targets) == set(range(len(loop)))
    assert np.isclose(patrol.length, 2 * (7.0 + 7.0))


def test_a_patrol_with_a_random_phase_starts_anywhere_on_its_loop():
    patrol = Patrol(FOUR_ROOMS_LOOP, speed=0.3, random_phase=True)
    state = patrol.init(np.random.default_rng(0), 4000)
    assert abs(state.phase.mean() / patrol.length - 0.5) < 0.02 and state.phase.max() < patrol.length
    with pytest.raises(MoverError, match="positions"):
        patrol.init(np.random.default_rng(0), 4, positions=np.zeros((4, 2)))


# ---------------------------------------------------------------------- predictions
def _empirical(model, state, t: int, seed: int = 0) -> np.ndarray:
    maze, rng = _open_maze(), np.random.default_rng(seed)
    for _ in range(t):
        state = model.step(state, rng, maze, Disc(0.3))
    return state.positions


@pytest.mark.parametrize(("model", "velocity", "t"), [
    (RandomWalk(step_std=0.1), (0.0, 0.0), 25),
    (ConstantVelocity(speed=(0.0, 2.0), accel_std=0.02), (0.2, -0.1), 20),
])
def test_predictions_agree_with_the_spread_of_many_copies_away_from_walls(model, velocity, t):
    n = 4000
    state = MoverState(np.full((n, 2), 20.5), np.tile(velocity, (n, 1)))
    mean, std = model.predict(state, t)
    assert mean.shape == (n, 2) and std.shape == (n,)
    p = _empirical(model, state, t)
    assert (np.abs(p.mean(axis=0) - mean[0]) < 3 * std[0] / math.sqrt(n)).all()
    assert (np.abs(p.std(axis=0) / std[0] - 1) < 0.1).all()
    m0, s0 = model.predict(state, 0)
    assert np.array_equal(m0, state.positions) and (s0 == 0).all()


def test_a_patrol_prediction_agrees_along_its_track():
    n, t = 4000, 30
    patrol = Patrol(((5.5, 20.5), (35.5, 20.5)), speed=0.5, speed_std=0.1)
    state = patrol.init(np.random.default_rng(0), n)
    mean, std = patrol.predict(state, t)
    np.testing.assert_allclose(mean, np.tile((20.5, 20.5), (n, 1)))
    assert np.allclose(std, math.sqrt(t) * 0.1)
    p = _empirical(patrol, state, t)
    assert abs(p[:, 0].mean() - 20.5) < 3 * std[0] / math.sqrt(n)
    assert abs(p[:, 0].std() / std[0] - 1) < 0.1 and np.allclose(p[:, 1], 20.5)


def test_movers_predict_every_mover_at_once():
    movers = Movers(_every_kind(get_maze("FourRooms")))
    movers.reset(np.random.default_rng(0), get_maze("FourRooms"), n=3)
    mean, std = movers.predict(5)
    assert mean.shape == (3, 6, 2) and std.shape == (3, 6)
    with pytest.raises(ValueError, match=r"^t must be an int"):
        movers.predict(-1)


# ---------------------------------------------------------------------- configs
GOOD = [
    {"kind": "constant_velocity", "count": 3, "shape": "disc", "radius": 0.3, "speed": [0.1, 0.3], "accel_std": 0.05},
    {"kind": "patrol", "shape": "box", "half_size": [0.3, 0.2], "waypoints": [[2.5, 2.5], [2.5, 7.5]],
     "speed": 0.3, "speed_std": 0.05},
    {"kind": "random_walk", "count": 2, "shape": "disc", "radius": 0.25, "step_std": 0.1},
]
BAD_NUMBERS = [float("nan"), float("inf"), -0.3, 1e-310, True, "0.3", None]


def _bad_cases():
    cv, patrol, walk = (dict(t) for t in GOOD)
    cases = [({**cv, "colour": "red"}, "colour"), ({**cv, "kind": "teleport"}, "kind"), ({**cv, "kind": 3}, "kind"),
             ({**cv, "shape": "triangle"}, "shape"), ({**cv, "shape": "box"}, "radius"),  # a disc's key on a box
             ({k: v for k, v in cv.items() if k != "speed"}, "speed"), ({**patrol, "half_size": [0.3]}, "half_size"),
             ({**patrol, "half_size": "big"}, "half_size"), ({**patrol, "half_size": [0.3, -1.0]}, "half_size"),
             ({**cv, "radius": 0.0}, "radius"), ({**cv, "radius": MAX_MOVER_SIZE * 2}, "radius"),
             ({**cv, "speed": [0.3, 0.1]}, "speed"), ({**cv, "speed": [0.0, 0.0]}, "speed"),
             ({**cv, "speed": 0.3}, "speed"), ({**cv, "speed": [0.1, MAX_MOVER_SPEED * 2]}, "speed"),
             ({**cv, "accel_std": MAX_MOVER_NOISE * 2}, "accel_std"), ({**patrol, "speed": 0.0}, "speed"),
             ({**walk, "step_std": 0.0}, "step_std"), ({**patrol, "waypoints": [[2.5, 2.5]]}, "waypoints"),
             ({**patrol, "waypoints": [[2.5, 2.5]] * (MAX_WAYPOINTS + 1)}, "waypoints"),
             ({**patrol, "waypoints": [[2.5, 2.5], [2.5, 2.5]]}, "waypoints[1]"),
             ({**patrol, "waypoints": [[2.5, 2.5], [2.5, 7.5], [2.5, 2.5]]}, "waypoints[2]"),  # closing on the first
             ({**patrol, "waypoints": [[2.5, 2.5], [2.5, float("nan")]]}, "waypoints[1]"),
             ({**patrol, "waypoints": [[2.5, 2.5], [2.5, 2.5, 1.0]]}, "waypoints[1]"),
             ({**patrol, "waypoints": "a loop"}, "waypoints"), ({**patrol, "random_phase": "yes"}, "random_phase"),
             ({**patrol, "random_phase": 1}, "random_phase"), ({**cv, "count": 0}, "count"),
             ({**cv, "count": MAX_MOVERS + 1}, "count"), ({**cv, "count": 2.0}, "count"),
             ({**cv, "count": True}, "count"), ({**cv, "count": "3"}, "count")]
    for bad in BAD_NUMBERS:
        cases += [({**cv, "radius": bad}, "radius"), ({**cv, "speed": [bad, 0.3]}, "speed"),
                  ({**cv, "speed": [0.1, bad]}, "speed"), ({**cv, "accel_std": bad}, "accel_std"),
                  ({**patrol, "half_size": [0.3, bad]}, "half_size"), ({**patrol, "speed": bad}, "speed"),
                  ({**patrol, "speed_std": bad}, "speed_std"), ({**walk, "step_std": bad}, "step_std"),
                  *([] if bad == 1e-310 else [({**patrol, "waypoints": [[2.5, 2.5], [bad, 7.5]]}, "waypoints[1]")])]
    return cases


@pytest.mark.parametrize(("table", "key"), _bad_cases())
def test_every_bad_config_value_is_one_line_naming_its_key_and_what_is_allowed(table, key):
    with pytest.raises(ValueError) as err:
        movers_from_config([GOOD[2], table])
    text = str(err.value)
    assert text.startswith(f"movers[1].{key} ") or text.startswith(f"movers[1].{key}: "), text
    assert "\n" not in text
    assert re.search(r"must be|\(keys: |at most|repeats", text), text


def test_the_whole_config_is_checked_too():
    with pytest.raises(ValueError, match=r"^movers must be a list of tables"):
        movers_from_config({"kind": "random_walk"})
    with pytest.raises(ValueError, match=r"^movers\[0\] must be a table"):
        movers_from_config(["random_walk"])
    with pytest.raises(ValueError, match=rf"^movers\[1\]\.count: {MAX_MOVERS + 1} movers in all.*at most"):
        movers_from_config([{**GOOD[2], "count": MAX_MOVERS}, GOOD[1]])


def test_a_config_round_trips():
    specs = movers_from_config(GOOD)
    assert len(specs) == 6 and isinstance(specs[3].shape, Box) and isinstance(specs[3].model, Patrol)
    tables = movers_to_config(specs)
    assert json.loads(json.dumps(tables)) == tables  # plain values only
    assert movers_from_config(tables) == specs
    assert tables == [{**GOOD[0]}, {**GOOD[1], "count": 1, "random_phase": False}, {**GOOD[2]}]
    again = movers_from_config(movers_to_config(_every_kind(get_maze("FourRooms"))))
    assert again == _every_kind(get_maze("FourRooms"))


def test_what_a_run_is_given_is_checked():
    movers = Movers(movers_from_config(GOOD))
    with pytest.raises(RuntimeError, match="reset"):
        movers.step(np.random.default_rng(0))
    with pytest.raises(ValueError, match="^rng must be a numpy.random.Generator"):
        movers.reset(0, get_maze("FourRooms"))
    for kwargs, key in (({"n": 0}, "n"), ({"n": 1.5}, "n"), ({"avoid_radius": -1.0}, "avoid_radius"),
                        ({"avoid": [(1.0, float("nan"))]}, r"avoid\[0\]")):
        with pytest.raises(ValueError, match=f"^{key} must be"):
            movers.reset(np.random.default_rng(0), get_maze("FourRooms"), **kwargs)
    with pytest.raises(ValueError, match="positions"):
        RandomWalk(0.1).init(np.random.default_rng(0), 3)
    with pytest.raises(ValueError, match=r"^movers: 33 movers, at most 32"):
        Movers([MoverSpec(Disc(0.1), RandomWalk(0.1))] * 33)


# ---------------------------------------------------------------------- one copy, on floats
#: A walled map whose diagonal pinches carry corner seals (the drawn maps have none).
PINCHES = Maze.from_ascii("\n".join([
    "############",
    "#..........#",
    "#.#....#...#",
    "#..#..#....#",
    "#...##.....#",
    "#...##..#..#",
    "#..#..#..#.#",
    "#.#....#...#",
    "#..........#",
    "############"]), name="pinches", start=(1.5, 1.5), goal=(8.5, 10.5))
ONE_COPY_MAZES = {"FourRooms": get_maze("FourRooms"), "rooms-0": random_maze((10, 10), "rooms", 0),
                  "rooms-1": random_maze((10, 10), "rooms", 1)}


def _specs_of_kind(kind: str, maze: Maze) -> list[MoverSpec]:
    """Movers of one kind in both shapes, ordinary and fast (a step about a wall's thickness: a cell, or a corner
    seal's 0.4), or a mix of every kind and jumpers."""
    small = (Disc(0.12), Box(0.1, 0.15))
    if kind == "constant_velocity":
        return [MoverSpec(shape, model) for shape in SHAPES for model in (
            ConstantVelocity((0.3, 0.9), accel_std=0.1), ConstantVelocity((0.2, 0.5)))] + \
            [MoverSpec(shape, ConstantVelocity((0.8, 1.2), accel_std=0.05)) for shape in small]
    if kind == "random_walk":
        return [MoverSpec(shape, RandomWalk(0.3)) for shape in SHAPES] + \
            [MoverSpec(shape, RandomWalk(0.9)) for shape in small]
    if kind == "patrol":
        specs = []  # the two that start on their first waypoints are placed first, apart
        for k, shape in enumerate(SHAPES):
            specs.append(MoverSpec(shape, _loop_on(maze, shape, k, away=[s.model.waypoints[0] for s in specs])))
        return specs + [MoverSpec(s.shape, Patrol(s.model.waypoints, speed=1.1, random_phase=True)) for s in specs]
    jumpers = [MoverSpec(Disc(0.05), RandomWalk(step_std=1.5)), MoverSpec(Box(0.05, 0.1), ConstantVelocity((1.5, 3)))]
    return _every_kind(maze, seed=3) + jumpers


def _vectorised(*args, **kwargs):
    raise AssertionError("the one-copy path ran the vectorised code")


def _trajectory(specs, maze: Maze, seed: int, steps: int, monkeypatch=None):
    """One copy's positions, velocities and patrol phases at every step, as floats, and the Generator's state at
    the end: with ``monkeypatch``, on the float path, with the vectorised code made to fail once placed; without,
    through the vectorised code."""
    import mjrisk.sim.movers as movers_module
    fast = monkeypatch is not None
    movers, rng = Movers(specs), np.random.default_rng(seed)
    movers._fast_one = fast
    movers.reset(rng, maze)
    if fast:
        for cls in (ConstantVelocity, RandomWalk, Patrol):
            monkeypatch.setattr(cls, "step", _vectorised)
        monkeypatch.setattr(movers_module, "sweep_touches_walls", _vectorised)
    rows = []
    for k in range(steps):
        state = movers.step(rng)
        if fast:
            if k % 500 == 0:  # the arrays made from the floats hold the same values
                assert state.positions.shape == (1, len(specs), 2)
                assert state.positions[0].tolist() == [list(p) for p in movers.positions_one()]
                assert state.velocities[0].tolist() == [list(v) for v in movers.velocities_one()]
            rows.append([c for m in state.one() for c in m if c is not None])
        else:
            rows.append([c for s in state.movers
                         for c in [*s.positions[0], *s.velocities[0], *([] if s.phase is None else s.phase)]])
    return np.array(rows), rng.bit_generator.state


@pytest.mark.parametrize(("maze", "kind"), [
    *(pytest.param(maze, kind, id=f"{name}-{kind}") for name, maze in ONE_COPY_MAZES.items()
      for kind in ("constant_velocity", "random_walk", "patrol", "mixed")),
    pytest.param(PINCHES, "mixed", id="pinches-mixed")])
def test_one_copy_on_floats_moves_bitwise_as_the_vectorised_code(maze, kind, monkeypatch):
    specs = _specs_of_kind(kind, maze)
    reference, ref_rng = _trajectory(specs, maze, seed=5, steps=3000)
    fast, fast_rng = _trajectory(specs, maze, seed=5, steps=3000, monkeypatch=monkeypatch)
    assert fast.shape == reference.shape
    differ = np.flatnonzero((fast.view(np.int64) != reference.view(np.int64)).any(axis=1))  # bitwise
    assert len(differ) == 0, f"first differs at step {differ[0] + 1}: {fast[differ[0]]} != {reference[differ[0]]}"
    assert fast_rng == ref_rng  # the same draws, no more
    if kind != "patrol":  # the walls were met (a reflection or a refusal) and were missed
        moved = np.diff(fast[:, 0:2], axis=0)
        assert (moved == 0).all(axis=1).any() and (moved != 0).any(axis=1).any()


def _pressed(maze: Maze, shape, rng: np.random.Generator) -> np.ndarray:
    """Positions where ``shape`` just clears a wall box's corner or the map's (by 1e-13 to 1e-2, along x, y or
    both), and on a disc's rim about a corner, kept where free: ``(P, 2)``."""
    (hx, hy), (h, w) = shape.half_extent, maze.shape
    corners = [(x, y) for x0, y0, x1, y1 in maze.wall_boxes() for x in (x0, x1) for y in (y0, y1)]
    corners += [(0.0, 0.0), (0.0, w), (h, 0.0), (h, w)]
    out = []
    for cx, cy in corners:
        for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            for eps in (1e-13, 1e-7, 1e-2):
                out += [(cx + sx * (hx + eps), cy + sy * (hy + eps)), (cx + sx * (hx + eps), cy + sy * hy * 0.5),
                        (cx + sx * hx * 0.5, cy + sy * (hy + eps))]
                if isinstance(shape, Disc):
                    t = rng.uniform(0, 2 * np.pi, 2)
                    out += list(zip(cx + (hx + eps) * np.cos(t), cy + (hx + eps) * np.sin(t)))
    p = np.array(out)
    return p[~touches_walls(maze, shape, p)]


def _grazing(maze: Maze, shape) -> tuple[np.ndarray, np.ndarray]:
    """Moves along the line where ``shape`` touches a side of a wall box, from 0.25 before the box towards it
    (touching all along, exactly where the sizes are dyadic): positions and velocities ``(P, 2)`` each."""
    hx, hy = shape.half_extent
    p, v = [], []
    for x0, y0, x1, y1 in maze.wall_boxes():
        for y in (y0 - hy, y1 + hy):
            p += [(x0 - hx - 0.25, y), (x1 + hx + 0.25, y)]
            v += [(1.0, 0.0), (-1.0, 0.0)]
        for x in (x0 - hx, x1 + hx):
            p += [(x, y0 - hy - 0.25), (x, y1 + hy + 0.25)]
            v += [(0.0, 1.0), (0.0, -1.0)]
    speeds = np.array([0.5, 1.0, 1.2])[:, None, None]
    return np.tile(p, (len(speeds), 1)), (speeds * np.array(v)).reshape(-1, 2)


@pytest.mark.parametrize("maze", [ONE_COPY_MAZES["FourRooms"], ONE_COPY_MAZES["rooms-1"], PINCHES],
                         ids=["FourRooms", "rooms-1", "pinches"])
@pytest.mark.parametrize("shape", [*SHAPES, Disc(0.05), Box(0.05, 0.45), Disc(0.25), Box(0.25, 0.125)],
                         ids=lambda s: s.describe())
def test_movers_pressed_into_corners_step_on_floats_as_the_vectorised_code(maze, shape):
    """Copies pressed against walls, moving into them and along them (grazing them exactly too), some at the clip
    of their speed: the vectorised step of all at once against ``step_one`` of each, bitwise."""
    import mjrisk.sim.movers as movers_module
    rng = np.random.default_rng(4)
    p = _pressed(maze, shape, rng)
    angles = np.concatenate([np.arange(16) * np.pi / 8, rng.uniform(0, 2 * np.pi, 8)])
    speeds = np.array([0.05, 0.4, 0.9, 1.0, 1.2])  # 1.2: the clip's speed, hit on the edge of its rounding
    v = (speeds[:, None, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)).reshape(-1, 2)
    pairs = np.concatenate([np.arange(len(p)), rng.integers(len(p), size=6000)])  # each position, some twice
    p, v = p[pairs], v[rng.integers(len(v), size=len(pairs))]
    graze_p, graze_v = _grazing(maze, shape)
    free = ~touches_walls(maze, shape, graze_p)
    p, v = np.concatenate([p, graze_p[free]]), np.concatenate([v, graze_v[free]])
    walls = movers_module._WallsOne(maze, shape)
    steady = ConstantVelocity((0.1, 1.2))
    for model in (steady, ConstantVelocity((0.1, 1.2), accel_std=1e-6), RandomWalk(0.3), RandomWalk(1.0)):
        seed = int(rng.integers(1 << 30))
        ref = model.step(MoverState(p, v), np.random.default_rng(seed), maze, shape)
        expected = np.concatenate([ref.positions, ref.velocities], axis=1)
        one_rng = np.random.default_rng(seed)  # copy i's draws: numbers 2 i and 2 i + 1 of the vectorised step's
        got = np.array([model.step_one(one, iter(one_rng.standard_normal(model.draws_one).tolist()), walls)[:4]
                        for one in zip(*p.T.tolist(), *v.T.tolist(), [None] * len(p))])
        differ = np.flatnonzero((got.view(np.int64) != expected.view(np.int64)).any(axis=1))
        assert len(differ) == 0, (model, p[differ[0]], v[differ[0]], got[differ[0]], expected[differ[0]])
        if model is steady:  # the cases were met: turned back on one axis, on both (a corner), moved; clipped
            stayed, flip = (got[:, :2] == p).all(axis=1), got[:, 2:] == -v
            assert (stayed & flip.all(axis=1)).any() and (stayed & (flip.sum(axis=1) == 1)).any()
            assert (~stayed).mean() > 0.2
            assert ((np.abs(got[:, 2:]) != np.abs(v)) & ~stayed[:, None]).any()


def test_the_float_hypot_decides_as_numpy_on_the_edge():
    import mjrisk.sim.movers as movers_module
    rng = np.random.default_rng(0)
    r = rng.uniform(1e-3, 8, 20000)
    t = rng.uniform(0, 2 * np.pi, 20000)
    x, y = r * np.cos(t), r * np.sin(t)
    x = x + rng.integers(-3, 4, len(x)) * np.spacing(x)  # within ulps of the radius, on both sides
    expected = np.hypot(x, y) <= r
    got = [movers_module._hypot_at_most(a, b, c) for a, b, c in zip(x.tolist(), y.tolist(), r.tolist())]
    assert np.array_equal(got, expected)
    assert 0.2 < expected.mean() < 0.8
    assert (np.array([math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist())]) != np.hypot(x, y)).any()  # needed


def test_a_state_of_one_copy_reads_as_arrays_and_floats():
    maze = get_maze("FourRooms")
    movers, rng = Movers(_every_kind(maze)), np.random.default_rng(0)
    first = movers.reset(rng, maze)
    assert movers.positions_one() == [tuple(p) for p in first.positions[0].tolist()]
    state = movers.step(rng)
    assert state.n == 1 and state.positions.flags.writeable is False and state.velocities.flags.writeable is False
    assert [m.positions[0].tolist() for m in state.movers] == state.positions[0].tolist()
    assert [m.phase is None for m in state.movers] == [not isinstance(s.model, Patrol) for s in movers.specs]
    mean, std = movers.predict(3)
    assert mean.shape == (1, 6, 2) and std.shape == (1, 6)
    assert movers.velocities_one() == [tuple(v) for v in movers.velocities[0].tolist()]
    movers.reset(rng, maze, n=2)
    with pytest.raises(MoverError, match="one copy"):
        movers.positions_one()
    assert Movers([]).reset(rng, maze).positions.shape == (1, 0, 2)
    empty = Movers([])
    empty.reset(rng, maze)
    assert empty.step(rng).positions.shape == (1, 0, 2) and empty.positions_one() == []


def test_one_copy_steps_on_the_map_of_its_last_reset():
    """The float path's wall tables belong to a map: reset on another, it steps against that one's walls."""
    first, second = ONE_COPY_MAZES["FourRooms"], ONE_COPY_MAZES["rooms-1"]
    specs = _specs_of_kind("mixed", second)[-2:] + _specs_of_kind("random_walk", second)
    runs = []
    for fast in (True, False):
        movers, rng = Movers(specs), np.random.default_rng(9)
        movers._fast_one = fast
        movers.reset(rng, first)
        for _ in range(20):
            movers.step(rng)
        movers.reset(rng, second)
        runs.append(np.array([movers.step(rng).positions for _ in range(500)]))
    assert runs[0].tobytes() == runs[1].tobytes()


def _crowded() -> Maze:
    """A small map whose free space a few movers fill: placement takes many rounds (the array draws too)."""
    return Maze.from_ascii("\n".join(["#######", "#.....#", "#.#.#.#", "#.....#", "#######"]), name="crowded",
                           start=(1.5, 1.5), goal=(3.5, 5.5))


@pytest.mark.parametrize("affine", [True, False], ids=["affine-draws", "uniform-draws"])
def test_one_copy_placement_on_floats_is_the_vectorised_placement(affine, monkeypatch):
    """A reset of one copy places on floats (`_place_one`): the same positions, velocities and phases bitwise as the
    vectorised placement, and the Generator left in the same state, on maps from roomy to crowded (many rounds)."""
    import mjrisk.sim.movers as movers_module
    monkeypatch.setattr(movers_module, "_UNIFORM_AFFINE", affine and movers_module._UNIFORM_AFFINE)
    cases = [(maze, _specs_of_kind(kind, maze)) for maze in ONE_COPY_MAZES.values()
             for kind in ("constant_velocity", "random_walk", "patrol", "mixed")]
    small = [MoverSpec(Disc(0.2), ConstantVelocity((0.1, 0.4), accel_std=0.05)),
             MoverSpec(Box(0.2, 0.1), RandomWalk(0.2)), MoverSpec(Disc(0.15), RandomWalk(0.1)),
             MoverSpec(Box(0.1, 0.25), ConstantVelocity((0.0, 0.3)))]
    cases.append((_crowded(), small))
    batches = set()  # the candidates a round drew: 1, 2 (scalar draws), 4 and more (array draws)
    candidates = movers_module._candidates_one
    monkeypatch.setattr(movers_module, "_candidates_one",
                        lambda spec, rng, maze, k: batches.add(k) or candidates(spec, rng, maze, k))
    for maze, specs in cases:
        for seed in range(6):
            runs = []
            for fast in (True, False):
                movers, rng = Movers(specs), np.random.default_rng(seed)
                movers._fast_one = fast
                try:
                    state = movers.reset(rng, maze, avoid_radius=0.3)
                except MoverError as err:
                    runs.append(str(err))
                    continue
                runs.append((state.positions.tobytes(), state.velocities.tobytes(),
                             [None if s.phase is None else s.phase.tobytes() for s in state.movers],
                             rng.bit_generator.state))
            assert runs[0] == runs[1], (maze.name, seed)
    assert {1, 2, 4, 8} <= batches


@pytest.mark.parametrize("few", [0, 1000], ids=["cell-table", "every-box"])
def test_one_copy_wall_test_finds_its_boxes_either_way(few, monkeypatch):
    """The float wall test takes a map's boxes from its cell table, or each box where the map has few
    (`_FEW_BOXES`): the same trajectories bitwise either way, as the vectorised code's."""
    import mjrisk.sim.movers as movers_module
    maze = ONE_COPY_MAZES["FourRooms"]
    specs = _specs_of_kind("mixed", maze)
    reference, ref_rng = _trajectory(specs, maze, seed=8, steps=1500)
    monkeypatch.setattr(movers_module, "_FEW_BOXES", few)
    fast, fast_rng = _trajectory(specs, maze, seed=8, steps=1500, monkeypatch=monkeypatch)
    assert fast.view(np.int64).tolist() == reference.view(np.int64).tolist() and fast_rng == ref_rng


def test_a_free_box_keeps_off_every_wall_and_the_edge():
    """Every move a mover's free box lets pass untested (both ends inside) is one the exact wall test finds free,
    for boxes made anywhere: the box of the swept shape keeps off each wall box and the map's edge."""
    import mjrisk.sim.movers as movers_module
    rng = np.random.default_rng(5)
    passed = 0
    for maze in (*ONE_COPY_MAZES.values(), PINCHES):
        for shape in (*SHAPES, Disc(0.05), Box(0.45, 0.05)):
            walls = movers_module._WallsOne(maze, shape)
            free = movers_module._FreeBox(walls)
            h, w = maze.shape
            for x, y in rng.uniform((0, 0), (h, w), (300, 2)).tolist():
                x0, x1, y0, y1 = free._about(x, y)
                if not (x0 < x < x1 and y0 < y < y1):
                    continue
                ends = rng.uniform((x0, y0), (x1, y1), (20, 2))
                ends = np.concatenate([ends, [[x0 + 1e-12, y0 + 1e-12], [x1 - 1e-12, y1 - 1e-12]]])
                for bx, by in ends.tolist():
                    if x0 < bx < x1 and y0 < by < y1:
                        assert not walls.sweep(x, y, bx, by)
                        assert not free.sweep(x, y, bx, by)
                        passed += 1
    assert passed > 1000


def test_the_c_hypot_and_the_affine_draws_are_numpys():
    """The float paths' stand-ins for numpy: its hypot (the C library's, through ctypes where it agrees) and, where
    the probe found them so, its uniform draws as ``lo + (hi - lo) * random()``: bitwise."""
    import mjrisk.sim.movers as movers_module
    rng = np.random.default_rng(6)
    x = rng.standard_normal(100_000) * 10.0 ** rng.integers(-6, 6, 100_000)
    y = rng.standard_normal(100_000) * 10.0 ** rng.integers(-6, 6, 100_000)
    got = np.array([movers_module._hypot_exact(a, b) for a, b in zip(x.tolist(), y.tolist())])
    assert got.view(np.int64).tolist() == np.hypot(x, y).view(np.int64).tolist()
    if movers_module._UNIFORM_AFFINE:
        for lo, hi in ((0.0, 2 * math.pi), (0.35, 11.65), (0.2, 7.8), (0.05, 1.2)):
            a, b = np.random.default_rng(9), np.random.default_rng(9)
            assert a.uniform(lo, hi, 20_000).tolist() == [lo + (hi - lo) * u for u in b.random(20_000).tolist()]
