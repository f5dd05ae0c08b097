"""Agreement of the vectorised NumPy baseline ``benchmarks/numpy_sim.py`` with the reference.

``numpy_sim`` is loaded by file path so that this test runs before the native module exists.
Each column of one batch is compared, sample by sample, with one pure-Python reference episode.
Tolerance: ``atol = 1e-9`` on every trace key and ``rtol = 1e-9`` on the metrics. Both sides use
libm-grade ``sin/cos/exp/atan2`` in double precision; they differ only in operation order (the
reference solves the mass matrix by Cramer's rule, numpy_sim multiplies by its inverse), and
the closed loop amplifies a one-ulp perturbation to at most ~1e-12 over 1000 samples.
"""

from __future__ import annotations

import importlib.util
import math
import pathlib

import numpy as np
import pytest

import reference_spec as ref

_PATH = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "numpy_sim.py"
_spec = importlib.util.spec_from_file_location("rovtune_numpy_sim_under_test", _PATH)
numpy_sim = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(numpy_sim)

DEG = math.pi / 180.0

# (radius, direction, u_cmd, lateral offset, heading error, paper force, current speed, dir)
CASES = [
    (24.0, 1.0, 1.5, 0.0, 0.0, 1.0, 0.0, 0.0),  # the paper scenario
    (15.0, -1.0, 1.2, 3.0, 20 * DEG, 0.5, 0.2, 60 * DEG),
    (40.0, 1.0, 2.0, -6.0, -30 * DEG, 1.5, 0.4, -120 * DEG),
]


@pytest.mark.parametrize("controller", ["fuzzy", "pid"])
@pytest.mark.parametrize("paper_mode", [True, False])
def test_numpy_sim_matches_reference(controller, paper_mode):
    cols = list(zip(*CASES))
    n_sub = 2 if paper_mode else 1
    out = numpy_sim.simulate(
        len(CASES), duration=60.0, n_sub=n_sub, radius=cols[0], direction=cols[1], u_cmd=cols[2],
        lateral_offset=cols[3], heading_error=cols[4], paper_force=cols[5], current_speed=cols[6],
        current_direction=cols[7], controller=controller, paper_mode=paper_mode, record=True,
    )  # fmt: skip
    assert out["control_steps"] == 600 * len(CASES)
    for j, (R, dirn, uc, lat, he, pf, cs, cd) in enumerate(CASES):
        tr = ref.reference_trace(
            controller=controller, radius=R, direction="cw" if dirn > 0 else "ccw", u_cmd=uc,
            lateral_offset=lat, heading_error=he, paper_force=pf, current_speed=cs,
            current_direction=cd, paper_mode=paper_mode, duration=60.0, n_sub=n_sub,
        )  # fmt: skip
        for key in ref.TRACE_KEYS:
            np.testing.assert_allclose(out["trace"][key][:, j], tr[key], rtol=0, atol=1e-9, err_msg=f"case {j} {key}")
        for key in numpy_sim.METRIC_KEYS:
            np.testing.assert_allclose(out[key][j], tr["metrics"][key], rtol=1e-9, atol=1e-12, err_msg=f"case {j} {key}")


def test_numpy_sim_large_batch_is_finite():
    rng = np.random.default_rng(0)
    n = 64
    out = numpy_sim.simulate(
        n, duration=5.0, radius=rng.uniform(15, 40, n), direction=rng.choice([-1.0, 1.0], n),
        u_cmd=rng.uniform(1, 2, n), lateral_offset=rng.uniform(-10, 10, n),
        heading_error=rng.uniform(-45, 45, n) * DEG, paper_mode=False,
    )  # fmt: skip
    for key in numpy_sim.METRIC_KEYS:
        assert out[key].shape == (n,)
    assert np.all(np.isfinite(out["iae_cross_track"]))


def test_per_vehicle_loop_matches_vectorised():
    """``simulate_per_vehicle`` (the straightforward loop, the bench's 1000x baseline) simulates
    the same episodes as the vectorised ``simulate``, one vehicle at a time."""
    cols = list(zip(*CASES))
    kw = dict(
        duration=20.0, radius=cols[0], direction=cols[1], u_cmd=cols[2], lateral_offset=cols[3],
        heading_error=cols[4], paper_force=cols[5], current_speed=cols[6], current_direction=cols[7],
        along_offset=-5.0, paper_mode=False, record=True,
    )  # fmt: skip
    vec = numpy_sim.simulate(len(CASES), **kw)
    loop = numpy_sim.simulate_per_vehicle(len(CASES), **kw)
    assert loop["control_steps"] == vec["control_steps"] == 200 * len(CASES)
    for key in numpy_sim.METRIC_KEYS:
        assert loop[key].shape == (len(CASES),)
        np.testing.assert_allclose(loop[key], vec[key], rtol=1e-9, atol=1e-12, err_msg=key)
    for key in numpy_sim.TRACE_KEYS:
        assert loop["trace"][key].shape == vec["trace"][key].shape == (200, len(CASES))
        np.testing.assert_allclose(loop["trace"][key], vec["trace"][key], rtol=0, atol=1e-9, err_msg=key)
    one = numpy_sim.simulate_per_vehicle(2, duration=1.0)  # scalar scenario arguments broadcast
    assert one["control_steps"] == 20 and one["iae_cross_track"].shape == (2,) and "trace" not in one


# --- the pure-Python single env (benchmarks/pure_env.py) ------------------------------------
_PPATH = _PATH.with_name("pure_env.py")
_pspec = importlib.util.spec_from_file_location("rovtune_pure_env_under_test", _PPATH)
pure_env = importlib.util.module_from_spec(_pspec)
_pspec.loader.exec_module(pure_env)


# the space is Box(-inf, inf) like the native environment's; Gymnasium's checker warns about that
@pytest.mark.filterwarnings("ignore:.*observation space (minimum|maximum) value is:UserWarning")
def test_pure_env_passes_gymnasium_checker():
    from gymnasium.utils.env_checker import check_env

    env = pure_env.PureFuzzyPidTuningEnv()
    check_env(env, skip_render_check=True)
    assert env.action_space.shape == (4,) and env.observation_space.shape == (len(pure_env.OBS_NAMES),)


def test_pure_env_action_map():
    lo = pure_env.map_action([-1, -1, -1, -1])
    hi = pure_env.map_action([1, 1, 1, 1])
    np.testing.assert_allclose(lo, (1.0, 0.0, 1 * DEG, 0.05), rtol=1e-12)
    np.testing.assert_allclose(hi, (12.0, 1.0, 45 * DEG, 1.5), rtol=1e-12)
    mid = pure_env.map_action([0, 0, 0, 0])
    np.testing.assert_allclose(mid, (math.sqrt(12.0), 0.5, math.sqrt(45) * DEG, math.sqrt(0.075)), rtol=1e-12)
    assert pure_env.map_action([5, -5, 5, -5]) == pure_env.map_action([1, -1, 1, -1])


def test_pure_env_matches_reference():
    """Fixed paper gains, a scenario forced after reset: the env's samples equal the reference's."""
    env = pure_env.PureFuzzyPidTuningEnv()
    env.reset(seed=3)
    R, lat, he, V, chi = 20.0, 4.0, 15 * DEG, 0.25, 100 * DEG
    env.kappa, env.length = -1.0 / R, 2 * math.pi * R
    env.u_cmd, env.pf = 1.3, 0.8
    env.cx, env.cy = V * math.cos(chi), V * math.sin(chi)
    env.state = [0.0, lat, he, 0.0, 0.0, 0.0]
    env._errors()
    g = ref.PAPER_GAINS
    action = [pure_env._unmap(a, lo, hi, log) for a, (lo, hi, log) in zip((g["K"], g["lam"], g["Ge"], g["Gu"]), pure_env.GAIN_RANGES)]
    tr = ref.reference_trace(
        radius=R, direction="ccw", u_cmd=1.3, along_offset=0.0, lateral_offset=lat, heading_error=he, paper_force=0.8,
        current_speed=V, current_direction=chi, paper_mode=False, duration=30.0,
    )  # fmt: skip
    for step in range(30):
        obs, reward, term, trunc, _ = env.step(action)
        k = 10 * (step + 1)
        if k < 300:
            assert obs[0] == pytest.approx(tr["l_n"][k] / 10.0, abs=1e-6)  # float32 observation
            assert env.g["l_n"] == pytest.approx(tr["l_n"][k], abs=1e-9)
            assert obs[14] == pytest.approx(np.mean(np.abs(tr["l_n"][k - 10:k])) / 10.0, abs=1e-6)
            assert obs[15] == pytest.approx(np.mean(tr["saturated"][k - 10:k]), abs=1e-6)
            assert obs[16] == pytest.approx(tr["integral"][k - 1] / ref.RUDDER_LIMIT, abs=1e-5)
            np.testing.assert_allclose(env.state, [tr[key][k] for key in ("x", "y", "psi", "u", "v", "r")], atol=1e-9)
        expected = -(np.mean(np.abs(tr["l_n"][k - 10:k])) + 0.1 * np.mean(tr["heading_error"][k - 10:k] ** 2)
                     + 0.01 * np.mean(tr["rudder"][k - 10:k] ** 2))  # fmt: skip
        assert reward == pytest.approx(expected, rel=1e-9)
        assert not term and not trunc
