"""The compiled world's own invariants: its constants, and its fast paths against a plain cast."""

import math

import numpy as np
import pytest

from soda_bench import protocol
from soda_bench import world as kw
from soda_bench.envs import config as env_config
from soda_bench.envs.config import MazeConfig
from soda_bench.envs.core import MazeSim, make_world


def test_constants_agree_with_the_env_config():
    assert kw.NUM_BEAMS == env_config.NUM_BEAMS
    assert kw.HEADING_STEPS == env_config.HEADING_STEPS
    assert kw.TURN_STEP == env_config.TURN_STEP
    assert kw.DRIVE_STEP == env_config.DRIVE_STEP
    assert kw.MAX_RANGE == env_config.MAX_RANGE == protocol.MAX_RANGE
    assert kw.RESOLUTION == env_config.RANGE_RESOLUTION
    assert (kw.FORWARD, kw.BACKWARD, kw.LEFT, kw.RIGHT) == (
        env_config.FORWARD,
        env_config.BACKWARD,
        env_config.LEFT,
        env_config.RIGHT,
    )


@pytest.mark.parametrize("heading_noise", [0.0, 0.3])
def test_every_step_scan_equals_a_plain_cast_at_its_pose(heading_noise):
    """The step's shortcuts (the direction table, turns as shifted scans) give the bits a plain
    cast with directions from cos/sin gives, up to the table's rounding of the directions,
    and exactly what a whole cast of the table gives."""
    cfg = MazeConfig(layout="plus", start_heading_noise=heading_noise)
    world = make_world(cfg)
    sim = MazeSim(cfg)
    rng = np.random.default_rng(0)
    full = np.empty(kw.NUM_BEAMS)
    plain = np.empty(kw.NUM_BEAMS)
    rounded = np.empty(kw.NUM_BEAMS, dtype=np.float32)
    turns = 0
    for episode in range(3):
        sim.reset(np.random.default_rng(episode))
        state = sim.robot().state
        # Long runs of turns cross the heading wrap (39 -> 0) both ways.
        actions = np.concatenate([rng.integers(0, 4, 1500), np.full(45, 2), np.full(45, 3)])
        for a in actions:
            sim.step(int(a))
            turns += a >= 2
            kw.cast_state(world, state, full)
            assert np.array_equal(sim.raw_ranges, full)
            kw.round_scan(full, rounded)
            assert np.array_equal(sim.ranges, rounded)
            kw.cast(world, state[kw.X], state[kw.Y], state[kw.TH], plain)
            assert np.abs(plain - full).max() < 1e-12
    assert turns > 2000


def test_a_probe_and_its_reverse_return_the_same_bits():
    world = make_world(MazeConfig())
    state = kw.new_state()
    kw.set_origin(state, 1.0, 5.0, 0.0)
    raw, ranges = np.empty(kw.NUM_BEAMS), np.empty(kw.NUM_BEAMS, dtype=np.float32)
    rng = np.random.default_rng(1)
    for a in rng.integers(0, 4, 400):
        kw.step(world, state, int(a), raw, ranges)
        before = (state.copy(), raw.copy(), ranges.copy())
        for probe, reverse in ((0, 1), (1, 0), (2, 3), (3, 2)):
            if kw.step(world, state, probe, raw, ranges) & 1:
                continue
            kw.step(world, state, reverse, raw, ranges)
            assert np.array_equal(state, before[0])
            assert np.array_equal(raw, before[1]) and np.array_equal(ranges, before[2])


def test_make_world_checks_its_inputs():
    angles = np.radians(-89.5 + np.arange(180))
    with pytest.raises(ValueError, match="shape \\(n, 4\\)"):
        kw.make_world(np.zeros((0, 4)), angles, robot_radius=0.2, goal=(0, 0), success_radius=1)
    with pytest.raises(ValueError, match="half-sizes hx > 0"):
        kw.make_world(
            np.array([[1.0, 0, 0, 1]]), angles, robot_radius=0.2, goal=(0, 0), success_radius=1
        )
    with pytest.raises(ValueError, match="beam_angles"):
        kw.make_world(
            np.array([[0, 0, 1.0, 1]]), angles[:10], robot_radius=0.2, goal=(0, 0), success_radius=1
        )
    # A beam with no wall in front reads the 8 m cap (one wall behind, centre (-2.5, -2.5)).
    w = kw.make_world(
        np.array([[-2.5, -2.5, 0.5, 0.5]]), angles, robot_radius=0.2, goal=(0, 0), success_radius=1
    )
    assert np.array_equal(w.boxes, [[-3.0, -3.0, -2.0, -2.0]])
    out = np.empty(180)
    kw.cast(w, 0.0, 0.0, math.pi / 4, out)
    assert (out == kw.MAX_RANGE).all()


@pytest.mark.parametrize("prefix", ["", "soda_bench-"], ids=["default", "NUMBA_CACHE_DIR"])
def test_the_cache_directories_of_other_versions_are_pruned(tmp_path, prefix):
    import os

    from soda_bench import jit

    day, now = 86400.0, 1e9
    current = tmp_path / (prefix + "0" * 16)
    current.mkdir()
    # six other versions, last used 1..6 weeks ago, one used an hour ago, and entries that
    # are not this layout's cache directories
    aged = {tmp_path / f"{prefix}{i:016x}": now - 7 * day * i - 1 for i in range(1, 7)}
    aged[tmp_path / (prefix + "f" * 16)] = now - 3600
    foreign = ["notes", ("e" * 16) if prefix else ("soda_bench-" + "e" * 16)]
    for name in foreign:
        aged[tmp_path / name] = now - 100 * day
    for p, t in aged.items():
        p.mkdir()
        (p / "f.nbi").write_bytes(b"x")
        os.utime(p, (t, t))
    removed = jit.prune(current, keep=4, max_idle_s=7 * day, now=now)
    # kept: the 4 most recent (an hour, 1, 2 and 3 weeks ago); removed: 4, 5 and 6 weeks ago
    assert sorted(p.name for p in removed) == [f"{prefix}{i:016x}" for i in (4, 5, 6)]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [current.name, prefix + "f" * 16, *foreign, *(f"{prefix}{i:016x}" for i in (1, 2, 3))]
    )
    assert jit.prune(current, keep=0, max_idle_s=1e12, now=now) == []  # none idle that long


def _plain_cast(world, x, y, th):
    """The faces cast with no culling at all, in numpy: every visible face against every
    beam, the same float operations as the compiled one."""
    c, s = math.cos(th), math.sin(th)
    dx = c * world.beam_cos - s * world.beam_sin
    dy = s * world.beam_cos + c * world.beam_sin
    with np.errstate(divide="ignore", invalid="ignore"):
        ix, iy = 1.0 / dx, 1.0 / dy
        out = np.full(kw.NUM_BEAMS, kw.MAX_RANGE)
        for bx0, by0, bx1, by1 in world.boxes:
            x0, y0, x1, y1 = bx0 - x, by0 - y, bx1 - x, by1 - y
            if x0 > 0.0 or x1 < 0.0:
                t = (x0 if x0 > 0.0 else x1) * ix
                h = t * dy
                out = np.minimum(out, np.where((t >= 0) & (h >= y0) & (h <= y1), t, kw.MAX_RANGE))
            if y0 > 0.0 or y1 < 0.0:
                t = (y0 if y0 > 0.0 else y1) * iy
                h = t * dx
                out = np.minimum(out, np.where((t >= 0) & (h >= x0) & (h <= x1), t, kw.MAX_RANGE))
    return out


@pytest.mark.parametrize("layout", ["tmaze", "plus", "loop", "l"])
def test_culling_faces_by_angle_and_boxes_behind_changes_no_bit(layout):
    cfg = MazeConfig(layout=layout)
    world = make_world(cfg)
    rng = np.random.default_rng(7)
    out = np.empty(kw.NUM_BEAMS)
    for _ in range(3000):
        x, y, th = cfg.maze.sample_free_pose(rng, robot_radius=0.2)
        kw.cast(world, x, y, th, out)
        assert np.array_equal(out, _plain_cast(world, x, y, th))


def test_the_compiled_clock_adds_as_stepping_one_at_a_time():
    from soda_bench import world as kw

    for start, steps in ((0.0, 0), (0.0, 1), (0.0, 9_999), (12.3, 271), (1e4, 5_000)):
        t = start
        for _ in range(steps):
            t += 0.1
        assert kw.clock_after(start, steps, 0.1) == t


def test_the_worlds_fields_are_those_its_pickles_hold():
    """An SB3 run's checkpoint pickles its env, World and all: a World with another field
    list cannot unpickle the worlds of checkpoints taken before, so a run or a tuning trial
    in flight could not resume (a scratch field was tried once, and taken back for this).
    Changing the fields needs a way to read the old pickles first."""
    import pickle

    assert kw.World._fields == (
        "boxes", "beam_cos", "beam_sin", "lattice_dirs", "params", "walls"
    )  # fmt: skip
    w = kw.make_world(
        np.array([[0.0, 0.0, 1.0, 1.0]]), np.radians(np.arange(180) - 89.5), robot_radius=0.2,
        goal=(3.0, 3.0), success_radius=0.5,
    )  # fmt: skip
    back = pickle.loads(pickle.dumps(w))
    assert all(np.array_equal(a, b) for a, b in zip(back, w, strict=True))
