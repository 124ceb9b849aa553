import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from soda_bench.envs.gym_env import MazeEnv
from soda_bench.envs.registration import ENV_IDS

ALL_IDS = sorted(ENV_IDS.values())
INFO_KEYS = {
    "pose",
    "collided",
    "distance_to_goal",
    "is_success",
    "time",
    "reward_time",
    "reward_collision",
    "reward_goal",
}


@pytest.mark.parametrize("env_id", ALL_IDS)
@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_check_env_passes_for_every_registered_id(env_id, action_type):
    env = gym.make(env_id, action_type=action_type, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_ids_are_versioned_and_truncate_at_10000(env_id):
    assert env_id.startswith("soda_bench/") and env_id.endswith("-v0")
    assert gym.spec(env_id).max_episode_steps == 10_000


def test_tmaze_spaces_and_info():
    env = gym.make("soda_bench/TMaze-v0")
    assert env.observation_space == gym.spaces.Box(0.0, 8.0, (180,), np.float32)
    assert env.action_space == gym.spaces.Discrete(4)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (180,)
    assert set(info) >= INFO_KEYS
    obs, reward, terminated, truncated, info = env.step(0)
    assert set(info) >= INFO_KEYS
    assert info["pose"] == pytest.approx([1.025, 5.0, 0.0])
    assert reward == info["reward_time"] + info["reward_collision"] + info["reward_goal"]
    cont = gym.make("soda_bench/TMaze-v0", action_type="continuous")
    assert cont.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def test_reward_terms_sum_to_the_reward_on_collisions_and_goal():
    env = gym.make("soda_bench/Corridor-v0")
    env.reset(seed=0)
    for _ in range(140):
        _, reward, terminated, _, info = env.step(0)
        assert reward == info["reward_time"] + info["reward_collision"] + info["reward_goal"]
        if terminated:
            break
    assert terminated and info["reward_goal"] == 0.0 and reward == 0.0
    env.reset()
    env.step(2)
    for _ in range(20):
        env.step(2)  # face west, toward the near wall
    hits = [env.step(0)[4] for _ in range(30)]
    assert any(i["collided"] and i["reward_collision"] == -4.0 for i in hits)


def test_observation_is_a_copy():
    env = gym.make("soda_bench/TMaze-v0")
    obs, _ = env.reset(seed=0)
    first = obs.copy()
    env.step(0)
    assert np.array_equal(obs, first)


def test_user_layout_string_makes_a_working_env():
    text = "name: box\ngrid:\n######\n#S...#\n#...G#\n######\n"
    env = gym.make("soda_bench/TMaze-v0", layout=text)
    env.reset(seed=0)
    assert env.unwrapped.layout.name == "box"
    assert env.step(0)[4]["pose"] == pytest.approx([1.525, 2.5, 0.0])


def test_bad_kwargs_are_rejected_with_the_choices():
    with pytest.raises(ValueError, match="render_mode='human'"):
        MazeEnv(render_mode="human")
    with pytest.raises(ValueError, match="dynamics='fast'"):
        gym.make("soda_bench/TMaze-v0", dynamics="fast")
    with pytest.raises(TypeError):
        MazeEnv(no_such_option=1)


def test_step_with_a_bad_action_names_it():
    env = gym.make("soda_bench/TMaze-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action 7 is not allowed.*0 forward"):
        env.unwrapped.step(7)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("soda_bench/TMaze-v0", num_envs=2, vectorization_mode=mode)
    obs, info = envs.reset(seed=[0, 1])
    assert obs.shape == (2, 180) and obs.dtype == np.float32
    obs, reward, terminated, truncated, info = envs.step(np.array([0, 2]))
    assert reward.tolist() == [-1.0, -1.0]
    assert info["pose"].shape == (2, 3)
    envs.close()


def test_env_pickles_before_and_after_rendering_and_continues_identically():
    env = gym.make("soda_bench/TMaze-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for a in (0, 0, 2):
        env.step(a)
    env.render()
    clone = pickle.loads(pickle.dumps(env))
    for a in (0, 3, 1, 0):
        o1, *_ = env.step(a)
        o2, *_ = clone.step(a)
        assert np.array_equal(o1, o2)
    assert clone.render().shape == (480, 640, 3)
    env.close()
    clone.close()
