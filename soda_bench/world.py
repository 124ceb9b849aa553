"""The compiled kinematic world: the lattice step, disk-versus-wall collision and the 180-beam
scan as an exact 2-D ray cast against the layout's wall boxes.

This layer sits below both faces of the maze: :mod:`soda_bench.envs.core` steps through it (and
keeps MuJoCo as the reference caster and the physics mode), and the compiled agent loops in
:mod:`soda_bench.agents.fast` call the same functions, so the agents never need MuJoCo. It holds
arrays and numbers only: no files, no processes, no config parsing.

Why numba: it compiles these loops to machine code from wheels on every platform the rest of the
stack supports, with no compiler on the user's machine, and ``cache=True`` keeps the machine
code on disk so that a second process (a pool worker, the next run) starts in milliseconds.

A robot's state is one float64 vector (``STATE_SIZE``) so that it is plain data to copy,
pickle and checkpoint, and so that N robots are one (N, STATE_SIZE) array:

* ``X, Y, TH``: the pose (metres, radians, heading unwrapped);
* ``OX, OY, TH0``: the lattice origin (the episode's start pose);
* ``K``: the heading as a count of 9 deg turns from ``TH0`` (0..39);
* ``LATTICE``: 1 while the pose is on the lattice (0 after a continuous step);
* ``COUNTS``: 20 counts of 25 mm moves along the lattice directions ``TH0 + j * 9 deg``
  (moves along ``j + 20`` are negative counts of ``j``), exact small integers;
* ``STEPS``: the lattice step vectors of the origin, (dx_j, dy_j) for j = 0..19.

Positions are ``origin + sum_j counts_j * step_j`` summed in a fixed order: a probe followed by
its reverse returns to the bit-identical pose, and so to the bit-identical scan.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from .jit import compiled

# Kept equal to soda_bench.envs.config (a test checks); this module imports nothing of the envs.
NUM_BEAMS = 180
HEADING_STEPS = 40
HALF_HEADINGS = HEADING_STEPS // 2
TURN_STEP = math.pi / 2 * 0.1  # 9 deg
DRIVE_STEP = 0.25 * 0.1  # 25 mm
MAX_RANGE = 8.0
INV_RESOLUTION = 1.0 / 0.01  # readings are rounded to 10 mm
RESOLUTION = 0.01
FORWARD, BACKWARD, LEFT, RIGHT = 0, 1, 2, 3

X, Y, TH, OX, OY, TH0, K, LATTICE = range(8)
COUNTS = 8
STEPS = COUNTS + HALF_HEADINGS
STATE_SIZE = STEPS + 2 * HALF_HEADINGS

# params: the scalars of a world
(
    P_RADIUS,
    P_GOAL_X,
    P_GOAL_Y,
    P_SUCCESS_R,
    P_STEP_REWARD,
    P_COLLISION_REWARD,
    P_GOAL_REWARD,
    P_TH0,
    P_BEAM0_DEG,
) = range(9)
NUM_PARAMS = 9
LATTICE_DIRS = 9 * (HEADING_STEPS - 1) + NUM_BEAMS

_jit = compiled()
_alloc = compiled(allocates=True)
# Small functions the hot loops call many times a step: inlined into their callers (numba's
# IR inlining), so that the World tuple is not copied into every call.
_inline = compiled(inline=True)


class World(NamedTuple):
    """A maze as the kernels see it. Its fields are in every pickle of an env (an SB3 run's
    checkpoint pickles its env): a field added here breaks the resume of those checkpoints.

    Attributes:
        boxes: (n, 4) wall boxes ``x0, y0, x1, y1`` (metres): ``walls`` as extents.
        beam_cos, beam_sin: cos and sin of each beam's angle relative to the heading.
        lattice_dirs: (4, 531) beam directions dx, dy, 1/dx, 1/dy at ``TH0 + (q - 89.5) deg``:
            the lattice of the start heading has no other directions (see :func:`cast_state`).
        params: ``NUM_PARAMS`` scalars (robot radius, goal, success radius, rewards, the start
            heading of the direction table).
        walls: (n, 4) the MJCF's wall boxes as MuJoCo holds them: centre ``cx, cy`` and
            half-sizes ``hx, hy``.
    """

    boxes: np.ndarray
    beam_cos: np.ndarray
    beam_sin: np.ndarray
    lattice_dirs: np.ndarray
    params: np.ndarray
    walls: np.ndarray


class Robot(NamedTuple):
    """One robot as a compiled loop takes it: its world and views of an env's own buffers, so
    that the loop steps the env itself (pose and scan) and the env reads on where it stopped.

    Attributes:
        world: the maze.
        state: float64[STATE_SIZE], the pose and lattice (see the module docstring).
        raw: float64[180], the latest unrounded ranges.
        ranges: float32[180], the latest scan as the env reports it (10 mm, 8 m cap; under a
            challenge, what the robot reads).
        noise: the challenge's state (:class:`soda_bench.noise.Noise`), None in the exact
            world.
    """

    world: World
    state: np.ndarray
    raw: np.ndarray
    ranges: np.ndarray
    # soda_bench.noise.Noise: the real-world challenge's state, or None in the exact world.
    # Not typed here: this layer imports nothing above it.
    noise: Any


def make_world(
    walls: np.ndarray,
    beam_angles: np.ndarray,
    *,
    robot_radius: float,
    goal: tuple[float, float],
    success_radius: float,
    start_heading: float = 0.0,
    step_reward: float = -1.0,
    collision_reward: float = -5.0,
    goal_reward: float = 0.0,
) -> World:
    """A :class:`World` from wall boxes (centres and half-sizes, as in the MJCF) and beam
    angles (radians, relative to the heading)."""
    walls = np.ascontiguousarray(walls, dtype=np.float64)
    if walls.ndim != 2 or walls.shape[1] != 4 or len(walls) == 0:
        raise ValueError(f"walls must have shape (n, 4) with n >= 1, got {walls.shape}")
    if not (walls[:, 2] > 0).all() or not (walls[:, 3] > 0).all():
        raise ValueError("every wall needs half-sizes hx > 0 and hy > 0")
    cx, cy, hx, hy = walls.T
    boxes = np.ascontiguousarray(np.stack([cx - hx, cy - hy, cx + hx, cy + hy], 1))
    angles = np.asarray(beam_angles, dtype=np.float64)
    if angles.shape != (NUM_BEAMS,):
        raise ValueError(f"beam_angles must have shape ({NUM_BEAMS},), got {angles.shape}")
    params = np.zeros(NUM_PARAMS)
    params[P_RADIUS] = robot_radius
    params[P_GOAL_X], params[P_GOAL_Y] = goal
    params[P_SUCCESS_R] = success_radius
    params[P_STEP_REWARD] = step_reward
    params[P_COLLISION_REWARD] = collision_reward
    params[P_GOAL_REWARD] = goal_reward
    params[P_TH0] = start_heading
    params[P_BEAM0_DEG] = np.degrees(angles[0])
    if not np.allclose(np.diff(np.degrees(angles)), 1.0):
        raise ValueError("the lattice direction table needs beams 1 deg apart")
    q = np.arange(LATTICE_DIRS)
    table = start_heading + np.radians(np.degrees(angles[0]) + q)
    dx, dy = np.cos(table), np.sin(table)
    with np.errstate(divide="ignore"):
        lattice_dirs = np.stack([dx, dy, 1.0 / dx, 1.0 / dy])
    return World(boxes, np.cos(angles), np.sin(angles), lattice_dirs, params, walls)


def pack_world(world: World) -> np.ndarray:
    """The world as one float64 array (the wall count first) for a kernel called from Python
    at every step: numba's dispatch costs about 0.1 µs an argument, and a World is six.
    :func:`unpack_world` gives the World back inside compiled code, without copying."""
    return np.concatenate(
        [
            [len(world.walls)],
            world.boxes.ravel(),
            world.beam_cos,
            world.beam_sin,
            world.lattice_dirs.ravel(),
            world.params,
            world.walls.ravel(),
        ]
    )


@_inline
def unpack_world(flat: np.ndarray) -> World:
    """The :class:`World` of :func:`pack_world`'s array: views of it."""
    n = int(flat[0])
    o = 1
    boxes = flat[o : o + 4 * n].reshape((n, 4))
    o += 4 * n
    beam_cos = flat[o : o + NUM_BEAMS]
    o += NUM_BEAMS
    beam_sin = flat[o : o + NUM_BEAMS]
    o += NUM_BEAMS
    lattice_dirs = flat[o : o + 4 * LATTICE_DIRS].reshape((4, LATTICE_DIRS))
    o += 4 * LATTICE_DIRS
    params = flat[o : o + NUM_PARAMS]
    o += NUM_PARAMS
    walls = flat[o : o + 4 * n].reshape((n, 4))
    return World(boxes, beam_cos, beam_sin, lattice_dirs, params, walls)


# ---------------------------------------------------------------------------- geometry
@_jit
def disk_collides(walls: np.ndarray, x: float, y: float, r: float) -> bool:
    """True if the disk of radius ``r`` at (x, y) overlaps a wall (touching counts).

    MuJoCo's sphere-box test (``mjraw_SphereBox``) in its own arithmetic: the centre in box
    coordinates, clamped to the half-sizes, the norm of the difference against the radius. An
    exact test from the box edges decides touching poses differently by a rounding (the robot
    reaches some lattice poses 5e-17 m inside a wall face); this one agrees with the
    reference bit for bit. ``walls`` is :attr:`World.walls`.
    """
    for b in range(walls.shape[0]):
        px = x - walls[b, 0]
        py = y - walls[b, 1]
        tx = min(max(px, -walls[b, 2]), walls[b, 2]) - px
        ty = min(max(py, -walls[b, 3]), walls[b, 3]) - py
        if math.sqrt(tx * tx + ty * ty + 0.0) - r <= 0.0:
            return True
    return False


@_jit
def clock_after(t: float, steps: int, dt: float) -> float:
    """``t`` after ``steps`` control periods of ``dt``, added one at a time as stepping one
    at a time adds them (the same float sum), without a Python loop a step."""
    for _ in range(steps):
        t += dt
    return t


@_jit
def geom_collides(walls: np.ndarray, xpos: np.ndarray, g: int, r: float) -> bool:
    """:func:`disk_collides` at geom ``g``'s centre in ``xpos`` (MjData.geom_xpos): the
    physics step's per-substep verdict, which passes the array rather than two floats read
    from it (a third of the call's cost)."""
    return disk_collides(walls, xpos[g, 0], xpos[g, 1], r)


_SPAN_MIN = 30


@_jit
def _angle(y: float, x: float) -> float:
    """atan2(y, x) to within 1e-5 rad (a polynomial; it only bounds which beams a face can
    stop, with a whole beam of margin, so it never decides a range)."""
    ax, ay = abs(x), abs(y)
    if ax == 0.0 and ay == 0.0:
        return 0.0
    a = min(ax, ay) / max(ax, ay)
    s = a * a
    r = ((-0.0464964749 * s + 0.15931422) * s - 0.327622764) * s * a + a
    if ay > ax:
        r = 1.5707963267948966 - r
    if x < 0.0:
        r = math.pi - r
    return -r if y < 0.0 else r


@_jit
def _beam_span(hx, hy, ax, ay, bx, by, beam0, lo, hi) -> tuple[int, int]:
    """The beams (an index range within lo..hi-1) whose direction can meet the segment from
    (ax, ay) to (bx, by) (relative to the robot; heading (hx, hy); beam i at beam0 + i deg):
    the segment's angular span as seen from the robot, one beam wider on each side. A few
    beams (a turn's 9) are cheaper to test than to bound."""
    if hi - lo <= _SPAN_MIN:
        return lo, hi
    a = _angle(hx * ay - hy * ax, hx * ax + hy * ay)
    b = _angle(hx * by - hy * bx, hx * bx + hy * by)
    if a > b:
        a, b = b, a
    if b - a > math.pi:  # the span wraps behind the robot: no culling
        return lo, hi
    i0 = math.floor(math.degrees(a) - beam0) - 1
    i1 = math.ceil(math.degrees(b) - beam0) + 2
    return max(lo, i0), min(hi, i1)


@_jit
def _faces(boxes, x, y, th, dirs, q, beam0, out, lo=0, hi=NUM_BEAMS):
    """Nearest wall hit of beams ``lo..hi-1``, capped at 8 m; beam i's direction is column
    ``q + i`` of ``dirs`` (rows dx, dy, 1/dx, 1/dy), at ``beam0 + i`` degrees from the
    heading. Each beam's range depends on its own direction only, so a part of a scan is
    computed exactly as in the whole one.

    From outside a box only the faces turned towards the robot can be hit first: at most one
    x-face and one y-face. A beam hits the x-face at X at t = X / dx if the hit's y lies on
    the face; this is the slab test's entry parameter, computed the same way, and it skips the
    faces that cannot count. A face is tested only against the beams within its angular span
    (a beam outside it cannot hit it, so skipping it changes nothing), and a box wholly behind
    the robot (the beams cover only the forward half-plane) not at all. The loops over beams
    are branch-free so that they vectorise; a beam parallel to a face has an infinite inverse
    and never hits it.
    """
    hx, hy = math.cos(th), math.sin(th)
    for i in range(lo, hi):
        out[i] = MAX_RANGE
    for b in range(boxes.shape[0]):
        x0 = boxes[b, 0] - x
        y0 = boxes[b, 1] - y
        x1 = boxes[b, 2] - x
        y1 = boxes[b, 3] - y
        if max(x0 * hx, x1 * hx) + max(y0 * hy, y1 * hy) < 0.0:
            continue
        if x0 > 0.0 or x1 < 0.0:
            face = x0 if x0 > 0.0 else x1
            i0, i1 = _beam_span(hx, hy, face, y0, face, y1, beam0, lo, hi)
            for i in range(i0, i1):
                t = face * dirs[2, q + i]
                h = t * dirs[1, q + i]
                hit = (t >= 0.0) & (h >= y0) & (h <= y1)
                out[i] = min(out[i], t if hit else MAX_RANGE)
        if y0 > 0.0 or y1 < 0.0:
            face = y0 if y0 > 0.0 else y1
            i0, i1 = _beam_span(hx, hy, x0, face, x1, face, beam0, lo, hi)
            for i in range(i0, i1):
                t = face * dirs[3, q + i]
                h = t * dirs[0, q + i]
                hit = (t >= 0.0) & (h >= x0) & (h <= x1)
                out[i] = min(out[i], t if hit else MAX_RANGE)


@_jit
def beam_dirs(world: World, th: float, out: np.ndarray) -> None:
    """Beam directions at heading ``th`` as rows dx, dy, 1/dx, 1/dy of ``out`` (4, 180)."""
    c, s = math.cos(th), math.sin(th)
    for i in range(NUM_BEAMS):
        dx = c * world.beam_cos[i] - s * world.beam_sin[i]
        dy = s * world.beam_cos[i] + c * world.beam_sin[i]
        out[0, i] = dx
        out[1, i] = dy
        # A beam along an axis: IEEE's signed infinity, as the lattice table holds it (numba
        # raises on a float division by zero where numpy would give it).
        out[2, i] = 1.0 / dx if dx != 0.0 else math.copysign(math.inf, dx)
        out[3, i] = 1.0 / dy if dy != 0.0 else math.copysign(math.inf, dy)


@_alloc
def cast(world: World, x: float, y: float, th: float, out: np.ndarray) -> None:
    """Unrounded ranges of the 180 beams from the pose (x, y, th), capped at 8 m."""
    dirs = np.empty((4, NUM_BEAMS))
    beam_dirs(world, th, dirs)
    _faces(world.boxes, x, y, th, dirs, 0, world.params[P_BEAM0_DEG], out)


# IEEE division (1/0 is a signed infinity, as beam_dirs writes it by hand): branch-free, so the
# direction loop vectorises.
_jit_ieee = compiled(allocates=True, error_model="numpy")


@_jit_ieee
def cast_tilted(world: World, x: float, y: float, xmat: np.ndarray, out: np.ndarray) -> None:
    """Unrounded ranges of the 180 beams of a robot that may tilt (physics mode): the beams
    leave (x, y) (the beam sites' centre, at the chassis geom) along the body frame's beam
    directions, rotated by ``xmat`` (the chassis' rotation matrix as MuJoCo holds it: 9
    numbers, row major), and a range is measured along the tilted ray, as MuJoCo's
    rangefinder measures it.

    Each beam is cast in the floor plane along its direction's horizontal part (the walls are
    vertical, so a tilted ray meets a wall where its shadow does) and the horizontal distance
    is stretched back to the ray's length; the cap is the rangefinder's cutoff, on the ray's
    length. The faces' beam culling takes the x-axis' heading: a tilt of a few milliradians
    turns a beam's horizontal direction far less than the culling's one-beam margin.
    """
    dirs = np.empty((4, NUM_BEAMS))
    stretch = np.empty(NUM_BEAMS)
    for i in range(NUM_BEAMS):
        c, s = world.beam_cos[i], world.beam_sin[i]
        dx = xmat[0] * c + xmat[1] * s
        dy = xmat[3] * c + xmat[4] * s
        h = math.sqrt(dx * dx + dy * dy)
        dx, dy = dx / h, dy / h
        dirs[0, i] = dx
        dirs[1, i] = dy
        dirs[2, i] = 1.0 / dx
        dirs[3, i] = 1.0 / dy
        stretch[i] = 1.0 / h
    th = math.atan2(xmat[3], xmat[0])
    _faces(world.boxes, x, y, th, dirs, 0, world.params[P_BEAM0_DEG], out)
    for i in range(NUM_BEAMS):
        out[i] = min(out[i] * stretch[i], MAX_RANGE)


@_inline
def copy_into(src: np.ndarray, out: np.ndarray) -> None:
    """``out[:] = src`` (1-D) as a loop: numba's slice assignment from an array allocates a
    temporary in case the two overlap, which a kernel may not (soda_bench/jit.py)."""
    for i in range(out.shape[0]):
        out[i] = src[i]


@_inline
def on_table(world: World, state: np.ndarray) -> bool:
    """Does the state cast with the lattice direction table (see :func:`cast_state`)?"""
    return state[LATTICE] != 0.0 and state[TH0] == world.params[P_TH0]


@_inline
def cast_state(world: World, state: np.ndarray, out: np.ndarray) -> None:
    """The ranges at a robot's pose. On the lattice of the world's start heading the beam
    directions come from a table (heading k's beam i is column 9 k + i: the beams and the
    turns are whole degrees apart), which spares 360 divisions a scan."""
    x, y, th = state[X], state[Y], state[TH]
    if on_table(world, state):
        q = 9 * int(state[K])
        _faces(world.boxes, x, y, th, world.lattice_dirs, q, world.params[P_BEAM0_DEG], out)
    else:
        cast(world, x, y, th, out)


@_inline
def round_beams(raw: np.ndarray, out: np.ndarray, lo: int, hi: int) -> None:
    """Round ranges ``lo..hi-1`` to 10 mm into ``out`` (float32), the same arithmetic as the
    MuJoCo path."""
    for i in range(lo, hi):
        out[i] = np.float32(np.rint(raw[i] * INV_RESOLUTION) * RESOLUTION)


@_jit
def round_scan(raw: np.ndarray, out: np.ndarray) -> None:
    """Round every range to 10 mm into ``out`` (float32). No default arguments: numba's
    dispatch from Python is slow (about 100 µs) when one is left out."""
    round_beams(raw, out, 0, raw.shape[0])


# ---------------------------------------------------------------------------- lattice
@_jit
def set_origin(state: np.ndarray, x: float, y: float, th: float) -> None:
    """Start a new lattice at (x, y, th): heading count 0, all move counts 0."""
    state[X], state[Y], state[TH] = x, y, th
    state[OX], state[OY], state[TH0] = x, y, th
    state[K] = 0.0
    state[LATTICE] = 1.0
    for j in range(HALF_HEADINGS):
        a = th + j * TURN_STEP
        state[COUNTS + j] = 0.0
        state[STEPS + 2 * j] = DRIVE_STEP * math.cos(a)
        state[STEPS + 2 * j + 1] = DRIVE_STEP * math.sin(a)


@_inline
def lattice_xy(state: np.ndarray) -> tuple[float, float]:
    sx = 0.0
    sy = 0.0
    for j in range(HALF_HEADINGS):
        n = state[COUNTS + j]
        if n != 0.0:
            sx += n * state[STEPS + 2 * j]
            sy += n * state[STEPS + 2 * j + 1]
    return state[OX] + sx, state[OY] + sy


@_inline
def advance(state: np.ndarray, a: int) -> int:
    """Apply A0 action ``a`` to the lattice pose with no collision check; return what
    :func:`undo` needs to take a move back (-1 for a turn, which never collides)."""
    if state[LATTICE] == 0.0:  # after a continuous step: a new lattice from here
        set_origin(state, state[X], state[Y], state[TH])
    k = int(state[K])
    if a >= LEFT:
        k = (k + (1 if a == LEFT else -1)) % HEADING_STEPS
        state[K] = k
        state[TH] = state[TH0] + k * TURN_STEP
        return -1
    if k < HALF_HEADINGS:
        j, sign = k, 1
    else:
        j, sign = k - HALF_HEADINGS, -1
    if a == BACKWARD:
        sign = -sign
    state[COUNTS + j] += sign
    state[X], state[Y] = lattice_xy(state)
    return 2 * j + (1 if sign > 0 else 0)


@_inline
def undo(state: np.ndarray, token: int) -> None:
    """Take back the move :func:`advance` returned ``token`` for."""
    if token < 0:
        return
    state[COUNTS + token // 2] -= 1.0 if token % 2 else -1.0
    state[X], state[Y] = lattice_xy(state)


@_inline
def move(world: World, state: np.ndarray, a: int) -> bool:
    """Apply A0 action ``a`` to the pose (not the scan); True if it collided (no move)."""
    token = advance(state, a)
    if token >= 0 and disk_collides(world.walls, state[X], state[Y], world.params[P_RADIUS]):
        undo(state, token)
        return True
    return False


@_inline
def within_goal(world: World, x: float, y: float) -> bool:
    p = world.params
    return math.hypot(x - p[P_GOAL_X], y - p[P_GOAL_Y]) <= p[P_SUCCESS_R]


@_jit
def _turn_scan(world: World, state: np.ndarray, k_old: int, raw: np.ndarray, ranges: np.ndarray):
    """The scan after a 9 deg turn on the table lattice: beam i at heading k + 1 is column
    9 k + i + 9 of the table, the very direction of beam i + 9 at heading k, from the same
    position, so 171 of the beams are the old scan shifted by 9 (bit for bit) and only 9 are
    cast. Across the wrap from heading 39 to 0 the columns differ (by 360 deg): cast all."""
    k = int(state[K])
    turn = 9 * (k - k_old)
    if turn != 9 and turn != -9:
        reset_scan(world, state, raw, ranges)
        return
    n = NUM_BEAMS - 9
    if turn == 9:  # left: beams move right by 9, new ones on the left end
        for i in range(n):
            raw[i] = raw[i + 9]
            ranges[i] = ranges[i + 9]
        lo, hi = n, NUM_BEAMS
    else:
        for i in range(NUM_BEAMS - 1, 8, -1):
            raw[i] = raw[i - 9]
            ranges[i] = ranges[i - 9]
        lo, hi = 0, 9
    beam0 = world.params[P_BEAM0_DEG]
    _faces(
        world.boxes, state[X], state[Y], state[TH], world.lattice_dirs, 9 * k, beam0, raw, lo, hi
    )
    round_beams(raw, ranges, lo, hi)


@_inline
def rescan(world: World, state: np.ndarray, a: int, k_old: int, shift: bool, raw, ranges):
    """The scan after A0 action ``a`` moved the robot from heading count ``k_old``: a turn
    shifts the old scan when ``shift`` (the old scan is in ``raw``/``ranges`` and the step
    started on the direction table), else a whole cast."""
    if a >= LEFT and shift:
        _turn_scan(world, state, k_old, raw, ranges)
    else:
        reset_scan(world, state, raw, ranges)


@_inline
def step_code(world: World, state: np.ndarray, collided: bool) -> int:
    """What a step did, as one code: bit 0 collided, bit 1 reached the goal."""
    code = 1 if collided else 0
    if within_goal(world, state[X], state[Y]):
        code |= 2
    return code


@_jit
def step(world: World, state: np.ndarray, a: int, raw: np.ndarray, ranges: np.ndarray) -> int:
    """One kinematic A0 step with the analytic caster: moves the pose, updates the unrounded
    (``raw``) and rounded (``ranges``) scan when the robot moved, and returns its
    :func:`step_code`."""
    k_old = int(state[K])
    table = on_table(world, state)
    collided = move(world, state, a)
    if not collided:
        rescan(world, state, a, k_old, table, raw, ranges)
    return step_code(world, state, collided)


@_inline
def reward_of(world: World, code: int) -> float:
    p = world.params
    if code & 2:
        return p[P_GOAL_REWARD]
    if code & 1:
        return p[P_COLLISION_REWARD]
    return p[P_STEP_REWARD]


@_jit
def reset_scan(world: World, state: np.ndarray, raw: np.ndarray, ranges: np.ndarray) -> None:
    """The scan at the state's pose (after :func:`set_origin` or a restore)."""
    cast_state(world, state, raw)
    round_scan(raw, ranges)


def new_state() -> np.ndarray:
    return np.zeros(STATE_SIZE)
