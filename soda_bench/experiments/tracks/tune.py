"""``soda-bench tune``: a shipped SB3 baseline's hyperparameters searched with Optuna, as
rl-baselines3-zoo tunes every baseline it publishes (TPE sampler, median pruner), on seeds that
no evaluation uses.

A study lives in one directory (``--out``): Optuna's journal (``journal.log``, an append-only
text file: a study copied to another machine, or committed, goes on there), the checkpoints of
trials in flight (``trials/N.ckpt``) and the reports written after every trial (``trials.csv``,
``best.yml``: the best trial's settings as a ``baselines/*.yml`` entry). A trial is one run of
the agent, ``budget_steps`` primitive steps on the maze, seeded from the study's tuning seed
and its trial number; its value is what ``compare`` scores, the run's success rate over its
last 10% of episodes. It reports that value, of the episodes so far, ``reports`` times over
its budget, and the median pruner stops a trial whose report is below the median of the
trials before it at the same point, once ``startup_trials`` trials have finished and a
``warmup`` share of the budget has passed (learning here is late: PPO's shipped settings
learned at 1.6-7.5 M steps, so early reports say little).

Interrupted, a study loses nothing: a trial checkpoints every 10 minutes (the SB3 checkpoint
of :mod:`..lineup.sb3`, with the episodes and reports so far), and the same command marks the
trial the dead process left running as failed and runs it again with the same settings and
seed from its checkpoint, so it reports what the uninterrupted trial would have.
"""

from __future__ import annotations

import csv
import io
import math
import pickle
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ... import atomic
from ...agents.checks import check_int, check_number, shown
from ...errors import ConfigError, StoreError
from ..analysis.report import final_block
from ..design.config import MAX_RUNS_PER_GNG, ExperimentConfig
from ..lineup.search import SAMPLERS
from ..lineup.zoo import (
    SB3_AGENTS,
    check_hyperparams,
    check_values,
    policy_kwargs_text,
    sb3_env_id,
    with_schedules,
)
from ..records.store import DirectoryLock, check_writable_dir

# GNG seed and run-seed base of tuning: nothing published uses it (the paper design 0-9, its
# held-out runs 10-19, the comparisons 0-2 and 200-202, the hand-tuning pass 100-101).
TUNING_SEED = 900
DEFAULT_BUDGET = 6_500_000  # half the comparison's 13 M: where PPO's shipped settings learn
JOURNAL = "journal.log"
TRIALS = "trials"
# User attribute: the trial's run index (its seed and checkpoint), the count of runs begun
# before it; a rerun of an unfinished trial has that trial's.
RUN = "run"
CHECKPOINT_EVERY_S = 600.0
# The baselines' release whose entries a trial starts from (its sampled settings replace
# them): the hand-tuned one every study began from, so that a study resumed after a later
# release shipped a study's result plays the trials it would have played.
BASE_RELEASE = 1
_CKPT_MAGIC = b"soda-bench tuning trial\n"


@dataclass(frozen=True)
class TuneConfig:
    """A tuning study; the defaults are the ones docs/baselines.md's studies ran with."""

    agent: str
    trials: int = 30  # finished trials (complete or pruned) the study runs to
    budget_steps: int = DEFAULT_BUDGET
    seed: int = TUNING_SEED  # the GNG's seed; trial n runs with seed 1000 * seed + n
    reports: int = 10  # intermediate values a trial reports over its budget
    warmup: float = 0.5  # share of the budget before a trial may be pruned
    startup_trials: int = 5  # finished trials before any is pruned (and TPE's random start)
    sampler_seed: int = 0
    layout: str = "tmaze"
    max_episode_steps: int = 10_000

    def __post_init__(self) -> None:
        if self.agent not in SAMPLERS:
            raise ConfigError(
                f"agent {shown(self.agent)} cannot be tuned; tunable: {sorted(SAMPLERS)} "
                "(SODA's settings are the paper's; docs/baselines.md)"
            )
        set_ = object.__setattr__
        set_(self, "trials", check_int("trials", self.trials, lo=0, hi=MAX_RUNS_PER_GNG))
        set_(self, "budget_steps", check_int("budget_steps", self.budget_steps, lo=1))
        set_(self, "seed", check_int("seed", self.seed, lo=0, hi=4_000_000))
        set_(self, "reports", check_int("reports", self.reports, lo=1, hi=1000))
        set_(self, "startup_trials", check_int("startup_trials", self.startup_trials, lo=0))
        set_(self, "sampler_seed", check_int("sampler_seed", self.sampler_seed, lo=0))
        w = check_number("warmup", self.warmup, lo=0.0, allowed="a share of the budget, 0 to 1")
        if w > 1:
            raise ConfigError(f"warmup={w!r} is not allowed; use a share of the budget, 0 to 1")

    def experiment(self) -> ExperimentConfig:
        """The experiment a trial is one run of: the maze, episode limit, GNG and options of
        the comparison, with the tuning seed and budget."""
        return ExperimentConfig(
            name=f"tune-{self.agent}",
            layout=self.layout,
            conditions=(self.agent,),
            n_gngs=1,
            runs_per_gng=MAX_RUNS_PER_GNG,
            episodes=10**9,
            budget_steps=self.budget_steps,
            max_episode_steps=self.max_episode_steps,
            seed=self.seed,
        )

    @property
    def study_name(self) -> str:
        # What trials must share to be compared: a study of other settings is another study.
        return f"{self.agent}-{self.layout}-b{self.budget_steps}-s{self.seed}"


def score(episodes: list[dict[str, Any]]) -> float:
    """A run's value: its success rate over its last 10% of episodes (compare's final score);
    0 before its first episode ends."""
    if not episodes:
        return 0.0
    k = final_block(len(episodes))
    return sum(bool(e["success"]) for e in episodes[-k:]) / k


def _optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise ConfigError(
            "soda-bench tune needs Optuna: pip install 'soda_bench[tune]' (the README's test "
            "command installs it)"
        ) from None
    return optuna


def _settings(cfg: TuneConfig) -> dict[str, Any]:
    """What a study's trials are: every setting but how many trials to run to."""
    mine = asdict(cfg)
    mine.pop("trials")
    return mine


def open_study(cfg: TuneConfig, out: Path, *, create: bool = True) -> Any:
    """The study of ``cfg`` in directory ``out``: created (``create``) or loaded to go on. A
    directory holds one study: one of other settings in it is refused, naming what differs,
    before anything is written to its journal."""
    optuna = _optuna()
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(out / JOURNAL)))
    mine = _settings(cfg)
    known = storage.get_all_studies()
    for other in known:
        theirs = other.user_attrs.get("config", {})
        if other.study_name != cfg.study_name or theirs not in ({}, mine):
            diff = sorted(k for k in mine if theirs.get(k) != mine[k])
            raise ConfigError(
                f"{out} holds a study with other settings ({other.study_name}: "
                + ", ".join(f"{k}={theirs.get(k)!r}, not {mine[k]!r}" for k in diff)
                + "); give another --out, or the study's own settings"
            )
    if not create and not known:
        raise ConfigError(f"{out} holds no tuning study yet (its journal is empty)")
    study = optuna.create_study(
        study_name=cfg.study_name,
        storage=storage,
        direction="maximize",
        load_if_exists=True,
        sampler=_sampler(cfg, 0),
        pruner=optuna.pruners.MedianPruner(
            n_startup_trials=cfg.startup_trials,
            n_warmup_steps=math.ceil(cfg.warmup * cfg.reports) - 1,
        ),
    )
    if create and "config" not in study.user_attrs:
        study.set_user_attr("config", mine)
    return study


def _requeue_dead(study: Any) -> None:
    """Trials a process did not finish (left running by one that was killed, or failed by one
    that was interrupted) are queued again with their settings, once per call: the rerun keeps
    the unfinished trial's run index (``run``), and so its seed and checkpoint. One process
    tunes a study at a time (the directory's lock), so a running trial here is a dead one."""
    from optuna.trial import TrialState

    by_origin: dict[int, list[Any]] = {}
    for t in study.get_trials(deepcopy=False):
        if RUN in t.user_attrs:
            by_origin.setdefault(int(t.user_attrs[RUN]), []).append(t)
    settled = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.WAITING)
    for origin, ts in sorted(by_origin.items()):
        if any(t.state in settled for t in ts):
            continue
        for t in ts:
            if t.state == TrialState.RUNNING:
                study._storage.set_trial_state_values(t._trial_id, state=TrialState.FAIL)
        study.enqueue_trial(ts[-1].params, user_attrs={RUN: origin}, skip_if_exists=False)


def _runs_begun(study: Any) -> int:
    return len({t.user_attrs[RUN] for t in study.get_trials(deepcopy=False) if RUN in t.user_attrs})


def _sampler(cfg: TuneConfig, run: int) -> Any:
    """TPE seeded per run: a study interrupted and gone on with draws each run's settings
    from the same history with the same seed, so it is the uninterrupted study."""
    return _optuna().samplers.TPESampler(
        n_startup_trials=cfg.startup_trials, seed=cfg.sampler_seed * 1_000_003 + run
    )


def _finished(study: Any) -> int:
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)))


def _entry(cfg: TuneConfig, sampled: dict[str, Any]) -> Any:
    """The bound agent entry of a trial: the shipped entry with the sampled settings."""
    import stable_baselines3 as sb3

    from ..lineup.registry import bind

    entry = bind(cfg.agent, layout=cfg.layout, baselines_release=BASE_RELEASE)
    params = {**dict(entry.hyperparameters or {}), **sampled}
    kwargs = {k: v for k, v in params.items() if k not in ("policy", "n_envs")}
    target = getattr(sb3, SB3_AGENTS[cfg.agent][0])
    check_hyperparams(cfg.agent, kwargs, target)
    check_values(cfg.agent, kwargs, target)
    return replace(entry, hyperparameters=MappingProxyType(with_schedules(params)))


def _n_envs(cfg: TuneConfig) -> int:
    from ..lineup.registry import bind

    entry = bind(cfg.agent, layout=cfg.layout, baselines_release=BASE_RELEASE)
    return int((entry.hyperparameters or {}).get("n_envs", 1))


class _Trial:
    """One trial's run: its episodes, reports and checkpoints (file ``ckpt``)."""

    def __init__(self, cfg: TuneConfig, trial: Any, ckpt: Path, log: Any) -> None:
        self.cfg, self.trial, self.ckpt, self.log = cfg, trial, ckpt, log
        self.episodes: list[dict[str, Any]] = []  # those handed over at checkpoints
        self.values: list[float] = []  # reports so far
        self.pruned = False

    def next_report_at(self) -> int:
        k = len(self.values) + 1
        return math.ceil(self.cfg.budget_steps * k / self.cfg.reports)

    def stop(self, steps: int, recent: list[dict[str, Any]]) -> bool:
        """The recorder's hook: report at each of the budget's ``reports`` points."""
        if steps < self.next_report_at() or len(self.values) >= self.cfg.reports - 1:
            return False  # the last point is the run's end: the objective, not a report
        value = score(self.episodes + recent)
        self.trial.report(value, len(self.values))
        self.values.append(value)
        if self.trial.should_prune():
            self.pruned = True
            return True
        return False

    def sink(self, episodes: list[dict[str, Any]], steps: int, blob: bytes) -> None:
        self.episodes.extend(episodes)
        state = {"episodes": self.episodes, "values": self.values, "steps": steps, "sb3": blob}
        atomic.write_bytes(self.ckpt, _CKPT_MAGIC + pickle.dumps(state, protocol=5))

    def restore(self) -> bytes | None:
        """The SB3 checkpoint of this trial's earlier process, its episodes and reports
        taken back (re-reported to the new trial); None if there is none."""
        if not self.ckpt.is_file():
            return None
        data = self.ckpt.read_bytes()
        if not data.startswith(_CKPT_MAGIC):
            raise StoreError(self.ckpt, "is not a soda-bench tuning checkpoint")
        state = pickle.loads(data[len(_CKPT_MAGIC) :])  # our own file, in our own directory
        self.episodes = list(state["episodes"])
        for i, v in enumerate(state["values"]):
            self.trial.report(v, i)
        self.values = list(state["values"])
        self.log(
            f"[tune] trial {self.trial.number}: resumed at {state['steps']:,} steps "
            f"({len(self.episodes)} episodes) from {self.ckpt.name}"
        )
        return bytes(state["sb3"])


def _objective(cfg: TuneConfig, out: Path, gng: Path | None, log: Any) -> Any:
    from ..lineup.sb3 import build_model, learn_recorded

    exp = cfg.experiment()
    n_envs = _n_envs(cfg)
    optuna = _optuna()

    def objective(trial: Any) -> float:
        if RUN in trial.user_attrs:
            origin = int(trial.user_attrs[RUN])
        else:
            origin = _runs_begun(trial.study)
            trial.set_user_attr(RUN, origin)
        seed = exp.run_seed(cfg.seed, origin)
        entry = _entry(cfg, SAMPLERS[cfg.agent](trial, n_envs))
        run = _Trial(cfg, trial, out / TRIALS / f"{origin}.ckpt", log)
        resume = run.restore()
        model = None
        if resume is None:
            model, _ = build_model(
                entry,
                layout=cfg.layout,
                seed=seed,
                max_episode_steps=cfg.max_episode_steps,
                gng=gng,
                options=exp.options,
                gamma=exp.sarsa.gamma,
            )
        t0 = time.perf_counter()
        model, recorder = learn_recorded(
            model,
            cfg.budget_steps,
            checkpoint=run.sink,
            checkpoint_every_s=CHECKPOINT_EVERY_S,
            resume=resume,
            stop=run.stop,
        )
        model.get_env().close()
        episodes = run.episodes + recorder.episodes
        value = score(episodes)
        trial.set_user_attr("seed", seed)
        trial.set_user_attr("steps", recorder.steps_total)
        trial.set_user_attr("episodes", len(episodes))
        trial.set_user_attr(
            "mean_return", sum(e["return"] for e in episodes) / max(1, len(episodes))
        )
        trial.set_user_attr("seconds", round(time.perf_counter() - t0, 1))
        trial.set_user_attr("hyperparameters", _plain(entry.hyperparameters))
        run.ckpt.unlink(missing_ok=True)
        verdict = "pruned" if run.pruned else "complete"
        log(
            f"[tune] trial {trial.number} (seed {seed}): {verdict} at {recorder.steps_total:,} "
            f"steps, {len(episodes)} episodes, success {value:.3f}"
        )
        if run.pruned:
            raise optuna.TrialPruned()
        return value

    return objective


def _plain(params: Any) -> dict[str, Any]:
    """Hyperparameters as a baselines file writes them (a schedule as its lin_X text)."""
    return {k: (repr(v) if callable(v) else v) for k, v in dict(params).items()}


def tune(
    cfg: TuneConfig,
    out: str | Path,
    *,
    cache_dir: str | Path | None = None,
    log: Any = print,
) -> Any:
    """Run (or go on with) the study ``cfg`` in directory ``out`` until it has ``cfg.trials``
    finished trials; write its reports after every trial; return the study."""
    optuna = _optuna()
    from ..running.runner import cached_gng, default_cache_dir

    out = Path(out)
    check_writable_dir(out, what="tuning directory (--out)")
    (out / TRIALS).mkdir(exist_ok=True)
    lock = DirectoryLock(out).acquire()
    try:
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        study = open_study(cfg, out)
        _requeue_dead(study)
        gng = None
        if SB3_AGENTS[cfg.agent][1] == "options":
            cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
            gng = cached_gng(cfg.experiment(), cfg.seed, cache)
        objective = _objective(cfg, out, gng, log)
        done = _finished(study)
        log(f"[tune] {cfg.study_name}: {done} of {cfg.trials} trials finished, in {out}")
        while done < cfg.trials:
            study.sampler = _sampler(cfg, _runs_begun(study))
            study.optimize(objective, n_trials=1, catch=())
            write_reports(study, cfg, out)
            done = _finished(study)
        write_reports(study, cfg, out)
        return study
    finally:
        lock.release()


def trial_rows(study: Any) -> list[dict[str, Any]]:
    """Each finished trial: number, state, value, seed, steps, episodes, seconds, settings."""
    from optuna.trial import TrialState

    rows = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)):
        value = (
            t.value
            if t.state == TrialState.COMPLETE
            else t.intermediate_values.get(max(t.intermediate_values, default=-1))
        )
        rows.append(
            {
                "trial": t.number,
                "state": t.state.name.lower(),
                "value": value,
                "seed": t.user_attrs.get("seed"),
                "steps": t.user_attrs.get("steps"),
                "episodes": t.user_attrs.get("episodes"),
                "seconds": t.user_attrs.get("seconds"),
                "params": dict(t.params),
            }
        )
    return rows


def best_entry(study: Any, cfg: TuneConfig) -> str | None:
    """The best complete trial's hyperparameters as a ``baselines/*.yml`` entry (None if no
    trial has completed)."""
    import yaml
    from optuna.trial import TrialState

    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not done:
        return None
    best = max(done, key=lambda t: (t.value, -t.number))
    params = dict(best.user_attrs["hyperparameters"])
    if isinstance(params.get("policy_kwargs"), dict):  # an activation: the zoo's string form
        params["policy_kwargs"] = policy_kwargs_text(params["policy_kwargs"])
    space = SB3_AGENTS[cfg.agent][1]
    key = sb3_env_id(cfg.layout) + ("" if space == "discrete" else f"/{space}")
    body = yaml.safe_dump({key: {"n_timesteps": 13_000_000, **params}}, sort_keys=False)
    head = (
        f"# soda-bench tune --agent {cfg.agent}: study {cfg.study_name}, the best of "
        f"{len(done)} complete trials: trial {best.number},\n# success {best.value:.3f} over "
        f"its last 10% of episodes at {cfg.budget_steps:,} steps "
        f"(seed {best.user_attrs.get('seed')})\n"
    )
    return head + body


def write_reports(study: Any, cfg: TuneConfig, out: Path) -> None:
    """``trials.csv`` (every finished trial) and ``best.yml`` in the study's directory."""
    rows = trial_rows(study)
    buf = io.StringIO()
    names = sorted({k for r in rows for k in r["params"]})
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["trial", "state", "value", "seed", "steps", "episodes", "seconds", *names])
    for r in rows:
        w.writerow(
            [r[k] for k in ("trial", "state", "value", "seed", "steps", "episodes", "seconds")]
            + [r["params"].get(n, "") for n in names]
        )
    atomic.write_text(out / "trials.csv", buf.getvalue())
    best = best_entry(study, cfg)
    if best is not None:
        atomic.write_text(out / "best.yml", best)


def format_study(study: Any, cfg: TuneConfig) -> str:
    """A study's trials as a table, best first."""
    rows = trial_rows(study)
    if not rows:
        return f"{cfg.study_name}: no finished trial yet"
    rows.sort(key=lambda r: (-(r["value"] or 0.0), r["trial"]))
    lines = [f"{cfg.study_name}: {len(rows)} finished trial(s)", "trial  state     value  steps"]
    for r in rows:
        lines.append(
            f"{r['trial']:>5}  {r['state']:<8} {r['value'] or 0.0:6.3f}  {r['steps'] or 0:>11,}"
        )
    return "\n".join(lines)
