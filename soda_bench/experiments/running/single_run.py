"""One SODA agent in one maze, from the command line: per-episode log, Q-table, trajectory."""

from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, cast

import numpy as np

from ... import __version__
from ...agents.checks import check_bool, check_int, check_layout, shown
from ...agents.features import FeatureMap
from ...agents.gng import load_gng
from ...agents.options import OptionConfig
from ...agents.sarsa import SarsaConfig
from ...agents.soda import LEARNERS, Condition, EpisodeStats, EpisodeTrace, SodaAgent
from ...atomic import atomic_path, write_text, write_with
from ...envs.config import NUM_BEAMS, MazeConfig
from ...envs.scan_env import ScanEnv
from ...errors import ConfigError, StoreError

EPISODE_FIELDS = [f.name for f in fields(EpisodeStats)]


def _output_dir(out: Any) -> Path:
    """``out`` as a folder the run's files can be written to (made if missing)."""
    if not isinstance(out, (str, Path)) or not str(out).strip():
        raise ConfigError(f"out={shown(out)} is not allowed; use a folder path")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise StoreError(path, "is a file; give a folder for the run's files")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise StoreError(path, f"cannot be created ({err.strerror or err})") from None
    if not os.access(path, os.W_OK):
        raise StoreError(path, "cannot be written (the folder is not writable)")
    return path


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
    # Everything is checked before the first episode: bad values, the GNG file, the layout
    # and the output folder.
    episodes = check_int("episodes", episodes, lo=1)
    if not isinstance(condition, str) or condition not in LEARNERS:
        raise ConfigError(f"condition={condition!r} is not allowed; use one of {LEARNERS}")
    progress = check_bool("progress", progress)
    maze = check_layout(layout)
    layout = str(layout)
    out = _output_dir(out)
    gng_file = load_gng(gng)
    trained_in = gng_file.meta.get("layout")
    if trained_in is not None and trained_in != layout:
        raise ConfigError(
            f"the GNG {str(gng)!r} was trained in layout {trained_in!r}, not {layout!r}; "
            f"train one in {layout!r} with soda-bench gng train --layout {layout}"
        )
    features = FeatureMap(gng_file.gng.W, beams=NUM_BEAMS)
    env = ScanEnv(MazeConfig(layout=maze))
    agent = SodaAgent(
        env, features, condition=cast(Condition, condition), sarsa=sarsa, options=options, seed=seed
    )  # the condition was checked above
    run_info: dict[str, Any] = {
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
    # Every file is written whole or not at all (a temporary file, then a rename): a killed
    # run leaves the previous run's files, never half of a new one.
    write_text(out / "run.json", json.dumps(run_info, indent=2))
    from tqdm.auto import tqdm

    history: list[EpisodeStats] = []
    trace: EpisodeTrace | None = None
    t0 = time.perf_counter()
    with (
        atomic_path(out / "episodes.csv") as csv_tmp,
        csv_tmp.open("w", newline="") as fh,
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

    def q_table(tmp: Path) -> None:
        with tmp.open("wb") as qfh:  # a file object: np.savez appends no ".npz"
            np.savez(qfh, Q=agent.Q, condition=np.array(condition), seed=np.array(seed))

    write_with(out / "q_table.npz", q_table)
    assert trace is not None  # the last episode is recorded (episodes >= 1, checked)
    write_text(out / "last_episode.json", json.dumps(_trace_json(trace, history[-1]), indent=1))
    run_info["wall_seconds"] = time.perf_counter() - t0
    write_text(out / "run.json", json.dumps(run_info, indent=2))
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
