"""``soda-bench generalize``: the generalisation track, train and test mazes kept apart (as
Procgen splits its levels).

Protocol:

* **SB3, across mazes.** One agent is trained on the training family (``MazeFamily-v0``'s
  levels, each episode a maze drawn from them) for ``budget_steps`` primitive steps, then
  evaluated, greedily (``deterministic=True``), for one episode on each of ``eval_mazes``
  training mazes and of ``eval_mazes`` held-out test mazes (a maze's start is fixed and the
  env deterministic, so one greedy episode is the policy's whole behaviour there). Reported:
  the share of mazes completed and the mean steps of completed episodes, train and test; the
  gap between them is what the agent did not generalise.
* **SODA, per maze.** SODA's state is a GNG trained on one maze's walk: it does not carry
  over to another maze. Its track is therefore learning from scratch on each test maze: for
  each of the first ``soda_mazes`` test mazes, a GNG of its own and an A1 run of
  ``soda_budget_steps``; reported, the share of its last 10% of episodes completed, and of the
  runs that learned (0.9 over 25 episodes). ``gng_restart_every`` restarts each GNG's walk at
  a uniformly drawn free pose (``docs/paper.md``'s ablation: a walk that covers the maze).

Everything lands in ``out/generalize.json`` and ``out/generalize.md``; the trained SB3 model
in ``out/model.zip``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ... import atomic


def _evaluate(model: Any, family: str, n: int, max_steps: int) -> dict[str, Any]:
    import gymnasium as gym

    from ...envs.registration import FAMILY_ID

    env = gym.make(FAMILY_ID, layouts=family, max_episode_steps=max_steps)
    results = []
    for i in range(n):
        obs, info = env.reset(options={"layout": i})
        layout = info["layout"]
        done, steps, success = False, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = env.step(int(action))
            steps += 1
            done, success = term or trunc, bool(term)
        results.append({"layout": layout, "success": success, "steps": steps})
    env.close()
    ok = [r["steps"] for r in results if r["success"]]
    return {
        "mazes": n,
        "completed": float(np.mean([r["success"] for r in results])),
        "steps_completed": float(np.mean(ok)) if ok else None,
        "episodes": results,
    }


def generalize(
    out: str | Path,
    *,
    agent: str = "ppo",
    train: str | None = None,
    test: str | None = None,
    budget_steps: int = 2_000_000,
    eval_mazes: int = 20,
    soda_mazes: int = 5,
    soda_budget_steps: int = 2_000_000,
    seed: int = 0,
    gng_steps: int = 500_000,
    gng_restart_every: int = 0,
    max_episode_steps: int = 10_000,
) -> dict[str, Any]:
    """Run the track (module docstring) into ``out``."""
    from ...agents.checks import check_int

    # Checked before the SB3 agent trains for minutes, not after.
    gng_restart_every = check_int(
        "gng_restart_every", gng_restart_every, lo=0, what=" (0: one walk)"
    )
    import gymnasium as gym
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ...envs.registration import FAMILY_ID, FAMILY_TEST, FAMILY_TRAIN
    from ..lineup.sb3 import _callback_class
    from ..lineup.zoo import SB3_AGENTS, hyperparams, sb3_env_id, with_schedules

    out = Path(out)
    train, test = train or FAMILY_TRAIN, test or FAMILY_TEST
    if agent not in SB3_AGENTS or SB3_AGENTS[agent][1] != "discrete":
        from ...errors import ConfigError

        raise ConfigError(
            f"agent={agent!r} is not allowed; the track trains a shipped SB3 baseline on A0: "
            f"{sorted(a for a, (_, sp) in SB3_AGENTS.items() if sp == 'discrete')}"
        )
    torch.set_num_threads(1)
    params = hyperparams(agent, sb3_env_id("tmaze"))
    policy = params.pop("policy", "MlpPolicy")
    n_envs = int(params.pop("n_envs", 1))
    env = DummyVecEnv([lambda: gym.make(FAMILY_ID, layouts=train)] * n_envs)
    env.seed(seed)
    model = getattr(sb3, SB3_AGENTS[agent][0])(
        policy, env, seed=seed, device="cpu", verbose=0, **with_schedules(params)
    )
    t0 = time.perf_counter()
    recorder = _callback_class()(budget_steps)
    model.learn(total_timesteps=budget_steps, callback=recorder)
    seconds = time.perf_counter() - t0
    env.close()
    model.save(out / "model.zip")
    result: dict[str, Any] = {
        "agent": agent,
        "train": train,
        "test": test,
        "budget_steps": budget_steps,
        "seed": seed,
        "train_seconds": seconds,
        "training_episodes": len(recorder.episodes),
        "training_success": float(np.mean([e["success"] for e in recorder.episodes[-200:]]))
        if recorder.episodes
        else None,
        "eval_train": _evaluate(model, train, eval_mazes, max_episode_steps),
        "eval_test": _evaluate(model, test, eval_mazes, max_episode_steps),
        "soda_gng_restart_every": gng_restart_every,
        "soda": _soda_per_maze(
            test, soda_mazes, soda_budget_steps, seed, gng_steps, gng_restart_every
        ),
    }
    atomic.write_text(out / "generalize.json", json.dumps(result, indent=1))
    atomic.write_text(out / "generalize.md", format_generalize(result))
    return result


def _soda_per_maze(
    test: str, mazes: int, budget: int, seed: int, gng_steps: int, restart_every: int
) -> list[dict[str, Any]]:
    """SODA A1 from scratch on each of the first ``mazes`` test mazes, its GNG its own (its
    walk restarted at a uniformly drawn free pose every ``restart_every`` steps, if > 0)."""
    from ...agents.features import FeatureMap
    from ...agents.soda import SodaAgent
    from ...envs.config import MazeConfig
    from ...envs.generate import parse_family
    from ...envs.scan_env import ScanEnv
    from ..analysis.learning import learned_at
    from ..analysis.report import final_block
    from ..running.gng_train import train_feature_map

    family = parse_family(test)
    rows = []
    for i in range(min(mazes, len(family))):
        spec = family[i]
        gng, _ = train_feature_map(
            config="calibrated",
            seed=seed,
            steps=gng_steps,
            restart_every=restart_every,
            layout=spec,
            progress=False,
        )
        agent = SodaAgent(
            ScanEnv(MazeConfig(layout=spec)), FeatureMap(np.array(gng.W)), condition="A1", seed=seed
        )
        episodes = []
        while agent.steps_done < budget:
            st, _ = agent.run_episode()
            episodes.append((st.steps, st.success))
        steps = np.array([e[0] for e in episodes])
        success = np.array([e[1] for e in episodes], dtype=float)
        k = final_block(len(success))
        rows.append(
            {
                "layout": spec,
                "episodes": len(episodes),
                "final_success": float(success[-k:].mean()),
                "learned_at_steps": learned_at(steps, success),
            }
        )
    return rows


def format_generalize(r: dict[str, Any]) -> str:
    def steps(x: float | None) -> str:
        return "—" if x is None else f"{x:.0f}"

    tr, te = r["eval_train"], r["eval_test"]
    lines = [
        f"{r['agent']} trained on `{r['train']}` for {r['budget_steps']:,} primitive steps "
        f"(seed {r['seed']}, {r['train_seconds'] / 60:.0f} min, {r['training_episodes']} "
        "episodes), one greedy episode a maze:",
        "",
        "| mazes | completed | steps (completed episodes) |",
        "|---|---:|---:|",
        f"| {tr['mazes']} training mazes | {tr['completed']:.2f} | "
        f"{steps(tr['steps_completed'])} |",
        f"| {te['mazes']} held-out test mazes (`{r['test']}`) | {te['completed']:.2f} | "
        f"{steps(te['steps_completed'])} |",
        "",
        f"SODA A1, from scratch on each test maze ({len(r['soda'])} of them), its own GNG"
        + (
            f" (its walk restarted every {k:,} steps):"
            if (k := r.get("soda_gng_restart_every", 0))
            else ":"
        ),
        "",
        "| maze | episodes | final success | learned at (primitive steps) |",
        "|---|---:|---:|---:|",
    ]
    for s in r["soda"]:
        at = "—" if s["learned_at_steps"] is None else f"{s['learned_at_steps'] / 1e6:.2f} M"
        lines.append(f"| `{s['layout']}` | {s['episodes']} | {s['final_success']:.2f} | {at} |")
    return "\n".join(lines) + "\n"
