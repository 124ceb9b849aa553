"""The benchmark command runs and prints every figure (its numbers are not tested: timing
tests fail on a shared machine; docs/speed.md holds measured figures)."""

import pytest

from soda_bench.bench import FLOOR, TARGETS, bench, format_table
from soda_bench.cli import main


@pytest.mark.filterwarnings("ignore:GNG seed 0")
def test_bench_prints_every_row_against_the_floor():
    result = bench(("env", "agent"), steps=60, rounds=1, agent_steps=300, gng_steps=3000)
    names = [r["variant"] for r in result["rows"]]
    assert names[0] == FLOOR and result["rows"][0]["ratio"] == 1.0
    for want in (
        "core kinematic analytic (MazeSim.step)",
        "core kinematic mujoco (MazeSim.step)",
        "env kinematic analytic (gymnasium.make)",
        "env physics (gymnasium.make)",
        "A0 primitive step all-in (compiled)",
        "A1 primitive step all-in (Python reference)",
    ):
        assert want in names
    assert all(r["us_per_step"] > 0 for r in result["rows"])
    assert result["gng"]["steps"] == 3000 and result["gng"]["us_per_step"] > 0
    table = format_table(result)
    assert "GNG training" in table and "× floor" in table
    assert all(name in table for name in names)
    with_target = {r["variant"] for r in result["rows"] if "target" in r}
    assert with_target == {
        "env kinematic analytic (gymnasium.make)",
        "A0 primitive step all-in (compiled)",
        "A1 primitive step all-in (compiled)",
    }
    assert {r["target"] for r in result["rows"] if "target" in r} <= set(TARGETS.values())


def test_bench_refuses_bad_sections(capsys):
    with pytest.raises(ValueError, match=r"unknown bench sections \['gpu'\]"):
        bench(("gpu",))
    assert main(["bench", "speed"]) == 2
    assert "unknown bench sections ['speed']" in capsys.readouterr().err
