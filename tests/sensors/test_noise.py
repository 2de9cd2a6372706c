"""EMVA 1288 sensor noise against its own photon transfer curve (STYLE item 11).

Flat fields at several light levels give mean and variance per level; EMVA 1288 (Eq. 6
and 9) predicts σ_y² = K² (σ_read² + σ_dark²) + σ_q² + K (μ_y − μ_y.dark) with
σ_q² = 1/12 DN². Pixels are independent and the model has no fixed-pattern noise, so the
pixels of one large flat frame are as good as many frames.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from scenes.imaging import NoiseSpec
from sensors.noise import (
    digitize,
    expected_electrons,
    gain_dn_per_e,
    sample_electrons,
    sensor_dn,
    standard_normal_fast,
)

#: Quantisation noise of a uniform rounding, DN² (EMVA 1288, σ_q² = 1/12).
QUANT_VAR_DN2 = 1.0 / 12.0

#: A 12-bit sensor with read and dark noise large enough to measure in the intercept.
NOISY_12BIT = NoiseSpec(bit_depth=12, read_noise_e=20.0, dark_current_e_s=2.0e4)
NOISY_EXPOSURE_S = 0.01

SHOT_NOISE_MODES = ["fast", "hybrid", "poisson"]


def radiance_for_electrons(spec: NoiseSpec, electrons: float, exposure_s: float) -> float:
    """Flat radiance giving ``electrons`` photo-electrons in ``exposure_s``."""
    return electrons / (spec.quantum_efficiency * spec.photons_per_radiance_s * exposure_s)


def photon_transfer(
    spec: NoiseSpec, exposure_s: float, fractions: np.ndarray, seed: int
) -> tuple[float, np.ndarray, np.ndarray]:
    """Dark offset (DN) and the mean and variance (DN, DN²) of flat fields filling the
    given fractions of the well."""
    rng = np.random.default_rng(seed)
    dark = sensor_dn(np.zeros((64, 64, 3), np.float32), exposure_s, spec, rng).astype(float)
    means, variances = [], []
    for frac in fractions:
        level = radiance_for_electrons(spec, frac * spec.full_well_e, exposure_s)
        flat = np.full((16, 64, 64, 3), level, dtype=np.float32)
        dn = sensor_dn(flat, exposure_s, spec, rng).astype(np.float64)
        means.append(dn.mean())
        variances.append(dn.var())
    return float(dark.mean()), np.array(means), np.array(variances)


@pytest.mark.parametrize("mode", SHOT_NOISE_MODES)
def test_photon_transfer_curve_12bit(mode: str) -> None:
    spec = dataclasses.replace(NOISY_12BIT, shot_noise=mode)
    t = NOISY_EXPOSURE_S
    k = gain_dn_per_e(spec)
    dark_e = spec.dark_current_e_s * t
    offset, mean, var = photon_transfer(spec, t, np.linspace(0.02, 0.9, 12), seed=7)
    assert offset == pytest.approx(k * dark_e, rel=0.01)
    slope, intercept = np.polyfit(mean - offset, var, 1)
    intercept_model = k**2 * (spec.read_noise_e**2 + dark_e) + QUANT_VAR_DN2
    assert slope == pytest.approx(k, rel=0.01), f"PTC slope {slope} vs K = {k}"
    assert intercept == pytest.approx(intercept_model, rel=0.05)
    model = intercept_model + k * (mean - offset)
    np.testing.assert_allclose(var, model, rtol=0.02, err_msg=f"mode {mode}")


@pytest.mark.parametrize("mode", SHOT_NOISE_MODES)
def test_photon_transfer_curve_default_8bit(mode: str) -> None:
    """Defaults with an 8-bit ADC (emva1288's): K = 255/15000 DN/e⁻. Levels are kept where
    σ ≥ 0.7 DN, above which the 1/12 DN² quantisation model holds."""
    spec = dataclasses.replace(NoiseSpec(), shot_noise=mode, bit_depth=8)
    t = 0.004
    k = gain_dn_per_e(spec)
    assert k == pytest.approx(255.0 / 15000.0)
    offset, mean, var = photon_transfer(spec, t, np.linspace(0.12, 0.9, 10), seed=3)
    assert offset == 0.0  # 0.2 e⁻ of dark charge rounds to 0 DN
    slope, _ = np.polyfit(mean - offset, var, 1)
    assert slope == pytest.approx(k, rel=0.02)
    np.testing.assert_allclose(var, QUANT_VAR_DN2 + k * (mean - offset), rtol=0.03)


def test_snr_falls_at_low_light() -> None:
    """Eq. 3.19: the weaker the light, the larger the spread relative to the signal; the
    measured SNR follows μ_e / sqrt(μ_e + σ_read² + σ_dark²)."""
    spec, t = NOISY_12BIT, NOISY_EXPOSURE_S
    dark_e = spec.dark_current_e_s * t
    fractions = np.array([0.5, 0.1, 0.02, 0.005, 0.001])
    offset, mean, var = photon_transfer(spec, t, fractions, seed=11)
    snr = (mean - offset) / np.sqrt(var - QUANT_VAR_DN2)
    assert np.all(np.diff(snr) < 0), snr
    electrons = fractions * spec.full_well_e
    snr_model = electrons / np.sqrt(electrons + spec.read_noise_e**2 + dark_e)
    np.testing.assert_allclose(snr, snr_model, rtol=0.05)
    assert np.all(np.diff(np.sqrt(var) / (mean - offset)) > 0)


def test_saturation_is_full_scale_with_zero_variance() -> None:
    for spec in (NoiseSpec(), NOISY_12BIT):
        full = 2**spec.bit_depth - 1
        for radiance in (radiance_for_electrons(spec, 3 * spec.full_well_e, 0.01), 1e30, np.inf):
            dn = sensor_dn(np.full((32, 32, 3), radiance, np.float32), 0.01, spec, _rng(0))
            assert dn.dtype == (np.uint8 if spec.bit_depth <= 8 else np.uint16)
            assert np.all(dn == full), f"radiance {radiance}, bits {spec.bit_depth}"


def test_zero_light_gives_dark_and_read_noise_only() -> None:
    """Radiance 0: charge has mean dark_current · t and variance σ_read² + dark_current · t."""
    for mode in SHOT_NOISE_MODES:
        spec = dataclasses.replace(NOISY_12BIT, shot_noise=mode)
        t = NOISY_EXPOSURE_S
        lam = expected_electrons(np.zeros((128, 128, 3), np.float32), t, spec)
        dark_e = spec.dark_current_e_s * t
        np.testing.assert_allclose(lam, dark_e, rtol=1e-6)
        e = sample_electrons(lam, spec, _rng(5)).astype(np.float64)
        assert e.mean() == pytest.approx(dark_e, rel=0.005)
        assert e.var() == pytest.approx(spec.read_noise_e**2 + dark_e, rel=0.03)
    # Defaults with an 8-bit ADC: a fraction of an electron of dark charge, well below 1 DN.
    eight_bit = dataclasses.replace(NoiseSpec(), bit_depth=8)
    dn = sensor_dn(np.zeros((64, 64, 3), np.float32), 0.03, eight_bit, _rng(1))
    assert dn.max() <= 1
    assert np.isfinite(dn.astype(float)).all()


def test_no_noise_is_the_quantised_mean() -> None:
    spec = dataclasses.replace(NOISY_12BIT, enabled=False)
    radiance = np.linspace(0, 0.02, 4096, dtype=np.float32).reshape(64, 64)
    lam = expected_electrons(radiance, 0.01, spec)
    e = sample_electrons(lam, spec, _rng(0))
    np.testing.assert_array_equal(e, np.minimum(lam, spec.full_well_e))
    dn = digitize(e, spec)
    expected = np.clip(np.rint(gain_dn_per_e(spec) * e.astype(np.float64)), 0, 4095)
    np.testing.assert_array_equal(dn, expected.astype(np.uint16))


def test_same_seed_same_output_and_seeds_differ() -> None:
    radiance = np.random.default_rng(0).uniform(0, 2, (40, 50, 3)).astype(np.float32)
    for mode in SHOT_NOISE_MODES:
        spec = dataclasses.replace(NoiseSpec(), shot_noise=mode)
        a = sensor_dn(radiance, 0.004, spec, _rng(42))
        b = sensor_dn(radiance, 0.004, spec, _rng(42))
        c = sensor_dn(radiance, 0.004, spec, _rng(43))
        np.testing.assert_array_equal(a, b, err_msg=f"mode {mode}: same seed differs")
        assert not np.array_equal(a, c), f"mode {mode}: different seeds agree"


def test_fast_and_poisson_agree_in_mean_and_variance() -> None:
    for electrons in (3.0, 30.0, 3000.0):
        lam = np.full((200_000,), electrons, np.float32)
        draws = {
            mode: sample_electrons(
                lam, dataclasses.replace(NoiseSpec(), shot_noise=mode), _rng(9)
            ).astype(np.float64)
            for mode in SHOT_NOISE_MODES
        }
        for mode, e in draws.items():
            # Read noise 3.16 e⁻ around a few electrons is clipped at 0: compare the two
            # modes with each other, and with the model where the clip cannot bite.
            if electrons > 20:
                assert e.mean() == pytest.approx(electrons, rel=0.003), mode
                assert e.var() == pytest.approx(electrons + 10.0, rel=0.02), mode
        assert draws["fast"].mean() == pytest.approx(draws["poisson"].mean(), rel=0.03)
        assert draws["fast"].var() == pytest.approx(draws["poisson"].var(), rel=0.05)


def test_standard_normal_fast_is_standard_normal() -> None:
    z = standard_normal_fast(_rng(2), (301, 333)).astype(np.float64)
    assert z.shape == (301, 333)
    assert abs(z.mean()) < 5 / np.sqrt(z.size)
    assert z.var() == pytest.approx(1.0, abs=5 * np.sqrt(2 / z.size))
    assert stats.kstest(z.ravel(), "norm").pvalue > 1e-3
    np.testing.assert_array_equal(standard_normal_fast(_rng(2), (301, 333)), z)


def test_bad_inputs_name_the_argument() -> None:
    spec = NoiseSpec()
    bad = np.zeros((4, 4, 3), np.float32)
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="radiance"):
        sensor_dn(bad, 0.004, spec, _rng(0))
    with pytest.raises(ValueError, match="radiance"):
        sensor_dn(-np.ones((4, 4, 3), np.float32), 0.004, spec, _rng(0))
    for t in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="exposure_s"):
            expected_electrons(np.zeros((2, 2, 3)), t, spec)
    with pytest.raises(ValueError, match="expected_e"):
        sample_electrons(np.full(3, np.nan), spec, _rng(0))
    with pytest.raises(ValueError, match="shot_noise"):
        sample_electrons(np.ones(3), dataclasses.replace(spec, shot_noise="gauss"), _rng(0))  # type: ignore[arg-type]


@settings(max_examples=40, deadline=None)
@given(
    log_radiance=st.floats(-12, 35),
    exposure_s=st.floats(1e-6, 1.0),
    bit_depth=st.integers(1, 16),
    full_well=st.floats(10.0, 1e7),
    read_noise=st.floats(0.0, 1000.0),
    mode=st.sampled_from(SHOT_NOISE_MODES),
)
def test_output_in_range_for_any_light(
    log_radiance: float,
    exposure_s: float,
    bit_depth: int,
    full_well: float,
    read_noise: float,
    mode: str,
) -> None:
    """Zero, tiny and astronomically bright light: finite charge in [0, full well] and
    digital numbers in [0, 2**bits − 1]."""
    spec = NoiseSpec(
        bit_depth=bit_depth, full_well_e=full_well, read_noise_e=read_noise, shot_noise=mode
    )
    radiance = np.array([0.0, 10.0**log_radiance, np.finfo(np.float32).max], np.float32)
    lam = expected_electrons(np.broadcast_to(radiance, (8, 3)), exposure_s, spec)
    e = sample_electrons(lam, spec, _rng(0))
    assert np.all(np.isfinite(e))
    assert e.min() >= 0.0
    assert e.max() <= np.float32(full_well)
    dn = digitize(e, spec)
    assert dn.dtype == (np.uint8 if bit_depth <= 8 else np.uint16)
    assert int(dn.max()) <= 2**bit_depth - 1
    assert np.all(dn[:, 2] == 2**bit_depth - 1)  # float32 max saturates


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_hybrid_is_the_exact_poisson_law_in_the_dark_and_gaussian_in_the_light() -> None:
    """Without read noise: at λ = 3 e⁻ (below the hybrid threshold) the draws are integers
    whose frequencies match the Poisson law; at λ = 400 e⁻ they are the fast draws."""
    from sensors.noise import POISSON_BELOW_E

    spec = dataclasses.replace(NoiseSpec(), shot_noise="hybrid", read_noise_e=0.0)
    dark = sample_electrons(np.full((400, 500), 3.0, np.float32), spec, _rng(4))
    assert np.array_equal(dark, np.round(dark))
    k = np.arange(12)
    observed = np.array([np.count_nonzero(dark == v) for v in k])
    expected = stats.poisson.pmf(k, 3.0) * dark.size
    chi2 = float(np.sum((observed - expected) ** 2 / expected))
    assert chi2 < stats.chi2.ppf(0.999, len(k) - 1)
    assert POISSON_BELOW_E < 400.0
    bright = np.full((64, 64), 400.0, np.float32)
    fast = dataclasses.replace(spec, shot_noise="fast")
    assert np.array_equal(
        sample_electrons(bright, spec, _rng(5)), sample_electrons(bright, fast, _rng(5))
    )
