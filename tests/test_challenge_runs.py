"""The challenge as an experiment field: --set challenge=LEVEL (or a table), hashed only off
its default, the GNG's walk under it, every SODA learner under it, and a killed run that
resumes to the uninterrupted run's episodes."""

import pytest
from experiment_helpers import TINY, kill_and_resume, rows, tiny

from soda_bench.envs.challenge import LEVELS
from soda_bench.errors import ConfigError
from soda_bench.experiments.design.config import PRESETS, with_overrides
from soda_bench.experiments.records.runs import DB_NAME
from soda_bench.experiments.records.store import Store
from soda_bench.experiments.running.runner import reproduce


def test_the_field_is_hashed_only_off_its_default():
    paper = PRESETS["paper"]
    assert paper.config_hash() == "0cfbb17affe44436"  # published/paper's hash, as before
    assert with_overrides(paper, {"challenge": "none"}).config_hash() == paper.config_hash()
    medium = with_overrides(paper, {"challenge": "medium"})
    assert medium.challenge == LEVELS["medium"] and medium.config_hash() != paper.config_hash()
    table = with_overrides(paper, {"challenge.range_noise_mm": "10"})
    assert table.challenge.range_noise_mm == 10.0 and table.challenge.level is None
    with pytest.raises(ConfigError, match="challenge='bogus' is not allowed"):
        with_overrides(paper, {"challenge": "bogus"})
    with pytest.raises(ConfigError, match="challenge slip_turn=-1.0 is not allowed"):
        with_overrides(paper, {"challenge.slip_turn": "-1"})


def test_sb3_agents_on_primitive_actions_and_on_the_options_run_under_it(cache, tmp_path):
    pytest.importorskip("stable_baselines3")
    # The short corridor, where exploring robots reach the goal; under a challenge that loses
    # every command none can: the SB3 env (the native vector env) plays under the
    # experiment's challenge. DQN on the options, in the T-maze (its one options entry), runs
    # under it too.
    sets = {"budget_steps": 4800, "max_episode_steps": 150, "episodes": 40}
    frozen = {"drop_action_prob": 1.0}
    successes = {}
    for name, challenge in (("exact", "none"), ("frozen", frozen)):
        out = tmp_path / name
        cfg = tiny(conditions=("dqn",), layout="short", challenge=challenge, **sets)
        reproduce(cfg, out, cache_dir=cache, progress=False, outputs=False)
        successes[name] = sum(x["success"] for x in rows(out))
    assert successes["exact"] > 0 and successes["frozen"] == 0
    out = tmp_path / "options"
    cfg = tiny(conditions=("dqn-options",), layout="tmaze", challenge="medium", **sets)
    reproduce(cfg, out, cache_dir=cache, progress=False, outputs=False)
    assert sum(x["steps"] for x in rows(out)) > 0


@pytest.fixture(scope="module")
def noisy(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("noisy")
    cfg = tiny(conditions=("A0", "A1", "A2", "A1A0"), challenge="medium", episodes=8)
    reproduce(cfg, out, cache_dir=cache, progress=False, outputs=False)
    return out


def test_every_soda_learner_runs_under_the_challenge_on_a_gng_walked_under_it(
    noisy, cache, tmp_path
):
    r = rows(noisy)
    assert {x["condition"] for x in r} == {"A0", "A1", "A2", "A1A0"}
    assert len(r) == 4 * 2 * 8
    exact = tmp_path / "exact"
    reproduce(tiny(), exact, cache_dir=cache, progress=False, outputs=False)
    with Store(noisy / DB_NAME) as a, Store(exact / DB_NAME) as b:
        assert a.artifact("gng-0.npz") != b.artifact("gng-0.npz")  # another walk's network
    same = [x for x in r if x["condition"] in ("A0", "A1")]
    assert same != [x for x in rows(exact) if x["episode"] < 8]


def test_a_killed_noisy_run_resumes_to_the_uninterrupted_episodes(cache, tmp_path):
    out = tmp_path / "killed"
    sets = {**TINY, "episodes": 30, "challenge": "medium", "checkpoint_every": 2}
    kill_and_resume(out, cache, sets, after=20)
    whole = tmp_path / "whole"
    cfg = tiny(episodes=30, challenge="medium", checkpoint_every=2)
    reproduce(cfg, whole, cache_dir=cache, progress=False, outputs=False)
    assert rows(out) == rows(whole)


def test_compare_refuses_to_pool_runs_of_different_levels_and_the_readme_says_the_level(
    noisy, cache, tmp_path
):
    from soda_bench.experiments.analysis.compare import compare
    from soda_bench.experiments.records.published import export

    exact = tmp_path / "exact"
    reproduce(
        tiny(conditions=("A2",), episodes=8), exact, cache_dir=cache, progress=False, outputs=False
    )
    with pytest.raises(ConfigError, match="differ in the challenge: medium vs none"):
        compare([noisy, exact], plots=False)
    pub = tmp_path / "pub"
    export(noisy, pub)
    assert "under the challenge `medium`" in (pub / "README.md").read_text()


def test_the_video_replays_the_learned_episode_under_the_challenge(noisy, tmp_path):
    """The video re-steps the learned episode in the experiment's own task, seeded as the
    episode was, and holds it to the recorded path (it replayed it in the exact world)."""
    from soda_bench.experiments.analysis.report import video

    assert video(noisy, out=tmp_path / "a1.mp4", max_frames=20) is not None


@pytest.mark.parametrize(
    ("directory", "run_id", "episodes"),
    [
        ("challenge-quick-medium", "A1-g0-r0", 30),
        ("challenge-quick-hard", "A1-g1-r2", 30),
        ("challenge-medium", "A0-g0-r0", 6),
        # The exact world's A2 (compiled climbs, replaying from episode 124 on: what a faster
        # climb's bookkeeping must leave as it was)
        ("paper-a2-replay-probe", "A2-g2-r0", 250),
    ],
)
def test_published_challenge_runs_replay_from_their_manifests(directory, run_id, episodes):
    """The challenge's draws are the published runs' own: a run's first episodes, replayed
    from its manifest's config and GNG, are the published ones (steps, returns, collisions),
    whatever a faster noise or cast does inside (both are compiled code shared by the
    reference and compiled agents, so only the data can hold them)."""
    import csv
    import gzip
    from pathlib import Path

    from soda_bench.experiments.records.published import read_manifest
    from soda_bench.experiments.records.runs import gng_prototypes, restored_agent

    where = Path(__file__).resolve().parents[1] / "published" / directory
    if not where.is_dir():
        pytest.skip("the published directories are not in this checkout (an installed wheel)")
    m = read_manifest(where)
    r = m.runs[run_id]
    with gzip.open(where / r["file"], "rt") as f:
        want = [
            (int(x["steps"]), float(x["return"]), int(x["collisions"])) for x in csv.DictReader(f)
        ][:episodes]
    blob = (where / m.data["gngs"][str(r["gng_seed"])]["file"]).read_bytes()
    agent = restored_agent(
        m.config, run_id=run_id, condition=r["condition"], seed=r["run_seed"],
        prototypes=gng_prototypes(blob, name="gng", store_path=where), checkpoint=None,
    )  # fmt: skip
    got = [(s.steps, s.return_, s.collisions) for s in (agent.run_episode()[0] for _ in want)]
    assert got == want
