import math
import pickle

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import layout_with_start
from gymnasium.utils.env_checker import check_env

from soda_bench.envs.config import ROBOT_RADIUS
from soda_bench.envs.gym_env import MazeEnv
from soda_bench.envs.registration import CONTINUOUS_IDS, ENV_IDS

ALL_IDS = sorted(ENV_IDS.values())
CONTINUOUS = sorted(CONTINUOUS_IDS.values())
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


@pytest.mark.parametrize("env_id", CONTINUOUS)
def test_continuous_ids_are_the_envs_with_continuous_actions(env_id):
    env = gym.make(env_id)
    assert isinstance(env.action_space, gym.spaces.Box) and env.action_space.shape == (2,)
    assert (
        env.unwrapped.layout.name
        == gym.make(env_id.replace("Continuous", "")).unwrapped.layout.name
    )
    check_env(env.unwrapped)
    assert env_id.endswith("Continuous-v0") and gym.spec(env_id).max_episode_steps == 10_000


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


@pytest.mark.parametrize("noise", [2.0, 50.0])
def test_noisy_starts_are_poses_the_robot_can_be_in(noise):
    # Issue 9: noise 50 started the robot at (14.7, -18.0), and 2.0 beyond the walls in 93 of
    # 200 T-maze resets. Every start now lies in the start's free region, clear of the walls
    # and outside the goal, and is drawn from the whole of that region when the noise is big.
    env = MazeEnv(start_position_noise=noise, start_heading_noise=math.pi)
    lay = env.layout
    xs = []
    for seed in range(200):
        x, y, _ = env.reset(seed=seed)[1]["pose"]
        assert lay.cell_of(x, y) in lay.start_region
        assert lay.clearance(x, y) > ROBOT_RADIUS
        assert math.hypot(x - lay.goal[0], y - lay.goal[1]) > lay.goal_radius
        xs.append((x, y))
    xs = np.array(xs)
    if noise == 50.0:
        assert xs[:, 0].min() < 2 and xs[:, 0].max() > 8 and xs[:, 1].min() < 2  # all of it


def test_noisy_starts_never_land_in_a_walled_off_room():
    env = MazeEnv(layout="name: two\ngrid:\nS.G#..\n", start_position_noise=10.0)
    for seed in range(100):
        assert env.reset(seed=seed)[1]["pose"][0] < 3.0 - ROBOT_RADIUS  # the room is x > 4


def test_small_start_noise_draws_what_it_always_drew():
    # The clipping to the start region only acts where the noise square sticks out of it.
    env = MazeEnv(start_position_noise=0.3, start_heading_noise=0.5)
    rng = np.random.default_rng(5)
    env.reset(seed=5)
    pose = env.sim.pose
    dx, dy, dth = rng.uniform(-1.0, 1.0, size=3)
    assert pose[:2] == (1.0 + dx * 0.3, 5.0 + dy * 0.3) and pose[2] == pytest.approx(dth * 0.5)


def _chassis_contact_at(sim):
    """An independent check of the state a step ended in: MuJoCo's full forward pass on a
    copy of its data, then a contact involving the chassis."""
    m = sim.model
    d = mujoco.MjData(m)
    d.qpos[:] = sim.bound_data.qpos
    d.qvel[:] = sim.bound_data.qvel
    mujoco.mj_forward(m, d)
    chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
    return bool((d.contact.geom[: d.ncon] == chassis).any())


@pytest.mark.parametrize("substeps", [2, 5, 20])
def test_physics_collision_flag_belongs_to_the_step_that_ended_in_contact(substeps):
    # Issue 9: mj_step's contacts are those of the state it started from, so a contact at the
    # end of step t was billed to t + 1 (and a step that backed away from the wall was
    # flagged). Driving into the corridor's west wall and back out, the steps flagged are
    # exactly those that ended touching it (no contact here is a passing one inside a step).
    text = layout_with_start("corridor", 0.45, 1.0, 180)
    env = MazeEnv(layout=text, dynamics="physics", physics_substeps=substeps)
    env.reset(seed=0)
    flags, ends = [], []
    for a in [0] * 12 + [1] * 12:
        flags.append(env.step(a)[4]["collided"])
        ends.append(_chassis_contact_at(env.sim))
    assert 0 < sum(ends) < 5
    assert flags == ends


def test_every_task_setting_is_a_typed_keyword_of_both_faces():
    import inspect
    from dataclasses import fields

    from soda_bench.envs import dmc
    from soda_bench.envs.config import CONFIG_FIELDS, MazeConfig
    from soda_bench.envs.gym_env import MazeEnv

    defaults = {f.name: f.default for f in fields(MazeConfig)}
    faces = {
        "MazeEnv": (inspect.signature(MazeEnv.__init__), set(CONFIG_FIELDS)),
        "navigate": (
            inspect.signature(dmc.SUITE["tmaze"]["navigate"]),
            set(CONFIG_FIELDS) - {"layout"},  # the domain's
        ),
    }
    for face, (sig, names) in faces.items():
        for name in names:
            p = sig.parameters.get(name)
            assert p is not None, f"{face} has no keyword {name}"
            assert p.annotation is not inspect.Parameter.empty, f"{face}.{name} is untyped"
            assert p.default == defaults[name], f"{face}.{name}'s default differs"
        assert MazeEnv.__doc__ is not None
    for name in CONFIG_FIELDS:  # the env's page documents every setting
        assert f"``{name}``" in MazeEnv.__doc__
    for section in ("Action Space", "Observation Space", "Rewards", "Starting State"):
        assert f"## {section}" in MazeEnv.__doc__
    assert "## Version History" in MazeEnv.__doc__
