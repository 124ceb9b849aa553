"""How soda_bench compiles: the one decorator every numba function of the package is made
with (:func:`compiled`), and numba's on-disk cache, one directory per version of the compiled
sources.

**No reference counting in the kernels.** numba's runtime counts references to every array a
compiled function binds (arguments, views, tuple members) with atomic increments and
decrements, and its pruning pass does not remove the pairs around a call to another compiled
function (numba issue #2345). The agents' loops pass the world (a tuple of arrays), the
robot's buffers and the pose cache through a chain of such calls every primitive step: on the
paper design's A1 workload 56% of the time was in ``NRT_incref``/``NRT_decref`` (a perf
profile, 2026-12-24), and A1 took 1.66 µs a step against 0.67 without them. So a kernel is
compiled with the runtime off (numba's ``_nrt=False``): it may read, write and slice the arrays
it is handed, never allocate one, and never return one (its caller would own a reference that
was never taken). A function that allocates says so (``allocates=True``: the runtime on, for it
alone); numba compiles a callee that does not say either way with its caller's setting, so every
function says. The arithmetic is the same either way: the same bits, the same episodes.

``numba.njit(cache=True)`` checks only the source file of the function it caches, so a cached
function that inlined a function of another file (the agent loops inline the world's step)
would keep the old machine code after that other file changed. Keying the whole cache
directory by a hash of every compiled source file rules that out: any change to any of them
starts a fresh directory (and compiles once, about 15-30 s).

The directory is ``$NUMBA_CACHE_DIR/soda_bench-<hash>`` when ``NUMBA_CACHE_DIR`` is set, else
``$SODA_BENCH_CACHE/numba/<hash>`` (default ``~/.cache/soda_bench``). numba's setting is
process-wide, so other numba code in the same process caches there too (harmlessly).

Each version leaves 10-30 MB behind, so the directories of other versions are pruned: the
:data:`KEEP` most recently used stay, and so does any used within :data:`MAX_IDLE_S` (another
checkout or install may still run it).
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba

_PKG = Path(__file__).resolve().parent
# Every module with numba-compiled functions (a test checks that none is missing).
COMPILED_SOURCES = (
    "world.py",
    "noise.py",
    "measure/verify.py",
    "measure/challenge_parts.py",
    "agents/fast.py",
    "agents/fast_climb.py",
    "agents/features.py",
    "agents/gng.py",
    "agents/rng.py",
    "agents/walk.py",
    "envs/core.py",
    "envs/vector_env.py",
    "envs/physics_vector_env.py",
    "a0_optimum.py",
    "jit.py",  # the decorator's flags: numba's cache key does not include them
)


def compiled(*, allocates: bool = False, inline: bool = False, **options: Any) -> Callable:
    """The numba decorator of a soda_bench function: cached on disk, the GIL released, the
    runtime (reference counting) off unless it ``allocates``; ``inline=True`` inlines it into
    its callers at numba's IR level (it then compiles as part of each caller, with the
    caller's setting). ``options`` go to ``numba.njit`` as they are (``error_model``)."""
    if inline:
        if allocates:
            raise ValueError(
                "allocates=True with inline=True is not allowed: an inlined function compiles "
                "with its caller's runtime setting; give the caller allocates=True"
            )
        return numba.njit(cache=True, nogil=True, inline="always", **options)
    # ``_nrt`` is numba's own (private) switch for its runtime; the stubs do not list it.
    return numba.njit(cache=True, nogil=True, _nrt=allocates, **options)  # type: ignore[call-overload]


KEEP = 4  # cache directories of other versions kept, the most recently used
MAX_IDLE_S = 7 * 86400.0  # others are removed once unused this long


def sources_digest() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for name in COMPILED_SOURCES:
        h.update(name.encode())
        h.update((_PKG / name).read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    digest = sources_digest()
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user) / f"soda_bench-{digest}"
    base = os.environ.get("SODA_BENCH_CACHE") or Path.home() / ".cache" / "soda_bench"
    return Path(base) / "numba" / digest


def prune(
    current: Path, *, keep: int = KEEP, max_idle_s: float = MAX_IDLE_S, now: float | None = None
) -> list[Path]:
    """Remove the cache directories of other source versions beside ``current`` (named as
    :func:`cache_dir` names ``current``: nothing else is touched) that are neither among the
    ``keep`` most recently used nor used within ``max_idle_s``; return those removed."""
    now = time.time() if now is None else now
    prefix = "soda_bench-" if current.name.startswith("soda_bench-") else ""
    named = re.compile(re.escape(prefix) + "[0-9a-f]{16}")
    try:
        others = [
            p
            for p in current.parent.iterdir()
            if p != current and p.is_dir() and named.fullmatch(p.name)
        ]
        others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        stale = [p for p in others[keep:] if now - p.stat().st_mtime > max_idle_s]
    except OSError:  # a directory removed meanwhile, or one we may not read: prune next time
        return []
    for p in stale:
        shutil.rmtree(p, ignore_errors=True)  # another process may prune it at the same time
    return stale


def configure() -> None:
    """Point numba's cache at :func:`cache_dir` and mark it used (pruning other versions');
    call before any compiled module is imported."""
    path = cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
        os.utime(path)
    except OSError:  # numba says so itself if it cannot cache there
        pass
    else:
        prune(path)
    # numba.config sets its options at import (from the environment), undeclared to mypy.
    numba.config.CACHE_DIR = str(path)  # type: ignore[attr-defined]
