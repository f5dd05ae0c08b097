"""Every script in ``examples/`` runs with a tiny budget (its first argument) and prints what
it promises; the command-line forms their docstrings show work too.

Each runs in a fresh interpreter (``sys.executable``) in a temporary working directory, as a
user would run it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(args: list[str], cwd: Path, timeout: float = 600) -> str:
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, f"{args} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def test_every_example_has_a_test():
    tested = {"train_sb3", "custom_suite", "custom_schedule", "custom_policy", "train_rllib"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_custom_suite(tmp_path):
    out = _run([str(EXAMPLES / "custom_suite.py"), "3"], tmp_path)
    assert "suite my_circles: 3 episodes of 60 s" in out
    assert "paper " in out and "pid " in out and "success rate" in out
    assert (tmp_path / "my_circles.toml").exists()


def test_custom_schedule(tmp_path):
    out = _run([str(EXAMPLES / "custom_schedule.py"), "2"], tmp_path)
    lines = [line for line in out.splitlines() if "mean iae_cross_track" in line]
    assert [line.split()[0] for line in lines] == ["paper", "schedule"]
    assert lines[0] != lines[1]  # the schedule changes the gains


def test_custom_policy(tmp_path):
    out = _run([str(EXAMPLES / "custom_policy.py"), "2"], tmp_path)
    lines = [line for line in out.splitlines() if "mean iae_cross_track" in line]
    assert [line.split()[0] for line in lines] == ["paper", "CrossTrackBoost"]
    assert lines[0].split()[-3] != lines[1].split()[-3]


@pytest.mark.parametrize("spec", ["schedule:{ex}/custom_schedule.py:gains",
                                  "policy:{ex}/custom_policy.py:CrossTrackBoost"])
def test_cli_forms_in_the_docstrings(tmp_path, spec):
    policy = spec.format(ex=EXAMPLES)
    suite = tmp_path / "two.toml"
    import rovtune

    suite.write_text(rovtune.Suite.builtin("test").with_overrides({"episodes": 2}).to_toml())
    _run(["-m", "rovtune", "evaluate", "--suite", str(suite), "--policy", policy, "--out",
          str(tmp_path / "out"), "--no-progress", "--no-plots"], tmp_path)
    assert (tmp_path / "out" / "summary.json").exists()


def test_train_sb3(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = _run([str(EXAMPLES / "train_sb3.py"), "400"], tmp_path)
    assert out.count("iae_cross_track") == 3


def test_train_rllib(tmp_path):
    pytest.importorskip("ray.rllib")
    out = _run([str(EXAMPLES / "train_rllib.py"), "2"], tmp_path)
    assert "iteration 2: mean episode return" in out
    assert "return nan" not in out.splitlines()[-1]  # 2 x 50 steps: every env finished an episode
