"""The reference planner (mjrisk.plan.frontier): checked, shortest-found paths that keep the state risk bound."""

import numpy as np
import pytest

from mjrisk.plan.frontier import plan_reference
from mjrisk.plan.paths import distance_to_goal
from mjrisk.risk.state import ExactRisk, execution_risk
from mjrisk.risk.swept import segments_touch_walls
from mjrisk.sim.maze import Maze

MAP = Maze.from_ascii("""
S.....
......
..##..
..##..
......
.....G
""")
# A path around the block, inside the step box |u|_inf <= 1 (risk 0.35 at sigma 0.3).
WARM = np.array([MAP.start, (1.2, 1.3), (1.5, 2.3), (1.6, 3.3), (1.8, 4.3), (2.8, 4.6), (3.8, 4.8), (4.8, 5.0),
                 (5.2, 5.2)])
KW = {"goal_radius": 0.5, "sigma": 0.3, "radius": 0.1}


@pytest.fixture(scope="module")
def plans():
    return {d: plan_reference(MAP, d, [WARM], **KW) for d in (0.1, 0.3)}


@pytest.mark.parametrize("delta", [0.1, 0.3])
def test_reference_plans_pass_every_constraint_when_recomputed(plans, delta):
    plan = plans[delta]
    assert plan.success
    p = plan.positions
    assert np.allclose(p[0], MAP.start)
    risk = execution_risk(ExactRisk(MAP, radius=0.1, sigma=0.3)(p[1:]))
    assert risk <= delta and risk == pytest.approx(plan.risk)
    assert np.all(np.abs(np.diff(p, axis=0)) <= 1.0 + 1e-9)
    assert not segments_touch_walls(MAP, p[:-1], p[1:], 0.1).any()
    assert np.hypot(*(p[-1] - MAP.goal)) < 0.5
    assert plan.distance == pytest.approx(distance_to_goal(p, MAP.goal, 0.5))


def test_a_looser_bound_gives_a_path_no_longer_and_the_warm_start_is_improved(plans):
    assert plans[0.3].distance <= plans[0.1].distance + 1e-9
    warm_distance = distance_to_goal(WARM, MAP.goal, 0.5)
    assert plans[0.3].distance < warm_distance
    assert plans[0.1].risk == pytest.approx(0.1, abs=1e-3)  # the bound is active: the shortest path uses it all


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="delta"):
        plan_reference(MAP, 1.5, [WARM], **KW)
    with pytest.raises(ValueError, match="warm start"):
        plan_reference(MAP, 0.2, [], **KW)
    with pytest.raises(ValueError, match="same start"):
        plan_reference(MAP, 0.2, [WARM, WARM + 0.1], **KW)
