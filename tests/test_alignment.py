"""Step-by-step alignment of the native simulator with the pure-Python reference.

For the paper scenario (``rovtune.Suite.builtin("paper")``, docs/model.md section 7) and variants of it
built with ``Suite.with_overrides`` (anti-windup on, a straight line, lateral offset plus
heading error, a wind-up case in paper mode, 4 RK4 substeps, a constant current, the
counter-clockwise circle, a commanded-speed step, other gains, and a combination), and for
both controllers, ``rovtune.trace_episode(suite, seed=0, gains, controller=...)`` must equal
``reference_spec.reference_trace(...)`` sample by sample, and the metrics must agree.

Tolerance, and why it is what it is:

* every trace key: ``|native - reference| <= 1e-9 * max(1, |reference|)``; angle keys
  (``psi``, ``psi_sf``, ``beta``, ``psi_ws``, ``psi_a``, ``heading_error``) are compared by
  their wrapped difference, so that a value at the +-pi seam is not a false alarm;
* metrics: relative ``1e-9`` (absolute ``1e-12`` near zero); ``converge_time`` NaN on both
  sides or equal within the same tolerance.

The native core evaluates ``sin``, ``cos``, ``exp`` and ``atan2`` with its own polynomial
kernels, accurate to about one ulp but not bit-identical to the C library that Python's
``math`` uses, and it orders some floating-point operations differently (for example the mass
matrix solve). So the two sides differ by ~1e-16 relative per operation. The closed loop
(stable in every variant, and saturated in the wind-up variant) amplifies a one-ulp change of
the start state to at most ~2e-13 over the 1000 samples (each test re-measures this with the
reference and requires < 1e-11), far below the tolerance; a modelling difference (a wrong sign, a
missing term, an off-by-one sample) shows up at 1e-4 or more. The tolerance is not to be
loosened to make a test pass: a failure reports the first differing sample, the keys that
differ there and both values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference_spec as ref
import rovtune

DEG = math.pi / 180.0
RTOL = 1e-9
ANGLE_KEYS = frozenset({"psi", "psi_sf", "beta", "psi_ws", "psi_a", "heading_error"})
SPEC_METRICS = (
    "iae_cross_track", "rms_cross_track", "max_cross_track", "iae_along_track",
    "rms_heading_error", "rudder_effort", "rudder_variation", "saturation_fraction",
    "converge_time", "success",
)  # fmt: skip

#: name -> (suite overrides of "paper", reference_trace keyword arguments)
VARIANTS: dict[str, tuple[dict, dict]] = {
    "paper": ({}, {}),
    "anti_windup": ({"paper_mode": False}, dict(paper_mode=False)),
    "line": ({"path.kinds": ["line"]}, dict(path="line")),
    "offset_heading": (
        {"paper_mode": False, "start.lateral_offset": 3.0, "start.heading_error_deg": 20.0},
        dict(paper_mode=False, lateral_offset=3.0, heading_error=20.0 * DEG),
    ),
    # paper mode from 8 m to port: the integral winds up and the vehicle circles (saturated)
    "windup": ({"start.lateral_offset": -8.0}, dict(lateral_offset=-8.0)),
    "substeps4": ({"substeps": 4}, dict(n_sub=4)),
    "current": (
        {
            "paper_mode": False, "current.speed": 0.3, "current.direction_deg": 60.0,
            "current.sigma_speed": 0.0, "current.sigma_direction": 0.0, "current.max_speed": 1.0,
        },
        dict(paper_mode=False, current_speed=0.3, current_direction=60.0 * DEG),
    ),  # fmt: skip
    "ccw": ({"path.direction": "ccw"}, dict(direction="ccw")),
    "speed_step": (
        {"speed.step_probability": 1.0, "speed.step_time": 50.0, "speed.u_cmd_after": 1.0},
        dict(step_time=50.0, u_cmd_after=1.0),
    ),
    "combined": (
        {
            "paper_mode": False, "path.size": 18.0, "path.direction": "ccw", "speed.u_cmd": 1.2,
            "substeps": 2, "start.along_offset": 2.0, "start.lateral_offset": -4.0,
            "start.heading_error_deg": -30.0, "disturbance.paper_force": 0.5,
            "current.speed": 0.2, "current.direction_deg": -135.0, "current.sigma_speed": 0.0,
            "current.sigma_direction": 0.0, "current.max_speed": 1.0,
            "speed.step_probability": 1.0, "speed.step_time": 40.0, "speed.u_cmd_after": 1.8,
        },
        dict(
            paper_mode=False, radius=18.0, direction="ccw", u_cmd=1.2, n_sub=2, along_offset=2.0,
            lateral_offset=-4.0, heading_error=-30.0 * DEG, paper_force=0.5, current_speed=0.2,
            current_direction=-135.0 * DEG, step_time=40.0, u_cmd_after=1.8,
        ),
    ),  # fmt: skip
}

OTHER_GAINS = dict(K=3.0, **{"lambda": 0.6}, Ge=20.0 * DEG, Gu=0.8, Kp=1.5, KI=0.4, KD=3.0, k_N=0.2, psi_l=1.2)


def gain_vector(gains: dict) -> np.ndarray:
    return np.array([gains[name] for name in rovtune.GAIN_NAMES], dtype=np.float64)


def assert_not_chaotic(reference: dict, **kwargs) -> None:
    """The tolerance is meaningful only if the loop does not amplify rounding: perturb the start
    heading by 1e-15 rad in the reference and require every trace key to move by < 1e-11."""
    kwargs = dict(kwargs)
    kwargs["heading_error"] = kwargs.get("heading_error", 0.0) + 1e-15
    perturbed = ref.reference_trace(**kwargs)
    worst = max(float(np.max(np.abs(perturbed[k] - reference[k]))) for k in ref.TRACE_KEYS)
    assert worst < 1e-11, f"reference is too sensitive for a 1e-9 comparison: {worst:.2e}"


def first_difference(native: dict, reference: dict, keys) -> str | None:
    """None when all keys agree within tolerance, else a report of the first differing sample."""
    first: dict[str, int] = {}
    for key in keys:
        a = np.asarray(native[key], dtype=np.float64)
        b = np.asarray(reference[key], dtype=np.float64)
        if a.shape != b.shape:
            return f"{key}: native shape {a.shape} != reference shape {b.shape}"
        d = a - b
        if key in ANGLE_KEYS:
            d = d - 2.0 * np.pi * np.round(d / (2.0 * np.pi))
        bad = ~(np.abs(d) <= RTOL * np.maximum(1.0, np.abs(b)))
        if bad.any():
            first[key] = int(np.argmax(bad))
    if not first:
        return None
    k = min(first.values())
    lines = [f"first differing sample k={k} (t={float(reference['t'][k]):.1f} s); keys differing there:"]
    for key in sorted(first, key=lambda q: (first[q], q)):
        if first[key] == k:
            a, b = float(native[key][k]), float(reference[key][k])
            lines.append(f"  {key}: native={a!r} reference={b!r} diff={a - b:.3e}")
    later = {q: j for q, j in first.items() if j > k}
    if later:
        lines.append("later first differences: " + ", ".join(f"{q}@{j}" for q, j in sorted(later.items(), key=lambda x: x[1])))
    return "\n".join(lines)


def metric_differences(native: dict, reference: dict) -> list[str]:
    out = []
    for name in SPEC_METRICS + ("diverged", "duration"):
        if name not in native:
            continue
        a, b = float(native[name]), float(reference[name])
        if math.isnan(a) and math.isnan(b):
            continue
        if not (abs(a - b) <= max(1e-12, RTOL * abs(b))):
            out.append(f"{name}: native={a!r} reference={b!r}")
    return out


@pytest.fixture(scope="module")
def paper_suite():
    return rovtune.Suite.builtin("paper")


def test_api_names_match_reference():
    assert tuple(rovtune.TRACE_NAMES) == ref.TRACE_KEYS
    assert set(SPEC_METRICS) <= set(rovtune.METRIC_NAMES)
    assert tuple(rovtune.GAIN_NAMES) == ("K", "lambda", "Ge", "Gu", "Kp", "KI", "KD", "k_N", "psi_l")


def test_paper_gains_are_the_papers():
    g = dict(zip(rovtune.GAIN_NAMES, rovtune.paper_gains()))
    expected = dict(K=5.0, Ge=10 * DEG, Gu=0.35, Kp=2.0, KI=1.0, KD=2.2, k_N=0.3, psi_l=math.pi / 2, **{"lambda": 0.9})
    for name, value in expected.items():
        assert g[name] == pytest.approx(value, rel=1e-15), name


@pytest.mark.parametrize("controller", ["fuzzy", "pid"])
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_trace_matches_reference(paper_suite, variant, controller):
    overrides, kwargs = VARIANTS[variant]
    suite = paper_suite.with_overrides(overrides) if overrides else paper_suite
    gains = rovtune.paper_gains()
    native = rovtune.trace_episode(suite, 0, gains, controller=controller)
    ref_kwargs = dict(controller=controller, gains=dict(zip(rovtune.GAIN_NAMES, gains)), **kwargs)
    reference = ref.reference_trace(**ref_kwargs)
    assert_not_chaotic(reference, **ref_kwargs)
    assert len(native["t"]) == len(reference["t"]), "number of recorded samples"
    report = first_difference(native, reference, ref.TRACE_KEYS)
    assert report is None, f"{variant}/{controller}: {report}"
    bad = metric_differences(native["metrics"], reference["metrics"])
    assert not bad, f"{variant}/{controller} metrics: " + "; ".join(bad)


@pytest.mark.parametrize("controller", ["fuzzy", "pid"])
def test_trace_matches_reference_other_gains(paper_suite, controller):
    suite = paper_suite.with_overrides({"paper_mode": False, "start.lateral_offset": 2.0})
    native = rovtune.trace_episode(suite, 0, gain_vector(OTHER_GAINS), controller=controller)
    ref_kwargs = dict(controller=controller, gains=OTHER_GAINS, paper_mode=False, lateral_offset=2.0)
    reference = ref.reference_trace(**ref_kwargs)
    assert_not_chaotic(reference, **ref_kwargs)
    report = first_difference(native, reference, ref.TRACE_KEYS)
    assert report is None, f"other gains/{controller}: {report}"
    bad = metric_differences(native["metrics"], reference["metrics"])
    assert not bad, "; ".join(bad)


def test_default_gains_are_paper_gains(paper_suite):
    a = rovtune.trace_episode(paper_suite, 0)
    b = rovtune.trace_episode(paper_suite, 0, rovtune.paper_gains())
    for key in ref.TRACE_KEYS:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_paper_scenario_fuzzy_beats_pid(paper_suite):
    fuzzy = rovtune.trace_episode(paper_suite, 0, controller="fuzzy")["metrics"]
    pid = rovtune.trace_episode(paper_suite, 0, controller="pid")["metrics"]
    assert fuzzy["iae_cross_track"] < pid["iae_cross_track"]


@pytest.mark.parametrize("threads", [1, 2])
def test_engine_run_gains_metrics_match_reference(paper_suite, threads):
    """The batch engine's fixed-gain path gives the reference's metrics in every env."""
    n = 3
    eng = rovtune.Engine(paper_suite, n, threads=threads, autoreset="disabled")
    try:
        eng.reset(seeds=np.arange(n, dtype=np.uint64))
        eng.run_gains(np.tile(rovtune.paper_gains(), (n, 1)))
        assert eng.done().all()
        metrics = eng.episode_metrics()
    finally:
        eng.close()
    reference = ref.reference_trace(gains=dict(zip(rovtune.GAIN_NAMES, rovtune.paper_gains())))["metrics"]
    for i in range(n):
        bad = metric_differences({k: v[i] for k, v in metrics.items()}, reference)
        assert not bad, f"env {i}: " + "; ".join(bad)
