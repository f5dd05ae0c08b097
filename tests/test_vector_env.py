"""Tests of the native vector environment ``FuzzyPidTuningVectorEnv``.

The vector environment must equal ``num_envs`` single environments step by step, next-step
autoreset included (observations and rewards bit for bit, the end-of-episode metrics and the
scenario of autoreset sub-environments too); ``reset(seed=s)`` seeds sub-environment ``i``
with ``s + i``; ``gymnasium.make_vec`` returns the native class; results do not depend on the
thread count; partial resets, bad input and Gymnasium's vector wrappers work.
"""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rovtune
from rovtune.envs import FuzzyPidTuningEnv, FuzzyPidTuningVectorEnv

ENV_ID = "rovtune/FuzzyPidTuning-v0"
N = 3


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN."""
    return bool(np.array_equal(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), equal_nan=True))


def _actions(steps: int, n: int, act_dim: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.2, 1.2, (steps, n, act_dim)).astype(np.float32)


@pytest.mark.parametrize(
    "overrides",
    [None, {"corridor": 4.0}],  # default suite (truncations) / narrow corridor (terminations)
    ids=["time_limit", "corridor"],
)
def test_vector_equals_single_envs_with_autoreset(overrides):
    options = None if overrides is None else {"scenario": overrides}
    venv = FuzzyPidTuningVectorEnv(num_envs=N, threads=2, step_info=True)
    singles = [FuzzyPidTuningEnv() for _ in range(N)]
    seed = 100
    obs, infos = venv.reset(seed=seed, options=options)
    for i, env in enumerate(singles):
        o, info = env.reset(seed=seed + i, options=options)
        assert np.array_equal(obs[i], o)
        assert infos["_scenario"][i]
        for key, value in info["scenario"].items():
            assert _same(infos["scenario"][key][i], value), key
    steps = 230 if overrides is None else 120
    actions = _actions(steps, N, venv.single_action_space.shape[0])
    prev_done = np.zeros(N, bool)
    ends = {"terminated": 0, "truncated": 0, "autoreset": 0}
    for t in range(steps):
        obs, rew, term, trunc, infos = venv.step(actions[t])
        assert obs.shape == (N, venv.single_observation_space.shape[0]) and obs.dtype == np.float32
        for i, env in enumerate(singles):
            if prev_done[i]:  # next-step autoreset: the single env is reset instead of stepped
                # (the vector env keeps its reset options for automatic resets; a single env
                # reset applies the options passed to it)
                o, info = env.reset(options=options)
                r, te, tr = 0.0, False, False
                ends["autoreset"] += 1
                assert infos["_scenario"][i]
                for key, value in info["scenario"].items():
                    assert _same(infos["scenario"][key][i], value), key
            else:
                o, r, te, tr, info = env.step(actions[t, i])
                assert "_scenario" not in infos or not infos["_scenario"][i]
            assert np.array_equal(obs[i], o), (t, i)
            assert rew[i] == np.float32(r), (t, i)
            assert (bool(term[i]), bool(trunc[i])) == (te, tr), (t, i)
            assert infos["time"][i] == info["time"] and infos["decision"][i] == info["decision"]
            assert np.array_equal(infos["gains"][i], info["gains"])
            if te or tr:
                ends["terminated" if te else "truncated"] += 1
                assert infos["_metrics"][i] and infos["_end_reason"][i]
                assert infos["end_reason"][i] == info["end_reason"]
                for key, value in info["metrics"].items():
                    assert _same(infos["metrics"][key][i], value), key
            else:
                assert "_metrics" not in infos or not infos["_metrics"][i]
        prev_done = term | trunc
        for group in ("metrics", "scenario"):
            if "_" + group in infos:  # every flag of a group is the group's (read-only) mask
                flags = infos["_" + group]
                assert all(np.array_equal(v, flags) for k, v in infos[group].items() if k.startswith("_"))
                with pytest.raises(ValueError):
                    flags[0] = not flags[0]
    assert ends["autoreset"] > 0
    assert ends["truncated" if overrides is None else "terminated"] > 0
    venv.close()
    for env in singles:
        env.close()


def test_reset_seed_seeds_sub_env_i_with_s_plus_i():
    venv = FuzzyPidTuningVectorEnv(num_envs=4)
    obs, _ = venv.reset(seed=7)
    actions = _actions(5, 4, venv.single_action_space.shape[0], seed=2)
    later = [venv.step(a)[0] for a in actions]
    for i in range(4):
        env = FuzzyPidTuningEnv()
        assert np.array_equal(env.reset(seed=7 + i)[0], obs[i])
        for t, a in enumerate(actions):
            assert np.array_equal(env.step(a[i])[0], later[t][i])
        env.close()
    obs_list, _ = venv.reset(seed=[7, 8, 9, 10])  # an explicit list is the same
    assert np.array_equal(obs_list, obs)
    venv.close()


def test_make_vec_returns_native_vector_env():
    envs = gym.make_vec(ENV_ID, num_envs=5, threads=1)
    assert type(envs) is FuzzyPidTuningVectorEnv
    assert envs.num_envs == 5
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.single_action_space == gym.spaces.Box(-1, 1, (envs.engine.act_dim,), np.float32)
    assert envs.action_space.shape == (5, envs.engine.act_dim)
    assert envs.observation_space.shape == (5, envs.engine.obs_dim)
    assert envs.spec is not None and envs.spec.id == ENV_ID
    assert envs.spec.max_episode_steps == 100 == envs.max_episode_steps  # train: 100 s, 1 s steps
    assert envs.single_observation_space == gym.spaces.Box(-10, 10, (envs.engine.obs_dim,), np.float32)
    obs, _ = envs.reset(seed=0)
    assert envs.observation_space.contains(obs)
    obs, *_ = envs.step(envs.action_space.sample())
    assert envs.observation_space.contains(obs)
    envs.close()
    envs.close()  # twice is safe
    paper = gym.make_vec(ENV_ID, num_envs=2, suite="paper", decision_periods=3)
    assert paper.spec.max_episode_steps == 334  # ceil(1000 / 3)
    paper.close()


def test_thread_count_does_not_change_results():
    results = []
    for threads in (1, 2):
        venv = FuzzyPidTuningVectorEnv(num_envs=5, threads=threads)
        venv.reset(seed=3)
        seq = [venv.step(a) for a in _actions(40, 5, venv.single_action_space.shape[0], seed=4)]
        results.append(seq)
        venv.close()
    for a, b in zip(*results):
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_reset_mask_resets_only_selected():
    venv = FuzzyPidTuningVectorEnv(num_envs=3, step_info=True)
    venv.reset(seed=0)
    act = np.zeros((3, venv.single_action_space.shape[0]), np.float32)
    for _ in range(4):
        venv.step(act)
    mask = np.array([False, True, False])
    obs, infos = venv.reset(options={"reset_mask": mask})
    assert np.array_equal(infos["_scenario"], mask)
    assert infos["decision"][1] == 0 and infos["decision"][0] == 4 and infos["decision"][2] == 4
    venv.close()


def test_bad_inputs_raise_and_keep_state():
    venv = FuzzyPidTuningVectorEnv(num_envs=2)
    ref = FuzzyPidTuningVectorEnv(num_envs=2)
    d = venv.single_action_space.shape[0]
    with pytest.raises(rovtune.StateError):
        venv.step(np.zeros((2, d), np.float32))
    venv.reset(seed=1)
    ref.reset(seed=1)
    bad = [
        np.full((2, d), np.nan, np.float32),
        np.full((2, d), np.inf, np.float64),
        np.zeros((3, d), np.float32),
        np.zeros((2, d + 1), np.float32),
        np.zeros((2, d), np.int32),
    ]
    for actions in bad:
        with pytest.raises(rovtune.ActionError):
            venv.step(actions)
    for options in ({"nope": 1}, {"scenario": {"no.such.field": 1}},
                    {"reset_mask": [True, False]}, {"reset_mask": np.zeros(2, bool)}):
        with pytest.raises(rovtune.ConfigError):
            venv.reset(options=options)
    with pytest.raises(rovtune.ConfigError):
        venv.reset(seed=[1, 2, 3])
    for a in _actions(5, 2, d, seed=5):
        assert np.array_equal(venv.step(a)[0], ref.step(a)[0])
    venv.close()
    ref.close()


def test_record_episode_statistics_wrapper():
    venv = FuzzyPidTuningVectorEnv(num_envs=2)
    wrapped = gym.wrappers.vector.RecordEpisodeStatistics(venv)
    wrapped.reset(seed=0)
    episodes = 0
    for a in _actions(105, 2, venv.single_action_space.shape[0]):
        _, _, term, trunc, infos = wrapped.step(a)
        if "episode" in infos:
            episodes += int(infos["_episode"].sum())
    assert episodes >= 2
    wrapped.close()


def test_render_and_pickle():
    venv = FuzzyPidTuningVectorEnv(num_envs=2, render_mode="rgb_array")
    venv.reset(seed=0)
    for a in _actions(3, 2, venv.single_action_space.shape[0]):
        venv.step(a)
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    assert all(f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3 for f in frames)
    clone = pickle.loads(pickle.dumps(venv))
    a = np.zeros((2, venv.single_action_space.shape[0]), np.float32)
    assert np.array_equal(venv.step(a)[0], clone.step(a)[0])
    venv.close()
    clone.close()


def test_docstring_documents_autoreset_and_observations():
    doc = FuzzyPidTuningVectorEnv.__doc__
    assert "NEXT_STEP" in doc
    for name in rovtune.OBS_NAMES:
        assert f"`{name}`" in doc
