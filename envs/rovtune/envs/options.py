"""Suite resolution and reset-option validation shared by the rovtune environments.

Both :class:`~rovtune.envs.tuning.FuzzyPidTuningEnv` and
:class:`~rovtune.envs.vector.FuzzyPidTuningVectorEnv` (and the stable-baselines3 adapter
:class:`rovtune.sb3.RovtuneVecEnv`) accept the same ``reset(options=...)`` dictionary:

``{"scenario": {dotted suite key: value, ...}}``
    Overrides of the environment's *base* suite (the ``suite`` constructor argument), passed to
    :meth:`rovtune.Suite.with_overrides`, e.g. ``{"speed.u_cmd": 1.5, "path.kinds":
    ["circle"], "current.speed": [0.0, 0.3], "vehicle": "bluerov2_heavy", "paper_mode": True}``.
    A number sets a range to a point. The overrides hold for the episode this reset starts and
    for every episode started automatically after it; the next ``reset()`` without a
    ``"scenario"`` key goes back to the base suite (Gymnasium semantics: options apply to the
    reset they are passed to).

``{"reset_mask": bool array of shape (num_envs,)}`` (vector environment only)
    Reset only the selected sub-environments (Gymnasium's convention).

Anything else (an unknown key, a wrong type, ``low > high``, an unknown suite field) raises
:class:`rovtune.ConfigError` *before* anything changes: the environment, its random
generator and its engine are left exactly as they were.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

import rovtune

#: The reset-option key holding the dotted suite overrides.
SCENARIO_KEY = "scenario"
#: The reset-option key selecting sub-environments to reset (vector environments only).
RESET_MASK_KEY = "reset_mask"
#: Option keys the single environment accepts.
SINGLE_ENV_OPTIONS = frozenset({SCENARIO_KEY})
#: Option keys the vector environments accept.
VECTOR_ENV_OPTIONS = frozenset({SCENARIO_KEY, RESET_MASK_KEY})


def resolve_suite(suite: str | os.PathLike[str] | rovtune.Suite) -> rovtune.Suite:
    """Turn a builtin suite name, a suite TOML path or a :class:`rovtune.Suite` into a Suite.

    Raises :class:`rovtune.ConfigError` naming the argument when ``suite`` is none of these.
    """
    if isinstance(suite, rovtune.Suite):
        return suite
    if isinstance(suite, (str, os.PathLike)):
        text = os.fspath(suite)
        if text in rovtune.builtin_suites():
            return rovtune.Suite.builtin(text)
        if os.path.isfile(text):
            return rovtune.Suite.load(text)
        raise rovtune.ConfigError(
            f"suite: {text!r} is neither a builtin suite {sorted(rovtune.builtin_suites())} "
            "nor an existing suite TOML file"
        )
    raise rovtune.ConfigError(
        f"suite: expected a builtin suite name, a TOML path or a rovtune.Suite, "
        f"got {type(suite).__name__}"
    )


def suite_label(suite: str | os.PathLike[str] | rovtune.Suite) -> str:
    """A short, human-readable label of a ``suite`` argument (for configs and reprs)."""
    if isinstance(suite, rovtune.Suite):
        return suite.name
    return os.fspath(suite)


def parse_options(
    options: Mapping[str, Any] | None, allowed: frozenset[str]
) -> tuple[dict[str, Any] | None, Any]:
    """Validate a reset ``options`` dictionary (no state change).

    Returns ``(scenario_overrides_or_None, reset_mask_or_None)``. Shape and dtype checks of the
    reset mask are left to :func:`check_reset_mask`, which needs ``num_envs``.
    """
    if options is None:
        return None, None
    if not isinstance(options, Mapping):
        raise rovtune.ConfigError(
            f"options: expected a dict or None, got {type(options).__name__}"
        )
    unknown = [key for key in options if key not in allowed]
    if unknown:
        raise rovtune.ConfigError(
            f"options: unknown key(s) {sorted(map(str, unknown))}; "
            f"allowed keys: {sorted(allowed)} (scenario changes go under "
            f"options['{SCENARIO_KEY}'] as dotted suite keys)"
        )
    scenario = options.get(SCENARIO_KEY)
    if scenario is not None:
        if not isinstance(scenario, Mapping):
            raise rovtune.ConfigError(
                f"options['{SCENARIO_KEY}']: expected a dict of dotted suite keys, "
                f"got {type(scenario).__name__}"
            )
        bad = [key for key in scenario if not isinstance(key, str)]
        if bad:
            raise rovtune.ConfigError(
                f"options['{SCENARIO_KEY}']: keys must be strings, got {bad!r}"
            )
        scenario = dict(scenario)
    return scenario, options.get(RESET_MASK_KEY)


def check_reset_mask(mask: Any, num_envs: int) -> np.ndarray:
    """Validate ``options["reset_mask"]``: a bool array of shape ``(num_envs,)``, not all False."""
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
        raise rovtune.ConfigError(
            f"options['{RESET_MASK_KEY}']: expected a numpy bool array, got "
            f"{type(mask).__name__}{'' if not isinstance(mask, np.ndarray) else ' of ' + str(mask.dtype)}"
        )
    if mask.shape != (num_envs,):
        raise rovtune.ConfigError(
            f"options['{RESET_MASK_KEY}']: expected shape ({num_envs},), got {mask.shape}"
        )
    if not mask.any():
        raise rovtune.ConfigError(f"options['{RESET_MASK_KEY}']: selects no environment")
    return np.ascontiguousarray(mask)


class ScenarioOverrides:
    """The base suite of an environment and the reset-option overrides in force.

    Use :meth:`prepare` (validation only, may raise) before touching any state, then
    :meth:`commit` once everything else has been validated too.
    """

    def __init__(self, base: rovtune.Suite) -> None:
        self.base = base
        self.overrides: dict[str, Any] = {}

    def prepare(self, overrides: dict[str, Any] | None) -> rovtune.Suite | None:
        """The suite the next episodes should use, or ``None`` when nothing changes.

        Raises :class:`rovtune.ConfigError` for bad overrides; changes nothing.
        """
        overrides = overrides or {}
        if not overrides and not self.overrides:
            return None
        return self.base.with_overrides(overrides) if overrides else self.base

    def commit(
        self, engine: rovtune.Engine, suite: rovtune.Suite | None, overrides: dict[str, Any] | None
    ) -> None:
        """Install ``suite`` (from :meth:`prepare`) in ``engine`` and remember the overrides."""
        if suite is None:
            return
        engine.set_suite(suite)
        self.overrides = dict(overrides or {})

    # Suites are native objects: pickle them as their TOML text.
    def __getstate__(self) -> dict[str, Any]:
        return {"base_toml": self.base.to_toml(), "overrides": self.overrides}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.base = rovtune.Suite.from_toml(state["base_toml"])
        self.overrides = dict(state["overrides"])


def seed_array(seed: int | None, num_envs: int, fallback: np.random.Generator) -> np.ndarray:
    """Seeds ``seed + i`` of the sub-environments as ``uint64`` (Gymnasium's convention).

    ``seed=None`` draws a base seed from ``fallback``. A negative or too large seed raises
    :class:`rovtune.ConfigError`.
    """
    if seed is None:
        base = int(fallback.integers(0, 2**62))
    else:
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
            raise rovtune.ConfigError(f"seed: expected a non-negative int, got {seed!r}")
        base = int(seed)
    if base < 0 or base + num_envs - 1 >= 2**64:
        raise rovtune.ConfigError(f"seed: {base} is outside [0, 2**64 - num_envs]")
    return np.arange(num_envs, dtype=np.uint64) + np.uint64(base)
