"""Gain policies: one small interface shared by the harness, the CLI and user code.

A *policy* decides the controller gains of a batch of environments of one
:class:`rovtune.Engine`. There are two shapes:

* **constant per episode** (``paper``, ``pid``, ``optimized``, ``oracle``): the policy
  returns one gain vector per episode from :meth:`Policy.episode_gains` and the harness
  runs the whole episode on the engine's fast path (:meth:`Engine.run_gains`);
* **online** (``schedule``, ``sb3``): :meth:`Policy.episode_gains` returns ``None`` and
  the harness calls :meth:`Policy.act` once per decision interval; ``act`` returns gain
  vectors (``output == "gains"``, fed to :meth:`Engine.step_gains`) or actions in
  ``[-1, 1]`` (``output == "actions"``, fed to :meth:`Engine.step`).

Policies are built from spec strings with :func:`make_policy`::

    paper                         the paper's fixed settings (fuzzy P+ID)
    pid                           conventional PID, eq. 8 (engine controller "pid")
    optimized[:PATH.json]         fixed fuzzy gains from a JSON file (``rovtune tune`` output;
                                  default: the shipped CMA-ES result in rovtune/data)
    schedule[:TABLE.json|TABLE.toml]
                                  gain table over (commanded speed, current speed) bins with
                                  bilinear interpolation (default: the shipped optimised table
                                  in rovtune/data)
    schedule:FILE.py:FUNC         a Python callable ``FUNC(u_cmd, current_speed) -> gains``
    schedule:MODULE:FUNC          from a file (no PYTHONPATH needed) or an importable module
    policy:FILE.py:CLASS          any :class:`Policy` subclass (constant or online), built
    policy:MODULE:CLASS           with no arguments
    oracle[:BUDGET]               per-episode best constant K, lambda, Ge, Gu (CMA-ES with
                                  knowledge of the episode, BUDGET simulations per episode)
    oracle-ext[:BUDGET]           the same, also searching k_N and psi_l
    oracle-schedule[:PHASES[:BUDGET]]
    oracle-schedule-ext[:PHASES[:BUDGET]]
                                  per-episode clairvoyant piecewise-constant schedule (PHASES
                                  equal phases, CMA-ES started at the oracle constant,
                                  :mod:`rovtune.oracle_schedule`)
    sb3:FOLDER | sb3:NAME         a trained stable-baselines3 model folder in the safe format
                                  (:mod:`rovtune.model_io`), or a model shipped with the
                                  package by name (``sb3:ppo_fuzzy_tuner``, :mod:`rovtune.zoo`);
                                  pickled SB3 folders only with ``trust=True``

``schedule:FILE.py`` and ``policy:FILE.py`` *run that file*: code by the user's explicit
choice (docs/security.md). Every policy reports :meth:`Policy.provenance`, content digests of
what determines its actions.

Gain vectors always have :data:`rovtune.NUM_GAINS` entries in the order of
:data:`rovtune.GAIN_NAMES`; gains a file does not mention keep the paper's values.

User code may subclass :class:`Policy` directly and pass the object to
:func:`rovtune.harness.evaluate`; it must be picklable for the Ray backend.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import os
import re
from pathlib import Path
from typing import Any, Callable, Sequence

from rovtune.objective import objective_values  # the oracle optimises the tuning objective
from rovtune.outputs import load_json, sha256_file
from rovtune.outputs import sha256_text as sha256_hex  # bytes or text -> 64 hex characters

DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_OPTIMIZED = DATA_DIR / "optimized_gains.json"
DEFAULT_SCHEDULE = DATA_DIR / "schedule_default.json"

#: The gains the fuzzy tuning problem (docs/model.md section 9) controls.
FUZZY_GAINS = ("K", "lambda", "Ge", "Gu")
#: Guidance gains added by the ``-ext`` variants.
GUIDANCE_GAINS = ("k_N", "psi_l")
#: Gains searched on a linear scale (all others: log scale).
LINEAR_GAINS = ("lambda", "psi_l")

#: Default per-episode simulation budget of the oracle (stated in every output).
ORACLE_BUDGET = 100
#: CMA-ES population size of the oracle (per episode and generation).
ORACLE_POPSIZE = 8


class PolicyError(ValueError):
    """A policy spec or policy file is invalid; the message names the culprit."""


# --------------------------------------------------------------------------- helpers


def _core():
    import rovtune

    return rovtune


def gain_index(name: str) -> int:
    """Index of gain ``name`` in a gain vector."""
    names = _core().GAIN_NAMES
    try:
        return names.index(name)
    except ValueError:
        raise PolicyError(f"unknown gain {name!r}; gains are {', '.join(names)}") from None


def gains_from_mapping(values: dict[str, Any], source: str):
    """A full gain vector from ``{name: value}`` (missing names: paper values)."""
    import numpy as np

    g = np.array(_core().paper_gains(), dtype=np.float64)
    for k, v in values.items():
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise PolicyError(f"{source}: gain {k!r} must be a number, got {v!r}") from None
        if not math.isfinite(fv):
            raise PolicyError(f"{source}: gain {k!r} must be finite, got {v!r}")
        g[gain_index(k)] = fv
    return g


class GainSpace:
    """A box of gains, normalised to ``[0, 1]^d`` (log scale except ``lambda``, ``psi_l``).

    ``low``/``high`` come from :meth:`Engine.gain_bounds` of the engine the search runs
    on (the docs/model.md section 9 ranges unless ``gain_ranges`` overrides them)."""

    def __init__(self, names: Sequence[str], low, high):
        import numpy as np

        self.names = tuple(names)
        self.index = [gain_index(n) for n in self.names]
        self.low = np.asarray([low[i] for i in self.index], dtype=np.float64)
        self.high = np.asarray([high[i] for i in self.index], dtype=np.float64)
        self.log = np.array([n not in LINEAR_GAINS for n in self.names])
        bad = [
            n
            for n, lo, hi, lg in zip(self.names, self.low, self.high, self.log)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) or (lg and lo <= 0)
        ]
        if bad:
            raise PolicyError(f"gain bounds unusable for search: {bad} (low={self.low}, high={self.high})")

    @classmethod
    def from_engine(cls, engine, names: Sequence[str] = FUZZY_GAINS) -> "GainSpace":
        lo, hi = engine.gain_bounds()
        return cls(names, lo, hi)

    @property
    def dim(self) -> int:
        return len(self.names)

    def to_unit(self, gains):
        """Normalise full gain vectors ``(..., NUM_GAINS)`` to ``(..., d)`` (clipped)."""
        import numpy as np

        g = np.asarray(gains, dtype=np.float64)[..., self.index]
        g = np.clip(g, self.low, self.high)
        lo, hi = self._scaled(self.low), self._scaled(self.high)
        return (self._scaled(g) - lo) / (hi - lo)

    def _scaled(self, v):
        import numpy as np

        v = np.asarray(v, dtype=np.float64)
        return np.where(self.log, np.log(np.where(self.log, v, 1.0)), v)

    def from_unit(self, z, base=None):
        """Full gain vectors from unit coordinates ``(..., d)``; other gains from ``base``
        (default: the paper's)."""
        import numpy as np

        z = np.clip(np.asarray(z, dtype=np.float64), 0.0, 1.0)
        lo, hi = self._scaled(self.low), self._scaled(self.high)
        v = lo + z * (hi - lo)
        vals = np.where(self.log, np.exp(np.where(self.log, v, 0.0)), v)
        base = _core().paper_gains() if base is None else np.asarray(base, dtype=np.float64)
        out = np.broadcast_to(base, z.shape[:-1] + (len(base),)).copy()
        out[..., self.index] = vals
        return out


def array_digest(*arrays) -> str:
    """sha256 of float64 arrays (shape and little-endian bytes of each, in order)."""
    import numpy as np

    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a, dtype="<f8"))
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def current_speed(state: dict):
    """Current speed (m/s) from :meth:`Engine.state` (``current_x``, ``current_y``)."""
    import numpy as np

    return np.hypot(state["current_x"], state["current_y"])


# --------------------------------------------------------------------------- interface


class Policy:
    """Base class of every gain policy.

    Attributes: ``spec`` (the spec string that rebuilds it), ``controller`` (the engine's
    ``controller`` argument), ``output`` (``"gains"`` or ``"actions"`` for online
    policies). Subclasses override :meth:`episode_gains` (constant policies) or
    :meth:`act` (online policies)."""

    spec: str = "policy"
    controller: str = "fuzzy"
    output: str = "gains"

    def engine_kwargs(self) -> dict[str, Any]:
        """Extra :class:`Engine` keyword arguments this policy needs (``action_mode``,
        ``decision_periods``, ...)."""
        return {}

    def check_suite(self, suite) -> None:
        """Raise :class:`PolicyError` if the policy cannot run on ``suite`` (an argument that
        depends on it, e.g. more ``oracle-schedule`` phases than an episode has decisions).
        The harness calls it before it writes anything."""

    def describe(self) -> dict[str, Any]:
        """A JSON-able description written to ``run.json`` and summaries."""
        return {"spec": self.spec, "controller": self.controller}

    def provenance(self) -> dict[str, str]:
        """Content digests (sha256 hex) of everything that determines this policy's actions,
        keyed by what they digest; written to ``run.json`` so that a resumed or compared run
        is identified by content, not by file names. The default digests
        :meth:`describe` (``json.dumps(..., sort_keys=True)``); subclasses whose actions
        depend on more than their description (files, weights, code) override it."""
        text = json.dumps(self.describe(), sort_keys=True, default=str)
        return {"describe": sha256_hex(text.encode())}

    def episode_gains(self, suite, seeds, *, threads: int | None = None):
        """Constant gains for the episodes ``seeds`` (episode 0 of each stream), shape
        ``(len(seeds), NUM_GAINS)``, or ``None`` for an online policy."""
        return None

    def start(self, engine, obs) -> None:
        """Called after :meth:`Engine.reset` of a batch, before the first :meth:`act`."""

    def act(self, engine, obs):
        """Gains ``(num_envs, NUM_GAINS)`` or actions ``(num_envs, act_dim)`` for the next
        decision interval. ``obs`` is the engine's last observation."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.spec}>"


class FixedGains(Policy):
    """The same gain vector for every episode (``paper``, ``pid``, ``optimized``)."""

    def __init__(self, gains, *, spec: str, controller: str = "fuzzy", meta: dict | None = None):
        import numpy as np

        self.gains = np.asarray(gains, dtype=np.float64).copy()
        if self.gains.shape != (_core().NUM_GAINS,):
            raise PolicyError(f"{spec}: gain vector must have {_core().NUM_GAINS} entries")
        self.spec = spec
        self.controller = controller
        self.meta = meta or {}

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d["gains"] = dict(zip(_core().GAIN_NAMES, map(float, self.gains)))
        d.update({k: v for k, v in self.meta.items() if k not in d})
        return d

    def provenance(self) -> dict[str, str]:
        """The gain values (float64 bytes) and the controller."""
        return {"gains": array_digest(self.gains), "controller": sha256_hex(self.controller.encode())}

    def episode_gains(self, suite, seeds, *, threads=None):
        import numpy as np

        return np.tile(self.gains, (len(seeds), 1))


def load_gains_json(path: str | os.PathLike):
    """Gain vector and metadata from a JSON file: ``{"gains": {"K": ..., ...}}`` (names
    of ``GAIN_NAMES``; missing: paper values) or ``{"gain_vector": [...]}``."""
    import numpy as np

    p = Path(path)
    try:
        data = load_json(p, PolicyError)
    except FileNotFoundError as e:
        raise PolicyError(f"cannot read gains file {p}: {e.strerror}") from None
    if not isinstance(data, dict):
        raise PolicyError(f"{p}: expected a JSON object with 'gains'")
    if "gains" in data and isinstance(data["gains"], dict):
        g = gains_from_mapping(data["gains"], str(p))
    elif "gain_vector" in data:
        g = np.asarray(data["gain_vector"], dtype=np.float64)
        if g.shape != (_core().NUM_GAINS,) or not np.isfinite(g).all():
            raise PolicyError(f"{p}: 'gain_vector' must be {_core().NUM_GAINS} finite numbers")
    else:
        raise PolicyError(f"{p}: expected a 'gains' object ({{'K': ..., 'Gu': ...}})")
    meta = {k: data[k] for k in ("method", "suite", "budget", "objective") if k in data}
    return g, meta


# --------------------------------------------------------------------------- schedules


class ScheduleTable(Policy):
    """Gain schedule: gains at the nodes of a (commanded speed, current speed) grid,
    bilinearly interpolated (clamped at the edges) from the measured ``u_cmd`` and current
    speed at every decision.

    File format (JSON; TOML has the same keys, ``[gains]`` as a table)::

        {"u_cmd": [1.0, 1.5, 2.0],              # m/s, increasing
         "current_speed": [0.0, 0.25, 0.5],     # m/s, increasing
         "gains": {"K": [[...], ...], ...}}     # gains[name][i][j] at u_cmd[i], current[j]

    Angles are in radians (``Ge``, ``psi_l``). A gain may also be a single number
    (the same at every node); gains not listed keep the paper's values.
    """

    def __init__(self, u_nodes, c_nodes, table, *, spec: str = "schedule", meta: dict | None = None):
        import numpy as np

        self.u_nodes = np.asarray(u_nodes, dtype=np.float64)
        self.c_nodes = np.asarray(c_nodes, dtype=np.float64)
        self.table = np.asarray(table, dtype=np.float64)  # (nu, nc, NUM_GAINS)
        self.spec = spec
        self.meta = meta or {}
        nu, nc = len(self.u_nodes), len(self.c_nodes)
        if nu < 1 or nc < 1 or self.table.shape != (nu, nc, _core().NUM_GAINS):
            raise PolicyError(f"{spec}: table shape {self.table.shape} does not match the grid ({nu}, {nc})")
        for name, nodes in (("u_cmd", self.u_nodes), ("current_speed", self.c_nodes)):
            if not np.isfinite(nodes).all() or np.any(np.diff(nodes) <= 0):
                raise PolicyError(f"{spec}: {name} nodes must be finite and strictly increasing")
        if not np.isfinite(self.table).all():
            raise PolicyError(f"{spec}: gains must be finite")
        ge = self.table[..., gain_index("Ge")]
        if np.any(ge <= 0):
            raise PolicyError(f"{spec}: Ge must be > 0 at every node")

    @staticmethod
    def _weights(nodes, x):
        import numpy as np

        n = len(nodes)
        if n == 1:
            z = np.zeros(len(x), dtype=np.intp)
            return z, z, np.zeros(len(x))
        xc = np.clip(x, nodes[0], nodes[-1])
        i = np.clip(np.searchsorted(nodes, xc, side="right") - 1, 0, n - 2)
        w = (xc - nodes[i]) / (nodes[i + 1] - nodes[i])
        return i, i + 1, w

    def lookup(self, u_cmd, cur_speed):
        """Interpolated gain vectors, shape ``(n, NUM_GAINS)``."""
        import numpy as np

        u_cmd = np.asarray(u_cmd, dtype=np.float64)
        cur_speed = np.asarray(cur_speed, dtype=np.float64)
        i0, i1, wu = self._weights(self.u_nodes, u_cmd)
        j0, j1, wc = self._weights(self.c_nodes, cur_speed)
        t = self.table
        wu, wc = wu[:, None], wc[:, None]
        return (
            (1 - wu) * (1 - wc) * t[i0, j0]
            + (1 - wu) * wc * t[i0, j1]
            + wu * (1 - wc) * t[i1, j0]
            + wu * wc * t[i1, j1]
        )

    def act(self, engine, obs):
        st = engine.state()
        return self.lookup(st["u_cmd"], current_speed(st))

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update({k: v for k, v in self.meta.items() if k not in d})
        return d

    def provenance(self) -> dict[str, str]:
        """The grid nodes and the gain table (float64 bytes)."""
        return {"schedule_table": array_digest(self.u_nodes, self.c_nodes, self.table)}

    def to_dict(self) -> dict[str, Any]:
        """The table in file format (every gain of ``GAIN_NAMES``)."""
        names = _core().GAIN_NAMES
        return {
            "u_cmd": [float(v) for v in self.u_nodes],
            "current_speed": [float(v) for v in self.c_nodes],
            "gains": {n: self.table[..., k].tolist() for k, n in enumerate(names)},
        }

    @classmethod
    def from_dict(cls, data: dict, *, source: str, spec: str) -> "ScheduleTable":
        import numpy as np

        if not isinstance(data, dict):
            raise PolicyError(f"{source}: a schedule must be a table with u_cmd, current_speed, gains")
        for key in ("u_cmd", "current_speed", "gains"):
            if key not in data:
                raise PolicyError(f"{source}: missing field {key!r}")
        try:
            u = np.asarray(data["u_cmd"], dtype=np.float64).reshape(-1)
            c = np.asarray(data["current_speed"], dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise PolicyError(f"{source}: u_cmd and current_speed must be lists of numbers") from None
        if not isinstance(data["gains"], dict):
            raise PolicyError(f"{source}: 'gains' must map gain names to tables")
        base = np.array(_core().paper_gains(), dtype=np.float64)
        table = np.broadcast_to(base, (len(u), len(c), len(base))).copy()
        for name, vals in data["gains"].items():
            k = gain_index(name)
            try:
                arr = np.asarray(vals, dtype=np.float64)
            except (TypeError, ValueError):
                raise PolicyError(f"{source}: gains.{name} must be numbers") from None
            if arr.ndim == 0:
                arr = np.full((len(u), len(c)), float(arr))
            if arr.shape != (len(u), len(c)):
                raise PolicyError(
                    f"{source}: gains.{name} has shape {arr.shape}, expected ({len(u)}, {len(c)}) "
                    "(rows: u_cmd nodes, columns: current_speed nodes)"
                )
            table[..., k] = arr
        meta = {k: data[k] for k in ("method", "suite", "budget", "objective") if k in data}
        return cls(u, c, table, spec=spec, meta=meta)

    @classmethod
    def load(cls, path: str | os.PathLike, spec: str | None = None) -> "ScheduleTable":
        p = Path(path)
        try:
            raw = p.read_bytes()
        except OSError as e:
            raise PolicyError(f"cannot read schedule file {p}: {e.strerror}") from None
        if p.suffix.lower() == ".toml":
            try:
                import tomllib
            except ModuleNotFoundError:  # Python 3.10: the same parser as the tomli package
                try:
                    import tomli as tomllib  # type: ignore[no-redef]
                except ModuleNotFoundError:
                    raise PolicyError(f"{p}: TOML schedules need Python >= 3.11 or the tomli package "
                                      "(or write the schedule as JSON)") from None
            try:
                data = tomllib.loads(raw.decode("utf-8"))
            except UnicodeDecodeError:
                raise PolicyError(f"{p}: not UTF-8 text") from None
            except tomllib.TOMLDecodeError as e:
                raise PolicyError(f"{p}: not valid TOML ({e})") from None
        else:
            data = load_json(p, PolicyError)
        return cls.from_dict(data, source=str(p), spec=spec or f"schedule:{p}")

    def save(self, path: str | os.PathLike, **meta) -> None:
        d = self.to_dict()
        d.update(meta)
        Path(path).write_text(json.dumps(d, indent=2) + "\n")


def load_file_module(path: str | os.PathLike, spec: str):
    """Run the Python file ``path`` as a module (**code execution, by the user's explicit
    choice** of a ``schedule:FILE.py:FUNCTION`` / ``policy:FILE.py:CLASS`` spec) and return
    it. The module is registered in ``sys.modules`` under a name derived from its absolute
    path, so that it runs once per process."""
    import importlib.util
    import sys

    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise PolicyError(f"{spec}: no such Python file: {path}")
    stem = re.sub(r"\W", "_", p.stem)
    name = f"rovtune_user_{stem}_{sha256_hex(str(p).encode())[:12]}"
    if name in sys.modules:
        return sys.modules[name]
    mspec = importlib.util.spec_from_file_location(name, p)
    if mspec is None or mspec.loader is None:
        raise PolicyError(f"{spec}: cannot load {p} as a Python module")
    mod = importlib.util.module_from_spec(mspec)
    sys.modules[name] = mod
    try:
        mspec.loader.exec_module(mod)
    except Exception as e:  # noqa: BLE001 - the user's code: report it in one line
        del sys.modules[name]
        raise PolicyError(f"{spec}: running {p} failed: {type(e).__name__}: {e}") from None
    return mod


def _absolute_target(target: str, spec: str) -> str:
    """``FILE.py:ATTR`` with an absolute file path (so that Ray workers and pickles find it)."""
    parsed = _split_code_target(target)
    if parsed is not None and parsed[0] == "file":
        return f"{Path(parsed[1]).expanduser().resolve()}:{parsed[2]}"
    return target


def resolve_code_target(target: str, spec: str):
    """The object named by ``FILE.py:ATTR`` or ``module:ATTR`` (``ATTR`` may be dotted)."""
    parsed = _split_code_target(target)
    if parsed is None:
        raise PolicyError(f"{spec}: expected FILE.py:NAME or MODULE:NAME, got {target!r}")
    how, where, attr = parsed
    if how == "file":
        mod = load_file_module(where, spec)
    else:
        try:
            mod = importlib.import_module(where)
        except ImportError as e:
            raise PolicyError(f"{spec}: cannot import module {where!r} ({e}); "
                              "a file path works too: FILE.py:NAME") from None
    obj = mod
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise PolicyError(f"{spec}: {where!r} has no attribute {attr!r}")
    return obj


def _module_files(*objs) -> list[str]:
    import inspect

    files: list[str] = []
    for obj in objs:
        mod = obj if inspect.ismodule(obj) else inspect.getmodule(obj)
        f = getattr(mod, "__file__", None)
        if f and f not in files and Path(f).is_file():
            files.append(f)
    return files


class CallableSchedule(Policy):
    """A user gain schedule ``module:function`` or ``FILE.py:function``, called at every
    decision as ``function(u_cmd, current_speed)`` with float64 arrays of shape ``(n,)``; it
    returns ``(n, 4)`` (``K, lambda, Ge, Gu``; the rest paper values) or ``(n, NUM_GAINS)``
    gains. A module must be importable (by Ray workers too); a file is run by path (its
    absolute path is kept, so workers on the same machine find it)."""

    def __init__(self, target: str, *, spec: str | None = None):
        self.spec = spec or f"schedule:{target}"
        self.target = _absolute_target(target, self.spec)
        self._fn = None
        self._resolve()

    def _resolve(self) -> Callable:
        if self._fn is None:
            fn = resolve_code_target(self.target, self.spec)
            if not callable(fn):
                raise PolicyError(f"{self.spec}: {self.target} is not callable")
            self._fn = fn
        return self._fn

    def __getstate__(self):
        return {"target": self.target, "spec": self.spec}

    def __setstate__(self, state):
        self.target, self.spec, self._fn = state["target"], state["spec"], None

    def provenance(self) -> dict[str, str]:
        """The source file of the callable's module (bytes), and the target name."""
        import sys

        fn = self._resolve()
        files = _module_files(fn, *(m for m in (sys.modules.get(self.target.rpartition(":")[0]),) if m))
        out = {"target": sha256_hex(self.target.rpartition(":")[2].encode())}
        for i, f in enumerate(files):
            out["source" if i == 0 else f"source_{i}"] = sha256_file(f)
        return out

    def act(self, engine, obs):
        st = engine.state()
        return self.gains_for(st["u_cmd"], current_speed(st))

    def gains_for(self, u_cmd, cur_speed):
        """The callable's gain vectors at commanded speeds ``u_cmd`` and current speeds
        ``cur_speed`` (arrays of shape ``(n,)``), as ``(n, NUM_GAINS)``: 4-gain answers
        completed with the paper's values, any other shape a :class:`PolicyError`."""
        import numpy as np

        u_cmd = np.asarray(u_cmd, dtype=np.float64)
        n = len(u_cmd)
        out = np.asarray(self._resolve()(u_cmd, np.asarray(cur_speed, dtype=np.float64)), dtype=np.float64)
        ng = _core().NUM_GAINS
        if out.shape == (n, len(FUZZY_GAINS)):
            g = np.tile(_core().paper_gains(), (n, 1))
            g[:, [gain_index(k) for k in FUZZY_GAINS]] = out
            out = g
        if out.shape != (n, ng):
            raise PolicyError(f"{self.spec}: returned shape {out.shape}, expected ({n}, 4) or ({n}, {ng})")
        return np.ascontiguousarray(out)


class CodePolicy(Policy):
    """``policy:FILE.py:CLASS`` or ``policy:MODULE:CLASS``: an instance of a user
    :class:`Policy` subclass (constant or online), built with no arguments.

    Wraps the instance so that it pickles by its target (a worker re-runs the file), and
    forwards every :class:`Policy` method to it. Its :meth:`provenance` digests the class's
    source file besides the instance's own provenance."""

    def __init__(self, target: str, *, spec: str | None = None):
        self.spec = spec or f"policy:{target}"
        self.target = _absolute_target(target, self.spec)
        self._inner = self._build()

    def _build(self) -> Policy:
        cls = resolve_code_target(self.target, self.spec)
        if not (isinstance(cls, type) and issubclass(cls, Policy)):
            raise PolicyError(f"{self.spec}: {self.target.rpartition(':')[2]} is not a subclass of "
                              f"rovtune.policies.Policy; accepted forms: {POLICY_FORMS}")
        try:
            inner = cls()
        except Exception as e:  # noqa: BLE001 - the user's constructor
            raise PolicyError(f"{self.spec}: {cls.__name__}() failed: {type(e).__name__}: {e}") from None
        if getattr(inner, "output", "gains") not in ("gains", "actions"):
            raise PolicyError(f"{self.spec}: output must be 'gains' or 'actions', got {inner.output!r}")
        return inner

    def __getstate__(self):
        return {"target": self.target, "spec": self.spec}

    def __setstate__(self, state):
        self.target, self.spec = state["target"], state["spec"]
        self._inner = self._build()

    @property
    def controller(self) -> str:  # type: ignore[override]
        return str(getattr(self._inner, "controller", "fuzzy"))

    @property
    def output(self) -> str:  # type: ignore[override]
        return str(getattr(self._inner, "output", "gains"))

    def engine_kwargs(self):
        return self._inner.engine_kwargs()

    def check_suite(self, suite):
        fn = getattr(self._inner, "check_suite", None)
        if callable(fn):
            fn(suite)

    def describe(self):
        d = dict(self._inner.describe())
        d.update(spec=self.spec, controller=self.controller, code=self.target)
        return d

    def provenance(self):
        out = {f"inner_{k}": v for k, v in self._inner.provenance().items()}
        for i, f in enumerate(_module_files(type(self._inner))):
            out["source" if i == 0 else f"source_{i}"] = sha256_file(f)
        return out

    def episode_gains(self, suite, seeds, *, threads=None):
        return self._inner.episode_gains(suite, seeds, threads=threads)

    def start(self, engine, obs):
        return self._inner.start(engine, obs)

    def act(self, engine, obs):
        return self._inner.act(engine, obs)


# --------------------------------------------------------------------------- oracle


class Oracle(Policy):
    """Per-episode oracle constant: for every episode, CMA-ES (the ``cma`` package) over the
    unit-normalised gain box, started at the paper's settings, with ``budget`` episode
    simulations (the paper's settings count as the first; then ``(budget-1) // popsize``
    generations of ``popsize``). The objective is the tuning objective of
    :func:`objective_values` (cross-track IAE, a diverged episode charged the corridor
    half-width for its remaining time), evaluated on the very episode: an upper bound for
    any constant setting. All candidates of a generation of a whole batch of episodes run in
    one :class:`Engine` (same seed repeated per candidate). Each episode's search uses its
    own random stream seeded by the episode seed, so the result does not depend on the
    batch composition."""

    def __init__(self, budget: int = ORACLE_BUDGET, *, names: Sequence[str] = FUZZY_GAINS,
                 popsize: int = ORACLE_POPSIZE, sigma0: float = 0.25, spec: str | None = None):
        if budget < 1:
            raise PolicyError(f"oracle budget must be >= 1, got {budget}")
        if popsize < 2:
            raise PolicyError(f"oracle popsize must be >= 2, got {popsize}")
        self.budget = int(budget)
        self.names = tuple(names)
        self.popsize = int(popsize)
        self.sigma0 = float(sigma0)
        self.generations = (self.budget - 1) // self.popsize
        self.spec = spec or ("oracle" if self.names == FUZZY_GAINS else "oracle-ext") + (
            "" if budget == ORACLE_BUDGET else f":{budget}")

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update(budget=self.budget, simulations_per_episode=1 + self.generations * self.popsize,
                 popsize=self.popsize, generations=self.generations, searched=list(self.names),
                 method="CMA-ES per episode, started at the paper's settings")
        return d

    def episode_gains(self, suite, seeds, *, threads=None):
        import numpy as np

        rt = _core()
        seeds = [int(s) for s in seeds]
        n, P = len(seeds), self.popsize
        paper = np.asarray(rt.paper_gains(), dtype=np.float64)
        best_g = np.tile(paper, (n, 1))
        if n == 0:
            return best_g
        # the paper's settings first (one simulation per episode)
        eng = rt.Engine(suite, n, threads=threads, autoreset="disabled")
        try:
            eng.reset(np.asarray(seeds, dtype=np.uint64))
            eng.run_gains(np.ascontiguousarray(best_g))
            best_f = objective_values(eng.episode_metrics(), suite)
            space = GainSpace.from_engine(eng, self.names)
        finally:
            eng.close()
        if self.generations == 0:
            return best_g
        ess = [_SeededES(space.to_unit(paper), self.sigma0, P, seed) for seed in seeds]
        eng = rt.Engine(suite, n * P, threads=threads, autoreset="disabled")
        try:
            rep_seeds = np.repeat(np.asarray(seeds, dtype=np.uint64), P)
            for _ in range(self.generations):
                z = np.stack([es.ask() for es in ess])  # (n, P, d)
                g = space.from_unit(z.reshape(n * P, -1))
                eng.reset(rep_seeds)
                eng.run_gains(np.ascontiguousarray(g))
                f = objective_values(eng.episode_metrics(), suite).reshape(n, P)
                for i, es in enumerate(ess):
                    es.tell(z[i], f[i])
                gi = g.reshape(n, P, -1)
                k = np.argmin(f, axis=1)
                fk = f[np.arange(n), k]
                better = fk < best_f
                best_f = np.where(better, fk, best_f)
                best_g[better] = gi[np.arange(n), k][better]
        finally:
            eng.close()
        return best_g


class _SeededES:
    """A ``cma.CMAEvolutionStrategy`` whose random numbers come from its own stream.

    ``cma`` draws from numpy's global generator; many interleaved searches would then depend
    on their order. Each instance saves and restores its own global-generator state around
    every call, so its samples depend only on its seed."""

    def __init__(self, x0, sigma0, popsize, seed):
        import warnings

        import cma
        import numpy as np

        outer = np.random.get_state()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.es = cma.CMAEvolutionStrategy(
                    list(np.clip(x0, 0.02, 0.98)), sigma0,
                    {"bounds": [0.0, 1.0], "popsize": popsize, "seed": int(seed % (2**31 - 2)) + 1,
                     "verbose": -9, "verb_log": 0, "verb_disp": 0, "CMA_diagonal": False},
                )
            self.state = np.random.get_state()
        finally:
            np.random.set_state(outer)

    def _call(self, fn, *a):
        import warnings

        import numpy as np

        outer = np.random.get_state()
        np.random.set_state(self.state)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return fn(*a)
        finally:
            self.state = np.random.get_state()
            np.random.set_state(outer)

    def ask(self):
        import numpy as np

        return np.asarray(self._call(self.es.ask), dtype=np.float64)

    def tell(self, z, f):
        self._call(self.es.tell, list(z), [float(v) for v in f])


# --------------------------------------------------------------------------- SB3


from rovtune.engine_options import ENGINE_KWARGS as _ENGINE_KEYS  # noqa: E402  (the task arguments of config.yaml)


class SB3Policy(Policy):
    """A trained stable-baselines3 model: a ``rovtune train`` output folder, or the name of
    a model shipped with the package (:mod:`rovtune.zoo`, e.g. ``ppo_fuzzy_tuner``).

    By default only the safe format of :mod:`rovtune.model_io` is loaded (``policy.pt``
    weights read with ``weights_only=True``, ``model.json``, ``normalization.json``): nothing
    in the folder can run code. A folder (or ``.zip`` path) holding only pickled SB3 files
    (``model.zip``, ``vecnormalize.pkl``) is refused unless ``trust=True`` (CLI
    ``--trust-model``), which loads it with a :class:`~rovtune.model_io.TrustedModelWarning`.
    ``config.yaml`` (``yaml.safe_load``; in the folder or its parent) gives the engine keyword
    arguments (``action_mode``, ``decision_periods``, ... under ``env``). Actions are
    ``predict(obs, deterministic=True)`` of the normalised observations, fed to
    :meth:`Engine.step`; the network runs on fixed-size padded chunks so that an episode's
    actions never depend on the batch it runs in.

    A model whose ``model.json`` has a ``features`` entry (:mod:`rovtune.features`: a window of
    the last ``k`` observations, and/or the privileged block of a teacher) gets its inputs from
    a :class:`~rovtune.features.FeatureBuilder`, whose per-env state :meth:`start` resets for
    every batch: an episode's actions still depend only on that episode. A recurrent model
    (sb3-contrib's ``RecurrentPPO``, policy class ``RecurrentActorCriticPolicy``) carries its LSTM
    state per env the same way: zero and ``episode_start`` at :meth:`start`, then each env's own
    state from decision to decision, through the same padded chunks."""

    output = "actions"
    #: Rows per ``predict`` call (the last chunk is padded).
    CHUNK = 256

    def __init__(self, path: str | os.PathLike, *, spec: str | None = None, trust: bool = False):
        self.spec = spec or f"sb3:{path}"
        self.trust = bool(trust)
        self.path = _resolve_model_path(path, self.spec)
        self._model = None
        self._norm = None
        self._features = None
        self._builder = None
        self._lstm = None
        self._config = self._read_config()
        self._load()  # fail early, in the caller's process

    def __getstate__(self):
        return {"path": str(self.path), "spec": self.spec, "trust": self.trust}

    def __setstate__(self, state):
        self.path, self.spec = Path(state["path"]), state["spec"]
        self.trust = bool(state.get("trust", False))
        self._model = self._norm = None
        self._features = self._builder = self._lstm = None
        self._config = self._read_config()

    def _folder(self) -> Path:
        if self.path.is_dir():
            return self.path
        return self.path.parent

    def _config_path(self) -> Path | None:
        folder = self._folder()
        for f in (folder / "config.yaml", folder.parent / "config.yaml"):  # a checkpoint/best folder
            if f.is_file():
                return f
        return None

    def _read_config(self) -> dict:
        cfg_path = self._config_path()
        if cfg_path is None:
            return {}
        import yaml

        try:
            cfg = yaml.safe_load(cfg_path.read_bytes()) or {}
        except yaml.YAMLError as e:
            where = getattr(e, "problem_mark", None)
            raise PolicyError(f"{cfg_path}: invalid YAML" + (f" (line {where.line + 1})" if where else "")) from None
        if not isinstance(cfg, dict):
            raise PolicyError(f"{cfg_path}: expected a mapping, got {type(cfg).__name__}")
        return cfg

    def _safe(self) -> bool:
        from rovtune import model_io

        return self.path.is_dir() and model_io.is_safe_folder(self.path)

    def provenance(self) -> dict[str, str]:
        """The model's weights, normalisation statistics and architecture/config (file bytes)."""
        from rovtune import model_io as mio

        folder = self._folder()
        if self._safe():
            files = (("weights", folder / mio.POLICY_FILE), ("architecture", folder / mio.MODEL_FILE),
                     ("normalization", folder / mio.NORM_FILE))
        else:
            zip_path = self.path if self.path.is_file() else self.path / "model.zip"
            files = (("weights", zip_path), ("normalization", folder / "vecnormalize.pkl"))
        out = {key: sha256_file(f) for key, f in files if f.is_file()}
        cfg = self._config_path()
        if cfg is not None:
            out["config"] = sha256_file(cfg)
        return out

    def engine_kwargs(self) -> dict[str, Any]:
        cfg = self._config
        merged = {k: cfg[k] for k in _ENGINE_KEYS if k in cfg}
        for key in ("env", "engine", "engine_kwargs", "env_kwargs"):
            if isinstance(cfg.get(key), dict):
                merged.update({k: cfg[key][k] for k in _ENGINE_KEYS if k in cfg[key]})
                break
        merged = {k: v for k, v in merged.items() if v is not None and k != "controller"}
        if "gain_ranges" in merged:
            if not isinstance(merged["gain_ranges"], dict):
                raise PolicyError(f"{self.spec}: config.yaml: env.gain_ranges must be a mapping")
            merged["gain_ranges"] = {k: tuple(v) for k, v in merged["gain_ranges"].items()}
        return merged

    @property
    def controller(self) -> str:  # type: ignore[override]
        env = self._config.get("env") if isinstance(self._config.get("env"), dict) else {}
        return str(env.get("controller") or self._config.get("controller") or "fuzzy")

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d["engine_kwargs"] = self.engine_kwargs()
        d["algo"] = self._config.get("algo")
        d["format"] = "safe" if self._safe() else "pickle (trusted)"
        self._load()
        if not self._features.plain:
            d["features"] = self._features.to_json()
        return d

    def _load(self):
        if self._model is not None:
            return
        try:
            from rovtune import model_io
        except ImportError as e:  # numpy only; kept for symmetry with the torch import below
            raise PolicyError(f"{self.spec}: {e}") from None
        try:
            import stable_baselines3  # noqa: F401
            import torch  # noqa: F401
        except ImportError:
            raise PolicyError(f"{self.spec}: needs stable-baselines3 and torch "
                              "(pip install \"rovtune[agents]\")") from None
        try:
            if self._safe():
                self._model, self._norm, meta = model_io.load_safe(self.path)
                self._features = model_io.feature_spec(meta, self.path)
                return
            zip_path = self.path if self.path.is_file() else self.path / "model.zip"
            if not zip_path.is_file():
                raise PolicyError(f"{self.spec}: no model in {self.path} (expected {model_io.MODEL_FILE} "
                                  f"and {model_io.POLICY_FILE}, or a trusted model.zip)")
            if not self.trust:
                raise PolicyError(model_io.untrusted_message(self.spec, self.path))
            stats = self._folder() / "vecnormalize.pkl"
            algo = self._config.get("algo")
            model, norm = model_io.load_trusted(zip_path, stats if stats.is_file() else None, algo)
            self._model, self._norm = model.policy, norm
            from rovtune.features import FeatureSpec

            self._features = FeatureSpec()
        except model_io.ModelFormatError as e:
            raise PolicyError(f"{self.spec}: {e}") from None

    def normalize(self, obs):
        """Observations as the model saw them in training: ``clip((obs - mean) /
        sqrt(var + epsilon), -clip_obs, clip_obs)`` with the saved ``obs_rms``."""
        import numpy as np

        norm = self._norm
        if norm is None or getattr(norm, "norm_obs", True) is False:
            return np.asarray(obs, dtype=np.float32)
        rms = getattr(norm, "obs_rms", norm)
        eps = float(getattr(norm, "epsilon", 1e-8))
        clip = float(getattr(norm, "clip_obs", 10.0))
        out = (np.asarray(obs, dtype=np.float64) - rms.mean) / np.sqrt(rms.var + eps)
        return np.clip(out, -clip, clip).astype(np.float32)

    def predict(self, obs):
        """Deterministic actions for observations ``(n, obs_dim)``, in chunks of
        :attr:`CHUNK` rows (padded), so each row's result is independent of ``n``."""
        import numpy as np

        self._load()
        x = self.normalize(obs)
        n = len(x)
        out = []
        for i in range(0, n, self.CHUNK):
            part = x[i:i + self.CHUNK]
            k = len(part)
            if k < self.CHUNK:
                part = np.concatenate([part, np.repeat(part[-1:], self.CHUNK - k, axis=0)])
            a, _ = self._model.predict(part, deterministic=True)
            out.append(np.asarray(a, dtype=np.float32).reshape(self.CHUNK, -1)[:k])
        return np.concatenate(out) if out else np.zeros((0, 0), dtype=np.float32)

    def start(self, engine, obs) -> None:
        """Reset the per-env input state (window, privileged block, LSTM state) for a new batch."""
        import numpy as np

        from rovtune.features import FeatureBuilder

        self._load()
        spec = self._features
        want = self._model.observation_space.shape
        if (spec.dim(engine.obs_dim),) != tuple(want):
            raise PolicyError(f"{self.spec}: the model takes {tuple(want)} inputs; features {spec.to_json()} over "
                              f"this engine's {engine.obs_dim} observations give {spec.dim(engine.obs_dim)}")
        self._builder = None if spec.plain else FeatureBuilder(spec)
        if self._builder is not None:
            self._builder.start(engine, obs)
        shape = getattr(self._model, "lstm_hidden_state_shape", None)  # (layers, 1, hidden) if recurrent
        if shape is not None:
            zeros = np.zeros((shape[0], engine.num_envs, shape[2]), dtype=np.float32)
            self._lstm = (zeros, zeros.copy())
            self._episode_start = np.ones(engine.num_envs, dtype=np.bool_)

    def _predict_recurrent(self, obs):
        """Deterministic actions of a recurrent model; each env's LSTM state advances one step.
        Padded chunks of :attr:`CHUNK` rows as :meth:`predict`."""
        import numpy as np

        if getattr(self, "_lstm", None) is None or self._lstm[0].shape[1] != len(obs):
            raise PolicyError(f"{self.spec}: act() before start() (the model keeps per-env state)")
        x = self.normalize(obs)
        n = len(x)
        h, c = self._lstm
        out = []
        for i in range(0, n, self.CHUNK):
            sl = slice(i, i + self.CHUNK)
            k = len(x[sl])
            pad = self.CHUNK - k

            def padded(a, axis=0):
                if not pad:
                    return a
                last = np.take(a, [-1], axis=axis)
                return np.concatenate([a, np.repeat(last, pad, axis=axis)], axis=axis)

            act, (h2, c2) = self._model.predict(padded(x[sl]), state=(padded(h[:, sl], 1), padded(c[:, sl], 1)),
                                                episode_start=padded(self._episode_start[sl]), deterministic=True)
            h[:, sl], c[:, sl] = h2[:, :k], c2[:, :k]
            out.append(np.asarray(act, dtype=np.float32).reshape(self.CHUNK, -1)[:k])
        self._episode_start[:] = False
        return np.concatenate(out)

    def act(self, engine, obs):
        import numpy as np

        if not self._features.plain:
            if self._builder is None:
                raise PolicyError(f"{self.spec}: act() before start() (the model keeps per-env state)")
            obs = self._builder.features(engine, obs)
        if getattr(self._model, "lstm_hidden_state_shape", None) is not None:
            a = self._predict_recurrent(obs).reshape(engine.num_envs, -1)
            return np.ascontiguousarray(np.clip(a, -1.0, 1.0))
        a = self.predict(obs).reshape(engine.num_envs, -1)
        return np.ascontiguousarray(np.clip(a, -1.0, 1.0))


def _resolve_model_path(path: str | os.PathLike, spec: str) -> Path:
    """A model folder/file path, or the folder of a shipped model called ``path``."""
    p = Path(path)
    if p.exists():
        return p
    from rovtune import zoo

    text = str(path)
    if zoo.is_name(text):
        if text in zoo.model_names():
            return zoo.model_path(text)
        raise PolicyError(f"{spec}: no model folder {text!r} here and no shipped model of that name "
                          f"(shipped: {', '.join(zoo.model_names()) or 'none'})")
    raise PolicyError(f"{spec}: no such model folder or file: {p}")

# --------------------------------------------------------------------------- parser

def parse_policy_list(text: str) -> list[tuple[str, str]]:
    """``"paper,tuned=optimized:g.json"`` -> ``[("paper", "paper"), ("tuned", "optimized:g.json")]``."""
    out = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        label, eq, spec = item.partition("=")
        if not eq:
            label, spec = item, item
        label, spec = label.strip(), spec.strip()
        if not label or not spec:
            raise PolicyError(f"bad policy entry {item!r} (use SPEC or LABEL=SPEC)")
        out.append((label, spec))
    if not out:
        raise PolicyError("no policies given")
    labels = [lab for lab, _ in out]
    dup = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dup:
        raise PolicyError(f"duplicate policy labels: {', '.join(dup)} (use LABEL=SPEC)")
    return out


KINDS = ("paper", "pid", "optimized", "schedule", "oracle", "oracle-ext", "oracle-schedule",
         "oracle-schedule-ext", "sb3", "policy")

SCHEDULE_FORMS = ("schedule (the shipped table), schedule:TABLE.json, schedule:TABLE.toml, "
                  "schedule:FILE.py:FUNCTION, schedule:MODULE:FUNCTION")
POLICY_FORMS = ("policy:FILE.py:CLASS, policy:MODULE:CLASS (a rovtune.policies.Policy subclass "
                "built with no arguments)")


def _split_code_target(arg: str):
    """``("file", path, attr)`` for ``PATH.py:ATTR``, ``("module", module, attr)`` for
    ``module:attr``, else ``None``."""
    left, sep, attr = arg.rpartition(":")
    if not sep or not re.match(r"^[A-Za-z_][\w.]*$", attr):
        return None
    if left.lower().endswith(".py"):
        return "file", left, attr
    if re.match(r"^[A-Za-z_][\w.]*$", left):
        return "module", left, attr
    return None


def make_policy(spec: str, *, trust: bool = False) -> Policy:
    """Build a policy from a spec string (see the module docstring).

    ``trust=True`` (CLI ``--trust-model``) allows ``sb3:`` models stored only as pickles
    (``model.zip``/``vecnormalize.pkl``), whose loading can run code; without it they are
    refused. Raises :class:`PolicyError` naming the problem (unknown kind, missing file, bad
    file) and, for malformed specs, the accepted forms."""
    if isinstance(spec, Policy):
        return spec
    spec = str(spec).strip()
    kind, _, arg = spec.partition(":")
    kind = kind.strip().lower()
    rt = _core()
    if kind == "paper":
        if arg:
            raise PolicyError("'paper' takes no argument")
        return FixedGains(rt.paper_gains(), spec="paper")
    if kind == "pid":
        if arg:
            raise PolicyError("'pid' takes no argument")
        return FixedGains(rt.paper_gains(), spec="pid", controller="pid")
    if kind == "optimized":
        path = arg or str(DEFAULT_OPTIMIZED)
        g, meta = load_gains_json(path)
        return FixedGains(g, spec=spec if arg else "optimized", meta={"file": str(path), **meta})
    if kind == "schedule":
        if not arg:
            return ScheduleTable.load(DEFAULT_SCHEDULE, spec="schedule")
        suffix = Path(arg).suffix.lower()
        if suffix in (".json", ".toml"):
            return ScheduleTable.load(arg, spec=spec)
        target = _split_code_target(arg)
        if target is not None:
            return CallableSchedule(arg, spec=spec)
        if suffix == ".py":
            raise PolicyError(f"{spec}: a Python file needs the function to call; accepted forms: {SCHEDULE_FORMS}")
        if Path(arg).is_file():
            return ScheduleTable.load(arg, spec=spec)
        raise PolicyError(f"{spec}: {arg!r} is not a schedule; accepted forms: {SCHEDULE_FORMS}")
    if kind == "policy":
        if not arg or _split_code_target(arg) is None:
            raise PolicyError(f"{spec}: accepted forms: {POLICY_FORMS}")
        return CodePolicy(arg, spec=spec)
    if kind in ("oracle-schedule", "oracle-schedule-ext"):
        from rovtune.oracle_schedule import parse_spec

        return parse_spec(kind, arg, spec)
    if kind in ("oracle", "oracle-ext"):
        budget = ORACLE_BUDGET
        if arg:
            try:
                budget = int(arg)
            except ValueError:
                raise PolicyError(f"{kind}: budget must be an integer, got {arg!r}") from None
            if budget < 1:
                raise PolicyError(f"{kind}: budget must be >= 1, got {budget}")
        names = FUZZY_GAINS if kind == "oracle" else FUZZY_GAINS + GUIDANCE_GAINS
        return Oracle(budget, names=names, spec=spec)
    if kind == "sb3":
        if not arg:
            raise PolicyError("sb3 needs a model: sb3:FOLDER or sb3:NAME of a shipped model")
        return SB3Policy(arg, spec=spec, trust=trust)
    raise PolicyError(f"unknown policy kind {kind!r}; kinds: {', '.join(KINDS)}")
