# TD3 hyperparameters for rovtune (rl-zoo3 layout: keyed by Gymnasium env id).
# `rovtune train --algo td3`; also usable with rl_zoo3 (`-conf` this file, rovtune/data/hyperparams/td3.yml).
rovtune/FuzzyPidTuning-v0:
  n_envs: 16
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  train_freq: 1
  gradient_steps: 4
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_kwargs:
    suite: train
    action_mode: residual
    decision_periods: 10
