"""Self-checks of the pure-Python reference ``tests/reference_spec.py`` (no native module).

These tests check the reference against the paper, against docs/model.md and CONVENTIONS formulas written a
second way, and against identities that hold exactly (mirror symmetry, straight running) or in
a stated limit (fuzzy P+ID -> PID). They do not import ``rovtune``. Whole file: a few seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference_spec as ref

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def paper():
    return {c: ref.reference_trace(controller=c) for c in ("fuzzy", "pid")}


# --- helpers ---------------------------------------------------------------------------------
def test_wrap_range_and_edges():
    assert ref.wrap(math.pi) == math.pi
    assert ref.wrap(-math.pi) == math.pi
    assert ref.wrap(0.0) == 0.0
    for a in np.linspace(-20.0, 20.0, 4001):
        w = ref.wrap(float(a))
        assert -math.pi < w <= math.pi
        k = (a - w) / (2.0 * math.pi)
        assert abs(k - round(k)) < 1e-12


def test_sign_and_sigmoid():
    assert ref.sign(0.0) == 1.0 and ref.sign(-1e-300) == -1.0 and ref.sign(3.0) == 1.0
    assert ref.bipolar_sigmoid(0.0) == 0.0
    assert ref.bipolar_sigmoid(-1e6) == -1.0 and ref.bipolar_sigmoid(1e6) == 1.0
    for x in np.linspace(-30.0, 30.0, 601):
        assert ref.bipolar_sigmoid(float(x)) == pytest.approx(math.tanh(x / 2.0), abs=1e-15)


def test_mass_matrix_solve_matches_numpy():
    rng = np.random.default_rng(1)
    a = np.array(ref.MASS_MATRIX)
    assert np.linalg.det(a) > 0.0
    for _ in range(20):
        b = rng.normal(size=3) * 10.0
        np.testing.assert_allclose(ref.solve3(ref.MASS_MATRIX, tuple(b)), np.linalg.solve(a, b), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_circle_geometry(direction):
    """P(s) on the circle centred (0, +-R); tangent = dP/ds direction; curvature = dpsi/ds."""
    R = 24.0
    p = ref.CirclePath(R, direction)
    cy = R if direction == "cw" else -R
    assert p.point(0.0) == (0.0, 0.0) and p.tangent(0.0) == 0.0
    h = 1e-5
    for s in np.linspace(0.0, p.length, 97)[:-1]:
        s = float(s)
        x, y = p.point(s)
        assert math.hypot(x, y - cy) == pytest.approx(R, abs=1e-12)
        x1, y1 = p.point(s + h)
        x0, y0 = p.point(s - h)
        dx, dy = (x1 - x0) / (2 * h), (y1 - y0) / (2 * h)
        assert math.hypot(dx, dy) == pytest.approx(1.0, abs=1e-8)  # arc-length parametrised
        assert ref.wrap(math.atan2(dy, dx) - p.tangent(s)) == pytest.approx(0.0, abs=1e-8)
        assert (p.tangent(s + h) - p.tangent(s - h)) / (2 * h) == pytest.approx(p.curvature(s))
    assert p.curvature(0.0) == (1.0 / R if direction == "cw" else -1.0 / R)


# --- the paper scenario (docs/model.md section 7) -------------------------------------------------------
def test_paper_start_and_shapes(paper):
    tr = paper["fuzzy"]
    for key in ref.TRACE_KEYS:
        assert tr[key].shape == (1000,), key
        assert np.all(np.isfinite(tr[key])), key
    np.testing.assert_array_equal(tr["t"], np.arange(1000) * 0.1)
    assert (tr["x"][0], tr["y"][0], tr["psi"][0]) == (-5.0, 0.0, 0.0)
    assert (tr["u"][0], tr["v"][0], tr["r"][0], tr["s"][0]) == (0.0, 0.0, 0.0, 0.0)
    assert (tr["l_t"][0], tr["l_n"][0]) == (-5.0, 0.0)
    assert tr["e_dot"][0] == 0.0
    assert np.all(tr["u_cmd"] == 1.5)
    assert np.all(tr["current_x"] == 0.0) and np.all(tr["current_y"] == 0.0)
    assert np.all(np.abs(tr["rudder"]) <= ref.RUDDER_LIMIT)
    assert np.all(np.abs(tr["tau_x"]) <= ref.SURGE_FORCE_LIMIT)
    assert np.all((tr["s"] >= 0.0) & (tr["s"] < 2 * math.pi * 24.0))
    assert np.all((tr["psi"] > -math.pi) & (tr["psi"] <= math.pi))


def test_paper_fuzzy_beats_pid(paper):
    """The paper's claim: the hybrid fuzzy P+ID follows the circle more closely than the PID."""
    mf, mp = paper["fuzzy"]["metrics"], paper["pid"]["metrics"]
    assert mf["iae_cross_track"] < mp["iae_cross_track"]
    assert mf["rms_cross_track"] < mp["rms_cross_track"]
    assert mf["rms_heading_error"] < mp["rms_heading_error"]
    for m in (mf, mp):
        assert m["success"] == 1.0 and m["converge_time"] == 0.0 and m["max_cross_track"] < 0.5


def test_paper_steady_state_sanity(paper):
    """After the transient the vehicle holds the circle at about u_cmd with r ~ u / R."""
    tr = paper["fuzzy"]
    late = slice(600, None)
    assert np.max(np.abs(tr["l_n"][late])) < 0.2
    assert np.max(np.abs(tr["l_t"][late])) < 0.05
    assert np.mean(tr["u"][late]) == pytest.approx(1.5, rel=0.03)
    assert np.mean(tr["r"][late]) == pytest.approx(1.5 / 24.0, rel=0.1)
    # the vehicle is near the circle centred at (0, 24)
    dist = np.hypot(tr["x"][late], tr["y"][late] - 24.0)
    assert np.max(np.abs(dist - 24.0)) < 0.25
    # the virtual target runs at about the ground speed
    assert np.mean(tr["V_t"][late]) == pytest.approx(1.5, rel=0.05)


def test_guidance_identities(paper):
    """e = wrap(psi_c - psi) equals wrap(psi_a - psi_ws) (docs/model.md section 4); errors recomputed."""
    for tr in paper.values():
        alt = np.array([ref.wrap(a - w) for a, w in zip(tr["psi_a"], tr["psi_ws"])])
        np.testing.assert_allclose(tr["heading_error"], alt, rtol=0, atol=1e-12)
        px = np.sin(tr["kappa"] * tr["s"]) / tr["kappa"]
        py = (1 - np.cos(tr["kappa"] * tr["s"])) / tr["kappa"]
        c, s = np.cos(tr["psi_sf"]), np.sin(tr["psi_sf"])
        np.testing.assert_allclose(tr["l_t"], c * (tr["x"] - px) + s * (tr["y"] - py), atol=1e-12)
        np.testing.assert_allclose(tr["l_n"], -s * (tr["x"] - px) + c * (tr["y"] - py), atol=1e-12)
        # the trace's rudder is the clipped, sign-flipped controller output
        np.testing.assert_array_equal(tr["rudder"], np.clip(-tr["o"], -ref.RUDDER_LIMIT, ref.RUDDER_LIMIT))
        # the virtual-target update (docs/model.md section 4) reproduces the next s (mod L)
        L = 2 * math.pi * 24.0
        s_next = tr["s"][:-1] + 0.1 * (tr["V_t"][:-1] * np.cos(tr["psi_ws"][:-1]) + tr["l_t"][:-1])
        d = (s_next - tr["s"][1:]) / L
        np.testing.assert_allclose(d - np.round(d), 0.0, atol=1e-12)


def test_pid_output_formula(paper):
    """eq. 8 evaluated from the trace: o = Kp e + KI I - KD r, I = cumulative sum of e T."""
    tr = paper["pid"]
    integral = np.cumsum(tr["heading_error"] * 0.1)
    np.testing.assert_allclose(tr["integral"], integral, atol=1e-12)
    np.testing.assert_allclose(tr["o"], 2.0 * tr["heading_error"] + 1.0 * integral - 2.2 * tr["r"], atol=1e-12)


def test_fuzzy_output_formula(paper):
    """eq. 9 evaluated from the trace with e_dot = wrap(e(k) - e(k-1)) / T."""
    tr = paper["fuzzy"]
    e = tr["heading_error"]
    e_dot = np.concatenate([[0.0], np.array([ref.wrap(b - a) for a, b in zip(e[:-1], e[1:])]) / 0.1])
    np.testing.assert_allclose(tr["e_dot"], e_dot, atol=1e-9)
    s_star = (0.9 * e + 0.1 * e_dot) / (10 * DEG)
    ef = 2.0 / (1.0 + np.exp(-5.0 * s_star)) - 1.0
    o = 2.0 * 0.35 * ef + np.cumsum(e * 0.1) - 2.2 * tr["r"]
    np.testing.assert_allclose(tr["o"], o, atol=1e-12)


# --- identities --------------------------------------------------------------------------------
def test_straight_run_on_line():
    """On a line, starting on it heading north, with no disturbance: exactly straight north."""
    tr = ref.reference_trace(path="line", paper_force=0.0, duration=20.0)
    for key in ("y", "psi", "v", "r", "l_n", "rudder", "heading_error", "integral", "beta"):
        assert np.all(tr[key] == 0.0), key
    assert tr["u"][-1] == pytest.approx(1.5, abs=1e-3)
    assert np.all(np.diff(tr["x"]) >= 0.0)
    # surge starts saturated: (m - X_udot) k_u u_cmd > 20 N
    assert tr["tau_x"][0] == ref.SURGE_FORCE_LIMIT
    np.testing.assert_allclose(tr["x"], tr["s"] + tr["l_t"], atol=1e-12)


@pytest.mark.parametrize("controller", ["fuzzy", "pid"])
def test_ccw_is_mirror_of_cw(controller):
    """Without the (asymmetric) paper force, the ccw circle is the mirror image y -> -y."""
    kw = dict(controller=controller, paper_force=0.0, lateral_offset=2.0, heading_error=10 * DEG, paper_mode=False)
    a = ref.reference_trace(direction="cw", **kw)
    kw.update(lateral_offset=-2.0, heading_error=-10 * DEG)
    b = ref.reference_trace(direction="ccw", **kw)
    for key in ("x", "u", "s", "l_t", "V_t", "tau_x", "t"):
        np.testing.assert_allclose(b[key], a[key], atol=1e-9, err_msg=key)
    for key in ("y", "psi", "v", "r", "l_n", "beta", "psi_ws", "psi_a", "heading_error", "o", "rudder", "integral", "kappa"):
        np.testing.assert_allclose(b[key], -a[key], atol=1e-9, err_msg=key)
    np.testing.assert_allclose(b["psi_sf"] % (2 * math.pi), (-a["psi_sf"]) % (2 * math.pi), atol=1e-9)
    for name in ("iae_cross_track", "rudder_effort", "rudder_variation", "saturation_fraction"):
        assert b["metrics"][name] == pytest.approx(a["metrics"][name], rel=1e-9)


def test_fuzzy_tends_to_pid():
    """2/(1+exp(-x)) - 1 = x/2 + O(x^3): with lambda = 1 and Kp Gu K / (2 Ge) = Kp the fuzzy P
    term becomes Kp e (relative error ~ (K e / Ge)^2 / 12 = (2 e / Gu)^2 / 12)."""
    K, Gu = 1.0, 1e4
    gains = dict(ref.PAPER_GAINS, K=K, lam=1.0, Gu=Gu, Ge=K * Gu / 2.0)
    a = ref.reference_trace(controller="fuzzy", gains=gains, duration=30.0)
    b = ref.reference_trace(controller="pid", duration=30.0)
    for key in ("x", "y", "psi", "u", "v", "r", "l_n", "o", "rudder"):
        np.testing.assert_allclose(a[key], b[key], atol=1e-6, err_msg=key)


def test_rk4_converges_fourth_order():
    """Halving the RK4 substep shrinks the difference to a fine solution ~16x (ZOH inputs)."""
    kw = dict(duration=10.0, lateral_offset=2.0, paper_mode=False)
    fine = ref.reference_trace(n_sub=32, **kw)
    err = {}
    for n in (2, 4):
        tr = ref.reference_trace(n_sub=n, **kw)
        err[n] = max(np.max(np.abs(tr[k] - fine[k])) for k in ("x", "y", "u", "v", "r"))
    assert err[4] < err[2] / 8.0
    assert err[4] < 1e-5


def test_speed_step_switches_at_step_time():
    tr = ref.reference_trace(step_time=50.0, u_cmd_after=1.0)
    k = int(np.argmax(tr["u_cmd"] == 1.0))
    assert k == 500 and tr["t"][k] == 50.0
    assert np.all(tr["u_cmd"][:500] == 1.5) and np.all(tr["u_cmd"][500:] == 1.0)
    assert tr["tau_x"][500] == -ref.SURGE_FORCE_LIMIT
    assert np.mean(tr["u"][700:]) == pytest.approx(1.0, rel=0.03)


def test_constant_current_enters_ground_velocity():
    V, chi = 0.3, 60 * DEG
    tr = ref.reference_trace(current_speed=V, current_direction=chi, paper_mode=False)
    assert np.all(tr["current_x"] == V * math.cos(chi)) and np.all(tr["current_y"] == V * math.sin(chi))
    # at rest, the ground velocity is the current
    assert tr["V_t"][0] == pytest.approx(V, abs=1e-15)
    assert tr["beta"][0] == pytest.approx(chi, abs=1e-12)  # psi = 0: body = earth frame
    # finite-difference ground velocity ~ R(psi) [u, v] + current (midpoint rule)
    dx = np.diff(tr["x"]) / 0.1
    vx = np.cos(tr["psi"]) * tr["u"] - np.sin(tr["psi"]) * tr["v"] + tr["current_x"]
    np.testing.assert_allclose(dx[200:], 0.5 * (vx[200:-1] + vx[201:]), atol=5e-3)
    assert tr["metrics"]["success"] == 1.0


def test_windup_in_paper_mode_and_anti_windup_fix():
    """docs/model.md section 5: from a few metres to the side, paper mode winds up and circles for ever;
    the conditional-integration anti-windup recovers."""
    kw = dict(lateral_offset=8.0)
    for controller in ("fuzzy", "pid"):
        wound = ref.reference_trace(controller=controller, paper_mode=True, **kw)["metrics"]
        fixed = ref.reference_trace(controller=controller, paper_mode=False, **kw)["metrics"]
        assert wound["success"] == 0.0 and math.isnan(wound["converge_time"])
        assert wound["saturation_fraction"] > 0.9
        assert fixed["success"] == 1.0 and 0.0 < fixed["converge_time"] < 30.0


def test_metrics_definitions():
    T = 0.1
    l_n = [0.0, 1.0, -0.6, 0.4, 0.1]
    l_t = [-2.0, 1.0, 0.0, 0.0, 0.5]
    e = [0.1, -0.2, 0.0, 0.3, 0.0]
    d = [0.0, 0.2, -0.2, 0.1, 0.1]
    sat = [False, True, True, False, False]
    m = ref.compute_metrics(l_n, l_t, e, d, sat, T)
    assert m["iae_cross_track"] == pytest.approx(2.1 * T)
    assert m["rms_cross_track"] == pytest.approx(math.sqrt((1 + 0.36 + 0.16 + 0.01) / 5))
    assert m["max_cross_track"] == 1.0
    assert m["iae_along_track"] == pytest.approx(3.5 * T)
    assert m["rms_heading_error"] == pytest.approx(math.sqrt(0.14 / 5))
    assert m["rudder_effort"] == pytest.approx(0.1 * T)
    assert m["rudder_variation"] == pytest.approx(0.2 + 0.4 + 0.3 + 0.0)
    assert m["saturation_fraction"] == pytest.approx(0.4)
    assert m["converge_time"] == pytest.approx(0.3)  # k_last = 2
    assert m["success"] == 1.0 and m["diverged"] == 0.0 and m["duration"] == pytest.approx(0.5)
    m = ref.compute_metrics([0.1, 0.2], [0, 0], [0, 0], [0, 0], [False, False], T)
    assert m["converge_time"] == 0.0 and m["success"] == 1.0
    m = ref.compute_metrics([0.1, 0.5], [0, 0], [0, 0], [0, 0], [False, False], T)
    assert math.isnan(m["converge_time"]) and m["success"] == 0.0
    m = ref.compute_metrics([0.1, 0.2], [0, 0], [0, 0], [0, 0], [False, False], T, diverged=True)
    assert m["success"] == 0.0 and m["diverged"] == 1.0


def test_corridor_ends_episode():
    tr = ref.reference_trace(lateral_offset=8.0, corridor=9.0)
    n = len(tr["t"])
    assert n < 1000 and abs(tr["l_n"][-1]) > 9.0 and np.all(np.abs(tr["l_n"][:-1]) <= 9.0)
    assert tr["metrics"]["diverged"] == 1.0 and tr["metrics"]["success"] == 0.0
    assert tr["metrics"]["duration"] == pytest.approx(n * 0.1)
