"""Immediate risk among moving obstacles: the probability that the vehicle, at a noisy position, touches a wall
or a mover at one time (issue 33).

The vehicle is a disc of radius ``r`` at ``p + e``, ``e ~ N(0, sigma^2 I)``, as in [`mjrisk.risk.state`][]. At
that time mover ``m`` (a disc of radius ``R_m`` or an axis-aligned box of half sizes ``(hx, hy)``) lies at
``mu_m + f_m``, ``f_m ~ N(0, s_m^2 I)``, independent of ``e`` and of the other movers. Movers are described by
plain arrays: ``kinds`` ``(M,)`` of ``"disc"`` / ``"box"`` and ``sizes`` ``(M, 2)`` (a disc's radius in column 0,
column 1 unused; a box's half sizes).

- [`MoverRisk`][], the closed form. Only the relative position ``d = (p + e) - (mu_m + f_m) ~
  N(p - mu_m, (sigma^2 + s_m^2) I)`` matters for a mover, so its part is the mass of one Gaussian over the set
  where the vehicle's centre touches it: a disc of radius ``r + R_m`` ([`disc_touch_probability`][], the CDF of
  a noncentral chi-square with 2 degrees of freedom: exact) or the box grown by ``r`` with square corners
  ([`box_touch_probability`][], a product of two normal CDF differences: never below the true part, above it by
  at most [`box_corner_bound`][], as `mjrisk.risk.ExactRisk.error_bound` for walls). The walls' part is
  [`mjrisk.risk.ExactRisk`][]. Every part shares the vehicle's noise, so the parts are not independent
  events; the total is the union bound ``min(1, walls + sum_m movers_m)``, never below the true probability of
  the union (each part is never below its own).
- [`MonteCarloMoverRisk`][], the reference, by MuJoCo collision queries as
  [`mjrisk.risk.MonteCarloRisk`][]: each sample draws the vehicle and every mover anew and counts whether the
  vehicle touches a wall or any mover, the union counted jointly (its design is in the class docstring).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from scipy.special import chndtr, cython_special, ndtr

from mjrisk._io import shown
from mjrisk.risk.state import (
    DEFAULT_SAMPLES,
    DEFAULT_SIGMA,
    PROBE_BLOCK,
    ExactRisk,
    _as_positions,
    check_radius,
    check_samples,
    check_sigma,
)
from mjrisk.sim.maze import Maze, as_maze
from mjrisk.sim.scene import DEFAULT_RADIUS, WALL_HEIGHT, add_walls

MOVER_KINDS = ("disc", "box")
#: Noncentrality from which [`disc_touch_probability`][] uses the normal limit of the Rice distribution
#: instead of ``scipy.special.chndtr``. Both agree there to about 1e-8 (the limit's error falls as the
#: noncentrality's inverse: 6e-9 at 1e7 against chndtr of scipy 1.17); above it the oldest scipy supported (1.11)
#: drifts (8e-7 at 1e9) and returns more than 1 at 1e10, and scipy 1.17 returns NaN from about 1e11.
NONCENTRAL_LIMIT = 1e7
#: Collision bits of the Monte Carlo model: walls carry bit 0, mover ``j`` bit ``1 + j % MOVER_BITS``.
WALL_BIT = 1
MOVER_BITS = 30
#: The most probe geoms of one Monte Carlo model: `mjrisk.risk.state.PROBE_BLOCK` samples per collision
#: call, fewer where the movers are many (each sample takes ``1 + M`` probes and their contacts' memory).
PROBE_BUDGET = 4096
#: The most probes (one per sample and wall or mover) one draw of [`MonteCarloMoverRisk.parts`][] holds: 8 MB of
#: positions at a time, whatever the samples and movers.
NOISE_BUDGET = 1 << 18


# ---------------------------------------------------------------------- closed forms
def _float_array(value, name: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {type(value).__name__}") from None
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return a


def _check_pair(value, name: str) -> np.ndarray:
    a = _float_array(value, name)
    if a.ndim == 0 or a.shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2), got {a.shape}")
    return a


def _check_nonnegative(value, name: str) -> np.ndarray:
    a = _float_array(value, name)
    if (a < 0.0).any():
        raise ValueError(f"{name} must be >= 0, got a minimum of {a.min():g}")
    return a


def _broadcast(name: str, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    try:
        return np.broadcast_arrays(*arrays)
    except ValueError:
        shapes = ", ".join(str(a.shape) for a in arrays)
        raise ValueError(f"{name} do not broadcast together: shapes {shapes}") from None


def _disc(offset: np.ndarray, variance: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """[`disc_touch_probability`][] without the checks."""
    with np.errstate(over="ignore"):  # past the floats: inf, which touches nothing
        dist = np.hypot(offset[..., 0], offset[..., 1])
    dist, variance, reach = np.broadcast_arrays(dist, variance, reach)
    out = np.asarray(dist <= reach, dtype=np.float64)  # the limit at variance 0, exact there
    noisy = np.asarray(variance > 0.0)
    if noisy.any():
        d, r, s = dist[noisy], reach[noisy], np.sqrt(variance[noisy])
        with np.errstate(over="ignore"):  # ratios past the floats are inf: the chi-square CDF's limits (0 or 1)
            a = d / s
            nc, x = a * a, (r / s) ** 2
        p = np.empty(len(d))
        small = nc < NONCENTRAL_LIMIT
        with np.errstate(invalid="ignore"):
            p[small] = chndtr(x[small], 2.0, nc[small])
        # scipy 1.15's chndtr gives NaN at a subnormal x (a reach that is nothing beside the noise): there the CDF
        # is x / 2 exp(-nc / 2) at most, 0 in the floats.
        p[small] = np.where(np.isnan(p[small]) & (x[small] < 1e-300), 0.0, p[small])
        # |d| is Rice distributed; for a large noncentrality a it is normal with mean a + 1 / (2a) and unit
        # variance, to O(1 / a^2), in units of s: P(|d| <= r) = Phi((r - |d|) / s - s / (2 |d|)).
        big = ~small
        with np.errstate(over="ignore"):
            p[big] = ndtr((r[big] - d[big]) / s[big] - s[big] / (2.0 * d[big]))
        out[noisy] = p
    return np.clip(out, 0.0, 1.0)


# scipy's special functions of Python floats, as Python floats: ``scipy.special.cython_special``'s, the C functions of
# the ufuncs' loops (so the same values bitwise; a test holds them equal) called directly, at a fraction of a ufunc
# call's cost on one value (an env's step calls them for every mover near the vehicle).
_chndtr_one = cython_special.chndtr
_ndtr_one = cython_special.ndtr


def disc_touch_one(dist: float, variance: float, reach: float) -> float:
    """[`disc_touch_probability`][] of one state on Python floats (an env's step), ``dist`` the distance between
    the means: the same arithmetic as the batched form, without its checks (a test holds the two equal)."""
    if variance <= 0.0:
        return float(dist <= reach)
    s = math.sqrt(variance)
    a = dist / s
    nc = a * a
    if nc < NONCENTRAL_LIMIT:
        x = (reach / s) ** 2
        p = 0.0 if x < 1e-300 else _chndtr_one(x, 2.0, nc)  # as the batched form (scipy 1.15: NaN there)
    else:
        p = _ndtr_one((reach - dist) / s - s / (2.0 * dist))
    return min(max(p, 0.0), 1.0)


def box_touch_one(dx: float, dy: float, variance: float, half_x: float, half_y: float) -> float:
    """[`box_touch_probability`][] of one state on Python floats (``half`` grown by the vehicle's radius)."""
    if variance <= 0.0:
        return float(abs(dx) <= half_x and abs(dy) <= half_y)
    s = math.sqrt(variance)
    ox, oy = abs(dx), abs(dy)
    px = _ndtr_one((half_x - ox) / s) - _ndtr_one((-half_x - ox) / s)
    py = _ndtr_one((half_y - oy) / s) - _ndtr_one((-half_y - oy) / s)
    return min(max(px * py, 0.0), 1.0)


def _box(offset: np.ndarray, variance: np.ndarray, half: np.ndarray) -> np.ndarray:
    """[`box_touch_probability`][] without the checks."""
    o = np.abs(offset)  # the mass of a symmetric interval is the same at -o: the tail form keeps it accurate
    s = np.sqrt(variance)[..., None]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        axis = ndtr((half - o) / s) - ndtr((-half - o) / s)
    axis = np.where(s == 0.0, (o <= half).astype(np.float64), axis)  # the limit at variance 0, exact there
    return np.clip(axis[..., 0] * axis[..., 1], 0.0, 1.0)


def _corners(offset: np.ndarray, variance: np.ndarray, half: np.ndarray, radius: float) -> np.ndarray:
    """[`box_corner_bound`][] without the checks."""
    o, v = np.abs(offset), np.asarray(variance, dtype=np.float64)
    shape = np.broadcast_shapes(o.shape[:-1], v.shape, half.shape[:-1])
    if radius == 0.0:
        return np.zeros(shape)
    inner = half - radius  # (..., 2): the centre of the rounding at the corner (+, +)
    out = np.zeros(shape)
    for sign in ([1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]):  # the four corners
        q = o * np.array(sign)  # the offset seen from the corner (+, +) of the mirrored box
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # far or sharp: 0 or inf, never NaN
            gap = np.maximum(np.maximum(inner - q, q - half), 0.0)  # to the square [inner, half]
            d2 = np.sum(gap * gap, axis=-1)
            density = np.exp(-0.5 * d2 / v) / (2.0 * math.pi * v)
            bound = radius * radius * (1.0 - math.pi / 4.0) * density
            # At variance 0 the over-count is the indicator of the corner's excess: in the square, beyond the disc.
            excess = (np.sum((q - inner) ** 2, axis=-1) > radius * radius) & (d2 == 0.0)
        out += np.where(v == 0.0, excess.astype(np.float64), bound)
    return np.minimum(out, 1.0)  # an over-count of a probability


def disc_touch_probability(offset: np.ndarray, variance: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """``P(|offset + N(0, variance I)| <= reach)``: a disc vehicle touching a disc mover, with ``offset`` ``(..., 2)``
    the vehicle's mean position less the mover's, ``variance`` ``(...)`` the sum of both variances and ``reach``
    ``(...)`` the sum of both radii (the three broadcast together). Returns ``(...)``.

    The noncentral chi-square CDF with 2 degrees of freedom and noncentrality ``|offset|^2 / variance`` at
    ``reach^2 / variance``: exact to about 1e-8 where the noncentrality passes `NONCENTRAL_LIMIT` (the switch to
    the normal limit), closer elsewhere; the indicator of ``|offset| <= reach`` at variance 0; never NaN.
    """
    offset = _check_pair(offset, "offset")
    variance = _check_nonnegative(variance, "variance")
    reach = _check_nonnegative(reach, "reach")
    _broadcast("offset[..., 0], variance and reach", offset[..., 0], variance, reach)
    return _disc(offset, variance, reach)


def box_touch_probability(offset: np.ndarray, variance: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``P(offset + N(0, variance I) in [-half_x, half_x] x [-half_y, half_y])``, with ``offset`` ``(..., 2)`` the
    vehicle's mean position less the box mover's, ``variance`` ``(...)`` the sum of both variances and ``half``
    ``(..., 2)`` the box's half sizes grown by the vehicle's radius. Returns ``(...)``.

    A product of two normal CDF differences (in the tail form, accurate far from the box), the indicator at
    variance 0. For a disc vehicle the grown box really has rounded corners: this is an upper bound on touching,
    above it by at most [`box_corner_bound`][].
    """
    offset = _check_pair(offset, "offset")
    variance = _check_nonnegative(variance, "variance")
    half = _check_pair(half, "half")
    if (half <= 0.0).any():
        raise ValueError(f"half (the grown box's half sizes) must be > 0, got a minimum of {half.min():g}")
    _broadcast("offset, variance[..., None] and half", offset, variance[..., None], half)
    return _box(offset, variance, half)


def box_corner_bound(offset: np.ndarray, variance: np.ndarray, half: np.ndarray, radius: float) -> np.ndarray:
    """How much [`box_touch_probability`][] (same arguments) may exceed the true probability that a disc of
    ``radius`` touches the box (whose half sizes are ``half - radius``): ``(...)``.

    At each of the grown box's four corners the square corner over-counts the area ``radius^2 (1 - pi/4)``
    inside the ``radius x radius`` square there; each adds that area times the largest Gaussian density over its
    square (at most ``0.0014`` per corner for ``radius = 0.1`` and a variance of ``0.25``). At variance 0 it is
    the over-count itself: 1 where the offset lies in a corner's excess, else 0.
    """
    offset = _check_pair(offset, "offset")
    variance = _check_nonnegative(variance, "variance")
    half = _check_pair(half, "half")
    radius = check_radius(radius)
    if (half <= radius).any():
        raise ValueError(f"half (the grown box's half sizes) must exceed radius {radius:g}, got a minimum of "
                         f"{half.min():g}")
    _broadcast("offset, variance[..., None] and half", offset, variance[..., None], half)
    return _corners(offset, variance, half, radius)


def check_movers(kinds, sizes) -> tuple[np.ndarray, np.ndarray]:
    """Movers' ``kinds`` ``(M,)`` (``"disc"`` or ``"box"``) and ``sizes`` ``(M, 2)`` (a disc's radius in column 0,
    column 1 unused; a box's half sizes), checked: returns them as arrays, the kinds as a bool mask of discs."""
    if isinstance(kinds, str) or np.ndim(kinds) != 1:
        raise ValueError(f"kinds must be a sequence (M,) of 'disc' or 'box', got {shown(kinds, 60)}")
    k = np.asarray(kinds, dtype=object)
    bad = [v for v in k.tolist() if v not in MOVER_KINDS]
    if bad:
        raise ValueError(f"kinds must each be 'disc' or 'box', got {bad[0]!r}")
    s = _float_array(sizes, "sizes")
    if s.size == 0 and len(k) == 0:
        s = s.reshape(0, 2)
    if s.shape != (len(k), 2):
        raise ValueError(f"sizes must have shape (M, 2) = ({len(k)}, 2) for {len(k)} kinds, got {s.shape}")
    disc = k == "disc"
    used = np.where(disc[:, None], s[:, :1], s)  # a disc's column 1 is unused
    if (used <= 0.0).any():
        raise ValueError(f"sizes must be > 0 (a disc's radius, a box's half sizes), got {used.min():g}")
    return disc.astype(bool), s


def _mover_state(n: int, count: int, means, std) -> tuple[np.ndarray, np.ndarray]:
    """Movers' means ``(M, 2)`` or ``(B, M, 2)`` and stds ``()``, ``(M,)`` or ``(B, M)``, checked against ``B = n``
    positions and ``M = count`` movers: returns ``(B, M, 2)`` and ``(B, M)``."""
    mu = _float_array(means, "mover_means")
    if mu.ndim not in (2, 3) or mu.shape[-2:] != (count, 2) or (mu.ndim == 3 and mu.shape[0] != n):
        raise ValueError(f"mover_means must have shape (M, 2) or (B, M, 2) with M = {count}, B = {n}, got {mu.shape}")
    s = _check_nonnegative(std, "mover_std")
    if s.ndim > 2 or (s.ndim >= 1 and s.shape[-1] != count) or (s.ndim == 2 and s.shape[0] != n):
        raise ValueError(f"mover_std must be a number or have shape (M,) or (B, M) with M = {count}, B = {n}, "
                         f"got {s.shape}")
    return np.broadcast_to(mu, (n, count, 2)), np.broadcast_to(s, (n, count))


class MoverRisk:
    """Closed-form immediate risk among movers: walls ([`mjrisk.risk.ExactRisk`][]) and movers of ``kinds``
    ``(M,)`` and ``sizes`` ``(M, 2)`` (see the module docstring), for a disc vehicle of ``radius`` under noise
    ``sigma``. The total is the union bound of the parts: never below the true risk."""

    def __init__(self, maze: Maze | str, kinds, sizes, *, sigma: float = DEFAULT_SIGMA,
                 radius: float = DEFAULT_RADIUS, walls: ExactRisk | None = None):
        self.maze = as_maze(maze, "maze")  # a Maze, a shipped maze's name or ASCII text
        self.sigma, self.radius = check_sigma(sigma), check_radius(radius)
        self.discs, self.sizes = check_movers(kinds, sizes)
        if walls is not None and (walls.maze is not self.maze or (walls.radius, walls.sigma) != (self.radius,
                                                                                               self.sigma)):
            raise ValueError("walls: an ExactRisk of this maze, radius and sigma (or None: one is made)")
        self.walls = walls if walls is not None else ExactRisk(self.maze, radius=self.radius, sigma=self.sigma)
        self._reach = self.sizes[self.discs, 0] + self.radius  # (discs,)
        self._half = self.sizes[~self.discs] + self.radius  # (boxes, 2)

    @property
    def count(self) -> int:
        """The number of movers ``M``."""
        return len(self.discs)

    def parts(self, positions: np.ndarray, mover_means: np.ndarray, mover_std: np.ndarray) -> tuple[
            np.ndarray, np.ndarray, np.ndarray]:
        """At each of ``positions`` ``(B, 2)`` (or one ``(2,)``) with the movers at ``mover_means`` ``(M, 2)`` or
        ``(B, M, 2)`` and stds ``mover_std`` (a number, ``(M,)`` or ``(B, M)``): ``(total (B,), walls (B,),
        movers (B, M))``, the total ``min(1, walls + movers.sum(1))``."""
        p = _as_positions(positions)
        mu, s = _mover_state(len(p), self.count, mover_means, mover_std)
        walls = self.walls(p)
        offset = p[:, None, :] - mu  # (B, M, 2)
        variance = self.sigma**2 + s * s  # (B, M)
        movers = np.empty((len(p), self.count))
        movers[:, self.discs] = _disc(offset[:, self.discs], variance[:, self.discs], self._reach)
        movers[:, ~self.discs] = _box(offset[:, ~self.discs], variance[:, ~self.discs], self._half)
        return np.minimum(1.0, walls + movers.sum(axis=1)), walls, movers

    def __call__(self, positions: np.ndarray, mover_means: np.ndarray, mover_std: np.ndarray) -> np.ndarray:
        """The total risk ``(B,)`` of [`parts`][] (same arguments)."""
        return self.parts(positions, mover_means, mover_std)[0]

    def error_bound(self, positions: np.ndarray, mover_means: np.ndarray, mover_std: np.ndarray) -> tuple[
            np.ndarray, np.ndarray]:
        """How much each part of [`parts`][] (same arguments) may exceed its true probability: ``(walls (B,),
        movers (B, M))``, the square corners' over-count (0 for disc movers). Not a bound for the total, which
        is a union bound and over-counts wherever two parts overlap."""
        p = _as_positions(positions)
        mu, s = _mover_state(len(p), self.count, mover_means, mover_std)
        movers = np.zeros((len(p), self.count))
        boxes = ~self.discs
        offset = p[:, None, :] - mu[:, boxes]
        movers[:, boxes] = _corners(offset, self.sigma**2 + s[:, boxes] ** 2, self._half, self.radius)
        return self.walls.error_bound(p), movers


# ---------------------------------------------------------------------- Monte Carlo reference
class MonteCarloMoverRisk:
    """Monte Carlo immediate risk among movers (``kinds`` ``(M,)``, ``sizes`` ``(M, 2)``) with MuJoCo collision
    queries of the vehicle's collision sphere, the reference for [`MoverRisk`][].

    Each sample ``k`` draws the vehicle at ``v_k = p + e_k`` and every mover at ``u_mk = mu_m + f_mk``; the sample
    counts when the vehicle touches a wall (or its centre leaves the map, as [`mjrisk.risk.MonteCarloRisk`][])
    or any mover. Placing the movers themselves at ``u_mk`` would take one set of movers per sample: one model
    per sample, or a copy of the movers per probe kept apart from the other probes by collision bits, of which
    MuJoCo has 32 (and every probe would still be paired with every copy). Instead the model holds each mover
    once, fixed at its own place ``c_m`` far from the maze, and two kinds of probe copies of the vehicle's
    sphere: a wall probe at ``v_k`` and, for each mover, a mover probe at ``c_m + (v_k - u_mk)``. A sphere
    touches a cylinder or an axis-aligned box by their relative position alone, so the mover probe touches mover
    ``m`` exactly when the vehicle at ``v_k`` touches the mover at ``u_mk``; both come from the same ``v_k``, so
    the union is counted jointly and every sample is independent of the others.

    Collision bits keep each test to what it measures: walls carry bit 0 and mover ``m`` bit ``1 + m % 30``
    (``contype``, with ``conaffinity`` 0), a wall probe only accepts bit 0 and a mover probe only its mover's bit
    (``conaffinity``, with ``contype`` 0). So probes never touch each other (nor would they: they share one body,
    as in [`mjrisk.risk.state.probe_model`][]), movers touch neither walls nor each other, wall probes touch
    only walls, and mover probes only movers. With more than 30 movers two share a bit; a contact of a mover probe
    with another mover than its own is dropped (the movers' places, ``c_m``, lie far apart, so there are few).
    One ``mj_collision`` call tests `mjrisk.risk.state.PROBE_BLOCK` samples, ``(1 + M)`` probes each (fewer
    samples where that exceeds `PROBE_BUDGET` probes); a call whose contacts overflow MuJoCo's arena raises
    instead of dropping touches. Every draw comes from ``rng`` (a fresh unseeded Generator where None): the same
    seed and the same calls give the same estimates.
    """

    def __init__(self, maze: Maze | str, kinds, sizes, *, sigma: float = DEFAULT_SIGMA,
                 radius: float = DEFAULT_RADIUS, samples: int = DEFAULT_SAMPLES,
                 rng: np.random.Generator | None = None):
        self.maze = as_maze(maze, "maze")  # a Maze, a shipped maze's name or ASCII text
        self.sigma, self.radius = check_sigma(sigma), check_radius(radius)
        if self.radius == 0.0:
            raise ValueError("radius must be > 0 for the Monte Carlo risk (a MuJoCo sphere has a positive size)")
        self.samples = check_samples(samples)
        self.discs, self.sizes = check_movers(kinds, sizes)
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator or None, got {type(rng).__name__}")
        self.rng = np.random.default_rng() if rng is None else rng
        self._block = max(1, min(self.samples, PROBE_BLOCK, PROBE_BUDGET // (1 + self.count)))
        self._build()

    @property
    def count(self) -> int:
        """The number of movers ``M``."""
        return len(self.discs)

    def _build(self) -> None:
        count, block, r = self.count, self._block, self.radius
        h, w = self.maze.shape
        extent = float(self.sizes.max(initial=0.0)) + r
        spacing = 2.0 * extent + 100.0 + max(h, w)
        # Mover m sits at c_m, beyond the maze and the others; a parked mover probe half a spacing away from it.
        self._places = np.array([[-spacing * (m + 1), -spacing] for m in range(count)]).reshape(count, 2)
        self._parked = self._places + np.array([0.0, 0.5 * spacing])
        spec = mujoco.MjSpec()
        spec.modelname = f"{self.maze.name}-mover-probes"
        spec.option.gravity = [0.0, 0.0, 0.0]
        probes = block * (1 + count)
        spec.memory = 16 * 1024 * 1024 + 8 * 1024 * probes  # contacts: a few per wall probe, one per mover probe
        add_walls(spec, self.maze, contype=WALL_BIT, conaffinity=0)
        bits = [1 << (1 + m % MOVER_BITS) for m in range(count)]
        z = 0.5 * WALL_HEIGHT
        for m in range(count):
            if self.discs[m]:
                kind, size = mujoco.mjtGeom.mjGEOM_CYLINDER, [self.sizes[m, 0], z, 0.0]
            else:
                kind, size = mujoco.mjtGeom.mjGEOM_BOX, [self.sizes[m, 0], self.sizes[m, 1], z]
            spec.worldbody.add_geom(name=f"mover_{m}", type=kind, size=size, pos=[*self._places[m], z],
                                    contype=bits[m], conaffinity=0, condim=1)
        body = spec.worldbody.add_body(name="probes", pos=[0.0, 0.0, z])
        body.add_joint(name="probes_z", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
        for role, affinity in enumerate([WALL_BIT, *bits]):  # role 0: the wall probes; 1 + m: mover m's
            for k in range(block):
                body.add_geom(name=f"probe_{role}_{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0.0, 0.0],
                              mass=1.0 / probes, condim=1, contype=0, conaffinity=affinity)
        model = spec.compile()
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE  # bounding volumes change with each query
        self._first = model.geom("probe_0_0").id
        span = slice(self._first, self._first + probes)
        model.geom_sameframe[span] = 0  # the probes move inside their body: recompute their frames
        self._mover_geoms = np.array([model.geom(f"mover_{m}").id for m in range(count)], dtype=np.int64)
        self.model, self.data = model, mujoco.MjData(model)
        self._xy = model.geom_pos[span, :2].reshape(1 + count, block, 2)  # a view: writes move the probes
        if not np.shares_memory(self._xy, model.geom_pos):  # a copy would leave every probe where it was compiled
            raise RuntimeError("the probes' positions are not a view of the model's geom_pos")
        self._extent = np.array([h, w], dtype=np.float64)

    def touches(self, centres: np.ndarray, relative: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For vehicle centres ``(n, 2)`` and their positions relative to each mover ``(n, M, 2)`` (centre less
        mover): which touch a wall or leave the map ``(n,)`` and which touch each mover ``(n, M)``, bool."""
        m, d, block, count = self.model, self.data, self._block, self.count
        walls = np.any((centres < 0.0) | (centres > self._extent), axis=1)
        movers = np.zeros((len(centres), count), dtype=bool)
        full = mujoco.mjtWarning.mjWARN_CONTACTFULL
        for start in range(0, len(centres), block):
            n = min(block, len(centres) - start)
            self._xy[0, :n] = centres[start:start + n]
            self._xy[0, n:] = -10.0  # park unused probes beyond the boundary walls
            self._xy[1:, :n] = self._places[:, None, :] + relative[start:start + n].transpose(1, 0, 2)
            self._xy[1:, n:] = self._parked[:, None, :]
            before = d.warning[full].number
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            if d.warning[full].number != before:
                raise RuntimeError(f"MuJoCo's contact arena overflowed ({d.ncon} contacts); touches would be lost")
            if d.ncon:
                geoms = d.contact.geom[:d.ncon]
                role, k = np.divmod(geoms.max(axis=1) - self._first, block)  # walls and movers come first
                other = geoms.min(axis=1)
                live = k < n
                walls[start + k[live & (role == 0)]] = True
                own = live & (role > 0)
                own[own] &= other[own] == self._mover_geoms[role[own] - 1]
                movers[start + k[own], role[own] - 1] = True
        return walls, movers

    def parts(self, positions: np.ndarray, mover_means: np.ndarray, mover_std: np.ndarray) -> tuple[
            np.ndarray, np.ndarray, np.ndarray]:
        """Estimates at each of ``positions`` (the arguments of [`MoverRisk.parts`][]): ``(total (B,), walls
        (B,), movers (B, M))``, the fractions of ``samples`` draws that touch anything (the union, counted
        jointly), a wall, and each mover."""
        p = _as_positions(positions)
        mu, s = _mover_state(len(p), self.count, mover_means, mover_std)
        n, count = self.samples, self.count
        total, walls, movers = np.zeros(len(p)), np.zeros(len(p)), np.zeros((len(p), count))
        # Draws of at most NOISE_BUDGET probes: several positions' samples at a time, or part of one position's.
        cols = min(n, max(1, NOISE_BUDGET // (1 + count)))
        rows = max(1, NOISE_BUDGET // ((1 + count) * n))
        for a in range(0, len(p), rows):
            b = min(len(p), a + rows)
            for c in range(0, n, cols):
                k = min(n, c + cols) - c
                centres = p[a:b, None, :] + self.sigma * self.rng.standard_normal((b - a, k, 2))  # (rows, k, 2)
                placed = mu[a:b, None] + s[a:b, None, :, None] * self.rng.standard_normal((b - a, k, count, 2))
                relative = centres[:, :, None, :] - placed  # (rows, k, M, 2)
                hit_walls, hit_movers = self.touches(centres.reshape(-1, 2), relative.reshape((b - a) * k, count, 2))
                hit_walls, hit_movers = hit_walls.reshape(b - a, k), hit_movers.reshape(b - a, k, count)
                total[a:b] += (hit_walls | hit_movers.any(axis=2)).sum(axis=1)
                walls[a:b] += hit_walls.sum(axis=1)
                movers[a:b] += hit_movers.sum(axis=1)
        total, walls, movers = total / n, walls / n, movers / n
        return total, walls, movers

    def __call__(self, positions: np.ndarray, mover_means: np.ndarray, mover_std: np.ndarray) -> tuple[
            np.ndarray, np.ndarray]:
        """The total risk's estimate ``(B,)`` of [`parts`][] (same arguments) and its standard error ``(B,)``."""
        total = self.parts(positions, mover_means, mover_std)[0]
        return total, self.standard_error(total)

    def standard_error(self, risk: np.ndarray) -> np.ndarray:
        """The Monte Carlo standard error of a risk estimate (or of the true risk), ``sqrt(p (1-p) / n)``."""
        risk = np.asarray(risk, dtype=np.float64)
        return np.sqrt(risk * (1.0 - risk) / self.samples)


def predicted_risks(walls: ExactRisk, positions: np.ndarray, movers, *, sigma: float, radius: float) -> np.ndarray:
    """The immediate risk of a time-indexed path among movers: ``positions`` ``(T, 2)`` reached at steps ``1 .. T``
    from now, each state's risk the union bound of the walls' (``walls``, the map's [`ExactRisk`][]) and every
    mover's at that step, the mover an isotropic Gaussian of its model's prediction from its state now
    (``movers``, one placed copy of [`mjrisk.sim.movers.Movers`][]; [`predict`][mjrisk.sim.movers.Movers.predict]).
    Returns ``(T,)``. The prediction ignores walls (a mover reflected by one is not where it says): the risk is as
    good as the model's forecast, and a closed-loop certificate, which simulates the motion itself, is the one
    that holds without that approximation."""
    p = _as_positions(positions)
    t = len(p)
    specs = movers.specs
    if t == 0 or not specs:
        return walls(p) if t else np.zeros(0)
    means = np.empty((t, len(specs), 2))
    stds = np.empty((t, len(specs)))
    for k in range(t):
        mean, std = movers.predict(k + 1)
        means[k], stds[k] = mean[0], std[0]
    kinds = [spec.shape.kind for spec in specs]
    sizes = [spec.shape.dims for spec in specs]
    total, _, _ = MoverRisk(walls.maze, kinds, sizes, sigma=sigma, radius=radius, walls=walls).parts(p, means, stds)
    return total
