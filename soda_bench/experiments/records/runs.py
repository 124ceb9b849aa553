"""What one run does, in whichever worker process (or Ray node) runs it.

A run is one (agent, GNG seed, run index). Workers never open the store or the results
directory: the driver sends a :class:`Batch` (the run, its GNG's prototypes, its last
checkpoint) and gets back a :class:`BatchResult` (the next ``checkpoint_every`` episodes and the
checkpoint after them), which it commits in one transaction. So a run killed at any moment
resumes where its last committed batch ended and ends with exactly the episodes an
uninterrupted run has: the same ones, bit for bit (episode starts are seeded by (run seed,
episode), the learner's RNG state is in the checkpoint). A stable-baselines3 run is one batch
that commits as it goes: every :data:`~..lineup.sb3.CHECKPOINT_EVERY_S` seconds it sends its
new episodes and a checkpoint of its whole model through the worker's progress channel, the
driver commits them as it commits a SODA batch, and a run resumed from one goes on to the
uninterrupted run's episodes (where there is no progress channel, as on Ray, it trains
uncheckpointed). A plugin agent's run (:mod:`.plugins`) is one batch that trains from its seed
and returns all its episodes when it ends.
"""

from __future__ import annotations

import io
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from ...agents.checkpoint import pack_checkpoint, unpack_checkpoint
from ...agents.features import FeatureMap
from ...agents.soda import Condition, SodaAgent
from ...envs.scan_env import ScanEnv
from ...errors import StoreError
from ..design.config import ExperimentConfig, config_from_json
from ..lineup.agent_env import TrainedRun
from ..lineup.registry import AgentEntry, bind
from ..lineup.sb3 import SB3Checkpoint, read_sb3_checkpoint
from ..lineup.trainers import trainer_for

DB_NAME = "results.sqlite"


@dataclass(frozen=True)
class RunSpec:
    run_id: str
    condition: str
    gng_seed: int
    run_index: int
    run_seed: int
    config_json: str


def plan(cfg: ExperimentConfig) -> list[RunSpec]:
    """Every run of the experiment ``cfg`` (its id, GNG and seed), by agent, GNG seed, then
    run index."""
    cfg_json = cfg.to_json()
    return [
        RunSpec(
            run_id=f"{condition}-g{g}-r{r}",
            condition=condition,
            gng_seed=g,
            run_index=r,
            run_seed=cfg.run_seed(g, r),
            config_json=cfg_json,
        )
        for condition in cfg.conditions
        for g in cfg.gng_seeds()
        for r in range(cfg.runs_per_gng)
    ]


@dataclass(frozen=True)
class Batch:
    """A run's next batch, as a worker gets it: everything it needs, no paths."""

    spec: RunSpec
    prototypes: np.ndarray  # the run's GNG, as the store holds it
    episodes_done: int
    checkpoint: bytes | None


@dataclass(frozen=True)
class BatchResult:
    """What a batch played: episode rows (``store.EPISODE_COLUMNS``) and the checkpoint
    after them."""

    run_id: str
    rows: list[tuple[Any, ...]]
    checkpoint: bytes
    episodes_done: int
    finished: bool
    steps_spent: int = 0  # primitive steps the run has spent so far (all its batches)
    outcome: str | None = None  # how a one-batch run broke the protocol (agent_env.OUTCOMES)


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


# A worker keeps the agents of its last few runs, so that the next batch of a run it just
# played continues the same agent (its caches warm) instead of rebuilding it from the
# checkpoint; the result is the same either way (tests/test_experiments.py).
_AGENTS: OrderedDict[str, tuple[SodaAgent, bytes]] = OrderedDict()
_KEEP_AGENTS = 4


def restored_agent(
    cfg: ExperimentConfig,
    *,
    run_id: str,
    condition: str,
    seed: int,
    prototypes: np.ndarray,
    checkpoint: bytes | None,
    where: str | Path = DB_NAME,
    results: str = "DIR",
    track_coverage: bool = False,
) -> SodaAgent:
    """The SODA learner of run ``run_id`` of ``cfg`` on its GNG ``prototypes``, from
    ``checkpoint`` where there is one (on an env that records where the robot goes, with
    ``track_coverage``). A damaged checkpoint is a StoreError at ``where`` that names the run
    and its repair (``soda-bench check --results RESULTS --repair``)."""
    env = ScanEnv(
        cfg.maze_config(),
        max_episode_steps=cfg.max_episode_steps,
        track_coverage=track_coverage,
    )
    agent = SodaAgent(
        env,
        FeatureMap(prototypes),
        condition=cast(Condition, condition),  # a SODA run's: one of LEARNERS
        sarsa=cfg.sarsa,
        options=cfg.options,
        seed=seed,
        learned_hc=cfg.learned_hc,
        bootstrap=cfg.bootstrap,
    )
    if checkpoint is not None:
        try:
            agent.load_state_dict(unpack_checkpoint(checkpoint))
        except Exception as err:  # a damaged store: say which run, and how to recover
            raise StoreError(
                where,
                f"the checkpoint of run {run_id} is damaged ({err}); `soda-bench check "
                f"--results {results} --repair` resets the run so that it is redone",
            ) from None
    return agent


def _agent_for(batch: Batch, cfg: ExperimentConfig) -> SodaAgent:
    spec = batch.spec
    kept = _AGENTS.pop(spec.run_id, None)
    if kept is not None and batch.checkpoint is not None and kept[1] == batch.checkpoint:
        _AGENTS[spec.run_id] = kept
        return kept[0]
    agent = restored_agent(
        cfg,
        run_id=spec.run_id,
        condition=spec.condition,
        seed=spec.run_seed,
        prototypes=batch.prototypes,
        checkpoint=batch.checkpoint,
    )
    if agent.episodes_done != batch.episodes_done:
        raise StoreError(
            DB_NAME,
            f"run {spec.run_id}: its checkpoint covers {agent.episodes_done} episodes, the store "
            f"{batch.episodes_done}; `soda-bench check --results DIR --repair` resets the run",
        )
    return agent


def play_batch(batch: Batch, report: Callable[[Any], None] | None = None) -> BatchResult:
    """Play a run's next batch: ``checkpoint_every`` episodes of a SODA run (fewer at its end),
    or a whole SB3 or plugin run (``report`` is called now and then with its primitive
    steps and, by an SB3 run, with each unfinished :class:`BatchResult` it checkpoints, for
    the driver to commit)."""
    spec = batch.spec
    cfg = config_from_json(spec.config_json)
    # Once: the complete entry is handed down from here, and nothing below looks it up again.
    entry = bind(
        spec.condition,
        layout=cfg.layout,
        hyperparameters=cfg.hyperparams.get(spec.condition),
        baselines_release=cfg.baselines_release,
    )
    if entry.one_batch:  # SB3 or a plugin: the whole run in this one batch
        return _train_one_batch(batch, cfg, entry, report)
    agent = _agent_for(batch, cfg)
    rows: list[tuple[Any, ...]] = []
    budget = cfg.budget_steps or None
    last = False
    while not last and len(rows) < cfg.checkpoint_every:
        st, _ = agent.run_episode()
        rows.append(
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
        last = agent.episodes_done >= cfg.episodes or (
            budget is not None and agent.steps_done >= budget
        )
    checkpoint = pack_checkpoint(agent)
    if last:
        _AGENTS.pop(spec.run_id, None)
    else:
        _AGENTS[spec.run_id] = (agent, checkpoint)
        while len(_AGENTS) > _KEEP_AGENTS:
            _AGENTS.popitem(last=False)
    return BatchResult(
        spec.run_id, rows, checkpoint, agent.episodes_done, last, steps_spent=agent.steps_done
    )


def sb3_checkpoint(blob: bytes, *, episodes_done: int) -> SB3Checkpoint | str:
    """A stored SB3 run's checkpoint, read and checked against the store's count of its
    episodes, or what is wrong with it (its checkpoint ...)."""
    try:
        ck = read_sb3_checkpoint(blob)
    except ValueError as err:
        return f"its checkpoint cannot be read ({err})"
    if ck.episodes_done != episodes_done:
        return f"its checkpoint covers {ck.episodes_done} episodes, the store {episodes_done}"
    return ck


def _train_one_batch(
    batch: Batch, cfg: ExperimentConfig, entry: AgentEntry, report: Callable[[Any], None] | None
) -> BatchResult:
    spec = batch.spec
    done = batch.episodes_done  # episodes committed before this batch (an SB3 run's resume)
    kwargs: dict[str, Any] = {
        "layout": cfg.layout,
        "seed": spec.run_seed,
        "budget_steps": cfg.budget_steps,
        "max_episode_steps": cfg.max_episode_steps,
        "options": cfg.options,
        "gamma": cfg.sarsa.gamma,
        "report": report,
    }
    if cfg.task_settings():  # only then: the trainers' calls of exact runs stay as they were
        kwargs["task"] = cfg.task_settings()
    gng = FeatureMap(batch.prototypes)
    # The two trainers name the GNG as their own APIs always have.
    kwargs["gng_path" if entry.kind == "sb3" else "gng"] = gng

    def rows_of(episodes: list[dict[str, Any]], first: int) -> list[tuple[Any, ...]]:
        return [
            _episode_row(
                spec,
                first + i,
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

    if entry.kind == "sb3":
        # (A checkpoint taken before the run's first episode ended counts no episode.)
        ck = (
            sb3_checkpoint(batch.checkpoint or b"", episodes_done=done)
            if done or batch.checkpoint
            else None
        )
        if isinstance(ck, str):
            raise StoreError(
                DB_NAME,
                f"run {spec.run_id}: {ck}; `soda-bench check --results DIR --repair` resets "
                "the run so that it is redone",
            )
        kwargs["resume"] = ck
        if report is not None:  # a progress channel: commit as it goes

            def checkpoint(episodes: list[dict[str, Any]], steps: int, blob: bytes) -> None:
                nonlocal done
                rows = rows_of(episodes, done)
                done += len(rows)
                report(BatchResult(spec.run_id, rows, blob, done, False, steps_spent=steps))

            kwargs["checkpoint"] = checkpoint
    trainer = trainer_for(entry)
    assert trainer is not None  # a one-batch agent (SB3 or a plugin) names its trainer
    trained: TrainedRun = trainer(entry, **kwargs)
    rows = rows_of(trained.episodes, done)
    return BatchResult(
        spec.run_id,
        rows,
        b"",
        done + len(rows),
        True,
        steps_spent=trained.steps_spent,
        outcome=trained.outcome,
    )


def same_network(a: bytes, b: bytes) -> bool:
    """Whether two GNG files' bytes hold one network: the same prototypes, errors, edges,
    config and seed. Their ``meta`` (the training's wall time, the cache path) may differ: two
    trainings of one network on two machines, or a cache file trained again, write other
    bytes for it."""
    if a == b:
        return True
    try:
        with (
            np.load(io.BytesIO(a), allow_pickle=False) as x,
            np.load(io.BytesIO(b), allow_pickle=False) as y,
        ):
            keys = set(x.files) - {"meta"}
            return keys == set(y.files) - {"meta"} and all(np.array_equal(x[k], y[k]) for k in keys)
    except Exception:  # an unreadable file is no match (its reader says why)
        return False


def gng_prototypes(blob: bytes, *, name: str, store_path: str | Path) -> np.ndarray:
    """The prototypes of a stored GNG file's bytes (artifact ``name`` of the store at
    ``store_path``), or a StoreError that says so."""
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as data:
            W = np.array(data["prototypes"], dtype=np.float64)
        if W.ndim != 2 or len(W) == 0 or not np.isfinite(W).all():
            raise ValueError(f"prototypes of shape {W.shape} or not finite")
    except Exception as err:
        why = f"{type(err).__name__}: {err}".splitlines()[0][:120]
        raise StoreError(
            store_path,
            f"its artifact {name} is not a readable GNG file ({why}); the runs of that GNG "
            "cannot be resumed or reported: rerun into an empty directory",
        ) from None
    return W
