"""Ray RLlib PPO configuration for rovtune: a re-export of :mod:`rovtune.rllib`.

The builder lives in the package, so it imports from anywhere (no ``sys.path`` changes)::

    import ray
    from rovtune.rllib import build_config, register
    ray.init(num_cpus=2, include_dashboard=False)
    register()
    algo = build_config(num_env_runners=1, num_envs_per_env_runner=64).build_algo()
    print(algo.train()["env_runners"]["episode_return_mean"])

:func:`rovtune.rllib.build_config`'s defaults mirror the shipped ``ppo.yml`` (``rovtune/data/hyperparams``) where RLlib
has the same setting; its docstring lists the mapping and what differs (reward normalisation,
the initial exploration noise and the warm start of the shipped tuner).
"""

from rovtune.rllib import DEFAULT_ENV_CONFIG, ENV_NAME, SB3_PPO, build_config, register

__all__ = ["DEFAULT_ENV_CONFIG", "ENV_NAME", "SB3_PPO", "build_config", "register"]
