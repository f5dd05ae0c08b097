"""The arrays ``Engine.step`` and ``Engine.reset`` return, in both output modes.

``copy=True`` (the default): a step or reset writes straight into arrays allocated for the
call, which the caller owns (later calls never touch them) and which hold exactly the bits a
``copy=False`` call of an identical engine writes into the engine's own buffers; those
buffers are left alone by ``copy=True`` calls. ``reset(mask=...)`` returns every env's
observation: the first of the new episode for the envs selected, the current one (as
``observe``) for the others, whichever mode the calls before it used.
"""

from __future__ import annotations

import numpy as np
import pytest

import rovtune

N = 20


def _bits(a) -> bytes:
    return np.ascontiguousarray(a).tobytes()


def _engines(autoreset):
    suite = rovtune.Suite.builtin("train").with_overrides({"duration": 5.0, "corridor": 3.0})
    kw = dict(autoreset=autoreset, decision_periods=6, threads=2)
    a, b = rovtune.Engine(suite, N, **kw), rovtune.Engine(suite, N, **kw)
    seeds = np.arange(N, dtype=np.uint64) + 11
    a.reset(seeds=seeds)
    b.reset(seeds=seeds)
    return a, b


@pytest.mark.parametrize("autoreset", ["next_step", "same_step", "disabled"])
def test_copied_steps_own_their_arrays_and_match_the_zero_copy_buffers(autoreset):
    owned, zero = _engines(autoreset)
    rng = np.random.default_rng(5)
    kept = []
    bufs = None
    for k in range(30):  # episodes of 5 s at 0.6 s a decision: several end and restart
        act = rng.uniform(-1, 1, (N, owned.act_dim))
        res = owned.step(act)
        bufs_now = zero.step(act, copy=False)
        if bufs is not None:
            assert all(x is y for x, y in zip(bufs, bufs_now)), "the zero-copy buffers are reallocated"
        bufs = bufs_now
        assert [_bits(x) for x in res] == [_bits(x) for x in bufs], f"step {k}: the two modes differ"
        assert not any(np.shares_memory(x, y) for x, y in zip(res, bufs))
        assert [x.dtype for x in res] == [np.float32, np.float32, np.bool_, np.bool_]
        assert res[0].shape == (N, owned.obs_dim) and res[1].shape == (N,)
        kept.append((res, [x.copy() for x in res]))
    # a step's arrays are never written by the later steps
    for res, snapshot in kept:
        assert [_bits(x) for x in res] == [_bits(x) for x in snapshot]
    # copy=True steps leave the engine's own buffers as the last copy=False step wrote them
    owned.reset(seeds=np.arange(N, dtype=np.uint64))
    buffers = owned.step(np.zeros((N, owned.act_dim)), copy=False)
    frozen = [x.copy() for x in buffers]
    for _ in range(3):
        moved = owned.step(rng.uniform(-1, 1, (N, owned.act_dim)))
    assert [_bits(x) for x in buffers] == [_bits(x) for x in frozen]
    assert _bits(moved[0]) != _bits(frozen[0])  # (the engine did move on)


@pytest.mark.parametrize("autoreset", ["next_step", "same_step", "disabled"])
@pytest.mark.parametrize("zero_copy", [False, True])
def test_masked_reset_returns_the_current_observation_of_the_others(autoreset, zero_copy):
    eng, twin = _engines(autoreset)
    rng = np.random.default_rng(9)
    for _ in range(12):
        act = rng.uniform(-1, 1, (N, eng.act_dim))
        last = eng.step(act, copy=not zero_copy)[0].copy()
        twin.step(act)
    now = eng.observe()
    assert _bits(now) == _bits(last), "observe() differs from the last step's observations"
    mask = np.arange(N) % 3 == 0
    obs = eng.reset(mask=mask, copy=not zero_copy)
    assert _bits(obs[~mask]) == _bits(last[~mask])
    # the selected envs start their next episode: the same rows as a twin stepped with copies
    fresh = twin.reset(mask=mask)
    assert _bits(obs) == _bits(fresh)
    assert not np.array_equal(obs[mask], last[mask])


def test_copied_resets_leave_the_zero_copy_buffers_alone():
    eng, twin = _engines("next_step")
    seeds = np.arange(N, dtype=np.uint64) + 11
    bufs = eng.reset(seeds=seeds, copy=False)
    frozen = bufs.copy()
    assert eng.reset(seeds=seeds, copy=False) is bufs
    act = np.random.default_rng(2).uniform(-1, 1, (N, eng.act_dim))
    eng.step(act)
    twin.step(act)
    mask = np.arange(N) % 2 == 1
    obs = eng.reset(mask=mask)
    assert _bits(bufs) == _bits(frozen), "a copy=True reset wrote the engine's buffer"
    assert not np.shares_memory(obs, bufs)
    want = twin.reset(mask=mask, copy=False)
    assert _bits(obs) == _bits(want)
