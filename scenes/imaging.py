"""How a camera turns light into pixel values, and what sits on its lens: scenario data.

The behaviour lives in :mod:`sensors`; these are the parameters a scenario file sets per
camera (``cameras[].imaging``). Defaults and their sources are given per field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from scenes.specs import bounds


@dataclass(frozen=True)
class ExposureSpec:
    """Exposure control.

    ``fixed``: exposure time ``exposure_s``. ``auto``: the time that brings the mean
    linear signal of the metering region (``roi``: the cart's image region, or the full
    frame) to ``target_level`` of full scale, clamped to [``min_exposure_s``,
    ``max_exposure_s``] — metering on the cart is what makes a sun in the background
    leave the cart dark only when the clamp is reached (seed Fig. 3.30).
    """

    mode: Literal["fixed", "auto"] = "auto"
    exposure_s: float = field(default=0.004, metadata=bounds(1e-6, 1.0, unit="s"))
    target_level: float = field(default=0.18, metadata=bounds(0.01, 0.9))
    roi: Literal["cart", "full"] = "full"
    min_exposure_s: float = field(default=2e-5, metadata=bounds(1e-6, 1.0, unit="s"))
    max_exposure_s: float = field(default=0.03, metadata=bounds(1e-6, 1.0, unit="s"))
    # Tone curve from the sensor's linear digital numbers to the 8-bit image: "srgb" is the
    # IEC 61966-2-1 encoding most cameras deliver in their 8-bit RGB modes; "linear" keeps
    # the raw values (scaled to 8 bits), as a machine-vision camera in raw mode does.
    tone: Literal["srgb", "linear"] = "srgb"


@dataclass(frozen=True)
class NoiseSpec:
    """Sensor model after EMVA 1288: photons → electrons (quantum efficiency, shot noise),
    dark current, read noise, full-well clipping, gain, quantisation.

    ``photons_per_radiance_s``: mean photons collected per pixel per second for a linear
    radiance of 1.0 (the renderer's unit: a white diffuse surface facing a sun of 1.0).
    Defaults from the reference simulator ``emva1288`` where it has one (full well
    15,000 e⁻, read-noise variance 10 e⁻², 8 bits); the photon scale is chosen so that
    such a surface at the default auto exposure sits near mid-scale.
    """

    enabled: bool = True
    quantum_efficiency: float = field(default=0.6, metadata=bounds(0.01, 1.0))
    photons_per_radiance_s: float = field(default=2.0e6, metadata=bounds(1.0, 1e12))
    full_well_e: float = field(default=15000.0, metadata=bounds(10.0, 1e7, unit="e-"))
    read_noise_e: float = field(default=3.16, metadata=bounds(0.0, 1000.0, unit="e-"))
    dark_current_e_s: float = field(default=50.0, metadata=bounds(0.0, 1e6, unit="e-/s"))
    # ADC depth (chosen: 12 bits, typical of CMOS sensors; the 8-bit image is made from it
    # by the tone curve, so shadows keep their levels). emva1288's default is 8.
    bit_depth: int = field(default=12, metadata=bounds(1, 16, unit="bit"))
    # How shot noise is drawn (a speed/accuracy knob, chosen): "poisson" draws it exactly
    # (EMVA 1288); "fast" uses its Gaussian approximation, which has the same mean and
    # variance and differs only in skew (1/sqrt(electrons)); "hybrid" draws exactly where
    # the mean charge is below sensors.noise.POISSON_BELOW_E (dark pixels, where the skew
    # matters) and the Gaussian elsewhere. Both run as one compiled pass: forming a
    # 1280x720 pair takes 46-51 ms against 364-392 ms with "poisson" (benchmark camera,
    # two runs).
    shot_noise: Literal["poisson", "fast", "hybrid"] = "poisson"


@dataclass(frozen=True)
class LensDustSpec:
    """Dust stuck to the lens (seed section 3.3.2): ``count`` particles of diameter
    ``size_mm`` (log-normal spread ``size_spread``) and ``opacity`` on a lens of
    ``lens_diameter_mm``, seen through an aperture whose projection on the lens plane is
    ``aperture_mm`` across. Particles much larger than the aperture occlude fully at their
    centre, ones near its size partly with a peak, small ones with a low plateau.
    ``scatter`` is how much direct sunlight the dust scatters into the image."""

    count: int = field(default=0, metadata=bounds(0, 1_000_000))
    size_mm: float = field(default=0.05, metadata=bounds(1e-4, 20.0, unit="mm"))
    size_spread: float = field(default=0.3, metadata=bounds(0.0, 3.0))
    opacity: float = field(default=0.8, metadata=bounds(0.0, 1.0))
    lens_diameter_mm: float = field(default=8.0, metadata=bounds(0.5, 200.0, unit="mm"))
    aperture_mm: float = field(default=1.5, metadata=bounds(0.01, 200.0, unit="mm"))
    scatter: float = field(default=0.05, metadata=bounds(0.0, 10.0))


@dataclass(frozen=True)
class RainSpec:
    """Raindrops on the lens: ``count`` drops of radius ``radius_px`` (spread
    ``radius_spread``) that refract a locally flipped, blurred image of the scene and
    slide down at ``speed_px_s``."""

    count: int = field(default=0, metadata=bounds(0, 10_000))
    radius_px: float = field(default=18.0, metadata=bounds(1.0, 1000.0, unit="px"))
    radius_spread: float = field(default=0.4, metadata=bounds(0.0, 3.0))
    blur_px: float = field(default=4.0, metadata=bounds(0.0, 100.0, unit="px"))
    speed_px_s: float = field(default=6.0, metadata=bounds(0.0, 1e4, unit="px/s"))


@dataclass(frozen=True)
class MotionBlurSpec:
    """Motion blur over the exposure time, from the camera's motion relative to the scene
    (the vehicles' speed difference, the cart's swing, the auger's vibration, pitch and
    roll on rough ground). ``method``: ``off`` (a still instant, today's camera);
    ``subframes``: the mean of ``subframes`` renders spread over the exposure (exact as the
    count grows, that many renders); ``velocity``: one render blurred along each pixel's
    image motion from its depth, its label's body and the camera's motion, in ``taps``
    samples (cheap; its error against ``subframes`` is published by ``benchmark
    realism``)."""

    method: Literal["off", "subframes", "velocity"] = "off"
    subframes: int = field(default=8, metadata=bounds(2, 64))
    taps: int = field(default=9, metadata=bounds(2, 64))


@dataclass(frozen=True)
class ImagingSpec:
    """Everything between the rendered radiance and the 8-bit image of one camera."""

    exposure: ExposureSpec = field(default_factory=ExposureSpec)
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    dust: LensDustSpec = field(default_factory=LensDustSpec)
    rain: RainSpec = field(default_factory=RainSpec)
    motion_blur: MotionBlurSpec = field(default_factory=MotionBlurSpec)
