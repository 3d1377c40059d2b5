"""Scenes that change map without a compile: one compiled model per map shape, its wall boxes rewritten per map.

A map drawn per episode (``mjrisk/RandomMaze-*``) would otherwise cost a new ``MjSpec``, a compile and a new
``MjData`` at every reset (about 1.5 ms of a 3.5 ms reset, measured). :class:`SlotScenes` compiles, once per shape
``(rows, cols)``, the scene :func:`mjrisk.sim.scene.build_spec` makes of that shape with no interior walls, plus
``capacity`` box geoms (``wall_0``, ``wall_1``, ...: the *slots*). :meth:`SlotScenes.scene` writes a map's wall
boxes (:meth:`~mjrisk.sim.maze.Maze.wall_boxes`) into the first slots (position, size, bounding sphere and box,
collision bits) and parks the rest below the floor with no collision bits.

What MuJoCo computes from those fields at run time is what a compiled scene of the map has: the broadphase builds
body bounds from ``geom_aabb`` / ``geom_rbound`` each call, ``mj_kinematics`` places every geom, ray casts read the
same fields. The one structure built at compile time, the world body's bounding-volume tree, would be stale, so
these models run with the midphase off (all pairs of the vehicle's body against the world's, a few dozen boxes).
A test holds contacts, ray readings and whole rollouts equal to those of :class:`~mjrisk.sim.scene.Scene.create`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjrisk.sim.maze import Maze
from mjrisk.sim.scene import DEFAULT_RADIUS, WALL_HEIGHT, Scene, build_spec

#: Slots compiled at first for a shape (grown by doubling when a map has more wall boxes).
MIN_CAPACITY = 32
#: A parked slot: a speck this far below the floor, colliding with nothing, hit by no ray above the floor.
_PARK_DEPTH = 10.0
_PARK_SIZE = 1e-3


class _Shaped:
    """The compiled model of one shape, its data, and where its slots are."""

    def __init__(self, shape: tuple[int, int], capacity: int, vehicle: str, radius: float,
                 goal_radius: float | None):
        h, w = shape
        empty = Maze(name="slots", walls=np.zeros(shape, dtype=bool), start=(0.5, 0.5), goal=(h - 0.5, w - 0.5))
        spec = build_spec(empty, vehicle, radius=radius, goal_radius=goal_radius)
        for k in range(capacity):
            geom = spec.worldbody.add_geom(
                name=f"wall_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[_PARK_SIZE] * 3,
                pos=[0.5 * h, 0.5 * w, -_PARK_DEPTH], contype=0, conaffinity=0, condim=1)
            geom.material = "wall"
        self.model = model = spec.compile()
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE  # the world's tree is built for no walls
        self.data = mujoco.MjData(model)
        ids = [model.geom(f"wall_{k}").id for k in range(capacity)]
        if ids != list(range(ids[0], ids[0] + capacity)):
            raise AssertionError("wall slots must be contiguous geom ids")  # how MjSpec orders a body's geoms
        self.first, self.capacity = ids[0], capacity
        self.boundary = [model.geom(f"boundary_{s}").id for s in ("xlo", "xhi", "ylo", "yhi")]
        self.used = 0
        self.sites = tuple(model.site(name).id for name in ("start", "goal", "goal_center"))
        self.template = Scene(maze=empty, vehicle=vehicle, radius=float(radius), model=model,
                              wall_geoms=np.array(self.boundary, dtype=np.int64),
                              vehicle_geom=model.geom("vehicle/collision").id,
                              qpos_x=int(model.joint("vehicle/x").qposadr[0]))

    def assign(self, maze: Maze) -> Scene:
        m, lo = self.model, self.first
        boxes = maze.wall_array()  # (K, 4): x0, y0, x1, y1
        n, half_h = len(boxes), 0.5 * WALL_HEIGHT
        used = slice(lo, lo + n)
        m.geom_pos[used] = np.stack([0.5 * (boxes[:, 0] + boxes[:, 2]), 0.5 * (boxes[:, 1] + boxes[:, 3]),
                                     np.full(n, half_h)], axis=1)
        size = np.stack([0.5 * (boxes[:, 2] - boxes[:, 0]), 0.5 * (boxes[:, 3] - boxes[:, 1]), np.full(n, half_h)],
                        axis=1)
        m.geom_size[used] = size
        m.geom_aabb[used, :3] = 0.0
        m.geom_aabb[used, 3:] = size
        m.geom_rbound[used] = np.sqrt((size ** 2).sum(axis=1))
        m.geom_contype[used] = 1
        m.geom_conaffinity[used] = 1
        if n < self.used:  # park the slots the previous map used and this one does not
            parked = slice(lo + n, lo + self.used)
            m.geom_pos[parked] = (0.5 * maze.shape[0], 0.5 * maze.shape[1], -_PARK_DEPTH)
            m.geom_size[parked] = _PARK_SIZE
            m.geom_aabb[parked, :3] = 0.0
            m.geom_aabb[parked, 3:] = _PARK_SIZE
            m.geom_rbound[parked] = math.sqrt(3.0) * _PARK_SIZE
            m.geom_contype[parked] = 0
            m.geom_conaffinity[parked] = 0
        self.used = n
        start, goal, goal_center = self.sites
        m.site_pos[start, :2] = maze.start
        m.site_pos[goal, :2] = maze.goal
        m.site_pos[goal_center, :2] = maze.goal
        mujoco.mj_resetData(m, self.data)
        mujoco.mj_kinematics(m, self.data)
        walls = np.concatenate([np.arange(lo, lo + n), self.boundary]).astype(np.int64)
        return Scene(maze=maze, vehicle=self.template.vehicle, radius=self.template.radius, model=m,
                     wall_geoms=walls, vehicle_geom=self.template.vehicle_geom, qpos_x=self.template.qpos_x)


class SlotScenes:
    """Scenes of one vehicle for maps of any shape, each shape compiled once (see the module's docstring).

    The model of a shape is shared by the scenes this returns for that shape: the latest one is the live one
    (an environment holds one map at a time). :meth:`scene` returns the scene and the ``MjData`` to move in.
    """

    def __init__(self, vehicle: str = "point", *, radius: float = DEFAULT_RADIUS, goal_radius: float | None = None,
                 max_shapes: int = 64):
        self.vehicle, self.radius, self.goal_radius = vehicle, float(radius), goal_radius
        self.max_shapes = max_shapes
        self._shapes: dict[tuple[int, int], _Shaped] = {}

    def scene(self, maze: Maze) -> tuple[Scene, mujoco.MjData]:
        shape = tuple(int(s) for s in maze.shape)
        need = len(maze.wall_array())
        shaped = self._shapes.get(shape)
        if shaped is None or shaped.capacity < need:
            capacity = MIN_CAPACITY if shaped is None else shaped.capacity
            while capacity < need:
                capacity *= 2
            if shaped is None and len(self._shapes) >= self.max_shapes:
                self._shapes.pop(next(iter(self._shapes)))  # the oldest shape
            shaped = self._shapes[shape] = _Shaped(shape, capacity, self.vehicle, self.radius, self.goal_radius)
        return shaped.assign(maze), shaped.data
