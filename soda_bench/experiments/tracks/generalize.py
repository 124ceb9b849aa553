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
in ``out/model.zip``. The track resumes: its arguments are kept in ``out/track.json`` (another
call with other arguments on the same ``out`` is refused, naming them), and each finished part
(the SB3 agent's training and evaluation, each SODA maze) in ``out/parts/``, so an interrupted
track redoes only the part in flight. The SB3 agent's training also checkpoints as it goes
(every :data:`~..lineup.sb3.CHECKPOINT_EVERY_S` seconds, its episodes so far and the whole
model in ``out/parts/sb3-training.ckpt``), and resumes from there to the episodes and model an
uninterrupted training has.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ... import atomic
from ...errors import ConfigError, StoreError

TRACK_FILE = "track.json"
PARTS_DIR = "parts"
SB3_CHECKPOINT = "sb3-training.ckpt"  # in PARTS_DIR while the SB3 agent trains


def _part(out: Path, name: str) -> dict[str, Any] | None:
    """A finished part's result, or None: it is still to run."""
    path = out / PARTS_DIR / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _keep_part(out: Path, name: str, result: dict[str, Any]) -> dict[str, Any]:
    atomic.write_text(out / PARTS_DIR / f"{name}.json", json.dumps(result, indent=1))
    return result


def _claim(out: Path, args: dict[str, Any]) -> None:
    """Write the track's arguments to ``out``, or check them against those already there."""
    path = out / TRACK_FILE
    if path.is_file():
        before = json.loads(path.read_text())
        diff = [
            f"{k}={before.get(k)!r} there, {args.get(k)!r} here"
            for k in sorted(set(before) | set(args))
            if before.get(k) != args.get(k)
        ]
        if diff:
            raise ConfigError(
                f"{out} holds a generalisation track with other arguments ({'; '.join(diff)}); "
                "run it with the same arguments to resume it, or use another --out"
            )
        return
    atomic.write_text(path, json.dumps(args, indent=1, sort_keys=True))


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
    from ...envs.generate import parse_family
    from ...envs.registration import FAMILY_TEST, FAMILY_TRAIN
    from ..lineup.zoo import SB3_AGENTS

    # Every argument checked before the SB3 agent trains for minutes, and before the track's
    # arguments are recorded in ``out`` (a corrected command must not be refused as "other
    # arguments").
    gng_restart_every = check_int(
        "gng_restart_every", gng_restart_every, lo=0, what=" (0: one walk)"
    )
    out = Path(out)
    train, test = train or FAMILY_TRAIN, test or FAMILY_TEST
    families = {"--train": parse_family(train), "--test": parse_family(test)}
    smallest = min(f.count for f in families.values())
    eval_mazes = check_int(
        "eval_mazes", eval_mazes, lo=1, hi=smallest, what=" (the mazes of the smaller family)"
    )
    soda_mazes = check_int("soda_mazes", soda_mazes, lo=0, hi=families["--test"].count)
    # SB3 seeds numpy's global RNG, which takes seeds below 2**32.
    seed = check_int("seed", seed, lo=0, hi=2**32 - 1, what=" (SB3 seeds numpy with it)")
    for name, value in (
        ("budget_steps", budget_steps),
        ("soda_budget_steps", soda_budget_steps),
        ("gng_steps", gng_steps),
        ("max_episode_steps", max_episode_steps),
    ):
        check_int(name, value, lo=1)
    if agent not in SB3_AGENTS or SB3_AGENTS[agent][1] != "discrete":
        raise ConfigError(
            f"agent={agent!r} is not allowed; the track trains a shipped SB3 baseline on A0: "
            f"{sorted(a for a, (_, sp) in SB3_AGENTS.items() if sp == 'discrete')}"
        )
    args = {
        "agent": agent, "train": train, "test": test, "budget_steps": budget_steps,
        "eval_mazes": eval_mazes, "soda_mazes": soda_mazes,
        "soda_budget_steps": soda_budget_steps, "seed": seed, "gng_steps": gng_steps,
        "gng_restart_every": gng_restart_every, "max_episode_steps": max_episode_steps,
    }  # fmt: skip
    _claim(out, args)
    sb3_part = _part(out, "sb3")
    if sb3_part is None:
        sb3_part = _keep_part(
            out,
            "sb3",
            _train_and_evaluate(
                out, agent, train, test, budget_steps, eval_mazes, seed, max_episode_steps
            ),
        )
        # Only once the part is kept: killed before, the track resumes from the checkpoint.
        (out / PARTS_DIR / SB3_CHECKPOINT).unlink(missing_ok=True)
    result: dict[str, Any] = {
        "agent": agent,
        "train": train,
        "test": test,
        "budget_steps": budget_steps,
        "seed": seed,
        **sb3_part,
        "soda_gng_restart_every": gng_restart_every,
        "soda": _soda_per_maze(
            out,
            test,
            soda_mazes,
            soda_budget_steps,
            seed,
            gng_steps,
            gng_restart_every,
            max_episode_steps,
        ),
    }
    atomic.write_text(out / "generalize.json", json.dumps(result, indent=1))
    atomic.write_text(out / "generalize.md", format_generalize(result))
    return result


def _train_and_evaluate(
    out: Path,
    agent: str,
    train: str,
    test: str,
    budget_steps: int,
    eval_mazes: int,
    seed: int,
    max_episode_steps: int,
) -> dict[str, Any]:
    """The SB3 part: ``agent`` trained across ``train``'s mazes, then evaluated greedily on
    training and test mazes; its model saved to ``out/model.zip``."""
    import gymnasium as gym
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ...envs.registration import FAMILY_ID
    from ..lineup.sb3 import learn_recorded
    from ..lineup.zoo import SB3_AGENTS, hyperparams, sb3_env_id, with_schedules

    ckpt = out / PARTS_DIR / SB3_CHECKPOINT
    episodes, seconds_before, resume = _training_so_far(ckpt)
    t0 = time.perf_counter()

    def keep(new: list[dict[str, Any]], steps: int, blob: bytes) -> None:
        episodes.extend(new)
        header = {"episodes": episodes, "seconds": seconds_before + time.perf_counter() - t0}
        atomic.write_bytes(ckpt, json.dumps(header).encode() + b"\n" + blob)

    model = None
    if resume is None:
        torch.set_num_threads(1)
        params = hyperparams(agent, sb3_env_id("tmaze"))
        policy = params.pop("policy", "MlpPolicy")
        n_envs = int(params.pop("n_envs", 1))
        env = DummyVecEnv([lambda: gym.make(FAMILY_ID, layouts=train)] * n_envs)
        env.seed(seed)
        model = getattr(sb3, SB3_AGENTS[agent][0])(
            policy, env, seed=seed, device="cpu", verbose=0, **with_schedules(params)
        )
    model, recorder = learn_recorded(model, budget_steps, checkpoint=keep, resume=resume)
    seconds = seconds_before + time.perf_counter() - t0
    episodes.extend(recorder.episodes)
    model.get_env().close()
    atomic.write_with(out / "model.zip", model.save)
    return {
        "train_seconds": seconds,
        "training_episodes": len(episodes),
        "training_success": float(np.mean([e["success"] for e in episodes[-200:]]))
        if episodes
        else None,
        "eval_train": _evaluate(model, train, eval_mazes, max_episode_steps),
        "eval_test": _evaluate(model, test, eval_mazes, max_episode_steps),
    }


def _training_so_far(ckpt: Path) -> tuple[list[dict[str, Any]], float, Any]:
    """The SB3 training's episodes, seconds and checkpoint so far (none yet: [], 0, None);
    a StoreError naming the file where it cannot be read."""
    from ..lineup.sb3 import read_sb3_checkpoint

    if not ckpt.is_file():
        return [], 0.0, None
    data = ckpt.read_bytes()
    try:
        end = data.index(b"\n")
        header = json.loads(data[:end])
        return (
            list(header["episodes"]),
            float(header["seconds"]),
            read_sb3_checkpoint(data[end + 1 :]),
        )
    except (ValueError, KeyError, TypeError) as err:
        raise StoreError(
            ckpt,
            f"cannot be read ({type(err).__name__}: {err}); delete it to train the SB3 agent "
            "again from its seed (to the same episodes)",
        ) from None


def _soda_per_maze(
    out: Path,
    test: str,
    mazes: int,
    budget: int,
    seed: int,
    gng_steps: int,
    restart_every: int,
    max_episode_steps: int,
) -> list[dict[str, Any]]:
    """SODA A1 from scratch on each of the first ``mazes`` test mazes, its GNG its own (its
    walk restarted at a uniformly drawn free pose every ``restart_every`` steps, if > 0), its
    episodes held to the SB3 agent's limit; each maze's row kept as a part when it ends."""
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
    for i in range(min(mazes, family.count)):
        done = _part(out, f"soda-{i}")
        if done is not None:
            rows.append(done)
            continue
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
            ScanEnv(MazeConfig(layout=spec), max_episode_steps=max_episode_steps),
            FeatureMap(np.array(gng.W)),
            condition="A1",
            seed=seed,
        )
        episodes = []
        while agent.steps_done < budget:
            st, _ = agent.run_episode()
            episodes.append((st.steps, st.success))
        steps = np.array([e[0] for e in episodes])
        success = np.array([e[1] for e in episodes], dtype=float)
        k = final_block(len(success))
        row = {
            "layout": spec,
            "episodes": len(episodes),
            "final_success": float(success[-k:].mean()),
            "learned_at_steps": learned_at(steps, success),
        }
        rows.append(_keep_part(out, f"soda-{i}", row))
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
