"""Choosing MuJoCo's offscreen OpenGL backend (``MUJOCO_GL``) and making a renderer on it.

``MUJOCO_GL`` must be set before ``mujoco`` or ``dm_control`` is imported, so importing
``soda_bench`` picks a default when (and only when) the user has not set one: on Linux ``egl``
if libEGL is installed, else ``osmesa`` if libOSMesa is; elsewhere MuJoCo's own default
(CGL on macOS, WGL on Windows). A value the user set is always respected.
"""

from __future__ import annotations

import contextlib
import ctypes.util
import functools
import os
import sys
import threading
from typing import TYPE_CHECKING, Any

from ..errors import SodaBenchError

if TYPE_CHECKING:  # not at run time: this module is imported before mujoco, to set MUJOCO_GL
    import mujoco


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


def make_renderer(
    model: mujoco.MjModel, height: int, width: int, *, max_geom: int
) -> tuple[mujoco.Renderer, str]:
    """A :class:`mujoco.Renderer` of ``height`` x ``width`` pixels whose scene holds
    ``max_geom`` geoms, and the backend of its OpenGL context.

    Tries ``MUJOCO_GL`` if set, else EGL then OSMesa on Linux; raises
    :class:`RenderBackendError` (one line) naming the system package each failed backend needs.
    The size is the caller's to check (``mujoco.Renderer`` raises a multi-line ValueError).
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
            return _renderer_on(_context_class(backend), model, height, width, max_geom), backend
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


_SWAP = threading.Lock()
_ABSENT = object()


def _renderer_on(
    context_cls: type, model: mujoco.MjModel, height: int, width: int, max_geom: int
) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` whose GL context is a ``context_cls``.

    ``mujoco.Renderer`` takes no context: it makes one of the class that its module
    ``gl_context`` chose from ``MUJOCO_GL`` when ``mujoco`` was first imported (glfw, not EGL,
    where ``mujoco`` came before ``soda_bench`` set a default). So for the constructor's
    duration, under a lock, that module attribute is this backend's class, then restored.
    """
    import mujoco

    glc = getattr(sys.modules[mujoco.Renderer.__module__], "gl_context", None)
    with _SWAP:
        saved = getattr(glc, "GLContext", _ABSENT)
        if glc is not None:  # a MuJoCo without the attribute keeps its own MUJOCO_GL choice
            glc.GLContext = _freeable(context_cls)
        try:
            # Renderer.__del__ closes it and reads these two: set them first, so that one whose
            # __init__ failed is collected without a traceback (MuJoCo 3.3 sets them late).
            renderer = mujoco.Renderer.__new__(mujoco.Renderer)
            renderer._gl_context = renderer._mjr_context = None
            try:
                renderer.__init__(model, height, width, max_geom=max_geom)
            except BaseException:
                with contextlib.suppress(Exception):  # the error to raise is __init__'s
                    renderer.close()
                raise
        finally:
            if glc is not None:
                if saved is _ABSENT:
                    del glc.GLContext
                else:
                    glc.GLContext = saved
    return renderer


@functools.cache
def _freeable(cls: type) -> type:
    # MuJoCo's contexts free themselves in __del__, which reads ``_context``: a class default,
    # so that one whose __init__ failed (no EGL device, say) is collected without a traceback.
    return type(f"Freeable{cls.__name__}", (cls,), {"_context": None})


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
