"""What a bigger experiment would cost, projected from a measured one (``soda-bench project``).

From a results store: each condition's measured agent time per primitive step (episode wall
times over their steps, learning included), and each run's episode lengths. A run of the
target config is taken to play its first episodes as the measured runs did (their mean length
at each episode index) and every later episode at the mean length of the measured runs' last
10% of episodes (A0 runs mostly time out throughout; A1 runs have learned by then). The wall
time on W workers is the larger of the total agent time over W and the longest single run
(the runner schedules the longest runs first), which is the bound a perfect scheduler meets.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..agents.checks import check_int, shown
from ..errors import ConfigError
from .config import ExperimentConfig
from .published import is_published
from .results import open_results
from .runs import DB_NAME
from .store import Store

TAIL = 0.1  # the share of each measured run's last episodes that stands for later episodes


@dataclass(frozen=True)
class ConditionCost:
    condition: str
    us_per_step: float  # measured, learning included
    steps_per_run: float  # projected for the target's episodes
    runs: int  # in the target

    @property
    def run_seconds(self) -> float:
        return self.steps_per_run * self.us_per_step * 1e-6


def _episode_lengths(store: Store, condition: str) -> tuple[np.ndarray, float, float]:
    """(mean steps at each episode index over the runs that reached it, mean steps of the
    runs' last 10% of episodes, µs per primitive step) of one condition."""
    rows = store.conn.execute(
        "SELECT run_id, episode, steps, wall_time FROM episodes WHERE condition = ?"
        " ORDER BY run_id, episode",
        (condition,),
    ).fetchall()
    if not rows:
        raise ConfigError(
            f"{store.path} holds no episodes of condition {condition!r} to project from; "
            "project a target whose conditions the measured runs have (--set conditions=...)"
        )
    runs: dict[str, list[int]] = {}
    secs = steps = 0.0
    for run_id, _, n, wall in rows:
        runs.setdefault(run_id, []).append(int(n))
        secs += wall
        steps += n
    longest = max(len(v) for v in runs.values())
    sums, counts = np.zeros(longest), np.zeros(longest)
    tails = []
    for lengths in runs.values():
        arr = np.array(lengths, dtype=np.float64)
        sums[: len(arr)] += arr
        counts[: len(arr)] += 1
        tails.append(arr[-max(1, round(TAIL * len(arr))) :].mean())
    return sums / counts, float(np.mean(tails)), secs / steps * 1e6


def project(
    results: str | Path, target: ExperimentConfig, workers: tuple[int, ...] = (2, 16, 64, 240)
) -> dict[str, Any]:
    """Projected wall time of ``target`` on each worker count in ``workers``."""
    if not isinstance(results, (str, Path)) or not str(results).strip():
        raise ConfigError(f"results={shown(results)} is not allowed; use a results directory")
    if not isinstance(target, ExperimentConfig):
        raise ConfigError(f"target={shown(target)} is not allowed; use an ExperimentConfig")
    if isinstance(workers, (str, bytes)) or not isinstance(workers, (list, tuple)) or not workers:
        raise ConfigError(f"workers={shown(workers)} is not allowed; use a list of integers >= 1")
    workers = tuple(check_int("workers", w, lo=1, hi=10**6) for w in workers)
    path = Path(results)
    if not (path / DB_NAME).is_file() and not is_published(path):
        raise ConfigError(
            f"no results store or published directory at {path} (run `soda-bench reproduce` first)"
        )
    per_condition_runs = target.n_gngs * target.runs_per_gng
    costs = []
    store, _ = open_results(path)
    with store:
        for condition in target.conditions:
            profile, tail, us = _episode_lengths(store, condition)
            n = target.episodes
            head = profile[: min(n, len(profile))]
            steps = float(head.sum() + tail * max(0, n - len(head)))
            if target.budget_steps:
                steps = min(steps, float(target.budget_steps))
            costs.append(ConditionCost(condition, us, steps, per_condition_runs))
    total = sum(c.run_seconds * c.runs for c in costs)
    longest = max(c.run_seconds for c in costs)
    return {
        "results": str(store.path),
        "target": target.name,
        "conditions": [
            {
                "condition": c.condition,
                "us_per_step": c.us_per_step,
                "steps_per_run": c.steps_per_run,
                "runs": c.runs,
                "run_hours": c.run_seconds / 3600,
            }
            for c in costs
        ],
        "total_core_hours": total / 3600,
        "longest_run_hours": longest / 3600,
        "wall_hours": {w: max(total / w, longest) / 3600 for w in workers},
    }


def format_projection(p: dict[str, Any]) -> str:
    lines = [f"projection of preset {p['target']!r} from {p['results']}"]
    for c in p["conditions"]:
        lines.append(
            f"  {c['condition']}: {c['runs']} runs x {c['steps_per_run']:.3g} primitive steps "
            f"at {c['us_per_step']:.2f} µs (measured) = {c['run_hours']:.2f} h a run"
        )
    lines.append(
        f"  total {p['total_core_hours']:.1f} core-hours; longest run "
        f"{p['longest_run_hours']:.2f} h"
    )
    for w, hours in p["wall_hours"].items():
        lines.append(f"  {w:>4} workers: {hours:6.2f} h wall")
    return "\n".join(lines)
