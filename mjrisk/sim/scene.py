"""MJCF scenes built in memory with MjSpec: a maze's walls, floor, lights, a top-down camera, start and goal
sites, and a vehicle attached under the prefix ``vehicle/``.

The shipped files in ``assets/xml/`` are what [`build_spec`][] writes (``python -m mjrisk.sim.scene`` rewrites
them); a test keeps the two equal.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

import mujoco
import numpy as np

from mjrisk._io import atomic_write_text, is_number
from mjrisk.sim.maze import MAPS, Box, Maze, get_maze
from mjrisk.sim.movers import Box as MoverBox
from mjrisk.sim.movers import Disc, Shape

VEHICLES = ("point", "dubins")
#: Movers are drawn this tall (below the walls' tops: a wall hides nothing behind it from the camera), and parked
#: this far outside the map until placed.
MOVER_HEIGHT = 0.8
MOVER_PARK = 1000.0
MOVER_RGBA = [0.55, 0.3, 0.8, 1.0]
DEFAULT_RADIUS = 0.1
#: The smallest vehicle radius (map units): below it MuJoCo's mass and inertia of the vehicle vanish.
MIN_RADIUS = 0.01
WALL_HEIGHT = 1.0
VEHICLE_PREFIX = "vehicle/"
#: Nominal sub-step of one environment step (see [`mjrisk.sim.physics`][]); also the MJCF timestep.
SUBSTEP = 0.1


@functools.cache
def assets_dir() -> Path:
    """The folder of the shipped MJCF files (inside the installed package, or the source checkout)."""
    package = Path(__file__).resolve().parents[1]  # mjrisk/
    packaged = package / "assets" / "xml"
    if packaged.is_dir():
        return packaged
    return package.parent / "assets" / "xml"


def scene_filename(maze_name: str, vehicle: str) -> str:
    snake = "".join("_" + c.lower() if c.isupper() else c for c in maze_name).lstrip("_")
    return f"{snake}_{vehicle}.xml"


def _check_vehicle(vehicle: str, radius: float) -> None:
    if vehicle not in VEHICLES:
        raise ValueError(f"unknown vehicle {vehicle!r}; choose one of {', '.join(VEHICLES)}")
    if not (is_number(radius) and MIN_RADIUS <= radius < 0.5 * WALL_HEIGHT):
        raise ValueError(f"radius must be a number in [{MIN_RADIUS:g}, {0.5 * WALL_HEIGHT:g}) (map units; a smaller "
                         f"disc has no mass MuJoCo can move), got {radius!r}")


def vehicle_spec(vehicle: str, radius: float = DEFAULT_RADIUS) -> mujoco.MjSpec:
    """The vehicle fragment from ``assets/xml/{vehicle}.xml``, scaled so its collision sphere has ``radius``."""
    _check_vehicle(vehicle, radius)
    spec = mujoco.MjSpec.from_file(str(assets_dir() / f"{vehicle}.xml"))
    scale = radius / DEFAULT_RADIUS
    if scale != 1.0:
        for geom in spec.geoms:
            geom.size = np.asarray(geom.size) * scale
            geom.pos = np.asarray(geom.pos) * scale
    return spec


def add_walls(spec: mujoco.MjSpec, maze: Maze, *, height: float = WALL_HEIGHT, material: str | None = None,
              contype: int = 1, conaffinity: int = 1) -> list[str]:
    """Add the maze's wall boxes (``wall_k``) and boundary boxes (``boundary_<side>``) to the world body."""
    named: list[tuple[str, Box]] = [(f"wall_{k}", b) for k, b in enumerate(maze.wall_boxes())]
    named += [(f"boundary_{side}", b) for side, b in maze.boundary_boxes().items()]
    for name, b in named:
        (cx, cy), (hx, hy) = b.center, b.half_size
        geom = spec.worldbody.add_geom(
            name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, 0.5 * height], pos=[cx, cy, 0.5 * height],
            contype=contype, conaffinity=conaffinity, condim=1,
        )
        if material is not None:
            geom.material = material
    return [name for name, _ in named]


def add_movers(spec: mujoco.MjSpec, shapes: tuple[Shape, ...], *, height: float = MOVER_HEIGHT) -> None:
    """A mocap body ``mover_k`` with one geom ``mover_k`` for each of ``shapes`` (a cylinder for a
    [`Disc`][mjrisk.sim.movers.Disc], a box for a [`Box`][mjrisk.sim.movers.Box]), parked outside the map until
    an env places it (``data.mocap_pos``) each step. Ray casts and the camera see them; they take part in no
    contact (``contype`` 0): the vehicle's touch of a mover is tested exactly, along the step, by
    [`mjrisk.sim.mover_touch.vehicle_touches`][], which a test holds equal to MuJoCo's distance between the geoms."""
    for k, shape in enumerate(shapes):
        body = spec.worldbody.add_body(name=f"mover_{k}", mocap=True, pos=[-MOVER_PARK, -MOVER_PARK, 0.5 * height])
        if isinstance(shape, Disc):
            kind, size = mujoco.mjtGeom.mjGEOM_CYLINDER, [shape.radius, 0.5 * height, 0.0]
        elif isinstance(shape, MoverBox):
            kind, size = mujoco.mjtGeom.mjGEOM_BOX, [shape.half_x, shape.half_y, 0.5 * height]
        else:
            raise TypeError(f"movers[{k}]: a mover's shape is a Disc or a Box, got {type(shape).__name__}")
        body.add_geom(name=f"mover_{k}", type=kind, size=size, rgba=MOVER_RGBA, contype=0, conaffinity=0, condim=1)


def build_spec(maze: Maze | str, vehicle: str = "point", *, radius: float = DEFAULT_RADIUS,
               goal_radius: float | None = None, movers: tuple[Shape, ...] = ()) -> mujoco.MjSpec:
    """The full scene for ``maze`` (a [`Maze`][mjrisk.sim.maze.Maze] or a shipped map's name) and ``vehicle``,
    with a mocap body for each of the ``movers``' shapes ([`add_movers`][])."""
    if isinstance(maze, str):
        maze = get_maze(maze)
    _check_vehicle(vehicle, radius)
    if goal_radius is None:
        goal_radius = 1.2 if vehicle == "point" else 1.0
    h, w = (float(s) for s in maze.shape)

    spec = mujoco.MjSpec()
    spec.modelname = f"{maze.name}-{vehicle}"
    spec.option.timestep = SUBSTEP
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.visual.global_.offwidth = 1024
    spec.visual.global_.offheight = 1024
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     width=64, height=64, rgb1=[0.92, 0.92, 0.9], rgb2=[0.84, 0.85, 0.83])
    spec.add_material(name="floor", textures=["", "grid"], texrepeat=[w, h], texuniform=False)
    spec.add_material(name="wall", rgba=[0.24, 0.26, 0.32, 1.0], specular=0.0, shininess=0.0)

    world = spec.worldbody
    world.add_light(name="sun", pos=[h / 2, w / 2, 2.0 * max(h, w)], dir=[0, 0, -1],
                    type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.35, 0.35, 0.35],
                    specular=[0.0, 0.0, 0.0], castshadow=False)
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[h / 2, w / 2, 0.1],
                   pos=[h / 2, w / 2, 0.0], material="floor", contype=0, conaffinity=0)
    add_walls(spec, maze, material="wall")
    # Image right = +y (the map's columns), image down = +x (its rows): the frame reads like the ASCII map.
    fovy = 45.0
    dist = (0.5 * max(h, w) + 1.2) / math.tan(math.radians(fovy / 2)) + WALL_HEIGHT
    world.add_camera(name="top", pos=[h / 2, w / 2, dist], xyaxes=[0, 1, 0, -1, 0, 0], fovy=fovy)
    world.add_site(name="start", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.18, 0.005, 0],
                   pos=[*maze.start, 0.005], rgba=[0.55, 0.55, 0.6, 0.9])
    world.add_site(name="goal", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[goal_radius, 0.004, 0],
                   pos=[*maze.goal, 0.004], rgba=[0.2, 0.75, 0.3, 0.45])
    world.add_site(name="goal_center", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.08, 0, 0],
                   pos=[*maze.goal, 0.08], rgba=[0.1, 0.6, 0.2, 1.0])
    frame = world.add_frame()
    frame.attach_body(vehicle_spec(vehicle, radius).body("body"), VEHICLE_PREFIX, "")
    add_movers(spec, tuple(movers))
    return spec


@functools.lru_cache(maxsize=64)
def _compiled_xml(maze_key: tuple, vehicle: str, radius: float, goal_radius: float | None) -> str:
    name, text, start, goal = maze_key
    spec = build_spec(Maze.from_ascii(text, name=name, start=start, goal=goal), vehicle, radius=radius,
                      goal_radius=goal_radius)
    return spec.to_xml()


def build_model(maze: Maze | str, vehicle: str = "point", *, radius: float = DEFAULT_RADIUS,
                goal_radius: float | None = None, movers: tuple[Shape, ...] = ()) -> mujoco.MjModel:
    """Compile [`build_spec`][] (cached per maze, vehicle and sizes)."""
    if isinstance(maze, str):
        maze = get_maze(maze)
    key = (maze.name, maze.to_ascii(), maze.start, maze.goal)
    if not movers and maze.name in MAPS and key == _shipped_key(maze.name):  # what assets/xml/ holds
        return mujoco.MjModel.from_xml_string(_compiled_xml(key, vehicle, float(radius), goal_radius))
    # Any other map (a user's, one drawn per episode) is compiled from its spec directly: the same model without
    # the trip through XML, which cost more than the rest of the build (measured: 1.3 ms against 0.6 ms).
    return build_spec(maze, vehicle, radius=radius, goal_radius=goal_radius, movers=movers).compile()


@functools.cache
def _shipped_key(name: str) -> tuple:
    m = get_maze(name)
    return (m.name, m.to_ascii(), m.start, m.goal)


@dataclasses.dataclass(frozen=True)
class Scene:
    """A compiled scene and the ids its users need, looked up by name."""

    maze: Maze
    vehicle: str
    radius: float
    model: mujoco.MjModel
    wall_geoms: np.ndarray  # ids of every wall and boundary geom
    vehicle_geom: int  # id of the vehicle's collision geom
    qpos_x: int  # qpos address of the vehicle's x slide (y follows; yaw after that for the car)
    mover_mocap: tuple[int, ...] = ()  # mocap index of each mover's body (data.mocap_pos[k] places mover k)

    @classmethod
    def create(cls, maze: Maze | str, vehicle: str = "point", *, radius: float = DEFAULT_RADIUS,
               goal_radius: float | None = None, movers: tuple[Shape, ...] = ()) -> Scene:
        if isinstance(maze, str):
            maze = get_maze(maze)
        model = build_model(maze, vehicle, radius=radius, goal_radius=goal_radius, movers=tuple(movers))
        walls = [g for g in range(model.ngeom) if model.geom(g).name.startswith(("wall_", "boundary_"))]
        return cls(
            maze=maze, vehicle=vehicle, radius=float(radius), model=model,
            wall_geoms=np.array(walls, dtype=np.int64),
            vehicle_geom=model.geom(VEHICLE_PREFIX + "collision").id,
            qpos_x=int(model.joint(VEHICLE_PREFIX + "x").qposadr[0]),
            mover_mocap=mover_mocap_ids(model, len(movers)),
        )


def mover_mocap_ids(model: mujoco.MjModel, count: int) -> tuple[int, ...]:
    """The mocap index of each of the ``count`` mover bodies [`add_movers`][] made."""
    return tuple(int(model.body_mocapid[model.body(f"mover_{k}").id]) for k in range(count))


def write_assets(folder: Path | None = None) -> list[Path]:
    """Write every shipped scene (each map with each vehicle) as MJCF, atomically."""
    folder = Path(folder) if folder is not None else assets_dir()
    written = []
    for name in MAPS:
        for vehicle in VEHICLES:
            path = folder / scene_filename(name, vehicle)
            atomic_write_text(build_spec(name, vehicle).to_xml(), path)
            written.append(path)
    return written


if __name__ == "__main__":
    for p in write_assets():
        print(p)
