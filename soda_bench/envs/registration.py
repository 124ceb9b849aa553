"""Gymnasium ids: one per shipped layout, versioned (see CHANGELOG.md for each version)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from .config import MAX_EPISODE_STEPS
from .generate import LADDER, ladder_layouts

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


# The T-maze at each level of the real-world challenge (soda_bench/envs/challenge.py,
# docs/robustness.md): MazeEnv(challenge=LEVEL) under an id of its own, as realworldrl's
# combined challenges are named tasks.
CHALLENGE_LEVELS = ("easy", "medium", "hard")
CHALLENGE_IDS = {level: f"{NAMESPACE}/TMaze-{level}-v{VERSION}" for level in CHALLENGE_LEVELS}

# The maze family (soda_bench/envs/generate.py): each rung of the difficulty ladder, its
# episodes drawn from the rung's mazes, and generated mazes by seed range (Procgen's train and
# test levels: the default is the training levels 0..199; give layouts= for others).
LADDER_IDS = {rung: f"{NAMESPACE}/MazeLadder-{rung}-v{VERSION}" for rung in LADDER}
FAMILY_ID = f"{NAMESPACE}/MazeFamily-v{VERSION}"
FAMILY_TRAIN = "random:seed=0..199,size=3x3"
FAMILY_TEST = "random:seed=100000..100099,size=3x3"


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> gym.vector.VectorEnv:
    """``make_vec``'s native vector env: :class:`~soda_bench.envs.vector_env.MazeVectorEnv`
    (one compiled call for N kinematic robots), or for ``dynamics="physics"``
    :class:`~soda_bench.envs.physics_vector_env.PhysicsVectorEnv` (one ``mujoco.rollout``
    for N geared robots). Each refuses what it does not take, naming the sync mode."""
    if kwargs.get("dynamics") == "physics":
        from .physics_vector_env import PhysicsVectorEnv

        return PhysicsVectorEnv(num_envs, **kwargs)
    from .vector_env import MazeVectorEnv

    return MazeVectorEnv(num_envs, **kwargs)


def register_envs() -> None:
    for layout, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="soda_bench.envs.gym_env:MazeEnv",
                # make_vec(..., vectorization_mode="vector_entry_point") (and make_vec's
                # default): N robots stepped together, kinematic or geared physics A0 only.
                vector_entry_point="soda_bench.envs.registration:make_vector_env",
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
    for level, env_id in CHALLENGE_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="soda_bench.envs.gym_env:MazeEnv",
                kwargs={"layout": "tmaze", "challenge": level},
                max_episode_steps=MAX_EPISODE_STEPS,
            )
    for rung, env_id in LADDER_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="soda_bench.envs.gym_env:MazeEnv",
                kwargs={"layouts": ladder_layouts(rung)},
                max_episode_steps=MAX_EPISODE_STEPS,
            )
    if FAMILY_ID not in gym.registry:
        gym.register(
            id=FAMILY_ID,
            entry_point="soda_bench.envs.gym_env:MazeEnv",
            kwargs={"layouts": FAMILY_TRAIN},
            max_episode_steps=MAX_EPISODE_STEPS,
        )
