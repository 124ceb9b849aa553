"""The experiment pipeline: GNGs (cached), the runs of a config on a backend, the store,
resume. What one run does is in :mod:`.runs`; how batches reach workers and come back, in
:mod:`.driver`."""

from __future__ import annotations

import hashlib
import json
import os
import time
import warnings
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ... import atomic
from ...agents.gng import gng_config, load_gng
from ...envs.loading import load_layout
from ...errors import StoreError
from ..design.config import ExperimentConfig, config_differences, config_from_json
from ..lineup.registry import names_only
from ..records.published import refuse_published_output
from ..records.runs import DB_NAME, plan
from ..records.store import (
    RESULTS_VERSION,
    DirectoryLock,
    Store,
    check_writable_dir,
    learned_episode_artifact,
)
from .driver import run_batches, run_jobs


def default_cache_dir() -> Path:
    return Path(os.environ.get("SODA_BENCH_CACHE", Path.home() / ".cache" / "soda_bench"))


# ---------------------------------------------------------------------- GNG cache
def gng_cache_key(cfg: ExperimentConfig, gng_seed: int) -> str:
    data = {
        "layout": load_layout(cfg.layout).to_text(),
        "gng": asdict(gng_config(cfg.gng_config)),
        "steps": cfg.gng_steps,
        **({"restart_every": cfg.gng_restart_every} if cfg.gng_restart_every else {}),
        # A walk under a challenge reads other scans: another network.
        **({"challenge": cfg.challenge.to_dict()} if cfg.challenge.active else {}),
        # A walk under physics moves otherwise: another network.
        **cfg.physics_settings(),
        "seed": gng_seed,
        # A new results version may train other networks from the same walk: retrain.
        "results_version": RESULTS_VERSION,
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def gng_path(cfg: ExperimentConfig, gng_seed: int, cache_dir: Path) -> Path:
    return cache_dir / "gng" / f"{cfg.gng_config}-s{gng_seed}-{gng_cache_key(cfg, gng_seed)}.npz"


def write_gng(cfg: ExperimentConfig, gng_seed: int, out: Path) -> None:
    """Train GNG ``gng_seed`` of ``cfg`` (its layout, network, walk, challenge and dynamics)
    into file ``out``: what every run of ``cfg`` on that GNG is given."""
    from .gng_train import train_feature_map

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the walk statistics record it; the report says it
        train_feature_map(
            config=cfg.gng_config,
            seed=gng_seed,
            steps=cfg.gng_steps,
            restart_every=cfg.gng_restart_every,
            layout=cfg.layout,
            challenge=cfg.challenge,
            task=cfg.physics_settings(),
            out=out,
            progress=False,
        )


def cached_gng(cfg: ExperimentConfig, gng_seed: int, cache_dir: Path) -> Path:
    """The cached file of GNG ``gng_seed`` of ``cfg``, trained into the cache first if it is
    not there (for a caller outside the pipeline: ``soda-bench tune``)."""
    path = gng_path(cfg, gng_seed, cache_dir)
    if not path.is_file():
        check_writable_dir(cache_dir, what="GNG cache directory")
        check_writable_dir(cache_dir / "gng", what="GNG cache directory")
        with atomic.atomic_path(path) as tmp:
            write_gng(cfg, gng_seed, tmp)
    return path


def _train_gng_job(args: tuple[str, int], report: object = None) -> bytes:
    """Train one GNG in a worker; its file's bytes come back to the driver, which caches and
    stores them (no worker needs the driver's cache directory)."""
    import tempfile

    cfg_json, seed = args
    with tempfile.TemporaryDirectory(prefix="soda-bench-gng-") as tmp:
        out = Path(tmp) / "gng.npz"
        write_gng(config_from_json(cfg_json), seed, out)
        return out.read_bytes()


# ---------------------------------------------------------------------- the pipeline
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
        raise StoreError(
            out,
            f"holds results of soda_bench results version {version or 1}; this soda_bench "
            f"makes version {RESULTS_VERSION}, whose runs would not continue them (see "
            "CHANGELOG.md); give another --out, or rerun into an empty one",
        )
    elif known != cfg.config_hash():
        differ = _stored_differences(store, cfg)
        store.close()
        raise StoreError(
            out,
            f"holds results of another experiment config (hash {known}, this one "
            f"{cfg.config_hash()}{differ}); give another --out, or the same config to resume",
        )
    return store


def _stored_differences(store: Store, cfg: ExperimentConfig) -> str:
    """``": FIELD: STORED vs GIVEN; ..."`` for a store's config, or "" where it cannot be
    read (the hashes alone then say that the configs differ)."""
    try:
        with names_only():
            stored = config_from_json(store.meta("config") or "")
        differ = config_differences(stored, cfg)
    except Exception:  # a damaged or older config: the hash mismatch is the message
        return ""
    return f": stored vs given, {'; '.join(differ)}" if differ else ""


def reproduce(
    cfg: ExperimentConfig,
    out: str | Path,
    *,
    cache_dir: str | Path | None = None,
    progress: bool = True,
    outputs: bool = True,
    command: str | None = None,
    source: str | Path | None = None,
) -> dict[str, Any]:
    """Run the whole experiment into ``out`` (resuming whatever is there), then write the
    figures, the report and the video. ``source``, a published directory
    (:mod:`.published`), gives the runs it holds: they are copied into the store, checked to
    be of this experiment, and only the runs missing from both are played.

    Raises :class:`~soda_bench.errors.Interrupted` on Ctrl-C and
    :class:`~soda_bench.errors.RunFailed` when a run fails; either way what was committed is
    kept and the same call resumes. A second process on the same ``out`` is refused at once.
    """
    from ..lineup.registry import resolve
    from .backends import get_backend

    def one_batch(condition: str) -> bool:
        return resolve(condition).one_batch

    if any(resolve(c).kind == "sb3" for c in cfg.conditions):
        from ..lineup.sb3 import preflight

        preflight(cfg)  # a setting SB3 refuses fails here, not in a worker after GNG training
    if source is not None:  # before anything is written: a refused source leaves no store
        from ..records.published import check_compatible, read_manifest

        check_compatible(read_manifest(source), cfg, what="this experiment")
    refuse_published_output(out, what="--out")  # published data is export's to write
    # Connected before the results directory exists: a cluster that refuses this driver (no
    # token, no cluster, a bad address) leaves nothing behind.
    backend = get_backend(cfg.backend, workers=cfg.workers)
    try:
        out = check_writable_dir(out, what="results directory (--out)")
        cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        t0 = time.perf_counter()
        specs = plan(cfg)
        with DirectoryLock(out), open_store(cfg, out) as store:
            store.ensure_runs(
                {
                    "run_id": s.run_id,
                    "condition": s.condition,
                    "gng_seed": s.gng_seed,
                    "run_index": s.run_index,
                    "run_seed": s.run_seed,
                    "episodes_target": 0 if one_batch(s.condition) else cfg.episodes,
                    "config": s.config_json,
                    "config_hash": cfg.config_hash(),
                }
                for s in specs
            )
            if command:  # now, not only at the end: an export while it runs records it
                store.set_meta("command", command)
            if source is not None:
                from ..records.published import import_runs

                imported = import_runs(source, store, cfg)
                print(f"[reproduce] {len(imported)} finished run(s) from {source}", flush=True)
            seeds = sorted({s.gng_seed for s in specs})
            missing = [g for g in seeds if store.artifact(f"gng-{g}.npz") is None]
            to_train = [g for g in missing if not gng_path(cfg, g, cache).is_file()]
            if to_train:  # before any run starts: a cache that cannot be written fails now
                check_writable_dir(cache, what="GNG cache directory (--cache)")
                check_writable_dir(cache / "gng", what="GNG cache directory (--cache)")
            # Longest runs first, so that no core idles at the end while one long run finishes:
            # an SB3 (or plugin) step costs ~10x a SODA step, and A0 runs use their whole episode
            # budget.
            pending = sorted(
                (s for s in specs if not store.run_finished(s.run_id)),
                key=lambda s: 0 if one_batch(s.condition) else (1 if s.condition == "A0" else 2),
            )
            if to_train or pending:  # forked now, before any thread of the progress bar
                backend.start(max(len(to_train), len(pending)))
            try:
                if to_train:
                    print(
                        f"[reproduce] training {len(to_train)} GNG(s) into {cache / 'gng'}",
                        flush=True,
                    )
                    networks = run_jobs(
                        backend,
                        _train_gng_job,
                        [(cfg.to_json(), g) for g in to_train],
                        describe=lambda job: f"GNG training (seed {job[1]})",
                        logs=out / "logs",
                    )
                    for g, blob in zip(to_train, networks, strict=True):
                        atomic.write_bytes(gng_path(cfg, g, cache), blob)
                _record_gngs(store, cfg, missing, cache)
                left = {r: t - d for r, d, t, _ in store.progress() if t > 0}
                soda_left = sum(left.get(s.run_id, 0) for s in pending)
                print(
                    f"[reproduce] {cfg.name}: {len(specs)} runs, {len(pending)} to do "
                    f"(at most {soda_left} SODA episodes; runs of other agents: "
                    f"{sum(1 for s in pending if s.run_id not in left)}) on {backend.describe()}",
                    flush=True,
                )
                cost: dict[str, float] = {}
                if pending:
                    for condition in cfg.conditions:  # they follow the final Q-tables
                        store.delete_artifact(learned_episode_artifact(condition))
                    cost = run_batches(
                        pending, store=store, backend=backend, progress=progress, logs=out / "logs"
                    )
                    if cost["batches"]:
                        ms = 1e3 * cost["commit_seconds"] / cost["batches"]
                        store.set_meta("driver_ms_per_batch", f"{ms:.3f}")
            finally:
                backend.shutdown()
            store.set_meta("last_reproduce_seconds", f"{time.perf_counter() - t0:.1f}")
            if command:
                store.set_meta("command", command)
            result: dict[str, Any] = {"out": str(out), "runs": len(specs), "driver": cost}
            if outputs:  # under the lock: a second process must not rewrite them meanwhile
                from ..analysis.report import write_outputs

                result.update(write_outputs(out, video_frames=cfg.video_frames, command=command))
    finally:
        backend.shutdown()
    return result


def _record_gngs(store: Store, cfg: ExperimentConfig, seeds: list[int], cache: Path) -> None:
    """Copy each GNG (file and statistics) into the store once. Workers, figures and reports
    read the GNG from the store, so a rebuilt cache can never swap a run's features."""
    seen: dict[int, dict[str, Any]] = {}
    known = store.artifact("gngs.json")
    if known is not None:
        seen = {int(k): v for k, v in json.loads(known).items()}
    for g in seeds:
        path = gng_path(cfg, g, cache)
        f = load_gng(path)
        seen[g] = {"path": str(path), **f.meta}
        store.put_artifact(f"gng-{g}.npz", path.read_bytes())
    store.put_artifact("gngs.json", json.dumps(seen, sort_keys=True))
