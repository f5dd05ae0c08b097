# PPO hyperparameters of `make demo`'s own training run (`rovtune demo`, step 3; rl-zoo3 layout).
# The demo adds (rovtune.demo.train_argv): --init-gains <step 2's CMA-ES gains> --exact-start
#   --timesteps 1843200 --val-every 460800 --val-episodes 500 --seed 0
# so that PPO starts exactly at the demo's offline optimum and the folder's model is the best of
# four validated policies on `train`-suite episodes. Against ppo.yml (the shipped 4-gain tuner): 3 epochs
# of minibatches of 6400 instead of 5 of 3200, the same samples per rollout (256 environments x
# 100 decisions). The update phase is most of the training time (docs/agents.md, "Where training
# time goes"), so fewer, larger gradient steps buy more rollouts per second.
rovtune/FuzzyPidTuning-v0:
  n_envs: 256
  n_timesteps: !!float 1843200
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 100
  batch_size: 6400
  n_epochs: 3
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
