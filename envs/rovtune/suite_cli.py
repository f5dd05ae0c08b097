"""``rovtune suite``: show, check and start suite files (docs/suites.md).

    rovtune suite show train           # the fully resolved TOML of a built-in suite or a file
    rovtune suite check my_suite.toml  # "ok: ..." or the one-line error (exit code 2)
    rovtune suite init --out my.toml   # a commented template: every field at its default
    rovtune suite schema               # the field table of docs/suites.md (Markdown)

Every field of a suite file is optional (its default is listed by ``suite schema`` and in
docs/suites.md); unknown fields are all reported in one ``ConfigError``.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from rovtune.cli import UsageError

DESCRIPTION = """\
Show, check and start suite files. Every field of a suite file is optional (defaults in
docs/suites.md); unknown fields are all reported in one error.

Examples:
  rovtune suite show train
  rovtune suite check my_suite.toml
  rovtune suite init --out my_suite.toml
  rovtune suite schema
"""


class SuiteCliError(UsageError):
    """A bad ``suite`` argument (printed by the CLI, exit code 2)."""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``suite`` subcommand and its actions."""
    p = sub.add_parser("suite", help="show, check and start suite files (defaults in docs/suites.md)",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = p.add_subparsers(dest="suite_action", metavar="ACTION", required=True)
    show = actions.add_parser("show", help="print the fully resolved TOML of a suite (vehicle embedded)")
    show.add_argument("suite", metavar="NAME|FILE", help="built-in suite name (paper, train, test, stress) or TOML file")
    check = actions.add_parser("check", help="validate a suite file: 'ok: ...' or the error (exit code 2)")
    check.add_argument("suite", metavar="FILE", help="suite TOML file")
    init = actions.add_parser("init", help="write a commented template with every field at its default")
    init.add_argument("--out", dest="out_file", metavar="FILE", default=None,
                      help="file to write (refuses to overwrite; default: print to stdout)")
    actions.add_parser("schema", help="print the field table (field, unit, range, default, meaning) as Markdown")
    return p


def load(spec: str):
    """A built-in suite by name, else a suite file."""
    import rovtune

    if spec in BUILTIN and not os.path.exists(spec):
        return rovtune._core.Suite.builtin(spec)
    if not os.path.isfile(spec):
        raise SuiteCliError(f"suite: {spec!r} is neither a built-in suite ({', '.join(BUILTIN)}) nor a file")
    return rovtune._core.Suite.load(spec)


#: Built-in suite names.
BUILTIN = ("paper", "train", "test", "stress")


def summary(suite: Any) -> str:
    """One line: name, episodes, path kinds, vehicle."""
    d = suite.to_dict()
    kinds = ", ".join(d["path"]["kinds"])
    return f"ok: suite {suite.name!r}: {suite.episodes} episodes, path kinds {kinds}, vehicle {suite.vehicle.name}"


def run(args: argparse.Namespace) -> int:
    """Run one ``suite`` action; errors propagate to the CLI (one line, exit code 2)."""
    from rovtune import _core

    action = args.suite_action
    if action == "show":
        sys.stdout.write(load(args.suite).resolved_toml())
    elif action == "check":
        if not os.path.isfile(args.suite):
            raise SuiteCliError(f"suite check: {args.suite!r} is not a file")
        print(summary(_core.Suite.load(args.suite)))
    elif action == "init":
        text = _core.Suite.template()
        if args.out_file is None:
            sys.stdout.write(text)
        else:
            try:
                with open(args.out_file, "x", encoding="utf-8") as fh:
                    fh.write(text)
            except FileExistsError:
                raise SuiteCliError(f"--out: {args.out_file!r} exists (not overwritten)") from None
            except OSError as exc:
                raise SuiteCliError(f"--out: cannot write {args.out_file!r}: {exc.strerror}") from None
            print(f"wrote {args.out_file}")
    else:  # schema
        sys.stdout.write(_core.Suite.schema_markdown())
    return 0
