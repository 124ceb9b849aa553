"""The native vector env (one compiled call steps N robots) against Gymnasium's SyncVectorEnv of
the same id: the same observations, rewards, ends, infos and autoreset, seeded the same way."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from soda_bench.envs.config import LEFT
from soda_bench.envs.registration import ENV_IDS
from soda_bench.envs.vector_env import INFO_KEYS, MazeVectorEnv

ALL_IDS = sorted(ENV_IDS.values())
NUM_ENVS = 3


def make_pair(env_id, num_envs=NUM_ENVS, **kwargs):
    native = gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )
    sync = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync", **kwargs)
    assert isinstance(native, MazeVectorEnv)
    return native, sync


def assert_same_infos(a, b):
    assert a.keys() == b.keys()
    for key in b:
        assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape, key
        if key == "distance_to_goal":  # libm's hypot against CPython's: an ulp apart at most
            np.testing.assert_allclose(a[key], b[key], rtol=1e-15, atol=0)
        else:
            assert np.array_equal(a[key], b[key]), (key, a[key], b[key])


def assert_same_step(a, b):
    for x, y in zip(a[:4], b[:4], strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y), (x, y)
    assert_same_infos(a[4], b[4])


def forward_biased_actions(seed, steps, num_envs=NUM_ENVS):
    # Mostly forward so that the short corridor's goal is reached within an episode.
    return np.random.default_rng(seed).choice(4, size=(steps, num_envs), p=[0.55, 0.05, 0.2, 0.2])


@pytest.mark.parametrize(
    "noise",
    [(0.0, 0.0), (0.25, 0.5), (50.0, 3.0)],
    ids=["no-noise", "start-noise", "noise-beyond-the-maze"],
)
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_native_vector_env_matches_sync_vector_env(env_id, noise):
    position, heading = noise
    native, sync = make_pair(
        env_id, max_episode_steps=40, start_position_noise=position, start_heading_noise=heading
    )
    out_native, out_sync = native.reset(seed=7), sync.reset(seed=7)
    assert np.array_equal(out_native[0], out_sync[0])
    assert_same_infos(out_native[1], out_sync[1])
    starts = [out_native[1]["pose"]]
    terminated = truncated = 0
    for actions in forward_biased_actions(0, 300):
        out_native, out_sync = native.step(actions), sync.step(actions)
        assert_same_step(out_native, out_sync)
        terminated += out_native[2].sum()
        truncated += out_native[3].sum()
        info = out_native[4]
        starts += [info["pose"][info["time"] == 0.0]]
    assert truncated > 0
    if env_id == ENV_IDS["short"]:
        assert terminated > 0
    starts = np.concatenate(starts)
    if position > 0:  # the noise was drawn (and autoresets drew fresh starts)
        assert len(np.unique(starts, axis=0)) == len(starts) > NUM_ENVS
    else:
        assert (starts == starts[0]).all()
    native.close()
    sync.close()


def test_seeds_none_lists_and_reset_mask_as_sync():
    native, sync = make_pair(
        "soda_bench/TMaze-v0", max_episode_steps=25, start_position_noise=0.9
    )  # 0.9 m puts most draws into a wall: the start is redrawn until free, in both
    for seed in ([5, 6, 11], [None, 8, None], None):  # None: keep the sub-env's generator
        assert np.array_equal(native.reset(seed=seed)[0], sync.reset(seed=seed)[0])
        for actions in forward_biased_actions(1, 60):
            assert_same_step(native.step(actions), sync.step(actions))
    mask = np.array([False, True, False])
    obs_native, info_native = native.reset(seed=3, options={"reset_mask": mask})
    obs_sync, info_sync = sync.reset(seed=3, options={"reset_mask": mask.copy()})
    assert np.array_equal(obs_native, obs_sync)
    assert_same_infos(info_native, info_sync)
    assert info_native["_pose"].tolist() == [False, True, False]
    for actions in forward_biased_actions(2, 60):
        assert_same_step(native.step(actions), sync.step(actions))


def test_goal_ends_the_episode_and_the_next_step_resets():
    env = gym.make_vec("soda_bench/ShortCorridor-v0", num_envs=2)
    assert isinstance(env, MazeVectorEnv)  # make_vec's default for these ids
    obs0, info0 = env.reset(seed=0)
    forward = np.zeros(2, dtype=np.int64)
    for t in range(1, 11):  # the shortest route is 10 forward steps
        obs, reward, terminated, truncated, info = env.step(forward)
        assert terminated.tolist() == [t == 10] * 2 and not truncated.any()
    assert reward.tolist() == [0.0, 0.0] and info["is_success"].all()
    assert info["reward_goal"].tolist() == [0.0, 0.0] and info["time"][0] == pytest.approx(1.0)
    obs, reward, terminated, truncated, info = env.step(np.array([LEFT, LEFT]))
    assert reward.tolist() == [0.0, 0.0] and not terminated.any() and not truncated.any()
    assert np.array_equal(obs, obs0) and np.array_equal(info["pose"], info0["pose"])
    assert info["time"].tolist() == [0.0, 0.0]
    assert env.step(forward)[1].tolist() == [-1.0, -1.0]  # a new episode


def test_truncates_at_the_registered_10000_steps():
    env = gym.make_vec("soda_bench/TMaze-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert env.max_episode_steps == gym.spec("soda_bench/TMaze-v0").max_episode_steps == 10_000
    env.reset(seed=0)
    turn = np.full(2, LEFT)
    for t in range(1, 10_001):
        _, _, terminated, truncated, _ = env.step(turn)
        assert truncated.all() == (t == 10_000) and not terminated.any()
    assert not env.step(turn)[3].any()  # the autoreset step


def test_spaces_dtypes_and_returned_arrays():
    native, sync = make_pair("soda_bench/PlusMaze-v0", num_envs=4)
    assert native.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert native.num_envs == 4
    assert native.single_observation_space == sync.single_observation_space
    assert native.single_action_space == sync.single_action_space == gym.spaces.Discrete(4)
    assert native.observation_space == sync.observation_space
    assert native.action_space == sync.action_space
    assert native.spec.id == "soda_bench/PlusMaze-v0"
    assert native.spec.kwargs["vectorization_mode"] == "vector_entry_point"
    obs, info = native.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (4, 180) and obs in native.observation_space
    assert set(info) == set(INFO_KEYS) | {f"_{k}" for k in INFO_KEYS}
    native.action_space.seed(0)
    for _ in range(20):
        obs, reward, terminated, truncated, info = native.step(native.action_space.sample())
        assert obs in native.observation_space
        assert reward.dtype == np.float64 and terminated.dtype == truncated.dtype == np.bool_
        assert info["pose"].shape == (4, 3) and info["collided"].dtype == np.bool_
    obs[:] = 0.0  # the returned arrays are the caller's: the env keeps its own scans
    info["pose"][:] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        info["_pose"][0] = False  # the all-True masks are shared between steps
    out = native.step([2, 2, 2, 2])  # a list works too
    assert (out[0] > 0).all() and (out[4]["pose"][:, :2] > 0).all()
    native.close()
    native.close()  # twice is fine
    sync.close()


def test_unsupported_arguments_point_to_the_sync_vector_env():
    def make(**kwargs):
        return gym.make_vec(
            "soda_bench/TMaze-v0", num_envs=2, vectorization_mode="vector_entry_point", **kwargs
        )

    for kwargs in (
        {"dynamics": "physics"},
        {"action_type": "continuous"},
        {"scan": "mujoco"},
        {"render_mode": "rgb_array"},
        {"render_size": (64, 64)},
        {"physics_substeps": 10},
    ):
        with pytest.raises(ValueError, match="vectorization_mode='sync'"):
            make(**kwargs)
    with pytest.raises(ValueError, match="dynamics='fast'"):  # MazeConfig's own check
        make(dynamics="fast")
    with pytest.raises(TypeError, match="no_such_option"):
        make(no_such_option=1)
    with pytest.raises(ValueError, match="num_envs=0"):
        MazeVectorEnv(0)
    with pytest.raises(ValueError, match="max_episode_steps=0"):
        MazeVectorEnv(2, max_episode_steps=0)
    # gymnasium.make's meanings: None the registered limit, -1 none at all.
    assert MazeVectorEnv(2, max_episode_steps=None).max_episode_steps == 10_000
    assert MazeVectorEnv(2, max_episode_steps=-1).max_episode_steps is None


@pytest.mark.parametrize("limit", [None, -1, 7])
def test_max_episode_steps_means_the_same_in_both_vectorization_modes(limit):
    def steps_to_truncation(mode):
        env = gym.make_vec(
            "soda_bench/TMaze-v0", num_envs=1, vectorization_mode=mode, max_episode_steps=limit
        )
        env.reset(seed=0)
        for t in range(1, 30):
            if env.step(np.array([2]))[3][0]:
                return t
        return None  # not within 30 steps: 10 000 or no limit

    assert steps_to_truncation("sync") == steps_to_truncation("vector_entry_point")
    if limit == 7:
        assert steps_to_truncation("sync") == 7


def test_bad_actions_and_call_order_are_refused_clearly():
    env, twin = (MazeVectorEnv(2, start_position_noise=0.2, max_episode_steps=1) for _ in "ab")
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(2, dtype=np.int64))
    env.reset(seed=0)
    twin.reset(seed=0)
    for bad in ([0, 4], [-1, 0]):
        with pytest.raises(ValueError, match=r"action .* of sub-env \d is not allowed.*0 forward"):
            env.step(np.array(bad))
    for bad in ([0.0, 1.0], [0, 1, 2], 0):
        with pytest.raises(ValueError, match=r"shape \(2,\)"):
            env.step(bad)
    assert_same_step(env.step(np.array([2, 2])), twin.step(np.array([2, 2])))  # truncated
    with pytest.raises(ValueError, match="not allowed"):
        env.step(np.array([0, 9]))  # refused before the autoreset draws the next starts
    assert_same_step(env.step(np.array([0, 0])), twin.step(np.array([0, 0])))
    with pytest.warns(UserWarning, match="renders nothing"):
        assert env.render() is None
    env.close()
    with pytest.raises(gym.error.ClosedEnvironmentError):
        env.step(np.array([0, 0]))


def test_copy_false_returns_the_same_arrays_with_the_same_values():
    kwargs = dict(num_envs=3, vectorization_mode="vector_entry_point", max_episode_steps=30)
    fresh = gym.make_vec("soda_bench/ShortCorridor-v0", **kwargs, start_position_noise=0.2)
    shared = gym.make_vec(
        "soda_bench/ShortCorridor-v0", **kwargs, start_position_noise=0.2, copy=False
    )
    assert fresh.copy and not shared.copy
    mask = np.array([True, False, True])
    for options in (None, {"reset_mask": mask}):
        obs_a, info_a = fresh.reset(seed=4, options=options)
        obs_b, info_b = shared.reset(seed=4, options=options)
        assert np.array_equal(obs_a, obs_b)
        assert_same_infos(info_a, info_b)
    first = None
    for actions in forward_biased_actions(3, 80):
        a, b = fresh.step(actions), shared.step(actions)
        assert_same_step(a, b)
        if first is None:
            first = b
            continue
        # The same buffers, overwritten: a learner copies what it keeps.
        assert all(x is y for x, y in zip(first[:4], b[:4], strict=True))
        assert first[4] is not b[4] and first[4]["pose"] is b[4]["pose"]
    with pytest.raises(TypeError, match="copy='no' is not allowed"):
        MazeVectorEnv(2, copy="no")
