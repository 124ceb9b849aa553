"""The maze as a dm-control task: a Physics with named readers and a navigation Task.

Shaped like ``dm_control.suite``: ``load(domain_name, task_name, task_kwargs,
environment_kwargs)`` with one domain per shipped layout and the task ``navigate``::

    from soda_bench import dmc
    env = dmc.load("tmaze", "navigate", task_kwargs={"random": 0})
    ts = env.reset()
    ts = env.step(0)            # A0: 0 forward, 1 backward, 2 left, 3 right

Both this and the Gymnasium env step the same :class:`~soda_bench.envs.core.MazeSim`.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from ..errors import ConfigError
from .config import (
    CONTROL_DT,
    MAX_EPISODE_STEPS,
    NUM_ACTIONS,
    MazeConfig,
    config_from,
    is_integer,
    is_number,
)
from .core import MazeSim, StepResult
from .layouts import builtin_layouts, describe
from .mjcf import build_mjcf, fit_top_camera

TASK_NAMES = ("navigate",)
# control.Environment's options that mean something here. ``n_sub_steps`` does not: one
# control step is one core step, whatever dm-control asks of the Physics.
ENVIRONMENT_KWARGS = ("time_limit", "control_timestep", "flat_observation", "legacy_step")


class MazePhysics(dm_mujoco.Physics):
    """dm-control Physics of a maze: one control step is one core step, whatever ``nstep``."""

    _sim: MazeSim | None = None
    _action: Any = None
    last_result: StepResult | None = None

    @classmethod
    def from_config(cls, config: MazeConfig) -> MazePhysics:
        physics = cls.from_xml_string(build_mjcf(config.maze))
        fit_top_camera(physics.model.ptr, config.maze)
        physics.bind(config)
        return physics

    def bind(self, config: MazeConfig) -> None:
        """Attach the simulation core to this Physics' own model and data."""
        self._config = config
        self._sim = MazeSim(config, model=self.model.ptr, data=self.data.ptr)

    @property
    def sim(self) -> MazeSim:
        if self._sim is None or self._sim.bound_data is not self.data.ptr:
            self.bind(self._config)  # after copy() or unpickling: new data
        return self._sim

    def copy(self, share_model: bool = False) -> MazePhysics:
        new = super().copy(share_model=share_model)
        new._adopt(self._config, self.sim.state(), self._action, self.last_result)
        return new

    def _adopt(self, config: MazeConfig, state: dict, action: Any, last: Any) -> None:
        self._config = config
        self._sim = MazeSim(config, model=self.model.ptr, data=self.data.ptr, reset=False)
        self._sim.restore_state(state)
        self._action, self.last_result = action, last

    def __getstate__(self) -> tuple:
        # dm-control pickles only MjData; the core's lattice pose and config must travel too.
        return (self.data, self._config, self.sim.state(), self._action, self.last_result)

    def __setstate__(self, state: tuple) -> None:
        data, config, sim_state, action, last = state
        super().__setstate__(data)
        self._adopt(config, sim_state, action, last)

    def render(self, *args: Any, **kwargs: Any) -> Any:
        self.sim.sync()
        return super().render(*args, **kwargs)

    @property
    def named(self) -> Any:
        # The analytic caster leaves MjData behind the pose: bring it up to date for readers.
        if self._sim is not None:
            self._sim.sync()
        return super().named

    def set_action(self, action: Any) -> None:
        self._action = self.sim.check_action(action)

    def step(self, nstep: int = 1) -> None:
        # control.Environment asks for control_timestep / timestep substeps; the core's
        # step already covers one 0.1 s control step (with its own substeps in physics mode).
        self.last_result = self.sim.step(self._action)

    # Named readers.
    def ranges(self) -> np.ndarray:
        """float32[180] beam ranges in metres (a copy)."""
        return self.sim.ranges.copy()

    def pose(self) -> np.ndarray:
        """(x, y, heading) in metres and radians."""
        return np.array(self.sim.pose)

    def distance_to_goal(self) -> float:
        return self.sim.distance_to_goal

    def collided(self) -> bool:
        return self.last_result is not None and self.last_result.collided

    def is_success(self) -> bool:
        return self.sim.is_success


class Navigate(base.Task):
    """Drive from the start pose to the goal: -1 a step, -5 a collision, 0 at the goal."""

    def __init__(self, config: MazeConfig, random: int | np.random.RandomState | None = None):
        if not (
            random is None
            or isinstance(random, np.random.RandomState)
            or (is_integer(random) and 0 <= random < 2**32)
        ):
            raise ConfigError(
                f"random={describe(random)} is not allowed; use None, an integer seed in "
                "0..2**32-1 or a numpy RandomState"
            )
        super().__init__(random=random)
        self.config = config
        # Start noise comes from a numpy Generator seeded like Gymnasium's reset(seed=...), so
        # that the same seed gives the same starts through either API.
        if isinstance(random, np.random.RandomState):
            self._rng = np.random.default_rng(random.randint(2**31))
        else:
            self._rng = np.random.default_rng(random)

    def action_spec(self, physics: MazePhysics) -> specs.Array:
        if self.config.action_type == "discrete":
            return specs.DiscreteArray(NUM_ACTIONS, dtype=np.int64, name="action")
        return specs.BoundedArray((2,), np.float64, -1.0, 1.0, name="action")

    def initialize_episode(self, physics: MazePhysics) -> None:
        physics.sim.reset(self._rng)
        physics.last_result = None
        super().initialize_episode(physics)

    def before_step(self, action: Any, physics: MazePhysics) -> None:
        physics.set_action(action)

    def get_observation(self, physics: MazePhysics) -> collections.OrderedDict:
        return collections.OrderedDict(ranges=physics.ranges())

    def get_reward(self, physics: MazePhysics) -> float:
        return physics.last_result.reward

    def get_termination(self, physics: MazePhysics) -> float | None:
        return 0.0 if physics.last_result is not None and physics.last_result.success else None


def _environment_kwargs(given: Any) -> dict[str, Any]:
    """control.Environment's keyword arguments: the task's defaults with ``given`` (checked)
    on top."""
    kwargs: dict[str, Any] = {
        "time_limit": MAX_EPISODE_STEPS * CONTROL_DT,
        "control_timestep": CONTROL_DT,
    }
    if given is None:
        return kwargs
    if not isinstance(given, dict):
        raise ConfigError(
            f"environment_kwargs={describe(given)} is not allowed; use None or a dict of "
            f"{', '.join(ENVIRONMENT_KWARGS)}"
        )
    for key, value in given.items():
        if key not in ENVIRONMENT_KWARGS:
            raise ConfigError(
                f"environment_kwargs key {describe(key)} is not allowed; allowed: "
                f"{', '.join(ENVIRONMENT_KWARGS)}"
            )
        if key == "time_limit" and not (is_number(value) and value > 0):  # NaN fails too
            raise ConfigError(
                f"time_limit={describe(value)} is not allowed; use a number of seconds > 0 "
                "(float('inf') for none; each step is 0.1 s)"
            )
        if key == "control_timestep" and not (
            is_number(value) and math.isclose(value, CONTROL_DT, rel_tol=1e-9)
        ):
            # The core's step is 0.1 s whatever dm-control asks; another value would only
            # make the time limit count wrongly.
            raise ConfigError(
                f"control_timestep={describe(value)} is not allowed; the task's control step "
                f"is {CONTROL_DT} s (use time_limit to shorten episodes)"
            )
        if key in ("flat_observation", "legacy_step") and not isinstance(value, (bool, np.bool_)):
            raise ConfigError(f"{key}={describe(value)} is not allowed; use True or False")
        kwargs[key] = value
    return kwargs


def _navigate_factory(layout: str) -> Callable[..., control.Environment]:
    def make(
        random: int | np.random.RandomState | None = None,
        environment_kwargs: dict[str, Any] | None = None,
        **config: Any,
    ) -> control.Environment:
        if "layout" in config:
            raise ConfigError(
                f"task_kwargs may not set layout: the domain names it (domain {layout!r}); "
                f"use another domain of {sorted(SUITE)}"
            )
        env_kwargs = _environment_kwargs(environment_kwargs)
        cfg = config_from("task_kwargs", config, also=("random",), fixed={"layout": layout})
        task = Navigate(cfg, random=random)
        physics = MazePhysics.from_config(cfg)
        return control.Environment(physics, task, **env_kwargs)

    make.__name__ = f"{layout}_navigate"
    return make


SUITE: dict[str, dict[str, Callable[..., control.Environment]]] = {
    name: {"navigate": _navigate_factory(name)} for name in builtin_layouts()
}
ALL_TASKS: tuple[tuple[str, str], ...] = tuple(
    (domain, task) for domain, tasks in SUITE.items() for task in tasks
)


def load(
    domain_name: str = "tmaze",
    task_name: str = "navigate",
    task_kwargs: dict[str, Any] | None = None,
    environment_kwargs: dict[str, Any] | None = None,
) -> control.Environment:
    """A maze task as a ``dm_control.rl.control.Environment``, like ``dm_control.suite.load``.

    Args:
        domain_name: a shipped layout (``tmaze``, ``plus``, ``l``, ``loop``, ``corridor``).
        task_name: ``navigate``.
        task_kwargs: ``random`` (seed or RandomState) and any MazeConfig field, e.g.
            ``dynamics``, ``action_type``, ``start_position_noise``.
        environment_kwargs: passed to ``control.Environment``: ``time_limit`` in seconds (> 0,
            ``float('inf')`` for none; default 1000 s = 10 000 steps), ``flat_observation``,
            ``legacy_step``; ``control_timestep`` may only be the task's 0.1 s.
    """
    if not (isinstance(domain_name, str) and domain_name in SUITE):
        raise ConfigError(f"unknown domain {describe(domain_name)}; available: {sorted(SUITE)}")
    if not (isinstance(task_name, str) and task_name in SUITE[domain_name]):
        raise ConfigError(
            f"unknown task {describe(task_name)} for domain {domain_name!r}; "
            f"available: {sorted(SUITE[domain_name])}"
        )
    if task_kwargs is not None and not isinstance(task_kwargs, dict):
        raise ConfigError(
            f"task_kwargs={describe(task_kwargs)} is not allowed; use None or a dict of "
            "'random' and MazeConfig fields"
        )
    if task_kwargs is not None and "environment_kwargs" in task_kwargs:
        raise ConfigError(
            "task_kwargs may not hold environment_kwargs; pass load(..., environment_kwargs=...)"
        )
    kwargs = dict(task_kwargs or {})
    if environment_kwargs is not None:
        kwargs["environment_kwargs"] = environment_kwargs
    return SUITE[domain_name][task_name](**kwargs)
