"""``soda-bench paper``: the point-by-point numbers, on runs whose answers are known."""

import json
from pathlib import Path

import numpy as np
import pytest
from experiment_helpers import tiny

from soda_bench.experiments.analysis.paper import (
    cycle_period,
    endings,
    lead_by_window,
    paper_numbers,
    replays,
    route_of,
    routes,
    solutions,
    write,
)
from soda_bench.experiments.records.results import open_results
from soda_bench.experiments.records.runs import DB_NAME
from soda_bench.experiments.records.store import Store
from soda_bench.experiments.running.runner import reproduce


def _runs(patterns):
    """run id -> (episodes, 4) arrays of success, steps, decisions, return."""
    out = {}
    for k, success in enumerate(patterns):
        s = np.asarray(success, dtype=float)
        steps = np.where(s == 1, 300 + k, 10_000)
        decisions = np.where(s == 1, 9 + k, 100)
        out[f"r{k}"] = np.stack([s, steps, decisions, -steps], 1)
    return out


def test_a1s_lead_is_checked_window_by_window():
    n = 2500
    late = np.r_[np.zeros(300), np.ones(n - 300)]  # learns at episode 300
    a1 = _runs([late, late, np.r_[np.zeros(700), np.ones(n - 700)]])
    a0 = _runs([np.zeros(n), np.zeros(n), np.r_[np.zeros(2400), np.ones(100)]])
    lead = lead_by_window(a1, a0)
    assert (
        len(lead) == 20 and lead[0]["episodes"] == (1, 100) and lead[-1]["episodes"] == (1901, 2000)
    )
    # Windows 1-3: no A1 run completes yet; 4-7: two of three do (s.e. 0.33); then all three.
    assert [w["above"] for w in lead[:3]] == [False] * 3
    assert all(w["above"] for w in lead[3:])
    assert lead[5]["A1"] == pytest.approx((2 / 3, np.std([1, 1, 0], ddof=1) / np.sqrt(3)))
    assert lead[5]["A0"] == (0.0, 0.0)


def test_learned_solutions_are_read_from_the_last_tenth_of_learned_runs():
    n = 1000
    a = np.r_[np.zeros(100), np.ones(n - 100)]
    runs = _runs([a, a, np.zeros(n)])
    sol = solutions(runs, {"r0": 125, "r1": 125})
    assert sol["runs"] == 2 and sol["episodes"] == 200
    assert sol["decisions"][0] == 9 and sol["decisions"][4] == 10
    assert sol["steps"][2] == pytest.approx(300.5)


def test_a_run_that_repeats_its_episodes_is_found_in_its_cycle():
    def run(pattern, n=500):  # rows of success, steps, decisions, return
        rows = [pattern[i % len(pattern)] for i in range(n)]
        return np.array([[s, st, d, -st] for s, st, d in rows], dtype=float)

    stuck = run([(0, 10000, 65)])  # the same failing episode every time
    alternating = run([(1, 2400, 20), (0, 10000, 152)])
    three = run([(1, 2400, 20), (0, 10000, 65), (0, 10000, 71)])
    learned = run([(1, 2400, 20)])
    changing = np.array([[i % 2, 1000 + i, 10, 0] for i in range(500)], dtype=float)
    assert cycle_period(stuck) == 1 and cycle_period(alternating) == 2
    assert cycle_period(three) == 3 and cycle_period(changing) is None
    runs = {"stuck": stuck, "alt": alternating, "three": three, "ok": learned, "var": changing}
    finals = {k: float(v[-50:, 0].mean()) for k, v in runs.items()}
    e = endings(runs, finals)
    assert e["short_of_level"] == 4 and e["in_a_cycle"] == 3  # the learned run is not short
    assert e["by_period"] == {1: 1, 2: 1, 3: 1} and e["cycle_never_completing"] == 1
    assert e["runs"]["alt"] == {"final": 0.5, "period": 2, "completing": 1}
    assert e["runs"]["var"]["period"] is None


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    cache = tmp_path_factory.mktemp("cache")
    reproduce(tiny(), out, cache_dir=cache, progress=False, outputs=False)
    return out


def test_paper_numbers_of_a_store_and_the_files_they_go_to(finished, tmp_path):
    d = paper_numbers(finished)
    assert set(d["conditions"]) == {"A0", "A1"}
    with Store(finished / DB_NAME) as s:
        for cond, v in d["conditions"].items():
            eps = [e for e in s.episodes(condition=cond)]
            assert v["runs"] == 2 and v["episodes"] == 6
            by_run = {}
            for e in eps:
                by_run.setdefault(e["run_id"], []).append(e["success"])
            finals = [np.mean(x[-1:]) for x in by_run.values()]  # 10% of 6 episodes: the last
            assert v["final_mean"] == pytest.approx(np.mean(finals))
    (g,) = d["gngs"]
    assert g["seed"] == 0 and g["units"] >= 2 and g["A1"]["runs"] == 2
    data = write(finished, tmp_path)
    assert json.loads((tmp_path / "numbers.json").read_text())["runs_planned"] == {"A0": 2, "A1": 2}
    text = (tmp_path / "numbers.md").read_text()
    assert "| A1 | 2 (2) | 6 |" in text and "## GNGs" in text
    assert set(data["endings"]) == {"A0", "A1"}
    assert data["lead"] == []  # 6 episodes: no whole 100-episode window


def test_a_route_counts_its_states_and_the_options_that_end_where_they_began():
    replay = {
        "run_id": "A1-g0-r0",
        "success": True,
        "decisions": 5,
        "steps": 60,
        "states": [3, 7, 7, 7, 2, 9],  # 5 decisions, then the state the last one ended in
        "parts": {"trajectory_following": 20, "learned_climbing": 0, "hill_climbing": 40},
    }
    r = route_of(replay)
    assert r["distinct_states"] == 4 and r["returns"] == 2
    assert (r["tf_steps"], r["hc_steps"], r["decisions"]) == (20, 40, 5)


def test_the_routes_of_published_learned_runs_replay_from_their_checkpoints():
    # physics-twin-first-choice: 9 of its 10 A1 runs learned (docs/physics.md)
    results = Path(__file__).parent.parent / "published" / "physics-twin-first-choice"
    d = paper_numbers(results)
    learned = d["conditions"]["A1"]["learned"]
    store, cfg = open_results(results)
    with store:
        units = {g["seed"]: g["units"] for g in d["gngs"]}
        rs = routes(replays(store, cfg, [f"A1-g{g}-r0" for g in (3, 2)]))
    assert len(d["a1_routes"]) == learned == 9
    assert [r["run_id"] for r in rs] == ["A1-g2-r0", "A1-g3-r0"]
    for r in d["a1_routes"]:
        assert r["success"] and r["distinct_states"] <= units[r["gng_seed"]]
        assert 0 <= r["returns"] < r["decisions"] and r["tf_steps"] + r["hc_steps"] == r["steps"]
    assert all(g["a1_route"] is not None for g in d["gngs"])  # every GNG has a learned run
