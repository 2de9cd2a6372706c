"""The image-formation pipeline end to end on synthetic radiance (no rendering)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from scenes.imaging import ExposureSpec, ImagingSpec, LensDustSpec, NoiseSpec, RainSpec
from sensors.exposure import srgb_oetf
from sensors.imaging import ImageResult, form_image, radiance_needed
from sensors.lens_dust import LensDust
from sensors.noise import gain_dn_per_e
from sensors.rain import Raindrops

H, W = 72, 96
NOISELESS = ImagingSpec(noise=NoiseSpec(enabled=False))


def scene(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Textured ground (0.02-0.1), a sunlit cart region (0.3-0.5) and a sun disk (3e4)
    in the top right corner, outside the cart. Returns (radiance, cart mask)."""
    rng = np.random.default_rng(seed)
    radiance = rng.uniform(0.02, 0.1, (H, W, 3)).astype(np.float32)
    cart = np.zeros((H, W), bool)
    cart[35:65, 15:70] = True
    radiance[cart] = rng.uniform(0.3, 0.5, (int(cart.sum()), 3))
    y, x = np.mgrid[0:H, 0:W]
    radiance[np.hypot(y - 8, x - 85) < 4] = 3.0e4
    return radiance, cart


def with_(spec: ImagingSpec, **changes: dict) -> ImagingSpec:
    """``spec`` with some sub-spec fields replaced: with_(spec, noise={"bit_depth": 12})."""
    parts = {name: dataclasses.replace(getattr(spec, name), **v) for name, v in changes.items()}
    return dataclasses.replace(spec, **parts)


def test_result_types_and_shapes() -> None:
    radiance, cart = scene()
    result = form_image(radiance, ImagingSpec(), np.random.default_rng(0), roi_mask=cart)
    assert isinstance(result, ImageResult)
    assert result.image.dtype == np.uint8
    assert result.image.shape == (H, W, 3)
    assert result.signal_e.dtype == np.float32
    assert result.signal_e.shape == (H, W, 3)
    assert result.signal_e.min() >= 0.0
    assert result.signal_e.max() <= NoiseSpec().full_well_e
    assert isinstance(result.exposure_s, float)
    assert result.exposure_s > 0


def test_noiseless_linear_pipeline_is_gain_times_signal() -> None:
    """No noise, linear tone, 8 bits: image = round(K · min(λ, full well)), exactly."""
    radiance, _ = scene()
    spec = with_(
        NOISELESS,
        exposure={"tone": "linear", "mode": "fixed", "exposure_s": 0.002},
        noise={"bit_depth": 8},
    )
    result = form_image(radiance, spec, np.random.default_rng(0))
    k = gain_dn_per_e(spec.noise)
    expected = np.clip(np.rint(k * result.signal_e.astype(np.float64)), 0, 255)
    np.testing.assert_array_equal(result.image, expected.astype(np.uint8))
    lam = (0.6 * 2.0e6 * radiance.astype(np.float64) + 50.0) * 0.002
    np.testing.assert_allclose(result.signal_e, np.minimum(lam, 15000.0), rtol=1e-5)


def test_srgb_output_of_the_metered_grey() -> None:
    """Auto-exposure on a flat field puts 18 % of full scale at sRGB 0.461 → 118."""
    radiance = np.full((H, W, 3), 0.4, np.float32)
    result = form_image(radiance, NOISELESS, np.random.default_rng(0))
    expected = round(255 * float(srgb_oetf(np.array(0.18))))
    assert np.all(np.abs(result.image.astype(int) - expected) <= 1)


def test_same_seed_same_image() -> None:
    radiance, cart = scene()
    spec = with_(ImagingSpec(), exposure={"roi": "cart"})
    a = form_image(radiance, spec, np.random.default_rng(3), roi_mask=cart)
    b = form_image(radiance, spec, np.random.default_rng(3), roi_mask=cart)
    c = form_image(radiance, spec, np.random.default_rng(4), roi_mask=cart)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.signal_e, b.signal_e)
    assert a.exposure_s == b.exposure_s
    assert not np.array_equal(a.image, c.image)
    np.testing.assert_array_equal(a.signal_e, c.signal_e)  # the mean does not depend on rng


def test_direct_sun_darkens_the_cart_when_metering_the_full_frame() -> None:
    """Fig. 3.30b: with the meter on the full frame the sun drives the exposure down and
    the cart is dark; metered on the cart, it is mid-grey."""
    radiance, cart = scene()
    full = form_image(radiance, ImagingSpec(), np.random.default_rng(0), roi_mask=cart)
    on_cart = form_image(
        radiance,
        with_(ImagingSpec(), exposure={"roi": "cart"}),
        np.random.default_rng(0),
        roi_mask=cart,
    )
    cart_full = full.image[cart].mean()
    cart_metered = on_cart.image[cart].mean()
    assert cart_full < 40, cart_full
    assert cart_metered == pytest.approx(118, abs=12)
    sun = radiance[..., 0] > 1.0
    assert np.all(full.image[sun] == 255)
    assert np.all(on_cart.image[sun] == 255)


def test_night_cart_stays_dark_at_the_exposure_clamp() -> None:
    radiance, cart = scene()
    night = np.minimum(radiance, 1.0) * np.float32(1e-3)
    result = form_image(
        night,
        with_(ImagingSpec(), exposure={"roi": "cart"}),
        np.random.default_rng(0),
        roi_mask=cart,
    )
    assert result.exposure_s == ExposureSpec().max_exposure_s
    assert result.image[cart].mean() < 60


def test_low_light_spread_grows() -> None:
    """Eq. 3.19: at a fixed exposure the spread of a flat field in the delivered image
    grows as the light weakens (12-bit sensor, sRGB tone curve: the curve steepens in the
    shadows faster than shot noise shrinks), down to the read-noise floor."""
    spec = with_(
        ImagingSpec(), exposure={"mode": "fixed", "exposure_s": 0.004}, noise={"bit_depth": 12}
    )
    spreads = []
    for level in (1.0, 0.3, 0.1, 0.03, 0.01):
        flat = np.full((128, 128, 3), level, np.float32)
        spreads.append(form_image(flat, spec, np.random.default_rng(1)).image.std())
    assert np.all(np.diff(spreads) > 0), spreads


def test_zero_and_saturating_light() -> None:
    for mode in ("fixed", "auto"):
        # An 8-bit ADC: dark and read noise stay below 1 DN, so black stays within 1.
        spec = with_(ImagingSpec(), exposure={"mode": mode}, noise={"bit_depth": 8})
        black = form_image(np.zeros((H, W, 3), np.float32), spec, np.random.default_rng(0))
        assert np.isfinite(black.signal_e).all()
        assert black.image.max() <= 1
        for value in (1e6, 1e30, np.inf):
            white = form_image(
                np.full((H, W, 3), value, np.float32), spec, np.random.default_rng(0)
            )
            assert np.all(white.image == 255), (mode, value)
            assert np.isfinite(white.signal_e).all()
            np.testing.assert_array_equal(white.signal_e, np.float32(15000.0))


def test_lens_effects_are_applied_before_the_sensor() -> None:
    radiance, _ = scene()
    radiance = np.minimum(radiance, 1.0)
    spec = with_(NOISELESS, exposure={"mode": "fixed", "exposure_s": 0.002})
    clean = form_image(radiance, spec, np.random.default_rng(0))
    dust = LensDust.sample(
        LensDustSpec(count=60, size_mm=0.4, aperture_mm=0.3), (H, W), np.random.default_rng(1)
    )
    dusty = form_image(radiance, spec, np.random.default_rng(0), dust=dust)
    transmitted = 1.0 - dust.attenuation()[..., None]
    np.testing.assert_allclose(dusty.signal_e, _signal(radiance * transmitted, 0.002), rtol=1e-5)
    assert dusty.image.mean() < clean.image.mean()
    rain = Raindrops.sample(RainSpec(count=3), (H, W), np.random.default_rng(2))
    rainy = form_image(radiance, spec, np.random.default_rng(0), rain=rain)
    np.testing.assert_allclose(rainy.signal_e, _signal(rain.apply(radiance), 0.002), rtol=1e-5)
    both = form_image(radiance, spec, np.random.default_rng(0), dust=dust, rain=rain)
    expected = _signal(dust.apply(rain.apply(radiance)), 0.002)
    np.testing.assert_allclose(both.signal_e, expected, rtol=1e-5)


def test_dust_scatter_needs_sun() -> None:
    radiance = np.full((H, W, 3), 0.05, np.float32)
    spec = with_(NOISELESS, exposure={"mode": "fixed", "exposure_s": 0.002})
    dust = LensDust((H, W), [[48, 36]], [15.0], [1.0], 5.0, scatter=0.5)
    shaded = form_image(radiance, spec, np.random.default_rng(0), dust=dust)
    sunlit = form_image(
        radiance, spec, np.random.default_rng(0), sun_radiance_in_view=1.0, dust=dust
    )
    # The fully covered centre: no scene light, only the sunlight the dust scatters.
    dark_e = 50.0 * 0.002
    assert shaded.signal_e[36, 48, 0] == pytest.approx(dark_e, rel=1e-3)
    scattered_e = 0.6 * 2.0e6 * 0.5 * 1.0 * 0.002
    assert sunlit.signal_e[36, 48, 0] == pytest.approx(scattered_e + dark_e, rel=1e-3)
    assert sunlit.image[36, 48, 0] > 60 > shaded.image[36, 48, 0]


def test_auto_exposure_meters_through_the_dust() -> None:
    radiance = np.full((H, W, 3), 0.4, np.float32)
    dust = LensDust((H, W), [[48, 36]], [200.0], [0.5], 5.0)  # half the light everywhere
    clean = form_image(radiance, NOISELESS, np.random.default_rng(0))
    dusty = form_image(radiance, NOISELESS, np.random.default_rng(0), dust=dust)
    assert dusty.exposure_s == pytest.approx(2 * clean.exposure_s, rel=1e-3)


@pytest.mark.parametrize("roi", ["cart", "full"])
@pytest.mark.parametrize("shot_noise", ["hybrid", "fast"])
def test_a_window_is_formed_as_in_the_whole_image(roi: str, shot_noise: str) -> None:
    """Noise, dust (with sunlight) and either meter: every pixel of the window is the
    whole image's, at the same exposure; the rest is 0. The cart meter's pixels outside
    the window are read (they set the exposure), the others are not (NaN there is not
    seen); the full-frame meter reads every pixel."""
    radiance, cart = scene(3)
    spec = with_(ImagingSpec(), exposure={"roi": roi}, noise={"shot_noise": shot_noise})
    dust = LensDust.sample(
        LensDustSpec(count=40, size_mm=0.4, aperture_mm=0.3, scatter=0.3),
        (H, W),
        np.random.default_rng(4),
    )
    kwargs = {"roi_mask": cart, "sun_radiance_in_view": 0.5, "dust": dust}
    whole = form_image(radiance, spec, np.random.default_rng(5), **kwargs)
    window = (slice(20, 50), slice(31, 90))  # the cart's rows 35-65 stick out below it
    part = form_image(radiance, spec, np.random.default_rng(5), window=window, **kwargs)
    assert part.window == window
    assert part.exposure_s == whole.exposure_s
    np.testing.assert_array_equal(part.image[window], whole.image[window])
    np.testing.assert_array_equal(part.signal_e[window], whole.signal_e[window])
    outside = np.ones((H, W), bool)
    outside[window] = False
    assert not part.image[outside].any()
    needed = radiance_needed(spec, (H, W), window, cart, raining=False)
    if roi == "cart":
        assert needed == (slice(20, 65), slice(15, 90))  # the window and the cart's box
        unread = radiance.copy()
        unread[:19, :] = np.nan
        again = form_image(unread, spec, np.random.default_rng(5), window=window, **kwargs)
        np.testing.assert_array_equal(again.image, part.image)
    else:
        assert needed is None


def test_what_a_window_needs_of_the_radiance() -> None:
    window = (slice(10, 20), slice(30, 40))
    fixed = with_(ImagingSpec(), exposure={"mode": "fixed"}, noise={"shot_noise": "hybrid"})
    on_cart = with_(ImagingSpec(), exposure={"roi": "cart"}, noise={"shot_noise": "hybrid"})
    assert radiance_needed(fixed, (H, W), window, None, raining=False) == window
    assert radiance_needed(fixed, (H, W), window, None, raining=True) is None
    assert radiance_needed(fixed, (H, W), None, None, raining=False) is None
    assert radiance_needed(on_cart, (H, W), window, np.zeros((H, W), bool), False) is None
    exact = with_(fixed, noise={"shot_noise": "poisson"})
    assert radiance_needed(exact, (H, W), window, None, raining=False) is None
    radiance, _ = scene()
    formed = form_image(radiance, exact, np.random.default_rng(0), window=window)
    assert formed.window is None  # exact Poisson draws in image order: the whole image
    for bad in ((slice(10, 5), slice(0, 4)), (slice(0, H + 1), slice(0, 4)), "rows"):
        with pytest.raises(ValueError, match="window"):
            form_image(radiance, fixed, np.random.default_rng(0), window=bad)  # type: ignore[arg-type]


def test_bad_inputs_name_the_argument() -> None:
    radiance, _ = scene()
    with pytest.raises(ValueError, match="roi_mask"):
        form_image(
            radiance, with_(ImagingSpec(), exposure={"roi": "cart"}), np.random.default_rng(0)
        )
    bad = radiance.copy()
    bad[3, 3, 1] = np.nan
    with pytest.raises(ValueError, match="radiance"):
        form_image(bad, ImagingSpec(), np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"radiance must have shape \(H, W, 3\)"):
        form_image(radiance[..., 0], ImagingSpec(), np.random.default_rng(0))


def _signal(radiance: np.ndarray, exposure_s: float) -> np.ndarray:
    """Default-sensor mean charge clipped to the well, e⁻."""
    lam = (0.6 * 2.0e6 * radiance.astype(np.float64) + 50.0) * exposure_s
    return np.minimum(lam, 15000.0)
