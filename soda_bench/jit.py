"""numba's on-disk cache for soda_bench: one directory per version of the compiled sources.

``numba.njit(cache=True)`` checks only the source file of the function it caches, so a cached
function that inlined a function of another file (the agent loops inline the world's step)
would keep the old machine code after that other file changed. Keying the whole cache
directory by a hash of every compiled source file rules that out: any change to any of them
starts a fresh directory (and compiles once, about 15-30 s).

The directory is ``$NUMBA_CACHE_DIR/soda_bench-<hash>`` when ``NUMBA_CACHE_DIR`` is set, else
``$SODA_BENCH_CACHE/numba/<hash>`` (default ``~/.cache/soda_bench``). numba's setting is
process-wide, so other numba code in the same process caches there too (harmlessly).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_PKG = Path(__file__).resolve().parent
# Every module with numba-compiled functions (a test checks that none is missing).
COMPILED_SOURCES = (
    "world.py",
    "verify.py",
    "agents/fast.py",
    "agents/features.py",
    "agents/gng.py",
    "agents/rng.py",
    "agents/walk.py",
    "envs/core.py",
    "envs/vector_env.py",
    "policies.py",
)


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


def configure() -> None:
    """Point numba's cache at :func:`cache_dir`; call before any compiled module is imported."""
    numba.config.CACHE_DIR = str(cache_dir())
