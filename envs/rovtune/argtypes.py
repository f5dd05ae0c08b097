"""``argparse`` argument types shared by every ``rovtune`` subcommand.

Each function takes the argument's text and returns its value, or raises
:class:`argparse.ArgumentTypeError`; argparse then exits with code 2 and one line
``rovtune COMMAND: error: argument --NAME: MESSAGE`` (after the usage lines).

* :func:`positive_int` (>= 1), :func:`non_negative_int` (>= 0);
* :func:`positive_float` (finite, > 0), :func:`non_negative_float` (finite, >= 0);
* :func:`output_dir`: a folder that exists or can be created (checked without creating it).
"""

from __future__ import annotations

import argparse
import math
import os
from typing import Any

__all__ = ["positive_int", "non_negative_int", "positive_float", "non_negative_float", "output_dir"]


def _checked(text: str, convert, what: str, ok) -> Any:
    """``convert(text)`` if that works and ``ok`` of the value holds, else ArgumentTypeError."""
    try:
        value = convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not ok(value):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text.strip()}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _checked(text, int, "a positive integer", lambda v: v >= 1)


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    return _checked(text, int, "a non-negative integer", lambda v: v >= 0)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _checked(text, float, "a positive number", lambda v: math.isfinite(v) and v > 0)


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    return _checked(text, float, "a non-negative number", lambda v: math.isfinite(v) and v >= 0)


def output_dir(text: str) -> str:
    """An output folder: an existing writable directory, or a path whose nearest existing
    ancestor is a writable directory (so that ``mkdir -p`` can create it).

    Nothing is created here; the command creates the folder when it starts writing.
    Returns ``text`` unchanged.
    """
    if not text:
        raise argparse.ArgumentTypeError("expected a folder path, got ''")
    path = os.path.abspath(text)
    if os.path.islink(path) and not os.path.exists(path):
        raise argparse.ArgumentTypeError(f"{text!r} is a symbolic link to a missing target")
    if os.path.exists(path):
        if not os.path.isdir(path):
            raise argparse.ArgumentTypeError(f"{text!r} exists and is not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise argparse.ArgumentTypeError(f"cannot write to {text!r}: permission denied")
        return text
    parent = os.path.dirname(path)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise argparse.ArgumentTypeError(f"cannot create {text!r}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"cannot create {text!r}: permission denied in {parent}")
    return text
