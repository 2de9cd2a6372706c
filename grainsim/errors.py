"""Errors the command line reports as one line with exit status 2 (bad input), and how a
message shows a path a user named (:func:`shown`)."""

from __future__ import annotations

from collections.abc import Mapping

#: Exit status for bad input (a file or argument that does not validate).
EXIT_BAD_INPUT = 2


def shown(value: object) -> str:
    """A path or name as a message shows it: its text when every character is printable,
    else quoted repr-style (``'a\\x1b[31mb'``, ``'a\\nb'``), so that a name holding an ANSI
    escape, a newline or an undecodable byte reaches the terminal as visible characters
    and the message stays one line."""
    text = str(value)
    return text if text.isprintable() else repr(text)


class UsageError(ValueError):
    """A bad command-line argument; reported as one line, exit status 2."""


class InputError(ValueError):
    """Bad input to a library function: a value, path or file that does not validate.

    The message is one line naming what was wrong, what is allowed and what arrived. It is
    given in parts that alternate between the name of a parameter of the function and the
    text that follows it: ``InputError("p", " must be a non-negative integer, got -1")``
    reads ``p must be a non-negative integer, got -1``, and a message naming no parameter
    starts with an empty name (``InputError("", "spec.yaml: dust = 5: ...")``). A command
    names its own options instead of the parameters with :meth:`worded`. The command line
    reports it as one line, exit status 2.
    """

    def __init__(self, parameter: str, text: str, *more: str) -> None:
        if len(more) % 2:
            raise TypeError("InputError takes (parameter, text) pairs")
        super().__init__(parameter, text, *more)

    def __str__(self) -> str:
        return "".join(self.args)

    def worded(self, names: Mapping[str, str]) -> str:
        """The message with every parameter called what ``names`` maps it to (e.g.
        ``{"t_s": "--time"}``); a parameter ``names`` lacks keeps its own name."""
        parts = self.args
        return "".join(names.get(p, p) + t for p, t in zip(parts[::2], parts[1::2], strict=True))
