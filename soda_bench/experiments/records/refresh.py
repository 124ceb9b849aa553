"""Bring what a published manifest records up to this soda_bench, its runs untouched
(``soda-bench export --refresh PUBLISHED [--results STORE]``).

Two records can fall behind the code that reads them, and neither changes an episode:

* **run keys**, after a release narrows what a run key covers (a learner's settings left out
  of the other agents' keys): the manifest's keys are recomputed from its own config
  (:func:`~.published.stale_run_keys`);
* **steps_spent** (what a run spent, its unfinished episodes included), which runs exported
  before the record lack. It is filled where the run's own data fix it: a SODA run plays whole
  episodes, so it spent its episodes' steps; a stable-baselines3 run on primitive actions
  stops at the first step of its ``n_envs`` robots at or past its budget (the recorder's rule,
  ``lineup/sb3.py``), so it spent the budget rounded up to ``n_envs``; any other run (an
  options agent's last option runs past the budget by its own length) only from ``--results``,
  a store whose run of that id is the published one episode for episode (every column but the
  wall time: :func:`~.check.compare`) and which records it.

The README, generated from the manifest and listed in no hash, is written again where this
soda_bench's text of it differs (a README written before the baselines' releases does not name
the release of its stable-baselines3 agents).

The config hash must already agree: a changed hash means other results, which no refresh
hides. The manifest keeps a record of each refresh (date, code, the old keys, the runs filled
and how).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ... import atomic
from ...agents.soda import LEARNERS
from ...errors import ConfigError, StoreError
from ..lineup.registry import bind, names_only
from .check import compare
from .published import MANIFEST, Manifest, _iso, describe, read_manifest, stale_run_keys
from .results import open_results
from .store import DirectoryLock, code_version


@dataclass
class Refreshed:
    path: Path
    run_keys: dict[str, tuple[str, str]] = field(default_factory=dict)  # agent -> (old, new)
    steps_spent: dict[str, str] = field(default_factory=dict)  # run id -> how it was found
    unknown: list[str] = field(default_factory=list)  # runs still without steps_spent
    readme: bool = False  # the README was rewritten: this soda_bench's text of the manifest

    @property
    def changed(self) -> bool:
        """Whether the manifest was rewritten."""
        return bool(self.run_keys or self.steps_spent)


def _from_own_data(m: Manifest, r: dict[str, Any]) -> tuple[int, str] | None:
    """A run's steps_spent from what the manifest holds, and how; None where it does not
    fix it."""
    cfg = m.config
    if r["condition"] in LEARNERS:
        return int(r["primitive_steps"]), "its episodes' steps (a SODA run plays whole episodes)"
    if r.get("outcome") is not None or not cfg.budget_steps:
        return None
    try:
        entry = bind(
            r["condition"],
            layout=cfg.layout,
            hyperparameters=cfg.hyperparams.get(r["condition"]),
            baselines_release=cfg.baselines_release,
        )
    except ConfigError:  # a plugin that is not installed here: its rule is not known
        return None
    if entry.kind != "sb3" or entry.space == "options":
        return None
    n = int((entry.hyperparameters or {}).get("n_envs", 1))
    spent = math.ceil(cfg.budget_steps / n) * n
    # Its finished episodes are within what it spent, and each robot's unfinished episode is
    # shorter than the step limit: a run that does not fit was not stopped by the budget.
    if not 0 <= spent - int(r["primitive_steps"]) < n * cfg.max_episode_steps:
        return None
    return spent, f"its budget, {cfg.budget_steps:,} steps, on {n} robot(s)"


def _from_store(results: Path, to: Path, wanted: set[str]) -> dict[str, int]:
    """steps_spent of the runs in ``wanted`` that the store ``results`` holds finished, equal
    to the published ones episode for episode, and records."""
    same = compare(results, to)
    store, _ = open_results(results)
    with store:
        recorded = {
            r["run_id"]: r.get("steps_spent")
            for r in store.runs()
            if r["finished"] is not None and r["run_id"] in wanted
        }
    return {
        run_id: int(spent)
        for run_id, spent in recorded.items()
        if spent is not None and run_id not in same.differ and run_id not in same.missing
    }


def refresh(to: str | Path, *, results: str | Path | None = None) -> Refreshed:
    """Refresh the manifest of the published directory ``to`` (see the module docstring);
    nothing is written when nothing changes."""
    to = Path(to)
    out = Refreshed(to)
    with DirectoryLock(to):
        manifest = read_manifest(to)
        with names_only():
            config_hash = manifest.config.config_hash()
        if config_hash != manifest.data["config_hash"]:
            raise StoreError(
                to,
                f"its config hashes to {config_hash}, not the {manifest.data['config_hash']} "
                "it records: its runs are not this soda_bench's runs of that config, and a "
                "refresh rewrites only records (publish the runs again under another name)",
            )
        data = manifest.data
        out.run_keys = stale_run_keys(manifest)
        lacking = {k: r for k, r in data["runs"].items() if r.get("steps_spent") is None}
        filled: dict[str, int] = {}
        for run_id, r in sorted(lacking.items()):
            found = _from_own_data(manifest, r)
            if found is not None:
                filled[run_id], out.steps_spent[run_id] = found
        rest = set(lacking) - set(filled)
        if rest and results is not None:
            for run_id, spent in _from_store(Path(results), to, rest).items():
                filled[run_id] = spent
                out.steps_spent[run_id] = f"the store {results}, its run equal episode for episode"
        out.unknown = sorted(set(lacking) - set(filled))
        if out.changed:
            data["run_keys"] = {
                c: out.run_keys.get(c, (k, k))[1] for c, k in data["run_keys"].items()
            }
            for run_id, spent in filled.items():
                data["runs"][run_id]["steps_spent"] = spent
            record: dict[str, Any] = {"date": _iso(time.time()), "code": code_version()}
            if out.run_keys:
                record["old_run_keys"] = {c: old for c, (old, _new) in out.run_keys.items()}
            if out.steps_spent:
                record["steps_spent_filled"] = dict(out.steps_spent)
            data.setdefault("refreshes", []).append(record)
            atomic.write_text(to / MANIFEST, json.dumps(data, indent=1, sort_keys=False) + "\n")
        # The README is generated from the manifest and listed in no hash: what export writes
        # now (a README written before the baselines' releases does not name its release).
        readme = describe(data, manifest.config)
        old = to / "README.md"
        if old.is_symlink() or not old.is_file() or old.read_text(encoding="utf-8") != readme:
            atomic.write_text(old, readme)
            out.readme = True
    return out


def format_refresh(r: Refreshed) -> str:
    lines = [
        f"{r.path}: {agent}'s run key {old} -> {new}" for agent, (old, new) in r.run_keys.items()
    ]
    lines += [
        f"{r.path}: {run_id}: steps_spent from {how}" for run_id, how in r.steps_spent.items()
    ]
    if r.unknown:
        shown = ", ".join(r.unknown[:6]) + (", ..." if len(r.unknown) > 6 else "")
        lines.append(
            f"{r.path}: {len(r.unknown)} run(s) still without steps_spent ({shown}): their data "
            "do not fix it; --results STORE, a store whose runs of those ids are the published "
            "ones and record it, can"
        )
    lines.append(f"{r.path}: {'manifest rewritten' if r.changed else 'its records are current'}")
    if r.readme:
        lines.append(f"{r.path}: README.md rewritten (this soda_bench's text of its manifest)")
    return "\n".join(lines)
