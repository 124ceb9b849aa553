"""Speed figures, all against the raw MuJoCo floor measured in the same run.

The floor replays the very poses a random walk visited in the same model and does only what any
MuJoCo implementation must: write the pose, mj_kinematics, mj_collision and the 180-beam
mj_sensorPos (no rounding, no reward, no Python wrapper). Variants are timed in interleaved
rounds and each reports its median round, because these machines are shared and noisy: only
ratios measured in one run mean anything.

Sections (``soda-bench bench [SECTION ...]``):

* ``env``: the floor; the core step with each caster; ``gymnasium.make`` steps; physics mode.
* ``vector``: the native vector env per robot-step for several N, returning the same arrays
  every step (``copy=False``: what a learner that copies into its own buffer needs) and new
  ones (the default, whose allocations dominate at N = 1).
* ``agent``: a primitive step of A0, A1 and A2 runs all-in (fresh learners over real
  episodes, learning included: a fresh A2 climbs the paper's way, learning from every step and
  training its local GNGs; and an A2 remembering its climbs, ``policy="replay"``), compiled
  and, for scale, the Python reference; GNG training per walk step.
* ``compile``: first-call compile time in a process with an empty numba cache, and in a second
  process that reuses it.
* ``runner`` (only when named): a small experiment through the whole runner on the local pool
  and on Ray with 1 and 2 workers: primitive steps/s, the share of the wall time the agents
  computed (parallel efficiency), and the driver's cost per committed batch.
* ``sb3`` (only when named: minutes, and stable-baselines3): SB3 PPO and DQN training
  env-steps/s, learning included, at several ``n_envs`` on the native vector env
  (:mod:`soda_bench.experiments.lineup.sb3_vec`) and on ``DummyVecEnv`` of ``gymnasium.make`` envs,
  with the hyperparameters of ``baselines/`` (but ``n_envs``), and the two VecEnvs' own step;
  the two take turns (ABBA) and the native one's speed-up is also given by CPU time, which
  other work on a shared machine disturbs less.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import mujoco
import numpy as np

from ..envs.config import Drive, MazeConfig
from ..envs.core import MazeSim, a0_twist
from ..envs.registration import ENV_IDS
from ..errors import ConfigError

if TYPE_CHECKING:
    from ..agents.learned_hc import LearnedHCConfig
    from ..agents.soda import Condition

SECTIONS = ("env", "vector", "agent", "compile")
OPTIONAL_SECTIONS = ("runner", "sb3")  # minutes, and Ray or SB3: run only when named
FLOOR = "mujoco floor (kinematics+collision+180 rays)"
# The speed targets of the compiled fast path, as ratios to the floor (docs/speed.md), by the
# start of a row's name.
# Rows under the challenge ("medium: ...") are read against their exact twins, not a floor
# target (docs/robustness.md).
TARGETS = {
    "env kinematic analytic (gymnasium.make)": 0.5,
    "vector env copy=False N=": 0.1,
    "A0 primitive step all-in (compiled)": 0.2,
    "A1 primitive step all-in (compiled)": 0.15,
    "env physics geared 10 substeps (gymnasium.make)": 4.0,
    # issue 36: the paper design's own work, against the independent reference's figures
    "A1 on published/paper GNG 0": 0.055,
    "A0 on published/paper GNG 0": 0.09,
}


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
    sim = MazeSim(MazeConfig(layout=layout, scan="mujoco"))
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


def _workload_runner(
    condition: Condition, episodes: int
) -> tuple[Callable[[], int] | None, dict[str, Any]]:
    """The paper design's own work (issue 36): a fresh learner of ``condition`` on
    ``published/paper``'s GNG 0 with its run 0's seed, for the run's first ``episodes``
    episodes, compiled; and the check that those episodes are the published run's (steps and
    return, episode for episode). None, and a note, where the repository's published runs
    are not at hand (an installed package)."""
    import csv
    import gzip

    from ..agents.features import FeatureMap
    from ..agents.gng import load_gng
    from ..agents.soda import SodaAgent
    from ..envs.scan_env import ScanEnv
    from ..experiments.records.index import PUBLISHED

    run = PUBLISHED / "paper" / "runs" / f"{condition}-g0-r0.csv.gz"
    gng = PUBLISHED / "paper" / "gngs" / "gng-0.npz"
    if not (run.is_file() and gng.is_file()):
        return None, {"note": f"{run.parent.parent} is not here: no workload row"}
    with gzip.open(run, "rt") as f:
        published = [
            (int(r["steps"]), float(r["return"]), int(r["run_seed"])) for r in csv.DictReader(f)
        ]
    features = FeatureMap(load_gng(gng).gng.W)
    seed = published[0][2]

    def play() -> list[tuple[int, float]]:
        agent = SodaAgent(
            ScanEnv(MazeConfig()), features, condition=condition, seed=seed, compiled=True
        )
        return [(s.steps, s.return_) for s in (agent.run_episode()[0] for _ in range(episodes))]

    got = play()
    want = [(steps, ret) for steps, ret, _ in published[:episodes]]
    check = {
        "episodes": episodes,
        "steps": sum(s for s, _ in got),
        "equal": got == want,
        "run": f"published/paper {condition}-g0-r0",
    }

    def runner() -> int:
        return sum(steps for steps, _ in play())

    return runner, check


def _bare_physics_runner(
    layout: str, actions: list[int], *, drive: Drive, substeps: int
) -> Callable[[], int]:
    """MuJoCo's own stepping of a physics env's settings: the same model, the same wheel
    commands, ``substeps`` bare ``mj_step`` calls a control step with the sensors off, and
    nothing else (no verdict, no scan, no Python around a step): what the env's step is
    measured against."""
    sim = MazeSim(
        MazeConfig(
            layout=layout, dynamics="physics", physics_drive=drive, physics_substeps=substeps
        )
    )
    m, d = sim.model, sim.bound_data
    ctrls = [sim.wheel_commands(*a0_twist(a)) for a in actions]
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    step = mujoco.mj_step

    def run() -> int:
        sim.reset()
        ctrl = d.ctrl
        for left, right in ctrls:
            ctrl[0], ctrl[1] = left, right
            for _ in range(substeps):
                step(m, d)
        return len(ctrls)

    return run


def _vector_runner(
    env_id: str,
    n: int,
    robot_steps: int,
    seed: int,
    *,
    copy: bool,
    challenge: str | None = None,
    task: Mapping[str, Any] | None = None,
) -> Callable[[], int]:
    under: dict[str, Any] = {} if challenge is None else {"challenge": challenge}
    under.update(task or {})
    env = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", copy=copy, **under
    )
    steps = max(1, robot_steps // n)
    actions = np.random.default_rng(seed).integers(0, 4, (steps, n))

    def run() -> int:
        env.reset(seed=seed)
        step = env.step
        for a in actions:
            step(a)
        return steps * n

    return run


def _agent_runner(
    features: Any,
    condition: Condition,
    steps: int,
    seed: int,
    *,
    compiled: bool,
    learned_hc: LearnedHCConfig | None = None,
    challenge: str | None = None,
) -> Callable[[], int]:
    """A fresh learner (Q = 0) playing whole episodes until ``steps`` primitive steps: what a
    run's first episodes cost, learning included (under ``challenge``, a level)."""
    from ..agents.soda import SodaAgent
    from ..envs.scan_env import ScanEnv

    def run() -> int:
        agent = SodaAgent(
            ScanEnv(MazeConfig(challenge=challenge)),
            features,
            condition=condition,
            seed=seed,
            compiled=compiled,
            learned_hc=learned_hc,
        )
        done = 0
        while done < steps:
            done += agent.run_episode()[0].steps
        return done

    return run


def _rows(samples: dict[str, list[float]], floor: float) -> list[dict[str, Any]]:
    rows = []
    for name, xs in samples.items():
        us = statistics.median(xs)
        row = {"variant": name, "us_per_step": us, "steps_per_s": 1e6 / us, "ratio": us / floor}
        target = next((t for start, t in TARGETS.items() if name.startswith(start)), None)
        if target is not None:
            row["target"] = target
        rows.append(row)
    return rows


def _compile_seconds(cache_dir: str) -> float:
    """Seconds for a new process to import soda_bench and run every compiled function once."""
    code = (
        "import time; t = time.perf_counter(); "
        "from soda_bench.measure.bench import warm_up; warm_up(); "
        "print(time.perf_counter() - t)"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def warm_up() -> None:
    """Run every compiled kernel once (compiling it, or loading it from numba's cache)."""
    from ..agents import FeatureMap, SodaAgent, gng_config, train_gng
    from ..envs.scan_env import ScanEnv

    env = ScanEnv(max_episode_steps=50)
    gng = train_gng(env, gng_config("literal", lam=20), steps=100, seed=0)
    for condition in ("A0", "A1"):
        SodaAgent(env, FeatureMap(gng.W), condition=condition, seed=0).run_episode()
    gym.make("soda_bench/TMaze-v0").reset(seed=0)
    vec = gym.make_vec("soda_bench/TMaze-v0", num_envs=2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    vec.step(np.zeros(2, dtype=np.int64))


# Bounds on the bench's sizes: a long bench is minutes; these are hours, or memory it lacks.
MAX_STEPS = 10**8
MAX_SB3_ENVS = 1024
MAX_ROUNDS = 1000
MAX_VECTOR_SIZE = 65_536


def _check_bench_args(
    sections: Any,
    *,
    layout: Any,
    counts: dict[str, Any],
    vector_sizes: Any,
    seed: Any,
    sb3_sizes: Any = (1,),
    sb3_hyperparams: Any = None,
) -> None:
    """Every argument of :func:`bench`, checked before anything is timed."""
    from ..agents.checks import check_int, check_layout, shown

    if isinstance(sections, str) or not isinstance(sections, (tuple, list)):
        raise ConfigError(f"sections={shown(sections)} is not allowed; use a list of {SECTIONS}")
    if not sections:
        raise ConfigError(f"sections={shown(sections)} is not allowed; give some of {SECTIONS}")
    unknown = [s for s in sections if s not in SECTIONS + OPTIONAL_SECTIONS]
    if unknown:
        raise ConfigError(
            f"unknown bench sections {unknown}; use some of {SECTIONS + OPTIONAL_SECTIONS}"
        )
    for name, value in counts.items():
        hi = MAX_ROUNDS if name in ("rounds", "sb3_rounds") else MAX_STEPS
        check_int(name, value, lo=1, hi=hi)
    if isinstance(vector_sizes, str) or not isinstance(vector_sizes, (tuple, list)):
        raise ConfigError(
            f"vector_sizes={shown(vector_sizes)} is not allowed; use a list of integers"
        )
    if not vector_sizes and "vector" in sections:
        raise ConfigError("vector_sizes=() is not allowed with the vector section; give sizes")
    for n in vector_sizes:
        check_int("vector size", n, lo=1, hi=MAX_VECTOR_SIZE)
    if isinstance(sb3_sizes, str) or not isinstance(sb3_sizes, (tuple, list)):
        raise ConfigError(f"sb3_sizes={shown(sb3_sizes)} is not allowed; use a list of integers")
    if not sb3_sizes and "sb3" in sections:
        raise ConfigError("sb3_sizes=() is not allowed with the sb3 section; give n_envs values")
    for n in sb3_sizes:
        check_int("sb3 n_envs", n, lo=1, hi=MAX_SB3_ENVS)
    if len(set(sb3_sizes)) != len(sb3_sizes):
        raise ConfigError(f"sb3_sizes={shown(sb3_sizes)} is not allowed: give each size once")
    if sb3_hyperparams is not None and not (
        isinstance(sb3_hyperparams, dict)
        and set(sb3_hyperparams) <= set(SB3_ALGOS)
        and all(isinstance(v, dict) for v in sb3_hyperparams.values())
    ):
        raise ConfigError(
            f"sb3_hyperparams={shown(sb3_hyperparams)} is not allowed; use None or a mapping "
            f"of {list(SB3_ALGOS)} to dicts of hyperparameters"
        )
    if "sb3" in sections:
        import importlib.util

        if importlib.util.find_spec("stable_baselines3") is None:
            raise ConfigError(
                "the sb3 bench section needs stable-baselines3: pip install -c constraints.txt "
                "-e '.[sb3]'"
            )
    check_int("seed", seed, lo=0, hi=2**32 - 1)
    check_layout(layout)  # a bad layout fails here, naming the file and the problem


def bench(
    sections: tuple[str, ...] = SECTIONS,
    *,
    layout: str = "tmaze",
    steps: int = 5000,
    physics_steps: int = 500,
    vector_sizes: tuple[int, ...] = (1, 16, 256),
    agent_steps: int = 100_000,
    python_agent_steps: int = 10_000,
    workload_episodes: int = 300,
    gng_steps: int = 500_000,
    rounds: int = 5,
    seed: int = 0,
    sb3_sizes: tuple[int, ...] = (1, 8, 16),
    sb3_steps: int = 4096,
    sb3_rounds: int = 2,
    sb3_hyperparams: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Median µs per step of each variant of ``sections`` over ``rounds`` interleaved rounds,
    with the floor measured in the same rounds; plus GNG training and compile times (measured
    once each: they are long, or once per process). The sb3 rows are the median of
    ``sb3_rounds`` timed training runs each (:func:`sb3_speed`: ``sb3_steps`` env-steps or
    more at each of ``sb3_sizes``), against the same floor; ``sb3_hyperparams`` overrides
    baselines/ entries (for a quick check: the figures are then not the baselines')."""
    _check_bench_args(
        sections,
        layout=layout,
        counts={
            "steps": steps,
            "physics_steps": physics_steps,
            "agent_steps": agent_steps,
            "python_agent_steps": python_agent_steps,
            "workload_episodes": workload_episodes,
            "gng_steps": gng_steps,
            "rounds": rounds,
            "sb3_steps": sb3_steps,
            "sb3_rounds": sb3_rounds,
        },
        vector_sizes=vector_sizes,
        seed=seed,
        sb3_sizes=sb3_sizes,
        sb3_hyperparams=sb3_hyperparams,
    )
    env_id = ENV_IDS.get(layout, ENV_IDS["tmaze"])  # any layout runs through the T-maze id
    warm_up()  # nothing timed below includes numba's compile (the compile section times it)
    actions = _random_actions(steps, seed)
    variants: dict[str, Callable[[], int]] = {FLOOR: _floor_runner(layout, actions)}
    extra: dict[str, Any] = {}
    if "env" in sections:
        for scan in ("analytic", "mujoco"):
            sim = MazeSim(MazeConfig(layout=layout, scan=scan))
            variants[f"core kinematic {scan} (MazeSim.step)"] = _core_runner(sim, actions)
            variants[f"env kinematic {scan} (gymnasium.make)"] = _env_runner(
                gym.make(env_id, layout=layout, scan=scan), actions
            )
        # The real-world challenge at its middle level (docs/robustness.md): noise, slip,
        # lost commands, all drawn by compiled code in the core.
        sim = MazeSim(MazeConfig(layout=layout, challenge="medium"))
        variants["medium: core kinematic analytic (MazeSim.step)"] = _core_runner(sim, actions)
        variants["medium: env kinematic analytic (gymnasium.make)"] = _env_runner(
            gym.make(env_id, layout=layout, challenge="medium"), actions
        )
        # Physics (docs/physics.md): each drive at its substeps beside MuJoCo's own stepping
        # of the same settings, the direct drive's with MuJoCo's rangefinders too.
        route = actions[:physics_steps]
        drives: tuple[tuple[Drive, int], ...] = (("direct", 20), ("geared", 10))
        for drive, substeps in drives:
            name = f"physics {drive} {substeps} substeps"
            task: dict[str, Any] = {
                "dynamics": "physics",
                "physics_drive": drive,
                "physics_substeps": substeps,
            }
            variants[f"env {name} (gymnasium.make)"] = _env_runner(
                gym.make(env_id, layout=layout, **task), route
            )
            if drive == "direct":
                variants[f"env {name}, MuJoCo's rangefinders (gymnasium.make)"] = _env_runner(
                    gym.make(env_id, layout=layout, scan="mujoco", **task), route
                )
            variants[f"bare mj_step loop, {name}"] = _bare_physics_runner(
                layout, route, drive=drive, substeps=substeps
            )
    if "vector" in sections:
        for copy in (False, True):
            for n in vector_sizes:
                variants[f"vector env copy={copy} N={n} (per robot-step)"] = _vector_runner(
                    env_id, n, 4 * steps, seed, copy=copy
                )
        variants["medium: vector env copy=False N=16 (per robot-step)"] = _vector_runner(
            env_id, 16, 4 * steps, seed, copy=False, challenge="medium"
        )
        # Physics (the geared drive: docs/physics.md), per robot-step, beside the env
        # section's bare mj_step loop of the same settings.
        geared = {"dynamics": "physics", "physics_drive": "geared", "physics_substeps": 10}
        for threads in (None, 0):  # the rollout's pool (one thread per core), and none
            name = "vector env physics geared 10 substeps N=16"
            name += "" if threads is None else f" threads={threads}"
            variants[f"{name} (per robot-step)"] = _vector_runner(
                env_id, 16, physics_steps, seed, copy=False, task={**geared, "threads": threads}
            )
    if "agent" in sections:
        from ..agents.features import FeatureMap
        from ..experiments.running.gng_train import train_feature_map

        network, stats = train_feature_map(
            config="calibrated", seed=seed, steps=gng_steps, layout=layout, progress=False
        )
        extra["gng"] = {
            "steps": gng_steps,
            "units": network.n_units,
            "seconds": stats["train_seconds"],
            "us_per_step": stats["us_per_step"],
        }
        features = FeatureMap(network.W)
        conditions: tuple[Condition, ...] = ("A0", "A1", "A2")
        for condition in conditions:
            variants[f"{condition} primitive step all-in (compiled)"] = _agent_runner(
                features, condition, agent_steps, seed, compiled=True
            )
            variants[f"{condition} primitive step all-in (Python reference)"] = _agent_runner(
                features, condition, python_agent_steps, seed, compiled=False
            )
        for condition in ("A0", "A1"):  # under the challenge's middle level
            variants[f"medium: {condition} primitive step all-in (compiled)"] = _agent_runner(
                features, condition, agent_steps, seed, compiled=True, challenge="medium"
            )
        # The paper design's own work: a published GNG, a run's first episodes, checked.
        if workload_episodes:
            extra["workload"] = {}
            for condition in ("A1", "A0"):
                runner, check = _workload_runner(condition, workload_episodes)
                extra["workload"][condition] = check
                if runner is not None:
                    name = f"{condition} on published/paper GNG 0, {workload_episodes} episodes"
                    variants[f"{name} (compiled)"] = runner
        # A2 remembering its climbs (docs/agent.md): a fresh one probes and remembers.
        from ..agents.learned_hc import LearnedHCConfig

        replay = LearnedHCConfig(policy="replay", finish="probe")
        variants["A2 replay primitive step all-in (compiled)"] = _agent_runner(
            features, "A2", agent_steps, seed, compiled=True, learned_hc=replay
        )
    if "runner" in sections:
        extra["runner"] = runner_scaling(seed=seed)
    for run in variants.values():  # warm up (and compile)
        run()
    samples: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, run in variants.items():
            samples[name].append(_time_round(run))
    if "sb3" in sections:
        sb3_rows, extra["sb3"] = sb3_speed(
            layout=layout,
            sizes=tuple(sb3_sizes),
            steps=sb3_steps,
            rounds=sb3_rounds,
            seed=seed,
            hyperparams=sb3_hyperparams,
        )
        for name, us in sb3_rows.items():
            samples[name] = [us]
    floor = statistics.median(samples[FLOOR])
    if "agent" in sections:
        extra["gng"]["ratio"] = extra["gng"]["us_per_step"] / floor
    if "compile" in sections:
        with tempfile.TemporaryDirectory(prefix="soda-bench-numba-") as cache:
            extra["compile"] = {
                "cold_cache_s": _compile_seconds(cache),
                "warm_cache_s": _compile_seconds(cache),
            }
    return {
        "layout": layout,
        "steps": steps,
        "rounds": rounds,
        "agent_steps": agent_steps,
        "machine": f"{platform.machine()}, {platform.processor() or platform.system()}, "
        f"{os.cpu_count()} cores",
        "mujoco": mujoco.__version__,
        "rows": _rows(samples, floor),
        **extra,
    }


# The runner section's experiment: 8 runs of 400 episodes (A0 and A1 on one GNG), small
# enough for minutes on each backend, long enough that start-up is a small share.
RUNNER_OVERRIDES: dict[str, Any] = {
    "name": "scaling",
    "runs_per_gng": 4,
    "episodes": 400,
    "video_frames": 0,
}
RUNNER_BACKENDS = (("local", 1), ("local", 2), ("ray", 1), ("ray", 2))


def runner_scaling(*, seed: int = 0) -> list[dict[str, Any]]:
    """The same small experiment through the whole runner on each of ``RUNNER_BACKENDS``: its
    wall time, the time to its first committed batch (the backend's and workers' start
    included), primitive steps/s over the whole and after that first batch, parallel
    efficiency (agent seconds over wall seconds and workers) and the driver's milliseconds per
    committed batch. Ray rows are left out where Ray is not installed."""
    import importlib.util

    from ..experiments.design.config import PRESETS, with_overrides
    from ..experiments.records.runs import DB_NAME
    from ..experiments.records.store import Store
    from ..experiments.running.runner import reproduce

    cfg = with_overrides(PRESETS["smoke"], {**RUNNER_OVERRIDES, "seed": seed})
    rows = []
    with tempfile.TemporaryDirectory(prefix="soda-bench-runner-") as tmp:
        cache = Path(tmp) / "cache"
        reproduce(  # trains the GNG once, and loads the compiled code
            with_overrides(cfg, {"episodes": 1}), Path(tmp) / "warm", cache_dir=cache,
            progress=False, outputs=False,
        )  # fmt: skip
        for backend, workers in RUNNER_BACKENDS:
            if backend == "ray" and importlib.util.find_spec("ray") is None:
                continue
            out = Path(tmp) / f"{backend}-{workers}"
            t, t_wall = time.perf_counter(), time.time()
            result = reproduce(
                with_overrides(cfg, {"backend": backend, "workers": workers}), out,
                cache_dir=cache, progress=False, outputs=False,
            )  # fmt: skip
            wall = time.perf_counter() - t
            if backend == "ray":
                import ray

                ray.shutdown()  # the next row starts its own instance with its own CPUs
            with Store(out / DB_NAME, create=False) as store:
                steps, agent_s = store.conn.execute(
                    "SELECT SUM(steps), SUM(wall_time) FROM episodes"
                ).fetchone()
                first = store.conn.execute("SELECT MIN(started) FROM runs").fetchone()[0]
            startup = first - t_wall  # backend start, worker start, first batch played
            driver = result["driver"]
            rows.append(
                {
                    "backend": backend,
                    "workers": workers,
                    "wall_s": wall,
                    "first_batch_s": startup,
                    "steps": int(steps),
                    "steps_per_s": steps / wall,
                    "steady_steps_per_s": steps / max(wall - startup, 1e-9),
                    "efficiency": agent_s / (wall * workers),
                    "batches": int(driver["batches"]),
                    "driver_ms_per_batch": 1e3 * driver["commit_seconds"] / driver["batches"],
                }
            )
    return rows


# The sb3 section: algorithms, and the two VecEnvs each runs on (the row names' words).
SB3_ALGOS = ("PPO", "DQN")
SB3_NATIVE, SB3_DUMMY = "native", "DummyVecEnv"  # native: sb3_vec's MazeSB3VecEnv
SB3_ENV_ONLY = "VecEnv.step"  # the rows of the VecEnvs' own step, without a learner


def sb3_row(algo: str, kind: str, n: int) -> str:
    return f"sb3 {algo} {kind} n_envs={n} (per env-step)"


def _sb3_env(kind: str, n: int, layout: str) -> Any:
    """``n`` robots in ``layout`` (the registered 10 000-step limit) as an SB3 VecEnv: the
    native vector env, or DummyVecEnv of ``gymnasium.make`` envs as SB3 runs had them."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ..experiments.lineup.sb3_vec import make_sb3_vec_env

    if kind == SB3_NATIVE:
        return make_sb3_vec_env(layout=layout, max_episode_steps=None, n_envs=n)
    env_id = ENV_IDS.get(layout, ENV_IDS["tmaze"])  # as SB3 runs: the T-maze id for others
    return DummyVecEnv([lambda: gym.make(env_id, layout=layout)] * n)


def _sb3_model(
    algo: str, kind: str, n: int, *, layout: str, seed: int, overrides: dict[str, Any]
) -> Any:
    """An SB3 ``algo`` model on :func:`_sb3_env` with the baselines/ hyperparameters of
    ``layout``'s id, ``n_envs`` replaced by ``n``."""
    import stable_baselines3 as sb3

    from ..experiments.lineup.zoo import hyperparams, with_schedules

    params = hyperparams(algo.lower(), ENV_IDS.get(layout, ENV_IDS["tmaze"]))
    params.pop("n_envs", None)
    policy = params.pop("policy", "MlpPolicy")
    params.update(overrides)
    env = _sb3_env(kind, n, layout)
    return getattr(sb3, algo)(  # a zoo schedule ("lin_8.8e-05") as the runs build it
        policy, env, seed=seed, device="cpu", verbose=0, **with_schedules(params)
    )


def _env_stepper(env: Any, actions: np.ndarray) -> Callable[[], None]:
    """``env`` (an SB3 VecEnv) stepping through ``actions`` (one row a step)."""

    def run() -> None:
        step = env.step
        for a in actions:
            step(a)

    return run


def _stop_after(calls: int) -> Any:
    """An SB3 callback that stops learning after ``calls`` vectorised steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAfter(BaseCallback):
        def _on_step(self) -> bool:
            return self.n_calls < calls

    return StopAfter()


def _sb3_warm_up(model: Any, algo: str, n: int) -> int:
    """Warm ``model`` up; return the env-steps of one unit of its training loop.

    PPO's unit is a rollout of ``n_steps * n`` env-steps and its update (``n_epochs`` over the
    rollout); its warm-up is 8 vectorised steps, stopped before an update, so that a timed run
    starts a fresh rollout. DQN's unit is ``train_freq`` vectorised steps and their gradient
    steps; its warm-up runs past ``learning_starts`` (random actions) into training, so every
    timed step learns, with epsilon at its final value (timed runs start at or past
    ``learning_starts`` steps, which is over ``exploration_fraction`` of what each learn call
    counts as its total while a timed run is at most 4 times ``learning_starts``).
    """
    if algo == "PPO":
        model.learn(total_timesteps=model.n_steps * n, callback=_stop_after(8))
        return model.n_steps * n
    unit = model.train_freq.frequency * n
    model.learn(total_timesteps=model.learning_starts + 2 * unit)
    return unit


def _abba(runs: Mapping[str, Callable[[], Any]], rounds: int) -> dict[str, dict[str, list[float]]]:
    """Time each of ``runs`` ``rounds`` times, taking turns (ABBA...): per run, the wall
    seconds and this process's CPU seconds (what other processes on a shared machine disturb
    least: torch runs on one thread) of each round."""
    out: dict[str, dict[str, list[float]]] = {k: {"seconds": [], "cpu_seconds": []} for k in runs}
    names = list(runs)
    for r in range(rounds):
        for name in names if r % 2 == 0 else names[::-1]:
            t, c = time.perf_counter(), time.process_time()
            runs[name]()
            out[name]["seconds"].append(time.perf_counter() - t)
            out[name]["cpu_seconds"].append(time.process_time() - c)
    return out


def sb3_speed(
    *,
    layout: str = "tmaze",
    sizes: tuple[int, ...] = (1, 8, 16),
    steps: int = 4096,
    rounds: int = 2,
    seed: int = 0,
    hyperparams: dict[str, dict[str, Any]] | None = None,
) -> tuple[dict[str, float], dict[str, Any]]:
    """SB3 PPO and DQN training speed, learning included, on the native vector env and on
    DummyVecEnv at each ``n_envs`` of ``sizes``, and the two VecEnvs' own step: the median µs
    per env-step (wall time) of ``rounds`` timed runs by row name, and the details (each row's
    env-steps a run, the wall and CPU seconds of each run, the native env's speed-up at each
    size by wall and by CPU time).

    For each algorithm and size, one model per VecEnv (seed ``seed``, the baselines/
    hyperparameters with ``hyperparams`` over them, one torch thread as ``train_sb3``) is
    warmed up (:func:`_sb3_warm_up`); then the two take turns (ABBA), each run training on for
    ``steps`` env-steps rounded up to whole units of the training loop."""
    import torch

    overrides = hyperparams or {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as train_sb3
    try:
        # torch's and SB3's first calls, outside every timed run
        for algo, quick in (
            ("PPO", {"n_steps": 16, "batch_size": 16, "n_epochs": 1}),
            ("DQN", {"learning_starts": 16, "buffer_size": 100, "train_freq": 1}),
        ):
            model = _sb3_model(algo, SB3_NATIVE, 1, layout=layout, seed=seed, overrides=quick)
            model.learn(total_timesteps=32)
            model.env.close()
        us: dict[str, float] = {}
        runs: list[dict[str, Any]] = []
        kinds = (SB3_NATIVE, SB3_DUMMY)

        def record(algo: str, n: int, steps_a_run: int, timed: dict[str, Any]) -> None:
            for kind in kinds:
                wall = statistics.median(timed[kind]["seconds"])
                us[sb3_row(algo, kind, n)] = 1e6 * wall / steps_a_run
                runs.append(
                    {"algo": algo, "env": kind, "n_envs": n, "steps": steps_a_run, **timed[kind]}
                )

        for n in sizes:
            # the VecEnvs alone: uniformly random A0 actions, about ``steps`` env-steps a run
            actions = np.random.default_rng(seed).integers(0, 4, (max(1, -(-steps // n)), n))
            envs = {kind: _sb3_env(kind, n, layout) for kind in kinds}
            for env in envs.values():
                env.seed(seed)
                env.reset()
                _env_stepper(env, actions[:10])()  # warm up
            record(
                SB3_ENV_ONLY,
                n,
                actions.size,
                _abba({kind: _env_stepper(envs[kind], actions) for kind in kinds}, rounds),
            )
            for env in envs.values():
                env.close()
            for algo in SB3_ALGOS:
                models = {
                    kind: _sb3_model(
                        algo, kind, n, layout=layout, seed=seed, overrides=overrides.get(algo, {})
                    )
                    for kind in kinds
                }
                units = {kind: _sb3_warm_up(models[kind], algo, n) for kind in kinds}
                k = units[SB3_NATIVE] * max(1, -(-steps // units[SB3_NATIVE]))
                learners = {
                    kind: partial(models[kind].learn, total_timesteps=k, reset_num_timesteps=False)
                    for kind in kinds
                }
                record(algo, n, k, _abba(learners, rounds))
                for model in models.values():
                    model.env.close()
                del models, learners
    finally:
        torch.set_num_threads(threads)

    def ratios(key: str) -> dict[str, dict[int, float]]:
        by = {(r["algo"], r["env"], r["n_envs"]): statistics.median(r[key]) for r in runs}
        return {
            algo: {n: by[algo, SB3_DUMMY, n] / by[algo, SB3_NATIVE, n] for n in sizes}
            for algo in (SB3_ENV_ONLY, *SB3_ALGOS)
        }

    return us, {
        "runs": runs,
        "rounds": rounds,
        "speedup": ratios("seconds"),
        "speedup_cpu": ratios("cpu_seconds"),
        "hyperparams": overrides,
    }


def format_table(result: dict[str, Any]) -> str:
    lines = [
        f"soda-bench bench: layout={result['layout']} steps={result['steps']} "
        f"rounds={result['rounds']} mujoco={result['mujoco']} ({result['machine']})",
        f"{'variant':52s} {'µs/step':>9s} {'steps/s':>11s} {'× floor':>8s} {'target':>7s}",
    ]
    for r in result["rows"]:
        target = ""
        if "target" in r:
            target = f"≤{r['target']:g} " + ("ok" if r["ratio"] <= r["target"] else "MISS")
        lines.append(
            f"{r['variant']:52s} {r['us_per_step']:9.2f} {r['steps_per_s']:11.0f} "
            f"{r['ratio']:8.3f} {target:>7s}"
        )
    if "gng" in result:
        g = result["gng"]
        lines.append(
            f"GNG training (calibrated, {g['steps']} walk steps, {g['units']} units): "
            f"{g['seconds']:.1f} s, {g['us_per_step']:.2f} µs per walk step "
            f"({g['ratio']:.3f} × floor)"
        )
    for condition, check in result.get("workload", {}).items():
        if "note" in check:
            lines.append(f"workload {condition}: {check['note']}")
        else:
            verdict = "equal to" if check["equal"] else "NOT equal to"
            lines.append(
                f"workload {condition}: {check['episodes']} episodes, {check['steps']} primitive "
                f"steps, {verdict} {check['run']}'s first {check['episodes']} (steps, returns)"
            )
    if "runner" in result:
        lines.append(
            f"runner: {RUNNER_OVERRIDES['runs_per_gng'] * 2} runs x "
            f"{RUNNER_OVERRIDES['episodes']} episodes (smoke GNG), whole reproduce each"
        )
        lines.append(
            f"{'backend':8s} {'workers':>7s} {'wall s':>7s} {'1st batch s':>11s} "
            f"{'steps/s':>9s} {'after 1st':>9s} {'efficiency':>10s} {'batches':>7s} "
            f"{'driver ms/batch':>15s}"
        )
        for r in result["runner"]:
            lines.append(
                f"{r['backend']:8s} {r['workers']:7d} {r['wall_s']:7.1f} "
                f"{r['first_batch_s']:11.1f} {r['steps_per_s']:9.0f} "
                f"{r['steady_steps_per_s']:9.0f} {r['efficiency']:10.2f} {r['batches']:7d} "
                f"{r['driver_ms_per_batch']:15.2f}"
            )
    if "sb3" in result:
        lines.append(
            "sb3 rows: PPO and DQN training, learning included (torch on one thread), and the "
            f"VecEnvs' own step; median of {result['sb3']['rounds']} runs each"
        )
        lines.append(
            "sb3 native: the native vector env as an SB3 VecEnv "
            "(soda_bench.experiments.lineup.sb3_vec)"
        )
        cpu = result["sb3"]["speedup_cpu"]
        for algo, by_n in result["sb3"]["speedup"].items():
            lines.append(
                f"sb3 {algo}: native over DummyVecEnv "
                + ", ".join(
                    f"{x:.2f}x (CPU time {cpu[algo][n]:.2f}x) at n_envs={n}"
                    for n, x in by_n.items()
                )
            )
        if result["sb3"]["hyperparams"]:
            lines.append(f"sb3 hyperparameters overridden: {result['sb3']['hyperparams']}")
    if "compile" in result:
        c = result["compile"]
        lines.append(
            f"compile: {c['cold_cache_s']:.1f} s in a process with an empty numba cache, "
            f"{c['warm_cache_s']:.1f} s in the next process (cache reused)"
        )
    return "\n".join(lines)
