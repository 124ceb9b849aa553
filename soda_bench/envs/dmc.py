"""The maze as a dm-control task: a Physics with named readers and a navigation Task.

Shaped like ``dm_control.suite``: ``load(domain_name, task_name, task_kwargs,
environment_kwargs)`` with one domain per shipped layout and the task ``navigate``::

    from soda_bench import dmc
    env = dmc.load("tmaze", "navigate", task_kwargs={"random": 0})
    ts = env.reset()
    ts = env.step(0)            # A0: 0 forward, 1 backward, 2 left, 3 right

Both this and the Gymnasium env step the same :class:`~soda_bench.envs.core.MazeSim`. As in
``dm_control.suite``'s ``cartpole.py``: the Physics has named readers (``ranges``, ``pose``,
``distance_to_goal``, ``in_goal``, ``collided``), the task computes its observation, reward and
termination from them, and each domain's tasks are a ``containers.TaggedTasks`` (``SUITE``;
``ALL_TASKS``, ``BENCHMARKING``, ``EXTRA`` and ``TASKS_BY_DOMAIN`` list them).
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers
from dm_env import specs

from ..errors import ConfigError
from .challenge import ChallengeSpec
from .config import (
    CONTROL_DT,
    MAX_EPISODE_STEPS,
    NUM_ACTIONS,
    ActionType,
    Drive,
    Dynamics,
    MazeConfig,
    Scan,
    config_from,
    is_integer,
    is_number,
)
from .core import MazeSim, StepResult, reward_for
from .layouts import builtin_layouts, describe
from .mjcf import build_mjcf, fit_top_camera

if TYPE_CHECKING:
    from typing_extensions import Never  # typing's own from Python 3.11

TASK_NAMES = ("navigate",)
# control.Environment's options that mean something here. ``n_sub_steps`` is not one: it would
# repeat an action for n control steps (Physics.step(n)) and pay one step's reward for them all.
ENVIRONMENT_KWARGS = ("time_limit", "control_timestep", "flat_observation", "legacy_step")


class MazePhysics(dm_mujoco.Physics):
    """dm-control Physics of a maze, with named readers of the robot and its scan.

    ``step(nstep)`` applies the action set by :meth:`set_action` for ``nstep`` control steps
    of the core, each 0.1 s of simulated time (in physics mode each is ``physics_substeps``
    MuJoCo steps, taken by the core). One unit of ``nstep`` is one control step, and
    :meth:`timestep` says so: it is 0.1 s in both dynamics modes, so ``control.Environment``'s
    0.1 s control step is ``step(1)``. ``legacy_step`` is not read: the core steps itself.
    """

    _sim: MazeSim | None = None
    _action: Any = None
    _collided: bool = False

    @classmethod
    def from_config(cls, config: MazeConfig) -> MazePhysics:
        xml = build_mjcf(config.maze, drive=config.physics_drive)
        physics: MazePhysics = cls.from_xml_string(xml)
        fit_top_camera(physics.model.ptr, config.maze)
        physics.bind(config)
        return physics

    def bind(self, config: MazeConfig) -> None:
        """Attach the simulation core to this Physics' own model and data."""
        self._config = config
        self._sim = MazeSim(config, model=self.model.ptr, data=self.data.ptr)

    @property
    def config(self) -> MazeConfig:
        return self._config

    @property
    def sim(self) -> MazeSim:
        if self._sim is None or self._sim.bound_data is not self.data.ptr:
            self.bind(self._config)  # after copy() or unpickling: new data
        assert self._sim is not None  # bind() set it
        return self._sim

    def copy(self, share_model: bool = False) -> MazePhysics:
        new: MazePhysics = super().copy(share_model=share_model)
        new._adopt(self._config, self.sim.state(), self._action, self._collided)
        return new

    def _adopt(
        self, config: MazeConfig, state: dict[str, Any], action: Any, collided: bool
    ) -> None:
        self._config = config
        self._sim = MazeSim(config, model=self.model.ptr, data=self.data.ptr, reset=False)
        self._sim.restore_state(state)
        self._action, self._collided = action, collided

    def __getstate__(self) -> tuple[Any, ...]:
        # dm-control pickles only MjData; the core's lattice pose and config must travel too.
        return (self.data, self._config, self.sim.state(), self._action, self._collided)

    def __setstate__(self, state: tuple[Any, ...]) -> None:
        data, config, sim_state, action, collided = state
        if collided is None or isinstance(collided, tuple):  # an older pickle's StepResult
            collided = collided is not None and bool(cast(StepResult, collided).collided)
        super().__setstate__(data)
        self._adopt(config, sim_state, action, collided)

    def render(self, *args: Any, **kwargs: Any) -> Any:
        self.sim.sync()
        return super().render(*args, **kwargs)

    @property
    def named(self) -> Any:
        # The analytic caster leaves MjData behind the pose: bring it up to date for readers.
        if self._sim is not None:
            self._sim.sync()
        return super().named

    def position(self) -> np.ndarray:
        """dm-control's reader of the generalized positions (qpos, a copy), brought up to the
        robot's pose first (the analytic caster leaves MjData behind it)."""
        self.sim.sync()
        qpos: np.ndarray = super().position()
        return qpos

    def reset_robot(self, rng: np.random.Generator | None = None) -> None:
        """Put the robot at an episode's start (:meth:`MazeSim.reset`; noisy with ``rng``),
        clear :meth:`collided` and the held action."""
        self.sim.reset(rng)
        self._action, self._collided = None, False

    def set_action(self, action: Any) -> None:
        """Hold ``action`` (checked: a one-line ConfigError names a bad one) for :meth:`step`."""
        self._action = self.sim.check_action(action)

    def timestep(self) -> float:
        """Seconds of simulated time in one unit of :meth:`step`'s ``nstep``: the 0.1 s control
        step (not ``model.opt.timestep``, the MuJoCo substep of physics mode)."""
        return CONTROL_DT

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` control steps (0.1 s each) with the action held by
        :meth:`set_action`. :meth:`collided` then tells whether any of them collided."""
        if not (is_integer(nstep) and nstep >= 1):
            raise ConfigError(
                f"nstep={describe(nstep)} is not allowed; use an integer >= 1 (control steps "
                f"of {CONTROL_DT} s)"
            )
        if self._action is None:
            raise ConfigError("MazePhysics.step() called before set_action(); set an action first")
        sim, action = self.sim, self._action
        collided = False
        for _ in range(int(nstep)):
            collided = sim.step(action).collided or collided
        self._collided = collided

    # Named readers: what the task's reward, termination and observation are computed from.
    def ranges(self) -> np.ndarray:
        """float32[180] beam ranges in metres, beam order right to left (a copy)."""
        ranges: np.ndarray = self.sim.ranges.copy()
        return ranges

    def pose(self) -> np.ndarray:
        """(x, y, heading) in metres and radians, heading in [-pi, pi)."""
        return np.array(self.sim.pose)

    def robot_position(self) -> np.ndarray:
        """(x, y) of the robot in metres."""
        return self.pose()[:2]

    def heading(self) -> float:
        """The robot's heading in radians, in [-pi, pi)."""
        return self.sim.pose[2]

    def distance_to_goal(self) -> float:
        """Metres from the robot's centre to the goal's."""
        return self.sim.distance_to_goal

    def in_goal(self) -> bool:
        """Is the robot in the goal region (within the goal radius, + 1e-9 m)?"""
        return self.sim.is_success

    def is_success(self) -> bool:
        """The same as :meth:`in_goal`."""
        return self.in_goal()

    def collided(self) -> bool:
        """Did the chassis hit a wall during the last :meth:`step` (a latch, like a touch
        sensor's; False after a reset)? A colliding A0 step does not move the robot."""
        return self._collided

    @property
    def last_result(self) -> StepResult | None:
        """The last step's reward, collision and success from the readers (None after a reset).
        Kept for old callers; read :meth:`collided` and :meth:`in_goal`."""
        if self._action is None:
            return None
        collided, success = self.collided(), self.in_goal()
        return StepResult(reward_for(self._config, collided, success), collided, success)


class Navigate(base.Task):
    """Drive from the start pose to the goal: -1 a step, -5 a collision, 0 at the goal.

    The reward and the termination are computed from the Physics' readers
    (:meth:`MazePhysics.collided`, :meth:`MazePhysics.in_goal`) by the core's reward formula
    (:func:`~soda_bench.envs.core.reward_for`), as ``dm_control.suite``'s tasks do.
    """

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
        physics.reset_robot(self._rng)
        super().initialize_episode(physics)

    def before_step(self, action: Any, physics: MazePhysics) -> None:
        physics.set_action(action)

    def get_observation(self, physics: MazePhysics) -> collections.OrderedDict[str, np.ndarray]:
        return collections.OrderedDict(ranges=physics.ranges())

    def get_reward(self, physics: MazePhysics) -> float:
        return reward_for(self.config, physics.collided(), physics.in_goal())

    def get_termination(self, physics: MazePhysics) -> float | None:
        return 0.0 if physics.in_goal() else None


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
    def navigate(
        random: int | np.random.RandomState | None = None,
        environment_kwargs: dict[str, Any] | None = None,
        *,
        dynamics: Dynamics = "kinematic",
        action_type: ActionType = "discrete",
        start_position_noise: float = 0.0,
        start_heading_noise: float = 0.0,
        step_reward: float = -1.0,
        collision_reward: float = -5.0,
        goal_reward: float = 0.0,
        physics_substeps: int = 20,
        physics_settle: int = 0,
        physics_drive: Drive = "direct",
        scan: Scan | None = None,
        challenge: ChallengeSpec | str | Mapping[str, Any] | None = None,
        **unknown: Never,  # none: refused, naming the allowed keywords
    ) -> control.Environment:
        """Returns the navigate task of this domain's layout.

        Args:
            random: the task's seed (an integer in 0..2**32-1), a numpy RandomState or None.
            environment_kwargs: ``control.Environment``'s options (see :func:`load`).
            dynamics, action_type, start_position_noise, start_heading_noise, step_reward,
                collision_reward, goal_reward, physics_substeps, physics_settle,
                physics_drive, scan, challenge: the task's settings, with the defaults and
                meanings of :class:`~soda_bench.envs.gym_env.MazeEnv`'s
                keywords of those names (the layout is the domain's).
        """
        if "layout" in unknown:
            raise ConfigError(
                f"task_kwargs may not set layout: the domain names it (domain {layout!r}); "
                f"use another domain of {sorted(SUITE)}"
            )
        env_kwargs = _environment_kwargs(environment_kwargs)
        settings = dict(
            dynamics=dynamics,
            action_type=action_type,
            start_position_noise=start_position_noise,
            start_heading_noise=start_heading_noise,
            step_reward=step_reward,
            collision_reward=collision_reward,
            goal_reward=goal_reward,
            physics_substeps=physics_substeps,
            physics_settle=physics_settle,
            physics_drive=physics_drive,
            scan=scan,
            challenge=challenge,
        )
        cfg = config_from(
            "task_kwargs", {**settings, **unknown}, also=("random",), fixed={"layout": layout}
        )
        task = Navigate(cfg, random=random)
        physics = MazePhysics.from_config(cfg)
        return control.Environment(physics, task, **env_kwargs)

    navigate.__qualname__ = f"{layout}.navigate"  # the TaggedTasks key is __name__: navigate
    return navigate


# The layout of the SODA experiment; the other shipped layouts are extra tasks.
BENCHMARK_DOMAINS = ("tmaze",)


def _domain_suite(layout: str) -> containers.TaggedTasks:
    """One domain's tasks, as a ``dm_control.suite`` domain module's ``SUITE``."""
    suite = containers.TaggedTasks()
    tags = ("benchmarking",) if layout in BENCHMARK_DOMAINS else ()
    suite.add(*tags)(_navigate_factory(layout))
    return suite


# Domain name -> its tasks (a containers.TaggedTasks, as each dm_control.suite domain's SUITE):
# SUITE["tmaze"]["navigate"](random=0) is an environment, SUITE["tmaze"].tagged("benchmarking")
# its benchmark tasks.
SUITE: dict[str, containers.TaggedTasks] = {name: _domain_suite(name) for name in builtin_layouts()}


def _get_tasks(tag: str | None) -> tuple[tuple[str, str], ...]:
    """(domain, task) pairs, sorted, of every task or of those with ``tag``."""
    return tuple(
        (domain, task)
        for domain in sorted(SUITE)
        for task in sorted(SUITE[domain] if tag is None else SUITE[domain].tagged(tag))
    )


ALL_TASKS: tuple[tuple[str, str], ...] = _get_tasks(None)
BENCHMARKING: tuple[tuple[str, str], ...] = _get_tasks("benchmarking")
EXTRA: tuple[tuple[str, str], ...] = tuple(t for t in ALL_TASKS if t not in BENCHMARKING)
TASKS_BY_DOMAIN: dict[str, tuple[str, ...]] = {
    domain: tuple(sorted(SUITE[domain])) for domain in sorted(SUITE)
}


def load(
    domain_name: str = "tmaze",
    task_name: str = "navigate",
    task_kwargs: dict[str, Any] | None = None,
    environment_kwargs: dict[str, Any] | None = None,
    visualize_reward: bool = False,
) -> control.Environment:
    """A maze task as a ``dm_control.rl.control.Environment``, like ``dm_control.suite.load``
    (the same arguments, so that code written for the suite calls it unchanged).

    Args:
        domain_name: a shipped layout (``tmaze``, ``plus``, ``l``, ``loop``, ``corridor``).
        task_name: ``navigate``.
        task_kwargs: the ``navigate`` task's keywords: ``random`` (seed or RandomState) and
            the task's settings (``dynamics``, ``action_type``, ``start_position_noise``,
            ``start_heading_noise``, the three rewards, ``physics_substeps``,
            ``physics_settle``, ``physics_drive``, ``scan``; with ``physics_settle`` a step
            takes more than 0.1 s of MuJoCo time, and ``time_limit`` counts MuJoCo's seconds).
        environment_kwargs: passed to ``control.Environment``: ``time_limit`` in seconds (> 0,
            ``float('inf')`` for none; default 1000 s = 10 000 steps), ``flat_observation``,
            ``legacy_step``; ``control_timestep`` may only be the task's 0.1 s.
        visualize_reward: taken as ``dm_control.suite.load`` takes it; the maze has no
            reward-coloured geoms, so it changes nothing (a non-boolean is refused).
    """
    if not isinstance(visualize_reward, (bool, np.bool_)):
        raise ConfigError(
            f"visualize_reward={describe(visualize_reward)} is not allowed; use True or False"
        )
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
