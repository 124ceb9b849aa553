"""Top-down RGB frames of a maze model: walls, goal, robot and (switchable) its beams."""

from __future__ import annotations

import atexit
import weakref
from collections.abc import Sequence

import mujoco
import numpy as np

from ..errors import ConfigError
from .config import WALL_BORDER, is_integer
from .gl import make_context
from .layouts import describe

MIN_SIZE = 16  # pixels a side

# Renderers not yet closed. At interpreter exit they are closed by an atexit hook, while the
# modules and the GL library are still whole: a renderer freed later by the garbage collector
# (an env never closed) would find them half torn down and print a traceback.
_LIVE: weakref.WeakSet[MazeRenderer] = weakref.WeakSet()
_hooked = False


def _close_all() -> None:
    for renderer in list(_LIVE):
        try:  # noqa: SIM105 - at exit a GL error has no one to tell, and must print nothing
            renderer.close()
        except Exception:
            pass


def _hook_exit() -> None:
    # Registered after the first GL context exists: atexit runs hooks last-in first-out, so
    # this one runs before the hook MuJoCo's EGL module registers to close the display.
    global _hooked
    if not _hooked:
        atexit.register(_close_all)
        _hooked = True


class MazeRenderer:
    """Renders ``data`` through the model's ``top`` camera into ``(height, width, 3)`` uint8.

    The camera is orthographic; its view height is fitted to the maze for this frame's aspect
    ratio. Needs the data's kinematics and sensors current, which the core keeps so.
    """

    def __init__(self, model: mujoco.MjModel, height: int, width: int) -> None:
        for name, value, limit in (
            ("height", height, model.vis.global_.offheight),
            ("width", width, model.vis.global_.offwidth),
        ):
            if not is_integer(value) or not MIN_SIZE <= value <= limit:
                raise ConfigError(
                    f"render {name}={describe(value)} is not allowed; use an integer in "
                    f"{MIN_SIZE}..{limit} (MuJoCo's offscreen buffer)"
                )
        self.model = model
        self.height, self.width = int(height), int(width)
        self._ctx = None
        self._ctx, self.backend = make_context(self.width, self.height)
        _hook_exit()
        _LIVE.add(self)
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "top")
        # Fit the orthographic view to the maze (plus its frame) at this aspect ratio.
        walls = [i for i in range(model.ngeom) if model.geom(i).name.startswith("wall")]
        lo = (model.geom_pos[walls, :2] - model.geom_size[walls, :2]).min(0)
        hi = (model.geom_pos[walls, :2] + model.geom_size[walls, :2]).max(0)
        span = hi - lo + WALL_BORDER
        model.cam_pos[self._cam.fixedcamid, :2] = (lo + hi) / 2
        model.cam_fovy[self._cam.fixedcamid] = max(span[1], span[0] * self.height / self.width)
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def render(
        self,
        data: mujoco.MjData,
        *,
        beams: bool = True,
        markers: Sequence[tuple[float, float, float]] = (),
    ) -> np.ndarray:
        """The frame; ``markers`` are poses (x, y, heading) drawn as red arrows."""
        self._ctx.make_current()
        self._opt.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = bool(beams)
        mujoco.mjv_updateScene(
            self.model,
            data,
            self._opt,
            self._pert,
            self._cam,
            mujoco.mjtCatBit.mjCAT_ALL,
            self._scene,
        )
        for x, y, th in markers:
            self._add_arrow(x, y, th)
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        return np.flipud(self._rgb).copy()

    def _add_arrow(self, x: float, y: float, th: float) -> None:
        scn = self._scene
        if scn.ngeom >= scn.maxgeom:
            return
        c, s = np.cos(th), np.sin(th)
        # Columns: the arrow's local x, y, z axes in the world; z (its length) = the heading.
        mat = np.column_stack(
            [np.cross([c, s, 0.0], [0.0, 0.0, 1.0]), [0.0, 0.0, 1.0], [c, s, 0.0]]
        )
        geom = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(
            geom,
            mujoco.mjtGeom.mjGEOM_ARROW,
            np.array([0.1, 0.1, 0.45]),
            np.array([x, y, 0.6]),
            mat.ravel(),
            np.array([1.0, 0.15, 0.15, 1.0], dtype=np.float32),
        )
        geom.emission = 0.7  # readable from straight above, whatever the lighting
        scn.ngeom += 1

    def close(self) -> None:
        """Free the GL context and MuJoCo's GPU objects; idempotent."""
        ctx, self._ctx = self._ctx, None
        if ctx is None:
            return
        _LIVE.discard(self)
        try:
            ctx.make_current()  # MuJoCo frees its textures and buffers in the current context
            self._con.free()
        finally:
            ctx.free()

    def __del__(self) -> None:
        # No module globals (contextlib.suppress): at interpreter shutdown they may be None.
        try:  # noqa: SIM105
            self.close()
        except Exception:
            pass
