"""Gymnasium wrappers. :class:`SodaOptionsEnv` turns a maze env plus a trained GNG into the
SODA SMDP, so that any Gymnasium agent (stable-baselines3 DQN, PPO, ...) can learn over A1.

* actions: ``Discrete(4)``, the four A1 options (trajectory-follow on a_k, then hill-climb);
* observations: the GNG activation vector (eq. 5), or a one-hot of the winner;
* reward: ρ, the (γ-discounted) reward the option collected over its τ primitive steps;
* ``info``: ``tau``, ``primitive_actions``, ``poses``, ``collisions``, ``reason``, ``winner``,
  ``is_success``.

Discounting: a Gymnasium agent discounts by its own γ once per wrapper step, i.e. per option,
not by γ^τ as SMDP Q-learning does (eq. 7). With the paper's γ = 1 for ρ (the default here)
and an agent γ close to 1 the difference is small; ``info["tau"]`` is there for agents that
want the exact SMDP discount.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .agents.checks import check_number
from .agents.features import FeatureMap
from .agents.gng import load_gng
from .agents.interface import GymScanEnv
from .agents.options import OptionConfig, OptionRunner
from .envs.config import NUM_BEAMS
from .envs.layouts import describe
from .errors import ConfigError, EpisodeOver
from .protocol import NUM_ACTIONS

OBSERVATIONS = ("activations", "onehot")


class SodaOptionsEnv(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The SMDP of A1 options over ``env`` (a Gymnasium maze env with a step limit).

    Args:
        env: e.g. ``gymnasium.make("soda_bench/TMaze-v0")`` (its TimeLimit bounds primitive
            steps; an option cut by it ends the episode truncated).
        gng: a GNG file path, a :class:`FeatureMap`, or prototypes (n, 180) in millimetres.
        observation: ``"activations"`` (float32[n], sums to 1) or ``"onehot"`` (the winner).
        options: control-law settings; ``gamma`` discounts rewards inside an option.
    """

    def __init__(
        self,
        env: gym.Env,
        gng: str | Path | FeatureMap | np.ndarray,
        *,
        observation: str = "activations",
        options: OptionConfig | None = None,
        gamma: float = 1.0,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, gng=gng, observation=observation, options=options, gamma=gamma
        )
        if not isinstance(env, gym.Env):
            raise ConfigError(
                f"env={describe(env)} is not allowed; use a Gymnasium maze env, e.g. "
                "gymnasium.make('soda_bench/TMaze-v0')"
            )
        if env.action_space != spaces.Discrete(NUM_ACTIONS):
            raise ConfigError(
                f"env with action space {env.action_space} is not allowed: the options step A0, "
                "Discrete(4) (make the env with action_type='discrete')"
            )
        gym.Wrapper.__init__(self, env)
        if not (isinstance(observation, str) and observation in OBSERVATIONS):
            raise ConfigError(
                f"observation={describe(observation)} is not allowed; use one of {OBSERVATIONS}"
            )
        if options is not None and not isinstance(options, OptionConfig):
            raise ConfigError(
                f"options={describe(options)} is not allowed; use None or an OptionConfig"
            )
        gamma = check_number("gamma", gamma, lo=0.0, hi=1.0, allowed="a number in [0, 1]")
        if isinstance(gng, (str, Path)):
            gng = FeatureMap(load_gng(gng).gng.W)
        elif not isinstance(gng, FeatureMap):
            gng = FeatureMap(gng, beams=NUM_BEAMS)  # checks the array and names what is wrong
        self.features = gng
        self.observation = observation
        self.runner = OptionRunner(GymScanEnv(env), gng, gamma=gamma, config=options)
        self.action_space = spaces.Discrete(NUM_ACTIONS)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(gng.n_units,), dtype=np.float32)
        self._ended: str | None = ""  # why no step may be taken now ("": not reset yet)

    def _obs(self) -> np.ndarray:
        if self.observation == "onehot":
            out = np.zeros(self.features.n_units, dtype=np.float32)
            out[self.runner.winner()] = 1.0
            return out
        return self.features.activations(self.runner.x).astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        winner = self.runner.reset(seed=seed)
        self._ended = None
        return self._obs(), {"winner": winner, "pose": self.runner.pose}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        # Discrete.contains takes True for 1: a bool is no option.
        if isinstance(action, (bool, np.bool_)) or not self.action_space.contains(action):
            raise ConfigError(
                f"action {describe(action)} is not allowed: options are the integers 0..3"
            )
        if self._ended is not None:
            when = (
                "before the first reset()"
                if self._ended == ""
                else f"after the episode {self._ended}"
            )
            raise EpisodeOver(f"step() called {when}; call reset() first")
        res = self.runner.option(int(action))
        if res.terminated:
            self._ended = "terminated (the robot reached the goal)"
        elif res.truncated:
            self._ended = "was truncated (it reached its step limit)"
        info = {
            "tau": res.tau,
            "primitive_actions": res.actions,
            "poses": res.poses,
            "collisions": res.collisions,
            "reason": res.reason,
            "winner": res.winner,
            "is_success": res.terminated,
        }
        return self._obs(), float(res.rho), res.terminated, res.truncated, info
