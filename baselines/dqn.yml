soda_bench/TMaze-v0:
  n_timesteps: 13000000          # for rl-zoo3's train: the comparison's budget (docs/baselines.md)
  policy: MlpPolicy
  learning_rate: 0.0005          # 180 inputs in metres, rewards -1/-5: a middling rate is stable
  buffer_size: 100000            # 10 episodes of 10 000 steps; 72 MB of float32 scans
  learning_starts: 10000         # one full random episode before the first update
  batch_size: 64
  gamma: 0.999                   # the task is ~270 steps long: gamma 0.99 sees only ~100 ahead
  # For budgets of ~10M primitive steps on a CPU (docs/baselines.md): 16 robots on the native
  # vector env, one gradient step per vector step (16 transitions; 4 samples per transition).
  n_envs: 16
  train_freq: 1
  gradient_steps: 1
  target_update_interval: 2000   # env steps (SB3 divides it by n_envs)
  exploration_fraction: 0.2      # long horizon: keep exploring through the first fifth
  exploration_final_eps: 0.05
  policy_kwargs: {net_arch: [64, 64]}
soda_bench/TMaze-v0/options:
  n_timesteps: 13000000          # for rl-zoo3's train: primitive steps in soda-bench; the zoo cannot build this env
  policy: MlpPolicy
  learning_rate: 0.0005
  buffer_size: 20000             # an options episode is ~10-200 decisions, not 10 000 steps
  learning_starts: 500
  batch_size: 64
  gamma: 0.99                    # per decision: ~10-25 decisions to the goal
  train_freq: 1                  # decisions are expensive (tens of primitive steps): learn from each
  target_update_interval: 500
  exploration_fraction: 0.3
  exploration_final_eps: 0.05
  policy_kwargs: {net_arch: [64, 64]}
soda_bench/Corridor-v0:
  n_timesteps: 150000            # for rl-zoo3's train: the budget of the Corridor learning test
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 50000
  learning_starts: 1000
  batch_size: 64
  gamma: 0.99                    # ~120 steps to the goal
  train_freq: 4
  target_update_interval: 500
  exploration_fraction: 0.3
  exploration_final_eps: 0.05
soda_bench/ShortCorridor-v0:
  n_timesteps: 60000             # for rl-zoo3's train: the budget of the learning test (tests/test_baselines.py)
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 50000             # the whole budget of the learning test fits
  learning_starts: 1000
  batch_size: 64
  gamma: 0.99                    # ~10 steps to the goal at best
  train_freq: 4
  target_update_interval: 500
  exploration_fraction: 0.3      # random actions reach the goal in ~1/3 of the episodes
  exploration_final_eps: 0.05
