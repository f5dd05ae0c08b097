"""Batched evaluation harness: run every episode of a scenario suite with one policy on
the Rust engine, resumably and exactly.

Episode ``i`` of a suite is episode 0 of the stream seeded ``base_seed + i``. Episodes
run in batches of ``batch_size`` environments of one :class:`rovtune.Engine` with
autoreset disabled: constant-gain policies on the fast path (:meth:`Engine.run_gains`),
online policies in a decision loop (:meth:`Engine.step_gains` / :meth:`Engine.step`).

Output folder (``evaluate(..., out=DIR)``):

* ``run.json``: what ran, its ``identity`` (:func:`run_identity`: every input that
  determines the numbers, by content), the manifest ``outputs`` and timing;
* ``episodes.part.csv``: finished batches, appended in episode order and fsync'ed as they
  finish (the resume point; renamed to ``episodes.csv`` when complete);
* ``episodes.csv``: one row per episode, sorted by episode, floats as Python ``repr``
  (shortest round-trip), NaN as empty: byte-identical for any thread count, batch size
  and backend;
* ``summary.json``: per metric mean, median, std, 95 % t interval; success rate with a
  Wilson interval; the same per current-speed bin;
* ``iae_by_current.png``, ``trajectories.png``.

Every final file is written to a temporary name, fsync'ed and renamed, so a run killed
at any point leaves either the old file or the new one. ``resume=True`` keeps the
finished episodes of the part file (dropping a torn last line), or the valid rows of an
``episodes.csv`` that was cut, and runs only the rest; it refuses (:class:`HarnessError`)
a folder whose ``run.json`` is missing, unreadable or has another identity (naming the
fields that changed). A run without ``resume`` first removes the files the previous
run's manifest lists. The folder is locked for the whole run
(:func:`rovtune.outputs.output_lock`). See docs/harness.md, "Run identity, resume, lock".

Memory does not grow with the episode count while episodes run: batches are generated
lazily from the ranges of unfinished episodes (:func:`iter_batches`), rows go straight to
the part file, a resume reads files in streaming passes; the summary is computed at the end
from the finished file (docs/harness.md, "Large suites stream").
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

import rovtune as rt
from rovtune import _core, stats
# The argparse type used to live here; it is now in rovtune.argtypes with the others.
from rovtune.argtypes import output_dir, positive_int  # noqa: F401  (positive_int re-exported)
from rovtune.outputs import fsync_dir as _fsync_dir
from rovtune.outputs import (jsonable, output_lock, read_json_object, remove_outputs, sha256_file, sha256_text,
                             write_atomic, write_json)
from rovtune.policies import make_policy
from rovtune.progress import bar as progress_bar

# Imported where used, on purpose: rovtune.plots (matplotlib, ~1 s) only when figures are
# drawn, ray only for --backend ray, tqdm only for a progress bar (rovtune.progress).

FORMAT_VERSION = 1
DEFAULT_BATCH = 1024
#: Width of the current-speed bins of the summaries and box plots (m/s).
CURRENT_BIN_WIDTH = 0.1
#: Test aid: seconds to sleep after each finished batch (used by the kill-and-resume test).
DELAY_ENV = "ROVTUNE_HARNESS_BATCH_DELAY"


class HarnessError(ValueError):
    """Bad harness input (suite, output folder, resume mismatch); the message says what."""


# --------------------------------------------------------------------------- suites


def load_suite(spec, episodes: int | None = None):
    """A :class:`Suite` from a built-in name (``paper``, ``train``, ``test``, ``stress``) or
    a TOML path; ``episodes`` overrides its episode count."""
    if isinstance(spec, rt.Suite):
        suite = spec
    else:
        spec = str(spec)
        if spec in rt.builtin_suites():
            suite = rt.Suite.builtin(spec)
        elif os.path.exists(spec):
            suite = rt.Suite.load(spec)  # ConfigError names field and file
        else:
            raise HarnessError(
                f"unknown suite {spec!r}: not a built-in ({', '.join(rt.builtin_suites())}) "
                "and no such file"
            )
    if episodes is not None:
        if episodes < 1:
            raise HarnessError(f"--episodes must be >= 1, got {episodes}")
        suite = suite.with_overrides({"episodes": int(episodes)})
    return suite


def suite_hash(suite) -> str:
    """sha256 of the suite's TOML text (as written by :meth:`Suite.to_toml`)."""
    return hashlib.sha256(suite.to_toml().encode()).hexdigest()


#: Suite fields left out of the ``suite`` digest of a run identity: they do not change an
#: episode's numbers (name, description), are identity fields of their own (episodes,
#: base_seed) or are replaced by the resolved parameters (vehicle: a name or a file path).
_SUITE_FIELDS_NOT_DIGESTED = ("name", "description", "episodes", "base_seed", "vehicle")

_engine_build: str | None = None


def engine_build_id() -> str:
    """An id of the native engine build: ``rovtune._core.ENGINE_BUILD_ID`` when the module
    has one, else ``sha256:`` of the extension file's bytes (any rebuild changes it)."""
    global _engine_build
    if _engine_build is None:
        bid = getattr(_core, "ENGINE_BUILD_ID", None)
        if not bid:
            f = getattr(_core, "__file__", None)
            bid = "sha256:" + sha256_file(f) if f and os.path.isfile(f) else "unknown"
        _engine_build = str(bid)
    return _engine_build


def policy_provenance(policy) -> dict[str, str]:
    """Content digests of a policy's inputs: :meth:`Policy.provenance` when the policy has
    it, else the sha256 of its :meth:`Policy.describe` as JSON."""
    fn = getattr(policy, "provenance", None)
    if callable(fn):
        return {str(k): str(v) for k, v in fn().items()}
    return {"describe": sha256_text(json.dumps(policy.describe(), sort_keys=True, default=str))}


def run_identity(suite, policy, cols: Sequence[str]) -> dict[str, Any]:
    """What determines the numbers of a run, by content (``run.json["identity"]``): a resume
    whose identity differs in any field is refused, naming the fields.

    ``format``, ``columns`` (digest of the column names), ``suite`` (digest of the parsed
    suite without name, description, episodes, base_seed and vehicle name/path),
    ``vehicle`` (digest of the resolved vehicle parameters), ``episodes``, ``base_seed``,
    ``engine_kwargs`` (digest of the engine arguments and controller the policy uses),
    ``package_version``, ``engine_build`` (:func:`engine_build_id`) and ``policy.<key>``
    for every entry of :func:`policy_provenance`."""
    content = {k: v for k, v in suite.to_dict().items() if k not in _SUITE_FIELDS_NOT_DIGESTED}
    ident: dict[str, Any] = {
        "format": FORMAT_VERSION,
        "columns": sha256_text(",".join(cols)),
        "suite": sha256_text(json.dumps(content, sort_keys=True, default=str)),
        "vehicle": sha256_text(suite.vehicle.to_toml()),
        "episodes": int(suite.episodes),
        "base_seed": int(suite.base_seed),
        "engine_kwargs": sha256_text(json.dumps(engine_kwargs(policy), sort_keys=True, default=str)),
        "package_version": str(rt.__version__),
        "engine_build": engine_build_id(),
    }
    for k, v in sorted(policy_provenance(policy).items()):
        ident[f"policy.{k}"] = v
    return ident


def identity_changes(old: Any, new: dict[str, Any]) -> list[str]:
    """Names of the identity fields that differ (``format`` for a record without one)."""
    if not isinstance(old, dict):
        return ["format"]
    return [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]


# --------------------------------------------------------------------------- rows


def gain_columns() -> list[str]:
    return [f"gain_{n}" for n in rt.GAIN_NAMES]


def columns() -> list[str]:
    """Columns of ``episodes.csv``: ``episode, seed, path``, the scenario parameters
    (``SCENARIO_NAMES``), the metrics (``METRIC_NAMES``) and the gains used
    (``gain_<name>``: the constant gains, or for online policies their mean over the
    episode's decisions)."""
    return ["episode", "seed", "path", *rt.SCENARIO_NAMES, *rt.METRIC_NAMES, *gain_columns()]


def fmt(v) -> str:
    """Fixed float formatting: shortest round-trip ``repr``, NaN as empty."""
    v = float(v)
    if math.isnan(v):
        return ""
    return repr(v)


def _path_name(kind: float) -> str:
    k = int(round(float(kind))) if math.isfinite(kind) else -1
    return rt.PATH_KINDS[k] if 0 <= k < len(rt.PATH_KINDS) else "?"


def seeds_of(suite, episodes: Sequence[int]) -> np.ndarray:
    """The seeds ``base_seed + i`` of episodes ``i`` of ``suite``; :class:`ValueError` naming
    the index for a negative one or one whose seed exceeds ``2**64 - 1``."""
    out = []
    for i in episodes:
        i = int(i)
        if i < 0:
            raise ValueError(f"episode index must be >= 0, got {i}")
        seed = suite.base_seed + i
        if seed >= 2**64:
            raise ValueError(f"episode index {i}: seed base_seed + {i} = {seed} exceeds 2**64 - 1")
        out.append(seed)
    return np.asarray(out, dtype=np.uint64)


def engine_kwargs(policy) -> dict[str, Any]:
    kw = dict(policy.engine_kwargs())
    kw["controller"] = policy.controller
    return kw


def run_batch(suite, policy, episodes: Sequence[int], threads: int | None = None) -> list[str]:
    """Simulate ``episodes`` (indices into the suite) with ``policy`` in one engine and
    return their CSV lines (each ending in a newline)."""
    episodes = [int(i) for i in episodes]
    n = len(episodes)
    seeds = seeds_of(suite, episodes)
    gains = policy.episode_gains(suite, seeds, threads=threads)
    eng = rt.Engine(suite, n, threads=threads, autoreset="disabled", **engine_kwargs(policy))
    try:
        obs = eng.reset(seeds)
        scen = eng.scenarios()
        try:
            if gains is not None:
                used = np.ascontiguousarray(gains, dtype=np.float64)
                eng.run_gains(used)
            else:
                used = _decision_loop(eng, policy, obs)
        except rt.ActionError as e:  # the policy's gains or actions: name the policy (and its file)
            raise HarnessError(f"policy {policy.spec}: {e}") from None
        if not eng.done().all():
            raise RuntimeError(f"episodes {episodes[0]}..{episodes[-1]} did not end (engine bug?)")
        mets = eng.episode_metrics()
    finally:
        eng.close()
    # formatted column by column (same text as fmt() per cell, without a call per cell)
    cols = [[str(ep) for ep in episodes], [str(int(s)) for s in seeds],
            [_path_name(k) for k in np.asarray(scen["path_kind"], dtype=np.float64).tolist()]]
    cols += [_fmt_column(scen[k]) for k in rt.SCENARIO_NAMES]
    cols += [_fmt_column(mets[k]) for k in rt.METRIC_NAMES]
    cols += [_fmt_column(used[:, g]) for g in range(used.shape[1])]
    return [",".join(row) + "\n" for row in zip(*cols)]


def _fmt_column(values) -> list[str]:
    """:func:`fmt` of every entry of a 1-d array."""
    return [repr(v) if v == v else "" for v in np.asarray(values, dtype=np.float64).tolist()]


def policy_step(eng, policy, obs) -> np.ndarray:
    """One decision of an online policy: its gains (``output == "gains"``, float64) or actions
    (float32) for ``obs`` applied to ``eng``; returns the new observation."""
    out = policy.act(eng, obs)
    if policy.output == "gains":
        return eng.step_gains(np.ascontiguousarray(out, dtype=np.float64))[0]
    return eng.step(np.ascontiguousarray(out, dtype=np.float32))[0]


def _decision_loop(eng, policy, obs) -> np.ndarray:
    """Run an online policy to the end of every episode; mean gains per env."""
    n = eng.num_envs
    policy.start(eng, obs)
    gsum = np.zeros((n, eng.gains().shape[1]))
    cnt = np.zeros(n)
    for _ in range(eng.max_decisions + 1):
        active = ~eng.done()
        if not active.any():
            break
        obs = policy_step(eng, policy, obs)
        gsum += eng.gains() * active[:, None]
        cnt += active
    return gsum / np.maximum(cnt, 1)[:, None]


def _ray_task(suite_toml: str, policy, episodes, threads):
    return episodes, run_batch(rt.Suite.from_toml(suite_toml, "<ray task>"), policy, episodes, threads)


# --------------------------------------------------------------------------- files


def _parse_rows(lines: Iterable[str], header: str, suite, path: Path) -> tuple[dict[int, str], int]:
    """The valid rows among ``lines`` (``episode -> line``) and the number of lines left out.

    A row is valid if it ends in a newline, has the header's number of fields, its episode is
    an index of the suite and its seed is ``base_seed + episode``; two valid rows of the same
    episode must be identical (else :class:`HarnessError`). Holds every row in memory: the
    fallback for files whose rows are not in ascending episode order (:func:`_scan_rows`)."""
    rows: dict[int, str] = {}
    bad = 0
    check = _row_checker(header, suite)
    for line in lines:
        ep = check(line)
        if ep is None:
            bad += 1
            continue
        if ep in rows and rows[ep] != line:
            raise HarnessError(f"{path}: episode {ep} appears twice with different results")
        rows[ep] = line
    return rows, bad


def _row_checker(header: str, suite) -> Callable[[str], int | None]:
    """A function giving a line's episode index if the line is a valid row (see
    :func:`_parse_rows`), else ``None``."""
    ncol = header.count(",")
    n, base = suite.episodes, suite.base_seed

    def check(line: str) -> int | None:
        if not line.endswith("\n") or line.count(",") != ncol:
            return None
        ep_text, seed_text, _ = line.split(",", 2)
        try:
            ep, seed = int(ep_text), int(seed_text)
        except ValueError:
            return None
        if not 0 <= ep < n or seed != base + ep:
            return None
        return ep

    return check


class _Ranges:
    """Finished episodes as sorted, disjoint half-open ranges ``[a, b)`` (memory grows with
    the number of gaps, not of episodes)."""

    def __init__(self) -> None:
        self.spans: list[list[int]] = []
        self.count = 0

    @classmethod
    def of_sorted(cls, eps: Iterable[int]) -> "_Ranges":
        r = cls()
        for ep in eps:
            r.append(ep)
        return r

    def append(self, ep: int) -> None:
        """Add ``ep``, larger than every episode already added."""
        if self.spans and self.spans[-1][1] == ep:
            self.spans[-1][1] = ep + 1
        else:
            self.spans.append([ep, ep + 1])
        self.count += 1

    def is_prefix(self) -> bool:
        """The finished episodes are exactly ``0 .. count - 1``."""
        return not self.spans or (len(self.spans) == 1 and self.spans[0][0] == 0)

    def pending(self, n: int) -> Iterable[tuple[int, int]]:
        """The ranges of ``[0, n)`` not finished, ascending."""
        at = 0
        for a, b in self.spans:
            if a > at:
                yield at, a
            at = max(at, b)
        if at < n:
            yield at, n


def iter_batches(spans: Iterable[tuple[int, int]], batch_size: int) -> Iterable[list[int]]:
    """Batches of ``batch_size`` episodes (the last one shorter) over the ascending ranges
    ``spans``, generated lazily: the same batches as :func:`plan_batches` of the episodes."""
    batch: list[int] = []
    for a, b in spans:
        i = a
        while i < b:
            take = min(batch_size - len(batch), b - i)
            batch.extend(range(i, i + take))
            i += take
            if len(batch) == batch_size:
                yield batch
                batch = []
    if batch:
        yield batch


def _lines(path: Path) -> Iterable[str]:
    """The lines of a file, read in chunks (each line keeps its newline; undecodable bytes
    replaced)."""
    with open(path, encoding="utf-8", errors="replace", newline="") as f:
        yield from f


def _count_lines(path: Path) -> int:
    """Newlines of a file, counted in chunks."""
    n = 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            n += chunk.count(b"\n")
    return n


def _scan_rows(lines: Iterable[str], header: str, suite, sink=None) -> tuple[_Ranges, int, bool]:
    """One streaming pass over the rows of a results file (after its header): the finished
    episodes as :class:`_Ranges`, the number of invalid lines, and whether the valid rows are
    in strictly ascending episode order. Valid rows are written to ``sink`` (a binary file) if
    given. Stops (returning ``False``) at the first row out of order: the caller then falls
    back to :func:`_parse_rows`."""
    check = _row_checker(header, suite)
    done = _Ranges()
    bad = 0
    last = -1
    for line in lines:
        ep = check(line)
        if ep is None:
            bad += 1
            continue
        if ep <= last:
            return done, bad, False
        last = ep
        done.append(ep)
        if sink is not None:
            sink.write(line.encode())
    return done, bad, True


def _truncate_torn_tail(path: Path) -> None:
    """Cut a file after its last newline (a torn last line of an interrupted append)."""
    size = path.stat().st_size
    with open(path, "r+b") as f:
        pos = size
        while pos > 0:
            step = min(1 << 16, pos)
            f.seek(pos - step)
            chunk = f.read(step)
            k = chunk.rfind(b"\n")
            if k >= 0:
                end = pos - step + k + 1
                break
            pos -= step
        else:
            end = 0
        if end < size:
            f.truncate(end)
            f.flush()
            os.fsync(f.fileno())


def _write_part(path: Path, header: str, rows: Iterable[str] | None = None, copy_from: Path | None = None,
                suite=None) -> _Ranges | None:
    """Write a part file atomically (temporary name, fsync, rename): the header and either
    ``rows`` or the valid rows of ``copy_from`` (in ascending order) in a streaming pass,
    then return their :class:`_Ranges`."""
    tmp = path.with_name(path.name + ".tmp")
    result = None
    try:
        with open(tmp, "wb") as f:
            f.write(header.encode())
            if copy_from is not None:
                src = iter(_lines(copy_from))
                next(src, None)  # header
                result, _, ordered = _scan_rows(src, header, suite, sink=f)
                if not ordered:  # callers check the order first
                    raise RuntimeError(f"{copy_from}: rows out of order")
            else:
                for line in rows or ():
                    f.write(line.encode())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError) and e.filename is None:
            e.filename = str(path)  # a full disk: say where
        raise
    _fsync_dir(path.parent)
    return result


def _first_line_of(path: Path) -> str:
    with open(path, encoding="utf-8", errors="replace", newline="") as f:
        return f.readline()


def _resume_part(path: Path, header: str, suite) -> tuple[_Ranges, bool]:
    """The finished episodes of a part file, read in a streaming pass, and whether its rows
    are exactly episodes ``0 .. k-1`` in order (the part file can then become
    ``episodes.csv`` by a rename). A torn last line is dropped (the file truncated to its
    last complete line); a file with other invalid lines is rewritten with its valid rows;
    one whose rows are out of order (or repeated) is read into memory, checked for
    conflicting duplicates and rewritten sorted."""
    _truncate_torn_tail(path)
    first = _first_line_of(path)
    if not first:
        _write_part(path, header)
        return _Ranges(), True
    if first != header:
        raise HarnessError(f"{path}: columns differ from this version's; remove it or drop --resume")
    src = iter(_lines(path))
    next(src)
    done, bad, ordered = _scan_rows(src, header, suite)
    if ordered and bad:
        done = _rewrite_valid(path, header, suite)
    if not ordered:
        src = iter(_lines(path))
        next(src)
        rows = _parse_rows(src, header, suite, path)[0]
        keys = sorted(rows)
        _write_part(path, header, (rows[k] for k in keys))
        done = _Ranges.of_sorted(keys)
    return done, done.is_prefix()


def _rewrite_valid(path: Path, header: str, suite) -> _Ranges:
    """Rewrite an ascending part file keeping only its valid rows (streaming, into a
    temporary file renamed over it: a kill leaves the old or the new file)."""
    done = _write_part(path, header, copy_from=path, suite=suite)
    assert done is not None
    return done


def _resume_final(final_path: Path, part_path: Path, header: str, suite) -> tuple[_Ranges, int, bool]:
    """Make the part file of a resume from a finished (possibly cut or damaged)
    ``episodes.csv``: its valid rows, copied in a streaming pass (a file cut mid-line loses
    its last, partial row, never glues it to the next one). Returns the finished episodes,
    the number of unusable lines and whether the rows are exactly ``0 .. k-1``."""
    first = _first_line_of(final_path)
    if first != header:
        bad = _count_lines(final_path) + (0 if first.endswith("\n") or not first else 1)
        _write_part(part_path, header)
        return _Ranges(), max(bad, 1) if first else 0, True
    src = iter(_lines(final_path))
    next(src)
    done, bad, ordered = _scan_rows(src, header, suite)
    if ordered:
        done = _write_part(part_path, header, copy_from=final_path, suite=suite)
        assert done is not None
    else:
        src = iter(_lines(final_path))
        next(src)
        rows, bad = _parse_rows(src, header, suite, final_path)
        keys = sorted(rows)
        _write_part(part_path, header, (rows[k] for k in keys))
        done = _Ranges.of_sorted(keys)
    return done, bad, done.is_prefix()


def read_episodes(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Columns of an ``episodes.csv`` (numbers as float64, NaN for empty; ``path`` as str),
    read row by row into typed buffers (8 bytes per number, no list of rows)."""
    from array import array

    nan = math.nan
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        bufs: list[Any] = [[] if name == "path" else array("d") for name in header]
        for r in reader:
            if len(r) != len(header):
                raise HarnessError(f"{path}: line {reader.line_num} has {len(r)} fields, the header {len(header)}")
            for buf, v, name in zip(bufs, r, header):
                buf.append(v if name == "path" else (float(v) if v != "" else nan))
    out: dict[str, np.ndarray] = {}
    for name, buf in zip(header, bufs):
        if name == "path":
            out[name] = np.asarray(buf, dtype=object)
        else:
            out[name] = np.frombuffer(buf, dtype=np.float64).copy() if len(buf) else np.zeros(0)
    return out


# --------------------------------------------------------------------------- summaries


def current_key(names: Iterable[str]) -> str:
    """The scenario column with the episode's (mean) current speed."""
    names = list(names)
    if "current_speed" in names:
        return "current_speed"
    for n in names:
        if "current" in n and ("speed" in n or "mean" in n):
            return n
    raise HarnessError(f"no current-speed scenario parameter among {names}")


def current_bins(values, width: float = CURRENT_BIN_WIDTH):
    """Bin edges (multiples of ``width``) covering ``values`` and the bin index of each."""
    v = np.asarray(values, dtype=np.float64)
    lo = math.floor(np.nanmin(v) / width + 1e-9) * width
    hi = math.ceil(np.nanmax(v) / width - 1e-9) * width
    nb = max(1, int(round((hi - lo) / width)))
    edges = lo + width * np.arange(nb + 1)
    idx = np.clip(np.floor((v - lo) / width + 1e-9).astype(int), 0, nb - 1)
    return edges, idx


def bin_label(edges, k: int) -> str:
    last = k == len(edges) - 2
    return f"[{edges[k]:.1f}, {edges[k + 1]:.1f}{']' if last else ')'}"


def summarize(cols: dict[str, np.ndarray]) -> dict[str, Any]:
    """Per-metric statistics, success rate and per-current-bin statistics."""

    n = len(cols["episode"])
    succ = cols["success"]
    k = float(np.nansum(succ))
    lo, hi = stats.wilson(k, n)
    out: dict[str, Any] = {
        "episodes": n,
        "success_rate": {"mean": k / n if n else None, "ci95": [lo, hi], "successes": int(k)},
        "metrics": {m: stats.describe(cols[m]) for m in rt.METRIC_NAMES},
    }
    ck = current_key(cols)
    edges, idx = current_bins(cols[ck])
    bins = []
    for b in range(len(edges) - 1):
        sel = idx == b
        nb = int(sel.sum())
        kb = float(np.nansum(succ[sel]))
        bins.append({
            "bin": bin_label(edges, b), "low": float(edges[b]), "high": float(edges[b + 1]), "n": nb,
            "iae_cross_track": stats.describe(cols["iae_cross_track"][sel]),
            "success_rate": kb / nb if nb else None,
        })
    out["by_current_speed"] = {"column": ck, "bins": bins}
    return out


# --------------------------------------------------------------------------- evaluate


def plan_batches(pending: Sequence[int], batch_size: int) -> list[list[int]]:
    return [list(pending[i:i + batch_size]) for i in range(0, len(pending), batch_size)]


def evaluate(
    suite,
    policy,
    out: str | os.PathLike,
    *,
    batch_size: int = DEFAULT_BATCH,
    threads: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    ray_num_cpus: int | None = 2,
    resume: bool = False,
    progress: bool = True,
    plots: bool = True,
    trajectories: int = 4,
    label: str | None = None,
    log: Callable[[str], None] | None = None,
    command: str | None = None,
    trust_model: bool = False,
) -> dict[str, Any]:
    """Evaluate ``policy`` (a :class:`rovtune.policies.Policy` or spec string) on every
    episode of ``suite`` (a :class:`Suite`, built-in name or TOML path); write the output
    folder described in the module docstring and return the summary. The folder is locked
    for the whole run (:func:`rovtune.outputs.output_lock`; ``command`` is recorded as the
    holder)."""
    suite = load_suite(suite)
    policy = make_policy(policy, trust=True) if trust_model else make_policy(policy)
    if callable(getattr(policy, "check_suite", None)):
        policy.check_suite(suite)  # suite-dependent policy arguments, before anything is written
    if batch_size < 1:
        raise HarnessError(f"batch size must be >= 1, got {batch_size}")
    if backend not in ("local", "ray"):
        raise HarnessError(f"backend must be 'local' or 'ray', got {backend!r}")
    if threads is not None and threads < 1:
        raise HarnessError(f"threads must be >= 1, got {threads}")
    check_backend(backend, ray_address)
    log = log or (lambda msg: print(msg, file=sys.stderr))
    with output_lock(out, command):
        return _evaluate_locked(suite, policy, Path(out), batch_size=batch_size, threads=threads,
                                backend=backend, ray_address=ray_address, ray_num_cpus=ray_num_cpus,
                                resume=resume, progress=progress, plots=plots, trajectories=trajectories,
                                label=label, log=log)


#: Outputs of an evaluate run recorded by older versions without a manifest.
LEGACY_OUTPUTS = ("episodes.part.csv", "episodes.csv", "summary.json", "iae_by_current.png", "trajectories.png")


def planned_outputs(plots: bool, trajectories: int) -> list[str]:
    """The files an evaluate run writes into its folder (``run.json["outputs"]``)."""
    out = ["run.json", "episodes.part.csv", "episodes.csv", "summary.json"]
    if plots:
        out.append("iae_by_current.png")
        if trajectories > 0:
            out.append("trajectories.png")
    return out


def _start_over_hint(outdir: Path) -> str:
    return (f"to start over, run again without --resume (this replaces every result in {outdir}) "
            "or use another --out")


def _resume_rows(outdir: Path, header: str, suite, identity: dict, log) -> tuple[_Ranges, bool, dict | None]:
    """For ``--resume``: prepare the part file with the finished rows to keep and return the
    finished episodes, whether they are exactly ``0 .. k-1`` in order, and the previous
    ``run.json`` (``None`` for an empty folder); :class:`HarnessError` when the folder's
    results cannot be trusted. Files are read in streaming passes."""
    run_path, part_path, final_path = outdir / "run.json", outdir / "episodes.part.csv", outdir / "episodes.csv"
    try:
        old = read_json_object(run_path)
    except (OSError, ValueError) as e:
        raise HarnessError(f"cannot resume: run.json is unreadable ({e}); {_start_over_hint(outdir)}") from None
    if old is None:
        found = [p.name for p in (part_path, final_path) if p.exists()]
        if found:
            raise HarnessError(f"cannot resume: {outdir} has {' and '.join(found)} but no run.json to say which run "
                               f"they belong to; {_start_over_hint(outdir)}")
        return _Ranges(), True, None
    changed = identity_changes(old.get("identity"), identity)
    if changed:
        raise HarnessError(f"{outdir} holds results of a different run (changed: {', '.join(changed)}); "
                           "use another --out or drop --resume")
    n = suite.episodes
    if part_path.exists():
        done, in_order = _resume_part(part_path, header, suite)
        return done, in_order, old
    if final_path.exists():
        done, bad, in_order = _resume_final(final_path, part_path, header, suite)
        if bad or done.count != n:
            log(f"resume: {final_path} is incomplete or damaged ({done.count} of {n} rows usable, "
                f"{bad} unusable lines); recomputing the missing episodes")
        return done, in_order, old
    return _Ranges(), True, old


def _evaluate_locked(suite, policy, outdir: Path, *, batch_size, threads, backend, ray_address, ray_num_cpus,
                     resume, progress, plots, trajectories, label, log) -> dict[str, Any]:
    cols = columns()
    header = ",".join(cols) + "\n"
    n = suite.episodes
    identity = run_identity(suite, policy, cols)
    outputs = planned_outputs(plots, trajectories)
    meta = {
        "format": FORMAT_VERSION,
        "suite": suite.name,
        "suite_sha256": suite_hash(suite),
        "episodes": n,
        "base_seed": suite.base_seed,
        "policy": policy.describe(),
        "columns": cols,
        "identity": identity,
    }
    run_path, part_path = outdir / "run.json", outdir / "episodes.part.csv"
    final_path = outdir / "episodes.csv"
    done = _Ranges()
    # in_order: the part file holds exactly episodes 0 .. next_ep - 1 in order (then it
    # becomes episodes.csv by a rename); else it is sorted in memory at the end
    in_order = True
    if resume:
        done, in_order, old = _resume_rows(outdir, header, suite, identity, log)
        if old is not None and isinstance(old.get("outputs"), list):
            outputs = list(dict.fromkeys(outputs + [o for o in old["outputs"] if isinstance(o, str)]))
    else:
        try:
            old = read_json_object(run_path)
        except (OSError, ValueError):
            old = None
        previous = old.get("outputs") if old is not None and isinstance(old.get("outputs"), list) else LEGACY_OUTPUTS
        if part_path.exists():
            kept = max(_count_lines(part_path) - 1, 0)
            if kept:
                log(f"starting over in {outdir}: discarding {kept} finished episodes of an earlier run "
                    "(use --resume to keep them)")
        remove_outputs(outdir, previous, keep=("run.json",))
        for p in (part_path, final_path, outdir / "summary.json"):
            p.unlink(missing_ok=True)
    meta_run = dict(meta, outputs=outputs, started=time.strftime("%Y-%m-%dT%H:%M:%S"))
    write_json(run_path, meta_run)
    if not part_path.exists():
        _write_part(part_path, header)

    kept = done.count
    to_run = n - kept
    batches = iter_batches(done.pending(n), batch_size)  # lazily: nothing is enumerated up front
    delay = float(os.environ.get(DELAY_ENV, "0") or 0)
    name = label or policy.spec
    if resume and kept:
        log(f"resume: {kept} of {n} episodes already done, {to_run} to go")
    state = {"saved": kept, "next": kept if in_order else -1}

    def on_done(eps: list[int], lines: list[str]) -> None:
        try:
            with open(part_path, "ab") as f:
                f.write("".join(lines).encode())
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            if e.filename is None:
                e.filename = str(part_path)  # a full disk: say where
            raise
        # batches are ascending; contiguous from the expected next episode keeps the order
        if eps and state["next"] == eps[0] and eps[-1] - eps[0] == len(eps) - 1:
            state["next"] = eps[-1] + 1
        else:
            state["next"] = -1
        state["saved"] += len(eps)
        bar.update(len(eps))
        if delay:
            time.sleep(delay)

    t0 = time.perf_counter()
    bar = progress_bar(n, kept, f"{name} on {suite.name}", progress)
    try:
        if backend == "local":
            for eps in batches:
                on_done(eps, run_batch(suite, policy, eps, threads))
        else:
            _run_ray(suite, policy, batches, threads, ray_address, ray_num_cpus, on_done)
    except KeyboardInterrupt:
        bar.close()
        log(f"interrupted: {state['saved']} of {n} episodes are saved in {part_path}; rerun with --resume")
        raise
    bar.close()
    wall = time.perf_counter() - t0

    if state["next"] == n:
        # the part file is episodes.csv already (fsync'ed after each batch): rename it
        os.replace(part_path, final_path)
    else:  # rows out of order (a resume of a damaged or reordered file): sort in memory
        src = iter(_lines(part_path))
        next(src, None)
        rows = _parse_rows(src, header, suite, part_path)[0]
        missing = [i for i in range(n) if i not in rows]
        if missing:
            raise RuntimeError(f"episodes missing after the run: {missing[:10]}")
        write_atomic(final_path, header + "".join(rows[i] for i in range(n)))
        del rows
        part_path.unlink()
    _fsync_dir(outdir)

    # the summary (and the figures) need the finished columns: one streaming read of the file
    cols_data = read_episodes(final_path)
    summary = summarize(cols_data)
    summary = {"suite": suite.name, "policy": policy.describe(), **summary}
    write_json(outdir / "summary.json", jsonable(summary))
    meta_run.update(finished=time.strftime("%Y-%m-%dT%H:%M:%S"), wall_time_s=wall,
                    episodes_run=to_run, backend=backend, batch_size=batch_size,
                    threads=threads, episodes_per_s=(to_run / wall if wall > 0 else None))
    write_json(run_path, jsonable(meta_run))
    if plots:
        make_plots(suite, policy, cols_data, outdir, trajectories=trajectories, threads=threads, label=name)
    summary["wall_time_s"] = wall
    summary["episodes_run"] = to_run
    return summary


#: Ray batches in flight (submitted or finished but not yet written) per Ray CPU: the
#: reorder buffer that writes batches in episode order holds at most this many per CPU.
RAY_WINDOW_PER_CPU = 2


def _run_ray(suite, policy, batches, threads, address, num_cpus, on_done) -> None:
    try:
        import ray
    except ImportError:
        raise HarnessError("--backend ray needs ray (pip install 'rovtune[ray]')") from None
    started = False
    if not ray.is_initialized():
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        except Exception as e:  # ConnectionError, RuntimeError, ValueError, ray's own errors
            where = f"at {address}" if address else "locally"
            raise HarnessError(f"--backend ray: cannot start or reach Ray {where}: {_first_line(e)}") from None
        started = True
    try:
        task = ray.remote(num_cpus=1)(_ray_task)
        toml = suite.to_toml()
        pol_ref = ray.put(policy)
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        window = max(2, RAY_WINDOW_PER_CPU * cpus)
        # a bounded window of batches: submitted lazily, written in submission order
        inflight: dict[Any, int] = {}  # ref -> sequence number
        finished: dict[int, tuple[list[int], list[str]]] = {}
        seq_next, seq_write = 0, 0
        batches = iter(batches)
        exhausted = False
        while True:
            while not exhausted and len(inflight) + len(finished) < window:
                eps = next(batches, None)
                if eps is None:
                    exhausted = True
                    break
                inflight[task.remote(toml, pol_ref, eps, threads or 1)] = seq_next
                seq_next += 1
            if not inflight:
                break
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                seq = inflight.pop(ref)
                try:
                    finished[seq] = ray.get(ref)
                except ray.exceptions.RayError as e:
                    cause = getattr(e, "cause", None) or e
                    raise HarnessError(f"--backend ray: a batch failed: {type(cause).__name__}: "
                                       f"{_first_line(cause)}; finished batches are saved, rerun with "
                                       "--resume") from None
            while seq_write in finished:
                on_done(*finished.pop(seq_write))
                seq_write += 1
    finally:
        if started:
            ray.shutdown()


def check_backend(backend: str, address: str | None) -> None:
    """Before anything is written: ``ray`` is importable for ``backend="ray"`` and the cluster
    at ``address`` (if given) accepts connections; else :class:`HarnessError`."""
    if backend != "ray":
        return
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise HarnessError("--backend ray needs ray (pip install 'rovtune[ray]')")
    if address:
        _probe_ray_address(address)


def _probe_ray_address(address: str, timeout: float = 5.0) -> None:
    """Fail fast (:class:`HarnessError`) when ``HOST:PORT`` (or ``ray://HOST:PORT``) of a Ray
    cluster accepts no TCP connection: ``ray.init`` would retry for minutes, logging to stderr.
    ``auto`` / ``local`` and addresses without a port are left to Ray."""
    import socket

    text = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as e:
        raise HarnessError(f"--backend ray: cannot reach Ray at {address}: {e.strerror or e}") from None


def _first_line(exc: BaseException) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__


# --------------------------------------------------------------------------- plots


def record_trajectories(suite, policy, episodes: Sequence[int], threads=None) -> list[dict]:
    """Trajectories of a few episodes: full-rate :func:`trace_episode` for constant-gain
    policies, one point per decision for online policies; with each episode's path."""
    episodes = list(episodes)
    if not episodes:
        return []
    seeds = seeds_of(suite, episodes)
    n = len(episodes)
    eng = rt.Engine(suite, n, threads=threads, autoreset="disabled", **engine_kwargs(policy))
    out = []
    try:
        obs = eng.reset(seeds)
        paths = [eng.path_points(j, 512) for j in range(n)]
        gains = policy.episode_gains(suite, seeds, threads=threads)
        if gains is not None:
            for j, ep in enumerate(episodes):
                tr = rt.trace_episode(suite, int(seeds[j]), np.ascontiguousarray(gains[j]),
                                      controller=policy.controller)
                out.append({"episode": ep, "x": np.asarray(tr["x"]), "y": np.asarray(tr["y"]), "path": paths[j],
                            "iae": tr["metrics"]["iae_cross_track"]})
        else:
            st = eng.state()
            xs, ys = [st["x"].copy()], [st["y"].copy()]
            policy.start(eng, obs)
            for _ in range(eng.max_decisions + 1):
                if eng.done().all():
                    break
                act = policy.act(eng, obs)
                obs = (eng.step_gains(act) if policy.output == "gains" else eng.step(act))[0]
                st = eng.state()
                xs.append(st["x"].copy())
                ys.append(st["y"].copy())
            mets = eng.episode_metrics()
            X, Y = np.array(xs), np.array(ys)
            for j, ep in enumerate(episodes):
                keep = np.r_[True, np.any(np.diff(np.c_[X[:, j], Y[:, j]], axis=0) != 0, axis=1)]
                out.append({"episode": ep, "x": X[keep, j], "y": Y[keep, j], "path": paths[j],
                            "iae": float(mets["iae_cross_track"][j])})
    finally:
        eng.close()
    return out


def make_plots(suite, policy, cols, outdir: Path, *, trajectories: int = 4, threads=None, label=None) -> None:
    from rovtune import plots

    ck = current_key(cols)
    edges, idx = current_bins(cols[ck])
    groups = [cols["iae_cross_track"][idx == b] for b in range(len(edges) - 1)]
    plots.box_by_bin(
        {label or policy.spec: groups}, [bin_label(edges, b) for b in range(len(edges) - 1)],
        outdir / "iae_by_current.png", xlabel="mean current speed bin (m/s)",
        ylabel="cross-track IAE (m s)", title=f"{label or policy.spec} on {suite.name}",
    )
    k = min(trajectories, suite.episodes)
    if k > 0:
        trajs = record_trajectories(suite, policy, range(k), threads=threads)
        plots.trajectories(trajs, outdir / "trajectories.png", title=f"{label or policy.spec} on {suite.name}")


# --------------------------------------------------------------------------- CLI

_EVAL_DOC = """Evaluate one policy on every episode of a suite (episode i: seed base_seed + i).

Writes OUT/episodes.csv (one row per episode: seed, scenario parameters, every metric,
the gains used), OUT/summary.json (per metric mean, median, 95 % CI; success rate), and
OUT/iae_by_current.png, OUT/trajectories.png. Results are appended batch by batch; a
killed run continues with --resume, and episodes.csv is byte-identical for any
--threads, --batch-size and --backend.

Policy specs:
  paper                        the paper's fixed fuzzy P+ID settings
  pid                          conventional PID (eq. 8)
  optimized[:GAINS.json]       fixed gains from `rovtune tune` (default: shipped CMA-ES gains)
  schedule[:TABLE.json|.toml]  gain table over (u_cmd, current speed), bilinear interpolation
  schedule:FILE.py:FUNC        a Python gain schedule FUNC(u_cmd, current_speed) -> gains,
  schedule:MODULE:FUNC         from a file (runs it) or an importable module
  policy:FILE.py:CLASS         any rovtune.policies.Policy subclass (constant or online),
  policy:MODULE:CLASS          built with no arguments
  oracle[:BUDGET]              per-episode best constant gains (CMA-ES, BUDGET sims/episode)
  oracle-ext[:BUDGET]          the same, also searching k_N and psi_l
  oracle-schedule[:PHASES[:BUDGET]]
                               per-episode clairvoyant piecewise-constant gains: PHASES
                               equal phases (default 10), CMA-ES from the oracle constant,
                               BUDGET sims/episode (default 801; docs/harness.md)
  oracle-schedule-ext[:PHASES[:BUDGET]]  the same, also k_N and psi_l
  sb3:MODEL_DIR | sb3:NAME     a trained model folder (safe format), or a shipped model by
                               name (ppo_fuzzy_tuner, ppo_extended_tuner); pickled SB3
                               folders only with --trust-model (see docs/security.md)
"""


def add_eval_arguments(p: argparse.ArgumentParser) -> None:
    """The options ``rovtune evaluate`` and ``rovtune compare`` share (episodes, batching,
    threads, backend, resume, progress, plots, --trust-model)."""
    p.add_argument("--episodes", type=positive_int, default=None, metavar="N",
                   help="override the suite's episode count")
    p.add_argument("--batch-size", type=positive_int, default=DEFAULT_BATCH,
                   help=f"environments per engine batch (default {DEFAULT_BATCH}); results do not depend on it")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="engine threads (default: all cores); results do not depend on it")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local (default) or ray (batches as Ray tasks; identical results)")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster address for --backend ray (default: start a local Ray with --ray-num-cpus)")
    p.add_argument("--ray-num-cpus", type=positive_int, default=2, help="CPUs of a local Ray instance (default 2)")
    p.add_argument("--resume", action="store_true", help="keep finished episodes of an interrupted run in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="no figures")
    p.add_argument("--trust-model", action="store_true",
                   help="allow sb3: models stored only as pickles (model.zip, vecnormalize.pkl): loading them "
                        "can run code from the folder; use only for models you made (see docs/security.md)")


def add_parser(sub):
    p = sub.add_parser("evaluate", help="evaluate one policy on a suite (episodes.csv, summary.json, plots)",
                       description=_EVAL_DOC, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", required=True, help="built-in suite name (paper, train, test, stress) or TOML file")
    p.add_argument("--policy", required=True, metavar="SPEC", help="policy spec (see above)")
    p.add_argument("--out", required=True, type=output_dir, metavar="DIR", help="output folder")
    p.add_argument("--trajectories", type=int, choices=range(0, 17), default=4, metavar="K",
                   help="episodes drawn in trajectories.png (default 4; 0: none)")
    add_eval_arguments(p)
    p.set_defaults(func=run)
    return p


def _g(v, spec: str = ".4g") -> str:
    return "n/a" if v is None or not math.isfinite(v) else format(v, spec)


def _pct(v) -> str:
    """A fraction as a percentage with one decimal (``n/a`` when missing)."""
    return _g(None if v is None else 100 * v, ".1f")


def run(args) -> int:
    suite = load_suite(args.suite, args.episodes)
    s = evaluate(suite, args.policy, args.out, batch_size=args.batch_size, threads=args.threads,
                 backend=args.backend, ray_address=args.ray_address, ray_num_cpus=args.ray_num_cpus,
                 resume=args.resume, progress=not args.no_progress, plots=not args.no_plots,
                 trajectories=args.trajectories, trust_model=args.trust_model)
    m = s["metrics"]
    sr = s["success_rate"]
    print(f"{args.policy} on {suite.name}: {s['episodes']} episodes ({s['episodes_run']} run now, "
          f"{s['wall_time_s']:.1f} s)")
    for k in ("iae_cross_track", "rms_cross_track", "rms_heading_error", "rudder_variation", "converge_time"):
        d = m[k]
        if d["mean"] is None:
            continue
        print(f"  {k:20s} mean {_g(d['mean'])} [{_g(d['ci95'][0])}, {_g(d['ci95'][1])}]  median {_g(d['median'])}"
              + (f"  ({d['n_missing']} never)" if k == "converge_time" and d["n_missing"] else ""))
    print(f"  success rate         {_pct(sr['mean'])} % [{_pct(sr['ci95'][0])}, {_pct(sr['ci95'][1])}]")
    c = m["certified_fraction"]
    print(f"  certified fraction   {_pct(c['mean'])} % [{_pct(c['ci95'][0])}, {_pct(c['ci95'][1])}] of the time "
          "with gains the engine's stability certificate accepts (docs/stability.md)")
    print(f"wrote {Path(args.out) / 'episodes.csv'} and summary.json")
    return 0
