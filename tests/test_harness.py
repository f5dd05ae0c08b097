"""The evaluation harness: byte-identical ``episodes.csv`` for any thread count, batch size
and policy shape; every policy kind evaluates; the summary, statistics and plots."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import rovtune as rt
from rovtune import harness, stats
from rovtune.harness import HarnessError, evaluate, read_episodes
from rovtune.policies import Policy

EPISODES = 10


@pytest.fixture(scope="module")
def suite():
    return rt.Suite.builtin("test").with_overrides({"episodes": EPISODES})


@pytest.fixture(scope="module")
def reference(suite, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    summary = evaluate(suite, "paper", out, batch_size=EPISODES, threads=1, progress=False, plots=True)
    return out, summary


def _csv(d):
    return (d / "episodes.csv").read_bytes()


@pytest.mark.parametrize("batch, threads", [(1, 1), (3, 2), (7, None), (64, 2)])
def test_fixed_gains_identical_for_any_batch_and_threads(suite, reference, tmp_path, batch, threads):
    ref, _ = reference
    evaluate(suite, "paper", tmp_path, batch_size=batch, threads=threads, progress=False, plots=False)
    assert _csv(tmp_path) == _csv(ref)


def test_online_policy_identical_for_any_batch_and_threads(suite, tmp_path):
    evaluate(suite, "schedule", tmp_path / "a", batch_size=EPISODES, threads=1, progress=False, plots=False)
    evaluate(suite, "schedule", tmp_path / "b", batch_size=3, threads=2, progress=False, plots=False)
    assert _csv(tmp_path / "a") == _csv(tmp_path / "b")


def test_csv_matches_engine_and_trace(suite, reference):
    ref, _ = reference
    cols = read_episodes(ref / "episodes.csv")
    assert list(cols["episode"]) == list(range(EPISODES))
    assert list(cols["seed"]) == [suite.base_seed + i for i in range(EPISODES)]
    header = (ref / "episodes.csv").read_text().splitlines()[0].split(",")
    assert header == harness.columns()
    for name in rt.METRIC_NAMES:
        assert name in header
    # episode 3 equals trace_episode of its seed exactly (same floats through repr)
    tr = rt.trace_episode(suite, suite.base_seed + 3, rt.paper_gains())
    for k, v in tr["metrics"].items():
        got = cols[k][3]
        assert (math.isnan(v) and math.isnan(got)) or got == v, k
    sc = suite.sample(suite.base_seed + 3)
    for k in rt.SCENARIO_NAMES:
        assert cols[k][3] == sc[k] or (math.isnan(sc[k]) and math.isnan(cols[k][3])), k


def test_summary(reference):
    ref, summary = reference
    on_disk = json.loads((ref / "summary.json").read_text())
    assert on_disk["episodes"] == EPISODES
    cols = read_episodes(ref / "episodes.csv")
    m = on_disk["metrics"]["iae_cross_track"]
    assert m["mean"] == pytest.approx(np.mean(cols["iae_cross_track"]))
    assert m["median"] == pytest.approx(np.median(cols["iae_cross_track"]))
    assert m["ci95"][0] < m["mean"] < m["ci95"][1]
    assert on_disk["success_rate"]["mean"] == pytest.approx(np.mean(cols["success"]))
    bins = on_disk["by_current_speed"]["bins"]
    assert sum(b["n"] for b in bins) == EPISODES
    for f in ("iae_by_current.png", "trajectories.png", "run.json"):
        assert (ref / f).stat().st_size > 0
    assert not (ref / "episodes.part.csv").exists()


@pytest.mark.parametrize("spec", ["pid", "optimized", "schedule", "oracle:9", "oracle-ext:9"])
def test_every_policy_kind_evaluates(suite, tmp_path, spec):
    s = evaluate(suite.with_overrides({"episodes": 3}), spec, tmp_path, batch_size=2, progress=False, plots=False)
    assert s["episodes"] == 3
    cols = read_episodes(tmp_path / "episodes.csv")
    assert np.isfinite(cols["iae_cross_track"]).all()
    g = np.stack([cols[c] for c in harness.gain_columns()], 1)
    assert np.isfinite(g).all()


class _AlternatingGains(Policy):
    """Online test policy: the paper's gains on even decisions, an uncertified ``lambda = 0.1``
    on odd ones (so about half of every episode runs with certified gains)."""

    spec = "alternating-gains"

    def start(self, engine, obs):
        self.k = 0

    def act(self, engine, obs):
        g = np.tile(rt.paper_gains(), (engine.num_envs, 1))
        if self.k % 2:
            g[:, 1] = 0.1
        self.k += 1
        return g


def test_certified_fraction_is_the_fraction_of_decisions_with_certified_gains(suite, tmp_path):
    """``episodes.csv``'s ``certified_fraction`` (the engine metric) equals, for an online policy
    on a suite without speed steps, the share of its decisions after which ``info()["certified"]``
    was set, counted directly on an engine; the paper's constant gains are certified throughout."""
    flat = suite.with_overrides({"episodes": 6, "speed.step_probability": 0.0})
    evaluate(flat, _AlternatingGains(), tmp_path, batch_size=4, threads=1, progress=False, plots=False)
    got = read_episodes(tmp_path / "episodes.csv")["certified_fraction"]
    pol = _AlternatingGains()
    eng = rt.Engine(flat, 6, threads=1, autoreset="disabled")
    obs = eng.reset(harness.seeds_of(flat, range(6)))
    pol.start(eng, obs)
    certified, decisions = np.zeros(6), np.zeros(6)
    while not eng.done().all():
        active = ~eng.done()
        obs = eng.step_gains(pol.act(eng, obs))[0]
        certified += np.asarray(eng.info()["certified"], dtype=np.float64) * active
        decisions += active
    assert np.array_equal(got, certified / decisions)
    assert 0.4 < got.min() and got.max() < 0.6
    evaluate(flat, "paper", tmp_path / "paper", batch_size=6, threads=1, progress=False, plots=False)
    assert (read_episodes(tmp_path / "paper" / "episodes.csv")["certified_fraction"] == 1.0).all()


def test_evaluate_cli_prints_the_certified_fraction(suite, tmp_path, capsys):
    from rovtune import cli

    small = tmp_path / "s.toml"
    small.write_text(suite.with_overrides({"episodes": 3}).to_toml())
    assert cli.main(["evaluate", "--suite", str(small), "--policy", "paper", "--out", str(tmp_path / "o"),
                     "--no-progress", "--no-plots"]) == 0
    out = capsys.readouterr().out
    cols = read_episodes(tmp_path / "o" / "episodes.csv")
    want = 100 * float(np.mean(cols["certified_fraction"]))
    assert f"certified fraction   {want:.1f} %" in out


def test_pid_differs_from_paper(suite, reference, tmp_path):
    ref, _ = reference
    evaluate(suite, "pid", tmp_path, progress=False, plots=False)
    a = read_episodes(ref / "episodes.csv")["iae_cross_track"]
    b = read_episodes(tmp_path / "episodes.csv")["iae_cross_track"]
    assert not np.array_equal(a, b)


def test_bad_inputs(suite, tmp_path):
    with pytest.raises(HarnessError, match="batch size"):
        evaluate(suite, "paper", tmp_path, batch_size=0, progress=False)
    with pytest.raises(HarnessError, match="backend"):
        evaluate(suite, "paper", tmp_path, backend="spark", progress=False)
    with pytest.raises(HarnessError, match="unknown suite"):
        harness.load_suite("no-such-suite")


def test_fmt_round_trips():
    for v in (0.1, 1e-300, 123456.789, -2.5, 1.0):
        assert float(harness.fmt(v)) == v
    assert harness.fmt(float("nan")) == ""


def test_current_bins():
    edges, idx = harness.current_bins([0.0, 0.05, 0.1, 0.49, 0.5])
    np.testing.assert_allclose(edges, [0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert list(idx) == [0, 0, 1, 4, 4]


def test_stats():
    assert stats.t975(1) == pytest.approx(12.706, abs=1e-3)
    assert stats.t975(31) == pytest.approx(2.0395, abs=1e-4)
    assert stats.t975(120) == pytest.approx(1.9799, abs=1e-4)
    assert stats.t975(10**6) == pytest.approx(1.95996, abs=1e-4)
    m, lo, hi = stats.mean_ci([1.0, 2.0, 3.0, float("nan")])
    half = 4.302653 / 3**0.5  # t(2) * sd / sqrt(n), sd = 1
    assert m == 2.0 and lo == pytest.approx(2 - half) and hi == pytest.approx(2 + half)
    p = stats.paired([1.0, 2.0, 3.0, 4.0], [0.5, 1.5, 2.5, 3.0])
    assert p["diff_mean"] == pytest.approx(-0.625) and p["pct"] == pytest.approx(-25.0)
    lo, hi = stats.wilson(0, 10)
    assert lo == 0.0 and 0.2 < hi < 0.35


def test_engine_task_arguments_have_one_definition():
    """``rovtune.engine_options`` lists the engine's task arguments: the native engine's
    known arguments, the ``.pyi`` stub's defaults and the environments' signatures agree."""
    import ast
    import inspect
    import re
    from pathlib import Path

    from rovtune import engine_options as eo
    from rovtune.envs.tuning import FuzzyPidTuningEnv
    from rovtune.envs.vector import FuzzyPidTuningVectorEnv

    with pytest.raises(rt.ConfigError) as info:
        rt.Engine(rt.Suite.builtin("test"), 1, no_such_argument=1)
    known = re.search(r"known: ([a-z_, ]+)\)", str(info.value)).group(1).split(", ")
    assert set(known) == set(eo.ENGINE_KWARGS) | set(eo.RUN_KWARGS)
    assert [k for k in known if k in eo.ENGINE_KWARGS] == list(eo.ENGINE_KWARGS)

    stub = ast.parse((Path(rt.__file__).parent / "_core.pyi").read_text())
    engine = next(n for n in stub.body if isinstance(n, ast.ClassDef) and n.name == "Engine")
    init = next(n for n in engine.body if isinstance(n, ast.FunctionDef) and n.name == "__init__")
    stub_defaults = {a.arg: ast.literal_eval(d) for a, d in zip(init.args.kwonlyargs, init.args.kw_defaults)}
    assert {k: stub_defaults[k] for k in eo.ENGINE_KWARGS} == eo.ENGINE_DEFAULTS

    env_keys = eo.env_engine_kwargs()
    assert env_keys and set(env_keys) <= set(eo.ENGINE_KWARGS)
    classes = [FuzzyPidTuningEnv, FuzzyPidTuningVectorEnv]
    try:
        from rovtune.sb3 import RovtuneVecEnv

        classes.append(RovtuneVecEnv)
    except ImportError:  # stable-baselines3 not installed
        pass
    for cls in classes:
        params = inspect.signature(cls.__init__).parameters
        assert tuple(k for k in eo.ENGINE_KWARGS if k in params) == env_keys, cls
        assert {k: params[k].default for k in env_keys} == {k: eo.ENGINE_DEFAULTS[k] for k in env_keys}, cls
