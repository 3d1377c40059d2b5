"""Choose MuJoCo's OpenGL backend before ``mujoco`` is imported: offscreen EGL, then OSMesa, on machines
with no display. ``MUJOCO_GL`` set by the user always wins."""

from __future__ import annotations

import ctypes.util
import os
import sys

BACKENDS = (("egl", "EGL"), ("osmesa", "OSMesa"))


def configure() -> str | None:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) when unset and there is no display; return the backend."""
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if not sys.platform.startswith("linux") or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    for backend, library in BACKENDS:
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    return None
