"""Offscreen rendering (EGL, OSMesa fallback) of a scene from its top-down camera, with the vehicle's
trail, and rollout videos written atomically to mp4 or gif."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import mujoco
import numpy as np

from mjrisk._io import atomic_path

TRAIL_RGBA = np.array([0.95, 0.3, 0.1, 0.9], dtype=np.float32)


class RenderingUnavailable(RuntimeError):
    """No offscreen OpenGL backend could be started."""


def _context_error(err: Exception) -> RenderingUnavailable:
    backend = os.environ.get("MUJOCO_GL", "<unset>")
    return RenderingUnavailable(
        f"offscreen rendering failed with MUJOCO_GL={backend}: {err}. mjrisk renders through EGL "
        "(Mesa's libEGL, Debian: libegl1 libgl1-mesa-dri) and falls back to OSMesa (Debian: libosmesa6); "
        "neither worked here. Install one of them, or set MUJOCO_GL=egl / MUJOCO_GL=osmesa before "
        "importing mujoco or mjrisk."
    )


class OffscreenRenderer:
    """Renders ``rgb_array`` frames of a model from its ``top`` camera; use as a context manager."""

    def __init__(self, model: mujoco.MjModel, *, width: int = 480, height: int = 480, camera: str = "top"):
        if not (0 < width <= model.vis.global_.offwidth and 0 < height <= model.vis.global_.offheight):
            raise ValueError(f"frame size {width}x{height} exceeds the model's offscreen buffer "
                             f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}")
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as err:  # the GL context failed to start
            raise _context_error(err) from err
        self.camera = camera
        self._model = model

    def render(self, data: mujoco.MjData, *, trail: Sequence[tuple[float, float]] = ()) -> np.ndarray:
        """A frame ``(height, width, 3)`` uint8 of ``data``, with ``trail`` (past positions) drawn as a line."""
        r = self._renderer
        mujoco.mj_forward(self._model, data)  # cameras and lights are placed by the forward pass
        r.update_scene(data, camera=self.camera)
        scene = r.scene
        z = 0.02
        points = list(trail)
        for a, b in zip(points[:-1], points[1:]):
            if scene.ngeom >= scene.maxgeom:
                break
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                                TRAIL_RGBA)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.035, np.array([a[0], a[1], z]),
                                 np.array([b[0], b[1], z]))
            scene.ngeom += 1
        return r.render()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_video(frames: Iterable[np.ndarray], path: str | os.PathLike, *, fps: float = 4.0) -> Path:
    """Write frames to ``path`` (``.mp4`` through ffmpeg, or ``.gif``), atomically: a temporary file in the
    same folder is renamed over ``path`` only when complete, so a failure leaves no partial video."""
    import imageio.v3 as iio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"video path must end in .mp4 or .gif, got {str(path)!r}")
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("no frames to write")
    with atomic_path(path) as tmp:
        if suffix == ".mp4":
            iio.imwrite(tmp, np.stack(frames), extension=".mp4", plugin="FFMPEG", fps=fps, macro_block_size=8)
        else:
            iio.imwrite(tmp, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    return path


def record_rollout(env, policy, *, seed: int | None, max_steps: int | None = None):
    """Run one episode of ``policy(env.unwrapped, obs) -> action`` (its ``reset()`` first, if it has one);
    return (frames, last info, steps, risks)."""
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    frames = [env.render()]
    steps, done = 0, False
    risks = []
    while not done and (max_steps is None or steps < max_steps):
        obs, _, terminated, truncated, info = env.step(policy(env.unwrapped, obs))
        risks.append(info["risk"])
        frames.append(env.render())
        steps += 1
        done = terminated or truncated
    return frames, info, steps, np.array(risks)
