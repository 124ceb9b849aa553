"""``soda-bench explore``: how much of its maze a SODA run's first episodes cover.

Whether a learner finds the goal before it has learned anything depends on how far its first
episodes wander, which no episode row records. A SODA run is deterministic given its seed and
GNG, so its first episodes can be played again exactly: each run's first ``episodes`` episodes
are replayed here from its seed on its stored GNG, on an env that records the robot's path
(the reference learner: a recording env hands no compiled loop its world; the same episodes),
and every replayed episode is checked against the stored one (its steps, decisions, return and
success), so what is measured is the run's own path, not a look-alike's.

Per run: the share of the maze's reachable free area (``ScanEnv.coverage``'s 0.1 m bins) its
robot has visited after each of its first episodes, cumulative, and the first episode that
entered the goal region; beside it, the share the run's GNG walk covered (its scans are all
the GNG knows of the maze).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ...agents.checks import check_int
from ...agents.soda import LEARNERS
from ...envs.scan_env import ScanEnv
from ...errors import ConfigError, StoreError
from ..records.results import open_results
from ..records.runs import gng_prototypes, restored_agent

MAX_EPISODES = 100  # replayed with the reference learner: ~10 s a 10 000-step episode at most


def explore(
    results: str | Path | Sequence[str | Path],
    *,
    episodes: int = 5,
    agents: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The first ``episodes`` episodes of every SODA run in ``results`` (stores or published
    directories; ``agents``, if given, only theirs) replayed with their coverage."""
    episodes = check_int("episodes", episodes, lo=1, hi=MAX_EPISODES)
    dirs = [Path(results)] if isinstance(results, (str, Path)) else [Path(r) for r in results]
    if not dirs:
        raise ConfigError("explore needs at least one results directory")
    out: dict[str, Any] = {"episodes": episodes, "sources": []}
    for d in dirs:
        store, cfg = open_results(d)
        try:
            wanted = set(agents) if agents else None
            soda = [c for c in cfg.conditions if c in LEARNERS]
            if wanted is not None and not wanted & set(soda):
                raise ConfigError(
                    f"{d}: no SODA agent of {sorted(wanted)} here (its SODA agents: "
                    f"{', '.join(soda) or 'none'}); explore replays SODA's learners only"
                )
            gngs = json.loads(store.artifact("gngs.json") or b"{}")
            source: dict[str, Any] = {"results": str(d), "layout": cfg.layout, "runs": []}
            rows = store.conn.execute(
                "SELECT run_id, condition, gng_seed, run_seed FROM runs ORDER BY condition,"
                " gng_seed, run_index"
            ).fetchall()
            for run_id, condition, g, seed in rows:
                if condition not in soda or (wanted is not None and condition not in wanted):
                    continue
                stored = store.conn.execute(
                    "SELECT steps, decisions, return, success FROM episodes WHERE run_id = ?"
                    " AND episode < ? ORDER BY episode",
                    (run_id, episodes),
                ).fetchall()
                if len(stored) < episodes:
                    continue  # not played that far yet: nothing to check the replay against
                source["runs"].append(
                    _replay(store, cfg, run_id, condition, int(g), int(seed), stored, gngs)
                )
            out["sources"].append(source)
        finally:
            store.close()
    return out


def _replay(
    store: Any,
    cfg: Any,
    run_id: str,
    condition: str,
    g: int,
    seed: int,
    stored: list[tuple[Any, ...]],
    gngs: dict[str, Any],
) -> dict[str, Any]:
    name = f"gng-{g}.npz"
    agent = restored_agent(
        cfg,
        run_id=run_id,
        condition=condition,
        seed=seed,
        prototypes=gng_prototypes(store.artifact(name) or b"", name=name, store_path=store.path),
        checkpoint=None,
        track_coverage=True,
    )
    env = agent.env
    assert isinstance(env, ScanEnv)  # restored_agent's: the env that records the path
    coverage, entered = [], None
    for i, (steps, decisions, return_, success) in enumerate(stored):
        st, _ = agent.run_episode()
        if (st.steps, st.decisions, st.return_, int(st.success)) != (
            int(steps),
            int(decisions),
            float(return_),
            int(success),
        ):
            raise StoreError(
                store.path,
                f"run {run_id}: its episode {i} replayed from its seed is not the stored one "
                f"(steps {st.steps} against {steps}): the store was made by other code "
                "(its results version says which)",
            )
        c = env.coverage()
        coverage.append(c["coverage"])
        if entered is None and c["entered_goal"]:
            entered = i
    walk = gngs.get(str(g), {}).get("walk", {})
    return {
        "run_id": run_id,
        "coverage": coverage,
        "entered_goal_at": entered,
        "successes": sum(int(r[3]) for r in stored),
        "walk_coverage": walk.get("coverage"),
    }


def format_explore(r: dict[str, Any]) -> str:
    n = r["episodes"]
    lines = [
        f"Per run: the share of the maze's reachable free area its robot visited in its first "
        f"episodes (cumulative, after 1, 2, ... {n}), the first episode that entered the goal "
        "region, and the share its GNG's walk covered.",
    ]
    for s in r["sources"]:
        lines += [
            "",
            f"{s['results']} (layout {s['layout']})",
            "",
            f"| run | coverage after episodes 1..{n} | goal region entered | successes "
            "| GNG walk |",
            "|---|---|---|---:|---:|",
        ]
        for run in s["runs"]:
            cov = " ".join(f"{c:.0%}" for c in run["coverage"])
            at = run["entered_goal_at"]
            walk = run["walk_coverage"]
            lines.append(
                f"| {run['run_id']} | {cov} | {'—' if at is None else f'episode {at + 1}'} | "
                f"{run['successes']} | {'—' if walk is None else f'{walk:.0%}'} |"
            )
        if not s["runs"]:
            lines.append(f"| (no SODA run has played {n} episodes) | | | | |")
    return "\n".join(lines)
