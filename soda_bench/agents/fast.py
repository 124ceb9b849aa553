"""SODA's hot loops in compiled code: a whole A0 or A1 episode (A1: its options, TF then HC,
and the SMDP Sarsa updates between them) on preallocated buffers, entering Python once per
episode (and once for an optional initial hill-climb).

They are the readable Python of :mod:`soda_bench.agents.options` and
:mod:`soda_bench.agents.sarsa` written again over arrays, step for step and operation for
operation, so that a test holds them to the same decisions, τ, ρ, Q-tables, RNG draws and
episode records. They step the env through the compiled world it hands out
(``env.kernel()``, a :class:`soda_bench.world.Robot`): the world's arrays and functions, never
MuJoCo. They are fast because every decision they take depends on the scan only through the
distances to the prototypes, and a kinematic lattice pose gives bit-identical distances
whatever the path to it (pose -> scan -> distances is a function): a pose cache keyed by the
lattice state (the heading count and the 20 move counts) keeps the distances of every pose
seen, so a probe's reverse, the best move after its probe, and the corridors and
hill-climbing probes that every episode of a run visits again cost a lookup instead of a cast
and 50 x 180 distances. The env's scan is brought up to date before Python sees the env.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import noise as nz
from .. import world as kw
from ..errors import ConfigError
from ..jit import compiled
from ..noise import copy_robot
from ..protocol import NUM_ACTIONS
from .features import activation_of, argmin, sq_distances
from .interface import MM_PER_M
from .options import (
    COLLISION,
    CONVERGED,
    EPISODE_END,
    HC_CAP,
    HC_RULES,
    PRIMITIVE,
    TF_CAP,
    WINNER_CHANGED,
    OptionConfig,
    OptionResult,
)
from .rng import draw_index

# Why an option ended, as the codes the compiled loops return.
REASONS = (WINNER_CHANGED, COLLISION, TF_CAP, CONVERGED, HC_CAP, EPISODE_END, PRIMITIVE)
_WINNER_CHANGED, _COLLISION, _TF_CAP, _CONVERGED, _HC_CAP, _EPISODE_END, _PRIMITIVE = range(7)
_REVERSE = np.array([1, 0, 3, 2], dtype=np.int64)  # protocol.REVERSE
_FIRST_CHOICE = HC_RULES.index("first_choice")  # the index the loops take for OptionConfig.hc_rule

# Slots of the int64 counters of one option (or one A0 episode).
(TAU, COLLISIONS, TERMINATED, TRUNCATED, ENV_STEPS, REASON, TF_REASON, WINNER, DECISIONS,
 LAST_TAU) = range(10)  # fmt: skip
N_COUNTERS = 10

_jit = compiled()
_alloc = compiled(allocates=True)
_inline = compiled(inline=True)

# The pose cache: open addressing over int16 keys (heading count, 20 move counts), a row of
# distances per slot.
_KEY = 1 + kw.HALF_HEADINGS
_KEY_SLOTS = np.array([kw.K, *range(kw.COUNTS, kw.COUNTS + kw.HALF_HEADINGS)], dtype=np.int64)
_FNV_OFFSET = np.uint64(0xCBF29CE484222325)
_FNV_PRIME = np.uint64(0x100000001B3)
_MAX_COUNT = 30_000  # keys are int16: a state with a larger count is not cached
# The distance rows of one agent's cache: small enough to stay in the CPU's cache (a measured
# choice, 50 units: A0 ran 2.82 / 2.84 / 2.94 / 2.88 / 3.51 / 3.78 µs a step with 2^9 / 2^10 /
# 2^11 / 2^12 / 2^14 / 2^18 slots, A1 2.59-2.66 µs with 2^9-2^12; the poses that come back
# come back soon).
CACHE_BYTES = 512 << 10


@_jit
def _to_mm(ranges: np.ndarray, x: np.ndarray) -> None:
    for i in range(ranges.shape[0]):
        x[i] = np.float64(ranges[i]) * MM_PER_M  # scan_to_mm: float32 metres -> float64 mm


@_jit
def _slot(keys, used, state) -> tuple[int, bool]:
    """The cache slot of ``state``'s lattice key and whether it holds it (else the free slot
    where it goes; -1 when a count does not fit in int16)."""
    h = _FNV_OFFSET
    for c in range(_KEY):
        v = int(state[_KEY_SLOTS[c]])
        if v > _MAX_COUNT or v < -_MAX_COUNT:
            return -1, False
        h = (h ^ np.uint64(v & 0xFFFF)) * _FNV_PRIME
    mask = keys.shape[0] - 1
    i = np.int64(h & np.uint64(mask))
    while used[i]:
        same = True
        for c in range(_KEY):
            if keys[i, c] != int(state[_KEY_SLOTS[c]]):
                same = False
                break
        if same:
            return i, True
        i = (i + 1) & mask
    return i, False


@_jit
def _sync_scan(robot, x, fresh) -> None:
    """Cast the scan of the current pose into the env's buffers (and ``x``) if it is behind."""
    if not fresh[0]:  # never under a challenge: its steps keep the scan fresh
        world, state, raw, ranges, _ = robot
        kw.reset_scan(world, state, raw, ranges)
        _to_mm(ranges, x)
        fresh[0] = True


@_jit  # not inlined: numba prunes `noise is None` branches on a function's own arguments
def _noisy_pose_step(noise, robot, a, Wt, x, d, fresh) -> int:
    """:func:`_pose_step` under the challenge, or -1 in the exact world (``noise`` None: a
    robot without one compiles this away, so the exact loops carry no challenge at all).
    Every step reads a fresh noisy scan, from a pose that may be off the lattice: no cache
    (its keys are lattice poses, its rows exact scans)."""
    if noise is None:
        return -1
    world, state, raw, ranges, _ = robot
    code = nz.noisy_step(world, state, a, raw, ranges, noise)
    fresh[0] = True
    _to_mm(ranges, x)
    sq_distances(Wt, x, d)
    return code


@_inline
def _noisy(noise) -> bool:
    return noise is not None


@_jit
def _pose_step(robot, a, Wt, x, d, cache, fresh) -> int:
    """One A0 env step (ScanEnv.step), leaving in ``d`` the distances of the scan after it, as
    ``sq_distances`` gives them; returns the step code (bit 0 collided, bit 1 goal). A pose in
    the cache casts nothing: the env's scan is then behind the pose (``fresh[0]`` False) until
    :func:`_sync_scan`."""
    code = _noisy_pose_step(robot[4], robot, a, Wt, x, d, fresh)
    if code >= 0:
        return code
    keys, rows, used, fill = cache
    world, state, raw, ranges, _ = robot
    k_old = int(state[kw.K])
    table = kw.on_table(world, state)
    collided = kw.move(world, state, a)
    code = kw.step_code(world, state, collided)
    if collided:
        return code  # it did not move: the same scan, the same distances
    i, hit = _slot(keys, used, state)
    if hit:
        kw.copy_into(rows[i], d)
        fresh[0] = False
        return code
    kw.rescan(world, state, a, k_old, table and fresh[0], raw, ranges)
    fresh[0] = True
    _to_mm(ranges, x)
    sq_distances(Wt, x, d)
    if i >= 0:
        if 2 * (fill[0] + 1) > keys.shape[0]:  # half full: start again (the hot poses return)
            used[:] = False
            fill[0] = 0
            i, _ = _slot(keys, used, state)
        for c in range(_KEY):
            keys[i, c] = int(state[_KEY_SLOTS[c]])
        kw.copy_into(d, rows[i])
        used[i] = True
        fill[0] += 1
    return code


@_jit
def _act(robot, a, gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh) -> bool:
    """:func:`act_code`; whether the step collided."""
    return (act_code(robot, a, gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh) & 1) == 1


@_jit
def act_code(robot, a, gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh) -> int:
    """One env step inside an option (OptionRunner._act over ScanEnv.step): ρ, τ, the
    counters, the episode's end; ``d`` the distances after it. Returns the step code (see
    :func:`_pose_step`)."""
    code = _pose_step(robot, a, Wt, x, d, cache, fresh)
    r = kw.reward_of(robot[0], code)
    tau = ctr[TAU]
    if gamma != 1.0:
        rho[0] += math.pow(gamma, float(tau)) * r
    else:
        rho[0] += r
    ctr[TAU] = tau + 1
    ctr[COLLISIONS] += code & 1
    ctr[TERMINATED] = (code >> 1) & 1
    ctr[ENV_STEPS] += 1
    ctr[TRUNCATED] = 1 if ctr[ENV_STEPS] >= max_steps else 0
    return code


@_jit
def _finish(d, ctr, reason) -> None:
    ctr[REASON] = reason
    ctr[WINNER] = argmin(d)


@_jit
def _over(ctr) -> bool:
    return ctr[TERMINATED] != 0 or ctr[TRUNCATED] != 0


@_jit
def trajectory_follow(robot, Wt, a, tf_max, gamma, max_steps, ctr, rho, x, d, cache, fresh):
    """OptionRunner.trajectory_follow."""
    w = argmin(d)
    for _ in range(tf_max):
        collided = _act(robot, a, gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh)
        if _over(ctr):
            _finish(d, ctr, _EPISODE_END)
            return
        if collided:
            _finish(d, ctr, _COLLISION)
            return
        if argmin(d) != w:
            _finish(d, ctr, _WINNER_CHANGED)
            return
    _finish(d, ctr, _TF_CAP)


@_jit
def hill_climb(
    robot, Wt, half_z, hc_max, hc_margin, gamma, max_steps, ctr, rho, x, d, cache, fresh
):
    """OptionRunner.hill_climb. In the exact world f_ds before each probe of a round is the
    same number (a reverse returns to the bit-identical scan): computed once a round. Under a
    challenge the scan after a reverse is another reading: computed before each probe, as
    the reference does."""
    ds = argmin(d)
    cap = ctr[TAU] + hc_max
    noisy = _noisy(robot[4])
    while True:
        best, best_delta = -1, hc_margin
        before = activation_of(d, ds, half_z)
        for j in range(NUM_ACTIONS):
            if ctr[TAU] >= cap:
                _finish(d, ctr, _HC_CAP)
                return
            if noisy and j > 0:
                before = activation_of(d, ds, half_z)
            collided = _act(robot, j, gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh)
            if _over(ctr):
                _finish(d, ctr, _EPISODE_END)
                return
            if collided:
                continue  # it did not move: Δ = −∞, nothing to reverse
            delta = activation_of(d, ds, half_z) - before
            _act(robot, _REVERSE[j], gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh)
            if _over(ctr):
                _finish(d, ctr, _EPISODE_END)
                return
            if delta > best_delta:
                best, best_delta = j, delta
        if best < 0:
            _finish(d, ctr, _CONVERGED)
            return
        if ctr[TAU] >= cap:
            _finish(d, ctr, _HC_CAP)
            return
        _act(robot, best, gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh)
        if _over(ctr):
            _finish(d, ctr, _EPISODE_END)
            return


@_jit
def hill_climb_first_choice(
    robot, Wt, half_z, hc_max, hc_margin, gamma, max_steps, ctr, rho, x, d, cache, fresh
):
    """OptionRunner._climb_first_choice: the reading to beat is the kept pose's, read once
    per kept move in every world."""
    ds = argmin(d)
    cap = ctr[TAU] + hc_max
    kept = activation_of(d, ds, half_z)
    first = 0
    while True:
        moved = False
        for i in range(NUM_ACTIONS):
            j = first if i == 0 else i - 1 + (i - 1 >= first)
            if ctr[TAU] >= cap:
                _finish(d, ctr, _HC_CAP)
                return
            collided = _act(robot, j, gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh)
            if _over(ctr):
                _finish(d, ctr, _EPISODE_END)
                return
            if collided:
                continue
            now = activation_of(d, ds, half_z)
            if now > kept + hc_margin:
                kept, first, moved = now, j, True
                break
            _act(robot, _REVERSE[j], gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh)
            if _over(ctr):
                _finish(d, ctr, _EPISODE_END)
                return
        if not moved:
            _finish(d, ctr, _CONVERGED)
            return


@_alloc
def option(
    robot, Wt, half_z, k, tf_max, hc_max, hc_margin, hc_rule, gamma, max_steps, ctr, rho, x, d,
    cache,
):  # fmt: skip
    """OptionRunner.option: TF on a_k, then HC on the winner it ended in; ``k < 0`` is HC
    alone (the initial hill-climb); ``hc_rule`` is OptionConfig.hc_rule's index in HC_RULES.
    ``d`` holds the distances of the current scan on entry; the env's scan is up to date on
    exit."""
    fresh = np.ones(1, dtype=np.bool_)
    ctr[TAU] = ctr[COLLISIONS] = ctr[TERMINATED] = ctr[TRUNCATED] = 0
    ctr[TF_REASON] = -1
    rho[0] = 0.0
    if k >= 0:
        trajectory_follow(robot, Wt, k, tf_max, gamma, max_steps, ctr, rho, x, d, cache, fresh)
        ctr[TF_REASON] = ctr[REASON]
    if not _over(ctr):
        if hc_rule == _FIRST_CHOICE:
            hill_climb_first_choice(
                robot, Wt, half_z, hc_max, hc_margin, gamma, max_steps, ctr, rho, x, d, cache,
                fresh,
            )  # fmt: skip
        else:
            hill_climb(
                robot, Wt, half_z, hc_max, hc_margin, gamma, max_steps, ctr, rho, x, d, cache,
                fresh,
            )  # fmt: skip
    _sync_scan(robot, x, fresh)


@_jit
def greedy(Q: np.ndarray, s: int, rng: np.ndarray) -> int:
    """SmdpSarsa.greedy: argmax_o Q(s, o), ties broken by the tie-breaking stream."""
    n = Q.shape[1]
    top = Q[s, 0]
    for o in range(1, n):
        if Q[s, o] > top:
            top = Q[s, o]
    count = 0
    first = -1
    for o in range(n):
        if Q[s, o] == top:
            count += 1
            if first < 0:
                first = o
    if count == 1:
        return first
    pick = draw_index(rng, count)
    for o in range(n):
        if Q[s, o] == top:
            if pick == 0:
                return o
            pick -= 1
    return first  # not reached


@_jit
def sarsa_update(Q, e, rng, sarsa, last_tau, s, o, rho, tau, s_next, terminated, truncated):
    """SmdpSarsa.update; ``sarsa`` = (λ, α, γ, truncation_is_terminal). Returns the next
    option (-1 when the episode is over)."""
    lam, alpha, gamma, trunc_terminal = sarsa[0], sarsa[1], sarsa[2], sarsa[3] != 0.0
    end = terminated or truncated
    if terminated or (truncated and trunc_terminal):
        target = rho
        o_next = -1
    else:
        o_next = greedy(Q, s_next, rng)
        target = rho + math.pow(gamma, float(tau)) * Q[s_next, o_next]
    delta = target - Q[s, o]
    decay = lam if gamma == 1.0 else math.pow(gamma, float(last_tau)) * lam
    step = alpha * delta
    # Over the tables as flat vectors: the same elementwise operations as numpy's, vectorised.
    ef = e.reshape(-1)
    for i in range(ef.shape[0]):
        ef[i] *= decay
    e[s, o] = 1.0
    qf = Q.reshape(-1)
    for i in range(qf.shape[0]):
        qf[i] += ef[i] * step
    return -1 if end else o_next


@_alloc
def a0_episode(robot, Wt, Q, e, rng, sarsa, s, max_steps, ctr, totals, x, d, cache) -> None:
    """The rest of an A0 episode from state ``s``: begin_episode, then one-step options and
    Sarsa updates until the episode ends. ``ctr[ENV_STEPS]`` is the env's step count and
    ``totals[0]`` the return so far on entry; on exit ``ctr[TAU]`` holds the primitive steps,
    ``ctr[COLLISIONS]`` the collisions, ``ctr[DECISIONS]`` the decisions, and ``totals[0]``
    the return (summed on from its entry value, in the Python agent's order). ``d`` holds the
    distances of the current scan on entry; the env's scan is up to date on exit."""
    fresh = np.ones(1, dtype=np.bool_)
    _a0_steps(robot, Wt, Q, e, rng, sarsa, s, max_steps, ctr, totals, x, d, cache, fresh)


@_jit
def _a0_steps(robot, Wt, Q, e, rng, sarsa, s, max_steps, ctr, totals, x, d, cache, fresh) -> None:
    """:func:`a0_episode`'s steps, a kernel (the episode's one allocation stays outside)."""
    world = robot[0]
    gamma = sarsa[2]
    env_steps = ctr[ENV_STEPS]
    e[:, :] = 0.0
    last_tau = 0
    o = greedy(Q, s, rng)
    ret = totals[0]
    steps = collisions = decisions = 0
    terminated = truncated = False
    while o >= 0:
        code = _pose_step(robot, o, Wt, x, d, cache, fresh)
        s_next = argmin(d)
        r = kw.reward_of(world, code)
        rho = 0.0 + (math.pow(gamma, 0.0) * r if gamma != 1.0 else r)  # _act's ρ of one step
        env_steps += 1
        decisions += 1
        steps += 1
        ret += rho
        collisions += code & 1
        terminated = (code & 2) != 0
        truncated = env_steps >= max_steps
        o = sarsa_update(Q, e, rng, sarsa, last_tau, s, o, rho, 1, s_next, terminated, truncated)
        last_tau = 1
        s = s_next
    _sync_scan(robot, x, fresh)
    ctr[TAU] = steps
    ctr[COLLISIONS] = collisions
    ctr[DECISIONS] = decisions
    ctr[TERMINATED] = 1 if terminated else 0
    ctr[TRUNCATED] = 1 if truncated else 0
    ctr[ENV_STEPS] = env_steps
    ctr[WINNER] = s
    totals[0] = ret


@_alloc
def smdp_begin(Q, e, rng, s, ctr) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The start of an SMDP episode over options from state ``s`` (A1's, A2's): the option
    counters, its return cell and the episode's tallies (``acc``, slots as ``ctr``'s), traces
    cleared, and the first option."""
    opt = np.zeros(N_COUNTERS, dtype=np.int64)
    opt[ENV_STEPS] = ctr[ENV_STEPS]
    e[:, :] = 0.0
    return opt, np.zeros(1), np.zeros(N_COUNTERS, dtype=np.int64), greedy(Q, s, rng)


@_jit
def smdp_step(Q, e, rng, sarsa, s, o, opt, rho, acc, totals) -> tuple[int, int]:
    """After option ``o`` from ``s`` has run (``opt``, ``rho``): the episode's tallies and
    return, and the SMDP Sarsa update; the next option (-1: the episode is over) and state."""
    tau = opt[TAU]
    acc[DECISIONS] += 1
    acc[TAU] += tau
    acc[COLLISIONS] += opt[COLLISIONS]
    totals[0] += rho[0]
    s_next = opt[WINNER]
    o = sarsa_update(
        Q, e, rng, sarsa, acc[LAST_TAU], s, o, rho[0], tau, s_next,
        opt[TERMINATED] != 0, opt[TRUNCATED] != 0,
    )  # fmt: skip
    acc[LAST_TAU] = tau
    return o, s_next


@_jit
def smdp_end(ctr, acc, opt, s) -> None:
    """An SMDP episode's exit counters (as :func:`a0_episode`'s, and the last option's τ)."""
    ctr[TAU] = acc[TAU]
    ctr[COLLISIONS] = acc[COLLISIONS]
    ctr[DECISIONS] = acc[DECISIONS]
    ctr[TERMINATED] = opt[TERMINATED]
    ctr[TRUNCATED] = opt[TRUNCATED]
    ctr[ENV_STEPS] = opt[ENV_STEPS]
    ctr[WINNER] = s
    ctr[LAST_TAU] = acc[LAST_TAU]


@_alloc
def a1_episode(
    robot,
    Wt,
    half_z,
    tf_max,
    hc_max,
    hc_margin,
    hc_rule,
    Q,
    e,
    rng,
    sarsa,
    s,
    max_steps,
    ctr,
    totals,
    x,
    d,
    cache,
) -> None:
    """The rest of an A1 episode from state ``s``: begin_episode, then options and SMDP Sarsa
    updates until the episode ends (SodaAgent's loop over OptionRunner.option and
    SmdpSarsa.update). Entry and exit as :func:`a0_episode`; ``ctr[LAST_TAU]`` is the last
    option's τ (the learner's trace decay reads it)."""
    opt, rho, acc, o = smdp_begin(Q, e, rng, s, ctr)
    while o >= 0:
        option(
            robot, Wt, half_z, o, tf_max, hc_max, hc_margin, hc_rule, sarsa[2], max_steps, opt,
            rho, x, d, cache,
        )  # fmt: skip
        o, s = smdp_step(Q, e, rng, sarsa, s, o, opt, rho, acc, totals)
    smdp_end(ctr, acc, opt, s)


def new_pose_cache(
    n_units: int, capacity: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """An empty pose cache (keys, distance rows, used, fill) for ``n_units`` prototypes;
    ``capacity`` a power of two, by default the largest whose rows fit in ``CACHE_BYTES``."""
    if capacity is None:
        capacity = 1 << max(1, (CACHE_BYTES // (8 * n_units)).bit_length() - 1)
    if capacity < 2 or capacity & (capacity - 1):
        raise ConfigError(f"capacity={capacity!r} is not allowed; use a power of two >= 2")
    return (
        np.zeros((capacity, _KEY), dtype=np.int16),
        np.zeros((capacity, n_units)),
        np.zeros(capacity, dtype=np.bool_),
        np.zeros(1, dtype=np.int64),
    )


class CompiledLoops:
    """The buffers of the compiled loops for one agent in one env.

    Args:
        robot: what ``env.kernel()`` handed out (views of the env's own buffers).
        Wt: the prototypes as columns (D, n), as :class:`~soda_bench.agents.features.FeatureMap`
            holds them.
        half_z: z / 2 of the feature map.
        config: the control laws' caps.
        gamma: the learner's discount (ρ is discounted inside options).
    """

    def __init__(
        self,
        robot: kw.Robot,
        Wt: np.ndarray,
        *,
        half_z: float,
        config: OptionConfig,
        gamma: float,
    ) -> None:
        self.robot = robot
        self.Wt = Wt
        self.half_z = float(half_z)
        self.config = config
        self.gamma = float(gamma)
        dim, n = Wt.shape
        self.x = np.empty(dim)
        self.d = np.empty(n)
        self.ctr = np.zeros(N_COUNTERS, dtype=np.int64)
        self.cache = new_pose_cache(n)
        self._origin: tuple[float, ...] | None = None
        self.rho = np.zeros(1)
        self.totals = np.zeros(1)

    def warm_up(self) -> None:
        """Run both loops once on scratch copies of the env's buffers and a scratch learner,
        so that numba compiles them (or loads them from its disk cache) now: a first episode's
        recorded wall time is then the episode's, not the compiler's. Changes nothing else."""
        from .sarsa import SmdpSarsa

        r = self.robot
        scratch = CompiledLoops(
            copy_robot(r),
            self.Wt,
            half_z=self.half_z,
            config=self.config,
            gamma=self.gamma,
        )
        scratch.load_scan()
        scratch.option(0, 0, 3)
        for condition in ("A0", "A1"):
            scratch.episode(condition, SmdpSarsa(self.Wt.shape[1], NUM_ACTIONS), 0, 0, 3)

    def load_scan(self) -> None:
        """Take the env's current scan as the loops' input (after a Python-side reset). The
        cached distances belong to one lattice: a new origin (a noisy start) empties the
        cache."""
        state = self.robot.state
        origin = (state[kw.OX], state[kw.OY], state[kw.TH0], state[kw.LATTICE])
        if origin != self._origin:
            self.cache[2][:] = False
            self.cache[3][0] = 0
            self._origin = origin
        _to_mm(self.robot.ranges, self.x)
        sq_distances(self.Wt, self.x, self.d)

    def option(self, k: int, env_steps: int, max_steps: int) -> OptionResult:
        """A1 option k (``k = -1``: hill-climbing alone) from the env's current state."""
        c = self.config
        ctr = self.ctr
        ctr[ENV_STEPS] = env_steps
        option(
            self.robot,
            self.Wt,
            self.half_z,
            k,
            c.tf_max_steps,
            c.hc_max_steps,
            c.hc_margin,
            HC_RULES.index(c.hc_rule),
            self.gamma,
            max_steps,
            ctr,
            self.rho,
            self.x,
            self.d,
            self.cache,
        )
        return OptionResult(
            tau=int(ctr[TAU]),
            rho=float(self.rho[0]),
            collisions=int(ctr[COLLISIONS]),
            reason=REASONS[ctr[REASON]],
            tf_reason=REASONS[ctr[TF_REASON]] if ctr[TF_REASON] >= 0 else "",
            winner=int(ctr[WINNER]),
            terminated=bool(ctr[TERMINATED]),
            truncated=bool(ctr[TRUNCATED]),
        )

    def episode(
        self, condition: str, learner: Any, s: int, env_steps: int, max_steps: int, ret: float = 0.0
    ) -> tuple[int, float, int, int, bool, bool]:
        """The rest of an A0 or A1 episode from state ``s`` and return ``ret`` in one compiled
        call; returns (steps, return, decisions, collisions, terminated, truncated) and leaves
        the learner (Q, traces, RNG, last τ) where the Python learner would."""
        cfg = learner.config
        sarsa = np.array([cfg.lam, cfg.alpha, cfg.gamma, float(cfg.truncation_is_terminal)])
        ctr = self.ctr
        ctr[ENV_STEPS] = env_steps
        self.totals[0] = ret
        common = (learner.Q, learner.e, learner.rng.state, sarsa, s, max_steps, ctr, self.totals)
        if condition == "A0":
            a0_episode(self.robot, self.Wt, *common, self.x, self.d, self.cache)
            last_tau = 1
        else:
            c = self.config
            a1_episode(
                self.robot,
                self.Wt,
                self.half_z,
                c.tf_max_steps,
                c.hc_max_steps,
                c.hc_margin,
                HC_RULES.index(c.hc_rule),
                *common,
                self.x,
                self.d,
                self.cache,
            )
            last_tau = int(ctr[LAST_TAU])
        learner._last_tau = last_tau if ctr[DECISIONS] else 0
        return (
            int(ctr[TAU]),
            float(self.totals[0]),
            int(ctr[DECISIONS]),
            int(ctr[COLLISIONS]),
            bool(ctr[TERMINATED]),
            bool(ctr[TRUNCATED]),
        )
