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


def test_levels_of_two_experiments_or_one_level_twice_are_refused(tmp_path):
    with pytest.raises(ValueError, match="differ in options"):
        robustness([QUICK["none"], PUBLISHED / "challenge-quick-easy-margin"])
    with pytest.raises(ValueError, match="two results directories are the level 'none'"):
        robustness([QUICK["none"], QUICK["none"]])
    with pytest.raises(ValueError, match="inside the published directory"):
        write_robustness([QUICK["none"]], QUICK["none"] / "figures")
