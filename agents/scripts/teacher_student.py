"""Teacher-student tuner at small scale: oracle-schedule targets -> privileged teacher (BC) ->
windowed student (BC on teacher rollouts, then DAgger), optionally PPO fine-tuning of the
student (``--ppo-steps``; ``--finetune-from FOLDER`` fine-tunes a saved student only). Writes
``OUT/teacher/``, ``OUT/student/`` and with fine-tuning ``OUT/student_ppo/`` (safe model
folders, ``sb3:OUT/student`` in the harness) and
``OUT/train_log.json`` (budgets, per-phase wall time, engine share, decisions per second,
validation per DAgger iteration).

Every episode comes from the ``train`` suite: schedule targets from its episodes
``0 .. targets-1``, the student's BC rollouts and the DAgger batches from the episodes after
them; model selection on ``--val-episodes`` episodes of the ``train`` ranges with base seed
``--val-seed`` (disjoint from the train and test seeds, as ``rovtune train --val-seed``).
Nothing here looks at the ``test`` suite.

    PYTHONPATH=envs python agents/scripts/teacher_student.py --out runs/ts
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--targets", type=int, default=1024, help="episodes with oracle-schedule targets")
    p.add_argument("--phases", type=int, default=10)
    p.add_argument("--schedule-budget", type=int, default=161, help="schedule-search simulations per episode")
    p.add_argument("--teacher-epochs", type=int, default=60)
    p.add_argument("--teacher-round", type=int, default=60,
                   help="epochs between the teacher's validations (the best validated round is kept)")
    p.add_argument("--window", type=int, default=8, help="student's window of past observations")
    p.add_argument("--bc-episodes", type=int, default=1024, help="teacher-driven episodes for the student's BC")
    p.add_argument("--bc-epochs", type=int, default=30)
    p.add_argument("--dagger-iterations", type=int, default=4)
    p.add_argument("--dagger-episodes", type=int, default=512)
    p.add_argument("--dagger-epochs", type=int, default=8)
    p.add_argument("--ppo-steps", type=int, default=0, help="PPO fine-tuning steps of the student (0: none)")
    p.add_argument("--ppo-lr", type=float, default=1e-4)
    p.add_argument("--finetune-from", type=Path, default=None,
                   help="skip steps 1-3: PPO fine-tuning (--ppo-steps) of this saved student")
    p.add_argument("--ppo-val-every", type=int, default=500_000)
    p.add_argument("--ppo-value-warmup", type=int, default=0, help="PPO steps with the actor frozen")
    p.add_argument("--val-episodes", type=int, default=200)
    p.add_argument("--val-seed", type=int, default=5_000_000)
    p.add_argument("--targets-cache", type=Path, default=None,
                   help="npz file of the schedule search (written if missing, reused if its settings match)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="engine threads")
    args = p.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    import rovtune as rt
    from rovtune import imitation as im
    from rovtune.features import FeatureSpec
    from rovtune.harness import engine_build_id
    from rovtune.oracle_schedule import search_schedules

    t_all = time.perf_counter()
    suite = rt.Suite.builtin("train")
    base = suite.base_seed
    specs = {"teacher": FeatureSpec(1, True), "student": FeatureSpec(args.window, False)}
    val_seeds = [args.val_seed + i for i in range(args.val_episodes)]
    log: dict = {"args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
                 "engine_build_id": engine_build_id()}
    engine_s = 0.0
    decisions = 0

    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t_all:7.1f} s] {msg}", flush=True)

    def validate(learner, key):
        nonlocal engine_s, decisions
        ro = im.collect(suite, val_seeds, {key: specs[key]}, learner.actor(key), threads=args.threads)
        engine_s += ro.engine_seconds
        decisions += ro.decisions
        return float(np.mean(ro.metrics["iae_cross_track"]))

    if args.finetune_from is not None:
        return _finetune_only(args, im, validate, say, log, t_all)

    # 1. clairvoyant schedule targets
    t0 = time.perf_counter()
    target_seeds = [base + i for i in range(args.targets)]
    res = _cached_search(args, lambda: search_schedules(suite, target_seeds, phases=args.phases,
                                                        budget=args.schedule_budget, threads=args.threads))
    log["search_s"] = time.perf_counter() - t0
    log["search_cached"] = bool(res.get("cached", False))
    log["schedule_objective"] = float(res["objective"].mean())
    log["oracle_objective"] = float(res["oracle_objective"].mean())
    say(f"schedules of {args.targets} episodes: objective {log['schedule_objective']:.3f} "
        f"(oracle constant {log['oracle_objective']:.3f}), {log['search_s']:.1f} s")

    # 2. teacher: BC on the schedules' own trajectories
    t0 = time.perf_counter()
    ro = im.collect(suite, target_seeds, specs, im.schedule_actor(res["schedules"], target_seeds, suite),
                    threads=args.threads)
    engine_s += ro.engine_seconds
    decisions += ro.decisions
    teacher = im.new_learner(specs["teacher"], 28, ro.inputs["teacher"], seed=args.seed)
    # fitted in rounds of --teacher-round epochs, the round that validates best kept
    losses, curve, best = [], [], (np.inf, None)
    for r in range(-(-args.teacher_epochs // args.teacher_round)):
        n_ep = min(args.teacher_round, args.teacher_epochs - r * args.teacher_round)
        losses += im.fit(teacher, ro.inputs["teacher"], ro.labels, epochs=n_ep, seed=args.seed + 100 * r)
        v = validate(teacher, "teacher")
        curve.append([len(losses), losses[-1], v])
        say(f"teacher: {len(losses)} epochs, loss {losses[-1]:.4f}, validation iae {v:.3f}")
        if v < best[0]:
            best = (v, {k: t.clone() for k, t in teacher.policy.state_dict().items()})
    teacher.policy.load_state_dict(best[1])
    log["teacher"] = {"samples": len(ro), "loss_first": losses[0], "loss_last": losses[-1], "curve": curve,
                      "validation_iae": best[0], "seconds": time.perf_counter() - t0}
    im.save_policy(teacher, args.out / "teacher")

    # 3. student: BC on teacher-driven episodes, then DAgger
    t0 = time.perf_counter()
    nxt = args.targets
    bc_seeds = [base + nxt + i for i in range(args.bc_episodes)]
    nxt += args.bc_episodes
    ro = im.collect(suite, bc_seeds, specs, teacher.actor("teacher"), threads=args.threads)
    engine_s += ro.engine_seconds
    decisions += ro.decisions
    student = im.new_learner(specs["student"], 28, ro.inputs["student"], seed=args.seed + 1)
    losses = im.fit(student, ro.inputs["student"], ro.labels, epochs=args.bc_epochs, seed=args.seed + 1)
    bc_val = validate(student, "student")
    log["student_bc"] = {"samples": len(ro), "loss_first": losses[0], "loss_last": losses[-1],
                         "validation_iae": bc_val, "seconds": time.perf_counter() - t0}
    say(f"student BC: {len(ro)} samples, loss {losses[0]:.4f} -> {losses[-1]:.4f}, validation iae {bc_val:.3f}")
    batches = []
    for _ in range(args.dagger_iterations):
        batches.append([base + nxt + i for i in range(args.dagger_episodes)])
        nxt += args.dagger_episodes
    t0 = time.perf_counter()
    bc_state = {k: v.clone() for k, v in student.policy.state_dict().items()}
    out = im.dagger(student, teacher, suite, batches, student_key="student", teacher_key="teacher", specs=specs,
                    base_x=ro.inputs["student"], base_y=ro.labels, epochs=args.dagger_epochs, seed=args.seed + 1,
                    validate=lambda s: validate(s, "student"), threads=args.threads, log=say)
    for rec in out["iterations"]:
        engine_s += rec["engine_s"]
        decisions += rec["decisions"]
    if bc_val <= out["best_validation"]:  # BC alone validated best: keep it
        student.policy.load_state_dict(bc_state)
        out["selected"] = "bc"
    else:
        out["selected"] = f"dagger iteration {1 + int(np.argmin([r['validation'] for r in out['iterations']]))}"
    out["seconds"] = time.perf_counter() - t0
    log["dagger"] = out
    im.save_policy(student, args.out / "student")
    if args.ppo_steps > 0:
        t0 = time.perf_counter()
        student, ft = im.finetune_ppo(student, "train", timesteps=args.ppo_steps, seed=args.seed + 2,
                                      learning_rate=args.ppo_lr, validate_every=args.ppo_val_every, value_warmup=args.ppo_value_warmup,
                                      validate=lambda s: validate(s, "student"), threads=args.threads, log=say)
        ft["seconds"] = time.perf_counter() - t0
        engine_s += ft["engine_s"]
        decisions += args.ppo_steps
        log["ppo_finetune"] = ft
        im.save_policy(student, args.out / "student_ppo")
    wall = time.perf_counter() - t_all
    log["wall_s"] = wall
    log["cpu_s"] = time.process_time()  # this process's CPU time: comparable on a loaded machine
    log["engine_s_outside_search"] = engine_s
    log["decisions_outside_search"] = decisions
    rest = wall - log["search_s"]  # the schedule search is engine runs and CMA-ES updates only
    log["env_share_outside_search"] = engine_s / rest
    log["decisions_per_s_outside_search"] = decisions / rest
    say(f"done: selected {out['selected']}, wall {wall:.1f} s (search {log['search_s']:.1f} s), "
        f"engine outside the search {engine_s:.1f} s, {decisions} decisions")
    (args.out / "train_log.json").write_text(json.dumps(log, indent=1) + "\n")
    return 0


def _finetune_only(args, im, validate, say, log, t_all) -> int:
    student = im.load_learner(args.finetune_from)
    if student.spec.window != args.window or student.spec.privileged:
        raise SystemExit(f"{args.finetune_from}: features {student.spec.to_json()}, expected --window {args.window}")
    student, ft = im.finetune_ppo(student, "train", timesteps=args.ppo_steps, seed=args.seed + 2,
                                  learning_rate=args.ppo_lr, validate_every=args.ppo_val_every, value_warmup=args.ppo_value_warmup,
                                  validate=lambda s: validate(s, "student"), threads=args.threads, log=say)
    log["ppo_finetune"] = ft
    log["wall_s"] = time.perf_counter() - t_all
    log["cpu_s"] = time.process_time()
    im.save_policy(student, args.out / "student_ppo")
    (args.out / "train_log.json").write_text(json.dumps(log, indent=1) + "\n")
    say(f"fine-tuned: best validation {ft['best_validation']:.3f}, wall {log['wall_s']:.1f} s")
    return 0


def _cached_search(args, search) -> dict:
    """The schedule search, from ``--targets-cache`` when it holds the same settings (read
    with ``allow_pickle=False``: plain arrays only)."""
    key = np.asarray([args.targets, args.phases, args.schedule_budget], dtype=np.int64)
    f = args.targets_cache
    if f is not None and f.is_file():
        with np.load(f, allow_pickle=False) as z:
            if np.array_equal(z["key"], key):
                return {**{k: z[k] for k in z.files if k != "key"}, "cached": True}
    res = search()
    if f is not None:
        f.parent.mkdir(parents=True, exist_ok=True)
        np.savez(f, key=key, **res)
    return res


if __name__ == "__main__":
    sys.exit(main())
