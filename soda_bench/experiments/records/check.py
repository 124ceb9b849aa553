"""``soda-bench check``: is a results store whole, and what would a repair redo?

SQLite's own integrity check, then the store's consistency: the config and its hash, the
results version, every GNG artifact, and for every run that its episode rows are exactly
episodes 0..n-1 of its count, that its checkpoint loads and covers that count, and that a run
marked finished has its episodes. A run that fails is reported with what is wrong; ``repair``
resets it (its episodes deleted, its checkpoint and finish cleared) so that the next
``reproduce`` redoes it from the start, the only state that is certainly consistent.

``--against PUBLISHED``: are the store's finished runs the published ones, episode for episode
(every column but the wall time)? How a rerun of a published design (on other code, another
machine) is held to the runs it must not change.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ...errors import StoreError
from ..design.config import ExperimentConfig, config_from_json
from ..lineup.registry import names_only
from .accounting import summarise
from .published import MANIFEST, is_published, read_manifest, stale_run_keys, unlisted_files
from .published import load as load_published
from .results import open_results
from .runs import DB_NAME, gng_prototypes, plan, sb3_checkpoint, unpack_checkpoint
from .store import EPISODE_COLUMNS, RESULTS_VERSION, DirectoryLock, Store

# What two runs of the same seeds must agree on: everything an episode records but its time.
COMPARED_COLUMNS = tuple(c for c in EPISODE_COLUMNS if c != "wall_time")


@dataclass
class CheckResult:
    path: Path
    problems: list[str] = field(default_factory=list)  # whole-store problems
    bad_runs: dict[str, str] = field(default_factory=dict)  # run id -> what is wrong
    runs: int = 0
    finished: int = 0
    episodes: int = 0
    repaired: list[str] = field(default_factory=list)
    unlisted: list[str] = field(default_factory=list)  # a published directory's stray files
    # a published directory's runs exported before steps_spent was recorded (not a problem)
    unspent: list[str] = field(default_factory=list)
    accounting: list[str] = field(default_factory=list)  # the experiment and every agent
    orphans: dict[str, int] = field(default_factory=dict)  # unregistered run id -> its rows
    orphans_removed: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems and not self.bad_runs and not self.orphans


def _renumbered(store: Store, run_id: str, n: int, lo: int, hi: int) -> str:
    """Why a run's episode numbers are not 0..n-1, in words."""
    if lo != 0:
        return f"its episodes are numbered from {lo}, not 0 (renumbered?)"
    numbers = {r[0] for r in store.conn.execute(
        "SELECT episode FROM episodes WHERE run_id = ?", (run_id,))}  # fmt: skip
    missing = sorted(set(range(hi + 1)) - numbers)
    shown_missing = ", ".join(map(str, missing[:5])) + (", ..." if len(missing) > 5 else "")
    return f"episodes {shown_missing} are missing ({n} rows numbered up to {hi})"


def _impossible_rows(store: Store, cfg: ExperimentConfig | None) -> dict[str, str]:
    """Per run, its first episode row whose values no episode can have."""
    if cfg is None:
        return {}
    # An option may run past the episode's step limit by at most one option's steps.
    longest = cfg.max_episode_steps + cfg.options.tf_max_steps + cfg.options.hc_max_steps
    checks = [
        ("steps < 1", "fewer than 1 primitive step"),
        (f"steps > {longest}", f"more primitive steps than an episode may take ({longest})"),
        ("decisions < 1 OR decisions > steps", "decisions not between 1 and its steps"),
        ("collisions < 0 OR collisions > steps", "collisions not between 0 and its steps"),
        ("success NOT IN (0, 1) OR truncated NOT IN (0, 1)", "success or truncated not 0 or 1"),
        ("success = 1 AND truncated = 1", "both successful and truncated"),
        ("return > 0 OR return < -6 * steps", "a return no reward can sum to (-6 x steps to 0)"),
        ("NOT (wall_time >= 0)", "a negative or missing wall time"),
    ]
    out: dict[str, str] = {}
    for where, what in checks:
        for run_id, episode in store.conn.execute(
            f"SELECT run_id, MIN(episode) FROM episodes WHERE {where} GROUP BY run_id"
        ):
            out.setdefault(run_id, f"episode {episode} has {what}")
    for run_id, episode in store.conn.execute(
        "SELECT e.run_id, MIN(e.episode) FROM episodes e JOIN runs r ON r.run_id = e.run_id"
        " WHERE e.condition != r.condition OR e.gng_seed != r.gng_seed"
        " OR e.run_seed != r.run_seed GROUP BY e.run_id"
    ):
        out.setdefault(run_id, f"episode {episode} names another agent, GNG or seed than its run")
    return out


def _check_gngs(store: Store, seeds: set[int], problems: list[str]) -> None:
    """Every stored GNG through the loader the driver and the reports use."""
    for g in sorted(seeds):
        name = f"gng-{g}.npz"
        blob = store.artifact(name)
        if blob is None:
            continue  # trained and stored by the next reproduce
        try:
            gng_prototypes(blob, name=name, store_path=store.path)
        except StoreError as err:
            problems.append(err.problem)


def check(results: str | Path, *, repair: bool = False) -> CheckResult:
    """Check the store of ``results``; with ``repair``, reset every inconsistent run."""
    if is_published(results):
        return _check_published(Path(results))
    db = Path(results) / DB_NAME
    out = CheckResult(db)
    lock = DirectoryLock(db.parent).acquire() if repair else None  # no writer meanwhile
    try:
        store = Store(db, create=False)
    except StoreError as err:
        if lock is not None:
            lock.release()
        if not db.is_file():
            raise
        out.problems.append(err.problem)
        return out
    try:
        try:
            rows = store.conn.execute("PRAGMA integrity_check").fetchall()
        except StoreError as err:
            rows = [(err.problem,)]
        if [r[0] for r in rows] != ["ok"]:
            detail = "; ".join(str(r[0]) for r in rows[:3])
            out.problems.append(
                f"SQLite integrity check failed ({detail}): move the file away and rerun "
                "(every run is redone), or try `sqlite3 results.sqlite .recover`"
            )
            return out
        text = store.meta("config")
        cfg = None
        if text is None:
            out.problems.append("no experiment config in the store: not a soda_bench store")
        else:
            try:
                with names_only():  # checking a store needs no plugin installed
                    cfg = config_from_json(text)
            except Exception as err:
                out.problems.append(f"the stored experiment config is damaged ({err})")
        version = store.meta("results_version")
        if version != str(RESULTS_VERSION):
            out.problems.append(
                f"results version {version or 1}, this soda_bench makes {RESULTS_VERSION}: "
                "its runs cannot be continued; rerun into an empty directory"
            )
        if cfg is not None and store.meta("config_hash") != cfg.config_hash():
            out.problems.append("the stored config hash does not match the stored config")
        counts = {
            r[0]: (int(r[1]), int(r[2]), int(r[3]))
            for r in store.conn.execute(
                "SELECT run_id, COUNT(*), MIN(episode), MAX(episode) FROM episodes GROUP BY run_id"
            )
        }
        runs = store.conn.execute(
            "SELECT run_id, condition, gng_seed, episodes_target, episodes_done, checkpoint,"
            " finished FROM runs ORDER BY run_id"
        ).fetchall()
        _check_gngs(store, {int(r[2]) for r in runs}, out.problems)
        out.runs = len(runs)
        registered = {r[0] for r in runs}
        orphans = {k: v[0] for k, v in counts.items() if k not in registered}
        if orphans:
            out.orphans = orphans
        planned = {s.run_id: s for s in plan(cfg)} if cfg is not None else {}
        impossible = _impossible_rows(store, cfg)
        for run_id, condition, _g, target, done, blob, finished in runs:
            n, lo, hi = counts.get(run_id, (0, 0, -1))
            out.episodes += n
            out.finished += finished is not None
            problem = None
            if cfg is not None and run_id not in planned:
                what = (
                    f"its agent {condition!r} is no agent of the config "
                    f"({', '.join(cfg.conditions)})"
                    if condition not in cfg.conditions
                    else "it is not a run of the config's design"
                )
                out.problems.append(
                    f"run {run_id}: {what}: not made by this experiment (another tool wrote it?)"
                )
                continue
            if n and (lo != 0 or hi != n - 1):
                problem = _renumbered(store, run_id, n, lo, hi)
            elif n != done:
                problem = f"{n} episode rows for {done} episodes committed"
            elif run_id in impossible:
                problem = impossible[run_id]
            elif finished is not None and n == 0 and target > 0:  # an SB3 run may have none
                problem = "marked finished with no episodes"
            elif target > 0 and done > target:
                problem = f"{done} episodes, more than its target {target}"
            elif target > 0 and done > 0:  # a SODA run: its checkpoint must cover its episodes
                try:
                    state = unpack_checkpoint(blob or b"")
                    covered = int(state["episodes_done"])
                except Exception as err:
                    problem = f"its checkpoint is damaged ({type(err).__name__}: {err})"
                else:
                    if covered != done:
                        problem = f"its checkpoint covers {covered} episodes, the store {done}"
            elif target == 0 and (done > 0 or blob) and finished is None:  # SB3, midway
                ck = sb3_checkpoint(blob or b"", episodes_done=done)
                problem = ck if isinstance(ck, str) else None
            if problem is not None:
                out.bad_runs[run_id] = problem
        if cfg is not None:
            acc = summarise(store, cfg)
            out.accounting = [acc["experiment"], *acc["agents"]]
        if repair and (out.bad_runs or out.orphans) and not out.problems:
            with store.transaction() as c:
                for run_id in out.orphans:
                    c.execute("DELETE FROM episodes WHERE run_id = ?", (run_id,))
                for run_id in out.bad_runs:
                    c.execute("DELETE FROM episodes WHERE run_id = ?", (run_id,))
                    c.execute(
                        "UPDATE runs SET episodes_done = 0, checkpoint = NULL, started = NULL,"
                        " finished = NULL WHERE run_id = ?",
                        (run_id,),
                    )
                    c.execute("DELETE FROM meta WHERE key = ?", (f"steps_done:{run_id}",))
            out.repaired = sorted(out.bad_runs)
            out.orphans_removed = sum(out.orphans.values())
    finally:
        store.close()
        if lock is not None:
            lock.release()
    return out


def _check_published(path: Path) -> CheckResult:
    """A published directory: its manifest, and every file it lists against its SHA-256 and
    format (all that reading it checks); files it does not list are named (an interrupted
    export leaves them; the next export lists them)."""
    out = CheckResult(path / MANIFEST)
    try:
        store, cfg = load_published(path)
    except StoreError as err:
        out.problems.append(str(err))
        return out
    with store:
        for _run_id, _done, _target, finished in store.progress():
            out.runs += 1
            out.finished += finished
        out.episodes = store.conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
        acc = summarise(store, cfg)
        out.accounting = [acc["experiment"], *acc["agents"]]
    out.unlisted = unlisted_files(path)
    manifest = read_manifest(path)
    out.unspent = sorted(k for k, r in manifest.runs.items() if r.get("steps_spent") is None)
    for agent, (old, new) in stale_run_keys(manifest).items():
        out.problems.append(
            f"{agent}'s recorded run key {old} is {new} under this soda_bench's rule (the same "
            f"runs): `soda-bench export --refresh {path}` rewrites the manifest's keys"
        )
    return out


@dataclass
class Comparison:
    results: Path
    against: Path
    runs: int = 0  # finished runs of ``results`` compared
    episodes: int = 0
    differ: dict[str, str] = field(default_factory=dict)  # run id -> the first difference
    missing: list[str] = field(default_factory=list)  # finished here, not in ``against``

    @property
    def ok(self) -> bool:
        return self.runs > 0 and not self.differ and not self.missing


def compare(results: str | Path, against: str | Path) -> Comparison:
    """Every finished run of ``results`` against the run of the same id in ``against`` (a
    store or a published directory): the same run key (config), the same number of episodes,
    and each episode's record equal but for its wall time. ``against`` may hold more runs (a
    rerun in progress is compared as far as it has finished runs)."""
    out = Comparison(Path(results), Path(against))
    mine, cfg = open_results(results)
    with mine:
        theirs, their_cfg = open_results(against)
        with theirs:
            finished = {r["run_id"]: r for r in mine.runs() if r["finished"] is not None}
            known = {r["run_id"] for r in theirs.runs()}
            rekeyed = {
                c
                for c in {r["condition"] for r in finished.values()}
                if c in their_cfg.conditions and cfg.run_key(c) != their_cfg.run_key(c)
            }
            rows = _episodes_by_run(mine)
            their_rows = _episodes_by_run(theirs)
            for run_id, run in sorted(finished.items()):
                if run["condition"] in rekeyed:
                    out.differ[run_id] = (
                        f"another {run['condition']} run key (config) than {against}'s: its "
                        "runs are not the same runs"
                    )
                    continue
                if run_id not in known:
                    out.missing.append(run_id)
                    continue
                out.runs += 1
                a, b = rows.get(run_id, []), their_rows.get(run_id, [])
                out.episodes += len(a)
                why = _first_difference(a, b)
                if why:
                    out.differ[run_id] = why
    return out


def _episodes_by_run(store: Store) -> dict[str, list[tuple]]:
    by_run: dict[str, list[tuple]] = {}
    for e in store.episodes():
        by_run.setdefault(e["run_id"], []).append(tuple(e[c] for c in COMPARED_COLUMNS))
    return by_run


def _first_difference(a: list[tuple], b: list[tuple]) -> str:
    for i, (x, y) in enumerate(zip(a, b, strict=False)):  # the shorter: compared below
        if x != y:
            cols = [
                f"{c} {u!r} against {v!r}"
                for c, u, v in zip(COMPARED_COLUMNS, x, y, strict=True)
                if u != v
            ]
            return f"episode {i} differs: {', '.join(cols)}"
    if len(a) != len(b):
        return f"{len(a)} episodes against {len(b)}: the same first {min(len(a), len(b))}"
    return ""


def format_comparison(c: Comparison) -> str:
    lines = [
        f"{c.results} against {c.against}: {c.runs} finished runs compared, {c.episodes} "
        f"episodes, {len(c.differ)} differ"
    ]
    lines += [f"  run {r}: {why}" for r, why in c.differ.items()]
    lines += [f"  run {r}: finished here, not in {c.against}" for r in c.missing]
    if c.runs == 0 and not c.differ:
        lines.append("  nothing to compare: no finished run of the store is in the other")
    elif c.ok:
        lines.append("  every compared run is the same, episode for episode (wall time aside)")
    return "\n".join(lines)


def format_check(result: CheckResult) -> str:
    lines = [
        f"{result.path}: {result.runs} runs ({result.finished} finished), "
        f"{result.episodes} episodes"
    ]
    lines += [f"  {line}" if not line.startswith("  ") else line for line in result.accounting]
    lines += [f"  problem: {p}" for p in result.problems]
    lines += [
        f"  not listed in the manifest (an interrupted export, the next one lists it; or a "
        f"file put there by hand or by another tool): {f}"
        for f in result.unlisted
    ]
    if result.unspent:
        shown = ", ".join(result.unspent[:4]) + (", ..." if len(result.unspent) > 4 else "")
        lines.append(
            f"  {len(result.unspent)} run(s) without steps_spent (exported before the record: "
            f"{shown}): `soda-bench export --refresh DIR` fills those whose data fix it"
        )
    lines += [f"  run {r}: {why}" for r, why in result.bad_runs.items()]
    if result.orphans:
        shown = ", ".join(f"{k} ({v})" for k, v in list(result.orphans.items())[:5])
        lines.append(
            f"  orphan episode rows: {sum(result.orphans.values())} rows of runs the store does "
            f"not register: {shown}{', ...' if len(result.orphans) > 5 else ''}"
        )
    if result.problems and result.path.name == MANIFEST:
        lines.append(
            "  recover: restore the files named from git (`git checkout -- PATH`), or export "
            "the runs again from their store"
        )
    elif result.problems:
        lines.append(
            "  recover: the store cannot be repaired in place; move "
            f"{result.path} away and run the same reproduce command (every run is redone)"
        )
    elif result.ok and result.path.name == MANIFEST:
        lines.append("  ok: every file the manifest lists is whole")
    elif result.ok:
        lines.append("  ok: the store is whole; reproduce resumes it as it is")
    elif result.repaired or result.orphans_removed:
        done = []
        if result.repaired:
            done.append(
                f"reset {len(result.repaired)} run(s) ({', '.join(result.repaired)}); the next "
                "reproduce redoes them from the start"
            )
        if result.orphans_removed:
            done.append(f"deleted {result.orphans_removed} orphan episode rows")
        lines.append(f"  repaired: {'; '.join(done)}")
    else:
        what = []
        if result.bad_runs:
            what.append(f"resets the {len(result.bad_runs)} run(s) above (redone by reproduce)")
        if result.orphans:
            what.append("deletes the orphan rows")
        lines.append(
            f"  recover: `soda-bench check --results {result.path.parent} --repair` "
            + " and ".join(what)
        )
    return "\n".join(lines)
