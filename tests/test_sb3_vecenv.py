"""Tests of the stable-baselines3 adapter ``rovtune.sb3.RovtuneVecEnv`` and ``rovtune train``.

* step-by-step equivalence with the Gymnasium vector env (same-step vs next-step autoreset:
  the SB3 env skips the Gymnasium env's autoreset steps, and its done step returns the reset
  observation, the real last one being ``terminal_observation``);
* ``VecNormalize``, ``VecMonitor`` and ``evaluate_policy`` on top of it;
* ``get_attr``/``set_attr``/``env_method``/``env_is_wrapped``, ``seed``/``set_options``;
* a short PPO run through ``rovtune train`` that trains, saves, reloads with identical
  deterministic actions, and resumes with the step counter continuing;
* the ``python -m rl_zoo3.train`` smoke run with the package's ``ppo.yml``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import rovtune  # noqa: E402
from rovtune.envs import FuzzyPidTuningVectorEnv  # noqa: E402
from rovtune.sb3 import RovtuneVecEnv  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
N = 3


def _gym_sequences(env: FuzzyPidTuningVectorEnv, seed: int, table: np.ndarray, steps: int, options=None):
    """Per-env event lists of the next-step Gymnasium env; env i's k-th real step uses table[i, k]."""
    obs, _ = env.reset(seed=seed, options=options)
    seqs = [[("reset", obs[i].copy())] for i in range(N)]
    k = np.zeros(N, int)
    prev = np.zeros(N, bool)
    for _ in range(steps):
        obs, rew, term, trunc, _ = env.step(table[np.arange(N), k])
        for i in range(N):
            if prev[i]:  # autoreset step: action ignored, the new episode's first observation
                seqs[i].append(("reset", obs[i].copy()))
            else:
                seqs[i].append(("step", obs[i].copy(), float(rew[i]), bool(term[i]),
                                bool(trunc[i]) and not bool(term[i])))
        k += ~prev
        prev = term | trunc
    return seqs


def _sb3_sequences(env: RovtuneVecEnv, table: np.ndarray, steps: int):
    """The same event lists from the same-step SB3 env (terminal_observation, then the reset)."""
    obs = env.reset()
    seqs = [[("reset", obs[i].copy())] for i in range(N)]
    for t in range(steps):
        obs, rew, done, infos = env.step(np.ascontiguousarray(table[:, t]))
        for i in range(N):
            if done[i]:
                info = infos[i]
                truncated = info["TimeLimit.truncated"]
                seqs[i].append(("step", info["terminal_observation"].copy(), float(rew[i]),
                                not truncated, truncated))
                seqs[i].append(("reset", obs[i].copy()))
                assert set(info["metrics"]) == set(rovtune.METRIC_NAMES)
                assert info["end_reason"] in rovtune.END_REASONS[1:]  # not "running"
                assert (info["end_reason"] == "time_limit") == truncated
                assert info["episode"]["l"] >= 1
            else:
                seqs[i].append(("step", obs[i].copy(), float(rew[i]), False, False))
                assert infos[i] == {}
    return seqs


def _same_event(a, b) -> bool:
    return a[0] == b[0] and np.array_equal(a[1], b[1]) and a[2:] == b[2:]


@pytest.mark.parametrize("overrides", [None, {"corridor": 4.0}], ids=["time_limit", "corridor"])
def test_equivalent_to_gymnasium_vector_env(overrides):
    """Per environment, the SB3 transitions equal the Gymnasium ones minus its autoreset steps."""
    seed, steps = 50, 230
    sb3_env = RovtuneVecEnv("train", N, seed=seed)
    gym_env = FuzzyPidTuningVectorEnv(num_envs=N)
    if overrides is not None:
        sb3_env.set_options({"scenario": overrides})
    d = gym_env.single_action_space.shape[0]
    table = np.random.default_rng(0).uniform(-1, 1, (N, steps + 1, d)).astype(np.float32)
    options = None if overrides is None else {"scenario": overrides}
    gym_seqs = _gym_sequences(gym_env, seed, table, steps, options)
    sb3_seqs = _sb3_sequences(sb3_env, table, steps)
    ends = 0
    for i in range(N):
        g, s = gym_seqs[i], sb3_seqs[i]
        common = min(len(g), len(s))
        assert common >= steps
        for j in range(common):
            assert _same_event(g[j], s[j]), (i, j, g[j][0], s[j][0])
        ends += sum(1 for e in s[:common] if e[0] == "reset") - 1
    assert ends >= N  # every env went through at least one episode end and autoreset
    sb3_env.close()
    gym_env.close()


def _run_sb3(env: RovtuneVecEnv, actions: np.ndarray):
    out = [env.reset().copy()]
    for a in actions:
        obs, rew, done, infos = env.step(a)
        out.append((obs.copy(), rew.copy(), done.copy()))
    return out


def test_seed_and_set_options_apply_at_next_reset():
    a = RovtuneVecEnv("train", 2)
    b = RovtuneVecEnv("train", 2)
    acts = np.zeros((5, 2, a.action_space.shape[0]), np.float32)
    assert a.seed(5) == [5, 6]
    b.seed(5)
    ra, rb = _run_sb3(a, acts), _run_sb3(b, acts)
    assert np.array_equal(ra[0], rb[0]) and all(np.array_equal(x[0], y[0]) for x, y in zip(ra[1:], rb[1:]))
    b.seed(6)
    assert not np.array_equal(b.reset(), ra[0])
    a.set_options({"scenario": {"no.such.field": 1.0}})
    with pytest.raises(rovtune.ConfigError):
        a.reset()
    a.set_options([{"scenario": {"corridor": 5.0}}, {}])
    with pytest.raises(rovtune.ConfigError):
        a.reset()
    a.close()
    b.close()


def test_attr_methods_and_wrapping():
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import VecEnvWrapper

    env = RovtuneVecEnv("train", 3, seed=0)
    assert env.get_attr("render_mode") == [None, None, None]
    assert env.get_attr("num_envs", indices=[0]) == [3]
    env.reset()
    gains = env.env_method("gains", indices=[1, 2])
    assert len(gains) == 2 and gains[0].shape == (rovtune.NUM_GAINS,)
    assert set(env.env_method("scenario", indices=0)[0]) >= set(rovtune.SCENARIO_NAMES)
    env.set_attr("custom_flag", 3)
    assert env.get_attr("custom_flag") == [3, 3, 3]
    with pytest.raises(rovtune.ConfigError):
        env.set_attr("custom_flag", 4, indices=[0])
    assert env.env_is_wrapped(Monitor) == [True] * 3
    assert env.env_is_wrapped(VecEnvWrapper) == [False] * 3
    assert RovtuneVecEnv("train", 2, monitor=False).env_is_wrapped(Monitor) == [False, False]
    with pytest.raises(AttributeError):
        env.get_attr("no_such_attribute")
    env.close()
    env.close()


def test_vecnormalize_vecmonitor_evaluate_policy():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    class ZeroPolicy:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((len(obs), 4), np.float32), None

    base = RovtuneVecEnv("train", 2, seed=1, monitor=False)
    env = VecNormalize(VecMonitor(base), norm_reward=True)
    env.reset()
    episodes = []
    for _ in range(110):
        _, _, dones, infos = env.step(np.zeros((2, 4), np.float32))
        episodes += [infos[i]["episode"] for i in np.flatnonzero(dones)]
        for i in np.flatnonzero(dones):
            assert infos[i]["terminal_observation"].shape == (base.engine.obs_dim,)
    assert len(episodes) >= 2 and all(e["l"] > 0 for e in episodes)
    assert np.isfinite(env.obs_rms.mean).all()

    # built-in monitor: returns equal the sum of rewards; evaluate_policy uses it (no warning)
    plain = RovtuneVecEnv("train", 2, seed=1)
    mean, std = evaluate_policy(ZeroPolicy(), plain, n_eval_episodes=4)
    assert np.isfinite(mean)
    plain.seed(1)
    plain.reset()
    total, lengths = np.zeros(2), np.zeros(2, int)
    for _ in range(110):
        _, rew, dones, infos = plain.step(np.zeros((2, 4), np.float32))
        total += rew
        lengths += 1
        for i in np.flatnonzero(dones):
            assert infos[i]["episode"]["r"] == pytest.approx(total[i], rel=1e-5, abs=1e-5)
            assert infos[i]["episode"]["l"] == lengths[i]
            total[i], lengths[i] = 0.0, 0
    with pytest.warns(UserWarning, match="already wrapped with a `Monitor`"):
        VecMonitor(plain)
    plain.close()
    env.close()


def test_bad_input_and_step_before_reset():
    env = RovtuneVecEnv("train", 2)
    with pytest.raises(rovtune.StateError):
        env.step(np.zeros((2, 4), np.float32))
    env.reset()
    with pytest.raises(rovtune.ActionError):
        env.step(np.full((2, 4), np.nan, np.float32))
    with pytest.raises(rovtune.ActionError):
        env.step(np.zeros((3, 4), np.float32))
    env.step(np.zeros((2, 4), np.float32))
    env.close()


SMALL_PPO = """
rovtune/FuzzyPidTuning-v0:
  n_envs: 4
  n_timesteps: 2000
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 100
  batch_size: 100
  n_epochs: 2
  learning_rate: lin_3e-4
  policy_kwargs: "dict(net_arch=dict(pi=[16], vf=[16]))"
  env_kwargs: {suite: train, action_mode: residual}
"""


def _train_args(out: Path, hyperparams: Path, timesteps: int, resume: str | None = None):
    from rovtune import train

    argv = ["--init-gains", "paper", "--val-every", "800", "--val-episodes", "8"] if resume is None else []
    argv += ["--algo", "ppo", "--timesteps", str(timesteps), "--num-envs", "4", "--seed", "3",
            "--out", str(out), "--eval-episodes", "8", "--no-progress", "--no-tensorboard",
            "--checkpoint-every", "800", "--threads", "1", "--hyperparams", str(hyperparams)]
    if resume:
        argv += ["--resume", resume]
    return train.build_parser().parse_args(argv)


def test_default_hyperparameters_are_package_data(tmp_path, monkeypatch):
    from rovtune import train, zoo

    monkeypatch.chdir(tmp_path)  # no agents/ folder here: the package's files are used
    for algo in train.ALGOS:
        section, source = train.load_hyperparams(algo)
        assert source == str(zoo.hyperparams_file(algo).resolve()) and section["policy"] == "MlpPolicy"
    _, source = train.load_hyperparams("ppo", "ppo_extended")  # another shipped file by name
    assert source.endswith("ppo_extended.yml")
    with pytest.raises(rovtune.ConfigError, match="does not exist"):
        train.load_hyperparams("ppo", "no_such_file.yml")


def test_training_leaves_no_folder_in_the_temporary_directory(tmp_path, monkeypatch, capsys):
    """Without tensorboard, SB3's default logger makes an empty ``SB3-<date>`` folder in the
    system's temporary directory at every ``learn``; ``rovtune train`` gives the model a
    console-only logger instead, which still prints SB3's table with ``--verbose 1``."""
    import tempfile

    from rovtune import train

    systmp = tmp_path / "systmp"
    systmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(systmp))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)  # tests/conftest.py's redirection off
    hyperparams = tmp_path / "ppo.yml"
    hyperparams.write_text(SMALL_PPO)
    args = _train_args(tmp_path / "run", hyperparams, 400)
    args.verbose = 1
    assert train.run(args) == 0
    assert "total_timesteps" in capsys.readouterr().out  # SB3's progress table
    assert not [p.name for p in systmp.iterdir() if p.name.startswith("SB3-")]


def test_ppo_train_save_reload_resume(tmp_path, capsys):
    from rovtune import train

    hyperparams = tmp_path / "ppo.yml"
    hyperparams.write_text(SMALL_PPO)
    out = tmp_path / "run"
    assert train.run(_train_args(out, hyperparams, 2000)) == 0
    assert f"hyperparameters from {hyperparams.resolve()}" in capsys.readouterr().out
    for name in ("policy.pt", "model.json", "normalization.json", "optimizer.pt", "config.yaml", "command.txt",
                 "train_log.json"):
        assert (out / name).is_file(), name
    assert not list(out.rglob("*.pkl")) and not list(out.rglob("*.zip"))  # nothing pickled
    log = json.loads((out / "train_log.json").read_text())
    assert 0 < log["env_time_fraction"] < 1 and log["num_timesteps"] >= 2000
    assert len(log["validation"]["history"]) >= 2 and (out / "best_model" / "policy.pt").is_file()
    assert (out / "last_model" / "policy.pt").is_file()  # the folder's model is the best validated policy
    assert log["final_eval"]["n"] == 8
    assert (out / "command.txt").read_text().startswith("rovtune train")

    policy, norm, config = train.load_policy(out)
    assert config["env"]["action_mode"] == "residual" and config["algo"] == "ppo"
    assert config["hyperparams"]["n_envs"] == 4
    assert np.allclose(config["init_gains"]["gains"], rovtune.paper_gains())
    obs = RovtuneVecEnv("test", 8, seed=9).reset()
    a1, _ = policy.predict(norm.normalize_obs(obs), deterministic=True)
    best, norm_b, _ = train.load_policy(out / "best_model")
    a2, _ = best.predict(norm_b.normalize_obs(obs), deterministic=True)
    assert np.array_equal(a1, a2)

    checkpoints = sorted((out / "checkpoints").glob("model_*_steps"))
    assert checkpoints and all((c / "policy.pt").is_file() for c in checkpoints)
    before = json.loads((out / "last_model" / "model.json").read_text())["num_timesteps"]
    out2 = tmp_path / "resumed"
    assert train.run(_train_args(out2, hyperparams, 800, resume=str(out / "last_model"))) == 0
    after = json.loads((out2 / "model.json").read_text())["num_timesteps"]
    assert after >= before + 800
    # a rerun into that folder (400 steps: no checkpoint) leaves no stale checkpoint behind
    assert list((out2 / "checkpoints").glob("model_*_steps"))
    (out2 / "notes.txt").write_text("mine")
    assert train.run(_train_args(out2, hyperparams, 400, resume=None)) == 0
    assert not list((out2 / "checkpoints").glob("model_*_steps"))
    assert (out2 / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("mode", ["absolute", "residual", "extended"])
def test_actions_for_gains_inverts_the_engine_mapping(mode):
    from rovtune.train import actions_for_gains

    engine = rovtune.Engine(rovtune.Suite.builtin("train"), 1, action_mode=mode)
    rng = np.random.default_rng(1)
    for _ in range(3):
        target = engine.map_actions(rng.uniform(-0.9, 0.9, (1, engine.act_dim)))[0]
        action = actions_for_gains(engine, target)
        assert np.allclose(engine.map_actions(action[None].astype(np.float64))[0], target, rtol=1e-5, atol=1e-6)
    engine.close()


def test_rl_zoo3_smoke(tmp_path):
    """``python -m rl_zoo3.train --gym-packages rovtune --env rovtune/FuzzyPidTuning-v0 --algo ppo``."""
    pytest.importorskip("rl_zoo3")
    from rovtune.zoo import hyperparams_file

    cmd = [sys.executable, "-m", "rl_zoo3.train", "--gym-packages", "rovtune",
           "--env", "rovtune/FuzzyPidTuning-v0", "--algo", "ppo", "-n", "400",
           "-conf", str(hyperparams_file("ppo")),
           "--n-eval-envs", "1", "--eval-freq", "-1", "--log-folder", str(tmp_path / "zoo"),
           "--hyperparams", "n_envs:2", "n_steps:100", "batch_size:50", "--vec-env", "dummy",
           "--seed", "0", "--device", "cpu"]
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env, cwd=REPO)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert list((tmp_path / "zoo").rglob("*.zip"))


def test_train_without_the_agents_extra_names_the_extra_and_exits_2(tmp_path):
    """``rovtune train`` where torch and stable-baselines3 cannot be imported (blocked in
    ``sys.modules``): one line naming the extra, exit code 2, no traceback."""
    code = ("import sys; sys.modules['torch'] = None; sys.modules['stable_baselines3'] = None\n"
            "from rovtune.cli import main\n"
            f"sys.exit(main(['train', '--timesteps', '10', '--out', {str(tmp_path / 'run')!r}]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install "rovtune[agents]"' in lines[0] and "torch" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_read_gains_bad_files(tmp_path):
    from rovtune.train import read_gains

    cases = {"a.json": b"\xff\xfe", "b.json": b"[1, 2]", "c.json": b'{"gain_vector": ["x"]}',
             "d.json": b'{"gains": {"K": "fast"}}', "e.json": b'{"gain_vector": [1, 2]}'}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(rovtune.ConfigError, match=f"init_gains: .*{name}"):
            read_gains(tmp_path / name)
    assert np.array_equal(read_gains("paper"), rovtune.paper_gains())
