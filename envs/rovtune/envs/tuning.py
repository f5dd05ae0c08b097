"""The single Gymnasium environment ``rovtune/FuzzyPidTuning-v0``.

:class:`FuzzyPidTuningEnv` is a thin shell around one :class:`rovtune.Engine` with one
environment and autoreset disabled: the engine maps actions onto gains, simulates the
decision interval, computes reward, termination, truncation and the observation. This module
adds Gymnasium's conventions (seeding through ``reset``, Python scalars, info dicts), reset
options (:mod:`rovtune.envs.options`) and ``rgb_array`` rendering (:mod:`rovtune.envs.render`).

It also holds the helpers shared with :class:`~rovtune.envs.vector.FuzzyPidTuningVectorEnv` and
:class:`rovtune.sb3.RovtuneVecEnv`: :func:`build_engine` (the one place where an environment
resolves its suite and creates its engine), :func:`check_render_mode`, :func:`check_batch_args`
and :func:`end_reason_names`.

The documentation tables (observation entries) are generated from the engine's own constants
(:data:`rovtune.OBS_NAMES` and friends) when this module is imported, so they cannot drift from
the native code.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces

import rovtune
from rovtune import _core
from rovtune.envs.options import (
    SINGLE_ENV_OPTIONS,
    ScenarioOverrides,
    parse_options,
    resolve_suite,
    seed_array,
    suite_label,
)

#: Render modes of the rovtune environments.
RENDER_MODES = ("rgb_array",)

_OBS_TABLE_MARK = "{observation_table}"

#: Bound of every observation entry: the engine scales each entry to order one and clamps it to
#: ``[-OBS_BOUND, OBS_BOUND]`` (non-finite values become 0), see ``observe_block`` in
#: ``rust/core/src/engine.rs``.
OBS_BOUND = 10.0


def observation_box(obs_dim: int) -> spaces.Box:
    """The observation space of one environment: ``Box(-10, 10, (obs_dim,), float32)``."""
    return spaces.Box(-OBS_BOUND, OBS_BOUND, (int(obs_dim),), np.float32)


def episode_steps(suite: rovtune.Suite, decision_periods: int) -> int:
    """Decision steps of an episode of ``suite`` that is not ended early.

    An episode has ``round(duration / control_period)`` samples (rounded half up, as the
    engine does) and a step simulates ``decision_periods`` of them; the last step may be
    shorter.
    """
    samples = math.floor(suite.duration / suite.control_period + 0.5)
    return -(-samples // int(decision_periods))


def spec_with_steps(spec: Any, steps: int | None) -> Any:
    """``spec`` (a :class:`gymnasium.envs.registration.EnvSpec` or ``None``) with
    ``max_episode_steps`` filled in by ``steps`` when it is unset.

    ``gymnasium.make`` and ``make_vec`` assign the environment a spec whose
    ``max_episode_steps`` is ``None`` (the registration cannot know it: it depends on the
    suite and ``decision_periods``); the environments' ``spec`` setter passes it through this
    function, so ``env.spec.max_episode_steps`` tells the length of the episodes of the base
    suite. No ``TimeLimit`` wrapper is added: the engine truncates by itself.
    """
    if spec is None or steps is None or getattr(spec, "max_episode_steps", 0) is not None:
        return spec
    spec = copy.copy(spec)
    spec.max_episode_steps = int(steps)
    return spec


def observation_table() -> str:
    """A markdown table of the observation entries, built from the native module's constants.

    Rows come from :data:`rovtune.OBS_NAMES`; the unit, scale and description columns are
    added when the native module provides ``OBS_UNITS``, ``OBS_SCALES`` and
    ``OBS_DESCRIPTIONS`` (tuples parallel to ``OBS_NAMES``).
    """
    names = list(getattr(_core, "OBS_NAMES", ()))
    columns = [("Num", [str(i) for i in range(len(names))]), ("Name", [f"`{n}`" for n in names])]
    for attr, title in (("OBS_UNITS", "Unit"), ("OBS_SCALES", "Scale (entry = value / scale)"),
                        ("OBS_DESCRIPTIONS", "Description")):
        values = getattr(_core, attr, None)
        if values is not None and len(values) == len(names):
            columns.append((title, [f"{v:g}" if isinstance(v, float) else str(v) for v in values]))
    rows = ["| " + " | ".join(title for title, _ in columns) + " |",
            "|" + "|".join("---" for _ in columns) + "|"]
    for i in range(len(names)):
        rows.append("| " + " | ".join(col[i] for _, col in columns) + " |")
    if len(columns) == 2:
        rows.append("")
        rows.append("Entries are scaled to order one and clamped to [-10, 10] by the engine; "
                    "units and scales of each entry: `docs/envs.md`.")
    return "\n".join("    " + row if row else "" for row in rows)


def fill_doc(doc: str | None) -> str:
    """Insert the generated tables into an environment docstring."""
    return (doc or "").replace(_OBS_TABLE_MARK, observation_table().lstrip())


def check_render_mode(render_mode: str | None) -> None:
    """Raise :class:`rovtune.ConfigError` unless ``render_mode`` is ``None`` or in :data:`RENDER_MODES`."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise rovtune.ConfigError(
            f"render_mode: {render_mode!r} is not one of {list(RENDER_MODES)} or None"
        )


def check_batch_args(render_mode: str | None, num_envs: Any) -> int:
    """Validate the ``render_mode`` and ``num_envs`` of a batched env; returns ``num_envs``."""
    check_render_mode(render_mode)
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise rovtune.ConfigError(f"num_envs: expected a positive int, got {num_envs!r}")
    return int(num_envs)


class EngineSetup(NamedTuple):
    """What :func:`build_engine` returns."""

    #: The resolved ``suite`` argument: the environment's base suite.
    base: rovtune.Suite
    #: The engine keyword arguments besides ``threads`` and ``autoreset``, kept for ``config()``.
    kwargs: dict[str, Any]
    #: The engine holding all of the environment's sub-environments.
    engine: rovtune.Engine


def build_engine(
    suite: str | os.PathLike[str] | rovtune.Suite,
    num_envs: int,
    *,
    threads: int | None,
    autoreset: str,
    decision_periods: int,
    action_mode: str,
    gain_ranges: Mapping[str, Sequence[float]] | None,
    residual_scale: float,
    controller: str,
    reward_weights: Mapping[str, float] | None,
    project_certified: bool = False,
) -> EngineSetup:
    """Resolve ``suite`` and create the :class:`rovtune.Engine` of a rovtune environment.

    The one place where :class:`FuzzyPidTuningEnv` (1 env, ``autoreset="disabled"``),
    :class:`~rovtune.envs.vector.FuzzyPidTuningVectorEnv` (``"next_step"``) and
    :class:`rovtune.sb3.RovtuneVecEnv` (``"same_step"``) build their engine.
    Raises :class:`rovtune.ConfigError` for a bad suite or engine argument.
    """
    base = resolve_suite(suite)
    kwargs = {  # copies of the caller's mappings (the environment's config() must not alias them)
        "decision_periods": decision_periods,
        "action_mode": action_mode,
        "gain_ranges": None if gain_ranges is None else {k: tuple(v) for k, v in gain_ranges.items()},
        "residual_scale": residual_scale,
        "controller": controller,
        "reward_weights": None if reward_weights is None else dict(reward_weights),
        "project_certified": project_certified,
    }
    engine = rovtune.Engine(base, int(num_envs), threads=threads, autoreset=autoreset, **kwargs)
    return EngineSetup(base, kwargs, engine)


def end_reason_names(codes: np.ndarray) -> list[str]:
    """Map ``Engine.info()["end_reason"]`` codes to the names of :data:`rovtune.END_REASONS`."""
    names = rovtune.END_REASONS
    return [names[int(c)] if 0 <= int(c) < len(names) else f"code_{int(c)}" for c in codes]


class FuzzyPidTuningEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Online retuning of a hybrid fuzzy P+ID heading controller of an underwater vehicle that
    follows a path (docs/model.md section 9; the controller of "Path-following control of remotely
    operated vehicle based on improved hybrid fuzzy PID control"). Every step the agent picks
    the fuzzy gains `K`, `lambda`, `Ge`, `Gu` (more in the extended mode); the simulator then
    runs `decision_periods` control periods of `T = 0.1 s` (default 10, one second) of the
    REMUS-100 (or another vehicle) under current and disturbance forces with those gains.
    Episodes are drawn from a *scenario suite* (path type and size, commanded speed and its
    steps, drifting ocean current, start offset, disturbances); the same suite and seed give
    the same episode on any machine.

    All the work happens in Rust (`rovtune.Engine`, one environment, autoreset disabled).

    ## Action Space

    `Box(-1, 1, (engine.act_dim,), float32)`; values outside [-1, 1] are clipped, NaN and inf
    raise `rovtune.ActionError`.

    - `action_mode="absolute"` (4 actions): each entry maps onto the range of `K` in [1, 12]
      (log scale), `lambda` in [0, 1], `Ge` in [1 deg, 45 deg] (log), `Gu` in [0.05, 1.5] (log);
      `gain_ranges` overrides the ranges.
    - `action_mode="residual"` (4 actions): the normalised gains move around the paper's values
      (`K=5, lambda=0.9, Ge=10 deg, Gu=0.35`) by at most `residual_scale`; action 0 is the
      paper's controller.
    - `action_mode="extended"` (9 actions): all of `rovtune.GAIN_NAMES`, i.e. also `Kp`, `KI`,
      `KD` and the guidance gains `k_N`, `psi_l`.

    `env.unwrapped.engine.map_actions(a[None])` returns the gain vector an action gives.

    ## Observation Space

    `Box(-10, 10, (engine.obs_dim,), float32)`: every entry is a physical value divided by a
    fixed scale, then clamped by the engine to [-10, 10] (non-finite values become 0):

    {observation_table}

    ## Rewards

    Computed by the engine once per decision step over its `P = decision_periods` control
    periods of `T = 0.1 s`, aligned with the evaluation metrics (cross-track error first):

    `r = -(w_ct sum|l_n| T + w_h sum e^2 T + w_d sum d^2 T) / (P T)`

    i.e. minus the interval means of `|l_n|` (m), of the squared heading error `e` (rad^2) and
    of the squared rudder angle `d` (rad^2), weighted by `reward_weights` (defaults
    `{"cross_track": 1.0, "heading": 0.1, "rudder": 0.01, "divergence": 1.0}`). When the
    episode ends by divergence the step also gets `-w_div * corridor * remaining_time / (P T)`,
    as if the vehicle had stayed at the corridor edge for the rest of the episode, so leaving
    the corridor never pays.

    ## Starting State

    The vehicle starts at rest at `P(0) + R(psi_SF(0)) [along_offset, lateral_offset]`, heading
    `psi_SF(0) + heading_error`, with the offsets, the commanded speed, current and disturbance
    drawn from the suite (`train`: lateral offset in [-10, 10] m, heading error in [-45, 45] deg).
    The gains start at the paper's values until the first action.

    ## Episode End

    1. Termination: the vehicle leaves the corridor `|l_n| > suite corridor` (30 m in `train`)
       or its state becomes non-finite (`info["end_reason"]` is `"corridor"` or
       `"non_finite"`).
    2. Truncation: the episode time limit (`suite.duration`, 100 s = 100 decision steps by
       default; `info["end_reason"] == "time_limit"`). The engine truncates by itself (no
       `TimeLimit` wrapper); `env.spec.max_episode_steps` (set when the environment comes
       from `gymnasium.make`) and `env.unwrapped.max_episode_steps` give the number of steps,
       `ceil(round(duration / T) / decision_periods)`, of the base suite (a reset option
       changing `duration` or `control_period` changes it for that episode only).

    At the end of an episode `info["metrics"]` holds the docs/model.md section 8 metrics
    (`rovtune.METRIC_NAMES`) of the episode. Stepping a finished episode raises
    `rovtune.StateError` (call `reset()`).

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import rovtune
    >>> env = gym.make("rovtune/FuzzyPidTuning-v0", suite="train", decision_periods=10,
    ...                action_mode="absolute", render_mode="rgb_array")
    >>> obs, info = env.reset(seed=0, options={"scenario": {"path.kinds": ["circle"]}})
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

    ```

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `suite` | **str \\| Path \\| rovtune.Suite** | `"train"` | builtin suite name (`rovtune.builtin_suites()`), suite TOML file or Suite |
    | `decision_periods` | **int** | `10` | control periods (of `T = 0.1 s`) per step |
    | `action_mode` | **str** | `"absolute"` | `"absolute"`, `"residual"` or `"extended"` |
    | `gain_ranges` | **dict \\| None** | `None` | `{gain name: (low, high)}` overrides of the action ranges |
    | `residual_scale` | **float** | `0.5` | largest move of a normalised gain in residual mode, (0, 2] |
    | `controller` | **str** | `"fuzzy"` | `"fuzzy"` (hybrid fuzzy P+ID) or `"pid"` (eq. 8) |
    | `reward_weights` | **dict \\| None** | `None` | overrides of the reward weights |
    | `project_certified` | **bool** | `False` | move every uncertified action towards the paper's gains until the stability certificate accepts it (docs/stability.md, "Projection") |
    | `render_mode` | **str \\| None** | `None` | `"rgb_array"` or `None` |

    Reset options: `options={"scenario": {dotted suite key: value}}` overrides the suite for
    this episode (e.g. `{"speed.u_cmd": 1.5, "current.speed": [0, 0.3], "paper_mode": True,
    "vehicle": "bluerov2_heavy"}`); unknown keys raise `rovtune.ConfigError` and change
    nothing. `reset(seed=s)` restarts the episode stream at `(s, episode 0)`; later resets
    without a seed go on to episodes 1, 2, ... of that stream.

    ## Vectorized environment

    `gym.make_vec("rovtune/FuzzyPidTuning-v0", num_envs=N)` returns the native
    `rovtune.envs.FuzzyPidTuningVectorEnv` (one Rust engine stepping all N environments with
    the interpreter lock released, next-step autoreset); sub-environment i of
    `reset(seed=s)` equals this environment reset with seed `s + i`. For stable-baselines3
    use `rovtune.sb3.RovtuneVecEnv`.

    ## Version History

    * v0: initial version.
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 1}

    def __init__(
        self,
        suite: str | os.PathLike[str] | rovtune.Suite = "train",
        decision_periods: int = 10,
        action_mode: str = "absolute",
        gain_ranges: Mapping[str, Sequence[float]] | None = None,
        residual_scale: float = 0.5,
        controller: str = "fuzzy",
        reward_weights: Mapping[str, float] | None = None,
        project_certified: bool = False,
        render_mode: str | None = None,
    ) -> None:
        check_render_mode(render_mode)
        base, self._kwargs, self.engine = build_engine(
            suite,
            1,
            threads=1,
            autoreset="disabled",
            decision_periods=decision_periods,
            action_mode=action_mode,
            gain_ranges=gain_ranges,
            residual_scale=residual_scale,
            controller=controller,
            reward_weights=reward_weights,
            project_certified=project_certified,
        )
        self.suite_name = suite_label(suite)
        self.render_mode = render_mode
        self._scenario = ScenarioOverrides(base)
        self.action_space = spaces.Box(-1.0, 1.0, (self.engine.act_dim,), np.float32)
        self.observation_space = observation_box(self.engine.obs_dim)
        #: Decision steps of an episode of the base suite that does not end early.
        self.max_episode_steps = episode_steps(base, self.engine.decision_periods)
        period = base.control_period * self.engine.decision_periods
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / period}
        self._act_shape = (self.engine.act_dim,)
        self._needs_reset = True
        self._seeded = False
        self._closed = False
        self._trajectory = None
        self._renderer = None
        self._path_xy = None
        if render_mode == "rgb_array":
            from rovtune.envs.render import TrajectoryRecorder

            self._trajectory = TrajectoryRecorder()

    @property  # type: ignore[override]
    def spec(self) -> Any:
        """The Gymnasium spec (``None`` unless made by ``gymnasium.make``), with
        ``max_episode_steps`` filled in (see :func:`spec_with_steps`)."""
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, value: Any) -> None:
        self.__dict__["_spec"] = spec_with_steps(value, self.__dict__.get("max_episode_steps"))

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new episode; see the class docstring for ``seed`` and ``options``."""
        self._check_open()
        overrides, _ = parse_options(options, SINGLE_ENV_OPTIONS)
        suite = self._scenario.prepare(overrides)  # may raise: nothing changed yet
        seeds = None
        if seed is not None or not self._seeded:
            seeds = seed_array(seed, 1, self.np_random)  # validates the seed
        # Gymnasium accepts only Python ints; numpy integers passed the check above.
        super().reset(seed=None if seed is None else int(seed))
        self._scenario.commit(self.engine, suite, overrides)
        obs = self.engine.reset(seeds=seeds)
        self._seeded = True
        self._needs_reset = False
        info = self._step_info()
        info["scenario"] = {k: _scalar(v[0]) for k, v in self.engine.scenarios().items()}
        if self._trajectory is not None:
            self._trajectory.clear()
            self._path_xy = self.engine.path_points(0)
            self._record_pose()
        return obs[0], info

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply ``action`` for one decision interval (``decision_periods`` control periods)."""
        self._check_open()
        if self._needs_reset:
            raise rovtune.StateError(
                "step(): the episode has not started or has ended; call reset() first"
            )
        arr = np.asarray(action)
        if arr.shape != self._act_shape:
            raise rovtune.ActionError(
                f"action: expected shape {self._act_shape}, got {arr.shape}"
            )
        obs, reward, terminated, truncated = self.engine.step(arr.reshape(1, -1))
        term, trunc = bool(terminated[0]), bool(truncated[0])
        info = self._step_info()
        if term or trunc:
            self._needs_reset = True
            metrics = self.engine.episode_metrics()
            info["metrics"] = {k: float(v[0]) for k, v in metrics.items()}
            info["end_reason"] = end_reason_names(self.engine.info()["end_reason"])[0]
        if self._trajectory is not None:
            self._record_pose()
        return obs[0], float(reward[0]), term, trunc, info

    def render(self) -> np.ndarray | None:
        """An RGB frame (``render_mode="rgb_array"``): the view follows the vehicle, with an
        inset of the whole path, the gains in use and the current (:mod:`rovtune.envs.render`)."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; create the environment with "
                'render_mode="rgb_array"'
            )
            return None
        self._check_open()
        if self._renderer is None:
            from rovtune.envs.render import TrajectoryRenderer

            self._renderer = TrajectoryRenderer()
        path = self._path_xy if self._path_xy is not None else np.zeros((0, 2))
        traj = self._trajectory
        title = f"{self.suite_name}  t = {float(self.engine.info()['time'][0]):.1f} s"
        return self._renderer.render(path, traj, title)

    def close(self) -> None:
        """Release the engine's resources; calling it again is a no-op."""
        if self._closed:
            return
        self._closed = True
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.engine.close()

    # ------------------------------------------------------------------ helpers
    def config(self) -> dict[str, Any]:
        """The constructor arguments (suite as label), e.g. for saving a training config."""
        return {"suite": self.suite_name, **self._kwargs, "render_mode": self.render_mode}

    def _check_open(self) -> None:
        if self._closed:
            raise rovtune.StateError("the environment is closed")

    def _step_info(self) -> dict[str, Any]:
        info = self.engine.info()
        return {
            "time": float(info["time"][0]),
            "decision": int(info["decision"][0]),
            "certified": bool(info["certified"][0]),
            "gains": np.array(info["gains"][0], dtype=np.float64),
        }

    def _record_pose(self) -> None:
        assert self._trajectory is not None
        self._trajectory.append_state(self.engine.state(), self.engine.gains(), 0)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # matplotlib figures are rebuilt on demand
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def __repr__(self) -> str:
        return f"FuzzyPidTuningEnv(suite={self.suite_name!r}, action_mode={self._kwargs['action_mode']!r})"


def _scalar(value: Any) -> Any:
    """A numpy scalar as a Python int or float."""
    item = value.item() if hasattr(value, "item") else value
    return item


FuzzyPidTuningEnv.__doc__ = fill_doc(FuzzyPidTuningEnv.__doc__)
