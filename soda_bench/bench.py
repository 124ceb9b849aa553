"""Speed figures: µs per env step in both dynamics modes against the raw MuJoCo floor.

The floor replays the very poses a random walk visited in the same model and does only what
any implementation must: write the pose, mj_kinematics, mj_collision and the 180-beam
mj_sensorPos (no rounding, no reward, no Python wrapper). Variants are timed in interleaved
rounds and each reports its median round, because these machines are shared and noisy.
"""

from __future__ import annotations

import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from .envs.config import MazeConfig
from .envs.core import MazeSim
from .envs.registration import ENV_IDS


def _random_actions(n: int, seed: int) -> list[int]:
    return [int(a) for a in np.random.default_rng(seed).integers(0, 4, n)]


def _time_round(fn: Callable[[], int]) -> float:
    t = time.perf_counter()
    n = fn()
    return (time.perf_counter() - t) / n * 1e6


def _env_runner(env: gym.Env, actions: list[int]) -> Callable[[], int]:
    def run() -> int:
        env.reset(seed=0)
        step = env.step
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                env.reset()
        return len(actions)

    return run


def _core_runner(sim: MazeSim, actions: list[int]) -> Callable[[], int]:
    def run() -> int:
        sim.reset()
        step = sim.step
        for a in actions:
            if step(a).success:
                sim.reset()
        return len(actions)

    return run


def _floor_runner(layout: str, actions: list[int]) -> Callable[[], int]:
    """Raw MuJoCo on the same model and the same visited poses."""
    sim = MazeSim(MazeConfig(layout=layout))
    poses = []
    for a in actions:
        sim.step(a)
        poses.append(sim.data.qpos[:7].copy())
    m, d = sim.model, sim.data
    kinematics, collision, sensor_pos = (
        mujoco.mj_kinematics,
        mujoco.mj_collision,
        mujoco.mj_sensorPos,
    )

    def run() -> int:
        qpos = d.qpos
        for q in poses:
            qpos[:7] = q
            kinematics(m, d)
            collision(m, d)
            sensor_pos(m, d)
        return len(poses)

    return run


def bench_env(
    *,
    layout: str = "tmaze",
    steps: int = 5000,
    physics_steps: int = 500,
    rounds: int = 7,
    seed: int = 0,
) -> dict[str, Any]:
    """Median µs per step of each variant over ``rounds`` interleaved rounds."""
    actions = _random_actions(steps, seed)
    MazeConfig(layout=layout)  # a bad layout fails here, with the shipped names
    env_id = ENV_IDS.get(layout, ENV_IDS["tmaze"])  # any layout runs through the T-maze id
    variants: dict[str, Callable[[], int]] = {
        "mujoco floor (kinematics+collision+180 rays)": _floor_runner(layout, actions),
        "core kinematic (MazeSim.step)": _core_runner(MazeSim(MazeConfig(layout=layout)), actions),
        "env kinematic (gymnasium.make)": _env_runner(gym.make(env_id, layout=layout), actions),
        "env kinematic (unwrapped)": _env_runner(
            gym.make(env_id, layout=layout).unwrapped, actions
        ),
        "env physics (gymnasium.make)": _env_runner(
            gym.make(env_id, layout=layout, dynamics="physics"), actions[:physics_steps]
        ),
    }
    for run in variants.values():  # warm up
        run()
    samples: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, run in variants.items():
            samples[name].append(_time_round(run))
    floor = statistics.median(samples["mujoco floor (kinematics+collision+180 rays)"])
    rows = []
    for name, xs in samples.items():
        us = statistics.median(xs)
        rows.append(
            {"variant": name, "us_per_step": us, "steps_per_s": 1e6 / us, "ratio": us / floor}
        )
    return {
        "layout": layout,
        "steps": steps,
        "physics_steps": physics_steps,
        "rounds": rounds,
        "machine": f"{platform.machine()}, {platform.processor() or platform.system()}",
        "mujoco": mujoco.__version__,
        "rows": rows,
    }


def format_table(result: dict[str, Any]) -> str:
    lines = [
        f"soda-bench bench env: layout={result['layout']} steps={result['steps']} "
        f"(physics {result['physics_steps']}) rounds={result['rounds']} mujoco={result['mujoco']}",
        f"{'variant':48s} {'µs/step':>9s} {'steps/s':>10s} {'× floor':>8s}",
    ]
    for r in result["rows"]:
        lines.append(
            f"{r['variant']:48s} {r['us_per_step']:9.1f} {r['steps_per_s']:10.0f} {r['ratio']:8.2f}"
        )
    return "\n".join(lines)


def bench_agent(
    *, gng: str | None = None, steps: int = 20_000, rounds: int = 5, seed: int = 0
) -> dict[str, Any]:
    """µs per winner lookup, per activation and per primitive step inside A1 options.

    Without ``gng`` a calibrated GNG is trained on a 100 000-step walk first (about 45 units
    is what a full 500 000-step calibrated walk gives; this one is smaller).
    """
    from .agents.features import FeatureMap
    from .agents.gng import load_gng
    from .agents.interface import scan_to_mm
    from .agents.options import OptionRunner
    from .envs.scan_env import ScanEnv
    from .experiments.gng_train import train_feature_map

    if gng is None:
        network, _ = train_feature_map(
            config="calibrated", seed=seed, steps=100_000, progress=False
        )
    else:
        network = load_gng(gng).gng
    fm = FeatureMap(network.W)
    env = ScanEnv()
    rng = np.random.default_rng(seed)
    scans = [scan_to_mm(s) for s in env.random_scans(500, rng)]

    def lookups() -> int:
        for x in scans:
            fm.winner(x)
        return len(scans)

    def activations() -> int:
        for x in scans:
            fm.activation(x, 0)
        return len(scans)

    options = [int(k) for k in rng.integers(0, 4, 100_000)]

    def option_steps(runner: OptionRunner) -> Callable[[], int]:
        def run() -> int:
            runner.reset(seed=seed)
            done, i = 0, 0
            while done < steps:
                res = runner.option(options[i % len(options)])
                i += 1
                done += res.tau
                if res.episode_over:
                    runner.reset()
            return done

        return run

    # Every round replays the same steps, so a scan cache would hold them all after the first:
    # the cold rows cast every ray; the warm row is the upper bound the cache can give.
    cold = ScanEnv(scan_cache=0)
    variants = {
        "winner lookup": lookups,
        "activation (eq. 5)": activations,
        "env primitive step (core, no scan cache)": _core_runner(
            cold.sim, _random_actions(steps, seed)
        ),
        "primitive step in an A1 option, no cache": option_steps(OptionRunner(cold, fm)),
        "same, every scan cached (warm)": option_steps(OptionRunner(env, fm)),
    }
    for run in variants.values():
        run()
    samples: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(rounds):
        for name, run in variants.items():
            samples[name].append(_time_round(run))
    return {
        "units": fm.n_units,
        "rows": [{"variant": k, "us": statistics.median(v)} for k, v in samples.items()],
    }


def format_agent_table(result: dict[str, Any]) -> str:
    lines = [f"soda-bench bench agent: {result['units']} GNG units", f"{'what':40s} {'µs':>8s}"]
    lines += [f"{r['variant']:40s} {r['us']:8.1f}" for r in result["rows"]]
    return "\n".join(lines)
