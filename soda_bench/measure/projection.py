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

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..agents.checks import check_int, shown
from ..errors import ConfigError
from ..experiments.design.config import ExperimentConfig
from ..experiments.records.published import is_published
from ..experiments.records.results import open_results
from ..experiments.records.runs import DB_NAME
from ..experiments.records.store import Store

if TYPE_CHECKING:
    from ..agents.soda import Condition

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


# Units of a GNG trained on a 500 000-step T-maze walk (docs/agent.md, seeds 0-2): what a
# projection takes for a GNG configuration the measured store has none of.
TYPICAL_UNITS = {"literal": 190, "calibrated": 48}
# Primitive steps per timing of one GNG size and condition. 60 000 (0.1-0.2 s a timing) read
# A0 x1.05 and A1 x1.20 for literal GNGs on a loaded machine, where runs of the real ones
# cost x2.1 and x1.7 (2 M steps, docs/paper.md): a run's first steps fill the pose cache, and
# short timings are noise. 400 000 read x1.8-2.0 and x1.4-1.6 on the same machine.
_TIMED_STEPS = 400_000


def _gng_units(store: Store) -> list[int]:
    import json

    known = json.loads(store.artifact("gngs.json") or "{}")
    return [int(g["units"]) for g in known.values() if "units" in g]


def _gng_scaling(
    store: Store, measured: ExperimentConfig, target: ExperimentConfig, *, calibrate: bool
) -> dict[str, Any]:
    """How a step's cost changes from the measured GNGs to the target's: ``factors`` per SODA
    condition (empty where the GNGs are alike). A step's cost grows with the GNG's units
    (the winner search, the activations), so both sizes are timed here on the same learner:
    the measured GNG, and one of the target's size made from it (its units resampled, with
    noise, since only the size matters to the cost)."""
    units = _gng_units(store)
    out: dict[str, Any] = {
        "measured": measured.gng_config,
        "target": target.gng_config,
        "measured_units": float(np.mean(units)) if units else float("nan"),
        "factors": {},
    }
    same = (measured.gng_config, measured.gng_steps) == (target.gng_config, target.gng_steps)
    soda = [c for c in target.conditions if c in ("A0", "A1")]
    if same or not soda or not units:
        return out
    if not calibrate:
        raise ConfigError(
            f"the measured runs used {measured.gng_config} GNGs and the target uses "
            f"{target.gng_config} ones, whose steps cost differently; project from runs with "
            "the target's GNGs"
        )
    out["target_units"] = float(TYPICAL_UNITS[target.gng_config])
    out["target_units_from"] = "typical of a 500 000-step walk, docs/agent.md"
    from ..experiments.analysis.report import _gng_prototypes

    seeds = sorted(int(r["gng_seed"]) for r in store.runs())
    W = _gng_prototypes(store, seeds[0])
    rng = np.random.default_rng(0)
    n = round(out["target_units"])
    Wt = W[rng.integers(0, len(W), n)] + rng.normal(0.0, 50.0, (n, W.shape[1]))
    Wt = np.clip(Wt, 0.0, None)
    for name in soda:
        condition = cast("Condition", name)  # a SODA agent of the store: one of LEARNERS
        out["factors"][condition] = _seconds_per_step(Wt, condition) / _seconds_per_step(
            W, condition
        )
    return out


def _seconds_per_step(prototypes: np.ndarray, condition: Condition) -> float:
    """A fresh SODA learner's seconds per primitive step on a GNG of these prototypes (the
    best of three timings, after a warm-up)."""
    from ..agents.features import FeatureMap
    from .bench import _agent_runner

    run = _agent_runner(FeatureMap(prototypes), condition, _TIMED_STEPS, 0, compiled=True)
    run()  # compiled and warm
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        steps = run()
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def project(
    results: str | Path,
    target: ExperimentConfig,
    workers: tuple[int, ...] = (2, 16, 64, 240),
    *,
    calibrate: bool = True,
) -> dict[str, Any]:
    """Projected wall time of ``target`` on each worker count in ``workers``. Where the
    target's GNGs are of another size than the measured ones (another ``gng_config``), SODA's
    µs per step are scaled by the cost ratio of the two sizes, measured here
    (:func:`_gng_scaling`; ``calibrate=False`` refuses to project across GNG sizes instead)."""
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
    store, measured = open_results(path)
    with store:
        gng = _gng_scaling(store, measured, target, calibrate=calibrate)
        for condition in target.conditions:
            profile, tail, us = _episode_lengths(store, condition)
            us *= gng["factors"].get(condition, 1.0)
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
        "gng": gng,
        "total_core_hours": total / 3600,
        "longest_run_hours": longest / 3600,
        "wall_hours": {w: max(total / w, longest) / 3600 for w in workers},
    }


def format_projection(p: dict[str, Any]) -> str:
    lines = [f"projection of preset {p['target']!r} from {p['results']}"]
    g = p["gng"]
    if g["factors"]:
        lines.append(
            f"  GNGs: measured on {g['measured']} ({g['measured_units']:.0f} units), target "
            f"{g['target']} ({g['target_units']:.0f} units, {g['target_units_from']}); SODA's µs "
            "per step scaled by the cost ratio of the two sizes, timed here: "
            + ", ".join(f"{c} ×{f:.2f}" for c, f in g["factors"].items())
        )
    for c in p["conditions"]:
        how = "scaled" if c["condition"] in g["factors"] else "measured"
        lines.append(
            f"  {c['condition']}: {c['runs']} runs x {c['steps_per_run']:.3g} primitive steps "
            f"at {c['us_per_step']:.2f} µs ({how}) = {c['run_hours']:.2f} h a run"
        )
    lines.append(
        f"  total {p['total_core_hours']:.1f} core-hours; longest run "
        f"{p['longest_run_hours']:.2f} h"
    )
    for w, hours in p["wall_hours"].items():
        lines.append(f"  {w:>4} workers: {hours:6.2f} h wall")
    return "\n".join(lines)
