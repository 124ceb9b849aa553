"""The dm-control face of soda_bench: ``soda_bench.dmc.load("tmaze", "navigate")``."""

from .envs.dmc import (
    ALL_TASKS,
    BENCHMARKING,
    EXTRA,
    SUITE,
    TASK_NAMES,
    TASKS_BY_DOMAIN,
    MazePhysics,
    Navigate,
    load,
)

__all__ = [
    "ALL_TASKS",
    "BENCHMARKING",
    "EXTRA",
    "SUITE",
    "TASKS_BY_DOMAIN",
    "TASK_NAMES",
    "MazePhysics",
    "Navigate",
    "load",
]
