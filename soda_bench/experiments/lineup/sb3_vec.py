"""SB3 on the native vector env: one compiled call steps all of a run's ``n_envs`` robots.

:class:`MazeSB3VecEnv` is a stable-baselines3 :class:`~stable_baselines3.common.vec_env.VecEnv`
over one :class:`~soda_bench.envs.vector_env.MazeVectorEnv`. For one seed and one action
sequence it gives what ``DummyVecEnv([lambda: gym.make(id, layout=..., max_episode_steps=...)]
* n_envs)`` gives, step for step: the same observations (float32), rewards (float32), dones and
per-env info dicts (MazeEnv's keys, ``TimeLimit.truncated``, and ``terminal_observation`` where
an episode ended), the same ``reset_infos``, and the same seeding (``seed(s)`` then ``reset()``
starts sub-env i from seed ``s + i``). ``distance_to_goal`` is the one exception, by at most an
ulp (see :mod:`soda_bench.envs.vector_env`); no learner reads it. So an SB3 run trains on the
same transitions either way and records the same episodes, only faster.

Gymnasium's vector envs autoreset on the *next* step; SB3's reset in the *same* step (the done
env's returned observation is already the first of its next episode). The translation is one
masked reset in the step where some episode ended: ``reset(options={"reset_mask": dones})``
starts exactly those sub-envs' next episodes (drawing their start poses from their own
generators, as the single env's ``reset()`` does) and leaves the others as they are.

A0 with the analytic caster, kinematic (MazeVectorEnv) or the geared physics robot
(:class:`~soda_bench.envs.physics_vector_env.PhysicsVectorEnv`, which takes its MuJoCo
substeps in one ``mujoco.rollout`` call): continuous actions, the direct physics drive and
the options wrapper keep ``DummyVecEnv`` (:func:`supports_native`, :func:`native_task`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from ...envs.physics_vector_env import PhysicsVectorEnv
from ...envs.registration import make_vector_env
from ...envs.vector_env import INFO_KEYS, MazeVectorEnv
from ...errors import ConfigError

NATIVE_ACTION_TYPES = ("discrete",)  # what MazeVectorEnv steps; the rest stay on DummyVecEnv
_KEYS = (*INFO_KEYS, "TimeLimit.truncated")  # a step's info keys, in DummyVecEnv's order


def supports_native(action_type: str) -> bool:
    """Whether SB3 agents on ``action_type`` ("discrete", "continuous", "options") can learn
    on :func:`make_sb3_vec_env`; the others keep DummyVecEnv."""
    return action_type in NATIVE_ACTION_TYPES


def native_task(task: Mapping[str, Any]) -> bool:
    """Whether a run's task settings (``ExperimentConfig.task_settings()``) have a native
    vector env: the kinematic world (with or without the challenge), or the geared physics
    robot in the exact world."""
    if task.get("dynamics", "kinematic") == "kinematic":
        return set(task) <= {"challenge"}
    return task.get("physics_drive") == "geared" and "challenge" not in task


class MazeSB3VecEnv(VecEnv):
    """An SB3 VecEnv over one native vector env (``venv``: a MazeVectorEnv or a
    PhysicsVectorEnv), with SB3's same-step reset.

    ``venv`` should be built with ``copy=False`` (what :func:`make_sb3_vec_env` does): this
    class copies what it hands out, so the vector env's own arrays can be reused every step.
    Attributes read through :meth:`get_attr` are the vector env's (shared by every sub-env),
    except ``np_random``, which is each sub-env's own generator; :meth:`env_method` calls the
    vector env's method once and gives its result for each index asked for.
    """

    def __init__(self, venv: MazeVectorEnv | PhysicsVectorEnv) -> None:
        if not isinstance(venv, (MazeVectorEnv, PhysicsVectorEnv)):
            raise ConfigError(
                f"MazeSB3VecEnv wraps a MazeVectorEnv or a PhysicsVectorEnv, not "
                f"{type(venv).__name__}"
            )
        self.venv = venv
        n = venv.num_envs
        self._actions: np.ndarray | None = None
        super().__init__(n, venv.single_observation_space, venv.single_action_space)
        self.metadata["render_fps"] = venv.metadata["render_fps"]

    # ------------------------------------------------------------------ reset
    def reset(self) -> np.ndarray:
        """Start an episode in every sub-env, seeded by the last :meth:`seed` (sub-env i with
        seed + i) or, with none since the last reset, from the generators as they are."""
        if any(self._options):
            raise ConfigError(
                f"reset options {self._options!r} are not allowed: MazeEnv takes no reset options"
            )
        seeds = self._seeds
        seed = None if all(s is None for s in seeds) else list(seeds)
        obs, info = self.venv.reset(seed=seed)
        self.reset_infos = self._split(info, range(self.num_envs), None)
        self._reset_seeds()
        self._reset_options()
        return obs.copy()

    # ------------------------------------------------------------------ step
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        actions = self._actions
        if actions is None:
            raise ConfigError("step_wait() called without step_async(actions) before it")
        self._actions = None
        n = self.num_envs
        a = np.asarray(actions)
        if a.shape != (n,):  # e.g. (n, 1) from a policy: one action per env
            a = a.reshape(n) if a.size == n else a
        if a.dtype.kind in "iu" and a.dtype != np.int64:
            a = a.astype(np.int64)
        obs, rewards, terminated, truncated, info = self.venv.step(a)
        # Everything handed out is copied here: a masked reset below (and, with copy=False,
        # the next step) overwrites the vector env's arrays.
        rewards = rewards.astype(np.float32)  # DummyVecEnv's reward buffer is float32
        dones = terminated | truncated
        time_limit = truncated & ~terminated  # SB3's TimeLimit.truncated, as DummyVecEnv's
        infos = self._split(info, range(n), time_limit)
        if dones.any():
            ended = np.flatnonzero(dones)
            for i in ended:
                infos[i]["terminal_observation"] = obs[i].copy()
            obs, reset_info = self.venv.reset(options={"reset_mask": dones.copy()})
            fresh = self._split(reset_info, ended, None)
            for i, d in zip(ended, fresh, strict=True):
                self.reset_infos[i] = d
        return obs.copy(), rewards, dones, infos

    @staticmethod
    def _split(
        info: dict[str, Any], rows: Iterable[int], time_limit: np.ndarray | None
    ) -> list[dict[str, Any]]:
        """Per-env info dicts of ``rows`` from vector infos, values as MazeEnv gives them
        (Python bools and floats; the pose a float64 array, a row of a fresh copy)."""
        rows = list(rows)
        if len(rows) == len(info["time"]):
            pose = list(info["pose"].copy())
            cols = [info[k].tolist() for k in INFO_KEYS[1:]]
        else:
            idx = np.asarray(rows, dtype=np.intp)
            pose = list(info["pose"][idx])  # fancy indexing copies
            cols = [info[k][idx].tolist() for k in INFO_KEYS[1:]]
        if time_limit is None:
            return [dict(zip(INFO_KEYS, row, strict=True)) for row in zip(pose, *cols, strict=True)]
        cols.append(time_limit.tolist())
        return [dict(zip(_KEYS, row, strict=True)) for row in zip(pose, *cols, strict=True)]

    # ------------------------------------------------------------------ the rest of VecEnv
    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> list[None]:
        """No frames: the native vector env renders nothing (render a DummyVecEnv of
        ``render_mode="rgb_array"`` envs)."""
        return [None] * self.num_envs

    def render(self, mode: str | None = None) -> None:
        super().render(mode=mode)  # render_mode is None: SB3 warns and returns None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = self._get_indices(indices)
        if attr_name == "np_random":
            rngs = self.venv.np_random
            return [rngs[i] for i in idx]
        value = getattr(self.venv, attr_name)  # AttributeError as DummyVecEnv's
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        idx = list(self._get_indices(indices))
        if sorted(idx) != list(range(self.num_envs)):
            raise ConfigError(
                f"set_attr({attr_name!r}) on sub-envs {idx} is not allowed: the sub-envs of the "
                "native vector env share their attributes; set it on all (indices=None)"
            )
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        idx = list(self._get_indices(indices))
        if method_name == "render":
            return [None for _ in idx]
        if method_name in ("step", "reset", "close"):
            raise ConfigError(
                f"env_method({method_name!r}) is not allowed: it would act on every sub-env of "
                f"the native vector env; call the VecEnv's own {method_name}()"
            )
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No sub-env is wrapped (no Monitor, no TimeLimit: the vector env keeps the limit)."""
        return [False for _ in self._get_indices(indices)]

    def __repr__(self) -> str:
        return f"MazeSB3VecEnv({self.venv!r})"


def make_sb3_vec_env(
    *,
    layout: Any,
    max_episode_steps: int | None,
    n_envs: int,
    action_type: str = "discrete",
    seed: int | None = None,
    **env_kwargs: Any,
) -> MazeSB3VecEnv:
    """``n_envs`` robots in ``layout`` as one SB3 VecEnv stepped by one compiled call: the
    drop-in for ``DummyVecEnv([lambda: gym.make(sb3_env_id(layout), layout=layout,
    max_episode_steps=max_episode_steps)] * n_envs)``.

    ``action_type`` must be ``"discrete"`` (:func:`supports_native`); ``seed``, if given, seeds
    the first reset as ``VecEnv.seed`` does (an SB3 model given ``seed=`` does this itself).
    ``env_kwargs`` go to the native vector env (start noise, rewards, the task's settings:
    ``dynamics="physics", physics_drive="geared"`` makes it a PhysicsVectorEnv).
    """
    if not supports_native(action_type):
        raise ConfigError(
            f"action_type={action_type!r} is not supported by the native vector env (discrete "
            "A0 only); use DummyVecEnv for continuous and options agents"
        )
    venv = make_vector_env(
        n_envs, layout=layout, max_episode_steps=max_episode_steps, copy=False, **env_kwargs
    )
    assert isinstance(venv, (MazeVectorEnv, PhysicsVectorEnv))  # make_vector_env's two
    env = MazeSB3VecEnv(venv)
    if seed is not None:
        env.seed(seed)
    return env


class KeptVecNormalize(VecNormalize):
    """SB3's VecNormalize whose pickle keeps the env it wraps and its running returns: an SB3
    checkpoint pickles the model with its env, and a resumed run must go on with the same
    statistics and the same robots (SB3's own leaves both out, to be set again by hand)."""

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["class_attributes"]  # the class's members: rebuilt on load
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        import inspect

        self.__dict__.update(state)
        self.class_attributes = dict(inspect.getmembers(self.__class__))
