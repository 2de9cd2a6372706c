"""Raindrops on the lens on synthetic images: flipped and blurred inside, untouched
outside, sliding down between frames."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import gaussian_filter, map_coordinates

from scenes.imaging import RainSpec
from sensors.rain import REFRACTION_SCALE, RIM_DARKENING, RIM_START, Raindrops

SPEC = RainSpec(count=12, radius_px=10.0, radius_spread=0.3, blur_px=3.0, speed_px_s=40.0)
SHAPE = (120, 160)


def noise_image(seed: int = 0, shape: tuple[int, int] = SHAPE) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0, 1, (*shape, 3)).astype(np.float32)


def inside_mask(drops: Raindrops) -> np.ndarray:
    h, w = drops.shape
    y, x = np.mgrid[0:h, 0:w]
    mask = np.zeros((h, w), bool)
    for (cx, cy), r in zip(drops.centers_px, drops.radii_px, strict=True):
        mask |= np.hypot(x - cx, y - cy) < r
    return mask


def reference_apply(drops: Raindrops, radiance: np.ndarray) -> np.ndarray:
    """The model written directly: blur the whole image, then sample each drop's
    point-reflected source with scipy's bilinear interpolation."""
    h, w = drops.shape
    s = drops.spec.blur_px
    blurred = gaussian_filter(radiance, sigma=(s, s, 0), mode="nearest") if s else radiance
    out = radiance.copy()
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    for (cx, cy), r in zip(drops.centers_px, drops.radii_px, strict=True):
        rel = np.hypot(x - cx, y - cy) / r
        m = rel < 1
        sx = np.clip(cx - REFRACTION_SCALE * (x[m] - cx), 0, w - 1)
        sy = np.clip(cy - REFRACTION_SCALE * (y[m] - cy), 0, h - 1)
        u = np.clip((rel[m] - RIM_START) / (1 - RIM_START), 0, 1)
        rim = 1 - RIM_DARKENING * u * u * (3 - 2 * u)
        for c in range(3):
            out[..., c][m] = map_coordinates(blurred[..., c], [sy, sx], order=1) * rim
    return out


def test_outside_every_drop_is_bit_for_bit_unchanged() -> None:
    drops = Raindrops.sample(SPEC, SHAPE, np.random.default_rng(1))
    radiance = noise_image()
    out = drops.apply(radiance)
    outside = ~inside_mask(drops)
    assert outside.any()
    assert (~outside).any()
    np.testing.assert_array_equal(out[outside], radiance[outside])
    assert not np.array_equal(out[~outside], radiance[~outside])


@pytest.mark.parametrize("count", [1, 12, 60])
def test_matches_the_direct_model(count: int) -> None:
    """Crop-wise blurring (shared or per drop) equals blurring the whole image."""
    spec = dataclasses.replace(SPEC, count=count)
    drops = Raindrops.sample(spec, SHAPE, np.random.default_rng(count))
    radiance = noise_image(count)
    np.testing.assert_allclose(drops.apply(radiance), reference_apply(drops, radiance), atol=2e-5)


def test_matches_the_direct_model_for_far_apart_drops() -> None:
    """Few small drops far apart are blurred box by box, one at the image border."""
    shape = (300, 400)
    drops = Raindrops(shape, [[40.0, 50.0], [350.0, 250.0], [2.0, 298.0]], [6.0, 5.0, 4.0], SPEC)
    radiance = noise_image(9, shape)
    np.testing.assert_allclose(drops.apply(radiance), reference_apply(drops, radiance), atol=2e-5)


def test_gradient_is_flipped_inside_a_drop() -> None:
    """On a vertical ramp (value = row) the drop shows the ramp reversed, steeper by the
    refraction scale, and flat across."""
    h, w = 200, 160
    ramp = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    radiance = np.repeat(ramp[..., None], 3, axis=2)
    spec = dataclasses.replace(SPEC, blur_px=2.0)
    c, r = (80.0, 100.0), 20.0
    drops = Raindrops((h, w), [c], [r], spec)
    out = drops.apply(radiance)[..., 1]
    y, x = np.mgrid[0:h, 0:w]
    core = np.hypot(x - c[0], y - c[1]) < RIM_START * r  # no rim darkening here
    slope_y, slope_x, _ = np.linalg.lstsq(
        np.column_stack((y[core], x[core], np.ones(core.sum()))), out[core], rcond=None
    )[0]
    assert slope_y == pytest.approx(-REFRACTION_SCALE, rel=1e-3)
    assert abs(slope_x) < 1e-3
    assert out[100, 80] == pytest.approx(100.0, abs=1e-3)


def test_blur_reduces_variance_inside() -> None:
    radiance = noise_image(3)
    drops = Raindrops.sample(
        dataclasses.replace(SPEC, blur_px=4.0), SHAPE, np.random.default_rng(2)
    )
    inside = inside_mask(drops)
    out = drops.apply(radiance)
    # White noise blurred by a Gaussian of σ px keeps 1/(4π σ²) of its variance.
    assert out[inside].var() < 0.05 * radiance[inside].var()


def test_rim_is_darker_on_a_flat_image() -> None:
    radiance = np.full((*SHAPE, 3), 0.5, np.float32)
    drops = Raindrops(SHAPE, [[80.0, 60.0]], [20.0], SPEC)
    out = drops.apply(radiance)
    assert out[60, 80, 0] == pytest.approx(0.5, rel=1e-6)
    rim = out[60, 80 + 19, 0]
    assert 0.5 * (1 - RIM_DARKENING) <= rim < 0.5 * 0.9


def test_drops_slide_down_by_speed_times_dt() -> None:
    drops = Raindrops.sample(SPEC, SHAPE, np.random.default_rng(0))
    # Keep every drop well inside so none reaches the bottom in this step.
    drops = Raindrops(SHAPE, drops.centers_px * [1, 0.5], drops.radii_px, SPEC)
    later = drops.advance(0.25, np.random.default_rng(9))
    np.testing.assert_allclose(later.centers_px[:, 0], drops.centers_px[:, 0])
    np.testing.assert_allclose(later.centers_px[:, 1], drops.centers_px[:, 1] + 40.0 * 0.25)
    np.testing.assert_array_equal(later.radii_px, drops.radii_px)
    assert later is not drops
    assert drops.centers_px[0, 1] != later.centers_px[0, 1]


def test_a_drop_leaving_the_bottom_comes_back_at_the_top() -> None:
    drops = Raindrops(SHAPE, [[50.0, 118.0], [20.0, 30.0]], [5.0, 6.0], SPEC)
    later = drops.advance(1.0, np.random.default_rng(3))  # 40 px down
    assert later.centers_px.shape == (2, 2)
    new_x, new_y = later.centers_px[0]
    assert new_y + later.radii_px[0] <= -0.5 + 1e-9  # just above the top edge
    assert -0.5 <= new_x < SHAPE[1] - 0.5
    np.testing.assert_allclose(later.centers_px[1], [20.0, 70.0])
    again = drops.advance(1.0, np.random.default_rng(3))
    np.testing.assert_array_equal(again.centers_px, later.centers_px)
    np.testing.assert_array_equal(again.radii_px, later.radii_px)


def test_same_seed_same_output_over_frames() -> None:
    radiance = noise_image(5)

    def run(seed: int) -> list[np.ndarray]:
        rng = np.random.default_rng(seed)
        drops = Raindrops.sample(dataclasses.replace(SPEC, speed_px_s=400.0), SHAPE, rng)
        frames = []
        for step in range(4):
            frames.append(drops.apply(radiance))
            drops = drops.advance(0.2, rng)
            assert drops.centers_px.shape == (SPEC.count, 2), f"step {step}"
        return frames

    for step, (a, b) in enumerate(zip(run(7), run(7), strict=True)):
        np.testing.assert_array_equal(a, b, err_msg=f"frame {step} differs between runs")
    assert not np.array_equal(run(7)[-1], run(8)[-1])


@settings(max_examples=20, deadline=None)
@given(
    count=st.integers(0, 30),
    radius=st.floats(1.0, 60.0),
    blur=st.floats(0.0, 8.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_energy_within_bounds(count: int, radius: float, blur: float, seed: int) -> None:
    spec = RainSpec(count=count, radius_px=radius, blur_px=blur)
    rng = np.random.default_rng(seed)
    drops = Raindrops.sample(spec, (40, 56), rng)
    radiance = rng.uniform(0.2, 4.0, (40, 56, 3)).astype(np.float32)
    out = drops.apply(radiance)
    assert out.dtype == np.float32
    assert out.shape == radiance.shape
    assert out.max() <= radiance.max()
    assert out.min() >= (1 - RIM_DARKENING) * radiance.min() - 1e-6


def test_infinite_light_gives_no_nan() -> None:
    radiance = noise_image(1)
    radiance[60, 80] = np.inf
    out = Raindrops(SHAPE, [[80.0, 60.0]], [15.0], SPEC).apply(radiance)
    assert not np.isnan(out).any()


def test_bad_inputs_name_the_argument() -> None:
    drops = Raindrops(SHAPE, [[10.0, 10.0]], [5.0], SPEC)
    with pytest.raises(ValueError, match="dt_s"):
        drops.advance(-1.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="radiance must have shape"):
        drops.apply(np.zeros((10, 10, 3)))
    bad = noise_image()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="radiance"):
        drops.apply(bad)
    with pytest.raises(ValueError, match="radii_px"):
        Raindrops(SHAPE, [[10.0, 10.0]], [0.0], SPEC)
