"""Figures made ready for the files users open: JSON (non-finite → null, tuples → lists,
numpy scalars → Python numbers) and CSV cells (non-finite and None → empty). One place,
so every report writes the same value the same way."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def json_ready(value: Any, digits: int | None = None) -> Any:
    """``value`` (nested dicts, lists, tuples) with NaN/±inf as None, tuples as lists and
    numpy scalars as Python numbers; floats rounded to ``digits`` when given."""
    if isinstance(value, dict):
        return {k: json_ready(v, digits) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v, digits) for v in value]
    if isinstance(value, np.floating | np.integer):
        value = value.item()
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        return value if digits is None else round(value, digits)
    return value


def csv_cell(value: Any, digits: int | None = None) -> Any:
    """A CSV cell: floats as ``repr`` (rounded to ``digits`` when given), empty for NaN,
    ±inf and None; tuples as ``(a, b)``; anything else as it is."""
    if isinstance(value, np.floating):
        value = float(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return ""
        return repr(value if digits is None else round(value, digits))
    if value is None:
        return ""
    if isinstance(value, tuple):
        return "(" + ", ".join(str(v) for v in value) + ")"
    return value
