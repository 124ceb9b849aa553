"""The physics mode's step as a robot's: what it carries from step to step, and the settle."""

from __future__ import annotations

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
