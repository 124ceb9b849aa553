"""Training the features: a seeded random walk of uniformly random A0 actions feeds the GNG."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..protocol import NUM_ACTIONS
from .gng import EquilibriumGNG, GNGConfig
from .interface import AgentEnv, scan_to_mm

_CHUNK = 10_000


def initial_units(env: AgentEnv, rng: np.random.Generator) -> np.ndarray:
    """Two starting prototypes (mm): scans at two random free poses when the env offers
    ``random_scans``, else the start scan twice, the second nudged by one walk step."""
    if hasattr(env, "random_scans"):
        return scan_to_mm(env.random_scans(2, rng))
    first = scan_to_mm(env.reset())
    second = scan_to_mm(env.step(int(rng.integers(NUM_ACTIONS))).scan)
    return np.stack([first, second])


def train_gng(
    env: AgentEnv,
    config: GNGConfig,
    *,
    steps: int = 500_000,
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
) -> EquilibriumGNG:
    """One continuous walk of ``steps`` uniformly random A0 actions from the start pose; every
    scan is one GNG input. ``progress(n)`` is called with the number of steps just done."""
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps={steps!r} is not allowed; use an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed={seed!r} is not allowed; use an integer >= 0")
    rng = np.random.default_rng(seed)
    gng = EquilibriumGNG(config, initial_units(env, rng))
    env.reset(seed=seed)
    done = 0
    while done < steps:
        n = min(_CHUNK, steps - done)
        for a in rng.integers(NUM_ACTIONS, size=n).tolist():
            gng.step(scan_to_mm(env.step(a).scan))
        done += n
        if progress is not None:
            progress(n)
    return gng
