"""The "did you mean" hint every error message about an unknown name ends with.

One definition, so that a scenario key, a preset, a camera, a randomisation parameter or
a placement setting are all suggested the same way: the closest allowed name by
:func:`difflib.get_close_matches` (its default cutoff, 0.6), or nothing when none is close.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(value: object, allowed: Iterable[object]) -> str:
    """``"; did you mean 'x'?"`` for the allowed name closest to ``value``, or ``""``."""
    names = [str(a) for a in allowed]
    hint = difflib.get_close_matches(str(value), names, n=1)
    return f"; did you mean {hint[0]!r}?" if hint else ""
