"""Teacher-student pieces: the privileged block against the engine's own records, windowed and
privileged models in the harness independent of the batch size, and behaviour cloning /
DAgger reducing the imitation loss reproducibly."""

from __future__ import annotations

import numpy as np
import pytest

import rovtune as rt
from rovtune.features import FeatureBuilder, FeatureSpec, FeatureSpecError
from rovtune.privileged import (PAPER_FORCE, PATH_KINDS, PRIVILEGED_DIM, PRIVILEGED_NAMES, PRIVILEGED_SCALES,
                                PrivilegedObserver)

N = 12
SEEDS = np.arange(N, dtype=np.uint64) + 1_000_000


def _engine(autoreset="disabled"):
    return rt.Engine(rt.Suite.builtin("train"), N, threads=1, autoreset=autoreset)


def _col(name):
    return PRIVILEGED_NAMES.index(name)


def test_privileged_block_matches_the_scenario_and_the_engine_observations():
    eng = _engine()
    try:
        obs = eng.reset(SEEDS)
        priv = PrivilegedObserver()
        names = list(rt.OBS_NAMES)
        scales = np.asarray(rt.OBS_SCALES)
        pairs = [("current_along_now", "current_along"), ("current_across_now", "current_across")]
        errs = {k: [] for k in ("curv", "curv10", "curv25", "current")}
        stepped = False
        for k in range(60):
            block = priv.observe(eng)
            raw = priv.values(eng)
            assert block.shape == (N, PRIVILEGED_DIM) and block.dtype == np.float32
            np.testing.assert_allclose(block, np.clip(raw / np.asarray(PRIVILEGED_SCALES), -10, 10), rtol=1e-6)
            scen, st = eng.scenarios(), eng.state()
            np.testing.assert_array_equal(raw[:, _col("current_mean_speed")], scen["current_speed"])
            np.testing.assert_array_equal(raw[:, _col("paper_force_scale")], scen["paper_force"])
            np.testing.assert_array_equal(raw[:, _col("random_force_amplitude")], scen["random_force"])
            np.testing.assert_array_equal(raw[:, _col("path_size")], scen["path_size"])
            np.testing.assert_array_equal(raw[:, _col("path_direction")], scen["direction"])
            onehot = raw[:, _col("path_circle"):_col("path_circle") + len(PATH_KINDS)]
            np.testing.assert_array_equal(onehot.argmax(1), scen["path_kind"].astype(int))
            assert (onehot.sum(1) == 1).all()
            amp, w, phi = PAPER_FORCE[1]
            np.testing.assert_allclose(raw[:, _col("paper_force_y")],
                                       scen["paper_force"] * amp * np.sin(w * st["time"] + phi), rtol=1e-12)
            ahead = np.isfinite(scen["speed_step_time"]) & (scen["speed_step_time"] > st["time"])
            np.testing.assert_allclose(raw[ahead, _col("time_to_speed_step")],
                                       (scen["speed_step_time"] - st["time"])[ahead])
            np.testing.assert_allclose(raw[:, _col("speed_step_ahead")],
                                       np.where(ahead, scen["u_cmd_after"] - st["u_cmd"], 0.0))
            stepped |= bool((~ahead & np.isfinite(scen["speed_step_time"])).any())
            cm = np.hypot(raw[:, _col("current_mean_along")], raw[:, _col("current_mean_across")])
            np.testing.assert_allclose(cm, scen["current_speed"], rtol=1e-9, atol=1e-12)
            # the engine's own path-axis current and curvatures (at s, 10 m, 25 m ahead)
            for mine, theirs in pairs:
                errs["current"].append(np.abs(raw[:, _col(mine)] - obs[:, names.index(theirs)] * scales[names.index(theirs)]))
            s = st["s"]
            for key, name, d in (("curv", "curvature", 0.0), ("curv10", "curvature_10m", 10.0),
                                 ("curv25", "curvature_25m", 25.0)):
                mine = np.array([priv._profiles[i].curvature(s[i] + d) for i in range(N)])
                errs[key].append(np.abs(mine - obs[:, names.index(name)] * scales[names.index(name)]))
            obs = eng.step(np.zeros((N, 4), np.float32))[0]
        assert stepped, "no speed step happened in the window: the test does not cover it"
        # exact inside a path's constant-curvature pieces; blended over one sample at a joint
        for key, e in errs.items():
            e = np.concatenate(e)
            tol = 1e-4 if key == "current" else 1e-3
            assert np.quantile(e, 0.95) < tol, (key, np.quantile(e, 0.95))
            assert e.max() < (5e-3 if key == "current" else 0.05), (key, e.max())
    finally:
        eng.close()


def test_privileged_profiles_follow_a_new_episode():
    eng = _engine("same_step")
    try:
        eng.reset(SEEDS)
        priv = PrivilegedObserver()
        priv.observe(eng)
        first = [p for p in priv._profiles]
        for _ in range(eng.max_decisions):
            eng.step(np.zeros((N, 4), np.float32))
        priv.observe(eng)
        scen = eng.scenarios()
        assert (scen["episode"] == 1).all()
        for i in range(N):
            assert priv._profiles[i] is not first[i]
            assert priv._profiles[i].length == scen["path_length"][i]
    finally:
        eng.close()


def test_window_holds_the_last_observations_per_env():
    spec = FeatureSpec(window=3)
    b = FeatureBuilder(spec)
    o = [np.full((2, 4), float(k)) for k in range(5)]
    o[0][1] = -1.0
    b.start(None, o[0])
    x = b.features(None, o[0]).reshape(2, 3, 4)
    assert (x[0] == 0).all() and (x[1] == -1).all()
    b.features(None, o[1])
    x = b.features(None, o[2]).reshape(2, 3, 4)
    assert x[0, :, 0].tolist() == [0.0, 1.0, 2.0] and x[1, :, 0].tolist() == [-1.0, 1.0, 2.0]
    b.restart(np.array([False, True]), o[3])
    x = b.features(None, o[3]).reshape(2, 3, 4)
    assert x[0, :, 0].tolist() == [1.0, 2.0, 3.0] and x[1, :, 0].tolist() == [3.0, 3.0, 3.0]
    with pytest.raises(FeatureSpecError, match="features.window"):
        FeatureSpec(window=0)
    with pytest.raises(FeatureSpecError, match="unknown field"):
        FeatureSpec.from_json({"window": 2, "memory": "lstm"})


pytest.importorskip("stable_baselines3")


def _tiny_data(specs, episodes=6, seed0=1_000_000):
    from rovtune import imitation as im

    suite = rt.Suite.builtin("train")
    rng = np.random.default_rng(0)
    fixed = rng.uniform(-0.8, 0.8, (episodes, 4)).astype(np.float32)

    def act(engine, inputs):  # a per-episode constant action plus a state-dependent part
        x = inputs["teacher"][:, :4]
        return np.clip(fixed + 0.3 * np.tanh(x), -1, 1)

    return im.collect(suite, [seed0 + i for i in range(episodes)], specs, act)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """A windowed student and a privileged teacher, briefly fitted, saved in the safe format."""
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from rovtune import imitation as im

    specs = {"teacher": FeatureSpec(1, True), "student": FeatureSpec(4, False)}
    ro = _tiny_data(specs)
    root = tmp_path_factory.mktemp("ts")
    out = {}
    for key in specs:
        lr = im.new_learner(specs[key], rt.Engine(rt.Suite.builtin("train"), 1).obs_dim, ro.inputs[key], seed=3)
        im.fit(lr, ro.inputs[key], ro.labels, epochs=3, seed=3, batch_size=64)
        out[key] = im.save_policy(lr, root / key)
    return out


@pytest.mark.parametrize("key", ["student", "teacher"])
def test_windowed_and_privileged_models_are_batch_size_independent(models, key, tmp_path):
    from rovtune.harness import evaluate
    from rovtune.policies import make_policy

    suite = rt.Suite.builtin("test").with_overrides({"episodes": 8})
    spec = f"sb3:{models[key]}"
    pol = make_policy(spec)
    assert pol.describe()["features"]["window" if key == "student" else "privileged"] in (4, True)
    csv = []
    for batch in (1, 3, 8):
        evaluate(suite, spec, tmp_path / str(batch), batch_size=batch, threads=1, progress=False, plots=False)
        csv.append((tmp_path / str(batch) / "episodes.csv").read_bytes())
    assert csv[0] == csv[1] == csv[2]


def test_window_changes_the_actions(models, tmp_path):
    """The student's older frames matter: zeroing their input weights changes the episodes
    (so batch independence above is not independence from the window)."""
    import json

    import torch

    from rovtune.harness import evaluate

    src = models["student"]
    dst = tmp_path / "cut"
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    state = torch.load(dst / "policy.pt", weights_only=True)
    name = "mlp_extractor.policy_net.0.weight"
    w = state[name].clone()
    dim = json.loads((dst / "model.json").read_text())["observation_space"]["shape"][0] // 4
    w[:, : 3 * dim] = 0.0
    state[name] = w
    torch.save(state, dst / "policy.pt")
    suite = rt.Suite.builtin("test").with_overrides({"episodes": 3})
    evaluate(suite, f"sb3:{src}", tmp_path / "a", batch_size=3, threads=1, progress=False, plots=False)
    evaluate(suite, f"sb3:{dst}", tmp_path / "b", batch_size=3, threads=1, progress=False, plots=False)
    assert (tmp_path / "a" / "episodes.csv").read_bytes() != (tmp_path / "b" / "episodes.csv").read_bytes()


def test_model_with_wrong_feature_size_is_refused(models, tmp_path):
    import json

    from rovtune.policies import PolicyError, make_policy

    dst = tmp_path / "bad"
    dst.mkdir()
    for f in models["student"].iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    meta = json.loads((dst / "model.json").read_text())
    meta["features"] = {"window": 2, "privileged": False}
    (dst / "model.json").write_text(json.dumps(meta))
    pol = make_policy(f"sb3:{dst}")
    eng = rt.Engine(rt.Suite.builtin("test"), 2, threads=1, autoreset="disabled", action_mode="absolute")
    try:
        with pytest.raises(PolicyError, match="features"):
            pol.start(eng, eng.reset(np.arange(2, dtype=np.uint64)))
    finally:
        eng.close()
    meta["features"] = {"window": "eight"}
    (dst / "model.json").write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="features.window"):
        make_policy(f"sb3:{dst}")


def _bc_dagger_run():
    import torch

    from rovtune import imitation as im

    torch.set_num_threads(1)
    specs = {"teacher": FeatureSpec(1, True), "student": FeatureSpec(2, False)}
    ro = _tiny_data(specs)
    teacher = im.new_learner(specs["teacher"], 28, ro.inputs["teacher"], seed=5)
    t_before = im.imitation_loss(teacher, ro.inputs["teacher"], ro.labels)
    t_losses = im.fit(teacher, ro.inputs["teacher"], ro.labels, epochs=4, seed=5, batch_size=64)
    t_after = im.imitation_loss(teacher, ro.inputs["teacher"], ro.labels)
    student = im.new_learner(specs["student"], 28, ro.inputs["student"], seed=6)
    suite = rt.Suite.builtin("train")
    dag = im.collect(suite, [1_000_100 + i for i in range(4)], specs, student.actor("student"),
                     teacher.actor("teacher"))
    s_before = im.imitation_loss(student, dag.inputs["student"], dag.labels)
    im.dagger(student, teacher, suite, [[1_000_100 + i for i in range(4)]], student_key="student",
              teacher_key="teacher", specs=specs, base_x=ro.inputs["student"], base_y=ro.labels, epochs=8, seed=6)
    s_after = im.imitation_loss(student, dag.inputs["student"], dag.labels)
    weights = {k: v.clone() for k, v in student.policy.state_dict().items()}
    return t_before, t_after, t_losses, s_before, s_after, weights


def test_bc_and_dagger_reduce_the_imitation_loss_reproducibly():
    import torch

    a = _bc_dagger_run()
    t_before, t_after, t_losses, s_before, s_after, _ = a
    assert t_after < 0.8 * t_before
    assert t_losses[-1] < t_losses[0]
    # the DAgger iteration's own samples: the teacher's labels of the student's states
    assert s_after < 0.85 * s_before
    b = _bc_dagger_run()
    assert a[:5] == b[:5]
    assert all(torch.equal(a[5][k], b[5][k]) for k in a[5])


def test_recurrent_model_is_batch_size_independent_and_uses_its_memory(tmp_path):
    """A RecurrentPPO (LSTM) model in the safe format: identical episodes for batch sizes 1, 3
    and 8, and different episodes when its LSTM state is not carried (so it is carried)."""
    pytest.importorskip("sb3_contrib")
    import torch
    from sb3_contrib import RecurrentPPO

    from rovtune.harness import evaluate
    from rovtune.model_io import save_safe
    from rovtune.policies import SB3Policy
    from rovtune.sb3 import RovtuneVecEnv

    torch.set_num_threads(1)
    venv = RovtuneVecEnv("train", 2, seed=0, threads=1)
    model = RecurrentPPO("MlpLstmPolicy", venv, seed=0, n_steps=8, batch_size=16, n_epochs=1,
                         policy_kwargs={"lstm_hidden_size": 16, "net_arch": [16], "log_std_init": -2.0})
    with torch.no_grad():  # make the memory matter: large recurrent weights
        model.policy.lstm_actor.weight_hh_l0.mul_(20.0)
        model.policy.action_net.weight.mul_(20.0)
    folder = save_safe(model, None, tmp_path / "lstm", algo="recurrentppo", optimizer=False)
    venv.close()
    (folder / "config.yaml").write_text("algo: recurrentppo\nenv:\n  action_mode: absolute\n")
    suite = rt.Suite.builtin("test").with_overrides({"episodes": 8})
    csv = []
    for batch in (1, 3, 8):
        evaluate(suite, f"sb3:{folder}", tmp_path / str(batch), batch_size=batch, threads=1, progress=False,
                 plots=False)
        csv.append((tmp_path / str(batch) / "episodes.csv").read_bytes())
    assert csv[0] == csv[1] == csv[2]

    class Forgetful(SB3Policy):  # the same network, its state reset before every decision
        def act(self, engine, obs):
            self.start(engine, obs)
            return super().act(engine, obs)

    evaluate(suite, Forgetful(folder, spec="forgetful"), tmp_path / "f", batch_size=8, threads=1, progress=False,
             plots=False)
    assert (tmp_path / "f" / "episodes.csv").read_bytes() != csv[0]


def test_window_vec_env_windows_and_terminal_observations():
    from rovtune.imitation import window_vec_env
    from rovtune.sb3 import RovtuneVecEnv

    base = RovtuneVecEnv("train", 2, seed=3, threads=1)
    venv = window_vec_env(base, 3)
    d = base.observation_space.shape[0]
    x = venv.reset().reshape(2, 3, d)
    assert (x == x[:, -1:, :]).all()
    hist = [x[:, -1]]
    ended = False
    for _ in range(base.engine.max_decisions):
        venv.step_async(np.zeros((2, 4), np.float32))
        x, _, done, infos = venv.step_wait()
        x = x.reshape(2, 3, d)
        if done.any():
            i = int(np.flatnonzero(done)[0])
            term = infos[i]["terminal_observation"].reshape(3, d)
            np.testing.assert_array_equal(term[:2], np.stack([hist[-2][i], hist[-1][i]]))
            assert (x[i] == x[i, -1]).all()  # the new episode's window: copies of its first observation
            ended = True
            break
        np.testing.assert_array_equal(x[:, :2], np.stack(hist[-2:], 1) if len(hist) > 1 else x[:, :2])
        hist.append(x[:, -1])
    venv.close()
    assert ended


def test_ppo_finetune_with_a_frozen_actor_keeps_the_students_actions(models):
    """While the actor is frozen (value warm-up) PPO changes only the value network, and the
    input statistics stay the student's: the snapshot acts exactly like the student."""
    import torch

    from rovtune import imitation as im

    torch.set_num_threads(1)
    student = im.load_learner(models["student"])
    specs = {"student": student.spec}
    seeds = [5_000_000 + i for i in range(3)]

    def validate(lr):
        return float(im.collect(rt.Suite.builtin("train"), seeds, specs, lr.actor("student")).objective.sum())

    best, out = im.finetune_ppo(student, "train", timesteps=800, num_envs=4, seed=0, validate_every=400,
                                value_warmup=10**9, validate=validate)
    vals = [v for _, v in out["history"]]
    assert len(vals) == 3 and vals[1] == vals[0] and vals[2] == vals[0]
    x = np.random.default_rng(0).normal(size=(5, student.spec.dim(28))).astype(np.float32)
    np.testing.assert_array_equal(best.mean_actions(x), student.mean_actions(x))


def test_privileged_vec_env_appends_the_block():
    from rovtune.imitation import privileged_vec_env
    from rovtune.sb3 import RovtuneVecEnv

    base = RovtuneVecEnv("train", 3, seed=11, threads=1)
    venv = privileged_vec_env(base)
    d = base.observation_space.shape[0]
    x = venv.reset()
    assert x.shape == (3, d + PRIVILEGED_DIM) and venv.observation_space.shape == (d + PRIVILEGED_DIM,)
    np.testing.assert_array_equal(x[:, d:], PrivilegedObserver().observe(base.engine))
    scen = base.engine.scenarios()
    np.testing.assert_allclose(x[:, d + _col("current_mean_speed")] * 0.5, scen["current_speed"], rtol=1e-6)
    ended = False
    for _ in range(base.engine.max_decisions):
        before = x
        venv.step_async(np.zeros((3, 4), np.float32))
        x, _, done, infos = venv.step_wait()
        for i in np.flatnonzero(done):
            term = infos[i]["terminal_observation"]
            assert term.shape == (d + PRIVILEGED_DIM,)
            np.testing.assert_array_equal(term[d:], before[i, d:])
            ended = True
        if ended:
            break
    venv.close()
    assert ended
