"""Sensor noise after the EMVA 1288 linear camera model.

Per pixel and colour channel, for an exposure of t seconds:

- mean photons μp = L · photons_per_radiance_s · t (L: linear radiance, renderer units);
- electrons = Poisson(η μp) + Poisson(dark_current · t) + Normal(0, read_noise²); the two
  Poisson terms are drawn as one, Poisson(η μp + dark_current · t), which has the same
  distribution;
- clip to [0, full_well_e];
- digital number = round(K · electrons) clipped to [0, 2**bit_depth − 1], with the gain
  K = (2**bit_depth − 1) / full_well_e DN/e⁻, so that a full well is full scale (chosen:
  the reference simulator ``emva1288`` defaults to K = 0.1 DN/e⁻, which at 8 bits clips
  the ADC at 2,550 e⁻ long before its 15,000 e⁻ well fills).

The photon transfer curve that follows (EMVA 1288, Eq. 6 and 9) is what the tests fit:
σ_y² = K² (σ_read² + σ_dark²) + σ_q² + K (μ_y − μ_y.dark), σ_dark² = dark_current · t,
σ_q² = 1/12 DN². The signal-to-noise ratio falls as the light gets weaker — the
low-light behaviour the seed's Eq. 3.19 describes with a Gaussian whose spread grows in
the dark (that Gaussian is the special case of large signals).

``spec.shot_noise == "fast"`` replaces the Poisson draw by its Gaussian approximation,
electrons = λ + sqrt(λ + σ_read²) · N(0, 1) with λ = η μp + dark_current · t: the same mean
and variance, a different skew (1/sqrt(λ)) that matters only for a few electrons, far
below one digital number at the default gain (0.017 DN/e⁻), and draws its normals with
:func:`standard_normal_fast`.
"""

from __future__ import annotations

import math

import numpy as np

from scenes.imaging import NoiseSpec
from sensors.exposure import check_radiance


def gain_dn_per_e(spec: NoiseSpec) -> float:
    """System gain K, DN per electron: (2**bit_depth − 1) / full_well_e (module docstring)."""
    return (2.0 ** int(spec.bit_depth) - 1.0) / float(spec.full_well_e)


#: ``shot_noise: hybrid`` draws the exact Poisson law below this mean charge, e⁻ (chosen:
#: the Gaussian approximation's skewness 1/sqrt(λ) is 0.18 at 30 e⁻ and its total-variation
#: distance to the Poisson law falls below 2 % beyond it).
POISSON_BELOW_E = 30.0


def charge_ceiling_e(spec: NoiseSpec) -> float:
    """Largest expected charge kept, e⁻: far enough above the full well that no noise draw
    from it can fall back below the well (> 20 σ), yet finite for any radiance (chosen)."""
    return 2.0 * (spec.full_well_e + 10.0 * spec.read_noise_e) + 1000.0


def standard_normal_fast(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal draws by the Box-Muller transform of float32 uniforms, ``shape``
    float32: about twice as fast as numpy's ziggurat in float32 here. Exact in
    distribution up to float32 rounding; the tails end at sqrt(2 ln 2**24) = 5.77 σ."""
    n = math.prod(shape)
    half = (n + 1) // 2
    u = rng.random(2 * half, dtype=np.float32)
    radius, angle = u[:half], u[half:]
    np.negative(radius, out=radius)
    np.log1p(radius, out=radius)  # log(1 − u) with 1 − u in (0, 1]: finite
    radius *= np.float32(-2.0)
    np.sqrt(radius, out=radius)
    angle *= np.float32(2.0 * math.pi)
    out = np.empty(2 * half, dtype=np.float32)
    np.cos(angle, out=out[:half])
    np.sin(angle, out=out[half:])
    out[:half] *= radius
    out[half:] *= radius
    return out[:n].reshape(shape)


def check_exposure(exposure_s: float) -> float:
    t = float(exposure_s)
    if not (math.isfinite(t) and t > 0.0):
        raise ValueError(f"exposure_s must be a finite positive time in s, got {exposure_s!r}")
    return t


def expected_electrons(radiance: np.ndarray, exposure_s: float, spec: NoiseSpec) -> np.ndarray:
    """Mean collected charge λ = η · photons_per_radiance_s · L · t + dark_current · t, e⁻.

    ``radiance``: (...) float linear radiance, ≥ 0, +inf allowed. Returns the same shape,
    float32, not clipped at the full well (that happens in :func:`sample_electrons`) but
    capped at a finite ceiling well above it, so huge or infinite radiance stays finite.
    """
    arr = check_radiance(radiance)
    t = check_exposure(exposure_s)
    scale = np.float32(spec.quantum_efficiency * spec.photons_per_radiance_s * t)
    with np.errstate(over="ignore"):  # overflow to +inf is capped just below
        lam = arr * scale
        lam += np.float32(spec.dark_current_e_s * t)
    np.minimum(lam, np.float32(charge_ceiling_e(spec)), out=lam)
    return lam


def sample_electrons(
    expected_e: np.ndarray, spec: NoiseSpec, rng: np.random.Generator
) -> np.ndarray:
    """Noisy charge of one exposure, e⁻: shot and dark noise on ``expected_e`` plus read
    noise, clipped to [0, full_well_e].

    ``expected_e``: (...) float mean charge λ ≥ 0 from :func:`expected_electrons`. Returns
    the same shape, float32. With ``spec.enabled`` False, the noiseless λ clipped to the
    well (no draw from ``rng``).
    """
    lam = np.asarray(expected_e, dtype=np.float32)
    full_well = np.float32(spec.full_well_e)
    ceiling = np.float32(charge_ceiling_e(spec))
    if lam.size:
        lowest = float(lam.min())
        if not lowest >= 0.0:
            raise ValueError(f"expected_e must be >= 0 and not NaN, got minimum {lowest!r}")
    if not spec.enabled:
        return np.minimum(lam, full_well)
    if lam.size and float(lam.max()) > ceiling:
        lam = np.minimum(lam, ceiling)
    read_var = np.float32(spec.read_noise_e**2)
    if spec.shot_noise == "poisson":
        electrons = rng.poisson(lam).astype(np.float32)
        if spec.read_noise_e > 0.0:
            electrons += np.float32(spec.read_noise_e) * rng.standard_normal(
                lam.shape, dtype=np.float32
            )
    elif spec.shot_noise in ("fast", "hybrid"):
        electrons = standard_normal_fast(rng, lam.shape)
        sd = lam + read_var
        np.sqrt(sd, out=sd)
        electrons *= sd
        electrons += lam
        if spec.shot_noise == "hybrid":
            dark = lam < np.float32(POISSON_BELOW_E)
            if dark.any():
                exact = rng.poisson(lam[dark]).astype(np.float32)
                if spec.read_noise_e > 0.0:
                    exact += np.float32(spec.read_noise_e) * rng.standard_normal(
                        exact.shape, dtype=np.float32
                    )
                electrons[dark] = exact
    else:
        raise ValueError(
            f"spec.shot_noise must be 'poisson', 'fast' or 'hybrid', got {spec.shot_noise!r}"
        )
    # maximum/minimum rather than clip: the same result, several times faster in numpy.
    np.maximum(electrons, 0.0, out=electrons)
    np.minimum(electrons, full_well, out=electrons)
    return electrons


def digitize(electrons: np.ndarray, spec: NoiseSpec) -> np.ndarray:
    """Raw digital numbers: round(K · electrons) clipped to [0, 2**bit_depth − 1].

    ``electrons``: (...) float charge, e⁻. Returns the same shape, uint8 for bit depths up
    to 8, uint16 above.
    """
    full_scale = 2 ** int(spec.bit_depth) - 1
    dn = np.asarray(electrons, dtype=np.float32) * np.float32(gain_dn_per_e(spec))
    np.rint(dn, out=dn)
    np.maximum(dn, 0.0, out=dn)
    np.minimum(dn, np.float32(full_scale), out=dn)
    return dn.astype(np.uint8 if spec.bit_depth <= 8 else np.uint16)


def sensor_dn(
    radiance: np.ndarray, exposure_s: float, spec: NoiseSpec, rng: np.random.Generator
) -> np.ndarray:
    """The EMVA 1288 camera end to end: linear radiance → raw digital numbers.

    ``radiance``: (...) float linear radiance ≥ 0 (+inf saturates; NaN raises). Returns
    the same shape, uint8 (bit_depth ≤ 8) or uint16, linear in the collected charge.
    """
    return digitize(
        sample_electrons(expected_electrons(radiance, exposure_s, spec), spec, rng), spec
    )
