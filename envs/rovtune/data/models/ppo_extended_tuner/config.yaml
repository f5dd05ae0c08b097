algo: ppo
env_id: rovtune/FuzzyPidTuning-v0
rovtune_version: 0.1.0
seed: 0
num_envs: 256
timesteps: 12000000
hyperparams_source: envs/rovtune/data/hyperparams/ppo_extended.yml
hyperparams:
  n_envs: 256
  n_timesteps: 12000000
  policy: MlpPolicy
  normalize: dict(norm_obs=True, norm_reward=True)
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
  policy_kwargs: dict(log_std_init=-1.0, ortho_init=True, net_arch=dict(pi=[64, 64],
    vf=[64, 64]))
  env_kwargs:
    suite: train
    decision_periods: 10
    action_mode: extended
    gain_ranges: null
    residual_scale: 0.5
    controller: fuzzy
    reward_weights: null
    project_certified: false
normalize:
  norm_obs: true
  norm_reward: true
  gamma: 0.98
env:
  suite: train
  decision_periods: 10
  action_mode: extended
  gain_ranges: null
  residual_scale: 0.5
  controller: fuzzy
  reward_weights: null
  project_certified: false
suite_toml: 'base_seed = 1000000

  control_period = 0.1

  corridor = 30.0

  description = "docs/model.md section 9 ranges: mixed paths, speed steps, drifting
  current (training seeds)"

  duration = 100.0

  episodes = 2000

  name = "train"

  paper_mode = false

  substeps = 1

  vehicle = "remus100"


  [current]

  direction_deg = [-180.0, 180.0]

  max_speed = 0.8

  mu = 0.02

  sigma_direction = 0.03

  sigma_speed = 0.02

  speed = [0.0, 0.5]


  [disturbance]

  paper_force = [0.0, 1.5]

  random_force = [0.0, 2.0]


  [path]

  direction = "random"

  kinds = ["circle", "lawnmower", "sinusoid", "spline"]

  size = [15.0, 40.0]


  [speed]

  k_u = 5.0

  step_probability = 0.5

  step_time = [30.0, 70.0]

  u_cmd = [1.0, 2.0]

  u_cmd_after = [1.0, 2.0]


  [start]

  along_offset = 0.0

  heading_error_deg = [-45.0, 45.0]

  lateral_offset = [-10.0, 10.0]

  '
eval_suite: test
init_gains:
  source: envs/rovtune/data/hyperparams/ppo_init_gains.json
  gains:
  - 5.696042940110182
  - 0.735529319586392
  - 0.5683525432231252
  - 0.5547460242609668
  - 2.0
  - 1.0
  - 2.2
  - 0.3
  - 1.5707963267948966
  action:
  - 0.40027129650115967
  - 0.4710586369037628
  - 0.830061674118042
  - 0.4150824546813965
  - -5.637851296924623e-17
  - 0.36728164553642273
  - 0.068751759827137
  - 0.053605109453201294
  - 1.0
  exact: false
paired_baseline:
  gains:
  - 5.696042940110182
  - 0.735529319586392
  - 0.5683525432231252
  - 0.5547460242609668
  - 2.0
  - 1.0
  - 2.2
  - 0.3
  - 1.5707963267948966
resume: null
command: rovtune train --algo ppo --hyperparams envs/rovtune/data/hyperparams/ppo_extended.yml
  --timesteps 12000000 --seed 0 --action-mode extended --out envs/rovtune/data/models/ppo_extended_tuner --paired-baseline
  --init-gains envs/rovtune/data/hyperparams/ppo_init_gains.json --threads
  1 --checkpoint-every 0 --val-every 200000 --val-episodes 500 --no-progress --no-tensorboard
validation:
  suite: train
  base_seed: 5000000
  episodes: 500
  every: 200000
  select: best
