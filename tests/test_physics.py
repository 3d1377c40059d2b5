import math

import mujoco
import numpy as np
import pytest

from mjrisk.sim.maze import get_maze
from mjrisk.sim.physics import Mover
from mjrisk.sim.scene import VEHICLE_PREFIX, Scene, build_spec
from mjrisk.sim.vehicles import DubinsCar

from .conftest import MAZE_NAMES


@pytest.fixture
def one():
    return Mover(Scene.create("OneObstacle"))  # wall cells x in [5, 6], y in [4, 7]


def test_free_motion_is_exact(one):
    p, touched = one.move(np.array([2.0, 5.0]), np.array([0.7, -0.4]))
    assert p == pytest.approx([2.7, 4.6], abs=1e-12) and not touched


def test_free_flight_shortcut_equals_the_sub_steps(one, monkeypatch, rng):
    starts = np.array([get_maze("OneObstacle").sample_free(rng, 0.1) for _ in range(200)])
    vels = rng.uniform(-1, 1, size=(200, 2))
    fast = [one.move(p, v) for p, v in zip(starts, vels)]
    monkeypatch.setattr(Mover, "_time_to_contact", lambda self, *args: 0.0)
    monkeypatch.setattr(one._blocked, "box_is_free", lambda *box: False)
    slow = [one.move(p, v) for p, v in zip(starts, vels)]
    for (pf, tf), (ps, ts) in zip(fast, slow):
        assert pf == pytest.approx(ps, abs=1e-9) and tf == ts


def test_head_on_stops_at_the_wall(one):
    p, touched = one.move(np.array([4.0, 5.5]), np.array([1.0, 0.0]))
    assert touched and p == pytest.approx([4.9, 5.5], abs=1e-9)


def test_slides_along_a_wall(one):
    p, touched = one.move(np.array([4.0, 5.0]), np.array([1.0, 1.0]))
    assert touched and p == pytest.approx([4.9, 6.0], abs=1e-9)  # x blocked, y kept in full


def test_inside_corner_blocks_both_axes():
    mover = Mover(Scene.create("OneObstacle"))
    p, touched = mover.move(np.array([0.5, 0.5]), np.array([-1.0, -1.0]))
    assert touched and p == pytest.approx([0.1, 0.1], abs=1e-9)


def test_slides_around_an_outside_corner(one):
    # Aimed just inside the obstacle's corner (5, 4): pushed round it, never into it.
    p, touched = one.move(np.array([4.0, 3.0]), np.array([1.0, 1.02]))
    assert touched and get_maze("OneObstacle").clearance(p) >= 0.1 - 1e-9
    assert p[1] < 4.0 or p[0] < 5.0


def test_never_tunnels_even_when_pushed_hard(one):
    p = np.array([4.85, 5.5])
    for _ in range(50):
        p, _ = one.move(p, np.array([1.0, 0.0]) + np.array([2.0, 0.0]))  # 3 units/s into a 1-unit wall
        assert p[0] <= 4.9 + 1e-9


@pytest.mark.parametrize("name", MAZE_NAMES)
def test_random_motion_never_penetrates(name, rng):
    scene = Scene.create(name)
    mover, maze = Mover(scene), scene.maze
    p = np.array(maze.start)
    worst = np.inf
    for _ in range(1500):
        p, _ = mover.move(p, rng.uniform(-1, 1, 2) + rng.normal(0, 0.5, 2))
        worst = min(worst, float(maze.clearance(p)))
    assert worst >= 0.1 - 0.01  # penetration under 1 cm (in fact none: push-out is exact)
    assert worst >= 0.1 - 1e-9


def test_touching_reports_contacts(one):
    assert one.touching(np.array([4.95, 5.5]))
    assert not one.touching(np.array([4.85, 5.5]))


def _mj_step_reference(start, velocity, seconds=1.0, dt=0.0025):
    """The same step with MuJoCo's integrator: velocity actuators and soft frictionless contacts."""
    spec = build_spec("OneObstacle", "point")
    spec.option.timestep = dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for axis in "xy":
        act = spec.add_actuator(name=f"v{axis}", target=VEHICLE_PREFIX + axis, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_velocity(kv=20.0)
    for g in spec.geoms:
        g.solref = [2 * dt, 1.0]
    m = spec.compile()
    d = mujoco.MjData(m)
    d.qpos[:] = start
    d.qvel[:] = velocity
    d.ctrl[:] = velocity
    mujoco.mj_step(m, d, nstep=round(seconds / dt))
    return d.qpos.copy()


@pytest.mark.parametrize(("start", "velocity"), [
    ((4.0, 5.0), (1.0, 1.0)), ((4.0, 3.0), (0.6, 1.0)), ((6.5, 6.0), (-1.0, 0.5)), ((1.0, 0.5), (-0.5, -1.0)),
    ((2.0, 5.0), (0.7, -0.4)),
])
def test_agrees_with_mujoco_integrator(one, start, velocity):
    ours, _ = one.move(np.array(start), np.array(velocity))
    ref = _mj_step_reference(start, velocity)
    assert ours == pytest.approx(ref, abs=0.02)


def test_dubins_kinematics():
    car = DubinsCar()
    assert (car.theta, car.speed) == (0.0, 0.5)
    v = car.velocity(math.pi / 4, 0.5)
    assert car.speed == 1.0 and v == pytest.approx([math.cos(math.pi / 4), math.sin(math.pi / 4)])
    car.velocity(0.0, 0.5)
    assert car.speed == 1.0  # clipped to [0, 1]
    for _ in range(5):
        car.velocity(math.pi / 4, -0.5)
    assert car.speed == 0.0 and -math.pi < car.theta <= math.pi
    assert car.theta == pytest.approx(math.atan2(math.sin(6 * math.pi / 4), math.cos(6 * math.pi / 4)))


@pytest.mark.parametrize("name", ["OneObstacle", "FourRooms"])
def test_scalar_segment_distance_agrees_with_the_batched_one(name, rng):
    """The mover's scalar segment-to-box distance (its per-step hot path) and the batched one that the closed
    loop and the swept risk use are two codings of one function: they must agree to rounding, crossings and
    axis-parallel segments included."""
    from mjrisk.risk.swept import segment_wall_distance
    from mjrisk.sim.physics import _segment_box_distance

    maze = get_maze(name)
    h, w = maze.shape
    p = rng.uniform(0.0, [h, w], size=(400, 2))
    q = p + rng.uniform(-2.0, 2.0, size=(400, 2))
    q[:50, 0] = p[:50, 0]  # vertical
    q[50:100, 1] = p[50:100, 1]  # horizontal
    q[100:110] = p[100:110]  # a point
    boxes = maze.wall_boxes()
    scalar = [min(_segment_box_distance(*a, *b, bx.x0, bx.y0, bx.x1, bx.y1) for bx in boxes) for a, b in zip(p, q)]
    batched = segment_wall_distance(maze, p, q)
    assert (batched == 0.0).sum() > 20 and (batched > 0.0).sum() > 20  # both kinds of segment were drawn
    assert np.asarray(scalar) == pytest.approx(batched, abs=1e-9)
