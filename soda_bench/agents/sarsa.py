"""Tabular SMDP Sarsa(λ) (eqs. 2–4, 6–7) with replacing traces and greedy random tie-breaking.

Per decision (s, o) → (ρ, τ, s'):
    o' = greedy(s')                       (none if s' is terminal)
    δ  = ρ + γ^τ Q(s', o') − Q(s, o)      (Q(terminal) = 0)
    e  ← γ^τ' λ e;  e(s, o) ← 1           (eqs. 2–3: decay once per decision, then replace;
                                           τ' the previous option's duration, so γ^τ' = 1
                                           at the paper's γ = 1)
    Q  ← Q + α δ e                        (eq. 4)
On truncation the target bootstraps from Q(s', ·) by default; ``truncation_is_terminal``
treats it as terminal instead. The A0 condition is this learner with one-step options.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .rng import TieRng


@dataclass(frozen=True)
class SarsaConfig:
    """The paper's Sarsa(λ) settings (§4)."""

    lam: float = 0.9
    alpha: float = 0.2
    gamma: float = 1.0
    q_init: float = 0.0
    truncation_is_terminal: bool = False

    def __post_init__(self) -> None:
        for name in ("lam", "alpha", "gamma"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"Sarsa {name}={v!r} is not allowed; use a number in [0, 1]")
        if not isinstance(self.truncation_is_terminal, bool):
            raise ValueError(
                f"Sarsa truncation_is_terminal={self.truncation_is_terminal!r}: use True or False"
            )
        if not (isinstance(self.q_init, (int, float)) and math.isfinite(self.q_init)):
            raise ValueError(f"Sarsa q_init={self.q_init!r} is not allowed; use a finite number")


class SmdpSarsa:
    """Q[state, option] and its eligibility traces."""

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        config: SarsaConfig | None = None,
        *,
        rng: TieRng | None = None,
    ) -> None:
        if n_states < 1 or n_actions < 1:
            raise ValueError(f"need n_states >= 1 and n_actions >= 1, got {n_states}, {n_actions}")
        self.config = config or SarsaConfig()
        self.Q = np.full((n_states, n_actions), float(self.config.q_init))
        self.e = np.zeros_like(self.Q)
        self._last_tau = 0
        self.rng = rng if rng is not None else TieRng()

    def greedy(self, s: int) -> int:
        """argmax_o Q(s, o), ties broken uniformly at random."""
        q = self.Q[s].tolist()  # a handful of values: plain Python beats numpy here
        top = max(q)
        best = [i for i, v in enumerate(q) if v == top]
        return best[0] if len(best) == 1 else best[self.rng.integers(len(best))]

    def begin_episode(self, s: int) -> int:
        """Clear the traces and choose the first option."""
        self.e[:] = 0.0
        self._last_tau = 0
        return self.greedy(s)

    def update(
        self,
        s: int,
        o: int,
        rho: float,
        tau: int,
        s_next: int,
        *,
        terminated: bool = False,
        truncated: bool = False,
    ) -> int | None:
        """Learn from one decision; return the next option (None when the episode is over)."""
        cfg = self.config
        end = terminated or truncated
        if terminated or (truncated and cfg.truncation_is_terminal):
            target, o_next = rho, None
        else:
            o_next = self.greedy(s_next)
            target = rho + cfg.gamma**tau * self.Q[s_next, o_next]
        delta = target - self.Q[s, o]
        self.e *= cfg.lam if cfg.gamma == 1.0 else cfg.gamma**self._last_tau * cfg.lam
        self.e[s, o] = 1.0
        self._last_tau = tau
        self.Q += self.e * (cfg.alpha * delta)
        return None if end else o_next
