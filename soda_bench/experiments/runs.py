"""What one run does, in whichever worker process runs it.

A run is one (agent, GNG seed, run index). A SODA run restores its last checkpoint from the
store, plays the remaining episodes and commits them in batches together with a new
checkpoint, so that a run killed at any moment resumes where its last batch ended and ends with
exactly the episodes an uninterrupted run has: the same ones, bit for bit (episode starts are
seeded by (run seed, episode), the learner's RNG state is in the checkpoint). A
stable-baselines3 run trains from its seed and commits all its episodes when it ends.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..agents.features import FeatureMap
from ..agents.soda import SodaAgent
from ..envs.config import MazeConfig
from ..envs.scan_env import ScanEnv
from .config import config_from_json
from .sb3 import is_sb3, train_sb3
from .store import Store

DB_NAME = "results.sqlite"


@dataclass(frozen=True)
class RunSpec:
    run_id: str
    condition: str
    gng_seed: int
    run_index: int
    run_seed: int
    gng_path: str
    db_path: str
    config_json: str


def pack_checkpoint(agent: SodaAgent) -> bytes:
    state = agent.state_dict()
    buf = io.BytesIO()
    meta = {k: state[k] for k in ("rng", "episodes_done", "steps_done")}
    np.savez(buf, Q=state["Q"], meta=np.array(json.dumps(meta)))
    return buf.getvalue()


def unpack_checkpoint(blob: bytes) -> dict[str, Any]:
    with np.load(io.BytesIO(blob)) as data:
        meta = json.loads(str(data["meta"]))
        return {"Q": data["Q"], **meta}


def _episode_row(
    spec: RunSpec,
    episode: int,
    return_: float,
    steps: int,
    decisions: int,
    collisions: int,
    success: bool,
    truncated: bool,
    wall_time: float,
) -> tuple[Any, ...]:
    """One row of the store's episodes table (``EPISODE_COLUMNS`` order)."""
    return (
        spec.run_id,
        spec.condition,
        spec.gng_seed,
        spec.run_seed,
        episode,
        return_,
        steps,
        decisions,
        collisions,
        int(success),
        int(truncated),
        wall_time,
    )


def run_agent(spec: RunSpec, *, stop_after: int | None = None) -> int:
    """Play a run's remaining episodes into the store; returns the episodes it played.
    ``stop_after`` (tests) stops after that many episodes, as a kill would."""
    cfg = config_from_json(spec.config_json)
    with Store(spec.db_path) as store:
        features = stored_features(store, spec.gng_seed)
    env = ScanEnv(MazeConfig(layout=cfg.layout), max_episode_steps=cfg.max_episode_steps)
    agent = SodaAgent(
        env,
        features,
        condition=spec.condition,
        sarsa=cfg.sarsa,
        options=cfg.options,
        seed=spec.run_seed,
    )
    played = 0
    with Store(spec.db_path) as store:
        if store.run_finished(spec.run_id):
            return 0
        done, blob = store.run_state(spec.run_id)
        if blob is not None:
            agent.load_state_dict(unpack_checkpoint(blob))
        if agent.episodes_done != done:
            raise RuntimeError(
                f"run {spec.run_id}: checkpoint covers {agent.episodes_done} episodes, "
                f"the store {done}"
            )
        batch: list[tuple[Any, ...]] = []
        budget = cfg.budget_steps or None
        while agent.episodes_done < cfg.episodes:
            st, _ = agent.run_episode()
            batch.append(
                _episode_row(
                    spec,
                    st.episode,
                    st.return_,
                    st.steps,
                    st.decisions,
                    st.collisions,
                    st.success,
                    st.truncated,
                    st.wall_time,
                )
            )
            played += 1
            last = agent.episodes_done >= cfg.episodes or (
                budget is not None and agent.steps_done >= budget
            )
            if len(batch) >= cfg.checkpoint_every or last:
                store.commit_batch(
                    spec.run_id, batch, pack_checkpoint(agent), agent.episodes_done, finished=last
                )
                batch = []
            if last or (stop_after is not None and played >= stop_after):
                break
    return played


def run_spec(spec: RunSpec) -> int:
    """The job of one run: a SODA agent or a stable-baselines3 agent."""
    return run_sb3(spec) if is_sb3(spec.condition) else run_agent(spec)


def run_sb3(spec: RunSpec) -> int:
    """An SB3 experiment run: train, then commit all its episodes in one transaction."""
    cfg = config_from_json(spec.config_json)
    with Store(spec.db_path) as store:
        if store.run_finished(spec.run_id):
            return 0
        features = stored_features(store, spec.gng_seed)

    def report(steps: int) -> None:
        with Store(spec.db_path) as store:
            store.set_steps_done(spec.run_id, steps)

    episodes = train_sb3(
        spec.condition,
        layout=cfg.layout,
        seed=spec.run_seed,
        budget_steps=cfg.budget_steps,
        max_episode_steps=cfg.max_episode_steps,
        gng_path=features,
        options=cfg.options,
        gamma=cfg.sarsa.gamma,
        report=report,
    )
    rows = [
        _episode_row(
            spec,
            i,
            e["return"],
            e["steps"],
            e["decisions"],
            e["collisions"],
            e["success"],
            e["truncated"],
            e["wall_time"],
        )
        for i, e in enumerate(episodes)
    ]
    with Store(spec.db_path) as store:
        store.commit_batch(spec.run_id, rows, b"", len(rows), finished=True)
    return len(rows)


def stored_features(store: Store, gng_seed: int) -> FeatureMap:
    """The feature map of GNG ``gng_seed`` as the store holds it."""
    blob = store.artifact(f"gng-{gng_seed}.npz")
    if blob is None:
        raise ValueError(f"{store.path} holds no GNG for seed {gng_seed}")
    with np.load(io.BytesIO(blob)) as data:
        return FeatureMap(data["prototypes"])
