"""A2's learned climbs (:mod:`soda_bench.agents.learned_hc`) in compiled code: a whole A2
episode (its options: trajectory-following, then ds's climb, probe or learned, each step a
Q-learning sample or a training scan of ds's local GNG, the local GNG's training when ds has
its scans; the SMDP Sarsa updates between options) in one call.

It is :class:`~soda_bench.agents.learned_hc.LearnedHillClimbing` written again over arrays,
step for step and draw for draw, on the buffers and the pose cache of
:class:`~soda_bench.agents.fast.CompiledLoops`; a test holds it to the reference's episodes
and checkpoints. :class:`ClimbArrays` holds every distinctive state's climber as rows of
arrays (``ds`` = the global unit) and converts to and from the reference's ``Climber``
objects, which stay the form of a checkpoint.

Where the reference reads the scan (a climb step's local state or training scan), the
compiled climb casts it when the pose cache left it behind: a climb needs the scan itself,
not only the distances the cache keeps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import world as kw
from ..jit import compiled
from ..noise import copy_robot
from ..protocol import NUM_ACTIONS
from .fast import (
    _CONVERGED,
    _EPISODE_END,
    _HC_CAP,
    COLLISIONS,
    DECISIONS,
    ENV_STEPS,
    LAST_TAU,
    REASON,
    TAU,
    TERMINATED,
    TF_REASON,
    TRUNCATED,
    CompiledLoops,
    _finish,
    _over,
    _sync_scan,
    act_code,
    smdp_begin,
    smdp_end,
    smdp_step,
    trajectory_follow,
)
from .features import FeatureMap, activation_of, argmin, nearest_within, sq_distances
from .gng import C_UNITS, GNGArrays, gng_step, pairwise_sum
from .interface import MM_PER_M
from .learned_hc import CAPPED, PROBE_PEAKS, Climber, LearnedHillClimbing, new_local_gng
from .rng import draw_index, draw_unit

_jit = compiled()
_alloc = compiled(allocates=True)
_REVERSE = np.array([1, 0, 3, 2], dtype=np.int64)  # protocol.REVERSE
_LEARNED_QUIT = 7  # fast.REASONS has 7 codes; a learned climb that chose quit is the 8th
_QUIT = NUM_ACTIONS
_CAPPED = CAPPED

# ``hc``, the climbers as ClimbArrays.arrays() hands them to the compiled functions, by index:
# 0 ints, 1 probe peaks, 2 recent misses, 3 Q, 4 N, 5 local prototypes (ds, D, units), 6 scans,
# 7 fpar, 8 ipar, 9 a local GNG's template, 10 scratch distances, 11 probe steps, 12 C (imitate),
# policy="replay": 13 remembered starts (ds, memory, D: float32 metres), 14 their moves (ds,
# memory, hc_max), 15 their lengths, 16 the moves of the probe climb in progress, 17 its start.
# Columns of ClimbArrays.ints: one row per distinctive state.
(ORDER, UPDATES, WAIT, LEARNED, PROBES, SCANS, UNITS, PEAKS, RECENT, PSTEPS, STREAK, DISTRUSTS,
 SETTLED, MEMORY) = range(14)  # fmt: skip
N_INTS = 14
# ClimbArrays.fpar and .ipar
F_GAIN, F_ALPHA, F_EPSILON, F_MARGIN, F_TOLERANCE = range(5)
(I_TRUST, I_MISSES, I_RETRY, I_LOCAL_SCANS, I_PASSES, I_FINISH_PROBE, I_ENABLED, I_CREATED,
 I_JUDGE_COST, I_IMITATE, I_CONTEXTS, I_CONTEXT, I_SETTLE, I_GIVE_UP,
 I_REPLAY) = range(15)  # fmt: skip
# I_CONTEXT: the climb in progress's context (LearnedHillClimbing.context), not a setting.


@_jit
def _local_winner(hc, ds, x) -> int:
    """The local GNG's winner of scan ``x`` (ds is frozen): FeatureMap.winner."""
    ints, lWt, ld = hc[0], hc[5], hc[10]
    n = ints[ds, UNITS]
    out = ld[:n]
    sq_distances(lWt[ds, :, :n], x, out)
    return argmin(out)


@_jit
def _state(hc, ds, x) -> int:
    """LearnedHillClimbing._state of scan ``x`` (ds is frozen)."""
    ipar = hc[8]
    return _local_winner(hc, ds, x) * ipar[I_CONTEXTS] + ipar[I_CONTEXT]


@_alloc
def _freeze(hc, ds) -> None:
    """LearnedHillClimbing._freeze: ds's local GNG trained on its scans, then fixed."""
    ints, Q, N, lWt, scans, ipar, tmpl = hc[0], hc[3], hc[4], hc[5], hc[6], hc[8], hc[9]
    n, passes = ipar[I_LOCAL_SCANS], ipar[I_PASSES]
    dim = scans.shape[2]
    cap = tmpl.E.shape[0]
    W = np.zeros((cap, dim))
    WT = np.zeros((dim, cap))
    xrow = np.empty(dim)
    for k in range(2):  # EquilibriumGNG's two initial units: scans 0 and n // 2
        row = 0 if k == 0 else n // 2
        for j in range(dim):
            v = np.float64(scans[ds, row, j]) * MM_PER_M
            W[k, j] = v
            WT[j, k] = v
    counters = np.zeros(4, dtype=np.int64)
    counters[C_UNITS] = 2
    net = GNGArrays(
        W,
        WT,
        np.zeros(cap),
        np.full((cap, cap), -1, dtype=np.int64),
        counters,
        tmpl.fparams,
        tmpl.iparams,
        tmpl.plan,
        tmpl.dist,
        tmpl.acc,
        tmpl.stack,
        tmpl.nbrs,
    )
    for _ in range(passes):
        for i in range(n):
            for j in range(dim):
                xrow[j] = np.float64(scans[ds, i, j]) * MM_PER_M
            gng_step(net, xrow)
    units = counters[C_UNITS]
    for u in range(units):
        for j in range(dim):
            lWt[ds, j, u] = W[u, j]
    ints[ds, UNITS] = units
    ints[ds, SCANS] = 0
    Q[ds, :, :] = 0.0
    hc[12][ds, :, :] = 0
    N[ds, :, :] = 0


@_jit
def _climb_step(
    robot, a, ds, hc, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh, rise
):  # fmt: skip
    """LearnedHillClimbing._step: one primitive step of a climb from ds (OptionRunner.act),
    learned from; returns whether it collided and the rise in ds's activation, which is
    computed only where the caller reads it (``rise``) or Q learns from it (0.0 otherwise:
    a remembered climb's reverses read no activation, as the paper's climb reads none)."""
    ints, Q, N, scans, fpar, ipar = hc[0], hc[3], hc[4], hc[6], hc[7], hc[8]
    _sync_scan(robot, x, fresh)  # the scan before the step: its local state, or a scan to keep
    frozen = ints[ds, UNITS] > 0
    replay = ipar[I_REPLAY] != 0  # a remembered climb keeps no local state
    learns = frozen and ints[ds, SETTLED] == 0 and not replay
    f0 = activation_of(d, ds, half_z) if rise or learns else 0.0
    s0 = _state(hc, ds, x) if frozen else -1
    if not frozen and not replay:
        ranges = robot[3]
        row = ints[ds, SCANS]
        for j in range(ranges.shape[0]):
            scans[ds, row, j] = ranges[j]
    code = act_code(robot, a, gamma, max_steps, ctr, rho, Wt, x, d, cache, fresh)
    f1 = activation_of(d, ds, half_z) if rise or learns else 0.0
    if ints[ds, SETTLED] != 0 or replay:
        pass  # its climb is fixed, or remembered whole
    elif frozen:
        r = fpar[F_GAIN] * (f1 - f0) + kw.reward_of(robot[0], code)
        N[ds, s0, a] += 1
        alpha = fpar[F_ALPHA]
        q = Q[ds, s0, a]
        if alpha == 0:
            Q[ds, s0, a] = q + (r - q) / N[ds, s0, a]
        elif N[ds, s0, a] > 1:
            Q[ds, s0, a] = q + alpha * (r - q)
        else:
            Q[ds, s0, a] = q + (r - q)
        ints[ds, UPDATES] += 1
    else:
        ints[ds, SCANS] += 1
        if ints[ds, SCANS] >= ipar[I_LOCAL_SCANS]:
            _freeze(hc, ds)
    return (code & 1) == 1, f1 - f0


@_jit
def _move(robot, a, ds, hc, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh) -> bool:
    """LearnedHillClimbing._move: a climbing move, then the climb's context; whether it
    collided."""
    ipar = hc[8]
    hit, rise = _climb_step(
        robot, a, ds, hc, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh,
        ipar[I_CONTEXTS] > 1,
    )  # fmt: skip
    if ipar[I_CONTEXTS] > 1:
        ipar[I_CONTEXT] = 1 + a + (0 if rise > 0 else NUM_ACTIONS)
    return hit


@_jit
def _find(hc, ds, scan) -> int:
    """The row of ds's remembered climb that started at ``scan`` (float32 metres), or -1;
    with a tolerance (learned_hc.tolerance, mm RMS a beam), the nearest within it."""
    ints, starts, fpar = hc[0], hc[13], hc[7]
    tol = fpar[F_TOLERANCE]
    if tol > 0.0:
        return nearest_within(starts[ds], ints[ds, MEMORY], scan, tol * tol)
    for i in range(ints[ds, MEMORY]):
        same = True
        for j in range(scan.shape[0]):
            if starts[ds, i, j] != scan[j]:
                same = False
                break
        if same:
            return i
    return -1


@_alloc  # copies of two rows (a recall, once a climb)
def _to_end(hc, ds, i) -> None:
    """Make ds's remembered climb ``i`` the most recently used (Climber.recall's move)."""
    ints, starts, routes, lengths = hc[0], hc[13], hc[14], hc[15]
    last = ints[ds, MEMORY] - 1
    start = starts[ds, i].copy()
    route = routes[ds, i].copy()
    n = lengths[ds, i]
    for k in range(i, last):
        starts[ds, k] = starts[ds, k + 1]
        routes[ds, k] = routes[ds, k + 1]
        lengths[ds, k] = lengths[ds, k + 1]
    starts[ds, last] = start
    routes[ds, last] = route
    lengths[ds, last] = n


@_jit
def _remember(hc, ds, moves) -> None:
    """Climber.remember: the probe climb just ended (its start and ``moves`` moves in the
    scratch rows), as ds's most recently used."""
    ints, starts, routes, lengths, taken, start = hc[0], hc[13], hc[14], hc[15], hc[16], hc[17]
    i = _find(hc, ds, start)
    if i < 0 and ints[ds, MEMORY] == starts.shape[1]:
        i = 0  # full: the least recently used is forgotten, its row taken for this climb
    if i >= 0:
        _to_end(hc, ds, i)
    else:
        ints[ds, MEMORY] += 1
    n = ints[ds, MEMORY] - 1
    kw.copy_into(start, starts[ds, n])
    kw.copy_into(taken[:moves], routes[ds, n, :moves])
    lengths[ds, n] = moves


@_jit
def _probe_steps(robot, ds, hc, cap, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh):
    """LearnedHillClimbing._probe_steps up to the climb's step ``cap``: (why it ended, its
    climbing moves, the actions a replaying ds would remember: in hc[16])."""
    ints, ipar, C, taken = hc[0], hc[8], hc[12], hc[16]
    replay = ipar[I_REPLAY] != 0
    moves = 0
    while True:
        best, best_delta = -1, 0.0
        s = -1  # the round's local state, whose choice an imitating climb learns
        if ipar[I_IMITATE] != 0 and ints[ds, UNITS] > 0:
            _sync_scan(robot, x, fresh)
            s = _state(hc, ds, x)
        for j in range(NUM_ACTIONS):
            if ctr[TAU] >= cap:
                return _HC_CAP, moves, moves
            hit, delta = _climb_step(
                robot, j, ds, hc, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh, True
            )
            if _over(ctr):
                if replay:
                    taken[moves] = j
                return _EPISODE_END, moves, moves + 1
            if hit:
                continue
            _climb_step(
                robot, _REVERSE[j], ds, hc, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache,
                fresh, False,
            )  # fmt: skip
            if _over(ctr):
                if replay:
                    taken[moves] = j
                    taken[moves + 1] = _REVERSE[j]
                return _EPISODE_END, moves, moves + 2
            if delta > best_delta:
                best, best_delta = j, delta
        if best < 0:
            if s >= 0:
                C[ds, s, _QUIT] += 1
            return _CONVERGED, moves, moves
        if ctr[TAU] >= cap:
            return _HC_CAP, moves, moves
        if s >= 0:
            C[ds, s, best] += 1
        _move(robot, best, ds, hc, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh)
        if replay:
            taken[moves] = best
        moves += 1
        if _over(ctr):
            return _EPISODE_END, moves, moves


@_jit
def _ring_push(ring, ints, ds, col, v) -> None:
    """``[*ring[-(len - 1):], v]`` on ds's row of a ring that keeps its last ``len``."""
    n = ints[ds, col]
    if n == ring.shape[1]:
        for i in range(n - 1):
            ring[ds, i] = ring[ds, i + 1]
        n -= 1
    ring[ds, n] = v
    ints[ds, col] = n + 1


@_jit
def _judge(hc, ds, missed) -> None:
    """LearnedHillClimbing._judge over ds's ring of its last ``window`` learned climbs."""
    ints, recent, ipar = hc[0], hc[2], hc[8]
    if ints[ds, SETTLED] != 0:
        return
    _ring_push(recent, ints, ds, RECENT, missed)  # its row is ``window`` long
    ints[ds, STREAK] = 0 if missed else ints[ds, STREAK] + 1
    total = 0
    for i in range(ints[ds, RECENT]):
        total += recent[ds, i]
    if total >= ipar[I_MISSES]:
        ints[ds, WAIT] = ipar[I_RETRY]
        ints[ds, RECENT] = 0
        ints[ds, DISTRUSTS] += 1
    elif ipar[I_SETTLE] > 0 and ints[ds, STREAK] >= ipar[I_SETTLE]:
        ints[ds, SETTLED] = 1


@_jit
def _choose(hc, ds, s, rng) -> int:
    """LearnedHillClimbing._choose."""
    ints, Q, N, fpar, ipar, C = hc[0], hc[3], hc[4], hc[7], hc[8], hc[12]
    eps = fpar[F_EPSILON]
    if eps > 0 and ints[ds, SETTLED] == 0 and draw_unit(rng) < eps:
        return np.int64(draw_index(rng, NUM_ACTIONS))  # (an index is typed uint64)
    if ipar[I_IMITATE] != 0:
        most = 0
        for j in range(NUM_ACTIONS + 1):
            most = max(most, C[ds, s, j])
        if most == 0:
            return _QUIT
        count = 0
        for j in range(NUM_ACTIONS + 1):
            count += C[ds, s, j] == most
        pick = np.int64(0) if count == 1 else np.int64(draw_index(rng, count))
        for j in range(NUM_ACTIONS + 1):
            if C[ds, s, j] == most:
                if pick == 0:
                    return np.int64(j)
                pick -= 1
        return _QUIT  # not reached
    top = -np.inf
    for j in range(NUM_ACTIONS):
        if N[ds, s, j] > 0 and Q[ds, s, j] > top:
            top = Q[ds, s, j]
    if not top > 0.0:
        return _QUIT
    count = 0
    first = -1
    for j in range(NUM_ACTIONS):
        if N[ds, s, j] > 0 and Q[ds, s, j] == top:
            count += 1
            if first < 0:
                first = j
    if count == 1:
        return first
    pick = draw_index(rng, count)
    for j in range(NUM_ACTIONS):
        if N[ds, s, j] > 0 and Q[ds, s, j] == top:
            if pick == 0:
                return j
            pick -= 1
    return first  # not reached


@_jit
def climb(robot, hc, rng, hc_max, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh):
    """LearnedHillClimbing.climb from where the robot stands (``d``: its distances)."""
    ints, peaks, fpar, ipar, psteps = hc[0], hc[1], hc[7], hc[8], hc[11]
    ds = argmin(d)
    ipar[I_CONTEXT] = 0
    if ints[ds, ORDER] < 0:  # its Climber is created now (the reference's setdefault)
        ints[ds, ORDER] = ipar[I_CREATED]
        ipar[I_CREATED] += 1
    replay = ipar[I_REPLAY] != 0
    trusted = (
        ipar[I_ENABLED] != 0
        and (replay or (ints[ds, UNITS] > 0 and ints[ds, UPDATES] >= ipar[I_TRUST]))
        and ints[ds, WAIT] == 0
        and not (ipar[I_GIVE_UP] > 0 and ints[ds, DISTRUSTS] >= ipar[I_GIVE_UP])
    )
    start = ctr[TAU]
    cap = start + hc_max
    route = -1
    if replay:
        _sync_scan(robot, x, fresh)  # the climb's start: a remembered one, or one to keep
        if trusted:
            route = _find(hc, ds, robot[3])
            if route >= 0:
                _to_end(hc, ds, route)
                route = ints[ds, MEMORY] - 1
        if route < 0:
            kw.copy_into(robot[3], hc[17])
    if not trusted or (replay and route < 0):
        if not trusted:
            ints[ds, WAIT] = max(0, ints[ds, WAIT] - 1)
        reason, _, taken = _probe_steps(
            robot, ds, hc, cap, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh
        )
        if replay and (reason != _EPISODE_END or ctr[TERMINATED]):
            if reason == _HC_CAP:
                hc[16][taken] = _CAPPED
                taken += 1
            _remember(hc, ds, taken)
        ints[ds, PROBES] += 1
        if reason == _CONVERGED:
            _ring_push(peaks, ints, ds, PEAKS, activation_of(d, ds, half_z))
            if ipar[I_JUDGE_COST] != 0:
                _ring_push(psteps, ints, ds, PSTEPS, float(ctr[TAU] - start))
        _finish(d, ctr, reason)
        return
    # The learned climb (LearnedHillClimbing._learned, or _replay).
    reason = _LEARNED_QUIT
    if replay:
        for k in range(hc[15][ds, route]):
            m = np.int64(hc[14][ds, route, k])
            if ctr[TAU] >= cap or m == _CAPPED:
                reason = _HC_CAP
                break
            hit = _move(
                robot, m, ds, hc, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh
            )
            if _over(ctr):
                reason = _EPISODE_END
                break
            if hit:
                break
    else:
        while True:
            if ctr[TAU] >= cap:
                reason = _HC_CAP
                break
            if argmin(d) != ds:
                break  # climbed out of ds's region
            _sync_scan(robot, x, fresh)
            a = _choose(hc, ds, _state(hc, ds, x), rng)
            if a == _QUIT:
                break
            _move(robot, a, ds, hc, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh)
            if _over(ctr):
                reason = _EPISODE_END
                break
    ints[ds, LEARNED] += 1
    if replay and reason == _HC_CAP:  # a replayed climb that the cap had cut off
        _finish(d, ctr, reason)
        return
    if ipar[I_FINISH_PROBE] != 0 and reason != _EPISODE_END:
        moves = 0
        if reason != _HC_CAP:
            reason, moves, _ = _probe_steps(
                robot, ds, hc, cap, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh
            )
        if reason == _HC_CAP:
            _judge(hc, ds, True)
        elif reason != _EPISODE_END:
            n = ints[ds, PSTEPS]
            if ipar[I_JUDGE_COST] != 0 and n > 0:
                _judge(hc, ds, ctr[TAU] - start > pairwise_sum(psteps[ds], n) / n)
            else:
                _judge(hc, ds, moves > 0)
        _finish(d, ctr, reason)
        return
    n = ints[ds, PEAKS]
    if reason != _EPISODE_END and n > 0 and not replay:
        peak = pairwise_sum(peaks[ds], n) / n  # np.mean of the list, bit for bit
        _judge(hc, ds, activation_of(d, ds, half_z) < peak - fpar[F_MARGIN])
    _finish(d, ctr, reason)


@_alloc
def a2_option(robot, hc, rng, k, tf_max, hc_max, gamma, max_steps, ctr, rho, Wt, half_z, x, d,
              cache) -> None:  # fmt: skip
    """OptionRunner.option with A2's climb (fast.option's entry and exit)."""
    fresh = np.ones(1, dtype=np.bool_)
    ctr[TAU] = ctr[COLLISIONS] = ctr[TERMINATED] = ctr[TRUNCATED] = 0
    ctr[TF_REASON] = -1
    rho[0] = 0.0
    trajectory_follow(robot, Wt, k, tf_max, gamma, max_steps, ctr, rho, x, d, cache, fresh)
    ctr[TF_REASON] = ctr[REASON]
    if not _over(ctr):
        climb(robot, hc, rng, hc_max, gamma, max_steps, ctr, rho, Wt, half_z, x, d, cache, fresh)
    _sync_scan(robot, x, fresh)


@_alloc
def a2_episode(robot, hc, hc_rng, Wt, half_z, tf_max, hc_max, Q, e, rng, sarsa, s, max_steps,
               ctr, totals, x, d, cache) -> None:  # fmt: skip
    """fast.a1_episode with A2's options (entry and exit as there)."""
    opt, rho, acc, o = smdp_begin(Q, e, rng, s, ctr)
    while o >= 0:
        a2_option(
            robot, hc, hc_rng, o, tf_max, hc_max, sarsa[2], max_steps, opt, rho, Wt, half_z, x,
            d, cache,
        )  # fmt: skip
        o, s = smdp_step(Q, e, rng, sarsa, s, o, opt, rho, acc, totals)
    smdp_end(ctr, acc, opt, s)


class ClimbArrays:
    """Every distinctive state's climber as arrays, for :func:`a2_episode`.

    Rows are global units (``ds``); ``ints[ds, ORDER]`` is the order in which ds's climber was
    created (-1: not yet), so that the reference's dict of climbers, and a checkpoint, come
    back in the same order. Training scans are kept as the env's float32 metres: the float64
    millimetres the reference keeps are exactly those times 1000.
    """

    def __init__(self, climbing: LearnedHillClimbing, *, hc_max_steps: int) -> None:
        cfg = climbing.config
        dim, n_units = climbing.features.Wt.shape
        self.climbing = climbing
        # A local GNG as the reference's _freeze makes it: its parameters, capacity, scratch.
        tmpl = new_local_gng(cfg, np.zeros((2, dim)))
        self.tmpl = tmpl.arrays(cfg.local_scans * cfg.local_passes)
        cap = self.tmpl.E.shape[0]
        states = cap * cfg.contexts  # a local unit's rows: one per context
        self.ints = np.zeros((n_units, N_INTS), dtype=np.int64)
        self.ints[:, ORDER] = -1
        self.peaks = np.zeros((n_units, PROBE_PEAKS))
        self.psteps = np.zeros((n_units, PROBE_PEAKS))  # whole numbers: np.mean's sum of them
        self.recent = np.zeros((n_units, cfg.window), dtype=np.int64)
        self.Q = np.zeros((n_units, states, NUM_ACTIONS))
        self.N = np.zeros((n_units, states, NUM_ACTIONS), dtype=np.int64)
        self.C = np.zeros((n_units, states, NUM_ACTIONS + 1), dtype=np.int64)
        self.lWt = np.zeros((n_units, dim, cap))
        self.scans = np.zeros((n_units, cfg.local_scans, dim), dtype=np.float32)
        # policy="replay": ds's remembered climbs (a climb makes at most hc_max_steps moves)
        rows, moves = (cfg.memory, hc_max_steps) if cfg.policy == "replay" else (1, 1)
        self.starts = np.zeros((n_units, rows, dim), dtype=np.float32)
        self.routes = np.zeros((n_units, rows, moves), dtype=np.int8)
        self.lengths = np.zeros((n_units, rows), dtype=np.int64)
        self.taken = np.zeros(moves, dtype=np.int8)
        self.start = np.zeros(dim, dtype=np.float32)
        self.fpar = np.array([cfg.gain, cfg.alpha, cfg.epsilon, cfg.margin, cfg.tolerance])
        self.ipar = np.array(
            [cfg.trust_updates, cfg.misses, cfg.retry_after, cfg.local_scans,
             cfg.local_passes, cfg.finish == "probe", 0, 0, cfg.judge == "cost",
             cfg.policy == "imitate", cfg.contexts, 0, cfg.settle, cfg.give_up,
             cfg.policy == "replay"],
            dtype=np.int64,
        )  # fmt: skip
        self.ld = np.empty(cap)
        self.load()

    def arrays(self) -> tuple[Any, ...]:
        """``hc`` of the compiled functions (its order: the comment at the top)."""
        return (self.ints, self.peaks, self.recent, self.Q, self.N, self.lWt, self.scans,
                self.fpar, self.ipar, self.tmpl, self.ld, self.psteps, self.C, self.starts,
                self.routes, self.lengths, self.taken, self.start)  # fmt: skip

    def load(self) -> None:
        """Take the reference's climbers."""
        cfg = self.climbing.config
        for i, (ds, c) in enumerate(self.climbing.climbers.items()):
            row = self.ints[ds]
            row[ORDER], row[UPDATES], row[WAIT] = i, c.updates, c.wait
            row[LEARNED], row[PROBES] = c.learned_climbs, c.probe_climbs
            row[STREAK], row[DISTRUSTS], row[SETTLED] = c.streak, c.distrusts, c.settled
            row[PEAKS], row[RECENT] = len(c.probe_peaks), len(c.recent)
            self.peaks[ds, : len(c.probe_peaks)] = c.probe_peaks
            row[PSTEPS] = len(c.probe_steps)
            self.psteps[ds, : len(c.probe_steps)] = c.probe_steps
            self.recent[ds, : len(c.recent)] = c.recent
            if c.local is not None:
                assert c.Q is not None and c.N is not None  # frozen
                n = c.local.n_units
                row[UNITS] = n
                self.lWt[ds, :, :n] = c.local.Wt
                rows = n * cfg.contexts
                self.Q[ds, :rows] = c.Q
                self.N[ds, :rows] = c.N
                if c.C is not None:
                    self.C[ds, :rows] = c.C
            else:
                row[SCANS] = len(c.scans)
                if c.scans:
                    self.scans[ds, : len(c.scans)] = (np.stack(c.scans) / MM_PER_M).astype(
                        np.float32
                    )
            row[MEMORY] = len(c.starts)
            for k, (start, route) in enumerate(zip(c.starts, c.routes, strict=True)):
                self.starts[ds, k] = (start / MM_PER_M).astype(np.float32)
                self.routes[ds, k, : len(route)] = route
                self.lengths[ds, k] = len(route)
        self.ipar[I_CREATED] = len(self.climbing.climbers)

    def store(self) -> None:
        """Give the reference its climbers back, as it would have them."""
        z = self.climbing.features.z
        climbers: dict[int, Climber] = {}
        for ds in np.argsort(self.ints[:, ORDER], kind="stable"):
            row = self.ints[ds]
            if row[ORDER] < 0:
                continue
            c = Climber(
                updates=int(row[UPDATES]),
                probe_peaks=self.peaks[ds, : row[PEAKS]].tolist(),
                probe_steps=[int(v) for v in self.psteps[ds, : row[PSTEPS]]],
                recent=[bool(v) for v in self.recent[ds, : row[RECENT]]],
                wait=int(row[WAIT]),
                learned_climbs=int(row[LEARNED]),
                probe_climbs=int(row[PROBES]),
                streak=int(row[STREAK]),
                distrusts=int(row[DISTRUSTS]),
                settled=bool(row[SETTLED]),
            )
            n = int(row[UNITS])
            if n:
                c.local = FeatureMap(np.ascontiguousarray(self.lWt[ds, :, :n].T), z=z)
                rows = n * self.climbing.config.contexts
                c.Q = self.Q[ds, :rows].copy()
                c.N = self.N[ds, :rows].copy()
                if self.climbing.config.policy == "imitate":
                    c.C = self.C[ds, :rows].copy()
            else:
                xs = self.scans[ds, : row[SCANS]].astype(np.float64) * MM_PER_M
                c.scans = list(xs)
            for k in range(int(row[MEMORY])):
                c.starts.append(self.starts[ds, k].astype(np.float64) * MM_PER_M)
                c.routes.append(self.routes[ds, k, : self.lengths[ds, k]].tolist())
            climbers[int(ds)] = c
        self.climbing.climbers = climbers

    def warm_up(self, loops: CompiledLoops) -> None:
        """Run :func:`a2_episode` once on scratch copies (env buffers, climbers, learner), so
        that numba compiles it (or loads it) before an episode's clock starts."""
        from .sarsa import SmdpSarsa

        r = loops.robot
        scratch = CompiledLoops(
            copy_robot(r),
            loops.Wt,
            half_z=loops.half_z,
            config=loops.config,
            gamma=loops.gamma,
        )
        scratch.load_scan()
        c = self.climbing
        hc_max = loops.config.hc_max_steps
        ClimbArrays(LearnedHillClimbing(c.features, c.config), hc_max_steps=hc_max).episode(
            scratch, SmdpSarsa(c.features.n_units, NUM_ACTIONS), 0, 0, 3
        )

    def episode(
        self, loops: CompiledLoops, learner: Any, s: int, env_steps: int, max_steps: int,
        ret: float = 0.0,
    ) -> tuple[int, float, int, int, bool, bool]:  # fmt: skip
        """:meth:`CompiledLoops.episode` for A2."""
        cfg = learner.config
        sarsa = np.array([cfg.lam, cfg.alpha, cfg.gamma, float(cfg.truncation_is_terminal)])
        ctr = loops.ctr
        ctr[ENV_STEPS] = env_steps
        loops.totals[0] = ret
        self.ipar[I_ENABLED] = self.climbing.enabled
        c = loops.config
        a2_episode(
            loops.robot, self.arrays(), self.climbing.rng.state, loops.Wt, loops.half_z,
            c.tf_max_steps, c.hc_max_steps, learner.Q, learner.e, learner.rng.state, sarsa, s,
            max_steps, ctr, loops.totals, loops.x, loops.d, loops.cache,
        )  # fmt: skip
        learner._last_tau = int(ctr[LAST_TAU]) if ctr[DECISIONS] else 0
        return (
            int(ctr[TAU]),
            float(loops.totals[0]),
            int(ctr[DECISIONS]),
            int(ctr[COLLISIONS]),
            bool(ctr[TERMINATED]),
            bool(ctr[TRUNCATED]),
        )
