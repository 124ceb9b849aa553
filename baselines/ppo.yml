# Release 2 (soda_bench.experiments.lineup.zoo.RELEASES): the T-maze entry is the best trial of
# PPO's Optuna study (published/optuna-ppo: trial 7 of 8 finished, success 1.000 over its last 10% of
# episodes at 6.5 M primitive steps on tuning seed 900, which no evaluation uses; TPE sampler,
# median pruner, the zoo's search space: docs/baselines.md, "The Optuna pass"). The hand-tuned
# entry it replaces is baselines/releases/1/ppo.yml, which experiments of release 1 read.
soda_bench/TMaze-v0:
  n_timesteps: 13000000          # for rl-zoo3's train: the comparison's budget (docs/baselines.md)
  policy: MlpPolicy
  n_envs: 16                     # not searched: the native vector env steps 16 robots for about the cost of one
  n_steps: 256                   # 16 x 256 = 4096 steps a rollout
  batch_size: 128
  n_epochs: 10
  gamma: 0.9968999256369749      # the study's 1 - 0.0031: ~320 steps ahead, about the route's length
  gae_lambda: 0.9996386413292747
  ent_coef: 0.00010595816248008732
  learning_rate: lin_8.78481e-05 # decays linearly to 0 over the budget
  clip_range: 0.3
  max_grad_norm: 0.9942014290151727
  policy_kwargs: {net_arch: {pi: [256, 256], vf: [256, 256]}}  # the zoo's "medium"
soda_bench/TMazeContinuous-v0:
  n_timesteps: 13000000          # for rl-zoo3's train: as the discrete entry
  policy: MlpPolicy
  n_steps: 2048
  batch_size: 256
  gamma: 0.999                   # as above
  gae_lambda: 0.95
  ent_coef: 0.0
  learning_rate: 0.0003
  policy_kwargs: {net_arch: [128, 128]}
soda_bench/TMaze-v0/options:
  n_timesteps: 13000000          # for rl-zoo3's train: primitive steps in soda-bench; the zoo cannot build this env
  policy: MlpPolicy
  n_steps: 256                   # a rollout of 256 decisions is already thousands of steps
  batch_size: 64
  n_epochs: 10
  gamma: 0.99                    # per decision
  gae_lambda: 0.95
  ent_coef: 0.01
  learning_rate: 0.0003
soda_bench/Corridor-v0:
  n_timesteps: 150000            # for rl-zoo3's train: the budget of the Corridor learning test
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 128
  gamma: 0.99
  ent_coef: 0.01
  learning_rate: 0.0003
soda_bench/ShortCorridor-v0:
  n_timesteps: 60000             # for rl-zoo3's train: the budget of the learning test (tests/test_baselines.py)
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 128
  gamma: 0.99
  ent_coef: 0.01
  learning_rate: 0.0003
