"""published/README.md, the index of every published directory, is current."""

from soda_bench.experiments.records import index


def test_every_published_directory_has_a_purpose_and_a_row():
    assert index.problems() == []


def test_the_index_is_what_the_files_say():
    assert index.INDEX.read_text() == index.render(), (
        "published/README.md is stale: regenerate it with `python -m "
        "soda_bench.experiments.records.index` (export does it; a doc that names a published "
        "directory changes its docs column)"
    )
    assert index.main(["--check"]) == 0


def test_the_index_counts_runs_and_names_the_docs():
    text = index.render()
    assert "| `paper/` | 240 |" in text and "`docs/paper.md`" in text
    assert all(f"## {group}" in text for group, _ in index.GROUPS)
    assert index.group_of("paper-a2-replay") == "SODA's new learners (A2, A1A0)"
    assert index.group_of("no-such-thing") is None
