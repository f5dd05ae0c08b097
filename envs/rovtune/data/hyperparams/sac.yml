# SAC hyperparameters for rovtune (rl-zoo3 layout: keyed by Gymnasium env id).
# `rovtune train --algo sac`; also usable with rl_zoo3 (`-conf` this file, rovtune/data/hyperparams/sac.yml).
rovtune/FuzzyPidTuning-v0:
  n_envs: 16
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  env_kwargs:
    suite: train
    action_mode: residual
    decision_periods: 10
