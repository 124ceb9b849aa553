"""Agents by name (experiments/lineup/registry.py) and the plugin protocol
(experiments/lineup/plugins.py): imported SB3 classes and agent factories, by import path,
file path and entry point, run into the same store as SODA, and every misfit is a one-line
ConfigError naming it."""

import textwrap
from pathlib import Path

import numpy as np
import pytest
from experiment_helpers import TINY, rows

from soda_bench.errors import ConfigError, RunFailed
from soda_bench.experiments.design.config import PRESETS, with_overrides
from soda_bench.experiments.lineup import registry
from soda_bench.experiments.lineup.plugins import train_plugin
from soda_bench.experiments.lineup.trainers import trainer_for
from soda_bench.experiments.records.runs import DB_NAME
from soda_bench.experiments.records.store import Store

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = f"{ROOT / 'examples' / 'qlearning_agent.py'}:QLearning"
SHORT = {"layout": "short", "max_episode_steps": 60}


@pytest.fixture(scope="module")
def gng():
    from soda_bench.agents.features import FeatureMap

    return FeatureMap(np.random.default_rng(0).uniform(200, 4000, (12, 180)))


def write_plugin(tmp_path, body, name="myplug"):
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(body))
    return path


# ------------------------------------------------------------------ resolving names
def test_builtin_names_and_aliases_resolve():
    assert registry.resolve("soda-a1") == registry.AgentEntry("A1", "soda", "options")
    assert registry.resolve("A0").kind == "soda"
    assert registry.resolve("DQN").name == "dqn" and registry.resolve("dqn").one_batch
    assert registry.resolve("ppo-cont").space == "continuous"
    assert not registry.resolve("dqn").imported


def test_an_sb3_class_by_import_path_is_an_sb3_agent():
    pytest.importorskip("stable_baselines3")
    import stable_baselines3

    entry = registry.resolve("stable_baselines3:A2C@options")
    assert (entry.kind, entry.space, entry.target) == ("sb3", "options", stable_baselines3.A2C)
    assert entry.imported and entry.one_batch


def test_a_factory_by_file_path_is_a_plugin():
    entry = registry.resolve(EXAMPLE)
    assert (entry.kind, entry.space, entry.target.__name__) == ("plugin", "discrete", "QLearning")


def test_an_entry_point_is_found_by_name(tmp_path, monkeypatch):
    write_plugin(
        tmp_path,
        """
        def make(env, *, seed, budget_steps, gng):
            raise NotImplementedError
        """,
        name="epplug",
    )
    dist = tmp_path / "epplug-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: epplug\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[soda_bench.agents]\nmine = epplug:make\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    entry = registry.resolve("mine@options")
    assert (entry.kind, entry.space, entry.target.__name__) == ("plugin", "options", "make")
    assert "installed soda_bench.agents entry points: mine" in registry.known_names()


MISFITS = [
    ("nosuchmodule_xyz:Agent", ["'nosuchmodule_xyz:Agent'", "no module named", "PYTHONPATH"]),
    ("math:nosuch", ["'math' has no attribute 'nosuch'"]),
    ("math:pi", ["a float (3.14", "neither a stable-baselines3", "learn(callback)"]),
    ("math", ["unknown agent 'math'", "MODULE:ATTR", "entry points"]),
    ("math:floor@big", ["@big is not allowed", "@options"]),
    ("os:path", ["the module posixpath", "neither"]),
    ("math:hypot", []),  # a builtin: its signature cannot be read, so it is checked when called
    ("/no/such/file.py:Agent", ["the file '/no/such/file.py' does not exist"]),
    ("a b", ["agent 'a b' is not allowed"]),
    ("A1,A0", ["agent 'A1,A0' is not allowed"]),
    (":x", ["is not MODULE:ATTR"]),
]


@pytest.mark.parametrize("name,words", MISFITS, ids=[m[0] for m in MISFITS])
def test_a_name_that_does_not_fit_is_one_line_naming_it(name, words):
    if not words:
        assert registry.resolve(name).kind == "plugin"
        return
    with pytest.raises(ConfigError) as err:
        registry.resolve(name)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_a_factory_with_the_wrong_signature_is_refused_at_config_time(tmp_path):
    path = write_plugin(tmp_path, "def make(env, seed):\n    pass\n", name="badsig")
    with pytest.raises(ConfigError, match=r"calling it that way fails: .*budget_steps"):
        with_overrides(PRESETS["smoke"], {"conditions": f"{path}:make", "budget_steps": "100"})


def test_a_module_that_fails_to_import_is_named(tmp_path):
    path = write_plugin(tmp_path, "raise RuntimeError('boom')\n", name="broken")
    with pytest.raises(ConfigError, match=r"importing .*broken.py' failed \(RuntimeError: boom\)"):
        registry.resolve(f"{path}:make")


# ------------------------------------------------------------------ the protocol
def test_the_example_learns_within_its_budget_and_is_deterministic(tmp_path, gng):
    kw = {**SHORT, "seed": 5, "budget_steps": 2000, "gng": gng}
    ra, rb = train_plugin(EXAMPLE, **kw), train_plugin(EXAMPLE, **kw)
    assert ra.outcome is None and ra.steps_spent == rb.steps_spent >= 2000
    a, b = ra.episodes, rb.episodes
    assert a and [{**e, "wall_time": 0} for e in a] == [{**e, "wall_time": 0} for e in b]
    spent = sum(e["steps"] for e in a)
    assert spent <= 2000 and spent > 2000 - SHORT["max_episode_steps"]
    assert all(e["decisions"] == e["steps"] for e in a)  # one A0 action a step


def test_the_env_a_plugin_gets_is_seeded_by_the_run_seed(tmp_path, gng):
    import sys

    path = write_plugin(
        tmp_path,
        f"""
        import sys
        sys.path.insert(0, {str(ROOT / "examples")!r})
        from qlearning_agent import QLearning

        SEEN = []  # every observation the learner saw, and every action it sampled

        class Tracing(QLearning):
            def state(self, scan):
                SEEN.append(round(float(scan.sum()), 9))
                return super().state(scan)

            def act(self, s):
                a = super().act(s)
                SEEN.append((a, int(self.env.action_space.sample())))
                return a
        """,
        name="tracing",
    )
    name = f"{path}:Tracing"
    module = sys.modules[registry.resolve(name).target.__module__]
    traces = []
    for seed in (3, 3, 4):
        module.SEEN.clear()
        train_plugin(name, **SHORT, seed=seed, budget_steps=300, gng=gng)
        traces.append(list(module.SEEN))
    assert traces[0] == traces[1] and traces[0] != traces[2] and len(traces[0]) > 600


def test_hyperparameters_reach_the_factory_and_unknown_ones_are_refused(gng):
    kw = {**SHORT, "seed": 0, "budget_steps": 300, "gng": gng}
    greedy = train_plugin(EXAMPLE, **kw, hyperparameters={"epsilon": 0.0, "alpha": 0.5})
    assert greedy != train_plugin(EXAMPLE, **kw)
    with pytest.raises(ConfigError, match=r"unknown hyperparameter\(s\) \['epsilonn'\]"):
        train_plugin(EXAMPLE, **kw, hyperparameters={"epsilonn": 0.0})


def test_a_learner_that_ignores_its_callback_is_stopped(tmp_path, gng):
    path = write_plugin(
        tmp_path,
        """
        class Greedy:
            def __init__(self, env, *, seed, budget_steps, gng):
                self.env = env
            def learn(self, callback):
                self.env.reset()
                while True:
                    _, _, term, trunc, _ = self.env.step(0)
                    if term or trunc:
                        self.env.reset()
        """,
        name="ignores",
    )
    run = train_plugin(f"{path}:Greedy", **SHORT, seed=0, budget_steps=300, gng=gng)
    assert run.outcome == "ignored-callback" and run.steps_spent == 360  # budget + an episode
    assert sum(e["steps"] for e in run.episodes) == 360


MISFITS = {
    # never resets: steps on after its first episode's truncation
    "noreset": (
        """
        def learn(self, callback):
            self.env.reset()
            while callback():
                self.env.step(1)  # backwards: never the goal, so its episode is truncated
        """,
        "no-reset",
        60,
    ),
    # never steps
    "idle": ("def learn(self, callback):\n    pass\n", None, 0),
    # stops after one episode
    "early": (
        """
        def learn(self, callback):
            self.env.reset()
            done = False
            while not done:
                _, _, term, trunc, _ = self.env.step(1)
                done = term or trunc
        """,
        None,
        60,
    ),
    # catches the refusal after its callback said stop, and goes on
    "swallows": (
        """
        def learn(self, callback):
            self.env.reset()
            while True:
                try:
                    callback()
                    _, _, term, trunc, _ = self.env.step(0)
                    if term or trunc:
                        self.env.reset()
                except Exception:
                    pass
        """,
        "past-budget",
        None,
    ),
}


@pytest.mark.parametrize("misfit", sorted(MISFITS))
def test_a_learner_that_breaks_the_protocol_gets_a_result_that_says_so(tmp_path, gng, misfit):
    body, outcome, spent = MISFITS[misfit]
    learn = textwrap.indent(textwrap.dedent(body).strip(), "    ")
    code = f"class L:\n    def __init__(self, env, **kw):\n        self.env = env\n{learn}\n"
    path = write_plugin(tmp_path, code, name=misfit)
    run = train_plugin(f"{path}:L", **SHORT, seed=0, budget_steps=300, gng=gng)
    assert run.outcome == outcome
    if spent is not None:
        assert run.steps_spent == spent
    if misfit == "swallows":  # stopped at its budget: not a step more was taken
        assert run.steps_spent == 300
    assert run.steps_spent == sum(e["steps"] for e in run.episodes) or misfit == "swallows"


def test_misfit_runs_are_stored_and_marked_by_compare_and_check(tmp_path, capsys):
    from soda_bench.cli import main

    plugins = []
    for misfit in ("noreset", "idle", "early"):
        body, _, _ = MISFITS[misfit]
        learn = textwrap.indent(textwrap.dedent(body).strip(), "    ")
        code = f"class L:\n    def __init__(self, env, **kw):\n        self.env = env\n{learn}\n"
        plugins.append(f"{write_plugin(tmp_path, code, name=misfit)}:L")
    out = tmp_path / "mixed"
    argv = ["reproduce", "--preset", "smoke", "--out", str(out), "--quiet"]
    argv += ["--agents", ",".join(["soda-a1", *plugins])]
    for k, v in {**TINY, "budget_steps": 900, "max_episode_steps": 60, "episodes": 40}.items():
        argv += ["--set", f"{k}={v}"]
    assert main(argv) == 0
    capsys.readouterr()
    assert main(["compare", "--results", str(out), "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "Experiment complete: all 8 runs finished." in text
    assert "stepped after an episode had ended without a reset" in text
    assert "spent 0 of its 900 primitive steps" in text and "finished no episode" in text
    assert "spent 60 of its 900 primitive steps" in text
    assert f"{plugins[1]}: no finished run with an episode: nothing to score" in text
    assert main(["check", "--results", str(out)]) == 0
    assert "marked" in capsys.readouterr().out


def test_a_factory_whose_learner_has_no_learn_is_named(tmp_path, gng):
    path = write_plugin(tmp_path, "def make(env, **kw):\n    return 42\n", name="nolearn")
    with pytest.raises(ConfigError, match=r"returned int, which has no learn\(callback\)"):
        train_plugin(f"{path}:make", **SHORT, seed=0, budget_steps=10, gng=gng)


def test_options_plugins_count_primitive_steps(tmp_path, gng):
    path = write_plugin(
        tmp_path,
        """
        def make(env, *, seed, budget_steps, gng):
            return Options(env, seed)
        class Options:
            def __init__(self, env, seed):
                self.env = env
            def learn(self, callback):
                self.env.reset()
                while callback():
                    _, _, term, trunc, info = self.env.step(self.env.action_space.sample())
                    if term or trunc:
                        self.env.reset()
        """,
        name="opts",
    )
    episodes = train_plugin(
        f"{path}:make@options", **SHORT, seed=1, budget_steps=400, gng=gng
    ).episodes
    assert episodes and all(e["steps"] > e["decisions"] for e in episodes)  # τ > 1 an option


# ------------------------------------------------------------------ config and runner
def test_the_config_holds_the_hyperparameters_of_imported_agents_only():
    base = {"conditions": f"A1,{EXAMPLE}", "budget_steps": "500"}
    cfg = with_overrides(PRESETS["smoke"], base)
    import dataclasses

    tuned = dataclasses.replace(cfg, hyperparams={EXAMPLE: {"alpha": 0.3}})
    assert tuned.config_hash() != cfg.config_hash() and hash(tuned) != hash(cfg)
    assert tuned.to_json() != cfg.to_json()
    from soda_bench.experiments.design.config import config_from_json

    assert config_from_json(tuned.to_json()) == tuned
    for table, words in [
        ({"A1": {"alpha": 1}}, "its hyperparameters are in baselines/"),
        ({"ppo": {"x": 1}}, "it is not one of the conditions"),
        ({EXAMPLE: {"alpha": {1, 2}}}, "values that JSON holds"),
        ({EXAMPLE: {"beta": 1}}, "unknown hyperparameter(s) ['beta']"),
        ({EXAMPLE: [1]}, "use a mapping of hyperparameter names"),
    ]:
        with pytest.raises(ConfigError) as err:
            dataclasses.replace(cfg, hyperparams=table)
        assert words in str(err.value)
    with pytest.raises(ConfigError, match="cannot be set with --set; give --hyperparams FILE"):
        with_overrides(cfg, {"hyperparams": "x"})


def test_plugins_need_a_budget():
    with pytest.raises(ConfigError, match=r"plugin agents \(.*QLearning\) need a primitive-step"):
        with_overrides(PRESETS["smoke"], {"conditions": EXAMPLE})


BUDGET = 5000  # ppo steps 16 robots side by side (baselines/ppo.yml): an episode each


def _argv(out, cache, agents, *extra):
    argv = ["reproduce", "--preset", "smoke", "--out", str(out), "--cache", str(cache)]
    argv += ["--agents", agents, "--quiet", *extra]
    for k, v in {**TINY, "budget_steps": BUDGET, "video_frames": 0}.items():
        argv += ["--set", f"{k}={v}"]
    return argv


def test_the_worked_example_runs_beside_soda_and_ppo_into_one_store(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from soda_bench.cli import main

    out, cache = tmp_path / "out", tmp_path / "cache"
    hp = tmp_path / "q.yml"
    hp.write_text("soda_bench/TMaze-v0:\n  alpha: 0.2\n  epsilon: 0.05\n")
    agents = f"soda-a1,ppo,{EXAMPLE}"
    assert main(_argv(out, cache, agents, "--hyperparams", str(hp))) == 0
    with Store(out / DB_NAME) as s:
        runs = s.runs()
        cfg = s.config_json()
    assert {r["condition"] for r in runs} == {"A1", "ppo", EXAMPLE}
    assert all(r["finished"] is not None and r["episodes_done"] >= 1 for r in runs)
    assert cfg["hyperparams"] == {EXAMPLE: {"alpha": 0.2, "epsilon": 0.05}}
    mine = [r for r in rows(out) if r["condition"] == EXAMPLE]
    assert sum(r["steps"] for r in mine if r["run_id"].endswith("r0")) <= BUDGET
    assert main(["compare", "--results", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"P(A1 > {EXAMPLE})" in text and "ppo" in text
    before = rows(out)
    assert main(_argv(out, cache, agents, "--hyperparams", str(hp))) == 0  # all done: no rerun
    assert rows(out) == before


def test_hyperparams_flag_errors_name_the_agent_and_file(tmp_path, capsys):
    from soda_bench.cli import main

    hp = tmp_path / "q.yml"
    hp.write_text("soda_bench/Corridor-v0:\n  alpha: 0.2\n")
    cases = [
        ("soda-a1", [str(hp)], "no agent here is an agent given by import path"),
        (EXAMPLE, [f"ppo={hp}"], "'ppo' is not an agent given by import path"),
        (EXAMPLE, [str(hp)], "has no entry 'soda_bench/TMaze-v0'"),
        (EXAMPLE, [str(tmp_path / "none.yml")], "none.yml' cannot be read"),
    ]
    for agents, files, words in cases:
        extra = [x for f in files for x in ("--hyperparams", f)]
        assert main(_argv(tmp_path / "o", tmp_path / "c", agents, *extra)) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "o").exists()  # refused before anything ran


def test_an_interrupted_plugin_run_is_redone_from_its_seed(tmp_path):
    """Resume at run granularity: a plugin run that failed midway leaves nothing stored, and
    the same command trains it again from its seed, to the episodes a clean run has."""
    from soda_bench.experiments.running.runner import reproduce

    marker = tmp_path / "fail-once"
    marker.write_text("")
    path = write_plugin(
        tmp_path,
        f"""
        import os
        from examples_qlearning import QLearning

        class FailsOnce(QLearning):
            def learn(self, callback):
                def check():
                    if os.path.exists({str(marker)!r}) and self.env.tally.steps_total > 400:
                        os.remove({str(marker)!r})
                        raise RuntimeError("worker lost")
                    return callback()
                super().learn(check)
        """,
        name="failsonce",
    )
    example = (ROOT / "examples" / "qlearning_agent.py").read_text()
    (tmp_path / "examples_qlearning.py").write_text(example)
    import sys

    sys.path.insert(0, str(tmp_path))
    try:
        cfg = with_overrides(
            PRESETS["smoke"],
            {**TINY, "conditions": f"{path}:FailsOnce", "budget_steps": 900, "workers": 1},
        )
        with pytest.raises(RunFailed, match="worker lost"):
            reproduce(cfg, tmp_path / "a", cache_dir=tmp_path / "c", progress=False, outputs=False)
        assert not marker.exists()
        reproduce(cfg, tmp_path / "a", cache_dir=tmp_path / "c", progress=False, outputs=False)
        reproduce(cfg, tmp_path / "b", cache_dir=tmp_path / "c", progress=False, outputs=False)
    finally:
        sys.path.remove(str(tmp_path))
    assert rows(tmp_path / "a") == rows(tmp_path / "b") and rows(tmp_path / "a")


# ------------------------------------------------------------------ reading the stores
def _tiny_run(tmp_path, out, conditions, budget=600):
    from soda_bench.experiments.running.runner import reproduce

    cfg = with_overrides(
        PRESETS["smoke"], {**TINY, "conditions": conditions, "budget_steps": budget}
    )
    reproduce(cfg, out, cache_dir=tmp_path / "cache", progress=False, outputs=False)


def test_compare_and_check_need_no_plugin_and_compare_joins_stores(tmp_path):
    from soda_bench.experiments.analysis.compare import compare, format_comparison
    from soda_bench.experiments.records.check import check

    path = write_plugin(
        tmp_path, (ROOT / "examples" / "qlearning_agent.py").read_text(), name="gone"
    )
    name = f"{path}:QLearning"
    _tiny_run(tmp_path, tmp_path / "mine", name)
    _tiny_run(tmp_path, tmp_path / "soda", "A1")
    path.unlink()  # the store is read on a machine without the plugin
    assert check(tmp_path / "mine").ok
    both = compare([tmp_path / "soda", tmp_path / "mine"], figures_dir=tmp_path / "figs")
    assert [r["agent"] for r in both["rows"]] == ["A1", name]
    assert [(p["x"], p["y"]) for p in both["pairs"]] == [("A1", name)]
    assert (tmp_path / "figs" / "compare_curves.png").is_file()
    text = format_comparison(both)
    assert f"{name} " in text and f"P(A1 > {name})" in text
    with pytest.raises(ConfigError, match="has runs in both"):
        compare([tmp_path / "soda", tmp_path / "soda"], plots=False)
    _tiny_run(tmp_path, tmp_path / "other", "A1", budget=700)
    with pytest.raises(ConfigError, match=r"differ in budget_steps: 600 vs 700"):
        compare([tmp_path / "mine", tmp_path / "other"], plots=False)


def test_the_shipped_baselines_entries_are_part_of_the_config_hash(monkeypatch):
    from soda_bench.experiments.design import config as C

    cfg = with_overrides(PRESETS["smoke"], {"conditions": "A1,ppo", "budget_steps": "100"})
    soda = with_overrides(PRESETS["smoke"], {"conditions": "A1"})
    before = (cfg.config_hash(), soda.config_hash())
    real = C.hyperparams
    monkeypatch.setattr(C, "hyperparams", lambda a, e, **kw: {**real(a, e, **kw), "n_epochs": 3})
    assert cfg.config_hash() != before[0] and soda.config_hash() == before[1]


def _module_paths(play):
    """Every chain of soda_bench.experiments modules on the stack while ``play()`` runs (a
    module calling itself counted once), but for the config's own checks (rebuilding a run's
    config checks its agent names and settings: that is the config's job)."""
    import sys

    pkg = "soda_bench.experiments."
    stack, chains = [], set()

    def profile(frame, event, arg):
        if event == "call":
            stack.append(frame.f_globals.get("__name__", ""))
            mods = [m[len(pkg) :] for m in stack if m.startswith(pkg)]
            chain = tuple(m for k, m in enumerate(mods) if k == 0 or mods[k - 1] != m)
            if chain and stack[-1].startswith(pkg) and "design.config" not in chain:
                chains.add(chain)
        elif event == "return" and stack:
            stack.pop()

    sys.setprofile(profile)
    try:
        result = play()
    finally:
        sys.setprofile(None)
    return result, chains


@pytest.mark.parametrize("agent", [EXAMPLE, "dqn"], ids=["plugin", "sb3"])
def test_a_batch_resolves_its_agent_once_and_passes_each_module_once(monkeypatch, gng, agent):
    from soda_bench.experiments.records import runs

    cfg = with_overrides(
        PRESETS["smoke"], {**TINY, "conditions": agent, "budget_steps": 300, "layout": "short"}
    )
    (spec,) = [s for s in runs.plan(cfg) if s.run_index == 0 and s.gng_seed == cfg.seed]
    batch = runs.Batch(spec, gng.W, 0, None)
    first = runs.play_batch(batch)  # imports and compiles: their calls are not the batch's
    bound = []
    real = registry.bind
    monkeypatch.setattr(runs, "bind", lambda *a, **k: bound.append(real(*a, **k)) or bound[-1])
    result, chains = _module_paths(lambda: runs.play_batch(batch))
    assert result.finished and [r[:-1] for r in result.rows] == [r[:-1] for r in first.rows]
    # The run's agent is bound once, into its complete entry ...
    (entry,) = bound
    assert entry.hyperparameters is not None and entry.make_env and trainer_for(entry)
    # ... and every module is reached by one path, never re-entered below itself: nothing
    # below the runner looks the agent up again.
    reached = {}
    for chain in chains:
        assert len(set(chain)) == len(chain), chain
        for k, module in enumerate(chain):
            reached.setdefault(module, set()).add(chain[:k])
    assert {m: len(p) for m, p in reached.items()} == dict.fromkeys(reached, 1), reached
    assert reached["lineup.registry"] == {("records.runs",)}


def test_bind_completes_an_entry_once_and_refuses_settings_it_cannot_take():
    entry = registry.bind(EXAMPLE, layout="short", hyperparameters={"epsilon": 0.0})
    assert entry.bound and dict(entry.hyperparameters) == {"epsilon": 0.0}
    assert registry.bind(entry, layout="short") is entry  # bound: used as it is
    with pytest.raises(ConfigError, match="is bound to its hyperparameters already"):
        registry.bind(entry, layout="short", hyperparameters={"epsilon": 0.5})
    with pytest.raises(ConfigError, match="'ppo' takes no hyperparameters here: its settings"):
        registry.bind("ppo", layout="short", hyperparameters={"n_steps": 8})
    with pytest.raises(ConfigError, match="unknown hyperparameter"):
        registry.bind(EXAMPLE, layout="short", hyperparameters={"epsilonn": 0.0})
    ppo = registry.bind("ppo", layout="tmaze")
    assert ppo.target.__name__ == "PPO" and ppo.hyperparameters["n_envs"] == 16
    soda = registry.bind("soda-a1", layout="tmaze")
    assert soda.bound and soda.make_env is None and trainer_for(soda) is None
