"""The tuning objective (docs/model.md section 9): what ``rovtune tune`` and the oracles
(``oracle``, ``oracle-ext``, ``oracle-schedule``) minimise.

:func:`objective_values` turns the engine's per-episode metrics into the objective of each
episode; :func:`eval_gains` evaluates candidate constant gain vectors on a set of episodes in
one engine. This module depends only on the native module and NumPy, so that the offline
tuner (:mod:`rovtune.tune`), the policies (:mod:`rovtune.policies`) and
:mod:`rovtune.oracle_schedule` all import it and none of them imports another for it.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

import rovtune as rt


def objective_values(metrics: dict, suite) -> np.ndarray:
    """Per-episode tuning objective: ``iae_cross_track``, plus ``corridor x (duration -
    time simulated)`` for an episode that diverged (ended early); ``inf`` if not finite."""
    iae = np.asarray(metrics["iae_cross_track"], dtype=np.float64)
    div = np.asarray(metrics["diverged"], dtype=np.float64) > 0.5
    ran = np.asarray(metrics["duration"], dtype=np.float64)
    corridor = float(suite.to_dict().get("corridor", 0.0))
    rest = np.where(np.isfinite(ran), np.maximum(suite.duration - ran, 0.0), suite.duration)
    f = iae + np.where(div, corridor * rest, 0.0)
    return np.where(np.isfinite(f), f, np.inf)


def episode_seeds(suite, episodes: Sequence[int]) -> np.ndarray:
    """The stream seeds of suite episodes ``episodes`` (``base_seed + i``), as ``uint64``."""
    return np.asarray([suite.base_seed + int(i) for i in episodes], dtype=np.uint64)


def eval_gains(suite, gains: np.ndarray, episodes: Sequence[int], *, threads=None,
               controller: str = "fuzzy") -> np.ndarray:
    """Objective of each candidate gain vector (rows of ``gains``) over ``episodes``:
    shape ``(C, E)``. All ``C x E`` simulations run in one engine on the fast path."""
    gains = np.atleast_2d(np.asarray(gains, dtype=np.float64))
    C, E = len(gains), len(episodes)
    eng = rt.Engine(suite, C * E, threads=threads, autoreset="disabled", controller=controller)
    try:
        eng.reset(np.tile(episode_seeds(suite, episodes), C))
        eng.run_gains(np.ascontiguousarray(np.repeat(gains, E, axis=0)))
        return objective_values(eng.episode_metrics(), suite).reshape(C, E)
    finally:
        eng.close()
