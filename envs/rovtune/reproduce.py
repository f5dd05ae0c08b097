"""``rovtune reproduce``: the paper scenario (docs/model.md section 7) with the PID and the hybrid
fuzzy P+ID, as in the paper's figures 2-5.

Both runs are :func:`rovtune.trace_episode` of the built-in ``paper`` suite, seed 0, with
the paper's gains (:func:`rovtune.paper_gains`). Writes ``DIR/metrics.json``
(``{"pid": {...}, "fuzzy": {...}}``, docs/model.md section 8 names first, then the extras; a
``converge_time`` of NaN, never converged, is ``null``), the four figures
``fig2_trajectory.png`` ... ``fig5_velocity.png`` (solid: fuzzy P+ID, dotted: PID) and
prints a table."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np

import rovtune as rt
from rovtune.argtypes import output_dir
from rovtune.outputs import output_lock, remove_previous_run, write_json

# rovtune.plots (matplotlib) is imported only when figures are drawn.

#: Metric names of docs/model.md section 8 (the order of the table).
SPEC_METRICS = ("iae_cross_track", "rms_cross_track", "max_cross_track", "iae_along_track",
                "rms_heading_error", "rudder_effort", "rudder_variation", "saturation_fraction",
                "converge_time", "success")
_BOOL = ("success", "diverged")


def json_metrics(metrics: dict) -> dict:
    """Trace metrics as JSON values: docs/model.md section 8 names first, NaN as ``None``, flags as bool."""
    keys = [k for k in SPEC_METRICS if k in metrics] + [k for k in metrics if k not in SPEC_METRICS]
    out = {}
    for k in keys:
        v = float(metrics[k])
        if k in _BOOL and math.isfinite(v):
            out[k] = bool(v)
        else:
            out[k] = v if math.isfinite(v) else None
    return out


def run_paper(controllers=("pid", "fuzzy")) -> dict:
    """``{controller: trace}`` of the paper scenario."""
    suite = rt.Suite.builtin("paper")
    return {c: rt.trace_episode(suite, 0, rt.paper_gains(), controller=c) for c in controllers}


def paper_path(n: int = 720):
    """Points of the paper scenario's path, from the engine."""
    eng = rt.Engine(rt.Suite.builtin("paper"), 1, autoreset="disabled")
    try:
        eng.reset(np.asarray([0], dtype=np.uint64))
        return eng.path_points(0, n)
    finally:
        eng.close()


def table(results: dict) -> str:
    """A markdown table of the metrics of each controller (rows: metrics)."""
    ctrls = list(results)
    names = {"pid": "PID", "fuzzy": "fuzzy P+ID"}
    keys = list(next(iter(results.values())))
    lines = ["| metric | unit | " + " | ".join(names.get(c, c) for c in ctrls) + " |",
             "|---|---|" + "---:|" * len(ctrls)]
    for k in keys:
        cells = []
        for c in ctrls:
            v = results[c][k]
            cells.append("never" if v is None else (str(v).lower() if isinstance(v, bool) else f"{v:.4g}"))
        lines.append(f"| {k} | {rt.METRIC_UNITS.get(k, '')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: The figures :func:`rovtune.plots.paper_figures` writes.
FIGURES = ("fig2_trajectory.png", "fig3_position_error.png", "fig4_heading.png", "fig5_velocity.png")
#: The manifest of a reproduce folder (the files the last run wrote; the next run removes them).
MANIFEST = "manifest.json"


def reproduce(out: str | os.PathLike, *, plots: bool = True) -> dict:
    """Run both controllers, write metrics and figures to ``out``; return the metrics. The
    folder is locked for the run; the files of the previous run's manifest are removed first
    (no stale figures beside new metrics with ``plots=False``)."""
    with output_lock(out) as outdir:
        remove_previous_run(outdir, MANIFEST, legacy_marker="metrics.json", legacy_outputs=FIGURES)
        planned = [MANIFEST, "metrics.json", *(FIGURES if plots else ())]
        write_json(outdir / MANIFEST, {"command": "reproduce", "outputs": planned})
        traces = run_paper()
        results = {c: json_metrics(tr["metrics"]) for c, tr in traces.items()}
        write_json(outdir / "metrics.json", results)
        if plots:
            from rovtune import plots as P

            tr = {c: {k: np.asarray(v) for k, v in t.items() if k != "metrics"} for c, t in traces.items()}
            P.paper_figures(tr, paper_path(), outdir)
    return results


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "reproduce",
        help="the paper scenario (docs/model.md section 7): PID vs hybrid fuzzy P+ID, metrics and figs 2-5",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", required=True, type=output_dir, metavar="DIR", help="output folder (created if missing)")
    p.add_argument("--no-plots", action="store_true", help="write metrics.json only")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    results = reproduce(args.out, plots=not args.no_plots)
    print("Paper scenario (docs/model.md section 7): REMUS-100, circle R = 24 m, u_cmd = 1.5 m/s, 100 s")
    print(table(results))
    fz, pid = results["fuzzy"]["iae_cross_track"], results["pid"]["iae_cross_track"]
    print(f"\ncross-track IAE: fuzzy P+ID {fz:.4g} m s vs PID {pid:.4g} m s "
          f"({100 * (fz - pid) / pid:+.1f} %)")
    print(f"wrote {Path(args.out) / 'metrics.json'}" + ("" if args.no_plots else " and fig2-fig5 PNGs"))
    return 0
