"""The experiment pipeline: configs, the store, resume after a kill, determinism, backends."""

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from experiment_helpers import TINY, episodes_in, rows, tiny

from soda_bench.errors import StoreError
from soda_bench.experiments.design.config import (
    PRESETS,
    config_from_json,
    parse_assignments,
    resolve,
    with_overrides,
)
from soda_bench.experiments.records.runs import DB_NAME, Batch, gng_prototypes, play_batch
from soda_bench.experiments.records.store import Store
from soda_bench.experiments.running.runner import plan, reproduce


# ---------------------------------------------------------------- configs
def test_presets_are_valid_and_the_paper_preset_is_the_paper():
    for name, cfg in PRESETS.items():
        assert cfg.name == name
        assert config_from_json(cfg.to_json()) == cfg
    p = PRESETS["paper"]
    assert (p.n_gngs, p.runs_per_gng, p.episodes, p.conditions) == (10, 12, 5000, ("A0", "A1"))
    assert p.gng_config == "calibrated" and PRESETS["paper-literal"].gng_config == "literal"
    assert p.total_runs() == 240


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"episodes": "0"}, "episodes=0 is not allowed"),
        ({"episodes": "ten"}, "episodes='ten' is not allowed; use an integer"),
        ({"gng_config": "big"}, "gng_config='big' is not allowed"),
        ({"conditions": "A0,A3"}, "conditions=('A0', 'A3') is not allowed"),
        ({"backend": "slurm"}, "backend='slurm' is not allowed"),
        ({"sarsa.alpha": "2"}, "Sarsa alpha=2.0 is not allowed"),
        ({"sarsa.alfa": "0.1"}, "unknown field(s) ['sarsa.alfa']"),
        ({"episode": "3"}, "unknown field 'episode'"),
        ({"layout": "nowhere"}, "layout='nowhere' is not allowed"),
        ({"video_frames": "-1"}, "video_frames=-1 is not allowed"),
    ],
)
def test_bad_fields_and_values_are_rejected_naming_them(overrides, message):
    with pytest.raises(ValueError) as err:
        with_overrides(PRESETS["quick"], overrides)
    assert message in str(err.value)


def test_files_and_command_line_overrides(tmp_path):
    toml = tmp_path / "exp.toml"
    toml.write_text('preset = "demo"\nepisodes = 12\n[sarsa]\nalpha = 0.1\n')
    cfg = resolve(file=toml, overrides=parse_assignments(["runs_per_gng=5"]))
    assert (cfg.name, cfg.episodes, cfg.sarsa.alpha, cfg.runs_per_gng) == ("demo", 12, 0.1, 5)
    yml = tmp_path / "exp.yaml"
    yml.write_text("episodes: 7\noptions:\n  hc_max_steps: 99\nconditions: [A1]\n")
    cfg = resolve(preset_name="smoke", file=yml)
    assert (cfg.episodes, cfg.options.hc_max_steps, cfg.conditions) == (7, 99, ("A1",))
    with pytest.raises(ValueError, match="not FIELD=VALUE"):
        parse_assignments(["episodes"])
    (tmp_path / "bad.toml").write_text("episodes = [")
    with pytest.raises(ValueError, match="not valid TOML"):
        resolve(file=tmp_path / "bad.toml")
    with pytest.raises(ValueError, match="unknown preset 'huge'"):
        resolve(preset_name="huge")


def test_config_hash_ignores_how_it_runs_but_not_what_it_runs():
    a = tiny()
    assert a.config_hash() == with_overrides(a, {"workers": "7", "backend": "ray"}).config_hash()
    assert a.config_hash() != with_overrides(a, {"episodes": "7"}).config_hash()


# ---------------------------------------------------------------- the pipeline
@pytest.fixture(scope="module")
def finished(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("full")
    reproduce(tiny(workers=2), out, cache_dir=cache, progress=False, command="soda-bench x")
    return out


def test_reproduce_writes_store_figures_report_and_video(finished, cache):
    out = finished
    r = rows(out)
    assert len(r) == 2 * 2 * 6  # conditions x runs x episodes
    assert {x["condition"] for x in r} == {"A0", "A1"}
    with Store(out / DB_NAME) as s:
        runs = s.runs()
        assert all(x["episodes_done"] == 6 and x["finished"] for x in runs)
        assert {x["package_version"] for x in runs} == {"0.1.0"}
    for name in (
        "fig3_prototypes",
        "fig4_rewards",
        "fig5_completion",
        "fig6_learned_episode",
        "fig7_distinctive_states",
    ):
        for ext in ("png", "pdf"):
            assert (out / "figures" / f"{name}.{ext}").stat().st_size > 1000, name
    text = (out / "report.md").read_text()
    assert "| A1 | 2 |" in text
    assert "The A0 optimum is **271 primitive steps** (exact lattice search)" in text
    assert "the scripted route takes 330" in text
    assert (out / "learned_a1.mp4").stat().st_size > 1000
    assert len(list((cache / "gng").glob("*.npz"))) == 1


def test_plot_and_report_regenerate_from_the_store_alone(finished, tmp_path):
    import shutil

    from soda_bench.experiments.analysis.report import plot, report

    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copy(finished / DB_NAME, copy / DB_NAME)  # no figures, no cache, no GNG files
    written = plot(copy)
    assert any(p.name == "fig6_learned_episode.png" for p in written)
    table = [ln for ln in (finished / "report.md").read_text().splitlines() if ln.startswith("|")]
    again = [ln for ln in report(copy).read_text().splitlines() if ln.startswith("|")]
    assert again == table and len(table) == 4 + 2 + 4  # headline table, then every run
    assert "Command: `soda-bench x`" in (copy / "report.md").read_text()  # kept in the store


def test_the_same_results_whatever_the_worker_count(finished, cache, tmp_path):
    reproduce(tiny(workers=1), tmp_path, cache_dir=cache, progress=False, outputs=False)
    assert rows(tmp_path) == rows(finished)


def test_a_run_stopped_midway_resumes_to_the_same_episodes(finished, cache, tmp_path):
    cfg = tiny()
    spec = plan(cfg)[0]
    reproduce(cfg, tmp_path, cache_dir=cache, progress=False, outputs=False)  # registers
    with sqlite3.connect(tmp_path / DB_NAME) as c:  # forget everything but the registration
        c.execute("DELETE FROM episodes")
        c.execute("UPDATE runs SET episodes_done = 0, checkpoint = NULL, finished = NULL")
    with Store(tmp_path / DB_NAME) as s:
        name = f"gng-{spec.gng_seed}.npz"
        prototypes = gng_prototypes(s.artifact(name), name=name, store_path=s.path)
        first = play_batch(Batch(spec, prototypes, 0, None))
        assert first.episodes_done == len(first.rows) == 2 and not first.finished  # every 2
        s.commit_batch(spec.run_id, first.rows, first.checkpoint, first.episodes_done)
        # The next batch is played but never committed, as when the driver is killed.
        lost = play_batch(Batch(spec, prototypes, 2, first.checkpoint))
        assert lost.episodes_done == 4
        assert s.run_state(spec.run_id) == (2, first.checkpoint)
        with pytest.raises(StoreError, match="does not continue the stored run"):
            s.commit_batch(spec.run_id, lost.rows[1:], lost.checkpoint, lost.episodes_done)
    reproduce(cfg, tmp_path, cache_dir=cache, progress=False, outputs=False)
    assert rows(tmp_path) == rows(finished)  # episodes 2 and 3 replayed, bit for bit


def test_explore_replays_each_runs_first_episodes_and_their_coverage(finished, tmp_path):
    import shutil

    from experiment_helpers import expect

    from soda_bench.cli import main
    from soda_bench.errors import ConfigError
    from soda_bench.experiments.analysis.exploration import explore, format_explore

    r = explore(finished, episodes=3)
    (source,) = r["sources"]
    assert [x["run_id"] for x in source["runs"]] == [s.run_id for s in plan(tiny())]
    for run in source["runs"]:
        cov = run["coverage"]
        assert len(cov) == 3 and cov[0] > 0 and cov == sorted(cov) and cov[-1] <= 1
        assert 0 < run["walk_coverage"] <= 1
    assert "| A1-g0-r0 | " in format_explore(r)
    assert main(["explore", "--results", str(finished), "--episodes", "2"]) == 0
    # A store whose episodes are not what its seed replays is refused, naming the run.
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copy(finished / DB_NAME, copy / DB_NAME)
    with sqlite3.connect(copy / DB_NAME) as c:
        c.execute("UPDATE episodes SET steps = steps + 1 WHERE run_id = 'A0-g0-r1' AND episode = 1")
    expect(StoreError, lambda: explore(copy, episodes=2), "run A0-g0-r1: its episode 1 replayed")
    expect(ConfigError, lambda: explore(finished, episodes=0), "episodes=0 is not allowed")
    expect(ConfigError, lambda: explore(finished, agents=["ppo"]), "no SODA agent of ['ppo']")


def test_another_config_in_the_same_directory_is_refused(finished, cache):
    with pytest.raises(StoreError, match="holds results of another experiment config"):
        reproduce(tiny(episodes=7), finished, cache_dir=cache, progress=False)


def test_projection_extends_measured_runs_to_the_target(finished):
    from soda_bench.measure.projection import format_projection, project

    # The measured GNG's walk length: the same GNGs, so no cost scaling (tested below).
    target = with_overrides(PRESETS["paper"], {"episodes": 20, "gng_steps": 3000})
    p = project(finished, target, workers=(1, 4, 1000))
    assert p["gng"]["factors"] == {}
    with Store(finished / DB_NAME) as s:
        for c in p["conditions"]:
            eps = s.episodes(condition=c["condition"])
            by_run = {}
            for e in eps:
                by_run.setdefault(e["run_id"], []).append(e["steps"])
            # 6 measured episodes a run: their mean profile, then 14 at the mean of the last one
            profile = np.mean(list(by_run.values()), axis=0)
            tail = np.mean([v[-1] for v in by_run.values()])
            assert c["steps_per_run"] == pytest.approx(profile.sum() + 14 * tail)
            us = sum(e["wall_time"] for e in eps) / sum(e["steps"] for e in eps) * 1e6
            assert c["us_per_step"] == pytest.approx(us)
            assert c["runs"] == 120
    hours = p["wall_hours"]
    assert hours[1] == pytest.approx(p["total_core_hours"])
    assert hours[4] == pytest.approx(hours[1] / 4)
    assert hours[1000] == pytest.approx(p["longest_run_hours"])  # one run per worker
    assert "1000 workers" in format_projection(p)
    with pytest.raises(ValueError, match="no results store"):
        project(finished / "nope", target)


def test_projection_scales_soda_steps_to_the_targets_gng_size(finished, monkeypatch):
    from soda_bench.measure import projection
    from soda_bench.measure.projection import TYPICAL_UNITS, format_projection, project

    target = with_overrides(PRESETS["paper-literal"], {"episodes": 20})
    real = project(finished, target, workers=(2,))  # timed here: a ratio, whatever its size
    assert set(real["gng"]["factors"]) == {"A0", "A1"}
    assert all(0 < f < 1000 for f in real["gng"]["factors"].values())
    # With a cost model in place of the timing, the scaling is exact: a step costs 1 + units.
    sizes = []
    monkeypatch.setattr(
        projection,
        "_seconds_per_step",
        lambda W, condition: sizes.append(len(W)) or 1.0 + len(W) * (2 if condition == "A0" else 1),
    )
    p = project(finished, target, workers=(2,))
    g = p["gng"]
    assert g["target_units"] == TYPICAL_UNITS["literal"] > 10 * g["measured_units"]
    assert sorted(set(sizes)) == [round(g["measured_units"]), TYPICAL_UNITS["literal"]]
    for c in ("A0", "A1"):
        k = 2 if c == "A0" else 1
        want = (1 + TYPICAL_UNITS["literal"] * k) / (1 + round(g["measured_units"]) * k)
        assert g["factors"][c] == pytest.approx(want)
    unscaled = project(
        finished,
        with_overrides(target, {"gng_steps": 3000, "gng_config": "calibrated"}),
        workers=(2,),
    )
    for c, u in zip(p["conditions"], unscaled["conditions"]):
        assert c["us_per_step"] == pytest.approx(u["us_per_step"] * g["factors"][c["condition"]])
    assert "SODA's µs per step scaled" in format_projection(p)
    with pytest.raises(ValueError, match="the measured runs used calibrated GNGs"):
        project(finished, target, workers=(2,), calibrate=False)


def test_a_store_of_another_results_version_is_refused(finished, cache, tmp_path):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(finished, old)
    with Store(old / DB_NAME) as s:
        s.set_meta("results_version", "1")
    with pytest.raises(StoreError, match="results version 1; this soda_bench makes version 2"):
        reproduce(tiny(), old, cache_dir=cache, progress=False)


def test_kill_minus_9_and_the_same_command_again(finished, cache, tmp_path):
    out = tmp_path / "killed"
    args = [
        sys.executable,
        "-m",
        "soda_bench.cli",
        "reproduce",
        "--preset",
        "smoke",
        "--out",
        str(out),
        "--cache",
        str(cache),
        "--quiet",
        "--workers",
        "2",
    ]
    args += [f"--set={k}={v}" for k, v in {**TINY, "episodes": 40}.items() if k != "name"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parent.parent)}
    proc = subprocess.Popen(
        args, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    db = out / DB_NAME
    deadline = time.time() + 120
    done = 0
    while time.time() < deadline and proc.poll() is None:
        done = episodes_in(db)
        if done >= 20:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its workers, mid-write
    proc.wait()
    assert 0 < done < 4 * 40
    again = subprocess.run(args, env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr[-2000:]
    r = rows(out)
    assert len(r) == 4 * 40 and len({(x["run_id"], x["episode"]) for x in r}) == len(r)
    # The resumed episodes are the ones an uninterrupted run plays.
    whole = tmp_path / "whole"
    reproduce(tiny(episodes=40), whole, cache_dir=cache, progress=False, outputs=False)
    assert r == rows(whole)


def test_ray_backend_gives_the_same_results(finished, cache, tmp_path):
    pytest.importorskip("ray")
    reproduce(
        tiny(backend="ray", workers=2), tmp_path, cache_dir=cache, progress=False, outputs=False
    )
    assert rows(tmp_path) == rows(finished)


def test_compare_reports_iqm_intervals_and_run_counts(finished, capsys):
    from soda_bench.cli import main

    assert main(["compare", "--results", str(finished)]) == 0
    out = capsys.readouterr().out
    assert "IQM success" in out and "P(A1 > A0)" in out and "(n = 2 and 2 runs)" in out
    assert (finished / "figures" / "compare_final.png").is_file()
    assert (finished / "figures" / "compare_solution_steps.png").stat().st_size > 1000


def test_solution_steps_is_the_mean_of_the_last_successes_by_episode():
    from soda_bench.experiments.analysis.figures import solution_steps

    rng = np.random.default_rng(3)
    steps = rng.integers(50, 500, size=40)
    success = rng.random(40) < 0.4
    success[:3] = False  # no success yet: NaN
    got = solution_steps(steps, success, window=4)
    for t in range(40):
        won = [int(steps[i]) for i in range(t + 1) if success[i]][-4:]
        if won:
            assert got[t] == pytest.approx(np.mean(won)), t
        else:
            assert np.isnan(got[t]), t
    assert np.isnan(solution_steps(steps, np.zeros(40), window=4)).all()


def test_a_step_budget_ends_soda_runs_at_the_first_episode_end_past_it(cache, tmp_path):
    cfg = tiny(budget_steps=700, episodes=50)
    reproduce(cfg, tmp_path, cache_dir=cache, progress=False, outputs=False)
    with Store(tmp_path / DB_NAME) as s:
        for run in s.runs():
            steps = [e["steps"] for e in s.episodes() if e["run_id"] == run["run_id"]]
            assert sum(steps) >= 700 and sum(steps) - steps[-1] < 700
            assert run["finished"] is not None and run["episodes_done"] < 50


def test_final_scores_use_each_runs_own_last_episodes(tmp_path):
    from soda_bench.experiments.analysis.report import run_scores

    with Store(tmp_path / DB_NAME) as s:
        s.ensure_runs(
            {
                "run_id": f"dqn-g0-r{r}",
                "condition": "dqn",
                "gng_seed": 0,
                "run_index": r,
                "run_seed": r,
                "episodes_target": 0,
                "config": "{}",
                "config_hash": "x",
            }
            for r in range(2)
        )
        long_run = [0] * 20 + [1] * 80  # learns late, plays 100 episodes
        short_run = [0] * 20
        for r, succ in enumerate((long_run, short_run)):
            rows = [
                (f"dqn-g0-r{r}", "dqn", 0, r, i, -1.0, 10, 1, 0, v, 1 - v, 0.0)
                for i, v in enumerate(succ)
            ]
            s.commit_batch(f"dqn-g0-r{r}", rows, b"", len(rows), finished=True)
        scores = run_scores(s, "dqn")
    assert scores["dqn-g0-r0"]["success"] == 1.0 and scores["dqn-g0-r0"]["episodes"] == 100
    assert scores["dqn-g0-r1"]["success"] == 0.0 and scores["dqn-g0-r1"]["steps"] == 200


def test_soda_and_sb3_agents_run_side_by_side_into_one_store(cache, tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from soda_bench.cli import main

    out = tmp_path / "mixed"
    argv = ["reproduce", "--preset", "smoke", "--out", str(out), "--cache", str(cache)]
    argv += ["--agents", "soda-a1,dqn,dqn-options,soda-a0", "--quiet"]
    # dqn steps 16 robots side by side (baselines/dqn.yml): a budget for an episode each
    for k, v in {**TINY, "budget_steps": 5000, "episodes": 50, "video_frames": 0}.items():
        argv += ["--set", f"{k}={v}"]
    assert main(argv) == 0
    with Store(out / DB_NAME) as s:
        runs = s.runs()
        assert {r["condition"] for r in runs} == {"A0", "A1", "dqn", "dqn-options"}
        assert all(r["finished"] is not None and r["episodes_done"] >= 1 for r in runs)
        for run in runs:  # every agent stops at the first episode end past the same budget
            steps = [e["steps"] for e in s.episodes() if e["run_id"] == run["run_id"]]
            assert sum(steps) - steps[-1] < 5000, run["run_id"]
        assert s.meta("command").startswith("soda-bench reproduce --preset smoke")
        from soda_bench.experiments.analysis.report import run_scores, summary

        own = {c: list(run_scores(s, c).values()) for c in ("A0", "A1", "dqn", "dqn-options")}
    heads = summary(out)["conditions"]
    for cond, runs in own.items():  # the report scores each run on its own episodes
        assert heads[cond]["success_last"] == pytest.approx(np.mean([r["success"] for r in runs]))
        assert heads[cond]["episodes_per_run"] == [r["episodes"] for r in runs]
    assert main(["compare", "--results", str(out)]) == 0
    text = capsys.readouterr().out
    assert "dqn-options" in text and "P(A1 > dqn)" in text


def test_progress_counts_budget_ended_runs_and_shows_sb3_steps(tmp_path):
    from soda_bench.experiments.running.driver import _Progress

    with Store(tmp_path / DB_NAME) as s:
        s.set_meta("config", tiny(budget_steps=2_000_000).to_json())
        base = {"gng_seed": 0, "run_index": 0, "run_seed": 0, "config": "{}", "config_hash": "x"}
        s.ensure_runs(
            [
                {**base, "run_id": "A1-g0-r0", "condition": "A1", "episodes_target": 6},
                {**base, "run_id": "dqn-g0-r0", "condition": "dqn", "episodes_target": 0},
            ]
        )
        episodes = [("A1-g0-r0", "A1", 0, 0, i, -1.0, 1, 1, 0, 0, 0, 0.0) for i in range(4)]
        s.commit_batch("A1-g0-r0", episodes, b"", 4, finished=True)  # ended by its step budget
        s.set_steps_done("dqn-g0-r0", 500_000)
        bar = _Progress(s, ["A1-g0-r0", "dqn-g0-r0"], enabled=False)
        bar.update()
        # The work is every run's budget: the A1 run's all done, a quarter of the DQN run's.
        assert bar.total == 2 * 2_000_000 and bar.done == 2_500_000
        assert bar.desc == "primitive steps"
        assert "dqn-g0-r0 0.50M/2.00M steps" in bar.bar.postfix
        s.set_steps_done("dqn-g0-r0", 1_500_000)
        bar.update()
        assert bar.done == 3_500_000 and "steps/s" in bar.bar.postfix
    with Store(tmp_path / "no-budget.sqlite") as s:  # no budget: episodes, SODA's only
        s.set_meta("config", tiny().to_json())
        s.ensure_runs([{**base, "run_id": "A1-g0-r0", "condition": "A1", "episodes_target": 6}])
        s.commit_batch("A1-g0-r0", episodes[:2], b"", 2)
        bar = _Progress(s, ["A1-g0-r0"], enabled=False)
        assert (bar.total, bar.done, bar.desc) == (6, 2, "episodes")


def test_an_a0_episode_is_drawn_as_its_path_alone(tmp_path):
    from soda_bench.experiments.analysis.report import plot_solution

    ep = {  # A1A0 after its hand-over: a path, every step a decision, no options
        "run_id": "A1A0-g0-r0",
        "after_episodes": 9,
        "decisions": 3,
        "steps": 3,
        "path": [[1.0, 5.0, 0.0], [1.1, 5.0, 0.0], [1.2, 5.0, 0.0], [1.3, 5.0, 0.0]],
        "decision_poses": [],
        "states": [],
    }
    written = plot_solution(None, tiny(), ep, tmp_path, suffix="_A1A0")  # type: ignore[arg-type]
    assert {p.name for p in written} == {
        "fig6_learned_episode_A1A0.png",
        "fig6_learned_episode_A1A0.pdf",
    }


def test_the_frozen_defaults_of_the_hash_are_the_historic_defaults():
    """DEFAULTS_UNHASHED holds the learners' settings as literals: the defaults as they stood
    when stores began to hold them. When a default changes on purpose (issue 35: the names give
    the measured best) the literal stays, so every store keeps its hash, and this test names
    the fields that moved."""
    from dataclasses import asdict

    from soda_bench.agents.bootstrap import BootstrapConfig
    from soda_bench.agents.learned_hc import LearnedHCConfig
    from soda_bench.experiments.design.config import DEFAULTS_UNHASHED

    moved = {"learned_hc": {"policy": "worth", "finish": "none"}}
    moved["bootstrap"] = {"shorten_every": 0, "pair_turns": 0}
    assert DEFAULTS_UNHASHED["learned_hc"] == {**asdict(LearnedHCConfig()), **moved["learned_hc"]}
    assert DEFAULTS_UNHASHED["bootstrap"] == {**asdict(BootstrapConfig()), **moved["bootstrap"]}


def test_the_command_line_offers_every_preset_and_the_physics_pair_is_one_design():
    from soda_bench.cli import PRESET_NAMES

    assert set(PRESET_NAMES) == set(PRESETS)
    physics, twin = PRESETS["physics"], PRESETS["physics-twin"]
    assert physics.physics_settings() == {
        "dynamics": "physics", "physics_substeps": 10, "physics_settle": 1,
        "physics_drive": "geared",
    }  # fmt: skip
    assert twin.dynamics == "kinematic" and physics.gng_seeds() == twin.gng_seeds()
    assert (physics.n_gngs, physics.runs_per_gng, physics.episodes) == (5, 2, 2000)
    assert [physics.run_seed(g, r) for g in physics.gng_seeds() for r in range(2)] == [
        twin.run_seed(g, r) for g in twin.gng_seeds() for r in range(2)
    ]


def test_an_experiment_climbs_by_its_rule_and_its_readme_says_so(cache, tmp_path):
    """--set options.hc_rule=first_choice reaches every run's climbs (its episodes are not
    the paper's climb's), it is in the config hash, and the published README names it."""
    from soda_bench.experiments.records.published import export

    stores = {}
    for rule in ("steepest", "first_choice"):
        cfg = tiny(conditions=("A1",), episodes=4, **{"options.hc_rule": rule})
        stores[rule] = (cfg, tmp_path / rule)
        reproduce(cfg, stores[rule][1], cache_dir=cache, progress=False, outputs=False)
    (paper, a), (first, b) = stores["steepest"], stores["first_choice"]
    assert paper.config_hash() == tiny(conditions=("A1",), episodes=4).config_hash()
    assert first.config_hash() != paper.config_hash()
    assert rows(a) != rows(b)
    export(b, tmp_path / "pub")
    readme = (tmp_path / "pub" / "README.md").read_text()
    assert "climbing by the rule `first_choice` (options.hc_rule" in readme
