# DQN tuning candidate: slower, steadier value learning (the zoo's Atari-like settings):
# a lower rate, a target network updated 5x less often, a buffer of 50 episodes.
soda_bench/TMaze-v0:
  n_timesteps: 3000000
  policy: MlpPolicy
  batch_size: 64
  n_envs: 16
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: {net_arch: [64, 64]}
  learning_rate: 0.0001
  buffer_size: 500000
  learning_starts: 10000
  gamma: 0.999
  target_update_interval: 10000
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
