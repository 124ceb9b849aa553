"""Figures from stored results (matplotlib, headless)."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np

from ... import atomic
from ...agents.interface import MM_PER_M
from ...envs.config import BEAM_START_DEG, BEAM_STEP_DEG, NUM_BEAMS

BEAM_ANGLES_DEG = BEAM_START_DEG + BEAM_STEP_DEG * np.arange(NUM_BEAMS)  # right to left


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_prototypes(
    prototypes_mm: np.ndarray,
    out: str | Path,
    *,
    title: str = "GNG prototypes",
    labels: list[str] | None = None,
    pdf: bool = False,
) -> list[Path]:
    """The paper's Figure 3: each prototype drawn as the scan it stands for, the robot at the
    origin facing up. Also used for Figure 7 (the distinctive states of an episode)."""
    plt = _pyplot()
    W = np.asarray(prototypes_mm) / MM_PER_M
    n = len(W)
    cols = min(n, 10)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(1.3 * cols, 1.3 * rows + 0.4), squeeze=False)
    a = np.radians(BEAM_ANGLES_DEG + 90.0)  # heading up
    lim = max(float(W.max()), 1.0)
    for k, ax in enumerate(axes.flat):
        ax.set_axis_off()
        if k >= n:
            continue
        x, y = W[k] * np.cos(a), W[k] * np.sin(a)
        ax.fill(np.r_[0, x, 0], np.r_[0, y, 0], color="#9ecae1", lw=0)
        ax.plot(x, y, color="#08519c", lw=0.8)
        ax.plot([0], [0], marker="^", color="#d62728", ms=4)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-0.1 * lim, lim)
        ax.set_aspect("equal")
        ax.set_title(labels[k] if labels else str(k), fontsize=7, pad=1)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out = Path(out)
    paths = [out, out.with_suffix(".pdf")] if pdf and out.suffix != ".pdf" else [out]
    for p in paths:
        atomic.write_with(p, lambda tmp: fig.savefig(tmp, dpi=110))
    plt.close(fig)
    return paths


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` values (shorter at the start)."""
    x = np.asarray(x, dtype=float)
    c = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def _save(fig: Any, out: Path) -> list[Path]:
    paths = []
    for ext in (".png", ".pdf"):
        p = out.with_suffix(ext)
        atomic.write_with(p, lambda tmp: fig.savefig(tmp, dpi=110))
        paths.append(p)
    return paths


def plot_reward_curves(
    curves: dict[str, list[np.ndarray]], out: Path, *, every: int = 5, window: int = 100
) -> list[Path]:
    """Figure 4: reward per episode of every ``every``-th agent, moving average: A0 above A1,
    then any other agent of the experiment (none drawn if no agent has episodes)."""
    conds = [c for c in ("A0", "A1") if c in curves] + [c for c in curves if c not in ("A0", "A1")]
    if not conds:
        return []
    plt = _pyplot()
    fig, axes = plt.subplots(
        len(conds), 1, figsize=(7, 2.6 * len(conds)), sharex=True, squeeze=False
    )
    for ax, cond in zip(axes[:, 0], conds, strict=True):
        picked = curves[cond][::every]
        for y in picked:
            ax.plot(np.arange(1, len(y) + 1), moving_average(y, window), lw=0.8, alpha=0.8)
        ax.set_ylabel("reward per episode")
        ax.set_title(
            f"{cond}: {len(picked)} of {len(curves[cond])} agents, {window}-episode average",
            fontsize=9,
        )
    axes[-1, 0].set_xlabel("episode")
    fig.tight_layout()
    paths = _save(fig, out)
    plt.close(fig)
    return paths


def plot_completion(
    success: dict[str, np.ndarray],
    out: Path,
    *,
    window: int = 1,
    limit: int = 10_000,
    colors: dict[str, str] | None = None,
) -> list[Path]:
    """Figure 5: fraction of agents completing within the step limit per episode, ±1 SE
    across agents (runs x episodes arrays of 0/1). A line's colour is its agent's
    (:func:`color_of`) unless ``colors`` gives one: lines of one agent in several settings."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for cond in success:
        color = (colors or {}).get(cond) or color_of(cond)
        s = np.asarray(success[cond], dtype=float)
        if window > 1:
            s = np.stack([moving_average(r, window) for r in s])
        mean = s.mean(0)
        se = s.std(0, ddof=1) / np.sqrt(len(s)) if len(s) > 1 else np.zeros_like(mean)
        ep = np.arange(1, s.shape[1] + 1)
        ax.plot(ep, mean, color=color, lw=1.2, label=f"{cond} ({len(s)} agents)")
        ax.fill_between(ep, mean - se, mean + se, color=color, alpha=0.25, lw=0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("episode")
    ax.set_ylabel("fraction completing")
    title = f"Agents completing the task within {limit:,} steps (±1 s.e.)"
    if window > 1:
        title += f", {window}-episode average"
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    paths = _save(fig, out)
    plt.close(fig)
    return paths


def plot_episode_on_maze(
    layout: Any, path: np.ndarray, decisions: np.ndarray, out: Path, *, title: str = ""
) -> list[Path]:
    """Figure 6: a learned A1 episode: triangles at each decision, the A0 path as a line."""
    plt = _pyplot()
    from matplotlib.patches import Circle, Rectangle

    fig, ax = plt.subplots(figsize=(7, 7 * layout.height / layout.width + 0.6))
    for r, c in [(r, c) for r in range(layout.n_rows) for c in range(layout.n_cols)]:
        if not layout.is_free_cell(r, c):
            q = layout.cell_rect(r, c)
            ax.add_patch(Rectangle((q.x0, q.y0), q.x1 - q.x0, q.y1 - q.y0, color="#777"))
    ax.add_patch(Rectangle((0, 0), layout.width, layout.height, fill=False, lw=2, color="#444"))
    ax.add_patch(Circle(layout.goal, layout.goal_radius, color="#2ca02c", alpha=0.4))
    ax.plot(path[:, 0], path[:, 1], color="#1f77b4", lw=0.8)
    for k, (x, y, th) in enumerate(decisions):
        ax.plot([x], [y], marker=(3, 0, np.degrees(th) - 90), ms=11, color="#d62728", ls="none")
        ax.annotate(str(k + 1), (x, y), textcoords="offset points", xytext=(5, 5), fontsize=7)
    ax.set_xlim(-0.1, layout.width + 0.1)
    ax.set_ylim(-0.1, layout.height + 0.1)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    paths = _save(fig, out)
    plt.close(fig)
    return paths


# One colour per agent in every figure (figure 5 and the comparison's curves once drew A1 and
# A0 in each other's colours): SODA's learners and the shipped baselines by name, any other
# agent by a stable hash of its name into the rest of the palette.
AGENT_COLORS = {
    "A1": "#d62728",
    "A0": "#1f77b4",
    "A2": "#2ca02c",
    "A1A0": "#9467bd",
    "ppo": "#ff7f0e",
    "dqn": "#8c564b",
    "dqn-options": "#e377c2",
    "a2c": "#7f7f7f",
}
_OTHER_COLORS = ("#bcbd22", "#17becf", "#393b79", "#637939", "#8c6d31", "#843c39")


def color_of(agent: str) -> str:
    """The agent's colour, the same in every figure."""
    if agent in AGENT_COLORS:
        return AGENT_COLORS[agent]
    h = int.from_bytes(hashlib.sha256(agent.encode()).digest()[:4], "big")
    return _OTHER_COLORS[h % len(_OTHER_COLORS)]


def plot_completion_vs_steps(
    runs: dict[str, list[tuple[np.ndarray, np.ndarray]]],
    out: Path,
    *,
    window: int = 10,
    points: int = 200,
) -> list[Path]:
    """Fraction of runs completing against primitive steps spent (for equal-budget
    comparisons): each run's success, averaged over its last ``window`` episodes, read at a
    common grid of primitive steps; mean ± 1 SE across runs."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for agent, rs in runs.items():
        horizon = min(float(steps.sum()) for steps, _ in rs)
        grid = np.linspace(0, horizon, points)
        curves = []
        for steps, success in rs:
            ends = np.cumsum(steps)
            smooth = moving_average(success, window)
            i = np.searchsorted(ends, grid, side="right") - 1  # last episode ended by then
            curves.append(np.where(i >= 0, smooth[np.maximum(i, 0)], 0.0))
        c = np.array(curves)
        mean = c.mean(0)
        se = c.std(0, ddof=1) / np.sqrt(len(c)) if len(c) > 1 else np.zeros_like(mean)
        color = color_of(agent)
        ax.plot(
            grid,
            mean,
            color=color,
            lw=1.2,
            label=f"{agent} ({len(c)} run{'' if len(c) == 1 else 's'})",
        )
        ax.fill_between(grid, mean - se, mean + se, color=color, alpha=0.2, lw=0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("primitive steps")
    ax.set_ylabel("fraction completing")
    ax.set_title(
        f"Completion against primitive steps ({window}-episode average, ±1 s.e.)", fontsize=9
    )
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    paths = _save(fig, out)
    plt.close(fig)
    return paths


def solution_steps(steps: np.ndarray, success: np.ndarray, *, window: int) -> np.ndarray:
    """At each episode, the mean primitive steps of the run's last ``window`` successful
    episodes up to it (NaN before its first success)."""
    won = np.flatnonzero(np.asarray(success) > 0)
    out = np.full(len(steps), np.nan)
    if not len(won):
        return out
    s = np.asarray(steps, dtype=float)[won]
    cs = np.concatenate([[0.0], np.cumsum(s)])
    upto = np.arange(1, len(s) + 1)
    lo = np.maximum(0, upto - window)
    mean = (cs[1:] - cs[lo]) / (upto - lo)
    at = np.searchsorted(won, np.arange(len(steps)), side="right") - 1  # its last success
    return np.where(at >= 0, mean[np.maximum(at, 0)], out)


def plot_solution_steps(
    runs: dict[str, list[tuple[np.ndarray, np.ndarray]]],
    out: Path,
    *,
    window: int = 25,
    optimum: int | None = None,
    max_lines: int = 12,
) -> list[Path]:
    """Primitive steps of a successful episode against episodes: for each run, the mean over
    its last ``window`` successful episodes, read at every episode from its first success on
    (``runs``: each run's (steps, success) per episode). An agent of at most ``max_lines``
    runs is drawn run by run (a median would hide the runs that learn among those that do
    not); more, as the median and quartiles over the runs that have succeeded by then.
    ``optimum``: the shortest route, drawn as a line."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for agent, rs in runs.items():
        n = max(len(steps) for steps, _ in rs)
        c = np.full((len(rs), n), np.nan)
        for i, (steps, success) in enumerate(rs):
            c[i, : len(steps)] = solution_steps(steps, success, window=window)
        won_any = int((~np.isnan(c)).any(1).sum())
        if not won_any:
            continue
        color = color_of(agent)
        label = f"{agent} ({won_any} of {len(rs)} runs succeed)"
        x = np.arange(1, n + 1)
        if len(rs) <= max_lines:
            for i, row in enumerate(c):
                ax.plot(x, row, color=color, lw=0.9, alpha=0.8, label=None if i else label)
            continue
        ok = (~np.isnan(c)).any(0)
        with np.errstate(all="ignore"):
            q1, med, q3 = np.nanpercentile(c[:, ok], [25, 50, 75], axis=0)
        ax.plot(x[ok], med, color=color, lw=1.2, label=label)
        ax.fill_between(x[ok], q1, q3, color=color, alpha=0.2, lw=0)
    if optimum is not None:
        ax.axhline(optimum, color="#444", ls="--", lw=0.8, label=f"A0 optimum ({optimum} steps)")
    ax.set_yscale("log")
    ax.set_xlabel("episode")
    ax.set_ylabel("primitive steps of a success")
    ax.set_title(
        f"Steps of a successful episode (mean of a run's last {window} successes)", fontsize=9
    )
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=3, fontsize=7, frameon=False)
    fig.tight_layout()
    paths = _save(fig, out)
    plt.close(fig)
    return paths
