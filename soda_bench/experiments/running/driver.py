"""The driver: the one process that writes the results store.

It sends each pending run's next batch to a backend (:mod:`.backends`), commits each batch
that comes back in one transaction together with the run's new checkpoint, and sends the run's
next batch to the worker that just played it (its agent is still warm there). Workers never
open the store, so the results directory can be where only the driver sees it.

Faults end cleanly:

* Ctrl-C (or SIGTERM) stops every worker at once; what was committed is kept, nothing
  half-done is (a batch in flight is dropped and replayed on resume), and
  :class:`~soda_bench.errors.Interrupted` says how many runs are complete.
* A run that raises, or whose worker dies, stops the experiment: no queued run starts, the
  runs in flight commit their current batch and stop, the traceback goes to
  ``DIR/logs/errors.log`` and :class:`~soda_bench.errors.RunFailed` names the run and the cause.

Either way the same command resumes.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ...errors import Interrupted, RunFailed
from ..records.runs import Batch, BatchResult, RunSpec, gng_prototypes, play_batch
from ..records.store import Store
from .backends import Event, Failure, Job, LocalBackend, RayBackend

_POLL = 0.5  # s between progress reads
Backend = LocalBackend | RayBackend


class _Progress:
    """Overall and per-run progress with its rate and the time left, from the store.

    The work counted is every run's whole share: with a step budget, primitive steps (each
    run's budget; SB3 and plugin runs publish their steps while they train, SODA runs commit
    theirs with each batch), else episodes. So the bar and its ETA cover the whole experiment
    from the start, the runs that commit only when they end included.
    """

    def __init__(self, store: Store, run_ids: list[str], enabled: bool) -> None:
        from tqdm.auto import tqdm

        self.store, self.run_ids = store, set(run_ids)
        cfg = store.config_json() or {}
        self.budget = int(cfg.get("budget_steps", 0))
        rows = store.progress()
        if self.budget:
            # Steps committed before the store recorded them: a SODA run's episodes.
            self._base = dict(
                store.conn.execute(
                    "SELECT run_id, SUM(steps) FROM episodes GROUP BY run_id"
                ).fetchall()
            )
            self.total = self.budget * len(rows)
        else:
            self.total = sum(t for _, _, t, _ in rows)
        self.start_done = self.done = self._work()
        self.t0 = time.perf_counter()
        self.desc = "primitive steps" if self.budget else "episodes"
        self.bar = tqdm(
            total=self.total,
            initial=self.start_done,
            unit="step" if self.budget else "ep",
            unit_scale=bool(self.budget),
            disable=not enabled,
            desc=self.desc,
            dynamic_ncols=True,
        )

    def _work(self) -> int:
        if not self.budget:
            return sum(_done(d, t, f) for _, d, t, f in self.store.progress())
        done = 0
        spent = self.store.conn.execute("SELECT run_id, steps_spent, finished FROM runs")
        for run_id, steps, finished in spent:
            if finished is not None:
                done += self.budget  # ended by its budget (or early: its share is done)
                continue
            steps = steps if steps is not None else self._base.get(run_id, 0)
            running = self.store.steps_done(run_id)  # an SB3 or plugin run in flight
            done += min(self.budget, max(int(steps or 0), running or 0))
        return done

    def update(self) -> None:
        rows = self.store.progress()
        done = self.done = self._work()
        self.bar.update(done - self.bar.n)
        running = [
            f"{r} {d}/{t}" for r, d, t, f in rows if r in self.run_ids and not f and 0 < d < t
        ]
        for r, _, t, f in rows:  # SB3 runs (no episode target) publish primitive steps instead
            if t == 0 and not f and r in self.run_ids:
                steps = self.store.steps_done(r)
                if steps is not None:
                    running.append(f"{r} {steps / 1e6:.2f}M/{self.budget / 1e6:.2f}M steps")
        rate = (done - self.start_done) / max(time.perf_counter() - self.t0, 1e-9)
        left = (self.total - done) / rate if rate > 0 else float("inf")
        speed = f"{rate:,.0f} steps/s" if self.budget else f"{rate:.1f} ep/s"
        self.bar.set_postfix_str(
            f"{speed}, ~{_fmt_time(left)} left | "
            + " ".join(running[:4])
            + (" ..." if len(running) > 4 else "")
        )

    def close(self) -> None:
        self.update()
        self.bar.close()


def _done(done: int, target: int, finished: bool) -> int:
    """Episodes a run counts for in the bar: all of its target once it has finished (a run
    under a step budget may end before its target)."""
    return target if finished else min(done, target)


def _fmt_time(s: float) -> str:
    if s == float("inf"):
        return "?"
    h, rem = divmod(int(s), 3600)
    m, sec = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{sec:02d}s"


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (a scheduler ending the job, ``kill``) stops the driver as Ctrl-C does."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _no_interrupts() -> Iterator[None]:
    """More Ctrl-Cs while the workers are being stopped change nothing (and orphan none)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _log_failure(logs: Path | None, what: str, cause: Failure | str) -> str:
    """Append a failure's traceback to ``logs/errors.log``; the path, for the message."""
    if logs is None:
        return ""
    logs.mkdir(parents=True, exist_ok=True)
    path = logs / "errors.log"
    text = cause.traceback if isinstance(cause, Failure) else f"{cause}\n"
    with open(path, "a", encoding="utf-8") as f:
        f.write(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} {what}\n{text}\n")
    return f" (traceback in {path})"


def _failed(what: str, ev: Event, logs: Path | None) -> RunFailed:
    cause = ev.value
    summary = cause.summary if isinstance(cause, Failure) else str(cause)
    where = _log_failure(logs, what, cause)
    if ev.kind == "died" or (isinstance(cause, Failure) and cause.transient):
        advice = "run the same command to resume (what was committed is kept)"
    else:  # the run's own error: resuming replays it
        advice = (
            "it will fail the same way when resumed: fix its cause, then run the same command "
            "(what was committed is kept)"
        )
    return RunFailed(f"{what} failed: {summary}{where}; {advice}")


def _drive(
    backend: Backend,
    pending: deque[Any],
    *,
    start: Callable[[Any, int | None], int],
    finished: Callable[[Any, Any], bool],
    describe: Callable[[Any], str],
    interrupted: Callable[[], str],
    progress: Callable[[Any, Any], None] | None = None,
    tick: Callable[[], None] | None = None,
    logs: Path | None = None,
) -> None:
    """The one submit/poll loop: both kinds of work differ only in their bookkeeping.

    ``start(item, worker)`` submits an item's next piece of work and returns its task id
    (``worker``: the worker that just played the item, None for any). ``finished(item, value)``
    takes a piece's result and says whether the item is done; one that is not is resubmitted to
    the same worker, unless a failure is stopping the experiment. ``progress(item, value)``
    takes a worker's progress report, ``tick()`` runs after each poll. The first failure stops
    new work, lets the work in flight come back, then raises :class:`RunFailed`; Ctrl-C (or
    SIGTERM) stops every worker at once and raises :class:`Interrupted` with the message
    ``interrupted()`` returns (called with further interrupts ignored).
    """
    inflight: dict[int, Any] = {}
    failure: RunFailed | None = None
    try:
        with _sigterm_as_interrupt():
            while (pending and failure is None) or inflight:
                while failure is None and pending and backend.free_slots() > 0:
                    item = pending.popleft()
                    inflight[start(item, None)] = item
                for ev in backend.poll(_POLL):
                    item = inflight[ev.task]
                    if ev.kind == "progress":
                        if progress is not None:
                            progress(item, ev.value)
                        continue
                    del inflight[ev.task]
                    if ev.kind != "done":
                        if failure is None:
                            failure = _failed(describe(item), ev, logs)
                        continue
                    if not finished(item, ev.value) and failure is None:
                        inflight[start(item, ev.worker)] = item
                if tick is not None:
                    tick()
    except KeyboardInterrupt:
        with _no_interrupts():
            backend.shutdown(kill=True)
            message = interrupted()
        raise Interrupted(message) from None
    if failure is not None:
        raise failure


def run_jobs(
    backend: Backend,
    fn: Job,
    items: list[Any],
    *,
    describe: Callable[[Any], str],
    logs: Path | None = None,
) -> list[Any]:
    """``[fn(item) for item in items]`` on the backend, in order; the first failure stops the
    rest (:class:`RunFailed`), Ctrl-C stops all (:class:`Interrupted`)."""
    results: dict[int, Any] = {}

    def finished(job: tuple[int, Any], value: Any) -> bool:
        results[job[0]] = value
        return True

    _drive(
        backend,
        deque(enumerate(items)),
        start=lambda job, worker: backend.submit(fn, job[1]),
        finished=finished,
        describe=lambda job: describe(job[1]),
        interrupted=lambda: "interrupted; run the same command to resume",
        logs=logs,
    )
    return [results[i] for i in range(len(items))]


def run_batches(
    specs: list[RunSpec],
    *,
    store: Store,
    backend: Backend,
    progress: bool,
    logs: Path | None = None,
) -> dict[str, float]:
    """Play the runs ``specs`` to their end, batch by batch, committing each batch. Returns
    the driver's own cost: batches committed and seconds spent committing them."""
    prototypes = {
        g: gng_prototypes(
            store.artifact(f"gng-{g}.npz") or b"", name=f"gng-{g}.npz", store_path=store.path
        )
        for g in sorted({s.gng_seed for s in specs})
    }
    cost = {"batches": 0, "commit_seconds": 0.0}

    def start(spec: RunSpec, worker: int | None) -> int:
        done, checkpoint = store.run_state(spec.run_id)
        batch = Batch(spec, prototypes[spec.gng_seed], done, checkpoint)
        return backend.submit(play_batch, batch, worker=worker)

    def finished(spec: RunSpec, result: BatchResult) -> bool:
        commit(result)
        return result.finished

    def commit(result: BatchResult) -> None:
        t = time.perf_counter()
        store.commit_batch(
            result.run_id,
            result.rows,
            result.checkpoint,
            result.episodes_done,
            finished=result.finished,
            steps_spent=result.steps_spent,
            outcome=result.outcome,
        )
        cost["commit_seconds"] += time.perf_counter() - t
        cost["batches"] += 1

    def reported(spec: RunSpec, value: Any) -> None:
        if isinstance(value, BatchResult):  # an SB3 run's checkpoint, with its new episodes
            commit(value)
        else:  # a one-batch run's primitive steps so far
            store.set_steps_done(spec.run_id, int(value))

    def interrupted() -> str:
        rows = store.progress()
        complete = sum(1 for *_, finished in rows if finished)
        return (
            f"interrupted: {complete} of {len(rows)} runs complete; run the same command to resume"
        )

    bar = _Progress(store, [s.run_id for s in specs], progress)
    try:
        _drive(
            backend,
            deque(specs),  # longest first: the caller's order
            start=start,
            finished=finished,
            describe=lambda spec: f"run {spec.run_id}",
            interrupted=interrupted,
            # An SB3 run reports its primitive steps and its checkpoints while it trains.
            progress=reported,
            tick=bar.update,
            logs=logs,
        )
    finally:
        bar.close()
    return cost
