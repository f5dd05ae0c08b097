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

import numpy as np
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
    for key in ("rovtune_version", "config", "machine", "results", "ratios", "rounds", "targets", "targets_met", "skipped",
                "notes"):
        assert key in report, key
    assert report["config"]["quick"] is True
    assert report["config"]["threads"] == 2
    assert report["targets"] == bench.TARGETS
    assert isinstance(report["machine"]["cpu_count"], int)
    h = report["config"]["harness"]
    assert h["suite"] == bench.HARNESS_SUITE and h["fixed_policy"] == "paper"
    assert h["learned_policy"] == f"sb3:{bench.LEARNED_MODEL}"
    assert h["episodes"] >= 1 and h["batch_size"] >= 1
    assert isinstance(report["notes"], list) and all(isinstance(n, str) for n in report["notes"])
    assert isinstance(report["skipped"], dict) and all(isinstance(v, str) and v for v in report["skipped"].values())


def test_every_measurement_present(report):
    names = {(r["name"], r["num_envs"]) for r in report["results"]}
    sizes = report["config"]["sizes"]
    for n in sizes:
        for name in ("engine.run_gains", "engine.step_gains", "engine.batch", "engine.step", "vector_env", "numpy"):
            assert (name, n) in names, (name, n)
    assert any(r["name"] == "engine.run_gains" and r["threads"] == 1 for r in report["results"])
    assert any(r["name"] == "sync_vector_env" for r in report["results"])
    assert ("numpy.per_vehicle", report["config"]["per_vehicle_loop_n"]) in names
    big = max(sizes)
    assert ("engine.step.copy", big) in names and ("engine.step.zero_copy", big) in names
    assert any(r["name"] == "harness.fixed" for r in report["results"])
    # the learned policy is measured, or skipped with a reason (never silently absent)
    learned = [r for r in report["results"] if r["name"] == "harness.learned"]
    assert len(learned) + ("harness.learned" in report["skipped"]) == 1


def test_result_records(report):
    for r in report["results"]:
        assert set(r) == set(bench.RESULT_KEYS), r
        assert r["calls"] >= 1 and r["control_steps"] >= 1 and r["seconds"] > 0
        assert math.isfinite(r["control_steps_per_s"]) and r["control_steps_per_s"] > 0
        assert r["control_steps_per_s"] == pytest.approx(r["control_steps"] / r["seconds"])
        if r["name"] in ("engine.run_gains", "engine.batch"):
            assert r["episodes"] == r["calls"] * r["num_envs"]
            assert r["episodes_per_s"] > 0
        elif r["name"].startswith("harness."):
            assert r["episodes"] >= 1 and r["episodes"] % report["config"]["harness"]["episodes"] == 0
            assert r["episodes_per_s"] == pytest.approx(r["episodes"] / r["seconds"])
            assert r["threads"] == 2
        else:
            assert r["episodes"] is None and r["episodes_per_s"] is None
    run = next(r for r in report["results"] if r["name"] == "engine.run_gains")
    samples = round(report["config"]["episode_duration"] / report["config"]["control_period"])
    assert run["control_steps"] <= run["calls"] * run["num_envs"] * samples
    h = report["config"]["harness"]
    h_samples = round(h["episode_duration"] / h["control_period"])
    for r in report["results"]:
        if r["name"].startswith("harness."):
            assert r["num_envs"] == min(h["batch_size"], h["episodes"])
            assert 1 <= r["control_steps"] <= r["episodes"] * h_samples
            assert r["calls"] == (r["episodes"] // h["episodes"]) * -(-h["episodes"] // h["batch_size"])


def test_ratios(report):
    ratios = report["ratios"]
    big = max(report["config"]["sizes"])
    loop_n = report["config"]["per_vehicle_loop_n"]
    for key in (
        f"engine_step_over_batch@{big}", f"vector_env_over_engine_step@{big}", f"engine_per_core_over_numpy@{big}",
        f"vector_env_per_core_over_numpy@{big}", f"engine_per_core_over_vectorised_numpy@{big}",
        f"vector_env_per_core_over_vectorised_numpy@{big}", f"vectorised_numpy_over_per_vehicle_numpy@{big}",
        f"numpy_per_vehicle_loop_over_n1@{loop_n}", f"engine_step_copy_over_zero_copy@{big}", "harness_fixed_episodes_per_s",
        "harness_fixed_control_steps_per_s",
    ):  # fmt: skip
        assert key in ratios, key
        assert ratios[key] is not None and math.isfinite(ratios[key]) and ratios[key] > 0, key
    assert "harness_learned_episodes_per_s" in ratios
    if "harness.learned" in report["skipped"]:
        assert ratios["harness_learned_episodes_per_s"] is None
    else:
        assert ratios["harness_learned_episodes_per_s"] > 0
    assert f"engine_per_core_over_numpy_n1@{big}" not in ratios  # schema 2: that is the headline now


def test_headline_ratio_uses_the_per_vehicle_numpy_loop(report):
    """The 1000x ratios divide by the straightforward (one vehicle at a time) NumPy loop, the faster
    of numpy N=1 and numpy.per_vehicle; the vectorised figure is kept under its own name."""
    res = report["results"]
    big = max(report["config"]["sizes"])

    def rate(name, n, threads="any"):
        return next(r for r in res if r["name"] == name and r["num_envs"] == n
                    and (threads == "any" or r["threads"] == threads))["control_steps_per_s"]  # fmt: skip

    base = max(rate("numpy", 1), rate("numpy.per_vehicle", report["config"]["per_vehicle_loop_n"]))
    engine = rate("engine.run_gains", big, threads=1)
    venv = next(r for r in res if r["name"] == "vector_env" and r["num_envs"] == big)
    r = report["ratios"]
    assert r[f"engine_per_core_over_numpy@{big}"] == pytest.approx(engine / base)
    assert r[f"vector_env_per_core_over_numpy@{big}"] == pytest.approx(venv["control_steps_per_s"] / venv["threads"] / base)
    assert r[f"engine_per_core_over_vectorised_numpy@{big}"] == pytest.approx(engine / rate("numpy", big))
    assert any("one vehicle at a time" in n for n in report["notes"])


def test_targets(report):
    assert bench.TARGETS["engine_per_core_over_numpy"] == 1000.0
    assert bench.TARGETS["vector_env_per_core_over_numpy"] == 1000.0
    assert bench.TARGETS["harness_fixed_episodes_per_s"] == 5000.0
    assert "engine_per_core_over_vectorised_numpy" not in bench.TARGETS  # like-for-like: no target
    met = report["targets_met"]
    for key, value in report["ratios"].items():
        base = key.split("@")[0]
        if base in bench.TARGETS:
            assert key in met, key
            assert met[key] is (None if value is None else value >= bench.TARGETS[base]), key
        else:
            assert key not in met, key


def test_step_ratios_are_medians_of_the_interleaved_rounds(report):
    """The two step ratios are the medians of their per-round values (one value per batch pass):
    one disturbed round on a shared machine moves them by at most one rank."""
    for n in report["config"]["sizes"]:
        for key in (f"engine_step_over_batch@{n}", f"vector_env_over_engine_step@{n}"):
            if key not in report["ratios"]:
                continue
            per_round = report["rounds"][key]
            passes = next(r for r in report["results"] if r["name"] == "engine.batch" and r["num_envs"] == n)["calls"]
            assert len(per_round) == passes >= 1, key
            # None: a round in which a part simulated nothing (quick mode's 2 s episodes)
            assert all(x is None or (x > 0 and math.isfinite(x)) for x in per_round), key
            measured = [x for x in per_round if x is not None]
            if measured:
                assert report["ratios"][key] == pytest.approx(float(np.median(measured)), rel=1e-12), key


def test_step_pair_runs_at_least_the_rounds_asked_for():
    import gymnasium

    import rovtune

    suite = rovtune.Suite.builtin("train").with_overrides({"duration": 2.0})
    rounds = {}
    records = bench.bench_step_pair(rovtune, gymnasium, suite, 4, 1, 1, 0.0, rounds, min_rounds=3)
    batch = next(r for r in records if r["name"] == "engine.batch")
    assert batch["calls"] >= 3
    assert len(rounds["engine_step_over_batch@4"]) == batch["calls"]
    assert len(rounds["vector_env_over_engine_step@4"]) == batch["calls"]
    # with 2 s episodes and 10-period decisions one call in three only resets: its round has no ratio
    assert any(x is not None and x > 0 for x in rounds["engine_step_over_batch@4"])


def test_output_modes_alternate_rounds_on_one_engine(report):
    """``engine_step_copy_over_zero_copy@N``: the median of per-round rate ratios of the two
    output modes, each round ``group`` calls of each; the records count what each mode ran."""
    import rovtune

    suite = rovtune.Suite.builtin("train").with_overrides({"duration": 20.0})
    rounds = {}
    copy, zero = bench.bench_output_modes(rovtune, suite, 6, 1, 3, 2, rounds)
    assert (copy["name"], zero["name"]) == ("engine.step.copy", "engine.step.zero_copy")
    assert copy["calls"] == zero["calls"] == 6
    # 20 s episodes, 1 s decisions: every call simulates all six envs for its ten periods
    assert copy["control_steps"] == zero["control_steps"] == 6 * 6 * 10
    per_round = rounds["engine_step_copy_over_zero_copy@6"]
    assert len(per_round) == 3 and all(x > 0 and math.isfinite(x) for x in per_round)
    big = max(report["config"]["sizes"])
    measured = [x for x in report["rounds"][f"engine_step_copy_over_zero_copy@{big}"] if x is not None]
    assert report["ratios"][f"engine_step_copy_over_zero_copy@{big}"] == pytest.approx(float(np.median(measured)), rel=1e-12)


def test_report_prints_the_new_rows(report, capsys):
    bench.print_report(report)
    out = capsys.readouterr().out
    for word in ("harness.fixed", "harness_fixed_episodes_per_s", "engine_per_core_over_vectorised_numpy",
                 "numpy.per_vehicle", "one vehicle at a time"):
        assert word in out, word


def test_report_prints_the_spread_of_each_ratio_measured_in_rounds(report, capsys):
    """Beside each median, the quartiles of its rounds (a synthetic report, so the figures are
    known), and no line for a ratio without rounds."""
    fake = dict(report, ratios={"engine_step_over_batch@64": 0.7, "engine_per_core_over_numpy@64": 3.0},
                rounds={"engine_step_over_batch@64": [0.6, None, 0.7, 0.8, float("nan"), 0.9, 0.5]})
    assert bench.spread_notes(fake) == ["engine_step_over_batch@64: the median of 5 rounds, quartiles 0.600-0.800"]
    bench.print_report(fake)
    out = capsys.readouterr().out
    assert "quartiles 0.600-0.800" in out
    assert "engine_per_core_over_numpy@64: the median" not in out


@pytest.mark.parametrize(
    "argv, name",
    [
        (["--min-time", "-1"], "--min-time"), (["--min-time", "nan"], "--min-time"),
        (["--min-time", "soon"], "--min-time"), (["--threads", "0"], "--threads"),
        (["--threads", "-2"], "--threads"), (["--threads", "two"], "--threads"),
    ],
)  # fmt: skip
def test_bad_arguments_exit_2_naming_the_argument(argv, name, capsys):
    with pytest.raises(SystemExit) as exc:
        bench.main(["--quick", *argv])
    assert exc.value.code == 2
    err = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert len(err) == 1 and f"argument {name}:" in err[0], err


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

    pure_env = bench.load_baseline("pure_env")
    assert pure_env.OBS_NAMES == tuple(rovtune.OBS_NAMES)
    native = gymnasium.make("rovtune/FuzzyPidTuning-v0")
    try:
        pure = pure_env.PureFuzzyPidTuningEnv()
        assert pure.action_space == native.action_space
        assert pure.observation_space == native.observation_space
    finally:
        native.close()


def test_learned_policy_skipped_with_a_reason(monkeypatch):
    """No model folder, or no stable-baselines3: ``(None, reason)``, which ``run`` records in ``skipped``."""
    import importlib.util

    from rovtune import policies

    monkeypatch.setattr(bench, "find_learned_model", lambda name=bench.LEARNED_MODEL: None)
    pol, why = bench.load_learned_policy(policies)
    if importlib.util.find_spec("stable_baselines3") is None:
        assert pol is None and "stable_baselines3" in why
    else:
        assert pol is None and bench.LEARNED_MODEL in why
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "stable_baselines3" else real(name, *a))
    pol, why = bench.load_learned_policy(policies)
    assert pol is None and "stable_baselines3 is not importable" in why


def test_learned_model_is_the_shipped_one_from_any_directory(tmp_path, monkeypatch):
    """``harness.learned`` measures the model shipped in the package data, found by name
    (``rovtune.zoo``) whatever the working directory; it is not skipped when SB3 is installed."""
    import importlib.util

    from rovtune import policies, zoo

    monkeypatch.chdir(tmp_path)
    assert bench.LEARNED_MODEL in zoo.model_names()
    assert bench.find_learned_model() == zoo.model_path(bench.LEARNED_MODEL)
    assert (bench.find_learned_model() / "model.json").is_file()
    if importlib.util.find_spec("stable_baselines3") is not None:
        pol, why = bench.load_learned_policy(policies)
        assert why is None and pol is not None and pol.spec == f"sb3:{bench.LEARNED_MODEL}"


def test_baselines_come_from_the_repository_and_are_skipped_without_it(tmp_path, monkeypatch):
    """The NumPy and pure-Python baselines are not in the package: loaded from the clone's
    ``benchmarks/`` folder; without it (an installed wheel) their rows are skipped with the
    reason and the ratios that need them are null, the rest is measured."""
    import importlib.util

    assert importlib.util.find_spec("rovtune.numpy_sim") is None and importlib.util.find_spec("rovtune.pure_env") is None
    assert bench.load_baseline("numpy_sim").simulate and bench.load_baseline("pure_env").PureFuzzyPidTuningEnv
    monkeypatch.setattr(bench, "BASELINES_DIR", tmp_path / "no_benchmarks")
    assert bench.load_baseline("numpy_sim") is None
    out = tmp_path / "out"
    assert bench.main(["--quick", "--threads", "1", "--out", str(out)]) == 0
    rep = json.loads((out / "bench.json").read_text())
    names = {r["name"] for r in rep["results"]}
    assert {"numpy", "numpy.per_vehicle", "sync_vector_env"}.isdisjoint(names)
    assert "engine.run_gains" in names and "harness.fixed" in names
    for rec in ("numpy", "numpy.per_vehicle", "sync_vector_env"):
        assert "no_benchmarks" in rep["skipped"][rec]
    big = rep["config"]["sizes"][-1]
    assert rep["ratios"][f"engine_per_core_over_numpy@{big}"] is None
    assert rep["ratios"][f"vector_env_over_engine_step@{big}"] is not None
