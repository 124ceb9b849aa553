"""The hyperparameter search spaces ``soda-bench tune`` samples for the shipped SB3 baselines.

Each space is rl-baselines3-zoo's (``rl_zoo3/hyperparams_opt.py``: the same names, ranges and
log scales) with two changes, each because of this benchmark, not taste:

- the number of robots stays the shipped file's (16 on the native vector env, where 16 robots
  cost about what one does), so rollout lengths and batch sizes are ranges that make sense
  with 16 robots on a 2-core CPU: at most 8 192 transitions a PPO rollout, batches of 32 to
  2 048, PPO's epochs {1, 4, 10} (the zoo's 20 doubles a trial's cost for nothing the zoo
  reports);
- the learning rate of PPO and A2C may also decay linearly (the zoo leaves this commented
  out; a linear decay was the one hand-tuned change that helped PPO here, docs/baselines.md).

PPO's and A2C's ``activation_fn`` is the zoo's choice of tanh or ReLU, written in a
``baselines/*.yml`` file as the zoo writes it (``nn.ReLU``, read by name:
``zoo.read_policy_kwargs``). PPO's study of release 2 ran before it was searched: its space
held tanh only (SB3's default), under which the held-out runs' critic saturates
(docs/baselines.md, "Why the tuned PPO collapses").

A sampler takes an Optuna trial and returns the hyperparameters it changes; the rest of the
entry (policy, n_envs, buffer sizes) stays the shipped file's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

# The zoo's named network sizes (convert_onpolicy_params, convert_offpolicy_params).
ON_POLICY_NETS = {
    "tiny": {"pi": [64], "vf": [64]},
    "small": {"pi": [64, 64], "vf": [64, 64]},
    "medium": {"pi": [256, 256], "vf": [256, 256]},
}
OFF_POLICY_NETS = {"small": [64, 64], "medium": [256, 256], "big": [400, 300]}


def _learning_rate(trial: Any, *, schedule: bool) -> float | str:
    lr = trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True)
    if schedule and trial.suggest_categorical("lr_schedule", ["constant", "linear"]) == "linear":
        return f"lin_{lr:.6g}"
    return lr


def sample_ppo(trial: Any, n_envs: int) -> dict[str, Any]:
    n_steps = 2 ** trial.suggest_int("n_steps_pow", 4, 9)  # per robot: 16-512
    # A minibatch larger than the rollout is a setting SB3 warns about and shortens: keep
    # the draw inside the rollout instead of wasting a trial on it.
    batch_size = min(2 ** trial.suggest_int("batch_size_pow", 5, 11), n_steps * n_envs)
    net = trial.suggest_categorical("net_arch", sorted(ON_POLICY_NETS))
    return {
        "n_steps": n_steps,
        "batch_size": batch_size,
        "n_epochs": trial.suggest_categorical("n_epochs", [1, 4, 10]),
        "gamma": 1 - trial.suggest_float("one_minus_gamma", 1e-4, 0.03, log=True),
        "gae_lambda": 1 - trial.suggest_float("one_minus_gae_lambda", 1e-4, 0.1, log=True),
        "learning_rate": _learning_rate(trial, schedule=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 0.1, log=True),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3, 0.4]),
        "max_grad_norm": trial.suggest_float("max_grad_norm", 0.3, 2.0),
        "policy_kwargs": {"net_arch": ON_POLICY_NETS[net], "activation_fn": _activation(trial)},
    }


def _activation(trial: Any) -> str:
    return {"tanh": "nn.Tanh", "relu": "nn.ReLU"}[
        trial.suggest_categorical("activation_fn", ["tanh", "relu"])
    ]


def sample_a2c(trial: Any, n_envs: int) -> dict[str, Any]:
    net = trial.suggest_categorical("net_arch", ["small", "medium"])
    return {
        # per robot, x16 robots: the zoo's 32-2048 transitions an update, and 4x more
        "n_steps": trial.suggest_categorical("n_steps", [2, 4, 8, 16, 32, 64, 128]),
        "gamma": 1 - trial.suggest_float("one_minus_gamma", 1e-4, 0.03, log=True),
        "gae_lambda": 1 - trial.suggest_float("one_minus_gae_lambda", 1e-4, 0.1, log=True),
        "learning_rate": _learning_rate(trial, schedule=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 0.1, log=True),
        "max_grad_norm": trial.suggest_float("max_grad_norm", 0.3, 2.0),
        "policy_kwargs": {"net_arch": ON_POLICY_NETS[net], "activation_fn": _activation(trial)},
    }


def sample_dqn(trial: Any, n_envs: int) -> dict[str, Any]:
    train_freq = trial.suggest_int("train_freq", 1, 10)
    subsample = trial.suggest_int("subsample_steps", 1, min(train_freq, 8))
    net = trial.suggest_categorical("net_arch", sorted(OFF_POLICY_NETS))
    return {
        "gamma": 1 - trial.suggest_float("one_minus_gamma", 1e-4, 0.03, log=True),
        "batch_size": 2 ** trial.suggest_int("batch_size_pow", 5, 9),
        "learning_rate": _learning_rate(trial, schedule=False),
        "train_freq": train_freq,
        # the zoo's update-to-data ratio: one gradient step per `subsample` env steps at most
        "gradient_steps": max(train_freq // subsample, 1),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.0, 0.2),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.0, 0.5),
        "target_update_interval": trial.suggest_int("target_update_interval", 1, 20000, log=True),
        "policy_kwargs": {"net_arch": OFF_POLICY_NETS[net]},
    }


# Agent name -> its sampler (called with the trial and the entry's number of robots).
SAMPLERS: dict[str, Callable[[Any, int], dict[str, Any]]] = {
    "ppo": sample_ppo,
    "a2c": sample_a2c,
    "dqn": sample_dqn,
    "dqn-options": sample_dqn,
    "ppo-options": sample_ppo,
}
