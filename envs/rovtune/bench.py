"""``rovtune bench``: throughput of the native engine against the ways one would do without it.

One run measures *control steps per second* (control steps = vehicles x control periods
simulated) of:

* ``engine.run_gains``: the raw batch engine holding fixed gains to the end of the episode
  (``Engine(suite, N, autoreset="disabled").run_gains``), N = 1, 256, 4096, with ``--threads``
  workers and with one worker (``per_core``); this is also the fixed-gain evaluation
  throughput, reported in episodes/s (100 s episodes);
* ``engine.step_gains`` and ``engine.step``: one decision interval per call, absolute gain
  vectors or actions (``next_step`` autoreset, the mode of the vector environment);
* ``vector_env``: ``gymnasium.make_vec("rovtune/FuzzyPidTuning-v0", num_envs=N)`` with random
  actions (pre-drawn, so the random generator is not timed), N = 1, 256, 4096;
* ``numpy``: the vectorised NumPy loop of :mod:`rovtune.numpy_sim` (circles, fixed gains);
* ``sync_vector_env``: ``gymnasium.vector.SyncVectorEnv`` over the pure-Python
  :class:`rovtune.pure_env.PureFuzzyPidTuningEnv` (small N, short).

Ratios reported: ``vector_env / engine.step`` at N >= 256 (target >= 0.9: the Python layer
costs under 10 %) and ``engine per core / numpy`` (target >= 1000x), the latter both against
NumPy at the same batch size (N = 4096, like for like) and against NumPy at N = 1.

The engine runs the ``train`` suite restricted to circle paths (``--suite`` to change it) so that
it simulates the same kind of episodes as the NumPy baseline. For ``step`` measurements the
control steps are counted as N x decision_periods x calls, including the calls in which
``next_step`` autoreset resets an environment instead of simulating it (about 1 %), for the
engine and the vector environment alike.

Usage::

    rovtune bench                       # full run, prints a table
    rovtune bench --quick --out DIR     # tiny sizes (tests); writes DIR/bench.json
    python -m rovtune.bench --threads 2

``bench.json`` schema (``"schema": "rovtune-bench/1"``): ``results`` is a list of records
``{name, num_envs, threads, calls, control_steps, seconds, control_steps_per_s, episodes,
episodes_per_s}`` (``episodes*`` null where not applicable), ``ratios`` a dict of floats (null
when a measurement is missing), plus ``targets``, ``config`` and ``machine``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

SCHEMA = "rovtune-bench/1"
TARGETS = {"vector_env_over_engine_step": 0.9, "engine_per_core_over_numpy": 1000.0}
RESULT_KEYS = (
    "name", "num_envs", "threads", "calls", "control_steps", "seconds", "control_steps_per_s",
    "episodes", "episodes_per_s",
)  # fmt: skip

ENV_ID = "rovtune/FuzzyPidTuning-v0"


# --------------------------------------------------------------------------------- CLI glue
def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="tiny sizes and durations (for tests)")
    p.add_argument("--threads", type=int, default=None, help="engine worker threads (default: all cores)")
    p.add_argument("--out", type=Path, default=None, help="directory to write bench.json into")
    p.add_argument("--suite", default="train", help="builtin suite name or suite TOML (default: train)")
    p.add_argument(
        "--all-paths", action="store_true", help="keep the suite's path kinds (default: circles only, like numpy)"
    )
    p.add_argument("--min-time", type=float, default=None, help="seconds to repeat each measurement for")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``bench`` sub-command to an ``argparse`` sub-parsers object."""
    p = subparsers.add_parser(
        "bench",
        help="measure simulator throughput (engine, VectorEnv, numpy, pure Python)",
        description=__doc__.split("\n\n")[0],
    )
    _add_arguments(p)
    p.set_defaults(func=run)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="rovtune bench", description=__doc__.split("\n\n")[0])
    _add_arguments(parser)
    return run(parser.parse_args(argv))


# --------------------------------------------------------------------------------- helpers
def _repeat(fn: Callable[[], int], min_time: float, max_reps: int = 1_000_000) -> tuple[int, int, float]:
    """Call ``fn`` (returns control steps done) until ``min_time`` s elapsed (at least once)."""
    reps = 0
    steps = 0
    t0 = time.perf_counter()
    while True:
        steps += fn()
        reps += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= min_time or reps >= max_reps:
            return reps, steps, elapsed


def _record(name, num_envs, threads, calls, control_steps, seconds, episodes=None) -> dict[str, Any]:
    seconds = max(float(seconds), 1e-12)
    return dict(
        name=name,
        num_envs=int(num_envs),
        threads=None if threads is None else int(threads),
        calls=int(calls),
        control_steps=int(control_steps),
        seconds=seconds,
        control_steps_per_s=control_steps / seconds,
        episodes=None if episodes is None else int(episodes),
        episodes_per_s=None if episodes is None else episodes / seconds,
    )


def _find(results, name, num_envs, threads="any"):
    for r in results:
        if r["name"] == name and r["num_envs"] == num_envs and (threads == "any" or r["threads"] == threads):
            return r
    return None


def _ratio(a, b):
    if a is None or b is None or b["control_steps_per_s"] <= 0:
        return None
    return a["control_steps_per_s"] / b["control_steps_per_s"]


# --------------------------------------------------------------------------------- benchmarks
def bench_run_gains(rovtune, suite, n, threads, min_time):
    """Fixed-gain evaluation: reset N envs, run every episode to its end."""
    eng = rovtune.Engine(suite, n, threads=threads, autoreset="disabled")
    gains = np.ascontiguousarray(np.tile(rovtune.paper_gains(), (n, 1)))
    period = suite.control_period
    seeds = np.arange(n, dtype=np.uint64)
    eng.reset(seeds=seeds)
    eng.run_gains(gains)  # warm-up (thread pool, caches)

    def once():
        eng.reset(seeds=seeds)
        eng.run_gains(gains)
        dur = eng.episode_metrics().get("duration")
        if dur is None:
            return n * round(suite.duration / period)
        return int(round(float(np.sum(dur)) / period))

    reps, steps, secs = _repeat(once, min_time)
    actual_threads = eng.threads
    eng.close()
    return _record("engine.run_gains", n, actual_threads, reps, steps, secs, episodes=reps * n)


def bench_engine_step(rovtune, suite, n, threads, n_calls, use_gains):
    eng = rovtune.Engine(suite, n, threads=threads)
    eng.reset(seeds=np.arange(n, dtype=np.uint64))
    dp = eng.decision_periods
    if use_gains:
        arg = np.ascontiguousarray(np.tile(rovtune.paper_gains(), (n, 1)))
        fn = eng.step_gains
        pool = [arg]
    else:
        rng = np.random.default_rng(0)
        pool = [rng.uniform(-1.0, 1.0, (n, eng.act_dim)).astype(np.float32) for _ in range(8)]
        fn = eng.step
    fn(pool[0])  # warm-up
    t0 = time.perf_counter()
    for i in range(n_calls):
        fn(pool[i % len(pool)])
    secs = time.perf_counter() - t0
    actual_threads = eng.threads
    eng.close()
    name = "engine.step_gains" if use_gains else "engine.step"
    return _record(name, n, actual_threads, n_calls, n * dp * n_calls, secs)


def bench_vector_env(gymnasium, suite, n, threads, n_calls):
    envs = gymnasium.make_vec(ENV_ID, num_envs=n, suite=suite, threads=threads)
    try:
        envs.reset(seed=0)
        rng = np.random.default_rng(0)
        act_dim = envs.single_action_space.shape[0]
        pool = [rng.uniform(-1.0, 1.0, (n, act_dim)).astype(np.float32) for _ in range(8)]
        envs.step(pool[0])  # warm-up
        t0 = time.perf_counter()
        for i in range(n_calls):
            envs.step(pool[i % len(pool)])
        secs = time.perf_counter() - t0
        dp = getattr(getattr(envs, "engine", None), "decision_periods", 10)
        actual = getattr(getattr(envs, "engine", None), "threads", threads)
    finally:
        envs.close()
    return _record("vector_env", n, actual, n_calls, n * dp * n_calls, secs)


def bench_numpy(numpy_sim, n, duration, min_time):
    rng = np.random.default_rng(0)
    deg = np.pi / 180.0
    kw = dict(
        radius=rng.uniform(15.0, 40.0, n), direction=rng.choice([-1.0, 1.0], n),
        u_cmd=rng.uniform(1.0, 2.0, n), along_offset=0.0, lateral_offset=rng.uniform(-10.0, 10.0, n),
        heading_error=rng.uniform(-45.0, 45.0, n) * deg, paper_force=rng.uniform(0.0, 1.5, n),
        current_speed=rng.uniform(0.0, 0.5, n), current_direction=rng.uniform(-np.pi, np.pi, n),
        paper_mode=False,
    )  # fmt: skip

    def once():
        return numpy_sim.simulate(n, duration=duration, **kw)["control_steps"]

    reps, steps, secs = _repeat(once, min_time)
    return _record("numpy", n, 1, reps, steps, secs)


def bench_sync_vector_env(gymnasium, pure_env, n, n_calls):
    envs = gymnasium.vector.SyncVectorEnv([pure_env.PureFuzzyPidTuningEnv for _ in range(n)])
    try:
        envs.reset(seed=0)
        rng = np.random.default_rng(0)
        pool = [rng.uniform(-1.0, 1.0, (n, 4)).astype(np.float32) for _ in range(8)]
        t0 = time.perf_counter()
        for i in range(n_calls):
            envs.step(pool[i % len(pool)])
        secs = time.perf_counter() - t0
    finally:
        envs.close()
    return _record("sync_vector_env", n, 1, n_calls, n * 10 * n_calls, secs)


# --------------------------------------------------------------------------------- reporting
def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:.1f} k"
    return f"{x:.2f}"


def print_report(report: dict[str, Any], file=None) -> None:
    file = file or sys.stdout
    header = ("benchmark", "N", "threads", "control steps/s", "episodes/s", "seconds")
    rows = [
        (r["name"], str(r["num_envs"]), "-" if r["threads"] is None else str(r["threads"]),
         _fmt(r["control_steps_per_s"]), _fmt(r["episodes_per_s"]), f"{r['seconds']:.3f}")
        for r in report["results"]
    ]  # fmt: skip
    ratio_rows = [
        (k, "-" if v is None else f"{v:.3g}", str(report["targets"].get(k.split("@")[0], "")))
        for k, v in report["ratios"].items()
    ]
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # plain text
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
        print("  ".join(h.ljust(w) for h, w in zip(header, widths)), file=file)
        for r in rows:
            print("  ".join(c.ljust(w) for c, w in zip(r, widths)), file=file)
        print(file=file)
        for k, v, t in ratio_rows:
            print(f"{k}: {v}" + (f"  (target >= {t})" if t else ""), file=file)
        return
    console = Console(file=file)
    table = Table(title=f"rovtune bench ({'quick' if report['config']['quick'] else 'full'})")
    for h in header:
        table.add_column(h, justify="left" if h == "benchmark" else "right")
    for r in rows:
        table.add_row(*r)
    console.print(table)
    rt = Table(title="ratios")
    for h in ("ratio", "value", "target >="):
        rt.add_column(h, justify="left" if h == "ratio" else "right")
    for r in ratio_rows:
        rt.add_row(*r)
    console.print(rt)


# --------------------------------------------------------------------------------- run
def run(args: argparse.Namespace) -> int:
    """Run the benchmark described by ``args`` (see :func:`add_parser`); returns 0."""
    import gymnasium

    import rovtune
    from rovtune import numpy_sim, pure_env

    quick = bool(getattr(args, "quick", False))
    threads = getattr(args, "threads", None)
    min_time = getattr(args, "min_time", None)
    if min_time is None:
        min_time = 0.0 if quick else 1.0
    suite_arg = getattr(args, "suite", "train")
    suite = (
        rovtune.Suite.builtin(suite_arg) if suite_arg in rovtune.builtin_suites() else rovtune.Suite.load(suite_arg)
    )
    overrides: dict[str, Any] = {}
    if not getattr(args, "all_paths", False):
        overrides["path.kinds"] = ["circle"]
    if quick:
        overrides["duration"] = 2.0
    if overrides:
        suite = suite.with_overrides(overrides)

    sizes = (1, 8) if quick else (1, 256, 4096)
    big = sizes[-1]
    step_calls = {1: 3, 8: 3} if quick else {1: 2000, 256: 200, 4096: 30}
    np_durations = {1: 1.0, 8: 1.0} if quick else {1: 20.0, 256: 10.0, 4096: 3.0}
    sync_n, sync_calls = (2, 2) if quick else (8, 20)

    cases: list[tuple[str, Callable[[], dict[str, Any]]]] = []
    for n in sizes:
        cases.append((f"engine.run_gains N={n}", lambda n=n: bench_run_gains(rovtune, suite, n, threads, min_time)))
    for n in sorted({sizes[0], big}):
        cases.append((f"engine.run_gains N={n} 1 thread", lambda n=n: bench_run_gains(rovtune, suite, n, 1, min_time)))
    for n in sizes:
        c = step_calls[n]
        cases.append((f"engine.step_gains N={n}", lambda n=n, c=c: bench_engine_step(rovtune, suite, n, threads, c, True)))
        cases.append((f"engine.step N={n}", lambda n=n, c=c: bench_engine_step(rovtune, suite, n, threads, c, False)))
        cases.append((f"vector_env N={n}", lambda n=n, c=c: bench_vector_env(gymnasium, suite, n, threads, c)))
    for n in sizes:
        d = np_durations[n]
        cases.append((f"numpy N={n}", lambda n=n, d=d: bench_numpy(numpy_sim, n, d, min_time)))
    cases.append((f"sync_vector_env N={sync_n}", lambda: bench_sync_vector_env(gymnasium, pure_env, sync_n, sync_calls)))

    progress = not (quick or getattr(args, "no_progress", False)) and sys.stderr.isatty()
    results = []
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        tqdm = None
    it = tqdm(cases, desc="bench", unit="case", leave=False) if (tqdm and progress) else cases
    for label, fn in it:
        if tqdm and progress:
            it.set_postfix_str(label)
        results.append(fn())

    ratios: dict[str, float | None] = {}
    for n in sizes:
        if n >= 256 or (quick and n == big):
            ratios[f"vector_env_over_engine_step@{n}"] = _ratio(_find(results, "vector_env", n), _find(results, "engine.step", n))
    per_core = _find(results, "engine.run_gains", big, threads=1)
    ratios[f"engine_per_core_over_numpy@{big}"] = _ratio(per_core, _find(results, "numpy", big))
    ratios[f"engine_per_core_over_numpy_n1@{big}"] = _ratio(per_core, _find(results, "numpy", 1))
    ratios["engine_per_core_over_sync_vector_env"] = _ratio(per_core, _find(results, "sync_vector_env", sync_n))
    best_threads = _find(results, "engine.run_gains", big, threads=_find(results, "engine.run_gains", big)["threads"])
    ratios[f"engine_parallel_speedup@{big}"] = _ratio(best_threads, per_core)

    report = dict(
        schema=SCHEMA,
        rovtune_version=getattr(rovtune, "__version__", None),
        config=dict(
            quick=quick,
            threads=threads,
            suite=suite.name,
            overrides=overrides,
            sizes=list(sizes),
            min_time=min_time,
            control_period=suite.control_period,
            episode_duration=suite.duration,
        ),
        machine=dict(
            cpu_count=os.cpu_count(),
            platform=platform.platform(),
            python=platform.python_version(),
            numpy=np.__version__,
            gymnasium=gymnasium.__version__,
        ),
        results=results,
        ratios=ratios,
        targets=dict(TARGETS),
    )
    print_report(report)
    out = getattr(args, "out", None)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "bench.json", "w") as f:
            json.dump(report, f, indent=2, allow_nan=False)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
