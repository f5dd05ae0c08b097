"""Typed stub of ``rovtune._core``, the native (Rust, PyO3) module of rovtune.

Everything heavy happens here: vehicle dynamics, guidance, the hybrid fuzzy P+ID
controller, disturbances, metrics, scenario sampling, and stepping of thousands
of environments at once with the interpreter lock released.

Conventions (see ``docs/model.md``):

* SI units and radians everywhere; NED horizontal plane (``x`` north, ``y`` east,
  heading ``psi`` from north, positive clockwise).
* A *gain vector* has :data:`NUM_GAINS` entries in the order of :data:`GAIN_NAMES`.
* Episode ``j`` of an environment seeded with ``seed`` draws its scenario and its noise
  from a stream that depends only on ``(seed, j)``: results never depend on the
  batch size, the position of the environment in the batch or the thread count.
* Arrays returned by :class:`Engine` methods are fresh copies unless stated otherwise.
* Bad input raises a subclass of :class:`RovtuneError`; the message names the offending
  field or argument and the engine state is left unchanged.
"""

from typing import Any, Literal, Mapping, Sequence, overload

import numpy as np
from numpy.typing import NDArray

__version__: str
#: Id of this engine build's floating-point results, ``VERSION+RESULTS_HASH.ARCH``: changes
#: whenever results change (``docs/CONVENTIONS.md``, "Engine build id"); part of a run's
#: identity.
ENGINE_BUILD_ID: str

#: Order of the entries of a gain vector: fuzzy ``K``, ``lambda``, ``Ge`` (rad),
#: ``Gu``; PID ``Kp``, ``KI``, ``KD``; guidance ``k_N`` (1/m), ``psi_l`` (rad).
GAIN_NAMES: tuple[str, ...]
NUM_GAINS: int
#: Episode metrics, in order (docs/model.md section 8 names, then extras): ``iae_cross_track``,
#: ``rms_cross_track``, ``max_cross_track``, ``iae_along_track``, ``rms_heading_error``,
#: ``rudder_effort``, ``rudder_variation``, ``saturation_fraction``, ``converge_time``
#: (NaN when the vehicle never converged), ``success`` (1.0 / 0.0), ``diverged``
#: (1.0 / 0.0), ``duration`` (s simulated), ``certified_fraction``.
METRIC_NAMES: tuple[str, ...]
#: What ``Engine.step(..., episodes=True)`` returns as its fifth element: ``(ended,
#: metrics (len(METRIC_NAMES), num_envs), end_reason (uint8), started, scenario
#: (len(SCENARIO_NAMES), num_envs), seed (uint64), episode (uint64), final_obs)``.
EpisodeBuffers = tuple[
    NDArray[np.bool_],
    NDArray[np.float64],
    NDArray[np.uint8],
    NDArray[np.bool_],
    NDArray[np.float64],
    NDArray[np.uint64],
    NDArray[np.uint64],
    NDArray[np.float32],
]
#: Per-episode scenario parameters returned by :meth:`Engine.scenarios` (all float64;
#: ``path_kind`` is an index into :data:`PATH_KINDS`).
SCENARIO_NAMES: tuple[str, ...]
#: Path kinds: ``("circle", "line", "lawnmower", "sinusoid", "spline")``.
PATH_KINDS: tuple[str, ...]
#: Names of the observation entries (see the environment docstring for units/scales).
OBS_NAMES: tuple[str, ...]
#: Unit of each observation entry's value before scaling (parallel to :data:`OBS_NAMES`).
OBS_UNITS: tuple[str, ...]
#: Scale of each observation entry: entry = value / scale, then clamped to [-10, 10].
OBS_SCALES: tuple[float, ...]
#: What each observation entry is (parallel to :data:`OBS_NAMES`).
OBS_DESCRIPTIONS: tuple[str, ...]
#: Keys of the per-sample trace returned by :func:`trace_episode`.
TRACE_NAMES: tuple[str, ...]
#: Reasons an episode ended, index = code in ``Engine.info()["end_reason"]``:
#: ``("running", "time_limit", "corridor", "non_finite")``.
END_REASONS: tuple[str, ...]

class RovtuneError(Exception):
    """Base class of every error raised by rovtune's native module."""

class ConfigError(RovtuneError, ValueError):
    """Invalid configuration: vehicle file, suite file, reset option, engine argument.

    The message names the field (and the file, where there is one)."""

class ActionError(RovtuneError, ValueError):
    """Invalid action or gain array: wrong shape or dtype, non-contiguous, NaN or inf."""

class StateError(RovtuneError, RuntimeError):
    """Call not valid in the current state (step before reset, use after close)."""

def builtin_vehicles() -> list[str]:
    """Names of the vehicle parameter files shipped with rovtune (``remus100``, ...)."""

def builtin_suites() -> list[str]:
    """Names of the shipped scenario suites (``paper``, ``train``, ``test``, ``stress``)."""

def paper_gains() -> NDArray[np.float64]:
    """The paper's settings as a gain vector (``K=5, lambda=0.9, Ge=10 deg, Gu=0.35,
    Kp=2, KI=1, KD=2.2, k_N=0.3, psi_l=pi/2``)."""

class Vehicle:
    """A validated vehicle parameter set (docs/model.md section 2)."""

    @staticmethod
    def builtin(name: str) -> Vehicle: ...
    @staticmethod
    def load(path: str) -> Vehicle:
        """Load and validate a TOML vehicle file; :class:`ConfigError` names field and file."""
    @staticmethod
    def from_toml(text: str, source: str = "<string>") -> Vehicle: ...
    @property
    def name(self) -> str: ...
    def params(self) -> dict[str, float]:
        """All coefficients by name (``m``, ``Izz``, ``X_udot``, ..., ``rudder_limit``)."""
    def to_toml(self) -> str: ...

class Suite:
    """A scenario distribution (ranges of docs/model.md section 9) plus episode count and base seed.

    Episode ``i`` of a suite evaluation uses seed ``base_seed + i``."""

    @staticmethod
    def builtin(name: str) -> Suite: ...
    @staticmethod
    def load(path: str) -> Suite:
        """Load and validate a suite TOML file; :class:`ConfigError` names field and file.
        Missing fields take their defaults (:meth:`schema`, docs/suites.md)."""
    @staticmethod
    def from_toml(text: str, source: str = "<string>") -> Suite: ...
    @property
    def name(self) -> str: ...
    @property
    def episodes(self) -> int: ...
    @property
    def base_seed(self) -> int: ...
    @property
    def duration(self) -> float:
        """Episode length in seconds."""
    @property
    def control_period(self) -> float: ...
    def with_overrides(self, overrides: Mapping[str, Any]) -> Suite:
        """A copy with fields replaced. Keys are dotted suite paths, e.g.
        ``{"speed.u_cmd": 1.5, "current.speed": [0.0, 0.3], "path.kinds": ["circle"],
        "paper_mode": True, "vehicle": "bluerov2_heavy", "episodes": 10}``; a number sets a
        range to a point. Unknown keys, wrong types and ``low > high`` raise ConfigError."""
    def to_dict(self) -> dict[str, Any]:
        """The suite's fields as written (``vehicle`` as given: a name, a path or a table)."""
    def sample(self, seed: int, episode: int = 0) -> dict[str, float]:
        """The scenario parameters (``SCENARIO_NAMES``) episode ``episode`` of a stream
        seeded with ``seed`` would get (``speed_step_time`` is NaN when the speed does not
        step). Any ``episode`` in ``[0, 2**64)`` is drawn directly; out-of-range seeds or
        episodes are ``ConfigError`` (a ``ValueError``) naming the value."""
    @property
    def vehicle(self) -> Vehicle: ...
    def to_toml(self) -> str:
        """The suite as TOML, fields as written, except that a vehicle that came from a file
        is embedded as a ``[vehicle]`` table of its parameters (a built-in vehicle stays a
        name): it loads the same vehicle from any directory, and is what pickles, copies and
        engine snapshots carry."""
    def resolved_toml(self) -> str:
        """The suite's full resolved content as TOML, the vehicle's parameters always
        embedded as a ``[vehicle]`` table: hash it for a run's identity."""
    @staticmethod
    def schema() -> list[dict[str, str]]:
        """Every suite file field: ``{"path", "unit", "range", "default", "meaning"}`` (the
        default as a TOML value). Missing fields take their default; unknown fields are all
        reported in one ConfigError."""
    @staticmethod
    def schema_markdown() -> str:
        """The field table of docs/suites.md (Markdown), generated from :meth:`schema`."""
    @staticmethod
    def template() -> str:
        """A commented suite file with every field at its default (``rovtune suite init``)."""

class Engine:
    """``num_envs`` environments of one suite, stepped together in Rust.

    Arguments (all keyword except ``suite`` and ``num_envs``):

    * ``threads``: worker threads (``None``: all cores; ``1``: serial, no thread pool).
    * ``decision_periods``: control periods per :meth:`step` (default 10 = 1 s).
    * ``action_mode``: ``"absolute"`` (4 actions map onto the ``K, lambda, Ge, Gu`` ranges),
      ``"residual"`` (4 actions move the normalised gains around the paper's values by at
      most ``residual_scale``), ``"extended"`` (9 actions: all of ``GAIN_NAMES``).
    * ``gain_ranges``: ``{name: (low, high)}`` overriding the default ranges.
    * ``residual_scale``: float in (0, 2], default 0.5.
    * ``controller``: ``"fuzzy"`` (hybrid fuzzy P+ID) or ``"pid"`` (eq. 8, K/lambda/Ge/Gu unused).
    * ``autoreset``: ``"next_step"``, ``"same_step"`` or ``"disabled"`` (Gymnasium semantics).
    * ``reward_weights``: ``{"cross_track": 1.0, "heading": 0.1, "rudder": 0.01,
      "divergence": 1.0}`` overrides.
    * ``project_certified``: move mapped actions towards the paper gains (bisection in
      normalised coordinates) until the stability certificate holds (``docs/stability.md``).

    ``reset`` and ``step`` return arrays of their own by default: they write their outputs
    straight into arrays allocated for the call (no copy is made). With ``copy=False`` they
    return the engine's own buffers instead, allocated once and overwritten by the next call
    with ``copy=False`` (zero-copy; calls with ``copy=True`` leave them alone).

    Memory is checked before anything is allocated: a batch that does not fit (state, scenario
    records, path buffers for the suite's longest path, output buffers; see
    ``docs/CONVENTIONS.md``, "Memory") raises ``MemoryError`` naming the bytes needed
    (``ROVTUNE_MEMORY_LIMIT``, a byte count, caps what counts as available).

    Long calls stop on Ctrl-C with ``KeyboardInterrupt`` (signals are checked between groups
    of blocks): an interrupted ``run_gains`` leaves every env at a control-period boundary and
    a second ``run_gains`` finishes with the same results; after an interrupted ``step`` or
    ``reset`` some envs have advanced and others not, and ``step`` raises ``StateError`` until
    a ``reset`` completes.
    """

    def __init__(
        self,
        suite: Suite,
        num_envs: int,
        *,
        threads: int | None = None,
        decision_periods: int = 10,
        action_mode: Literal["absolute", "residual", "extended"] = "absolute",
        gain_ranges: Mapping[str, Sequence[float]] | None = None,
        residual_scale: float = 0.5,
        controller: Literal["fuzzy", "pid"] = "fuzzy",
        autoreset: Literal["next_step", "same_step", "disabled"] = "next_step",
        reward_weights: Mapping[str, float] | None = None,
        project_certified: bool = False,
    ) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def act_dim(self) -> int: ...
    @property
    def threads(self) -> int: ...
    @property
    def suite(self) -> Suite: ...
    @property
    def decision_periods(self) -> int: ...
    @property
    def control_steps(self) -> int:
        """Control periods simulated so far, summed over the envs (a reset-only step or the idle
        rest of a decision after an episode ended counts nothing): what benchmarks divide by time."""
    @property
    def max_decisions(self) -> int:
        """Decision steps in a full-length episode (``ceil(duration / (T * decision_periods))``)."""
    def gain_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(low, high) of every gain, shape ``(NUM_GAINS,)`` each."""
    def set_suite(self, suite: Suite) -> None:
        """Use ``suite`` for every episode started from now on (running episodes go on)."""
    def config(self) -> dict[str, Any]:
        """The constructor arguments (for pickling and saving)."""
    def reset(
        self,
        seeds: NDArray[np.uint64] | Sequence[int] | None = None,
        mask: NDArray[np.bool_] | None = None,
        *,
        copy: bool = True,
    ) -> NDArray[np.float32]:
        """Start a new episode in the environments selected by ``mask`` (default all).

        ``seeds[i]`` (shape ``(num_envs,)``) restarts env ``i``'s stream at episode 0 with
        that seed; without seeds each env goes on to the next episode of its stream.
        Returns the observations of every env, shape ``(num_envs, obs_dim)``: the first of
        its new episode for the envs selected, the one at its current state (as
        :meth:`observe`) for the others."""
    @overload
    def step(
        self, actions: NDArray[np.float32] | NDArray[np.float64], *, copy: bool = True, episodes: Literal[False] = False
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], NDArray[np.bool_]]: ...
    @overload
    def step(
        self, actions: NDArray[np.float32] | NDArray[np.float64], *, copy: bool = True, episodes: Literal[True]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], NDArray[np.bool_], EpisodeBuffers]: ...
    def step(
        self, actions: NDArray[np.float32] | NDArray[np.float64], *, copy: bool = True, episodes: bool = False
    ) -> tuple[Any, ...]:
        """Apply actions (shape ``(num_envs, act_dim)``, values in [-1, 1] after clipping,
        NaN/inf rejected) and simulate ``decision_periods`` control periods.

        Returns ``(obs, reward, terminated, truncated)``. Autoreset follows ``autoreset``:
        ``next_step``: an env that was done at the previous call is reset instead of
        stepped (its action ignored, reward 0, not done); ``same_step``: an env that ends
        is reset at once, its last observation is in :meth:`final_obs`; ``disabled``:
        finished envs stay finished (further steps leave them unchanged) until
        :meth:`reset` with a mask.

        With ``episodes=True`` the same call also returns, as a fifth element, the
        engine-owned buffers ``(ended, metrics, end_reason, started, scenario, seed,
        episode, final_obs)`` (see :data:`EpisodeBuffers`), rewritten by every such step
        (never copied: copy what you keep). ``ended[i]``: env ``i``'s episode ended in this
        step; for those envs ``metrics[:, i]`` (``METRIC_NAMES`` rows) are the episode's
        metrics, ``end_reason[i]`` its ``END_REASONS`` code and (same_step)
        ``final_obs[i]`` its last observation. ``started[i]``: env ``i`` began a new episode
        in this step (autoreset); for those ``scenario[:, i]`` (``SCENARIO_NAMES`` rows),
        ``seed[i]`` and ``episode[i]`` describe it. Other entries hold stale values."""
    def step_gains(
        self, gains: NDArray[np.float64], *, copy: bool = True, episodes: bool = False
    ) -> tuple[Any, ...]:
        """As :meth:`step` but with absolute gain vectors, shape ``(num_envs, NUM_GAINS)``
        (no action mapping, no clipping; invalid gains, e.g. ``Ge <= 0``, raise ActionError)."""
    def run_gains(self, gains: NDArray[np.float64]) -> None:
        """With autoreset disabled: hold ``gains`` fixed and simulate every env to the end
        of its episode (fast path for fixed-gain evaluation)."""
    def observe(self) -> NDArray[np.float32]:
        """Observations of every env at its current state (no state change)."""
    @property
    def forked(self) -> bool:
        """True when the process forked after the thread pool started: the engine then runs
        serially (rayon's threads do not survive ``fork``)."""
    @property
    def control_period(self) -> float: ...
    @staticmethod
    def state_bytes_per_env() -> int:
        """Bytes of simulation state per environment (without its path)."""
    def final_obs(self) -> NDArray[np.float32]:
        """Last observation of the envs that ended in the last step (same_step mode)."""
    def done(self) -> NDArray[np.bool_]:
        """Whether each env's current episode has ended."""
    def episode_metrics(self) -> dict[str, NDArray[np.float64]]:
        """Metrics (``METRIC_NAMES``) of each env's most recently *ended* episode
        (NaN where none has ended yet)."""
    def running_metrics(self) -> dict[str, NDArray[np.float64]]:
        """Metrics of each env's current episode so far."""
    def scenarios(self) -> dict[str, NDArray[np.float64]]:
        """Scenario parameters (``SCENARIO_NAMES``) of each env's current episode, plus
        ``seed`` and ``episode`` (index in the stream)."""
    def info(self) -> dict[str, NDArray[Any]]:
        """Per-env step information: ``time`` (s), ``decision`` (int), ``end_reason``
        (int, see ``END_REASONS``; of the current episode), ``last_end_reason`` (why the most recently
        ended episode ended: use it with same-step autoreset), ``certified`` (bool), ``gains``
        ((N, NUM_GAINS))."""
    def state(self) -> dict[str, NDArray[np.float64]]:
        """Current state: ``x, y, psi, u, v, r, s, l_t, l_n, heading_error, u_cmd,
        current_x, current_y, time``."""
    def gains(self) -> NDArray[np.float64]:
        """Gains in use, shape ``(num_envs, NUM_GAINS)``."""
    def map_actions(self, actions: NDArray[np.float64]) -> NDArray[np.float64]:
        """The gain vectors the action mapping gives for ``actions`` (no state change)."""
    def path_points(self, env: int, n: int = 256) -> NDArray[np.float64]:
        """``n`` points ``(x, y)`` along env ``env``'s current path, shape ``(n, 2)``."""
    def close(self) -> None:
        """Release the thread pool; later state-changing calls (``reset``, ``step``,
        ``step_gains``, ``run_gains``, ``set_suite``) raise StateError, reads of the final state
        (``observe``, ``state``, ``info``, ``episode_metrics``, ...) still work, and pickling a
        closed engine gives an open copy. Safe to call twice."""
    def __getstate__(self) -> bytes: ...
    def __setstate__(self, state: bytes) -> None: ...

def loop_verdict(
    vehicle: Vehicle,
    gains: NDArray[np.float64] | Sequence[float] | None = None,
    *,
    controller: Literal["fuzzy", "pid"] = "fuzzy",
    control_period: float = 0.1,
    speed: tuple[float, float] = (1.5, 1.5),
    curvature: tuple[float, float] = (0.0, 0.0),
    paper_force: float = 1.0,
    start: tuple[float, float] = (0.2, 0.02),
    settle_time: float = 70.0,
    settle_bound: float = 0.5,
) -> dict[str, Any]:
    """The loop certificate (docs/stability.md, "The loop certificate") for the nine
    ``gains`` (default :func:`paper_gains`): whether every trajectory of the sampled
    path-following loop from the start box ``|l_n| <= start[0]`` m, ``|theta| <= start[1]``
    rad stays bounded and keeps ``|l_n| <= settle_bound`` from ``settle_time`` on, at the
    ends and midpoints of the ``speed`` (m/s) and path ``curvature`` (1/m, magnitude) ranges,
    under the paper's disturbance at scale ``paper_force`` (0 for none), and the engine's
    own plant settles from the box's corners and centre.

    Returns ``certified`` (bool), ``verdict`` (``"certified"``, ``"refuted"`` by the model's
    simulation, ``"refuted_by_engine"``, ``"unbounded"``, ``"not_settled"`` or
    ``"no_equilibrium"``), ``speed`` and ``curvature`` of the operating point that failed,
    ``start`` (the refuting start ``(l_n, theta)``) and ``bound`` (the best bound proven for
    ``not_settled``), ``None`` where they do not apply. Invalid gains are an
    :class:`ActionError`, an invalid envelope a :class:`ConfigError` naming the argument. Takes
    about 45 ms (tens of ms for gains that reach the proof, a few for refuted ones)."""

def trace_episode(
    suite: Suite,
    seed: int,
    gains: NDArray[np.float64] | None = None,
    *,
    controller: Literal["fuzzy", "pid"] = "fuzzy",
    episode: int = 0,
) -> dict[str, Any]:
    """Simulate one episode with fixed gains (default :func:`paper_gains`) and return the
    per-sample trace (``TRACE_NAMES``: ``t, x, y, psi, u, v, r, s, l_t, l_n, psi_sf,
    kappa, beta, psi_ws, psi_a, heading_error, e_dot, integral, o, rudder, tau_x, V_t,
    current_x, current_y, u_cmd``, one value per recorded control period, sampled before
    integrating) plus ``metrics`` (a dict of floats, ``METRIC_NAMES``).

    Episode ``episode`` of stream ``seed`` is drawn directly from ``(seed, episode)``: any
    index in ``[0, 2**64)`` costs the same. A negative or too large ``seed``/``episode`` is a
    ``ConfigError`` (a ``ValueError``); a trace that does not fit in memory is
    ``MemoryError``; Ctrl-C stops a long trace with ``KeyboardInterrupt``."""
