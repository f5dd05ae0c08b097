"""``rovtune bench``: throughput of the native engine against the ways one would do without it.

One run measures *control steps per second* (control steps = vehicles x control periods
simulated) of:

* ``engine.run_gains``: the raw batch engine holding fixed gains to the end of the episode
  (``Engine(suite, N, autoreset="disabled").run_gains``), N = 1, 256, 4096, with ``--threads``
  workers and with one worker (``per_core``), also reported in episodes/s;
* ``engine.step_gains`` and ``engine.step``: one decision interval per call, absolute gain
  vectors or actions (``next_step`` autoreset, the mode of the vector environment);
* ``vector_env``: ``gymnasium.make_vec("rovtune/FuzzyPidTuning-v0", num_envs=N)`` with random
  actions (pre-drawn, so the random generator is not timed), N = 1, 256, 4096; it and
  ``engine.step`` are timed in alternating rounds on the same actions, with a batch-evaluation
  pass (``engine.batch``: reset and ``run_gains`` at N) in each round
  (:func:`bench_step_pair`), so machine-speed drift cancels out of their ratios;
* ``numpy``: the vectorised NumPy loop ``simulate`` of ``benchmarks/numpy_sim.py`` (circles, fixed
  gains), N = 1, 256, 4096. At N = 1 it is the straightforward loop: one vehicle stepped with
  NumPy;
* ``numpy.per_vehicle``: ``simulate_per_vehicle`` of ``benchmarks/numpy_sim.py``, a Python loop over 8
  vehicles each simulated alone with NumPy (the same code at N = 1), to confirm that the
  per-vehicle cost of the straightforward loop is flat in the number of vehicles;
* ``sync_vector_env``: ``gymnasium.vector.SyncVectorEnv`` over the pure-Python
  ``PureFuzzyPidTuningEnv`` of ``benchmarks/pure_env.py`` (small N, short);
* ``harness.fixed``: the real evaluation harness, :func:`rovtune.harness.run_batch` with the
  ``paper`` policy (:func:`rovtune.policies.make_policy`) on every episode of the built-in
  ``test`` suite (100 s episodes; regardless of ``--suite``), in batches of
  :data:`rovtune.harness.DEFAULT_BATCH` episodes, with ``--threads`` workers; the timing
  includes building one engine per batch, the scenario and metric read-out and formatting the
  CSV lines (but no file writes). Episodes/s and control steps/s, the control steps counted as
  the control periods actually simulated (the episodes' ``duration`` column over the control
  period; episodes x duration / period if that column is missing, which the notes then say);
* ``harness.learned``: the same for the shipped learned policy
  ``sb3:ppo_fuzzy_tuner`` (the model shipped in the package data, found by name with
  :mod:`rovtune.zoo` from any directory), an online policy run in the harness's decision loop; model loading is not
  timed. Skipped, with the reason in ``skipped`` and null values, when stable-baselines3 is not
  importable, the folder is missing or the model cannot be loaded.

The NumPy and pure-Python baselines are not part of the installed package: they live in the
repository's ``benchmarks/`` folder (:data:`BASELINES_DIR`) and are loaded from there by file
path. Run from a clone (``make bench``) to measure them; without that folder (an installed
wheel) the ``numpy``, ``numpy.per_vehicle`` and ``sync_vector_env`` rows are listed in
``skipped`` with the reason and their ratios are null.

Ratios and targets (``ratios`` / ``targets`` in ``bench.json``, one table):

* ``engine_step_over_batch@N`` (N >= 256), target >= 0.75: ``engine.step`` at the default
  10-period decisions (random actions) against batch evaluation (``engine.batch``, timed in the
  same interleaved rounds): the median of the per-round ratios over at least fifteen rounds (one
  with ``--quick``), kept in ``rounds``.
* ``vector_env_over_engine_step@N`` (N >= 256), target >= 0.9: the Python layer costs < 10 %
  (the median of the same rounds' ratios).
* ``engine_step_copy_over_zero_copy@N`` (largest N, no target): ``engine.step`` with
  ``copy=True`` (outputs written into arrays allocated for the call) over ``copy=False`` (the
  engine's own buffers), the median of 30 alternating rounds of 6 calls on one engine
  (records ``engine.step.copy`` and ``engine.step.zero_copy``): what owning the outputs costs.
* ``engine_per_core_over_numpy@4096`` and ``vector_env_per_core_over_numpy@4096``, target
  >= 1000. The issue asks for the VectorEnv to be "at least 1000x faster per core than a
  straightforward pure-numpy implementation of the same loop". We read "straightforward" as a
  loop that steps the vehicles one at a time with NumPy: a vectorised-over-the-batch NumPy loop
  cannot be 1000x slower than any CPU code (the issue's own scale figures put vectorised NumPy
  at ~1.2 M steps/s). So the numerator is the engine's ``run_gains`` with one thread at
  N = 4096, respectively the VectorEnv's control steps/s at N = 4096 divided by its thread count,
  and the denominator is the *faster* of ``numpy`` at N = 1 and ``numpy.per_vehicle`` (control
  steps/s of one vehicle stepped with NumPy; taking the faster one keeps noise from flattering
  the ratio).
* ``engine_per_core_over_vectorised_numpy@4096`` and
  ``vector_env_per_core_over_vectorised_numpy@4096``, no target: the like-for-like comparison
  with the vectorised NumPy loop at the same batch size, always reported next to the headline.
  ``vectorised_numpy_over_per_vehicle_numpy@4096`` says how much of the headline ratio
  vectorising NumPy would win back, and ``numpy_per_vehicle_loop_over_n1@8`` (about 1) checks
  that the straightforward loop's per-vehicle cost is flat.
* ``harness_fixed_episodes_per_s``, target >= 5000, and ``harness_fixed_control_steps_per_s``,
  target >= 5 M (5,000 episodes of 100 s per second on 2 cores); the targets are meant
  for ``--threads 2`` (or the default, all cores, on a 2-core machine).
  ``harness_learned_episodes_per_s``: the learned policy's throughput, no target.
* ``engine_per_core_over_sync_vector_env``, ``engine_parallel_speedup@4096``: for information.

``targets_met`` says for each target whether it is met (null when the value is missing); on a
loaded machine every measured figure is a lower bound.

The engine runs the ``train`` suite restricted to circle paths (``--suite`` to change it) so that
it simulates the same kind of episodes as the NumPy baseline. For ``step`` measurements the
control steps are the periods the engine counts as simulated (``Engine.control_steps``; the
calls in which ``next_step`` autoreset resets an environment simulate none for it), for the
engine and the vector environment alike.

Usage::

    rovtune bench                       # full run, prints a table
    rovtune bench --quick --out DIR     # tiny sizes (tests); writes DIR/bench.json
    python -m rovtune.bench --threads 2

``bench.json`` schema (``"schema": "rovtune-bench/3"``): ``results`` is a list of records
``{name, num_envs, threads, calls, control_steps, seconds, control_steps_per_s, episodes,
episodes_per_s}`` (``episodes*`` null where not applicable; for ``harness.*`` records
``num_envs`` is the batch size and ``calls`` the number of ``run_batch`` calls), ``ratios`` a
dict of floats (null when a measurement is missing), ``targets`` (ratio name without the
``@N`` suffix -> minimum), ``targets_met``, ``skipped`` (measurement name -> reason), ``notes``
(list of strings, printed under the tables, after a line per ratio measured in rounds with the
quartiles of its rounds), ``rounds`` (ratio name -> its per-round values, whose median is the
ratio), ``config`` and ``machine``. Version 3 added ``rounds`` and took the
two step ratios as medians of rounds instead of pooled over them. Version 2 changed the
meaning of ``engine_per_core_over_numpy@N`` (version 1: against vectorised NumPy at the same
N, now ``engine_per_core_over_vectorised_numpy@N``) and added the ``harness.*`` records.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

import gymnasium

import rovtune
from rovtune import harness, policies, zoo
from rovtune.argtypes import non_negative_float, output_dir, positive_int

# Imported where used, on purpose: rich (the table) and tqdm (a progress bar); the baselines
# of benchmarks/ are loaded by file path (load_baseline).

SCHEMA = "rovtune-bench/3"
TARGETS = {
    "engine_step_over_batch": 0.75,
    "vector_env_over_engine_step": 0.9,
    "engine_per_core_over_numpy": 1000.0,
    "vector_env_per_core_over_numpy": 1000.0,
    "harness_fixed_episodes_per_s": 5000.0,
    "harness_fixed_control_steps_per_s": 5e6,
}
# Interleaved rounds of batch evaluation, engine.step and the VectorEnv at least (the ratios of
# the two are their per-round medians; bench_step_pair).
PAIR_ROUNDS = 15
# Alternating rounds of engine.step with copy=True and copy=False (bench_output_modes).
OUTPUT_MODE_ROUNDS = 30
RESULT_KEYS = (
    "name", "num_envs", "threads", "calls", "control_steps", "seconds", "control_steps_per_s",
    "episodes", "episodes_per_s",
)  # fmt: skip

ENV_ID = "rovtune/FuzzyPidTuning-v0"
#: Suite and policies of the ``harness.*`` measurements.
HARNESS_SUITE = "test"
HARNESS_FIXED_POLICY = "paper"
#: The shipped learned tuner of ``harness.learned`` (a name resolved by :mod:`rovtune.zoo`).
LEARNED_MODEL = zoo.DEFAULT_MODEL
#: The repository folder of the NumPy and pure-Python baselines (not shipped in the wheel).
BASELINES_DIR = Path(__file__).resolve().parents[2] / "benchmarks"
#: What ``--help`` says about them.
BASELINES_HELP = (
    "The numpy and pure-Python baselines (numpy, numpy.per_vehicle, sync_vector_env and\n"
    "their ratios, e.g. the 1000x target) are loaded from the repository's benchmarks/\n"
    "folder; run from a clone (make bench). Without it (an installed wheel) they are\n"
    "skipped, with the reason in bench.json's 'skipped'."
)
#: ``--help`` text: the first paragraph of the module docstring (plain text) and the above.
_DESCRIPTION = (__doc__ or "").split("\n\n")[0].replace("``", "") + "\n\n" + BASELINES_HELP
#: Records that need a baseline module of :data:`BASELINES_DIR`.
BASELINE_RECORDS = {"numpy_sim": ("numpy", "numpy.per_vehicle"), "pure_env": ("sync_vector_env",)}
#: Vehicles of the ``numpy.per_vehicle`` loop (full run, quick run).
PER_VEHICLE_N = (8, 2)

INTERPRETATION = (
    "1000x target: engine_per_core_over_numpy and vector_env_per_core_over_numpy compare "
    "the engine (1 thread) and the VectorEnv (control steps/s / threads) at N={big} with the "
    "straightforward NumPy loop that steps one vehicle at a time (faster of numpy N=1 and "
    "numpy.per_vehicle N={k}); a loop vectorised over the batch is reported without a target as "
    "*_over_vectorised_numpy@{big}."
)


# --------------------------------------------------------------------------------- CLI glue
def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="tiny sizes and durations (for tests)")
    p.add_argument("--threads", type=positive_int, default=None, help="engine worker threads (default: all cores)")
    p.add_argument("--out", type=output_dir, default=None, help="directory to write bench.json into")
    p.add_argument("--suite", default="train", help="builtin suite name or suite TOML (default: train)")
    p.add_argument(
        "--all-paths", action="store_true", help="keep the suite's path kinds (default: circles only, like numpy)"
    )
    p.add_argument(
        "--min-time", type=non_negative_float, default=None, metavar="SECONDS",
        help="seconds to repeat each measurement for (>= 0; default 1, 0 with --quick)",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``bench`` sub-command to an ``argparse`` sub-parsers object."""
    p = subparsers.add_parser(
        "bench",
        help="measure simulator throughput (engine, VectorEnv, numpy, pure Python)",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_arguments(p)
    p.set_defaults(func=run)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="rovtune bench", description=_DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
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


def _finite(xs):
    """The values of ``xs`` that are neither None nor NaN/inf (``xs`` may be None)."""
    return [x for x in (xs or ()) if x is not None and math.isfinite(x)]


def _median(xs):
    """The median of the finite values of ``xs`` (None if there are none)."""
    xs = _finite(xs)
    return float(np.median(xs)) if xs else None


def _quartiles(xs):
    """The first and third quartiles of the finite values of ``xs`` and their count (None if
    there are none)."""
    xs = _finite(xs)
    return (float(np.percentile(xs, 25)), float(np.percentile(xs, 75)), len(xs)) if xs else None


def spread_notes(report: dict[str, Any]) -> list[str]:
    """One line per ratio measured in rounds: the quartiles of its per-round values beside the
    median the ratios table shows (how far one run's figure can be trusted on this machine)."""
    lines = []
    for k in report["ratios"]:
        q = _quartiles(report.get("rounds", {}).get(k))
        if q is not None:
            lines.append(f"{k}: the median of {q[2]} round{'s' if q[2] != 1 else ''}, quartiles {q[0]:.3f}-{q[1]:.3f}")
    return lines


def _per_core(r):
    """A record's control steps/s divided by its thread count (None if unknown)."""
    if r is None or not r["threads"]:
        return None
    return dict(r, control_steps_per_s=r["control_steps_per_s"] / r["threads"])


def _faster(*records):
    records = [r for r in records if r is not None]
    return max(records, key=lambda r: r["control_steps_per_s"]) if records else None


def _field(r, key):
    return None if r is None else r[key]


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


def bench_step_gains(rovtune, suite, n, threads, n_calls):
    eng = rovtune.Engine(suite, n, threads=threads)
    eng.reset(seeds=np.arange(n, dtype=np.uint64))
    gains = np.ascontiguousarray(np.tile(rovtune.paper_gains(), (n, 1)))
    eng.step_gains(gains)  # warm-up
    s0, t0 = eng.control_steps, time.perf_counter()
    for _ in range(n_calls):
        eng.step_gains(gains)
    secs = time.perf_counter() - t0
    steps = eng.control_steps - s0  # simulated periods (not n * dp * n_calls)
    actual_threads = eng.threads
    eng.close()
    return _record("engine.step_gains", n, actual_threads, n_calls, steps, secs)


def _action_pool(n, act_dim, seed):
    """Eight batches of random actions (float32, uniform in [-1, 1]) that step calls cycle
    through, drawn before any timing."""
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1.0, 1.0, (n, act_dim)).astype(np.float32) for _ in range(8)]


def bench_step_pair(rovtune, gymnasium, suite, n, threads, n_calls, min_time, rounds_out=None, min_rounds=1):
    """Batch evaluation (``engine.batch``: reset and ``run_gains`` with the paper gains to the end
    of every episode), ``engine.step`` and the ``VectorEnv``'s ``step`` (the same random actions),
    timed in alternating rounds until both steps did ``n_calls`` and ``min_time`` s passed. A round
    is one batch pass, then of each step as many calls as take about as long as the pass (from
    the warm-up's timing; at least a tenth of ``n_calls``), so the few calls after a pass, which
    find the caches full of the batch engine's data, do not dominate the step's figure (with 3
    calls a round at N = 4096 they pulled ``engine.step`` from 0.70-0.76 to 0.61-0.62 of batch
    evaluation on a 2-core AMD EPYC VM). Interleaving keeps the ratios of the three honest when the machine's speed
    drifts between measurements (it does on shared 2-core VMs: separate runs of a fraction of a
    second each gave ratios from 0.7 to 1.5). At least ``min_rounds`` rounds run; when
    ``rounds_out`` is a dict, the per-round ratios go into it under
    ``engine_step_over_batch@N`` and ``vector_env_over_engine_step@N`` (None for a round in
    which a part simulated nothing; the report's ratios are the medians of the others, pooled
    over all rounds if there are none: a burst of another job on a shared machine spoils one
    round, not the figure)."""
    eng = rovtune.Engine(suite, n, threads=threads)
    bat = rovtune.Engine(suite, n, threads=threads, autoreset="disabled")
    envs = gymnasium.make_vec(ENV_ID, num_envs=n, suite=suite, threads=threads)
    try:
        gains = np.ascontiguousarray(np.tile(rovtune.paper_gains(), (n, 1)))
        seeds = np.arange(n, dtype=np.uint64)
        bat.reset(seeds=seeds)
        bat.run_gains(gains)  # warm-up (thread pool, caches)
        tb = time.perf_counter()
        bat.reset(seeds=seeds)
        bat.run_gains(gains)
        t_pass = time.perf_counter() - tb
        t_bat, s_bat0, passes = 0.0, bat.control_steps, 0
        eng.reset(seeds=np.arange(n, dtype=np.uint64))
        envs.reset(seed=0)
        pool = _action_pool(n, eng.act_dim, seed=0)
        eng.step(pool[0])  # warm-up
        envs.step(pool[0])
        ts = time.perf_counter()
        eng.step(pool[1])
        t_call = time.perf_counter() - ts
        chunk = max(1, n_calls // 10, round(t_pass / max(t_call, 1e-9)))
        inner = getattr(envs, "engine", None)
        dp_v = getattr(inner, "decision_periods", eng.decision_periods)

        def simulated(e, calls_made, dp):
            # the engine's own count of simulated periods; n * dp per call if it has none
            return e.control_steps if e is not None else n * dp * calls_made

        calls, t_eng, t_vec = 0, 0.0, 0.0
        s_eng0, s_vec0 = eng.control_steps, simulated(inner, 0, dp_v)
        over_batch, over_step = [], []
        while calls < n_calls or t_eng + t_vec < min_time or passes < min_rounds:
            b0, e0, v0 = bat.control_steps, eng.control_steps, simulated(inner, calls, dp_v)
            tb = time.perf_counter()
            bat.reset(seeds=seeds + np.uint64(passes * n))
            bat.run_gains(gains)
            passes += 1
            t0 = time.perf_counter()
            t_bat += t0 - tb
            for i in range(chunk):
                eng.step(pool[(calls + i) % len(pool)])
            t1 = time.perf_counter()
            for i in range(chunk):
                envs.step(pool[(calls + i) % len(pool)])
            t2 = time.perf_counter()
            t_eng, t_vec, calls = t_eng + (t1 - t0), t_vec + (t2 - t1), calls + chunk
            # per-round rates; none for a part that simulated nothing (a round of calls that
            # only reset, possible with very short episodes), so its ratios are None
            done = [bat.control_steps - b0, eng.control_steps - e0, simulated(inner, calls, dp_v) - v0]
            rates = [d / max(t, 1e-12) if d > 0 else None for d, t in zip(done, (t0 - tb, t1 - t0, t2 - t1))]
            over_batch.append(None if None in rates[:2] else rates[1] / rates[0])
            over_step.append(None if None in rates[1:] else rates[2] / rates[1])
        if rounds_out is not None:
            rounds_out[f"engine_step_over_batch@{n}"] = over_batch
            rounds_out[f"vector_env_over_engine_step@{n}"] = over_step
        s_eng = eng.control_steps - s_eng0
        s_vec = simulated(inner, calls, dp_v) - s_vec0
        actual_e = eng.threads
        actual_v = getattr(getattr(envs, "engine", None), "threads", threads)
        s_bat, actual_b = bat.control_steps - s_bat0, bat.threads
    finally:
        eng.close()
        bat.close()
        envs.close()
    return [
        _record("engine.batch", n, actual_b, passes, s_bat, t_bat, episodes=passes * n),
        _record("engine.step", n, actual_e, calls, s_eng, t_eng),
        _record("vector_env", n, actual_v, calls, s_vec, t_vec),
    ]


def bench_output_modes(rovtune, suite, n, threads, rounds_n, group, rounds_out=None):
    """``engine.step`` with ``copy=True`` (the default: outputs written into arrays allocated
    for the call) against ``copy=False`` (the engine's own buffers), on one engine, the same
    random actions, in ``rounds_n`` alternating rounds of ``group`` calls each. Returns the two
    records (``engine.step.copy``, ``engine.step.zero_copy``); the per-round ratios go into
    ``rounds_out`` under ``engine_step_copy_over_zero_copy@N`` (the report's ratio is their
    median)."""
    eng = rovtune.Engine(suite, n, threads=threads)
    try:
        eng.reset(seeds=np.arange(n, dtype=np.uint64))
        pool = _action_pool(n, eng.act_dim, seed=1)
        eng.step(pool[0])  # warm-up
        eng.step(pool[1], copy=False)
        steps, secs, ratios, calls = [0, 0], [0.0, 0.0], [], 0
        for _ in range(rounds_n):
            rates = []
            for m, copy in enumerate((True, False)):
                s0, t0 = eng.control_steps, time.perf_counter()
                for i in range(group):
                    eng.step(pool[(calls + i) % len(pool)], copy=copy)
                dt, ds = time.perf_counter() - t0, eng.control_steps - s0
                steps[m], secs[m] = steps[m] + ds, secs[m] + dt
                rates.append(ds / max(dt, 1e-12) if ds > 0 else None)
            calls += group
            ratios.append(None if None in rates else rates[0] / rates[1])
        if rounds_out is not None:
            rounds_out[f"engine_step_copy_over_zero_copy@{n}"] = ratios
        actual = eng.threads
    finally:
        eng.close()
    calls_each = rounds_n * group
    return [
        _record("engine.step.copy", n, actual, calls_each, steps[0], secs[0]),
        _record("engine.step.zero_copy", n, actual, calls_each, steps[1], secs[1]),
    ]


def _numpy_scenarios(n):
    rng = np.random.default_rng(0)
    deg = np.pi / 180.0
    return dict(
        radius=rng.uniform(15.0, 40.0, n), direction=rng.choice([-1.0, 1.0], n),
        u_cmd=rng.uniform(1.0, 2.0, n), along_offset=0.0, lateral_offset=rng.uniform(-10.0, 10.0, n),
        heading_error=rng.uniform(-45.0, 45.0, n) * deg, paper_force=rng.uniform(0.0, 1.5, n),
        current_speed=rng.uniform(0.0, 0.5, n), current_direction=rng.uniform(-np.pi, np.pi, n),
        paper_mode=False,
    )  # fmt: skip


def bench_numpy(numpy_sim, n, duration, min_time, per_vehicle=False):
    """The vectorised NumPy loop at batch size ``n`` or (``per_vehicle``) ``n`` vehicles one by one."""
    kw = _numpy_scenarios(n)
    sim = numpy_sim.simulate_per_vehicle if per_vehicle else numpy_sim.simulate

    def once():
        return sim(n, duration=duration, **kw)["control_steps"]

    reps, steps, secs = _repeat(once, min_time)
    return _record("numpy.per_vehicle" if per_vehicle else "numpy", n, 1, reps, steps, secs)


def load_baseline(name: str):
    """Module ``name`` (``numpy_sim`` or ``pure_env``) of :data:`BASELINES_DIR`, loaded by
    file path (the project's own benchmark code, next to the package in a clone), or
    ``None`` when the file is not there (an installed wheel)."""
    import importlib.util

    path = BASELINES_DIR / f"{name}.py"
    if not path.is_file():
        return None
    key = f"rovtune_benchmarks_{name}"
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[key] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[key]
        raise
    return mod


def find_learned_model(name: str = LEARNED_MODEL) -> Path | None:
    """The folder of shipped model ``name`` (``rovtune/data/models/NAME`` with its
    ``model.json``, see :mod:`rovtune.zoo`), or ``None`` when it is not shipped."""
    try:
        return zoo.model_path(name)
    except KeyError:
        return None


def _harness_threads(rovtune, suite, n, threads):
    eng = rovtune.Engine(suite, n, threads=threads, autoreset="disabled")
    try:
        return eng.threads
    finally:
        eng.close()


def bench_harness(rovtune, harness, suite, policy, name, threads, min_time, notes):
    """Every episode of ``suite`` through :func:`harness.run_batch`, repeated for ``min_time`` s."""
    n_ep = suite.episodes
    batch = harness.DEFAULT_BATCH
    batches = harness.plan_batches(list(range(n_ep)), batch)
    harness.run_batch(suite, policy, [0], threads)  # warm-up (imports, thread pool, torch)

    passes = []
    reps = calls = 0
    secs = 0.0
    while True:
        t0 = time.perf_counter()
        lines = []
        for eps in batches:
            lines += harness.run_batch(suite, policy, eps, threads)
            calls += 1
        _body = "".join(lines)  # what evaluate() writes (minus the file)
        secs += time.perf_counter() - t0
        passes.append(lines)
        reps += 1
        if secs >= min_time:
            break

    period = suite.control_period
    cols = harness.columns()
    nominal = round(suite.duration / period)
    steps = 0
    counted = "periods actually simulated (duration column / control period)"
    k = cols.index("duration") if "duration" in cols else None
    for lines in passes:
        for line in lines:
            cell = line.rstrip("\n").split(",")[k] if k is not None else ""
            if cell == "":
                steps += nominal
                counted = "episodes x duration / control period (no duration column)"
            else:
                steps += int(round(float(cell) / period))
    notes.append(f"{name}: control steps = {counted}; {policy.spec} on {suite.name}, {n_ep} episodes of "
                 f"{suite.duration:g} s per pass, batches of {batch}, {reps} pass(es)")
    actual = _harness_threads(rovtune, suite, min(batch, n_ep), threads)
    return _record(name, min(batch, n_ep), actual, calls, steps, secs, episodes=reps * n_ep)


def load_learned_policy(policies) -> tuple[Any, str | None]:
    """The shipped learned policy, or ``(None, reason)``."""
    import importlib.util

    spec = f"sb3:{LEARNED_MODEL}"
    try:
        have_sb3 = importlib.util.find_spec("stable_baselines3") is not None
    except (ImportError, ValueError):
        have_sb3 = False
    if not have_sb3:
        return None, "stable_baselines3 is not importable (pip install 'rovtune[agents]')"
    folder = find_learned_model()
    if folder is None:
        return None, f"no shipped model {LEARNED_MODEL!r} (model.json) under {zoo.MODELS_DIR}"
    try:
        return policies.SB3Policy(folder, spec=spec), None
    except Exception as e:  # noqa: BLE001 - any load failure is reported, not raised
        return None, f"cannot load {folder}: {type(e).__name__}: {e}"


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


def _fmt_value(v: float | None) -> str:
    if v is None:
        return "-"
    if v >= 1e4:
        return _fmt(v)
    return f"{v:.0f}" if v >= 100 else f"{v:.3g}"


def print_report(report: dict[str, Any], file=None) -> None:
    file = file or sys.stdout
    header = ("benchmark", "N", "threads", "control steps/s", "episodes/s", "seconds")
    rows = [
        (r["name"], str(r["num_envs"]), "-" if r["threads"] is None else str(r["threads"]),
         _fmt(r["control_steps_per_s"]), _fmt(r["episodes_per_s"]), f"{r['seconds']:.3f}")
        for r in report["results"]
    ]  # fmt: skip
    rows += [(name, "-", "-", "skipped", "-", "-") for name in report.get("skipped", {})]
    met = report.get("targets_met", {})
    ratio_rows = []
    for k, v in report["ratios"].items():
        t = report["targets"].get(k.split("@")[0])
        m = met.get(k)
        ratio_rows.append((k, _fmt_value(v), "" if t is None else _fmt_value(t), "" if t is None else
                           {True: "yes", False: "NO", None: "-"}[m]))  # fmt: skip
    notes = spread_notes(report) + list(report.get("notes", []))
    caption = "control steps = vehicles x control periods simulated" + (
        "; quick run: tiny sizes, not figures" if report["config"]["quick"] else ""
    )
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # plain text
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
        print("  ".join(h.ljust(w) for h, w in zip(header, widths)), file=file)
        for r in rows:
            print("  ".join(c.ljust(w) for c, w in zip(r, widths)), file=file)
        print(caption, file=file)
        print(file=file)
        for k, v, t, m in ratio_rows:
            print(f"{k}: {v}" + (f"  (target >= {t}: {m})" if t else ""), file=file)
        print(file=file)
        for n in notes:
            print(f"note: {n}", file=file)
        return
    console = Console(file=file)
    table = Table(title=f"rovtune bench ({'quick' if report['config']['quick'] else 'full'})", caption=caption)
    for h in header:
        table.add_column(h, justify="left" if h == "benchmark" else "right")
    for r in rows:
        table.add_row(*r)
    console.print(table)
    rt = Table(title="ratios and targets", caption="per-vehicle numpy = straightforward loop, one vehicle at a time")
    for h in ("ratio", "value", "target >=", "met"):
        rt.add_column(h, justify="left" if h == "ratio" else "right")
    for r in ratio_rows:
        rt.add_row(*r)
    console.print(rt)
    for n in notes:
        console.print(f"note: {n}", highlight=False, markup=False)


# --------------------------------------------------------------------------------- run
def run(args: argparse.Namespace) -> int:
    """Run the benchmark described by ``args`` (see :func:`add_parser`); returns 0."""
    numpy_sim, pure_env = load_baseline("numpy_sim"), load_baseline("pure_env")

    quick = bool(getattr(args, "quick", False))
    threads = getattr(args, "threads", None)
    min_time = getattr(args, "min_time", None)
    if min_time is None:
        min_time = 0.0 if quick else 1.0
    if not (isinstance(min_time, (int, float)) and math.isfinite(min_time) and min_time >= 0):
        raise ValueError(f"min_time must be a finite number >= 0, got {min_time!r}")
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
    loop_n = PER_VEHICLE_N[1] if quick else PER_VEHICLE_N[0]
    loop_duration = 1.0 if quick else 20.0
    h_suite = harness.load_suite(HARNESS_SUITE)
    if quick:
        h_suite = h_suite.with_overrides({"episodes": 4, "duration": 2.0})
    notes: list[str] = []
    skipped: dict[str, str] = {}
    rounds: dict[str, list[float | None]] = {}

    cases: list[tuple[str, Callable[[], Any]]] = []
    for n in sizes:
        cases.append((f"engine.run_gains N={n}", lambda n=n: bench_run_gains(rovtune, suite, n, threads, min_time)))
    for n in sorted({sizes[0], big}):
        cases.append((f"engine.run_gains N={n} 1 thread", lambda n=n: bench_run_gains(rovtune, suite, n, 1, min_time)))
    for n in sizes:
        c = step_calls[n]
        cases.append((f"engine.step_gains N={n}", lambda n=n, c=c: bench_step_gains(rovtune, suite, n, threads, c)))
        cases.append((f"engine.batch + engine.step + vector_env N={n} (interleaved)",
                      lambda n=n, c=c: bench_step_pair(rovtune, gymnasium, suite, n, threads, c, min_time, rounds,
                                                       1 if quick else PAIR_ROUNDS)))  # fmt: skip
    cases.append((f"engine.step copy=True / copy=False N={big} (interleaved)",
                  lambda: bench_output_modes(rovtune, suite, big, threads, 1 if quick else OUTPUT_MODE_ROUNDS, 2 if quick else 6, rounds)))  # fmt: skip
    if numpy_sim is not None:
        for n in sizes:
            d = np_durations[n]
            cases.append((f"numpy N={n}", lambda n=n, d=d: bench_numpy(numpy_sim, n, d, min_time)))
        cases.append((f"numpy.per_vehicle N={loop_n}",
                      lambda: bench_numpy(numpy_sim, loop_n, loop_duration, min_time, per_vehicle=True)))  # fmt: skip
    if pure_env is not None:
        cases.append((f"sync_vector_env N={sync_n}",
                      lambda: bench_sync_vector_env(gymnasium, pure_env, sync_n, sync_calls)))  # fmt: skip
    for name, mod in (("numpy_sim", numpy_sim), ("pure_env", pure_env)):
        if mod is None:
            why = f"no {BASELINES_DIR / (name + '.py')} (the baselines live in the repository, not the wheel)"
            for rec in BASELINE_RECORDS[name]:
                skipped[rec] = why
            notes.append(f"{', '.join(BASELINE_RECORDS[name])} skipped: {why}")

    def fixed_case():
        pol = policies.make_policy(HARNESS_FIXED_POLICY)
        return bench_harness(rovtune, harness, h_suite, pol, "harness.fixed", threads, min_time, notes)

    def learned_case():
        pol, why = load_learned_policy(policies)
        if pol is None:
            skipped["harness.learned"] = why
            notes.append(f"harness.learned skipped: {why}")
            return None
        return bench_harness(rovtune, harness, h_suite, pol, "harness.learned", threads, min_time, notes)

    cases.append(("harness.fixed", fixed_case))
    cases.append(("harness.learned", learned_case))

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
        rec = fn()
        if isinstance(rec, list):
            results.extend(rec)
        elif rec is not None:
            results.append(rec)

    ratios: dict[str, float | None] = {}
    for n in sizes:
        if n >= 256 or (quick and n == big):
            for key, a, b in ((f"engine_step_over_batch@{n}", "engine.step", "engine.batch"),
                              (f"vector_env_over_engine_step@{n}", "vector_env", "engine.step")):
                ratios[key] = _median(rounds.get(key)) or _ratio(_find(results, a, n), _find(results, b, n))
    key = f"engine_step_copy_over_zero_copy@{big}"
    ratios[key] = _median(rounds.get(key)) or _ratio(_find(results, "engine.step.copy", big), _find(results, "engine.step.zero_copy", big))
    per_core = _find(results, "engine.run_gains", big, threads=1)
    venv_per_core = _per_core(_find(results, "vector_env", big))
    numpy_n1 = _find(results, "numpy", 1)
    numpy_loop = _find(results, "numpy.per_vehicle", loop_n)
    straightforward = _faster(numpy_n1, numpy_loop)
    vectorised = _find(results, "numpy", big)
    ratios[f"engine_per_core_over_numpy@{big}"] = _ratio(per_core, straightforward)
    ratios[f"vector_env_per_core_over_numpy@{big}"] = _ratio(venv_per_core, straightforward)
    ratios[f"engine_per_core_over_vectorised_numpy@{big}"] = _ratio(per_core, vectorised)
    ratios[f"vector_env_per_core_over_vectorised_numpy@{big}"] = _ratio(venv_per_core, vectorised)
    ratios[f"vectorised_numpy_over_per_vehicle_numpy@{big}"] = _ratio(vectorised, straightforward)
    ratios[f"numpy_per_vehicle_loop_over_n1@{loop_n}"] = _ratio(numpy_loop, numpy_n1)
    ratios["engine_per_core_over_sync_vector_env"] = _ratio(per_core, _find(results, "sync_vector_env", sync_n))
    best_threads = _find(results, "engine.run_gains", big, threads=_find(results, "engine.run_gains", big)["threads"])
    ratios[f"engine_parallel_speedup@{big}"] = _ratio(best_threads, per_core)
    h_fixed = _find(results, "harness.fixed", min(harness.DEFAULT_BATCH, h_suite.episodes))
    h_learned = _find(results, "harness.learned", min(harness.DEFAULT_BATCH, h_suite.episodes))
    ratios["harness_fixed_episodes_per_s"] = _field(h_fixed, "episodes_per_s")
    ratios["harness_fixed_control_steps_per_s"] = _field(h_fixed, "control_steps_per_s")
    ratios["harness_learned_episodes_per_s"] = _field(h_learned, "episodes_per_s")
    targets_met = {
        k: (None if v is None else bool(v >= TARGETS[k.split("@")[0]]))
        for k, v in ratios.items()
        if k.split("@")[0] in TARGETS
    }
    notes[:0] = [
        INTERPRETATION.format(big=big, k=loop_n),
        "harness_fixed_* targets (5,000 episodes of 100 s per second) are meant for 2 threads "
        f"(this run: {_field(h_fixed, 'threads')}).",
    ]
    if not quick:
        notes.append("rates measured with other jobs running are lower bounds")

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
            per_vehicle_loop_n=loop_n,
            harness=dict(
                suite=h_suite.name,
                episodes=h_suite.episodes,
                episode_duration=h_suite.duration,
                control_period=h_suite.control_period,
                batch_size=harness.DEFAULT_BATCH,
                fixed_policy=HARNESS_FIXED_POLICY,
                learned_policy=f"sb3:{LEARNED_MODEL}",
            ),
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
        rounds=rounds,
        targets=dict(TARGETS),
        targets_met=targets_met,
        skipped=skipped,
        notes=notes,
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
