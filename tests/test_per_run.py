"""`soda-bench runs`: each run beside the run of another agent with the same seeds, from the
published directories of the quick design's learners."""

from pathlib import Path

import numpy as np
import pytest

import soda_bench
from soda_bench.experiments.analysis.per_run import format_per_run, per_run, reached_at

PUBLISHED = Path(soda_bench.__file__).resolve().parents[1] / "published"


def test_reached_at_is_the_episode_that_closes_the_first_window_at_the_level():
    success = np.r_[np.zeros(150), np.ones(100)]
    assert reached_at(success, 0.5) == 200  # episodes 101-200: 50 of 100
    assert reached_at(success, 0.9) == 240
    assert reached_at(success[:160], 0.5) is None
    assert reached_at(np.ones(99), 0.5) is None  # shorter than a window


def test_runs_of_the_same_seeds_are_found_by_their_gng_and_index():
    from soda_bench.experiments.analysis.per_run import _seeds

    assert _seeds("A2-g0-r1") == _seeds("dqn-options-g0-r1") == "g0-r1"
    assert _seeds("A1-g10-r11") == "g10-r11"


def test_a_learner_beside_a1s_runs_of_the_same_seeds():
    quick, ctx = PUBLISHED / "learners-quick", PUBLISHED / "a2-context-quick"
    if not (quick.is_dir() and ctx.is_dir()):
        pytest.skip("the published directories are not in this checkout (an installed wheel)")
    result = per_run([quick, ctx], agents=["A2", "A1A0"])
    rows = {r["run"]: r for r in result["rows"]}
    r1 = rows[f"A2-g0-r1 ({ctx})"]
    assert (r1["final"], round(r1["steps"]), r1["least"]) == (1.0, 981, 548)
    assert (r1["at50"], r1["at90"], r1["differs_from"]) == (407, 485, 331)
    assert (r1["against"]["final"], round(r1["against"]["steps"])) == (1.0, 3636)
    # GNG 1's runs never get past A1: every episode is A1's.
    assert rows[f"A2-g1-r0 ({quick})"]["differs_from"] is None
    assert rows["A1A0-g1-r2"]["differs_from"] is None  # in one directory only: no label
    text = format_per_run(result)
    assert "| A2-g0-r1 (" in text and "A1's run of the same seeds" in text


def test_runs_refuses_directories_whose_seeds_are_other_runs_and_unknown_agents():
    quick, paper = PUBLISHED / "learners-quick", PUBLISHED / "paper"
    if not (quick.is_dir() and paper.is_dir()):
        pytest.skip("the published directories are not in this checkout (an installed wheel)")
    with pytest.raises(ValueError, match=r"differ in episodes \(500 vs 5000\)"):
        per_run([quick, paper])
    with pytest.raises(ValueError, match=r"no finished runs of \['PPO'\].*agents with runs"):
        per_run([quick], agents=["PPO"])


def test_parts_say_where_a_runs_next_episode_spends_its_steps():
    from soda_bench.experiments.analysis.report import replay_episode
    from soda_bench.experiments.records.results import open_results

    quick, ctx = PUBLISHED / "learners-quick", PUBLISHED / "a2-context-quick"
    if not (quick.is_dir() and ctx.is_dir()):
        pytest.skip("the published directories are not in this checkout (an installed wheel)")
    result = per_run([quick, ctx], agents=["A2"], parts=True)
    row = next(r for r in result["rows"] if r["run"] == f"A2-g0-r2 ({ctx})")
    a2, a1 = row["parts"], row["against"]["parts"]
    assert a2["learned_climbing"] > 0 and a1["learned_climbing"] == 0  # A1 only probes
    assert a1["trajectory_following"] > 0 and a1["hill_climbing"] > a1["trajectory_following"]
    store, cfg = open_results(ctx)
    with store:
        run = next(r for r in store.runs() if r["run_id"] == "A2-g0-r2")
        ep = replay_episode(store, cfg, run)
    assert sum(a2.values()) == ep["steps"] and ep["parts"] == a2
    assert "next episode: TF / HC / learned" in format_per_run(result)
