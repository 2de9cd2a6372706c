"""The seed's 8-bit depth packing (Eq. 3.20-3.22) against its quantisation bound.

With the shader's γ equal to the renderer's, R and B are linear in depth, so a depth d in
[0, α) comes back within half a B step, β/510 (the issue's bound is β/255), and every
depth at or beyond α comes back as NaN, never as a wrapped value.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sensors.depth_codec import (
    DEFAULT_ALPHA_M,
    DEFAULT_BETA_M,
    RENDERER_GAMMA,
    check_codec,
    decode_depth,
    encode_depth,
)

ALPHA, BETA = DEFAULT_ALPHA_M, DEFAULT_BETA_M
#: float32 rounding of a decoded depth below α = 10 m (half an ulp at 8-16 m), m.
F32_M = 5e-7


def _round_trip(depth: np.ndarray, **params: float) -> np.ndarray:
    return decode_depth(encode_depth(depth, **params), **params).astype(np.float64)


def test_printed_values() -> None:
    """Eq. 3.20-3.21 with γ cancelled by the renderer: R = G = round(255 d/α), B =
    round(255 frac(d/β)); the seed's α = 1000 cm, β = 100 cm."""
    image = encode_depth(np.array([[2.345, 0.0], [9.999, 5.5]]))
    assert image.shape == (2, 2, 3)
    assert image.dtype == np.uint8
    # 255 · 0.2345 = 59.80 → 60; 255 · 0.345 = 87.98 → 88.
    assert image[0, 0].tolist() == [60, 60, 88]
    assert image[0, 1].tolist() == [0, 0, 0]
    # 255 · 0.9999 = 254.97 → 255; 255 · 0.999 = 254.7 → 255.
    assert image[1, 0].tolist() == [255, 255, 255]
    # 5.5 m: 140.25 → 140; frac 0.5: 127.5 → 128 (half up).
    assert image[1, 1].tolist() == [140, 140, 128]
    assert np.array_equal(image[..., 0], image[..., 1])


def test_round_trip_dense_over_zero_to_alpha() -> None:
    depth = np.concatenate(
        [
            np.linspace(0.0, ALPHA, 1_000_001)[1:-1],
            [1e-12, BETA, np.nextafter(BETA, 0.0), np.nextafter(ALPHA, 0.0), ALPHA - 1e-9],
            ALPHA - np.geomspace(1e-12, 0.05, 200),
        ]
    )
    decoded = _round_trip(depth)
    assert np.all(np.isfinite(decoded)), depth[~np.isfinite(decoded)][:5]
    err = np.abs(decoded - depth)
    assert err.max() <= BETA / 255
    # The actual bound: half a B step (plus float32 rounding of the output).
    assert err.max() <= BETA / 510 + F32_M, depth[np.argmax(err)]


def test_invalid_at_and_beyond_alpha_never_wraps() -> None:
    beyond = np.concatenate(
        [
            [ALPHA, np.nextafter(ALPHA, np.inf), 1e30, np.inf, -np.inf, np.nan, -1e-9, -5.0],
            ALPHA + np.linspace(0.0, 3.0 * BETA, 301),  # Eq. 3.21 alone would wrap these
            np.geomspace(ALPHA, 1e6, 200),
        ]
    )
    decoded = decode_depth(encode_depth(beyond))
    assert decoded.dtype == np.float32
    assert np.all(np.isnan(decoded)), beyond[np.isfinite(decoded)][:5]


@settings(max_examples=60, deadline=None)
@given(
    alpha=st.floats(0.5, 200.0),
    ratio=st.floats(1.5, 60.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_round_trip_any_parameters(alpha: float, ratio: float, seed: int) -> None:
    """The β/255 bound and the invalid flag hold for any α, β with α/β up to 60."""
    beta = alpha / ratio
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.0, alpha, 2000)
    decoded = _round_trip(depth, alpha_m=alpha, beta_m=beta)
    assert np.all(np.isfinite(decoded))
    assert np.max(np.abs(decoded - depth)) <= beta / 510 + 1e-7 * alpha
    beyond = alpha + rng.uniform(0.0, 3.0 * alpha, 2000)
    assert np.all(np.isnan(_round_trip(beyond, alpha_m=alpha, beta_m=beta)))


def test_every_code_decodes_to_nan_or_a_depth_below_alpha() -> None:
    """All 2^16 codes with R = G: none decodes to a wrapped, negative or >= α depth, and
    every valid one is a fixed point of encode(decode(code)) up to one R step."""
    r, b = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    image = np.stack([r, r, b], axis=-1).astype(np.uint8)
    decoded = decode_depth(image).astype(np.float64)
    ok = np.isfinite(decoded)
    assert decoded[ok].min() >= 0.0
    assert decoded[ok].max() < ALPHA
    # R = 255 stands for depths within α/510 of α: nothing wrapped back below that.
    assert np.nanmin(decoded[255]) >= ALPHA * (1 - 1 / 510) - BETA / 510 - F32_M
    again = encode_depth(decoded[ok])
    # B = 255 and B = 0 both stand for a whole number of β (fraction 1 ≡ 0).
    assert np.array_equal(again[:, 2] % 255, image[ok][:, 2] % 255)
    assert np.max(np.abs(again[:, 0].astype(int) - image[ok][:, 0])) <= 1
    # About α/β · 255 + 255 = 2,805 valid codes, not more (each R has ~11 B values).
    assert 2500 < ok.sum() < 3100


def test_red_and_green_must_agree() -> None:
    image = encode_depth(np.array([1.0, 4.2, 7.7]))
    image[:, 1] += 1
    assert np.all(np.isnan(decode_depth(image)))


@pytest.mark.parametrize("gamma", [1.0, 3.0])
def test_gamma_mismatch_loses_the_uniform_bound(gamma: float) -> None:
    """Without the shader's γ = Γ pre-compensation (seed section 3.3.3) the quantisation
    is no longer uniform: the codec still inverts itself, but not within β/255."""
    depth = np.linspace(0.0, ALPHA, 400_001)[1:-1]
    decoded = _round_trip(depth, gamma=gamma)
    assert np.all(np.isfinite(decoded))
    assert np.max(np.abs(decoded - depth)) > BETA / 255
    assert np.max(np.abs(decoded - depth)) < BETA / 50


def test_matched_gammas_cancel() -> None:
    """Any γ = Γ pair gives the same (linear) image as the seed's 2.2 / 2.2."""
    depth = np.linspace(0.0, ALPHA, 10_001)[:-1]
    seed_image = encode_depth(depth)
    other = encode_depth(depth, gamma=1.8, renderer_gamma=1.8)
    assert np.array_equal(seed_image, other)
    assert RENDERER_GAMMA == 2.2


def test_shapes_and_dtypes() -> None:
    depth = np.full((3, 4), 3.21, dtype=np.float32)
    image = encode_depth(depth)
    assert image.shape == (3, 4, 3)
    decoded = decode_depth(image)
    assert decoded.shape == (3, 4)
    assert decoded.dtype == np.float32
    assert np.allclose(decoded, 3.21, atol=BETA / 510 + F32_M)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"alpha_m": 0.0}, "alpha_m"),
        ({"alpha_m": float("nan")}, "alpha_m"),
        ({"beta_m": -1.0}, "beta_m"),
        ({"gamma": 0.0}, "gamma"),
        ({"alpha_m": 1.0, "beta_m": 2.0}, "alpha_m must be larger than beta_m"),
        ({"alpha_m": 300.0, "beta_m": 1.0}, "alpha_m / beta_m"),
        ({"gamma": 0.05}, "gamma"),
    ],
)
def test_bad_parameters_name_the_argument(kwargs: dict, name: str) -> None:
    params = {"alpha_m": ALPHA, "beta_m": BETA, "gamma": 2.2, **kwargs}
    with pytest.raises(ValueError, match=name):
        check_codec(**params)
    with pytest.raises(ValueError, match=name):
        encode_depth(np.ones(2), **params)


@pytest.mark.parametrize(
    "image",
    [np.zeros((2, 2, 3), dtype=np.float32), np.zeros((2, 2, 4), dtype=np.uint8)],
)
def test_decode_rejects_non_rgb8(image: np.ndarray) -> None:
    with pytest.raises(ValueError, match="image must be a"):
        decode_depth(image)
