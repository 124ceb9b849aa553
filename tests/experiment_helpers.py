"""A tiny experiment config and readers of its store, shared by the experiment tests."""

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from soda_bench.errors import SodaBenchError
from soda_bench.experiments.design.config import PRESETS, with_overrides
from soda_bench.experiments.records.runs import DB_NAME
from soda_bench.experiments.records.store import Store

TINY = {
    "name": "tiny",
    "n_gngs": 1,
    "gng_steps": 3000,
    "runs_per_gng": 2,
    "episodes": 6,
    "max_episode_steps": 300,
    "checkpoint_every": 2,
    "video_frames": 8,
}


def tiny(**kw):
    return with_overrides(PRESETS["smoke"], {**TINY, **kw})


def rows(out):
    with Store(Path(out) / DB_NAME) as s:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in s.episodes()]


def episodes_in(db):
    """Episodes committed to the store ``db`` so far (0 while it is not there, or busy)."""
    if not Path(db).exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=5) as c:
            return c.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    except sqlite3.Error:
        return 0


def kill_and_resume(out, cache, sets, *, after: int, workers: int = 2) -> None:
    """``reproduce --preset smoke`` with ``sets`` into ``out`` in a subprocess, killed with
    SIGKILL once ``after`` episodes are committed, then the same command again to the end."""
    args = [sys.executable, "-m", "soda_bench.cli", "reproduce", "--preset", "smoke"]
    args += ["--out", str(out), "--cache", str(cache), "--quiet", "--workers", str(workers)]
    args += [f"--set={k}={v}" for k, v in sets.items() if k != "name"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parent.parent)}
    proc = subprocess.Popen(
        args, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if episodes_in(Path(out) / DB_NAME) >= after:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished (or failed) before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    again = subprocess.run(args, env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr[-2000:]


def expect(error: type, call, *needles: str) -> str:
    """``call()`` raises ``error`` (a project error) with a one-line message containing every
    needle; the message, for more checks."""
    with pytest.raises(SodaBenchError) as info:
        call()
    err = info.value
    assert isinstance(err, error), f"{type(err).__name__}: {err}"
    msg = str(err)
    assert "\n" not in msg, msg
    for needle in needles:
        assert needle in msg, f"{needle!r} not in {msg!r}"
    return msg
