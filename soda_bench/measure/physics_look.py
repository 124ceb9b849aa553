"""Why SODA barely reaches the goal under MuJoCo's dynamics: the measurements of
docs/physics.md's first look, printed as its tables.

    python -m soda_bench.measure.physics_look [--gng FILE] [--episodes 5] [--transfer 10]

1. What one A0 step does in physics, at rest and after other steps (the kinematic step is
   25 mm or 9 deg whatever came before).
2. A hill-climbing probe and its reverse: where they leave the robot.
3. The paper's options over the first episodes of an A1 learner: how climbs end, their
   steps, collisions per option, and the drift of a climb that made no move.
4. A policy learned in the kinematic world (A1, 500 episodes, the same GNG), run on in physics.
5. The physics step's own timestep: a scripted route at 10, 20 and 40 substeps against 80,
   and cheaper settings against today's 20 x 5 ms on short scripted routes.
6. (``--scratch N``) A1 learning from scratch for N episodes in each world, and settled with
   a climb margin: success per 50 episodes.
7. Table 4's transfer with a climb margin (``options.hc_margin``): a probe counts as a climb
   only if it raises the activation by more than the margin.
8. The wheel drives (``physics_drive``): each at 5-40 substeps against itself converged, and
   what its converged robot does.
9. (``--rule N``) The climb rule (``options.hc_rule``) on the physics preset's robot and GNG
   (walked in physics): the first rounds of a paper climb that runs to its cap, the climbs of
   an A1 learner's first episodes under each rule, and A1 learning from scratch for N episodes
   under each rule.
10. (``--route RESULTS:RUN``) A learned run's next episode, option by option: the options
   that end in the state they began in, and whether they end where they began.
11. (``--figure OUT``) A1's completion per episode in physics and in its kinematic twin,
   from the published runs (docs/physics.md's figure).

Each physics row is measured with ``physics_settle`` 0 (today's default: a step carries its
velocity into the next) and 1 (the wheels stopped for 0.1 s after each step).
"""

from __future__ import annotations

import argparse
import math
import time
from collections import Counter
from typing import Any

import numpy as np

from ..agents.features import FeatureMap
from ..agents.gng import load_gng
from ..agents.options import (
    CONVERGED,
    HC_CAP,
    HC_RULES,
    HcRule,
    OptionConfig,
    OptionResult,
    OptionRunner,
)
from ..agents.soda import SodaAgent
from ..envs.config import Drive, MazeConfig
from ..envs.core import MazeSim
from ..envs.scan_env import ScanEnv
from ..protocol import BACKWARD, FORWARD, LEFT, REVERSE, RIGHT

NAMES = {FORWARD: "forward", BACKWARD: "backward", LEFT: "left", RIGHT: "right"}
WORLDS: dict[str, dict[str, Any]] = {
    "kinematic": {"dynamics": "kinematic"},
    "physics": {"dynamics": "physics"},
    "physics, settle 1": {"dynamics": "physics", "physics_settle": 1},
    # The geared drive (section 8) at its fast setting.
    "geared": {"dynamics": "physics", "physics_drive": "geared", "physics_substeps": 10},
    "geared, settle 1": {
        "dynamics": "physics",
        "physics_drive": "geared",
        "physics_substeps": 10,
        "physics_settle": 1,
    },
}


def _moved(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float]:
    """(mm, deg) from pose a to pose b."""
    dth = (b[2] - a[2] + math.pi) % (2 * math.pi) - math.pi
    return 1000 * math.hypot(b[0] - a[0], b[1] - a[1]), math.degrees(dth)


def step_table() -> str:
    """Each step of a fixed sequence from rest: what it moved, per world."""
    seq = [FORWARD, FORWARD, FORWARD, LEFT, LEFT, RIGHT, BACKWARD, FORWARD]
    lines = ["step      " + "".join(f"{w:>22}" for w in WORLDS)]
    moves = {}
    for name, kw in WORLDS.items():
        sim = MazeSim(MazeConfig(**kw))
        p, out = sim.pose, []
        for a in seq:
            sim.step(a)
            out.append(_moved(p, sim.pose))
            p = sim.pose
        moves[name] = out
    for i, a in enumerate(seq):
        cells = "".join(f"{moves[w][i][0]:>10.1f} mm {moves[w][i][1]:>6.1f}°" for w in WORLDS)
        lines.append(f"{NAMES[a]:<10}{cells}")
    return "\n".join(lines)


def probe_table(trials: int = 20, seed: int = 0) -> str:
    """A probe and its reverse from poses reached by random driving: the residual."""
    lines = ["world               probe     residual mm (mean, max)   deg (mean, max)"]
    for name, kw in WORLDS.items():
        rows: dict[int, list[tuple[float, float]]] = {a: [] for a in NAMES}
        for t in range(trials):
            rng = np.random.default_rng([seed, t])
            sim = MazeSim(MazeConfig(**kw))
            for a in rng.integers(0, 4, 12):  # a few steps in the start hallway
                sim.step(int(a))
            for j in NAMES:
                p = sim.pose
                if sim.step(j).collided:
                    continue
                sim.step(REVERSE[j])
                mm, deg = _moved(p, sim.pose)
                rows[j].append((mm, abs(deg)))
        for j, r in rows.items():
            a = np.array(r)
            lines.append(
                f"{name:<20}{NAMES[j]:<10}{a[:, 0].mean():>8.1f} {a[:, 0].max():>6.1f}"
                f"{a[:, 1].mean():>19.2f} {a[:, 1].max():>6.2f}"
            )
    return "\n".join(lines)


def _idle_round(actions: list[int]) -> bool:
    """Whether a climb's actions are one round of probes and no climbing move: each action's
    probe followed by its reverse, or alone (a probe that collided)."""
    i = 0
    for j in NAMES:
        if i < len(actions) and actions[i] == j:
            i += 2 if i + 1 < len(actions) and actions[i + 1] == REVERSE[j] else 1
    return i == len(actions)


def _logged_agent(
    env: ScanEnv, features: FeatureMap, seed: int, rule: HcRule = "steepest"
) -> tuple[SodaAgent, list]:
    """An A1 agent whose options are logged: (TF end, option end, TF steps, steps,
    collisions, the drift of a climb that made no move (mm, deg) or None)."""
    agent = SodaAgent(
        env, features, condition="A1", seed=seed, compiled=False, options=OptionConfig(hc_rule=rule)
    )
    log: list[tuple[Any, ...]] = []
    runner = agent.runner
    option = OptionRunner.option

    def logged(k: int, *, climb: Any = None) -> Any:
        out = option(runner, k, climb=climb)
        drift = None
        climbed = out.actions[out.tf_tau :]
        if out.reason == CONVERGED and out.tf_tau and climbed and _idle_round(climbed):
            drift = _moved(out.poses[out.tf_tau - 1], out.poses[-1])
        log.append((out.tf_reason, out.reason, out.tf_tau, out.tau, out.collisions, drift))
        return out

    runner.option = logged  # type: ignore[method-assign]
    return agent, log


def _climb_cells(log: list[tuple[Any, ...]]) -> tuple[str, str, str]:
    """The climb columns sections 3 and 9 share, from a :func:`_logged_agent` log: the share
    of climbs capped, the climbs' steps (median, 90th percentile), and the drift of the
    climbs that made no move."""
    a = np.array([r[2:4] for r in log], dtype=float)
    hc = a[:, 1] - a[:, 0]
    capped = sum(r[1] == HC_CAP for r in log) / len(log)
    drift = np.array([r[5] for r in log if r[5] is not None]).reshape(-1, 2)
    return (
        f"{capped:>15.1%}",
        f"{np.median(hc):>14.0f}, {np.percentile(hc, 90):>5.0f}",
        f"{len(drift):>8} climbs: {drift[:, 0].mean():.1f} mm, {np.abs(drift[:, 1]).mean():.2f}°",
    )


def option_table(features: FeatureMap, episodes: int, seed: int = 0) -> str:
    """The first ``episodes`` episodes of an A1 learner in each world: its options, and the
    drift a climb leaves that made no move (one round of probes and reverses: in the
    kinematic world it puts the robot back exactly)."""
    lines = [
        "world               options  TF ends on collision  climbs capped  TF steps  "
        "climb steps (median, 90%)  collisions/option  success   idle climbs' drift "
        "(mean mm, mean deg)"
    ]
    for name, kw in WORLDS.items():
        agent, log = _logged_agent(ScanEnv(MazeConfig(**kw)), features, seed)
        wins = sum(agent.run_episode()[0].success for _ in range(episodes))
        a = np.array([r[2:5] for r in log], dtype=float)
        tf = Counter(r[0] for r in log)
        capped, climb, drift = _climb_cells(log)
        lines.append(
            f"{name:<20}{len(log):>7}{tf['collision'] / len(log):>22.1%}"
            f"{capped}{a[:, 0].mean():>10.1f}{climb}"
            f"{a[:, 2].mean():>20.2f}{wins:>6} of {episodes}{drift}"
        )
    return "\n".join(lines)


def transfer_table(
    features: FeatureMap,
    learn: int,
    episodes: int,
    seed: int = 0,
    rows: list[tuple[str, dict[str, Any], float]] | None = None,
) -> str:
    """A1 learned for ``learn`` episodes in the kinematic world (the paper's climbs), then
    ``episodes`` more (learning on) in each row's world with its climb margin: successes and
    steps. Rows: (name, the world's MazeConfig keywords, hc_margin); default each world, no
    margin."""
    if rows is None:
        rows = [(name, kw, 0.0) for name, kw in WORLDS.items()]
    width = max(20, *(len(r[0]) + 2 for r in rows))
    lines = [f"{'world':<{width}}success   steps of each episode"]
    learned = SodaAgent(ScanEnv(MazeConfig()), features, condition="A1", seed=seed)
    for _ in range(learn):
        learned.run_episode()
    state = learned.state_dict()
    for name, kw, margin in rows:
        env = ScanEnv(MazeConfig(**kw))
        agent = SodaAgent(
            env, features, condition="A1", seed=seed, options=OptionConfig(hc_margin=margin)
        )
        agent.load_state_dict(state)  # the kinematic learner goes on in this world
        stats = [agent.run_episode()[0] for _ in range(episodes)]
        lines.append(
            f"{name:<{width}}{sum(s.success for s in stats):>3} of {episodes:<4}"
            + " ".join(str(s.steps) for s in stats)
        )
    return "\n".join(lines)


MARGIN_ROWS: list[tuple[str, dict[str, Any], float]] = [
    ("kinematic, margin 0.005", WORLDS["kinematic"], 0.005),
    ("physics, margin 0.005", WORLDS["physics"], 0.005),
    *(
        (f"physics, settle 1, margin {m}", WORLDS["physics, settle 1"], m)
        for m in (0.001, 0.002, 0.005, 0.01)
    ),
    ("geared, margin 0.005", WORLDS["geared"], 0.005),
    ("geared, settle 1, margin 0.005", WORLDS["geared, settle 1"], 0.005),
]


def timestep_table(steps: int = 600, seed: int = 0) -> str:
    """A scripted route (runs of one action) at several substep counts, against 80."""
    rng = np.random.default_rng(seed)
    route: list[int] = []
    while len(route) < steps:
        route += [int(rng.integers(0, 4))] * int(rng.integers(1, 15))
    route = route[:steps]

    def drive(sub: int) -> tuple[np.ndarray, np.ndarray, float]:
        sim = MazeSim(MazeConfig(dynamics="physics", physics_substeps=sub))
        poses, hits = [], []
        t0 = time.perf_counter()
        for a in route:
            hits.append(sim.step(a).collided)
            poses.append(sim.pose)
        return np.array(poses), np.array(hits), (time.perf_counter() - t0) / steps * 1e6

    ref, hits, _ = drive(80)
    first = int(np.argmax(hits)) if hits.any() else steps
    lines = [
        f"route of {steps} steps, first wall contact at step {first} (at 80 substeps)",
        "substeps  µs a step  error before first contact (mm, deg)   at the route's end (mm)",
    ]
    for sub in (10, 20, 40):
        p, _, us = drive(sub)
        mm = 1000 * np.hypot(*(p[:, :2] - ref[:, :2]).T)
        deg = np.degrees(np.abs((p[:, 2] - ref[:, 2] + np.pi) % (2 * np.pi) - np.pi))
        lines.append(
            f"{sub:>8}{us:>11.0f}{mm[:first].max():>17.1f}, {deg[:first].max():>5.2f}"
            f"{mm.max():>26.1f}"
        )
    return "\n".join(lines)


def scratch_table(
    features: FeatureMap, episodes: int, seed: int = 0, worlds: list[str] | None = None
) -> str:
    """A1 learning from scratch in each world (or those of ``worlds``, by their row names),
    and settled with a climb margin of 0.005: success and mean steps per 50 episodes."""
    lines = ["world                            success (mean steps) per 50 episodes"]
    rows = [(name, kw, 0.0) for name, kw in WORLDS.items()]
    for world in ("physics, settle 1", "geared, settle 1"):
        rows.append((f"{world}, margin 0.005", WORLDS[world], 0.005))
    if worlds:
        unknown = sorted(set(worlds) - {name for name, _, _ in rows})
        if unknown:
            raise SystemExit(f"--world {unknown[0]!r} is not a row; use one of "
                             f"{[name for name, _, _ in rows]}")  # fmt: skip
        rows = [row for row in rows if row[0] in worlds]
    for name, kw, margin in rows:
        blocks = _from_scratch(features, kw, OptionConfig(hc_margin=margin), episodes, seed)
        lines.append(f"{name:<33}{blocks}")
    return "\n".join(lines)


def _from_scratch(
    features: FeatureMap, world: dict[str, Any], options: OptionConfig, episodes: int, seed: int
) -> str:
    """An A1 learner's first ``episodes`` episodes from scratch in ``world``: success and
    mean steps per 50 episodes."""
    agent = SodaAgent(
        ScanEnv(MazeConfig(**world)), features, condition="A1", seed=seed, options=options
    )
    stats = [agent.run_episode()[0] for _ in range(episodes)]
    blocks = [stats[i : i + 50] for i in range(0, episodes, 50)]
    return "  ".join(
        f"{np.mean([s.success for s in b]):.2f} ({np.mean([s.steps for s in b]):.0f})"
        for b in blocks
    )


# Short scripted routes: the options' building blocks (runs of one action, probes).
SHORT_ROUTES = {
    "forward 10": [FORWARD] * 10,
    "left 10": [LEFT] * 10,
    "right 10": [RIGHT] * 10,
    "backward 10": [BACKWARD] * 10,
    "square": [FORWARD] * 5 + [LEFT] * 5 + [BACKWARD] * 5 + [RIGHT] * 5,
    "zigzag": [FORWARD, LEFT] * 10,
    "probes": [FORWARD, BACKWARD, BACKWARD, FORWARD, LEFT, RIGHT, RIGHT, LEFT] * 3,
}


def _short_drive(
    route: list[int], sub: int = 20, iterations: int | None = None, drive: Drive = "direct"
) -> Any:
    sim = MazeSim(MazeConfig(dynamics="physics", physics_substeps=sub, physics_drive=drive))
    if iterations is not None:
        sim.model.opt.iterations = iterations
    poses = []
    t0 = time.perf_counter()
    for a in route:
        sim.step(a)
        poses.append(sim.pose)
    return np.array(poses), (time.perf_counter() - t0) / len(route) * 1e6


def settings_table() -> str:
    """Cheaper settings against today's 20 x 5 ms over the short routes: the worst error."""
    ref = {name: _short_drive(r)[0] for name, r in SHORT_ROUTES.items()}
    lines = [
        f"{len(SHORT_ROUTES)} short routes ({', '.join(SHORT_ROUTES)}) against 20 x 5 ms",
        "setting                  µs a step   worst error (mm, deg)",
    ]
    settings: tuple[tuple[str, dict[str, Any]], ...] = (
        ("20 substeps (today)", {}),
        ("10 substeps", {"sub": 10}),
        ("15 substeps", {"sub": 15}),
        ("40 substeps", {"sub": 40}),
        ("solver iterations 5", {"iterations": 5}),
    )
    for name, kw in settings:
        runs = {n: _short_drive(r, **kw) for n, r in SHORT_ROUTES.items()}
        mm, deg = _worst({n: p for n, (p, _) in runs.items()}, ref)
        cost = [us for _, us in runs.values()]
        lines.append(f"{name:<24}{np.mean(cost):>10.0f}{mm:>14.2f}, {deg:.3f}")
    return "\n".join(lines)


def _worst(poses: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> tuple[float, float]:
    """The worst (mm, deg) between two drives of every short route."""
    mm = deg = 0.0
    for name, p in poses.items():
        r = ref[name]
        mm = max(mm, float(1000 * np.hypot(*(p[:, :2] - r[:, :2]).T).max()))
        dth = (p[:, 2] - r[:, 2] + np.pi) % (2 * np.pi) - np.pi
        deg = max(deg, float(np.degrees(np.abs(dth)).max()))
    return mm, deg


DRIVE_SUBSTEPS = (5, 10, 20, 40)
DRIVE_REFERENCE = 400  # substeps of 0.25 ms: converged to 0.03 mm on these routes


def drive_table() -> str:
    """Each drive at several substep counts against itself at :data:`DRIVE_REFERENCE` over
    the short routes (the worst error, the cost), and what its converged robot does: ten
    forward steps, ten left turns, one forward step from rest, a probe and its reverse."""
    lines = [
        f"{len(SHORT_ROUTES)} short routes, each drive against itself at {DRIVE_REFERENCE} "
        "substeps: worst error (mm, deg) and µs a step",
        "drive   " + "".join(f"{f'{n} substeps':>24}" for n in DRIVE_SUBSTEPS),
    ]
    moves = []
    drives: tuple[Drive, ...] = ("direct", "geared")
    for drive in drives:
        ref = {n: _short_drive(r, DRIVE_REFERENCE, drive=drive)[0] for n, r in SHORT_ROUTES.items()}
        cells = []
        for sub in DRIVE_SUBSTEPS:
            runs = {n: _short_drive(r, sub, drive=drive) for n, r in SHORT_ROUTES.items()}
            mm, deg = _worst({n: p for n, (p, _) in runs.items()}, ref)
            us = np.mean([u for _, u in runs.values()])
            cells.append(f"{mm:8.2f}, {deg:6.3f} {us:6.0f}")
        lines.append(f"{drive:<8}" + "".join(f"{c:>24}" for c in cells))
        start = MazeSim(MazeConfig(dynamics="physics")).pose
        first = _short_drive([FORWARD], DRIVE_REFERENCE, drive=drive)[0][-1]
        back = _short_drive([FORWARD, BACKWARD], DRIVE_REFERENCE, drive=drive)[0][-1]
        moves.append(
            f"{drive:<8}{_moved(start, tuple(ref['forward 10'][-1]))[0]:>14.0f}"
            f"{_moved(start, tuple(ref['left 10'][-1]))[1]:>14.1f}"
            f"{_moved(start, tuple(first))[0]:>18.1f}{_moved(start, tuple(back))[0]:>20.1f}"
        )
    lines += [
        "",
        f"the converged robot ({DRIVE_REFERENCE} substeps; the kinematic robot: 250 mm, 90.0 "
        "deg, 25.0 mm, 0.0 mm)",
        "drive     forward 10 mm   left 10 deg   first step mm   probe+reverse mm",
        *moves,
    ]
    return "\n".join(lines)


PHYSICS_WORLD = "geared, settle 1"  # the physics preset's robot
RULE_WORLDS = ("kinematic", PHYSICS_WORLD)
NUM_PROBES = len(NAMES)


def physics_gng(seed: int) -> FeatureMap:
    """The physics preset's calibrated GNG of ``seed`` (walked in physics), from the GNG cache
    (trained on its walk when missing, as ``soda-bench reproduce --preset physics`` does)."""
    from ..experiments.design.config import PRESETS
    from ..experiments.running.runner import cached_gng, default_cache_dir

    path = cached_gng(PRESETS["physics"], seed, default_cache_dir())
    return FeatureMap(load_gng(path).gng.W)


def _traced_climbs(features: FeatureMap, episodes: int, seed: int = 0) -> list[list[str]]:
    """The paper's climbs in the physics preset's world over an A1 learner's first
    ``episodes`` episodes that ran to their cap, each as its first rounds: per probe the
    reading before it, after it and after its reverse, then the move and its reading."""
    env = ScanEnv(MazeConfig(**WORLDS[PHYSICS_WORLD]))
    agent = SodaAgent(env, features, condition="A1", seed=seed, compiled=False)
    runner, climbs = agent.runner, []
    hill_climb, act = OptionRunner.hill_climb, OptionRunner.act
    hits: list[bool] = []

    def logged_act(a: int, out: OptionResult) -> Any:
        tr = act(runner, a, out)
        hits.append(bool(tr.collided))
        return tr

    def traced(out: OptionResult | None = None) -> OptionResult:
        runner.scan_log, runner.act = [runner.x], logged_act  # type: ignore[method-assign]
        hits.clear()
        done = hill_climb(runner, out)
        scans, runner.scan_log = runner.scan_log, None
        del runner.act  # back to the class's
        if done.reason == HC_CAP:
            ds = features.winner(scans[0])
            climbs.append(_rounds(done.actions[done.tf_tau :], hits, scans, features, ds))
        return done

    runner.hill_climb = traced  # type: ignore[method-assign]
    for _ in range(episodes):
        agent.run_episode()
    return climbs


def _rounds(
    actions: list[int], hits: list[bool], scans: list[np.ndarray], f: FeatureMap, ds: int
) -> list[str]:
    """A climb's first rounds: each probe (the reading before it > after it > after its
    reverse, or "collided": not reversed), then the move (> its reading). ``hits``: whether
    each step collided."""
    a = [f.activation(x, ds) for x in scans]
    lines: list[str] = []
    probes: list[str] = []
    i = 0
    while i < len(actions) and len(lines) < 3:
        j = actions[i]
        if len(probes) == NUM_PROBES:
            lines.append("  ".join(probes) + f"   move {NAMES[j]}: {a[i]:.3f}>{a[i + 1]:.3f}")
            probes, i = [], i + 1
        elif hits[i]:
            probes.append(f"{NAMES[j][0].upper()} {a[i]:.3f}>{a[i + 1]:.3f} (collided)")
            i += 1
        else:
            probes.append(f"{NAMES[j][0].upper()} {a[i]:.3f}>{a[i + 1]:.3f}>{a[i + 2]:.3f}")
            i += 2
    return lines


def rule_table(features: FeatureMap, episodes: int, scratch: int, seed: int = 0) -> str:
    """Section 9: a capped paper climb's first rounds; each rule's climbs over an A1
    learner's first ``episodes`` episodes in each world; A1 from scratch for ``scratch``
    episodes in the physics preset's world under each rule."""
    climbs = _traced_climbs(features, episodes, seed)
    lines = [
        f"the first rounds of the first of {len(climbs)} paper climbs that ran to their cap "
        f"({PHYSICS_WORLD}); per probe: the reading before it > after it > after its reverse"
    ]
    lines += climbs[0] if climbs else ["(none ran to its cap)"]
    lines.append("")
    lines.append(
        "world               rule           options  climbs capped  climb steps "
        "(median, 90%)  converged  success   idle climbs' drift (mean mm, mean deg)"
    )
    for name in RULE_WORLDS:
        for rule in HC_RULES:
            agent, log = _logged_agent(ScanEnv(MazeConfig(**WORLDS[name])), features, seed, rule)
            wins = sum(agent.run_episode()[0].success for _ in range(episodes))
            converged = sum(r[1] == CONVERGED for r in log) / len(log)
            capped, climb, drift = _climb_cells(log)
            lines.append(
                f"{name:<20}{rule:<15}{len(log):>7}{capped}{climb}"
                f"{converged:>11.1%}{wins:>6} of {episodes}{drift}"
            )
    if scratch:
        lines.append("")
        lines.append(f"A1 from scratch in {PHYSICS_WORLD}: success (mean steps) per 50 episodes")
        for rule in HC_RULES:
            options = OptionConfig(hc_rule=rule)
            world = WORLDS[PHYSICS_WORLD]
            lines.append(f"{rule:<14}" + _from_scratch(features, world, options, scratch, seed))
    return "\n".join(lines)


def route_table(results: str, run_id: str, *, rows: int = 8) -> str:
    """Section 10: a learned run's next episode from its final checkpoint (the route ``soda-bench
    paper`` counts), option by option: the options that end in the state they began in, and
    whether they end where they began (a cycle the greedy policy only leaves as online Sarsa
    lowers the option's value)."""
    from ..experiments.analysis.report import replay_episode
    from ..experiments.records.results import open_results

    store, cfg = open_results(results)
    with store:
        run = next((r for r in store.runs() if r["run_id"] == run_id), None)
        if run is None:
            raise SystemExit(f"--route: {results} has no run {run_id!r}")
        ep = replay_episode(store, cfg, run)
    if ep is None:
        return "the replayed episode took no step"
    states, poses, options = ep["states"], ep["decision_poses"], ep["options"]
    ends = [*poses[1:], ep["path"][-1]]
    lines = [
        f"{run_id} of {results}, after {ep['after_episodes']} episodes: {ep['decisions']} "
        f"decisions, {ep['steps']} primitive steps, success {ep['success']}",
        "decision  state -> next  option  TF steps (why it ended)  HC steps  "
        "moved from the decision's start (mm, deg)",
    ]
    returns = cycles = cycle_steps = 0
    for k, (o, start, end) in enumerate(zip(options, poses, ends, strict=True)):
        mm, deg = _moved(tuple(start), tuple(end))
        same = states[k] == states[k + 1]
        returns += same
        in_place = same and mm < 1.0 and abs(deg) < 0.1
        cycles += in_place
        cycle_steps += o["tau"] if in_place else 0
        if k < rows or (same and k < 2 * rows):
            lines.append(
                f"{k:>8}  {states[k]:>5} -> {states[k + 1]:<4}  {NAMES[o['option']]:<8}"
                f"{o['tf_tau']:>4} ({o['tf_reason']}){'':<8}{o['tau'] - o['tf_tau']:>4}  "
                f"{mm:8.1f} {deg:6.2f}"
            )
    lines.append(
        f"options that end in the state they began in: {returns} of {len(options)}; of them "
        f"{cycles} end within 1 mm and 0.1 deg of where they began, in {cycle_steps} of the "
        f"episode's {ep['steps']} primitive steps"
    )
    return "\n".join(lines)


# The figure's runs: label -> published directory (its A1 runs), and their colours (A1's red,
# lighter in the kinematic twin; the paper's climb grey).
FIGURE_RUNS = {
    "A1 first-choice, physics": "published/physics-first-choice",
    "A1 first-choice, kinematic twin": "published/physics-twin-first-choice",
    "A1 paper's climb, kinematic twin": "published/physics-twin",
}
FIGURE_COLORS = dict(zip(FIGURE_RUNS, ("#d62728", "#ff9896", "#555555"), strict=True))


def completion_figure(out: str, *, runs: dict[str, str] | None = None) -> str:
    """Section 11: A1's completion per episode (25-episode average, ±1 s.e. over runs) from
    the published runs of :data:`FIGURE_RUNS`, as ``out`` (PNG and PDF)."""
    from pathlib import Path

    from ..experiments.analysis.figures import plot_completion
    from ..experiments.analysis.report import curves
    from ..experiments.records.results import open_results

    success = {}
    for label, results in (runs or FIGURE_RUNS).items():
        store, cfg = open_results(results)
        with store:
            success[label] = curves(store, cfg)["A1"]["success"]
    paths = plot_completion(success, Path(out), window=25, colors=FIGURE_COLORS)
    return "\n".join(
        [f"{label}: {len(s)} runs of {s.shape[1]} episodes" for label, s in success.items()]
        + [f"wrote {', '.join(str(p) for p in paths)}"]
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m soda_bench.measure.physics_look")
    p.add_argument("--gng", default="published/paper/gngs/gng-0.npz", help="a GNG file")
    p.add_argument("--episodes", type=int, default=5, help="A1 episodes a world (5)")
    p.add_argument("--learn", type=int, default=500, help="kinematic episodes to learn (500)")
    p.add_argument("--transfer", type=int, default=10, help="episodes in each world after (10)")
    p.add_argument("--scratch", type=int, default=0, help="A1 episodes from scratch (0: skip)")
    p.add_argument("--world", action="append", help="section 6's rows: only this one (repeatable)")
    p.add_argument("--only", type=int, action="append", help="a section to run (1-11)")
    p.add_argument(
        "--rule", type=int, default=-1, help="section 9's A1 episodes from scratch (-1: skip 9)"
    )
    p.add_argument("--physics-gng", type=int, default=0, help="section 9's GNG seed (0)")
    p.add_argument(
        "--route",
        metavar="RESULTS:RUN",
        help="section 10: a learned run's route option by option (e.g. "
        "published/physics-first-choice:A1-g0-r1; default: skip 10)",
    )
    p.add_argument(
        "--figure",
        metavar="OUT",
        help="section 11: A1's completion in physics and in the kinematic twin, from the "
        "published runs, to OUT (.png and .pdf; default: skip 11)",
    )
    args = p.parse_args(argv)
    features = FeatureMap(load_gng(args.gng).gng.W)
    t0 = time.perf_counter()
    sections = [
        ("1. One A0 step from rest, in sequence", step_table),
        ("2. A probe and its reverse (20 poses)", probe_table),
        (
            f"3. The options of an A1 learner's first {args.episodes} episodes ({args.gng})",
            lambda: option_table(features, args.episodes),
        ),
        (
            f"4. A1 learned {args.learn} episodes in the kinematic world, then {args.transfer} "
            "more in each world",
            lambda: transfer_table(features, args.learn, args.transfer),
        ),
        (
            "5. The physics step's timestep",
            lambda: timestep_table() + "\n\n" + settings_table(),
        ),
        (
            f"6. A1 learning from scratch, {args.scratch} episodes a world",
            lambda: scratch_table(features, args.scratch, worlds=args.world),
        ),
        (
            f"7. Table 4 with a climb margin (options.hc_margin): {args.transfer} episodes",
            lambda: transfer_table(features, args.learn, args.transfer, rows=MARGIN_ROWS),
        ),
        ("8. The geared drive (physics_drive)", drive_table),
        (
            f"9. The climb rule (options.hc_rule): the physics preset's GNG {args.physics_gng}, "
            f"{args.episodes} episodes, {max(args.rule, 0)} from scratch",
            lambda: rule_table(physics_gng(args.physics_gng), args.episodes, max(args.rule, 0)),
        ),
        (
            f"10. A learned route, option by option ({args.route})",
            lambda: route_table(*args.route.rsplit(":", 1)),
        ),
        (
            f"11. A1's completion in physics and in the kinematic twin ({args.figure})",
            lambda: completion_figure(args.figure),
        ),
    ]
    for i, (title, table) in enumerate(sections, 1):
        # sections that run only when their option asks for them
        off = {6: not args.scratch, 9: args.rule < 0, 10: not args.route, 11: not args.figure}
        if (args.only and i not in args.only) or off.get(i, False):
            continue
        print(f"\n{title}\n{table()}", flush=True)
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
