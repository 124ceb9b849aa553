soda_bench/TMaze-v0:
  n_timesteps: 13000000          # for rl-zoo3's train: the comparison's budget (docs/baselines.md)
  policy: MlpPolicy
  # Settings for budgets of ~10M primitive steps (docs/baselines.md: A1 has learned there), on
  # a CPU: most of PPO's cost is its gradient passes, so fewer, larger ones.
  n_envs: 16                     # the native vector env steps 16 robots for about the cost of one
  n_steps: 256                   # 16 x 256 = 4096 steps a rollout
  batch_size: 1024
  n_epochs: 4                    # 2.5x cheaper than 10 passes; 3000 rollouts in 12.5M steps
  gamma: 0.999                   # long horizon (~270 steps at best)
  gae_lambda: 0.95
  ent_coef: 0.01                 # sparse progress signal: keep the policy stochastic for longer
  learning_rate: 0.0003          # (net_arch: SB3's default [64, 64])
soda_bench/TMazeContinuous-v0:
  n_timesteps: 13000000          # for rl-zoo3's train: as the discrete entry
  policy: MlpPolicy
  n_steps: 2048
  batch_size: 256
  gamma: 0.999                   # as above
  gae_lambda: 0.95
  ent_coef: 0.0
  learning_rate: 0.0003
  policy_kwargs: {net_arch: [128, 128]}
soda_bench/TMaze-v0/options:
  n_timesteps: 13000000          # for rl-zoo3's train: primitive steps in soda-bench; the zoo cannot build this env
  policy: MlpPolicy
  n_steps: 256                   # a rollout of 256 decisions is already thousands of steps
  batch_size: 64
  n_epochs: 10
  gamma: 0.99                    # per decision
  gae_lambda: 0.95
  ent_coef: 0.01
  learning_rate: 0.0003
soda_bench/Corridor-v0:
  n_timesteps: 150000            # for rl-zoo3's train: the budget of the Corridor learning test
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 128
  gamma: 0.99
  ent_coef: 0.01
  learning_rate: 0.0003
soda_bench/ShortCorridor-v0:
  n_timesteps: 60000             # for rl-zoo3's train: the budget of the learning test (tests/test_baselines.py)
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 128
  gamma: 0.99
  ent_coef: 0.01
  learning_rate: 0.0003
