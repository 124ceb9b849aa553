"""The robustness figure from the published quick-design challenge runs: the levels in the
challenge's order, each agent's GNG-level mean and s.e., and the refusals."""

from pathlib import Path

import numpy as np
import pytest

from soda_bench.experiments.analysis.compare import final_scores
from soda_bench.experiments.analysis.robustness import (
    format_robustness,
    robustness,
    write_robustness,
)
from soda_bench.experiments.records.results import open_results

PUBLISHED = Path(__file__).resolve().parents[1] / "published"
QUICK = {
    level: PUBLISHED / f"challenge-quick-{level}" for level in ("none", "easy", "medium", "hard")
}


def test_the_levels_come_in_order_and_each_value_is_the_gngs_mean(tmp_path):
    given = [QUICK["hard"], QUICK["none"], QUICK["medium"], QUICK["easy"]]  # any order
    result, paths = write_robustness(given, tmp_path / "rob")
    assert result["levels"] == ["none", "easy", "medium", "hard"]
    assert result["agents"] == ["A0", "A1"] and result["units"]["A1"] == "GNGs"
    for level, path in QUICK.items():
        s = final_scores(path)["A1"]
        by_gng = [s["success"][s["gng_seed"] == g].mean() for g in np.unique(s["gng_seed"])]
        mean, se, n = result["rows"][level]["A1"]["completion"]
        assert mean == pytest.approx(np.mean(by_gng)) and n == len(by_gng) == 2
        assert se == pytest.approx(np.std(by_gng, ddof=1) / np.sqrt(2))
    assert {p.suffix for p in paths} == {".png", ".pdf", ".md"}
    assert all(p.stat().st_size > 1000 for p in paths if p.suffix != ".md")
    table = format_robustness(result)
    assert table.count("\n| A1 |") == 4 and "| A1 | none |" in table
    for level in QUICK:  # a run reaches 0.9 no sooner than 0.5: so do the medians
        half, half_got, n = result["rows"][level]["A1"]["to_50"]
        learned, learned_got, _ = result["rows"][level]["A1"]["to_90"]
        assert n == 6 and learned >= half and learned_got <= half_got
    # GNG 0's three A1 runs learn in the exact world, GNG 1's do not: the median is beyond
    # the runs' episodes where half never got there
    assert result["rows"]["none"]["A1"]["to_90"][1] == 3
    assert "— (3 of 6)" in table


def test_levels_of_two_experiments_or_one_level_twice_are_refused(tmp_path):
    with pytest.raises(ValueError, match="differ in options"):
        robustness([QUICK["none"], PUBLISHED / "challenge-quick-easy-margin"])
    with pytest.raises(ValueError, match="agent 'A0' has runs at the level 'none' in both"):
        robustness([QUICK["none"], QUICK["none"]])
    with pytest.raises(ValueError, match="inside the published directory"):
        write_robustness([QUICK["none"]], QUICK["none"] / "figures")


def test_a_level_may_come_from_several_directories_and_a_larger_design_is_read_on_the_common_runs():
    """The paper design's exact runs (12 a GNG, A2 and A1A0 in directories of their own) beside
    the challenge's (2 a GNG): each agent at `none` is read on runs 0-1 of each GNG, and its
    value is those runs' GNG-level mean."""
    paper = PUBLISHED / "paper"
    result = robustness(
        [paper, PUBLISHED / "paper-a2-replay-probe", PUBLISHED / "challenge-medium"]
    )
    assert result["design"] == {"gng_seeds": list(range(10)), "runs_per_gng": 2}
    assert result["levels"] == ["none", "medium"]
    assert result["sources"]["A2 at none"].endswith("paper-a2-replay-probe")
    s = final_scores(paper)["A1"]
    store, _ = open_results(paper)
    with store:
        runs = sorted(store.runs(), key=lambda r: r["run_id"])
    index = np.array([r["run_index"] for r in runs if r["condition"] == "A1"])
    by_gng = [s["success"][(s["gng_seed"] == g) & (index < 2)].mean() for g in range(10)]
    mean, se, n = result["rows"]["none"]["A1"]["completion"]
    assert n == 10 and mean == pytest.approx(np.mean(by_gng))
    assert "GNG seeds 0–9 × runs 0–1 of each" in format_robustness(result)
    with pytest.raises(ValueError, match="differ in learned_hc"):
        robustness([PUBLISHED / "paper-a2-probe", PUBLISHED / "challenge-medium"])
