# soda-bench tune --agent ppo: study ppo-tmaze-b6500000-s900, the best of 7 complete trials: trial 7,
# success 1.000 over its last 10% of episodes at 6,500,000 steps (seed 900005)
soda_bench/TMaze-v0:
  n_timesteps: 13000000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 256
  batch_size: 128
  n_epochs: 10
  gamma: 0.9968999256369749
  gae_lambda: 0.9996386413292747
  ent_coef: 0.00010595816248008732
  learning_rate: lin_8.78481e-05
  clip_range: 0.3
  max_grad_norm: 0.9942014290151727
  policy_kwargs:
    net_arch:
      pi:
      - 256
      - 256
      vf:
      - 256
      - 256
