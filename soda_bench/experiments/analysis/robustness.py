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
shapes a run but the challenge and the agents), and no two may be one level.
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


def _mean_se(groups: dict[Any, list[float]]) -> tuple[float, float, int]:
    """The mean over groups of each group's mean, its s.e. over the groups, their count."""
    means = [float(np.mean(v)) for v in groups.values() if v]
    if not means:
        return math.nan, math.nan, 0
    se = float(np.std(means, ddof=1) / math.sqrt(len(means))) if len(means) > 1 else math.nan
    return float(np.mean(means)), se, len(means)


def robustness(results: Sequence[str | Path]) -> dict[str, Any]:
    """Per level (in the challenge's order) and agent: each metric's (mean, s.e., units)."""
    if not results:
        raise ConfigError("robustness needs at least one results directory, one a level")
    rows: dict[str, dict[str, dict[str, tuple[float, float, int]]]] = {}
    units: dict[str, str] = {}
    first: tuple[str, dict[str, Any]] | None = None
    for path in results:
        store, cfg = open_results(path)
        with store:
            level = cfg.challenge.describe()
            # One experiment at several levels: everything that shapes a run but the level
            # and which agents ran (a directory may hold some of them).
            key = cfg.hashed_fields()
            for k in ("challenge", "conditions", "hyperparams", "baselines"):
                key.pop(k, None)
            if first is None:
                first = (str(path), key)
            elif key != first[1]:
                what = [k for k in key if key[k] != first[1][k]]
                raise ConfigError(
                    f"results {first[0]!r} and {str(path)!r} differ in {', '.join(what)}; a "
                    "robustness figure compares levels of one experiment"
                )
            if level in rows:
                raise ConfigError(
                    f"two results directories are the level {level!r} ({str(path)!r} is the "
                    "second); give one directory a level"
                )
            gng_of = {r["run_id"]: r["gng_seed"] for r in store.runs()}
            rows[level] = {}
            for agent in cfg.conditions:
                runs = run_scores(store, agent)
                if not runs:
                    continue
                by_gng = uses_gng(agent)
                units[agent] = "GNGs" if by_gng else "runs"
                groups: dict[str, dict[Any, list[float]]] = {m: {} for m, _ in METRICS}
                for run_id, r in runs.items():
                    g = gng_of[run_id] if by_gng else run_id
                    groups["completion"].setdefault(g, []).append(r["success"])
                    steps = groups["steps"].setdefault(g, [])
                    if not math.isnan(r["steps_success_last"]):
                        steps.append(r["steps_success_last"])
                rows[level][agent] = {m: _mean_se(groups[m]) for m, _ in METRICS}
    order = list(LEVELS)
    levels = sorted(rows, key=lambda lv: order.index(lv) if lv in order else len(order))
    agents = sorted({a for r in rows.values() for a in r})
    return {"levels": levels, "agents": agents, "units": units, "rows": rows}


def format_robustness(result: dict[str, Any]) -> str:
    """The figure's numbers as a markdown table: a row per agent and level."""
    lines = [
        "| agent | level | final completion ± s.e. | primitive steps a success ± s.e. | unit |",
        "|---|---|---:|---:|---|",
    ]
    for agent in result["agents"]:
        for level in result["levels"]:
            r = result["rows"][level].get(agent)
            if r is None:
                continue
            (c, cse, n), (s, sse, ns) = r["completion"], r["steps"]
            steps = "—" if not ns else f"{s:,.0f} ± {sse:,.0f}" if ns > 1 else f"{s:,.0f}"
            comp = f"{c:.3f} ± {cse:.3f}" if n > 1 else f"{c:.3f}"
            lines.append(f"| {agent} | {level} | {comp} | {steps} | {n} {result['units'][agent]} |")
    return "\n".join(lines)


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
            ax.errorbar(x + shift, y, yerr=np.nan_to_num(e), marker="o", capsize=3, label=agent)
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
