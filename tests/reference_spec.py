"""Slow, obviously-correct pure-Python reference of docs/model.md sections 2-8 (one vehicle).

This module re-implements, straight from ``docs/model.md`` and ``docs/CONVENTIONS.md``
and deliberately *not* from the Rust code, one episode of the rovtune simulation loop:

* vehicle: REMUS-100, 3-DOF horizontal plane, coefficients hard-coded from the docs/model.md section 2
  table (not read from the repository's vehicle file), mass matrix solved by Cramer's rule;
* paths: circle (``cw`` / ``ccw``, CONVENTIONS "Paths") and straight line, both starting at the
  origin heading north;
* disturbances: the paper force (docs/model.md section 3) scaled by ``paper_force``, held over the
  period; a *constant* current (fixed speed and direction, no random process);
* guidance (docs/model.md section 4): Serret-Frenet errors, sideslip, approach angle (eq. 6), heading
  reference (eq. 7), virtual target with ``k_s = 1``;
* controllers (docs/model.md section 5): conventional PID (eq. 8) and hybrid fuzzy P+ID (eq. 9), the
  conditional-integration anti-windup of CONVENTIONS (off in paper mode), feedback-linearised
  surge control, optional commanded-speed step;
* time stepping (docs/model.md section 6): sample, record, classical RK4 with ``n_sub`` substeps and
  zero-order-hold inputs, then advance the virtual target; ``psi`` wrapped after every period;
* metrics (docs/model.md section 8 as CONVENTIONS "Metrics" defines them).

Everything is scalar Python ``math``; clarity over speed (one 100 s episode takes ~0.1 s).

Choices this file makes where SPEC and CONVENTIONS are silent (kept visible on purpose):

* the trace value ``integral`` is the sum ``I`` *after* the update of sample ``k`` (the sum that
  enters ``o(k)``, eq. 8: ``sum_{i=1..k}``);
* ``psi`` is wrapped only at the end of a control period, not inside RK4 substeps;
* ``V_t`` is ``math.hypot``; ``e`` is computed as ``wrap(psi_c - psi)`` (the first form of SPEC
  section 4); ``beta = 0`` when ``V_t < 1e-3``;
* ``corridor`` (not needed for the paper scenario, default off): the sample at which
  ``|l_n| > corridor`` (or a non-finite state) is seen is recorded, then the episode ends as
  ``diverged``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

PI = math.pi
TWO_PI = 2.0 * math.pi

# --- REMUS-100, docs/model.md section 2 table (Prestero 2001), dimensional, SI -----------------------
M = 30.48  # kg
IZZ = 3.45  # kg m^2
X_UDOT = -0.93  # kg
X_UU = -1.62  # kg/m       X_u|u|
X_VR = 35.5  # kg/rad
X_RR = -1.93  # kg m/rad
Y_VDOT = -35.5  # kg
Y_RDOT = 1.93  # kg m/rad
Y_VV = -1310.0  # kg/m      Y_v|v|
Y_RR = 0.632  # kg m/rad^2  Y_r|r|
Y_UV = -28.6  # kg/m
Y_UR = 5.22  # kg/rad
Y_UUDR = 9.64  # kg/(m rad)
N_VDOT = 1.93  # kg m
N_RDOT = -4.88  # kg m^2/rad
N_VV = -3.18  # kg         N_v|v|
N_RR = -94.0  # kg m^2/rad^2  N_r|r|
N_UV = -24.0  # kg
N_UR = -2.0  # kg m/rad
N_UUDR = -6.15  # kg/rad
RUDDER_LIMIT = math.radians(13.6)  # rad, |d| <= RUDDER_LIMIT
RUDDER_SIGN = -1.0  # d = clip(RUDDER_SIGN * o): positive rudder gives a negative yaw moment
SURGE_FORCE_LIMIT = 20.0  # N

K_S = 1.0  # 1/s, virtual-target gain (docs/model.md section 4)
BETA_MIN_SPEED = 1e-3  # m/s, below this beta = 0
CONVERGED_CROSS_TRACK = 0.5  # m

#: The mass matrix of docs/model.md section 2 (rows of the 3x3 matrix).
MASS_MATRIX = (
    (M - X_UDOT, 0.0, 0.0),
    (0.0, M - Y_VDOT, -Y_RDOT),
    (0.0, -N_VDOT, IZZ - N_RDOT),
)

PAPER_GAINS = dict(
    K=5.0,
    lam=0.9,
    Ge=10.0 * PI / 180.0,
    Gu=0.35,
    Kp=2.0,
    KI=1.0,
    KD=2.2,
    k_N=0.3,
    psi_l=PI / 2.0,
)

#: Trace keys, in the order of ``_core.pyi`` ``trace_episode``.
TRACE_KEYS = (
    "t", "x", "y", "psi", "u", "v", "r", "s", "l_t", "l_n", "psi_sf", "kappa", "beta",
    "psi_ws", "psi_a", "heading_error", "e_dot", "integral", "o", "rudder", "tau_x", "V_t",
    "current_x", "current_y", "u_cmd",
)  # fmt: skip

#: Metric keys this reference computes (the docs/model.md section 8 names plus diverged, duration).
METRIC_KEYS = (
    "iae_cross_track", "rms_cross_track", "max_cross_track", "iae_along_track",
    "rms_heading_error", "rudder_effort", "rudder_variation", "saturation_fraction",
    "converge_time", "success", "diverged", "duration",
)  # fmt: skip


# --- small helpers ---------------------------------------------------------------------------
def wrap(a: float) -> float:
    """Wrap an angle to (-pi, pi] exactly as CONVENTIONS "Angles" writes it."""
    return a - TWO_PI * math.ceil((a - PI) / TWO_PI)


def sign(a: float) -> float:
    """Sign with ``sign(0) = +1`` (docs/model.md section 4)."""
    return -1.0 if a < 0.0 else 1.0


def clip(a: float, lo: float, hi: float) -> float:
    return lo if a < lo else (hi if a > hi else a)


def bipolar_sigmoid(x: float) -> float:
    """``2 / (1 + exp(-x)) - 1``; for ``x < -700`` the exact double result is -1 (no overflow)."""
    if x < -700.0:
        return -1.0
    return 2.0 / (1.0 + math.exp(-x)) - 1.0


def det3(a) -> float:
    """Determinant of a 3x3 matrix given as rows."""
    return (
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    )


def solve3(a, b) -> tuple[float, float, float]:
    """Solve ``a x = b`` for a 3x3 matrix by Cramer's rule."""
    d = det3(a)
    out = []
    for j in range(3):
        aj = [[b[i] if c == j else a[i][c] for c in range(3)] for i in range(3)]
        out.append(det3(aj) / d)
    return out[0], out[1], out[2]


# --- paths -----------------------------------------------------------------------------------
class CirclePath:
    """Circle through the origin heading north; ``cw`` turns right (kappa = +1/R)."""

    closed = True

    def __init__(self, radius: float, direction: str = "cw"):
        if direction not in ("cw", "ccw"):
            raise ValueError(f"direction must be 'cw' or 'ccw', got {direction!r}")
        self.radius = radius
        self.kappa = (1.0 if direction == "cw" else -1.0) / radius
        self.length = TWO_PI * radius

    def point(self, s: float) -> tuple[float, float]:
        k = self.kappa
        return math.sin(k * s) / k, (1.0 - math.cos(k * s)) / k

    def tangent(self, s: float) -> float:
        return self.kappa * s

    def curvature(self, s: float) -> float:
        return self.kappa


class LinePath:
    """Straight line from the origin heading north (extended both ways)."""

    closed = False
    length = math.inf

    def point(self, s: float) -> tuple[float, float]:
        return s, 0.0

    def tangent(self, s: float) -> float:
        return 0.0

    def curvature(self, s: float) -> float:
        return 0.0


def make_path(path: str, radius: float, direction: str):
    if path == "circle":
        return CirclePath(radius, direction)
    if path == "line":
        return LinePath()
    raise ValueError(f"path must be 'circle' or 'line', got {path!r}")


# --- vehicle ---------------------------------------------------------------------------------
def paper_disturbance(t: float, scale: float) -> tuple[float, float, float]:
    """docs/model.md section 3 paper disturbance ``[X_d, Y_d, N_d]`` (body axes) times ``scale``."""
    return (
        scale * 2.0 * math.sin(0.2 * t),
        scale * 3.0 * math.sin(0.1 * t + 1.0),
        scale * 1.0 * math.sin(0.15 * t),
    )


def derivative(state, rudder, tau_x, tau_d, current):
    """Time derivative of ``(x, y, psi, u, v, r)`` (docs/model.md section 2)."""
    x, y, psi, u, v, r = state
    d = rudder
    X = X_UU * u * abs(u) + (X_VR + M) * v * r + X_RR * r * r + tau_x
    Y = Y_VV * v * abs(v) + Y_RR * r * abs(r) + Y_UV * u * v + (Y_UR - M) * u * r + Y_UUDR * u * u * d
    N = N_VV * v * abs(v) + N_RR * r * abs(r) + N_UV * u * v + N_UR * u * r + N_UUDR * u * u * d
    u_dot, v_dot, r_dot = solve3(MASS_MATRIX, (X + tau_d[0], Y + tau_d[1], N + tau_d[2]))
    x_dot = math.cos(psi) * u - math.sin(psi) * v + current[0]
    y_dot = math.sin(psi) * u + math.cos(psi) * v + current[1]
    return (x_dot, y_dot, r, u_dot, v_dot, r_dot)


def rk4(state, h, n_sub, *inputs):
    """``n_sub`` classical RK4 steps of size ``h / n_sub`` with inputs held constant."""
    dt = h / n_sub
    for _ in range(n_sub):
        k1 = derivative(state, *inputs)
        k2 = derivative([s + 0.5 * dt * k for s, k in zip(state, k1)], *inputs)
        k3 = derivative([s + 0.5 * dt * k for s, k in zip(state, k2)], *inputs)
        k4 = derivative([s + dt * k for s, k in zip(state, k3)], *inputs)
        state = [
            s + dt / 6.0 * (a + 2.0 * b + 2.0 * c + e)
            for s, a, b, c, e in zip(state, k1, k2, k3, k4)
        ]
    return state


# --- metrics ---------------------------------------------------------------------------------
def compute_metrics(l_n, l_t, e, d, saturated, T, diverged=False) -> dict[str, float]:
    """Episode metrics of CONVENTIONS "Metrics" over the ``n`` recorded samples."""
    n = len(l_n)
    iae_ct = sum(abs(a) * T for a in l_n)
    rms_ct = math.sqrt(sum(a * a for a in l_n) / n)
    max_ct = max(abs(a) for a in l_n)
    iae_at = sum(abs(a) * T for a in l_t)
    rms_he = math.sqrt(sum(a * a for a in e) / n)
    effort = sum(a * a * T for a in d)
    variation = sum(abs(d[k] - d[k - 1]) for k in range(1, n))
    sat = sum(1 for a in saturated if a) / n
    k_last = None
    for k in range(n):
        if abs(l_n[k]) >= CONVERGED_CROSS_TRACK:
            k_last = k
    if k_last is None:
        converge_time = 0.0
    elif k_last == n - 1:
        converge_time = math.nan
    else:
        converge_time = (k_last + 1) * T
    converged = not math.isnan(converge_time)
    return dict(
        iae_cross_track=iae_ct,
        rms_cross_track=rms_ct,
        max_cross_track=max_ct,
        iae_along_track=iae_at,
        rms_heading_error=rms_he,
        rudder_effort=effort,
        rudder_variation=variation,
        saturation_fraction=sat,
        converge_time=converge_time,
        success=1.0 if (converged and not diverged) else 0.0,
        diverged=1.0 if diverged else 0.0,
        duration=n * T,
    )


# --- the episode -----------------------------------------------------------------------------
def _gain(gains: dict, *names: str) -> float:
    for n in names:
        if n in gains:
            return float(gains[n])
    raise KeyError(f"gains needs one of {names}")


def reference_trace(
    *,
    controller: str = "fuzzy",
    gains: dict | None = None,
    path: str = "circle",
    radius: float = 24.0,
    direction: str = "cw",
    u_cmd: float = 1.5,
    k_u: float = 5.0,
    step_time: float | None = None,
    u_cmd_after: float | None = None,
    along_offset: float = -5.0,
    lateral_offset: float = 0.0,
    heading_error: float = 0.0,
    paper_force: float = 1.0,
    current_speed: float = 0.0,
    current_direction: float = 0.0,
    paper_mode: bool = True,
    duration: float = 100.0,
    T: float = 0.1,
    n_sub: int = 1,
    corridor: float = math.inf,
) -> dict[str, Any]:
    """Simulate one episode and return the per-sample trace plus ``metrics``.

    Angles in radians (``heading_error``, ``current_direction`` = direction the current flows
    towards, from north, clockwise). ``gains`` keys: ``K``, ``lam`` (or ``lambda``), ``Ge``,
    ``Gu``, ``Kp``, ``KI``, ``KD``, ``k_N``, ``psi_l``; missing keys take the paper's values.
    Every trace array holds the value at sample ``k`` before integrating.
    """
    if controller not in ("fuzzy", "pid"):
        raise ValueError(f"controller must be 'fuzzy' or 'pid', got {controller!r}")
    g = dict(PAPER_GAINS)
    if gains:
        g.update({("lam" if k == "lambda" else k): v for k, v in gains.items()})
    K = _gain(g, "K")
    lam = _gain(g, "lam")
    Ge = _gain(g, "Ge")
    Gu = _gain(g, "Gu")
    Kp = _gain(g, "Kp")
    KI = _gain(g, "KI")
    KD = _gain(g, "KD")
    k_N = _gain(g, "k_N")
    psi_l = _gain(g, "psi_l")
    pth = make_path(path, radius, direction)
    d_max = RUDDER_LIMIT
    m11 = M - X_UDOT
    cur = (current_speed * math.cos(current_direction), current_speed * math.sin(current_direction))

    # Start state (CONVENTIONS "Start state"): at rest at P(0) + R(psi_SF(0)) [along, lateral].
    p0x, p0y = pth.point(0.0)
    psf0 = pth.tangent(0.0)
    x = p0x + math.cos(psf0) * along_offset - math.sin(psf0) * lateral_offset
    y = p0y + math.sin(psf0) * along_offset + math.cos(psf0) * lateral_offset
    psi = psf0 + heading_error
    u = v = r = 0.0
    s = 0.0
    integral = 0.0
    e_prev = 0.0

    n = round(duration / T)
    tr: dict[str, list[float]] = {k: [] for k in TRACE_KEYS}
    saturated_flags: list[bool] = []
    diverged = False
    for k in range(n):
        t = k * T
        uc = u_cmd_after if (step_time is not None and t >= step_time) else u_cmd

        # (1) errors, guidance, controller outputs
        px, py = pth.point(s)
        psf = pth.tangent(s)
        kap = pth.curvature(s)
        dx, dy = x - px, y - py
        l_t = math.cos(psf) * dx + math.sin(psf) * dy
        l_n = -math.sin(psf) * dx + math.cos(psf) * dy

        x_dot = math.cos(psi) * u - math.sin(psi) * v + cur[0]
        y_dot = math.sin(psi) * u + math.cos(psi) * v + cur[1]
        V_t = math.hypot(x_dot, y_dot)
        u_g = math.cos(psi) * x_dot + math.sin(psi) * y_dot
        v_g = -math.sin(psi) * x_dot + math.cos(psi) * y_dot
        beta = math.atan2(v_g, u_g) if V_t >= BETA_MIN_SPEED else 0.0
        psi_ws = wrap(psi + beta - psf)
        psi_a = -sign(V_t) * psi_l * bipolar_sigmoid(k_N * l_n)
        psi_c = psi_a + psf - beta
        e = wrap(psi_c - psi)
        e_dot = 0.0 if k == 0 else wrap(e - e_prev) / T

        if controller == "fuzzy":
            s_star = (lam * e + (1.0 - lam) * e_dot) / Ge
            p_term = Kp * Gu * bipolar_sigmoid(K * s_star)
        else:
            p_term = Kp * e
        d_term = KD * r
        o_trial = p_term + KI * (integral + e * T) - d_term
        if (not paper_mode) and abs(o_trial) > d_max and e * o_trial > 0.0:
            pass  # conditional integration: hold the sum
        else:
            integral = integral + e * T
        o = p_term + KI * integral - d_term
        rudder = clip(RUDDER_SIGN * o, -d_max, d_max)
        saturated_flags.append(abs(RUDDER_SIGN * o) > d_max)

        tau_x = clip(m11 * k_u * (uc - u) - X_UU * u * abs(u), -SURGE_FORCE_LIMIT, SURGE_FORCE_LIMIT)
        tau_d = paper_disturbance(t, paper_force)

        # (2) record this sample
        for key, val in (
            ("t", t), ("x", x), ("y", y), ("psi", psi), ("u", u), ("v", v), ("r", r),
            ("s", s), ("l_t", l_t), ("l_n", l_n), ("psi_sf", psf), ("kappa", kap),
            ("beta", beta), ("psi_ws", psi_ws), ("psi_a", psi_a), ("heading_error", e),
            ("e_dot", e_dot), ("integral", integral), ("o", o), ("rudder", rudder),
            ("tau_x", tau_x), ("V_t", V_t), ("current_x", cur[0]), ("current_y", cur[1]),
            ("u_cmd", uc),
        ):  # fmt: skip
            tr[key].append(val)
        finite = all(math.isfinite(a) for a in (x, y, psi, u, v, r))
        if abs(l_n) > corridor or not finite:
            diverged = True
            break

        # (3) integrate, inputs held over the period
        x, y, psi, u, v, r = rk4([x, y, psi, u, v, r], T, n_sub, rudder, tau_x, tau_d, cur)
        psi = wrap(psi)

        # (4) virtual target (closed paths wrap s into [0, L)); the current is constant here
        s = s + T * (V_t * math.cos(psi_ws) + K_S * l_t)
        if pth.closed:
            s = s - pth.length * math.floor(s / pth.length)
        e_prev = e

    out: dict[str, Any] = {k: np.array(v, dtype=np.float64) for k, v in tr.items()}
    out["saturated"] = np.array(saturated_flags, dtype=bool)
    out["metrics"] = compute_metrics(
        tr["l_n"], tr["l_t"], tr["heading_error"], tr["rudder"], saturated_flags, T, diverged
    )
    return out
