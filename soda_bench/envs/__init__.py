"""The maze world: layouts, MJCF, the simulation core and its Gymnasium and dm-control faces."""

from .gl import set_default_backend

set_default_backend()  # before anything imports mujoco

from .config import MazeConfig  # noqa: E402
from .layouts import Layout, builtin_layouts, parse_layout  # noqa: E402
from .loading import load_layout  # noqa: E402

__all__ = ["Layout", "MazeConfig", "builtin_layouts", "load_layout", "parse_layout"]
