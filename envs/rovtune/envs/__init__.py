"""Gymnasium environments of rovtune.

* :class:`FuzzyPidTuningEnv`: the single environment ``rovtune/FuzzyPidTuning-v0``
  (``gymnasium.make``).
* :class:`FuzzyPidTuningVectorEnv`: its native vector environment (``gymnasium.make_vec``,
  next-step autoreset), one Rust engine for all sub-environments.
* :func:`rllib_env_creator`: the creator to register with ``ray.tune.register_env``; it
  builds the vector environment when RLlib passes ``num_envs``
  (``gym_env_vectorize_mode="vector_entry_point"``) and the single environment otherwise.

See ``docs/envs.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rovtune.envs.tuning import FuzzyPidTuningEnv
from rovtune.envs.vector import FuzzyPidTuningVectorEnv

__all__ = ["FuzzyPidTuningEnv", "FuzzyPidTuningVectorEnv", "rllib_env_creator"]


def rllib_env_creator(env_config: Mapping[str, Any]) -> FuzzyPidTuningEnv | FuzzyPidTuningVectorEnv:
    """Build a rovtune environment from an RLlib ``env_config`` (an ``EnvContext`` or dict).

    RLlib's single-agent env runner registers this creator with Gymnasium twice: as the
    ``entry_point`` (called with the plain ``env_config``) and as the ``vector_entry_point``
    (called with ``env_config | {"num_envs": N}``). With ``num_envs`` the native
    :class:`FuzzyPidTuningVectorEnv` is returned, otherwise a :class:`FuzzyPidTuningEnv`
    (``threads`` is dropped then: the single environment is serial).
    """
    config = dict(env_config)
    num_envs = config.pop("num_envs", None)
    if num_envs is not None:
        return FuzzyPidTuningVectorEnv(num_envs=int(num_envs), **config)
    config.pop("threads", None)
    config.pop("step_info", None)
    return FuzzyPidTuningEnv(**config)
