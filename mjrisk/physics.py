"""Planar motion with physical walls: one environment step in sub-steps resolved by MuJoCo contacts.

The vehicles are velocity-controlled (kinematic), as in the paper: a step holds a planar velocity for its
duration. :class:`Mover` integrates that in sub-steps of at most :data:`mjrisk.scene.SUBSTEP` seconds and
at most :data:`MAX_SUBSTEP_LENGTH` units of travel. After each sub-step MuJoCo's collision detection
(``mj_collision`` on the vehicle's real collision geom against the wall geoms) reports every penetration
with its depth and normal, and the vehicle is pushed back out along the normal. The tangential part of the
motion is kept, so the vehicle slides along walls; it never ends a sub-step inside a wall, and since a
sub-step travels less than half the thinnest wall (one cell), it cannot tunnel.

Until a wall can first be reached (a lower bound on the time of contact, from one MuJoCo contact query
inside a sweep margin) the motion is exact free flight, ``p + v * t``, without sub-steps: that is what the
sub-steps would compute, and a test checks the two agree. Only the rest of the step is sub-stepped.

Why not ``mj_step`` with soft contacts: keeping penetration under 1 cm at speed 1.4 needs time steps of
about 2.5 ms (400 per environment step, ~0.7 ms of compute near walls), which would make these envs an
order of magnitude slower than Gymnasium-Robotics' PointMaze.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjrisk.scene import SUBSTEP, Scene

#: The longest distance one sub-step may travel (well under half a cell, so no wall can be tunnelled).
MAX_SUBSTEP_LENGTH = 0.2
#: Push-out passes per sub-step (two walls meeting at a corner need two).
PUSH_OUT_PASSES = 3


class Mover:
    """Moves one vehicle of a :class:`~mjrisk.scene.Scene` through its walls, in a private ``MjData``."""

    def __init__(self, scene: Scene, data: mujoco.MjData | None = None):
        self.scene = scene
        self.model = scene.model
        self.data = data if data is not None else mujoco.MjData(scene.model)
        self._adr = scene.qpos_x
        self._geom = scene.vehicle_geom
        self._body = int(self.model.geom_bodyid[self._geom])
        self._walls = np.zeros(self.model.ngeom, dtype=bool)
        self._walls[scene.wall_geoms] = True

    # ------------------------------------------------------------------ MuJoCo queries
    def _contacts(self, pos: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """Contacts of the vehicle at ``pos`` with walls within ``margin``: (dist (n,), normal (n, 2))."""
        m, d = self.model, self.data
        d.qpos[self._adr:self._adr + 2] = pos
        # The broadphase reads the body's margin, the narrowphase the geom's: set both.
        m.geom_margin[self._geom] = margin
        m.body_margin[self._body] = margin
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        n = d.ncon
        if n == 0:
            return _EMPTY, _EMPTY2
        con = d.contact
        geom = con.geom[:n]
        normal = con.frame[:n, :2].copy()
        # MuJoCo's normal points from geom[0] to geom[1]; make it point from the wall to the vehicle.
        flip = geom[:, 0] == self._geom
        normal[flip] *= -1.0
        keep = self._walls[np.where(flip, geom[:, 1], geom[:, 0])]
        return con.dist[:n][keep], normal[keep]

    def touching(self, pos: np.ndarray) -> bool:
        """Whether the vehicle's collision geom at ``pos`` touches a wall."""
        dist, _ = self._contacts(np.asarray(pos, dtype=np.float64), 0.0)
        return bool(len(dist) and dist.min() <= 0.0)

    # ------------------------------------------------------------------ motion
    def move(self, pos: np.ndarray, velocity: np.ndarray, duration: float = 1.0) -> tuple[np.ndarray, bool]:
        """Hold ``velocity`` for ``duration`` seconds from ``pos``; return the new position and whether the
        vehicle touched a wall on the way. Leaves ``data`` at the new position (kinematics computed)."""
        p = np.array(pos, dtype=np.float64)
        v = np.asarray(velocity, dtype=np.float64)
        travel = math.hypot(v[0], v[1]) * duration
        if travel == 0.0:
            return self._finish(p, self.touching(p))
        t_free = self._time_to_contact(p, v, travel)
        if t_free >= duration:
            return self._finish(p + v * duration, False)
        # Exact free flight up to the earliest possible contact, then sub-steps for the rest.
        p += v * t_free
        rest = duration - t_free
        n_sub = max(math.ceil(rest / SUBSTEP - 1e-9), math.ceil(rest * travel / duration / MAX_SUBSTEP_LENGTH))
        step = v * (rest / n_sub)
        touched = False
        for _ in range(n_sub):
            p += step
            for _ in range(PUSH_OUT_PASSES):
                dist, normal = self._contacts(p, 0.0)
                if len(dist) == 0:
                    break
                touched = True
                deepest = int(np.argmin(dist))
                if dist[deepest] >= 0.0:
                    break
                # Push out of the deepest wall; the next pass sees what is left (a corner's second wall).
                p -= dist[deepest] * normal[deepest]
        return self._finish(p, touched)

    def _time_to_contact(self, p: np.ndarray, v: np.ndarray, travel: float) -> float:
        """A lower bound on the time until the vehicle, moving from ``p`` at ``v``, first touches a wall
        (``inf`` if no wall lies within ``travel``).

        For convex walls the distance along a straight motion is a convex function of time, so
        ``dist / approach_speed`` (with MuJoCo's contact normal as the distance gradient) never
        overestimates the time of first contact with each wall.
        """
        dist, normal = self._contacts(p, travel)
        if len(dist) == 0:
            return math.inf
        if dist.min() <= 0.0:
            return 0.0
        approach = -(normal @ v)
        hitting = approach > 0.0
        if not hitting.any():
            return math.inf
        return float(np.min(dist[hitting] / approach[hitting]))

    def _finish(self, p: np.ndarray, touched: bool) -> tuple[np.ndarray, bool]:
        d = self.data
        self.model.geom_margin[self._geom] = 0.0
        self.model.body_margin[self._body] = 0.0
        d.qpos[self._adr:self._adr + 2] = p
        mujoco.mj_kinematics(self.model, d)
        return p, touched

    def set_yaw(self, yaw: float) -> None:
        self.data.qpos[self._adr + 2] = yaw


_EMPTY = np.zeros(0)
_EMPTY2 = np.zeros((0, 2))
