"""``Engine.step(..., episodes=True)``: the one-call step's per-episode outputs.

They must equal what the separate calls (``episode_metrics``, ``scenarios``, ``info``,
``final_obs``) return after a plain step of a twin engine, in every autoreset mode, and the
buffers must be the engine's own arrays, reused (same objects) and rewritten by each step.
"""

from __future__ import annotations

import numpy as np
import pytest

import rovtune

N = 24


def _same(a, b) -> bool:
    return bool(np.array_equal(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), equal_nan=True))


@pytest.mark.parametrize("autoreset", ["next_step", "same_step", "disabled"])
def test_one_call_step_equals_separate_calls(autoreset):
    suite = rovtune.Suite.builtin("train").with_overrides({"duration": 6.0, "corridor": 3.0})
    one = rovtune.Engine(suite, N, threads=2, autoreset=autoreset, decision_periods=7)
    two = rovtune.Engine(suite, N, threads=1, autoreset=autoreset, decision_periods=7)
    seeds = np.arange(N, dtype=np.uint64) + 7
    one.reset(seeds=seeds)
    two.reset(seeds=seeds)
    rng = np.random.default_rng(3)
    prev_done = np.zeros(N, bool)
    first = None
    seen = {"ended": 0, "started": 0}
    for _ in range(40):
        a = rng.uniform(-1, 1, (N, one.act_dim))
        obs, rew, term, trunc, ep = one.step(a, episodes=True)
        obs2, rew2, term2, trunc2 = two.step(a)
        assert np.array_equal(obs, obs2) and np.array_equal(rew, rew2)
        assert np.array_equal(term, term2) and np.array_equal(trunc, trunc2)
        ended, metrics, end_reason, started, scenario, seed, episode, final_obs = ep
        if first is None:
            first = ep
        # the same engine-owned arrays every call
        assert all(x is y for x, y in zip(ep, first))
        assert metrics.shape == (len(rovtune.METRIC_NAMES), N)
        assert scenario.shape == (len(rovtune.SCENARIO_NAMES), N)
        done = term | trunc
        assert np.array_equal(ended, done)
        expect_started = {"next_step": prev_done, "same_step": done, "disabled": np.zeros(N, bool)}[autoreset]
        assert np.array_equal(started, expect_started)
        idx = np.flatnonzero(ended)
        if idx.size:
            m = two.episode_metrics()
            for j, k in enumerate(rovtune.METRIC_NAMES):
                assert _same(metrics[j, idx], m[k][idx]), k
            key = "last_end_reason" if autoreset == "same_step" else "end_reason"
            assert np.array_equal(end_reason[idx], two.info()[key][idx])
            if autoreset == "same_step":
                assert np.array_equal(final_obs[idx], two.final_obs()[idx])
            seen["ended"] += idx.size
        sidx = np.flatnonzero(started)
        if sidx.size:
            sc = two.scenarios()
            for j, k in enumerate(rovtune.SCENARIO_NAMES):
                assert _same(scenario[j, sidx], sc[k][sidx]), k
            assert np.array_equal(seed[sidx], sc["seed"][sidx])
            assert np.array_equal(episode[sidx], sc["episode"][sidx])
            seen["started"] += sidx.size
        prev_done = done
    assert seen["ended"] > N  # several episodes ended (time limit and corridor)
    if autoreset != "disabled":
        assert seen["started"] > N


def test_episode_buffers_made_read_only_are_replaced():
    eng = rovtune.Engine(rovtune.Suite.builtin("train"), 4, threads=1)
    eng.reset(seeds=np.arange(4, dtype=np.uint64))
    a = np.zeros((4, eng.act_dim))
    ep = eng.step(a, episodes=True)[4]
    ep[1].flags.writeable = False
    ep2 = eng.step(a, episodes=True)[4]
    assert ep2[1] is not ep[1] and ep2[1].flags.writeable
    assert len(eng.step(a)) == 4  # without episodes: the four arrays only
