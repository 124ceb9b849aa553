"""What a SODA agent needs from an environment, and the one metres -> millimetres conversion.

Agents never import MuJoCo: they take any object with this shape. ``soda_bench.envs.scan_env.
ScanEnv`` is the fast one over the simulation core; :class:`GymScanEnv` adapts a Gymnasium env
whose ``info`` carries ``collided`` (and optionally ``pose``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ..protocol import Transition

if TYPE_CHECKING:
    from ..world import Robot

MM_PER_M = 1000.0  # the env speaks metres; the paper's GNG constants are in millimetres


def scan_to_mm(scan: np.ndarray) -> np.ndarray:
    """A scan in metres as the float64 millimetre vector the GNG works on."""
    return np.asarray(scan, dtype=np.float64) * MM_PER_M


class AgentEnv(Protocol):
    """reset/step returning scans (metres), rewards and episode ends."""

    def reset(self, *, seed: int | None = None) -> np.ndarray: ...

    def step(self, action: int) -> Transition: ...


class CompiledEnv(AgentEnv, Protocol):
    """An :class:`AgentEnv` that hands its compiled world to compiled loops (``kernel()``, as
    :class:`~soda_bench.envs.scan_env.ScanEnv` does) and is told the steps they took."""

    steps: int
    max_episode_steps: int

    def kernel(self, *, records_poses: bool = False) -> Robot | None: ...

    def advance(self, steps: int) -> None: ...


class RestartableEnv(AgentEnv, Protocol):
    """An :class:`AgentEnv` that draws free poses and starts episodes there (a restarted
    feature walk)."""

    def random_pose(self, rng: np.random.Generator) -> tuple[float, float, float]: ...

    def reset_to(self, pose: tuple[float, float, float]) -> np.ndarray: ...


class GymScanEnv:
    """Adapts a Gymnasium env with scan observations to :class:`AgentEnv`."""

    def __init__(self, env: Any, *, autoreset: bool = False) -> None:
        """``autoreset``: a step after the episode ended resets the env first (a feature
        walk, which steps on through episode ends as the maze's own walk does)."""
        self.env = env
        self.autoreset = autoreset
        self.pose: Any = None  # from info["pose"], for logging
        self._last: np.ndarray | None = None
        self._ended = False

    def reset(self, *, seed: int | None = None) -> np.ndarray:
        obs, info = self.env.reset(seed=seed)
        self.pose = info.get("pose")
        self._last = np.asarray(obs)
        self._ended = False
        return self._last

    def step(self, action: int) -> Transition:
        if self.autoreset and self._ended:
            self.reset()
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._ended = bool(terminated or truncated)
        self.pose = info.get("pose")
        obs = np.asarray(obs)
        # An env that does not say whether a step collided (not ours): a step whose scan did
        # not change did not move, which is what hill-climbing must know of a probe.
        collided = info.get("collided")
        if collided is None:
            collided = self._last is not None and np.array_equal(obs, self._last)
        self._last = obs
        return Transition(
            obs,
            float(reward),
            bool(terminated),
            bool(truncated),
            bool(collided),
            info.get("pose"),
        )
