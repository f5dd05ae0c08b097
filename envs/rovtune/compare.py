"""``rovtune compare``: every policy on the same episodes of a suite, side by side.

Each policy is evaluated with the harness into ``OUT/<label>/`` (resumable, identical
episodes for every policy), then compared with the reference policy (``paper`` unless
``--reference`` says otherwise; it is added if missing) **paired per episode**: the
mean of the per-episode differences with its 95 % t interval, also as % of the
reference's mean. The table also gives the median, the interquartile mean, the success rate
(with its Wilson interval) and the certified fraction (the share of each episode spent with
gains the engine's stability certificate accepts, docs/stability.md), and the same comparison
per current-speed bin and per path kind.

Writes ``comparison.md`` and ``comparison.csv`` (all bins, long format),
``comparison.json``, ``comparison.png`` (paired % change with 95 % CIs) and
``iae_by_current.png`` (box plots per current-speed bin, every policy).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

import rovtune as rt
from rovtune import harness, stats
from rovtune.argtypes import output_dir
from rovtune.harness import (LEGACY_OUTPUTS, HarnessError, add_eval_arguments, bin_label, check_backend, current_bins,
                             current_key, load_suite, read_episodes)
from rovtune.outputs import (jsonable, output_lock, read_json_object, remove_folder_outputs, remove_outputs,
                             write_atomic, write_json)
from rovtune.policies import make_policy, parse_policy_list

# rovtune.plots (matplotlib) is imported only when figures are drawn.


def _with_unit(metric: str) -> str:
    """An axis label: the metric's name and its unit (``rovtune.METRIC_UNITS``) if it has one."""
    unit = rt.METRIC_UNITS.get(metric, "")
    return f"{metric} ({unit})" if unit else metric


def slug(label: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", label).strip("_.")
    return s or "policy"


def _f(v, spec=".3f") -> str:
    return "n/a" if v is None or not math.isfinite(v) else format(v, spec)


def _pm(v, spec="+.1f") -> str:
    return "n/a" if v is None or not math.isfinite(v) else format(v, spec)


#: The robust aggregates of every row (:func:`rovtune.stats.robust_paired`): interquartile mean
#: with its 95 % bootstrap interval, probability of improvement over the reference with its own.
ROBUST_KEYS = ("iqm", "iqm_lo", "iqm_hi", "poi", "poi_lo", "poi_hi")
#: Metrics where a higher value is better (the probability of improvement is then P(higher)).
HIGHER_IS_BETTER = ("success", "duration", "certified_fraction")


#: Column of the per-episode fraction of time spent with certified gains (an engine metric).
CERTIFIED = "certified_fraction"


def _bin_groups(ref: dict[str, np.ndarray]) -> tuple[str, list[tuple[str, str, np.ndarray]]]:
    """The current-speed column and the episode groups of a comparison: ``("all", "all",
    every episode)``, then ``("current_speed", LABEL, mask)`` per current-speed bin and
    ``("path_kind", KIND, mask)`` per path kind present (in ``rovtune.PATH_KINDS`` order; only
    when the columns have ``path``)."""
    ck = current_key(ref)
    edges, idx = current_bins(ref[ck])
    groups = [("all", "all", np.ones(len(idx), dtype=bool))]
    groups += [("current_speed", bin_label(edges, b), idx == b) for b in range(len(edges) - 1)]
    if "path" in ref:
        kinds = np.asarray(ref["path"]).astype(str)
        groups += [("path_kind", k, kinds == k) for k in rt.PATH_KINDS if (kinds == k).any()]
    return ck, groups


def compare_results(results: dict[str, dict[str, np.ndarray]], *, reference: str,
                    metric: str = "iae_cross_track", by_bin: bool = True) -> dict[str, Any]:
    """Statistics of every policy against ``reference``; ``results`` maps labels to the
    columns of their ``episodes.csv`` (same episodes in the same order). One row per policy
    and episode group (:func:`_bin_groups`: all episodes, each current-speed bin, each path
    kind; only all episodes when not ``by_bin``); a row's ``group`` says which kind of group
    its ``bin`` is."""
    ref = results[reference]
    for lab, cols in results.items():
        if not np.array_equal(cols["seed"], ref["seed"]):
            raise ValueError(f"policy {lab!r} ran other episodes than {reference!r}")
    ck, groups = _bin_groups(ref)
    if not by_bin:
        groups = groups[:1]
    rows = []
    for group, bname, sel in groups:
        r = ref[metric][sel]
        for lab, cols in results.items():
            x = cols[metric][sel]
            # the same episodes for mean, median and the paired columns: those where both the
            # policy's and the reference's value exist (a metric such as converge_time is NaN
            # for episodes that never converged)
            both = np.isfinite(r) & np.isfinite(x)
            d = stats.describe(x[both])
            p = stats.paired(r[both], x[both])
            n = int(sel.sum())
            k = float(np.nansum(cols["success"][sel]))
            slo, shi = stats.wilson(k, n)
            rob = stats.robust_paired(r[both], x[both], lower_is_better=metric not in HIGHER_IS_BETTER)
            if lab == reference:
                rob.update(poi=None, poi_lo=None, poi_hi=None)
            cert = stats.describe(cols[CERTIFIED][sel])["mean"] if CERTIFIED in cols else None
            rows.append({
                "group": group, "bin": bname, "policy": lab, "n": n, "n_pairs": int(both.sum()),
                "mean": d["mean"], "median": d["median"], "ref_mean": p["ref_mean"],
                "pct_vs_ref": p["pct"], "diff_mean": p["diff_mean"], "diff_lo": p["diff_lo"],
                "diff_hi": p["diff_hi"], "pct_lo": p["pct_lo"], "pct_hi": p["pct_hi"],
                "success_rate": k / n if n else math.nan, "success_lo": slo, "success_hi": shi,
                CERTIFIED: math.nan if cert is None else cert,
                **{key: (math.nan if rob[key] is None else rob[key]) for key in ROBUST_KEYS},
            })
    return {"metric": metric, "reference": reference, "current_column": ck, "bins": [b for _, b, _ in groups],
            "groups": {g: [b for gg, b, _ in groups if gg == g] for g in ("current_speed", "path_kind")},
            "rows": rows}


def markdown(cmp: dict[str, Any], suite_name: str, n: int) -> str:
    """The tables of ``comparison.md``: every policy over all episodes (mean, paired
    difference, median, interquartile mean, success rate, certified fraction), the robust
    aggregates with their intervals, and the per-bin tables (current speed, path kind)."""
    m, ref = cmp["metric"], cmp["reference"]
    allrows = [r for r in cmp["rows"] if r["bin"] == "all"]
    out = [f"### {m} on `{suite_name}` ({n} episodes), paired against `{ref}`", "",
           f"| policy | n | mean | vs {ref} | paired diff [95% CI] | median | IQM | success rate | certified |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in allrows:
        is_ref = r["policy"] == ref
        diff = f"{_pm(r['diff_mean'], '+.3f')} [{_pm(r['diff_lo'], '+.3f')}, {_pm(r['diff_hi'], '+.3f')}]"
        out.append(
            f"| {r['policy']} | {r['n_pairs']} | {_f(r['mean'])} | {'-' if is_ref else _pm(r['pct_vs_ref']) + ' %'} | "
            f"{'-' if is_ref else diff} | "
            f"{_f(r['median'])} | {_f(r['iqm'])} | {_f(100 * r['success_rate'], '.1f')} % | {_pct(r.get(CERTIFIED))} |")
    out += ["", f"IQM: interquartile mean of {m} (the mean of the middle 50 % of the episodes). certified: mean "
            "over the episodes of the fraction of the episode spent with gains the engine's stability certificate "
            "accepts (`certified_fraction`: the heading-loop test, docs/stability.md; for the whole path-following "
            "loop see `rovtune certify --suite`)."]
    if any(r["n_pairs"] != r["n"] for r in allrows):
        out += ["", f"`{m}` is missing for some episodes: n, mean, median, IQM and the paired columns of each row "
                f"use the episodes where both that policy's and `{ref}`'s value exist (the `{ref}` row: its own); "
                f"the success rate and the certified fraction use all {n}. `{ref}`'s mean over each row's episodes: "
                + ", ".join(f"{r['policy']} {_f(r['ref_mean'])}" for r in allrows if r["policy"] != ref) + "."]
    out += ["", f"Robust aggregates (rliable's, computed with scipy.stats): interquartile mean of {m} and the "
            f"probability of improvement P({m} {'>' if m in HIGHER_IS_BETTER else '<'} `{ref}`'s) of a random episode "
            f"over a random episode of `{ref}`, "
            f"each with a 95 % paired bootstrap interval ({stats.BOOTSTRAP_RESAMPLES} resamples of the episodes)", "",
            f"| policy | IQM [95% CI] | P(better than {ref}) [95% CI] |", "|---|---:|---:|"]
    for r in allrows:
        poi = ("-" if r["policy"] == ref else
               f"{_f(r['poi'], '.3f')} [{_f(r['poi_lo'], '.3f')}, {_f(r['poi_hi'], '.3f')}]")
        out.append(f"| {r['policy']} | {_f(r['iqm'])} [{_f(r['iqm_lo'])}, {_f(r['iqm_hi'])}] | {poi} |")
    groups = cmp.get("groups") or {"current_speed": [b for b in cmp["bins"] if b != "all"]}
    titles = {"current_speed": f"Per current-speed bin (`{cmp['current_column']}`, m/s)",
              "path_kind": "Per path kind"}
    for group, binnames in groups.items():
        if len(binnames) > 1:
            out += ["", *bin_table(cmp, binnames, titles[group])]
    return "\n".join(out) + "\n"


def _pct(v) -> str:
    """A fraction as a percentage with one decimal, ``n/a`` when missing."""
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:.1f} %"


def bin_table(cmp: dict[str, Any], binnames: Sequence[str], title: str) -> list[str]:
    """Markdown lines of one per-bin table of a comparison: for every policy and bin the mean,
    the paired % vs the reference [95% CI] and the success rate."""
    m, ref = cmp["metric"], cmp["reference"]
    counts = {r["bin"]: r["n"] for r in cmp["rows"]}
    out = [f"{title}: mean {m}, paired % vs `{ref}` [95% CI], success rate", "",
           "| policy | " + " | ".join(f"{b} (n={counts[b]})" for b in binnames) + " |",
           "|---|" + "---:|" * len(binnames)]
    pols = list(dict.fromkeys(r["policy"] for r in cmp["rows"]))
    by = {(r["bin"], r["policy"]): r for r in cmp["rows"]}
    for p in pols:
        cells = []
        for b in binnames:
            r = by[(b, p)]
            if p == ref:
                cells.append(f"{_f(r['mean'], '.2f')}, {_f(100 * r['success_rate'], '.0f')} %")
            else:
                cells.append(f"{_f(r['mean'], '.2f')} ({_pm(r['pct_vs_ref'])} % [{_pm(r['pct_lo'])}, "
                             f"{_pm(r['pct_hi'])}]), {_f(100 * r['success_rate'], '.0f')} %")
        out.append(f"| {p} | " + " | ".join(cells) + " |")
    return out


def to_csv(cmp: dict[str, Any]) -> str:
    keys = ["bin", "policy", "group", "n", "n_pairs", "mean", "median", "ref_mean", "pct_vs_ref", "diff_mean",
            "diff_lo", "diff_hi", "pct_lo", "pct_hi", "success_rate", "success_lo", "success_hi", CERTIFIED,
            *ROBUST_KEYS]
    lines = [",".join(keys)]
    for r in cmp["rows"]:
        cells = []
        for k in keys:
            v = r[k]
            if isinstance(v, str):
                cells.append('"' + v.replace('"', '""') + '"' if ("," in v or '"' in v) else v)
            elif isinstance(v, int):
                cells.append(str(v))
            else:
                cells.append("" if v is None or not math.isfinite(v) else repr(float(v)))
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def compare(
    suite,
    policies: Sequence[tuple[str, Any]] | str,
    out: str | os.PathLike,
    *,
    reference: str = "paper",
    metric: str = "iae_cross_track",
    batch_size: int = 256,
    threads: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    ray_num_cpus: int | None = 2,
    resume: bool = False,
    progress: bool = True,
    plots: bool = True,
    log=None,
    trust_model: bool = False,
) -> dict[str, Any]:
    """Evaluate ``policies`` (``[(label, spec or Policy)]`` or ``"P1,P2,LABEL=SPEC"``) and
    write the comparison; returns the comparison record (with ``markdown``)."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    suite = load_suite(suite)
    if metric not in rt.METRIC_NAMES:
        raise HarnessError(f"unknown metric {metric!r}; metrics: {', '.join(rt.METRIC_NAMES)}")
    pols = parse_policy_list(policies) if isinstance(policies, str) else list(policies)
    labels = [lab for lab, _ in pols]
    if reference not in labels:
        if reference != "paper":
            raise HarnessError(f"reference policy {reference!r} is not among --policies ({', '.join(labels)})")
        log("compare: adding 'paper' as the reference of the paired comparison")
        pols = [("paper", "paper")] + pols
    # fail on bad specs before running anything
    built = [(lab, make_policy(spec, trust=True) if trust_model else make_policy(spec)) for lab, spec in pols]
    slugs = [slug(lab) for lab, _ in built]
    if len(set(slugs)) != len(slugs):
        raise HarnessError(f"policy labels collide as folder names: {slugs}")
    check_backend(backend, ray_address)
    with output_lock(out):
        return _compare_locked(suite, built, slugs, Path(out), reference=reference, metric=metric,
                               batch_size=batch_size, threads=threads, backend=backend, ray_address=ray_address,
                               ray_num_cpus=ray_num_cpus, resume=resume, progress=progress, plots=plots, log=log)


#: The manifest of a compare folder: the files and policy folders the last run wrote.
MANIFEST = "manifest.json"


def _clean_previous(outdir: Path, slugs: Sequence[str], plots: bool, resume: bool) -> list[str]:
    """Remove what the previous compare run in ``outdir`` wrote and this one will not rewrite:
    its comparison files (without ``--resume``: every file of its manifest) and the policy
    folders of policies no longer compared (the files their ``run.json`` lists). Returns
    this run's planned outputs."""
    planned = ["comparison.md", "comparison.csv", "comparison.json"]
    if plots:
        planned += ["comparison.png", "iae_by_current.png"]
    try:
        old = read_json_object(outdir / MANIFEST) or {}
    except (OSError, ValueError):
        old = {}
    old_files = old.get("outputs") if isinstance(old.get("outputs"), list) else []
    old_folders = old.get("policies") if isinstance(old.get("policies"), list) else []
    remove_outputs(outdir, old_files, keep=planned if resume else ())
    for folder in old_folders:
        if not isinstance(folder, str) or folder in slugs or folder != slug(folder):
            continue  # still compared, or not a folder name this command makes
        sub = outdir / folder
        if not sub.is_dir():
            continue
        try:
            rec = read_json_object(sub / "run.json") or {}
        except (OSError, ValueError):
            rec = {}
        listed = rec.get("outputs") if isinstance(rec.get("outputs"), list) else list(LEGACY_OUTPUTS)
        remove_folder_outputs(sub, [*listed, "run.json"])  # and the folder, if nothing else is in it
    return planned


def _compare_locked(suite, built, slugs, outdir: Path, *, reference, metric, batch_size, threads, backend,
                    ray_address, ray_num_cpus, resume, progress, plots, log) -> dict[str, Any]:
    from rovtune import plots as P

    planned = _clean_previous(outdir, slugs, plots, resume)
    write_json(outdir / MANIFEST, {"command": "compare", "outputs": [MANIFEST, *planned], "policies": list(slugs)})
    results, timing = {}, {}
    for (lab, pol), sl in zip(built, slugs):
        t0 = time.perf_counter()
        harness.evaluate(suite, pol, outdir / sl, batch_size=batch_size, threads=threads, backend=backend,
                         ray_address=ray_address, ray_num_cpus=ray_num_cpus, resume=resume, progress=progress,
                         plots=plots, label=lab,
                         log=log)
        timing[lab] = time.perf_counter() - t0
        results[lab] = read_episodes(outdir / sl / "episodes.csv")
    cmp = compare_results(results, reference=reference, metric=metric)
    cmp["suite"] = suite.name
    cmp["episodes"] = suite.episodes
    cmp["policies"] = {lab: pol.describe() for lab, pol in built}
    cmp["wall_time_s"] = timing
    md = markdown(cmp, suite.name, suite.episodes)
    write_atomic(outdir / "comparison.md", md)
    write_atomic(outdir / "comparison.csv", to_csv(cmp))
    write_json(outdir / "comparison.json", jsonable(cmp))
    if plots:
        allrows = [r for r in cmp["rows"] if r["bin"] == "all" and r["policy"] != reference]
        P.compare_bars([r["policy"] for r in allrows], [r["pct_vs_ref"] for r in allrows],
                       [r["pct_lo"] for r in allrows], [r["pct_hi"] for r in allrows], outdir / "comparison.png",
                       title=f"{metric} on {suite.name}: paired change vs {reference} (95 % CI)",
                       xlabel=f"mean {metric} vs {reference} (%)")
        ck = cmp["current_column"]
        edges, idx = harness.current_bins(results[reference][ck])
        groups = {lab: [cols[metric][idx == b] for b in range(len(edges) - 1)] for lab, cols in results.items()}
        P.box_by_bin(groups, [harness.bin_label(edges, b) for b in range(len(edges) - 1)],
                     outdir / "iae_by_current.png", xlabel="mean current speed bin (m/s)",
                     ylabel=_with_unit(metric), title=f"{metric} per current-speed bin, {suite.name}")
    cmp["markdown"] = md
    return cmp


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "compare", help="evaluate several policies on the same episodes and compare them paired",
        description=__doc__ + "\nPolicy specs: see `rovtune evaluate --help`.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--suite", required=True, help="built-in suite name (paper, train, test, stress) or TOML file")
    p.add_argument("--policies", required=True, metavar="P1,P2,...",
                   help="comma-separated policy specs, each optionally LABEL=SPEC, e.g. "
                        "'paper,pid,tuned=optimized:results/tune/gains.json,oracle'")
    p.add_argument("--out", required=True, type=output_dir, metavar="DIR", help="output folder")
    p.add_argument("--reference", default="paper", help="label of the reference policy (default paper)")
    p.add_argument("--metric", default="iae_cross_track", help="metric of the table (default iae_cross_track)")
    add_eval_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    suite = load_suite(args.suite, args.episodes)
    cmp = compare(suite, args.policies, args.out, reference=args.reference, metric=args.metric,
                  batch_size=args.batch_size, threads=args.threads, backend=args.backend,
                  ray_address=args.ray_address, ray_num_cpus=args.ray_num_cpus, resume=args.resume,
                  progress=not args.no_progress,
                  plots=not args.no_plots, trust_model=args.trust_model)
    print(cmp["markdown"])
    print(f"wrote {Path(args.out) / 'comparison.md'}, comparison.csv, comparison.png")
    return 0
