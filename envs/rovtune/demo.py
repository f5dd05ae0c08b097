"""``rovtune demo``: the main job behind ``make demo``.

In order, everything under ``--out`` (default ``results``):

1. ``reproduce/``: the paper scenario, PID vs hybrid fuzzy P+ID, metrics and figs 2-5;
2. ``tune/cma``, ``tune/optuna``: fixed fuzzy gains optimised on the ``train`` suite by
   CMA-ES and by Optuna TPE at the same simulation budget (``tune/convergence.png``);
3. ``train/``: a short PPO run of the online gain tuner (``rovtune train`` with the package's
   ``ppo_demo.yml``, warm-started at step 2's CMA-ES gains, the policy picked on validation
   episodes of the ``train`` suite; :func:`train_argv`; skipped with a message when
   stable-baselines3 is not installed);
4. ``compare/``: ``paper``, ``pid``, ``optimized`` (the CMA-ES gains of step 2),
   ``optimized-tpe``, ``schedule`` (the shipped optimised gain table), ``oracle``
   (per-episode best constant) and the learned tuners (the shipped model(s) under
   ``rovtune/data/models/``, in the safe format, and the one trained in step 3) on the held-out ``test`` suite,
   paired per episode; the table is printed and saved with ``demo.md``;
5. ``certify/``: the loop certificate (``rovtune certify``) of the fixed gains and the
   schedule of step 4 over commanded speeds 1-2 m/s and a line and circles of 40, 24 and
   10 m, with the paper's disturbance (``certify.json``, ``certify.png``, tables in
   ``demo.md``), and of sampled decisions of the learned tuners on ``test`` episodes
   (loop-certified share beside the engine's heading-loop flag, in ``demo.md``).

The defaults fit in 10 minutes on a 2-core machine; ``--quick`` shrinks everything to a
smoke test.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from rovtune import certify as CF
from rovtune import compare as C
from rovtune import reproduce as R
from rovtune import tune as T
from rovtune import zoo
from rovtune.argtypes import output_dir, positive_int
from rovtune.harness import load_suite
from rovtune.outputs import load_json, write_atomic, write_json

# Imported where used, on purpose: rovtune.train (torch and stable-baselines3, the agents
# extra) only for the training step, rovtune.plots (matplotlib) only for the figures.

#: Default budgets (measured to fit the 10-minute limit on 2 cores, see docs/harness.md).
TUNE_BUDGET = 20608  # 128 episodes x (paper + 20 generations of 8)
TUNE_EPISODES = 128
TRAIN_TIMESTEPS = 1_843_200  # 72 rollouts of 256 environments x 100 decisions
#: Step 5: episodes of ``test`` and decisions sampled per learned tuner.
CERTIFY_EPISODES, CERTIFY_DECISIONS = 16, 100
#: Hyperparameters of the training step (package data, ``rovtune/data/hyperparams/ppo_demo.yml``).
TRAIN_HYPERPARAMS = "ppo_demo"
#: Validation of the training step: every ``TRAIN_VAL_EVERY`` steps on ``TRAIN_VAL_EPISODES``
#: episodes of the ``train`` suite re-based at ``rovtune train``'s ``--val-seed`` (disjoint from
#: the training streams and from ``test``).
TRAIN_VAL_EVERY = 460_800  # every 18 rollouts: four validated policies, the last one included
TRAIN_VAL_EPISODES = 500
ORACLE_BUDGET = 100


def _say(msg: str) -> None:
    print(msg, flush=True)


def find_models(root: Path | None = None) -> list[Path]:
    """Shipped trained models in the safe format (a folder with ``model.json``, loaded without
    unpickling; see docs/security.md): under ``root``, by default the package's
    ``rovtune/data/models`` (:data:`rovtune.zoo.MODELS_DIR`)."""
    roots = [root if root is not None else zoo.MODELS_DIR]
    found: dict[str, Path] = {}
    for r in roots:
        if r.is_dir():
            for p in sorted(r.glob("*/model.json")):
                found.setdefault(p.parent.name, p.parent)
    return [found[k] for k in sorted(found)]


def train_argv(out: Path, timesteps: int, init_gains: str | os.PathLike | None, *, threads: int | None = None,
               progress: bool = True, val_episodes: int = TRAIN_VAL_EPISODES) -> list[str]:
    """The ``rovtune train`` command line of the demo's training step: PPO with
    :data:`TRAIN_HYPERPARAMS`, seed 0, the policy's initial mean action exactly at
    ``init_gains`` (a gains JSON such as step 2's, or ``"paper"``; also the paired baseline of
    the reward, ``--paired-baseline``), validation every
    :data:`TRAIN_VAL_EVERY` steps on ``val_episodes`` ``train``-suite episodes (the folder's
    model is the best validated policy), the engine on one thread unless ``threads`` is given,
    torch on one, no evaluation on ``test`` (step 4 does that)."""
    argv = ["train", "--algo", "ppo", "--seed", "0", "--hyperparams", TRAIN_HYPERPARAMS,
            "--timesteps", str(timesteps), "--out", str(out), "--suite", "train",
            "--val-every", str(min(TRAIN_VAL_EVERY, timesteps)), "--val-episodes", str(val_episodes),
            "--eval-episodes", "0", "--checkpoint-every", "0", "--no-tensorboard"]
    if init_gains is not None:
        # the warm start's gains are also the paired baseline of the reward (rovtune.paired)
        argv += ["--init-gains", str(init_gains), "--exact-start", "--paired-baseline"]
    # one engine thread unless asked: the rollout waits on SB3 and single-threaded torch anyway,
    # and on a busy 2-core machine a second engine thread costs more than it saves (docs/agents.md)
    argv += ["--threads", str(threads or 1), "--torch-threads", "1"]
    if not progress:
        argv.append("--no-progress")
    return argv


def _train(out: Path, timesteps: int, threads, progress: bool = True, *, init_gains=None,
           val_episodes: int = TRAIN_VAL_EPISODES) -> tuple[Path | None, str]:
    """Run ``rovtune train`` in-process with :func:`train_argv`; returns (model folder or
    None, message)."""
    try:
        import rovtune.train as train
    except ImportError as e:
        return None, f"skipped: rovtune.train is not importable ({e}); install rovtune[agents]"
    import importlib.util

    if importlib.util.find_spec("stable_baselines3") is None:
        return None, "skipped: stable-baselines3 is not installed (pip install 'rovtune[agents]')"
    parser = argparse.ArgumentParser(prog="rovtune")
    sub = parser.add_subparsers(dest="command")
    train.add_parser(sub)
    args = parser.parse_args(train_argv(out, timesteps, init_gains, threads=threads, progress=progress,
                                        val_episodes=val_episodes))
    code = train.run(args)
    if code != 0 or not (out / "model.json").exists():
        return None, f"rovtune train exited with {code}; no model"
    log = load_json(out / "train_log.json")
    val = log.get("validation") or {}
    return out, (f"trained {log['num_timesteps']} steps in {log['wall_time_s']:.0f} s; the policy of step "
                 f"{val.get('best_step')} had the best validation mean iae_cross_track, "
                 f"{val.get('best_iae_cross_track', float('nan')):.3f} on {val_episodes} `train` episodes")


def demo(out: str | os.PathLike = "results", *, quick: bool = False, episodes: int | None = None,
         tune_budget: int | None = None, tune_episodes: int | None = None, train_timesteps: int | None = None,
         oracle_budget: int | None = None, skip_train: bool = False, threads: int | None = None,
         progress: bool = True) -> dict:
    from rovtune import plots

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tune_budget = tune_budget or (800 if quick else TUNE_BUDGET)
    tune_episodes = tune_episodes or (16 if quick else TUNE_EPISODES)
    train_timesteps = train_timesteps or (25_600 if quick else TRAIN_TIMESTEPS)  # quick: one rollout
    oracle_budget = oracle_budget or (9 if quick else ORACLE_BUDGET)
    episodes = episodes or (24 if quick else None)
    validate = 32 if quick else 256
    timings: dict[str, float] = {}
    t_all = time.perf_counter()

    _say("== 1/5 reproduce: the paper scenario (docs/model.md section 7)")
    t0 = time.perf_counter()
    res = R.reproduce(out / "reproduce")
    _say(R.table(res))
    timings["reproduce"] = time.perf_counter() - t0

    _say(f"\n== 2/5 tune: fixed fuzzy gains on `train`, CMA-ES and Optuna TPE, {tune_budget} simulations each")
    t0 = time.perf_counter()
    recs = {}
    for method in ("cma", "optuna"):
        recs[method] = T.tune(method=method, suite="train", budget=tune_budget, out=out / "tune" / method,
                              episodes=tune_episodes, validate=validate, threads=threads, quiet=not progress)
        _say(T.summary_text(recs[method]))
    curves = {}
    for method in recs:
        rows = (out / "tune" / method / "evaluations.csv").read_text().splitlines()[1:]
        sims = np.array([float(r.split(",")[1]) for r in rows])
        fs = np.array([float(r.split(",")[2]) for r in rows])
        curves["CMA-ES" if method == "cma" else "Optuna TPE"] = (sims, fs)
    plots.convergence(curves, out / "tune" / "convergence.png", reference=recs["cma"]["paper_objective"],
                      ylabel=f"mean cross-track IAE, {tune_episodes} train episodes (m s)",
                      title="offline tuning of constant K, lambda, Ge, Gu: equal budget")
    timings["tune"] = time.perf_counter() - t0

    _say(f"\n== 3/5 train: a short PPO run ({train_timesteps} steps), warm-started at the CMA-ES gains")
    t0 = time.perf_counter()
    if skip_train:
        trained, msg = None, "skipped (--skip-train)"
    else:
        trained, msg = _train(out / "train", train_timesteps, threads, progress, init_gains=recs["cma"]["file"],
                              val_episodes=validate if quick else TRAIN_VAL_EPISODES)
    _say(f"train: {msg}")
    timings["train"] = time.perf_counter() - t0

    suite = load_suite("test", episodes)
    pols = [("paper", "paper"), ("pid", "pid"),
            ("optimized", f"optimized:{recs['cma']['file']}"),
            ("optimized-tpe", f"optimized:{recs['optuna']['file']}"),
            ("schedule", "schedule"),
            ("oracle", "oracle" if oracle_budget == ORACLE_BUDGET else f"oracle:{oracle_budget}")]
    shipped = find_models()
    for m in shipped[:3]:
        pols.append((f"learned:{m.name}", f"sb3:{m}"))
    if not shipped:
        _say(f"compare: no shipped model in {zoo.MODELS_DIR} (the shipped learned tuners)")
    if trained is not None:
        pols.append(("learned-demo", f"sb3:{trained}"))
    _say(f"\n== 4/5 compare on `test` ({suite.episodes} episodes): " + ", ".join(lab for lab, _ in pols))
    t0 = time.perf_counter()
    cmp = C.compare(suite, pols, out / "compare", threads=threads, progress=progress,
                    log=lambda m: _say(m))
    timings["compare"] = time.perf_counter() - t0

    fixed = [(lab, spec) for lab, spec in pols if lab in ("paper", "pid", "optimized", "optimized-tpe", "schedule")]
    _say("\n== 5/5 certify: the loop certificate of " + ", ".join(lab for lab, _ in fixed)
         + " (speed x path radius, the paper's disturbance)")
    t0 = time.perf_counter()
    certs: list[str] = []
    CF.certify_all(fixed, vehicle=suite.vehicle, envelope=CF.DEFAULT_ENVELOPE, threads=threads,
                   out=out / "certify", log=lambda m: (certs.append(m), _say(m)))
    online = [(lab, spec) for lab, spec in pols if spec.startswith("sb3:")]
    if online:
        n_ep, n_dec = min(CERTIFY_EPISODES, suite.episodes), 20 if quick else CERTIFY_DECISIONS
        lines = [f"Decisions on `test` episodes 0-{n_ep - 1} ({n_dec} sampled per policy, "
                 "`rovtune certify --suite test`):", "", CF.DECISION_HEADER]
        for lab, spec in online:
            dec = CF.sample_decisions(spec, suite, range(n_ep), decisions=n_dec, threads=threads)
            dec["label"] = lab
            lines.append(CF.decision_line(dec))
        certs.append("\n".join(lines))
        _say(certs[-1])
    timings["certify"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all
    _say("")
    _say(cmp["markdown"])
    tt = ", ".join(f"{k} {v:.0f} s" for k, v in timings.items())
    _say(f"demo wall time: {tt}")
    md = ["# rovtune demo results", "",
          f"Made by `rovtune demo --out {out}`{' --quick' if quick else ''}; wall time: {tt}.", "",
          "## Paper scenario (`rovtune reproduce`)", "", R.table(res), "",
          "## Offline tuning (`rovtune tune`, train suite)", ""]
    for method, rec in recs.items():
        md += ["```", T.summary_text(rec), "```"]
    md += ["", f"## Training: {msg}", "", "## Comparison on the test suite (`rovtune compare`)", "",
           cmp["markdown"], "",
           "Oracle: per-episode best constant K, lambda, Ge, Gu (CMA-ES on the episode itself, "
           f"{oracle_budget} simulations per episode): an upper bound for any constant tuning.", "",
           "## Loop certificate (`rovtune certify`, docs/stability.md)", "",
           "Verdict per commanded speed (columns) and path (rows), with the paper's disturbance; "
           "online policies choose their gains from the state and are not certified offline.", "",
           *certs, ""]
    write_atomic(out / "demo.md", "\n".join(md))
    write_json(out / "demo.json", {"timings_s": timings, "train": msg, "policies": dict(pols)})
    return {"timings": timings, "compare": cmp}


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("demo", help="reproduce, tune, train, compare and certify in under 10 minutes (make demo)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results", type=output_dir, metavar="DIR", help="output folder (default results)")
    p.add_argument("--quick", action="store_true", help="tiny budgets: a smoke test of the whole pipeline")
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="test-suite episodes of the comparison (default: all 500)")
    p.add_argument("--tune-budget", type=positive_int, default=None,
                   help=f"simulations per tuning method (default {TUNE_BUDGET})")
    p.add_argument("--tune-episodes", type=positive_int, default=None,
                   help=f"train episodes of the tuning objective (default {TUNE_EPISODES})")
    p.add_argument("--train-timesteps", type=positive_int, default=None,
                   help=f"PPO steps of the short training run (default {TRAIN_TIMESTEPS})")
    p.add_argument("--oracle-budget", type=positive_int, default=None,
                   help=f"oracle simulations per episode (default {ORACLE_BUDGET})")
    p.add_argument("--skip-train", action="store_true", help="no training run")
    p.add_argument("--threads", type=positive_int, default=None, help="engine threads (default: all cores; the training step: 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    demo(args.out, quick=args.quick, episodes=args.episodes, tune_budget=args.tune_budget,
         tune_episodes=args.tune_episodes, train_timesteps=args.train_timesteps,
         oracle_budget=args.oracle_budget, skip_train=args.skip_train, threads=args.threads,
         progress=not args.no_progress)
    return 0
