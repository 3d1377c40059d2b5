"""Scenes that change map without a compile: one compiled model whose wall boxes are rewritten per map.

A map drawn per episode (``mjrisk/RandomMaze-*``) would otherwise cost a new ``MjSpec``, a compile and a new
``MjData`` at every reset (about 1.5 ms of a 3.5 ms reset, measured). [`SlotScenes`][] compiles once the scene
`mjrisk.sim.scene.build_spec` makes of a map with no interior walls, plus ``capacity`` box geoms
(``wall_0``, ``wall_1``, ...: the *slots*), and keeps one ``MjData`` for it. `SlotScenes.scene` writes a map's
wall boxes ([`wall_boxes`][mjrisk.sim.maze.Maze.wall_boxes]) into the first slots (position, size, bounding sphere and
box, collision bits) and parks the rest below the floor with no collision bits. What depends on the map's shape
(the boundary boxes, the floor and its texture repeat, the camera and the light, the model's extent) is copied from
a scene of that shape compiled once without walls (a few numbers kept per shape; the model itself is dropped).

What MuJoCo computes from those fields at run time is what a compiled scene of the map has: the broadphase builds
body bounds from ``geom_aabb`` / ``geom_rbound`` each call, ``mj_kinematics`` places every geom, ray casts and the
renderer read the same fields. The one structure built at compile time, the world body's bounding-volume tree,
would be stale, so this model runs with the midphase off (all pairs of the vehicle's body against the world's, a
few dozen boxes), and the tree's root box (which ray casts test first) is made to hold any map. A test holds
contacts, ray readings, whole rollouts and rendered frames equal to those of
`create`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjrisk.sim.maze import Maze
from mjrisk.sim.scene import DEFAULT_RADIUS, WALL_HEIGHT, Scene, build_spec, mover_mocap_ids

#: Slots compiled at first (doubled, with a new compile, when a map has more wall boxes).
MIN_CAPACITY = 32
#: A parked slot: a speck this far below the floor, colliding with nothing, hit by no ray above the floor.
_PARK_DEPTH = 10.0
_PARK_SIZE = 1e-3
#: The half-size of the world body's bounding box: beyond any map (`MAX_SIDE`).
_WORLD_BOUND = 1e3
#: The world geoms whose placement depends on the map's shape (copied from a compiled scene of that shape).
_SHAPED_GEOMS = ("floor", "boundary_xlo", "boundary_xhi", "boundary_ylo", "boundary_yhi")
#: The camera's, the light's and the materials' fields that do (the same cameras, lights and materials in both).
_SHAPED_ARRAYS = ("cam_pos", "cam_pos0", "cam_poscom0", "light_pos", "light_pos0", "light_poscom0", "light_dir",
                  "light_dir0", "mat_texrepeat")


def _empty(shape: tuple[int, int]) -> Maze:
    h, w = shape
    return Maze(name="slots", walls=np.zeros(shape, dtype=bool), start=(0.5, 0.5), goal=(h - 0.5, w - 0.5))


class _Shape:
    """What a map's shape sets in a scene, read from the scene of that shape compiled without walls."""

    def __init__(self, model: mujoco.MjModel):
        geoms = [model.geom(name).id for name in _SHAPED_GEOMS]
        self.geom = {field: getattr(model, field)[geoms].copy()
                     for field in ("geom_pos", "geom_size", "geom_aabb", "geom_rbound")}
        self.arrays = {field: getattr(model, field).copy() for field in _SHAPED_ARRAYS}
        self.extent, self.center = float(model.stat.extent), model.stat.center.copy()

    def write(self, model: mujoco.MjModel, geoms: list[int]) -> None:
        for field, values in self.geom.items():
            getattr(model, field)[geoms] = values
        for field, values in self.arrays.items():
            getattr(model, field)[:] = values
        model.stat.extent = self.extent
        model.stat.center[:] = self.center


class SlotScenes:
    """Scenes of one vehicle for maps of any shape, from one compiled model (see the module's docstring).

    The scenes this returns share that model and its ``MjData``: the latest one is the live one (an environment
    holds one map at a time). `scene` returns the scene and the ``MjData`` to move in.
    """

    def __init__(self, vehicle: str = "point", *, radius: float = DEFAULT_RADIUS, goal_radius: float | None = None,
                 max_shapes: int = 256, movers: tuple = ()):
        self.vehicle, self.radius, self.goal_radius = vehicle, float(radius), goal_radius
        self.movers = tuple(movers)  # the shapes of the movers' mocap bodies (mjrisk.sim.scene.add_movers)
        self.max_shapes = max_shapes
        self._shapes: dict[tuple[int, int], _Shape] = {}
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.capacity = 0
        self._shape: tuple[int, int] | None = None  # the shape the model holds now
        self._used = 0  # slots the current map uses

    def _compile(self, shape: tuple[int, int], capacity: int) -> None:
        h, w = shape
        spec = build_spec(_empty(shape), self.vehicle, radius=self.radius, goal_radius=self.goal_radius,
                          movers=self.movers)
        for k in range(capacity):
            geom = spec.worldbody.add_geom(
                name=f"wall_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[_PARK_SIZE] * 3,
                pos=[0.5 * h, 0.5 * w, -_PARK_DEPTH], contype=0, conaffinity=0, condim=1)
            geom.material = "wall"
        self.model = model = spec.compile()
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE  # the world's tree is built for no walls
        # Ray casts skip a body whose bounding sphere (its tree's root box) the ray misses: make the world's hold
        # any map, as a compiled scene's holds its own.
        model.bvh_aabb[model.body_bvhadr[0]] = (0.0, 0.0, 0.0, _WORLD_BOUND, _WORLD_BOUND, _WORLD_BOUND)
        self.data = mujoco.MjData(model)
        ids = [model.geom(f"wall_{k}").id for k in range(capacity)]
        if ids != list(range(ids[0], ids[0] + capacity)):
            raise AssertionError("wall slots must be contiguous geom ids")  # how MjSpec orders a body's geoms
        self._first, self.capacity = ids[0], capacity
        self._shaped_geoms = [model.geom(name).id for name in _SHAPED_GEOMS]
        self._boundary = self._shaped_geoms[1:]
        self._sites = tuple(model.site(name).id for name in ("start", "goal", "goal_center"))
        # Persistent views of the fields a map writes (each attribute access makes a new one).
        self._views = (model.geom_pos, model.geom_size, model.geom_aabb, model.geom_rbound, model.geom_contype,
                       model.geom_conaffinity)
        self._site_pos = model.site_pos
        self._vehicle_geom = model.geom("vehicle/collision").id
        self._qpos_x = int(model.joint("vehicle/x").qposadr[0])
        self._mover_mocap = mover_mocap_ids(model, len(self.movers))
        self._shape, self._used = None, 0  # scene() writes the shape's fields (the compile's own extent counts
        #                                     the parked slots)

    def _shape_of(self, shape: tuple[int, int]) -> _Shape:
        known = self._shapes.get(shape)
        if known is None:
            if len(self._shapes) >= self.max_shapes:
                self._shapes.pop(next(iter(self._shapes)))  # the oldest shape
            empty = build_spec(_empty(shape), self.vehicle, radius=self.radius, goal_radius=self.goal_radius)
            known = self._shapes[shape] = _Shape(empty.compile())
        return known

    def scene(self, maze: Maze) -> tuple[Scene, mujoco.MjData]:
        shape = (int(maze.shape[0]), int(maze.shape[1]))
        boxes = maze.wall_array()  # (K, 4): x0, y0, x1, y1
        n = len(boxes)
        if self.model is None or n > self.capacity:
            capacity = max(MIN_CAPACITY, self.capacity)
            while capacity < n:
                capacity *= 2
            self._compile(shape, capacity)
        m, lo = self.model, self._first
        if shape != self._shape:
            self._shape_of(shape).write(m, self._shaped_geoms)
            self._shape = shape
        half_h = 0.5 * WALL_HEIGHT
        pos, size, aabb, rbound, contype, conaffinity = self._views
        used = slice(lo, lo + n)
        half = 0.5 * (boxes[:, 2:] - boxes[:, :2])
        pos[used, :2] = 0.5 * (boxes[:, :2] + boxes[:, 2:])
        pos[used, 2] = half_h
        size[used, :2] = half
        size[used, 2] = half_h
        aabb[used, :3] = 0.0
        aabb[used, 3:5] = half
        aabb[used, 5] = half_h
        rbound[used] = np.sqrt(half[:, 0] ** 2 + half[:, 1] ** 2 + half_h ** 2)
        if n > self._used:  # slots parked until now
            contype[lo + self._used:lo + n] = 1
            conaffinity[lo + self._used:lo + n] = 1
        elif n < self._used:  # park the slots the previous map used and this one does not
            parked = slice(lo + n, lo + self._used)
            pos[parked] = (0.5 * shape[0], 0.5 * shape[1], -_PARK_DEPTH)
            size[parked] = _PARK_SIZE
            aabb[parked, :3] = 0.0
            aabb[parked, 3:] = _PARK_SIZE
            rbound[parked] = math.sqrt(3.0) * _PARK_SIZE
            contype[parked] = 0
            conaffinity[parked] = 0
        self._used = n
        start, goal, goal_center = self._sites
        self._site_pos[start, :2] = maze.start
        self._site_pos[goal, :2] = maze.goal
        self._site_pos[goal_center, :2] = maze.goal
        mujoco.mj_resetData(m, self.data)
        mujoco.mj_kinematics(m, self.data)
        walls = np.concatenate([np.arange(lo, lo + n), self._boundary]).astype(np.int64)
        scene = Scene(maze=maze, vehicle=self.vehicle, radius=self.radius, model=m, wall_geoms=walls,
                      vehicle_geom=self._vehicle_geom, qpos_x=self._qpos_x, mover_mocap=self._mover_mocap)
        return scene, self.data
