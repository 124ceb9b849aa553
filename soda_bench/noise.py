"""The compiled real-world challenge: what the robot executes and reads, as machine code.

The one implementation of the challenge's step (:class:`soda_bench.envs.challenge.ChallengeSpec`
says what each value means): the simulation core (:class:`~soda_bench.envs.core.MazeSim`) calls
it for every face of the maze, and the compiled agent loops (:mod:`soda_bench.agents.fast`)
and the GNG's walk call the same functions inside their loops, so the Python reference agent
and the compiled agent draw the same noise in the same order and play the same episodes.

A robot's challenge state is one :class:`Noise` of plain arrays (its spec, its generator,
its stuck beams and delay lines): plain data to copy and checkpoint. The generator is a
counter-based SplitMix64 stream (key, counter), as the learner's tie-breaking stream
(:mod:`soda_bench.agents.rng`), seeded at each episode's reset. In the exact world a robot
carries None instead: numba compiles the loops for it with the challenge's branches pruned
(their arguments are None), so the exact loops pay nothing for it.

Draws, in this order, a step: the command's (one uniform when commands can be lost or
repeated, one normal for slip when the executed command slips), then the observation's (90
draws for range noise, each two beams' normals; one draw per dropped beam and one per beam
that sticks, the geometric gaps between them, plus one; each only when its value is not 0). A
normal is a uniform's quantile (:func:`normal`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import world as kw
from .jit import compiled

# spec: the challenge's values, packed (the order of ChallengeSpec's fields that the step uses)
(
    S_ACTIVE,
    S_RANGE_SIGMA,  # metres
    S_DROP,
    S_STUCK,
    S_STUCK_STEPS,
    S_OBS_DELAY,
    S_SLIP_DRIVE,
    S_SLIP_TURN,
    S_DROP_CMD,
    S_REPEAT_CMD,
    S_ACTION_DELAY,
) = range(11)
NUM_SPEC = 11
# misc: counters of the delay lines and the episode
M_FIRST, M_LAST_CMD, M_SCANS, M_SCAN_HEAD, M_CMDS, M_CMD_HEAD = range(6)
NUM_MISC = 6

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = (np.uint64(v) for v in (30, 27, 31, 11))
_TWO_53 = 9007199254740992.0
DRIVE_SPEED = 0.25  # m/s: the same factors as MazeSim's continuous step, for the same poses
TURN_RATE = math.pi / 2
CONTROL_DT = 0.1

_jit = compiled()
_inline = compiled(inline=True)


class Noise(NamedTuple):
    """One robot's challenge: ``spec`` (float64[NUM_SPEC]; ``spec[S_ACTIVE]`` 0: the exact
    world), ``rng`` (uint64[2]: key, counter), ``held`` (float32[180], what each beam gave
    last), ``stuck`` (int64[180], steps a stuck beam still holds), ``scans`` (float32[D+1,
    180], the observation delay line), ``cmds`` (int64[A+1], the action delay line), ``misc``
    (int64[NUM_MISC])."""

    spec: np.ndarray
    rng: np.ndarray
    held: np.ndarray
    stuck: np.ndarray
    scans: np.ndarray
    cmds: np.ndarray
    misc: np.ndarray


def make_noise(
    *,
    range_noise_mm: float = 0.0,
    drop_prob: float = 0.0,
    stuck_prob: float = 0.0,
    stuck_steps: int = 0,
    obs_delay: int = 0,
    slip_drive: float = 0.0,
    slip_turn: float = 0.0,
    drop_action_prob: float = 0.0,
    repeat_action_prob: float = 0.0,
    action_delay: int = 0,
    active: bool = True,
    num_beams: int = kw.NUM_BEAMS,
) -> Noise:
    """A robot's challenge state for these values (checked by ChallengeSpec: this takes them
    as they are). ``active=False``: the exact world's (inactive) state."""
    spec = np.zeros(NUM_SPEC)
    spec[S_ACTIVE] = 1.0 if active else 0.0
    spec[S_RANGE_SIGMA] = range_noise_mm * 1e-3
    spec[S_DROP] = drop_prob
    spec[S_STUCK] = stuck_prob
    spec[S_STUCK_STEPS] = stuck_steps
    spec[S_OBS_DELAY] = obs_delay
    spec[S_SLIP_DRIVE] = slip_drive
    spec[S_SLIP_TURN] = slip_turn
    spec[S_DROP_CMD] = drop_action_prob
    spec[S_REPEAT_CMD] = repeat_action_prob
    spec[S_ACTION_DELAY] = action_delay
    beams = num_beams if active else 1
    return Noise(
        spec,
        np.zeros(2, dtype=np.uint64),
        np.zeros(beams, dtype=np.float32),
        np.zeros(beams, dtype=np.int64),
        np.zeros((obs_delay + 1, beams), dtype=np.float32),
        np.zeros(action_delay + 1, dtype=np.int64),
        np.zeros(NUM_MISC, dtype=np.int64),
    )


# ---------------------------------------------------------------------------- packed
# One robot's Noise in one float64 buffer, for the one call from Python to compiled code a
# step (MazeSim's): numba's dispatch types each array of a tuple argument in Python, about
# 0.25 µs an array, so seven arrays cost more than the noisy step itself. The buffer starts
# with three counts (beams, the scan and command delay lines' depths), then the arrays in
# Noise's order, each at a whole float64 slot.
_HEADER = 3


@_inline
def _packed_offsets(beams: int, scan_depth: int, cmd_depth: int) -> tuple[int, ...]:
    """Where each of Noise's arrays starts in a packed buffer, and its end."""
    spec = _HEADER
    rng = spec + NUM_SPEC
    held = rng + 2
    stuck = held + (beams + 1) // 2  # float32: two a slot
    scans = stuck + beams
    cmds = scans + (scan_depth * beams + 1) // 2
    misc = cmds + cmd_depth
    return spec, rng, held, stuck, scans, cmds, misc, misc + NUM_MISC


@_inline
def unpack_noise(flat: np.ndarray) -> Noise:
    """The :class:`Noise` a packed buffer holds (:func:`pack_noise`), as views of it."""
    beams, depth, cmd_depth = int(flat[0]), int(flat[1]), int(flat[2])
    o_spec, o_rng, o_held, o_stuck, o_scans, o_cmds, o_misc, end = _packed_offsets(
        beams, depth, cmd_depth
    )
    return Noise(
        flat[o_spec:o_rng],
        flat[o_rng:o_held].view(np.uint64),
        flat[o_held:o_stuck].view(np.float32)[:beams],
        flat[o_stuck:o_scans].view(np.int64),
        flat[o_scans:o_cmds].view(np.float32)[: depth * beams].reshape((depth, beams)),
        flat[o_cmds:o_misc].view(np.int64),
        flat[o_misc:end].view(np.int64),
    )


def pack_noise(noise: Noise) -> tuple[np.ndarray, Noise]:
    """``noise``'s values in one buffer, and the :class:`Noise` of views of it that a compiled
    step given the buffer (:func:`unpack_noise`) reads and writes: keep both, use either."""
    depth, beams = noise.scans.shape
    flat = np.zeros(_packed_offsets(beams, depth, noise.cmds.shape[0])[-1])
    flat[:_HEADER] = beams, depth, noise.cmds.shape[0]
    views = unpack_noise(flat)  # the compiled step's own views
    for mine, theirs in zip(views, noise, strict=True):
        mine[...] = theirs
    return flat, views


def copy_noise(noise: Noise) -> Noise:
    return Noise(*(a.copy() for a in noise))


def copy_robot(r: kw.Robot) -> kw.Robot:
    """A robot of its own with ``r``'s world and copies of its buffers and challenge state:
    what a compile warm-up steps without moving ``r``."""
    noise = None if r.noise is None else copy_noise(r.noise)
    return kw.Robot(r.world, r.state.copy(), r.raw.copy(), r.ranges.copy(), noise)


def noise_key(seed: int) -> np.uint64:
    """The generator's key for an episode's noise seed (numpy's SeedSequence, as the
    learner's tie-breaking streams)."""
    return np.random.SeedSequence([seed, 0x5EED]).generate_state(1, np.uint64)[0]


# ---------------------------------------------------------------------------- draws
@_inline
def _mix(key: np.uint64, counter: np.uint64) -> np.uint64:
    """The stream's draw number ``counter`` (SplitMix64's output function)."""
    z = key + counter * _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@_inline
def _next(rng: np.ndarray) -> np.uint64:
    rng[1] += np.uint64(1)
    return _mix(rng[0], rng[1])


@_inline
def uniform(rng: np.ndarray) -> float:
    """A draw in [0, 1): the top 53 bits."""
    return float(_next(rng) >> _S11) / _TWO_53


def _normal_quantiles(bins: int) -> np.ndarray:
    """The standard normal's quantiles at k / bins, k = 0..bins; the two ends, at 0 and 1
    infinite, are put at the quantiles of half a bin (about ±3.66 for 4 096 bins)."""
    from statistics import NormalDist

    inv = NormalDist().inv_cdf
    q = np.array([inv(k / bins) for k in range(1, bins)])
    return np.concatenate([[inv(0.5 / bins)], q, [inv(1.0 - 0.5 / bins)]])


# A normal draw is its uniform's quantile, interpolated in a table: a few nanoseconds, where
# Box-Muller's log, square root and cosine cost about 35 ns, most of a noisy step's time
# (180 a scan). Linear between quantiles 1/4096 apart, it is a normal truncated at ±3.66
# (its variance 1 within 0.1%, measured on 2 million draws); no sensor model here rests on
# tails past that.
_BINS = 4096
_QUANTILES = _normal_quantiles(_BINS)


@_inline
def normal(rng: np.ndarray) -> float:
    """A standard normal draw (its uniform's interpolated quantile, :data:`_QUANTILES`)."""
    x = uniform(rng) * _BINS
    k = int(x)
    f = x - k
    return _QUANTILES[k] + f * (_QUANTILES[k + 1] - _QUANTILES[k])


_LOW32 = np.uint64(0xFFFFFFFF)
_S32, _S20 = np.uint64(32), np.uint64(20)
_FRAC20 = np.uint64(0xFFFFF)


@_inline
def _quantile32(u: np.uint64) -> float:
    """The interpolated quantile of a 32-bit uniform: its top 12 bits the bin, the other 20
    the fraction within it."""
    k = int(u >> _S20)
    f = float(u & _FRAC20) * (1.0 / 1048576.0)
    return _QUANTILES[k] + f * (_QUANTILES[k + 1] - _QUANTILES[k])


@_inline
def gap(rng: np.ndarray, log_q: float) -> int:
    """Bernoulli trials (each a success with probability p, ``log_q`` = log(1 - p)) up to and
    including the next success, minus one: a geometric draw, so that rare events among 180
    beams cost one draw per event instead of one per beam."""
    u = 1.0 - uniform(rng)  # (0, 1]
    g = math.log(u) / log_q
    return int(g) if g < 1e9 else 1_000_000_000


# ---------------------------------------------------------------------------- the episode
@_jit
def reset_noise(noise: Noise, key: np.uint64) -> None:
    """A new episode: the generator from ``key``, stuck beams and delay lines empty."""
    noise.rng[0] = np.uint64(key)
    noise.rng[1] = np.uint64(0)
    noise.stuck[:] = 0
    m = noise.misc
    m[M_FIRST] = 1
    m[M_LAST_CMD] = -1
    m[M_SCANS] = 0
    m[M_SCAN_HEAD] = 0
    m[M_CMDS] = 0
    m[M_CMD_HEAD] = 0


@_jit
def command(noise: Noise, chosen: int) -> tuple[int, float]:
    """The A0 command the robot executes for the ``chosen`` one (-1: none, it stands still)
    and the scale of its motion (slip)."""
    spec, rng, cmds, m = noise.spec, noise.rng, noise.cmds, noise.misc
    depth = cmds.shape[0]  # action_delay + 1
    head = m[M_CMD_HEAD]
    cmds[(head + m[M_CMDS]) % depth] = chosen
    if m[M_CMDS] < depth:
        m[M_CMDS] += 1
    a = -1
    if m[M_CMDS] == depth:  # the line is full: its oldest command is executed now
        a = cmds[head]
        m[M_CMD_HEAD] = (head + 1) % depth
        m[M_CMDS] = depth - 1
    p_drop, p_repeat = spec[S_DROP_CMD], spec[S_REPEAT_CMD]
    if a >= 0 and (p_drop > 0.0 or p_repeat > 0.0):
        u = uniform(rng)
        if u < p_drop:
            a = -1
        elif u < p_drop + p_repeat and m[M_LAST_CMD] >= 0:
            a = m[M_LAST_CMD]
    if a < 0:
        return -1, 0.0
    m[M_LAST_CMD] = a
    slip = spec[S_SLIP_DRIVE] if a < kw.LEFT else spec[S_SLIP_TURN]
    scale = 1.0
    if slip > 0.0:
        scale = min(2.0, max(0.0, 1.0 + slip * normal(rng)))
    return a, scale


@_inline
def _noisy_beam(raw: np.ndarray, out: np.ndarray, i: int, e: float) -> None:
    r = min(kw.MAX_RANGE, max(0.0, raw[i] + e))
    out[i] = np.float32(np.rint(r * kw.INV_RESOLUTION) * kw.RESOLUTION)


@_jit
def observe(noise: Noise, raw: np.ndarray, out: np.ndarray) -> None:
    """The scan the robot reads for the true ranges ``raw`` (metres, unrounded), into ``out``
    (float32): noise, 10 mm rounding and the [0, 8 m] clip, dropouts (8 m), stuck beams, then
    the observation delay."""
    spec, rng, held, stuck, m = noise.spec, noise.rng, noise.held, noise.stuck, noise.misc
    n = raw.shape[0]
    sigma = spec[S_RANGE_SIGMA]
    if sigma > 0.0:  # two beams' normals from each 64-bit draw (32 bits each)
        # The draws' counters in a local, not the generator's memory, so that the loop's
        # iterations are independent (it vectorises): the same draws as _next's, in order.
        key, c = rng[0], rng[1]
        pairs = n // 2
        for k in range(pairs):
            z = _mix(key, c + np.uint64(k + 1))
            _noisy_beam(raw, out, 2 * k, sigma * _quantile32(z >> _S32))
            _noisy_beam(raw, out, 2 * k + 1, sigma * _quantile32(z & _LOW32))
        if n % 2:
            pairs += 1
            _noisy_beam(
                raw, out, n - 1, sigma * _quantile32(_mix(key, c + np.uint64(pairs)) >> _S32)
            )
        rng[1] = c + np.uint64(pairs)
    else:
        for i in range(n):
            _noisy_beam(raw, out, i, 0.0)
    p_drop = spec[S_DROP]
    if p_drop > 0.0:  # each beam drops with p_drop: the gaps between drops are geometric
        log_q = math.log1p(-p_drop) if p_drop < 1.0 else -math.inf
        i = gap(rng, log_q) if p_drop < 1.0 else 0
        while i < n:
            out[i] = np.float32(kw.MAX_RANGE)
            i += 1 + (gap(rng, log_q) if p_drop < 1.0 else 0)
    p_stuck = spec[S_STUCK]
    if p_stuck > 0.0:
        if m[M_FIRST]:  # nothing read before: a beam that sticks now holds this reading
            kw.copy_into(out, held)
        hold = int(spec[S_STUCK_STEPS])
        # Each working beam sticks with p_stuck (an event on a stuck beam is no event): the
        # events' gaps are geometric; a stuck beam repeats what it gave last step. The events'
        # beams do not depend on which beams are stuck, so they are drawn first (a beam that
        # sticks now holds for `hold` steps counting this one), then one pass over the beams.
        log_q = math.log1p(-p_stuck) if p_stuck < 1.0 else -math.inf
        i = gap(rng, log_q) if p_stuck < 1.0 else 0
        while i < n:
            if stuck[i] == 0:
                stuck[i] = hold
            i += 1 + (gap(rng, log_q) if p_stuck < 1.0 else 0)
        for i in range(n):
            if stuck[i] > 0:
                out[i] = held[i]
                stuck[i] -= 1
            held[i] = out[i]
    depth = noise.scans.shape[0]  # obs_delay + 1
    if depth > 1:
        scans = noise.scans
        if m[M_SCANS] == 0:  # the episode's first scan stands for the ones before it
            for k in range(depth):
                kw.copy_into(out, scans[k])
            m[M_SCANS] = depth
            m[M_SCAN_HEAD] = 0
        else:  # the newest replaces the oldest; the agent reads the oldest left
            head = m[M_SCAN_HEAD]
            kw.copy_into(out, scans[head])
            head = (head + 1) % depth
            m[M_SCAN_HEAD] = head
            kw.copy_into(scans[head], out)
    m[M_FIRST] = 0


# ---------------------------------------------------------------------------- the step
@_inline
def slip_move(world: kw.World, state: np.ndarray, a: int, scale: float) -> bool:
    """The A0 move ``a`` scaled by ``scale`` (slip), off the lattice: MazeSim's continuous
    step of (scale, 0) or (0, scale) for 0.1 s, the same arithmetic. True if it collided (a
    drive into a wall: no move); a turn never collides."""
    x, y, th = state[kw.X], state[kw.Y], state[kw.TH]
    if a >= kw.LEFT:
        s = scale if a == kw.LEFT else -scale
        state[kw.TH] = th + (s * TURN_RATE) * CONTROL_DT
        state[kw.LATTICE] = 0.0
        return False
    u = scale if a == kw.FORWARD else -scale
    v = u * DRIVE_SPEED
    nx = x + v * CONTROL_DT * math.cos(th)
    ny = y + v * CONTROL_DT * math.sin(th)
    if v != 0.0 and kw.disk_collides(world.walls, nx, ny, world.params[kw.P_RADIUS]):
        return True
    state[kw.X], state[kw.Y] = nx, ny
    state[kw.LATTICE] = 0.0
    return False


@_jit
def noisy_step(
    world: kw.World, state: np.ndarray, a: int, raw: np.ndarray, ranges: np.ndarray, noise: Noise
) -> int:
    """One A0 step under the challenge: the command executed for ``a`` (lost, repeated,
    delayed, slipping), the exact world's move of it, and what the robot reads into
    ``ranges``; ``raw`` stays the true scan. Returns :func:`world.step_code`."""
    cmd, scale = command(noise, a)
    collided = False
    if cmd >= 0 and scale == 1.0:  # no slip: the exact lattice step
        k_old = int(state[kw.K])
        table = kw.on_table(world, state)
        collided = kw.move(world, state, cmd)
        if not collided:
            kw.rescan(world, state, cmd, k_old, table, raw, ranges)
    elif cmd >= 0:
        collided = slip_move(world, state, cmd, scale)
        if not collided:
            kw.reset_scan(world, state, raw, ranges)  # off the lattice: a whole cast
    observe(noise, raw, ranges)
    return kw.step_code(world, state, collided)


@_jit
def any_step(
    world: kw.World, state: np.ndarray, a: int, raw: np.ndarray, ranges: np.ndarray, noise: Noise
) -> int:
    """:func:`world.step` in the exact world (``noise`` None, compiled away, or inactive),
    else :func:`noisy_step`."""
    if noise is None:
        return kw.step(world, state, a, raw, ranges)
    if noise.spec[S_ACTIVE] == 0.0:
        return kw.step(world, state, a, raw, ranges)
    return noisy_step(world, state, a, raw, ranges, noise)
