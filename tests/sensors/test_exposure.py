"""Exposure control and the tone curve on synthetic images (seed Fig. 3.30)."""

from __future__ import annotations

import numpy as np
import pytest

from scenes.imaging import ExposureSpec, NoiseSpec
from sensors.exposure import (
    LUMA_WEIGHTS,
    check_radiance,
    exposure_time,
    metered_luminance,
    srgb_oetf,
    tone_lut,
    tone_map,
)
from sensors.noise import expected_electrons

NOISE = NoiseSpec()
H, W = 60, 80

#: Linear radiance of a sun disk in the frame, renderer units (chosen: some 10⁴ times a
#: sunlit white surface, the order of the solar disk's radiance over a diffuse reflector's).
SUN_RADIANCE = 3.0e4


def scene_with_sun(cart_radiance: float = 0.2, sun_in_cart: bool = False):
    """A grey scene (0.05) with a cart region (0.2) and a small sun disk, outside the cart
    region or inside it. Returns (radiance, cart mask)."""
    radiance = np.full((H, W, 3), 0.05, np.float32)
    cart = np.zeros((H, W), bool)
    cart[30:55, 10:60] = True
    radiance[cart] = cart_radiance
    y, x = np.mgrid[0:H, 0:W]
    centre = (42, 35) if sun_in_cart else (8, 70)
    sun = np.hypot(y - centre[0], x - centre[1]) < 3
    radiance[sun] = SUN_RADIANCE
    return radiance, cart


def cart_signal_level(radiance: np.ndarray, cart: np.ndarray, t: float) -> float:
    """Mean charge over the cart as a fraction of the full well."""
    lam = expected_electrons(radiance, t, NOISE)
    return float(np.minimum(lam, NOISE.full_well_e)[cart].mean() / NOISE.full_well_e)


def test_fixed_exposure_is_the_given_time() -> None:
    spec = ExposureSpec(mode="fixed", exposure_s=0.0123)
    radiance, _ = scene_with_sun()
    assert exposure_time(radiance, spec, NOISE) == 0.0123


def test_auto_exposure_brings_a_flat_field_to_the_target() -> None:
    spec = ExposureSpec(mode="auto", roi="full", target_level=0.25)
    for level in (0.2, 1.0, 50.0):  # all inside the clamp
        radiance = np.full((H, W, 3), level, np.float32)
        t = exposure_time(radiance, spec, NOISE)
        rate = NOISE.quantum_efficiency * NOISE.photons_per_radiance_s * level
        assert t == pytest.approx(0.25 * NOISE.full_well_e / (rate + NOISE.dark_current_e_s))
        lam = expected_electrons(radiance, t, NOISE)
        assert float(lam.mean()) == pytest.approx(0.25 * NOISE.full_well_e, rel=1e-5)


def test_meter_reads_luminance() -> None:
    radiance = np.zeros((H, W, 3), np.float32)
    for c, weight in enumerate(LUMA_WEIGHTS):
        radiance[...] = 0.0
        radiance[..., c] = 2.0
        assert metered_luminance(radiance) == pytest.approx(2.0 * weight)


def test_sun_outside_cart_roi_leaves_the_cart_exposed() -> None:
    """Metering on the cart: the sun in the background changes nothing."""
    spec = ExposureSpec(mode="auto", roi="cart")
    with_sun, cart = scene_with_sun()
    without_sun = np.where(with_sun > 1.0, np.float32(0.05), with_sun)
    t_sun = exposure_time(with_sun, spec, NOISE, cart)
    assert t_sun == exposure_time(without_sun, spec, NOISE, cart)
    assert cart_signal_level(with_sun, cart, t_sun) == pytest.approx(spec.target_level, rel=1e-3)


def test_meter_is_the_mean_luminance_whatever_the_thread_count() -> None:
    """The compiled meter against numpy's float64 means, with and without a region, on
    one thread and on all."""
    import numba

    rng = np.random.default_rng(11)
    radiance = rng.exponential(0.4, (181, 263, 3)).astype(np.float32)
    mask = rng.random((181, 263)) < 0.3
    weights = np.array([0.2126, 0.7152, 0.0722])
    for roi in (None, mask):
        pixels = radiance.reshape(-1, 3) if roi is None else radiance[roi]
        expected = float(pixels.astype(np.float64).mean(axis=0) @ weights)
        threads = numba.get_num_threads()
        try:
            numba.set_num_threads(1)
            one = metered_luminance(radiance, roi)
        finally:
            numba.set_num_threads(threads)
        assert metered_luminance(radiance, roi) == one
        assert one == pytest.approx(expected, rel=1e-12)


def test_full_frame_metering_with_sun_darkens_the_cart() -> None:
    """Fig. 3.30b: metering the full frame, the sun drives the exposure down and the cart
    goes dark (here below a tenth of the target)."""
    spec = ExposureSpec(mode="auto", roi="full")
    radiance, cart = scene_with_sun()
    t = exposure_time(radiance, spec, NOISE)
    level = cart_signal_level(radiance, cart, t)
    assert level < 0.1 * spec.target_level, level


def test_sun_inside_the_metering_region_darkens_the_cart() -> None:
    spec = ExposureSpec(mode="auto", roi="cart")
    radiance, cart = scene_with_sun(sun_in_cart=True)
    t = exposure_time(radiance, spec, NOISE, cart)
    assert cart_signal_level(radiance, cart & (radiance[..., 0] < 1.0), t) < 0.1 * 0.18


def test_clamp_leaves_the_cart_off_target() -> None:
    """When the clamp is reached, the cart misses the target even metered on itself:
    too dark at night (max exposure), and clipped in a glare (min exposure)."""
    spec = ExposureSpec(mode="auto", roi="cart", min_exposure_s=1e-3, max_exposure_s=0.01)
    night, cart = scene_with_sun(cart_radiance=1e-3)
    night[night > 1.0] = 0.0
    t = exposure_time(night, spec, NOISE, cart)
    assert t == 0.01
    assert cart_signal_level(night, cart, t) < 0.1 * spec.target_level
    glare, cart = scene_with_sun(cart_radiance=50.0)
    t = exposure_time(glare, spec, NOISE, cart)
    assert t == 1e-3
    assert cart_signal_level(glare, cart, t) == 1.0


def test_black_and_infinitely_bright_frames() -> None:
    spec = ExposureSpec(mode="auto", roi="full")
    dark_free = NoiseSpec(dark_current_e_s=0.0)
    black = np.zeros((H, W, 3), np.float32)
    assert exposure_time(black, spec, dark_free) == spec.max_exposure_s
    bright = np.full((H, W, 3), np.inf, np.float32)
    assert exposure_time(bright, spec, NOISE) == spec.min_exposure_s
    huge = np.full((H, W, 3), np.finfo(np.float32).max, np.float32)
    assert exposure_time(huge, spec, NOISE) == spec.min_exposure_s


def test_empty_roi_meters_the_full_frame() -> None:
    spec = ExposureSpec(mode="auto", roi="cart")
    radiance, _ = scene_with_sun()
    empty = np.zeros((H, W), bool)
    assert exposure_time(radiance, spec, NOISE, empty) == exposure_time(
        radiance, ExposureSpec(mode="auto", roi="full"), NOISE
    )


def test_roi_errors_name_the_argument() -> None:
    radiance, cart = scene_with_sun()
    with pytest.raises(ValueError, match="roi_mask"):
        exposure_time(radiance, ExposureSpec(roi="cart"), NOISE, None)
    with pytest.raises(ValueError, match="roi_mask"):
        exposure_time(radiance, ExposureSpec(roi="cart"), NOISE, cart[:-1])
    with pytest.raises(ValueError, match="roi_mask"):
        exposure_time(radiance, ExposureSpec(roi="cart"), NOISE, cart.astype(np.uint8))
    with pytest.raises(ValueError, match="min_exposure_s"):
        exposure_time(radiance, ExposureSpec(min_exposure_s=0.1, max_exposure_s=0.01), NOISE)


def test_radiance_validation() -> None:
    bad = np.zeros((3, 3, 3), np.float32)
    bad[0, 0, 1] = np.nan
    with pytest.raises(ValueError, match="radiance contains NaN"):
        exposure_time(bad, ExposureSpec(), NOISE)
    with pytest.raises(ValueError, match="radiance must be >= 0"):
        check_radiance(-bad[..., :1] - 1)
    with pytest.raises(ValueError, match=r"radiance must have shape \(H, W, 3\)"):
        metered_luminance(np.zeros((3, 3)))
    negative = np.ones((3, 3, 3), np.float32)
    negative[2, 2, 0] = -1.0
    roi = np.zeros((3, 3), dtype=bool)
    roi[0, 0] = True  # the bad value lies outside the metered region: still an error
    with pytest.raises(ValueError, match="radiance must be >= 0"):
        metered_luminance(negative, roi)
    assert check_radiance(np.ones((2, 2), np.float64)).dtype == np.float32


def test_srgb_curve() -> None:
    """IEC 61966-2-1: continuous at the knee, 0 → 0, 1 → 1, 18 % grey → 0.461."""
    knee = 0.0031308
    assert float(srgb_oetf(np.array(knee))) == pytest.approx(12.92 * knee, rel=1e-4)
    assert float(srgb_oetf(np.array(knee * (1 + 1e-9)))) == pytest.approx(12.92 * knee, rel=1e-4)
    assert float(srgb_oetf(np.array(0.0))) == 0.0
    assert float(srgb_oetf(np.array(1.0))) == pytest.approx(1.0)
    assert float(srgb_oetf(np.array(0.18))) == pytest.approx(0.4614, abs=1e-3)
    assert float(srgb_oetf(np.array(7.0))) == pytest.approx(1.0)  # clipped


@pytest.mark.parametrize("bits", [1, 8, 10, 12, 16])
@pytest.mark.parametrize("tone", ["srgb", "linear"])
def test_tone_lut_spans_black_to_white_monotonically(bits: int, tone: str) -> None:
    lut = tone_lut(bits, tone)
    assert lut.shape == (2**bits,)
    assert lut.dtype == np.uint8
    assert lut[0] == 0
    assert lut[-1] == 255
    assert np.all(np.diff(lut.astype(int)) >= 0)


def test_tone_map() -> None:
    raw = np.arange(256, dtype=np.uint8).reshape(16, 16)
    np.testing.assert_array_equal(tone_map(raw, 8, "linear"), raw)
    srgb = tone_map(raw, 8, "srgb")
    assert srgb[0, 0] == 0
    assert srgb[-1, -1] == 255
    assert srgb.flat[46] == round(255 * float(srgb_oetf(np.array(46 / 255))))
    with pytest.raises(ValueError, match="raw_dn"):
        tone_map(np.array([300], np.uint16), 8, "srgb")
    with pytest.raises(ValueError, match="raw_dn"):
        tone_map(np.array([3.0]), 8, "srgb")
    with pytest.raises(ValueError, match="tone"):
        tone_map(raw, 8, "gamma")
    with pytest.raises(ValueError, match="bit_depth"):
        tone_lut(17, "srgb")
