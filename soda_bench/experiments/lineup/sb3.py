"""stable-baselines3 agents as experiment runs: the same store, seeds and budgets as SODA.

An SB3 run (:func:`train_sb3`) trains for ``budget_steps`` primitive
steps (wrapper steps of the options SMDP count their τ primitive steps) and writes one row per
finished episode. A run is committed to the store in one transaction when it ends: a run killed
midway is redone from its seed on resume, which gives the same episodes (SB3 on the CPU with a
fixed seed and one thread is deterministic). Which agents are shipped, and their
hyperparameter files, is :mod:`.zoo`'s.
"""

from __future__ import annotations

import copy
import time
from typing import Any

from ...agents.checks import check_int
from ...errors import ConfigError
from .agent_env import REPORT_EVERY_S, EpisodeTally, TrainedRun, check_run
from .registry import AgentEntry, bind, resolve
from .zoo import MAX_ENVS


def _callback_class() -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeRecorder(BaseCallback):
        """Per-episode metrics from the env's infos; stops at the primitive-step budget."""

        def __init__(self, budget: int, report: Any = None) -> None:
            super().__init__()
            self.budget = budget
            self.report = report  # called with the primitive steps so far, every few seconds
            self._last_report = time.perf_counter()
            self.tally: EpisodeTally | None = None

        @property
        def steps_total(self) -> int:
            return self.tally.steps_total if self.tally is not None else 0

        @property
        def episodes(self) -> list[dict[str, Any]]:
            return self.tally.episodes if self.tally is not None else []

        def _on_step(self) -> bool:
            loc = self.locals
            infos, rewards, dones = loc["infos"], loc["rewards"], loc["dones"]
            if self.tally is None:
                self.tally = EpisodeTally(len(infos))
            for i, info in enumerate(infos):
                self.tally.add(i, rewards[i], info, dones[i])
            # SB3's schedules (DQN's epsilon decay, learning-rate and clip-range schedules) run
            # on num_timesteps / _total_timesteps. Make that the share of the primitive-step
            # budget spent, so that an options agent, whose steps are options of ~100
            # primitive steps, explores over the same share of its budget as any other.
            n, steps = self.model.num_timesteps, self.tally.steps_total
            if steps and n:
                self.model._total_timesteps = max(n, round(n * self.budget / steps))
            if self.report is not None and time.perf_counter() - self._last_report > REPORT_EVERY_S:
                self._last_report = time.perf_counter()
                self.report(steps)
            return steps < self.budget

    return EpisodeRecorder


def build_model(
    entry: AgentEntry,
    *,
    layout: str,
    seed: int,
    max_episode_steps: int,
    gng: Any = None,
    options: Any = None,
    gamma: float = 1.0,
) -> tuple[Any, Any]:
    """The SB3 model of bound entry ``entry`` (:func:`.registry.bind`) on its env (a vector env
    where it has ``n_envs``), and the env: what a run trains, and what :func:`preflight`
    builds before anything runs. A setting the algorithm refuses is a ConfigError naming the
    agent."""
    import torch

    from .sb3_vec import make_sb3_vec_env, supports_native  # imports SB3

    assert entry.hyperparameters is not None and entry.make_env is not None, "a bound entry"
    name = entry.name
    torch.set_num_threads(1)  # as fast as two threads here, and runs side by side instead
    model_class = entry.target
    params = copy.deepcopy(dict(entry.hyperparameters))  # SB3 may change its kwargs
    policy = params.pop("policy", "MlpPolicy")
    n_envs = check_int(
        "n_envs", params.pop("n_envs", 1), lo=1, hi=MAX_ENVS, what=f" (the {name} hyperparameters)"
    )
    make_env = entry.make_env

    def one_env() -> Any:
        return make_env(
            layout=layout,
            max_episode_steps=max_episode_steps,
            gng=gng,
            options=options,
            gamma=gamma,
        )

    # SB3 seeds env i with seed + i; episodes are recorded in the order they end.
    if n_envs == 1:
        env = one_env()
    elif supports_native(entry.space):  # n robots in one compiled call, the same transitions
        env = make_sb3_vec_env(layout=layout, max_episode_steps=max_episode_steps, n_envs=n_envs)
    else:
        from stable_baselines3.common.vec_env import DummyVecEnv

        env = DummyVecEnv([one_env] * n_envs)
    try:
        model = model_class(policy, env, seed=seed, device="cpu", verbose=0, **params)
    except Exception as err:  # SB3's checks of env and settings: AssertionErrors, mostly
        env.close()
        raise ConfigError(
            f"agent {name!r}: {model_class.__name__} cannot be built on the {entry.space} env "
            f"with these hyperparameters ({type(err).__name__}: "
            f"{' '.join(str(err).split())[:200]})"
        ) from None
    return model, env


def preflight(cfg: Any) -> None:
    """Build every SB3 agent of experiment ``cfg`` once, on its env with a stand-in GNG, so
    that a setting the algorithm refuses (a learning rate of "abc", n_steps 0, a CNN policy
    on scans) is a ConfigError before any GNG is trained or run is started."""
    import numpy as np

    from ...agents.features import FeatureMap

    stand_in = FeatureMap(np.random.default_rng(0).uniform(200.0, 4000.0, (4, 180)))
    for agent in cfg.conditions:
        entry = resolve(agent)
        if entry.kind != "sb3":
            continue
        _, env = build_model(
            bind(entry, layout=cfg.layout, hyperparameters=cfg.hyperparams.get(agent)),
            layout=cfg.layout,
            seed=0,
            max_episode_steps=cfg.max_episode_steps,
            gng=stand_in,
            options=cfg.options,
            gamma=cfg.sarsa.gamma,
        )
        env.close()


def train_sb3(
    agent: str | AgentEntry,
    *,
    layout: str,
    seed: int,
    budget_steps: int,
    max_episode_steps: int,
    gng_path: Any = None,
    options: Any = None,
    gamma: float = 1.0,
    hyperparameters: dict[str, Any] | None = None,
    report: Any = None,
) -> TrainedRun:
    """Train one SB3 agent (a shipped baseline's name, an SB3 class's import path, see
    :mod:`.registry`, or a bound entry); return its finished episodes (dicts of the episode
    metrics) and the primitive steps it spent.

    ``gng_path`` (a file or a FeatureMap) is needed on the options env; ``hyperparameters``
    are an imported class's (the shipped baselines' come from ``baselines/``; a bound entry
    has its own); ``report``, if given, is called now and then with the primitive steps
    trained so far."""
    entry, seed, budget_steps, max_episode_steps = check_run(
        agent,
        "sb3",
        hyperparameters=hyperparameters,
        layout=layout,
        seed=seed,
        budget_steps=budget_steps,
        max_episode_steps=max_episode_steps,
        gng=gng_path,
    )
    model, env = build_model(
        entry,
        layout=layout,
        seed=seed,
        max_episode_steps=max_episode_steps,
        gng=gng_path,
        options=options,
        gamma=gamma,
    )
    recorder = _callback_class()(budget_steps, report)
    # Options steps are worth many primitive steps: the callback, not total_timesteps, stops.
    model.learn(total_timesteps=budget_steps, callback=recorder)
    env.close()
    return TrainedRun(recorder.episodes, recorder.steps_total)
