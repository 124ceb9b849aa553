"""Generated mazes (soda_bench/envs/generate.py): determinism, validity, the ladder, the
families and the envs that draw episodes from them, and bad generator arguments."""

import gymnasium as gym
import numpy as np
import pytest
from experiment_helpers import expect
from gymnasium.utils.env_checker import check_env

from soda_bench.envs.generate import (
    LADDER,
    describe_maze,
    generate,
    ladder_layouts,
    parse_family,
    parse_spec,
)
from soda_bench.envs.loading import load_layout
from soda_bench.envs.registration import FAMILY_ID, FAMILY_TEST, FAMILY_TRAIN, LADDER_IDS
from soda_bench.errors import ConfigError

# The same spec gives this text on every machine (the generator's own SplitMix64 stream).
GOLDEN = {
    "random:seed=0,size=2x3": (
        "name: random-s0-2x3-l0-c2\ncell_size: 2.0\nstart: 9.0 1.0 90.0\ngoal: 1.0 1.0\n"
        "goal_radius: 0.5\ngrid:\n.....\n.#.#.\n.#.#.\n"
    ),
    "random:seed=7,size=3x3,loops=2": (
        "name: random-s7-3x3-l2-c2\ncell_size: 2.0\nstart: 9.0 1.0 90.0\ngoal: 1.0 9.0\n"
        "goal_radius: 0.5\ngrid:\n.....\n.###.\n...#.\n.#.#.\n.....\n"
    ),
    "random:seed=123456789,size=4x5,cell=1.5": (
        "name: random-s123456789-4x5-l0-c1.5\ncell_size: 1.5\nstart: 9.75 6.75 90.0\n"
        "goal: 6.75 9.75\ngoal_radius: 0.5\ngrid:\n...#.#...\n.#.#.#.#.\n.#...#.#.\n"
        ".#######.\n.......#.\n######.#.\n.........\n"
    ),
}


@pytest.mark.parametrize("spec", sorted(GOLDEN))
def test_the_same_spec_gives_the_same_maze(spec):
    assert generate(spec).to_text() == GOLDEN[spec]
    assert load_layout(spec).to_text() == GOLDEN[spec]  # wherever a layout is taken
    assert load_layout(parse_spec(spec).text).to_text() == GOLDEN[spec]  # the canonical spec


SIZES = ["2x2", "2x3", "3x3", "3x5", "4x4", "5x4", "6x6", "1x7"]


@pytest.mark.parametrize("size", SIZES)
def test_generated_mazes_are_valid_layouts_over_many_seeds(size):
    for seed in range(30):  # 8 sizes x 30 seeds, and as many with loops: 480 mazes
        for loops in (0, 1):
            rows, cols = map(int, size.split("x"))
            if loops and (rows - 1) * cols + rows * (cols - 1) - (rows * cols - 1) < 1:
                continue
            lay = generate(f"random:seed={seed},size={size},loops={loops}")
            d = describe_maze(lay)
            free = {rc for rc in lay.free_cells()}
            assert d["free_cells"] == len(free) == rows * cols + (rows * cols - 1) + loops
            s, g = lay.cell_of(*lay.start[:2]), lay.cell_of(*lay.goal)
            assert s in free and g in free and s != g and g in lay.start_region
            assert d["path_cells"] >= 2
            if loops == 0:  # a tree: every dead end but the route's ends is off the route
                assert d["dead_ends"] >= 2


def test_the_start_faces_along_the_route_and_the_goal_is_a_cell_centre():
    lay = generate("random:seed=3,size=3x4")
    x, y, heading = lay.start
    step = np.array([np.cos(heading), np.sin(heading)]) * lay.cell_size  # radians
    assert lay.cell_of(x + step[0], y + step[1]) in lay.free_cells()
    gx, gy = lay.goal
    assert (gx / lay.cell_size) % 1 == pytest.approx(0.5) and lay.goal_radius == 0.5


@pytest.mark.parametrize("rung", sorted(LADDER))
def test_every_rung_is_the_first_four_seeds_that_meet_its_rule(rung):
    r = LADDER[rung]
    found, seed = [], 0
    while len(found) < 4:
        if (
            describe_maze(generate(f"random:seed={seed},size={r['size']}"))["junctions_on_path"]
            == (r["junctions"])
        ):
            found.append(seed)
        seed += 1
    assert tuple(found) == r["seeds"]
    assert len(ladder_layouts(rung)) == 4


def test_rungs_grow_in_junctions_and_route_length():
    routes = [
        np.mean([describe_maze(load_layout(s))["path_cells"] for s in ladder_layouts(r)])
        for r in sorted(LADDER)
    ]
    assert routes == sorted(routes) and routes[-1] > 4 * routes[0]


BAD_SPECS = [
    ("random:", "has no seed"),
    ("random:size=3x3", "has no seed"),
    ("random:seed=-1", "seed=-1 is not allowed"),
    ("random:seed=x", "seed='x' is not allowed; use an integer"),
    ("random:seed=1,seed=2", "seed is given twice"),
    ("random:seed=1,size=3", "size='3' is not allowed; use ROWSxCOLS"),
    ("random:seed=1,size=0x4", "rows=0"),
    ("random:seed=1,size=4x26", "cols=26"),
    ("random:seed=1,size=1x1", "it needs 2 cells or more"),
    ("random:seed=1,loops=-1", "loops=-1 is not allowed"),
    ("random:seed=1,size=2x2,loops=2", "a 2x2 maze has 0..1 walls to open"),
    ("random:seed=1,cell=0.5", "cell=0.5 is not allowed; use metres in [1, 5]"),
    ("random:seed=1,cell=nan", "cell='nan' is not allowed"),
    ("random:seed=1,rooms=2", "'rooms=2' is not allowed; use key=value with keys"),
    ("random:seed=1;size=3x3", "seed='1;size=3x3'"),
    ("random:seed=0..9,size=3x3", "is a family of mazes, not one"),
]


@pytest.mark.parametrize(("spec", "needle"), BAD_SPECS)
def test_a_bad_maze_spec_is_one_line_naming_it(spec, needle):
    expect(ConfigError, lambda: load_layout(spec), needle)
    expect(ConfigError, lambda: gym.make("soda_bench/TMaze-v0", layout=spec), needle)


@pytest.mark.parametrize(
    ("family", "needle"),
    [
        ("random:seed=9..3,size=3x3", "is empty"),
        ("random:seed=0..9,size=3x3,loops=9", "walls to open"),
        ("tmaze", "layouts='tmaze' is not allowed"),
    ],
)
def test_a_bad_family_is_refused(family, needle):
    expect(ConfigError, lambda: gym.make("soda_bench/TMaze-v0", layouts=family), needle)


def test_an_env_of_a_generated_maze_builds_renders_and_passes_check_env():
    env = gym.make("soda_bench/TMaze-v0", layout="random:seed=2,size=3x3", render_mode="rgb_array")
    check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.std() > 5  # not blank: walls, floor, robot
    env.close()


def test_a_family_env_draws_its_episodes_mazes_and_takes_one_by_seed_or_index():
    env = gym.make("soda_bench/TMaze-v0", layouts="random:seed=10..19,size=2x3")
    seen = {env.reset(seed=k)[1]["layout"] for k in range(30)}
    assert 3 < len(seen) <= 10 and all(name.startswith("random-s1") for name in seen)
    _, info = env.reset(options={"layout_seed": 17})
    assert info["layout"] == "random-s17-2x3-l0-c2" and info["layout_index"] == 7
    _, info = env.reset(options={"layout": 0})
    assert info["layout"] == "random-s10-2x3-l0-c2"
    expect(ConfigError, lambda: env.reset(options={"layout_seed": 20}), "seeds 10..19")
    expect(ConfigError, lambda: env.reset(options={"layout": 10}), "use an index 0..9")
    expect(ConfigError, lambda: env.reset(options={"maze": 1}), "reset option 'maze'")
    a = gym.make("soda_bench/TMaze-v0", layouts="random:seed=10..19,size=2x3")
    b = gym.make("soda_bench/TMaze-v0", layouts="random:seed=10..19,size=2x3")
    for k in range(5):  # seeded resets draw the same mazes and starts
        oa, ia = a.reset(seed=k)
        ob, ib = b.reset(seed=k)
        assert ia["layout"] == ib["layout"] and np.array_equal(oa, ob)


def test_a_list_of_layouts_mixes_shipped_and_generated_mazes():
    env = gym.make("soda_bench/TMaze-v0", layouts=["tmaze", "random:seed=1,size=2x3"])
    names = {env.reset(options={"layout": k})[1]["layout"] for k in range(2)}
    assert names == {"tmaze", "random-s1-2x3-l0-c2"}
    expect(
        ConfigError,
        lambda: gym.make("soda_bench/TMaze-v0", layouts=["tmaze", "nowhere"]),
        "layouts[1]",
    )
    expect(ConfigError, lambda: gym.make("soda_bench/TMaze-v0", layouts=[]), "non-empty list")


@pytest.mark.parametrize("env_id", [*LADDER_IDS.values(), FAMILY_ID])
def test_the_ladder_and_family_ids_are_registered_and_pass_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped)
    assert gym.spec(env_id).max_episode_steps == 10_000 and env_id.endswith("-v0")


def test_the_family_splits_do_not_share_a_maze():
    train, test = parse_family(FAMILY_TRAIN), parse_family(FAMILY_TEST)
    assert train.last < test.first and len(train) == 200 and len(test) == 100


def test_an_experiment_runs_in_a_generated_maze(tmp_path, cache):
    from experiment_helpers import rows, tiny

    from soda_bench.experiments.running.runner import reproduce

    cfg = tiny(layout="random:seed=1,size=2x3", episodes=3)
    reproduce(cfg, tmp_path, cache_dir=cache, progress=False, outputs=False)
    assert len(rows(tmp_path)) == 2 * 2 * 3


@pytest.mark.slow
def test_a_generated_mazes_a0_route_is_proven_or_bounded():
    from soda_bench.a0_optimum import a0_route

    route = a0_route("random:seed=0,size=2x3")
    assert route.lower_bound <= route.steps and route.steps > 0


def test_the_ladder_runs_every_maze_and_reports_each_rung(tmp_path, cache, monkeypatch):
    from soda_bench.experiments.tracks.mazes import format_ladder_report, ladder_report, run_ladder

    dirs = run_ladder(
        tmp_path, agents=("A0", "A1"), budget_steps=1500, runs=2, mazes=1, rungs=("L1", "L2"),
        progress=False, gng_steps=3000, cache_dir=cache,
    )  # fmt: skip
    assert [d.name for d in dirs] == ["L1-random-s0-2x3-l0-c2", "L2-random-s3-3x4-l0-c2"]
    result = ladder_report(tmp_path, figure=tmp_path / "fig")
    assert [(r["rung"], r["agent"], r["runs"]) for r in result["rows"]] == [
        ("L1", "A0", 2), ("L1", "A1", 2), ("L2", "A0", 2), ("L2", "A1", 2),
    ]  # fmt: skip
    assert (tmp_path / "fig.png").is_file() and "| L2 | 15 | A1 | 1 | 2 |" in format_ladder_report(
        result
    )
    # Published (each maze's store exported), the ladder reads the same.
    from soda_bench.experiments.records import published
    from soda_bench.experiments.records.published import export

    for d in dirs:
        export(d, tmp_path / "published" / d.name)
    assert ladder_report(tmp_path / "published")["rows"] == result["rows"]
    assert (tmp_path / "ladder_report.json").is_file()
    assert not (tmp_path / "published" / "ladder_report.json").exists()  # published: data only
    nested = tmp_path / "published" / "ladder" / dirs[0].name
    export(dirs[0], nested)  # a ladder's mazes in one published folder: named by their path
    assert published.read_manifest(nested).data["name"] == f"ladder/{dirs[0].name}"
    # With routes, each rung's optimal A0 steps (the lattice search's: faked here, minutes a
    # maze) are the mean of its mazes', and the table and the figure say so.
    from types import SimpleNamespace

    from soda_bench import a0_optimum

    fake = {"2x3": (526, 510), "3x4": (1080, 1002)}  # L1's maze, L2's

    def route(lay):
        steps, bound = next(v for k, v in fake.items() if k in lay.name)
        return SimpleNamespace(steps=steps, lower_bound=bound)

    monkeypatch.setattr(a0_optimum, "a0_route", route)
    with_routes = ladder_report(tmp_path, figure=tmp_path / "fig-routes", routes=True)
    assert [(r["rung"], r["a0_steps"], r["a0_lower_bound"]) for r in with_routes["rows"]] == [
        ("L1", 526, 510), ("L1", 526, 510), ("L2", 1080, 1002), ("L2", 1080, 1002),
    ]  # fmt: skip
    assert "| L2 | 15 | 1,080; 1,002 | A1 | 1 | 2 |" in format_ladder_report(with_routes)
    # Another agent's runs of the same mazes, in a directory of their own, join the report;
    # the same agent twice, or another budget, is refused.
    other = tmp_path / "other"
    run_ladder(
        other, agents=("A1A0",), budget_steps=1500, runs=1, mazes=1, rungs=("L1",),
        progress=False, gng_steps=3000, cache_dir=cache,
    )  # fmt: skip
    both = ladder_report([tmp_path, other])
    assert [(r["rung"], r["agent"], r["runs"]) for r in both["rows"]] == [
        ("L1", "A0", 2), ("L1", "A1", 2), ("L1", "A1A0", 1), ("L2", "A0", 2), ("L2", "A1", 2),
    ]  # fmt: skip
    with pytest.raises(ConfigError, match="agent 'A0' has runs of L1-random-s0-2x3-l0-c2 in both"):
        ladder_report([tmp_path, tmp_path])
    cheaper = tmp_path / "cheaper"
    run_ladder(
        cheaper, agents=("A1A0",), budget_steps=900, runs=1, mazes=1, rungs=("L1",),
        progress=False, gng_steps=3000, cache_dir=cache,
    )  # fmt: skip
    with pytest.raises(ConfigError, match="budget of 900 primitive steps, the others 1,500"):
        ladder_report([tmp_path, cheaper])


def test_the_ladders_set_changes_every_mazes_experiment_but_not_what_the_ladder_sets():
    from soda_bench.experiments.tracks.mazes import LADDER_FIELDS, ladder_config

    cfg = ladder_config(
        "random:seed=0,size=2x3", agents=("A1",), budget_steps=9000, runs=3,
        overrides={"gng_restart_every": "1000", "sarsa.alpha": "0.05"},
    )  # fmt: skip
    assert (cfg.gng_restart_every, cfg.sarsa.alpha) == (1000, 0.05)
    assert (cfg.runs_per_gng, cfg.budget_steps, cfg.conditions) == (3, 9000, ("A1",))
    for key in LADDER_FIELDS:
        with pytest.raises(ConfigError, match=f"--set {key}=... is not allowed in the ladder"):
            ladder_config("random:seed=0,size=2x3", agents=("A1",), budget_steps=9000, runs=1,
                          overrides={key: "2"})  # fmt: skip


def test_the_ladder_command_refuses_a_set_of_its_own_fields(tmp_path, capsys):
    from soda_bench.cli import main

    assert main(["ladder", "--out", str(tmp_path), "--set", "runs_per_gng=4"]) == 2
    err = capsys.readouterr().err
    assert "--set runs_per_gng=... is not allowed in the ladder" in err and "--runs" in err
    assert not any(tmp_path.iterdir())  # refused before anything ran


def test_mazes_command_draws_every_ladder_maze(tmp_path):
    from soda_bench.experiments.tracks.mazes import describe_ladder

    result = describe_ladder(tmp_path, size=(120, 160))
    assert len(result["mazes"]) == 16 and len(list(tmp_path.glob("L*.png"))) == 16
    assert "| L4 | `random:seed=3,size=5x6` |" in (tmp_path / "ladder.md").read_text()


def test_the_generalisation_track_keeps_train_and_test_apart(tmp_path):
    pytest.importorskip("stable_baselines3")
    from soda_bench.experiments.tracks.generalize import generalize

    r = generalize(
        tmp_path, agent="a2c", train="random:seed=0..4,size=2x2",
        test="random:seed=100..102,size=2x2", budget_steps=3000, eval_mazes=3, soda_mazes=1,
        soda_budget_steps=2000, gng_steps=3000, gng_restart_every=500, max_episode_steps=200,
    )  # fmt: skip
    assert [e["layout"] for e in r["eval_test"]["episodes"]] == [
        "random-s100-2x2-l0-c2", "random-s101-2x2-l0-c2", "random-s102-2x2-l0-c2",
    ]  # fmt: skip
    assert all(e["layout"].startswith("random-s") for e in r["eval_train"]["episodes"])
    assert 0.0 <= r["eval_test"]["completed"] <= 1.0
    assert r["soda"][0]["episodes"] >= 2000 // 200  # SODA held to the track's episode limit
    text = (tmp_path / "generalize.md").read_text()
    assert (tmp_path / "model.zip").is_file() and "held-out test mazes" in text
    assert "its walk restarted every 500 steps" in text and r["soda_gng_restart_every"] == 500


def test_an_interrupted_generalisation_track_redoes_only_its_unfinished_part(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    from soda_bench.experiments.tracks import generalize as track

    kw = dict(
        agent="a2c", train="random:seed=0..2,size=2x2", test="random:seed=100..101,size=2x2",
        budget_steps=2000, eval_mazes=2, soda_mazes=2, soda_budget_steps=1500, gng_steps=2000,
        max_episode_steps=150,
    )  # fmt: skip
    first = track.generalize(tmp_path, **kw)
    # Interrupted while SODA's second maze ran: its part and the summary were never written.
    (tmp_path / "parts" / "soda-1.json").unlink()
    (tmp_path / "generalize.json").unlink()

    def trains_again(*args, **kwargs):
        raise AssertionError("the SB3 part was finished: it must not train again")

    monkeypatch.setattr(track, "_train_and_evaluate", trains_again)
    again = track.generalize(tmp_path, **kw)
    assert again == first  # the SB3 part kept, SODA's second maze redone to the same row
    with pytest.raises(ValueError, match=r"budget_steps=2000 there, 3000 here.*same arguments"):
        track.generalize(tmp_path, **{**kw, "budget_steps": 3000})


def test_the_tracks_sb3_training_resumes_from_its_checkpoint(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    from soda_bench.errors import StoreError
    from soda_bench.experiments.lineup import sb3 as sb3_module
    from soda_bench.experiments.tracks import generalize as track

    kw = dict(
        agent="a2c", train="random:seed=0..2,size=2x2", test="random:seed=100..101,size=2x2",
        budget_steps=8000, eval_mazes=2, soda_mazes=0, max_episode_steps=150,
    )  # fmt: skip
    monkeypatch.setattr(sb3_module, "CHECKPOINT_EVERY_S", 0.0)  # one at every rollout
    clean = track.generalize(tmp_path / "clean", **kw)
    assert not (tmp_path / "clean" / "parts" / track.SB3_CHECKPOINT).exists()  # done: gone
    learn = sb3_module.learn_recorded

    def dies_after_10_checkpoints(model, budget, *, checkpoint, **rest):
        calls = []

        def sink(*args):
            checkpoint(*args)
            calls.append(1)
            if len(calls) == 10:  # of 31 rollouts (16 robots x 16 steps each)
                raise KeyboardInterrupt  # the machine went away, its checkpoint written

        return learn(model, budget, checkpoint=sink, **rest)

    monkeypatch.setattr(sb3_module, "learn_recorded", dies_after_10_checkpoints)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        track.generalize(out, **kw)
    ckpt = out / "parts" / track.SB3_CHECKPOINT
    assert ckpt.is_file() and not (out / "parts" / "sb3.json").exists()
    monkeypatch.setattr(sb3_module, "learn_recorded", learn)
    kept = ckpt.read_bytes()
    ckpt.write_bytes(b"{not json\n" + kept.split(b"\n", 1)[1])
    with pytest.raises(StoreError, match="sb3-training.ckpt: cannot be read.*delete it"):
        track.generalize(out, **kw)
    ckpt.write_bytes(kept)
    again = track.generalize(out, **kw)
    same = lambda r: {k: v for k, v in r.items() if k != "train_seconds"}
    assert same(again) == same(clean)  # the greedy episodes on train and test mazes too
    from stable_baselines3 import A2C

    a, b = (A2C.load(d / "model.zip").policy.state_dict() for d in (tmp_path / "clean", out))
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)  # the same network


def test_the_generalisation_track_refuses_a_bad_restart_interval_before_training(tmp_path):
    from soda_bench.experiments.tracks.generalize import generalize

    with pytest.raises(ValueError, match="gng_restart_every=-1 is not allowed"):
        generalize(tmp_path, gng_restart_every=-1)
    assert not list(tmp_path.iterdir())  # nothing trained, nothing written
