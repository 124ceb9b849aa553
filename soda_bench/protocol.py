"""The contract between the agent-facing envs and the agents (no dependencies).

The primitive actions A0 (spec §3) and the record of one primitive step. Both the envs and the
agents import these, so neither needs the other to agree on what an action or a step is.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

# A0: a0 forward, a1 backward, a2 turn left (counter-clockwise), a3 turn right.
FORWARD, BACKWARD, LEFT, RIGHT = 0, 1, 2, 3
NUM_ACTIONS = 4
REVERSE = (BACKWARD, FORWARD, RIGHT, LEFT)  # the action that undoes each action
ACTION_NAMES = ("forward", "backward", "left", "right")
# m: what a beam reads when it hits nothing within the sensor's range, or drops out (the
# real-world challenge's dropouts, docs/robustness.md): a reading at the cap says nothing of
# the wall that beam points at.
MAX_RANGE = 8.0


class Transition(NamedTuple):
    """One primitive step as an agent sees it. ``pose`` is for logging only (may be None)."""

    scan: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    collided: bool
    pose: Any = None
