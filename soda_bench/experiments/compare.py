"""``soda-bench compare``: final-performance statistics per agent, from the store."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from . import figures
from .report import _open, run_scores
from .stats import bootstrap_ci, iqm, performance_profile, probability_of_improvement_ci


def final_scores(results: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Per agent: each run's final success rate and mean return (its last 10% of episodes),
    its episode count and the primitive steps it used."""
    store, cfg = _open(results)
    out = {}
    with store:
        for agent in cfg.conditions:
            runs = run_scores(store, agent)
            if runs:
                out[agent] = {
                    key: np.array([r[key] for _, r in sorted(runs.items())])
                    for key in ("success", "return", "episodes", "steps")
                }
    return out


def compare(results: str | Path, *, plots: bool = True, seed: int = 0) -> dict[str, Any]:
    results = Path(results)
    scores = final_scores(results)
    rows = []
    for agent, s in scores.items():
        rows.append(
            {
                "agent": agent,
                "runs": len(s["success"]),
                "success": bootstrap_ci(s["success"], iqm, seed=seed),
                "return": bootstrap_ci(s["return"], iqm, seed=seed),
                "success_mean": float(s["success"].mean()),
                "steps": float(s["steps"].mean()),
                "episodes": float(s["episodes"].mean()),
            }
        )
    # Probability of improvement of the reference agent (SODA A1 when present) over each other.
    ref = "A1" if "A1" in scores else next(iter(scores))
    pairs = []
    for a, b in ((ref, other) for other in scores if other != ref):
        pairs.append(
            {
                "x": a,
                "y": b,
                "n": (len(scores[a]["success"]), len(scores[b]["success"])),
                "p": probability_of_improvement_ci(
                    scores[a]["success"], scores[b]["success"], seed=seed
                ),
            }
        )
    written = []
    if plots:
        written = _plots(results / "figures", scores, seed)
    return {"rows": rows, "pairs": pairs, "figures": [str(p) for p in written]}


def format_comparison(result: dict[str, Any]) -> str:
    lines = [
        "Final performance: each run's mean over its last 10% of episodes; IQM over runs with "
        "95% stratified-bootstrap intervals; n = runs per agent. Runs that share a GNG are "
        "resampled as independent, so with few GNGs the intervals understate GNG-to-GNG spread.",
        f"{'agent':12s} {'n':>3s}  {'IQM success [95% CI]':28s} {'IQM return [95% CI]':32s}"
        f" {'steps/run':>11s} {'episodes':>8s}",
    ]
    for r in result["rows"]:
        s, g = r["success"], r["return"]
        lines.append(
            f"{r['agent']:12s} {r['runs']:3d}  {s.estimate:6.3f} [{s.low:6.3f}, {s.high:6.3f}]"
            f"{'':6s} {g.estimate:9.1f} [{g.low:9.1f}, {g.high:9.1f}]"
            f" {r['steps']:11.3g} {r['episodes']:8.0f}"
        )
    for p in result["pairs"]:
        i = p["p"]
        lines.append(
            f"P({p['x']} > {p['y']}) on final success = {i.estimate:.3f} "
            f"[{i.low:.3f}, {i.high:.3f}] (n = {p['n'][0]} and {p['n'][1]} runs)"
        )
    return "\n".join(lines)


def _plots(figdir: Path, scores: dict[str, dict[str, np.ndarray]], seed: int) -> list[Path]:
    plt = figures._pyplot()
    figdir.mkdir(parents=True, exist_ok=True)
    agents = list(scores)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2))
    taus = np.linspace(0, 1, 101)
    colors = {a: figures.COLORS[k % len(figures.COLORS)] for k, a in enumerate(agents)}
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
        ci = bootstrap_ci(scores[agent]["success"], iqm, seed=seed)
        ax2.errorbar(
            [ci.estimate],
            [k],
            xerr=[[ci.estimate - ci.low], [ci.high - ci.estimate]],
            fmt="o",
            capsize=4,
            color=colors[agent],
        )
    ax2.set_yticks(range(len(agents)), agents)
    ax2.set_xlim(-0.02, 1.02)
    ax2.set_xlabel("IQM of final success (95% CI)")
    ax2.set_title("Interquartile mean", fontsize=9)
    fig.tight_layout()
    paths = figures._save(fig, figdir / "compare_final")
    plt.close(fig)
    return paths
