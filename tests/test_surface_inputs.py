"""Bad inputs, third suite (issue 18): the newer surfaces, tried as a hostile new user would.

Plugins and their modules, rl-zoo hyperparameter files (hostile YAML included), several stores
and published directories given to ``compare``, damaged stores given to ``check``, the options
env, the env a learner is handed, and the dm-control loader with dm_control's own keyword
arguments. Every case is one line of the project's own error type that names the bad value (or
file) and says what is allowed, or a stored result that says exactly what happened.

The cases are data: (what to call, the error class, strings the message must contain).
"""

from __future__ import annotations

import shutil
import sqlite3
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from experiment_helpers import expect, tiny
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from soda_bench.agents.features import FeatureMap
from soda_bench.agents.options import OptionConfig
from soda_bench.envs.gym_env import EpisodeEnds
from soda_bench.errors import ConfigError, EpisodeOver, SodaBenchError, StoreError
from soda_bench.experiments.analysis.compare import compare, format_comparison
from soda_bench.experiments.design.config import PRESETS, load_config_file, with_overrides
from soda_bench.experiments.lineup import registry
from soda_bench.experiments.lineup.zoo import zoo_entry
from soda_bench.experiments.records.check import check, format_check
from soda_bench.experiments.records.published import export
from soda_bench.experiments.records.runs import DB_NAME
from soda_bench.experiments.running.runner import reproduce
from soda_bench.wrappers import SodaOptionsEnv
from soda_bench.yaml_strict import MAX_YAML_VALUES, load_yaml_strict

SMOKE = PRESETS["smoke"]


# ---------------------------------------------------------------------- plugins
def _module(tmp_path, body: str, name: str) -> str:
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(body))
    return str(path)


IMPORT_FAILURES = [
    ("raise SystemExit(3)", "SystemExit: 3"),
    ("raise SystemExit('no GPU here')", "SystemExit: no GPU here"),
    ("import sys; sys.exit()", "SystemExit"),
    ("raise KeyboardInterrupt", "KeyboardInterrupt"),
    ("raise RuntimeError('boom')", "RuntimeError: boom"),
    ("import no_such_module_here", "No module named 'no_such_module_here'"),
    ("1 / 0", "ZeroDivisionError"),
    ("def f(:\n    pass", "SyntaxError"),
    ("raise ValueError('line one\\nline two')", "ValueError: line one"),
    ("import os; os.environ['X'] = 1", "TypeError"),
]


@pytest.mark.parametrize(("body", "needle"), IMPORT_FAILURES, ids=[c[1] for c in IMPORT_FAILURES])
def test_a_plugin_module_that_fails_at_import_is_one_line_naming_it(tmp_path, body, needle):
    path = _module(tmp_path, body + "\n", "broken")
    expect(ConfigError, lambda: registry.resolve(f"{path}:make"), "broken.py", needle, "failed")


FACTORY_MISFITS = [
    ("make = 42", "make", "neither a stable-baselines3 algorithm class"),
    ("make = 'a string'", "make", "neither a stable-baselines3 algorithm class"),
    ("def make():\n    pass", "make", "calling it that way fails"),
    ("def make(env):\n    pass", "make", "calling it that way fails"),
    ("def make(env, seed, budget_steps, gng, extra):\n    pass", "make", "calling it that way"),
    ("class A:\n    pass", "A", "calling it that way fails"),
    ("x = 1", "make", "has no attribute 'make'"),
    ("x = 1", "x.y", "has no attribute 'x.y'"),
]


@pytest.mark.parametrize(("body", "attr", "needle"), FACTORY_MISFITS)
def test_an_object_that_is_no_agent_factory_is_refused_naming_it(tmp_path, body, attr, needle):
    path = _module(tmp_path, body + "\n", "misfit")
    expect(ConfigError, lambda: registry.resolve(f"{path}:{attr}"), needle)


BAD_NAMES = [
    ("", "agent '' is not allowed"),
    (":", "is not MODULE:ATTR or FILE.py:ATTR"),
    ("mod:", "is not MODULE:ATTR or FILE.py:ATTR"),
    (":attr", "is not MODULE:ATTR or FILE.py:ATTR"),
    ("/nowhere/at/all.py:make", "does not exist"),
    ("soda_bench_no_such_pkg:make", "no module named 'soda_bench_no_such_pkg'"),
    ("A3", "unknown agent 'A3'"),
    ("soda-a3", "unknown agent 'soda-a3'"),
    ("ppo@discreet", "@discreet"),
    ("dqn@options", "dqn@options"),
]


@pytest.mark.parametrize(("name", "needle"), BAD_NAMES)
def test_a_bad_agent_name_is_one_line_naming_it(name, needle):
    expect(ConfigError, lambda: registry.resolve(name), needle)


def test_a_plugin_name_that_is_not_text_is_refused():
    for bad in (None, 3, ["ppo"], {"a": 1}):
        expect(ConfigError, lambda b=bad: with_overrides(SMOKE, {"conditions": [b]}), "conditions")


# ---------------------------------------------------------------------- hyperparameter files
ENV = "soda_bench/TMaze-v0"


def _zoo(tmp_path, text: str, *, space: str = "discrete", agent: str = "ppo"):
    f = tmp_path / "hp.yml"
    f.write_text(text)
    return lambda: zoo_entry(f, env_id=ENV, space=space, agent=agent, shipped=False)


HP_CASES = [
    ("a: [1, 2\n", "not valid YAML"),
    (f"{ENV}:\n  gamma: 0.9\n  gamma: 0.99\n", "the key 'gamma' is set twice"),
    ("- a\n- b\n", "the top level must be a mapping"),
    ("other/Env-v0:\n  gamma: 0.9\n", f"has no entry '{ENV}'"),
    (f"{ENV}: 3\n", "must be a mapping of hyperparameter names"),
    (f"{ENV}:\n  policy: 3\n", "policy=3; use a name"),
    (f"{ENV}:\n  n_envs: 0\n", "n_envs=0"),
    (f"{ENV}:\n  n_envs: -4\n", "n_envs=-4"),
    (f"{ENV}:\n  n_envs: sixteen\n", "n_envs='sixteen'"),
    (f"{ENV}:\n  n_envs: 100000\n", "n_envs=100000"),
    (f"{ENV}:\n  n_envs: 1.5\n", "n_envs=1.5"),
    (f"{ENV}:\n  n_timesteps: 0\n", "n_timesteps=0; use a number of steps >= 1"),
    (f"{ENV}:\n  n_timesteps: -1e6\n", "n_timesteps="),
    (f"{ENV}:\n  n_timesteps: lots\n", "n_timesteps='lots'"),
    (f"{ENV}:\n  n_timesteps: true\n", "n_timesteps=True"),
    (f"{ENV}:\n  learning_rate: abc\n", "learning_rate='abc' is not allowed"),
    (f"{ENV}:\n  learning_rate: lin_\n", "learning_rate='lin_' is not allowed"),
    (f"{ENV}:\n  learning_rate: lin_x\n", "learning_rate='lin_x' is not allowed"),
    (f"{ENV}:\n  learning_rate: cos_3e-4\n", "learning_rate='cos_3e-4'"),
    (f"{ENV}:\n  learning_rate: lin_-3e-4\n", "learning_rate='lin_-3e-4'"),
    (f"{ENV}:\n  clip_range: wide\n", "clip_range='wide' is not allowed"),
    (f"{ENV}:\n  clip_range_vf: lin_0\n", "clip_range_vf='lin_0'"),
    (f"{ENV}:\n  policy_kwargs: 'dict(activation_fn=nn.Softmax)'\n", "policy_kwargs="),
    (f"{ENV}:\n  policy_kwargs: 'dict(activation_fn=os.system)'\n", "policy_kwargs="),
    (f"{ENV}:\n  policy_kwargs: {{activation_fn: sigmoid}}\n", "activation_fn='sigmoid'"),
    (f"{ENV}:\n  policy_kwargs: {{activation_fn: 3}}\n", "activation_fn=3 is not allowed"),
    (f'{ENV}:\n  policy_kwargs: \'__import__("os").system("true")\'\n', "policy_kwargs="),
    (f"{ENV}:\n  policy_kwargs: 'dict(net_arch=[64, 64]'\n", "policy_kwargs="),
    (f"{ENV}:\n  policy_kwargs: '[64, 64]'\n", "give a mapping of literal values"),
    (f"{ENV}:\n  policy_kwargs: 42\n", "policy_kwargs=42"),
    (f"{ENV}:\n  policy_kwargs: [64, 64]\n", "policy_kwargs=[64, 64]"),
    (f"{ENV}:\n  policy_kwargs: 'dict(**other)'\n", "policy_kwargs="),
    ("x: &x [*x]\n", "a recursive alias"),
]


@pytest.mark.parametrize(("text", "needle"), HP_CASES)
def test_a_bad_hyperparameter_file_is_one_line_naming_it(tmp_path, text, needle):
    msg = expect(ConfigError, _zoo(tmp_path, text), needle)
    assert "hp.yml" in msg


def test_the_zoos_string_policy_kwargs_are_read_without_running_them(tmp_path):
    text = f"{ENV}:\n  policy_kwargs: 'dict(net_arch=dict(pi=[32], vf=[32]), ortho_init=False)'\n"
    entry = _zoo(tmp_path, text)()
    assert entry["policy_kwargs"] == {"net_arch": {"pi": [32], "vf": [32]}, "ortho_init": False}


@pytest.mark.parametrize(
    "written",
    ["'dict(activation_fn=nn.ReLU, net_arch=[32])'", "{activation_fn: relu, net_arch: [32]}",
     "{activation_fn: nn.ReLU, net_arch: [32]}"],
)  # fmt: skip
def test_an_activation_is_read_by_name_from_the_zoos_table(tmp_path, written):
    import torch

    from soda_bench.experiments.lineup.zoo import policy_kwargs_text, read_policy_kwargs
    from soda_bench.experiments.lineup.zoo import sb3_policy_kwargs as to_sb3

    entry = _zoo(tmp_path, f"{ENV}:\n  policy_kwargs: {written}\n")()
    assert entry["policy_kwargs"] == {"activation_fn": "nn.ReLU", "net_arch": [32]}
    assert to_sb3(entry["policy_kwargs"])["activation_fn"] is torch.nn.ReLU
    # Written back as the zoo writes it (its train evaluates the text), and read back the same.
    text = policy_kwargs_text({"net_arch": {"pi": [8], "vf": [8]}, "activation_fn": "nn.ReLU"})
    assert text == "dict(net_arch=dict(pi=[8], vf=[8]), activation_fn=nn.ReLU)"
    again = {"policy_kwargs": text}
    read_policy_kwargs(again, where="x")
    assert again["policy_kwargs"] == {
        "net_arch": {"pi": [8], "vf": [8]},
        "activation_fn": "nn.ReLU",
    }
    assert policy_kwargs_text({"net_arch": [8]}) == {"net_arch": [8]}  # no activation: a mapping
    given = {"policy_kwargs": {"activation_fn": torch.nn.Tanh}}  # torch's class, from Python
    read_policy_kwargs(given, where="x")
    assert given["policy_kwargs"] == {"activation_fn": "nn.Tanh"}


def _bomb(levels: int, width: int = 9) -> str:
    lines = ["a0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    for k in range(1, levels):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("levels", [6, 9, 12])
def test_a_yaml_bomb_is_refused_at_once_in_every_yaml_the_project_reads(tmp_path, levels):
    text = _bomb(levels)
    for path, call in (
        ("hp.yml", lambda: _zoo(tmp_path, text)()),
        ("exp.yaml", lambda: load_config_file(tmp_path / "exp.yaml")),
    ):
        (tmp_path / "exp.yaml").write_text("preset: quick\n" + text)
        t0 = time.perf_counter()
        msg = expect(ConfigError, call, path, "refused", f"more than {MAX_YAML_VALUES:,} values")
        assert time.perf_counter() - t0 < 5.0, msg  # generous: refused, not expanded


def test_a_yaml_whose_aliases_stay_small_is_read():
    data = load_yaml_strict("base: &b {gamma: 0.9}\nx: *b\ny: [*b, *b]\n")
    assert data["y"][1] == {"gamma": 0.9}


@pytest.mark.parametrize("suffix", [".yaml", ".toml"])
def test_a_huge_config_file_is_refused_before_it_is_read(tmp_path, suffix):
    f = tmp_path / f"big{suffix}"
    with open(f, "w") as out:
        out.write("# " + "x" * 5_000_000 + "\n")
    expect(ConfigError, lambda: load_config_file(f), "big", "bytes long", "at most")


def test_a_huge_hyperparameter_file_is_refused(tmp_path):
    expect(ConfigError, _zoo(tmp_path, "# " + "y" * 5_000_000 + "\n"), "bytes long")


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.text(max_size=200))
def test_any_text_as_a_hyperparameter_file_is_an_entry_or_one_line(tmp_path, text):
    try:
        _zoo(tmp_path, text)()
    except ConfigError as err:
        assert "\n" not in str(err)


SB3_BUILD_CASES = [
    ({"n_steps": 0}, "n_steps * n_envs` must be greater than 1"),
    ({"batch_size": 0}, "batch_size` must be greater than 1"),
    ({"policy": "CnnPolicy"}, "NatureCNN"),
    ({"n_epochs": "four"}, "n_epochs='four' is not allowed; PPO takes int"),
    ({"gamma": True}, "gamma=True is not allowed; PPO takes float"),
    ({"policy_kwargs": {"net_arch": "wide"}}, "PPO cannot be built"),
]


@pytest.mark.parametrize(("params", "needle"), SB3_BUILD_CASES)
def test_sb3_settings_the_algorithm_refuses_fail_before_anything_runs(tmp_path, params, needle):
    pytest.importorskip("stable_baselines3")
    cfg = with_overrides(SMOKE, {"conditions": "stable_baselines3:PPO", "budget_steps": "500"})
    from dataclasses import replace

    cfg = replace(cfg, hyperparams={"stable_baselines3:PPO": {"n_steps": 64, **params}})
    out = tmp_path / "out"
    expect(
        ConfigError, lambda: reproduce(cfg, out, progress=False), "stable_baselines3:PPO", needle
    )
    assert not out.exists()  # refused before any store, GNG or run


# ---------------------------------------------------------------------- compare over sources
@pytest.fixture(scope="module")
def store(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("store")
    reproduce(tiny(), out, cache_dir=cache, progress=False, outputs=False)
    return out


def _variant(tmp_path_factory, cache, **kw):
    out = tmp_path_factory.mktemp("variant")
    reproduce(tiny(**kw), out, cache_dir=cache, progress=False, outputs=False)
    return out


@pytest.fixture(scope="module")
def budget(tmp_path_factory, cache):
    return _variant(tmp_path_factory, cache, budget_steps=900)


@pytest.fixture(scope="module")
def short(tmp_path_factory, cache):
    return _variant(tmp_path_factory, cache, max_episode_steps=200)


@pytest.fixture(scope="module")
def plus(tmp_path_factory, cache):
    return _variant(tmp_path_factory, cache, layout="plus")


def test_compare_refuses_sources_that_differ_naming_the_difference(store, budget, short, plus):
    expect(ConfigError, lambda: compare([store, budget], plots=False), "budget_steps: 0 vs 900")
    expect(
        ConfigError, lambda: compare([store, short], plots=False), "max_episode_steps: 300 vs 200"
    )
    expect(ConfigError, lambda: compare([store, plus], plots=False), "the maze (layout)")
    expect(ConfigError, lambda: compare([budget, plus], plots=False), "differ in")


def test_compare_refuses_one_agent_from_two_sources(store, tmp_path):
    pub = tmp_path / "pub"
    export(store, pub)
    expect(ConfigError, lambda: compare([store, pub], plots=False), "agent 'A0' has runs in both")


def test_compare_sets_one_agents_variants_side_by_side_under_a_label(store, tmp_path):
    """LABEL=DIR names that store's agents "AGENT (LABEL)": the same runs, scored as their
    own agent (a variant: another setting, another store)."""
    from soda_bench.experiments.analysis.compare import source

    pub = tmp_path / "pub"
    export(store, pub)
    result = compare([str(store), f"again={pub}"], plots=False)
    rows = {r["agent"]: r for r in result["rows"]}
    assert "A0 (again)" in rows and "A0" in rows and not result["unscored"]
    assert rows["A0 (again)"]["success"] == rows["A0"]["success"]
    assert rows["A0 (again)"]["gngs"] == rows["A0"]["gngs"]  # still grouped by its GNG
    assert source(str(pub)) == (pub, None)  # a directory's own name is never split
    assert source("a=b=c") == (Path("b=c"), "a")
    for bad in ("=published/paper", "first-choice="):
        expect(ConfigError, lambda bad=bad: source(bad), "LABEL=DIR")


@pytest.mark.parametrize(
    "what", ["missing", "a file", "empty dir", "not sqlite", "empty sqlite", "published, no runs"]
)
def test_compare_refuses_what_is_not_results_in_one_line(store, tmp_path, what):
    bad = tmp_path / "bad"
    if what == "a file":
        bad.write_text("x")
    elif what == "empty dir":
        bad.mkdir()
    elif what == "not sqlite":
        bad.mkdir()
        (bad / DB_NAME).write_bytes(b"this is not a database at all" * 40)
    elif what == "empty sqlite":
        bad.mkdir()
        sqlite3.connect(bad / DB_NAME).execute("CREATE TABLE x (y)").connection.close()
    elif what == "published, no runs":
        bad.mkdir()
        (bad / "manifest.json").write_text("{}")
    expect(StoreError, lambda: compare([store, bad], plots=False), str(bad))


def test_compare_with_no_source_is_refused():
    expect(ConfigError, lambda: compare([], plots=False), "at least one results directory")


def test_compare_of_an_experiment_cut_short_says_so_and_names_every_run(store, tmp_path):
    out = tmp_path / "cut"
    shutil.copytree(store, out)
    with sqlite3.connect(out / DB_NAME) as c:  # one run in progress, one not started
        c.execute("DELETE FROM episodes WHERE run_id = 'A1-g0-r1' AND episode >= 2")
        c.execute("UPDATE runs SET episodes_done = 2, finished = NULL WHERE run_id = 'A1-g0-r1'")
        c.execute("DELETE FROM episodes WHERE run_id = 'A1-g0-r0'")
        c.execute("UPDATE runs SET episodes_done = 0, finished = NULL WHERE run_id = 'A1-g0-r0'")
    text = format_comparison(compare(out, plots=False))
    assert "UNFINISHED EXPERIMENT: 2 of 4 runs finished, 1 in progress, 1 not started" in text
    assert "in progress: g0 r1" in text and "not started: g0 r0" in text
    assert "A1: no finished run with an episode: nothing to score" in text
    assert "Statistics are of finished runs only." in text


def test_compare_of_agents_with_no_episode_at_all_is_rows_not_a_traceback(store, tmp_path):
    out = tmp_path / "none"
    shutil.copytree(store, out)
    with sqlite3.connect(out / DB_NAME) as c:
        c.execute("DELETE FROM episodes")
        c.execute("UPDATE runs SET episodes_done = 0, finished = NULL, checkpoint = NULL")
    result = compare(out, plots=True, figures_dir=tmp_path / "figs")
    text = format_comparison(result)
    assert result["rows"] == [] and result["figures"] == []
    for agent in ("A0", "A1"):
        assert f"{agent}: 0 of 2 runs finished" in text and f"{agent}: no finished run" in text


# ---------------------------------------------------------------------- damaged stores
def _damaged(store, tmp_path, sql: str):
    out = tmp_path / "damaged"
    shutil.copytree(store, out)
    with sqlite3.connect(out / DB_NAME) as c:
        c.executescript(sql)
    return out


DAMAGE = [
    ("INSERT INTO episodes VALUES ('ghost','A1',0,0,0,-1,1,1,0,0,0,0.1);", "orphan episode rows"),
    ("UPDATE episodes SET steps = 0 WHERE run_id='A0-g0-r0' AND episode=1;", "fewer than 1"),
    ("UPDATE episodes SET steps = 99999 WHERE run_id='A0-g0-r0' AND episode=1;", "more primitive"),
    ("UPDATE episodes SET decisions = 0 WHERE run_id='A0-g0-r0' AND episode=2;", "decisions not"),
    ("UPDATE episodes SET decisions = steps + 1 WHERE run_id='A1-g0-r0';", "decisions not"),
    ("UPDATE episodes SET collisions = -1 WHERE run_id='A1-g0-r1' AND episode=0;", "collisions"),
    ("UPDATE episodes SET success = 2 WHERE run_id='A1-g0-r1' AND episode=3;", "not 0 or 1"),
    ("UPDATE episodes SET truncated = 7 WHERE run_id='A1-g0-r1' AND episode=3;", "not 0 or 1"),
    ("UPDATE episodes SET success = 1, truncated = 1 WHERE run_id='A0-g0-r1';", "both successful"),
    ("UPDATE episodes SET return = 5 WHERE run_id='A0-g0-r1' AND episode=4;", "a return no"),
    ("UPDATE episodes SET return = -1e9 WHERE run_id='A0-g0-r1' AND episode=4;", "a return no"),
    ("UPDATE episodes SET wall_time = -1 WHERE run_id='A0-g0-r1' AND episode=5;", "wall time"),
    (
        "UPDATE episodes SET condition = 'A1' WHERE run_id='A0-g0-r1' AND episode=5;",
        "another agent",
    ),
    ("UPDATE episodes SET run_seed = 77 WHERE run_id='A0-g0-r0' AND episode=0;", "another agent"),
    ("UPDATE episodes SET episode = episode + 10 WHERE run_id='A0-g0-r1';", "numbered from 10"),
    ("DELETE FROM episodes WHERE run_id='A0-g0-r1' AND episode=2;", "episodes 2 are missing"),
    ("DELETE FROM episodes WHERE run_id='A0-g0-r1' AND episode IN (1, 3);", "episodes 1, 3 are"),
    ("DELETE FROM episodes WHERE run_id='A0-g0-r1' AND episode=5;", "5 episode rows for 6"),
    (
        "INSERT INTO runs (run_id, condition, gng_seed, run_index, run_seed, episodes_target,"
        " config, config_hash, package_version) VALUES ('zz-g0-r0','zz',0,0,0,6,'{}','h','0');",
        "its agent 'zz' is no agent of the config",
    ),
    (
        "INSERT INTO runs (run_id, condition, gng_seed, run_index, run_seed, episodes_target,"
        " config, config_hash, package_version) VALUES ('A1-g0-r9','A1',0,9,9,6,'{}','h','0');",
        "it is not a run of the config's design",
    ),
    ("UPDATE meta SET value = 'abc' WHERE key = 'config_hash';", "does not match the stored"),
    ("UPDATE meta SET value = '1' WHERE key = 'results_version';", "results version 1"),
    ("UPDATE meta SET value = '{\"episodes\": -1}' WHERE key = 'config';", "config is damaged"),
    ("UPDATE runs SET checkpoint = x'00' WHERE run_id = 'A1-g0-r0';", "checkpoint is damaged"),
    ("UPDATE artifacts SET value = x'00' WHERE name = 'gng-0.npz';", "not a readable GNG"),
]


@pytest.mark.parametrize(("sql", "needle"), DAMAGE, ids=[d[1] for d in DAMAGE])
def test_check_names_what_is_wrong_with_a_store(store, tmp_path, sql, needle):
    out = _damaged(store, tmp_path, sql)
    result = check(out)
    text = format_check(result)
    assert not result.ok and needle in text, text
    assert "recover" in text


@pytest.mark.parametrize(
    ("sql", "gone"),
    [
        ("INSERT INTO episodes VALUES ('ghost','A1',0,0,0,-1,1,1,0,0,0,0.1);", "orphans"),
        ("UPDATE episodes SET steps = 0 WHERE run_id='A0-g0-r0' AND episode=1;", "A0-g0-r0"),
        ("UPDATE episodes SET episode = episode + 10 WHERE run_id='A0-g0-r1';", "A0-g0-r1"),
    ],
)
def test_check_repair_then_reproduce_makes_the_store_whole(store, cache, tmp_path, sql, gone):
    from experiment_helpers import rows

    out = _damaged(store, tmp_path, sql)
    repaired = check(out, repair=True)
    assert "repaired" in format_check(repaired)
    reproduce(tiny(), out, cache_dir=cache, progress=False, outputs=False)
    assert check(out).ok and rows(out) == rows(store)


# ---------------------------------------------------------------------- the options env
@pytest.fixture(scope="module")
def features():
    return FeatureMap(np.random.default_rng(0).uniform(200.0, 4000.0, (6, 180)))


def _base(**kw):
    return gym.make("soda_bench/ShortCorridor-v0", **kw)


OPTIONS_ARGS = [
    (lambda f: SodaOptionsEnv("tmaze", f), "env='tmaze' is not allowed"),
    (lambda f: SodaOptionsEnv(None, f), "env=None is not allowed"),
    (lambda f: SodaOptionsEnv(_base(action_type="continuous"), f), "the options step A0"),
    (lambda f: SodaOptionsEnv(_base(), f, observation="pixels"), "observation='pixels'"),
    (lambda f: SodaOptionsEnv(_base(), f, observation=None), "observation=None"),
    (lambda f: SodaOptionsEnv(_base(), f, gamma=-0.1), "gamma"),
    (lambda f: SodaOptionsEnv(_base(), f, gamma=1.5), "gamma"),
    (lambda f: SodaOptionsEnv(_base(), f, gamma=float("nan")), "gamma"),
    (lambda f: SodaOptionsEnv(_base(), f, gamma="1"), "gamma"),
    (lambda f: SodaOptionsEnv(_base(), f, options={"tf_max_steps": 3}), "use None or an Option"),
    (lambda f: SodaOptionsEnv(_base(), np.zeros((3, 17))), "prototypes have 17 beams"),
    (lambda f: SodaOptionsEnv(_base(), np.full((3, 180), np.nan)), "NaN or infinite"),
    (lambda f: SodaOptionsEnv(_base(), np.zeros((0, 180))), "prototypes must be"),
    (lambda f: SodaOptionsEnv(_base(), "no/such/gng.npz"), "no/such/gng.npz"),
    (lambda f: SodaOptionsEnv(_base(), [[1, 2], [3]]), "prototypes must be"),
]


@pytest.mark.parametrize(("make", "needle"), OPTIONS_ARGS)
def test_the_options_env_refuses_bad_arguments_naming_them(features, make, needle):
    expect(SodaBenchError, lambda: make(features), needle)


@pytest.mark.parametrize("action", [-1, 4, 1.5, True, "0", None, np.array([1, 2]), np.int64(9)])
def test_the_options_env_refuses_a_bad_option(features, action):
    env = SodaOptionsEnv(_base(), features)
    env.reset(seed=0)
    expect(ConfigError, lambda: env.step(action), "options are the integers 0..3")


def test_the_options_env_refuses_a_step_before_reset_and_after_the_end(features):
    env = SodaOptionsEnv(_base(max_episode_steps=30), features, options=OptionConfig())
    expect(EpisodeOver, lambda: env.step(0), "before the first reset()")
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(1)
        done = term or trunc
    expect(EpisodeOver, lambda: env.step(1), "after the episode", "call reset() first")
    env.reset(seed=1)
    env.step(0)  # a reset starts a new episode


# ---------------------------------------------------------------------- the env a learner gets
@pytest.mark.parametrize("limit", [1, 5, 40])
def test_a_step_after_a_truncation_is_refused_by_episode_ends(limit):
    env = EpisodeEnds(_base(max_episode_steps=limit))
    env.reset(seed=0)
    for _ in range(limit - 1):
        assert env.step(1)[3] is False
    assert env.step(1)[3] is True
    for _ in range(3):  # and every step after it, never a counted step
        expect(EpisodeOver, lambda: env.step(1), "was truncated", "call reset() first")
    env.reset()
    env.step(1)


def test_a_step_after_the_goal_is_refused_by_episode_ends_and_by_the_env():
    env = EpisodeEnds(_base())
    env.reset(seed=0)
    term = False
    while not term:
        _, _, term, _, _ = env.step(0)
    expect(EpisodeOver, lambda: env.step(0), "terminated (the robot reached the goal)")
    raw = _base().unwrapped
    raw.reset(seed=0)
    while not raw.step(0)[2]:
        pass
    expect(EpisodeOver, lambda: raw.step(0), "after the episode terminated")


@pytest.mark.parametrize("space", ["discrete", "continuous", "options"])
def test_every_env_the_runner_hands_a_learner_refuses_steps_after_the_end(space, features):
    from soda_bench.experiments.lineup.spaces import make_env

    env = make_env(space, layout="short", max_episode_steps=3, gng=features)
    env.reset(seed=0)
    action = np.zeros(2, dtype=np.float32) if space == "continuous" else 1
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(action)
        done = term or trunc
    expect(EpisodeOver, lambda: env.step(action), "call reset() first")


# ---------------------------------------------------------------------- dm-control's load
def _load(*args, **kwargs):
    from soda_bench import dmc

    return dmc.load(*args, **kwargs)


DMC_CASES = [
    (("maze",), {}, "unknown domain 'maze'"),
    ((3,), {}, "unknown domain 3"),
    (("tmaze", "run"), {}, "unknown task 'run'"),
    (("tmaze", None), {}, "unknown task None"),
    (("tmaze", "navigate", "random"), {}, "task_kwargs='random' is not allowed"),
    (("tmaze", "navigate", [("random", 0)]), {}, "task_kwargs="),
    (("tmaze", "navigate", {"layout": "plus"}), {}, "may not set layout"),
    (("tmaze", "navigate", {"dynamics": "fast"}), {}, "dynamics='fast'"),
    (("tmaze", "navigate", {"action_type": "joint"}), {}, "action_type='joint'"),
    (("tmaze", "navigate", {"random": -1}), {}, "random"),
    (("tmaze", "navigate", {"random": "seed"}), {}, "random"),
    (("tmaze", "navigate", {"speed": 2}), {}, "speed"),
    (("tmaze", "navigate", {"environment_kwargs": {}}), {}, "task_kwargs may not hold"),
    (("tmaze", "navigate", None, "fast"), {}, "environment_kwargs='fast'"),
    (("tmaze", "navigate", None, {"time_limit": -5}), {}, "time_limit"),
    (("tmaze", "navigate", None, {"time_limit": "long"}), {}, "time_limit"),
    (("tmaze", "navigate", None, {"control_timestep": 0.02}), {}, "control_timestep=0.02"),
    (("tmaze", "navigate", None, {"flat_observation": "yes"}), {}, "flat_observation='yes'"),
    (("tmaze", "navigate", None, {"legacy_step": 1}), {}, "legacy_step=1"),
    (("tmaze", "navigate", None, {"n_sub_steps": 5}), {}, "n_sub_steps"),
    (("tmaze", "navigate"), {"visualize_reward": "yes"}, "visualize_reward='yes'"),
    (("tmaze", "navigate"), {"visualize_reward": 1}, "visualize_reward=1"),
]


@pytest.mark.parametrize(("args", "kwargs", "needle"), DMC_CASES)
def test_dm_control_load_refuses_bad_arguments_naming_them(args, kwargs, needle):
    expect(ConfigError, lambda: _load(*args, **kwargs), needle)


def test_dm_control_load_takes_dm_controls_own_keywords():
    env = _load(
        domain_name="short",
        task_name="navigate",
        task_kwargs={"random": 0},
        environment_kwargs={"time_limit": 2.0, "flat_observation": True},
        visualize_reward=True,
    )
    step = env.reset()
    assert "observations" in step.observation


# ---------------------------------------------------------------------- config values, fuzzed
@settings(max_examples=60, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(["budget_steps", "episodes", "gng_restart_every", "runs_per_gng", "seed"]),
        st.one_of(st.integers(-10, 10**13), st.text(max_size=8), st.floats(allow_nan=True)),
        max_size=3,
    )
)
def test_any_override_is_a_config_or_one_line(overrides):
    try:
        with_overrides(SMOKE, {k: str(v) for k, v in overrides.items()})
    except ConfigError as err:
        assert "\n" not in str(err)
