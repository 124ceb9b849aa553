import numpy as np
import pytest

from soda_bench.experiments.analysis.stats import (
    bootstrap_ci,
    iqm,
    performance_profile,
    probability_of_improvement,
    probability_of_improvement_ci,
    two_level_bootstrap_ci,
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


# ------------------------------------------------------------ the two-level bootstrap


def test_two_level_bootstrap_with_one_run_per_gng_or_one_gng_is_the_one_level_one():
    x = np.random.default_rng(3).uniform(size=24)
    one = bootstrap_ci(x, seed=5)
    for labels in (np.arange(24)[::-1] * 7, ["g"] * 24):  # 24 singleton GNGs; one GNG
        two = two_level_bootstrap_ci(x, labels, seed=5)
        assert (two.estimate, two.low, two.high) == (one.estimate, one.low, one.high)
        assert two.runs == 24 and two.groups == len(set(labels)) and one.groups is None
    # So does the probability of improvement: one GNG shared by both agents, one GNG against
    # independent runs, and runs as their own groups.
    y = np.random.default_rng(4).uniform(size=10)
    p1 = probability_of_improvement_ci(x, y, seed=2)
    for kw in (
        {"groups_x": [0] * 24, "groups_y": [0] * 10, "paired": True},
        {"groups_x": [0] * 24},
        {"groups_x": range(24), "groups_y": range(10)},
    ):
        p2 = probability_of_improvement_ci(x, y, seed=2, **kw)
        assert (p2.estimate, p2.low, p2.high) == (p1.estimate, p1.low, p1.high), kw


def _clustered(rng, n_gngs, runs, between, within):
    labels = np.repeat(np.arange(n_gngs), runs)
    return rng.normal(0, between, n_gngs)[labels] + rng.normal(0, within, len(labels)), labels


@pytest.mark.parametrize("statistic", [np.mean, iqm])
def test_two_level_interval_is_wider_and_covers_the_true_mean_when_gngs_differ(statistic):
    # 20 GNGs x 4 runs, GNG-to-GNG spread (sd 1) well above the spread within a GNG (sd 0.3);
    # the scores are symmetric about 0, so 0 is the mean and the population IQM.
    rng = np.random.default_rng(7)
    trials, one_covers, two_covers, ratios = 300, 0, 0, []
    for t in range(trials):
        x, labels = _clustered(rng, 20, 4, between=1.0, within=0.3)
        one = bootstrap_ci(x, statistic, reps=500, seed=t)
        two = two_level_bootstrap_ci(x, labels, statistic, reps=500, seed=t)
        assert two.groups == 20 and two.runs == 80
        one_covers += one.low <= 0.0 <= one.high
        two_covers += two.low <= 0.0 <= two.high
        ratios.append((two.high - two.low) / (one.high - one.low))
    # The one-level interval treats 80 correlated runs as independent: about half as wide
    # as it should be, it misses the mean a third of the time. The two-level one is about
    # nominal (a percentile bootstrap over 20 GNGs runs a little narrow: 0.92-0.94 here).
    assert min(ratios) > 1.3 and np.mean(ratios) > 1.7
    assert one_covers / trials < 0.8
    assert 0.88 <= two_covers / trials <= 0.99


def test_two_level_interval_is_conservative_when_gngs_do_not_differ():
    # No GNG effect: resampling runs within resampled GNGs counts the within-GNG spread
    # twice, about sqrt(2 - 1/m) = 1.32 times the one-level width for m = 4 runs per GNG.
    rng = np.random.default_rng(8)
    trials, two_covers, ratios = 200, 0, []
    for t in range(trials):
        x, labels = _clustered(rng, 20, 4, between=0.0, within=1.0)
        one = bootstrap_ci(x, np.mean, reps=500, seed=t)
        two = two_level_bootstrap_ci(x, labels, np.mean, reps=500, seed=t)
        two_covers += two.low <= 0.0 <= two.high
        ratios.append((two.high - two.low) / (one.high - one.low))
    assert 1.2 < np.mean(ratios) < 1.45
    assert two_covers / trials >= 0.95


def test_two_level_bootstrap_with_unequal_gngs_and_its_inputs():
    x = np.array([0.1, 0.2, 0.9, 0.8, 0.85, 0.7, 0.5])
    labels = [3, 3, 1, 1, 1, 1, 8]  # GNGs of 2, 4 and 1 runs
    a = two_level_bootstrap_ci(x, labels, np.mean, reps=300, seed=1)
    assert a == two_level_bootstrap_ci(x, labels, np.mean, reps=300, seed=1)  # seeded
    assert a.groups == 3 and a.runs == 7 and a.estimate == pytest.approx(x.mean())
    assert x.min() <= a.low < a.estimate < a.high <= x.max()
    assert str(a).endswith("(n=7 in 3 groups)")
    for bad, words in (
        ([1, 2], "2 group labels for 7 scores"),
        ("abcdefg", "one label per score"),
        ([{i} for i in range(7)], "hashable"),
    ):
        with pytest.raises(ValueError, match=words):
            two_level_bootstrap_ci(x, bad)
    with pytest.raises(ValueError, match="same groups"):
        probability_of_improvement_ci(x, x, groups_x=labels, groups_y=[3] * 7, paired=True)


def test_paired_probability_of_improvement_resamples_shared_gngs_together():
    # Two agents on the same 10 GNGs, whose GNG moves both: X is Y plus 0.2 on every run.
    # Resampling the GNGs together keeps that; resampling them separately mixes a good GNG
    # of one agent with a bad GNG of the other, and the interval is much wider.
    rng = np.random.default_rng(9)
    y, labels = _clustered(rng, 10, 5, between=1.0, within=0.1)
    x = y + 0.2
    paired = probability_of_improvement_ci(
        x, y, groups_x=labels, groups_y=labels, paired=True, seed=0
    )
    apart = probability_of_improvement_ci(x, y, groups_x=labels, groups_y=labels, seed=0)
    assert paired.estimate == apart.estimate > 0.5
    assert paired.high - paired.low < 0.5 * (apart.high - apart.low)
    assert paired.groups == apart.groups == 10


# ------------------------------------------------------------ compare's output


def _synthetic_store(path, n_gngs, runs_per_gng, episodes=40):
    """A results store of A1, A0, dqn and dqn-options runs with made-up episodes: each GNG
    moves the success rate of the agents that use it."""
    from soda_bench.experiments.design.config import ExperimentConfig
    from soda_bench.experiments.records.runs import DB_NAME
    from soda_bench.experiments.records.store import Store

    agents = ("A1", "A0", "dqn", "dqn-options")
    cfg = ExperimentConfig(
        name="synthetic",
        n_gngs=n_gngs,
        runs_per_gng=runs_per_gng,
        episodes=episodes,
        conditions=agents,
        budget_steps=10_000,
    )
    rng = np.random.default_rng(0)
    with Store(path / DB_NAME) as s:
        s.set_meta("config", cfg.to_json())
        for agent, base in zip(agents, (0.7, 0.3, 0.1, 0.4)):
            for g in cfg.gng_seeds():
                p_gng = np.clip(base + (rng.normal(0, 0.2) if agent != "dqn" else 0), 0, 1)
                for r in range(runs_per_gng):
                    run_id = f"{agent}-g{g}-r{r}"
                    s.ensure_runs(
                        [
                            {
                                "run_id": run_id,
                                "condition": agent,
                                "gng_seed": g,
                                "run_index": r,
                                "run_seed": cfg.run_seed(g, r),
                                "episodes_target": episodes,
                                "config": "{}",
                                "config_hash": "x",
                            }
                        ]
                    )
                    succ = rng.uniform(size=episodes) < np.clip(p_gng + rng.normal(0, 0.05), 0, 1)
                    seed = cfg.run_seed(g, r)
                    rows = [  # store.EPISODE_COLUMNS; return -10 on success, else -100
                        (run_id, agent, g, seed, i, -100.0 + 90 * v, 50, 5, 0, v, 1 - v, 0.0)
                        for i, v in enumerate(succ.astype(int).tolist())
                    ]
                    s.commit_batch(run_id, rows, b"", episodes, finished=True)


def test_compare_shows_both_intervals_and_what_they_rest_on(tmp_path):
    from soda_bench.experiments.analysis.compare import compare, format_comparison

    _synthetic_store(tmp_path, n_gngs=3, runs_per_gng=4)
    result = compare(tmp_path, plots=False)
    text = format_comparison(result)
    assert "95% CI, runs" in text and "95% CI, GNGs→runs" in text
    rows = {r["agent"]: r for r in result["rows"]}
    assert rows["A1"]["gngs"] == 3 and rows["A1"]["runs"] == 12
    assert "12 runs on 3 GNGs (4 each)" in rows["A1"]["basis"]
    # dqn uses no GNG: its runs are independent, and its two intervals are one.
    assert rows["dqn"]["gngs"] == 0 and "no GNG" in rows["dqn"]["basis"]
    for key in ("success", "return"):
        one, two = rows["dqn"][key], rows["dqn"][f"{key}_gng"]
        assert (one.low, one.high) == (two.low, two.high) and two.groups == 12
        assert rows["A1"][f"{key}_gng"].groups == 3
    pairs = {p["y"]: p for p in result["pairs"]}
    assert pairs["A0"]["paired"] and pairs["dqn-options"]["paired"]
    assert not pairs["dqn"]["paired"]
    assert "the same 3 GNGs for both, resampled together" in text
    assert "A1's 3 GNGs and dqn's runs resampled separately" in text
    assert "P(A1 > A0) on final success" in text and "(n = 12 and 12 runs)" in text
    assert format_comparison(compare(tmp_path, plots=False)) == text  # seeded


def test_compare_with_one_gng_says_the_two_intervals_are_one(tmp_path):
    from soda_bench.experiments.analysis.compare import compare, format_comparison

    _synthetic_store(tmp_path, n_gngs=1, runs_per_gng=3)
    result = compare(tmp_path, plots=False)
    for r in result["rows"]:
        for key in ("success", "return"):
            assert (r[key].low, r[key].high) == (r[f"{key}_gng"].low, r[f"{key}_gng"].high)
    for p in result["pairs"]:
        assert (p["p"].low, p["p"].high) == (p["p_gng"].low, p["p_gng"].high)
    text = format_comparison(result)
    assert "3 runs on 1 GNG (seed 0)" in text and "for this GNG only" in text


def test_learned_at_is_the_end_of_the_first_window_that_holds():
    from soda_bench.experiments.analysis.learning import learned_at

    steps = np.full(60, 100.0)
    success = np.zeros(60)
    success[30:] = 1  # episodes 30.. succeed
    assert learned_at(steps, success) == 100.0 * 53  # 23 of 25 (0.92) first in episodes 28..52
    assert learned_at(steps, success, level=0.5) == 100.0 * 43  # 13 of 25 successes
    assert learned_at(steps[:20], success[:20]) is None  # fewer episodes than the window
    assert learned_at(steps, np.zeros(60)) is None


def test_every_agent_has_one_colour_in_every_figure():
    from soda_bench.experiments.analysis.figures import AGENT_COLORS, color_of

    assert color_of("A1") != color_of("A0") and len(set(AGENT_COLORS.values())) == len(AGENT_COLORS)
    assert color_of("mypkg.agents:make") == color_of("mypkg.agents:make")  # stable, by name
    assert color_of("mypkg.agents:make") not in AGENT_COLORS.values()
