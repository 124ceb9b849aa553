"""Where jobs execute: a pool of worker processes on this machine (default) or a Ray cluster.

A backend runs jobs ``fn(arg, report)`` and hands back :class:`Event`s: a job's result, its
error, its death (a killed worker process, a lost node) or a progress report. It knows nothing
of stores or runs: the driver (:mod:`.driver`) decides what to submit and commits what comes
back, so workers never touch the results directory. Both backends run the same jobs on the
same arguments, and each run is seeded on its own, so results depend on neither the backend
nor the worker count.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, Literal

from ...errors import ConfigError

# A job is called with its argument and a progress channel, None where there is none (Ray).
Job = Callable[[Any, Callable[[Any], None] | None], Any]
_KILL_WAIT = 1.5  # s a stopped worker gets to exit before it is killed
_RAY_RETRIES = 5  # attempts of a Ray task after its worker or node is lost


@dataclass(frozen=True)
class Failure:
    """A job's exception, as one line and as the traceback text (it crossed a process)."""

    summary: str
    traceback: str
    # Whether the same run may succeed when tried again (memory, the OS, the network); any
    # other exception is the run's own and comes back on resume.
    transient: bool = False


@dataclass(frozen=True)
class Event:
    """What a backend reports about job ``task`` (the id :meth:`submit` gave).

    ``kind``: ``done`` (``value`` is the result), ``error`` (``value`` is a :class:`Failure`),
    ``died`` (the process or node running it is gone; ``value`` says how) or ``progress``
    (``value`` is what the job reported). ``worker`` identifies where it ran, for affinity.
    """

    kind: Literal["done", "error", "died", "progress"]
    task: int
    value: Any = None
    worker: int | None = None


def _workers(n: int) -> int:
    return n if n > 0 else (os.cpu_count() or 1)


def _failure(err: BaseException) -> Failure:
    summary = f"{type(err).__name__}: {err}".strip().splitlines()[0]
    transient = isinstance(err, (MemoryError, OSError)) and not isinstance(
        err, (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError)
    )
    return Failure(summary, "".join(traceback.format_exception(err)), transient)


def _worker_main(conn: Connection) -> None:
    # Ctrl-C reaches every process of the terminal's group: the driver alone decides what it
    # means (stop everything, commit nothing half-done), so workers ignore it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def report(value: Any) -> None:
        conn.send(("progress", value))

    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        fn, arg = job
        try:
            reply = ("done", fn(arg, report))
        except BaseException as err:
            reply = ("error", _failure(err))
        conn.send(reply)


@dataclass
class _Worker:
    index: int
    process: mp.process.BaseProcess
    conn: Connection
    task: int | None = None


@dataclass
class LocalBackend:
    """``workers`` worker processes on this machine (0: one per core), started by
    :meth:`start` (forked: they inherit the compiled code) and stopped by :meth:`shutdown`."""

    workers: int = 0
    name: str = field(default="local", init=False)

    def __post_init__(self) -> None:
        self.workers = _workers(self.workers)
        self._pool: list[_Worker] = []
        self._next_task = 0

    def describe(self) -> str:
        return f"local process pool, {self.workers} workers"

    def start(self, jobs: int | None = None) -> None:
        """Start the worker processes (no more than ``jobs``, if given)."""
        if self._pool:
            return
        n = self.workers if jobs is None else max(1, min(self.workers, jobs))
        ctx = mp.get_context("fork") if hasattr(os, "fork") else mp.get_context()
        for i in range(n):
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker_main, args=(child,), daemon=True)
            p.start()
            child.close()
            self._pool.append(_Worker(i, p, parent))

    def free_slots(self) -> int:
        return sum(1 for w in self._pool if w.task is None and w.process.is_alive())

    def submit(self, fn: Job, arg: Any, *, worker: int | None = None) -> int:
        """Run ``fn(arg, report)`` on a free worker (``worker``, if it is free)."""
        idle = [w for w in self._pool if w.task is None and w.process.is_alive()]
        if not idle:
            raise RuntimeError("submit() with no free worker: check free_slots() first")
        w = next((x for x in idle if x.index == worker), idle[0])
        self._next_task += 1
        w.task = self._next_task
        w.conn.send((fn, arg))
        return w.task

    def poll(self, timeout: float) -> list[Event]:
        """Events of the jobs that moved within ``timeout`` seconds."""
        busy = [w for w in self._pool if w.task is not None]
        if not busy:
            return []
        handles: dict[Any, _Worker] = {}
        for w in busy:
            handles[w.conn] = w
            handles[w.process.sentinel] = w
        events: list[Event] = []
        for ready in wait(list(handles), timeout):
            w = handles[ready]
            if w.task is None:
                continue
            if ready is w.conn:
                try:
                    kind, value = w.conn.recv()
                except (EOFError, OSError):
                    continue  # its sentinel says why
                events.append(Event(kind, w.task, value, w.index))
                if kind != "progress":
                    w.task = None
            elif not w.process.is_alive():
                events.append(Event("died", w.task, _death(w.process), w.index))
                w.task = None
        return events

    def shutdown(self, *, kill: bool = False) -> None:
        """Stop the workers: after their jobs (``kill=False``), or at once."""
        for w in self._pool:
            if kill:
                w.process.terminate()
            else:
                with contextlib.suppress(OSError):  # a dead worker's pipe is closed
                    w.conn.send(None)
        for w in self._pool:
            w.process.join(_KILL_WAIT if kill else None)
            if w.process.is_alive():
                w.process.kill()
                w.process.join()
            w.conn.close()
        self._pool = []


def _death(p: mp.process.BaseProcess) -> str:
    code = p.exitcode
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"its worker process (pid {p.pid}) was killed by {name}"
    return f"its worker process (pid {p.pid}) exited with code {code}"


def _ray_call(fn: Job, arg: Any) -> Any:
    # No progress channel from a Ray task: None, so that a job that would send what must be
    # kept (an SB3 run's checkpoints and their episodes) keeps it in its result instead.
    return fn(arg, None)


_RAY_REACH_SECONDS = 10.0  # to open a TCP connection to RAY_ADDRESS before calling it unreachable
_RAY_AUTH_MODES = ("token", "disabled")  # what Ray's RAY_AUTH_MODE takes
_RAY_DOCS = "docs/cluster.md"


def _ray_token_source() -> str | None:
    """Where Ray would read this driver's token from, by Ray's own precedence, or None."""
    if os.environ.get("RAY_AUTH_TOKEN"):
        return "RAY_AUTH_TOKEN"
    path = os.environ.get("RAY_AUTH_TOKEN_PATH")
    if path:
        return f"RAY_AUTH_TOKEN_PATH={path}"
    default = os.path.expanduser("~/.ray/auth_token")
    return default if os.path.isfile(default) else None


def _check_ray_address(address: str) -> None:
    """Refuse an address that is not HOST:PORT (or ray://HOST:PORT), or that nothing answers at
    within _RAY_REACH_SECONDS: ray.init retries an unreachable address for minutes, silently."""
    target = address.removeprefix("ray://")
    host, _, port_text = target.rpartition(":")
    port = int(port_text) if port_text.isascii() and port_text.isdigit() else 0
    if not host or "/" in host or not 0 < port < 65536:
        raise ConfigError(
            f"RAY_ADDRESS={address!r} is not an address; use HOST:PORT (the head's port, 6379 "
            f"unless `ray start --head --port` says otherwise), ray://HOST:10001 (Ray Client), "
            f"'auto' (the cluster `ray start` runs on this machine) or leave it unset for a "
            f"local Ray instance ({_RAY_DOCS})"
        )
    import socket

    try:
        socket.create_connection((host.strip("[]"), port), timeout=_RAY_REACH_SECONDS).close()
    except OSError as err:
        raise ConfigError(
            f"no Ray cluster answers at RAY_ADDRESS={address!r} ({err or type(err).__name__}, "
            f"{_RAY_REACH_SECONDS:g} s): start its head (`ray start --head`), check the address "
            f"and that this machine may reach it, or unset RAY_ADDRESS for a local instance "
            f"({_RAY_DOCS})"
        ) from None


def _connect_ray(ray: Any, workers: int) -> None:
    """ray.init, with every way a connection fails as one ConfigError naming what to do, in
    bounded time. Without RAY_ADDRESS, a fresh local instance ("local"): ray.init() alone
    would join any cluster that `ray start` left running on this machine."""
    mode = os.environ.get("RAY_AUTH_MODE")
    if mode and mode not in _RAY_AUTH_MODES:
        raise ConfigError(
            f"RAY_AUTH_MODE={mode!r} is not allowed; use 'token' (Ray's default: every node and "
            f"this driver share one token) or 'disabled' (as the cluster was started) "
            f"({_RAY_DOCS})"
        )
    address = os.environ.get("RAY_ADDRESS", "")
    if address and address not in ("auto", "local"):
        _check_ray_address(address)
    kwargs: dict[str, Any] = (
        {"address": address} if address else {"address": "local", "num_cpus": _workers(workers)}
    )
    try:
        ray.init(ignore_reinit_error=True, log_to_driver=False, **kwargs)
    except ray.exceptions.AuthenticationError:
        source = _ray_token_source()
        which = (
            f"its token ({source}) is not the cluster's"
            if source
            else "this driver has no token (RAY_AUTH_TOKEN, RAY_AUTH_TOKEN_PATH, ~/.ray/auth_token)"
        )
        if address == "auto":  # Ray asks for the token before it looks for the cluster
            which += " (and if no cluster runs on this machine, start one with `ray start --head`)"
        raise ConfigError(
            f"the Ray cluster at RAY_ADDRESS={address!r} refused this driver: {which}. Copy the "
            f"head's token (`ray get-auth-token` there) to ~/.ray/auth_token here or point "
            f"RAY_AUTH_TOKEN_PATH at it; a cluster started with RAY_AUTH_MODE=disabled needs "
            f"RAY_AUTH_MODE=disabled here too ({_RAY_DOCS})"
        ) from None
    except ValueError as err:  # ray:// without Ray Client's grpcio, an address Ray rejects
        raise ConfigError(f"Ray refused RAY_ADDRESS={address!r}: {err} ({_RAY_DOCS})") from None
    except ConnectionError as err:  # 'auto' with no cluster on this machine, a lost head
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ConfigError(
            f"Ray found no cluster at RAY_ADDRESS={address!r} ({first}): start one with "
            f"`ray start --head`, or unset RAY_ADDRESS for a local instance ({_RAY_DOCS})"
        ) from None


class RayBackend:
    """Ray tasks on the cluster ``RAY_ADDRESS`` points at (or a local Ray instance)."""

    name = "ray"

    def __init__(self, workers: int = 0) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError(
                "backend='ray' needs Ray: pip install 'soda_bench[ray]' (or pip install ray)"
            ) from None
        self.ray = ray
        if not ray.is_initialized():
            _connect_ray(ray, workers)
        self.workers = workers
        # A task whose worker or node is lost is run again elsewhere, from the same batch
        # inputs, so its result is the one the lost attempt would have returned; an exception
        # the task raises is not retried (it would raise again).
        self._remote = ray.remote(max_retries=_RAY_RETRIES, retry_exceptions=False)(_ray_call)
        self._refs: dict[Any, int] = {}
        self._next_task = 0

    def describe(self) -> str:
        nodes = sum(1 for n in self.ray.nodes() if n.get("Alive"))
        return f"ray, {nodes} node(s), {self._cpus()} CPUs"

    def _cpus(self) -> int:
        return max(1, int(self.ray.cluster_resources().get("CPU", 1)))

    def start(self, jobs: int | None = None) -> None:
        pass

    def free_slots(self) -> int:
        return max(0, self._cpus() - len(self._refs))

    def submit(self, fn: Job, arg: Any, *, worker: int | None = None) -> int:
        self._next_task += 1
        self._refs[self._remote.remote(fn, arg)] = self._next_task
        return self._next_task

    def poll(self, timeout: float) -> list[Event]:
        if not self._refs:
            return []
        ready, _ = self.ray.wait(list(self._refs), num_returns=len(self._refs), timeout=timeout)
        events = []
        for ref in ready:
            task = self._refs.pop(ref)
            try:
                events.append(Event("done", task, self.ray.get(ref)))
            except self.ray.exceptions.RayTaskError as err:
                cause = err.cause if isinstance(err.cause, BaseException) else err
                events.append(Event("error", task, _failure(cause)))
            except self.ray.exceptions.RayError as err:  # a lost worker or node
                events.append(
                    Event("died", task, f"its Ray worker was lost ({type(err).__name__})")
                )
        return events

    def shutdown(self, *, kill: bool = False) -> None:
        if kill:
            for ref in self._refs:
                self.ray.cancel(ref, force=True)
        self._refs = {}


def get_backend(name: str, *, workers: int = 0) -> LocalBackend | RayBackend:
    if name == "local":
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(workers)
    raise ConfigError(f"backend={name!r} is not allowed; use 'local' or 'ray'")
