"""N physics robots in one maze task, their MuJoCo substeps taken by one ``mujoco.rollout``
call: the native Gymnasium vector env of physics mode.

``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point",
dynamics="physics", physics_drive="geared")`` builds a :class:`PhysicsVectorEnv`. Each robot
is a :class:`~soda_bench.envs.core.MazeSim` (one MjData each: its resets, its analytic scan,
its result and info are the single env's own code); what is batched is MuJoCo's stepping,
the part that costs: every robot's substeps of a control step run in C, in one call, on a
pool of ``threads`` threads, and the substeps' contact verdict is one compiled pass over the
chassis positions MuJoCo placed (a sensor of the rollout's model).

For one seed and one action sequence it returns what the SyncVectorEnv of the same id
returns: the same observations, rewards, terminated, truncated and info. That rests on the
geared drive's solver starting every substep cold (``mjcf._gear_wheels``): a robot's state is
then its clock, qpos and qvel, which is what ``mujoco.rollout`` takes and returns. The direct
drive warm-starts each substep's solver from the last, which a rollout does not return, so it
stays with ``vectorization_mode="sync"``, as do continuous actions, the MuJoCo caster, the
real-world challenge and rendering.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from gymnasium import error
from gymnasium.utils import seeding
from mujoco import rollout

from .. import world as kw
from ..errors import ConfigError
from ..jit import compiled
from .challenge import ChallengeSpec
from .config import (
    NUM_ACTIONS,
    ActionType,
    Drive,
    Dynamics,
    MazeConfig,
    Scan,
    is_integer,
)
from .core import FULL_PHYSICS, MazeSim, StepResult, a0_twist
from .layouts import Layout, describe
from .mjcf import compile_model
from .vector_env import (
    _COLLIDED,
    _DISTANCE,
    _REWARD,
    _REWARD_COLLISION,
    _REWARD_GOAL,
    _REWARD_TIME,
    _SUCCESS,
    _SYNC_HINT,
    _TERMINATED,
    _TIME,
    _TRUNCATED,
    INFO_KEYS,
    NativeVectorEnv,
    parse_reset_mask,
    parse_seeds,
    time_limit,
    vector_infos,
)


@compiled()
def _substep_contacts(walls: np.ndarray, sens: np.ndarray, r: float, out: np.ndarray) -> None:
    """Whether each robot's chassis touched a wall at the start of any substep but its first
    (``sens[i, k, :2]``: the chassis centre MuJoCo placed for substep k): the single env's
    per-substep verdict (:meth:`MazeSim._drive`), the same test on the same numbers."""
    for i in range(sens.shape[0]):
        hit = False
        for k in range(1, sens.shape[1]):
            if kw.disk_collides(walls, sens[i, k, 0], sens[i, k, 1], r):
                hit = True
                break
        out[i] = hit


class PhysicsVectorEnv(NativeVectorEnv):
    """``num_envs`` physics robots (the geared drive) in the maze of
    :class:`~soda_bench.envs.gym_env.MazeEnv`, their substeps taken by one ``mujoco.rollout``
    call per :meth:`step`.

    Observations, actions, rewards, infos, seeding and the next-step autoreset are those of
    :class:`~soda_bench.envs.vector_env.MazeVectorEnv` (and of a SyncVectorEnv of MazeEnv).

    Args:
        num_envs: the number of robots (sub-envs), >= 1.
        layout: a shipped layout name, a layout file path, a layout string, or a Layout.
        dynamics: only ``"physics"`` (the kinematic world has MazeVectorEnv).
        physics_drive: only ``"geared"`` (see the module docstring); the default is MazeEnv's
            ``"direct"``, refused, so that the same keywords never make two robots.
        physics_substeps / physics_settle: as :class:`MazeConfig`'s.
        action_type: only ``"discrete"``.
        scan: ``None`` or ``"analytic"``.
        start_position_noise / start_heading_noise / step_reward / collision_reward /
            goal_reward: as :class:`MazeConfig`'s.
        max_episode_steps: as MazeVectorEnv's (None: the registered 10 000; -1: none).
        render_mode: only ``None``.
        copy: as MazeVectorEnv's: ``False`` returns the same arrays every call.
        threads: the rollout's threads: ``None`` (default) one per core up to ``num_envs``,
            0 for the calling thread only, else a count >= 1. The results do not depend on it.
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        layout: str | Path | Layout = "tmaze",
        dynamics: Dynamics = "physics",
        physics_drive: Drive = "direct",
        physics_substeps: int = 20,
        physics_settle: int = 0,
        action_type: ActionType = "discrete",
        scan: Scan | None = None,
        start_position_noise: float = 0.0,
        start_heading_noise: float = 0.0,
        step_reward: float = -1.0,
        collision_reward: float = -5.0,
        goal_reward: float = 0.0,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        copy: bool = True,
        challenge: ChallengeSpec | str | Mapping[str, Any] | None = None,
        threads: int | None = None,
        **unsupported: Any,
    ) -> None:
        if unsupported:
            own = [p for p in inspect.signature(PhysicsVectorEnv).parameters if p != "unsupported"]
            raise ConfigError(
                f"PhysicsVectorEnv got an option it does not take, "
                f"{describe(sorted(unsupported)[0])}; allowed: " + ", ".join(own)
            )
        if not is_integer(num_envs) or num_envs < 1:
            raise ConfigError(f"num_envs={describe(num_envs)} is not allowed; use an integer >= 1")
        limit = time_limit(max_episode_steps)
        self.config = MazeConfig(
            layout=layout,
            dynamics=dynamics,
            physics_drive=physics_drive,
            physics_substeps=physics_substeps,
            physics_settle=physics_settle,
            action_type=action_type,
            scan=scan,
            start_position_noise=start_position_noise,
            start_heading_noise=start_heading_noise,
            step_reward=step_reward,
            collision_reward=collision_reward,
            goal_reward=goal_reward,
            challenge=challenge,
        )
        cfg = self.config
        spec = cfg.challenge
        assert isinstance(spec, ChallengeSpec)  # MazeConfig made it one
        for ok, what in (
            (cfg.dynamics == "physics", f"dynamics={describe(dynamics)} (physics only: the "
             "kinematic world's native vector env is MazeVectorEnv)"),
            (cfg.physics_drive == "geared", f"physics_drive={describe(physics_drive)} (the "
             "geared drive only: the direct drive warm-starts each substep's solver from the "
             "last, which mujoco.rollout does not return)"),
            (cfg.action_type == "discrete", f"action_type={describe(action_type)} (discrete "
             "A0 only)"),
            (cfg.scan == "analytic", f"scan={describe(scan)} (the analytic caster only)"),
            (not spec.active, f"challenge={describe(spec.describe())} (the exact world only)"),
            (render_mode is None, f"render_mode={describe(render_mode)} (it renders nothing)"),
        ):  # fmt: skip
            if not ok:
                raise ConfigError(f"PhysicsVectorEnv does not take {what}; {_SYNC_HINT}")
        if not isinstance(copy, (bool, np.bool_)):
            raise ConfigError(f"copy={describe(copy)} is not allowed; use True or False")
        cores = os.cpu_count() or 1
        if threads is None:
            threads = min(int(num_envs), cores) if num_envs > 1 else 0
        elif not is_integer(threads) or threads < 0:
            raise ConfigError(
                f"threads={describe(threads)} is not allowed; use None (one per core), 0 (the "
                "calling thread) or an integer >= 1"
            )
        n = int(num_envs)
        self._set_size(n, copy, limit)
        self.threads = int(threads)

        self._make_spaces(n)

        self._sims = [MazeSim(cfg) for _ in range(n)]
        sim = self._sims[0]
        self._walls, self._radius = sim.world.walls, sim.robot_radius
        self._wheels = np.array([sim.wheel_commands(*a0_twist(a)) for a in range(NUM_ACTIONS)])
        # The rollout's model: the sims' own (the same drive, no beam sites) plus a sensor of
        # the chassis centre, which the rollout returns for every substep.
        self._model = compile_model(cfg.maze, drive=cfg.physics_drive, beams=False,
                                    chassis_pos=True)  # fmt: skip
        self._model.opt.timestep = sim.model.opt.timestep  # MazeSim sets it from the substeps
        self._substeps = cfg.physics_substeps
        total = cfg.physics_substeps * (1 + cfg.physics_settle)
        size = mujoco.mj_stateSize(self._model, FULL_PHYSICS)
        self._state = np.zeros((n, size))
        self._out = np.zeros((n, total, size))
        self._sens = np.zeros((n, total, self._model.nsensordata))
        self._ctrl = np.zeros((n, total, self._model.nu))  # the settle periods' stay 0
        self._contacts = np.zeros(n, dtype=np.bool_)
        self._elapsed = np.zeros(n, dtype=np.int64)
        self._done = np.zeros(n, dtype=np.bool_)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._blocks = self._new_blocks()
        self._all_true = tuple(np.ones(n, dtype=np.bool_) for _ in INFO_KEYS)
        for m in self._all_true:
            m.flags.writeable = False
        self._start_pool()
        self._ready = False  # reset() was called and close() was not

    def _start_pool(self) -> None:
        self._pool: rollout.Rollout | None = rollout.Rollout(nthread=self.threads)
        self._datas = [mujoco.MjData(self._model) for _ in range(max(1, self.threads))]
        self._models = [self._model] * self.num_envs

    # A pickle (an SB3 checkpoint holds its env) keeps the robots; the thread pool and its
    # scratch data are started again.
    def __getstate__(self) -> dict[str, Any]:
        drop = ("_pool", "_datas", "_models")
        return {k: v for k, v in self.__dict__.items() if k not in drop}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._start_pool()

    def _write(self, i: int, blocks: tuple[np.ndarray, ...], result: StepResult | None) -> None:
        """Sub-env ``i``'s outputs of a step (or of a reset: ``result`` None), from its sim's
        own scan and info, as MazeEnv returns them."""
        obs, floats, flags, pose = blocks
        sim = self._sims[i]
        obs[i] = sim.ranges
        info = sim.info(result)
        pose[i] = info["pose"]
        floats[_DISTANCE, i] = info["distance_to_goal"]
        floats[_TIME, i] = info["time"]
        floats[_REWARD_TIME, i] = info["reward_time"]
        floats[_REWARD_COLLISION, i] = info["reward_collision"]
        floats[_REWARD_GOAL, i] = info["reward_goal"]
        flags[_COLLIDED, i] = info["collided"]
        flags[_SUCCESS, i] = info["is_success"]
        floats[_REWARD, i] = 0.0 if result is None else result.reward
        flags[_TERMINATED, i] = result is not None and result.success
        flags[_TRUNCATED, i] = False

    def _start(self, i: int, blocks: tuple[np.ndarray, ...]) -> None:
        self._sims[i].reset(self._rng(i))
        self._elapsed[i] = 0
        self._done[i] = False
        self._write(i, blocks, None)

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode in every sub-env (or in those of ``options["reset_mask"]``);
        ``seed`` as SyncVectorEnv (and MazeVectorEnv) takes it."""
        n = self.num_envs
        seeds = parse_seeds(seed, n)
        mask = parse_reset_mask(options, n, type(self).__name__)
        full = mask is None
        if mask is None:
            mask = np.ones(n, dtype=np.bool_)
        blocks = self._new_blocks() if self.copy else self._blocks
        for block in blocks[1:]:  # sub-envs outside the mask: zeros, as SyncVectorEnv
            block.fill(0)
        for i in range(n):
            if mask[i]:
                if seeds[i] is not None:
                    self._rngs[i] = seeding.np_random(seeds[i])[0]
                self._start(i, blocks)
            else:
                blocks[0][i] = self._sims[i].ranges
        self._ready = True
        masks = self._all_true if full else tuple(mask.copy() for _ in INFO_KEYS)
        return blocks[0], vector_infos(*blocks[1:], masks)

    # ------------------------------------------------------------------ step
    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env by its A0 action (an integer array of ``num_envs`` in 0..3)."""
        if not self._ready:
            if self.closed:
                raise error.ClosedEnvironmentError("step() called on a closed PhysicsVectorEnv")
            raise error.ResetNeeded("Cannot call PhysicsVectorEnv.step() before calling reset()")
        a = self._valid_actions(actions)
        self._ctrl[:, : self._substeps] = self._wheels[a][:, None, :]
        for i, sim in enumerate(self._sims):
            if not self._done[i]:
                sim.get_physics_state(self._state[i])
        assert self._pool is not None  # started in __init__ and __setstate__
        self._pool.rollout(
            self._models, self._datas, self._state, self._ctrl, skip_checks=True,
            nstep=self._ctrl.shape[1], state=self._out, sensordata=self._sens,
        )  # fmt: skip
        _substep_contacts(self._walls, self._sens, self._radius, self._contacts)
        blocks = self._new_blocks() if self.copy else self._blocks
        last = self._out.shape[1] - 1
        for i, sim in enumerate(self._sims):
            if self._done[i]:  # the next-step autoreset: its action is ignored
                self._start(i, blocks)
                continue
            result = sim.finish_physics_step(self._out[i, last], bool(self._contacts[i]))
            self._write(i, blocks, result)
            self._elapsed[i] += 1
            truncated = self._elapsed[i] >= self._limit  # as TimeLimit: also on the goal step
            blocks[2][_TRUNCATED, i] = truncated
            self._done[i] = result.success or truncated
        obs, floats, flags, pose = blocks
        infos = vector_infos(floats, flags, pose, self._all_true)
        return obs, floats[_REWARD], flags[_TERMINATED], flags[_TRUNCATED], infos

    def _valid_actions(self, actions: Any) -> np.ndarray:
        """:meth:`_check_actions`, and every value in 0..3 (checked before anything steps)."""
        arr = self._check_actions(actions)
        bad = np.flatnonzero((arr < 0) | (arr >= NUM_ACTIONS))
        if bad.size:
            self._bad_action(arr, int(bad[0]))
        return arr

    # ------------------------------------------------------------------ rest
    def render(self) -> None:
        """Renders nothing (render_mode is always None): a SyncVectorEnv renders frames."""
        return None

    def close_extras(self, **kwargs: Any) -> None:
        """Stop the rollout's thread pool; later steps are refused."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None
        self._ready = False

    def __repr__(self) -> str:
        return f"PhysicsVectorEnv({self.layout.name!r}, num_envs={self.num_envs})"
