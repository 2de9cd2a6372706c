"""Compiled inner loops of the reference IPM (``ipm_eval.perception.stereo_ipm``):
disparity pixels → cart-frame points in the interior prism, and the per-cell robust height.

Each is one pass over its input with no temporaries the size of the image, so the
extractor costs little beside ``StereoSGBM.compute`` itself (the benchmark's target).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def prism_points(
    disp_px: np.ndarray,
    keep: np.ndarray,
    intrinsics: np.ndarray,
    T_cart_left: np.ndarray,
    box: np.ndarray,
    scale: float = 1.0,
    first_column: int = 0,
    row0: int = 0,
    column0: int = 0,
) -> tuple[np.ndarray, int]:
    """Cart-frame points of the kept pixels that fall inside an axis-aligned box, and the
    number of kept pixels with a valid disparity.

    disp_px: (H, W) disparity, any numeric dtype, in units of ``1/scale`` px (float32 px
    with scale 1, or OpenCV's int16 fixed point with scale 1/16); NaN or <= 0 = invalid.
    keep: (H, W) bool pixels to use (the cart opening and the texture filter); columns left
    of ``first_column`` are never valid (SGBM's blind strip). intrinsics: (5,) float64 fx,
    fy, cx, cy, f·B (px, px, px, px, px·m). T_cart_left: (4, 4) float64 pose of the left
    camera (OpenCV axes) in the cart frame. box: (6,) float64 x_min, x_max, y_min, y_max,
    z_min, z_max, m, cart frame. row0, column0: image pixel of ``disp_px[0, 0]`` when it
    is a window of the image (``first_column`` counts in image columns). Returns ((n, 3)
    float64 points, m, in row-major pixel order; the count of valid kept pixels).
    """
    H, W = disp_px.shape
    fx, fy, cx, cy, fB = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3], intrinsics[4]
    out = np.empty((H * W, 3))
    n = 0
    n_valid = 0
    for v in range(H):
        for u in range(max(0, first_column - column0), W):
            if not keep[v, u]:
                continue
            d = disp_px[v, u] * scale
            if not d > 0.0:  # NaN fails too
                continue
            n_valid += 1
            z = fB / d
            xc = (u + column0 - cx) * z / fx
            yc = (v + row0 - cy) * z / fy
            px = T_cart_left[0, 0] * xc + T_cart_left[0, 1] * yc + T_cart_left[0, 2] * z
            px += T_cart_left[0, 3]
            if px < box[0] or px > box[1]:
                continue
            py = T_cart_left[1, 0] * xc + T_cart_left[1, 1] * yc + T_cart_left[1, 2] * z
            py += T_cart_left[1, 3]
            if py < box[2] or py > box[3]:
                continue
            pz = T_cart_left[2, 0] * xc + T_cart_left[2, 1] * yc + T_cart_left[2, 2] * z
            pz += T_cart_left[2, 3]
            if pz < box[4] or pz > box[5]:
                continue
            out[n, 0] = px
            out[n, 1] = py
            out[n, 2] = pz
            n += 1
    return out[:n].copy(), n_valid


@numba.njit(cache=True)
def banded_cell_median(
    cell: np.ndarray,
    z: np.ndarray,
    n_cells: int,
    min_points: int,
    low_quantile: float,
    band_m: float,
) -> np.ndarray:
    """Per cell: the median of the z values no higher than ``band_m`` above the cell's
    ``low_quantile`` order statistic (index ⌊q·(k − 1)⌋ of its k sorted values), for cells
    with at least ``min_points`` values.

    cell: (n,) int64 cell index in [0, n_cells). z: (n,) float64, m. Returns (n_cells,)
    float64 m, NaN for cells with fewer points. The median of an even count is the mean of
    the two middle values.
    """
    counts = np.zeros(n_cells, dtype=np.int64)
    for c in cell:
        counts[c] += 1
    starts = np.zeros(n_cells + 1, dtype=np.int64)
    for c in range(n_cells):
        starts[c + 1] = starts[c] + counts[c]
    fill = starts[:-1].copy()
    grouped = np.empty(len(z))
    for k in range(len(z)):
        c = cell[k]
        grouped[fill[c]] = z[k]
        fill[c] += 1
    out = np.full(n_cells, np.nan)
    for c in range(n_cells):
        k = counts[c]
        if k < min_points:
            continue
        values = np.sort(grouped[starts[c] : starts[c + 1]])
        anchor = values[int(np.floor(low_quantile * (k - 1)))]
        m = np.searchsorted(values, anchor + band_m, side="right")
        out[c] = 0.5 * (values[(m - 1) // 2] + values[m // 2])
    return out
