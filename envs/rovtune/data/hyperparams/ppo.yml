# PPO hyperparameters for rovtune (rl-zoo3 layout: keyed by Gymnasium env id).
# Shipped in the package (rovtune/data/hyperparams): the default of `rovtune train --algo ppo`; also
# `python -m rl_zoo3.train --gym-packages rovtune --env rovtune/FuzzyPidTuning-v0 --algo ppo
#  -conf $(python -c 'import rovtune.zoo as z; print(z.hyperparams_file("ppo"))')`. `env_kwargs` are the environment's constructor arguments.
# The shipped tuner (rovtune/data/models/ppo_fuzzy_tuner, `sb3:ppo_fuzzy_tuner`) was trained with this file plus
#   --init-gains ppo_init_gains.json (beside this file) --val-every 200000 --val-episodes 2000
# (see its command.txt and docs/agents.md for the measurements behind these choices). Against
# the previous settings (kept as ppo_extended.yml for the extended tuner): small exploration
# noise around the warm start (log_std_init -2, std 0.14 instead of 0.37), gamma 0.99 and 12 M
# steps instead of 6 M.
rovtune/FuzzyPidTuning-v0:
  n_envs: 256
  n_timesteps: !!float 12e6
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 100
  batch_size: 3200
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.92
  learning_rate: lin_5e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-2.0, ortho_init=True, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:
    suite: train
    action_mode: absolute
    decision_periods: 10
