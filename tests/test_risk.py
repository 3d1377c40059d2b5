import math

import numpy as np
import pytest
from scipy.stats import binom, norm

from mjrisk.risk.state import ExactRisk, MonteCarloRisk, execution_risk, immediate_risk, make_estimator
from mjrisk.sim.maze import Maze, get_maze

from .conftest import MAZE_NAMES

N_STATES = 200


def _states(maze, rng, n):
    """Random free states, half of them within two sigma of a wall (where the risk is neither 0 nor 1)."""
    out = []
    while len(out) < n:
        p = maze.sample_free(rng, 0.1)
        if len(out) % 2 == 0 or maze.clearance(np.array(p)) < 1.0:
            out.append(p)
    return np.array(out)


def _binomial_p_value(k: np.ndarray, n: int, p: np.ndarray) -> np.ndarray:
    """Two-sided exact binomial p-value of observing ``k`` hits in ``n`` samples with hit probability ``p``."""
    lower, upper = binom.cdf(k, n, p), binom.sf(k - 1, n, p)
    return np.minimum(1.0, 2.0 * np.minimum(lower, upper))


THREE_SIGMA = 2 * norm.sf(3.0)  # 0.0027: the two-sided tail beyond 3 standard errors


@pytest.mark.parametrize("name", MAZE_NAMES)
def test_exact_and_monte_carlo_agree_within_3_standard_errors(name):
    """Agreement at the 3-standard-error level, judged by the exact binomial distribution of the hit count.

    For risks near 0 (most free states) the normal approximation ``|m - e| <= 3 sqrt(e (1 - e) / n)`` breaks
    down: one hit in 500 samples at a true risk of 7e-5 is a 3.5 % event, not a 5-sigma one. The binomial
    p-value is the same criterion without that approximation. The exact value is the truth up to its documented
    corner bound, so the most favourable p in ``[e - bound, e]`` is used.
    """
    rng = np.random.default_rng(2021)
    maze = get_maze(name)
    n = 500
    exact, mc = ExactRisk(maze), MonteCarloRisk(maze, samples=n)
    states = _states(maze, rng, N_STATES)
    e, m = exact(states), mc(states, rng)
    k = np.round(m * n).astype(int)
    lo = np.clip(e - exact.error_bound(states), 0.0, 1.0)
    p_value = np.maximum(_binomial_p_value(k, n, e), _binomial_p_value(k, n, lo))
    outside = p_value < THREE_SIGMA
    # A perfect estimator falls outside 3 SE on 0.27 % of states; demand all but at most 1 %, and none past 4.5.
    assert outside.sum() <= N_STATES // 100, (states[outside], e[outside], m[outside])
    assert np.all(p_value >= 2 * norm.sf(4.5))
    in_normal_regime = e * (1 - e) * n > 10
    se = mc.standard_error(e)
    assert np.all(np.abs(m - e)[in_normal_regime] <= 4.5 * se[in_normal_regime])
    assert in_normal_regime.sum() >= N_STATES // 4  # the comparison was not only on trivial states


def test_exact_risk_of_a_point_in_an_empty_map_is_the_product_of_cdfs():
    maze = Maze.from_ascii("....\n....\n....", start=(1.0, 1.0), goal=(2.0, 2.0))
    est = ExactRisk(maze, radius=0.0, sigma=0.5)
    p = np.array([[1.0, 1.0], [0.3, 3.9], [1.5, 2.0]])
    free = (norm.cdf((3 - p[:, 0]) / 0.5) - norm.cdf(-p[:, 0] / 0.5)) * (
        norm.cdf((4 - p[:, 1]) / 0.5) - norm.cdf(-p[:, 1] / 0.5))
    assert est(p) == pytest.approx(1 - free, abs=1e-12)


def test_exact_risk_of_a_point_matches_brute_force_integration():
    maze = get_maze("FourRooms")
    est = ExactRisk(maze, radius=0.0, sigma=0.5)
    # Integrate the Gaussian over the wall cells and the outside on a fine grid.
    h = 0.01
    xs = np.arange(-4.0, 15.0, h) + h / 2
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    blocked = (gx < 0) | (gx > 11) | (gy < 0) | (gy > 11)
    inside = ~blocked
    i, j = np.floor(gx[inside]).astype(int), np.floor(gy[inside]).astype(int)
    blocked[inside] = maze.walls[i, j]
    for p in [(4.3, 4.2), (2.2, 5.5), (6.4, 6.6)]:
        dens = np.exp(-((gx - p[0]) ** 2 + (gy - p[1]) ** 2) / (2 * 0.25)) / (2 * math.pi * 0.25)
        assert est([p])[0] == pytest.approx(float((dens * blocked).sum() * h * h), abs=2e-3)


def test_disc_bound_holds_against_a_large_monte_carlo():
    maze = get_maze("OneObstacle")
    exact, mc = ExactRisk(maze), MonteCarloRisk(maze, samples=100_000)
    corners = np.array([[4.85, 3.85], [6.1, 7.1], [4.6, 7.3]])  # beside the obstacle's corners
    e, m = exact(corners), mc(corners, np.random.default_rng(0))
    se = mc.standard_error(e)
    assert np.all(e - m >= -4 * se)  # never below the truth
    assert np.all(e - m <= exact.error_bound(corners) + 4 * se)


@pytest.mark.parametrize("name", MAZE_NAMES)
def test_mujoco_probes_agree_with_exact_disc_geometry(name, rng):
    """The Monte Carlo collision test (MuJoCo contacts) against a slow obvious reference."""
    maze = get_maze(name)
    mc = MonteCarloRisk(maze, samples=500)
    h, w = maze.shape
    centres = rng.uniform(-0.5, [h + 0.5, w + 0.5], size=(3000, 2))
    reference = maze.disc_collides(centres, 0.1)
    near_boundary = np.abs(maze.clearance(centres) - 0.1) < 1e-9
    got = mc.collided(centres)
    assert np.array_equal(got[~near_boundary], reference[~near_boundary])


def test_monte_carlo_is_reproducible_and_batched(rng):
    maze = get_maze("TwoRooms")
    mc = MonteCarloRisk(maze, samples=300)
    states = _states(maze, rng, 20)
    a = mc(states, np.random.default_rng(7))
    b = mc(states, np.random.default_rng(7))
    assert np.array_equal(a, b)
    one_by_one = [mc(s, np.random.default_rng(7))[0] for s in states[:1]]
    assert one_by_one[0] == a[0]
    assert np.all((a >= 0) & (a <= 1)) and np.allclose(a * 300, np.round(a * 300))


@pytest.mark.parametrize("name", MAZE_NAMES)  # small maps take the plain-float path, large ones numpy
def test_exact_single_point_path_equals_the_batch(name, rng):
    est = ExactRisk(get_maze(name))
    pts = rng.uniform(-1, 24, size=(300, 2))
    assert np.array([est.at(*p) for p in pts]) == pytest.approx(est(pts), abs=1e-14)


def test_immediate_risk_scores_any_path_with_one_scorer():
    path = np.array([[2.0, 5.0], [3.0, 4.0], [4.0, 3.5], [4.85, 3.85]])
    r = immediate_risk("OneObstacle", path)
    assert r.shape == (4,) and r[0] < 1e-3 < r[-1]
    assert immediate_risk("OneObstacle", path[0]) == pytest.approx(r[:1])
    mc = immediate_risk("OneObstacle", path, method="mc", rng=np.random.default_rng(0))
    assert mc.shape == (4,)
    assert make_estimator("OneObstacle") is make_estimator("OneObstacle")  # cached


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.array([[np.nan, 1.0]]), np.array([1.0, 2.0, 3.0])])
def test_bad_positions_are_refused(bad):
    with pytest.raises(ValueError, match="positions"):
        immediate_risk("OneObstacle", bad)


def test_bad_estimator_arguments_are_refused():
    with pytest.raises(ValueError, match="risk_method"):
        make_estimator("OneObstacle", method="magic")
    with pytest.raises(ValueError, match="sigma"):
        make_estimator("OneObstacle", sigma=0.0)
    with pytest.raises(ValueError, match="risk_samples"):
        MonteCarloRisk(get_maze("OneObstacle"), samples=0)


def test_execution_risk_is_one_minus_the_product():
    assert execution_risk([0.1, 0.2, 0.0]) == pytest.approx(1 - 0.9 * 0.8)
    assert execution_risk([]) == 0.0
    assert execution_risk([1.0, 0.0]) == 1.0
    assert execution_risk([0.1, 0.2]) < 0.1 + 0.2  # the sum is only an upper bound
