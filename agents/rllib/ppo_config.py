"""Ray RLlib PPO configuration for rovtune (new API stack, native vector environment).

RLlib's env runners build environments with ``gymnasium.make_vec``. With
``gym_env_vectorize_mode="vector_entry_point"`` they call the registered creator with
``env_config | {"num_envs": M}``, and :func:`rovtune.envs.rllib_env_creator` answers with the
native :class:`rovtune.envs.FuzzyPidTuningVectorEnv`: one Rust engine per env runner steps all
``M`` sub-environments (next-step autoreset, the mode RLlib's episode bookkeeping expects).

The Gymnasium registry does not reach Ray workers, so the creator is registered with
``ray.tune.register_env`` under :data:`ENV_NAME` (:func:`register`), on the driver; Ray ships
the registration to the workers.

Usage::

    import ray
    from ppo_config import build_config, register
    ray.init(num_cpus=2, include_dashboard=False)
    register()
    algo = build_config(num_env_runners=1, num_envs_per_env_runner=64).build_algo()
    print(algo.train()["env_runners"]["episode_return_mean"])
"""

from __future__ import annotations

from typing import Any

#: Name the rovtune creator is registered under with ``ray.tune.register_env``.
ENV_NAME = "rovtune-fuzzy-pid-tuning"

#: Environment arguments (those of ``FuzzyPidTuningVectorEnv`` but ``num_envs``).
DEFAULT_ENV_CONFIG: dict[str, Any] = {
    "suite": "train",
    "action_mode": "residual",
    "decision_periods": 10,
    "threads": 1,  # one engine thread per env runner; scale out with more runners
}


def register(name: str = ENV_NAME) -> str:
    """Register :func:`rovtune.envs.rllib_env_creator` with Ray Tune under ``name``."""
    from ray.tune.registry import register_env

    from rovtune.envs import rllib_env_creator

    register_env(name, rllib_env_creator)
    return name


def build_config(
    *,
    env_config: dict[str, Any] | None = None,
    num_env_runners: int = 1,
    num_envs_per_env_runner: int = 64,
    rollout_fragment_length: int = 100,
    train_batch_size: int | None = None,
    minibatch_size: int = 800,
    num_epochs: int = 5,
    lr: float = 5e-4,
    gamma: float = 0.98,
    lambda_: float = 0.92,
    hidden: tuple[int, ...] = (64, 64),
    seed: int | None = 0,
):
    """A :class:`ray.rllib.algorithms.ppo.PPOConfig` for ``rovtune/FuzzyPidTuning-v0``.

    The defaults mirror ``agents/hyperparams/ppo.yml``: 64 environments, 100-step rollouts
    (one episode of the ``train`` suite per environment), minibatches of 800, 5 epochs.
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    runners = max(num_env_runners, 1)
    batch = train_batch_size or runners * num_envs_per_env_runner * rollout_fragment_length
    config = (
        PPOConfig()
        .environment(ENV_NAME, env_config={**DEFAULT_ENV_CONFIG, **(env_config or {})})
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=num_envs_per_env_runner,
            gym_env_vectorize_mode="vector_entry_point",
            rollout_fragment_length=rollout_fragment_length,
        )
        .training(
            train_batch_size_per_learner=batch,
            minibatch_size=min(minibatch_size, batch),
            num_epochs=num_epochs,
            lr=lr,
            gamma=gamma,
            lambda_=lambda_,
            clip_param=0.2,
            vf_clip_param=100.0,
            entropy_coeff=0.0,
        )
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(hidden), fcnet_activation="tanh"))
        .framework("torch")
    )
    if seed is not None:
        config = config.debugging(seed=seed)
    return config
