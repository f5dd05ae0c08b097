"""``agents/scripts/gain_trajectory.py``: the gains it records are those the engine ran (a
constant policy's are its constant at every decision), its episode metric equals the harness's
for the same episode and policy, and it writes the figure and the data."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import rovtune as rt  # noqa: E402
from rovtune.harness import evaluate, read_episodes  # noqa: E402

import repo_scripts  # noqa: E402


@pytest.fixture(scope="module")
def script():
    return repo_scripts.load("agents/scripts/gain_trajectory.py")


def test_trajectories_match_the_harness(script, tmp_path):
    out = tmp_path / "fig"
    assert script.main(["--out", str(out), "--suite", "test", "--episode", "2",
                        "--policies", "paper,learned=sb3:ppo_fuzzy_tuner"]) == 0
    assert (out / "gain_trajectory.png").stat().st_size > 0
    data = json.loads((out / "gain_trajectory.json").read_text())
    paper = np.asarray(data["paper"]["gains"])
    assert np.array_equal(paper, np.tile(rt.paper_gains(), (len(paper), 1)))
    learned = np.asarray(data["learned"]["gains"])
    assert learned.shape == paper.shape and np.ptp(learned[:, 0]) > 0  # K retuned online
    assert np.all(np.diff(data["learned"]["time"]) > 0)
    suite = rt.Suite.builtin("test").with_overrides({"episodes": 3})
    for name, spec in (("paper", "paper"), ("learned", "sb3:ppo_fuzzy_tuner")):
        evaluate(suite, spec, tmp_path / name, batch_size=3, threads=1, progress=False, plots=False)
        iae = read_episodes(tmp_path / name / "episodes.csv")["iae_cross_track"][2]
        assert data[name]["iae_cross_track"] == pytest.approx(float(iae), rel=1e-12)
