"""Policies: the spec parser, every policy kind, schedule interpolation, the oracle's search
and the stable-baselines3 adapter (an untrained model saved the way ``rovtune train`` does)."""

from __future__ import annotations

import json
import pickle
import textwrap

import numpy as np
import pytest

import rovtune as rt
from rovtune import harness, policies
from rovtune.outputs import sha256_file
from rovtune.policies import PolicyError, ScheduleTable, make_policy

EPISODES = 6


@pytest.fixture(scope="module")
def suite():
    return rt.Suite.builtin("test").with_overrides({"episodes": EPISODES})


def _gi(name):
    return rt.GAIN_NAMES.index(name)


# --------------------------------------------------------------------------- parser


def test_paper_and_pid():
    p = make_policy("paper")
    assert p.controller == "fuzzy"
    np.testing.assert_array_equal(p.episode_gains(None, [1, 2])[1], rt.paper_gains())
    q = make_policy("pid")
    assert q.controller == "pid" and q.spec == "pid"


@pytest.mark.parametrize("spec, words", [
    ("bogus", "unknown policy kind"),
    ("paper:x", "no argument"),
    ("optimized:/nonexistent/g.json", "cannot read"),
    ("schedule:/nonexistent/t.json", "cannot read"),
    ("schedule:not a module", "accepted forms"),
    ("schedule:mysched.py", "needs the function.*schedule:FILE.py:FUNCTION"),
    ("schedule:./mysched.py:", "accepted forms"),
    ("policy:", "accepted forms: policy:FILE.py:CLASS"),
    ("policy:mypolicy.py", "accepted forms"),
    ("policy:/nonexistent/p.py:P", "no such Python file"),
    ("schedule:no_such_module_xyz:f", "cannot import"),
    ("oracle:abc", "integer"),
    ("oracle:0", ">= 1"),
    ("sb3:", "sb3:FOLDER or sb3:NAME"),
    ("sb3:no_such_model_name", "no shipped model of that name.*ppo_fuzzy_tuner"),
    ("sb3:/nonexistent/model", "no such"),
])
def test_bad_specs(spec, words):
    with pytest.raises(PolicyError, match=words):
        make_policy(spec)


def test_policy_list():
    assert policies.parse_policy_list("paper, a=optimized:x.json ,oracle:5") == [
        ("paper", "paper"), ("a", "optimized:x.json"), ("oracle:5", "oracle:5")]
    with pytest.raises(PolicyError, match="duplicate"):
        policies.parse_policy_list("paper,paper")
    with pytest.raises(PolicyError):
        policies.parse_policy_list(" , ")


def test_optimized_json(tmp_path):
    f = tmp_path / "g.json"
    f.write_text(json.dumps({"gains": {"K": 7.0, "Gu": 0.5}}))
    p = make_policy(f"optimized:{f}")
    g = p.gains
    assert g[_gi("K")] == 7.0 and g[_gi("Gu")] == 0.5 and g[_gi("lambda")] == rt.paper_gains()[_gi("lambda")]
    f.write_text(json.dumps({"gains": {"Kx": 1.0}}))
    with pytest.raises(PolicyError, match="unknown gain"):
        make_policy(f"optimized:{f}")
    f.write_text("{not json")
    with pytest.raises(PolicyError, match="JSON"):
        make_policy(f"optimized:{f}")


def test_shipped_defaults_load():
    opt = make_policy("optimized")
    assert np.isfinite(opt.gains).all()
    sch = make_policy("schedule")
    assert isinstance(sch, ScheduleTable)
    assert sch.table.shape[:2] == (len(sch.u_nodes), len(sch.c_nodes))


# --------------------------------------------------------------------------- schedules


def _table():
    u, c = [1.0, 2.0], [0.0, 0.5]
    base = rt.paper_gains()
    t = np.broadcast_to(base, (2, 2, len(base))).copy()
    t[..., _gi("K")] = [[2.0, 4.0], [6.0, 8.0]]
    return ScheduleTable(u, c, t)


def test_schedule_interpolation():
    s = _table()
    k = _gi("K")
    g = s.lookup([1.0, 2.0, 1.0, 2.0, 1.5, 1.5, 0.5, 3.0], [0.0, 0.0, 0.5, 0.5, 0.25, 0.0, -1.0, 9.0])
    np.testing.assert_allclose(g[:, k], [2, 6, 4, 8, 5, 4, 2, 8])
    np.testing.assert_allclose(g[:, _gi("Gu")], rt.paper_gains()[_gi("Gu")])


def test_schedule_files(tmp_path):
    j = tmp_path / "t.json"
    j.write_text(json.dumps(_table().to_dict()))
    t = tmp_path / "t.toml"
    t.write_text(textwrap.dedent("""
        u_cmd = [1.0, 2.0]
        current_speed = [0.0, 0.5]
        [gains]
        K = [[2.0, 4.0], [6.0, 8.0]]
        Gu = 0.4
    """))
    a, b = make_policy(f"schedule:{j}"), make_policy(f"schedule:{t}")
    np.testing.assert_array_equal(a.table[..., _gi("K")], b.table[..., _gi("K")])
    assert (b.table[..., _gi("Gu")] == 0.4).all()
    t.write_text('u_cmd = [1.0, 2.0]\ncurrent_speed = [0.0]\n[gains]\nK = [[1.0, 2.0]]\n')
    with pytest.raises(PolicyError, match="shape"):
        make_policy(f"schedule:{t}")
    t.write_text('u_cmd = [2.0, 1.0]\ncurrent_speed = [0.0]\n[gains]\nK = [[1.0], [2.0]]\n')
    with pytest.raises(PolicyError, match="increasing"):
        make_policy(f"schedule:{t}")
    t.write_text('u_cmd = [1.0]\ncurrent_speed = [0.0]\n[gains]\nGe = 0.0\n')
    with pytest.raises(PolicyError, match="Ge"):
        make_policy(f"schedule:{t}")


def test_callable_schedule(tmp_path, monkeypatch, suite):
    (tmp_path / "my_sched_mod.py").write_text(textwrap.dedent("""
        import numpy as np
        def gains(u_cmd, current_speed):
            n = len(u_cmd)
            return np.c_[np.full(n, 5.0), np.full(n, 0.9), np.full(n, 0.1745), 0.2 + 0.1 * u_cmd]
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    p = make_policy("schedule:my_sched_mod:gains")
    p2 = pickle.loads(pickle.dumps(p))
    lines = harness.run_batch(suite, p2, [0, 1], threads=1)
    assert len(lines) == 2
    with pytest.raises(PolicyError, match="no attribute"):
        make_policy("schedule:my_sched_mod:nope")


# --------------------------------------------------------------------------- gain space


def test_gain_space_round_trip():
    eng = rt.Engine(rt.Suite.builtin("test"), 1)
    try:
        sp = policies.GainSpace.from_engine(eng)
        lo, hi = eng.gain_bounds()
    finally:
        eng.close()
    z = sp.to_unit(rt.paper_gains())
    assert ((z > 0) & (z < 1)).all()
    np.testing.assert_allclose(sp.from_unit(z), rt.paper_gains(), rtol=1e-12)
    np.testing.assert_allclose(sp.from_unit(np.zeros(4))[sp.index], lo[sp.index])
    np.testing.assert_allclose(sp.from_unit(np.ones(4))[sp.index], hi[sp.index])
    # log scale for K: the midpoint is the geometric mean
    k = sp.names.index("K")
    mid = sp.from_unit(np.full(4, 0.5))[sp.index[k]]
    assert mid == pytest.approx(np.sqrt(lo[sp.index[k]] * hi[sp.index[k]]))


# --------------------------------------------------------------------------- oracle


def test_oracle_beats_paper_and_is_batch_independent(suite):
    from rovtune.tune import eval_gains

    orc = make_policy("oracle:17")  # paper + 2 generations of 8
    seeds = harness.seeds_of(suite, range(4))
    g_all = orc.episode_gains(suite, seeds, threads=1)
    g_one = np.concatenate([orc.episode_gains(suite, seeds[i:i + 1], threads=1) for i in range(4)])
    np.testing.assert_array_equal(g_all, g_one)
    # per episode no worse than the paper's settings (they are its first candidate)
    for i in range(4):
        f_or = eval_gains(suite, g_all[i][None], [i], threads=1)[0, 0]
        f_pa = eval_gains(suite, rt.paper_gains()[None], [i], threads=1)[0, 0]
        assert f_or <= f_pa
    d = orc.describe()
    assert d["simulations_per_episode"] == 17 and d["budget"] == 17


# --------------------------------------------------------------------------- sb3


@pytest.fixture(scope="module")
def sb3_model(tmp_path_factory):
    """An untrained PPO saved like ``rovtune train`` (safe format: policy.pt, model.json,
    normalization.json, config.yaml) and, in ``pickled/``, as SB3's own pickles
    (model.zip, vecnormalize.pkl)."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import yaml
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from rovtune import model_io

    eng = rt.Engine(rt.Suite.builtin("test"), 1, action_mode="absolute")
    obs_dim, act_dim = eng.obs_dim, eng.act_dim
    eng.close()

    class Dummy(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return np.zeros(obs_dim, np.float32), {}

        def step(self, action):
            return np.zeros(obs_dim, np.float32), 0.0, False, False, {}

    out = tmp_path_factory.mktemp("sb3model")
    venv = VecNormalize(DummyVecEnv([Dummy]), norm_obs=True, norm_reward=False)
    rng = np.random.default_rng(0)
    venv.obs_rms.mean = rng.normal(size=obs_dim)
    venv.obs_rms.var = rng.uniform(0.5, 2.0, size=obs_dim)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu",
                policy_kwargs=dict(net_arch=[16], activation_fn=__import__("torch").nn.ReLU))
    config = yaml.safe_dump({
        "algo": "ppo", "normalize": {"norm_obs": True, "norm_reward": False},
        "env": {"suite": "train", "action_mode": "absolute", "decision_periods": 10, "controller": "fuzzy"},
    })
    model_io.save_safe(model, venv, out, algo="ppo")
    (out / "config.yaml").write_text(config)
    (out / "pickled").mkdir()
    model.save(str(out / "pickled" / "model.zip"))
    venv.save(str(out / "pickled" / "vecnormalize.pkl"))
    (out / "pickled" / "config.yaml").write_text(config)
    return out, venv


def test_sb3_policy_normalises_like_vecnormalize(sb3_model):
    path, venv = sb3_model
    p = make_policy(f"sb3:{path}")
    assert p.output == "actions" and p.engine_kwargs()["action_mode"] == "absolute"
    obs = np.random.default_rng(1).normal(size=(5, venv.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_array_equal(p.normalize(obs), venv.normalize_obs(obs))


def test_sb3_safe_and_trusted_pickle_give_identical_actions(sb3_model):
    from rovtune.model_io import TrustedModelWarning

    path, venv = sb3_model
    with pytest.raises(PolicyError, match="--trust-model"):
        make_policy(f"sb3:{path / 'pickled'}")
    with pytest.warns(TrustedModelWarning):
        trusted = make_policy(f"sb3:{path / 'pickled'}", trust=True)
    safe = make_policy(f"sb3:{path}")
    obs = np.random.default_rng(2).normal(size=(300, venv.observation_space.shape[0])).astype(np.float32) * 3
    np.testing.assert_array_equal(safe.predict(obs), trusted.predict(obs))
    assert set(safe.provenance()) == {"weights", "architecture", "normalization", "config"}
    assert p_differs(safe, path)


def p_differs(policy, path):
    """Changing one weight changes the provenance."""
    before = policy.provenance()["weights"]
    w = path / "policy.pt"
    data = w.read_bytes()
    try:
        w.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
        return policy.provenance()["weights"] != before
    finally:
        w.write_bytes(data)


def test_sb3_policy_evaluates_batch_independent(sb3_model, suite, tmp_path):
    path, _ = sb3_model
    a = harness.evaluate(suite, f"sb3:{path}", tmp_path / "a", batch_size=EPISODES, progress=False, plots=False)
    harness.evaluate(suite, f"sb3:{path}", tmp_path / "b", batch_size=4, progress=False, plots=False)
    assert (tmp_path / "a" / "episodes.csv").read_bytes() == (tmp_path / "b" / "episodes.csv").read_bytes()
    assert a["episodes"] == EPISODES


# --------------------------------------------------------------------------- provenance


def _is_digests(d):
    return isinstance(d, dict) and d and all(
        isinstance(v, str) and len(v) == 64 and int(v, 16) >= 0 for v in d.values())


def test_non_utf8_gain_and_schedule_files(tmp_path):
    for kind in ("optimized", "schedule"):
        f = tmp_path / f"{kind}.json"
        f.write_bytes(b'{"gains": {"K": 3.0}} \xff\xfe')
        with pytest.raises(PolicyError, match="UTF-8|utf-8") as exc:
            make_policy(f"{kind}:{f}")
        assert "\n" not in str(exc.value)


def test_provenance_follows_content_not_names(tmp_path, monkeypatch):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"gains": {"K": 3.0}}))
    b.write_text(json.dumps({"gains": {"K": 3.0}, "method": "by hand"}))
    pa, pb = make_policy(f"optimized:{a}"), make_policy(f"optimized:{b}")
    assert _is_digests(pa.provenance()) and pa.provenance() == pb.provenance()
    a.write_text(json.dumps({"gains": {"K": 3.5}}))
    assert make_policy(f"optimized:{a}").provenance() != pb.provenance()
    assert make_policy("paper").provenance() != make_policy("pid").provenance()
    # schedules: the table content
    s = make_policy("schedule")
    d = s.to_dict()
    (tmp_path / "s.json").write_text(json.dumps(d))
    assert make_policy(f"schedule:{tmp_path / 's.json'}").provenance() == s.provenance()
    d["gains"]["K"][0][0] += 1.0
    (tmp_path / "s.json").write_text(json.dumps(d))
    assert make_policy(f"schedule:{tmp_path / 's.json'}").provenance() != s.provenance()
    # a callable schedule: its module's source
    mod = tmp_path / "prov_sched_mod.py"
    mod.write_text("def gains(u, c):\n    return None\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    p1 = make_policy("schedule:prov_sched_mod:gains").provenance()
    assert _is_digests(p1) and "source" in p1
    from rovtune.outputs import sha256_file
    assert p1["source"] == sha256_file(mod)
    # the base default digests describe()
    o = make_policy("oracle:9")
    assert _is_digests(o.provenance()) and o.provenance() != make_policy("oracle:10").provenance()


# --------------------------------------------------------------------------- code from files


def test_schedule_and_policy_from_python_files(tmp_path, monkeypatch, suite):
    (tmp_path / "sched.py").write_text(textwrap.dedent("""
        import numpy as np
        def gains(u_cmd, current_speed):
            n = len(u_cmd)
            return np.c_[np.full(n, 5.0), np.full(n, 0.9), np.full(n, 0.1745), 0.2 + 0.1 * u_cmd]
    """))
    (tmp_path / "mypolicy.py").write_text(textwrap.dedent("""
        import numpy as np
        import rovtune
        from rovtune.policies import Policy

        class Online(Policy):
            spec = "my-online"
            output = "gains"
            def act(self, engine, obs):
                g = np.tile(rovtune.paper_gains(), (engine.num_envs, 1))
                g[:, 0] = 4.0 + obs[:, 0].clip(-1, 1)
                return g

        class Constant(Policy):
            def episode_gains(self, suite, seeds, *, threads=None):
                return np.tile(rovtune.paper_gains(), (len(seeds), 1))

        class NotAPolicy:
            pass
    """))
    monkeypatch.chdir(tmp_path)  # relative paths, no PYTHONPATH
    s = make_policy("schedule:./sched.py:gains")
    assert s.target == f"{tmp_path / 'sched.py'}:gains"  # absolute: workers find it
    assert len(harness.run_batch(suite, pickle.loads(pickle.dumps(s)), [0, 1], threads=1)) == 2
    assert s.provenance()["source"] == sha256_file(tmp_path / "sched.py")
    online = make_policy("policy:./mypolicy.py:Online")
    assert online.spec == "policy:./mypolicy.py:Online" and online.episode_gains(suite, [0]) is None
    lines = harness.run_batch(suite, pickle.loads(pickle.dumps(online)), [0, 1], threads=1)
    assert lines == harness.run_batch(suite, online, [0, 1], threads=1)
    const = make_policy("policy:mypolicy.py:Constant")
    assert const.episode_gains(suite, [0, 1]).shape == (2, rt.NUM_GAINS)
    assert const.provenance()["source"] == sha256_file(tmp_path / "mypolicy.py")
    with pytest.raises(PolicyError, match="NotAPolicy is not a subclass.*accepted forms"):
        make_policy("policy:./mypolicy.py:NotAPolicy")
    with pytest.raises(PolicyError, match="has no attribute 'Missing'"):
        make_policy("policy:./mypolicy.py:Missing")
    (tmp_path / "broken.py").write_text("raise RuntimeError('boom')\n")
    with pytest.raises(PolicyError, match="running .*broken.py failed: RuntimeError: boom"):
        make_policy("schedule:broken.py:f")
