"""An A0 policy bootstrapped from A1 (the paper's future work, §5, after Smart & Kaelbling
2000; condition ``A1A0``).

A1 learns the task in few episodes but its solutions are long (the probes of hill-climbing,
and routes through distinctive states); A0 can express the optimal route but learns it slowly
or never. This learner plays A1 until A1 has learned, records a few A1 episodes as
demonstrations, and hands control to an A0 learner whose values start from them. Each choice
the paper leaves open is a **[decision]** with its reason in ``docs/agent.md`` ("A0
bootstrapped from A1"):

* *when*: A1 has learned when it has completed ``learned_level`` of ``learned_window``
  consecutive episodes (the project's learned criterion, ``experiments/analysis/learning.py``);
* *demonstrations*: the next ``demos`` A1 episodes, recorded (actions and scans), still
  learning; their primitive actions are reduced to a net route by cancelling every action
  undone by the next one (a probe and its reverse) and every step that did not move (a
  collision: its scan is unchanged): A0 moves are exactly reversible, so the net route ends
  where the demonstration did. The shortest net route is the one taught;
* *the A0 state*: the nearest point of the net route, in scan space (a feature map whose
  prototypes are the route's scans): the coarse GNG's winner holds for long stretches in
  which A0 must act differently (a turn's ten steps); on the route the state is the route's
  own step, off it the step that looks nearest;
* *the A0 values*: tabular SMDP Sarsa(λ) with one-step options (the A0 learner), Q started at
  the route's values: Q(t, a_t) = −(steps left on the route), the other actions of step t
  ``deviation`` below it;
* *exploration then*: ε-greedy with ``epsilon`` (the route's values are what greedy follows;
  ε tries the deviations that can shorten it);
* *fallback*: if A0 completes fewer than ``fallback_level`` of its last ``fallback_window``
  episodes, control goes back to A1 (its Q kept), which records new demonstrations once it
  has learned again;
* *shortening* (``shorten_every`` > 0): every ``shorten_every``-th A0 episode tries the route
  without one cancelling pair (:func:`cancelling_pairs`: a forward step and a backward one at
  the same heading, whose removal leaves the route's end where it was), played open loop; if
  it reaches the goal without a collision it is the new route, taught as the first was, and
  otherwise the pair is not tried again, the robot goes back to the route where the try left
  it (undoing the try's moves since: A0 moves are exactly reversible), the episode goes on
  under the A0 policy, and the A0 values are restored to what they were before it. With
  ``pair_turns`` k > 0 a pair's two steps may also be up to k turns apart in heading: their
  removal then moves the route's end a little sideways, which the goal region may absorb (the
  try says), after the exact pairs of the route have been tried.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..protocol import BACKWARD, FORWARD, LEFT, NUM_ACTIONS, REVERSE, RIGHT
from .checks import check_bool, check_int, check_number
from .episode import EpisodeStats, EpisodeTrace
from .features import FeatureMap
from .options import OptionRunner
from .rng import TieRng
from .sarsa import SarsaConfig, SmdpSarsa


class A1Host(Protocol):
    """What the bootstrap uses of the learner it is part of (a
    :class:`~soda_bench.agents.soda.SodaAgent`): its A1 episodes, its option runner, features and
    learning settings, its episode seeds and count, and its end-of-episode step. An interface,
    so that the bootstrap depends on what it uses and not on the agent module, which imports
    it."""

    runner: OptionRunner
    features: FeatureMap
    sarsa_config: SarsaConfig
    episodes_done: int

    def _run_episode(
        self, condition: str, *, record: bool = False
    ) -> tuple[EpisodeStats, EpisodeTrace | None]: ...

    def episode_seed(self, episode: int) -> int | None: ...

    def _finish_episode(
        self,
        t0: float,
        ret: float,
        steps: int,
        decisions: int,
        collisions: int,
        terminated: bool,
        truncated: bool,
    ) -> EpisodeStats: ...


A1, DEMO, A0 = "A1", "demo", "A0"  # the phases


@dataclass(frozen=True)
class BootstrapConfig:
    """The A1 → A0 bootstrap's settings ([decision]s, docs/agent.md)."""

    learned_window: int = 25
    learned_level: float = 0.9
    demos: int = 3
    epsilon: float = 0.0
    deviation: float = 1.0
    fallback_window: int = 50
    fallback_level: float = 0.5
    shorten_every: int = 5  # A0 episodes between tries of a shorter route (0: never)
    pair_turns: int = 3  # how many turns apart in heading a cancelling pair's steps may be
    # After k failed tries in a row the next waits shorten_every x 2^k A0 episodes (a kept try
    # starts again): tries that keep failing cost less of the late episodes.
    try_backoff: bool = False

    def __post_init__(self) -> None:
        for name in ("learned_window", "demos", "fallback_window"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), lo=1))
        every = check_int("shorten_every", self.shorten_every, lo=0)
        object.__setattr__(self, "shorten_every", every)
        object.__setattr__(self, "pair_turns", check_int("pair_turns", self.pair_turns, lo=0))
        object.__setattr__(self, "try_backoff", check_bool("try_backoff", self.try_backoff))
        for name in ("learned_level", "epsilon", "fallback_level"):
            v = check_number(
                name, getattr(self, name), lo=0.0, hi=1.0, allowed="a number in [0, 1]"
            )
            object.__setattr__(self, name, v)
        d = check_number("deviation", self.deviation, lo=0.0, allowed="a finite number >= 0")
        object.__setattr__(self, "deviation", d)


def net_route(actions: list[int], scans: list[np.ndarray]) -> tuple[list[int], list[np.ndarray]]:
    """The net route of an episode's primitive ``actions`` (``scans``: the scan before each
    action, and the last one after): every step that did not move dropped (a collision: the
    scan is unchanged) and every loop cut: where the robot stands again at a point of the route
    (the same scan: A0 moves are exactly reversible, so a probe and its reverse, or any detour
    back, return to it), the steps since are dropped. Returns the route's actions and the scan
    before each."""
    stack: list[tuple[int, np.ndarray]] = []
    where: dict[bytes, int] = {}  # a scan -> the place on the route it begins
    for t, a in enumerate(actions):
        if np.array_equal(scans[t + 1], scans[t]):
            continue
        key = scans[t].tobytes()
        i = where.get(key)
        if i is not None:  # back at the route's point i: cut the loop from it
            for _, x in stack[i:]:
                del where[x.tobytes()]
            del stack[i:]
        where[key] = len(stack)
        stack.append((a, scans[t]))
    return [a for a, _ in stack], [x for _, x in stack]


def cancelling_pairs(actions: list[int], *, max_turns: int = 0) -> list[tuple[int, int]]:
    """The pairs (i, j), i < j, of a route's forward step and its nearest later backward step
    (or the reverse) at the same heading (as many left as right turns between them): without
    both the route ends where it did, its stretch between them one step over. Nearest pairs
    first (the least change to the route). With ``max_turns`` k > 0, a step's nearest later
    reverse step at most k turns apart in heading pairs with it too (its removal moves the
    route's end sideways); such pairs come after the exact ones, fewest turns first."""
    turn = np.cumsum([0] + [int(a == LEFT) - int(a == RIGHT) for a in actions])
    pairs: dict[tuple[int, int], int] = {}  # a pair: the fewest turns apart it is nearest at
    for i, a in enumerate(actions):
        if a not in (FORWARD, BACKWARD):
            continue
        fewest = max_turns + 1  # the fewest turns apart of a reverse step found yet
        for j in range(i + 1, len(actions)):
            if actions[j] == REVERSE[a] and (k := abs(int(turn[j] - turn[i]))) < fewest:
                pairs[(i, j)] = k  # the nearest reverse step at most k, ..., fewest-1 apart
                fewest = k
                if k == 0:
                    break
    return sorted(pairs, key=lambda p: (pairs[p], p[1] - p[0], p[0]))


@dataclass
class _Demo:
    actions: list[int] = field(default_factory=list)
    scans: list[np.ndarray] = field(default_factory=list)


class A0Bootstrap:
    """The phases of an A1A0 learner (see the module docstring), over its agent (an
    :class:`A1Host`): A1's episodes are the agent's own, A0's are played here."""

    def __init__(self, agent: A1Host, config: BootstrapConfig | None = None,
                 *, rng: TieRng | None = None) -> None:  # fmt: skip
        self.agent = agent
        self.config = config or BootstrapConfig()
        self.rng = rng if rng is not None else TieRng()
        self.phase = A1
        self.recent: list[bool] = []  # the current phase's last successes
        self.demos: list[_Demo] = []
        self.fine: FeatureMap | None = None
        self.a0: SmdpSarsa | None = None
        self.route_length = 0
        self.route: list[int] = []  # the taught route's actions
        self.tried: list[tuple[int, int]] = []  # its cancelling pairs that failed
        self.a0_episodes = 0  # A0 episodes since the route was taught
        self.failed_in_a_row = 0  # failed tries since the last kept one (try_backoff)
        self.next_try = 0  # the A0 episode (of a0_episodes) of the next try (try_backoff)
        self.shortenings = 0  # shorter routes found
        self.handovers = 0  # times control passed to A0
        self.fallbacks = 0  # and back

    # ------------------------------------------------------------------ episodes
    def run_episode(self, *, record: bool = False) -> tuple[EpisodeStats, EpisodeTrace | None]:
        cfg = self.config
        if self.phase == A0:
            self.a0_episodes += 1
            if cfg.try_backoff:
                due = cfg.shorten_every and self.a0_episodes >= self.next_try
            else:
                due = cfg.shorten_every and self.a0_episodes % cfg.shorten_every == 0
            trial = self._candidate() if due else None
            kept = self.shortenings
            stats, trace = self._a0_episode(record, trial)
            if cfg.try_backoff and trial is not None and self.shortenings == kept:
                # It failed: the next try waits twice as long as this one did.
                self.failed_in_a_row += 1
                wait = cfg.shorten_every * 2 ** min(self.failed_in_a_row, 30)
                self.next_try = self.a0_episodes + wait
            self._judge(stats.success, cfg.fallback_window)
            if len(self.recent) >= cfg.fallback_window and (
                sum(self.recent) < cfg.fallback_level * cfg.fallback_window
            ):
                self.phase, self.recent = A1, []
                self.fallbacks += 1
            return stats, trace
        if self.phase == DEMO:
            runner = self.agent.runner
            runner.scan_log = []
            try:
                stats, trace = self.agent._run_episode("A1", record=True)
            finally:
                scans, runner.scan_log = runner.scan_log, None
            if stats.success:
                assert trace is not None  # recorded (record=True)
                self.demos.append(_Demo(list(trace.actions), scans))
            if len(self.demos) >= cfg.demos:
                self._hand_over()
            return stats, trace if record else None
        stats, trace = self.agent._run_episode("A1", record=record)
        self._judge(stats.success, cfg.learned_window)
        if len(self.recent) >= cfg.learned_window and (
            sum(self.recent) >= cfg.learned_level * cfg.learned_window - 1e-9
        ):
            self.phase, self.recent, self.demos = DEMO, [], []
        return stats, trace

    def _judge(self, success: bool, window: int) -> None:
        self.recent = [*self.recent[-(window - 1) :], bool(success)]

    # ------------------------------------------------------------------ hand-over
    def _hand_over(self) -> None:
        """Net route, its states and A0 values from the demonstrations; control to A0."""
        routes = [net_route(d.actions, d.scans) for d in self.demos]
        self._teach(*min(routes, key=lambda r: len(r[0])))
        self.phase, self.recent, self.demos = A0, [], []
        self.handovers += 1

    def _teach(self, actions: list[int], scans: list[np.ndarray]) -> None:
        """The A0 state and values of a route (see the module docstring)."""
        cfg = self.config
        # The A0 state: the nearest point of the route (its scans are the prototypes). On the
        # route the winner is the route's own step, and off it the step nearest in scan.
        self.fine = FeatureMap(np.stack(scans), z=self.agent.features.z)
        a0 = SmdpSarsa(
            self.fine.n_units,
            NUM_ACTIONS,
            self.agent.sarsa_config,
            rng=TieRng([int(self.rng.state[0]), self.handovers]),
        )
        length = len(actions)
        to_go = -(length - np.arange(length, dtype=np.float64))  # steps left on the route
        a0.Q[:] = (to_go - cfg.deviation)[:, None]
        a0.Q[np.arange(length), actions] = to_go
        self.a0 = a0
        self.route_length = length
        self.route, self.tried, self.a0_episodes = list(actions), [], 0
        self.failed_in_a_row, self.next_try = 0, self.config.shorten_every

    def _candidate(self) -> tuple[tuple[int, int], list[int]] | None:
        """The route without its nearest cancelling pair not tried yet, and the pair."""
        for i, j in cancelling_pairs(self.route, max_turns=self.config.pair_turns):
            if (i, j) not in self.tried:
                return (i, j), [a for t, a in enumerate(self.route) if t not in (i, j)]
        return None

    def _a0_episode(
        self, record: bool, trial: tuple[tuple[int, int], list[int]] | None = None
    ) -> tuple[EpisodeStats, EpisodeTrace | None]:
        """A0 over the fine GNG's winner: ε-greedy, learning by Sarsa(λ) every step; with a
        ``trial`` (a pair and the route without it), that route first, open loop."""
        agent, runner, a0, fine = self.agent, self.agent.runner, self.a0, self.fine
        assert a0 is not None and fine is not None  # phase A0: set at the hand-over
        t0 = time.perf_counter()
        runner.reset(seed=agent.episode_seed(agent.episodes_done))
        trace = EpisodeTrace(path=[runner.pose]) if record else None
        steps = collisions = 0
        ret = 0.0
        terminated = truncated = False
        saved = None

        def step(a: int) -> Any:
            """One primitive step, counted (and recorded)."""
            nonlocal steps, ret, collisions, terminated, truncated
            res = runner.primitive(a)
            steps += 1
            ret += res.rho
            collisions += res.collisions
            terminated, truncated = res.terminated, res.truncated
            if trace is not None:
                trace.path += res.poses
                trace.actions += res.actions
            return res

        if trial is not None:
            pair, route = trial
            scans = [runner.x]
            for move in route:
                res = step(move)
                scans.append(runner.x)
                if res.collisions or terminated or truncated:
                    break
            if terminated and not collisions:  # a shorter route: taught as the first was
                self._teach(*net_route(route[:steps], scans))
                self.shortenings += 1
                return agent._finish_episode(
                    t0, ret, steps, steps, collisions, terminated, truncated
                ), trace
            self.tried.append(pair)
            saved = a0.Q.copy()  # what the rest of this episode learns is undone
            # Back to the route where the try left it (step i; the try is the route until
            # then): every move since undone, newest first (A0 moves are exactly reversible;
            # a step that hit a wall did not move). The A0 policy goes on from there.
            tried_steps = route[: len(scans) - 1]
            moved = [not np.array_equal(b, c) for b, c in itertools.pairwise(scans)]
            back = [
                REVERSE[a]
                for a, m in zip(tried_steps[pair[0] :], moved[pair[0] :], strict=True)
                if m
            ]
            for undo in reversed(back):
                if terminated or truncated:
                    break
                step(undo)
        s = fine.winner(runner.x)
        a: int | None = None if terminated or truncated else self._explore(a0.begin_episode(s))
        while a is not None:
            res = step(a)
            s_next = fine.winner(runner.x)
            a = a0.update(
                s,
                a,
                res.rho,
                1,
                s_next,
                terminated=terminated,
                truncated=truncated,
                choose=self._explore,
            )
            s = s_next
        if saved is not None:
            a0.Q[:] = saved
        return agent._finish_episode(
            t0, ret, steps, steps, collisions, terminated, truncated
        ), trace

    def _explore(self, greedy: int) -> int:
        if self.config.epsilon > 0 and self.rng.random() < self.config.epsilon:
            return self.rng.integers(NUM_ACTIONS)
        return greedy

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        meta: dict[str, Any] = {
            "phase": self.phase,
            "recent": self.recent,
            "rng": self.rng.get_state(),
            "route_length": self.route_length,
            "route": self.route,
            "tried": [list(p) for p in self.tried],
            "a0_episodes": self.a0_episodes,
            "shortenings": self.shortenings,
            "handovers": self.handovers,
            "fallbacks": self.fallbacks,
            "demo_actions": [d.actions for d in self.demos],
        }
        if self.config.try_backoff:
            meta["failed_in_a_row"], meta["next_try"] = self.failed_in_a_row, self.next_try
        arrays: dict[str, np.ndarray] = {}
        for k, d in enumerate(self.demos):
            arrays[f"demo_scans_{k}"] = np.stack(d.scans)
        if self.fine is not None:
            assert self.a0 is not None  # set with fine
            arrays["fine_W"] = self.fine.W
            arrays["a0_Q"] = self.a0.Q
            meta["a0_rng"] = self.a0.rng.get_state()
        return {"meta": meta, "arrays": arrays}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        meta, arrays = state["meta"], state["arrays"]
        if meta["phase"] not in (A1, DEMO, A0):
            raise ValueError(f"phase {meta['phase']!r}")
        self.phase = meta["phase"]
        self.recent = [bool(v) for v in meta["recent"]]
        self.rng.set_state(meta["rng"])
        self.route_length = int(meta["route_length"])
        # Checkpoints older than the shortening trials lack these (they never tried any).
        self.route = [int(a) for a in meta.get("route", [])]
        self.tried = [(int(i), int(j)) for i, j in meta.get("tried", [])]
        self.a0_episodes = int(meta.get("a0_episodes", 0))
        self.shortenings = int(meta.get("shortenings", 0))
        self.failed_in_a_row = int(meta.get("failed_in_a_row", 0))
        self.next_try = int(meta.get("next_try", self.config.shorten_every))
        self.handovers = int(meta["handovers"])
        self.fallbacks = int(meta["fallbacks"])
        self.demos = [
            _Demo([int(a) for a in acts], list(np.array(arrays[f"demo_scans_{k}"])))
            for k, acts in enumerate(meta["demo_actions"])
        ]
        self.fine = self.a0 = None
        if "fine_W" in arrays:
            self.fine = FeatureMap(np.array(arrays["fine_W"]), z=self.agent.features.z)
            self.a0 = SmdpSarsa(self.fine.n_units, NUM_ACTIONS, self.agent.sarsa_config)
            self.a0.Q[:] = np.array(arrays["a0_Q"], dtype=np.float64)
            self.a0.rng.set_state(meta["a0_rng"])
        if self.phase == A0 and self.a0 is None:
            raise ValueError("phase A0 without its A0 learner")
