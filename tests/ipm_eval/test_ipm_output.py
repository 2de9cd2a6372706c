"""Tests of the IPM message: quantisation, rim-relative heights, impact cell, file round
trips and input validation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ipm_eval.perception.ipm_output import (
    HEIGHT_STEP_M,
    IPMOutput,
    impact_cell_of,
    quantise_heights,
)
from scenes import IPM_GRID_SHAPE, CartSpec, Heightmap

CART = CartSpec(length_m=8.5, width_m=3.5, depth_m=1.8)


def grid_of_steps(rng: np.random.Generator, nan_share: float = 0.3) -> np.ndarray:
    """(32, 18) float64 heights on the 5 cm grid (−40..+10 steps) with NaN holes."""
    k = rng.integers(-40, 11, IPM_GRID_SHAPE).astype(np.float64)
    h = k * HEIGHT_STEP_M
    h[rng.random(IPM_GRID_SHAPE) < nan_share] = np.nan
    return h


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def message(heights: np.ndarray, **kw: object) -> IPMOutput:
    args: dict[str, object] = {"impact_cell": (3, 4), "status": "active", "timestamp_s": 1.2}
    args.update(kw)
    return IPMOutput(heights, **args)  # type: ignore[arg-type]


# -- quantisation ---------------------------------------------------------------------------


@given(st.integers(min_value=-2000, max_value=2000))
def test_values_on_the_5cm_grid_are_kept_bit_exactly(k: int) -> None:
    stored = quantise_heights(np.array([k * HEIGHT_STEP_M]))
    assert stored[0] == np.float32(k * HEIGHT_STEP_M)
    # Stored float32 values (and their float64 widening) re-quantise to themselves.
    assert same_bits(quantise_heights(stored), stored), k
    assert same_bits(quantise_heights(stored.astype(np.float64)), stored), k


@pytest.mark.parametrize(
    ("value_m", "expected_m"),
    [
        (0.0249, 0.0),
        (0.025, 0.05),  # half step: away from zero
        (-0.025, -0.05),
        (-0.0249, 0.0),
        (0.075, 0.10),
        (-0.075, -0.10),  # -1.4999999999999998 steps in binary: still a tie
        (0.125, 0.15),  # round-half-even would give 0.10
        (-0.125, -0.15),
        (float(np.float32(0.175)), 0.20),  # float32 tie just below the half
        (0.0749, 0.05),
        (0.0751, 0.10),
        (1.2345, 1.25),
        (-1.2249, -1.20),
    ],
)
def test_quantisation_rounds_half_away_from_zero(value_m: float, expected_m: float) -> None:
    got = quantise_heights(np.array([value_m]))[0]
    assert got == np.float32(expected_m), (value_m, got)


def test_quantisation_keeps_nan_and_has_no_negative_zero() -> None:
    got = quantise_heights(np.array([np.nan, -0.01, -0.0]))
    assert np.isnan(got[0])
    assert not np.signbit(got[1])
    assert got[1] == 0.0
    assert not np.signbit(got[2])


@given(st.floats(min_value=-5.0, max_value=5.0, allow_nan=False))
def test_quantisation_error_is_at_most_half_a_step(value_m: float) -> None:
    got = float(quantise_heights(np.array([value_m]))[0])
    assert abs(got - value_m) <= 0.5 * HEIGHT_STEP_M + 1e-6
    assert round(got / HEIGHT_STEP_M) == pytest.approx(got / HEIGHT_STEP_M, abs=1e-5)


def test_constructor_quantises_and_stores_read_only_float32() -> None:
    h = np.full(IPM_GRID_SHAPE, 0.123)
    out = message(h)
    assert out.heights_m.dtype == np.float32
    assert np.all(out.heights_m == np.float32(0.10))
    assert not out.heights_m.flags.writeable
    assert out.mask.all()


# -- from / to the cart frame --------------------------------------------------------------


@pytest.mark.parametrize("depth_m", [0.6, 1.8, 2.37])
def test_surface_at_the_rim_gives_zero_everywhere(depth_m: float) -> None:
    cart = CartSpec(length_m=6.0, width_m=2.5, depth_m=depth_m)
    hm = Heightmap.covering(6.0, 2.5, (85, 35), np.full((85, 35), cart.rim_z_m))
    out = IPMOutput.from_heightmap(hm, cart, "active", 0.0)
    assert out.heights_m.shape == IPM_GRID_SHAPE
    assert np.all(out.heights_m == 0.0)
    assert not np.any(np.signbit(out.heights_m))


def test_heights_are_rim_relative_and_quantised() -> None:
    # 0.63 m below the rim rounds to −0.65 m; 0.2 m above it is kept.
    z = np.full((64, 36), CART.rim_z_m - 0.63)
    z[32:, :] = CART.rim_z_m + 0.2
    hm = Heightmap.covering(CART.length_m, CART.width_m, (64, 36), z)
    out = IPMOutput.from_heightmap(hm, CART, "active", 0.0)
    assert np.all(out.heights_m[:16] == np.float32(-0.65))
    assert np.all(out.heights_m[16:] == np.float32(0.20))


def test_unseen_cells_are_nan_and_survive_the_trip_to_the_cart_frame() -> None:
    z = np.full((32, 18), 1.0)
    z[:, :9] = np.nan  # near half unseen
    hm = Heightmap.covering(CART.length_m, CART.width_m, (32, 18), z)
    out = IPMOutput.from_heightmap(hm, CART, "active", 0.0)
    assert np.all(np.isnan(out.heights_m[:, :9]))
    assert np.all(out.heights_m[:, 9:] == np.float32(-0.80))
    back = out.to_cart_heightmap(CART)
    assert back.shape == IPM_GRID_SHAPE
    assert back.extent_m() == pytest.approx((-4.25, 4.25, -1.75, 1.75))
    assert np.array_equal(back.valid, out.mask)
    assert np.allclose(back.z[:, 9:], 1.0, atol=1e-6)


def test_to_cart_heightmap_then_from_heightmap_is_identity() -> None:
    out = message(grid_of_steps(np.random.default_rng(1)), impact_cell=(0, 17))
    again = IPMOutput.from_heightmap(
        out.to_cart_heightmap(CART), CART, out.status, out.timestamp_s, None
    )
    assert same_bits(again.heights_m, out.heights_m)


@pytest.mark.parametrize(
    ("xy_m", "cell"),
    [
        ((-4.25, -1.75), (0, 0)),  # back near corner
        ((4.25, 1.75), (31, 17)),  # far edges belong to the last cell
        ((0.0, 0.0), (16, 9)),
        ((-4.25 + 8.5 / 32 * 2.5, -1.75 + 3.5 / 18 * 7.5), (2, 7)),
        ((4.26, 0.0), None),
        ((0.0, -1.76), None),
    ],
)
def test_impact_cell_of_point(xy_m: tuple[float, float], cell: tuple[int, int] | None) -> None:
    assert impact_cell_of(xy_m, CART) == cell
    hm = Heightmap.covering(CART.length_m, CART.width_m, (32, 18), np.ones((32, 18)))
    assert IPMOutput.from_heightmap(hm, CART, "active", 0.0, xy_m).impact_cell == cell


def test_impact_point_must_be_finite() -> None:
    with pytest.raises(ValueError, match="impact_xy_m"):
        impact_cell_of((float("nan"), 0.0), CART)


# -- files ----------------------------------------------------------------------------------


@pytest.mark.parametrize("cell", [(5, 6), None])
@pytest.mark.parametrize("status", ["active", "not_ready"])
def test_npz_round_trip_is_bit_exact(
    tmp_path: Path, cell: tuple[int, int] | None, status: str
) -> None:
    out = message(grid_of_steps(np.random.default_rng(2)), impact_cell=cell, status=status)
    path = tmp_path / "ipm.npz"
    out.to_npz(path)
    back = IPMOutput.from_npz(path)
    assert same_bits(back.heights_m, out.heights_m)
    assert np.array_equal(np.isnan(back.heights_m), np.isnan(out.heights_m))
    assert (back.impact_cell, back.status, back.timestamp_s) == (cell, status, 1.2)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-1e6, 1e6), st.booleans())
def test_json_round_trip_is_bit_exact(seed: int, stamp: float, with_cell: bool) -> None:
    rng = np.random.default_rng(seed)
    out = message(grid_of_steps(rng), impact_cell=(31, 0) if with_cell else None, timestamp_s=stamp)
    back = IPMOutput.from_json(out.to_json())
    assert same_bits(back.heights_m, out.heights_m)
    assert back.impact_cell == out.impact_cell
    assert back.timestamp_s == out.timestamp_s


def test_json_document_layout() -> None:
    h = np.full(IPM_GRID_SHAPE, np.nan)
    h[0, 0] = 0.15
    h[31, 17] = -1.35
    doc = json.loads(message(h, impact_cell=(2, 3)).to_json())
    assert doc["grid_shape"] == [32, 18]
    assert doc["height_step_m"] == HEIGHT_STEP_M
    assert len(doc["heights_m"]) == 32
    assert all(len(r) == 18 for r in doc["heights_m"])
    assert doc["heights_m"][0][0] == 0.15
    assert doc["heights_m"][31][17] == -1.35
    assert doc["heights_m"][0][1] is None
    assert doc["mask"][0][0] is True
    assert doc["mask"][0][1] is False
    assert (doc["status"], doc["timestamp_s"], doc["impact_cell"]) == ("active", 1.2, [2, 3])


def test_json_from_a_user_with_masked_out_values_and_unquantised_heights() -> None:
    doc = json.loads(message(np.zeros(IPM_GRID_SHAPE)).to_json())
    doc["heights_m"][0][0] = 0.123  # quantised on read
    doc["heights_m"][0][1] = 0.5
    doc["mask"][0][1] = False  # mask wins: unseen
    for key in ("format", "version", "grid_shape", "height_step_m"):
        del doc[key]  # optional
    out = IPMOutput.from_json(json.dumps(doc))
    assert out.heights_m[0, 0] == np.float32(0.10)
    assert np.isnan(out.heights_m[0, 1])


# -- validation -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"heights": np.zeros((18, 32))}, "heights_m"),
        ({"heights": np.zeros((32, 18, 1))}, "heights_m"),
        ({"heights": np.full(IPM_GRID_SHAPE, np.inf)}, "heights_m"),
        ({"heights": np.full(IPM_GRID_SHAPE, "a")}, "heights_m"),
        ({"status": "ready"}, "status"),
        ({"status": None}, "status"),
        ({"timestamp_s": float("nan")}, "timestamp_s"),
        ({"timestamp_s": float("inf")}, "timestamp_s"),
        ({"timestamp_s": "now"}, "timestamp_s"),
        ({"impact_cell": (32, 0)}, "impact_cell"),
        ({"impact_cell": (0, 18)}, "impact_cell"),
        ({"impact_cell": (-1, 0)}, "impact_cell"),
        ({"impact_cell": (1.0, 2.0)}, "impact_cell"),
        ({"impact_cell": (1, 2, 3)}, "impact_cell"),
    ],
)
def test_bad_inputs_raise_naming_the_field(kwargs: dict[str, object], field: str) -> None:
    heights = kwargs.pop("heights", np.zeros(IPM_GRID_SHAPE))
    with pytest.raises(ValueError, match=field):
        message(heights, **kwargs)  # type: ignore[arg-type]


def test_bad_json_raises_naming_the_field() -> None:
    good = json.loads(message(np.zeros(IPM_GRID_SHAPE)).to_json())
    cases: list[tuple[str, object, str]] = [
        ("mask", [[True] * 18] * 31, "mask"),
        ("heights_m", [[0.0] * 17] * 32, "heights_m"),
        ("heights_m", [["x"] * 18] * 32, "heights_m"),
        ("impact_cell", [1], "impact_cell"),
        ("grid_shape", [18, 32], "grid_shape"),
        ("status", "lost", "status"),
    ]
    for key, value, field in cases:
        doc = dict(good, **{key: value})
        with pytest.raises(ValueError, match=field):
            IPMOutput.from_json(json.dumps(doc))
    doc = dict(good)
    doc["heights_m"] = [[None] * 18] * 32  # mask true but no height
    with pytest.raises(ValueError, match="mask"):
        IPMOutput.from_json(json.dumps(doc))
    del doc["timestamp_s"]
    with pytest.raises(ValueError, match="timestamp_s"):
        IPMOutput.from_json(json.dumps(doc))
    with pytest.raises(ValueError, match="JSON"):
        IPMOutput.from_json("{")


def test_bad_npz_raises_naming_the_field(tmp_path: Path) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, heights_m=np.zeros(IPM_GRID_SHAPE, np.float32), mask=np.ones(IPM_GRID_SHAPE))
    with pytest.raises(ValueError, match="status"):
        IPMOutput.from_npz(path)
    np.savez(
        path,
        heights_m=np.zeros(IPM_GRID_SHAPE, np.float32),
        mask=np.ones(IPM_GRID_SHAPE, bool),
        status=np.array("active"),
        timestamp_s=np.array(0.0),
        impact_cell=np.array([1.5, 2.0]),
    )
    with pytest.raises(ValueError, match="impact_cell"):
        IPMOutput.from_npz(path)
