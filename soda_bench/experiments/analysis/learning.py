"""When a run has learned: the primitive steps it spent before its success rate held.

``soda-bench compare`` prints it per run; a comparison's budget is chosen from it
(``docs/baselines.md``): a budget by which most runs of SODA A1 have learned compares the
methods, not how fast each starts.
"""

from __future__ import annotations

import numpy as np

WINDOW = 25  # consecutive episodes whose success rate counts
LEVEL = 0.9  # the success rate that counts as learned


def first_window_end(success: np.ndarray, *, window: int, level: float) -> int | None:
    """The index of the last episode of the first ``window`` consecutive episodes whose
    success rate is at least ``level``; None if no such window exists."""
    success = np.asarray(success, dtype=float)
    if len(success) < window:
        return None
    rate = np.convolve(success, np.ones(window), mode="valid") / window
    hits = np.flatnonzero(rate >= level - 1e-12)  # 0.9 of 25 is 22.5/25: no rounding luck
    return int(hits[0]) + window - 1 if len(hits) else None


def learned_at(
    steps: np.ndarray, success: np.ndarray, *, window: int = WINDOW, level: float = LEVEL
) -> float | None:
    """The primitive steps a run had spent (``steps``: each episode's, in order) by the end of
    the first ``window`` consecutive episodes whose success rate is at least ``level``; None
    if no such window exists."""
    end = first_window_end(success, window=window, level=level)
    return None if end is None else float(np.cumsum(steps)[end])
