"""stable-baselines3 baselines and the SODA options wrapper."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from soda_bench.agents import gng_config, train_gng
from soda_bench.envs.scan_env import ScanEnv
from soda_bench.experiments.lineup.sb3 import train_sb3
from soda_bench.experiments.lineup.zoo import SB3_AGENTS, hyperparams
from soda_bench.wrappers import SodaOptionsEnv

pytest.importorskip("stable_baselines3")


@pytest.fixture(scope="module")
def gng_file(tmp_path_factory):
    g = train_gng(ScanEnv(), gng_config("literal", lam=500), steps=8000, seed=0)
    return str(g.save(tmp_path_factory.mktemp("gng") / "g.npz", meta={"layout": "tmaze"}))


def test_every_agent_has_hyperparameters_for_the_tmaze():
    for agent in SB3_AGENTS:
        params = hyperparams(agent, "soda_bench/TMaze-v0")
        assert params["policy"] == "MlpPolicy"
    with pytest.raises(ValueError, match="unknown SB3 agent 'td3'"):
        hyperparams("td3", "soda_bench/TMaze-v0")


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
@pytest.mark.parametrize("observation", ["activations", "onehot"])
def test_options_wrapper_is_a_valid_env_whose_steps_are_options(gng_file, observation):
    env = SodaOptionsEnv(
        gym.make("soda_bench/TMaze-v0", max_episode_steps=2000), gng_file, observation=observation
    )
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    assert obs.sum() == pytest.approx(1.0)
    obs, reward, terminated, truncated, info = env.step(0)
    assert info["tau"] == len(info["primitive_actions"]) == len(info["poses"]) > 1
    assert reward <= -info["tau"]  # -1 per primitive step, -5 per collision
    with pytest.raises(ValueError, match="options are the integers 0..3"):
        env.step(4)


@pytest.mark.parametrize("agent", sorted(SB3_AGENTS))
def test_every_baseline_runs_a_few_hundred_steps(agent, gng_file):
    # n_envs robots share the budget: enough for each to finish an episode
    n_envs = hyperparams(agent, "soda_bench/TMaze-v0").get("n_envs", 1)
    episodes = train_sb3(
        agent,
        layout="tmaze",
        seed=0,
        budget_steps=400 + 150 * n_envs,
        max_episode_steps=150,
        gng_path=gng_file,
    ).episodes
    assert len(episodes) >= 1
    assert all(e["steps"] <= 150 + 600 for e in episodes)  # an option may overrun its episode
    assert {"return", "steps", "decisions", "collisions", "success"} <= set(episodes[0])


def test_sb3_runs_are_seeded(gng_file):
    a = train_sb3("ppo", layout="corridor", seed=3, budget_steps=600, max_episode_steps=100)
    b = train_sb3("ppo", layout="corridor", seed=3, budget_steps=600, max_episode_steps=100)
    assert a.steps_spent == b.steps_spent >= 600 and a.outcome is None
    a, b = a.episodes, b.episodes
    strip = lambda eps: [{k: v for k, v in e.items() if k != "wall_time"} for e in eps]
    assert strip(a) == strip(b)


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["dqn", "ppo", "a2c"])
def test_discrete_baselines_learn_the_short_corridor(agent):
    # Random actions reach this goal in ~32% of 400-step episodes, taking ~330 steps on average
    # (docs/baselines.md); the shortest route is 10 steps.
    episodes = train_sb3(
        agent, layout="short", seed=0, budget_steps=60_000, max_episode_steps=400
    ).episodes
    last = episodes[-20:]
    assert np.mean([e["success"] for e in last]) >= 0.9
    assert np.mean([e["steps"] for e in last]) <= 50


def test_a_running_sb3_run_reports_its_primitive_steps(monkeypatch):
    import soda_bench.experiments.lineup.sb3 as sb3_module

    monkeypatch.setattr(sb3_module, "REPORT_EVERY_S", 0.0)
    seen: list[int] = []
    kw = {"layout": "corridor", "seed": 0, "max_episode_steps": 100}
    train_sb3("dqn", budget_steps=300, report=seen.append, **kw)
    assert seen and seen == sorted(seen) and 0 < seen[-1] <= 300


def test_a_vector_env_records_the_episodes_of_every_env(monkeypatch):
    from soda_bench.experiments.lineup import registry  # binds a run's agent to its entry

    base = registry.hyperparams
    monkeypatch.setattr(
        registry, "hyperparams", lambda a, e, **kw: {**base(a, e, **kw), "n_envs": 3, "n_steps": 20}
    )
    episodes = train_sb3(
        "a2c", layout="short", seed=1, budget_steps=900, max_episode_steps=50
    ).episodes
    assert len(episodes) >= 3 * (900 // 3 // 50) - 3  # each env ends an episode every <= 50
    assert all(1 <= e["steps"] <= 50 for e in episodes)
    monkeypatch.setattr(
        registry, "hyperparams", lambda a, e, **kw: {**base(a, e, **kw), "n_envs": 0}
    )
    with pytest.raises(ValueError, match="n_envs=0"):
        train_sb3("a2c", layout="short", seed=1, budget_steps=100, max_episode_steps=50)


def test_sb3_schedules_run_on_the_share_of_the_primitive_budget_spent():
    from types import SimpleNamespace

    from soda_bench.experiments.lineup.sb3 import _callback_class

    rec = _callback_class()(10_000)
    rec.model = SimpleNamespace(num_timesteps=0, _total_timesteps=10_000)
    for _ in range(20):  # 20 options of 50 primitive steps: a tenth of the budget
        rec.model.num_timesteps += 1
        rec.locals = {"infos": [{"tau": 50}], "rewards": [-50.0], "dones": [False]}
        assert rec._on_step()
    # SB3's progress, num_timesteps / _total_timesteps, is now 1/10 as well (it was 20/10000).
    assert rec.model.num_timesteps / rec.model._total_timesteps == pytest.approx(0.1)


def _zoo_entries():
    """(algorithm, env id) of every entry of the shipped files that the zoo can build: all
    but the options SMDP's (it needs a GNG: no Gymnasium id)."""
    import yaml

    from soda_bench.experiments.lineup.zoo import baselines_dir

    out = []
    for f in sorted(baselines_dir().glob("*.yml")):
        for key in yaml.safe_load(f.read_text()):
            if not key.endswith("/options"):
                out.append((f.stem, key))
    return out


def test_every_shipped_entry_has_the_zoos_keys_and_every_file_an_entry_for_the_zoo():
    import yaml

    from soda_bench.experiments.lineup.zoo import baselines_dir

    for f in baselines_dir().glob("*.yml"):
        for key, entry in yaml.safe_load(f.read_text()).items():
            assert entry["n_timesteps"] >= 1 and entry["policy"] == "MlpPolicy", (f, key)
    assert {algo for algo, _ in _zoo_entries()} == {"a2c", "dqn", "ppo", "sac"}


def test_zoo_only_keys_and_schedules(tmp_path):
    from soda_bench.experiments.lineup.zoo import LinearSchedule, with_schedules, zoo_entry

    f = tmp_path / "ppo.yml"
    f.write_text(
        "soda_bench/TMaze-v0:\n  n_timesteps: !!float 1e6\n  learning_rate: lin_3e-4\n"
        "  clip_range: 0.2\n"
    )
    entry = zoo_entry(f, env_id="soda_bench/TMaze-v0", space="discrete", agent="ppo")
    assert entry == {"learning_rate": "lin_3e-4", "clip_range": 0.2}  # n_timesteps: the zoo's
    sched = with_schedules(entry)["learning_rate"]
    assert isinstance(sched, LinearSchedule)
    assert sched(1.0) == pytest.approx(3e-4) and sched(0.25) == pytest.approx(7.5e-5)
    for bad in ("lin_x", "cos_3e-4", "lin_-1", "3e-4"):
        f.write_text(f"soda_bench/TMaze-v0:\n  learning_rate: {bad!r}\n")
        with pytest.raises(ValueError, match=f"learning_rate='{bad}' is not allowed; use a"):
            zoo_entry(f, env_id="soda_bench/TMaze-v0", space="discrete", agent="ppo")
    f.write_text("soda_bench/TMaze-v0:\n  n_timesteps: 0\n")
    with pytest.raises(ValueError, match="n_timesteps=0; use a number of steps >= 1"):
        zoo_entry(f, env_id="soda_bench/TMaze-v0", space="discrete", agent="ppo")
    # The continuous env's entry under its own id, or under the older <id>/continuous key.
    for key in ("soda_bench/TMazeContinuous-v0", "soda_bench/TMaze-v0/continuous"):
        f.write_text(f"{key}:\n  gamma: 0.9\n")
        entry = zoo_entry(f, env_id="soda_bench/TMaze-v0", space="continuous", agent="sac-cont")
        assert entry == {"gamma": 0.9}


def test_a_linear_schedule_decays_over_the_primitive_budget(monkeypatch):
    import functools

    import stable_baselines3 as sb3

    seen = []
    real = sb3.PPO.__init__

    @functools.wraps(real)  # the same signature: the runner checks the names it takes
    def spy(self, *a, **kw):
        seen.append(kw["learning_rate"])
        real(self, *a, **kw)

    monkeypatch.setattr(sb3.PPO, "__init__", spy)
    train_sb3(
        "stable_baselines3:PPO",
        layout="corridor",
        seed=0,
        budget_steps=300,
        max_episode_steps=100,
        hyperparameters={"n_steps": 64, "batch_size": 32, "learning_rate": "lin_1e-3"},
    )
    (lr,) = seen
    assert lr(1.0) == pytest.approx(1e-3) and lr(0.0) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize(("algo", "env_id"), _zoo_entries())
def test_the_zoos_own_train_uses_every_shipped_entry(algo, env_id, tmp_path):
    """rl-zoo3's `train` on each entry, as a new user would run it: the ShortCorridor entries
    for their whole n_timesteps, and learn it; the others for a few thousand steps."""
    import csv
    import os
    import subprocess
    import sys

    import yaml

    from soda_bench.experiments.lineup.zoo import baselines_dir

    pytest.importorskip("rl_zoo3")
    conf = baselines_dir() / f"{algo}.yml"
    learn = env_id == "soda_bench/ShortCorridor-v0"
    n = yaml.safe_load(conf.read_text())[env_id]["n_timesteps"] if learn else 3000
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id]
    cmd += ["--gym-packages", "soda_bench", "--conf-file", str(conf), "-n", str(n)]
    cmd += ["-f", str(tmp_path), "--seed", "0", "--eval-freq", "-1", "--n-eval-envs", "1"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
    assert done.returncode == 0, done.stderr[-3000:]
    (monitor,) = tmp_path.glob(f"{algo}/*/0.monitor.csv")
    with open(monitor) as f:
        next(f)  # the monitor's JSON header
        episodes = list(csv.DictReader(f))
    if learn:
        last = [int(e["l"]) for e in episodes[-20:]]
        assert len(last) == 20 and np.mean(last) <= 50, last  # the shortest route is 10 steps


def test_each_release_of_the_baselines_gives_the_entries_it_shipped():
    from soda_bench.errors import ConfigError
    from soda_bench.experiments.lineup.zoo import (
        BASELINES_RELEASE,
        RELEASES,
        baseline_file,
        baselines_dir,
        hyperparams,
    )

    env = "soda_bench/TMaze-v0"
    assert set(RELEASES) == set(range(1, BASELINES_RELEASE + 1))
    # Release 1: the hand-tuned PPO entry, frozen when release 2 shipped the study's best.
    assert baseline_file("ppo", 1) == baselines_dir() / "releases" / "1" / "ppo.yml"
    first, newest = hyperparams("ppo", env, release=1), hyperparams("ppo", env)
    assert (first["n_epochs"], first["batch_size"], first["ent_coef"]) == (4, 1024, 0.01)
    assert (newest["n_epochs"], newest["batch_size"], newest["learning_rate"]) == (
        10, 128, "lin_8.78481e-05",
    )  # fmt: skip
    # published/optuna-ppo's best trial is what the newest release ships, key for key
    best = Path(__file__).parent.parent / "published" / "optuna-ppo" / "best.yml"
    if best.is_file():
        import yaml

        entry = yaml.safe_load(best.read_text())[env]
        assert {k: v for k, v in entry.items() if k != "n_timesteps"} == newest
    # A file no release changed is read from baselines/ whatever the release.
    for agent in ("a2c", "dqn", "dqn-options", "ppo-options"):
        assert hyperparams(agent, env, release=1) == hyperparams(agent, env)
    for bad in (0, BASELINES_RELEASE + 1, "2", True, 1.0):
        with pytest.raises(ConfigError, match=r"baselines_release=.* is not allowed; use one of"):
            hyperparams("ppo", env, release=bad)


def test_a_config_reads_its_release_and_one_stored_before_releases_reads_the_first():
    import dataclasses

    from soda_bench.errors import ConfigError
    from soda_bench.experiments.design.config import (
        ExperimentConfig,
        config_from_json,
        parse_assignments,
        resolve,
    )
    from soda_bench.experiments.lineup.zoo import BASELINES_RELEASE

    cfg = ExperimentConfig(conditions=("A1", "ppo"), budget_steps=1000, n_gngs=1, runs_per_gng=1)
    assert cfg.baselines_release == BASELINES_RELEASE
    assert config_from_json(cfg.to_json()).baselines_release == BASELINES_RELEASE
    old = json.loads(cfg.to_json())
    del old["baselines_release"]  # a store made before the baselines had releases
    first = config_from_json(json.dumps(old))
    assert first.baselines_release == 1
    # Hashed through the entries it gives: PPO's moved, A1's did not.
    assert first.config_hash() != cfg.config_hash()
    assert first.run_key("ppo") != cfg.run_key("ppo") and first.run_key("A1") == cfg.run_key("A1")
    soda = dataclasses.replace(cfg, conditions=("A1",))
    assert dataclasses.replace(soda, baselines_release=1).config_hash() == soda.config_hash()
    set_one = resolve(preset_name="quick", overrides=parse_assignments(["baselines_release=1"]))
    assert set_one.baselines_release == 1
    with pytest.raises(ConfigError, match="baselines_release=9 is not allowed"):
        dataclasses.replace(cfg, baselines_release=9)
