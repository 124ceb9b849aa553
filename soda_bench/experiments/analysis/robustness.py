"""The robustness figure (docs/robustness.md): each agent's final completion, and the primitive
steps of its successful episodes, against the challenge's level, ±1 s.e. with the GNG as the
unit.

    soda-bench robustness --results published/challenge-quick-none \\
        --results published/challenge-quick-easy ... --out reports/robustness

Each results directory is one level (read from its config, never from its name); the levels
are drawn in the challenge's order (``none``, ``easy``, ``medium``, ``hard``, then the physics
levels and any spec of its own). A run's final completion is its success rate over its last 10%
of episodes (as ``compare``'s), its steps a success the mean primitive steps of the successful
episodes among them (none: not counted). An agent's value at a level is the mean over its GNGs
of each GNG's mean over its runs, with the s.e. over the GNGs (an agent without GNGs, an SB3
baseline: its runs are the unit). The directories must be one experiment (every field that
shapes a run but the challenge, which agents ran and how many runs), and no agent may have
runs from two directories of one level. A level's agents may come from several directories
(the exact world's runs are often published one agent a directory), and a larger design may
stand beside a smaller one: every directory is read on the runs they all have, the GNG seeds
common to all and the run indices below the smallest ``runs_per_gng`` (a run's seeds follow
from its GNG seed and run index, so these are the same seeds at every level; an agent without
a GNG, an SB3 baseline, keeps all its runs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ... import atomic
from ...envs.challenge import LEVELS
from ...errors import ConfigError
from ..records.published import refuse_published_output
from ..records.results import open_results
from ..records.store import check_writable_dir
from . import figures
from .compare import uses_gng
from .report import run_scores

METRICS = (("completion", "final completion"), ("steps", "primitive steps a success"))
# Each unit's mean of a run column (the figure's two, then the table's decisions an episode
# over the last 10%), and the table's episodes a run took to a success rate of 0.5 and of 0.9
# over 25 consecutive episodes: the median over the runs, a run that never got there counting
# as beyond its last episode (so the median is monotone in the level a run must reach).
MEANS = {"completion": "success", "steps": "steps_success_last", "decisions": "decisions_last"}
EPISODES_TO = (("to_50", "episodes_to_50"), ("to_90", "episodes_to_90"))


def _mean_se(groups: dict[Any, list[float]]) -> tuple[float, float, int]:
    """The mean over groups of each group's mean, its s.e. over the groups, their count."""
    means = [float(np.mean(v)) for v in groups.values() if v]
    if not means:
        return math.nan, math.nan, 0
    se = float(np.std(means, ddof=1) / math.sqrt(len(means))) if len(means) > 1 else math.nan
    return float(np.mean(means)), se, len(means)


# Fields that may differ between the directories: the level, which agents ran (with their
# baselines' settings), and the design's size (read on the runs all have). The agents' own
# settings are hashed only where their agent ran: compared where both directories have them.
_UNCOMPARED = ("challenge", "conditions", "hyperparams", "baselines", "n_gngs", "runs_per_gng")
_AGENT_SETTINGS = ("learned_hc", "bootstrap")


def robustness(results: Sequence[str | Path]) -> dict[str, Any]:
    """Per level (in the challenge's order) and agent: each metric's (mean, s.e., units)."""
    if not results:
        raise ConfigError("robustness needs at least one results directory, one a level")
    # Each directory read once: (path, config, level, its runs' records, each agent's scores)
    sources: list[tuple[str, Any, str, list[dict[str, Any]], dict[str, dict[str, Any]]]] = []
    first: tuple[str, dict[str, Any]] | None = None
    for path in results:
        store, cfg = open_results(path)
        with store:
            records = store.runs()
            scores = {agent: run_scores(store, agent) for agent in cfg.conditions}
        key = cfg.hashed_fields()
        for k in _UNCOMPARED:
            key.pop(k, None)
        if first is None:
            first = (str(path), key)
        what = [
            k
            for k in sorted(set(key) | set(first[1]))
            if key.get(k) != first[1].get(k)
            and not (k in _AGENT_SETTINGS and (key.get(k) is None or first[1].get(k) is None))
        ]
        if what:
            raise ConfigError(
                f"results {first[0]!r} and {str(path)!r} differ in {', '.join(what)}; a "
                "robustness figure compares levels of one experiment"
            )
        sources.append((str(path), cfg, cfg.challenge.describe(), records, scores))
    # The runs every directory of GNG agents has: the GNG seeds all planned, the run indices
    # all planned. An agent without a GNG (an SB3 baseline) keeps all its runs: the unit.
    of_gngs = [src for src in sources if any(uses_gng(a) for a in src[1].conditions)] or sources
    gngs = set.intersection(*({r["gng_seed"] for r in src[3]} for src in of_gngs))
    runs_per_gng = min(src[1].runs_per_gng for src in of_gngs)
    rows: dict[str, dict[str, dict[str, tuple[float, float, int]]]] = {}
    units: dict[str, str] = {}
    where: dict[tuple[str, str], str] = {}
    for path, cfg, level, records, scores in sources:
        gng_of = {r["run_id"]: r["gng_seed"] for r in records}
        common = {
            r["run_id"] for r in records if r["gng_seed"] in gngs and r["run_index"] < runs_per_gng
        }
        level_rows = rows.setdefault(level, {})
        for agent in cfg.conditions:
            by_gng = uses_gng(agent)
            runs = {k: v for k, v in scores[agent].items() if k in common or not by_gng}
            if not runs:
                continue
            if (level, agent) in where:
                raise ConfigError(
                    f"agent {agent!r} has runs at the level {level!r} in both "
                    f"{where[level, agent]!r} and {path!r}; give each agent one directory a level"
                )
            where[level, agent] = path
            units[agent] = "GNGs" if by_gng else "runs"
            # Per metric, each unit's values (a value that is NaN, no success or never
            # reached, is left out: its unit may then have none).
            groups: dict[str, dict[Any, list[float]]] = {m: {} for m in MEANS}
            for run_id, r in runs.items():
                g = gng_of[run_id] if by_gng else run_id
                for metric, column in MEANS.items():
                    values = groups[metric].setdefault(g, [])
                    if not math.isnan(r[column]):
                        values.append(r[column])
            level_rows[agent] = {m: _mean_se(groups[m]) for m in MEANS}
            for metric, column in EPISODES_TO:  # (median, runs that got there, runs)
                reached = [r[column] for r in runs.values()]
                median = float(np.median([math.inf if math.isnan(v) else v for v in reached]))
                got = sum(not math.isnan(v) for v in reached)
                level_rows[agent][metric] = (median, float(got), len(reached))
    order = list(LEVELS)
    levels = sorted(rows, key=lambda lv: order.index(lv) if lv in order else len(order))
    agents = sorted({a for r in rows.values() for a in r})
    design = {"gng_seeds": sorted(gngs), "runs_per_gng": runs_per_gng}
    return {
        "levels": levels,
        "agents": agents,
        "units": units,
        "rows": rows,
        "design": design,
        "sources": {f"{agent} at {level}": path for (level, agent), path in where.items()},
    }


def format_robustness(result: dict[str, Any]) -> str:
    """The figure's numbers and the table's further columns as a markdown table: a row per agent
    and level; episodes to a success rate: the median over the runs ("—" where half or more
    never got there) and how many got there."""
    lines = [
        "| agent | level | final completion ± s.e. | primitive steps a success ± s.e. | "
        "decisions an episode | episodes to 0.5 (runs there) | episodes to 0.9 (runs there) | "
        "unit |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for agent in result["agents"]:
        for level in result["levels"]:
            r = result["rows"][level].get(agent)
            if r is None:
                continue
            (c, cse, n) = r["completion"]
            comp = f"{c:.3f} ± {cse:.3f}" if n > 1 else f"{c:.3f}"
            cells = [comp, _cell(r["steps"]), _cell(r["decisions"])]
            for metric, _ in EPISODES_TO:
                median, got, of = r[metric]
                shown = "—" if math.isinf(median) else f"{median:,.0f}"
                cells.append(f"{shown} ({got:.0f} of {of})")
            lines.append(
                f"| {agent} | {level} | {' | '.join(cells)} | {n} {result['units'][agent]} |"
            )
    design = result.get("design")
    if design:
        seeds, k = design["gng_seeds"], design["runs_per_gng"]
        gngs = _span(seeds)
        lines.append(
            f"\nOn the runs every directory has: GNG seeds {gngs} × runs 0–{k - 1} of each."
            if k > 1
            else f"\nOn the runs every directory has: GNG seeds {gngs}, run 0 of each."
        )
    return "\n".join(lines)


def _cell(value: tuple[float, float, int], *, digits: int = 0) -> str:
    """ "mean ± s.e." (the s.e. where there are two units or more), "—" where none."""
    mean, se, units = value
    if not units:
        return "—"
    return f"{mean:,.{digits}f} ± {se:,.{digits}f}" if units > 1 else f"{mean:,.{digits}f}"


def _span(seeds: list[int]) -> str:
    """ "0–9" for consecutive seeds, else the list."""
    if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def plot_robustness(result: dict[str, Any], out: Path) -> list[Path]:
    """The figure: one panel a metric, a line per agent across the levels, ±1 s.e. bars."""
    plt = figures._pyplot()
    levels = result["levels"]
    fig, axes = plt.subplots(1, len(METRICS), figsize=(11, 4.2))
    x = np.arange(len(levels))
    for ax, (metric, label) in zip(axes, METRICS, strict=True):
        for k, agent in enumerate(result["agents"]):
            vals = [result["rows"][lv].get(agent, {}).get(metric) for lv in levels]
            y = np.array([math.nan if v is None else v[0] for v in vals])
            e = np.array([math.nan if v is None else v[1] for v in vals])
            shift = (k - (len(result["agents"]) - 1) / 2) * 0.04  # bars side by side
            ax.errorbar(
                x + shift,
                y,
                yerr=np.nan_to_num(e),
                marker="o",
                capsize=3,
                label=agent,
                color=figures.color_of(agent),
            )
        ax.set_xticks(x, levels)
        ax.set_xlabel("challenge level")
        ax.set_ylabel(label)
        if metric == "completion":
            ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle("Robustness: each agent against the challenge's level (±1 s.e., GNG as the unit)")
    fig.tight_layout()
    paths = figures._save(fig, out)
    plt.close(fig)
    return paths


def write_robustness(
    results: Sequence[str | Path], out: str | Path
) -> tuple[dict[str, Any], list[Path]]:
    """:func:`robustness` of ``results``, its figure and table written to ``out``."""
    refuse_published_output(out, what="--out")
    out = Path(out)
    check_writable_dir(out, what="robustness output directory")
    result = robustness(results)
    paths = plot_robustness(result, out / "robustness")
    table = out / "robustness.md"
    atomic.write_text(table, format_robustness(result) + "\n")
    return result, [*paths, table]
