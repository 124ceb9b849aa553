"""The physics mode's step as a robot's: what it carries from step to step, and the settle."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from soda_bench.envs.config import MazeConfig
from soda_bench.envs.core import MazeSim
from soda_bench.errors import ConfigError
from soda_bench.measure import physics_look
from soda_bench.protocol import FORWARD, LEFT, REVERSE


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (
            {"dynamics": "physics", "physics_settle": -1},
            r"-1 is not allowed.*0\.\.10",
        ),
        ({"dynamics": "physics", "physics_settle": 11}, r"physics_settle=11 is not allowed"),
        ({"dynamics": "physics", "physics_settle": True}, r"physics_settle=True is not allowed"),
        ({"dynamics": "physics", "physics_settle": 0.5}, r"physics_settle=0.5 is not allowed"),
        ({"physics_settle": 1}, r"not allowed with dynamics='kinematic'"),
    ],
)
def test_bad_settles_are_refused(kw, match):
    with pytest.raises(ConfigError, match=match):
        MazeConfig(**kw)


def test_a_settled_step_ends_at_rest_and_counts_its_time():
    sim = MazeSim(MazeConfig(dynamics="physics", physics_settle=1))
    sim.reset()
    for a in (FORWARD, FORWARD, LEFT):
        sim.step(a)
        # A fifth of the drive speed and turn rate at most (0.1 s does not stop it dead).
        v = sim.data.qvel
        assert np.hypot(v[0], v[1]) < 0.2 * 0.25 and abs(v[5]) < 0.2 * np.pi / 2
    assert sim.data.time == pytest.approx(0.6)  # 3 steps of 0.1 s driving + 0.1 s settling
    moving = MazeSim(MazeConfig(dynamics="physics"))
    moving.step(FORWARD)
    assert np.abs(moving.data.qvel[:2]).max() > 0.1  # unsettled, it is still rolling


def test_a_settled_probe_and_its_reverse_come_back_closer():
    """The first look's finding (docs/physics.md), held: without the settle a probe and its
    reverse leave the robot centimetres off; settled, a few millimetres."""

    def residual(**kw):
        sim = MazeSim(MazeConfig(dynamics="physics", **kw))
        out = []
        for a in (FORWARD, FORWARD, FORWARD, LEFT):
            p = sim.pose
            sim.step(a)
            sim.step(REVERSE[a])
            out.append(physics_look._moved(p, sim.pose)[0])
        return max(out)

    unsettled, settled = residual(), residual(physics_settle=1)
    assert unsettled > 15.0 and settled < 10.0 and settled < unsettled / 3, (unsettled, settled)


def test_the_settle_reaches_every_face():
    env = gym.make("soda_bench/TMaze-v0", dynamics="physics", physics_settle=1)
    assert env.unwrapped.config.physics_settle == 1
    env.close()
    from soda_bench.dmc import load

    task = load("tmaze", "navigate", task_kwargs={"dynamics": "physics", "physics_settle": 1})
    task.reset()
    task.step(np.array(FORWARD))
    assert task.physics.data.time == pytest.approx(0.2)


def test_the_first_looks_tables_run():
    text = physics_look.step_table()
    assert "settle 1" in text and text.count("\n") == 8


def test_the_route_table_counts_the_options_that_end_where_they_began():
    # a learned kinematic run (physics-twin-first-choice's): its replay is quick
    twin = str(Path(__file__).parent.parent / "published" / "physics-twin-first-choice")
    text = physics_look.route_table(twin, "A1-g3-r1", rows=3)
    head, *rows, tail = text.splitlines()[1:]
    assert "decisions" in text.splitlines()[0] and "success True" in text.splitlines()[0]
    assert len(rows) >= 3 and rows[0].split()[0] == "0"
    returns, of, cycles = (int(w) for w in re.findall(r"\d+", tail)[:3])
    assert cycles <= returns < of
    with pytest.raises(SystemExit, match="no run 'A1-g9-r9'"):
        physics_look.route_table(twin, "A1-g9-r9")


def test_the_completion_figure_draws_each_published_directorys_a1_runs(tmp_path):
    published = Path(__file__).parent.parent / "published"
    runs = {
        "first-choice": str(published / "physics-twin-first-choice"),
        "paper's climb": str(published / "physics-twin"),
    }
    text = physics_look.completion_figure(str(tmp_path / "fig"), runs=runs)
    assert "first-choice: 10 runs of 2000 episodes" in text
    png = tmp_path / "fig.png"
    assert png.is_file() and (tmp_path / "fig.pdf").is_file()
    import matplotlib.image

    pixels = matplotlib.image.imread(png)
    assert pixels.std() > 0.05  # drawn, not blank


def test_the_drive_table_runs_and_the_geared_drive_converges(monkeypatch):
    monkeypatch.setattr(physics_look, "DRIVE_REFERENCE", 80)  # coarser: the table's shape
    monkeypatch.setattr(physics_look, "DRIVE_SUBSTEPS", (10,))
    text = physics_look.drive_table()
    errors, moves = (line.split() for line in text.splitlines() if line.startswith("geared"))
    assert float(errors[1].rstrip(",")) < 1.5  # mm at 10 substeps
    assert 200 < float(moves[1]) < 250  # ten forward steps, short of the kinematic 250 mm
    assert "forward 10 mm" in text and text.count("geared") == 2


def test_a_climb_margin_is_checked_and_refused_with_a2():
    from soda_bench.agents import FeatureMap, SodaAgent
    from soda_bench.agents.options import OptionConfig
    from soda_bench.envs.scan_env import ScanEnv
    from soda_bench.experiments.design.config import PRESETS, with_overrides

    with pytest.raises(ConfigError, match=r"hc_margin=-0.1 is not allowed; use an activation"):
        OptionConfig(hc_margin=-0.1)
    with pytest.raises(ConfigError, match="hc_margin=2 is not allowed"):
        OptionConfig(hc_margin=2)
    features = FeatureMap(np.random.default_rng(0).uniform(200.0, 4000.0, (4, 180)))
    with pytest.raises(ConfigError, match="not allowed with condition A2"):
        SodaAgent(ScanEnv(), features, condition="A2", options=OptionConfig(hc_margin=0.01))
    paper = PRESETS["paper"]
    assert with_overrides(paper, {"options.hc_margin": "0"}).config_hash() == paper.config_hash()
    assert with_overrides(paper, {"options.hc_margin": "0.005"}).config_hash() != (
        paper.config_hash()
    )
    with pytest.raises(ConfigError, match="not allowed with agent A2"):
        with_overrides(paper, {"options.hc_margin": "0.005", "conditions": "A1,A2"})


def test_the_climb_rule_is_a_setting_refused_where_it_means_nothing():
    from soda_bench.agents import FeatureMap, SodaAgent
    from soda_bench.agents.options import OptionConfig
    from soda_bench.envs.scan_env import ScanEnv
    from soda_bench.experiments.design.config import PRESETS, with_overrides

    with pytest.raises(ConfigError, match=r"hc_rule='best' is not allowed; use one of \('stee"):
        OptionConfig(hc_rule="best")  # type: ignore[arg-type]
    features = FeatureMap(np.random.default_rng(0).uniform(200.0, 4000.0, (4, 180)))
    with pytest.raises(ConfigError, match="'first_choice' is not allowed with condition A2"):
        SodaAgent(ScanEnv(), features, condition="A2", options=OptionConfig(hc_rule="first_choice"))
    paper = PRESETS["paper"]
    same = with_overrides(paper, {"options.hc_rule": "steepest"})
    assert same.config_hash() == paper.config_hash()
    other = with_overrides(paper, {"options.hc_rule": "first_choice"})
    assert other.config_hash() != paper.config_hash()
    assert other.options.hc_rule == "first_choice"
    with pytest.raises(ConfigError, match="hc_rule='first_choice' is not allowed with agent A2"):
        with_overrides(paper, {"options.hc_rule": "first_choice", "conditions": "A1,A2"})
    with pytest.raises(ConfigError, match="hc_rule='up' is not allowed"):
        with_overrides(paper, {"options.hc_rule": "up"})


@pytest.mark.parametrize("settle", [0, 1])
def test_the_contact_verdict_is_mujocos_contact_list_verdict_for_verdict(settle):
    """The physics step's analytic chassis-wall test against MuJoCo's own contacts, on
    seeded random routes that hit walls often: the same verdict every step, the same path."""
    from soda_bench.envs import core

    for seed in range(3):
        sims = [MazeSim(MazeConfig(dynamics="physics", physics_settle=settle)) for _ in range(2)]
        sims[1]._drive = sims[1]._drive_reference  # the reference
        rng = np.random.default_rng(seed)
        hits = 0
        for a in np.repeat(rng.integers(0, 4, 60), rng.integers(1, 12, 60)):
            fast, ref = (s.step(int(a)) for s in sims)
            assert fast.collided == ref.collided
            assert sims[0].pose == sims[1].pose
            hits += fast.collided
        assert hits > 5, "the route should hit walls"
    assert core.MazeSim._drive is not core.MazeSim._drive_reference


@pytest.mark.parametrize(
    ("challenge", "match"),
    [
        ({"wheel_radius": 0.6}, r"wheel_radius=0.6 is not allowed; use a relative change in"),
        ({"chassis_mass": True}, r"chassis_mass=True is not allowed"),
        ({"perturb": "walk"}, r"perturb='walk' is not allowed; use one of \('constant'"),
    ],
)
def test_bad_perturbations_are_refused(challenge, match):
    with pytest.raises(ConfigError, match=match):
        MazeConfig(dynamics="physics", challenge=challenge)


def test_a_perturbed_robot_is_for_physics_only():
    with pytest.raises(ConfigError, match="perturbs the robot's physical parameters"):
        MazeConfig(challenge={"wheel_radius": 0.1})


def _forward(sim, n=6):
    p = sim.pose
    for _ in range(n):
        sim.step(FORWARD)
    return physics_look._moved(p, sim.pose)[0]


def test_constant_perturbations_are_the_robot_of_every_episode():
    nominal = MazeSim(MazeConfig(dynamics="physics"))
    big = MazeSim(
        MazeConfig(dynamics="physics", challenge={"wheel_radius": 0.1, "perturb": "constant"})
    )
    for sim in (nominal, big):
        sim.reset(np.random.default_rng(0))
    # Wheels 10% larger turning at the nominal robot's commands cover 10% more ground.
    assert _forward(big) / _forward(nominal) == pytest.approx(1.1, rel=0.03)
    heavy = MazeSim(
        MazeConfig(
            dynamics="physics",
            challenge={"chassis_mass": 0.2, "actuator_gain": -0.5, "perturb": "constant"},
        )
    )
    heavy.reset(np.random.default_rng(0))
    robot = heavy._nominal["robot"]
    assert heavy.model.body_mass[robot] == pytest.approx(4.8)
    assert heavy.model.actuator_gainprm[0, 0] == pytest.approx(0.15)
    assert heavy.model.actuator_biasprm[0, 2] == pytest.approx(-0.15)


def test_uniform_perturbations_are_drawn_per_episode_from_its_seed():
    cfg = MazeConfig(dynamics="physics", challenge={"wheel_friction": 0.3, "chassis_mass": 0.2})
    sims = [MazeSim(cfg) for _ in range(2)]
    robot = sims[0]._nominal["robot"]
    g = sims[0]._nominal["wheels"][0][0]

    def robot_of(sim):
        return float(sim.model.geom_friction[g][0]), float(sim.model.body_mass[robot])

    seen = set()
    for seed in range(20):
        a, b = (s.reset(np.random.default_rng(seed)) for s in sims)
        assert robot_of(sims[0]) == robot_of(sims[1])  # the same seed, the same robot
        mu, mass = robot_of(sims[0])
        assert 1.2 * 0.7 <= mu <= 1.2 * 1.3 and 4.0 * 0.8 <= mass <= 4.0 * 1.2
        seen.add((mu, mass))
    assert len(seen) == 20
    sims[0].reset()  # no seed: the nominal robot
    assert robot_of(sims[0]) == (1.2, 4.0)


def test_a_perturbed_physics_experiment_runs(tmp_path):
    from experiment_helpers import rows, tiny

    from soda_bench.experiments.running.runner import reproduce

    cfg = tiny(
        conditions=("A1",),
        episodes=2,
        runs_per_gng=1,
        dynamics="physics",
        challenge={"wheel_radius": 0.1, "chassis_mass": 0.2},
    )
    assert cfg.challenge.perturbs and cfg.task_settings()["challenge"].wheel_radius == 0.1
    reproduce(cfg, tmp_path, cache_dir=tmp_path / "cache", progress=False, outputs=False)
    assert len(rows(tmp_path)) == 2


def test_a_random_walk_robot_drifts_and_resumes_from_a_checkpoint():
    """A random walk's robot is carried from episode to episode by the env, and by an
    agent's checkpoint: a run resumed from one plays the uninterrupted run's robots and
    episodes."""
    from soda_bench.agents import FeatureMap, SodaAgent
    from soda_bench.agents.checkpoint import pack_checkpoint, unpack_checkpoint
    from soda_bench.envs.scan_env import ScanEnv

    cfg = MazeConfig(dynamics="physics", challenge={"chassis_mass": 0.4, "perturb": "random_walk"})
    features = FeatureMap(np.random.default_rng(0).uniform(200.0, 4000.0, (6, 180)))

    def agent():
        return SodaAgent(ScanEnv(cfg, max_episode_steps=40), features, condition="A0", seed=3)

    def play(a, n):
        out = []
        for _ in range(n):
            stats = a.run_episode()[0]
            out.append((stats.steps, stats.return_, a.env.sim._factors["chassis_mass"]))
        return out

    whole = play(agent(), 6)
    masses = [m for _, _, m in whole]
    assert len(set(masses)) == 6 and all(0.6 <= m <= 1.4 for m in masses)
    assert abs(masses[0] - 1.0) <= 0.4 * 0.25 * 5  # the first step moves from the nominal
    first = agent()
    head = play(first, 3)
    blob = pack_checkpoint(first)
    resumed = agent()
    resumed.load_state_dict(unpack_checkpoint(blob))
    assert head + play(resumed, 3) == whole
    exact = SodaAgent(ScanEnv(max_episode_steps=40), features, condition="A0", seed=3)
    assert "env" not in exact.state_dict()  # a world that carries nothing: checkpoints as ever


# ---------------------------------------------------------------- the fast physics path
def _route(seed, n=40):
    rng = np.random.default_rng(seed)
    return [int(a) for a in np.repeat(rng.integers(0, 4, n), rng.integers(1, 12, n))]


@pytest.mark.parametrize("drive, substeps", [("direct", 20), ("geared", 10)])
def test_the_physics_scan_is_mujocos_rangefinders_beam_for_beam(drive, substeps):
    """The analytic caster from the tilted physics pose against MuJoCo's rangefinders, on
    seeded random routes that tilt the robot (braking, wall bumps): the same rounded scan at
    every step (the raw ranges to 1e-9 m), so the same path; the robot did tilt."""
    from soda_bench.measure.verify import near_boundary

    task = {"dynamics": "physics", "physics_drive": drive, "physics_substeps": substeps}
    fast = MazeSim(MazeConfig(scan="analytic", **task))
    ref = MazeSim(MazeConfig(scan="mujoco", **task))
    tilt = 0.0
    for a in _route(0):
        f, r = fast.step(a), ref.step(a)
        assert f == r and fast.pose == ref.pose
        assert np.abs(fast.raw_ranges - ref.raw_ranges).max() < 1e-9
        sure = ~near_boundary(ref.raw_ranges, 1e-9)
        assert (fast.ranges[sure] == ref.ranges[sure]).all()
        if f.success:
            fast.reset(), ref.reset()
        up = fast.bound_data.geom_xmat[fast._chassis][8]  # the chassis z axis' height
        tilt = max(tilt, float(np.arccos(min(1.0, up))))
    assert tilt > 5e-4, "the route should tilt the robot"  # 0.1 mm at the beams
    # The sim steps a model without beam sites; the renderer's full twin, at its pose, has
    # rangefinders that read the analytic scan.
    assert fast.model.nsensor == 0 and ref.model.nsensor == 180
    sd = fast.view()[1].sensordata[:180].copy()
    np.copyto(sd, 8.0, where=sd < 0)
    assert np.abs(sd - fast.raw_ranges).max() < 1e-9


def test_the_geared_drive_converges_at_ten_substeps():
    """The geared drive's point of being: 10 substeps of 10 ms stay within 1.5 mm and 0.35
    deg of 80 substeps over a route of every action (docs/physics.md gives the table), where
    the direct drive at its default 20 is millimetres off already (centimetres on longer
    routes)."""

    def drive(name, substeps):
        sim = MazeSim(MazeConfig(dynamics="physics", physics_drive=name, physics_substeps=substeps))
        route = [FORWARD] * 5 + [LEFT] * 5 + [REVERSE[FORWARD]] * 5 + [REVERSE[LEFT]] * 5
        return np.array([(sim.step(a), sim.pose)[1] for a in route])

    def error(p, q):
        dth = (p[:, 2] - q[:, 2] + np.pi) % (2 * np.pi) - np.pi
        return 1000 * np.hypot(*(p[:, :2] - q[:, :2]).T).max(), np.degrees(np.abs(dth)).max()

    geared, deg = error(drive("geared", 10), drive("geared", 80))
    assert geared < 1.5 and deg < 0.35
    direct, _ = error(drive("direct", 20), drive("direct", 80))
    assert direct > 2 * geared


def test_the_geared_model_has_geared_point_contact_wheels():
    import mujoco

    from soda_bench.envs.mjcf import GEARED_ARMATURE

    direct = MazeSim(MazeConfig(dynamics="physics")).model
    geared = MazeSim(MazeConfig(dynamics="physics", physics_drive="geared")).model
    for name in ("wheel_left", "wheel_right"):
        j = mujoco.mj_name2id(geared, mujoco.mjtObj.mjOBJ_JOINT, name)
        g = mujoco.mj_name2id(geared, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert geared.dof_armature[geared.jnt_dofadr[j]] == GEARED_ARMATURE
        assert geared.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        same = mujoco.mj_name2id(direct, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert geared.geom_size[g][0] == direct.geom_size[same][0]  # the same wheel radius
        look = mujoco.mj_name2id(geared, mujoco.mjtObj.mjOBJ_GEOM, f"{name}_look")
        assert geared.geom_contype[look] == 0 and geared.geom_conaffinity[look] == 0
        assert direct.dof_armature[direct.jnt_dofadr[j]] == 0
    # the mass stays the robot's: the look weighs nothing
    assert np.isclose(geared.body_subtreemass[1], direct.body_subtreemass[1])


def test_a_perturbed_geared_robot_bounds_its_point_wheels_by_their_radius():
    cfg = MazeConfig(
        dynamics="physics",
        physics_drive="geared",
        challenge={"wheel_radius": 0.1, "perturb": "constant"},
    )
    sim = MazeSim(cfg)
    sim.reset()
    g = sim._nominal["wheels"][0][0]
    assert sim.model.geom_rbound[g] == sim.model.geom_size[g][0]
    assert np.isclose(sim.model.geom_size[g][0], 0.04 * 1.1)


def test_the_drive_is_an_experiment_field_hashed_only_off_its_default():
    from soda_bench.experiments.design.config import physics_words, preset, with_overrides

    quick = preset("quick")
    physics = with_overrides(quick, {"dynamics": "physics"})
    geared = with_overrides(physics, {"physics_drive": "geared", "physics_substeps": "10"})
    assert "physics_drive" not in physics.physics_settings()
    assert geared.physics_settings()["physics_drive"] == "geared"
    assert geared.maze_config().physics_drive == "geared"
    assert physics.config_hash() != geared.config_hash()
    assert physics_words(geared.physics_settings()) == "10 substeps, geared drive"
    with pytest.raises(ConfigError, match="physics_drive='geared' is not allowed with dyn"):
        with_overrides(quick, {"physics_drive": "geared"})
    with pytest.raises(ConfigError, match="physics_drive='chain' is not allowed; use one of"):
        with_overrides(physics, {"physics_drive": "chain"})


def test_the_render_twin_of_a_perturbed_robot_has_its_wheels():
    sim = MazeSim(
        MazeConfig(
            dynamics="physics",
            physics_drive="geared",
            challenge={"wheel_radius": 0.3, "perturb": "constant"},
        )
    )
    sim.reset()
    sim.step(FORWARD)
    model, data = sim.view()
    assert np.array_equal(model.geom_size, sim.model.geom_size)
    assert np.array_equal(model.body_pos, sim.model.body_pos)
    assert np.array_equal(data.qpos, sim.bound_data.qpos)


def test_the_climb_trace_reads_rounds_of_probes_then_a_move():
    from soda_bench.protocol import BACKWARD, FORWARD, LEFT, RIGHT

    class Reading:  # the activation is the scan's first value
        def activation(self, x, ds):
            return float(x[0])

    actions = [FORWARD, BACKWARD, BACKWARD, FORWARD, LEFT, RIGHT, LEFT, RIGHT]
    hits = [False] * 4 + [True] + [False] * 3  # the left probe collided: not reversed
    values = [0.5, 0.6, 0.52, 0.4, 0.51, 0.51, 0.3, 0.55, 0.7]
    scans = [np.array([v]) for v in values]
    lines = physics_look._rounds(actions, hits, scans, Reading(), 0)
    assert lines == [
        "F 0.500>0.600>0.520  B 0.520>0.400>0.510  L 0.510>0.510 (collided)  "
        "R 0.510>0.300>0.550   move right: 0.550>0.700"
    ]
