"""The environment's constants (spec §2–4) and its validated, frozen configuration."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, TypeGuard

import numpy as np

from ..errors import ConfigError
from .challenge import ChallengeSpec, challenge_spec
from .layouts import Layout, describe
from .loading import load_layout

# Robot and sensor (spec §2). robot.xml must agree with ROBOT_RADIUS (a test checks).
ROBOT_RADIUS = 0.2  # m
BEAM_HEIGHT = 0.25  # m above the floor
NUM_BEAMS = 180
BEAM_START_DEG = -89.5  # beam i points at BEAM_START_DEG + i * BEAM_STEP_DEG from the heading
BEAM_STEP_DEG = 1.0
# MAX_RANGE (m), what a beam that hits nothing or drops out reads: the env-agent contract's.
from ..protocol import MAX_RANGE as MAX_RANGE  # noqa: E402

RANGE_RESOLUTION = 0.01  # m
WALL_HEIGHT = 0.5  # m
WALL_BORDER = 0.25  # m, thickness of the frame around the grid

# Motor interface (spec §3): u0 = 250 mm/s drive, u1 = 90 deg/s turn, 10 Hz control.
DRIVE_SPEED = 0.25  # m/s
TURN_RATE = math.pi / 2  # rad/s
CONTROL_DT = 0.1  # s
SUCCESS_TOL = 1e-9  # m: success is distance <= goal radius + this (the shortest route ends on it)
MAX_EPISODE_STEPS = 10_000  # truncation: 1000 s of simulated time (Gymnasium and dm-control)
# Physics substeps per control step: beyond 1000 (a 0.1 ms MuJoCo timestep, 50 times finer
# than the default) a step costs more without being more accurate, and a huge count would
# simply hang the first step.
MAX_PHYSICS_SUBSTEPS = 1000
MAX_PHYSICS_SETTLE = 10  # control periods of 0.1 s with the wheels stopped after each step
HEADING_STEPS = 40  # 360 / 9 deg: the kinematic heading lattice of the discrete actions
DRIVE_STEP = DRIVE_SPEED * CONTROL_DT  # 0.025 m
TURN_STEP = TURN_RATE * CONTROL_DT  # 9 deg

# A0 (spec §3) is part of the env-agent contract.
# Re-exported for the envs (``X as X``: explicitly, as the strict type check asks).
from ..protocol import ACTION_NAMES as ACTION_NAMES  # noqa: E402
from ..protocol import BACKWARD as BACKWARD  # noqa: E402
from ..protocol import FORWARD as FORWARD  # noqa: E402
from ..protocol import LEFT as LEFT  # noqa: E402
from ..protocol import NUM_ACTIONS as NUM_ACTIONS  # noqa: E402
from ..protocol import REVERSE as REVERSE  # noqa: E402
from ..protocol import RIGHT as RIGHT  # noqa: E402

Dynamics = Literal["kinematic", "physics"]
ActionType = Literal["discrete", "continuous"]
Scan = Literal["analytic", "mujoco"]
Drive = Literal["direct", "geared"]
DYNAMICS = ("kinematic", "physics")
# The physics robot's wheel drives (docs/physics.md, "The geared drive"): "direct" wheels of
# their own small inertia, whose 0.5 ms servo MuJoCo's step does not resolve, and "geared"
# ones carrying a gearbox's reflected inertia, whose step converges at 10 substeps.
DRIVES = ("direct", "geared")
ACTION_TYPES = ("discrete", "continuous")
SCANS = ("analytic", "mujoco")


@dataclass(frozen=True)
class MazeConfig:
    """Everything that defines a maze task; the defaults are the paper's T-maze (spec §1–4).

    Args:
        layout: a shipped layout name (``"tmaze"``, ``"plus"``, ...), a path to a layout file,
            a layout string, or a :class:`Layout`.
        dynamics: ``"kinematic"`` (exact 25 mm / 9 deg moves, no inertia, as the paper's Stage
            simulator) or ``"physics"`` (wheel velocity actuators, 0.1 s of MuJoCo time a step).
        action_type: ``"discrete"`` (Discrete(4), A0) or ``"continuous"`` (Box([-1, 1]^2):
            fractions of the drive speed and of the turn rate, applied together for 0.1 s).
        start_position_noise: half-width (m) of a uniform square around the start position;
            any finite size (a start is drawn where the robot can be: see
            :func:`~soda_bench.envs.core.sample_start`).
        start_heading_noise: half-width (rad) of a uniform interval around the start heading,
            at most pi (any heading).
        step_reward: the reward of an ordinary step.
        collision_reward: the reward of a step that collided.
        goal_reward: the reward of the step that reaches the goal.
        physics_substeps: MuJoCo steps per 0.1 s control step in physics mode (1..1000).
        physics_drive: the physics robot's wheel drives: ``"direct"`` (the wheels' own
            inertia behind a stiff servo: 20 substeps are tens of millimetres from converged)
            or ``"geared"`` (a gearbox's reflected inertia, 0.02 kg m^2 a wheel, and point
            contact wheels: within about 1 mm and 0.3 deg of converged at 10 substeps, 0.5 mm
            and 0.13 deg at 20; docs/physics.md).
        physics_settle: control periods of 0.1 s after each step, in physics mode, with the
            wheels commanded to stop before the robot senses (0..10; 0: none, the robot carries
            each step's velocity into the next, docs/physics.md). MuJoCo's clock counts them.
        challenge: the real-world challenge (:mod:`~soda_bench.envs.challenge`): ``None`` or
            ``"none"`` (the exact world), a level (``"easy"``, ``"medium"``, ``"hard"``), a
            :class:`~soda_bench.envs.challenge.ChallengeSpec` or a mapping of its fields.
            Discrete actions only.
        scan: the caster: ``"analytic"`` (compiled 2-D ray casts against the wall boxes the
            MJCF is built from, held beam for beam against MuJoCo by the tests; in physics mode
            from the chassis' tilted pose, :func:`~soda_bench.world.cast_tilted`) or
            ``"mujoco"`` (MuJoCo's rangefinders, the reference; in kinematic mode MuJoCo's
            collision test too). ``None`` picks ``"analytic"``.
    """

    layout: str | Path | Layout = "tmaze"
    dynamics: Dynamics = "kinematic"
    action_type: ActionType = "discrete"
    start_position_noise: float = 0.0
    start_heading_noise: float = 0.0
    step_reward: float = -1.0
    collision_reward: float = -5.0
    goal_reward: float = 0.0
    physics_substeps: int = 20
    physics_settle: int = 0
    physics_drive: Drive = "direct"
    scan: Scan | None = None
    challenge: ChallengeSpec | str | Mapping[str, Any] | None = None
    maze: Layout = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # The one place a task's values are checked; every face (Gymnasium, vector, dm-control,
        # ScanEnv) builds a MazeConfig, so each refuses the same values with the same message.
        for name, choices in (("dynamics", DYNAMICS), ("action_type", ACTION_TYPES)):
            value = getattr(self, name)
            if not (isinstance(value, str) and value in choices):
                raise ConfigError(f"{name}={describe(value)} is not allowed; use one of {choices}")
        value = self.start_position_noise
        if not (is_number(value) and math.isfinite(value) and value >= 0):
            raise ConfigError(
                f"start_position_noise={describe(value)} is not allowed; use a finite number >= 0"
            )
        object.__setattr__(self, "start_position_noise", float(value))
        value = self.start_heading_noise
        # Wider than pi covers headings twice (and a huge one turns the 9 deg lattice to noise).
        if not (is_number(value) and 0 <= value <= math.pi):
            raise ConfigError(
                f"start_heading_noise={describe(value)} is not allowed; use a number in "
                "[0, pi] (pi: any heading)"
            )
        object.__setattr__(self, "start_heading_noise", float(value))
        for name in ("step_reward", "collision_reward", "goal_reward"):
            value = getattr(self, name)
            if not (is_number(value) and math.isfinite(value)):
                raise ConfigError(f"{name}={describe(value)} is not allowed; use a finite number")
            object.__setattr__(self, name, float(value))
        value = self.physics_substeps
        if not is_integer(value) or not 1 <= value <= MAX_PHYSICS_SUBSTEPS:
            raise ConfigError(
                f"physics_substeps={describe(value)} is not allowed; use an integer in "
                f"1..{MAX_PHYSICS_SUBSTEPS}"
            )
        object.__setattr__(self, "physics_substeps", int(value))
        value = self.physics_settle
        if not is_integer(value) or not 0 <= value <= MAX_PHYSICS_SETTLE:
            raise ConfigError(
                f"physics_settle={describe(value)} is not allowed; use an integer in "
                f"0..{MAX_PHYSICS_SETTLE} (control periods of 0.1 s with the wheels stopped)"
            )
        if value and self.dynamics != "physics":
            raise ConfigError(
                f"physics_settle={describe(value)} is not allowed with dynamics="
                f"{describe(self.dynamics)}: a kinematic step ends at rest; use "
                "dynamics='physics' or physics_settle=0"
            )
        object.__setattr__(self, "physics_settle", int(value))
        value = self.physics_drive
        if not (isinstance(value, str) and value in DRIVES):
            raise ConfigError(
                f"physics_drive={describe(value)} is not allowed; use one of {DRIVES}"
            )
        if value != "direct" and self.dynamics != "physics":
            raise ConfigError(
                f"physics_drive={describe(value)} is not allowed with dynamics="
                f"{describe(self.dynamics)}: the kinematic robot has no wheels to drive; use "
                "dynamics='physics' or physics_drive='direct'"
            )
        if self.scan is None:
            object.__setattr__(self, "scan", "analytic")
        elif not (isinstance(self.scan, str) and self.scan in SCANS):
            raise ConfigError(
                f"scan={describe(self.scan)} is not allowed; use one of {SCANS} or None"
            )
        spec = challenge_spec(self.challenge)
        if spec.active and self.action_type != "discrete":
            raise ConfigError(
                f"challenge={describe(spec.describe())} is not allowed with action_type="
                f"{describe(self.action_type)}: the challenge perturbs A0 commands; use "
                "action_type='discrete'"
            )
        if spec.perturbs and self.dynamics != "physics":
            raise ConfigError(
                f"challenge={describe(spec.describe())} is not allowed with dynamics="
                f"{describe(self.dynamics)}: it perturbs the robot's physical parameters "
                "(wheel radius, friction, mass, servo gain), which the kinematic world does not "
                "have; use dynamics='physics'"
            )
        object.__setattr__(self, "challenge", spec)
        object.__setattr__(self, "maze", load_layout(self.layout, robot_radius=ROBOT_RADIUS))


CONFIG_FIELDS = tuple(f.name for f in fields(MazeConfig) if f.init)


def is_number(value: Any) -> bool:
    """A real number (Python's or numpy's), not a bool: ``True`` is no reward."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def is_integer(value: Any) -> TypeGuard[int | np.integer[Any]]:
    """An integer (Python's or numpy's), not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def config_from(
    owner: str,
    options: Mapping[str, Any],
    *,
    also: Iterable[str] = (),
    fixed: Mapping[str, Any] | None = None,
) -> MazeConfig:
    """``MazeConfig(**fixed, **options)``, with an unknown option named next to the allowed
    ones (the ``also`` options are the caller's own; ``fixed`` fields are the caller's to set)
    instead of Python's bare TypeError."""
    fixed = dict(fixed or {})
    unknown = [k for k in options if k not in CONFIG_FIELDS or k in fixed]
    if unknown:
        allowed = ", ".join([*also, *(f for f in CONFIG_FIELDS if f not in fixed)])
        raise ConfigError(
            f"{owner} got an unknown option {describe(unknown[0])}; allowed: {allowed}"
        )
    return MazeConfig(**fixed, **options)
