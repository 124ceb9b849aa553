"""Training the features: a seeded random walk of uniformly random A0 actions feeds the GNG.

When the env hands out its compiled world (``kernel()``, see :mod:`soda_bench.world`), each
chunk of the walk is one compiled call that steps the robot and adapts the GNG with no Python
per step; otherwise (any :class:`AgentEnv`) the walk goes through ``env.step``. Both feed the
GNG the same inputs in the same order, so they train the same network.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

import numpy as np

from .. import noise as nz
from .. import world as kw
from ..errors import ConfigError
from ..jit import compiled
from ..noise import Noise
from ..protocol import NUM_ACTIONS
from .checks import check_int
from .gng import EquilibriumGNG, GNGArrays, GNGConfig, gng_step
from .interface import MM_PER_M, AgentEnv, CompiledEnv, RestartableEnv, scan_to_mm

_CHUNK = 10_000


def initial_units(env: AgentEnv, rng: np.random.Generator) -> np.ndarray:
    """Two starting prototypes (mm): scans at two random free poses when the env offers
    ``random_scans``, else the start scan twice, the second nudged by one walk step."""
    if hasattr(env, "random_scans"):
        return scan_to_mm(env.random_scans(2, rng))
    first = scan_to_mm(env.reset())
    second = scan_to_mm(env.step(int(rng.integers(NUM_ACTIONS))).scan)
    return np.stack([first, second])


@compiled()
def _walk_chunk(
    world: kw.World,
    state: np.ndarray,
    raw: np.ndarray,
    ranges: np.ndarray,
    noise: Noise,
    actions: np.ndarray,
    net: GNGArrays,
    x: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
) -> None:
    # One walk step and one GNG input per action; the robot centre of each step goes to
    # (xs, ys) for the env's coverage record. The input is scan_to_mm's arithmetic: the float32
    # reading widened to float64, times 1000.
    for i in range(actions.shape[0]):
        nz.any_step(world, state, actions[i], raw, ranges, noise)
        xs[i] = state[kw.X]
        ys[i] = state[kw.Y]
        for j in range(x.shape[0]):
            x[j] = np.float64(ranges[j]) * MM_PER_M
        gng_step(net, x)


def _robot_of(env: Any) -> kw.Robot | None:
    """The env's compiled world, if it has one this walk may step: an env that records
    coverage hands it out only to a loop that reports every pose (``record_poses``)."""
    kernel = getattr(env, "kernel", None)
    if kernel is None:
        return None
    if hasattr(env, "record_poses"):
        return kernel(records_poses=True)
    return kernel()


def train_gng(
    env: AgentEnv,
    config: GNGConfig,
    *,
    steps: int = 500_000,
    seed: int = 0,
    restart_every: int = 0,
    progress: Callable[[int], None] | None = None,
) -> EquilibriumGNG:
    """One continuous walk of ``steps`` uniformly random A0 actions from the start pose (the
    paper's); every scan is one GNG input. ``restart_every`` k > 0 puts the robot at a
    uniformly drawn free pose (``env.random_pose``) before every k steps instead, the first
    included: the same number of scans, spread over the maze by the draws rather than by where
    one walk happens to go. ``progress(n)`` is called with the number of steps just done."""
    steps = check_int("steps", steps, lo=1)
    seed = check_int("seed", seed, lo=0, hi=2**63 - 1)
    restart_every = check_int("restart_every", restart_every, lo=0, what=" (0: one walk)")
    if restart_every and not hasattr(env, "random_pose"):
        raise ConfigError("restart_every needs an env that draws free poses (random_pose)")
    if not isinstance(config, GNGConfig):
        raise ConfigError(f"config={config!r} is not allowed; use a GNGConfig")
    rng = np.random.default_rng(seed)
    gng = EquilibriumGNG(config, initial_units(env, rng))
    env.reset(seed=seed)
    robot = _robot_of(env)
    if robot is not None:
        net = gng.arrays(steps)  # room for every insertion of the walk: one call per chunk
        x = np.empty(gng.dim)
        xs = np.empty(min(_CHUNK, steps))
        ys = np.empty_like(xs)
        record = getattr(env, "record_poses", None)
    done = 0
    while done < steps:
        n = min(_CHUNK, steps - done)
        if restart_every:  # chunks end where restarts are due
            if done % restart_every == 0:
                free = cast(RestartableEnv, env)  # it has random_pose: checked above
                free.reset_to(free.random_pose(rng))
            n = min(n, restart_every - done % restart_every)
        actions = rng.integers(NUM_ACTIONS, size=n)
        if robot is None:
            for a in actions.tolist():
                gng.step(scan_to_mm(env.step(a).scan))
        else:
            _walk_chunk(
                robot.world,
                robot.state,
                robot.raw,
                robot.ranges,
                robot.noise,
                actions,
                net,
                x,
                xs[:n],
                ys[:n],
            )
            cast(CompiledEnv, env).advance(n)  # it handed out its kernel
            if record is not None:
                record(xs[:n], ys[:n])
        done += n
        if progress is not None:
            progress(n)
    return gng
