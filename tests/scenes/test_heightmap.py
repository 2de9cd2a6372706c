"""Tests of heightmaps and their resampling onto other grids, including the IPM grid.

Heights are stored as float32, so values and integrals are compared to the analytic ones
at float32 precision (relative 1e-6) unless the arithmetic is exact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes import IPM_GRID_SHAPE, Heightmap
from scenes.constants import BUSHEL_M3
from scenes.heightmap import MAX_HEIGHTMAP_SIDE_CELLS, load_heightmap_npz

F32_RTOL = 1e-6


def plane(hm: Heightmap, a: float, b: float, c: float) -> np.ndarray:
    """a + b·x + c·y at the cell centres of ``hm``, (nx, ny) float64 m."""
    x, y = hm.cell_centres()
    return a + b * x[:, None] + c * y[None, :]


def with_z(hm: Heightmap, z: np.ndarray, valid: np.ndarray | None = None) -> Heightmap:
    valid = np.isfinite(z) if valid is None else valid
    return Heightmap(hm.origin_xy_m, hm.cell_xy_m, z.astype(np.float32), valid)


# -- construction --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("z_shape", "valid_shape"),
    [((4, 3), (3, 4)), ((4, 3), (4,)), ((12,), (12,)), ((2, 2, 2), (2, 2, 2))],
)
def test_constructor_rejects_mismatched_or_non_2d_shapes(
    z_shape: tuple[int, ...], valid_shape: tuple[int, ...]
) -> None:
    with pytest.raises(ValueError, match="shape"):
        Heightmap((0.0, 0.0), (0.1, 0.1), np.zeros(z_shape), np.ones(valid_shape, bool))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_constructor_rejects_non_finite_valid_heights(bad: float) -> None:
    z = np.zeros((3, 2))
    z[1, 1] = bad
    with pytest.raises(ValueError, match="finite"):
        Heightmap((0.0, 0.0), (0.1, 0.1), z, np.ones((3, 2), bool))


def test_constructor_accepts_non_finite_invalid_heights_and_stores_nan_there() -> None:
    z = np.array([[1.0, math.inf], [math.nan, 7.0]])
    valid = np.array([[True, False], [False, False]])
    hm = Heightmap((0.0, 0.0), (0.1, 0.1), z, valid)
    assert hm.z.dtype == np.float32
    assert hm.z[0, 0] == 1.0
    assert np.all(np.isnan(hm.z[~valid]))  # 7.0 is hidden too: invalid means NaN


@pytest.mark.parametrize("cell", [(0.0, 0.1), (0.1, -0.1), (math.nan, 0.1), (0.1, math.inf)])
def test_constructor_rejects_bad_cell_sizes(cell: tuple[float, float]) -> None:
    with pytest.raises(ValueError, match="cell_xy_m"):
        Heightmap((0.0, 0.0), cell, np.zeros((2, 2)), np.ones((2, 2), bool))


@pytest.mark.parametrize("origin", [(math.nan, 0.0), (0.0, math.inf)])
def test_constructor_rejects_non_finite_origin(origin: tuple[float, float]) -> None:
    """A NaN origin would put NaN into every cell centre and extent."""
    with pytest.raises(ValueError, match="origin_xy_m"):
        Heightmap(origin, (0.1, 0.1), np.zeros((2, 2)), np.ones((2, 2), bool))


def test_heightmap_is_immutable_and_independent_of_its_inputs() -> None:
    z = np.ones((3, 2))
    valid = np.ones((3, 2), bool)
    hm = Heightmap((0.0, 0.0), (0.1, 0.1), z, valid)
    z[0, 0] = 5.0
    valid[0, 0] = False
    assert hm.z[0, 0] == 1.0
    assert hm.valid[0, 0]
    with pytest.raises(ValueError, match="read-only"):
        hm.z[0, 0] = 2.0
    with pytest.raises(ValueError, match="read-only"):
        hm.valid[0, 0] = False


# -- geometry --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("length", "width", "shape"),
    [(8.5, 3.5, IPM_GRID_SHAPE), (8.5, 3.485, (100, 41)), (1.0, 1.0, (1, 1)), (7.3, 2.9, (7, 3))],
)
def test_covering_tiles_the_rectangle_exactly(
    length: float, width: float, shape: tuple[int, int]
) -> None:
    """Cell edges run from -L/2 to L/2 and -W/2 to W/2 with shape cells of L/nx × W/ny."""
    hm = Heightmap.covering(length, width, shape)
    assert hm.shape == shape
    assert hm.cell_xy_m == (length / shape[0], width / shape[1])
    np.testing.assert_allclose(
        hm.extent_m(), (-length / 2, length / 2, -width / 2, width / 2), rtol=0, atol=1e-12
    )
    x, y = hm.cell_centres()
    np.testing.assert_allclose(np.diff(x), length / shape[0], rtol=1e-12)
    np.testing.assert_allclose(x + x[::-1], 0.0, atol=1e-12)  # symmetric about the centre
    np.testing.assert_allclose(y + y[::-1], 0.0, atol=1e-12)
    assert not hm.valid.any()  # no heights given: nothing valid
    full = Heightmap.covering(length, width, shape, np.zeros(shape))
    assert full.valid.all()
    assert full.cell_area_m2 * shape[0] * shape[1] == pytest.approx(length * width, rel=1e-12)


# -- volume ----------------------------------------------------------------------------


def test_volume_of_a_box() -> None:
    """0.75 m of grain over 2 m × 1.2 m: 1.8 m³, in bushels 1.8 / 0.0352391."""
    hm = Heightmap.covering(2.0, 1.2, (20, 12), np.full((20, 12), 0.75))
    assert hm.volume_m3() == pytest.approx(1.8, rel=1e-12)
    assert hm.volume_bu() == pytest.approx(1.8 / BUSHEL_M3, rel=1e-12)
    assert hm.volume_m3(base_z=0.25) == pytest.approx(1.2, rel=1e-12)
    assert hm.volume_m3(base_z=1.0) == pytest.approx(-0.6, rel=1e-12)  # below the base


def test_volume_of_a_plane_over_a_plane() -> None:
    """The midpoint rule is exact for linear thickness: over a rectangle centred on the
    origin the volume between two planes is the difference of their offsets × area."""
    hm = Heightmap.covering(8.5, 3.5, (50, 21))
    top = plane(hm, 1.3, 0.07, -0.12)
    base = plane(hm, 0.2, -0.02, 0.05)
    hm = with_z(hm, top)
    assert hm.volume_m3() == pytest.approx(1.3 * 8.5 * 3.5, rel=F32_RTOL)
    assert hm.volume_m3(base) == pytest.approx(1.1 * 8.5 * 3.5, rel=F32_RTOL)


def test_volume_counts_only_valid_cells() -> None:
    z = np.full((10, 4), 2.0)
    z[:5] = np.nan  # the -x half was not seen
    hm = Heightmap.covering(5.0, 2.0, (10, 4), z)
    assert hm.volume_m3() == pytest.approx(2.0 * 2.5 * 2.0, rel=1e-12)
    hidden = Heightmap(hm.origin_xy_m, hm.cell_xy_m, np.full((10, 4), 2.0), hm.valid)
    assert hidden.volume_m3() == hm.volume_m3()


# -- resampling --------------------------------------------------------------------------


def test_resample_onto_a_nested_coarser_grid_takes_block_means_and_keeps_the_integral() -> None:
    rng = np.random.default_rng(5)
    src = Heightmap.covering(8.0, 4.0, (40, 20), rng.uniform(0.0, 2.0, (40, 20)))
    dst = Heightmap.covering(8.0, 4.0, (20, 10))
    out = src.resample(dst.origin_xy_m, dst.cell_xy_m, dst.shape)
    assert out.valid.all()
    blocks = src.z.astype(np.float64).reshape(20, 2, 10, 2).mean(axis=(1, 3))
    np.testing.assert_allclose(out.z, blocks, rtol=F32_RTOL)
    assert out.volume_m3() == pytest.approx(src.volume_m3(), rel=F32_RTOL)


def test_resample_onto_a_nested_finer_grid_copies_and_keeps_the_integral() -> None:
    rng = np.random.default_rng(6)
    src = Heightmap.covering(8.0, 4.0, (8, 4), rng.uniform(0.0, 2.0, (8, 4)))
    dst = Heightmap.covering(8.0, 4.0, (24, 12))
    out = src.resample(dst.origin_xy_m, dst.cell_xy_m, dst.shape)
    expected = np.repeat(np.repeat(src.z, 3, axis=0), 3, axis=1)
    np.testing.assert_allclose(out.z, expected, rtol=F32_RTOL)
    assert out.volume_m3() == pytest.approx(src.volume_m3(), rel=F32_RTOL)


def test_resample_gives_the_exact_mean_of_a_linear_surface() -> None:
    """Target cells three source cells wide, offset by a fraction of a cell: the
    piecewise-constant source's error integrates to zero over whole source periods, so each
    target holds the plane at its centre."""
    src = Heightmap.covering(8.5, 3.5, (100, 50))
    src = with_z(src, plane(src, 0.9, 0.08, -0.15))
    hx, hy = src.cell_xy_m
    origin = (-3.0 + 0.37 * hx, -1.2 - 0.61 * hy)
    out = src.resample(origin, (3 * hx, 3 * hy), (20, 10))
    assert out.valid.all()
    np.testing.assert_allclose(out.z, plane(out, 0.9, 0.08, -0.15), rtol=0, atol=2e-6)


def test_resample_of_a_linear_surface_onto_any_grid_is_within_the_sawtooth_bound() -> None:
    """For target cells w wide over source cells h wide, the mean of the piecewise-constant
    source differs from the plane's mean by at most |slope|·h²/(8 w) per axis."""
    b, c = 0.08, -0.15
    src = Heightmap.covering(8.5, 3.485, (100, 41))
    src = with_z(src, plane(src, 0.9, b, c))
    out = src.to_ipm_grid(8.5, 3.485, min_coverage=1.0)
    assert out.valid.all()
    (hx, hy), (wx, wy) = src.cell_xy_m, out.cell_xy_m
    bound = abs(b) * hx**2 / (8 * wx) + abs(c) * hy**2 / (8 * wy) + 2e-6
    err = np.abs(out.z - plane(out, 0.9, b, c))
    assert float(err.max()) <= bound


def test_resample_excludes_invalid_cells_and_respects_the_coverage_threshold() -> None:
    """Source 1 m cells along x on [0, 6): 1, invalid, 3, invalid, invalid, 5. A target
    takes the mean of the valid area it overlaps and is valid when that area is at least
    min_coverage of the target; area outside the source counts as not covered."""
    z = np.array([[1.0], [np.nan], [3.0], [np.nan], [np.nan], [5.0]])
    src = Heightmap((0.5, 0.5), (1.0, 1.0), z, np.isfinite(z))
    # 2 m targets [0, 2), [2, 4), [4, 6), [6, 8): 50 %, 50 %, 50 % and 0 % covered
    out = src.resample((1.0, 0.5), (2.0, 1.0), (4, 1))
    np.testing.assert_array_equal(out.valid[:, 0], [True, True, True, False])
    np.testing.assert_array_equal(out.z[:3, 0], [1.0, 3.0, 5.0])  # the valid part's mean
    assert np.isnan(out.z[3, 0])
    strict = src.resample((1.0, 0.5), (2.0, 1.0), (4, 1), min_coverage=0.51)
    assert not strict.valid.any()
    edge = src.resample((0.0, 0.5), (2.0, 1.0), (1, 1))  # [-1, 1): half outside
    assert edge.valid[0, 0]
    assert edge.z[0, 0] == 1.0
    one_third = src.resample((3.5, 0.5), (3.0, 1.0), (1, 1))  # [2, 5): 1 m valid of 3 m
    assert not one_third.valid[0, 0]


def test_resample_with_zero_coverage_leaves_uncovered_cells_invalid() -> None:
    """min_coverage = 0 asks for a value wherever any valid source overlaps; a target cell
    with no source at all still has no value (and no NaN is marked valid)."""
    src = Heightmap.covering(2.0, 1.0, (4, 2), np.ones((4, 2)))
    out = src.resample((0.0, 0.0), (0.5, 0.5), (10, 10), min_coverage=0.0)
    assert np.all(np.isfinite(out.z[out.valid]))
    assert out.valid[0, 0]  # overlaps the source
    assert not out.valid[9, 9]  # (4.5, 4.5) m: far outside
    np.testing.assert_array_equal(out.z[out.valid], 1.0)


# -- the IPM grid --------------------------------------------------------------------------


def test_to_ipm_grid_is_32_by_18_tiling_the_cart() -> None:
    """The fill model's grid (100 × 41 cells of 8.5 cm: 8.5 m × 3.485 m) onto the IPM grid
    of the 8.5 m × 3.5 m cart: 32 × 18 cells tiling the cart, a level surface stays level
    everywhere, edge rows are 96 % covered (valid at 50 %, not at 99 %)."""
    src = Heightmap.covering(8.5, 3.485, (100, 41), np.full((100, 41), 1.25))
    ipm = src.to_ipm_grid(8.5, 3.5)
    assert ipm.shape == IPM_GRID_SHAPE == (32, 18)
    np.testing.assert_allclose(ipm.extent_m(), (-4.25, 4.25, -1.75, 1.75), atol=1e-12)
    assert ipm.valid.all()
    np.testing.assert_array_equal(ipm.z, 1.25)
    assert ipm.volume_m3() == pytest.approx(1.25 * 8.5 * 3.5, rel=1e-12)
    strict = src.to_ipm_grid(8.5, 3.5, min_coverage=0.99)
    assert not strict.valid[:, 0].any()
    assert not strict.valid[:, -1].any()
    assert strict.valid[:, 1:-1].all()


# -- heightmap files -----------------------------------------------------------------------


@pytest.mark.parametrize("compressed", [False, True])
def test_load_heightmap_npz_reads_what_np_load_reads(tmp_path, compressed: bool) -> None:
    """The checked reader gives the arrays np.load gives, as float32 heights with NaN cells
    invalid, from plain and compressed archives with extra members and other dtypes."""
    rng = np.random.default_rng(3)
    z = rng.uniform(0.0, 2.0, (7, 5)).astype(">f8")
    z[2, 3] = np.nan
    save = np.savez_compressed if compressed else np.savez
    path = tmp_path / "hm.npz"
    save(path, z=z, origin_xy_m=np.array([-3, -1], np.int16), cell_xy_m=[0.5, 0.25], extra=[1])
    hm = load_heightmap_npz(path)
    with np.load(path) as data:
        expected = np.asarray(data["z"], dtype=np.float32)
    np.testing.assert_array_equal(hm.z, expected)
    np.testing.assert_array_equal(hm.valid, np.isfinite(expected))
    assert (hm.origin_xy_m, hm.cell_xy_m) == ((-3.0, -1.0), (0.5, 0.25))


def test_load_heightmap_npz_refuses_a_side_over_the_limit_before_reading(tmp_path) -> None:
    side = MAX_HEIGHTMAP_SIDE_CELLS + 1
    path = tmp_path / "hm.npz"
    np.savez(path, z=np.zeros((side, 1), np.float32), origin_xy_m=[0, 0], cell_xy_m=[1, 1])
    with pytest.raises(ValueError, match=rf"z has shape \({side}, 1\): at most 4096 cells"):
        load_heightmap_npz(path)
