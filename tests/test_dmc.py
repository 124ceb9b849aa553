import dm_env
import gymnasium as gym
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from soda_bench import dmc
from soda_bench.envs.registration import ENV_IDS


class TMazeEnvironmentTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return dmc.load("tmaze", "navigate", task_kwargs={"random": 0})


class TMazeContinuousPhysicsTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return dmc.load(
            "tmaze",
            "navigate",
            task_kwargs={"random": 0, "action_type": "continuous", "dynamics": "physics"},
        )


@pytest.mark.parametrize(("domain", "task"), dmc.ALL_TASKS)
def test_every_task_loads_and_steps(domain, task):
    env = dmc.load(domain, task, task_kwargs={"random": 0})
    ts = env.reset()
    assert ts.first() and ts.observation["ranges"].shape == (180,)
    assert ts.observation["ranges"].dtype == np.float32
    ts = env.step(0)
    assert ts.reward == -1.0 and ts.discount == 1.0
    assert env.control_timestep() == pytest.approx(0.1)
    assert domain in ENV_IDS  # one Gymnasium id per dm-control domain


def test_named_readers():
    env = dmc.load("tmaze", "navigate")
    env.reset()
    p = env.physics
    assert p.pose() == pytest.approx([1.0, 5.0, 0.0])
    assert p.distance_to_goal() == pytest.approx(np.hypot(4.0, 4.5))
    assert p.ranges().shape == (180,)
    assert not p.collided() and not p.is_success()


def test_load_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown domain 'maze'.*tmaze"):
        dmc.load("maze", "navigate")
    with pytest.raises(ValueError, match="unknown task 'run'.*navigate"):
        dmc.load("tmaze", "run")
    with pytest.raises(ValueError, match="dynamics='x'"):
        dmc.load("tmaze", "navigate", task_kwargs={"dynamics": "x"})


def _gym_rollout(env_id, seed, actions, **kw):
    env = gym.make(env_id, **kw)
    obs, _ = env.reset(seed=seed)
    out = [(obs, None, False, False)]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append((obs, r, term, trunc))
        if term or trunc:
            obs, _ = env.reset()
            out.append((obs, None, False, False))
    return out


def _dmc_rollout(domain, seed, actions, time_limit=None, **kw):
    env_kwargs = {"time_limit": time_limit} if time_limit else None
    env = dmc.load(
        domain, "navigate", task_kwargs={"random": seed, **kw}, environment_kwargs=env_kwargs
    )
    ts = env.reset()
    out = [(ts.observation["ranges"], None, False, False)]
    for a in actions:
        ts = env.step(a)
        term = ts.last() and ts.discount == 0.0
        trunc = ts.last() and ts.discount == 1.0
        out.append((ts.observation["ranges"], ts.reward, term, trunc))
        if ts.last():
            ts = env.reset()
            out.append((ts.observation["ranges"], None, False, False))
    return out


def _assert_same(a, b):
    assert len(a) == len(b)
    for (oa, ra, ta, ua), (ob, rb, tb, ub) in zip(a, b):
        assert np.array_equal(oa, ob)
        assert (ra, ta, ua) == (rb, tb, ub)


@pytest.mark.parametrize("dynamics", ["kinematic", "physics"])
def test_gym_and_dmc_give_identical_episodes(dynamics):
    # Noisy starts, random actions, a collision-heavy walk and a full route to the goal.
    rng = np.random.default_rng(7)
    actions = [int(a) for a in rng.integers(0, 4, 150)]
    kw = {"dynamics": dynamics, "start_position_noise": 0.2, "start_heading_noise": 0.3}
    _assert_same(
        _gym_rollout("soda_bench/Corridor-v0", 11, actions, **kw),
        _dmc_rollout("corridor", 11, actions, **kw),
    )


def test_gym_and_dmc_agree_on_success_and_truncation():
    route = [0] * 160 + [3] * 10 + [0] * 160 + [2] * 50
    gym_out = _gym_rollout("soda_bench/TMaze-v0", 0, route)
    dmc_out = _dmc_rollout("tmaze", 0, route)
    _assert_same(gym_out, dmc_out)
    assert gym_out[330][2]  # terminated on the 330th step
    # A 5 s limit truncates after 50 steps in both.
    spin = [2] * 60
    gym_out = _gym_rollout("soda_bench/TMaze-v0", 0, spin, max_episode_steps=50)
    dmc_out = _dmc_rollout("tmaze", 0, spin, time_limit=5.0)
    _assert_same(gym_out, dmc_out)
    assert gym_out[50][3] and not gym_out[49][3]


def test_default_time_limit_is_10000_steps():
    env = dmc.load("tmaze", "navigate")
    env.reset()
    for t in range(1, 10_001):
        ts = env.step(2)
        if t < 10_000:
            assert ts.mid()
    assert ts.last() and ts.discount == 1.0 and ts.step_type == dm_env.StepType.LAST


@pytest.mark.parametrize("dynamics", ["kinematic", "physics"])
def test_physics_copy_and_pickle_keep_the_pose_and_continue_identically(dynamics):
    import pickle

    env = dmc.load("tmaze", "navigate", task_kwargs={"random": 0, "dynamics": dynamics})
    env.reset()
    for a in (0, 0, 2, 0):
        env.step(a)
    p = env.physics
    for other in (p.copy(), pickle.loads(pickle.dumps(p))):
        assert other.pose() == pytest.approx(p.pose())
        assert np.array_equal(other.ranges(), p.ranges())
    a, b = p.copy(), p.copy()
    for act in (0, 3, 0, 1):
        a.set_action(act)
        a.step()
        b.set_action(act)
        b.step()
    assert a.pose() == pytest.approx(b.pose()) and np.array_equal(a.ranges(), b.ranges())


def test_task_kwargs_may_not_override_the_domain_layout():
    with pytest.raises(ValueError, match="task_kwargs may not set layout"):
        dmc.load("tmaze", "navigate", task_kwargs={"layout": "plus"})
