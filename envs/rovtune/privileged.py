"""Privileged observations: what a simulator knows about an episode and a vehicle does not.

A *teacher* policy (docs/agents.md, "Teacher-student tuner") sees, beside the engine's 28
measured observations, a block of per-env features built here from what the engine already
exposes: the episode's scenario record (:meth:`Engine.scenarios`), the state
(:meth:`Engine.state`) and the path geometry (:meth:`Engine.path_points`). Nothing here changes
the engine or its observations; the block is an extra array a caller appends.

Every entry is ``value / scale`` clamped to ``[-10, 10]`` like the engine's observations
(:data:`PRIVILEGED_NAMES`, :data:`PRIVILEGED_UNITS`, :data:`PRIVILEGED_SCALES`,
:data:`PRIVILEGED_DESCRIPTIONS`, parallel tuples; ``rovtune.privileged.table()`` prints them).
Path quantities are taken at the virtual target's arc length ``s`` (``Engine.state()["s"]``),
wrapped on closed paths (circles), open paths continuing straight past their end
(docs/model.md section 4). The path tangent angle and curvature come from a per-episode
profile of :meth:`Engine.path_points` sampled every :data:`PROFILE_STEP` metres or finer
(curvature: the tangent angle's central difference, exact inside a path's constant-curvature
pieces, blended over one sample at a joint).

Not exposed by the engine, so not in the block: the random force's per-axis amplitudes,
frequencies and phases (docs/model.md section 3; only the episode's amplitude bound
``random_force`` is in the scenario record) and the current's future noise.
"""

from __future__ import annotations

import math

import numpy as np

#: Arc-length spacing (m) of the path profile (finer for short paths: at least 1024 samples).
PROFILE_STEP = 0.25
#: Curvatures ahead of the virtual target (m), beyond the engine's own 10 m and 25 m.
LOOKAHEAD = (50.0, 100.0)
#: Arc length (m) over which ``curvature_abs_mean_50m`` averages ``|kappa|``.
MEAN_WINDOW = 50.0
#: Amplitudes (N, N, N m), frequencies (rad/s) and phases (rad) of the paper force
#: (docs/model.md section 3), before the episode's ``paper_force`` scale.
PAPER_FORCE = ((2.0, 0.2, 0.0), (3.0, 0.1, 1.0), (1.0, 0.15, 0.0))
#: Path kinds in the order of ``rovtune.PATH_KINDS``; the first (circle) is closed.
PATH_KINDS = ("circle", "line", "lawnmower", "sinusoid", "spline")
CLOSED_KINDS = ("circle",)

_ENTRIES = (
    ("current_mean_speed", "m/s", 0.5, "mean speed V_mean of the episode's current process"),
    ("current_mean_along", "m/s", 0.5, "mean current V_mean cos(chi_mean - psi_SF) along the path tangent at s"),
    ("current_mean_across", "m/s", 0.5, "mean current V_mean sin(chi_mean - psi_SF) across the path (> 0: to starboard)"),
    ("current_along_now", "m/s", 0.5, "current now along the path tangent at s (from the state; the engine's "
                                      "current_along entry)"),
    ("current_across_now", "m/s", 0.5, "current now across the path at s (the engine's current_across entry)"),
    ("paper_force_scale", "-", 1.0, "the episode's paper-force scale"),
    ("paper_force_x", "N", 3.0, "paper surge force X_d at the current time (scale included)"),
    ("paper_force_y", "N", 3.0, "paper sway force Y_d at the current time (scale included)"),
    ("paper_force_n", "N m", 3.0, "paper yaw moment N_d at the current time (scale included)"),
    ("random_force_amplitude", "N", 2.0, "the episode's random-force amplitude bound (per-axis A = (1, 1, 0.5) x it)"),
    ("speed_step_ahead", "m/s", 1.0, "u_cmd_after - u_cmd if the commanded speed still steps in this episode, else 0"),
    ("time_to_speed_step", "s", 100.0, "time until the speed step if one is ahead, else the scale (i.e. entry 1)"),
    ("curvature_50m", "1/m", 0.1, "path curvature 50 m ahead of the virtual target (> 0 turns right)"),
    ("curvature_100m", "1/m", 0.1, "path curvature 100 m ahead of the virtual target"),
    ("curvature_abs_mean_50m", "1/m", 0.1, "mean |curvature| over the next 50 m of path"),
    ("path_size", "m", 50.0, "the path's size parameter (circle radius, lawnmower spacing, ...)"),
    ("path_direction", "-", 1.0, "the path's turning direction (+1 / -1)"),
    *((f"path_{k}", "-", 1.0, f"1 if the path is a {k}, else 0") for k in PATH_KINDS),
)
PRIVILEGED_NAMES: tuple[str, ...] = tuple(e[0] for e in _ENTRIES)
PRIVILEGED_UNITS: tuple[str, ...] = tuple(e[1] for e in _ENTRIES)
PRIVILEGED_SCALES: tuple[float, ...] = tuple(e[2] for e in _ENTRIES)
PRIVILEGED_DESCRIPTIONS: tuple[str, ...] = tuple(e[3] for e in _ENTRIES)
#: Length of the block.
PRIVILEGED_DIM = len(_ENTRIES)
#: Clamp of every entry (the engine's observation clamp).
CLAMP = 10.0


def table() -> str:
    """The block's entries as a Markdown table (index, name, unit, scale, meaning)."""
    rows = ["| # | entry | unit | scale | meaning |", "| --- | --- | --- | --- | --- |"]
    rows += [f"| {i} | `{n}` | {u} | {s:g} | {d} |" for i, (n, u, s, d) in enumerate(_ENTRIES)]
    return "\n".join(rows)


class PathProfile:
    """Tangent angle and curvature of one path as functions of arc length."""

    def __init__(self, points: np.ndarray, length: float, closed: bool):
        self.length = float(length)
        self.closed = bool(closed)
        n = len(points)
        self.ds = self.length / (n - 1)
        d = np.diff(points, axis=0)
        chord = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))  # tangent at the chords' midpoints
        self._mid_s = (np.arange(n - 1) + 0.5) * self.ds
        self._theta = chord
        kappa = np.diff(chord) / self.ds  # at the sample points 1 .. n-2
        self._kappa_s = np.arange(1, n - 1) * self.ds
        self._kappa = kappa

    def _wrap(self, s: np.ndarray) -> np.ndarray:
        return np.mod(s, self.length) if self.closed else s

    def tangent(self, s) -> np.ndarray:
        """Tangent angle psi_SF (rad, NED, from north) at arc lengths ``s``."""
        s = self._wrap(np.asarray(s, dtype=np.float64))
        return np.interp(s, self._mid_s, self._theta)

    def curvature(self, s) -> np.ndarray:
        """Signed curvature (1/m, > 0 turning right) at ``s``; 0 past an open path's end."""
        s = self._wrap(np.asarray(s, dtype=np.float64))
        k = np.interp(s, self._kappa_s, self._kappa)
        if not self.closed:
            k = np.where((s < 0.0) | (s > self.length), 0.0, k)
        return k

    @classmethod
    def of_engine(cls, engine, env: int, length: float, kind: int) -> "PathProfile":
        n = max(1024, int(math.ceil(length / PROFILE_STEP)) + 1)
        return cls(engine.path_points(env, n), length, PATH_KINDS[kind] in CLOSED_KINDS)


class PrivilegedObserver:
    """The privileged block of every env of one engine.

    :meth:`observe` returns ``(num_envs, PRIVILEGED_DIM)`` float32 for the engine's current
    state. Path profiles are cached per env and rebuilt whenever the env's episode changed
    (its ``(seed, episode)`` in :meth:`Engine.scenarios`), so the observer works with every
    autoreset mode and needs no reset call."""

    def __init__(self) -> None:
        self._keys: np.ndarray | None = None
        self._profiles: list[PathProfile | None] = []
        self._mean_offsets = np.linspace(0.0, MEAN_WINDOW, 11)

    def _refresh(self, engine, scen) -> None:
        keys = np.stack([np.asarray(scen["seed"], dtype=np.uint64), np.asarray(scen["episode"], dtype=np.uint64)], 1)
        n = engine.num_envs
        if self._keys is None or len(self._keys) != n:
            self._keys = np.full((n, 2), np.iinfo(np.uint64).max, dtype=np.uint64)
            self._profiles = [None] * n
        changed = np.flatnonzero((keys != self._keys).any(axis=1))
        for i in changed.tolist():
            self._profiles[i] = PathProfile.of_engine(engine, i, float(scen["path_length"][i]),
                                                      int(scen["path_kind"][i]))
        self._keys = keys

    def values(self, engine) -> np.ndarray:
        """The block before scaling and clamping, ``(num_envs, PRIVILEGED_DIM)`` float64."""
        scen = engine.scenarios()
        self._refresh(engine, scen)
        st = engine.state()
        n = engine.num_envs
        s = np.asarray(st["s"], dtype=np.float64)
        t = np.asarray(st["time"], dtype=np.float64)
        out = np.zeros((n, PRIVILEGED_DIM), dtype=np.float64)
        theta = np.empty(n)
        ahead = np.empty((n, len(LOOKAHEAD)))
        mean_abs = np.empty(n)
        for i, prof in enumerate(self._profiles):
            theta[i] = prof.tangent(s[i])
            ahead[i] = prof.curvature(s[i] + np.asarray(LOOKAHEAD))
            mean_abs[i] = np.abs(prof.curvature(s[i] + self._mean_offsets)).mean()
        vm, chi = scen["current_speed"], scen["current_direction"]
        out[:, 0] = vm
        out[:, 1] = vm * np.cos(chi - theta)
        out[:, 2] = vm * np.sin(chi - theta)
        cx, cy = st["current_x"], st["current_y"]
        out[:, 3] = cx * np.cos(theta) + cy * np.sin(theta)
        out[:, 4] = -cx * np.sin(theta) + cy * np.cos(theta)
        scale = scen["paper_force"]
        out[:, 5] = scale
        for j, (amp, w, phi) in enumerate(PAPER_FORCE):
            out[:, 6 + j] = scale * amp * np.sin(w * t + phi)
        out[:, 9] = scen["random_force"]
        t_step = np.asarray(scen["speed_step_time"], dtype=np.float64)
        step_ahead = np.isfinite(t_step) & (t_step > t)
        out[:, 10] = np.where(step_ahead, scen["u_cmd_after"] - st["u_cmd"], 0.0)
        out[:, 11] = np.where(step_ahead, np.nan_to_num(t_step - t, nan=0.0), PRIVILEGED_SCALES[11])
        out[:, 12:14] = ahead
        out[:, 14] = mean_abs
        out[:, 15] = scen["path_size"]
        out[:, 16] = scen["direction"]
        kinds = np.asarray(scen["path_kind"], dtype=np.int64)
        out[np.arange(n), 17 + kinds] = 1.0
        return out

    def observe(self, engine) -> np.ndarray:
        """The block, scaled and clamped, ``(num_envs, PRIVILEGED_DIM)`` float32."""
        v = self.values(engine) / np.asarray(PRIVILEGED_SCALES)
        v = np.where(np.isfinite(v), v, 0.0)
        return np.clip(v, -CLAMP, CLAMP).astype(np.float32)
