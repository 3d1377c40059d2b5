"""IRA among moving obstacles (issue 33, item 6): time-indexed mover boxes in the chance-constrained MILP, solved
once (plan_ira_movers) or in closed loop (receding_horizon_ira). Small maps and few waypoints keep it fast."""

import numpy as np
import pytest
from scipy.stats import norm

from mjrisk.plan import ira_movers
from mjrisk.plan.closed_loop import simulate
from mjrisk.plan.ira import IRAResult, plan_ira
from mjrisk.plan.ira_movers import plan_ira_movers, receding_horizon_ira
from mjrisk.plan.receding import observed_movers
from mjrisk.risk.movers import predicted_risks
from mjrisk.risk.state import ExactRisk
from mjrisk.sim.maze import Maze, get_maze
from mjrisk.sim.movers import (
    Box,
    ConstantVelocity,
    Disc,
    Movers,
    MoverSpec,
    MoversState,
    MoverState,
    Patrol,
    RandomWalk,
)

EMPTY = Maze.from_ascii("\n".join(["." * 11] * 11), name="Empty", start=(2.0, 5.0), goal=(9.0, 5.0))
SMALL = Maze.from_ascii("\n".join(["." * 9] * 9), name="Small", start=(1.5, 4.5), goal=(7.5, 4.5))
SIGMA = 0.5


def _cv():
    return ConstantVelocity(speed=(0.0, 1.5))


def _at(specs, positions, velocities, maze=EMPTY):
    """``specs`` standing at ``positions`` with ``velocities`` (one copy): a scene's movers as they stand now."""
    states = [MoverState([p], [v]) for p, v in zip(positions, velocities)]
    return Movers(specs).placed(maze, MoversState.of(states, 1))


def _clearance_and_margin(result, movers, k):
    """Per waypoint ``1..N``: the clearance of mover ``k``'s box at that waypoint's time (grown by the radius 0.1)
    and the margin its allocation asks for."""
    wp, n = result.waypoints, len(result.waypoints) - 1
    half = np.array(movers.specs[k].shape.half_extent) + 0.1
    col = result.constraint_names.index(f"mover_{k}")
    clear, margin = np.empty(n), np.empty(n)
    for t in range(1, n + 1):
        mean, std = movers.predict(t)
        clear[t - 1] = (np.abs(wp[t] - mean[0, k]) - half).max()
        margin[t - 1] = np.hypot(SIGMA, std[0, k]) * norm.ppf(1.0 - result.allocation[t - 1, col])
    return clear, margin


# ---------------------------------------------------------------------- solved once
@pytest.mark.parametrize("movers", [None, _at([], [], [], maze=get_maze("OneObstacle"))], ids=["None", "empty"])
def test_without_movers_the_result_is_plan_iras(movers):
    want = plan_ira("OneObstacle", 0.2, n_waypoints=10)
    got = plan_ira_movers("OneObstacle", 0.2, movers, n_waypoints=10)
    assert got.success and want.success
    assert np.array_equal(got.waypoints, want.waypoints) and np.array_equal(got.allocation, want.allocation)
    assert (got.cost, got.iterations, got.constraint_names) == (want.cost, want.iterations, want.constraint_names)


def test_a_parked_mover_makes_the_plan_detour_and_keeps_its_margin():
    straight = plan_ira_movers(EMPTY, 0.1, None, n_waypoints=8)
    assert np.allclose(straight.waypoints[:, 1], 5.0, atol=1e-6)
    parked = _at([MoverSpec(Disc(0.3), RandomWalk(step_std=0.05))], [(5.5, 5.0)], [(0.0, 0.0)])
    result = plan_ira_movers(EMPTY, 0.1, parked, n_waypoints=8, max_iter=10)
    assert result.success, result.status
    assert np.abs(result.waypoints[:, 1] - 5.0).max() > 0.4 + 0.5  # round the grown disc, and some margin
    clear, margin = _clearance_and_margin(result, parked, 0)
    assert (clear >= margin - 1e-6).all()  # every waypoint outside the box grown by its margin at its time
    assert np.isclose(clear, margin, atol=1e-4).any()  # and the detour is shaped by it
    assert result.cost > straight.cost + 0.1


def test_a_mover_that_moves_away_by_then_leaves_the_straight_line():
    away = _at([MoverSpec(Disc(0.3), _cv())], [(5.5, 5.0)], [(0.0, 1.0)])  # on the line now, 3 units off by step 3
    result = plan_ira_movers(EMPTY, 0.1, away, n_waypoints=8)
    assert result.success
    assert np.allclose(result.waypoints[:, 1], 5.0, atol=1e-6)
    assert result.cost == pytest.approx(plan_ira(EMPTY, 0.1, n_waypoints=8).cost, abs=1e-6)
    clear, margin = _clearance_and_margin(result, away, 0)
    assert (clear >= margin - 1e-6).all()


def test_a_crossing_mover_is_avoided_at_the_time_it_crosses():
    # Seven waypoints leave about one step to spare: the vehicle passes x = 5.5 near steps 3 and 4, when the mover,
    # crossing the line upwards at 0.8 a step, is there (at y = 4.4 and 5.2).
    crossing = _at([MoverSpec(Box(0.3, 0.3), _cv())], [(5.5, 2.0)], [(0.0, 0.8)])
    result = plan_ira_movers(EMPTY, 0.1, crossing, n_waypoints=7, max_iter=10)
    assert result.success, result.status
    clear, margin = _clearance_and_margin(result, crossing, 0)
    assert (clear >= margin - 1e-6).all()
    wp, t = result.waypoints, np.arange(1, 8)

    def clear_at(shift):  # the clearance were the mover where it is a step later (+1) or earlier (-1)
        mean = np.array([5.5, 2.0]) + 0.8 * np.outer(t + shift, [0.0, 1.0])
        return (np.abs(wp[1:] - mean) - 0.4).max(axis=1)

    # The path is pinned by the mover where it is at that very step: a waypoint that just keeps its margin, and that
    # would be 0.8 nearer or farther a step before or after.
    pinned = np.isclose(clear, margin, atol=1e-4)
    for shift in (-1, 1):
        pinned &= np.abs(clear_at(shift) - clear) > 0.5
    assert pinned.any()


def test_the_allocation_stays_within_delta_and_bounds_the_risk():
    maze = get_maze("OneObstacle")
    movers = _at([MoverSpec(Disc(0.3), _cv()), MoverSpec(Box(0.4, 0.3), _cv()),
                  MoverSpec(Disc(0.4), RandomWalk(step_std=0.1))],
                 [(5.5, 3.0), (6.0, 8.0), (4.0, 6.5)], [(0.0, 0.5), (0.0, -0.6), (0.0, 0.0)], maze=maze)
    delta = 0.1
    result = plan_ira_movers(maze, delta, movers, n_waypoints=10, max_iter=8)
    assert result.success, result.status
    assert result.allocation.shape == (10, len(result.constraint_names))
    assert result.constraint_names[-3:] == ["mover_0", "mover_1", "mover_2"]
    assert result.allocation.sum() <= delta * (1 + 1e-12)  # Boole: walls and movers, all waypoints
    assert (result.allocation[:, -3:] > 0).all()
    risk = predicted_risks(ExactRisk(maze, radius=0.1, sigma=SIGMA), result.waypoints[1:], movers, sigma=SIGMA,
                           radius=0.1)
    assert risk.sum() <= delta  # each waypoint's exact risk is within the shares it was given


def test_refusals_say_which_cause_holds():
    goal_covered = _at([MoverSpec(Box(2.0, 2.0), _cv())], [(9.0, 5.0)], [(0.0, 0.0)])
    status = plan_ira_movers(EMPTY, 0.1, goal_covered).status
    assert status.startswith("infeasible: movers[0]") and "goal region" in status
    wall = _at([MoverSpec(Disc(0.2), _cv()), MoverSpec(Box(2.0, 0.2), _cv())], [(2.0, 1.0), (5.5, 5.0)],
               [(0.0, 0.0), (0.0, 0.0)])
    status = plan_ira_movers(EMPTY, 0.1, wall, n_waypoints=6).status
    assert status.startswith("infeasible: the walls alone leave a path, but movers[1] ") and "movers[0]" not in status
    status = plan_ira_movers("OneObstacle", 0.2, _at([MoverSpec(Disc(0.3), _cv())], [(1.0, 1.0)], [(0.0, 0.0)],
                                                      maze=get_maze("OneObstacle")), n_waypoints=2).status
    assert status.startswith("infeasible: the goal region is") and "raise n_waypoints" in status  # the walls' cause
    assert plan_ira_movers(EMPTY, 0.1, goal_covered, explain=False).status == "infeasible"


# ---------------------------------------------------------------------- receding horizon
def _scene(seed=0):
    specs = [MoverSpec(Disc(0.3), Patrol(waypoints=((4.5, 1.0), (4.5, 8.0)), speed=0.5, speed_std=0.05)),
             MoverSpec(Box(0.3, 0.3), ConstantVelocity(speed=(0.3, 0.3), accel_std=0.02))]
    movers = Movers(specs)
    movers.reset(np.random.default_rng(seed), SMALL, avoid_radius=1.5)
    return movers


def _run(controller, movers, *, rollouts, max_steps, sigma=0.3, seed=1):
    return simulate(SMALL, controller, start=SMALL.start, goal=SMALL.goal, goal_radius=1.2, sigma=sigma,
                    rollouts=rollouts, max_steps=max_steps, rng=np.random.default_rng(seed), movers=movers)


def test_receding_horizon_resolves_at_the_expected_steps_with_the_remaining_budget():
    movers, delta, every = _scene(), 0.2, 2
    controller = receding_horizon_ira(SMALL, delta, movers, replan_every=every, horizon=6, max_iter=3)
    assert controller.sees_movers and controller.rollouts is None and controller.vehicle == "point"
    out = _run(controller, movers, rollouts=5, max_steps=14)
    assert out.reached.sum() >= 4
    assert len(controller.solve_times) == len(controller.decisions) > 0
    assert all(t > 0 for t in controller.solve_times)
    for i in range(5):
        mine = [d for d in controller.decisions if d.execution == i]
        assert [d.step for d in mine] == list(range(0, int(out.steps[i]), every))
        spent = 0.0
        for d in mine:  # each re-solve had delta less the allocation of the waypoints reached so far
            assert d.budget == pytest.approx(delta - spent, abs=1e-12) and d.status == "optimal"
            assert d.result.allocation.sum() <= d.budget * (1 + 1e-12)
            spent += d.result.allocation[:every].sum(axis=1).sum()
        assert spent <= delta * (1 + 1e-12)


def test_receding_horizon_tracks_each_plan_it_makes():
    movers, every = _scene(), 3
    controller = receding_horizon_ira(SMALL, 0.2, movers, replan_every=every, horizon=6, max_iter=3, budget="delta")
    out = _run(controller, movers, rollouts=1, max_steps=10, sigma=0.0)  # noise-free: it lands on each waypoint
    assert out.reached[0]
    for d in controller.decisions:
        assert d.budget == 0.2 and d.result.success
        ahead = min(every, int(out.steps[0]) - d.step)
        assert np.allclose(out.positions[0, d.step:d.step + ahead + 1], d.result.waypoints[:ahead + 1], atol=1e-9)


def test_a_failed_resolve_keeps_the_previous_plan(monkeypatch):
    movers = _scene()
    real, calls = ira_movers.plan_ira_movers, []

    def flaky(*args, **kw):
        calls.append(kw["start"])
        if len(calls) == 1:
            return real(*args, **kw)
        return IRAResult("time_limit", None, None, [], float("nan"), 1, 0.0, 0.0, args[1])

    monkeypatch.setattr(ira_movers, "plan_ira_movers", flaky)
    controller = receding_horizon_ira(SMALL, 0.2, movers, replan_every=1, horizon=8, max_iter=3)
    out = _run(controller, movers, rollouts=1, max_steps=8, sigma=0.0)
    first = controller.decisions[0].result.waypoints
    steps = int(out.steps[0])
    assert len(calls) == steps and [d.status for d in controller.decisions[1:]] == ["time_limit"] * (steps - 1)
    assert np.allclose(out.positions[0, :steps + 1], first[:steps + 1], atol=1e-9)


def test_observed_movers_predict_as_the_movers_themselves():
    movers = _scene(seed=3)
    rng = np.random.default_rng(4)
    for _ in range(7):
        movers.step(rng)
    seen = observed_movers(movers, movers.positions[0], movers.velocities[0])
    for t in (1, 4, 9):
        (m0, s0), (m1, s1) = movers.predict(t), seen.predict(t)
        assert np.allclose(m0, m1, atol=1e-9) and np.allclose(s0, s1)


def test_the_controller_needs_the_movers_observed():
    controller = receding_horizon_ira(SMALL, 0.2, _scene(), horizon=6)
    with pytest.raises(ValueError, match="pass movers= to simulate"):
        simulate(SMALL, controller, start=SMALL.start, goal=SMALL.goal, goal_radius=1.2, sigma=0.3, rollouts=2,
                 max_steps=3)


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("call, name", [
    (lambda m: plan_ira_movers(EMPTY, 0.0, m), "delta"),
    (lambda m: plan_ira_movers(EMPTY, 1.0, m), "delta"),
    (lambda m: plan_ira_movers(EMPTY, 0.1, Movers([MoverSpec(Disc(0.3), _cv())])), "movers"),
    (lambda m: plan_ira_movers(EMPTY, 0.1, m.copies(2)), "movers"),
    (lambda m: plan_ira_movers(EMPTY, 0.1, "movers"), "movers"),
    (lambda m: plan_ira_movers(EMPTY, 0.1, m, hurry=-1.0), "hurry"),
    (lambda m: receding_horizon_ira(EMPTY, 1.5, m), "delta"),
    (lambda m: receding_horizon_ira(EMPTY, 0.1, Movers([MoverSpec(Disc(0.3), _cv())])), "movers"),
    (lambda m: receding_horizon_ira(EMPTY, 0.1, m, replan_every=0), "replan_every"),
    (lambda m: receding_horizon_ira(EMPTY, 0.1, m, replan_every=11, horizon=10), "replan_every"),
    (lambda m: receding_horizon_ira(EMPTY, 0.1, m, horizon=0), "horizon"),
    (lambda m: receding_horizon_ira(EMPTY, 0.1, m, budget="all"), "budget"),
    (lambda m: receding_horizon_ira(EMPTY, 0.1, m, n_waypoints=5), "n_waypoints"),
    (lambda m: receding_horizon_ira(EMPTY, 0.1, m, sigma=0.0), "sigma"),
])
def test_bad_input_is_a_one_line_error_naming_the_argument(call, name):
    movers = _at([MoverSpec(Disc(0.3), _cv())], [(5.5, 5.0)], [(0.0, 0.0)])
    with pytest.raises(ValueError, match=name) as err:
        call(movers)
    assert "\n" not in str(err.value)
