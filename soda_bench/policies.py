"""Reference policies for demos, videos and tests: uniform random A0, and a scripted route.

The scripted policy plans an axis-aligned A0 route (Dijkstra over a lattice of poses 10 drive
steps apart, four headings a right angle apart, each drive or 90 deg turn costing 10 steps)
and follows it closed-loop from ``info["pose"]``, so it also works in physics mode. On the
T-maze it is the spec's route: 160 forward, 10 right, 160 forward (330 steps). It is not the
shortest route: the kinematic lattice has 40 headings, and :mod:`soda_bench.a0_optimum`
searches them.
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import numpy as np

from .envs.config import (
    BACKWARD,
    DRIVE_STEP,
    FORWARD,
    LEFT,
    NUM_ACTIONS,
    RIGHT,
    ROBOT_RADIUS,
    SUCCESS_TOL,
    TURN_STEP,
)
from .envs.layouts import Layout

_NODE_STEPS = 10  # drive steps between lattice nodes (0.25 m)
_TURN_COST = round(math.pi / 2 / TURN_STEP)  # 10 turn steps per right angle
POLICIES = ("random", "scripted")


class RandomPolicy:
    """Uniformly random A0 actions from a seeded generator (the SODA feature walk)."""

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> int:
        return int(self.rng.integers(NUM_ACTIONS))


def plan_route(layout: Layout, *, robot_radius: float = ROBOT_RADIUS) -> list[tuple[float, float]]:
    """Waypoints (x, y) of a shortest A0 route from the start to the goal region."""
    x0, y0, th0 = layout.start
    step = _NODE_STEPS * DRIVE_STEP
    headings = [th0 + h * math.pi / 2 for h in range(4)]
    unit = [(math.cos(t), math.sin(t)) for t in headings]

    def pos(node: tuple[int, int]) -> tuple[float, float]:
        i, j = node  # i along the start heading, j to its left
        return (
            x0 + step * (i * unit[0][0] + j * unit[1][0]),
            y0 + step * (i * unit[0][1] + j * unit[1][1]),
        )

    def clear(a: tuple[float, float], b: tuple[float, float]) -> bool:
        n = _NODE_STEPS
        return all(
            layout.clearance(
                a[0] + (b[0] - a[0]) * t / n, a[1] + (b[1] - a[1]) * t / n, limit=2 * robot_radius
            )
            > robot_radius  # touching is a collision
            for t in range(1, n + 1)
        )

    moves = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    start = ((0, 0), 0)
    dist = {start: 0}
    parent: dict[Any, Any] = {}
    queue = [(0, 0, start)]
    tie = 0
    gx, gy = layout.goal
    while queue:
        cost, _, state = heapq.heappop(queue)
        if cost > dist[state]:
            continue
        node, h = state
        px, py = pos(node)
        if math.hypot(px - gx, py - gy) <= layout.goal_radius + SUCCESS_TOL:
            route = [node]
            while state in parent:
                state = parent[state]
                if state[0] != route[-1]:
                    route.append(state[0])
            return [pos(n) for n in reversed(route)]
        nxt = ((node[0] + moves[h][0], node[1] + moves[h][1]), h)
        candidates = [(nxt, _NODE_STEPS)] if clear(pos(node), pos(nxt[0])) else []
        candidates += [((node, (h + 1) % 4), _TURN_COST), ((node, (h - 1) % 4), _TURN_COST)]
        for s, c in candidates:
            if cost + c < dist.get(s, math.inf):
                dist[s] = cost + c
                parent[s] = state
                tie += 1
                heapq.heappush(queue, (cost + c, tie, s))
    raise ValueError(f"layout {layout.name!r}: no A0 route from the start reaches the goal")


class ScriptedPolicy:
    """Follows :func:`plan_route`'s waypoints: turn toward the next one, then drive to it."""

    def __init__(self, layout: Layout) -> None:
        self.waypoints = plan_route(layout)
        self.reset()

    def reset(self) -> None:
        self._next = 1

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> int:
        x, y, th = info["pose"]
        while self._next < len(self.waypoints):
            wx, wy = self.waypoints[self._next]
            dx, dy = wx - x, wy - y
            along = dx * math.cos(th) + dy * math.sin(th)
            if math.hypot(dx, dy) < DRIVE_STEP / 2 or (
                abs(along) < DRIVE_STEP / 2 and math.hypot(dx, dy) < 2 * DRIVE_STEP
            ):
                self._next += 1
                continue
            err = (math.atan2(dy, dx) - th + math.pi) % (2 * math.pi) - math.pi
            if abs(err) > TURN_STEP / 2:
                return LEFT if err > 0 else RIGHT
            return FORWARD if along > 0 else BACKWARD
        return FORWARD


def make_policy(name: str, layout: Layout, *, seed: int | None = None) -> Any:
    if name == "random":
        return RandomPolicy(seed)
    if name == "scripted":
        return ScriptedPolicy(layout)
    raise ValueError(f"unknown policy {name!r}; use one of {POLICIES}")
