soda_bench/TMazeContinuous-v0:
  n_timesteps: 13000000          # for rl-zoo3's train: as the discrete entry
  policy: MlpPolicy
  learning_rate: 0.0003
  buffer_size: 200000            # 20 full episodes
  learning_starts: 10000         # one full random episode first
  batch_size: 256
  gamma: 0.999                   # long horizon
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: {net_arch: [128, 128]}
