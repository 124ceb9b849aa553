"""The paper's future-work learners: learned hill-climbing (A2) and A0 bootstrapped from A1
(A1A0): their parts, their checkpoints, their compiled and reference paths, the runner."""

import numpy as np
import pytest
from experiment_helpers import rows, tiny

from soda_bench.agents.bootstrap import A0, DEMO, BootstrapConfig, net_route
from soda_bench.agents.features import FeatureMap
from soda_bench.agents.learned_hc import LearnedHCConfig
from soda_bench.agents.soda import SodaAgent
from soda_bench.envs.config import MazeConfig
from soda_bench.envs.scan_env import ScanEnv
from soda_bench.experiments.analysis.report import plot
from soda_bench.experiments.records import runs
from soda_bench.experiments.running.runner import reproduce
from soda_bench.protocol import BACKWARD, FORWARD, LEFT, RIGHT


def _lattice(actions, width=6):
    """Scans of a toy lattice robot (position 0..width, heading 0..3): moves past the ends
    collide (no move)."""
    x, h = 0, 0
    scans = [np.array([x, h], dtype=float)]
    for a in actions:
        if a == FORWARD and x < width:
            x += 1
        elif a == BACKWARD and x > 0:
            x -= 1
        elif a == LEFT:
            h = (h + 1) % 4
        elif a == RIGHT:
            h = (h - 1) % 4
        scans.append(np.array([x, h], dtype=float))
    return scans


def _replay(actions):
    return _lattice(actions)[-1]


def test_the_net_route_ends_where_the_episode_did_without_probes_collisions_or_loops():
    probe = [LEFT, RIGHT, RIGHT, LEFT, FORWARD, BACKWARD]  # three probes and their reverses
    detour = [FORWARD, LEFT, LEFT, RIGHT, RIGHT, BACKWARD]  # a loop back to where it began
    episode = [BACKWARD, *probe, FORWARD, FORWARD, *detour, FORWARD, *probe, FORWARD] + [
        FORWARD
    ] * 6  # the last ones run into the end: they do not move
    scans = _lattice(episode)
    actions, before = net_route(episode, scans)
    assert actions == [FORWARD] * 4 + [FORWARD] * 2  # straight to the end: 6 steps
    assert np.array_equal(_replay(actions), scans[-1])
    assert all(np.array_equal(b, s) for b, s in zip(before, _lattice(actions)[:-1]))


@pytest.mark.parametrize("seed", range(30))
def test_a_net_route_of_a_random_episode_reaches_the_same_end_and_is_no_longer(seed):
    rng = np.random.default_rng(seed)
    episode = rng.integers(4, size=rng.integers(0, 80)).tolist()
    scans = _lattice(episode)
    actions, before = net_route(episode, scans)
    assert np.array_equal(_replay(actions), scans[-1])
    assert len(actions) <= len(episode)
    keys = [b.tobytes() for b in before]
    assert len(set(keys)) == len(keys)  # no point of the route twice: no loop left


@pytest.fixture(scope="module")
def features():
    from soda_bench.agents.gng import gng_config
    from soda_bench.agents.walk import train_gng

    env = ScanEnv(MazeConfig(layout="short"))
    return FeatureMap(train_gng(env, gng_config("calibrated"), steps=6000, seed=0).W)


# The variants these tests exercise by name (the defaults are the measured best, replay and
# finish=probe, shorten_every=5 and pair_turns=3: tests set what they test).
SMALL_HC = LearnedHCConfig(
    local_scans=60, trust_updates=20, learned_window=5, window=3, misses=2, policy="worth",
    finish="none",
)  # fmt: skip
SMALL_BOOT = BootstrapConfig(
    learned_window=5, demos=2, fallback_window=10, shorten_every=3, pair_turns=0
)


def _agent(condition, features, *, seed=3, compiled=True, **kw):
    env = ScanEnv(MazeConfig(layout="short"), max_episode_steps=300)
    return SodaAgent(
        env,
        features,
        condition=condition,
        seed=seed,
        compiled=compiled,
        learned_hc=SMALL_HC,
        bootstrap=SMALL_BOOT,
        **kw,
    )


def _episodes(agent, n):
    return [
        (s.return_, s.steps, s.decisions, s.success)
        for s, _ in (agent.run_episode() for _ in range(n))
    ]


def test_a1a0_plays_a1_then_hands_over_to_a0_on_the_demonstrated_route(features):
    agent = _agent("A1A0", features)
    eps = _episodes(agent, 40)
    boot = agent.bootstrap
    assert boot.handovers >= 1 and boot.phase in (A0, DEMO, "A1")
    assert boot.route_length >= 10  # the shortest route is 10 steps
    if boot.phase == A0:
        last = eps[-5:]
        assert all(s for *_, s in last)
        assert all(steps == decisions for _, steps, decisions, _ in last)  # A0: a step a decision
    a1 = _episodes(_agent("A1", features), 40)
    best_a0 = min(steps for _, steps, _, success in eps if success)
    best_a1 = min(steps for _, steps, _, success in a1 if success)
    assert best_a0 <= best_a1  # the net route has no probes


def test_cancelling_pairs_leave_the_route_ending_where_it_did():
    from soda_bench.agents.bootstrap import cancelling_pairs

    def end(route):  # a robot on an open plane: a step along its heading, quarter turns
        x, y, h = 0, 0, 0
        for a in route:
            h = (h + (a == LEFT) - (a == RIGHT)) % 4
            d = (a == FORWARD) - (a == BACKWARD)
            x, y = x + d * (1, 0, -1, 0)[h], y + d * (0, 1, 0, -1)[h]
        return x, y, h

    rng = np.random.default_rng(5)
    for _ in range(40):
        route = rng.integers(4, size=rng.integers(2, 40)).tolist()
        pairs = cancelling_pairs(route)
        for i, j in pairs:
            assert {route[i], route[j]} == {FORWARD, BACKWARD}
            shorter = [a for t, a in enumerate(route) if t not in (i, j)]
            assert end(shorter) == end(route), (route, i, j)
        assert [j - i for i, j in pairs] == sorted(j - i for i, j in pairs)  # nearest first
    assert cancelling_pairs([FORWARD, LEFT, BACKWARD]) == []  # another heading: not a pair
    assert cancelling_pairs([FORWARD, LEFT, RIGHT, BACKWARD, FORWARD]) == [(3, 4), (0, 3)]


def test_cancelling_pairs_a_few_turns_apart_come_after_the_exact_ones():
    from soda_bench.agents.bootstrap import BootstrapConfig, cancelling_pairs

    route = [FORWARD, FORWARD, RIGHT, BACKWARD, LEFT, FORWARD, BACKWARD]
    exact = cancelling_pairs(route)
    assert exact == [(5, 6), (1, 6), (0, 6)]
    near = cancelling_pairs(route, max_turns=1)
    assert near[: len(exact)] == exact  # the exact pairs first, in their order
    assert near[len(exact) :] == [(1, 3), (3, 5), (0, 3)]  # then one turn apart, nearest first
    rng = np.random.default_rng(7)
    for _ in range(40):
        r = rng.integers(4, size=rng.integers(2, 40)).tolist()
        turn = np.cumsum([0] + [(a == LEFT) - (a == RIGHT) for a in r])
        for i, j in cancelling_pairs(r, max_turns=2):
            assert {r[i], r[j]} == {FORWARD, BACKWARD} and abs(turn[j] - turn[i]) <= 2
        assert set(cancelling_pairs(r)) <= set(cancelling_pairs(r, max_turns=2))
    with pytest.raises(ValueError, match="pair_turns=-1 is not allowed"):
        BootstrapConfig(pair_turns=-1)


def test_with_try_backoff_each_failed_try_doubles_the_wait_for_the_next(features, monkeypatch):
    from dataclasses import replace

    from soda_bench.agents import bootstrap as boot_module

    agent = _agent("A1A0", features)
    boot = agent.bootstrap
    boot.config = replace(SMALL_BOOT, shorten_every=2, try_backoff=True)
    boot.phase = boot_module.A0
    boot.route, boot.tried, boot.a0_episodes = [FORWARD] * 30 + [BACKWARD] * 20, [], 0
    boot.failed_in_a_row, boot.next_try = 0, 2
    tries = []

    def fake(record, trial):  # every try fails; the episode succeeds on the route
        if trial is not None:
            tries.append(boot.a0_episodes)
            boot.tried.append(trial[0])
        return agent._finish_episode(0.0, -1.0, 1, 1, 0, True, False), None

    monkeypatch.setattr(boot, "_a0_episode", fake)
    for _ in range(40):
        boot.run_episode()
    assert tries == [2, 6, 14, 30]  # waits of 4, 8, 16 after 1, 2, 3 failures
    state = boot.state_dict()["meta"]
    assert state["failed_in_a_row"] == 4 and state["next_try"] == 30 + 32


def test_a1a0_tries_a_shorter_route_keeps_it_when_it_works_and_undoes_a_failed_try(features):
    from dataclasses import replace

    env = ScanEnv(MazeConfig(layout="short"), max_episode_steps=300)
    cfg = replace(SMALL_BOOT, shorten_every=1)
    agent = SodaAgent(env, features, condition="A1A0", seed=3, learned_hc=SMALL_HC, bootstrap=cfg)
    boot = agent.bootstrap
    for _ in range(60):
        if boot.phase == A0:
            break
        agent.run_episode()
    assert boot.phase == A0
    route = list(boot.route)
    # Teach a route with a detour (forward, back) in front: the next A0 episode tries it
    # without the detour, reaches the goal, and keeps the shorter route.
    detour = [FORWARD, BACKWARD, *route]
    runner = agent.runner
    runner.reset(seed=0)
    scans = [runner.x]
    for a in detour[:-1]:
        runner.primitive(a)
        scans.append(runner.x)
    boot._teach(detour, scans)
    assert boot.route_length == len(route) + 2
    stats, _ = agent.run_episode()
    assert stats.success and stats.steps <= len(route)
    assert (boot.shortenings, boot.route_length) == (1, stats.steps)
    # A try that does not reach the goal: the pair is not tried again, the robot goes back to
    # the route and along it to the goal, and what the rest of the episode learned is undone.
    before, length = boot.a0.Q.copy(), boot.route_length
    stats, _ = boot._a0_episode(False, ((0, 1), boot.route[:3]))
    assert boot.tried == [(0, 1)] and np.array_equal(boot.a0.Q, before)
    assert stats.success and stats.steps <= 3 + 3 + length


@pytest.mark.parametrize("finish", ["none", "probe"])
def test_a_learned_climb_finished_by_the_papers_climb_ends_where_a_probe_climb_would(
    monkeypatch, finish
):
    from dataclasses import replace

    from soda_bench.agents import learned_hc
    from soda_bench.agents.gng import gng_config
    from soda_bench.agents.walk import train_gng

    # The corridor: its episodes climb often (the short layout's end after a climb or two).
    env = ScanEnv(MazeConfig(layout="corridor"), max_episode_steps=600)
    features = FeatureMap(train_gng(env, gng_config("calibrated"), steps=6000, seed=0).W)

    ends = []
    real = learned_hc.LearnedHillClimbing._learned
    monkeypatch.setattr(
        learned_hc.LearnedHillClimbing,
        "_learned",
        lambda self, *a: ends.append(real(self, *a).reason) or a[1],
    )
    cfg = replace(SMALL_HC, finish=finish, learned_level=0.0)  # learned climbs from episode 5
    # The reference path (the compiled one is held to it below).
    agent = SodaAgent(env, features, condition="A2", seed=3, learned_hc=cfg, compiled=False)
    _episodes(agent, 30)
    assert len(ends) >= 20, agent.climbing.summary()
    if finish == "probe":  # every climb ends as the paper's: converged (or cut off)
        assert set(ends) <= {learned_hc.CONVERGED, learned_hc.HC_CAP, learned_hc.EPISODE_END}
    else:  # where the learned policy quits
        assert learned_hc.LEARNED_QUIT in ends


@pytest.fixture(scope="module")
def corridor_features():
    from soda_bench.agents.gng import gng_config
    from soda_bench.agents.walk import train_gng

    env = ScanEnv(MazeConfig(layout="corridor"), max_episode_steps=600)
    return FeatureMap(train_gng(env, gng_config("calibrated"), steps=6000, seed=0).W)


@pytest.mark.parametrize(
    ("finish", "epsilon", "judge", "policy", "context", "settle", "memory"),
    [
        ("none", 0.0, "peak", "worth", "none", 0, 16),
        ("probe", 0.0, "peak", "worth", "none", 0, 16),
        ("none", 0.05, "peak", "worth", "none", 0, 16),
        ("probe", 0.0, "cost", "worth", "none", 0, 16),
        ("probe", 0.05, "peak", "imitate", "none", 0, 16),
        ("probe", 0.05, "cost", "worth", "last_move", 0, 16),
        ("none", 0.0, "peak", "imitate", "last_move", 0, 16),
        ("probe", 0.05, "cost", "worth", "last_move", 3, 16),
        ("none", 0.05, "peak", "worth", "none", 2, 16),
        ("none", 0.0, "peak", "replay", "none", 0, 16),
        ("probe", 0.05, "cost", "replay", "last_move", 3, 2),
    ],
)
def test_compiled_a2_climbs_as_the_reference_episode_for_episode_and_climber_for_climber(
    corridor_features, finish, epsilon, judge, policy, context, settle, memory
):
    from dataclasses import replace

    # Learned climbs from episode 5 on the corridor, where episodes climb often; settling
    # with give_up=1, so that some climbers settle and others give up.
    cfg = replace(
        SMALL_HC,
        finish=finish,
        epsilon=epsilon,
        judge=judge,
        policy=policy,
        context=context,
        learned_level=0.0,
        settle=settle,
        give_up=1 if settle else 0,
        memory=memory,  # 2: replaying climbers forget
    )
    fast, ref = (
        SodaAgent(
            ScanEnv(MazeConfig(layout="corridor"), max_episode_steps=600),
            corridor_features,
            condition="A2",
            seed=3,
            compiled=compiled,
            learned_hc=cfg,
        )
        for compiled in (True, False)
    )
    for block in range(3):
        assert _episodes(fast, 10) == _episodes(ref, 10)
        # Every climber (local GNG, Q, counts, scans, rings) and both RNG streams, byte for byte.
        assert runs.pack_checkpoint(fast) == runs.pack_checkpoint(ref)
        if block == 1:  # a recorded episode runs the reference on both: the climbers go across
            assert _episodes_recorded(fast) == _episodes_recorded(ref)
    summary = fast.climbing.summary()
    kept = "remembered" if policy == "replay" else "frozen"  # a replaying ds keeps no local GNG
    assert summary[kept] >= 3 and summary["learned_climbs"] >= 20, summary


def test_a_settled_climb_stops_learning_and_one_given_up_climbs_as_the_paper_does(
    corridor_features,
):
    from dataclasses import replace

    cfg = replace(SMALL_HC, learned_level=0.0, settle=2, give_up=1, epsilon=0.05)
    agent = SodaAgent(
        ScanEnv(MazeConfig(layout="corridor"), max_episode_steps=600),
        corridor_features,
        condition="A2",
        seed=3,
        learned_hc=cfg,
    )
    _episodes(agent, 30)
    climbers = agent.climbing.climbers
    settled = {ds: c for ds, c in climbers.items() if c.settled}
    given_up = {ds: c for ds, c in climbers.items() if c.given_up(cfg)}
    assert settled and given_up, agent.climbing.summary()
    before = {ds: (c.Q.copy(), c.learned_climbs) for ds, c in settled.items()}
    learned_before = {ds: (c.learned_climbs, c.probe_climbs) for ds, c in given_up.items()}
    _episodes(agent, 20)
    climbers = agent.climbing.climbers
    for ds, (Q, _) in before.items():
        assert np.array_equal(climbers[ds].Q, Q)  # nothing more learned
        assert climbers[ds].settled and climbers[ds].wait == 0
    assert sum(climbers[ds].learned_climbs > n for ds, (_, n) in before.items()) >= 1
    for ds, (learned, _) in learned_before.items():
        assert climbers[ds].learned_climbs == learned  # only the paper's climbs now
    assert sum(climbers[ds].probe_climbs > p for ds, (_, p) in learned_before.items()) >= 1


def test_a_replaying_climber_recalls_an_exact_start_and_forgets_the_least_recently_used():
    from soda_bench.agents.learned_hc import Climber

    c = Climber()
    a, b, d = (np.full(3, v) for v in (1.0, 2.0, 3.0))
    c.remember(a, [0, 2], 2)
    c.remember(b, [1], 2)
    assert c.recall(a + 1e-12) is None  # the same scan, not a near one
    assert c.recall(a) == [0, 2]  # now the most recently used: b is forgotten next
    c.remember(d, [3, 3, 0], 2)
    assert c.recall(b) is None and c.recall(d) == [3, 3, 0] and c.recall(a) == [0, 2]
    c.remember(a, [2], 2)  # a start remembered again keeps its newest climb
    assert len(c.starts) == 2 and c.recall(a) == [2]


@pytest.fixture(scope="module")
def goal_aside(tmp_path_factory):
    """The corridor with its goal beside the start, where many climbs end at the goal: its
    env and features."""
    from soda_bench.agents.gng import gng_config
    from soda_bench.agents.walk import train_gng
    from soda_bench.envs.loading import load_layout

    text = load_layout("corridor").to_text().replace("goal: 4.0 1.0", "goal: 1.0 1.6")
    assert "goal: 1.0 1.6" in text, text
    path = tmp_path_factory.mktemp("layouts") / "aside.txt"
    path.write_text(text)
    config = MazeConfig(layout=str(path))
    env = ScanEnv(config, max_episode_steps=600)
    return config, FeatureMap(train_gng(env, gng_config("calibrated"), steps=6000, seed=0).W)


@pytest.mark.parametrize(
    ("finish", "judge", "hc_max"),
    [("none", "peak", 500), ("probe", "peak", 500), ("probe", "cost", 40)],
)
def test_a_replayed_climb_ends_where_its_probe_climb_did_in_far_fewer_steps(
    goal_aside, monkeypatch, finish, judge, hc_max
):
    from dataclasses import replace

    from soda_bench.agents import learned_hc
    from soda_bench.agents.options import OptionConfig

    # With finish="probe" the paper's climb would have to move (a miss, judged either way)
    # wherever a replay stopped short of the peak that its probe climb reached; a cap of 40
    # steps cuts many climbs off, whose replays end where the cap did.
    config, features = goal_aside
    cfg = replace(SMALL_HC, policy="replay", finish=finish, judge=judge, learned_level=0.0)
    agent = SodaAgent(
        ScanEnv(config, max_episode_steps=600),
        features,
        condition="A2",
        seed=3,
        learned_hc=cfg,
        options=OptionConfig(hc_max_steps=hc_max),
        compiled=False,
    )
    steps: dict[str, list[int]] = {"_replay": [], "_probe": []}
    ends: dict[bytes, bytes] = {}  # a probe climb's start scan -> its end scan
    reasons = []  # of the replays
    for name in steps:
        real = getattr(learned_hc.LearnedHillClimbing, name)

        def timed(self, runner, out, *a, _real=real, _name=name):
            t, x = out.tau, runner.x.tobytes()
            res = _real(self, runner, out, *a)
            if _name == "_probe":
                ends[x] = runner.x.tobytes()
            else:
                reasons.append((res.reason, res.terminated))
                if not res.episode_over:  # (the step limit may come first)
                    assert runner.x.tobytes() == ends[x]  # where its probe climb ended
            if res.reason != learned_hc.EPISODE_END:
                steps[_name].append(out.tau - t)
            return res

        monkeypatch.setattr(learned_hc.LearnedHillClimbing, name, timed)
    _episodes(agent, 40)
    summary = agent.climbing.summary()
    assert summary["learned_climbs"] >= 20 and summary["remembered"] >= 1, summary
    assert all(c.distrusts == 0 and not any(c.recent) for c in agent.climbing.climbers.values())
    assert np.mean(steps["_replay"]) < 0.3 * np.mean(steps["_probe"]), steps
    # Replays that reached the goal, or (with the short cap) ones whose probe climb was cut.
    ended = (learned_hc.EPISODE_END, True) if hc_max == 500 else (learned_hc.HC_CAP, False)
    assert reasons.count(ended) >= 10, reasons


@pytest.mark.parametrize("hc_max", [500, 40])  # climbs that reach the goal; cut off by the cap
def test_compiled_replaying_climbs_as_the_reference_where_climbs_end_at_the_goal_or_cap(
    goal_aside, hc_max
):
    from dataclasses import replace

    from soda_bench.agents.options import OptionConfig

    config, features = goal_aside
    cfg = replace(SMALL_HC, policy="replay", learned_level=0.0, memory=3)
    fast, ref = (
        SodaAgent(
            ScanEnv(config, max_episode_steps=600),
            features,
            condition="A2",
            seed=3,
            compiled=compiled,
            learned_hc=cfg,
            options=OptionConfig(hc_max_steps=hc_max),
        )
        for compiled in (True, False)
    )
    for _ in range(2):
        assert _episodes(fast, 20) == _episodes(ref, 20)
        assert runs.pack_checkpoint(fast) == runs.pack_checkpoint(ref)
    assert fast.climbing.summary()["learned_climbs"] >= 20


def test_a_replaying_learner_resumed_from_a_checkpoint_continues_as_an_uninterrupted_one(
    goal_aside,
):
    from dataclasses import replace

    config, features = goal_aside
    cfg = replace(SMALL_HC, policy="replay", learned_level=0.0, memory=3)

    def agent():
        env = ScanEnv(config, max_episode_steps=600)
        return SodaAgent(env, features, condition="A2", seed=3, learned_hc=cfg)

    whole = agent()
    first, rest = _episodes(whole, 15), _episodes(whole, 15)
    part = agent()
    assert _episodes(part, 15) == first
    assert part.climbing.summary()["remembered"] >= 3  # the checkpoint carries memories
    again = agent()
    again.load_state_dict(runs.unpack_checkpoint(runs.pack_checkpoint(part)))
    assert _episodes(again, 15) == rest


@pytest.mark.parametrize("fallbacks", [0, 1])
def test_learned_climbs_stop_below_the_fallback_level_and_after_fallbacks_stay_off(
    corridor_features, fallbacks
):
    from soda_bench.agents.learned_hc import LearnedHillClimbing

    cfg = LearnedHCConfig(
        learned_window=4, learned_level=0.75, fallback_level=0.5, fallbacks=fallbacks,
        policy="worth", finish="none",
    )  # fmt: skip
    climbing = LearnedHillClimbing(corridor_features, cfg)
    seen = []
    for success in [1, 0, 1, 1, 0, 0, 0, 1, 1, 1, 1]:
        climbing.episode_ended(bool(success))
        seen.append(climbing.enabled)
    # On at 3 of 4, off below 2 of 4 (the first fall), then on again only without fallbacks.
    on_again = fallbacks == 0
    assert seen == [False, False, False, True, True, True, False, False, False, on_again, on_again]
    assert climbing.fell == 1
    again = LearnedHillClimbing(corridor_features, cfg)
    again.load_state_dict(climbing.state_dict())
    assert (again.fell, again.enabled, again.recent) == (1, on_again, climbing.recent)


def _episodes_recorded(agent):
    s, trace = agent.run_episode(record=True)
    return (s.return_, s.steps, s.decisions, s.success, trace.actions)


def test_learned_climbs_refuse_an_unknown_finish_or_judge():
    with pytest.raises(ValueError, match=r"finish='probes' is not allowed; use one of \('none'"):
        LearnedHCConfig(finish="probes")
    with pytest.raises(ValueError, match=r"judge='steps' is not allowed; use one of \('peak'"):
        LearnedHCConfig(finish="probe", judge="steps")
    with pytest.raises(ValueError, match=r"judge='cost' is not allowed with finish='none'"):
        LearnedHCConfig(judge="cost", finish="none")
    with pytest.raises(ValueError, match=r"context='heading' is not allowed; use one of"):
        LearnedHCConfig(context="heading")
    with pytest.raises(ValueError, match=r"policy='copy' is not allowed; use one of \('worth'"):
        LearnedHCConfig(policy="copy")
    with pytest.raises(ValueError, match=r"settle=-1"):
        LearnedHCConfig(settle=-1)


@pytest.mark.parametrize("condition", ["A2", "A1A0"])
def test_the_compiled_path_gives_the_reference_paths_episodes(features, condition):
    fast = _episodes(_agent(condition, features, compiled=True), 35)
    slow = _episodes(_agent(condition, features, compiled=False), 35)
    assert fast == slow


@pytest.mark.parametrize("condition", ["A2", "A1A0"])
def test_a_checkpointed_learner_continues_as_an_uninterrupted_one(features, condition):
    whole = _agent(condition, features)
    first = _episodes(whole, 32)
    rest = _episodes(whole, 12)
    part = _agent(condition, features)
    assert _episodes(part, 32) == first
    blob = runs.pack_checkpoint(part)
    again = _agent(condition, features)
    again.load_state_dict(runs.unpack_checkpoint(blob))
    assert _episodes(again, 12) == rest


def test_learned_climbs_replace_probes_once_trusted(features):
    agent = _agent("A2", features)
    _episodes(agent, 40)
    summary = agent.climbing.summary()
    assert summary["climbers"] >= 1 and summary["frozen"] >= 1
    assert summary["probe_climbs"] > 0


def test_a_checkpoint_of_another_condition_is_refused(features):
    a1 = _agent("A1", features)
    _episodes(a1, 2)
    state = runs.unpack_checkpoint(runs.pack_checkpoint(a1))
    with pytest.raises(ValueError, match="lacks the state of the A2 learner"):
        _agent("A2", features).load_state_dict(state)
    a2 = _agent("A2", features)
    _episodes(a2, 2)
    with pytest.raises(ValueError, match="has the state of the A1 learner"):
        _agent("A1", features).load_state_dict(runs.unpack_checkpoint(runs.pack_checkpoint(a2)))


def test_every_learner_runs_through_the_runner_and_resumes_from_checkpoints(
    tmp_path, cache, monkeypatch
):
    cfg = tiny(conditions=("A0", "A1", "A2", "A1A0"), layout="short", episodes=12)
    reproduce(cfg, tmp_path / "a", cache_dir=cache, progress=False, outputs=False)
    monkeypatch.setattr(runs, "_KEEP_AGENTS", 0)  # every batch from its checkpoint
    runs._AGENTS.clear()
    reproduce(cfg, tmp_path / "b", cache_dir=cache, progress=False, outputs=False)
    assert rows(tmp_path / "a") == rows(tmp_path / "b")
    assert {r["condition"] for r in rows(tmp_path / "a")} == {"A0", "A1", "A2", "A1A0"}
    # Figure 6 draws each learner's best run, replayed from its checkpoint; A0's none.
    names = {p.name for p in plot(tmp_path / "a")}
    for suffix in ("", "_A2", "_A1A0"):
        assert f"fig6_learned_episode{suffix}.png" in names, suffix
    assert not any("_A0." in n for n in names)
