"""The swept disc: what a robot moving from one state to the next actually touches.

The paper's immediate risk ``r_b(s)`` ([`mjrisk.risk.state`][]) scores the states a path reaches; a vehicle also
sweeps the space between them, and a straight step past a wall corner can touch it although both ends are
clear. This module scores motions instead of states:

- [`segments_touch_walls`][]: the exact test, in numpy, of a disc moving straight from ``p`` to ``q``
  against the maze's wall boxes and the map boundary.
- [`SweptRisk`][]: the swept immediate risk ``r(s, a)``, the probability that the step's motion from ``s``
  to its nominal end ``s + v``, displaced by Gaussian noise ``e ~ N(0, sigma^2 I)`` (the executed end is
  ``s + v + e``, reached in a straight line), touches a wall on the way. A Monte Carlo estimate of MuJoCo
  collision queries: each noisy motion is one capsule (the disc swept along the segment) in a probe body
  beside the walls, as [`mjrisk.risk.MonteCarloRisk`][] does with spheres, and one ``mj_collision`` call
  tests a block of them. ``engine="numpy"`` runs [`segments_touch_walls`][] on the same samples instead;
  the two agree sample by sample up to floating point at contact distance (tested).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjrisk.risk.state import (
    DEFAULT_SAMPLES,
    DEFAULT_SIGMA,
    PROBE_BLOCK,
    _as_positions,
    check_radius,
    check_samples,
    check_sigma,
    probe_model,
)
from mjrisk.sim.maze import Maze
from mjrisk.sim.scene import DEFAULT_RADIUS

ENGINES = ("mujoco", "numpy")


def segment_wall_distance(maze: Maze, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The distance from each straight segment ``p -> q`` (each ``(R, 2)``) to the nearest wall box, 0 where
    the segment enters one: ``(R,)``. The map boundary is not a wall box (see [`segments_touch_walls`][]).
    Every segment against every box at once ``(R, K)``: the same arithmetic per pair as one box at a time."""
    boxes = maze.wall_boxes()
    if not boxes:
        return np.full(len(p), np.inf)
    b = np.array(boxes, dtype=np.float64)  # (K, 4): x0, y0, x1, y1
    x0, y0, x1, y1 = (b[None, :, k] for k in range(4))
    px, py = p[:, 0, None], p[:, 1, None]
    qx, qy = q[:, 0, None], q[:, 1, None]
    d = q - p
    dx, dy = d[:, 0, None], d[:, 1, None]
    # Does the segment cross the box itself? (slab test)
    with np.errstate(divide="ignore", invalid="ignore"):
        t0x, t1x = (x0 - px) / dx, (x1 - px) / dx
        t0y, t1y = (y0 - py) / dy, (y1 - py) / dy
    inside_x = (px >= x0) & (px <= x1)
    inside_y = (py >= y0) & (py <= y1)
    enter = np.maximum(np.where(dx == 0, np.where(inside_x, -np.inf, np.inf), np.minimum(t0x, t1x)),
                       np.where(dy == 0, np.where(inside_y, -np.inf, np.inf), np.minimum(t0y, t1y)))
    leave = np.minimum(np.where(dx == 0, np.inf, np.maximum(t0x, t1x)),
                       np.where(dy == 0, np.inf, np.maximum(t0y, t1y)))
    crosses = (enter <= leave) & (leave >= 0.0) & (enter <= 1.0)
    # Otherwise the closest pair involves a segment end point or a box corner.
    best = np.minimum(_point_boxes(px, py, x0, y0, x1, y1), _point_boxes(qx, qy, x0, y0, x1, y1))
    len2 = np.maximum(np.sum(d * d, axis=1), 1e-300)[:, None]
    for cx, cy in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
        t = np.clip(((cx - px) * dx + (cy - py) * dy) / len2, 0.0, 1.0)
        best = np.minimum(best, np.hypot(px + t * dx - cx, py + t * dy - cy))
    return np.where(crosses, 0.0, best).min(axis=1)


def segments_touch_walls(maze: Maze, p: np.ndarray, q: np.ndarray, radius: float) -> np.ndarray:
    """Whether a disc of ``radius`` moving straight from ``p`` to ``q`` (each ``(R, 2)``) touches a wall or
    leaves the map on the way: exact segment-to-box distances, ``(R,)`` bool."""
    h, w = maze.shape
    # The free map box is convex: its end points decide. Touching (distance <= radius) counts, as for the walls,
    # with distances computed as the simulator computes them (so a disc resting against the boundary agrees).
    hit = np.zeros(len(p), dtype=bool)
    for e in (p, q):
        hit |= np.minimum.reduce([e[:, 0], h - e[:, 0], e[:, 1], w - e[:, 1]]) <= radius
    return hit | (segment_wall_distance(maze, p, q) <= radius)


def _point_boxes(px, py, x0, y0, x1, y1) -> np.ndarray:
    dx = np.maximum(np.maximum(x0 - px, px - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - py, py - y1), 0.0)
    return np.hypot(dx, dy)


class SweptRisk:
    """Monte Carlo swept immediate risk ``r(s, a)`` (see the module docstring).

    ``risk(starts (B, 2), ends (B, 2), rng) -> (B,)``: for each motion, the fraction of ``samples`` noisy
    executions (end displaced by ``N(0, sigma^2 I)``) whose swept disc touches a wall or leaves the map.
    """

    def __init__(self, maze: Maze, *, radius: float = DEFAULT_RADIUS, sigma: float = DEFAULT_SIGMA,
                 samples: int = DEFAULT_SAMPLES, engine: str = "mujoco"):
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        self.maze, self.radius, self.sigma = maze, check_radius(radius), check_sigma(sigma)
        self.samples, self.engine = check_samples(samples), engine
        h, w = maze.shape
        self._extent = np.array([h, w], dtype=np.float64)
        if engine == "mujoco":
            self._build_probes()

    def _build_probes(self) -> None:
        self._block = min(self.samples, PROBE_BLOCK)
        self.model, probes = probe_model(self.maze, "swept-probes", self._block, mujoco.mjtGeom.mjGEOM_CAPSULE,
                                         [self.radius, 1.0, 0])
        m = self.model
        self._first = probes.start
        self._pos, self._quat = m.geom_pos[probes], m.geom_quat[probes]
        self._half, self._rbound, self._aabb = m.geom_size[probes, 1], m.geom_rbound[probes], m.geom_aabb[probes]
        self.data = mujoco.MjData(m)
        thinnest = min([1.0] + [min(b.x1 - b.x0, b.y1 - b.y0) for b in self.maze.wall_boxes()])
        self._piece = 0.5 * thinnest

    # ------------------------------------------------------------------ one motion per row
    def touches(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """For motions from ``p`` to ``q`` (each ``(n, 2)``): which touch a wall or leave the map, ``(n,)``."""
        if self.engine == "numpy":
            return segments_touch_walls(self.maze, p, q, self.radius)
        hit = np.any((p < 0.0) | (p > self._extent) | (q < 0.0) | (q > self._extent), axis=1)
        # MuJoCo's capsule-box collider misses a capsule that passes right through a box with both ends outside
        # (a deep penetration). Pieces no longer than half the thinnest wall cannot: each motion is tested as
        # ceil(length / piece) consecutive capsules.
        d = q - p
        pieces = np.maximum(np.ceil(np.hypot(d[:, 0], d[:, 1]) / self._piece), 1).astype(np.int64)
        row = np.repeat(np.arange(len(p)), pieces)
        j = np.arange(len(row)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        k = pieces[row]
        a = p[row] + d[row] * (j / k)[:, None]
        b = p[row] + d[row] * ((j + 1) / k)[:, None]
        for start in range(0, len(row), self._block):
            stop = min(start + self._block, len(row))
            hit[row[start:stop][self._capsules_touch(a[start:stop], b[start:stop])]] = True
        return hit

    def _capsules_touch(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """One ``mj_collision`` call for up to one block of capsules from ``a`` to ``b``: which touch a wall."""
        m, d, r, n = self.model, self.data, self.radius, len(a)
        diff = b - a
        length = np.hypot(diff[:, 0], diff[:, 1])
        u = np.where(length[:, None] > 0.0, diff / np.maximum(length, 1e-300)[:, None], [1.0, 0.0])
        half = 0.5 * length
        # Capsules lie along their local z: turn z onto the motion's direction (u, 0), a quarter turn about the
        # horizontal axis z x u = (-u_y, u_x, 0). Bounding radius and box follow the length.
        s = math.sqrt(0.5)
        self._pos[:n, :2], self._pos[:n, 2] = 0.5 * (a + b), 0.0
        self._quat[:n] = np.column_stack([np.full(n, s), -u[:, 1] * s, u[:, 0] * s, np.zeros(n)])
        self._half[:n], self._rbound[:n] = half, r + half
        self._aabb[:n, 3:5], self._aabb[:n, 5] = r, r + half
        self._pos[n:, :2] = -10.0  # park unused probes beyond the boundary walls, as spheres
        self._half[n:], self._rbound[n:], self._aabb[n:, 3:] = 0.0, r, r
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        hit = np.zeros(n, dtype=bool)
        if d.ncon:
            probe = d.contact.geom[:d.ncon].max(axis=1) - self._first  # walls come first: larger id
            hit[probe[probe < n]] = True
        return hit

    # ------------------------------------------------------------------ the risk
    def __call__(self, starts: np.ndarray, ends: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """``r(s, a)`` for each motion from ``starts`` ``(B, 2)`` to nominal ``ends`` ``(B, 2)``: ``(B,)``.
        ``rng`` defaults to a fresh unseeded generator."""
        p, q = _as_positions(starts), _as_positions(ends)
        if p.shape != q.shape:
            raise ValueError(f"starts and ends must have the same shape, got {p.shape} and {q.shape}")
        rng = np.random.default_rng() if rng is None else rng
        noise = rng.standard_normal((len(p), self.samples, 2)) * self.sigma
        out = np.empty(len(p))
        for b in range(len(p)):
            out[b] = self.touches(np.broadcast_to(p[b], (self.samples, 2)), q[b] + noise[b]).mean()
        return out

    def standard_error(self, risk: np.ndarray) -> np.ndarray:
        """The Monte Carlo standard error of a risk estimate, ``sqrt(p (1 - p) / n)``."""
        risk = np.asarray(risk, dtype=np.float64)
        return np.sqrt(risk * (1.0 - risk) / self.samples)
