import numpy as np
import pytest

from soda_bench.experiments.stats import (
    bootstrap_ci,
    iqm,
    performance_profile,
    probability_of_improvement,
    probability_of_improvement_ci,
)


def test_iqm_of_known_arrays():
    assert iqm(np.arange(1, 9)) == 4.5  # mean of 3, 4, 5, 6
    assert iqm([5.0]) == 5.0
    assert iqm([0, 0, 0, 100]) == 0.0  # the outlier is cut
    scipy_stats = pytest.importorskip("scipy.stats")
    x = np.random.default_rng(0).normal(size=37)
    assert iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25))
    with pytest.raises(ValueError):
        iqm([])


def test_bootstrap_interval_covers_the_true_mean_at_about_the_nominal_rate():
    rng = np.random.default_rng(1)
    covered = 0
    trials = 300
    for t in range(trials):
        x = rng.normal(loc=2.0, scale=1.0, size=30)
        ci = bootstrap_ci(x, np.mean, reps=500, seed=t)
        covered += ci.low <= 2.0 <= ci.high
        assert ci.runs == 30
    assert 0.89 <= covered / trials <= 0.99


def test_probability_of_improvement():
    assert probability_of_improvement([2, 3], [1, 1]) == 1.0
    assert probability_of_improvement([1, 1], [1, 1]) == 0.5
    assert probability_of_improvement([0, 2], [1, 1]) == 0.5
    ci = probability_of_improvement_ci(np.ones(10), np.zeros(10))
    assert (ci.estimate, ci.low, ci.high) == (1.0, 1.0, 1.0)


def test_performance_profile():
    frac, lo, hi = performance_profile([0.1, 0.5, 0.9, 1.0], np.array([0.0, 0.5, 0.95]))
    assert frac.tolist() == [1.0, 0.5, 0.25]
    # A resample of the 4 runs counts Binomial(4, frac) of them above tau. tau = 0: all, always.
    # tau = 0.5: none or all 4 each have probability 1/16 > 2.5%, so the band is [0, 1].
    # tau = 0.95: none has probability 0.32; 3 or more 0.051 but all 4 only 0.004: [0, 0.75].
    assert lo.tolist() == [1.0, 0.0, 0.0] and hi.tolist() == [1.0, 1.0, 0.75]


def test_performance_profile_band_covers_the_true_fraction_at_about_the_nominal_rate():
    rng = np.random.default_rng(2)
    trials, covered = 200, 0
    for t in range(trials):
        scores = rng.uniform(size=40)  # the true fraction above 0.3 is 0.7
        _, lo, hi = performance_profile(scores, np.array([0.3]), reps=500, seed=t)
        covered += bool(lo[0] <= 0.7 <= hi[0])
    assert 0.88 <= covered / trials <= 0.99
