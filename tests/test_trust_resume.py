"""Resume checks content (suite with its vehicle, policy inputs, package
version, engine build), refuses folders it cannot trust, repairs a cut episodes.csv,
one writer per output folder, and a rerun leaves no stale outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

import rovtune as rt
from rovtune import harness
from rovtune.outputs import HOLDER_NAME, OutputError, output_lock

EPISODES = 6


def _eval(suite, policy, out, **kw):
    kw.setdefault("progress", False)
    kw.setdefault("plots", False)
    kw.setdefault("log", lambda msg: None)
    return harness.evaluate(str(suite), policy, out, **kw)


def cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "rovtune.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("suite") / "small.toml"
    p.write_text(rt.Suite.builtin("test").with_overrides({"episodes": EPISODES}).to_toml())
    return p


@pytest.fixture(scope="module")
def reference(suite_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    _eval(suite_file, "paper", out)
    return (out / "episodes.csv").read_bytes()


def _interrupted(suite_file, out, reference, keep_rows=3):
    """A folder as a killed run leaves it: run.json and a part file with ``keep_rows`` rows."""
    _eval(suite_file, "paper", out)
    lines = reference.decode().splitlines(keepends=True)
    (out / "episodes.csv").unlink()
    (out / "episodes.part.csv").write_text("".join(lines[:1 + keep_rows]))


# --------------------------------------------------------------------------- identity


def test_run_json_records_the_identity(suite_file, tmp_path):
    _eval(suite_file, "paper", tmp_path)
    ident = json.loads((tmp_path / "run.json").read_text())["identity"]
    for key in ("format", "columns", "suite", "vehicle", "episodes", "base_seed", "engine_kwargs",
                "package_version", "engine_build"):
        assert key in ident
    assert any(k.startswith("policy.") for k in ident)
    assert ident["package_version"] == rt.__version__


def test_resume_refuses_a_changed_vehicle_file(tmp_path):
    veh = tmp_path / "veh.toml"
    text = rt.Vehicle.builtin("remus100").to_toml()
    assert "Izz = 3.45" in text
    veh.write_text(text)
    suite = tmp_path / "s.toml"
    suite.write_text(rt.Suite.builtin("test").with_overrides({"episodes": 4}).to_toml()
                     .replace('vehicle = "remus100"', f'vehicle = "{veh}"'))
    out = tmp_path / "o"
    _eval(suite, "paper", out)
    (out / "episodes.csv").unlink()  # as if interrupted
    veh.write_text(text.replace("Izz = 3.45", "Izz = 3.5"))
    with pytest.raises(harness.HarnessError, match=r"changed: vehicle\)"):
        _eval(suite, "paper", out, resume=True)


def test_resume_refuses_a_gains_file_whose_content_changed(suite_file, tmp_path):
    g = tmp_path / "gains.json"
    g.write_text(json.dumps({"gains": {"K": 5.5}}))
    out = tmp_path / "o"
    _eval(suite_file, f"optimized:{g}", out)
    g.write_text(json.dumps({"gains": {"K": 5.6}}))
    with pytest.raises(harness.HarnessError, match=r"changed: .*policy\.gains") as e:
        _eval(suite_file, f"optimized:{g}", out, resume=True)
    assert "suite" not in str(e.value) and "vehicle" not in str(e.value)


def test_resume_names_exactly_the_changed_fields(suite_file, tmp_path, monkeypatch):
    out = tmp_path / "o"
    _eval(suite_file, "paper", out)
    monkeypatch.setattr(harness, "_engine_build", "another-build")
    monkeypatch.setattr(rt, "__version__", "9.9.9")
    with pytest.raises(harness.HarnessError, match=r"\(changed: engine_build, package_version\)"):
        _eval(suite_file, "paper", out, resume=True)


def test_resume_refuses_other_episode_count_naming_only_episodes(suite_file, tmp_path):
    out = tmp_path / "o"
    _eval(suite_file, "paper", out)
    s = harness.load_suite(str(suite_file), EPISODES - 1)
    with pytest.raises(harness.HarnessError, match=r"\(changed: episodes\)"):
        harness.evaluate(s, "paper", out, resume=True, progress=False, plots=False, log=lambda m: None)


def test_resume_accepts_a_moved_but_identical_gains_file(suite_file, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"gains": {"K": 5.5}}))
    b.write_text(a.read_text())
    out = tmp_path / "o"
    _eval(suite_file, f"optimized:{a}", out)
    s = _eval(suite_file, f"optimized:{b}", out, resume=True)
    assert s["episodes_run"] == 0


# --------------------------------------------------------------------------- untrusted folders


def test_part_file_without_run_json_is_refused_and_kept(suite_file, reference, tmp_path):
    out = tmp_path / "o"
    _interrupted(suite_file, out, reference)
    (out / "run.json").unlink()
    before = (out / "episodes.part.csv").read_bytes()
    r = cli("evaluate", "--suite", suite_file, "--policy", "paper", "--out", out, "--no-plots", "--no-progress",
            "--resume")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no run.json" in lines[0] and "without --resume" in lines[0], r.stderr
    assert (out / "episodes.part.csv").read_bytes() == before


@pytest.mark.parametrize("garbage", [b"{\"format\": 2, \"ident", b"\xff\xfe garbage", b"[1, 2]"])
def test_garbled_run_json_is_refused_and_rows_kept(suite_file, reference, tmp_path, garbage):
    out = tmp_path / "o"
    _interrupted(suite_file, out, reference)
    (out / "run.json").write_bytes(garbage)
    before = (out / "episodes.part.csv").read_bytes()
    with pytest.raises(harness.HarnessError, match="run.json is unreadable.*to start over") as e:
        _eval(suite_file, "paper", out, resume=True)
    assert "changed" not in str(e.value)  # no field is blamed
    assert (out / "episodes.part.csv").read_bytes() == before


@pytest.mark.parametrize("cut", [-1, -7, -40])
def test_finished_csv_cut_mid_line_is_repaired(suite_file, reference, tmp_path, cut):
    out = tmp_path / "o"
    _eval(suite_file, "paper", out)
    (out / "episodes.csv").write_bytes(reference[:cut])  # cut inside the last row
    msgs = []
    s = _eval(suite_file, "paper", out, resume=True, batch_size=2, log=msgs.append)
    assert s["episodes_run"] == 1
    assert any("incomplete or damaged" in m for m in msgs)
    assert (out / "episodes.csv").read_bytes() == reference


def test_finished_csv_missing_rows_are_recomputed(suite_file, reference, tmp_path):
    out = tmp_path / "o"
    _eval(suite_file, "paper", out)
    lines = reference.decode().splitlines(keepends=True)
    (out / "episodes.csv").write_text("".join(lines[:3]))  # header + 2 rows, no part file
    s = _eval(suite_file, "paper", out, resume=True)
    assert s["episodes_run"] == EPISODES - 2
    assert (out / "episodes.csv").read_bytes() == reference


# --------------------------------------------------------------------------- one writer


def test_second_writer_is_refused_naming_folder_and_holder(suite_file, tmp_path):
    out = tmp_path / "o"
    code = (f"from rovtune.outputs import output_lock\nimport time, sys\n"
            f"with output_lock({str(out)!r}, 'rovtune evaluate holder-test'):\n"
            f"    print('locked', flush=True)\n    sys.stdin.readline()\n")
    holder = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert (out / HOLDER_NAME).exists()
        for cmd in (["evaluate", "--suite", suite_file, "--policy", "paper", "--no-plots"],
                    ["compare", "--suite", suite_file, "--policies", "pid", "--no-plots"],
                    ["tune", "--method", "cma", "--suite", suite_file, "--budget", "54", "--episodes", "2",
                     "--validate", "0", "--quiet"],
                    ["train", "--timesteps", "64", "--eval-episodes", "0", "--no-progress", "--no-tensorboard"],
                    ["reproduce", "--no-plots"]):
            r = cli(*cmd, "--out", out)
            assert r.returncode == 2, (cmd, r.stderr)
            lines = r.stderr.strip().splitlines()
            assert len(lines) == 1, r.stderr
            assert str(out) in lines[0] and f"pid {holder.pid}" in lines[0] and "holder-test" in lines[0]
        with pytest.raises(OutputError, match="in use by another rovtune process"):
            with output_lock(out):
                pass
    finally:
        holder.communicate("\n", timeout=30)
    assert not (out / HOLDER_NAME).exists()
    s = _eval(suite_file, "paper", out)  # free again
    assert s["episodes"] == EPISODES


def test_lock_is_released_when_the_holder_is_killed(suite_file, tmp_path):
    out = tmp_path / "o"
    code = (f"from rovtune.outputs import output_lock\nimport time\n"
            f"with output_lock({str(out)!r}):\n    print('locked', flush=True)\n    time.sleep(600)\n")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
    finally:
        holder.kill()
        holder.wait(timeout=30)
        holder.stdout.close()
    assert (out / HOLDER_NAME).exists()  # stale record left by the kill ...
    _eval(suite_file, "paper", out)  # ... but the OS released the lock
    assert not (out / HOLDER_NAME).exists()


def test_lock_is_reentrant_in_one_process(tmp_path):
    with output_lock(tmp_path / "o"):
        with output_lock(tmp_path / "o"):
            pass
        assert (tmp_path / "o" / HOLDER_NAME).exists()


def test_failed_command_leaves_no_new_folder(tmp_path):
    out = tmp_path / "new" / "deeper"
    r = cli("evaluate", "--suite", "test", "--policy", "bogus", "--out", out)
    assert r.returncode == 2
    assert not (tmp_path / "new").exists()


# --------------------------------------------------------------------------- stale outputs


def test_rerun_removes_outputs_it_does_not_rewrite(suite_file, tmp_path):
    out = tmp_path / "o"
    _eval(suite_file, "paper", out, plots=True, trajectories=1)
    assert (out / "iae_by_current.png").exists() and (out / "trajectories.png").exists()
    (out / "notes.txt").write_text("mine")
    _eval(suite_file, "pid", out, plots=False)
    assert not (out / "iae_by_current.png").exists() and not (out / "trajectories.png").exists()
    assert (out / "notes.txt").read_text() == "mine"
    rec = json.loads((out / "run.json").read_text())
    assert "iae_by_current.png" not in rec["outputs"] and "episodes.csv" in rec["outputs"]


def test_manifest_never_removes_files_outside_the_folder(suite_file, tmp_path):
    out = tmp_path / "o"
    _eval(suite_file, "paper", out)
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    rec = json.loads((out / "run.json").read_text())
    rec["outputs"] += ["../victim.txt", str(victim), "sub/../../victim.txt"]
    (out / "run.json").write_text(json.dumps(rec))
    _eval(suite_file, "paper", out)
    assert victim.read_text() == "keep"


def test_compare_rerun_removes_stale_plots_and_policy_folders(suite_file, tmp_path):
    from rovtune.compare import compare

    out = tmp_path / "c"
    compare(str(suite_file), "pid,oracle:8", out, progress=False, plots=True, log=lambda m: None)
    assert (out / "comparison.png").exists() and (out / "oracle_8").is_dir()
    (out / "mine.txt").write_text("x")
    compare(str(suite_file), "pid", out, progress=False, plots=False, log=lambda m: None)
    assert not (out / "comparison.png").exists() and not (out / "iae_by_current.png").exists()
    assert not (out / "oracle_8").exists()
    assert not (out / "pid" / "iae_by_current.png").exists()
    assert (out / "mine.txt").exists() and (out / "comparison.md").exists()


def test_reproduce_rerun_without_plots_removes_the_figures(tmp_path):
    from rovtune.reproduce import FIGURES, reproduce

    reproduce(tmp_path, plots=True)
    assert all((tmp_path / f).exists() for f in FIGURES)
    (tmp_path / "mine.png").write_bytes(b"x")
    reproduce(tmp_path, plots=False)
    assert not any((tmp_path / f).exists() for f in FIGURES)
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "mine.png").exists()


def test_failed_plot_write_leaves_no_tmp(tmp_path, monkeypatch):
    import matplotlib.figure

    from rovtune import plots

    def broken_savefig(self, fname, *a, **kw):
        with open(fname, "wb") as f:
            f.write(b"half a png")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", broken_savefig)
    with pytest.raises(OSError):
        plots.convergence({"cma": ([1, 2], [3.0, 2.0])}, tmp_path / "c.png")
    assert list(tmp_path.iterdir()) == []


def test_lock_refuses_another_thread_of_the_same_process(tmp_path):
    import threading

    errors = []

    def other():
        try:
            with output_lock(tmp_path / "o"):
                pass
        except OutputError as e:
            errors.append(str(e))

    with output_lock(tmp_path / "o"):
        t = threading.Thread(target=other)
        t.start()
        t.join()
    assert errors and "another thread" in errors[0]
    with output_lock(tmp_path / "o"):  # free again
        pass
