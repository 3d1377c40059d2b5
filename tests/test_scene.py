import math

import mujoco
import numpy as np
import pytest

from mjrisk.sim.maze import Maze, get_maze
from mjrisk.sim.scene import VEHICLE_PREFIX, Scene, assets_dir, build_model, build_spec, scene_filename

from .conftest import MAZE_NAMES, VEHICLES


def _geoms(model: mujoco.MjModel, prefix=("wall_", "boundary_")):
    out = {}
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name.startswith(prefix):
            out[name] = (int(model.geom_type[g]), np.round(model.geom_size[g], 9).tolist(),
                         np.round(model.geom_pos[g], 9).tolist())
    return out


def _describe(model: mujoco.MjModel):
    geoms = _geoms(model, prefix=("",))
    sites = {model.site(i).name: np.round(model.site_pos[i], 9).tolist() for i in range(model.nsite)}
    cams = {model.camera(i).name: (np.round(model.cam_pos[i], 6).tolist(), np.round(model.cam_quat[i], 6).tolist())
            for i in range(model.ncam)}
    joints = [model.joint(i).name for i in range(model.njnt)]
    return geoms, sites, cams, joints


@pytest.mark.parametrize("name", MAZE_NAMES)
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_shipped_scene_opens_and_equals_the_builder(name, vehicle):
    path = assets_dir() / scene_filename(name, vehicle)
    shipped = mujoco.MjModel.from_xml_path(str(path))
    assert _describe(shipped) == _describe(build_model(name, vehicle))


@pytest.mark.parametrize("name", MAZE_NAMES)
def test_ascii_map_compiles_to_the_shipped_wall_geometry(name):
    maze = get_maze(name)
    from_ascii = Maze.from_ascii(maze.to_ascii(), name="Custom", start=maze.start, goal=maze.goal)
    shipped = mujoco.MjModel.from_xml_path(str(assets_dir() / scene_filename(name, "point")))
    assert _geoms(build_model(from_ascii)) == _geoms(shipped)


@pytest.mark.parametrize("name", MAZE_NAMES)
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_every_element_is_named(name, vehicle):
    scene = Scene.create(name, vehicle)
    m = scene.model
    assert m.camera("top").id >= 0 and m.site("start").id >= 0 and m.site("goal").id >= 0
    assert m.geom("floor").id >= 0 and m.geom(VEHICLE_PREFIX + "collision").id >= 0
    assert all(m.geom(g).name for g in range(m.ngeom))
    assert all(m.body(b).name for b in range(1, m.nbody))
    expected = len(get_maze(name).wall_boxes()) + 4
    assert len(scene.wall_geoms) == expected
    assert np.allclose(m.site("start").pos[:2], get_maze(name).start)
    assert np.allclose(m.site("goal").pos[:2], get_maze(name).goal)


@pytest.mark.parametrize("name", MAZE_NAMES)
def test_top_camera_frames_the_whole_maze(name):
    m = build_model(name)
    h, w = get_maze(name).shape
    cam = m.camera("top")
    assert np.allclose(cam.pos[:2], [h / 2, w / 2])
    half_view = (cam.pos[2] - 1.0) * math.tan(math.radians(m.cam_fovy[cam.id] / 2))
    assert half_view >= max(h, w) / 2  # the map, walls' tops included, fits in the square frame


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_radius_is_configurable(vehicle):
    m = build_model("OneObstacle", vehicle, radius=0.25)
    assert m.geom(VEHICLE_PREFIX + "collision").size[0] == pytest.approx(0.25)
    with pytest.raises(ValueError, match="radius"):
        build_spec("OneObstacle", vehicle, radius=0.0)
    with pytest.raises(ValueError, match="unknown vehicle"):
        build_spec("OneObstacle", "boat")


def test_only_walls_and_the_vehicle_collide():
    m = build_model("TwoRooms", "dubins")
    colliding = {m.geom(g).name for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]}
    walls = {m.geom(g).name for g in range(m.ngeom) if m.geom(g).name.startswith(("wall_", "boundary_"))}
    assert colliding == walls | {VEHICLE_PREFIX + "collision"}


def test_builder_works_without_files():
    spec = build_spec(Maze.from_ascii("S.#\n...\n#.G"), "point")
    assert "wall_0" in spec.to_xml()
    spec.compile()
