"""stable-baselines3 agents as experiment runs: the same store, seeds and budgets as SODA.

An SB3 run (:func:`~soda_bench.experiments.runs.run_sb3`) trains for ``budget_steps`` primitive
steps (wrapper steps of the options SMDP count their τ primitive steps) and writes one row per
finished episode. A run is committed to the store in one transaction when it ends: a run killed
midway is redone from its seed on resume, which gives the same episodes (SB3 on the CPU with a
fixed seed and one thread is deterministic).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from ..agents.checks import check_int, check_layout
from ..errors import ConfigError, StoreError

REPORT_EVERY_S = 5.0  # how often a running SB3 run publishes its step count
MAX_ENVS = 1024  # n_envs of a hyperparameter entry: environments stepped side by side
MAX_SB3_SEED = 2**32 - 1  # SB3 seeds numpy's legacy global generator, which takes 32 bits

# agent name -> (SB3 class, action space of the env it learns on)
SB3_AGENTS: dict[str, tuple[str, str]] = {
    "dqn": ("DQN", "discrete"),
    "ppo": ("PPO", "discrete"),
    "a2c": ("A2C", "discrete"),
    "ppo-cont": ("PPO", "continuous"),
    "sac-cont": ("SAC", "continuous"),
    "dqn-options": ("DQN", "options"),
    "ppo-options": ("PPO", "options"),
}


def baselines_dir() -> Path:
    """``baselines/`` beside the package in a checkout, inside it in a wheel."""
    pkg = Path(__file__).resolve().parent.parent
    for p in (pkg / "baselines", pkg.parent / "baselines"):
        if p.is_dir():
            return p
    raise StoreError(
        pkg / "baselines",
        "the baselines/ hyperparameter files are missing from this install; reinstall soda_bench",
    )


def sb3_env_id(layout: str) -> str:
    """The Gymnasium id whose hyperparameters a layout uses: its own id if it is a shipped
    layout, else the T-maze's."""
    from ..envs.registration import ENV_IDS

    return ENV_IDS.get(layout, ENV_IDS["tmaze"])


def check_agent(agent: Any) -> str:
    """``agent`` if it names an SB3 agent, else a ConfigError listing them."""
    if not isinstance(agent, str) or agent not in SB3_AGENTS:
        raise ConfigError(f"unknown SB3 agent {agent!r}; available: {sorted(SB3_AGENTS)}")
    return agent


def hyperparams(agent: str, env_id: str) -> dict[str, Any]:
    """The YAML entry for ``agent`` on ``env_id`` (rl-zoo style keys, see baselines/README).

    The file is read like an experiment file (UTF-8, a key given twice refused) and the entry
    checked: a mapping of names to values, ``policy`` a string, ``n_envs`` a count. Names
    SB3 does not know are refused when a run builds its model (:func:`check_hyperparams`).
    """
    from .config import load_yaml_strict, yaml_problem

    check_agent(agent)
    algo, space = SB3_AGENTS[agent]
    path = baselines_dir() / f"{algo.lower()}.yml"
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as err:
        raise StoreError(path, f"cannot be read ({err.strerror or err})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file") from None
    try:
        table = load_yaml_strict(text) or {}
    except Exception as err:  # yaml.YAMLError, or RecursionError for absurd nesting
        raise ConfigError(f"{path}: not valid YAML ({yaml_problem(err)})") from None
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of env ids to entries")
    key = env_id if space == "discrete" else f"{env_id}/{space}"
    if key not in table:
        raise ConfigError(
            f"{path} has no entry {key!r} for agent {agent!r}; it has {sorted(map(str, table))}"
        )
    entry = table[key]
    if not isinstance(entry, dict) or not all(isinstance(k, str) for k in entry):
        raise ConfigError(f"{path}: entry {key!r} must be a mapping of hyperparameter names")
    if not isinstance(entry.get("policy", "MlpPolicy"), str):
        raise ConfigError(f"{path}: entry {key!r}: policy={entry['policy']!r}; use a name")
    if "n_envs" in entry:
        check_int("n_envs", entry["n_envs"], lo=1, hi=MAX_ENVS, what=f" ({path}, entry {key!r})")
    return dict(entry)


def check_hyperparams(agent: str, params: dict[str, Any], model_class: Any) -> None:
    """Refuse hyperparameter names ``model_class`` (the SB3 algorithm) does not take: SB3
    would raise a bare TypeError from deep inside its constructor."""
    import inspect

    taken = set(inspect.signature(model_class.__init__).parameters) - {"self", "env", "seed"}
    taken -= {"device", "verbose"}  # set by the runner
    unknown = sorted(set(params) - taken)
    if unknown:
        algo, _ = SB3_AGENTS[agent]
        raise ConfigError(
            f"{baselines_dir() / (algo.lower() + '.yml')}: unknown {algo} hyperparameter(s) "
            f"{unknown} for agent {agent!r}; {algo} takes {sorted(taken)}"
        )


def make_env(
    agent: str,
    layout: str,
    max_episode_steps: int,
    features: Any = None,
    *,
    options: Any = None,
    gamma: float = 1.0,
) -> Any:
    """The env an SB3 agent learns on; options agents get ``SodaOptionsEnv`` over
    ``features`` (a FeatureMap or GNG file) with the experiment's control-law settings."""
    import gymnasium as gym

    from ..wrappers import SodaOptionsEnv

    _, space = SB3_AGENTS[check_agent(agent)]
    env_id = sb3_env_id(layout)
    kwargs: dict[str, Any] = {"layout": layout, "max_episode_steps": max_episode_steps}
    if space == "continuous":
        kwargs["action_type"] = "continuous"
    env = gym.make(env_id, **kwargs)
    if space == "options":
        if features is None:
            raise ConfigError(f"agent {agent!r} needs a GNG (a GNG file or a FeatureMap)")
        env = SodaOptionsEnv(env, features, options=options, gamma=gamma)
    return env


def _fresh() -> dict[str, float]:
    return {"return": 0.0, "steps": 0, "decisions": 0, "collisions": 0}


def _callback_class() -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeRecorder(BaseCallback):
        """Per-episode metrics from the env's infos; stops at the primitive-step budget."""

        def __init__(self, budget: int, report: Any = None) -> None:
            super().__init__()
            self.budget = budget
            self.report = report  # called with the primitive steps so far, every few seconds
            self._last_report = time.perf_counter()
            self.steps_total = 0
            self.episodes: list[dict[str, Any]] = []
            self._cur: list[dict[str, float]] = []  # the running episode of each env
            self._t0: list[float] = []

        def _on_step(self) -> bool:
            loc = self.locals
            infos, rewards, dones = loc["infos"], loc["rewards"], loc["dones"]
            if not self._cur:
                self._cur = [_fresh() for _ in infos]
                self._t0 = [time.perf_counter()] * len(infos)
            for i, info in enumerate(infos):
                tau = int(info.get("tau", 1))
                c = self._cur[i]
                c["return"] += float(rewards[i])
                c["steps"] += tau
                c["decisions"] += 1
                c["collisions"] += int(info.get("collisions", info.get("collided", 0)))
                self.steps_total += tau
                if dones[i]:
                    success = bool(info.get("is_success", False))
                    now = time.perf_counter()
                    self.episodes.append(
                        {
                            **c,
                            "success": success,
                            "truncated": not success,
                            "wall_time": now - self._t0[i],
                        }
                    )
                    self._t0[i] = now
                    self._cur[i] = _fresh()
            # SB3's schedules (DQN's epsilon decay, learning-rate and clip-range schedules) run
            # on num_timesteps / _total_timesteps. Make that the share of the primitive-step
            # budget spent, so that an options agent, whose steps are options of ~100
            # primitive steps, explores over the same share of its budget as any other.
            n = self.model.num_timesteps
            if self.steps_total and n:
                self.model._total_timesteps = max(n, round(n * self.budget / self.steps_total))
            if self.report is not None and time.perf_counter() - self._last_report > REPORT_EVERY_S:
                self._last_report = time.perf_counter()
                self.report(self.steps_total)
            return self.steps_total < self.budget

    return EpisodeRecorder


def train_sb3(
    agent: str,
    *,
    layout: str,
    seed: int,
    budget_steps: int,
    max_episode_steps: int,
    gng_path: Any = None,
    options: Any = None,
    gamma: float = 1.0,
    report: Any = None,
) -> list[dict[str, Any]]:
    """Train one SB3 agent; return its finished episodes (dicts of the episode metrics).
    ``gng_path`` (a file or a FeatureMap) is needed by the options agents; ``report``, if
    given, is called now and then with the primitive steps trained so far."""
    check_agent(agent)
    check_layout(layout)
    seed = check_int("seed", seed, lo=0, hi=MAX_SB3_SEED, what=" (SB3 seeds are 32-bit)")
    budget_steps = check_int("budget_steps", budget_steps, lo=1, hi=10**12)
    max_episode_steps = check_int("max_episode_steps", max_episode_steps, lo=1)
    if SB3_AGENTS[agent][1] == "options" and gng_path is None:
        raise ConfigError(f"agent {agent!r} needs a GNG: give gng_path (a GNG file or FeatureMap)")

    import stable_baselines3 as sb3
    import torch

    torch.set_num_threads(1)  # as fast as two threads here, and runs side by side instead
    algo, _ = SB3_AGENTS[agent]
    params = hyperparams(agent, sb3_env_id(layout))
    policy = params.pop("policy", "MlpPolicy")
    n_envs = params.pop("n_envs", 1)
    n_envs = check_int("n_envs", n_envs, lo=1, hi=MAX_ENVS, what=f" (the {agent} hyperparameters)")
    check_hyperparams(agent, params, getattr(sb3, algo))

    def one_env() -> Any:
        return make_env(agent, layout, max_episode_steps, gng_path, options=options, gamma=gamma)

    if n_envs == 1:
        env = one_env()
    else:  # SB3 seeds env i with seed + i; episodes are recorded in the order they end
        from stable_baselines3.common.vec_env import DummyVecEnv

        env = DummyVecEnv([one_env] * n_envs)
    model = getattr(sb3, algo)(policy, env, seed=seed, device="cpu", verbose=0, **params)
    recorder = _callback_class()(budget_steps, report)
    # Options steps are worth many primitive steps: the callback, not total_timesteps, stops.
    model.learn(total_timesteps=budget_steps, callback=recorder)
    env.close()
    return recorder.episodes


def is_sb3(agent: str) -> bool:
    return agent in SB3_AGENTS
