import pickle

import dm_env
import gymnasium as gym
import numpy as np
import pytest
from absl.testing import absltest
from dm_control.utils import containers
from dm_env import test_utils

from soda_bench import dmc
from soda_bench.envs.config import BACKWARD, CONTROL_DT, FORWARD, LEFT, RIGHT
from soda_bench.envs.core import MazeSim, reward_for
from soda_bench.envs.layouts import builtin_layouts
from soda_bench.envs.registration import ENV_IDS
from soda_bench.errors import ConfigError
from soda_bench.policies import ScriptedPolicy


def _environment_test(domain, task):
    class Test(test_utils.EnvironmentTestMixin, absltest.TestCase):
        def make_object_under_test(self):
            return dmc.load(domain, task, task_kwargs={"random": 0})

    Test.__name__ = Test.__qualname__ = f"EnvironmentTest_{domain}_{task}"
    return Test


# dm_env's conformance tests (specs, reset, random action sequences) for every registered task.
for _domain, _task in dmc.ALL_TASKS:
    _cls = _environment_test(_domain, _task)
    globals()[_cls.__name__] = _cls
del _domain, _task, _cls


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


# ---------------------------------------------------------------- the two faces in lockstep
def _lockstep(domain, dynamics, seed=3, episodes=2, **kw):
    """Step the Gymnasium env and the dm-control env side by side with the same actions (a
    quarter turn towards the nearer side wall and a drive into it, random actions, then the
    scripted route to the goal; ``episodes`` times); compare every step. Returns what
    happened."""
    g = gym.make(ENV_IDS[domain], dynamics=dynamics, **kw)
    d = dmc.load(domain, "navigate", task_kwargs={"random": seed, "dynamics": dynamics, **kw})
    p = d.physics
    rng = np.random.default_rng(seed)
    seen = {"collisions": 0, "goals": 0, "steps": 0}

    def same_start():
        obs, info = g.reset(seed=seed) if seen["steps"] == 0 else g.reset()
        ts = d.reset()
        assert ts.first()
        assert np.array_equal(obs, ts.observation["ranges"])
        assert np.array_equal(info["pose"], p.pose())
        assert not p.collided() and not p.in_goal()
        return obs, info

    def step(a):
        obs, r, term, trunc, info = g.step(a)
        ts = d.step(a)
        seen["steps"] += 1
        assert np.array_equal(obs, ts.observation["ranges"])
        assert ts.reward == r
        assert (ts.last() and ts.discount == 0.0) == term
        assert (ts.last() and ts.discount == 1.0) == trunc
        # The readers the task's reward and termination are computed from.
        assert np.array_equal(p.pose(), info["pose"])
        assert p.distance_to_goal() == info["distance_to_goal"]
        assert p.collided() == info["collided"] and p.in_goal() == info["is_success"]
        assert r == reward_for(p.config, p.collided(), p.in_goal())
        seen["collisions"] += info["collided"]
        seen["goals"] += term
        return obs, info, term

    for _episode in range(episodes):
        obs, info = same_start()
        turn = LEFT if obs[-1] < obs[0] else RIGHT  # beams run right (-89.5 deg) to left
        for _ in range(10):  # 90 deg
            obs, info, _ = step(turn)
        for _ in range(200):  # forwards until the wall has been hit three times
            obs, info, _ = step(FORWARD)
            if seen["collisions"] >= 3 * (_episode + 1):
                break
        for a in rng.integers(0, 4, 20):
            obs, info, term = step(int(a))
            assert not term
        policy = ScriptedPolicy(g.unwrapped.sim.layout)
        for _ in range(3000):
            obs, info, term = step(policy(obs, info))
            if term:
                break
    return seen


@pytest.mark.parametrize("dynamics", ["kinematic", "physics"])
@pytest.mark.parametrize(("domain", "task"), dmc.ALL_TASKS)
def test_every_task_gives_the_gym_envs_steps_side_by_side(domain, task, dynamics):
    episodes = 2 if dynamics == "kinematic" else 1  # physics: ~1 ms a step, one will do
    seen = _lockstep(domain, dynamics, episodes=episodes)
    assert seen["collisions"] >= 3 * episodes and seen["goals"] == episodes


def test_side_by_side_with_other_rewards_and_noisy_starts():
    kw = {
        "step_reward": -2.0,
        "collision_reward": -7.5,
        "goal_reward": 3.0,
        "start_position_noise": 0.05,
        "start_heading_noise": 0.1,
    }
    seen = _lockstep("tmaze", "kinematic", seed=5, **kw)
    assert seen["collisions"] >= 6 and seen["goals"] == 2


def test_reward_for_is_the_spec_formula():
    cfg = dmc.load("tmaze").task.config
    assert reward_for(cfg, False, False) == -1.0
    assert reward_for(cfg, True, False) == -5.0
    assert reward_for(cfg, False, True) == 0.0
    assert reward_for(cfg, True, True) == 0.0  # the goal step pays the goal reward


def test_readers_after_a_collision_and_last_result():
    env = dmc.load("tmaze", "navigate")
    env.reset()
    p = env.physics
    assert p.last_result is None
    for _ in range(60):
        ts = env.step(BACKWARD)
        if p.collided():
            break
    assert p.collided() and ts.reward == -5.0
    assert p.last_result == (-5.0, True, False)
    assert p.robot_position() == pytest.approx(p.pose()[:2]) and p.heading() == p.pose()[2]
    # dm-control's own qpos reader sees the pose the analytic caster had left MjData behind.
    assert p.position()[:2] == pytest.approx(p.pose()[:2])
    env.reset()
    assert not p.collided() and p.last_result is None


# ---------------------------------------------------------------- Physics.step(nstep)
@pytest.mark.parametrize(
    ("dynamics", "action_type", "action"),
    [
        ("kinematic", "discrete", 0),
        ("kinematic", "discrete", 2),
        ("kinematic", "continuous", np.array([0.8, 0.3])),
        ("physics", "discrete", 0),
        ("physics", "continuous", np.array([0.6, -0.4])),
    ],
)
def test_physics_step_nstep_is_nstep_control_steps(dynamics, action_type, action):
    env = dmc.load(
        "tmaze", "navigate", task_kwargs={"dynamics": dynamics, "action_type": action_type}
    )
    env.reset()
    p = env.physics
    assert p.timestep() == CONTROL_DT and env.control_timestep() == pytest.approx(CONTROL_DT)
    ref = MazeSim(p.config)  # a separate core stepped one control step at a time
    p.set_action(action)
    for nstep in (1, 3, 5):
        p.step(nstep)
        for _ in range(nstep):
            ref.step(action)
        assert np.array_equal(p.ranges(), ref.ranges)
        assert np.array_equal(p.pose(), np.array(ref.pose))
        assert p.time() == ref.time
    assert p.time() == pytest.approx(9 * CONTROL_DT)


def test_physics_step_nstep_collided_is_any_of_its_steps():
    env = dmc.load("tmaze", "navigate")
    env.reset()
    p = env.physics
    # Find how many backward steps reach the wall behind the start.
    probe = p.copy()
    probe.set_action(BACKWARD)
    n = 0
    while not probe.collided():
        probe.step()
        n += 1
    p.set_action(BACKWARD)
    p.step(n + 2)  # ends pressed against the wall: collided during the call
    assert p.collided()
    p.set_action(0)
    p.step(2)
    assert not p.collided()
    p.set_action(BACKWARD)
    p.step(1)  # moves back one lattice step, then the next step would collide
    p.step(3)
    assert p.collided()


@pytest.mark.parametrize("nstep", [0, -1, 1.5, True, "2", None])
def test_physics_step_refuses_a_bad_nstep(nstep):
    env = dmc.load("tmaze", "navigate")
    env.reset()
    env.physics.set_action(0)
    with pytest.raises(ConfigError, match=r"^nstep=.* is not allowed; use an integer >= 1") as e:
        env.physics.step(nstep)
    assert "\n" not in str(e.value)


def test_physics_step_before_an_action_is_refused():
    env = dmc.load("tmaze", "navigate")
    env.reset()
    with pytest.raises(ConfigError, match=r"^MazePhysics.step\(\) called before set_action"):
        env.physics.step()
    assert env.step(np.int64(2)).reward == -1.0  # the environment sets the action first


# ---------------------------------------------------------------- the registry
def test_suite_is_a_tagged_tasks_registry_of_every_layout():
    assert sorted(dmc.SUITE) == builtin_layouts()
    for domain, tasks in dmc.SUITE.items():
        assert isinstance(tasks, containers.TaggedTasks)
        assert list(tasks) == list(dmc.TASK_NAMES) == list(dmc.TASKS_BY_DOMAIN[domain])
    assert tuple(sorted((d, t) for d in dmc.SUITE for t in dmc.SUITE[d])) == dmc.ALL_TASKS
    assert dmc.BENCHMARKING == (("tmaze", "navigate"),)
    assert dmc.SUITE["tmaze"].tagged("benchmarking") == {"navigate": dmc.SUITE["tmaze"]["navigate"]}
    assert set(dmc.BENCHMARKING) | set(dmc.EXTRA) == set(dmc.ALL_TASKS)
    assert not set(dmc.BENCHMARKING) & set(dmc.EXTRA)


@pytest.mark.parametrize(("domain", "task"), dmc.ALL_TASKS)
def test_registry_factory_is_what_load_builds(domain, task):
    a = dmc.SUITE[domain][task](random=4, start_position_noise=0.05)
    b = dmc.load(domain, task, task_kwargs={"random": 4, "start_position_noise": 0.05})
    ta, tb = a.reset(), b.reset()
    assert np.array_equal(ta.observation["ranges"], tb.observation["ranges"])
    for act in (0, 2, 0, 3, 1):
        ta, tb = a.step(act), b.step(act)
        assert np.array_equal(ta.observation["ranges"], tb.observation["ranges"])
        assert (ta.reward, ta.discount, ta.step_type) == (tb.reward, tb.discount, tb.step_type)
    assert a.physics.config.layout == domain
