"""The real-world challenge: what an imperfect laser and imperfect wheels do to the robot.

A :class:`ChallengeSpec` says how far the robot is from the exact world of the paper's
simulator: noisy, dropped and stuck range readings, wheel slip, dropped and repeated
commands, observation and action delays, a noisy start. :data:`LEVELS` names seven frozen
values: ``none`` (today's exact world, the default), ``easy``, ``medium`` and ``hard``, and
for MuJoCo's dynamics ``physics-easy``, ``physics-medium`` and ``physics-hard`` (a perturbed
robot too); their values and the reasons for them are in ``docs/robustness.md``. The spec is
the Real-World RL suite's (Dulac-Arnold et al. 2020: ``noise_spec``, ``delay_spec``, combined
challenge levels) cut to this robot: a 180-beam rangefinder read at 10 mm and a robot that
moves 25 mm or turns 9 deg a step.

A spec is applied by compiled code (:mod:`soda_bench.noise`), one robot at a time: the
simulation core (:class:`~soda_bench.envs.core.MazeSim`) calls it, so every face that steps
the core (the Gymnasium env, the dm-control task, :class:`~soda_bench.envs.scan_env.ScanEnv`
and so every agent) sees the same challenge, and the compiled agent loops call the same code.
Its noise comes from a generator seeded at each episode's reset from the episode's own
generator, so the same seed gives the same noise, and a run resumed at an episode boundary
(every checkpoint is one) plays the noise of the uninterrupted run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..noise import Noise, make_noise
from .layouts import describe

MAX_DELAY = 20  # steps (2 s): a longer delay is no longer a robot's, it is another task
MAX_STUCK_STEPS = 100  # steps (10 s)
MAX_RANGE_NOISE_MM = 1000.0  # 1 m of noise on an 8 m sensor read at 10 mm: nothing left
MAX_PERTURBATION = 0.5  # a robot half again (or half) as heavy, as grippy, ...: still this robot
# The robot's physical parameters a challenge may perturb (physics mode only).
PERTURBED = ("wheel_radius", "wheel_friction", "chassis_mass", "actuator_gain")
SCHEDULERS = ("constant", "uniform", "random_walk")
WALK_STEP = 0.25  # a random walk's step: this share of its bound, each episode


@dataclass(frozen=True)
class ChallengeSpec:
    """How the robot departs from the exact world; every default is today's exact world.

    Observation (the 180 range readings, each step):
        range_noise_mm: standard deviation (mm) of Gaussian noise added to each true range,
            before the 10 mm rounding and the [0, 8 m] clip.
        drop_prob: probability that a beam returns no echo this step; it then reads the
            sensor's maximum, 8 m, as a beam that hits nothing does (what a real scanner
            reports for a missing echo: an agent cannot tell a dropout from open space).
        stuck_prob: probability that a working beam sticks this step: it then repeats the
            reading it gave last, for ``stuck_steps`` steps.
        stuck_steps: how long a stuck beam holds (steps, >= 1 when ``stuck_prob`` > 0).
        obs_delay: the agent reads the scan of this many steps ago (the episode's first scan
            while there is none that old).

    Action (the A0 command, each step):
        slip_drive: relative standard deviation of the distance a drive step covers (25 mm
            times 1 + slip_drive * N(0, 1), clipped to [0, 2] times).
        slip_turn: the same for the angle a turn covers (9 deg).
        drop_action_prob: probability that the command is lost: the robot stands still for
            the step.
        repeat_action_prob: probability that the robot repeats the command it executed last
            instead of the new one (the first step of an episode has none to repeat).
        action_delay: the robot executes the command of this many steps ago (it stands still
            for the episode's first steps).

    Start:
        start_position_noise: half-width (m) of a uniform square around the start position
            (the env's own start noise, :class:`~soda_bench.envs.config.MazeConfig`; the larger
            of the two is used).
        start_heading_noise: half-width (rad) of a uniform interval around the start heading.

    The robot (MuJoCo's dynamics only: ``dynamics="physics"``), the Real-World RL suite's
    ``perturb_spec`` cut to this robot; each a relative change in [-0.5, 0.5] of its nominal
    value, set at each episode's start by ``perturb``:
        wheel_radius: both wheels' radius (the robot's controller still assumes the nominal
            one, so a step covers more or less ground).
        wheel_friction: the wheels' sliding friction with the floor.
        chassis_mass: the chassis' mass and inertia.
        actuator_gain: the wheel servos' velocity gain.
        perturb: ``"constant"`` (every episode's robot is nominal times 1 + the value),
            ``"uniform"`` (each episode draws 1 + U(-|value|, |value|), from its seed) or
            ``"random_walk"`` (each episode moves the last one's robot by N(0, (|value| / 4)^2),
            held within 1 ± |value|: a robot that drifts, from 1 at the first episode).
    """

    range_noise_mm: float = 0.0
    drop_prob: float = 0.0
    stuck_prob: float = 0.0
    stuck_steps: int = 0
    obs_delay: int = 0
    slip_drive: float = 0.0
    slip_turn: float = 0.0
    drop_action_prob: float = 0.0
    repeat_action_prob: float = 0.0
    action_delay: int = 0
    start_position_noise: float = 0.0
    start_heading_noise: float = 0.0
    wheel_radius: float = 0.0
    wheel_friction: float = 0.0
    chassis_mass: float = 0.0
    actuator_gain: float = 0.0
    perturb: str = "uniform"

    def __post_init__(self) -> None:
        # The one place a challenge's values are checked: every face builds one through here.
        def number(name: str, lo: float, hi: float, allowed: str) -> None:
            v = getattr(self, name)
            if not (
                isinstance(v, (int, float, np.integer, np.floating))
                and not isinstance(v, (bool, np.bool_))
                and math.isfinite(v)
                and lo <= v <= hi
            ):
                raise ConfigError(f"challenge {name}={describe(v)} is not allowed; use {allowed}")
            object.__setattr__(self, name, float(v))

        def integer(name: str, hi: int) -> None:
            v = getattr(self, name)
            if (
                not isinstance(v, (int, np.integer))
                or isinstance(v, (bool, np.bool_))
                or not 0 <= v <= hi
            ):
                raise ConfigError(
                    f"challenge {name}={describe(v)} is not allowed; use an integer in 0..{hi}"
                )
            object.__setattr__(self, name, int(v))

        number(
            "range_noise_mm",
            0.0,
            MAX_RANGE_NOISE_MM,
            f"a number of mm in [0, {MAX_RANGE_NOISE_MM:g}]",
        )
        for name in ("drop_prob", "stuck_prob", "drop_action_prob", "repeat_action_prob"):
            number(name, 0.0, 1.0, "a probability in [0, 1]")
        for name in ("slip_drive", "slip_turn"):
            number(name, 0.0, 1.0, "a relative standard deviation in [0, 1]")
        number("start_position_noise", 0.0, math.inf, "a finite number of metres >= 0")
        number("start_heading_noise", 0.0, math.pi, "a number of radians in [0, pi]")
        for name in PERTURBED:
            number(
                name,
                -MAX_PERTURBATION,
                MAX_PERTURBATION,
                f"a relative change in [-{MAX_PERTURBATION:g}, {MAX_PERTURBATION:g}]",
            )
        if not (isinstance(self.perturb, str) and self.perturb in SCHEDULERS):
            raise ConfigError(
                f"challenge perturb={describe(self.perturb)} is not allowed; use one of "
                f"{SCHEDULERS}"
            )
        integer("stuck_steps", MAX_STUCK_STEPS)
        integer("obs_delay", MAX_DELAY)
        integer("action_delay", MAX_DELAY)
        if self.stuck_prob > 0 and self.stuck_steps == 0:
            raise ConfigError(
                f"challenge stuck_prob={self.stuck_prob:g} needs stuck_steps >= 1 (how long a "
                "stuck beam holds)"
            )
        if self.drop_action_prob + self.repeat_action_prob > 1.0:
            raise ConfigError(
                f"challenge drop_action_prob={self.drop_action_prob:g} and repeat_action_prob="
                f"{self.repeat_action_prob:g} add up to more than 1; each step's command is "
                "lost, repeated or executed"
            )

    @property
    def perturbs(self) -> bool:
        """Whether it perturbs the robot's physical parameters (physics mode only)."""
        return any(getattr(self, name) for name in PERTURBED)

    @property
    def active(self) -> bool:
        """Whether anything departs from the exact world (``none`` is not active)."""
        return self != NONE

    @property
    def level(self) -> str | None:
        """The level this spec is, or None for a spec of its own."""
        return next((name for name, spec in LEVELS.items() if spec == self), None)

    def describe(self) -> str:
        """The level's name, or the fields that differ from ``none``."""
        if self.level is not None:
            return self.level
        return ", ".join(
            f"{f.name}={v:g}" if not isinstance(v, str) else f"{f.name}={v}"
            for f in fields(self)
            if (v := getattr(self, f.name)) != getattr(NONE, f.name)
        )

    def to_dict(self) -> dict[str, float | int | str]:
        """Its fields; the robot's (newer than the rest) only where they are set, so that a
        challenge of noise alone keeps the dict, and the GNG cache keys, it always had."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name not in ROBOT_FIELDS or getattr(self, f.name) != getattr(NONE, f.name)
        }


FIELDS = tuple(f.name for f in fields(ChallengeSpec))
ROBOT_FIELDS = (*PERTURBED, "perturb")
NONE = ChallengeSpec()
# Grounded in the sensor's datasheet and the robot's steps: docs/robustness.md says why each.
LEVELS: dict[str, ChallengeSpec] = {
    "none": NONE,
    "easy": ChallengeSpec(
        range_noise_mm=5.0,
        drop_prob=0.001,
        slip_drive=0.02,
        slip_turn=0.02,
        start_position_noise=0.0125,
        start_heading_noise=math.radians(4.5),
    ),
    "medium": ChallengeSpec(
        range_noise_mm=15.0,
        drop_prob=0.01,
        stuck_prob=0.002,
        stuck_steps=3,
        slip_drive=0.05,
        slip_turn=0.05,
        drop_action_prob=0.01,
        repeat_action_prob=0.01,
        start_position_noise=0.025,
        start_heading_noise=math.radians(9.0),
    ),
    "hard": ChallengeSpec(
        range_noise_mm=30.0,
        drop_prob=0.05,
        stuck_prob=0.01,
        stuck_steps=5,
        obs_delay=1,
        slip_drive=0.1,
        slip_turn=0.1,
        drop_action_prob=0.05,
        repeat_action_prob=0.05,
        action_delay=1,
        start_position_noise=0.05,
        start_heading_noise=math.radians(18.0),
    ),
}
# The robot at each level (MuJoCo's dynamics only, docs/robustness.md says why each): the
# level's sensor, commands and start, without the command slip (a physics robot's wheels slip
# for themselves), and its wheels, floor, load and battery perturbed per episode (drifting at
# hard).
_ROBOT_AT: dict[str, dict[str, Any]] = {
    "easy": {"wheel_radius": 0.01, "wheel_friction": 0.1, "chassis_mass": 0.05,
             "actuator_gain": 0.05, "perturb": "uniform"},
    "medium": {"wheel_radius": 0.02, "wheel_friction": 0.25, "chassis_mass": 0.1,
               "actuator_gain": 0.1, "perturb": "uniform"},
    "hard": {"wheel_radius": 0.05, "wheel_friction": 0.5, "chassis_mass": 0.25,
             "actuator_gain": 0.2, "perturb": "random_walk"},
}  # fmt: skip
for _level, _robot in _ROBOT_AT.items():
    LEVELS[f"physics-{_level}"] = replace(LEVELS[_level], slip_drive=0.0, slip_turn=0.0, **_robot)


def challenge_spec(value: Any) -> ChallengeSpec:
    """A challenge from what a user gives: None or a level name (``"medium"``), a
    :class:`ChallengeSpec`, or a mapping of its fields (optionally with ``level``, the values
    it starts from: ``{"level": "medium", "obs_delay": 2}``)."""
    if value is None:
        return NONE
    if isinstance(value, ChallengeSpec):
        return value
    if isinstance(value, str):
        if value not in LEVELS:
            raise ConfigError(
                f"challenge={describe(value)} is not allowed; use a level ({', '.join(LEVELS)}), "
                "a ChallengeSpec or a table of its fields"
            )
        return LEVELS[value]
    if isinstance(value, Mapping):
        items = dict(value)
        base = challenge_spec(items.pop("level", "none"))
        unknown = [k for k in items if k not in FIELDS]
        if unknown:
            raise ConfigError(
                f"challenge has no field {describe(unknown[0])}; its fields are level, "
                f"{', '.join(FIELDS)}"
            )
        return replace(base, **items)
    raise ConfigError(
        f"challenge={describe(value)} is not allowed; use a level ({', '.join(LEVELS)}), a "
        "ChallengeSpec or a table of its fields"
    )


def robot_factors(
    spec: ChallengeSpec, seed: int | None, walk: dict[str, float] | None = None
) -> dict[str, float]:
    """This episode's robot: each perturbed parameter's factor on its nominal value, drawn
    from the episode's challenge seed (``None``: nominal, as an env reset without a seed
    starts at the nominal start). A random walk moves ``walk`` (each parameter's deviation,
    carried from episode to episode by the env) one step first."""
    out = {}
    rng = np.random.default_rng([seed, 7]) if seed is not None else None  # its own stream
    for name in PERTURBED:
        x = getattr(spec, name)
        if not x:
            continue
        if spec.perturb == "constant":
            out[name] = 1.0 + x
        elif rng is None:
            out[name] = 1.0
        elif spec.perturb == "uniform":
            out[name] = 1.0 + float(rng.uniform(-abs(x), abs(x)))
        else:
            assert walk is not None, "a random walk needs the walk it goes on from"
            w = walk.get(name, 0.0) + WALK_STEP * abs(x) * float(rng.standard_normal())
            walk[name] = min(max(w, -abs(x)), abs(x))
            out[name] = 1.0 + walk[name]
    return out


def noise_state(spec: ChallengeSpec) -> Noise:
    """The compiled challenge state (:mod:`soda_bench.noise`) of one robot under ``spec``:
    the exact world's inactive one for ``none``."""
    if not spec.active:
        return make_noise(active=False)
    return make_noise(
        range_noise_mm=spec.range_noise_mm,
        drop_prob=spec.drop_prob,
        stuck_prob=spec.stuck_prob,
        stuck_steps=spec.stuck_steps,
        obs_delay=spec.obs_delay,
        slip_drive=spec.slip_drive,
        slip_turn=spec.slip_turn,
        drop_action_prob=spec.drop_action_prob,
        repeat_action_prob=spec.repeat_action_prob,
        action_delay=spec.action_delay,
    )
