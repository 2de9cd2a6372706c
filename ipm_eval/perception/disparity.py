"""Disparity for the reference IPM: OpenCV StereoSGBM settings, the fixed-point output
as pixels, the window of a pair SGBM needs for a set of pixels, and the texture filter.

These are the steps of :mod:`ipm_eval.perception.stereo_ipm` that know nothing of the cart
(step 2 of its pipeline); a user's stereo perception may use them on their own. Images
are rectified (H, W) uint8 grey (or (H, W, 3) RGB where said); disparities are float32
px, NaN where invalid.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

#: OpenCV's SGBM modes by name.
SGBM_MODES = {
    "SGBM": cv2.STEREO_SGBM_MODE_SGBM,
    "SGBM_3WAY": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "HH4": cv2.STEREO_SGBM_MODE_HH4,
    "HH": cv2.STEREO_SGBM_MODE_HH,
}

#: Texture filter: a disparity counts only where the grey level's standard deviation over a
#: ``TEXTURE_WINDOW_PX`` square is at least ``MIN_TEXTURE_GREY``. Measured on the default
#: scenario's formed IPM images (7 × 7 px): painted walls and the bare floor 1.0 (sensor
#: noise only), grain 12 (median) and 8 (5th percentile); SGBM's matches on the former are
#: guesses propagated by the smoothness term. Chosen 3.0, between the two.
TEXTURE_WINDOW_PX = 7
MIN_TEXTURE_GREY = 3.0
#: Context kept above and below (rows) and beside (columns) the opening's bounding box
#: when SGBM runs on a window of the pair, px. SGBM_3WAY cuts its input into 4 stripes of
#: rows, each aggregated top-down from a start a tenth of its height above it, so a short
#: window starts its paths with little context: rows matter, columns do not. Measured with
#: ``grainsim evaluate-frames default`` (24 frames at 1280 × 720, mean MAE over the six
#: conditions, these two constants set by hand for the other rows): the whole image
#: 2.35 cm, 48 rows 2.41 cm, 16 rows 2.61 cm. On the three frames of
#: ``python -m benchmark ipm`` the window with 48 rows covers 37-47 % of the image.
SGBM_WINDOW_PAD_ROWS_PX = 48
SGBM_WINDOW_PAD_COLUMNS_PX = 16


@dataclass(frozen=True)
class SGBMConfig:
    """Parameters of ``cv2.StereoSGBM`` (OpenCV documentation and source of ``cv::StereoSGBM``).

    mode: ``"SGBM"``, ``"SGBM_3WAY"`` (4 fixed stripes, ≤ 4 threads, deterministic),
    ``"HH4"`` or ``"HH"``. num_disparities: multiple of 16, px. block_size: odd, px.
    P1, P2: smoothness penalties; 0 derives them as 8·cn·bs² and 32·cn·bs² (cn = 1, grey).
    uniqueness_ratio: %. speckle_window_size: px (0 = off). speckle_range: largest
    disparity step inside one speckle, px. disp12_max_diff: left-right check, px (< 0 = off).
    pre_filter_cap: clip of the x-derivative pre-filter.

    Defaults chosen from ``python -m benchmark ipm`` (benchmark/RESULTS.md, section
    ``ipm``): three frames of the default scenario's IPM pair — the half-full cart, a pile
    on the bare floor (120 s) and the cart heaped above its rim near the camera (300 s) —
    over 640×360 / 960×540 / 1280×720, SGBM / SGBM_3WAY / HH4, numDisparities 32 / 64 /
    128 (at 1280 px, scaled with the width) and blocks 3 / 5 / 7, SGBM on the window the
    opening needs. At the camera's 1280×720 (2026-12-13, 2 cores, extractor ms / MAE over
    seen cells / coverage):

    ==========  =====================================================
    SGBM_3WAY   nd 32: 40–45 ms, 8.9–10.6 cm (the heaped frame's grain is nearer than
                f·B/32 ≈ 1.9 m and reads 24–29 cm off); nd 64: 55–58 ms, 1.27–1.68 cm;
                nd 128: 58–67 ms, 1.10–1.20 cm, coverage 0.64–0.66
    SGBM        nd 64: 74–75 ms, 1.48–1.50 cm; nd 128: 117–121 ms, 1.14–1.32 cm
    HH4         nd 64: 108–115 ms, 1.07–1.77 cm; nd 128: 144–164 ms, 1.08–1.25 cm
    ==========  =====================================================

    On the Pareto front over (ms, MAE) among settings with coverage >= 0.6 at 1280×720:
    SGBM_3WAY nd 64 (blocks 3, 7), nd 128 (blocks 5, 3) and HH4 nd 64 block 3. The default,
    SGBM_3WAY with 128 disparities and block 5 (58.5 ms, 1.12 cm, 0.65), is the front's
    fastest setting within 0.05 cm of its best MAE; its 4 fixed stripes also make it
    deterministic whatever the thread count.
    The left-right check is ``disp12_max_diff`` = 1 px; the texture filter and the cell
    statistic remove most of what it would.
    """

    mode: str = "SGBM_3WAY"
    num_disparities: int = 128
    block_size: int = 5
    min_disparity: int = 0
    P1: int = 0
    P2: int = 0
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 2
    disp12_max_diff: int = 1
    pre_filter_cap: int = 63

    def __post_init__(self) -> None:
        if self.mode not in SGBM_MODES:
            raise ValueError(f"mode must be one of {sorted(SGBM_MODES)}, got {self.mode!r}")
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(
                f"num_disparities must be a positive multiple of 16, got {self.num_disparities}"
            )
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and >= 1, got {self.block_size}")
        if self.P1 < 0 or self.P2 < 0 or (self.P1 and self.P2 and self.P2 <= self.P1):
            raise ValueError(f"P1, P2 must be >= 0 with P2 > P1, got {self.P1}, {self.P2}")

    @property
    def p1(self) -> int:
        """P1 used: as given, or 8·cn·bs² (cn = 1)."""
        return self.P1 or 8 * self.block_size**2

    @property
    def p2(self) -> int:
        """P2 used: as given, or 32·cn·bs² (cn = 1)."""
        return self.P2 or 32 * self.block_size**2

    def matcher(self) -> cv2.StereoSGBM:
        """A configured ``cv2.StereoSGBM`` (one per configuration, reused)."""
        return _matcher(self)

    def new_matcher(self) -> cv2.StereoSGBM:
        """A new configured ``cv2.StereoSGBM``."""
        return cv2.StereoSGBM.create(
            minDisparity=self.min_disparity,
            numDisparities=self.num_disparities,
            blockSize=self.block_size,
            P1=self.p1,
            P2=self.p2,
            disp12MaxDiff=self.disp12_max_diff,
            preFilterCap=self.pre_filter_cap,
            uniquenessRatio=self.uniqueness_ratio,
            speckleWindowSize=self.speckle_window_size,
            speckleRange=self.speckle_range,
            mode=SGBM_MODES[self.mode],
        )


@functools.lru_cache(maxsize=8)
def _matcher(config: SGBMConfig) -> cv2.StereoSGBM:
    return config.new_matcher()


def check_u8(image: np.ndarray, name: str) -> np.ndarray:
    """``image`` as an array, checked to be an (H, W, 3) RGB or (H, W) grey uint8 image."""
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8, got dtype {a.dtype}")
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)):
        raise ValueError(f"{name} must have shape (H, W, 3) or (H, W), got {a.shape}")
    return a


def as_grey(image: np.ndarray, name: str) -> np.ndarray:
    a = check_u8(image, name)
    if a.ndim == 3:
        return cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(a)


def disparity_px(left_grey: np.ndarray, right_grey: np.ndarray, config: SGBMConfig) -> np.ndarray:
    """SGBM disparity of the left image.

    left_grey, right_grey: (H, W) uint8 rectified images. Returns (H, W) float32 px, NaN
    where invalid (SGBM's (minDisparity − 1)·16, the leftmost columns, d ≤ 0). Raises
    ValueError when the images are no wider than :func:`blind_columns` (OpenCV's SGBM
    cannot run on them: it fails to allocate).
    """
    check_matchable_width(np.shape(left_grey)[1], config, "left_grey")
    return disparity_from_raw(config.matcher().compute(left_grey, right_grey), config)


def matchable(width_px: int, config: SGBMConfig) -> bool:
    """True when SGBM can run on images ``width_px`` wide: wider than the
    :func:`blind_columns` it cannot match (narrower input makes OpenCV fail to allocate)."""
    return width_px > blind_columns(config)


def check_matchable_width(width_px: int, config: SGBMConfig, name: str) -> None:
    """Raise ValueError unless :func:`matchable`."""
    if not matchable(width_px, config):
        raise ValueError(
            f"{name} is {width_px} px wide: SGBM needs more than min_disparity + "
            f"num_disparities = {blind_columns(config)} px"
        )


def disparity_from_raw(raw: np.ndarray, config: SGBMConfig) -> np.ndarray:
    """(H, W) float32 px of SGBM's (H, W) int16 fixed-point output (1/16 px), NaN where
    invalid (below minDisparity, d ≤ 0, or in the leftmost minDisparity + numDisparities
    columns, which SGBM cannot match)."""
    d = raw.astype(np.float32) / np.float32(16.0)
    invalid = (raw < (config.min_disparity) * 16) | (d <= 0.0)
    invalid[:, : blind_columns(config)] = True
    d[invalid] = np.nan
    return d


def blind_columns(config: SGBMConfig) -> int:
    """Leftmost columns without a disparity: minDisparity + numDisparities (≥ 0)."""
    return max(0, config.min_disparity + config.num_disparities)


def sgbm_window(
    mask: np.ndarray,
    config: SGBMConfig,
    pad_rows_px: int = SGBM_WINDOW_PAD_ROWS_PX,
    pad_columns_px: int = SGBM_WINDOW_PAD_COLUMNS_PX,
) -> tuple[slice, slice] | None:
    """(rows, columns) of the part of the pair SGBM needs for the left pixels of ``mask``
    ((H, W) bool): their bounding box grown by ``pad_rows_px`` above and below, by
    ``pad_columns_px`` left and right and, to the left, by the :func:`blind_columns` SGBM
    cannot match, clipped to the image; None when ``mask`` is empty. Within the window the
    pixels of ``mask`` are matched over the whole search range, as on the whole image
    (those nearer the image's left edge than the search range stay blind in both)."""
    rows = np.flatnonzero(mask.any(axis=1))
    if len(rows) == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    v0, v1 = max(0, int(rows[0]) - pad_rows_px), min(h, int(rows[-1]) + pad_rows_px + 1)
    u0 = max(0, int(cols[0]) - pad_columns_px - blind_columns(config))
    u1 = min(w, int(cols[-1]) + pad_columns_px + 1)
    return slice(v0, v1), slice(u0, u1)


def textured(
    grey: np.ndarray, min_std_grey: float, window_px: int = TEXTURE_WINDOW_PX
) -> np.ndarray:
    """(H, W) bool: the standard deviation of ``grey`` ((H, W) uint8) over a ``window_px``
    square around each pixel is at least ``min_std_grey`` grey levels."""
    g = grey.astype(np.float32)
    k = (window_px, window_px)
    mean = cv2.blur(g, k)
    var = cv2.blur(g * g, k) - mean * mean
    return var >= np.float32(min_std_grey) ** 2


def textured_within(
    grey: np.ndarray, mask: np.ndarray, min_std_grey: float, window_px: int = TEXTURE_WINDOW_PX
) -> np.ndarray:
    """``mask & textured(grey, ...)``, computing the texture only over ``mask``'s bounding
    box (grown by the window, so the result is the same as over the whole image)."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    out = np.zeros(mask.shape, dtype=bool)
    if len(rows) == 0:
        return out
    r = window_px
    v0, v1 = max(0, rows[0] - r), min(mask.shape[0], rows[-1] + r + 1)
    u0, u1 = max(0, cols[0] - r), min(mask.shape[1], cols[-1] + r + 1)
    crop = (slice(v0, v1), slice(u0, u1))
    out[crop] = mask[crop] & textured(np.ascontiguousarray(grey[crop]), min_std_grey, window_px)
    return out
