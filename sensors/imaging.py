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
        (H, W, 3) uint8 RGB, the delivered image (tone-mapped, 0 = black).
    exposure_s:
        Exposure time used, s.
    signal_e:
        (H, W, 3) float32 noiseless mean charge per pixel and channel (photo-electrons plus
        dark electrons), e⁻, clipped to the full well: the ground-truth signal under the
        noise.
    """

    image: np.ndarray
    exposure_s: float
    signal_e: np.ndarray


def form_image(
    radiance: np.ndarray,
    spec: ImagingSpec,
    rng: np.random.Generator,
    *,
    roi_mask: np.ndarray | None = None,
    sun_radiance_in_view: float | np.ndarray = 0.0,
    dust: LensDust | None = None,
    rain: Raindrops | None = None,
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
    :meth:`~Raindrops.advance`\\ s); None = a clean lens.

    Deterministic given the state of ``rng``. The optional arguments are keyword-only.
    """
    scene = check_radiance(radiance)
    if scene.ndim != 3 or scene.shape[2] != 3:
        raise ValueError(f"radiance must have shape (H, W, 3), got {scene.shape}")
    if rain is not None:
        scene = rain.apply(scene)
    if dust is not None:
        scene = dust.apply(scene, sun_radiance_in_view)
    t = exposure_time(scene, spec.exposure, spec.noise, roi_mask)
    if spec.noise.enabled and spec.noise.shot_noise == "poisson":
        expected_e = expected_electrons(scene, t, spec.noise)
        signal_e = np.minimum(expected_e, np.float32(spec.noise.full_well_e))
        raw = digitize(sample_electrons(expected_e, spec.noise, rng), spec.noise)
        image = tone_map(raw, spec.noise.bit_depth, spec.exposure.tone)
    else:
        image, signal_e = expose(scene, t, spec.noise, spec.exposure.tone, rng)
    return ImageResult(image=image, exposure_s=t, signal_e=signal_e)
