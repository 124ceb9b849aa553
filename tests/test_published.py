"""Published results: export, read as a store, resume from, damage and foreign files."""

import gzip
import json
import shutil
import sqlite3
from pathlib import Path

import pytest
from experiment_helpers import rows, tiny

from soda_bench import atomic
from soda_bench.errors import StoreError
from soda_bench.experiments.analysis.compare import final_scores
from soda_bench.experiments.analysis.report import summary
from soda_bench.experiments.records import published
from soda_bench.experiments.records.check import check
from soda_bench.experiments.records.published import export, file_stem, load, read_manifest
from soda_bench.experiments.records.runs import DB_NAME
from soda_bench.experiments.records.store import EPISODE_COLUMNS, Store, code_version
from soda_bench.experiments.running.runner import reproduce


@pytest.fixture(scope="module")
def whole(tmp_path_factory, cache):
    """The uninterrupted tiny experiment (1 GNG x 2 runs x A0, A1)."""
    out = tmp_path_factory.mktemp("whole")
    reproduce(tiny(), out, cache_dir=cache, progress=False, outputs=False, command="soda-bench x")
    return out


@pytest.fixture(scope="module")
def half(tmp_path_factory, cache):
    """The same experiment with only run 0 of each agent: a published experiment that is not
    complete yet."""
    out = tmp_path_factory.mktemp("half")
    reproduce(tiny(runs_per_gng=1), out, cache_dir=cache, progress=False, outputs=False)
    return out


def _stored(out):
    """Every stored episode, wall time included, and every run's checkpoint."""
    with Store(out / DB_NAME) as s:
        episodes = s.episodes()
        ckpts = dict(s.conn.execute("SELECT run_id, checkpoint FROM runs").fetchall())
        gngs = {n: s.artifact(n) for n in ("gng-0.npz",)}
    return episodes, ckpts, gngs


def _same_episodes(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert {k: v for k, v in x.items() if k != "wall_time"} == {
            k: v for k, v in y.items() if k != "wall_time"
        }
        assert y["wall_time"] == pytest.approx(x["wall_time"], abs=1e-6)  # kept to 1 µs


def test_round_trip_store_to_published_to_store(whole, cache, tmp_path):
    pub = tmp_path / "published" / "tiny"
    result = export(whole, pub)
    assert sorted(result.added) == ["A0-g0-r0", "A0-g0-r1", "A1-g0-r0", "A1-g0-r1"]
    assert result.total == 4 and result.unfinished == 0
    back = tmp_path / "back"
    reproduce(tiny(), back, cache_dir=cache, progress=False, outputs=False, source=pub)
    (ea, ca, ga), (eb, cb, gb) = _stored(whole), _stored(back)
    _same_episodes(ea, eb)
    assert ca == cb and ga == gb  # final checkpoints and GNGs, byte for byte
    with Store(back / DB_NAME) as s:
        assert all(r["finished"] for r in s.runs())
        # Each run names the code that finished it, through the manifest and back.
        assert {r["code"] for r in s.runs()} == {code_version()}
    assert {
        r["code"] for r in json.loads((pub / "manifest.json").read_text())["runs"].values()
    } == {code_version()}
    # Readers see the published directory as they see the store.
    assert final_scores(pub).keys() == final_scores(whole).keys()
    for agent, s in final_scores(whole).items():
        for key, values in s.items():
            assert final_scores(pub)[agent][key] == pytest.approx(values)
    a, b = summary(whole), summary(pub)
    assert a["conditions"] == b["conditions"]
    assert a["learned_a1_episode"] == b["learned_a1_episode"]  # replayed from the checkpoint
    assert a["gngs"]["0"]["units"] == b["gngs"]["0"]["units"]
    assert b["command"] == "soda-bench x"


def test_published_files_are_plain_csv_described_by_the_manifest(whole, tmp_path):
    pub = tmp_path / "p"
    export(whole, pub)
    m = json.loads((pub / "manifest.json").read_text())
    assert m["columns"] == list(EPISODE_COLUMNS)
    assert m["config"]["episodes"] == 6 and m["results_version"] == 2
    assert set(m["run_keys"]) == {"A0", "A1"}
    (exp,) = m["exports"]
    assert exp["command"] == "soda-bench x" and exp["versions"]["numpy"]
    assert exp["machine"]["cpus"] >= 1
    entry = m["runs"]["A1-g0-r1"]
    text = gzip.decompress((pub / entry["file"]).read_bytes()).decode()
    lines = text.splitlines()
    assert lines[0] == ",".join(EPISODE_COLUMNS) and len(lines) == 1 + 6
    assert lines[1].startswith("A1-g0-r1,A1,0,1,0,")
    assert sum(int(ln.split(",")[6]) for ln in lines[1:]) == entry["primitive_steps"]
    assert "| `wall_time` |" in (pub / "README.md").read_text()


def test_export_adds_runs_and_never_rewrites_a_published_file(whole, half, tmp_path):
    pub = tmp_path / "p"
    first = export(half, pub)
    assert sorted(first.added) == ["A0-g0-r0", "A1-g0-r0"]
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in (pub / "runs").iterdir()}
    second = export(whole, pub)  # the grown design: runs 0 and 1 of each agent
    assert sorted(second.added) == ["A0-g0-r1", "A1-g0-r1"] and second.already == 2
    for p, (mtime, data) in before.items():
        assert (p.stat().st_mtime_ns, p.read_bytes()) == (mtime, data)
    assert export(whole, pub).added == []  # nothing new: nothing written
    m = read_manifest(pub)
    assert m.config.runs_per_gng == 2 and len(m.data["exports"]) == 2
    assert {r["export"] for r in m.runs.values()} == {0, 1}


def test_published_plus_the_missing_runs_equals_an_uninterrupted_run(whole, half, cache, tmp_path):
    pub = tmp_path / "p"
    export(half, pub)  # runs 0 only
    out = tmp_path / "continued"
    reproduce(tiny(), out, cache_dir=cache, progress=False, outputs=False, source=pub)
    assert rows(out) == rows(whole)  # runs 1 played here, runs 0 copied: episode for episode
    export(out, pub)
    again = tmp_path / "again"
    reproduce(tiny(), again, cache_dir=cache, progress=False, outputs=False, source=pub)
    assert rows(again) == rows(whole)


def test_an_unfinished_run_in_the_store_is_replaced_by_the_published_one(whole, cache, tmp_path):
    pub = tmp_path / "p"
    export(whole, pub)
    out = tmp_path / "partial"
    reproduce(tiny(), out, cache_dir=cache, progress=False, outputs=False)
    with sqlite3.connect(out / DB_NAME) as c:  # run A1-g0-r0 cut after 2 of its 6 episodes
        c.execute("DELETE FROM episodes WHERE run_id = 'A1-g0-r0' AND episode >= 2")
        c.execute(
            "UPDATE runs SET episodes_done = 2, finished = NULL, checkpoint = NULL "
            "WHERE run_id = 'A1-g0-r0'"
        )
    reproduce(tiny(), out, cache_dir=cache, progress=False, outputs=False, source=pub)
    assert rows(out) == rows(whole)
    assert check(out).ok


def test_an_interrupted_export_leaves_nothing_half_written(whole, half, tmp_path, monkeypatch):
    pub = tmp_path / "p"
    export(half, pub)
    listed = read_manifest(pub).data
    real = atomic.write_bytes
    calls = []

    def dies_on_the_second_run_file(path, data):
        calls.append(path)
        if len(calls) == 2:  # after one new run file: the process is killed here
            with atomic.atomic_path(path) as tmp:
                tmp.write_bytes(data[: len(data) // 2])
                raise KeyboardInterrupt
        real(path, data)

    monkeypatch.setattr(published.atomic, "write_bytes", dies_on_the_second_run_file)
    with pytest.raises(KeyboardInterrupt):
        export(whole, pub)
    monkeypatch.undo()
    assert read_manifest(pub).data == listed  # the manifest is as before: nothing new listed
    assert not [p for p in pub.rglob(".*") if p.name != ".lock"]  # no half-written file
    result = check(pub)
    assert result.ok and result.runs == result.finished == 2  # the half design, whole
    assert result.unlisted == []  # the run file written before the interrupt is removed
    store, _ = load(pub)  # readers read what the manifest lists
    with store:
        assert store.conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] == 2 * 6
    again = export(whole, pub)
    assert sorted(again.added) == ["A0-g0-r1", "A1-g0-r1"]
    clean = tmp_path / "clean"
    export(half, clean)
    export(whole, clean)
    got, want = read_manifest(pub).runs, read_manifest(clean).runs
    assert {k: v["sha256"] for k, v in got.items()} == {k: v["sha256"] for k, v in want.items()}
    assert check(pub).unlisted == []


def _damage(pub, what):
    m = json.loads((pub / "manifest.json").read_text())
    run = pub / m["runs"]["A1-g0-r0"]["file"]
    if what == "truncated run file":
        run.write_bytes(run.read_bytes()[:40])
        return run
    if what == "foreign run file":
        run.write_bytes(gzip.compress(b"a,b,c\n1,2,3\n"))
        return run
    if what == "missing run file":
        run.unlink()
        return run
    if what == "damaged checkpoint":
        ck = pub / m["runs"]["A1-g0-r0"]["checkpoint"]
        ck.write_bytes(b"not a checkpoint")
        return ck
    if what == "damaged GNG":
        g = pub / m["gngs"]["0"]["file"]
        g.write_bytes(g.read_bytes()[:100])
        return g
    if what == "manifest not JSON":
        (pub / "manifest.json").write_text('{"format": ')
        return pub / "manifest.json"
    if what == "foreign manifest":
        (pub / "manifest.json").write_text(json.dumps({"name": "something else"}))
        return pub / "manifest.json"
    if what == "newer format":
        m["format_version"] = 99
        (pub / "manifest.json").write_text(json.dumps(m))
        return pub / "manifest.json"
    raise AssertionError(what)


DAMAGE = [
    ("truncated run file", "is damaged or not the file the manifest lists"),
    ("foreign run file", "is damaged or not the file the manifest lists"),
    ("missing run file", "is missing: the manifest lists it"),
    ("damaged checkpoint", "is damaged or not the file the manifest lists"),
    ("damaged GNG", "is damaged or not the file the manifest lists"),
    ("manifest not JSON", "is damaged or not a published-results manifest"),
    ("foreign manifest", "is not a soda_bench published-results manifest"),
    ("newer format", "has format version 99"),
]


@pytest.mark.parametrize(("what", "message"), DAMAGE, ids=[d[0] for d in DAMAGE])
def test_a_damaged_or_foreign_file_gets_one_line_naming_it(whole, tmp_path, capsys, what, message):
    from soda_bench.cli import main

    pub = tmp_path / "p"
    export(whole, pub)
    bad = _damage(pub, what)
    for argv in (
        ["report", "--results", str(pub), "--no-video"],
        ["compare", "--results", str(pub)],
    ):
        assert main([*argv, "--out", str(tmp_path / "o")] if argv[0] == "report" else argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert str(bad) in err and message in err, err
    assert main(["check", "--results", str(pub)]) == 1
    assert message in capsys.readouterr().out


def test_a_hand_edited_file_with_a_matching_hash_is_checked_row_by_row(whole, tmp_path):
    pub = tmp_path / "p"
    export(whole, pub)
    m = json.loads((pub / "manifest.json").read_text())
    entry = m["runs"]["A0-g0-r1"]
    lines = gzip.decompress((pub / entry["file"]).read_bytes()).decode().splitlines()
    lines[3] = lines[3].replace(",0,1,", ",0,yes,", 1) if ",0,1," in lines[3] else lines[3] + "x"
    blob = gzip.compress(("\n".join(lines) + "\n").encode())
    (pub / entry["file"]).write_bytes(blob)
    entry["sha256"] = published._sha256(blob)  # as a careless tool would
    (pub / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(StoreError, match="A0-g0-r1"):
        load(pub)


def test_a_different_config_is_refused_naming_the_fields(whole, cache, tmp_path):
    pub = tmp_path / "p"
    export(whole, pub)
    with pytest.raises(StoreError, match=r"differ in episodes: 6 vs 7 \(published value first\)"):
        reproduce(tiny(episodes=7), tmp_path / "o", cache_dir=cache, progress=False, source=pub)
    assert not (tmp_path / "o").exists()  # refused before anything was written
    other = tmp_path / "other"
    reproduce(tiny(max_episode_steps=200), other, cache_dir=cache, progress=False, outputs=False)
    with pytest.raises(StoreError, match="max_episode_steps: 300 vs 200"):
        export(other, pub)
    # A store's own check names the fields too.
    with pytest.raises(StoreError, match="stored vs given, episodes: 6 vs 7"):
        reproduce(tiny(episodes=7), whole, cache_dir=cache, progress=False)


def test_compare_refuses_sources_of_another_budget_naming_it(whole, cache, tmp_path):
    from soda_bench.errors import ConfigError

    pub = tmp_path / "p"
    export(whole, pub)
    other = tmp_path / "budget"
    reproduce(tiny(budget_steps=900), other, cache_dir=cache, progress=False, outputs=False)
    with pytest.raises(ConfigError, match="differ in budget_steps: 0 vs 900"):
        final_scores([pub, other])


def test_compare_at_steps_scores_each_run_on_its_episodes_within_them(whole, cache, tmp_path):
    from soda_bench.errors import ConfigError
    from soda_bench.experiments.analysis.compare import compare
    from soda_bench.experiments.analysis.report import run_scores

    store = Store(whole / DB_NAME, create=False)
    with store:
        steps = [
            s
            for (s,) in store.conn.execute(
                "SELECT steps FROM episodes WHERE run_id = 'A1-g0-r0' ORDER BY episode"
            )
        ]
        cut = sum(steps[:3])  # A1-g0-r0 had finished 3 episodes within its first `cut` steps
        assert run_scores(store, "A1", at_steps=cut)["A1-g0-r0"]["episodes"] == 3
        assert run_scores(store, "A1", at_steps=cut - 1)["A1-g0-r0"]["episodes"] == 2
    rows = {r["agent"]: r for r in compare(whole, plots=False, at_steps=cut)["rows"]}
    assert 0 < rows["A1"]["episodes"] < tiny().episodes
    with pytest.raises(ConfigError, match="at_steps=0 is not allowed"):
        compare(whole, plots=False, at_steps=0)
    budget = tmp_path / "budget"
    reproduce(tiny(budget_steps=900), budget, cache_dir=cache, progress=False, outputs=False)
    with pytest.raises(ConfigError, match="--at-steps 901 is beyond the budget"):
        compare(budget, plots=False, at_steps=901)


def test_cli_export_reproduce_from_and_report_out(whole, cache, tmp_path, capsys):
    from soda_bench.cli import main

    pub = tmp_path / "published" / "tiny"
    assert main(["export", "--results", str(whole), "--to", str(pub)]) == 0
    assert "4 run(s) added" in capsys.readouterr().out
    out = tmp_path / "o"
    argv = ["reproduce", "--from", str(pub), "--out", str(out), "--cache", str(cache), "--quiet"]
    assert main(argv) == 0  # the published experiment, nothing left to run
    assert "4 finished run(s) from" in capsys.readouterr().out
    assert rows(out) == rows(whole)
    assert main([*argv, "--set", "episodes=9"]) == 2
    assert "episodes: 6 vs 9" in capsys.readouterr().err
    rep = tmp_path / "rep"
    assert (
        main(["report", "--results", str(pub), "--out", str(rep), "--figures", "--no-video"]) == 0
    )
    assert (rep / "report.md").is_file() and (
        rep / "figures" / "fig6_learned_episode.png"
    ).is_file()
    assert not (pub / "report.md").exists()
    assert main(["check", "--results", str(pub)]) == 0
    assert "every file the manifest lists is whole" in capsys.readouterr().out
    assert main(["project", "--results", str(pub), "--preset", "quick"]) == 0


def test_export_refuses_what_is_not_a_store_or_not_a_published_directory(whole, tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("mine")
    with pytest.raises(StoreError, match="exists and is not a published directory"):
        export(whole, tmp_path / "full")
    with pytest.raises(StoreError, match="no results store here"):
        export(tmp_path / "nowhere", tmp_path / "p")
    pub = tmp_path / "p"
    export(whole, pub)
    with pytest.raises(StoreError, match="is a published directory; export takes a results"):
        export(pub, tmp_path / "q")


def test_file_stems_are_safe_and_distinct():
    assert file_stem("A1-g0-r3") == "A1-g0-r3"
    odd = ["examples/q.py:QLearning-g0-r0", "examples_q.py_QLearning-g0-r0", "../x-g0-r0"]
    stems = [file_stem(r) for r in odd]
    assert len(set(stems)) == 3
    assert all("/" not in s and ":" not in s and not s.startswith(".") for s in stems)


def test_a_copy_of_a_published_directory_reads_the_same(whole, tmp_path):
    pub = tmp_path / "p"
    export(whole, pub)
    moved = tmp_path / "elsewhere" / "p"
    shutil.copytree(pub, moved)  # as a git clone on another machine has it
    assert final_scores(moved)["A1"]["success"].tolist() == (
        final_scores(pub)["A1"]["success"].tolist()
    )


def test_the_code_of_a_run_is_the_version_and_where_it_has_one_the_commit():
    import re
    import subprocess

    import soda_bench

    checkout = Path(soda_bench.__file__).resolve().parents[1]
    head = subprocess.run(
        ["git", "-C", str(checkout), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    if head:  # the tests run from a checkout: its commit, and whether the package is edited
        assert re.fullmatch(rf"{soda_bench.__version__}\+g{head[:12]}(\.dirty)?", code_version())
    else:
        assert code_version() == soda_bench.__version__


PUBLISHED = Path(__file__).parent.parent / "published"


@pytest.mark.parametrize(
    "directory",
    # A published experiment, or a ladder's published mazes one level down.
    sorted(str(p.parent.relative_to(PUBLISHED)) for p in PUBLISHED.rglob(published.MANIFEST)),
)
def test_every_published_directory_keeps_its_hash_and_run_keys(directory):
    """The published data is checked against configs by these hashes: a new setting of an
    agent must leave them as they were (a new field is left out of the hash at its default)."""
    from soda_bench.experiments.lineup.registry import names_only

    m = published.read_manifest(PUBLISHED / directory)
    with names_only():
        assert m.config.config_hash() == m.data["config_hash"]
        assert {c: m.config.run_key(c) for c in m.data["run_keys"]} == m.data["run_keys"]


def test_every_published_run_records_what_it_spent():
    """steps_spent (primitive steps, unfinished episodes included) is in every published run's
    entry: runs exported before the record got it from `export --refresh` (issue 33)."""
    lacking = [
        f"{mf.parent.relative_to(PUBLISHED)}/{run_id}"
        for mf in sorted(PUBLISHED.rglob(published.MANIFEST))
        for run_id, r in json.loads(mf.read_text())["runs"].items()
        if r.get("steps_spent") is None
    ]
    assert not lacking, f"runs without steps_spent: {lacking[:6]}"


def _retimed(blob: bytes, **meta) -> bytes:
    """A GNG file's bytes with its meta changed (a second training of the same network)."""
    import io

    import numpy as np

    with np.load(io.BytesIO(blob), allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    data["meta"] = np.array(json.dumps({**json.loads(str(data["meta"])), **meta}))
    out = io.BytesIO()
    np.savez(out, **data)
    return out.getvalue()


def test_runs_on_the_same_network_trained_again_join_and_another_network_is_refused(
    whole, half, tmp_path
):
    import io

    import numpy as np

    from soda_bench.experiments.records.runs import same_network

    pub = tmp_path / "p"
    export(half, pub)
    again = tmp_path / "again"
    shutil.copytree(whole, again)
    with Store(again / DB_NAME) as s:
        blob = s.artifact("gng-0.npz")
        retimed = _retimed(blob, train_seconds=99.0)
        assert retimed != blob and same_network(blob, retimed)
        with s.transaction() as c:
            c.execute("UPDATE artifacts SET value = ? WHERE name = 'gng-0.npz'", (retimed,))
    assert sorted(export(again, pub).added) == ["A0-g0-r1", "A1-g0-r1"]
    with np.load(io.BytesIO(blob), allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    data["prototypes"] = data["prototypes"] + 1.0
    other = io.BytesIO()
    np.savez(other, **data)
    assert not same_network(blob, other.getvalue())
    with Store(again / DB_NAME) as s, s.transaction() as c:
        c.execute("UPDATE artifacts SET value = ? WHERE name = 'gng-0.npz'", (other.getvalue(),))
    export(half, tmp_path / "q")
    with pytest.raises(StoreError, match="its GNG of seed 0 differs from the one published"):
        export(again, tmp_path / "q")


def test_check_against_holds_a_rerun_to_the_published_runs(whole, half, cache, tmp_path, capsys):
    from soda_bench.cli import main
    from soda_bench.experiments.records.check import compare

    pub = tmp_path / "pub"
    export(whole, pub)
    same = compare(half, pub)  # the half store: its finished runs are run 0 of each agent
    assert same.ok and same.runs == 2 and same.episodes == 2 * tiny().episodes
    assert main(["check", "--results", str(half), "--against", str(pub)]) == 0
    assert "every compared run is the same" in capsys.readouterr().out

    copy = tmp_path / "edited"
    shutil.copytree(whole, copy)
    with sqlite3.connect(copy / DB_NAME) as c:
        c.execute("UPDATE episodes SET steps = steps + 1 WHERE run_id = 'A1-g0-r1' AND episode = 3")
        c.execute("UPDATE episodes SET wall_time = wall_time + 9")  # time is not compared
    differs = compare(copy, pub)
    assert not differs.ok and list(differs.differ) == ["A1-g0-r1"]
    assert differs.differ["A1-g0-r1"].startswith("episode 3 differs: steps ")
    assert main(["check", "--results", str(copy), "--against", str(pub)]) == 1
    assert "run A1-g0-r1: episode 3 differs" in capsys.readouterr().out

    # Another experiment's runs of the same ids are not the same runs: named, not compared.
    other = tmp_path / "other"
    reproduce(tiny(runs_per_gng=1, episodes=4, max_episode_steps=200), other, cache_dir=cache,
              progress=False, outputs=False)  # fmt: skip
    wrong = compare(other, pub)
    assert not wrong.ok and all("run key" in why for why in wrong.differ.values())


def test_run_keys_of_an_older_rule_are_named_refused_and_refreshed(whole, cache, tmp_path, capsys):
    """A change of what a run key covers (issue 35: a learner's settings left out of the other
    agents' keys) leaves the keys a manifest records stale for runs it does not change: check
    names them, a resume or export refuses with the command, and `export --refresh` rewrites
    the keys alone (no run file), recording the old ones."""
    from soda_bench.cli import main
    from soda_bench.experiments.records.refresh import refresh

    pub = tmp_path / "pub"
    export(whole, pub)
    mf = pub / published.MANIFEST
    data = json.loads(mf.read_text())
    right = dict(data["run_keys"])
    data["run_keys"]["A1"] = "0123456789abcdef"  # the key an older rule gave the same runs
    mf.write_text(json.dumps(data, indent=1))
    files = {p: p.read_bytes() for p in pub.rglob("*") if p.is_file() and p != mf}

    result = check(pub)
    assert not result.ok and "A1's recorded run key 0123456789abcdef is" in result.problems[0]
    with pytest.raises(StoreError, match=r"older rule for A1 .*export --refresh"):
        reproduce(tiny(), tmp_path / "o", cache_dir=cache, progress=False, source=pub)
    assert main(["export", "--refresh", str(pub), "--to", str(pub)]) == 2
    assert "takes no --to" in capsys.readouterr().err
    assert main(["export", "--refresh", str(pub)]) == 0
    assert f"A1's run key 0123456789abcdef -> {right['A1']}" in capsys.readouterr().out
    data = json.loads(mf.read_text())
    assert data["run_keys"] == right
    assert data["refreshes"][-1]["old_run_keys"] == {"A1": "0123456789abcdef"}
    assert {p: p.read_bytes() for p in files} == files  # runs, GNGs, README untouched
    assert check(pub).ok
    assert main(["export", "--refresh", str(pub)]) == 0
    out = capsys.readouterr().out
    assert "its records are current" in out and "README.md rewritten" not in out
    # A README an older soda_bench wrote (here: another text) is written again, the manifest
    # untouched: what export writes now.
    readme = (pub / "README.md").read_text()
    (pub / "README.md").write_text(readme.replace("primitive steps", "steps"))
    before = mf.read_bytes()
    assert main(["export", "--refresh", str(pub)]) == 0
    assert "README.md rewritten" in capsys.readouterr().out
    assert (pub / "README.md").read_text() == readme and mf.read_bytes() == before

    data["config_hash"] = "fedcba9876543210"  # other results: no refresh hides that
    mf.write_text(json.dumps(data, indent=1))
    with pytest.raises(StoreError, match="a refresh rewrites only records"):
        refresh(pub)


def test_refresh_fills_the_steps_spent_a_runs_data_fix(whole, tmp_path):
    """Runs exported before the record lack steps_spent: a SODA run's is its episodes' steps;
    another is filled only from a store whose run is the published one and records it."""
    from soda_bench.experiments.records.refresh import refresh

    pub = tmp_path / "pub"
    export(whole, pub)
    mf = pub / published.MANIFEST
    want = json.loads(mf.read_text())
    data = json.loads(mf.read_text())
    for r in data["runs"].values():
        r["steps_spent"] = None
    mf.write_text(json.dumps(data, indent=1))
    assert check(pub).unspent == sorted(data["runs"])  # named, not a problem
    out = refresh(pub)
    assert set(out.steps_spent) == set(data["runs"]) and not out.unknown
    assert check(pub).unspent == []
    assert all("whole episodes" in how for how in out.steps_spent.values())
    got = json.loads(mf.read_text())
    for k, r in want["runs"].items():
        assert got["runs"][k]["steps_spent"] == r["steps_spent"] == r["primitive_steps"]
    assert "steps_spent_filled" in got["refreshes"][-1]
    # A run its own data do not fix (here: marked as another agent's) comes from a store of
    # the same runs, and not from one whose episodes differ.
    data = json.loads(mf.read_text())
    data["runs"]["A1-g0-r0"]["steps_spent"] = None
    mf.write_text(json.dumps(data, indent=1))
    from soda_bench.experiments.records import refresh as refresh_module

    original = refresh_module._from_own_data
    refresh_module._from_own_data = lambda m, r: None  # as for an options agent's run
    try:
        edited = tmp_path / "edited"
        shutil.copytree(whole, edited)
        with sqlite3.connect(edited / DB_NAME) as c:
            c.execute("UPDATE episodes SET steps = steps + 1 WHERE run_id = 'A1-g0-r0'")
        assert refresh(pub, results=edited).unknown == ["A1-g0-r0"]
        out = refresh(pub, results=whole)
        assert list(out.steps_spent) == ["A1-g0-r0"] and "the store" in out.steps_spent["A1-g0-r0"]
    finally:
        refresh_module._from_own_data = original
    assert (
        json.loads(mf.read_text())["runs"]["A1-g0-r0"]["steps_spent"]
        == (want["runs"]["A1-g0-r0"]["steps_spent"])
    )


@pytest.mark.parametrize(
    ("run_id", "moved"),
    [("A2-g0-r2", "learned_hc"), ("A1A0-g0-r2", "bootstrap")],
)
def test_a_published_run_of_a_learners_old_default_replays_from_its_manifest(run_id, moved):
    """`soda-a2` and `soda-a1a0` now run their measured best (replay + finish=probe;
    shorten_every=5 + pair_turns=3). published/learners-quick ran them at the old defaults and
    its config holds no value for the fields that moved: read from the manifest it still gives
    the published episodes (the historic defaults fill what a stored config lacks); today's
    defaults give other episodes within the same window."""
    import csv
    from dataclasses import replace

    from soda_bench.experiments.design.config import ExperimentConfig
    from soda_bench.experiments.records.runs import gng_prototypes, restored_agent

    where = PUBLISHED / "learners-quick"
    if not where.is_dir():
        pytest.skip("the published directories are not in this checkout (an installed wheel)")
    m = read_manifest(where)
    assert moved not in m.data["config"] or "policy" not in m.data["config"][moved]
    r = m.runs[run_id]
    with gzip.open(where / r["file"], "rt") as f:
        want = [(int(x["steps"]), float(x["return"])) for x in csv.DictReader(f)][:160]
    prototypes = gng_prototypes(
        (where / m.data["gngs"][str(r["gng_seed"])]["file"]).read_bytes(), name="gng",
        store_path=where,
    )  # fmt: skip

    def play(cfg):
        agent = restored_agent(
            cfg, run_id=run_id, condition=r["condition"], seed=r["run_seed"],
            prototypes=prototypes, checkpoint=None,
        )  # fmt: skip
        return [(s.steps, s.return_) for s in (agent.run_episode()[0] for _ in want)]

    assert play(m.config) == want
    today = replace(m.config, **{moved: getattr(ExperimentConfig(), moved)})
    assert play(today) != want


@pytest.mark.parametrize(
    ("directory", "section"),
    [("paper-a2-replay-probe", "learned_hc"), ("paper-a1a0-turns3", "bootstrap")],
)
def test_the_names_run_the_setting_their_published_best_ran(directory, section):
    """The learner's section at today's defaults is the one the published directory of its
    measured best ran with (docs/agent.md's tables chose it): the same config hash."""
    from dataclasses import replace

    from soda_bench.experiments.design.config import ExperimentConfig
    from soda_bench.experiments.lineup.registry import names_only

    where = PUBLISHED / directory
    if not where.is_dir():
        pytest.skip("the published directories are not in this checkout (an installed wheel)")
    m = read_manifest(where)
    with names_only():
        today = replace(m.config, **{section: getattr(ExperimentConfig(), section)})
        assert today.config_hash() == m.data["config_hash"]


def test_runs_of_another_release_of_the_baselines_join_only_where_their_agents_agree():
    """published/comparison holds PPO runs of release 1 (the hand-tuned entry): runs of the
    newest release, whose PPO entry differs, are refused there, naming it; a directory of SODA
    runs alone takes them, and goes on at the newer release with its own run keys intact."""
    import dataclasses

    from soda_bench.experiments.lineup.registry import names_only
    from soda_bench.experiments.lineup.zoo import BASELINES_RELEASE

    with names_only():
        comparison = read_manifest(PUBLISHED / "comparison")
        assert comparison.config.baselines_release == 1  # stored before the releases
        newest = dataclasses.replace(comparison.config, baselines_release=BASELINES_RELEASE)
        hint = r"release 1, this experiment's of release 2: --set baselines_release=1 runs"
        with pytest.raises(StoreError, match=r"differ in ppo: baselines\.ppo\.batch_size.*" + hint):
            published.check_compatible(comparison, newest, what="this experiment")
        # an agent the experiment does not run, whose entry the newer release changed
        dqn_only = dataclasses.replace(newest, conditions=("dqn",))
        with pytest.raises(StoreError, match=r"differ in ppo: its entry in baselines/.*" + hint):
            published.check_compatible(comparison, dqn_only, what="this experiment")
        published.check_compatible(  # the release it was made with joins
            comparison, dataclasses.replace(newest, baselines_release=1), what="x"
        )
        heldout = read_manifest(PUBLISHED / "comparison-heldout")  # SODA runs alone so far
        with_ppo = dataclasses.replace(
            heldout.config, conditions=("ppo",), baselines_release=BASELINES_RELEASE
        )
        published.check_compatible(heldout, with_ppo, what="a store of PPO runs")
        merged = published._merged(heldout.config, with_ppo)
        assert merged.baselines_release == BASELINES_RELEASE
        assert {a: merged.run_key(a) for a in heldout.data["run_keys"]} == heldout.data["run_keys"]
