soda_bench/TMaze-v0:
  n_timesteps: 13000000          # for rl-zoo3's train: the comparison's budget (docs/baselines.md)
  policy: MlpPolicy
  # 16 robots on the native vector env, as PPO and DQN: with one robot an update came every 16
  # steps and 13 M steps took about 6 h a run here (630 steps/s); 16 x 16 = 256 steps an update.
  n_envs: 16
  n_steps: 16                    # more than the default 5: smoother advantages over long hallways
  gamma: 0.999                   # long horizon
  ent_coef: 0.01                 # keep exploring
  learning_rate: 0.0007
  policy_kwargs: {net_arch: [128, 128]}
soda_bench/Corridor-v0:
  n_timesteps: 150000            # for rl-zoo3's train: the budget of the Corridor learning test
  policy: MlpPolicy
  n_steps: 16
  gamma: 0.99
  ent_coef: 0.01
  learning_rate: 0.0007
soda_bench/ShortCorridor-v0:
  n_timesteps: 60000             # for rl-zoo3's train: the budget of the learning test (tests/test_baselines.py)
  policy: MlpPolicy
  n_steps: 16
  gamma: 0.99
  ent_coef: 0.01
  learning_rate: 0.0007
