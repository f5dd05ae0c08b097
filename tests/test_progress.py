"""Progress output: a live bar on a terminal, whole lines elsewhere (no carriage returns)."""

from __future__ import annotations

import io
import subprocess
import sys

import pytest

from rovtune import progress


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_line_progress_writes_one_line_per_tenth_and_the_end(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    bar = progress.bar(100, 0, "paper on test", True)
    assert isinstance(bar, progress.LineProgress)
    for _ in range(34):
        bar.update(3)  # 102 > 100 at the end: the last update still reports
    bar.close()
    text = err.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert lines[0] == "paper on test: 12/100 (12 %)"
    assert lines[-1] == "paper on test: 102/100 (102 %)"
    assert 9 <= len(lines) <= 11


def test_resumed_line_progress_starts_with_what_is_done(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    bar = progress.bar(10, 4, "x", True)
    bar.update(6)
    assert err.getvalue().splitlines() == ["x: 4/10 (40 %)", "x: 10/10 (100 %)"]


def test_disabled_progress_writes_nothing(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    bar = progress.bar(10, 0, "x", False)
    bar.update(10)
    bar.close()
    assert err.getvalue() == ""


def test_status_redraws_only_on_a_terminal(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    progress.status("a")
    assert err.getvalue() == "a\n"
    tty = _Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    progress.status("b")
    assert tty.getvalue() == "\rb"


@pytest.mark.parametrize("cmd", [
    ["evaluate", "--suite", "test", "--episodes", "6", "--policy", "paper", "--no-plots", "--batch-size", "2"],
    ["tune", "--suite", "test", "--method", "cma", "--budget", "80", "--episodes", "4", "--validate", "4"],
])
def test_cli_progress_off_a_terminal_has_no_carriage_returns(tmp_path, cmd):
    r = subprocess.run([sys.executable, "-m", "rovtune", *cmd, "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stderr
    assert r.stderr.strip(), "progress lines expected on stderr"
