"""Allowed inputs never crash, hang or report garbage: native module.

- A batch too large for memory raises ``MemoryError`` naming the bytes needed, before
  allocating (``Engine(suite, 2**26)`` aborted the interpreter). Run in a subprocess with
  ``ROVTUNE_MEMORY_LIMIT`` set, so no machine ever tries to allocate it.
- Any episode index answers at once (``trace_episode(..., episode=2**63)`` looped over every
  earlier episode), with the same results as walking the stream; long native calls stop on
  Ctrl-C (``KeyboardInterrupt``) and leave the engine in the documented state.
- Seeds and episode indices out of range are ``ValueError`` naming the value (was
  ``OverflowError``).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import rovtune as rt
from rovtune import _core

TRAIN = rt.Suite.builtin("train")
PAPER = np.asarray(rt.paper_gains(), dtype=np.float64)


def _run(code: str, env: dict[str, str] | None = None, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    import os

    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=timeout, env=full_env)


# --------------------------------------------------------------------------- memory
def test_documented_maximum_batch_raises_memory_error_before_allocating():
    code = """
        import rovtune as rt
        try:
            rt.Engine(rt.Suite.builtin("train"), 2**26)
        except MemoryError as e:
            print("MemoryError:", e)
    """
    r = _run(code, env={"ROVTUNE_MEMORY_LIMIT": str(16 << 30)})
    assert r.returncode == 0, r.stderr[-2000:]
    assert "MemoryError:" in r.stdout
    assert "num_envs = 67108864" in r.stdout and "bytes" in r.stdout


def test_memory_error_names_bytes_needed(monkeypatch):
    monkeypatch.setenv("ROVTUNE_MEMORY_LIMIT", "1000000")
    with pytest.raises(MemoryError, match=r"num_envs = 4096 .* needs \d+ bytes"):
        rt.Engine(TRAIN, 4096)
    monkeypatch.delenv("ROVTUNE_MEMORY_LIMIT")
    rt.Engine(TRAIN, 4096)  # fits


def test_trace_memory_is_checked(monkeypatch):
    monkeypatch.setenv("ROVTUNE_MEMORY_LIMIT", "300000")  # the engine fits, 1000 rows do not
    with pytest.raises(MemoryError, match="trace"):
        _core.trace_episode(TRAIN, 3)


# --------------------------------------------------------------------------- episodes
def test_any_episode_index_answers_at_once():
    code = """
        import rovtune as rt
        from rovtune import _core
        s = rt.Suite.builtin("train")
        t = _core.trace_episode(s, 3, episode=2**63)
        print(len(t["t"]), s.sample(3, 2**64 - 1)["u_cmd"])
    """
    r = _run(code, timeout=120)  # walked 2**63 episodes before: never returned
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split()[0] == "1000"


def test_direct_episode_equals_walking_the_stream():
    e = rt.Engine(TRAIN, 1, threads=1, autoreset="disabled")
    e.reset(seeds=[11])
    for _ in range(4):
        e.reset()
    e.run_gains(PAPER[None, :])
    walked = e.episode_metrics()
    traced = _core.trace_episode(TRAIN, 11, episode=4)
    for k, v in traced["metrics"].items():
        assert np.array_equal(walked[k][0], v, equal_nan=True), k
    a, b = TRAIN.sample(11, 4), TRAIN.sample(11, episode=4)
    assert np.array_equal(list(a.values()), list(b.values()), equal_nan=True)


# --------------------------------------------------------------------------- Ctrl-C
LONG = TRAIN.with_overrides({"duration": 100000.0, "control_period": 0.01, "path.kinds": ["circle"]})  # 1e7 periods per episode


def _interrupt_after(seconds: float):
    def handler(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    return old


def test_run_gains_stops_on_ctrl_c_and_can_finish_later():
    n = 64
    e = rt.Engine(LONG, n, threads=1, autoreset="disabled")
    e.reset(seeds=np.arange(n, dtype=np.uint64))
    old = _interrupt_after(0.3)
    try:
        with pytest.raises(KeyboardInterrupt):
            e.run_gains(np.tile(PAPER, (n, 1)))  # 6.4e8 control periods: minutes
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    # stopped part way, every env at a period boundary: still usable
    assert not e.done().all()
    t = e.info()["time"]
    assert np.all(t < 100000.0)
    e.reset(seeds=np.arange(n, dtype=np.uint64))
    assert np.all(e.info()["time"] == 0.0)


def test_step_stops_on_ctrl_c_then_needs_a_reset():
    n = 4096
    e = rt.Engine(LONG, n, threads=1, decision_periods=100000)
    e.reset(seeds=np.arange(n, dtype=np.uint64))
    a = np.zeros((n, e.act_dim), np.float32)
    old = _interrupt_after(0.3)
    try:
        with pytest.raises(KeyboardInterrupt):
            e.step(a)  # 4e8 control periods
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    with pytest.raises(rt.StateError, match=r"interrupted.*reset\(\)"):
        e.step(a)
    e.reset(seeds=np.arange(n, dtype=np.uint64))


# --------------------------------------------------------------------------- arguments
@pytest.mark.parametrize(
    "call",
    [
        lambda: _core.trace_episode(TRAIN, -1),
        lambda: _core.trace_episode(TRAIN, 0, episode=-3),
        lambda: _core.trace_episode(TRAIN, 2**64),
        lambda: TRAIN.sample(-1),
        lambda: TRAIN.sample(0, -7),
        lambda: TRAIN.sample(0, episode=2**70),
    ],
)
def test_negative_or_huge_seed_and_episode_are_value_errors(call):
    with pytest.raises(ValueError, match=r"argument `(seed|episode)`: must be an integer in \[0, 2\^64 - 1\], got -?\d+"):
        call()


def test_non_integer_seed_is_still_a_type_error():
    with pytest.raises(TypeError):
        TRAIN.sample(1.5)


# --------------------------------------------------------------------------- suite identity
def _suite_with_relative_vehicle(tmp_path):
    d = tmp_path / "suites"
    d.mkdir()
    (d / "my_vehicle.toml").write_text(rt.Vehicle.builtin("remus100").to_toml().replace("Izz = 3.45", "Izz = 4.25"))
    (d / "s.toml").write_text(_train_text().replace('vehicle = "remus100"', 'vehicle = "my_vehicle.toml"'))
    return d


def _train_text() -> str:
    from pathlib import Path

    return (Path(__file__).resolve().parents[1] / "rust" / "core" / "suites" / "train.toml").read_text()


def _metrics(suite) -> dict:
    e = rt.Engine(suite, 3, threads=1, autoreset="disabled")
    e.reset(seeds=[1, 2, 3])
    e.run_gains(np.tile(PAPER, (3, 1)))
    return e.episode_metrics()


def test_suite_keeps_the_vehicle_it_resolved(tmp_path, monkeypatch):
    import copy
    import pickle

    d = _suite_with_relative_vehicle(tmp_path)
    monkeypatch.chdir(d)
    s = rt.Suite.load("s.toml")  # relative path: resolved against the current directory
    assert s.vehicle.params()["Izz"] == 4.25
    ref = _metrics(s)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    text = s.to_toml()
    assert "my_vehicle.toml" not in text and "[vehicle.rigid_body]" in text
    for other in (pickle.loads(pickle.dumps(s)), copy.deepcopy(s), rt.Suite.from_toml(text)):
        assert other.vehicle.params() == s.vehicle.params()
        assert other.to_toml() == text
        got = _metrics(other)
        for k in ref:
            assert np.array_equal(ref[k], got[k], equal_nan=True), k
    # an engine pickled with the suite restores the same vehicle too
    e = rt.Engine(s, 2, threads=1)
    e.reset(seeds=[5, 6])
    e2 = pickle.loads(pickle.dumps(e))
    assert e2.suite.vehicle.params()["Izz"] == 4.25


def test_resolved_toml_embeds_every_vehicle_parameter():
    text = TRAIN.resolved_toml()
    assert "[vehicle.rigid_body]" in text and "Izz = 3.45" in text
    again = rt.Suite.from_toml(text)
    assert again.vehicle.params() == TRAIN.vehicle.params()
    assert again.resolved_toml() == text
    assert 'vehicle = "remus100"' in TRAIN.to_toml()  # a built-in stays a name in to_toml


def test_engine_build_id():
    bid = _core.ENGINE_BUILD_ID
    assert isinstance(bid, str)
    assert bid.startswith(_core.__version__ + "+") and len(bid.split("+")[1].split(".")[0]) == 16
# --------------------------------------------------------------------------- integration step
def test_unstable_integration_step_is_refused():
    # RK4 at 1 s per step blew up (|l_n| 1e14 m) and counted as an ordinary corridor exit
    with pytest.raises(rt.ConfigError, match=r"control_period / substeps.* = 1 s .*largest stable step .*substeps >= 2"):
        TRAIN.with_overrides({"control_period": 1.0, "substeps": 1})
    TRAIN.with_overrides({"control_period": 1.0, "substeps": 2})
    for name in rt.builtin_suites():  # every shipped suite stays valid, with either vehicle
        s = rt.Suite.builtin(name)
        for veh in rt.builtin_vehicles():
            s.with_overrides({"vehicle": veh})


# --------------------------------------------------------------------------- fork
MID = TRAIN.with_overrides({"duration": 20000.0, "control_period": 0.01, "path.kinds": ["circle"]})  # 2e6 periods per episode


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_fork_while_another_thread_is_inside_an_engine_call():
    import os
    import threading

    n = 16
    e = rt.Engine(MID, n, threads=1, autoreset="disabled")
    e.reset(seeds=np.arange(n, dtype=np.uint64))
    errors = []

    def run():
        while True:
            try:
                e.run_gains(np.tile(PAPER, (n, 1)))  # 3.2e7 control periods
                return
            except rt.StateError:  # the main thread's probe held the engine for a moment
                continue
            except BaseException as exc:  # pragma: no cover - reported below
                errors.append(exc)
                return

    t = threading.Thread(target=run)
    t.start()
    busy = None
    while t.is_alive() and busy is None:  # until the thread is inside the call
        try:
            e.num_envs
        except RuntimeError as exc:
            busy = exc
    assert isinstance(busy, rt.StateError) and "another thread" in str(busy), busy
    pid = os.fork()
    if pid == 0:  # the child: a clear StateError, and a new engine works
        code = 1
        try:
            try:
                e.observe()
            except rt.StateError as exc:
                if "forked" in str(exc) and "create a new Engine" in str(exc):
                    fresh = rt.Engine(TRAIN, 2, threads=1)
                    fresh.reset(seeds=[1, 2])
                    code = 0
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    t.join()
    assert not errors, errors
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0, status
    assert e.done().all()  # the parent's call finished normally


# --------------------------------------------------------------------------- streaming
def test_a_billion_episode_suite_starts_at_once():
    big = TRAIN.with_overrides({"episodes": 10**9})
    assert big.episodes == 10**9
    e = rt.Engine(big, 4, threads=1)  # nothing is sized by the episode count
    e.reset(seeds=[big.base_seed + 10**9 - 4 + i for i in range(4)])
    _, r, _, _ = e.step(np.zeros((4, e.act_dim), np.float32))
    assert np.isfinite(r).all()
    assert np.isfinite(list(big.sample(big.base_seed, 10**9 - 1).values())[0])
