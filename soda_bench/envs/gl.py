"""Choosing MuJoCo's offscreen OpenGL backend (``MUJOCO_GL``) and making a context.

``MUJOCO_GL`` must be set before ``mujoco`` or ``dm_control`` is imported, so importing
``soda_bench`` picks a default when (and only when) the user has not set one: on Linux ``egl``
if libEGL is installed, else ``osmesa`` if libOSMesa is; elsewhere MuJoCo's own default
(CGL on macOS, WGL on Windows). A value the user set is always respected.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from typing import Any

from ..errors import SodaBenchError


class RenderBackendError(SodaBenchError, RuntimeError):
    """No offscreen OpenGL backend works: a system library to install (the message names it),
    or ``MUJOCO_GL`` to change. A RuntimeError, as it always was."""


_PACKAGES = {
    "egl": "libEGL (Debian/Ubuntu: apt-get install -y libegl1; Fedora: mesa-libEGL)",
    "osmesa": "libOSMesa (Debian/Ubuntu: apt-get install -y libosmesa6; Fedora: mesa-libOSMesa)",
    "glfw": "a display and GLFW (pip install glfw), or set MUJOCO_GL=egl / osmesa for headless",
}


def set_default_backend() -> str | None:
    """Set ``MUJOCO_GL`` if unset and a headless backend is installed; return the backend."""
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if not sys.platform.startswith("linux"):
        return None
    for backend, lib in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(lib):
            os.environ["MUJOCO_GL"] = backend
            return backend
    return None


def make_context(width: int, height: int) -> tuple[Any, str]:
    """An OpenGL context for offscreen rendering and the backend that made it.

    Tries ``MUJOCO_GL`` if set, else EGL then OSMesa on Linux; raises
    :class:`RenderBackendError` (one line) naming the system package each failed backend needs.
    """
    chosen = os.environ.get("MUJOCO_GL", "").lower().strip()
    if chosen:
        candidates = [chosen]
    elif sys.platform.startswith("linux"):
        candidates = ["egl", "osmesa"]
    else:
        candidates = ["default"]
    failures = []
    for backend in candidates:
        try:
            cls = _context_class(backend)
            # MuJoCo's contexts free themselves in __del__, which reads ``_context``: set it
            # first, so that one whose __init__ failed is collected without a traceback.
            ctx = cls.__new__(cls)
            ctx._context = None
            ctx.__init__(width, height)
            ctx.make_current()
            return ctx, backend
        except Exception as err:
            reason = " ".join(f"{type(err).__name__}: {err}".split())
            needs = _PACKAGES.get(backend, "a working OpenGL driver")
            failures.append(f"MUJOCO_GL={backend} failed ({reason}) and needs {needs}")
    raise RenderBackendError(
        "no offscreen OpenGL backend works for rendering: "
        + "; ".join(failures)
        + ". Install the package named (scripts/setup.sh does on Debian/Ubuntu), or set "
        "MUJOCO_GL to a working backend before importing mujoco."
    )


def _context_class(backend: str) -> Any:
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    elif backend == "glfw":
        from mujoco.glfw import GLContext
    elif backend == "cgl":
        from mujoco.cgl import GLContext
    else:
        from mujoco.gl_context import GLContext
    return GLContext
