"""A native stable-baselines3 ``VecEnv`` over the Rust batch engine (extra ``rovtune[agents]``).

stable-baselines3 does not accept a Gymnasium ``VectorEnv``, so :class:`RovtuneVecEnv`
implements SB3's own ``VecEnv`` directly on one :class:`rovtune.Engine` in ``same_step``
autoreset mode: no subprocesses, no per-environment Python objects, one native call per step.
The only Python loop is over the environments whose episode ended in this step, to fill their
info dicts (``terminal_observation``, ``TimeLimit.truncated``, ``episode``, ``is_success``,
``metrics``, ``end_reason``).

:func:`console_logger` is the logger to give a model that logs no files: SB3's default one
makes an empty ``SB3-<date>`` folder in the system's temporary directory at every ``learn``.

This is the only module of the package that imports stable-baselines3.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.logger import HumanOutputFormat, Logger
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

import rovtune
from rovtune.envs.options import SINGLE_ENV_OPTIONS, ScenarioOverrides, parse_options, suite_label
from rovtune.envs.tuning import build_engine, check_batch_args, end_reason_names, observation_box

__all__ = ["RovtuneVecEnv"]


class RovtuneVecEnv(VecEnv):
    """``num_envs`` rovtune environments as one stable-baselines3 ``VecEnv``.

    Follows SB3's conventions: ``reset()`` returns the observations only (reset infos in
    ``reset_infos``); environments that end are reset in the same step, their last
    observation is in ``infos[i]["terminal_observation"]`` and
    ``infos[i]["TimeLimit.truncated"]`` is ``truncated and not terminated``; ``seed(s)`` and
    ``set_options(...)`` take effect at the next ``reset()``, environment ``i`` getting seed
    ``s + i``. Works with ``VecNormalize``, ``VecMonitor``, ``evaluate_policy`` and every SB3
    algorithm with a ``Box`` action space.

    Episode statistics: with ``monitor=True`` (default) the env itself adds SB3's
    ``infos[i]["episode"] = {"r", "l", "t"}`` at the end of every episode (what
    ``Monitor``/``VecMonitor`` would add), and ``env_is_wrapped(Monitor)`` answers ``True``, so
    SB3's loggers and ``evaluate_policy`` use it directly. Wrapping such an env in
    ``VecMonitor`` works but SB3 warns that the statistics are overwritten; pass
    ``monitor=False`` to leave the bookkeeping to ``VecMonitor``.
    ``infos[i]["metrics"]`` (docs/model.md section 8 metrics of the episode), ``["end_reason"]`` and
    ``["is_success"]`` are always added at the end of an episode. ``end_reason`` is the name
    in :data:`rovtune.END_REASONS` of why the episode ended (``"time_limit"``, ``"corridor"``
    or ``"non_finite"``; from the engine's ``info()["last_end_reason"]``, which survives the
    same-step reset).

    Buffers: the ``infos`` list and its dicts are reused from step to step (the dicts of the
    environments that ended in the previous step are cleared); observations, rewards and dones
    are fresh arrays every step. Copy an info dict to keep it beyond the next step.

    Arguments: ``suite``, ``num_envs`` and the engine arguments of
    :class:`rovtune.envs.FuzzyPidTuningVectorEnv` (``decision_periods``, ``action_mode``,
    ``gain_ranges``, ``residual_scale``, ``controller``, ``reward_weights``,
    ``project_certified``, ``threads``), plus
    ``seed`` (applied at the first reset), ``monitor`` and ``render_mode``.

    ``get_attr``/``set_attr``/``env_method`` act on light per-environment views: shared
    attributes (``render_mode``, ``observation_space``, ``engine``, ...) come from this env;
    per-environment methods are ``render()``, ``scenario()``, ``gains()``, ``state()``;
    ``set_attr`` sets a shared attribute and therefore needs all indices.
    """

    def __init__(
        self,
        suite: str | os.PathLike[str] | rovtune.Suite = "train",
        num_envs: int = 8,
        *,
        seed: int | None = None,
        decision_periods: int = 10,
        action_mode: str = "absolute",
        gain_ranges: Mapping[str, Sequence[float]] | None = None,
        residual_scale: float = 0.5,
        controller: str = "fuzzy",
        reward_weights: Mapping[str, float] | None = None,
        project_certified: bool = False,
        threads: int | None = None,
        monitor: bool = True,
        render_mode: str | None = None,
    ) -> None:
        check_batch_args(render_mode, num_envs)
        base, self._kwargs, self.engine = build_engine(
            suite,
            num_envs,
            threads=threads,
            autoreset="same_step",
            decision_periods=decision_periods,
            action_mode=action_mode,
            gain_ranges=gain_ranges,
            residual_scale=residual_scale,
            controller=controller,
            reward_weights=reward_weights,
            project_certified=project_certified,
        )
        self.suite_name = suite_label(suite)
        self.num_envs = int(num_envs)  # needed by get_attr inside super().__init__
        self.render_mode = render_mode
        self.monitor = bool(monitor)
        self._scenario = ScenarioOverrides(base)
        self._closed = False
        observation_space = observation_box(self.engine.obs_dim)  # Box(-10, 10): the engine's clamp
        action_space = spaces.Box(-1.0, 1.0, (self.engine.act_dim,), np.float32)
        super().__init__(self.num_envs, observation_space, action_space)
        self._actions: np.ndarray | None = None
        self._infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        self._dirty: np.ndarray = np.zeros(0, dtype=np.intp)
        self._episode_returns = np.zeros(self.num_envs, dtype=np.float64)
        self._episode_lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._t_start = time.time()
        self._started = False
        #: Seconds spent inside ``Engine.step`` (and ``Engine.reset``) since construction.
        self.engine_time = 0.0
        #: Number of ``step`` calls since construction.
        self.step_calls = 0
        self._renderer: Any = None
        if seed is not None:
            self.seed(seed)

    # ------------------------------------------------------------------ VecEnv API
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """SB3's ``seed``: environment ``i`` gets ``seed + i`` at the next ``reset()``.

        A seed that is not an int in ``[0, 2**64 - num_envs]`` is a ``ConfigError`` naming
        the value received (SB3's own version fails on ``"x"`` with an unrelated message)."""
        if seed is not None and not (_valid_seed(seed) and int(seed) + self.num_envs - 1 < 2**64):
            raise rovtune.ConfigError(
                f"seed: expected an int in [0, 2**64 - num_envs] or None, got {seed!r}")
        return super().seed(None if seed is None else int(seed))

    def reset(self) -> np.ndarray:
        """Reset every environment with the pending seeds and options; returns observations."""
        self._check_open()
        options = self._options[0] if self._options else {}
        if any(opt != options for opt in self._options[1:]):
            raise rovtune.ConfigError(
                "set_options: all environments of a RovtuneVecEnv share one suite; "
                "pass the same options for every environment"
            )
        overrides, _ = parse_options(options or None, SINGLE_ENV_OPTIONS)
        suite = self._scenario.prepare(overrides)
        seeds_list = self._seeds
        has_seed = np.array([s is not None for s in seeds_list], dtype=np.bool_)
        if has_seed.any():
            bad = [s for s in seeds_list if s is not None and not _valid_seed(s)]
            if bad:
                raise rovtune.ConfigError(f"seed: expected ints in [0, 2**64), got {bad[0]!r}")
        self._scenario.commit(self.engine, suite, overrides)
        t0 = time.perf_counter()
        if has_seed.all():
            obs = self.engine.reset(seeds=np.asarray(seeds_list, dtype=np.uint64))
        elif has_seed.any():
            seeds = np.asarray([0 if s is None else s for s in seeds_list], dtype=np.uint64)
            self.engine.reset(seeds=seeds, mask=has_seed)
            obs = self.engine.reset(mask=~has_seed)
        else:
            obs = self.engine.reset()
        self.engine_time += time.perf_counter() - t0
        self._reset_seeds()
        self._reset_options()
        self._started = True
        self._episode_returns[:] = 0.0
        self._episode_lengths[:] = 0
        for i in self._dirty:
            self._infos[i].clear()
        self._dirty = np.zeros(0, dtype=np.intp)
        scenarios = self.engine.scenarios()
        self.reset_infos = [
            {"scenario": {k: float(v[i]) for k, v in scenarios.items()}}
            for i in range(self.num_envs)
        ]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every environment once (same-step autoreset)."""
        if not self._started:
            self._check_open()
            raise rovtune.StateError("step() before reset(): call reset() first")
        t0 = time.perf_counter()
        obs, rewards, terminated, truncated, ep = self.engine.step(np.asarray(self._actions), episodes=True)
        self.engine_time += time.perf_counter() - t0
        self.step_calls += 1
        dones = terminated | truncated
        infos = self._infos
        for i in self._dirty:
            infos[i].clear()
        if self.monitor:
            self._episode_returns += rewards
            self._episode_lengths += 1
        if dones.any():
            self._dirty = idx = np.flatnonzero(dones)
            self._fill_end_infos(idx, terminated, truncated, ep)
        elif self._dirty.size:
            self._dirty = np.zeros(0, dtype=np.intp)
        return obs, rewards, dones, infos

    def close(self) -> None:
        """Release the engine; calling it twice is safe."""
        if self._closed:
            return
        self._closed = True
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.engine.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute ``attr_name`` of each selected environment (see the class docstring)."""
        return [getattr(_EnvView(self, i), attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set a shared attribute; the environments of one engine cannot differ."""
        selected = list(self._get_indices(indices))
        if sorted(selected) != list(range(self.num_envs)):
            raise rovtune.ConfigError(
                f"set_attr({attr_name!r}): the environments of a RovtuneVecEnv share their "
                "attributes; set it for all indices"
            )
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call ``method_name`` on each selected environment's view."""
        return [
            getattr(_EnvView(self, i), method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """``True`` for SB3's ``Monitor`` when ``monitor=True`` (episode stats built in)."""
        from stable_baselines3.common.monitor import Monitor

        wrapped = self.monitor and isinstance(wrapper_class, type) and issubclass(Monitor, wrapper_class)
        return [bool(wrapped) for _ in self._get_indices(indices)]

    def get_images(self) -> list[np.ndarray | None]:
        """One RGB frame per environment (``render_mode="rgb_array"``)."""
        return [self._render_env(i) for i in range(self.num_envs)]

    # ------------------------------------------------------------------ helpers
    def config(self) -> dict[str, Any]:
        """The engine keyword arguments, suite label and number of environments."""
        return {"suite": self.suite_name, "num_envs": self.num_envs, **self._kwargs}

    def _check_open(self) -> None:
        if self._closed:
            raise rovtune.StateError("the environment is closed")

    def _fill_end_infos(
        self, idx: np.ndarray, terminated: np.ndarray, truncated: np.ndarray, ep: tuple[np.ndarray, ...]
    ) -> None:
        """The info dicts of the envs ``idx`` that ended, from the step's episode buffers
        (``Engine.step(..., episodes=True)``: metrics, end reason and final observation of
        the episode that ended, copied for those envs only)."""
        _, metrics, end_reason, _, _, _, _, final_obs = ep
        final = final_obs[idx]
        names = rovtune.METRIC_NAMES
        columns = metrics[:, idx].T.tolist()
        reasons = end_reason_names(end_reason[idx])
        success = names.index("success") if "success" in names else None
        now = round(time.time() - self._t_start, 6)
        infos = self._infos
        for j, i in enumerate(idx.tolist()):
            term = bool(terminated[i])
            info = infos[i]
            info["terminal_observation"] = final[j]
            info["TimeLimit.truncated"] = bool(truncated[i]) and not term
            info["metrics"] = dict(zip(names, columns[j]))
            info["end_reason"] = reasons[j]
            if success is not None:
                info["is_success"] = bool(columns[j][success] > 0.5)
            if self.monitor:
                info["episode"] = {
                    "r": float(self._episode_returns[i]),
                    "l": int(self._episode_lengths[i]),
                    "t": now,
                }
        if self.monitor:
            self._episode_returns[idx] = 0.0
            self._episode_lengths[idx] = 0

    def _render_env(self, i: int) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from rovtune.envs.render import TrajectoryRecorder, TrajectoryRenderer

        if self._renderer is None:
            self._renderer = TrajectoryRenderer()
        state = self.engine.state()
        pose = TrajectoryRecorder()
        pose.append(state["x"][i], state["y"][i], state["psi"][i])
        title = f"{self.suite_name} env {i}  t = {float(state['time'][i]):.1f} s"
        return self._renderer.render(self.engine.path_points(i), pose, title)


def console_logger(verbose: int) -> Logger:
    """The logger SB3 would make without tensorboard, minus its side effect.

    Without a ``tensorboard_log`` folder SB3 configures a logger that prints to standard
    output when ``verbose >= 1`` and writes no files, but it still creates an empty
    ``SB3-<date>`` folder under :func:`tempfile.gettempdir` at every ``learn`` call. This one
    has no folder: ``model.set_logger(console_logger(model.verbose))`` before ``learn``.
    """
    return Logger(folder=None, output_formats=[HumanOutputFormat(sys.stdout)] if verbose >= 1 else [])


def _valid_seed(seed: Any) -> bool:
    """A Python or numpy integer (not a bool) in [0, 2**64)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        return False
    return 0 <= int(seed) < 2**64


class _EnvView:
    """A per-environment view for ``get_attr``/``env_method`` (attributes fall back to the VecEnv)."""

    def __init__(self, venv: RovtuneVecEnv, index: int) -> None:
        self._venv = venv
        self._index = index

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self._venv, name)

    def render(self) -> np.ndarray | None:
        """RGB frame of this environment (only its current pose; no trajectory history)."""
        return self._venv._render_env(self._index)

    def scenario(self) -> dict[str, float]:
        """Scenario parameters of this environment's current episode."""
        return {k: float(v[self._index]) for k, v in self._venv.engine.scenarios().items()}

    def gains(self) -> np.ndarray:
        """Gain vector in use (``rovtune.GAIN_NAMES`` order)."""
        return self._venv.engine.gains()[self._index].copy()

    def state(self) -> dict[str, float]:
        """Current vehicle and path-following state."""
        return {k: float(v[self._index]) for k, v in self._venv.engine.state().items()}
