"""Top-down RGB frames of a maze model: walls, goal, robot and (switchable) its beams."""

from __future__ import annotations

import contextlib

import mujoco
import numpy as np

from .config import WALL_BORDER
from .gl import make_context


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
            if not isinstance(value, (int, np.integer)) or not 16 <= value <= limit:
                raise ValueError(
                    f"render {name}={value!r} is not allowed; use an integer in [16, {limit}] "
                    "(the model's offscreen buffer)"
                )
        self.model = model
        self.height, self.width = int(height), int(width)
        self._ctx, self.backend = make_context(self.width, self.height)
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

    def render(self, data: mujoco.MjData, *, beams: bool = True) -> np.ndarray:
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
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        return np.flipud(self._rgb).copy()

    def close(self) -> None:
        if self._ctx is not None:
            self._con.free()
            self._ctx.free()
            self._ctx = None

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # at interpreter shutdown GL may be gone already
            self.close()
