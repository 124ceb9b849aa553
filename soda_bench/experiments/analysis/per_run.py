"""``soda-bench runs``: every finished run on one line, beside the run of another agent with
the same seeds.

A run's seed is its GNG's and its index's (``1000 * gng + run``), whatever the agent, so the
runs ``A2-g0-r1`` and ``A1-g0-r1`` start from the same GNG, the same episode starts and the
same tie-breaking stream; SODA's learners that begin as A1 (A2, A1A0) play A1's episodes
exactly until their own part begins. Beside each run this prints the reference agent's run of
the same seeds (``--against``, default A1) and the first episode where the two differ, so that
what a learner changes is read run by run, not only through the IQM of ``compare``.

Per run: episodes; the episodes at which a trailing ``window``-episode success rate first
reaches 50% and 90% (the paper's Figure 5 window, 100); over its last 10% of episodes (its
final score, as ``compare``'s), the success rate, the mean and least primitive steps of a
successful episode and its mean decisions. With ``parts``, also where the run's next episode
(replayed from its final checkpoint, as the report's Figure 6) spends its primitive steps:
trajectory-following, hill-climbing, and A2's learned climbing moves.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ConfigError
from ..records.results import open_results
from .learning import first_window_end
from .report import _episodes_by_run, final_block

WINDOW = 100  # the paper's Figure 5 window
# What two directories' runs of one seed must share to be the same runs but for the agent.
# (Not the experiment's seed: a run's id names its GNG seed and index, which fix its seeds, so
# a store of GNG 5 alone, seed=5, holds the same runs g5-r* as the paper design's.)
SAME_SEEDS = (
    "layout", "gng_config", "gng_steps", "gng_restart_every", "episodes",
    "max_episode_steps", "budget_steps", "sarsa", "options",
)  # fmt: skip


def reached_at(success: np.ndarray, level: float, *, window: int = WINDOW) -> int | None:
    """The episode (1-based) that closes the first ``window`` episodes completing at least
    ``level`` of them; None if none does."""
    end = first_window_end(success, window=window, level=level)
    return None if end is None else end + 1


def run_line(a: np.ndarray) -> dict[str, Any]:
    """One run's figures from its (episodes, 3) array of steps, success, decisions."""
    steps, success, decisions = a[:, 0], a[:, 1], a[:, 2]
    k = final_block(len(a))
    won = success[-k:] > 0
    last_steps, last_dec = steps[-k:][won], decisions[-k:][won]
    return {
        "episodes": len(a),
        "at50": reached_at(success, 0.5),
        "at90": reached_at(success, 0.9),
        "final": float(success[-k:].mean()),
        "steps": float(last_steps.mean()) if won.any() else None,
        "least": int(last_steps.min()) if won.any() else None,
        "decisions": float(last_dec.mean()) if won.any() else None,
    }


def _seeds(run_id: str) -> str:
    """``A2-g0-r1`` -> ``g0-r1`` (``dqn-options-g0-r1`` too): what two agents' runs of the
    same seeds share."""
    return "-".join(run_id.rsplit("-", 2)[-2:])


def per_run(
    results: str | Path | Sequence[str | Path],
    *,
    against: str | None = "A1",
    agents: Sequence[str] | None = None,
    parts: bool = False,
) -> dict[str, Any]:
    """Each finished run of each agent in ``results`` (one or more stores or published
    directories), with ``against``'s run of the same seeds where one is there; with
    ``parts``, where each SODA run's next episode spends its steps (module docstring)."""
    dirs = [Path(results)] if isinstance(results, (str, Path)) else [Path(r) for r in results]
    if not dirs:
        raise ConfigError("runs needs at least one results directory")
    series: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    first: tuple[Path, dict[str, Any]] | None = None
    for d in dirs:
        store, cfg = open_results(d)
        with store:
            key = {k: getattr(cfg, k) for k in SAME_SEEDS}
            if first is None:
                first = (d, key)
            diff = [k for k in SAME_SEEDS if key[k] != first[1][k]]
            if diff:
                k = diff[0]
                raise ConfigError(
                    f"results {str(first[0])!r} and {str(d)!r} differ in {k} "
                    f"({first[1][k]!r} vs {key[k]!r}): their runs of one seed are not the "
                    f"same runs but for the agent (they must agree on {', '.join(SAME_SEEDS)})"
                )
            for agent in cfg.conditions:
                got = _episodes_by_run(store, agent, "steps, success, decisions")
                if got:
                    series[(str(d), agent)] = got
    present = sorted({agent for _, agent in series})
    wanted = list(agents) if agents else [a for a in present if a != against]
    unknown = [a for a in wanted if a not in present]
    if unknown:
        raise ConfigError(
            f"no finished runs of {unknown} in the results given; agents with runs: {present}"
        )
    refs = [runs for (_, agent), runs in series.items() if agent == against]
    if len(refs) > 1:
        raise ConfigError(
            f"--against {against!r} has runs in {len(refs)} of the results given; give its "
            "runs from one directory"
        )
    ref = {_seeds(r): a for r, a in (refs[0] if refs else {}).items()}
    ref_where = next((w for (w, agent) in series if agent == against), None)
    # An agent in two directories (two settings of one learner) is listed once from each.
    twice = {a for a in wanted if sum(agent == a for _, agent in series) > 1}
    rows = []
    to_replay: list[tuple[dict[str, Any], tuple[str, str]]] = []  # (cell, its run), with parts
    for (where, agent), runs in series.items():
        if agent not in wanted:
            continue
        for run_id, a in sorted(runs.items()):
            row: dict[str, Any] = {
                "agent": agent,
                "run": f"{run_id} ({where})" if agent in twice else run_id,
                **run_line(a),
            }
            to_replay.append((row, (where, run_id)))
            b = ref.get(_seeds(run_id)) if agent != against else None
            if b is not None:
                row["against"] = run_line(b)
                to_replay.append((row["against"], (str(ref_where), f"{against}-{_seeds(run_id)}")))
                n = min(len(a), len(b))
                differ = np.flatnonzero((a[:n, :2] != b[:n, :2]).any(axis=1))
                row["differs_from"] = int(differ[0]) if len(differ) else None
            rows.append(row)
    if parts:
        replayed = _replayed({run for _, run in to_replay})
        for cell, run in to_replay:
            cell["parts"] = replayed.get(run)
    return {"against": against, "rows": rows}


def _replayed(wanted: set[tuple[str, str]]) -> dict[tuple[str, str], Any]:
    """(directory, run id) -> where the run's next episode spends its steps
    (:func:`~.report.steps_by_part`), for each of ``wanted`` that is a finished SODA run."""
    from ...agents.soda import LEARNERS
    from .report import replay_episode

    out: dict[tuple[str, str], Any] = {}
    for d in sorted({d for d, _ in wanted}):
        store, cfg = open_results(d)
        with store:
            for run in store.runs():
                key = (d, run["run_id"])
                if key in wanted and run["condition"] in LEARNERS and run["finished"]:
                    ep = replay_episode(store, cfg, run)
                    out[key] = None if ep is None else ep["parts"]
    return out


def _parts_cell(p: dict[str, int] | None) -> str:
    if not p:
        return "—"
    return f"{p['trajectory_following']:,} / {p['hill_climbing']:,} / {p['learned_climbing']:,}"


def _cells(r: dict[str, Any]) -> str:
    def n(v: Any) -> str:
        return "—" if v is None else f"{v:,.0f}"

    return (
        f"{n(r['at50'])} / {n(r['at90'])}; {r['final']:.2f}; {n(r['steps'])} "
        f"({n(r['least'])}); {n(r['decisions'])}"
    )


def format_per_run(result: dict[str, Any]) -> str:
    """Markdown: one line a run; each cell "50% / 90%; final success; steps (least);
    decisions"."""
    against = result["against"]
    has_ref = any("against" in r for r in result["rows"])
    parts = any("parts" in r for r in result["rows"])
    head = "| run | episodes | 50% / 90%; final success; steps of a success (least); decisions |"
    rule = "|---|---:|---|"
    if parts:
        head += " next episode: TF / HC / learned |"
        rule += "---:|"
    if has_ref:
        head += f" {against}'s run of the same seeds |" + (" its next episode |" if parts else "")
        head += " first episode that differs |"
        rule += "---|" + ("---:|" if parts else "") + "---:|"
    lines = [
        "Per run: the episodes at which 100 consecutive episodes first complete 50% and 90%; "
        "over the last 10% of episodes, the success rate, the mean (and least) primitive steps "
        "of a successful episode and its mean decisions."
        + (
            " Next episode: the run's episode after its last, replayed from its final "
            "checkpoint: its primitive steps of trajectory-following (TF), hill-climbing (HC: "
            "probes, their reverses and the paper's climbing moves) and A2's learned climbing "
            "moves."
            if parts
            else ""
        ),
        "",
        head,
        rule,
    ]
    for r in result["rows"]:
        line = f"| {r['run']} | {r['episodes']:,} | {_cells(r)} |"
        if parts:
            line += f" {_parts_cell(r.get('parts'))} |"
        if has_ref:
            if "against" in r:
                d = r["differs_from"]
                line += f" {_cells(r['against'])} |"
                if parts:
                    line += f" {_parts_cell(r['against'].get('parts'))} |"
                line += f" {'none' if d is None else d} |"
            else:
                line += " — |" + (" — |" if parts else "") + " — |"
        lines.append(line)
    return "\n".join(lines) + "\n"
