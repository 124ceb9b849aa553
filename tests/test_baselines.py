"""stable-baselines3 baselines and the SODA options wrapper."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from soda_bench.agents import gng_config, train_gng
from soda_bench.envs.scan_env import ScanEnv
from soda_bench.experiments.sb3 import train_sb3
from soda_bench.experiments.zoo import SB3_AGENTS, hyperparams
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
    )
    assert len(episodes) >= 1
    assert all(e["steps"] <= 150 + 600 for e in episodes)  # an option may overrun its episode
    assert {"return", "steps", "decisions", "collisions", "success"} <= set(episodes[0])


def test_sb3_runs_are_seeded(gng_file):
    a = train_sb3("ppo", layout="corridor", seed=3, budget_steps=600, max_episode_steps=100)
    b = train_sb3("ppo", layout="corridor", seed=3, budget_steps=600, max_episode_steps=100)
    strip = lambda eps: [{k: v for k, v in e.items() if k != "wall_time"} for e in eps]
    assert strip(a) == strip(b)


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["dqn", "ppo", "a2c"])
def test_discrete_baselines_learn_the_short_corridor(agent):
    # Random actions reach this goal in ~32% of 400-step episodes, taking ~330 steps on average
    # (docs/baselines.md); the shortest route is 10 steps.
    episodes = train_sb3(agent, layout="short", seed=0, budget_steps=60_000, max_episode_steps=400)
    last = episodes[-20:]
    assert np.mean([e["success"] for e in last]) >= 0.9
    assert np.mean([e["steps"] for e in last]) <= 50


def test_a_running_sb3_run_reports_its_primitive_steps(monkeypatch):
    import soda_bench.experiments.sb3 as sb3_module

    monkeypatch.setattr(sb3_module, "REPORT_EVERY_S", 0.0)
    seen: list[int] = []
    kw = {"layout": "corridor", "seed": 0, "max_episode_steps": 100}
    train_sb3("dqn", budget_steps=300, report=seen.append, **kw)
    assert seen and seen == sorted(seen) and 0 < seen[-1] <= 300


def test_a_vector_env_records_the_episodes_of_every_env(monkeypatch):
    import soda_bench.experiments.sb3 as sb3_module

    base = sb3_module.hyperparams
    monkeypatch.setattr(
        sb3_module, "hyperparams", lambda a, e: {**base(a, e), "n_envs": 3, "n_steps": 20}
    )
    episodes = train_sb3("a2c", layout="short", seed=1, budget_steps=900, max_episode_steps=50)
    assert len(episodes) >= 3 * (900 // 3 // 50) - 3  # each env ends an episode every <= 50
    assert all(1 <= e["steps"] <= 50 for e in episodes)
    monkeypatch.setattr(sb3_module, "hyperparams", lambda a, e: {**base(a, e), "n_envs": 0})
    with pytest.raises(ValueError, match="n_envs=0"):
        train_sb3("a2c", layout="short", seed=1, budget_steps=100, max_episode_steps=50)


def test_sb3_schedules_run_on_the_share_of_the_primitive_budget_spent():
    from types import SimpleNamespace

    from soda_bench.experiments.sb3 import _callback_class

    rec = _callback_class()(10_000)
    rec.model = SimpleNamespace(num_timesteps=0, _total_timesteps=10_000)
    for _ in range(20):  # 20 options of 50 primitive steps: a tenth of the budget
        rec.model.num_timesteps += 1
        rec.locals = {"infos": [{"tau": 50}], "rewards": [-50.0], "dones": [False]}
        assert rec._on_step()
    # SB3's progress, num_timesteps / _total_timesteps, is now 1/10 as well (it was 20/10000).
    assert rec.model.num_timesteps / rec.model._total_timesteps == pytest.approx(0.1)
