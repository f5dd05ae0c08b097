"""The training step of ``rovtune demo`` (:func:`rovtune.demo.train_argv`, the package's
``ppo_demo.yml``) and the exact warm start it uses (``--init-gains ... --exact-start``):

* the recipe, at a tiny budget (one rollout), gives the same weights and the same actions
  for the same seed, and other weights from another warm start;
* with ``exact`` the initial policy's deterministic action is the warm start's on every
  observation, and maps to the intended gains (absolute mode: the CMA-ES gains; residual
  mode: the paper's); without it, the action layer's random weights move it;
* ``--exact-start`` without ``--init-gains`` is a ``ConfigError``; the time-share record of
  ``train_log.json`` adds up.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import rovtune  # noqa: E402
from rovtune import demo, train, zoo  # noqa: E402
from rovtune.sb3 import RovtuneVecEnv  # noqa: E402

INIT_GAINS = zoo.HYPERPARAMS_DIR / "ppo_init_gains.json"


def _weights(folder):
    import torch

    return torch.load(folder / "policy.pt", weights_only=True)


def _actions(folder, obs):
    policy, norm, _ = train.load_policy(folder)
    actions, _ = policy.predict(norm.normalize_obs(obs), deterministic=True)
    return actions


def test_demo_recipe_is_deterministic_for_a_fixed_seed(tmp_path):
    runs = {}
    for name, init in (("a", INIT_GAINS), ("b", INIT_GAINS), ("paper", "paper")):
        folder, msg = demo._train(tmp_path / name, 25_600, 1, progress=False, init_gains=init, val_episodes=4)
        assert folder is not None, msg
        runs[name] = folder
    config = json.loads(json.dumps(train.load_policy(runs["a"])[2]))
    assert config["hyperparams_source"].endswith("ppo_demo.yml") and config["init_gains"]["exact"] is True
    assert config["validation"]["episodes"] == 4 and config["seed"] == 0
    wa, wb, wp = (_weights(runs[k]) for k in ("a", "b", "paper"))
    assert wa.keys() == wb.keys() and all(np.array_equal(wa[k].numpy(), wb[k].numpy()) for k in wa)
    assert not np.array_equal(wa["action_net.bias"].numpy(), wp["action_net.bias"].numpy())
    obs = RovtuneVecEnv("test", 16, seed=9000000).reset()
    assert np.array_equal(_actions(runs["a"], obs), _actions(runs["b"], obs))
    log = json.loads((runs["a"] / "train_log.json").read_text())
    assert log["validation"]["best_step"] is not None
    shares = log["time_shares"]["seconds"]
    assert 0 < shares["engine"] <= shares["vecenv"] and shares["update"] > 0 and shares["rollout_sb3"] > 0
    assert sum(shares[k] for k in ("vecenv", "rollout_sb3", "update", "validation")) == pytest.approx(
        log["wall_time_s"], rel=1e-9)
    assert log["time_shares"]["decisions_per_s"] == pytest.approx(log["steps_per_s"], rel=1e-9)


def _initial_actions(mode: str, gains, exact: bool):
    """Deterministic actions of a fresh PPO policy warm-started at ``gains`` on 32 different
    observations, and the engine's gains for them."""
    from stable_baselines3 import PPO

    venv = RovtuneVecEnv("train", 32, seed=1000000, action_mode=mode)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=32, seed=0, device="cpu")
    target = train.actions_for_gains(venv.engine, np.asarray(gains, dtype=np.float64))
    train.init_policy_mean(model, target, exact=exact)
    obs = venv.reset()
    for _ in range(5):  # observations from different states, not only the start
        obs, _, _, _ = venv.step(np.zeros((32, venv.engine.act_dim), np.float32))
    actions, _ = model.predict(obs, deterministic=True)
    mapped = venv.engine.map_actions(actions.astype(np.float64))
    venv.close()
    return target, actions, mapped


def test_exact_warm_start_begins_at_the_intended_gains():
    gains = train.read_gains(INIT_GAINS)
    target, actions, mapped = _initial_actions("absolute", gains, exact=True)
    assert np.array_equal(actions, np.tile(target, (len(actions), 1)))
    assert np.allclose(mapped[:, :4], gains[:4], rtol=1e-5, atol=0)
    paper = np.asarray(rovtune.paper_gains())
    target, actions, mapped = _initial_actions("residual", paper, exact=True)
    assert np.abs(target).max() < 1e-6  # residual mode: the paper's gains are the zero action
    assert np.allclose(mapped[:, :4], paper[:4], rtol=1e-6, atol=0)
    # the bias alone is not exact: the action layer's small random weights see the observation
    target, actions, _ = _initial_actions("absolute", gains, exact=False)
    assert not np.array_equal(actions, np.tile(target, (len(actions), 1)))
    assert np.abs(actions - target).max() < 0.1


def test_exact_start_needs_init_gains(tmp_path):
    args = train.build_parser().parse_args(["--exact-start", "--out", str(tmp_path / "x"), "--timesteps", "10"])
    with pytest.raises(rovtune.ConfigError, match="exact_start: needs --init-gains"):
        train.run(args)
    assert not (tmp_path / "x").exists()
