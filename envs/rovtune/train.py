"""``rovtune train``: train a stable-baselines3 agent that retunes the fuzzy P+ID gains online.

Usage (also ``python -m rovtune.train``)::

    rovtune train --algo ppo --timesteps 500000 --num-envs 32 --seed 0 --out runs/ppo

Hyperparameters come from rl-zoo3-style YAML keyed by the environment id
(``rovtune/FuzzyPidTuning-v0``): ``--hyperparams FILE``, else the file shipped in the package,
``rovtune/data/hyperparams/{algo}.yml`` (the path read is printed). Strings such as
``policy_kwargs: "dict(net_arch=[64, 64])"`` are parsed by :mod:`rovtune.hyperparams`, never
evaluated. The section's ``env_kwargs`` give the environment defaults that ``--suite``,
``--action-mode`` and ``--decision-periods`` override.

The output folder receives ``config.yaml`` (everything needed to rebuild the environment and
the agent: algorithm, hyperparameters, engine keyword arguments, the suite's full TOML),
``command.txt``, the model in the safe format of :mod:`rovtune.model_io` (``policy.pt``,
``model.json``, ``normalization.json``, ``optimizer.pt``; loading it runs no code),
``checkpoints/model_<steps>_steps/`` (periodic snapshots in the same format), with
``--val-every`` also ``best_model/`` and ``last_model/``, ``tb/`` (TensorBoard, when
``tensorboard`` is importable) and ``train_log.json`` (wall time, fraction of it spent inside
the engine, final evaluation on held-out episodes of ``--eval-suite`` paired against the
paper's fixed settings).

:func:`load_policy` loads such a folder. stable-baselines3 and torch are imported only when
training or loading (extra ``rovtune[agents]``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import rovtune
from rovtune import hyperparams as _hp
from rovtune import model_io, zoo
from rovtune.argtypes import non_negative_int, output_dir, positive_int
from rovtune.engine_options import ENGINE_DEFAULTS, env_engine_kwargs
from rovtune.stats import paired as paired_interval
from rovtune.outputs import jsonable, write_json
from rovtune.paired import paired_vec_env
from rovtune.progress import is_terminal
from rovtune.envs.options import resolve_suite, suite_label
from rovtune.hyperparams import ENV_ID

#: Algorithms ``rovtune train`` knows.
ALGOS = ("ppo", "sac", "td3")
#: Engine keyword arguments recorded in ``config.yaml`` and accepted in ``env_kwargs``: the
#: suite and the task arguments the environments take (:mod:`rovtune.engine_options`).
ENV_KWARGS = ("suite", *env_engine_kwargs())
#: rl-zoo3 keys ``rovtune train`` does not support (it raises rather than ignore them).
_UNSUPPORTED_KEYS = ("env_wrapper", "vec_env_wrapper", "frame_stack", "callback", "monitor_kwargs")

_ENV_DEFAULTS: dict[str, Any] = {"suite": "train", **{k: ENGINE_DEFAULTS[k] for k in ENV_KWARGS[1:]}}


def load_hyperparams(algo: str, path: str | os.PathLike[str] | None = None) -> tuple[dict[str, Any], str]:
    """The hyperparameter section for :data:`ENV_ID` and the file it came from:
    ``path``, else the package's ``rovtune/data/hyperparams/{algo}.yml``
    (:func:`rovtune.hyperparams.load_hyperparams`)."""
    if algo not in ALGOS:
        raise rovtune.ConfigError(f"algo: {algo!r} is not one of {list(ALGOS)}")
    return _hp.load_hyperparams(algo, path)


def prepare_hyperparams(
    algo: str, section: dict[str, Any], act_dim: int
) -> tuple[str, dict[str, Any], dict[str, Any] | None]:
    """Split a section into ``(policy, algorithm kwargs, VecNormalize kwargs or None)``."""
    for key in _UNSUPPORTED_KEYS:
        if key in section:
            raise rovtune.ConfigError(f"hyperparams: {key!r} is not supported by rovtune train")
    hp = _hp.parse_section(section)  # safe parser: literals, dict(...), whitelisted names
    policy = hp.pop("policy", "MlpPolicy")
    if not isinstance(policy, str):
        raise rovtune.ConfigError(f"hyperparams: policy: expected a policy name such as 'MlpPolicy', got {policy!r}")
    normalize = hp.pop("normalize", False)
    noise_type = hp.pop("noise_type", None)
    noise_std = hp.pop("noise_std", 0.1)
    for key in ("n_envs", "n_timesteps", "env_kwargs"):
        hp.pop(key, None)
    norm_kwargs: dict[str, Any] | None = None
    if isinstance(normalize, dict):
        norm_kwargs = dict(normalize)
    elif normalize:
        norm_kwargs = {}
    if norm_kwargs is not None and "gamma" in hp:
        norm_kwargs["gamma"] = hp["gamma"]
    for key in ("policy_kwargs", "replay_buffer_kwargs"):
        if key in hp and not isinstance(hp[key], dict):
            raise rovtune.ConfigError(f"hyperparams: {key}: expected dict(...) or a mapping")
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    if noise_type is not None:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        cls = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}.get(
            str(noise_type).strip()
        )
        if cls is None:
            raise rovtune.ConfigError(f"hyperparams: noise_type: unknown {noise_type!r}")
        hp["action_noise"] = cls(mean=np.zeros(act_dim), sigma=float(noise_std) * np.ones(act_dim))
    return policy, hp, norm_kwargs


def _algo_class(algo: str) -> Any:
    import stable_baselines3

    return {"ppo": stable_baselines3.PPO, "sac": stable_baselines3.SAC, "td3": stable_baselines3.TD3}[algo]


# ---------------------------------------------------------------------------- CLI
def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``train`` subcommand to an ``argparse`` subparsers object."""
    parser = subparsers.add_parser(
        "train",
        help="train an SB3 agent (PPO, SAC, TD3) that retunes the fuzzy gains online",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    _add_arguments(parser)
    return parser


def default_out(args: argparse.Namespace) -> str:
    """The output folder when ``--out`` is not given: ``logs/{algo}_s{seed}`` (the CLI locks
    it like an explicit ``--out``)."""
    return f"logs/{args.algo}_s{args.seed}"


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.set_defaults(_default_out=default_out)

    parser.add_argument("--algo", choices=ALGOS, default="ppo", help="algorithm (default: ppo)")
    parser.add_argument("--hyperparams", default=None, metavar="YAML",
                        help="rl-zoo3-style hyperparameter file (default: the package's "
                        "rovtune/data/hyperparams/{algo}.yml; the file read is printed)")
    parser.add_argument("--timesteps", type=positive_int, default=None,
                        help="environment steps to train (default: n_timesteps of the YAML; "
                        "with --resume: steps to add)")
    parser.add_argument("--num-envs", type=positive_int, default=None, help="parallel environments (default: n_envs)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="random seed of agent and training episodes")
    parser.add_argument("--suite", default=None, help="training suite: builtin name or TOML path (default: train)")
    parser.add_argument("--eval-suite", default="test", help="held-out evaluation suite (default: test)")
    parser.add_argument("--eval-episodes", type=non_negative_int, default=None,
                        help="episodes of the final evaluation (default: all of the eval suite; 0: skip)")
    parser.add_argument("--action-mode", choices=("absolute", "residual", "extended"), default=None,
                        help="action mapping (default: env_kwargs of the YAML)")
    parser.add_argument("--decision-periods", type=positive_int, default=None,
                        help="control periods per decision step (default: env_kwargs of the YAML)")
    parser.add_argument("--project-certified", action="store_true",
                        help="train with the certificate projection: every uncertified action is moved "
                        "towards the paper's gains until the stability certificate holds (default: "
                        "env_kwargs of the YAML; docs/stability.md)")
    parser.add_argument("--out", default=None, type=output_dir, help="output folder (default: logs/{algo}_s{seed})")
    parser.add_argument("--resume", default=None, metavar="CHECKPOINT",
                        help="continue training from a model folder (a run's output folder or one "
                        "of its checkpoints/model_<steps>_steps); a pickled SB3 .zip needs --trust-model")
    parser.add_argument("--trust-model", action="store_true",
                        help="allow --resume from a pickled SB3 model.zip/vecnormalize.pkl (unpickling "
                        "can run code: only for files you trust)")
    parser.add_argument("--paired-baseline", action="store_true",
                        help="reward the policy with its reward minus that of fixed gains (the --init-gains, "
                             "else the paper's) on the same episode, run by a shadow engine: common random "
                             "numbers, less noise in the returns (rovtune.paired)")
    parser.add_argument("--init-gains", default=None, metavar="paper|JSON",
                        help="PPO only: start the policy's mean action at these gains ('paper' or a "
                        "gains JSON with 'gain_vector', e.g. from rovtune tune)")
    parser.add_argument("--exact-start", action="store_true",
                        help="with --init-gains: also zero the action layer's weights, so that the "
                        "initial policy's mean action is exactly the warm start on every observation")
    parser.add_argument("--threads", type=positive_int, default=None, help="engine worker threads (default: all cores)")
    parser.add_argument("--torch-threads", type=positive_int, default=1, help="torch CPU threads (default: 1)")
    parser.add_argument("--checkpoint-every", type=non_negative_int, default=100000,
                        help="environment steps between checkpoints (default: 100000; 0: none)")
    parser.add_argument("--val-every", type=non_negative_int, default=0,
                        help="environment steps between validations on held-out training-suite "
                        "episodes (default: 0, no validation)")
    parser.add_argument("--val-episodes", type=positive_int, default=200,
                        help="validation episodes (default: 200)")
    parser.add_argument("--val-seed", type=non_negative_int, default=5000000,
                        help="base seed of the validation episodes: the training suite with this "
                        "base_seed (default: 5000000, disjoint from train and test seeds)")
    parser.add_argument("--keep-last", action="store_true",
                        help="with --val-every: save the last model as model.zip (default: the "
                        "best validated one; both are kept in last_model/ and best_model/)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    parser.add_argument("--verbose", type=non_negative_int, default=0, help="SB3 verbosity (default: 0)")


def build_parser() -> argparse.ArgumentParser:
    """The stand-alone parser of ``python -m rovtune.train``."""
    parser = argparse.ArgumentParser(prog="rovtune train", description=__doc__.split("\n\n")[0])
    _add_arguments(parser)
    return parser


def _command_line(args: argparse.Namespace) -> str:
    """A ``rovtune train`` command reproducing ``args``."""
    words = ["rovtune", "train"]
    for action in build_parser()._actions:
        if not action.option_strings or action.dest == "help":
            continue
        value = getattr(args, action.dest, None)
        flag = action.option_strings[0]
        if isinstance(action, argparse._StoreTrueAction):
            if value:
                words.append(flag)
        elif value is not None and (value != action.default or action.dest in ("algo", "seed")):
            words += [flag, str(value)]
    return shlex.join(words)


# ---------------------------------------------------------------------------- training
def run(args: argparse.Namespace) -> int:
    """Execute ``rovtune train`` with parsed ``args``; returns the exit code (2 when the
    agents extra is not installed)."""
    missing = [m for m in ("torch", "stable_baselines3") if importlib.util.find_spec(m) is None]
    if missing:
        print(f"rovtune train: error: needs {' and '.join(missing)}, which {'is' if len(missing) == 1 else 'are'} "
              'not installed: install the agents extra: pip install "rovtune[agents]"', file=sys.stderr)
        return 2
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecNormalize

    from rovtune.sb3 import RovtuneVecEnv, console_logger

    exact_start = bool(getattr(args, "exact_start", False))
    if exact_start and not (args.init_gains and not args.resume):
        raise rovtune.ConfigError("exact_start: needs --init-gains (and no --resume)")
    torch.set_num_threads(max(1, int(args.torch_threads)))
    section, source = load_hyperparams(args.algo, args.hyperparams)
    print(f"rovtune train: hyperparameters from {source}")
    env_kwargs = {**_ENV_DEFAULTS, **(section.get("env_kwargs") or {})}
    unknown = sorted(set(env_kwargs) - set(ENV_KWARGS))
    if unknown:
        raise rovtune.ConfigError(f"hyperparams: env_kwargs: unknown key(s) {unknown}")
    if args.suite is not None:
        env_kwargs["suite"] = args.suite
    if args.action_mode is not None:
        env_kwargs["action_mode"] = args.action_mode
    if args.decision_periods is not None:
        env_kwargs["decision_periods"] = args.decision_periods
    if getattr(args, "project_certified", False):
        env_kwargs["project_certified"] = True
    num_envs = int(args.num_envs if args.num_envs is not None else section.get("n_envs", 16))
    timesteps = int(float(args.timesteps if args.timesteps is not None else section.get("n_timesteps", 100000)))
    if timesteps < 1:  # --timesteps is checked by argparse; this is the YAML's n_timesteps
        raise rovtune.ConfigError(f"hyperparams: n_timesteps: expected a positive integer, got {timesteps}")
    section["n_envs"], section["n_timesteps"] = num_envs, timesteps
    section["env_kwargs"] = {k: env_kwargs[k] for k in ENV_KWARGS}
    out = Path(args.out or default_out(args))
    out.mkdir(parents=True, exist_ok=True)
    _clear_previous_outputs(out, Path(args.resume) if args.resume else None)

    suite = resolve_suite(env_kwargs["suite"])
    env_args = {k: env_kwargs[k] for k in ENV_KWARGS if k != "suite"}
    venv = RovtuneVecEnv(suite, num_envs, threads=args.threads, **env_args)
    policy, algo_kwargs, norm_kwargs = prepare_hyperparams(args.algo, section, venv.engine.act_dim)
    paired_gains = read_gains(args.init_gains or "paper") if getattr(args, "paired_baseline", False) else None
    config = {
        "algo": args.algo,
        "env_id": ENV_ID,
        "rovtune_version": rovtune.__version__,
        "seed": args.seed,
        "num_envs": num_envs,
        "timesteps": timesteps,
        "hyperparams_source": source,
        "hyperparams": section,
        "normalize": norm_kwargs,
        "env": {"suite": suite_label(env_kwargs["suite"]), **env_args},
        "suite_toml": suite.to_toml(),
        "eval_suite": args.eval_suite,
        "init_gains": None,
        "paired_baseline": None if paired_gains is None else {"gains": paired_gains.tolist()},
        "resume": args.resume,
        "command": _command_line(args),
    }
    with open(out / "config.yaml", "w") as f:
        yaml.safe_dump(config, f, sort_keys=False)
    (out / "command.txt").write_text(config["command"] + "\n")

    timed = TimedVecEnv(venv if paired_gains is None else paired_vec_env(venv, paired_gains, threads=args.threads))
    env: Any = timed
    algo_cls = _algo_class(args.algo)
    tb_dir = None
    if not args.no_tensorboard and importlib.util.find_spec("tensorboard") is not None:
        tb_dir = str(out / "tb")
    if args.resume:
        checkpoint = Path(args.resume)
        if checkpoint.is_dir() and model_io.is_safe_folder(checkpoint):
            if norm_kwargs is not None:
                stats = model_io.load_normalization(checkpoint)
                if stats is None:
                    raise rovtune.ConfigError(f"resume: no {model_io.NORM_FILE} in {str(checkpoint)!r}")
                env = VecNormalize(timed, **norm_kwargs)
                model_io.restore_vecnormalize(env, stats)
                env.training = True
            model = algo_cls(policy, env, seed=args.seed, verbose=args.verbose, device="cpu",
                             tensorboard_log=tb_dir, **algo_kwargs)
            try:
                model_io.restore_training(model, checkpoint)
            except model_io.ModelFormatError as e:
                raise rovtune.ConfigError(f"resume: {e}") from None
        elif checkpoint.is_file() and checkpoint.suffix == ".zip":
            if not getattr(args, "trust_model", False):
                raise rovtune.ConfigError(f"resume: {model_io.untrusted_message(str(checkpoint), checkpoint)}")
            stats = _vecnormalize_for(checkpoint)
            if norm_kwargs is not None:
                if stats is None:
                    raise rovtune.ConfigError(
                        f"resume: no VecNormalize statistics found next to {str(checkpoint)!r}"
                    )
                import warnings

                warnings.warn(f"loading pickled statistics {stats} (trusted)", model_io.TrustedModelWarning,
                              stacklevel=2)
                env = VecNormalize.load(str(stats), timed)
                env.training = True
            import warnings

            warnings.warn(f"loading pickled model {checkpoint} (trusted)", model_io.TrustedModelWarning,
                          stacklevel=2)
            model = algo_cls.load(str(checkpoint), env=env, device="cpu", tensorboard_log=tb_dir)
        else:
            raise rovtune.ConfigError(f"resume: {str(checkpoint)!r} is not a model folder "
                                      f"({model_io.MODEL_FILE} + {model_io.POLICY_FILE}) or a model .zip")
        model.set_random_seed(args.seed + model.num_timesteps)
    else:
        if norm_kwargs is not None:
            env = VecNormalize(timed, **norm_kwargs)
        model = algo_cls(policy, env, seed=args.seed, verbose=args.verbose, device="cpu",
                         tensorboard_log=tb_dir, **algo_kwargs)
        if args.init_gains:
            gains = read_gains(args.init_gains)
            action = actions_for_gains(venv.engine, gains)
            init_policy_mean(model, action, exact=exact_start)
            config["init_gains"] = {"source": args.init_gains, "gains": gains.tolist(),
                                    "action": action.tolist(), "exact": exact_start}
            with open(out / "config.yaml", "w") as f:
                yaml.safe_dump(config, f, sort_keys=False)
    if tb_dir is None:
        model.set_logger(console_logger(model.verbose))  # no stray SB3-<date> folder in /tmp
    # Training episodes: streams suite.base_seed + seed * num_envs + i (disjoint from the
    # held-out suites' seeds); a resumed run moves on to fresh streams.
    offset = model.num_timesteps if args.resume else 0
    env.seed(int(suite.base_seed) + int(args.seed) * num_envs + int(offset))

    start_steps = model.num_timesteps
    metrics_callback = EpisodeMetricsCallback()
    phase_timer = PhaseTimerCallback()
    callbacks: list[Any] = [phase_timer, metrics_callback]
    validation = None
    if args.val_every > 0:
        val_suite = suite.with_overrides({"base_seed": int(args.val_seed), "episodes": int(args.val_episodes)})
        validation = ValidationCallback(config, val_suite, int(args.val_every), out, threads=args.threads)
        callbacks.append(validation)
        config["validation"] = {"suite": suite_label(env_kwargs["suite"]), "base_seed": int(args.val_seed),
                                "episodes": int(args.val_episodes), "every": int(args.val_every),
                                "select": "last" if args.keep_last else "best"}
        with open(out / "config.yaml", "w") as f:
            yaml.safe_dump(config, f, sort_keys=False)
    if args.checkpoint_every > 0:
        callbacks.append(SafeCheckpointCallback(max(int(args.checkpoint_every) // num_envs, 1),
                                                out / "checkpoints", args.algo))
    progress = not args.no_progress and _progress_bar_available()
    t0 = time.perf_counter()
    model.learn(
        total_timesteps=timesteps,
        callback=CallbackList(callbacks),
        progress_bar=progress,
        reset_num_timesteps=not args.resume,
        tb_log_name=args.algo,
    )
    train_time = time.perf_counter() - t0
    trained_steps = int(model.num_timesteps)
    validation_in_learn = validation.time if validation is not None else 0.0
    if validation is not None:
        validation.validate(model)  # the final policy competes too
    norm_env = env if isinstance(env, VecNormalize) else None
    model_io.save_safe(model, norm_env, out, algo=args.algo)  # the last policy, with optimiser state
    if validation is not None:
        model_io.copy_safe(out, out / "last_model")
        if not args.keep_last and validation.best_step is not None:
            model_io.copy_safe(out / "best_model", out)
    log: dict[str, Any] = {
        "algo": args.algo,
        "wall_time_s": train_time,
        "validation_time_s": validation.time if validation is not None else 0.0,
        "env_time_s": venv.engine_time,
        "env_time_fraction": venv.engine_time / train_time if train_time > 0 else float("nan"),
        "env_steps": trained_steps - int(start_steps),
        "num_timesteps": trained_steps,
        "steps_per_s": (trained_steps - start_steps) / train_time if train_time > 0 else None,
        "num_envs": num_envs,
        "torch_threads": int(args.torch_threads),
        "engine_threads": venv.engine.threads,
        "time_shares": time_shares(train_time, engine=venv.engine_time, vecenv=timed.time,
                                   rollout=phase_timer.rollout_time,
                                   validation=validation_in_learn,
                                   steps=trained_steps - int(start_steps)),
        "learning_curve": metrics_callback.history,
    }
    if validation is not None:
        log["validation"] = {"history": validation.history, "best_step": validation.best_step,
                             "best_iae_cross_track": validation.best, "selected": config["validation"]["select"]}
    venv.close()
    episodes = args.eval_episodes
    if episodes is None or episodes > 0:
        t1 = time.perf_counter()
        saved, norm, _meta = model_io.load_safe(out)  # evaluate exactly what was saved
        result = evaluate_on_suite(saved, norm, config, args.eval_suite, episodes, threads=args.threads)
        log["final_eval"] = summarize_paired(result["learned"], result["paper"])
        log["final_eval"].update({"suite": suite_label(args.eval_suite), "episodes": result["episodes"],
                                  "time_s": time.perf_counter() - t1})
        _print_eval(log["final_eval"])
    write_json(out / "train_log.json", jsonable(log))
    shares = log["time_shares"].get("fractions", {})
    print(f"rovtune train: {log['num_timesteps']} steps in {train_time:.1f} s "
          f"(engine {100 * log['env_time_fraction']:.1f}% of it, VecEnv {100 * shares.get('vecenv', 0):.1f}%, "
          f"SB3 rollout {100 * shares.get('rollout_sb3', 0):.1f}%, update {100 * shares.get('update', 0):.1f}%); "
          f"output in {out}")
    return 0


#: Files a previous ``rovtune train`` run (this version or an older, pickling one) left in
#: its output folder; removed before a new run writes there.
_PREVIOUS_FILES = ("train_log.json", "model.zip", "vecnormalize.pkl", "best_model.zip", "best_vecnormalize.pkl",
                   "last_model.zip", "last_vecnormalize.pkl")


def _clear_previous_outputs(out: Path, resume: Path | None) -> list[Path]:
    """Remove the model files an earlier run wrote into ``out`` (so that no stale best model,
    checkpoint or log sits beside the new run's), never anything else; nothing is removed
    when the ``--resume`` source lies inside ``out``. Returns what was removed."""

    if resume is not None:
        try:
            if resume.resolve().is_relative_to(out.resolve()):
                return []
        except OSError:
            return []
    removed: list[Path] = []

    def drop(f: Path) -> None:
        if f.is_file() and not f.is_symlink():
            f.unlink()
            removed.append(f)

    for name in (*model_io.SAFE_FILES, *_PREVIOUS_FILES):
        drop(out / name)
    folders = [out / "best_model", out / "last_model"]
    ckpt = out / "checkpoints"
    if ckpt.is_dir():
        folders += sorted(p for p in ckpt.glob("model_*_steps") if p.is_dir())
        for f in (*ckpt.glob("model_*_steps.zip"), *ckpt.glob("model_vecnormalize_*_steps.pkl")):
            drop(f)
    for folder in folders:
        if folder.is_dir() and not folder.is_symlink():
            for name in model_io.SAFE_FILES:
                drop(folder / name)
            try:
                folder.rmdir()
            except OSError:
                pass  # something else lives there: keep it
    return removed


def _progress_bar_available() -> bool:
    """SB3's bar (tqdm + rich) only on a terminal: elsewhere it would write carriage returns."""
    return (is_terminal() and importlib.util.find_spec("tqdm") is not None
            and importlib.util.find_spec("rich") is not None)


def _vecnormalize_for(checkpoint: Path) -> Path | None:
    """The ``VecNormalize`` statistics saved with a checkpoint or a run's ``model.zip``."""
    stem = checkpoint.stem  # model_12000_steps
    parts = stem.rsplit("_", 2)
    candidates = []
    if len(parts) == 3 and parts[2] == "steps":
        candidates.append(checkpoint.with_name(f"{parts[0]}_vecnormalize_{parts[1]}_steps.pkl"))
    candidates += [checkpoint.with_name("vecnormalize.pkl"), checkpoint.parent.parent / "vecnormalize.pkl"]
    return next((c for c in candidates if c.is_file()), None)


def EpisodeMetricsCallback() -> Any:  # noqa: N802 - factory named like the class it builds
    """An SB3 callback logging the mean docs/model.md section 8 metrics of finished training episodes per rollout
    (``rollout/iae_cross_track``, ``rollout/success_rate``; also kept in ``.history``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _EpisodeMetrics(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self._iae: list[float] = []
            self._success: list[float] = []
            #: ``[timesteps, mean iae_cross_track, success rate, episodes]`` per rollout.
            self.history: list[list[float]] = []

        def _on_step(self) -> bool:
            dones = self.locals.get("dones")
            infos = self.locals.get("infos")
            if dones is None or infos is None:
                return True
            for i in np.flatnonzero(dones):
                metrics = infos[i].get("metrics")
                if metrics:
                    self._iae.append(metrics.get("iae_cross_track", float("nan")))
                    self._success.append(metrics.get("success", float("nan")))
            return True

        def _on_rollout_end(self) -> None:
            if self._iae:
                iae, success = float(np.nanmean(self._iae)), float(np.nanmean(self._success))
                self.logger.record("rollout/iae_cross_track", iae)
                self.logger.record("rollout/success_rate", success)
                self.history.append([int(self.num_timesteps), iae, success, len(self._iae)])
                self._iae.clear()
                self._success.clear()

    return _EpisodeMetrics()


# ---------------------------------------------------------------------------- warm start
def read_gains(source: str | os.PathLike[str]) -> np.ndarray:
    """A gain vector (``rovtune.GAIN_NAMES`` order): ``"paper"`` or a JSON file holding
    ``gain_vector`` (as written by ``rovtune tune``) or a ``gains`` dict by name."""
    if str(source) == "paper":
        return np.asarray(rovtune.paper_gains(), dtype=np.float64)
    path = Path(source)
    if not path.is_file():
        raise rovtune.ConfigError(f"init_gains: {str(source)!r} is neither 'paper' nor a JSON file")
    try:
        data = json.loads(path.read_bytes())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise rovtune.ConfigError(f"init_gains: {path}: not a readable JSON file ({type(e).__name__})") from None
    if not isinstance(data, dict):
        raise rovtune.ConfigError(f"init_gains: {path}: expected a JSON object")
    if "gain_vector" in data:
        try:
            vector = np.asarray(data["gain_vector"], dtype=np.float64)
        except (TypeError, ValueError):
            raise rovtune.ConfigError(f"init_gains: {path}: 'gain_vector' must be numbers") from None
    elif isinstance(data.get("gains"), dict):
        base = np.asarray(rovtune.paper_gains(), dtype=np.float64)
        for name, value in data["gains"].items():
            if name not in rovtune.GAIN_NAMES:
                raise rovtune.ConfigError(f"init_gains: {path}: unknown gain {name!r}")
            try:
                base[rovtune.GAIN_NAMES.index(name)] = float(value)
            except (TypeError, ValueError):
                raise rovtune.ConfigError(f"init_gains: {path}: gain {name!r} must be a number") from None
        vector = base
    else:
        raise rovtune.ConfigError(f"init_gains: {path}: no 'gain_vector' or 'gains'")
    if vector.shape != (rovtune.NUM_GAINS,) or not np.isfinite(vector).all():
        raise rovtune.ConfigError(f"init_gains: {path}: expected {rovtune.NUM_GAINS} finite gains")
    return vector


def actions_for_gains(engine: rovtune.Engine, gains: np.ndarray) -> np.ndarray:
    """The action whose mapping (``engine.map_actions``) comes closest to ``gains``.

    Each action entry moves one gain monotonically; it is found by bisection on the engine's
    own mapping (so no mapping constant is duplicated here), clipped to [-1, 1] when the gain
    lies outside the reachable range. Entries ``0 .. act_dim-1`` map to the first ``act_dim``
    gains of :data:`rovtune.GAIN_NAMES`.
    """
    dim = engine.act_dim
    action = np.zeros(dim, dtype=np.float64)

    def gain(j: int, value: float) -> float:
        probe = action.copy()
        probe[j] = value
        return float(engine.map_actions(probe[None, :])[0, j])

    for j in range(dim):
        lo, hi = -1.0, 1.0
        g_lo, g_hi = gain(j, lo), gain(j, hi)
        increasing = g_hi >= g_lo
        target = float(gains[j])
        if (target <= min(g_lo, g_hi)) or (target >= max(g_lo, g_hi)):
            action[j] = lo if (target <= g_lo) == increasing else hi
            continue
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if (gain(j, mid) < target) == increasing:
                lo = mid
            else:
                hi = mid
        action[j] = 0.5 * (lo + hi)
    return action.astype(np.float32)


def init_policy_mean(model: Any, action: np.ndarray, *, exact: bool = False) -> None:
    """Set the bias of a PPO policy's action layer so that its initial mean is ``action``
    (give or take the layer's small initial weights, times the hidden features); with
    ``exact``, also zero those weights: the initial mean is then ``action`` for every
    observation."""
    import torch

    net = getattr(getattr(model, "policy", None), "action_net", None)
    if net is None or not hasattr(net, "bias") or net.bias is None or net.bias.shape[0] != len(action):
        raise rovtune.ConfigError("init_gains: only PPO's Gaussian MlpPolicy supports a warm start")
    with torch.no_grad():
        net.bias.copy_(torch.as_tensor(action, dtype=net.bias.dtype))
        if exact:
            net.weight.zero_()


def TimedVecEnv(venv: Any) -> Any:  # noqa: N802 - factory named like the class it builds
    """``venv`` wrapped in an SB3 ``VecEnvWrapper`` that only adds up the wall time spent in
    its ``reset`` and ``step_wait`` (``.time``, seconds; ``.calls``, steps): the time inside
    the vectorised environment, Python bookkeeping included, as opposed to SB3's own work."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class _Timed(VecEnvWrapper):
        def __init__(self) -> None:
            super().__init__(venv)
            self.time = 0.0
            self.calls = 0

        def reset(self) -> Any:
            t0 = time.perf_counter()
            obs = self.venv.reset()
            self.reset_infos = self.venv.reset_infos
            self.time += time.perf_counter() - t0
            return obs

        def step_wait(self) -> Any:
            t0 = time.perf_counter()
            result = self.venv.step_wait()
            self.time += time.perf_counter() - t0
            self.calls += 1
            return result

    return _Timed()


def PhaseTimerCallback() -> Any:  # noqa: N802 - factory named like the class it builds
    """An SB3 callback adding up the wall time of the rollout phases (``.rollout_time``,
    from ``on_rollout_start`` to ``on_rollout_end``: environment steps, policy forward
    passes, buffer and callbacks); the rest of ``learn`` is the update phase."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _PhaseTimer(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.rollout_time = 0.0
            self.rollouts = 0
            self._t0 = 0.0

        def _on_rollout_start(self) -> None:
            self._t0 = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.rollout_time += time.perf_counter() - self._t0
            self.rollouts += 1

        def _on_step(self) -> bool:
            return True

    return _PhaseTimer()


def time_shares(wall: float, *, engine: float, vecenv: float, rollout: float, validation: float,
                steps: int) -> dict[str, Any]:
    """Where the training wall time went (seconds and fractions of ``wall``): inside the
    engine, inside the VecEnv (engine plus its Python bookkeeping), the rest of the rollout
    phase (SB3's policy forward passes, normalisation, buffer, callbacks; validation taken
    out), the update phase (gradient steps) and validation; plus decisions per second."""
    if wall <= 0:
        return {}
    collect = rollout - validation
    shares = {"engine": engine, "vecenv": vecenv, "rollout_sb3": collect - vecenv,
              "update": wall - rollout, "validation": validation}
    return {"seconds": shares, "fractions": {k: v / wall for k, v in shares.items()},
            "decisions_per_s": steps / wall,
            "decisions_per_s_collecting": steps / collect if collect > 0 else None}


def SafeCheckpointCallback(every_calls: int, folder: Path, algo: str) -> Any:  # noqa: N802
    """An SB3 callback saving the model every ``every_calls`` steps of the vectorised env
    in the safe format (with optimiser state, to resume from) to
    ``folder/model_<steps>_steps/``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _SafeCheckpoint(BaseCallback):
        def _on_step(self) -> bool:
            if self.n_calls % every_calls == 0:
                target = Path(folder) / f"model_{self.num_timesteps}_steps"
                model_io.save_safe(self.model, self.model.get_vec_normalize_env(), target, algo=algo)
            return True

    return _SafeCheckpoint()


def ValidationCallback(  # noqa: N802 - factory named like the class it builds
    config: dict[str, Any], suite: rovtune.Suite, every: int, out: Path, *, threads: int | None = None
) -> Any:
    """An SB3 callback that evaluates the deterministic policy every ``every`` steps on the
    fixed validation episodes of ``suite`` and saves the best one (lowest mean
    ``iae_cross_track``) in the safe format to ``out/best_model/``."""
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    class _Validation(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.history: list[list[float]] = []
            self.best = float("inf")
            self.best_step: int | None = None
            self.time = 0.0
            self._last = 0

        def _on_step(self) -> bool:
            if self.num_timesteps - self._last >= every:
                self._last = self.num_timesteps
                self.validate(self.model)
            return True

        def validate(self, model: Any) -> float:
            t0 = time.perf_counter()
            env = model.get_env()
            norm = env if isinstance(env, VecNormalize) else None
            metrics = evaluate_learned(model, norm, config, suite, threads=threads)
            iae = float(np.mean(metrics["iae_cross_track"]))
            success = float(np.mean(metrics["success"]))
            self.history.append([int(model.num_timesteps), iae, success])
            if self.logger is not None:
                self.logger.record("validation/iae_cross_track", iae)
                self.logger.record("validation/success_rate", success)
            if iae < self.best:
                self.best, self.best_step = iae, int(model.num_timesteps)
                model_io.save_safe(model, norm, out / "best_model", algo=str(config["algo"]))
            self.time += time.perf_counter() - t0
            return iae

    return _Validation()


# ---------------------------------------------------------------------------- evaluation
def engine_args(config: dict[str, Any]) -> dict[str, Any]:
    """The :class:`rovtune.Engine` keyword arguments of a run's ``config["env"]`` (no suite)."""
    args = {k: v for k, v in config["env"].items() if k != "suite"}
    if args.get("gain_ranges") is not None:
        args["gain_ranges"] = {k: tuple(float(x) for x in v) for k, v in args["gain_ranges"].items()}
    return args


def evaluate_learned(
    model: Any,
    vecnormalize: Any,
    config: dict[str, Any],
    suite: rovtune.Suite,
    episodes: int | None = None,
    *,
    threads: int | None = None,
    deterministic: bool = True,
) -> dict[str, np.ndarray]:
    """Metrics (``rovtune.METRIC_NAMES`` arrays) of the policy on episodes ``0 .. n-1`` of
    ``suite`` (episode ``i``: seed ``suite.base_seed + i``), all run as one batch."""
    n = int(episodes or suite.episodes)
    engine = rovtune.Engine(suite, n, threads=threads, autoreset="disabled", **engine_args(config))
    try:
        obs = engine.reset(seeds=np.arange(n, dtype=np.uint64) + np.uint64(suite.base_seed))
        for _ in range(engine.max_decisions + 1):
            if engine.done().all():
                break
            inputs = vecnormalize.normalize_obs(obs) if vecnormalize is not None else obs
            actions, _ = model.predict(inputs, deterministic=deterministic)
            obs, _, _, _ = engine.step(np.ascontiguousarray(actions, dtype=np.float32))
        return engine.episode_metrics()
    finally:
        engine.close()


def evaluate_on_suite(
    model: Any,
    vecnormalize: Any,
    config: dict[str, Any],
    suite: str | os.PathLike[str] | rovtune.Suite,
    episodes: int | None = None,
    *,
    threads: int | None = None,
    deterministic: bool = True,
) -> dict[str, Any]:
    """Run the policy and the paper's fixed settings on the same suite episodes (paired).

    Episode ``i`` uses seed ``suite.base_seed + i`` (the suite convention), ``episodes``
    defaults to ``suite.episodes``. Returns ``{"learned": metrics, "paper": metrics,
    "episodes": n}`` with metric arrays (``rovtune.METRIC_NAMES``).
    """
    suite_obj = resolve_suite(suite)
    n = int(episodes or suite_obj.episodes)
    learned = evaluate_learned(model, vecnormalize, config, suite_obj, n, threads=threads,
                               deterministic=deterministic)
    engine = rovtune.Engine(suite_obj, n, threads=threads, autoreset="disabled", **engine_args(config))
    try:
        engine.reset(seeds=np.arange(n, dtype=np.uint64) + np.uint64(suite_obj.base_seed))
        engine.run_gains(np.tile(rovtune.paper_gains(), (n, 1)))
        paper = engine.episode_metrics()
    finally:
        engine.close()
    return {"learned": learned, "paper": paper, "episodes": n}


def summarize_paired(
    learned: dict[str, np.ndarray], baseline: dict[str, np.ndarray], metric: str = "iae_cross_track"
) -> dict[str, Any]:
    """Mean, median and success rate of both, and the paired per-episode difference with its
    95 % Student-t interval (:func:`rovtune.stats.paired`, as ``rovtune compare``; negative =
    learned is better)."""
    a = np.asarray(learned[metric], dtype=np.float64)
    b = np.asarray(baseline[metric], dtype=np.float64)
    diff = a - b
    pair = paired_interval(b, a)  # a - b over the episodes where both are finite
    n = pair["n"]
    mean_b = float(np.nanmean(b))
    return {
        "metric": metric,
        "learned": {"mean": float(np.nanmean(a)), "median": float(np.nanmedian(a)),
                    "success_rate": float(np.nanmean(learned["success"]))},
        "paper": {"mean": mean_b, "median": float(np.nanmedian(b)),
                  "success_rate": float(np.nanmean(baseline["success"]))},
        "paired_diff_mean": pair["diff_mean"],
        "paired_diff_ci95": [pair["diff_lo"], pair["diff_hi"]],
        "paired_diff_median": float(np.nanmedian(diff)),
        "relative_change_pct": 100.0 * float(np.nanmean(diff)) / mean_b if mean_b else float("nan"),
        "wins": int((diff < 0).sum()),
        "n": n,
    }


def _print_eval(summary: dict[str, Any]) -> None:
    lo, hi = summary["paired_diff_ci95"]
    print(
        f"final evaluation on {summary.get('suite')} ({summary['n']} episodes), {summary['metric']}: "
        f"learned mean {summary['learned']['mean']:.3f} / median {summary['learned']['median']:.3f} / "
        f"success {summary['learned']['success_rate']:.3f}; paper mean {summary['paper']['mean']:.3f} / "
        f"median {summary['paper']['median']:.3f} / success {summary['paper']['success_rate']:.3f}; "
        f"paired diff {summary['paired_diff_mean']:+.3f} [{lo:+.3f}, {hi:+.3f}] "
        f"({summary['relative_change_pct']:+.1f}%)"
    )


# ---------------------------------------------------------------------------- loading
def load_policy(path: str | os.PathLike[str], *, trust: bool = False) -> tuple[Any, Any, dict[str, Any]]:
    """Load a trained agent: ``(policy, normalizer_or_None, config)``.

    ``path`` is a ``rovtune train`` output folder, one of its ``checkpoints/model_<N>_steps``
    or ``best_model``/``last_model`` folders, or the name of a shipped model
    (:mod:`rovtune.zoo`). The safe format (:mod:`rovtune.model_io`) is loaded without
    unpickling: ``policy`` is the SB3 policy network and the normalizer has
    ``normalize_obs(obs)``; use ``policy.predict(normalizer.normalize_obs(obs),
    deterministic=True)``. A pickled SB3 ``model.zip`` (with ``vecnormalize.pkl``) is loaded
    only with ``trust=True`` (it can run code); then ``policy`` is the SB3 model.
    ``config`` is the run's ``config.yaml``; ``config["env"]`` holds the engine keyword
    arguments (``suite`` label included) and ``config["suite_toml"]`` the exact training suite.
    """

    target = Path(path)
    if not target.exists() and zoo.is_name(str(path)) and str(path) in zoo.model_names():
        target = zoo.model_path(str(path))
    folder = target if target.is_dir() else target.parent
    config_file = next((f for f in (folder / "config.yaml", folder.parent / "config.yaml") if f.is_file()), None)
    if config_file is None:
        raise rovtune.ConfigError(f"load_policy: no config.yaml in {str(folder)!r} or its parent")
    try:
        config = yaml.safe_load(config_file.read_bytes())
    except yaml.YAMLError:
        raise rovtune.ConfigError(f"load_policy: {config_file}: invalid YAML") from None
    if not isinstance(config, dict):
        raise rovtune.ConfigError(f"load_policy: {config_file}: expected a mapping")
    try:
        if target.is_dir() and model_io.is_safe_folder(target):
            policy, norm, _meta = model_io.load_safe(target)
            return policy, norm, config
        model_file = target / "model.zip" if target.is_dir() else target
        if not model_file.is_file():
            raise rovtune.ConfigError(f"load_policy: no model in {str(target)!r}")
        if not trust:
            raise rovtune.ConfigError(f"load_policy: {model_io.untrusted_message(str(target), target)}")
        stats = _vecnormalize_for(model_file)
        model, norm = model_io.load_trusted(model_file, stats if config.get("normalize") is not None else None,
                                            config.get("algo"))
        return model, norm, config
    except model_io.ModelFormatError as e:
        raise rovtune.ConfigError(f"load_policy: {e}") from None


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m rovtune.train``: ``rovtune train`` (same output lock and
    one-line errors)."""
    from rovtune.cli import main as cli_main  # the CLI imports this module by name when it builds its parser

    return cli_main(["train", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
