"""Agents by name: what ``--agents soda-a1,ppo,mypkg:MyAgent`` resolves to.

The registry (SODA's conditions, stable-baselines3 algorithms, aliases), the rl-zoo style
hyperparameter files, the SB3 trainers (one env, or the native vector env), plugins, and the
env an agent is trained on. Imports nothing else of :mod:`soda_bench.experiments`.
"""
