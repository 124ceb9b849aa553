"""The benchmark command runs and prints every figure, each consistent with its own median and
the floor's (timings themselves are not tested: they fail on a shared machine; docs/speed.md
holds measured figures)."""

import pytest

from soda_bench.bench import FLOOR, TARGETS, _rows, bench, format_table
from soda_bench.cli import main


def test_rows_are_medians_against_the_floor_with_targets_on_the_named_rows():
    samples = {
        FLOOR: [2.0, 4.0, 3.0],
        "vector env copy=False N=4 (per robot-step)": [0.1, 0.5, 0.3],
        "vector env copy=False N=16 (per robot-step)": [0.5, 0.7, 0.6],
        "vector env copy=True N=4 (per robot-step)": [0.9, 0.9, 0.9],
    }
    rows = _rows(samples, 3.0)
    assert [r["us_per_step"] for r in rows] == [3.0, 0.3, 0.6, 0.9]
    assert [r["ratio"] for r in rows] == pytest.approx([1.0, 0.1, 0.2, 0.3])
    assert [r["steps_per_s"] for r in rows] == pytest.approx(
        [1e6 / 3, 1e6 / 0.3, 1e6 / 0.6, 1e6 / 0.9]
    )
    assert [r.get("target") for r in rows] == [None, 0.1, 0.1, None]
    table = format_table(
        {"layout": "tmaze", "steps": 1, "rounds": 3, "mujoco": "x", "machine": "m", "rows": rows}
    )
    n4, n16 = (ln for ln in table.splitlines() if "copy=False" in ln)
    assert n4.endswith("   0.100 ≤0.1 ok") and n16.endswith("   0.200 ≤0.1 MISS")


@pytest.mark.filterwarnings("ignore:GNG seed 0")
def test_bench_prints_every_row_against_the_floor():
    result = bench(("env", "agent"), steps=60, rounds=1, agent_steps=300, gng_steps=3000)
    names = [r["variant"] for r in result["rows"]]
    assert names[0] == FLOOR
    floor = result["rows"][0]["us_per_step"]
    for r in result["rows"]:
        assert r["ratio"] == pytest.approx(r["us_per_step"] / floor, rel=1e-12)
        assert r["steps_per_s"] == pytest.approx(1e6 / r["us_per_step"], rel=1e-12)
    for want in (
        "core kinematic analytic (MazeSim.step)",
        "core kinematic mujoco (MazeSim.step)",
        "env kinematic analytic (gymnasium.make)",
        "env physics (gymnasium.make)",
        "A0 primitive step all-in (compiled)",
        "A1 primitive step all-in (Python reference)",
    ):
        assert want in names
    g = result["gng"]
    assert g["steps"] == 3000 and g["ratio"] == pytest.approx(g["us_per_step"] / floor, rel=1e-12)
    assert g["us_per_step"] == pytest.approx(1e6 * g["seconds"] / g["steps"], rel=1e-9)
    table = format_table(result)
    assert "GNG training" in table and "× floor" in table
    assert all(name in table for name in names)
    with_target = {r["variant"] for r in result["rows"] if "target" in r}
    assert with_target == {
        "env kinematic analytic (gymnasium.make)",
        "A0 primitive step all-in (compiled)",
        "A1 primitive step all-in (compiled)",
    }
    for r in result["rows"]:  # each target is the one TARGETS names for the row
        assert r.get("target") == next(
            (t for start, t in TARGETS.items() if r["variant"].startswith(start)), None
        )


def test_bench_refuses_bad_sections(capsys):
    with pytest.raises(ValueError, match=r"unknown bench sections \['gpu'\]"):
        bench(("gpu",))
    assert main(["bench", "speed"]) == 2
    assert "unknown bench sections ['speed']" in capsys.readouterr().err
