"""Variants of the shipped 4-gain PPO recipe (``ppo.yml``: 256 envs, gamma 0.99,
``log_std_init`` -2, warm start at the CMA-ES constant ``ppo_init_gains.json``), validated every
``--val-every`` steps on ``--val-episodes`` episodes of the ``train`` ranges with base seed
``--val-seed`` (the ``rovtune train`` defaults; disjoint from training and ``test``); the best
validated policy is saved as a safe model folder (``OUT/best``) that the harness evaluates as
``sb3:FOLDER`` (docs/agents.md):

* ``--privileged``: a teacher trained with RL: the observations plus the privileged block
  (``rovtune.imitation.privileged_vec_env``; ``"features": {"privileged": true}``).
* ``--paired-baseline``: the reward minus that of the warm start's constant gains on the same
  episode (common random numbers, :mod:`rovtune.paired`; ``rovtune train --paired-baseline``).

    PYTHONPATH=envs python agents/scripts/ppo_recipe.py --out runs/ppt_s0 --privileged
    PYTHONPATH=envs python agents/scripts/ppo_recipe.py --out runs/paired_s0 --paired-baseline
    rovtune compare --suite test --episodes 500 --threads 2 --out results/recipes \\
        --policies paper,optimized,shipped=sb3:ppo_fuzzy_tuner,teacher=sb3:runs/ppt_s0/best,paired=sb3:runs/paired_s0/best
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--timesteps", type=int, default=12_000_000)
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--val-every", type=int, default=1_000_000)
    p.add_argument("--val-episodes", type=int, default=200)
    p.add_argument("--val-seed", type=int, default=5_000_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="engine threads")
    p.add_argument("--privileged", action="store_true", help="observations plus the privileged block (a teacher)")
    p.add_argument("--paired-baseline", action="store_true",
                   help="reward minus the reward of the warm start's constant gains on the same episode")
    args = p.parse_args(argv)

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    import rovtune as rt
    from rovtune import imitation as im
    from rovtune import zoo
    from rovtune.features import FeatureSpec
    from rovtune.harness import engine_build_id
    from rovtune.model_io import RunningStats
    from rovtune.paired import paired_vec_env
    from rovtune.sb3 import RovtuneVecEnv, console_logger
    from rovtune.train import actions_for_gains, init_policy_mean, load_hyperparams, prepare_hyperparams, read_gains

    torch.set_num_threads(1)
    t_all = time.perf_counter()

    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t_all:7.1f} s] {msg}", flush=True)

    section, source = load_hyperparams("ppo", None)
    policy, algo_kwargs, norm_kwargs = prepare_hyperparams("ppo", section, 4)
    # fewer envs than ppo.yml's 256: one minibatch at most the rollout
    algo_kwargs["batch_size"] = min(int(algo_kwargs["batch_size"]), int(algo_kwargs["n_steps"]) * args.num_envs)
    suite = rt.Suite.builtin("train")
    base = RovtuneVecEnv("train", args.num_envs, threads=args.threads, **im.ENGINE_KWARGS)
    init_gains = read_gains(Path(zoo.hyperparams_file("ppo")).with_name("ppo_init_gains.json"))
    env = paired_vec_env(base, init_gains, threads=args.threads) if args.paired_baseline else base
    if args.privileged:
        env = im.privileged_vec_env(env)
    venv = VecNormalize(env, **(norm_kwargs or {}))
    model = PPO(policy, venv, seed=args.seed, verbose=0, device="cpu", **algo_kwargs)
    model.set_logger(console_logger(0))
    init_policy_mean(model, actions_for_gains(base.engine, init_gains))
    venv.seed(int(suite.base_seed) + args.seed * args.num_envs)

    spec = FeatureSpec(1, args.privileged)
    val_seeds = [args.val_seed + i for i in range(args.val_episodes)]

    def snapshot() -> im.Learner:
        norm = im.Normalizer(np.zeros((1, venv.obs_rms.mean.shape[0])))
        norm.obs_rms = RunningStats(venv.obs_rms.mean.copy(), venv.obs_rms.var.copy(), venv.obs_rms.count)
        # a fresh policy with the weights (a deepcopy fails on the tensors SB3 caches after an update)
        pol = type(model.policy)(**model.policy._get_constructor_parameters())
        pol.load_state_dict(copy.deepcopy(model.policy.state_dict()))
        pol.set_training_mode(False)
        return im.Learner(spec, pol, norm, dict(model.policy_kwargs), int(model.num_timesteps))

    def validate(learner: im.Learner) -> float:
        ro = im.collect(suite, val_seeds, {"x": spec}, learner.actor("x"), threads=args.threads)
        return float(np.mean(ro.metrics["iae_cross_track"]))

    history: list[list[float]] = []
    best: list = [np.inf, None, 0]

    def consider(what: str) -> None:
        """Validate the current policy; keep it if it is the best so far."""
        cand, step = snapshot(), int(model.num_timesteps)
        v = validate(cand)
        history.append([step, v])
        say(f"{step} steps{what}: validation {v:.3f}")
        if v < best[0]:
            best[:] = [v, cand, step]

    class Every(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = 0

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next += args.val_every
                consider("")
            return True

    t0 = time.perf_counter()
    torch.manual_seed(args.seed)
    model.learn(total_timesteps=args.timesteps, callback=Every())
    consider(" (end)")
    wall = time.perf_counter() - t0
    base_engine_s = base.engine_time
    venv.close()
    args.out.mkdir(parents=True, exist_ok=True)
    im.save_policy(best[1], args.out / "best", extra={"recipe": {"privileged": args.privileged, "paired_baseline": args.paired_baseline},
                                                      "hyperparams_source": source})
    log = {"args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
           "engine_build_id": engine_build_id(), "history": history, "best_validation": best[0],
           "best_step": best[2], "train_wall_s": wall, "engine_s": base_engine_s}
    (args.out / "log.json").write_text(json.dumps(log, indent=1))
    say(f"best validation {best[0]:.3f} at {best[2]} steps; saved {args.out / 'best'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
