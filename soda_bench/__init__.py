"""soda_bench: a MuJoCo benchmark suite around the SODA T-maze experiment.

Importing the package registers the Gymnasium ids (``soda_bench/TMaze-v0`` and one per shipped
layout) and, if ``MUJOCO_GL`` is unset, picks a headless rendering backend (see
:mod:`soda_bench.envs.gl`). The dm-control face is :mod:`soda_bench.dmc`.
"""

from . import jit

jit.configure()  # before any compiled module: numba's cache keyed by the compiled sources

from .envs import MazeConfig, builtin_layouts, load_layout  # noqa: E402 - sets MUJOCO_GL
from .envs.registration import ENV_IDS, register_envs  # noqa: E402

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "MazeConfig", "__version__", "builtin_layouts", "load_layout"]
