"""Progress output that suits where it goes.

On a terminal, long work shows a live ``tqdm`` bar (or a status line redrawn with ``\\r``).
When standard error is not a terminal (a log file, CI, a pipe), carriage returns would pile
up into one unreadable line, so the same progress is written as plain lines instead, one
each time another tenth of the work is done (counted, not timed, so a log is the same on
every run).
"""

from __future__ import annotations

import sys
from typing import TextIO

#: Plain-line progress reports one line per this fraction of the total.
LINE_STEP = 0.1


def is_terminal(stream: TextIO | None = None) -> bool:
    """True when ``stream`` (default: standard error) is an interactive terminal."""
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or not a real stream
        return False


class LineProgress:
    """A ``tqdm``-like counter (``update``, ``close``) that writes whole lines."""

    def __init__(self, total: int, initial: int, desc: str, stream: TextIO):
        self.total, self.n, self.desc, self.stream = int(total), int(initial), desc, stream
        self._next = self._threshold(self.n)
        if self.n:
            self._write()

    def _threshold(self, n: int) -> int:
        step = max(1, int(self.total * LINE_STEP))
        return (n // step + 1) * step

    def _write(self) -> None:
        pct = 100.0 * self.n / self.total if self.total else 100.0
        print(f"{self.desc}: {self.n}/{self.total} ({pct:.0f} %)", file=self.stream, flush=True)

    def update(self, k: int = 1) -> None:
        self.n += int(k)
        if self.n >= self._next or self.n >= self.total:
            self._write()
            self._next = self._threshold(self.n)

    def close(self) -> None:
        """Nothing to tear down (every line is complete)."""


class _Disabled:
    def update(self, k: int = 1) -> None:
        """Progress is off."""

    def close(self) -> None:
        """Progress is off."""


def bar(total: int, initial: int, desc: str, enabled: bool, unit: str = "ep"):
    """A progress counter for ``total`` items of which ``initial`` are done already.

    A ``tqdm`` bar on a terminal, :class:`LineProgress` elsewhere, a no-op when disabled.
    """
    if not enabled:
        return _Disabled()
    if not is_terminal():
        return LineProgress(total, initial, desc, sys.stderr)
    from tqdm.auto import tqdm  # lazy: only a terminal shows a bar

    return tqdm(total=total, initial=initial, desc=desc, unit=unit, dynamic_ncols=True, file=sys.stderr)


def status(text: str, *, final: bool = False) -> None:
    """Show a one-line status: redrawn in place on a terminal, else printed as a line.

    Off a terminal only ``final`` lines (or callers' own throttled calls) should be sent;
    see :func:`bar` for counted progress.
    """
    if is_terminal():
        print(f"\r{text}", end="\n" if final else "", file=sys.stderr, flush=True)
    else:
        print(text, file=sys.stderr, flush=True)
