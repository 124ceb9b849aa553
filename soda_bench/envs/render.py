"""Top-down RGB frames of a maze model: walls, goal, robot and (switchable) its beams."""

from __future__ import annotations

import atexit
import weakref
from collections.abc import Sequence

import mujoco
import numpy as np

from ..errors import ConfigError
from .config import WALL_BORDER, is_integer
from .gl import make_renderer
from .layouts import describe

MIN_SIZE = 16  # pixels a side
MAX_MARKERS = 2000  # decision markers a frame shows; later ones are left out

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
        self._renderer = None
        # The scene holds the model's geoms, one ray per rangefinder beam and the markers.
        self._renderer, self.backend = make_renderer(
            model,
            self.height,
            self.width,
            max_geom=model.ngeom + model.nsensor + MAX_MARKERS,
        )
        _hook_exit()
        _LIVE.add(self)
        self._opt = mujoco.MjvOption()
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

    def render(
        self,
        data: mujoco.MjData,
        *,
        beams: bool = True,
        markers: Sequence[tuple[float, float, float]] = (),
    ) -> np.ndarray:
        """The frame, a new array; ``markers`` are poses (x, y, heading) drawn as red arrows
        (the first :data:`MAX_MARKERS`)."""
        renderer = self._renderer
        if renderer is None:
            raise RuntimeError("MazeRenderer.render() called after close()")
        self._opt.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = bool(beams)
        renderer.update_scene(data, camera=self._cam, scene_option=self._opt)
        for x, y, th in markers:
            self._add_arrow(renderer.scene, x, y, th)
        return renderer.render()

    @staticmethod
    def _add_arrow(scn: mujoco.MjvScene, x: float, y: float, th: float) -> None:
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
        renderer, self._renderer = self._renderer, None
        if renderer is None:
            return
        _LIVE.discard(self)
        renderer.close()

    def __del__(self) -> None:
        # No module globals (contextlib.suppress): at interpreter shutdown they may be None.
        try:  # noqa: SIM105
            self.close()
        except Exception:
            pass
