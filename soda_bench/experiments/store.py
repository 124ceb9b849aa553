"""The results store: one SQLite file, one row per episode and one per run.

Every write is one transaction: a batch of episode rows goes in together with the agent's
checkpoint at the end of the batch, so the store never holds episodes the checkpoint does not
cover, and a process killed at any moment leaves either the whole batch or none of it (SQLite's
journal guarantees the rest). WAL mode lets many worker processes append while one reads.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .. import __version__

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY,
    condition TEXT NOT NULL,
    gng_seed INTEGER NOT NULL,
    run_index INTEGER NOT NULL,
    run_seed INTEGER NOT NULL,
    episodes_target INTEGER NOT NULL,
    episodes_done INTEGER NOT NULL DEFAULT 0,
    config TEXT NOT NULL,
    config_hash TEXT NOT NULL,
    package_version TEXT NOT NULL,
    checkpoint BLOB,
    started REAL,
    finished REAL
);
CREATE TABLE IF NOT EXISTS episodes (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    condition TEXT NOT NULL,
    gng_seed INTEGER NOT NULL,
    run_seed INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    return REAL NOT NULL,
    steps INTEGER NOT NULL,
    decisions INTEGER NOT NULL,
    collisions INTEGER NOT NULL,
    success INTEGER NOT NULL,
    truncated INTEGER NOT NULL,
    wall_time REAL NOT NULL,
    PRIMARY KEY (run_id, episode)
);
CREATE TABLE IF NOT EXISTS artifacts (
    name TEXT PRIMARY KEY,
    value BLOB NOT NULL
);
"""

# Bumped whenever the same config would store other results, so that an old store is refused
# rather than resumed into a mix. 2: the compiled kinematic world (analytic caster, lattice
# sums in a fixed order) and the learner's counter-based tie-breaking stream.
RESULTS_VERSION = 2

LEARNED_EPISODE = "learned_a1_episode.json"  # artifact: the replayed learned A1 episode

EPISODE_COLUMNS = (
    "run_id",
    "condition",
    "gng_seed",
    "run_seed",
    "episode",
    "return",
    "steps",
    "decisions",
    "collisions",
    "success",
    "truncated",
    "wall_time",
)


class Store:
    """A handle on ``results.sqlite``; cheap to open in every worker."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.conn = sqlite3.connect(self.path, timeout=120.0, isolation_level=None)
        self.conn.execute("PRAGMA journal_mode=WAL")
        self.conn.execute("PRAGMA synchronous=NORMAL")
        self.conn.execute("PRAGMA busy_timeout=120000")
        self.conn.executescript(SCHEMA)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield self.conn
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    # ------------------------------------------------------------------ experiment
    def meta(self, key: str) -> str | None:
        row = self.conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    def set_meta(self, key: str, value: str) -> None:
        with self.transaction() as c:
            c.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, value))

    def set_steps_done(self, run_id: str, steps: int) -> None:
        """Publish a running run's primitive steps (SB3 runs, which commit once at the end)."""
        self.set_meta(f"steps_done:{run_id}", str(int(steps)))

    def steps_done(self, run_id: str) -> int | None:
        value = self.meta(f"steps_done:{run_id}")
        return None if value is None else int(value)

    def ensure_runs(self, rows: Iterable[dict[str, Any]]) -> None:
        """Register runs (idempotent: existing rows are left as they are)."""
        with self.transaction() as c:
            for r in rows:
                c.execute(
                    "INSERT OR IGNORE INTO runs (run_id, condition, gng_seed, run_index, run_seed,"
                    " episodes_target, config, config_hash, package_version)"
                    " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        r["run_id"],
                        r["condition"],
                        r["gng_seed"],
                        r["run_index"],
                        r["run_seed"],
                        r["episodes_target"],
                        r["config"],
                        r["config_hash"],
                        __version__,
                    ),
                )

    # ------------------------------------------------------------------ one run
    def run_state(self, run_id: str) -> tuple[int, bytes | None]:
        row = self.conn.execute(
            "SELECT episodes_done, checkpoint FROM runs WHERE run_id = ?", (run_id,)
        ).fetchone()
        if row is None:
            raise KeyError(f"run {run_id!r} is not registered in {self.path}")
        return int(row[0]), row[1]

    def run_finished(self, run_id: str) -> bool:
        row = self.conn.execute("SELECT finished FROM runs WHERE run_id = ?", (run_id,)).fetchone()
        return row is not None and row[0] is not None

    def commit_batch(
        self,
        run_id: str,
        episodes: list[tuple[Any, ...]],
        checkpoint: bytes,
        episodes_done: int,
        *,
        finished: bool = False,
    ) -> None:
        """Episode rows, the checkpoint after them and the new count, atomically."""
        with self.transaction() as c:
            c.executemany(
                f"INSERT INTO episodes ({', '.join(EPISODE_COLUMNS)}) VALUES "
                f"({', '.join('?' * len(EPISODE_COLUMNS))})",
                episodes,
            )
            c.execute(
                "UPDATE runs SET episodes_done = ?, checkpoint = ?,"
                " started = COALESCE(started, ?), finished = ? WHERE run_id = ?",
                (episodes_done, checkpoint, time.time(), time.time() if finished else None, run_id),
            )

    # ------------------------------------------------------------------ reading
    def progress(self) -> list[tuple[str, int, int, bool]]:
        """(run id, episodes done, episode target, finished) of every run."""
        return [
            (r[0], int(r[1]), int(r[2]), r[3] is not None)
            for r in self.conn.execute(
                "SELECT run_id, episodes_done, episodes_target, finished FROM runs ORDER BY run_id"
            )
        ]

    def runs(self) -> list[dict[str, Any]]:
        cur = self.conn.execute(
            "SELECT run_id, condition, gng_seed, run_index, run_seed, episodes_target,"
            " episodes_done, config_hash, package_version, started, finished FROM runs"
            " ORDER BY condition, gng_seed, run_index"
        )
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r, strict=True)) for r in cur]

    def episodes(self, *, condition: str | None = None) -> list[dict[str, Any]]:
        sql = f"SELECT {', '.join(EPISODE_COLUMNS)} FROM episodes"
        args: tuple[Any, ...] = ()
        if condition is not None:
            sql += " WHERE condition = ?"
            args = (condition,)
        sql += " ORDER BY run_id, episode"
        return [dict(zip(EPISODE_COLUMNS, r, strict=True)) for r in self.conn.execute(sql, args)]

    def put_artifact(self, name: str, value: bytes | str) -> None:
        data = value.encode() if isinstance(value, str) else value
        with self.transaction() as c:
            c.execute("INSERT OR REPLACE INTO artifacts (name, value) VALUES (?, ?)", (name, data))

    def delete_artifact(self, name: str) -> None:
        with self.transaction() as c:
            c.execute("DELETE FROM artifacts WHERE name = ?", (name,))

    def artifact(self, name: str) -> bytes | None:
        row = self.conn.execute("SELECT value FROM artifacts WHERE name = ?", (name,)).fetchone()
        return None if row is None else row[0]

    def config_json(self) -> dict[str, Any] | None:
        text = self.meta("config")
        return None if text is None else json.loads(text)
