"""Ray RLlib PPO on the native vector environment.

:mod:`rovtune.rllib` (``ray.tune.register_env`` with ``rovtune.envs.rllib_env_creator`` and
``gym_env_vectorize_mode="vector_entry_point"``) imports as a package module; its defaults are
the stable-baselines3 ``ppo.yml`` hyperparameters where RLlib has the same knob; a couple of
training iterations run on a local Ray instance (``num_cpus=2``, no dashboard, loopback),
sampling in the driver process (``num_env_runners=0``) with a tiny budget.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

import rovtune.rllib as rl  # noqa: E402
from rovtune.envs import FuzzyPidTuningEnv, FuzzyPidTuningVectorEnv, rllib_env_creator  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "rovtune/FuzzyPidTuning-v0"


def _ppo_yml() -> dict:
    """The SB3 PPO hyperparameters as shipped (package data ``rovtune/data/hyperparams/ppo.yml``)."""
    return yaml.safe_load((ROOT / "envs" / "rovtune" / "data" / "hyperparams" / "ppo.yml").read_text())[ENV_ID]


def test_creator_builds_native_vector_env():
    env = rllib_env_creator({"suite": "train", "num_envs": 3, "threads": 1, "step_info": False})
    assert isinstance(env, FuzzyPidTuningVectorEnv) and env.num_envs == 3
    env.close()
    single = rllib_env_creator({"suite": "train", "threads": 1})
    assert isinstance(single, FuzzyPidTuningEnv)
    single.close()


def test_agents_script_config_is_the_package_one():
    """``agents/rllib/ppo_config.py`` only re-exports :mod:`rovtune.rllib` (no sys.path tricks)."""
    text = (ROOT / "agents" / "rllib" / "ppo_config.py").read_text()
    assert "from rovtune.rllib import" in text and "sys.path.insert" not in text
    assert "sys.path.insert" not in (ROOT / "agents" / "rllib" / "train_ppo.py").read_text()


def test_defaults_mirror_ppo_yml():
    """Every value SB3_PPO claims equals ppo.yml, and the built config uses them."""
    sb3 = _ppo_yml()
    for key, value in rl.SB3_PPO.items():
        if key == "env_kwargs":
            assert value == sb3["env_kwargs"]
        else:
            assert sb3[key] == value, key
    config = rl.build_config()
    assert config.num_env_runners * config.num_envs_per_env_runner == sb3["n_envs"]
    assert config.rollout_fragment_length == sb3["n_steps"]
    assert config.train_batch_size_per_learner == sb3["n_envs"] * sb3["n_steps"]
    assert config.minibatch_size == sb3["batch_size"] and config.num_epochs == sb3["n_epochs"]
    assert config.gamma == sb3["gamma"] and config.lambda_ == sb3["gae_lambda"]
    assert config.lr == [[0, 5e-4], [int(sb3["n_timesteps"]), 0.0]]  # lin_5e-4
    assert config.clip_param == sb3["clip_range"] and config.entropy_coeff == sb3["ent_coef"]
    assert config.vf_loss_coeff == sb3["vf_coef"] and config.grad_clip == sb3["max_grad_norm"]
    for key, value in sb3["env_kwargs"].items():
        assert config.env_config[key] == value, key
    assert config.model_config["vf_share_layers"] is False
    assert config.model_config["fcnet_hiddens"] == [64, 64]


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             configure_logging=False, _node_ip_address="127.0.0.1")
    yield
    ray.shutdown()


def test_rllib_ppo_iterations(local_ray):
    rl.register()
    config = rl.build_config(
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
