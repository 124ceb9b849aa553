"""Where agent runs execute: a local process pool (default) or a Ray cluster.

Both run the same :func:`~soda_bench.experiments.runs.run_spec` on the same specs, and
each run is seeded on its own, so results do not depend on the backend or the worker count.
Progress is read from the store, which the workers write.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from .store import Store

_POLL = 0.5  # s between progress reads


def _workers(n: int) -> int:
    return n if n > 0 else (os.cpu_count() or 1)


class _Progress:
    """Overall and per-run progress with episodes/s and the time left, from the store."""

    def __init__(self, store: Store, run_ids: list[str], enabled: bool) -> None:
        from tqdm.auto import tqdm

        self.store, self.run_ids = store, set(run_ids)
        rows = store.progress()
        self.total = sum(t for _, _, t, _ in rows)  # SB3 runs (target 0) count when they end
        self.start_done = sum(_done(d, t, f) for _, d, t, f in rows)
        self.t0 = time.perf_counter()
        cfg = store.config_json() or {}
        self.budget = int(cfg.get("budget_steps", 0))
        self.bar = tqdm(
            total=self.total,
            initial=self.start_done,
            unit="ep",
            disable=not enabled,
            desc="episodes",
            dynamic_ncols=True,
        )

    def update(self) -> None:
        rows = self.store.progress()
        done = sum(_done(d, t, f) for _, d, t, f in rows)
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
        self.bar.set_postfix_str(
            f"{rate:.1f} ep/s, ~{_fmt_time(left)} left | "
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


class LocalBackend:
    """A process pool on this machine (``workers`` processes; 0 = one per core)."""

    name = "local"

    def __init__(self, workers: int = 0) -> None:
        self.workers = _workers(workers)

    def describe(self) -> str:
        return f"local process pool, {self.workers} workers"

    def map(self, fn: Callable[[Any], Any], items: list[Any]) -> list[Any]:
        if self.workers == 1 or len(items) == 1:
            return [fn(i) for i in items]
        with ProcessPoolExecutor(max_workers=min(self.workers, len(items))) as pool:
            return list(pool.map(fn, items))

    def run_agents(self, specs: list[Any], *, store: Store, progress: bool) -> None:
        from .runs import run_spec

        bar = _Progress(store, [s.run_id for s in specs], progress)
        try:
            with ProcessPoolExecutor(max_workers=min(self.workers, len(specs))) as pool:
                futures = {pool.submit(run_spec, s) for s in specs}
                while futures:
                    finished, futures = wait(futures, timeout=_POLL, return_when=FIRST_COMPLETED)
                    for f in finished:
                        f.result()  # re-raise a worker's error here
                    bar.update()
        finally:
            bar.close()


class RayBackend:
    """Ray tasks on the cluster ``RAY_ADDRESS`` points at (or a local Ray instance).

    The results directory must be on storage every node can reach (the workers write the
    SQLite store directly and read the GNGs from it), e.g. a shared NFS path.
    """

    name = "ray"

    def __init__(self, workers: int = 0) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError(
                "backend='ray' needs Ray: pip install 'soda_bench[ray]' (or pip install ray)"
            ) from None
        self.ray = ray
        if not ray.is_initialized():
            address = os.environ.get("RAY_ADDRESS")
            kwargs: dict[str, Any] = (
                {"address": address} if address else {"num_cpus": _workers(workers)}
            )
            ray.init(ignore_reinit_error=True, log_to_driver=False, **kwargs)
        self.workers = workers

    def describe(self) -> str:
        return f"ray, {int(self.ray.cluster_resources().get('CPU', 0))} CPUs"

    def map(self, fn: Callable[[Any], Any], items: list[Any]) -> list[Any]:
        remote = self.ray.remote(fn)
        return self.ray.get([remote.remote(i) for i in items])

    def run_agents(self, specs: list[Any], *, store: Store, progress: bool) -> None:
        from .runs import run_spec

        remote = self.ray.remote(run_spec)
        pending = [remote.remote(s) for s in specs]
        bar = _Progress(store, [s.run_id for s in specs], progress)
        try:
            while pending:
                ready, pending = self.ray.wait(pending, timeout=_POLL)
                self.ray.get(ready)  # re-raise a task's error here
                bar.update()
        finally:
            bar.close()


def get_backend(name: str, *, workers: int = 0) -> LocalBackend | RayBackend:
    if name == "local":
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(workers)
    raise ValueError(f"backend={name!r} is not allowed; use 'local' or 'ray'")
