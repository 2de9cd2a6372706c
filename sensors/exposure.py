"""Exposure control and the tone curve: how long the sensor integrates, and how its linear
digital numbers become the 8-bit image.

Auto-exposure meters the mean linear signal of a region of interest (the cart's pixels, or
the full frame) and picks the exposure time that brings it to ``target_level`` of full
scale, clamped to the camera's exposure range. Metering on the full frame is what makes a
bright sun in the background leave the cart dark (seed Fig. 3.30b); metering on the cart
keeps the cart exposed unless the clamp is reached.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from scenes.imaging import ExposureSpec, NoiseSpec

#: Luminance weights of linear RGB (ITU-R BT.709 / sRGB primaries) used by the exposure
#: meter: the meter reads luminance, as a camera's does.
LUMA_WEIGHTS = (0.2126, 0.7152, 0.0722)

#: Bits of the delivered image (issue: "8-bit quantisation with clipping").
OUTPUT_BITS = 8


def check_radiance(radiance: np.ndarray, name: str = "radiance") -> np.ndarray:
    """Validate a linear radiance image and return it as float32.

    ``radiance``: (H, W, 3) (or any shape for per-pixel functions) float, linear radiance in
    renderer units (a white diffuse surface facing a sun of 1.0 reads 1.0). ``+inf`` is
    accepted and saturates; NaN and negative values raise ``ValueError`` naming ``name``.
    """
    arr = np.asarray(radiance)
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    arr = arr.astype(np.float32, copy=False)
    if arr.size:
        lowest = float(arr.min())  # NaN propagates through min: one pass finds both faults
        if math.isnan(lowest):
            raise ValueError(f"{name} contains NaN ({int(np.isnan(arr).sum())} values)")
        if lowest < 0.0:
            raise ValueError(f"{name} must be >= 0 (linear radiance), got minimum {lowest!r}")
    return arr


def metered_luminance(radiance: np.ndarray, roi_mask: np.ndarray | None = None) -> float:
    """Mean linear luminance of ``radiance`` over ``roi_mask``, renderer units.

    ``radiance``: (H, W, 3) float linear RGB. ``roi_mask``: (H, W) bool, True = metered;
    None or an empty mask meters the full frame (a camera whose region of interest sees
    nothing falls back to its whole frame). Accumulates in float64; +inf in the region
    gives +inf.
    """
    arr = np.asarray(radiance)
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"radiance must be a numeric array, got dtype {arr.dtype}")
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"radiance must have shape (H, W, 3), got {arr.shape}")
    arr = arr.astype(np.float32, copy=False)
    mask: np.ndarray | None = None
    if roi_mask is not None:
        mask = np.asarray(roi_mask)
        if mask.shape != arr.shape[:2] or mask.dtype != np.bool_:
            raise ValueError(
                f"roi_mask must be a ({arr.shape[0]}, {arr.shape[1]}) bool array, "
                f"got shape {mask.shape} dtype {mask.dtype}"
            )
        if not mask.any():
            mask = None
    sums = _row_sums(arr, _NO_MASK if mask is None else mask, mask is not None).sum(axis=0)
    if sums[4]:  # NaN or negative values, counted in the same pass
        check_radiance(arr)  # raises, naming which
    return sum(weight * float(sums[c] / sums[3]) for c, weight in enumerate(LUMA_WEIGHTS))


#: Stands in for the mask of an unmasked :func:`_row_sums`.
_NO_MASK = np.ones((1, 1), dtype=np.bool_)


@numba.njit(cache=True, parallel=True, nogil=True)
def _row_sums(radiance: np.ndarray, mask: np.ndarray, masked: bool) -> np.ndarray:
    """(H, 5) float64: per row, the sums of R, G and B over its pixels (those of ``mask``
    when ``masked``), their count, and the count of values in the whole row that are NaN
    or negative. Rows run in parallel, each summed in order, so the result does not depend
    on the thread count."""
    h, w, _ = radiance.shape
    out = np.zeros((h, 5))
    for v in numba.prange(h):
        r = g = b = 0.0
        n = bad = 0
        for u in range(w):
            x, y, z = radiance[v, u, 0], radiance[v, u, 1], radiance[v, u, 2]
            bad += (not x >= 0.0) + (not y >= 0.0) + (not z >= 0.0)
            if masked and not mask[v, u]:
                continue
            r += x
            g += y
            b += z
            n += 1
        out[v, 0], out[v, 1], out[v, 2], out[v, 3], out[v, 4] = r, g, b, n, bad
    return out


def exposure_time(
    radiance: np.ndarray,
    spec: ExposureSpec,
    noise: NoiseSpec,
    roi_mask: np.ndarray | None = None,
) -> float:
    """Exposure time of one frame, s.

    ``fixed``: ``spec.exposure_s``. ``auto``: the time t that brings the metered mean signal
    (η · photons_per_radiance_s · L̄ + dark_current) · t to ``target_level · full_well_e``,
    clamped to [``min_exposure_s``, ``max_exposure_s``]; L̄ is :func:`metered_luminance` over
    the cart region (``spec.roi == "cart"``, ``roi_mask`` required) or the full frame
    (``roi == "full"``, ``roi_mask`` ignored). A black frame without dark current gets the
    longest exposure; an infinitely bright one the shortest.

    ``radiance``: (H, W, 3) float linear radiance (after lens effects: the meter sees what
    reaches the sensor). ``roi_mask``: (H, W) bool, True on the cart's pixels.
    """
    if spec.mode == "fixed":
        return float(spec.exposure_s)
    if spec.mode != "auto":
        raise ValueError(f"spec.mode must be 'fixed' or 'auto', got {spec.mode!r}")
    if spec.min_exposure_s > spec.max_exposure_s:
        raise ValueError(
            f"spec.min_exposure_s ({spec.min_exposure_s}) must not exceed "
            f"spec.max_exposure_s ({spec.max_exposure_s})"
        )
    if spec.roi == "cart":
        if roi_mask is None:
            raise ValueError("roi_mask is required when spec.roi is 'cart', got None")
        level = metered_luminance(radiance, roi_mask)
    elif spec.roi == "full":
        level = metered_luminance(radiance, None)
    else:
        raise ValueError(f"spec.roi must be 'cart' or 'full', got {spec.roi!r}")
    rate_e_s = noise.quantum_efficiency * noise.photons_per_radiance_s * level
    rate_e_s += noise.dark_current_e_s
    target_e = spec.target_level * noise.full_well_e
    t = target_e / rate_e_s if rate_e_s > 0.0 else math.inf
    return float(min(max(t, spec.min_exposure_s), spec.max_exposure_s))


def srgb_oetf(linear: np.ndarray) -> np.ndarray:
    """sRGB encoding (IEC 61966-2-1) of linear values in [0, 1]; same shape, float64."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def tone_lut(bit_depth: int, tone: str) -> np.ndarray:
    """(2**bit_depth,) uint8 table from a raw digital number to the 8-bit image value.

    The raw value is normalised by its full scale (2**bit_depth − 1), encoded by the tone
    curve (``"srgb"`` or ``"linear"``), scaled to 255, rounded. Both curves map 0 → 0 and
    full scale → 255.
    """
    if int(bit_depth) != bit_depth or not 1 <= bit_depth <= 16:
        raise ValueError(f"bit_depth must be an integer in [1, 16], got {bit_depth!r}")
    x = np.arange(2 ** int(bit_depth), dtype=np.float64) / (2 ** int(bit_depth) - 1)
    if tone == "srgb":
        y = srgb_oetf(x)
    elif tone == "linear":
        y = x
    else:
        raise ValueError(f"tone must be 'srgb' or 'linear', got {tone!r}")
    full = 2**OUTPUT_BITS - 1
    return np.clip(np.rint(y * full), 0, full).astype(np.uint8)


def tone_map(raw_dn: np.ndarray, bit_depth: int, tone: str) -> np.ndarray:
    """The delivered 8-bit image of raw sensor values.

    ``raw_dn``: (...) uint8/uint16 digital numbers in [0, 2**bit_depth − 1] (the output of
    :func:`sensors.noise.digitize`). Returns the same shape, uint8, through
    :func:`tone_lut`. Noise is added before this, in the linear domain, as in a camera.
    """
    raw = np.asarray(raw_dn)
    if raw.dtype.kind != "u":
        raise ValueError(f"raw_dn must be an unsigned integer array, got dtype {raw.dtype}")
    lut = tone_lut(bit_depth, tone)
    if raw.size and int(raw.max()) >= lut.size:
        raise ValueError(
            f"raw_dn must be < 2**bit_depth = {lut.size}, got maximum {int(raw.max())}"
        )
    return lut[raw]
