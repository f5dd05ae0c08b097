"""``project_certified`` through the Gymnasium and SB3 environments: every decision of an
env built with it runs certified gains (when the paper's gains are certified at that speed),
while the same actions without it run uncertified gains; the projection changes only the
actions the certificate rejects."""

from __future__ import annotations

import numpy as np
import pytest

import rovtune as rt
from rovtune.envs.tuning import FuzzyPidTuningEnv
from rovtune.envs.vector import FuzzyPidTuningVectorEnv

N, STEPS = 16, 12


def _actions(seed: int) -> np.ndarray:
    """Actions at the corners of the box and random ones: many are rejected by the certificate."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1.0, 1.0, (STEPS, N, 4)).astype(np.float32)
    a[:, ::2] = np.sign(a[:, ::2])  # half of the envs at corners
    return a


def _run(project: bool) -> tuple[np.ndarray, np.ndarray]:
    env = FuzzyPidTuningVectorEnv(num_envs=N, suite="test", threads=1, step_info=True, project_certified=project)
    env.reset(seed=11)
    acts = _actions(3)
    cert, gains = [], []
    for k in range(STEPS):
        _, _, _, _, info = env.step(acts[k])
        cert.append(np.asarray(info["certified"], bool))
        gains.append(np.asarray(info["gains"], float))
    env.close()
    return np.array(cert), np.array(gains)


def test_projection_certifies_every_decision_and_moves_only_rejected_actions():
    free_cert, free_gains = _run(False)
    proj_cert, proj_gains = _run(True)
    assert (~free_cert).sum() > N  # the actions do leave the certified region
    assert proj_cert.all()  # the paper's gains are certified on every `test` speed
    # certified actions are left as they are; rejected ones are moved (same episodes: the
    # first decision starts from the same state in both runs)
    same = np.all(free_gains[0] == proj_gains[0], axis=1)
    assert np.array_equal(same, free_cert[0])


def test_single_env_and_sb3_env_take_the_option():
    env = FuzzyPidTuningEnv(suite="test", project_certified=True)
    env.reset(seed=5)
    for a in _actions(4)[:, 0]:
        _, _, term, trunc, info = env.step(a)
        assert info["certified"]
        if term or trunc:
            break
    assert env.unwrapped._kwargs["project_certified"] is True
    from rovtune import sb3  # stable-baselines3 is a test dependency (requirements-dev.txt)
    venv = sb3.RovtuneVecEnv("test", 4, seed=5, project_certified=True)
    assert venv.engine.config()["project_certified"] is True
    venv.close()
    with pytest.raises(rt.ConfigError):
        FuzzyPidTuningEnv(suite="test", project_certified="yes")


def test_train_flag_records_the_projection(tmp_path):
    """``rovtune train --project-certified`` trains on projected actions and records it in the
    model's ``config.yaml``, so that evaluating the model projects too."""
    import yaml

    from rovtune import train

    out = tmp_path / "run"
    argv = ["--seed", "1", "--timesteps", "3200", "--num-envs", "32", "--suite", "test", "--eval-episodes", "0",
            "--checkpoint-every", "0", "--no-progress", "--no-tensorboard", "--threads", "1",
            "--project-certified", "--out", str(out)]
    assert train.main(argv) == 0
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["env"]["project_certified"] is True
    from rovtune.policies import SB3Policy

    pol = SB3Policy(out)
    assert pol._config["env"]["project_certified"] is True
