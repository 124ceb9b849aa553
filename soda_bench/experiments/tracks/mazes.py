"""``soda-bench mazes``: the difficulty ladder described and drawn (``docs/mazes.md``).

For every maze of every rung: a top-down picture through the env's own renderer, its graph
(free cells, junctions, dead ends, the route's cells and junctions) and, with ``routes``, its
A0 route from the exact lattice search (proven optimal, or bounded below).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ... import atomic
from ...errors import ConfigError


def describe_ladder(
    out: str | Path, *, routes: bool = False, size: tuple[int, int] = (360, 480)
) -> dict[str, Any]:
    """Pictures under ``out/`` (``L1-s0.png`` ...), and ``out/ladder.json`` and
    ``out/ladder.md`` with every maze's numbers."""
    import gymnasium as gym
    import imageio.v3 as iio

    from ...envs.generate import LADDER, describe_maze, ladder_layouts
    from ...envs.loading import load_layout

    out = Path(out)
    rows = []
    for rung in LADDER:
        for spec in ladder_layouts(rung):
            lay = load_layout(spec)
            env = gym.make(
                "soda_bench/TMaze-v0",
                layout=spec,
                render_mode="rgb_array",
                render_beams=False,
                render_size=size,
            )
            env.reset(seed=0)
            picture = out / f"{rung}-{lay.name}.png"
            frame = env.render()
            env.close()

            def png(tmp: Path, f: Any = frame) -> None:
                iio.imwrite(tmp, f, extension=".png")

            atomic.write_with(picture, png)
            row: dict[str, Any] = {
                "rung": rung,
                "spec": spec,
                "name": lay.name,
                "picture": picture.name,
                "metres": [lay.width, lay.height],
                **describe_maze(lay),
            }
            if routes:
                from ...a0_optimum import a0_route

                r = a0_route(lay)
                row.update(a0_steps=r.steps, a0_lower_bound=r.lower_bound, a0_proven=r.proven)
            rows.append(row)
    atomic.write_text(out / "ladder.json", json.dumps(rows, indent=1))
    atomic.write_text(out / "ladder.md", format_ladder(rows))
    return {"mazes": rows}


def format_ladder(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| rung | maze | size (m) | free cells | junctions | dead ends | route cells | "
        "junctions on the route | A0 route (steps) |",
        "|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        if "a0_steps" in r:
            route = (
                f"{r['a0_steps']} (optimal)"
                if r["a0_proven"]
                else f"{r['a0_steps']} (≥ {r['a0_lower_bound']})"
            )
        else:
            route = "—"
        lines.append(
            f"| {r['rung']} | `{r['spec']}` | {r['metres'][0]:g} × {r['metres'][1]:g} | "
            f"{r['free_cells']} | {r['junctions']} | {r['dead_ends']} | {r['path_cells']} | "
            f"{r['junctions_on_path']} | {route} |"
        )
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- the ladder measured
# The fields a ladder experiment sets itself, and the option of `soda-bench ladder` that sets
# each (a --set of one of them is refused, naming it).
LADDER_FIELDS = {
    "name": "none: every ladder experiment is named 'ladder'",
    "layout": "--rungs and --mazes (each maze is its own experiment)",
    "n_gngs": "none: one GNG a maze, from its own walk",
    "runs_per_gng": "--runs",
    "budget_steps": "--budget-steps",
    "conditions": "--agents",
}


def ladder_config(
    spec: str,
    *,
    agents: tuple[str, ...],
    budget_steps: int,
    runs: int,
    gng_steps: int = 500_000,
    overrides: dict[str, Any] | None = None,
) -> Any:
    """The experiment of one ladder maze: one GNG (its own walk in that maze), ``runs`` runs of
    each agent, every run held to ``budget_steps`` primitive steps; ``overrides`` (``--set``:
    ``gng_restart_every=1000``, ``sarsa.alpha=0.05``, ...) change any other field."""
    from ..design.config import PRESETS, with_overrides

    extra = dict(overrides or {})
    for key in extra:
        if key in LADDER_FIELDS:
            raise ConfigError(
                f"--set {key}=... is not allowed in the ladder, which sets {key} itself; use "
                f"{LADDER_FIELDS[key]}"
            )
    fields = {
        "name": "ladder",
        "layout": spec,
        "n_gngs": "1",
        "gng_steps": str(gng_steps),
        "runs_per_gng": str(runs),
        "episodes": "100000",
        "budget_steps": str(budget_steps),
        "conditions": ",".join(agents),
        "video_frames": "0",
    }
    return with_overrides(PRESETS["quick"], {**fields, **extra})


def run_ladder(
    out: str | Path,
    *,
    agents: tuple[str, ...] = ("A0", "A1", "ppo"),
    budget_steps: int = 5_000_000,
    runs: int = 2,
    mazes: int = 2,
    rungs: tuple[str, ...] | None = None,
    workers: int = 0,
    progress: bool = True,
    gng_steps: int = 500_000,
    cache_dir: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> list[Path]:
    """Every maze's experiment (the first ``mazes`` of each rung) into ``out/RUNG-MAZE/``, each
    a results store that resumes; returns the directories. ``overrides``: as
    :func:`ladder_config`'s, for every maze."""
    from dataclasses import replace

    from ...envs.generate import LADDER, ladder_layouts
    from ...envs.loading import load_layout
    from ..running.runner import reproduce

    dirs = []
    for rung in rungs or tuple(LADDER):
        for spec in ladder_layouts(rung)[:mazes]:
            cfg = replace(
                ladder_config(
                    spec,
                    agents=agents,
                    budget_steps=budget_steps,
                    runs=runs,
                    gng_steps=gng_steps,
                    overrides=overrides,
                ),
                workers=workers,
            )
            d = Path(out) / f"{rung}-{load_layout(spec).name}"
            reproduce(cfg, d, progress=progress, outputs=False, cache_dir=cache_dir)
            dirs.append(d)
    return dirs


def ladder_report(
    out: str | Path | Sequence[str | Path],
    *,
    figure: str | Path | None = None,
    seed: int = 0,
    routes: bool = False,
) -> dict[str, Any]:
    """Per rung and agent, the runs of every maze measured under ``out`` (a ladder's
    directory: its mazes' stores or their published directories; or several, e.g. SODA's in
    one and a baseline's in another, the same mazes and budget): the IQM of their final
    success (each run's last 10% of episodes) with a 95% bootstrap interval (runs
    resampled), the runs that learned, the route; and the figure of final success against
    the rung's route length. With ``routes``, each maze's A0 route from the lattice search
    (:func:`~soda_bench.a0_optimum.a0_route`: minutes a maze the first time, cached) gives
    the rung's optimal A0 steps (the mean over its mazes, and of their lower bounds), and the
    figure is drawn against them. The report's JSON goes to the first, unless it is a
    published ladder (its mazes' published directories)."""
    import numpy as np

    from ...envs.generate import describe_maze
    from ..analysis.compare import final_scores
    from ..analysis.learning import learned_at
    from ..analysis.report import _run_series
    from ..analysis.stats import bootstrap_ci, iqm
    from ..records.published import is_published
    from ..records.results import open_results

    outs = [Path(out)] if isinstance(out, (str, Path)) else [Path(o) for o in out]
    if not outs:
        raise ConfigError("the ladder's report needs at least one ladder directory")
    by_rung: dict[str, dict[str, Any]] = {}
    seen: dict[tuple[str, str], Path] = {}  # (maze, agent) -> the directory of its runs
    # Each maze's runs: a store, or its published directory (`export` of each maze's store).
    dirs = [
        p
        for o in outs
        for p in sorted(o.iterdir())
        if (p / "results.sqlite").is_file() or is_published(p)
    ]
    for d in dirs:
        rung = d.name.split("-", 1)[0]
        store, cfg = open_results(d)
        with store:
            series = {a: _run_series(store, a) for a in cfg.conditions}
        scores = final_scores(d)
        r = by_rung.setdefault(rung, {"mazes": [], "routes": [], "a0": [], "agents": {}})
        if r.get("budget_steps", cfg.budget_steps) != cfg.budget_steps:
            raise ConfigError(
                f"ladder runs of {rung} under {str(d)!r} have a budget of {cfg.budget_steps:,} "
                f"primitive steps, the others {r['budget_steps']:,}; a rung's agents are "
                "compared on one budget"
            )
        if cfg.layout not in r["mazes"]:
            maze = cfg_layout(cfg)
            r["mazes"].append(cfg.layout)
            r["routes"].append(describe_maze(maze)["path_cells"])
            if routes:
                from ...a0_optimum import a0_route

                found = a0_route(maze)
                r["a0"].append((found.steps, found.lower_bound))
        r["budget_steps"] = cfg.budget_steps
        for agent, s in scores.items():
            if (cfg.layout, agent) in seen:
                raise ConfigError(
                    f"agent {agent!r} has runs of {d.name} in both "
                    f"{str(seen[cfg.layout, agent])!r} and {str(d)!r}; give each once"
                )
            seen[cfg.layout, agent] = d
            a = r["agents"].setdefault(agent, {"success": [], "learned": 0, "runs": 0})
            a["success"] += s["success"].tolist()
            a["runs"] += len(s["success"])
            a["learned"] += sum(learned_at(st, su) is not None for st, su in series[agent])
    rows = []
    for rung, r in sorted(by_rung.items()):
        for agent, a in r["agents"].items():
            x = np.array(a["success"])
            ci = bootstrap_ci(x, iqm, seed=seed)
            rows.append(
                {
                    "rung": rung,
                    "agent": agent,
                    "mazes": len(r["mazes"]),
                    "runs": a["runs"],
                    "route_cells": float(np.mean(r["routes"])),
                    **_a0_means(r["a0"]),
                    "iqm": ci.estimate,
                    "low": ci.low,
                    "high": ci.high,
                    "mean": float(x.mean()),
                    "learned": a["learned"],
                    "budget_steps": r["budget_steps"],
                }
            )
    result: dict[str, Any] = {"rows": rows}
    if figure is not None and rows:
        result["figure"] = [str(p) for p in _ladder_figure(rows, Path(figure))]
    if not any(is_published(d) for d in dirs if d.parent == outs[0]):
        # Not into a published ladder: its directory holds the published data only.
        atomic.write_text(outs[0] / "ladder_report.json", json.dumps(result, indent=1))
    return result


def _a0_means(found: list[tuple[int, int]]) -> dict[str, float]:
    """A rung's A0 route: the means over its mazes of the route found and its lower bound."""
    if not found:
        return {}
    steps, bounds = zip(*found, strict=True)
    return {"a0_steps": float(sum(steps) / len(steps)), "a0_lower_bound": sum(bounds) / len(bounds)}


def cfg_layout(cfg: Any) -> Any:
    from ...envs.loading import load_layout

    return load_layout(cfg.layout)


def format_ladder_report(result: dict[str, Any]) -> str:
    a0 = any("a0_steps" in r for r in result["rows"])
    lines = [
        "| rung | route (cells) | "
        + ("A0 route (steps; lower bound) | " if a0 else "")
        + "agent | mazes | runs | IQM final success [95% CI] | mean | runs learned |",
        "|---|---:|" + ("---:|" if a0 else "") + "---|---:|---:|---|---:|---:|",
    ]
    for r in result["rows"]:
        steps = f"{r['a0_steps']:,.0f}; {r['a0_lower_bound']:,.0f} | " if a0 else ""
        lines.append(
            f"| {r['rung']} | {r['route_cells']:.0f} | {steps}{r['agent']} | {r['mazes']} | "
            f"{r['runs']} | {r['iqm']:.2f} [{r['low']:.2f}, {r['high']:.2f}] | {r['mean']:.2f} | "
            f"{r['learned']} of {r['runs']} |"
        )
    return "\n".join(lines) + "\n"


def _ladder_figure(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    from ..analysis import figures

    plt = figures._pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    for agent in agents:
        rs = [r for r in rows if r["agent"] == agent]
        # The rung's A0 optimum where it was searched, else the route's cells (2 m each).
        x = [r.get("a0_steps", r["route_cells"] * 2.0) for r in rs]
        y = [r["iqm"] for r in rs]
        err = [[r["iqm"] - r["low"] for r in rs], [r["high"] - r["iqm"] for r in rs]]
        ax.errorbar(x, y, yerr=err, fmt="o-", capsize=4, color=figures.color_of(agent), label=agent)
        for r, xi, yi in zip(rs, x, y, strict=True):
            ax.annotate(r["rung"], (xi, yi), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel(
        "A0 route found, start to goal (primitive steps; mean of the rung's mazes' best)"
        if all("a0_steps" in r for r in rows)
        else "route length, start to goal (m, cell path)"
    )
    ax.set_ylabel("IQM final success (95% CI)")
    ax.set_ylim(-0.05, 1.05)
    budget = rows[0]["budget_steps"]
    ax.set_title(f"The ladder: completion at {budget / 1e6:g} M primitive steps a run", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths = figures._save(fig, out)
    plt.close(fig)
    return paths
