"""Teacher-student training of a gain tuner: behaviour cloning and DAgger over SB3 policies
(extra ``rovtune[agents]``: torch and stable-baselines3).

The recipe (docs/agents.md, "Teacher-student tuner"; Lee et al. 2020, Kumar et al. 2021,
Ross et al. 2011):

1. **Targets.** :func:`rovtune.oracle_schedule.search_schedules` gives, for a batch of
   training episodes, the clairvoyant piecewise-constant schedule of ``K, lambda, Ge, Gu``.
2. **Teacher.** A policy whose input is the observation plus the privileged block
   (:class:`rovtune.features.FeatureSpec` ``privileged=True``) is fitted by behaviour cloning
   to the schedule's actions along the schedule's own trajectories. It labels any state of
   any episode at the cost of one network call, with no search.
3. **Student.** A policy on measured observations only, with memory (a window of the last
   ``k`` observations), is fitted to the teacher's actions on the teacher's trajectories, then
   DAgger: the student drives fresh episodes, the teacher labels the states the student
   visits, the data are aggregated and the student refitted.
4. **Fine-tuning** (optional): PPO started at the student (:func:`finetune_ppo`, on
   :func:`window_vec_env` observations).

:func:`privileged_vec_env` gives a ``RovtuneVecEnv`` whose observations carry the privileged
block, for a teacher trained with RL instead.

Everything runs on batches of whole episodes in one :class:`rovtune.Engine` (autoreset
disabled, ``absolute`` action mode), stepped decision by decision; networks are SB3
``ActorCriticPolicy`` objects trained on their mean action with a mean-squared error, so a
result is saved in the safe model format (:func:`save_policy`) and evaluated by the harness
as ``sb3:FOLDER``. With the same seeds, budgets and one torch thread every step is
deterministic (same weights, bit for bit).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

import rovtune as rt
from rovtune.features import FeatureBuilder, FeatureSpec
from rovtune.model_io import RunningStats, save_safe
from rovtune.objective import objective_values
from rovtune.oracle_schedule import phase_of_decisions
from rovtune.policies import FUZZY_GAINS, GainSpace

#: Engine arguments of every teacher and student (the shipped 4-gain tuner's task).
ENGINE_KWARGS = {"action_mode": "absolute", "decision_periods": 10, "controller": "fuzzy"}
#: Observation clip of the saved normalisation (SB3 ``VecNormalize``'s default).
CLIP_OBS = 10.0
EPSILON = 1e-8


# ---------------------------------------------------------------------------- data


@dataclass
class Rollouts:
    """Per-decision samples of a batch of episodes: inputs per feature spec, the acting and
    the label actions, and the episodes' metrics."""

    inputs: dict[str, np.ndarray]
    labels: np.ndarray
    metrics: dict[str, np.ndarray]
    objective: np.ndarray
    decisions: int = 0
    engine_seconds: float = 0.0
    seconds: float = 0.0

    def __len__(self) -> int:
        return len(self.labels)


def gains_to_actions(space: GainSpace, gains: np.ndarray) -> np.ndarray:
    """The ``absolute``-mode actions that map onto ``gains`` (``(..., NUM_GAINS)``)."""
    return (2.0 * space.to_unit(gains) - 1.0).astype(np.float32)


Actor = Callable[[Any, dict[str, np.ndarray]], np.ndarray]


def collect(suite, seeds: Sequence[int], specs: dict[str, FeatureSpec], act: Actor, label: Actor | None = None,
            *, threads: int | None = 1) -> Rollouts:
    """Run the episodes ``seeds`` of ``suite`` to their end, ``act(engine, inputs)`` giving
    every decision's actions ``(n, 4)`` from the inputs of each spec (``{name: (n, dim)}``);
    ``label(engine, inputs)`` (default: the acting actions) gives the target recorded for
    every env still running. Returns the inputs and labels of the running envs, decision by
    decision, and each episode's metrics and tuning objective."""
    t0 = time.perf_counter()
    n = len(seeds)
    eng = rt.Engine(suite, n, threads=threads, autoreset="disabled", **_engine_args())
    teng = 0.0
    try:
        ts = time.perf_counter()
        obs = eng.reset(np.asarray(seeds, dtype=np.uint64))
        teng += time.perf_counter() - ts
        builders = {k: FeatureBuilder(s) for k, s in specs.items()}
        for b in builders.values():
            b.start(eng, obs)
        xs: dict[str, list[np.ndarray]] = {k: [] for k in specs}
        ys: list[np.ndarray] = []
        decisions = 0
        for _ in range(eng.max_decisions + 1):
            active = ~eng.done()
            if not active.any():
                break
            inputs = {k: b.features(eng, obs) for k, b in builders.items()}
            a = np.ascontiguousarray(np.clip(act(eng, inputs), -1.0, 1.0), dtype=np.float32)
            y = a if label is None else np.asarray(label(eng, inputs), dtype=np.float32)
            for k in specs:
                xs[k].append(inputs[k][active])
            ys.append(y[active])
            decisions += int(active.sum())
            ts = time.perf_counter()
            obs = eng.step(a)[0]
            teng += time.perf_counter() - ts
        metrics = eng.episode_metrics()
    finally:
        eng.close()
    return Rollouts({k: np.concatenate(v) for k, v in xs.items()}, np.concatenate(ys), metrics,
                    objective_values(metrics, suite), decisions, teng, time.perf_counter() - t0)


def _engine_args() -> dict[str, Any]:
    return dict(ENGINE_KWARGS)


def schedule_actor(schedules: np.ndarray, seeds: Sequence[int], suite) -> Actor:
    """An actor replaying per-episode gain schedules ``(n, phases, NUM_GAINS)`` (episode ``i``
    is ``seeds[i]``) as ``absolute`` actions, decision ``k`` with the gains of its phase."""
    probe = rt.Engine(suite, 1, threads=1, **_engine_args())
    try:
        space = GainSpace.from_engine(probe, FUZZY_GAINS)
        phase_of = phase_of_decisions(probe.max_decisions, schedules.shape[1])
    finally:
        probe.close()
    actions = gains_to_actions(space, schedules)  # (n, phases, 4)

    def act(engine, _inputs):
        dec = np.minimum(np.asarray(engine.info()["decision"], dtype=np.int64), len(phase_of) - 1)
        return actions[np.arange(engine.num_envs), phase_of[dec]]

    return act


# ---------------------------------------------------------------------------- networks


class Normalizer:
    """Fixed input statistics (``VecNormalize``'s inference formula), saved as
    ``normalization.json``."""

    def __init__(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64)
        self.obs_rms = RunningStats(x.mean(axis=0), x.var(axis=0), float(len(x)))
        self.ret_rms = None
        self.clip_obs, self.epsilon, self.norm_obs = CLIP_OBS, EPSILON, True

    def normalize_obs(self, x: np.ndarray) -> np.ndarray:
        out = (np.asarray(x, dtype=np.float64) - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(out, -self.clip_obs, self.clip_obs).astype(np.float32)


@dataclass
class Learner:
    """An SB3 ``ActorCriticPolicy`` with its input spec and normalisation."""

    spec: FeatureSpec
    policy: Any
    norm: Normalizer
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    samples_seen: int = 0

    def mean_actions(self, x: np.ndarray) -> np.ndarray:
        """Deterministic actions for raw inputs ``(n, dim)`` (clipped to [-1, 1])."""
        import torch

        with torch.no_grad():
            t = torch.as_tensor(self.norm.normalize_obs(x))
            a = self.policy.get_distribution(t).distribution.mean
        return np.clip(a.numpy(), -1.0, 1.0)

    def actor(self, key: str) -> Actor:
        return lambda _engine, inputs: self.mean_actions(inputs[key])


def new_learner(spec: FeatureSpec, obs_dim: int, data: np.ndarray, *, seed: int,
                net_arch: Sequence[int] = (64, 64), log_std_init: float = -2.0) -> Learner:
    """A fresh policy for inputs of ``spec`` (``torch.manual_seed(seed)`` before building),
    normalised with the statistics of ``data``."""
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    kwargs = {"net_arch": {"pi": list(net_arch), "vf": list(net_arch)}, "log_std_init": float(log_std_init),
              "ortho_init": True, "activation_fn": torch.nn.Tanh}
    torch.manual_seed(int(seed))
    dim = spec.dim(obs_dim)
    obs_space = spaces.Box(-CLIP_OBS, CLIP_OBS, (dim,), np.float32)
    act_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
    policy = ActorCriticPolicy(obs_space, act_space, lambda _p: 0.0, **kwargs)
    policy.set_training_mode(False)
    return Learner(spec, policy, Normalizer(data), kwargs)


def imitation_loss(learner: Learner, x: np.ndarray, y: np.ndarray) -> float:
    """Mean squared error of the learner's mean actions against ``y``."""
    import torch

    with torch.no_grad():
        t = torch.as_tensor(learner.norm.normalize_obs(x))
        a = learner.policy.get_distribution(t).distribution.mean
        return float(((a - torch.as_tensor(y)) ** 2).mean())


def fit(learner: Learner, x: np.ndarray, y: np.ndarray, *, epochs: int, seed: int, batch_size: int = 4096,
        lr: float = 1e-3) -> list[float]:
    """Behaviour cloning: Adam on the MSE between the mean actions and ``y``, ``epochs`` passes
    over ``(x, y)`` in a shuffled order drawn from ``seed``. Returns the mean loss per epoch."""
    import torch

    rng = np.random.default_rng(int(seed))
    torch.manual_seed(int(seed))
    xt = torch.as_tensor(learner.norm.normalize_obs(x))
    yt = torch.as_tensor(np.asarray(y, dtype=np.float32))
    params = list(learner.policy.mlp_extractor.policy_net.parameters()) + list(learner.policy.action_net.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    learner.policy.set_training_mode(True)
    losses = []
    for _ in range(int(epochs)):
        order = torch.as_tensor(rng.permutation(len(xt)))
        total = 0.0
        for i in range(0, len(order), batch_size):
            idx = order[i:i + batch_size]
            mean = learner.policy.get_distribution(xt[idx]).distribution.mean
            loss = ((mean - yt[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / max(len(order), 1))
    learner.policy.set_training_mode(False)
    learner.samples_seen += int(epochs) * len(xt)
    return losses


def save_policy(learner: Learner, folder: str | Path, *, suite_name: str = "train", extra: dict | None = None) -> Path:
    """Write ``learner`` as a safe model folder (``policy.pt``, ``model.json`` with its
    ``features``, ``normalization.json``, ``config.yaml``) that ``sb3:FOLDER`` loads."""
    import yaml

    class _Holder:  # what save_safe reads of an SB3 algorithm
        policy = learner.policy
        policy_kwargs = learner.policy_kwargs
        observation_space = learner.policy.observation_space
        action_space = learner.policy.action_space
        num_timesteps = learner.samples_seen
        use_sde = False

    folder = Path(folder)
    save_safe(_Holder(), learner.norm, folder, algo="bc", optimizer=False, features=learner.spec.to_json())
    cfg = {"algo": "bc", "env": {"suite": suite_name, **ENGINE_KWARGS}, **(extra or {})}
    (folder / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=True))
    return folder


# ---------------------------------------------------------------------------- DAgger


def dagger(student: Learner, teacher: Learner, suite, seed_batches: Sequence[Sequence[int]], *,
           student_key: str, teacher_key: str, specs: dict[str, FeatureSpec], base_x: np.ndarray,
           base_y: np.ndarray, epochs: int, seed: int, validate: Callable[[Learner], float] | None = None,
           threads: int | None = 1, log: Callable[[str], None] = lambda _m: None) -> dict[str, Any]:
    """DAgger (Ross et al. 2011): for every batch of seeds, the student drives, the teacher
    labels the states it visits, the samples join ``(base_x, base_y)`` and the student is
    refitted ``epochs`` passes over the aggregate. ``validate(student)`` (lower is better) after
    every iteration keeps the best weights. Returns the per-iteration record."""
    import copy

    x, y = base_x, base_y
    record: list[dict[str, Any]] = []
    best_state, best_v = None, np.inf
    for it, seeds in enumerate(seed_batches):
        ro = collect(suite, seeds, specs, student.actor(student_key), teacher.actor(teacher_key), threads=threads)
        x = np.concatenate([x, ro.inputs[student_key]])
        y = np.concatenate([y, ro.labels])
        t0 = time.perf_counter()
        losses = fit(student, x, y, epochs=epochs, seed=seed + 1 + it)
        fit_s = time.perf_counter() - t0
        v = validate(student) if validate is not None else float("nan")
        rec = {"iteration": it + 1, "samples": len(x), "rollout_objective": float(np.mean(ro.objective)),
               "loss": losses[-1], "validation": v, "rollout_s": ro.seconds, "engine_s": ro.engine_seconds,
               "fit_s": fit_s, "decisions": ro.decisions}
        record.append(rec)
        log(f"dagger {it + 1}: {len(x)} samples, student rollout objective {rec['rollout_objective']:.3f}, "
            f"loss {rec['loss']:.4f}, validation {v:.3f}")
        if validate is not None and v < best_v:
            best_v, best_state = v, copy.deepcopy(student.policy.state_dict())
    if best_state is not None:
        student.policy.load_state_dict(best_state)
    return {"iterations": record, "best_validation": best_v}


# ---------------------------------------------------------------------------- PPO fine-tuning


def window_vec_env(venv, window: int):
    """``venv`` (a :class:`rovtune.sb3.RovtuneVecEnv`) with observations replaced by the window
    of the last ``window`` observations of each env (oldest first; at an episode's start the
    window holds copies of its first observation, as :class:`rovtune.features.FeatureBuilder`).
    ``terminal_observation`` is the window ending in the episode's last observation."""
    from stable_baselines3.common.vec_env import VecEnvWrapper
    from gymnasium import spaces

    class WindowVecEnv(VecEnvWrapper):
        def __init__(self) -> None:
            d = venv.observation_space.shape[0]
            box = spaces.Box(-CLIP_OBS, CLIP_OBS, (window * d,), np.float32)
            super().__init__(venv, observation_space=box)
            self._w = np.zeros((venv.num_envs, window, d), dtype=np.float32)

        def reset(self):
            obs = self.venv.reset()
            self._w[:] = obs[:, None, :]
            return self._w.reshape(self.num_envs, -1).copy()

        def step_wait(self):
            obs, rew, done, infos = self.venv.step_wait()
            w = self._w
            w[:, :-1] = w[:, 1:]
            w[:, -1] = obs
            for i in np.flatnonzero(done).tolist():
                w[i, -1] = infos[i]["terminal_observation"]
                infos[i]["terminal_observation"] = w[i].reshape(-1).copy()
                w[i] = obs[i][None, :]
            return w.reshape(self.num_envs, -1).copy(), rew, done, infos

    return WindowVecEnv()


def privileged_vec_env(venv):
    """``venv`` (a :class:`rovtune.sb3.RovtuneVecEnv`) with the privileged block
    (:mod:`rovtune.privileged`) appended to every observation: what a teacher trained with RL
    sees. The engine resets an ended env within the step (same-step autoreset), so the block
    of a ``terminal_observation`` is the one of that env's previous decision (the scenario
    entries are exact; time, arc length and the current are one decision old)."""
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from rovtune.privileged import PRIVILEGED_DIM, PrivilegedObserver

    class PrivilegedVecEnv(VecEnvWrapper):
        def __init__(self) -> None:
            d = venv.observation_space.shape[0] + PRIVILEGED_DIM
            super().__init__(venv, observation_space=spaces.Box(-CLIP_OBS, CLIP_OBS, (d,), np.float32))
            self._observer = PrivilegedObserver()
            self._last = np.zeros((venv.num_envs, PRIVILEGED_DIM), dtype=np.float32)

        def _with_block(self, obs):
            self._last = self._observer.observe(venv.engine)
            return np.concatenate([obs, self._last], axis=1)

        def reset(self):
            return self._with_block(self.venv.reset())

        def step_wait(self):
            previous = self._last
            obs, rew, done, infos = self.venv.step_wait()
            for i in np.flatnonzero(done).tolist():
                infos[i]["terminal_observation"] = np.concatenate([infos[i]["terminal_observation"], previous[i]])
            return self._with_block(obs), rew, done, infos

    return PrivilegedVecEnv()


def finetune_ppo(student: Learner, suite_name: str, *, timesteps: int, seed: int, num_envs: int = 256,
                 learning_rate: float = 1e-4, validate_every: int = 500_000, value_warmup: int = 0,
                 validate: Callable[[Learner], float] | None = None, threads: int | None = 1,
                 log: Callable[[str], None] = lambda _m: None) -> tuple[Learner, dict[str, Any]]:
    """PPO (the shipped ``ppo.yml`` settings but the learning rate) started at ``student``'s
    actor (weights and input statistics; the value network starts fresh) on windowed
    observations of ``suite_name``; the input statistics stay the student's (a student
    refitted to drifting statistics would no longer be the one that validated). For the first ``value_warmup`` steps the actor is frozen
    (only the value network learns, so the first policy updates do not follow a random
    critic). Returns the best-validated learner (the start counts as a candidate) and the
    validation history."""
    import copy

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from rovtune.sb3 import RovtuneVecEnv, console_logger

    if student.spec.privileged:
        raise ValueError("finetune_ppo: only students without privileged inputs")
    base = RovtuneVecEnv(suite_name, num_envs, seed=seed, threads=threads, **{k: v for k, v in ENGINE_KWARGS.items()})
    venv = VecNormalize(window_vec_env(base, student.spec.window), norm_obs=True, norm_reward=True,
                        clip_obs=CLIP_OBS, gamma=0.99)
    venv.obs_rms.mean = student.norm.obs_rms.mean.copy()
    venv.obs_rms.var = student.norm.obs_rms.var.copy()
    venv.obs_rms.count = student.norm.obs_rms.count
    venv.obs_rms.update = lambda _batch: None  # the student's statistics stay exactly (returns still normalised)
    model = PPO("MlpPolicy", venv, n_steps=100, batch_size=min(3200, 100 * num_envs), n_epochs=5, gamma=0.99, gae_lambda=0.92,
                learning_rate=learning_rate, clip_range=0.2, ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5,
                policy_kwargs=dict(student.policy_kwargs), seed=seed, verbose=0)
    actor = {k: v for k, v in student.policy.state_dict().items() if not k.startswith(("value_net", "mlp_extractor.value_net"))}
    model.policy.load_state_dict({**model.policy.state_dict(), **actor})
    model.set_logger(console_logger(0))

    def snapshot() -> Learner:
        norm = Normalizer(np.zeros((1, venv.obs_rms.mean.shape[0])))
        norm.obs_rms = RunningStats(venv.obs_rms.mean.copy(), venv.obs_rms.var.copy(), venv.obs_rms.count)
        pol = copy.deepcopy(model.policy)
        pol.set_training_mode(False)
        return Learner(student.spec, pol, norm, dict(student.policy_kwargs), student.samples_seen + model.num_timesteps)

    history: list[list[float]] = []
    best: list[Any] = [validate(student) if validate else np.inf, student]
    history.append([0, best[0]])
    log(f"ppo fine-tune: start validation {best[0]:.3f}")

    actor_params = [p for n, p in model.policy.named_parameters() if not n.startswith(("value_net", "mlp_extractor.value_net"))]

    def freeze(frozen: bool) -> None:
        for p in actor_params:
            p.requires_grad_(not frozen)

    freeze(value_warmup > 0)

    class Every(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = validate_every

        def _on_step(self) -> bool:
            if value_warmup > 0 and self.num_timesteps >= value_warmup and not actor_params[0].requires_grad:
                freeze(False)
                log(f"ppo fine-tune: {self.num_timesteps} steps, actor unfrozen")
            if validate is not None and self.num_timesteps >= self.next:
                self.next += validate_every
                cand = snapshot()
                v = validate(cand)
                history.append([int(self.num_timesteps), v])
                log(f"ppo fine-tune: {self.num_timesteps} steps, validation {v:.3f}")
                if v < best[0]:
                    best[:] = [v, cand]
            return True

    torch.manual_seed(seed)
    try:
        model.learn(total_timesteps=int(timesteps), callback=Every())
    finally:
        venv.close()
    return best[1], {"history": history, "best_validation": best[0], "engine_s": base.engine_time}


def load_learner(folder: str | Path) -> Learner:
    """A :class:`Learner` from a safe model folder written by :func:`save_policy`."""
    from rovtune import model_io

    policy, norm, meta = model_io.load_safe(folder)
    if norm is None:
        raise model_io.ModelFormatError(f"{Path(folder) / model_io.NORM_FILE}: a learner needs its input statistics")
    kwargs = model_io._kwargs_from_json(meta.get("policy_kwargs", {}))
    kwargs.pop("use_sde", None)
    return Learner(model_io.feature_spec(meta, folder), policy, norm, kwargs, int(meta.get("num_timesteps", 0)))
