"""The sensor of :mod:`sensors.noise` and the tone curve of :mod:`sensors.exposure` as one
compiled pass over the image: linear radiance → expected charge → noisy charge → raw
digital number → 8-bit value, without an image-sized temporary per step, on every core.

Used by :func:`sensors.imaging.form_image` for ``shot_noise`` ``"fast"`` and ``"hybrid"``
and for a disabled noise model; ``"poisson"`` keeps numpy's exact sampler. The laws are
those of :func:`sensors.noise.sample_electrons` (the tests compare the two):

- ``"fast"``: λ + sqrt(λ + σ_read²) · N(0, 1);
- ``"hybrid"``: the same where λ ≥ :data:`sensors.noise.POISSON_BELOW_E`, and below it
  Poisson(λ) by inversion of its distribution function plus σ_read · N(0, 1).

Random numbers are counter-based: element i's draws are the SplitMix64 outputs of the
frame key at counter i (Steele, Lea and Flood 2014, the generator numpy's ``SeedSequence``
companions use for seeding), so the result depends on the key and the pixel only — not on
how the image is split between threads. Two N(0, 1) come from one 64-bit output by the
Box-Muller transform of 24 bits of each of its halves, in float32 (tails end at
sqrt(2 ln 2²⁴) = 5.77 σ, as :func:`sensors.noise.standard_normal_fast`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from scenes.imaging import NoiseSpec
from sensors.exposure import tone_lut
from sensors.noise import POISSON_BELOW_E, charge_ceiling_e, check_exposure, gain_dn_per_e

#: SplitMix64's increment and output mix (Steele, Lea and Flood 2014).
_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)
_S40, _S8, _S11, _LOW24 = np.uint64(40), np.uint64(8), np.uint64(11), np.uint64(0xFFFFFF)
#: Noise modes of :func:`form_raw_image`.
MODE_NONE, MODE_GAUSSIAN, MODE_HYBRID = 0, 1, 2


@numba.njit(cache=True, inline="always")
def _splitmix64(key: np.uint64, counter: np.uint64) -> np.uint64:
    z = key + (counter + np.uint64(1)) * _GAMMA
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@numba.njit(cache=True, inline="always")
def _unit_pair(bits: np.uint64) -> tuple[np.float32, np.float32]:
    """Two float32 uniforms in (0, 1) from the top 24 bits of each half of a 64-bit word
    (24 bits: exact in float32)."""
    scale = np.float32(1.0 / 16777216.0)
    half = np.float32(0.5)
    hi = np.float32(bits >> _S40) + half
    lo = np.float32((bits >> _S8) & _LOW24) + half
    return hi * scale, lo * scale


@numba.njit(cache=True, inline="always")
def _normal_pair(bits: np.uint64) -> tuple[float, float]:
    u1, u2 = _unit_pair(bits)
    r = math.sqrt(np.float32(-2.0) * math.log(u1))
    a = np.float32(2.0 * math.pi) * u2
    return r * math.cos(a), r * math.sin(a)


@numba.njit(cache=True, inline="always")
def _poisson(lam: float, u: float) -> float:
    """Poisson(lam) by inversion of the distribution function at the uniform ``u``
    (lam small: the search takes about lam steps)."""
    p = math.exp(-lam)
    cdf = p
    k = 0
    limit = 10.0 * lam + 50.0
    while u > cdf and k < limit:
        k += 1
        p *= lam / k
        cdf += p
    return float(k)


@numba.njit(cache=True, inline="always")
def _charge(
    lam: float,
    z: float,
    i: int,
    key2: np.uint64,
    read_sd: float,
    mode: int,
    poisson_below: float,
) -> float:
    if mode == MODE_NONE:
        return lam
    if mode == MODE_HYBRID and lam < poisson_below:
        bits = _splitmix64(key2, np.uint64(i))
        u = (float(bits >> _S11) + 0.5) * (1.0 / 9007199254740992.0)  # 53 bits
        return _poisson(lam, u) + read_sd * z
    return lam + math.sqrt(lam + read_sd * read_sd) * z


@numba.njit(cache=True, parallel=True, nogil=True)
def form_raw_image(
    radiance: np.ndarray,
    scale: np.float32,
    dark_e: np.float32,
    ceiling_e: np.float32,
    full_well_e: np.float32,
    read_sd: float,
    gain: np.float32,
    full_scale: np.float32,
    lut: np.ndarray,
    mode: int,
    poisson_below: float,
    key: np.uint64,
    key2: np.uint64,
) -> tuple[np.ndarray, np.ndarray]:
    """The delivered image and the noiseless signal of one exposure.

    radiance: (H, W, 3) float32 linear radiance, >= 0 (+inf allowed); the charge scalars
    are np.float32 (the arithmetic of :mod:`sensors.noise`). scale: e⁻ per unit
    radiance (η · photons_per_radiance_s · t); dark_e: dark charge (dark_current · t);
    ceiling_e: cap of the expected charge; full_well_e; read_sd: σ_read, e⁻; gain: DN/e⁻;
    full_scale: 2**bit_depth − 1; lut: (2**bit_depth,) uint8 tone table; mode:
    :data:`MODE_NONE`, :data:`MODE_GAUSSIAN` or :data:`MODE_HYBRID`; poisson_below: e⁻;
    key, key2: the frame's two 64-bit keys (normals, Poisson uniforms).

    Returns ((H, W, 3) uint8 image, (H, W, 3) float32 noiseless charge clipped to the
    well, e⁻).
    """
    h, w, c = radiance.shape
    flat = radiance.reshape(h * w * c)
    n = flat.size
    image = np.empty(n, dtype=np.uint8)
    signal = np.empty(n, dtype=np.float32)
    pairs = (n + 1) // 2
    zero = np.float32(0.0)
    for p in numba.prange(pairs):
        z0 = z1 = 0.0
        if mode != MODE_NONE:
            z0, z1 = _normal_pair(_splitmix64(key, np.uint64(p)))
        for k in range(2):
            i = 2 * p + k
            if i >= n:
                break
            # float32 as in sensors.noise, so that without noise the bytes are the same
            lam = min(flat[i] * scale + dark_e, ceiling_e)
            signal[i] = min(lam, full_well_e)
            z = z0 if k == 0 else z1
            e = np.float32(_charge(float(lam), float(z), i, key2, read_sd, mode, poisson_below))
            e = min(max(e, zero), full_well_e)
            dn = min(max(np.rint(e * gain), zero), full_scale)
            image[i] = lut[int(dn)]
    return image.reshape(h, w, c), signal.reshape(h, w, c)


def expose(
    radiance: np.ndarray, exposure_s: float, spec: NoiseSpec, tone: str, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`form_raw_image` of one exposure: ((H, W, 3) uint8 image, (H, W, 3) float32
    noiseless charge clipped to the well, e⁻).

    radiance: (H, W, 3) linear radiance, checked by the caller (>= 0, no NaN). spec: the
    sensor; ``shot_noise`` must be ``"fast"`` or ``"hybrid"`` unless ``spec.enabled`` is
    False (then nothing is drawn from ``rng``). tone: ``"srgb"`` or ``"linear"``. Two
    64-bit keys are drawn from ``rng``.
    """
    if spec.enabled and spec.shot_noise not in ("fast", "hybrid"):
        raise ValueError(
            f"the compiled sensor draws shot_noise 'fast' or 'hybrid', got {spec.shot_noise!r}"
        )
    t = check_exposure(exposure_s)
    mode = MODE_NONE
    keys = np.zeros(2, dtype=np.uint64)
    if spec.enabled:
        mode = MODE_HYBRID if spec.shot_noise == "hybrid" else MODE_GAUSSIAN
        keys = rng.integers(0, np.iinfo(np.uint64).max, size=2, dtype=np.uint64, endpoint=True)
    f32 = np.float32
    return form_raw_image(
        np.ascontiguousarray(radiance, dtype=np.float32),
        f32(spec.quantum_efficiency * spec.photons_per_radiance_s * t),
        f32(spec.dark_current_e_s * t),
        f32(charge_ceiling_e(spec)),
        f32(spec.full_well_e),
        float(spec.read_noise_e),
        f32(gain_dn_per_e(spec)),
        f32(2 ** int(spec.bit_depth) - 1),
        tone_lut(spec.bit_depth, tone),
        mode,
        POISSON_BELOW_E,
        keys[0],
        keys[1],
    )
