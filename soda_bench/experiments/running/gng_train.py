"""Training, inspecting and calibrating GNG feature maps in a maze (files and statistics)."""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ... import __version__
from ...agents.checks import check_bool, check_int, check_layout, check_number, shown
from ...agents.gng import EquilibriumGNG, GNGFile, gng_config, load_gng
from ...agents.interface import scan_to_mm
from ...agents.walk import train_gng
from ...atomic import write_with
from ...envs.challenge import ChallengeSpec, challenge_spec
from ...envs.config import MazeConfig
from ...envs.scan_env import ScanEnv
from ...errors import ConfigError, StoreError

QE_SAMPLES = 2000  # scans at random free poses on which quantisation error is measured
QE_SEED = 12345
# What matplotlib writes, by file suffix: another suffix fails only after the figure is drawn.
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff")
MAX_WORKERS = 4096


def check_output_file(path: Any, *, what: str) -> Path:
    """``path`` as a file that can be written, checked before hours of work go into it: not a
    directory, its folder creatable. Writing it (atomically) may still fail later."""
    if not isinstance(path, (str, Path)) or not str(path).strip():
        raise ConfigError(f"{what}={shown(path)} is not allowed; use a file path")
    path = Path(path)
    if path.is_dir():
        raise StoreError(path, f"is a directory; give a file name for the {what}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise StoreError(path, f"cannot be written ({err.strerror or err})") from None
    if not os.access(path.parent, os.W_OK):
        raise StoreError(path, "cannot be written (its folder is not writable)")
    return path


def _progress_bar(total: int, desc: str, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="step", unit_scale=True, disable=not enabled)


def quantization_sample(layout: str = "tmaze", n: int = QE_SAMPLES) -> np.ndarray:
    """A fixed set of scans (mm) at uniformly random free poses: the yardstick of
    quantisation error, the same for every GNG of a layout."""
    env = ScanEnv(MazeConfig(layout=check_layout(layout)))
    n = check_int("n", n, lo=1, hi=10**6)
    return scan_to_mm(env.random_scans(n, np.random.default_rng(QE_SEED)))


def train_feature_map(
    *,
    config: str = "calibrated",
    seed: int = 0,
    steps: int = 500_000,
    restart_every: int = 0,
    layout: str = "tmaze",
    challenge: ChallengeSpec | str | None = None,
    task: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    progress: bool = True,
    **overrides: Any,
) -> tuple[EquilibriumGNG, dict[str, Any]]:
    """Train one GNG on a seeded random walk (restarted at a uniformly drawn free pose every
    ``restart_every`` steps, if > 0: :func:`~soda_bench.agents.walk.train_gng`); return it and
    its statistics (and save both to ``out`` when given). The walk plays under ``challenge``
    (:mod:`~soda_bench.envs.challenge`), and with the further task settings ``task`` (MazeEnv's
    keywords: ``dynamics="physics"``), as the runs that will use the GNG do. Warns when the
    walk never entered the goal region."""
    # Everything is checked before the walk: a bad layout file or an unwritable --out must not
    # cost a training run. The layout's message names its file and line.
    cfg = gng_config(config, **overrides)
    seed = check_int("seed", seed, lo=0)
    steps = check_int("steps", steps, lo=1)
    restart_every = check_int("restart_every", restart_every, lo=0, what=" (0: one walk)")
    progress = check_bool("progress", progress)
    maze = check_layout(layout)
    layout = str(layout)  # as the file's metadata records it (a Path is not JSON)
    if out is not None:
        out = check_output_file(out, what="GNG file")
    spec = challenge_spec(challenge)
    task = dict(task or {})
    env = ScanEnv(MazeConfig(layout=maze, challenge=spec, **task), track_coverage=True)
    t0 = time.perf_counter()
    with _progress_bar(steps, f"GNG {cfg.name} seed {seed}", progress) as bar:
        gng = train_gng(
            env, cfg, steps=steps, seed=seed, restart_every=restart_every, progress=bar.update
        )
    seconds = time.perf_counter() - t0
    walk = env.coverage()
    stats = {
        "layout": layout,
        **({"challenge": spec.to_dict()} if spec.active else {}),
        **task,
        "config": asdict(cfg),
        "seed": seed,
        "steps": steps,
        **({"restart_every": restart_every} if restart_every else {}),
        "units": gng.n_units,
        "edges": len(gng.edges()),
        "insertions": gng.insertions,
        "deletions": gng.deletions,
        "mean_error": float(gng.E.mean()),
        "quantization": gng.quantization_error(quantization_sample(layout)),
        "walk": walk,
        "train_seconds": seconds,
        "us_per_step": seconds / steps * 1e6,
        "soda_bench": __version__,
    }
    if not walk["entered_goal"]:
        warnings.warn(
            f"GNG seed {seed}: the {steps}-step random walk never entered the goal region "
            f"(it covered {walk['coverage']:.0%} of the free area); features near the goal "
            "may be missing",
            stacklevel=2,
        )
    if out is not None:
        gng.save(out, seed=seed, meta=stats)
    return gng, stats


def describe(f: GNGFile) -> str:
    """A human summary of a loaded GNG file (its training metadata is free-form JSON: a part
    that is missing or malformed is left out, and said so)."""
    g, m = f.gng, f.meta
    lines = [
        f"GNG ({g.config.name}): {g.n_units} units, {len(g.edges())} edges, "
        f"{g.t} inputs, seed {f.seed}",
        f"  growth threshold {g.config.error_threshold:.4g} mm², mean accumulated error "
        f"{g.E.mean():.4g} mm²",
    ]
    try:
        if "quantization" in m:
            q = m["quantization"]
            lines.append(
                f"  quantisation error {float(q['mse_mm2']):.4g} mm² "
                f"({float(q['rms_per_beam_mm']):.0f} mm RMS per beam) on {QE_SAMPLES} scans at "
                "random poses"
            )
        if "walk" in m:
            w = m["walk"]
            lines.append(
                f"  walk: {m.get('steps')} steps covered {float(w['coverage']):.1%} of the free "
                f"area; entered the goal region: {w['entered_goal']}"
            )
        if "train_seconds" in m:
            lines.append(
                f"  trained in {float(m['train_seconds']):.1f} s "
                f"({float(m['us_per_step']):.1f} µs/step)"
            )
    except (KeyError, TypeError, ValueError):
        lines.append("  (the file's training metadata is incomplete)")
    return "\n".join(lines)


def show(path: str | Path, *, plot: str | Path | None = None) -> str:
    """Describe a GNG file and (optionally) draw its prototypes as in the paper's Figure 3.
    The file is checked on load (a damaged one, or one of another sensor, raises
    StoreError); the plot is written atomically."""
    if plot is not None:
        if not isinstance(plot, (str, Path)) or Path(plot).suffix.lower() not in PLOT_SUFFIXES:
            raise ConfigError(
                f"plot={str(plot)!r} is not allowed; use a file ending in one of {PLOT_SUFFIXES}"
            )
        plot = check_output_file(plot, what="plot")
    f = load_gng(path)
    text = describe(f)
    if plot is not None:
        from ..analysis.figures import plot_prototypes

        title = f"{f.gng.n_units} GNG prototypes ({f.gng.config.name})"
        write_with(plot, lambda tmp: plot_prototypes(f.gng.W, tmp, title=title))
        text += f"\n  prototypes drawn in {plot}"
    return text


def _calibration_job(args: tuple[float, int, int, str]) -> dict[str, Any]:
    threshold, seed, steps, layout = args
    _, stats = train_feature_map(
        config="calibrated",
        seed=seed,
        steps=steps,
        layout=layout,
        progress=False,
        error_threshold=threshold,
    )
    return {
        "threshold": threshold,
        "seed": seed,
        "units": stats["units"],
        "mse_mm2": stats["quantization"]["mse_mm2"],
        "coverage": stats["walk"]["coverage"],
        "entered_goal": stats["walk"]["entered_goal"],
        "train_seconds": stats["train_seconds"],
    }


def calibrate(
    thresholds: list[float],
    seeds: list[int],
    *,
    steps: int = 500_000,
    layout: str = "tmaze",
    workers: int = 2,
) -> list[dict[str, Any]]:
    """Unit counts after ``steps`` for each growth threshold and seed (a process pool)."""
    if isinstance(thresholds, (str, bytes)) or not isinstance(thresholds, (list, tuple)):
        raise ConfigError(f"thresholds={shown(thresholds)} is not allowed; use a list of numbers")
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, (list, tuple)):
        raise ConfigError(f"seeds={shown(seeds)} is not allowed; use a list of integers")
    if not thresholds or not seeds:
        raise ConfigError("calibrate needs at least one threshold and one seed")
    for t in thresholds:
        check_number("threshold", t, lo=0.0, allowed="a finite number >= 0 (mm²)")
    for seed in seeds:
        check_int("seed", seed, lo=0)
    steps = check_int("steps", steps, lo=1)
    workers = check_int("workers", workers, lo=1, hi=MAX_WORKERS)
    check_layout(layout)
    jobs = [(float(t), int(s), steps, layout) for t in thresholds for s in seeds]
    with warnings.catch_warnings(), ProcessPoolExecutor(max_workers=workers) as pool:
        warnings.simplefilter("ignore")
        return list(pool.map(_calibration_job, jobs))


def calibration_table(rows: list[dict[str, Any]]) -> str:
    by_t: dict[float, list[dict[str, Any]]] = {}
    for r in rows:
        by_t.setdefault(r["threshold"], []).append(r)
    lines = [f"{'threshold mm²':>14s} {'units per seed':30s} {'mean':>6s} {'QE mm²':>10s}"]
    for t, rs in sorted(by_t.items()):
        units = [r["units"] for r in rs]
        lines.append(
            f"{t:14.4g} {json.dumps(units):30s} {np.mean(units):6.1f} "
            f"{np.mean([r['mse_mm2'] for r in rs]):10.4g}"
        )
    return "\n".join(lines)
