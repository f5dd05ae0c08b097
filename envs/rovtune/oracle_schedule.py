"""Clairvoyant piecewise-constant gain schedule per episode: ``oracle-schedule``.

The ``oracle`` reference (:class:`rovtune.policies.Oracle`) is the best *constant* gain
vector for each episode, found with hindsight. ``oracle-schedule[:PHASES[:BUDGET]]`` is the
best *time-varying* one of a simple family: the episode is cut into ``PHASES`` phases of equal
duration (the suite's duration / ``PHASES``, phase boundaries snapped to decision intervals) and
each phase holds its own ``K, lambda, Ge, Gu`` (``oracle-schedule-ext``: also ``k_N``,
``psi_l``, the gains ``oracle-ext`` searches). For every episode separately:

1. the oracle constant of that episode is found exactly as the ``oracle`` / ``oracle-ext``
   policy finds it (:class:`~rovtune.policies.Oracle`, its default budget);
2. CMA-ES (the ``cma`` package, through the oracle's seeded wrapper) searches the
   ``PHASES x d`` unit-normalised gains, started at the oracle constant repeated over the
   phases; ``BUDGET`` simulations of the episode: the constant schedule itself first, then
   ``(BUDGET - 1) // popsize`` generations. The best schedule seen is kept, so the result is
   never worse than the oracle constant on the objective;
3. the objective is the oracle's (:func:`rovtune.tune.objective_values`: cross-track IAE, a
   diverged episode charged the corridor half-width for its remaining time).

All candidates of a generation of all episodes of a batch run in one :class:`rovtune.Engine`
(the episode's seed repeated per candidate), stepped decision by decision with
:meth:`Engine.step_gains`. Each episode's search draws from its own random stream derived
from the episode's seed (``base_seed + i``), so schedules do not depend on batch size,
batch composition or thread count. As a policy it is *online*: the harness replays each
episode with its schedule through the same :meth:`Engine.step_gains` calls, so the metrics it
reports are those of exactly the run the search scored (bit for bit).

:func:`search_schedules` is the batch function (also useful to produce teacher targets);
:class:`OracleSchedule` the harness policy. See docs/harness.md, "Oracle schedule".
"""

from __future__ import annotations

import hashlib
from typing import Any, Sequence

import numpy as np

from rovtune.objective import objective_values
from rovtune.policies import (FUZZY_GAINS, GUIDANCE_GAINS, ORACLE_BUDGET, GainSpace, Oracle, Policy,
                              PolicyError, _SeededES)

#: Default number of phases (10 phases of 10 s for the 100-s episodes of the shipped suites).
DEFAULT_PHASES = 10
#: Default schedule-search simulations per episode, after the oracle's own (see docs/harness.md).
DEFAULT_BUDGET = 801
#: CMA-ES population size of the schedule search (per episode and generation).
POPSIZE = 16
#: Initial CMA-ES step in unit-normalised gain coordinates.
SIGMA0 = 0.05
#: Control periods per decision of the search and the replay (the engine's default).
DECISION_PERIODS = 10

FORMS = ("oracle-schedule, oracle-schedule:PHASES, oracle-schedule:PHASES:BUDGET "
         "(and the same for oracle-schedule-ext); PHASES >= 1, BUDGET >= 1 integers")


def phase_starts(decisions: int, phases: int) -> np.ndarray:
    """First decision of each phase and the end, shape ``(phases + 1,)``: boundaries
    ``round(p * decisions / phases)``, i.e. equal durations snapped to decision intervals.
    :class:`PolicyError` if there are more phases than decisions."""
    if phases > decisions:
        raise PolicyError(f"oracle-schedule: PHASES={phases} but an episode has only {decisions} "
                          f"decision intervals; use PHASES <= {decisions}")
    return np.asarray([int(np.floor(p * decisions / phases + 0.5)) for p in range(phases + 1)], dtype=np.int64)


def phase_of_decisions(decisions: int, phases: int) -> np.ndarray:
    """The phase of every decision ``0 .. decisions - 1``, shape ``(decisions,)``."""
    starts = phase_starts(decisions, phases)
    return np.searchsorted(starts, np.arange(decisions), side="right") - 1


def stream_seed(seed: int) -> int:
    """The schedule search's random seed for the episode seeded ``seed`` (its own stream,
    distinct from the oracle constant's)."""
    h = hashlib.sha256(b"rovtune oracle-schedule\0" + int(seed).to_bytes(8, "little")).digest()
    return int.from_bytes(h[:8], "little")


def run_schedules(eng, seeds, schedules, phase_of) -> None:
    """Reset ``eng`` (autoreset disabled) to ``seeds`` and run each env's schedule
    ``(num_envs, phases, NUM_GAINS)``, decision ``k`` with the gains of phase ``phase_of[k]``;
    returns nothing, the metrics are :meth:`Engine.episode_metrics`."""
    per_phase = [np.ascontiguousarray(schedules[:, p, :]) for p in range(schedules.shape[1])]
    eng.reset(np.asarray(seeds, dtype=np.uint64), copy=False)
    for k in range(len(phase_of)):
        if eng.done().all():
            break
        eng.step_gains(per_phase[phase_of[k]], copy=False)


def _one_blas_thread():
    """A context that keeps BLAS/LAPACK (numpy's, used by ``cma``'s eigendecompositions) on one
    thread: its worker threads otherwise compete with the engine's for the cores and make a
    40-d CMA-ES update several times slower (same results either way)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def search_schedules(suite, seeds: Sequence[int], *, phases: int = DEFAULT_PHASES, budget: int = DEFAULT_BUDGET,
                     names: Sequence[str] = FUZZY_GAINS, popsize: int = POPSIZE, sigma0: float = SIGMA0,
                     oracle_budget: int = ORACLE_BUDGET, decision_periods: int = DECISION_PERIODS,
                     threads: int | None = None) -> dict[str, np.ndarray]:
    """The clairvoyant schedules of the episodes ``seeds`` (episode 0 of each stream).

    Returns ``schedules`` ``(n, phases, NUM_GAINS)``, ``objective`` ``(n,)`` (of the best
    schedule), ``oracle_gains`` ``(n, NUM_GAINS)`` and ``oracle_objective`` ``(n,)`` (the
    constant start point, the ``oracle`` policy's gains), ``phase_starts``
    ``(phases + 1,)`` (decision indices). ``objective <= oracle_objective`` always."""
    with _one_blas_thread():
        return _search(suite, [int(s) for s in seeds], int(phases), int(budget), tuple(names), int(popsize),
                       float(sigma0), int(oracle_budget), int(decision_periods), threads)


def _search(suite, seeds, phases, budget, names, popsize, sigma0, oracle_budget, decision_periods, threads):
    import rovtune as rt

    n, P = len(seeds), int(popsize)
    oracle = Oracle(oracle_budget, names=names)
    g0 = np.asarray(oracle.episode_gains(suite, seeds, threads=threads), dtype=np.float64).reshape(n, -1)
    eng = rt.Engine(suite, max(n, 1), threads=threads, autoreset="disabled", decision_periods=decision_periods)
    try:
        D = eng.max_decisions
        starts = phase_starts(D, phases)
        phase_of = phase_of_decisions(D, phases)
        space = GainSpace.from_engine(eng, names)
        best = np.repeat(g0[:, None, :], phases, axis=1)
        if n == 0:
            return {"schedules": best, "objective": np.zeros(0), "oracle_gains": g0,
                    "oracle_objective": np.zeros(0), "phase_starts": starts}
        # the constant schedule (the oracle's gains) first: the start point and a candidate
        run_schedules(eng, seeds, best, phase_of)
        f0 = objective_values(eng.episode_metrics(), suite)
    finally:
        eng.close()
    best_f = f0.copy()
    generations = (int(budget) - 1) // P
    if generations == 0:
        return {"schedules": best, "objective": best_f, "oracle_gains": g0, "oracle_objective": f0,
                "phase_starts": starts}
    d = space.dim
    x0 = np.tile(space.to_unit(g0), (1, phases))  # (n, phases * d), phase-major
    ess = [_SeededES(x0[i], sigma0, P, stream_seed(s)) for i, s in enumerate(seeds)]
    base = np.repeat(g0, P, axis=0)
    other = [i for i in range(g0.shape[1]) if i not in space.index]
    rep_seeds = np.repeat(np.asarray(seeds, dtype=np.uint64), P)
    eng = rt.Engine(suite, n * P, threads=threads, autoreset="disabled", decision_periods=decision_periods)
    try:
        for _ in range(generations):
            z = np.stack([es.ask() for es in ess])  # (n, P, phases * d)
            zz = z.reshape(n * P, phases, d)
            g = space.from_unit(zz)  # (n P, phases, NUM_GAINS); the gains not searched: the oracle's
            g[:, :, other] = base[:, None, other]
            run_schedules(eng, rep_seeds, g, phase_of)
            f = objective_values(eng.episode_metrics(), suite).reshape(n, P)
            for i, es in enumerate(ess):
                es.tell(z[i], f[i])
            k = np.argmin(f, axis=1)
            fk = f[np.arange(n), k]
            better = fk < best_f
            best_f = np.where(better, fk, best_f)
            gi = g.reshape(n, P, phases, -1)
            best[better] = gi[np.arange(n), k][better]
    finally:
        eng.close()
    return {"schedules": best, "objective": best_f, "oracle_gains": g0, "oracle_objective": f0,
            "phase_starts": starts}


class OracleSchedule(Policy):
    """``oracle-schedule[:PHASES[:BUDGET]]`` / ``oracle-schedule-ext[...]``: per episode, the
    clairvoyant piecewise-constant schedule of :func:`search_schedules`, replayed online.

    The harness calls :meth:`episode_gains` (which searches the batch's schedules and returns
    ``None``: the policy is online), then :meth:`start` and :meth:`act` every decision;
    ``act`` returns each env's gains of the phase of its current decision. ``start`` on an
    engine whose seeds were not searched (a direct call) searches them from
    :meth:`Engine.scenarios` (seeds below ``2**53``, episode 0 of each stream)."""

    output = "gains"

    def __init__(self, phases: int = DEFAULT_PHASES, budget: int = DEFAULT_BUDGET, *,
                 names: Sequence[str] = FUZZY_GAINS, popsize: int = POPSIZE, sigma0: float = SIGMA0,
                 oracle_budget: int = ORACLE_BUDGET, spec: str | None = None):
        kind = "oracle-schedule" if tuple(names) == FUZZY_GAINS else "oracle-schedule-ext"
        for what, v, lo in (("PHASES", phases, 1), ("BUDGET", budget, 1), ("popsize", popsize, 2)):
            if int(v) != v or v < lo:
                raise PolicyError(f"{kind}: {what} must be an integer >= {lo}, got {v!r}; forms: {FORMS}")
        if not 0.0 < float(sigma0) <= 1.0:
            raise PolicyError(f"{kind}: sigma0 must be in (0, 1], got {sigma0!r}")
        self.phases, self.budget, self.popsize = int(phases), int(budget), int(popsize)
        self.names = tuple(names)
        self.sigma0 = float(sigma0)
        self.oracle_budget = int(oracle_budget)
        self.generations = (self.budget - 1) // self.popsize
        default = self.phases == DEFAULT_PHASES and self.budget == DEFAULT_BUDGET
        self.spec = spec or (kind if default else f"{kind}:{self.phases}:{self.budget}")
        self._plan: dict[str, Any] | None = None  # the last batch searched (seeds, schedules)
        self._sched: np.ndarray | None = None
        self._phase_of: np.ndarray | None = None
        #: The last batch's :func:`search_schedules` result (for inspection and teacher targets).
        self.last_search: dict[str, np.ndarray] | None = None

    def __getstate__(self):
        st = dict(self.__dict__)
        st.update(_plan=None, _sched=None, _phase_of=None, last_search=None)
        return st

    def engine_kwargs(self) -> dict[str, Any]:
        return {"decision_periods": DECISION_PERIODS}

    def check_suite(self, suite) -> None:
        """:class:`PolicyError` if an episode of ``suite`` has fewer decisions than phases."""
        import rovtune as rt

        eng = rt.Engine(suite, 1, threads=1, decision_periods=DECISION_PERIODS)
        try:
            phase_starts(eng.max_decisions, self.phases)
        finally:
            eng.close()

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update(phases=self.phases, budget=self.budget, popsize=self.popsize, sigma0=self.sigma0,
                 generations=self.generations, searched=list(self.names),
                 schedule_simulations_per_episode=1 + self.generations * self.popsize,
                 oracle_budget=self.oracle_budget, decision_periods=DECISION_PERIODS,
                 method="per episode: the oracle constant, then CMA-ES over phases x gains started at it")
        return d

    def provenance(self) -> dict[str, str]:
        """The search's parameters (phases, budget, population, step, searched gains, oracle
        budget, decision periods): equal for specs that spell the defaults or not."""
        import json

        from rovtune.policies import sha256_hex

        d = self.describe()
        d.pop("spec")
        return {"search": sha256_hex(json.dumps(d, sort_keys=True).encode())}

    def _search(self, suite, seeds, threads):
        res = search_schedules(suite, seeds, phases=self.phases, budget=self.budget, names=self.names,
                               popsize=self.popsize, sigma0=self.sigma0, oracle_budget=self.oracle_budget,
                               threads=threads)
        self.last_search = res
        self._plan = {"seeds": np.asarray(seeds, dtype=np.uint64), "suite": suite.to_toml(),
                      "schedules": res["schedules"], "phase_starts": res["phase_starts"]}

    def episode_gains(self, suite, seeds, *, threads=None):
        """Search the schedules of ``seeds`` (kept for :meth:`start`); ``None``: online."""
        self._search(suite, [int(s) for s in seeds], threads)
        return None

    def start(self, engine, obs) -> None:
        if engine.decision_periods != DECISION_PERIODS:
            raise PolicyError(f"{self.spec}: needs decision_periods={DECISION_PERIODS}, the engine has "
                              f"{engine.decision_periods}")
        scen = engine.scenarios()
        plan = self._plan
        fseeds = np.asarray(scen["seed"], dtype=np.float64)
        if (plan is None or len(plan["seeds"]) != engine.num_envs
                or plan["suite"] != engine.suite.to_toml()
                or not np.array_equal(plan["seeds"].astype(np.float64), fseeds)):
            if np.any(np.asarray(scen["episode"]) != 0) or np.any(fseeds >= 2.0**53):
                raise PolicyError(f"{self.spec}: start() on an engine whose episodes were not searched needs "
                                  "episode 0 of streams with seeds < 2**53 (call episode_gains first)")
            self._search(engine.suite, [int(s) for s in fseeds], engine.threads)
            plan = self._plan
        self._sched = plan["schedules"]
        self._phase_of = phase_of_decisions(engine.max_decisions, self.phases)

    def act(self, engine, obs):
        if self._sched is None or len(self._sched) != engine.num_envs:
            raise PolicyError(f"{self.spec}: act() before start() of this engine")
        dec = np.minimum(np.asarray(engine.info()["decision"], dtype=np.int64), len(self._phase_of) - 1)
        ph = self._phase_of[dec]
        return np.ascontiguousarray(self._sched[np.arange(engine.num_envs), ph])


def parse_spec(kind: str, arg: str, spec: str) -> OracleSchedule:
    """The policy of ``oracle-schedule[:PHASES[:BUDGET]]`` (``kind`` with or without
    ``-ext``); :class:`PolicyError` naming the forms for anything else."""
    parts = arg.split(":") if arg else []
    if len(parts) > 2:
        raise PolicyError(f"{spec}: too many fields; forms: {FORMS}")
    vals = [DEFAULT_PHASES, DEFAULT_BUDGET]
    for i, (what, text) in enumerate(zip(("PHASES", "BUDGET"), parts)):
        try:
            vals[i] = int(text.strip())
        except ValueError:
            raise PolicyError(f"{spec}: {what} must be an integer, got {text!r}; forms: {FORMS}") from None
        if vals[i] < 1:
            raise PolicyError(f"{spec}: {what} must be >= 1, got {vals[i]}; forms: {FORMS}")
    names = FUZZY_GAINS if kind == "oracle-schedule" else FUZZY_GAINS + GUIDANCE_GAINS
    return OracleSchedule(vals[0], vals[1], names=names, spec=spec)
