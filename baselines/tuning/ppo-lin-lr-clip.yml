# PPO tuning candidate: learning rate and clip range both decay linearly to 0 (as the
# zoo's Atari PPO entries do).
soda_bench/TMaze-v0:
  n_timesteps: 13000000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 256
  batch_size: 1024
  n_epochs: 4
  gamma: 0.999
  gae_lambda: 0.95
  ent_coef: 0.01
  learning_rate: lin_3e-4
  clip_range: lin_0.2
