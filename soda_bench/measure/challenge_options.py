"""What the real-world challenge does to the paper's agent, part by part (docs/robustness.md,
"What the noise does to SODA's options")::

    python -m soda_bench.measure.challenge_options [--gngs 0 1 2] [--episodes 100]
        [--levels none easy medium hard] [--cache DIR]

For each level, the paper design's GNGs of those seeds (the calibrated network on the design's
walk, played under the level as its runs' walks are: the published GNGs of
``published/paper`` and ``published/challenge-medium`` are these), then A1 learning from
scratch (the paper's agent unchanged; the reference path, each decision recorded; seed 0) for
``--episodes`` episodes on each. Per level, over every GNG's decisions:

- the GNG's units (the distinctive states there are) and the states its decisions left from;
- trajectory-following: its steps, and why it ended (the winner changed, a collision, the cap);
- hill-climbing: its steps, and the share of climbs the cap cut off;
- the options' ends: for each (state, option) pair taken at least 5 times, the share of its
  ends that are its most frequent next state (1 where an option from a state always ends in
  one state; below 1 in the exact world too, since a state covers many poses), and the share
  of options that end in the state they began in.

About three minutes for the four levels here (the GNGs are trained once into ``--cache``).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ..agents.features import FeatureMap
from ..agents.gng import load_gng
from ..agents.options import COLLISION, HC_CAP, TF_CAP, WINNER_CHANGED
from ..agents.soda import SodaAgent
from ..envs.challenge import challenge_spec
from ..envs.scan_env import ScanEnv
from ..experiments.design.config import PRESETS
from ..experiments.running.runner import cached_gng

LEVELS = ("none", "easy", "medium", "hard")
MIN_TAKEN = 5  # times a (state, option) pair is taken before its ends are counted


def decisions(level: str, gng_seed: int, episodes: int, cache: Path) -> tuple[int, list[dict]]:
    """The GNG's units and every decision of A1's first ``episodes`` episodes on it."""
    cfg = dataclasses.replace(PRESETS["paper"], challenge=challenge_spec(level))
    features = FeatureMap(load_gng(cached_gng(cfg, gng_seed, cache)).gng.W)
    agent = SodaAgent(ScanEnv(cfg.maze_config()), features, condition="A1", seed=0, compiled=False)
    out: list[dict] = []
    for _ in range(episodes):
        _, trace = agent.run_episode(record=True)
        assert trace is not None
        out += trace.decisions
    return features.n_units, out


def summarise(units: list[int], ds: list[dict]) -> dict[str, Any]:
    """The table's row of one level (see the module docstring)."""
    tf = Counter(d["tf_reason"] for d in ds)
    gngs = {d["gng"] for d in ds}
    n = max(1, sum(tf.values()))
    pairs: dict[tuple[int, int, int], Counter] = {}  # (GNG, state, option): its next states
    for d in ds:
        pairs.setdefault((d["gng"], d["state"], d["option"]), Counter())[d["next_state"]] += 1
    taken = [c for c in pairs.values() if sum(c.values()) >= MIN_TAKEN]
    modal = sum(c.most_common(1)[0][1] for c in taken) / max(1, sum(sum(c.values()) for c in taken))
    return {
        "units": float(np.mean(units)),
        "states": float(np.mean([len({d["state"] for d in ds if d["gng"] == g}) for g in gngs])),
        "decisions": len(ds),
        "tf_steps": float(np.mean([d["tf_tau"] for d in ds])),
        "tf_winner": tf[WINNER_CHANGED] / n,
        "tf_collision": tf[COLLISION] / n,
        "tf_cap": tf[TF_CAP] / n,
        "hc_steps": float(np.mean([d["tau"] - d["tf_tau"] for d in ds])),
        "hc_cap": sum(d["reason"] == HC_CAP for d in ds) / max(1, len(ds)),
        "modal_end": modal,
        "pairs": len(taken),
        "same_state": sum(d["next_state"] == d["state"] for d in ds) / max(1, len(ds)),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--gngs", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--levels", nargs="+", default=list(LEVELS), choices=LEVELS)
    p.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "soda_bench")
    args = p.parse_args(argv)
    rows = {}
    for level in args.levels:
        units, ds = [], []
        for g in args.gngs:
            n, got = decisions(level, g, args.episodes, args.cache)
            units.append(n)
            ds += [{**d, "gng": g} for d in got]
        rows[level] = summarise(units, ds)
    print(
        f"A1's first {args.episodes} episodes on the paper design's GNGs {args.gngs} (means over "
        "the GNGs; the options' shares over every decision)"
    )
    head = (
        "level   units  states left  decisions  TF steps  TF ends: winner/collision/cap  "
        "HC steps  HC capped  ends in its modal state  ends where it began"
    )
    print(head)
    for level, r in rows.items():
        print(
            f"{level:7s} {r['units']:5.1f}  {r['states']:11.1f}  {r['decisions']:9,}  "
            f"{r['tf_steps']:8.1f}  {r['tf_winner']:.3f} / {r['tf_collision']:.3f} / "
            f"{r['tf_cap']:.3f}      {r['hc_steps']:8.1f}  {r['hc_cap']:9.3f}  "
            f"{r['modal_end']:.3f} ({r['pairs']} pairs)      {r['same_state']:.3f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
