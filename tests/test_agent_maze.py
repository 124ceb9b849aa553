"""The SODA agent in the real T-maze, end to end but small (the full sizes are slow-marked)."""

import json

import numpy as np
import pytest

from soda_bench.agents import FeatureMap, SodaAgent, gng_config, load_gng, train_gng
from soda_bench.agents.interface import GymScanEnv
from soda_bench.cli import main
from soda_bench.envs.config import MazeConfig
from soda_bench.envs.core import MazeSim
from soda_bench.envs.scan_env import ScanEnv


@pytest.fixture(scope="module")
def small_gng():
    env = ScanEnv()
    return train_gng(env, gng_config("literal", lam=500), steps=20_000, seed=0)


def test_walk_trains_a_gng_and_is_seeded(small_gng):
    again = train_gng(ScanEnv(), gng_config("literal", lam=500), steps=20_000, seed=0)
    assert np.array_equal(again.W, small_gng.W)
    assert small_gng.n_units > 10 and small_gng.W.shape[1] == 180
    other = train_gng(ScanEnv(), gng_config("literal", lam=500), steps=2000, seed=1)
    assert not np.array_equal(other.W[:2], small_gng.W[:2])


@pytest.mark.parametrize("condition", ["A0", "A1"])
def test_both_conditions_run_in_the_tmaze(small_gng, condition):
    env = ScanEnv(max_episode_steps=1500)
    agent = SodaAgent(env, FeatureMap(small_gng.W), condition=condition, seed=0)
    for _ in range(2):
        stats, trace = agent.run_episode(record=True)
        assert stats.steps <= 1500 and stats.decisions >= 1
        # It ends one way: in the goal, or cut off at exactly the step limit.
        assert stats.success != stats.truncated
        assert stats.success or stats.steps == 1500
        assert len(trace.path) == stats.steps + 1 == len(trace.actions) + 1
        assert stats.return_ == pytest.approx(sum(d["rho"] for d in trace.decisions))
        # The recorded actions, replayed in a fresh env, retrace the path and end the same way.
        sim = MazeSim(MazeConfig())
        results = [sim.step(a) for a in trace.actions]
        assert sim.pose == pytest.approx(trace.path[-1], abs=1e-12)
        assert [r.success for r in results] == [False] * (stats.steps - 1) + [stats.success]
        assert sum(r.collided for r in results) == stats.collisions
    if condition == "A0":
        assert stats.decisions == stats.steps
    else:
        assert stats.decisions < stats.steps
        assert {d["reason"] for d in trace.decisions} <= {
            "converged",
            "hc_cap",
            "episode_end",
        }


def test_agent_runs_on_a_gymnasium_env_too(small_gng):
    import gymnasium as gym

    env = GymScanEnv(gym.make("soda_bench/Corridor-v0", max_episode_steps=300))
    agent = SodaAgent(env, FeatureMap(small_gng.W), condition="A1", seed=0)
    stats, _ = agent.run_episode()
    assert stats.steps <= 300


def test_gng_and_train_commands(tmp_path, capsys):
    gng = tmp_path / "g.npz"
    assert main(["gng", "train", "--config", "literal", "--steps", "4000", "--out", str(gng)]) == 0
    out = capsys.readouterr().out
    assert "units" in out and "quantisation error" in out and gng.exists()
    f = load_gng(gng)
    assert f.seed == 0 and f.meta["steps"] == 4000 and "walk" in f.meta
    assert main(["gng", "show", str(gng), "--plot", str(tmp_path / "fig3.png")]) == 0
    assert (tmp_path / "fig3.png").stat().st_size > 1000
    run = tmp_path / "run"
    rc = main(
        ["train", "--condition", "A1", "--gng", str(gng), "--episodes", "2", "--out", str(run)]
    )
    assert rc == 0
    lines = (run / "episodes.csv").read_text().splitlines()
    assert lines[0].split(",")[:4] == ["episode", "return_", "steps", "decisions"]
    assert len(lines) == 3
    last = json.loads((run / "last_episode.json").read_text())
    assert len(last["path"]) == last["stats"]["steps"] + 1
    assert np.load(run / "q_table.npz")["Q"].shape == (f.gng.n_units, 4)


def test_train_command_rejects_a_foreign_file(tmp_path, capsys):
    bad = tmp_path / "x.npz"
    np.savez(bad, a=np.zeros(2))
    assert main(["train", "--condition", "A0", "--gng", str(bad), "--episodes", "1"]) == 2
    assert "not a soda_bench GNG file" in capsys.readouterr().err
