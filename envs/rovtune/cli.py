"""The ``rovtune`` command line.

Subcommands::

    rovtune reproduce --out DIR                  the paper scenario, metrics and figures 2-5
    rovtune evaluate  --suite S --policy P --out DIR
    rovtune compare   --suite S --policies P1,P2,... --out DIR
    rovtune tune      --method cma|optuna --suite S --budget N --out DIR
    rovtune train     --algo ppo ...             (needs the agents extra)
    rovtune bench     --out DIR
    rovtune demo      --out results              everything above in under 10 minutes

``rovtune COMMAND --help`` explains each. Bad arguments exit with code 2 and a one-line
message naming the argument (``rovtune COMMAND: error: ...``; argparse's checks, with the
shared argument types of :mod:`rovtune.argtypes`, come first); multi-line messages of the
native module, e.g. a TOML parse error with its source excerpt, are joined into that one
line by :func:`one_line`. A command whose optional dependencies are missing says which.
Subcommand modules are imported only when their command runs (``train`` and ``bench``
only then), so ``rovtune --help`` is quick and works without stable-baselines3.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from typing import Sequence

#: Subcommands implemented by this package's modules: name -> (module, one-line help).
COMMANDS = {
    "reproduce": ("rovtune.reproduce", "the paper scenario (SPEC section 7): PID vs fuzzy P+ID, metrics and figs 2-5"),
    "evaluate": ("rovtune.harness", "evaluate one policy on a suite (episodes.csv, summary.json, plots)"),
    "compare": ("rovtune.compare", "evaluate several policies on the same episodes, paired comparison table"),
    "tune": ("rovtune.tune", "optimise fixed gains or a gain schedule offline (CMA-ES or Optuna TPE)"),
    "train": ("rovtune.train", "train a stable-baselines3 online gain tuner (needs rovtune[agents])"),
    "bench": ("rovtune.bench", "throughput benchmarks of the engine, the vector env and the baselines"),
    "demo": ("rovtune.demo", "the main job of `make demo`: reproduce, tune, train, compare (< 10 min)"),
}
#: Commands whose modules may be missing or need optional dependencies.
OPTIONAL = ("train", "bench")


class UsageError(Exception):
    """A bad argument found after parsing; printed with the command name, exit code 2."""


#: A line of a TOML parse error's source excerpt (``  |``, ``1 | name = "x``, ``  |   ^``).
_EXCERPT_LINE = re.compile(r"^\s*\d*\s*\|")


def one_line(message: object) -> str:
    """``message`` on one line: blank lines and source-excerpt lines dropped, the rest joined
    with ``": "`` (serde's ``in `field``` continuation with a space)."""
    out = ""
    for line in str(message).splitlines():
        line = line.strip()
        if not line or _EXCERPT_LINE.match(line):
            continue
        if not out:
            out = line
        elif line.startswith("in `"):
            out += " " + line
        else:
            out += ": " + line
    return out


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


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The full parser; optional commands are imported only if ``argv`` selects them."""
    try:
        from rovtune import __version__ as version
    except Exception:  # pragma: no cover - the native module failed to import
        version = "unknown"
    parser = argparse.ArgumentParser(
        prog="rovtune", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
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
        if p.get_default("func") is None:
            p.set_defaults(func=mod.run)
    return parser


def _error_types():
    import rovtune
    from rovtune.harness import HarnessError
    from rovtune.policies import PolicyError

    return (UsageError, HarnessError, PolicyError, rovtune.ConfigError)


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
    try:
        code = args.func(args)
    except errors as exc:
        print(f"rovtune {args.command}: error: {one_line(exc) or type(exc).__name__}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rovtune {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
