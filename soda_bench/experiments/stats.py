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

from ..agents.checks import check_int, check_number, shown
from ..errors import ConfigError

MAX_REPS = 1_000_000  # bootstrap resamples: the interval settles long before


def _scores(x: object, what: str) -> np.ndarray:
    """Scores as a flat float array, or a ConfigError: numbers only, finite, at least one."""
    try:
        a = np.asarray(x, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be numbers (one score per run), got {shown(x)}") from None
    if len(a) == 0:
        raise ConfigError(f"{what}: no scores; give one score per run (at least one run)")
    if not np.isfinite(a).all():
        raise ConfigError(f"{what}: {int((~np.isfinite(a)).sum())} scores are NaN or infinite")
    return a


def _resampling(reps: object, confidence: object, seed: object) -> tuple[int, float, int]:
    """The bootstrap's settings, checked."""
    c = check_number("confidence", confidence, lo=0.0, hi=1.0, allowed="a number in (0, 1)")
    if c in (0.0, 1.0):
        raise ConfigError(f"confidence={confidence!r} is not allowed; use a number in (0, 1)")
    return (
        check_int("reps", reps, lo=1, hi=MAX_REPS),
        c,
        check_int("seed", seed, lo=0, hi=2**63 - 1),
    )


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the scores left after cutting int(n/4) from each end
    (scipy.stats.trim_mean(x, 0.25), as rliable computes it)."""
    x = np.sort(_scores(x, "iqm"))
    n = len(x)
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
    x = _scores(scores, "a confidence interval")
    reps, confidence, seed = _resampling(reps, confidence, seed)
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
    x = _scores(x, "probability of improvement (first agent)")
    y = _scores(y, "probability of improvement (second agent)")
    diff = x[:, None] - y[None, :]
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


def probability_of_improvement_ci(
    x: np.ndarray, y: np.ndarray, *, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> Interval:
    """P(X > Y) with a bootstrap interval resampling the runs of each agent separately."""
    x = _scores(x, "probability of improvement (first agent)")
    y = _scores(y, "probability of improvement (second agent)")
    reps, confidence, seed = _resampling(reps, confidence, seed)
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
    x = _scores(scores, "a performance profile")
    taus = _scores(taus, "performance profile thresholds")
    reps, _, seed = _resampling(reps, 0.5, seed)
    frac = (x[None, :] > taus[:, None]).mean(1)
    rng = np.random.default_rng(seed)
    boots = np.array(
        [(x[rng.integers(0, len(x), len(x))][None, :] > taus[:, None]).mean(1) for _ in range(reps)]
    )
    return frac, np.quantile(boots, 0.025, axis=0), np.quantile(boots, 0.975, axis=0)
