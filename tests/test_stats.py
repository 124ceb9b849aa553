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
    assert np.all(lo <= frac) and np.all(frac <= hi)
