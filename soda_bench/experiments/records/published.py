"""Published results: an experiment's finished runs as plain files that live in a repository.

A results store (:mod:`.store`) is an output: it lives and dies with the machine that ran it.
A published directory (``published/NAME/`` at the repository's top) is data: written by
``soda-bench export``, committed, read by ``report``, ``plot``, ``compare``, ``project`` and
``check`` as they read a store, and continued on another machine by ``reproduce --from``.
It holds

* ``manifest.json``: the experiment config, its hash and each agent's run key, the results
  version, the column names, every run with its file's SHA-256, and one record per export
  (date, machine, package versions, the command that made the runs, wall times);
* ``runs/RUN.csv.gz``: one file per finished run, its episode rows (:data:`COLUMN_DOCS`);
  written once, never changed, so a growing experiment adds files and rewrites none;
* ``checkpoints/RUN.npz``: a SODA run's final checkpoint (its Q table and RNG state), from
  which ``report`` replays a learned episode (figures 6-7, the video);
* ``gngs/gng-SEED.npz``: the GNG prototypes (``prototypes``, units x 180 beams in mm);
* ``README.md``: what is there and how to read it, generated.

CSV (gzip), not Parquet: any tool reads it (``pandas.read_csv``, R, ``zcat``) with no
dependency beyond a gzip reader, and the rows are small integers and short floats that gzip
packs to a few bytes an episode. Every read checks each listed file against its SHA-256, so a
damaged, edited or foreign file is refused in one line that names it. The manifest is written
last, atomically, so an interrupted export leaves at most finished run files that the manifest
does not list yet; the next export writes them again and lists them.
"""

from __future__ import annotations

import csv
import gzip
import hashlib
import io
import json
import os
import platform
import re
import time
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from ... import __version__, atomic
from ...agents.soda import checkpoint_key
from ...errors import ConfigError, StoreError
from ..design.config import (
    AGENT_SECTIONS,
    DESIGN_SIZE_FIELDS,
    ExperimentConfig,
    config_from_json,
    field_differences,
    physics_words,
)
from ..lineup.registry import names_only
from ..lineup.zoo import SB3_AGENTS
from .runs import DB_NAME, gng_prototypes, same_network, unpack_checkpoint
from .safe_files import check_relative, gunzip_bounded, read_inside
from .store import EPISODE_COLUMNS, RESULTS_VERSION, DirectoryLock, Store, check_writable_dir

MANIFEST = "manifest.json"
FORMAT = "soda_bench published results"
FORMAT_VERSION = 1

COLUMN_DOCS = {
    "run_id": "the run: AGENT-gGNG-rRUN (also the file's name)",
    "condition": "the agent (A0, A1: SODA; ppo, dqn, ...: stable-baselines3; or a plugin)",
    "gng_seed": "the GNG the run used (its seed group, for agents that use none)",
    "run_seed": "the run's seed, 1000 * gng_seed + run index",
    "episode": "0, 1, 2, ... in the order played",
    "return": "the episode's undiscounted return (-1 a step, -5 a step that collides instead, "
    "0 the step that reaches the goal)",
    "steps": "primitive steps (0.1 s moves) in the episode",
    "decisions": "decisions the agent made (options chosen; = steps for primitive actions)",
    "collisions": "primitive steps that hit a wall",
    "success": "1 if the robot reached the goal region, else 0",
    "truncated": "1 if the episode was cut at the step limit (max_episode_steps)",
    "wall_time": "seconds of agent time the episode took, learning included (to 1 µs)",
}
assert tuple(COLUMN_DOCS) == EPISODE_COLUMNS

_INTEGER_COLUMNS = ("gng_seed", "run_seed", "episode", "steps", "decisions", "collisions")

# Bounds on what a published directory's files may take (safe_files: every read is bounded).
# The largest manifest published here is 0.2 MB (the paper design's 240 runs), the largest
# checkpoint 1.2 MB (an A2 run's remembered climbs), a GNG 0.3 MB.
MANIFEST_MAX_BYTES = 64 * 2**20
CHECKPOINT_MAX_BYTES = 2**30  # an SB3 run's model with its replay buffer may be large
GNG_MAX_BYTES = 64 * 2**20


def _run_file_limit(run_id: str, episodes: int) -> int:
    """The most bytes a run file of ``episodes`` rows can inflate to: a header, and per row
    its run id and agent (each at most the run id's length) and ten numbers (at most 20
    characters each, as written)."""
    return 1024 + (episodes + 1) * (2 * len(run_id.encode()) + 256)


def is_published(path: str | Path) -> bool:
    """Whether ``path`` is a published directory (it has a manifest)."""
    return (Path(path) / MANIFEST).is_file()


def published_name(path: str | Path) -> str:
    """A published directory's name: its path below the nearest folder called ``published``
    (``published/ladder13/L1-...`` is ``ladder13/L1-...``: a ladder's mazes, one directory
    each), else its own name."""
    path = Path(path).resolve()
    for parent in path.parents:
        if parent.name == "published":
            return path.relative_to(parent).as_posix()
    return path.name


def published_root(path: str | Path) -> Path | None:
    """The published directory that ``path`` is or lies inside, or None."""
    here = Path(path).resolve()
    return next((p for p in (here, *here.parents) if is_published(p)), None)


def reader_output(results: str | Path, out: str | Path | None) -> Path:
    """Where a reader of ``results`` (report, plot, compare, paper) writes: ``out``, or else
    ``results`` itself where it is a results store. A published directory holds data only and
    only ``export`` writes it, so a reader of one writes to ``reports/NAME`` by default, and an
    ``out`` inside one is refused."""
    if out is None:
        if published_root(results) is None:
            return Path(results)
        out = Path("reports") / published_name(results)
    refuse_published_output(out, what="--out")
    return Path(out)


def refuse_published_output(out: str | Path, *, what: str) -> None:
    """A ConfigError where ``out`` is, or lies inside, a published directory."""
    root = published_root(out)
    if root is not None:
        raise ConfigError(
            f"{what} {out} is inside the published directory {root}, which only `soda-bench "
            f"export` writes; give another {what} (e.g. reports/{published_name(root)})"
        )


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _iso(epoch: float | None) -> str | None:
    if epoch is None:
        return None
    return datetime.fromtimestamp(epoch, tz=timezone.utc).isoformat(timespec="seconds")


def _epoch(iso: str | None) -> float | None:
    return None if iso is None else datetime.fromisoformat(iso).timestamp()


def file_stem(run_id: str) -> str:
    """A run's file name (without suffix): the run id where it is a safe file name (SODA and
    the shipped baselines: ``A1-g0-r3``), else its safe characters and a hash of the id (an
    agent given by import path, ``pkg.mod:Agent-g0-r0``), so that two ids never share one."""
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", run_id)
    if safe == run_id and not run_id.startswith("."):
        return run_id
    return f"{safe.lstrip('.')[:80]}-{_sha256(run_id.encode())[:8]}"


# ---------------------------------------------------------------------- the manifest
@dataclass
class Manifest:
    """A published directory's manifest, read and checked (:func:`read_manifest`)."""

    path: Path  # the directory
    data: dict[str, Any]
    config: ExperimentConfig

    @property
    def runs(self) -> dict[str, dict[str, Any]]:
        return self.data["runs"]

    @property
    def results_version(self) -> int:
        return int(self.data["results_version"])


def _manifest_error(path: Path, problem: str) -> StoreError:
    return StoreError(path / MANIFEST, problem)


_RUN_FIELDS = {
    "condition": str,
    "gng_seed": int,
    "run_index": int,
    "run_seed": int,
    "episodes": int,
    "file": str,
    "sha256": str,
}


def read_manifest(path: str | Path) -> Manifest:
    """The manifest of the published directory ``path``, or a StoreError naming the file and
    what is wrong with it (missing, not a regular file, too large, not JSON, not a soda_bench
    manifest, a newer format, a field of the wrong type: each named)."""
    path = Path(path)
    mf = path / MANIFEST
    if not os.path.lexists(mf):
        raise StoreError(
            path,
            "is not a published results directory (no manifest.json); "
            "`soda-bench export --results DIR --to PATH` makes one",
        )
    blob = read_inside(path, MANIFEST, what="the manifest", limit=MANIFEST_MAX_BYTES)
    try:
        data = json.loads(blob.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        why = f"{type(err).__name__}: {err}".splitlines()[0][:120]
        raise _manifest_error(
            path, f"is damaged or not a published-results manifest ({why})"
        ) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise _manifest_error(
            path, f"is not a soda_bench published-results manifest (format {FORMAT!r})"
        )
    if data.get("format_version") != FORMAT_VERSION:
        raise _manifest_error(
            path,
            f"has format version {data.get('format_version')!r}; this soda_bench reads version "
            f"{FORMAT_VERSION} (a newer soda_bench may read it)",
        )
    for key, typ in (
        ("config", dict),
        ("config_hash", str),
        ("results_version", int),
        ("run_keys", dict),
        ("columns", list),
        ("gngs", dict),
        ("runs", dict),
        ("exports", list),
    ):
        if not _is(data.get(key), typ):
            raise _manifest_error(
                path, f"is damaged: its {key!r} is missing or not a {typ.__name__}"
            )
    if tuple(data["columns"]) != EPISODE_COLUMNS:
        raise _manifest_error(
            path, f"lists columns {data['columns']}; this soda_bench reads {list(EPISODE_COLUMNS)}"
        )
    _check_gng_entries(path, data["gngs"])
    for run_id, r in data["runs"].items():
        _check_run_entry(path, run_id, r, data["run_keys"])
    for k, e in enumerate(data["exports"]):
        if not isinstance(e, dict) or not all(
            v is None or _is(v, str) for k2, v in e.items() if k2 in ("command", "date")
        ):
            raise _manifest_error(path, f"is damaged: export {k} is not a record of an export")
    with names_only():  # reading needs no plugin installed
        cfg = config_from_json(json.dumps(data["config"]), source=mf)
    return Manifest(path, data, cfg)


def _is(value: Any, typ: type) -> bool:
    """isinstance, with a bool never taken for an int (JSON's true is no episode count)."""
    return isinstance(value, typ) and not (typ is int and isinstance(value, bool))


def _check_gng_entries(path: Path, gngs: dict[str, Any]) -> None:
    for seed, g in gngs.items():
        if not (seed.isascii() and seed.lstrip("-").isdigit()):
            raise _manifest_error(path, f"is damaged: GNG entry {seed!r} is not a GNG seed")
        bad = (
            [k for k in ("file", "sha256") if not _is(g.get(k), str)]
            if isinstance(g, dict)
            else ["the whole entry"]
        )
        if bad:
            raise _manifest_error(
                path, f"is damaged: GNG seed {seed} has no valid {', '.join(bad)}"
            )
        check_relative(path, g["file"], f"GNG seed {seed}")


def _check_run_entry(path: Path, run_id: str, r: Any, run_keys: dict[str, Any]) -> None:
    """One run's manifest entry: every field of its type, counts not negative, times that
    parse, paths inside the directory; one line naming the run and the field otherwise."""
    bad = (
        [k for k, t in _RUN_FIELDS.items() if not _is(r.get(k), t)]
        if isinstance(r, dict)
        else ["the whole entry"]
    )
    if bad:
        raise _manifest_error(path, f"is damaged: run {run_id!r} has no valid {', '.join(bad)}")

    def damaged(problem: str) -> StoreError:
        return _manifest_error(path, f"is damaged: run {run_id!r}: its {problem}")

    if r["condition"] not in run_keys:
        raise _manifest_error(path, f"is damaged: run {run_id!r}'s agent has no run key")
    for k in ("episodes", "run_index", "steps_spent", "primitive_steps", "successes", "export"):
        if k in r and r[k] is not None and (not _is(r[k], int) or r[k] < 0):
            raise damaged(f"{k} is {r[k]!r}, not a whole number >= 0")
    if "agent_seconds" in r and r["agent_seconds"] is not None:
        v = r["agent_seconds"]
        if not (_is(v, float) or _is(v, int)) or not v >= 0:
            raise damaged(f"agent_seconds is {v!r}, not a number >= 0")
    for k in ("started", "finished"):
        v = r.get(k)
        if v is not None:
            try:
                if not isinstance(v, str):
                    raise TypeError
                datetime.fromisoformat(v)
            except (TypeError, ValueError):
                raise damaged(f"{k} is {v!r}, not a date and time (ISO 8601)") from None
    for k in ("outcome", "code"):
        if r.get(k) is not None and not _is(r[k], str):
            raise damaged(f"{k} is {r[k]!r}, not text")
    check_relative(path, r["file"], f"run {run_id}")
    if r.get("checkpoint") is not None:
        check_relative(path, r["checkpoint"], f"run {run_id}'s checkpoint")
        if not _is(r.get("checkpoint_sha256"), str):
            raise damaged("checkpoint has no valid checkpoint_sha256")


# ---------------------------------------------------------------------- checks
def _shared(cfg: ExperimentConfig) -> dict[str, Any]:
    """The fields every agent's runs of an experiment share: :meth:`hashed_fields` without the
    agents, their hyperparameters and the design's size."""
    data = cfg.hashed_fields()
    for k in ("conditions", "hyperparams", "baselines", *AGENT_SECTIONS, *DESIGN_SIZE_FIELDS):
        data.pop(k, None)
    return data


def check_compatible(published: Manifest, cfg: ExperimentConfig, *, what: str) -> None:
    """Refuse ``cfg`` (``what``: where it comes from) unless its runs may join the published
    ones: the same results version, the same shared fields, and for every agent both have the
    same run key. The message names the fields that differ."""
    if published.results_version != RESULTS_VERSION:
        raise StoreError(
            published.path,
            f"holds results of soda_bench results version {published.results_version}; this "
            f"soda_bench makes version {RESULTS_VERSION}, whose runs would not join them "
            "(see CHANGELOG.md): publish them under another name",
        )
    stale = stale_run_keys(published)
    if stale:
        raise StoreError(
            published.path,
            f"records run keys of an older rule for {', '.join(stale)} (the same runs; the "
            "key now leaves out settings those agents do not read): `soda-bench export "
            f"--refresh {published.path}` rewrites them, then commit the manifest",
        )
    pc = published.config
    layouts = (pc.layout, cfg.layout)
    differ = field_differences(_shared(pc), _shared(cfg), layouts=layouts)
    if not differ:
        for agent in cfg.conditions:
            if agent in published.data["run_keys"] and published.data["run_keys"][agent] != (
                cfg.run_key(agent)
            ):
                differ = field_differences(
                    pc.run_fields(agent), cfg.run_fields(agent), layouts=layouts
                )
                differ = [f"{agent}: {d}" for d in differ] or [f"{agent}: its run key"]
                break
    release = ""
    if pc.baselines_release != cfg.baselines_release:
        release = (
            f" (the published runs are of the baselines' release {pc.baselines_release}, "
            f"{what}'s of release {cfg.baselines_release}: --set "
            f"baselines_release={pc.baselines_release} runs the published settings)"
        )
        if not differ:
            # The directory goes on at the newer release: its agents must read the same
            # entries there.
            merged = _merged(pc, cfg)
            run_keys = published.data["run_keys"]
            moved = [a for a, key in run_keys.items() if merged.run_key(a) != key]
            differ = [f"{a}: its entry in baselines/" for a in moved]
    if differ:
        raise StoreError(
            published.path,
            f"the published experiment and {what} differ in {'; '.join(differ)} (published "
            f"value first){release}; runs of other settings cannot join these: use the "
            "published settings, or publish under another name",
        )


# ---------------------------------------------------------------------- export
def _machine() -> dict[str, Any]:
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or None,
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


VERSIONED = ("numpy", "numba", "mujoco", "scipy", "gymnasium", "stable-baselines3", "torch")


def package_versions() -> dict[str, str | None]:
    """soda_bench's version and those of the packages its results depend on."""
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {"soda_bench": __version__}
    for name in VERSIONED:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _csv_bytes(rows: Iterable[tuple[Any, ...]]) -> bytes:
    """Episode rows as the published CSV, gzip-compressed (no name or time in its header)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(EPISODE_COLUMNS)
    for r in rows:
        w.writerow(
            (
                *r[:5],
                repr(float(r[5])),  # the shortest text that reads back as the same float
                *r[6:11],
                f"{float(r[11]):.6f}",
            )
        )
    return gzip.compress(buf.getvalue().encode("utf-8"), compresslevel=9, mtime=0)


@dataclass
class ExportResult:
    to: Path
    added: list[str] = field(default_factory=list)
    already: int = 0  # finished runs of the store that were published before
    unfinished: int = 0  # runs of the store not finished yet (left for a later export)
    total: int = 0  # runs published now
    bytes: int = 0  # the directory's size now


def _store_config(store: Store) -> ExperimentConfig:
    text = store.meta("config")
    if text is None:
        raise StoreError(store.path, "has no experiment config: not a soda_bench results store")
    with names_only():
        return config_from_json(text, source=store.path)


def _merged(published: ExperimentConfig, cfg: ExperimentConfig) -> ExperimentConfig:
    """The published experiment with ``cfg``'s agents added and its design grown to both."""
    conds = published.conditions + tuple(c for c in cfg.conditions if c not in published.conditions)
    sizes = {k: max(getattr(published, k), getattr(cfg, k)) for k in DESIGN_SIZE_FIELDS}
    with names_only():
        return replace(
            published,
            conditions=conds,
            hyperparams={**cfg.hyperparams, **published.hyperparams},
            # the newer release: check_compatible saw that the published agents' entries agree
            baselines_release=max(published.baselines_release, cfg.baselines_release),
            **sizes,
        )


def _normalised(cfg: ExperimentConfig) -> ExperimentConfig:
    """The machine's own settings (workers, backend) left at their defaults: they change no
    result, and the next machine sets its own."""
    with names_only():
        return replace(cfg, workers=0, backend="local")


def export(results: str | Path, to: str | Path, *, name: str | None = None) -> ExportResult:
    """Add the finished runs of the store in ``results`` that ``to`` does not hold yet to the
    published directory ``to`` (created if need be). The store may be in use by a running
    ``reproduce``: only finished runs are read, and they no longer change."""
    from .runs import plan

    results, to = Path(results), Path(to)
    if is_published(results):
        raise StoreError(results, "is a published directory; export takes a results store")
    store = Store(results / DB_NAME, create=False)
    check_writable_dir(to, what="published directory (--to)")
    with DirectoryLock(to), store:  # one exporter at a time
        for sub in ("runs", "checkpoints", "gngs"):  # what a killed export left half-written
            for tmp in (to / sub).glob(".*"):
                tmp.unlink(missing_ok=True)
        cfg = _store_config(store)
        version = int(store.meta("results_version") or 1)
        if version != RESULTS_VERSION:
            raise StoreError(
                store.path,
                f"holds results version {version}; this soda_bench publishes version "
                f"{RESULTS_VERSION} (export with the soda_bench that made them)",
            )
        fresh = not is_published(to)
        if not fresh:
            manifest = read_manifest(to)
            check_compatible(manifest, cfg, what=f"the store {results}")
            # Every file it lists whole before anything joins them: a missing run file or a
            # swapped GNG is named now, not left there under a new export record.
            load(to)[0].close()
            data = manifest.data
            merged = _merged(manifest.config, cfg)
        else:
            if any(p.name != DirectoryLock.NAME for p in to.iterdir()):
                raise StoreError(
                    to, "exists and is not a published directory; give a new or empty directory"
                )
            merged = cfg
            data = {
                "format": FORMAT,
                "format_version": FORMAT_VERSION,
                "name": name or published_name(to),
                "results_version": RESULTS_VERSION,
                "columns": list(EPISODE_COLUMNS),
                "gngs": {},
                "runs": {},
                "exports": [],
            }
        merged = _normalised(merged)
        # Whatever can fail without writing, first (a plugin agent's run key, say, from a
        # FILE.py that is not where this process looks): a failed export writes nothing.
        run_keys = {c: merged.run_key(c) for c in merged.conditions}
        config_json = json.loads(merged.to_json())
        out = ExportResult(to)
        stored = {r["run_id"]: r for r in store.runs()}
        planned = {s.run_id for s in plan(cfg)}
        todo = []
        for run_id, r in sorted(stored.items()):
            if run_id not in planned:
                continue
            if r["finished"] is None:
                out.unfinished += 1
            elif run_id in data["runs"]:
                out.already += 1
            else:
                todo.append(r)
        gng_meta = json.loads(store.artifact("gngs.json") or "{}")
        export_index = len(data["exports"])
        new_runs: dict[str, dict[str, Any]] = {}
        new_gngs: dict[str, dict[str, Any]] = {}
        written: list[Path] = []
        readme = None
        if not fresh and os.path.lexists(to / "README.md"):
            readme = read_inside(to, "README.md", what="its README", limit=2**24)

        def put(rel: str, blob: bytes) -> None:
            atomic.write_bytes(to / rel, blob)
            written.append(to / rel)

        try:
            for seed in sorted({r["gng_seed"] for r in todo}):
                blob = store.artifact(f"gng-{seed}.npz")
                if blob is None:
                    continue  # an agent that was given no GNG of this seed group
                gng_prototypes(blob, name=f"gng-{seed}.npz", store_path=store.path)
                digest = _sha256(blob)
                known = data["gngs"].get(str(seed))
                if known is not None:
                    if known["sha256"] != digest and not same_network(
                        (to / known["file"]).read_bytes(), blob
                    ):
                        raise StoreError(
                            results,
                            f"its GNG of seed {seed} differs from the one published in {to} "
                            "(another GNG training): its runs cannot join those",
                        )
                    continue
                rel = f"gngs/gng-{seed}.npz"
                put(rel, blob)
                meta = {k: v for k, v in gng_meta.get(str(seed), {}).items() if k != "path"}
                new_gngs[str(seed)] = {"file": rel, "sha256": digest, **meta}
            for r in todo:
                run_id = r["run_id"]
                rows = store.conn.execute(
                    f"SELECT {', '.join(EPISODE_COLUMNS)} FROM episodes WHERE run_id = ?"
                    " ORDER BY episode",
                    (run_id,),
                ).fetchall()
                if len(rows) != r["episodes_done"]:
                    raise StoreError(
                        store.path,
                        f"run {run_id} has {len(rows)} episode rows for {r['episodes_done']} "
                        f"committed; `soda-bench check --results {results}` says more",
                    )
                blob = _csv_bytes(rows)
                stem = file_stem(run_id)
                rel = f"runs/{stem}.csv.gz"
                put(rel, blob)
                entry: dict[str, Any] = {
                    "condition": r["condition"],
                    "gng_seed": r["gng_seed"],
                    "run_index": r["run_index"],
                    "run_seed": r["run_seed"],
                    "episodes": len(rows),
                    "primitive_steps": sum(int(x[6]) for x in rows),
                    # All it spent, unfinished episodes included (None: a store older than the
                    # record, for a run whose episodes do not tell it: SB3's and plugins').
                    "steps_spent": _steps_spent(r, rows),
                    "outcome": r.get("outcome"),
                    "code": r.get("code"),  # the code that finished it (store.code_version)
                    "successes": sum(int(x[9]) for x in rows),
                    "agent_seconds": round(sum(float(x[11]) for x in rows), 3),
                    "started": _iso(r["started"]),
                    "finished": _iso(r["finished"]),
                    "file": rel,
                    "sha256": _sha256(blob),
                    "checkpoint": None,
                    "export": export_index,
                }
                ckpt = store.conn.execute(
                    "SELECT checkpoint FROM runs WHERE run_id = ?", (run_id,)
                ).fetchone()[0]
                if ckpt:
                    crel = f"checkpoints/{stem}.npz"
                    put(crel, ckpt)
                    entry["checkpoint"] = crel
                    entry["checkpoint_sha256"] = _sha256(ckpt)
                new_runs[run_id] = entry
                out.added.append(run_id)
            if new_runs or fresh:
                data["gngs"].update(new_gngs)
                data["runs"].update(new_runs)
                data["runs"] = dict(sorted(data["runs"].items()))
                data["config"] = config_json
                data["config_hash"] = merged.config_hash()
                data["run_keys"] = run_keys
                data["exports"].append(
                    {
                        "date": _iso(time.time()),
                        "runs_added": len(new_runs),
                        "source": str(results.resolve()),
                        "command": store.meta("command"),
                        "reproduce_seconds": _float(store.meta("last_reproduce_seconds")),
                        "machine": _machine(),
                        "versions": package_versions(),
                    }
                )
                put("README.md", describe(data, merged).encode("utf-8"))
                # Last: until the manifest names them, the files written above are not published.
                atomic.write_text(to / MANIFEST, json.dumps(data, indent=1, sort_keys=False) + "\n")
        except BaseException:
            # A failed export leaves what it found: the files it wrote, which no manifest
            # lists, are removed, and the README it rewrote is put back.
            for f in written:
                f.unlink(missing_ok=True)
            if readme is not None:
                atomic.write_bytes(to / "README.md", readme)
            raise
        out.total = len(data["runs"])
        out.bytes = sum(
            p.stat().st_size for p in to.rglob("*") if p.is_file() and p.name != DirectoryLock.NAME
        )
    return out


def stale_run_keys(manifest: Manifest) -> dict[str, tuple[str, str]]:
    """The agents whose recorded run key is not the one this soda_bench computes from the
    manifest's own config: agent -> (recorded, computed). A rule that narrows what a run key
    covers (a learner's settings in no other agent's key) leaves older manifests with keys
    of the old rule for runs whose episodes it does not touch; :func:`.refresh.refresh`
    rewrites them."""
    with names_only():
        computed = {c: manifest.config.run_key(c) for c in manifest.data["run_keys"]}
    return {c: (k, computed[c]) for c, k in manifest.data["run_keys"].items() if computed[c] != k}


def _steps_spent(run: dict[str, Any], rows: list[tuple[Any, ...]]) -> int | None:
    if run.get("steps_spent") is not None:
        return int(run["steps_spent"])
    if run["episodes_target"] > 0:  # a SODA run: its episodes are all it played
        return sum(int(x[6]) for x in rows)
    return None


def _float(text: str | None) -> float | None:
    return None if text is None else float(text)


def format_export(result: ExportResult) -> str:
    return (
        f"{result.to}: {len(result.added)} run(s) added, {result.already} already there, "
        f"{result.unfinished} not finished yet (a later export adds them); "
        f"{result.total} runs published, {result.bytes / 1e6:.1f} MB"
    )


# ---------------------------------------------------------------------- reading
def _read_checked(path: Path, rel: str, digest: str, what: str, *, limit: int) -> bytes:
    """The bytes of ``path / rel``, or a StoreError naming it: missing, not a regular file
    inside the directory, over ``limit`` bytes, or not the file the manifest lists (damaged,
    edited, or another file put in its place)."""
    blob = read_inside(path, rel, what=what, limit=limit)
    if _sha256(blob) != digest:
        raise StoreError(
            path / rel,
            f"is damaged or not the file the manifest lists ({what}: its SHA-256 differs); "
            "restore it from git (`git checkout -- PATH`) or export the run again",
        )
    return blob


def _episode_rows(path: Path, run_id: str, entry: dict[str, Any]) -> list[list[str]]:
    f = path / entry["file"]
    what = f"run {run_id}'s {entry['episodes']} episodes"
    limit = _run_file_limit(run_id, entry["episodes"])
    blob = _read_checked(path, entry["file"], entry["sha256"], f"run {run_id}", limit=limit)
    inflated = gunzip_bounded(blob, limit=limit, name=f, what=what)
    try:
        rows = list(csv.reader(io.StringIO(inflated.decode("utf-8"))))
    except (UnicodeDecodeError, csv.Error) as err:
        raise StoreError(
            f, f"is not a gzip CSV of episodes ({type(err).__name__}: {err})"
        ) from None
    if not rows or tuple(rows[0]) != EPISODE_COLUMNS:
        raise StoreError(f, f"is not a published run file (header {rows[:1]})")
    body = rows[1:]
    if len(body) != entry["episodes"]:
        raise StoreError(f, f"holds {len(body)} episodes; the manifest lists {entry['episodes']}")
    # The run's own rows: its id, agent and seeds as the manifest lists them, in order.
    own = (run_id, entry["condition"], str(entry["gng_seed"]), str(entry["run_seed"]))
    for k, r in enumerate(body):
        if len(r) != len(EPISODE_COLUMNS) or tuple(r[:4]) != own or r[4] != str(k):
            raise StoreError(
                f, f"row {k + 2} is not episode {k} of run {run_id} ({', '.join(own)})"
            )
    return body


def load(path: str | Path) -> tuple[Store, ExperimentConfig]:
    """A published directory as a results store in memory, and its experiment config: every
    planned run registered, the published ones finished with their episodes, checkpoints and
    GNGs, so that the readers of a store read it unchanged. Every file is checked first."""
    manifest = read_manifest(path)
    path, data, cfg = manifest.path, manifest.data, manifest.config
    from .runs import plan

    store = Store.in_memory(path)
    try:
        with store.transaction() as c:
            for key, value in (
                ("config", cfg.to_json()),
                ("config_hash", cfg.config_hash()),
                ("results_version", str(data["results_version"])),
                ("published", str(path)),
            ):
                c.execute("INSERT INTO meta (key, value) VALUES (?, ?)", (key, value))
            commands = [e.get("command") for e in data["exports"] if e.get("command")]
            if commands:
                c.execute("INSERT INTO meta (key, value) VALUES ('command', ?)", (commands[-1],))
            _insert_runs(c, cfg, plan(cfg), manifest, data["runs"])
            gngs = {}
            for seed, g in data["gngs"].items():
                blob = _read_checked(
                    path, g["file"], g["sha256"], f"GNG seed {seed}", limit=GNG_MAX_BYTES
                )
                gng_prototypes(blob, name=g["file"], store_path=path / g["file"])
                c.execute(
                    "INSERT INTO artifacts (name, value) VALUES (?, ?)", (f"gng-{seed}.npz", blob)
                )
                gngs[seed] = {k: v for k, v in g.items() if k not in ("file", "sha256")}
            c.execute(
                "INSERT INTO artifacts (name, value) VALUES ('gngs.json', ?)",
                (json.dumps(gngs, sort_keys=True).encode(),),
            )
        _check_types(store, path, cfg)
        _check_runs_agree(store, manifest)
    except BaseException:
        store.close()
        raise
    return store, cfg


def _insert_runs(
    c: Any, cfg: ExperimentConfig, specs: list[Any], manifest: Manifest, runs: dict
) -> None:
    """Register every planned run, and fill in the published ones (episodes, checkpoint)."""
    path = manifest.path
    for s in specs:
        c.execute(
            "INSERT INTO runs (run_id, condition, gng_seed, run_index, run_seed, episodes_target,"
            " config, config_hash, package_version) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                s.run_id,
                s.condition,
                s.gng_seed,
                s.run_index,
                s.run_seed,
                _target(cfg, s.condition),
                s.config_json,
                cfg.config_hash(),
                __version__,
            ),
        )
    planned = {s.run_id: s for s in specs}
    for run_id, entry in runs.items():
        s = planned.get(run_id)
        if s is None or (s.condition, s.gng_seed, s.run_index, s.run_seed) != (
            entry["condition"],
            entry["gng_seed"],
            entry["run_index"],
            entry["run_seed"],
        ):
            raise _manifest_error(
                path, f"is damaged: run {run_id!r} is not a run of its experiment config"
            )
        body = _episode_rows(path, run_id, entry)
        c.executemany(
            f"INSERT INTO episodes ({', '.join(EPISODE_COLUMNS)}) VALUES "
            f"({', '.join('?' * len(EPISODE_COLUMNS))})",
            body,  # text: SQLite's column types make numbers of it (checked below)
        )
        ckpt = None
        if entry.get("checkpoint"):
            ckpt = _read_checked(
                path,
                entry["checkpoint"],
                entry.get("checkpoint_sha256", ""),
                f"run {run_id}'s checkpoint",
                limit=CHECKPOINT_MAX_BYTES,
            )

        c.execute(
            "UPDATE runs SET episodes_done = ?, checkpoint = ?, started = ?, finished = ?,"
            " steps_spent = ?, outcome = ?, code = ? WHERE run_id = ?",
            (
                entry["episodes"],
                ckpt,
                _epoch(entry.get("started")),
                _epoch(entry.get("finished")) or 0.0,
                entry.get("steps_spent"),
                entry.get("outcome"),
                entry.get("code"),
                run_id,
            ),
        )


def _target(cfg: ExperimentConfig, condition: str) -> int:
    from ..lineup.registry import resolve

    with names_only():
        return 0 if resolve(condition).one_batch else cfg.episodes


def _check_types(store: Store, path: Path, cfg: ExperimentConfig) -> None:
    """Every value read as the number its column holds, and within what an episode of the
    config can be: a file that passed its hash but was written by hand (or by another tool)
    shows here."""
    checks = [f"typeof({c}) != 'integer'" for c in (*_INTEGER_COLUMNS, "success", "truncated")]
    checks += ["typeof(return) != 'real'", "typeof(wall_time) != 'real'"]
    checks += ["success NOT IN (0, 1)", "truncated NOT IN (0, 1)"]
    bad = store.conn.execute(
        f"SELECT run_id, episode FROM episodes WHERE {' OR '.join(checks)} LIMIT 1"
    ).fetchone()
    if bad is not None:
        raise StoreError(
            path / "runs",
            f"run {bad[0]}, episode {bad[1]}: a value is not of its column's type "
            "(see the columns in README.md)",
        )
    # The env's reward: -1 a step, -5 a colliding one, 0 the step that reaches the goal.
    ranges = {
        "steps": f"steps BETWEEN 0 AND {int(cfg.max_episode_steps)}",
        "decisions": "decisions BETWEEN 0 AND steps",
        "collisions": "collisions BETWEEN 0 AND steps",
        "return": "return BETWEEN -5.0 * steps AND 0.0",
        "wall_time": "wall_time >= 0.0",
    }
    for column, rule in ranges.items():
        bad = store.conn.execute(
            f"SELECT run_id, episode, {column} FROM episodes WHERE NOT ({rule}) LIMIT 1"
        ).fetchone()
        if bad is not None:
            raise StoreError(
                path / "runs",
                f"run {bad[0]}, episode {bad[1]}: {column} {bad[2]!r} is outside what an "
                f"episode of this experiment can have ({rule})",
            )


def _check_runs_agree(store: Store, manifest: Manifest) -> None:
    """What the manifest says of each run agrees with its episodes: no more episodes than the
    config plays, no fewer steps spent than its episodes took, and a SODA run's checkpoint is
    its own (it counts the run's episodes and primitive steps, as only that run's does)."""
    path, cfg = manifest.path, manifest.config
    totals = {
        r[0]: (int(r[1]), int(r[2]))
        for r in store.conn.execute(
            "SELECT run_id, SUM(steps), SUM(success) FROM episodes GROUP BY run_id"
        )
    }

    def damaged(run_id: str, problem: str) -> StoreError:
        return _manifest_error(path, f"is damaged: run {run_id!r} {problem}")

    for run_id, entry in manifest.runs.items():
        steps, successes = totals.get(run_id, (0, 0))
        for k, value in (("primitive_steps", steps), ("successes", successes)):
            if entry.get(k) is not None and entry[k] != value:
                raise damaged(run_id, f"lists {k} {entry[k]}; its episodes have {value}")
        spent = entry.get("steps_spent")
        if spent is not None and spent < steps:
            raise damaged(
                run_id, f"spent {spent} primitive steps, fewer than its episodes' {steps}"
            )
        if _target(cfg, entry["condition"]) == 0:
            continue  # an SB3 or plugin run: its checkpoint is its trainer's own format
        if entry["episodes"] > cfg.episodes:
            raise damaged(
                run_id, f"has {entry['episodes']} episodes; its config plays {cfg.episodes}"
            )
        if not entry.get("checkpoint"):
            continue
        (blob,) = store.conn.execute(
            "SELECT checkpoint FROM runs WHERE run_id = ?", (run_id,)
        ).fetchone()
        try:
            state = unpack_checkpoint(blob)
            counts = (int(state["episodes_done"]), int(state["steps_done"]))
            int(state["rng"]["key"])
        except Exception as err:  # whatever np.load or json make of a foreign file
            raise StoreError(
                path / entry["checkpoint"],
                f"is not a SODA checkpoint ({type(err).__name__}: {str(err)[:120]})",
            ) from None
        if int(state["rng"]["key"]) != checkpoint_key(entry["run_seed"]):
            raise StoreError(
                path / entry["checkpoint"],
                f"is not run {run_id}'s checkpoint: its learner was seeded with another seed "
                f"than the run's {entry['run_seed']}",
            )
        if counts != (entry["episodes"], steps):
            raise StoreError(
                path / entry["checkpoint"],
                f"is not run {run_id}'s checkpoint: it counts {counts[0]} episodes and "
                f"{counts[1]} primitive steps, the run {entry['episodes']} and {steps}",
            )


# What a published directory holds besides the files its manifest lists.
_OWN_FILES = (MANIFEST, "README.md", DirectoryLock.NAME)


def unlisted_files(path: str | Path) -> list[str]:
    """Files in a published directory that its manifest does not list (relative paths):
    under ``runs/``, ``checkpoints/`` and ``gngs/``, and anything else in it but the manifest,
    the README and the exporter's lock (a report or figures drawn into it, a stray copy)."""
    path = Path(path)
    data = read_manifest(path).data
    listed = {g["file"] for g in data["gngs"].values()}
    for r in data["runs"].values():
        listed.add(r["file"])
        if r.get("checkpoint"):
            listed.add(r["checkpoint"])
    found = {
        p.relative_to(path).as_posix()
        for sub in ("runs", "checkpoints", "gngs")
        for p in (path / sub).glob("*")
        if p.is_file() and not p.name.startswith(".")  # an atomic write's temporary file
    }
    nested = {p for p in path.iterdir() if (p / MANIFEST).is_file()}  # a ladder's mazes
    for p in path.rglob("*"):
        rel = p.relative_to(path)
        if rel.parts[0] in ("runs", "checkpoints", "gngs") or any(q in p.parents for q in nested):
            continue
        if p in nested or p.is_dir() or rel.as_posix() in _OWN_FILES:
            continue
        found.add(rel.as_posix())
    return sorted(found - listed)


def import_runs(source: str | Path, store: Store, cfg: ExperimentConfig) -> list[str]:
    """Copy into ``store`` (an experiment of ``cfg``, its runs registered) the published runs
    of ``source`` that it has not finished, with their GNGs. ``cfg`` must be compatible with
    the published experiment (:func:`check_compatible`); a run the store holds unfinished is
    replaced by the published one, which is the same run finished."""
    manifest = read_manifest(source)
    check_compatible(manifest, cfg, what="this experiment")
    pub, _ = load(source)  # every file checked before anything is copied
    imported = []
    with pub:
        keys = manifest.data["run_keys"]
        wanted = [
            r
            for r in store.runs()
            if r["finished"] is None and r["condition"] in keys and r["run_id"] in manifest.runs
        ]
        seeds = sorted({r["gng_seed"] for r in wanted})
        with store.transaction() as c:
            for seed in seeds:
                blob = pub.artifact(f"gng-{seed}.npz")
                mine = store.artifact(f"gng-{seed}.npz")
                if blob is None:
                    continue
                if mine is not None and not same_network(mine, blob):
                    raise StoreError(
                        store.path,
                        f"its GNG of seed {seed} differs from the one published in {source}; "
                        "give another --out",
                    )
                c.execute(
                    "INSERT OR REPLACE INTO artifacts (name, value) VALUES (?, ?)",
                    (f"gng-{seed}.npz", blob),
                )
            known = json.loads(store.artifact("gngs.json") or "{}")
            published = json.loads(pub.artifact("gngs.json") or "{}")
            known.update({k: v for k, v in published.items() if int(k) in seeds and k not in known})
            c.execute(
                "INSERT OR REPLACE INTO artifacts (name, value) VALUES ('gngs.json', ?)",
                (json.dumps(known, sort_keys=True),),
            )
            for r in wanted:
                run_id = r["run_id"]
                c.execute("DELETE FROM episodes WHERE run_id = ?", (run_id,))
                c.execute("DELETE FROM meta WHERE key = ?", (f"steps_done:{run_id}",))
                rows = pub.conn.execute(
                    f"SELECT {', '.join(EPISODE_COLUMNS)} FROM episodes WHERE run_id = ?"
                    " ORDER BY episode",
                    (run_id,),
                ).fetchall()
                c.executemany(
                    f"INSERT INTO episodes ({', '.join(EPISODE_COLUMNS)}) VALUES "
                    f"({', '.join('?' * len(EPISODE_COLUMNS))})",
                    rows,
                )
                state = pub.conn.execute(
                    "SELECT episodes_done, checkpoint, started, finished, steps_spent, outcome,"
                    " code FROM runs WHERE run_id = ?",
                    (run_id,),
                ).fetchone()
                c.execute(
                    "UPDATE runs SET episodes_done = ?, checkpoint = ?, started = ?, finished = ?,"
                    " steps_spent = ?, outcome = ?, code = ? WHERE run_id = ?",
                    (*state, run_id),
                )
                imported.append(run_id)
    return imported


# ---------------------------------------------------------------------- the README
def describe(data: dict[str, Any], cfg: ExperimentConfig) -> str:
    """The generated README.md of a published directory."""
    from .runs import plan

    planned: dict[str, int] = {}
    for s in plan(cfg):
        planned[s.condition] = planned.get(s.condition, 0) + 1
    have: dict[str, list[dict[str, Any]]] = {}
    for r in data["runs"].values():
        have.setdefault(r["condition"], []).append(r)
    name = data["name"]
    lines = [
        f"# Published results: `{name}`",
        "",
        "Written by `soda-bench export`; do not edit (every file is checked against the "
        "SHA-256 in `manifest.json`). The format is described in "
        "`soda_bench/experiments/records/published.py` and `docs/published.md`.",
        "",
        f"Experiment: {cfg.n_gngs} GNG(s) ({cfg.gng_config}, {cfg.gng_steps} walk steps) × "
        f"{cfg.runs_per_gng} runs × {cfg.episodes} episodes in `{cfg.layout}`, at most "
        f"{cfg.max_episode_steps} steps an episode"
        + (f", {cfg.budget_steps:,} primitive steps a run" if cfg.budget_steps else "")
        + (
            f", under the challenge `{cfg.challenge.describe()}` (docs/robustness.md)"
            if cfg.challenge.active
            else ""
        )
        + (
            f", under MuJoCo's dynamics ({physics_words(cfg.physics_settings())}, docs/physics.md)"
            if cfg.physics_settings()
            else ""
        )
        + (
            f", climbing by the rule `{cfg.options.hc_rule}` (options.hc_rule, docs/agent.md)"
            if cfg.options.hc_rule != "steepest"
            else ""
        )
        + (
            f", the stable-baselines3 agents' settings of the baselines' release "
            f"{cfg.baselines_release} (`baselines/`, docs/baselines.md)"
            if any(c in SB3_AGENTS for c in cfg.conditions)
            else ""
        )
        + f"; seed {cfg.seed}; results version {data['results_version']}; config hash "
        f"`{data['config_hash']}` (the full config is in `manifest.json`).",
        "",
        "| agent | runs published | of | episodes | primitive steps |",
        "|---|---:|---:|---:|---:|",
    ]
    for cond in cfg.conditions:
        runs = have.get(cond, [])
        eps = sum(r["episodes"] for r in runs)
        steps = sum(r.get("primitive_steps", 0) for r in runs)
        lines.append(f"| {cond} | {len(runs)} | {planned.get(cond, 0)} | {eps:,} | {steps:,} |")
    lines += [
        "",
        "## Files",
        "",
        "- `manifest.json`: the config, each agent's run key, every run (file, SHA-256, "
        "episodes, primitive steps, agent seconds, start and finish in UTC), every export "
        "(date, machine, package versions, the command that made the runs). A run's agent "
        "seconds are the sum of its episodes' `wall_time`: for an agent that steps N robots "
        "side by side (an SB3 baseline's `n_envs`), each episode's time runs beside the other "
        "robots', so the sum is about N times the run's wall clock.",
        "- `runs/RUN.csv.gz`: one run's episodes, one row each, in the order played:",
        "",
        "| column | meaning |",
        "|---|---|",
        *(f"| `{k}` | {v} |" for k, v in COLUMN_DOCS.items()),
        "",
        "- `checkpoints/RUN.npz`: a SODA run's final agent (`Q`: the Q table; `meta`: JSON "
        "with its RNG state and counts).",
        "- `gngs/gng-SEED.npz`: a GNG (`prototypes`: units × 180 beam ranges in mm); the "
        "manifest's `gngs` has its statistics (units, walk coverage, whether the walk entered "
        "the goal region).",
        "",
        "## Use",
        "",
        "```python",
        "import glob",
        "",
        "import pandas as pd",
        "",
        f'files = sorted(glob.glob("published/{name}/runs/*.csv.gz"))',
        "episodes = pd.concat(map(pd.read_csv, files))",
        "```",
        "",
        "```bash",
        f"soda-bench report  --results published/{name} --out my_report   # figures and report",
        f"soda-bench compare --results published/{name} --results results/mine   # your agent",
        f"soda-bench reproduce --from published/{name} --out results/{name}  # run what is missing",
        f"soda-bench export --results results/{name} --to published/{name}   # and publish it",
        "```",
        "",
    ]
    return "\n".join(lines)
