"""Figures from stored results (matplotlib, headless)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..agents.interface import MM_PER_M

BEAM_ANGLES_DEG = -89.5 + np.arange(180)  # relative to the heading, right to left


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
) -> Path:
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
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
