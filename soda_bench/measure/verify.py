"""Measure the analytic caster and collision test against MuJoCo's, the reference (spec §2).

The kinematic mode scans with a compiled 2-D ray cast (:func:`soda_bench.world.cast`) and tests
collisions with a disk-box test (:func:`soda_bench.world.disk_collides`) instead of MuJoCo's
rangefinders and contacts. The spec allows that only while a test holds the two beam for beam;
this module produces the figures those tests assert and the docs quote::

    python -m soda_bench.measure.verify --poses 1000000

What it measures, per layout and in total:

* unrounded ranges at random collision-free poses (continuous headings): the largest
  ``|analytic - mujoco|`` over every beam, and how many beams differ by more than ``tol``;
* rounded readings (10 mm): the beams whose unrounded range lies within ``tol`` of a rounding
  boundary (``(k + 0.5) * 10 mm``), where two casters that agree to ``tol`` may still round
  apart, and the rounded mismatches, which must all be such beams (``unexplained_mismatches``);
* collision verdicts at random poses a hair from a wall face or corner, exact touching included.
  A disagreement is checked in exact rational arithmetic against MuJoCo's own boxes (centre and
  half-size as the model stores them): ``max_tie_gap`` is the largest ``|distance - radius|``
  of a disagreeing pose, so a disagreement of a pose that is not touching to the last few bits
  shows up as a large gap;
* (:func:`compare_walks`) the same on the lattice poses of A0 walks stepped by two
  :class:`~soda_bench.envs.core.MazeSim` side by side, the path the environments take.

Poses are drawn by numpy geometry of their own (not by the code under test), so that a wrong
collision test cannot hide poses from the caster comparison.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Iterable, Sequence
from fractions import Fraction
from typing import Any

import mujoco
import numpy as np

from .. import world as kw
from ..agents.checks import check_int, check_layout, check_number, shown
from ..envs.config import (
    LEFT,
    MAX_RANGE,
    NUM_ACTIONS,
    NUM_BEAMS,
    RANGE_RESOLUTION,
    ROBOT_RADIUS,
    MazeConfig,
)
from ..envs.core import MazeSim
from ..envs.layouts import Layout, builtin_layouts, parse_layout
from ..envs.mjcf import wall_boxes
from ..errors import ConfigError, SodaBenchError
from ..jit import compiled

# Verification, not a hot path: every function keeps numba's runtime.
_jit = compiled(allocates=True)

#: The default tolerance (m) on unrounded ranges; tests/test_casters.py says how it was chosen.
TOL = 1e-9
#: A collision disagreement counts as a tie when the exact distance from the disk's centre to
#: the nearest wall is within this of the radius (m): a few units in the last place of the box-
#: centred coordinates MuJoCo computes in (ulp(16 m) = 3.6e-15 m), far below any real geometry.
TIE_BAND = 1e-14

_CHUNK = 4096  # poses per batch: bounded memory at 10^6 poses
# Argument bounds: 10^9 poses is hours of MuJoCo; beyond that a typo, not a measurement.
MAX_POSES = 10**9
MAX_RANDOM_LAYOUTS = 100_000
_KEEP = 20  # disagreements kept verbatim per call (all are counted)


# ---------------------------------------------------------------------------- pose sampling
def _box_distance(boxes: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distance from each point (n, 2) to the nearest box (numpy, independent of world.py)."""
    x, y = xy[:, :1], xy[:, 1:]
    dx = np.maximum(np.maximum(boxes[:, 0] - x, 0.0), x - boxes[:, 2])
    dy = np.maximum(np.maximum(boxes[:, 1] - y, 0.0), y - boxes[:, 3])
    return np.sqrt(dx * dx + dy * dy).min(axis=1)


def random_free_poses(
    layout: Layout, n: int, rng: np.random.Generator, *, radius: float = ROBOT_RADIUS
) -> np.ndarray:
    """``n`` uniformly random poses (x, y, heading) whose disk clears every wall box."""
    boxes = wall_boxes(layout)
    out = np.empty((0, 3))
    while len(out) < n:
        m = max(2 * (n - len(out)), 256)
        xy = rng.uniform((0.0, 0.0), (layout.width, layout.height), size=(m, 2))
        xy = xy[_box_distance(boxes, xy) > radius]
        th = rng.uniform(-math.pi, math.pi, size=(len(xy), 1))
        out = np.concatenate([out, np.hstack([xy, th])])
    return out[:n]


def _offsets(rng: np.random.Generator, n: int) -> np.ndarray:
    """Distances from touching: a quarter exactly 0, a tenth +-1e-16 (an ulp or so at 0.2 m),
    the rest signed and log-uniform over 1e-15..1e-3 m."""
    kind = rng.random(n)
    mag = 10.0 ** rng.uniform(-15, -3, n)
    sign = rng.choice((-1.0, 1.0), n)
    return np.where(kind < 0.25, 0.0, np.where(kind < 0.35, 1e-16, mag) * sign)


def near_wall_points(
    layout: Layout, n: int, rng: np.random.Generator, *, radius: float = ROBOT_RADIUS
) -> np.ndarray:
    """``n`` points (x, y) whose distance to a wall face or corner is ``radius`` plus a tiny
    offset (often exactly 0), centres in free cells: the poses where a collision test's
    rounding shows. Half sit on a face, a third of those on grid-aligned coordinates along it
    (multiples of an eighth cell, written ``face + 0.2`` as a user would), half around a corner.
    """
    boxes = wall_boxes(layout)
    cs = layout.cell_size
    chunks, got = [], 0
    while got < n:
        m = 2 * (n - got) + 64
        b = boxes[rng.integers(len(boxes), size=m)]
        x0, y0, x1, y1 = b.T
        d = radius + _offsets(rng, m)
        # faces: side 0..3 = west, east, south, north
        side = rng.integers(4, size=m)
        along_x = rng.uniform(x0, x1)
        along_y = rng.uniform(y0, y1)
        grid = rng.random(m) < 1 / 3
        along_x = np.where(grid, np.round(along_x / cs * 8) * cs / 8, along_x)
        along_y = np.where(grid, np.round(along_y / cs * 8) * cs / 8, along_y)
        fx = np.select([side == 0, side == 1], [x0 - d, x1 + d], along_x)
        fy = np.select([side == 2, side == 3], [y0 - d, y1 + d], along_y)
        # corners: one of the four, at a random angle of the full circle
        cx = np.where(rng.random(m) < 0.5, x0, x1)
        cy = np.where(rng.random(m) < 0.5, y0, y1)
        a = rng.uniform(-math.pi, math.pi, m)
        px = cx + d * np.cos(a)
        py = cy + d * np.sin(a)
        corner = rng.random(m) < 0.5
        xy = np.stack([np.where(corner, px, fx), np.where(corner, py, fy)], 1)
        keep = [
            layout.is_free_cell(*layout.cell_of(x, y))
            for x, y in xy.tolist()
            if 0.0 <= x < layout.width and 0.0 <= y < layout.height
        ]
        inside = (xy[:, 0] >= 0) & (xy[:, 0] < layout.width)
        inside &= (xy[:, 1] >= 0) & (xy[:, 1] < layout.height)
        xy = xy[inside][np.array(keep, dtype=bool)]
        chunks.append(xy)
        got += len(xy)
    return np.concatenate(chunks)[:n]


def random_layout(rng: np.random.Generator, *, name: str = "random") -> Layout:
    """A random valid layout: a grid of 1-8 x 2-10 free/wall cells, cell size 0.45-1.5 m
    (half of them a multiple of 5 cm, as people write them), start and goal at the centres of
    two free cells, start heading a right angle half the time, any whole degree otherwise.
    Drawn again until :func:`~soda_bench.envs.layouts.parse_layout` accepts it."""
    for _ in range(10_000):
        rows, cols = int(rng.integers(1, 9)), int(rng.integers(2, 11))
        wall = rng.random((rows, cols)) < rng.uniform(0.0, 0.5)
        free = np.argwhere(~wall)
        if len(free) < 2:
            continue
        cell = float(rng.uniform(0.45, 1.5))
        if rng.random() < 0.5:
            cell = round(cell * 20) / 20
        s, g = rng.choice(len(free), size=2, replace=False)
        (sr, sc), (gr, gc) = free[s].tolist(), free[g].tolist()
        heading = int(rng.choice((0, 90, 180, 270)) if rng.random() < 0.5 else rng.integers(360))
        text = "\n".join(
            [
                f"name: {name}",
                f"cell_size: {cell!r}",
                f"start: {(sc + 0.5) * cell!r} {(rows - sr - 0.5) * cell!r} {heading}",
                f"goal: {(gc + 0.5) * cell!r} {(rows - gr - 0.5) * cell!r}",
                "grid:",
                *("".join("#" if w else "." for w in row) for row in wall),
            ]
        )
        try:
            return parse_layout(text, robot_radius=ROBOT_RADIUS, source=name)
        except ValueError:  # e.g. the goal is walled off from the start: draw again
            continue
    raise RuntimeError("no valid random layout in 10 000 draws")


def random_layouts(n: int, seed: int) -> list[Layout]:
    """``n`` random valid layouts (see :func:`random_layout`), reproducible from ``seed``."""
    n = check_int("n", n, lo=0, hi=MAX_RANDOM_LAYOUTS)
    seed = check_int("seed", seed, lo=0, hi=2**63 - 1)
    rng = np.random.default_rng(seed)
    return [random_layout(rng, name=f"random{i}") for i in range(n)]


# ---------------------------------------------------------------------------- the two sides
@_jit
def _cast_many(world: kw.World, poses: np.ndarray, out: np.ndarray) -> None:
    # One compiled call for a batch of poses: the per-call dispatch dominates a single cast.
    for i in range(poses.shape[0]):
        kw.cast(world, poses[i, 0], poses[i, 1], poses[i, 2], out[i])


@_jit
def _collides_many(walls: np.ndarray, xy: np.ndarray, r: float, out: np.ndarray) -> None:
    for i in range(xy.shape[0]):
        out[i] = kw.disk_collides(walls, xy[i, 0], xy[i, 1], r)


def _mujoco_ranges(sim: MazeSim, poses: np.ndarray, out: np.ndarray) -> None:
    """MuJoCo's rangefinders at each pose (-1 mapped to 8 m): qpos as MazeSim writes it, then
    kinematics and sensors only, about 50 us a pose. The sim's pose is left behind."""
    m, d = sim.model, sim.bound_data
    q, sd = d.qpos, d.sensordata
    for i, (x, y, th) in enumerate(poses.tolist()):
        q[0], q[1], q[2] = x, y, 0.0
        q[3], q[4], q[5], q[6] = math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_sensorPos(m, d)
        out[i] = sd[:NUM_BEAMS]
    np.copyto(out, MAX_RANGE, where=out < 0)


def mujoco_walls(model: mujoco.MjModel) -> list[tuple[float, float, float, float]]:
    """The walls as MuJoCo holds them: (cx, cy, hx, hy) of every ``wall*`` box geom."""
    out = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith("wall") and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            cx, cy = model.geom_pos[g][:2]
            hx, hy = model.geom_size[g][:2]
            out.append((float(cx), float(cy), float(hx), float(hy)))
    return out


def exact_gap(
    walls: Iterable[tuple[float, float, float, float]],
    x: float,
    y: float,
    radius: float = ROBOT_RADIUS,
) -> float:
    """Distance from (x, y) to the nearest wall minus ``radius`` (m; <= 0: touching or
    overlapping), computed exactly in rationals from the doubles MuJoCo holds (box centre and
    half-size, edges at ``centre -+ half`` with no rounding), then rounded once to a float."""
    px, py, r2 = Fraction(x), Fraction(y), Fraction(radius) ** 2
    best: Fraction | None = None
    for wall in walls:
        cx, cy, hx, hy = (Fraction(v) for v in wall)
        dx = max(cx - hx - px, Fraction(0), px - cx - hx)
        dy = max(cy - hy - py, Fraction(0), py - cy - hy)
        g = dx * dx + dy * dy - r2
        best = g if best is None or g < best else best
    assert best is not None, "a maze has walls (its frame at least)"
    # d - r = (d^2 - r^2) / (d + r) and d + r = 2 r to first order: close enough for the sign
    # (exact) and the size (two digits) of a gap that is at most a few ulps.
    return float(best / (2 * Fraction(radius)))


def mujoco_arithmetic_collides(
    walls: Sequence[tuple[float, float, float, float]], xy: np.ndarray, radius: float
) -> np.ndarray:
    """MuJoCo's sphere-box verdict re-done in numpy with its arithmetic (``mjraw_SphereBox``
    for an unrotated box: the centre in box coordinates, clamped to the half-sizes, the norm of
    the difference, contact when ``norm - radius <= margin = 0``). Not used by the env: it
    shows where a disagreement comes from (it reproduces MuJoCo bit for bit at the ties)."""
    w = np.asarray(walls, dtype=np.float64)
    px = xy[:, :1] - w[:, 0]
    py = xy[:, 1:] - w[:, 1]
    tx = np.clip(px, -w[:, 2], w[:, 2]) - px
    ty = np.clip(py, -w[:, 3], w[:, 3]) - py
    return (np.sqrt(tx * tx + ty * ty + 0.0) - radius <= 0.0).any(axis=1)


def near_boundary(raw: np.ndarray, tol: float) -> np.ndarray:
    """True where an unrounded range lies within ``tol`` (m) of a rounding boundary, i.e.
    ``|raw / 10 mm - (k + 0.5)| <= tol / 10 mm``, plus the rounding of ``raw * 100`` itself
    (2e-13 at 8 m): where two ranges ``tol`` apart may round to different 10 mm readings."""
    scaled = raw * (1.0 / RANGE_RESOLUTION)
    return np.abs(scaled - np.floor(scaled) - 0.5) <= tol / RANGE_RESOLUTION + 1e-12


@_jit
def _round_many(raw: np.ndarray, out: np.ndarray) -> None:
    for i in range(raw.shape[0]):
        kw.round_scan(raw[i], out[i])


def _rounded(raw: np.ndarray) -> np.ndarray:
    """10 mm readings of (n, 180) ranges by the env's own rounding, for both casters."""
    out = np.empty(raw.shape, dtype=np.float32)
    _round_many(raw, out)
    return out


# ---------------------------------------------------------------------------- comparisons
def _as_layouts(layouts: Iterable[str | Layout]) -> list[Layout]:
    """The layouts, each loaded and checked; a ConfigError names a bad one (and its file)."""
    if isinstance(layouts, (str, Layout)):  # a string is iterable: its letters are no layouts
        raise ConfigError(f"layouts={shown(layouts)} is not allowed; use a list of layouts")
    try:
        items = list(layouts)
    except TypeError:
        raise ConfigError(
            f"layouts={shown(layouts)} is not allowed; use a list of layouts"
        ) from None
    out = []
    for x in items:
        # the same checks and messages as an experiment's layout
        out.append(check_layout(x, robot_radius=ROBOT_RADIUS))
    return out


def _check_sizes(**counts: Any) -> None:
    for name, value in counts.items():
        if value is not None:
            check_int(name, value, lo=0, hi=MAX_POSES)


def _check_tol(tol: Any) -> float:
    return check_number("tol", tol, lo=0.0, hi=1.0, allowed="a finite number of metres in [0, 1]")


def _new_stats(name: str) -> dict[str, Any]:
    return {
        "layout": name,
        "poses": 0,
        "beams": 0,
        "max_abs_error": 0.0,
        "beams_over_tol": 0,
        "boundary_beams": 0,
        "rounded_mismatches": 0,
        "unexplained_mismatches": 0,
        "collision_checks": 0,
        "collision_disagreements": 0,
        "collisions": 0,
        "max_tie_gap": 0.0,
        "analytic_exact_on_ties": 0,
        "mujoco_arithmetic_mismatches": 0,
    }


_SUMMED = (
    "poses",
    "beams",
    "beams_over_tol",
    "boundary_beams",
    "rounded_mismatches",
    "unexplained_mismatches",
    "collision_checks",
    "collision_disagreements",
    "collisions",
    "analytic_exact_on_ties",
    "mujoco_arithmetic_mismatches",
)
_MAXED = ("max_abs_error", "max_tie_gap")


def _total(per_layout: list[dict[str, Any]]) -> dict[str, Any]:
    total = _new_stats("all")
    for s in per_layout:
        for k in _SUMMED:
            total[k] += s[k]
        for k in _MAXED:
            total[k] = max(total[k], s[k])
    return total


def _compare_scans(
    stats: dict[str, Any],
    a: np.ndarray,
    m: np.ndarray,
    tol: float,
    rounded: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Fold one batch of analytic (a) and MuJoCo (m) unrounded scans into ``stats``; return the
    per-beam error so that the caller can locate the worst beam. ``rounded``: the readings as
    an env reported them (default: ``a`` and ``m`` rounded by the env's own rounding)."""
    err = np.abs(a - m)
    stats["beams"] += err.size
    stats["max_abs_error"] = max(stats["max_abs_error"], float(err.max(initial=0.0)))
    stats["beams_over_tol"] += int((err > tol).sum())
    edge = near_boundary(a, tol)
    stats["boundary_beams"] += int(edge.sum())
    ra, rm = (_rounded(a), _rounded(m)) if rounded is None else rounded
    differ = ra != rm
    stats["rounded_mismatches"] += int(differ.sum())
    stats["unexplained_mismatches"] += int((differ & ~edge).sum())
    return err


def _compare_collisions(
    stats: dict[str, Any],
    disagreements: list[dict[str, Any]],
    sim: MazeSim,
    walls: list[tuple[float, float, float, float]],
    xy: np.ndarray,
    th: np.ndarray,
) -> None:
    analytic = np.empty(len(xy), dtype=np.bool_)
    _collides_many(sim.world.walls, xy, ROBOT_RADIUS, analytic)
    ref = np.array(
        [sim.collides_at(x, y, t) for (x, y), t in zip(xy.tolist(), th.tolist(), strict=True)]
    )
    mirror = mujoco_arithmetic_collides(walls, xy, ROBOT_RADIUS)
    stats["collision_checks"] += len(xy)
    stats["collisions"] += int(ref.sum())
    stats["mujoco_arithmetic_mismatches"] += int((mirror != ref).sum())
    for i in np.flatnonzero(analytic != ref):
        x, y = (float(v) for v in xy[i])
        _record_disagreement(stats, disagreements, walls, x, y, bool(analytic[i]), bool(ref[i]))


def _record_disagreement(
    stats: dict[str, Any],
    disagreements: list[dict[str, Any]],
    walls: list[tuple[float, float, float, float]],
    x: float,
    y: float,
    analytic: bool,
    ref: bool,
    **extra: Any,
) -> None:
    gap = exact_gap(walls, float(x), float(y))
    stats["collision_disagreements"] += 1
    stats["max_tie_gap"] = max(stats["max_tie_gap"], abs(gap))
    stats["analytic_exact_on_ties"] += analytic == (gap <= 0)
    if len(disagreements) < _KEEP:
        disagreements.append(
            {
                "layout": stats["layout"],
                "x": float(x),
                "y": float(y),
                "analytic": analytic,
                "mujoco": ref,
                "exact_gap": gap,
                **extra,
            }
        )


def compare_casters(
    n_poses: int,
    layouts: Iterable[str | Layout],
    seed: int,
    *,
    tol: float = TOL,
    collision_poses: int | None = None,
) -> dict[str, Any]:
    """Compare the analytic caster and collision test with MuJoCo's on random poses.

    Args:
        n_poses: random collision-free poses (continuous headings) in all, split evenly over
            the layouts (at least one each).
        layouts: shipped names, layout strings or :class:`Layout` objects.
        seed: seeds every draw.
        tol: the tolerance (m) on unrounded ranges that decides the rounding-boundary beams.
        collision_poses: near-wall poses for the collision comparison in all (default
            ``n_poses // 4``), split like ``n_poses``.

    Returns:
        The totals over all layouts:

        * ``poses``, ``beams``: what was compared;
        * ``max_abs_error`` (m): the largest ``|analytic - mujoco|`` of an unrounded range,
          ``beams_over_tol`` the beams beyond ``tol``;
        * ``boundary_beams``: beams within ``tol`` of a rounding boundary;
          ``rounded_mismatches``: beams whose 10 mm readings differ; ``unexplained_mismatches``:
          those of them that are not boundary beams;
        * ``collision_checks``, ``collisions`` (MuJoCo's positive verdicts among them),
          ``collision_disagreements``; ``max_tie_gap`` (m), the largest exact
          ``|distance - radius|`` of a disagreeing pose; ``analytic_exact_on_ties``, the
          disagreements where the analytic verdict is exact arithmetic's;
          ``mujoco_arithmetic_mismatches``, where :func:`mujoco_arithmetic_collides` is not
          MuJoCo's verdict;

        plus ``per_layout`` (the same per layout), ``worst`` (layout, pose and beam of the
        largest range error), ``disagreements`` (the first collision disagreements, each with
        its exact gap), ``tol`` and ``seconds``.
    """
    _check_sizes(n_poses=n_poses, collision_poses=collision_poses)
    seed = check_int("seed", seed, lo=0, hi=2**63 - 1)
    tol = _check_tol(tol)
    lays = _as_layouts(layouts)
    if not lays:
        raise ConfigError("compare_casters needs at least one layout")
    n_coll = n_poses // 4 if collision_poses is None else collision_poses
    per_pose = max(1, -(-n_poses // len(lays)))
    per_coll = -(-n_coll // len(lays))
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    per_layout: list[dict[str, Any]] = []
    disagreements: list[dict[str, Any]] = []
    worst: dict[str, Any] = {"error": -1.0}
    for lay in lays:
        sim = MazeSim(MazeConfig(layout=lay, scan="mujoco"))
        walls = mujoco_walls(sim.model)
        stats = _new_stats(lay.name)
        poses = random_free_poses(lay, per_pose, rng)
        for start in range(0, len(poses), _CHUNK):
            batch = poses[start : start + _CHUNK]
            a = np.empty((len(batch), NUM_BEAMS))
            m = np.empty((len(batch), NUM_BEAMS))
            _cast_many(sim.world, batch, a)
            _mujoco_ranges(sim, batch, m)
            err = _compare_scans(stats, a, m, tol)
            i, j = np.unravel_index(int(err.argmax()), err.shape)
            if err[i, j] > worst["error"]:
                x, y, th = batch[i].tolist()
                error = float(err[i, j])
                worst.update(layout=lay.name, x=x, y=y, th=th, beam=int(j), error=error)
                worst.update(analytic=float(a[i, j]), mujoco=float(m[i, j]))
        stats["poses"] = len(poses)
        if per_coll:
            xy = near_wall_points(lay, per_coll, rng)
            th = rng.uniform(-math.pi, math.pi, len(xy))
            _compare_collisions(stats, disagreements, sim, walls, xy, th)
        per_layout.append(stats)
    out = _total(per_layout)
    out.update(
        per_layout=per_layout,
        worst=worst,
        disagreements=disagreements,
        tol=tol,
        seconds=time.perf_counter() - t0,
    )
    return out


def _runs(rng: np.random.Generator, n_steps: int) -> list[tuple[bool, list[int]]]:
    """Action sequences from the start, each flagged True if it ends at its first collision (or
    the goal): turn to each right angle of the start heading and drive into the wall ahead
    (forward and backward), the runs that end exactly touching a wall on grid-aligned layouts;
    then one uniformly random A0 walk of ``n_steps``, restarted at the start on reaching the
    goal."""
    runs = [(True, [LEFT] * k + [a] * 2000) for k in (0, 10, 20, 30) for a in (0, 1)]
    return [*runs, (False, [int(a) for a in rng.integers(0, NUM_ACTIONS, n_steps)])]


def _compare_sims(
    stats: dict[str, Any], worst: dict[str, Any], ana: MazeSim, ref: MazeSim, tol: float
) -> None:
    """Fold the current scans of two sims into ``stats`` (the rounded scans the sims report,
    not re-rounded here) and ``worst``."""
    a_raw, m_raw = ana.raw_ranges, ref.raw_ranges
    rounded = (ana.ranges[None], ref.ranges[None])
    err = _compare_scans(stats, a_raw[None], m_raw[None], tol, rounded)
    if err.max() > worst["error"]:
        x, y, th = ana.pose
        j = int(err.argmax())
        worst.update(layout=stats["layout"], x=x, y=y, th=th, beam=j, error=float(err.max()))
        worst.update(analytic=float(a_raw[j]), mujoco=float(m_raw[j]))


def compare_walks(
    layouts: Iterable[str | Layout], n_steps: int, seed: int, *, tol: float = TOL
) -> dict[str, Any]:
    """Step a ``scan="analytic"`` and a ``scan="mujoco"`` :class:`MazeSim` with the same A0
    actions (straight runs into the walls, then a random walk of ``n_steps``) and compare what
    each step gives: pose, collision, reward, success, unrounded and rounded scan.

    This is the lattice path the environments take (``cast_state``'s direction table). A
    step whose collision verdicts differ is checked for a tie like :func:`compare_casters`
    does (the exact gap of the pose the step tried), then the MuJoCo sim is set to the analytic
    sim's state so that the walk goes on from one pose. ``step_mismatches`` counts steps where
    pose, reward or success differ although the collision verdicts agree (expected 0).

    Returns:
        The keys of :func:`compare_casters` (``poses``: the start poses and steps whose scans
        were compared, but for those with differing verdicts), plus ``steps`` and
        ``step_mismatches``.
    """
    _check_sizes(n_steps=n_steps)
    seed = check_int("seed", seed, lo=0, hi=2**63 - 1)
    tol = _check_tol(tol)
    lays = _as_layouts(layouts)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    per_layout: list[dict[str, Any]] = []
    disagreements: list[dict[str, Any]] = []
    worst: dict[str, Any] = {"error": -1.0}
    for lay in lays:
        sims = [MazeSim(MazeConfig(layout=lay, scan=s)) for s in ("analytic", "mujoco")]
        ana, ref = sims
        walls = mujoco_walls(ref.model)
        stats = _new_stats(lay.name)
        stats.update(steps=0, step_mismatches=0)
        for straight, actions in _runs(rng, n_steps):
            for s in sims:
                s.reset()
            stats["poses"] += 1
            _compare_sims(stats, worst, ana, ref, tol)
            for a in actions:
                before = ana.state()["world"]
                ra, rm = ana.step(a), ref.step(a)
                stats["steps"] += 1
                stats["poses"] += 1
                stats["collisions"] += ra.collided
                if a < LEFT:  # a turn never collides
                    stats["collision_checks"] += 1
                    kw.advance(before, a)  # the pose the step tried
                    x, y = before[kw.X], before[kw.Y]
                    tried = np.array([[x, y]])
                    mirror = mujoco_arithmetic_collides(walls, tried, ROBOT_RADIUS)[0]
                    stats["mujoco_arithmetic_mismatches"] += mirror != rm.collided
                if ra.collided != rm.collided:
                    verdicts = ra.collided, rm.collided
                    step = stats["steps"]
                    _record_disagreement(stats, disagreements, walls, x, y, *verdicts, step=step)
                    ref.restore_state(ana.state())
                    ref.sync()
                elif ra != rm or ana.pose != ref.pose:
                    stats["step_mismatches"] += 1
                    ref.restore_state(ana.state())
                    ref.sync()
                else:
                    _compare_sims(stats, worst, ana, ref, tol)
                if straight and (ra.success or ra.collided):
                    break
                if ra.success:  # an episode ends at the goal: the walk goes on from the start
                    for s in sims:
                        s.reset()
                    stats["poses"] += 1
                    _compare_sims(stats, worst, ana, ref, tol)
        per_layout.append(stats)
    out = _total(per_layout)
    for k in ("steps", "step_mismatches"):
        out[k] = sum(s[k] for s in per_layout)
    out.update(
        per_layout=per_layout,
        worst=worst,
        disagreements=disagreements,
        tol=tol,
        seconds=time.perf_counter() - t0,
    )
    return out


# ---------------------------------------------------------------------------- CLI
_COLUMNS = (
    ("layout", "layout", "{}"),
    ("poses", "poses", "{:,}"),
    ("beams", "beams", "{:,}"),
    ("max |a-m| (m)", "max_abs_error", "{:.2e}"),
    ("> tol", "beams_over_tol", "{}"),
    ("boundary", "boundary_beams", "{}"),
    ("rounded !=", "rounded_mismatches", "{}"),
    ("unexplained", "unexplained_mismatches", "{}"),
    ("collision checks", "collision_checks", "{:,}"),
    ("disagree", "collision_disagreements", "{}"),
    ("max tie gap (m)", "max_tie_gap", "{:.1e}"),
    ("analytic exact", "analytic_exact_on_ties", "{}"),
    ("mirror !=", "mujoco_arithmetic_mismatches", "{}"),
)


def format_table(result: dict[str, Any], title: str) -> str:
    """The per-layout rows and the total of a :func:`compare_casters` result as a text table."""
    rows = [[h for h, _, _ in _COLUMNS]]
    many = len(result["per_layout"]) > 12  # random layouts: the total only
    for s in [*([] if many else result["per_layout"]), result]:
        label = "all" if s is result else s["layout"]
        rows.append([label] + [f.format(s[k]) for _, k, f in _COLUMNS[1:]])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [title]
    for n, r in enumerate(rows):
        cells = [
            c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ]
        lines.append("  ".join(cells))
        if n == 0:
            lines.append("  ".join("-" * w for w in widths))
    w = result["worst"]
    if w.get("error", -1) >= 0:
        lines.append(f"worst beam: {w}")
    for d in result["disagreements"]:
        lines.append(f"collision disagreement: {d}")
    n = len(result["per_layout"])
    lines.append(f"({n} layouts, tol {result['tol']:g} m, {result['seconds']:.1f} s)")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(
        prog="python -m soda_bench.measure.verify",
        description="Compare the analytic caster and collision test with MuJoCo's (spec §2).",
    )
    count = _count_arg
    p.add_argument("--poses", type=count, default=100_000, help="random poses over the layouts")
    p.add_argument("--layouts", nargs="*", default=None, help="default: every shipped layout")
    p.add_argument("--random-layouts", type=count, default=0, help="also this many random ones")
    p.add_argument("--random-poses", type=count, default=None, help="poses over the random ones")
    p.add_argument("--walk-steps", type=count, default=0, help="A0 walk steps per shipped layout")
    p.add_argument(
        "--random-walk-steps", type=count, default=1000, help="A0 walk steps per random layout"
    )
    p.add_argument("--seed", type=count, default=0)
    p.add_argument("--tol", type=_tol_arg, default=TOL)
    args = p.parse_args(argv)
    try:
        _main(args)
    except SodaBenchError as err:
        p.error(str(err))  # one line and exit status 2, as for a bad option


def _count_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= MAX_POSES:
        raise argparse.ArgumentTypeError(f"{value} is not allowed; use 0 to {MAX_POSES}")
    return value


def _tol_arg(text: str) -> float:
    try:
        return _check_tol(float(text))
    except ValueError:  # ConfigError included
        raise argparse.ArgumentTypeError(
            f"{text!r} is not allowed; use a finite number of metres in [0, 1]"
        ) from None


def _main(args: argparse.Namespace) -> None:
    names = args.layouts or builtin_layouts()
    res = compare_casters(args.poses, names, args.seed, tol=args.tol)
    print(format_table(res, f"random poses, shipped layouts (seed {args.seed})"))
    rand = random_layouts(args.random_layouts, args.seed) if args.random_layouts else []
    if rand:
        n = args.poses if args.random_poses is None else args.random_poses
        res = compare_casters(n, rand, args.seed + 1, tol=args.tol)
        print()
        print(format_table(res, f"random poses, {len(rand)} random layouts"))
    if args.walk_steps:
        walks = (("shipped", names, args.walk_steps), ("random", rand, args.random_walk_steps))
        for label, lays, steps in walks:
            if lays:
                res = compare_walks(lays, steps, args.seed + 2, tol=args.tol)
                print()
                title = (
                    f"A0 walks (lattice poses), {label} layouts: {res['steps']:,} steps, "
                    f"{res['collisions']:,} collisions, "
                    f"{res['step_mismatches']} other step mismatches"
                )
                print(format_table(res, title))


if __name__ == "__main__":
    main()
