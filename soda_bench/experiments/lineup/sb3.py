"""stable-baselines3 agents as experiment runs: the same store, seeds and budgets as SODA.

An SB3 run (:func:`train_sb3`) trains for ``budget_steps`` primitive
steps (wrapper steps of the options SMDP count their τ primitive steps) and writes one row per
finished episode. Every ``checkpoint_every_s`` seconds of training it hands its caller the
episodes finished since the last checkpoint and a checkpoint (:func:`pack_sb3_checkpoint`):
the whole model with its env, replay or rollout buffer, optimiser and schedules, the global
RNGs and the episode tally, taken where a rollout starts (after the last gradient step, before
the next env step: the one point of SB3's loop where nothing is half-done). A run resumed from
one (``resume=``) goes on to the episodes, bit for bit, that the uninterrupted run has
(tests/test_sb3_checkpoints.py), and taking one changes nothing in the run. Which agents are
shipped, and their hyperparameter files, is :mod:`.zoo`'s.
"""

from __future__ import annotations

import copy
import io
import json
import pickle
import random
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ...agents.checks import check_int, check_number
from ...errors import ConfigError
from .agent_env import REPORT_EVERY_S, EpisodeTally, TrainedRun, check_run
from .registry import AgentEntry, bind, resolve
from .zoo import MAX_ENVS, sb3_policy_kwargs

# A DQN checkpoint is ~150 MB (its replay buffer), a PPO one a few MB: every 10 min of
# training costs well under 1% of it, and an interrupted run loses at most 10 min.
CHECKPOINT_EVERY_S = 600.0
_MAGIC = b"soda-bench sb3 checkpoint\n"
# (episodes, primitive steps, checkpoint) each time a run checkpoints: see train_sb3.
CheckpointSink = Callable[[list[dict[str, Any]], int, bytes], None]
# (primitive steps so far, episodes finished since the last checkpoint) -> stop now: see
# learn_recorded.
StopHook = Callable[[int, list[dict[str, Any]]], bool]


@dataclass(frozen=True)
class SB3Checkpoint:
    """A read checkpoint's header (what a store's check needs, without unpickling the model)
    and its pickled state."""

    episodes_done: int  # episodes the run had finished when it was taken
    steps_done: int  # primitive steps spent by then
    versions: dict[str, str]
    state: bytes


def _versions() -> dict[str, str]:
    import numpy as np
    import stable_baselines3
    import torch

    return {
        "python": f"{sys.version_info[0]}.{sys.version_info[1]}",
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
    }


def _rng_states() -> dict[str, Any]:
    import numpy as np
    import torch

    return {
        "random": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
    }


def _set_rng_states(states: dict[str, Any]) -> None:
    import numpy as np
    import torch

    random.setstate(states["random"])
    np.random.set_state(states["numpy"])
    torch.set_rng_state(states["torch"])


def pack_sb3_checkpoint(model: Any, tally: EpisodeTally) -> bytes:
    """A running SB3 model's whole state as bytes: a JSON header line (episodes and steps
    done, the versions that wrote it) and a pickle of the model (its env inside), the tally's
    unfinished episodes and the global RNGs (SB3 draws ε-greedy actions and replay samples from
    numpy's, PPO's actions from torch's). Pickles hold code references: a checkpoint is read
    back only by the versions that wrote it (:func:`read_sb3_checkpoint` says so)."""
    header = {
        "episodes_done": tally.ended,
        "steps_done": tally.steps_total,
        "versions": _versions(),
    }
    state = {
        "model": model,
        "tally": tally.state(),
        "rng": _rng_states(),
        "total_timesteps": model._total_timesteps,
    }
    buf = io.BytesIO()
    buf.write(_MAGIC)
    buf.write(json.dumps(header).encode() + b"\n")
    pickle.dump(state, buf, protocol=5)
    return buf.getvalue()


def read_sb3_checkpoint(blob: bytes) -> SB3Checkpoint:
    """The header of a checkpoint written by :func:`pack_sb3_checkpoint` (its state still
    pickled); a ValueError that says what is wrong with one that is damaged, not one, or
    written by other versions of Python, numpy, torch or SB3."""
    if not blob.startswith(_MAGIC):
        raise ValueError("not an SB3 checkpoint (its first line is not soda-bench's)")
    end = blob.find(b"\n", len(_MAGIC))
    try:
        header = json.loads(blob[len(_MAGIC) : end])
        ck = SB3Checkpoint(
            int(header["episodes_done"]),
            int(header["steps_done"]),
            {str(k): str(v) for k, v in header["versions"].items()},
            blob[end + 1 :],
        )
    except (ValueError, KeyError, TypeError, AttributeError) as err:
        raise ValueError(f"its header is damaged ({type(err).__name__}: {err})") from None
    here = _versions()
    differ = [f"{k} {v} (here {here.get(k)})" for k, v in ck.versions.items() if here.get(k) != v]
    if differ:
        raise ValueError(
            f"it was written by {', '.join(differ)}: a checkpoint is read by the versions that "
            "wrote it"
        )
    return ck


def _callback_class() -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeRecorder(BaseCallback):
        """Per-episode metrics from the env's infos; stops at the primitive-step budget;
        checkpoints every ``every_s`` seconds where a rollout starts, if given a ``sink``."""

        def __init__(
            self,
            budget: int,
            report: Any = None,
            sink: CheckpointSink | None = None,
            every_s: float = 0.0,
            restored: dict[str, Any] | None = None,
            stop: StopHook | None = None,
        ) -> None:
            super().__init__()
            self.budget = budget
            self.stop = stop
            self.report = report  # called with the primitive steps so far, every few seconds
            self._last_report = time.perf_counter()
            self.sink, self.every_s = sink, every_s
            self._last_checkpoint = time.perf_counter()
            self._restored = restored  # a resumed run's RNGs and schedule, set at its start
            self.tally: EpisodeTally | None = None
            self._normalizer: Any = None  # the model's VecNormalize (the zoo's normalize)
            if restored is not None:
                self.tally = EpisodeTally.from_state(restored["tally"])

        def _init_callback(self) -> None:
            self._normalizer = self.model.get_vec_normalize_env()

        def _on_training_start(self) -> None:
            # After learn()'s own set-up, which set _total_timesteps from its argument and
            # drew no random number: from here on the run is where its checkpoint was taken.
            if self._restored is not None:
                self.model._total_timesteps = self._restored["total_timesteps"]
                _set_rng_states(self._restored["rng"])
                self._restored = None

        def _on_rollout_start(self) -> None:
            if self.sink is None or self.tally is None:
                return
            if time.perf_counter() - self._last_checkpoint < self.every_s:
                return
            blob = pack_sb3_checkpoint(self.model, self.tally)
            episodes, self.tally.episodes = self.tally.episodes, []
            self.sink(episodes, self.tally.steps_total, blob)
            self._last_checkpoint = time.perf_counter()

        @property
        def steps_total(self) -> int:
            return self.tally.steps_total if self.tally is not None else 0

        @property
        def episodes(self) -> list[dict[str, Any]]:
            return self.tally.episodes if self.tally is not None else []

        def _on_step(self) -> bool:
            loc = self.locals
            infos, rewards, dones = loc["infos"], loc["rewards"], loc["dones"]
            if self._normalizer is not None:  # the episodes' returns are the env's rewards
                rewards = self._normalizer.get_original_reward()
            if self.tally is None:
                self.tally = EpisodeTally(len(infos))
            for i, info in enumerate(infos):
                self.tally.add(i, rewards[i], info, dones[i])
            # SB3's schedules (DQN's epsilon decay, learning-rate and clip-range schedules) run
            # on num_timesteps / _total_timesteps. Make that the share of the primitive-step
            # budget spent, so that an options agent, whose steps are options of ~100
            # primitive steps, explores over the same share of its budget as any other.
            n, steps = self.model.num_timesteps, self.tally.steps_total
            if steps and n:
                self.model._total_timesteps = max(n, round(n * self.budget / steps))
            if self.report is not None and time.perf_counter() - self._last_report > REPORT_EVERY_S:
                self._last_report = time.perf_counter()
                self.report(steps)
            if self.stop is not None and self.stop(steps, self.tally.episodes):
                return False
            return steps < self.budget

    return EpisodeRecorder


def build_model(
    entry: AgentEntry,
    *,
    layout: str,
    seed: int,
    max_episode_steps: int,
    gng: Any = None,
    options: Any = None,
    gamma: float = 1.0,
    task: Mapping[str, Any] | None = None,
) -> tuple[Any, Any]:
    """The SB3 model of bound entry ``entry`` (:func:`.registry.bind`) on its env (a vector env
    where it has ``n_envs``), and the env: what a run trains, and what :func:`preflight`
    builds before anything runs. A setting the algorithm refuses is a ConfigError naming the
    agent."""
    import torch

    from .sb3_vec import make_sb3_vec_env, native_task, supports_native  # imports SB3

    assert entry.hyperparameters is not None and entry.make_env is not None, "a bound entry"
    name = entry.name
    torch.set_num_threads(1)  # as fast as two threads here, and runs side by side instead
    model_class = entry.target
    params = copy.deepcopy(dict(entry.hyperparameters))  # SB3 may change its kwargs
    policy = params.pop("policy", "MlpPolicy")
    if isinstance(params.get("policy_kwargs"), dict):  # a named activation_fn: torch's class
        params["policy_kwargs"] = sb3_policy_kwargs(params["policy_kwargs"])
    normalize = params.pop("normalize", False)  # the zoo's env wrapper: zoo.read_normalize
    n_envs = check_int(
        "n_envs", params.pop("n_envs", 1), lo=1, hi=MAX_ENVS, what=f" (the {name} hyperparameters)"
    )
    make_env = entry.make_env

    task = dict(task or {})

    def one_env() -> Any:
        return make_env(
            layout=layout,
            max_episode_steps=max_episode_steps,
            gng=gng,
            options=options,
            gamma=gamma,
            **({"task": task} if task else {}),
        )

    # SB3 seeds env i with seed + i; episodes are recorded in the order they end.
    if n_envs == 1 and not normalize:
        env = one_env()
    elif n_envs > 1 and supports_native(entry.space) and native_task(task):
        # n robots in one compiled call (one rollout in physics), the same transitions
        env = make_sb3_vec_env(
            layout=layout, max_episode_steps=max_episode_steps, n_envs=n_envs, **task
        )
    else:  # several robots stepped one by one, or one to normalise (it needs a vector env)
        from stable_baselines3.common.vec_env import DummyVecEnv

        env = DummyVecEnv([one_env] * n_envs)
    if normalize:
        from .sb3_vec import KeptVecNormalize

        keywords = {} if normalize is True else dict(normalize)
        if "gamma" in params:  # as the zoo: the return it normalises by is the agent's
            keywords["gamma"] = params["gamma"]
        env = KeptVecNormalize(env, **keywords)
    try:
        model = model_class(policy, env, seed=seed, device="cpu", verbose=0, **params)
    except Exception as err:  # SB3's checks of env and settings: AssertionErrors, mostly
        env.close()
        raise ConfigError(
            f"agent {name!r}: {model_class.__name__} cannot be built on the {entry.space} env "
            f"with these hyperparameters ({type(err).__name__}: "
            f"{' '.join(str(err).split())[:200]})"
        ) from None
    return model, env


def preflight(cfg: Any) -> None:
    """Build every SB3 agent of experiment ``cfg`` once, on its env with a stand-in GNG, so
    that a setting the algorithm refuses (a learning rate of "abc", n_steps 0, a CNN policy
    on scans) is a ConfigError before any GNG is trained or run is started."""
    import numpy as np

    from ...agents.features import FeatureMap

    stand_in = FeatureMap(np.random.default_rng(0).uniform(200.0, 4000.0, (4, 180)))
    for agent in cfg.conditions:
        entry = resolve(agent)
        if entry.kind != "sb3":
            continue
        _, env = build_model(
            bind(
                entry,
                layout=cfg.layout,
                hyperparameters=cfg.hyperparams.get(agent),
                baselines_release=cfg.baselines_release,
            ),
            layout=cfg.layout,
            seed=0,
            max_episode_steps=cfg.max_episode_steps,
            gng=stand_in,
            options=cfg.options,
            gamma=cfg.sarsa.gamma,
            task=cfg.task_settings(),
        )
        env.close()


def learn_recorded(
    model: Any,
    budget_steps: int,
    *,
    report: Any = None,
    checkpoint: CheckpointSink | None = None,
    checkpoint_every_s: float | None = None,
    resume: SB3Checkpoint | bytes | None = None,
    stop: StopHook | None = None,
) -> tuple[Any, Any]:
    """Train the SB3 ``model`` (freshly built on its env and seed), or the model a checkpoint
    ``resume`` holds (then ``model`` is None), to ``budget_steps`` primitive steps, recording
    its episodes; return the model and the recorder (its ``episodes``, ``steps_total``).
    ``report``, ``checkpoint`` and ``checkpoint_every_s`` as :func:`train_sb3` takes them;
    ``stop``, if given, is asked after every env step (with the primitive steps so far and the
    episodes finished since the last checkpoint) and ends training early when it says so (a
    tuning trial that is pruned)."""
    every_s = check_number(
        "checkpoint_every_s",
        CHECKPOINT_EVERY_S if checkpoint_every_s is None else checkpoint_every_s,
        lo=0.0,
        allowed="seconds between checkpoints, 0 or more",
    )
    recorder_class = _callback_class()
    if resume is None:
        recorder = recorder_class(budget_steps, report, checkpoint, every_s, stop=stop)
        # Options steps are worth many primitive steps: the callback, not total_timesteps,
        # stops.
        model.learn(total_timesteps=budget_steps, callback=recorder)
        return model, recorder
    import torch

    ck = resume if isinstance(resume, SB3Checkpoint) else read_sb3_checkpoint(resume)
    state = pickle.loads(ck.state)
    model = state["model"]
    torch.set_num_threads(1)  # as build_model: float sums depend on the thread count
    recorder = recorder_class(budget_steps, report, checkpoint, every_s, state, stop)
    # learn() adds num_timesteps to its argument: its loop bound is the budget again.
    model.learn(
        total_timesteps=max(1, budget_steps - model.num_timesteps),
        callback=recorder,
        reset_num_timesteps=False,
    )
    return model, recorder


def train_sb3(
    agent: str | AgentEntry,
    *,
    layout: str,
    seed: int,
    budget_steps: int,
    max_episode_steps: int,
    gng_path: Any = None,
    options: Any = None,
    gamma: float = 1.0,
    hyperparameters: dict[str, Any] | None = None,
    report: Any = None,
    checkpoint: CheckpointSink | None = None,
    checkpoint_every_s: float | None = None,
    resume: SB3Checkpoint | bytes | None = None,
    task: Mapping[str, Any] | None = None,
) -> TrainedRun:
    """Train one SB3 agent (a shipped baseline's name, an SB3 class's import path, see
    :mod:`.registry`, or a bound entry); return its finished episodes (dicts of the episode
    metrics) and the primitive steps it spent.

    ``gng_path`` (a file or a FeatureMap) is needed on the options env; ``hyperparameters``
    are an imported class's (the shipped baselines' come from ``baselines/``; a bound entry
    has its own); ``report``, if given, is called now and then with the primitive steps
    trained so far.

    ``checkpoint``, if given, is called every ``checkpoint_every_s`` seconds of training
    (:data:`CHECKPOINT_EVERY_S` if None) with
    the episodes finished since its last call, the primitive steps so far and a checkpoint;
    the episodes it was given are not returned again. ``resume`` (such a checkpoint, taken
    with the same arguments) goes on from it: what is returned then are the episodes after
    it, and with the checkpoint's own episodes before them they are the uninterrupted run's.
    ``task``: its env's further settings (MazeEnv's keywords: the experiment's challenge and
    dynamics; None: the exact kinematic world).
    """
    entry, seed, budget_steps, max_episode_steps = check_run(
        agent,
        "sb3",
        hyperparameters=hyperparameters,
        layout=layout,
        seed=seed,
        budget_steps=budget_steps,
        max_episode_steps=max_episode_steps,
        gng=gng_path,
    )
    model = None
    if resume is None:
        model, _ = build_model(
            entry,
            layout=layout,
            seed=seed,
            max_episode_steps=max_episode_steps,
            gng=gng_path,
            options=options,
            gamma=gamma,
            task=task,
        )
    model, recorder = learn_recorded(
        model,
        budget_steps,
        report=report,
        checkpoint=checkpoint,
        checkpoint_every_s=checkpoint_every_s,
        resume=resume,
    )
    model.get_env().close()
    return TrainedRun(recorder.episodes, recorder.steps_total)
