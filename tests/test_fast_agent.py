"""The compiled agent loops against the readable Python agent: same options, same learning."""

from dataclasses import asdict

import numpy as np
import pytest

from soda_bench.agents import FeatureMap, SodaAgent, gng_config, train_gng
from soda_bench.agents.fast import CompiledLoops
from soda_bench.agents.options import OptionConfig, OptionRunner
from soda_bench.agents.rng import TieRng, draw_index
from soda_bench.agents.sarsa import SarsaConfig
from soda_bench.envs.config import MazeConfig
from soda_bench.envs.scan_env import ScanEnv


@pytest.fixture(scope="module")
def features():
    gng = train_gng(ScanEnv(), gng_config("literal", lam=400), steps=16_000, seed=3)
    assert gng.n_units > 20
    return FeatureMap(gng.W)


def _stats(st):
    d = asdict(st)
    d.pop("wall_time")
    return d


@pytest.mark.parametrize(
    ("condition", "sarsa", "options", "max_steps"),
    [
        ("A1", SarsaConfig(), OptionConfig(), 3000),
        ("A0", SarsaConfig(), OptionConfig(), 1500),
        ("A1", SarsaConfig(gamma=0.97, lam=0.8), OptionConfig(tf_max_steps=7, hc_max_steps=9), 800),
        ("A0", SarsaConfig(gamma=0.97, truncation_is_terminal=True), OptionConfig(), 700),
        ("A1", SarsaConfig(), OptionConfig(initial_hill_climb=True), 2000),
        ("A0", SarsaConfig(), OptionConfig(initial_hill_climb=True, hc_max_steps=30), 600),
        ("A1", SarsaConfig(), OptionConfig(hc_margin=0.005), 3000),
        ("A0", SarsaConfig(), OptionConfig(initial_hill_climb=True, hc_margin=0.02), 600),
        ("A1", SarsaConfig(), OptionConfig(hc_rule="first_choice"), 3000),
        ("A1", SarsaConfig(), OptionConfig(hc_rule="first_choice", hc_margin=0.005), 2000),
        ("A1", SarsaConfig(), OptionConfig(hc_rule="first_choice", hc_max_steps=9), 800),
        ("A0", SarsaConfig(), OptionConfig(initial_hill_climb=True, hc_rule="first_choice"), 600),
    ],
)
def test_compiled_episodes_equal_the_python_agent(features, condition, sarsa, options, max_steps):
    agents = [
        SodaAgent(
            ScanEnv(max_episode_steps=max_steps),
            features,
            condition=condition,
            sarsa=sarsa,
            options=options,
            seed=11,
            compiled=compiled,
        )
        for compiled in (True, False)
    ]
    fast, ref = agents
    for _ in range(4):
        a, b = fast.run_episode()[0], ref.run_episode()[0]
        assert _stats(a) == _stats(b)
        assert np.array_equal(fast.Q, ref.Q)
        assert np.array_equal(fast.learner.e, ref.learner.e)
        assert fast.learner._last_tau == ref.learner._last_tau
        assert fast.learner.rng.get_state() == ref.learner.rng.get_state()
        assert fast.env.pose == ref.env.pose and fast.env.steps == ref.env.steps
        assert np.array_equal(fast.runner.x, ref.runner.x)
    assert fast.Q.any()  # it learned something, so the comparison compared something


def test_compiled_options_equal_the_python_options(features):
    """Option by option from many states: the same τ, ρ, reasons, winner, pose and scan."""
    cfg = OptionConfig(tf_max_steps=60, hc_max_steps=80)
    envs = [ScanEnv(max_episode_steps=4000) for _ in range(2)]
    for env in envs:
        env.reset()
    runner = OptionRunner(envs[1], features, config=cfg)
    runner.x = envs[1].sim.ranges.astype(np.float64) * 1000.0
    loops = CompiledLoops(envs[0].kernel(), features.Wt, half_z=2.0, config=cfg, gamma=1.0)
    loops.load_scan()
    rng = np.random.default_rng(0)
    reasons = set()
    for _ in range(60):
        k = int(rng.integers(-1, 4))
        res_fast = loops.option(k, envs[0].steps, envs[0].max_episode_steps)
        envs[0].advance(res_fast.tau)
        res_ref = runner.option(k) if k >= 0 else runner.hill_climb()
        for field in ("tau", "rho", "collisions", "reason", "tf_reason", "winner"):
            assert getattr(res_fast, field) == getattr(res_ref, field), field
        assert (res_fast.terminated, res_fast.truncated) == (res_ref.terminated, res_ref.truncated)
        assert envs[0].pose == envs[1].pose
        assert np.array_equal(envs[0].sim.ranges, envs[1].sim.ranges)
        assert np.array_equal(loops.x, runner.x)
        reasons |= {res_ref.reason, res_ref.tf_reason}
        if res_ref.episode_over:
            break
    assert {"converged", "winner_changed"} <= reasons


def test_compiled_path_is_used_only_where_it_applies(features):
    env = ScanEnv(max_episode_steps=200)
    agent = SodaAgent(env, features, condition="A0", seed=0)
    _, trace = agent.run_episode(record=True)  # recorded episodes run the Python agent
    assert trace is not None and len(trace.actions) == 200
    mujoco_env = ScanEnv(MazeConfig(scan="mujoco"), max_episode_steps=200)
    assert mujoco_env.kernel() is None  # the reference caster: no compiled world
    stats, _ = SodaAgent(mujoco_env, features, condition="A0", seed=0).run_episode()
    assert stats.steps == 200


def test_the_tie_breaking_stream_is_uniform_seeded_and_checkpointable():
    a, b = TieRng([5, 1]), TieRng([5, 1])
    draws = [a.integers(4) for _ in range(4000)]
    assert draws == [b.integers(4) for _ in range(4000)]
    assert np.bincount(draws, minlength=4).min() > 900
    state = a.get_state()
    after = [a.integers(3) for _ in range(10)]
    c = TieRng(0)
    c.set_state(state)
    assert [draw_index(c.state, 3) for _ in range(10)] == after
    assert TieRng([6, 1]).get_state() != TieRng([5, 1]).get_state()
    with pytest.raises(ValueError, match="tie-breaking RNG state"):
        c.set_state({"bit_generator": "PCG64"})


@pytest.mark.parametrize(("n", "dim"), [(1, 3), (7, 5), (49, 180), (50, 181)])
def test_distances_are_the_plain_in_order_sums(n, dim):
    from soda_bench.agents.features import sq_distances

    rng = np.random.default_rng(n)
    W = rng.uniform(0, 8000, (n, dim))
    x = rng.uniform(0, 8000, dim)
    out = np.empty(n)
    sq_distances(np.ascontiguousarray(W.T), x, out)
    for j in range(n):
        total = 0.0
        for i in range(dim):
            total += (x[i] - W[j, i]) ** 2
        assert out[j] == total
    sq_distances(np.ascontiguousarray(W.T), W[n // 2].copy(), out)
    assert out[n // 2] == 0.0


@pytest.mark.parametrize("condition", ["A0", "A1"])
def test_the_pose_cache_hits_and_clears_without_changing_anything(features, condition):
    from soda_bench.agents.fast import new_pose_cache

    fast, ref = (
        SodaAgent(ScanEnv(max_episode_steps=900), features, condition=condition, seed=4, compiled=c)
        for c in (True, False)
    )
    fast.run_episode(), ref.run_episode()
    fast._loops.cache = new_pose_cache(features.n_units, 64)  # clears every 32 new poses
    for _ in range(3):
        assert _stats(fast.run_episode()[0]) == _stats(ref.run_episode()[0])
        assert np.array_equal(fast.Q, ref.Q)
        assert np.array_equal(fast.env.sim.ranges, ref.env.sim.ranges)
        assert np.array_equal(fast.runner.x, ref.runner.x)
    assert 0 < fast._loops.cache[3][0] <= 32
    with pytest.raises(ValueError, match="power of two"):
        new_pose_cache(3, 100)


@pytest.mark.parametrize("margin", [0.0, 0.005])
def test_a_first_choice_climb_keeps_only_measured_rises_where_probes_do_not_come_back(
    features, margin
):
    """Under the challenge a probe's reverse does not return the reading: every probe the
    climb keeps (not reversed) beat the last kept reading by more than the margin, every
    probe it reversed did not, and each climb converges."""
    from soda_bench.agents.options import CONVERGED, OptionResult
    from soda_bench.protocol import REVERSE

    env = ScanEnv(MazeConfig(challenge="medium"), max_episode_steps=100_000)
    runner = OptionRunner(
        env, features, config=OptionConfig(hc_rule="first_choice", hc_margin=margin)
    )
    steps, ds = [], [0]
    act = OptionRunner.act

    def logged(a, out):
        tr = act(runner, a, out)
        steps.append((a, bool(tr.collided), features.activation(runner.x, ds[0])))
        return tr

    runner.act = logged
    runner.reset(seed=0)
    rng = np.random.default_rng(1)
    kept_moves = 0
    for _ in range(25):
        for a in rng.integers(0, 4, 6):  # somewhere else
            runner.act(int(a), OptionResult())
        ds[0] = runner.winner()
        kept = features.activation(runner.x, ds[0])
        steps.clear()
        assert runner.hill_climb().reason == CONVERGED
        i = 0
        while i < len(steps):
            a, hit, now = steps[i]
            if hit:
                i += 1
            elif i + 1 < len(steps) and steps[i + 1][0] == REVERSE[a]:
                assert now <= kept + margin  # reversed: no rise
                i += 2
            else:
                assert now > kept + margin  # kept: a measured rise
                kept, i, kept_moves = now, i + 1, kept_moves + 1
    assert kept_moves > 10  # the climbs climbed, so the check checked something
