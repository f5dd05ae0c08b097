"""The native Gymnasium vector environment of ``rovtune/FuzzyPidTuning-v0``.

:class:`FuzzyPidTuningVectorEnv` drives one :class:`rovtune.Engine` holding all ``num_envs``
environments in ``next_step`` autoreset mode. A step is one native call that simulates every
environment for one decision interval with the interpreter lock released; Python only
assembles the info dictionary (a handful of array operations, no loop over environments).
``gymnasium.make_vec("rovtune/FuzzyPidTuning-v0", num_envs=N)`` returns this class (the
``vector_entry_point`` of the registration), not a Sync/Async wrapper of single environments.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

import rovtune
from rovtune.envs.options import (
    VECTOR_ENV_OPTIONS,
    ScenarioOverrides,
    check_reset_mask,
    parse_options,
    seed_array,
    suite_label,
)
from rovtune.envs.tuning import (
    RENDER_MODES,
    build_engine,
    check_batch_args,
    end_reason_names,
    episode_steps,
    fill_doc,
    observation_box,
    spec_with_steps,
)


class FuzzyPidTuningVectorEnv(VectorEnv):
    """
    ## Description

    `num_envs` independent copies of `rovtune.envs.FuzzyPidTuningEnv` (see its docstring for
    the task, the action mapping, the reward and the episode end), stepped together by one
    Rust engine. Sub-environment `i` is exactly the single environment reset with seed
    `s + i`: same observations, rewards, terminations and truncations, bit for bit, whatever
    `num_envs` and `threads`.

    ## Action Space

    `Box(-1, 1, (num_envs, act_dim), float32)` (batched `single_action_space`). The array is
    handed to the engine without a copy when it is C-contiguous `float32` or `float64`; other
    dtypes, wrong shapes, non-contiguous arrays, NaN and inf raise `rovtune.ActionError` and
    change nothing.

    ## Observation Space

    `Box(-10, 10, (num_envs, obs_dim), float32)`, rows as in the single environment (entries
    clamped to [-10, 10] by the engine):

    {observation_table}

    ## Rewards

    As the single environment, per sub-environment; `reward_weights` applies to all.

    ## Starting State

    As the single environment; every sub-environment draws its own scenario from the suite.

    ## Episode End

    Termination (corridor, non-finite state) and truncation (time limit) per sub-environment,
    as the single environment (`spec.max_episode_steps` and `max_episode_steps` as there).
    **Autoreset mode: `AutoresetMode.NEXT_STEP`**
    (`metadata["autoreset_mode"]`): the step after a sub-environment ended resets it
    instead, ignores its action and returns its first observation, reward 0 and no done;
    `infos["scenario"]` (masked by `infos["_scenario"]`) then holds its new scenario.
    In the step that ends an episode, `infos["metrics"]` (a dict of arrays over
    `rovtune.METRIC_NAMES`) and `infos["end_reason"]` hold the episode's metrics and the reason
    it ended, masked by `infos["_metrics"]` / `infos["_end_reason"]`.

    ## Infos

    A dict of arrays with boolean `_key` masks (Gymnasium's convention). By default only the
    end-of-episode entries (`metrics`, `end_reason`) and the autoreset entries (`scenario`)
    appear, so that a step costs one native call plus a few array operations. With
    `step_info=True` every step also carries `time` (s), `decision` (decision steps into the
    episode), `certified` (bool) and `gains` (`(num_envs, NUM_GAINS)`, in
    `rovtune.GAIN_NAMES` order), as the single environment's info does. All returned arrays
    are fresh (never reused buffers).

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import rovtune
    >>> envs = gym.make_vec("rovtune/FuzzyPidTuning-v0", num_envs=8, suite="train", threads=2)
    >>> envs
    FuzzyPidTuningVectorEnv(rovtune/FuzzyPidTuning-v0, num_envs=8)
    >>> obs, infos = envs.reset(seed=42)   # sub-env i is seeded with 42 + i
    >>> obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())

    ```

    The arguments of the single environment, plus `num_envs` (default 1), `threads` (engine
    worker threads; `None`: all cores, `1`: serial) and `step_info` (default `False`).
    `reset(seed=s)` seeds sub-environment `i` with `s + i` (a list gives one seed per
    sub-environment); `reset(options={"scenario": {...}})` takes the suite overrides of the
    single environment; `reset(options={"reset_mask": mask})` resets only the selected
    sub-environments.

    ## Vectorized environment

    This is the vectorized environment. For stable-baselines3 (same-step autoreset, list of
    info dicts) use `rovtune.sb3.RovtuneVecEnv`; Ray RLlib builds this class through
    `gym_env_vectorize_mode="vector_entry_point"` (see `docs/agents.md`).

    ## Version History

    * v0: initial version.
    """

    metadata: dict[str, Any] = {
        "render_modes": list(RENDER_MODES),
        "render_fps": 1,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        suite: str | os.PathLike[str] | rovtune.Suite = "train",
        decision_periods: int = 10,
        action_mode: str = "absolute",
        gain_ranges: Mapping[str, Sequence[float]] | None = None,
        residual_scale: float = 0.5,
        controller: str = "fuzzy",
        reward_weights: Mapping[str, float] | None = None,
        project_certified: bool = False,
        threads: int | None = None,
        render_mode: str | None = None,
        step_info: bool = False,
    ) -> None:
        check_batch_args(render_mode, num_envs)
        base, self._kwargs, self.engine = build_engine(
            suite,
            num_envs,
            threads=threads,
            autoreset="next_step",
            decision_periods=decision_periods,
            action_mode=action_mode,
            gain_ranges=gain_ranges,
            residual_scale=residual_scale,
            controller=controller,
            reward_weights=reward_weights,
            project_certified=project_certified,
        )
        self.num_envs = int(num_envs)
        self.suite_name = suite_label(suite)
        self.render_mode = render_mode
        self.step_info = bool(step_info)
        self._scenario = ScenarioOverrides(base)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.engine.act_dim,), np.float32)
        self.single_observation_space = observation_box(self.engine.obs_dim)
        #: Decision steps of an episode of the base suite that does not end early.
        self.max_episode_steps = episode_steps(base, self.engine.decision_periods)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        period = base.control_period * self.engine.decision_periods
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / period}
        self._prev_done = np.zeros(self.num_envs, dtype=np.bool_)
        self._needs_reset = True
        self._seeded = False
        self._trajectories: list[Any] | None = None
        self._paths: list[np.ndarray | None] = [None] * self.num_envs
        self._renderers: list[Any] | None = None
        if render_mode == "rgb_array":
            from rovtune.envs.render import TrajectoryRecorder

            self._trajectories = [TrajectoryRecorder() for _ in range(self.num_envs)]

    @property  # type: ignore[override]
    def spec(self) -> Any:
        """The Gymnasium spec (``None`` unless made by ``gymnasium.make_vec``), with
        ``max_episode_steps`` filled in (see :func:`rovtune.envs.tuning.spec_with_steps`)."""
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, value: Any) -> None:
        self.__dict__["_spec"] = spec_with_steps(value, self.__dict__.get("max_episode_steps"))

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self,
        *,
        seed: int | Sequence[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all (or the ``options["reset_mask"]``-selected) sub-environments."""
        self._check_open()
        overrides, mask = parse_options(options, VECTOR_ENV_OPTIONS)
        if mask is not None:
            mask = check_reset_mask(mask, self.num_envs)
        if mask is not None and self._needs_reset:
            raise rovtune.StateError("reset(): options['reset_mask'] needs a full reset() first")
        suite = self._scenario.prepare(overrides)  # may raise: nothing changed yet
        seeds = self._seeds(seed)  # validates the seed(s)
        # Gymnasium accepts only Python ints (numpy integers passed the check above); a list
        # of seeds leaves the vector env's own generator alone.
        super().reset(seed=int(seed) if _is_int(seed) else None)
        self._scenario.commit(self.engine, suite, overrides)
        obs = self.engine.reset(seeds=seeds, mask=mask)
        self._seeded = True
        self._needs_reset = False
        selected = np.ones(self.num_envs, np.bool_) if mask is None else mask.copy()
        self._prev_done[selected] = False
        infos = self._infos() if self.step_info else {}
        self._add_scenarios(infos, selected)
        if self._trajectories is not None:
            self._restart_trajectories(selected)
        return obs, infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One decision interval for every sub-environment (next-step autoreset)."""
        if self._needs_reset:
            self._check_open()
            raise rovtune.StateError("step() before reset(): call reset() first")
        obs, rewards, terminations, truncations, ep = self.engine.step(np.asarray(actions), episodes=True)
        ended, metrics, end_reason, restarted, scenario, seed, episode, _ = ep
        infos = self._infos() if self.step_info else {}
        if restarted.any():
            self._set_scenarios(infos, restarted, scenario, seed, episode)
        done = terminations | truncations
        if done.any():
            self._add_episode_end(infos, done, metrics, end_reason)
        if self._trajectories is not None:
            if restarted.any():
                self._restart_trajectories(restarted, record=False)
            self._record_poses()
        self._prev_done = done
        return obs, rewards, terminations, truncations, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One RGB frame per sub-environment (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; create the environment with "
                'render_mode="rgb_array"'
            )
            return None
        self._check_open()
        from rovtune.envs.render import TrajectoryRenderer

        if self._renderers is None:
            self._renderers = [TrajectoryRenderer() for _ in range(self.num_envs)]
        assert self._trajectories is not None
        times = self.engine.info()["time"]
        frames = []
        for i in range(self.num_envs):
            if self._paths[i] is None:
                self._paths[i] = self.engine.path_points(i)
            title = f"{self.suite_name} env {i}  t = {float(times[i]):.1f} s"
            frames.append(self._renderers[i].render(self._paths[i], self._trajectories[i], title))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Release the engine and the renderers (``close()`` twice is safe, and so is the
        ``close()`` of ``__del__`` on an object whose ``__init__`` failed half-way)."""
        if getattr(self, "_renderers", None) is not None:
            for renderer in self._renderers:
                renderer.close()
            self._renderers = None
        engine = getattr(self, "engine", None)
        if engine is not None:
            engine.close()

    # ------------------------------------------------------------------ helpers
    def config(self) -> dict[str, Any]:
        """The constructor arguments (suite as label)."""
        return {
            "num_envs": self.num_envs,
            "suite": self.suite_name,
            **self._kwargs,
            "threads": self.engine.threads,
            "render_mode": self.render_mode,
            "step_info": self.step_info,
        }

    def _check_open(self) -> None:
        if self.closed:
            raise rovtune.StateError("the environment is closed")

    def _seeds(self, seed: int | Sequence[int] | None) -> np.ndarray | None:
        if seed is None:
            return None if self._seeded else seed_array(None, self.num_envs, self.np_random)
        if _is_int(seed):
            return seed_array(int(seed), self.num_envs, self.np_random)
        try:
            seeds = list(seed)
        except TypeError:  # a float, a bool, ...
            raise rovtune.ConfigError(
                f"seed: expected a non-negative int or {self.num_envs} of them, got {seed!r}"
            ) from None
        if len(seeds) != self.num_envs:
            raise rovtune.ConfigError(
                f"seed: expected an int or {self.num_envs} seeds, got {len(seeds)} seeds"
            )
        for s in seeds:
            if not _is_int(s) or s < 0:
                raise rovtune.ConfigError(f"seed: expected non-negative ints, got {s!r}")
        return np.asarray(seeds, dtype=np.uint64)

    def _infos(self) -> dict[str, Any]:
        info = self.engine.info()
        n = self.num_envs
        return {
            "time": info["time"],
            "_time": np.ones(n, np.bool_),
            "decision": info["decision"],
            "_decision": np.ones(n, np.bool_),
            "certified": info["certified"],
            "_certified": np.ones(n, np.bool_),
            "gains": info["gains"],
            "_gains": np.ones(n, np.bool_),
        }

    def _add_scenarios(self, infos: dict[str, Any], mask: np.ndarray) -> None:
        """The scenarios of the envs in ``mask`` after a reset (read from the engine)."""
        sc = self.engine.scenarios()
        rows = np.stack([sc[k] for k in rovtune.SCENARIO_NAMES])
        self._set_scenarios(infos, mask, rows, sc["seed"], sc["episode"])

    def _set_scenarios(
        self, infos: dict[str, Any], mask: np.ndarray, rows: np.ndarray, seed: np.ndarray, episode: np.ndarray
    ) -> None:
        """``infos["scenario"]`` from the engine's scenario rows (``SCENARIO_NAMES`` x
        num_envs), seeds and episode indices: fresh arrays, 0 outside ``mask``."""
        flags = _read_only(mask)
        fresh = np.where(mask, rows, 0.0)
        nested: dict[str, Any] = {}
        for j, key in enumerate(rovtune.SCENARIO_NAMES):
            nested[key] = fresh[j]
            nested["_" + key] = flags
        for key, values in (("seed", seed), ("episode", episode)):
            nested[key] = np.where(mask, values, np.uint64(0))
            nested["_" + key] = flags
        infos["scenario"] = nested
        infos["_scenario"] = flags

    def _add_episode_end(self, infos: dict[str, Any], done: np.ndarray, metrics: np.ndarray, codes: np.ndarray) -> None:
        """The metrics (``METRIC_NAMES`` x num_envs rows of the step's buffers) and end
        reasons of the envs that ended: fresh arrays, 0 / None outside ``done``."""
        flags = _read_only(done)
        fresh = np.where(done, metrics, 0.0)
        nested: dict[str, Any] = {}
        for j, key in enumerate(rovtune.METRIC_NAMES):
            nested[key] = fresh[j]
            nested["_" + key] = flags
        infos["metrics"] = nested
        infos["_metrics"] = flags
        reasons = np.full(self.num_envs, None, dtype=object)
        idx = np.flatnonzero(done)
        reasons[idx] = end_reason_names(codes[idx])
        infos["end_reason"] = reasons
        infos["_end_reason"] = flags

    def _restart_trajectories(self, mask: np.ndarray, record: bool = True) -> None:
        assert self._trajectories is not None
        state = self.engine.state() if record else None
        gains = self.engine.gains() if record else None
        for i in np.flatnonzero(mask):
            self._trajectories[i].clear()
            self._paths[i] = None
            if state is not None:
                self._trajectories[i].append_state(state, gains, i)

    def _record_poses(self) -> None:
        assert self._trajectories is not None
        state, gains = self.engine.state(), self.engine.gains()
        for i, traj in enumerate(self._trajectories):
            traj.append_state(state, gains, i)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderers"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)


def _is_int(value: Any) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


FuzzyPidTuningVectorEnv.__doc__ = fill_doc(FuzzyPidTuningVectorEnv.__doc__)


def _read_only(mask: np.ndarray) -> np.ndarray:
    """A read-only copy of ``mask``: one array shared by every ``_key`` flag of an info dict
    (a copy per key was a measurable part of a step at N = 256; read-only, so a caller that
    writes to one flag array gets an error instead of changing the others)."""
    flags = mask.copy()
    flags.flags.writeable = False
    return flags
