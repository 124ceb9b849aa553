"""A tiny experiment config and readers of its store, shared by the experiment tests."""

import sqlite3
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
