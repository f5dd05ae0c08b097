"""``rovtune.paired``: the paired-baseline reward is the policy's reward minus the shadow's on
the same episodes. Zero (to rounding) when the policy plays the shadow's own gains, episode
after episode, so the two engines stay on the same episodes; the true reward when the shadow's
gains differ; bad gains refused up front; ``rovtune train --paired-baseline`` records it."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import rovtune as rt  # noqa: E402
from rovtune.paired import paired_vec_env  # noqa: E402
from rovtune.sb3 import RovtuneVecEnv  # noqa: E402
from rovtune.train import actions_for_gains  # noqa: E402

N = 4
KW = dict(threads=1, action_mode="absolute", decision_periods=10, controller="fuzzy")


def _suite():
    return rt.Suite.builtin("train").with_overrides({"duration": 20.0})


def _rollout(venv, actions, steps):
    rewards, dones = [], []
    for _ in range(steps):
        venv.step_async(actions)
        _obs, rew, done, _ = venv.step_wait()
        rewards.append(rew.copy())
        dones.append(done.copy())
    return np.array(rewards), np.array(dones)


def _seeded(venv, seed):
    venv.seed(seed)
    venv.reset()
    return venv


def _actions(venv, gains):
    return np.tile(actions_for_gains(venv.engine, gains), (N, 1)).astype(np.float32)


def test_paired_reward_is_zero_for_the_shadow_gains_across_episodes():
    paper = np.asarray(rt.paper_gains(), dtype=np.float64)
    base = RovtuneVecEnv(_suite(), N, **KW)
    actions = _actions(base, paper)
    venv = _seeded(paired_vec_env(base, paper), 123)
    plain = _seeded(RovtuneVecEnv(_suite(), N, **KW), 123)
    steps = 3 * base.engine.max_decisions
    paired_r, paired_d = _rollout(venv, actions, steps)
    plain_r, plain_d = _rollout(plain, actions, steps)
    assert (paired_d == plain_d).all()
    assert paired_d.sum() >= 2 * N  # episodes ended and restarted in both engines
    assert np.abs(plain_r).max() > 0
    assert np.abs(paired_r).max() <= 1e-4 * np.abs(plain_r).max()
    venv.close()
    plain.close()


def test_paired_reward_is_the_difference_to_other_gains():
    paper = np.asarray(rt.paper_gains(), dtype=np.float64)
    other = paper.copy()
    other[0] *= 2.0  # K
    base = RovtuneVecEnv(_suite(), N, **KW)
    actions, other_actions = _actions(base, paper), _actions(base, other)
    venv = _seeded(paired_vec_env(base, other), 7)
    plain = _seeded(RovtuneVecEnv(_suite(), N, **KW), 7)
    shadow = _seeded(RovtuneVecEnv(_suite(), N, **KW), 7)
    steps = base.engine.max_decisions  # one episode: both end together
    paired_r, _ = _rollout(venv, actions, steps)
    plain_r, _ = _rollout(plain, actions, steps)
    shadow_r, _ = _rollout(shadow, other_actions, steps)
    assert np.abs(paired_r).max() > 1e-3 * np.abs(plain_r).max()
    np.testing.assert_allclose(paired_r, plain_r - shadow_r, rtol=1e-4, atol=1e-4 * np.abs(plain_r).max())
    for v in (venv, plain, shadow):
        v.close()


def test_bad_gains_are_refused_up_front():
    base = RovtuneVecEnv(_suite(), N, **KW)
    with pytest.raises(rt.ConfigError, match="gains"):
        paired_vec_env(base, np.ones(3))
    bad = np.asarray(rt.paper_gains(), dtype=np.float64)
    bad[2] = -1.0  # Ge <= 0
    with pytest.raises(ValueError):
        paired_vec_env(base, bad)
    base.close()


def test_train_flag_records_the_baseline(tmp_path):
    import yaml

    from rovtune import train

    out = tmp_path / "run"
    argv = ["--seed", "1", "--timesteps", "3200", "--num-envs", "32", "--suite", "test", "--eval-episodes", "0",
            "--checkpoint-every", "0", "--no-progress", "--no-tensorboard", "--threads", "1",
            "--init-gains", "paper", "--paired-baseline", "--out", str(out)]
    assert train.main(argv) == 0
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["paired_baseline"]["gains"] == list(rt.paper_gains())
    assert "--paired-baseline" in (out / "command.txt").read_text()
