"""Inputs in unusual but valid forms are accepted, and invalid ones are named.

* an unaligned but C-contiguous float64 array (a view at an odd byte offset) is read like
  its aligned copy, not refused as "not C-contiguous";
* the SB3 adapter's ``seed`` names the value it received for any invalid seed.
"""

from __future__ import annotations

import numpy as np
import pytest

import rovtune

sb3 = pytest.importorskip("rovtune.sb3")


def _unaligned(a: np.ndarray) -> np.ndarray:
    raw = np.zeros(a.nbytes + 1, dtype=np.uint8)[1:]
    view = raw.view(a.dtype).reshape(a.shape)
    view[...] = a
    assert not view.flags["ALIGNED"] and view.flags["C_CONTIGUOUS"]
    return view


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_unaligned_contiguous_gains_give_the_aligned_results(dtype):
    suite = rovtune.Suite.builtin("train")
    gains = np.tile(rovtune.paper_gains(), (4, 1)).astype(dtype)
    results = []
    for g in (gains, _unaligned(gains)):
        eng = rovtune.Engine(suite, 4, autoreset="disabled")
        eng.reset(seeds=np.arange(4, dtype=np.uint64))
        eng.run_gains(g)
        results.append(eng.episode_metrics())
    a, b = results
    assert a
    for key in a:
        np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)


def test_unaligned_contiguous_actions_step_like_aligned():
    suite = rovtune.Suite.builtin("train")
    act = np.linspace(-0.5, 0.5, 4 * 4).reshape(4, 4)
    outs = []
    for x in (act, _unaligned(act)):
        eng = rovtune.Engine(suite, 4)
        eng.reset(seeds=np.arange(4, dtype=np.uint64))
        outs.append(np.array(eng.step(x)[0]))
    np.testing.assert_array_equal(outs[0], outs[1])


@pytest.mark.parametrize("seed", [-1, 1.5, "x", 2**70, True, 2**64 - 1])
def test_sb3_seed_errors_name_the_value(seed):
    pytest.importorskip("stable_baselines3")
    venv = sb3.RovtuneVecEnv(num_envs=2, suite="train")
    try:
        with pytest.raises(rovtune.ConfigError, match=f"got {seed!r}".replace("(", r"\(").replace(")", r"\)")):
            venv.seed(seed)
    finally:
        venv.close()


def test_sb3_seed_accepts_valid_ints():
    pytest.importorskip("stable_baselines3")
    venv = sb3.RovtuneVecEnv(num_envs=2, suite="train")
    try:
        assert venv.seed(np.int64(5)) == [5, 6]
        assert venv.seed(2**64 - 2) == [2**64 - 2, 2**64 - 1]
        venv.reset()
    finally:
        venv.close()
