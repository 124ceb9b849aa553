"""One SODA agent in one maze, from the command line: per-episode log, Q-table, trajectory."""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..agents.features import FeatureMap
from ..agents.gng import load_gng
from ..agents.options import OptionConfig
from ..agents.sarsa import SarsaConfig
from ..agents.soda import EpisodeStats, EpisodeTrace, SodaAgent
from ..envs.config import MazeConfig
from ..envs.scan_env import ScanEnv

EPISODE_FIELDS = [f.name for f in fields(EpisodeStats)]


def train_agent(
    *,
    condition: str,
    gng: str | Path,
    episodes: int,
    seed: int = 0,
    out: str | Path = "run_out",
    layout: str = "tmaze",
    sarsa: SarsaConfig | None = None,
    options: OptionConfig | None = None,
    progress: bool = True,
) -> list[EpisodeStats]:
    """Train one agent; write ``episodes.csv``, ``q_table.npz``, ``last_episode.json`` and
    ``run.json`` (the config) under ``out``."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} is not allowed; use an integer >= 1")
    gng_file = load_gng(gng)
    trained_in = gng_file.meta.get("layout")
    if trained_in is not None and trained_in != layout:
        raise ValueError(
            f"the GNG {str(gng)!r} was trained in layout {trained_in!r}, not {layout!r}; "
            f"train one in {layout!r} with soda-bench gng train --layout {layout}"
        )
    features = FeatureMap(gng_file.gng.W)
    env = ScanEnv(MazeConfig(layout=layout))
    agent = SodaAgent(env, features, condition=condition, sarsa=sarsa, options=options, seed=seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run_info = {
        "condition": condition,
        "gng": str(gng),
        "gng_seed": gng_file.seed,
        "gng_units": features.n_units,
        "episodes": episodes,
        "seed": seed,
        "layout": layout,
        "sarsa": asdict(agent.sarsa_config),
        "options": asdict(agent.runner.config),
        "soda_bench": __version__,
    }
    (out / "run.json").write_text(json.dumps(run_info, indent=2))
    from tqdm.auto import tqdm

    history: list[EpisodeStats] = []
    trace: EpisodeTrace | None = None
    t0 = time.perf_counter()
    with (
        (out / "episodes.csv").open("w", newline="") as fh,
        tqdm(
            total=episodes, desc=f"{condition} seed {seed}", unit="ep", disable=not progress
        ) as bar,
    ):
        writer = csv.DictWriter(fh, fieldnames=EPISODE_FIELDS)
        writer.writeheader()
        for ep in range(episodes):
            stats, trace = agent.run_episode(record=ep == episodes - 1)
            history.append(stats)
            writer.writerow(asdict(stats))
            recent = history[-100:]
            bar.set_postfix(
                success=f"{np.mean([s.success for s in recent]):.0%}",
                steps=stats.steps,
                decisions=stats.decisions,
            )
            bar.update()
    np.savez(out / "q_table.npz", Q=agent.Q, condition=np.array(condition), seed=np.array(seed))
    (out / "last_episode.json").write_text(json.dumps(_trace_json(trace, history[-1]), indent=1))
    run_info["wall_seconds"] = time.perf_counter() - t0
    (out / "run.json").write_text(json.dumps(run_info, indent=2))
    return history


def _trace_json(trace: EpisodeTrace, stats: EpisodeStats) -> dict[str, Any]:
    def pose(p: Any) -> Any:
        return None if p is None else [round(float(v), 6) for v in p]

    return {
        "stats": asdict(stats),
        "decisions": [
            {**d, "pose": pose(d["pose"]), "rho": float(d["rho"])} for d in trace.decisions
        ],
        "path": [pose(p) for p in trace.path],
        "actions": trace.actions,
    }


def success_by_block(history: list[EpisodeStats], block: int = 100) -> list[float]:
    """Success rate per consecutive block of ``block`` episodes."""
    s = np.array([h.success for h in history], dtype=float)
    return [float(s[i : i + block].mean()) for i in range(0, len(s), block)]
