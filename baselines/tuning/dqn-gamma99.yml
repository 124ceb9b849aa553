# DQN tuning candidate: a shorter horizon (gamma 0.99, ~100 steps), which values spread
# faster along; the rest as shipped.
soda_bench/TMaze-v0:
  n_timesteps: 3000000
  policy: MlpPolicy
  batch_size: 64
  n_envs: 16
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: {net_arch: [64, 64]}
  learning_rate: 0.0005
  buffer_size: 100000
  learning_starts: 10000
  gamma: 0.99
  target_update_interval: 2000
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
