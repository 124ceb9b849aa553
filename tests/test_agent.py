"""Features, control laws, SMDP Sarsa(λ) and the agent, on a scripted world and the T-maze."""

import numpy as np
import pytest
from fakes import LineWorld

from soda_bench.agents.features import FeatureMap
from soda_bench.agents.options import (
    COLLISION,
    CONVERGED,
    EPISODE_END,
    HC_CAP,
    TF_CAP,
    WINNER_CHANGED,
    OptionConfig,
    OptionRunner,
)
from soda_bench.agents.rng import TieRng
from soda_bench.agents.sarsa import SarsaConfig, SmdpSarsa
from soda_bench.agents.soda import SodaAgent

# Two prototypes on the line world, at p = 5 and p = 15 (scans are [p, 0] metres).
PROTOS = np.array([[5000.0, 0.0], [15000.0, 0.0]])


# ---------------------------------------------------------------- features
def test_activations_sum_to_one_and_follow_inverse_distance():
    rng = np.random.default_rng(0)
    W = rng.uniform(0, 8000, (30, 180))
    fm = FeatureMap(W)
    x = rng.uniform(0, 8000, 180)
    f = fm.activations(x)
    assert f.sum() == pytest.approx(1.0) and np.all(f > 0)
    d = np.linalg.norm(W - x, axis=1)
    expected = d**-4 / np.sum(d**-4)
    assert np.allclose(f, expected, rtol=1e-9)
    assert fm.winner(x) == int(np.argmin(d)) == int(np.argmax(f))


def test_an_exact_match_gets_activation_one():
    fm = FeatureMap(PROTOS)
    f = fm.activations(PROTOS[1].copy())
    assert f.tolist() == [0.0, 1.0]


def test_response_exponent_focuses_activation():
    W = np.array([[0.0], [10.0]])
    x = np.array([4.0])
    assert FeatureMap(W, z=8).activation(x, 0) > FeatureMap(W, z=4).activation(x, 0) > 0.5
    with pytest.raises(ValueError, match="z=0"):
        FeatureMap(W, z=0)


# ---------------------------------------------------------------- control laws
def runner_at(p, goal=None, config=None, gamma=1.0):
    env = LineWorld(start=p, goal=goal)
    r = OptionRunner(env, FeatureMap(PROTOS), gamma=gamma, config=config)
    r.reset()
    return env, r


def test_trajectory_following_ends_on_a_winner_change():
    env, r = runner_at(0)
    out = r.trajectory_follow(0)
    assert out.reason == WINNER_CHANGED
    assert env.p == 11 and out.tau == 11 and out.winner == 1  # p = 10 ties: unit 0 keeps it
    assert out.rho == -11.0 and out.actions == [0] * 11


def test_trajectory_following_stops_on_collision_and_cap():
    env, r = runner_at(2)
    out = r.trajectory_follow(1)
    assert out.reason == COLLISION and env.p == 0 and out.tau == 3 and out.collisions == 1
    assert out.rho == -1 - 1 - 5
    env, r = runner_at(3, config=OptionConfig(tf_max_steps=4))
    out = r.trajectory_follow(2)  # a turn: the winner never changes
    assert out.reason == TF_CAP and out.tau == 4


def test_hill_climbing_ends_where_every_probe_lowers_the_feature():
    env, r = runner_at(11)
    out = r.hill_climb()
    assert out.reason == CONVERGED and env.p == 15  # the prototype itself
    # 4 climbing moves, each after a round of 4 probes + 4 reverses, then a last probe round
    assert out.tau == 4 * 9 + 8
    assert out.actions[:9] == [0, 1, 1, 0, 2, 3, 3, 2, 0]
    # At the end, every probe lowers (or leaves) f_ds.
    fm = FeatureMap(PROTOS)
    here = fm.activation(np.array([15000.0, 0.0]), 1)
    for q in (14, 16):
        assert fm.activation(np.array([q * 1000.0, 0.0]), 1) < here


def test_a_colliding_probe_is_not_reversed():
    env, r = runner_at(20)  # at the far end: a0 collides
    out = r.hill_climb()
    assert out.actions[:3] == [0, 1, 0]  # a0 collided (no reverse), a1 probed and reversed
    assert out.collisions >= 1 and out.reason == CONVERGED and env.p == 15


def test_a_probe_that_reaches_the_goal_ends_the_episode():
    env, r = runner_at(11, goal=12)
    out = r.hill_climb()
    assert out.reason == EPISODE_END and out.terminated and out.tau == 1 and env.p == 12


def test_hill_climbing_cap_never_strands_a_probe():
    # Uncapped from p = 11: four rounds of probe-and-reverse each followed by a climbing a0,
    # then a last round at the prototype (tau 44). The cap is checked before each probe and
    # before each climbing move, so a capped climb stops at the first such point at or past
    # the cap: every probe it made was reversed.
    probes = [0, 1, 1, 0, 2, 3, 3, 2]
    full = [*probes, 0] * 4 + probes
    checks = [9 * r + k for r in range(5) for k in (0, 2, 4, 6, 8)]
    for cap in range(1, 46):
        env, r = runner_at(11, config=OptionConfig(hc_max_steps=cap))
        out = r.hill_climb()
        if cap <= 42:
            tau = min(c for c in checks if c >= cap)
            assert out.reason == HC_CAP and out.tau == tau, cap
        else:  # the last round's probes start before the cap: it converges
            tau = 44
            assert out.reason == CONVERGED and out.tau == tau, cap
        assert out.actions == full[:tau], cap
        # Every probe was reversed: the robot stands where the climbing moves left it.
        assert env.p == 11 + out.actions.count(0) - out.actions.count(1) == 11 + tau // 9


def test_an_a1_option_is_tf_then_hc_and_rho_is_discounted():
    env, r = runner_at(0)
    out = r.option(0)
    assert out.tf_reason == WINNER_CHANGED and out.reason == CONVERGED
    assert env.p == 15 and out.winner == 1 and out.tau == 11 + 4 * 9 + 8
    env, r = runner_at(0, gamma=0.9)
    out = r.trajectory_follow(0)
    assert out.rho == pytest.approx(-sum(0.9**i for i in range(11)))


def test_option_config_validation():
    with pytest.raises(ValueError, match="tf_max_steps=0"):
        OptionConfig(tf_max_steps=0)


# ---------------------------------------------------------------- SMDP Sarsa(λ)
def test_sarsa_updates_by_hand_with_a_multi_step_option():
    cfg = SarsaConfig(lam=0.9, alpha=0.2, gamma=0.9)
    L = SmdpSarsa(2, 2, cfg, rng=TieRng(0))
    # Episode 1: s0 --o1 (ρ = -3, τ = 3)--> s1 --o' (ρ = -1)--> terminal.
    L.begin_episode(0)
    o_next = L.update(0, 1, -3.0, 3, 1)
    assert L.Q[0, 1] == pytest.approx(0.2 * (-3.0 + 0.9**3 * 0.0))
    assert L.e[0, 1] == 1.0
    assert L.update(1, o_next, -1.0, 1, 0, terminated=True) is None
    # δ = -1; the trace of (s0, o1) decayed once by γ^τ λ with τ = 3, its option's duration
    assert L.Q[0, 1] == pytest.approx(-0.6 + 0.2 * -1.0 * 0.9**3 * 0.9)
    assert L.Q[1, o_next] == pytest.approx(-0.2)
    # Episode 2: the greedy choices are now forced: o = 0 at s0, the other option at s1.
    o = L.begin_episode(0)
    assert o == 0 and not L.e.any()
    o1 = L.update(0, 0, -2.0, 2, 1)
    assert o1 == 1 - o_next
    assert L.Q[0, 0] == pytest.approx(0.2 * -2.0)
    # s1 --o1 (ρ = -1, τ = 1)--> s0, bootstrapping from γ^1 Q(s0, 0) = 0.9 * -0.4
    o2 = L.update(1, o1, -1.0, 1, 0)
    delta = -1.0 + 0.9 * -0.4 - 0.0
    assert o2 == 0
    assert L.Q[1, o1] == pytest.approx(0.2 * delta)
    assert L.Q[0, 0] == pytest.approx(-0.4 + 0.2 * delta * 0.9**2 * 0.9)  # τ = 2


def test_truncation_bootstraps_or_is_terminal_by_switch():
    for terminal, expected in ((False, 0.2 * (-1.0 + -5.0)), (True, 0.2 * -1.0)):
        L = SmdpSarsa(2, 1, SarsaConfig(truncation_is_terminal=terminal))
        L.Q[1, 0] = -5.0
        L.begin_episode(0)
        assert L.update(0, 0, -1.0, 1, 1, truncated=True) is None
        assert L.Q[0, 0] == pytest.approx(expected)


def test_greedy_breaks_ties_at_random():
    L = SmdpSarsa(1, 4, rng=TieRng(0))
    picks = {L.greedy(0) for _ in range(100)}
    assert picks == {0, 1, 2, 3}
    L.Q[0, 2] = 1.0
    assert {L.greedy(0) for _ in range(20)} == {2}


def test_sarsa_solves_a_chain():
    n, goal = 12, 11
    L = SmdpSarsa(n, 2, rng=TieRng(0))
    lengths = []
    for _ in range(60):
        s, o, steps = 0, L.begin_episode(0), 0
        while True:
            s2 = min(max(s + (1 if o == 1 else -1), 0), n - 1)
            steps += 1
            if s2 == goal:
                L.update(s, o, 0.0, 1, s2, terminated=True)
                break
            o = L.update(s, o, -1.0, 1, s2)
            s = s2
        lengths.append(steps)
    assert lengths[-1] == goal  # the greedy policy walks straight to the goal
    assert lengths[0] > goal


# ---------------------------------------------------------------- the agent
@pytest.mark.parametrize("condition", ["A0", "A1"])
def test_agent_learns_the_line_world(condition):
    protos = np.array([[float(p) * 1000, 0.0] for p in range(0, 21, 4)])
    env = LineWorld(start=0, goal=18, max_steps=2000)
    agent = SodaAgent(env, FeatureMap(protos), condition=condition, seed=0)
    stats = [agent.run_episode()[0] for _ in range(30)]
    assert all(s.success for s in stats[-5:])
    assert stats[-1].steps < stats[0].steps or stats[0].steps == stats[-1].steps == 18
    if condition == "A0":
        assert stats[-1].steps == 18 and stats[-1].decisions == 18


def test_agent_records_a_consistent_trace_and_is_seeded():
    protos = np.array([[float(p) * 1000, 0.0] for p in range(0, 21, 4)])

    def run(seed):
        agent = SodaAgent(LineWorld(start=0, goal=18), FeatureMap(protos), seed=seed)
        out = [agent.run_episode(record=True) for _ in range(5)]
        return [s for s, _ in out], out[-1][1]

    stats, trace = run(3)
    again, _ = run(3)
    assert [vars(s) | {"wall_time": 0} for s in stats] == [
        vars(s) | {"wall_time": 0} for s in again
    ]
    last = stats[-1]
    assert len(trace.decisions) == last.decisions
    assert sum(d["tau"] for d in trace.decisions) == last.steps == len(trace.actions)
    assert len(trace.path) == last.steps + 1
    assert sum(d["rho"] for d in trace.decisions) == last.return_


def test_bad_condition_is_rejected():
    with pytest.raises(ValueError, match="condition='A3'"):
        SodaAgent(LineWorld(), FeatureMap(PROTOS), condition="A3")


def test_bad_agent_settings_name_the_value():
    with pytest.raises(ValueError, match="seed=-1 is not allowed"):
        SodaAgent(LineWorld(), FeatureMap(PROTOS), seed=-1)
    with pytest.raises(ValueError, match="truncation_is_terminal='no'"):
        SarsaConfig(truncation_is_terminal="no")
    env, r = runner_at(0)
    with pytest.raises(ValueError, match="condition='a1'"):
        r.run("a1", 0)
    with pytest.raises(ValueError, match=r"scans have shape \(2,\).*expect \(3,\)"):
        OptionRunner(LineWorld(), FeatureMap(np.zeros((2, 3)))).reset()


def test_agents_never_import_mujoco():
    import subprocess
    import sys

    code = "import soda_bench.agents, sys; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
