"""Learned hill-climbing (the paper's future work, §5; condition ``A2``).

The paper's hill-climbing (HC) probes every A0 action and reverses it at each climbing step:
85% of a learned A1 solution's primitive steps are probes (docs/agent.md). Its authors propose
learning the climb instead, per distinctive state. Each choice the paper leaves open is a
**[decision]** with its reason in ``docs/agent.md`` ("Learned hill-climbing").

**The learner in use** (the defaults: ``policy="replay"``, ``finish="probe"``; docs/agent.md,
"Which A2 a name gives", has the table that chose it). Per distinctive state ``ds`` (the
winner where trajectory-following ended) a :class:`Climber` remembers its last ``memory``
probe climbs, each as its start scan and its climbing moves (docs/agent.md, "A2 that
remembers its climbs"). Once the agent has learned (``learned_level`` of its last
``learned_window`` episodes; it stops below ``fallback_level``, for good after
``fallbacks`` such falls; both off by default), a climb whose start is one of them (the same
scan; with ``tolerance``, the nearest within that RMS distance) makes those moves and no
probes, and the paper's climb finishes it from where it stops, so that every climb ends
where a probe climb ends, at a point where no A0 move raises ds's activation (the options'
next states, which A1's values were learned on, stay put). In the exact world the replay ends
there itself (its moves are exactly reversible and the world deterministic), in a ninth of
the probe climb's steps. A finished learned climb after which the paper's climb still had to
move is a miss (``judge="peak"``); ``misses`` of the last ``window`` distrust ds's learned
climb for ``retry_after`` probe climbs. Any other start climbs as the paper does and is
remembered (one that reached the goal too, with the probe that reached it, and one the step
cap cut off, marked so). What it learns holds for one start, not a neighbourhood.

**Variants tried and not kept** (each still runs, so every published directory regenerates;
docs/agent.md records what each measured):

* the local policy (``policy="worth"``, the nested RL problem the paper proposes): a small
  *local* GNG as the state, created at ds's first climb, trained on the scans its climbs see
  (``local_scans`` of them, in ``local_passes`` passes), then frozen (a tabular learner needs
  states that stay put); Q[local state, 5] over the four A0 actions and quit (index 4, whose
  value is 0), learned by Q-learning from every primitive step of every climb from ``ds``, the
  paper's probe climbs included (the best exploration data there is). A step's reward is
  ``gain`` × the rise in ds's activation plus the step's own reward (−1, −5 for a collision),
  so climbing pays while the feature rises faster than 1/``gain`` a step. Climbs are the
  paper's until Q has had ``trust_updates`` updates; then the learned policy climbs
  (ε-greedy with ``epsilon``); with ``finish="none"`` a climb that ends more than ``margin``
  below the mean peak of the probe climbs from ds is a miss;
* ``judge="cost"`` (with ``finish="probe"``): a learned climb that took more primitive steps
  than ds's probe climbs take on average (its last 20 that converged) is a miss;
* ``policy="imitate"``: instead of the move worth most, the move the paper's climbs took most
  often from the local state (counted at every climbing move of a probe climb from ds, and
  quit where they converged);
* ``context="last_move"``: the state is the local winner and the climb's last climbing move
  with whether it raised ds's activation (none at a climb's start: 9 contexts a local unit).
  The paper's climbs move the way they moved before four times in five, which 8 local units
  cannot tell apart: a climb's own course can;
* settling (``settle``, ``give_up``): after ``settle`` learned climbs in a row that are not
  misses, ds's learned climb is fixed (its Q stops learning, it no longer explores or is
  judged), and after ``give_up`` distrusts ds climbs as the paper does for good.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..protocol import NUM_ACTIONS, REVERSE
from .checks import check_int, check_number, shown
from .features import FeatureMap, nearest_within
from .gng import EquilibriumGNG, gng_config
from .interface import MM_PER_M
from .options import CONVERGED, EPISODE_END, HC_CAP, OptionResult, OptionRunner
from .rng import TieRng

QUIT = NUM_ACTIONS  # the fifth action of a local climb
LEARNED_QUIT = "learned_quit"  # why a learned climb ended: it chose quit
FINISHES = ("none", "probe")
JUDGES = ("peak", "cost")
POLICIES = ("worth", "imitate", "replay")
CONTEXTS = ("none", "last_move")
# context="last_move": 0 at a climb's start, 1 + a after a move a that raised ds's
# activation, 1 + NUM_ACTIONS + a after one that did not.
N_CONTEXTS = 1 + 2 * NUM_ACTIONS
PROBE_PEAKS = 20  # the probe climbs' last peaks that a learned climb is judged against
# policy="replay": a remembered climb's last entry when the step cap cut it off; its replay
# ends there too, unfinished (a replay costs less than the cap, so it is never cut itself).
CAPPED = -1


MAX_LOCAL_SCANS = 20_000
MAX_LOCAL_PASSES = 100
MAX_LOCAL_UNITS = 1_000
MAX_MEMORY = 1_000
SIZE_BOUND = " (a bound on what one distinctive state's climbs may allocate)"


@dataclass(frozen=True)
class LearnedHCConfig:
    """Learned hill-climbing's settings ([decision]s, docs/agent.md). The defaults are the
    learner the project measured best and kept (docs/agent.md, "Which A2 a name gives"):
    each distinctive state replays its remembered probe climbs and the paper's climb finishes
    every one (``policy="replay"``, ``finish="probe"``). The fields after it are the variants
    tried and not kept; each still runs, so every published directory regenerates."""

    # ---- the learner in use: remembered climbs, finished by the paper's climb
    # How a learned climb picks its moves: "replay", a remembered probe climb's moves from the
    # same start; "worth", the local policy's move worth most where it pays; "imitate", the
    # paper's climbs' most frequent move (or quit) from the local state (the last two: below).
    policy: str = "replay"
    # How a learned climb ends: "probe", the paper's climb goes on from there (see the module
    # docstring); "none", where it stops.
    finish: str = "probe"
    # policy="replay": the probe climbs that ds remembers (the least recently used forgotten).
    memory: int = 16
    # policy="replay": a climb is recalled from a start whose scan is within this RMS distance
    # (mm a beam, over the beams both scans read short of the sensor's cap: a dropout reads the
    # cap) of a remembered start, the nearest; 0: the exact start scan only, which in the exact
    # world repeats bit for bit. Under the real-world challenge no start repeats exactly
    # (docs/agent.md, "A2 under the real-world challenge").
    tolerance: float = 0.0
    # The learned climbs begin once the options above them work: the agent has completed
    # learned_level of its last learned_window episodes (the project's learned criterion);
    # they stop again below fallback_level. Before, every climb is the paper's.
    learned_window: int = 25
    learned_level: float = 0.9
    fallback_level: float = 0.0  # 0: once begun, they go on (each climber judged on its own)
    # After this many falls below fallback_level the learned climbs stay off for good (the
    # agent is A1 from then on); 0: they begin again whenever it completes learned_level.
    fallbacks: int = 0
    # What makes a finished learned climb a miss: "peak", the paper's climb had to move on;
    # "cost", it took more steps than ds's probe climbs (only with finish="probe").
    judge: str = "peak"
    window: int = 5  # learned climbs judged together
    misses: int = 2  # of them, misses that distrust ds's learned climb
    retry_after: int = 5  # probe climbs after a distrust before the learned climb tries again

    # ---- variants tried and not kept (docs/agent.md records what each measured)
    # The local policy (policy="worth" or "imitate"): a local GNG per distinctive state as the
    # state, Q-learned from every step of its climbs.
    gain: float = 100.0  # reward per unit of activation gained: 0.01 of activation = 1 step
    local_scans: int = 600  # scans of ds's climbs that train its local GNG before it freezes
    local_units: int = 8  # the local GNG's size (it grows every scans*passes/(units-2) inputs)
    local_passes: int = 10  # passes over those scans
    alpha: float = 0.1  # Q-learning step
    epsilon: float = 0.02  # exploration of a learned climb
    trust_updates: int = 300  # Q updates before the learned policy may climb
    # finish="none": a miss ends this far below the probe climbs' mean peak of activation.
    margin: float = 0.02
    # A learned climb's state: "none", the local GNG's winner; "last_move", that and the
    # climb's last climbing move with whether it raised ds's activation.
    context: str = "none"
    # Settling: after `settle` learned climbs in a row that are not misses, ds's learned climb
    # is fixed (no more Q learning, exploration or judging); after `give_up` distrusts, ds's
    # climbs are the paper's for good. 0: never (the climbs go on learning and being judged).
    settle: int = 0
    give_up: int = 0

    @property
    def contexts(self) -> int:
        """Contexts a local unit is split into (1, or N_CONTEXTS with last_move)."""
        return N_CONTEXTS if self.context == "last_move" else 1

    def __post_init__(self) -> None:
        if self.finish not in FINISHES:
            raise ConfigError(f"finish={shown(self.finish)} is not allowed; use one of {FINISHES}")
        if self.policy not in POLICIES:
            raise ConfigError(f"policy={shown(self.policy)} is not allowed; use one of {POLICIES}")
        if self.context not in CONTEXTS:
            raise ConfigError(
                f"context={shown(self.context)} is not allowed; use one of {CONTEXTS}"
            )
        if self.judge not in JUDGES:
            raise ConfigError(f"judge={shown(self.judge)} is not allowed; use one of {JUDGES}")
        if self.judge == "cost" and self.finish != "probe":
            raise ConfigError(
                f"judge='cost' is not allowed with finish={shown(self.finish)}: a climb is "
                "judged by its cost only when the paper's climb finishes it (finish='probe')"
            )
        for name in ("trust_updates", "window", "retry_after", "learned_window"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), lo=1))
        # What the climbs allocate per distinctive state grows with these: local_scans scans
        # (180 float32 each), local_units units, local_scans x local_passes training inputs,
        # memory remembered climbs (a start scan and up to hc_max_steps moves). The bounds
        # keep a GNG of 200 units' climbs within a few GB; the defaults are far below them.
        for name, most in (
            ("local_scans", MAX_LOCAL_SCANS),
            ("local_passes", MAX_LOCAL_PASSES),
            ("memory", MAX_MEMORY),
        ):
            size = check_int(name, getattr(self, name), lo=1, hi=most, what=SIZE_BOUND)
            object.__setattr__(self, name, size)
        for name in ("settle", "give_up", "fallbacks"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), lo=0))
        units = check_int(
            "local_units", self.local_units, lo=3, hi=MAX_LOCAL_UNITS, what=SIZE_BOUND
        )
        object.__setattr__(self, "local_units", units)
        object.__setattr__(self, "misses", check_int("misses", self.misses, lo=1, hi=self.window))
        for name, hi in (
            ("alpha", 1.0),
            ("epsilon", 1.0),
            ("margin", 1.0),
            ("learned_level", 1.0),
            ("fallback_level", 1.0),
        ):
            v = check_number(
                name, getattr(self, name), lo=0.0, hi=hi, allowed=f"a number in [0, {hi:g}]"
            )
            object.__setattr__(self, name, v)
        tol = check_number(
            "tolerance", self.tolerance, lo=0.0, hi=1000.0, allowed="mm in [0, 1000]"
        )
        object.__setattr__(self, "tolerance", tol)
        g = check_number("gain", self.gain, lo=0.0, allowed="a finite number >= 0")
        object.__setattr__(self, "gain", g)


def new_local_gng(config: LearnedHCConfig, initial: np.ndarray) -> EquilibriumGNG:
    """A distinctive state's local GNG before its training: the paper's literal constants,
    with λ such that the training's ``local_scans`` x ``local_passes`` inputs grow it to
    ``local_units``; ``initial`` its two first units."""
    inputs = config.local_scans * config.local_passes
    lam = max(1, inputs // (config.local_units - 2))
    local = EquilibriumGNG(gng_config("literal", lam=lam, error_threshold=0.0), initial)
    local.reserve(config.local_units + 1)
    return local


@dataclass
class Climber:
    """The learned climb of one distinctive state (see the module docstring)."""

    scans: list[np.ndarray] = field(default_factory=list)  # until the local GNG is frozen
    local: FeatureMap | None = None
    Q: np.ndarray | None = None  # [local state, A0 action]: a step's worth (see _step)
    N: np.ndarray | None = None  # [local state, A0 action]: steps it was learned from
    C: np.ndarray | None = None  # [local state, A0 action or quit]: the probe climbs' choices
    updates: int = 0
    probe_peaks: list[float] = field(default_factory=list)  # last probe climbs' final f
    probe_steps: list[int] = field(default_factory=list)  # their steps (judge="cost" only)
    recent: list[bool] = field(default_factory=list)  # learned climbs: missed the peak?
    wait: int = 0  # probe climbs to go before the learned policy tries again
    learned_climbs: int = 0
    probe_climbs: int = 0
    streak: int = 0  # learned climbs in a row that were not misses (settle > 0)
    distrusts: int = 0  # times the learned climb was distrusted
    settled: bool = False  # the learned climb is fixed (settle)
    # policy="replay": remembered probe climbs, least recently used first: start scan, moves
    starts: list[np.ndarray] = field(default_factory=list)
    routes: list[list[int]] = field(default_factory=list)

    @property
    def frozen(self) -> bool:
        return self.local is not None

    def given_up(self, config: LearnedHCConfig) -> bool:
        """ds climbs as the paper does for good (``give_up`` distrusts)."""
        return config.give_up > 0 and self.distrusts >= config.give_up

    def recall(self, x: np.ndarray, tolerance: float = 0.0) -> list[int] | None:
        """The moves of the remembered climb that started at scan ``x`` (now the most
        recently used), or None; with ``tolerance`` (mm RMS a beam, over the beams both read
        short of the cap: :func:`~soda_bench.agents.features.nearest_within`), of the nearest
        one within it."""
        if tolerance > 0.0:
            i = self._nearest(x, tolerance)
        else:
            i = next((k for k, start in enumerate(self.starts) if np.array_equal(start, x)), -1)
        if i < 0:
            return None
        self.starts.append(self.starts.pop(i))
        self.routes.append(self.routes.pop(i))
        return self.routes[-1]

    def _nearest(self, x: np.ndarray, tolerance: float) -> int:
        if not self.starts:
            return -1
        # The compiled climb's own arithmetic: its starts and scans are float32 metres.
        starts = (np.stack(self.starts) / MM_PER_M).astype(np.float32)
        scan = (np.asarray(x) / MM_PER_M).astype(np.float32)
        return int(nearest_within(starts, len(self.starts), scan, tolerance * tolerance))

    def remember(
        self, x: np.ndarray, moves: list[int], memory: int, tolerance: float = 0.0
    ) -> None:
        """Keep a probe climb from scan ``x``: its moves (with the probe that reached the
        goal, or CAPPED where the cap cut it off), as the most recently used (replacing the
        one it recalls, within ``tolerance``)."""
        if self.recall(x, tolerance) is not None:
            self.routes[-1] = moves
            return
        if len(self.starts) == memory:
            del self.starts[0], self.routes[0]
        self.starts.append(x)
        self.routes.append(moves)


class LearnedHillClimbing:
    """Every distinctive state's :class:`Climber`, and the climb an A2 option uses."""

    def __init__(self, features: FeatureMap, config: LearnedHCConfig | None = None,
                 *, rng: TieRng | None = None) -> None:  # fmt: skip
        self.features = features
        self.config = config or LearnedHCConfig()
        self.rng = rng if rng is not None else TieRng()
        self.climbers: dict[int, Climber] = {}
        self.enabled = False  # the learned climbs may be used (see LearnedHCConfig)
        self.recent: list[bool] = []  # the agent's last episodes: completed?
        self.context = 0  # the climb in progress: its context (context="last_move")
        self.fell = 0  # falls below fallback_level so far

    def episode_ended(self, success: bool) -> None:
        """Count an episode of the agent: the learned climbs begin once it has learned (and
        stop again when it fails)."""
        cfg = self.config
        self.recent = [*self.recent[-(cfg.learned_window - 1) :], bool(success)]
        if len(self.recent) < cfg.learned_window:
            return
        rate = sum(self.recent) / len(self.recent)
        if not self.enabled and rate >= cfg.learned_level - 1e-9:
            self.enabled = not (cfg.fallbacks and self.fell >= cfg.fallbacks)
        elif self.enabled and rate < cfg.fallback_level:
            self.enabled = False
            self.fell += 1

    # ------------------------------------------------------------------ the climb
    def climb(self, runner: OptionRunner, out: OptionResult) -> OptionResult:
        """Climb ds's activation from where ``runner`` stands, adding to ``out``: the learned
        policy where it is trusted, else the paper's probe climb; both teach Q."""
        ds = runner.features.winner(runner.x)
        c = self.climbers.setdefault(ds, Climber())
        self.context = 0
        if self._trusted(c):
            if self.config.policy != "replay":
                return self._learned(runner, out, ds, c)
            route = c.recall(runner.x, self.config.tolerance)
            if route is not None:
                return self._replay(runner, out, ds, c, route)
        else:
            c.wait = max(0, c.wait - 1)
        return self._probe(runner, out, ds, c)

    def _trusted(self, c: Climber) -> bool:
        """The learned policy climbs from c's distinctive state now (a replaying one needs
        no local GNG or worths: only a remembered start)."""
        cfg = self.config
        return (
            self.enabled
            and (cfg.policy == "replay" or (c.frozen and c.updates >= cfg.trust_updates))
            and c.wait == 0
            and not c.given_up(cfg)
        )

    def _probe(self, runner: OptionRunner, out: OptionResult, ds: int, c: Climber) -> OptionResult:
        """The paper's hill-climb (:meth:`OptionRunner.hill_climb`), step by step, each step
        a Q-learning sample (and, until the local GNG is frozen, a training scan); a
        replaying ds remembers it, unless the episode's step limit ended it."""
        start, x = out.tau, runner.x
        moves: list[int] | None = [] if self.config.policy == "replay" else None
        reason, _ = self._probe_steps(runner, out, ds, c, runner.config.hc_max_steps, moves)
        if moves is not None and (reason != EPISODE_END or out.terminated):
            # Cut off by the cap, it ended after its last move (the cap is checked before a
            # probe or a move): its replay ends there, marked as cut off.
            c.remember(
                x,
                [*moves, CAPPED] if reason == HC_CAP else moves,
                self.config.memory,
                self.config.tolerance,
            )
        return self._end_probe(runner, out, ds, c, reason, out.tau - start)

    def _probe_steps(
        self,
        runner: OptionRunner,
        out: OptionResult,
        ds: int,
        c: Climber,
        max_steps: int,
        taken: list[int] | None = None,
    ) -> tuple[str, int]:
        """The paper's climb from where the robot stands, for at most ``max_steps`` primitive
        steps: why it ended, and how many climbing moves (not probes) it made. ``taken``, if
        given, gets the moves, and the probe (and its reverse) that ended the episode, if one
        did: a replay of them ends it too."""
        cap = out.tau + max_steps
        moves = 0
        imitate = self.config.policy == "imitate"
        while True:
            best, best_delta = -1, 0.0
            # The local state the round starts from, whose choice an imitating climb learns.
            s = self._state(c, runner.x) if imitate else -1
            for j in range(NUM_ACTIONS):
                if out.tau >= cap:
                    return HC_CAP, moves
                tr, delta = self._step(runner, out, ds, c, j)
                if out.episode_over:
                    if taken is not None:
                        taken.append(j)
                    return EPISODE_END, moves
                if tr.collided:
                    continue
                self._step(runner, out, ds, c, REVERSE[j])
                if out.episode_over:
                    if taken is not None:
                        taken += [j, REVERSE[j]]
                    return EPISODE_END, moves
                if delta > best_delta:
                    best, best_delta = j, delta
            if best < 0:
                if s >= 0:
                    assert c.C is not None  # s >= 0: frozen
                    c.C[s, QUIT] += 1
                return CONVERGED, moves
            if out.tau >= cap:
                return HC_CAP, moves
            if s >= 0:
                assert c.C is not None
                c.C[s, best] += 1
            self._move(runner, out, ds, c, best)
            moves += 1
            if taken is not None:
                taken.append(best)
            if out.episode_over:
                return EPISODE_END, moves

    def _end_probe(
        self,
        runner: OptionRunner,
        out: OptionResult,
        ds: int,
        c: Climber,
        reason: str,
        steps: int,
    ) -> OptionResult:
        c.probe_climbs += 1
        if reason == CONVERGED:
            peak = runner.features.activation(runner.x, ds)
            c.probe_peaks = [*c.probe_peaks[-(PROBE_PEAKS - 1) :], peak]
            if self.config.judge == "cost":
                c.probe_steps = [*c.probe_steps[-(PROBE_PEAKS - 1) :], steps]
        return runner.finish(out, reason)

    def _replay(
        self, runner: OptionRunner, out: OptionResult, ds: int, c: Climber, route: list[int]
    ) -> OptionResult:
        """A remembered climb's moves from its start, without probes (``policy="replay"``);
        a move that collides (the world is not as it was) ends it."""
        start = out.tau
        cap = start + runner.config.hc_max_steps
        reason = LEARNED_QUIT
        for a in route:
            if out.tau >= cap or a == CAPPED:
                reason = HC_CAP
                break
            collided = self._move(runner, out, ds, c, a)
            if out.episode_over:
                reason = EPISODE_END
                break
            if collided:
                break
        return self._end_learned(runner, out, ds, c, reason, start)

    def _end_learned(
        self, runner: OptionRunner, out: OptionResult, ds: int, c: Climber, reason: str,
        start: int,
    ) -> OptionResult:  # fmt: skip
        """Count a learned climb, finish it (``finish="probe"``) and judge it. A replayed
        climb ends where its probe climb did: unfinished, there is nothing to judge, and one
        whose probe climb was cut off is not finished either."""
        cfg = self.config
        cap = start + runner.config.hc_max_steps
        out.learned_tau += out.tau - start
        c.learned_climbs += 1
        if cfg.policy == "replay" and reason == HC_CAP:
            return runner.finish(out, reason)
        if cfg.finish == "probe" and reason != EPISODE_END:
            # The paper's climb ends it, within the climb's own step cap; if it had to climb
            # (or the cap came first), the learned climb stopped short of the peak.
            moves = 0
            if reason != HC_CAP:
                reason, moves = self._probe_steps(runner, out, ds, c, cap - out.tau)
            if reason == HC_CAP:
                self._judge(c, True)  # cut off: its end is not the paper's
            elif reason != EPISODE_END:
                if cfg.judge == "cost" and c.probe_steps:
                    self._judge(c, out.tau - start > float(np.mean(c.probe_steps)))
                else:
                    self._judge(c, moves > 0)
            return runner.finish(out, reason)
        if reason != EPISODE_END and c.probe_peaks and cfg.policy != "replay":
            peak = float(np.mean(c.probe_peaks))
            self._judge(c, runner.features.activation(runner.x, ds) < peak - cfg.margin)
        return runner.finish(out, reason)

    def _judge(self, c: Climber, missed: bool) -> None:
        """Count a learned climb: ``misses`` of the last ``window`` missed, and ds goes back
        to probe climbs for ``retry_after`` climbs; ``settle`` in a row not missed, and its
        learned climb is fixed (a settled climb is not judged)."""
        cfg = self.config
        if c.settled:
            return
        c.recent = [*c.recent[-(cfg.window - 1) :], missed]
        c.streak = 0 if missed else c.streak + 1
        if sum(c.recent) >= cfg.misses:
            c.wait, c.recent = cfg.retry_after, []
            c.distrusts += 1
        elif cfg.settle and c.streak >= cfg.settle:
            c.settled = True

    def _move(self, runner: OptionRunner, out: OptionResult, ds: int, c: Climber, a: int) -> bool:
        """A climbing move (not a probe): a step, after which the climb's context is this
        move and whether it raised ds's activation; whether it collided."""
        tr, rise = self._step(runner, out, ds, c, a)
        if self.config.contexts > 1:
            self.context = 1 + a + (0 if rise > 0 else NUM_ACTIONS)
        return bool(tr.collided)

    def _step(
        self, runner: OptionRunner, out: OptionResult, ds: int, c: Climber, a: int
    ) -> tuple[Any, float]:
        """One primitive step of a climb from ds, learned from: its transition and the rise
        in ds's activation (which the climb's choices read too: read once, here)."""
        feats = runner.features
        f0 = feats.activation(runner.x, ds)
        x0 = runner.x
        s0 = self._state(c, x0)
        tr = runner.act(a, out)
        f1 = feats.activation(runner.x, ds)
        if c.settled or self.config.policy == "replay":
            pass  # its climb is fixed, or remembered whole: no local state to learn
        elif c.frozen:
            # What a step of a from s0 is worth: gain x its rise in ds's activation plus its
            # own reward (a collision did not move: it is worth its -5). Q is the running mean
            # of that: the gradient s0 has shown, in reward per step.
            r = self.config.gain * (f1 - f0) + tr.reward
            assert c.Q is not None and c.N is not None  # frozen: _freeze set them
            c.N[s0, a] += 1
            c.Q[s0, a] += (
                (r - c.Q[s0, a]) / c.N[s0, a]
                if self.config.alpha == 0
                else (self.config.alpha * (r - c.Q[s0, a]) if c.N[s0, a] > 1 else r - c.Q[s0, a])
            )
            c.updates += 1
        else:
            c.scans.append(x0)
            if len(c.scans) >= self.config.local_scans:
                self._freeze(c)
        return tr, f1 - f0

    # ------------------------------------------------------------------ variants not kept
    # The local policy (policy="worth" or "imitate"): its climb, state, choice and GNG.
    def _learned(
        self, runner: OptionRunner, out: OptionResult, ds: int, c: Climber
    ) -> OptionResult:
        """The local policy's climb: ε-greedy over A0 and quit, until quit, the cap or the
        episode's end; then judged against the probe climbs' peak."""
        start = out.tau
        cap = start + runner.config.hc_max_steps
        reason = LEARNED_QUIT
        while True:
            if out.tau >= cap:
                reason = HC_CAP
                break
            if runner.features.winner(runner.x) != ds:
                break  # climbed out of ds's region: the climb is over
            s = self._state(c, runner.x)
            a = self._choose(c, s)
            if a == QUIT:
                break
            self._move(runner, out, ds, c, a)
            if out.episode_over:
                reason = EPISODE_END
                break
        return self._end_learned(runner, out, ds, c, reason, start)

    def _state(self, c: Climber, x: np.ndarray) -> int:
        if c.local is None:
            return -1
        return c.local.winner(x) * self.config.contexts + self.context

    def _choose(self, c: Climber, s: int) -> int:
        """The move whose step has been worth most from s, if it pays (> 0), else quit;
        ε-greedy over the moves, ties broken by the stream. A move never tried from s is not
        chosen greedily: where s has shown no gradient, the climb stops. A settled climb does
        not explore."""
        if self.config.epsilon > 0 and not c.settled and self.rng.random() < self.config.epsilon:
            return self.rng.integers(NUM_ACTIONS)
        if self.config.policy == "imitate":
            # The paper's climbs' most frequent choice from s (quit among them); none: quit.
            assert c.C is not None  # a learned climb: c is frozen
            counts = c.C[s].tolist()
            most = max(counts)
            if most == 0:
                return QUIT
            tops = [i for i, v in enumerate(counts) if v == most]
            return tops[0] if len(tops) == 1 else tops[self.rng.integers(len(tops))]
        assert c.Q is not None and c.N is not None  # a learned climb: c is frozen
        q = [v if n > 0 else -np.inf for v, n in zip(c.Q[s].tolist(), c.N[s].tolist(), strict=True)]
        top = max(q)
        if not top > 0.0:
            return QUIT
        best = [i for i, v in enumerate(q) if v == top]
        return best[0] if len(best) == 1 else best[self.rng.integers(len(best))]

    def _freeze(self, c: Climber) -> None:
        """Train ds's local GNG on its climbs' scans and fix it: its winner is the state."""
        cfg = self.config
        xs = np.stack(c.scans)
        order = np.concatenate([np.arange(len(xs))] * cfg.local_passes)
        local = new_local_gng(cfg, xs[[0, len(xs) // 2]])
        local.fit(xs[order])
        c.local = FeatureMap(np.array(local.W), z=self.features.z)
        states = c.local.n_units * cfg.contexts
        c.Q = np.zeros((states, NUM_ACTIONS))
        c.N = np.zeros((states, NUM_ACTIONS), dtype=np.int64)
        if cfg.policy == "imitate":
            c.C = np.zeros((states, NUM_ACTIONS + 1), dtype=np.int64)
        c.scans = []

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Every climber, as arrays and JSON-able values (for a checkpoint)."""
        out: dict[str, Any] = {
            "rng": self.rng.get_state(),
            "enabled": self.enabled,
            "recent": self.recent,
            "climbers": {},
            **({"fell": self.fell} if self.config.fallback_level > 0 else {}),
        }
        arrays: dict[str, np.ndarray] = {}
        for ds, c in self.climbers.items():
            out["climbers"][str(ds)] = {
                "updates": c.updates,
                "probe_peaks": c.probe_peaks,
                **({"probe_steps": c.probe_steps} if self.config.judge == "cost" else {}),
                "recent": c.recent,
                "wait": c.wait,
                "learned_climbs": c.learned_climbs,
                "probe_climbs": c.probe_climbs,
                **(
                    {"streak": c.streak, "distrusts": c.distrusts, "settled": c.settled}
                    if self.config.settle or self.config.give_up
                    else {}
                ),
            }
            if c.frozen:
                assert c.local is not None and c.Q is not None and c.N is not None  # frozen
                arrays[f"hc_W_{ds}"] = c.local.W
                arrays[f"hc_Q_{ds}"] = c.Q
                arrays[f"hc_N_{ds}"] = c.N
                if c.C is not None:
                    arrays[f"hc_C_{ds}"] = c.C
            elif c.scans:
                arrays[f"hc_X_{ds}"] = np.stack(c.scans)
            if c.starts:
                # float32 metres, as the env gives them: x is exactly those times 1000
                arrays[f"hc_S_{ds}"] = (np.stack(c.starts) / MM_PER_M).astype(np.float32)
                arrays[f"hc_L_{ds}"] = np.array([len(r) for r in c.routes], dtype=np.int64)
                arrays[f"hc_M_{ds}"] = np.array([m for r in c.routes for m in r], dtype=np.int8)
        return {"meta": out, "arrays": arrays}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        meta, arrays = state["meta"], state["arrays"]
        self.rng.set_state(meta["rng"])
        self.enabled = bool(meta["enabled"])
        self.recent = [bool(v) for v in meta["recent"]]
        self.fell = int(meta.get("fell", 0))
        self.climbers = {}
        for key, m in meta["climbers"].items():
            ds = int(key)
            c = Climber(
                updates=int(m["updates"]),
                probe_peaks=[float(v) for v in m["probe_peaks"]],
                probe_steps=[int(v) for v in m.get("probe_steps", [])],
                recent=[bool(v) for v in m["recent"]],
                wait=int(m["wait"]),
                learned_climbs=int(m["learned_climbs"]),
                probe_climbs=int(m["probe_climbs"]),
                streak=int(m.get("streak", 0)),
                distrusts=int(m.get("distrusts", 0)),
                settled=bool(m.get("settled", False)),
            )
            if f"hc_W_{ds}" in arrays:
                c.local = FeatureMap(np.array(arrays[f"hc_W_{ds}"]), z=self.features.z)
                c.Q = np.array(arrays[f"hc_Q_{ds}"], dtype=np.float64)
                c.N = np.array(arrays[f"hc_N_{ds}"], dtype=np.int64)
                if self.config.policy == "imitate":
                    c.C = np.array(arrays[f"hc_C_{ds}"], dtype=np.int64)
            elif f"hc_X_{ds}" in arrays:
                c.scans = list(np.array(arrays[f"hc_X_{ds}"]))
            if f"hc_S_{ds}" in arrays:
                c.starts = list(np.asarray(arrays[f"hc_S_{ds}"]).astype(np.float64) * MM_PER_M)
                moves = np.asarray(arrays[f"hc_M_{ds}"], dtype=np.int64)
                ends = np.cumsum(arrays[f"hc_L_{ds}"])[:-1]
                c.routes = [r.tolist() for r in np.split(moves, ends)]
            self.climbers[ds] = c

    def summary(self) -> dict[str, Any]:
        """How far learning has got: climbers, frozen, trusted, learned and probe climbs."""
        cs = list(self.climbers.values())
        return {
            "enabled": self.enabled,
            "climbers": len(cs),
            "frozen": sum(c.frozen for c in cs),
            "trusted": sum(self._trusted(c) for c in cs),
            "settled": sum(c.settled for c in cs),
            "given_up": sum(c.given_up(self.config) for c in cs),
            "learned_climbs": sum(c.learned_climbs for c in cs),
            **(
                {"remembered": sum(len(c.starts) for c in cs)}
                if self.config.policy == "replay"
                else {}
            ),
            "probe_climbs": sum(c.probe_climbs for c in cs),
        }
