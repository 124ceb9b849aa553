"""The agent-facing face of the core: scans in, rewards and ends out, no Gymnasium overhead.

SODA agents depend only on the small protocol this class implements (``reset``, ``step``,
``random_scans``; see :mod:`soda_bench.agents.interface`). ``pose`` and the coverage record are
for logging and statistics; agents never decide on them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..protocol import Transition
from ..world import Robot
from .config import MAX_EPISODE_STEPS, MazeConfig, config_from, is_integer
from .core import MazeSim
from .layouts import describe

COVERAGE_BIN = 0.1  # m: the bins in which a walk's coverage of the free area is counted


class ScanEnv:
    """Episodes of :class:`MazeSim` with a step limit; observations are scans in metres.

    Args:
        config: the maze task (defaults to the paper's T-maze).
        max_episode_steps: steps after which ``truncated`` is set.
        track_coverage: record which ``COVERAGE_BIN`` bins the robot centre visits.
    """

    def __init__(
        self,
        config: MazeConfig | None = None,
        *,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        track_coverage: bool = False,
        **config_kwargs: Any,
    ) -> None:
        if config is None:
            config = config_from("ScanEnv", config_kwargs, also=("config", "max_episode_steps"))
        elif config_kwargs:
            raise ConfigError(
                f"ScanEnv got both a MazeConfig and the field {describe(next(iter(config_kwargs)))}"
                "; pass either a MazeConfig or its fields, not both"
            )
        elif not isinstance(config, MazeConfig):
            raise ConfigError(f"config={describe(config)} is not allowed; use a MazeConfig or None")
        if not is_integer(max_episode_steps) or max_episode_steps < 1:
            raise ConfigError(
                f"max_episode_steps={describe(max_episode_steps)} is not allowed; use an "
                "integer >= 1"
            )
        max_episode_steps = int(max_episode_steps)
        self.config = config
        self.sim = MazeSim(config)
        self.max_episode_steps = max_episode_steps
        self.steps = 0
        self._rng = np.random.default_rng()
        self._track = track_coverage
        self.visited: set[tuple[int, int]] = set()
        self.entered_goal = False
        if track_coverage:
            self._record()

    @property
    def layout(self):
        return self.config.maze

    @property
    def pose(self) -> tuple[float, float, float]:
        return self.sim.pose

    def reset(self, *, seed: int | None = None) -> np.ndarray:
        if seed is not None:
            if not is_integer(seed) or seed < 0:
                raise ConfigError(
                    f"seed={describe(seed)} is not allowed; use None or an integer >= 0"
                )
            self._rng = np.random.default_rng(int(seed))
        self.steps = 0
        scan = self.sim.reset(self._rng).copy()
        if self._track:
            self._record()
        return scan

    def carry_state(self) -> dict[str, Any] | None:
        """What the env carries between episodes, for an agent's checkpoint (a random walk's
        robot: :meth:`~soda_bench.envs.core.MazeSim.carry_state`); None when nothing."""
        return self.sim.carry_state()

    def load_carry_state(self, state: dict[str, Any] | None) -> None:
        self.sim.load_carry_state(state)

    def reset_to(self, pose: tuple[float, float, float]) -> np.ndarray:
        """A new episode at ``pose`` (x, y, heading) instead of the start: for a feature walk
        restarted across the maze; the pose must be collision-free."""
        x, y, th = (float(v) for v in pose)
        if self.sim.collides_at(x, y, th):
            raise ConfigError(f"pose {pose!r} is not allowed: the robot would touch a wall there")
        self.steps = 0
        scan = self.sim.reset_to(x, y, th).copy()
        if self._track:
            self._record()
        return scan

    def random_pose(self, rng: np.random.Generator) -> tuple[float, float, float]:
        """A uniformly random collision-free pose in the start's connected free region."""
        layout, radius = self.layout, self.sim.robot_radius
        while True:
            x, y, th = layout.sample_free_pose(rng, robot_radius=radius)
            if layout.cell_of(x, y) in layout.start_region:
                return x, y, th

    def step(self, action: int) -> Transition:
        result = self.sim.step(action)
        self.steps += 1
        if self._track:
            self._record()
        return Transition(
            self.sim.ranges.copy(),
            result.reward,
            result.success,
            self.steps >= self.max_episode_steps,
            result.collided,
            self.sim.pose,
        )

    def kernel(self, *, records_poses: bool = False) -> Robot | None:
        """The compiled world this env steps through, with views of its buffers, for compiled
        agent loops; None when the env steps otherwise (physics, ``scan="mujoco"``, continuous
        actions). A loop that stepped it reports its steps through :meth:`advance`.

        With ``track_coverage`` the env must see every pose, so it hands the world only to a
        loop that says (``records_poses=True``) it passes the robot centre of each of its steps
        to :meth:`record_poses`.
        """
        if self._track and not records_poses:
            return None
        return self.sim.robot()

    def advance(self, steps: int) -> None:
        """Account for ``steps`` primitive steps a compiled loop took on :meth:`kernel`."""
        self.steps += steps
        self.sim.advance_clock(steps)

    def random_scans(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Scans (n, 180) at uniformly random collision-free poses; the robot does not move."""
        radius = self.sim.robot_radius
        poses = [self.layout.sample_free_pose(rng, robot_radius=radius) for _ in range(n)]
        return np.stack([self.sim.scan_at(*p) for p in poses])

    def _record(self) -> None:
        x, y, _ = self.sim.pose
        self.visited.add((math.floor(x / COVERAGE_BIN), math.floor(y / COVERAGE_BIN)))
        if not self.entered_goal and self.sim.is_success:
            self.entered_goal = True

    def record_poses(self, xs: np.ndarray, ys: np.ndarray) -> None:
        """Add the robot centres (metres) of steps a compiled loop took on :meth:`kernel` to
        the coverage record, as :meth:`step` would have one by one; nothing without
        ``track_coverage``."""
        if not self._track:
            return
        xs = np.asarray(xs, dtype=np.float64)
        ys = np.asarray(ys, dtype=np.float64)
        # The same bins as _record: x / 0.1 is the same division, floor the same floor.
        bins = np.stack([np.floor(xs / COVERAGE_BIN), np.floor(ys / COVERAGE_BIN)], 1)
        self.visited.update(map(tuple, np.unique(bins, axis=0).astype(np.int64).tolist()))
        if not self.entered_goal:
            # np.hypot may differ from math.hypot in the last bit: take every pose near or in
            # the goal as a candidate and decide with the sim's own test, first to last.
            gx, gy = self.layout.goal
            near = np.hypot(xs - gx, ys - gy) <= self.sim.success_radius * (1.0 + 1e-9)
            for i in np.flatnonzero(near).tolist():
                if self.sim.within_goal(float(xs[i]), float(ys[i])):
                    self.entered_goal = True
                    break

    def coverage(self) -> dict[str, Any]:
        """The fraction of the reachable free area (in ``COVERAGE_BIN`` bins) visited so far,
        and whether the robot entered the goal region."""
        reachable = self.layout.reachable_bins(
            robot_radius=self.sim.robot_radius, bin_size=COVERAGE_BIN
        )
        return {
            "coverage": len(self.visited & reachable) / len(reachable),
            "bins_visited": len(self.visited),
            "bins_reachable": len(reachable),
            "entered_goal": self.entered_goal,
        }
