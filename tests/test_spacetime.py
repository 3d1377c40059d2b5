"""The classical planner among movers (mjrisk.plan.spacetime) and closed-loop certificates of tracked classical
plans (mjrisk.plan.tracked): each certified plan holds when scored apart from its search."""

from __future__ import annotations

import numpy as np
import pytest

from mjrisk.plan.closed_loop import simulate, waypoint_tracker
from mjrisk.plan.lattice import plan_lattice
from mjrisk.plan.spacetime import plan_spacetime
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
