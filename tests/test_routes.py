"""The shortest A0 route: replayed in the env, held against brute force, and what is proven."""

import numpy as np
import pytest

from soda_bench import world as kw
from soda_bench.a0_optimum import (
    _gauge,
    _gauge_to_disc,
    _geodesic,
    _geodesic_moves,
    _lattice_search,
    _may_see_disc,
    _move_code,
    _turn_moves,
    _visible,
    _window_moves,
    _windows,
    a0_route,
)
from soda_bench.envs.config import FORWARD, LEFT, RIGHT, MazeConfig
from soda_bench.envs.core import MazeSim, make_world
from soda_bench.envs.layouts import builtin_layouts, parse_layout
from soda_bench.envs.loading import load_layout
from soda_bench.errors import ConfigError
from soda_bench.policies import make_policy

# An open 1 m x 1 m room whose goal is off the start's line: the shortest route must turn.
ROOM = parse_layout(
    "name: room\ncell_size: 0.5\nstart: 0.5 0.5 0\ngoal: 0.7 0.62\ngoal_radius: 0.1\n"
    "grid:\n..\n..\n"
)
# The route the review found by hand on the T-maze (282 steps): an upper bound to beat.
REVIEW_ROUTE = [RIGHT] + [FORWARD] * 124 + [RIGHT] * 7 + [FORWARD] * 150


def replay(layout, actions):
    sim = MazeSim(MazeConfig(layout=layout))
    return sim, [sim.step(a) for a in actions]


def assert_succeeds_exactly_at_the_last_step(layout, actions):
    sim, results = replay(layout, actions)
    assert not any(r.collided for r in results)
    assert [r.success for r in results] == [False] * (len(actions) - 1) + [True]
    return sim


def brute_force_steps(layout, limit):
    """Breadth-first search over every lattice pose MazeSim reaches (heading count and move
    counts), independent of the module's search: the fewest steps to the goal."""
    sim = MazeSim(MazeConfig(layout=layout))

    def key(state):
        w = state["world"]
        return w[kw.K : kw.K + 1].tobytes() + w[kw.COUNTS : kw.COUNTS + 20].tobytes()

    frontier = [sim.state()]
    seen = {key(frontier[0])}
    for depth in range(1, limit + 1):
        nxt = []
        for state in frontier:
            for a in range(4):
                sim.restore_state(state)
                result = sim.step(a)
                if result.success:
                    return depth
                after = sim.state()
                if not result.collided and key(after) not in seen:
                    seen.add(key(after))
                    nxt.append(after)
        frontier = nxt
    return None


def test_the_t_maze_route_takes_271_steps_and_succeeds_exactly_at_its_last_step():
    route = a0_route("tmaze")
    assert route.steps == 271 < len(REVIEW_ROUTE) == 282
    sim = assert_succeeds_exactly_at_the_last_step("tmaze", route.actions)
    assert sim.distance_to_goal <= 0.5 + 1e-9
    # The review's route is a valid route too: the bound the search had to beat is real.
    sim = assert_succeeds_exactly_at_the_last_step("tmaze", REVIEW_ROUTE)
    assert sim.distance_to_goal == pytest.approx(0.49992, abs=1e-5)


def test_the_t_maze_route_is_proven_optimal_by_the_bound_at_the_start():
    route = a0_route("tmaze")
    assert route.lower_bound == route.steps == 271 and route.proven
    layout = load_layout("tmaze")
    geo = _geodesic(layout)
    goal = np.array([*layout.goal, 0.5 + 1e-9])
    # The geodesic around the junction corner is 6.508 m, 260.3 moves: every route takes at
    # least 261 steps. Counting turns, the least over turn budgets is 270.07 steps (at 9
    # turns), so 271 in whole steps: the route found.
    assert _geodesic_moves(*layout.start[:2], *geo[:6], goal, 40.0) == 261
    assert (
        _turn_moves(*layout.start[:2], 0, 0.0, geo.nodes, geo.tables, *geo[2:6], goal, 40.0) == 271
    )
    flat = kw.pack_world(make_world(MazeConfig(layout=layout)))
    found, level, states, _ = _lattice_search(flat, *layout.start, 270, 1000, *geo)
    assert (found, level, states) == (-1, 271, 0)  # the start's own bound excludes 270


def test_the_plus_route_is_proven_optimal():
    route = a0_route("plus")
    assert route.lower_bound == route.steps == 231 and route.proven
    assert_succeeds_exactly_at_the_last_step("plus", route.actions)


def random_window(rng):
    """A heading window lo <= 0 <= hi of 1 to 19 turns, symmetric or not."""
    lo = -int(rng.integers(0, 12))
    return lo, int(rng.integers(1 if lo == 0 else 0, 20 + lo))


def disc_lp(v, r, base, lo, hi, *, circumscribed):
    """The fewest moves along the headings base + lo .. hi (forward or backward) from the
    origin into a 720-gon around v: inscribed in the disc of radius r (an upper bound on the
    exact value) or circumscribed about it (a lower bound)."""
    from scipy.optimize import linprog

    k = 720
    rad = r / np.cos(np.pi / k) if circumscribed else r
    angles = base + np.radians(9.0) * np.arange(lo, hi + 1)
    dirs = np.stack([np.cos(angles), np.sin(angles)])
    phi = 2 * np.pi * np.arange(k) / k
    ring = rad * np.stack([np.cos(phi), np.sin(phi)])
    # moves t+ - t- end at v + ring @ mu, mu a convex combination
    nd = dirs.shape[1]
    a_eq = np.vstack([np.hstack([dirs, -dirs, -ring]), np.r_[np.zeros(2 * nd), np.ones(k)]])
    cost = np.r_[np.ones(2 * nd), np.zeros(k)]
    lp = linprog(cost, A_eq=a_eq, b_eq=np.r_[v, 1.0])
    assert lp.status == 0
    return lp.fun


def test_the_moves_into_the_goal_disc_are_exact():
    rng = np.random.default_rng(1)
    for _ in range(60):
        v = rng.normal(size=2) * rng.choice([0.3, 1.0, 5.0])
        r = rng.uniform(0.05, 1.0)
        base, window = rng.uniform(-np.pi, np.pi), random_window(rng)
        got = _gauge_to_disc(v[0], v[1], r, base, *window)
        below = disc_lp(v, r, base, *window, circumscribed=True)
        above = disc_lp(v, r, base, *window, circumscribed=False)
        assert below - 1e-9 <= got <= above + 1e-9
        assert above - below < 1e-4  # the two LPs pin the exact value: the bound is no looser
    assert _gauge_to_disc(0.1, 0.0, 0.5, 0.0, -3, 3) == 0.0  # inside the disc already


@pytest.mark.parametrize("name", ["tmaze", "plus"])
def test_a_point_that_sees_any_of_the_goal_disc_may_see_it(name):
    layout = load_layout(name)
    geo = _geodesic(layout)
    goal = np.array([*layout.goal, layout.goal_radius + 1e-9])
    rng = np.random.default_rng(2)
    # the disc's boundary and interior, densely
    rr = np.sqrt(np.linspace(0, 1, 12))[:, None] * goal[2]
    phi = np.linspace(0, 2 * np.pi, 360, endpoint=False)[None, :]
    disc = np.stack([goal[0] + rr * np.cos(phi), goal[1] + rr * np.sin(phi)], -1).reshape(-1, 2)
    counts = {"hidden": 0, "part, not the centre": 0}
    # random free points, and the nodes the tables start from (polygon vertices)
    points = [layout.sample_free_pose(rng, robot_radius=0.2)[:2] for _ in range(400)]
    for x, y in [*points, *map(tuple, geo.nodes)]:
        sees = [_visible(x, y, qx, qy, *geo[2:6]) for qx, qy in disc]
        may = _may_see_disc(x, y, goal, *geo[2:6])
        if any(sees):
            assert may, (x, y)
            counts["part, not the centre"] += not _visible(x, y, *goal[:2], *geo[2:6])
        counts["hidden"] += not may
    # both cases the bound depends on occur: hidden points, and points that see only part
    assert counts["hidden"] > 50 and counts["part, not the centre"] > 0, counts


def remaining_steps_and_bounds(name):
    """Along the layout's route: the steps left and the turn-aware bound at each pose."""
    layout = load_layout(name)
    geo = _geodesic(layout)
    goal = np.array([*layout.goal, layout.goal_radius + 1e-9])
    flat = kw.pack_world(make_world(MazeConfig(layout=layout)))
    state = kw.new_state()
    kw.set_origin(state, *layout.start)
    actions = a0_route(name).actions
    out = []
    for t, a in enumerate(actions):
        k = int(state[kw.K])
        x, y = state[kw.X], state[kw.Y]
        out.append(
            (
                len(actions) - t,
                _turn_moves(x, y, k, layout.start[2], geo.nodes, geo.tables, *geo[2:6], goal, 40.0),
            )
        )
        assert _move_code(flat, state, a) & 1 == 0
    return out


@pytest.mark.parametrize("name", ["tmaze", "plus", "l"])
def test_the_turn_aware_bound_never_exceeds_the_steps_left_on_a_route(name):
    pairs = remaining_steps_and_bounds(name)
    assert all(bound <= left for left, bound in pairs)
    assert pairs[0][1] >= pairs[0][0] - 1  # and it is close: within a step at the start


def test_the_gauge_is_the_fewest_moves_along_the_allowed_headings():
    from scipy.optimize import linprog

    rng = np.random.default_rng(0)
    for _ in range(60):
        v = rng.normal(size=2)
        base, (lo, hi) = rng.uniform(-np.pi, np.pi), random_window(rng)
        angles = base + np.radians(9.0) * np.arange(lo, hi + 1)
        dirs = np.stack([np.cos(angles), np.sin(angles)])
        # t = t+ - t- along each heading (a backward move is a negative forward one)
        lp = linprog(np.ones(2 * dirs.shape[1]), A_eq=np.hstack([dirs, -dirs]), b_eq=v)
        assert _gauge(v[0], v[1], base, lo, hi) == pytest.approx(lp.fun, rel=1e-9)


def test_a_heading_walk_turns_at_least_its_windows_price():
    windows = {(lo, hi): turns for lo, hi, turns in _windows()}
    assert len(windows) == 209 and max(hi - lo for lo, hi in windows) == 19
    rng = np.random.default_rng(3)
    for _ in range(2000):
        walk = np.cumsum(np.r_[0, rng.choice([-1, 1], size=int(rng.integers(1, 30)))])
        lo, hi = int(walk.min()), int(walk.max())
        if hi - lo <= 19:
            assert len(walk) - 1 >= windows[lo, hi]
    # and the price is met: out to one end, then across to the other
    assert windows[-3, 5] == 3 + 8


# the routes' steps: the loop's (about 25 s to find) is checked by the slow test of every layout
@pytest.mark.parametrize(
    ("name", "bound", "steps"), [("tmaze", 271, 271), ("plus", 231, 231), ("loop", 354, 362)]
)
def test_the_start_bound_over_heading_windows(name, bound, steps):
    layout = load_layout(name)
    geo = _geodesic(layout)
    goal = np.array([*layout.goal, layout.goal_radius + 1e-9])
    x, y, th0 = layout.start
    windowed = _window_moves(
        x, y, th0, geo.nodes, geo.window_tables, geo.windows, *geo[2:6], goal, 40.0
    )
    turn = _turn_moves(x, y, 0, th0, geo.nodes, geo.tables, *geo[2:6], goal, 40.0)
    assert turn <= windowed == bound <= steps


def test_the_geodesic_bound_is_the_hand_computed_one():
    # From (1, 5) around the corner (4, 4) grown by sqrt(0.2^2 - 0.0125^2) to the goal disc:
    # tangent 3.1560 m + arc 0.2173 m + tangent 3.6346 m - radius 0.5 m = 6.5079 m.
    layout = load_layout("tmaze")
    geo = _geodesic(layout)
    goal = np.array([*layout.goal, 0.5])
    assert _geodesic_moves(1.0, 5.0, *geo[:6], goal, 1.0) == 7  # metres, rounded up
    assert _geodesic_moves(1.0, 5.0, *geo[:6], goal, 1.0 / 0.025) == 261
    assert _geodesic_moves(5.0, 3.0, *geo[:6], goal, 1.0 / 0.025) == 80  # straight down the stem


@pytest.mark.parametrize(
    ("layout", "steps"), [(ROOM, 8), ("short", 10), ("corridor", 120)], ids=["room", "short", "c"]
)
def test_the_search_is_exhaustive_where_the_route_is_short(layout, steps):
    route = a0_route(layout)
    # proven: the exhaustive search, bounded at steps - 1, found nothing
    assert route.steps == steps and route.proven and route.lower_bound == steps
    assert_succeeds_exactly_at_the_last_step(layout, route.actions)


def test_the_l_maze_route_is_proven_optimal_and_replays():
    # 9 left turns and 418 moves; the turn-aware bound at the start is 427 already.
    route = a0_route("l")
    assert route.steps == route.lower_bound == 427 and route.proven
    assert route.actions.count(LEFT) == 9 and RIGHT not in route.actions
    sim = assert_succeeds_exactly_at_the_last_step("l", route.actions)
    assert sim.distance_to_goal <= 0.5 + 1e-9


def test_brute_force_agrees_on_a_route_that_must_turn():
    route = a0_route(ROOM)
    assert route.actions[0] in (LEFT, RIGHT)  # the goal is off the start's line
    assert brute_force_steps(ROOM, route.steps) == route.steps
    assert brute_force_steps(ROOM, route.steps - 1) is None


def scripted_steps(name):
    sim = MazeSim(MazeConfig(layout=name))
    policy = make_policy("scripted", load_layout(name))
    steps = 0
    while not sim.step(policy(sim.ranges, sim.info())).success:
        steps += 1
    return steps + 1


def test_the_scripted_policy_still_takes_the_axis_aligned_330_steps():
    assert scripted_steps("tmaze") == 330 > a0_route("tmaze").steps


def test_bad_arguments_are_refused():
    with pytest.raises(ConfigError, match="max_states=0 is not allowed"):
        a0_route("tmaze", max_states=0)
    with pytest.raises(ConfigError, match="unknown layout 'nowhere'"):
        a0_route("nowhere")


@pytest.mark.slow
@pytest.mark.parametrize("name", builtin_layouts())
def test_every_shipped_layout_has_a_route_no_longer_than_the_scripted_one(name):
    route = a0_route(name)
    assert_succeeds_exactly_at_the_last_step(name, route.actions)
    assert route.lower_bound <= route.steps
    assert route.steps <= scripted_steps(name)
    if name == "loop":  # what test_the_start_bound_over_heading_windows takes as known
        assert (route.steps, route.lower_bound) == (362, 354)


def test_the_report_calls_a_route_the_optimum_only_where_it_is_proven():
    from soda_bench.experiments.analysis.report import _a0_route_text

    proven = {"steps": 271, "lower_bound": 271, "proven": True, "scripted_steps": 330}
    assert _a0_route_text(proven) == (
        "The A0 optimum is **271 primitive steps** (exact lattice search); the scripted "
        "route takes 330"
    )
    open_gap = {"steps": 362, "lower_bound": 354, "proven": False, "scripted_steps": None}
    assert _a0_route_text(open_gap) == (
        "The shortest A0 route found is **362 primitive steps** (no route takes fewer than "
        "354: exact lattice search)"
    )
    assert _a0_route_text(None) == "No A0 route to the goal was found"
    # Under MuJoCo's dynamics or the challenge the lattice's optimum is a reference, not
    # this robot's optimum.
    physics = {**proven, "other_world": "MuJoCo's dynamics"}
    assert _a0_route_text(physics) == (
        "The exact lattice's A0 optimum is 271 primitive steps, a reference only: under "
        "MuJoCo's dynamics an A0 step is not the lattice's 25 mm or 9°; the scripted route "
        "takes 330"
    )


def test_the_exact_world_is_the_only_one_whose_a0_optimum_is_its_robots():
    import dataclasses

    from soda_bench.envs.challenge import challenge_spec
    from soda_bench.experiments.analysis.compare import _optimum
    from soda_bench.experiments.design.config import preset

    quick = preset("quick")
    assert quick.other_world() is None
    assert preset("physics").other_world() == "MuJoCo's dynamics"
    noisy = dataclasses.replace(quick, challenge=challenge_spec("medium"))
    assert noisy.other_world() == "the challenge medium"
    # compare draws no optimum line for runs of another world
    assert _optimum([{"layout": "tmaze", "other_world": "MuJoCo's dynamics"}]) is None


def test_a_proven_route_is_kept_on_disk_per_layout_and_code_version(tmp_path, monkeypatch):
    from soda_bench import a0_optimum

    monkeypatch.setenv("SODA_BENCH_CACHE", str(tmp_path))
    first = a0_route("short")
    (file,) = (tmp_path / "routes").glob("*.json")
    a0_optimum._a0_route.cache_clear()

    def no_search(*a, **k):
        raise AssertionError("searched again")

    monkeypatch.setattr(a0_optimum, "_a0_route", no_search)
    assert a0_route("short") == first  # read from the file
    file.write_text("{damaged")
    monkeypatch.undo()
    monkeypatch.setenv("SODA_BENCH_CACHE", str(tmp_path))
    assert a0_route("short") == first  # searched again, and the file rewritten
    monkeypatch.setattr(a0_optimum, "_sources_digest", lambda: "another version")
    calls = []
    real = a0_optimum._a0_route
    monkeypatch.setattr(a0_optimum, "_a0_route", lambda *a: calls.append(a) or real(*a))
    assert a0_route("short") == first and len(calls) == 1  # other code: not the old file
    assert a0_route("short", cache=False) == first and len(calls) == 2


def test_the_route_cache_is_keyed_by_every_source_a_route_depends_on():
    import ast
    from pathlib import Path

    from soda_bench import a0_optimum

    tree = ast.parse(Path(a0_optimum.__file__).read_text())
    imported = {
        f"{node.module.replace('.', '/')}.py"
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module
    }
    imported |= {
        f"{alias.name}.py"
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and node.level == 1 and not node.module
        for alias in node.names
    }
    # File writing, error classes and the compile flags (how, not what, the code computes).
    harmless = {"atomic.py", "errors.py", "jit.py"}
    assert imported - harmless <= set(a0_optimum.ROUTE_SOURCES)
    assert "a0_optimum.py" in a0_optimum.ROUTE_SOURCES
