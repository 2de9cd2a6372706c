"""The one place the command line talks to the user.

Paths are quoted where a message names them (:func:`grainsim.errors.shown`); every line
is written with any character that is still not printable (a control character inside a
library's message) escaped as ``\\xNN``, so no output line carries a terminal escape or
breaks in two.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence


def visible(message: str) -> str:
    """``message`` with every non-printable character escaped (``\\x1b``, ``\\n``)."""
    if message.isprintable():
        return message
    return "".join(
        c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in message
    )


def info(message: str) -> None:
    """A line of normal output on stdout."""
    sys.stdout.write(f"{visible(message)}\n")


def error(message: str) -> None:
    """A one-line error on stderr."""
    sys.stderr.write(f"grainsim: error: {visible(message)}\n")


def warning(message: str) -> None:
    """A one-line warning on stderr: something was skipped, the command carries on."""
    sys.stderr.write(f"grainsim: warning: {visible(message)}\n")


def table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
    """A plain aligned table on stdout."""
    cells = [[str(h) for h in headers]] + [[_fmt(v) for v in row] for row in rows]
    widths = [max(len(r[c]) for r in cells) for c in range(len(headers))]
    for k, row in enumerate(cells):
        info("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip())
        if k == 0:
            info("  ".join("-" * w for w in widths))


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return visible(str(value))
