"""The environment's constants (spec §2–4) and its validated, frozen configuration."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from .layouts import Layout, load_layout

# Robot and sensor (spec §2). robot.xml must agree with ROBOT_RADIUS (a test checks).
ROBOT_RADIUS = 0.2  # m
BEAM_HEIGHT = 0.25  # m above the floor
NUM_BEAMS = 180
BEAM_START_DEG = -89.5  # beam i points at BEAM_START_DEG + i * BEAM_STEP_DEG from the heading
BEAM_STEP_DEG = 1.0
MAX_RANGE = 8.0  # m; a beam that hits nothing reads this
RANGE_RESOLUTION = 0.01  # m
WALL_HEIGHT = 0.5  # m
WALL_BORDER = 0.25  # m, thickness of the frame around the grid

# Motor interface (spec §3): u0 = 250 mm/s drive, u1 = 90 deg/s turn, 10 Hz control.
DRIVE_SPEED = 0.25  # m/s
TURN_RATE = math.pi / 2  # rad/s
CONTROL_DT = 0.1  # s
SUCCESS_TOL = 1e-9  # m: success is distance <= goal radius + this (the shortest route ends on it)
MAX_EPISODE_STEPS = 10_000  # truncation: 1000 s of simulated time (Gymnasium and dm-control)
HEADING_STEPS = 40  # 360 / 9 deg: the kinematic heading lattice of the discrete actions
DRIVE_STEP = DRIVE_SPEED * CONTROL_DT  # 0.025 m
TURN_STEP = TURN_RATE * CONTROL_DT  # 9 deg

# A0 (spec §3) is part of the env-agent contract.
from ..protocol import (  # noqa: E402, F401 - re-exported for the envs
    ACTION_NAMES,
    BACKWARD,
    FORWARD,
    LEFT,
    NUM_ACTIONS,
    REVERSE,
    RIGHT,
)

Dynamics = Literal["kinematic", "physics"]
ActionType = Literal["discrete", "continuous"]
Scan = Literal["analytic", "mujoco"]
DYNAMICS = ("kinematic", "physics")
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
        start_position_noise: half-width (m) of a uniform square around the start position.
        start_heading_noise: half-width (rad) of a uniform interval around the start heading.
        step_reward / collision_reward / goal_reward: the reward of an ordinary step, of a step
            that collided, and of the step that reaches the goal.
        physics_substeps: MuJoCo steps per 0.1 s control step in physics mode.
        scan: the kinematic mode's caster and collision test: ``"analytic"`` (compiled 2-D
            ray cast and disk-box test against the wall boxes the MJCF is built from, held beam
            for beam against MuJoCo by the tests) or ``"mujoco"`` (MuJoCo's rangefinders and
            collision, the reference). ``None`` picks ``"analytic"`` in kinematic mode and
            ``"mujoco"`` in physics mode, which has no other caster.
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
    scan: Scan | None = None
    maze: Layout = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.dynamics not in DYNAMICS:
            raise ValueError(f"dynamics={self.dynamics!r} is not allowed; use one of {DYNAMICS}")
        if self.action_type not in ACTION_TYPES:
            raise ValueError(
                f"action_type={self.action_type!r} is not allowed; use one of {ACTION_TYPES}"
            )
        for name in ("start_position_noise", "start_heading_noise"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}={value!r} is not allowed; use a finite number >= 0")
        for name in ("step_reward", "collision_reward", "goal_reward"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{name}={value!r} is not allowed; use a finite number")
        value = self.physics_substeps
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"physics_substeps={value!r} is not allowed; use an integer >= 1")
        if self.scan is None:
            default = "analytic" if self.dynamics == "kinematic" else "mujoco"
            object.__setattr__(self, "scan", default)
        elif self.scan not in SCANS:
            raise ValueError(f"scan={self.scan!r} is not allowed; use one of {SCANS} or None")
        elif self.scan == "analytic" and self.dynamics == "physics":
            raise ValueError(
                "scan='analytic' is not allowed with dynamics='physics': the physics mode casts "
                "with MuJoCo (the robot may tilt); use scan='mujoco' or None"
            )
        object.__setattr__(self, "maze", load_layout(self.layout, robot_radius=ROBOT_RADIUS))
