"""Gymnasium ids: one per shipped layout, versioned (see CHANGELOG.md for each version)."""

from __future__ import annotations

import gymnasium as gym

from .config import MAX_EPISODE_STEPS

NAMESPACE = "soda_bench"

# layout name -> env name. A change to any env's behaviour bumps its version here and is
# recorded in CHANGELOG.md.
ENV_NAMES = {
    "tmaze": "TMaze",
    "plus": "PlusMaze",
    "l": "LMaze",
    "loop": "LoopMaze",
    "corridor": "Corridor",
    "short": "ShortCorridor",
}
VERSION = 0
ENV_IDS = {layout: f"{NAMESPACE}/{name}-v{VERSION}" for layout, name in ENV_NAMES.items()}
# The same envs with continuous actions (action_type="continuous"), as Gymnasium names its
# own (MountainCarContinuous-v0): an id of its own, so that rl-zoo files can key an entry
# for them.
CONTINUOUS_IDS = {
    layout: f"{NAMESPACE}/{name}Continuous-v{VERSION}" for layout, name in ENV_NAMES.items()
}


def register_envs() -> None:
    for layout, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="soda_bench.envs.gym_env:MazeEnv",
                # make_vec(..., vectorization_mode="vector_entry_point") (and make_vec's
                # default): N robots stepped by one compiled call, kinematic A0 only.
                vector_entry_point="soda_bench.envs.vector_env:MazeVectorEnv",
                kwargs={"layout": layout},
                max_episode_steps=MAX_EPISODE_STEPS,
            )
    for layout, env_id in CONTINUOUS_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="soda_bench.envs.gym_env:MazeEnv",
                kwargs={"layout": layout, "action_type": "continuous"},
                max_episode_steps=MAX_EPISODE_STEPS,
            )
