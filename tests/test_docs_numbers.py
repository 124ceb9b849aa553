"""The docs' headline numbers, recomputed from published/ with the project's readers: a doc
that disagrees with the data fails here, in CI, instead of being found by a reader (issue 33).
Each check formats the number as the doc prints it and looks for it in the doc's text."""

from pathlib import Path
from statistics import median

import numpy as np
import pytest

from soda_bench.experiments.analysis.compare import final_scores

ROOT = Path(__file__).parent.parent
DOCS = ROOT / "docs"
PUBLISHED = ROOT / "published"


def _doc(name: str) -> str:
    return " ".join((DOCS / name).read_text().split())  # line breaks as spaces


def _means_by_gng(scores: dict[str, np.ndarray]) -> np.ndarray:
    s, g = scores["success"], scores["gng_seed"]
    return np.array([s[g == k].mean() for k in np.unique(g)])


@pytest.fixture(scope="module")
def paper():
    if not (PUBLISHED / "paper" / "manifest.json").is_file():
        pytest.skip("published/paper is not in this checkout")
    return final_scores(PUBLISHED / "paper")


def test_paper_md_final_completion_over_runs_and_over_gngs(paper):
    text = _doc("paper.md")
    for agent in ("A0", "A1"):
        s = paper[agent]["success"]
        runs = f"{s.mean():.3f} ± {s.std(ddof=1) / np.sqrt(len(s)):.3f}"
        per = _means_by_gng(paper[agent])
        gngs = f"{per.mean():.3f} ± {per.std(ddof=1) / np.sqrt(len(per)):.3f}"
        assert runs in text, f"docs/paper.md should give {agent}'s final completion as {runs}"
        assert gngs in text, f"docs/paper.md should give {agent}'s GNG-level figure as {gngs}"


def test_paper_md_a1_over_a0_paired_by_gng(paper):
    d = _means_by_gng(paper["A1"]) - _means_by_gng(paper["A0"])
    paired = f"{d.mean():.3f} ± {d.std(ddof=1) / np.sqrt(len(d)):.3f}"
    text = _doc("paper.md")
    assert paired in text, f"docs/paper.md should give A1 - A0 paired by GNG as {paired}"
    assert f"{int((d > 0).sum())} of the {len(d)} GNGs" in text


def _success_steps(directory: Path, agent: str) -> dict[str, float]:
    """Per run of ``agent``: the mean primitive steps of a success over its last 10% of
    episodes (the figure `soda-bench runs` prints), for runs ending at >= 0.9."""
    from soda_bench.experiments.records.results import open_results

    store, _ = open_results(directory)
    with store:
        rows = store.conn.execute(
            "SELECT run_id, episode, steps, success FROM episodes WHERE condition = ? "
            "ORDER BY run_id, episode",
            (agent,),
        ).fetchall()
    runs: dict[str, list[tuple[int, int]]] = {}
    for run_id, _, steps, success in rows:
        runs.setdefault(run_id, []).append((steps, success))
    out = {}
    for run_id, eps in runs.items():
        last = eps[len(eps) - len(eps) // 10 :]
        wins = [st for st, ok in last if ok]
        if len(wins) >= 0.9 * len(last):
            out[run_id.split("-", 1)[1]] = float(np.mean(wins))
    return out


def test_agent_md_held_out_medians():
    directory = PUBLISHED / "paper-heldout"
    if not (directory / "manifest.json").is_file():
        pytest.skip("published/paper-heldout is not in this checkout")
    a1 = _success_steps(directory, "A1")
    text = _doc("agent.md")
    for agent in ("A2", "A1A0"):
        mine = _success_steps(directory, agent)
        both = sorted(set(mine) & set(a1))
        assert len(both) == 18
        m = _as_printed(median(mine[k] for k in both))
        assert m in text, f"docs/agent.md should give {agent}'s held-out median as {m}"
    m1 = _as_printed(median(a1.values()))
    assert m1 in text, f"docs/agent.md should give A1's held-out median as {m1}"


# The paper-design tries of each learner that docs/agent.md's "Which A2 and A1A0 a name
# gives" chose from, with the section of settings they vary.
NAME_TABLE = {
    "A2": (
        "learned_hc",
        ["paper-a2-probe", "paper-a2-context", "paper-a2-eps0", "paper-a2-settle",
         "paper-a2-replay", "paper-a2-replay-probe", "paper-a2-replay-probe-m4"],
    ),
    "A1A0": ("bootstrap", ["paper-a1a0-shorten", "paper-a1a0-turns3", "paper-a1a0-backoff"]),
}  # fmt: skip


def name_table_row(directory: str, agent: str, section: str) -> str:
    """A row of that table: the settings off the learner's old defaults, the mean final
    success of its runs, how many end at >= 0.9, and their median steps of a success."""
    from soda_bench.experiments.design.config import DEFAULTS_UNHASHED
    from soda_bench.experiments.records.published import read_manifest

    held = read_manifest(PUBLISHED / directory).data["config"][section]
    off = {k: v for k, v in held.items() if DEFAULTS_UNHASHED[section].get(k) != v}
    settings = ", ".join(f"{k}={v}" for k, v in sorted(off.items()))
    s = final_scores(PUBLISHED / directory)[agent]["success"]
    steps = _success_steps(PUBLISHED / directory, agent)
    return (
        f"| `{directory}` | {settings} | {s.mean():.3f} | {len(steps)} of {len(s)} | "
        f"{_as_printed(median(steps.values()))} |"
    )


def test_agent_md_the_table_that_chose_what_a_name_gives():
    text = _doc("agent.md")
    for agent, (section, directories) in NAME_TABLE.items():
        for directory in directories:
            if not (PUBLISHED / directory / "manifest.json").is_file():
                pytest.skip(f"published/{directory} is not in this checkout")
            row = name_table_row(directory, agent, section)
            assert row in text, f"docs/agent.md should have the row {row!r}"


def _as_printed(x: float) -> str:
    """A whole number as the docs print one: rounded half up, thousands set off by a space."""
    return f"{int(x + 0.5):,}".replace(",", " ")


LABELS = {
    "A1": "SODA A1",
    "A0": "SODA A0",
    "ppo": "PPO",
    "dqn-options": "DQN on the options",
    "dqn": "DQN",
    "a2c": "A2C",
}


def _compare(name: str, at_steps: int | None = None) -> dict:
    directory = PUBLISHED / name
    if not (directory / "manifest.json").is_file():
        pytest.skip(f"published/{name} is not in this checkout")
    from soda_bench.experiments.analysis.compare import compare

    return {r["agent"]: r for r in compare(directory, plots=False, at_steps=at_steps)["rows"]}


def _interval(iv, digits=3) -> str:
    return f"[{iv.low:.{digits}f}, {iv.high:.{digits}f}]"


@pytest.mark.parametrize("at_steps", [None, 3_000_000, 6_500_000])
def test_baselines_md_comparison_table(at_steps):
    """docs/baselines.md's results tables (at 13 M, and from the same curves at 3 M and 6.5 M),
    row by row: runs, the IQM and both intervals, how many runs learned and at how many
    steps."""
    text = _doc("baselines.md")
    for agent, r in _compare("comparison", at_steps).items():
        s, g = r["success"], r["success_gng"]
        gng = "= runs" if r["gngs"] == 0 else _interval(g)
        learned = sorted(x for x in r["learned"] if x is not None)
        at = f": {', '.join(f'{x / 1e6:.2f}' for x in learned)} M steps" if learned else ""
        row = (
            f"| {LABELS[agent]} | {r['runs']} | {s.estimate:.3f} {_interval(s)} | {gng} | "
            f"{len(learned)} of {r['runs']}{at} |"
        )
        assert row in text, f"docs/baselines.md should have the row {row!r}"


def test_baselines_md_a1_over_ppo_at_the_smaller_budgets():
    if not (PUBLISHED / "comparison" / "manifest.json").is_file():
        pytest.skip("published/comparison is not in this checkout")
    from soda_bench.experiments.analysis.compare import compare

    text = _doc("baselines.md")
    for n in (3_000_000, 6_500_000):
        pairs = compare(PUBLISHED / "comparison", plots=False, at_steps=n)["pairs"]
        p, g = next((q["p"], q["p_gng"]) for q in pairs if q["y"] == "ppo")
        assert f"{p.estimate:.3f} {_interval(p)}" in text and _interval(g) in text, n


def test_baselines_md_held_out_headline():
    text = _doc("baselines.md")
    rows = _compare("comparison-heldout")
    for agent in ("A1", "A0"):
        s, g = rows[agent]["success"], rows[agent]["success_gng"]
        digits = 2 if agent == "A1" else 3
        est = f"{s.estimate:.{digits}f}"
        ivs = f"[{s.low:.2f}, {s.high:.2f}; {g.low:.2f}, {g.high:.2f}]"
        assert f"{agent} {est} {ivs}" in text, f"docs/baselines.md: {agent} {est} {ivs}"
    for agent in ("A2", "A1A0"):  # "A2 and A1A0 the same"
        assert rows[agent]["success"] == rows["A1"]["success"]
    learned = sorted(x for x in rows["A1"]["learned"] if x is not None)
    by = ", ".join(f"{x / 1e6:.2f}" for x in learned[:-1]) + f" and {learned[-1] / 1e6:.2f} M"
    assert f"{len(learned)} of {rows['A1']['runs']} runs, by {by}" in text


@pytest.fixture(scope="module")
def paper_numbers_of_the_paper():
    """``soda-bench paper``'s numbers of published/paper (its learned A1 routes replayed)."""
    if not (PUBLISHED / "paper" / "manifest.json").is_file():
        pytest.skip("published/paper is not in this checkout")
    from soda_bench.experiments.analysis.paper import paper_numbers

    return paper_numbers(PUBLISHED / "paper")


def test_agent_md_options_that_end_where_they_began(paper_numbers_of_the_paper):
    routes = paper_numbers_of_the_paper["a1_routes"]
    text = " ".join(_doc("agent.md").split())
    median = float(np.median([r["returns"] for r in routes]))
    assert f"the {len(routes)} learned A1 runs' routes hold a median of {median:g}" in text
    many = [r for r in routes if r["returns"] > 5]
    assert f"and {len(many)} hold more than 5" in text
    by_id = {r["run_id"]: r for r in routes}
    for run_id in ("A1-g0-r11", "A1-g9-r6", "A1-g2-r6"):
        r = by_id[run_id]
        assert f"{run_id} {r['returns']} of {r['decisions']}" in text, run_id


def test_paper_md_lead_by_window_with_the_gng_as_the_unit(paper_numbers_of_the_paper):
    lead = paper_numbers_of_the_paper["lead"]
    text = _doc("paper.md")
    n = len(lead)
    assert "20 of 20** (A1 − s.e. > A0 + s.e.;" in text and n == 20
    above_gng = sum(w["above_gng"] for w in lead)
    paired = sum(w["paired_above"] for w in lead)
    assert f"beyond ±1 s.e. in {above_gng} of {n} windows" in text
    assert f"above 0 beyond its s.e. in {paired} of {n}" in text
    dm, de = lead[0]["paired_gng"]
    assert f"(in the first window {dm:+.3f} ± {de:.3f})" in text


def _ladder_rows(*directories: str) -> dict[tuple[str, str], dict]:
    from soda_bench.experiments.tracks.mazes import ladder_report

    dirs = [PUBLISHED / d for d in directories]
    if not all(d.is_dir() for d in dirs):
        pytest.skip(f"{directories} are not in this checkout")
    return {(r["rung"], r["agent"]): r for r in ladder_report(dirs)["rows"]}


def _cell(r: dict) -> str:
    return f"{r['iqm']:.2f} [{r['low']:.2f}, {r['high']:.2f}]"


def test_mazes_md_ladder_at_13m():
    """The 13 M ladder's table: each rung and agent's IQM [CI], mean and runs learned, on the
    rung's own line (one line for both agents where their figures are the same)."""
    rows = _ladder_rows("ladder13")
    lines = (DOCS / "mazes.md").read_text().splitlines()
    for rung in ("L1", "L2", "L3", "L4"):
        a0, a1 = rows[(rung, "A0")], rows[(rung, "A1")]
        start = f"| {rung} | {a0['route_cells']:.0f} | "

        def tail(r: dict, agents: str, runs: str) -> str:
            learned = f"{r['learned']} of {r['runs']}"
            return f"| {agents} | {runs} | {_cell(r)} | {r['mean']:.2f} | {learned} |"

        same = (_cell(a0), a0["mean"], a0["learned"]) == (_cell(a1), a1["mean"], a1["learned"])
        want = (
            [tail(a0, "A0, A1", f"{a0['runs']} each")]
            if same
            else [tail(a0, "A0", str(a0["runs"])), tail(a1, "A1", str(a1["runs"]))]
        )
        for end in want:
            assert any(ln.startswith(start) and ln.endswith(end) for ln in lines), (
                f"docs/mazes.md should have a 13 M row {start}...{end}"
            )


def test_mazes_md_ladder_at_3m_with_ppo():
    """The 3 M ladder's table: A0, A1 and PPO per rung, each 'IQM [CI], learned of runs'."""
    rows = _ladder_rows("ladder3", "ladder3-ppo")
    text = _doc("mazes.md")
    for rung in ("L1", "L2", "L3", "L4"):
        cells = [
            f"{_cell(rows[(rung, a)])}, {rows[(rung, a)]['learned']} of {rows[(rung, a)]['runs']}"
            for a in ("A0", "A1", "ppo")
        ]
        assert " | ".join(cells) + " |" in text, f"docs/mazes.md's 3 M row of {rung}: {cells}"
