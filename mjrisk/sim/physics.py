"""Planar motion with physical walls: one environment step in sub-steps resolved by MuJoCo contacts.

The vehicles are velocity-controlled (kinematic), as in the paper: a step holds a planar velocity for its
duration. [`Mover`][] integrates that in sub-steps of at most [`MAX_SUBSTEP_LENGTH`][] units of
travel. After each sub-step MuJoCo's collision detection (``mj_collision`` on the vehicle's real collision
geom against the wall geoms) reports every penetration with its depth and normal, and the vehicle is pushed
back out along the normal. The tangential part of the
motion is kept, so the vehicle slides along walls; it never ends a sub-step inside a wall, and since a
sub-step travels less than half the thinnest wall (one cell), it cannot tunnel.

Until a wall can first be reached (a lower bound on the time of contact, from one MuJoCo contact query
inside a sweep margin) the motion is exact free flight, ``p + v * t``, without sub-steps: that is what the
sub-steps would compute, and a test checks the two agree. Only the rest of the step is sub-stepped.

Why not ``mj_step`` with soft contacts: keeping penetration under 1 cm at speed 1.4 needs time steps of
about 2.5 ms (400 per environment step, ~0.7 ms of compute near walls), which would make these envs an
order of magnitude slower than Gymnasium-Robotics' PointMaze. A test checks that these sub-steps agree with
that ``mj_step`` reference (velocity actuators, soft frictionless contacts) within 2 cm.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjrisk.sim.maze import CORNER_SEAL
from mjrisk.sim.scene import Scene

#: The longest distance one sub-step may travel (well under half a cell, so no wall can be tunnelled).
MAX_SUBSTEP_LENGTH = 0.2
#: Push-out passes per sub-step (two walls meeting at a corner need two).
PUSH_OUT_PASSES = 3


class Mover:
    """Moves one vehicle of a [`Scene`][mjrisk.sim.scene.Scene] through its walls, in a private ``MjData``.

    The hot path works on Python floats: a step makes one to a few dozen MuJoCo queries, and numpy's
    per-call overhead on 2-vectors would cost more than the queries themselves.
    """

    def __init__(self, scene: Scene, data: mujoco.MjData | None = None):
        self.scene = scene
        self.model = scene.model
        self.data = data if data is not None else mujoco.MjData(scene.model)
        self._adr = scene.qpos_x
        self._geom = scene.vehicle_geom
        self._body = int(self.model.geom_bodyid[self._geom])
        self._walls = frozenset(int(g) for g in scene.wall_geoms)
        # Persistent views into MuJoCo's buffers (attribute access creates a new view each time).
        self._qpos = self.data.qpos
        self._geom_margin = self.model.geom_margin
        self._body_margin = self.model.body_margin
        self._blocked = _BlockedCells(scene.maze.walls)
        self._boxes = [(b.x0, b.y0, b.x1, b.y1)
                       for b in scene.maze.wall_boxes() + list(scene.maze.boundary_boxes().values())]
        self._radius = scene.radius
        # Corner seals reach into free cells, which the cell table does not know: widen its test by their size.
        self._reach = scene.radius + 1e-9 + (CORNER_SEAL if scene.maze.seal_boxes() else 0.0)
        assert MAX_SUBSTEP_LENGTH <= CORNER_SEAL, "a sub-step must not outrun the corner seals"

    # ------------------------------------------------------------------ MuJoCo queries
    def _contacts(self, x: float, y: float, margin: float) -> list[tuple[float, float, float]]:
        """Contacts of the vehicle at ``(x, y)`` with walls closer than ``margin``: ``(dist, nx, ny)`` each,
        the normal pointing from the wall to the vehicle (``dist < 0``: penetration depth)."""
        m, d = self.model, self.data
        self._qpos[self._adr] = x
        self._qpos[self._adr + 1] = y
        # The broadphase reads the body's margin, the narrowphase the geom's: set both.
        self._geom_margin[self._geom] = margin
        self._body_margin[self._body] = margin
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        n = d.ncon
        if n == 0:
            return []
        con = d.contact
        out = []
        vehicle, walls = self._geom, self._walls
        for (g0, g1), dist, frame in zip(con.geom.tolist(), con.dist.tolist(), con.frame.tolist()):
            # MuJoCo's normal (frame[0:3]) points from geom[0] to geom[1].
            if g1 == vehicle and g0 in walls:
                out.append((dist, frame[0], frame[1]))
            elif g0 == vehicle and g1 in walls:
                out.append((dist, -frame[0], -frame[1]))
        return out

    def touching(self, pos: np.ndarray) -> bool:
        """Whether the vehicle's collision geom at ``pos`` touches a wall."""
        contacts = self._contacts(float(pos[0]), float(pos[1]), 0.0)
        self._reset_margin()
        return any(c[0] <= 0.0 for c in contacts)

    # ------------------------------------------------------------------ motion
    def move(self, pos: np.ndarray, velocity: np.ndarray, duration: float = 1.0) -> tuple[np.ndarray, bool]:
        """Hold ``velocity`` for ``duration`` seconds from ``pos``; return the new position and whether the
        vehicle touched a wall on the way. Leaves ``data`` at the new position (kinematics computed)."""
        x, y, touched = self.move_xy(float(pos[0]), float(pos[1]), float(velocity[0]), float(velocity[1]), duration)
        return np.array([x, y]), touched

    def move_xy(self, x: float, y: float, vx: float, vy: float, duration: float = 1.0) -> tuple[float, float, bool]:
        """[`move`][] on plain floats: returns ``(x, y, touched)``."""
        travel = math.hypot(vx, vy) * duration
        if travel == 0.0:
            return self._finish(x, y, self.touching((x, y)))
        x1, y1 = x + vx * duration, y + vy * duration
        reach = self._reach
        if self._blocked.box_is_free(min(x, x1) - reach, min(y, y1) - reach, max(x, x1) + reach, max(y, y1) + reach):
            return self._finish(x1, y1, False)  # no wall cell anywhere near the sweep
        t_free = self._time_to_contact(x, y, vx, vy, travel)
        if t_free >= duration:  # no contact ahead; a disc resting against a wall as it leaves still touches it
            return self._finish(x1, y1, self._segment_touches(x, y, x1, y1))
        # Exact free flight up to the earliest possible contact, then sub-steps for the rest.
        x_start, y_start = x, y
        x, y = x + vx * t_free, y + vy * t_free
        rest = duration - t_free
        n_sub = max(1, math.ceil(rest * travel / duration / MAX_SUBSTEP_LENGTH - 1e-9))
        sx, sy = vx * rest / n_sub, vy * rest / n_sub
        touched = False
        for _ in range(n_sub):
            x, y = x + sx, y + sy
            x, y, hit = self._push_out(x, y)
            touched = touched or hit
        if not touched:  # the motion was one straight line: did the disc graze a corner between sub-steps?
            touched = self._segment_touches(x_start, y_start, x, y)
        return self._finish(x, y, touched)

    def _segment_touches(self, px: float, py: float, qx: float, qy: float) -> bool:
        """Whether the disc moving straight from ``p`` to ``q`` comes within its radius of a wall box: the
        exact swept test ([`mjrisk.risk.swept.segments_touch_walls`][]), on the boxes near the motion only."""
        r = self._radius
        lo_x, hi_x, lo_y, hi_y = min(px, qx) - r, max(px, qx) + r, min(py, qy) - r, max(py, qy) + r
        for x0, y0, x1, y1 in self._boxes:
            if x1 < lo_x or x0 > hi_x or y1 < lo_y or y0 > hi_y:
                continue
            if _segment_box_distance(px, py, qx, qy, x0, y0, x1, y1) <= r:
                return True
        return False

    def _push_out(self, x: float, y: float) -> tuple[float, float, bool]:
        """Move ``(x, y)`` out of every wall it penetrates, along the contact normals; report whether it touched.

        One query with a margin returns the walls nearby too. The distance to a convex wall is a convex function
        of position, so after a push ``delta`` each nearby wall's distance is at least ``dist + n . delta``; when
        every such bound is non-negative the vehicle is free and no second query is needed. Walls outside the
        margin cannot be reached by a push shorter than the margin (distances are 1-Lipschitz).
        """
        contacts = self._contacts(x, y, MAX_SUBSTEP_LENGTH)
        touched = False
        for _ in range(PUSH_OUT_PASSES):
            if not contacts:
                break
            dist, nx, ny = min(contacts)
            if dist > 0.0:
                break
            touched = True
            if dist == 0.0:
                break
            px, py = -dist * nx, -dist * ny
            x, y = x + px, y + py
            if -dist > MAX_SUBSTEP_LENGTH:
                contacts = self._contacts(x, y, MAX_SUBSTEP_LENGTH)
                continue
            bounds = [(d + px * mx + py * my, mx, my) for d, mx, my in contacts]
            if min(bounds)[0] >= -1e-12:
                break
            contacts = self._contacts(x, y, MAX_SUBSTEP_LENGTH)  # a corner: ask MuJoCo again
        return x, y, touched

    def _time_to_contact(self, x: float, y: float, vx: float, vy: float, travel: float) -> float:
        """A lower bound on the time until the vehicle, moving from ``(x, y)`` at ``(vx, vy)``, first touches a
        wall (``inf`` if no wall lies within ``travel``).

        For convex walls the distance along a straight motion is a convex function of time, so
        ``dist / approach_speed`` (with MuJoCo's contact normal as the distance gradient) never
        overestimates the time of first contact with each wall.
        """
        best = math.inf
        for dist, nx, ny in self._contacts(x, y, travel):
            if dist <= 0.0:
                return 0.0
            approach = -(nx * vx + ny * vy)
            if approach > 0.0:
                best = min(best, dist / approach)
        return best

    def _reset_margin(self) -> None:
        self._geom_margin[self._geom] = 0.0
        self._body_margin[self._body] = 0.0

    def _finish(self, x: float, y: float, touched: bool) -> tuple[float, float, bool]:
        self._reset_margin()
        self._qpos[self._adr] = x
        self._qpos[self._adr + 1] = y
        mujoco.mj_kinematics(self.model, self.data)
        return x, y, touched

    def set_yaw(self, yaw: float) -> None:
        self._qpos[self._adr + 2] = yaw


def _segment_box_distance(px: float, py: float, qx: float, qy: float, x0: float, y0: float, x1: float,
                          y1: float) -> float:
    """The distance between the segment ``p -> q`` and the box ``[x0, x1] x [y0, y1]`` (0 where they meet).

    The scalar coding of [`mjrisk.risk.swept.segment_wall_distance`][] for the mover's per-step hot path (numpy on
    one segment costs more than the test); a test holds the two to the same values."""
    dx, dy = qx - px, qy - py
    t_lo, t_hi = 0.0, 1.0  # clip the segment to the box (Liang-Barsky): any part left means they meet
    for d, p, lo, hi in ((dx, px, x0, x1), (dy, py, y0, y1)):
        if d == 0.0:
            if p < lo or p > hi:
                t_lo, t_hi = 1.0, 0.0
                break
        else:
            a, b = (lo - p) / d, (hi - p) / d
            t_lo, t_hi = max(t_lo, min(a, b)), min(t_hi, max(a, b))
    if t_lo <= t_hi:
        return 0.0

    def point_box(x: float, y: float) -> float:
        return math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1))

    best = min(point_box(px, py), point_box(qx, qy))
    length2 = dx * dx + dy * dy
    if length2 > 0.0:
        for cx, cy in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
            t = min(max(((cx - px) * dx + (cy - py) * dy) / length2, 0.0), 1.0)
            best = min(best, math.hypot(px + t * dx - cx, py + t * dy - cy))
    return best


class _BlockedCells:
    """O(1) test whether an axis-aligned box overlaps any wall cell or leaves the map (a summed-area table).

    Only a shortcut: when it says free, no wall can be touched and MuJoCo need not be asked.
    """

    def __init__(self, walls: np.ndarray):
        h, w = walls.shape
        padded = np.ones((h + 2, w + 2), dtype=np.int64)  # the outside counts as wall
        padded[1:-1, 1:-1] = walls
        table = np.zeros((h + 3, w + 3), dtype=np.int64)
        table[1:, 1:] = padded.cumsum(0).cumsum(1)
        self._table = table.tolist()
        self._h, self._w = h, w

    def box_is_free(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        if x0 <= 0.0 or y0 <= 0.0 or x1 >= self._h or y1 >= self._w:
            return False
        # Cells i0..i1, j0..j1 overlap the box (closed: touching a wall cell's edge counts as blocked).
        i0, i1, j0, j1 = int(x0) + 1, int(x1) + 1, int(y0) + 1, int(y1) + 1
        t = self._table
        return t[i1 + 1][j1 + 1] - t[i0][j1 + 1] - t[i1 + 1][j0] + t[i0][j0] == 0
