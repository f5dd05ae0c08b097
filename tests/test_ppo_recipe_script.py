"""``agents/scripts/ppo_recipe.py`` at a tiny budget: PPO variants of the shipped recipe, the best
validated policy saved as a safe folder (with the privileged inputs for ``--privileged``) that
the harness evaluates (``sb3:FOLDER``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import rovtune as rt  # noqa: E402
from rovtune.privileged import PRIVILEGED_DIM  # noqa: E402

import repo_scripts  # noqa: E402


@pytest.fixture(scope="module")
def script():
    return repo_scripts.load("agents/scripts/ppo_recipe.py")


@pytest.fixture(scope="module")
def run(script, tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo_recipe")
    assert script.main(["--out", str(out), "--timesteps", "3200", "--num-envs", "16", "--val-every", "1600",
                        "--val-episodes", "4", "--privileged", "--paired-baseline"]) == 0
    return out


def test_the_best_validated_policy_is_saved_with_privileged_inputs(run):
    log = json.loads((run / "log.json").read_text())
    values = [v for _, v in log["history"]]
    assert len(values) >= 3  # at the start, during training and at the end
    assert all(np.isfinite(values))
    assert log["best_validation"] == min(values)
    assert log["best_step"] in [s for s, _ in log["history"]]
    model = json.loads((run / "best" / "model.json").read_text())
    assert model["features"] == {"window": 1, "privileged": True}
    obs_dim = rt.Engine(rt.Suite.builtin("train"), 1).obs_dim
    stats = json.loads((run / "best" / "normalization.json").read_text())
    assert len(stats["obs_rms"]["mean"]) == obs_dim + PRIVILEGED_DIM


def test_the_harness_runs_the_saved_policy(run, tmp_path):
    from rovtune.harness import evaluate, read_episodes
    from rovtune.policies import make_policy

    spec = f"sb3:{run / 'best'}"
    assert make_policy(spec).describe()["features"]["privileged"] is True
    suite = rt.Suite.builtin("test").with_overrides({"episodes": 3})
    evaluate(suite, spec, tmp_path / "eval", batch_size=3, threads=1, progress=False, plots=False)
    iae = read_episodes(tmp_path / "eval" / "episodes.csv")["iae_cross_track"]
    assert len(iae) == 3 and np.isfinite(iae).all()
