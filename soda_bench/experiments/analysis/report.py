"""Figures 3–7, ``report.md`` and the video of a learned A1 episode, from the store alone."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ... import atomic
from ...agents.options import PRIMITIVE
from ...agents.soda import LEARNERS
from ...envs.challenge import ChallengeSpec
from ...envs.loading import load_layout
from ...errors import StoreError
from ..design.config import ExperimentConfig, physics_words
from ..records.accounting import FINISHED_ONLY, summarise
from ..records.published import reader_output, refuse_published_output
from ..records.results import open_results
from ..records.runs import gng_prototypes, restored_agent
from ..records.store import Store, learned_episode_artifact
from . import figures
from .learning import LEVEL as LEARNED_LEVEL
from .learning import WINDOW as LEARNED_WINDOW
from .learning import first_window_end

if TYPE_CHECKING:
    from ...envs.gym_env import MazeEnv

# Statistics are of finished runs only: a run still going would show its early episodes as
# its result (what the others are is said by .accounting).
FINISHED = "run_id IN (SELECT run_id FROM runs WHERE finished IS NOT NULL)"


def curves(store: Store, cfg: ExperimentConfig) -> dict[str, dict[str, np.ndarray]]:
    """Per condition: runs x episodes arrays of return, steps, decisions, success (finished
    runs only; runs cut to the shortest so that the arrays are rectangular)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for cond in cfg.conditions:
        cur = store.conn.execute(
            "SELECT run_id, return, steps, decisions, success FROM episodes"
            f" WHERE condition = ? AND {FINISHED} ORDER BY run_id, episode",
            (cond,),
        )
        rows = cur.fetchall()
        if not rows:
            continue
        ids = np.array([r[0] for r in rows])
        values = np.array([r[1:] for r in rows], dtype=float)
        run_ids, starts, counts = np.unique(ids, return_index=True, return_counts=True)
        n = int(counts.min())
        take = np.concatenate([np.arange(s, s + n) for s in starts])
        v = values[take].reshape(len(run_ids), n, 4)
        out[cond] = {
            "return": v[:, :, 0],
            "steps": v[:, :, 1],
            "decisions": v[:, :, 2],
            "success": v[:, :, 3],
            "run_ids": run_ids,
        }
    return out


FINAL_FRACTION = 0.1  # a run's final score: its mean over the last 10% of its own episodes


def final_block(n: int) -> int:
    """How many of a run's ``n`` episodes make up its final score."""
    return max(1, round(FINAL_FRACTION * n))


def _episodes_by_run(
    store: Store, condition: str, columns: str, *, at_steps: int | None = None
) -> dict[str, np.ndarray]:
    """Per run of ``condition``, in episode order: an (episodes, k) array of ``columns``;
    with ``at_steps``, only the episodes the run had finished within its first ``at_steps``
    primitive steps (a run with none is left out)."""
    by_run: dict[str, list[tuple[float, ...]]] = {}
    spent: dict[str, int] = {}
    for run_id, steps, *values in store.conn.execute(
        f"SELECT run_id, steps, {columns} FROM episodes WHERE condition = ? AND {FINISHED}"
        " ORDER BY run_id, episode",
        (condition,),
    ):
        if at_steps is not None:
            spent[run_id] = spent.get(run_id, 0) + int(steps)
            if spent[run_id] > at_steps:
                continue
        by_run.setdefault(run_id, []).append(tuple(values))
    return {run_id: np.array(v, dtype=float) for run_id, v in by_run.items()}


def run_scores(
    store: Store, condition: str, *, at_steps: int | None = None
) -> dict[str, dict[str, float]]:
    """Per run of ``condition``, from its own episodes (runs may differ in length, e.g. under a
    step budget): success rate, return, primitive steps and decisions over its last 10% of
    episodes, the steps of its successful episodes there (NaN: none), success over its first
    10%, episodes played and primitive steps used, and the episodes it took to a success rate
    of 0.5 and of 0.9 over 25 consecutive episodes (the learned criterion's window; NaN: never);
    with ``at_steps``, of the episodes it had finished within its first ``at_steps`` primitive
    steps."""
    out = {}
    for run_id, a in _episodes_by_run(
        store, condition, "return, steps, success, decisions", at_steps=at_steps
    ).items():
        k = final_block(len(a))
        won = a[-k:, 2] > 0
        half = first_window_end(a[:, 2], window=LEARNED_WINDOW, level=0.5)
        learned = first_window_end(a[:, 2], window=LEARNED_WINDOW, level=LEARNED_LEVEL)
        out[run_id] = {
            "episodes_to_50": math.nan if half is None else float(half + 1),
            "episodes_to_90": math.nan if learned is None else float(learned + 1),
            "success": float(a[-k:, 2].mean()),
            # the mean steps of the last 10%'s successful episodes (NaN: none succeeded)
            "steps_success_last": float(a[-k:, 1][won].mean()) if won.any() else math.nan,
            "return": float(a[-k:, 0].mean()),
            "steps_last": float(a[-k:, 1].mean()),
            "decisions_last": float(a[-k:, 3].mean()),
            "success_first": float(a[:k, 2].mean()),
            "episodes": len(a),
            "steps": float(a[:, 1].sum()),
        }
    return out


def _run_series(
    store: Store, condition: str, *, at_steps: int | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(primitive steps, success) of every episode, for each run of ``condition`` (with
    ``at_steps``: of those finished within its first ``at_steps`` primitive steps)."""
    return [
        (a[:, 0], a[:, 1])
        for a in _episodes_by_run(store, condition, "steps, success", at_steps=at_steps).values()
    ]


def _se(a: np.ndarray) -> float:
    """Standard error of the mean across runs."""
    return float(a.std(ddof=1) / np.sqrt(len(a))) if len(a) > 1 else 0.0


def first_crossing(mean: np.ndarray, level: float) -> int | None:
    hits = np.flatnonzero(mean >= level)
    return int(hits[0]) + 1 if len(hits) else None


# The learners whose learned episode figures 6-7 draw: A0's decisions are its every step.
SOLUTION_LEARNERS = tuple(c for c in LEARNERS if c != "A0")


def learned_episode(
    store: Store, cfg: ExperimentConfig, condition: str = "A1"
) -> dict[str, Any] | None:
    """The next episode of the best run of SODA learner ``condition`` (its highest final
    success; the lowest GNG and run on a tie), from its final checkpoint (cached in the
    store)."""
    runs = [r for r in store.runs() if r["condition"] == condition and r["episodes_done"] > 0]
    if not runs:
        return None
    rate = {k: v["success"] for k, v in run_scores(store, condition).items()}
    best = max(runs, key=lambda r: (rate.get(r["run_id"], 0.0), -r["gng_seed"], -r["run_index"]))
    artifact = learned_episode_artifact(condition)
    cached = store.artifact(artifact)
    if cached is not None:
        data = json.loads(cached)
        same = (data["run_id"], data["after_episodes"]) == (best["run_id"], best["episodes_done"])
        # One cached before the episode's env seed was kept is replayable in the exact world
        # only (under a challenge the seed draws the noise): replay it again otherwise.
        if same and ("reset_seed" in data or not cfg.task_settings()):
            return data
    final = all(r["finished"] for r in runs)  # cache only what no later episode can change
    data = replay_episode(store, cfg, best)
    if data is not None and final:
        store.put_artifact(artifact, json.dumps(data))
    return data


def replay_episode(
    store: Store, cfg: ExperimentConfig, run: dict[str, Any]
) -> dict[str, Any] | None:
    """The next episode of SODA run ``run`` (a row of ``store.runs()``) from its final
    checkpoint, recorded: its decisions (states, poses, where each began) and primitive path;
    None if it took no step."""
    blob = store.conn.execute(
        "SELECT checkpoint FROM runs WHERE run_id = ?", (run["run_id"],)
    ).fetchone()[0]
    agent = restored_agent(
        cfg,
        run_id=run["run_id"],
        condition=run["condition"],
        seed=run["run_seed"],
        prototypes=_gng_prototypes(store, run["gng_seed"]),
        checkpoint=blob if blob is not None else b"",  # a played run has one: none is damage
        where=store.path,
        results=str(store.path.parent),
    )
    reset_seed = agent.episode_seed(agent.episodes_done)  # the env seed the episode starts from
    stats, trace = agent.run_episode(record=True)
    assert trace is not None  # record=True: the episode's trace
    if not trace.actions:
        return None
    # An A0 episode (A1A0 after its hand-over) records its path and no options: its every
    # step is a decision, and the figures draw the path alone.
    first = len(trace.actions) - sum(d["tau"] for d in trace.decisions)  # an initial climb
    return {
        "run_id": run["run_id"],
        "gng_seed": run["gng_seed"],
        "after_episodes": run["episodes_done"],
        "reset_seed": reset_seed,
        "success": stats.success,
        "steps": stats.steps,
        "decisions": stats.decisions,
        "return": stats.return_,
        "states": [d["state"] for d in trace.decisions]
        + [d["next_state"] for d in trace.decisions[-1:]],
        "decision_poses": [list(d["pose"]) for d in trace.decisions],
        "options": [
            {k: d[k] for k in ("option", "tau", "tf_tau", "tf_reason", "reason")}
            for d in trace.decisions
        ],
        "decision_steps": (first + np.cumsum([0] + [d["tau"] for d in trace.decisions]))[
            : len(trace.decisions)
        ].tolist(),
        "path": [list(p) for p in trace.path],
        "actions": trace.actions,
        "parts": steps_by_part(trace.decisions, stats.steps),
    }


def _parts_text(parts: dict[str, int] | None) -> str:
    """ "T trajectory-following, H hill-climbing[, L learned climbing]; " of an episode."""
    if not parts:
        return ""
    learned = parts["learned_climbing"]
    return (
        f"{parts['trajectory_following']} trajectory-following, {parts['hill_climbing']} "
        "hill-climbing" + (f", {learned} learned climbing" if learned else "") + "; "
    )


def steps_by_part(decisions: list[dict[str, Any]], steps: int) -> dict[str, int] | None:
    """Where an episode of options spent its primitive steps: trajectory-following, the
    learned policy's climbing moves (A2), and the paper's hill-climbing (probes, their
    reverses and its moves; an initial climb too). None for an episode of A0 steps."""
    if not decisions or any(d["reason"] == PRIMITIVE for d in decisions):
        return None
    tf = sum(d["tf_tau"] for d in decisions)
    learned = sum(d["learned_tau"] for d in decisions)
    return {
        "trajectory_following": tf,
        "learned_climbing": learned,
        "hill_climbing": steps - tf - learned,
    }


def _gng_prototypes(store: Store, gng_seed: int) -> np.ndarray:
    name = f"gng-{gng_seed}.npz"
    blob = store.artifact(name)
    if blob is None:
        raise StoreError(store.path, f"holds no GNG for seed {gng_seed} (artifact {name})")
    return gng_prototypes(blob, name=name, store_path=store.path)


def plot(results: str | Path, *, out: str | Path | None = None) -> list[Path]:
    """Write figures 3–7 (PNG and PDF) under ``out/figures`` (default: ``results``, or
    ``reports/NAME`` for a published directory: :func:`~..records.published.reader_output`)."""
    results = Path(results)
    figdir = reader_output(results, out) / "figures"
    store, cfg = open_results(results)
    written: list[Path] = []
    with store:
        c = curves(store, cfg)
        seeds = cfg.gng_seeds()
        W = _gng_prototypes(store, seeds[0])
        written += figures.plot_prototypes(
            W,
            figdir / "fig3_prototypes.png",
            title=f"Figure 3: the {len(W)} prototypes of GNG seed {seeds[0]} ({cfg.gng_config})",
            pdf=True,
        )
        if c:
            window = max(1, min(100, cfg.episodes // 10))
            written += figures.plot_reward_curves(
                {k: list(v["return"]) for k, v in c.items()},
                figdir / "fig4_rewards",
                window=window,
            )
            written += figures.plot_completion(
                {k: v["success"] for k, v in c.items()},
                figdir / "fig5_completion",
                window=max(1, cfg.episodes // 100),
                limit=cfg.max_episode_steps,
            )
            written += figures.plot_completion_vs_steps(
                {k: _run_series(store, k) for k in c},  # every run's own episodes, uncut
                figdir / "fig5_completion_vs_steps",
                window=max(1, cfg.episodes // 50),
            )
        for condition in (c for c in cfg.conditions if c in SOLUTION_LEARNERS):
            ep = learned_episode(store, cfg, condition)
            if ep is not None:
                written += plot_solution(store, cfg, ep, figdir, suffix=_suffix(condition))
    return written


def _suffix(condition: str) -> str:
    """Figures 6-7 of A1 keep their names; another learner's carry its name."""
    return "" if condition == "A1" else f"_{condition}"


def plot_solution(
    store: Store, cfg: ExperimentConfig, ep: dict[str, Any], figdir: Path, *, suffix: str = ""
) -> list[Path]:
    """Figures 6 and 7 of a replayed episode (:func:`replay_episode`) under ``figdir``
    (``fig6_learned_episode{suffix}``, ``fig7_distinctive_states{suffix}``)."""
    written = figures.plot_episode_on_maze(
        load_layout(cfg.layout),
        np.array(ep["path"]),
        np.array(ep["decision_poses"]),
        figdir / f"fig6_learned_episode{suffix}",
        title=(
            f"Figure 6: {ep['run_id']} after {ep['after_episodes']} episodes: "
            f"{ep['decisions']} decisions, {ep['steps']} primitive steps"
        ),
    )
    states = ep["states"]
    if not states:  # an A0 episode: no distinctive states to show
        return written
    written += figures.plot_prototypes(
        _gng_prototypes(store, ep["gng_seed"])[states],
        figdir / f"fig7_distinctive_states{suffix}.png",
        title="Figure 7: prototypes of the distinctive states of that episode, in order",
        labels=[f"{k + 1}: #{s}" for k, s in enumerate(states)],
        pdf=True,
    )
    return written


def _mean_ci(scores: np.ndarray) -> list[float]:
    """95% percentile-bootstrap interval of the mean over runs (the run is the unit)."""
    from .stats import bootstrap_ci

    ci = bootstrap_ci(scores, np.mean)
    return [ci.low, ci.high]


def summary(results: str | Path) -> dict[str, Any]:
    """The headline numbers of an experiment, from the store."""
    store, cfg = open_results(results)
    with store:
        c = curves(store, cfg)
        out: dict[str, Any] = {"config": json.loads(cfg.to_json()), "conditions": {}}
        for cond, v in c.items():
            s = v["success"]
            n_runs, n_eps = s.shape
            window = max(1, cfg.episodes // 20)
            smooth = figures.moving_average(s.mean(0), window)
            # Each run's first and last 10% of its own episodes (as `compare` scores them):
            # under a step budget runs play different numbers of episodes.
            runs = list(run_scores(store, cond).values())
            per_run = {k: np.array([r[k] for r in runs]) for k in runs[0]}
            first, last = per_run["success_first"], per_run["success"]
            ok = store.conn.execute(
                "SELECT MIN(steps) FROM episodes WHERE condition = ? AND success = 1", (cond,)
            ).fetchone()[0]
            out["conditions"][cond] = {
                "runs": n_runs,
                "episodes": n_eps,
                "episodes_per_run": [int(e) for e in per_run["episodes"]],
                "success_first": float(first.mean()),
                "success_first_se": _se(first),
                "success_last": float(last.mean()),
                "success_last_se": _se(last),
                "success_last_ci": _mean_ci(last),
                "smoothing_window": window,
                "first_episode_50": first_crossing(smooth, 0.5),
                "first_episode_90": first_crossing(smooth, 0.9),
                "mean_steps_last": float(per_run["steps_last"].mean()),
                "mean_decisions_last": float(per_run["decisions_last"].mean()),
                "best_successful_steps": int(ok) if ok is not None else None,
                "primitive_steps_total": int(per_run["steps"].sum()),
            }
        acc = summarise(store, cfg)
        out["experiment"], out["accounting"] = acc["experiment"], acc["agents"]
        out["runs"] = [
            {
                "run_id": r.run_id,
                "status": r.status,
                "episodes": r.episodes,
                "steps_spent": r.steps_spent,
                "marks": r.marks(),
            }
            for r in acc["records"]
        ]
        out["learned_a1_episode"] = learned_episode(store, cfg)
        wall = store.conn.execute("SELECT SUM(wall_time), SUM(steps) FROM episodes").fetchone()
        out["agent_seconds"], out["primitive_steps"] = float(wall[0] or 0), int(wall[1] or 0)
        gngs = store.artifact("gngs.json")
        out["gngs"] = json.loads(gngs) if gngs else {}
        out["command"] = store.meta("command")
    from ...a0_optimum import a0_route
    from ...errors import ConfigError
    from ...policies import plan_route

    layout = load_layout(cfg.layout)
    try:
        best = a0_route(layout)
    except ConfigError:  # a user layout where no route is found: the report says nothing
        out["a0_route"] = None
    else:
        try:
            scripted = _route_steps(plan_route(layout))
        except ValueError:  # its coarse grid finds no route where the lattice search does
            scripted = None
        out["a0_route"] = {
            "steps": best.steps,
            "lower_bound": best.lower_bound,
            "proven": best.proven,
            "scripted_steps": scripted,
            # The search is the exact lattice's: another world's steps are not its steps.
            "other_world": cfg.other_world(),
        }
    return out


def _a0_route_text(route: dict[str, Any] | None) -> str:
    """The sentence on the shortest A0 route: the optimum only where the search proved it."""
    if route is None:
        return "No A0 route to the goal was found"
    steps, scripted = route["steps"], route["scripted_steps"]
    also = "" if scripted is None else f"; the scripted route takes {scripted}"
    other = route.get("other_world")
    if other:  # a reference from the exact world, not an optimum of this robot's
        what = "optimum" if route["proven"] else "shortest route found"
        return (
            f"The exact lattice's A0 {what} is {steps} primitive steps, a reference only: under "
            f"{other} an A0 step is not the lattice's 25 mm or 9°{also}"
        )
    if route["proven"]:
        return f"The A0 optimum is **{steps} primitive steps** (exact lattice search){also}"
    return (
        f"The shortest A0 route found is **{steps} primitive steps** (no route takes fewer "
        f"than {route['lower_bound']}: exact lattice search){also}"
    )


def _route_steps(waypoints: list[tuple[float, float]]) -> int:
    """A0 steps of a planned route: 25 mm per drive step, 10 steps per right-angle turn."""
    steps, heading = 0, None
    for (x0, y0), (x1, y1) in itertools.pairwise(waypoints):
        steps += round(np.hypot(x1 - x0, y1 - y0) / 0.025)
        h = np.arctan2(y1 - y0, x1 - x0)
        if heading is not None:
            steps += round(abs((h - heading + np.pi) % (2 * np.pi) - np.pi) / np.radians(9))
        heading = h
    return steps


def _run_row(r: dict[str, Any]) -> str:
    spent = "—" if r["steps_spent"] is None else f"{r['steps_spent']:,}"
    return (
        f"| {r['run_id']} | {r['status']} | {r['episodes']} | {spent} | {'; '.join(r['marks'])} |"
    )


def report(
    results: str | Path, *, command: str | None = None, out: str | Path | None = None
) -> Path:
    """Write ``report.md`` and ``summary.json`` to ``out`` (default: ``results``): the
    headline numbers with their figures (those ``plot`` wrote to ``out/figures``)."""
    results = Path(results)
    where = reader_output(results, out)
    s = summary(results)
    cfg = s["config"]
    command = command or s["command"]
    lines = [
        f"# soda_bench reproduction: preset `{cfg['name']}`",
        "",
        f"Command: `{command}`" if command else "",
        "",
        f"Design: {cfg['n_gngs']} GNG(s) ({cfg['gng_config']}, {cfg['gng_steps']} walk steps) × "
        f"{cfg['runs_per_gng']} runs × {cfg['episodes']} episodes × {', '.join(cfg['conditions'])} "
        f"in `{cfg['layout']}`{_task_words(cfg)}; at most {cfg['max_episode_steps']} "
        "steps an episode; "
        f"seed {cfg['seed']}; Sarsa λ={cfg['sarsa']['lam']}, α={cfg['sarsa']['alpha']}, "
        f"γ={cfg['sarsa']['gamma']}.",
        "",
        f"**{s['experiment']}**"
        + ("" if s["experiment"].startswith("Experiment complete") else f" {FINISHED_ONLY}"),
        "",
        *(f"- {line.strip()}" for line in s["accounting"]),
        "",
        "## Headline numbers",
        "",
        "| condition | runs | episodes / run | completing, first 10% of episodes | "
        "completing, last 10% | first episode ≥ 50% | first episode ≥ 90% | "
        "steps / episode (last 10%) | decisions / episode (last 10%) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for cond, c in s["conditions"].items():
        lo, hi = min(c["episodes_per_run"]), max(c["episodes_per_run"])
        lines.append(
            f"| {cond} | {c['runs']} | {lo if lo == hi else f'{lo}–{hi}'} | "
            f"{c['success_first']:.2f} ± {c['success_first_se']:.2f} | "
            f"{c['success_last']:.2f} ± {c['success_last_se']:.2f} | "
            f"{c['first_episode_50'] or '—'} | {c['first_episode_90'] or '—'} | "
            f"{c['mean_steps_last']:.0f} | {c['mean_decisions_last']:.1f} |"
        )
    conds = s["conditions"]
    if {"A0", "A1"} <= set(conds):
        (a_lo, a_hi), (b_lo, b_hi) = conds["A1"]["success_last_ci"], conds["A0"]["success_last_ci"]
        verdict = (
            "A1's interval lies above A0's"
            if a_lo > b_hi
            else "the intervals overlap: more runs are needed to tell A1 from A0"
        )
        lines += [
            "",
            f"Completing over the last 10% of episodes, mean over runs with a 95% bootstrap "
            f"interval: A1 {conds['A1']['success_last']:.2f} [{a_lo:.2f}, {a_hi:.2f}], "
            f"A0 {conds['A0']['success_last']:.2f} [{b_lo:.2f}, {b_hi:.2f}]: {verdict}.",
        ]
    lines += [
        "",
        "First and last 10% are of each run's own episodes (runs under a step budget play "
        "different numbers); ± is one standard error across runs (the run is the unit). "
        '"First episode ≥ x" is the first episode at which the fraction of runs completing, '
        f"averaged over a trailing window of {max(1, cfg['episodes'] // 20)} episodes, "
        "reaches x (over the episodes that every run played).",
        "",
    ]
    ep = s["learned_a1_episode"]
    if ep:
        what = (
            "A learned A1 solution"
            if ep["success"]
            else ("The best A1 agent has not learned the task yet; its greedy episode")
        )
        lines += [
            f"{what} ({ep['run_id']}, after {ep['after_episodes']} episodes): "
            f"success {ep['success']}, "
            f"**{ep['decisions']} decisions** and **{ep['steps']} primitive steps** "
            f"({_parts_text(ep.get('parts'))}return {ep['return']:g}). "
            f"{_a0_route_text(s['a0_route'])}"
            + (
                f"; the shortest successful A0 episode in the store took "
                f"{s['conditions']['A0']['best_successful_steps']}."
                if "A0" in s["conditions"] and s["conditions"]["A0"]["best_successful_steps"]
                else "."
            ),
            "The paper reports about 9 decisions for a learned A1 solution versus ≈ 300 A0 "
            "steps; A1 solutions take more primitive steps because of the hill-climbing probes.",
            "",
        ]
    if s["gngs"]:
        lines += ["GNGs:", ""]
        for seed, g in sorted(s["gngs"].items(), key=lambda kv: int(kv[0])):
            walk = g.get("walk", {})
            lines.append(
                f"- seed {seed}: {g.get('units')} units, quantisation error "
                f"{g.get('quantization', {}).get('rms_per_beam_mm', float('nan')):.0f} mm RMS "
                "per beam, walk covered "
                f"{walk.get('coverage', float('nan')):.0%} of the free area, entered the goal "
                f"region: {walk.get('entered_goal')}"
                + ("" if walk.get("entered_goal", True) else " (**warning**: no goal-region scans)")
            )
        lines.append("")
    steps, secs = s["primitive_steps"], s["agent_seconds"]
    if steps:
        lines += [
            f"Cost: {steps:,} primitive steps in {secs:,.0f} s of agent time "
            f"({secs / steps * 1e6:.0f} µs per primitive step, learning included).",
            "",
        ]
    figs = [
        ("fig3_prototypes.png", "Figure 3: GNG prototypes"),
        ("fig4_rewards.png", "Figure 4: reward per episode"),
        ("fig5_completion.png", "Figure 5: fraction completing"),
    ]
    for condition in SOLUTION_LEARNERS:
        figs += [
            (
                f"fig6_learned_episode{_suffix(condition)}.png",
                f"Figure 6: a learned {condition} episode",
            ),
            (
                f"fig7_distinctive_states{_suffix(condition)}.png",
                "Figure 7: its distinctive states",
            ),
        ]
    lines += ["## Figures", ""]
    for name, caption in figs:
        if (where / "figures" / name).is_file():
            lines += [f"![{caption}](figures/{name})", ""]
    if (where / "learned_a1.mp4").is_file():
        lines += ["Video of the learned A1 episode: `learned_a1.mp4`.", ""]
    lines += [
        "## Every run",
        "",
        "| run | status | episodes | primitive steps spent | marked |",
        "|---|---|---:|---:|---|",
        *(_run_row(r) for r in s["runs"]),
        "",
    ]
    path = where / "report.md"
    atomic.write_text(path, "\n".join(lines))
    atomic.write_text(where / "summary.json", json.dumps(s, indent=2, default=str))
    return path


def _task_words(cfg: dict[str, Any]) -> str:
    """ ", under the challenge `medium`" (and MuJoCo's dynamics) for a stored config under
    them, else nothing."""
    spec = ChallengeSpec(**cfg.get("challenge", {}))
    words = f", under the challenge `{spec.describe()}`" if spec.active else ""
    physics = physics_words(cfg)
    return words + (f", under MuJoCo's dynamics ({physics})" if physics else "")


def video(
    results: str | Path, *, out: str | Path | None = None, max_frames: int = 400
) -> Path | None:
    """An mp4 of the learned A1 episode, replayed, with a marker at each decision; long
    episodes are shown every k-th step so that the video has at most ``max_frames`` frames.
    The replay plays in the experiment's own task (its challenge, seeded as the episode was,
    and its dynamics) and is held to the recorded path step by step."""
    import gymnasium as gym

    from ...video import write_mp4

    results = Path(results)
    store, cfg = open_results(results)
    with store:
        ep = learned_episode(store, cfg)
    if ep is None:
        return None
    env = gym.make(
        "soda_bench/TMaze-v0",
        layout=cfg.layout,
        render_mode="rgb_array",
        render_beams=True,
        **cfg.task_settings(),
    )
    # Episodes cached before the seed was recorded are of the exact world, where it is moot.
    env.reset(seed=ep.get("reset_seed") or 0)
    starts = set(ep["decision_steps"])
    base = cast("MazeEnv", env.unwrapped)
    stride = max(1, -(-len(ep["actions"]) // max_frames))
    frames = []
    last = len(ep["actions"])
    for t, a in enumerate([None, *ep["actions"]]):
        if a is not None:
            env.step(a)
            pose, recorded = base.sim.pose, ep["path"][t]
            if max(abs(p - q) for p, q in zip(pose[:2], recorded[:2], strict=True)) > 1e-9:
                env.close()
                raise AssertionError(
                    f"the video's replay left the recorded episode at step {t} (pose {pose}, "
                    f"recorded {tuple(recorded)}): its env is not the episode's"
                )
        if t in starts:
            base.render_markers.append(tuple(ep["path"][t]))
        if t % stride == 0 or t == last:
            frames.append(cast(np.ndarray, env.render()))  # rgb_array: a frame
    env.close()
    if out is not None:
        refuse_published_output(out, what="the video's path")
    return write_mp4(frames, out or reader_output(results, None) / "learned_a1.mp4", fps=20)


def write_outputs(
    results: str | Path,
    *,
    video_frames: int | None = None,
    command: str | None = None,
    figures_too: bool = True,
    out: str | Path | None = None,
) -> dict[str, Any]:
    """Figures, video and report, in that order (the report links what exists), to ``out``
    (default: ``results``, or ``reports/NAME`` for a published directory). ``video_frames``
    None takes the experiment's own setting; 0 makes no video."""
    where = reader_output(results, out)
    if video_frames is None:
        store, cfg = open_results(results)
        store.close()
        video_frames = cfg.video_frames
    written = plot(results, out=where) if figures_too else []
    vid = (
        video(results, out=where / "learned_a1.mp4", max_frames=video_frames)
        if video_frames
        else None
    )
    rep = report(results, command=command, out=where)
    return {
        "figures": [str(p) for p in written],
        "video": str(vid) if vid else None,
        "report": str(rep),
    }
