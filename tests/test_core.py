"""The spec's physics, pinned: beams by hand, the routes, collisions, both dynamics."""

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import layout_with_start

from soda_bench.a0_optimum import shortest_a0_route
from soda_bench.envs.config import (
    BACKWARD,
    FORWARD,
    LEFT,
    MAX_RANGE,
    NUM_BEAMS,
    RIGHT,
    ROBOT_RADIUS,
    MazeConfig,
)
from soda_bench.envs.core import MazeSim
from soda_bench.envs.gym_env import MazeEnv
from soda_bench.envs.layouts import ASSETS_DIR

# The scripted, axis-aligned route (spec §1): not the shortest one (tests/test_routes.py).
SCRIPTED_ROUTE = [FORWARD] * 160 + [RIGHT] * 10 + [FORWARD] * 160
CASTERS = ("analytic", "mujoco")


def beam_deg(i):
    return -89.5 + i


def sim_at(x, y, heading_deg, layout="tmaze", **kw):
    return MazeSim(MazeConfig(layout=layout_with_start(layout, x, y, heading_deg), **kw))


def by_hand(dist):
    """A hand-computed distance as the sensor reports it: 10 mm resolution, 8 m cap."""
    return min(round(dist, 2), MAX_RANGE)


@pytest.mark.parametrize(
    ("pose", "beam", "expected"),
    [
        # At the start (1, 5) facing east: the hallway walls 1 m to either side.
        ((1.0, 5.0, 0), 0, 1.0 / math.cos(math.radians(0.5))),
        ((1.0, 5.0, 0), 179, 1.0 / math.cos(math.radians(0.5))),
        ((1.0, 5.0, 0), 45, 1.0 / math.sin(math.radians(44.5))),
        ((1.0, 5.0, 0), 134, 1.0 / math.sin(math.radians(44.5))),
        ((1.0, 5.0, 0), 89, 9.0 / math.cos(math.radians(0.5))),  # beyond 8 m: reads 8
        # In the stem at (5, 2) facing south: the stem's end 2 m ahead, its sides 1 m away.
        ((5.0, 2.0, -90), 89, 2.0 / math.cos(math.radians(0.5))),
        ((5.0, 2.0, -90), 0, 1.0 / math.cos(math.radians(0.5))),
        ((5.0, 2.0, -90), 179, 1.0 / math.cos(math.radians(0.5))),
        # At the junction (5, 5) facing south: straight down the stem to its end.
        ((5.0, 5.0, -90), 90, 5.0 / math.cos(math.radians(0.5))),
        # At (5, 5) facing north: the ends of the hallway on either side.
        ((5.0, 5.0, 90), 0, 5.0 / math.cos(math.radians(0.5))),
        ((5.0, 5.0, 90), 179, 5.0 / math.cos(math.radians(0.5))),
        ((5.0, 5.0, 90), 89, 1.0 / math.cos(math.radians(0.5))),
    ],
)
@pytest.mark.parametrize("scan", CASTERS)
def test_beams_match_hand_computed_distances(pose, beam, expected, scan):
    sim = sim_at(*pose, scan=scan)
    assert sim.ranges[beam] == pytest.approx(by_hand(expected), abs=0.0101)


def test_scan_shape_rounding_and_range():
    sim = MazeSim(MazeConfig())
    r = sim.ranges
    assert r.shape == (NUM_BEAMS,) and r.dtype == np.float32
    assert np.allclose(r * 100, np.round(r * 100), atol=1e-3)  # 10 mm resolution
    assert r.max() == MAX_RANGE and r.min() > ROBOT_RADIUS
    # Centred in a straight corridor, the scan is mirror-symmetric.
    r = MazeSim(MazeConfig(layout="corridor")).ranges
    assert np.array_equal(r, r[::-1])


def test_beams_never_hit_the_robot_itself():
    # Rays start inside the chassis: if its own geoms were hit, readings would be ~0.2 m.
    for x in (1.0, 3.0, 5.0):
        assert sim_at(x, 5.0, 0, scan="mujoco").ranges.min() > 0.9


def test_no_hit_reads_max_range():
    # A layout open to the sky: with the walls gone every beam misses and reads 8 m.
    sim = MazeSim(MazeConfig(layout="corridor", scan="mujoco"))
    walls = [i for i in range(sim.model.ngeom) if sim.model.geom(i).name.startswith("wall")]
    sim.model.geom_rgba[walls, 3] = 0  # MuJoCo rays skip invisible geoms
    sim.reset()
    assert np.all(sim.ranges == MAX_RANGE)


def play(route):
    """Every step's reward, termination and info in the Gymnasium env."""
    env = gym.make("soda_bench/TMaze-v0")
    env.reset(seed=0)
    return [env.step(a)[1:] for a in route]


def test_the_scripted_route_has_330_steps_and_return_minus_329():
    out = play(SCRIPTED_ROUTE)
    assert [terminated for _, terminated, *_ in out] == [False] * 329 + [True]
    _, _, truncated, info = out[-1]
    assert not truncated and info["is_success"]
    assert sum(r for r, *_ in out) == -329.0  # 329 steps at -1, 0 on the goal step
    assert info["distance_to_goal"] == pytest.approx(0.5)
    assert info["pose"] == pytest.approx([5.0, 1.0, -math.pi / 2])


def test_the_shortest_route_found_is_shorter_and_pays_one_reward_a_step():
    route = shortest_a0_route("tmaze")
    out = play(route)
    n = len(route)
    assert n == 271 < len(SCRIPTED_ROUTE)  # the lattice's 40 headings cut the corner
    assert [terminated for _, terminated, *_ in out] == [False] * (n - 1) + [True]
    assert not any(info["collided"] for *_, info in out)
    assert sum(r for r, *_ in out) == -(n - 1)
    assert out[-1][3]["distance_to_goal"] <= 0.5 + 1e-9


def test_one_step_short_of_the_route_is_not_success():
    sim = MazeSim(MazeConfig())
    for a in SCRIPTED_ROUTE[:-1]:
        assert not sim.step(a).success
    assert sim.distance_to_goal == pytest.approx(0.525)


@pytest.mark.parametrize("scan", CASTERS)
def test_driving_into_a_wall_costs_minus_5_and_leaves_the_pose(scan):
    # Corridor start at (0.5, 1.0) facing west: the end wall is 0.5 m ahead.
    sim = sim_at(0.5, 1.0, 180, layout="corridor", scan=scan)
    moved = 0
    while True:
        before = sim.pose
        scan_before = sim.ranges.copy()
        result = sim.step(FORWARD)
        if result.collided:
            break
        moved += 1
        assert result.reward == -1.0
    assert result.reward == -5.0 and not result.success
    assert sim.pose == before
    assert np.array_equal(sim.ranges, scan_before)
    # 0.3 m to the wall: the 12th move would make the disk touch it, which counts as contact.
    assert moved == 11
    assert sim.pose[0] == pytest.approx(ROBOT_RADIUS + 0.025)
    for _ in range(3):  # pushing on does not move it either
        assert sim.step(FORWARD).reward == -5.0
        assert sim.pose == before
    assert sim.step(BACKWARD).reward == -1.0  # and it can back away
    assert sim.pose[0] == pytest.approx(ROBOT_RADIUS + 0.05)


@pytest.mark.parametrize("scan", CASTERS)
def test_turning_in_place_never_collides(scan):
    sim = sim_at(0.201, 1.0, 180, layout="corridor", scan=scan)  # 1 mm from the end wall
    for a in [LEFT] * 40 + [RIGHT] * 17:
        assert not sim.step(a).collided


@pytest.mark.parametrize("scan", CASTERS)
def test_kinematic_moves_are_exact_and_reversible(scan):
    sim = MazeSim(MazeConfig(scan=scan))
    x0, y0, th0 = sim.pose
    sim.step(FORWARD)
    assert sim.pose[0] == pytest.approx(x0 + 0.025, abs=1e-12)
    sim.step(LEFT)
    assert sim.pose[2] == pytest.approx(th0 + math.radians(9), abs=1e-12)
    # A probe followed by its reverse returns to the bit-identical pose and scan.
    rng = np.random.default_rng(0)
    for a in rng.integers(0, 4, 200):
        sim.step(int(a))
    pose, scan = sim.pose, sim.ranges.copy()
    for probe, reverse in ((FORWARD, BACKWARD), (BACKWARD, FORWARD), (LEFT, RIGHT), (RIGHT, LEFT)):
        if not sim.step(probe).collided:
            sim.step(reverse)
        assert sim.pose == pose
        assert np.array_equal(sim.ranges, scan)
    # 40 left turns are a full circle, exactly.
    for _ in range(40):
        sim.step(LEFT)
    assert sim.pose == pose


@pytest.mark.parametrize("scan", CASTERS)
def test_kinematic_pose_is_path_independent(scan):
    a = MazeSim(MazeConfig(scan=scan))
    b = MazeSim(MazeConfig(scan=scan))
    for act in [FORWARD] * 10 + [LEFT] * 5 + [FORWARD] * 4 + [RIGHT] * 5:
        a.step(act)
    for act in [LEFT] * 5 + [FORWARD] * 4 + [RIGHT] * 5 + [FORWARD] * 10:
        b.step(act)
    assert a.pose == b.pose
    assert np.array_equal(a.ranges, b.ranges)


def test_physics_mode_moves_about_25mm_and_9deg_per_step():
    sim = MazeSim(MazeConfig(dynamics="physics"))
    for _ in range(5):  # from rest the first steps are shorter: accelerate first
        sim.step(FORWARD)
    x0 = sim.pose[0]
    for _ in range(10):
        assert not sim.step(FORWARD).collided
    assert (sim.pose[0] - x0) / 10 == pytest.approx(0.025, abs=0.003)
    assert abs(sim.pose[1] - 5.0) < 0.01 and abs(sim.pose[2]) < math.radians(1)
    for _ in range(5):
        sim.step(LEFT)
    th0 = sim.pose[2]
    for _ in range(10):
        sim.step(LEFT)
    assert math.degrees(sim.pose[2] - th0) / 10 == pytest.approx(9.0, abs=1.0)
    assert sim.time == pytest.approx(3.0)  # 30 steps of 0.1 s of MuJoCo time


def test_physics_mode_collides_with_walls():
    sim = sim_at(0.5, 1.0, 180, layout="corridor", dynamics="physics")
    rewards = [sim.step(FORWARD).reward for _ in range(30)]
    assert -5.0 in rewards
    assert sim.pose[0] > ROBOT_RADIUS - 0.02  # pushed against the wall, not through it


def test_physics_mode_continuous_and_discrete_agree_on_the_motor_interface():
    a = MazeSim(MazeConfig(dynamics="physics"))
    b = MazeSim(MazeConfig(dynamics="physics", action_type="continuous"))
    for act, u in ((FORWARD, (1.0, 0.0)), (LEFT, (0.0, 1.0)), (BACKWARD, (-1.0, 0.0))):
        for _ in range(3):
            a.step(act)
            b.step(np.array(u))
    assert a.pose == pytest.approx(b.pose, abs=1e-9)


@pytest.mark.parametrize("scan", CASTERS)
def test_continuous_kinematic_arc(scan):
    sim = MazeSim(MazeConfig(action_type="continuous", scan=scan))
    sim.step(np.array([1.0, 0.0], dtype=np.float32))
    assert sim.pose == pytest.approx((1.025, 5.0, 0.0))
    sim.step(np.array([0.0, -1.0]))
    assert sim.pose[2] == pytest.approx(-math.radians(9))
    # A quarter circle of radius v / w in 10 steps.
    sim = MazeSim(MazeConfig(action_type="continuous", scan=scan))
    for _ in range(10):
        sim.step([1.0, 1.0])
    radius = 0.25 / (math.pi / 2)
    assert sim.pose == pytest.approx((1.0 + radius, 5.0 + radius, math.pi / 2))


@pytest.mark.parametrize("dynamics", ["kinematic", "physics"])
def test_bad_discrete_actions_say_what_is_allowed(dynamics):
    sim = MazeSim(MazeConfig(dynamics=dynamics))
    for bad in (7, -1, 1.5, "0", None, True, np.array([0, 1])):
        with pytest.raises(ValueError, match=r"discrete actions are the integers 0\.\.3"):
            sim.step(bad)
    assert sim.step(np.int64(0)).reward == -1.0
    assert sim.step(np.array(2)).reward == -1.0


@pytest.mark.parametrize(
    "bad", [[np.nan, 0.0], [0.0, np.inf], [0.5], [0.1, 0.2, 0.3], [[0.0, 0.0]], [1.5, 0.0], "ab"]
)
def test_bad_continuous_actions_say_what_is_allowed(bad):
    sim = MazeSim(MazeConfig(action_type="continuous"))
    with pytest.raises(ValueError, match=r"2 finite numbers in \[-1, 1\]"):
        sim.step(bad)


def test_bad_config_values_name_the_value_and_the_choices():
    with pytest.raises(ValueError, match="dynamics='stage'.*'kinematic', 'physics'"):
        MazeConfig(dynamics="stage")
    with pytest.raises(ValueError, match="action_type='box'"):
        MazeConfig(action_type="box")
    with pytest.raises(ValueError, match="start_position_noise=-1"):
        MazeConfig(start_position_noise=-1)
    with pytest.raises(ValueError, match="physics_substeps=0"):
        MazeConfig(physics_substeps=0)
    with pytest.raises(ValueError, match="step_reward=nan"):
        MazeConfig(step_reward=float("nan"))
    with pytest.raises(ValueError, match="scan='raytrace'.*'analytic', 'mujoco'"):
        MazeConfig(scan="raytrace")
    assert MazeConfig().scan == "analytic" and MazeConfig(dynamics="physics").scan == "analytic"


def test_start_noise_is_seeded_and_collision_free():
    cfg = MazeConfig(start_position_noise=0.5, start_heading_noise=math.pi)
    a, b = MazeSim(cfg), MazeSim(cfg)
    starts_a = [a.reset(np.random.default_rng(s)).copy() for s in range(5)]
    starts_b = [b.reset(np.random.default_rng(s)).copy() for s in range(5)]
    for x, y in zip(starts_a, starts_b):
        assert np.array_equal(x, y)
    assert not np.array_equal(starts_a[0], starts_a[1])
    # Noise 0.9 would put most starts into a wall: the core resamples until one is free.
    sim = MazeSim(MazeConfig(start_position_noise=0.9))
    rng = np.random.default_rng(1)
    for _ in range(20):
        sim.reset(rng)
        x, y, _ = sim.pose
        assert sim.layout.clearance(x, y) >= ROBOT_RADIUS
    # Without an rng the start is the layout's, whatever the noise.
    sim.reset()
    assert sim.pose == (1.0, 5.0, 0.0)


def test_robot_xml_agrees_with_the_configured_radius():
    model = mujoco.MjModel.from_xml_path(str(ASSETS_DIR / "robot.xml"))
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
    assert model.geom_size[chassis][0] == ROBOT_RADIUS
    assert model.nu == 2  # two wheel velocity actuators
    assert {model.joint(i).name for i in range(model.njnt)} == {"root", "wheel_left", "wheel_right"}


def test_truncation_at_10000_steps():
    env = gym.make("soda_bench/TMaze-v0")
    env.reset(seed=0)
    for t in range(1, 10_001):
        _, _, terminated, truncated, _ = env.step(LEFT)
        assert not terminated
        if t < 10_000:
            assert not truncated
    assert truncated


def test_seeded_determinism_across_envs():
    def rollout(seed):
        env = MazeEnv(start_position_noise=0.3, start_heading_noise=0.5)
        obs, _ = env.reset(seed=seed)
        acts = np.random.default_rng(seed).integers(0, 4, 300)
        out = [obs]
        for a in acts:
            obs, *_ = env.step(int(a))
            out.append(obs)
        return np.array(out)

    assert np.array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))


def test_continuous_mode_rejects_a_discrete_int():
    sim = MazeSim(MazeConfig(action_type="continuous"))
    with pytest.raises(ValueError, match="continuous actions are 2 finite numbers"):
        sim.step(0)


@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_the_mjdata_catches_up_with_the_analytic_pose_when_read(action_type):
    fast = MazeSim(MazeConfig(action_type=action_type))
    ref = MazeSim(MazeConfig(action_type=action_type, scan="mujoco"))
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = int(rng.integers(4)) if action_type == "discrete" else rng.uniform(-1, 1, 2)
        fast.step(a)
        ref.step(a)
    assert fast.bound_data.qpos[0] != ref.bound_data.qpos[0]  # left behind for speed
    # Reading .data (renderers, dm-control readers) brings qpos, kinematics and sensors up.
    assert np.array_equal(fast.data.qpos, ref.data.qpos)
    assert np.allclose(fast.data.site_xpos, ref.data.site_xpos, atol=1e-12)
    assert np.allclose(fast.data.sensordata, ref.data.sensordata, atol=1e-9)
    assert fast.data.time == ref.data.time
