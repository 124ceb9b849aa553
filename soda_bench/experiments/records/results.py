"""Results opened for reading: a results store's directory, or a published directory read
into a store in memory (:mod:`.published`). ``report``, ``plot``, ``compare`` and ``project``
all open what they read here, so each reads both alike."""

from __future__ import annotations

from pathlib import Path

from ...errors import StoreError
from ..design.config import ExperimentConfig, config_from_json
from ..lineup.registry import names_only
from .published import is_published
from .published import load as load_published
from .runs import DB_NAME
from .store import Store


def open_results(results: str | Path) -> tuple[Store, ExperimentConfig]:
    """The store of a results directory (or a published directory, read into a store in
    memory) and its experiment config, or a StoreError that names the file and what is wrong
    with it."""
    if is_published(results):
        return load_published(results)
    db = Path(results) / DB_NAME
    store = Store(db, create=False)
    try:
        text = store.meta("config")
        if text is None:
            raise StoreError(db, "has no experiment config: not a soda_bench results store")
        try:
            with names_only():  # reading needs no plugin installed
                cfg = config_from_json(text)
        except (ValueError, TypeError) as err:
            raise StoreError(
                db, f"its stored experiment config is damaged ({err}); `soda-bench check`"
            ) from None
        _refuse_missing_episodes(store)
    except BaseException:
        store.close()
        raise
    return store, cfg


def _refuse_missing_episodes(store: Store) -> None:
    """Runs whose committed count their episode rows do not match: reporting them as they
    are would show lost data as a result (a run fewer, or shorter)."""
    bad = store.conn.execute(
        "SELECT r.run_id FROM runs r LEFT JOIN"
        " (SELECT run_id, COUNT(*) AS n FROM episodes GROUP BY run_id) e"
        " ON e.run_id = r.run_id WHERE COALESCE(e.n, 0) != r.episodes_done"
        " OR (r.finished IS NOT NULL AND r.episodes_target > 0 AND COALESCE(e.n, 0) = 0)"
        " ORDER BY r.run_id"
    ).fetchall()
    if bad:
        ids = [r[0] for r in bad]
        raise StoreError(
            store.path,
            f"{len(ids)} run(s) miss committed episode rows ({', '.join(ids[:5])}"
            f"{', ...' if len(ids) > 5 else ''}); `soda-bench check --results "
            f"{store.path.parent}` says more, `--repair` resets them so that they are redone",
        )
