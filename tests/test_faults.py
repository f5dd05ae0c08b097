"""Fault handling of rovtune and bad input everywhere, Python side.

(a) A vehicle that leaves its corridor or whose state turns non-finite is terminated with the
    reason in ``Engine.info()["end_reason"]`` (a name of :data:`rovtune.END_REASONS`; the
    Gymnasium env's ``info["end_reason"]``); every other environment of the batch stays
    bit-identical to a run without the fault; no NaN reaches an observation or a reward.
    Faults are injected into one environment of a batch by resetting only that environment
    (``reset(mask=...)``) after ``set_suite`` with a faulty suite: a tiny ``corridor``, or a
    valid vehicle file with destabilising coefficients (``Y_v = N_r = +1e9``, within the 1e9
    limit) and a huge corridor so that the state overflows before it can leave the corridor.
    Extreme but valid gains reach the non-finite path too (``Kp = Gu = 1e200, lambda = 0``:
    ``Kp Gu`` overflows to inf and multiplies a fuzzy output of exactly 0).
(b) Fork safety: an Engine with ``threads=2`` that has stepped, used in a child created with
    multiprocessing's ``fork`` start method, finishes (timeout, then kill: fail), warns once
    with a RuntimeWarning and gives the parent's results; stable-baselines3's
    ``SubprocVecEnv(start_method="fork")`` over the Gymnasium env works.
(c) Two Python threads stepping one Engine (or one Gymnasium env): each call succeeds or
    raises RuntimeError (PyO3's "Already borrowed"); the final state equals the same number of
    sequential steps.
(d) ``close()`` twice is safe; state-changing calls after it raise StateError.
(e) The ``rovtune`` CLI: bad arguments to every subcommand exit with code 2 and a one-line
    message naming the argument, no traceback (the commands run concurrently, once).

Bugs these tests found are ``xfail(strict=True)`` with the reproduction in the reason.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import gymnasium as gym
import numpy as np
import pytest

import rovtune as rt

ENV_ID = "rovtune/FuzzyPidTuning-v0"
BASE = rt.Suite.builtin("train")
PAPER = np.asarray(rt.paper_gains(), dtype=np.float64)
N = 6
FAULTY = 2  # the env that gets the fault
SEEDS = np.arange(100, 100 + N, dtype=np.uint64)
FORK_WARNING = "the process forked"


def state_bytes(engine: rt.Engine) -> bytes:
    return engine.__reduce__()[1][3]


def rows(a, keep) -> bytes:
    return np.ascontiguousarray(np.asarray(a)[keep]).tobytes()


def snapshot(e: rt.Engine, keep) -> dict[str, bytes]:
    """Everything the engine reports about the envs in ``keep``, as bytes."""
    out = {}
    for group in ("state", "info", "running_metrics", "episode_metrics", "scenarios"):
        for k, v in getattr(e, group)().items():
            out[f"{group}.{k}"] = rows(v, keep)
    out["observe"] = rows(e.observe(), keep)
    out["gains"] = rows(e.gains(), keep)
    return out


def assert_same_rows(a: rt.Engine, b: rt.Engine, keep) -> None:
    sa, sb = snapshot(a, keep), snapshot(b, keep)
    differ = [k for k in sa if sa[k] != sb[k]]
    assert not differ, f"healthy envs differ from the fault-free run in {differ}"


@pytest.fixture(scope="module")
def blowup_vehicle(tmp_path_factory) -> str:
    """A valid vehicle file (every check passes) whose sway and yaw damping destabilise it."""
    text = rt.Vehicle.builtin("remus100").to_toml()
    text = text.replace("Y_v = 0.0", "Y_v = 1e9").replace("N_r = 0.0", "N_r = 1e9")
    path = tmp_path_factory.mktemp("veh") / "blowup.toml"
    path.write_text(text)
    rt.Vehicle.load(str(path))  # accepted
    return str(path)


def faulty_pair(fault: rt.Suite, autoreset: str, threads: int = 2) -> tuple[rt.Engine, rt.Engine]:
    """Two engines with the same episodes, except env FAULTY of the first uses ``fault``."""
    a = rt.Engine(BASE, N, threads=threads, autoreset=autoreset)
    b = rt.Engine(BASE, N, threads=threads, autoreset=autoreset)
    a.reset(seeds=SEEDS)
    b.reset(seeds=SEEDS)
    only = np.zeros(N, bool)
    only[FAULTY] = True
    a.set_suite(fault)
    a.reset(seeds=SEEDS, mask=only)
    a.set_suite(BASE)
    b.reset(seeds=SEEDS, mask=only)
    return a, b


def run_fault(a: rt.Engine, b: rt.Engine, reason: str, autoreset: str, steps: int = 6) -> None:
    keep = np.arange(N) != FAULTY
    rng = np.random.default_rng(0)
    ended = False
    for k in range(steps):
        act = rng.uniform(-1, 1, (N, a.act_dim)).astype(np.float32)
        oa, ra, ta, ua = a.step(act)
        ob, rb, tb, ub = b.step(act)
        for x in (oa, ra, a.final_obs()):
            assert not np.isnan(x).any(), f"NaN reached the outputs at step {k}"
        assert np.isfinite(oa).all() and np.isfinite(ra).all()
        for x, y in ((oa, ob), (ra, rb), (ta, tb), (ua, ub)):
            assert rows(x, keep) == rows(y, keep)
        if autoreset == "same_step":
            assert np.isfinite(a.final_obs()).all()
        assert_same_rows(a, b, keep)
        if k == 0:
            assert ta[FAULTY] and not ua[FAULTY], "the faulty env was not terminated"
            assert a.episode_metrics()["diverged"][FAULTY] == 1.0
            if autoreset != "same_step":  # same_step: a new episode already started
                assert rt.END_REASONS[a.info()["end_reason"][FAULTY]] == reason
                assert a.done()[FAULTY]
            ended = True
    assert ended
    m = a.episode_metrics()
    assert all(np.isfinite(m[k][FAULTY]) for k in ("iae_cross_track", "rms_cross_track", "duration", "diverged"))


# --------------------------------------------------------------------------- (a) faults
@pytest.mark.parametrize("autoreset", ["disabled", "next_step", "same_step"])
def test_corridor_exit_terminates_one_env_only(autoreset):
    a, b = faulty_pair(BASE.with_overrides({"corridor": 0.05}), autoreset)
    run_fault(a, b, "corridor", autoreset)


@pytest.mark.parametrize("autoreset", ["disabled", "next_step", "same_step"])
def test_diverging_vehicle_terminates_one_env_only(autoreset, blowup_vehicle):
    # an exploding state ends as non_finite (its speeds pass kernel::EXPLODING_SPEED long
    # before it could leave the 1e6 m corridor), never as an ordinary corridor exit
    fault = BASE.with_overrides({"vehicle": blowup_vehicle, "corridor": 1e6})
    a, b = faulty_pair(fault, autoreset)
    run_fault(a, b, "non_finite", autoreset)
    if autoreset == "disabled":  # the last reported state is the last finite one
        assert all(np.isfinite(v[FAULTY]) for v in a.state().values())


def test_tiny_corridor_for_a_whole_engine():
    e = rt.Engine(BASE.with_overrides({"corridor": 1e-3}), 4, threads=2, autoreset="disabled")
    e.reset(seeds=SEEDS[:4])
    obs, rew, term, trunc = e.step(np.zeros((4, 4), np.float32))
    assert term.all() and not trunc.any()
    assert [rt.END_REASONS[c] for c in e.info()["end_reason"]] == ["corridor"] * 4
    assert np.isfinite(obs).all() and np.isfinite(rew).all()
    again = e.step(np.zeros((4, 4), np.float32))  # finished envs stay finished, unchanged
    assert np.array_equal(again[0], obs) and (again[1] == 0).all() and again[2].all()


def extreme_gains() -> np.ndarray:
    g = np.tile(PAPER, (N, 1))
    names = list(rt.GAIN_NAMES)
    g[FAULTY, names.index("Kp")] = 1e200
    g[FAULTY, names.index("Gu")] = 1e200
    g[FAULTY, names.index("lambda")] = 0.0
    return g


def test_extreme_valid_gains_terminate_one_env_as_non_finite():
    a = rt.Engine(BASE, N, threads=2, autoreset="disabled")
    b = rt.Engine(BASE, N, threads=2, autoreset="disabled")
    a.reset(seeds=SEEDS)
    b.reset(seeds=SEEDS)
    keep = np.arange(N) != FAULTY
    ga, gb = extreme_gains(), np.tile(PAPER, (N, 1))
    oa, ra, ta, _ = a.step_gains(ga)
    ob, rb, tb, _ = b.step_gains(gb)
    assert ta[FAULTY] and rt.END_REASONS[a.info()["end_reason"][FAULTY]] == "non_finite"
    assert np.isfinite(oa).all()
    assert rows(oa, keep) == rows(ob, keep) and rows(ra, keep) == rows(rb, keep)
    for _ in range(3):
        oa, _, _, _ = a.step_gains(ga)
        b.step_gains(gb)
        assert np.isfinite(oa).all()
    assert_same_rows(a, b, keep)


def test_reward_and_metrics_are_finite_when_gains_make_the_state_non_finite():
    e = rt.Engine(BASE, N, threads=1, autoreset="disabled")
    e.reset(seeds=SEEDS)
    _, reward, term, _ = e.step_gains(extreme_gains())
    assert term[FAULTY]
    m = e.episode_metrics()
    bad = [k for k in m if k != "converge_time" and not np.isfinite(m[k][FAULTY])]
    assert np.isfinite(reward).all() and not bad, (reward, bad)


@pytest.mark.parametrize("case", ["X_vr=1e9", "corridor=1e6"])
def test_reward_is_finite_when_a_vehicle_diverges(case, blowup_vehicle, tmp_path):
    if case == "X_vr=1e9":  # the other case: the largest corridor accepted (1e6 m)
        p = tmp_path / "xvr.toml"
        p.write_text(rt.Vehicle.builtin("remus100").to_toml().replace("X_vr = 35.5", "X_vr = 1e9"))
        suite = BASE.with_overrides({"vehicle": str(p)})
    else:
        suite = BASE.with_overrides({"vehicle": blowup_vehicle, "corridor": 1e6})
    e = rt.Engine(suite, 2, threads=1, autoreset="disabled")
    e.reset(seeds=np.arange(2, dtype=np.uint64))
    _, reward, term, _ = e.step(np.zeros((2, 4), np.float32))
    assert term.all()
    assert np.isfinite(reward).all(), reward


def test_same_step_autoreset_keeps_the_end_reason():
    """RovtuneVecEnv (same-step autoreset) reports why the episode that just ended ended."""
    from rovtune.sb3 import RovtuneVecEnv

    venv = RovtuneVecEnv(BASE.with_overrides({"corridor": 0.05}), num_envs=2, threads=1, seed=0)
    try:
        venv.reset()
        _, _, dones, infos = venv.step(np.zeros((2, 4), np.float32))
        assert dones.all()
        assert [i["end_reason"] for i in infos] == ["corridor", "corridor"]
    finally:
        venv.close()


@pytest.mark.parametrize("fault, reason", [("corridor", "corridor"), ("vehicle", "non_finite")])
def test_gymnasium_env_reports_the_end_reason(fault, reason, blowup_vehicle):
    scenario = {"corridor": 0.05} if fault == "corridor" else {"vehicle": blowup_vehicle, "corridor": 1e6}
    env = gym.make(ENV_ID)
    try:
        env.reset(seed=3, options={"scenario": scenario})
        obs, reward, term, trunc, info = env.step(np.zeros(4, np.float32))
        assert term and not trunc
        assert info["end_reason"] == reason
        assert info["metrics"]["diverged"] == 1.0
        assert np.isfinite(obs).all() and np.isfinite(reward)
        with pytest.raises(rt.StateError):  # a finished episode needs reset()
            env.unwrapped.step(np.zeros(4, np.float32))
        obs, _ = env.reset(seed=3)  # back to the base suite: a normal episode
        assert not env.step(np.zeros(4, np.float32))[2]
    finally:
        env.close()


# --------------------------------------------------------------------------- (b) fork
def _child_steps(eng, actions, q):
    """Runs in the forked child: every kind of call, warnings recorded (not raised)."""
    import warnings

    try:
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            out = [eng.step(a) for a in actions]
            out.append(eng.step_gains(np.tile(PAPER, (eng.num_envs, 1))))
            out.append((eng.reset(mask=np.arange(eng.num_envs) % 2 == 0),))
            out.append(eng.step(actions[0]))
            fresh = rt.Engine(BASE, 8, threads=2)  # created after the fork: threads work
            fresh.reset()
            fresh.step(np.zeros((8, 4), np.float32))
        q.put({
            "out": [tuple(np.asarray(x) for x in o) for o in out],
            "warnings": [(w.category.__name__, str(w.message)) for w in rec],
            "forked": eng.forked, "threads": eng.threads,
            "fresh": (fresh.forked, fresh.threads),
        })
    except BaseException as exc:  # report, do not hang the parent
        q.put({"error": f"{type(exc).__name__}: {exc}"})


def _parent_steps(eng, actions):
    out = [eng.step(a) for a in actions]
    out.append(eng.step_gains(np.tile(PAPER, (eng.num_envs, 1))))
    out.append((eng.reset(mask=np.arange(eng.num_envs) % 2 == 0),))
    out.append(eng.step(actions[0]))
    return [tuple(np.asarray(x) for x in o) for o in out]


@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded, use of fork:DeprecationWarning")
def test_engine_with_threads_survives_fork():
    n = 64
    eng = rt.Engine(BASE, n, threads=2)
    eng.reset(seeds=np.arange(n, dtype=np.uint64))
    rng = np.random.default_rng(1)
    actions = [rng.uniform(-1, 1, (n, 4)).astype(np.float32) for _ in range(4)]
    eng.step(actions[0])  # the thread pool has run
    assert eng.threads == 2 and not eng.forked
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child_steps, args=(eng, actions[1:], q), daemon=True)
    p.start()
    try:
        got = q.get(timeout=120)
    except queue.Empty:
        p.kill()
        p.join(10)
        pytest.fail("the forked child did not finish its steps within 120 s (deadlock?)")
    p.join(30)
    if p.is_alive():
        p.kill()
        pytest.fail("the forked child did not exit")
    assert "error" not in got, got.get("error")
    assert p.exitcode == 0
    forks = [w for w in got["warnings"] if w[0] == "RuntimeWarning" and FORK_WARNING in w[1]]
    assert len(forks) == 1, got["warnings"]
    assert len(got["warnings"]) == 1, got["warnings"]
    assert got["forked"] and got["threads"] == 1
    assert got["fresh"] == (False, 2)
    want = _parent_steps(eng, actions[1:])  # the parent's engine did not move meanwhile
    assert len(want) == len(got["out"])
    for w, g in zip(want, got["out"]):
        assert all(np.asarray(x).tobytes() == np.asarray(y).tobytes() for x, y in zip(w, g))
    assert eng.threads == 2 and not eng.forked


@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded, use of fork:DeprecationWarning")
def test_sb3_subproc_vec_env_with_fork():
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    parent = rt.Engine(BASE, 32, threads=2)  # a live thread pool in the parent, as in training
    parent.reset()
    parent.step(np.zeros((32, 4), np.float32))
    fns = [lambda: gym.make(ENV_ID) for _ in range(2)]
    acts = np.random.default_rng(2).uniform(-1, 1, (5, 2, 4)).astype(np.float32)
    result: dict = {}

    def work():
        venv = SubprocVecEnv(fns, start_method="fork")
        result["venv"] = venv
        venv.seed(7)
        out = [venv.reset()]
        for a in acts:
            obs, rew, done, _ = venv.step(a)
            out += [obs, rew, done]
        venv.close()
        result["out"] = out

    t = threading.Thread(target=work, daemon=True)
    t.start()
    t.join(180)
    if t.is_alive():
        for proc in getattr(result.get("venv"), "processes", []):
            proc.kill()
        pytest.fail("SubprocVecEnv(start_method='fork') hung")
    assert "out" in result
    ref = DummyVecEnv(fns)
    ref.seed(7)
    want = [ref.reset()]
    for a in acts:
        obs, rew, done, _ = ref.step(a)
        want += [obs, rew, done]
    ref.close()
    for x, y in zip(result["out"], want):
        assert np.array_equal(x, y)
    assert all(np.isfinite(x).all() for x in result["out"])


# --------------------------------------------------------------------------- (c) threads
def _hammer(fns, calls):
    """Run each fn ``calls`` times in its own thread, all at once; per-thread successes."""
    start = threading.Barrier(len(fns))
    ok = [0] * len(fns)
    errors: list[BaseException] = []

    def run(i):
        start.wait()
        for _ in range(calls):
            try:
                fns[i]()
                ok[i] += 1
            except RuntimeError as exc:
                if "borrow" not in str(exc).lower():
                    errors.append(exc)
            except BaseException as exc:
                errors.append(exc)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(fns))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not any(t.is_alive() for t in threads), "a thread hung"
    assert not errors, f"unexpected errors: {errors[:3]}"
    return ok


def test_two_threads_stepping_one_engine():
    n = 128
    e = rt.Engine(BASE, n, threads=2)
    e.reset(seeds=np.arange(n, dtype=np.uint64))
    a = np.full((n, 4), 0.3, np.float32)
    ok = _hammer([lambda: e.step(a), lambda: e.step(a), lambda: (e.state(), e.observe(), e.info())], 40)
    steps = ok[0] + ok[1]
    assert steps >= 1
    ref = rt.Engine(BASE, n, threads=1)
    ref.reset(seeds=np.arange(n, dtype=np.uint64))
    for _ in range(steps):
        ref.step(a)
    assert state_bytes(e) == state_bytes(ref)
    assert np.array_equal(e.observe(), ref.observe())


def test_two_threads_stepping_one_gymnasium_env():
    env = gym.make(ENV_ID)
    env.reset(seed=5)
    a = np.full(4, -0.2, np.float32)
    ok = _hammer([lambda: env.step(a), lambda: env.step(a)], 30)
    ref = gym.make(ENV_ID)
    ref.reset(seed=5)
    for _ in range(sum(ok)):
        ref.step(a)
    assert state_bytes(env.unwrapped.engine) == state_bytes(ref.unwrapped.engine)
    env.close()
    ref.close()


# --------------------------------------------------------------------------- (d) close
def test_close_twice_and_calls_after_close():
    e = rt.Engine(BASE, 4, threads=2)
    e.reset()
    e.step(np.zeros((4, 4), np.float32))
    before = state_bytes(e)
    e.close()
    e.close()
    mutating = {
        "reset": lambda: e.reset(),
        "reset_seeds": lambda: e.reset(seeds=np.arange(4, dtype=np.uint64)),
        "step": lambda: e.step(np.zeros((4, 4), np.float32)),
        "step_gains": lambda: e.step_gains(np.tile(PAPER, (4, 1))),
        "run_gains": lambda: e.run_gains(np.tile(PAPER, (4, 1))),
        "set_suite": lambda: e.set_suite(BASE),
    }
    for name, call in mutating.items():
        with pytest.raises(rt.StateError, match="closed"):
            call()
    assert state_bytes(e) == before
    # reads of the final state are not refused (documented in docs/errors.md); they must not crash
    for read in (e.observe, e.state, e.info, e.done, e.episode_metrics, e.scenarios, e.gains):
        try:
            read()
        except rt.StateError:
            pass
    assert e.threads == 1


def test_envs_close_twice_and_calls_after_close():
    from rovtune.sb3 import RovtuneVecEnv

    single = gym.make(ENV_ID)
    vector = gym.make_vec(ENV_ID, num_envs=2)
    sb3 = RovtuneVecEnv(num_envs=2, threads=1)
    single.reset(seed=0)
    vector.reset(seed=0)
    sb3.reset()
    for env in (single, vector, sb3):
        env.close()
        env.close()
    with pytest.raises(rt.StateError):
        single.unwrapped.reset()
    with pytest.raises(rt.StateError):
        single.unwrapped.step(np.zeros(4, np.float32))
    with pytest.raises(rt.StateError):
        vector.reset()
    with pytest.raises(rt.StateError):
        vector.step(np.zeros((2, 4), np.float32))
    with pytest.raises(rt.StateError):
        sb3.reset()
    with pytest.raises(rt.StateError):
        sb3.step(np.zeros((2, 4), np.float32))


# --------------------------------------------------------------------------- (e) CLI
SUBCOMMANDS = ("reproduce", "evaluate", "compare", "tune", "train", "bench", "demo", "animate", "suite", "certify")
TRAIN_FAST = ["--eval-episodes", "1", "--no-progress", "--no-tensorboard"]

def _cases():
    """(id, argv with {tmp}/{o} placeholders, words one of which the error line must contain, xfail)."""
    c = []
    required = {
        "reproduce": ["--out", "{o}"],
        "evaluate": ["--suite", "test", "--policy", "paper", "--out", "{o}"],
        "compare": ["--suite", "test", "--policies", "paper,pid", "--out", "{o}"],
        "tune": ["--method", "cma", "--budget", "50", "--out", "{o}"],
        "train": ["--out", "{o}"],
        "bench": ["--quick", "--out", "{o}"],
        "demo": ["--out", "{o}"],
        "animate": ["--suite", "test", "--out", "{o}.gif"],
        "suite": ["show", "test"],
        "certify": ["paper", "--speeds", "1.5", "--radii", "24"],
    }
    for cmd in SUBCOMMANDS:
        c.append((f"{cmd}-unknown-option", [cmd, *required[cmd], "--bogus-option"], ["--bogus-option"], None))
    c += [
        ("tune-negative-budget", ["tune", "--method", "cma", "--budget", "-3", "--out", "{o}"], ["--budget"], None),
        ("demo-negative-tune-budget", ["demo", "--tune-budget", "-1", "--out", "{o}"], ["--tune-budget"], None),
        ("demo-negative-train-timesteps", ["demo", "--train-timesteps", "-5", "--out", "{o}"], ["--train-timesteps"], None),
        ("evaluate-negative-episodes", ["evaluate", "--suite", "test", "--policy", "paper", "--episodes", "-1",
                                        "--out", "{o}"], ["--episodes"], None),
        ("compare-negative-episodes", ["compare", "--suite", "test", "--policies", "paper,pid", "--episodes", "-1",
                                       "--out", "{o}"], ["--episodes"], None),
        ("train-negative-timesteps", ["train", "--timesteps", "-5", *TRAIN_FAST, "--out", "{o}"], ["--timesteps"], None),
        ("train-zero-timesteps", ["train", "--timesteps", "0", *TRAIN_FAST, "--out", "{o}"], ["--timesteps"], None),
        ("train-negative-eval-episodes", ["train", "--timesteps", "64", "--no-progress", "--no-tensorboard",
                                          "--eval-episodes", "-1", "--out", "{o}"], ["--eval-episodes"], None),
        ("train-negative-num-envs", ["train", "--num-envs", "-1", *TRAIN_FAST, "--out", "{o}"], ["--num-envs"], None),
        ("train-negative-seed", ["train", "--seed", "-1", *TRAIN_FAST, "--out", "{o}"], ["--seed"], None),
        ("tune-negative-validate", ["tune", "--method", "cma", "--budget", "50", "--validate", "-1", "--out", "{o}"],
         ["--validate"], None),
        ("tune-zero-sigma0", ["tune", "--method", "cma", "--budget", "50", "--sigma0", "0", "--out", "{o}"],
         ["--sigma0"], None),
        ("animate-negative-episode", ["animate", "--suite", "test", "--episode", "-1", "--out", "{o}.gif"],
         ["--episode"], None),
        ("animate-episode-out-of-range", ["animate", "--suite", "test", "--episode", "99999", "--out", "{o}.gif"],
         ["--episode"], None),
        ("animate-out-bad-suffix", ["animate", "--suite", "test", "--out", "{o}.txt"], ["--out"], None),
        ("bench-negative-min-time", ["bench", "--quick", "--min-time", "-1", "--out", "{o}"], ["min-time", "min_time"],
         None),
    ]
    suite_cmds = {
        "evaluate": ["evaluate", "--policy", "paper", "--out", "{o}"],
        "compare": ["compare", "--policies", "paper,pid", "--out", "{o}"],
        "tune": ["tune", "--method", "cma", "--budget", "50", "--out", "{o}"],
        "train": ["train", *TRAIN_FAST, "--timesteps", "64", "--out", "{o}"],
        "bench": ["bench", "--quick", "--out", "{o}"],
    }
    for cmd, argv in suite_cmds.items():
        c.append((f"{cmd}-missing-suite-file", [*argv, "--suite", "{tmp}/no_such_suite.toml"], ["no_such_suite.toml"], None))
        c.append((f"{cmd}-invalid-suite-file", [*argv, "--suite", "{tmp}/bad_range.toml"], ["episodes"], None))
    c += [
        ("evaluate-suite-unknown-field", [*suite_cmds["evaluate"], "--suite", "{tmp}/unknown_field.toml"], ["base_sed"], None),
        ("suite-check-invalid-file", ["suite", "check", "{tmp}/bad_range.toml"], ["episodes"], None),
        ("suite-check-unknown-field", ["suite", "check", "{tmp}/unknown_field.toml"], ["base_sed"], None),
        ("evaluate-suite-wrong-type", [*suite_cmds["evaluate"], "--suite", "{tmp}/bad_type.toml"], ["name"], None),
        ("evaluate-suite-syntax-error", [*suite_cmds["evaluate"], "--suite", "{tmp}/bad_syntax.toml"], ["bad_syntax.toml"],
         None),
        ("train-suite-syntax-error", [*suite_cmds["train"], "--suite", "{tmp}/bad_syntax.toml"], ["bad_syntax.toml"],
         None),
    ]
    for cmd, argv in [("reproduce", ["reproduce"]),
                      ("evaluate", ["evaluate", "--suite", "test", "--policy", "paper", "--episodes", "2"]),
                      ("compare", ["compare", "--suite", "test", "--policies", "paper,pid", "--episodes", "2"]),
                      ("tune", ["tune", "--method", "cma", "--budget", "50", "--episodes", "2"]),
                      ("train", ["train", *TRAIN_FAST, "--timesteps", "64"]),
                      ("demo", ["demo", "--quick"])]:
        c.append((f"{cmd}-out-not-a-directory", [*argv, "--out", "/dev/null/x"], ["--out"], None))
    c.append(("certify-out-not-a-directory", ["certify", "--speeds", "1.5", "--radii", "24", "--out", "/dev/null/x"],
              ["--out"], None))
    c.append(("bench-out-not-a-directory", ["bench", "--quick", "--out", "/dev/null/x"], ["--out"], None))
    c.append(("evaluate-out-is-a-file", ["evaluate", "--suite", "test", "--policy", "paper", "--episodes", "2",
                                         "--out", "{tmp}/bad_range.toml"], ["--out"], None))
    return c


CASES = _cases()


@pytest.fixture(scope="module")
def cli_results(tmp_path_factory):
    """Run every CLI case once, three at a time (most of the time is interpreter start-up)."""
    tmp = tmp_path_factory.mktemp("cli")
    text = rt.Suite.builtin("test").to_toml()
    (tmp / "bad_range.toml").write_text(text.replace("episodes = ", "episodes = -", 1))
    (tmp / "unknown_field.toml").write_text(text.replace("base_seed = ", "base_sed = ", 1))  # missing fields have defaults
    (tmp / "bad_type.toml").write_text(text.replace('name = "test"', "name = 3", 1))
    (tmp / "bad_syntax.toml").write_text('name = "unterminated\n')

    def run(case):
        cid, argv, _, _ = case
        out = tmp / "out" / cid
        args = [a.format(tmp=tmp, o=out) for a in argv]
        return cid, subprocess.run([sys.executable, "-m", "rovtune.cli", *args], capture_output=True, text=True,
                                   timeout=600, cwd=tmp)

    slow_first = sorted(CASES, key=lambda c: c[1][0] != "train")  # train imports torch: start those early
    with ThreadPoolExecutor(max_workers=3) as pool:
        return dict(pool.map(run, slow_first))


@pytest.mark.parametrize(
    "cid, words",
    [pytest.param(cid, words, id=cid, marks=[pytest.mark.xfail(strict=True, raises=AssertionError, reason=bug)] if bug else [])
     for cid, _, words, bug in CASES],
)
def test_cli_bad_arguments_exit_2_with_one_line(cid, words, cli_results):
    r = cli_results[cid]
    assert r.returncode == 2, (r.returncode, r.stderr[-800:])
    assert "Traceback" not in r.stderr, r.stderr[-800:]
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if "error:" in line]
    assert len(errors) == 1 and lines[-1] == errors[0], f"not a one-line error message:\n{r.stderr}"
    assert errors[0].startswith("rovtune"), errors[0]
    assert any(w in errors[0] for w in words), f"{errors[0]!r} names none of {words}"


def test_every_subcommand_is_covered():
    from rovtune import cli

    assert set(cli.COMMANDS) == set(SUBCOMMANDS)
