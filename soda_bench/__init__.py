"""soda_bench: a MuJoCo benchmark suite around the SODA T-maze experiment.

Importing the package registers the Gymnasium ids (``soda_bench/TMaze-v0`` and one per shipped
layout) and, if ``MUJOCO_GL`` is unset, picks a headless rendering backend (see
:mod:`soda_bench.envs.gl`). The dm-control face is :mod:`soda_bench.dmc`; SODA with
stable-baselines3's face is ``soda_bench.SODA`` (:mod:`soda_bench.agents.model`, imported when
first named).
"""

from . import jit

jit.configure()  # before any compiled module: numba's cache keyed by the compiled sources

from .envs import MazeConfig, builtin_layouts, load_layout  # noqa: E402 - sets MUJOCO_GL
from .envs.registration import ENV_IDS, register_envs  # noqa: E402

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "SODA", "MazeConfig", "__version__", "builtin_layouts", "load_layout"]


def __getattr__(name: str):  # SODA on first use: the agents' compiled code is not free to load
    if name == "SODA":
        from .agents.model import SODA

        return SODA
    raise AttributeError(f"module 'soda_bench' has no attribute {name!r}")
