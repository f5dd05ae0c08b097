"""``oracle-schedule`` / ``oracle-schedule-ext``: the per-episode clairvoyant piecewise-constant
schedule (rovtune.oracle_schedule). Tiny budgets, a few episodes of ``test``."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import rovtune as rt
from rovtune import harness, oracle_schedule as OS
from rovtune.policies import PolicyError, make_policy
from rovtune.tune import objective_values

# the constant start point, then 2 generations of 16
SPEC = "oracle-schedule:10:33"


@pytest.fixture(scope="module")
def suite():
    return rt.Suite.builtin("test").with_overrides({"episodes": 3})


def _objective(cols, suite):
    return objective_values({k: cols[k] for k in ("iae_cross_track", "diverged", "duration")}, suite)


@pytest.fixture(scope="module")
def runs(suite, tmp_path_factory):
    """oracle and oracle-schedule evaluated by the harness on the same 3 episodes (the schedule
    with all 3 in one batch and with batches of 1)."""
    d = tmp_path_factory.mktemp("os")
    pol = make_policy(SPEC)
    kw = dict(threads=1, progress=False, plots=False)
    harness.evaluate(suite, "oracle", d / "oracle", **kw)
    harness.evaluate(suite, pol, d / "batch3", batch_size=3, **kw)
    search = pol.last_search
    harness.evaluate(suite, make_policy(SPEC), d / "batch1", batch_size=1, threads=2, progress=False, plots=False)
    return d, search


def test_never_worse_than_oracle_and_the_replay_is_the_searched_run(suite, runs):
    d, search = runs
    orc = harness.read_episodes(d / "oracle" / "episodes.csv")
    sch = harness.read_episodes(d / "batch3" / "episodes.csv")
    f_or, f_sch = _objective(orc, suite), _objective(sch, suite)
    assert np.all(f_sch <= f_or)
    assert np.any(f_sch < f_or)  # the search found something (it can fail)
    # the start point is exactly the oracle's constant, its objective the oracle row's
    np.testing.assert_array_equal(search["oracle_objective"], f_or)
    np.testing.assert_array_equal(search["oracle_gains"][:, :4],
                                  np.c_[orc["gain_K"], orc["gain_lambda"], orc["gain_Ge"], orc["gain_Gu"]])
    # the harness's replay reproduces the searched objective bit for bit
    np.testing.assert_array_equal(search["objective"], f_sch)


def test_deterministic_and_independent_of_batch_size_and_threads(suite, runs):
    d, search = runs
    assert (d / "batch3" / "episodes.csv").read_bytes() == (d / "batch1" / "episodes.csv").read_bytes()
    seeds = harness.seeds_of(suite, range(3))
    one = [OS.search_schedules(suite, [s], budget=33, threads=2) for s in seeds]
    np.testing.assert_array_equal(np.concatenate([r["schedules"] for r in one]), search["schedules"])
    np.testing.assert_array_equal(np.concatenate([r["objective"] for r in one]), search["objective"])
    # a schedule changes its gains between phases and holds them within one
    sch = search["schedules"]
    assert sch.shape == (3, 10, rt.NUM_GAINS)
    assert np.any(sch[:, 1:] != sch[:, :1])


def test_start_without_episode_gains_searches_the_engine_episodes(suite, runs):
    d, search = runs
    pol = make_policy(SPEC)
    eng = rt.Engine(suite, 3, threads=1, autoreset="disabled", **harness.engine_kwargs(pol))
    try:
        obs = eng.reset(harness.seeds_of(suite, range(3)))
        pol.start(eng, obs)
        while not eng.done().all():
            obs = eng.step_gains(pol.act(eng, obs))[0]
        f = objective_values(eng.episode_metrics(), suite)
    finally:
        eng.close()
    np.testing.assert_array_equal(f, search["objective"])


def test_ext_searches_the_guidance_gains_and_is_never_worse_than_oracle_ext(suite):
    seeds = harness.seeds_of(suite, range(2))
    names = OS.FUZZY_GAINS + OS.GUIDANCE_GAINS
    r = OS.search_schedules(suite, seeds, phases=4, budget=33, names=names, threads=1)
    pol = make_policy("oracle-ext")
    np.testing.assert_array_equal(r["oracle_gains"], pol.episode_gains(suite, seeds, threads=1))
    assert np.all(r["objective"] <= r["oracle_objective"])
    improved = r["objective"] < r["oracle_objective"]
    assert improved.any()
    kn = rt.GAIN_NAMES.index("k_N")
    assert np.all(np.any(r["schedules"][improved][:, :, kn] != r["oracle_gains"][improved][:, None, kn], axis=1))
    assert make_policy("oracle-schedule-ext:4:33").describe()["searched"] == list(names)


@pytest.mark.parametrize("spec, words", [
    ("oracle-schedule:0", "PHASES must be >= 1"),
    ("oracle-schedule:x", "PHASES must be an integer"),
    ("oracle-schedule:10:0", "BUDGET must be >= 1"),
    ("oracle-schedule:10:1.5", "BUDGET must be an integer"),
    ("oracle-schedule-ext:-3", "PHASES must be >= 1"),
    ("oracle-schedule:10:20:5", "too many fields"),
    ("oracle-schedule::20", "PHASES must be an integer"),
])
def test_bad_specs_are_one_line_errors_naming_the_forms(spec, words):
    with pytest.raises(PolicyError, match=words) as e:
        make_policy(spec)
    msg = str(e.value)
    assert "\n" not in msg and "oracle-schedule:PHASES:BUDGET" in msg and msg.startswith(spec)


def test_more_phases_than_decisions_is_a_policy_error_before_anything_is_written(suite, tmp_path):
    words = "PHASES=101 but an episode has only 100 decision intervals"
    with pytest.raises(PolicyError, match=words):
        make_policy("oracle-schedule:101:1").episode_gains(suite, harness.seeds_of(suite, [0]))
    with pytest.raises(PolicyError, match=words):
        harness.evaluate(suite, "oracle-schedule:101:1", tmp_path / "new", progress=False, plots=False)
    assert not (tmp_path / "new").exists()
    make_policy("oracle-schedule:100:1").check_suite(suite)  # one phase per decision is fine


def test_phases_are_equal_and_snapped_to_decisions():
    np.testing.assert_array_equal(OS.phase_starts(100, 10), np.arange(0, 101, 10))
    np.testing.assert_array_equal(OS.phase_starts(100, 3), [0, 33, 67, 100])
    ph = OS.phase_of_decisions(100, 3)
    assert ph[0] == 0 and ph[32] == 0 and ph[33] == 1 and ph[66] == 1 and ph[67] == 2 and ph[99] == 2


def test_describe_and_provenance_name_phases_and_budget():
    p = make_policy("oracle-schedule")
    d = p.describe()
    assert (d["phases"], d["budget"]) == (OS.DEFAULT_PHASES, OS.DEFAULT_BUDGET)
    assert d["oracle_budget"] == 100 and d["searched"] == ["K", "lambda", "Ge", "Gu"]
    q = make_policy("oracle-schedule:5:33")
    assert (q.describe()["phases"], q.describe()["budget"]) == (5, 33)
    provs = {make_policy(s).provenance()["search"] for s in
             ("oracle-schedule", "oracle-schedule:5", "oracle-schedule:5:33", "oracle-schedule-ext:5:33")}
    assert len(provs) == 4
    # the spec with the default values is the same policy
    assert make_policy("oracle-schedule:10:801").provenance() == p.provenance()
    r = pickle.loads(pickle.dumps(q))
    assert r.describe() == q.describe()
