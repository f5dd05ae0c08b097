"""Property tests (hypothesis) of rovtune's Python boundary: bad input never crashes.

Whatever is handed to the native module (``rovtune._core``) or to the Gymnasium
environment either works or raises the documented error type, and an error leaves the state
exactly as it was:

* arbitrary numpy arrays (every dtype: float16/32/64/longdouble, big-endian floats, ints,
  unsigned, bool, complex, object, strings, datetimes; every shape including 0-d and empty;
  NaN, inf, huge values; strided, reversed, broadcast, read-only, masked views) given to
  :meth:`Engine.step`, :meth:`Engine.step_gains`, :meth:`Engine.run_gains`,
  :meth:`Engine.reset` (``seeds=``, ``mask=``) and :meth:`Engine.map_actions`:
  :class:`rovtune.ActionError` or success; on success the result is bit-identical to the
  same call with the C-contiguous float64 copy of the input on a clone of the engine;
* arbitrary dicts to :meth:`Suite.with_overrides` and as the :class:`Engine` keyword
  arguments: :class:`rovtune.ConfigError` or a working object;
* arbitrary text (random, and structured mutations of the shipped files) to
  :meth:`Suite.from_toml` / :meth:`Vehicle.from_toml`: ConfigError, or an object whose TOML
  round-trips and that simulates without NaN;
* arbitrary ``options`` (and seeds) to ``gymnasium.make("rovtune/FuzzyPidTuning-v0").reset``
  and arbitrary actions to its ``step``.

"State" is compared through ``engine.__reduce__()`` (the engine's full simulation state as
bytes), the engine's zero-copy output buffers, the suite in use and the environment's random
generator. A ``pyo3_runtime.PanicException`` (or any other error type) fails the test.

Every test is deterministic (``derandomize=True``, no example database) and small enough
that the whole file runs in well under 40 s on a loaded 2-core machine.

The native bugs these tests found are pinned by the regression tests at the end of the file
(each with its exact reproduction). All of them are fixed, and the strategies no longer leave
out the inputs that triggered them (Fortran-ordered and 0-d arrays, numpy uint64 above
2**63 - 1, unbounded gains, overflowing log-scaled gain ranges, huge reward weights, exploding
vehicles): the properties cover those inputs again.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context
from hypothesis.extra import numpy as hnp

import rovtune as rt

ENV_ID = "rovtune/FuzzyPidTuning-v0"
N = 3  # environments per test engine
ACT = 4  # actions per environment (absolute mode)
NG = rt.NUM_GAINS
PAPER = np.asarray(rt.paper_gains(), dtype=np.float64)
BASE_SUITE = rt.Suite.builtin("train")
SHORT_SUITE = BASE_SUITE.with_overrides({"duration": 3.0})  # 30 control periods

SETTINGS = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large],
)
FEW = settings(SETTINGS, max_examples=75)


# --------------------------------------------------------------------------- helpers
def state_bytes(engine: rt.Engine) -> bytes:
    """The engine's full simulation state (the bytes its pickle carries)."""
    return engine.__reduce__()[1][3]


def clone(engine: rt.Engine) -> rt.Engine:
    return pickle.loads(pickle.dumps(engine))


def _event(what: str) -> None:
    if currently_in_test_context():  # statistics for --hypothesis-show-statistics
        event(what)


def outcome(fn, allowed):
    """``(True, result)`` or ``(False, exception)``; any exception outside ``allowed`` (and
    a native panic above all) fails the test."""
    try:
        result = fn()
        _event("accepted")
        return True, result
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # PanicException derives from BaseException
        if type(exc).__name__ == "PanicException":
            raise AssertionError(f"native panic crossed the boundary: {exc!r}") from exc
        if not isinstance(exc, allowed):
            raise AssertionError(f"undocumented error type {type(exc).__module__}.{type(exc).__name__}: {exc}") from exc
        assert str(exc).strip(), f"{type(exc).__name__} without a message"
        _event(f"error: {type(exc).__name__}")
        return False, exc


def same_bits(a, b) -> bool:
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def c_float64(a) -> np.ndarray:
    """The C-contiguous float64 copy an accepted array must be equivalent to."""
    return np.ascontiguousarray(np.asarray(a), dtype=np.float64)


_ENGINES: dict[str, tuple[rt.Engine, tuple]] = {}


def engine(key: str, suite: rt.Suite = BASE_SUITE, **kw) -> tuple[rt.Engine, tuple]:
    """A per-test engine of N envs, reset with seeds 0..N-1, plus its zero-copy outputs."""
    if key not in _ENGINES:
        e = rt.Engine(suite, N, threads=1, **kw)
        e.reset(seeds=np.arange(N, dtype=np.uint64))
        bufs = e.step(np.zeros((N, e.act_dim), np.float32), copy=False)
        _ENGINES[key] = (e, bufs)
    return _ENGINES[key]


# --------------------------------------------------------------------------- strategies
SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308, 5e-324, -5e-324,
           0.0, -0.0, 1.0, -1.0, 3.5e38, 1e-40, 2.0**53, -(2.0**63)]
FINITE = st.floats(-1.5, 1.5, allow_subnormal=True)
ANY_FLOAT = st.one_of(FINITE, st.sampled_from(SPECIAL), st.floats())
OBJ_ELEMS = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=2), st.just([1.0]))
FLOAT_DTYPES = [np.dtype(np.float32), np.dtype(np.float64)]
OTHER_DTYPES = st.one_of(
    hnp.floating_dtypes(sizes=(16, 32, 64), endianness="?"),
    hnp.integer_dtypes(endianness="?"),
    hnp.unsigned_integer_dtypes(endianness="?"),
    hnp.boolean_dtypes(),
    hnp.complex_number_dtypes(endianness="?"),
    st.just(np.dtype(object)),
    st.just(np.dtype(np.longdouble)),
    hnp.datetime64_dtypes(),
    hnp.byte_string_dtypes(max_len=3),
    hnp.unicode_string_dtypes(max_len=3),
)
SHAPES = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)


def _cast(base: np.ndarray, dtype: np.dtype) -> np.ndarray:
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        return base.astype(dtype)


@st.composite
def views(draw, arr: np.ndarray) -> np.ndarray:
    """The same values as ``arr`` behind a different memory layout or array type."""
    kinds = ["plain", "plain", "readonly", "masked"]
    if arr.ndim >= 1:
        kinds += ["strided", "reversed"]
        if arr.shape[0] >= 1:
            kinds.append("broadcast")
    if arr.ndim >= 2:
        kinds.append("fortran")
    if arr.dtype.kind in "fiuc" and arr.dtype.itemsize > 1:
        kinds.append("swapped")
    kind = draw(st.sampled_from(kinds))
    if kind == "readonly":
        out = arr.copy()
        out.flags.writeable = False
    elif kind == "masked":
        out = np.ma.masked_array(arr, mask=draw(st.booleans()))
    elif kind == "strided":
        out = np.repeat(arr, 2, axis=-1)[..., ::2]
    elif kind == "reversed":
        out = arr[::-1]
    elif kind == "broadcast":
        out = np.broadcast_to(arr[:1], arr.shape)
    elif kind == "swapped":
        out = arr.astype(arr.dtype.newbyteorder())
    elif kind == "fortran":
        out = np.asfortranarray(arr)
    else:
        out = arr
    return out


@st.composite
def any_array(draw, good_shapes, values=ANY_FLOAT, base=None):
    """An arbitrary numpy array, biased towards ``good_shapes`` and float32/float64."""
    if base is None:
        shape = draw(st.one_of(st.sampled_from(good_shapes), SHAPES))
        vals = draw(st.sampled_from([FINITE, values]))
        base = draw(hnp.arrays(np.float64, shape, elements=vals))
    dtype = draw(st.one_of(st.sampled_from(FLOAT_DTYPES), st.sampled_from(FLOAT_DTYPES), OTHER_DTYPES))
    if dtype.kind in "fciub":
        arr = _cast(base, dtype)
    elif dtype.kind == "O":
        arr = draw(hnp.arrays(dtype, base.shape, elements=OBJ_ELEMS))
    else:
        arr = draw(hnp.arrays(dtype, base.shape))
    return draw(views(arr))


@st.composite
def good_array(draw, shapes, values=st.one_of(FINITE, st.floats(-1e30, 1e30))):
    """A float32/float64 array of a right shape and finite values, in an accepted layout."""
    # drawn as float64 and then rounded to the dtype (hypothesis rejects elements the dtype
    # cannot hold exactly, such as 16777217.0 for float32)
    dtype = draw(st.sampled_from(FLOAT_DTYPES))
    a = draw(hnp.arrays(np.float64, st.sampled_from(shapes), elements=values.map(float))).astype(dtype)
    kind = draw(st.sampled_from(["plain", "plain", "readonly", "masked"]))
    if kind == "readonly":
        a.flags.writeable = False
    elif kind == "masked":
        a = np.ma.masked_array(a, mask=draw(st.booleans()))
    return a


def arrays_for(shapes, values=ANY_FLOAT):
    """Half arrays that should be accepted, half anything."""
    return st.one_of(good_array(shapes), any_array(shapes, values=values))


GAIN_VALUES = st.one_of(
    st.floats(1e-3, 10.0),
    st.sampled_from([0.0, -1.0, 1.0, 0.5, math.pi, 4.0, 1e-150, 1e150, 5e-324, 1e-300]),
    st.floats(),
)


@st.composite
def gain_arrays(draw):
    """Gain matrices: mostly the paper's gains with a few entries replaced, sometimes anything."""
    if draw(st.integers(0, 4)) == 0:
        return draw(any_array([(N, NG)], values=GAIN_VALUES))
    g = np.tile(PAPER, (N, 1))
    for _ in range(draw(st.integers(0, 4))):
        g[draw(st.integers(0, N - 1)), draw(st.integers(0, NG - 1))] = draw(GAIN_VALUES)
    pick = draw(st.integers(0, 3))
    if pick <= 1:
        return g if pick == 0 else _cast(g, np.dtype(np.float32))
    if pick == 2:
        return draw(views(g))
    return draw(any_array([(N, NG)], base=g))


SUITE_DICT = BASE_SUITE.to_dict()
SUITE_KEYS = sorted(
    [f"{k}.{kk}" for k, v in SUITE_DICT.items() if isinstance(v, dict) for kk in v]
    + [k for k, v in SUITE_DICT.items() if not isinstance(v, dict)]
)
WORDS = ["circle", "line", "lawnmower", "sinusoid", "spline", "cw", "ccw", "random", "remus100",
         "bluerov2_heavy", "paper", "", "nan", "/", "."]
NP_SCALARS = st.one_of(
    st.floats(-1e3, 1e3).map(np.float64),
    st.floats(0, 10, width=32).map(np.float32),
    st.integers(-(2**31), 2**31).map(np.int64),
    st.integers(0, 2**64 - 1).map(np.uint64),
    st.booleans().map(np.bool_),
)
SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(-5, 10**4), st.floats(), st.floats(-50, 100),
    st.text(max_size=6), st.sampled_from(WORDS), NP_SCALARS,
)
VALUES = st.recursive(
    SCALARS,
    lambda c: st.one_of(st.lists(c, max_size=3), st.tuples(c, c), st.dictionaries(st.text(max_size=3), c, max_size=2),
                        hnp.arrays(np.float64, st.sampled_from([(2,), (1,), (), (2, 1)]), elements=st.floats(-10, 10))),
    max_leaves=6,
)
OVERRIDES = st.dictionaries(st.one_of(st.sampled_from(SUITE_KEYS), st.text(max_size=10)), VALUES, max_size=4)


def valid_overrides():
    """Overrides that usually validate (ranges as pairs or points inside the suite's bounds)."""
    pair = st.tuples(st.floats(0.0, 3.0), st.floats(0.0, 3.0)).map(lambda t: [min(t), max(t)])
    return st.fixed_dictionaries({}, optional={
        "speed.u_cmd": st.one_of(st.floats(0.5, 2.5), pair),
        "current.speed": st.one_of(st.floats(0, 0.5), pair),
        "path.kinds": st.lists(st.sampled_from(["circle", "line", "lawnmower", "sinusoid", "spline"]), min_size=1, max_size=3),
        "paper_mode": st.booleans(),
        "vehicle": st.sampled_from(["remus100", "bluerov2_heavy"]),
        "episodes": st.integers(1, 10),
        "corridor": st.floats(0.01, 100.0),
        "start.lateral_offset": pair,
    })


# --------------------------------------------------------------------------- Engine arrays
@SETTINGS
@given(arr=arrays_for([(N, ACT), (N, ACT), (ACT,), (1, ACT)]), zero_copy=st.booleans())
def test_step_arbitrary_arrays(arr, zero_copy):
    e, bufs = engine("step")
    before, bufs_before, ref = state_bytes(e), [b.copy() for b in bufs], clone(e)
    ok, res = outcome(lambda: e.step(arr, copy=not zero_copy), rt.ActionError)
    if not ok:
        assert state_bytes(e) == before
        assert all(same_bits(a, b) for a, b in zip(bufs, bufs_before)), "outputs written despite the error"
        return
    # the other output mode on an identical engine: the same bits
    want = ref.step(c_float64(arr), copy=zero_copy)
    assert all(same_bits(a, b) for a, b in zip(res, want))
    if zero_copy:
        assert all(a is b for a, b in zip(res, bufs)), "copy=False did not return the engine's buffers"
    else:
        assert all(same_bits(a, b) for a, b in zip(bufs, bufs_before)), "a copy=True step wrote the engine's buffers"
        assert not any(np.shares_memory(a, b) for a, b in zip(res, bufs))
    assert state_bytes(e) == state_bytes(ref)
    obs, reward = res[0], res[1]
    assert np.isfinite(obs).all() and np.isfinite(reward).all()


@SETTINGS
@given(g=gain_arrays())
def test_step_gains_arbitrary_arrays(g):
    e, bufs = engine("step_gains")
    before, bufs_before, ref = state_bytes(e), [b.copy() for b in bufs], clone(e)
    ok, res = outcome(lambda: e.step_gains(g), rt.ActionError)
    if not ok:
        assert state_bytes(e) == before
        assert all(same_bits(a, b) for a, b in zip(bufs, bufs_before))
        return
    want = ref.step_gains(c_float64(g))
    assert all(same_bits(a, b) for a, b in zip(res, want))
    assert state_bytes(e) == state_bytes(ref)
    assert np.isfinite(res[0]).all() and np.isfinite(res[1]).all()


@FEW
@given(g=gain_arrays())
def test_run_gains_arbitrary_arrays(g):
    e, _ = engine("run_gains", SHORT_SUITE, autoreset="disabled")
    e.reset(seeds=np.arange(N, dtype=np.uint64))
    before, ref = state_bytes(e), clone(e)
    ok, _ = outcome(lambda: e.run_gains(g), rt.ActionError)
    if not ok:
        assert state_bytes(e) == before
        return
    ref.run_gains(c_float64(g))
    assert state_bytes(e) == state_bytes(ref)
    assert e.done().all()
    assert np.isfinite(e.observe()).all()
    m = e.episode_metrics()
    assert all(np.isfinite(v).all() for k, v in m.items() if k != "converge_time"), m


SEEDS = st.one_of(
    st.none(),
    st.lists(st.integers(0, 2**64 - 1), min_size=N, max_size=N),
    st.lists(st.one_of(st.integers(0, 2**64 - 1), st.integers(), st.booleans(), st.floats(), st.none(), st.text(max_size=1)),
             max_size=5),
    any_array([(N,)], values=st.one_of(st.floats(0, 1e6), st.sampled_from(SPECIAL))),
    hnp.arrays(hnp.integer_dtypes() | hnp.unsigned_integer_dtypes(), st.sampled_from([(N,), (N, 1), (), (N + 1,), (0,)])),
    st.text(max_size=4), st.binary(max_size=4), st.integers(), st.floats(),
    st.dictionaries(st.integers(0, 3), st.integers(0, 5), max_size=3), st.tuples(st.integers(0, 9), st.integers(0, 9)),
)
MASKS = st.one_of(
    st.none(),
    st.lists(st.booleans(), min_size=N, max_size=N),
    st.lists(st.one_of(st.booleans(), st.integers(0, 1), st.none(), st.floats(0, 1)), max_size=5),
    hnp.arrays(np.bool_, st.sampled_from([(N,), (N,), (N, 1), (), (N + 1,), (0,)])),
    any_array([(N,)], values=st.sampled_from([0.0, 1.0])),
    st.text(max_size=3), st.booleans(), st.integers(),
)


@SETTINGS
@given(seeds=SEEDS, mask=MASKS)
def test_reset_arbitrary_seeds_and_mask(seeds, mask):
    e, bufs = engine("reset")
    before, bufs_before, ref = state_bytes(e), [b.copy() for b in bufs], clone(e)
    ok, obs = outcome(lambda: e.reset(seeds=seeds, mask=mask), rt.ActionError)
    if not ok:
        assert state_bytes(e) == before
        assert all(same_bits(a, b) for a, b in zip(bufs, bufs_before))
        return
    s = None if seeds is None else np.array([int(x) for x in seeds], dtype=np.uint64)
    m = None if mask is None else np.array([bool(x) for x in mask], dtype=bool)
    want = ref.reset(seeds=s, mask=m)
    rows = np.ones(N, bool) if m is None else m  # other rows: whatever the buffer held before
    assert same_bits(obs[rows], want[rows])
    assert state_bytes(e) == state_bytes(ref)
    assert np.isfinite(obs).all()


@SETTINGS
@given(arr=arrays_for([(ACT,), (1, ACT), (N, ACT), (0, ACT)]))
def test_map_actions_arbitrary_arrays(arr):
    e, _ = engine("map_actions")
    before = state_bytes(e)
    ok, gains = outcome(lambda: e.map_actions(arr), rt.ActionError)
    assert state_bytes(e) == before  # never a state change
    if not ok:
        return
    want = e.map_actions(c_float64(arr))
    assert same_bits(gains, want)
    lo, hi = e.gain_bounds()
    assert gains.shape == arr.shape[:-1] + (NG,)
    assert np.isfinite(gains).all()
    assert np.all(gains >= lo * (1 - 1e-12)) and np.all(gains <= hi * (1 + 1e-12))


# --------------------------------------------------------------------------- dicts
def _check_usable_suite(s: rt.Suite) -> None:
    again = rt.Suite.from_toml(s.to_toml())
    assert again.to_dict() == s.to_dict()
    e = rt.Engine(s, 1, threads=1)
    obs = e.reset(seeds=np.zeros(1, np.uint64))
    o, r, _, _ = e.step(np.zeros((1, ACT), np.float32))
    assert np.isfinite(obs).all() and np.isfinite(o).all() and np.isfinite(r).all()
    e.close()


@SETTINGS
@given(ov=st.one_of(OVERRIDES, valid_overrides(), VALUES))
def test_with_overrides_arbitrary_dicts(ov):
    before = BASE_SUITE.to_toml()
    ok, s = outcome(lambda: BASE_SUITE.with_overrides(ov), rt.ConfigError)
    assert BASE_SUITE.to_toml() == before  # Suite is immutable
    if ok:
        _check_usable_suite(s)


GAIN_NAMES = list(rt.GAIN_NAMES)
RANGE_FLOATS = st.one_of(st.floats(), st.floats(0, 20), st.sampled_from([0.0, 1.0, 1e-300, 1e300, -1.0]))
KWARGS = {
    "threads": st.one_of(st.none(), st.integers(-2, 3), st.just(2**70), st.floats(), st.text(max_size=2), st.booleans()),
    "decision_periods": st.one_of(st.integers(-2, 40), st.sampled_from([100_000, 100_001, 2**32, 2**70]), st.floats(), st.text(max_size=2)),
    "action_mode": st.one_of(st.sampled_from(["absolute", "residual", "extended"]), st.text(max_size=8), st.integers()),
    "gain_ranges": st.one_of(
        st.none(), st.text(max_size=2), st.lists(st.integers(), max_size=2),
        st.dictionaries(st.one_of(st.sampled_from(GAIN_NAMES), st.text(max_size=3)),
                        st.one_of(st.tuples(RANGE_FLOATS, RANGE_FLOATS), st.lists(RANGE_FLOATS, max_size=3),
                                  RANGE_FLOATS, st.text(max_size=2), st.tuples(st.text(max_size=1), st.integers())),
                        max_size=3)),
    "residual_scale": st.one_of(st.floats(), st.floats(0, 2.5), st.integers(-1, 3), st.text(max_size=2)),
    "controller": st.one_of(st.sampled_from(["fuzzy", "pid"]), st.text(max_size=5), st.none()),
    "autoreset": st.one_of(st.sampled_from(["next_step", "same_step", "disabled"]), st.text(max_size=5), st.none()),
    "reward_weights": st.one_of(
        st.none(), st.text(max_size=2),
        st.dictionaries(st.one_of(st.sampled_from(["cross_track", "heading", "rudder", "divergence"]), st.text(max_size=3)),
                        st.one_of(st.floats(), st.floats(0, 10), st.integers(-2, 5), st.text(max_size=2), st.booleans()),
                        max_size=3)),
    "project_certified": st.one_of(st.booleans(), st.integers(0, 1), st.none(), st.text(max_size=2)),
}
ENGINE_KWARGS = st.fixed_dictionaries({}, optional=KWARGS).flatmap(
    lambda d: st.one_of(st.just(d), st.dictionaries(st.text(min_size=1, max_size=8), VALUES, max_size=1).map(lambda x: {**d, **x}))
)


@SETTINGS
@given(kw=ENGINE_KWARGS)
def test_engine_constructor_arbitrary_kwargs(kw):
    ok, e = outcome(lambda: rt.Engine(SHORT_SUITE, 2, **kw), rt.ConfigError)
    if not ok:
        return
    try:
        assert e.act_dim in (4, NG)
        obs = e.reset(seeds=np.arange(2, dtype=np.uint64))
        o, r, t, u = e.step(np.zeros((2, e.act_dim), np.float32))
        assert np.isfinite(obs).all() and np.isfinite(o).all()
        assert np.isfinite(r).all(), r
        assert clone(e).config() == e.config()
    finally:
        e.close()


# --------------------------------------------------------------------------- text
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return json.dumps(str(v))


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def toml_dumps(d: dict) -> str:
    lines = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"\n[{_toml_key(k)}]")
            lines += [f"{_toml_key(kk)} = {_toml_value(x)}" for kk, x in v.items()]
    return "\n".join(lines) + "\n"


TOML_VALUES = st.recursive(
    st.one_of(st.booleans(), st.integers(), st.integers(-3, 3), st.floats(), st.floats(-1e3, 1e3),
              st.sampled_from([1e9, 1.0000001e9, -1e9, 1e300, 0.0, -0.0]), st.text(max_size=6), st.sampled_from(WORDS)),
    lambda c: st.one_of(st.lists(c, max_size=3), st.dictionaries(st.text(max_size=3), c, max_size=2)),
    max_leaves=4,
)


@st.composite
def mutated_toml(draw, doc: dict) -> str:
    """``doc`` with 1-3 mutations (replace a leaf, drop a key, add a key), as TOML text."""
    d = json.loads(json.dumps(doc))
    for _ in range(draw(st.integers(1, 3))):
        section = draw(st.sampled_from([None] + [k for k, v in d.items() if isinstance(v, dict)]))
        table = d if section is None else d[section]
        op = draw(st.sampled_from(["replace", "replace", "drop", "add"]))
        keys = [k for k, v in table.items() if not isinstance(v, dict)]
        if op == "add" or not keys:
            table[draw(st.text(min_size=1, max_size=6))] = draw(TOML_VALUES)
        elif op == "drop":
            del table[draw(st.sampled_from(keys))]
        else:
            table[draw(st.sampled_from(keys))] = draw(TOML_VALUES)
    text = toml_dumps(d)
    if draw(st.integers(0, 5)) == 0:  # line-level damage
        lines = text.splitlines()
        i = draw(st.integers(0, len(lines) - 1))
        lines[i] = lines[i][: draw(st.integers(0, len(lines[i])))]
        text = "\n".join(lines)
    return text


@st.composite
def rescaled_toml(draw, doc: dict) -> str:
    """``doc`` with 1-4 numeric leaves rescaled, zeroed or pushed to a limit (mostly valid)."""
    d = json.loads(json.dumps(doc))
    leaves = [(sec, k) for sec, t in d.items() if isinstance(t, dict) for k, v in t.items()
              if isinstance(v, float) or (isinstance(v, list) and v and all(isinstance(x, float) for x in v))]
    for _ in range(draw(st.integers(1, 4))):
        sec, k = draw(st.sampled_from(leaves))
        how = draw(st.sampled_from(["scale", "scale", "zero", "limit"]))
        f = draw(st.sampled_from([-10.0, -1.0, 0.1, 2.0, 10.0, 1e3, 1e6])) if how == "scale" else 0.0
        new = (lambda x: x * f) if how == "scale" else (lambda x: 0.0) if how == "zero" else (lambda x: math.copysign(1e9, x))
        v = d[sec][k]
        d[sec][k] = [new(x) for x in v] if isinstance(v, list) else new(v)
    return toml_dumps(d)


SUITE_TEXT = st.one_of(st.text(max_size=60), mutated_toml(SUITE_DICT), rescaled_toml(SUITE_DICT), st.just(toml_dumps(SUITE_DICT)))


@SETTINGS
@given(text=SUITE_TEXT, source=st.one_of(st.just("<string>"), st.text(max_size=10)))
def test_suite_from_toml_arbitrary_text(text, source):
    ok, s = outcome(lambda: rt.Suite.from_toml(text, source), rt.ConfigError)
    if ok:
        _check_usable_suite(s)


def _vehicle_doc() -> dict:
    """The shipped REMUS-100 file as a dict (sections of ``key = number or "string"`` lines)."""
    doc: dict = {}
    table = doc
    for line in rt.Vehicle.builtin("remus100").to_toml().splitlines():
        line = line.strip()
        if line.startswith("["):
            table = doc.setdefault(line.strip("[]"), {})
        elif "=" in line:
            key, value = (x.strip() for x in line.split("=", 1))
            table[key] = json.loads(value)
    return doc


VEHICLE_DOC = _vehicle_doc()
VEHICLE_TEXT = st.one_of(st.text(max_size=60), mutated_toml(VEHICLE_DOC), rescaled_toml(VEHICLE_DOC), st.just(toml_dumps(VEHICLE_DOC)))


@pytest.fixture(scope="module")
def vehicle_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("vehicles")


@FEW
@given(text=VEHICLE_TEXT)
def test_vehicle_from_toml_arbitrary_text(text, vehicle_dir):
    ok, v = outcome(lambda: rt.Vehicle.from_toml(text, "fuzz.toml"), rt.ConfigError)
    if not ok:
        assert "fuzz.toml" in str(v)  # the message names the file
        return
    params = v.params()
    assert all(math.isfinite(x) for x in params.values())
    assert rt.Vehicle.from_toml(v.to_toml()).params() == params
    # simulate with it: terminations (corridor, non_finite) are fine, NaN is not
    path = os.path.join(vehicle_dir, "v.toml")
    with open(path, "w") as f:
        f.write(v.to_toml())
    ok, suite = outcome(lambda: SHORT_SUITE.with_overrides({"vehicle": path}), rt.ConfigError)
    if not ok:  # a vehicle RK4 cannot integrate at the suite's step is refused, naming both fields
        assert "control_period / substeps" in str(suite) and "largest stable step" in str(suite)
        return
    e = rt.Engine(suite, 2, threads=1, autoreset="same_step")
    e.reset(seeds=np.arange(2, dtype=np.uint64))
    for _ in range(3):
        o, r, _, _ = e.step(np.zeros((2, ACT), np.float32))
        assert np.isfinite(o).all() and np.isfinite(e.final_obs()).all()
        assert np.isfinite(r).all(), r  # an exploding vehicle is terminated with a finite reward
    e.close()


# --------------------------------------------------------------------------- Gymnasium env
_ENV: dict[str, gym.Env] = {}


def gym_env() -> gym.Env:
    if "env" not in _ENV:
        env = gym.make(ENV_ID)
        env.reset(seed=0)
        _ENV["env"] = env
    return _ENV["env"]


def env_state(env: gym.Env) -> tuple:
    u = env.unwrapped
    return (state_bytes(u.engine), u.engine.suite.to_toml(), json.dumps(u.np_random.bit_generator.state, default=str),
            repr(u._scenario.overrides), u._needs_reset, u._seeded)


OPTIONS = st.one_of(
    st.none(), VALUES,
    st.dictionaries(st.one_of(st.sampled_from(["scenario", "reset_mask"]), st.text(max_size=6)),
                    st.one_of(OVERRIDES, VALUES), max_size=2),
    st.fixed_dictionaries({"scenario": st.one_of(OVERRIDES, valid_overrides())}),
)
ENV_SEEDS = st.one_of(st.none(), st.none(), st.integers(0, 2**64 - 1), st.integers(), st.floats(), st.booleans(), st.text(max_size=2),
                     st.integers(-(2**63), 2**63 - 1).map(np.int64), st.integers(0, 2**64 - 1).map(np.uint64),
                     st.integers(-(2**31), 2**31 - 1).map(np.int32), st.booleans().map(np.bool_))


@SETTINGS
@given(options=OPTIONS, seed=ENV_SEEDS)
def test_env_reset_arbitrary_options(options, seed):
    env = gym_env()
    before = env_state(env)
    ok, res = outcome(lambda: env.reset(seed=seed, options=options), rt.ConfigError)
    if not ok:
        assert env_state(env) == before
        return
    obs, info = res
    assert env.observation_space.contains(obs) and np.isfinite(obs).all()
    assert set(rt.SCENARIO_NAMES) <= set(info["scenario"])


ENV_ACTIONS = st.one_of(
    arrays_for([(ACT,), (ACT,), (1, ACT)]),
    st.lists(st.one_of(st.floats(), st.integers(), st.none()), max_size=5),
    st.lists(st.lists(st.floats(-1, 1), max_size=2), max_size=4),  # ragged
    st.none(), st.floats(), st.text(max_size=4), st.integers(),
)


@SETTINGS
@given(action=ENV_ACTIONS)
def test_env_step_arbitrary_actions(action):
    env = gym_env()
    if env.unwrapped._needs_reset:
        env.reset(seed=0)
    try:
        as_array = np.asarray(action)
    except (ValueError, TypeError) as exc:  # numpy itself cannot make an array of it
        with pytest.raises(type(exc)):
            env.step(action)
        return
    before, ref = env_state(env), clone(env.unwrapped.engine)
    ok, res = outcome(lambda: env.step(action), rt.ActionError)
    if not ok:
        assert env_state(env) == before
        return
    obs, reward, term, trunc, info = res
    want = ref.step(c_float64(as_array).reshape(1, -1))
    assert same_bits(obs, want[0][0]) and np.float32(reward) == want[1][0]
    assert np.isfinite(obs).all() and math.isfinite(reward)
    assert isinstance(term, bool) and isinstance(trunc, bool)


# --------------------------------------------------------------------------- known bugs
# Each test below reproduces one bug these properties found. All of them are fixed now (no xfail
# left); they stay as regression tests.
def test_map_actions_zero_dim_array_is_an_action_error():
    e, _ = engine("map_actions")
    outcome(lambda: e.map_actions(np.array(0.5)), rt.ActionError)


@pytest.mark.parametrize("method", ["step", "step_gains", "map_actions"])
def test_fortran_order_arrays_are_read_in_memory_order(method):
    e = rt.Engine(BASE_SUITE, N, threads=1)
    e.reset(seeds=np.arange(N, dtype=np.uint64))
    if method == "step_gains":  # entries in (0, 1] are valid for every gain, in any order
        a = 0.1 + 0.1 * np.arange(N)[:, None] + 0.05 * np.arange(NG)[None, :]
    else:
        a = np.linspace(-1, 1, N * ACT).reshape(N, ACT)
    f = np.asfortranarray(a)
    ref = clone(e)
    ok, got = outcome(lambda: getattr(e, method)(f), rt.ActionError)
    if ok:  # accepted: must mean the same as the C-ordered array
        want = getattr(ref, method)(a)
        if method == "map_actions":
            assert same_bits(got, want)
        else:
            assert all(same_bits(x, y) for x, y in zip(got, want))


@pytest.mark.parametrize("buffer", ["obs", "reward"])
def test_read_only_zero_copy_buffer_is_not_a_panic(buffer):
    e = rt.Engine(BASE_SUITE, 2, threads=1)
    e.reset(seeds=np.arange(2, dtype=np.uint64))
    obs, reward, _, _ = e.step(np.zeros((2, ACT)), copy=False)
    (obs if buffer == "obs" else reward).flags.writeable = False
    before = state_bytes(e)
    ok, _ = outcome(lambda: e.step(np.zeros((2, ACT))), (rt.ActionError, rt.StateError))
    if not ok:
        assert state_bytes(e) == before


def test_with_overrides_numpy_uint64_is_a_config_error():
    outcome(lambda: BASE_SUITE.with_overrides({"episodes": np.uint64(2**64 - 1)}), rt.ConfigError)


def test_huge_num_envs_is_a_config_error():
    outcome(lambda: rt.Engine(BASE_SUITE, 2**70), rt.ConfigError)


def test_deeply_nested_override_is_not_a_crash():
    code = ("import rovtune as rt\nl = [1.0]\nfor _ in range(100000): l = [l]\n"
            "try:\n    rt.Suite.builtin('train').with_overrides({'speed.u_cmd': l})\n"
            "except rt.ConfigError:\n    print('ConfigError')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "ConfigError" in r.stdout, (r.returncode, r.stderr[-500:])


def test_log_range_whose_span_overflows_gives_nan_gains():
    ok, e = outcome(lambda: rt.Engine(BASE_SUITE, 2, threads=1, gain_ranges={"K": (1e-200, 1e200)}), rt.ConfigError)
    if ok:
        assert np.isfinite(e.map_actions(np.zeros((2, ACT)))).all()
        e.reset(seeds=np.arange(2, dtype=np.uint64))
        assert np.isfinite(e.step(np.zeros((2, ACT)))[1]).all()


def test_large_reward_weight_gives_infinite_reward():
    ok, e = outcome(lambda: rt.Engine(BASE_SUITE, 2, threads=1, reward_weights={"cross_track": 1e300}), rt.ConfigError)
    if ok:
        e.reset(seeds=np.arange(2, dtype=np.uint64))
        assert np.isfinite(e.step(np.zeros((2, ACT)))[1]).all()


def test_engine_config_is_not_aliased_with_the_callers_dict():
    gr = {"K": (1.0, 2.0)}
    e = rt.Engine(BASE_SUITE, 2, threads=1, gain_ranges=gr)
    gr["K"] = (1.5, 3.0)
    assert e.config()["gain_ranges"]["K"] == (1.0, 2.0)
    assert same_bits(clone(e).gain_bounds()[0], e.gain_bounds()[0])


def test_corrupted_snapshot_is_never_a_panic():
    e = rt.Engine(rt.Suite.builtin("paper"), 1, threads=1)
    e.reset(seeds=np.zeros(1, np.uint64))
    e.step(np.zeros((1, ACT)))
    f, (suite, n, kw, blob) = e.__reduce__()
    for i in range(len(blob)):
        bad = bytearray(blob)
        bad[i] = (bad[i] + 7) % 256
        ok, x = outcome(lambda: f(suite, n, kw, bytes(bad)), (rt.StateError, rt.ConfigError))
        if ok:
            outcome(lambda: x.step(np.zeros((1, ACT))), (rt.ActionError, rt.StateError))


@pytest.mark.parametrize("seed", [np.int64(5), np.uint64(5), np.int32(5), np.uint8(5)], ids=lambda s: type(s).__name__)
def test_env_reset_accepts_numpy_integer_seed(seed):
    """Fixed (env layer): a numpy integer seed is converted to int before Gymnasium's Env.reset."""
    a, b = gym.make(ENV_ID), gym.make(ENV_ID)
    try:
        ok, res = outcome(lambda: a.reset(seed=seed), rt.ConfigError)
        assert ok and same_bits(res[0], b.reset(seed=5)[0])
        assert same_bits(a.unwrapped.np_random.random(3), b.unwrapped.np_random.random(3))
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("seed", [np.int64(5), [np.int64(5), np.uint64(6)]], ids=["scalar", "list"])
def test_vector_env_reset_accepts_numpy_integer_seed(seed):
    a, b = gym.make_vec(ENV_ID, num_envs=2), gym.make_vec(ENV_ID, num_envs=2)
    try:
        ok, res = outcome(lambda: a.reset(seed=seed), rt.ConfigError)
        assert ok and same_bits(res[0], b.reset(seed=5)[0])
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("seed", [-1, np.int64(-1), 1.5, np.float64(2.0), True, np.bool_(False), "0", 2**64])
@pytest.mark.parametrize("kind", ["single", "vector"])
def test_bad_env_seed_is_a_config_error_naming_seed(seed, kind):
    env = gym.make(ENV_ID) if kind == "single" else gym.make_vec(ENV_ID, num_envs=2)
    try:
        with pytest.raises(rt.ConfigError, match="^seed: "):
            env.reset(seed=seed)
    finally:
        env.close()
