"""The real-world challenge (soda_bench/envs/challenge.py): its levels and values, each of its
effects on its own, seeding, the exact world at ``none``, and SODA learning under it with a
resume that replays the uninterrupted run."""

import re
from dataclasses import asdict, replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from soda_bench.agents import FeatureMap, SodaAgent, gng_config, train_gng
from soda_bench.envs.challenge import LEVELS, NONE, ChallengeSpec, challenge_spec
from soda_bench.envs.config import DRIVE_STEP, TURN_STEP, MazeConfig
from soda_bench.envs.gym_env import MazeEnv
from soda_bench.envs.registration import CHALLENGE_IDS
from soda_bench.envs.scan_env import ScanEnv
from soda_bench.errors import ConfigError

ROUTE = [0] * 12 + [2] * 3 + [0] * 6 + [1, 3, 3, 0, 0]


def _play(env, seed, actions=ROUTE):
    obs, _ = env.reset(seed=seed)
    out = [obs.copy()]
    poses = [env.unwrapped.sim.pose]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs.copy())
        poses.append(env.unwrapped.sim.pose)
    return np.array(out), np.array(poses)


@pytest.mark.parametrize("level", list(CHALLENGE_IDS))
def test_each_level_id_passes_check_env_and_is_seeded(level):
    env = gym.make(CHALLENGE_IDS[level])
    check_env(env.unwrapped, skip_render_check=True)
    a, pa = _play(env, 5)
    b, pb = _play(env, 5)
    c, _ = _play(env, 6)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(pa, pb)
    assert not np.array_equal(a, c)
    assert env.unwrapped.config.challenge == LEVELS[level]


@pytest.mark.parametrize("none", [None, "none", NONE, {}, {"level": "none"}])
def test_none_is_the_exact_world_episode_for_episode(none):
    plain, pp = _play(MazeEnv(), 3)
    same, ps = _play(MazeEnv(challenge=none), 3)
    np.testing.assert_array_equal(plain, same)
    np.testing.assert_array_equal(pp, ps)
    assert MazeEnv(challenge=none).sim.robot() is not None  # the compiled path stays


BAD = [
    (
        "extreme",
        "challenge='extreme' is not allowed; use a level (none, easy, medium, hard, physics-easy, "
        "physics-medium, physics-hard)",
    ),
    ({"range_noise_mm": -1.0}, "challenge range_noise_mm=-1.0 is not allowed"),
    ({"drop_prob": 1.5}, "drop_prob=1.5 is not allowed; use a probability in [0, 1]"),
    ({"drop_prob": True}, "drop_prob=True is not allowed"),
    ({"slip_turn": float("nan")}, "slip_turn=nan is not allowed"),
    ({"obs_delay": 2.5}, "obs_delay=2.5 is not allowed; use an integer in 0..20"),
    ({"action_delay": 21}, "action_delay=21 is not allowed"),
    ({"stuck_prob": 0.1}, "needs stuck_steps >= 1"),
    ({"drop_action_prob": 0.6, "repeat_action_prob": 0.6}, "add up to more than 1"),
    ({"level": "medium", "noise": 3}, "challenge has no field 'noise'"),
    (7, "challenge=7 is not allowed"),
]


@pytest.mark.parametrize(("value", "said"), BAD, ids=[str(b[0]) for b in BAD])
def test_bad_challenges_are_refused_naming_the_value(value, said):
    with pytest.raises(ConfigError, match=re.escape(said)):
        MazeEnv(challenge=value)


def test_a_challenge_is_for_discrete_actions():
    with pytest.raises(ConfigError, match="action_type='continuous'"):
        MazeEnv(challenge="easy", action_type="continuous")


@pytest.mark.parametrize("level", ["medium", "hard"])
def test_the_native_vector_env_draws_each_sub_envs_noise_as_its_single_env(level):
    n, steps = 3, 120
    vec = gym.make_vec("soda_bench/TMaze-v0", num_envs=n, challenge=level, max_episode_steps=50)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, size=(steps, n))
    obs, _ = vec.reset(seed=7)
    seen = [obs.copy()]
    for a in actions:
        obs, *_ = vec.step(a)
        seen.append(obs.copy())
    for i in range(n):  # sub-env i is the single env seeded 7 + i, autoresets included
        env = gym.make("soda_bench/TMaze-v0", challenge=level, max_episode_steps=50)
        o, _ = env.reset(seed=7 + i)
        mine, done = [o.copy()], False
        for a in actions[:, i]:
            if done:  # next-step autoreset: the action is ignored, the reset scan returned
                o, _ = env.reset()
                done = False
            else:
                o, _, term, trunc, _ = env.step(int(a))
                done = term or trunc
            mine.append(o.copy())
        np.testing.assert_array_equal(np.array(seen)[:, i], np.array(mine))
    vec.close()


def test_a_table_starts_from_its_level():
    spec = challenge_spec({"level": "medium", "obs_delay": 2})
    assert spec == replace(LEVELS["medium"], obs_delay=2) and spec.level is None
    assert "obs_delay=2" in spec.describe() and LEVELS["hard"].describe() == "hard"


# ------------------------------------------------------------------ each effect on its own
def _env(**fields):
    return MazeEnv(challenge=ChallengeSpec(**fields))


def _truth(env):
    return env.sim.true_ranges.copy()


def test_range_noise_is_gaussian_of_its_sigma_before_the_rounding():
    env = _env(range_noise_mm=20.0)
    diffs = []
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        raw = env.sim.raw_ranges
        inside = raw < 7.9  # the clip at 8 m would bias the far beams
        diffs.append((obs.astype(np.float64) - raw)[inside])
    d = np.concatenate(diffs)
    assert abs(d.mean()) < 0.002
    # 20 mm of noise plus the 10 mm rounding's uniform error (sd 10 / sqrt(12) mm)
    assert d.std() == pytest.approx(np.hypot(0.020, 0.01 / np.sqrt(12)), rel=0.05)
    assert np.all(np.abs(np.rint(obs * 100) - obs * 100) < 1e-3)  # still read at 10 mm


def test_dropped_beams_read_the_maximum_range_at_their_rate():
    env = _env(drop_prob=0.1)
    obs, _ = env.reset(seed=0)
    dropped = []
    for _ in range(50):
        obs, *_ = env.step(2)
        truth = _truth(env)
        dropped.append((obs == np.float32(8.0)) & (truth < 8.0))
    rate = np.mean(dropped)
    assert rate == pytest.approx(0.1 * np.mean(_truth(env) < 8.0), abs=0.02)


def test_a_stuck_beam_repeats_its_reading_for_its_steps():
    env = _env(stuck_prob=0.05, stuck_steps=4)
    env.reset(seed=1)
    held_runs = 0
    prev = env.sim.ranges.copy()
    for _ in range(60):
        obs, *_ = env.step(0 if _ % 7 else 2)
        truth = _truth(env)
        held_runs += int(np.sum((obs == prev) & (obs != truth)))
        prev = obs.copy()
    assert held_runs > 20


def test_slip_moves_the_robot_off_the_lattice_by_its_spread():
    env = _env(slip_drive=0.1, slip_turn=0.1)
    env.reset(seed=2)
    drives, turns = [], []
    for a in [0] * 20 + [2] * 20:
        x0, y0, th0 = env.sim.pose
        env.step(a)
        x, y, th = env.sim.pose
        if a == 0:
            drives.append(np.hypot(x - x0, y - y0) / DRIVE_STEP)
        else:
            turns.append(((th - th0 + np.pi) % (2 * np.pi) - np.pi) / TURN_STEP)
    for scale in (drives, turns):
        assert np.mean(scale) == pytest.approx(1.0, abs=0.06)
        assert 0.05 < np.std(scale) < 0.15


def test_slipped_poses_read_the_same_scans_with_either_caster():
    spec = ChallengeSpec(slip_drive=0.1, slip_turn=0.1)
    analytic = MazeEnv(challenge=spec)
    reference = MazeEnv(challenge=spec, scan="mujoco")
    route = ROUTE * 2
    a, pa = _play(analytic, 7, route)
    b, pb = _play(reference, 7, route)
    np.testing.assert_allclose(pa, pb, atol=1e-9)
    differ = np.abs(a - b) > 0.0101  # beam for beam, at most a 10 mm rounding tie apart
    assert differ.sum() == 0


def test_lost_and_repeated_commands():
    env = _env(drop_action_prob=0.3)
    env.reset(seed=0)
    still = 0
    for _ in range(100):
        before = env.sim.pose
        env.step(0 if _ % 2 else 2)
        still += env.sim.pose == before
    assert 18 <= still <= 42  # about 30 of 100 (a collision would also stand: none here)
    env = _env(repeat_action_prob=1.0)  # every command after the first is the first again
    env.reset(seed=0)
    env.step(2)
    th = env.sim.pose[2]
    env.step(3)  # right, but the robot repeats left
    assert env.sim.pose[2] == pytest.approx(th + TURN_STEP)


@pytest.mark.parametrize("level", ["medium", "hard"])
def test_a_pickled_or_restored_sim_goes_on_with_the_same_noise(level):
    """MazeSim steps its challenge through one packed buffer (soda_bench.noise.pack_noise);
    its Noise is views of it: a copy by pickle, or a state restored into another sim, goes on
    reading exactly what the original reads (the delay lines, stuck beams and generator
    travel with it)."""
    import pickle

    from soda_bench.envs.core import MazeSim

    sim = MazeSim(MazeConfig(challenge=level))
    sim.reset(np.random.default_rng(3))
    for a in [0, 2, 0, 3, 0, 0, 1, 2] * 3:
        sim.step(a)
    twin = pickle.loads(pickle.dumps(sim))
    other = MazeSim(MazeConfig(challenge=level))
    other.restore_state(sim.state())
    for _ in range(2):  # then a new episode: its noise seeded afresh, in each
        for a in [0, 0, 2, 0, 3, 3, 0, 1] * 5:
            want = sim.step(a), sim.ranges.tolist(), sim.pose
            for copy in (twin, other):
                assert (copy.step(a), copy.ranges.tolist(), copy.pose) == want
        for s in (sim, twin, other):
            s.reset(np.random.default_rng(5))


def test_observation_and_action_delays():
    exact = MazeEnv()
    truth, poses = _play(exact, 0)
    late, lposes = _play(_env(obs_delay=2), 0)
    np.testing.assert_array_equal(late[2:], truth[:-2])  # the scan of two steps ago
    np.testing.assert_array_equal(late[:3], [truth[0]] * 3)
    np.testing.assert_array_equal(lposes, poses)  # the robot itself is not delayed
    slow, sposes = _play(_env(action_delay=3), 0)
    np.testing.assert_array_equal(sposes[:4], [poses[0]] * 4)  # stands for 3 steps
    np.testing.assert_array_equal(sposes[3:], poses[:-3])


def test_the_start_noise_is_the_larger_of_the_envs_and_the_challenges():
    starts = {MazeEnv(challenge="hard").reset(seed=s)[1]["pose"][0] for s in range(20)}
    assert len(starts) == 20
    env = MazeEnv(challenge="hard", start_position_noise=0.5)
    xs = [env.reset(seed=s)[1]["pose"][0] for s in range(50)]
    assert max(xs) - min(xs) > 0.2  # the env's own 0.5 m, not the level's 5 cm


# ------------------------------------------------------------------ SODA under the challenge
@pytest.fixture(scope="module")
def features():
    gng = train_gng(ScanEnv(), gng_config("literal", lam=400), steps=8_000, seed=3)
    return FeatureMap(gng.W)


def _episodes(agent, n):
    out = []
    for _ in range(n):
        stats, _ = agent.run_episode()
        d = asdict(stats)
        d.pop("wall_time")
        out.append(d)
    return out


@pytest.mark.parametrize("condition", ["A0", "A1"])
def test_soda_runs_under_the_challenge_and_a_resumed_agent_plays_the_same_episodes(
    features, condition
):
    def env():
        return ScanEnv(MazeConfig(challenge="medium"), max_episode_steps=400)

    straight = SodaAgent(env(), features, condition=condition, seed=11)
    assert straight.env.kernel() is not None  # the compiled path, noise and all
    whole = _episodes(straight, 4)
    first = SodaAgent(env(), features, condition=condition, seed=11)
    head = _episodes(first, 2)
    state = first.state_dict()
    resumed = SodaAgent(env(), features, condition=condition, seed=11)
    resumed.load_state_dict(state)
    assert head + _episodes(resumed, 2) == whole
    np.testing.assert_array_equal(resumed.Q, straight.Q)  # and learned the same
    exact = SodaAgent(ScanEnv(max_episode_steps=400), features, condition=condition, seed=11)
    _episodes(exact, 4)
    assert not np.array_equal(exact.Q, straight.Q)  # the noise changed what it learned


@pytest.mark.parametrize("level", ["easy", "medium", "hard"])
@pytest.mark.parametrize("condition", ["A0", "A1", "A2", "A1A0"])
def test_compiled_and_reference_agents_play_the_same_noisy_episodes(features, condition, level):
    """The compiled loops draw the challenge from the same compiled code, in the same order,
    as the reference agent stepping the env: the same episodes and the same learning."""
    from soda_bench.agents.learned_hc import LearnedHCConfig

    kwargs = {}
    if condition == "A2":
        kwargs["learned_hc"] = LearnedHCConfig(policy="replay", finish="probe")
    runs = []
    for compiled in (True, False):
        env = ScanEnv(MazeConfig(challenge=level), max_episode_steps=600)
        agent = SodaAgent(env, features, condition=condition, seed=5, compiled=compiled, **kwargs)
        runs.append((_episodes(agent, 3), agent.Q.copy(), env.sim.pose))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2]


@pytest.mark.parametrize("rule", ["steepest", "first_choice"])
@pytest.mark.parametrize("condition", ["A1", "A1A0"])
def test_a_climb_with_a_margin_is_the_same_compiled_and_reference(features, condition, rule):
    from soda_bench.agents.options import OptionConfig

    runs = []
    for compiled in (True, False):
        env = ScanEnv(MazeConfig(challenge="medium"), max_episode_steps=600)
        agent = SodaAgent(
            env, features, condition=condition, seed=5, compiled=compiled,
            options=OptionConfig(hc_margin=0.005, hc_rule=rule),
        )  # fmt: skip
        runs.append((_episodes(agent, 3), agent.Q.copy(), env.sim.pose))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2]


def test_the_dm_control_task_has_the_same_challenge_seeded_by_its_random():
    from soda_bench.envs import dmc

    def play(random):
        env = dmc.load("tmaze", "navigate", task_kwargs={"random": random, "challenge": "medium"})
        obs = [env.reset().observation["ranges"]]
        for a in ROUTE:
            obs.append(env.step(a).observation["ranges"])
        return np.array(obs)

    np.testing.assert_array_equal(play(4), play(4))
    assert not np.array_equal(play(4), play(5))
    exact = dmc.load("tmaze", "navigate", task_kwargs={"random": 4})
    assert not np.array_equal(play(4)[0], exact.reset().observation["ranges"])


def test_a2s_tolerant_recall_takes_the_nearest_remembered_start_within_its_tolerance():
    from soda_bench.agents.learned_hc import Climber

    c = Climber()
    base = np.full(180, 2000.0)  # mm, as the runner's scans
    for k, shift in enumerate((0.0, 40.0, 100.0)):
        c.remember(base + shift, [k], memory=4)
    assert c.recall(base + 35.0) is None  # exact only
    assert c.recall(base + 35.0, tolerance=10.0) == [1]  # 5 mm RMS from the 40 mm start
    assert c.recall(base + 65.0, tolerance=10.0) is None  # 25 mm from the nearest
    assert c.recall(base + 65.0, tolerance=40.0) == [1]  # the nearer of two within 40 mm
    c.remember(base + 2.0, [9], memory=4, tolerance=5.0)  # replaces the climb it recalls
    assert len(c.starts) == 3 and c.recall(base, tolerance=5.0) == [9]


def test_a2s_tolerant_recall_leaves_out_the_beams_a_scan_reads_at_the_cap():
    """A dropout reads the cap (8 m): a start whose only difference is a few dropped beams is
    recalled, and the distance is the RMS over the beams both read short of it."""
    from soda_bench.agents.features import nearest_within
    from soda_bench.agents.learned_hc import Climber

    base = np.full(180, 2000.0)
    c = Climber()
    c.remember(base, [7], memory=4)
    dropped = base.copy()
    dropped[[3, 50, 120]] = 8000.0  # three dropouts: 2.7 m RMS over all 180 beams
    assert c.recall(dropped, tolerance=1.0) == [7]
    assert c.recall(dropped + 30.0, tolerance=29.0) is None  # 30 mm over the other 177
    assert c.recall(dropped + 30.0, tolerance=30.0) == [7]
    # A beam at the cap in the remembered start is left out too; a row with no beam both
    # read short of the cap matches nothing.
    starts = np.stack([np.full(180, 8.0), base / 1000.0]).astype(np.float32)
    scan = (dropped / 1000.0).astype(np.float32)
    assert nearest_within(starts, 2, scan, 1.0) == 1
    assert nearest_within(starts[:1], 1, scan, 1e12) == -1


def test_a2_recall_measures_the_sensors_spread_without_its_dropouts(features):
    """The measurement behind docs/agent.md's "A2 under the real-world challenge": two
    readings of one pose are metres apart over all beams at `medium` (its dropouts) and about
    the range noise apart (15 mm a reading, so ~21 mm between two) over the beams both read
    short of the cap; the watched A2 plays and counts its climbs."""
    from soda_bench.agents.learned_hc import LearnedHCConfig
    from soda_bench.measure import a2_recall

    every, short = a2_recall.rms(
        np.array([2000.0, 3000.0, 8000.0]), np.array([2010.0, 8000.0, 8000.0])
    )
    assert every == pytest.approx(np.sqrt((100.0 + 25e6) / 3)) and short == pytest.approx(10.0)
    every, short = a2_recall.sensor_spread("medium", pairs=50)
    assert every > 200.0 and 15.0 < short < 30.0
    hc = LearnedHCConfig(policy="replay", finish="probe", learned_window=1, learned_level=0.0)
    row = a2_recall.play(features, "medium", 2, hc, watch=True)
    assert row["probe"] > 0 and row["distances"].shape[1] == 2


def test_challenge_options_counts_the_options_ends_per_state_and_option():
    """docs/robustness.md's options table: TF's ends by reason, the capped climbs, and the
    share of a (state, option) pair's ends in its most frequent next state (pairs taken at
    least 5 times), from the decisions A1 records."""
    from soda_bench.measure.challenge_options import MIN_TAKEN, summarise

    def d(s, o, nxt, tf="winner_changed", reason="converged", tau=10, tf_tau=4, gng=0):
        return {"state": s, "option": o, "next_state": nxt, "tf_reason": tf, "reason": reason,
                "tau": tau, "tf_tau": tf_tau, "gng": gng}  # fmt: skip

    ds = [d(1, 0, 2)] * 3 + [d(1, 0, 3)] * 2 + [d(4, 1, 4, tf="collision", reason="hc_cap")] * 4
    r = summarise([50], ds)
    assert MIN_TAKEN == 5 and r["pairs"] == 1 and r["modal_end"] == pytest.approx(3 / 5)
    assert r["tf_winner"] == pytest.approx(5 / 9) and r["tf_collision"] == pytest.approx(4 / 9)
    assert r["hc_cap"] == pytest.approx(4 / 9) and r["same_state"] == pytest.approx(4 / 9)
    assert r["hc_steps"] == 6 and r["states"] == 2 and r["units"] == 50


@pytest.mark.parametrize("level", ["medium", "hard"])
def test_a2_with_a_tolerant_recall_is_the_same_compiled_and_reference(features, level):
    from soda_bench.agents.learned_hc import LearnedHCConfig

    hc = LearnedHCConfig(policy="replay", finish="probe", tolerance=40.0)
    runs = []
    for compiled in (True, False):
        env = ScanEnv(MazeConfig(challenge=level), max_episode_steps=800)
        agent = SodaAgent(env, features, condition="A2", seed=2, compiled=compiled, learned_hc=hc)
        runs.append((_episodes(agent, 4), agent.Q.copy()))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("level", ["easy", "medium", "hard"])
def test_a_physics_level_is_its_levels_sensor_and_commands_on_a_perturbed_robot(level):
    """physics-LEVEL: LEVEL's noise, delays and start without the command slip (a physics
    robot slips for itself), and a robot perturbed per episode; refused in the kinematic
    world, and run in physics (each episode's robot drawn from its seed)."""
    from soda_bench.envs.challenge import PERTURBED

    spec, base = LEVELS[f"physics-{level}"], LEVELS[level]
    assert spec.level == f"physics-{level}" and spec.perturbs and not base.perturbs
    assert replace(spec, slip_drive=base.slip_drive, slip_turn=base.slip_turn, **{
        name: 0.0 for name in PERTURBED}, perturb=base.perturb) == base  # fmt: skip
    assert all(0 < getattr(spec, name) <= 0.5 for name in PERTURBED)
    with pytest.raises(ValueError, match="not allowed with dynamics='kinematic'"):
        MazeConfig(challenge=f"physics-{level}")
    from soda_bench.envs.core import MazeSim

    sim = MazeSim(MazeConfig(dynamics="physics", physics_drive="geared", challenge=spec))
    sim.reset(np.random.default_rng(0))
    first = dict(sim._factors)
    sim.reset(np.random.default_rng(1))
    assert sim._factors != first and all(abs(v - 1) <= 0.5 for v in first.values())
