"""``rovtune bench --quick``: runs end to end and writes a ``bench.json`` of the documented schema.

No timing assertions (the tests must pass on a loaded 2-core machine): only that every
measurement ran, counted its control steps and produced finite, positive rates.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys

import pytest

from rovtune import bench


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert bench.main(["--quick", "--threads", "2", "--out", str(out)]) == 0
    with open(out / "bench.json") as f:
        return json.load(f)


def test_schema_top_level(report):
    assert report["schema"] == bench.SCHEMA
    for key in ("rovtune_version", "config", "machine", "results", "ratios", "targets"):
        assert key in report, key
    assert report["config"]["quick"] is True
    assert report["config"]["threads"] == 2
    assert report["targets"] == bench.TARGETS
    assert isinstance(report["machine"]["cpu_count"], int)


def test_every_measurement_present(report):
    names = {(r["name"], r["num_envs"]) for r in report["results"]}
    sizes = report["config"]["sizes"]
    for n in sizes:
        for name in ("engine.run_gains", "engine.step_gains", "engine.step", "vector_env", "numpy"):
            assert (name, n) in names, (name, n)
    assert any(r["name"] == "engine.run_gains" and r["threads"] == 1 for r in report["results"])
    assert any(r["name"] == "sync_vector_env" for r in report["results"])


def test_result_records(report):
    for r in report["results"]:
        assert set(r) == set(bench.RESULT_KEYS), r
        assert r["calls"] >= 1 and r["control_steps"] >= 1 and r["seconds"] > 0
        assert math.isfinite(r["control_steps_per_s"]) and r["control_steps_per_s"] > 0
        assert r["control_steps_per_s"] == pytest.approx(r["control_steps"] / r["seconds"])
        if r["name"] == "engine.run_gains":
            assert r["episodes"] == r["calls"] * r["num_envs"]
            assert r["episodes_per_s"] > 0
        else:
            assert r["episodes"] is None and r["episodes_per_s"] is None
    run = next(r for r in report["results"] if r["name"] == "engine.run_gains")
    samples = round(report["config"]["episode_duration"] / report["config"]["control_period"])
    assert run["control_steps"] <= run["calls"] * run["num_envs"] * samples


def test_ratios(report):
    ratios = report["ratios"]
    big = max(report["config"]["sizes"])
    for key in (f"vector_env_over_engine_step@{big}", f"engine_per_core_over_numpy@{big}", f"engine_per_core_over_numpy_n1@{big}"):
        assert key in ratios, key
        assert ratios[key] is not None and ratios[key] > 0


def test_add_parser_registers_bench():
    parser = argparse.ArgumentParser(prog="rovtune")
    sub = parser.add_subparsers(dest="command")
    bench.add_parser(sub)
    args = parser.parse_args(["bench", "--quick", "--threads", "1", "--out", "x"])
    assert args.func is bench.run and args.quick and args.threads == 1 and str(args.out) == "x"


def test_module_entry_point_help():
    res = subprocess.run([sys.executable, "-m", "rovtune.bench", "--help"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "--quick" in res.stdout and "--out" in res.stdout


def test_pure_env_spaces_match_native_env():
    import gymnasium

    import rovtune
    from rovtune import pure_env

    assert pure_env.OBS_NAMES == tuple(rovtune.OBS_NAMES)
    native = gymnasium.make("rovtune/FuzzyPidTuning-v0")
    try:
        pure = pure_env.PureFuzzyPidTuningEnv()
        assert pure.action_space == native.action_space
        assert pure.observation_space == native.observation_space
    finally:
        native.close()
