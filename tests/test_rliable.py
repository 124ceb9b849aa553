"""Our IQM, one-level bootstrap intervals and probability of improvement against rliable's own
functions on the same scores (rliable: Agarwal et al. 2021, the `test` extra installs it).

The two bootstraps draw different resamples, so their interval ends agree only within
Monte-Carlo error. The tolerance comes from that error: the spread of our interval ends over
``SEEDS`` seeds at the same number of resamples, which is also the spread of rliable's (the
same bootstrap distribution, the same ``REPS``). Every draw is seeded: the test gives the
same numbers each time it runs.
"""

import numpy as np
import pytest

from soda_bench.experiments.analysis.stats import (
    bootstrap_ci,
    iqm,
    probability_of_improvement,
    probability_of_improvement_ci,
)

library = pytest.importorskip("rliable.library", reason="rliable is in the test extra")
metrics = pytest.importorskip("rliable.metrics")

REPS = 4000  # resamples, ours and rliable's (2000 for the probability of improvement, whose
# rliable statistic, scipy's Mann-Whitney U, takes ~2 ms a resample)
SEEDS = 16  # our seeds, for the Monte-Carlo error of an interval end
SIGMAS = 4  # how many Monte-Carlo standard errors apart the two may be


def _rliable(score_dict, func, reps=REPS):
    """rliable's point estimate and percentile interval; its bootstraps draw from numpy's
    global RNG, seeded here and put back as it was."""
    state = np.random.get_state()
    np.random.seed(12345)
    try:
        points, intervals = library.get_interval_estimates(
            score_dict, func, method="percentile", reps=reps
        )
    finally:
        np.random.set_state(state)
    (key,) = score_dict
    return float(np.ravel(points[key])[0]), np.ravel(intervals[key])


def _agree(ours, theirs, wrong):
    """Our interval ends (the mean over SEEDS seeds) lie within SIGMAS Monte-Carlo standard
    errors of rliable's, and so close that a wrong interval would not: ``wrong`` (our 90%
    intervals, same seeds) lies outside that tolerance at one end or both."""
    ends = np.array([[ci.low, ci.high] for ci in ours])
    se = ends.std(axis=0, ddof=1)  # of one interval end at these resamples, ours or rliable's
    tol = SIGMAS * se * np.sqrt(1 + 1 / SEEDS)
    gap = np.abs(ends.mean(axis=0) - theirs)
    assert (gap <= tol).all(), (ends.mean(axis=0), theirs, tol)
    wrong_ends = np.array([[ci.low, ci.high] for ci in wrong]).mean(axis=0)
    assert (np.abs(wrong_ends - theirs) > tol).any(), (wrong_ends, theirs, tol)


SCORES = {
    # 30 runs of success rates, skewed towards 1; 12 runs (the paper's runs per GNG) of
    # returns; 10 runs with ties and outliers.
    "skewed-30": np.random.default_rng(0).beta(5, 1.5, size=30),
    "returns-12": np.random.default_rng(1).normal(-9000, 800, size=12),
    "ties-10": np.array([0.0, 0.0, 0.1, 0.1, 0.1, 0.4, 0.5, 0.5, 0.9, 3.0]),
}


@pytest.mark.parametrize("name", sorted(SCORES))
def test_iqm_and_its_interval_agree_with_rliable(name):
    x = SCORES[name]
    point, interval = _rliable({name: x[:, None]}, lambda s: np.array([metrics.aggregate_iqm(s)]))
    assert iqm(x) == pytest.approx(point, rel=1e-12, abs=1e-12)
    ours = [bootstrap_ci(x, iqm, reps=REPS, seed=s) for s in range(SEEDS)]
    assert all(ci.estimate == iqm(x) for ci in ours)
    wrong = [bootstrap_ci(x, iqm, reps=REPS, confidence=0.9, seed=s) for s in range(SEEDS)]
    _agree(ours, interval, wrong)


def test_probability_of_improvement_and_its_interval_agree_with_rliable():
    x = np.random.default_rng(2).normal(0.3, 1.0, size=20)
    y = np.random.default_rng(3).normal(0.0, 1.0, size=15)
    point, interval = _rliable(
        {"x,y": [x[:, None], y[:, None]]},
        lambda a, b: np.array([metrics.probability_of_improvement(a, b)]),
        reps=2000,
    )
    assert probability_of_improvement(x, y) == pytest.approx(point, rel=1e-12)
    ours = [probability_of_improvement_ci(x, y, reps=2000, seed=s) for s in range(SEEDS)]
    wrong = [
        probability_of_improvement_ci(x, y, reps=2000, confidence=0.9, seed=s) for s in range(SEEDS)
    ]
    _agree(ours, interval, wrong)
    # Ties count half, as in rliable (Mann-Whitney U over n·m).
    a, b = np.array([0.0, 1.0, 1.0]), np.array([1.0, 0.0])
    assert probability_of_improvement(a, b) == pytest.approx(
        float(metrics.probability_of_improvement(a[:, None], b[:, None]))
    )
