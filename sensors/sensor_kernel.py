"""The sensor of :mod:`sensors.noise` and the tone curve of :mod:`sensors.exposure` as one
compiled pass over the image: linear radiance → expected charge → noisy charge → raw
digital number → 8-bit value, without an image-sized temporary per step, on every core.

Used by :func:`sensors.imaging.form_image` for ``shot_noise`` ``"fast"`` and ``"hybrid"``
and for a disabled noise model; ``"poisson"`` keeps numpy's exact sampler. The laws are
those of :func:`sensors.noise.sample_electrons` (the tests compare the two):

- ``"fast"``: λ + sqrt(λ + σ_read²) · N(0, 1);
- ``"hybrid"``: the same where λ ≥ :data:`sensors.noise.POISSON_BELOW_E`, and below it
  Poisson(λ) by inversion of its distribution function plus σ_read · N(0, 1).

Random numbers are counter-based: element i's draws are SplitMix64 outputs (Steele, Lea
and Flood 2014) of the frame's keys at counter i, so the result depends on the keys and
the element only — not on how the image is split between threads. N(0, 1) is drawn by
Marsaglia and Tsang's ziggurat (exact in law, tails unbounded), Poisson by inversion.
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
_S11, _S20, _S32, _LOW7 = np.uint64(11), np.uint64(20), np.uint64(32), np.uint64(127)
#: Noise modes of :func:`form_raw_image`.
MODE_NONE, MODE_GAUSSIAN, MODE_HYBRID = 0, 1, 2


@numba.njit(cache=True, inline="always")
def _splitmix64(key: np.uint64, counter: np.uint64) -> np.uint64:
    z = key + (counter + np.uint64(1)) * _GAMMA
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@numba.njit(cache=True, inline="always")
def _unit(bits: np.uint64) -> float:
    """A uniform in (0, 1) from the top 53 bits of a 64-bit word."""
    return (float(bits >> _S11) + 0.5) * (1.0 / 9007199254740992.0)


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marsaglia and Tsang's (2000) 128-layer tables for the normal law: the integer
    acceptance bounds k (scaled by 2³¹), the layer widths w (per unit of a signed 32-bit
    integer) and the density at the layer edges f."""
    n, m1 = ZIGGURAT_LAYERS, 2.0**31
    k, w, f = np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n)
    dn = tn = ZIGGURAT_R
    q = ZIGGURAT_V / math.exp(-0.5 * dn * dn)
    k[0] = int(dn / q * m1)
    w[0], w[n - 1] = q / m1, dn / m1
    f[0], f[n - 1] = 1.0, math.exp(-0.5 * dn * dn)
    for i in range(n - 2, 0, -1):
        dn = math.sqrt(-2.0 * math.log(ZIGGURAT_V / dn + math.exp(-0.5 * dn * dn)))
        k[i + 1] = int(dn / tn * m1)
        tn = dn
        f[i], w[i] = math.exp(-0.5 * dn * dn), dn / m1
    return k, w, f


#: The ziggurat of the normal law (Marsaglia and Tsang 2000): 128 layers of equal area
#: ZIGGURAT_V, the base layer's edge at ZIGGURAT_R.
ZIGGURAT_LAYERS = 128
ZIGGURAT_R = 3.442619855899
ZIGGURAT_V = 9.91256303526217e-3
_ZK, _ZW, _ZF = _ziggurat_tables()


@numba.njit(cache=True, inline="always")
def _retry_bits(key: np.uint64, i: int, attempt: int) -> np.uint64:
    return _splitmix64(key, (np.uint64(i) << _S20) | np.uint64(attempt))


@numba.njit(cache=True, inline="always")
def _normal(key: np.uint64, retry_key: np.uint64, i: int) -> float:
    """N(0, 1) of element ``i`` by the ziggurat: the layer from 7 low bits of the word,
    the signed abscissa from its top 32 bits (independent bits, so the layer and the value
    are not correlated); rejections draw from ``retry_key``'s stream of the element."""
    k, w, f = _ZK, _ZW, _ZF
    bits = _splitmix64(key, np.uint64(i))
    attempt = 0
    while True:
        hz = np.int64(bits >> _S32) - np.int64(2147483648)
        iz = np.int64(bits & _LOW7)
        x = hz * w[iz]
        if abs(hz) < k[iz]:
            return x
        if iz == 0:  # the tail beyond R (Marsaglia 1964)
            while True:
                xt = -math.log(_unit(_retry_bits(retry_key, i, attempt + 1))) / ZIGGURAT_R
                y = -math.log(_unit(_retry_bits(retry_key, i, attempt + 2)))
                attempt += 2
                if y + y >= xt * xt:
                    return ZIGGURAT_R + xt if hz > 0 else -ZIGGURAT_R - xt
        attempt += 1
        u = _unit(_retry_bits(retry_key, i, attempt))
        if f[iz] + u * (f[iz - 1] - f[iz]) < math.exp(-0.5 * x * x):
            return x
        attempt += 1
        bits = _retry_bits(retry_key, i, attempt)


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
        return _poisson(lam, _unit(_splitmix64(key2, np.uint64(i)))) + read_sd * z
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
    key3: np.uint64,
    row0: int = 0,
    col0: int = 0,
    image_width: int = -1,
) -> tuple[np.ndarray, np.ndarray]:
    """The delivered image and the noiseless signal of one exposure.

    radiance: (h, w, 3) float32 linear radiance, >= 0 (+inf allowed): the pixels of rows
    row0 .. row0 + h and columns col0 .. col0 + w of an image ``image_width`` pixels wide
    (-1: ``w``, the whole image), whose noise each pixel draws; the charge scalars
    are np.float32 (the arithmetic of :mod:`sensors.noise`). scale: e⁻ per unit
    radiance (η · photons_per_radiance_s · t); dark_e: dark charge (dark_current · t);
    ceiling_e: cap of the expected charge; full_well_e; read_sd: σ_read, e⁻; gain: DN/e⁻;
    full_scale: 2**bit_depth − 1; lut: (2**bit_depth,) uint8 tone table; mode:
    :data:`MODE_NONE`, :data:`MODE_GAUSSIAN` or :data:`MODE_HYBRID`; poisson_below: e⁻;
    key, key2, key3: the frame's 64-bit keys (normals, Poisson uniforms, the normals'
    rejections).

    Returns ((H, W, 3) uint8 image, (H, W, 3) float32 noiseless charge clipped to the
    well, e⁻).
    """
    h, w, c = radiance.shape
    stride = c * (w if image_width < 0 else image_width)
    image = np.empty((h, w * c), dtype=np.uint8)
    signal = np.empty((h, w * c), dtype=np.float32)
    zero = np.float32(0.0)
    for v in numba.prange(h):
        first = (row0 + v) * stride + col0 * c  # the row's first index in the whole image
        for u in range(w):
            for k in range(c):
                j = u * c + k
                i = first + j
                z = _normal(key, key3, i) if mode != MODE_NONE else 0.0
                # float32 as in sensors.noise, so that without noise the bytes are the same
                lam = min(radiance[v, u, k] * scale + dark_e, ceiling_e)
                signal[v, j] = min(lam, full_well_e)
                e = np.float32(_charge(float(lam), z, i, key2, read_sd, mode, poisson_below))
                e = min(max(e, zero), full_well_e)
                dn = min(max(np.rint(e * gain), zero), full_scale)
                image[v, j] = lut[int(dn)]
    return image.reshape(h, w, c), signal.reshape(h, w, c)


def expose(
    radiance: np.ndarray,
    exposure_s: float,
    spec: NoiseSpec,
    tone: str,
    rng: np.random.Generator,
    *,
    origin_px: tuple[int, int] = (0, 0),
    image_width_px: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`form_raw_image` of one exposure: ((h, w, 3) uint8 image, (h, w, 3) float32
    noiseless charge clipped to the well, e⁻).

    radiance: (h, w, 3) linear radiance, checked by the caller (>= 0, no NaN), any
    strides. spec: the sensor; ``shot_noise`` must be ``"fast"`` or ``"hybrid"`` unless
    ``spec.enabled`` is False (then nothing is drawn from ``rng``). tone: ``"srgb"`` or
    ``"linear"``. Three 64-bit keys are drawn from ``rng``. origin_px, image_width_px:
    where ``radiance`` lies in the camera's image — (row, column) of its first pixel and
    the image's width (None: ``radiance`` is the whole image); each pixel gets the noise
    it gets when the whole image is formed with the same ``rng`` state.
    """
    if spec.enabled and spec.shot_noise not in ("fast", "hybrid"):
        raise ValueError(
            f"the compiled sensor draws shot_noise 'fast' or 'hybrid', got {spec.shot_noise!r}"
        )
    t = check_exposure(exposure_s)
    mode = MODE_NONE
    keys = np.zeros(3, dtype=np.uint64)
    if spec.enabled:
        mode = MODE_HYBRID if spec.shot_noise == "hybrid" else MODE_GAUSSIAN
        keys = rng.integers(0, np.iinfo(np.uint64).max, size=3, dtype=np.uint64, endpoint=True)
    row0, col0 = (int(x) for x in origin_px)
    width = radiance.shape[1] if image_width_px is None else int(image_width_px)
    if row0 < 0 or col0 < 0 or col0 + radiance.shape[1] > width:
        raise ValueError(
            f"origin_px {origin_px!r} with {radiance.shape[1]} columns must lie within an "
            f"image {width} px wide"
        )
    f32 = np.float32
    return form_raw_image(
        np.asarray(radiance, dtype=np.float32),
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
        keys[2],
        row0,
        col0,
        width,
    )
