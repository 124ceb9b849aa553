"""SODA with stable-baselines3's face (soda_bench.SODA): learn, predict, save, load and SB3's
evaluate_policy, on an env soda_bench was not written for."""

from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest

from soda_bench import SODA
from soda_bench.errors import ConfigError, StoreError

pytest.importorskip("stable_baselines3")


class Line(gym.Env):
    """Not a maze: a point on a line 0..length seen as (position, 1) in metres; forward and
    backward move it, the turns change nothing; -1 a step, 0 and the end at ``length``."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, length: int = 12):
        self.length = length
        self.observation_space = gym.spaces.Box(0.0, float(length), (2,), np.float32)
        self.action_space = gym.spaces.Discrete(4)
        self.p = 0

    def _obs(self):
        return np.array([self.p, 1.0], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = 0
        return self._obs(), {}

    def step(self, action):
        self.p = int(np.clip(self.p + {0: 1, 1: -1}.get(int(action), 0), 0, self.length))
        done = self.p == self.length
        return self._obs(), 0.0 if done else -1.0, done, False, {}


def line(length=12, limit=60):
    return gym.wrappers.TimeLimit(Line(length), max_episode_steps=limit)


@pytest.mark.parametrize("condition", ["A0", "A1", "A2", "A1A0"])
def test_soda_learns_an_env_it_was_not_written_for_and_sb3_scores_it(condition):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = line()
    model = SODA(env, condition=condition, gng_steps=3000, seed=0)
    assert model.learn(total_timesteps=6000) is model
    assert model.num_timesteps >= 6000
    mean, _ = evaluate_policy(model, Monitor(line()), n_eval_episodes=4, deterministic=True)
    assert mean >= -40  # it reaches the end well within the 60-step limit (12 at best)


def test_save_and_load_give_the_same_actions(tmp_path):
    env = line()
    model = SODA(env, condition="A1", gng_steps=3000, seed=1).learn(3000)
    path = model.save(tmp_path / "soda.npz")
    again = SODA.load(path, env=line())
    assert again.num_timesteps == model.num_timesteps and again.condition == "A1"
    np.testing.assert_array_equal(again.features.W, model.features.W)
    np.testing.assert_array_equal(again.agent.Q, model.agent.Q)
    obs, _ = env.reset(seed=0)
    state_a = state_b = None
    for t in range(30):
        a, state_a = model.predict(
            obs, state=state_a, episode_start=np.array([t == 0]), deterministic=True
        )
        b, state_b = again.predict(
            obs, state=state_b, episode_start=np.array([t == 0]), deterministic=True
        )
        assert int(a) == int(b)
        obs, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            break
    again.learn(500, reset_num_timesteps=False)  # and goes on learning
    assert again.num_timesteps >= model.num_timesteps + 500


def test_predict_plays_one_option_a_step_per_env_of_a_vector_env():
    from stable_baselines3.common.vec_env import DummyVecEnv

    model = SODA(line(), condition="A1", gng_steps=3000, seed=2).learn(3000)
    venv = DummyVecEnv([line, line])
    obs = venv.reset()
    state, starts = None, np.ones(2, bool)
    for _ in range(20):
        actions, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        assert actions.shape == (2,) and len(state) == 2
        obs, _, dones, _ = venv.step(actions)
        starts = dones


def test_an_sb3_callback_sees_every_episode_and_can_stop_learning():
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAfter(BaseCallback):
        def _on_step(self):
            return self.n_calls < 5

    cb = StopAfter()
    model = SODA(line(), condition="A0", gng_steps=2000, seed=0).learn(10**7, callback=cb)
    assert cb.n_calls == 5 and model.agent.episodes_done == 5 and cb.model is model
    seen = []
    SODA(line(), gng_steps=2000).learn(200, callback=lambda loc, glo: seen.append(loc["episode"]))
    assert seen and sum(e.steps for e in seen) >= 200


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: SODA(line(), condition="A3"), "condition='A3' is not allowed"),
        (lambda: SODA("tmaze"), "env='tmaze' is not allowed; use a Gymnasium env"),
        (
            lambda: SODA(gym.make("soda_bench/TMaze-v0", action_type="continuous")),
            "SODA's actions are Discrete(4)",
        ),
        (lambda: SODA(gym.make("CartPole-v1")), "action space Discrete(2)"),
        (lambda: SODA(line(), gng_steps=0), "gng_steps=0"),
        (lambda: SODA(line(), gng_config="huge"), "unknown GNG configuration 'huge'"),
        (lambda: SODA(line()).learn(0), "total_timesteps=0"),
        (lambda: SODA(line()).learn(10, callback=3), "callback=3 is not allowed"),
        (lambda: SODA.load("/nowhere/soda.npz", env=line()), "does not exist"),
    ],
)
def test_bad_arguments_are_one_line_naming_them(make, needle):
    with pytest.raises(
        (ConfigError, StoreError), match=needle.replace("(", r"\(").replace(")", r"\)")
    ):
        make()


def test_a_vector_env_is_refused_for_learning():
    from stable_baselines3.common.vec_env import DummyVecEnv

    with pytest.raises(ConfigError, match="is a vector env"):
        SODA(DummyVecEnv([line]))


def test_a_file_that_is_no_model_is_refused(tmp_path):
    bad = tmp_path / "x.npz"
    np.savez(bad, meta=np.array("{}"))
    with pytest.raises(StoreError, match="is not a saved SODA model"):
        SODA.load(bad, env=line())


@pytest.fixture(scope="module")
def small_model():
    return SODA(line(), condition="A1", gng_steps=2000, seed=3).learn(500)


@pytest.mark.parametrize(
    ("observation", "needle"),
    [
        (np.zeros(3), "shape (3,) is not allowed; this SODA's GNG reads 2 ranges"),
        (np.zeros((2, 4)), "shape (2, 4) is not allowed"),
        (np.zeros((1, 1, 2)), "shape (1, 1, 2) is not allowed"),
        (np.array([0.5, np.nan]), "holds nan at index 1"),
        (np.array([[0.5, 1.0], [np.inf, 1.0]]), "holds inf at index (1, 0)"),
        (np.array(["a", "b"]), "dtype <U1 is not allowed"),
        (np.zeros(0), "shape (0,) is not allowed"),
    ],
)
def test_predict_refuses_observations_its_gng_cannot_read(small_model, observation, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        small_model.predict(observation)


def test_settings_may_be_dicts_of_their_fields_and_an_unknown_field_is_named():
    from soda_bench.agents.learned_hc import LearnedHCConfig

    model = SODA(line(), condition="A2", learned_hc={"policy": "replay", "memory": 4})
    assert model.settings["learned_hc"] == LearnedHCConfig(policy="replay", memory=4)
    with pytest.raises(ConfigError, match="learned_hc has no setting 'memroy'"):
        SODA(line(), condition="A2", learned_hc={"memroy": 4})
    with pytest.raises(ConfigError, match="sarsa=3 is not allowed; use a SarsaConfig"):
        SODA(line(), sarsa=3)


@pytest.mark.parametrize("field", ["local_units", "local_scans", "memory", "local_passes"])
def test_learner_sizes_past_what_fits_in_memory_are_refused_naming_the_bound(field):
    from soda_bench.agents.learned_hc import LearnedHCConfig

    with pytest.raises(ConfigError, match=f"{field}=1000000000 is not allowed.*a bound on what"):
        LearnedHCConfig(**{field: 10**9})


def test_a_saved_model_with_an_unknown_setting_is_refused_naming_the_file(small_model, tmp_path):
    import json

    path = small_model.save(tmp_path / "m.npz")
    with np.load(path) as data:
        parts = {k: data[k] for k in data.files}
    meta = json.loads(str(parts["meta"]))
    meta["settings"]["sarsa"] = {"alpha": 0.2, "warp": 9}
    parts["meta"] = np.array(json.dumps(meta))
    np.savez(path, **parts)
    with pytest.raises(StoreError, match="m.npz: holds settings .*sarsa has no setting 'warp'"):
        SODA.load(path, env=line())
