"""The dm-control face of soda_bench: ``soda_bench.dmc.load("tmaze", "navigate")``."""

from .envs.dmc import ALL_TASKS, SUITE, TASK_NAMES, MazePhysics, Navigate, load

__all__ = ["ALL_TASKS", "SUITE", "TASK_NAMES", "MazePhysics", "Navigate", "load"]
