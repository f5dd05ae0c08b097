# PPO hyperparameters of the shipped extended tuner (rovtune/data/models/ppo_extended_tuner), rl-zoo3
# layout. This is the previous ppo.yml, kept unchanged so that the extended
# model's command.txt still reproduces it bit for bit; the 4-gain tuner moved on to ppo.yml.
# Trained with --action-mode extended --init-gains ppo_init_gains.json
#   --val-every 200000 --val-episodes 500 (see docs/agents.md).
rovtune/FuzzyPidTuning-v0:
  n_envs: 256
  n_timesteps: !!float 6e6
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 100
  batch_size: 3200
  n_epochs: 5
  gamma: 0.98
  gae_lambda: 0.92
  learning_rate: lin_5e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, ortho_init=True, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:
    suite: train
    action_mode: absolute
    decision_periods: 10
