"""Pure-Python single Gymnasium environment of the rovtune tuning problem (a speed baseline).

``PureFuzzyPidTuningEnv`` is what one would write without a native core: one REMUS-100 on a
circle, simulated with scalar ``math`` (docs/model.md sections 2-6: fuzzy P+ID heading control with
conditional-integration anti-windup, feedback-linearised surge, paper disturbance force,
constant current, RK4, virtual target), wrapped as a ``gymnasium.Env``. ``rovtune bench`` runs
it under ``gymnasium.vector.SyncVectorEnv`` to show what the native ``VectorEnv`` replaces. It
is not the environment to train on: use ``gymnasium.make("rovtune/FuzzyPidTuning-v0")``.

Action Space
    ``Box(-1, 1, (4,), float32)``, mapped to ``K`` in [1, 12] (log), ``lambda`` in [0, 1]
    (linear), ``Ge`` in [1 deg, 45 deg] (log), ``Gu`` in [0.05, 1.5] (log) (docs/model.md section 9);
    ``Kp, KI, KD, k_N, psi_l`` stay at the paper's values. Actions are clipped to [-1, 1].

Observation Space
    ``Box(-10, 10, (28,), float32)``, the space, layout and scales of the native environment
    (:data:`OBS_NAMES` equals ``rovtune.OBS_NAMES``; every entry clipped to [-10, 10] as the
    engine clamps it):
    ``l_n / 10``, ``l_t / 10``, ``e / pi``, ``psi_ws / pi``, ``r / 0.5``, ``u_cmd - u``,
    ``u_cmd / 2``, ``v / 0.5``, ``V_t / 2``, ``10 kappa`` here, 10 m and 25 m ahead, the current
    along and across the path ``/ 0.5``, mean ``|l_n| / 10`` and saturated fraction over the last
    decision interval, ``KI I / d_max``, episode progress, the nine gains normalised to [-1, 1]
    over their default ranges, and ``certified`` (always 0 here: no stability certificate).

Rewards
    As the native engine: ``-(w_ct sum|l_n| T + w_h sum e^2 T + w_r sum d^2 T) / (P T)`` over the
    ``P`` control periods of the step, minus ``w_div corridor (remaining time) / (P T)`` when the
    episode diverges; default weights ``cross_track=1, heading=0.1, rudder=0.01,
    divergence=1``.

Starting State
    Drawn from ``self.np_random`` at reset: circle radius U[15, 40] m, direction cw/ccw,
    ``u_cmd`` U[1, 2] m/s, lateral offset U[-10, 10] m, heading error U[-45, 45] deg, paper
    force scale U[0, 1.5], a constant current of speed U[0, 0.5] m/s in a random direction.

Episode End
    Terminated when ``|l_n| > corridor`` (30 m) or the state is non-finite; truncated after
    ``duration`` (100 s = 100 steps of 10 control periods).

It lives in the repository's ``benchmarks/`` folder, not in the installed package (it serves the
benchmark and the tests only; ``rovtune.bench.load_baseline`` loads it by file path). It does
not import the native module, so it runs before the extension is built.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

__all__ = ["PureFuzzyPidTuningEnv", "OBS_NAMES", "map_action"]

#: Observation entries, as ``rovtune.OBS_NAMES``.
OBS_NAMES = (
    "cross_track", "along_track", "heading_error", "course_error", "yaw_rate", "surge_error",
    "u_cmd", "sway_speed", "ground_speed", "curvature", "curvature_10m", "curvature_25m",
    "current_along", "current_across", "interval_cross_track", "interval_saturation",
    "integral_term", "progress", "gain_K", "gain_lambda", "gain_Ge", "gain_Gu", "gain_Kp",
    "gain_KI", "gain_KD", "gain_k_N", "gain_psi_l", "certified",
)  # fmt: skip

# REMUS-100, docs/model.md section 2
_M, _IZZ, _XUD = 30.48, 3.45, -0.93
_XUU, _XVR, _XRR = -1.62, 35.5, -1.93
_YVD, _YRD, _YVV, _YRR, _YUV, _YUR, _YUUDR = -35.5, 1.93, -1310.0, 0.632, -28.6, 5.22, 9.64
_NVD, _NRD, _NVV, _NRR, _NUV, _NUR, _NUUDR = 1.93, -4.88, -3.18, -94.0, -24.0, -2.0, -6.15
_DMAX = math.radians(13.6)
_FMAX = 20.0
_M11 = _M - _XUD
_M22, _M23, _M32, _M33 = _M - _YVD, -_YRD, -_NVD, _IZZ - _NRD
_DET = _M22 * _M33 - _M23 * _M32
_TWO_PI = 2.0 * math.pi
#: Observation entries are clipped to [-OBS_CLIP, OBS_CLIP], the bounds of the observation space (as native).
OBS_CLIP = 10.0

#: (low, high, log scale) of K, lambda, Ge, Gu (docs/model.md section 9).
GAIN_RANGES = ((1.0, 12.0, True), (0.0, 1.0, False), (math.radians(1.0), math.radians(45.0), True), (0.05, 1.5, True))
#: Default ranges of the fixed gains Kp, KI, KD, k_N, psi_l (for the normalised observation).
FIXED_GAIN_RANGES = ((0.5, 8.0, True), (0.05, 4.0, True), (0.5, 8.0, True), (0.05, 1.5, True), (0.2, math.pi / 2.0, False))
PAPER = dict(Kp=2.0, KI=1.0, KD=2.2, k_N=0.3, psi_l=math.pi / 2.0)


def _wrap(a: float) -> float:
    return a - _TWO_PI * math.ceil((a - math.pi) / _TWO_PI)


def _sig(x: float) -> float:
    return -1.0 if x < -700.0 else 2.0 / (1.0 + math.exp(-x)) - 1.0


def map_action(action) -> tuple[float, float, float, float]:
    """Map 4 actions in [-1, 1] (clipped) to ``(K, lambda, Ge, Gu)``."""
    out = []
    for a, (lo, hi, log) in zip(action, GAIN_RANGES):
        z = (min(max(float(a), -1.0), 1.0) + 1.0) / 2.0
        out.append(math.exp(math.log(lo) + z * (math.log(hi) - math.log(lo))) if log else lo + z * (hi - lo))
    return out[0], out[1], out[2], out[3]


def _unmap(g: float, lo: float, hi: float, log: bool) -> float:
    """Inverse of the action map: a gain to [-1, 1] (clipped)."""
    if log:
        f = (math.log(g) - math.log(lo)) / (math.log(hi) - math.log(lo))
    else:
        f = (g - lo) / (hi - lo)
    return min(max(2.0 * f - 1.0, -1.0), 1.0)


def _deriv(st, d, tx, fx, fy, fn, cx, cy):
    x, y, psi, u, v, r = st
    X = _XUU * u * abs(u) + (_XVR + _M) * v * r + _XRR * r * r + tx + fx
    Y = _YVV * v * abs(v) + _YRR * r * abs(r) + _YUV * u * v + (_YUR - _M) * u * r + _YUUDR * u * u * d + fy
    N = _NVV * v * abs(v) + _NRR * r * abs(r) + _NUV * u * v + _NUR * u * r + _NUUDR * u * u * d + fn
    c, s = math.cos(psi), math.sin(psi)
    return (
        c * u - s * v + cx,
        s * u + c * v + cy,
        r,
        X / _M11,
        (_M33 * Y - _M23 * N) / _DET,
        (_M22 * N - _M32 * Y) / _DET,
    )


class PureFuzzyPidTuningEnv(gymnasium.Env):
    """One vehicle, pure Python; see the module docstring."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        *,
        decision_periods: int = 10,
        duration: float = 100.0,
        control_period: float = 0.1,
        corridor: float = 30.0,
        reward_weights: dict[str, float] | None = None,
    ) -> None:
        self.decision_periods = int(decision_periods)
        self.T = float(control_period)
        self.n_samples = round(duration / self.T)
        self.corridor = float(corridor)
        self.w = dict(cross_track=1.0, heading=0.1, rudder=0.01, divergence=1.0)
        self.w.update(reward_weights or {})
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Box(-OBS_CLIP, OBS_CLIP, (len(OBS_NAMES),), np.float32)
        self._started = False

    # -- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        R = float(rng.uniform(15.0, 40.0))
        self.kappa = (1.0 if rng.random() < 0.5 else -1.0) / R
        self.length = _TWO_PI * R
        self.u_cmd = float(rng.uniform(1.0, 2.0))
        self.pf = float(rng.uniform(0.0, 1.5))
        vc, chi = float(rng.uniform(0.0, 0.5)), float(rng.uniform(-math.pi, math.pi))
        self.cx, self.cy = vc * math.cos(chi), vc * math.sin(chi)
        lat = float(rng.uniform(-10.0, 10.0))
        he = math.radians(float(rng.uniform(-45.0, 45.0)))
        # start at P(0) + [0, lat] with psi = psi_SF(0) + he (every circle starts heading north)
        self.state = [0.0, lat, he, 0.0, 0.0, 0.0]
        self.s = 0.0
        self.integral = 0.0
        self.e_prev = 0.0
        self.k = 0
        self.gains = map_action((0.0, 0.0, 0.0, 0.0))
        self.interval = (0.0, 0.0, 0)  # sum |l_n| T, saturated samples, samples
        self._started = True
        self._errors()
        return self._obs(), {}

    def step(self, action):
        if not self._started:
            raise RuntimeError("step() before reset()")
        self.gains = map_action(np.asarray(action, dtype=np.float64).reshape(4))
        T = self.T
        acc_ct = acc_he = acc_rd = 0.0
        n_sat = n = 0
        terminated = False
        for _ in range(self.decision_periods):
            if self.k >= self.n_samples:
                break
            l_n, e, d, sat = self._period()
            acc_ct += abs(l_n) * T
            acc_he += e * e * T
            acc_rd += d * d * T
            n_sat += sat
            n += 1
            if abs(l_n) > self.corridor or not all(math.isfinite(a) for a in self.state):
                terminated = True
                break
        self.interval = (acc_ct, n_sat, n)
        denom = self.decision_periods * T
        reward = -(self.w["cross_track"] * acc_ct + self.w["heading"] * acc_he + self.w["rudder"] * acc_rd) / denom
        if terminated:
            remaining = (self.n_samples - self.k) * T
            reward -= self.w["divergence"] * self.corridor * remaining / denom
        truncated = (not terminated) and self.k >= self.n_samples
        self._errors()
        return self._obs(), float(reward), terminated, truncated, {}

    # -- the model ----------------------------------------------------------------------------
    def _errors(self):
        """Path errors and guidance of the current state: sets ``self.g`` (a dict)."""
        x, y, psi, u, v, r = self.state
        k = self.kappa
        psf = k * self.s
        dx, dy = x - math.sin(psf) / k, y - (1.0 - math.cos(psf)) / k
        cs, ss = math.cos(psf), math.sin(psf)
        l_t, l_n = cs * dx + ss * dy, -ss * dx + cs * dy
        c, s = math.cos(psi), math.sin(psi)
        xd, yd = c * u - s * v + self.cx, s * u + c * v + self.cy
        V_t = math.hypot(xd, yd)
        beta = math.atan2(-s * xd + c * yd, c * xd + s * yd) if V_t >= 1e-3 else 0.0
        psi_ws = _wrap(psi + beta - psf)
        psi_a = -PAPER["psi_l"] * _sig(PAPER["k_N"] * l_n)
        e = _wrap(psi_a + psf - beta - psi)
        self.g = dict(l_t=l_t, l_n=l_n, V_t=V_t, psi_ws=psi_ws, e=e, sin_sf=ss, cos_sf=cs)

    def _period(self):
        """One control period (docs/model.md section 6). Returns the recorded ``(l_n, e, d, saturated)``."""
        T = self.T
        g = self.g
        x, y, psi, u, v, r = self.state
        e = g["e"]
        e_dot = 0.0 if self.k == 0 else _wrap(e - self.e_prev) / T
        K, lam, Ge, Gu = self.gains
        P = PAPER["Kp"] * Gu * _sig(K * (lam * e + (1.0 - lam) * e_dot) / Ge)
        D = PAPER["KD"] * r
        o_trial = P + PAPER["KI"] * (self.integral + e * T) - D
        if not (abs(o_trial) > _DMAX and e * o_trial > 0.0):
            self.integral += e * T
        o = P + PAPER["KI"] * self.integral - D
        d = min(max(-o, -_DMAX), _DMAX)
        saturated = abs(o) > _DMAX
        tx = min(max(_M11 * 5.0 * (self.u_cmd - u) - _XUU * u * abs(u), -_FMAX), _FMAX)
        t = self.k * T
        f = (self.pf * 2.0 * math.sin(0.2 * t), self.pf * 3.0 * math.sin(0.1 * t + 1.0), self.pf * math.sin(0.15 * t))
        inputs = (d, tx, f[0], f[1], f[2], self.cx, self.cy)
        st = self.state
        k1 = _deriv(st, *inputs)
        k2 = _deriv([a + 0.5 * T * b for a, b in zip(st, k1)], *inputs)
        k3 = _deriv([a + 0.5 * T * b for a, b in zip(st, k2)], *inputs)
        k4 = _deriv([a + T * b for a, b in zip(st, k3)], *inputs)
        st = [a + T / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(st, k1, k2, k3, k4)]
        st[2] = _wrap(st[2])
        self.state = st
        s = self.s + T * (g["V_t"] * math.cos(g["psi_ws"]) + g["l_t"])
        self.s = s - self.length * math.floor(s / self.length)
        self.e_prev = e
        self.k += 1
        self._errors()
        return g["l_n"], e, d, saturated

    def _obs(self) -> np.ndarray:
        g = self.g
        x, y, psi, u, v, r = self.state
        ss, cs = g["sin_sf"], g["cos_sf"]
        acc_ct, n_sat, n = self.interval
        fixed = (PAPER["Kp"], PAPER["KI"], PAPER["KD"], PAPER["k_N"], PAPER["psi_l"])
        norm = [_unmap(a, lo, hi, log) for a, (lo, hi, log) in zip(self.gains + fixed, GAIN_RANGES + FIXED_GAIN_RANGES)]
        kappa10 = 10.0 * self.kappa  # a circle: the same curvature ahead
        obs = [
            g["l_n"] / 10.0, g["l_t"] / 10.0, g["e"] / math.pi, g["psi_ws"] / math.pi, r / 0.5,
            self.u_cmd - u, self.u_cmd / 2.0, v / 0.5, g["V_t"] / 2.0, kappa10, kappa10, kappa10,
            (self.cx * cs + self.cy * ss) / 0.5, (-self.cx * ss + self.cy * cs) / 0.5,
            acc_ct / (n * self.T) / 10.0 if n else 0.0, n_sat / n if n else 0.0,
            PAPER["KI"] * self.integral / _DMAX, self.k / self.n_samples, *norm, 0.0,
        ]  # fmt: skip
        out = np.nan_to_num(np.array(obs, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        return np.clip(out, -OBS_CLIP, OBS_CLIP).astype(np.float32)
