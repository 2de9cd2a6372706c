"""Image formation of one camera: rendered linear radiance → the 8-bit image it delivers.

The pipeline, each step a function of its own module:

1. lens: raindrops refract (:mod:`sensors.rain`), then dust attenuates and scatters
   (:mod:`sensors.lens_dust`) — both on the linear radiance;
2. exposure: fixed, or auto-exposure metered on the cart or the full frame
   (:mod:`sensors.exposure`);
3. sensor: expected charge, shot/dark/read noise, full-well clipping, gain and
   quantisation to the raw bit depth (EMVA 1288, :mod:`sensors.noise`);
4. tone: the raw values through the sRGB (or linear) curve to 8 bits
   (:func:`sensors.exposure.tone_map`).

Steps 3 and 4 are one compiled pass (:mod:`sensors.sensor_kernel`) unless shot noise is
drawn exactly (``shot_noise: poisson``), which numpy's Poisson sampler does.

Fog is not here: the renderer draws it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from render.geometry import image_window
from scenes.imaging import ImagingSpec
from sensors.exposure import check_radiance, exposure_time, tone_map
from sensors.lens_dust import LensDust
from sensors.noise import digitize, expected_electrons, sample_electrons
from sensors.rain import Raindrops
from sensors.sensor_kernel import expose


@dataclass(frozen=True, eq=False)
class ImageResult:
    """One formed image.

    Attributes
    ----------
    image:
        (H, W, 3) uint8 RGB, the delivered image (tone-mapped, 0 = black); 0 outside
        ``window``.
    exposure_s:
        Exposure time used, s.
    signal_e:
        (H, W, 3) float32 noiseless mean charge per pixel and channel (photo-electrons plus
        dark electrons), e⁻, clipped to the full well: the ground-truth signal under the
        noise; 0 outside ``window``.
    window:
        (rows, columns) slices of the pixels formed; None = every pixel.
    """

    image: np.ndarray
    exposure_s: float
    signal_e: np.ndarray
    window: tuple[slice, slice] | None = None


def form_image(
    radiance: np.ndarray,
    spec: ImagingSpec,
    rng: np.random.Generator,
    *,
    roi_mask: np.ndarray | None = None,
    sun_radiance_in_view: float | np.ndarray = 0.0,
    dust: LensDust | None = None,
    rain: Raindrops | None = None,
    window: tuple[slice, slice] | None = None,
) -> ImageResult:
    """Form the image one camera delivers from its rendered radiance.

    ``radiance``: (H, W, 3) float32 linear RGB radiance, renderer units (a white diffuse
    surface facing a sun of 1.0 reads 1.0); ≥ 0, +inf saturates, NaN raises ValueError.
    ``spec``: the camera's imaging parameters. ``rng``: this frame's stream (only the noise
    draws from it). ``roi_mask``: (H, W) bool, True on the cart's pixels; needed when
    ``spec.exposure.roi`` is ``"cart"``. ``sun_radiance_in_view``: direct sunlight on the
    lens (scalar or (3,) RGB, renderer units) that dust scatters. ``dust`` / ``rain``: the
    lens state, built with :meth:`LensDust.sample` / :meth:`Raindrops.sample` from
    ``spec.dust`` / ``spec.rain`` and kept by the caller across frames (dust stays, rain
    :meth:`~Raindrops.advance`\\ s); None = a clean lens. ``window``: (rows, columns)
    slices of the pixels to form (None = all; exact Poisson shot noise draws in image
    order and always forms all); the others are 0 in the result. Only the pixels of
    :func:`radiance_needed` are read: the window and the meter's region, or the whole
    image with raindrops (they carry light across it) or a meter on the full frame.
    Every formed pixel has the value it has when the whole image is formed from the same
    radiance and ``rng`` state.

    Deterministic given the state of ``rng``. The optional arguments are keyword-only.
    """
    arr = np.asarray(radiance)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"radiance must have shape (H, W, 3), got {arr.shape}")
    shape = (arr.shape[0], arr.shape[1])
    exact_poisson = spec.noise.enabled and spec.noise.shot_noise == "poisson"
    formed = None if window is None or exact_poisson else image_window(window, shape)
    metering = spec.exposure.mode == "auto" and spec.exposure.roi == "cart"
    if metering:
        roi_mask = _check_roi(roi_mask, shape)
    read = radiance_needed(spec, shape, formed, roi_mask, rain is not None)
    scene = arr if read is None else arr[read]
    if spec.exposure.mode != "auto" or scene.dtype != np.float32:
        # (auto-exposure's meter reads every pixel read in one pass and raises on NaN or
        # negative values itself)
        scene = check_radiance(scene)
    if rain is not None:
        scene = rain.apply(scene)
    if dust is not None:
        scene = dust.apply(scene, sun_radiance_in_view, read)
    if metering and read is not None:
        roi_mask = roi_mask[read]  # type: ignore[index]
    t = exposure_time(scene, spec.exposure, spec.noise, roi_mask)
    if exact_poisson:
        expected_e = expected_electrons(scene, t, spec.noise)
        signal_e = np.minimum(expected_e, np.float32(spec.noise.full_well_e))
        raw = digitize(sample_electrons(expected_e, spec.noise, rng), spec.noise)
        image = tone_map(raw, spec.noise.bit_depth, spec.exposure.tone)
    elif formed is None:
        image, signal_e = expose(scene, t, spec.noise, spec.exposure.tone, rng)
    else:
        rows, cols = formed
        r0, c0 = (0, 0) if read is None else (read[0].start, read[1].start)
        part, part_signal = expose(
            scene[rows.start - r0 : rows.stop - r0, cols.start - c0 : cols.stop - c0],
            t,
            spec.noise,
            spec.exposure.tone,
            rng,
            origin_px=(rows.start, cols.start),
            image_width_px=shape[1],
        )
        image = np.zeros((*shape, 3), dtype=np.uint8)
        signal_e = np.zeros((*shape, 3), dtype=np.float32)
        image[formed], signal_e[formed] = part, part_signal
    return ImageResult(image=image, exposure_s=t, signal_e=signal_e, window=formed)


def radiance_needed(
    spec: ImagingSpec,
    shape: tuple[int, int],
    window: tuple[slice, slice] | None,
    roi_mask: np.ndarray | None,
    raining: bool,
) -> tuple[slice, slice] | None:
    """The pixels of the radiance :func:`form_image` reads to form ``window`` of an image
    of ``shape`` (H, W): the bounding box of the window and of the auto-exposure meter's
    region ``roi_mask`` ((H, W) bool, with ``spec.exposure.roi`` ``"cart"``), as
    (rows, columns) slices; None = the whole image (no window, raindrops, exact Poisson
    shot noise, a meter on the full frame or on an empty region)."""
    exposure, noise = spec.exposure, spec.noise
    if window is None or raining or (noise.enabled and noise.shot_noise == "poisson"):
        return None
    rows, cols = image_window(window, shape)
    if exposure.mode != "auto":
        return rows, cols
    if exposure.roi != "cart":
        return None
    mask = _check_roi(roi_mask, shape)
    mask_rows = np.flatnonzero(mask.any(axis=1))
    if len(mask_rows) == 0:  # the meter falls back to the whole frame
        return None
    mask_cols = np.flatnonzero(mask.any(axis=0))
    return (
        slice(min(rows.start, int(mask_rows[0])), max(rows.stop, int(mask_rows[-1]) + 1)),
        slice(min(cols.start, int(mask_cols[0])), max(cols.stop, int(mask_cols[-1]) + 1)),
    )


def _check_roi(roi_mask: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    if roi_mask is None:
        raise ValueError("roi_mask is required when spec.roi is 'cart', got None")
    mask = np.asarray(roi_mask)
    if mask.shape != shape or mask.dtype != np.bool_:
        raise ValueError(
            f"roi_mask must be a {shape} bool array, got shape {mask.shape} dtype {mask.dtype}"
        )
    return mask
