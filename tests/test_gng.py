import math

import numpy as np
import pytest
from reference_gng import ReferenceGNG

from soda_bench.agents import walk
from soda_bench.agents.gng import (
    CALIBRATED_THRESHOLD,
    EquilibriumGNG,
    GNGConfig,
    gng_config,
    load_gng,
    pairwise_sum,
)
from soda_bench.agents.interface import scan_to_mm
from soda_bench.envs.config import SUCCESS_TOL
from soda_bench.envs.scan_env import ScanEnv
from soda_bench.errors import ConfigError, StoreError


def ring(n, rng, noise=0.02):
    a = rng.uniform(0, 2 * np.pi, n)
    return np.stack([np.cos(a), np.sin(a)], 1) + rng.normal(0, noise, (n, 2))


def clusters(n, rng, centres=((0, 0), (10, 0), (0, 10)), sd=0.3):
    c = np.asarray(centres, float)[rng.integers(len(centres), size=n)]
    return c + rng.normal(0, sd, (n, 2))


def edge_set(fast):
    return {(int(i), int(j)): int(a) for i, j, a in fast.edges()}


def walk_scans(n, seed=0):
    """n scans (mm) of a uniformly random walk in the T-maze: the GNG's real inputs."""
    env = ScanEnv()
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(4, size=n).tolist()
    return np.stack([scan_to_mm(env.step(a).scan) for a in actions])


@pytest.mark.parametrize(
    ("data", "cfg"),
    [
        ("ring", GNGConfig(lam=50, age_max=30, error_threshold=0.0, eps_b=0.1, eps_n=0.01)),
        ("clusters", GNGConfig(lam=40, age_max=15, error_threshold=0.5, eps_b=0.2, eps_n=0.02)),
        ("scans", GNGConfig(lam=100, age_max=40, error_threshold=0.0)),
        ("walk", gng_config("literal", lam=40, age_max=8)),
        # A faster error decay, so that the calibrated threshold stops growth within the test.
        ("walk", gng_config("calibrated", lam=40, age_max=8, beta=0.005)),
    ],
)
def test_compiled_gng_matches_the_reference_step_for_step(data, cfg):
    rng = np.random.default_rng(3)
    # The input distribution moves halfway, so that units are stranded and deleted.
    if data == "ring":
        xs = np.vstack([ring(1500, rng), ring(1500, rng) + np.array([3.0, 0.0])])
    elif data == "clusters":
        xs = np.vstack([clusters(1500, rng), clusters(1500, rng, centres=((20, 20), (30, 20)))])
    elif data == "scans":  # scan-like: 180-d, millimetres
        xs = rng.uniform(300, 8000, (1500, 180))
    else:  # the maze's own scans, with the growth threshold of a preset
        xs = walk_scans(2500)
    fast = EquilibriumGNG(cfg, xs[:2])
    ref = ReferenceGNG(cfg, xs[:2])
    for t, x in enumerate(xs[2:]):
        fast.step(x)
        ref.step(x)
        # Distances and sums follow numpy's order: the same bits, not just close.
        assert fast.n_units == len(ref.W), f"unit count differs at input {t}"
        assert np.array_equal(fast.W, np.array(ref.W)), f"prototypes differ at input {t}"
        assert np.array_equal(fast.E, np.array(ref.E)), f"errors differ at input {t}"
        assert edge_set(fast) == ref.edges, f"edges differ at input {t}"
    assert fast.t == ref.t == len(xs) - 2
    assert fast.insertions > 5
    if data != "scans":
        assert fast.deletions > 0, "the test should exercise unit deletion"
    if cfg.error_threshold == CALIBRATED_THRESHOLD:
        assert fast.insertions < (len(xs) - 2) // cfg.lam, "the threshold should stop growth"
    # The bulk path is the same compiled step.
    bulk = EquilibriumGNG(cfg, xs[:2])
    bulk.fit(xs[2:])
    assert np.array_equal(bulk.W, fast.W) and np.array_equal(bulk.ages, fast.ages)
    assert np.array_equal(bulk.E, fast.E)
    assert (bulk.t, bulk.insertions, bulk.deletions) == (fast.t, fast.insertions, fast.deletions)


def test_sums_and_ties_follow_numpy_and_the_reference():
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 8, 9, 127, 128, 129, 180, 257, 1000):
        a = rng.uniform(0, 1e9, n)
        assert pairwise_sum(a, n) == np.sum(a)
    # Equal distances: the lower index wins, first for q1 and then for q2.
    g = EquilibriumGNG.from_arrays(
        GNGConfig(),
        np.array([[5.0], [1.0], [-1.0], [1.0]]),
        np.zeros(4),
        np.full((4, 4), -1),
    )
    assert g.nearest_two(np.array([0.0])) == (1, 2)
    assert g.nearest_two(np.array([1.0])) == (1, 3)


def test_ring_is_covered_with_bounded_error_and_a_sensible_topology():
    rng = np.random.default_rng(0)
    cfg = GNGConfig(lam=100, age_max=50, error_threshold=0.0, eps_b=0.05, eps_n=0.005)
    xs = ring(20_000, rng)
    g = EquilibriumGNG(cfg, xs[:2])
    for x in xs:
        g.step(x)
    test = ring(2000, np.random.default_rng(1))
    q = g.quantization_error(test)
    assert q["mse_mm2"] < 0.01  # RMS distance to the nearest unit below 0.1 on a unit ring
    radii = np.linalg.norm(g.W, axis=1)
    assert np.all(np.abs(radii - 1) < 0.15)  # every unit sits on the ring
    e = g.edges()
    lengths = np.linalg.norm(g.W[e[:, 0]] - g.W[e[:, 1]], axis=1)
    assert np.median(lengths) < 0.3  # edges join neighbours along the ring, not across it
    assert len(e) >= g.n_units - 1
    angles = np.sort(np.arctan2(g.W[:, 1], g.W[:, 0]))
    assert np.diff(np.append(angles, angles[0] + 2 * np.pi)).max() < 0.6  # no gap in coverage


def test_clusters_get_units_each_and_no_edges_between_them():
    rng = np.random.default_rng(0)
    cfg = GNGConfig(lam=100, age_max=30, error_threshold=0.0, eps_b=0.05, eps_n=0.005)
    xs = clusters(15_000, rng)
    g = EquilibriumGNG(cfg, xs[:2])
    for x in xs:
        g.step(x)
    centres = np.array([(0, 0), (10, 0), (0, 10)], float)
    owner = np.argmin(np.linalg.norm(g.W[:, None] - centres[None], axis=2), axis=1)
    assert set(owner) == {0, 1, 2}
    near = np.min(np.linalg.norm(g.W[:, None] - centres[None], axis=2), axis=1)
    assert np.mean(near < 1.5) > 0.8  # a few units inserted between clusters stay there
    e = g.edges()
    assert np.mean(owner[e[:, 0]] == owner[e[:, 1]]) > 0.95


def test_a_very_high_threshold_never_grows():
    rng = np.random.default_rng(0)
    xs = ring(5000, rng)
    g = EquilibriumGNG(GNGConfig(lam=100, error_threshold=1e30), xs[:2])
    for x in xs:
        g.step(x)
    assert g.n_units == 2 and g.insertions == 0


def test_threshold_zero_grows_one_unit_per_lambda():
    rng = np.random.default_rng(0)
    xs = ring(5000, rng)
    g = EquilibriumGNG(GNGConfig(lam=100, error_threshold=0.0, age_max=10**9), xs[:2])
    for i, x in enumerate(xs, start=1):
        g.step(x)
        assert g.n_units == 2 + i // 100
    assert g.deletions == 0


def test_old_edges_and_the_units_they_isolate_are_removed():
    cfg = GNGConfig(lam=10**6, age_max=5, error_threshold=1e30, eps_b=0.0, eps_n=0.0)
    # A far unit 2 connected only to unit 0, with an edge about to expire.
    ages = np.full((3, 3), -1)
    ages[0, 2] = ages[2, 0] = 5
    g = EquilibriumGNG.from_arrays(cfg, np.array([[0.0], [1.0], [10.0]]), np.zeros(3), ages)
    g.step(np.array([0.1]))  # q1 = 0, q2 = 1: edge 0-2 ages to 6 > 5 and goes, and unit 2
    assert g.n_units == 2
    assert edge_set(g) == {(0, 1): 0}
    assert g.deletions == 1


def test_presets_and_validation():
    assert gng_config("literal") == GNGConfig()
    assert gng_config("literal").error_threshold == 37_500.0
    assert gng_config("calibrated").error_threshold == CALIBRATED_THRESHOLD
    assert gng_config("calibrated", lam=10).lam == 10
    with pytest.raises(ConfigError, match="unknown GNG configuration 'big'"):
        gng_config("big")
    with pytest.raises(ConfigError, match="GNG lam=0"):
        GNGConfig(lam=0)
    with pytest.raises(
        ConfigError, match=r"GNG eps_b=1.5 is not allowed; use a number in \[0, 1\]"
    ):
        GNGConfig(eps_b=1.5)


def test_save_load_round_trip_and_clear_errors(tmp_path):
    rng = np.random.default_rng(0)
    xs = ring(2000, rng)
    g = EquilibriumGNG(GNGConfig(lam=50, error_threshold=0.0), xs[:2])
    for x in xs:
        g.step(x)
    path = g.save(tmp_path / "g.npz", seed=7, meta={"walk": {"coverage": 0.5}})
    f = load_gng(path, beams=None)  # a network of 2-D inputs, not of 180-beam scans
    assert f.seed == 7 and f.meta == {"walk": {"coverage": 0.5}}
    assert np.array_equal(f.gng.W, g.W) and np.array_equal(f.gng.E, g.E)
    assert edge_set(f.gng) == edge_set(g) and f.gng.config == g.config and f.gng.t == g.t
    assert [p.name for p in tmp_path.iterdir()] == ["g.npz"]  # no temporary file left behind
    # The loaded network continues exactly like the original.
    for x in ring(300, np.random.default_rng(5)):
        g.step(x)
        f.gng.step(x)
    assert np.array_equal(f.gng.W, g.W)
    # A file is checked against the sensor by default: these prototypes have 2 "beams".
    with pytest.raises(StoreError, match="prototypes have 2 beams, the sensor has 180"):
        load_gng(path)

    with pytest.raises(StoreError, match="does not exist"):
        load_gng(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_text("hello")
    with pytest.raises(StoreError, match="not a GNG file"):
        load_gng(tmp_path / "junk.npz")
    np.savez(tmp_path / "foreign.npz", weights=np.zeros(3))
    with pytest.raises(StoreError, match="not a soda_bench GNG file.*weights"):
        load_gng(tmp_path / "foreign.npz")
    data = dict(np.load(path))
    data["errors"] = np.zeros(3)
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(StoreError, match=r"errors have shape \(3,\)"):
        load_gng(tmp_path / "bad.npz", beams=None)
    data = dict(np.load(path))
    data["format_version"] = np.array(99)
    np.savez(tmp_path / "future.npz", **data)
    with pytest.raises(StoreError, match="format version 99"):
        load_gng(tmp_path / "future.npz", beams=None)


def test_concurrent_saves_of_one_file_never_mix(tmp_path):
    # Two writers of a shared cache entry: each writes its own temporary file and renames it,
    # so the file is always one whole network, and no temporary file is left.
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(1)
    nets = [EquilibriumGNG(GNGConfig(), rng.uniform(0, 5000, (2, 180))) for _ in range(2)]
    path = tmp_path / "shared.npz"

    def save(k):
        for _ in range(20):
            nets[k].save(path, seed=k)
            f = load_gng(path)
            assert np.array_equal(f.gng.W, nets[f.seed].W)

    with ThreadPoolExecutor(2) as pool:
        list(pool.map(save, range(2)))
    assert [p.name for p in tmp_path.iterdir()] == ["shared.npz"]


def test_bad_inputs_name_the_problem(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown GNG config fields \['lamda'\]"):
        gng_config("literal", lamda=10)
    np.save(tmp_path / "a.npy", np.zeros(3))
    with pytest.raises(StoreError, match="a single .npy array"):
        load_gng(tmp_path / "a.npy")


class PlainEnv:
    """A ScanEnv seen only through the agent protocol (no kernel()): train_gng's Python loop."""

    def __init__(self, env):
        self.env = env

    def reset(self, *, seed=None):
        return self.env.reset(seed=seed)

    def step(self, action):
        return self.env.step(action)

    def random_scans(self, n, rng):
        return self.env.random_scans(n, rng)


def test_the_compiled_walk_trains_the_network_and_records_the_coverage_of_the_python_walk(
    monkeypatch,
):
    monkeypatch.setattr(walk, "_CHUNK", 700)  # several chunks and a short last one
    cfg = gng_config("literal", lam=60, age_max=8)
    compiled_env = ScanEnv(track_coverage=True)
    assert compiled_env.kernel() is None  # it would miss poses
    assert compiled_env.kernel(records_poses=True) is not None
    done = []
    fast = walk.train_gng(compiled_env, cfg, steps=3000, seed=2, progress=done.append)
    python_env = ScanEnv(track_coverage=True)
    slow = walk.train_gng(PlainEnv(python_env), cfg, steps=3000, seed=2)
    assert done == [700, 700, 700, 700, 200]
    assert fast.insertions > 5 and fast.deletions > 0
    assert np.array_equal(fast.W, slow.W) and np.array_equal(fast.E, slow.E)
    assert np.array_equal(fast.ages, slow.ages)
    assert (fast.t, fast.insertions, fast.deletions) == (slow.t, slow.insertions, slow.deletions)
    # The env is where the Python walk left it: pose, scan, clock, step count, coverage.
    assert compiled_env.pose == python_env.pose and compiled_env.steps == python_env.steps == 3000
    assert np.array_equal(compiled_env.sim.ranges, python_env.sim.ranges)
    assert compiled_env.sim.time == python_env.sim.time
    assert compiled_env.visited == python_env.visited
    assert compiled_env.coverage() == python_env.coverage()


class PlainRestartingEnv(PlainEnv):
    def random_pose(self, rng):
        return self.env.random_pose(rng)

    def reset_to(self, pose):
        return self.env.reset_to(pose)


def test_a_restarted_walk_is_the_same_compiled_or_not_and_spreads_over_the_maze(monkeypatch):
    monkeypatch.setattr(walk, "_CHUNK", 700)  # chunks that straddle restarts
    cfg = gng_config("literal", lam=60, age_max=8)
    compiled_env = ScanEnv(track_coverage=True)
    done = []
    fast = walk.train_gng(
        compiled_env, cfg, steps=3000, seed=2, restart_every=500, progress=done.append
    )
    assert done == [500] * 6  # every chunk ends at a restart
    python_env = ScanEnv(track_coverage=True)
    slow = walk.train_gng(
        PlainRestartingEnv(python_env), cfg, steps=3000, seed=2, restart_every=500
    )
    assert np.array_equal(fast.W, slow.W) and np.array_equal(fast.E, slow.E)
    assert compiled_env.pose == python_env.pose
    assert compiled_env.visited == python_env.visited
    one = ScanEnv(track_coverage=True)
    walk.train_gng(one, cfg, steps=3000, seed=2)
    assert compiled_env.coverage()["coverage"] > 1.5 * one.coverage()["coverage"]  # 6 places
    again = walk.train_gng(ScanEnv(), cfg, steps=3000, seed=2, restart_every=500)
    assert np.array_equal(again.W, fast.W)  # seeded: the draws of poses too
    with pytest.raises(ValueError, match="restart_every needs an env that draws free poses"):
        walk.train_gng(PlainEnv(ScanEnv()), cfg, steps=100, seed=0, restart_every=50)


def test_a_restart_pose_is_free_and_in_the_start_region():
    env = ScanEnv()
    rng = np.random.default_rng(0)
    for _ in range(200):
        x, y, th = env.random_pose(rng)
        assert not env.sim.collides_at(x, y, th)
        assert env.layout.cell_of(x, y) in env.layout.start_region
    env.reset_to((x, y, th))
    assert env.pose == pytest.approx((x, y, th)) and env.steps == 0
    with pytest.raises(ValueError, match="the robot would touch a wall there"):
        env.reset_to((0.0, 0.0, 0.0))


def test_record_poses_matches_recording_step_by_step():
    env = ScanEnv(track_coverage=True)
    gx, gy = env.layout.goal
    r = env.layout.goal_radius + SUCCESS_TOL
    # Poses on both sides of bin edges and of the goal boundary, the last one in the goal.
    xs = np.array([0.1, 0.2 - 1e-17, 0.3, -0.05, gx + r + 1e-12, gx, gx + r * (1 - 1e-15)])
    ys = np.array([0.7, 0.7, 1e-9, -0.1, gy, gy + 1.0, gy])
    expected = set(env.visited)
    for x, y in zip(xs, ys):
        expected.add((math.floor(x / 0.1), math.floor(y / 0.1)))
    env.record_poses(xs[:6], ys[:6])
    assert not env.entered_goal
    env.record_poses(xs[6:], ys[6:])
    assert env.visited == expected and env.entered_goal
