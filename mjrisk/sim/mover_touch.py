"""Whether the vehicle touches a mover during a step: an exact test of two linear motions.

Over one env step the vehicle's centre moves straight from ``p0`` to ``p1`` and a mover's from ``m0`` to ``m1``,
both at constant velocity through the step (how the envs and [`mjrisk.plan.closed_loop.simulate`][] move them).
Their relative position ``d(s) = (p0 - m0) + s ((p1 - p0) - (m1 - m0))``, ``s`` in ``[0, 1]``, is then a segment,
and the vehicle's disc of radius ``r`` touches the mover at some time of the step exactly where that segment comes
within ``r`` of the mover's shape placed at the origin: a disc of radius ``R`` (within ``r + R`` of the origin), or
an axis-aligned box (a segment and a convex polygon are closest at an endpoint of one or a vertex of the other,
unless they cross). Touching counts (distance ``<= r``), as [`mjrisk.sim.maze.Maze.disc_collides`][] counts a
wall. Movers are described as [`mjrisk.risk.movers.MoverRisk`][] takes them: ``disc`` ``(M,)`` bool and
``sizes`` ``(M, 2)`` (a disc's radius in column 0; a box's half sizes).

[`vehicle_touches`][] is the batched test (closed-loop executions); [`vehicle_touches_one`][] the same on
Python floats for one vehicle, and [`touches_any_one`][] whether it touches any (an env's step, where numpy's
per-call cost would exceed the arithmetic).
"""

from __future__ import annotations

import math

import numpy as np


def _segment_origin_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from the origin to the segments ``a -> b`` (``(..., 2)`` each): ``(...)``."""
    d = b - a
    dd = np.einsum("...i,...i->...", d, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(dd > 0.0, np.clip(-np.einsum("...i,...i->...", a, d) / dd, 0.0, 1.0), 0.0)
    q = a + s[..., None] * d
    return np.hypot(q[..., 0], q[..., 1])


def _point_box_distance(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to the boxes ``[-half, half]`` (``(..., 2)`` each; 0 inside): ``(...)``."""
    out = np.maximum(np.abs(p) - half, 0.0)
    return np.hypot(out[..., 0], out[..., 1])


def _segment_crosses_box(a: np.ndarray, b: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Whether the segments ``a -> b`` meet the boxes ``[-half, half]`` (a slab test): ``(...)`` bool."""
    d = b - a
    lo, hi = np.zeros(a.shape[:-1]), np.ones(a.shape[:-1])
    ok = np.ones(a.shape[:-1], dtype=bool)
    for k in range(2):
        still = np.abs(d[..., k]) < 1e-300
        ok &= ~still | (np.abs(a[..., k]) <= half[..., k])
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (-half[..., k] - a[..., k]) / d[..., k]
            t1 = (half[..., k] - a[..., k]) / d[..., k]
        lo = np.where(still, lo, np.maximum(lo, np.minimum(t0, t1)))
        hi = np.where(still, hi, np.minimum(hi, np.maximum(t0, t1)))
    return ok & (lo <= hi)


def vehicle_touches(p0: np.ndarray, p1: np.ndarray, m0: np.ndarray, m1: np.ndarray, disc: np.ndarray,
                    sizes: np.ndarray, radius: float) -> np.ndarray:
    """Whether the vehicle (``p0 -> p1``, ``(N, 2)``) touches each mover (``m0 -> m1``, ``(N, M, 2)``) during the
    step: ``(N, M)`` bool. ``disc`` ``(M,)``, ``sizes`` ``(M, 2)``, ``radius`` the vehicle's."""
    a = np.asarray(p0, dtype=np.float64)[:, None, :] - m0
    b = np.asarray(p1, dtype=np.float64)[:, None, :] - m1
    sizes = np.asarray(sizes, dtype=np.float64)
    disc = np.asarray(disc, dtype=bool)
    out = np.zeros(a.shape[:2], dtype=bool)
    if disc.any():
        out[:, disc] = _segment_origin_distance(a[:, disc], b[:, disc]) <= radius + sizes[disc, 0]
    box = ~disc
    if box.any():
        half = np.broadcast_to(sizes[box], a[:, box].shape)
        ab, bb = a[:, box], b[:, box]
        near = np.minimum(_point_box_distance(ab, half), _point_box_distance(bb, half))
        corners = [np.stack([sx * half[..., 0], sy * half[..., 1]], axis=-1) for sx in (-1, 1) for sy in (-1, 1)]
        for c in corners:  # a box's corner against the segment: the origin's distance to the shifted segment
            near = np.minimum(near, _segment_origin_distance(ab - c, bb - c))
        out[:, box] = (near <= radius) | _segment_crosses_box(ab, bb, half)
    return out


def vehicle_touches_one(p0: tuple[float, float], p1: tuple[float, float], m0, m1, disc, sizes,
                        radius: float) -> list[bool]:
    """[`vehicle_touches`][] of one vehicle on Python floats: ``m0``, ``m1`` sequences of ``(x, y)``, ``disc`` of
    bools, ``sizes`` of ``(a, b)``; a list of ``M`` bools."""
    out = []
    for (ax, ay), (bx, by), is_disc, (sa, sb) in zip(m0, m1, disc, sizes):
        ax, ay = p0[0] - ax, p0[1] - ay  # the relative segment a -> b
        bx, by = p1[0] - bx, p1[1] - by
        out.append(_origin_distance_one(ax, ay, bx, by) <= radius + sa if is_disc
                   else _touches_box_one(ax, ay, bx, by, sa, sb, radius))
    return out


#: [`touches_any_one`][] rules a mover out without the exact test where the whole relative segment lies farther than
#: its reach plus this along x or y: far more than the few ulps by which the exact test's points can stray from the
#: segment (the map's coordinates are at most `mjrisk.sim.maze.MAX_SIDE`), so the exact test would say no too.
_AXIS_MARGIN = 1e-6


def touch_shapes(disc, sizes, radius: float) -> list[tuple[bool, float, float, float, float]]:
    """The movers as [`touches_any_one`][] takes them: ``(is_disc, a, b, reach_x, reach_y)`` each (``a, b`` as in
    ``sizes``; ``reach_x``, ``reach_y`` how far from a mover's centre along x and y the vehicle's centre can
    touch it, plus `_AXIS_MARGIN`)."""
    out = []
    for is_disc, (a, b) in zip(disc, sizes):
        a, b = float(a), float(b)
        reach_x = radius + a + _AXIS_MARGIN
        out.append((bool(is_disc), a, b, reach_x, reach_x if is_disc else radius + b + _AXIS_MARGIN))
    return out


def touches_any_one(p0: tuple[float, float], p1: tuple[float, float], m0, m1, shapes, radius: float) -> bool:
    """``any(vehicle_touches_one(...))`` of one vehicle, ``m0`` and ``m1`` each mover's ``(x, y, ...)`` before and
    after the step (its first two items are read), ``shapes`` of [`touch_shapes`][]: the same answer, ruling a
    mover out first where the relative segment stays beyond its reach along an axis (every point of it then lies
    there, so no test of [`vehicle_touches_one`][] comes within reach), and stopping at the first touch."""
    px, py, qx, qy = p0[0], p0[1], p1[0], p1[1]
    for a, b, (is_disc, sa, sb, rx, ry) in zip(m0, m1, shapes):
        ax, ay = px - a[0], py - a[1]  # the relative segment a -> b
        bx, by = qx - b[0], qy - b[1]
        if (ax > rx and bx > rx) or (ax < -rx and bx < -rx) or (ay > ry and by > ry) or (ay < -ry and by < -ry):
            continue
        if is_disc:
            if _origin_distance_one(ax, ay, bx, by) <= radius + sa:
                return True
        elif _touches_box_one(ax, ay, bx, by, sa, sb, radius):
            return True
    return False


def _touches_box_one(ax: float, ay: float, bx: float, by: float, sa: float, sb: float, radius: float) -> bool:
    """[`vehicle_touches_one`][] of a box mover of half sizes ``(sa, sb)``, the relative segment ``a -> b``."""
    if math.hypot(ax, ay) - math.hypot(bx - ax, by - ay) > radius + math.hypot(sa, sb):
        return False  # no point of the segment comes within reach of the box's corners
    near = min(math.hypot(max(abs(ax) - sa, 0.0), max(abs(ay) - sb, 0.0)),
               math.hypot(max(abs(bx) - sa, 0.0), max(abs(by) - sb, 0.0)))
    for cx in (-sa, sa):
        for cy in (-sb, sb):
            near = min(near, _origin_distance_one(ax - cx, ay - cy, bx - cx, by - cy))
    return near <= radius or _crosses_box_one(ax, ay, bx, by, sa, sb)


def _origin_distance_one(ax: float, ay: float, bx: float, by: float) -> float:
    dx, dy = bx - ax, by - ay
    dd = dx * dx + dy * dy
    s = 0.0 if dd <= 0.0 else min(max(-(ax * dx + ay * dy) / dd, 0.0), 1.0)
    return math.hypot(ax + s * dx, ay + s * dy)


def _crosses_box_one(ax: float, ay: float, bx: float, by: float, hx: float, hy: float) -> bool:
    lo, hi = 0.0, 1.0
    for a, d, h in ((ax, bx - ax, hx), (ay, by - ay, hy)):
        if abs(d) < 1e-300:
            if abs(a) > h:
                return False
            continue
        t0, t1 = (-h - a) / d, (h - a) / d
        lo, hi = max(lo, min(t0, t1)), min(hi, max(t0, t1))
    return lo <= hi
