"""The keyword arguments of :class:`rovtune.Engine` that define the task a policy runs on:
one definition, with the engine's defaults.

``threads`` and ``autoreset`` are also engine arguments, but they only say how the engine
runs (results do not depend on them), so they are not part of a task and are not listed.

* :data:`ENGINE_DEFAULTS` / :data:`ENGINE_KWARGS`: every task argument (in the order of the
  native engine's list) and its default, as in ``rovtune/_core.pyi``. Used by
  :class:`rovtune.policies.SB3Policy` (the arguments a trained model's ``config.yaml``
  gives) and by ``rovtune train`` (the ``env_kwargs`` of its hyperparameter files).
* :func:`env_engine_kwargs`: those the environments take as constructor arguments
  (:class:`rovtune.envs.tuning.FuzzyPidTuningEnv`; the vector env and
  :class:`rovtune.sb3.RovtuneVecEnv` take the same, a test checks it).

``tests/test_harness.py`` checks these against the native engine (its list of known
arguments), the ``.pyi`` stub and the environments' signatures, so a new engine argument
fails a test until it is added here.
"""

from __future__ import annotations

import inspect
from typing import Any

from rovtune.envs.tuning import FuzzyPidTuningEnv

#: Task arguments of :class:`rovtune.Engine` and their defaults.
ENGINE_DEFAULTS: dict[str, Any] = {
    "decision_periods": 10,
    "action_mode": "absolute",
    "gain_ranges": None,
    "residual_scale": 0.5,
    "controller": "fuzzy",
    "reward_weights": None,
    "project_certified": False,
}
#: Their names.
ENGINE_KWARGS: tuple[str, ...] = tuple(ENGINE_DEFAULTS)
#: Engine arguments that are not part of the task (how it runs, not what it computes).
RUN_KWARGS: tuple[str, ...] = ("threads", "autoreset")


def env_engine_kwargs() -> tuple[str, ...]:
    """The task arguments the rovtune environments accept, in :data:`ENGINE_KWARGS` order."""
    params = inspect.signature(FuzzyPidTuningEnv.__init__).parameters
    return tuple(k for k in ENGINE_KWARGS if k in params)
