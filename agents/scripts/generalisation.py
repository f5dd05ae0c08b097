"""Generalisation tables of the shipped tuners: every model in ``rovtune/data/models`` against
the paper's settings, its best offline constant, the per-episode oracle constant and the
clairvoyant oracle schedule, on ``test``, on ``stress`` and on a BlueROV2 Heavy suite, over all
episodes, per current-speed bin and per path kind, with paired 95 % CIs and the interquartile mean.

    python agents/scripts/generalisation.py --out results/generalisation
    python agents/scripts/generalisation.py --out /tmp/generalisation --quick   # a smoke test

Per suite ``S`` (everything through rovtune's own API; nothing is computed twice):

1. ``rovtune.compare.compare`` of ``paper``, the best offline constants, ``oracle`` (and
   ``oracle-ext`` when a tuner retunes the guidance gains) and every tuner on ``--episodes``
   episodes, paired against ``paper``: ``OUT/S/compare/`` (``comparison.md`` with its
   per-current-speed and per-path-kind tables, ``comparison.csv``, figures).
2. The same episodes paired against each tuner's best constant and against its oracle
   (``rovtune.compare.compare_results`` with another ``reference``).
3. ``oracle-schedule`` (``oracle-schedule-ext``) evaluated with ``rovtune.harness.evaluate``
   on the first ``--schedule-episodes`` episodes only (by far the costliest policy);
   episode ``i`` has the seed ``base_seed + i`` whatever the episode count, so the other
   policies' rows of those episodes are the first rows of step 1 and the ceiling table pairs
   them exactly: ``OUT/S/schedule/``.

The best offline constant of a tuner is the constant of the same knobs found offline with
``rovtune tune`` (CMA-ES on ``train``, docs/harness.md "Shipped data"): ``optimized`` (the shipped
``K, lambda, Ge, Gu`` constant) for a 4-gain tuner; for an extended tuner (``action_mode =
extended``, also ``k_N``, ``psi_l``) the constant shipped in its model folder
(``*constant_gains.json``), if any. Every shipped constant and tuner was made for REMUS-100 on
the ``train`` ranges. ``bluerov2`` is the ``test`` suite with the ``bluerov2_heavy`` vehicle,
commanded speeds and currents scaled to its top speed of 0.73 m/s (``OUT/suites/bluerov2.toml``)
and seeds of its own; there the tuners run as they are (a tuner that loses is shown losing) and
their best constant is the vehicle's own: ``rovtune tune --method cma`` (``--extended`` for the
extended family) on ``bluerov2-train`` (the ``train`` ranges with the same overrides, seeds of
its own, ``OUT/suites/bluerov2-train.toml``), ``--tune-episodes`` episodes and ``--tune-budget``
simulations (``OUT/bluerov2/tune/``); the shipped constants stay in the table beside them.

Writes ``OUT/generalisation.md`` (the tables), ``OUT/generalisation.json`` (the comparison
records), ``OUT/vs_paper.png`` (paired % change vs paper per suite, 95 % CIs) and
``OUT/per_bin.png`` (each tuner's paired % change vs paper per current-speed bin and path kind).
Every evaluation folder is resumable (``--resume``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import rovtune as rt
from rovtune import compare as C
from rovtune import harness, zoo
from rovtune.argtypes import positive_int
from rovtune.outputs import jsonable, write_atomic, write_json
from rovtune.policies import make_policy

SUITES = ("test", "stress", "bluerov2")
#: Overrides of ``test`` that make the BlueROV2 Heavy suite (speeds within its 0.73 m/s top speed,
#: currents below its speed, seeds disjoint from every shipped suite's).
BLUEROV2 = {
    "name": "bluerov2", "vehicle": "bluerov2_heavy", "base_seed": 30000000,
    "description": "test ranges with the BlueROV2 Heavy: speeds 0.3-0.7 m/s, currents 0-0.25 m/s",
    "speed.u_cmd": [0.3, 0.7], "speed.u_cmd_after": [0.3, 0.7],
    "current.speed": [0.0, 0.25], "current.max_speed": 0.4,
}
#: The BlueROV2 tuning suite of the vehicle's own best constants: ``train`` ranges with the
#: overrides above and seeds of its own (disjoint from ``bluerov2``'s).
BLUEROV2_TRAIN = {**BLUEROV2, "name": "bluerov2-train", "base_seed": 31000000,
                  "description": "train ranges with the BlueROV2 Heavy (tuning seeds)"}
#: Defaults sized for at most 15 minutes on one core (measured: docs/harness.md, "Generalisation tables").
EPISODES, SCHEDULE_EPISODES, ORACLE_BUDGET = 500, 100, 100
#: ``rovtune tune`` of the BlueROV2 constants: CMA-ES (population 8) on this many tuning episodes,
#: the paper's settings plus 24 generations.
TUNE_EPISODES, TUNE_BUDGET = 64, 64 * (1 + 8 * 24)
QUICK = {"episodes": 6, "schedule_episodes": 2, "oracle_budget": 9, "schedule_budget": 17, "tune_episodes": 2,
         "tune_budget": 2 * (1 + 8 * 2)}
METRIC = "iae_cross_track"


# --------------------------------------------------------------------------- setup


def make_suite(name: str, episodes: int, out: Path):
    """Suite ``name`` with ``episodes`` episodes; ``bluerov2`` (``test`` with :data:`BLUEROV2`)
    and ``bluerov2-train`` (``train`` with :data:`BLUEROV2_TRAIN`) are written to ``OUT/suites``
    and loaded from there."""
    if name in ("bluerov2", "bluerov2-train"):
        base, ov = ("test", BLUEROV2) if name == "bluerov2" else ("train", BLUEROV2_TRAIN)
        path = out / "suites" / f"{name}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, rt.Suite.builtin(base).with_overrides(ov).to_toml())
        suite = rt.Suite.load(str(path))
    else:
        suite = rt.Suite.builtin(name)
    return suite.with_overrides({"episodes": int(episodes)})


def vehicle_constants(out: Path, args, fams: dict, log) -> dict[str, tuple[str, str]]:
    """The best offline constants of the BlueROV2 Heavy, made as the shipped ones were made for
    REMUS-100 (``rovtune tune --method cma``, on ``bluerov2-train``; ``--extended`` for the
    extended family): family -> ``(label, spec)``."""
    from rovtune import tune

    train = make_suite("bluerov2-train", args.tune_episodes, out)
    made = {}
    for key in fams:
        d = out / "bluerov2" / "tune" / ("cma-ext" if key == "ext" else "cma")
        tune.tune(method="cma", suite=train, budget=args.tune_budget, out=d, episodes=args.tune_episodes, validate=0,
                  extended=key == "ext", threads=args.threads, quiet=True)
        made[key] = ("optimized-ext-bluerov2" if key == "ext" else "optimized-bluerov2", f"optimized:{d / 'gains.json'}")
        log(f"generalisation: BlueROV2 constant {made[key][0]}: {d / 'gains.json'}")
    return made


def families(oracle_budget: int, schedule_phases: int, schedule_budget: int | None) -> dict[str, dict]:
    """The shipped tuners and their references, grouped by the knobs they retune: ``"4"`` (K,
    lambda, Ge, Gu) and ``"ext"`` (also k_N, psi_l; ``action_mode = extended``). Each family:
    ``tuners`` (label -> loaded policy), ``constant`` ``(label, spec)`` or ``None``, ``oracle``
    and ``schedule`` ``(label, spec)``. Families without a tuner are left out."""
    sched = f":{schedule_phases}" + (f":{schedule_budget}" if schedule_budget else "")
    fam = {
        "4": {"tuners": {}, "constant": ("optimized", "optimized"),
              "oracle": ("oracle", f"oracle:{oracle_budget}"),
              "schedule": ("oracle-schedule", f"oracle-schedule{sched}")},
        "ext": {"tuners": {}, "constant": None,
                "oracle": ("oracle-ext", f"oracle-ext:{oracle_budget}"),
                "schedule": ("oracle-schedule-ext", f"oracle-schedule-ext{sched}")},
    }
    for name in zoo.model_names():
        policy = make_policy(f"sb3:{name}")
        extended = policy.engine_kwargs().get("action_mode") == "extended"
        f = fam["ext" if extended else "4"]
        f["tuners"][name] = policy
        own = sorted(zoo.model_path(name).glob("*constant_gains.json"))
        if extended and own and f["constant"] is None:
            f["constant"] = ("optimized-ext", f"optimized:{own[0]}")
    return {k: v for k, v in fam.items() if v["tuners"]}


def main_policies(fams: dict[str, dict]) -> list[tuple[str, Any]]:
    """The policies of the main comparison (``(label, spec or policy)``), paper first, tuners last."""
    out: list[tuple[str, Any]] = [("paper", "paper")]
    out += [f["constant"] for f in fams.values() if f["constant"]]
    out += [f["oracle"] for f in fams.values()]
    out += [(lab, pol) for f in fams.values() for lab, pol in f["tuners"].items()]
    return out


# --------------------------------------------------------------------------- tables


def head(cols: dict[str, np.ndarray], m: int) -> dict[str, np.ndarray]:
    """The first ``m`` rows of the columns of an ``episodes.csv``."""
    return {k: v[:m] for k, v in cols.items()}


def row(cmp: dict[str, Any], policy: str, bin_: str = "all") -> dict[str, Any]:
    return next(r for r in cmp["rows"] if r["policy"] == policy and r["bin"] == bin_)


def _f(v, spec=".2f") -> str:
    return "n/a" if v is None or not math.isfinite(v) else format(v, spec)


def _ci(r: dict[str, Any]) -> str:
    """``+x.x % [lo, hi]``: a row's paired % change against its reference."""
    return f"{_f(r['pct_vs_ref'], '+.1f')} % [{_f(r['pct_lo'], '+.1f')}, {_f(r['pct_hi'], '+.1f')}]"


def gap_closed(tuner: dict[str, Any], oracle: dict[str, Any]) -> float:
    """Share of the paper-to-oracle gap a tuner closes: its paired mean difference to paper over
    the oracle's (both rows paired against paper on the same episodes)."""
    d = oracle["diff_mean"]
    return tuner["diff_mean"] / d if d and math.isfinite(d) and d != 0 else math.nan


def suite_tables(name: str, n: int, m: int, fams: dict, main: dict, vs: dict, ceiling: dict) -> list[str]:
    """The markdown of one suite: overall table, ceiling table and the tuners' per-bin tables."""
    out = [f"## `{name}`", "",
           f"{n} episodes, mean {METRIC} (m s); every column pairs the same episodes. IQM: interquartile "
           "mean; certified: mean fraction of the episode spent with gains the engine's stability "
           "certificate accepts (docs/stability.md); gap closed: the tuner's paired mean change vs paper "
           "over the oracle's. Best constant of "
           + ", ".join(f"`{t}`: `{f['constant'][0]}`" for f in fams.values() if f["constant"] for t in f["tuners"])
           + ".", "",
           "| policy | mean | median | IQM | vs paper [95% CI] | vs best constant [95% CI] | "
           "vs oracle [95% CI] | gap closed | success | certified |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    tuner_fam = {t: f for f in fams.values() for t in f["tuners"]}
    for r in (r for r in main["rows"] if r["bin"] == "all"):
        lab = r["policy"]
        f = tuner_fam.get(lab)
        vs_const = _ci(row(vs[f["constant"][0]], lab)) if f and f["constant"] else "-"
        vs_orc = _ci(row(vs[f["oracle"][0]], lab)) if f else "-"
        gap = f"{_f(100 * gap_closed(r, row(main, f['oracle'][0])), '.0f')} %" if f else "-"
        out.append(f"| {lab} | {_f(r['mean'])} | {_f(r['median'])} | {_f(r['iqm'])} | "
                   f"{'-' if lab == 'paper' else _ci(r)} | {vs_const} | {vs_orc} | {gap} | "
                   f"{_f(100 * r['success_rate'], '.1f')} % | {_f(100 * r[C.CERTIFIED], '.1f')} % |")
    scheds = [f["schedule"][0] for f in fams.values()]
    out += ["", f"Ceiling: the first {m} episodes, with the oracle schedule (fewer episodes: it is by far the "
            "costliest row); the other policies' rows of those episodes are those of the table above.", "",
            "| policy | mean | IQM | vs paper [95% CI] | " + " | ".join(f"vs {sl} [95% CI]" for sl in scheds)
            + " | success | certified |",
            "|---|---:|---:|---:|" + "---:|" * len(scheds) + "---:|---:|"]
    for r in (r for r in ceiling["paper"]["rows"] if r["bin"] == "all"):
        lab = r["policy"]
        vs_s = " | ".join("-" if lab == sl else _ci(row(ceiling[sl], lab)) for sl in scheds)
        out.append(f"| {lab} | {_f(r['mean'])} | {_f(r['iqm'])} | {'-' if lab == 'paper' else _ci(r)} | {vs_s} | "
                   f"{_f(100 * r['success_rate'], '.1f')} % | {_f(100 * r[C.CERTIFIED], '.1f')} % |")
    for group, title in (("current_speed", f"per current-speed bin (`{main['current_column']}`, m/s)"),
                         ("path_kind", "per path kind")):
        bins = main["groups"][group]
        if len(bins) > 1:
            out += ["", *C.bin_table(main, bins, f"`{name}`, {title}")]
    return out + [""]


# --------------------------------------------------------------------------- figures


def figures(out: Path, records: dict[str, dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    suites = list(records)
    labels = [r["policy"] for r in records[suites[0]]["main"]["rows"] if r["bin"] == "all" and r["policy"] != "paper"]
    fig, ax = plt.subplots(figsize=(8, 0.5 * len(labels) * len(suites) + 1.5))
    h = 0.8 / len(suites)
    y = np.arange(len(labels))[::-1]
    for k, s in enumerate(suites):
        rows = [row(records[s]["main"], lab) for lab in labels]
        pct = np.array([r["pct_vs_ref"] for r in rows], float)
        err = np.abs(np.array([[r["pct_lo"] for r in rows], [r["pct_hi"] for r in rows]], float) - pct)
        ax.barh(y + (len(suites) / 2 - k - 0.5) * h, np.nan_to_num(pct), h, xerr=np.nan_to_num(err),
                label=f"{s} (n={records[s]['episodes']})", capsize=2, alpha=0.8)
    ax.axvline(0, color="k", linewidth=0.8)
    ax.set_yticks(y)
    ax.set_yticklabels(labels)
    ax.set_xlabel(f"mean {METRIC} vs paper, paired (%, 95 % CI)")
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "vs_paper.png", dpi=120)
    plt.close(fig)

    tuners = records[suites[0]]["tuners"]
    fig, axes = plt.subplots(len(suites), 2, figsize=(11, 3.0 * len(suites)), squeeze=False)
    for i, s in enumerate(suites):
        main = records[s]["main"]
        for j, group in enumerate(("current_speed", "path_kind")):
            ax = axes[i][j]
            bins = main["groups"][group]
            x = np.arange(len(bins))
            for k, t in enumerate(tuners):
                rows = [row(main, t, b) for b in bins]
                pct = np.array([r["pct_vs_ref"] for r in rows], float)
                err = np.abs(np.array([[r["pct_lo"] for r in rows], [r["pct_hi"] for r in rows]], float) - pct)
                ax.errorbar(x + 0.1 * (k - (len(tuners) - 1) / 2), pct, yerr=np.nan_to_num(err), fmt="o", capsize=3,
                            label=t)
            ax.axhline(0, color="k", linewidth=0.8)
            ax.set_xticks(x)
            ax.set_xticklabels(bins, fontsize=8)
            ax.set_title(f"{s}: {'current speed (m/s)' if group == 'current_speed' else 'path kind'}", fontsize=9)
            ax.set_ylabel("% vs paper")
            ax.grid(True, alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "per_bin.png", dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------- run


def run_suite(name: str, out: Path, args, fams: dict, log) -> dict[str, Any]:
    suite = make_suite(name, args.episodes, out)
    m = min(args.schedule_episodes, args.episodes)
    base = out / name
    kw = dict(threads=args.threads, progress=not args.no_progress, resume=args.resume)
    t0 = time.perf_counter()
    policies = main_policies(fams)
    if name == "bluerov2":  # the vehicle's own constants beside the shipped REMUS-100 ones, and the tuners' baseline
        own = vehicle_constants(out, args, fams, log)
        k = 1 + sum(1 for f in fams.values() if f["constant"])
        policies[k:k] = list(own.values())
        fams = {key: dict(f, constant=own[key]) for key, f in fams.items()}
    main = C.compare(suite, policies, base / "compare", reference="paper", metric=METRIC,
                     plots=not args.no_plots, log=log, **kw)
    results = {lab: harness.read_episodes(base / "compare" / C.slug(lab) / "episodes.csv")
               for lab in main["policies"]}
    # each tuner against its own family's best constant and oracle, over all episodes
    vs = {}
    for f in fams.values():
        for ref in [f["oracle"][0]] + ([f["constant"][0]] if f["constant"] else []):
            vs[ref] = C.compare_results({ref: results[ref], **{t: results[t] for t in f["tuners"]}}, reference=ref,
                                        metric=METRIC, by_bin=False)
    t1 = time.perf_counter()
    ceil_results = {lab: head(cols, m) for lab, cols in results.items()}
    short = suite.with_overrides({"episodes": m})
    for f in fams.values():
        lab, spec = f["schedule"]
        d = base / "schedule" / C.slug(lab)
        harness.evaluate(short, spec, d, label=lab, plots=False, log=log, **kw)
        ceil_results[lab] = harness.read_episodes(d / "episodes.csv")
    ceiling = {ref: C.compare_results(ceil_results, reference=ref, metric=METRIC, by_bin=False)
               for ref in ["paper", *(f["schedule"][0] for f in fams.values())]}
    t2 = time.perf_counter()
    log(f"generalisation: {name}: compare {t1 - t0:.1f} s, oracle schedule on {m} episodes {t2 - t1:.1f} s")
    return {"suite": suite.name, "episodes": suite.episodes, "schedule_episodes": m, "families": fams,
            "tuners": [t for f in fams.values() for t in f["tuners"]], "main": main, "vs": vs, "ceiling": ceiling,
            "wall_time_s": {"compare": t1 - t0, "oracle_schedule": t2 - t1}}


def _record_json(rec: dict[str, Any]) -> dict[str, Any]:
    """A suite's record for ``generalisation.json``: the comparison records, the families by
    label and spec (not the loaded policies), no markdown."""
    out = {k: v for k, v in rec.items() if k not in ("main", "families")}
    out["main"] = {k: v for k, v in rec["main"].items() if k != "markdown"}
    out["families"] = {key: {"tuners": list(f["tuners"]), "constant": f["constant"], "oracle": f["oracle"],
                             "schedule": f["schedule"]} for key, f in rec["families"].items()}
    return out


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--suites", default=",".join(SUITES), help=f"comma-separated subset of {', '.join(SUITES)}")
    for flag, default, what in (
            ("--episodes", EPISODES, "episodes per suite"),
            ("--schedule-episodes", SCHEDULE_EPISODES, "episodes of the oracle-schedule ceiling table"),
            ("--oracle-budget", ORACLE_BUDGET, "oracle simulations per episode"),
            ("--schedule-phases", 10, "oracle-schedule phases"),
            ("--tune-episodes", TUNE_EPISODES, "tuning episodes of the BlueROV2 constants"),
            ("--tune-budget", TUNE_BUDGET, "simulations of each BlueROV2 constant's tuning"),
            ("--threads", 1, "engine threads")):
        p.add_argument(flag, type=positive_int, default=default, help=f"{what} (default {default})")
    p.add_argument("--schedule-budget", type=positive_int, default=None,
                   help="oracle-schedule simulations per episode (default: the policy's own, 801)")
    p.add_argument("--quick", action="store_true",
                   help=f"tiny budgets for a smoke test ({', '.join(f'{k}={v}' for k, v in QUICK.items())})")
    p.add_argument("--resume", action="store_true", help="keep the finished episodes of an earlier run in --out")
    p.add_argument("--no-plots", action="store_true", help="no figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    if args.quick:
        for k, v in QUICK.items():
            setattr(args, k, v)
    bad = [s for s in args.suites.split(",") if s not in SUITES]
    if bad:
        p.error(f"unknown suite(s) {', '.join(bad)}; choose from {', '.join(SUITES)}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = (lambda msg: None) if args.no_progress else (lambda msg: print(msg, file=sys.stderr))
    fams = families(args.oracle_budget, args.schedule_phases, args.schedule_budget)
    if not fams:
        print("generalisation: no shipped tuner (rovtune/data/models is empty)", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    records = {s: run_suite(s, out, args, fams, log) for s in args.suites.split(",")}
    md = ["# Generalisation of the shipped tuners", "",
          f"Made by `python agents/scripts/generalisation.py {' '.join(sys.argv[1:] if argv is None else argv)}` "
          f"({time.perf_counter() - t0:.0f} s). Tuners: "
          + "; ".join(f"`{t}` ({'K, lambda, Ge, Gu' if k == '4' else 'also k_N, psi_l'}; oracle `{f['oracle'][1]}`, "
                      f"ceiling `{f['schedule'][1]}`)"
                      for k, f in fams.items() for t in f["tuners"]) + ".", ""]
    for s, rec in records.items():
        md += suite_tables(s, rec["episodes"], rec["schedule_episodes"], rec["families"], rec["main"], rec["vs"],
                           rec["ceiling"])
    write_atomic(out / "generalisation.md", "\n".join(md))
    write_json(out / "generalisation.json", jsonable({s: _record_json(rec) for s, rec in records.items()}))
    if not args.no_plots:
        figures(out, records)
    print("\n".join(md))
    print(f"wrote {out / 'generalisation.md'}, generalisation.json" + ("" if args.no_plots else ", vs_paper.png, "
                                                                         "per_bin.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
