"""The one simulation core: pose, A0 and continuous steps in both dynamics modes, collisions,
the 180-beam scan, reward and success. The Gymnasium env and the dm-control task both wrap it.

Kinematic mode steps through the compiled world of :mod:`soda_bench.world`: the pose lives on an
exact lattice while discrete actions are used (the heading an integer count of 9 deg turns, the
position the start plus integer counts of 25 mm moves along the 20 lattice directions), so a
probe followed by its reverse returns to the bit-identical pose and scan. The caster and the
collision test are the analytic ones (``scan="analytic"``, the default) or MuJoCo's
(``scan="mujoco"``, the reference). With the analytic caster the MjData is brought up to date
only when something reads it: :attr:`MazeSim.data`, :meth:`MazeSim.sync` (renderers, the
dm-control Physics' readers). Physics mode is all MuJoCo.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import mujoco
import numpy as np

from .. import noise as nz
from .. import world as kw
from ..errors import ConfigError
from ..jit import compiled
from ..noise import copy_noise
from .challenge import ChallengeSpec, noise_state, robot_factors
from .config import (
    ACTION_NAMES,
    BACKWARD,
    CONTROL_DT,
    DRIVE_SPEED,
    FORWARD,
    LEFT,
    MAX_RANGE,
    NUM_ACTIONS,
    NUM_BEAMS,
    RIGHT,
    ROBOT_RADIUS,
    SUCCESS_TOL,
    TURN_RATE,
    MazeConfig,
)
from .layouts import describe
from .mjcf import beam_angles, compile_model, wall_geoms

_START_TRIES = 10_000


def sample_start(
    config: MazeConfig,
    rng: np.random.Generator | None,
    collides: Callable[[float, float, float], bool],
) -> tuple[float, float, float]:
    """An episode's start pose (x, y, heading): the layout's start, perturbed by the config's
    start noise when ``rng`` is given, redrawn until it is a pose the robot can be in.

    A noisy start is uniform over the poses within the noise of the layout's start that lie in
    the start's connected free region (:attr:`Layout.start_region`), outside the goal region
    and clear of the walls (``collides(x, y, heading)`` False): a start beyond the walls, in a
    walled-off room or already at the goal is drawn again. The square of the position noise is
    first clipped to the region's bounding box (where it sticks out), so that a noise far
    larger than the maze still finds a start in a few draws.

    The one place the start is drawn, so that every env that steps this task (the single env,
    the native vector env) draws the same start from the same generator: one
    ``rng.uniform(-1, 1, size=3)`` per try, up to 10 000 tries. Without noise (or ``rng``) the
    start is checked once and nothing is drawn. Raises ConfigError when no try is a start.
    """
    layout = config.maze
    x0, y0, th0 = layout.start
    noise, heading_noise = start_noise(config)
    noisy = rng is not None and (noise > 0 or heading_noise > 0)
    # Per axis: x0 + u * noise while the noise interval lies inside the region's box (the
    # draws of a small noise are unchanged by the clipping), else uniform over their overlap.
    bx0, by0, bx1, by1 = layout.start_region_bounds
    x_lo, x_hi = max(x0 - noise, bx0), min(x0 + noise, bx1)
    y_lo, y_hi = max(y0 - noise, by0), min(y0 + noise, by1)
    clip_x = (x_lo, x_hi) != (x0 - noise, x0 + noise)
    clip_y = (y_lo, y_hi) != (y0 - noise, y0 + noise)
    gx, gy = layout.goal
    goal_r = layout.goal_radius + SUCCESS_TOL
    region = layout.start_region
    for _ in range(_START_TRIES if noisy else 1):
        x, y, th = x0, y0, th0
        if noisy:
            assert rng is not None  # noisy needs it
            dx, dy, dth = rng.uniform(-1.0, 1.0, size=3)
            x = x_lo + (dx + 1.0) * 0.5 * (x_hi - x_lo) if clip_x else x0 + dx * noise
            y = y_lo + (dy + 1.0) * 0.5 * (y_hi - y_lo) if clip_y else y0 + dy * noise
            th += dth * heading_noise
        if (
            layout.cell_of(x, y) in region
            and math.hypot(x - gx, y - gy) > goal_r
            and not collides(x, y, th)
        ):
            return float(x), float(y), float(th)
    raise ConfigError(
        f"start_position_noise={noise:g}: no start pose clear of the walls, in the start's free "
        f"region and outside the goal found within {noise:g} m of {layout.start[:2]} in "
        f"{_START_TRIES} draws; use a smaller start_position_noise"
    )


def start_noise(config: MazeConfig) -> tuple[float, float]:
    """The start noise of a task (position m, heading rad): the larger of the config's own
    and its challenge's, each."""
    ch = config.challenge
    assert isinstance(ch, ChallengeSpec)  # MazeConfig made it one
    return (
        max(config.start_position_noise, ch.start_position_noise),
        max(config.start_heading_noise, ch.start_heading_noise),
    )


def make_world(config: MazeConfig) -> kw.World:
    """The compiled world of a maze task: the MJCF's wall boxes, the beams, goal and rewards."""
    layout = config.maze
    return kw.make_world(
        wall_geoms(layout),
        np.array(beam_angles()),
        robot_radius=ROBOT_RADIUS,
        goal=layout.goal,
        success_radius=layout.goal_radius + SUCCESS_TOL,
        start_heading=layout.start[2],
        step_reward=config.step_reward,
        collision_reward=config.collision_reward,
        goal_reward=config.goal_reward,
    )


@compiled()
def _analytic_step(flat_world, state, a, raw, ranges):
    # The one Python -> compiled call of an analytic A0 step (few plain arrays dispatch fastest).
    return kw.step(kw.unpack_world(flat_world), state, a, raw, ranges)


@compiled()
def _noisy_analytic_step(flat_world, state, a, raw, ranges, flat_noise):
    # The same under the challenge: its state packed too (nz.pack_noise).
    world, noise = kw.unpack_world(flat_world), nz.unpack_noise(flat_noise)
    return nz.noisy_step(world, state, a, raw, ranges, noise)


class StepResult(NamedTuple):
    """What one control step did."""

    reward: float
    collided: bool
    success: bool


def reward_for(config: MazeConfig, collided: bool, success: bool) -> float:
    """The reward of a control step (spec §4): the goal reward on the step that reaches the
    goal (whether or not it collided), else the collision reward if it collided, else the step
    reward. The one formula of the Python faces: :meth:`MazeSim.step` and the dm-control
    task's ``get_reward`` both call it (compiled loops use its twin, ``world.reward_of``)."""
    if success:
        return config.goal_reward
    return config.collision_reward if collided else config.step_reward


# What a physics state is for a batched stepper: everything MjData carries from one substep to
# the next when the solver starts cold.
FULL_PHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS


def a0_twist(a: int) -> tuple[float, float]:
    """The twist (m/s forward, rad/s to the left) an A0 action commands (spec §3)."""
    return (
        DRIVE_SPEED * ((a == FORWARD) - (a == BACKWARD)),
        TURN_RATE * ((a == LEFT) - (a == RIGHT)),
    )


def _step_results(config: MazeConfig) -> tuple[StepResult, ...]:
    """The four results a step can have, indexed by its step code (bit 0 collided, bit 1
    reached the goal): built once per sim, so that a step only picks one."""
    return tuple(
        StepResult(reward_for(config, bool(c & 1), bool(c & 2)), bool(c & 1), bool(c & 2))
        for c in range(4)
    )


class MazeSim:
    """A robot in a maze, stepped at 10 Hz; owns no RNG and no episode bookkeeping.

    ``model`` and ``data`` may be given (the dm-control Physics owns its own); otherwise they
    are compiled from the config's layout. The caster is ``config.scan``.
    """

    def __init__(
        self,
        config: MazeConfig,
        *,
        model: mujoco.MjModel | None = None,
        data: mujoco.MjData | None = None,
        reset: bool = True,
    ) -> None:
        if not isinstance(config, MazeConfig):
            raise ConfigError(f"config={describe(config)} is not allowed; use a MazeConfig")
        self.config = config
        self.layout = config.maze
        # A physics sim that casts analytically and compiles its own model steps one without
        # the beam sites (mjcf.build_mjcf); renderers get a full twin of it (view()).
        self._lean = model is None and config.dynamics == "physics" and config.scan == "analytic"
        if model is None:
            model = compile_model(self.layout, drive=config.physics_drive, beams=not self._lean)
        self.model = model
        self._view: tuple[mujoco.MjModel, mujoco.MjData] | None = None
        self._data = mujoco.MjData(model) if data is None else data
        m = model
        self._chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
        self.robot_radius = float(m.geom_size[self._chassis][0])
        self._physics = config.dynamics == "physics"
        self._discrete = config.action_type == "discrete"
        self._analytic = config.scan == "analytic"
        if self._physics:
            m.opt.timestep = CONTROL_DT / config.physics_substeps
        else:
            # Kinematic mode only needs chassis-wall contacts: switch the floor's channel off so
            # that any contact at all is a collision.
            floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
            m.geom_contype[floor] = 0
            m.geom_conaffinity[floor] = 0
        left = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "wheel_left")
        wheel = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "wheel_left")
        self._half_track = float(m.body_pos[left][1])
        self._wheel_radius = float(m.geom_size[wheel][0])
        self._sensor_flag = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        self._goal = self.layout.goal
        self.success_radius = self.layout.goal_radius + SUCCESS_TOL  # m, inclusive
        self.world = make_world(config)
        self._results = _step_results(config)
        self._flat_world = kw.pack_world(self.world)
        self._state = kw.new_state()
        self._raw = np.empty(NUM_BEAMS, dtype=np.float64)  # unrounded ranges
        self._ranges = np.empty(NUM_BEAMS, dtype=np.float32)
        self._stale = False  # the MjData lags the pose (analytic caster); see sync()
        spec = config.challenge
        assert isinstance(spec, ChallengeSpec)  # MazeConfig made it one
        # The challenge's noise, stuck beams and delay lines (soda_bench.noise, compiled): what
        # the robot reads and does departs from the exact world, which the sim keeps stepping
        # underneath. Its pose and _raw stay the truth; _ranges is what the robot reads.
        self._flat_noise, self._noise = nz.pack_noise(noise_state(spec))
        self._challenged = spec.active
        # A perturbed robot (physics only, MazeConfig checks): its nominal parameters, which
        # each episode's start scales (robot_factors).
        self._nominal = self._robot_parameters() if spec.perturbs else None
        self._walk: dict[str, float] = {}  # a random walk's deviations, episode to episode
        self._factors: dict[str, float] = {}  # this episode's robot (robot_factors)
        if reset:
            self.reset()
        else:  # bind to data that already holds a state (a copy); see restore_state
            kw.set_origin(self._state, *self.layout.start)
            np.copyto(self._ranges, self._data.sensordata[:NUM_BEAMS], casting="same_kind")

    def state(self) -> dict[str, Any]:
        """What MjData does not hold: the world state (pose and lattice) and the scan."""
        state: dict[str, Any] = {
            "world": self._state.copy(),
            "raw": self._raw.copy(),
            "ranges": self._ranges.copy(),
            "stale": self._stale,
        }
        if self._challenged:
            state["noise"] = copy_noise(self._noise)
        if self._nominal is not None:  # the robot, which a model rebuilt from the config lacks
            state["robot"] = {"walk": dict(self._walk), "factors": dict(self._factors)}
        return state

    def carry_state(self) -> dict[str, Any] | None:
        """What this sim carries from one episode to the next (a random walk's robot), as
        JSON-able values for an agent's checkpoint; None when it carries nothing."""
        spec = self.config.challenge
        assert isinstance(spec, ChallengeSpec)  # MazeConfig made it one
        if self._nominal is None or spec.perturb != "random_walk":
            return None
        return {"walk": dict(self._walk)}

    def load_carry_state(self, state: dict[str, Any] | None) -> None:
        """Take back :meth:`carry_state` (a resumed run's env goes on from its robot)."""
        walk = (state or {}).get("walk", {})
        if not isinstance(walk, dict) or not all(
            isinstance(k, str) and isinstance(v, (int, float)) for k, v in walk.items()
        ):
            raise ConfigError(f"an env's carried state {state!r} is not a random walk's")
        self._walk = {k: float(v) for k, v in walk.items()}

    def restore_state(self, state: dict[str, Any]) -> None:
        """Take over :meth:`state` from another sim whose MjData this sim's data copies."""
        self._state[:] = state["world"]
        self._raw[:] = state["raw"]
        self._ranges[:] = state["ranges"]
        self._stale = state["stale"]
        if self._nominal is not None:
            self._walk = dict(state["robot"]["walk"])
            self._set_robot(dict(state["robot"]["factors"]), scratch=True)
        if self._challenged:
            for mine, theirs in zip(self._noise, state["noise"], strict=True):
                mine[...] = theirs

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_flat_world"]  # rebuilt from the world on the other side
        del state["_flat_noise"]  # and packed again from the noise's values
        if state.get("_view") is not None:  # a renderer's twin: rebuilt when asked for
            state["_view"] = None
            state["_stale"] = True
        state.pop("_results", None)  # and from the config
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._flat_world = kw.pack_world(self.world)
        self._flat_noise, self._noise = nz.pack_noise(self._noise)
        self._results = _step_results(self.config)

    # ------------------------------------------------------------------ MjData
    @property
    def bound_data(self) -> mujoco.MjData:
        """The MjData this sim steps, as it is (it may lag the pose; see :attr:`data`)."""
        return self._data

    @property
    def data(self) -> mujoco.MjData:
        """The MjData, brought up to date with the pose first (see :meth:`sync`)."""
        if self._stale:
            self.sync()
        return self._data

    def sync(self) -> None:
        """Bring the MjData's pose, kinematics and rangefinders up to the core's pose (and a
        lean physics sim's view, :meth:`view`). The analytic caster leaves them behind for
        speed; renderers and readers call this."""
        if self._stale:
            if not self._physics:  # in physics the MjData holds the pose
                self._write_pose(*self._pose3())
            for m, d in [(self.model, self._data)] + ([self._view] if self._view else []):
                if d is not self._data:
                    d.qpos[:] = self._data.qpos
                    d.time = self._data.time
                    if self._nominal is not None:  # this episode's perturbed wheels
                        m.geom_size[:] = self.model.geom_size
                        m.body_pos[:] = self.model.body_pos
                mujoco.mj_kinematics(m, d)
                mujoco.mj_camlight(m, d)  # the tracking and top cameras
                mujoco.mj_sensorPos(m, d)
            self._stale = False

    def view(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The model and data a renderer draws, synced: the sim's own, or for a lean physics
        sim (which steps a model without the beam sites) a full twin at the sim's pose, its
        rangefinders drawing the analytic scan's rays (held to them beam for beam)."""
        if self._lean and self._view is None:
            model = compile_model(self.layout, drive=self.config.physics_drive)
            self._view = (model, mujoco.MjData(model))
            self._stale = True
        self.sync()
        return self._view if self._view is not None else (self.model, self._data)

    def _pose3(self) -> tuple[float, float, float]:
        s = self._state
        return float(s[kw.X]), float(s[kw.Y]), float(s[kw.TH])

    # ------------------------------------------------------------------ state
    def reset(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Put the robot at the start pose (perturbed when the config has noise and ``rng``
        is given), zero the clock and return the scan (a view; copy it to keep it). With a
        challenge, its noise for the episode is seeded from ``rng`` (after the start)."""
        pose = sample_start(self.config, rng, self._collides_at)
        seed = None
        if self._challenged and rng is not None:
            seed = int(rng.integers(2**63))
        return self.reset_to(*pose, noise_seed=seed)

    def reset_to(
        self, x: float, y: float, th: float, *, noise_seed: int | None = None
    ) -> np.ndarray:
        """:meth:`reset` at the pose (x, y, heading) instead of the start (the caller checks
        that the robot may be there: :meth:`collides_at`); a challenge's noise is seeded
        with ``noise_seed`` (None: 0)."""
        m, d = self.model, self._data
        if self._nominal is not None:  # this episode's robot, before its state is set
            assert isinstance(self.config.challenge, ChallengeSpec)
            self._set_robot(robot_factors(self.config.challenge, noise_seed, self._walk))
        mujoco.mj_resetData(m, d)
        kw.set_origin(self._state, x, y, th)
        d.time = 0.0
        self._write_pose(x, y, th)
        if self._analytic:
            kw.reset_scan(self.world, self._state, self._raw, self._ranges)
            self._stale = True
        else:
            mujoco.mj_forward(m, d)
            self._read_sensors()
        if self._challenged:
            nz.reset_noise(self._noise, nz.noise_key(noise_seed or 0))
            nz.observe(self._noise, self._raw, self._ranges)
        return self._ranges

    def _robot_parameters(self) -> dict[str, Any]:
        """The nominal values of what a challenge may perturb (see :meth:`_set_robot`)."""
        m = self.model
        wheels = []
        for name in ("wheel_left", "wheel_right"):
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            # A cylinder's bounding sphere spans its half-length too; the geared drive's
            # point-contact wheel is a sphere, bounded by its radius.
            half = m.geom_size[g][1] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER else 0
            wheels.append((g, b, float(m.geom_size[g][0]), float(half)))
        robot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")
        return {
            "wheels": wheels,
            "axle_z": float(m.body_pos[wheels[0][1]][2]),
            "friction": float(m.geom_friction[wheels[0][0]][0]),
            "robot": robot,
            "mass": float(m.body_mass[robot]),
            "inertia": m.body_inertia[robot].copy(),
            "kv": m.actuator_gainprm[:, 0].copy(),
        }

    def _set_robot(self, factors: dict[str, float], *, scratch: bool = False) -> None:
        """Scale the robot's nominal parameters by ``factors`` (a challenge's
        :func:`~soda_bench.envs.challenge.robot_factors`): the wheels' radius (their axles at
        that height, so they stay on the floor; the controller keeps the nominal radius), the
        wheels' friction, the chassis' mass and inertia, the servos' gain. MuJoCo derives its
        constants on a data it overwrites: the sim's own before a reset, a ``scratch`` one
        when the sim's data holds a state to keep."""
        m, nom = self.model, self._nominal
        assert nom is not None
        self._factors = dict(factors)
        r = factors.get("wheel_radius", 1.0)
        mu = factors.get("wheel_friction", 1.0)
        for g, b, radius, half in nom["wheels"]:
            m.geom_size[g][0] = radius * r
            m.geom_rbound[g] = math.hypot(radius * r, half)  # the broadphase's bound
            m.body_pos[b][2] = nom["axle_z"] * r
            m.geom_friction[g][0] = nom["friction"] * mu
        mass = factors.get("chassis_mass", 1.0)
        m.body_mass[nom["robot"]] = nom["mass"] * mass
        m.body_inertia[nom["robot"]] = nom["inertia"] * mass
        kv = nom["kv"] * factors.get("actuator_gain", 1.0)
        m.actuator_gainprm[:, 0] = kv
        m.actuator_biasprm[:, 2] = -kv
        # the constants derived from masses and geometry
        mujoco.mj_setConst(m, mujoco.MjData(m) if scratch else self._data)

    def _write_pose(self, x: float, y: float, th: float) -> None:
        qpos = self._data.qpos
        qpos[0] = x
        qpos[1] = y
        qpos[2] = 0.0
        qpos[3] = math.cos(th / 2)
        qpos[4] = qpos[5] = 0.0
        qpos[6] = math.sin(th / 2)

    def _collides_at(self, x: float, y: float, th: float) -> bool:
        """Would the chassis touch a wall at (x, y, th)? Leaves qpos at that pose."""
        if self._analytic:
            return bool(kw.disk_collides(self.world.walls, x, y, self.robot_radius))
        self._write_pose(x, y, th)
        return self._mujoco_collides()

    def _mujoco_collides(self) -> bool:
        """MuJoCo's kinematics and contacts at the current qpos; True if the chassis touches."""
        m, d = self.model, self._data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        if not self._physics:
            return d.ncon > 0  # the floor is off: every contact is chassis-wall
        return self._chassis_contact()

    def _chassis_contact(self) -> bool:
        n = self._data.ncon
        return n > 0 and bool((self._data.contact.geom[:n] == self._chassis).any())

    def _read_sensors(self) -> np.ndarray:
        """MuJoCo's rangefinders at the current kinematics; round to 10 mm, no hit -> 8 m.

        The rangefinders' cutoff already clamps far hits to 8 m; only MuJoCo's -1 for a beam
        that hits nothing (possible in a user's layout open to the sky) needs mapping. The
        rounding is the same arithmetic as the analytic caster's.
        """
        mujoco.mj_sensorPos(self.model, self._data)
        raw = self._raw
        raw[:] = self._data.sensordata[:NUM_BEAMS]
        np.copyto(raw, MAX_RANGE, where=raw < 0)
        kw.round_scan(raw, self._ranges)
        return self._ranges

    def scan_at(self, x: float, y: float, th: float, *, raw: bool = False) -> np.ndarray:
        """The scan (a copy) the robot would read at (x, y, th), rounded unless ``raw``; the
        robot stays where it is. Uses the config's caster."""
        if self._analytic:
            out = np.empty(NUM_BEAMS)
            kw.cast(self.world, x, y, th, out)
        else:
            d = self._data
            saved = d.qpos.copy()
            self._write_pose(x, y, th)
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_sensorPos(self.model, d)
            out = d.sensordata[:NUM_BEAMS].copy()
            out[out < 0] = MAX_RANGE
            d.qpos[:] = saved
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_sensorPos(self.model, d)
        if raw:
            return out
        rounded = np.empty(NUM_BEAMS, dtype=np.float32)
        kw.round_scan(out, rounded)
        return rounded

    def collides_at(self, x: float, y: float, th: float = 0.0) -> bool:
        """Would the robot at (x, y) touch a wall? Uses the config's collision test; the robot
        stays where it is."""
        if self._analytic:
            return self._collides_at(x, y, th)
        d = self._data
        saved = d.qpos.copy()
        try:
            return self._collides_at(x, y, th)
        finally:
            d.qpos[:] = saved
            mujoco.mj_kinematics(self.model, d)

    # ------------------------------------------------------------------ readers
    @property
    def ranges(self) -> np.ndarray:
        """The latest scan: float32[180], metres, beam order right to left (a view). With a
        challenge, what the robot reads (noisy, delayed); :attr:`true_ranges` is the truth."""
        return self._ranges

    @property
    def true_ranges(self) -> np.ndarray:
        """The exact scan at the pose, rounded to 10 mm (a copy): :attr:`ranges` without the
        challenge."""
        out = np.empty(NUM_BEAMS, dtype=np.float32)
        kw.round_scan(self._raw, out)
        return out

    @property
    def raw_ranges(self) -> np.ndarray:
        """The latest scan before rounding (float64[180], a view)."""
        return self._raw

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, y, heading) in metres and radians, heading wrapped to [-pi, pi)."""
        if self._physics:
            q = self._data.qpos
            x, y = float(q[0]), float(q[1])
            th = math.atan2(2 * (q[3] * q[6] + q[4] * q[5]), 1 - 2 * (q[5] ** 2 + q[6] ** 2))
        else:
            x, y, th = self._pose3()
        return x, y, (th + math.pi) % (2 * math.pi) - math.pi

    def within_goal(self, x: float, y: float) -> bool:
        """Is (x, y) in the goal region (the success test of every step)?"""
        return math.hypot(x - self._goal[0], y - self._goal[1]) <= self.success_radius

    @property
    def distance_to_goal(self) -> float:
        x, y, _ = self.pose
        return math.hypot(x - self._goal[0], y - self._goal[1])

    @property
    def is_success(self) -> bool:
        x, y, _ = self.pose
        return self.within_goal(x, y)

    @property
    def time(self) -> float:
        return float(self._data.time)

    # ------------------------------------------------------------------ stepping
    def check_action(self, action: Any) -> int | np.ndarray:
        """The action in canonical form, or a ConfigError that says what is allowed."""
        if self._discrete:
            if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
                a = int(action)
            elif (
                isinstance(action, np.ndarray)
                and action.shape in ((), (1,))
                and action.dtype.kind in "iu"
            ):
                a = int(action.reshape(()))
            else:
                a = -1
            if not 0 <= a < NUM_ACTIONS:
                raise ConfigError(
                    f"action {describe(action)} is not allowed: discrete actions are the "
                    "integers 0..3 ("
                    + ", ".join(f"{i} {n}" for i, n in enumerate(ACTION_NAMES))
                    + ")"
                )
            return a
        arr: np.ndarray | None
        try:
            arr = np.asarray(action)
            # Numbers only: numpy would read "0.5" or True as 0.5 and 1.0.
            arr = arr.astype(np.float64) if arr.dtype.kind in "iuf" else None
        except (TypeError, ValueError, OverflowError):
            arr = None
        if (
            arr is None
            or arr.shape != (2,)
            or not np.isfinite(arr).all()
            or np.abs(arr).max() > 1.0
        ):
            raise ConfigError(
                f"action {describe(action)} is not allowed: continuous actions are 2 finite "
                "numbers in [-1, 1] (fraction of the drive speed, fraction of the turn rate)"
            )
        return arr

    def step(self, action: Any) -> StepResult:
        """Apply one 0.1 s control step and return its reward, collision and success."""
        # The hot path (a plain int A0 action) skips the general check.
        a = (
            action
            if self._discrete and type(action) is int and 0 <= action < NUM_ACTIONS
            else self.check_action(action)
        )
        if self._challenged:
            assert type(a) is int  # a challenge is for discrete actions: MazeConfig checks
            return self._challenged_step(a)
        d = self._data
        if self._physics:
            if type(a) is int:
                v, w = a0_twist(a)
            else:
                assert isinstance(a, np.ndarray)  # check_action's continuous action
                v, w = a[0] * DRIVE_SPEED, a[1] * TURN_RATE
            collided = self._physics_step(v, w)
            x, y = float(d.qpos[0]), float(d.qpos[1])
        elif type(a) is int and self._analytic:
            code = _analytic_step(self._flat_world, self._state, a, self._raw, self._ranges)
            self._stale = True
            d.time += CONTROL_DT
            return self._results[code]
        else:
            if type(a) is int:
                collided = self._mujoco_lattice_step(a)
            else:
                assert isinstance(a, np.ndarray)  # check_action's continuous action
                collided = self._arc_step(float(a[0]), float(a[1]))
            d.time += CONTROL_DT
            x, y = float(self._state[kw.X]), float(self._state[kw.Y])
        return self._results[bool(collided) | (self.within_goal(x, y) << 1)]

    def _challenged_step(self, chosen: int) -> StepResult:
        """A step under the challenge: the command the robot executes for ``chosen`` (lost,
        repeated, delayed, slipping), the exact world's step of it, then what it reads. The
        analytic caster's is one compiled call (:func:`soda_bench.noise.noisy_step`, which
        the compiled agent loops call too); the other paths draw the same command and
        observation from the same compiled code around their own step."""
        d = self._data
        if self._analytic and not self._physics:
            code = _noisy_analytic_step(
                self._flat_world, self._state, chosen, self._raw, self._ranges, self._flat_noise
            )
            self._stale = True
            d.time += CONTROL_DT
            return self._results[code]
        a, scale = nz.command(self._noise, chosen)
        drive = (a == FORWARD) - (a == BACKWARD)
        turn = (a == LEFT) - (a == RIGHT)
        if self._physics:
            # a lost command: the wheels told to stop
            collided = self._physics_step(DRIVE_SPEED * drive * scale, TURN_RATE * turn * scale)
        else:
            if a < 0:  # it stands still: nothing moves, nothing collides
                collided = False
            elif scale == 1.0:
                collided = self._mujoco_lattice_step(a)
            else:  # slip: the move of (scale x 25 mm) or (scale x 9 deg), off the lattice
                collided = self._arc_step(float(drive * scale), float(turn * scale))
            d.time += CONTROL_DT
        nz.observe(self._noise, self._raw, self._ranges)
        x, y, _ = self.pose
        return self._results[bool(collided) | (self.within_goal(x, y) << 1)]

    def robot(self) -> kw.Robot | None:
        """This sim as a compiled loop steps it (views of its own buffers), or None when its
        steps are not the analytic kinematic A0 steps (physics, ``scan="mujoco"``, continuous
        actions, a challenge: its agents take the reference path). A loop that stepped it must
        call :meth:`advance_clock` with its steps."""
        if self._physics or not self._analytic or not self._discrete:
            return None
        noise = self._noise if self._challenged else None  # None: the loops' exact build
        return kw.Robot(self.world, self._state, self._raw, self._ranges, noise)

    def advance_clock(self, steps: int) -> None:
        """Account for ``steps`` A0 steps that a compiled loop took on :meth:`robot`."""
        d = self._data
        d.time = kw.clock_after(d.time, steps, CONTROL_DT)  # the sums of stepping one at a time
        self._stale = True

    def _mujoco_lattice_step(self, a: int) -> bool:
        """The reference A0 step: the same lattice pose, MuJoCo's collision and rangefinders."""
        self.sync()
        token = kw.advance(self._state, a)
        self._write_pose(*self._pose3())
        if token >= 0 and self._mujoco_collides():
            kw.undo(self._state, token)
            self._write_pose(*self._pose3())
            mujoco.mj_kinematics(self.model, self._data)
            return True  # the scan is unchanged: the robot did not move
        mujoco.mj_kinematics(self.model, self._data)
        self._read_sensors()
        return False

    def _arc_step(self, u: float, s: float) -> bool:
        """A continuous step: the exact unicycle arc of (u * 0.25 m/s, s * 90 deg/s) for 0.1 s."""
        x, y, th = self._pose3()
        v, w = u * DRIVE_SPEED, s * TURN_RATE
        if abs(w) > 1e-12:
            nx = x + v / w * (math.sin(th + w * CONTROL_DT) - math.sin(th))
            ny = y - v / w * (math.cos(th + w * CONTROL_DT) - math.cos(th))
        else:
            nx, ny = x + v * CONTROL_DT * math.cos(th), y + v * CONTROL_DT * math.sin(th)
        nth = th + w * CONTROL_DT
        if not self._analytic:
            self.sync()
        if v != 0.0 and self._collides_at(nx, ny, nth):
            if not self._analytic:
                self._write_pose(x, y, th)
                mujoco.mj_kinematics(self.model, self._data)
            return True
        st = self._state
        st[kw.X], st[kw.Y], st[kw.TH] = nx, ny, nth
        st[kw.LATTICE] = 0.0  # the next discrete step starts a new lattice here
        if self._analytic:
            kw.reset_scan(self.world, st, self._raw, self._ranges)  # off the lattice: cos/sin
            self._stale = True
        else:
            self._write_pose(nx, ny, nth)
            mujoco.mj_kinematics(self.model, self._data)
            self._read_sensors()
        return False

    def _physics_step(self, v: float, w: float) -> bool:
        """One control step of wheel speeds for (v, w), then ``physics_settle`` control
        periods with the wheels told to stop; True if the chassis touched a wall in any."""
        collided = self._drive(*self.wheel_commands(v, w))
        for _ in range(self.config.physics_settle):
            collided = self._drive(0.0, 0.0) or collided
        if self._analytic:
            self._cast_tilted()
        else:
            self._read_sensors()
        return collided

    def get_physics_state(self, out: np.ndarray) -> None:
        """MuJoCo's full physics state of the robot (``mjSTATE_FULLPHYSICS``: the clock, qpos,
        qvel) into ``out``: what a batched stepper (the physics vector env's
        ``mujoco.rollout``) starts this robot's next control step from."""
        mujoco.mj_getState(self.model, self._data, out, FULL_PHYSICS)

    def finish_physics_step(self, state: np.ndarray, collided: bool) -> StepResult:
        """End a control step that a batched stepper took for this sim: ``state`` is where
        the robot's substeps left it (from :meth:`get_physics_state`'s state, this sim's
        commands and substeps, with this sim's model), ``collided`` their contact verdict on
        every state but this last one. The last state's verdict, the scan and the result are
        this sim's own, as :meth:`step` gives them (a lean sim of a drive whose solver starts
        each substep cold, the geared one: then the state is all MjData carries)."""
        m, d = self.model, self._data
        cold = m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_WARMSTART
        assert self._lean and cold and not self._challenged  # the physics vector env checks
        mujoco.mj_setState(m, d, state, FULL_PHYSICS)
        mujoco.mj_kinematics(m, d)
        if not collided:
            collided = kw.geom_collides(
                self.world.walls, d.geom_xpos, self._chassis, self.robot_radius
            )
        self._cast_tilted()
        return self._results[bool(collided) | (self.within_goal(d.qpos[0], d.qpos[1]) << 1)]

    def wheel_commands(self, v: float, w: float) -> tuple[float, float]:
        """The wheel speed commands (rad/s, left and right) of a twist: ``v`` m/s forward,
        ``w`` rad/s to the left, for the nominal wheels (a perturbed robot's controller does
        not know its wheels changed)."""
        r, b = self._wheel_radius, self._half_track
        return (v - w * b) / r, (v + w * b) / r

    def _cast_tilted(self) -> None:
        """The analytic scan of the physics pose at the current kinematics: from the chassis
        geom's centre (the beam sites' own point) along its tilted frame, as MuJoCo's
        rangefinders cast (held beam for beam, tests/test_physics.py). The rangefinders are
        left behind until :meth:`sync`."""
        d, g = self._data, self._chassis
        xpos = d.geom_xpos[g]
        kw.cast_tilted(self.world, xpos[0], xpos[1], d.geom_xmat[g], self._raw)
        kw.round_scan(self._raw, self._ranges)
        self._stale = True

    def _drive(self, left: float, right: float) -> bool:
        """0.1 s of MuJoCo with these wheel speed commands (rad/s); True on chassis contact.

        The contact verdict is the chassis sphere against the wall boxes in MuJoCo's own
        sphere-box arithmetic (:func:`soda_bench.world.disk_collides`, at the sphere's centre,
        which the walls' height always spans), on the state each substep starts from, as
        MuJoCo's contacts of that substep are: :meth:`_drive_reference` reads those contacts
        and is held equal to this, verdict for verdict (tests/test_physics.py); this one skips
        the contact list, about 2 µs a substep."""
        m, d = self.model, self._data
        d.ctrl[0], d.ctrl[1] = left, right
        walls, r, g, xpos = self.world.walls, self.robot_radius, self._chassis, d.geom_xpos
        step, collides = mujoco.mj_step, kw.geom_collides
        # Rangefinders are only read at the end of the step: skip them in the substeps (a
        # lean model has none to skip).
        if not self._lean:
            m.opt.disableflags |= self._sensor_flag
        collided = False
        try:
            for k in range(self.config.physics_substeps):
                step(m, d)
                # mj_step's kinematics are those of the state it started from: from the second
                # substep on that is the state the previous substep ended in. The first one
                # started from the previous step's end, which that step already checked.
                if k and not collided:
                    collided = collides(walls, xpos, g, r)
        finally:
            if not self._lean:
                m.opt.disableflags &= ~self._sensor_flag
        # The state the step ended in, which no mj_step looked at: its contact is this step's.
        mujoco.mj_kinematics(m, d)
        return bool(collided or collides(walls, xpos, g, r))

    def _drive_reference(self, left: float, right: float) -> bool:
        """:meth:`_drive` with MuJoCo's own contact list as the verdict: the reference."""
        m, d = self.model, self._data
        d.ctrl[0], d.ctrl[1] = left, right
        m.opt.disableflags |= self._sensor_flag
        collided = False
        try:
            for k in range(self.config.physics_substeps):
                mujoco.mj_step(m, d)
                if k and not collided and self._chassis_contact():
                    collided = True
        finally:
            m.opt.disableflags &= ~self._sensor_flag
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        return collided or self._chassis_contact()

    def info(self, result: StepResult | None = None) -> dict[str, Any]:
        """The per-step facts both wrappers report (spec §2), with the reward split into terms
        that sum to the reward: time (every step but the goal step), collision (the extra
        penalty of a colliding step) and goal."""
        x, y, th = self.pose
        dist = math.hypot(x - self._goal[0], y - self._goal[1])
        cfg = self.config
        collided = result is not None and result.collided
        success = result.success if result is not None else self.within_goal(x, y)
        stepped = result is not None
        return {
            "pose": np.array([x, y, th]),
            "collided": collided,
            "distance_to_goal": dist,
            "is_success": success,
            "time": float(self._data.time),
            "reward_time": cfg.step_reward if stepped and not success else 0.0,
            "reward_collision": (
                cfg.collision_reward - cfg.step_reward if collided and not success else 0.0
            ),
            "reward_goal": cfg.goal_reward if stepped and success else 0.0,
        }
