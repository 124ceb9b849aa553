"""The paper's experiment checked point by point (``soda-bench paper``): every number that
``docs/paper.md`` quotes, from a results store or a published directory alone.

The unit is the run (one agent, one seed); "± s.e." is one standard error of the mean across
runs, as the paper's Figure 5 draws it. A run *learned* when its success rate first held at
0.9 over 25 consecutive episodes (:mod:`.learning`, the criterion ``compare`` uses).
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ... import atomic
from ..design.config import ExperimentConfig
from ..records.published import reader_output
from ..records.results import open_results
from ..records.store import Store
from .figures import moving_average
from .learning import LEVEL, WINDOW, learned_at
from .report import _episodes_by_run, final_block, plot_solution, replay_episode

BLOCK = 100  # episodes per window in the A1-over-A0 check and the completion curve
EARLY = 2000  # the first episodes in which A1's lead is checked window by window


def _se(a: np.ndarray) -> float:
    return float(a.std(ddof=1) / np.sqrt(len(a))) if len(a) > 1 else 0.0


def _runs(store: Store, condition: str) -> dict[str, np.ndarray]:
    """Per run: (episodes, 4) arrays of success, steps, decisions, return."""
    return _episodes_by_run(store, condition, "success, steps, decisions, return")


def _rectangular(runs: dict[str, np.ndarray], column: int) -> np.ndarray:
    n = min(len(a) for a in runs.values())
    return np.stack([a[:n, column] for a in runs.values()])


def _first(mean: np.ndarray, level: float) -> int | None:
    hits = np.flatnonzero(mean >= level)
    return int(hits[0]) + 1 if len(hits) else None


def condition_numbers(runs: dict[str, np.ndarray]) -> dict[str, Any]:
    """Completion over time, final completion, and who learned, for one condition's runs."""
    success = _rectangular(runs, 0)
    curve = np.stack([moving_average(r, BLOCK) for r in success]).mean(0)
    finals = np.array([a[-final_block(len(a)) :, 0].mean() for a in runs.values()])
    learned = {
        run_id: learned_at(a[:, 1], a[:, 0], window=WINDOW, level=LEVEL)
        for run_id, a in runs.items()
    }
    episodes_to_learn = {}
    for run_id, a in runs.items():
        if learned[run_id] is not None:
            rate = np.convolve(a[:, 0], np.ones(WINDOW), mode="valid") / WINDOW
            episodes_to_learn[run_id] = int(np.flatnonzero(rate >= LEVEL - 1e-12)[0]) + WINDOW
    return {
        "runs": len(runs),
        "episodes": int(success.shape[1]),
        "first_episode_50": _first(curve, 0.5),
        "first_episode_90": _first(curve, 0.9),
        "final_mean": float(finals.mean()),
        "final_se": _se(finals),
        "finals": finals.tolist(),
        "learned": sum(v is not None for v in learned.values()),
        "episodes_to_learn": episodes_to_learn,
        "curve": curve,
    }


def _by_gng(values: np.ndarray, run_ids: list[str], gng_of: Mapping[str, Any]) -> dict[Any, float]:
    """Each GNG's mean of its runs' ``values`` (a run not in ``gng_of`` is its own group)."""
    gngs = np.array([gng_of.get(r, r) for r in run_ids], dtype=object)
    return {g: float(values[gngs == g].mean()) for g in dict.fromkeys(gngs)}


def lead_by_window(
    a1: dict[str, np.ndarray],
    a0: dict[str, np.ndarray],
    gng_of: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """For each 100-episode window of the first 2000 episodes: A1's and A0's mean completion
    (each run's mean over the window, then mean and s.e. over runs) and whether A1 - 1 s.e.
    lies above A0 + 1 s.e.; and the same with the GNG as the unit (each GNG's mean of its
    runs, then mean and s.e. over GNGs), and A1 - A0 paired by GNG (mean ± s.e. of the GNGs'
    differences) with whether it lies above 0 beyond 1 s.e. Runs that share a GNG are not
    independent: the GNG-level errors are the honest ones. ``gng_of``: each run's GNG seed
    (the store's runs table); a run it does not name is its own group."""
    gng_of = gng_of or {}
    s1, s0 = _rectangular(a1, 0), _rectangular(a0, 0)
    ids1, ids0 = list(a1), list(a0)
    n = min(EARLY, s1.shape[1], s0.shape[1])
    out = []
    for lo in range(0, n - n % BLOCK, BLOCK):
        w1, w0 = s1[:, lo : lo + BLOCK].mean(1), s0[:, lo : lo + BLOCK].mean(1)
        m1, e1, m0, e0 = float(w1.mean()), _se(w1), float(w0.mean()), _se(w0)
        g1, g0 = _by_gng(w1, ids1, gng_of), _by_gng(w0, ids0, gng_of)
        shared = sorted(set(g1) & set(g0))
        v1, v0 = np.array([g1[g] for g in shared]), np.array([g0[g] for g in shared])
        d = v1 - v0
        out.append(
            {
                "episodes": (lo + 1, lo + BLOCK),
                "A1": (m1, e1),
                "A0": (m0, e0),
                "above": m1 - e1 > m0 + e0,
                "A1_gng": (float(v1.mean()), _se(v1)),
                "A0_gng": (float(v0.mean()), _se(v0)),
                "above_gng": float(v1.mean()) - _se(v1) > float(v0.mean()) + _se(v0),
                "paired_gng": (float(d.mean()), _se(d)),
                "paired_above": float(d.mean()) - _se(d) > 0.0,
                "gngs": len(shared),
            }
        )
    return out


def solutions(runs: dict[str, np.ndarray], learned: dict[str, int]) -> dict[str, Any]:
    """Decisions and primitive steps of the successful episodes in the last 10% of the runs
    that learned: over all such episodes, and each run's median."""
    decisions, steps, per_run = [], [], []
    for run_id in learned:
        a = runs[run_id]
        tail = a[-final_block(len(a)) :]
        ok = tail[tail[:, 0] == 1]
        if len(ok):
            decisions += ok[:, 2].tolist()
            steps += ok[:, 1].tolist()
            per_run.append((run_id, float(np.median(ok[:, 2])), float(np.median(ok[:, 1]))))
    if not decisions:
        return {"episodes": 0}
    d, s = np.array(decisions), np.array(steps)
    q = lambda x: [float(v) for v in np.percentile(x, [0, 25, 50, 75, 100])]  # noqa: E731
    return {
        "episodes": len(d),
        "runs": len(per_run),
        "decisions": q(d),
        "steps": q(s),
        "per_run": per_run,
    }


MAX_PERIOD = 10  # the longest cycle of episodes looked for in a run's last 10%


def cycle_period(tail: np.ndarray) -> int | None:
    """The shortest period p <= MAX_PERIOD with which a run's episodes (rows of success,
    steps, decisions) repeat exactly over ``tail``, or None. The world and a greedy learner
    are deterministic, so a run whose choices have stopped changing repeats one episode, or a
    few in turn, for ever."""
    key = tail[:, :3]
    for p in range(1, min(MAX_PERIOD, len(key) - 1) + 1):
        if np.array_equal(key[p:], key[:-p]):
            return p
    return None


def endings(runs: dict[str, np.ndarray], finals: dict[str, float]) -> dict[str, Any]:
    """How the runs that end below 0.9 end: per run its final completion and the period of
    the exact cycle its last 10% of episodes repeat (None: no cycle of at most MAX_PERIOD)."""
    short = {}
    for run_id, a in runs.items():
        if finals[run_id] < LEVEL:
            tail = a[-final_block(len(a)) :]
            period = cycle_period(tail)
            short[run_id] = {
                "final": finals[run_id],
                "period": period,
                # of the cycle's episodes, how many complete the task
                "completing": None if period is None else int(tail[-period:, 0].sum()),
            }
    periods = [v["period"] for v in short.values() if v["period"] is not None]
    return {
        "short_of_level": len(short),
        "in_a_cycle": len(periods),
        "by_period": {p: periods.count(p) for p in sorted(set(periods))},
        "cycle_never_completing": sum(v["completing"] == 0 for v in short.values()),
        "runs": short,
    }


def gng_table(store: Store, cfg: ExperimentConfig, by_condition: dict[str, dict]) -> list[dict]:
    """Per GNG seed: its size and walk, and how its runs did (final completion, learned)."""
    meta = json.loads(store.artifact("gngs.json") or "{}")
    gng_of = {r["run_id"]: r["gng_seed"] for r in store.runs()}
    rows = []
    for seed in cfg.gng_seeds():
        m = meta.get(str(seed), {})
        row: dict[str, Any] = {
            "seed": seed,
            "units": m.get("units"),
            "coverage": m.get("walk", {}).get("coverage"),
            "entered_goal": m.get("walk", {}).get("entered_goal"),
        }
        for cond, c in by_condition.items():
            ids = [r for r in c["run_ids"] if gng_of[r] == seed]
            finals = [c["finals"][c["run_ids"].index(r)] for r in ids]
            row[cond] = {
                "runs": len(ids),
                "final_mean": float(np.mean(finals)) if finals else None,
                "learned": sum(1 for r in ids if r in c["episodes_to_learn"]),
            }
        rows.append(row)
    return rows


def paper_numbers(results: str | Path) -> dict[str, Any]:
    """Every number of the point-by-point comparison (``docs/paper.md``) from ``results``."""
    store, cfg = open_results(results)
    with store:
        runs = {c: _runs(store, c) for c in cfg.conditions}
        runs = {c: r for c, r in runs.items() if r}
        out: dict[str, Any] = {"results": str(results), "config": json.loads(cfg.to_json())}
        planned = {c: cfg.n_gngs * cfg.runs_per_gng for c in cfg.conditions}
        out["runs_planned"] = planned
        conds = {}
        for c, r in runs.items():
            conds[c] = condition_numbers(r)
            conds[c]["run_ids"] = list(r)
        if "A1" in runs and "A0" in runs:
            gng_of = {r["run_id"]: r["gng_seed"] for r in store.runs()}
            out["lead"] = lead_by_window(runs["A1"], runs["A0"], gng_of)
        if "A1" in runs:
            out["a1_solutions"] = solutions(runs["A1"], conds["A1"]["episodes_to_learn"])
        if "A0" in runs:
            a0 = runs["A0"]
            best = [float(a[a[:, 0] == 1, 1].min()) for a in a0.values() if (a[:, 0] == 1).any()]
            out["a0_routes"] = {
                "runs_with_a_success": len(best),
                "shortest": min(best) if best else None,
                "per_run_shortest": sorted(best),
                "solutions": solutions(a0, conds["A0"]["episodes_to_learn"]),
            }
        out["endings"] = {
            c: endings(r, dict(zip(conds[c]["run_ids"], conds[c]["finals"], strict=True)))
            for c, r in runs.items()
        }
        out["gngs"] = gng_table(store, cfg, conds)
        # Each learned A1 run's next episode, replayed once: its route, and the typical one.
        replayed = replays(store, cfg, conds["A1"]["episodes_to_learn"]) if "A1" in runs else {}
        if "A1" in runs:
            out["a1_routes"] = routes(replayed)
            for g in out["gngs"]:
                mine = [r for r in out["a1_routes"] if r["gng_seed"] == g["seed"]]
                g["a1_route"] = (
                    {
                        k: float(np.median([r[k] for r in mine]))
                        for k in ("decisions", "distinct_states", "returns")
                    }
                    if mine
                    else None
                )
        out["gng_spread"] = {}
        for c in conds:
            means = [g[c]["final_mean"] for g in out["gngs"] if g[c]["final_mean"] is not None]
            out["gng_spread"][c] = {
                "gngs": len(means),
                "mean_of_gngs": float(np.mean(means)) if means else None,
                "sd_across_gngs": float(np.std(means, ddof=1)) if len(means) > 1 else None,
                "min": min(means) if means else None,
                "max": max(means) if means else None,
            }
        out["conditions"] = {
            c: {k: v for k, v in d.items() if k not in ("curve", "run_ids")}
            for c, d in conds.items()
        }
        out["typical"] = _typical(out.get("a1_solutions", {}), replayed)
    return out


def route_of(replay: dict[str, Any]) -> dict[str, Any]:
    """What a replayed episode's route through the distinctive states is: its decisions, the
    distinct states it decided in (with the one it ended in), the options that ended in the
    state they began in (``returns``: progress the abstraction does not see), and its steps
    of trajectory-following and of climbing."""
    states = replay["states"]
    parts = replay.get("parts") or {}
    return {
        "run_id": replay["run_id"],
        "success": bool(replay["success"]),
        "decisions": int(replay["decisions"]),
        "steps": int(replay["steps"]),
        "distinct_states": len(set(states)),
        "returns": sum(1 for a, b in itertools.pairwise(states) if a == b),
        "tf_steps": int(parts.get("trajectory_following", 0)),
        "hc_steps": int(parts.get("hill_climbing", 0)),
    }


def replays(
    store: Store, cfg: ExperimentConfig, run_ids: Iterable[str]
) -> dict[str, dict[str, Any] | None]:
    """Each run's next episode from its final checkpoint (:func:`replay_episode`: the learned
    greedy policy but for its exploration), by run id in order."""
    rows = {r["run_id"]: r for r in store.runs()}
    return {run_id: replay_episode(store, cfg, rows[run_id]) for run_id in sorted(run_ids)}


def routes(replayed: Mapping[str, dict[str, Any] | None]) -> list[dict[str, Any]]:
    """The route of each replayed run (:func:`replays`) that took a step, as :func:`route_of`
    reads it, with its GNG seed."""
    return [{"gng_seed": r["gng_seed"], **route_of(r)} for r in replayed.values() if r is not None]


def _typical(
    sol: dict[str, Any], replayed: Mapping[str, dict[str, Any] | None]
) -> dict[str, Any] | None:
    """The learned A1 run whose median decisions is the median over the learned runs (the
    first such run by id), replayed from its final checkpoint (``replayed`` holds every
    learned run's replay)."""
    per_run = sol.get("per_run") or []
    if not per_run:
        return None
    med = float(np.median([d for _, d, _ in per_run]))
    run_id = min(per_run, key=lambda t: (abs(t[1] - med), t[0]))[0]
    return replayed[run_id]


def write(results: str | Path, out: str | Path) -> dict[str, Any]:
    """``out/numbers.json`` and ``out/numbers.md``, and figures 6-7 of the typical solution
    under ``out/figures`` (``*_typical``)."""
    out = reader_output(results, out)
    data = paper_numbers(results)
    if data["typical"] is not None:
        store, cfg = open_results(results)
        with store:
            plot_solution(store, cfg, data["typical"], out / "figures", suffix="_typical")
    atomic.write_text(out / "numbers.json", json.dumps(data, indent=1, default=str))
    atomic.write_text(out / "numbers.md", format_numbers(data))
    return data


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{x:.0%}"


def format_numbers(d: dict[str, Any]) -> str:
    cfg = d["config"]
    lines = [
        f"# Numbers of `{d['results']}` (`soda-bench paper`)",
        "",
        f"Design: {cfg['n_gngs']} GNGs ({cfg['gng_config']}"
        + (
            f", walk restarted every {cfg['gng_restart_every']} steps"
            if cfg.get("gng_restart_every")
            else ""
        )
        + f") × {cfg['runs_per_gng']} runs × {cfg['episodes']} episodes.",
        "",
        "| condition | runs (of planned) | episodes | first episode ≥ 50% | first episode ≥ 90% | "
        "final completion ± s.e. | runs learned |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for c, v in d["conditions"].items():
        lines.append(
            f"| {c} | {v['runs']} ({d['runs_planned'][c]}) | {v['episodes']} | "
            f"{v['first_episode_50'] or '—'} | {v['first_episode_90'] or '—'} | "
            f"{v['final_mean']:.3f} ± {v['final_se']:.3f} | {v['learned']} |"
        )
    lines += [
        "",
        f"First episode ≥ x: the fraction of runs completing, {BLOCK}-episode trailing average, "
        "over the episodes every run played. Final: each run's last 10% of episodes. Learned: "
        f"success ≥ {LEVEL} over {WINDOW} consecutive episodes.",
        "",
    ]
    for c, v in d["conditions"].items():
        eps = sorted(v["episodes_to_learn"].values())
        if eps:
            lines.append(
                f"- {c}: episodes to learn over its {len(eps)} learned runs: median "
                f"{np.median(eps):.0f}, quartiles {np.percentile(eps, 25):.0f}–"
                f"{np.percentile(eps, 75):.0f}, range {eps[0]}–{eps[-1]}"
            )
    if "lead" in d:
        lead = d["lead"]
        above = sum(w["above"] for w in lead)
        above_gng = sum(w.get("above_gng", False) for w in lead)
        paired = sum(w.get("paired_above", False) for w in lead)
        gngs = lead[0].get("gngs", 0) if lead else 0
        lines += [
            "",
            f"## A1 above A0 beyond ±1 s.e., {BLOCK}-episode windows of the first "
            f"{lead[-1]['episodes'][1] if lead else 0} episodes: {above} of {len(lead)}",
            "",
            f"With the GNG as the unit (each GNG's mean of its runs, s.e. over the {gngs} GNGs): "
            f"{above_gng} of {len(lead)}; A1 − A0 paired by GNG above 0 beyond its s.e.: "
            f"{paired} of {len(lead)}.",
            "",
            "| episodes | A1 mean ± s.e. (runs) | A0 mean ± s.e. (runs) | A1 − s.e. > A0 + s.e. "
            "| A1 ± s.e. (GNGs) | A0 ± s.e. (GNGs) | A1 − A0 paired by GNG |",
            "|---|---:|---:|:---:|---:|---:|---:|",
        ]
        for w in lead:
            (m1, e1), (m0, e0) = w["A1"], w["A0"]
            (g1, f1), (g0, f0) = w["A1_gng"], w["A0_gng"]
            dm, de = w["paired_gng"]
            lo, hi = w["episodes"]
            lines.append(
                f"| {lo}–{hi} | {m1:.3f} ± {e1:.3f} | {m0:.3f} ± {e0:.3f} | "
                f"{'yes' if w['above'] else 'no'} | {g1:.3f} ± {f1:.3f} | {g0:.3f} ± {f0:.3f} | "
                f"{dm:+.3f} ± {de:.3f} |"
            )
    for key, what in (("a1_solutions", "A1"),):
        sol = d.get(key)
        if sol and sol.get("episodes"):
            dq, sq = sol["decisions"], sol["steps"]
            lines += [
                "",
                f"## Learned {what} solutions",
                "",
                f"{sol['episodes']} successful episodes in the last 10% of the {sol['runs']} "
                "learned runs. Decisions: min "
                f"{dq[0]:.0f}, quartiles {dq[1]:.0f} / {dq[2]:.0f} / {dq[3]:.0f}, max {dq[4]:.0f}. "
                f"Primitive steps: min {sq[0]:.0f}, quartiles {sq[1]:.0f} / {sq[2]:.0f} / "
                f"{sq[3]:.0f}, max {sq[4]:.0f}.",
            ]
    if "a0_routes" in d:
        r = d["a0_routes"]
        lines += [
            "",
            "## A0 routes",
            "",
            f"{r['runs_with_a_success']} of {d['conditions']['A0']['runs']} A0 runs reached the "
            f"goal at least once; the shortest successful A0 episode took "
            f"{r['shortest'] if r['shortest'] is not None else '—'} primitive steps.",
        ]
        sol = r["solutions"]
        if sol.get("episodes"):
            sq = sol["steps"]
            lines.append(
                f"Learned A0 runs ({sol['runs']}): successful episodes in their last 10% took "
                f"{sq[0]:.0f} to {sq[4]:.0f} primitive steps (median {sq[2]:.0f})."
            )
    if d.get("endings"):
        lines += [
            "",
            f"## How the runs short of {LEVEL} end",
            "",
            f"A run's last 10% of episodes repeat exactly (success, primitive steps, decisions) "
            f"with a period of p episodes (p ≤ {MAX_PERIOD}), or not at all.",
            "",
            "| condition | runs below 0.9 final | in an exact cycle | by period (episodes: runs) "
            "| cycles that never complete | the others: final completion |",
            "|---|---:|---:|---|---:|---|",
        ]
        for c, e in d["endings"].items():
            periods = ", ".join(f"{p}: {n}" for p, n in e["by_period"].items()) or "—"
            rest = sorted(v["final"] for v in e["runs"].values() if v["period"] is None)
            others = "—"
            if len(rest) == 1:
                others = f"1 run, {rest[0]:.2f}"
            elif rest:
                others = (
                    f"{len(rest)} runs, {rest[0]:.2f}–{rest[-1]:.2f} (median {np.median(rest):.2f})"
                )
            lines.append(
                f"| {c} | {e['short_of_level']} | {e['in_a_cycle']} | {periods} | "
                f"{e['cycle_never_completing']} | {others} |"
            )
    routed = "a1_routes" in d
    lines += [
        "",
        "## GNGs",
        "",
        "| seed | units | walk coverage | walk entered the goal region | "
        + " | ".join(f"{c} final (learned)" for c in d["conditions"])
        + (" | A1's learned routes: decisions, distinct states, returns" if routed else "")
        + " |",
        "|---:|---:|---:|:---:|" + "---:|" * (len(d["conditions"]) + routed),
    ]
    for g in d["gngs"]:
        cells = []
        for c in d["conditions"]:
            v = g.get(c) or {}
            cells.append(
                "—"
                if v.get("final_mean") is None
                else f"{v['final_mean']:.2f} ({v['learned']}/{v['runs']})"
            )
        if routed:
            r = g.get("a1_route")
            cells.append(
                "—"
                if r is None
                else f"{r['decisions']:g}, {r['distinct_states']:g}, {r['returns']:g}"
            )
        lines.append(
            f"| {g['seed']} | {g['units'] if g['units'] is not None else '—'} | "
            f"{_pct(g['coverage'])} | {g['entered_goal']} | " + " | ".join(cells) + " |"
        )
    lines.append("")
    for c, v in d["gng_spread"].items():
        if v["sd_across_gngs"] is not None:
            lines.append(
                f"- {c}: final completion per GNG (mean of its runs) {v['min']:.2f} to "
                f"{v['max']:.2f}, standard deviation across the {v['gngs']} GNGs "
                f"{v['sd_across_gngs']:.2f}"
            )
    if d.get("a1_routes"):
        rs = d["a1_routes"]
        q = lambda k: np.percentile([r[k] for r in rs], [0, 50, 100])  # noqa: E731
        dec, dis, ret = q("decisions"), q("distinct_states"), q("returns")
        lines.append(
            f"- A1's learned routes (each learned run's next episode from its final checkpoint, "
            f"{sum(r['success'] for r in rs)} of {len(rs)} successes; median per GNG above): "
            f"decisions {dec[0]:g}–{dec[2]:g} (median {dec[1]:g}), distinct distinctive states "
            f"{dis[0]:g}–{dis[2]:g} ({dis[1]:g}), options that end in the state they began in "
            f"{ret[0]:g}–{ret[2]:g} ({ret[1]:g})"
        )
    t = d.get("typical")
    if t:
        lines += [
            "",
            f"Typical solution (figures `*_typical`): {t['run_id']} after {t['after_episodes']} "
            f"episodes: {t['decisions']} decisions, {t['steps']} primitive steps, success "
            f"{t['success']}; distinctive states {t['states']}.",
        ]
    return "\n".join(lines) + "\n"
