"""What a SODA agent needs from an environment, and the one metres -> millimetres conversion.

Agents never import MuJoCo: they take any object with this shape. ``soda_bench.envs.scan_env.
ScanEnv`` is the fast one over the simulation core; :class:`GymScanEnv` adapts a Gymnasium env
whose ``info`` carries ``collided`` (and optionally ``pose``).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from ..protocol import Transition

MM_PER_M = 1000.0  # the env speaks metres; the paper's GNG constants are in millimetres


def scan_to_mm(scan: np.ndarray) -> np.ndarray:
    """A scan in metres as the float64 millimetre vector the GNG works on."""
    return np.asarray(scan, dtype=np.float64) * MM_PER_M


class AgentEnv(Protocol):
    """reset/step returning scans (metres), rewards and episode ends."""

    def reset(self, *, seed: int | None = None) -> np.ndarray: ...

    def step(self, action: int) -> Transition: ...


class GymScanEnv:
    """Adapts a Gymnasium env with scan observations to :class:`AgentEnv`."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.pose: Any = None  # from info["pose"], for logging

    def reset(self, *, seed: int | None = None) -> np.ndarray:
        obs, info = self.env.reset(seed=seed)
        self.pose = info.get("pose")
        return np.asarray(obs)

    def step(self, action: int) -> Transition:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.pose = info.get("pose")
        return Transition(
            np.asarray(obs),
            float(reward),
            bool(terminated),
            bool(truncated),
            bool(info.get("collided", False)),
            info.get("pose"),
        )
