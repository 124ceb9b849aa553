"""What a SODA learner's episode returns: its record (one row of the experiment's store) and,
when recorded, its trace (the decisions and the primitive path, for figures 6-7). Apart from
:mod:`.soda` so that the learners it drives (:mod:`.bootstrap`) use them without importing
the agent."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class EpisodeStats:
    """What one episode cost and achieved (the per-episode record of the experiment)."""

    episode: int
    return_: float
    steps: int
    decisions: int
    collisions: int
    success: bool
    truncated: bool
    wall_time: float


@dataclass
class EpisodeTrace:
    """A recorded episode: the decisions (state, option, τ, ρ, why it ended, pose at the
    decision) and the primitive path (poses after each step, the start pose first)."""

    decisions: list[dict[str, Any]] = field(default_factory=list)
    path: list[Any] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
