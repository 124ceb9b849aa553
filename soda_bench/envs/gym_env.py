"""The maze as a Gymnasium env: a thin wrapper over :class:`~soda_bench.envs.core.MazeSim`."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..errors import ConfigError, EpisodeOver
from .challenge import ChallengeSpec
from .config import (
    MAX_RANGE,
    NUM_ACTIONS,
    NUM_BEAMS,
    ActionType,
    Drive,
    Dynamics,
    MazeConfig,
    Scan,
    config_from,
    is_integer,
)
from .core import MazeSim
from .generate import MazeFamily, is_spec, parse_family
from .layouts import Layout, describe
from .loading import load_layout

if TYPE_CHECKING:
    from typing_extensions import Never  # typing's own from Python 3.11

    from .render import MazeRenderer

MIN_RENDER_SIZE = 16  # pixels a side: smaller frames show nothing of the maze


class MazeEnv(gym.Env[np.ndarray, Any]):
    r"""
    ## Description

    A differential-drive robot with a 180-beam laser rangefinder must drive from the start to
    the goal of a maze: the task of Provost, Kuipers & Miikkulainen (2006), "Developing
    navigation behavior through self-organizing distinctive-state abstraction" (spec §1–4).
    The default is their T-maze, 10 m × 6 m, start at (1, 5) facing east, goal a 0.5 m disc
    at (5, 0.5) at the foot of the stem. Every maze is data: a layout (a shipped name, a file,
    a string or a generated spec) that is compiled to MJCF; the robot is a disk of radius
    0.2 m. The simulation is :class:`~soda_bench.envs.core.MazeSim`, which the dm-control task
    (:mod:`soda_bench.envs.dmc`) wraps too: the two faces give the same episodes.

    ## Action Space

    With ``action_type="discrete"`` (default), ``Discrete(4)``, the paper's A0:

    | Num | Action | Per step (0.1 s) |
    |-----|--------------|-----------------|
    | 0   | forward      | 25 mm           |
    | 1   | backward     | 25 mm           |
    | 2   | turn left    | 9 deg           |
    | 3   | turn right   | 9 deg           |

    With ``action_type="continuous"``, ``Box(-1, 1, (2,), float32)``: (u, s), fractions of
    the drive speed 0.25 m/s and of the turn rate 90 deg/s, applied together for 0.1 s (the
    exact unicycle arc in kinematic mode).

    ## Observation Space

    ``Box(0, 8, (180,), float32)``: the ranges in metres, beam 0 on the robot's right and
    counter-clockwise 1 deg apart (beam i at -89.5 + i deg), rounded to 10 mm, 8 m where
    nothing is hit. The robot's own body is never hit.

    ## Rewards

    The reward of a step is one of three terms (``core.reward_for``), reported in ``info``:

    - ``reward_time``: ``step_reward`` (-1) for an ordinary step;
    - ``reward_collision``: ``collision_reward`` (-5) instead, for a step that collided (in
      kinematic mode the move is then not applied: the robot stays where it was);
    - ``reward_goal``: ``goal_reward`` (0) instead, for the step that reaches the goal.

    The three sum to the reward. ``info`` also carries ``pose`` (x, y, heading),
    ``collided``, ``distance_to_goal``, ``is_success`` and ``time``; an env made with
    ``layouts=`` adds ``layout`` (the maze's name) and ``layout_index``.

    ## Starting State

    The layout's start pose, with uniform noise of half-width ``start_position_noise`` (m)
    on the position and ``start_heading_noise`` (rad) on the heading (both 0: every episode
    starts at the same pose), redrawn until the robot is clear of the walls, in the start's
    free region and outside the goal. ``reset(seed=s)`` seeds the noise; an env made with
    ``layouts=`` also draws the episode's maze (reset options ``layout=INDEX`` or
    ``layout_seed=SEED`` name it).

    ## Episode End

    - Termination: the robot's centre is within the goal radius (+1e-9) of the goal.
    - Truncation: the registered ids stop an episode after 10 000 steps (Gymnasium's
      TimeLimit; ``gym.make(id, max_episode_steps=-1)`` makes no time limit).

    A step after termination raises :class:`~soda_bench.errors.EpisodeOver` (a
    ``gymnasium.error.ResetNeeded``) until :meth:`reset`. TimeLimit truncates outside this
    env, which cannot see it: :class:`EpisodeEnds` over ``gym.make(...)`` refuses a step after
    either end (every env the runner hands a learner has it; registered as an additional
    wrapper it would cost the ids their native vector env, which Gymnasium refuses to combine
    with one).

    ## Arguments

    ``gym.make("soda_bench/TMaze-v0", **kwargs)`` or ``MazeEnv(**kwargs)``, keywords only;
    every value is checked when the env is made (one place: :class:`~soda_bench.envs.config.
    MazeConfig`) and a bad one is refused naming it and what is allowed.

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | ``layout`` | ``str``, ``Path`` or ``Layout`` | ``"tmaze"`` | a shipped layout (``soda-bench layouts``), a layout file, a layout string or a generated spec ``"random:seed=N,size=RxC"`` |
    | ``dynamics`` | ``"kinematic"`` or ``"physics"`` | ``"kinematic"`` | exact 25 mm / 9 deg moves with no inertia (the paper's Stage), or wheel velocity actuators and MuJoCo contacts |
    | ``action_type`` | ``"discrete"`` or ``"continuous"`` | ``"discrete"`` | A0 or (u, s) in [-1, 1]^2 |
    | ``render_mode`` | ``None`` or ``"rgb_array"`` | ``None`` | a top-down frame of the maze from :meth:`render` (EGL, OSMesa fallback) |
    | ``render_beams`` | ``bool`` | ``True`` | draw the rangefinder's beams in frames |
    | ``render_size`` | ``(int, int)`` | ``(480, 640)`` | (height, width) in pixels, each 16..1280 (the model's offscreen buffer) |
    | ``start_position_noise`` | ``float`` | ``0.0`` | half-width (m) of the start position's noise, any finite size |
    | ``start_heading_noise`` | ``float`` | ``0.0`` | half-width (rad) of the start heading's noise, 0..pi |
    | ``step_reward`` | ``float`` | ``-1.0`` | the reward of an ordinary step |
    | ``collision_reward`` | ``float`` | ``-5.0`` | the reward of a step that collided |
    | ``goal_reward`` | ``float`` | ``0.0`` | the reward of the step that reaches the goal |
    | ``physics_substeps`` | ``int`` | ``20`` | MuJoCo steps of 5 ms per 0.1 s step in physics mode, 1..1000 |
    | ``physics_settle`` | ``int`` | ``0`` | physics mode: 0.1 s periods after each step with the wheels stopped, so the robot senses at rest, 0..10 (``docs/physics.md``) |
    | ``physics_drive`` | ``"direct"`` or ``"geared"`` | ``"direct"`` | physics mode's wheel drives: the wheels' own inertia behind a stiff servo, or a gearbox's reflected inertia (converges at 10 substeps; ``docs/physics.md``) |
    | ``scan`` | ``"analytic"``, ``"mujoco"`` or ``None`` | ``None`` | the caster: compiled 2-D ray casts against the wall boxes (in physics mode from the tilted chassis; held beam for beam against MuJoCo by the tests) or MuJoCo's rangefinders (in kinematic mode its collision test too); ``None``: analytic |
    | ``challenge`` | ``None``, ``"none"``, ``"easy"``, ``"medium"``, ``"hard"``, a ``ChallengeSpec`` or a mapping of its fields | ``None`` | the real-world challenge (``docs/robustness.md``): noisy, dropped and stuck ranges, wheel slip, lost and repeated commands, observation and action delays, a noisy start; seeded by ``reset(seed=...)``; discrete actions only |
    | ``layouts`` | list of layouts, a family spec or ``None`` | ``None`` | mazes to draw each episode's from (``"random:seed=0..199,size=3x3"``: a generated family); ``None``: ``layout`` only |

    ## Version History

    Every id is versioned (``registration.VERSION``); a change that alters any episode of an
    id bumps its version and is listed here and in CHANGELOG.md.

    - v0 (2026-12-13, 0.1.0): ``TMaze``, ``PlusMaze``, ``LMaze``, ``LoopMaze``,
      ``Corridor``. Changes since that change no episode of a valid use: ``ShortCorridor-v0``
      (an easy layout for the baselines); the native vector env (``make_vec``); the reward
      terms in ``info``; the ``*Continuous-v0`` ids; a step after termination refused
      (``EpisodeOver``; it had been undefined); ``MazeLadder-L1..L4-v0`` and
      ``MazeFamily-v0`` with ``layouts=`` and the reset options ``layout`` /
      ``layout_seed``; every setting a typed keyword (unknown keywords were, and are, refused
      naming the allowed ones); the ``challenge`` keyword (default ``None``: every
      episode as before) and the ``TMaze-easy-v0``, ``TMaze-medium-v0``, ``TMaze-hard-v0``
      ids.
    """

    # Not a ClassVar: gymnasium.Env declares metadata an instance attribute.
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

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
        step_reward: float = -1.0,
        collision_reward: float = -5.0,
        goal_reward: float = 0.0,
        physics_substeps: int = 20,
        physics_settle: int = 0,
        physics_drive: Drive = "direct",
        scan: Scan | None = None,
        challenge: ChallengeSpec | str | Mapping[str, Any] | None = None,
        layouts: str | Sequence[str | Path | Layout] | None = None,
        **unknown: Never,  # none: refused below, naming the allowed keywords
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
                step_reward=step_reward,
                collision_reward=collision_reward,
                goal_reward=goal_reward,
                physics_substeps=physics_substeps,
                physics_settle=physics_settle,
                physics_drive=physics_drive,
                scan=scan,
                challenge=challenge,
                **unknown,
            ),
            also=("render_mode", "render_beams", "render_size", "layouts"),
        )
        self.sim = MazeSim(self.config)
        self._choices = _layout_choices(layouts)
        self._sims: OrderedDict[int, tuple[MazeConfig, MazeSim]] = OrderedDict()
        self._current: int | None = None  # the index into layouts of this episode's maze
        self.render_mode = render_mode
        self.render_beams = bool(render_beams)
        self.render_size = self._check_render_size(render_size)
        self._renderer: MazeRenderer | None = None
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
        assert self._choices is not None  # called only for an env made with layouts=
        choices = self._choices
        n = choices.count if isinstance(choices, MazeFamily) else len(choices)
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
            assert self._choices is not None  # called only for an env made with layouts=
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

            self._renderer = MazeRenderer(self.sim.view()[0], *self.render_size)
        return self._renderer.render(
            self.sim.view()[1], beams=self.render_beams, markers=self.render_markers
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

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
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


def _layout_choices(layouts: Any) -> Sequence[Any] | MazeFamily | None:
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
