"""The benchmark command runs and prints every figure, each consistent with its own median and
the floor's (timings themselves are not tested: they fail on a shared machine; docs/speed.md
holds measured figures)."""

import statistics

import pytest

from soda_bench.cli import main
from soda_bench.measure.bench import FLOOR, TARGETS, _rows, bench, format_table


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
    result = bench(
        ("env", "agent"), steps=60, rounds=1, agent_steps=300, gng_steps=3000, workload_episodes=5
    )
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
        "env physics direct 20 substeps (gymnasium.make)",
        "env physics geared 10 substeps (gymnasium.make)",
        "bare mj_step loop, physics geared 10 substeps",
        "A0 primitive step all-in (compiled)",
        "A1 primitive step all-in (Python reference)",
        "A2 replay primitive step all-in (compiled)",
        "A1 on published/paper GNG 0, 5 episodes (compiled)",
        "A0 on published/paper GNG 0, 5 episodes (compiled)",
    ):
        assert want in names
    # The workload is the published run's: its first episodes, step for step.
    for condition in ("A1", "A0"):
        check = result["workload"][condition]
        assert check["equal"] and check["episodes"] == 5 and check["steps"] > 0
    g = result["gng"]
    assert g["steps"] == 3000 and g["ratio"] == pytest.approx(g["us_per_step"] / floor, rel=1e-12)
    assert g["us_per_step"] == pytest.approx(1e6 * g["seconds"] / g["steps"], rel=1e-9)
    table = format_table(result)
    assert "GNG training" in table and "× floor" in table
    assert all(name in table for name in names)
    with_target = {r["variant"] for r in result["rows"] if "target" in r}
    assert with_target == {
        "env kinematic analytic (gymnasium.make)",
        "env physics geared 10 substeps (gymnasium.make)",
        "A1 on published/paper GNG 0, 5 episodes (compiled)",
        "A0 on published/paper GNG 0, 5 episodes (compiled)",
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


# The sb3 section on a tiny budget: PPO rollouts of 32 steps an env, DQN learning from step 32.
TINY_SB3 = {
    "PPO": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
    "DQN": {"learning_starts": 32, "buffer_size": 1000, "train_freq": 4},
}


def test_sb3_section_times_ppo_and_dqn_on_both_vec_envs_against_the_floor():
    pytest.importorskip("stable_baselines3")
    from soda_bench.measure.bench import OPTIONAL_SECTIONS, SECTIONS, sb3_row

    assert "sb3" in OPTIONAL_SECTIONS and "sb3" not in SECTIONS  # minutes: only when named
    result = bench(
        ("sb3",),
        steps=60,
        rounds=1,
        sb3_sizes=(1, 3),
        sb3_steps=40,
        sb3_rounds=3,
        sb3_hyperparams=TINY_SB3,
    )
    rows = {r["variant"]: r for r in result["rows"]}
    want = [
        sb3_row(algo, kind, n)
        for n in (1, 3)
        for algo in ("VecEnv.step", "PPO", "DQN")
        for kind in ("native", "DummyVecEnv")
    ]
    assert list(rows) == [FLOOR, *want]
    floor = rows[FLOOR]["us_per_step"]
    runs = result["sb3"]["runs"]
    assert len(runs) == len(want)
    for run, name in zip(runs, want):
        r = rows[name]
        assert name == sb3_row(run["algo"], run["env"], run["n_envs"])
        assert len(run["seconds"]) == len(run["cpu_seconds"]) == 3  # the row: the median run
        assert all(c > 0 for c in run["cpu_seconds"])
        median = statistics.median(run["seconds"])
        assert r["us_per_step"] == pytest.approx(1e6 * median / run["steps"], rel=1e-12)
        assert r["ratio"] == pytest.approx(r["us_per_step"] / floor, rel=1e-12)
        assert 0 < r["steps_per_s"] < 1e6 and "target" not in r
        # whole units of each training loop: PPO rollouts (32 steps an env), DQN train_freq 4
        unit = {"VecEnv.step": 1, "PPO": 32, "DQN": 4}[run["algo"]] * run["n_envs"]
        assert run["steps"] >= 40 and run["steps"] % unit == 0
    speedup, cpu = result["sb3"]["speedup"], result["sb3"]["speedup_cpu"]
    by_cpu = {(r["algo"], r["env"], r["n_envs"]): statistics.median(r["cpu_seconds"]) for r in runs}
    for algo in ("VecEnv.step", "PPO", "DQN"):
        for n in (1, 3):
            assert speedup[algo][n] == pytest.approx(
                rows[sb3_row(algo, "DummyVecEnv", n)]["us_per_step"]
                / rows[sb3_row(algo, "native", n)]["us_per_step"]
            )
            assert cpu[algo][n] == pytest.approx(
                by_cpu[algo, "DummyVecEnv", n] / by_cpu[algo, "native", n]
            )
    table = format_table(result)
    assert all(name in table for name in want)
    assert "sb3 PPO: native over DummyVecEnv" in table
    assert "hyperparameters overridden" in table


def test_bench_refuses_bad_sb3_arguments():
    with pytest.raises(ValueError, match="sb3_sizes=\\(\\) is not allowed"):
        bench(("sb3",), sb3_sizes=())
    with pytest.raises(ValueError, match="sb3 n_envs"):
        bench(("sb3",), sb3_sizes=(0,))
    with pytest.raises(ValueError, match="each size once"):
        bench(("sb3",), sb3_sizes=(8, 8))
    with pytest.raises(ValueError, match="sb3_hyperparams"):
        bench(("sb3",), sb3_hyperparams={"SAC": {}})
    with pytest.raises(ValueError, match="sb3_steps"):
        bench(("sb3",), sb3_steps=0)
    with pytest.raises(ValueError, match="sb3_rounds"):
        bench(("sb3",), sb3_rounds=0)
