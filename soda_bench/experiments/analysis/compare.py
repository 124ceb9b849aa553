"""``soda-bench compare``: final-performance statistics per agent, from the store."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...agents.checks import check_layout
from ...errors import ConfigError
from ..lineup.zoo import SB3_AGENTS
from ..records.accounting import FINISHED_ONLY, summarise
from ..records.published import reader_output, refuse_published_output
from ..records.results import open_results
from ..records.store import check_writable_dir
from . import figures
from .learning import LEVEL, WINDOW, learned_at
from .report import _run_series, run_scores
from .stats import (
    bootstrap_ci,
    iqm,
    performance_profile,
    probability_of_improvement_ci,
    two_level_bootstrap_ci,
)

RUNS = "runs"  # the one-level interval's label: runs resampled as independent
GNGS = "GNGs→runs"  # the two-level one: GNGs resampled, then the runs within each


def uses_gng(condition: str) -> bool:
    """Whether an agent's runs depend on their GNG: SODA's (its winner is the state) and the
    options baselines (their options and observations are built on it) do; the shipped SB3
    baselines on primitive actions do not. Any other agent is given its GNG, so its runs are
    grouped by it. ``condition`` is the agent as its runs name it (``"ppo"``, not a labelled
    ``"ppo (release 1)"``: an agent's scores carry the answer as ``by_gng``)."""
    return condition not in SB3_AGENTS or SB3_AGENTS[condition][1] == "options"


def by_gng(s: dict[str, np.ndarray]) -> bool:
    """Whether the runs of an agent's scores (:func:`final_scores`) are grouped by GNG."""
    return bool(s["by_gng"].all())


# What must agree for runs from several stores to be compared: the maze, its challenge and
# dynamics, and
# the budget and episode limit every agent was held to. (Seeds, GNGs and run counts may differ:
# each agent's intervals say what they rest on.)
COMPARABLE = ("budget_steps", "max_episode_steps")


def final_scores(
    results: str | Path | Sequence[str | Path],
) -> dict[str, dict[str, np.ndarray]]:
    """Per agent: each run's final success rate and mean return (its last 10% of episodes),
    its episode count, the primitive steps it used, its GNG seed and whether the agent's runs
    depend on their GNG (``by_gng``, :func:`uses_gng`; runs in run-id order).

    ``results`` may be several results directories of the same maze, budget and episode limit
    (for example SODA's runs in one, each baseline's in its own); an agent in two of them is
    refused, as are stores that do not agree. A directory given as ``"LABEL=DIR"`` names its
    agents ``"AGENT (LABEL)"``: one agent's variants side by side (the paper's A1 in one
    store, first-choice A1 in another)."""
    return {agent: s for agent, (s, _) in _gather(results).items()}


def source(item: str | Path) -> tuple[Path, str | None]:
    """A ``--results`` item: ``DIR`` or ``LABEL=DIR`` (a Path, or a string naming a directory
    that exists as written, is never split)."""
    if isinstance(item, Path) or "=" not in item or Path(item).exists():
        return Path(item), None
    label, _, path = item.partition("=")
    if not label.strip() or not path:
        raise ConfigError(
            f"--results {item!r} is not allowed; use DIR, or LABEL=DIR with a label and a "
            "directory (for example first-choice=published/paper-heldout-first-choice)"
        )
    return Path(path), label.strip()


def labelled(agent: str, label: str | None) -> str:
    """An agent's name in a comparison: ``"A1"``, or ``"A1 (first-choice)"`` from a labelled
    directory."""
    return agent if label is None else f"{agent} ({label})"


def _gather(
    results: str | Path | Sequence[str | Path],
    accounts: list[dict[str, Any]] | None = None,
    *,
    at_steps: int | None = None,
) -> dict[str, tuple[dict[str, np.ndarray], list[tuple[np.ndarray, np.ndarray]]]]:
    """Per agent with a finished run: its final scores and every such run's (steps, success)
    episode series (with ``at_steps``: of the episodes each run had finished within its first
    ``at_steps`` primitive steps). ``accounts``, if given, gets each directory's accounting of
    every agent and run (:mod:`.accounting`)."""
    items = [results] if isinstance(results, (str, Path)) else list(results)
    dirs = [source(r) for r in items]
    if not dirs:
        raise ConfigError("compare needs at least one results directory")
    out: dict[str, tuple[dict[str, np.ndarray], list[tuple[np.ndarray, np.ndarray]]]] = {}
    first: tuple[Path, dict[str, Any]] | None = None
    where: dict[str, Path] = {}
    for results_dir, label in dirs:
        store, cfg = open_results(results_dir)
        with store:
            if at_steps is not None and cfg.budget_steps and at_steps > cfg.budget_steps:
                raise ConfigError(
                    f"--at-steps {at_steps:,} is beyond the budget of {str(results_dir)!r} "
                    f"({cfg.budget_steps:,} primitive steps); use at most its budget"
                )
            key = {k: getattr(cfg, k) for k in COMPARABLE}
            key["layout"] = check_layout(cfg.layout).to_text()
            key["challenge"] = cfg.challenge.describe()  # a robot under other noise
            key["dynamics"] = (
                ", ".join(  # another robot: MuJoCo's wheels, not the lattice
                    f"{k}={v}" for k, v in cfg.physics_settings().items()
                )
                or "kinematic"
            )
            if first is None:
                first = (results_dir, key)
            else:
                for k in key:
                    if key[k] != first[1][k]:
                        shown_k = {
                            "layout": "the maze (layout)",
                            "challenge": "the challenge",
                            "dynamics": "the dynamics",
                        }.get(k, k)
                        what = "" if k == "layout" else f": {first[1][k]} vs {key[k]}"
                        raise ConfigError(
                            f"results {str(first[0])!r} and {str(results_dir)!r} differ in "
                            f"{shown_k}{what}; compare runs held to the same maze and budget"
                        )
            gng_of = {r["run_id"]: r["gng_seed"] for r in store.runs()}
            if accounts is not None:
                accounts.append(
                    {
                        "results": str(results_dir),
                        "label": label,
                        "layout": cfg.layout,
                        "other_world": cfg.other_world(),
                        **summarise(store, cfg),
                    }
                )
            for condition in cfg.conditions:
                runs = run_scores(store, condition, at_steps=at_steps)
                if not runs:
                    continue
                agent = labelled(condition, label)
                if agent in out:
                    raise ConfigError(
                        f"agent {agent!r} has runs in both {str(where[agent])!r} and "
                        f"{str(results_dir)!r}; compare each agent's runs from one store, or "
                        "name one store's agents apart: --results LABEL=DIR"
                    )
                where[agent] = results_dir
                scores = {
                    key: np.array([r[key] for _, r in sorted(runs.items())])
                    for key in ("success", "return", "episodes", "steps")
                }
                scores["gng_seed"] = np.array([gng_of[k] for k in sorted(runs)], dtype=int)
                scores["by_gng"] = np.full(len(runs), uses_gng(condition))
                out[agent] = (scores, _run_series(store, condition, at_steps=at_steps))
    return out


def groups(s: dict[str, np.ndarray]) -> np.ndarray:
    """The group of each run for the two-level bootstrap: its GNG seed, or, for an agent that
    uses no GNG, the run itself (its runs are independent: run r of seed group g has seed
    1000 * g + r, whatever g)."""
    return s["gng_seed"] if by_gng(s) else np.arange(len(s["gng_seed"]))


def _basis(s: dict[str, np.ndarray]) -> str:
    """What an agent's two intervals rest on, in words."""
    n = len(s["success"])
    runs = _count(n, "run")
    if not by_gng(s):
        return f"{runs}, no GNG: independent runs (each its own group), {GNGS} = {RUNS}"
    seeds, counts = np.unique(s["gng_seed"], return_counts=True)
    if len(seeds) == 1:
        return f"{runs} on 1 GNG (seed {seeds[0]}): {GNGS} = {RUNS}, for this GNG only"
    each = f"{counts[0]} each" if (counts == counts[0]).all() else f"{counts.min()}–{counts.max()}"
    if counts.max() == 1:
        return f"{runs} on {len(seeds)} GNGs, one each: the runs are independent, {GNGS} = {RUNS}"
    return f"{runs} on {len(seeds)} GNGs ({each})"


def compare(
    results: str | Path | Sequence[str | Path],
    *,
    plots: bool = True,
    figures_dir: str | Path | None = None,
    seed: int = 0,
    at_steps: int | None = None,
) -> dict[str, Any]:
    """Final-performance statistics of every agent in ``results`` (one results directory or
    several, see :func:`final_scores`); figures go to ``figures_dir`` (default: the first
    directory's ``figures/``; ``reports/NAME/figures`` for a published one). With
    ``at_steps``, every run is scored on the episodes it had finished within its first
    ``at_steps`` primitive steps: where its curve stood then (a run given that budget would
    not be quite the same run: SB3's schedules follow the share of the budget spent)."""
    if at_steps is not None and (not isinstance(at_steps, int) or at_steps < 1):
        raise ConfigError(f"at_steps={at_steps!r} is not allowed; use a whole number >= 1")
    if plots and figures_dir is not None:  # a file, or read-only: said now, not after reading
        refuse_published_output(figures_dir, what="--figures")
        check_writable_dir(figures_dir, what="figures directory (--figures)")
    accounts: list[dict[str, Any]] = []
    gathered = _gather(results, accounts, at_steps=at_steps)
    scores = {agent: s for agent, (s, _) in gathered.items()}
    unscored = [
        agent
        for acc in accounts
        for agent in dict.fromkeys(labelled(r.condition, acc["label"]) for r in acc["records"])
        if agent not in scores
    ]
    first = source(results if isinstance(results, (str, Path)) else results[0])[0]
    rows = []
    for agent, s in scores.items():
        g = groups(s)
        rows.append(
            {
                "agent": agent,
                "runs": len(s["success"]),
                "gngs": len(np.unique(s["gng_seed"])) if by_gng(s) else 0,
                "basis": _basis(s),
                "success": bootstrap_ci(s["success"], iqm, seed=seed),
                "success_gng": two_level_bootstrap_ci(s["success"], g, iqm, seed=seed),
                "return": bootstrap_ci(s["return"], iqm, seed=seed),
                "return_gng": two_level_bootstrap_ci(s["return"], g, iqm, seed=seed),
                "success_mean": float(s["success"].mean()),
                "steps": float(s["steps"].mean()),
                "episodes": float(s["episodes"].mean()),
                "learned": [learned_at(steps, success) for steps, success in gathered[agent][1]],
            }
        )
    # Probability of improvement of the reference agent (SODA A1 when present) over each other.
    ref = "A1" if "A1" in scores else next(iter(scores), "")
    pairs = []
    for a, b in ((ref, other) for other in scores if other != ref):
        sa, sb = scores[a], scores[b]
        ga, gb = groups(sa), groups(sb)
        # Agents on the same GNGs resample the same GNGs together, as the design drew them.
        paired = by_gng(sa) and by_gng(sb) and set(ga.tolist()) == set(gb.tolist())
        pairs.append(
            {
                "x": a,
                "y": b,
                "n": (len(sa["success"]), len(sb["success"])),
                "p": probability_of_improvement_ci(sa["success"], sb["success"], seed=seed),
                "p_gng": probability_of_improvement_ci(
                    sa["success"], sb["success"], groups_x=ga, groups_y=gb, paired=paired, seed=seed
                ),
                "paired": paired,
                "how": _pair_basis(a, b, sa, sb, paired),
            }
        )
    written = []
    if plots and scores:
        figdir = (
            Path(figures_dir) if figures_dir is not None else reader_output(first, None) / "figures"
        )
        refuse_published_output(figdir, what="--figures")
        written = _plots(figdir, scores, seed)
        series = {agent: s for agent, (_, s) in gathered.items()}
        written += figures.plot_completion_vs_steps(  # the learning curves on one step axis
            series, figdir / "compare_curves", window=25
        )
        written += figures.plot_solution_steps(
            series, figdir / "compare_solution_steps", window=25, optimum=_optimum(accounts)
        )
    return {
        "at_steps": at_steps,
        "rows": rows,
        "pairs": pairs,
        "figures": [str(p) for p in written],
        "accounts": accounts,
        "unscored": list(dict.fromkeys(unscored)),
    }


def _optimum(accounts: list[dict[str, Any]]) -> int | None:
    """The proven shortest A0 route of the compared maze (cached per layout), if proven and
    the runs are the exact world's (the search is the lattice's: no optimum of a robot under
    MuJoCo's dynamics or the challenge)."""
    from ...a0_optimum import a0_route

    if accounts[0]["other_world"]:
        return None  # the stores agree on the world (checked above): the first one says it
    try:
        route = a0_route(accounts[0]["layout"])
    except ConfigError:  # a user layout where no route is found: no line to draw
        return None
    return route.steps if route.proven else None


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'s' * (n != 1)}"


def _trivial(s: dict[str, np.ndarray]) -> bool:
    """Whether an agent's runs have no GNG structure to resample: no GNG, one GNG, or one run
    per GNG (then its two-level interval is its one-level one)."""
    if not by_gng(s):
        return True
    _, counts = np.unique(s["gng_seed"], return_counts=True)
    return len(counts) == 1 or counts.max() == 1


def _pair_basis(a: str, b: str, sa: dict, sb: dict, paired: bool) -> str:
    """How the two-level interval of P(a > b) resamples, in words."""
    seeds = np.unique(sa["gng_seed"])
    if paired and len(seeds) == 1:
        return f"one GNG (seed {seeds[0]}) for both: the same as {RUNS}"
    if paired:
        return f"the same {len(seeds)} GNGs for both, resampled together"
    what = [
        f"{x}'s {_count(len(np.unique(s['gng_seed'])), 'GNG') if by_gng(s) else 'runs'}"
        for x, s in ((a, sa), (b, sb))
    ]
    same = f": the same as {RUNS}" if _trivial(sa) and _trivial(sb) else ""
    return f"{what[0]} and {what[1]} resampled separately{same}"


def format_comparison(result: dict[str, Any]) -> str:
    w = max([12, *(len(r["agent"]) for r in result["rows"])])  # the agent column
    lines = []
    for acc in result.get("accounts", []):
        lines.append(f"{acc['results']}: {acc['experiment']}")
        lines += acc["agents"]
    if any(not r.finished for acc in result.get("accounts", []) for r in acc["records"]):
        lines.append(FINISHED_ONLY)
    for agent in result.get("unscored", []):
        lines.append(f"{agent}: no finished run with an episode: nothing to score (see above)")
    if not result["rows"]:
        return "\n".join(lines)
    if result.get("at_steps") is not None:
        lines.append(
            f"Cut at {result['at_steps']:,} primitive steps: each run scored on the episodes it "
            "had finished within its first that many steps (where its curve stood then)."
        )
    lines += [
        "Final performance: each run's mean over its last 10% of episodes. Per agent, the IQM "
        "over its",
        "runs with two 95% percentile-bootstrap intervals (2000 resamples, seeded):",
        f"  {RUNS:9s}  the agent's runs resampled as if independent (rliable's stratified "
        "bootstrap);",
        f"  {GNGS:9s}  its GNGs resampled, then the runs within each chosen GNG: runs that share "
        "a GNG",
        f"  {'':9s}  are correlated, and this interval is for another draw of GNGs (the wider "
        "where",
        f"  {'':9s}  GNGs differ; conservative where they do not).",
        "The two are one interval for an agent with no GNG, one GNG or one run per GNG "
        '("rests on" says',
        "which). P(A1 > X) has both; the performance-profile bands (figure) resample runs.",
        f"{'agent':{w}s} {'GNGs':>4s} {'runs':>4s}  {'IQM success':>11s}  "
        f"{'95% CI, ' + RUNS:17s} {'95% CI, ' + GNGS:19s} {'steps/run':>9s} {'episodes':>8s}",
    ]
    for r in result["rows"]:
        s, s2 = r["success"], r["success_gng"]
        lines.append(
            f"{r['agent']:{w}s} {r['gngs'] or '—':>4} {r['runs']:4d}  {s.estimate:11.3f}  "
            f"[{s.low:6.3f}, {s.high:6.3f}]  [{s2.low:6.3f}, {s2.high:6.3f}]    "
            f"{r['steps']:9.3g} {r['episodes']:8.0f}"
        )
    lines.append(f"{'agent':{w}s} {'IQM return':>11s}  {'95% CI, ' + RUNS:23s} 95% CI, {GNGS}")
    for r in result["rows"]:
        g, g2 = r["return"], r["return_gng"]
        lines.append(
            f"{r['agent']:{w}s} {g.estimate:11.1f}  [{g.low:9.1f}, {g.high:9.1f}]  "
            f"[{g2.low:9.1f}, {g2.high:9.1f}]"
        )
    lines.append(
        f"Learned (success over {WINDOW} consecutive episodes ≥ {LEVEL}): the primitive steps "
        "each run had spent by then"
    )
    for r in result["rows"]:
        done = sorted(x for x in r["learned"] if x is not None)
        at = f": {', '.join(f'{x / 1e6:.2f}M' for x in done)}" if done else ""
        lines.append(f"  {r['agent']:{w}s} {len(done)} of {len(r['learned'])} runs{at}")
    lines.append("Rests on:")
    lines += [f"  {r['agent']:{w}s} {r['basis']}" for r in result["rows"]]
    for p in result["pairs"]:
        i, j = p["p"], p["p_gng"]
        lines.append(
            f"P({p['x']} > {p['y']}) on final success = {i.estimate:.3f}; 95% CI, {RUNS} "
            f"[{i.low:.3f}, {i.high:.3f}]; {GNGS} [{j.low:.3f}, {j.high:.3f}] "
            f"(n = {p['n'][0]} and {p['n'][1]} runs)"
        )
        lines.append(f"    {GNGS}: {p['how']}")
    return "\n".join(lines)


def _plots(figdir: Path, scores: dict[str, dict[str, np.ndarray]], seed: int) -> list[Path]:
    plt = figures._pyplot()
    figdir.mkdir(parents=True, exist_ok=True)
    agents = list(scores)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2))
    taus = np.linspace(0, 1, 101)
    colors = {a: figures.color_of(a) for a in agents}
    for agent in agents:  # the same colour per agent as in the learning curves
        frac, lo, hi = performance_profile(scores[agent]["success"], taus, seed=seed)
        c = colors[agent]
        ax1.plot(taus, frac, color=c, label=f"{agent} (n={len(scores[agent]['success'])})")
        ax1.fill_between(taus, lo, hi, color=c, alpha=0.2)
    ax1.set_xlabel("final success rate τ")
    ax1.set_ylabel("fraction of runs > τ")
    ax1.set_title("Performance profile", fontsize=9)
    ax1.legend(fontsize=8)
    for k, agent in enumerate(agents):
        s = scores[agent]
        one = bootstrap_ci(s["success"], iqm, seed=seed)
        two = two_level_bootstrap_ci(s["success"], groups(s), iqm, seed=seed)
        for ci, dy, style in ((one, 0.12, "o"), (two, -0.12, "s")):
            ax2.errorbar(
                [ci.estimate],
                [k + dy],
                xerr=[[ci.estimate - ci.low], [ci.high - ci.estimate]],
                fmt=style,
                capsize=4,
                color=colors[agent],
                alpha=1.0 if style == "o" else 0.6,
            )
    short = [a if len(a) <= 24 else "…" + a[-23:] for a in agents]  # import paths run long
    ax2.set_yticks(range(len(agents)), short)
    ax2.set_xlim(-0.02, 1.02)
    ax2.set_xlabel("IQM of final success (95% CIs)")
    for style, what in (("o", RUNS), ("s", GNGS)):  # the legend in grey: every agent's
        ax2.errorbar([], [], xerr=[[], []], fmt=style, capsize=4, color="0.4", label=what)
    ax2.legend(title="95% CI", fontsize=7, title_fontsize=7)
    ax2.set_title("Interquartile mean", fontsize=9)
    fig.tight_layout()
    paths = figures._save(fig, figdir / "compare_final")
    plt.close(fig)
    return paths
