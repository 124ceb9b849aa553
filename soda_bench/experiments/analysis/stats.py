"""Aggregate statistics in the style of rliable (Agarwal et al. 2021).

The unit of replication is the independent run: every function takes one score per run (e.g.
a run's success rate over its last 10% of episodes), never per episode. Intervals are
percentile bootstrap intervals. The one-level bootstrap resamples an agent's runs (with one
task, rliable's stratified bootstrap is this plain bootstrap within each agent); the two-level
bootstrap resamples groups of runs (the GNGs that runs share), then the runs within each chosen
group, for runs that are correlated within a group. ``tests/test_rliable.py`` checks the IQM,
the one-level intervals and the probability of improvement against rliable's own functions.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass

import numpy as np

from ...agents.checks import check_int, check_number, shown
from ...errors import ConfigError

MAX_REPS = 1_000_000  # bootstrap resamples: the interval settles long before
_CHUNK = 1 << 22  # at most this many within-group indices drawn at once (memory)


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


def _groups(labels: object, n: int, what: str) -> dict[Hashable, np.ndarray]:
    """Group label -> indices of its scores, groups in order of first appearance."""
    if isinstance(labels, (str, bytes)) or not isinstance(labels, Iterable):
        raise ConfigError(
            f"{what}: groups must be one label per score (e.g. each run's GNG seed), "
            f"got {shown(labels)}"
        )
    labs = list(np.asarray(labels, dtype=object).ravel())
    if len(labs) != n:
        raise ConfigError(
            f"{what}: {len(labs)} group labels for {n} scores; give one label per score "
            "(e.g. each run's GNG seed)"
        )
    members: dict[Hashable, list[int]] = {}
    for i, g in enumerate(labs):
        try:
            members.setdefault(g, []).append(i)
        except TypeError:
            raise ConfigError(
                f"{what}: group labels must be hashable (e.g. GNG seeds), got {shown(g)}"
            ) from None
    return {g: np.array(m) for g, m in members.items()}


def _choose_groups(rng: np.random.Generator, n_groups: int, reps: int) -> np.ndarray:
    """(reps, n_groups): the groups each resample takes, drawn with replacement (one group
    is always itself: no draw)."""
    if n_groups == 1:
        return np.zeros((reps, 1), dtype=np.int64)
    return rng.integers(0, n_groups, size=(reps, n_groups))


def _within(
    rng: np.random.Generator, members: list[np.ndarray], chosen: np.ndarray
) -> np.ndarray | list[np.ndarray]:
    """For each resample (row of ``chosen``), the indices of the runs it takes: as many runs
    as a chosen group has, drawn from it with replacement, for each group chosen. A (reps,
    runs) array when the groups are of one size, else a list of index arrays.

    With one run per group no within-group draw is made, so that resampling ``n`` singleton
    groups takes the same draws as resampling ``n`` runs (:func:`bootstrap_ci`)."""
    sizes = np.array([len(m) for m in members])
    width = int(sizes.max())
    table = np.zeros((len(members), width), dtype=np.int64)
    for k, m in enumerate(members):
        table[k, : len(m)] = m
    reps, n_groups = chosen.shape
    step = max(1, _CHUNK // (n_groups * width))
    if (sizes == width).all():  # balanced: a rectangle of draws
        return np.concatenate(
            [
                table[c[..., None], rng.integers(0, width, size=(*c.shape, width))].reshape(
                    len(c), -1
                )
                for c in (chosen[i : i + step] for i in range(0, reps, step))
            ]
        )
    out: list[np.ndarray] = []
    for start in range(0, reps, step):
        c = chosen[start : start + step]
        n_c = sizes[c][..., None]
        picked = table[c[..., None], rng.integers(0, n_c, size=(*c.shape, width))]
        keep = np.arange(width) < n_c
        out.extend(picked[r][keep[r]] for r in range(len(c)))
    return out


def _replicates(
    statistic: Callable[[np.ndarray], float], x: np.ndarray, idx: np.ndarray | list[np.ndarray]
) -> np.ndarray:
    """``statistic`` of each resample ``x[i]``; the IQM and the mean of a rectangle of
    resamples at once (the same numbers as one by one)."""
    if isinstance(idx, np.ndarray) and statistic in (iqm, np.mean):
        r = x[idx]
        if statistic is iqm:
            r = np.sort(r, axis=1)
            cut = int(0.25 * r.shape[1])
            r = r[:, cut : r.shape[1] - cut]
        return r.mean(axis=1)
    return np.array([statistic(x[i]) for i in idx])


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the scores left after cutting int(n/4) from each end
    (scipy.stats.trim_mean(x, 0.25), as rliable computes it)."""
    x = np.sort(_scores(x, "iqm"))
    n = len(x)
    cut = int(0.25 * n)
    return float(x[cut : n - cut].mean())


@dataclass(frozen=True)
class Interval:
    """A point estimate with its bootstrap interval; ``runs`` scores it rests on, and
    ``groups`` the groups (GNGs) a two-level interval resampled (None: one-level)."""

    estimate: float
    low: float
    high: float
    runs: int
    groups: int | None = None

    def __str__(self) -> str:
        rests = f"n={self.runs}" + ("" if self.groups is None else f" in {self.groups} groups")
        return f"{self.estimate:.3f} [{self.low:.3f}, {self.high:.3f}] ({rests})"


def _interval(
    estimate: float, boots: np.ndarray, confidence: float, runs: int, groups: int | None
) -> Interval:
    a = (1 - confidence) / 2
    return Interval(
        estimate, float(np.quantile(boots, a)), float(np.quantile(boots, 1 - a)), runs, groups
    )


def bootstrap_ci(
    scores: np.ndarray,
    statistic: Callable[[np.ndarray], float] = iqm,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> Interval:
    """Percentile bootstrap interval of ``statistic`` over runs, resampled as independent
    (one level)."""
    x = _scores(scores, "a confidence interval")
    reps, confidence, seed = _resampling(reps, confidence, seed)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(reps, len(x)))
    boots = _replicates(statistic, x, idx)
    return _interval(statistic(x), boots, confidence, len(x), None)


def two_level_bootstrap_ci(
    scores: np.ndarray,
    groups: Iterable[Hashable],
    statistic: Callable[[np.ndarray], float] = iqm,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> Interval:
    """Percentile bootstrap interval of ``statistic`` over runs that come in groups (the runs
    that share a GNG): each resample draws as many groups as there are, with replacement, then
    from each chosen group as many runs as it has, with replacement, and takes ``statistic``
    of the pooled runs. ``groups`` gives each score's group label (e.g. its GNG seed).

    With one run per group, or one group, this is :func:`bootstrap_ci` (the same draws, the
    same interval); with one group it is conditional on that group and says nothing about
    how another would do. Where groups differ it is wider than the one-level interval; where
    they do not, resampling both levels counts the within-group spread twice, so the interval
    is conservative: with m runs per group, about √(2 − 1/m) times the one-level width."""
    x = _scores(scores, "a two-level confidence interval")
    members = list(_groups(groups, len(x), "a two-level confidence interval").values())
    reps, confidence, seed = _resampling(reps, confidence, seed)
    rng = np.random.default_rng(seed)
    idx = _within(rng, members, _choose_groups(rng, len(members), reps))
    boots = _replicates(statistic, x, idx)
    return _interval(statistic(x), boots, confidence, len(x), len(members))


def _poi(x: np.ndarray, y: np.ndarray) -> float:
    diff = x[:, None] - y[None, :]
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


def _poi_replicates(
    x: np.ndarray,
    y: np.ndarray,
    ix: np.ndarray | list[np.ndarray],
    iy: np.ndarray | list[np.ndarray],
) -> np.ndarray:
    """P(X > Y) of each pair of resamples ``x[i]``, ``y[j]``; rectangles of them in blocks
    (the same numbers as one by one)."""
    if not (isinstance(ix, np.ndarray) and isinstance(iy, np.ndarray)):
        return np.array([_poi(x[i], y[j]) for i, j in zip(ix, iy, strict=True)])
    step = max(1, _CHUNK // (ix.shape[1] * iy.shape[1]))
    out = []
    for k in range(0, len(ix), step):
        d = x[ix[k : k + step]][:, :, None] - y[iy[k : k + step]][:, None, :]
        out.append(((d > 0) + 0.5 * (d == 0)).mean(axis=(1, 2)))
    return np.concatenate(out)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) for a random run of each agent, ties counted half (the Mann-Whitney U
    statistic over n·m)."""
    x = _scores(x, "probability of improvement (first agent)")
    y = _scores(y, "probability of improvement (second agent)")
    return _poi(x, y)


def probability_of_improvement_ci(
    x: np.ndarray,
    y: np.ndarray,
    *,
    groups_x: Iterable[Hashable] | None = None,
    groups_y: Iterable[Hashable] | None = None,
    paired: bool = False,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> Interval:
    """P(X > Y) with a bootstrap interval that resamples each agent's runs separately.

    Without groups this is one-level (each agent's runs resampled as independent, as rliable's
    ``StratifiedIndependentBootstrap`` does). ``groups_x`` / ``groups_y`` (one label per run,
    e.g. its GNG seed; None: each run its own group) make it two-level: each agent's groups
    resampled, then the runs within each chosen group. ``paired=True`` says the two agents'
    groups are the same (both agents' runs on the same GNGs): then both resample the same
    groups in each resample, as the design drew them, and the runs within each independently.
    """
    x = _scores(x, "probability of improvement (first agent)")
    y = _scores(y, "probability of improvement (second agent)")
    what = "probability of improvement"
    gx = _groups(range(len(x)) if groups_x is None else groups_x, len(x), f"{what} (first agent)")
    gy = _groups(range(len(y)) if groups_y is None else groups_y, len(y), f"{what} (second agent)")
    if not isinstance(paired, bool):
        raise ConfigError(f"paired must be True or False, got {shown(paired)}")
    if paired and set(gx) != set(gy):
        raise ConfigError(
            f"{what}: paired=True needs the same groups for both agents; the first has "
            f"{len(gx)}, the second {len(gy)}, {len(set(gx) & set(gy))} of them shared"
        )
    reps, confidence, seed = _resampling(reps, confidence, seed)
    rng = np.random.default_rng(seed)
    mx = list(gx.values())
    my = [gy[g] for g in gx] if paired else list(gy.values())
    cx = _choose_groups(rng, len(mx), reps)
    ix = _within(rng, mx, cx)
    iy = _within(rng, my, cx if paired else _choose_groups(rng, len(my), reps))
    boots = _poi_replicates(x, y, ix, iy)
    grouped = groups_x is not None or groups_y is not None
    return _interval(
        _poi(x, y),
        boots,
        confidence,
        min(len(x), len(y)),
        min(len(mx), len(my)) if grouped else None,
    )


def performance_profile(
    scores: np.ndarray, taus: np.ndarray, *, reps: int = 1000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fraction of runs scoring above each threshold τ, with a 95% bootstrap band (one-level:
    runs resampled as independent)."""
    x = _scores(scores, "a performance profile")
    taus = _scores(taus, "performance profile thresholds")
    reps, _, seed = _resampling(reps, 0.5, seed)
    frac = (x[None, :] > taus[:, None]).mean(1)
    rng = np.random.default_rng(seed)
    boots = np.array(
        [(x[rng.integers(0, len(x), len(x))][None, :] > taus[:, None]).mean(1) for _ in range(reps)]
    )
    return frac, np.quantile(boots, 0.025, axis=0), np.quantile(boots, 0.975, axis=0)
