"""The experiment pipeline: GNGs (cached), the runs of a config on a backend, the store,
resume. What one run does is in :mod:`.runs`."""

from __future__ import annotations

import hashlib
import json
import os
import time
import warnings
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ..agents.gng import gng_config, load_gng
from ..envs.layouts import load_layout
from .config import ExperimentConfig, config_from_json
from .runs import DB_NAME, RunSpec
from .store import LEARNED_EPISODE, RESULTS_VERSION, Store


def default_cache_dir() -> Path:
    return Path(os.environ.get("SODA_BENCH_CACHE", Path.home() / ".cache" / "soda_bench"))


# ---------------------------------------------------------------------- GNG cache
def gng_cache_key(cfg: ExperimentConfig, gng_seed: int) -> str:
    data = {
        "layout": load_layout(cfg.layout).to_text(),
        "gng": asdict(gng_config(cfg.gng_config)),
        "steps": cfg.gng_steps,
        "seed": gng_seed,
        # A new results version may train other networks from the same walk: retrain.
        "results_version": RESULTS_VERSION,
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def gng_path(cfg: ExperimentConfig, gng_seed: int, cache_dir: Path) -> Path:
    return cache_dir / "gng" / f"{cfg.gng_config}-s{gng_seed}-{gng_cache_key(cfg, gng_seed)}.npz"


def _train_gng_job(args: tuple[str, int, str]) -> str:
    from .gng_train import train_feature_map

    cfg_json, seed, out = args
    cfg = config_from_json(cfg_json)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the walk statistics record it; the report says it
        train_feature_map(
            config=cfg.gng_config,
            seed=seed,
            steps=cfg.gng_steps,
            layout=cfg.layout,
            out=out,
            progress=False,
        )
    return out


# ---------------------------------------------------------------------- the pipeline
def plan(cfg: ExperimentConfig, out: Path, cache_dir: Path) -> list[RunSpec]:
    db = str(out / DB_NAME)
    cfg_json = cfg.to_json()
    specs = []
    for condition in cfg.conditions:
        for g in cfg.gng_seeds():
            for r in range(cfg.runs_per_gng):
                specs.append(
                    RunSpec(
                        run_id=f"{condition}-g{g}-r{r}",
                        condition=condition,
                        gng_seed=g,
                        run_index=r,
                        run_seed=cfg.run_seed(g, r),
                        gng_path=str(gng_path(cfg, g, cache_dir)),
                        db_path=db,
                        config_json=cfg_json,
                    )
                )
    return specs


def open_store(cfg: ExperimentConfig, out: Path) -> Store:
    """The store of ``out``, created for ``cfg`` or checked to belong to it."""
    store = Store(out / DB_NAME)
    known = store.meta("config_hash")
    version = store.meta("results_version")
    if known is None:
        with store.transaction() as c:  # all or none: a kill between them must not matter
            c.execute(
                "INSERT INTO meta (key, value) VALUES (?, ?)", ("config_hash", cfg.config_hash())
            )
            c.execute("INSERT INTO meta (key, value) VALUES (?, ?)", ("config", cfg.to_json()))
            c.execute(
                "INSERT INTO meta (key, value) VALUES (?, ?)",
                ("results_version", str(RESULTS_VERSION)),
            )
    elif version != str(RESULTS_VERSION):
        store.close()
        raise ValueError(
            f"{out} holds results of soda_bench results version {version or 1}; this soda_bench "
            f"makes version {RESULTS_VERSION}, whose runs would not continue them (see "
            "CHANGELOG.md); give another --out, or rerun into an empty one"
        )
    elif known != cfg.config_hash():
        store.close()
        raise ValueError(
            f"{out} holds results of another experiment config (hash {known}, this one "
            f"{cfg.config_hash()}); give another --out, or the same config to resume"
        )
    return store


def reproduce(
    cfg: ExperimentConfig,
    out: str | Path,
    *,
    cache_dir: str | Path | None = None,
    progress: bool = True,
    outputs: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """Run the whole experiment into ``out`` (resuming whatever is there), then write the
    figures, the report and the video."""
    from .backends import get_backend
    from .sb3 import is_sb3

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    t0 = time.perf_counter()
    specs = plan(cfg, out, cache)
    with open_store(cfg, out) as store:
        store.ensure_runs(
            {
                "run_id": s.run_id,
                "condition": s.condition,
                "gng_seed": s.gng_seed,
                "run_index": s.run_index,
                "run_seed": s.run_seed,
                "episodes_target": 0 if is_sb3(s.condition) else cfg.episodes,
                "config": s.config_json,
                "config_hash": cfg.config_hash(),
            }
            for s in specs
        )
        backend = get_backend(cfg.backend, workers=cfg.workers)
        missing = sorted(
            {
                s.gng_path
                for s in specs
                if not Path(s.gng_path).is_file()
                and store.artifact(f"gng-{s.gng_seed}.npz") is None
            }
        )
        if missing:
            seeds = {s.gng_path: s.gng_seed for s in specs}
            jobs = [(cfg.to_json(), seeds[p], p) for p in missing]
            print(f"[reproduce] training {len(jobs)} GNG(s) into {cache / 'gng'}", flush=True)
            backend.map(_train_gng_job, jobs)
        _record_gngs(store, specs)
        # Longest runs first, so that no core idles at the end while one long run finishes:
        # an SB3 step costs ~10x a SODA step, and A0 runs use their whole episode budget.
        pending = sorted(
            (s for s in specs if not store.run_finished(s.run_id)),
            key=lambda s: 0 if is_sb3(s.condition) else (1 if s.condition == "A0" else 2),
        )
        left = {r: t - d for r, d, t, _ in store.progress() if t > 0}
        soda_left = sum(left.get(s.run_id, 0) for s in pending)
        print(
            f"[reproduce] {cfg.name}: {len(specs)} runs, {len(pending)} to do "
            f"(at most {soda_left} SODA episodes; SB3 runs: "
            f"{sum(1 for s in pending if s.run_id not in left)}) on {backend.describe()}",
            flush=True,
        )
        if pending:
            store.delete_artifact(LEARNED_EPISODE)  # it follows the final Q-tables
            backend.run_agents(pending, store=store, progress=progress)
        store.set_meta("last_reproduce_seconds", f"{time.perf_counter() - t0:.1f}")
        if command:
            store.set_meta("command", command)
    result: dict[str, Any] = {"out": str(out), "runs": len(specs)}
    if outputs:
        from .report import write_outputs

        result.update(write_outputs(out, video_frames=cfg.video_frames, command=command))
    return result


def _record_gngs(store: Store, specs: list[RunSpec]) -> None:
    """Copy each GNG (file and statistics) into the store once. Workers, figures and reports
    read the GNG from the store, so a rebuilt cache can never swap a run's features."""
    seen: dict[int, dict[str, Any]] = {}
    known = store.artifact("gngs.json")
    if known is not None:
        seen = {int(k): v for k, v in json.loads(known).items()}
    for s in specs:
        name = f"gng-{s.gng_seed}.npz"
        if store.artifact(name) is not None:
            continue
        f = load_gng(s.gng_path)
        seen[s.gng_seed] = {"path": s.gng_path, **f.meta}
        store.put_artifact(name, Path(s.gng_path).read_bytes())
    store.put_artifact("gngs.json", json.dumps(seen, sort_keys=True))
