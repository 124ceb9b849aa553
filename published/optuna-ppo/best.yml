# soda-bench tune --agent ppo: study ppo-tmaze-b6500000-s900, trial 3 of 5 complete,
# success 0.673 over its last 10% of episodes at 6,500,000 steps (seed 900002)
soda_bench/TMaze-v0:
  n_timesteps: 13000000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 64
  batch_size: 32
  n_epochs: 10
  gamma: 0.9994475652857583
  gae_lambda: 0.9993683422553675
  ent_coef: 3.93592531364688e-05
  learning_rate: 0.00026868757304261134
  clip_range: 0.3
  max_grad_norm: 1.7391545251076956
  policy_kwargs:
    net_arch:
      pi:
      - 256
      - 256
      vf:
      - 256
      - 256
