"""``rovtune tune``: offline optimisation of fixed fuzzy gains (or of a gain schedule) on a
training suite, with CMA-ES (the ``cma`` package) or Optuna's TPE, at an equal budget.

* **Budget** = number of episode simulations. A candidate costs one simulation per tuning
  episode; the paper's settings are always the first candidate (so the result is never
  worse than the paper on the tuning episodes), then CMA-ES generations / TPE batches
  until the budget is spent. Both methods search the unit-normalised gain box (log scale
  for ``K``, ``Ge``, ``Gu``; ``lambda`` linear; ranges from :meth:`Engine.gain_bounds`).
* **Objective** (:func:`objective_values`): mean ``iae_cross_track`` over a fixed subset
  of the suite's episodes (the first ``--episodes``); an episode that left the corridor
  and was ended early is charged the corridor half-width for its remaining time, so that
  leaving early never looks cheaper than struggling on.
* **Validation**: the best candidate and the paper's settings on the next
  ``--validate`` episodes of the suite (not used for tuning; not counted in the budget).
* ``--schedule`` optimises a gain table over (commanded speed, current speed) nodes
  (see :class:`rovtune.policies.ScheduleTable`), started at constant paper gains (or at
  ``--init`` gains), evaluated online with bilinear interpolation.

Outputs in ``--out``: ``gains.json`` (or ``schedule.json``), ``evaluations.csv`` (every
candidate), ``convergence.png``, ``tune.json`` (settings, timing, validation) and the
optimiser's own log (``cma/outcmaes*.dat`` or ``optuna_journal.log``).

docs/model.md section 9's calibration note says the paper's settings are already close to the best
single constant: expect a few percent at most, and read the validation numbers.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

import rovtune as rt
from rovtune import stats
from rovtune.argtypes import non_negative_int, output_dir, positive_float, positive_int
from rovtune.harness import HarnessError, load_suite
from rovtune.objective import episode_seeds, eval_gains, objective_values  # noqa: F401  (re-exported)
from rovtune.outputs import output_lock, remove_previous_run, write_atomic, write_json
from rovtune.policies import FUZZY_GAINS, GUIDANCE_GAINS, GainSpace, ScheduleTable, current_speed, load_gains_json
from rovtune.progress import is_terminal, status

# Imported where used, on purpose: cma / optuna (the chosen method only) and rovtune.plots
# (matplotlib) only when the convergence figure is drawn.

DEFAULT_EPISODES = 64
DEFAULT_VALIDATE = 256
DEFAULT_POPSIZE = 8
U_NODES = (1.0, 1.5, 2.0)
C_NODES = (0.0, 0.25, 0.5)


# --------------------------------------------------------------------------- objective
# objective_values and eval_gains live in rovtune.objective (shared with the oracles) and are
# re-exported here.


def eval_schedules(suite, tables: np.ndarray, u_nodes, c_nodes, episodes: Sequence[int], *,
                   threads=None) -> np.ndarray:
    """Objective of each candidate schedule table ``(C, nu, nc, NUM_GAINS)`` over
    ``episodes``, evaluated online (interpolated at every decision): shape ``(C, E)``."""
    tables = np.asarray(tables, dtype=np.float64)
    C, E = len(tables), len(episodes)
    owner = np.repeat(np.arange(C), E)
    eng = rt.Engine(suite, C * E, threads=threads, autoreset="disabled")
    u_nodes, c_nodes = np.asarray(u_nodes, float), np.asarray(c_nodes, float)
    try:
        eng.reset(np.tile(episode_seeds(suite, episodes), C))
        for _ in range(eng.max_decisions + 1):
            if eng.done().all():
                break
            st = eng.state()
            i0, i1, wu = ScheduleTable._weights(u_nodes, np.asarray(st["u_cmd"], float))
            j0, j1, wc = ScheduleTable._weights(c_nodes, current_speed(st))
            wu, wc = wu[:, None], wc[:, None]
            t = tables
            g = ((1 - wu) * (1 - wc) * t[owner, i0, j0] + (1 - wu) * wc * t[owner, i0, j1]
                 + wu * (1 - wc) * t[owner, i1, j0] + wu * wc * t[owner, i1, j1])
            eng.step_gains(np.ascontiguousarray(g))
        return objective_values(eng.episode_metrics(), suite).reshape(C, E)
    finally:
        eng.close()


# --------------------------------------------------------------------------- problems


class _Problem:
    """Maps unit vectors to candidates and evaluates batches of them."""

    def __init__(self, suite, space, episodes, threads, base, schedule, u_nodes, c_nodes):
        self.suite, self.space, self.episodes, self.threads = suite, space, list(episodes), threads
        self.base = np.asarray(base, dtype=np.float64)
        self.schedule = schedule
        self.u_nodes, self.c_nodes = tuple(u_nodes), tuple(c_nodes)
        self.nodes = len(u_nodes) * len(c_nodes) if schedule else 1
        self.dim = space.dim * self.nodes

    def x0(self) -> np.ndarray:
        return np.tile(self.space.to_unit(self.base), self.nodes)

    def param_names(self) -> list[str]:
        if not self.schedule:
            return list(self.space.names)
        return [f"{n}@u{u:g}_c{c:g}" for u in self.u_nodes for c in self.c_nodes for n in self.space.names]

    def candidate(self, z: np.ndarray) -> np.ndarray:
        """Full gain vector (fixed) or table ``(nu, nc, NUM_GAINS)`` (schedule)."""
        if not self.schedule:
            return self.space.from_unit(z, self.base)
        z = np.asarray(z, dtype=np.float64).reshape(len(self.u_nodes), len(self.c_nodes), self.space.dim)
        return self.space.from_unit(z, self.base)

    def start_candidate(self) -> np.ndarray:
        """The starting point exactly (no round trip through unit coordinates)."""
        if not self.schedule:
            return self.base.copy()
        return np.broadcast_to(self.base, (len(self.u_nodes), len(self.c_nodes), len(self.base))).copy()

    def evaluate(self, Z: np.ndarray, cands: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        if cands is None:
            cands = np.stack([self.candidate(z) for z in Z])
        if self.schedule:
            f = eval_schedules(self.suite, cands, self.u_nodes, self.c_nodes, self.episodes, threads=self.threads)
        else:
            f = eval_gains(self.suite, cands, self.episodes, threads=self.threads)
        return f.mean(axis=1), cands


class _Log:
    """Every evaluated candidate, in order, with the simulations used so far."""

    def __init__(self, problem: _Problem):
        self.problem = problem
        self.rows: list[tuple[int, int, float, np.ndarray]] = []
        self.cands: list[np.ndarray] = []
        self.sims = 0

    def add(self, Z, f, cands) -> None:
        for z, v, c in zip(Z, f, cands):
            self.sims += len(self.problem.episodes)
            self.rows.append((len(self.rows), self.sims, float(v), np.asarray(z, dtype=np.float64)))
            self.cands.append(np.asarray(c, dtype=np.float64))

    def best(self):
        """``(row, candidate)`` of the best objective (the first one on ties)."""
        i = int(np.argmin([r[2] for r in self.rows]))
        return self.rows[i], self.cands[i]

    def write_csv(self, path: Path) -> None:
        names = self.problem.param_names()
        lines = ["candidate,simulations,objective," + ",".join(f"unit_{n}" for n in names) + "\n"]
        for i, s, v, z in self.rows:
            lines.append(f"{i},{s},{v!r}," + ",".join(repr(float(x)) for x in z) + "\n")
        write_atomic(path, "".join(lines))


def _batches_left(log: _Log, budget: int, batch: int) -> int:
    per = len(log.problem.episodes)
    return (budget - log.sims) // (per * batch)


def run_cma(problem: _Problem, budget: int, *, popsize: int, seed: int, sigma0: float, logdir: Path,
            log: _Log, progress) -> None:
    import warnings

    import cma

    logdir.mkdir(parents=True, exist_ok=True)
    opts = {"bounds": [0.0, 1.0], "popsize": popsize, "seed": seed + 1, "verbose": -1,
            "verb_disp": 0, "verb_log": 1, "verb_filenameprefix": str(logdir / "outcmaes")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cma's own notes on bounds and restarts
        es = cma.CMAEvolutionStrategy(list(np.clip(problem.x0(), 0.01, 0.99)), sigma0, opts)
        while _batches_left(log, budget, popsize) > 0 and not es.stop():
            Z = np.asarray(es.ask(), dtype=np.float64)
            f, cands = problem.evaluate(Z)
            es.tell(list(Z), [float(v) if math.isfinite(v) else 1e300 for v in f])
            es.logger.add()
            log.add(Z, f, cands)
            progress(log)


def run_optuna(problem: _Problem, budget: int, *, batch: int, seed: int, logdir: Path, log: _Log,
               progress) -> None:
    import warnings

    import optuna
    from optuna.distributions import FloatDistribution
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    journal = logdir / "optuna_journal.log"
    if journal.exists():
        journal.unlink()
    names = problem.param_names()
    dists = {n: FloatDistribution(0.0, 1.0) for n in names}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=optuna.exceptions.ExperimentalWarning)
        storage = JournalStorage(JournalFileBackend(str(journal)))
        study = optuna.create_study(study_name="rovtune-tune", storage=storage, direction="minimize",
                                    sampler=optuna.samplers.TPESampler(seed=seed))
        while _batches_left(log, budget, batch) > 0:
            trials = [study.ask(dists) for _ in range(batch)]
            Z = np.asarray([[t.params[n] for n in names] for t in trials], dtype=np.float64)
            f, cands = problem.evaluate(Z)
            for t, v in zip(trials, f):
                study.tell(t, float(v) if math.isfinite(v) else 1e300)
            log.add(Z, f, cands)
            progress(log)


# --------------------------------------------------------------------------- driver


def tune(
    *,
    method: str,
    suite,
    budget: int,
    out: str | os.PathLike,
    episodes: int = DEFAULT_EPISODES,
    validate: int = DEFAULT_VALIDATE,
    schedule: bool = False,
    extended: bool = False,
    init: str | None = None,
    popsize: int = DEFAULT_POPSIZE,
    sigma0: float = 0.2,
    seed: int = 0,
    threads: int | None = None,
    u_nodes: Sequence[float] = U_NODES,
    c_nodes: Sequence[float] = C_NODES,
    quiet: bool = False,
    command: str | None = None,
) -> dict[str, Any]:
    """Run one tuning job (see the module docstring); returns the result record. The
    output folder is locked for the run, and the files of the previous run in it (its
    ``manifest.json``) are removed first."""
    if method not in ("cma", "optuna"):
        raise HarnessError(f"--method must be cma or optuna, got {method!r}")
    suite = load_suite(suite)
    if episodes < 1:
        raise HarnessError(f"--episodes must be >= 1, got {episodes}")
    if validate < 0:
        raise HarnessError(f"--validate must be >= 0, got {validate}")
    if popsize < 2:
        raise HarnessError(f"--popsize must be >= 2, got {popsize}")
    if episodes + validate > suite.episodes:
        raise HarnessError(
            f"--episodes + --validate = {episodes + validate} exceeds the {suite.episodes} episodes of "
            f"suite {suite.name!r}")
    need = episodes * (1 + popsize)
    if budget < need:
        raise HarnessError(
            f"--budget {budget} is too small: the paper's settings plus one batch of {popsize} "
            f"candidates on {episodes} episodes need {need} simulations")
    with output_lock(out, command):
        return _tune_locked(
            method=method, suite=suite, budget=budget, outdir=Path(out), episodes=episodes, validate=validate,
            schedule=schedule, extended=extended, init=init, popsize=popsize, sigma0=sigma0, seed=seed,
            threads=threads, u_nodes=u_nodes, c_nodes=c_nodes, quiet=quiet, command=command)


#: The manifest of a tune folder: the files the last run wrote (removed by the next run).
MANIFEST = "manifest.json"
#: What tune runs wrote before there was a manifest (removed when their tune.json is there).
LEGACY_OUTPUTS = ("gains.json", "schedule.json", "tune.json", "evaluations.csv", "convergence.png",
                  "optuna_journal.log")


def _written(outdir: Path, planned: Sequence[str]) -> list[str]:
    """``planned`` plus the optimiser's own files under ``cma/``."""
    cma_dir = outdir / "cma"
    extra = sorted(f"cma/{p.name}" for p in cma_dir.glob("outcmaes*.dat")) if cma_dir.is_dir() else []
    return [MANIFEST, *planned, *extra]


def _clean_previous(outdir: Path) -> None:
    remove_previous_run(outdir, MANIFEST, legacy_marker="tune.json",
                        legacy_outputs=_written(outdir, LEGACY_OUTPUTS))


def _tune_locked(*, method, suite, budget, outdir: Path, episodes, validate, schedule, extended, init, popsize,
                 sigma0, seed, threads, u_nodes, c_nodes, quiet, command) -> dict[str, Any]:
    from rovtune import plots

    _clean_previous(outdir)
    planned = ["schedule.json" if schedule else "gains.json", "tune.json", "evaluations.csv", "convergence.png",
               *(["optuna_journal.log"] if method == "optuna" else [])]
    write_json(outdir / MANIFEST, {"command": "tune", "outputs": _written(outdir, planned)})
    names = FUZZY_GAINS + (GUIDANCE_GAINS if extended else ())
    probe = rt.Engine(suite, 1, autoreset="disabled")
    try:
        space = GainSpace.from_engine(probe, names)
    finally:
        probe.close()
    base = np.asarray(rt.paper_gains(), dtype=np.float64)
    init_desc = "paper"
    if init:
        base, _ = load_gains_json(init)
        init_desc = str(init)
    tune_eps = list(range(episodes))
    val_eps = list(range(episodes, episodes + validate))
    problem = _Problem(suite, space, tune_eps, threads, base, schedule, u_nodes, c_nodes)
    log = _Log(problem)

    t0 = time.perf_counter()
    # the starting point first (the paper's settings, or --init): counted in the budget
    z0 = problem.x0()
    f0, c0 = problem.evaluate(z0[None], problem.start_candidate()[None])
    log.add(z0[None], f0, c0)
    if init:  # the paper's objective as a reference (not counted in the budget)
        paper_f = float(eval_gains(suite, rt.paper_gains()[None], tune_eps, threads=threads).mean())
    else:
        paper_f = float(f0[0])

    on_terminal = is_terminal()
    next_line = [0]  # off a terminal: one line per tenth of the budget

    def progress(lg: _Log) -> None:
        if quiet or (not on_terminal and lg.sims < next_line[0]):
            return
        next_line[0] = lg.sims + max(1, budget // 10)
        b, _ = lg.best()
        status(f"  {method}: {lg.sims:>7d}/{budget} simulations, best {b[2]:.4f} "
               f"(paper {paper_f:.4f}, {100 * (b[2] - paper_f) / paper_f:+.2f} %)")

    if method == "cma":
        run_cma(problem, budget, popsize=popsize, seed=seed, sigma0=sigma0, logdir=outdir / "cma", log=log,
                progress=progress)
        own_log = "cma/outcmaes*.dat"
    else:
        run_optuna(problem, budget, batch=popsize, seed=seed, logdir=outdir, log=log, progress=progress)
        own_log = "optuna_journal.log"
    if not quiet and on_terminal:
        print(file=sys.stderr)  # end the redrawn status line
    wall = time.perf_counter() - t0
    (_, sims_best, best_f, _), best = log.best()

    # validation on held-out episodes of the same suite
    val = None
    if val_eps:
        fp = eval_gains(suite, rt.paper_gains()[None], val_eps, threads=threads)[0]
        if schedule:
            fb = eval_schedules(suite, best[None], u_nodes, c_nodes, val_eps, threads=threads)[0]
        else:
            fb = eval_gains(suite, best[None], val_eps, threads=threads)[0]
        pr = stats.paired(fp, fb)
        val = {"episodes": [val_eps[0], val_eps[-1]], "paper": float(np.mean(fp)), "tuned": float(np.mean(fb)),
               "pct": pr["pct"], "pct_ci95": [pr["pct_lo"], pr["pct_hi"]]}

    record: dict[str, Any] = {
        "method": method,
        "suite": suite.name,
        "budget": budget,
        "simulations_used": log.sims,
        "episodes": [0, episodes - 1],
        "objective": "mean iae_cross_track (diverged episodes charged corridor x remaining time)",
        "searched": list(names),
        "start": init_desc,
        "best_objective": best_f,
        "paper_objective": paper_f,
        "improvement_pct": 100 * (best_f - paper_f) / paper_f,
        "found_after_simulations": sims_best,
        "validation": val,
        "wall_time_s": wall,
        "seed": seed,
        "popsize": popsize,
        "optimizer_log": own_log,
        "command": command,
    }
    if schedule:
        tbl = ScheduleTable(u_nodes, c_nodes, best, spec="schedule")
        d = tbl.to_dict()
        d.update({k: record[k] for k in ("method", "suite", "budget", "objective")})
        d["tune"] = record
        write_json(outdir / "schedule.json", d)
        record["file"] = str(outdir / "schedule.json")
    else:
        gn = dict(zip(rt.GAIN_NAMES, map(float, best)))
        d = {"gains": gn, "gain_vector": [float(v) for v in best]}
        d.update({k: record[k] for k in ("method", "suite", "budget", "objective")})
        d["tune"] = record
        write_json(outdir / "gains.json", d)
        record["file"] = str(outdir / "gains.json")
        record["gains"] = {n: gn[n] for n in names}
    log.write_csv(outdir / "evaluations.csv")
    sims = np.array([r[1] for r in log.rows])
    fs = np.array([r[2] for r in log.rows])
    plots.convergence({method: (sims, fs)}, outdir / "convergence.png", reference=paper_f,
                      ylabel=f"mean cross-track IAE over {episodes} {suite.name} episodes (m s)",
                      title=f"rovtune tune --method {method}" + (" --schedule" if schedule else ""))
    write_json(outdir / "tune.json", record)
    write_json(outdir / MANIFEST, {"command": "tune", "outputs": _written(outdir, planned)})
    return record


def summary_text(rec: dict) -> str:
    lines = [f"{rec['method']} on {rec['suite']} ({rec['simulations_used']} of {rec['budget']} simulations, "
             f"{rec['wall_time_s']:.1f} s): objective {rec['best_objective']:.4f} vs paper "
             f"{rec['paper_objective']:.4f} ({rec['improvement_pct']:+.2f} %) on the tuning episodes"]
    v = rec.get("validation")
    if v:
        lines.append(f"  validation episodes {v['episodes'][0]}-{v['episodes'][1]}: tuned {v['tuned']:.4f} vs paper "
                     f"{v['paper']:.4f}: {v['pct']:+.2f} % (paired 95 % CI {v['pct_ci95'][0]:+.2f} .. "
                     f"{v['pct_ci95'][1]:+.2f} %)")
    if "gains" in rec:
        lines.append("  gains: " + ", ".join(f"{k}={v:.4g}" for k, v in rec["gains"].items()))
    lines.append(f"  wrote {rec['file']}")
    return "\n".join(lines)


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "tune", help="optimise fixed fuzzy gains (or a gain schedule) offline with CMA-ES or Optuna TPE",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--method", required=True, choices=("cma", "optuna"), help="optimiser")
    p.add_argument("--suite", default="train", help="built-in suite name or TOML file (default: train)")
    p.add_argument("--budget", type=positive_int, required=True, metavar="N",
                   help="episode simulations to spend (candidates x tuning episodes)")
    p.add_argument("--out", required=True, type=output_dir, metavar="DIR", help="output folder")
    p.add_argument("--episodes", type=positive_int, default=DEFAULT_EPISODES, metavar="M",
                   help=f"tuning episodes: the first M of the suite (default {DEFAULT_EPISODES})")
    p.add_argument("--validate", type=non_negative_int, default=DEFAULT_VALIDATE, metavar="V",
                   help=f"held-out validation episodes after the tuning ones (default {DEFAULT_VALIDATE}; 0: none)")
    p.add_argument("--schedule", action="store_true",
                   help="optimise a (u_cmd, current speed) gain table instead of constant gains")
    p.add_argument("--extended", action="store_true", help="also search the guidance gains k_N and psi_l")
    p.add_argument("--init", metavar="GAINS.json", help="start from these gains instead of the paper's")
    p.add_argument("--popsize", type=positive_int, default=DEFAULT_POPSIZE,
                   help=f"CMA-ES population / TPE batch size (default {DEFAULT_POPSIZE})")
    p.add_argument("--sigma0", type=positive_float, default=0.2, help="CMA-ES initial step in unit coordinates (default 0.2)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="optimiser seed (default 0)")
    p.add_argument("--threads", type=positive_int, default=None, help="engine threads (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    rec = tune(method=args.method, suite=args.suite, budget=args.budget, out=args.out, episodes=args.episodes,
               validate=args.validate, schedule=args.schedule, extended=args.extended, init=args.init,
               popsize=args.popsize, sigma0=args.sigma0, seed=args.seed, threads=args.threads, quiet=args.quiet,
               command=shlex.join(["rovtune", *sys.argv[1:]]))
    print(summary_text(rec))
    return 0
