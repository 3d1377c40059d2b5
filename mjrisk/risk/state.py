"""Immediate risk: the probability that the vehicle, at a position perturbed by Gaussian noise, collides.

``r_b(s) = P(the vehicle at s + e, e ~ N(0, sigma^2 I), touches a wall or leaves the map)``.

Two estimators share one interface, ``estimator(positions) -> risks`` over a batch of positions ``(B, 2)``:

- [`MonteCarloRisk`][] (the reference, as in the paper): ``samples`` noisy copies of the vehicle's real
  collision geom are placed in one MuJoCo model beside the walls and a single ``mj_collision`` call finds every
  copy that touches a wall. Reproducible under a ``numpy.random.Generator``.
- [`ExactRisk`][]: a closed form. The set of centre positions where the vehicle collides is the
  complement of the map shrunk by the radius, plus every wall box grown by the radius. With square corners
  (Minkowski sum with a square) that set is a union of axis-aligned rectangles, which is split into
  disjoint grid cells whose Gaussian mass is a product of normal CDF differences. For a point (radius 0)
  this is exact. For a disc, the true grown box has rounded corners, so the square corners over-count the
  area ``r^2 (1 - pi/4)`` at each box corner: the result is never below the true risk and exceeds it by at
  most [`ExactRisk.error_bound`][] (at most ``0.0014`` per nearby corner for ``r = 0.1``, ``sigma = 0.5``).

[`immediate_risk`][] scores any batch of positions with a cached estimator, so that every planner's path is
scored by the same code; [`execution_risk`][] turns a path's immediate risks into ``1 - prod(1 - r_b)``.
"""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np
from scipy.special import ndtr

from mjrisk._io import is_number
from mjrisk.limits import MAX_RISK_SAMPLES, MIN_SIGMA
from mjrisk.sim.maze import Maze, as_maze
from mjrisk.sim.scene import DEFAULT_RADIUS, WALL_HEIGHT, add_walls

DEFAULT_SIGMA = 0.5
DEFAULT_SAMPLES = 500
#: Largest breakpoint grid (x by y) for which [`ExactRisk.at`][] uses plain floats instead of numpy.
SMALL_GRAM = 64
#: Probes per MuJoCo collision call in [`MonteCarloRisk`][].
PROBE_BLOCK = 500


def _as_positions(positions: np.ndarray) -> np.ndarray:
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim == 1:
        p = p[None]
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"positions must have shape (B, 2) or (2,), got {np.shape(positions)}")
    if not np.isfinite(p).all():
        raise ValueError("positions contain NaN or infinite values")
    return p


def probe_model(maze: Maze, name: str, block: int, geom: mujoco.mjtGeom, size: list[float]) -> tuple[
        mujoco.MjModel, slice]:
    """The maze's walls and one body of ``block`` probe geoms (``geom`` of ``size``) that move inside it, for
    batched Monte Carlo collision queries; returns the compiled model and the probes' geom ids (a slice)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"{maze.name}-{name}"
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.memory = 16 * 1024 * 1024 + 8 * 1024 * block  # contacts: a few per probe
    add_walls(spec, maze)
    body = spec.worldbody.add_body(name="probes", pos=[0.0, 0.0, 0.5 * WALL_HEIGHT])
    body.add_joint(name="probes_z", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    for k in range(block):
        body.add_geom(name=f"probe_{k}", type=geom, size=size, mass=1.0 / block, condim=1)
    model = spec.compile()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE  # bounding volumes change with each query
    first = model.geom("probe_0").id
    probes = slice(first, first + block)
    model.geom_sameframe[probes] = 0  # the probes move inside their body: recompute their frames
    return model, probes


def check_sigma(sigma: float, name: str = "sigma") -> float:
    """The risk noise std ``sigma``: a finite number of at least `MIN_SIGMA`."""
    if not (is_number(sigma) and math.isfinite(sigma) and MIN_SIGMA <= sigma):
        raise ValueError(f"{name} (the risk noise std) must be a finite number >= {MIN_SIGMA:g} (below it the risk "
                         f"is a step the estimators do not resolve), got {sigma!r}")
    return float(sigma)


def check_radius(radius: float) -> float:
    """The vehicle's radius for a risk estimate: a number in ``[0, 0.5)`` (a disc narrower than a cell)."""
    if not (is_number(radius) and 0.0 <= radius < 0.5):
        raise ValueError(f"radius must be a number in [0, 0.5) (map units: a disc narrower than a cell), "
                         f"got {radius!r}")
    return float(radius)


def check_samples(samples: int, name: str = "risk_samples") -> int:
    """A Monte Carlo sample count: an integer in ``[1, MAX_RISK_SAMPLES]``."""
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or not 1 <= samples <= MAX_RISK_SAMPLES:
        raise ValueError(f"{name} must be an integer in [1, {MAX_RISK_SAMPLES:,}], got {samples!r}")
    return int(samples)


class ExactRisk:
    """Closed-form immediate risk for axis-aligned walls (see the module docstring for the disc bound)."""

    def __init__(self, maze: Maze, *, radius: float = DEFAULT_RADIUS, sigma: float = DEFAULT_SIGMA):
        self.maze, self.radius, self.sigma = maze, check_radius(radius), check_sigma(sigma)
        r = self.radius
        h, w = (float(s) for s in maze.shape)
        grown = [(b.x0 - r, b.y0 - r, b.x1 + r, b.y1 + r) for b in maze.wall_boxes()]
        # Every box corner with the outward signs of its r x r over-counted square: (x, y, sx, sy).
        self._corners = np.array([(x, y, sx, sy) for b in maze.wall_boxes()
                                  for sx, x in ((-1, b.x0), (1, b.x1)) for sy, y in ((-1, b.y0), (1, b.y1))],
                                 dtype=np.float64).reshape(-1, 4)
        lo_x, hi_x, lo_y, hi_y = r, h - r, r, w - r
        xs = np.unique(np.clip([lo_x, hi_x] + [v for g in grown for v in (g[0], g[2])], lo_x, hi_x))
        ys = np.unique(np.clip([lo_y, hi_y] + [v for g in grown for v in (g[1], g[3])], lo_y, hi_y))
        mx, my = 0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1])
        # A midpoint cell is free unless it lies inside a grown box (all boxes at once).
        g = np.array(grown, dtype=np.float64).reshape(-1, 4)
        in_x = (mx[None, :] > g[:, :1]) & (mx[None, :] < g[:, 2:3])  # (K, nx)
        in_y = (my[None, :] > g[:, 1:2]) & (my[None, :] < g[:, 3:4])  # (K, ny)
        free = ~(in_x[:, :, None] & in_y[:, None, :]).any(axis=0)
        self._xs, self._ys, self._free = xs, ys, free.astype(np.float64)
        # free mass = diff(cx) @ free @ diff(cy) = cx @ G @ cy with G = Dx^T free Dy (D: difference matrices).
        # D^T F for D = diff(eye(n), axis=0) is F shifted down one row minus F: no matrix products.
        f = self._free
        rows = np.zeros((len(xs), f.shape[1]))
        rows[1:] += f
        rows[:-1] -= f  # Dx^T free
        self._gram = np.zeros((len(xs), len(ys)))
        self._gram[:, 1:] += rows
        self._gram[:, :-1] -= rows  # (Dx^T free) Dy
        self._xs_scaled, self._ys_scaled = xs / self.sigma, ys / self.sigma
        self._xs_list, self._ys_list = xs.tolist(), ys.tolist()
        self._gram_rows = self._gram.tolist() if self._gram.size <= SMALL_GRAM else None

    def __call__(self, positions: np.ndarray) -> np.ndarray:
        """Risk at each position ``(B, 2)`` (or one ``(2,)``): array ``(B,)``."""
        p = _as_positions(positions)
        cx = ndtr((self._xs[None, :] - p[:, :1]) / self.sigma)  # (B, Kx + 1)
        cy = ndtr((self._ys[None, :] - p[:, 1:]) / self.sigma)
        free_mass = np.einsum("bk,kl,bl->b", np.diff(cx, axis=1), self._free, np.diff(cy, axis=1))
        return np.clip(1.0 - free_mass, 0.0, 1.0)

    def at(self, x: float, y: float) -> float:
        """Risk at one position: the same value as ``self([[x, y]])[0]``, with less overhead per call."""
        if self._gram_rows is not None:  # small maps: plain floats beat numpy's per-call overhead
            c = 1.0 / (self.sigma * math.sqrt(2.0))
            cy = [0.5 * math.erfc((y - b) * c) for b in self._ys_list]  # Phi((b - y) / sigma)
            free = 0.0
            for b, row in zip(self._xs_list, self._gram_rows):
                free += 0.5 * math.erfc((x - b) * c) * sum(g * v for g, v in zip(row, cy))
            return min(max(1.0 - free, 0.0), 1.0)
        inv = 1.0 / self.sigma
        cx = ndtr(self._xs_scaled - x * inv)
        cy = ndtr(self._ys_scaled - y * inv)
        return min(max(1.0 - float(cx @ self._gram @ cy), 0.0), 1.0)

    def error_bound(self, positions: np.ndarray) -> np.ndarray:
        """An upper bound ``(B,)`` on how much [`__call__`][] exceeds the true risk of a disc.

        Each box corner adds at most the area ``r^2 (1 - pi/4)`` times the largest Gaussian density over
        the ``r x r`` square beyond that corner. Zero for a point.
        """
        p = _as_positions(positions)
        r = self.radius
        if r == 0.0 or len(self._corners) == 0:
            return np.zeros(len(p))
        c = self._corners
        # Nearest point of each corner square [c, c + r * s] to each position.
        lo = np.minimum(c[:, :2], c[:, :2] + r * c[:, 2:])
        hi = np.maximum(c[:, :2], c[:, :2] + r * c[:, 2:])
        nearest = np.clip(p[:, None, :], lo[None], hi[None])
        d2 = np.sum((p[:, None, :] - nearest) ** 2, axis=-1)
        density = np.exp(-0.5 * d2 / self.sigma**2) / (2.0 * math.pi * self.sigma**2)
        return r * r * (1.0 - math.pi / 4.0) * density.sum(axis=1)


class MonteCarloRisk:
    """Monte Carlo immediate risk with MuJoCo collision queries of the vehicle's collision geom.

    One MuJoCo model holds the maze's wall geoms and one probe body carrying `PROBE_BLOCK` copies of
    the vehicle's collision sphere. A query writes the noisy centres ``position + sigma * noise`` into the
    probes' ``geom_pos`` and calls ``mj_kinematics`` and ``mj_collision`` once per block: MuJoCo tests every
    probe against every wall in C. Probes share a body, so they never collide with each other; the body has
    one (unused) slide joint, because MuJoCo does not collide two bodies that are both fixed to the world.
    The midphase is disabled since its bounding volumes are computed at compile time, before the probes move.
    A probe counts as a collision when it touches a wall or its centre leaves the map.
    """

    def __init__(self, maze: Maze, *, radius: float = DEFAULT_RADIUS, sigma: float = DEFAULT_SIGMA,
                 samples: int = DEFAULT_SAMPLES):
        self.maze, self.radius, self.sigma = maze, check_radius(radius), check_sigma(sigma)
        self.samples = check_samples(samples)
        self._block = min(self.samples, PROBE_BLOCK)
        self.model, probes = probe_model(maze, "risk-probes", self._block, mujoco.mjtGeom.mjGEOM_SPHERE,
                                         [self.radius, 0, 0])
        self._first_probe = probes.start
        self._probe_xy = self.model.geom_pos[probes, :2]
        self.data = mujoco.MjData(self.model)
        h, w = maze.shape
        self._extent = np.array([h, w], dtype=np.float64)

    def collided(self, centres: np.ndarray) -> np.ndarray:
        """For vehicle centres ``(n, 2)``: which touch a wall or leave the map, ``(n,)`` bool."""
        m, d, block = self.model, self.data, self._block
        hit = np.any((centres < 0.0) | (centres > self._extent), axis=1)
        for start in range(0, len(centres), block):
            chunk = centres[start:start + block]
            self._probe_xy[:len(chunk)] = chunk
            self._probe_xy[len(chunk):] = -10.0  # park unused probes beyond the boundary walls
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            n = d.ncon
            if n:
                probe = d.contact.geom[:n].max(axis=1) - self._first_probe  # walls come first: larger id
                hit[start + probe[probe < len(chunk)]] = True
        return hit

    def __call__(self, positions: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Risk at each position ``(B, 2)`` (or one ``(2,)``): the fraction of ``samples`` noisy copies that
        collide, array ``(B,)``. ``rng`` defaults to a fresh unseeded generator."""
        p = _as_positions(positions)
        rng = np.random.default_rng() if rng is None else rng
        noise = rng.standard_normal((len(p), self.samples, 2)) * self.sigma
        out = np.empty(len(p))
        for b in range(len(p)):  # one batched MuJoCo query per position; no loop over samples
            out[b] = self.collided(p[b] + noise[b]).mean()
        return out

    def standard_error(self, risk: np.ndarray) -> np.ndarray:
        """The Monte Carlo standard error of a risk estimate (or of the true risk), ``sqrt(p (1-p) / n)``."""
        risk = np.asarray(risk, dtype=np.float64)
        return np.sqrt(risk * (1.0 - risk) / self.samples)


@functools.lru_cache(maxsize=32)
def _estimator(maze_key: tuple, method: str, radius: float, sigma: float, samples: int):
    name, text, start, goal = maze_key
    maze = Maze.from_ascii(text, name=name, start=start, goal=goal)
    if method == "exact":
        return ExactRisk(maze, radius=radius, sigma=sigma)
    return MonteCarloRisk(maze, radius=radius, sigma=sigma, samples=samples)


def make_estimator(maze: Maze | str, *, method: str = "exact", radius: float = DEFAULT_RADIUS,
                   sigma: float = DEFAULT_SIGMA, samples: int = DEFAULT_SAMPLES,
                   cache: bool = True) -> ExactRisk | MonteCarloRisk:
    """A risk estimator for ``maze``; ``method`` is ``"exact"`` or ``"mc"``. Cached per map and sizes unless
    ``cache`` is false (a map drawn per episode, never met again)."""
    if method not in ("exact", "mc"):
        raise ValueError(f"risk_method must be 'exact' or 'mc', got {method!r}")
    maze = as_maze(maze, "maze")  # a Maze, a shipped maze's name or ASCII text
    if not cache:
        if method == "exact":
            return ExactRisk(maze, radius=radius, sigma=sigma)
        return MonteCarloRisk(maze, radius=radius, sigma=sigma, samples=samples)
    key = (maze.name, maze.to_ascii(), maze.start, maze.goal)
    return _estimator(key, method, check_radius(radius), check_sigma(sigma),
                      check_samples(samples) if method == "mc" else 0)


def immediate_risk(maze: Maze | str, positions: np.ndarray, *, method: str = "exact",
                   radius: float = DEFAULT_RADIUS, sigma: float = DEFAULT_SIGMA, samples: int = DEFAULT_SAMPLES,
                   rng: np.random.Generator | None = None) -> np.ndarray:
    """``r_b`` at each of ``positions`` ``(B, 2)`` in ``maze``: array ``(B,)``. The one scorer for every path."""
    est = make_estimator(maze, method=method, radius=radius, sigma=sigma, samples=samples)
    return est(positions) if method == "exact" else est(positions, rng)


def execution_risk(risks: np.ndarray) -> float:
    """The execution risk of a path from its states' immediate risks: ``1 - prod_t (1 - r_b(s_t))``."""
    return float(execution_risks(risks))


def execution_risks(risks: np.ndarray) -> np.ndarray:
    """[`execution_risk`][] of many paths at once: immediate risks ``(..., T)`` -> ``(...)`` (pad a shorter
    path with zeros). A state of risk 1 makes its path's risk exactly 1."""
    r = np.clip(np.asarray(risks, dtype=np.float64), 0.0, 1.0)
    with np.errstate(divide="ignore"):  # log1p(-1) = -inf, and -expm1(-inf) = 1
        return -np.expm1(np.sum(np.log1p(-r), axis=-1))
