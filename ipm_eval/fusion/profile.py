"""Initial profile estimation of the fusion estimator (seed section 6.2.1, Eq. 6.1–6.4).

The IPM sees only part of the cart even with the auger off; the grain fill model needs a
complete surface to start from. From one IPM frame (32 × 18 heights relative to the near
rim, NaN where not seen) this module

1. finds the peaks: visible cells off the grid edge whose visible 8-neighbours are all not
   higher and of whose 8 neighbours a majority (at least 5) are visible;
2. estimates the piling angle (Eq. 6.1): for the lateral cross-sections (along j, across
   the cart) through and next to each peak, a least-squares line through the visible cells
   between the cross-section's highest and lowest point; α_p = arctan(max |k_i|);
3. builds one cone per peak (Eq. 6.3) and their envelope with the cart floor (Eq. 6.2);
4. keeps the measurement where it exists and the envelope elsewhere (Eq. 6.4).

Interpretations of the printed equations:

- Eq. 6.3 prints ``h_i = h(x_i, y_i) − r / tan α_p``. As for Eq. 3.1 (docs/design.md,
  "Corrections to the seed's equations"), a slope of angle α_p drops ``r · tan α_p`` over
  a run r, so the cone is ``h_i(x, y) = h_perception(x_i, y_i) − r · tan α_p`` with r the
  horizontal distance in m.
- "Between the highest and lowest point" is read as the shortest stretch joining a
  highest and a lowest cell of the cross-section (ties broken toward each other), so a
  flat floor or a plateau at either end does not enter the fit. A fit needs at least
  ``min_fit_points`` visible cells (chosen: 3) — two quantised cells alone give slopes
  that are multiples of 5 cm per cell width, far too coarse.
- The cross-sections "near the peaks" are the peak's row and ``rows_around`` rows on
  either side (chosen: 1).
- The seed notes α_p is at most the angle of repose (jostling can only lower it); the
  fitted angle is clipped to it, and the angle of repose is used when no cross-section
  can be fitted.
- Cells at the cart floor (within half an IPM step) are not peaks: an empty floor is a
  plateau whose every cell would otherwise qualify.
- With no peak at all (e.g. a surface rising monotonically to a wall) the envelope is the
  cart floor alone, so hidden cells start empty.

Heights on the IPM grid are relative to the near rim (IPMOutput convention); the floor
``h_cart`` is ``cart.floor_z`` at the IPM cell centres minus the rim height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.heightmap import IPM_GRID_SHAPE, Heightmap
from scenes.specs import CartSpec, GrainSpec

#: A peak needs at least this many of its 8 neighbours visible (seed 6.2.1: "the majority
#: of its 8 neighboring grids are visible").
PEAK_MIN_VISIBLE_NEIGHBOURS = 5
#: A cell must stand more than this above the cart floor to be a peak, m (chosen: half
#: the IPM's 5 cm step, the measurement's resolution).
PEAK_MIN_ABOVE_FLOOR_M = 0.025
#: Fewest visible cells a lateral cross-section fit uses (chosen, see module docstring).
MIN_FIT_POINTS = 3
#: Rows on either side of a peak whose lateral cross-sections are fitted (chosen).
ROWS_AROUND_PEAK = 1

_NEIGHBOUR_OFFSETS = tuple((di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0))


@dataclass(frozen=True, eq=False)
class InitialProfile:
    """The result of the initial profile estimation.

    Attributes
    ----------
    heights_m:
        (32, 18) float64, the complete initial profile h_ini of Eq. 6.4, m relative to the
        near rim; never NaN.
    piles_m:
        (32, 18) float64, the envelope h_p of Eq. 6.2 (piles and cart floor), m relative
        to the near rim; never NaN.
    peaks:
        (k, 2) int64, IPM cells (i, j) of the peaks found (k may be 0).
    piling_angle_rad:
        α_p used for the piles, rad (the fitted angle clipped to the angle of repose, or
        the angle of repose when nothing could be fitted).
    fitted_angle_rad:
        arctan(max k_i) of Eq. 6.1 before clipping, rad; NaN when no cross-section had
        enough points.
    """

    heights_m: np.ndarray
    piles_m: np.ndarray
    peaks: np.ndarray
    piling_angle_rad: float
    fitted_angle_rad: float


def ipm_cell_centres(cart: CartSpec) -> tuple[np.ndarray, np.ndarray]:
    """Cart-frame centres of the IPM cells: x (32,) and y (18,) float64, m."""
    return Heightmap.covering(cart.length_m, cart.width_m, IPM_GRID_SHAPE).cell_centres()


def ipm_floor_m(cart: CartSpec) -> np.ndarray:
    """(32, 18) float64: the cart floor h_cart at the IPM cell centres, m relative to the
    near rim (so ``-cart.depth_m`` at the lowest floor point)."""
    x, y = ipm_cell_centres(cart)
    return cart.floor_z(x[:, None], y[None, :]) - cart.rim_z_m


def _check_grid(name: str, heights_m: np.ndarray) -> np.ndarray:
    h = np.asarray(heights_m, dtype=np.float64)
    if h.ndim != 2 or h.shape[0] < 3 or h.shape[1] < 3:
        raise ValueError(f"{name} must be a 2-D grid of at least 3 × 3 cells, got {h.shape}")
    if np.any(np.isinf(h)):
        raise ValueError(f"{name} must be finite or NaN, got ±inf")
    return h


def find_peaks(
    heights_m: np.ndarray, floor_m: np.ndarray | None = None, min_above_floor_m: float = 0.0
) -> np.ndarray:
    """Peaks of a measured profile (seed section 6.2.1).

    heights_m: (nx, ny) float, m, NaN = not seen (nx, ny >= 3). A peak is a visible cell
    not on the grid edge, none of whose visible 8-neighbours is higher, and at least
    :data:`PEAK_MIN_VISIBLE_NEIGHBOURS` of whose 8 neighbours are visible. Every cell of
    a plateau that qualifies is a peak (the envelope of Eq. 6.2 does not mind repeats).
    floor_m: optional (nx, ny) float floor in the same reference, m; cells no more than
    ``min_above_floor_m`` above it hold no pile and are not peaks (otherwise every cell of
    an empty floor would be one).

    Returns (k, 2) int64 cells (i, j) in row-major order; k = 0 when there is none.
    """
    h = _check_grid("heights_m", heights_m)
    if floor_m is not None:
        floor = np.asarray(floor_m, dtype=np.float64)
        if floor.shape != h.shape:
            raise ValueError(
                f"floor_m must have the shape of heights_m {h.shape}, got {floor.shape}"
            )
        with np.errstate(invalid="ignore"):
            h = np.where(h > floor + min_above_floor_m, h, np.where(np.isfinite(h), -np.inf, h))
    nx, ny = h.shape
    centre = h[1:-1, 1:-1]
    seen = ~np.isnan(centre)
    n_visible = np.zeros(centre.shape, dtype=np.int64)
    not_lower = np.ones(centre.shape, dtype=bool)
    for di, dj in _NEIGHBOUR_OFFSETS:
        nb = h[1 + di : nx - 1 + di, 1 + dj : ny - 1 + dj]
        nb_seen = ~np.isnan(nb)
        n_visible += nb_seen
        with np.errstate(invalid="ignore"):
            not_lower &= ~nb_seen | (nb <= centre)
    ok = seen & np.isfinite(centre) & not_lower & (n_visible >= PEAK_MIN_VISIBLE_NEIGHBOURS)
    return (np.argwhere(ok) + 1).astype(np.int64)


def _stretch(values: np.ndarray) -> tuple[int, int]:
    """Indices (lo, hi), lo <= hi, of the shortest stretch joining a maximum and a minimum
    of a 1-D float array without NaN."""
    top = np.flatnonzero(values == values.max())
    bottom = np.flatnonzero(values == values.min())
    gap = np.abs(top[:, None] - bottom[None, :])
    a, b = np.unravel_index(int(np.argmin(gap)), gap.shape)
    i, j = int(top[a]), int(bottom[b])
    return min(i, j), max(i, j)


def lateral_slopes(
    heights_m: np.ndarray,
    peaks: np.ndarray,
    cell_y_m: float,
    min_points: int = MIN_FIT_POINTS,
    rows_around: int = ROWS_AROUND_PEAK,
) -> np.ndarray:
    """The slopes k_i of Eq. 6.1: lateral cross-sections near the peaks, fitted.

    heights_m: (nx, ny) float, m, NaN = not seen. peaks: (k, 2) int cells. cell_y_m: cell
    width across the cart, m (> 0). For each distinct row within ``rows_around`` of a peak,
    the visible cells of that row between its highest and lowest visible cell (see the
    module docstring) are fitted with a least-squares line over y; rows with fewer than
    ``min_points`` such cells are skipped; a level row (no height difference) gives 0.

    Returns (m,) float64 |slope| values, dimensionless (m per m); m may be 0.
    """
    h = _check_grid("heights_m", heights_m)
    if not (math.isfinite(cell_y_m) and cell_y_m > 0.0):
        raise ValueError(f"cell_y_m must be a positive finite width in m, got {cell_y_m!r}")
    rows: set[int] = set()
    for i, _ in np.asarray(peaks, dtype=np.int64).reshape(-1, 2):
        for r in range(int(i) - rows_around, int(i) + rows_around + 1):
            if 0 <= r < h.shape[0]:
                rows.add(r)
    slopes: list[float] = []
    for r in sorted(rows):
        cols = np.flatnonzero(np.isfinite(h[r]))
        if len(cols) < min_points:
            continue
        vals = h[r, cols]
        if vals.max() == vals.min():
            slopes.append(0.0)  # a level cross-section: the fitted slope is 0
            continue
        lo, hi = _stretch(vals)
        if hi - lo + 1 < min_points:
            continue
        y = cols[lo : hi + 1] * cell_y_m
        z = vals[lo : hi + 1]
        dy = y - y.mean()
        slopes.append(abs(float(np.dot(dy, z - z.mean()) / np.dot(dy, dy))))
    return np.asarray(slopes, dtype=np.float64)


def estimate_piling_angle(
    heights_m: np.ndarray,
    peaks: np.ndarray,
    cell_y_m: float,
    min_points: int = MIN_FIT_POINTS,
    rows_around: int = ROWS_AROUND_PEAK,
) -> float:
    """α_p = arctan(max k_i) (seed Eq. 6.1), rad in [0, π/2); NaN when no lateral
    cross-section near a peak could be fitted (arguments as :func:`lateral_slopes`)."""
    k = lateral_slopes(heights_m, peaks, cell_y_m, min_points, rows_around)
    return float(math.atan(float(k.max()))) if len(k) else float("nan")


def pile_envelope(
    peak_heights_m: np.ndarray,
    peak_xy_m: np.ndarray,
    tan_alpha: float,
    x_m: np.ndarray,
    y_m: np.ndarray,
    floor_m: np.ndarray,
) -> np.ndarray:
    """The piles and cart of Eq. 6.2–6.3: h_p = max(max_i h_i, h_cart).

    peak_heights_m: (k,) float, m. peak_xy_m: (k, 2) float, cart-frame peak positions, m.
    tan_alpha: slope of the piles, >= 0. x_m (nx,), y_m (ny,): cell centres, m. floor_m:
    (nx, ny) float, the cart floor in the same height reference as the peaks, m.
    h_i(x, y) = h(x_i, y_i) − r · tan α_p (Eq. 6.3 corrected, see the module docstring).

    Returns (nx, ny) float64, m.
    """
    floor = np.asarray(floor_m, dtype=np.float64)
    if not (math.isfinite(tan_alpha) and tan_alpha >= 0.0):
        raise ValueError(f"tan_alpha must be finite and >= 0, got {tan_alpha!r}")
    hp = np.asarray(peak_heights_m, dtype=np.float64).reshape(-1)
    xy = np.asarray(peak_xy_m, dtype=np.float64).reshape(-1, 2)
    if len(hp) != len(xy):
        raise ValueError(f"peak_xy_m must hold one (x, y) per peak height, got {xy.shape}")
    out = floor.copy()
    x = np.asarray(x_m, dtype=np.float64)[:, None]
    y = np.asarray(y_m, dtype=np.float64)[None, :]
    for h0, (px, py) in zip(hp, xy, strict=True):
        np.maximum(out, h0 - np.hypot(x - px, y - py) * tan_alpha, out=out)
    return out


def initial_profile(heights_m: np.ndarray, cart: CartSpec, grain: GrainSpec) -> InitialProfile:
    """The complete initial profile from one IPM frame (seed Eq. 6.1–6.4).

    heights_m: (32, 18) float, m relative to the near rim (IPMOutput convention), NaN = not
    seen; any number of visible cells (none gives the empty cart). Returns an
    :class:`InitialProfile` whose ``heights_m`` keeps every measured cell (Eq. 6.4).
    """
    h = _check_grid("heights_m", heights_m)
    if h.shape != IPM_GRID_SHAPE:
        raise ValueError(f"heights_m must have shape {IPM_GRID_SHAPE}, got {h.shape}")
    x, y = ipm_cell_centres(cart)
    cell_y = cart.width_m / IPM_GRID_SHAPE[1]
    floor = ipm_floor_m(cart)
    peaks = find_peaks(h, floor, PEAK_MIN_ABOVE_FLOOR_M)
    fitted = estimate_piling_angle(h, peaks, cell_y)
    repose = math.radians(grain.angle_of_repose_deg)
    alpha = repose if math.isnan(fitted) else min(fitted, repose)
    peak_xy = np.stack([x[peaks[:, 0]], y[peaks[:, 1]]], axis=1) if len(peaks) else np.zeros((0, 2))
    piles = pile_envelope(h[peaks[:, 0], peaks[:, 1]], peak_xy, math.tan(alpha), x, y, floor)
    seen = np.isfinite(h)
    merged = np.where(seen, h, piles)
    return InitialProfile(merged, piles, peaks, float(alpha), fitted)
