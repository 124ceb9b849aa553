# soda-bench tune --agent a2c: study a2c-tmaze-b6500000-s900, the best of 3 complete trials: trial 0,
# success 0.000 over its last 10% of episodes at 6,500,000 steps (seed 900000)
soda_bench/TMaze-v0:
  n_timesteps: 13000000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 128
  gamma: 0.9991090955335548
  ent_coef: 3.142334455004115e-08
  learning_rate: lin_0.000164817
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU)
  gae_lambda: 0.9762766992700781
  max_grad_norm: 0.4481198094926192
