"""The env a non-SODA agent learns on, and the one tally of its episodes.

Every agent that is not SODA's own (the SB3 baselines, imported SB3 classes, plugin factories)
learns on the maze env of its *space*:

* ``discrete``: ``gymnasium.make(<layout's id>)``, the A0 actions, observation = the 180
  ranges in metres;
* ``continuous``: the same env with ``action_type="continuous"``;
* ``options``: :class:`~soda_bench.wrappers.SodaOptionsEnv` over the discrete env and the run's
  GNG (the A1 options, observation = GNG activations, ``info["tau"]`` primitive steps a step).

Its episodes are counted by :class:`EpisodeTally` from each step's reward, info and end, so
every agent counts primitive steps (τ per options step) and episode metrics the same way.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ...agents.checks import check_int, check_layout
from ...errors import ConfigError
from .zoo import MAX_SB3_SEED, sb3_env_id

if TYPE_CHECKING:
    from .registry import AgentEntry


def make_env(
    space: str,
    *,
    layout: str,
    max_episode_steps: int,
    gng: Any = None,
    options: Any = None,
    gamma: float = 1.0,
    env_id: str | None = None,
) -> Any:
    """The Gymnasium env of ``space`` (see the module docstring); ``gng`` (a FeatureMap or
    GNG file) and the control-law ``options`` are used by the options space only. ``env_id``:
    the layout's (:func:`.zoo.sb3_env_id`, which a bound entry's factory has already)."""
    import gymnasium as gym

    from ...envs.gym_env import EpisodeEnds
    from ...wrappers import SodaOptionsEnv

    kwargs: dict[str, Any] = {"layout": layout, "max_episode_steps": max_episode_steps}
    if space == "continuous":
        kwargs["action_type"] = "continuous"
    # A step after an episode's end (truncation included) is refused: no learner's steps
    # can be counted in an episode that is over.
    env: gym.Env[Any, Any] = EpisodeEnds(gym.make(env_id or sb3_env_id(layout), **kwargs))
    if space == "options":
        if gng is None:
            raise ConfigError("an agent on the options env needs a GNG (a file or FeatureMap)")
        env = SodaOptionsEnv(env, gng, options=options, gamma=gamma)
    return env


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
    if isinstance(agent, str) or agent.hyperparameters is None or hyperparameters is not None:
        from .registry import bind  # the registry builds on this module: asked for here

        entry = bind(agent, layout=layout, hyperparameters=hyperparameters)
    else:
        entry = agent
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
    primitive steps over all envs, finished episodes or not.
    """

    def __init__(self, n: int = 1) -> None:
        self.steps_total = 0
        self.episodes: list[dict[str, Any]] = []
        self._cur = [_fresh() for _ in range(n)]
        self._t0 = [time.perf_counter()] * n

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

    def abandon(self, i: int) -> None:
        """Env ``i`` was reset mid-episode: its steps stay spent, the episode is not stored
        (only finished episodes are)."""
        self._cur[i] = _fresh()
        self._t0[i] = time.perf_counter()
