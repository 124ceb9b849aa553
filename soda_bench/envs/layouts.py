"""Mazes as data: a text grid of free and wall cells plus a start pose and a goal.

A layout file is a few ``key: value`` header lines followed by ``grid:`` and the rows::

    name: tmaze
    cell_size: 1.0          # metres per grid cell
    start: 1.0 5.0 0        # x y heading_degrees (optional if the grid has an 'S')
    goal: 5.0 0.5           # x y (optional if the grid has a 'G')
    goal_radius: 0.5
    grid:
    ..........
    ####..####

``.`` is free, ``#`` is wall, ``S`` and ``G`` are free cells that put the start (facing east)
or the goal at the cell's centre. The top row is the largest y; x grows to the right; the
grid's lower-left corner is the origin. Everything outside the grid is wall. A bare grid
without header lines is accepted too. Lines starting with ``#`` before the grid, and text
after `` #`` in a header value, are comments; grid rows take no comments. Each header key is
given at most once; headings are taken modulo 360 degrees.

Every malformed layout is refused with a :class:`~soda_bench.errors.ConfigError` that names
the source (file, ``<string>``), the line and what is allowed.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError

FREE = "."
WALL = "#"
START = "S"
GOAL = "G"
ALLOWED = (FREE, WALL, START, GOAL)
_HEADER_KEYS = ("name", "cell_size", "start", "goal", "goal_radius")
# The largest maze side (m): MuJoCo resets a simulation whose positions exceed mjMAXVAL
# (1e10), so a maze wider or taller than that cannot be simulated.
MAX_EXTENT = 1e10
# The success tolerance (m) of soda_bench.envs.config.SUCCESS_TOL, which imports this module
# (a test keeps the two equal): a start this close to the goal region is inside it.
_SUCCESS_TOL = 1e-9

# Where `assets/` lives: inside the package in a wheel, beside it in a source checkout.
_PKG_DIR = Path(__file__).resolve().parent.parent
ASSETS_DIR = next(
    (p for p in (_PKG_DIR / "assets", _PKG_DIR.parent / "assets") if (p / "layouts").is_dir()),
    _PKG_DIR.parent / "assets",
)
LAYOUTS_DIR = ASSETS_DIR / "layouts"


def describe(value: Any, *, limit: int = 60) -> str:
    """``repr(value)`` for a one-line message: whitespace runs (an array's line breaks)
    collapsed, cut to about ``limit`` characters."""
    try:
        text = " ".join(repr(value).split())
    except Exception:  # a repr that raises must not hide the error being reported
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle in metres: [x0, x1] x [y0, y1]."""

    x0: float
    y0: float
    x1: float
    y1: float


@dataclass(frozen=True)
class Layout:
    """A validated maze: grid rows of '.' and '#' (top row first), metres and radians."""

    name: str
    grid: tuple[str, ...]
    cell_size: float
    start: tuple[float, float, float]  # x, y, heading (rad)
    goal: tuple[float, float]
    goal_radius: float

    @property
    def n_rows(self) -> int:
        return len(self.grid)

    @property
    def n_cols(self) -> int:
        return len(self.grid[0])

    @property
    def width(self) -> float:
        return self.n_cols * self.cell_size

    @property
    def height(self) -> float:
        return self.n_rows * self.cell_size

    def is_free_cell(self, row: int, col: int) -> bool:
        return 0 <= row < self.n_rows and 0 <= col < self.n_cols and self.grid[row][col] != WALL

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The (row, col) holding point (x, y); may lie outside the grid."""
        return self.n_rows - 1 - math.floor(y / self.cell_size), math.floor(x / self.cell_size)

    def free_cells(self) -> list[tuple[int, int]]:
        return [
            (r, c)
            for r in range(self.n_rows)
            for c in range(self.n_cols)
            if self.is_free_cell(r, c)
        ]

    def cell_rect(self, row: int, col: int) -> Rect:
        s = self.cell_size
        y0 = (self.n_rows - 1 - row) * s
        return Rect(col * s, y0, (col + 1) * s, y0 + s)

    def free_area(self) -> float:
        return len(self.free_cells()) * self.cell_size**2

    @cached_property
    def start_region(self) -> frozenset[tuple[int, int]]:
        """The free cells (row, col) connected to the start's cell: where the robot can go.

        The robot fits through any one-cell corridor (the cell size exceeds its diameter), so
        a collision-free pose in one of these cells is reachable from the start and no other
        collision-free pose is.
        """
        return frozenset(_reachable(self, self.cell_of(*self.start[:2])))

    @cached_property
    def start_region_bounds(self) -> tuple[float, float, float, float]:
        """The bounding box (x0, y0, x1, y1) in metres of :attr:`start_region`."""
        rows = [r for r, _ in self.start_region]
        cols = [c for _, c in self.start_region]
        low = self.cell_rect(max(rows), min(cols))  # the lowest row, leftmost column
        high = self.cell_rect(min(rows), max(cols))
        return low.x0, low.y0, high.x1, high.y1

    def wall_rects(self, border: float) -> list[Rect]:
        """Boxes covering every wall cell plus a ``border``-thick frame around the grid.

        Wall cells are merged row by row into runs, and runs of equal span in consecutive rows
        into one box, so that the free space is exactly the union of the free cells (no box
        pokes into a corridor at a junction) with few geoms.
        """
        s = self.cell_size
        runs: dict[tuple[int, int], int] = {}  # (c0, c1) -> first row of an open box
        rects: list[Rect] = []

        def close(span: tuple[int, int], first: int, last: int) -> None:
            y0 = (self.n_rows - 1 - last) * s
            y1 = (self.n_rows - first) * s
            rects.append(Rect(span[0] * s, y0, span[1] * s, y1))

        for r in range(self.n_rows + 1):
            spans = set(self._wall_runs(r)) if r < self.n_rows else set()
            for span in [sp for sp in runs if sp not in spans]:
                close(span, runs.pop(span), r - 1)
            for span in spans:
                runs.setdefault(span, r)
        w, h = self.width, self.height
        rects += [
            Rect(-border, -border, w + border, 0.0),
            Rect(-border, h, w + border, h + border),
            Rect(-border, 0.0, 0.0, h),
            Rect(w, 0.0, w + border, h),
        ]
        return sorted(rects, key=lambda q: (q.y0, q.x0))

    def _wall_runs(self, row: int) -> list[tuple[int, int]]:
        runs, c = [], 0
        line = self.grid[row]
        while c < self.n_cols:
            if line[c] == WALL:
                c0 = c
                while c < self.n_cols and line[c] == WALL:
                    c += 1
                runs.append((c0, c))
            else:
                c += 1
        return runs

    def clearance(self, x: float, y: float, limit: float = 3.0) -> float:
        """Distance from (x, y) to the nearest wall, capped at ``limit`` (-1 inside a wall)."""
        r, c = self.cell_of(x, y)
        if not self.is_free_cell(r, c):
            return -1.0
        best = limit
        reach = math.ceil(limit / self.cell_size)  # walls further away cannot be nearer
        for rr in range(r - reach, r + reach + 1):
            for cc in range(c - reach, c + reach + 1):
                if self.is_free_cell(rr, cc):
                    continue
                q = self.cell_rect(rr, cc)  # cells outside the grid are walls too
                dx = max(q.x0 - x, 0.0, x - q.x1)
                dy = max(q.y0 - y, 0.0, y - q.y1)
                best = min(best, math.hypot(dx, dy))
        return best

    def sample_free_pose(
        self, rng: np.random.Generator, *, robot_radius: float, tries: int = 10_000
    ) -> tuple[float, float, float]:
        """A uniformly random pose whose disk clears every wall."""
        for _ in range(tries):
            x, y = rng.uniform(0.0, self.width), rng.uniform(0.0, self.height)
            if self.clearance(x, y, limit=2 * robot_radius) > robot_radius:
                th = rng.uniform(-math.pi, math.pi)
                return float(x), float(y), float(th)
        raise ConfigError(
            f"layout {self.name!r}: no collision-free pose found in {tries} random draws; the "
            "free cells are too few or too narrow for the robot"
        )

    def reachable_bins(self, *, robot_radius: float, bin_size: float) -> set[tuple[int, int]]:
        """Square bins (ix, iy) of side ``bin_size`` whose centre the robot's centre can
        occupy in the start's connected free region: the denominator of a walk's coverage."""
        connected = self.start_region
        nx, ny = math.ceil(self.width / bin_size), math.ceil(self.height / bin_size)
        out = set()
        for i in range(nx):
            for j in range(ny):
                x, y = (i + 0.5) * bin_size, (j + 0.5) * bin_size
                if (
                    self.cell_of(x, y) in connected
                    and self.clearance(x, y, limit=2 * robot_radius) > robot_radius
                ):
                    out.add((i, j))
        return out

    def to_text(self) -> str:
        x, y, th = (float(v) for v in self.start)  # numpy scalars' repr is not a number
        gx, gy = (float(v) for v in self.goal)
        lines = [
            f"name: {self.name}",
            f"cell_size: {float(self.cell_size)!r}",
            f"start: {x!r} {y!r} {math.degrees(th)!r}",
            f"goal: {gx!r} {gy!r}",
            f"goal_radius: {float(self.goal_radius)!r}",
            "grid:",
            *self.grid,
        ]
        return "\n".join(lines) + "\n"


def builtin_layouts() -> list[str]:
    """Names of the layouts shipped under ``assets/layouts``."""
    return sorted(p.stem for p in LAYOUTS_DIR.glob("*.txt"))


def check_layout(layout: Layout, *, robot_radius: float) -> None:
    """A Layout built directly (not parsed) gets the parser's checks, through its text."""

    def number(v: Any) -> bool:
        return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)

    ok = (
        isinstance(layout.name, str)
        and len(layout.name.splitlines()) <= 1
        and isinstance(layout.grid, tuple)
        and len(layout.grid) > 0
        and all(isinstance(row, str) and row and set(row) <= {FREE, WALL} for row in layout.grid)
        and number(layout.cell_size)
        and isinstance(layout.start, tuple)
        and len(layout.start) == 3
        and all(number(v) for v in layout.start)
        and isinstance(layout.goal, tuple)
        and len(layout.goal) == 2
        and all(number(v) for v in layout.goal)
        and number(layout.goal_radius)
    )
    if not ok:
        raise ConfigError(
            f"Layout {describe(layout.name)} is malformed: a Layout holds a name, grid rows of "
            "'.' and '#' (a tuple of equal-length strings), a cell_size, start (x, y, heading), "
            "goal (x, y) and goal_radius, all numbers; or pass layout text to load_layout"
        )
    parse_layout(layout.to_text(), robot_radius=robot_radius, source=f"Layout {layout.name!r}")


def parse_layout(text: str, *, robot_radius: float = 0.2, source: str = "<string>") -> Layout:
    """Parse and validate layout text; see the module docstring for the format."""
    header: dict[str, tuple[int, str]] = {}
    rows: list[tuple[int, str]] = []
    in_grid = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not in_grid:
            if not line or (line.startswith("#") and not looks_like_row(line)):
                continue
            if line == "grid:":
                in_grid = True
                continue
            if ":" in line:
                key, _, value = line.partition(":")
                key = key.strip()
                if key not in _HEADER_KEYS:
                    raise ConfigError(
                        f"{source} line {lineno}: unknown header key {describe(key)}; "
                        f"allowed: {', '.join(_HEADER_KEYS)} and 'grid:'"
                    )
                if key in header:  # silently keeping the last one would hide a typo
                    raise ConfigError(
                        f"{source} line {lineno}: duplicate header key {key!r} (first on line "
                        f"{header[key][0]}); give each key once"
                    )
                header[key] = (lineno, value.split(" #")[0].strip())
                continue
            in_grid = True  # a bare grid without header
        if not line:
            continue
        rows.append((lineno, line))

    def where(key: str) -> str:
        return f"{source} line {header[key][0]}"

    def numbers(key: str, count: tuple[int, ...]) -> list[float] | None:
        if key not in header:
            return None
        parts = header[key][1].split()
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ConfigError(
                f"{where(key)}: {key} must be numbers, got {describe(header[key][1])}"
            ) from None
        if len(values) not in count or not all(math.isfinite(v) for v in values):
            want = " or ".join(str(n) for n in count)
            raise ConfigError(
                f"{where(key)}: {key} takes {want} finite numbers, got {describe(header[key][1])}"
            )
        return values

    if not rows:
        raise ConfigError(f"{source}: the layout has no grid rows")
    width: float = len(rows[0][1])  # an int here; the maze's width in metres below
    for lineno, line in rows:
        if len(line) != width:
            raise ConfigError(
                f"{source} line {lineno}: ragged row {describe(line)} has {len(line)} cells, "
                f"expected {width} like the first row (all rows must have the same length)"
            )
        for col, ch in enumerate(line):
            if ch not in ALLOWED:
                raise ConfigError(
                    f"{source} line {lineno} column {col + 1}: unknown character {ch!r}; "
                    f"allowed: '.' free, '#' wall, 'S' start, 'G' goal"
                )
    grid = [line for _, line in rows]
    if not any(ch != WALL for line in grid for ch in line):
        raise ConfigError(f"{source}: the grid has no free cell ('.', 'S' or 'G')")

    cell = numbers("cell_size", (1,))
    cell_size = cell[0] if cell else 1.0
    if cell_size <= 2 * robot_radius:
        raise ConfigError(
            f"{source}: cell_size {cell_size} must exceed the robot's diameter {2 * robot_radius} "
            "so that the robot fits through a one-cell corridor"
        )
    width, height = len(grid[0]) * cell_size, len(grid) * cell_size
    if max(width, height) > MAX_EXTENT:
        raise ConfigError(
            f"{source}: the maze would be {width:g} m x {height:g} m ({len(grid[0])} x "
            f"{len(grid)} cells of cell_size {cell_size:g}); each side may be at most "
            f"{MAX_EXTENT:g} m (MuJoCo's largest position, mjMAXVAL)"
        )

    def marker(ch: str) -> list[tuple[int, int]]:
        return [(r, c) for r, line in enumerate(grid) for c, x in enumerate(line) if x == ch]

    def centre(rc: tuple[int, int]) -> tuple[float, float]:
        return (rc[1] + 0.5) * cell_size, (len(grid) - rc[0] - 0.5) * cell_size

    for ch, key in ((START, "start"), (GOAL, "goal")):
        if len(marker(ch)) > 1:
            raise ConfigError(f"{source}: the grid has {len(marker(ch))} '{ch}' cells; at most one")
        if marker(ch) and key in header:
            raise ConfigError(
                f"{where(key)}: give the {key} either as '{ch}' in the grid or as "
                f"'{key}:', not both"
            )

    start_v = numbers("start", (2, 3))
    if start_v is None:
        if not marker(START):
            raise ConfigError(f"{source}: no start: add 'start: x y [heading_deg]' or an 'S' cell")
        start_v = [*centre(marker(START)[0]), 0.0]
    # fmod is exact and keeps every heading in (-360, 360): a huge one would lose the 9 deg
    # turns to rounding.
    heading = math.fmod(start_v[2], 360.0) if len(start_v) == 3 else 0.0
    start = (start_v[0], start_v[1], math.radians(heading))
    goal_v = numbers("goal", (2,))
    if goal_v is None:
        if not marker(GOAL):
            raise ConfigError(f"{source}: no goal: add 'goal: x y' or a 'G' cell")
        goal_v = list(centre(marker(GOAL)[0]))
    radius_v = numbers("goal_radius", (1,))
    goal_radius = radius_v[0] if radius_v else 0.5
    if goal_radius <= 0:
        raise ConfigError(f"{source}: goal_radius must be > 0, got {goal_radius}")
    name = header["name"][1] if "name" in header else "custom"

    layout = Layout(
        name=name,
        grid=tuple(line.replace(START, FREE).replace(GOAL, FREE) for line in grid),
        cell_size=cell_size,
        start=start,
        goal=(goal_v[0], goal_v[1]),
        goal_radius=goal_radius,
    )
    sx, sy, _ = start
    gap = layout.clearance(sx, sy, limit=2 * robot_radius)
    if gap <= robot_radius:  # touching a wall is a contact, so the start must clear it
        r, c = layout.cell_of(sx, sy)
        raise ConfigError(
            f"{source}: start ({sx}, {sy}) is inside a wall or closer than the robot radius "
            f"{robot_radius} m to one (clearance {max(gap, 0.0):.3f} m, "
            f"cell row {r + 1} col {c + 1})"
        )
    gx, gy = layout.goal
    g_cell = layout.cell_of(gx, gy)
    if not layout.is_free_cell(*g_cell):
        raise ConfigError(
            f"{source}: goal ({gx}, {gy}) is inside a wall or outside the grid "
            f"(cell row {g_cell[0] + 1} col {g_cell[1] + 1})"
        )
    if g_cell not in layout.start_region:
        raise ConfigError(
            f"{source}: goal ({gx}, {gy}) is unreachable: its cell (row {g_cell[0] + 1}, "
            f"col {g_cell[1] + 1}) is not connected to the start's cell through free cells"
        )
    to_goal = math.hypot(sx - gx, sy - gy)
    if to_goal <= goal_radius + _SUCCESS_TOL:  # every episode would succeed before its first step
        raise ConfigError(
            f"{source}: goal_radius {goal_radius:g} puts the start ({sx}, {sy}) inside the goal "
            f"region around ({gx}, {gy}); use a goal_radius < {to_goal:g} m (the start's "
            "distance to the goal)"
        )
    return layout


def looks_like_row(line: str) -> bool:
    return bool(line) and all(ch in ALLOWED for ch in line)


def _reachable(layout: Layout, origin: tuple[int, int]) -> set[tuple[int, int]]:
    seen = {origin}
    todo = deque([origin])
    while todo:
        r, c = todo.popleft()
        for nb in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if nb not in seen and layout.is_free_cell(*nb):
                seen.add(nb)
                todo.append(nb)
    return seen
