"""The shortest A0 route of a layout, and the proof of what is known about it.

:func:`a0_route` returns the shortest route the searches below find from the start to the
goal region, with a lower bound on every route's length: where the bound reaches the route,
the route is proven optimal (the T-maze's 271 steps). The result depends only on the layout's
text and the code that searches and replays it, so it is kept on disk per layout
(``route_cache_dir()``, beside the GNG cache, keyed by the layout's text, the search budget
and a digest of :data:`ROUTE_SOURCES`): a report or ``soda-bench mazes --routes`` pays for a
layout's search once, and a change to that code never reads an old answer.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np

from . import atomic
from . import world as kw
from .envs.config import (
    BACKWARD,
    DRIVE_STEP,
    FORWARD,
    LEFT,
    MAX_EPISODE_STEPS,
    RIGHT,
    ROBOT_RADIUS,
    SUCCESS_TOL,
    TURN_STEP,
    WALL_BORDER,
    MazeConfig,
)
from .envs.core import MazeSim, make_world
from .envs.layouts import Layout
from .envs.loading import load_layout
from .errors import ConfigError
from .jit import compiled
from .policies import ScriptedPolicy

# Run once per layout, for the docs: every function keeps numba's runtime (they allocate).
_jit = compiled(allocates=True)

# The cache file's own format; what a route depends on is keyed by the sources' digest.
ROUTE_VERSION = 1
# Every file whose code can change a route or a bound: this search, the scripted route, the
# compiled world and the sim it replays in, the env's constants and the layout's geometry
# (a test checks that every module it imports from the package is here).
ROUTE_SOURCES = (
    "a0_optimum.py",
    "policies.py",
    "world.py",
    "envs/config.py",
    "envs/core.py",
    "envs/layouts.py",
    "envs/loading.py",
)


# ---------------------------------------------------------------------------------------------
# The shortest A0 route of a layout, and what is proven about it.
#
# `_lattice_search` is exhaustive: A* over lattice poses (the heading count and the 20 move
# counts, the env's own state) through the compiled step, with an admissible lower bound: the
# larger of the geodesic around the walls to the goal disc in moves (turns ignored) and a
# turn-aware bound, the least over turn budgets t of t plus the geodesic in the norm of the
# headings within t of the current one (a route that turns t times uses no others), its last
# leg measured exactly into the disc. At the start the bound is taken over heading windows
# instead (a route that turns both ways pays for the way back). Where the search finishes,
# its route is optimal; where it runs out of states, no route is shorter than the f-level it
# reached. Past a corner the lattice holds many poses that are nearly as good (moves along
# two headings 9 deg apart mix in many ways that end fractions of a millimetre apart), so the
# search cannot exhaust a level there; on the T-maze, the plus and the L maze the bound at the
# start already equals the route (proven), on the loop it stays 8 steps short. Routes
# therefore come from `_monotone_routes`: for each heading walk that turns one way (each
# heading driven once, forward or backward), a mixed-integer programme over the drive lengths
# that keeps every drive clear of every wall box (both ends beyond a face, or the whole box on
# one side of the drive's line) and ends inside the goal disc, both with a 0.5 mm margin; its
# route is replayed in the compiled step.

_MARGIN = 5e-4  # m: the route programme's clearance beyond the robot radius and inside the goal
_MAX_WALK = 20  # turns: a monotone walk of more than half a revolution repeats its lines


@dataclass(frozen=True)
class A0Route:
    """The shortest A0 route found and what is proven about it.

    Attributes:
        actions: the route, A0 actions; in the kinematic env it reaches the goal region exactly
            at its last step without a collision (:func:`a0_route` checks this).
        lower_bound: no route of fewer steps exists (the exhaustive search proved it).
        states: lattice states the exhaustive search expanded.
    """

    actions: tuple[int, ...]
    lower_bound: int
    states: int

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def proven(self) -> bool:
        """Is the route optimal (the exhaustive search excluded every shorter one)?"""
        return self.lower_bound >= len(self.actions)


def _interior_boxes(layout: Layout) -> list[tuple[float, float, float, float]]:
    """The wall boxes inside the grid (the frame around it is the rectangle constraint)."""
    w, h = layout.width, layout.height
    return [
        (r.x0, r.y0, r.x1, r.y1)
        for r in layout.wall_rects(WALL_BORDER)
        if r.x0 >= 0 and r.y0 >= 0 and r.x1 <= w and r.y1 <= h
    ]


def _rounded_polygon(box: tuple[float, float, float, float], rho: float) -> np.ndarray:
    """Vertices (counter-clockwise) of a polygon inscribed in the box grown by ``rho``: the
    faces and 10 chords on each corner's quarter circle."""
    x0, y0, x1, y1 = box
    pts = []
    for (cx, cy), a0 in (((x1, y0), -90.0), ((x1, y1), 0.0), ((x0, y1), 90.0), ((x0, y0), 180.0)):
        for t in np.linspace(a0, a0 + 90.0, 11):
            pts.append((cx + rho * math.cos(math.radians(t)), cy + rho * math.sin(math.radians(t))))
    return np.array(pts)


def _edges(poly: np.ndarray) -> np.ndarray:
    """Per edge of a convex counter-clockwise polygon: outward normal (ax, ay) and offset c, so
    that a point x is outside the edge when a.x >= c."""
    out = []
    for p, q in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        e = q - p
        n = math.hypot(e[0], e[1])
        if n < 1e-12:
            continue
        a = np.array([e[1], -e[0]]) / n
        out.append((a[0], a[1], float(a @ p)))
    return np.array(out)


@_jit
def _visible(px, py, qx, qy, pverts, pstart, edges, estart) -> bool:
    """Does the segment p-q miss the interior of every polygon? Borderline cases count as
    visible (a shorter geodesic keeps the bound a bound)."""
    eps = 1e-9
    nx, ny = py - qy, qx - px  # the segment's normal
    for k in range(pstart.shape[0] - 1):
        separated = False
        for e in range(estart[k], estart[k + 1]):
            ax, ay, c = edges[e, 0], edges[e, 1], edges[e, 2]
            if ax * px + ay * py >= c - eps and ax * qx + ay * qy >= c - eps:
                separated = True
                break
        if not separated:
            lo, hi = 1e300, -1e300
            for v in range(pstart[k], pstart[k + 1]):
                s = nx * (pverts[v, 0] - px) + ny * (pverts[v, 1] - py)
                lo = min(lo, s)
                hi = max(hi, s)
            if lo >= -eps or hi <= eps:
                separated = True
        if not separated:
            return False
    return True


@_jit
def _geodesic_moves(x, y, nodes, node_dist, pverts, pstart, edges, estart, goal, inv_step) -> int:
    """A lower bound on the moves from (x, y) to the goal disc: the geodesic around the polygons
    (through a visible node and its distance to the goal centre) less the radius, in steps."""
    best = 1e300
    for i in range(nodes.shape[0]):
        if node_dist[i] >= 1e300:
            continue
        d = math.hypot(nodes[i, 0] - x, nodes[i, 1] - y) + node_dist[i]
        if d < best and _visible(x, y, nodes[i, 0], nodes[i, 1], pverts, pstart, edges, estart):
            best = d
    if best >= 1e300:
        return 0
    # int(): numba's math.ceil returns a float
    return max(0, int(math.ceil((best - goal[2]) * inv_step - 1e-9)))  # noqa: RUF046


# With this many turns left every lattice direction is available (headings k - 10 .. k + 10 and
# their reverses cover the circle), so more turns cannot lower the turn-aware bound further.
_TURN_HORIZON = 10


@_jit
def _gauge(vx, vy, base, lo, hi):
    """The fewest moves (fractional) that displace by (vx, vy) in move lengths along the
    headings ``base + j * 9 deg``, ``lo <= j <= hi``, forward or backward: the norm whose unit
    ball is the polygon of those directions, from the two directions either side of v."""
    n = math.hypot(vx, vy)
    if n == 0.0:
        return 0.0
    centre = base + 0.5 * (lo + hi) * kw.TURN_STEP
    psi = (math.atan2(vy, vx) - centre + math.pi) % (2 * math.pi) - math.pi
    if psi > math.pi / 2:  # a backward move: fold onto the forward half
        psi -= math.pi
    elif psi < -math.pi / 2:
        psi += math.pi
    width = hi - lo
    if width == 0:
        return n if abs(psi) < 1e-12 else 1e300
    span = 0.5 * width * kw.TURN_STEP
    if abs(psi) <= span:
        i = min(max(math.floor((psi + span) / kw.TURN_STEP), 0), width - 1)
        a = -span + i * kw.TURN_STEP
        b = a + kw.TURN_STEP
    elif psi > 0:  # between the last heading and the reverse of the first
        a, b = span, math.pi - span
    else:
        a, b = -math.pi + span, -span
    return n * (math.sin(b - psi) + math.sin(psi - a)) / math.sin(b - a)


@_jit
def _support(nx, ny, base, lo, hi):
    """The support function at the normal n of the unit ball of :func:`_gauge`: the largest
    ``|n . d|`` over its headings d."""
    h = 0.0
    for j in range(lo, hi + 1):
        a = base + j * kw.TURN_STEP
        h = max(h, abs(nx * math.cos(a) + ny * math.sin(a)))
    return h


@_jit
def _gauge_to_disc(vx, vy, r, base, lo, hi):
    """The fewest moves (fractional, in metres) along :func:`_gauge`'s headings that end
    inside the disc of radius r around the displacement v: the least l with v in l B + r D
    (B the gauge's unit ball), which is the largest ``(n . v - r) / h(n)`` over unit normals n
    (h the support function of B). Any n gives a lower bound; the candidates hold the
    maximiser: the normals of B's edges (where v - l B's nearest point lies on an edge) and,
    per vertex w of B, the normals from the roots of |v - l w| = r (on its arc)."""
    if vx * vx + vy * vy <= r * r:
        return 0.0
    best = 0.0
    half = kw.TURN_STEP / 2
    for j in range(lo, hi + 1):  # edge normals: between neighbouring headings, and across
        a = base + j * kw.TURN_STEP + half  # the gap past the last heading
        if j == hi:
            a = base + 0.5 * (lo + hi) * kw.TURN_STEP + math.pi / 2
        for sign in (1.0, -1.0):
            nx, ny = sign * math.cos(a), sign * math.sin(a)
            best = max(best, (nx * vx + ny * vy - r) / _support(nx, ny, base, lo, hi))
    for j in range(lo, hi + 1):  # vertex arcs
        a = base + j * kw.TURN_STEP
        for sign in (1.0, -1.0):
            wx, wy = sign * math.cos(a), sign * math.sin(a)
            vw = vx * wx + vy * wy
            disc = vw * vw - (vx * vx + vy * vy) + r * r
            if disc < 0.0:
                continue
            for root in (vw - math.sqrt(disc), vw + math.sqrt(disc)):
                nx, ny = vx - root * wx, vy - root * wy
                norm = math.hypot(nx, ny)
                if norm < 1e-12:
                    continue
                nx, ny = nx / norm, ny / norm
                best = max(best, (nx * vx + ny * vy - r) / _support(nx, ny, base, lo, hi))
    return best


@_jit
def _may_see_disc(px, py, goal, pverts, pstart, edges, estart) -> bool:
    """False only when some polygon hides the whole goal disc from p: the disc lies strictly
    inside the polygon's angular cone from p and strictly beyond the chord between the cone's
    two extreme vertices (every ray from p into the open cone meets the polygon's interior
    before that chord). True otherwise, also where several polygons hide it together (a
    superset of the points that see the disc keeps the bound a bound)."""
    eps = 1e-9
    gx, gy, r = goal[0], goal[1], goal[2]
    d = math.hypot(gx - px, gy - py)
    if d <= r + eps:
        return True
    ux, uy = (gx - px) / d, (gy - py) / d
    half = math.asin(r / d)
    for k in range(pstart.shape[0] - 1):
        lo, hi = 1e300, -1e300
        ilo, ihi = -1, -1
        for v in range(pstart[k], pstart[k + 1]):
            ex, ey = pverts[v, 0] - px, pverts[v, 1] - py
            if ex * ex + ey * ey < 1e-24:
                continue  # p is this vertex: the others span its tangent cone
            a = math.atan2(ux * ey - uy * ex, ux * ex + uy * ey)
            if a < lo:
                lo, ilo = a, v
            if a > hi:
                hi, ihi = a, v
        if ilo < 0 or hi - lo >= math.pi - eps:
            continue  # no cone of less than half a turn around the disc's direction
        if lo >= -half - eps or hi <= half + eps:
            continue  # the disc is not inside the cone
        t1x, t1y = pverts[ilo, 0], pverts[ilo, 1]
        cx, cy = pverts[ihi, 0] - t1x, pverts[ihi, 1] - t1y
        n = math.hypot(cx, cy)
        side_p = (cx * (py - t1y) - cy * (px - t1x)) / n
        side_g = (cx * (gy - t1y) - cy * (gx - t1x)) / n
        if side_p * side_g < 0.0 and abs(side_g) >= r + eps:
            return False
    return True


def _windows() -> np.ndarray:
    """The heading windows of the start's bound, (lo, hi, turns) by turns: a route whose
    headings run from k + lo to k + hi (lo <= 0 <= hi) turns at least hi - lo + min(-lo, hi)
    times (it reaches both ends from k). With hi - lo = 19 the headings and their reverses
    hold every lattice direction: wider windows cannot shorten the moves, only add turns."""
    out = [
        (-a, b, a + b + min(a, b))
        for a in range(kw.HALF_HEADINGS)
        for b in range(kw.HALF_HEADINGS - a)
        if a + b > 0
    ]
    return np.array(sorted(out, key=lambda w: w[2]), np.int64)


@_jit
def _graph(nodes, goal, pverts, pstart, edges, estart):
    """The visibility graph of the nodes, and which nodes may see the goal disc."""
    nn = nodes.shape[0]
    vis = np.zeros((nn, nn), np.bool_)
    for i in range(nn):
        for j in range(i + 1, nn):
            vis[i, j] = vis[j, i] = _visible(
                nodes[i, 0], nodes[i, 1], nodes[j, 0], nodes[j, 1], pverts, pstart, edges, estart
            )
    sees = np.zeros(nn, np.bool_)
    for i in range(nn):
        sees[i] = _may_see_disc(nodes[i, 0], nodes[i, 1], goal, pverts, pstart, edges, estart)
    return vis, sees


@_jit
def _disc_distances(nodes, vis, sees, goal, base, lo, hi, dist):
    """Into ``dist``: each node's shortest distance to the goal disc over the visibility graph
    in :func:`_gauge` of the headings base + lo .. hi (the last leg from a node that may see
    the disc: :func:`_gauge_to_disc`). Dijkstra over a few dozen nodes."""
    nn = nodes.shape[0]
    dist[:] = 1e300
    for i in range(nn):
        if sees[i]:
            dist[i] = _gauge_to_disc(
                goal[0] - nodes[i, 0], goal[1] - nodes[i, 1], goal[2], base, lo, hi
            )
    done = np.zeros(nn, np.bool_)
    for _ in range(nn):
        u, best = -1, 1e300
        for v in range(nn):
            if not done[v] and dist[v] < best:
                u, best = v, dist[v]
        if u < 0:
            break
        done[u] = True
        for v in range(nn):
            if not done[v] and vis[u, v]:
                d = dist[u] + _gauge(
                    nodes[u, 0] - nodes[v, 0], nodes[u, 1] - nodes[v, 1], base, lo, hi
                )
                dist[v] = min(dist[v], d)


@_jit
def _gauge_tables(nodes, pverts, pstart, edges, estart, th0, goal, windows):
    """:func:`_disc_distances` per heading k and turn budget t (1.._TURN_HORIZON, the
    headings within t of k), and per window of :func:`_windows` at the start's heading."""
    vis, sees = _graph(nodes, goal, pverts, pstart, edges, estart)
    nn = nodes.shape[0]
    out = np.full((kw.HEADING_STEPS, _TURN_HORIZON + 1, nn), 1e300)
    for k in range(kw.HEADING_STEPS):
        for t in range(1, _TURN_HORIZON + 1):
            _disc_distances(nodes, vis, sees, goal, th0 + k * kw.TURN_STEP, -t, t, out[k, t])
    win = np.full((windows.shape[0], nn), 1e300)
    for w in range(windows.shape[0]):
        _disc_distances(nodes, vis, sees, goal, th0, windows[w, 0], windows[w, 1], win[w])
    return out, win


@_jit
def _straight_moves(x, y, base, goal, inv_step):
    """The moves of one straight run along heading ``base`` into the goal disc (walls
    ignored), or 1e300 where that line misses the disc."""
    dx, dy = goal[0] - x, goal[1] - y
    c, s = math.cos(base), math.sin(base)
    along, lat = dx * c + dy * s, dy * c - dx * s
    if abs(lat) > goal[2]:
        return 1e300
    return max(0.0, abs(along) - math.sqrt(goal[2] ** 2 - lat * lat)) * inv_step


@_jit
def _leg_moves(x, y, base, lo, hi, row, visible, direct, nodes, goal):
    """The geodesic (metres) from (x, y) into the goal disc in :func:`_gauge` of the headings
    base + lo .. hi: straight into it where (x, y) may see it, else through a visible node
    (``row``: the nodes' :func:`_disc_distances`)."""
    m = 1e300
    if direct:
        m = _gauge_to_disc(goal[0] - x, goal[1] - y, goal[2], base, lo, hi)
    for i in range(nodes.shape[0]):
        if visible[i] and row[i] < 1e299:
            m = min(m, _gauge(nodes[i, 0] - x, nodes[i, 1] - y, base, lo, hi) + row[i])
    return m


@_jit
def _sight(x, y, nodes, goal, pverts, pstart, edges, estart):
    """Which nodes (x, y) sees, and whether it may see the goal disc."""
    nn = nodes.shape[0]
    visible = np.zeros(nn, np.bool_)
    for i in range(nn):
        visible[i] = _visible(x, y, nodes[i, 0], nodes[i, 1], pverts, pstart, edges, estart)
    return visible, _may_see_disc(x, y, goal, pverts, pstart, edges, estart)


@_jit
def _steps(best):
    if best >= 1e299:
        return 0
    # int(): numba's math.ceil returns a float
    return max(0, int(math.ceil(best - 1e-7)))  # noqa: RUF046


@_jit
def _budget_moves(x, y, base, windows, rows, nodes, pverts, pstart, edges, estart, goal, inv_step):
    """The least, over heading windows (lo, hi, turns) sorted by turns, of the turns plus
    :func:`_leg_moves` in the window's gauge (``rows``: its nodes' :func:`_disc_distances`),
    and of one straight run along ``base`` with no turn (walls ignored)."""
    best = _straight_moves(x, y, base, goal, inv_step)
    visible, direct = _sight(x, y, nodes, goal, pverts, pstart, edges, estart)
    for w in range(windows.shape[0]):
        turns = windows[w, 2]
        if turns >= best:
            break
        m = _leg_moves(
            x, y, base, windows[w, 0], windows[w, 1], rows[w], visible, direct, nodes, goal
        )
        best = min(best, turns + m * inv_step)
    return _steps(best)


# The turn budgets of _turn_moves as windows: t turns allow the headings within t of k.
_SYMMETRIC = np.array([(-t, t, t) for t in range(1, _TURN_HORIZON + 1)], np.int64)


@_jit
def _turn_moves(x, y, k, th0, nodes, tables, pverts, pstart, edges, estart, goal, inv_step):
    """A lower bound on the steps (turns and moves) from heading count k at (x, y) to the goal
    disc: the least over turn budgets t of t plus the moves of a route that only uses the
    headings within t of k (:func:`_budget_moves`)."""
    base = th0 + k * kw.TURN_STEP
    return _budget_moves(
        x, y, base, _SYMMETRIC, tables[k, 1:], nodes, pverts, pstart, edges, estart, goal, inv_step
    )


@_jit
def _window_moves(
    x, y, th0, nodes, window_tables, windows, pverts, pstart, edges, estart, goal, inv_step
):
    """The start's bound: as :func:`_turn_moves` at heading count 0, over the windows of
    :func:`_windows` (a route turning both ways pays for the way back). Tighter, and about 20
    times the work: the search takes it at the start only (its level carries to every state)."""
    return _budget_moves(
        x, y, th0, windows, window_tables, nodes, pverts, pstart, edges, estart, goal, inv_step
    )


@_jit
def _lattice_search(
    flat_world,
    x0,
    y0,
    th0,
    bound,
    max_states,
    nodes,
    node_dist,
    pverts,
    pstart,
    edges,
    estart,
    tables,
    window_tables,
    windows,
):
    """A* over lattice poses, exhaustive up to cost ``bound`` or ``max_states`` states. Returns
    (cost, level, states, actions): cost -1 when no route of cost <= bound was found, level the
    f-level it completed (no route of cost < level exists) and the route's actions.

    The bound is the larger of the geodesic (:func:`_geodesic_moves`) and the turn-aware one
    (:func:`_turn_moves`; at the start :func:`_window_moves`). The latter is admissible but
    not consistent (a move can lower it by more than one), so a state's f is at least its
    parent's (pathmax: every route through the child runs through the parent), and the level
    drops back to any f pushed below it."""
    w = kw.unpack_world(flat_world)
    p = w.params
    goal = np.array([p[kw.P_GOAL_X], p[kw.P_GOAL_Y], p[kw.P_SUCCESS_R]])
    inv_step = 1.0 / kw.DRIVE_STEP
    nc = kw.HALF_HEADINGS
    counts = np.zeros((max_states, nc), np.int16)
    heading = np.zeros(max_states, np.int8)
    cost = np.zeros(max_states, np.int32)
    parent = np.full(max_states, -1, np.int32)
    action = np.zeros(max_states, np.int8)
    closed = np.zeros(max_states, np.bool_)
    f_of = np.zeros(max_states, np.int32)
    size = 1
    while size < 2 * max_states:
        size *= 2
    table = np.full(size, -1, np.int32)
    # bucket queue by f, each bucket a stack (last in, first out: deep routes first)
    cap = 4 * max_states
    q_state = np.zeros(cap, np.int32)
    q_next = np.full(cap, -1, np.int32)
    head = np.full(bound + 2, -1, np.int32)
    nq = 0
    st = np.zeros(kw.STATE_SIZE)
    kw.set_origin(st, x0, y0, th0)
    n = 1
    f0 = max(
        _geodesic_moves(x0, y0, nodes, node_dist, pverts, pstart, edges, estart, goal, inv_step),
        _window_moves(
            x0,
            y0,
            th0,
            nodes,
            window_tables,
            windows,
            pverts,
            pstart,
            edges,
            estart,
            goal,
            inv_step,
        ),
        1,  # the goal is only ever reached by a step
    )
    empty = np.zeros(0, np.int8)
    if f0 > bound:
        return -1, f0, 0, empty
    q_state[0] = 0
    f_of[0] = f0
    head[f0] = 0
    nq = 1
    expanded = 0
    f = f0
    child = np.zeros(kw.STATE_SIZE)
    while f <= bound:
        e = head[f]
        if e < 0:
            f += 1
            continue
        head[f] = q_next[e]
        i = q_state[e]
        if closed[i]:
            continue
        closed[i] = True
        expanded += 1
        kw.set_origin(st, x0, y0, th0)
        for j in range(nc):
            st[kw.COUNTS + j] = counts[i, j]
        st[kw.K] = heading[i]
        st[kw.TH] = th0 + heading[i] * kw.TURN_STEP
        st[kw.X], st[kw.Y] = kw.lattice_xy(st)
        if i > 0 and kw.within_goal(w, st[kw.X], st[kw.Y]):
            route = np.zeros(cost[i], np.int8)
            k = i
            while parent[k] >= 0:
                route[cost[k] - 1] = action[k]
                k = parent[k]
            return cost[i], cost[i], expanded, route
        g = cost[i] + 1
        for a in range(4):
            child[:] = st
            if kw.move(w, child, a):
                continue  # a collision changes nothing
            hv = _geodesic_moves(
                child[kw.X],
                child[kw.Y],
                nodes,
                node_dist,
                pverts,
                pstart,
                edges,
                estart,
                goal,
                inv_step,
            )
            kc = int(child[kw.K])
            hv = max(
                hv,
                _turn_moves(
                    child[kw.X],
                    child[kw.Y],
                    kc,
                    th0,
                    nodes,
                    tables,
                    pverts,
                    pstart,
                    edges,
                    estart,
                    goal,
                    inv_step,
                ),
            )
            fc = max(g + hv, f_of[i])
            if fc > bound:
                continue
            hsh = np.uint64(kc + 1) * np.uint64(0x9E3779B97F4A7C15)
            for j in range(nc):
                hsh = (hsh ^ np.uint64(int(child[kw.COUNTS + j]) & 0xFFFF)) * np.uint64(
                    0x100000001B3
                )
            slot = np.int64(hsh >> np.uint64(33)) & (size - 1)
            while True:
                t = table[slot]
                if t < 0:
                    break
                same = heading[t] == kc
                if same:
                    for j in range(nc):
                        if counts[t, j] != int(child[kw.COUNTS + j]):
                            same = False
                            break
                if same:
                    break
                slot = (slot + 1) & (size - 1)
            t = table[slot]
            if t >= 0:
                if cost[t] <= g:
                    continue
                # A shorter way to a known state, perhaps expanded already (the bound is not
                # consistent): reopen it.
                cost[t], parent[t], action[t], f_of[t] = g, i, a, fc
                closed[t] = False
            else:
                if n >= max_states:
                    return -1, f, expanded, empty  # out of states: levels below f are done
                t = n
                n += 1
                table[slot] = t
                for j in range(nc):
                    counts[t, j] = int(child[kw.COUNTS + j])
                heading[t], cost[t], parent[t], action[t], f_of[t] = kc, g, i, a, fc
            if nq >= cap:
                return -1, f, expanded, empty
            f = min(f, fc)  # no entry is ever left below the level
            q_state[nq] = t
            q_next[nq] = head[fc]
            head[fc] = nq
            nq += 1
    return -1, bound + 1, expanded, empty


class _Geodesic(NamedTuple):
    """The polygons and graph of the geodesic bound, as the compiled search takes them."""

    nodes: np.ndarray
    node_dist: np.ndarray
    pverts: np.ndarray
    pstart: np.ndarray
    edges: np.ndarray
    estart: np.ndarray
    tables: np.ndarray  # (headings, turn budgets, nodes): see _gauge_tables
    window_tables: np.ndarray  # (windows, nodes) at the start's heading
    windows: np.ndarray  # (lo, hi, turns) per window: see _windows


def _geodesic(layout: Layout) -> _Geodesic:
    """The lower-bound geometry: every interior wall box grown by the distance a lattice move
    keeps from it (its two ends are more than a robot radius away, so all of it is at least
    sqrt(r^2 - (step/2)^2)), as inscribed polygons; the graph of their vertices and the goal
    centre with each node's shortest distance to that centre. The goal disc counts as reached
    from its centre less its radius only when no polygon comes within the radius of the centre
    (then every free point of the disc sees the centre); otherwise the bound ignores the walls."""
    rho = math.sqrt(ROBOT_RADIUS**2 - (DRIVE_STEP / 2) ** 2) - 1e-7
    polys = [_rounded_polygon(b, rho) for b in _interior_boxes(layout)]
    gx, gy = layout.goal
    radius = layout.goal_radius + SUCCESS_TOL
    w, h = layout.width, layout.height
    star = rho < gx < w - rho and rho < gy < h - rho
    for poly in polys:
        es = _edges(poly)
        if (es[:, :2] @ np.array([gx, gy]) - es[:, 2]).max() < radius:
            star = False  # the polygon reaches into the goal disc
    if not star:
        polys = []
    pverts = np.concatenate(polys) if polys else np.zeros((0, 2))
    pstart = np.cumsum([0] + [len(p) for p in polys]).astype(np.int64)
    edge_list = [_edges(p) for p in polys]
    edges = np.concatenate(edge_list) if edge_list else np.zeros((0, 3))
    estart = np.cumsum([0] + [len(e) for e in edge_list]).astype(np.int64)
    # nodes: the goal centre first, then the polygon vertices inside the rectangle
    cand = [(gx, gy)] + [
        (float(x), float(y)) for x, y in pverts if rho <= x <= w - rho and rho <= y <= h - rho
    ]
    nodes = np.array(cand)
    dist = np.full(len(nodes), 1e300)
    dist[0] = 0.0
    done = np.zeros(len(nodes), bool)
    for _ in range(len(nodes)):  # Dijkstra on the visibility graph (a few dozen nodes)
        u = int(np.argmin(np.where(done, np.inf, dist)))
        if done[u] or dist[u] >= 1e300:
            break
        done[u] = True
        for v in range(len(nodes)):
            if done[v]:
                continue
            d = dist[u] + math.dist(nodes[u], nodes[v])
            # cast: a node is an (x, y) row, two arguments (mypy cannot count an array's).
            if d < dist[v] and _visible(
                *cast("tuple[float, float]", nodes[u]),
                *cast("tuple[float, float]", nodes[v]),
                pverts,
                pstart,
                edges,
                estart,
            ):
                dist[v] = d
    goal = np.array([gx, gy, radius])
    windows = _windows()
    tables, window_tables = _gauge_tables(
        nodes, pverts, pstart, edges, estart, layout.start[2], goal, windows
    )
    return _Geodesic(nodes, dist, pverts, pstart, edges, estart, tables, window_tables, windows)


def _route_actions(walk: list[int], runs: list[int]) -> list[int]:
    """A0 actions of runs along a heading walk: turn to each heading, then drive."""
    out: list[int] = []
    here = 0
    for h, n in zip(walk, runs, strict=True):
        out += [LEFT if h > here else RIGHT] * abs(h - here)
        here = h
        out += [FORWARD if n > 0 else BACKWARD] * abs(n)
    return out


def _replay(config: MazeConfig, actions: list[int]) -> list[int] | None:
    """The route as the compiled kinematic step plays it, up to its first success; None when
    it collides or never succeeds."""
    world = make_world(config)
    flat = kw.pack_world(world)
    state = kw.new_state()
    kw.set_origin(state, *config.maze.start)
    for t, a in enumerate(actions):
        code = _move_code(flat, state, a)
        if code & 1:
            return None
        if code & 2:
            return actions[: t + 1]
    return None


@_jit
def _move_code(flat_world, state, a):
    w = kw.unpack_world(flat_world)
    return kw.step_code(w, state, kw.move(w, state, a))


def _walk_programme(
    layout: Layout, walk: list[int], cutoff: int, *, node_limit: int = 1000
) -> list[int] | None:
    """The shortest drives along ``walk`` (one per heading, signed, whole moves) that keep a
    margin from every wall and end inside the goal disc, at most ``cutoff`` steps in all turns
    included; None when there are none. Each drive's segment is kept clear of each wall box
    by one of: both ends beyond a face, or the box wholly on one side of the drive's line."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    x0, y0, th0 = layout.start
    w, h = layout.width, layout.height
    rho = ROBOT_RADIUS + _MARGIN
    m = len(walk)
    turns = sum(abs(b - a) for a, b in itertools.pairwise([0, *walk]))
    dirs = np.array([[math.cos(th0 + k * TURN_STEP), math.sin(th0 + k * TURN_STEP)] for k in walk])
    lo_xy, hi_xy = np.array([rho, rho]), np.array([w - rho, h - rho])
    corners = np.array([[lo_xy[0], lo_xy[1]], [hi_xy[0], lo_xy[1]], [lo_xy[0], hi_xy[1]], hi_xy])
    options = []  # per box: its faces that part of the rectangle lies beyond, its corners
    for x_0, y_0, x_1, y_1 in _interior_boxes(layout):
        verts = np.array([[x_0, y_0], [x_1, y_0], [x_0, y_1], [x_1, y_1]])
        faces = [
            (a, c)
            for a, c in (
                (np.array([1.0, 0.0]), x_1 + rho),
                (np.array([-1.0, 0.0]), rho - x_0),
                (np.array([0.0, 1.0]), y_1 + rho),
                (np.array([0.0, -1.0]), rho - y_0),
            )
            if (corners @ a).max() >= c  # some of the rectangle lies beyond the face
        ]
        options.append((faces, verts))
    # variables: per drive n+ and n- (moves), P (its end); per drive and box one binary an option
    nv = 0
    col: dict[Any, int] = {}
    for i in range(m):
        for key, k in ((("n+", i), 1), (("n-", i), 1), (("P", i), 2)):
            col[key] = nv
            nv += k
    for i in range(m):
        for b, (faces, _) in enumerate(options):
            col[("z", i, b)] = nv
            nv += len(faces) + 2
    rows: list[np.ndarray] = []
    lo: list[float] = []
    hi: list[float] = []

    def add(coef: dict[int, float], low: float, high: float = math.inf) -> None:
        r = np.zeros(nv)
        for j, v in coef.items():
            r[j] += v
        rows.append(r)
        lo.append(low)
        hi.append(high)

    integrality = np.zeros(nv)
    lower = np.zeros(nv)
    upper = np.full(nv, np.inf)
    objective = np.zeros(nv)
    start = np.array([x0, y0])

    def big(a: np.ndarray, c: float) -> float:
        # the least M that switches `a.P >= c` off anywhere in the rectangle (tight: HiGHS's
        # relaxations, and so its search, depend on it)
        return max(c - float((corners @ a).min()), 0.0) + 1e-6

    for i in range(m):
        npos, nneg, pc = col[("n+", i)], col[("n-", i)], col[("P", i)]
        objective[[npos, nneg]] = 1.0
        integrality[[npos, nneg]] = 1
        upper[[npos, nneg]] = cutoff
        lower[pc : pc + 2], upper[pc : pc + 2] = lo_xy, hi_xy
        for ax in range(2):  # P_i = P_{i-1} + step (n+ - n-) d_i
            coef = {pc + ax: 1.0, npos: -DRIVE_STEP * dirs[i, ax], nneg: DRIVE_STEP * dirs[i, ax]}
            if i > 0:
                coef[col[("P", i - 1)] + ax] = -1.0
            b0 = start[ax] if i == 0 else 0.0
            add(coef, b0, b0)
        left = np.array([-dirs[i, 1], dirs[i, 0]])
        for b, (faces, verts) in enumerate(options):
            z = col[("z", i, b)]
            nz = len(faces) + 2
            integrality[z : z + nz] = 1
            upper[z : z + nz] = 1
            add(dict.fromkeys(range(z, z + nz), 1.0), 1.0, 1.0)
            for k, (a, c) in enumerate(faces):  # both ends beyond the face
                add({pc: a[0], pc + 1: a[1], z + k: -big(a, c)}, c - big(a, c))
                if i > 0:
                    prev = col[("P", i - 1)]
                    add({prev: a[0], prev + 1: a[1], z + k: -big(a, c)}, c - big(a, c))
                elif a @ start < c:
                    upper[z + k] = 0
            for k, sign in ((len(faces), 1.0), (len(faces) + 1, -1.0)):
                for v in verts:  # every box corner on one side of the line, rho away
                    a, c = -sign * left, rho - sign * (left @ v)
                    add(
                        {pc: -sign * left[0], pc + 1: -sign * left[1], z + k: -big(a, c)},
                        c - big(a, c),
                    )
    add(
        {col[("n+", i)]: 1.0 for i in range(m)} | {col[("n-", i)]: 1.0 for i in range(m)},
        0.0,
        cutoff - turns,
    )
    gx, gy = layout.goal
    sides = 64
    apothem = (layout.goal_radius - _MARGIN) * math.cos(math.pi / sides)
    last = col[("P", m - 1)]
    for t in range(sides):  # the end inside a polygon inside the goal disc
        a = np.array([math.cos(2 * math.pi * t / sides), math.sin(2 * math.pi * t / sides)])
        add({last: a[0], last + 1: a[1]}, -math.inf, a @ np.array([gx, gy]) + apothem)
    res = milp(
        objective,
        constraints=LinearConstraint(np.array(rows), lo, hi),
        integrality=integrality,
        bounds=Bounds(lower, upper),
        options={"node_limit": node_limit, "time_limit": 60.0},
    )
    if res.x is None:
        return None
    runs = [round(res.x[col[("n+", i)]] - res.x[col[("n-", i)]]) for i in range(m)]
    return _route_actions(walk, runs)


def _monotone_routes(
    layout: Layout, config: MazeConfig, best: list[int] | None, moves_lb: int
) -> list[int] | None:
    """The shortest replayed route over the monotone walks, starting from ``best`` (None: no
    route yet): walks of 0, 1, 2, ... turns each way, up to two turns past the best walk so
    far (a longer walk only adds turns to the same drives) or until the turns alone make a
    walk longer than the best."""
    best_turns = None
    for turns in range(_MAX_WALK + 1):
        limit = MAX_EPISODE_STEPS + 1 if best is None else len(best)
        if turns + max(moves_lb, 1) >= limit:
            break
        if best_turns is not None and turns > best_turns + 2:
            break
        for side in (-1, 1) if turns else (1,):
            walk = [side * k for k in range(turns + 1)]
            # fewer branch-and-bound nodes for long walks: their programmes are larger, and
            # the search only needs good routes (what is proven comes from the lattice search)
            nodes = 1000 if turns <= 12 else 300
            cutoff = MAX_EPISODE_STEPS if best is None else len(best) - 1
            route = _walk_programme(layout, walk, cutoff, node_limit=nodes)
            played = None if route is None else _replay(config, route)
            if played is not None and (best is None or len(played) < len(best)):
                best, best_turns = played, turns
    return best


def _scripted_actions(layout: Layout, config: MazeConfig) -> list[int] | None:
    """The actions the scripted policy takes in the kinematic env (the axis-aligned route), or
    None where its coarse grid finds no route."""
    try:
        policy = ScriptedPolicy(layout)
    except ValueError:
        return None
    sim = MazeSim(config)
    actions = []
    for _ in range(MAX_EPISODE_STEPS):
        a = policy(sim.ranges, sim.info())
        actions.append(a)
        if sim.step(a).success:
            return actions
    return None


@functools.lru_cache(maxsize=32)
def _a0_route(layout: Layout, max_states: int) -> A0Route:
    config = MazeConfig(layout=layout)
    geo = _geodesic(layout)
    x0, y0, th0 = layout.start
    flat = kw.pack_world(make_world(config))
    goal = np.array([*layout.goal, layout.goal_radius + SUCCESS_TOL])
    moves_lb = _geodesic_moves(x0, y0, *geo[:6], goal, 1.0 / DRIVE_STEP)
    # The programmes give the route; the exhaustive search then excludes what it can below it
    # (all of it on a straight layout, where the programme's route is the optimum already).
    best = _monotone_routes(layout, config, _scripted_actions(layout, config), moves_lb)
    bound = MAX_EPISODE_STEPS if best is None else len(best) - 1
    found, level, states, route = _lattice_search(flat, x0, y0, th0, bound, max_states, *geo)
    if found >= 0:  # shorter than every programme: the search's own route is the optimum
        best, level = [int(a) for a in route], int(found)
    if best is None:
        raise ConfigError(
            f"layout {layout.name!r}: no A0 route found (the lattice search stopped after "
            f"{states} states, and no route is shorter than {level} steps)"
        )
    return A0Route(tuple(best), int(min(level, len(best))), int(states))


def route_cache_dir() -> Path:
    """Where proven routes are kept: ``routes/`` beside the GNG cache (``SODA_BENCH_CACHE``,
    default ``~/.cache/soda_bench``)."""
    root = os.environ.get("SODA_BENCH_CACHE", Path.home() / ".cache" / "soda_bench")
    return Path(root) / "routes"


@functools.cache
def _sources_digest() -> str:
    package = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in ROUTE_SOURCES:
        h.update(name.encode())
        h.update((package / name).read_bytes())
    return h.hexdigest()[:16]


def _cache_file(maze: Layout, max_states: int) -> Path:
    key = json.dumps([maze.to_text(), max_states, ROUTE_VERSION, _sources_digest()])
    return route_cache_dir() / f"{hashlib.sha256(key.encode()).hexdigest()[:20]}.json"


def _cached(maze: Layout, max_states: int) -> A0Route | None:
    path = _cache_file(maze, max_states)
    try:
        data = json.loads(path.read_text())
        if (data["version"], data["code"], data["layout"]) != (
            ROUTE_VERSION,
            _sources_digest(),
            maze.to_text(),
        ):
            return None
        return A0Route(tuple(int(a) for a in data["actions"]), int(data["lower_bound"]),
                       int(data["states"]))  # fmt: skip
    except (OSError, ValueError, KeyError, TypeError):
        return None  # none yet, or damaged: computed again


def a0_route(
    layout: str | Layout = "tmaze", *, max_states: int = 50_000, cache: bool = True
) -> A0Route:
    """The shortest A0 route this module finds from the layout's start to its goal region, and
    what is proven about it.

    The route is the shortest of the monotone-walk programmes' routes (and of the scripted
    route), replayed in the compiled step; the exhaustive lattice search (up to ``max_states``
    states) then looks for a shorter one: it proves the route optimal where it finishes, and
    otherwise gives :attr:`A0Route.lower_bound`. Kept in the process and, with ``cache``, on
    disk per layout (:func:`route_cache_dir`): on a shipped layout 2 to 4 s the first time
    (the loop: about 25 s, its programmes), a file read after.
    """
    if isinstance(max_states, bool) or not isinstance(max_states, int) or max_states < 1:
        raise ConfigError(f"max_states={max_states!r} is not allowed; use an integer >= 1")
    try:
        maze = layout if isinstance(layout, Layout) else load_layout(layout)
    except (TypeError, ValueError) as e:
        raise ConfigError(str(e)) from None
    if cache:
        found = _cached(maze, max_states)
        if found is not None:
            return found
    route = _a0_route(maze, max_states)
    if cache:
        data = {
            "version": ROUTE_VERSION,
            "code": _sources_digest(),
            "layout": maze.to_text(),
            "max_states": max_states,
            "actions": list(route.actions),
            "lower_bound": route.lower_bound,
            "states": route.states,
        }
        # An unwritable cache costs the next call the search, nothing else.
        with contextlib.suppress(Exception):
            atomic.write_text(_cache_file(maze, max_states), json.dumps(data))
    return route


def shortest_a0_route(layout: str | Layout = "tmaze") -> list[int]:
    """The A0 actions of :func:`a0_route`'s route."""
    return list(a0_route(layout).actions)
