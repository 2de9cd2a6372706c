"""The IPM message: what a perception system emits at 5 Hz (seed section 5.2.1).

The seed's Image Processing Module discretises the grain cart into a 32 × 18 matrix
(32 cells along the cart, 18 across); each cell holds "the grain height relative to the
grain cart edge nearest the combine", "provided at 5 cm increments", plus the grain impact
location "as a coordinate in the matrix". The LiDAR benchmark emits the same format. We add
a status (``active`` / ``not_ready``) and a timestamp.

Grid convention: cell (i, j) is the IPM grid of :meth:`scenes.Heightmap.to_ipm_grid`, i
along the cart's x axis (length, 0 at the back, x = −L/2), j along its y axis (width, 0 at
y = −W/2, which is the near rim: the cart runs on the combine's left).

Quantisation: heights are stored on the 5 cm grid, rounding half away from zero (so the
rounding is symmetric about the rim: +2.5 cm → +5 cm, −2.5 cm → −5 cm). A value within
``QUANT_TIE_TOL_STEPS`` of a half step counts as the half step, so that decimal ties such
as −0.075 m (−1.4999999999999998 steps in binary) round like their exact value. The stored
value of k steps is ``float32(k * 0.05)``; re-quantising a stored value returns it
bit-exactly.

File formats a user's perception writes (both read back bit-exactly):

JSON (``to_json`` / ``from_json``)::

    {"format": "grainsim.ipm_output", "version": 1,
     "grid_shape": [32, 18], "height_step_m": 0.05,
     "heights_m": [[0.15, null, ...], ...],   # 32 rows of 18, m relative to the near rim
     "mask": [[true, false, ...], ...],       # 32 rows of 18, true where seen
     "status": "active",                      # or "not_ready"
     "timestamp_s": 12.4,
     "impact_cell": [i, j]}                   # or null

NPZ (``to_npz`` / ``from_npz``), no pickled objects: ``heights_m`` (32, 18) float32 (NaN =
not seen), ``mask`` (32, 18) bool, ``status`` 0-d str, ``timestamp_s`` 0-d float64,
``impact_cell`` (2,) int64 or (0,) int64 for none.

The mask is authoritative: cells with mask false are read as NaN whatever height they
hold; a cell with mask true must hold a finite height. Heights off the 5 cm grid are
quantised on read, as the real IPM would have done.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast, get_args

import numpy as np

from scenes.heightmap import IPM_GRID_SHAPE, Heightmap
from scenes.specs import CartSpec

#: Height step of the IPM message, m (seed section 5.2.1: "5 cm increments").
HEIGHT_STEP_M = 0.05

#: A value within this many steps of a half step is rounded as the exact half step.
#: 1e-5 steps = 0.5 µm: physically meaningless, yet larger than the half-ulp of a float32
#: height up to 8 m (4.8e-7 m), so a float32 tie such as float32(0.175) still rounds up.
QUANT_TIE_TOL_STEPS = 1e-5

IPMStatus = Literal["active", "not_ready"]
IPM_STATUSES: tuple[str, ...] = get_args(IPMStatus)

_FORMAT = "grainsim.ipm_output"
_VERSION = 1


def quantise_heights(heights_m: np.ndarray) -> np.ndarray:
    """Round heights to the 5 cm IPM step, halves away from zero.

    heights_m: any-shape float array, m (NaN allowed and kept). Returns float32 of the same
    shape: ``float32(k * 0.05)`` with k the rounded step count, NaN where the input was NaN;
    −0 is returned as +0.
    """
    r = np.asarray(heights_m, dtype=np.float64) / HEIGHT_STEP_M
    with np.errstate(invalid="ignore"):
        k = np.sign(r) * np.floor(np.abs(r) + 0.5 + QUANT_TIE_TOL_STEPS)
    return (k * HEIGHT_STEP_M + 0.0).astype(np.float32)


def impact_cell_of(impact_xy_m: tuple[float, float], cart: CartSpec) -> tuple[int, int] | None:
    """The IPM cell (i, j) holding a cart-frame point (x, y), m; None outside the interior.

    Cells are half-open [lo, hi) except that the far edges x = L/2 and y = W/2 belong to
    the last cell.
    """
    x, y = (float(v) for v in impact_xy_m)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"impact_xy_m must be two finite values in m, got {impact_xy_m}")
    nx, ny = IPM_GRID_SHAPE
    u = (x + 0.5 * cart.length_m) / cart.length_m * nx
    v = (y + 0.5 * cart.width_m) / cart.width_m * ny
    if not (0.0 <= u <= nx and 0.0 <= v <= ny):
        return None
    return min(math.floor(u), nx - 1), min(math.floor(v), ny - 1)


@dataclass(frozen=True, eq=False)
class IPMOutput:
    """One IPM message (seed section 5.2.1).

    Attributes
    ----------
    heights_m:
        (32, 18) float32, grain surface height relative to the near (−y) rim, m, on the
        5 cm grid (quantised on construction, see the module docstring); NaN = not seen.
        Index i runs along the cart (x), j across it (y; j = 0 at the near rim).
    impact_cell:
        (i, j) IPM cell where the grain stream meets the surface, or None if not
        estimated / not over the cart.
    status:
        ``"active"`` or ``"not_ready"`` (the perception cannot see the cart well enough;
        heights may then be all NaN).
    timestamp_s:
        Time of the measurement, s (finite).
    """

    heights_m: np.ndarray
    impact_cell: tuple[int, int] | None
    status: IPMStatus
    timestamp_s: float

    def __post_init__(self) -> None:
        h = np.asarray(self.heights_m)
        if h.shape != IPM_GRID_SHAPE:
            raise ValueError(f"IPMOutput heights_m must have shape {IPM_GRID_SHAPE}, got {h.shape}")
        if not (np.issubdtype(h.dtype, np.floating) or np.issubdtype(h.dtype, np.integer)):
            raise ValueError(f"IPMOutput heights_m must be a float array, got dtype {h.dtype}")
        if np.any(np.isinf(h)):
            raise ValueError("IPMOutput heights_m must be finite or NaN, got ±inf")
        h = quantise_heights(h)
        h.setflags(write=False)
        object.__setattr__(self, "heights_m", h)
        object.__setattr__(self, "impact_cell", _check_impact_cell(self.impact_cell))
        if not isinstance(self.status, str) or self.status not in IPM_STATUSES:
            raise ValueError(f"IPMOutput status must be one of {IPM_STATUSES}, got {self.status!r}")
        if isinstance(self.timestamp_s, bool):
            raise ValueError(
                f"IPMOutput timestamp_s must be a finite float, got {self.timestamp_s!r}"
            )
        try:
            t = float(self.timestamp_s)
        except (TypeError, ValueError):
            raise ValueError(
                f"IPMOutput timestamp_s must be a finite float, got {self.timestamp_s!r}"
            ) from None
        if not math.isfinite(t):
            raise ValueError(f"IPMOutput timestamp_s must be finite, got {t}")
        object.__setattr__(self, "timestamp_s", t)

    @property
    def mask(self) -> np.ndarray:
        """(32, 18) bool, True where a height was seen."""
        return np.isfinite(self.heights_m)

    # -- construction from / conversion to the cart frame ---------------------------------

    @classmethod
    def not_ready(cls, timestamp_s: float) -> IPMOutput:
        """A ``not_ready`` message with nothing seen."""
        return cls(
            np.full(IPM_GRID_SHAPE, np.nan, dtype=np.float32), None, "not_ready", timestamp_s
        )

    @classmethod
    def from_heightmap(
        cls,
        heightmap_cart_frame: Heightmap,
        cart: CartSpec,
        status: IPMStatus,
        timestamp_s: float,
        impact_xy_m: tuple[float, float] | None = None,
        min_coverage: float = 0.5,
    ) -> IPMOutput:
        """The message a perfect IPM would send for a cart-frame surface.

        heightmap_cart_frame: surface heights in the cart frame (z = 0 at the lowest floor
        point), any grid; resampled onto the IPM grid by area-weighted mean
        (:meth:`Heightmap.to_ipm_grid`, a cell is seen when valid source cells cover at
        least ``min_coverage`` of it), made relative to ``cart.rim_z_m`` and quantised.
        impact_xy_m: cart-frame (x, y) of the grain impact, m; a point outside the cart
        interior gives ``impact_cell = None``.
        """
        grid = heightmap_cart_frame.to_ipm_grid(cart.length_m, cart.width_m, min_coverage)
        rel = np.where(grid.valid, grid.z.astype(np.float64) - cart.rim_z_m, np.nan)
        cell = None if impact_xy_m is None else impact_cell_of(impact_xy_m, cart)
        return cls(rel, cell, status, timestamp_s)

    def to_cart_heightmap(self, cart: CartSpec) -> Heightmap:
        """The message as a :class:`Heightmap` in the cart frame.

        Returns the 32 × 18 grid tiling the cart interior, z (32, 18) float32 m =
        height + ``cart.rim_z_m`` (NaN and valid False where not seen).
        """
        z = self.heights_m.astype(np.float64) + cart.rim_z_m
        return Heightmap.covering(cart.length_m, cart.width_m, IPM_GRID_SHAPE, z)

    # -- serialisation --------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The JSON document as a dict (see the module docstring)."""
        heights = [
            [None if not math.isfinite(v) else _height_literal(v) for v in row]
            for row in self.heights_m.tolist()
        ]
        return {
            "format": _FORMAT,
            "version": _VERSION,
            "grid_shape": list(IPM_GRID_SHAPE),
            "height_step_m": HEIGHT_STEP_M,
            "heights_m": heights,
            "mask": self.mask.tolist(),
            "status": self.status,
            "timestamp_s": self.timestamp_s,
            "impact_cell": None if self.impact_cell is None else list(self.impact_cell),
        }

    def to_json(self) -> str:
        """The JSON document (see the module docstring), NaN written as null."""
        return json.dumps(self.to_dict(), allow_nan=False)

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> IPMOutput:
        """Read the JSON document as a dict; ``format``, ``version``, ``grid_shape`` and
        ``height_step_m`` are optional but checked when present."""
        if not isinstance(doc, dict):
            raise ValueError(f"IPM JSON document must be an object, got {type(doc).__name__}")
        _check_header(doc)
        for key in ("heights_m", "mask", "status", "timestamp_s"):
            if key not in doc:
                raise ValueError(f"IPM JSON document is missing the field {key!r}")
        try:
            heights = np.array(
                [[np.nan if v is None else v for v in row] for row in doc["heights_m"]],
                dtype=np.float64,
            )
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"IPM JSON heights_m must be {IPM_GRID_SHAPE[0]} rows of "
                f"{IPM_GRID_SHAPE[1]} numbers or null: {exc}"
            ) from None
        mask = _as_mask(doc["mask"])
        cell = doc.get("impact_cell")
        if cell is not None:
            if not isinstance(cell, list) or len(cell) != 2:
                raise ValueError(f"IPM JSON impact_cell must be [i, j] or null, got {cell!r}")
            cell = (cell[0], cell[1])
        return cls(_apply_mask(heights, mask), cell, doc["status"], doc["timestamp_s"])

    @classmethod
    def from_json(cls, text: str | bytes) -> IPMOutput:
        """Parse the JSON document written by :meth:`to_json` (or by a user's perception)."""
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"IPM JSON text is not valid JSON: {exc}") from None
        return cls.from_dict(doc)

    def to_npz(self, path: str | Path) -> None:
        """Write the NPZ file (see the module docstring) to ``path``."""
        cell = np.zeros(0, np.int64) if self.impact_cell is None else np.array(self.impact_cell)
        np.savez(
            path,
            heights_m=self.heights_m,
            mask=self.mask,
            status=np.array(self.status),
            timestamp_s=np.array(self.timestamp_s, dtype=np.float64),
            impact_cell=cell.astype(np.int64),
        )

    @classmethod
    def from_npz(cls, path: str | Path) -> IPMOutput:
        """Read an NPZ file written by :meth:`to_npz` (or by a user's perception)."""
        with np.load(path, allow_pickle=False) as data:
            for key in ("heights_m", "mask", "status", "timestamp_s"):
                if key not in data:
                    raise ValueError(f"IPM npz file {path} is missing the array {key!r}")
            heights = np.asarray(data["heights_m"])
            mask = _as_mask(data["mask"])
            status = data["status"]
            if status.ndim != 0 or status.dtype.kind != "U":
                raise ValueError(f"IPM npz status must be a 0-d string array, got {status!r}")
            stamp = data["timestamp_s"]
            if stamp.size != 1:
                raise ValueError(
                    f"IPM npz timestamp_s must hold one value, got shape {stamp.shape}"
                )
            cell_arr = data["impact_cell"] if "impact_cell" in data else np.zeros(0, np.int64)
        if cell_arr.size == 0:
            cell = None
        elif cell_arr.shape == (2,) and cell_arr.dtype.kind in "iu":
            cell = (int(cell_arr[0]), int(cell_arr[1]))
        else:
            raise ValueError(
                f"IPM npz impact_cell must be (2,) int or empty, got {cell_arr.dtype} "
                f"{cell_arr.shape}"
            )
        if heights.dtype.kind not in "fiu":
            raise ValueError(f"IPM npz heights_m must be a float array, got {heights.dtype}")
        checked_later = cast(IPMStatus, str(status))  # validated by __post_init__
        return cls(_apply_mask(heights, mask), cell, checked_later, float(stamp.reshape(())))


def _height_literal(v: float) -> float:
    """A stored height written with the fewest digits that quantise back to it."""
    return round(v, 4)


def _check_header(doc: dict[str, Any]) -> None:
    if "format" in doc and doc["format"] != _FORMAT:
        raise ValueError(f"IPM JSON format must be {_FORMAT!r}, got {doc['format']!r}")
    if "version" in doc and doc["version"] != _VERSION:
        raise ValueError(f"IPM JSON version must be {_VERSION}, got {doc['version']!r}")
    if "grid_shape" in doc and list(doc["grid_shape"]) != list(IPM_GRID_SHAPE):
        raise ValueError(
            f"IPM JSON grid_shape must be {list(IPM_GRID_SHAPE)}, got {doc['grid_shape']!r}"
        )
    if "height_step_m" in doc and doc["height_step_m"] != HEIGHT_STEP_M:
        raise ValueError(
            f"IPM JSON height_step_m must be {HEIGHT_STEP_M}, got {doc['height_step_m']!r}"
        )


def _as_mask(mask: Any) -> np.ndarray:
    m = np.asarray(mask)
    if m.shape != IPM_GRID_SHAPE or m.dtype != bool:
        raise ValueError(
            f"IPM mask must be a {IPM_GRID_SHAPE} array of booleans, got {m.dtype} {m.shape}"
        )
    return m


def _apply_mask(heights: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Heights with NaN where mask is False; a masked-in cell must hold a finite height."""
    if heights.shape != IPM_GRID_SHAPE:
        raise ValueError(f"IPM heights_m must have shape {IPM_GRID_SHAPE}, got {heights.shape}")
    h = heights.astype(np.float64)
    bad = mask & ~np.isfinite(h)
    if np.any(bad):
        i, j = np.argwhere(bad)[0]
        raise ValueError(
            f"IPM mask is true at {int(bad.sum())} cells whose heights_m is not finite "
            f"(first: cell ({i}, {j}))"
        )
    return np.where(mask, h, np.nan)


def _check_impact_cell(cell: Any) -> tuple[int, int] | None:
    if cell is None:
        return None
    try:
        i, j = cell
    except (TypeError, ValueError):
        raise ValueError(f"IPMOutput impact_cell must be (i, j) or None, got {cell!r}") from None
    for v in (i, j):
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise ValueError(f"IPMOutput impact_cell must hold two ints, got {cell!r}")
    nx, ny = IPM_GRID_SHAPE
    if not (0 <= i < nx and 0 <= j < ny):
        raise ValueError(
            f"IPMOutput impact_cell must lie in the grid, 0 <= i < {nx} and 0 <= j < {ny}, "
            f"got ({i}, {j})"
        )
    return int(i), int(j)
