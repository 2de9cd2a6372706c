"""Errors the command line reports as one line with exit status 2 (bad input)."""

from __future__ import annotations

#: Exit status for bad input (a file or argument that does not validate).
EXIT_BAD_INPUT = 2


class UsageError(ValueError):
    """A bad command-line argument; reported as one line, exit status 2."""
