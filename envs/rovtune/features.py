"""What a learned tuner's network sees: the engine's observation, a window of past ones, and
optionally the privileged block (:mod:`rovtune.privileged`).

A :class:`FeatureSpec` is stored in a model's ``model.json`` under ``"features"``
(``{"window": k, "privileged": false}``; absent means the plain observation, ``window = 1``).
A :class:`FeatureBuilder` turns the engine's observations into network inputs, keeping the
per-env state the spec needs:

* ``window = k``: the last ``k`` observations of each env, oldest first, concatenated
  (``k * obs_dim`` entries); at an episode's start the window is filled with copies of its
  first observation, so that nothing from another episode (or another env of the batch)
  leaks in. The state is per env row, so an env's inputs never depend on the batch size or
  on its neighbours.
* ``privileged = true``: the :data:`rovtune.privileged.PRIVILEGED_DIM` entries of the
  privileged block of the current state appended after the window.

Call :meth:`FeatureBuilder.start` after a reset of all envs (the harness's
:meth:`Policy.start`), then :meth:`FeatureBuilder.features` once per decision with the
observation the engine returned; :meth:`FeatureBuilder.restart` resets selected envs (an
autoreset engine).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rovtune.privileged import PRIVILEGED_DIM, PrivilegedObserver

#: Largest accepted window (decision intervals).
MAX_WINDOW = 64


class FeatureSpecError(ValueError):
    """A ``features`` entry of a model description is invalid; the message names the field."""


@dataclass(frozen=True)
class FeatureSpec:
    """Network input layout: ``window`` past observations (>= 1), plus the privileged block."""

    window: int = 1
    privileged: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.window, bool) or not isinstance(self.window, (int, np.integer)) \
                or not 1 <= int(self.window) <= MAX_WINDOW:
            raise FeatureSpecError(f"features.window: expected an int in [1, {MAX_WINDOW}], got {self.window!r}")
        if not isinstance(self.privileged, (bool, np.bool_)):
            raise FeatureSpecError(f"features.privileged: expected true or false, got {self.privileged!r}")

    def dim(self, obs_dim: int) -> int:
        """Input size for an engine with ``obs_dim`` observations."""
        return self.window * int(obs_dim) + (PRIVILEGED_DIM if self.privileged else 0)

    @property
    def plain(self) -> bool:
        """Whether the input is just the current observation."""
        return self.window == 1 and not self.privileged

    def to_json(self) -> dict[str, Any]:
        return {"window": int(self.window), "privileged": bool(self.privileged)}

    @classmethod
    def from_json(cls, data: Any) -> "FeatureSpec":
        """The spec of a ``model.json`` ``features`` entry (``None``: the plain observation)."""
        if data is None:
            return cls()
        if not isinstance(data, dict):
            raise FeatureSpecError(f"features: expected a mapping, got {type(data).__name__}")
        unknown = sorted(set(data) - {"window", "privileged"})
        if unknown:
            raise FeatureSpecError(f"features: unknown field(s) {', '.join(unknown)} (known: window, privileged)")
        return cls(window=data.get("window", 1), privileged=data.get("privileged", False))


class FeatureBuilder:
    """Per-env input state of one :class:`FeatureSpec` over one engine."""

    def __init__(self, spec: FeatureSpec) -> None:
        self.spec = spec
        self._window: np.ndarray | None = None
        self._fresh: np.ndarray | None = None
        self._priv = PrivilegedObserver() if spec.privileged else None

    def start(self, engine, obs) -> None:
        """Every env starts an episode with observation ``obs`` (``(num_envs, obs_dim)``)."""
        obs = np.asarray(obs, dtype=np.float32)
        self._window = np.repeat(obs[:, None, :], self.spec.window, axis=1)
        self._fresh = np.ones(len(obs), dtype=np.bool_)

    def restart(self, mask, obs) -> None:
        """The envs selected by ``mask`` start a new episode with observation ``obs[mask]``."""
        if self._window is None:
            raise RuntimeError("FeatureBuilder.restart() before start()")
        mask = np.asarray(mask, dtype=np.bool_)
        self._window[mask] = np.asarray(obs, dtype=np.float32)[mask][:, None, :]
        self._fresh[mask] = True

    def features(self, engine, obs) -> np.ndarray:
        """The inputs for the decision taken at observation ``obs``, ``(num_envs, dim)`` float32.

        The first call after :meth:`start` / :meth:`restart` uses the window filled there; each
        later call shifts ``obs`` in."""
        obs = np.asarray(obs, dtype=np.float32)
        if self._window is None or len(self._window) != len(obs):
            self.start(engine, obs)
        w = self._window
        old = ~self._fresh
        if old.any():
            w[old, :-1] = w[old, 1:]
            w[old, -1] = obs[old]
        self._fresh[:] = False
        x = w.reshape(len(obs), -1)
        if self._priv is not None:
            x = np.concatenate([x, self._priv.observe(engine)], axis=1)
        return np.ascontiguousarray(x, dtype=np.float32)
