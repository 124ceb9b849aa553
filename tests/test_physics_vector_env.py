"""The physics vector env (one mujoco.rollout steps N geared robots) against Gymnasium's
SyncVectorEnv of MazeEnv: the same observations, rewards, ends, infos and autoreset."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

from soda_bench.envs.physics_vector_env import PhysicsVectorEnv
from soda_bench.envs.vector_env import MazeVectorEnv
from tests.test_vector_env import assert_same_infos, assert_same_step

GEARED = {"dynamics": "physics", "physics_drive": "geared", "physics_substeps": 10}


def make_pair(num_envs=3, threads=None, copy=True, **kwargs):
    kwargs = {**GEARED, **kwargs}
    native = gym.make_vec(
        "soda_bench/TMaze-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
        threads=threads, copy=copy, **kwargs,
    )  # fmt: skip
    sync = gym.make_vec(
        "soda_bench/TMaze-v0", num_envs=num_envs, vectorization_mode="sync", **kwargs
    )
    assert isinstance(native, PhysicsVectorEnv)
    return native, sync


@pytest.mark.parametrize("settle, threads", [(0, None), (1, 0), (0, 2)])
def test_the_physics_vector_env_matches_the_sync_vector_env(settle, threads):
    """Noisy starts, wall bumps, a short time limit (autoresets), settled steps: every output
    of every step is the SyncVectorEnv's, whatever the rollout's threads."""
    native, sync = make_pair(
        max_episode_steps=60, start_position_noise=0.3, start_heading_noise=0.6,
        physics_settle=settle, threads=threads,
    )  # fmt: skip
    out_native, out_sync = native.reset(seed=5), sync.reset(seed=5)
    assert np.array_equal(out_native[0], out_sync[0])
    assert_same_infos(out_native[1], out_sync[1])
    rng = np.random.default_rng(settle)
    hits = ends = 0
    # A quarter turn left and on into the hallway's wall, then anything.
    route = [np.full(3, 2)] * 10 + [np.zeros(3, dtype=int)] * 45
    for t in range(150):
        a = route[t] if t < len(route) else rng.integers(0, 4, 3)
        step = native.step(a)
        assert_same_step(step, sync.step(a))
        hits += int(step[4]["collided"].sum())
        ends += int((step[2] | step[3]).sum())
    assert hits > 0 and ends >= 3  # walls were met and episodes ended (and restarted)
    native.close()


def test_seeds_reset_masks_copy_false_and_pickles_as_the_sync_env():
    native, sync = make_pair(start_position_noise=0.2, copy=False)
    a, b = native.reset(seed=[1, None, 3]), sync.reset(seed=[1, None, 3])
    a, b = native.reset(seed=[1, 2, 3]), sync.reset(seed=[1, 2, 3])
    assert np.array_equal(a[0], b[0])
    first = native.step(np.array([0, 1, 2]))
    sync.step(np.array([0, 1, 2]))
    again = native.step(np.array([0, 0, 0]))
    assert first[0] is again[0]  # copy=False: the same arrays, overwritten
    assert_same_step(again, sync.step(np.array([0, 0, 0])))
    mask = np.array([False, True, False])
    a, b = native.reset(options={"reset_mask": mask}), sync.reset(options={"reset_mask": mask})
    assert np.array_equal(a[0], b[0])
    assert_same_infos(a[1], b[1])
    clone = pickle.loads(pickle.dumps(native))  # an SB3 checkpoint pickles its env
    for actions in ([0, 2, 3], [0, 0, 1], [3, 3, 0]):
        assert_same_step(clone.step(np.array(actions)), sync.step(np.array(actions)))
    clone.close()
    native.close()


def test_make_vec_picks_the_native_env_of_the_dynamics():
    env = gym.make_vec("soda_bench/TMaze-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(env, MazeVectorEnv)
    env = gym.make_vec(
        "soda_bench/TMaze-v0", num_envs=2, vectorization_mode="vector_entry_point", **GEARED
    )
    assert isinstance(env, PhysicsVectorEnv) and env.threads >= 1  # one per core, up to 2


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            {"dynamics": "physics"},
            r"physics_drive='direct'.*warm-starts.*vectorization_mode='sync'",
        ),
        ({"dynamics": "kinematic"}, r"dynamics='kinematic'.*MazeVectorEnv"),
        ({**GEARED, "action_type": "continuous"}, r"action_type='continuous'"),
        ({**GEARED, "scan": "mujoco"}, r"scan='mujoco'"),
        ({**GEARED, "challenge": "easy"}, r"challenge=.*exact world only"),
        ({**GEARED, "render_mode": "rgb_array"}, r"render_mode='rgb_array'"),
        ({**GEARED, "threads": -1}, r"threads=-1 is not allowed"),
        ({**GEARED, "threads": 1.5}, r"threads=1.5 is not allowed"),
        ({**GEARED, "render_size": (64, 64)}, r"'render_size'; allowed: num_envs, layout"),
        ({**GEARED, "max_episode_steps": 0}, r"max_episode_steps=0 is not allowed"),
        ({**GEARED, "physics_substeps": 0}, r"physics_substeps=0 is not allowed"),
    ],
)
def test_bad_options_are_refused_naming_what_is_allowed(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PhysicsVectorEnv(2, **kwargs)


def test_bad_actions_step_nothing():
    env = PhysicsVectorEnv(2, **GEARED)
    env.reset(seed=0)
    before = [sim.pose for sim in env._sims]
    with pytest.raises(ValueError, match="action 7 of sub-env 1 is not allowed"):
        env.step(np.array([0, 7]))
    with pytest.raises(ValueError, match="integer array of shape \\(2,\\)"):
        env.step([0.5, 1.0])
    assert [sim.pose for sim in env._sims] == before
    env.close()
    with pytest.raises(gym.error.ClosedEnvironmentError):
        env.step(np.array([0, 0]))
