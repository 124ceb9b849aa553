"""SODA's hot loops in compiled code: a whole A0 episode, or one A1 option (TF then HC), on
preallocated buffers, entering Python once per episode (A0) or per option (A1).

They are the readable Python of :mod:`soda_bench.agents.options` and
:mod:`soda_bench.agents.sarsa` written again over arrays, step for step and operation for
operation, so that a test holds them to the same decisions, τ, ρ, Q-tables, RNG draws and
episode records. They step the env through the compiled world it hands out
(``env.kernel()``, a :class:`soda_bench.world.Robot`): the world's arrays and functions, never
MuJoCo. Exact shortcuts keep them fast, all resting on kinematic lattice poses being
bit-identical whatever the path (so casting again would give the same bits): a probe's reverse
returns to the saved scan of the pose before it, the best move of a hill-climbing round goes to
the saved scan of its probe, and f_ds is computed once per pose.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from .. import world as kw
from ..protocol import NUM_ACTIONS
from .features import activation_of, argmin, sq_distances
from .interface import MM_PER_M
from .options import (
    COLLISION,
    CONVERGED,
    EPISODE_END,
    HC_CAP,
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

# Slots of the int64 counters of one option (or one A0 episode).
TAU, COLLISIONS, TERMINATED, TRUNCATED, ENV_STEPS, REASON, TF_REASON, WINNER, DECISIONS = range(9)
N_COUNTERS = 9

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _to_mm(ranges: np.ndarray, x: np.ndarray) -> None:
    for i in range(ranges.shape[0]):
        x[i] = np.float64(ranges[i]) * MM_PER_M  # scan_to_mm: float32 metres -> float64 mm


@_jit
def _winner(Wt: np.ndarray, x: np.ndarray, d: np.ndarray) -> int:
    sq_distances(Wt, x, d)
    return argmin(d)


@_jit
def _activation(Wt: np.ndarray, x: np.ndarray, d: np.ndarray, unit: int, half_z: float) -> float:
    sq_distances(Wt, x, d)
    return activation_of(d, unit, half_z)


@_jit
def _act(robot, a, gamma, max_steps, ctr, rho, x, saved) -> bool:
    """One env step inside an option (OptionRunner._act over ScanEnv.step). ``saved``, when it
    has rows, is the scan (raw, ranges, mm) of the pose the step returns to (a probe's
    reverse) or goes to again (the best move after its probe): kinematic lattice poses are
    bit-identical whatever the path, so it is the scan a cast would give."""
    world, state, raw, ranges = robot
    if saved.shape[0]:
        collided = kw.move(world, state, a)
        if not collided:  # back on the pose before the probe: its scan, bit for bit
            raw[:] = saved[0]
            for i in range(ranges.shape[0]):
                ranges[i] = np.float32(saved[1, i])
            x[:] = saved[2]
        code = 1 if collided else 0
        if kw.within_goal(world, state[kw.X], state[kw.Y]):
            code |= 2
    else:
        code = kw.step(world, state, a, raw, ranges)
        _to_mm(ranges, x)
    r = kw.reward_of(world, code)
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
    return (code & 1) == 1


@_jit
def _finish(Wt, x, d, ctr, reason) -> None:
    ctr[REASON] = reason
    ctr[WINNER] = _winner(Wt, x, d)


@_jit
def _over(ctr) -> bool:
    return ctr[TERMINATED] != 0 or ctr[TRUNCATED] != 0


@_jit
def trajectory_follow(robot, Wt, a, tf_max, gamma, max_steps, ctr, rho, x, d) -> None:
    """OptionRunner.trajectory_follow."""
    none = np.empty((0, 0))
    w = _winner(Wt, x, d)
    for _ in range(tf_max):
        collided = _act(robot, a, gamma, max_steps, ctr, rho, x, none)
        if _over(ctr):
            _finish(Wt, x, d, ctr, _EPISODE_END)
            return
        if collided:
            _finish(Wt, x, d, ctr, _COLLISION)
            return
        if _winner(Wt, x, d) != w:
            _finish(Wt, x, d, ctr, _WINNER_CHANGED)
            return
    _finish(Wt, x, d, ctr, _TF_CAP)


@_jit
def _save(saved, raw, ranges, x) -> None:
    saved[0] = raw
    for i in range(ranges.shape[0]):
        saved[1, i] = ranges[i]
    saved[2] = x


@_jit
def hill_climb(robot, Wt, half_z, hc_max, gamma, max_steps, ctr, rho, x, d, saved, acts) -> None:
    """OptionRunner.hill_climb. ``saved`` (5, 3, 180) is scratch for the scans (raw, ranges,
    mm) of the pose before the probes (row 0) and after probe j (row 1 + j), ``acts`` (4,) for
    f_ds after each probe: the best move goes where its probe went, so its scan, and the
    next round's f_ds before probing, are the probe's."""
    none = np.empty((0, 0))
    _, _, raw, ranges = robot
    ds = _winner(Wt, x, d)
    cap = ctr[TAU] + hc_max
    before = _activation(Wt, x, d, ds, half_z)
    while True:
        best, best_delta = -1, 0.0
        _save(saved[0], raw, ranges, x)  # every probe of a round starts from here
        for j in range(NUM_ACTIONS):
            if ctr[TAU] >= cap:
                _finish(Wt, x, d, ctr, _HC_CAP)
                return
            collided = _act(robot, j, gamma, max_steps, ctr, rho, x, none)
            if _over(ctr):
                _finish(Wt, x, d, ctr, _EPISODE_END)
                return
            if collided:
                continue  # it did not move: Δ = −∞, nothing to reverse
            acts[j] = _activation(Wt, x, d, ds, half_z)
            delta = acts[j] - before
            _save(saved[1 + j], raw, ranges, x)
            _act(robot, _REVERSE[j], gamma, max_steps, ctr, rho, x, saved[0])
            if _over(ctr):
                _finish(Wt, x, d, ctr, _EPISODE_END)
                return
            if delta > best_delta:
                best, best_delta = j, delta
        if best < 0:
            _finish(Wt, x, d, ctr, _CONVERGED)
            return
        if ctr[TAU] >= cap:
            _finish(Wt, x, d, ctr, _HC_CAP)
            return
        _act(robot, best, gamma, max_steps, ctr, rho, x, saved[1 + best])
        if _over(ctr):
            _finish(Wt, x, d, ctr, _EPISODE_END)
            return
        before = acts[best]


@_jit
def option(robot, Wt, half_z, k, tf_max, hc_max, gamma, max_steps, ctr, rho, x, d, saved, acts):
    """OptionRunner.option: TF on a_k, then HC on the winner it ended in; ``k < 0`` is HC
    alone (the initial hill-climb)."""
    ctr[TAU] = ctr[COLLISIONS] = ctr[TERMINATED] = ctr[TRUNCATED] = 0
    ctr[TF_REASON] = -1
    rho[0] = 0.0
    if k >= 0:
        trajectory_follow(robot, Wt, k, tf_max, gamma, max_steps, ctr, rho, x, d)
        ctr[TF_REASON] = ctr[REASON]
        if _over(ctr):
            return
    hill_climb(robot, Wt, half_z, hc_max, gamma, max_steps, ctr, rho, x, d, saved, acts)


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
    for i in range(Q.shape[0]):
        for j in range(Q.shape[1]):
            e[i, j] *= decay
    e[s, o] = 1.0
    for i in range(Q.shape[0]):
        for j in range(Q.shape[1]):
            Q[i, j] += e[i, j] * step
    return -1 if end else o_next


@_jit
def a0_episode(robot, Wt, Q, e, rng, sarsa, s, max_steps, ctr, totals, x, d) -> None:
    """The rest of an A0 episode from state ``s``: begin_episode, then one-step options and
    Sarsa updates until the episode ends. ``ctr[ENV_STEPS]`` is the env's step count and
    ``totals[0]`` the return so far on entry; on exit ``ctr[TAU]`` holds the primitive steps,
    ``ctr[COLLISIONS]`` the collisions, ``ctr[DECISIONS]`` the decisions, and ``totals[0]``
    the return (summed on from its entry value, in the Python agent's order)."""
    none = np.empty((0, 0))
    one_step = np.zeros(N_COUNTERS, dtype=np.int64)
    rho = np.zeros(1)
    one_step[ENV_STEPS] = ctr[ENV_STEPS]
    e[:, :] = 0.0
    last_tau = 0
    o = greedy(Q, s, rng)
    ret = totals[0]
    steps = collisions = decisions = 0
    while o >= 0:
        one_step[TAU] = one_step[COLLISIONS] = 0
        rho[0] = 0.0
        _act(robot, o, sarsa[2], max_steps, one_step, rho, x, none)
        s_next = _winner(Wt, x, d)
        decisions += 1
        steps += 1
        ret += rho[0]
        collisions += one_step[COLLISIONS]
        terminated = one_step[TERMINATED] != 0
        truncated = one_step[TRUNCATED] != 0
        o = sarsa_update(Q, e, rng, sarsa, last_tau, s, o, rho[0], 1, s_next, terminated, truncated)
        last_tau = 1
        s = s_next
    ctr[TAU] = steps
    ctr[COLLISIONS] = collisions
    ctr[DECISIONS] = decisions
    ctr[TERMINATED] = one_step[TERMINATED]
    ctr[TRUNCATED] = one_step[TRUNCATED]
    ctr[ENV_STEPS] = one_step[ENV_STEPS]
    ctr[WINNER] = s
    totals[0] = ret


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
        self.saved = np.empty((1 + NUM_ACTIONS, 3, dim))
        self.acts = np.empty(NUM_ACTIONS)
        self.ctr = np.zeros(N_COUNTERS, dtype=np.int64)
        self.rho = np.zeros(1)
        self.totals = np.zeros(1)

    def load_scan(self) -> None:
        """Take the env's current scan as the loops' input (after a Python-side reset)."""
        _to_mm(self.robot.ranges, self.x)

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
            self.gamma,
            max_steps,
            ctr,
            self.rho,
            self.x,
            self.d,
            self.saved,
            self.acts,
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

    def a0_episode(
        self, learner: Any, s: int, env_steps: int, max_steps: int, ret: float = 0.0
    ) -> tuple[int, float, int, int, bool, bool]:
        """The rest of an A0 episode from state ``s`` and return ``ret``; returns (steps,
        return, decisions, collisions, terminated, truncated) and leaves the learner (Q,
        traces, RNG) where the Python learner would."""
        cfg = learner.config
        sarsa = np.array([cfg.lam, cfg.alpha, cfg.gamma, float(cfg.truncation_is_terminal)])
        ctr = self.ctr
        ctr[ENV_STEPS] = env_steps
        self.totals[0] = ret
        a0_episode(
            self.robot,
            self.Wt,
            learner.Q,
            learner.e,
            learner.rng.state,
            sarsa,
            s,
            max_steps,
            ctr,
            self.totals,
            self.x,
            self.d,
        )
        if ctr[DECISIONS]:
            learner._last_tau = 1
        return (
            int(ctr[TAU]),
            float(self.totals[0]),
            int(ctr[DECISIONS]),
            int(ctr[COLLISIONS]),
            bool(ctr[TERMINATED]),
            bool(ctr[TRUNCATED]),
        )
