"""Paired evaluation of trained tuners against fixed gains on a suite (thin script).

    python agents/scripts/evaluate_paired.py ppo_fuzzy_tuner --suite test
    python agents/scripts/evaluate_paired.py RUN_DIR --constant envs/rovtune/data/optimized_gains.json

Every policy runs the same episodes (episode i: seed ``suite.base_seed + i``). Prints, for
``iae_cross_track``, mean / median / success rate of the learned tuner and of the paper's
settings (and of ``--constant`` gains), the paired per-episode difference with its 95% CI, and
the same per current-speed bin. ``--json`` writes everything to a file. The full comparison of
every baseline (optimised constants, schedules, oracle) is ``rovtune compare``.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

import rovtune
from rovtune.envs.options import resolve_suite
from rovtune.train import engine_args, evaluate_on_suite, load_policy, summarize_paired

BINS = ((0.0, 0.1), (0.1, 0.2), (0.2, 0.3), (0.3, 0.4), (0.4, 0.5), (0.5, 10.0))


def constant_metrics(suite: rovtune.Suite, n: int, gains: np.ndarray, kwargs: dict, threads) -> dict:
    """Metrics of fixed ``gains`` on episodes ``0..n-1`` of ``suite``."""
    engine = rovtune.Engine(suite, n, threads=threads, autoreset="disabled", **kwargs)
    engine.reset(seeds=np.arange(n, dtype=np.uint64) + np.uint64(suite.base_seed))
    engine.run_gains(np.tile(gains, (n, 1)))
    metrics, scenarios = engine.episode_metrics(), engine.scenarios()
    engine.close()
    return {"metrics": metrics, "scenarios": scenarios}


def _line(label: str, s: dict) -> str:
    lo, hi = s["paired_diff_ci95"]
    return (f"{label:<28} n={s['n']:4d}  learned {s['learned']['mean']:7.2f} / {s['learned']['median']:6.2f} / "
            f"{s['learned']['success_rate']:.3f}   baseline {s['paper']['mean']:7.2f} / {s['paper']['median']:6.2f} / "
            f"{s['paper']['success_rate']:.3f}   diff {s['paired_diff_mean']:+7.2f} [{lo:+.2f}, {hi:+.2f}] "
            f"({s['relative_change_pct']:+.1f}%)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model", help="rovtune train output folder, or the name of a shipped model")
    parser.add_argument("--trust-model", action="store_true",
                        help="allow a pickled SB3 model.zip (unpickling can run code)")
    parser.add_argument("--suite", default="test")
    parser.add_argument("--episodes", type=int, default=None)
    parser.add_argument("--constant", default=None, help="gains JSON ('gain_vector') to compare with too")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)

    model, norm, config = load_policy(args.model, trust=args.trust_model)
    suite = resolve_suite(args.suite)
    result = evaluate_on_suite(model, norm, config, suite, args.episodes, threads=args.threads)
    n = result["episodes"]
    kwargs = engine_args(config)
    paper = constant_metrics(suite, n, rovtune.paper_gains(), kwargs, args.threads)
    baselines = {"paper": paper["metrics"]}
    if args.constant:
        with open(args.constant) as f:
            baselines["constant"] = constant_metrics(
                suite, n, np.asarray(json.load(f)["gain_vector"], dtype=np.float64), kwargs, args.threads
            )["metrics"]
    current = paper["scenarios"]["current_speed"]
    report: dict = {"model": args.model, "suite": suite.name, "episodes": n, "vs": {}}
    print(f"{args.model} on {suite.name} ({n} episodes); iae_cross_track mean / median / success")
    for name, base in baselines.items():
        overall = summarize_paired(result["learned"], base)
        report["vs"][name] = {"all": overall, "bins": {}}
        print(_line(f"vs {name}", overall))
        for lo, hi in BINS:
            k = (current >= lo) & (current < hi)
            if k.sum() < 2:
                continue
            sub = summarize_paired({m: v[k] for m, v in result["learned"].items()},
                                   {m: v[k] for m, v in base.items()})
            report["vs"][name]["bins"][f"{lo:.1f}-{hi:.1f}"] = sub
            print(_line(f"  current {lo:.1f}-{hi:.1f} m/s", sub))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
