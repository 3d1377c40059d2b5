"""Moving obstacles (issue 33): their shapes, their motion models and one scene's set of them, in numpy only.

A mover is a shape ([`Disc`][], or an axis-aligned [`Box`][]) moved by a motion model
([`ConstantVelocity`][], [`Patrol`][], [`RandomWalk`][]). Every model simulates ``n`` independent copies
at once (the ``n`` executions of a closed-loop simulation), each draw from an explicit numpy Generator: the same
seed gives the same motion, bitwise. Units are the map's (a cell is 1 x 1, the map spans ``[0, n_rows] x [0,
n_cols]``, see [`Maze`][mjrisk.sim.maze.Maze]); time is env steps (one action: the vehicle moves up to 1 unit per
axis per step), so speeds are units per step.

Walls are the map's wall boxes ([`wall_array`][mjrisk.sim.maze.Maze.wall_array], corner seals included) and its
boundary; touching counts. A move is tested swept (the straight segment from where the mover is to where it would
be), so no mover ever touches a wall, not even between steps. Movers do not interact with each other or with the
vehicle: each moves as if alone, and only their placement ([`Movers.reset`][]) keeps them apart.

One copy (``n == 1``, what an environment steps) takes a path on Python floats, each model's ``step_one`` with the
wall test of `_WallsOne`: the same draws and the same arithmetic as the vectorised ``step``, so the same
trajectories bitwise, without numpy's per-call overhead on 2-vectors ([`Movers.positions_one`][] reads them).

[`MotionModel.predict`][] is an isotropic Gaussian approximation of a position ``t`` steps ahead that ignores
walls, reflections and clipping: a certificate that uses it is conditional on the model. The closed-loop
certificate, which simulates the model itself, is the one that counts walls.

Movers are data in a config ([`movers_from_config`][], [`movers_to_config`][]): tables of plain values, never
code. Sizes, speeds and noises have the floors and ceilings of [`mjrisk.limits`][].
"""

from __future__ import annotations

import abc
import bisect
import dataclasses
import functools
import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from typing import Any, ClassVar

import numpy as np

from mjrisk._io import is_number, shown
from mjrisk.limits import (
    MAX_MOVER_NOISE,
    MAX_MOVER_SIZE,
    MAX_MOVER_SPEED,
    MAX_MOVERS,
    MAX_ROLLOUTS,
    MAX_STEPS,
    MAX_WAYPOINTS,
    MIN_MOVER_NOISE,
    MIN_MOVER_SIZE,
    MIN_MOVER_SPEED,
)
from mjrisk.sim.maze import MAX_SIDE, Maze

#: Rounds of placement [`Movers.reset`][] tries per mover, round ``r`` drawing ``min(2**r, PLACE_BATCH)``
#: candidates for each copy still unplaced (few where most fit at once): a copy is refused after 975 candidates,
#: and all copies are as soon as [`PLACE_HOPELESS`][] candidates have been drawn without placing one.
PLACE_ROUNDS = 64
PLACE_BATCH = 16
PLACE_HOPELESS = 1 << 16

_CHUNK = 1 << 18  # array elements (copies x wall boxes) a wall test holds at once
_CROSS = np.array([[[1.0, 0.0]], [[0.0, 1.0]]])  # a box grown by a disc: the two crossed boxes, (2, 1, 2)
_CORNERS = np.array([[[1.0, 1.0]], [[1.0, -1.0]], [[-1.0, 1.0]], [[-1.0, -1.0]]])  # (4, 1, 2)


class MoverError(ValueError):
    """A mover's spec or config value is invalid, or a mover cannot be placed on its map."""


# ---------------------------------------------------------------------- values
def _float(value: object) -> float | None:
    """``value`` as a float where it is a real number (not a bool, not a str), else None."""
    if not is_number(value):
        return None
    try:
        return float(value)  # type: ignore[arg-type]
    except OverflowError:  # an int beyond the floats
        return None


def _real(value: object, key: str, *, lo: float, hi: float, zero: bool = False) -> float:
    """``value`` as a float in ``[lo, hi]`` (or exactly 0 where ``zero``); a one-line [`MoverError`][] naming
    ``key`` and the allowed range otherwise (NaN and infinities fail every range)."""
    x = _float(value)
    if x is not None and (lo <= x <= hi or (zero and x == 0.0)):
        return x
    allowed = f"0 or a number in [{lo:g}, {hi:g}]" if zero else f"a number in [{lo:g}, {hi:g}]"
    raise MoverError(f"{key} must be {allowed}, got {shown(value)}")


def _pair(value: object) -> tuple[object, object] | None:
    if isinstance(value, (list, tuple, np.ndarray)) and len(value) == 2:
        return value[0], value[1]
    return None


def _count(value: object, key: str, *, lo: int, hi: int) -> int:
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and lo <= value <= hi:
        return int(value)
    raise MoverError(f"{key} must be an int in [{lo:,}, {hi:,}], got {shown(value)}")


def _check_rng(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise MoverError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


# ---------------------------------------------------------------------- shapes
@dataclasses.dataclass(frozen=True)
class Disc:
    """A disc of ``radius`` (map units) about the mover's position."""

    radius: float
    kind: ClassVar[str] = "disc"

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _real(self.radius, "radius", lo=MIN_MOVER_SIZE, hi=MAX_MOVER_SIZE))

    @property
    def half_extent(self) -> tuple[float, float]:
        """Half the sides ``(x, y)`` of the shape's bounding box."""
        return (self.radius, self.radius)

    @property
    def size(self) -> float:
        """The radius of the least disc about the position that holds the shape."""
        return self.radius

    @property
    def dims(self) -> tuple[float, float]:
        """The shape as the touch tests and the closed forms take it: ``(radius, 0)``."""
        return (self.radius, 0.0)

    def describe(self) -> str:
        return f"a disc of radius {self.radius:g}"


@dataclasses.dataclass(frozen=True)
class Box:
    """An axis-aligned box ``[x - half_x, x + half_x] x [y - half_y, y + half_y]`` about the position (it does
    not rotate). In a config: ``half_size = [half_x, half_y]``."""

    half_x: float
    half_y: float
    kind: ClassVar[str] = "box"

    def __post_init__(self) -> None:
        half = [_float(v) for v in (self.half_x, self.half_y)]
        if not all(v is not None and MIN_MOVER_SIZE <= v <= MAX_MOVER_SIZE for v in half):
            raise _half_size_error([self.half_x, self.half_y])
        object.__setattr__(self, "half_x", half[0])
        object.__setattr__(self, "half_y", half[1])

    @classmethod
    def from_half_size(cls, value: object) -> Box:
        """The box of a config's ``half_size = [half_x, half_y]``."""
        pair = _pair(value)
        if pair is None:
            raise _half_size_error(value)
        return cls(*pair)  # type: ignore[arg-type]

    @property
    def half_extent(self) -> tuple[float, float]:
        return (self.half_x, self.half_y)

    @property
    def size(self) -> float:
        """The radius of the least disc about the position that holds the box (half its diagonal)."""
        return math.hypot(self.half_x, self.half_y)

    @property
    def dims(self) -> tuple[float, float]:
        """The shape as the touch tests and the closed forms take it: its half sizes."""
        return (self.half_x, self.half_y)

    def describe(self) -> str:
        return f"a box of half size {self.half_x:g} x {self.half_y:g}"


def _half_size_error(value: object) -> MoverError:
    return MoverError(f"half_size must be [half_x, half_y], each a number in [{MIN_MOVER_SIZE:g}, {MAX_MOVER_SIZE:g}], "
                      f"got {shown(value)}")


Shape = Disc | Box


def shape_arrays(shapes) -> tuple[list[bool], list[tuple[float, float]]]:
    """``shapes`` as [`mjrisk.sim.mover_touch`][] and [`mjrisk.risk.movers`][] take them: whether each is a disc,
    and its `dims` (a disc's radius and 0, a box's half sizes)."""
    return [isinstance(s, Disc) for s in shapes], [s.dims for s in shapes]


# ---------------------------------------------------------------------- shapes against walls
def touches_walls(maze: Maze, shape: Shape, positions: np.ndarray) -> np.ndarray:
    """Whether ``shape`` at each of ``positions`` ``(..., 2)`` touches a wall box or the map's boundary (leaving
    the map counts): bool ``(...)``. A disc touches a box where the distance from its centre to the box is at most
    its radius; a box touches one where they overlap, edges included. A position that is not finite touches."""
    p = np.asarray(positions, dtype=np.float64)
    flat = p.reshape(-1, 2)
    out = _leaves_map(maze, shape, flat)
    boxes, (hx, hy) = maze.wall_array(), shape.half_extent
    x, y = flat[:, 0], flat[:, 1]
    for s in _chunks(len(flat), len(boxes)):
        dx = np.maximum(np.maximum(boxes[:, 0] - x[s, None], x[s, None] - boxes[:, 2]), 0.0)
        dy = np.maximum(np.maximum(boxes[:, 1] - y[s, None], y[s, None] - boxes[:, 3]), 0.0)
        hit = np.hypot(dx, dy) <= shape.radius if isinstance(shape, Disc) else (dx <= hx) & (dy <= hy)
        out[s] |= hit.any(axis=1)
    return out.reshape(p.shape[:-1])


def sweep_touches_walls(maze: Maze, shape: Shape, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Whether ``shape`` moved in a straight line from each of ``start`` ``(..., 2)`` to ``end`` ``(..., 2)``
    touches a wall box or the map's boundary anywhere on the way, both ends included: bool ``(...)``; at ``end``
    it is [`touches_walls`][], so where a move is made the mover stands where [`touches_walls`][] finds it free.

    Exact: the segment of the centre against each wall box near it, grown by the shape (a box grown by a box is a
    box; by a disc, two crossed boxes and four corner discs). The centre's room inside the map is a rectangle,
    convex, so the ends alone decide the boundary."""
    a = np.asarray(start, dtype=np.float64)
    shape_out = a.shape[:-1]
    a = a.reshape(-1, 2)
    b = np.asarray(end, dtype=np.float64).reshape(-1, 2)
    out = _leaves_map(maze, shape, np.stack([a, b])).any(axis=0)
    boxes, ext = maze.wall_array(), np.array(shape.half_extent)
    lo, hi = np.minimum(a, b) - ext, np.maximum(a, b) + ext  # the bounding box of the swept shape
    for s in _chunks(len(a), len(boxes)):
        near = ((lo[s, None, 0] <= boxes[:, 2]) & (hi[s, None, 0] >= boxes[:, 0])
                & (lo[s, None, 1] <= boxes[:, 3]) & (hi[s, None, 1] >= boxes[:, 1]))
        rows, cols = np.nonzero(near)
        if len(rows):
            rows = rows + s.start
            out[rows[_sweep_hits(shape, a[rows], b[rows], boxes[cols])]] = True
    return out.reshape(shape_out)


def _leaves_map(maze: Maze, shape: Shape, p: np.ndarray) -> np.ndarray:
    """Whether ``shape`` at each of ``p`` ``(..., 2)`` touches the map's boundary or leaves it (or ``p`` is not
    finite: NaN fails every comparison): ``(...)``."""
    (hx, hy), (h, w) = shape.half_extent, maze.shape
    x, y = p[..., 0], p[..., 1]
    return ~((x > hx) & (x < h - hx) & (y > hy) & (y < w - hy))


def _chunks(n: int, k: int) -> list[slice]:
    """Slices of ``n`` rows, each row against ``k`` boxes, of about [`_CHUNK`][] elements; none where ``k == 0``."""
    if k == 0:
        return []
    step = max(1, _CHUNK // k)
    return [slice(i, i + step) for i in range(0, n, step)]


def _sweep_hits(shape: Shape, a: np.ndarray, b: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Whether ``shape`` moved from ``a`` to ``b`` (``(P, 2)`` each) touches the box of its row of ``boxes``
    ``(P, 4)``, or touches it at ``b`` as [`touches_walls`][] tests it: ``(P,)``."""
    centre, half = 0.5 * (boxes[:, :2] + boxes[:, 2:]), 0.5 * (boxes[:, 2:] - boxes[:, :2])
    gap = np.maximum(np.maximum(boxes[:, :2] - b, b - boxes[:, 2:]), 0.0)  # the end to the box, as touches_walls
    if isinstance(shape, Box):
        ext = np.array(shape.half_extent)
        return _segment_meets_box(a, b, centre, half + ext) | ((gap[:, 0] <= ext[0]) & (gap[:, 1] <= ext[1]))
    r = shape.radius
    crossed = _segment_meets_box(a, b, centre, half + r * _CROSS)  # (2, P)
    corners = centre + half * _CORNERS  # (4, P, 2)
    near_corner = _segment_point_distance(a, b, corners) <= r
    return crossed.any(axis=0) | near_corner.any(axis=0) | (np.hypot(gap[:, 0], gap[:, 1]) <= r)


def _segment_meets_box(a: np.ndarray, b: np.ndarray, centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Whether each segment from ``a`` to ``b`` meets the closed box ``centre +- half`` of its row (all ``(..., 2)``,
    broadcast): ``(...)``. Separating axes: x, y and the segment's normal."""
    d, m = b - a, 0.5 * (a + b) - centre
    ad, am = np.abs(d), np.abs(m)
    along = (am[..., 0] <= half[..., 0] + 0.5 * ad[..., 0]) & (am[..., 1] <= half[..., 1] + 0.5 * ad[..., 1])
    normal = np.abs(d[..., 0] * m[..., 1] - d[..., 1] * m[..., 0])
    return along & (normal <= half[..., 0] * ad[..., 1] + half[..., 1] * ad[..., 0])


def _segment_point_distance(a: np.ndarray, b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The distance from each segment from ``a`` to ``b`` to the point of its row (all ``(..., 2)``, broadcast):
    ``(...)``."""
    d, rel = b - a, points - a
    dd = d[..., 0] ** 2 + d[..., 1] ** 2
    u = (rel[..., 0] * d[..., 0] + rel[..., 1] * d[..., 1]) / np.where(dd > 0.0, dd, 1.0)
    u = np.minimum(np.maximum(u, 0.0), 1.0)  # np.clip costs more on small arrays
    return np.hypot(rel[..., 0] - u * d[..., 0], rel[..., 1] - u * d[..., 1])


def shapes_overlap(shape_a: Shape, a: np.ndarray, shape_b: Shape, b: np.ndarray) -> np.ndarray:
    """Whether ``shape_a`` at each of ``a`` ``(..., 2)`` overlaps ``shape_b`` at each of ``b`` ``(..., 2)``
    (broadcast), touching included: bool ``(...)``."""
    gap = np.abs(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))
    if isinstance(shape_a, Disc) and isinstance(shape_b, Disc):
        return np.hypot(gap[..., 0], gap[..., 1]) <= shape_a.radius + shape_b.radius
    if isinstance(shape_a, Box) and isinstance(shape_b, Box):
        return (gap[..., 0] <= shape_a.half_x + shape_b.half_x) & (gap[..., 1] <= shape_a.half_y + shape_b.half_y)
    disc, box = (shape_a, shape_b) if isinstance(shape_a, Disc) else (shape_b, shape_a)
    out = np.maximum(gap - np.array(box.half_extent), 0.0)  # the disc's centre to the box
    return np.hypot(out[..., 0], out[..., 1]) <= disc.radius  # type: ignore[union-attr]


# ---------------------------------------------------------------------- one copy, on Python floats
# A step of one copy (n == 1) would spend nearly all its time in numpy's per-call overhead on 2-vectors, so
# Movers.step then takes a path on Python floats: each model's step_one and the wall test _WallsOne.sweep below.
# They do the arithmetic of the vectorised code, operation by operation, so their trajectories are the same
# bitwise (a test holds them to it). The one function whose float version rounds differently is hypot: Python's
# math.hypot and numpy's (the C library's) differ by up to an ulp, so math.hypot decides only away from the
# threshold and numpy's own is asked on the edge (_hypot_at_most, _hypot_exact).

#: The state of one copy of one mover: ``(x, y, vx, vy, phase)``, ``phase`` None but for a [`Patrol`][].
One = tuple[float, float, float, float, float | None]

_TINY = float(np.finfo(float).tiny)
_EDGE = 1e-12  # relative: far more than the ulp or two by which math.hypot and np.hypot can differ
_NEAR_MEMO = 1 << 14  # cell ranges a _WallsOne remembers the wall boxes of (forgets them all beyond)
_FEW_BOXES = 12  # a map of at most this many wall boxes: a _WallsOne tests each (the near test first), no table


def _numpy_hypot(x: float, y: float) -> float:
    return float(np.hypot(x, y))


def _c_hypot() -> Callable[[float, float], float]:
    """``np.hypot`` of two Python floats, as a Python float: the C library's ``hypot`` through ctypes, which is what
    numpy's float64 hypot calls (``npy_hypot``) and costs half a ufunc call on two scalars, where it agrees with
    np.hypot bitwise on a probe of values (a test holds the two equal on many more); np.hypot itself otherwise."""
    try:
        import ctypes

        c_hypot = ctypes.PYFUNCTYPE(ctypes.c_double, ctypes.c_double, ctypes.c_double)(("hypot", ctypes.CDLL(None)))
        probe = np.random.default_rng(0).standard_normal((2, 256)) * np.logspace(-6, 6, 256)
        x, y = probe.tolist()
        x, y = x + [3.0, 0.0, 1e-310, 1e300, 0.1], y + [4.0, 0.0, 3e-310, 1e300, 0.2]
        if np.hypot(x, y).tolist() != [c_hypot(a, b) for a, b in zip(x, y)]:
            return _numpy_hypot
    except Exception:  # no C library to reach (or no ctypes): numpy's
        return _numpy_hypot
    return c_hypot


#: ``np.hypot(x, y)`` of two floats (numpy's rounding, which [`math.hypot`][] does not share), as a float.
_hypot_exact = _c_hypot()


def _hypot_at_most(x: float, y: float, r: float) -> bool:
    """``np.hypot(x, y) <= r`` as numpy decides it, for ``r > 0``."""
    d = math.hypot(x, y)
    if d < r * (1.0 - _EDGE):
        return True
    if d > r * (1.0 + _EDGE):
        return False
    return _hypot_exact(x, y) <= r


def _meets_box_one(dx: float, dy: float, mx: float, my: float, hx: float, hy: float) -> bool:
    """[`_segment_meets_box`][] of one segment, given its vector ``(dx, dy)``, its midpoint less the box's centre
    ``(mx, my)`` and the box's half sides ``(hx, hy)``."""
    adx, ady = abs(dx), abs(dy)
    return (abs(mx) <= hx + 0.5 * adx and abs(my) <= hy + 0.5 * ady
            and abs(dx * my - dy * mx) <= hx * ady + hy * adx)


def _near_point_one(ax: float, ay: float, dx: float, dy: float, dd: float, px: float, py: float, r: float) -> bool:
    """[`_segment_point_distance`][] ``<= r`` of one segment from ``a`` along ``(dx, dy)`` (``dd``: its squared
    length, 1.0 where 0) and the point ``p``."""
    rx, ry = px - ax, py - ay
    u = (rx * dx + ry * dy) / dd
    u = min(max(u, 0.0), 1.0)
    return _hypot_at_most(rx - u * dx, ry - u * dy, r)


class _WallsOne:
    """[`sweep_touches_walls`][] of one move of ``shape`` on ``maze``, on Python floats: the same tests in the
    same arithmetic, so the same answer, on the wall boxes that the vectorised test finds near the move.

    Those are found through a coarse table: each map cell lists the wall boxes that meet it (edges included), so
    the cells under the bounding box of the swept shape list every box that bounding box meets; the union of a
    range of cells is remembered (on a map of at most `_FEW_BOXES` boxes, every box is a candidate: no table).
    Each candidate then gets the vectorised test's own "near" test, then the exact one ([`_sweep_hits`][]), its
    per-box constants computed by the vectorised expressions. The table and the constants are made when first
    needed: most moves are let through by a mover's [`_FreeBox`][] without them."""

    #: The box of centre positions known free that a step_one tests first ([`_FreeBox`][]'s): none here.
    x0 = x1 = y0 = y1 = math.nan

    def __init__(self, maze: Maze, shape: Shape) -> None:
        (self.hx, self.hy), (h, w) = shape.half_extent, maze.shape
        self.x_top, self.y_top = h - self.hx, w - self.hy  # as _leaves_map computes them
        self.rows, self.cols = h, w
        self.radius = shape.radius if isinstance(shape, Disc) else None
        self._walls: list[list[float]] = maze.wall_array().tolist()
        self._few = len(self._walls) <= _FEW_BOXES
        ex, ey = self.hx, self.hy
        self.grown = [(x0 - ex, y0 - ey, x1 + ex, y1 + ey) for x0, y0, x1, y1 in self._walls]  # for _FreeBox
        self._boxes: list[tuple[float, ...]] | None = None  # made by the first exact test
        self._cells: dict[tuple[int, int], list[int]] | None = None  # made by the first _candidates
        self._near: dict[tuple[int, int, int, int], tuple[tuple[float, ...], ...]] = {}

    @property
    def boxes(self) -> list[tuple[float, ...]]:
        """Each wall box's row of constants, on floats: the vectorised expressions of _sweep_hits element by element
        (``centre = 0.5 * (lo + hi)``, ``half = 0.5 * (hi - lo)``, ``half + r * _CROSS``, ``centre + half *
        _CORNERS``), each one IEEE operation, so the same values bitwise without numpy's per-call cost:
        ``x0, y0, x1, y1``, the centre, then the box grown by a box shape, or by a disc's the two crossed boxes and
        the four corners."""
        if self._boxes is None:
            r, (ex, ey), self._boxes = self.radius, (self.hx, self.hy), []
            for x0, y0, x1, y1 in self._walls:
                cx, cy, bx, by = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (x1 - x0), 0.5 * (y1 - y0)
                if r is None:
                    self._boxes.append((x0, y0, x1, y1, cx, cy, bx + ex, by + ey))
                else:
                    self._boxes.append((x0, y0, x1, y1, cx, cy, bx + r * 1.0, by + r * 0.0, bx + r * 0.0,
                                        by + r * 1.0, cx + bx * 1.0, cy + by * 1.0, cx + bx * 1.0, cy + by * -1.0,
                                        cx + bx * -1.0, cy + by * 1.0, cx + bx * -1.0, cy + by * -1.0))
        return self._boxes

    @property
    def cells(self) -> dict[tuple[int, int], list[int]]:
        """The wall boxes (indices) that meet each map cell ``(i, j)``, edges included (a cell that none meets:
        absent)."""
        if self._cells is None:
            h, w = self.rows, self.cols
            self._cells = {}
            for k, (x0, y0, x1, y1) in enumerate(self._walls):
                for i in range(max(math.ceil(x0) - 1, 0), min(math.floor(x1), h - 1) + 1):
                    for j in range(max(math.ceil(y0) - 1, 0), min(math.floor(y1), w - 1) + 1):
                        self._cells.setdefault((i, j), []).append(k)
        return self._cells

    def _candidates(self, key: tuple[int, int, int, int]) -> tuple[tuple[float, ...], ...]:
        """The wall boxes that meet the cells ``i0..i1`` x ``j0..j1`` of ``key = (i0, i1, j0, j1)``, in the maze's
        order (remembered)."""
        i0, i1, j0, j1 = key
        cells = self.cells
        ks = sorted({k for i in range(i0, i1 + 1) for j in range(j0, j1 + 1) for k in cells.get((i, j), ())})
        if len(self._near) >= _NEAR_MEMO:
            self._near.clear()
        found = self._near[key] = tuple(self.boxes[k] for k in ks)
        return found

    def sweep(self, ax: float, ay: float, bx: float, by: float) -> bool:
        """Whether the shape moved straight from ``(ax, ay)`` to ``(bx, by)`` touches a wall box or the map's
        boundary on the way: [`sweep_touches_walls`][] of one move."""
        hx, hy = self.hx, self.hy
        if not (hx < ax < self.x_top and hy < ay < self.y_top and hx < bx < self.x_top and hy < by < self.y_top):
            return True  # _leaves_map at either end (or not finite)
        # The bounding box of the swept shape (np.minimum, np.maximum; conditionals cost less than min, max).
        lo_x, hi_x = (ax - hx, bx + hx) if ax <= bx else (bx - hx, ax + hx)
        lo_y, hi_y = (ay - hy, by + hy) if ay <= by else (by - hy, ay + hy)
        if self._few:  # every box, each to the near test below (the table would list no other)
            near = self.boxes
        else:  # both ends inside the map: lo_x, lo_y > 0, so int() is floor; hi_x, hi_y may round onto its edge
            i1, j1 = int(hi_x), int(hi_y)
            key = (int(lo_x), i1 if i1 < self.rows else self.rows - 1, int(lo_y),
                   j1 if j1 < self.cols else self.cols - 1)
            near = self._near.get(key)
            if near is None:
                near = self._candidates(key)
            if not near:
                return False
        dx, dy, mid_x, mid_y = bx - ax, by - ay, 0.5 * (ax + bx), 0.5 * (ay + by)
        r = self.radius
        for box in near:
            x0, y0, x1, y1 = box[0], box[1], box[2], box[3]
            if not (lo_x <= x1 and hi_x >= x0 and lo_y <= y1 and hi_y >= y0):
                continue
            gx, gy = max(max(x0 - bx, bx - x1), 0.0), max(max(y0 - by, by - y1), 0.0)  # the end to the box
            mx, my = mid_x - box[4], mid_y - box[5]
            if r is None:
                if _meets_box_one(dx, dy, mx, my, box[6], box[7]) or (gx <= hx and gy <= hy):
                    return True
                continue
            if (_meets_box_one(dx, dy, mx, my, box[6], box[7]) or _meets_box_one(dx, dy, mx, my, box[8], box[9])
                    or _hypot_at_most(gx, gy, r)):
                return True
            dd = dx * dx + dy * dy
            dd = dd if dd > 0.0 else 1.0
            for c in (10, 12, 14, 16):
                if _near_point_one(ax, ay, dx, dy, dd, box[c], box[c + 1], r):
                    return True
        return False


#: A mover's free box ([`_FreeBox`][]) keeps this much more from the walls than it needs: far more than the few
#: ulps by which the wall test's arithmetic can stray (the map's coordinates are at most `MAX_SIDE`).
_FREE_MARGIN = 1e-9


class _FreeBox:
    """[`_WallsOne.sweep`][] for one mover, without the test where a move cannot come near a wall.

    It keeps a box of centre positions about a point it met (``x0 < x < x1``, ``y0 < y < y1``): the map's room for
    the centre, cut on one side for each wall box (the side that separates the point from the wall box grown by
    the shape's half sides, by the most), less `_FREE_MARGIN`. While both ends of a move lie inside, the box that
    holds the swept shape keeps more than the margin from the boundary and, along one axis, from every wall box: the
    test would find the move inside the map and no wall box near it, so no touch, exactly its answer. A move that
    leaves the box makes a new one about its start (one that leaves that one too is tested)."""

    __slots__ = ("walls", "cx", "cy", "x0", "x1", "y0", "y1")

    def __init__(self, walls: _WallsOne | None = None) -> None:
        self.on(walls)

    def on(self, walls: _WallsOne | None) -> None:
        """Test against ``walls`` (another map's) from now on, with no box yet."""
        self.walls = walls
        self.cx = self.cy = math.nan  # the point the box was made about: none yet
        self.x0 = self.x1 = self.y0 = self.y1 = 0.0

    def sweep(self, ax: float, ay: float, bx: float, by: float) -> bool:
        x0, x1, y0, y1 = self.x0, self.x1, self.y0, self.y1
        if x0 < ax < x1 and y0 < ay < y1 and x0 < bx < x1 and y0 < by < y1:
            return False
        if ax != self.cx or ay != self.cy:  # a new start (a mover that did not move would make the same box)
            x0, x1, y0, y1 = self._about(ax, ay)
            if x0 < bx < x1 and y0 < by < y1 and x0 < ax < x1 and y0 < ay < y1:
                return False
        return self.walls.sweep(ax, ay, bx, by)

    def _about(self, x: float, y: float) -> tuple[float, float, float, float]:
        walls = self.walls
        lo_x, hi_x, lo_y, hi_y = walls.hx, walls.x_top, walls.hy, walls.y_top  # the centre's room in the map
        for g0, h0, g1, h1 in walls.grown:
            right, left, up, down = g0 - x, x - g1, h0 - y, y - h1
            if right >= left and right >= up and right >= down:
                if g0 < hi_x:
                    hi_x = g0
            elif left >= up and left >= down:
                if g1 > lo_x:
                    lo_x = g1
            elif up >= down:
                if h0 < hi_y:
                    hi_y = h0
            elif h1 > lo_y:
                lo_y = h1
        self.cx, self.cy = x, y
        self.x0, self.x1 = lo_x + _FREE_MARGIN, hi_x - _FREE_MARGIN
        self.y0, self.y1 = lo_y + _FREE_MARGIN, hi_y - _FREE_MARGIN
        return self.x0, self.x1, self.y0, self.y1


# ---------------------------------------------------------------------- motion models
@dataclasses.dataclass(frozen=True, eq=False)
class MoverState:
    """``n`` copies of one mover: ``positions`` ``(n, 2)`` (map units), ``velocities`` ``(n, 2)`` (units per
    step) and, for a [`Patrol`][], ``phase`` ``(n,)``: the arc length along its loop, in ``[0, loop length)``
    (None for the other kinds). Immutable: the arrays are read-only copies."""

    positions: np.ndarray
    velocities: np.ndarray
    phase: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("positions", "velocities", "phase"):
            value = getattr(self, name)
            if value is None:
                continue
            array = np.array(value, dtype=np.float64)
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        n = len(self.positions)
        if self.positions.shape != (n, 2) or self.velocities.shape != (n, 2):
            raise MoverError(f"positions and velocities must be (n, 2) arrays, got {self.positions.shape} and "
                             f"{self.velocities.shape}")
        if self.phase is not None and self.phase.shape != (n,):
            raise MoverError(f"phase must be an (n,) array for n = {n} copies, got {self.phase.shape}")

    @property
    def n(self) -> int:
        return len(self.positions)

    def take(self, index: np.ndarray) -> MoverState:
        """The copies ``index`` (an int array, or a bool mask of the ``n`` copies)."""
        return MoverState(self.positions[index], self.velocities[index],
                          None if self.phase is None else self.phase[index])


class MotionModel(abc.ABC):
    """How a mover moves: ``n`` independent copies at once, every draw from the Generator passed in.

    ``placed`` kinds start where [`Movers.reset`][] places them (``init(rng, n, positions=...)``); the others
    start on their own path (``init(rng, n)``)."""

    kind: ClassVar[str]
    placed: ClassVar[bool]

    @abc.abstractmethod
    def init(self, rng: np.random.Generator, n: int, *, positions: np.ndarray | None = None) -> MoverState:
        """The state of ``n`` copies at the start: positions ``(n, 2)``, velocities ``(n, 2)``."""

    @abc.abstractmethod
    def step(self, state: MoverState, rng: np.random.Generator, maze: Maze, shape: Shape) -> MoverState:
        """Every copy one env step on: a new state (``state`` is not changed)."""

    @property
    @abc.abstractmethod
    def draws_one(self) -> int:
        """How many standard normal draws a step of one copy takes (what [`step`][] draws for ``n == 1``)."""

    @abc.abstractmethod
    def step_one(self, one: One, noise: Iterator[float], walls: _WallsOne | _FreeBox | None) -> One:
        """[`step`][] of one copy on Python floats, bitwise the same: ``one`` is the copy's ``(x, y, vx, vy,
        phase)``, ``noise`` yields the [`draws_one`][] standard normals [`step`][] would draw, in its order,
        and ``walls`` tests the mover's moves on its map (`_WallsOne`, or a mover's `_FreeBox` of it: a move with both
        ends strictly inside its ``x0 < x < x1``, ``y0 < y < y1`` touches no wall, tested inline; None for a kind
        that tests none)."""

    @abc.abstractmethod
    def predict(self, state: MoverState, t: int) -> tuple[np.ndarray, np.ndarray]:
        """The position ``t`` steps ahead as an isotropic Gaussian ``(mean (n, 2), std (n,))`` per copy, ignoring
        walls (and reflections): an approximation conditional on the model."""

    def check(self, maze: Maze, shape: Shape, *, what: str) -> None:
        """Raise a [`MoverError`][] naming ``what`` where the model cannot run on ``maze`` with ``shape`` (a
        placed kind can run anywhere it is placed: nothing to check)."""
        return None

    def to_config(self) -> dict[str, Any]:
        """The model's keys of a config table (plain values)."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}  # type: ignore[arg-type]


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, tuple) else value


def _steps(t: object) -> int:
    return _count(t, "t", lo=0, hi=MAX_STEPS)


def _positions(positions: object, n: int) -> np.ndarray:
    """``positions`` as ``(n, 2)`` floats (one ``(2,)`` position is shared by all copies)."""
    if positions is None:
        raise MoverError("positions: this mover starts where it is placed; pass positions (n, 2)")
    p = np.asarray(positions, dtype=np.float64)
    if p.shape == (2,):
        p = np.broadcast_to(p, (n, 2))
    if p.shape != (n, 2):
        raise MoverError(f"positions must be (2,) or (n, 2) = ({n}, 2), got shape {p.shape}")
    return p


@dataclasses.dataclass(frozen=True)
class ConstantVelocity(MotionModel):
    """Straight lines at a nearly constant velocity, bouncing off walls.

    At the start the velocity has a uniform random direction and a speed uniform in ``speed = (lo, hi)``. Each
    step: ``v += N(0, accel_std^2 I)``, the speed is clipped to at most ``hi`` (it may fall below ``lo``), and the
    mover moves by ``v``. Where that move would touch a wall or leave the map, the mover stays where it was for the
    step and the velocity components that cause it are negated: ``vx`` where the move along x alone touches,
    ``vy`` likewise, both where neither alone does (a corner).
    """

    speed: tuple[float, float]
    accel_std: float = 0.0
    kind: ClassVar[str] = "constant_velocity"
    placed: ClassVar[bool] = True

    def __post_init__(self) -> None:
        pair = _pair(self.speed)
        lo, hi = (None, None) if pair is None else (_float(pair[0]), _float(pair[1]))
        ok = lo is not None and hi is not None and (lo == 0.0 or MIN_MOVER_SPEED <= lo) and MIN_MOVER_SPEED <= hi
        if not (ok and lo <= hi <= MAX_MOVER_SPEED):  # type: ignore[operator]
            raise MoverError(f"speed must be [lo, hi] with 0 <= lo <= hi <= {MAX_MOVER_SPEED:g}, hi >= "
                             f"{MIN_MOVER_SPEED:g} and lo 0 or at least that, got {shown(self.speed)}")
        object.__setattr__(self, "speed", (lo, hi))
        std = _real(self.accel_std, "accel_std", lo=MIN_MOVER_NOISE, hi=MAX_MOVER_NOISE, zero=True)
        object.__setattr__(self, "accel_std", std)

    def init(self, rng: np.random.Generator, n: int, *, positions: np.ndarray | None = None) -> MoverState:
        p = _positions(positions, n)
        theta = rng.uniform(0.0, 2.0 * math.pi, n)
        speed = rng.uniform(self.speed[0], self.speed[1], n)
        return MoverState(p, speed[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1))

    def step(self, state: MoverState, rng: np.random.Generator, maze: Maze, shape: Shape) -> MoverState:
        p, v = state.positions, np.array(state.velocities)
        if self.accel_std > 0.0:
            v += self.accel_std * rng.standard_normal(v.shape)
        speed = np.hypot(v[:, 0], v[:, 1])
        v *= np.minimum(1.0, self.speed[1] / np.maximum(speed, np.finfo(float).tiny))[:, None]
        blocked = sweep_touches_walls(maze, shape, p, p + v)
        if blocked.any():  # which components cause it: the moves along x alone and along y alone, in one test
            pb, vb = p[blocked], v[blocked]
            by_x, by_y = sweep_touches_walls(maze, shape, np.stack([pb, pb]),
                                             np.stack([pb + vb * (1.0, 0.0), pb + vb * (0.0, 1.0)]))
            corner = ~by_x & ~by_y
            vb[by_x | corner, 0] *= -1.0
            vb[by_y | corner, 1] *= -1.0
            v[blocked] = vb
        return MoverState(np.where(blocked[:, None], p, p + v), v)

    @property
    def draws_one(self) -> int:
        return 2 if self.accel_std > 0.0 else 0

    def step_one(self, one: One, noise: Iterator[float], walls: _WallsOne | _FreeBox | None) -> One:
        x, y, vx, vy, _ = one
        a = self.accel_std
        if a > 0.0:
            vx, vy = vx + a * next(noise), vy + a * next(noise)
        if vx * vx + vy * vy >= self._clip_from:  # else the speed is below hi, and the clip's factor 1.0
            f = min(1.0, self.speed[1] / max(_hypot_exact(vx, vy), _TINY))
            vx, vy = vx * f, vy * f
        nx, ny = x + vx, y + vy
        w = walls
        if (w.x0 < nx < w.x1 and w.y0 < ny < w.y1 and w.x0 < x < w.x1 and w.y0 < y < w.y1  # type: ignore[union-attr]
                or not w.sweep(x, y, nx, ny)):  # type: ignore[union-attr]
            return (nx, ny, vx, vy, None)
        # The moves along x alone and along y alone: p + v * (1, 0) is (x + vx, y) bitwise (y + 0.0 == y, y > 0).
        by_x, by_y = walls.sweep(x, y, x + vx, y), walls.sweep(x, y, x, y + vy)  # type: ignore[union-attr]
        corner = not by_x and not by_y
        return (x, y, -vx if by_x or corner else vx, -vy if by_y or corner else vy, None)

    @functools.cached_property
    def _clip_from(self) -> float:
        """A squared speed below which the speed is below ``hi`` whatever the rounding (of the square, of hypot)."""
        return (self.speed[1] * (1.0 - _EDGE)) ** 2

    def predict(self, state: MoverState, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Mean ``p + t v``; std ``accel_std * sqrt(t (t + 1) (2 t + 1) / 6)`` per axis.

        Derivation: with ``a_j`` the acceleration of step ``j``, ``v_k = v + a_1 + ... + a_k`` and ``p_t = p + v_1 +
        ... + v_t = p + t v + sum_j (t - j + 1) a_j``, so each axis has variance ``accel_std^2 sum_{k=1..t} k^2``.
        Ignores walls, reflections and the speed clip at ``hi``."""
        t = _steps(t)
        std = self.accel_std * math.sqrt(t * (t + 1) * (2 * t + 1) / 6.0)
        return state.positions + t * state.velocities, np.full(state.n, std)


@dataclasses.dataclass(frozen=True)
class RandomWalk(MotionModel):
    """Brownian steps: each step ``p += N(0, step_std^2 I)``; a step that would touch a wall or leave the map is
    refused (the mover stays). The velocity is the last step's displacement (0 where refused, and at the start)."""

    step_std: float
    kind: ClassVar[str] = "random_walk"
    placed: ClassVar[bool] = True

    def __post_init__(self) -> None:  # 0 would be a walk that never moves
        object.__setattr__(self, "step_std", _real(self.step_std, "step_std", lo=MIN_MOVER_NOISE, hi=MAX_MOVER_NOISE))

    def init(self, rng: np.random.Generator, n: int, *, positions: np.ndarray | None = None) -> MoverState:
        return MoverState(_positions(positions, n), np.zeros((n, 2)))

    def step(self, state: MoverState, rng: np.random.Generator, maze: Maze, shape: Shape) -> MoverState:
        p = state.positions
        d = self.step_std * rng.standard_normal(p.shape)
        blocked = sweep_touches_walls(maze, shape, p, p + d)[:, None]
        return MoverState(np.where(blocked, p, p + d), np.where(blocked, 0.0, d))

    @property
    def draws_one(self) -> int:
        return 2

    def step_one(self, one: One, noise: Iterator[float], walls: _WallsOne | _FreeBox | None) -> One:
        x, y = one[0], one[1]
        dx, dy = self.step_std * next(noise), self.step_std * next(noise)
        nx, ny = x + dx, y + dy
        w = walls
        if (w.x0 < nx < w.x1 and w.y0 < ny < w.y1 and w.x0 < x < w.x1 and w.y0 < y < w.y1  # type: ignore[union-attr]
                or not w.sweep(x, y, nx, ny)):  # type: ignore[union-attr]
            return (nx, ny, dx, dy, None)
        return (x, y, 0.0, 0.0, None)

    def predict(self, state: MoverState, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Mean ``p``; std ``sqrt(t) * step_std`` per axis (ignoring refused steps)."""
        t = _steps(t)
        return np.array(state.positions), np.full(state.n, math.sqrt(t) * self.step_std)


@dataclasses.dataclass(frozen=True)
class Patrol(MotionModel):
    """Round and round the closed loop of ``waypoints`` (back to the first after the last), on the loop's segments.

    Each step the mover goes ``max(0, speed + N(0, speed_std^2))`` along the loop, turning at a waypoint with what
    is left of the step: it never cuts a corner, so it stays on segments that [`check`][] found clear of walls.
    It starts on the first waypoint, or with ``random_phase`` at a position drawn uniformly along the loop. The
    velocity is the current segment's direction times the step's speed (the nominal speed at the start).
    """

    waypoints: tuple[tuple[float, float], ...]
    speed: float
    speed_std: float = 0.0
    random_phase: bool = False
    kind: ClassVar[str] = "patrol"
    placed: ClassVar[bool] = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "waypoints", _waypoints(self.waypoints))
        object.__setattr__(self, "speed", _real(self.speed, "speed", lo=MIN_MOVER_SPEED, hi=MAX_MOVER_SPEED))
        std = _real(self.speed_std, "speed_std", lo=MIN_MOVER_NOISE, hi=MAX_MOVER_NOISE, zero=True)
        object.__setattr__(self, "speed_std", std)
        if not isinstance(self.random_phase, (bool, np.bool_)):
            raise MoverError(f"random_phase must be true or false, got {shown(self.random_phase)}")
        object.__setattr__(self, "random_phase", bool(self.random_phase))

    @functools.cached_property
    def _loop(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The segments' starts ``(W, 2)`` and vectors ``(W, 2)``, and the arc length at each start ``(W + 1,)``
        (the last: the loop's length)."""
        a = np.array(self.waypoints)
        d = np.roll(a, -1, axis=0) - a
        return a, d, np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])

    @property
    def length(self) -> float:
        """The loop's length (map units)."""
        return float(self._loop[2][-1])

    def segment(self, phase: np.ndarray) -> np.ndarray:
        """The segment index ``(n,)`` of each arc length ``phase`` ``(n,)``: segment ``k`` heads for waypoint
        ``k + 1`` (mod the number of waypoints)."""
        cum = self._loop[2]
        return np.clip(np.searchsorted(cum, phase, side="right") - 1, 0, len(self.waypoints) - 1)

    def target(self, state: MoverState) -> np.ndarray:
        """The index ``(n,)`` of the waypoint each copy heads for."""
        return (self.segment(state.phase) + 1) % len(self.waypoints)

    def at(self, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The position ``(n, 2)`` and the unit direction ``(n, 2)`` of the loop at each arc length ``(n,)``."""
        a, d, cum = self._loop
        k = self.segment(phase)
        seg_len = cum[k + 1] - cum[k]
        u = np.clip((phase - cum[k]) / seg_len, 0.0, 1.0)[:, None]
        return a[k] + u * d[k], d[k] / seg_len[:, None]

    def check(self, maze: Maze, shape: Shape, *, what: str) -> None:
        """Every waypoint free for ``shape`` on ``maze`` and every segment of the loop clear of walls for it."""
        a = np.array(self.waypoints)
        bad = np.flatnonzero(touches_walls(maze, shape, a))
        if len(bad):
            k = int(bad[0])
            raise MoverError(f"{what}.waypoints[{k}] ({a[k, 0]:g}, {a[k, 1]:g}) is not free on maze {maze.name!r} "
                             f"for {shape.describe()}: it touches a wall or leaves the map")
        b = np.roll(a, -1, axis=0)
        bad = np.flatnonzero(sweep_touches_walls(maze, shape, a, b))
        if len(bad):
            k, k1 = int(bad[0]), (int(bad[0]) + 1) % len(a)
            raise MoverError(f"{what}.waypoints: the segment from waypoints[{k}] ({a[k, 0]:g}, {a[k, 1]:g}) to "
                             f"waypoints[{k1}] ({b[k, 0]:g}, {b[k, 1]:g}) touches a wall on maze {maze.name!r} "
                             f"for {shape.describe()}")

    def init(self, rng: np.random.Generator, n: int, *, positions: np.ndarray | None = None) -> MoverState:
        if positions is not None:
            raise MoverError("positions: a patrol starts on its own loop (its first waypoint, or random_phase)")
        phase = rng.uniform(0.0, self.length, n) if self.random_phase else np.zeros(n)
        p, heading = self.at(phase)
        return MoverState(p, self.speed * heading, phase)

    def step(self, state: MoverState, rng: np.random.Generator, maze: Maze, shape: Shape) -> MoverState:
        """As [`MotionModel.step`][]; ``maze`` and ``shape`` are those [`check`][] passed (not tested again)."""
        if state.phase is None:
            raise MoverError("state has no phase: it is not a patrol's state")
        ds = np.full(state.n, self.speed)
        if self.speed_std > 0.0:
            ds = np.maximum(ds + self.speed_std * rng.standard_normal(state.n), 0.0)
        phase = np.fmod(state.phase + ds, self.length)
        p, heading = self.at(phase)
        return MoverState(p, ds[:, None] * heading, phase)

    @property
    def draws_one(self) -> int:
        return 1 if self.speed_std > 0.0 else 0

    def step_one(self, one: One, noise: Iterator[float], walls: _WallsOne | _FreeBox | None) -> One:
        if one[4] is None:
            raise MoverError("state has no phase: it is not a patrol's state")
        ds = self.speed
        if self.speed_std > 0.0:
            ds = max(ds + self.speed_std * next(noise), 0.0)
        phase = math.fmod(one[4] + ds, self.length)
        x, y, ux, uy = self._at_one(phase)
        return (x, y, ds * ux, ds * uy, phase)

    @functools.cached_property
    def _loop_one(self) -> tuple[list[list[float]], list[list[float]], list[float]]:
        """[`_loop`][] as Python floats."""
        a, d, cum = self._loop
        return a.tolist(), d.tolist(), cum.tolist()

    def _at_one(self, phase: float) -> tuple[float, float, float, float]:
        """[`at`][] of one arc length: ``(x, y, ux, uy)``."""
        a, d, cum = self._loop_one
        k = min(max(bisect.bisect_right(cum, phase) - 1, 0), len(a) - 1)
        seg_len = cum[k + 1] - cum[k]
        u = (phase - cum[k]) / seg_len
        u = u if u > 0.0 else 0.0  # np.clip's order of tests
        u = u if u < 1.0 else 1.0
        (ax, ay), (dx, dy) = a[k], d[k]
        return ax + u * dx, ay + u * dy, dx / seg_len, dy / seg_len

    def predict(self, state: MoverState, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Mean: the loop's position ``t * speed`` further along (the nominal speed); std ``sqrt(t) * speed_std``,
        the along-track spread taken as isotropic (an approximation: across the track there is none, and the clip
        of a step's speed at 0 is ignored)."""
        t = _steps(t)
        mean, _ = self.at(np.fmod(state.phase + t * self.speed, self.length))
        return mean, np.full(state.n, math.sqrt(t) * self.speed_std)


def _waypoints(value: object) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, (list, tuple, np.ndarray)) or not 2 <= len(value) <= MAX_WAYPOINTS:
        raise MoverError(f"waypoints must be a list of 2 to {MAX_WAYPOINTS} pairs [x, y], got {shown(value)}")
    points: list[tuple[float, float]] = []
    for k, item in enumerate(value):
        pair = _pair(item)
        xy = None if pair is None else (_float(pair[0]), _float(pair[1]))
        if xy is None or not all(c is not None and 0.0 <= c <= MAX_SIDE for c in xy):
            raise MoverError(f"waypoints[{k}] must be a pair [x, y] of numbers in [0, {MAX_SIDE}], got {shown(item)}")
        points.append(xy)  # type: ignore[arg-type]
    last = len(points) - 1
    for k, j in [(k, k - 1) for k in range(1, last + 1)] + [(last, 0)]:  # then the loop's closing segment
        if points[k] == points[j]:
            raise MoverError(f"waypoints[{k}] repeats waypoints[{j}] ({points[k][0]:g}, {points[k][1]:g}): "
                             "consecutive waypoints of the loop (the last and the first too) must differ")
    return tuple(points)


# ---------------------------------------------------------------------- specs
@dataclasses.dataclass(frozen=True)
class MoverSpec:
    """One mover: its shape and its motion model."""

    shape: Shape
    model: MotionModel

    def __post_init__(self) -> None:
        if not isinstance(self.shape, (Disc, Box)):
            raise MoverError(f"shape must be a Disc or a Box, got {type(self.shape).__name__}")
        if not isinstance(self.model, MotionModel):
            raise MoverError(f"model must be a ConstantVelocity, Patrol or RandomWalk, got {type(self.model).__name__}")

    def describe(self) -> str:
        return f"a {self.model.kind} mover, {self.shape.describe()}"


# ---------------------------------------------------------------------- a scene's movers
class MoversState:
    """``n`` copies of ``M`` movers: ``positions`` ``(n, M, 2)`` and ``velocities`` ``(n, M, 2)`` (read-only), and
    each mover's own [`MoverState`][] (``movers[m]``, for mover ``m``). Immutable.

    A state of one copy made by the float path ([`Movers.step`][] with ``n == 1``) holds each mover's floats
    ([`one`][]) and makes those arrays only when they are first read."""

    __slots__ = ("_positions", "_velocities", "_movers", "_one")

    def __init__(self, positions: np.ndarray, velocities: np.ndarray, movers: Sequence[MoverState]) -> None:
        self._positions: np.ndarray | None = positions
        self._velocities: np.ndarray | None = velocities
        self._movers: tuple[MoverState, ...] | None = tuple(movers)
        self._one: tuple[One, ...] | None = None

    @classmethod
    def of(cls, states: Sequence[MoverState], n: int) -> MoversState:
        arrays = []
        for name in ("positions", "velocities"):
            a = np.stack([getattr(s, name) for s in states], axis=1) if states else np.zeros((n, 0, 2))
            a.setflags(write=False)
            arrays.append(a)
        return cls(arrays[0], arrays[1], tuple(states))

    @classmethod
    def of_one(cls, one: Sequence[One]) -> MoversState:
        """The state of one copy from each mover's ``(x, y, vx, vy, phase)`` (`One`)."""
        state = cls.__new__(cls)
        state._positions = state._velocities = state._movers = None
        state._one = tuple(one)
        return state

    @property
    def n(self) -> int:
        """The number of copies."""
        return 1 if self._positions is None else len(self._positions)

    @property
    def positions(self) -> np.ndarray:
        if self._positions is None:
            self._positions = self._array_of_one(0)
        return self._positions

    @property
    def velocities(self) -> np.ndarray:
        if self._velocities is None:
            self._velocities = self._array_of_one(2)
        return self._velocities

    @property
    def movers(self) -> tuple[MoverState, ...]:
        if self._movers is None:
            self._movers = tuple(MoverState([(x, y)], [(vx, vy)], None if phase is None else [phase])
                                 for x, y, vx, vy, phase in self.one())
        return self._movers

    def one(self) -> tuple[One, ...]:
        """Each mover's ``(x, y, vx, vy, phase)`` as Python floats (``phase`` None but for a patrol), of a state of
        one copy; a [`MoverError`][] for more copies."""
        if self._one is None:
            if self.n != 1:
                raise MoverError(f"one() reads a state of one copy, this one has {self.n}")
            self._one = tuple((*s.positions[0].tolist(), *s.velocities[0].tolist(),
                               None if s.phase is None else float(s.phase[0])) for s in self.movers)
        return self._one

    def _array_of_one(self, at: int) -> np.ndarray:
        one = self.one()
        a = np.array([m[at:at + 2] for m in one], dtype=np.float64).reshape(1, len(one), 2)
        a.setflags(write=False)
        return a

    def __repr__(self) -> str:
        return f"MoversState(n={self.n}, movers={len(self.one() if self._movers is None else self._movers)})"


class Movers:
    """The movers of one scene (``specs``, mover ``m`` named ``movers[m]`` in errors), each simulated in ``n``
    independent copies: [`reset`][] places them, [`step`][] moves every copy of every mover one env step.

    One copy (``n == 1``, an environment's) steps on Python floats (each model's ``step_one``), bitwise as the
    vectorised ``step`` would, at a few microseconds a mover; read it with [`positions_one`][] and
    [`velocities_one`][], which make no arrays ([`positions`][] makes them when first read after a step)."""

    #: Whether one copy takes the float path (tests turn it off on an instance for the vectorised reference).
    _fast_one: bool = True

    def __init__(self, specs: Sequence[MoverSpec]) -> None:
        specs = tuple(specs)
        if len(specs) > MAX_MOVERS:
            raise MoverError(f"movers: {len(specs)} movers, at most {MAX_MOVERS}")
        for i, spec in enumerate(specs):
            if not isinstance(spec, MoverSpec):
                raise MoverError(f"movers[{i}] must be a MoverSpec, got {type(spec).__name__}")
        self.specs = specs
        self._maze: Maze | None = None
        self._state: MoversState | None = None
        # Each mover's step_one and its wall test, on the map _steps_on from the first step of one copy there: the
        # shapes of the placed kinds (one _WallsOne each) and the mover's of them.
        self._steps_one: list[tuple[Callable[..., One], _FreeBox | None]] = [
            (spec.model.step_one, _FreeBox() if spec.model.placed else None) for spec in specs]
        self._steps_on: Maze | None = None
        self._wall_shapes = list(dict.fromkeys(spec.shape for spec in specs if spec.model.placed))
        self._wall_of = [self._wall_shapes.index(spec.shape) if spec.model.placed else -1 for spec in specs]
        self._draws_one = sum(spec.model.draws_one for spec in specs)
        self._place_order = sorted(range(len(specs)), key=lambda i: specs[i].model.placed)  # stable: patrols first

    @classmethod
    def from_config(cls, data: object) -> Movers:
        """The movers of config tables ([`movers_from_config`][])."""
        return cls(movers_from_config(data))

    def reset(self, rng: np.random.Generator, maze: Maze, *, avoid: Sequence[tuple[float, float]] | None = None,
              avoid_radius: float = 0.5, n: int = 1) -> MoversState:
        """Place ``n`` copies of every mover on ``maze``; the state, positions ``(n, M, 2)``.

        A [`ConstantVelocity`][] or [`RandomWalk`][] mover is drawn uniformly from where its shape touches
        no wall; a [`Patrol`][] starts on its loop ([`Patrol.check`][] first). Either way the mover's
        position is farther than ``avoid_radius`` + its size ([`Disc.size`][], [`Box.size`][]) from each
        point of ``avoid`` (default: the maze's start and goal; ``()`` for none), and its shape clear of the movers
        placed before it (patrols first, then the others, each in the order of ``specs``). A mover that cannot be
        placed (`PLACE_ROUNDS`) is a [`MoverError`][] saying the map's free space is too small for it.
        """
        rng = _check_rng(rng)
        if not isinstance(maze, Maze):
            raise MoverError(f"maze must be a mjrisk.sim.maze.Maze, got {type(maze).__name__}")
        n = _count(n, "n", lo=1, hi=MAX_ROLLOUTS)
        points = _avoid_points((maze.start, maze.goal) if avoid is None else avoid)
        radius = _real(avoid_radius, "avoid_radius", lo=0.0, hi=float(MAX_SIDE))
        for i, spec in enumerate(self.specs):
            if type(spec.model).check is not MotionModel.check:  # (the others check nothing)
                spec.model.check(maze, spec.shape, what=f"movers[{i}]")
        order = self._place_order
        if n == 1 and self._fast_one:  # one copy: on floats, the state made of them
            self._maze, self._state = maze, MoversState.of_one(_place_one(self.specs, order, rng, maze, points,
                                                                          radius))
            return self._state
        states: list[MoverState | None] = [None] * len(self.specs)
        for i in order:
            placed = [(j, self.specs[j].shape, s.positions) for j, s in enumerate(states) if s is not None]
            keep = _Keep(maze, points, radius, placed)
            states[i] = _place_fixed(i, self.specs[i], rng, n, keep) if _is_fixed(self.specs[i].model) else \
                _place_random(i, self.specs[i], rng, maze, n, keep)
        self._maze, self._state = maze, MoversState.of(states, n)  # type: ignore[arg-type]
        return self._state

    def step(self, rng: np.random.Generator) -> MoversState:
        """Every copy of every mover one env step on (movers in the order of ``specs``); the new state.

        One copy takes the float path: every mover's draws at once (``rng.standard_normal(k)``: the numbers,
        order and Generator state that each mover's own draws would give, one after the other), then each
        model's ``step_one`` on its share ([`step_drawn`][])."""
        state = self.state
        rng = _check_rng(rng)
        if self._fast_one and state.n == 1:
            self.step_drawn(iter(rng.standard_normal(self._draws_one).tolist() if self._draws_one else ()))
            return self._state  # type: ignore[return-value]
        movers = [spec.model.step(s, rng, self._maze, spec.shape) for spec, s in zip(self.specs, state.movers)]
        self._state = MoversState.of(movers, state.n)
        return self._state

    @property
    def draws_one(self) -> int:
        """How many standard normals a step of one copy draws ([`step`][]'s ``rng.standard_normal(draws_one)``)."""
        return self._draws_one

    def step_drawn(self, noise: Iterator[float]) -> tuple[One, ...]:
        """[`step`][] of one copy (``n == 1``, on the float path) given the [`draws_one`][] standard normals it would
        draw, in their order (``noise`` yields them; the next ones are left to the next step): the same state
        bitwise ([`state`][] after it), returned as each mover's ``(x, y, vx, vy, phase)`` (`MoversState.one`).
        How an env steps its movers on normals it draws many steps at a time (the same numbers: a Generator's
        normals are drawn one after another, in blocks or not)."""
        state, maze = self._state, self._maze
        if state is None:
            state = self.state  # the error of movers never placed
        if self._steps_on is not maze:  # a new map: the wall tests of each shape on it
            walls = [_WallsOne(maze, shape) for shape in self._wall_shapes]  # type: ignore[arg-type]
            for (_, free), k in zip(self._steps_one, self._wall_of):
                if free is not None:
                    free.on(walls[k])
            self._steps_on = maze
        before = state._one if state._one is not None else state.one()
        ones = tuple([step_one(one, noise, walls) for (step_one, walls), one in zip(self._steps_one, before)])
        self._state = new = MoversState.__new__(MoversState)  # MoversState.of_one(ones)
        new._positions = new._velocities = new._movers = None
        new._one = ones
        return ones

    def predict(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Every mover's [`MotionModel.predict`][] ``t`` steps ahead: mean ``(n, M, 2)``, std ``(n, M)``."""
        state = self.state
        n = len(state.positions)
        out = [spec.model.predict(s, t) for spec, s in zip(self.specs, state.movers)]
        if not out:
            return np.zeros((n, 0, 2)), np.zeros((n, 0))
        return np.stack([m for m, _ in out], axis=1), np.stack([s for _, s in out], axis=1)

    @property
    def state(self) -> MoversState:
        if self._state is None:
            raise RuntimeError("the movers have not been placed: call Movers.reset first")
        return self._state

    @property
    def positions(self) -> np.ndarray:
        """``(n, M, 2)``, read-only."""
        return self.state.positions

    @property
    def velocities(self) -> np.ndarray:
        """``(n, M, 2)`` units per step, read-only."""
        return self.state.velocities

    def positions_one(self) -> list[tuple[float, float]]:
        """Each mover's position ``(x, y)`` as Python floats, of one copy (``n == 1``): [`positions`][] ``[0]``
        without making arrays (a [`MoverError`][] for more copies)."""
        return [(m[0], m[1]) for m in self.state.one()]

    def velocities_one(self) -> list[tuple[float, float]]:
        """Each mover's velocity ``(vx, vy)`` as Python floats, of one copy: [`velocities`][] ``[0]``."""
        return [(m[2], m[3]) for m in self.state.one()]

    @property
    def maze(self) -> Maze | None:
        """The map the movers were placed on (``None`` before [`reset`][])."""
        return self._maze

    def copies(self, n: int) -> Movers:
        """New movers of the same specs and map with ``n`` copies of this one-copy state (each copy then moves on
        its own draws): how a closed-loop test starts every execution from the scene's movers as they stand."""
        return self.at(self.specs, n)

    def at(self, specs: Sequence[MoverSpec], n: int = 1) -> Movers:
        """Movers of ``specs`` (the same shapes, other motion models: faster or noisier than these, say) standing
        where this one-copy state stands, in ``n`` copies, on the same map."""
        state = self.state
        if state.n != 1:
            raise MoverError(f"movers: copies are made of one copy's state, this holds {state.n}")
        other = Movers(specs)
        if tuple(s.shape for s in other.specs) != tuple(s.shape for s in self.specs):
            raise MoverError("movers: the specs must have the shapes of these movers, in order")
        n = _count(n, "n", lo=1, hi=MAX_ROLLOUTS)
        index = np.zeros(n, dtype=np.int64)
        return other.placed(self._maze, MoversState.of([s.take(index) for s in state.movers], n))

    def placed(self, maze: Maze, state: MoversState) -> Movers:
        """These movers standing in ``state`` (one [`MoverState`][] per mover) on ``maze``, as a reset would
        leave them (how a saved episode is restored); returns ``self``."""
        if not isinstance(maze, Maze):
            raise MoverError(f"maze must be a mjrisk.sim.maze.Maze, got {type(maze).__name__}")
        if len(state.movers) != len(self.specs):
            raise MoverError(f"movers: a state of {len(state.movers)} movers for {len(self.specs)}")
        self._maze, self._state = maze, state
        return self


def _avoid_points(avoid: object) -> np.ndarray:
    """``avoid`` as ``(A, 2)`` finite floats."""
    if isinstance(avoid, tuple):  # pairs of floats (as an env passes its start and goal): the values as they are
        for item in avoid:
            if not (type(item) is tuple and len(item) == 2 and isinstance(item[0], float)
                    and isinstance(item[1], float) and math.isfinite(item[0]) and math.isfinite(item[1])):
                break
        else:
            return np.array(avoid, dtype=np.float64).reshape(-1, 2)
    if not isinstance(avoid, (list, tuple, np.ndarray)):
        raise MoverError(f"avoid must be a list of points (x, y), got {shown(avoid)}")
    points = []
    for k, item in enumerate(avoid):
        pair = _pair(item)
        xy = None if pair is None else (_float(pair[0]), _float(pair[1]))
        if xy is None or not all(c is not None and math.isfinite(c) for c in xy):
            raise MoverError(f"avoid[{k}] must be a pair (x, y) of finite numbers, got {shown(item)}")
        points.append(xy)
    return np.array(points, dtype=np.float64).reshape(-1, 2)


def _is_fixed(model: MotionModel) -> bool:
    """Whether every copy of the model starts at the same position (a patrol from its first waypoint)."""
    return not model.placed and not getattr(model, "random_phase", False)


@dataclasses.dataclass(frozen=True)
class _Keep:
    """Where a mover being placed must keep out of: walls, the ``avoid`` points ``(A, 2)`` (by ``radius`` + its
    size) and the movers placed before it (index, shape, positions ``(n, 2)``)."""

    maze: Maze
    avoid: np.ndarray
    radius: float
    placed: list[tuple[int, Shape, np.ndarray]]

    def bad(self, shape: Shape, positions: np.ndarray, copies: np.ndarray) -> np.ndarray:
        """Whether ``shape`` at ``positions`` ``(k, 2)`` (of the copies ``copies`` ``(k,)``) breaks a rule: ``(k,)``."""
        out = touches_walls(self.maze, shape, positions)
        for a in self.avoid:
            out |= np.hypot(*(positions - a).T) <= self.radius + shape.size
        for _, other, at in self.placed:
            out |= shapes_overlap(shape, positions, other, at[copies])
        return out

    def why(self, shape: Shape, position: np.ndarray) -> str:
        """The first rule ``shape`` at ``position`` ``(2,)`` of copy 0 breaks."""
        if touches_walls(self.maze, shape, position):
            return "touches a wall"
        for a in self.avoid:
            if math.hypot(*(position - a)) <= self.radius + shape.size:
                return (f"is within avoid_radius {self.radius:g} + its size {shape.size:g} of ({a[0]:g}, {a[1]:g}) "
                        "(the vehicle's start or goal)")
        for j, other, at in self.placed:
            if shapes_overlap(shape, position, other, at[0]):
                return f"overlaps movers[{j}]"
        return "is free"


class _KeepOne:
    """[`_Keep.bad`][] of one position on Python floats, for one copy (``n == 1``, an environment's reset): the same
    tests ([`touches_walls`][], the distances to the ``avoid`` points, [`shapes_overlap`][] with the movers placed
    before, ``placed``: shape, x, y) in the same arithmetic, numpy's hypot asked on the edge (`_hypot_at_most`), so
    the same answer without numpy's per-call cost on one position."""

    def __init__(self, maze: Maze, avoid: np.ndarray, radius: float) -> None:
        self.boxes: list[list[float]] = maze.wall_array().tolist()
        self.h, self.w = maze.shape
        self.avoid: list[list[float]] = avoid.tolist()
        self.radius = radius
        self.placed: list[tuple[Shape, float, float]] = []

    def bad(self, shape: Shape, x: float, y: float) -> bool:
        """[`_Keep.bad`][] of ``shape`` at ``(x, y)``. Each test first rules out what lies farther than its reach
        along x or y (a hypot is at least either side, numpy's too), so the exact tests run on few."""
        hx, hy = shape.half_extent
        if not (x > hx and x < self.h - hx and y > hy and y < self.w - hy):
            return True  # _leaves_map (or not finite)
        r = shape.radius if isinstance(shape, Disc) else None
        for x0, y0, x1, y1 in self.boxes:  # touches_walls: dx, dy = max(max(x0 - x, x - x1), 0.0), ... of each box
            dx, dy = x0 - x, y0 - y
            if x - x1 > dx:
                dx = x - x1
            if y - y1 > dy:
                dy = y - y1
            if r is None:
                if dx <= hx and dy <= hy:  # (a gap below 0 is 0 there)
                    return True
            elif dx <= r and dy <= r and _hypot_at_most(dx if dx > 0.0 else 0.0, dy if dy > 0.0 else 0.0, r):
                return True
        reach = self.radius + shape.size
        for ax, ay in self.avoid:
            gx, gy = x - ax, y - ay
            if -reach <= gx <= reach and -reach <= gy <= reach and _hypot_at_most(gx, gy, reach):
                return True
        for other, ox, oy in self.placed:
            gx, gy = abs(x - ox), abs(y - oy)
            if isinstance(shape, Disc) and isinstance(other, Disc):
                reach = shape.radius + other.radius
                hit = gx <= reach and gy <= reach and _hypot_at_most(gx, gy, reach)
            elif isinstance(shape, Box) and isinstance(other, Box):
                hit = gx <= shape.half_x + other.half_x and gy <= shape.half_y + other.half_y
            else:
                disc, box = (shape, other) if isinstance(shape, Disc) else (other, shape)
                gx, gy = max(gx - box.half_x, 0.0), max(gy - box.half_y, 0.0)  # type: ignore[union-attr]
                hit = gx <= disc.radius and gy <= disc.radius and _hypot_at_most(gx, gy, disc.radius)
            if hit:
                return True
        return False


def _place_one(specs: Sequence[MoverSpec], order: list[int], rng: np.random.Generator, maze: Maze,
               points: np.ndarray, radius: float) -> list[One]:
    """[`Movers.reset`][] of one copy: each mover's ``(x, y, vx, vy, phase)``, placed in ``order`` by the same
    draws and the same tests as the vectorised placement, on floats ([`_place_random_one`][])."""
    keep = _KeepOne(maze, points, radius)
    ones: list[One | None] = [None] * len(specs)
    for i in order:
        spec = specs[i]
        if _is_fixed(spec.model):
            placed = [(j, specs[j].shape, np.array([m[:2]])) for j, m in enumerate(ones) if m is not None]
            state = _place_fixed(i, spec, rng, 1, _Keep(maze, points, radius, placed))
            ones[i] = (*state.positions[0].tolist(), *state.velocities[0].tolist(),
                       None if state.phase is None else float(state.phase[0]))
        else:
            ones[i] = _place_random_one(i, spec, rng, maze, keep)
        keep.placed.append((spec.shape, ones[i][0], ones[i][1]))  # type: ignore[index]
    return ones  # type: ignore[return-value]


def _place_random_one(i: int, spec: MoverSpec, rng: np.random.Generator, maze: Maze, keep: _KeepOne) -> One:
    """[`_place_random`][] of one copy: the same rounds and draws, each candidate tested on floats ([`_KeepOne`][])
    in order, the first that breaks no rule kept (as the vectorised rounds keep it)."""
    tried = 0
    for r in range(PLACE_ROUNDS):
        batch = min(1 << r, PLACE_BATCH)
        found, phase = _candidates_one(spec, rng, maze, batch), None
        if found is None:
            cand = _candidates(spec, rng, maze, batch)
            found = [(*p, *v) for p, v in zip(cand.positions.tolist(), cand.velocities.tolist())]
            phase = None if cand.phase is None else cand.phase.tolist()
        for k, (x, y, vx, vy) in enumerate(found):
            if not keep.bad(spec.shape, x, y):
                return (x, y, vx, vy, None if phase is None else phase[k])
        tried += batch
        if tried >= PLACE_HOPELESS:
            break
    raise _no_position(i, spec, maze, keep.radius, 1, 1)


def _place_fixed(i: int, spec: MoverSpec, rng: np.random.Generator, n: int, keep: _Keep) -> MoverState:
    """A mover whose copies all start at one position: there, or a [`MoverError`][]."""
    state = spec.model.init(rng, n)
    if keep.bad(spec.shape, state.positions, np.arange(n)).any():
        p = state.positions[0]
        raise MoverError(f"movers[{i}] ({spec.describe()}): its start ({p[0]:g}, {p[1]:g}), its first waypoint, "
                         f"{keep.why(spec.shape, p)}; change the waypoints' order or set random_phase")
    return state


def _place_random(i: int, spec: MoverSpec, rng: np.random.Generator, maze: Maze, n: int, keep: _Keep) -> MoverState:
    """Rejection sampling, vectorised over copies: each round draws candidates for each copy not yet placed
    (`PLACE_ROUNDS`) and keeps each copy's first that breaks no rule of ``keep``."""
    pending, parts, tried = np.arange(n), [], 0
    for r in range(PLACE_ROUNDS):
        batch = min(1 << r, PLACE_BATCH)
        copies = np.repeat(pending, batch)
        cand = _candidates(spec, rng, maze, len(copies))
        ok = ~keep.bad(spec.shape, cand.positions, copies).reshape(len(pending), batch)
        hit = ok.any(axis=1)
        parts.append((pending[hit], cand.take(np.flatnonzero(hit) * batch + ok.argmax(axis=1)[hit])))
        pending, tried = pending[~hit], tried + len(copies)
        if len(pending) == 0 or (len(pending) == n and tried >= PLACE_HOPELESS):
            break
    if len(pending):
        raise _no_position(i, spec, maze, keep.radius, len(pending), n)
    order = np.argsort(np.concatenate([c for c, _ in parts]))
    states = [s for _, s in parts]
    phase = None if states[0].phase is None else np.concatenate([s.phase for s in states])[order]
    return MoverState(np.concatenate([s.positions for s in states])[order],
                      np.concatenate([s.velocities for s in states])[order], phase)


def _uniform_is_affine() -> bool:
    """Whether ``Generator.uniform(lo, hi)`` is ``lo + (hi - lo) * Generator.random()`` bitwise in this numpy: its C
    code computes exactly that (``random_uniform``: the same ``next_double``, one multiply, one add), unless the
    compiler fused the multiply and add (an FMA, which some builds allow); a probe of draws decides (a fused build
    differs on a large share of them)."""
    for lo, hi in ((0.0, 2.0 * math.pi), (0.3, 9.7), (0.25, 10.75), (0.05, 0.2), (1e-3, 63.999), (2.5, 3.1)):
        a, b = np.random.Generator(np.random.PCG64(7)), np.random.Generator(np.random.PCG64(7))
        if a.uniform(lo, hi, 64).tolist() != [lo + (hi - lo) * u for u in b.random(64).tolist()]:
            return False
    return True


_UNIFORM_AFFINE = _uniform_is_affine()


def _candidates_one(spec: MoverSpec, rng: np.random.Generator, maze: Maze, k: int
                    ) -> list[tuple[float, float, float, float]] | None:
    """[`_candidates`][] of a [`ConstantVelocity`][] or [`RandomWalk`][] mover as floats, ``(x, y, vx, vy)`` each:
    the same draws in the same order and the same arithmetic, without the arrays. Each uniform draw is
    ``lo + (hi - lo) * u`` of the Generator's next double ``u`` where that is numpy's own ([`_uniform_is_affine`][]),
    so all of a round's doubles come from one ``rng.random``; else a few candidates draw each coordinate by a scalar
    ``rng.uniform(lo, hi)`` (the same function of the same low and range as the array draw, element by element, in
    its order). The cosines and sines of the headings are numpy's, of an array of the round's headings as
    ``init`` takes them. None, drawing nothing, for another kind."""
    model = spec.model
    if type(model) not in (ConstantVelocity, RandomWalk):
        return None
    (hx, hy), (h, w) = spec.shape.half_extent, maze.shape
    top_x, top_y = max(hx, h - hx), max(hy, w - hy)
    cv = type(model) is ConstantVelocity
    if _UNIFORM_AFFINE:
        u = rng.random((4 if cv else 2) * k).tolist()  # x0, y0, x1, y1, ..., then the headings, then the speeds
        rx, ry = top_x - hx, top_y - hy
        xy = [(hx + rx * u[2 * i], hy + ry * u[2 * i + 1]) for i in range(k)]
        if not cv:  # RandomWalk.init: velocities 0
            return [(x, y, 0.0, 0.0) for x, y in xy]
        turn, (lo, hi) = 2.0 * math.pi - 0.0, model.speed  # type: ignore[attr-defined]
        theta = np.array([0.0 + turn * t for t in u[2 * k:3 * k]])
        speed = [lo + (hi - lo) * v for v in u[3 * k:]]
    else:
        if k <= 2:
            xy = [(rng.uniform(hx, top_x), rng.uniform(hy, top_y)) for _ in range(k)]
        else:
            xy = rng.uniform((hx, hy), (top_x, top_y), size=(k, 2)).tolist()
        if not cv:
            return [(x, y, 0.0, 0.0) for x, y in xy]
        theta = rng.uniform(0.0, 2.0 * math.pi, k)  # ConstantVelocity.init's draws and arithmetic
        speed = rng.uniform(model.speed[0], model.speed[1], k).tolist()  # type: ignore[attr-defined]
    return [(x, y, s * c, s * n) for (x, y), s, c, n in zip(xy, speed, np.cos(theta).tolist(), np.sin(theta).tolist())]


def _no_position(i: int, spec: MoverSpec, maze: Maze, radius: float, pending: int, n: int) -> MoverError:
    return MoverError(f"movers[{i}] ({spec.describe()}): no position on maze {maze.name!r} for {pending} of "
                      f"{n} copies: the map's free space is too small for it (it must touch no wall, keep "
                      f"avoid_radius {radius:g} + its size {spec.shape.size:g} from the start and goal, and "
                      "clear the movers placed before it)")


def _candidates(spec: MoverSpec, rng: np.random.Generator, maze: Maze, k: int) -> MoverState:
    """``k`` starts drawn for ``spec``: uniform on the map (where the shape's box stays inside it) for a placed
    kind, uniform along the loop for a patrol with ``random_phase``."""
    if not spec.model.placed:
        return spec.model.init(rng, k)
    (hx, hy), (h, w) = spec.shape.half_extent, maze.shape
    positions = rng.uniform((hx, hy), (max(hx, h - hx), max(hy, w - hy)), size=(k, 2))
    return spec.model.init(rng, k, positions=positions)


# ---------------------------------------------------------------------- config
_SHAPE_KEYS = {"disc": "radius", "box": "half_size"}
_MODELS: dict[str, type[MotionModel]] = {"constant_velocity": ConstantVelocity, "patrol": Patrol,
                                         "random_walk": RandomWalk}


def movers_from_config(data: object) -> list[MoverSpec]:
    """The movers of config tables (TOML-like dicts of plain values), a table's ``count`` (default 1, at most
    `MAX_MOVERS` in all) making that many equal specs. Keys of every table: ``kind``
    (``"constant_velocity"``, ``"patrol"``, ``"random_walk"``), ``count``, ``shape`` (``"disc"`` with ``radius``,
    ``"box"`` with ``half_size = [half_x, half_y]``), then the kind's fields ([`ConstantVelocity`][]:
    ``speed = [lo, hi]``, ``accel_std``; [`Patrol`][]: ``waypoints``, ``speed``, ``speed_std``,
    ``random_phase``; [`RandomWalk`][]: ``step_std``). Every table is checked before any spec is returned;
    errors name the key (``movers[1].speed``) and the allowed range."""
    if not isinstance(data, (list, tuple)):
        raise MoverError(f"movers must be a list of tables, one per kind of mover, got {type(data).__name__}")
    specs: list[MoverSpec] = []
    for i, item in enumerate(data):
        spec, count = _from_table(item, f"movers[{i}]")
        if len(specs) + count > MAX_MOVERS:
            raise MoverError(f"movers[{i}].count: {len(specs) + count} movers in all (the counts of movers[0] to "
                             f"movers[{i}]), at most {MAX_MOVERS}")
        specs.extend([spec] * count)
    return specs


def _from_table(item: object, where: str) -> tuple[MoverSpec, int]:
    if not isinstance(item, dict):
        raise MoverError(f"{where} must be a table of keys (kind, shape, ...), got {shown(item)}")
    kind, shape = item.get("kind"), item.get("shape")
    if not isinstance(kind, str) or kind not in _MODELS:
        raise MoverError(f"{where}.kind must be one of {', '.join(_MODELS)}, got {shown(kind)}")
    if not isinstance(shape, str) or shape not in _SHAPE_KEYS:
        raise MoverError(f"{where}.shape must be one of {', '.join(_SHAPE_KEYS)}, got {shown(shape)}")
    fields = dataclasses.fields(_MODELS[kind])  # type: ignore[arg-type]
    allowed = ("kind", "count", "shape", _SHAPE_KEYS[shape], *(f.name for f in fields))
    for key in item:
        if key not in allowed:
            raise MoverError(f"{where}.{key} is not a key of a {kind} {shape} mover (keys: {', '.join(allowed)})")
    for key in (_SHAPE_KEYS[shape], *(f.name for f in fields if f.default is dataclasses.MISSING)):
        if key not in item:
            raise MoverError(f"{where}.{key} is missing: a {kind} {shape} mover needs it (keys: {', '.join(allowed)})")
    count = _count(item.get("count", 1), f"{where}.count", lo=1, hi=MAX_MOVERS)
    try:
        size = item[_SHAPE_KEYS[shape]]
        body = Disc(size) if shape == "disc" else Box.from_half_size(size)
        model = _MODELS[kind](**{f.name: item[f.name] for f in fields if f.name in item})
    except MoverError as err:
        raise MoverError(f"{where}.{err}") from None
    return MoverSpec(body, model), count


def movers_to_config(specs: Sequence[MoverSpec]) -> list[dict[str, Any]]:
    """Config tables of ``specs`` (plain values: str, float, bool, lists), a run of equal consecutive specs in one
    table with its ``count``: [`movers_from_config`][] of them gives equal specs back."""
    tables = []
    for spec, run in itertools.groupby(specs):
        if not isinstance(spec, MoverSpec):
            raise MoverError(f"specs must be MoverSpecs, got {type(spec).__name__}")
        shape = spec.shape
        size = shape.radius if isinstance(shape, Disc) else [shape.half_x, shape.half_y]
        table = {"kind": spec.model.kind, "count": sum(1 for _ in run), "shape": shape.kind,
                 _SHAPE_KEYS[shape.kind]: size}
        tables.append(table | spec.model.to_config())
    return tables
