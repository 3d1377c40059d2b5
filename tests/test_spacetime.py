"""The classical planner among movers (mjrisk.plan.spacetime) and closed-loop certificates of tracked classical
plans (mjrisk.plan.tracked): each certified plan holds when scored apart from its search."""

from __future__ import annotations

import numpy as np
import pytest

from mjrisk.plan.closed_loop import simulate, waypoint_tracker
from mjrisk.plan.lattice import plan_lattice
from mjrisk.plan.spacetime import plan_spacetime, receding_horizon_spacetime
from mjrisk.plan.tracked import certify_tracked
from mjrisk.risk.movers import predicted_risks
from mjrisk.risk.state import ExactRisk, execution_risk
from mjrisk.sim.maze import Maze
from mjrisk.sim.movers import Movers

#: A corridor map with a mover patrolling across its middle (as tests/test_movers_plan.py).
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


def _movers(config=PATROL, maze=CORRIDOR, seed=0):
    movers = Movers.from_config(config)
    movers.reset(np.random.default_rng(seed), maze, avoid=(maze.start, maze.goal), avoid_radius=1.2)
    return movers


def test_a_spacetime_plan_keeps_its_bound_at_every_state_s_time():
    movers = _movers()
    walls = ExactRisk(CORRIDOR)
    for delta in (0.1, 0.2):
        found = plan_spacetime(CORRIDOR, delta, movers)
        plan = found.plan
        assert plan.certified, plan.reason
        again = execution_risk(predicted_risks(walls, plan.positions[1:], movers, sigma=0.5, radius=0.1))
        assert again == pytest.approx(plan.risk, abs=1e-12) and again <= delta
        assert np.abs(plan.actions).max() <= 1.0 + 1e-12
        assert found.lower_bound <= plan.distance + 1e-9


def test_the_plan_waits_where_the_static_plan_would_cross_the_mover():
    movers = _movers()
    plan = plan_spacetime(CORRIDOR, 0.1, movers).plan
    waits = int((np.abs(plan.actions).sum(axis=1) == 0.0).sum())
    assert waits >= 1  # it lets the patrol pass
    static = plan_lattice(CORRIDOR, 0.1).plan
    scored = execution_risk(predicted_risks(ExactRisk(CORRIDOR), static.positions[1:], movers, sigma=0.5, radius=0.1))
    assert scored > 0.1  # the static plan, scored among the movers on its clock, is over the bound


def test_no_movers_gives_the_static_planner_s_path():
    empty = Movers.from_config([])
    empty.reset(np.random.default_rng(0), CORRIDOR, avoid=(CORRIDOR.start, CORRIDOR.goal), avoid_radius=1.2)
    a = plan_spacetime(CORRIDOR, 0.2, empty).plan
    b = plan_lattice(CORRIDOR, 0.2, smooth=False).plan
    assert a.certified and b.certified
    assert a.distance == pytest.approx(b.distance, abs=1e-9)


def test_spacetime_refusals():
    movers = _movers()
    assert "least-risk lattice path" in plan_spacetime(CORRIDOR, 0.01, movers).plan.reason
    short = plan_spacetime(CORRIDOR, 0.3, movers, horizon=3).plan
    assert not short.certified and "within 3 steps" in short.reason
    with pytest.raises(TypeError, match="movers"):
        plan_spacetime(CORRIDOR, 0.1, PATROL)
    with pytest.raises(ValueError, match="horizon"):
        plan_spacetime(CORRIDOR, 0.1, movers, horizon=0)
    other = Maze.from_ascii("S.........\n..........\n.........G")
    with pytest.raises(ValueError, match="another map"):
        plan_spacetime(other, 0.1, movers)


@pytest.mark.parametrize("with_movers", [False, True])
def test_a_tracked_certificate_holds_on_fresh_executions(with_movers):
    movers = _movers() if with_movers else None
    delta = 0.3 if with_movers else 0.2  # the corridor's start is near walls: the loop's risk starts high
    found = certify_tracked(CORRIDOR, delta, movers=movers, rollouts=500, seed=1)
    plan = found.plan
    assert plan.certified and plan.measure == "closed_loop", plan.reason
    assert plan.risk_upper <= delta and 0.0 <= plan.conditioned_delta <= delta
    out = simulate(CORRIDOR, waypoint_tracker(plan.positions), start=plan.positions[0], goal=plan.goal,
                   goal_radius=plan.goal_radius, sigma=0.5, rollouts=2000, max_steps=len(plan.positions) + 19,
                   rng=np.random.default_rng(12345), movers=movers)
    p = out.touched.mean()
    assert p <= delta + 2 * np.sqrt(p * (1 - p) / 2000)


def test_tracked_without_a_plan_says_so():
    walled = Maze.from_ascii("S..#...\n...#...\n...#..G")
    plan = certify_tracked(walled, 0.2, rollouts=50).plan
    assert not plan.certified and "reaches the goal circle" in plan.reason
    with pytest.raises(ValueError, match="rollouts"):
        certify_tracked(CORRIDOR, 0.2, rollouts=0)


# ---------------------------------------------------------------------- receding horizon
def _receding_run(controller, movers, *, rollouts, max_steps, sigma=0.3, seed=1):
    return simulate(CORRIDOR, controller, start=CORRIDOR.start, goal=CORRIDOR.goal, goal_radius=1.2, sigma=sigma,
                    rollouts=rollouts, max_steps=max_steps, rng=np.random.default_rng(seed), movers=movers)


def test_receding_spacetime_replans_at_the_expected_steps_with_the_remaining_budget():
    movers, delta, every = _movers(), 0.3, 2
    controller = receding_horizon_spacetime(CORRIDOR, delta, movers, replan_every=every, horizon=30)
    assert controller.sees_movers and controller.rollouts is None and controller.vehicle == "point"
    out = _receding_run(controller, movers, rollouts=3, max_steps=30)
    assert out.reached.sum() >= 2
    assert len(controller.solve_times) == sum(not d.status.startswith("skipped") for d in controller.decisions) > 0
    for i in range(3):
        mine = {d.step: d for d in controller.decisions if d.execution == i}
        assert sorted(mine) == list(range(0, int(out.steps[i]), every))
        spent, plan, made = 0.0, None, 0
        for t in range(int(out.steps[i])):
            if t and plan is not None:  # the state reached at step t, under the plan in force before it
                spent += plan.risks[min(t - made, len(plan.risks)) - 1]
            d = mine.get(t)
            if d is None:
                continue
            assert d.budget == pytest.approx(delta - spent, abs=1e-12)  # delta less the shares reached so far
            if d.status == "ok":
                plan, made = d.result.plan, t
                assert plan.certified and plan.risk <= d.budget * (1 + 1e-12)
                assert np.allclose(plan.positions[0], out.positions[i, t])  # from where the execution stood
        assert spent <= delta * (1 + 1e-9)


def test_receding_spacetime_tracks_each_plan_it_makes():
    movers, every = _movers(), 3
    controller = receding_horizon_spacetime(CORRIDOR, 0.3, movers, replan_every=every, horizon=30, budget="delta")
    out = _receding_run(controller, movers, rollouts=1, max_steps=30, sigma=0.0)  # noise-free: on each state
    assert out.reached[0] and not out.touched[0]
    for d in controller.decisions:
        assert d.budget == 0.3 and d.status == "ok"
        ahead = min(every, int(out.steps[0]) - d.step, len(d.result.plan.positions) - 1)
        assert np.allclose(out.positions[0, d.step:d.step + ahead + 1], d.result.plan.positions[:ahead + 1],
                           atol=1e-9)


def test_receding_spacetime_bad_input():
    movers = _movers()
    with pytest.raises(ValueError, match="n_waypoints is not an option of receding_horizon_spacetime"):
        receding_horizon_spacetime(CORRIDOR, 0.2, movers, n_waypoints=4)
    with pytest.raises(TypeError, match="movers must be a placed"):
        receding_horizon_spacetime(CORRIDOR, 0.2, None)
    with pytest.raises(ValueError, match="replan_every must be an integer >= 1"):
        receding_horizon_spacetime(CORRIDOR, 0.2, movers, replan_every=0)
    with pytest.raises(ValueError, match="budget must be one of"):
        receding_horizon_spacetime(CORRIDOR, 0.2, movers, budget="all")
    with pytest.raises(ValueError, match="delta"):
        receding_horizon_spacetime(CORRIDOR, 1.5, movers)
    other = Maze.from_ascii(CORRIDOR.to_ascii().replace("#.........#\n#.........#", "#.........#\n#....#....#", 1),
                            start=CORRIDOR.start, goal=CORRIDOR.goal)
    with pytest.raises(ValueError, match="placed on another map"):
        receding_horizon_spacetime(other, 0.2, movers)
    controller = receding_horizon_spacetime(CORRIDOR, 0.2, movers)
    with pytest.raises(ValueError, match="pass movers= to simulate"):
        simulate(CORRIDOR, controller, start=CORRIDOR.start, goal=CORRIDOR.goal, goal_radius=1.2, sigma=0.3,
                 rollouts=2, max_steps=3)
