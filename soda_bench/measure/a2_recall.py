"""Why A2's remembered climbs are not recalled under the real-world challenge (docs/agent.md,
"A2 under the real-world challenge")::

    python -m soda_bench.measure.a2_recall [--level medium] [--episodes 300]
        [--tolerance 0 40 80 160] [--gng-seed 1] [--walk-steps 200000]

Three tables. (1) The sensor's own spread: two readings of one pose at each level, the RMS
distance between them over all 180 beams and over the beams both read short of the cap (a
dropout reads the cap). (2) A2 (``policy=replay``, ``finish=probe``, seed 0) at ``--level``
with the exact recall: at each climb its recall tried (ds trusted, a start remembered), the
distance from the climb's start scan to ds's nearest remembered start, by both measures.
(3) A1 and that A2 in the exact world and at ``--level``, the A2 at each ``--tolerance``, and
A2 learning its climbs from what the probes measured (``policy=worth``, ``finish=probe``):
success and steps of an episode over the last 50 episodes, learned climbs (replayed, or the
local policy's) and probe climbs. One calibrated GNG walked in the exact world
(``--gng-seed``, ``--walk-steps``); the reference (Python) agent, so that its climbs can be
watched; about five minutes here.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

import numpy as np

from .. import noise as nz
from ..agents.features import FeatureMap
from ..agents.interface import MM_PER_M
from ..agents.learned_hc import LearnedHCConfig
from ..agents.soda import SodaAgent
from ..envs.config import MazeConfig
from ..envs.core import MazeSim
from ..envs.scan_env import ScanEnv
from ..experiments.running.gng_train import train_feature_map
from ..protocol import MAX_RANGE

CAP_MM = MAX_RANGE * MM_PER_M
LAST = 50  # episodes the agent's rows are read over


def rms(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise RMS distance (mm) of scans ``a`` and ``b`` (mm, rows broadcast): over all
    beams, and over the beams both read short of the cap (NaN where there is none)."""
    e = a - b
    short = (a < CAP_MM) & (b < CAP_MM)
    n = short.sum(axis=-1)
    kept = np.where(short, e, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt((e * e).mean(axis=-1)), np.sqrt((kept * kept).sum(axis=-1) / n)


def sensor_spread(level: str, pairs: int = 200) -> tuple[float, float]:
    """Median RMS distance between two readings of the start pose at ``level``: all beams,
    and the beams both read short of the cap."""
    sim = MazeSim(MazeConfig(challenge=level))
    sim.reset(np.random.default_rng(0))
    robot = sim.robot()
    assert robot is not None and robot.noise is not None
    raw = robot.raw.copy()
    out = np.empty(raw.shape[0], np.float32)
    reads = []
    for _ in range(2 * pairs):
        nz.observe(robot.noise, raw, out)
        reads.append(out.astype(np.float64) * MM_PER_M)
    r = np.array(reads)
    every, short = rms(r[0::2], r[1::2])
    return float(np.median(every)), float(np.median(short))


def play(
    features: FeatureMap,
    level: str,
    episodes: int,
    hc: LearnedHCConfig | None,
    *,
    watch: bool = False,
) -> dict[str, Any]:
    """A2 with ``hc`` at ``level`` (A1, the paper's climb alone, with None); with ``watch``,
    each tried recall's distances to the nearest remembered start."""
    agent = SodaAgent(
        ScanEnv(MazeConfig(challenge=level)),
        features,
        condition="A1" if hc is None else "A2",
        seed=0,
        compiled=False,
        learned_hc=hc,
    )
    climbing = agent.climbing
    seen: list[tuple[float, float]] = []
    if watch and climbing is not None:
        climb = climbing.climb

        def watched(runner: Any, out: Any) -> Any:
            c = climbing.climbers.get(runner.features.winner(runner.x))
            if c is not None and c.starts and climbing._trusted(c):
                every, short = rms(np.stack(c.starts), np.asarray(runner.x, dtype=np.float64))
                seen.append((float(every.min()), float(np.nanmin(short))))
            return climb(runner, out)

        climbing.climb = watched  # type: ignore[method-assign]
    stats = [agent.run_episode()[0] for _ in range(episodes)]
    last = stats[-LAST:]
    summary = climbing.summary() if climbing is not None else {}
    return {
        "success": float(np.mean([s.success for s in last])),
        "steps": float(np.mean([s.steps for s in last])),
        "learned": summary.get("learned_climbs"),
        "probe": summary.get("probe_climbs"),
        "distances": np.array(seen).reshape(-1, 2),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--level", default="medium")
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("--tolerance", type=float, nargs="+", default=[0.0, 40.0, 80.0, 160.0])
    p.add_argument("--gng-seed", type=int, default=1)
    p.add_argument("--walk-steps", type=int, default=200_000)
    args = p.parse_args(argv)
    print("(1) two readings of one pose, median RMS distance (mm a beam)")
    print("level    all beams  beams short of the cap")
    for level in ("easy", "medium", "hard"):
        every, short = sensor_spread(level)
        print(f"{level:8s} {every:9.0f}  {short:22.1f}")
    network, _ = train_feature_map(
        config="calibrated", seed=args.gng_seed, steps=args.walk_steps, progress=False
    )
    features = FeatureMap(network.W)
    replay = LearnedHCConfig(policy="replay", finish="probe")
    n = args.episodes
    rows = [
        ("none", "A1", play(features, "none", n, None)),
        ("none", "A2 replay", play(features, "none", n, replay)),
        (args.level, "A1", play(features, args.level, n, None)),
    ]
    watched = play(features, args.level, n, replay, watch=True)
    rows.append((args.level, "A2 replay", watched))
    rows += [
        (
            args.level,
            f"A2 replay, tolerance {tol:g}",
            play(features, args.level, n, replace(replay, tolerance=tol)),
        )
        for tol in args.tolerance
        if tol > 0
    ]
    worth = LearnedHCConfig(policy="worth", finish="probe")
    rows.append((args.level, "A2 worth", play(features, args.level, n, worth)))
    d = watched["distances"]
    print(f"\n(2) {args.level}: {len(d)} tried recalls, the start's RMS distance (mm a beam)")
    print("to ds's nearest remembered start:   p10    p50    p90   within 40 / 80 / 160 mm")
    for k, name in ((0, "all beams"), (1, "beams short of the cap")):
        if not len(d):
            break
        q = np.percentile(d[:, k], [10, 50, 90])
        within = " / ".join(f"{np.mean(d[:, k] <= t):.3f}" for t in (40, 80, 160))
        print(f"  {name:31s} {q[0]:5.0f}  {q[1]:5.0f}  {q[2]:5.0f}   {within}")
    print(f"\n(3) the last {LAST} of {n} episodes (A2: finish=probe)")
    print("level   agent                    success  steps an episode  learned climbs  probes")
    for level, name, row in rows:
        learned, probe = (
            ("—", "—") if row["learned"] is None else (f"{row['learned']:,}", f"{row['probe']:,}")
        )
        print(
            f"{level:7s} {name:23s}  {row['success']:7.2f}  {row['steps']:16,.0f}  "
            f"{learned:>14s}  {probe:>6s}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
