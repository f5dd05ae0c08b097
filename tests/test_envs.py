"""Tests of the single Gymnasium environment ``rovtune/FuzzyPidTuning-v0``.

Gymnasium's and stable-baselines3's environment checkers with warnings as errors, seeding
determinism, pickling mid-episode, the documented errors for bad input (and that they leave
the state unchanged), ``close()`` twice, reset options and ``rgb_array`` rendering.
"""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import rovtune
from rovtune.envs import FuzzyPidTuningEnv

ENV_ID = "rovtune/FuzzyPidTuning-v0"
STEPS = 120  # more than one 100-step episode of the default suites


def _actions(n: int, act_dim: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, act_dim)).astype(np.float32)


def _rollout(env: FuzzyPidTuningEnv, seed: int, actions: np.ndarray) -> list[tuple]:
    """Observations, rewards and flags over ``actions``, resetting (unseeded) after each end."""
    obs, _ = env.reset(seed=seed)
    out = [("reset", obs.copy())]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(("step", obs.copy(), r, term, trunc))
        if term or trunc:
            obs, _ = env.reset()
            out.append(("reset", obs.copy()))
    return out


def _same(a: list[tuple], b: list[tuple]) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if x[0] != y[0] or not np.array_equal(x[1], y[1]) or x[2:] != y[2:]:
            return False
    return True


@pytest.fixture
def env():
    e = FuzzyPidTuningEnv()
    yield e
    e.close()


# --------------------------------------------------------------------------- checkers
def test_gymnasium_check_env():
    """No warning at all (pytest turns warnings into errors): bounded observation space."""
    from gymnasium.utils.env_checker import check_env

    made = gym.make(ENV_ID)
    check_env(made.unwrapped)
    made.close()


def test_observation_space_is_the_engine_clamp():
    """The declared bounds are the engine's clamp: an entry far beyond its scale (a start
    500 m beside the path, cross-track / 10 = 50) sits exactly on the bound, inside the box."""
    e = FuzzyPidTuningEnv(suite="paper")
    assert e.observation_space == gym.spaces.Box(-10, 10, (len(rovtune.OBS_NAMES),), np.float32)
    obs, _ = e.reset(seed=0, options={"scenario": {"start.lateral_offset": 500.0}})
    j = rovtune.OBS_NAMES.index("cross_track")
    assert obs[j] == 10.0 and e.observation_space.contains(obs)
    obs, *_ = e.step(np.zeros(e.action_space.shape, np.float32))
    assert e.observation_space.contains(obs)
    e.close()


@pytest.mark.parametrize("suite, periods", [("train", 10), ("paper", 7), ("paper", 1000)])
def test_spec_max_episode_steps_is_the_episode_length(suite, periods):
    """gymnasium.make's spec carries the number of steps of an episode that runs to its time
    limit (paper: 1000 samples), and no TimeLimit wrapper is added (the engine truncates)."""
    made = gym.make(ENV_ID, suite=suite, decision_periods=periods)
    want = -(-1000 // periods)
    assert made.spec.max_episode_steps == want == made.unwrapped.max_episode_steps
    assert made.unwrapped.spec.max_episode_steps == want
    assert "TimeLimit" not in str(made)
    made.reset(seed=0, options={"scenario": {"corridor": 1e6}})
    steps, trunc = 0, False
    while not trunc:
        _, _, term, trunc, _ = made.step(np.zeros(made.action_space.shape, np.float32))
        steps += 1
        assert not term
    assert steps == want
    made.close()
    assert FuzzyPidTuningEnv().spec is None  # not made by gymnasium.make: no spec
    limited = gym.make(ENV_ID, max_episode_steps=5)  # an explicit limit still wins
    assert limited.spec.max_episode_steps == 5
    limited.close()


def test_sb3_check_env(env):
    from stable_baselines3.common.env_checker import check_env

    check_env(env, warn=True)


def test_make_and_spaces():
    made = gym.make(ENV_ID)
    raw = made.unwrapped
    assert isinstance(raw, FuzzyPidTuningEnv)
    assert raw.action_space == gym.spaces.Box(-1, 1, (raw.engine.act_dim,), np.float32)
    assert raw.observation_space.shape == (raw.engine.obs_dim,)
    assert raw.observation_space.dtype == np.float32
    assert raw.observation_space.shape == (len(rovtune.OBS_NAMES),)
    obs, info = made.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == raw.observation_space.shape
    _, reward, term, trunc, info = made.step(made.action_space.sample())
    assert type(reward) is float and type(term) is bool and type(trunc) is bool
    assert {"time", "decision", "certified", "gains"} <= set(info)
    made.close()


def test_action_modes_dimensions():
    for mode, dim in (("absolute", 4), ("residual", 4), ("extended", rovtune.NUM_GAINS)):
        e = FuzzyPidTuningEnv(action_mode=mode)
        assert e.action_space.shape == (dim,)
        e.close()


# --------------------------------------------------------------------------- determinism
def test_same_seed_same_rollout_different_seed_differs():
    a, b = FuzzyPidTuningEnv(), FuzzyPidTuningEnv()
    actions = _actions(STEPS, a.action_space.shape[0])
    first = _rollout(a, 11, actions)
    assert _same(first, _rollout(b, 11, actions))
    assert _same(first, _rollout(a, 11, actions))  # reseeding the same env repeats it
    assert not _same(first, _rollout(b, 12, actions))
    a.close()
    b.close()


def test_episode_end_info(env):
    env.reset(seed=5)
    for _ in range(10_000):
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        if term or trunc:
            break
    assert term or trunc
    assert set(info["metrics"]) == set(rovtune.METRIC_NAMES)
    assert info["end_reason"] in rovtune.END_REASONS
    assert info["end_reason"] == ("time_limit" if trunc else info["end_reason"])
    with pytest.raises(rovtune.StateError):
        env.step(np.zeros(env.action_space.shape, np.float32))


def test_pickle_mid_episode_round_trip(env):
    actions = _actions(60, env.action_space.shape[0], seed=1)
    env.reset(seed=21)
    for a in actions[:25]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in actions[25:]:
        o1, r1, t1, u1, i1 = env.step(a)
        o2, r2, t2, u2, i2 = clone.step(a)
        assert np.array_equal(o1, o2) and r1 == r2 and t1 == t2 and u1 == u2
        assert i1["time"] == i2["time"] and np.array_equal(i1["gains"], i2["gains"])
        if t1 or u1:
            break
    # an unseeded reset goes on with the same episode stream in both
    assert np.array_equal(env.reset()[0], clone.reset()[0])
    clone.close()


def test_pickle_made_env():
    made = gym.make(ENV_ID)
    made.reset(seed=2)
    clone = pickle.loads(pickle.dumps(made))
    a = made.action_space.sample()
    assert np.array_equal(made.step(a)[0], clone.step(a)[0])
    made.close()
    clone.close()


# --------------------------------------------------------------------------- bad input
BAD_ACTIONS = {
    "nan": lambda d: np.full(d, np.nan, np.float32),
    "inf": lambda d: np.full(d, np.inf, np.float32),
    "minus_inf": lambda d: np.array([-np.inf] + [0.0] * (d - 1), np.float64),
    "short": lambda d: np.zeros(d - 1, np.float32),
    "batched": lambda d: np.zeros((1, d), np.float32),
    "scalar": lambda d: np.float32(0.0),
    "int": lambda d: np.zeros(d, np.int64),
    "strided": lambda d: np.zeros(2 * d, np.float32)[::2],
}


@pytest.mark.parametrize("kind", sorted(BAD_ACTIONS))
def test_bad_action_raises_and_keeps_state(kind):
    env, ref = FuzzyPidTuningEnv(), FuzzyPidTuningEnv()
    d = env.action_space.shape[0]
    actions = _actions(6, d, seed=3)
    env.reset(seed=8)
    ref.reset(seed=8)
    for a in actions[:3]:
        env.step(a)
        ref.step(a)
    bad = BAD_ACTIONS[kind](d)
    if kind == "strided":
        # non-contiguous arrays are rejected by the engine (zero-copy input); a copy works
        try:
            env.step(bad)
        except rovtune.ActionError:
            pass
        else:  # accepted: must behave like the contiguous copy
            ref.step(np.ascontiguousarray(bad))
    else:
        with pytest.raises(rovtune.ActionError):
            env.step(bad)
    for a in actions[3:]:
        o1, r1, t1, u1, _ = env.step(a)
        o2, r2, t2, u2, _ = ref.step(a)
        assert np.array_equal(o1, o2) and r1 == r2 and (t1, u1) == (t2, u2)
    env.close()
    ref.close()


def test_out_of_range_actions_are_clipped(env):
    other = FuzzyPidTuningEnv()
    env.reset(seed=4)
    other.reset(seed=4)
    a = np.array([3.0, -7.0, 1.5, -1.2] + [0.0] * (env.action_space.shape[0] - 4), np.float32)
    assert np.array_equal(env.step(a)[0], other.step(np.clip(a, -1, 1))[0])
    other.close()


def test_step_before_reset(env):
    with pytest.raises(rovtune.StateError):
        env.step(np.zeros(env.action_space.shape, np.float32))
    made = gym.make(ENV_ID)  # Gymnasium's OrderEnforcing wrapper answers first
    with pytest.raises(gym.error.ResetNeeded):
        made.step(made.action_space.sample())
    made.close()


@pytest.mark.parametrize(
    "options",
    [
        {"no_such_option": 1},
        {"scenario": {"no.such.field": 1.0}},
        {"scenario": {"speed.u_cmd": [2.0, 1.0]}},  # low > high
        {"scenario": {"speed.u_cmd": "fast"}},  # wrong type
        {"scenario": 3},
        "scenario",
    ],
)
def test_bad_reset_options_raise_and_keep_state(env, options):
    ref = FuzzyPidTuningEnv()
    actions = _actions(5, env.action_space.shape[0], seed=9)
    env.reset(seed=30)
    ref.reset(seed=30)
    env.step(actions[0])
    ref.step(actions[0])
    rng_state = env.np_random.bit_generator.state
    with pytest.raises(rovtune.ConfigError):
        env.reset(seed=99, options=options)
    assert env.np_random.bit_generator.state == rng_state
    for a in actions[1:]:
        assert np.array_equal(env.step(a)[0], ref.step(a)[0])
    assert np.array_equal(env.reset()[0], ref.reset()[0])
    ref.close()


def test_bad_seed_keeps_state(env):
    env.reset(seed=1)
    obs = env.step(np.zeros(env.action_space.shape, np.float32))[0]
    with pytest.raises((rovtune.ConfigError, gym.error.Error, ValueError)):
        env.reset(seed=-1)
    ref = FuzzyPidTuningEnv()
    ref.reset(seed=1)
    assert np.array_equal(ref.step(np.zeros(env.action_space.shape, np.float32))[0], obs)
    z = np.zeros(env.action_space.shape, np.float32)
    assert np.array_equal(env.step(z)[0], ref.step(z)[0])
    ref.close()


def test_bad_constructor_arguments():
    with pytest.raises(rovtune.ConfigError):
        FuzzyPidTuningEnv(suite="no_such_suite")
    with pytest.raises(rovtune.ConfigError):
        FuzzyPidTuningEnv(render_mode="human")
    with pytest.raises(rovtune.ConfigError):
        FuzzyPidTuningEnv(action_mode="sideways")


# --------------------------------------------------------------------------- options
def test_scenario_option_applies_to_this_reset_only(env):
    if "u_cmd" not in rovtune.SCENARIO_NAMES:
        pytest.skip("the engine does not report u_cmd among the scenario parameters")
    _, info = env.reset(seed=3, options={"scenario": {"speed.u_cmd": 1.25}})
    assert info["scenario"]["u_cmd"] == pytest.approx(1.25)
    seen = [env.reset()[1]["scenario"]["u_cmd"] for _ in range(3)]
    assert any(abs(u - 1.25) > 1e-9 for u in seen)  # the next reset went back to the base suite


def test_reset_info_has_scenario(env):
    _, info = env.reset(seed=0)
    assert set(rovtune.SCENARIO_NAMES) <= set(info["scenario"])


# --------------------------------------------------------------------------- close, render
def test_close_twice_and_use_after_close():
    e = FuzzyPidTuningEnv()
    e.reset(seed=0)
    e.close()
    e.close()
    with pytest.raises(rovtune.StateError):
        e.reset()
    with pytest.raises(rovtune.StateError):
        e.step(np.zeros(e.action_space.shape, np.float32))


def test_render_rgb_array():
    e = FuzzyPidTuningEnv(render_mode="rgb_array")
    e.reset(seed=0)
    for _ in range(5):
        e.step(e.action_space.sample())
    frame = e.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 100
    assert frame.std() > 0  # not a blank image
    clone = pickle.loads(pickle.dumps(e))  # the figure is rebuilt, not pickled
    assert clone.render().shape == frame.shape
    e.close()
    clone.close()


def test_docstring_lists_every_observation():
    doc = FuzzyPidTuningEnv.__doc__
    for name in rovtune.OBS_NAMES:
        assert f"`{name}`" in doc


def test_observation_units_and_scales_match_the_engine():
    """OBS_UNITS / OBS_SCALES / OBS_DESCRIPTIONS are parallel to OBS_NAMES, and the scales are
    the ones the engine applies (entry * scale = the raw value of the state)."""
    import numpy as np
    import rovtune as rt

    n = len(rt.OBS_NAMES)
    assert len(rt.OBS_UNITS) == len(rt.OBS_SCALES) == len(rt.OBS_DESCRIPTIONS) == n
    assert all(isinstance(s, float) and s > 0 for s in rt.OBS_SCALES)
    eng = rt.Engine(rt.Suite.builtin("test"), 16, threads=1)
    try:
        obs = eng.reset(np.arange(16, dtype=np.uint64))
        for _ in range(3):
            obs = eng.step(np.zeros((16, eng.act_dim), np.float32))[0]
        st = eng.state()
        col = {name: i for i, name in enumerate(rt.OBS_NAMES)}
        for name, raw in [("cross_track", st["l_n"]), ("along_track", st["l_t"]), ("yaw_rate", st["r"]),
                          ("sway_speed", st["v"]), ("u_cmd", st["u_cmd"])]:
            j = col[name]
            want = np.clip(np.asarray(raw) / rt.OBS_SCALES[j], -10, 10).astype(np.float32)
            np.testing.assert_allclose(obs[:, j], want, rtol=1e-6, atol=1e-6, err_msg=name)
    finally:
        eng.close()


def test_rl_zoo3_train_then_record_video(tmp_path):
    """docs/envs.md's rl_zoo3 recipe: ``rl_zoo3.train --gym-packages rovtune`` trains, and
    ``record_video`` (which has no ``--gym-packages``) works once ``import rovtune`` ran in the
    same interpreter, through ``runpy``."""
    import os
    import subprocess
    import sys

    pytest.importorskip("rl_zoo3")
    pytest.importorskip("moviepy")
    (tmp_path / "ppo.yml").write_text(
        "rovtune/FuzzyPidTuning-v0:\n  n_envs: 2\n  n_timesteps: 200\n  policy: 'MlpPolicy'\n"
        "  normalize: true\n  n_steps: 100\n  batch_size: 100\n  n_epochs: 1\n"
    )
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "MPLBACKEND": "Agg"}

    def run(*args: str) -> None:
        proc = subprocess.run([sys.executable, *args], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]

    run("-m", "rl_zoo3.train", "--gym-packages", "rovtune", "--env", ENV_ID, "--algo", "ppo",
        "-conf", "ppo.yml", "-f", "logs", "--seed", "0", "--eval-freq", "-1")
    run("-c", "import runpy, rovtune; runpy.run_module('rl_zoo3.record_video', run_name='__main__')",
        "--algo", "ppo", "--env", ENV_ID, "-f", "logs", "-n", "10", "-o", "videos")
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_render_follows_the_vehicle_and_shows_gains_and_current():
    """The main view is a 2 x 15 m window centred on the vehicle, with an inset of the whole
    path; the text box has the gains in use, the corner the current (or "no current")."""
    e = FuzzyPidTuningEnv(render_mode="rgb_array", suite="test")
    e.reset(seed=9_000_001)
    for _ in range(20):
        e.step(np.zeros(e.action_space.shape, np.float32))
    e.render()
    ax = e._renderer._axes
    st = e.engine.state()
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert (x1 - x0, y1 - y0) == pytest.approx((30.0, 30.0))
    assert ((x0 + x1) / 2, (y0 + y1) / 2) == pytest.approx((st["y"][0], st["x"][0]))  # east, north
    assert len(ax.child_axes) == 1  # the inset
    texts = " ".join(t.get_text() for t in ax.texts)
    g = e.engine.gains()[0]
    assert f"K {g[0]:.2f}" in texts and f"Gu {g[3]:.3f}" in texts and "l_n" in texts
    speed = float(np.hypot(st["current_x"][0], st["current_y"][0]))
    assert (f"current {speed:.2f} m/s" if speed >= 1e-3 else "no current") in texts
    assert ax.get_xlabel().endswith("(m)") and ax.get_ylabel().endswith("(m)")
    e.close()
    paper = FuzzyPidTuningEnv(render_mode="rgb_array", suite="paper")
    paper.reset(seed=0)
    paper.render()
    assert "no current" in " ".join(t.get_text() for t in paper._renderer._axes.texts)
    paper.close()
