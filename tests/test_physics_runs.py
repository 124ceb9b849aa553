"""Dynamics as an experiment field: --set dynamics=physics, hashed only off its default, the
GNG's walk in physics, every agent in physics, and a killed physics run that resumes to the
uninterrupted run's episodes."""

import pytest
from experiment_helpers import TINY, kill_and_resume, rows, tiny

from soda_bench.errors import ConfigError
from soda_bench.experiments.design.config import PRESETS, with_overrides
from soda_bench.experiments.records.runs import DB_NAME
from soda_bench.experiments.records.store import Store
from soda_bench.experiments.running.runner import reproduce

PHYSICS = {"dynamics": "physics"}
GEARED = {"dynamics": "physics", "physics_drive": "geared", "physics_substeps": 10}


def test_the_fields_are_hashed_only_off_their_defaults():
    paper = PRESETS["paper"]
    assert paper.config_hash() == "0cfbb17affe44436"  # published/paper's hash, as before
    same = with_overrides(paper, {"dynamics": "kinematic", "physics_substeps": "20"})
    assert same.config_hash() == paper.config_hash() and same.task_settings() == {}
    physics = with_overrides(paper, PHYSICS)
    assert physics.config_hash() != paper.config_hash()
    assert physics.maze_config().dynamics == "physics"
    settled = with_overrides(paper, {**PHYSICS, "physics_settle": "1"})
    assert settled.config_hash() != physics.config_hash()
    assert settled.task_settings() == {
        "dynamics": "physics", "physics_substeps": 20, "physics_settle": 1
    }  # fmt: skip


@pytest.mark.parametrize(
    ("sets", "match"),
    [
        ({"dynamics": "stage"}, r"dynamics='stage' is not allowed; use one of \('kinematic'"),
        ({**PHYSICS, "physics_substeps": "0"}, r"physics_substeps=0 is not allowed.*1\.\.1000"),
        ({**PHYSICS, "physics_settle": "-1"}, r"physics_settle=-1 is not allowed.*0\.\.10"),
        ({"physics_settle": "1"}, r"physics_settle=1 is not allowed with dynamics='kinematic'"),
        ({"physics_substeps": "10"}, r"physics_substeps=10 is not allowed with dynamics="),
    ],
)
def test_bad_values_are_refused_before_anything_runs(sets, match):
    with pytest.raises(ConfigError, match=match):
        with_overrides(PRESETS["paper"], sets)


@pytest.fixture(scope="module")
def physical(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("physical")
    cfg = tiny(conditions=("A0", "A1", "A2", "A1A0"), episodes=4, **PHYSICS)
    reproduce(cfg, out, cache_dir=cache, progress=False, outputs=False)
    return out


def test_every_soda_learner_runs_in_physics_on_a_gng_walked_in_physics(physical, cache, tmp_path):
    r = rows(physical)
    assert {x["condition"] for x in r} == {"A0", "A1", "A2", "A1A0"}
    assert len(r) == 4 * 2 * 4
    exact = tmp_path / "exact"
    reproduce(tiny(episodes=4), exact, cache_dir=cache, progress=False, outputs=False)
    with Store(physical / DB_NAME) as a, Store(exact / DB_NAME) as b:
        assert a.artifact("gng-0.npz") != b.artifact("gng-0.npz")  # another walk's network
    assert [x for x in r if x["condition"] in ("A0", "A1")] != rows(exact)


def test_sb3_agents_run_in_physics(cache, tmp_path):
    pytest.importorskip("stable_baselines3")
    sets = {"budget_steps": 1200, "max_episode_steps": 100, "episodes": 40}
    got = {}
    for name, dyn in (("kinematic", {}), ("physics", PHYSICS)):
        out = tmp_path / name
        cfg = tiny(conditions=("dqn", "ppo"), layout="short", **sets, **dyn)
        reproduce(cfg, out, cache_dir=cache, progress=False, outputs=False)
        got[name] = rows(out)
    assert {x["condition"] for x in got["physics"]} == {"dqn", "ppo"}
    strip = [{k: v for k, v in x.items() if k != "run_id"} for x in got["physics"]]
    assert strip != [{k: v for k, v in x.items() if k != "run_id"} for x in got["kinematic"]]


def test_a_killed_physics_run_resumes_to_the_uninterrupted_episodes(cache, tmp_path):
    out = tmp_path / "killed"
    sets = {**TINY, "episodes": 24, "checkpoint_every": 2, "max_episode_steps": 150, **PHYSICS}
    kill_and_resume(out, cache, sets, after=30, workers=1)
    whole = tmp_path / "whole"
    cfg = tiny(episodes=24, checkpoint_every=2, max_episode_steps=150, **PHYSICS)
    reproduce(cfg, whole, cache_dir=cache, progress=False, outputs=False)
    assert rows(out) == rows(whole)


def test_compare_refuses_to_pool_dynamics_and_the_readme_says_them(physical, cache, tmp_path):
    from soda_bench.experiments.analysis.compare import compare
    from soda_bench.experiments.records.published import export

    exact = tmp_path / "exact"
    reproduce(
        tiny(conditions=("A2",), episodes=4), exact, cache_dir=cache, progress=False, outputs=False
    )
    with pytest.raises(ConfigError, match="differ in the dynamics: dynamics=physics, "):
        compare([physical, exact], plots=False)
    pub = tmp_path / "pub"
    export(physical, pub)
    assert (
        "under MuJoCo's dynamics (20 substeps, docs/physics.md)" in (pub / "README.md").read_text()
    )


@pytest.mark.parametrize("drive, n_envs", [("direct", 1), ("geared", 3)])
def test_an_sb3_physics_run_resumes_mid_episode_to_the_uninterrupted_episodes(drive, n_envs):
    """An SB3 checkpoint is taken where a rollout starts, mid-episode: the robot moving, its
    MuJoCo state (velocities, actuators, warm start) in the pickled env; resumed, the run has
    the uninterrupted run's episodes. The geared drive's three robots run on the physics
    vector env (one rollout a step), pickled with the checkpoint."""
    pytest.importorskip("stable_baselines3")
    import numpy as np
    import torch

    from soda_bench.experiments.lineup.sb3 import train_sb3

    kw = {
        "layout": "short",
        "seed": 3,
        "budget_steps": 1500,
        "max_episode_steps": 90,
        "hyperparameters": {"n_steps": 16, "n_envs": n_envs},
        "task": PHYSICS if drive == "direct" else GEARED,
    }

    def strip(episodes):
        return [{k: v for k, v in e.items() if k != "wall_time"} for e in episodes]

    agent = "stable_baselines3:A2C"
    clean = train_sb3(agent, **kw)
    taken = []
    train_sb3(agent, **kw, checkpoint=lambda e, s, b: taken.append((e, s, b)), checkpoint_every_s=0)
    assert len(clean.episodes) >= 10 and len(taken) >= 20 // n_envs
    k = len(taken) // 2
    assert taken[k][1] % 90 != 0  # mid-episode
    before = [e for episodes, _, _ in taken[: k + 1] for e in episodes]
    np.random.seed(1)
    torch.manual_seed(2)
    resumed = train_sb3(agent, **kw, resume=taken[k][2])
    assert strip(before + resumed.episodes) == strip(clean.episodes)


def test_the_video_replays_the_learned_episode_in_physics(physical, tmp_path):
    from soda_bench.experiments.analysis.report import video

    assert video(physical, out=tmp_path / "a1.mp4", max_frames=20) is not None
