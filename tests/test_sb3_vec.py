"""SB3 on the native vector env: step for step what DummyVecEnv of gymnasium.make envs gives
(observations, rewards, dones, infos, terminal observations, reset infos, seeding), and so the
same SB3 runs."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import stable_baselines3 as sb3
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecMonitor

from soda_bench.envs.config import BACKWARD, FORWARD, LEFT
from soda_bench.envs.registration import ENV_IDS
from soda_bench.errors import ConfigError
from soda_bench.experiments.lineup.sb3_vec import MazeSB3VecEnv, make_sb3_vec_env, supports_native

N = 4


def make_pair(layout="short", n=N, max_episode_steps=30, seed=5, **kwargs):
    def one():
        return gym.make(
            ENV_IDS[layout], layout=layout, max_episode_steps=max_episode_steps, **kwargs
        )

    dummy = DummyVecEnv([one] * n)
    native = make_sb3_vec_env(
        layout=layout, max_episode_steps=max_episode_steps, n_envs=n, **kwargs
    )
    for env in (dummy, native):
        env.seed(seed)
    return native, dummy


def assert_same_info(a, b):
    assert list(a) == list(b)
    for key in b:
        x, y = a[key], b[key]
        assert type(x) is type(y), (key, x, y)
        if isinstance(y, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), (key, x, y)
        elif key == "distance_to_goal":  # libm's hypot against CPython's: an ulp apart at most
            assert x == pytest.approx(y, rel=1e-15, abs=0)
        else:
            assert x == y, (key, x, y)


def assert_same_step(a, b):
    for x, y in zip(a[:3], b[:3], strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), (x, y)
    assert len(a[3]) == len(b[3])
    for x, y in zip(a[3], b[3], strict=True):
        assert_same_info(x, y)


def forward_biased(seed, steps, n=N):
    """Mostly forward (the short corridor's goal is 10 steps ahead), but sub-env 0 first backs
    into the wall behind the start (0.3 m, 12 steps back in the short corridor, 0.8 m in the
    T-maze) for collisions."""
    actions = np.random.default_rng(seed).choice(4, size=(steps, n), p=[0.6, 0.05, 0.2, 0.15])
    actions[:40, 0] = BACKWARD
    return actions


@pytest.mark.parametrize(
    ("layout", "noise"),
    [("short", 0.0), ("short", 0.3), ("tmaze", 0.0)],
    ids=["short", "short-start-noise", "tmaze"],
)
def test_same_steps_as_dummy_vec_env_across_episode_ends(layout, noise):
    native, dummy = make_pair(
        layout, max_episode_steps=30 if layout == "short" else 60, start_position_noise=noise
    )
    assert isinstance(native, MazeSB3VecEnv) and native.num_envs == N
    assert native.observation_space == dummy.observation_space
    assert native.action_space == dummy.action_space
    obs_native, obs_dummy = native.reset(), dummy.reset()
    assert obs_native.dtype == obs_dummy.dtype and np.array_equal(obs_native, obs_dummy)
    for x, y in zip(native.reset_infos, dummy.reset_infos, strict=True):
        assert_same_info(x, y)
    counts = dict.fromkeys(("success", "truncated", "collided"), 0)
    starts = []
    for actions in forward_biased(0, 300):
        out_native, out_dummy = native.step(actions), dummy.step(actions)
        assert_same_step(out_native, out_dummy)
        for x, y in zip(native.reset_infos, dummy.reset_infos, strict=True):
            assert_same_info(x, y)
        _, _, dones, infos = out_native
        for i in np.flatnonzero(dones):
            # SB3's same-step reset: the last obs in the info, the next episode's first returned
            assert native.reset_infos[i]["time"] == 0.0
            if not noise:
                assert np.array_equal(out_native[0][i], obs_native[i])
            counts["success"] += infos[i]["is_success"]
            counts["truncated"] += infos[i]["TimeLimit.truncated"]
            starts.append(native.reset_infos[i]["pose"])
        counts["collided"] += sum(info["collided"] for info in infos)
        assert all(("terminal_observation" in info) == d for info, d in zip(infos, dones))
    assert counts["truncated"] > 0 and counts["collided"] > 0
    if layout == "short":
        assert counts["success"] > 0
    if noise:  # each autoreset drew a fresh start from its sub-env's generator
        assert len(np.unique(np.array(starts), axis=0)) == len(starts) > N
    native.close()
    dummy.close()


def test_a_goal_on_the_last_step_is_a_success_not_a_time_limit_and_resets_at_once():
    native, dummy = make_pair("short", n=2, max_episode_steps=10)  # 10 forward: the goal
    first = native.reset()
    assert np.array_equal(first, dummy.reset())
    forward = np.full(2, FORWARD)
    for _ in range(10):
        out = native.step(forward)
        assert_same_step(out, dummy.step(forward))
    obs, rewards, dones, infos = out
    assert dones.tolist() == [True, True] and rewards.tolist() == [0.0, 0.0]
    assert [i["is_success"] for i in infos] == [True, True]
    assert [i["TimeLimit.truncated"] for i in infos] == [False, False]  # terminated first
    assert np.array_equal(obs, first)  # the next episode's first observation, in this step
    assert [r["time"] for r in native.reset_infos] == [0.0, 0.0]
    out = native.step(np.array([LEFT, FORWARD]))  # the new episodes step at once
    assert_same_step(out, dummy.step(np.array([LEFT, FORWARD])))
    assert out[1].tolist() == [-1.0, -1.0] and not out[2].any()


def test_a_time_limit_sets_timelimit_truncated():
    native, dummy = make_pair("tmaze", n=3, max_episode_steps=5)
    native.reset(), dummy.reset()
    for _ in range(5):
        out = native.step(np.array([LEFT, FORWARD, 1]))
        assert_same_step(out, dummy.step(np.array([LEFT, FORWARD, 1])))
    assert out[2].all() and all(i["TimeLimit.truncated"] for i in out[3])
    assert all(not i["is_success"] for i in out[3])


def test_seeding_as_dummy_vec_env_sub_env_i_gets_seed_plus_i():
    kwargs = {"start_position_noise": 0.3, "start_heading_noise": 1.0}
    env = make_sb3_vec_env(layout="tmaze", max_episode_steps=50, n_envs=3, seed=11, **kwargs)
    obs = env.reset()
    for i in range(3):
        single = gym.make(ENV_IDS["tmaze"], max_episode_steps=50, **kwargs)
        want, info = single.reset(seed=11 + i)
        assert np.array_equal(obs[i], want)
        assert np.array_equal(env.reset_infos[i]["pose"], info["pose"])
    again = env.reset()  # no seed since the last reset: the generators go on
    assert not np.array_equal(again, obs)
    assert env.seed(11) == [11, 12, 13]
    assert np.array_equal(env.reset(), obs)
    rngs = env.get_attr("np_random")
    assert len(rngs) == 3 and len({id(r) for r in rngs}) == 3


def test_vec_env_interface():
    env = make_sb3_vec_env(layout="short", max_episode_steps=20, n_envs=3)
    assert env.render_mode is None and env.get_attr("render_mode") == [None] * 3
    assert env.get_attr("max_episode_steps", indices=[0, 2]) == [20, 20]
    assert env.has_attr("layout") and not env.has_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        env.get_attr("no_such_attribute")
    assert env.env_is_wrapped(Monitor) == [False] * 3
    assert env.env_method("render", indices=1) == [None]
    with pytest.raises(ConfigError, match="every sub-env"):
        env.env_method("reset")
    env.set_attr("spare", 1)
    assert env.get_attr("spare") == [1, 1, 1]
    with pytest.raises(ConfigError, match="share their attributes"):
        env.set_attr("spare", 2, indices=[0])
    env.reset()
    with pytest.warns(UserWarning):
        assert env.render() is None
    assert env.get_images() == [None] * 3
    env.set_options({"anything": 1})
    with pytest.raises(ConfigError, match="reset options"):
        env.reset()
    env.close()
    with pytest.raises(gym.error.ClosedEnvironmentError):
        env.step(np.zeros(3, dtype=np.int64))
    assert supports_native("discrete")
    assert not supports_native("continuous") and not supports_native("options")
    with pytest.raises(ConfigError, match="discrete A0 only"):
        make_sb3_vec_env(layout="tmaze", max_episode_steps=10, n_envs=2, action_type="continuous")
    with pytest.raises(ConfigError, match="MazeVectorEnv"):
        MazeSB3VecEnv(DummyVecEnv([lambda: gym.make(ENV_IDS["tmaze"])]))


def test_actions_of_other_integer_types_and_shapes_are_taken():
    native, dummy = make_pair("short", n=2)
    native.reset(), dummy.reset()
    for actions in (np.array([0, 2], dtype=np.int32), np.array([[0], [3]]), [1, 0]):
        assert_same_step(native.step(actions), dummy.step(np.asarray(actions).reshape(2)))
    with pytest.raises(ConfigError, match="not allowed"):
        native.step(np.array([0, 4]))


@pytest.mark.parametrize("algo", ["PPO", "DQN"])
def test_sb3_learns_on_it_without_nans(algo):
    torch.set_num_threads(1)
    env = VecMonitor(VecCheckNan(make_sb3_vec_env(layout="short", max_episode_steps=40, n_envs=4)))
    kwargs = (
        {"n_steps": 32, "batch_size": 64, "n_epochs": 2}
        if algo == "PPO"
        else {"learning_starts": 64, "buffer_size": 1000, "train_freq": 4}
    )
    model = getattr(sb3, algo)("MlpPolicy", env, seed=0, device="cpu", verbose=0, **kwargs)
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512 and len(model.ep_info_buffer) > 0
    mean, _ = evaluate_policy(model, env, n_eval_episodes=4)
    assert -5 * 40 <= mean <= 0
    env.close()


class Episodes(BaseCallback):
    """The episodes of a run, as the runner's recorder counts them, and every step's rewards."""

    def __init__(self):
        super().__init__()
        self.episodes, self.rewards, self._cur = [], [], None

    def _on_step(self):
        infos, rewards, dones = self.locals["infos"], self.locals["rewards"], self.locals["dones"]
        if self._cur is None:
            self._cur = [[0.0, 0, 0] for _ in infos]
        self.rewards.append(rewards.copy())
        for i, info in enumerate(infos):
            c = self._cur[i]
            c[0] += float(rewards[i])
            c[1] += 1
            c[2] += int(info["collided"])
            if dones[i]:
                self.episodes.append((i, *c, bool(info["is_success"])))
                self._cur[i] = [0.0, 0, 0]
        return True


@pytest.mark.parametrize("algo", ["PPO", "DQN"])
def test_an_sb3_run_records_the_same_episodes_as_on_dummy_vec_env(algo):
    torch.set_num_threads(1)
    kwargs = (
        {"n_steps": 128, "batch_size": 64, "n_epochs": 2}
        if algo == "PPO"
        else {"learning_starts": 500, "buffer_size": 5000, "train_freq": 4}
    )
    runs = []
    for env in make_pair("short", n=N, max_episode_steps=60, seed=0):
        model = getattr(sb3, algo)(
            "MlpPolicy", env, seed=3, device="cpu", verbose=0, gamma=0.99, **kwargs
        )
        recorder = Episodes()
        model.learn(total_timesteps=3072, callback=recorder)
        params = [p.detach().clone() for p in model.policy.parameters()]
        runs.append((recorder, params))
        env.close()
    (native, p_native), (dummy, p_dummy) = runs
    assert len(native.episodes) > 20 and any(e[-1] for e in native.episodes)
    assert native.episodes == dummy.episodes
    assert all(np.array_equal(a, b) for a, b in zip(native.rewards, dummy.rewards, strict=True))
    assert all(torch.equal(a, b) for a, b in zip(p_native, p_dummy, strict=True))


GEARED = {"dynamics": "physics", "physics_drive": "geared", "physics_substeps": 10}


def test_the_geared_physics_robot_steps_as_on_dummy_vec_env():
    native, dummy = make_pair("short", n=3, max_episode_steps=30, **GEARED)
    from soda_bench.envs.physics_vector_env import PhysicsVectorEnv

    assert isinstance(native.venv, PhysicsVectorEnv)
    assert np.array_equal(native.reset(), dummy.reset())
    ends = 0
    for actions in forward_biased(1, 120, n=3):
        out = native.step(actions)
        assert_same_step(out, dummy.step(actions))
        for x, y in zip(native.reset_infos, dummy.reset_infos, strict=True):
            assert_same_info(x, y)
        ends += int(out[2].sum())
    assert ends > 3
    native.close()
    dummy.close()


def test_which_tasks_have_a_native_vector_env():
    from soda_bench.experiments.lineup.sb3_vec import native_task

    assert native_task({}) and native_task({"challenge": "medium"})
    assert native_task(GEARED) and native_task({**GEARED, "physics_settle": 1})
    assert not native_task({"dynamics": "physics", "physics_substeps": 20})  # the direct drive
    assert not native_task({**GEARED, "challenge": "easy"})
