"""The one simulation core: pose, A0 and continuous steps in both dynamics modes, collisions,
the 180-beam scan, reward and success. The Gymnasium env and the dm-control task both wrap it.

Kinematic mode keeps the pose on an exact lattice while discrete actions are used: the heading
is an integer count of 9 deg steps and the position is the start plus integer counts of 25 mm
moves along each of the 20 lattice directions. A probe followed by its reverse therefore returns
to the bit-identical pose, and so to the identical scan, whatever the order of moves.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import mujoco
import numpy as np

from .config import (
    ACTION_NAMES,
    BACKWARD,
    CONTROL_DT,
    DRIVE_SPEED,
    DRIVE_STEP,
    FORWARD,
    HEADING_STEPS,
    LEFT,
    MAX_RANGE,
    NUM_ACTIONS,
    NUM_BEAMS,
    RANGE_RESOLUTION,
    RIGHT,
    SUCCESS_TOL,
    TURN_RATE,
    TURN_STEP,
    MazeConfig,
)
from .mjcf import build_mjcf

_HALF = HEADING_STEPS // 2
_START_TRIES = 1000


class StepResult(NamedTuple):
    """What one control step did."""

    reward: float
    collided: bool
    success: bool


class MazeSim:
    """A robot in a maze, stepped at 10 Hz; owns no RNG and no episode bookkeeping.

    ``model`` and ``data`` may be given (the dm-control Physics owns its own); otherwise they
    are compiled from the config's layout.
    """

    def __init__(
        self,
        config: MazeConfig,
        *,
        model: mujoco.MjModel | None = None,
        data: mujoco.MjData | None = None,
        reset: bool = True,
        scan_cache: int = 0,
    ) -> None:
        self.config = config
        self.layout = config.maze
        if model is None:
            model = mujoco.MjModel.from_xml_string(build_mjcf(self.layout))
        self.model = model
        self.data = mujoco.MjData(model) if data is None else data
        m = model
        self._chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
        self.robot_radius = float(m.geom_size[self._chassis][0])
        self._physics = config.dynamics == "physics"
        self._discrete = config.action_type == "discrete"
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
        self._success_radius = self.layout.goal_radius + SUCCESS_TOL
        self._sensordata = self.data.sensordata[:NUM_BEAMS]
        self._buf = np.empty(NUM_BEAMS, dtype=np.float64)
        self._ranges = np.empty(NUM_BEAMS, dtype=np.float32)
        # Kinematic lattice poses are exact, so a pose's scan (or its collision) can be
        # remembered and replayed bit for bit: hill-climbing probes and their reverses, and
        # the corridors every episode drives again, skip MuJoCo entirely.
        if isinstance(scan_cache, bool) or not isinstance(scan_cache, int) or scan_cache < 0:
            raise ValueError(f"scan_cache={scan_cache!r} is not allowed; use an integer >= 0")
        self._cache_size = 0 if self._physics else scan_cache
        self._cache: dict[tuple[int, bytes], np.ndarray | None] = {}
        self._cache_origin: tuple[float, float, float] | None = None
        self._stale = False  # data's kinematics lag the pose after a cache hit; see sync()
        self.cache_hits = self.cache_misses = 0
        if reset:
            self.reset()
        else:  # bind to data that already holds a state (a copy); see restore_state
            self._set_lattice_origin(*self.layout.start)
            np.copyto(self._ranges, self._sensordata, casting="same_kind")

    _POSE_FIELDS = (
        "_origin",
        "_theta0",
        "_k",
        "_counts",
        "_dirs",
        "_quats",
        "_lattice",
        "_x",
        "_y",
        "_th",
    )

    def state(self) -> dict[str, Any]:
        """The pose bookkeeping that MjData does not hold (the kinematic lattice) and the scan."""
        out = {f: getattr(self, f) for f in self._POSE_FIELDS}
        out["_counts"] = self._counts.copy()
        out["_ranges"] = self._ranges.copy()
        return out

    def restore_state(self, state: dict[str, Any]) -> None:
        """Take over :meth:`state` from another sim whose MjData this sim's data copies."""
        for f in self._POSE_FIELDS:
            setattr(self, f, state[f])
        self._counts = state["_counts"].copy()
        self._ranges[:] = state["_ranges"]
        self._cache.clear()
        self._cache_origin = (*self._origin, self._theta0)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_sensordata"]  # a view into data: rebuilt on the other side
        state["_cache"] = {}  # a cache, not state: do not ship it to other processes
        state["_cache_origin"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._sensordata = self.data.sensordata[:NUM_BEAMS]

    # ------------------------------------------------------------------ state
    def reset(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Put the robot at the start pose (perturbed when the config has noise and ``rng``
        is given), zero the clock and return the scan (a view; copy it to keep it)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        x0, y0, th0 = self.layout.start
        cfg = self.config
        noisy = rng is not None and (cfg.start_position_noise > 0 or cfg.start_heading_noise > 0)
        for _ in range(_START_TRIES if noisy else 1):
            x, y, th = x0, y0, th0
            if noisy:
                dx, dy, dth = rng.uniform(-1.0, 1.0, size=3)
                x += dx * cfg.start_position_noise
                y += dy * cfg.start_position_noise
                th += dth * cfg.start_heading_noise
            self._set_lattice_origin(x, y, th)
            self._write_pose(x, y, th)
            if not self._collides():
                break
        else:
            raise ValueError(
                f"no collision-free start pose within start_position_noise="
                f"{cfg.start_position_noise} m of {self.layout.start[:2]} in {_START_TRIES} "
                "tries; lower the noise"
            )
        d.time = 0.0
        mujoco.mj_forward(m, d)
        return self._scan()

    def _set_lattice_origin(self, x: float, y: float, th: float) -> None:
        """Start a new exact lattice at (x, y, th): heading index 0, all move counts 0."""
        self._origin = (x, y)
        self._theta0 = th
        self._k = 0
        self._counts = np.zeros(_HALF, dtype=np.float64)
        angles = th + np.arange(HEADING_STEPS) * TURN_STEP
        self._dirs = DRIVE_STEP * np.stack([np.cos(angles[:_HALF]), np.sin(angles[:_HALF])], 1)
        self._quats = np.stack(
            [np.cos(angles / 2), np.zeros_like(angles), np.zeros_like(angles), np.sin(angles / 2)],
            1,
        )
        self._lattice = True
        self._x, self._y, self._th = x, y, th
        if self._cache_origin != (x, y, th):  # cached scans belong to one lattice
            self._cache.clear()
            self._cache_origin = (x, y, th)

    def _write_pose(self, x: float, y: float, th: float) -> None:
        qpos = self.data.qpos
        qpos[0] = x
        qpos[1] = y
        qpos[2] = 0.0
        qpos[3] = math.cos(th / 2)
        qpos[4] = qpos[5] = 0.0
        qpos[6] = math.sin(th / 2)

    def _collides(self) -> bool:
        """Compute kinematics and contacts at the current qpos; True if the chassis touches."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        if not self._physics:
            return d.ncon > 0  # the floor is off: every contact is chassis-wall
        return self._chassis_contact()

    def _chassis_contact(self) -> bool:
        n = self.data.ncon
        return n > 0 and bool((self.data.contact.geom[:n] == self._chassis).any())

    def _scan(self) -> np.ndarray:
        """Cast the beams from the current kinematics; round to 10 mm, no hit -> 8 m.

        The rangefinders' cutoff already clamps far hits to 8 m; only MuJoCo's -1 for a beam
        that hits nothing (possible in a user's layout open to the sky) needs mapping.
        """
        mujoco.mj_sensorPos(self.model, self.data)
        self._stale = False
        b = self._buf
        np.multiply(self._sensordata, 1.0 / RANGE_RESOLUTION, out=b)
        np.rint(b, out=b)
        if b[b.argmin()] < 0:
            np.copyto(b, MAX_RANGE / RANGE_RESOLUTION, where=b < 0)
        np.multiply(b, RANGE_RESOLUTION, out=self._ranges, casting="same_kind")
        return self._ranges

    def scan_at(self, x: float, y: float, th: float) -> np.ndarray:
        """The scan (a copy) the robot would read at (x, y, th); the robot stays where it is."""
        qpos = self.data.qpos.copy()
        self._write_pose(x, y, th)
        mujoco.mj_kinematics(self.model, self.data)
        scan = self._scan().copy()
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        self._scan()
        return scan

    # ------------------------------------------------------------------ readers
    @property
    def ranges(self) -> np.ndarray:
        """The latest scan: float32[180], metres, beam order right to left (a view)."""
        return self._ranges

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, y, heading) in metres and radians, heading wrapped to [-pi, pi)."""
        if self._physics:
            q = self.data.qpos
            x, y = float(q[0]), float(q[1])
            th = math.atan2(2 * (q[3] * q[6] + q[4] * q[5]), 1 - 2 * (q[5] ** 2 + q[6] ** 2))
        else:
            x, y, th = self._x, self._y, self._th
        return x, y, (th + math.pi) % (2 * math.pi) - math.pi

    def _within_goal(self, x: float, y: float) -> bool:
        return math.hypot(x - self._goal[0], y - self._goal[1]) <= self._success_radius

    @property
    def distance_to_goal(self) -> float:
        x, y, _ = self.pose
        return math.hypot(x - self._goal[0], y - self._goal[1])

    @property
    def is_success(self) -> bool:
        x, y, _ = self.pose
        return self._within_goal(x, y)

    @property
    def time(self) -> float:
        return float(self.data.time)

    # ------------------------------------------------------------------ stepping
    def check_action(self, action: Any) -> int | np.ndarray:
        """The action in canonical form, or a ValueError that says what is allowed."""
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
                raise ValueError(
                    f"action {action!r} is not allowed: discrete actions are the integers 0..3 "
                    f"({', '.join(f'{i} {n}' for i, n in enumerate(ACTION_NAMES))})"
                )
            return a
        try:
            arr = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            arr = None
        if (
            arr is None
            or arr.shape != (2,)
            or not np.isfinite(arr).all()
            or np.abs(arr).max() > 1.0
        ):
            raise ValueError(
                f"action {action!r} is not allowed: continuous actions are 2 finite numbers in "
                "[-1, 1] (fraction of the drive speed, fraction of the turn rate)"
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
        if self._physics:
            if type(a) is int:
                v = DRIVE_SPEED * ((a == FORWARD) - (a == BACKWARD))
                w = TURN_RATE * ((a == LEFT) - (a == RIGHT))
            else:
                v, w = a[0] * DRIVE_SPEED, a[1] * TURN_RATE
            collided = self._physics_step(v, w)
            x, y = float(self.data.qpos[0]), float(self.data.qpos[1])
        else:
            if type(a) is int:
                collided = self._lattice_step(a)
            else:
                collided = self._arc_step(float(a[0]), float(a[1]))
            self.data.time += CONTROL_DT
            x, y = self._x, self._y
        cfg = self.config
        if self._within_goal(x, y):
            return StepResult(cfg.goal_reward, collided, True)
        return StepResult(cfg.collision_reward if collided else cfg.step_reward, collided, False)

    def _lattice_step(self, a: int) -> bool:
        m, d = self.model, self.data
        if not self._lattice:
            self._set_lattice_origin(self._x, self._y, self._th)
        cache = self._cache if self._cache_size else None
        if a >= LEFT:  # turning in place never collides: the robot is a disk
            k = self._k = (self._k + (1 if a == LEFT else -1)) % HEADING_STEPS
            self._th = self._theta0 + k * TURN_STEP
            d.qpos[3:7] = self._quats[k]
            if cache is not None:
                key = (k, self._counts.tobytes())
                hit = cache.get(key)
                if hit is not None:
                    self.cache_hits += 1
                    self._ranges[:] = hit
                    self._stale = True
                    return False
            mujoco.mj_kinematics(m, d)
            self._scan()
            if cache is not None:
                self._remember(key, self._ranges.copy())
            return False
        k = self._k
        j, sign = (k, 1.0) if k < _HALF else (k - _HALF, -1.0)
        if a == BACKWARD:
            sign = -sign
        counts = self._counts
        counts[j] += sign
        qpos = d.qpos
        if cache is not None:
            key = (k, counts.tobytes())
            if key in cache:
                self.cache_hits += 1
                hit = cache[key]
                if hit is None:  # a remembered collision
                    counts[j] -= sign
                    return True
                x, y = counts @ self._dirs
                self._x, self._y = float(x + self._origin[0]), float(y + self._origin[1])
                qpos[0] = self._x
                qpos[1] = self._y
                self._ranges[:] = hit
                self._stale = True
                return False
        x, y = counts @ self._dirs
        x += self._origin[0]
        y += self._origin[1]
        qpos[0] = x
        qpos[1] = y
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        if d.ncon:  # the floor is off in kinematic mode: every contact is chassis-wall
            counts[j] -= sign
            qpos[0] = self._x
            qpos[1] = self._y
            self._stale = True  # the scan is unchanged: the robot did not move
            if cache is not None:
                self._remember(key, None)
            return True
        self._x, self._y = float(x), float(y)
        self._scan()
        if cache is not None:
            self._remember(key, self._ranges.copy())
        return False

    def _remember(self, key: tuple[int, bytes], value: np.ndarray | None) -> None:
        self.cache_misses += 1
        if len(self._cache) >= self._cache_size:
            self._cache.clear()  # simple and amortised; the hot poses come back at once
        self._cache[key] = value

    def sync(self) -> None:
        """Bring the MjData's kinematics and sensors up to the pose (after cache hits), for
        anything that reads the data itself, such as a renderer."""
        if self._stale:
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_sensorPos(self.model, self.data)
            self._stale = False

    def _arc_step(self, u: float, s: float) -> bool:
        """A continuous step: the exact unicycle arc of (u * 0.25 m/s, s * 90 deg/s) for 0.1 s."""
        x, y, th = self._x, self._y, self._th
        v, w = u * DRIVE_SPEED, s * TURN_RATE
        if abs(w) > 1e-12:
            nx = x + v / w * (math.sin(th + w * CONTROL_DT) - math.sin(th))
            ny = y - v / w * (math.cos(th + w * CONTROL_DT) - math.cos(th))
        else:
            nx, ny = x + v * CONTROL_DT * math.cos(th), y + v * CONTROL_DT * math.sin(th)
        nth = th + w * CONTROL_DT
        self._write_pose(nx, ny, nth)
        if v != 0.0 and self._collides():
            self._write_pose(x, y, th)
            mujoco.mj_kinematics(self.model, self.data)
            return True
        mujoco.mj_kinematics(self.model, self.data)
        self._lattice = False
        self._x, self._y, self._th = nx, ny, nth
        self._scan()
        return False

    def _physics_step(self, v: float, w: float) -> bool:
        m, d = self.model, self.data
        r, b = self._wheel_radius, self._half_track
        d.ctrl[0] = (v - w * b) / r
        d.ctrl[1] = (v + w * b) / r
        # Rangefinders are only read at the end of the step: skip them in the substeps.
        m.opt.disableflags |= self._sensor_flag
        collided = False
        try:
            for _ in range(self.config.physics_substeps):
                mujoco.mj_step(m, d)
                if not collided and self._chassis_contact():
                    collided = True
        finally:
            m.opt.disableflags &= ~self._sensor_flag
        mujoco.mj_kinematics(m, d)
        self._scan()
        return collided

    def info(self, result: StepResult | None = None) -> dict[str, Any]:
        """The per-step facts both wrappers report (spec §2), with the reward split into terms
        that sum to the reward: time (every step but the goal step), collision (the extra
        penalty of a colliding step) and goal."""
        x, y, th = self.pose
        dist = math.hypot(x - self._goal[0], y - self._goal[1])
        cfg = self.config
        collided = result is not None and result.collided
        success = result.success if result is not None else self._within_goal(x, y)
        stepped = result is not None
        return {
            "pose": np.array([x, y, th]),
            "collided": collided,
            "distance_to_goal": dist,
            "is_success": success,
            "time": float(self.data.time),
            "reward_time": cfg.step_reward if stepped and not success else 0.0,
            "reward_collision": (
                cfg.collision_reward - cfg.step_reward if collided and not success else 0.0
            ),
            "reward_goal": cfg.goal_reward if stepped and success else 0.0,
        }
