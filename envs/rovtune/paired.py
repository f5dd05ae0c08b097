"""A paired baseline for the training reward: common random numbers (extra ``rovtune[agents]``).

The return of a training episode is mostly decided by the episode itself (path, current,
forces, their noise), not by the gains: two policies on the same episode differ by far less
than one policy on two episodes. :func:`paired_vec_env` wraps a
:class:`rovtune.sb3.RovtuneVecEnv` so that a *shadow* engine runs every training episode (the
same seed and episode of each env's stream, hence the same scenario, current and forces) with
fixed gains, decision by decision beside the policy, and the policy is rewarded with the
difference of the two rewards. The shadow's rewards do not depend on the policy's actions, so
the expected policy gradient is unchanged while both episodes run, but the part of the return
that the episode and its noise decide cancels (a control variate; "common random numbers" in
simulation). ``rovtune train --paired-baseline`` uses it with the warm start's gains
(docs/agents.md, "Training the shipped tuner").

Where the two episodes end at different times the pairing is approximate: a shadow episode
that ends first (corridor) rewards 0 for the rest of the policy's episode, and the shadow
moves to the next episode with the policy's, cutting its own episode short.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import rovtune


def paired_vec_env(venv: Any, gains: Any, *, threads: int | None = 1) -> Any:
    """``venv`` (a :class:`rovtune.sb3.RovtuneVecEnv`) rewarded with its reward minus that of a
    shadow engine running the same episodes with the fixed ``gains`` (``NUM_GAINS`` values, or
    one row per env). Both are seeded alike at ``reset`` (``seed`` passes through) and the
    shadow env goes on to its stream's next episode whenever the policy's ends. Observations,
    end flags and infos (with the episode's true return under ``"episode"``) are ``venv``'s."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    eng = venv.engine
    n = venv.num_envs
    k = len(rovtune.GAIN_NAMES)
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim == 1:
        g = np.tile(g, (n, 1))
    if g.shape != (n, k):
        raise rovtune.ConfigError(f"paired baseline: gains: expected shape ({k},) or ({n}, {k}), got {np.shape(gains)}")
    g = np.ascontiguousarray(g)
    cfg = eng.config()
    kwargs = {k: cfg[k] for k in ("controller", "reward_weights", "project_certified") if k in cfg}
    shadow = rovtune.Engine(eng.suite, n, threads=threads, autoreset="disabled",
                            decision_periods=eng.decision_periods, **kwargs)
    shadow.reset()
    shadow.step_gains(g)  # invalid gains raise here, before training starts (reset again below)

    class PairedVecEnv(VecEnvWrapper):
        def __init__(self) -> None:
            super().__init__(venv)
            self._seed: int | None = None
            self.shadow = shadow

        def seed(self, seed: int | None = None) -> Any:
            self._seed = seed
            return self.venv.seed(seed)

        def reset(self) -> Any:
            obs = self.venv.reset()
            self.reset_infos = getattr(self.venv, "reset_infos", [{} for _ in range(n)])
            if self._seed is not None:
                shadow.reset(seeds=np.arange(n, dtype=np.uint64) + np.uint64(self._seed))
                self._seed = None
            else:
                shadow.reset()
            return obs

        def step_wait(self) -> Any:
            obs, rew, done, infos = self.venv.step_wait()
            baseline = shadow.step_gains(g)[1]
            if done.any():
                shadow.reset(mask=np.asarray(done, dtype=np.bool_))
            return obs, rew - baseline, done, infos

        def close(self) -> None:
            shadow.close()
            self.venv.close()

    return PairedVecEnv()
