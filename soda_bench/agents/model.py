"""SODA with the face users know from stable-baselines3: :class:`SODA`.

::

    from soda_bench import SODA
    from stable_baselines3.common.evaluation import evaluate_policy

    model = SODA(env, condition="A1", seed=0)   # any Gymnasium env: scan vector, Discrete(4)
    model.learn(total_timesteps=2_000_000)     # trains the GNG first when none is given
    action, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
    model.save("soda.npz"); model = SODA.load("soda.npz", env=env)
    mean, std = evaluate_policy(model, env, n_eval_episodes=10)

The env may be anyone's: a 1-D ``Box`` observation (a range scan in metres, as the maze envs
give; any vector works, the GNG sees it ×1000) and ``Discrete(4)`` actions whose indices are
forward, backward, left, right (each undone by the one ``protocol.REVERSE`` names, as
hill-climbing's probes need). Where the env's ``info`` has no ``collided``, a step that left the
observation unchanged counts as one that did not move.

``predict`` plays SODA's options one primitive action at a time: the option in progress
(trajectory-following, then hill-climbing with its probes) is the recurrent state, one per env
of a vector env, and ``episode_start`` ends it, as for SB3's recurrent policies. It only acts:
learning happens in :meth:`SODA.learn`.
"""

from __future__ import annotations

import dataclasses
import io
import json
from collections.abc import Callable, Generator
from pathlib import Path
from typing import Any, cast

import numpy as np

from .. import atomic
from ..errors import ConfigError, StoreError
from ..protocol import NUM_ACTIONS, REVERSE
from .bootstrap import A0 as A0_PHASE
from .bootstrap import BootstrapConfig
from .checkpoint import pack_checkpoint, unpack_checkpoint
from .checks import check_bool, check_int, shown
from .features import FeatureMap
from .gng import gng_config as named_gng_config
from .interface import GymScanEnv, scan_to_mm
from .learned_hc import QUIT, LearnedHCConfig
from .options import OptionConfig
from .sarsa import SarsaConfig
from .soda import LEARNERS, Condition, SodaAgent
from .walk import train_gng

FORMAT = "soda_bench SODA model"


class SODA:
    """A SODA learner (``condition``: A0, A1, A2 or A1A0) on a Gymnasium env, in the
    stable-baselines3 shape.

    Args:
        env: a Gymnasium env (not a vector env: SODA learns on one), 1-D Box observations,
            Discrete(4) actions.
        condition: ``"A1"`` (the paper's options, default), ``"A0"``, ``"A2"`` (learned
            hill-climbing) or ``"A1A0"`` (A0 bootstrapped from A1).
        gng: the features: prototypes (units, scan length) in the env's units × 1000, a
            FeatureMap, or None to train a GNG on a random walk of ``gng_steps`` in ``env``
            when :meth:`learn` first runs (the walk's steps are not counted in
            ``total_timesteps``).
        gng_config: ``"calibrated"`` (default) or ``"literal"``, for that training.
        seed: seeds the walk, every episode's reset and the learner's tie-breaking.
        sarsa: Sarsa(lambda)'s settings (paper defaults).
        options: the options' settings (paper defaults).
        learned_hc: learned hill-climbing's settings (A2).
        bootstrap: the hand-over's settings (A1A0).
    """

    def __init__(
        self,
        env: Any,
        *,
        condition: str = "A1",
        gng: np.ndarray | FeatureMap | None = None,
        gng_config: str = "calibrated",
        gng_steps: int = 500_000,
        seed: int | None = None,
        sarsa: SarsaConfig | None = None,
        options: OptionConfig | None = None,
        learned_hc: LearnedHCConfig | None = None,
        bootstrap: BootstrapConfig | None = None,
        verbose: int = 0,
    ) -> None:
        if not isinstance(condition, str) or condition not in LEARNERS:
            raise ConfigError(f"condition={shown(condition)} is not allowed; use one of {LEARNERS}")
        self.condition = condition
        self.env = _checked_env(env)
        self.gng_config = named_gng_config(gng_config).name
        self.gng_steps = check_int("gng_steps", gng_steps, lo=1)
        self.seed = None if seed is None else check_int("seed", seed, lo=0, hi=2**63 - 1)
        self.settings: dict[str, Any] = {
            name: _setting(name, value)
            for name, value in (
                ("sarsa", sarsa),
                ("options", options),
                ("learned_hc", learned_hc),
                ("bootstrap", bootstrap),
            )
        }
        self.verbose = check_int("verbose", verbose, lo=0, hi=2)
        self.features = None if gng is None else _features(gng)
        self.num_timesteps = 0
        self.agent: SodaAgent | None = None
        self._rng = np.random.default_rng(self.seed)

    # ------------------------------------------------------------------ SB3's names
    def get_env(self) -> Any:
        return self.env

    @property
    def logger(self) -> Any:
        """SB3's logger, for callbacks that record (stdout only at verbose > 0)."""
        if getattr(self, "_logger", None) is None:
            from stable_baselines3.common.logger import configure

            self._logger = configure(None, ["stdout"] if self.verbose else [])
        return self._logger

    def set_env(self, env: Any) -> None:
        self.env = _checked_env(env)
        if self.agent is not None:
            self.agent.env = self.agent.runner.env = GymScanEnv(self.env)

    def _build(self) -> SodaAgent:
        if self.agent is None:
            adapter = GymScanEnv(self.env)
            if self.features is None:
                cfg = named_gng_config(self.gng_config)
                walk = GymScanEnv(self.env, autoreset=True)
                gng = train_gng(walk, cfg, steps=self.gng_steps, seed=self.seed or 0)
                self.features = FeatureMap(np.array(gng.W))
            self.agent = SodaAgent(
                adapter,
                self.features,
                condition=cast(Condition, self.condition),  # one of LEARNERS: checked
                seed=self.seed,
                **{k: v for k, v in self.settings.items() if v is not None},
            )
        return self.agent

    def learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 100,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SODA:
        """Learn for ``total_timesteps`` primitive steps (whole episodes: the last one ends
        past it). ``callback`` is an SB3 ``BaseCallback`` (its ``on_step`` is called after each
        episode, with ``locals()["episode"]`` the episode's statistics) or a callable
        ``callback(locals, globals) -> bool``; False stops learning."""
        total_timesteps = check_int("total_timesteps", total_timesteps, lo=1)
        check_bool("reset_num_timesteps", reset_num_timesteps)
        log_interval = check_int("log_interval", log_interval, lo=1)
        agent = self._build()
        if reset_num_timesteps:
            self.num_timesteps = 0
        goal = self.num_timesteps + total_timesteps
        cb = _callback(callback, self)
        bar = None
        if progress_bar:
            from tqdm.auto import tqdm

            bar = tqdm(total=total_timesteps, unit="step", unit_scale=True)
        cb.on_training_start(locals(), globals())
        done = 0
        while self.num_timesteps < goal:
            episode, _ = agent.run_episode()
            self.num_timesteps += episode.steps
            done += 1
            if bar is not None:
                bar.update(min(episode.steps, total_timesteps - bar.n))
            if self.verbose and done % log_interval == 0:
                print(
                    f"[SODA {self.condition}] {self.num_timesteps:,} steps, episode "
                    f"{agent.episodes_done}: success {episode.success}, {episode.steps} steps"
                )
            if cb.on_step(locals(), globals()) is False:
                break
        cb.on_training_end()
        if bar is not None:
            bar.close()
        return self

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """The primitive action(s) for ``observation`` (one env's, or a batch of a vector
        env's) and the recurrent state: the options in progress. Pass the state back, with
        ``episode_start`` True where an env has just been reset."""
        agent = self._build()
        obs = _checked_observation(observation, beams=agent.features.W.shape[1])
        batched = obs.ndim == 2
        rows = obs if batched else obs[None]
        n = len(rows)
        if state is None or not isinstance(state, list) or len(state) != n:
            state = [None] * n
        starts = np.ones(n, bool) if episode_start is None else np.asarray(episode_start, bool)
        if starts.shape == ():
            starts = np.full(n, bool(starts))
        actions = np.zeros(n, dtype=np.int64)
        for i, row in enumerate(rows):
            stepper = state[i]
            if stepper is None or starts[i]:
                stepper = state[i] = _Stepper(agent, self._rng, deterministic)
            actions[i] = stepper.act(scan_to_mm(row))
        return (actions if batched else actions[:1].reshape(())), state

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """The model as one ``.npz``: its settings, GNG and learner state."""
        agent = self._build()
        meta = {
            "format": FORMAT,
            "condition": self.condition,
            "gng_config": self.gng_config,
            "gng_steps": self.gng_steps,
            "seed": self.seed,
            "num_timesteps": self.num_timesteps,
            "settings": {
                k: (None if v is None else json.loads(json.dumps(v.__dict__)))
                for k, v in self.settings.items()
            },
        }
        assert self.features is not None  # _build() gave it
        path = Path(path)
        buf = io.BytesIO()
        np.savez(
            buf,
            meta=np.array(json.dumps(meta)),
            prototypes=self.features.W,
            agent=np.frombuffer(pack_checkpoint(agent), dtype=np.uint8),
        )
        atomic.write_bytes(path, buf.getvalue())
        return path

    @classmethod
    def load(cls, path: str | Path, env: Any = None) -> SODA:
        """A model :meth:`save` wrote, on ``env`` (its own env is not saved)."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                prototypes = np.array(data["prototypes"])
                blob = data["agent"].tobytes()
            if meta.get("format") != FORMAT:
                raise ValueError(f"format {meta.get('format')!r}")
        except FileNotFoundError:
            raise StoreError(path, "does not exist") from None
        except Exception as err:
            raise StoreError(
                path, f"is not a saved SODA model ({type(err).__name__}: {err})"
            ) from None
        if env is None:
            raise ConfigError("SODA.load needs env=: the env is not saved with the model")
        try:
            saved = meta["settings"]
            if not isinstance(saved, dict) or set(saved) - set(_SETTINGS):
                raise ConfigError(
                    f"its settings are {sorted(saved) if isinstance(saved, dict) else saved!r}; "
                    f"a SODA model's are {sorted(_SETTINGS)}"
                )
            settings: dict[str, Any] = {k: _setting(k, v) for k, v in saved.items()}
        except ConfigError as err:
            raise StoreError(
                path, f"holds settings this soda_bench does not take ({err})"
            ) from None
        model = cls(
            env,
            condition=meta["condition"],
            gng=prototypes,
            gng_config=meta["gng_config"],
            gng_steps=meta["gng_steps"],
            seed=meta["seed"],
            **settings,
        )
        model._build().load_state_dict(unpack_checkpoint(blob))
        model.num_timesteps = int(meta["num_timesteps"])
        return model


class _Stepper:
    """One env's option in progress, as a generator that yields primitive actions and is
    sent each next scan (mm): the control laws of :class:`~.options.OptionRunner`, step by
    step. A collision is a step that left the scan unchanged."""

    def __init__(self, agent: SodaAgent, rng: np.random.Generator, deterministic: bool) -> None:
        self.agent, self.rng, self.deterministic = agent, rng, deterministic
        self.gen: Generator[int, np.ndarray, None] | None = None

    def act(self, x: np.ndarray) -> int:
        if self.gen is not None:
            try:
                return self.gen.send(x)
            except StopIteration:
                self.gen = None
        self.gen = self._decision(x)
        return next(self.gen)

    def _greedy(self, q: np.ndarray) -> int:
        top = np.flatnonzero(q == q.max())
        return int(top[0] if self.deterministic or len(top) == 1 else self.rng.choice(top))

    def _decision(self, x: np.ndarray) -> Generator[int, np.ndarray, None]:
        agent = self.agent
        boot = agent.bootstrap
        if boot is not None and boot.phase == A0_PHASE:
            assert boot.a0 is not None and boot.fine is not None  # phase A0: both set
            yield self._greedy(boot.a0.Q[boot.fine.winner(x)])
            return
        o = self._greedy(agent.learner.Q[agent.features.winner(x)])
        if agent.condition == "A0":
            yield o
            return
        x = yield from self._trajectory_follow(o, x)
        if x is not None:
            yield from self._climb(x)

    def _trajectory_follow(self, k: int, x: np.ndarray) -> Generator[int, np.ndarray, np.ndarray]:
        feats, cap = self.agent.features, self.agent.runner.config.tf_max_steps
        w = feats.winner(x)
        for _ in range(cap):
            nxt = yield k
            if np.array_equal(nxt, x):
                return nxt  # collided: TF ends, HC follows
            x = nxt
            if feats.winner(x) != w:
                return x
        return x

    def _climb(self, x: np.ndarray) -> Generator[int, np.ndarray, None]:
        agent, feats = self.agent, self.agent.features
        ds = feats.winner(x)
        climbing = agent.climbing
        c = None if climbing is None else climbing.climbers.get(ds)
        cfg = None if climbing is None else climbing.config
        if (
            c is not None
            and climbing is not None  # both true whenever c is not None: they only tell
            and cfg is not None  # the type checker so
            and climbing.enabled
            and c.frozen
            and c.updates >= cfg.trust_updates
            and c.wait == 0
        ):
            assert c.local is not None and c.N is not None and c.Q is not None  # c.frozen
            for _ in range(agent.runner.config.hc_max_steps):  # A2's learned climb
                if feats.winner(x) != ds:
                    return
                q = np.where(c.N[c.local.winner(x)] > 0, c.Q[c.local.winner(x)], -np.inf)
                if not q.max() > 0:
                    return
                a = self._greedy(q)
                if a == QUIT:
                    return
                x = yield a
            return
        steps, cap = 0, agent.runner.config.hc_max_steps  # the paper's probe climb
        while steps < cap:
            best, best_delta = -1, 0.0
            for j in range(NUM_ACTIONS):
                if steps >= cap:
                    return
                before = feats.activation(x, ds)
                nxt = yield j
                steps += 1
                if np.array_equal(nxt, x):
                    continue  # it did not move: nothing to reverse
                delta = feats.activation(nxt, ds) - before
                x = yield REVERSE[j]
                steps += 1
                if delta > best_delta:
                    best, best_delta = j, delta
            if best < 0 or steps >= cap:
                return
            x = yield best
            steps += 1


def _checked_env(env: Any) -> Any:
    import gymnasium as gym

    if hasattr(env, "num_envs") and not isinstance(env, gym.Env):
        raise ConfigError(
            "env is a vector env; SODA learns on one Gymnasium env (give env.envs[0], or the "
            "env itself); predict takes a vector env's batched observations"
        )
    if not isinstance(env, gym.Env):
        raise ConfigError(f"env={shown(env)} is not allowed; use a Gymnasium env")
    if env.action_space != gym.spaces.Discrete(NUM_ACTIONS):
        raise ConfigError(
            f"env with action space {env.action_space} is not allowed: SODA's actions are "
            "Discrete(4) (forward, backward, left, right)"
        )
    space = env.observation_space
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise ConfigError(
            f"env with observation space {space} is not allowed: SODA's state comes from a "
            "1-D vector (a range scan)"
        )
    return env


_SETTINGS: dict[str, type] = {
    "sarsa": SarsaConfig,
    "options": OptionConfig,
    "learned_hc": LearnedHCConfig,
    "bootstrap": BootstrapConfig,
}


def _setting(name: str, value: Any) -> Any:
    """A learner setting: None (the paper's), its config, or a dict of that config's fields."""
    kind = _SETTINGS[name]
    if value is None or isinstance(value, kind):
        return value
    if isinstance(value, dict):
        fields = [f.name for f in dataclasses.fields(kind)]
        unknown = [k for k in value if k not in fields]
        if unknown:
            raise ConfigError(
                f"{name} has no setting {shown(unknown[0])}; {kind.__name__}'s are "
                f"{', '.join(fields)}"
            )
        return kind(**value)
    raise ConfigError(
        f"{name}={shown(value)} is not allowed; use a {kind.__name__} (or a dict of its "
        f"fields), or None for the paper's"
    )


def _checked_observation(observation: Any, *, beams: int) -> np.ndarray:
    """``observation`` as float64, one scan (beams,) or a batch (n, beams) of finite ranges,
    or a ConfigError: the compiled loops read ``beams`` values a row, and a shorter row would
    be read past its end."""
    obs = np.asarray(observation)
    if obs.dtype.kind not in "fiu":
        raise ConfigError(
            f"observation of dtype {obs.dtype} is not allowed; use numbers: the {beams} ranges "
            f"of a scan (metres)"
        )
    if obs.ndim not in (1, 2) or obs.shape[-1] != beams or obs.size == 0:
        raise ConfigError(
            f"observation of shape {obs.shape} is not allowed; this SODA's GNG reads {beams} "
            f"ranges: shape ({beams},), or (n_envs, {beams}) for a vector env's batch"
        )
    obs = obs.astype(np.float64, copy=False)
    bad = ~np.isfinite(obs)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ConfigError(
            f"observation holds {obs[where]} at index {where[0] if len(where) == 1 else where}; "
            f"ranges are finite numbers (metres)"
        )
    return obs


def _features(gng: Any) -> FeatureMap:
    return gng if isinstance(gng, FeatureMap) else FeatureMap(gng)


class _NoCallback:
    def on_training_start(self, *args: Any) -> None:
        pass

    def on_step(self, *args: Any) -> bool:
        return True

    def on_training_end(self) -> None:
        pass


class _FunctionCallback(_NoCallback):
    def __init__(self, fn: Callable[[dict[str, Any], dict[str, Any]], Any]) -> None:
        self.fn = fn

    def on_step(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> bool:
        return self.fn(locals_, globals_) is not False


class _SB3Callback(_NoCallback):
    """An SB3 BaseCallback driven once per episode (its locals: this learn's)."""

    def __init__(self, cb: Any, model: SODA) -> None:
        self.cb = cb
        cb.init_callback(model)  # its model; its training_env is model.get_env()

    def on_training_start(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        self.cb.on_training_start(locals_, globals_)

    def on_step(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> bool:
        self.cb.update_locals(locals_)
        go_on: bool = self.cb.on_step()  # SB3's: False stops learning
        return go_on

    def on_training_end(self) -> None:
        self.cb.on_training_end()


def _callback(callback: Any, model: SODA) -> _NoCallback:
    if callback is None:
        return _NoCallback()
    if hasattr(callback, "on_step") and hasattr(callback, "_init_callback"):
        return _SB3Callback(callback, model)
    if callable(callback):
        return _FunctionCallback(callback)
    raise ConfigError(
        f"callback={shown(callback)} is not allowed; use None, an SB3 BaseCallback or "
        "callback(locals, globals) -> bool"
    )
