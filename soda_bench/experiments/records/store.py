"""The results store: one SQLite file, one row per episode and one per run.

Every write is one transaction: a batch of episode rows goes in together with the agent's
checkpoint at the end of the batch, so the store never holds episodes the checkpoint does not
cover, and a process killed at any moment leaves either the whole batch or none of it (SQLite's
journal guarantees the rest). Only the driver writes (:mod:`.driver`), and it holds the
directory's lock (:class:`DirectoryLock`) while it does; readers (report, plot, compare) may
read at the same time (WAL mode).

Every SQLite error is raised as a :class:`~soda_bench.errors.StoreError` naming the file and
pointing to ``soda-bench check``: a damaged store is the user's to repair, not a traceback.
"""

from __future__ import annotations

import functools
import json
import os
import sqlite3
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from ... import __version__
from ...errors import StoreError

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
    finished REAL,
    steps_spent INTEGER,
    outcome TEXT,
    code TEXT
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

# Columns of the runs table newer than its first stores (added to those when they are
# written again): the primitive steps a run spent, and how it broke the protocol, if it did.
NEW_RUN_COLUMNS = {"steps_spent": "INTEGER", "outcome": "TEXT", "code": "TEXT"}


@functools.cache
def code_version() -> str:
    """The code that makes runs here: soda_bench's version, and where it runs from a git
    checkout its commit (``0.1.0+g1a2b3c4d5e6f``, ``.dirty`` if the package's files differ
    from it), so that a finished run names the code that finished it."""
    import subprocess

    package = Path(__file__).resolve().parents[2]  # soda_bench/
    try:
        top = subprocess.run(
            ["git", "-C", str(package), "rev-parse", "--show-toplevel", "HEAD"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout.split()  # fmt: skip
        if len(top) != 2 or Path(top[0]).resolve() / "soda_bench" != package:
            return __version__  # installed, not a checkout of its own
        dirty = subprocess.run(
            ["git", "-C", top[0], "status", "--porcelain", "--untracked-files=no", "--",
             "soda_bench"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return __version__
    return f"{__version__}+g{top[1][:12]}{'.dirty' if dirty else ''}"


LEARNED_EPISODE = "learned_a1_episode.json"  # artifact: the replayed learned A1 episode


def learned_episode_artifact(condition: str) -> str:
    """The artifact holding ``condition``'s replayed learned episode (A1's keeps its old name)."""
    return LEARNED_EPISODE if condition == "A1" else f"learned_{condition.lower()}_episode.json"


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


def _store_error(path: Path, err: sqlite3.Error) -> StoreError:
    text = str(err)
    if "readonly" in text or "read-only" in text:
        problem = f"cannot be written ({text}): make it writable, or give another --out"
    elif isinstance(err, sqlite3.DatabaseError) and not isinstance(err, sqlite3.OperationalError):
        problem = (
            f"is damaged or not a soda_bench results store (SQLite: {text}); "
            f"`soda-bench check --results {path.parent}` says what can be recovered"
        )
    else:
        problem = f"SQLite error: {text}"
    return StoreError(path, problem)


class _Rows:
    """A query's rows, all read inside the error translation (SQLite reads pages lazily, so a
    damaged page may only show while iterating)."""

    def __init__(self, cur: sqlite3.Cursor) -> None:
        self.description = cur.description
        self.rowcount = cur.rowcount
        self._rows = cur.fetchall()

    def fetchone(self) -> Any:
        return self._rows[0] if self._rows else None

    def fetchall(self) -> list[Any]:
        return self._rows

    def __iter__(self) -> Iterator[Any]:
        return iter(self._rows)


class _Connection:
    """``sqlite3.Connection``'s execute family, with errors as StoreErrors naming the file."""

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path, self._conn = path, conn

    def execute(self, sql: str, args: Any = ()) -> _Rows:
        try:
            return _Rows(self._conn.execute(sql, args))
        except sqlite3.Error as err:
            raise _store_error(self.path, err) from None

    def executemany(self, sql: str, rows: Iterable[Any]) -> _Rows:
        try:
            return _Rows(self._conn.executemany(sql, rows))
        except sqlite3.Error as err:
            raise _store_error(self.path, err) from None

    def executescript(self, sql: str) -> None:
        try:
            self._conn.executescript(sql)
        except sqlite3.Error as err:
            raise _store_error(self.path, err) from None

    def close(self) -> None:
        self._conn.close()


class Store:
    """A handle on ``results.sqlite``.

    ``create=False`` (readers: report, plot, compare, check) refuses a directory with no store
    instead of creating an empty one.
    """

    def __init__(self, path: str | Path, *, create: bool = True) -> None:
        self.path = Path(path)
        if not create and not self.path.is_file():
            where = self.path.parent
            raise StoreError(
                self.path,
                "no results store here"
                + ("" if where.is_dir() else f" ({where} is not a directory)")
                + f"; run `soda-bench reproduce --out {where} ...` first",
            )
        if create:
            check_writable_dir(self.path.parent, what="results directory")
        try:
            raw = sqlite3.connect(self.path, timeout=120.0, isolation_level=None)
        except sqlite3.Error as err:
            raise _store_error(self.path, err) from None
        self.conn = _Connection(self.path, raw)
        try:
            self.conn.execute("PRAGMA busy_timeout=120000")
            if create:
                self.conn.execute("PRAGMA journal_mode=WAL")
                self.conn.execute("PRAGMA synchronous=NORMAL")
                self.conn.executescript(SCHEMA)
                self._add_columns()
            else:
                self.conn.execute("SELECT count(*) FROM sqlite_master")  # a header check
                tables = {r[0] for r in self.conn.execute("SELECT name FROM sqlite_master")}
                missing = {"meta", "runs", "episodes", "artifacts"} - tables
                if missing:
                    raise StoreError(
                        self.path,
                        f"is a SQLite file but not a soda_bench results store (no table "
                        f"{', '.join(sorted(missing))})",
                    )
        except BaseException:
            raw.close()
            raise

    def _add_columns(self) -> None:
        """Columns of the runs table that stores made before them lack (NULL there: readers
        then count a SODA run's steps from its episodes)."""
        have = {r[1] for r in self.conn.execute("PRAGMA table_info(runs)")}
        for name, typ in NEW_RUN_COLUMNS.items():
            if name not in have:
                self.conn.execute(f"ALTER TABLE runs ADD COLUMN {name} {typ}")

    def run_columns(self) -> set[str]:
        return {r[1] for r in self.conn.execute("PRAGMA table_info(runs)")}

    @classmethod
    def in_memory(cls, label: str | Path) -> Store:
        """An empty store in memory (a published directory read as a store): ``label`` is
        the path its messages name."""
        store = cls.__new__(cls)
        store.path = Path(label)
        store.conn = _Connection(store.path, sqlite3.connect(":memory:", isolation_level=None))
        store.conn.executescript(SCHEMA)
        return store

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def transaction(self) -> Iterator[_Connection]:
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
        steps_spent: int | None = None,
        outcome: str | None = None,
    ) -> None:
        """Episode rows, the checkpoint after them and the new count (and the run's steps so
        far and outcome), atomically. The batch must continue the run where the store has it
        (``episodes_done - len(episodes)``)."""
        with self.transaction() as c:
            c.executemany(
                f"INSERT INTO episodes ({', '.join(EPISODE_COLUMNS)}) VALUES "
                f"({', '.join('?' * len(EPISODE_COLUMNS))})",
                episodes,
            )
            updated = c.execute(
                "UPDATE runs SET episodes_done = ?, checkpoint = ?,"
                " started = COALESCE(started, ?), finished = ?, steps_spent = ?, outcome = ?,"
                " code = ? WHERE run_id = ? AND episodes_done = ? AND finished IS NULL",
                (
                    episodes_done,
                    checkpoint,
                    time.time(),
                    time.time() if finished else None,
                    steps_spent,
                    outcome,
                    code_version(),  # the code of its last batch: at the end, what finished it
                    run_id,
                    episodes_done - len(episodes),
                ),
            ).rowcount
            if updated != 1:  # rolled back: a batch that does not continue the run
                raise StoreError(
                    self.path,
                    f"run {run_id}: a batch ending at episode {episodes_done} does not continue "
                    "the stored run (is another process writing this store?)",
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
        """Every run's row (``steps_spent``, ``outcome`` and ``code`` None where an older
        store lacks them)."""
        new = [c for c in NEW_RUN_COLUMNS if c in self.run_columns()]
        cur = self.conn.execute(
            "SELECT run_id, condition, gng_seed, run_index, run_seed, episodes_target,"
            " episodes_done, config_hash, package_version, started, finished"
            + "".join(f", {c}" for c in new)
            + " FROM runs ORDER BY condition, gng_seed, run_index"
        )
        names = [d[0] for d in cur.description]
        rows = [dict(zip(names, r, strict=True)) for r in cur]
        for r in rows:
            for c in NEW_RUN_COLUMNS:
                r.setdefault(c, None)
        return rows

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


def check_writable_dir(path: str | Path, *, what: str) -> Path:
    """``path`` as a directory this process can write (created if need be), or a StoreError
    naming it: before any run starts, not hours into one."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise StoreError(path, f"the {what} is a file, not a directory; give a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise StoreError(path, f"the {what} cannot be created ({err.strerror or err})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise StoreError(path, f"the {what} is not writable; make it writable or give another")
    return path


# Lock descriptors this process holds. A forked worker closes its copies at once: the flock
# belongs to the open file, so a worker that outlived a killed driver would otherwise keep
# the directory locked.
_HELD: set[int] = set()


def _close_held_locks_in_child() -> None:
    for fd in _HELD:
        with suppress(OSError):
            os.close(fd)
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_held_locks_in_child)


class DirectoryLock:
    """An exclusive lock on a results directory, held while a process writes its store: a
    second ``reproduce`` into the same directory is refused at once, naming the holder.

    ``flock`` on ``DIR/.lock``; the kernel releases it when the holder dies, so a killed run
    never leaves a stale lock behind.
    """

    NAME = ".lock"

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self._fd: int | None = None

    def acquire(self) -> DirectoryLock:
        import fcntl

        path = self.directory / self.NAME
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise StoreError(path, f"cannot be created ({err.strerror or err})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise StoreError(
                self.directory,
                f"results directory is in use by PID {holder} (another soda-bench writing "
                "it); wait for it to end, or give another --out",
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        _HELD.add(fd)
        return self

    def release(self) -> None:
        if self._fd is not None:
            _HELD.discard(self._fd)
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None

    def __enter__(self) -> DirectoryLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
