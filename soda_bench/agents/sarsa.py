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

from dataclasses import dataclass
from typing import Any

import numpy as np

from .checks import check_bool, check_int, check_number
from .rng import TieRng

Q_INIT_LIMIT = 1e9  # |q_init|: returns are -1 and -5 a step, so any real start value is small


@dataclass(frozen=True)
class SarsaConfig:
    """The paper's Sarsa(λ) settings (§4)."""

    lam: float = 0.9
    alpha: float = 0.2
    gamma: float = 1.0
    q_init: float = 0.0
    truncation_is_terminal: bool = False

    def __post_init__(self) -> None:
        # Stored as floats, so that 1 and 1.0 hash and serialise alike.
        for name in ("lam", "alpha", "gamma"):
            v = check_number(
                f"Sarsa {name}", getattr(self, name), lo=0.0, hi=1.0, allowed="a number in [0, 1]"
            )
            object.__setattr__(self, name, v)
        allowed = f"a finite number in [-{Q_INIT_LIMIT:g}, {Q_INIT_LIMIT:g}]"
        q = check_number(
            "Sarsa q_init", self.q_init, lo=-Q_INIT_LIMIT, hi=Q_INIT_LIMIT, allowed=allowed
        )
        object.__setattr__(self, "q_init", q)
        t = check_bool("Sarsa truncation_is_terminal", self.truncation_is_terminal)
        object.__setattr__(self, "truncation_is_terminal", t)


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
        check_int("n_states", n_states, lo=1)
        check_int("n_actions", n_actions, lo=1)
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
        choose: Any = None,
    ) -> int | None:
        """Learn from one decision; return the next option (None when the episode is over):
        the greedy one, or ``choose(greedy)``'s (an exploring learner's choice, which the
        target then uses, as Sarsa does)."""
        cfg = self.config
        end = terminated or truncated
        if terminated or (truncated and cfg.truncation_is_terminal):
            target, o_next = rho, None
        else:
            o_next = self.greedy(s_next)
            if choose is not None:
                o_next = choose(o_next)
            target = rho + cfg.gamma**tau * self.Q[s_next, o_next]
        delta = target - self.Q[s, o]
        self.e *= cfg.lam if cfg.gamma == 1.0 else cfg.gamma**self._last_tau * cfg.lam
        self.e[s, o] = 1.0
        self._last_tau = tau
        self.Q += self.e * (cfg.alpha * delta)
        return None if end else o_next
