"""The ``rovtune`` command line: help everywhere, exit code 2 with a message on bad
arguments, ``reproduce`` equal to :func:`rovtune.trace_episode` exactly, and small end-to-end
runs of ``tune``, ``compare`` and ``demo --quick``."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

import rovtune as rt
from rovtune import cli


def rovtune_cmd(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "rovtune.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def small_suite(tmp_path_factory):
    p = tmp_path_factory.mktemp("suite") / "small.toml"
    p.write_text(rt.Suite.builtin("test").with_overrides({"episodes": 6}).to_toml())
    return p


def test_top_level_help():
    r = rovtune_cmd("--help")
    assert r.returncode == 0
    for name in cli.COMMANDS:
        assert name in r.stdout


@pytest.mark.parametrize("name", list(cli.COMMANDS))
def test_every_subcommand_has_help(name):
    r = rovtune_cmd(name, "--help")
    assert r.returncode == 0, r.stderr
    assert "usage: rovtune" in r.stdout and len(r.stdout) > 200


def test_no_command_exits_2():
    assert rovtune_cmd().returncode == 2


@pytest.mark.parametrize("args, words", [
    (["nosuchcommand"], "invalid choice"),
    (["reproduce"], "--out"),
    (["evaluate", "--suite", "test", "--out", "x"], "--policy"),
    (["evaluate", "--suite", "test", "--policy", "bogus", "--out", "{tmp}"], "unknown policy kind"),
    (["evaluate", "--suite", "nosuch", "--policy", "paper", "--out", "{tmp}"], "unknown suite"),
    (["evaluate", "--suite", "test", "--policy", "paper", "--out", "{tmp}", "--batch-size", "0"], "positive"),
    (["evaluate", "--suite", "test", "--policy", "paper", "--out", "{tmp}", "--threads", "x"], "positive"),
    (["evaluate", "--suite", "test", "--policy", "paper", "--out", "{tmp}", "--backend", "spark"], "invalid choice"),
    (["evaluate", "--suite", "test", "--policy", "optimized:/no/such.json", "--out", "{tmp}"], "cannot read"),
    (["evaluate", "--suite", "{bad_suite}", "--policy", "paper", "--out", "{tmp}"], ""),
    (["compare", "--suite", "test", "--policies", "paper,paper", "--out", "{tmp}"], "duplicate"),
    (["compare", "--suite", "test", "--policies", "pid", "--reference", "x", "--out", "{tmp}"], "reference"),
    (["compare", "--suite", "test", "--policies", "paper", "--metric", "nope", "--out", "{tmp}"], "unknown metric"),
    (["tune", "--method", "nelder", "--budget", "10", "--out", "{tmp}"], "invalid choice"),
    (["tune", "--method", "cma", "--budget", "10", "--out", "{tmp}"], "too small"),
    (["tune", "--method", "cma", "--budget", "-3", "--out", "{tmp}"], "positive"),
    (["tune", "--method", "cma", "--budget", "9999", "--episodes", "5000", "--out", "{tmp}"], "exceeds"),
    (["demo", "--episodes", "0"], "positive"),
])
def test_bad_arguments_exit_2(args, words, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 3\n")
    args = [a.format(tmp=tmp_path / "o", bad_suite=bad) for a in args]
    r = rovtune_cmd(*args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "error" in r.stderr and words in r.stderr
    assert "Traceback" not in r.stderr


def test_missing_optional_command_says_so(monkeypatch, capsys):
    monkeypatch.setitem(cli.COMMANDS, "bench", ("rovtune._no_such_bench_module", "bench"))
    assert cli.main(["bench", "--out", "x"]) == 1
    err = capsys.readouterr().err
    assert "not available" in err and "rovtune._no_such_bench_module" in err


def test_reproduce_equals_trace_episode(tmp_path):
    r = rovtune_cmd("reproduce", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    assert "iae_cross_track" in r.stdout
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert set(data) == {"pid", "fuzzy"}
    suite = rt.Suite.builtin("paper")
    for ctrl in ("pid", "fuzzy"):
        want = rt.trace_episode(suite, 0, rt.paper_gains(), controller=ctrl)["metrics"]
        got = data[ctrl]
        for k in ("iae_cross_track", "rms_cross_track", "max_cross_track", "iae_along_track",
                  "rms_heading_error", "rudder_effort", "rudder_variation", "saturation_fraction",
                  "converge_time", "success"):
            assert k in got, k
        for k, v in want.items():
            if math.isnan(v):
                assert got[k] is None, k
            else:
                assert got[k] == v, k  # exact: JSON floats round-trip
    # the paper's result: the fuzzy P+ID tracks better than the PID
    assert data["fuzzy"]["iae_cross_track"] < data["pid"]["iae_cross_track"]
    for f in ("fig2_trajectory.png", "fig3_position_error.png", "fig4_heading.png", "fig5_velocity.png"):
        assert (tmp_path / f).stat().st_size > 10_000, f


@pytest.mark.parametrize("method", ["cma", "optuna"])
def test_tune_then_evaluate(method, tmp_path, small_suite):
    r = rovtune_cmd("tune", "--method", method, "--suite", "train", "--budget", 120, "--episodes", 4,
                    "--validate", 4, "--popsize", 4, "--out", tmp_path / "t", "--quiet")
    assert r.returncode == 0, r.stderr
    rec = json.loads((tmp_path / "t" / "tune.json").read_text())
    assert rec["simulations_used"] <= 120 and rec["best_objective"] <= rec["paper_objective"]
    assert (tmp_path / "t" / "convergence.png").exists()
    assert (tmp_path / "t" / ("cma/outcmaesfit.dat" if method == "cma" else "optuna_journal.log")).exists()
    rows = (tmp_path / "t" / "evaluations.csv").read_text().splitlines()
    assert len(rows) - 1 == rec["simulations_used"] // 4
    r = rovtune_cmd("evaluate", "--suite", small_suite, "--policy", f"optimized:{tmp_path / 't' / 'gains.json'}",
                    "--out", tmp_path / "e", "--no-progress", "--no-plots")
    assert r.returncode == 0, r.stderr


def test_tune_schedule(tmp_path):
    r = rovtune_cmd("tune", "--method", "cma", "--schedule", "--budget", 60, "--episodes", 4, "--validate", 2,
                    "--popsize", 4, "--out", tmp_path, "--quiet")
    assert r.returncode == 0, r.stderr
    from rovtune.policies import make_policy

    p = make_policy(f"schedule:{tmp_path / 'schedule.json'}")
    assert p.table.shape[:2] == (3, 3)


def test_compare(tmp_path, small_suite):
    r = rovtune_cmd("compare", "--suite", small_suite, "--policies", "pid,o=oracle:9", "--out", tmp_path,
                    "--no-progress", "--batch-size", 4)
    assert r.returncode == 0, r.stderr
    assert "adding 'paper'" in r.stderr
    assert "| pid |" in r.stdout and "| o |" in r.stdout
    cmp = json.loads((tmp_path / "comparison.json").read_text())
    allrows = {x["policy"]: x for x in cmp["rows"] if x["bin"] == "all"}
    assert allrows["paper"]["diff_mean"] == 0.0
    assert allrows["o"]["diff_mean"] <= 0.0  # the oracle starts from the paper's settings
    for f in ("comparison.md", "comparison.csv", "comparison.png", "iae_by_current.png", "pid/episodes.csv"):
        assert (tmp_path / f).exists(), f


def test_demo_quick(tmp_path):
    r = rovtune_cmd("demo", "--quick", "--skip-train", "--no-progress", "--out", tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "| oracle |" in r.stdout and "| schedule |" in r.stdout and "| optimized |" in r.stdout
    for f in ("reproduce/metrics.json", "tune/cma/gains.json", "tune/optuna/gains.json", "tune/convergence.png",
              "compare/comparison.md", "demo.md", "certify/certify.json", "certify/certify.png"):
        assert (tmp_path / f).exists(), f
    md = (tmp_path / "demo.md").read_text()
    assert "Loop certificate" in md and "| schedule | 1 m/s |" in r.stdout
    assert "| learned:ppo_fuzzy_tuner | 20 of " in md  # sampled decisions of the shipped tuners


# --------------------------------------------------------------------------- shared argument types
def test_argtypes_numbers():
    import argparse

    from rovtune import argtypes as A

    assert A.positive_int("3") == 3 and A.non_negative_int("0") == 0
    assert A.positive_float("0.5") == 0.5 and A.non_negative_float("0") == 0.0
    for fn, bad in [(A.positive_int, "0"), (A.positive_int, "-5"), (A.positive_int, "1.5"), (A.positive_int, "x"),
                    (A.non_negative_int, "-1"), (A.non_negative_int, ""), (A.positive_float, "0"),
                    (A.positive_float, "nan"), (A.positive_float, "inf"), (A.non_negative_float, "-1e-9"),
                    (A.non_negative_float, "x")]:
        with pytest.raises(argparse.ArgumentTypeError, match="^expected "):
            fn(bad)
    from rovtune import harness

    assert harness.positive_int is A.positive_int  # one validator, re-exported for old imports


def test_output_dir(tmp_path):
    import argparse
    import os

    from rovtune.argtypes import output_dir

    f = tmp_path / "file"
    f.write_text("x")
    assert output_dir(str(tmp_path)) == str(tmp_path)
    assert output_dir(str(tmp_path / "a" / "b")) == str(tmp_path / "a" / "b")
    assert not (tmp_path / "a").exists()  # checked, not created
    with pytest.raises(argparse.ArgumentTypeError, match="not a directory"):
        output_dir(str(f / "x"))
    with pytest.raises(argparse.ArgumentTypeError, match="exists and is not a directory"):
        output_dir(str(f))
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):  # root: the directory is writable after all
            assert output_dir(str(ro / "x")) == str(ro / "x")
        else:
            with pytest.raises(argparse.ArgumentTypeError, match="permission denied"):
                output_dir(str(ro / "x"))
            with pytest.raises(argparse.ArgumentTypeError, match="permission denied"):
                output_dir(str(ro))
    finally:
        ro.chmod(0o700)


def test_one_line_joins_native_multi_line_messages():
    toml_error = ('s.toml: TOML parse error at line 1, column 21\n  |\n1 | name = "unterminated\n'
                  '  |                     ^\ninvalid basic string, expected `"`\n')
    assert cli.one_line(toml_error) == 's.toml: TOML parse error at line 1, column 21: invalid basic string, expected `"`'
    serde_error = "s.toml: invalid type: integer `3`, expected a string\nin `name`\n"
    assert cli.one_line(serde_error) == "s.toml: invalid type: integer `3`, expected a string in `name`"
    assert cli.one_line("plain") == "plain"


def test_suite_error_is_one_line_in_process(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x\n')
    assert cli.main(["evaluate", "--suite", str(bad), "--policy", "paper", "--out", str(tmp_path / "o")]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("rovtune evaluate: error: ") and "bad.toml" in err[0], err


@pytest.mark.parametrize("module", ["rovtune.cli", "rovtune.train"])
def test_train_default_out_folder_is_locked(module, tmp_path):
    """``rovtune train`` without ``--out`` writes ``logs/{algo}_s{seed}``: that folder is locked
    like an explicit ``--out`` (a second writer is refused, exit 2, nothing written), also for
    ``python -m rovtune.train``."""
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "logs" / "ppo_s3"
    code = (f"from rovtune.outputs import output_lock\nimport sys\n"
            f"with output_lock({str(out)!r}, 'rovtune train holder-test'):\n"
            f"    print('locked', flush=True)\n    sys.stdin.readline()\n")
    holder = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        before = sorted(p.name for p in out.iterdir())
        argv = ["--seed", "3", "--timesteps", "64", "--eval-episodes", "0", "--no-progress", "--no-tensorboard"]
        if module == "rovtune.cli":
            argv = ["train", *argv]
        r = subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, text=True, timeout=300,
                           cwd=tmp_path)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert "in use by another rovtune process" in lines[-1] and "holder-test" in lines[-1], r.stderr
        assert sorted(p.name for p in out.iterdir()) == before
    finally:
        holder.communicate("\n", timeout=30)
