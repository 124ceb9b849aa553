"""What a step under the real-world challenge costs, part by part (docs/speed.md)::

    python -m soda_bench.measure.challenge_parts [--level medium] [--calls 100000]

Each part is timed in a compiled loop of ``calls`` calls (the best of ``rounds``), so that
no Python sits between the calls: a whole off-lattice cast from poses near the start
(:func:`soda_bench.world.cast`), the observation's noise (:func:`soda_bench.noise.observe`),
a reading's squared distances to a GNG's 50 units (what an agent adds to each step:
:func:`soda_bench.agents.features.sq_distances`), the noisy step itself
(:func:`soda_bench.noise.noisy_step`, random A0 actions), and beside them the exact world's
step on the same actions and ``MazeSim.step`` under the challenge called from Python (the
dispatch included). Run it in two checkouts, alternated, to compare two versions of the code
on one machine.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np

from .. import noise as nz
from .. import world as kw
from ..agents.features import sq_distances
from ..envs.config import MazeConfig
from ..envs.core import MazeSim
from ..jit import compiled
from .bench import _core_runner, _time_round

_jit = compiled()


@_jit
def _casts(world, xs, ys, ths, out) -> float:
    for i in range(xs.shape[0]):
        kw.cast(world, xs[i], ys[i], ths[i], out)
    return out[0]


@_jit
def _observations(noise, raw, out, n) -> float:
    for _ in range(n):
        nz.observe(noise, raw, out)
    return out[0]


@_jit
def _distances(Wt, reads, out, n) -> float:
    total = 0.0
    for k in range(n):
        sq_distances(Wt, reads[k % reads.shape[0]], out)
        total += out[0]
    return total


@_jit
def _noisy_steps(world, state, raw, ranges, actions, noise) -> int:
    c = 0
    for a in actions:
        c += nz.noisy_step(world, state, a, raw, ranges, noise)
    return c


@_jit
def _exact_steps(world, state, raw, ranges, actions) -> int:
    c = 0
    for a in actions:
        c += kw.step(world, state, a, raw, ranges)
    return c


def _best_us(run: Callable[[], int], rounds: int) -> float:
    """µs a call of ``run`` (which returns its calls), the best of ``rounds`` after one
    untimed round (compiling, or loading the cache)."""
    run()
    return min(_time_round(run) for _ in range(rounds))


def measure(*, level: str = "medium", calls: int = 100_000, rounds: int = 7) -> dict[str, float]:
    """µs a call of each part (see the module docstring)."""
    sim = MazeSim(MazeConfig(challenge=level))
    sim.reset(np.random.default_rng(0))
    robot = sim.robot()
    assert robot is not None and robot.noise is not None  # the analytic kinematic sim
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, calls).astype(np.int64)
    x, y, th = robot.state[kw.X], robot.state[kw.Y], robot.state[kw.TH]
    xs, ys = x + rng.normal(0, 0.02, calls), y + rng.normal(0, 0.02, calls)
    ths = th + rng.normal(0, 0.3, calls)
    out, raw, read = np.empty(kw.NUM_BEAMS), robot.raw.copy(), np.empty(kw.NUM_BEAMS, np.float32)
    # A GNG's 50 units (the paper design's size) and 64 readings around the start's, in mm.
    Wt = np.ascontiguousarray(rng.uniform(200.0, 4000.0, (kw.NUM_BEAMS, 50)))
    reads = raw * 1000.0 + rng.normal(0.0, 15.0, (64, kw.NUM_BEAMS))
    dist = np.empty(50)
    start = robot.state.copy()

    def calls_of(loop: Callable[[], object], *, from_start: bool = False) -> Callable[[], int]:
        def run() -> int:
            if from_start:
                robot.state[:] = start
            loop()
            return calls

        return run

    w, s = robot.world, robot.state
    out_us = {
        "cast (180 beams, off the lattice)": _best_us(
            calls_of(lambda: _casts(w, xs, ys, ths, out)), rounds
        ),
        f"observe ({level})": _best_us(
            calls_of(lambda: _observations(robot.noise, raw, read, calls)), rounds
        ),
        "distances to 50 units (one reading)": _best_us(
            calls_of(lambda: _distances(Wt, reads, dist, calls)), rounds
        ),
        f"noisy step ({level}, compiled loop)": _best_us(
            calls_of(
                lambda: _noisy_steps(w, s, robot.raw, robot.ranges, actions, robot.noise),
                from_start=True,
            ),
            rounds,
        ),
        "exact step (compiled loop)": _best_us(
            calls_of(lambda: _exact_steps(w, s, robot.raw, robot.ranges, actions), from_start=True),
            rounds,
        ),
        # the bench's own core row, at this level
        f"MazeSim.step ({level}, from Python)": _best_us(
            _core_runner(sim, actions[: calls // 2].tolist()), max(1, rounds // 2)
        ),
    }
    return out_us


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--level", default="medium")
    p.add_argument("--calls", type=int, default=100_000)
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args(argv)
    for name, us in measure(level=args.level, calls=args.calls, rounds=args.rounds).items():
        print(f"{name:42s} {us:7.3f} µs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
