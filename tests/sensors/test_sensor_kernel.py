"""The compiled sensor pass against numpy's (sensors.noise + sensors.exposure) and against
the laws it draws from.

With an 8-bit ADC whose full well is 255 e⁻ and the linear tone curve, the delivered
value is round(electrons) clipped to [0, 255], so the image shows the charge itself.
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest
from scipy import stats

from scenes.imaging import NoiseSpec
from sensors.exposure import tone_map
from sensors.noise import POISSON_BELOW_E, digitize, expected_electrons, sample_electrons
from sensors.sensor_kernel import expose

EXPOSURE_S = 0.01
#: λ = 5 e⁻ per unit radiance at EXPOSURE_S; one DN per electron; no dark current.
UNIT = NoiseSpec(
    quantum_efficiency=0.5,
    photons_per_radiance_s=1000.0,
    full_well_e=255.0,
    read_noise_e=2.0,
    dark_current_e_s=0.0,
    bit_depth=8,
    shot_noise="fast",
)
SHAPE = (720, 1280, 3)  # one 1280 × 720 frame: 2.76 M samples


def flat(electrons: float, shape: tuple[int, ...] = SHAPE) -> np.ndarray:
    return np.full(shape, electrons / 5.0, dtype=np.float32)


def numpy_image(radiance: np.ndarray, spec: NoiseSpec, tone: str, rng: np.random.Generator):
    lam = expected_electrons(radiance, EXPOSURE_S, spec)
    dn = digitize(sample_electrons(lam, spec, rng), spec)
    return tone_map(dn, spec.bit_depth, tone), np.minimum(lam, np.float32(spec.full_well_e))


@pytest.mark.parametrize("tone", ["srgb", "linear"])
@pytest.mark.parametrize("bit_depth", [8, 12])
def test_without_noise_the_bytes_are_numpys(tone: str, bit_depth: int) -> None:
    spec = NoiseSpec(enabled=False, bit_depth=bit_depth)
    rng = np.random.default_rng(0)
    radiance = rng.exponential(0.3, (90, 160, 3)).astype(np.float32)
    radiance[0, :4, 0] = [np.inf, 0.0, 1e30, 1e-30]
    image, signal = expose(radiance, EXPOSURE_S, spec, tone, np.random.default_rng(1))
    ref_image, ref_signal = numpy_image(radiance, spec, tone, np.random.default_rng(1))
    assert image.dtype == np.uint8
    assert signal.dtype == np.float32
    np.testing.assert_array_equal(image, ref_image)
    np.testing.assert_array_equal(signal, ref_signal)


@pytest.mark.parametrize("mode", ["fast", "hybrid"])
@pytest.mark.parametrize("electrons", [60.0, 150.0])
def test_mean_and_variance_are_the_shot_and_read_noise_law(mode: str, electrons: float) -> None:
    spec = dataclasses.replace(UNIT, shot_noise=mode)
    image, signal = expose(flat(electrons), EXPOSURE_S, spec, "linear", np.random.default_rng(2))
    dn = image.astype(np.float64).ravel()
    n = dn.size
    var = electrons + spec.read_noise_e**2 + 1.0 / 12.0  # shot + read + rounding
    assert abs(dn.mean() - electrons) < 5.0 * np.sqrt(var / n)
    assert abs(dn.var() - var) < 5.0 * var * np.sqrt(2.0 / n)
    np.testing.assert_allclose(signal, np.float32(electrons), rtol=1e-6)


def test_normal_draws_are_independent_and_gaussian() -> None:
    """Neighbours share one 64-bit word (a Box-Muller pair): no correlation; tails as the
    normal law's."""
    spec = dataclasses.replace(UNIT, read_noise_e=0.0)
    electrons = 120.0
    image, _ = expose(flat(electrons), EXPOSURE_S, spec, "linear", np.random.default_rng(3))
    z = (image.astype(np.float64).ravel() - electrons) / np.sqrt(electrons)
    n = z.size
    for lag in (1, 2, 3, 1280 * 3):
        r = np.corrcoef(z[:-lag], z[lag:])[0, 1]
        assert abs(r) < 5.0 / np.sqrt(n), (lag, r)
    # tails against numpy's sampler of the same law (second implementation)
    ref, _ = numpy_image(flat(electrons), spec, "linear", np.random.default_rng(4))
    for sigmas in (2.0, 3.0, 4.0):
        limit = sigmas * np.sqrt(electrons)
        share = np.mean(np.abs(image.astype(np.float64) - electrons) > limit)
        share_ref = np.mean(np.abs(ref.astype(np.float64) - electrons) > limit)
        assert abs(share - share_ref) < 5.0 * np.sqrt(2.0 * share_ref / n) + 1e-6, sigmas


@pytest.mark.parametrize("electrons", [0.5, 3.0, 12.0])
def test_hybrid_draws_the_exact_poisson_law_in_the_dark(electrons: float) -> None:
    assert electrons < POISSON_BELOW_E
    spec = dataclasses.replace(UNIT, shot_noise="hybrid", read_noise_e=0.0)
    image, _ = expose(flat(electrons), EXPOSURE_S, spec, "linear", np.random.default_rng(4))
    counts = np.bincount(image.ravel(), minlength=256).astype(np.float64)
    n = counts.sum()
    k = np.arange(256)
    expected = n * stats.poisson.pmf(k, electrons)
    keep = expected > 20.0
    chi2 = np.sum((counts[keep] - expected[keep]) ** 2 / expected[keep])
    dof = int(keep.sum()) - 1
    assert chi2 < stats.chi2.ppf(0.999, dof), (chi2, dof)
    # the Gaussian approximation fails this at 0.5 e⁻ (it puts mass at -1 → 0)
    ref = sample_electrons(np.full(200_000, electrons, np.float32), spec, np.random.default_rng(5))
    assert abs(np.mean(image) - np.mean(ref)) < 5.0 * np.sqrt(electrons / 200_000)


def test_same_key_same_bytes_whatever_the_thread_count() -> None:
    spec = dataclasses.replace(UNIT, shot_noise="hybrid")
    radiance = np.random.default_rng(6).exponential(10.0, (120, 200, 3)).astype(np.float32)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one, _ = expose(radiance, EXPOSURE_S, spec, "srgb", np.random.default_rng(7))
        numba.set_num_threads(threads)
        many, _ = expose(radiance, EXPOSURE_S, spec, "srgb", np.random.default_rng(7))
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(one, many)
    other, _ = expose(radiance, EXPOSURE_S, spec, "srgb", np.random.default_rng(8))
    assert not np.array_equal(one, other)


@pytest.mark.parametrize("shot_noise", ["fast", "hybrid"])
def test_a_window_gets_the_whole_images_noise(shot_noise: str) -> None:
    """Pixels formed as a window (a strided view of the radiance, with its origin) are
    the whole image's bytes at the same key: the noise is a function of the element."""
    spec = dataclasses.replace(UNIT, shot_noise=shot_noise)
    radiance = np.random.default_rng(10).exponential(20.0, (90, 160, 3)).astype(np.float32)
    whole, whole_signal = expose(radiance, EXPOSURE_S, spec, "srgb", np.random.default_rng(11))
    for rows, cols in ((slice(7, 61), slice(33, 131)), (slice(0, 90), slice(159, 160))):
        part, signal = expose(
            radiance[rows, cols],
            EXPOSURE_S,
            spec,
            "srgb",
            np.random.default_rng(11),
            origin_px=(rows.start, cols.start),
            image_width_px=160,
        )
        np.testing.assert_array_equal(part, whole[rows, cols])
        np.testing.assert_array_equal(signal, whole_signal[rows, cols])
    with pytest.raises(ValueError, match="within an image 160 px wide"):
        expose(radiance[:, 100:], EXPOSURE_S, spec, "srgb", np.random.default_rng(11),
               origin_px=(0, 101), image_width_px=160)  # fmt: skip


def test_odd_sizes_and_full_well_clipping() -> None:
    spec = dataclasses.replace(UNIT, shot_noise="fast")
    radiance = np.zeros((3, 5, 3), np.float32)  # 45 values: the last pair is half used
    radiance[0] = np.inf
    image, signal = expose(radiance, EXPOSURE_S, spec, "linear", np.random.default_rng(9))
    assert image.shape == (3, 5, 3)
    assert np.all(image[0] == 255)
    assert np.all(signal[0] == np.float32(255.0))
    assert np.all(image[1:] <= 10)  # read noise only: 2 e⁻ σ, clipped at 0


def test_exact_poisson_is_not_compiled() -> None:
    with pytest.raises(ValueError, match="'fast' or 'hybrid'"):
        expose(flat(10.0, (4, 4, 3)), EXPOSURE_S, NoiseSpec(), "srgb", np.random.default_rng(0))
