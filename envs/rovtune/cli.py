"""The ``rovtune`` command line.

Subcommands::

    rovtune reproduce --out DIR                  the paper scenario, metrics and figures 2-5
    rovtune evaluate  --suite S --policy P --out DIR
    rovtune compare   --suite S --policies P1,P2,... --out DIR
    rovtune tune      --method cma|optuna --suite S --budget N --out DIR
    rovtune train     --algo ppo ...             (needs the agents extra)
    rovtune bench     --out DIR
    rovtune demo      --out results              reproduce, tune, train, compare, certify
    rovtune animate   --suite S --policy P --out FILE.gif
    rovtune certify   POLICIES [--suite S] --out DIR   the whole-loop stability certificate
    rovtune suite     show|check|init|schema ...   suite files

``rovtune COMMAND --help`` explains each. Bad arguments exit with code 2 and a one-line
message naming the argument (``rovtune COMMAND: error: ...``; argparse's checks, with the
shared argument types of :mod:`rovtune.argtypes`, come first); multi-line messages of the
native module, e.g. a TOML parse error with its source excerpt, are joined into that one
line by :func:`one_line`. A command whose optional dependencies are missing says which.

Every command with ``--out`` runs holding the exclusive lock of that folder
(:func:`rovtune.outputs.output_lock`): a second process writing into the same folder exits
with code 2 naming the folder and the holder. Errors of files the user hands in (unreadable,
not UTF-8, corrupt archives, invalid YAML/JSON/TOML), of the output folder (full disk,
``/proc``, a dangling symlink) and of the Ray backend are the same one line and exit code 2,
without the file's content; anything else is an internal error: one line, exit code 1
(``ROVTUNE_DEBUG=1`` shows the traceback).
Subcommand modules are imported only when their command runs (``train`` and ``bench``
only then), so ``rovtune --help`` is quick and works without stable-baselines3.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import shlex
import sys
from typing import Sequence

from rovtune.argtypes import output_dir
from rovtune.outputs import output_lock

# The command modules are imported by name when the parser is built (an optional command only
# when it is the one selected), and the error types of harness/policies and the native module
# at dispatch: `rovtune --help` works without the agents extra.

#: Subcommands implemented by this package's modules: name -> (module, one-line help).
COMMANDS = {
    "reproduce": ("rovtune.reproduce", "the paper scenario (docs/model.md section 7): PID vs fuzzy P+ID, metrics and figs 2-5"),
    "evaluate": ("rovtune.harness", "evaluate one policy on a suite (episodes.csv, summary.json, plots)"),
    "compare": ("rovtune.compare", "evaluate several policies on the same episodes, paired comparison table"),
    "tune": ("rovtune.tune", "optimise fixed gains or a gain schedule offline (CMA-ES or Optuna TPE)"),
    "train": ("rovtune.train", "train a stable-baselines3 online gain tuner (needs rovtune[agents])"),
    "bench": ("rovtune.bench", "throughput benchmarks of the engine, the vector env and the baselines"),
    "demo": ("rovtune.demo", "the main job of `make demo`: reproduce, tune, train, compare, certify (< 10 min)"),
    "animate": ("rovtune.animate", "an animation (.gif or .mp4) of one episode: the view follows the vehicle, gains and current shown"),
    "certify": ("rovtune.certify", "the loop certificate of fixed gains or schedules over speeds and path radii, or of sampled decisions of any policy"),
    "suite": ("rovtune.suite_cli", "show, check and start suite files: suite show NAME|FILE, suite check FILE, suite init"),
}
#: Commands whose modules may be missing or need optional dependencies.
OPTIONAL = ("train", "bench")


class UsageError(Exception):
    """A bad argument found after parsing; printed with the command name, exit code 2."""


#: A line of a TOML parse error's source excerpt (``  |``, ``1 | name = "x``, ``  |   ^``).
_EXCERPT_LINE = re.compile(r"^\s*\d*\s*\|")
#: A caret line under an excerpt line (YAML's and Python's error snippets).
_CARET_LINE = re.compile(r"^\s*\^+\s*$")
#: ANSI escape sequences (colours, cursor movement).
_ANSI = re.compile(r"\x1b(\[[0-?]*[ -/]*[@-~]|[@-Z\\-_])")


def one_line(message: object) -> str:
    """``message`` on one line: blank lines, ANSI escapes and source-excerpt lines (a TOML
    excerpt's ``|`` lines; a line followed by a ``^`` marker, and the marker) dropped, the
    rest joined with ``": "`` (serde's ``in `field``` continuation with a space)."""
    lines = [ln.strip() for ln in _ANSI.sub("", str(message)).splitlines()]
    keep = []
    for i, line in enumerate(lines):
        if not line or _EXCERPT_LINE.match(line) or _CARET_LINE.match(line):
            continue
        if i + 1 < len(lines) and _CARET_LINE.match(lines[i + 1]):
            continue  # the source line a caret points into: file content, not message
        keep.append(line)
    out = ""
    for line in keep:
        if not out:
            out = line
        elif line.startswith("in `"):
            out += " " + line
        else:
            out += ": " + line
    return "".join(ch for ch in out if ch.isprintable())


def _selected(argv: Sequence[str]) -> str | None:
    for a in argv:
        if not a.startswith("-"):
            return a
    return None


def _unavailable(name: str, module: str, exc: BaseException):
    def run(args) -> int:
        missing = getattr(exc, "name", None)
        if isinstance(exc, ModuleNotFoundError) and missing == module:
            why = f"this build of rovtune has no {module} module"
        elif isinstance(exc, ModuleNotFoundError) and missing:
            why = f"it needs the Python package {missing!r}, which is not installed"
        else:
            why = f"importing {module} failed: {exc}"
        hint = " (install the agents extra: pip install 'rovtune[agents]')" if name == "train" else ""
        print(f"rovtune {name}: not available: {why}{hint}", file=sys.stderr)
        return 1

    return run


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors: ``PROG: error: MESSAGE (see PROG --help)``, exit code 2
    (no usage block; subcommand parsers inherit the class)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The full parser; optional commands are imported only if ``argv`` selects them."""
    try:
        from rovtune import __version__ as version
    except Exception:  # pragma: no cover - the native module failed to import
        version = "unknown"
    parser = OneLineParser(
        prog="rovtune", description=plain_text(__doc__ or ""), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"rovtune {version}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    chosen = _selected(argv)
    for name, (module, help_text) in COMMANDS.items():
        if name in OPTIONAL and chosen != name:
            sub.add_parser(name, help=help_text, add_help=False)  # placeholder for the listing
            continue
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:
            if name not in OPTIONAL:
                raise
            p = sub.add_parser(name, help=help_text, description=f"{help_text}\n(not available here)")
            p.set_defaults(func=_unavailable(name, module, exc))
            parser.set_defaults(_unavailable=name)
            continue
        p = mod.add_parser(sub)
        plain_help(p)
        if p.get_default("func") is None:
            p.set_defaults(func=mod.run)
        p.set_defaults(_out_dest=_output_folder_dest(p))
    return parser


_ROLE = re.compile(r":[a-z]+:`~?([^`]+)`")  # :meth:`Engine.x`, :class:`~a.B`
_LITERAL = re.compile(r"``([^`]+)``")
_INTERPRETED = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")
_BULLET = re.compile(r"^(\s*)\* ", re.MULTILINE)
_LITERAL_BLOCK = re.compile(r"::$", re.MULTILINE)  # "Subcommands::" introduces a block


def plain_text(text: str | None) -> str | None:
    """Docstring markup (reStructuredText roles, literals, bold, ``*`` bullets) as plain
    text, for ``--help``: the module docstrings double as help pages."""
    if not text:
        return text
    for pattern in (_ROLE, _LITERAL, _INTERPRETED, _BOLD):
        text = pattern.sub(r"\1", text)
    return _LITERAL_BLOCK.sub(":", _BULLET.sub(r"\1- ", text))


def plain_help(p: argparse.ArgumentParser) -> None:
    """Rewrite a command parser's description, epilog and argument help as plain text."""
    p.description, p.epilog = plain_text(p.description), plain_text(p.epilog)
    for action in p._actions:
        action.help = plain_text(action.help)


def _output_folder_dest(p: argparse.ArgumentParser) -> str | None:
    """The ``dest`` of the command's ``--out`` when it is an output folder (argparse type
    :func:`rovtune.argtypes.output_dir`), else ``None`` (e.g. ``animate --out FILE``)."""
    for action in p._actions:
        if "--out" in action.option_strings and action.type is output_dir:
            return action.dest
    return None


def _error_types():
    import rovtune
    from rovtune.certify import CertifyError
    from rovtune.harness import HarnessError
    from rovtune.outputs import OutputError
    from rovtune.policies import PolicyError

    return (UsageError, HarnessError, PolicyError, OutputError, CertifyError, rovtune.ConfigError)


def _input_error_types() -> tuple[type[BaseException], ...]:
    """Errors of files and folders the user hands in (reported like bad arguments)."""
    import zipfile

    types: list[type[BaseException]] = [OSError, ValueError, zipfile.BadZipFile, EOFError]
    try:
        import yaml

        types.append(yaml.YAMLError)
    except ImportError:  # pragma: no cover - pyyaml is a dependency
        pass
    try:
        import pickle

        types.append(pickle.UnpicklingError)
    except ImportError:  # pragma: no cover
        pass
    return tuple(types)


#: Local variable names that hold the file a loader was reading (see :func:`_file_of`).
_PATH_LOCALS = ("path", "p", "cfg_path", "zip_path", "file", "filename", "vn", "src")


def _file_of(exc: BaseException) -> str | None:
    """The file an exception is about: ``OSError.filename``, else the innermost frame of its
    traceback with a local variable naming an existing file (a decode error of a file
    read with ``Path.read_text`` carries no path of its own)."""
    name = getattr(exc, "filename", None)
    if name:
        return os.fsdecode(name)
    tb, found = exc.__traceback__, None
    while tb is not None:
        loc = tb.tb_frame.f_locals
        for k in _PATH_LOCALS:
            v = loc.get(k)
            if isinstance(v, (str, os.PathLike)):
                try:
                    if os.path.isfile(v):
                        found = os.fsdecode(v)
                        break
                except (TypeError, ValueError):
                    pass
        tb = tb.tb_next
    return found


def describe_error(exc: BaseException) -> str:
    """One line for an input error, naming the file but never quoting its content."""
    if isinstance(exc, UnicodeDecodeError):
        where = _file_of(exc)
        msg = (f"not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})"
               if isinstance(exc.object, (bytes, bytearray)) and exc.start < len(exc.object) else "not UTF-8 text")
        return f"{where}: {msg}" if where else msg
    if isinstance(exc, OSError) and not type(exc).__module__.startswith("rovtune"):
        what = exc.strerror or one_line(exc) or type(exc).__name__
        where = _file_of(exc)
        return f"{where}: {what}" if where else what
    text = one_line(exc)
    if type(exc).__module__.startswith(("zipfile", "yaml", "pickle", "_pickle")) or isinstance(exc, EOFError):
        where = _file_of(exc)
        problem = getattr(exc, "problem", None)  # yaml's MarkedYAMLError: the message without the snippet
        text = f"{type(exc).__name__}: {problem or text or 'file ends early'}"
        return f"{where}: {text}" if where else text
    return text or type(exc).__name__


def _out_folder(args) -> str | None:
    """The output folder the command will write (to be locked), if it has one."""
    dest = getattr(args, "_out_dest", None)
    out = getattr(args, dest, None) if dest else None
    default = getattr(args, "_default_out", None)  # a folder the command picks itself (train)
    if dest and out is None and callable(default):
        out = default(args)
        try:
            output_dir(out)
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f"--out (default {out}): {exc}") from None
    return str(out) if isinstance(out, (str, os.PathLike)) and str(out) else None


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    if parser.get_default("_unavailable"):
        args, _ = parser.parse_known_args(argv)  # the command cannot run: report that instead
    else:
        args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    errors = _error_types()
    inputs = _input_error_types()
    debug = bool(os.environ.get("ROVTUNE_DEBUG"))
    import warnings

    def show_warning(message, category, filename, lineno, file=None, line=None):
        print(f"rovtune {args.command}: warning: {one_line(message)}", file=sys.stderr)

    saved_show, warnings.showwarning = warnings.showwarning, show_warning  # one line per warning
    try:
        return _dispatch(parser, args, argv, errors, inputs, debug)
    finally:
        warnings.showwarning = saved_show


def _dispatch(parser, args, argv, errors, inputs, debug: bool) -> int:
    try:
        out = _out_folder(args)
        if out is not None and not parser.get_default("_unavailable"):
            with output_lock(out, shlex.join(["rovtune", *argv])):
                code = args.func(args)
        else:
            code = args.func(args)
    except errors as exc:
        if debug:
            raise
        print(f"rovtune {args.command}: error: {one_line(exc) or type(exc).__name__}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rovtune {args.command}: interrupted", file=sys.stderr)
        return 130
    except inputs as exc:
        if debug:
            raise
        print(f"rovtune {args.command}: error: {describe_error(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, not a bad input: still one line
        if debug:
            raise
        print(f"rovtune {args.command}: internal error: {type(exc).__name__}: {one_line(exc)} "
              "(ROVTUNE_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 1
    return int(code or 0)


if __name__ == "__main__":
    # ``python -m rovtune.cli``: run the copy imported as ``rovtune.cli`` so that command modules
    # importing ``rovtune.cli.UsageError`` (animate) raise the class this dispatcher catches,
    # not a twin from a second module object named ``__main__``.
    from rovtune.cli import main as _main

    sys.exit(_main())
