"""A non-SODA agent's run: its checks, and the one tally of its episodes.

A run's episodes are counted by :class:`EpisodeTally` from each step's reward, info and end
on the env of the agent's space (:mod:`.spaces`), so every agent counts primitive steps (τ
per options step) and episode metrics the same way.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from ...agents.checks import check_int, check_layout
from ...errors import ConfigError
from .registry import AgentEntry, bind
from .zoo import MAX_SB3_SEED

REPORT_EVERY_S = 5.0  # how often a running one-batch run publishes its step count


def check_run(
    agent: str | AgentEntry,
    kind: str,
    *,
    layout: str,
    seed: int,
    budget_steps: int,
    max_episode_steps: int,
    gng: Any,
    hyperparameters: Any = None,
) -> tuple[AgentEntry, int, int, int]:
    """The bound entry of ``agent`` (which must be of ``kind``) and its run's seed, budget and
    episode limit, checked, and a GNG where the agent learns on the options env: a one-line
    ConfigError names a bad one, before anything is built. A bound entry (the runner's) is
    used as it is; a name, or an entry not yet bound, is bound here (:func:`.registry.bind`,
    with ``hyperparameters``)."""
    # (Its fields, not its property: a bound entry's run does not go back to the registry.)
    if isinstance(agent, AgentEntry) and agent.hyperparameters is not None and not hyperparameters:
        entry = agent
    else:
        entry = bind(agent, layout=layout, hyperparameters=hyperparameters)
    if entry.kind != kind:
        what = {"sb3": "a stable-baselines3 agent", "plugin": "a plugin agent (a factory)"}
        raise ConfigError(f"agent {entry.name!r} is not {what.get(kind, kind)}")
    check_layout(layout)
    checked = (
        entry,
        check_int("seed", seed, lo=0, hi=MAX_SB3_SEED, what=" (agents get 32-bit seeds)"),
        check_int("budget_steps", budget_steps, lo=1, hi=10**12),
        check_int("max_episode_steps", max_episode_steps, lo=1),
    )
    if entry.space == "options" and gng is None:
        raise ConfigError(
            f"agent {entry.name!r} needs a GNG (a file or FeatureMap) for the options env"
        )
    return checked


# What a learner did that the protocol refuses, as stored with its run (``runs.outcome``); a
# run with none played by the rules. (A run that spent less than its budget is told from its
# steps, whatever the agent: ``compare`` marks it.)
OUTCOMES = {
    "no-reset": "stepped after an episode had ended without a reset (refused: the run ends there)",
    "past-budget": "stepped on after its budget was spent and its callback had said stop "
    "(refused: the run ends there)",
    "ignored-callback": "stepped past its budget and one more episode without asking its "
    "callback (refused: the run ends there)",
}


@dataclass
class TrainedRun:
    """What a one-batch run (SB3, plugin) did: its finished episodes (the store's episode
    metrics), the primitive steps it spent (unfinished episodes included) and, if it broke
    the protocol, how (an :data:`OUTCOMES` key; its episodes up to then are kept)."""

    episodes: list[dict[str, Any]]
    steps_spent: int
    outcome: str | None = None


def _fresh() -> dict[str, float]:
    return {"return": 0.0, "steps": 0, "decisions": 0, "collisions": 0}


class EpisodeTally:
    """Per-episode metrics of ``n`` envs stepped side by side.

    :meth:`add` takes one env's step; a finished episode becomes a dict of the store's episode
    metrics in :attr:`episodes`, in the order episodes end. :attr:`steps_total` counts
    primitive steps over all envs, finished episodes or not, :attr:`ended` the episodes
    finished (those a caller has taken out of :attr:`episodes` too).
    """

    def __init__(self, n: int = 1) -> None:
        self.steps_total = 0
        self.ended = 0
        self.episodes: list[dict[str, Any]] = []
        self._cur = [_fresh() for _ in range(n)]
        self._t0 = [time.perf_counter()] * n

    def state(self) -> dict[str, Any]:
        """What a checkpoint keeps: the counts and the unfinished episodes (the finished ones
        go to the store with it)."""
        return {
            "steps_total": self.steps_total,
            "ended": self.ended,
            "current": [dict(c) for c in self._cur],
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> EpisodeTally:
        """A tally that goes on from :meth:`state`; an episode in progress then times its wall
        time from here (wall time is a record, not a result)."""
        tally = cls(len(state["current"]))
        tally.steps_total, tally.ended = int(state["steps_total"]), int(state["ended"])
        tally._cur = [dict(c) for c in state["current"]]
        return tally

    def add(self, i: int, reward: float, info: dict[str, Any], done: bool) -> None:
        tau = int(info.get("tau", 1))
        c = self._cur[i]
        c["return"] += float(reward)
        c["steps"] += tau
        c["decisions"] += 1
        c["collisions"] += int(info.get("collisions", info.get("collided", 0)))
        self.steps_total += tau
        if done:
            success = bool(info.get("is_success", False))
            now = time.perf_counter()
            self.episodes.append(
                {**c, "success": success, "truncated": not success, "wall_time": now - self._t0[i]}
            )
            self._t0[i] = now
            self._cur[i] = _fresh()
            self.ended += 1

    def abandon(self, i: int) -> None:
        """Env ``i`` was reset mid-episode: its steps stay spent, the episode is not stored
        (only finished episodes are)."""
        self._cur[i] = _fresh()
        self._t0[i] = time.perf_counter()
