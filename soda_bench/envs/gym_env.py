"""The maze as a Gymnasium env: a thin wrapper over :class:`~soda_bench.envs.core.MazeSim`."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..errors import ConfigError, EpisodeOver
from .config import (
    MAX_RANGE,
    NUM_ACTIONS,
    NUM_BEAMS,
    ActionType,
    Dynamics,
    MazeConfig,
    config_from,
    is_integer,
)
from .core import MazeSim
from .generate import MazeFamily, is_spec, parse_family
from .layouts import Layout, describe, load_layout

MIN_RENDER_SIZE = 16  # pixels a side: smaller frames show nothing of the maze


class MazeEnv(gym.Env[np.ndarray, Any]):
    """A differential-drive robot with a 180-beam rangefinder in a maze (spec §1–4).

    Observation: ``float32[180]`` ranges in metres (beam 0 on the robot's right, counter-
    clockwise, 1 deg apart), rounded to 10 mm, 8 m where nothing is hit.

    Actions: ``Discrete(4)`` A0 = forward 25 mm, backward 25 mm, turn left 9 deg, turn right
    9 deg; or with ``action_type="continuous"`` ``Box([-1, 1]^2)``: fractions of 0.25 m/s and of
    90 deg/s applied together for 0.1 s.

    Reward: -1 a step, -5 for a step that collided (the robot then stays where it was in
    kinematic mode), 0 for the step that reaches the goal, which terminates the episode:
    stepping on after that raises :class:`~soda_bench.errors.EpisodeOver` (a
    ``gymnasium.error.ResetNeeded``) until :meth:`reset`. Registered ids truncate after
    10 000 steps (``gym.make(id, max_episode_steps=-1)``, as Gymnasium documents it, makes no
    time limit). Gymnasium's TimeLimit truncates outside this env, so it cannot see a
    truncation: :class:`EpisodeEnds` over ``gym.make(...)`` refuses a step after either end
    (every env the runner hands a learner has it; registering it as an additional wrapper
    would cost the ids their native vector env, which Gymnasium refuses to combine with one).
    ``info`` carries ``pose`` (x, y, heading), ``collided``, ``distance_to_goal``,
    ``is_success``, ``time`` and the reward terms ``reward_time``, ``reward_collision`` and
    ``reward_goal``, which sum to the reward.

    Args:
        layout: a shipped layout name, a layout file path, a layout string, or a Layout.
        dynamics: ``"kinematic"`` (default) or ``"physics"``.
        action_type: ``"discrete"`` (default) or ``"continuous"``.
        render_mode: ``None`` or ``"rgb_array"`` (a top-down frame of the maze).
        render_beams: draw the rangefinder beams in rendered frames (True or False).
        render_size: (height, width) of rendered frames in pixels, each at least 16 and at
            most the model's offscreen buffer (1280, robot.xml's ``<global offwidth
            offheight>``); checked when the env is made.
        start_position_noise: half-width (m) of uniform noise on the start position.
        start_heading_noise: half-width (rad) of uniform noise on the start heading.
        **config: further :class:`~soda_bench.envs.config.MazeConfig` fields (rewards, ...).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        *,
        layout: str | Path | Layout = "tmaze",
        dynamics: Dynamics = "kinematic",
        action_type: ActionType = "discrete",
        render_mode: str | None = None,
        render_beams: bool = True,
        render_size: tuple[int, int] = (480, 640),
        start_position_noise: float = 0.0,
        start_heading_noise: float = 0.0,
        layouts: str | Sequence[str | Path | Layout] | None = None,
        **config: Any,
    ) -> None:
        if render_mode is not None and not (
            isinstance(render_mode, str) and render_mode in self.metadata["render_modes"]
        ):
            raise ConfigError(
                f"render_mode={describe(render_mode)} is not allowed; use None or 'rgb_array'"
            )
        if not isinstance(render_beams, (bool, np.bool_)):
            raise ConfigError(
                f"render_beams={describe(render_beams)} is not allowed; use True or False"
            )
        self.config = config_from(
            "MazeEnv",
            dict(
                layout=layout,
                dynamics=dynamics,
                action_type=action_type,
                start_position_noise=start_position_noise,
                start_heading_noise=start_heading_noise,
                **config,
            ),
            also=("render_mode", "render_beams", "render_size"),
        )
        self.sim = MazeSim(self.config)
        self._choices = _layout_choices(layouts)
        self._sims: OrderedDict[int, tuple[MazeConfig, MazeSim]] = OrderedDict()
        self._current: int | None = None  # the index into layouts of this episode's maze
        self.render_mode = render_mode
        self.render_beams = bool(render_beams)
        self.render_size = self._check_render_size(render_size)
        self._renderer = None
        self._terminated = False  # the last step reached the goal: reset before stepping on
        # Poses (x, y, heading) drawn as red arrows in rendered frames (e.g. decision points).
        self.render_markers: list[tuple[float, float, float]] = []
        self.observation_space = spaces.Box(0.0, MAX_RANGE, shape=(NUM_BEAMS,), dtype=np.float32)
        if self.config.action_type == "discrete":
            self.action_space = spaces.Discrete(NUM_ACTIONS)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def _check_render_size(self, size: Any) -> tuple[int, int]:
        """``size`` as (height, width), refused now rather than at the first frame: MuJoCo
        renders into the model's offscreen buffer, which bounds each side."""
        m = self.sim.model.vis.global_
        high, wide = int(m.offheight), int(m.offwidth)
        ok = (
            (isinstance(size, (tuple, list)) or (isinstance(size, np.ndarray) and size.ndim == 1))
            and len(size) == 2
            and all(is_integer(v) for v in size)
            and MIN_RENDER_SIZE <= size[0] <= high
            and MIN_RENDER_SIZE <= size[1] <= wide
        )
        if not ok:
            raise ConfigError(
                f"render_size={describe(size)} is not allowed; use a (height, width) pair of "
                f"integers, height in {MIN_RENDER_SIZE}..{high} and width in "
                f"{MIN_RENDER_SIZE}..{wide} (MuJoCo's offscreen buffer)"
            )
        return int(size[0]), int(size[1])

    @property
    def layout(self) -> Layout:
        return self.config.maze

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` (an integer >= 0) reseeds the start noise.

        MazeEnv takes no reset options; a SyncVectorEnv's ``reset_mask``, which it forwards to
        every sub-env it resets, is ignored.
        """
        if seed is not None:
            if not is_integer(seed) or seed < 0:
                raise ConfigError(
                    f"seed={describe(seed)} is not allowed; use None or an integer >= 0"
                )
            seed = int(seed)
        allowed = ("reset_mask",) if self._choices is None else ("reset_mask", *LAYOUT_OPTIONS)
        if options is not None:
            if not isinstance(options, dict):
                raise ConfigError(
                    f"options={describe(options)} is not allowed; use None or a dict of "
                    f"{', '.join(allowed[1:]) or 'nothing (this env has one maze)'}"
                )
            extra = [k for k in options if k not in allowed]
            if extra:
                what = (
                    "MazeEnv.reset takes no options (use None; layout and layout_seed are for "
                    "an env made with layouts=)"
                    if self._choices is None
                    else f"use {', '.join(LAYOUT_OPTIONS)}"
                )
                raise ConfigError(f"reset option {describe(extra[0])} is not allowed; {what}")
        super().reset(seed=seed)
        if self._choices is not None:
            self._switch(self._pick(options or {}))
        self._terminated = False
        obs = self.sim.reset(self.np_random).copy()
        info = self.sim.info()
        if self._choices is not None:
            info["layout"] = self.layout.name
            info["layout_index"] = self._current
        return obs, info

    def _pick(self, options: dict[str, Any]) -> int:
        """This episode's maze: ``options["layout"]`` (an index into layouts) or
        ``options["layout_seed"]`` (a generated family's seed), else drawn uniformly."""
        n = len(self._choices)
        if "layout" in options and "layout_seed" in options:
            raise ConfigError("reset options layout and layout_seed both name the maze; give one")
        if "layout" in options:
            i = options["layout"]
            if not is_integer(i) or not 0 <= i < n:
                raise ConfigError(
                    f"reset option layout={describe(i)} is not allowed; use an index 0..{n - 1}"
                )
            return int(i)
        if "layout_seed" in options:
            if not isinstance(self._choices, MazeFamily):
                raise ConfigError(
                    "reset option layout_seed is for a generated family (layouts='random:"
                    "seed=A..B,...'); this env's layouts are a list: use layout=INDEX"
                )
            s = options["layout_seed"]
            return self._choices.index_of(int(s) if is_integer(s) else s)
        return int(self.np_random.integers(n))

    def _switch(self, i: int) -> None:
        """Play maze ``i`` of layouts from now on (its sim built once, the last few kept)."""
        if i == self._current:
            return
        if i not in self._sims:
            cfg = replace(self.config, layout=self._choices[i])
            self._sims[i] = (cfg, MazeSim(cfg))
            while len(self._sims) > MAX_CACHED_SIMS:
                self._sims.popitem(last=False)
        self._sims.move_to_end(i)
        self.config, self.sim = self._sims[i]
        self._current = i
        if self._renderer is not None:  # another maze: another model to render
            self._renderer.close()
            self._renderer = None

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._terminated:
            # Stepping on would run an episode past its goal (rewards after the end): a
            # learner's bookkeeping bug that Gymnasium leaves undefined, refused here.
            raise EpisodeOver(
                "MazeEnv.step() called after the episode terminated (the robot reached the "
                "goal); call reset() first"
            )
        result = self.sim.step(action)
        self._terminated = result.success
        return self.sim.ranges.copy(), result.reward, result.success, False, self.sim.info(result)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:  # lazily, so that an unrendered env pickles into workers
            from .render import MazeRenderer

            self._renderer = MazeRenderer(self.sim.model, *self.render_size)
        self.sim.sync()
        return self._renderer.render(
            self.sim.data, beams=self.render_beams, markers=self.render_markers
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # GL contexts do not pickle
        return state


class EpisodeEnds(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Refuses a step after the episode ended, terminated or truncated, until ``reset``.

    Put outermost (over Gymnasium's TimeLimit, which truncates), so that a learner that steps
    on after a truncation gets :class:`~soda_bench.errors.EpisodeOver` instead of steps that
    belong to no episode (Gymnasium leaves them undefined): ``EpisodeEnds(gym.make(id))``, as
    the runner does for every env it hands a learner.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self._ended: str | None = None

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        self._ended = None
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._ended is not None:
            raise EpisodeOver(f"step() called after the episode {self._ended}; call reset() first")
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated:
            self._ended = "terminated (the robot reached the goal)"
        elif truncated:
            self._ended = "was truncated (it reached its step limit)"
        return obs, reward, terminated, truncated, info


# A MazeEnv made with several mazes keeps the sims of its last few (each costs an MJCF build).
MAX_CACHED_SIMS = 32
LAYOUT_OPTIONS = ("layout", "layout_seed")


def _layout_choices(layouts: Any) -> Sequence[Any] | None:
    """The mazes an env draws its episodes from: None (one maze), a list of layout specs
    (each checked now), or a generated family's string (``"random:seed=0..199,size=4x4"``)."""
    if layouts is None:
        return None
    if isinstance(layouts, str):
        if not is_spec(layouts):
            raise ConfigError(
                f"layouts={describe(layouts)} is not allowed; use a list of layouts, or a "
                "generated family such as 'random:seed=0..199,size=4x4'"
            )
        return parse_family(layouts)
    if isinstance(layouts, (list, tuple)) and layouts:
        for k, spec in enumerate(layouts):
            try:
                load_layout(spec)
            except ConfigError as err:
                raise ConfigError(f"layouts[{k}]: {err}") from None
        return list(layouts)
    raise ConfigError(
        f"layouts={describe(layouts)} is not allowed; use None, a non-empty list of layouts, "
        "or a generated family such as 'random:seed=0..199,size=4x4'"
    )
