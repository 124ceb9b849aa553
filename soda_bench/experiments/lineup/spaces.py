"""The env a non-SODA agent learns on: the maze env of its *space*.

Every agent that is not SODA's own (the SB3 baselines, imported SB3 classes, plugin factories)
learns on

* ``discrete``: ``gymnasium.make(<layout's id>)``, the A0 actions, observation = the 180
  ranges in metres;
* ``continuous``: the same env with ``action_type="continuous"``;
* ``options``: :class:`~soda_bench.wrappers.SodaOptionsEnv` over the discrete env and the run's
  GNG (the A1 options, observation = GNG activations, ``info["tau"]`` primitive steps a step).

A bound agent entry (:func:`.registry.bind`) carries :func:`make_env` of its space as its env
factory.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ...errors import ConfigError
from .zoo import sb3_env_id

SPACES = ("discrete", "continuous", "options")


def make_env(
    space: str,
    *,
    layout: str,
    max_episode_steps: int,
    gng: Any = None,
    options: Any = None,
    gamma: float = 1.0,
    env_id: str | None = None,
    task: Mapping[str, Any] | None = None,
) -> Any:
    """The Gymnasium env of ``space`` (see the module docstring); ``gng`` (a FeatureMap or
    GNG file) and the control-law ``options`` are used by the options space only. ``env_id``:
    the layout's (:func:`.zoo.sb3_env_id`, which a bound entry's factory has already).
    ``task``: the env's further settings, MazeEnv's keywords (the experiment's challenge and
    dynamics: :meth:`~soda_bench.experiments.design.config.ExperimentConfig.task_settings`;
    None or empty: the exact kinematic world)."""
    import gymnasium as gym

    from ...envs.gym_env import EpisodeEnds
    from ...wrappers import SodaOptionsEnv

    kwargs: dict[str, Any] = {"layout": layout, "max_episode_steps": max_episode_steps}
    if space == "continuous":
        kwargs["action_type"] = "continuous"
    kwargs.update(task or {})
    # A step after an episode's end (truncation included) is refused: no learner's steps
    # can be counted in an episode that is over.
    env: gym.Env[Any, Any] = EpisodeEnds(gym.make(env_id or sb3_env_id(layout), **kwargs))
    if space == "options":
        if gng is None:
            raise ConfigError("an agent on the options env needs a GNG (a file or FeatureMap)")
        env = SodaOptionsEnv(env, gng, options=options, gamma=gamma)
    return env
