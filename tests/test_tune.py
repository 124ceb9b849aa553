"""soda-bench tune: Optuna studies of the SB3 baselines, resumable, and their reports."""

from __future__ import annotations

import csv

import pytest

from soda_bench.cli import main
from soda_bench.errors import ConfigError
from soda_bench.experiments.lineup.registry import bind
from soda_bench.experiments.lineup.search import SAMPLERS
from soda_bench.experiments.lineup.zoo import zoo_entry

pytest.importorskip("optuna")
pytest.importorskip("stable_baselines3")

from soda_bench.experiments.tracks import tune as tune_mod
from soda_bench.experiments.tracks.tune import TuneConfig, score, tune

# The short corridor (its goal ten steps away): a study of a few thousand steps in seconds.
SMALL = dict(layout="short", max_episode_steps=60, budget_steps=3000, reports=4, warmup=0.25)


def _attrs(study):
    return [
        (t.number, t.state.name, t.value, dict(t.params), dict(t.user_attrs, seconds=None))
        for t in study.get_trials()
    ]


def test_bad_settings_are_refused_naming_the_value():
    with pytest.raises(ConfigError, match=r"'A1' cannot be tuned; tunable: \['a2c'"):
        TuneConfig(agent="A1")
    with pytest.raises(ConfigError, match="trials"):
        TuneConfig(agent="ppo", trials=-1)
    with pytest.raises(ConfigError, match=r"warmup=2.0 is not allowed"):
        TuneConfig(agent="ppo", warmup=2.0)
    with pytest.raises(ConfigError, match="budget_steps"):
        TuneConfig(agent="ppo", budget_steps=0)


def test_score_is_compares_final_success():
    eps = [{"success": i >= 18} for i in range(20)]  # the last 10%: 2 episodes, both successes
    assert score(eps) == 1.0
    assert score(eps[:18]) == 0.0
    assert score([]) == 0.0


@pytest.mark.parametrize("agent", sorted(SAMPLERS))
def test_every_sampled_setting_builds_its_agent(agent):
    optuna = pytest.importorskip("optuna")
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    for _ in range(20):  # every draw of the space is a setting SB3 and the checks accept
        trial = study.ask()
        cfg = TuneConfig(agent=agent)
        tune_mod._entry(cfg, SAMPLERS[agent](trial, tune_mod._n_envs(cfg)))
        study.tell(trial, 0.0)


@pytest.mark.parametrize("agent", ["ppo", "a2c"])
def test_the_searched_activation_reaches_the_model(agent):
    """The zoo searches PPO's and A2C's activation (tanh or ReLU): the sampled name is the
    torch class of both networks SB3 builds."""
    optuna = pytest.importorskip("optuna")
    from torch import nn

    from soda_bench.experiments.lineup.sb3 import build_model

    cfg = TuneConfig(agent=agent, **SMALL)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    seen = set()
    for _ in range(12):
        trial = study.ask()
        entry = tune_mod._entry(cfg, SAMPLERS[agent](trial, tune_mod._n_envs(cfg)))
        study.tell(trial, 0.0)
        want = {"tanh": nn.Tanh, "relu": nn.ReLU}[trial.params["activation_fn"]]
        assert entry.hyperparameters["policy_kwargs"]["activation_fn"] == f"nn.{want.__name__}"
        model, env = build_model(entry, layout=cfg.layout, seed=0, max_episode_steps=20)
        layers = [type(m) for m in model.policy.mlp_extractor.modules()]
        assert want in layers and ({nn.Tanh, nn.ReLU} - {want}).isdisjoint(layers)
        env.close()
        seen.add(want)
    assert seen == {nn.Tanh, nn.ReLU}


def test_a_study_runs_and_writes_a_baselines_entry(tmp_path):
    cfg = TuneConfig(agent="ppo", trials=2, startup_trials=1, **SMALL)
    study = tune(cfg, tmp_path, log=lambda m: None)
    rows = list(csv.DictReader((tmp_path / "trials.csv").open()))
    assert [r["trial"] for r in rows] == ["0", "1"]
    assert [r["seed"] for r in rows] == ["900000", "900001"]  # 1000 * the tuning seed + trial
    assert all(int(r["episodes"]) > 0 for r in rows)
    assert all(int(r["steps"]) >= 3000 for r in rows if r["state"] == "complete")
    # best.yml is a baselines/ entry of the best trial: the project reads it and binds it.
    entry = zoo_entry(
        tmp_path / "best.yml", env_id="soda_bench/ShortCorridor-v0", space="discrete",
        agent="ppo", shipped=False,
    )  # fmt: skip
    best = max(study.get_trials(), key=lambda t: (t.value, -t.number))
    assert entry == best.user_attrs["hyperparameters"]
    # An activation is written as the zoo writes it (its train evaluates the text).
    assert "activation_fn=nn." in (tmp_path / "best.yml").read_text()
    assert entry["n_steps"] == 2 ** best.params["n_steps_pow"]
    # Going on asks for more trials than it has: a third runs; asking for two runs none.
    tune(TuneConfig(agent="ppo", trials=3, startup_trials=1, **SMALL), tmp_path, log=print)
    assert len(list(csv.DictReader((tmp_path / "trials.csv").open()))) == 3


def test_a_directory_holds_one_study(tmp_path, capsys):
    tune(TuneConfig(agent="ppo", trials=0, **SMALL), tmp_path, log=lambda m: None)
    other = dict(SMALL, budget_steps=4000)
    with pytest.raises(ConfigError, match="other settings .*budget_steps=3000, not 4000"):
        tune(TuneConfig(agent="ppo", trials=0, **other), tmp_path, log=lambda m: None)
    # Refused before anything was written: the study's own settings still go on, and a
    # report of other settings neither creates a study nor passes.
    tune(TuneConfig(agent="ppo", trials=0, **SMALL), tmp_path, log=lambda m: None)
    with pytest.raises(ConfigError, match="other settings"):
        tune_mod.open_study(TuneConfig(agent="ppo", **other), tmp_path, create=False)
    assert "b4000" not in (tmp_path / "journal.log").read_text()


def test_an_interrupted_trial_goes_on_to_the_uninterrupted_result(tmp_path, monkeypatch):
    monkeypatch.setattr(tune_mod, "CHECKPOINT_EVERY_S", 0.0)  # at every rollout
    # warmup 1: no trial is pruned, so both run to the end and are compared whole.
    cfg = TuneConfig(agent="ppo", trials=2, startup_trials=1, **{**SMALL, "warmup": 1.0})
    whole = tune(cfg, tmp_path / "whole", log=lambda m: None)

    sink = tune_mod._Trial.sink
    calls = {"n": 0}

    def sink_then_stop(self, episodes, steps, blob):
        sink(self, episodes, steps, blob)
        calls["n"] += 1
        if calls["n"] == 3:  # trial 0, a few rollouts in: as a Ctrl-C there
            raise KeyboardInterrupt

    monkeypatch.setattr(tune_mod._Trial, "sink", sink_then_stop)
    with pytest.raises(KeyboardInterrupt):
        tune(cfg, tmp_path / "cut", log=lambda m: None)
    assert (tmp_path / "cut" / "trials" / "0.ckpt").is_file()
    monkeypatch.setattr(tune_mod._Trial, "sink", sink)
    logged = []
    cut = tune(cfg, tmp_path / "cut", log=logged.append)
    assert any("trial 1: resumed at" in m for m in logged), logged
    assert not (tmp_path / "cut" / "trials" / "0.ckpt").exists()

    done = [t for t in cut.get_trials() if t.state.name == "COMPLETE"]
    # The rerun of trial 0 (trial 1, run 0) has trial 0's settings, seed and result, and the
    # next run (trial 2) is the uninterrupted study's trial 1: the same study.
    assert [t.user_attrs["run"] for t in done] == [0, 1]
    for t, again in zip(whole.get_trials(), done, strict=True):
        assert again.params == t.params
        assert again.value == t.value
        for key in ("seed", "steps", "episodes", "mean_return", "hyperparameters"):
            assert again.user_attrs[key] == t.user_attrs[key], key


def test_the_stop_hook_ends_training_early():
    from soda_bench.experiments.lineup.sb3 import build_model, learn_recorded

    entry = bind("a2c", layout="short")
    model, _ = build_model(entry, layout="short", seed=0, max_episode_steps=50)
    seen = []

    def stop(steps, recent):
        seen.append(steps)
        return steps >= 500

    _, rec = learn_recorded(model, 5000, stop=stop)
    assert 500 <= rec.steps_total < 600 and seen[-1] == rec.steps_total


def test_the_command_line(tmp_path, capsys):
    args = ["tune", "--agent", "ppo", "--out", str(tmp_path), "--budget-steps", "2000"]
    with pytest.raises(SystemExit):
        main([*args, "--trials", "x"])
    assert main([*args, "--trials", "0", "--warmup", "3"]) == 2
    assert "warmup=3.0 is not allowed" in capsys.readouterr().err
    assert main([*args, "--trials", "1", "--quiet"]) == 0
    assert main([*args, "--report-only"]) == 0
    out = capsys.readouterr().out
    assert "ppo-tmaze-b2000-s900: 1 finished trial(s)" in out


def test_report_only_needs_a_study(tmp_path, capsys):
    assert main(["tune", "--agent", "ppo", "--out", str(tmp_path), "--report-only"]) == 2
    assert "holds no tuning study" in capsys.readouterr().err
