"""``rovtune certify``: the loop certificate (docs/stability.md, "The loop certificate") of
fixed gains or a gain schedule over a grid of operating points.

For every policy and every point of the grid (commanded speed x path radius, ``line`` for a
straight line), :func:`rovtune.loop_verdict` asks whether every trajectory of the sampled
path-following loop (guidance, cross-track kinematics, vehicle, the heading controller with
its fuzzy P term and the rudder limit) from the start box stays bounded and keeps
``|l_n| <= --settle-bound`` from ``--settle-time`` on, under the paper's sway force and yaw
moment at scale ``--paper-force`` (0: none), and whether the engine's own nonlinear plant
settles from the box's corners and centre. The certificate holds at the points checked, not
between them; it does not cover ocean currents or the random force.

On the grid, policies are ``paper``, ``pid``, ``optimized[:PATH.json]`` (``rovtune tune``
output) and schedules (``schedule[:TABLE]``, ``schedule:FILE.py:FUNC``), certified with the
gains they give at each commanded speed with no current. Online policies (``sb3:``,
``oracle``, ``policy:``) choose their gains from the state, so they have no gain vector to
certify on a grid; ``--suite`` certifies the decisions any policy takes instead:

Prints one table per policy (rows: radius, columns: speed) with one code per point:

* ``C`` certified;
* ``S`` bounded, but the proven bound after the settling time exceeds ``--settle-bound``;
* ``U`` unbounded: no proof found (the reached sets grew too wide);
* ``R`` refuted: the model's own trajectory from a start of the box breaks the bound;
* ``E`` refuted by the engine: the engine's nonlinear plant breaks it (the model missed it);
* ``N`` no steady turn of that radius within the rudder limit.

With ``--out DIR``: ``certify.json`` (every verdict with the gains it was asked for, the
envelope, and provenance: the policy's content digests, the vehicle TOML's digest, the
engine build) and ``certify.png`` (the maps side by side).

With ``--suite NAME|FILE``: each policy runs episodes ``0..--episodes-1`` of the suite one
decision interval at a time; every decision of a running env is recorded (gains in use,
commanded speed, the path curvature at the virtual target, the episode's paper-force scale)
and ``--decisions`` of them, drawn uniformly with ``--seed``, are certified at that frozen
operating point. One line per policy: the share of the sampled decisions with loop-certified
gains and, on the same decisions, with the engine's own flag (the heading-loop certificate
behind ``info["certified"]``), each with its 95 % Wilson interval, and the verdicts (the
grid's options ``--vehicle``, ``--speeds``, ``--radii``, ``--paper-force`` and
``--control-period`` are refused there, as ``--episodes``, ``--decisions`` and ``--seed`` are
without ``--suite``); with
``--out``, ``certify.json`` (every sampled decision and its verdict, content digests of the
suite and the policies) and ``certify.png`` (both shares per policy as bars). A certificate takes tens of ms;
the points run on ``--threads`` threads and the verdicts do not depend on that number.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from rovtune.argtypes import non_negative_float, output_dir, positive_float, positive_int
from rovtune.policies import CallableSchedule, FixedGains, ScheduleTable, make_policy, parse_policy_list

#: Verdict code of each verdict of :func:`rovtune.loop_verdict`.
CODES = {"certified": "C", "not_settled": "S", "unbounded": "U", "refuted": "R", "refuted_by_engine": "E",
         "no_equilibrium": "N"}
#: What each code means (the legend of tables and figures).
MEANINGS = {"C": "certified", "S": "bounded, bound above the settling bound", "U": "unbounded (no proof)",
            "R": "refuted by the model", "E": "refuted by the engine", "N": "no steady turn"}
#: Default grid: the suites' speed range and path radii (a line, the suites' 10-40 m circles,
#: the paper's 24 m).
DEFAULT_SPEEDS = (1.0, 1.25, 1.5, 1.75, 2.0)
DEFAULT_RADII: tuple[float | None, ...] = (None, 40.0, 24.0, 10.0)
#: The default envelope of :func:`certify` (docs/stability.md, "What is certified").
DEFAULT_ENVELOPE = {"control_period": 0.1, "paper_force": 1.0, "start": [0.2, 0.02], "settle_time": 70.0,
                    "settle_bound": 0.5}
#: The manifest of a certify folder (the files the last run wrote; the next run removes them).
MANIFEST = "manifest.json"
OUTPUTS = ("certify.json", "certify.png")


class CertifyError(ValueError):
    """A policy or grid ``rovtune certify`` cannot certify (reported as a bad argument)."""


def gains_at(policy) -> tuple[Callable[[float], np.ndarray], str]:
    """``(f, controller)``: ``f(u_cmd)`` the policy's gain vector at commanded speed
    ``u_cmd`` with no current, for fixed gains and schedules; :class:`CertifyError` naming the
    policy for anything that chooses its gains online."""
    if isinstance(policy, FixedGains):
        g = policy.gains.copy()
        return (lambda u: g), policy.controller
    if isinstance(policy, ScheduleTable):
        return (lambda u: policy.lookup(np.array([u]), np.array([0.0]))[0]), "fuzzy"
    if isinstance(policy, CallableSchedule):
        return (lambda u: policy.gains_for(np.array([u]), np.array([0.0]))[0]), "fuzzy"
    raise CertifyError(f"{policy.spec}: this policy chooses its gains online from the state, so there is no gain "
                       "vector to certify on a grid (certify fixed gains or a schedule, or sample its decisions "
                       "with --suite)")


def _parallel(fn: Callable, items: Sequence, desc: str, threads: int | None, progress: bool, unit: str) -> list:
    """``[fn(x) for x in items]`` on ``threads`` threads (default: the cores, at most 8; the
    certificate releases the GIL), in order, with a progress bar when ``progress``."""
    from rovtune.progress import bar

    out: list = []
    pb = bar(len(items), 0, desc, progress, unit=unit)
    try:
        with ThreadPoolExecutor(max_workers=threads or min(8, os.cpu_count() or 1)) as pool:
            for r in pool.map(fn, items):
                out.append(r)
                pb.update(1)
    finally:
        pb.close()
    return out


def certify(policy, *, vehicle=None, speeds: Sequence[float] = DEFAULT_SPEEDS,
            radii: Sequence[float | None] = DEFAULT_RADII,
            paper_force: float = DEFAULT_ENVELOPE["paper_force"],
            start: tuple[float, float] = tuple(DEFAULT_ENVELOPE["start"]),
            settle_time: float = DEFAULT_ENVELOPE["settle_time"],
            settle_bound: float = DEFAULT_ENVELOPE["settle_bound"],
            control_period: float = DEFAULT_ENVELOPE["control_period"], threads: int | None = None,
            progress: bool = False) -> dict[str, Any]:
    """The loop certificate of ``policy`` (a spec string or a policy object) at every
    ``(speed, radius)`` of the grid (``radius`` ``None``: a straight line).

    Returns ``{"policy", "controller", "speeds", "radii", "cells", "points", "provenance"}``:
    ``cells`` the verdict codes (:data:`CODES`), one row per radius, one code per speed;
    ``provenance`` the policy's content digests; ``points`` one
    dict per grid point with the speed, radius, curvature, the gains asked for and
    :func:`rovtune.loop_verdict`'s answer (``verdict``, ``certified``, the refuting ``start``,
    the proven ``bound`` of ``not_settled``). Invalid gains (a schedule's) are an
    :class:`rovtune.ActionError`, an invalid envelope a :class:`rovtune.ConfigError`."""
    import rovtune as rt

    pol = make_policy(policy)
    fn, controller = gains_at(pol)
    veh = vehicle if vehicle is not None else rt.Vehicle.builtin("remus100")
    grid = [(u, r) for r in radii for u in speeds]
    names = list(rt.GAIN_NAMES)

    def one(point):
        u, r = point
        g = np.asarray(fn(float(u)), dtype=np.float64)
        kappa = 0.0 if r is None else 1.0 / r
        v = rt.loop_verdict(veh, g, controller=controller, control_period=control_period, speed=(u, u),
                            curvature=(kappa, kappa), paper_force=paper_force, start=start,
                            settle_time=settle_time, settle_bound=settle_bound)
        # one operating point per call: the failing point loop_verdict names is this one
        return {"speed": float(u), "radius": r, "curvature": kappa, "gains": dict(zip(names, map(float, g))),
                "code": CODES[v["verdict"]], "verdict": v["verdict"], "certified": bool(v["certified"]),
                "start": v["start"], "bound": v["bound"]}

    points = _parallel(one, grid, f"certify {pol.spec}", threads, progress, "pt")
    cells = [[points[i * len(speeds) + j]["code"] for j in range(len(speeds))] for i in range(len(radii))]
    return {"policy": pol.spec, "controller": controller, "speeds": [float(u) for u in speeds],
            "radii": list(radii), "cells": cells, "points": points, "provenance": pol.provenance()}


def table(result: dict) -> str:
    """A Markdown table of one policy's verdict codes, and its certified share."""
    speeds = result["speeds"]
    out = [f"| {result.get('label', result['policy'])} | " + " | ".join(f"{u:g} m/s" for u in speeds) + " |",
           "|---|" + "---|" * len(speeds)]
    for r, row in zip(result["radii"], result["cells"]):
        out.append(f"| {'line' if r is None else f'R {r:g} m'} | " + " | ".join(row) + " |")
    n = sum(row.count("C") for row in result["cells"])
    total = len(speeds) * len(result["radii"])
    out.append(f"\ncertified at {n} of {total} points")
    return "\n".join(out)


def sample_decisions(policy, suite, episodes: Sequence[int], *, decisions: int = 200, seed: int = 0,
                     envelope: dict | None = None, threads: int | None = None, progress: bool = False) -> dict[str, Any]:
    """The loop certificate at decisions a policy actually takes: ``policy`` (any kind, online
    too) runs the ``episodes`` of ``suite`` one decision interval at a time; every decision of
    a running env is recorded with the gains in use, the commanded speed, the path curvature
    at the virtual target where the decision was taken (the observation's ``curvature``) and
    the episode's paper-force scale (the suite's control period; ``envelope`` sets the start
    box and the settling time and bound); ``decisions`` of them, drawn uniformly without
    replacement with ``numpy.random.default_rng(seed)``, are certified at that frozen
    operating point.

    Returns ``{"policy", "controller", "episodes", "recorded", "sampled", "seed",
    "loop_certified", "loop_certified_ci95", "heading_certified", "heading_certified_ci95",
    "verdicts", "points", "provenance"}``: the shares of the sampled decisions with loop-certified gains and with the
    engine's own flag (the heading-loop certificate, the ``certified`` observation entry), each
    with its 95 % Wilson interval, so the two are compared on the same decisions. The
    certificate does not cover the suite's currents and random force (docs/stability.md)."""
    import rovtune as rt
    from rovtune.harness import engine_kwargs, policy_step, seeds_of
    from rovtune.stats import wilson

    env = {**DEFAULT_ENVELOPE, **(envelope or {}), "control_period": suite.control_period}
    env.pop("paper_force", None)  # each decision uses its episode's scale
    pol = make_policy(policy)
    episodes = list(episodes)
    seeds = seeds_of(suite, episodes)
    i_kappa, i_cert = rt.OBS_NAMES.index("curvature"), rt.OBS_NAMES.index("certified")
    rec: list[tuple] = []
    eng = rt.Engine(suite, len(episodes), threads=threads, autoreset="disabled", **engine_kwargs(pol))
    try:
        obs = eng.reset(seeds)
        const = pol.episode_gains(suite, seeds, threads=threads)
        if const is None:
            pol.start(eng, obs)
        force = eng.scenarios()["paper_force"].copy()
        for d in range(eng.max_decisions + 1):
            active = ~eng.done()
            if not active.any():
                break
            u = eng.state()["u_cmd"].copy()
            kappa = np.abs(obs[:, i_kappa].astype(np.float64)) * rt.OBS_SCALES[i_kappa]
            if const is not None:
                obs = eng.step_gains(np.ascontiguousarray(const, dtype=np.float64))[0]
            else:
                obs = policy_step(eng, pol, obs)
            g = eng.gains()
            for j in np.flatnonzero(active):
                rec.append((episodes[j], d, g[j].copy(), float(u[j]), float(kappa[j]), float(force[j]),
                            bool(obs[j, i_cert] > 0.5)))
    finally:
        eng.close()
    if not rec:
        raise CertifyError(f"{pol.spec}: no decision was taken in the episodes given")
    pick = np.sort(np.random.default_rng(seed).choice(len(rec), size=min(decisions, len(rec)), replace=False))
    veh = suite.vehicle
    names = list(rt.GAIN_NAMES)
    start = tuple(env.pop("start"))

    def one(i):
        ep, d, g, u, kappa, pf, heading = rec[i]
        v = rt.loop_verdict(veh, g, controller=pol.controller, speed=(u, u), curvature=(kappa, kappa),
                            paper_force=pf, start=start, **env)
        return {"episode": ep, "decision": d, "speed": u, "curvature": kappa, "paper_force": pf,
                "gains": dict(zip(names, map(float, g))), "verdict": v["verdict"], "certified": bool(v["certified"]),
                "heading_certified": heading}

    points = _parallel(one, list(pick), f"certify {pol.spec}", threads, progress, "dec")
    n = len(points)
    k_loop = sum(p["certified"] for p in points)
    k_head = sum(p["heading_certified"] for p in points)
    verdicts: dict[str, int] = {}
    for p in points:
        verdicts[p["verdict"]] = verdicts.get(p["verdict"], 0) + 1
    return {"policy": pol.spec, "controller": pol.controller, "episodes": len(episodes), "recorded": len(rec),
            "sampled": n, "seed": seed, "loop_certified": k_loop / n, "loop_certified_ci95": list(wilson(k_loop, n)),
            "heading_certified": k_head / n, "heading_certified_ci95": list(wilson(k_head, n)),
            "verdicts": verdicts, "points": points, "provenance": pol.provenance()}


def decision_line(res: dict) -> str:
    """One policy's shares of sampled decisions with loop-certified and heading-certified gains."""
    lo, hi = res["loop_certified_ci95"]
    hlo, hhi = res["heading_certified_ci95"]
    v = ", ".join(f"{k} {n}" for k, n in sorted(res["verdicts"].items(), key=lambda kv: -kv[1]))
    return (f"| {res.get('label', res['policy'])} | {res['sampled']} of {res['recorded']} | "
            f"{100 * res['loop_certified']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] | "
            f"{100 * res['heading_certified']:.1f} % [{100 * hlo:.1f}, {100 * hhi:.1f}] | {v} |")


DECISION_HEADER = ("| policy | decisions sampled | loop-certified [95% CI] | engine flag (heading loop) [95% CI] | "
                   "verdicts |\n|---|---|---|---|---|")


# --------------------------------------------------------------------------- command line


def speed_list(text: str) -> list[float]:
    """Comma-separated positive speeds (m/s)."""
    try:
        vals = [positive_float(t) for t in text.split(",") if t.strip()]
    except argparse.ArgumentTypeError as e:
        raise argparse.ArgumentTypeError(f"speeds: {e}") from None
    if not vals:
        raise argparse.ArgumentTypeError("expected at least one speed")
    return vals


def radius_list(text: str) -> list[float | None]:
    """Comma-separated path radii (m, > 0), ``line`` for a straight line."""
    out: list[float | None] = []
    for t in (t.strip() for t in text.split(",")):
        if not t:
            continue
        if t.lower() in ("line", "inf"):
            out.append(None)
            continue
        try:
            out.append(positive_float(t))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"expected a positive radius in m or 'line', got {t!r}") from None
    if not out:
        raise argparse.ArgumentTypeError("expected at least one radius")
    return out


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("certify", help="the loop certificate of fixed gains or a schedule over speeds and path radii, "
                       "or of sampled decisions of any policy on a suite",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policies", nargs="?", default="paper", metavar="POLICIES",
                   help="comma-separated policy specs as for rovtune compare (default: paper)")
    p.add_argument("--vehicle", default=None, metavar="NAME|FILE",
                   help="built-in vehicle name or vehicle TOML file (default remus100)")
    p.add_argument("--speeds", type=speed_list, default=None, metavar="U1,U2,...",
                   help="commanded speeds in m/s (default 1,1.25,1.5,1.75,2)")
    p.add_argument("--radii", type=radius_list, default=None, metavar="R1,R2,...",
                   help="path radii in m, 'line' for a straight line (default line,40,24,10)")
    p.add_argument("--paper-force", type=non_negative_float, default=None, metavar="S",
                   help="scale of the paper's sway force and yaw moment, 0 for none (default 1)")
    p.add_argument("--start", type=non_negative_float, nargs=2, default=list(DEFAULT_ENVELOPE["start"]),
                   metavar=("LATERAL", "HEADING"),
                   help="start box: largest cross-track error (m) and heading error (rad) (default 0.2 0.02)")
    p.add_argument("--settle-time", type=non_negative_float, default=DEFAULT_ENVELOPE["settle_time"], metavar="S",
                   help="time from which the cross-track bound must hold (s, default 70)")
    p.add_argument("--settle-bound", type=positive_float, default=DEFAULT_ENVELOPE["settle_bound"], metavar="M",
                   help="cross-track bound after the settling time (m, default 0.5)")
    p.add_argument("--control-period", type=positive_float, default=None, metavar="T",
                   help="control period (s, default 0.1)")
    p.add_argument("--suite", default=None, metavar="NAME|FILE",
                   help="instead of the grid: certify decisions the policies take on this suite's episodes "
                        "(any policy, online ones too; the suite's control period and each episode's "
                        "paper-force scale)")
    p.add_argument("--episodes", type=positive_int, default=None, metavar="N",
                   help="with --suite: episodes 0..N-1 of the suite (default 16)")
    p.add_argument("--decisions", type=positive_int, default=None, metavar="K",
                   help="with --suite: decisions sampled uniformly and certified (default 200)")
    p.add_argument("--seed", type=int, default=None, metavar="S", help="with --suite: seed of the sample (default 0)")
    p.add_argument("--threads", type=positive_int, default=None, metavar="N",
                   help="threads for the grid points (default: the cores, at most 8)")
    p.add_argument("--out", type=output_dir, default=None, metavar="DIR",
                   help="also write certify.json and certify.png into DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (there is none off a terminal)")
    p.set_defaults(func=run)
    return p


def _vehicle(spec: str):
    import rovtune as rt

    if os.path.isfile(spec):
        return rt.Vehicle.load(spec)
    names = rt.builtin_vehicles()
    if spec not in names:
        raise CertifyError(f"--vehicle: {spec!r} is neither a built-in vehicle ({', '.join(names)}) nor a file")
    return rt.Vehicle.builtin(spec)


def _write(out, doc: dict, vehicle, plot: Callable[[Path], None]) -> None:
    """``certify.json`` (``doc`` plus provenance: the vehicle TOML's digest and the engine
    build) and ``certify.png`` (``plot(path)``) into the output folder ``out`` (locked; the
    files of the previous run's manifest are removed first)."""
    from rovtune.harness import engine_build_id
    from rovtune.outputs import jsonable, output_lock, remove_previous_run, sha256_text, write_json

    with output_lock(out, "certify") as outdir:
        remove_previous_run(outdir, MANIFEST, legacy_marker="certify.json", legacy_outputs=OUTPUTS)
        write_json(outdir / MANIFEST, {"command": "certify", "outputs": [MANIFEST, *OUTPUTS]})
        prov = {**doc.pop("provenance", {}), "vehicle_toml": "sha256:" + sha256_text(vehicle.to_toml()),
                "engine_build": engine_build_id()}
        write_json(outdir / "certify.json", jsonable({**doc, "provenance": prov}))
        plot(outdir / "certify.png")


def write_outputs(results: Sequence[dict], out, *, vehicle, envelope: dict, seconds: float) -> None:
    """``certify.json`` (verdicts, envelope, provenance) and ``certify.png`` of ``results``
    (:func:`certify` answers with a ``label``) into the output folder ``out``."""
    from rovtune import plots

    doc = {"envelope": envelope, "vehicle": vehicle.name, "policies": list(results), "codes": MEANINGS,
           "seconds": seconds}
    _write(out, doc, vehicle, lambda path: plots.certificate_maps(results, path, codes=MEANINGS))


def certify_all(entries: Sequence[tuple[str, str]], *, vehicle, envelope: dict, speeds=DEFAULT_SPEEDS,
                radii=DEFAULT_RADII, threads: int | None = None, progress: bool = False, out=None,
                log: Callable[[str], None] = print) -> list[dict]:
    """:func:`certify` of every ``(label, spec)`` (all checked first, so an online policy
    fails before any certificate is computed), each table sent to ``log``; with ``out`` also
    :func:`write_outputs`. ``envelope``: the keyword arguments of :func:`certify` other than
    the grid."""
    built = [(label, make_policy(spec)) for label, spec in entries]
    for _, pol in built:
        gains_at(pol)
    t0, results = time.perf_counter(), []
    for label, pol in built:
        res = certify(pol, vehicle=vehicle, speeds=speeds, radii=radii, threads=threads, progress=progress,
                      **{k: (tuple(v) if k == "start" else v) for k, v in envelope.items()})
        res["label"] = label
        results.append(res)
        log(table(res) + "\n")
    dt = time.perf_counter() - t0
    log(f"{sum(len(r['points']) for r in results)} certificates in {dt:.1f} s; codes: "
        + "; ".join(f"{c} {m}" for c, m in MEANINGS.items()))
    if out is not None:
        write_outputs(results, out, vehicle=vehicle, envelope=envelope, seconds=dt)
    return results


def _run_suite(args, entries, envelope: dict, progress: bool) -> None:
    from rovtune.harness import load_suite, suite_hash

    suite = load_suite(args.suite)
    if args.episodes > suite.episodes:
        raise CertifyError(f"--episodes: the suite has {suite.episodes} episodes, got {args.episodes}")
    t0, results = time.perf_counter(), []
    print(DECISION_HEADER)
    for label, spec in entries:
        res = sample_decisions(spec, suite, range(args.episodes), decisions=args.decisions, seed=args.seed,
                               envelope=envelope, threads=args.threads, progress=progress)
        res["label"] = label
        results.append(res)
        print(decision_line(res))
    dt = time.perf_counter() - t0
    print(f"\n{sum(r['sampled'] for r in results)} certificates in {dt:.1f} s (suite {suite.name!r}, "
          f"episodes 0-{args.episodes - 1}; the certificate does not cover currents and the random force)")
    if args.out is not None:
        from rovtune import plots

        doc = {"suite": suite.name, "envelope": {**envelope, "control_period": suite.control_period},
               "provenance": {"suite_toml": "sha256:" + suite_hash(suite)}, "decisions": results, "seconds": dt}
        title = f"{args.decisions} sampled decisions per policy, suite {suite.name!r}"
        _write(args.out, doc, suite.vehicle, lambda path: plots.certified_shares(results, path, title=title))
        print(f"wrote {Path(args.out) / 'certify.json'} and certify.png")


#: Options of the grid and of ``--suite`` (the other mode's options are refused) and their
#: defaults.
GRID_OPTIONS = {"vehicle": "remus100", "speeds": list(DEFAULT_SPEEDS), "radii": list(DEFAULT_RADII),
                "paper_force": DEFAULT_ENVELOPE["paper_force"], "control_period": DEFAULT_ENVELOPE["control_period"]}
SUITE_OPTIONS = {"episodes": 16, "decisions": 200, "seed": 0}


def _mode_defaults(args) -> None:
    """Refuse an option of the other mode (naming it), then fill in this mode's defaults."""
    mine, other = (SUITE_OPTIONS, GRID_OPTIONS) if args.suite is not None else (GRID_OPTIONS, SUITE_OPTIONS)
    for name in other:
        if getattr(args, name) is not None:
            flag = "--" + name.replace("_", "-")
            raise CertifyError(f"{flag}: not used with --suite (the suite's own speeds, paths, vehicle, control "
                               "period and paper-force scales are)" if args.suite is not None
                               else f"{flag}: only with --suite")
    for name, default in mine.items():
        if getattr(args, name) is None:
            setattr(args, name, default)


def run(args) -> int:
    from rovtune.progress import is_terminal

    _mode_defaults(args)
    envelope = {"control_period": args.control_period, "paper_force": args.paper_force, "start": list(args.start),
                "settle_time": args.settle_time, "settle_bound": args.settle_bound}
    entries = parse_policy_list(args.policies)
    progress = not args.no_progress and is_terminal()
    if args.suite is not None:
        envelope = {k: v for k, v in envelope.items() if k in ("start", "settle_time", "settle_bound")}
        _run_suite(args, entries, envelope, progress)
        return 0
    certify_all(entries, vehicle=_vehicle(args.vehicle), envelope=envelope, speeds=args.speeds, radii=args.radii,
                threads=args.threads, progress=progress, out=args.out)
    if args.out is not None:
        print(f"wrote {Path(args.out) / 'certify.json'} and certify.png")
    return 0
