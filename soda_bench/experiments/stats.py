"""Aggregate statistics in the style of rliable (Agarwal et al. 2021).

The unit of replication is the independent run: every function takes one score per run (e.g.
a run's success rate over its last 10% of episodes), never per episode. Intervals are
percentile bootstrap intervals over runs; with one task, the stratified bootstrap is the plain
bootstrap within each agent.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the scores left after cutting int(n/4) from each end
    (scipy.stats.trim_mean(x, 0.25), as rliable computes it)."""
    x = np.sort(np.asarray(x, dtype=float).ravel())
    n = len(x)
    if n == 0:
        raise ValueError("iqm of no scores")
    cut = int(0.25 * n)
    return float(x[cut : n - cut].mean())


@dataclass(frozen=True)
class Interval:
    estimate: float
    low: float
    high: float
    runs: int

    def __str__(self) -> str:
        return f"{self.estimate:.3f} [{self.low:.3f}, {self.high:.3f}] (n={self.runs})"


def bootstrap_ci(
    scores: np.ndarray,
    statistic: Callable[[np.ndarray], float] = iqm,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> Interval:
    """Percentile bootstrap interval of ``statistic`` over runs."""
    x = np.asarray(scores, dtype=float).ravel()
    if len(x) == 0:
        raise ValueError("a confidence interval needs at least one run")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(reps, len(x)))
    boots = np.array([statistic(x[i]) for i in idx])
    a = (1 - confidence) / 2
    return Interval(
        statistic(x), float(np.quantile(boots, a)), float(np.quantile(boots, 1 - a)), len(x)
    )


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) for a random run of each agent, ties counted half (the Mann-Whitney U
    statistic over n·m)."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if len(x) == 0 or len(y) == 0:
        raise ValueError("probability of improvement needs runs of both agents")
    diff = x[:, None] - y[None, :]
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


def probability_of_improvement_ci(
    x: np.ndarray, y: np.ndarray, *, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> Interval:
    """P(X > Y) with a bootstrap interval resampling the runs of each agent separately."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    rng = np.random.default_rng(seed)
    boots = [
        probability_of_improvement(
            x[rng.integers(0, len(x), len(x))], y[rng.integers(0, len(y), len(y))]
        )
        for _ in range(reps)
    ]
    a = (1 - confidence) / 2
    return Interval(
        probability_of_improvement(x, y),
        float(np.quantile(boots, a)),
        float(np.quantile(boots, 1 - a)),
        min(len(x), len(y)),
    )


def performance_profile(
    scores: np.ndarray, taus: np.ndarray, *, reps: int = 1000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fraction of runs scoring above each threshold τ, with a 95% bootstrap band."""
    x = np.asarray(scores, dtype=float).ravel()
    taus = np.asarray(taus, dtype=float)
    frac = (x[None, :] > taus[:, None]).mean(1)
    rng = np.random.default_rng(seed)
    boots = np.array(
        [(x[rng.integers(0, len(x), len(x))][None, :] > taus[:, None]).mean(1) for _ in range(reps)]
    )
    return frac, np.quantile(boots, 0.025, axis=0), np.quantile(boots, 0.975, axis=0)
