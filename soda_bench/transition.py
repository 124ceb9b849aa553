"""The step record shared by the agent-facing envs and the agents (no dependencies)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class Transition(NamedTuple):
    """One primitive step as an agent sees it. ``pose`` is for logging only (may be None)."""

    scan: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    collided: bool
    pose: Any = None
