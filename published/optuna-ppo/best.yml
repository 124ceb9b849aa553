# soda-bench tune --agent ppo: study ppo-tmaze-b6500000-s900, trial 0 of 2 complete,
# success 0.337 over its last 10% of episodes at 6,500,000 steps (seed 900000)
soda_bench/TMaze-v0:
  n_timesteps: 13000000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.9756157441537732
  gae_lambda: 0.9985864064448248
  ent_coef: 0.030142305558202694
  learning_rate: lin_0.000663412
  clip_range: 0.4
  max_grad_norm: 1.6228664766147458
  policy_kwargs:
    net_arch:
      pi:
      - 256
      - 256
      vf:
      - 256
      - 256
