"""What an SB3 run's policy was at each checkpoint it wrote: a run that rises and collapses,
looked at from the inside (docs/baselines.md, "Why the tuned PPO collapses")::

    python -m soda_bench.measure.sb3_snapshots watch RESULTS --to DIR [--every 60]
    python -m soda_bench.measure.sb3_snapshots look DIR [--results RESULTS] [--episodes 16]
    python -m soda_bench.measure.sb3_snapshots probe --to DIR --seed SEED --stop STEPS
        [--agent ppo] [--release 2] [--budget 13000000] [--activation relu] [--normalize]
        [--every 120]

A store keeps each running SB3 run's latest checkpoint only (every 10 minutes of training;
:mod:`soda_bench.experiments.lineup.sb3`). ``watch`` runs beside ``soda-bench reproduce`` and
copies each new one to ``DIR`` as ``RUN-epEPISODES-DIGEST.ckpt`` (read-only: the store is
never written). ``look`` prints a row a snapshot: its primitive steps and episodes, the learning
rate then, what SB3's last update logged (the policy's entropy, the approximate KL, the clip
fraction, the value function's explained variance), and the policy played on fresh episodes
of the run's own vector env (``--episodes`` of them, the run's step limit; sampled actions as
in training, and greedy ones): success, steps and collision-free steps, the mean entropy
and largest action probability over the states it visited, and over the sampled play's first
four rollouts the spread of its value estimates and of the GAE advantages PPO would compute
from them (before it normalises them per minibatch), and the share of the critic's last
hidden units that are frozen there (an output that varies by less than 1e-6 over those
states: a saturated tanh, a dead ReLU). With ``--results``, the run's own
success over the 100 episodes it finished before the snapshot.

``probe`` trains a shipped baseline (its ``baselines/`` entry of ``--release``; with
``--activation``, its networks' activation swapped; with ``--normalize``, the zoo's
VecNormalize added) on the T-maze with run seed ``--seed``
and ``--budget`` (which sets its schedules: a tuning trial's 6.5 M replays that trial),
writing a checkpoint every ``--every`` seconds of training into ``DIR`` as
``NAME-epSTEPSk-EPISODES.ckpt`` (NAME: agent, activation, seed), until ``--stop`` primitive
steps: ``look`` reads them.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import math
import pickle
import sqlite3
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..experiments.lineup.sb3 import read_sb3_checkpoint
from ..experiments.records.runs import DB_NAME

LOGGED = ("entropy_loss", "approx_kl", "clip_fraction", "explained_variance")
ADV_ROLLOUTS = 4  # rollouts of the sampled play whose advantages are measured


def _read_only(results: Path) -> sqlite3.Connection:
    """Store ``results``'s database, opened read-only: a running store is never written."""
    return sqlite3.connect(f"file:{results / DB_NAME}?mode=ro", uri=True)


def watch(results: Path, to: Path, every_s: float = 60.0, *, once: bool = False) -> int:
    """Copy each new checkpoint of an unfinished run in store ``results`` into ``to``; until
    interrupted (``once``: one pass). Returns how many it copied."""
    to.mkdir(parents=True, exist_ok=True)
    seen = {p.stem.rsplit("-", 1)[-1] for p in to.glob("*.ckpt")}
    copied = 0
    while True:
        con = _read_only(results)
        try:
            rows = con.execute(
                "select run_id, episodes_done, checkpoint from runs "
                "where checkpoint is not null and finished is null"
            ).fetchall()
        finally:
            con.close()
        for run_id, done, blob in rows:
            digest = hashlib.sha256(blob).hexdigest()[:12]
            if digest in seen:
                continue
            seen.add(digest)
            (to / f"{run_id}-ep{done:05d}-{digest}.ckpt").write_bytes(blob)
            copied += 1
        if once:
            return copied
        time.sleep(every_s)


def _play(model: Any, episodes: int, *, deterministic: bool) -> dict[str, float]:
    """The policy of ``model`` on ``episodes`` fresh episodes of its own vector env (its
    robots restarted from seeds 0.., learning off): success, steps, collision-free share,
    and the policy's entropy and largest action probability over the states it visited."""
    import torch

    torch.manual_seed(0)  # the sampled actions: the same table every time
    env = model.env
    n = env.num_envs
    env.seed(0)
    obs = env.reset()
    ended: list[tuple[bool, int]] = []
    steps = np.zeros(n, dtype=np.int64)
    clear = 0
    total = 0
    ent_sum = top_sum = 0.0
    # The first ADV_ROLLOUTS rollouts' rewards and values: the advantages PPO would compute.
    window = ADV_ROLLOUTS * getattr(model, "n_steps", 0)
    rewards: list[np.ndarray] = []
    values: list[np.ndarray] = []
    starts: list[np.ndarray] = []
    seen: list[Any] = []  # the observations of that window
    while len(ended) < episodes or len(rewards) < window:
        with torch.no_grad():
            t = torch.as_tensor(obs)
            dist = model.policy.get_distribution(t).distribution
            probs = dist.probs
            ent_sum += float(dist.entropy().sum())
            top_sum += float(probs.max(dim=1).values.sum())
            a = probs.argmax(dim=1) if deterministic else dist.sample()
            if len(rewards) < window:
                values.append(model.policy.predict_values(t).numpy().ravel())
                seen.append(t)
        obs, r, dones, infos = env.step(a.numpy())
        if len(rewards) < window:
            rewards.append(r.copy())
            starts.append(dones.copy())
            if len(rewards) == window:  # the bootstrap: the value where the window ends
                with torch.no_grad():
                    values.append(model.policy.predict_values(torch.as_tensor(obs)).numpy().ravel())
        steps += 1
        total += n
        clear += sum(not info.get("collided", False) for info in infos)
        for i in np.flatnonzero(dones):
            ended.append((bool(infos[i].get("is_success", False)), int(steps[i])))
            steps[i] = 0
    got = ended[:episodes]
    out = {
        "success": float(np.mean([s for s, _ in got])),
        "steps": float(np.mean([k for _, k in got])),
        "clear": clear / total,
        "entropy": ent_sum / total,
        "top": top_sum / total,
    }
    if window and len(rewards) == window:
        v = np.array(values)
        adv = _gae(model, np.array(rewards), v, np.array(starts))
        out["adv_std"] = float(adv.std())
        out["value_std"] = float(v.std())  # a critic that tells states apart, or a constant
        out["frozen"] = _frozen_units(model, torch.cat(seen))
    return out


def _frozen_units(model: Any, obs: Any) -> float:
    """The share of the critic's last hidden units whose output varies by less than 1e-6 over
    the states ``obs``: a saturated tanh or a dead ReLU, which tells no state from another
    (NaN for a policy without SB3's separate value network)."""
    import torch

    extractor = getattr(model.policy, "mlp_extractor", None)
    net = getattr(extractor, "value_net", None)
    if net is None or len(net) == 0:
        return math.nan
    with torch.no_grad():
        h = net(model.policy.extract_features(obs))
    return float((h.std(dim=0) < 1e-6).float().mean())


def _gae(model: Any, rewards: np.ndarray, values: np.ndarray, dones: np.ndarray) -> np.ndarray:
    """GAE(γ, λ) advantages as SB3's RolloutBuffer computes them (``values`` one row longer
    than ``rewards``: the bootstrap; an episode's end cuts the sum), before PPO normalises
    them per minibatch."""
    gamma, lam = model.gamma, model.gae_lambda
    adv = np.zeros_like(rewards)
    last = np.zeros(rewards.shape[1])
    for t in reversed(range(len(rewards))):
        live = 1.0 - dones[t]
        delta = rewards[t] + gamma * values[t + 1] * live - values[t]
        last = delta + gamma * lam * live * last
        adv[t] = last
    return adv


def _run_success(results: Path, run_id: str, episodes_done: int, last: int = 100) -> float:
    """The run's success over the ``last`` episodes it had finished at a snapshot."""
    con = _read_only(results)
    try:
        rows = con.execute(
            "select success from episodes where run_id = ? and episode < ? "
            "order by episode desc limit ?",
            (run_id, episodes_done, last),
        ).fetchall()
    finally:
        con.close()
    return float(np.mean([r[0] for r in rows])) if rows else math.nan


def look(snapshots: Path, *, results: Path | None = None, episodes: int = 16) -> list[dict]:
    """A row a snapshot in ``snapshots`` (in the order the run wrote them)."""
    import torch

    torch.set_num_threads(1)  # as the runs
    rows = []
    for path in sorted(snapshots.glob("*.ckpt")):
        ck = read_sb3_checkpoint(path.read_bytes())
        model = pickle.loads(ck.state)["model"]
        run_id = path.stem.rsplit("-ep", 1)[0]
        logged = model._logger.name_to_value
        row: dict[str, Any] = {
            "run": run_id,
            "steps": ck.steps_done,
            "episodes": ck.episodes_done,
            "lr": float(model.lr_schedule(model._current_progress_remaining)),
            **{k: float(logged.get(f"train/{k}", math.nan)) for k in LOGGED},
        }
        if results is not None:
            row["run_success"] = _run_success(results, run_id, ck.episodes_done)
        for how, det in (("sampled", False), ("greedy", True)):
            for k, v in _play(model, episodes, deterministic=det).items():
                row[f"{how}_{k}"] = v
        rows.append(row)
    return rows


class _Stop(Exception):
    """Raised by the probe's checkpoint sink once it has trained far enough."""


def probe(
    to: Path,
    *,
    seed: int,
    stop: int,
    agent: str = "ppo",
    release: int | None = None,
    budget: int = 13_000_000,
    activation: str | None = None,
    normalize: bool = False,
    every_s: float = 120.0,
    max_episode_steps: int = 10_000,
) -> tuple[list[Path], list[dict[str, Any]]]:
    """Train ``agent`` (a shipped baseline, as ``release`` shipped it; ``activation``: its
    activation swapped; ``normalize``: the zoo's VecNormalize added) for ``stop`` primitive
    steps of a ``budget``-step run on the T-maze with run seed ``seed``, a checkpoint every
    ``every_s`` seconds into ``to``. Returns the checkpoints written and the episodes
    finished before the last."""
    from dataclasses import replace
    from types import MappingProxyType

    from ..experiments.lineup.registry import bind
    from ..experiments.lineup.sb3 import train_sb3
    from ..experiments.lineup.zoo import BASELINES_RELEASE, read_policy_kwargs

    entry = bind(agent, layout="tmaze", baselines_release=release or BASELINES_RELEASE)
    params = dict(entry.hyperparameters or {})
    act = "default"
    if activation is not None:
        kwargs = {"policy_kwargs": {**params.get("policy_kwargs", {}), "activation_fn": activation}}
        read_policy_kwargs(kwargs, where="--activation")
        params["policy_kwargs"] = kwargs["policy_kwargs"]
        act = kwargs["policy_kwargs"]["activation_fn"].removeprefix("nn.").lower()
    if normalize:  # the zoo's VecNormalize of observations and rewards
        params["normalize"] = True
        act += "-normalized"
    entry = replace(entry, hyperparameters=MappingProxyType(params))
    to.mkdir(parents=True, exist_ok=True)
    name = f"{agent}-{act}-s{seed}"
    written: list[Path] = []
    finished: list[dict[str, Any]] = []

    def sink(episodes: list[dict[str, Any]], steps: int, blob: bytes) -> None:
        finished.extend(episodes)
        path = to / f"{name}-ep{steps // 1000:06d}k-{len(finished):04d}.ckpt"
        path.write_bytes(blob)
        written.append(path)
        if steps >= stop:
            raise _Stop

    with contextlib.suppress(_Stop):
        train_sb3(
            entry,
            layout="tmaze",
            seed=seed,
            budget_steps=budget,
            max_episode_steps=max_episode_steps,
            checkpoint=sink,
            checkpoint_every_s=every_s,
        )
    return written, finished


def format_rows(rows: list[dict]) -> str:
    head = (
        "run            steps  eps      lr    H(upd)    KL   clip  expl.var  run_succ | "
        "sampled: succ  steps  clear  H    top  adv.sd    V.sd frozen | greedy: succ  steps  clear"
    )
    out = [head]
    for r in rows:
        out.append(
            f"{r['run']:<12} {r['steps'] / 1e6:6.2f}M {r['episodes']:5d} {r['lr']:.2e} "
            f"{-r['entropy_loss']:6.3f} {r['approx_kl']:6.4f} {r['clip_fraction']:5.3f} "
            f"{r['explained_variance']:8.3f} {r.get('run_success', math.nan):8.2f} | "
            f"{r['sampled_success']:13.2f} {r['sampled_steps']:6.0f} {r['sampled_clear']:6.2f} "
            f"{r['sampled_entropy']:4.2f} {r['sampled_top']:5.2f} "
            f"{r.get('sampled_adv_std', math.nan):7.4f} "
            f"{r.get('sampled_value_std', math.nan):7.4f} "
            f"{r.get('sampled_frozen', math.nan):6.2f} | "
            f"{r['greedy_success']:12.2f} {r['greedy_steps']:6.0f} {r['greedy_clear']:6.2f}"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    w = sub.add_parser("watch", help="copy each new SB3 checkpoint of a running store")
    w.add_argument("results", type=Path)
    w.add_argument("--to", type=Path, required=True)
    w.add_argument("--every", type=float, default=60.0, help="seconds between looks")
    lk = sub.add_parser("look", help="a row a copied checkpoint")
    lk.add_argument("snapshots", type=Path)
    lk.add_argument("--results", type=Path, default=None)
    lk.add_argument("--episodes", type=int, default=16)
    pr = sub.add_parser("probe", help="train a shipped baseline, a checkpoint now and then")
    pr.add_argument("--to", type=Path, required=True)
    pr.add_argument("--seed", type=int, required=True)
    pr.add_argument("--stop", type=int, required=True, help="primitive steps to train")
    pr.add_argument("--agent", default="ppo")
    pr.add_argument("--release", type=int, default=None, help="baselines release (newest)")
    pr.add_argument("--budget", type=int, default=13_000_000, help="the run's budget")
    pr.add_argument("--activation", default=None, help="swap the networks' activation")
    pr.add_argument("--normalize", action="store_true", help="add the zoo's VecNormalize")
    pr.add_argument("--every", type=float, default=120.0, help="seconds between checkpoints")
    args = p.parse_args(argv)
    if args.what == "probe":
        probe(
            args.to, seed=args.seed, stop=args.stop, agent=args.agent, release=args.release,
            budget=args.budget, activation=args.activation, normalize=args.normalize,
            every_s=args.every,
        )  # fmt: skip
    elif args.what == "watch":
        watch(args.results, args.to, args.every)
    else:
        print(format_rows(look(args.snapshots, results=args.results, episodes=args.episodes)))


if __name__ == "__main__":
    main()
