"""Every run accounted for: what ``compare``, ``report``, ``plot`` and ``check`` say of each
agent and run before any statistic, so that no run is missing without a word.

A run is *finished*, *in progress* (episodes committed, not finished) or *not started*. It
spent some primitive steps of its budget (recorded by the run; for a SODA run of an older
store, the sum of its episodes, which are all it played) and may be *marked*: it spent less
than its budget (it stopped early, or never stepped), or it broke the protocol
(:data:`~.agent_env.OUTCOMES`). Statistics are taken over finished runs with at least one
episode; everything else is named here.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from ..design.config import ExperimentConfig
from ..lineup.agent_env import OUTCOMES
from .store import Store


@dataclass(frozen=True)
class RunRecord:
    run_id: str
    condition: str
    gng_seed: int
    run_index: int
    finished: bool
    episodes: int
    steps_spent: int | None  # None: not recorded (an SB3 or plugin run of an older store)
    budget: int  # the config's budget_steps (0: none)
    outcome: str | None

    @property
    def status(self) -> str:
        if self.finished:
            return "finished"
        return "in progress" if self.episodes else "not started"

    @property
    def under_budget(self) -> bool:
        return (
            self.finished
            and self.budget > 0
            and self.steps_spent is not None
            and self.steps_spent < self.budget
        )

    @property
    def scored(self) -> bool:
        """Whether the run counts in the statistics: finished, with an episode."""
        return self.finished and self.episodes > 0

    def marks(self) -> list[str]:
        out = []
        if self.outcome is not None:
            out.append(OUTCOMES.get(self.outcome, self.outcome))
        if self.under_budget:
            out.append(f"spent {self.steps_spent:,} of its {self.budget:,} primitive steps")
        if self.finished and self.episodes == 0:
            out.append("finished no episode")
        return out


def run_records(store: Store, cfg: ExperimentConfig) -> list[RunRecord]:
    """Every run the store registers for ``cfg``'s agents, in (agent, GNG, run) order."""
    episode_steps = dict(
        store.conn.execute("SELECT run_id, SUM(steps) FROM episodes GROUP BY run_id").fetchall()
    )
    out = []
    for r in store.runs():
        if r["condition"] not in cfg.conditions:  # not this experiment's (check names it)
            continue
        spent = r["steps_spent"]
        if spent is None and r["episodes_target"] > 0:  # SODA: its episodes are all it played
            spent = int(episode_steps.get(r["run_id"]) or 0)
        if r["finished"] is None:  # a one-batch run's progress so far, past its checkpoint
            live = store.steps_done(r["run_id"])
            if live is not None:
                spent = max(int(spent or 0), live)
        out.append(
            RunRecord(
                r["run_id"],
                r["condition"],
                int(r["gng_seed"]),
                int(r["run_index"]),
                r["finished"] is not None,
                int(r["episodes_done"]),
                None if spent is None else int(spent),
                cfg.budget_steps,
                r["outcome"],
            )
        )
    order = {c: k for k, c in enumerate(cfg.conditions)}
    return sorted(out, key=lambda x: (order.get(x.condition, len(order)), x.gng_seed, x.run_index))


def compact_ids(records: Iterable[RunRecord]) -> str:
    """Runs named compactly: ``g0 r0-11, g1 r0-11`` (GNG seed, run indices)."""
    by_gng: dict[int, list[int]] = {}
    for r in records:
        by_gng.setdefault(r.gng_seed, []).append(r.run_index)
    parts = []
    for g, idx in sorted(by_gng.items()):
        idx = sorted(idx)
        spans, start = [], idx[0]
        for a, b in zip(idx, [*idx[1:], None], strict=True):
            if b != a + 1:
                spans.append(f"{start}" if start == a else f"{start}-{a}")
                if b is not None:
                    start = b
        parts.append(f"g{g} r{','.join(spans)}")
    return ", ".join(parts)


def experiment_line(records: list[RunRecord]) -> str:
    """The experiment's state, for the top of what is printed."""
    done = sum(r.finished for r in records)
    if records and done == len(records):
        return f"Experiment complete: all {len(records)} runs finished."
    going = sum(r.status == "in progress" for r in records)
    return (
        f"UNFINISHED EXPERIMENT: {done} of {len(records)} runs finished, {going} in progress, "
        f"{len(records) - done - going} not started"
    )


FINISHED_ONLY = "Statistics are of finished runs only."


def agent_lines(records: list[RunRecord], conditions: Iterable[str]) -> list[str]:
    """One line per agent (every agent of the experiment, with runs or not), then a line for
    each marked run."""
    lines = []
    for agent in conditions:
        rs = [r for r in records if r.condition == agent]
        if not rs:
            lines.append(f"  {agent}: no runs registered")
            continue
        fin = [r for r in rs if r.finished]
        parts = [f"{len(fin)} of {len(rs)} runs finished"]
        if fin:
            eps = sum(r.episodes for r in fin)
            parts.append(f"{eps:,} episodes")
            known = [r.steps_spent for r in fin if r.steps_spent is not None]
            if known:
                spent = f"{sum(known) / len(known):,.0f} primitive steps a run"
                if rs[0].budget:
                    spent += f" (budget {rs[0].budget:,})"
                if len(known) < len(fin):
                    spent += f", {len(fin) - len(known)} not recorded"
                parts.append(spent)
        going = [r for r in rs if r.status == "in progress"]
        waiting = [r for r in rs if r.status == "not started"]
        if going:
            parts.append(f"in progress: {compact_ids(going)}")
        if waiting:
            parts.append(f"not started: {compact_ids(waiting)}")
        if not any(r.scored for r in rs):
            parts.append("NO EPISODES to score")
        lines.append(f"  {agent}: " + "; ".join(parts))
        for r in rs:
            for m in r.marks():
                lines.append(f"    marked {r.run_id}: {m}")
    return lines


def summarise(store: Store, cfg: ExperimentConfig) -> dict[str, Any]:
    """The records and the printed lines, for callers that want both."""
    records = run_records(store, cfg)
    return {
        "records": records,
        "experiment": experiment_line(records),
        "agents": agent_lines(records, cfg.conditions),
    }
