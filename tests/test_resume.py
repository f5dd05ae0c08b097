"""Kill and resume: a ``rovtune evaluate`` subprocess killed mid-run, then resumed, finishes
with every episode exactly once and the same bytes as an uninterrupted run; a torn last
line of the part file is dropped; resuming someone else's results is refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

import rovtune as rt
from rovtune import harness

EPISODES = 24
BATCH = 2


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("suite")
    p = d / "small.toml"
    p.write_text(rt.Suite.builtin("test").with_overrides({"episodes": EPISODES}).to_toml())
    return p


@pytest.fixture(scope="module")
def reference(suite_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    harness.evaluate(str(suite_file), "paper", out, batch_size=EPISODES, progress=False, plots=False)
    return (out / "episodes.csv").read_bytes()


def _cmd(suite_file, out, *extra):
    return [sys.executable, "-m", "rovtune.cli", "evaluate", "--suite", str(suite_file), "--policy", "paper",
            "--out", str(out), "--batch-size", str(BATCH), "--no-plots", "--no-progress", *extra]


def test_kill_then_resume(suite_file, reference, tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, **{harness.DELAY_ENV: "0.25"})
    proc = subprocess.Popen(_cmd(suite_file, out), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    part = out / "episodes.part.csv"
    deadline = time.time() + 60
    try:
        while time.time() < deadline:
            if part.exists() and part.read_text().count("\n") >= 1 + 3 * BATCH:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.02)
        else:
            pytest.fail("the run made no progress")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    assert not (out / "episodes.csv").exists()
    done_before = part.read_text().count("\n") - 1
    assert 3 * BATCH <= done_before < EPISODES
    r = subprocess.run(_cmd(suite_file, out, "--resume"), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert f"{done_before} of {EPISODES} episodes already done" in r.stderr
    data = (out / "episodes.csv").read_bytes()
    assert data == reference
    eps = [int(line.split(",", 1)[0]) for line in data.decode().splitlines()[1:]]
    assert eps == list(range(EPISODES))
    assert not part.exists()


def test_torn_line_and_duplicates_dropped(suite_file, reference, tmp_path):
    out = tmp_path / "run"
    lines = reference.decode().splitlines(keepends=True)
    header, rows = lines[0], lines[1:]
    harness.evaluate(str(suite_file), "paper", out, batch_size=EPISODES, progress=False, plots=False)
    # fake an interrupted run: 5 rows (one repeated, out of order) and half a row
    (out / "episodes.csv").unlink()
    (out / "episodes.part.csv").write_text(header + rows[3] + rows[0] + rows[1] + rows[3] + rows[7] + rows[9][:17])
    s = harness.evaluate(str(suite_file), "paper", out, batch_size=5, resume=True, progress=False, plots=False)
    assert s["episodes_run"] == EPISODES - 4
    assert (out / "episodes.csv").read_bytes() == reference


def test_resume_of_finished_run_is_a_no_op(suite_file, reference, tmp_path):
    out = tmp_path / "run"
    harness.evaluate(str(suite_file), "paper", out, progress=False, plots=False)
    s = harness.evaluate(str(suite_file), "paper", out, resume=True, progress=False, plots=False)
    assert s["episodes_run"] == 0
    assert (out / "episodes.csv").read_bytes() == reference


def test_resume_refuses_other_run(suite_file, tmp_path):
    out = tmp_path / "run"
    harness.evaluate(str(suite_file), "paper", out, progress=False, plots=False)
    with pytest.raises(harness.HarnessError, match="different run"):
        harness.evaluate(str(suite_file), "pid", out, resume=True, progress=False, plots=False)
