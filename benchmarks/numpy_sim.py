"""NumPy simulators of the rovtune loop: the speed baselines of ``rovtune bench``.

:func:`simulate` is a vectorised NumPy implementation of the rovtune simulation loop (docs/model.md
sections 2-8) for ``N`` REMUS-100 vehicles following circle paths with fixed gains: hybrid fuzzy
P+ID (or PID) heading control, feedback-linearised surge control, the paper disturbance force, a
constant current, classical RK4 with zero-order-hold inputs, the virtual target, and the docs/model.md
section 8 metrics. Every quantity is an array of shape ``(N,)`` and every operation a NumPy
ufunc, the way one would write it without a native core. It is checked against the pure-Python
reference (``tests/test_numpy_sim.py``).

:func:`simulate_per_vehicle` is the *straightforward* NumPy loop: a Python loop over the
vehicles, each simulated on its own with the same NumPy code (``simulate(1, ...)``), i.e. one
vehicle stepped at a time. Its cost per vehicle does not shrink with ``N`` (NumPy's per-call
overhead is paid per vehicle and step), which is why ``rovtune bench`` uses it as the baseline of
its target "1000x faster per core than a straightforward pure-numpy implementation of the same
loop"; the vectorised :func:`simulate` at the same ``N`` is reported separately (it amortises
that overhead over the batch and is hundreds of times faster per vehicle at ``N = 4096``).

It lives in the repository's ``benchmarks/`` folder, not in the installed package: it serves
the benchmark and the tests only. It does not import the native module (``rovtune._core``), so it
can be loaded by file path before the extension is built (``rovtune.bench.load_baseline``,
``tests/test_numpy_sim.py``). Example (from the repository root)::

    import sys; sys.path.insert(0, "benchmarks")
    from numpy_sim import simulate, simulate_per_vehicle
    out = simulate(4096, duration=100.0)          # dict of metric arrays, shape (4096,)
    out = simulate(3, radius=[15, 24, 40], direction=[1, -1, 1], record=True)
    out["trace"]["l_n"].shape                      # (1000, 3)
    out = simulate_per_vehicle(8, duration=20.0)   # same results, one vehicle at a time
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "PAPER_GAINS", "VEHICLE", "simulate", "simulate_per_vehicle", "TRACE_KEYS", "METRIC_KEYS", "SCENARIO_ARGS",
]  # fmt: skip

#: REMUS-100 coefficients (docs/model.md section 2 table).
VEHICLE = dict(
    m=30.48, Izz=3.45, X_udot=-0.93, X_uu=-1.62, X_vr=35.5, X_rr=-1.93,
    Y_vdot=-35.5, Y_rdot=1.93, Y_vv=-1310.0, Y_rr=0.632, Y_uv=-28.6, Y_ur=5.22, Y_uudr=9.64,
    N_vdot=1.93, N_rdot=-4.88, N_vv=-3.18, N_rr=-94.0, N_uv=-24.0, N_ur=-2.0, N_uudr=-6.15,
    rudder_limit=math.radians(13.6), rudder_sign=-1.0, surge_force_limit=20.0,
)  # fmt: skip

#: The paper's gains (docs/model.md section 7), in the order of ``rovtune.GAIN_NAMES``.
PAPER_GAINS = dict(
    K=5.0, lam=0.9, Ge=10.0 * math.pi / 180.0, Gu=0.35, Kp=2.0, KI=1.0, KD=2.2, k_N=0.3,
    psi_l=math.pi / 2.0,
)  # fmt: skip

TRACE_KEYS = (
    "t", "x", "y", "psi", "u", "v", "r", "s", "l_t", "l_n", "psi_sf", "kappa", "beta",
    "psi_ws", "psi_a", "heading_error", "e_dot", "integral", "o", "rudder", "tau_x", "V_t",
    "current_x", "current_y", "u_cmd",
)  # fmt: skip

METRIC_KEYS = (
    "iae_cross_track", "rms_cross_track", "max_cross_track", "iae_along_track",
    "rms_heading_error", "rudder_effort", "rudder_variation", "saturation_fraction",
    "converge_time", "success",
)  # fmt: skip

#: Scenario arguments of :func:`simulate` that take one value per vehicle.
SCENARIO_ARGS = (
    "radius", "direction", "u_cmd", "along_offset", "lateral_offset", "heading_error",
    "paper_force", "current_speed", "current_direction",
)  # fmt: skip

K_S = 1.0
TWO_PI = 2.0 * np.pi


def wrap(a: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi] (CONVENTIONS "Angles")."""
    return a - TWO_PI * np.ceil((a - np.pi) / TWO_PI)


def _mass_inverse(p: dict) -> np.ndarray:
    mm = np.array(
        [
            [p["m"] - p["X_udot"], 0.0, 0.0],
            [0.0, p["m"] - p["Y_vdot"], -p["Y_rdot"]],
            [0.0, -p["N_vdot"], p["Izz"] - p["N_rdot"]],
        ]
    )
    return np.linalg.inv(mm)


def simulate(
    num_envs: int,
    *,
    duration: float = 100.0,
    T: float = 0.1,
    n_sub: int = 1,
    radius: Any = 24.0,
    direction: Any = 1.0,
    u_cmd: Any = 1.5,
    k_u: float = 5.0,
    along_offset: Any = -5.0,
    lateral_offset: Any = 0.0,
    heading_error: Any = 0.0,
    paper_force: Any = 1.0,
    current_speed: Any = 0.0,
    current_direction: Any = 0.0,
    gains: dict | None = None,
    controller: str = "fuzzy",
    paper_mode: bool = True,
    record: bool = False,
) -> dict[str, Any]:
    """Simulate ``num_envs`` circle-following episodes of ``duration`` seconds at once.

    Scenario arguments are scalars or arrays of shape ``(num_envs,)``; ``direction`` is
    ``+1`` (clockwise) or ``-1``; angles in radians. Returns the metric arrays
    (:data:`METRIC_KEYS`), ``control_steps`` (= ``num_envs`` x samples) and, with ``record``,
    ``trace``: arrays of shape ``(samples, num_envs)`` keyed by :data:`TRACE_KEYS`.
    """
    if controller not in ("fuzzy", "pid"):
        raise ValueError(f"controller must be 'fuzzy' or 'pid', got {controller!r}")
    p = VEHICLE
    g = dict(PAPER_GAINS)
    if gains:
        g.update({("lam" if k == "lambda" else k): v for k, v in gains.items()})
    n_env = int(num_envs)

    def arr(a):
        return np.broadcast_to(np.asarray(a, dtype=np.float64), (n_env,)).copy()

    R = arr(radius)
    kappa = np.sign(arr(direction)) / R
    length = TWO_PI * R
    u_cmd = arr(u_cmd)
    pf = arr(paper_force)
    cx = arr(current_speed) * np.cos(arr(current_direction))
    cy = arr(current_speed) * np.sin(arr(current_direction))
    K, lam, Ge, Gu = (arr(g[k]) for k in ("K", "lam", "Ge", "Gu"))
    Kp, KI, KD, k_N, psi_l = (arr(g[k]) for k in ("Kp", "KI", "KD", "k_N", "psi_l"))

    Minv = _mass_inverse(p)
    m11 = p["m"] - p["X_udot"]
    d_max = p["rudder_limit"]
    sgn = p["rudder_sign"]
    f_max = p["surge_force_limit"]

    # start: every circle starts at the origin heading north (psi_SF(0) = 0)
    x = arr(along_offset)
    y = arr(lateral_offset)
    psi = arr(heading_error)
    u = np.zeros(n_env)
    v = np.zeros(n_env)
    r = np.zeros(n_env)
    s = np.zeros(n_env)
    integral = np.zeros(n_env)
    e_prev = np.zeros(n_env)
    d_prev = np.zeros(n_env)

    # metric accumulators
    iae_ct = np.zeros(n_env)
    sq_ct = np.zeros(n_env)
    max_ct = np.zeros(n_env)
    iae_at = np.zeros(n_env)
    sq_he = np.zeros(n_env)
    effort = np.zeros(n_env)
    variation = np.zeros(n_env)
    n_sat = np.zeros(n_env)
    k_last = np.full(n_env, -1.0)

    def deriv(x, y, psi, u, v, r, d, tau_x, Xd, Yd, Nd):
        X = p["X_uu"] * u * np.abs(u) + (p["X_vr"] + p["m"]) * v * r + p["X_rr"] * r * r + tau_x + Xd
        Y = (
            p["Y_vv"] * v * np.abs(v) + p["Y_rr"] * r * np.abs(r) + p["Y_uv"] * u * v
            + (p["Y_ur"] - p["m"]) * u * r + p["Y_uudr"] * u * u * d + Yd
        )  # fmt: skip
        N = (
            p["N_vv"] * v * np.abs(v) + p["N_rr"] * r * np.abs(r) + p["N_uv"] * u * v
            + p["N_ur"] * u * r + p["N_uudr"] * u * u * d + Nd
        )  # fmt: skip
        c, sn = np.cos(psi), np.sin(psi)
        return (
            c * u - sn * v + cx,
            sn * u + c * v + cy,
            r,
            Minv[0, 0] * X + Minv[0, 1] * Y + Minv[0, 2] * N,
            Minv[1, 0] * X + Minv[1, 1] * Y + Minv[1, 2] * N,
            Minv[2, 0] * X + Minv[2, 1] * Y + Minv[2, 2] * N,
        )

    n = round(duration / T)
    trace = {k: np.empty((n, n_env)) for k in TRACE_KEYS} if record else None
    h = T / n_sub
    for k in range(n):
        t = k * T
        # guidance
        psf = kappa * s
        px = np.sin(psf) / kappa
        py = (1.0 - np.cos(psf)) / kappa
        cs, ss = np.cos(psf), np.sin(psf)
        dx, dy = x - px, y - py
        l_t = cs * dx + ss * dy
        l_n = -ss * dx + cs * dy
        cp, sp = np.cos(psi), np.sin(psi)
        xd = cp * u - sp * v + cx
        yd = sp * u + cp * v + cy
        V_t = np.hypot(xd, yd)
        beta = np.where(V_t >= 1e-3, np.arctan2(-sp * xd + cp * yd, cp * xd + sp * yd), 0.0)
        psi_ws = wrap(psi + beta - psf)
        with np.errstate(over="ignore"):
            psi_a = -psi_l * (2.0 / (1.0 + np.exp(-k_N * l_n)) - 1.0)
        e = wrap(psi_a + psf - beta - psi)
        e_dot = wrap(e - e_prev) / T if k > 0 else np.zeros(n_env)

        # heading controller
        if controller == "fuzzy":
            s_star = (lam * e + (1.0 - lam) * e_dot) / Ge
            with np.errstate(over="ignore"):
                P = Kp * Gu * (2.0 / (1.0 + np.exp(-K * s_star)) - 1.0)
        else:
            P = Kp * e
        D = KD * r
        o_trial = P + KI * (integral + e * T) - D
        hold = (np.abs(o_trial) > d_max) & (e * o_trial > 0.0) & (not paper_mode)
        integral = np.where(hold, integral, integral + e * T)
        o = P + KI * integral - D
        d = np.clip(sgn * o, -d_max, d_max)
        tau_x = np.clip(m11 * k_u * (u_cmd - u) - p["X_uu"] * u * np.abs(u), -f_max, f_max)

        # metrics
        a_ln = np.abs(l_n)
        iae_ct += a_ln * T
        sq_ct += l_n * l_n
        np.maximum(max_ct, a_ln, out=max_ct)
        iae_at += np.abs(l_t) * T
        sq_he += e * e
        effort += d * d * T
        if k > 0:
            variation += np.abs(d - d_prev)
        n_sat += np.abs(sgn * o) > d_max
        k_last = np.where(a_ln >= 0.5, k, k_last)
        if record:
            for key, val in (
                ("t", t), ("x", x), ("y", y), ("psi", psi), ("u", u), ("v", v), ("r", r),
                ("s", s), ("l_t", l_t), ("l_n", l_n), ("psi_sf", psf), ("kappa", kappa),
                ("beta", beta), ("psi_ws", psi_ws), ("psi_a", psi_a), ("heading_error", e),
                ("e_dot", e_dot), ("integral", integral), ("o", o), ("rudder", d),
                ("tau_x", tau_x), ("V_t", V_t), ("current_x", cx), ("current_y", cy),
                ("u_cmd", u_cmd),
            ):  # fmt: skip
                trace[key][k] = val

        # RK4, inputs and disturbance held over the period
        Xd = pf * 2.0 * math.sin(0.2 * t)
        Yd = pf * 3.0 * math.sin(0.1 * t + 1.0)
        Nd = pf * 1.0 * math.sin(0.15 * t)
        st = (x, y, psi, u, v, r)
        for _ in range(n_sub):
            k1 = deriv(*st, d, tau_x, Xd, Yd, Nd)
            k2 = deriv(*(a + 0.5 * h * b for a, b in zip(st, k1)), d, tau_x, Xd, Yd, Nd)
            k3 = deriv(*(a + 0.5 * h * b for a, b in zip(st, k2)), d, tau_x, Xd, Yd, Nd)
            k4 = deriv(*(a + h * b for a, b in zip(st, k3)), d, tau_x, Xd, Yd, Nd)
            st = tuple(
                a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(st, k1, k2, k3, k4)
            )
        x, y, psi, u, v, r = st
        psi = wrap(psi)

        # virtual target, wrapped on the closed circle
        s = s + T * (V_t * np.cos(psi_ws) + K_S * l_t)
        s = s - length * np.floor(s / length)
        e_prev = e
        d_prev = d

    conv = np.where(k_last < 0, 0.0, (k_last + 1.0) * T)
    conv = np.where(k_last == n - 1, np.nan, conv)
    out: dict[str, Any] = dict(
        iae_cross_track=iae_ct,
        rms_cross_track=np.sqrt(sq_ct / n),
        max_cross_track=max_ct,
        iae_along_track=iae_at,
        rms_heading_error=np.sqrt(sq_he / n),
        rudder_effort=effort,
        rudder_variation=variation,
        saturation_fraction=n_sat / n,
        converge_time=conv,
        success=np.where(np.isnan(conv), 0.0, 1.0),
        control_steps=n * n_env,
    )
    if record:
        out["trace"] = trace
    return out


def simulate_per_vehicle(num_envs: int, **kwargs: Any) -> dict[str, Any]:
    """The straightforward loop: simulate ``num_envs`` vehicles one at a time.

    Takes the arguments of :func:`simulate`; each scenario argument (:data:`SCENARIO_ARGS`) may be
    a scalar or an array of shape ``(num_envs,)``, and vehicle ``i`` is simulated alone by
    ``simulate(1, ...)`` with the ``i``-th values (gains are shared, as in :func:`simulate`).
    Returns what :func:`simulate` returns for the whole batch: metric arrays of shape
    ``(num_envs,)``, ``control_steps`` summed over the vehicles and, with ``record``, traces of
    shape ``(samples, num_envs)``. Results equal :func:`simulate`'s up to floating-point
    rounding (NumPy may evaluate ``sin``/``exp`` differently on 1-element and long arrays).
    """
    n_env = int(num_envs)
    per = {k: np.broadcast_to(np.asarray(kwargs.pop(k), dtype=np.float64), (n_env,))
           for k in SCENARIO_ARGS if k in kwargs}  # fmt: skip
    outs = [simulate(1, **kwargs, **{k: v[i] for k, v in per.items()}) for i in range(n_env)]
    result: dict[str, Any] = {k: np.concatenate([o[k] for o in outs]) for k in METRIC_KEYS}
    result["control_steps"] = sum(o["control_steps"] for o in outs)
    if kwargs.get("record"):
        result["trace"] = {k: np.concatenate([o["trace"][k] for o in outs], axis=1) for k in TRACE_KEYS}
    return result
