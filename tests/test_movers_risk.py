"""The immediate risk among movers (mjrisk.risk.movers): the closed form against the MuJoCo Monte Carlo reference,
the disc's chi-square form against direct quadrature, the limits, the union bound and the input errors."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import ndtr
from scipy.stats import binom, norm

from mjrisk.limits import MIN_SIGMA
from mjrisk.risk.movers import (
    NONCENTRAL_LIMIT,
    MonteCarloMoverRisk,
    MoverRisk,
    box_corner_bound,
    box_touch_probability,
    disc_touch_probability,
)
from mjrisk.sim.maze import Maze, get_maze

R, SIGMA = 0.1, 0.5
#: One-sided tail beyond 3 standard errors: a state is flagged when its hit count is that unlikely.
TAIL = norm.sf(3.0)  # 0.00135
#: The chance that a correct closed form fails a count-of-flags test.
FALSE_ALARM = 1e-6


def _open_area() -> Maze:
    return Maze.from_ascii("\n".join(["." * 20] * 20), name="Open", start=(1.0, 1.0), goal=(19.0, 19.0))


def _flag_limit(states: int) -> int:
    """The most states a correct estimator flags at the one-sided 3-se level, but with chance ``FALSE_ALARM``."""
    return int(binom.isf(FALSE_ALARM, states, TAIL))


def _above(k: np.ndarray, n: int, p: np.ndarray) -> np.ndarray:
    """Whether ``k`` hits in ``n`` lie more than 3 se above a hit probability ``p``, judged by the exact binomial tail
    (the normal approximation fails for small ``p``: one hit in 300 at p = 1e-4 is a 3 % event)."""
    return binom.sf(k - 1, n, p) < TAIL


def _below(k: np.ndarray, n: int, p: np.ndarray) -> np.ndarray:
    """Whether ``k`` hits in ``n`` lie more than 3 se below a hit probability ``p`` (exact binomial tail)."""
    return binom.cdf(k, n, p) < TAIL


def _touches(kind: str, size: np.ndarray, d: np.ndarray, radius: float) -> np.ndarray:
    """The geometry itself: whether a disc of ``radius`` at ``d`` ``(..., 2)`` from a mover's centre touches it."""
    if kind == "disc":
        return np.hypot(d[..., 0], d[..., 1]) <= size[0] + radius
    gap = np.maximum(np.abs(d) - size, 0.0)
    return np.hypot(gap[..., 0], gap[..., 1]) <= radius


def _mover_states(rng, maze, kind, size, n):
    """Vehicle positions in ``maze`` and one mover's means and stds about them: from overlapping to far."""
    p = np.array([maze.sample_free(rng, R) for _ in range(n)])
    extent = size[0] + R if kind == "disc" else float(np.hypot(*size)) + R
    dist = np.where(rng.random(n) < 0.5, rng.uniform(0.0, extent + 1.0, n), rng.uniform(extent, extent + 4.0, n))
    angle = rng.uniform(0.0, 2.0 * math.pi, n)
    means = p - dist[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    std = np.where(rng.random(n) < 0.1, 0.0, rng.uniform(0.0, 1.0, n))
    return p, means[:, None, :], std[:, None]


def test_closed_form_agrees_with_monte_carlo_on_10000_states():
    """20 movers (10 discs, 10 boxes), each on OneObstacle or an open area, 500 vehicle states each; the closed form
    of each mover's part against the MuJoCo estimate of 300 samples.

    Per state, the exact binomial tail of the hit count at the 3-se level; a correct closed form is flagged with
    chance at most 0.135 % each way (states are independent: one mover per estimator), so the counts must stay
    under the binomial upper limit. The box's square corners over-count by at most its stated bound, which the
    upper side allows. And over all states the mean of (MC - closed form) is at most 3 of its standard errors
    above 0 (the closed form is never below the truth) and at least the mean bound below it.
    """
    rng = np.random.default_rng(33)
    n, per_shape = 300, 500
    closed, hits, bound, boxes = [], [], [], []
    for i in range(20):
        kind = "disc" if i % 2 == 0 else "box"
        size = rng.uniform(0.05, 1.0, 2)
        maze = get_maze("OneObstacle") if i % 4 < 2 else _open_area()
        exact = MoverRisk(maze, [kind], [size], sigma=SIGMA, radius=R)
        mc = MonteCarloMoverRisk(maze, [kind], [size], sigma=SIGMA, radius=R, samples=n, rng=rng)
        p, means, std = _mover_states(rng, maze, kind, size, per_shape)
        closed.append(exact.parts(p, means, std)[2][:, 0])
        hits.append(np.round(mc.parts(p, means, std)[2][:, 0] * n).astype(int))
        bound.append(exact.error_bound(p, means, std)[1][:, 0])
        boxes.append(np.full(per_shape, kind == "box"))
    c, k, b, box = (np.concatenate(a) for a in (closed, hits, bound, boxes))
    states = len(c)
    assert states >= 10_000
    assert np.all(b[~box] == 0.0) and np.all(b[box] >= 0.0)
    low = _above(k, n, c)  # the closed form more than 3 se below MC
    high = _below(k, n, np.clip(c - b, 0.0, 1.0))  # more than 3 se above, beyond the corners' bound
    limit = _flag_limit(states)
    assert low.sum() <= limit, (low.sum(), limit, c[low], k[low] / n)
    assert high.sum() <= limit, (high.sum(), limit, c[high], b[high], k[high] / n)
    diff = k / n - c
    se = diff.std(ddof=1) / math.sqrt(states)
    assert diff.mean() <= 3.0 * se, (diff.mean(), se)
    assert diff.mean() >= -b.mean() - 3.0 * se, (diff.mean(), b.mean(), se)
    # Not only trivial states: a quarter in the normal regime, and some boxes over-counting visibly.
    assert (c * (1.0 - c) * n > 10.0).mean() >= 0.25
    assert (b > 1e-4).sum() >= 100


def test_monte_carlo_touches_are_the_geometry_itself():
    """At almost no noise every sample is the nominal state: MuJoCo's wall and mover tests against the exact
    geometry (rounded box corners, discs), with 32 movers, so that two share a collision bit."""
    rng = np.random.default_rng(7)
    maze = get_maze("OneObstacle")
    kinds = ["disc" if m % 3 else "box" for m in range(32)]
    sizes = rng.uniform(0.05, 0.8, (32, 2))
    mc = MonteCarloMoverRisk(maze, kinds, sizes, sigma=MIN_SIGMA, radius=R, samples=1, rng=rng)
    p = rng.uniform(0.0, 11.0, (400, 2))
    means = p[:, None, :] + rng.uniform(-1.5, 1.5, (400, 32, 2))
    # Mover 0's probe of some samples lands on mover 30's place (the same bit): far from mover 0, no touch.
    means[:20, 0] = p[:20] - (mc._places[30] - mc._places[0])
    total, walls, movers = mc.parts(p, means, 0.0)
    expected = np.stack([_touches(kinds[m], sizes[m], p - means[:, m], R) for m in range(32)], axis=1)
    near = np.stack([_touches(kinds[m], sizes[m], p - means[:, m], R + 1e-4)
                     != _touches(kinds[m], sizes[m], p - means[:, m], R - 1e-4) for m in range(32)], axis=1)
    assert np.array_equal(movers[~near].astype(bool), expected[~near])
    assert expected.mean() > 0.05 and (~near).mean() > 0.99
    edge = maze.disc_collides(p, R + 1e-4) != maze.disc_collides(p, R - 1e-4)
    assert np.array_equal(walls[~edge].astype(bool), maze.disc_collides(p, R)[~edge])
    assert np.array_equal(total.astype(bool), walls.astype(bool) | movers.astype(bool).any(axis=1))


def _polar_disc(offset, variance, reach, nodes=400):
    """P(|offset + N(0, variance I)| <= reach) by a 2-D quadrature in polar coordinates about the disc's centre:
    Gauss-Legendre in the radius, the trapezoid rule (spectral for periodic integrands) in the angle."""
    t, wt = np.polynomial.legendre.leggauss(nodes)
    t, wt = 0.5 * reach * (t + 1.0), 0.5 * reach * wt
    theta = np.linspace(0.0, 2.0 * math.pi, 2 * nodes, endpoint=False)
    x = t[:, None] * np.cos(theta)[None] - offset[0]
    y = t[:, None] * np.sin(theta)[None] - offset[1]
    density = np.exp(-0.5 * (x * x + y * y) / variance) / (2.0 * math.pi * variance)
    return float(np.sum(wt[:, None] * t[:, None] * density) * (2.0 * math.pi / len(theta)))


@pytest.mark.parametrize("offset, variance, reach", [
    ((0.0, 0.0), 0.25, 0.2), ((0.3, -0.4), 0.3, 0.6), ((2.0, 1.0), 0.5, 1.0), ((0.05, 0.0), 0.04, 0.3),
    ((1.5, 0.2), 0.89, 0.15), ((-0.7, 0.7), 1.25, 1.1),
])
def test_disc_form_matches_direct_quadrature(offset, variance, reach):
    got = disc_touch_probability(np.array(offset), variance, reach)
    assert got == pytest.approx(_polar_disc(np.array(offset), variance, reach), abs=1e-6)


@pytest.mark.parametrize("offset, variance, size", [
    ((0.0, 0.0), 0.25, (0.3, 0.2)), ((0.5, 0.45), 0.26, (0.4, 0.3)), ((-1.2, 0.8), 0.5, (0.2, 0.6)),
    ((0.45, 0.35), 0.01, (0.4, 0.3)),
])
def test_box_form_bounds_the_rounded_box_by_its_corner_bound(offset, variance, size):
    """The true touch probability of the rounded box (1-D quadrature of each column's exact height) lies within
    [closed - bound, closed]; near a corner the over-count is real."""
    o, s, (hx, hy) = np.array(offset), math.sqrt(variance), size

    def column(x):  # the Gaussian mass of the rounded box's column at x
        top = hy + (R if abs(x) <= hx else math.sqrt(max(R * R - (abs(x) - hx) ** 2, 0.0)))
        strip = ndtr((top - o[1]) / s) - ndtr((-top - o[1]) / s)
        return math.exp(-0.5 * (x - o[0]) ** 2 / variance) / math.sqrt(2.0 * math.pi * variance) * strip

    edges = [-hx - R, -hx, hx, hx + R]
    true = sum(quad(column, a, b, epsabs=1e-13, epsrel=1e-12, limit=200)[0] for a, b in zip(edges, edges[1:]))
    half = np.array(size) + R
    closed = box_touch_probability(o, variance, half)
    bound = box_corner_bound(o, variance, half, R)
    assert closed - bound - 1e-10 <= true <= closed + 1e-10
    if offset == (0.45, 0.35):
        assert closed - true > 1e-3  # the corner's excess is where the mass is


def test_zero_variance_is_the_indicator_and_tiny_variances_tend_to_it():
    rng = np.random.default_rng(3)
    offset = rng.uniform(-2.0, 2.0, (1000, 2))
    reach, half = 1.0, np.array([0.8, 0.5])
    inside = np.hypot(offset[:, 0], offset[:, 1]) <= reach
    in_box = np.all(np.abs(offset) <= half, axis=1)
    np.testing.assert_array_equal(disc_touch_probability(offset, 0.0, reach), inside.astype(float))
    np.testing.assert_array_equal(box_touch_probability(offset, 0.0, half), in_box.astype(float))
    for variance in (1e-12, 1e-30, 1e-300, 5e-324):
        np.testing.assert_allclose(disc_touch_probability(offset, variance, reach), inside, atol=1e-9)
        np.testing.assert_allclose(box_touch_probability(offset, variance, half), in_box, atol=1e-9)
    assert disc_touch_probability([1.0, 0.0], 0.0, 1.0) == 1.0  # touching counts
    assert box_corner_bound([0.79, 0.49], 0.0, half, R) == 1.0  # deep in a corner's excess: the over-count
    assert box_corner_bound([0.0, 0.0], 0.0, half, R) == 0.0


def _chord_disc(a: float, step: float) -> float:
    """P(|(a, 0) + N(0, I)| <= a + step) for a huge ``a``, as a 1-D integral over x = a + step - t of the exact
    chord's Gaussian mass, 1 - 2 Phi(-h) with half-height h = sqrt(t (2 (a + step) - t)). That mass rises from 0
    to 1 within t ~ 1 / a of the edge: integrated there in s = 2 a t; beyond t = 100 / a (h > 14) it is 1."""

    def layer(s):
        t = s / (2.0 * a)
        return norm.pdf(step - t) * (1.0 - 2.0 * norm.sf(math.sqrt(t * (2.0 * (a + step) - t)))) / (2.0 * a)

    return norm.cdf(step - 100.0 / a) + quad(layer, 0.0, 200.0, epsabs=1e-15, epsrel=1e-12, limit=200)[0]


def test_no_nan_at_extreme_arguments_and_continuous_at_the_switch():
    values = [0.0, 5e-324, 1e-300, 1e-12, 1e-6, 0.3, 1.0, 1e5, 1e8, 1e150, 1e300, 1.7e308]
    o, v, r = (a.ravel() for a in np.meshgrid(values, values, values, indexing="ij"))
    offset = np.stack([o, 0.5 * o], axis=1)
    with np.errstate(invalid="raise", divide="raise", over="raise"):  # no warning either (underflow is benign)
        for got in (disc_touch_probability(offset, v, r), box_touch_probability(offset, v, np.stack([r, r], 1) + 1.0),
                    box_corner_bound(offset, v, np.stack([r, r], 1) + 1.0, R)):
            assert np.all(np.isfinite(got)) and np.all((got >= 0.0) & (got <= 1.0))
    # Huge noncentralities (where scipy's chndtr returns NaN, from about 1e11) near the disc's edge.
    for a in (1e5, 1e6, 1e8, 1e10):
        for step in (-2.0, 0.0, 1.0):
            got = disc_touch_probability([a, 0.0], 1.0, a + step)
            assert got == pytest.approx(_chord_disc(a, step), abs=1e-9), (a, step)
    # Both sides of the switch to the normal limit agree (to 1e-8, on every scipy supported).
    a = math.sqrt(NONCENTRAL_LIMIT)
    for step in (-3.0, -1.0, 0.0, 0.5, 2.0):
        lo = disc_touch_probability([a * (1 - 1e-12), 0.0], 1.0, a * (1 - 1e-12) + step)
        hi = disc_touch_probability([a * (1 + 1e-12), 0.0], 1.0, a * (1 + 1e-12) + step)
        assert lo == pytest.approx(hi, abs=2e-8)


def _near_wall_and_mover(rng, maze, n):
    """Positions within 0.8 of OneObstacle's block and movers' means within about a reach of them."""
    out = []
    while len(out) < n:
        p = np.array(maze.sample_free(rng, R))
        if maze.clearance(p) < 0.8:
            out.append(p)
    p = np.array(out)
    means = p[:, None, :] + rng.uniform(-1.2, 1.2, (n, 3, 2))
    std = rng.uniform(0.0, 1.0, (n, 3))
    return p, means, std


def test_union_bounds_its_parts_and_the_joint_monte_carlo():
    rng = np.random.default_rng(5)
    maze = get_maze("OneObstacle")
    kinds, sizes = ["disc", "box", "box"], [[0.3, 0.0], [0.4, 0.2], [0.1, 0.6]]
    exact = MoverRisk(maze, kinds, sizes)
    mc = MonteCarloMoverRisk(maze, kinds, sizes, samples=400, rng=rng)
    p, means, std = _near_wall_and_mover(rng, maze, 1000)
    total, walls, movers = exact.parts(p, means, std)
    assert np.all(total >= walls) and np.all(total[:, None] >= movers) and np.all(total <= 1.0)
    np.testing.assert_array_equal(total, np.minimum(1.0, walls + movers.sum(axis=1)))
    np.testing.assert_array_equal(exact(p, means, std), total)
    estimate, se = mc(p, means, std)
    np.testing.assert_allclose(se, np.sqrt(estimate * (1 - estimate) / 400))
    k = np.round(estimate * 400).astype(int)
    under = _above(k, 400, total)  # the union bound more than 3 se below the joint estimate
    assert under.sum() <= _flag_limit(len(p)), (p[under], total[under], estimate[under])
    assert ((walls > 0.05) & (movers.max(axis=1) > 0.05)).mean() > 0.3  # near both, as meant
    assert np.all(total <= 1.0) and exact(p[:1], means[0], std[0]) == pytest.approx(total[:1])


def test_monte_carlo_counts_the_union_jointly():
    """Movers inside OneObstacle's wall block ([5, 6] x [4, 7]), fixed: every sample that touches one touches the
    wall, so the joint union is the walls' part exactly, sample by sample (separate draws per part, or a sum of
    the parts, would count more)."""
    maze = get_maze("OneObstacle")
    mc = MonteCarloMoverRisk(maze, ["disc", "box"], [[0.4, 0.0], [0.45, 1.45]], samples=2000,
                             rng=np.random.default_rng(1))
    p = np.array([[4.6, 5.5], [5.5, 3.6], [6.5, 6.8], [4.7, 4.2]])
    total, walls, movers = mc.parts(p, [[5.5, 4.5], [5.5, 5.5]], [0.0, 0.0])
    assert np.all(movers.max(axis=1) > 0.05) and np.all(walls + movers.sum(axis=1) > total + 0.05)
    np.testing.assert_array_equal(total, walls)


def test_batched_movers_match_one_state_at_a_time():
    rng = np.random.default_rng(11)
    exact = MoverRisk("FourRooms", ["box", "disc"], [[0.2, 0.5], [0.3, 0.0]], sigma=0.3, radius=0.15)
    p = rng.uniform(1.0, 10.0, (5, 2))
    means, std = p[:, None] + rng.uniform(-1, 1, (5, 2, 2)), rng.uniform(0, 1, (5, 2))
    total, walls, movers = exact.parts(p, means, std)
    for b in range(5):
        one = exact.parts(p[b], means[b], std[b])
        np.testing.assert_allclose([one[0][0], one[1][0], *one[2][0]], [total[b], walls[b], *movers[b]], rtol=1e-14)
    none = MoverRisk("FourRooms", [], np.zeros((0, 2)), sigma=0.3, radius=0.15)
    total0, walls0, movers0 = none.parts(p, np.zeros((0, 2)), np.zeros(0))
    np.testing.assert_array_equal(total0, walls0)
    assert movers0.shape == (5, 0)


def test_monte_carlo_in_small_draws_and_without_movers(monkeypatch):
    """Draws smaller than one position's samples add up to the same estimate; no movers: the walls alone."""
    import mjrisk.risk.movers as movers_module

    monkeypatch.setattr(movers_module, "NOISE_BUDGET", 100)  # 33 samples of 3 probes per draw
    kinds, sizes = ["disc", "box"], [[0.3, 0.0], [0.2, 0.4]]
    p, mu, std = np.array([[4.5, 5.0], [3.0, 3.0]]), np.array([[4.0, 4.6], [3.2, 3.5]]), np.array([0.2, 0.5])
    mc = MonteCarloMoverRisk("OneObstacle", kinds, sizes, samples=4000, rng=np.random.default_rng(2))
    exact = MoverRisk("OneObstacle", kinds, sizes)
    _, walls, movers = mc.parts(p, mu, std)
    _, walls_cf, movers_cf = exact.parts(p, mu, std)
    walls_bound, movers_bound = exact.error_bound(p, mu, std)
    assert np.all(np.abs(walls - walls_cf) <= 4.5 * mc.standard_error(walls_cf) + walls_bound + 1e-12)
    assert np.all(np.abs(movers - movers_cf) <= 4.5 * mc.standard_error(movers_cf) + movers_bound + 1e-12)
    alone = MonteCarloMoverRisk("OneObstacle", [], np.zeros((0, 2)), samples=4000, rng=np.random.default_rng(2))
    total, se = alone(p, np.zeros((0, 2)), np.zeros(0))
    assert np.all(np.abs(total - walls_cf) <= 4.5 * mc.standard_error(walls_cf) + walls_bound + 1e-12)
    np.testing.assert_array_equal(se, alone.standard_error(total))


@pytest.mark.parametrize("call, name", [
    (lambda e: e.parts([[1.0, 1.0]], [[2.0, 2.0]], [0.1]), "mover_means"),
    (lambda e: e.parts([[1.0, 1.0]], [[2.0, 2.0], [3.0, 3.0]], [0.1]), "mover_std"),
    (lambda e: e.parts([[1.0, 1.0]], [[2.0, 2.0], [3.0, 3.0]], [0.1, -0.1]), "mover_std"),
    (lambda e: e.parts([[1.0, 1.0]], [[2.0, np.nan], [3.0, 3.0]], [0.1, 0.1]), "mover_means"),
    (lambda e: e.parts([[1.0, np.inf]], [[2.0, 2.0], [3.0, 3.0]], [0.1, 0.1]), "positions"),
    (lambda e: e.parts([[1.0, 1.0], [2.0, 2.0]], np.zeros((3, 2, 2)), [0.1, 0.1]), "mover_means"),
    (lambda e: e.parts([[1.0, 1.0], [2.0, 2.0]], np.zeros((2, 2)), np.zeros((3, 2))), "mover_std"),
    (lambda e: e.parts([1.0, 1.0, 1.0], np.zeros((2, 2)), 0.0), "positions"),
    (lambda e: MoverRisk("OneObstacle", ["disc", "cone"], [[1, 0], [1, 1]]), "kinds"),
    (lambda e: MoverRisk("OneObstacle", "disc", [[1, 0]]), "kinds"),
    (lambda e: MoverRisk("OneObstacle", ["disc"], [[0.0, 1.0]]), "sizes"),
    (lambda e: MoverRisk("OneObstacle", ["box"], [[1.0, -1.0]]), "sizes"),
    (lambda e: MoverRisk("OneObstacle", ["box"], [1.0, 1.0]), "sizes"),
    (lambda e: MoverRisk("OneObstacle", ["box"], [[1.0, 1.0]], sigma=-1.0), "sigma"),
    (lambda e: MoverRisk("OneObstacle", ["box"], [[1.0, 1.0]], radius=0.7), "radius"),
    (lambda e: MonteCarloMoverRisk("OneObstacle", ["box"], [[1.0, 1.0]], samples=0), "samples"),
    (lambda e: MonteCarloMoverRisk("OneObstacle", ["box"], [[1.0, 1.0]], radius=0.0), "radius"),
    (lambda e: MonteCarloMoverRisk("OneObstacle", ["box"], [[1.0, 1.0]], rng=3), "rng"),
    (lambda e: disc_touch_probability([1.0, 2.0, 3.0], 1.0, 1.0), "offset"),
    (lambda e: disc_touch_probability([1.0, 2.0], -1.0, 1.0), "variance"),
    (lambda e: disc_touch_probability([1.0, 2.0], 1.0, np.nan), "reach"),
    (lambda e: disc_touch_probability(np.zeros((3, 2)), np.ones(4), 1.0), "offset"),
    (lambda e: box_touch_probability([1.0, 2.0], 1.0, [0.0, 1.0]), "half"),
    (lambda e: box_corner_bound([1.0, 2.0], 1.0, [0.05, 1.0], 0.1), "half"),
])
def test_bad_input_errors_name_the_argument(call, name):
    exact = MoverRisk("OneObstacle", ["disc", "box"], [[0.3, 0.0], [0.2, 0.4]])
    with pytest.raises(ValueError, match=name) as err:
        call(exact)
    assert "\n" not in str(err.value)


def test_the_scalar_special_functions_are_the_ufuncs_bitwise():
    """An env's step calls scipy's special functions on Python floats through ``cython_special`` (the ufuncs' own C
    functions, at a fraction of a ufunc call): the same values bitwise as the ufuncs, edges included."""
    from scipy.special import chndtr

    from mjrisk.risk.movers import _chndtr_one, _ndtr_one

    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(0, 10, 50_000) ** 2, [0.0, 1e-310, 1e-300, 1e3]])
    nc = np.concatenate([rng.uniform(0, 3000, 50_000) * rng.uniform(0, 1, 50_000) ** 3,
                         [0.0, 3.0, 2.0, NONCENTRAL_LIMIT]])
    got = np.array([_chndtr_one(a, 2.0, b) for a, b in zip(x.tolist(), nc.tolist())])
    assert got.view(np.int64).tolist() == chndtr(x, 2.0, nc).view(np.int64).tolist()
    z = np.concatenate([rng.standard_normal(50_000) * 12.0, [0.0, -40.0, 40.0, -1e-300]])
    assert np.array([_ndtr_one(v) for v in z.tolist()]).view(np.int64).tolist() == ndtr(z).view(np.int64).tolist()


def test_one_state_forms_are_the_batched_forms():
    """``disc_touch_one`` and ``box_touch_one`` (an env's per-step closed forms) against the batched forms they
    mirror, on states near and far, the normal limit of the disc's form included."""
    from mjrisk.risk.movers import box_touch_one, disc_touch_one

    rng = np.random.default_rng(4)
    offset = rng.normal(0.0, 2.0, (3000, 2)) * rng.uniform(0, 1, (3000, 1)) ** 2
    offset[:5] = [[0.0, 0.0], [3e3, 0.0], [0.0, 1e4], [1e-9, 0.0], [0.3, 0.4]]
    variance = rng.uniform(0.001, 0.5, 3000)
    reach, half = rng.uniform(0.05, 1.0, 3000), rng.uniform(0.05, 1.0, (3000, 2))
    disc = disc_touch_probability(offset, variance, reach)
    box = box_touch_probability(offset, variance, half)
    for k in range(3000):
        dx, dy = offset[k].tolist()
        assert disc_touch_one(float(np.hypot(dx, dy)), float(variance[k]), float(reach[k])) == pytest.approx(
            float(disc[k]), rel=1e-12, abs=1e-300)
        assert box_touch_one(dx, dy, float(variance[k]), *half[k].tolist()) == float(box[k])
