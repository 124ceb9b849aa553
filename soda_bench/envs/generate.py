"""Generated mazes: seeded perfect mazes as layouts, named by a string.

``"random:seed=3,size=4x4,loops=0"`` (every key but ``seed`` optional) is accepted wherever a
layout is, from ``gym.make(..., layout=...)`` to ``reproduce --set layout=...``. ``size`` is
rows x columns of maze cells; each cell is a free grid cell at odd coordinates and the walls
between them grid cells too, so a 4x4 maze is a 7x7 grid, ``cell`` metres a grid cell (default
2 m: the T-maze's corridors are 2 m wide); everything outside the grid is wall. The maze is a
random spanning tree of the cells (a depth-first "recursive backtracker": corridors one cell
wide, junctions and dead ends, one route between any two cells), then ``loops`` walls between
neighbouring cells opened at random (each a second route around somewhere).

Start and goal are placed by rule: the two ends of the longest shortest path between free
cells (the maze's diameter; its first end, in scan order, is the start), the start facing along
that path, the goal at the far end's centre with the T-maze's 0.5 m radius. The result is an
ordinary layout: the same text, the same checks as a hand-made one.

Why not labmaze (installed with dm-control, as Memory Maze and DeepMind Lab use it): its
``RandomMaze`` leaves open three-cell-wide areas even with ``max_rooms=0``, and SODA's task is a
maze of corridors and junctions; and a generator of our own draws from a counter-based
SplitMix64 stream written here, so the same spec gives the same maze on every machine whatever
the numpy or labmaze version (a test holds a few seeds to their text).
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, TypedDict, cast

from ..errors import ConfigError
from .layouts import Layout, describe, parse_layout

PREFIX = "random:"
MAX_CELLS = 25  # maze cells a side
MAX_SEED = 2**63 - 1
GOAL_RADIUS = 0.5
_KEYS = ("seed", "size", "loops", "cell")
_MASK = (1 << 64) - 1


@dataclass(frozen=True)
class MazeSpec:
    """A generated maze: ``size`` (rows, cols) of maze cells (1..25 each, at least 2 in all),
    ``loops`` walls opened after the tree is carved, ``cell`` metres a grid cell."""

    seed: int
    size: tuple[int, int] = (4, 4)
    loops: int = 0
    cell: float = 2.0

    def __post_init__(self) -> None:
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, int)
            or not (0 <= self.seed <= MAX_SEED)
        ):
            raise ConfigError(
                f"maze seed={describe(self.seed)} is not allowed; use an integer 0..2**63-1"
            )
        rows, cols = self.size
        for name, v in (("rows", rows), ("cols", cols)):
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_CELLS:
                raise ConfigError(
                    f"maze size {rows}x{cols} is not allowed: {name}={describe(v)}; use "
                    f"1..{MAX_CELLS} maze cells a side (and at least 2 cells in all)"
                )
        if rows * cols < 2:
            raise ConfigError(f"maze size {rows}x{cols} is not allowed: it needs 2 cells or more")
        most = (rows - 1) * cols + rows * (cols - 1) - (rows * cols - 1)  # walls a tree leaves
        if (
            isinstance(self.loops, bool)
            or not isinstance(self.loops, int)
            or not (0 <= self.loops <= most)
        ):
            raise ConfigError(
                f"maze loops={describe(self.loops)} is not allowed; a {rows}x{cols} maze has "
                f"0..{most} walls to open"
            )
        if (
            isinstance(self.cell, bool)
            or not isinstance(self.cell, (int, float))
            or not (1.0 <= self.cell <= 5.0)
        ):
            raise ConfigError(
                f"maze cell={describe(self.cell)} is not allowed; use metres in [1, 5] (the "
                "robot is 0.4 m across and corridors are one cell wide)"
            )

    @property
    def text(self) -> str:
        """The spec's canonical string (every key, in order)."""
        return (
            f"{PREFIX}seed={self.seed},size={self.size[0]}x{self.size[1]},loops={self.loops},"
            f"cell={self.cell:g}"
        )


def is_spec(text: object) -> bool:
    return isinstance(text, str) and text.strip().startswith(PREFIX)


def parse_spec(text: str) -> MazeSpec:
    """``"random:seed=3,size=4x4,loops=0,cell=2"`` as a :class:`MazeSpec`; a bad key or value
    is one ConfigError naming it and what is allowed."""
    body = text.strip()[len(PREFIX) :]
    values: dict[str, Any] = {}
    for part in filter(None, (p.strip() for p in body.split(","))):
        key, eq, value = part.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or key not in _KEYS:
            raise ConfigError(
                f"maze {text.strip()!r}: {part!r} is not allowed; use key=value with keys "
                f"{', '.join(_KEYS)} (e.g. {PREFIX}seed=3,size=4x4,loops=0)"
            )
        if key in values:
            raise ConfigError(f"maze {text.strip()!r}: {key} is given twice; give it once")
        if key == "seed" and ".." in value:
            raise ConfigError(
                f"maze {text.strip()!r}: seed={value} is a family of mazes, not one; give one "
                "seed here, and a family as the env's layouts= (e.g. gym.make("
                "'soda_bench/MazeFamily-v0', layouts='random:seed=0..199,size=4x4'))"
            )
        try:
            if key == "size":
                m = re.fullmatch(r"(\d+)x(\d+)", value)
                if m is None:
                    raise ValueError
                values[key] = (int(m.group(1)), int(m.group(2)))
            elif key == "cell":
                values[key] = float(value)
                if not math.isfinite(values[key]):
                    raise ValueError
            else:
                values[key] = int(value)
        except ValueError:
            what = {"size": "ROWSxCOLS, e.g. 4x4", "cell": "a number of metres"}.get(
                key, "an integer"
            )
            raise ConfigError(
                f"maze {text.strip()!r}: {key}={value!r} is not allowed; use {what}"
            ) from None
    if "seed" not in values:
        raise ConfigError(f"maze {text.strip()!r} has no seed; give seed=N (e.g. {PREFIX}seed=3)")
    return MazeSpec(**values)


class _Stream:
    """SplitMix64 over a counter: draw n is a function of (seed, n) alone."""

    def __init__(self, seed: int) -> None:
        self.key, self.n = seed & _MASK, 0

    def below(self, k: int) -> int:
        self.n += 1
        z = (self.key + self.n * 0x9E3779B97F4A7C15) & _MASK
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
        z ^= z >> 31
        return (z >> 11) * k >> 53  # unbiased to 2^-53 for these small k


def _grid(spec: MazeSpec) -> list[str]:
    """The maze as grid rows: a depth-first spanning tree of the cells, then ``loops`` walls
    between neighbouring cells opened."""
    rows, cols = spec.size
    rng = _Stream(spec.seed)
    grid = [["#"] * (2 * cols - 1) for _ in range(2 * rows - 1)]
    seen = {(rng.below(rows), rng.below(cols))}
    stack = [next(iter(seen))]
    grid[2 * stack[0][0]][2 * stack[0][1]] = "."
    while stack:
        r, c = stack[-1]
        options = [
            (r + dr, c + dc)
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
            if 0 <= r + dr < rows and 0 <= c + dc < cols and (r + dr, c + dc) not in seen
        ]
        if not options:
            stack.pop()
            continue
        nr, nc = options[rng.below(len(options))]
        grid[r + nr][c + nc] = "."  # the wall between (grid coordinates: 2r + (nr - r))
        grid[2 * nr][2 * nc] = "."
        seen.add((nr, nc))
        stack.append((nr, nc))
    walls = [
        (r, c)
        for r in range(2 * rows - 1)
        for c in range(2 * cols - 1)
        if grid[r][c] == "#" and (r % 2) != (c % 2)  # between two cells
    ]
    for _ in range(spec.loops):
        r, c = walls.pop(rng.below(len(walls)))
        grid[r][c] = "."
    return ["".join(row) for row in grid]


@dataclass(frozen=True)
class MazeFamily:
    """Generated mazes of one kind and a range of seeds: ``"random:seed=0..199,size=4x4"``
    (``first..last``, both included), as a sequence of their spec strings."""

    first: int
    last: int
    base: MazeSpec  # the family's other keys (its seed is ``first``)

    @property
    def count(self) -> int:
        """How many mazes: up to 2**63, past what ``len()`` can return (sys.maxsize)."""
        return self.last - self.first + 1

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, i: int) -> str:
        if not 0 <= i < self.count:
            raise ConfigError(
                f"maze index {i} is not allowed; this family has mazes 0..{self.count - 1} "
                f"(seeds {self.first}..{self.last})"
            )
        return replace(self.base, seed=self.first + i).text

    def index_of(self, seed: int) -> int:
        """The index of the maze of ``seed`` (in the family), or a ConfigError."""
        if (
            isinstance(seed, bool)
            or not isinstance(seed, int)
            or not self.first <= seed <= self.last
        ):
            raise ConfigError(
                f"layout_seed={describe(seed)} is not allowed; this family has seeds "
                f"{self.first}..{self.last}"
            )
        return seed - self.first

    @property
    def text(self) -> str:
        return self.base.text.replace(f"seed={self.first},", f"seed={self.first}..{self.last},", 1)


def parse_family(text: str) -> MazeFamily:
    """``"random:seed=0..199,size=4x4,..."`` as a :class:`MazeFamily` (a single seed is a
    family of one)."""
    m = re.search(r"seed=(\d+)\.\.(\d+)", text)
    if m is None:
        spec = parse_spec(text)
        return MazeFamily(spec.seed, spec.seed, spec)
    first, last = int(m.group(1)), int(m.group(2))
    if last < first:
        raise ConfigError(
            f"maze family {text.strip()!r}: seed={first}..{last} is empty; use FIRST..LAST with "
            "FIRST <= LAST"
        )
    base = parse_spec(text.replace(m.group(0), f"seed={first}", 1))
    if last > MAX_SEED:
        raise ConfigError(f"maze family {text.strip()!r}: seed {last} is above 2**63-1")
    return MazeFamily(first, last, base)


def _bfs(
    free: set[tuple[int, int]], origin: tuple[int, int]
) -> dict[tuple[int, int], tuple[int, int] | None]:
    """Breadth-first parents from ``origin`` over 4-connected free cells, in a fixed order."""
    parent: dict[tuple[int, int], tuple[int, int] | None] = {origin: None}
    queue = deque([origin])
    while queue:
        r, c = queue.popleft()
        for nxt in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if nxt in free and nxt not in parent:
                parent[nxt] = (r, c)
                queue.append(nxt)
    return parent


def _farthest(parent: dict[tuple[int, int], tuple[int, int] | None]) -> tuple[int, int]:
    depth: dict[tuple[int, int], int] = {}
    for cell in parent:  # insertion order is BFS order: parents come first
        p = parent[cell]
        depth[cell] = 0 if p is None else depth[p] + 1
    best = max(depth.values())
    return min(c for c, d in depth.items() if d == best)  # ties: the first in scan order


@lru_cache(maxsize=256)
def generate(text: str, *, robot_radius: float = 0.2) -> Layout:
    """The layout of a maze spec string (validated as any layout)."""
    spec = parse_spec(text)
    grid = _grid(spec)
    n_rows = len(grid)
    free = {(r, c) for r, row in enumerate(grid) for c, ch in enumerate(row) if ch == "."}
    if len(free) < 2:
        raise ConfigError(f"maze {spec.text!r} has fewer than two free cells; use a larger size")
    first = min(free)
    a = _farthest(_bfs(free, first))
    parent = _bfs(free, a)
    b = _farthest(parent)
    path = [b]
    while parent[path[-1]] is not None:
        path.append(cast("tuple[int, int]", parent[path[-1]]))  # not None: the loop's test
    start, nxt = path[-1], path[-2]  # the path from a (the start) to b (the goal)

    def centre(rc: tuple[int, int]) -> tuple[float, float]:
        r, c = rc
        return (c + 0.5) * spec.cell, (n_rows - 1 - r + 0.5) * spec.cell

    (sx, sy), (tx, ty), (gx, gy) = centre(start), centre(nxt), centre(b)
    heading = math.degrees(math.atan2(ty - sy, tx - sx)) % 360
    name = f"random-s{spec.seed}-{spec.size[0]}x{spec.size[1]}-l{spec.loops}-c{spec.cell:g}"
    text_layout = "\n".join(
        [
            f"name: {name}",
            f"# generated: {spec.text}",
            f"cell_size: {spec.cell:g}",
            f"start: {sx:g} {sy:g} {heading:g}",
            f"goal: {gx:g} {gy:g}",
            f"goal_radius: {GOAL_RADIUS:g}",
            "grid:",
            *grid,
        ]
    )
    return parse_layout(text_layout, robot_radius=robot_radius, source=spec.text)


def describe_maze(layout: Layout) -> dict[str, Any]:
    """A layout's graph: free cells, dead ends (one free neighbour), junctions (three or
    more) and those on the shortest cell path from start to goal."""
    free = {rc for rc in layout.free_cells()}

    def degree(rc: tuple[int, int]) -> int:
        r, c = rc
        return sum(n in free for n in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)))

    s = layout.cell_of(*layout.start[:2])
    g = layout.cell_of(*layout.goal)
    parent = _bfs(free, s)
    path = [g]
    while parent.get(path[-1]) is not None:
        path.append(cast("tuple[int, int]", parent[path[-1]]))  # not None: the loop's test
    return {
        "free_cells": len(free),
        "dead_ends": sum(degree(rc) == 1 for rc in free),
        "junctions": sum(degree(rc) >= 3 for rc in free),
        "path_cells": len(path),
        "junctions_on_path": sum(degree(rc) >= 3 for rc in path[1:-1]),
    }


# The difficulty ladder: each rung a fixed list of generated mazes, the first four seeds (from
# 0 up) of its size whose route from start to goal passes its number of junctions (decision
# points: a T-maze has one). Fixed here, so that a rung means the same tasks everywhere;
# tests/test_mazes.py holds every entry to its rule.
class Rung(TypedDict):
    """A rung of the ladder: its mazes' size (rows x columns of cells), the junctions on each
    maze's route, and the generator seeds of its mazes."""

    size: str
    junctions: int
    seeds: tuple[int, ...]


LADDER: dict[str, Rung] = {
    "L1": {"size": "2x3", "junctions": 1, "seeds": (0, 1, 3, 4)},
    "L2": {"size": "3x4", "junctions": 2, "seeds": (3, 4, 5, 7)},
    "L3": {"size": "4x5", "junctions": 3, "seeds": (0, 8, 12, 18)},
    "L4": {"size": "5x6", "junctions": 4, "seeds": (3, 8, 12, 13)},
}


def ladder_layouts(rung: str) -> list[str]:
    """The maze specs of a rung of :data:`LADDER`."""
    if rung not in LADDER:
        raise ConfigError(f"unknown ladder rung {rung!r}; use one of {sorted(LADDER)}")
    r = LADDER[rung]
    return [f"{PREFIX}seed={s},size={r['size']}" for s in r["seeds"]]
