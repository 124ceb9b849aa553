"""Tabular Q-learning on SODA's GNG winner: a soda_bench plugin agent in ~50 lines.

The plugin protocol (docs/plugins.md): a factory ``make(env, *, seed, budget_steps, gng,
**hyperparameters)`` (here the class itself) returning an object whose ``learn(callback)``
steps ``env`` until ``callback()`` returns False. Benchmark it against SODA A1 and PPO:

    soda-bench reproduce --preset quick --out results/ --set budget_steps=3000000 \
        --agents soda-a1,ppo,examples/qlearning_agent.py:QLearning
    soda-bench compare --results results/
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from soda_bench.agents.interface import scan_to_mm


class QLearning:
    """One-step Q-learning over the GNG winner of each scan, ε-greedy over the A0 actions of
    the discrete env (the default ``@discrete``)."""

    def __init__(
        self,
        env: Any,
        *,
        seed: int,
        budget_steps: int,
        gng: Any,
        alpha: float = 0.1,
        gamma: float = 0.999,
        epsilon: float = 0.1,
    ) -> None:
        self.env, self.gng = env, gng
        self.alpha, self.gamma, self.epsilon = alpha, gamma, epsilon
        self.q = np.zeros((gng.n_units, env.action_space.n))
        self.rng = np.random.default_rng(seed)

    def state(self, scan: np.ndarray) -> int:
        return self.gng.winner(scan_to_mm(scan))  # the GNG works in millimetres

    def act(self, s: int) -> int:
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.q.shape[1]))
        return int(self.rng.choice(np.flatnonzero(self.q[s] == self.q[s].max())))

    def learn(self, callback: Callable[[], bool]) -> None:
        obs, _ = self.env.reset()  # the runner seeds the first reset with the run seed
        s = self.state(obs)
        while callback():
            a = self.act(s)
            obs, reward, terminated, truncated, _ = self.env.step(a)
            s_next = self.state(obs)
            target = reward + (0.0 if terminated else self.gamma * self.q[s_next].max())
            self.q[s, a] += self.alpha * (target - self.q[s, a])
            s = s_next
            if terminated or truncated:
                obs, _ = self.env.reset()
                s = self.state(obs)
