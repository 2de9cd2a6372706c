"""Dust on the lens: the three particle-size regimes of seed section 3.3.2 against the
closed-form convolution of two disks, plus energy bounds and determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenes.imaging import LensDustSpec
from sensors.lens_dust import LensDust, disk_kernel, px_per_mm

#: Aperture radius of the single-particle tests, px.
APERTURE_PX = 20.0


def disk_overlap_area(r1: float, r2: float, d: np.ndarray) -> np.ndarray:
    """Area common to two disks of radii r1 and r2 whose centres are d apart."""
    d = np.asarray(d, dtype=np.float64)
    out = np.zeros_like(d)
    inner = d <= abs(r1 - r2)
    out[inner] = math.pi * min(r1, r2) ** 2
    part = (d > abs(r1 - r2)) & (d < r1 + r2)
    dp = d[part]
    c1 = np.clip((dp**2 + r1**2 - r2**2) / (2 * dp * r1), -1, 1)
    c2 = np.clip((dp**2 + r2**2 - r1**2) / (2 * dp * r2), -1, 1)
    kite = (-dp + r1 + r2) * (dp + r1 - r2) * (dp - r1 + r2) * (dp + r1 + r2)
    out[part] = r1**2 * np.arccos(c1) + r2**2 * np.arccos(c2) - 0.5 * np.sqrt(kite)
    return out


def single_particle(radius_px: float, opacity: float) -> tuple[np.ndarray, np.ndarray]:
    """Attenuation of one particle at the centre of a square image, and each pixel's
    distance from it, px."""
    n = int(2 * (radius_px + APERTURE_PX)) + 21
    c = n // 2
    dust = LensDust((n, n), [[c, c]], [radius_px], [opacity], APERTURE_PX)
    y, x = np.mgrid[0:n, 0:n]
    return dust.attenuation().astype(np.float64), np.hypot(x - c, y - c)


def analytic(radius_px: float, opacity: float, rho: np.ndarray) -> np.ndarray:
    """α · |particle ∩ aperture disk| / |aperture disk|."""
    return opacity * disk_overlap_area(radius_px, APERTURE_PX, rho) / (math.pi * APERTURE_PX**2)


def top_radius(att: np.ndarray, rho: np.ndarray, share: float) -> float:
    """Largest distance at which the attenuation is still ≥ share of its peak."""
    return float(rho[att >= share * att.max()].max())


def test_large_particle_occludes_fully_with_a_soft_edge() -> None:
    """R = 4a: A = α out to R − a, then a soft edge down to 0 at R + a."""
    r = 4 * APERTURE_PX
    for opacity in (1.0, 0.6):
        att, rho = single_particle(r, opacity)
        np.testing.assert_allclose(att, analytic(r, opacity, rho), atol=2e-3)
        assert att[rho == 0][0] == pytest.approx(opacity, abs=1e-6)
        assert top_radius(att, rho, 0.999) == pytest.approx(r - APERTURE_PX, abs=1.5)
        assert float(rho[att > 1e-3].max()) == pytest.approx(r + APERTURE_PX, abs=1.5)


def test_medium_particle_peaks_below_full_occlusion() -> None:
    """R = 0.75 a: the peak α (R/a)² < α sits at the centre, on a top only a − R wide,
    falling monotonically over 2R."""
    r, opacity = 0.75 * APERTURE_PX, 1.0
    att, rho = single_particle(r, opacity)
    np.testing.assert_allclose(att, analytic(r, opacity, rho), atol=2e-3)
    peak = att[rho == 0][0]
    assert peak == pytest.approx(opacity * (r / APERTURE_PX) ** 2, rel=0.01)
    assert peak < 0.6 * opacity
    assert att.max() == peak
    row = att[rho.shape[0] // 2, rho.shape[0] // 2 :]
    assert np.all(np.diff(row) <= 1e-6), "profile must fall from the centre outward"
    footprint = r + APERTURE_PX
    assert top_radius(att, rho, 0.99) / footprint < 0.2


def test_small_particle_makes_a_low_plateau() -> None:
    """R = a/10: a plateau α (R/a)² out to a − R, then a short edge (2R)."""
    r, opacity = 0.1 * APERTURE_PX, 0.8
    att, rho = single_particle(r, opacity)
    plateau = opacity * (r / APERTURE_PX) ** 2
    np.testing.assert_allclose(att, analytic(r, opacity, rho), atol=0.06 * plateau)
    inner = rho <= APERTURE_PX - r - 1
    np.testing.assert_allclose(att[inner], plateau, rtol=0.06)
    assert top_radius(att, rho, 0.9) / (r + APERTURE_PX) > 0.75
    assert np.all(att[rho >= r + APERTURE_PX + 1.5] == 0.0)


def test_total_blocked_light_is_particle_area_times_opacity() -> None:
    """The aperture kernel is normalised: each particle removes α π R² pixel-units of light
    in total, wherever it lies in the image."""
    for r in (0.3, 0.7, 3.0, 9.0):
        n = 161
        dust = LensDust((n, n), [[80.3, 79.6]], [r], [0.5], 12.0)
        ramp_area = math.pi * (r**2 + (1 / 12 if r >= 1 else 0.0))
        assert float(dust.attenuation().sum()) == pytest.approx(0.5 * ramp_area, rel=0.02)


def test_particle_just_outside_the_image_still_shades_its_edge() -> None:
    dust = LensDust((50, 60), [[-8.0, 25.0]], [4.0], [1.0], 10.0)
    att = dust.attenuation()
    assert att[:, 0].max() > 0.01
    assert att[:, -1].max() == 0.0


def test_overlapping_particles_compound_their_transmission() -> None:
    """Two stacked half-opaque particles transmit 1/4, not 0."""
    dust = LensDust((81, 81), [[40, 40], [40, 40]], [30.0, 30.0], [0.5, 0.5], 2.0)
    assert dust.attenuation()[40, 40] == pytest.approx(0.75, abs=1e-5)


def test_more_dust_is_darker_and_matches_the_coverage_statistics() -> None:
    """Fig. 3.30b vs d: 4× the particles blocks more light. For N particles of radius R
    spread over the lens disk, the mean transmission is exp(−N α π R² / lens area)."""
    shape = (180, 320)
    means = []
    for count in (2_000, 8_000):
        spec = LensDustSpec(count=count, size_mm=0.15, size_spread=0.0, opacity=0.5)
        dust = LensDust.sample(spec, shape, np.random.default_rng(count))
        scale = px_per_mm(shape, spec.lens_diameter_mm)
        r_px = 0.5 * spec.size_mm * scale
        lens_area = math.pi * (0.5 * math.hypot(*shape)) ** 2
        expected = 1 - math.exp(-count * 0.5 * math.pi * (r_px**2 + 1 / 12) / lens_area)
        mean = float(dust.attenuation().mean())
        assert mean == pytest.approx(expected, rel=0.08), count
        means.append(mean)
    assert means[1] > means[0]


def test_sample_maps_the_lens_to_the_image_diagonal() -> None:
    spec = LensDustSpec(count=5000, size_mm=0.05, size_spread=0.3, lens_diameter_mm=8.0)
    shape = (720, 1280)
    dust = LensDust.sample(spec, shape, np.random.default_rng(0))
    scale = math.hypot(720, 1280) / 8.0
    assert dust.centers_px.shape == (5000, 2)
    assert np.median(dust.radii_px) == pytest.approx(0.5 * 0.05 * scale, rel=0.03)
    assert dust.aperture_radius_px == pytest.approx(0.5 * spec.aperture_mm * scale)
    centre = np.array([639.5, 359.5])
    assert np.hypot(*(dust.centers_px - centre).T).max() <= 0.5 * math.hypot(720, 1280)
    np.testing.assert_array_equal(dust.opacity, spec.opacity)


def test_same_seed_same_dust() -> None:
    spec = LensDustSpec(count=300, size_mm=0.3, aperture_mm=0.5)
    a = LensDust.sample(spec, (90, 120), np.random.default_rng(4))
    b = LensDust.sample(spec, (90, 120), np.random.default_rng(4))
    c = LensDust.sample(spec, (90, 120), np.random.default_rng(5))
    np.testing.assert_array_equal(a.attenuation(), b.attenuation())
    assert not np.array_equal(a.attenuation(), c.attenuation())


def test_no_dust_changes_nothing() -> None:
    dust = LensDust.sample(LensDustSpec(count=0), (20, 30), np.random.default_rng(0))
    radiance = np.random.default_rng(1).uniform(0, 3, (20, 30, 3)).astype(np.float32)
    np.testing.assert_array_equal(dust.apply(radiance, 5.0), radiance)


def test_scattering_brightens_dust_under_direct_sun() -> None:
    dust = LensDust((60, 60), [[30, 30]], [12.0], [1.0], 6.0, scatter=0.2)
    radiance = np.full((60, 60, 3), 0.1, np.float32)
    att = dust.attenuation()[..., None]
    sun = np.array([1.0, 0.9, 0.7], np.float32)
    lit = dust.apply(radiance, sun)
    np.testing.assert_allclose(lit, radiance * (1 - att) + 0.2 * att * sun, rtol=1e-6)
    assert lit[30, 30, 0] == pytest.approx(0.2, rel=1e-5)  # the dust itself glows
    assert lit[30, 30, 0] > radiance[30, 30, 0]


@settings(max_examples=25, deadline=None)
@given(
    count=st.integers(0, 400),
    size_mm=st.floats(0.005, 3.0),
    spread=st.floats(0.0, 1.5),
    opacity=st.floats(0.0, 1.0),
    aperture_mm=st.floats(0.01, 3.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_energy_bounds(
    count: int, size_mm: float, spread: float, opacity: float, aperture_mm: float, seed: int
) -> None:
    """A ∈ [0, 1]; without sun the dust only darkens and never goes below 0."""
    spec = LensDustSpec(
        count=count, size_mm=size_mm, size_spread=spread, opacity=opacity, aperture_mm=aperture_mm
    )
    rng = np.random.default_rng(seed)
    dust = LensDust.sample(spec, (48, 64), rng)
    att = dust.attenuation()
    assert att.dtype == np.float32
    assert att.shape == (48, 64)
    assert att.min() >= 0.0
    assert att.max() <= 1.0
    radiance = rng.uniform(0, 10, (48, 64, 3)).astype(np.float32)
    radiance[0, 0] = np.inf
    out = dust.apply(radiance)
    assert not np.isnan(out).any()
    assert np.all(out <= radiance)
    assert np.all(out >= 0.0)


def test_disk_kernel() -> None:
    for r in (0.0, 0.3, 2.5, 17.0):
        k = disk_kernel(r)
        assert k.sum() == pytest.approx(1.0)
        assert k.shape[0] % 2 == 1
        assert np.array_equal(k, k.T)
        assert np.array_equal(k, k[::-1])
    assert disk_kernel(0.2).shape == (3, 3)
    assert disk_kernel(0.2)[1, 1] == 1.0


def test_bad_inputs_name_the_argument() -> None:
    dust = LensDust((10, 10), [[5, 5]], [2.0], [0.5], 3.0)
    bad = np.zeros((10, 10, 3), np.float32)
    bad[2, 2, 2] = np.nan
    with pytest.raises(ValueError, match="radiance"):
        dust.apply(bad)
    with pytest.raises(ValueError, match="radiance must have shape"):
        dust.apply(np.zeros((10, 11, 3)))
    with pytest.raises(ValueError, match="sun_radiance_in_view"):
        dust.apply(np.zeros((10, 10, 3)), -1.0)
    with pytest.raises(ValueError, match="opacity"):
        LensDust((10, 10), [[5, 5]], [2.0], [1.5], 3.0)
    with pytest.raises(ValueError, match="radii_px"):
        LensDust((10, 10), [[5, 5]], [2.0, 3.0], [0.5], 3.0)
    with pytest.raises(ValueError, match="aperture_radius_px"):
        LensDust((10, 10), [[5, 5]], [2.0], [0.5], -3.0)
