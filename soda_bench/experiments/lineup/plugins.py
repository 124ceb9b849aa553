"""Anyone's agent as experiment runs, through the plugin protocol (``docs/plugins.md``).

A plugin is a factory, named by import path or entry point (:mod:`.registry`)::

    learner = make(env, *, seed, budget_steps, gng, **hyperparameters)
    learner.learn(callback)

``env`` is the Gymnasium maze env of the agent's space (:func:`~.spaces.make_env`), seeded
with the run seed at its first reset; ``gng`` is the run's GNG as a
:class:`~soda_bench.agents.features.FeatureMap` (its ``winner(scan_mm)`` is SODA's state);
``learn`` steps the env as it likes and returns once ``callback()`` returns False, which it
does when ``budget_steps`` primitive steps are spent. The runner counts the steps and records
the episodes from the env itself (:class:`~.agent_env.EpisodeTally`), as for SB3, so a plugin
cannot miscount them. Like an SB3 run, a plugin run is one batch: trained from its seed,
stored when it ends, redone from its seed if interrupted.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym

from ...errors import BudgetSpent, ConfigError, EpisodeOver
from .agent_env import REPORT_EVERY_S, EpisodeTally, TrainedRun, check_run
from .registry import PLUGIN_DOCS, AgentEntry


class RunStopped(BaseException):
    """Raised at every step a learner takes after one was refused: a BaseException, so that a
    learner that catches ``Exception`` cannot step on (``train_plugin`` catches it)."""


class RecordedEnv(gym.Wrapper):
    """The env a plugin gets: the first reset seeded with the run seed, every step tallied,
    and refusals the learner cannot swallow: a step after an episode ended without a reset
    (the inner env's :class:`~soda_bench.errors.EpisodeOver`), a step after the callback said
    stop, and a step past the budget and one more episode by a learner that never asks. The
    first refusal is the project's error; any step after it raises :class:`RunStopped`."""

    def __init__(
        self,
        env: gym.Env,
        tally: EpisodeTally,
        *,
        seed: int,
        limit: int,
        name: str,
    ):
        super().__init__(env)
        self.tally, self._seed, self._limit, self._name = tally, seed, limit, name
        self._seeded = self._in_episode = False
        self.told_to_stop = False  # the callback has returned False
        self.violation: str | None = None  # an OUTCOMES key, once a step was refused
        env.action_space.seed(seed)  # for learners that explore with action_space.sample()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        if self._in_episode:
            self.tally.abandon(0)
        if seed is None and not self._seeded:
            seed = self._seed
        self._seeded = True
        out = self.env.reset(seed=seed, options=options)
        self._in_episode = True
        return out

    def _refuse(self, code: str, err: BaseException) -> None:
        self.violation = code
        raise err

    def step(self, action: Any) -> Any:
        if self.violation is not None:
            raise RunStopped(self.violation)
        if self.told_to_stop:
            self._refuse(
                "past-budget",
                BudgetSpent(
                    f"agent {self._name!r} stepped its env after its callback() returned False "
                    f"(its budget was spent): learn(callback) must return then (see {PLUGIN_DOCS})"
                ),
            )
        if self.tally.steps_total >= self._limit:
            self._refuse(
                "ignored-callback",
                BudgetSpent(
                    f"agent {self._name!r} kept stepping its env {self._limit} primitive steps, "
                    "past its budget and one more episode: its learn(callback) must return once "
                    f"callback() returns False (see {PLUGIN_DOCS})"
                ),
            )
        try:
            obs, reward, terminated, truncated, info = self.env.step(action)
        except EpisodeOver as err:
            self._refuse("no-reset", err)
        done = bool(terminated or truncated)
        self.tally.add(0, float(reward), info, done)
        self._in_episode = not done
        return obs, reward, terminated, truncated, info


def train_plugin(
    agent: str | AgentEntry,
    *,
    layout: str,
    seed: int,
    budget_steps: int,
    max_episode_steps: int,
    gng: Any,
    options: Any = None,
    gamma: float = 1.0,
    hyperparameters: dict[str, Any] | None = None,
    report: Callable[[int], None] | None = None,
    task: Mapping[str, Any] | None = None,
) -> TrainedRun:
    """Train one plugin agent for ``budget_steps`` primitive steps; return its finished
    episodes (dicts of the episode metrics), the steps it spent and how it broke the protocol,
    if it did (its run then ends at the refused step). ``report``, if given, is called now and
    then with the primitive steps spent so far; ``task``: its env's further settings
    (MazeEnv's keywords: the experiment's challenge and dynamics; None: the exact world)."""
    entry, seed, budget_steps, max_episode_steps = check_run(
        agent,
        "plugin",
        hyperparameters=hyperparameters,
        layout=layout,
        seed=seed,
        budget_steps=budget_steps,
        max_episode_steps=max_episode_steps,
        gng=gng,
    )
    params = dict(entry.hyperparameters or {})
    assert entry.make_env is not None  # bound
    env = entry.make_env(
        layout=layout,
        max_episode_steps=max_episode_steps,
        gng=gng,
        options=options,
        gamma=gamma,
        **({"task": task} if task else {}),
    )
    tally = EpisodeTally(1)
    recorded = RecordedEnv(
        env, tally, seed=seed, limit=budget_steps + max_episode_steps, name=entry.name
    )
    last_report = time.perf_counter()

    def callback() -> bool:
        nonlocal last_report
        if report is not None and time.perf_counter() - last_report > REPORT_EVERY_S:
            last_report = time.perf_counter()
            report(tally.steps_total)
        go_on = tally.steps_total < budget_steps
        recorded.told_to_stop |= not go_on
        return go_on

    try:
        learner = entry.target(recorded, seed=seed, budget_steps=budget_steps, gng=gng, **params)
        learn = getattr(learner, "learn", None)
        if not callable(learn):
            raise ConfigError(
                f"agent {entry.name!r}: its factory returned {type(learner).__name__}, which has "
                f"no learn(callback) method (see {PLUGIN_DOCS})"
            )
        try:
            learn(callback)
        except (EpisodeOver, BudgetSpent, RunStopped):
            if recorded.violation is None:  # not a refusal of ours: the learner's own error
                raise
    finally:
        recorded.close()
    return TrainedRun(tally.episodes, tally.steps_total, recorded.violation)
