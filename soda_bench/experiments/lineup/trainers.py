"""What trains a one-batch run: a bound entry's trainer by its kind.

Apart from :mod:`.registry`, which the trainers import (for :class:`~.registry.AgentEntry`),
so that the registry does not import them back.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .plugins import train_plugin
from .registry import AgentEntry
from .sb3 import train_sb3


def trainer_for(entry: AgentEntry) -> Callable[..., Any] | None:
    """What trains a one-batch run of ``entry`` start to end, given the entry:
    :func:`.sb3.train_sb3` or :func:`.plugins.train_plugin`; None for SODA's learners, whose
    runs the runner plays batch by batch."""
    if entry.kind == "sb3":
        return train_sb3
    if entry.kind == "plugin":
        return train_plugin
    return None
