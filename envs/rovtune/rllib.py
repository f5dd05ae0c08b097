"""Ray RLlib PPO for rovtune: the environment registration and a config mirroring ``ppo.yml``.

RLlib's env runners build their environments with ``gymnasium.make_vec``. With
``gym_env_vectorize_mode="vector_entry_point"`` they call the registered creator with
``env_config | {"num_envs": M}``, and :func:`rovtune.envs.rllib_env_creator` answers with the
native :class:`rovtune.envs.FuzzyPidTuningVectorEnv`: one Rust engine per env runner steps all
``M`` sub-environments (next-step autoreset, the mode RLlib's episode bookkeeping expects).
The Gymnasium registry does not reach Ray workers, so :func:`register` registers the creator
with ``ray.tune.register_env`` under :data:`ENV_NAME` on the driver; Ray ships it to the
workers.

:func:`build_config` returns a ``PPOConfig`` whose defaults are those of the stable-baselines3
hyperparameters ``rovtune/data/hyperparams/ppo.yml``, package data (:data:`SB3_PPO` lists them; a test compares
the two) wherever RLlib has the same knob:

* ``n_envs: 256``: 1 env runner x ``num_envs_per_env_runner=256``;
* ``n_steps: 100`` (one ``train`` episode): ``rollout_fragment_length=100``, so
  ``train_batch_size_per_learner = 256 x 100 = 25600``;
* ``batch_size: 3200``, ``n_epochs: 5``: ``minibatch_size=3200``, ``num_epochs=5``;
* ``gamma: 0.99``, ``gae_lambda: 0.92``: ``gamma``, ``lambda_``;
* ``learning_rate: lin_5e-4`` over ``n_timesteps: 12e6``: the ``lr`` schedule
  ``[[0, 5e-4], [12e6, 0]]``;
* ``clip_range: 0.2``, ``ent_coef: 0``, ``vf_coef: 0.5``, ``max_grad_norm: 0.5``:
  ``clip_param``, ``entropy_coeff``, ``vf_loss_coeff``, ``grad_clip`` (global norm);
* no value clipping (SB3's ``clip_range_vf=None``): ``vf_clip_param=1e6``;
* ``net_arch=dict(pi=[64, 64], vf=[64, 64])``, tanh: ``fcnet_hiddens=[64, 64]``,
  ``fcnet_activation="tanh"``, ``vf_share_layers=False``;
* ``norm_obs=True``: RLlib's ``MeanStdFilter`` connector (running mean and std, clipped to
  +-10 like ``VecNormalize``);
* ``env_kwargs`` (``train`` suite, ``absolute`` actions, 10 periods per step): ``env_config``.

What RLlib cannot mirror (so results of the two are not expected to match):

* ``norm_reward=True``: SB3 scales rewards by the running std of the discounted return;
  RLlib has no such connector: rewards go in unscaled.
* ``log_std_init=-2`` (exploration std 0.14): RLlib's default Gaussian head computes the log
  std from the network (``free_log_std=False``), starting near std 1.
* ``--init-gains`` with ``rovtune/data/hyperparams/ppo_init_gains.json`` (the warm start of the shipped
  tuner, the policy's initial mean action at tuned gains) is a ``rovtune train`` option; here
  the initial mean action is 0, the middle of each gain range.
* ``ortho_init``: RLlib initialises its layers with its own defaults.
"""

from __future__ import annotations

from typing import Any

#: Name the rovtune creator is registered under with ``ray.tune.register_env``.
ENV_NAME = "rovtune-fuzzy-pid-tuning"

#: The stable-baselines3 PPO hyperparameters this config mirrors (``rovtune/data/hyperparams/ppo.yml``, package data,
#: the numeric keys and the environment arguments).
SB3_PPO: dict[str, Any] = {
    "n_envs": 256,
    "n_timesteps": 12e6,
    "n_steps": 100,
    "batch_size": 3200,
    "n_epochs": 5,
    "gamma": 0.99,
    "gae_lambda": 0.92,
    "learning_rate": "lin_5e-4",
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "env_kwargs": {"suite": "train", "action_mode": "absolute", "decision_periods": 10},
}

#: Environment arguments (those of ``FuzzyPidTuningVectorEnv`` but ``num_envs``).
DEFAULT_ENV_CONFIG: dict[str, Any] = {
    **SB3_PPO["env_kwargs"],
    "threads": 1,  # one engine thread per env runner; scale out with more runners
}


def register(name: str = ENV_NAME) -> str:
    """Register :func:`rovtune.envs.rllib_env_creator` with Ray Tune under ``name``."""
    from ray.tune.registry import register_env

    from rovtune.envs import rllib_env_creator

    register_env(name, rllib_env_creator)
    return name


def _mean_std_filter(env: Any = None, spaces: Any = None, device: Any = None) -> Any:
    """The env-to-module connector normalising observations (SB3's ``norm_obs``, clip 10)."""
    from ray.rllib.connectors.env_to_module import MeanStdFilter

    return MeanStdFilter(clip_by_value=10.0)


def build_config(
    *,
    env_config: dict[str, Any] | None = None,
    num_env_runners: int = 1,
    num_envs_per_env_runner: int = SB3_PPO["n_envs"],
    rollout_fragment_length: int = SB3_PPO["n_steps"],
    train_batch_size: int | None = None,
    minibatch_size: int = SB3_PPO["batch_size"],
    num_epochs: int = SB3_PPO["n_epochs"],
    lr: float = 5e-4,
    total_timesteps: float | None = SB3_PPO["n_timesteps"],
    gamma: float = SB3_PPO["gamma"],
    lambda_: float = SB3_PPO["gae_lambda"],
    hidden: tuple[int, ...] = (64, 64),
    normalize_observations: bool = True,
    seed: int | None = 0,
) -> Any:
    """A :class:`ray.rllib.algorithms.ppo.PPOConfig` for ``rovtune/FuzzyPidTuning-v0``.

    The defaults mirror ``rovtune/data/hyperparams/ppo.yml``, package data (see the module docstring for the
    mapping and for what differs). ``train_batch_size`` defaults to
    ``max(num_env_runners, 1) * num_envs_per_env_runner * rollout_fragment_length``; the
    learning rate falls linearly from ``lr`` to 0 at ``total_timesteps`` (``None``: constant).
    Call :func:`register` (after ``ray.init``) before ``config.build_algo()``.
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    runners = max(int(num_env_runners), 1)
    batch = int(train_batch_size or runners * num_envs_per_env_runner * rollout_fragment_length)
    schedule: Any = lr if total_timesteps is None else [[0, lr], [int(total_timesteps), 0.0]]
    config = (
        PPOConfig()
        .environment(ENV_NAME, env_config={**DEFAULT_ENV_CONFIG, **(env_config or {})})
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=num_envs_per_env_runner,
            gym_env_vectorize_mode="vector_entry_point",
            rollout_fragment_length=rollout_fragment_length,
            env_to_module_connector=_mean_std_filter if normalize_observations else None,
        )
        .training(
            train_batch_size_per_learner=batch,
            minibatch_size=min(minibatch_size, batch),
            num_epochs=num_epochs,
            lr=schedule,
            gamma=gamma,
            lambda_=lambda_,
            clip_param=SB3_PPO["clip_range"],
            vf_clip_param=1e6,
            entropy_coeff=SB3_PPO["ent_coef"],
            vf_loss_coeff=SB3_PPO["vf_coef"],
            grad_clip=SB3_PPO["max_grad_norm"],
            grad_clip_by="global_norm",
        )
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=list(hidden), fcnet_activation="tanh", vf_share_layers=False
            )
        )
        .framework("torch")
    )
    if seed is not None:
        config = config.debugging(seed=seed)
    return config
