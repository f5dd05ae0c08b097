"""Ray RLlib PPO on the native vector environment: a couple of training iterations.

Uses ``agents/rllib/ppo_config.py`` (``ray.tune.register_env`` with
``rovtune.envs.rllib_env_creator`` and ``gym_env_vectorize_mode="vector_entry_point"``) on a
local Ray instance (``num_cpus=2``, no dashboard, loopback), sampling in the driver process
(``num_env_runners=0``) with a tiny budget.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

from rovtune.envs import FuzzyPidTuningEnv, FuzzyPidTuningVectorEnv, rllib_env_creator  # noqa: E402

CONFIG_FILE = Path(__file__).resolve().parents[1] / "agents" / "rllib" / "ppo_config.py"


def _load_config_module():
    spec = importlib.util.spec_from_file_location("rovtune_rllib_ppo_config", CONFIG_FILE)
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def test_creator_builds_native_vector_env():
    env = rllib_env_creator({"suite": "train", "num_envs": 3, "threads": 1, "step_info": False})
    assert isinstance(env, FuzzyPidTuningVectorEnv) and env.num_envs == 3
    env.close()
    single = rllib_env_creator({"suite": "train", "threads": 1})
    assert isinstance(single, FuzzyPidTuningEnv)
    single.close()


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             configure_logging=False, _node_ip_address="127.0.0.1")
    yield
    ray.shutdown()


def test_rllib_ppo_iterations(local_ray):
    cfg = _load_config_module()
    cfg.register()
    config = cfg.build_config(
        env_config={"suite": "train", "action_mode": "residual"},
        num_env_runners=0,
        num_envs_per_env_runner=8,
        rollout_fragment_length=50,
        minibatch_size=100,
        num_epochs=1,
        hidden=(16,),
    )
    algo = config.build_algo()
    try:
        env = algo.env_runner.env.unwrapped
        assert isinstance(env, FuzzyPidTuningVectorEnv) and env.num_envs == 8
        returns = []
        for _ in range(3):
            result = algo.train()
            runners = result["env_runners"]
            returns.append(runners.get("episode_return_mean", np.nan))
        # 3 x 50 steps per sub-env: each finished one 100-step episode
        assert result["num_env_steps_sampled_lifetime"] >= 3 * 8 * 50
        assert runners["num_episodes_lifetime"] >= 8
        assert np.isfinite(returns).any() and np.nanmax(returns) < 0.0  # rewards are costs
    finally:
        algo.stop()
