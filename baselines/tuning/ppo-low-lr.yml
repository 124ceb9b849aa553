# PPO tuning candidate: the shipped entry with a third of its learning rate.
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
  learning_rate: 0.0001
