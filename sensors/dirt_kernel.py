"""Compiled steps of the lens dirt's attenuation (:class:`sensors.lens_dust.DirtLayer`).

Dirt is added particle by particle, so its attenuation is kept up to date instead of
recomputed: each particle adds its log-transmission to the pixels it covers, in the order
of the dirt sequence (so a pixel's sum is the same whether the particles came in one batch
or many), and every pixel whose dirt opacity changed scatters the change of its share
into the attenuation, convolved with the aperture disk. The scatter is in integers (the
opacity in units of 2⁻⁴⁰): integer sums do not depend on their order, so the attenuation
of n particles is the same bytes however they arrived, and removing a pixel's old share
and adding its new one is exact.

A disk row is a run of whole-coverage pixels and a few partial ones at its ends; the run
is scattered as a difference (two additions per row, summed along the row at the end) and
the partial pixels one by one.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Fixed-point scale of the dirt opacity: one unit is 2⁻⁴⁰ (an opacity of 1 over a whole
#: disk of 10⁶ px sums to 2⁶⁰, inside int64; one unit is far below a 16-bit step).
OPACITY_UNITS = float(2**40)


@numba.njit(cache=True, inline="always")
def _widen(box: np.ndarray, y: int, x: int) -> None:
    box[0], box[1] = min(box[0], y), max(box[1], y)
    box[2], box[3] = min(box[2], x), max(box[3], x)


@numba.njit(cache=True)
def add_particles(
    log_t: np.ndarray,
    touched: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    opacity: np.ndarray,
    max_opacity: float,
    box: np.ndarray,
) -> None:
    """Adds log(1 − α · coverage) of each particle, in order, to ``log_t`` (canvas, float64)
    and marks the pixels it reaches in ``touched``, widening ``box`` ((4,) int64: first
    and last row, first and last column) to hold them. Coverage as
    :func:`sensors.lens_dust._rasterise_log_transmission` defines it: radius ≥ 1 px, the
    ramp clip(R + 0.5 − d, 0, 1) over the pixels within ceil(R + 0.5) of the rounded
    centre; smaller, the area π R² splatted bilinearly onto four pixels."""
    h, w = log_t.shape
    for p in range(radii.shape[0]):
        cx, cy, r, alpha = centres[p, 0], centres[p, 1], radii[p], opacity[p]
        if r < 1.0:
            area_alpha = alpha * math.pi * r * r
            x0, y0 = math.floor(cx), math.floor(cy)
            fx, fy = cx - x0, cy - y0
            for dy in range(2):
                for dx in range(2):
                    wx = fx if dx else 1.0 - fx
                    wy = fy if dy else 1.0 - fy
                    v = area_alpha * (wx * wy)
                    iy, ix = int(y0) + dy, int(x0) + dx
                    if 0 <= iy < h and 0 <= ix < w and v > 0.0:
                        log_t[iy, ix] += math.log1p(-min(v, max_opacity))
                        touched[iy, ix] = True
                        _widen(box, iy, ix)
        else:
            n = math.ceil(r + 0.5)
            px0, py0 = int(np.rint(cx)), int(np.rint(cy))
            for iy in range(py0 - n, py0 + n + 1):
                if iy < 0 or iy >= h:
                    continue
                for ix in range(px0 - n, px0 + n + 1):
                    if ix < 0 or ix >= w:
                        continue
                    cov = min(max(r + 0.5 - math.hypot(ix - cx, iy - cy), 0.0), 1.0)
                    v = alpha * cov
                    if v > 0.0:
                        log_t[iy, ix] += math.log1p(-min(v, max_opacity))
                        touched[iy, ix] = True
                        _widen(box, iy, ix)


@numba.njit(cache=True)
def rescatter(
    transmission_base: np.ndarray,
    log_t: np.ndarray,
    touched: np.ndarray,
    share: np.ndarray,
    run_lo: np.ndarray,
    run_hi: np.ndarray,
    part_start: np.ndarray,
    part_j: np.ndarray,
    part_c: np.ndarray,
    runs: np.ndarray,
    parts: np.ndarray,
    box: np.ndarray,
) -> None:
    """For every ``touched`` canvas pixel: its dirt opacity share (the opacity the dirt
    adds over the lens's own dust, T_base · (1 − exp(log_t)), in :data:`OPACITY_UNITS`,
    kept in ``share``) and the change of it scattered into the attenuation image:
    ``runs`` (H, W + 1) holds row differences of the whole-coverage runs, ``parts``
    (H, W) the partial pixels' shares. Disk row i spans columns j of ``run_lo[i]`` to
    ``run_hi[i]`` (none when ``run_lo[i] > run_hi[i]``) at coverage 1 and the partial
    columns ``part_j[part_start[i]:part_start[i + 1]]`` at coverage ``part_c``. Canvas
    pixel (y, x) reaches image pixel (y − i, x − j). Only the pixels in ``box`` (first
    and last row, first and last column, as :func:`add_particles` widens it) are looked
    at. Clears ``touched``."""
    h, w = parts.shape
    rows = run_lo.shape[0]
    for y in range(box[0], box[1] + 1):
        for x in range(box[2], box[3] + 1):
            if not touched[y, x]:
                continue
            touched[y, x] = False
            new = np.int64(
                np.rint(transmission_base[y, x] * -math.expm1(log_t[y, x]) * OPACITY_UNITS)
            )
            old = share[y, x]
            if new == old:
                continue
            share[y, x] = new
            diff = new - old
            for i in range(rows):
                oy = y - i
                if oy < 0:
                    break
                if oy >= h:
                    continue
                if run_lo[i] <= run_hi[i]:
                    lo = max(x - run_hi[i], 0)
                    hi = min(x - run_lo[i], w - 1)
                    if lo <= hi:
                        runs[oy, lo] += diff
                        runs[oy, hi + 1] -= diff
                for k in range(part_start[i], part_start[i + 1]):
                    ox = x - part_j[k]
                    if 0 <= ox < w:
                        c = part_c[k]
                        parts[oy, ox] += np.int64(np.rint(new * c)) - np.int64(np.rint(old * c))
