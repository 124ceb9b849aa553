"""The analytic caster and collision test held beam for beam against MuJoCo's (spec §2).

The kinematic mode scans with a compiled 2-D ray cast and tests collisions with a disk-box test
instead of MuJoCo's rangefinders and contacts, which stay the reference. These tests compare the
two on random poses with continuous headings
(:func:`soda_bench.measure.verify.compare_casters`), on the lattice poses of A0 walks stepped
by two sims side by side (:func:`~soda_bench.measure.verify.compare_walks`), at poses a hair
from touching a wall, and through both environment APIs.

One kind of difference is allowed, because it cannot be avoided, and it is counted: a rounded
10 mm reading may differ on a beam whose unrounded range lies within ``TOL`` of a rounding
boundary ((k + 0.5) * 10 mm), where ranges that agree to ``TOL`` may round apart. Collision
verdicts must agree everywhere: the analytic test does MuJoCo's sphere-box arithmetic (the
distance taken from the box's centre, ``mjraw_SphereBox``), which decides the poses that touch a
wall to the last bit as MuJoCo does. An exact test from the box edges would not: 32 steps of
25 mm from the start of ``l`` or ``loop`` end 5.6e-17 m inside a wall face in exact arithmetic,
and MuJoCo, rounding ``x - cx`` at the scale of the box, calls them free
(``test_a_lattice_pose_5e_17_m_inside_a_wall_gets_mujocos_verdict``).

Figures of the full runs are printed by ``python -m soda_bench.measure.verify``.
"""

import math

import gymnasium as gym
import numpy as np
import pytest

from soda_bench import dmc
from soda_bench import world as kw
from soda_bench.envs.config import NUM_BEAMS, ROBOT_RADIUS, MazeConfig
from soda_bench.envs.core import MazeSim
from soda_bench.envs.layouts import builtin_layouts
from soda_bench.envs.loading import load_layout
from soda_bench.envs.mjcf import wall_boxes, wall_geoms
from soda_bench.envs.registration import ENV_IDS
from soda_bench.measure.verify import (
    TIE_BAND,
    _box_distance,
    _mujoco_ranges,
    compare_casters,
    compare_walks,
    exact_gap,
    mujoco_arithmetic_collides,
    mujoco_walls,
    near_boundary,
    near_wall_points,
    random_layouts,
)

# Tolerance (m) on unrounded ranges, analytic vs MuJoCo. Measured with
# `python -m soda_bench.measure.verify --poses 1000000 --random-layouts 100 --walk-steps 20000`
# (seed 0):
# max |analytic - mujoco| = 1.1e-12 m over 1.8e8 beams (10^6 random poses, shipped layouts),
# 6.1e-13 m over 1.8e8 beams (10^6 poses of 100 random layouts), 4.6e-13 and 8.3e-13 m over
# 2.2e7 and 2.9e7 beams on the lattice poses of A0 walks; 1.4e-12 m the largest in any run.
# Most beams agree to ~1e-15 m. The error is about range * 5e-17 / sin(graze) for a beam that
# passes a corner and grazes the face behind it (the worst: 0.005 deg along the top of loop's
# block); reaching TOL takes a graze under ~4e-7 rad from a pose within ~3e-6 m of the face's
# plane, about 1e-12 per beam and corner. TOL is 10^7 below the 10 mm resolution.
TOL = 1e-9

LAYOUTS = builtin_layouts()


def _assert_agree(res, *, poses, collision_checks, ties=False):
    """What every comparison must show: ranges within TOL, rounded readings equal but on
    boundary beams, collision verdicts equal, and that it looked at enough. With ``ties``
    (random layouts, whose box coordinates are not exact binary numbers) a verdict may differ
    at a pose within TIE_BAND of touching: on 100 random layouts MuJoCo's contact code decided
    2 of 93 692 lattice moves, 6e-17 and 3e-16 m inside a wall, otherwise than the sphere-box
    arithmetic the analytic test mirrors
    (`python -m soda_bench.measure.verify --random-layouts 100`)."""
    assert res["poses"] >= poses
    # a walk compares the scans of every step but those whose verdicts (and so poses) differed
    skipped = res["collision_disagreements"] + res["step_mismatches"] if "steps" in res else 0
    assert res["beams"] == (res["poses"] - skipped) * NUM_BEAMS
    assert res["max_abs_error"] <= TOL, res["worst"]
    assert res["beams_over_tol"] == 0
    assert res["unexplained_mismatches"] == 0
    assert res["rounded_mismatches"] <= res["boundary_beams"]
    assert res["collision_checks"] >= collision_checks
    if not ties:
        assert res["collision_disagreements"] == 0, res["disagreements"]
    assert res["max_tie_gap"] <= TIE_BAND, res["disagreements"]
    assert res["collision_disagreements"] <= 1e-4 * res["collision_checks"]


# ---------------------------------------------------------------------------- random poses
@pytest.mark.parametrize("name", LAYOUTS)
def test_analytic_ranges_and_collisions_match_mujoco_at_random_poses(name):
    seed = LAYOUTS.index(name)
    res = compare_casters(10_000, [name], seed, tol=TOL, collision_poses=5_000)
    _assert_agree(res, poses=10_000, collision_checks=5_000)
    # the near-wall sample straddles the walls: both verdicts are common
    assert 0.2 < res["collisions"] / res["collision_checks"] < 0.8


def test_the_fast_mujoco_path_is_the_sims_own_scan():
    # compare_casters reads MuJoCo with qpos writes, kinematics and sensors only; it must give
    # what MazeSim.scan_at gives, to the bit.
    sim = MazeSim(MazeConfig(layout="plus", scan="mujoco"))
    rng = np.random.default_rng(3)
    poses = np.array([sim.layout.sample_free_pose(rng, robot_radius=0.2) for _ in range(20)])
    fast = np.empty((len(poses), NUM_BEAMS))
    _mujoco_ranges(sim, poses, fast)
    for pose, row in zip(poses, fast):
        assert np.array_equal(row, sim.scan_at(*pose, raw=True))
    assert (fast == 8.0).any()  # the 8 m cap is in the sample (plus's arms are 10 m long)


def test_boundary_beams_are_where_ranges_within_tol_round_apart():
    # near_boundary is the excuse for a rounded mismatch: it must hold exactly where two ranges
    # TOL apart can round to different readings, and not elsewhere.
    k = np.arange(1, 800)
    edge = (k + 0.5) / 100
    assert near_boundary(edge, TOL).all()
    assert near_boundary(edge + 0.9 * TOL, TOL).all()
    assert not near_boundary(edge + 2 * TOL, TOL).any()
    assert not near_boundary(k / 100, TOL).any()
    both = np.stack([edge - 0.6 * TOL, edge + 0.6 * TOL])
    out = np.empty(both.shape, dtype=np.float32)
    for row, o in zip(both, out):
        kw.round_scan(row, o)
    assert (out[0] != out[1]).all()  # 1.2 TOL apart across a boundary: they do round apart


# ---------------------------------------------------------------------------- collisions
@pytest.mark.parametrize("name", LAYOUTS)
def test_exactly_touching_counts_as_a_collision_in_both(name):
    # The frame's west and south faces lie on x = 0 and y = 0: a centre at x = 0.2 (or y = 0.2)
    # is exactly the radius (the double 0.2) from the wall, touching in exact arithmetic. Both
    # tests count touching as a collision; one ulp further out neither does.
    lay = load_layout(name)
    sim = MazeSim(MazeConfig(layout=name, scan="mujoco"))
    walls = mujoco_walls(sim.model)
    geoms = wall_geoms(lay)
    boxes = wall_boxes(lay)
    cs = lay.cell_size
    out = math.nextafter(ROBOT_RADIUS, 1.0)
    points = []
    for i in range(2 * max(lay.n_rows, lay.n_cols) + 1):
        t = i * cs / 2  # grid-aligned: cell boundaries and centres
        points += [(0.2, t, (out, t)), (t, 0.2, (t, out))]
    checked = 0
    for x, y, (ox, oy) in points:
        if not lay.is_free_cell(*lay.cell_of(x, y)):
            continue
        near = [_box_distance(b[None], np.array([[ox, oy]]))[0] < 0.201 for b in boxes]
        if sum(near) != 1:
            continue  # another wall is as close: not a single-face touch
        assert exact_gap(walls, x, y) == 0.0
        assert kw.disk_collides(geoms, x, y, ROBOT_RADIUS) and sim.collides_at(x, y)
        assert exact_gap(walls, ox, oy) > 0.0
        assert not kw.disk_collides(geoms, ox, oy, ROBOT_RADIUS) and not sim.collides_at(ox, oy)
        checked += 1
    assert checked >= 2


def test_the_comparison_catches_a_collision_test_that_is_off_by_a_nanometre():
    # The near-wall sample is fine enough to see an error far below any physical scale: a disk
    # 1e-9 m too large disagrees with MuJoCo, at poses up to ~1e-9 m from touching.
    lay = load_layout("tmaze")
    sim = MazeSim(MazeConfig(layout="tmaze", scan="mujoco"))
    walls = mujoco_walls(sim.model)
    xy = near_wall_points(lay, 3000, np.random.default_rng(0))
    wrong = np.array([kw.disk_collides(sim.world.walls, x, y, 0.2 + 1e-9) for x, y in xy])
    ref = np.array([sim.collides_at(x, y) for x, y in xy])
    gaps = [abs(exact_gap(walls, *xy[i])) for i in np.flatnonzero(wrong != ref)]
    assert gaps and 1e-12 < max(gaps) <= 1.1e-9


def test_a_lattice_pose_5e_17_m_inside_a_wall_gets_mujocos_verdict():
    # In `l` the start (1, 1) turned to face north and driven 32 steps reaches y = 1.8 (the
    # double 1.8000000000000000444), which overlaps the wall at y = 2 by 5.6e-17 m in exact
    # arithmetic. MuJoCo, computing 1.8 - 5 (the wall box's centre) rounded at the scale of
    # 3 m, calls it free; so does the analytic test, which does the same arithmetic.
    lay = load_layout("l")
    sim = MazeSim(MazeConfig(layout="l", scan="mujoco"))
    state = kw.new_state()
    kw.set_origin(state, *lay.start)
    for a in [kw.LEFT] * 10 + [kw.FORWARD] * 32:
        kw.advance(state, a)
    x, y = state[kw.X], state[kw.Y]
    assert (x, y) == (1.0, 1.8)
    assert exact_gap(mujoco_walls(sim.model), x, y) == pytest.approx(-5.55e-17, rel=1e-2)
    assert not kw.disk_collides(wall_geoms(lay), x, y, ROBOT_RADIUS)
    assert not sim.collides_at(x, y)
    assert MazeSim(MazeConfig(layout="l")).collides_at(x, y) is False
    assert not mujoco_arithmetic_collides(mujoco_walls(sim.model), np.array([[x, y]]), 0.2)[0]


# ---------------------------------------------------------------------------- lattice walks
@pytest.mark.parametrize("name", LAYOUTS)
def test_lattice_walks_match_mujoco_step_for_step(name):
    # Straight runs into the walls from the start along its four right angles, then a random
    # walk; compare_walks steps a scan="analytic" and a scan="mujoco" sim with the same actions.
    res = compare_walks([name], 2000, seed=10 + LAYOUTS.index(name), tol=TOL)
    _assert_agree(res, poses=2000, collision_checks=1000)
    assert res["step_mismatches"] == 0  # pose, reward, success equal whenever verdicts are
    assert res["collisions"] >= 8  # every straight run ended in a wall
    # The straight runs of l and loop end on the touching poses of the test above: the same
    # verdict there too (_assert_agree: no collision disagreement at all).


# ---------------------------------------------------------------------------- both APIs
def _gym_run(env_id, seed, actions, **kw):
    env = gym.make(env_id, **kw)
    obs, _ = env.reset(seed=seed)
    sim = env.unwrapped.sim
    out = [(obs, sim.raw_ranges.copy(), None, False, False)]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append((obs, sim.raw_ranges.copy(), r, term, trunc))
        if term or trunc:
            obs, _ = env.reset()
            out.append((obs, sim.raw_ranges.copy(), None, False, False))
    return out, sim.config.scan


def _dmc_run(domain, seed, actions, **kw):
    env = dmc.load(domain, "navigate", task_kwargs={"random": seed, **kw})
    ts = env.reset()
    sim = env.physics.sim
    out = [(ts.observation["ranges"], sim.raw_ranges.copy(), None, False, False)]
    for a in actions:
        ts = env.step(a)
        term = ts.last() and ts.discount == 0.0
        trunc = ts.last() and ts.discount == 1.0
        out.append((ts.observation["ranges"], sim.raw_ranges.copy(), ts.reward, term, trunc))
        if ts.last():
            ts = env.reset()
            out.append((ts.observation["ranges"], sim.raw_ranges.copy(), None, False, False))
    return out, sim.config.scan


def _same(a, b):
    assert len(a) == len(b)
    for (oa, wa, *ea), (ob, wb, *eb) in zip(a, b):
        assert np.array_equal(oa, ob) and np.array_equal(wa, wb) and ea == eb


@pytest.mark.parametrize("domain", ["tmaze", "loop"])
def test_gym_and_dmc_episodes_with_either_caster(domain):
    # Noisy starts (continuous headings), the route down the T-maze's stem, then random actions.
    rng = np.random.default_rng(5)
    actions = [0] * 160 + [3] * 10 + [0] * 160 + [int(a) for a in rng.integers(0, 4, 300)]
    kw_ = {"start_position_noise": 0.2, "start_heading_noise": 0.3}
    env_id = ENV_IDS[domain]
    runs = {}
    for scan in (None, "analytic", "mujoco"):
        extra = {} if scan is None else {"scan": scan}
        g, g_scan = _gym_run(env_id, 3, actions, **kw_, **extra)
        d, d_scan = _dmc_run(domain, 3, actions, **kw_, **extra)
        assert g_scan == d_scan == (scan or "analytic")  # the kinematic default is analytic
        _same(g, d)  # one caster: the two APIs give identical episodes
        runs[scan] = g
    _same(runs[None], runs["analytic"])
    # analytic vs MuJoCo: the same steps, ranges within TOL, readings equal but on boundary beams
    assert len(runs["analytic"]) == len(runs["mujoco"])
    for (oa, wa, *ea), (om, wm, *em) in zip(runs["analytic"], runs["mujoco"]):
        assert ea == em
        assert np.abs(wa - wm).max() <= TOL
        edge = near_boundary(wa, TOL)
        assert not ((oa != om) & ~edge).any()


# ---------------------------------------------------------------------------- slow
@pytest.mark.slow
def test_a_million_poses_over_shipped_and_random_layouts():
    # 6 x 100 000 poses of the shipped layouts and 100 x 4 000 of random valid ones (grids of
    # 1-8 x 2-10 cells of 0.45-1.5 m, random start headings), with a quarter as many near-wall
    # collision checks; then A0 walks on all of them.
    rand = random_layouts(100, seed=7)
    assert len({lay.cell_size for lay in rand}) > 30 and min(lay.cell_size for lay in rand) > 0.4
    shipped = compare_casters(600_000, LAYOUTS, seed=100, tol=TOL)
    _assert_agree(shipped, poses=600_000, collision_checks=150_000)
    other = compare_casters(400_000, rand, seed=101, tol=TOL)
    _assert_agree(other, poses=400_000, collision_checks=100_000, ties=True)
    walks = compare_walks(LAYOUTS, 20_000, seed=102, tol=TOL)
    _assert_agree(walks, poses=120_000, collision_checks=60_000)
    assert walks["step_mismatches"] == 0
    walks = compare_walks(rand, 1_000, seed=103, tol=TOL)
    _assert_agree(walks, poses=100_000, collision_checks=50_000, ties=True)
    assert walks["step_mismatches"] == 0
