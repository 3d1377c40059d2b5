"""Scenes whose wall slots are rewritten per map (mjrisk.sim.slots) against scenes compiled for each map."""

import gymnasium as gym
import numpy as np
import pytest

from mjrisk.envs.env import MazeEnv
from mjrisk.envs.random_maze import RandomMazeEnv
from mjrisk.sim.maze import Maze
from mjrisk.sim.mazegen import FAMILIES, random_maze
from mjrisk.sim.perception import Lidar
from mjrisk.sim.physics import Mover
from mjrisk.sim.scene import Scene
from mjrisk.sim.slots import MIN_CAPACITY, SlotScenes


def _maps():
    """Maps of a few shapes, one shape several times in a row (slots parked and reused), and one with more wall
    boxes than a shape's first capacity (the slots grow)."""
    maps = [random_maze((8, 8), "rooms", 10)]  # the first shape small: the next ones reach past its bounds
    maps += [random_maze((12, 12), FAMILIES[k % 3], k) for k in range(6)]
    maps += [random_maze((8, 12), "blocks", 7), random_maze((12, 9), "corridors", 8)]
    checker = np.zeros((13, 13), dtype=bool)
    checker[1::2, 1::2] = True  # 36 separate blocks: 36 boxes
    maps.append(Maze(name="dots", walls=checker, start=(0.5, 0.5), goal=(12.5, 12.5)))
    maps.append(random_maze((10, 10), "rooms", 9))
    return maps


@pytest.mark.parametrize("vehicle", ["point", "dubins"])
def test_contacts_rays_and_motion_equal_a_compiled_scene(vehicle):
    maps = _maps()
    assert len(maps[-2].wall_boxes()) > MIN_CAPACITY
    slots, rng = SlotScenes(vehicle), np.random.default_rng(0)
    for maze in maps:
        compiled = Scene.create(maze, vehicle)
        slotted, data = slots.scene(maze)
        a, b = Mover(compiled), Mover(slotted, data)
        lidar = Lidar(maze)
        body_a, body_b = (s.model.body("vehicle/body").id for s in (compiled, slotted))
        for _ in range(100):
            p, v = rng.uniform(0.0, maze.shape), rng.normal(0.0, 1.0, 2)
            assert sorted(a._contacts(*p, 0.3)) == sorted(b._contacts(*p, 0.3))
            np.testing.assert_array_equal(lidar.mujoco(compiled.model, a.data, p, 0.5, body_a).copy(),
                                          lidar.mujoco(slotted.model, b.data, p, 0.5, body_b))
            assert a.move_xy(*p, *v) == b.move_xy(*p, *v)


def test_one_model_serves_every_shape_and_parks_what_a_map_does_not_use():
    slots = SlotScenes()
    first = random_maze((10, 10), "blocks", 1)
    fewer = next(m for k in range(2, 50) for m in [random_maze((10, 10), "rooms", k)]
                 if len(m.wall_boxes()) < len(first.wall_boxes()))
    scene_a, data_a = slots.scene(first)
    scene_b, data_b = slots.scene(fewer)
    assert scene_b.model is scene_a.model and data_b is data_a  # no compile, no new MjData
    m = scene_b.model
    n = len(fewer.wall_boxes())
    slot = m.geom("wall_0").id
    parked = np.arange(slot + n, slot + len(first.wall_boxes()))
    assert (m.geom_contype[parked] == 0).all() and (m.geom_conaffinity[parked] == 0).all()
    assert (m.geom_pos[parked, 2] < 0).all()  # below the floor: no ray above it meets them
    assert set(scene_b.wall_geoms.tolist()) == set(range(slot, slot + n)) | {
        m.geom(f"boundary_{s}").id for s in ("xlo", "xhi", "ylo", "yhi")}
    other = random_maze((9, 12), "rooms", 3)
    scene_c, _ = slots.scene(other)
    assert scene_c.model is m  # another shape, the same model: its shape's fields rewritten
    compiled = Scene.create(other).model
    for field in ("cam_pos", "light_pos", "mat_texrepeat"):
        np.testing.assert_array_equal(getattr(m, field), getattr(compiled, field))
    assert m.stat.extent == compiled.stat.extent
    np.testing.assert_array_equal(m.stat.center, compiled.stat.center)


class _CompilingRandomMaze(RandomMazeEnv):
    """The same env compiling a scene for every map (MazeEnv's way)."""

    def _new_scene(self, maze):
        return MazeEnv._new_scene(self, maze)


@pytest.mark.parametrize("vehicle", ["Point", "Dubins"])
def test_episodes_on_drawn_maps_equal_those_of_compiled_scenes(vehicle):
    slotted = gym.make(f"mjrisk/RandomMaze-{vehicle}-v0").unwrapped
    compiled = _CompilingRandomMaze(vehicle=vehicle.lower())
    assert slotted._slots is not None and getattr(compiled, "_slots", None) is None
    slotted.action_space.seed(0)
    actions = [slotted.action_space.sample() for _ in range(600)]
    outs = []
    for env in (slotted, compiled):
        obs, _ = env.reset(seed=5)
        out = [obs]
        for k, a in enumerate(actions):
            obs, reward, _, _, info = env.step(a)
            out += [obs, reward, info["risk"], info["collision"]]
            if k % 60 == 59:
                out.append(env.reset()[0])
        outs.append(out)
    for x, y in zip(*outs):
        np.testing.assert_array_equal(x, y)


def test_frames_equal_those_of_compiled_scenes_and_one_renderer_serves_a_shape():
    kwargs = {"render_mode": "rgb_array", "width": 96, "height": 96}
    slotted = gym.make("mjrisk/RandomMaze-Point-v0", **kwargs).unwrapped
    compiled = _CompilingRandomMaze(vehicle="point", **kwargs)
    a, b = random_maze((10, 10), "rooms", 1), random_maze((10, 10), "blocks", 2)
    frames, renderers = [], []
    for maze in (random_maze((8, 8), "rooms", 0), a, b, a, random_maze((12, 9), "corridors", 3)):
        pair = []
        for env in (slotted, compiled):
            env.reset(seed=0, options={"maze": maze})
            pair.append(env.render().astype(int))
        np.testing.assert_array_equal(*pair)
        frames.append(pair[0])
        renderers.append(slotted._renderer)
    assert renderers[1] is renderers[2] is renderers[3]  # kept across maps of one shape (they share a model)
    assert renderers[0] is not renderers[1] and renderers[3] is not renderers[4]  # a new one for a new shape
    assert np.abs(frames[1] - frames[2]).sum(axis=2).astype(bool).mean() > 0.02  # the walls moved
