"""A published directory as untrusted input: what a clone, a download or a hand edit can put
there, with the SHA-256 made to match where that matters. Each class is refused in one line
naming the file or the manifest field, in seconds and bounded memory, before anything of it
is used (docs/reliability.md, "Published directories")."""

import gzip
import json
import os
import shutil
import signal
import tracemalloc

import pytest
from experiment_helpers import tiny

from soda_bench.errors import StoreError
from soda_bench.experiments.records import published
from soda_bench.experiments.records.published import export, load
from soda_bench.experiments.running.runner import reproduce


@pytest.fixture(scope="module")
def source(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("store")
    reproduce(tiny(), out, cache_dir=cache, progress=False, outputs=False)
    pub = tmp_path_factory.mktemp("pub") / "p"
    export(out, pub)
    return pub


@pytest.fixture
def pub(source, tmp_path):
    copy = tmp_path / "p"
    shutil.copytree(source, copy)
    return copy


def _manifest(pub):
    return json.loads((pub / "manifest.json").read_text())


def _write_manifest(pub, m):
    (pub / "manifest.json").write_text(json.dumps(m))


def _rehash(pub, m, run_id, blob, key="file"):
    """Write ``blob`` as run ``run_id``'s file (or checkpoint) with a matching SHA-256."""
    entry = m["runs"][run_id]
    (pub / entry[key]).write_bytes(blob)
    entry["sha256" if key == "file" else "checkpoint_sha256"] = published._sha256(blob)
    _write_manifest(pub, m)


def _refused(pub, match, seconds=20):
    """load() refuses ``pub`` with a StoreError matching ``match``, within ``seconds``."""
    signal.signal(signal.SIGALRM, lambda *_: pytest.fail(f"load() still reading after {seconds} s"))
    signal.alarm(seconds)
    try:
        with pytest.raises(StoreError, match=match) as err:
            load(pub)
    finally:
        signal.alarm(0)
    assert "\n" not in str(err.value)
    return str(err.value)


def test_the_untouched_copy_loads(pub):
    store, _ = load(pub)
    store.close()


# ---------------------------------------------------------------- not regular files inside
def test_a_run_file_that_links_to_dev_zero_is_refused_unread(pub):
    f = pub / _manifest(pub)["runs"]["A1-g0-r0"]["file"]
    f.unlink()
    f.symlink_to("/dev/zero")
    _refused(pub, "is a symbolic link .*regular files only")


def test_a_run_file_that_is_a_fifo_does_not_hang_the_reader(pub):
    f = pub / _manifest(pub)["runs"]["A1-g0-r0"]["file"]
    f.unlink()
    os.mkfifo(f)
    _refused(pub, "is a FIFO", seconds=10)


def test_a_run_file_linking_to_a_copy_of_itself_outside_is_refused(pub, tmp_path):
    f = pub / _manifest(pub)["runs"]["A0-g0-r1"]["file"]
    outside = tmp_path / "elsewhere.csv.gz"
    shutil.move(f, outside)  # the hash still matches: only the link is wrong
    f.symlink_to(outside)
    _refused(pub, "is a symbolic link")


def test_a_runs_folder_linked_outside_is_refused(pub, tmp_path):
    shutil.move(pub / "runs", tmp_path / "runs-elsewhere")
    (pub / "runs").symlink_to(tmp_path / "runs-elsewhere")
    _refused(pub, r"runs: is a symbolic link")


def test_a_manifest_linked_outside_is_refused(pub, tmp_path):
    shutil.move(pub / "manifest.json", tmp_path / "m.json")
    (pub / "manifest.json").symlink_to(tmp_path / "m.json")
    _refused(pub, "manifest.json: is a symbolic link")


@pytest.mark.parametrize("rel", ["/etc/passwd", "../p/runs/x.csv.gz", "runs/a\x00b", "", 7])
def test_a_path_outside_the_directory_or_not_a_path_is_refused(pub, rel):
    m = _manifest(pub)
    m["runs"]["A1-g0-r0"]["file"] = rel
    _write_manifest(pub, m)
    _refused(pub, "manifest.json: is damaged: (run A1-g0-r0 has the path|run 'A1-g0-r0' has no)")


# ---------------------------------------------------------------- bounded reads
def test_an_oversized_manifest_is_refused_before_it_is_read(pub):
    with open(pub / "manifest.json", "r+b") as f:  # sparse: costs no disk
        f.truncate(published.MANIFEST_MAX_BYTES + 1)
    tracemalloc.start()
    try:
        _refused(pub, "more than the .* that the manifest may take")
        assert tracemalloc.get_traced_memory()[1] < 8 * 2**20
    finally:
        tracemalloc.stop()


def test_a_gzip_bomb_with_a_matching_hash_stops_at_what_its_episodes_can_take(pub):
    m = _manifest(pub)
    entry = m["runs"]["A1-g0-r0"]
    header = ",".join(published.EPISODE_COLUMNS) + "\n"
    # Zeros after the header, 500x what the run's rows can take: under its size bound on
    # disk (gzip packs zeros about 1000:1), far over it inflated
    limit = published._run_file_limit("A1-g0-r0", entry["episodes"])
    z = gzip.compress(header.encode() + bytes(500 * limit), compresslevel=9)
    assert len(z) < limit
    _rehash(pub, m, "A1-g0-r0", z)
    tracemalloc.start()
    try:
        _refused(pub, "inflates past .*gzip bomb")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * 2**20, f"{peak / 2**20:.1f} MiB held while refusing a gzip bomb"


def test_a_run_file_larger_than_its_episodes_allow_is_refused_unread(pub):
    m = _manifest(pub)
    f = pub / m["runs"]["A1-g0-r0"]["file"]
    with open(f, "r+b") as fh:
        fh.truncate(10 * 2**20)
    _refused(pub, r"is 10,485,760 bytes, more than the")


# ---------------------------------------------------------------- content beyond the hash
def test_another_runs_checkpoint_with_a_matching_hash_is_refused(pub):
    m = _manifest(pub)
    other = (pub / m["runs"]["A1-g0-r1"]["checkpoint"]).read_bytes()
    _rehash(pub, m, "A1-g0-r0", other, key="checkpoint")
    _refused(pub, "is not run A1-g0-r0's checkpoint: its learner was seeded with another seed")


def test_a_garbage_checkpoint_with_a_matching_hash_is_refused(pub):
    m = _manifest(pub)
    _rehash(pub, m, "A1-g0-r0", b"PK\x03\x04 not an npz", key="checkpoint")
    _refused(pub, "is not a SODA checkpoint")


def _edit_rows(pub, run_id, edit):
    m = _manifest(pub)
    f = pub / m["runs"][run_id]["file"]
    lines = gzip.decompress(f.read_bytes()).decode().splitlines()
    cells = [line.split(",") for line in lines]
    edit(cells)
    _rehash(pub, m, run_id, gzip.compress(("\n".join(map(",".join, cells)) + "\n").encode()))


@pytest.mark.parametrize(
    ("column", "value", "said"),
    [
        ("steps", "-3", "steps -3 is outside"),
        ("steps", "100000", "steps 100000 is outside"),  # past max_episode_steps
        ("collisions", "-1", "collisions -1 is outside"),
        ("return", "5.0", "return 5.0 is outside"),
        ("wall_time", "-0.5", "wall_time -0.5 is outside"),
    ],
)
def test_episode_values_no_episode_of_the_config_can_have_are_refused(pub, column, value, said):
    k = published.EPISODE_COLUMNS.index(column)

    def edit(cells):
        cells[2][k] = value

    _edit_rows(pub, "A0-g0-r0", edit)
    _refused(pub, f"run A0-g0-r0, episode 1: {said}")


def test_rows_of_another_run_under_a_runs_name_are_refused(pub):
    def edit(cells):
        for c in cells[1:]:
            c[3] = "999"  # the run seed of no run of this experiment

    _edit_rows(pub, "A0-g0-r0", edit)
    _refused(pub, "row 2 is not episode 0 of run A0-g0-r0")


def test_a_manifest_whose_config_plays_fewer_episodes_than_its_runs_is_refused(pub):
    m = _manifest(pub)
    m["config"]["episodes"] = 3
    from soda_bench.experiments.design.config import config_from_json

    m["config_hash"] = config_from_json(json.dumps(m["config"])).config_hash()
    _write_manifest(pub, m)
    _refused(pub, "has 6 episodes; its config plays 3")


def test_counts_that_disagree_with_the_episodes_are_refused(pub):
    m = _manifest(pub)
    m["runs"]["A1-g0-r0"]["primitive_steps"] += 1
    _write_manifest(pub, m)
    _refused(pub, "lists primitive_steps")


# ---------------------------------------------------------------- manifest fields
def _set(m, where, value):
    *path, last = where
    node = m
    for k in path:
        node = node[k]
    if value is KeyError:
        del node[last]
    else:
        node[last] = value


FIELDS = [
    (("gngs", "0"), "gng-0.npz", "GNG seed 0 has no valid the whole entry"),
    (("gngs", "0", "file"), KeyError, "GNG seed 0 has no valid file"),
    (("gngs", "0", "file"), "../../x.npz", "GNG seed 0 has the path"),
    (("runs", "A1-g0-r0", "started"), "yesterday", "started is 'yesterday', not a date"),
    (("runs", "A1-g0-r0", "finished"), 17, "finished is 17, not a date"),
    (("runs", "A1-g0-r0", "steps_spent"), -5, "steps_spent is -5, not a whole number"),
    (("runs", "A1-g0-r0", "steps_spent"), "many", "steps_spent is 'many'"),
    (("runs", "A1-g0-r0", "episodes"), True, "has no valid episodes"),
    (("runs", "A1-g0-r0", "agent_seconds"), "slow", "agent_seconds is 'slow'"),
    (("runs", "A1-g0-r0", "checkpoint"), "checkpoints/\x00.npz", "checkpoint has the path"),
    (("exports", 0), "an export", "export 0 is not a record of an export"),
]


@pytest.mark.parametrize(("where", "value", "said"), FIELDS, ids=[str(f[0]) for f in FIELDS])
def test_a_manifest_field_of_the_wrong_type_is_one_line_naming_it(pub, where, value, said):
    m = _manifest(pub)
    _set(m, where, value)
    _write_manifest(pub, m)
    _refused(pub, "manifest.json: is damaged: .*" + said.replace("(", r"\(").replace(")", r"\)"))


def test_the_cli_says_one_line_for_a_hostile_directory(pub, capsys):
    from soda_bench.cli import main

    f = pub / _manifest(pub)["runs"]["A1-g0-r0"]["file"]
    f.unlink()
    f.symlink_to("/dev/zero")
    assert main(["compare", "--results", str(pub)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "is a symbolic link" in err, err


def test_a_gng_file_that_is_not_a_gng_is_refused_even_with_its_hash(pub):
    m = _manifest(pub)
    g = m["gngs"]["0"]
    blob = b"not an npz"
    (pub / g["file"]).write_bytes(blob)
    g["sha256"] = published._sha256(blob)
    _write_manifest(pub, m)
    _refused(pub, "gng-0.npz")


# ---------------------------------------------------------------- nothing writes into one
def _listing(pub):
    return sorted((p.relative_to(pub).as_posix(), p.stat().st_size) for p in pub.rglob("*"))


def test_readers_write_beside_a_published_directory_never_into_it(pub, tmp_path, monkeypatch):
    from soda_bench.cli import main

    before = _listing(pub)
    monkeypatch.chdir(tmp_path)
    assert main(["plot", "--results", str(pub)]) == 0
    assert main(["report", "--results", str(pub), "--no-video"]) == 0
    assert main(["compare", "--results", str(pub)]) == 0
    assert _listing(pub) == before
    made = tmp_path / "reports" / "p"
    assert (made / "report.md").is_file() and (made / "figures" / "fig5_completion.png").is_file()
    assert any((made / "figures").glob("compare_*.png"))


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "--preset", "smoke", "--out", "{pub}/results"],
        ["report", "--results", "{pub}", "--out", "{pub}"],
        ["plot", "--results", "{pub}", "--out", "{pub}/figs"],
        ["compare", "--results", "{pub}", "--figures", "{pub}/figures"],
        ["paper", "--results", "{pub}", "--out", "{pub}"],
    ],
    ids=lambda a: a[0],
)
def test_an_output_inside_a_published_directory_is_refused(pub, capsys, argv):
    from soda_bench.cli import main

    before = _listing(pub)
    assert main([a.format(pub=pub) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "which only `soda-bench export` writes" in err, err
    assert _listing(pub) == before


# ---------------------------------------------------------------- export
@pytest.mark.parametrize("damage", ["missing run file", "swapped GNG"])
def test_export_refuses_to_add_to_a_damaged_directory_naming_the_damage(pub, cache, damage):
    m = _manifest(pub)
    if damage == "missing run file":
        bad = pub / m["runs"]["A0-g0-r1"]["file"]
        bad.unlink()
    else:
        bad = pub / m["gngs"]["0"]["file"]
        bad.write_bytes(bad.read_bytes()[:-8] + b"\0" * 8)
    # a store with the same runs: nothing to add, yet the damage must be named
    store = pub.parent / "store"
    reproduce(tiny(), store, cache_dir=cache, progress=False, outputs=False)
    before = _listing(pub)
    with pytest.raises(StoreError, match=str(bad)):
        export(store, pub)
    assert _listing(pub) == before


def test_an_export_that_fails_writes_nothing(source, cache, tmp_path, monkeypatch):
    store = tmp_path / "store"
    reproduce(tiny(), store, cache_dir=cache, progress=False, outputs=False)
    calls = []
    real = published._csv_bytes

    def fails_on_the_third_run(rows):
        calls.append(1)
        if len(calls) == 3:
            raise OSError("No space left on device")
        return real(rows)

    monkeypatch.setattr(published, "_csv_bytes", fails_on_the_third_run)
    to = tmp_path / "new"
    with pytest.raises(OSError, match="No space"):
        export(store, to)
    assert [p.name for p in to.rglob("*") if p.is_file() and p.name != ".lock"] == []


def test_a_run_file_that_is_a_device_is_refused_unread(pub):
    import stat

    f = pub / _manifest(pub)["runs"]["A1-g0-r0"]["file"]
    f.unlink()
    try:
        os.mknod(f, stat.S_IFCHR | 0o600, os.makedev(1, 5))  # /dev/zero's numbers
    except PermissionError:
        pytest.skip("making a device node needs root")
    _refused(pub, "is a character device")


def test_check_names_a_stray_file_anywhere_in_a_published_directory(pub):
    from soda_bench.experiments.records.check import check

    (pub / "report.md").write_text("drawn into the directory by hand")
    (pub / "figures").mkdir()
    (pub / "figures" / "fig.png").write_bytes(b"png")
    assert check(pub).unlisted == ["figures/fig.png", "report.md"]
