import math
import os

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest

from mjrisk import _gl
from mjrisk.envs import rendering
from mjrisk.envs.rendering import OffscreenRenderer, RenderingUnavailable, write_video

SIZE = 240


def _project(model, point, z=0.5, size=SIZE):
    """Pixel (row, col) of a world point seen by the top camera (image right = +y, image down = +x)."""
    cam = model.camera("top")
    f = (size / 2) / math.tan(math.radians(model.cam_fovy[cam.id] / 2))
    depth = cam.pos[2] - z
    row = size / 2 + f * (point[0] - cam.pos[0]) / depth
    col = size / 2 + f * (point[1] - cam.pos[1]) / depth
    return int(round(row)), int(round(col))


def _frame_at(env, pos):
    env.reset(seed=0, options={"start": pos})
    return env.render().astype(int)


@pytest.mark.parametrize("env_id", ["mjrisk/OneObstacle-Point-v0", "mjrisk/TwoRooms-Dubins-v0"])
def test_vehicle_is_visible_where_it_is(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=SIZE, height=SIZE, radius=0.3)
    model = env.unwrapped.model
    here, there = (3.0, 2.5), (8.0, 8.5)
    a, b = _frame_at(env, here), _frame_at(env, there)
    assert a.shape == (SIZE, SIZE, 3)
    diff = np.abs(a - b).sum(axis=2) > 60
    for pos in (here, there):
        r, c = _project(model, pos)
        assert diff[r - 1:r + 2, c - 1:c + 2].all(), f"vehicle not visible at {pos} (pixel {r}, {c})"
    rows, cols = np.nonzero(diff)
    near_here = np.hypot(rows - _project(model, here)[0], cols - _project(model, here)[1]) < 15
    near_there = np.hypot(rows - _project(model, there)[0], cols - _project(model, there)[1]) < 15
    assert (near_here | near_there).mean() > 0.95  # nothing else changed
    env.close()


def test_maze_start_and_goal_are_drawn():
    env = gym.make("mjrisk/OneObstacle-Point-v0", render_mode="rgb_array", width=SIZE, height=SIZE)
    env.reset(seed=0)
    frame = env.render().astype(int)
    model = env.unwrapped.model
    wall = frame[_project(model, (5.5, 5.5), z=1.0)]
    floor = frame[_project(model, (7.5, 2.5), z=0.0)]
    goal = frame[_project(model, (9.0, 6.0), z=0.0)]
    assert np.abs(wall - floor).sum() > 60
    assert goal[1] > goal[0] + 40 and goal[1] > goal[2] + 40  # green goal region
    for _ in range(2):  # drive off the start: its marker is grey, not the vehicle's blue nor the trail's red
        env.step(np.array([0.0, 1.0]))
    frame = env.render().astype(int)
    start = frame[_project(model, (2.0, 4.88), z=0.0)]  # beside the trail, which leaves along +y
    near = frame[_project(model, (2.4, 5.0), z=0.0)]  # the floor beside the marker
    assert start.max() - start.min() < 30 and start.max() < near.min() - 40


def test_trail_is_drawn():
    env = gym.make("mjrisk/OneObstacle-Point-v0", render_mode="rgb_array", width=SIZE, height=SIZE)
    env.reset(seed=0, options={"start": (2.0, 2.0)})
    for _ in range(4):
        env.step(np.array([0.0, 1.0]))
    with_trail = env.render().astype(int)
    renderer = OffscreenRenderer(env.unwrapped.model, width=SIZE, height=SIZE)
    without = renderer.render(env.unwrapped.data).astype(int)
    renderer.close()
    r, c = _project(env.unwrapped.model, (2.0, 3.5), z=0.02)
    assert np.abs(with_trail[r, c] - without[r, c]).sum() > 60


def test_render_mode_none_returns_nothing():
    env = gym.make("mjrisk/OneObstacle-Point-v0")
    env.reset(seed=0)
    assert env.render() is None


def test_write_video_mp4_and_gif(tmp_path):
    frames = [np.full((64, 64, 3), 20 * k, dtype=np.uint8) for k in range(6)]
    mp4 = write_video(frames, tmp_path / "out" / "v.mp4", fps=5)
    gif = write_video(frames, tmp_path / "v.gif", fps=5)
    assert len(iio.imread(mp4, plugin="FFMPEG", index=None)) == 6
    assert iio.imread(gif, index=None).shape[0] == 6
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["out", "v.gif", "v.mp4"]  # no temporaries left
    assert (os.stat(mp4).st_mode & 0o777) != 0o600


def test_write_video_failure_leaves_the_old_file(tmp_path):
    target = tmp_path / "v.mp4"
    target.write_bytes(b"previous")
    bad = [np.zeros((64, 64, 3), np.uint8), np.zeros((32, 32, 3), np.uint8)]  # ragged frames
    with pytest.raises(ValueError):
        write_video(bad, target)
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        write_video([np.zeros((8, 8, 3), np.uint8)], tmp_path / "v.avi")


def test_gl_backend_choice(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert _gl.configure() == "osmesa"
    for var in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(_gl.sys, "platform", "linux")
    monkeypatch.setattr(_gl.ctypes.util, "find_library", lambda name: "libOSMesa.so" if name == "OSMesa" else None)
    assert _gl.configure() == "osmesa" and os.environ["MUJOCO_GL"] == "osmesa"
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.setattr(_gl.ctypes.util, "find_library", lambda name: "libEGL.so.1")
    assert _gl.configure() == "egl"
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.setattr(_gl.ctypes.util, "find_library", lambda name: None)
    assert _gl.configure() is None
    monkeypatch.setenv("DISPLAY", ":0")
    assert _gl.configure() is None and "MUJOCO_GL" not in os.environ


def test_context_failure_names_both_backends(monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("no GL here")

    monkeypatch.setattr(rendering.mujoco, "Renderer", broken)
    env = gym.make("mjrisk/OneObstacle-Point-v0", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(RenderingUnavailable, match="EGL.*OSMesa") as err:
        env.render()
    assert "no GL here" in str(err.value)


def test_frame_size_is_checked():
    env = gym.make("mjrisk/OneObstacle-Point-v0", render_mode="rgb_array", width=4000, height=10)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="offscreen buffer"):
        env.render()


def test_atomic_path_keeps_the_old_file_on_failure(tmp_path):
    from mjrisk._io import atomic_path, atomic_write_text

    target = tmp_path / "table.json"
    atomic_write_text("old", target)
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        with open(tmp, "w") as f:
            f.write("half")
        raise RuntimeError("killed")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["table.json"]


def test_the_frame_marks_this_episodes_start_and_goal():
    env = gym.make("mjrisk/OneObstacle-Point-v0", render_mode="rgb_array", width=SIZE, height=SIZE)
    env.reset(seed=0, options={"start": (2.0, 2.0), "goal": (8.0, 8.5)})
    frame = env.render().astype(int)
    model = env.unwrapped.model
    goal = frame[_project(model, (8.0, 9.2), z=0.0)]
    old_goal = frame[_project(model, (9.0, 6.0), z=0.0)]
    assert goal[1] > goal[0] + 40  # green where the goal now is
    assert not old_goal[1] > old_goal[0] + 40  # and no longer at the scene's default goal


@pytest.mark.parametrize(("env_id", "size"), [("mjrisk/OneObstacle-Point-v0", 480), ("mjrisk/FlyTrapBig-Point-v0", 480),
                                              ("mjrisk/OneObstacle-Point-v0", 240)])
def test_the_vehicle_is_the_frames_blue_marker_at_least_its_size_across(env_id, size):
    env = gym.make(env_id, render_mode="rgb_array", width=size, height=size)
    env.reset(seed=0)
    frame = env.render().astype(int)
    blue = (frame[..., 2] > frame[..., 0] + 100) & (frame[..., 2] > frame[..., 1] + 60)
    rows, cols = np.nonzero(blue)
    r, c = _project(env.unwrapped.model, env.unwrapped.position, z=0.63, size=size)
    assert np.hypot(rows - r, cols - c).max() < rendering.MARKER_PX  # all the blue is the vehicle's marker
    across = min(rows.max() - rows.min(), cols.max() - cols.min()) + 1
    assert across >= rendering.MARKER_PX - 2  # (rounding at the disc's edge)
    env.close()


def test_the_car_marker_shows_its_heading():
    env = gym.make("mjrisk/TwoRooms-Dubins-v0", render_mode="rgb_array", width=480, height=480)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([math.pi / 4, 0.0]))  # turns: heading 3 pi / 4
    inner = env.unwrapped
    frame = env.render().astype(int)
    yellow = (frame[..., 0] > 200) & (frame[..., 1] > 170) & (frame[..., 2] < 90)
    rows, cols = np.nonzero(yellow)
    centre = np.array(_project(inner.model, inner.position, z=0.63, size=480))
    offset = np.array([rows.mean(), cols.mean()]) - centre  # image down = +x, right = +y
    heading = math.atan2(offset[1], offset[0])
    assert abs(math.atan2(math.sin(heading - inner.vehicle.theta), math.cos(heading - inner.vehicle.theta))) < 0.3
    env.close()


def test_rollout_frames_are_captioned_with_delta_step_and_risk():
    from mjrisk.envs.rendering import record_rollout
    from mjrisk.plan.policies import StraightPolicy

    env = gym.make("mjrisk/OneObstacle-Point-v0", render_mode="rgb_array", width=480, height=480)
    frames, _, steps, _ = record_rollout(env, StraightPolicy(env.unwrapped), seed=0, max_steps=3, delta=0.2)
    band = [np.asarray(f)[:20].astype(int) for f in frames]
    text = [(b.min(axis=2) > 200).sum() for b in band]  # white text on the dark strip
    assert len(frames) == steps + 1 == 4 and min(text) > 100
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(band, band[1:]))  # the step counter changes
    plain = rendering.caption(np.zeros((480, 480, 3), np.uint8), "")
    assert (plain[:20].min(axis=2) > 200).sum() == 0  # an empty caption writes no text
    env.close()
