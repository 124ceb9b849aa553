"""N robots in one maze task stepped by one compiled call: the native Gymnasium vector env.

``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` builds a
:class:`MazeVectorEnv`. A :class:`~gymnasium.vector.SyncVectorEnv` of N :class:`MazeEnv` pays a
Python round trip per robot per step (wrappers, the env, the core, info dicts, batching); here
the N world states are rows of one (N, STATE_SIZE) array and one numba function steps them all,
applies the time limit and Gymnasium's next-step autoreset and writes the batched outputs, so
the per-robot cost is the compiled step of :mod:`soda_bench.world` itself.

It is the kinematic A0 task with the analytic caster only, the same compiled functions
:class:`~soda_bench.envs.core.MazeSim` steps through, and for one seed and one action sequence
it returns what the SyncVectorEnv of the same id returns: the same observations, rewards,
terminated, truncated and info (the start noise is drawn by the same function from the same
per-sub-env generators). ``distance_to_goal`` is the one exception, by at most an ulp: the
single env takes CPython's correctly rounded ``math.hypot``, the compiled code libm's. Physics
dynamics, continuous actions, ``scan="mujoco"`` and rendering stay with
``vectorization_mode="sync"``.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import error, spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import noise as nz
from .. import world as kw
from ..errors import ConfigError
from ..jit import compiled
from .challenge import ChallengeSpec, noise_state
from .config import (
    CONTROL_DT,
    MAX_EPISODE_STEPS,
    MAX_RANGE,
    NUM_ACTIONS,
    NUM_BEAMS,
    ActionType,
    Dynamics,
    MazeConfig,
    Scan,
    is_integer,
)
from .core import make_world, sample_start, start_noise
from .gym_env import MazeEnv
from .layouts import Layout, describe

# Rows of the float64 (6, N) and bool (4, N) output blocks that one compiled call fills: one
# allocation each per step, handed out as row views (contiguous arrays, as SyncVectorEnv's).
_REWARD, _DISTANCE, _TIME, _REWARD_TIME, _REWARD_COLLISION, _REWARD_GOAL = range(6)
_TERMINATED, _TRUNCATED, _COLLIDED, _SUCCESS = range(4)
_NUM_FLOATS, _NUM_FLAGS = 6, 4
# Columns of the per-sub-env bookkeeping (N, 6) float64 array: the next start pose, the clock,
# the steps taken in the episode (exact small integers) and whether it ended (1.0: reset next).
_START_X, _START_Y, _START_TH, _CLOCK, _ELAPSED, _DONE = range(6)
_NUM_BOOK = 6
# The info keys in the order MazeEnv's info has them (SyncVectorEnv's infos follow it).
INFO_KEYS = (
    "pose",
    "collided",
    "distance_to_goal",
    "is_success",
    "time",
    "reward_time",
    "reward_collision",
    "reward_goal",
)
_NO_LIMIT = float(2**62)  # max_episode_steps=-1: never truncate
_SYNC_HINT = "use gymnasium.make_vec(..., vectorization_mode='sync') (a SyncVectorEnv) for it"

_jit = compiled()
_inline = compiled(inline=True)
_INT64 = np.dtype(np.int64)  # builtin dtypes are singletons: ``is`` is the cheap test


@_jit
def _write_pose(world, s, i, floats, pose):
    """Sub-env ``i``'s pose and distance to the goal as MazeSim's readers give them (the
    heading wrapped to [-pi, pi) by the same float arithmetic)."""
    p = world.params
    x, y = s[kw.X], s[kw.Y]
    pose[i, 0] = x
    pose[i, 1] = y
    pose[i, 2] = (s[kw.TH] + math.pi) % (2 * math.pi) - math.pi
    floats[_DISTANCE, i] = math.hypot(x - p[kw.P_GOAL_X], y - p[kw.P_GOAL_Y])


@_inline
def _noise_of(noise, i):
    """Sub-env ``i``'s challenge state, as views of the stacked arrays (spec shared)."""
    spec, rng, held, stuck, scans, cmds, misc = noise
    return nz.Noise(spec, rng[i], held[i], stuck[i], scans[i], cmds[i], misc[i])


@_jit
def _start_episode(world, states, raw, ranges, book, i, floats, flags, pose, noise, keys):
    """Put sub-env ``i`` at its start pose (book columns 0-2), zero its clock and steps, and
    write its reset outputs: the info MazeSim.info() gives with no step result. Under a
    challenge its noise starts from ``keys[i]`` and the scan is its first reading."""
    s = states[i]
    kw.set_origin(s, book[i, _START_X], book[i, _START_Y], book[i, _START_TH])
    kw.reset_scan(world, s, raw[i], ranges[i])
    if noise is not None and noise[0][nz.S_ACTIVE] != 0.0:  # None: compiled away
        mine = _noise_of(noise, i)
        nz.reset_noise(mine, keys[i])
        nz.observe(mine, raw[i], ranges[i])
    book[i, _CLOCK] = 0.0
    book[i, _ELAPSED] = 0.0
    book[i, _DONE] = 0.0
    _write_pose(world, s, i, floats, pose)
    floats[_REWARD, i] = 0.0
    floats[_TIME, i] = 0.0
    floats[_REWARD_TIME, i] = 0.0
    floats[_REWARD_COLLISION, i] = 0.0
    floats[_REWARD_GOAL, i] = 0.0
    flags[_TERMINATED, i] = False
    flags[_TRUNCATED, i] = False
    flags[_COLLIDED, i] = False
    flags[_SUCCESS, i] = kw.within_goal(world, s[kw.X], s[kw.Y])


@_jit
def _reset_kernel(
    flat_world, states, raw, ranges, book, noise, keys, mask, obs, floats, flags, pose
):
    """Start an episode in every sub-env where ``mask``; ``obs`` gets every sub-env's scan."""
    world = kw.unpack_world(flat_world)
    for i in range(states.shape[0]):
        if mask[i]:
            _start_episode(world, states, raw, ranges, book, i, floats, flags, pose, noise, keys)
        kw.copy_into(ranges[i], obs[i])


@_jit
def _step_kernel(
    actions, flat_world, states, raw, ranges, book, max_steps, obs, floats, flags, pose
):
    """:func:`_step_all` in the exact world: no challenge arguments, because numba's dispatch
    from Python costs per argument (the one-robot env pays it every step)."""
    return _step_all(
        actions, flat_world, states, raw, ranges, book, None, None, max_steps, obs, floats,
        flags, pose,
    )  # fmt: skip


@_jit
def _noisy_step_kernel(
    actions, flat_world, states, raw, ranges, book, noise, keys, max_steps, obs, floats, flags,
    pose,
):  # fmt: skip
    """:func:`_step_all` under a challenge (``noise``: the stacked states, ``keys``)."""
    return _step_all(
        actions, flat_world, states, raw, ranges, book, noise, keys, max_steps, obs, floats,
        flags, pose,
    )  # fmt: skip


@_inline
def _step_all(
    actions,
    flat_world,
    states,
    raw,
    ranges,
    book,
    noise,
    keys,
    max_steps,
    obs,
    floats,
    flags,
    pose,
):
    """One step of every sub-env, next-step autoreset included (a sub-env whose episode ended
    on the previous step starts its next one and ignores its action). Returns how many
    episodes ended on this step, or -(i + 1) for an action out of range at index i (then
    nothing has moved). ``noise`` None (the exact world) compiles the challenge away."""
    n = states.shape[0]
    for i in range(n):
        if actions[i] < 0 or actions[i] >= NUM_ACTIONS:
            return -(i + 1)
    world = kw.unpack_world(flat_world)
    params = world.params
    step_r = params[kw.P_STEP_REWARD]
    collision_r = params[kw.P_COLLISION_REWARD]
    goal_r = params[kw.P_GOAL_REWARD]
    ended = 0
    for i in range(n):
        if book[i, _DONE] != 0.0:
            _start_episode(world, states, raw, ranges, book, i, floats, flags, pose, noise, keys)
            kw.copy_into(ranges[i], obs[i])
            continue
        s = states[i]
        if noise is None:
            code = kw.step(world, s, actions[i], raw[i], ranges[i])
        else:
            code = nz.noisy_step(world, s, actions[i], raw[i], ranges[i], _noise_of(noise, i))
        kw.copy_into(ranges[i], obs[i])
        t = book[i, _CLOCK] + CONTROL_DT  # the same float sums as MazeSim's clock
        book[i, _CLOCK] = t
        steps = book[i, _ELAPSED] + 1.0
        book[i, _ELAPSED] = steps
        collided = (code & 1) != 0
        success = (code & 2) != 0
        truncated = steps >= max_steps  # as TimeLimit: also on the step that terminates
        _write_pose(world, s, i, floats, pose)
        floats[_REWARD, i] = kw.reward_of(world, code)
        floats[_TIME, i] = t
        floats[_REWARD_TIME, i] = 0.0 if success else step_r
        floats[_REWARD_COLLISION, i] = collision_r - step_r if collided and not success else 0.0
        floats[_REWARD_GOAL, i] = goal_r if success else 0.0
        flags[_TERMINATED, i] = success
        flags[_TRUNCATED, i] = truncated
        flags[_COLLIDED, i] = collided
        flags[_SUCCESS, i] = success
        if success or truncated:
            book[i, _DONE] = 1.0
            ended += 1
    return ended


def parse_seeds(seed: Any, n: int) -> list[int | None]:
    """``reset(seed=...)`` as SyncVectorEnv takes it, one seed (or None) per sub-env: None
    keeps the generators, an int ``s`` seeds sub-env i with ``s + i``, a list gives each its
    own (``None`` entries keep theirs); anything else is refused, saying what is allowed."""
    if seed is None:
        return [None] * n
    if is_integer(seed) and seed >= 0:
        return [int(seed) + i for i in range(n)]
    if isinstance(seed, (list, tuple)) and all(
        s is None or (is_integer(s) and s >= 0) for s in seed
    ):
        if len(seed) != n:
            raise ConfigError(
                f"seed={describe(seed)} is not allowed: a list of seeds has one per sub-env, "
                f"num_envs={n}, not {len(seed)}"
            )
        return [None if s is None else int(s) for s in seed]
    raise ConfigError(
        f"seed={describe(seed)} is not allowed; use None, an integer >= 0 or a list of "
        f"{n} (integers >= 0 or None)"
    )


def parse_reset_mask(options: dict[str, Any] | None, n: int, owner: str) -> np.ndarray | None:
    """``options["reset_mask"]``, checked as SyncVectorEnv checks it (None: all). Other
    options are refused: the sub-envs take none."""
    if options is None:
        return None
    if not isinstance(options, dict):
        raise ConfigError(
            f"options={describe(options)} is not allowed; use None or a dict with 'reset_mask'"
        )
    extra = [k for k in options if k != "reset_mask"]
    if extra:
        raise ConfigError(
            f"reset option {describe(extra[0])} is not allowed; {owner}.reset takes only "
            "'reset_mask'"
        )
    if "reset_mask" not in options:
        return None
    mask = options["reset_mask"]
    if not (
        isinstance(mask, np.ndarray)
        and mask.shape == (n,)
        and mask.dtype == np.bool_
        and mask.any()
    ):
        raise ConfigError(
            f"options['reset_mask']={describe(mask)} is not allowed; use a numpy bool array "
            f"of shape ({n},) with at least one True"
        )
    return np.ascontiguousarray(mask)


def vector_infos(
    floats: np.ndarray, flags: np.ndarray, pose: np.ndarray, masks: tuple[np.ndarray, ...]
) -> dict[str, Any]:
    """Gymnasium vector infos (MazeEnv's keys, each with its ``_key`` mask) from the output
    blocks' rows."""
    return {
        "pose": pose,
        "_pose": masks[0],
        "collided": flags[_COLLIDED],
        "_collided": masks[1],
        "distance_to_goal": floats[_DISTANCE],
        "_distance_to_goal": masks[2],
        "is_success": flags[_SUCCESS],
        "_is_success": masks[3],
        "time": floats[_TIME],
        "_time": masks[4],
        "reward_time": floats[_REWARD_TIME],
        "_reward_time": masks[5],
        "reward_collision": floats[_REWARD_COLLISION],
        "_reward_collision": masks[6],
        "reward_goal": floats[_REWARD_GOAL],
        "_reward_goal": masks[7],
    }


def time_limit(max_episode_steps: Any) -> float:
    """The step count that truncates an episode, as ``gymnasium.make`` reads
    ``max_episode_steps``: None the registered 10 000, -1 none, else an integer >= 1."""
    if max_episode_steps is None:
        return float(MAX_EPISODE_STEPS)
    if is_integer(max_episode_steps) and max_episode_steps == -1:
        return _NO_LIMIT
    if is_integer(max_episode_steps) and max_episode_steps >= 1:
        return float(max_episode_steps)
    raise ConfigError(
        f"max_episode_steps={describe(max_episode_steps)} is not allowed; use an integer "
        f">= 1, -1 for no time limit, or None for the registered {MAX_EPISODE_STEPS}"
    )


def _maze_env_options() -> frozenset[str]:
    """MazeEnv's keyword arguments (its own and MazeConfig's), to tell an option that only the
    single env has from a typo."""
    own = set(inspect.signature(MazeEnv.__init__).parameters) - {"self", "config"}
    return frozenset(own | {f.name for f in fields(MazeConfig) if f.init})


class NativeVectorEnv(VectorEnv):
    """What the native vector envs share (:class:`MazeVectorEnv`, and physics mode's
    :class:`~soda_bench.envs.physics_vector_env.PhysicsVectorEnv`): the A0 spaces, the
    sub-envs' generators seeded as SyncVectorEnv's, the output blocks, the maze."""

    # Not a ClassVar: gymnasium's VectorEnv declares metadata an instance attribute.
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": [],
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    config: MazeConfig
    _rngs: list[np.random.Generator | None]

    def _set_size(self, n: int, copy: bool, limit: float) -> None:
        """What every native vector env holds of its checked arguments: its sub-env count,
        copy mode and time limit (``limit``: :func:`time_limit`'s)."""
        self.num_envs = n
        self.copy = bool(copy)
        self.max_episode_steps = None if limit == _NO_LIMIT else int(limit)
        self.render_mode = None
        self.metadata = dict(self.metadata)
        self._limit = limit

    def _make_spaces(self, n: int) -> None:
        """The spaces of ``n`` A0 robots reading 180 ranges."""
        self.single_observation_space = spaces.Box(
            0.0, MAX_RANGE, shape=(NUM_BEAMS,), dtype=np.float32
        )
        self.single_action_space = spaces.Discrete(NUM_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)

    @property
    def layout(self) -> Layout:
        return self.config.maze

    # A tuple, as gymnasium's own SyncVectorEnv.np_random, where VectorEnv types a settable
    # Generator.
    @property  # type: ignore[misc]
    def np_random(self) -> tuple[np.random.Generator, ...]:  # type: ignore[override]
        """The sub-envs' generators (the start-noise draws), as SyncVectorEnv's np_random."""
        return tuple(self._rng(i) for i in range(self.num_envs))

    def _rng(self, i: int | np.integer[Any]) -> np.random.Generator:
        if self._rngs[i] is None:  # as Env.np_random: seeded from entropy on first use
            self._rngs[i] = seeding.np_random()[0]
        rng = self._rngs[i]
        assert rng is not None  # drawn just above
        return rng

    def _new_blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Output blocks for one call: observations, the float and flag rows, the poses."""
        n = self.num_envs
        return (
            np.empty((n, NUM_BEAMS), dtype=np.float32),
            np.empty((_NUM_FLOATS, n)),
            np.empty((_NUM_FLAGS, n), dtype=np.bool_),
            np.empty((n, 3)),
        )

    def _check_actions(self, actions: Any) -> np.ndarray:
        """The actions as the kernel takes them (C-contiguous int64, shape (num_envs,)), or a
        ConfigError that says what is allowed. Values are checked in the kernel."""
        n = self.num_envs
        try:
            arr = np.asarray(actions)
        except (TypeError, ValueError, OverflowError):  # e.g. a ragged list
            arr = None
        if arr is None or arr.shape != (n,) or arr.dtype.kind not in "iu":
            raise ConfigError(
                f"actions {describe(actions)} are not allowed: give an integer array of shape "
                f"({n},), one A0 action 0..3 per sub-env"
            )
        return np.ascontiguousarray(arr, dtype=np.int64)

    def _bad_action(self, actions: Any, i: int) -> None:
        """The ConfigError of sub-env ``i``'s action out of 0..3 (nothing has moved)."""
        a = np.asarray(actions)[i].item()  # the value, as the user wrote it (not np.int64(7))
        raise ConfigError(
            f"action {describe(a)} of sub-env {i} is not allowed: discrete actions are the "
            "integers 0..3 (0 forward, 1 backward, 2 left, 3 right); nothing was stepped"
        )


class MazeVectorEnv(NativeVectorEnv):
    """``num_envs`` robots in the maze of :class:`~soda_bench.envs.gym_env.MazeEnv`, kinematic
    A0, stepped together by one compiled call per :meth:`step`.

    Observations are ``float32[num_envs, 180]``, actions an integer array of ``num_envs`` A0
    actions (``MultiDiscrete([4] * num_envs)``); rewards, terminated and truncated are arrays,
    and ``info`` holds MazeEnv's keys as Gymnasium vector infos (an array per key and a
    ``_key`` mask, all True after a step). Autoreset is Gymnasium's default
    :attr:`~gymnasium.vector.AutoresetMode.NEXT_STEP`: the step after a sub-env's episode ended
    resets it, ignores its action and returns its reset observation and info with reward 0 and
    terminated and truncated False.

    Seeding follows SyncVectorEnv: ``reset(seed=s)`` seeds sub-env i's generator with s + i (a
    list seeds each), ``seed=None`` keeps the generators, and an autoreset draws from them, so
    the noisy start poses are those of N single envs.

    Args:
        num_envs: the number of robots (sub-envs), >= 1.
        layout: a shipped layout name, a layout file path, a layout string, or a Layout.
        dynamics: only ``"kinematic"``; physics needs a SyncVectorEnv.
        action_type: only ``"discrete"``; continuous actions need a SyncVectorEnv.
        scan: ``None`` or ``"analytic"``; the MuJoCo caster needs a SyncVectorEnv.
        start_position_noise: half-width (m) of uniform noise on the start position.
        start_heading_noise: half-width (rad) of uniform noise on the start heading.
        step_reward / collision_reward / goal_reward: as :class:`MazeConfig`.
        challenge: the real-world challenge (a level, a spec or a mapping of its fields; as
            MazeEnv's): each sub-env draws its noise as the single env of its seed does.
        max_episode_steps: truncate an episode after this many steps: an integer >= 1, -1 for
            no time limit, ``None`` (the default) for the registered 10 000. The same meanings
            as ``gymnasium.make``'s and ``make_vec``'s (whose ``max_episode_steps=-1`` makes
            the single env, or a SyncVectorEnv of them, without a TimeLimit).
        render_mode: only ``None``; frames need a SyncVectorEnv of ``render_mode="rgb_array"``.
        copy: ``True`` (default): every :meth:`step` and :meth:`reset` returns new arrays, as
            SyncVectorEnv's default. ``False``: they return the same arrays every call
            (observations, rewards, terminated, truncated and the info arrays; the info dict
            itself is new), overwritten by the next call, as SyncVectorEnv's ``copy=False``
            does for observations: the fastest mode for a learner that copies what it keeps
            (a rollout or replay buffer). ``make_vec(..., copy=False)`` passes it.
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        layout: str | Path | Layout = "tmaze",
        dynamics: Dynamics = "kinematic",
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
        **unsupported: Any,
    ) -> None:
        if unsupported:
            names = sorted(unsupported)
            single = [k for k in names if k in _maze_env_options()]
            if single:
                raise ConfigError(
                    f"MazeVectorEnv does not take {', '.join(single)} (options of the single "
                    f"MazeEnv outside the kinematic analytic A0 task); {_SYNC_HINT}"
                )
            own = [p for p in inspect.signature(MazeVectorEnv).parameters if p != "unsupported"]
            raise ConfigError(
                f"MazeVectorEnv got an unknown option {describe(names[0])}; allowed: "
                + ", ".join(own)
            )
        if not is_integer(num_envs) or num_envs < 1:
            raise ConfigError(f"num_envs={describe(num_envs)} is not allowed; use an integer >= 1")
        limit = time_limit(max_episode_steps)
        self.config = MazeConfig(
            layout=layout,
            dynamics=dynamics,
            action_type=action_type,
            scan=scan,
            start_position_noise=start_position_noise,
            start_heading_noise=start_heading_noise,
            step_reward=step_reward,
            collision_reward=collision_reward,
            goal_reward=goal_reward,
            challenge=challenge,
        )
        if self.config.dynamics != "kinematic":
            raise ConfigError(
                f"dynamics={dynamics!r} is not supported by the native vector env (kinematic "
                f"only); {_SYNC_HINT}"
            )
        if self.config.action_type != "discrete":
            raise ConfigError(
                f"action_type={action_type!r} is not supported by the native vector env "
                f"(discrete A0 only); {_SYNC_HINT}"
            )
        if self.config.scan != "analytic":
            raise ConfigError(
                f"scan={scan!r} is not supported by the native vector env (the analytic caster "
                f"only); {_SYNC_HINT}"
            )
        if render_mode is not None:
            raise ConfigError(
                f"render_mode={describe(render_mode)} is not supported by the native vector env "
                f"(it renders nothing); {_SYNC_HINT}"
            )
        if not isinstance(copy, (bool, np.bool_)):
            raise ConfigError(f"copy={describe(copy)} is not allowed; use True or False")
        n = int(num_envs)
        self._set_size(n, copy, limit)
        self.world = make_world(self.config)
        self._flat_world = kw.pack_world(self.world)
        self._radius = float(self.world.params[kw.P_RADIUS])
        spec = self.config.challenge
        assert isinstance(spec, ChallengeSpec)  # MazeConfig made it one
        self._challenged = spec.active
        # Something to draw at each episode's start: a noisy start, or the challenge's key.
        self._noisy = any(v > 0 for v in start_noise(self.config)) or self._challenged

        try:
            self._allocate(n)
        except MemoryError:
            gb = n * (8 * (kw.STATE_SIZE + 3 * NUM_BEAMS + 3 * _NUM_BOOK) + 1000) / 1e9
            raise ConfigError(
                f"num_envs={n} is not allowed: the sub-envs' arrays (about {gb:.3g} GB) do not "
                "fit in memory; use fewer sub-envs"
            ) from None
        self._pending = False  # some episode ended: start poses to draw before the next step
        self._ready = False  # reset() was called and close() was not

    def _allocate(self, n: int) -> None:
        """The spaces and the arrays of ``n`` sub-envs."""
        self._make_spaces(n)

        self._states = np.zeros((n, kw.STATE_SIZE))
        self._raw = np.zeros((n, NUM_BEAMS))
        self._ranges = np.zeros((n, NUM_BEAMS), dtype=np.float32)
        self._book = np.zeros((n, _NUM_BOOK))
        self._rngs: list[np.random.Generator | None] = [None] * n
        # The challenge's state of every sub-env, stacked (soda_bench.noise.Noise's arrays
        # with a leading sub-env axis; the spec shared), and each episode's noise key.
        template = noise_state(self.config.challenge)  # type: ignore[arg-type]
        self._noise = (template.spec, *(np.stack([a] * n) for a in template[1:]))
        self._keys = np.zeros(n, dtype=np.uint64)
        # copy=False: the one set of output blocks every call fills.
        self._blocks = self._new_blocks()
        self._bind()

    def _bind(self) -> None:
        """What is built once from the state and the output blocks: the step kernel's
        arguments and, with copy=False, the step's returns (row views of the blocks)."""
        self._all_true = tuple(np.ones(self.num_envs, dtype=np.bool_) for _ in INFO_KEYS)
        for m in self._all_true:
            m.flags.writeable = False
        # The step kernel's arguments after the actions: the state, and with copy=False the
        # output blocks too (numba's dispatch cost is per argument; the tuple is free).
        noise = (self._noise, self._keys) if self._challenged else ()
        self._kernel: Any = _noisy_step_kernel if self._challenged else _step_kernel
        self._state_args = (
            self._flat_world,
            self._states,
            self._raw,
            self._ranges,
            self._book,
            *noise,
            self._limit,
        )
        self._shared_args = (*self._state_args, *self._blocks)
        self._step_out = (
            self._blocks[0],
            self._blocks[1][_REWARD],
            self._blocks[2][_TERMINATED],
            self._blocks[2][_TRUNCATED],
            self._infos(*self._blocks[1:], None),
        )

    # A pickle (an SB3 checkpoint holds its env) keeps arrays, not which is a view of which:
    # the step's returns are rebuilt as views of the unpickled blocks, or a step would hand
    # out the rows of stale copies.
    _BOUND = ("_all_true", "_kernel", "_state_args", "_shared_args", "_step_out")

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k not in self._BOUND}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    def _collides(self, x: float, y: float, th: float) -> bool:
        """The start's collision test: the world's compiled disk-versus-wall test, which the
        single env's analytic caster uses too."""
        return bool(kw.disk_collides(self.world.walls, x, y, self._radius))

    def _draw_start(self, i: int | np.integer[Any]) -> None:
        rng = self._rng(i)
        self._book[i, :3] = sample_start(self.config, rng, self._collides)
        if self._challenged:  # the same draw, after the start, as MazeSim.reset's
            self._keys[i] = nz.noise_key(int(rng.integers(2**63)))

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode in every sub-env (or in those of ``options["reset_mask"]``).

        ``seed`` as SyncVectorEnv: ``None`` keeps the generators, an int ``s`` seeds sub-env i
        with ``s + i``, a list gives each its own (``None`` entries keep theirs).
        """
        n = self.num_envs
        seeds = parse_seeds(seed, n)
        mask = self._reset_mask(options)
        full = mask is None
        if full:
            mask = np.ones(n, dtype=np.bool_)
        assert mask is not None  # options' reset_mask, else every sub-env
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            self._draw_start(i)
        obs, floats, flags, pose = self._new_blocks() if self.copy else self._blocks
        for block in (floats, flags, pose):  # sub-envs outside the mask: zeros, as SyncVectorEnv
            block.fill(0)
        _reset_kernel(
            self._flat_world, self._states, self._raw, self._ranges, self._book, self._noise,
            self._keys, mask, obs, floats, flags, pose,
        )  # fmt: skip
        self._pending = bool(self._book[:, _DONE].any())
        self._ready = True
        return obs, self._infos(floats, flags, pose, mask if not full else None)

    def _reset_mask(self, options: dict[str, Any] | None) -> np.ndarray | None:
        return parse_reset_mask(options, self.num_envs, type(self).__name__)

    # ------------------------------------------------------------------ step
    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env by its A0 action (an integer array of ``num_envs`` in 0..3)."""
        if not self._ready:
            if self.closed:
                raise error.ClosedEnvironmentError("step() called on a closed MazeVectorEnv")
            raise error.ResetNeeded("Cannot call MazeVectorEnv.step() before calling reset()")
        n = self.num_envs
        a = actions
        if not (type(a) is np.ndarray and a.dtype is _INT64 and a.shape == (n,)):
            a = self._check_actions(actions)
        if self._pending and self._noisy:  # draw the starts of the sub-envs that reset now
            if ((a < 0) | (a >= NUM_ACTIONS)).any():  # refuse before a generator moves
                self._bad_action(actions, int(np.flatnonzero((a < 0) | (a >= NUM_ACTIONS))[0]))
            for i in np.flatnonzero(self._book[:, _DONE]):
                self._draw_start(i)
        if not self.copy:  # every argument but the actions prebuilt: one star-call
            ended = self._kernel(a, *self._shared_args)
            if ended < 0:
                self._bad_action(actions, -ended - 1)
            self._pending = ended > 0
            out = self._step_out
            return out[0], out[1], out[2], out[3], out[4].copy()
        obs, floats, flags, pose = self._new_blocks()
        ended = self._kernel(a, *self._state_args, obs, floats, flags, pose)
        if ended < 0:
            self._bad_action(actions, -ended - 1)
        self._pending = ended > 0
        return (
            obs,
            floats[_REWARD],
            flags[_TERMINATED],
            flags[_TRUNCATED],
            self._infos(floats, flags, pose, None),
        )

    def _infos(
        self, floats: np.ndarray, flags: np.ndarray, pose: np.ndarray, mask: np.ndarray | None
    ) -> dict[str, Any]:
        """Vector infos from the output blocks (row views). After a step every key's mask is
        all True: those are built once, read-only, so that a step allocates none; a partial
        reset gives each key its own copy of the reset mask."""
        masks = self._all_true if mask is None else tuple(mask.copy() for _ in INFO_KEYS)
        return vector_infos(floats, flags, pose, masks)

    # ------------------------------------------------------------------ rest
    def render(self) -> None:
        """Renders nothing (render_mode is always None): a SyncVectorEnv renders frames."""
        gym.logger.warn(f"MazeVectorEnv renders nothing; {_SYNC_HINT}")
        return None

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (no MuJoCo model, no GL context); later steps are refused."""
        self._ready = False

    def __repr__(self) -> str:
        return f"MazeVectorEnv({self.layout.name!r}, num_envs={self.num_envs})"
