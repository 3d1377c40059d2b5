import numpy as np
import pytest

from mjrisk import cli
from mjrisk.experiments.evaluation import score_path
from mjrisk.plan.closed_loop import closed_loop_risk
from mjrisk.plan.ira import plan_ira
from mjrisk.risk.state import ExactRisk
from mjrisk.risk.swept import segments_touch_walls
from mjrisk.sim.maze import Maze, get_maze

EMPTY = Maze.from_ascii("\n".join(["." * 11] * 11), name="Empty", start=(2.0, 5.0), goal=(9.0, 5.0))


def test_without_obstacles_ira_returns_the_straight_line():
    result = plan_ira(EMPTY, 0.1)
    assert result.success
    wp = result.waypoints
    assert np.allclose(wp[:, 1], 5.0, atol=1e-6)
    assert np.all(np.diff(wp[:, 0]) >= -1e-9)  # monotone along the line
    assert np.hypot(*(wp[-1] - [9.0, 5.0])) < 1.2
    assert result.cost == pytest.approx(wp[-1, 0] - 2.0, abs=1e-6)


@pytest.mark.parametrize("delta", [0.1, 0.2, 0.3])
def test_ira_plans_respect_the_bound(delta):
    maze = get_maze("OneObstacle")
    result = plan_ira(maze, delta)
    assert result.success and result.iterations >= 1
    assert result.allocation.sum() <= delta + 1e-9  # Boole's bound
    wp = result.waypoints
    risk = score_path(maze, wp, goal=maze.goal, goal_radius=1.2)
    assert risk["success"] == 1.0 and risk["risk"] <= delta
    dense = np.concatenate([wp[i] + np.linspace(0, 1, 100)[:, None] * (wp[i + 1] - wp[i]) for i in range(len(wp) - 1)])
    assert not maze.disc_collides(dense, 0.1).any()  # no segment cuts a wall
    assert np.abs(np.diff(wp, axis=0)).max() <= 1.0 + 1e-6  # the point mass's step bound


def test_lower_bounds_give_longer_paths():
    maze = get_maze("OneObstacle")
    costs = [plan_ira(maze, d).cost for d in (0.05, 0.3)]
    assert costs[0] > costs[1]


@pytest.mark.parametrize("kwargs", [{"n_waypoints": 2}, {"delta": 1e-12}])
def test_infeasible_inputs_report_infeasible(kwargs):
    delta = kwargs.pop("delta", 0.2)
    result = plan_ira("OneObstacle", delta, **kwargs)
    assert result.status.startswith("infeasible: ") and result.waypoints is None and not result.success


def test_bad_arguments():
    with pytest.raises(ValueError, match="delta"):
        plan_ira("OneObstacle", 1.5)
    with pytest.raises(ValueError, match="alpha"):
        plan_ira("OneObstacle", 0.2, alpha=1.0)


def test_exact_risk_of_a_hand_made_path_equals_a_hand_computation():
    from scipy.stats import norm

    path = np.array([[2.0, 5.0], [3.0, 5.0], [4.0, 4.0], [5.0, 3.0], [8.5, 4.5]])
    got = score_path(EMPTY, path, goal=(9.0, 5.0), goal_radius=1.2, sigma=0.5, radius=0.1)

    def r(x, y):  # the disc stays inside [0.1, 10.9]^2 in an empty map
        inside = lambda c: norm.cdf((10.9 - c) / 0.5) - norm.cdf((0.1 - c) / 0.5)  # noqa: E731
        return 1.0 - inside(x) * inside(y)

    expected = 1.0 - np.prod([1.0 - r(x, y) for x, y in path[1:]])  # the start is given, not counted
    assert got["risk"] == pytest.approx(expected, abs=1e-12)
    # The distance ends where the last segment, (5, 3) + t (3.5, 1.5), crosses the goal circle |p - (9, 5)| = 1.2:
    # 14.5 t^2 - 34 t + 18.56 = 0 (by hand), the smaller root.
    t = (34.0 - np.sqrt(34.0**2 - 4 * 14.5 * 18.56)) / (2 * 14.5)
    assert got["distance"] == pytest.approx(1.0 + 2 * np.sqrt(2) + t * np.hypot(3.5, 1.5))
    assert got["success"] == 1.0 and got["steps"] == 4


def test_closed_loop_of_an_open_loop_path_agrees_with_the_paper_way():
    maze = get_maze("OneObstacle")
    ira = plan_ira(maze, 0.3).waypoints
    # Every step cut in three and a smaller noise, so the tracker's correction (at most the action box) seldom
    # saturates: each state is then its waypoint plus one step's noise, independent of the others, whichever
    # of several equally short paths the MILP solver returned.
    wp = np.concatenate([a + np.arange(3)[:, None] / 3 * (b - a) for a, b in zip(ira[:-1], ira[1:])] + [ira[-1:]])
    sigma = 0.35

    def tracker(idx, pos, theta, speed, step):
        return wp[min(step + 1, len(wp) - 1)] - pos

    n = 4000
    kw = {"start": wp[0], "goal": (99.0, 99.0), "goal_radius": 0.0, "sigma": sigma, "rollouts": n,
          "max_steps": len(wp) - 1}
    out = closed_loop_risk(maze, tracker, swept=False, rng=np.random.default_rng(0), **kw)
    exact = ExactRisk(maze, sigma=sigma)
    paper_way = 1.0 - np.prod(1.0 - (exact(wp[1:]) - exact.error_bound(wp[1:]) / 2))
    assert 0.02 < paper_way < 0.5  # a test with something to measure
    assert out["risk_closed_loop"] == pytest.approx(paper_way, abs=3 * out["risk_closed_loop_se"] + 0.005)
    swept = closed_loop_risk(maze, tracker, rng=np.random.default_rng(0), **kw)
    assert swept["risk_closed_loop"] >= out["risk_closed_loop"]  # touches between states count too


def test_swept_disc_test_against_dense_sampling(rng):
    maze = get_maze("FourRooms")
    p = rng.uniform(0, 11, (5000, 2))
    q = p + rng.normal(0, 1.0, (5000, 2))
    ref = np.zeros(len(p), bool)
    for s in np.linspace(0, 1, 1001):
        ref |= maze.disc_collides(p + s * (q - p), 0.1)
    got = segments_touch_walls(maze, p, q, 0.1)
    assert (got != ref).sum() <= 2  # a sampled reference can miss grazing touches by a hair


def test_cli_ira_and_eval(tmp_path, capsys):
    assert cli.main(["ira", "--deltas", "0.2", "--repeats", "1", "--rollouts", "100",
                     "--json", str(tmp_path / "ira.json")]) == 0
    assert "optimal" in capsys.readouterr().out and (tmp_path / "ira.json").exists()
    assert cli.main(["ira", "--env", "mjrisk/TwoRooms-Dubins-v0", "--delta", "0.2"]) == 2
    assert "point mass only" in capsys.readouterr().err


def test_random_start_summary_by_hand():
    from mjrisk.experiments.evaluation import random_start_summary

    scored = [(None, {"success": 1.0, "risk": 0.1, "distance": 4.0, "certified": 1.0}),
              (None, {"success": 1.0, "risk": 0.3, "distance": 6.0, "certified": 0.0}),
              (None, {"success": 0.0, "risk": 0.2, "distance": 2.0, "certified": 0.0})]
    s = random_start_summary(scored, 0.2)
    assert s == pytest.approx({"delta": 0.2, "starts": 3, "success": 2 / 3, "risk_exact_mean": 0.2,
                               "risk_exact_max": 0.3, "within_bound": 2 / 3, "certified": 1 / 3,
                               "distance_mean": 5.0})


def test_bound_summary_by_hand():
    from mjrisk.experiments.evaluation import bound_summary

    s = bound_summary([[0.05, 0.3], [0.15, 0.1]], [0.1, 0.2])  # mean 0.10, 0.20: on the bound, not over it
    assert s["violations"] == 0 and s["violations_per_seed"] == [1, 1]
    assert s["mean_risk_over_delta"] == pytest.approx(1.0)
    assert bound_summary([0.2, 0.1], [0.1, 0.2])["violations_per_seed"] == [1]
