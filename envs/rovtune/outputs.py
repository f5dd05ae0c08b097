"""Output folders: atomic writes, one writer per folder, and the manifest of a run's outputs.

* :func:`write_atomic` / :func:`write_json`: write to ``NAME.tmp``, fsync, rename; the
  temporary file is removed when the write fails (a full disk leaves no ``*.tmp``).
* :func:`output_lock`: an exclusive OS lock (the ``filelock`` package: ``fcntl.flock``
  on POSIX) on ``OUT/.rovtune.lock`` for as long as a command writes into ``OUT``. The
  holder's pid, host and command are in ``OUT/.rovtune.lock.holder.json``, so a second
  process fails at once with :class:`OutputError` naming the folder and the holder. The
  lock is re-entrant within a thread (the CLI takes it, then ``evaluate`` takes it again;
  another thread of the same process is refused like another process) and released by the
  OS when the process dies.
* :func:`remove_outputs`: delete the files a previous run listed in its manifest (and only
  those), so that a rerun never leaves stale outputs beside new results.
* :func:`sha256_text` / :func:`sha256_file`: the content digests of run identities.
* :func:`jsonable`: results (NumPy scalars and arrays, tuples, non-finite floats) as plain
  JSON values; every JSON file rovtune writes goes through :func:`write_json`.

This module is the one owner of rovtune's file output: the commands (``evaluate``,
``compare``, ``tune``, ``train``, ``reproduce``, ``demo``, ``bench``) import it, it imports
no other rovtune module.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

#: The lock file and its holder record inside a locked output folder.
LOCK_NAME = ".rovtune.lock"
HOLDER_NAME = ".rovtune.lock.holder.json"


class OutputError(ValueError):
    """An output folder cannot be used (locked by another process, not writable); the
    message names the folder."""


# --------------------------------------------------------------------------- digests


def sha256_text(text: str | bytes) -> str:
    return hashlib.sha256(text.encode() if isinstance(text, str) else text).hexdigest()


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------- atomic writes


def fsync_dir(path: str | os.PathLike) -> None:
    """fsync a folder (its entries), ignoring file systems that do not support it."""
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_atomic(path: str | os.PathLike, data: str | bytes) -> None:
    """Write ``data`` to ``path`` via ``path.tmp``, fsync, rename. On any failure the
    temporary file is removed and ``path`` is unchanged."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(e, OSError) and e.filename is None:
            e.filename = str(path)  # a full disk: say where
        raise
    fsync_dir(path.parent)


def jsonable(obj: Any) -> Any:
    """``obj`` with plain JSON values: mappings with string keys, lists for tuples and
    arrays, ``float``/``int``/``bool`` for NumPy scalars, ``None`` for NaN and infinities."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_json(path: str | os.PathLike, obj) -> None:
    """``obj`` as indented JSON, written atomically; non-finite floats are an error (pass
    results through :func:`jsonable` first)."""
    write_atomic(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def load_json(path: str | os.PathLike, error: type[Exception] = ValueError) -> Any:
    """The JSON value in the file ``path``. Any failure is ``error`` with a message naming the
    file and saying why (unreadable, not UTF-8, not JSON with the position), never echoing the
    content; a missing file is :class:`FileNotFoundError` (callers that treat it as "none"
    catch it)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise
    except OSError as e:
        raise error(f"cannot read {p}: {e.strerror}") from None
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise error(f"{p}: not UTF-8 text") from None
    except json.JSONDecodeError as e:
        raise error(f"{p}: not valid JSON ({e.msg} at line {e.lineno}, column {e.colno})") from None


def read_json_object(path: str | os.PathLike) -> dict | None:
    """The JSON object in ``path``; ``None`` if the file is missing; :class:`ValueError`
    (saying why, without echoing the content) if it is not a readable JSON object."""
    p = Path(path)
    try:
        obj = load_json(p)
    except FileNotFoundError:
        return None
    if not isinstance(obj, dict):
        raise ValueError(f"{p}: expected a JSON object, got {type(obj).__name__}")
    return obj


# --------------------------------------------------------------------------- manifest


def _safe_name(name) -> str | None:
    """A manifest entry if it names a file inside the folder (relative, no ``..``)."""
    if not isinstance(name, str) or not name or name.startswith(("/", "\\")) or "\\" in name:
        return None
    parts = name.split("/")
    if any(p in ("", ".", "..") for p in parts):
        return None
    return name


def remove_previous_run(folder: str | os.PathLike, manifest: str, *, legacy_marker: str,
                        legacy_outputs: Iterable[str]) -> list[str]:
    """Remove what the previous run into ``folder`` wrote: the files its ``manifest`` (a JSON
    object with an ``outputs`` list) names, or, for a folder an older version wrote before
    there was a manifest (``legacy_marker`` exists), ``legacy_outputs``. Returns the names
    removed; never touches other files."""
    folder = Path(folder)
    try:
        old = read_json_object(folder / manifest)
    except (OSError, ValueError):
        old = None
    if old is not None and isinstance(old.get("outputs"), list):
        return remove_outputs(folder, old["outputs"])
    if (folder / legacy_marker).exists():
        return remove_outputs(folder, legacy_outputs)
    return []


def remove_outputs(folder: str | os.PathLike, names: Iterable, *, keep: Iterable[str] = ()) -> list[str]:
    """Remove the files ``names`` (relative to ``folder``, as listed by a previous run's
    manifest) except ``keep``; entries that are not plain relative paths inside the folder,
    and directories, are ignored. Folders left empty by the removal are removed too.
    Returns the names removed."""
    folder = Path(folder)
    keep = set(keep)
    removed = []
    parents = set()
    for raw in names:
        name = _safe_name(raw)
        if name is None or name in keep:
            continue
        p = folder / name
        if p.is_symlink() or p.is_file():
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
            removed.append(name)
            if "/" in name:
                parents.add(p.parent)
    for d in sorted(parents, key=lambda q: -len(q.parts)):
        with contextlib.suppress(OSError):
            d.rmdir()  # only if empty
    return removed


# --------------------------------------------------------------------------- lock

_held: dict[str, list] = {}
_held_guard = threading.Lock()


def _holder_text(folder: Path) -> str:
    try:
        h = json.loads((folder / HOLDER_NAME).read_text())
        return f"pid {h.get('pid')} on {h.get('host')}, started {h.get('started')}: {h.get('command')}"
    except (OSError, ValueError, AttributeError):
        return "holder unknown"


def _create_dirs(folder: Path) -> list[Path]:
    """``mkdir -p folder``; returns the folders created (deepest last)."""
    missing = []
    p = folder
    while not p.exists() and not p.is_symlink():
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    if folder.is_symlink() and not folder.exists():
        raise OutputError(f"{folder}: a symbolic link to a missing target")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{folder}: exists and is not a folder") from None
    except OSError as e:
        raise OutputError(f"cannot create the output folder {folder}: {e.strerror or e}") from None
    return list(reversed(missing))


@contextlib.contextmanager
def output_lock(folder: str | os.PathLike, command: str | None = None) -> Iterator[Path]:
    """Hold the exclusive lock of output folder ``folder`` (created if missing) for the
    duration of the ``with`` block; :class:`OutputError` if another process holds it.
    Folders created here are removed again if the block leaves them empty."""
    from filelock import FileLock, Timeout

    folder = Path(folder)
    created = _create_dirs(folder)
    key = os.path.realpath(folder)
    with _held_guard:
        entry = _held.get(key)
        if entry is not None and entry[2] == threading.get_ident():
            entry[1] += 1
    if entry is not None and entry[2] != threading.get_ident():
        _remove_created(created)
        raise OutputError(f"{folder} is in use by another thread of this process; "
                          "wait for it to finish or use another folder")
    if entry is not None:  # re-entrant within this thread
        try:
            yield folder
        finally:
            with _held_guard:
                entry[1] -= 1
        return
    lock = FileLock(os.path.join(key, LOCK_NAME), timeout=0, thread_local=False)
    try:
        lock.acquire()
    except Timeout:
        _remove_created(created)
        raise OutputError(
            f"{folder} is in use by another rovtune process ({_holder_text(folder)}); "
            "wait for it to finish or use another --out") from None
    except OSError as e:
        _remove_created(created)
        raise OutputError(f"cannot lock the output folder {folder}: {e.strerror or e}") from None
    entry = [lock, 1, threading.get_ident()]
    with _held_guard:
        _held[key] = entry
    holder = Path(key) / HOLDER_NAME
    try:
        try:
            write_json(holder, {"pid": os.getpid(), "host": socket.gethostname(),
                                "command": command or " ".join(["rovtune", *sys.argv[1:]]),
                                "started": time.strftime("%Y-%m-%dT%H:%M:%S")})
        except OSError as e:
            raise OutputError(f"cannot write to the output folder {folder}: {e.strerror or e}") from None
        yield folder
    finally:
        with _held_guard:
            _held.pop(key, None)
        with contextlib.suppress(OSError):
            holder.unlink()
        lock.release()
        _remove_created(created)


def _remove_created(created: list[Path]) -> None:
    """Remove the folders :func:`_create_dirs` made if nothing but the lock file is in them
    (the command failed before writing anything)."""
    for d in reversed(created):  # deepest first
        with contextlib.suppress(OSError):
            if os.listdir(d) == [LOCK_NAME]:
                (d / LOCK_NAME).unlink()
            d.rmdir()


def remove_folder_outputs(folder: str | os.PathLike, names: Iterable) -> bool:
    """Remove the listed outputs of a folder a previous run made (under its lock, so never
    under a running writer), then the folder itself if nothing else is left in it.
    Returns whether the folder is gone."""
    folder = Path(folder)
    if not folder.is_dir() or folder.is_symlink():
        return False
    with output_lock(folder):
        remove_outputs(folder, names)
        key = Path(os.path.realpath(folder))
        with contextlib.suppress(OSError):
            (key / HOLDER_NAME).unlink()
        if os.listdir(key) == [LOCK_NAME]:
            with contextlib.suppress(OSError):
                (key / LOCK_NAME).unlink()
                key.rmdir()
    return not folder.exists()
