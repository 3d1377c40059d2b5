"""Offscreen rendering (EGL, OSMesa fallback) of a scene from its top-down camera, with the vehicle's
trail, and rollout videos written atomically to mp4 or gif.

A frame is drawn for a person to read: the vehicle is a marker at least [`MARKER_PX`][] pixels across
(a white-rimmed blue disc, with a heading bar for the car), drawn over its collision sphere, which at 480x480
is a few pixels; [`caption`][] writes Delta, the step and the running risk into the frame's top band."""

from __future__ import annotations

import atexit
import contextlib
import math
import os
import weakref
from collections.abc import Iterable, Sequence
from pathlib import Path

import mujoco
import numpy as np

from mjrisk._io import atomic_path
from mjrisk.risk.state import execution_risk

TRAIL_RGBA = np.array([0.95, 0.3, 0.1, 0.9], dtype=np.float32)
VEHICLE_RGBA = np.array([0.1, 0.35, 0.95, 1.0], dtype=np.float32)
RIM_RGBA = np.array([1.0, 1.0, 1.0, 1.0], dtype=np.float32)
HEADING_RGBA = np.array([1.0, 0.85, 0.1, 1.0], dtype=np.float32)
#: The vehicle marker's smallest diameter on screen, in pixels.
MARKER_PX = 18
#: A mover's path is drawn over its last this many positions, fading into the past.
MOVER_TRAIL = 12
MOVER_TRAIL_RGBA = np.array([0.55, 0.3, 0.8, 0.8], dtype=np.float32)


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


#: Renderers not yet closed; [`_close_open_renderers`][] frees them at interpreter exit.
_OPEN: weakref.WeakSet[OffscreenRenderer] = weakref.WeakSet()
_exit_hook_registered = False


def _close_open_renderers() -> None:
    """Free every renderer still open, at interpreter exit. mujoco's EGL backend registers ``eglTerminate`` with
    [`atexit`][] when it makes its first context, and a ``mujoco.Renderer`` left to ``__del__`` is freed later
    still, at module teardown: against a terminated display (``EGLError``) or after ``mujoco.egl``'s globals are
    gone (``AttributeError``), which Python prints as ``Exception ignored in ... Renderer.__del__``. This hook is
    registered after mujoco's (after our first context exists), so it runs before it: atexit is last in, first out."""
    for renderer in list(_OPEN):
        renderer.close()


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
        global _exit_hook_registered
        _OPEN.add(self)
        if not _exit_hook_registered:  # only now: mujoco's own atexit eglTerminate must be registered before ours
            atexit.register(_close_open_renderers)
            _exit_hook_registered = True
        self.camera = camera
        self._model, self._height = model, height
        self._camera_id = model.camera(camera).id

    @property
    def _unit_per_px(self) -> float:
        """World units per pixel on the floor, seen from the camera (its height and vertical field of view; read
        at each frame: a model whose map is rewritten in place moves its camera)."""
        m, cam = self._model, self._camera_id
        return 2.0 * float(m.cam_pos[cam, 2]) * math.tan(math.radians(float(m.cam_fovy[cam]) / 2)) / self._height

    def render(self, data: mujoco.MjData, *, trail: Sequence[tuple[float, float]] = (),
               vehicle: tuple[float, float, float | None] | None = None,
               mover_trails: Sequence[Sequence[tuple[float, float]]] = ()) -> np.ndarray:
        """A frame ``(height, width, 3)`` uint8 of ``data``, with ``trail`` (past positions) drawn as a line, the
        ``vehicle`` ``(x, y, heading or None)`` as a marker, and each mover's recent path (``mover_trails``, its
        last [`MOVER_TRAIL`][] positions) as a line that fades into the past."""
        r = self._renderer
        mujoco.mj_forward(self._model, data)  # cameras and lights are placed by the forward pass
        r.update_scene(data, camera=self.camera)
        scene = r.scene
        z = 0.02
        for path in mover_trails:
            recent = list(path)[-MOVER_TRAIL:]
            for k, (a, b) in enumerate(zip(recent[:-1], recent[1:])):
                rgba = MOVER_TRAIL_RGBA.copy()
                rgba[3] *= (k + 1) / len(recent)  # older segments fainter
                if not _add_segment(scene, (a[0], a[1], z), (b[0], b[1], z), 0.03, rgba):
                    break
        points = list(trail)
        for a, b in zip(points[:-1], points[1:]):
            if not _add_segment(scene, (a[0], a[1], z), (b[0], b[1], z), 0.035, TRAIL_RGBA):
                break
        if vehicle is not None:
            self._vehicle_marker(scene, *vehicle)
        return r.render()

    def _vehicle_marker(self, scene, x: float, y: float, heading: float | None) -> None:
        """A white-rimmed disc over the vehicle, above its collision sphere and below the walls' tops, and for
        the car a bar from its centre along its heading."""
        radius = 0.5 * MARKER_PX * self._unit_per_px
        rim = radius + 2.0 * self._unit_per_px
        eye = np.eye(3).ravel()
        shapes = [(mujoco.mjtGeom.mjGEOM_CYLINDER, [rim, 0.002, 0.0], 0.62, RIM_RGBA),
                  (mujoco.mjtGeom.mjGEOM_CYLINDER, [radius, 0.002, 0.0], 0.625, VEHICLE_RGBA)]
        for kind, size, z, rgba in shapes:
            if scene.ngeom >= scene.maxgeom:
                return
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, np.array(size), np.array([x, y, z]), eye, rgba)
            scene.ngeom += 1
        if heading is not None:
            tip = (x + 1.3 * rim * math.cos(heading), y + 1.3 * rim * math.sin(heading), 0.63)
            _add_segment(scene, (x, y, 0.63), tip, 0.3 * radius, HEADING_RGBA)

    def close(self) -> None:
        """Free the GL context now (idempotent); an unclosed renderer is freed at interpreter exit."""
        _OPEN.discard(self)
        self._renderer.close()

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_video(frames: Iterable[np.ndarray], path: str | os.PathLike, *, fps: float = 4.0) -> Path:
    """Write frames to ``path`` (``.mp4`` through ffmpeg, or ``.gif``), atomically: a temporary file in the
    same folder is renamed over ``path`` only when the writer finished cleanly, so a failure (a full disk, a
    killed encoder) leaves the previous file as it was and raises [`OSError`][] saying why."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"video path must end in .mp4 or .gif, got {str(path)!r}")
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("no frames to write")
    with _replacing(path) as tmp:
        if suffix == ".mp4":
            _encode_mp4(np.stack(frames), tmp, fps=fps)
        else:
            _encode_gif(frames, tmp, fps=fps)
    return path


@contextlib.contextmanager
def _replacing(path: Path):
    """`atomic_path` for a picture or video: any failure of the write is one ``OSError`` saying so."""
    try:
        with atomic_path(path) as tmp:
            yield tmp
    except OSError as err:
        why = err.strerror or str(err)
        raise OSError(f"writing {path} failed ({why}); the previous file, if any, is unchanged") from None


def write_image(frame: np.ndarray, path: str | os.PathLike) -> Path:
    """Write one frame ``(H, W, 3)`` uint8 to ``path`` as a PNG, atomically (as [`write_video`][])."""
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"picture path must end in .png, got {str(path)!r}")
    with _replacing(path) as tmp:
        Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8)).save(tmp, format="PNG")
    return path


def _encode_gif(frames: list[np.ndarray], tmp: str, *, fps: float) -> None:
    """``frames`` to a looping GIF at ``tmp`` with Pillow (directly: imageio's writer, after a failed write,
    tried the write again when it was collected and printed the error a second time)."""
    from PIL import Image

    images = [Image.fromarray(np.ascontiguousarray(f, dtype=np.uint8)) for f in frames]
    images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=1000.0 / fps, loop=0)


#: H.264 constant rate factor of the videos (imageio's default quality, 5 of 10).
MP4_CRF = 25
#: Frame sides are rounded up to a multiple of this (what H.264 players expect), by scaling.
MACRO_BLOCK = 8


def _encode_mp4(frames: np.ndarray, tmp: str, *, fps: float) -> None:
    """``frames`` ``(T, H, W, 3)`` uint8 to an H.264 mp4 at ``tmp`` by imageio's ffmpeg, whose exit status is
    checked (imageio's writer ignores it: a full disk left a truncated file without its index, and no error)."""
    import subprocess
    from fractions import Fraction

    import imageio_ffmpeg

    _, h, w, _ = frames.shape
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-f", "rawvideo", "-vcodec", "rawvideo", "-s", f"{w}x{h}",
           "-pix_fmt", "rgb24", "-r", str(Fraction(fps).limit_denominator()), "-i", "-", "-an",
           "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", str(MP4_CRF)]
    if w % MACRO_BLOCK or h % MACRO_BLOCK:
        up = [-(-side // MACRO_BLOCK) * MACRO_BLOCK for side in (w, h)]
        cmd += ["-vf", f"scale={up[0]}:{up[1]}"]
    cmd += ["-v", "error", "-f", "mp4", tmp]
    done = subprocess.run(cmd, input=np.ascontiguousarray(frames, dtype=np.uint8).tobytes(),
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if done.returncode != 0:
        lines = done.stderr.decode(errors="replace").strip().splitlines()
        why = lines[-1] if lines else f"ffmpeg was stopped by signal {-done.returncode}" if done.returncode < 0 \
            else f"ffmpeg exited with status {done.returncode}"
        raise OSError(why)


def _add_segment(scene, a, b, width: float, rgba: np.ndarray) -> bool:
    """A capsule of ``width`` from ``a`` to ``b`` (3-D points) added to ``scene``; ``False`` where it is full."""
    if scene.ngeom >= scene.maxgeom:
        return False
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width, np.array(a, dtype=np.float64),
                         np.array(b, dtype=np.float64))
    scene.ngeom += 1
    return True


def caption(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame`` with ``text`` written in white on a dark strip across its top (the maze's outer wall)."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(np.ascontiguousarray(frame))
    size = max(10, frame.shape[0] // 30)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one bitmap size
        font = ImageFont.load_default()
    draw = ImageDraw.Draw(image)
    left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
    pad = max(2, size // 4)
    draw.rectangle([0, 0, frame.shape[1], bottom - top + 2 * pad], fill=(20, 22, 28))
    draw.text((pad - left, pad - top), text, fill=(255, 255, 255), font=font)
    return np.asarray(image)


def record_rollout(env, policy, *, seed: int | None, max_steps: int | None = None, delta: float | None = None,
                   options: dict | None = None, label: str = ""):
    """Run one episode of ``policy(env.unwrapped, obs) -> action`` (its ``reset()`` first, if it has one), reset
    with ``options`` (``start``, ``goal``); return (frames, last info, steps, risks). Each frame is captioned with
    the step and the running execution risk ``1 - prod(1 - r_b)`` of the states so far (and the bound ``delta``
    with ``label``, such as the plan's certification status, where given)."""
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):
        policy.reset()
    bound = "" if delta is None else f"Delta {delta:.3g} {label}   " if label else f"Delta {delta:.3g}   "

    touches = 0  # steps that touched a mover (shown where the env has movers)

    def captioned(step: int, risk: float) -> np.ndarray:
        more = f"   mover touches {touches}" if env.unwrapped.movers is not None else ""
        return caption(env.render(), f"{bound}step {step}   risk {risk:.3f}{more}")

    frames = [captioned(0, 0.0)]
    steps, done = 0, False
    risks = []
    while not done and (max_steps is None or steps < max_steps):
        obs, _, terminated, truncated, info = env.step(policy(env.unwrapped, obs))
        risks.append(info["risk"])
        touches += int(info.get("mover_collision", False))
        steps += 1
        frames.append(captioned(steps, execution_risk(risks)))
        done = terminated or truncated
    return frames, info, steps, np.array(risks)
