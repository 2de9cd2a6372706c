"""Tests of the frame metrics against hand-computed answers.

Warnings are errors (pyproject), so the all-NaN cases also check that no numpy
RuntimeWarning ("Mean of empty slice", "invalid value") escapes.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ipm_eval.metrics.errors import (
    NMAD_SCALE,
    bad_n,
    d1_all,
    height_error_map,
    heightmap_errors,
    neighbourhood_mae,
)

SHAPE = (32, 18)


def truth_surface() -> np.ndarray:
    """(32, 18) float64 m, a tilted plane (any values would do)."""
    i, j = np.meshgrid(np.arange(32), np.arange(18), indexing="ij")
    return -1.5 + 0.02 * i + 0.01 * j


# -- heightmap errors -----------------------------------------------------------------------


@given(st.floats(-1.0, 1.0, allow_nan=False))
def test_constant_offset(offset_m: float) -> None:
    truth = truth_surface()
    r = heightmap_errors(truth + offset_m, truth)
    assert r.bias_m == pytest.approx(offset_m, abs=1e-12)
    assert r.mae_m == pytest.approx(abs(offset_m), abs=1e-12)
    assert r.rmse_m == pytest.approx(abs(offset_m), abs=1e-12)
    assert r.nmad_m == pytest.approx(0.0, abs=1e-12)
    assert (r.coverage, r.n_cells, r.n_truth_cells) == (1.0, 576, 576)


def nmad_by_sorting(e: np.ndarray) -> float:
    """NMAD_SCALE × the median absolute deviation from the median, from sorted lists (an
    even count: the mean of the two middle order statistics)."""
    s = sorted(float(v) for v in np.ravel(e))
    n = len(s)
    assert n % 2 == 0

    def middle(v: list[float]) -> float:
        return 0.5 * (v[n // 2 - 1] + v[n // 2])

    med = middle(s)
    return NMAD_SCALE * middle(sorted(abs(v - med) for v in s))


def test_single_outlier_moves_mae_by_outlier_over_n_but_not_nmad() -> None:
    """Skewed errors e_k = a (k / N)², k = 0…N, N = 575, in a fixed shuffle of the grid:
    mean = MAE = a (2N + 1) / (6N), mean e² = a² (2N + 1)(3N² + 3N − 1) / (30 N³), NMAD by
    sorting. A +2 m outlier moves MAE and bias by exactly 2 / n wherever it lands; on the
    largest error it leaves NMAD bit-identical; on the error just above the median (which
    moves the median up one order statistic) NMAD is what sorting gives, within 1 % of
    the outlier-free value."""
    a = 0.1
    big_n = SHAPE[0] * SHAPE[1] - 1
    n = big_n + 1
    truth = np.zeros(SHAPE)
    order = np.random.default_rng(0).permutation(n)
    e = a * (np.arange(n) / big_n) ** 2
    pred = np.empty(n)
    pred[order] = e
    pred = pred.reshape(SHAPE)
    base = heightmap_errors(pred, truth)
    mean = a * (2 * big_n + 1) / (6 * big_n)
    mean_sq = a**2 * (2 * big_n + 1) * (3 * big_n**2 + 3 * big_n - 1) / (30 * big_n**3)
    assert base.bias_m == pytest.approx(mean, abs=1e-15)
    assert base.mae_m == pytest.approx(mean, abs=1e-15)
    assert base.rmse_m == pytest.approx(math.sqrt(mean_sq), abs=1e-15)
    assert base.nmad_m == pytest.approx(nmad_by_sorting(pred), abs=1e-15)

    top = np.unravel_index(order[n - 1], SHAPE)
    above_median = np.unravel_index(order[n // 2], SHAPE)
    for cell, unchanged in ((top, True), (above_median, False)):
        pred_out = pred.copy()
        pred_out[cell] += 2.0
        with_out = heightmap_errors(pred_out, truth)
        assert with_out.mae_m - base.mae_m == pytest.approx(2.0 / n, abs=1e-15), cell
        assert with_out.bias_m - base.bias_m == pytest.approx(2.0 / n, abs=1e-15), cell
        rmse = math.sqrt(mean_sq + ((pred[cell] + 2.0) ** 2 - pred[cell] ** 2) / n)
        assert with_out.rmse_m == pytest.approx(rmse, abs=1e-15), cell
        assert with_out.nmad_m == pytest.approx(nmad_by_sorting(pred_out), abs=1e-15), cell
        if unchanged:
            assert with_out.nmad_m == base.nmad_m
        else:
            assert with_out.nmad_m != base.nmad_m
            assert abs(with_out.nmad_m / base.nmad_m - 1.0) < 0.01


def test_nmad_of_a_hand_example() -> None:
    truth = np.zeros((1, 5))
    pred = np.array([[0.0, 0.1, 0.2, 0.3, 5.0]])
    r = heightmap_errors(pred, truth)
    # median e = 0.2; |e − 0.2| = 0.2, 0.1, 0, 0.1, 4.8 → median 0.1
    assert r.nmad_m == pytest.approx(NMAD_SCALE * 0.1)
    assert r.bias_m == pytest.approx(5.6 / 5)
    assert r.rmse_m == pytest.approx(math.sqrt((0.01 + 0.04 + 0.09 + 25.0) / 5))


def test_coverage_of_a_half_nan_prediction_is_one_half() -> None:
    truth = truth_surface()
    pred = truth.copy()
    pred[:, ::2] = np.nan
    r = heightmap_errors(pred, truth)
    assert r.coverage == 0.5
    assert (r.n_cells, r.n_truth_cells) == (288, 576)
    assert r.mae_m == 0.0


def test_coverage_counts_only_truth_cells() -> None:
    truth = truth_surface()
    truth[:16] = np.nan  # truth unknown on half the grid
    pred = truth_surface()
    pred[16:24] = np.nan  # prediction misses half of what the truth knows
    r = heightmap_errors(pred, truth)
    assert r.coverage == 0.5
    assert r.n_truth_cells == 288
    mask = np.zeros(SHAPE, bool)
    mask[16:] = True
    assert heightmap_errors(pred, truth, mask) == r


def test_share_over_15cm_is_counted_exactly() -> None:
    truth = np.zeros((1, 8), np.float32)
    # float32 IPM-style errors: exactly 3 steps (0.15) is not over 15 cm; 4 steps is.
    pred = np.array([[0.15, -0.15, 0.2, -0.2, 0.1500101, 0.0, np.nan, 0.05]], np.float32)
    r = heightmap_errors(pred, truth)
    assert r.n_cells == 7
    assert r.share_over_15cm == pytest.approx(3 / 7)


def test_all_nan_gives_nan_metrics_and_zero_coverage() -> None:
    truth = truth_surface()
    for pred, tr in [
        (np.full(SHAPE, np.nan), truth),
        (truth, np.full(SHAPE, np.nan)),
        (np.full(SHAPE, np.nan), np.full(SHAPE, np.nan)),
    ]:
        r = heightmap_errors(pred, tr)
        assert all(math.isnan(v) for v in (r.mae_m, r.bias_m, r.rmse_m, r.nmad_m))
        assert math.isnan(r.share_over_15cm)
        assert r.coverage == 0.0
        assert r.n_cells == 0
        d = r.as_dict()
        assert d["mae_m"] is None
        assert d["coverage"] == 0.0
        json.dumps(d, allow_nan=False)


def test_heightmap_errors_rejects_bad_inputs() -> None:
    with pytest.raises(ValueError, match="truth_m"):
        heightmap_errors(np.zeros(SHAPE), np.zeros((18, 32)))
    with pytest.raises(ValueError, match="pred_m"):
        heightmap_errors(np.zeros(5), np.zeros(5))
    with pytest.raises(ValueError, match="valid_truth"):
        heightmap_errors(np.zeros(SHAPE), np.zeros(SHAPE), np.ones((2, 2), bool))
    with pytest.raises(ValueError, match="valid_truth"):
        heightmap_errors(np.zeros(SHAPE), np.zeros(SHAPE), np.ones(SHAPE))
    with pytest.raises(ValueError, match="valid_truth"):
        heightmap_errors(np.zeros(SHAPE), np.full(SHAPE, np.nan), np.ones(SHAPE, bool))


def test_error_map_is_prediction_minus_truth() -> None:
    e = height_error_map(np.array([[1.0, np.nan]]), np.array([[0.25, 0.0]]))
    assert e[0, 0] == 0.75
    assert np.isnan(e[0, 1])


# -- neighbourhood MAE (Eq. 6.11) -----------------------------------------------------------


def five_by_five() -> tuple[np.ndarray, np.ndarray]:
    """Truth 0; prediction error e[i, j] = 0.01·(5i + j), cell (1, 3) unseen."""
    truth = np.zeros((5, 5))
    pred = 0.01 * np.arange(25, dtype=np.float64).reshape(5, 5)
    pred[1, 3] = np.nan
    return pred, truth


def test_neighbourhood_mae_interior_window() -> None:
    pred, truth = five_by_five()
    r = neighbourhood_mae(pred, truth, (2, 2), p=1, q=1)
    # rows 1..3, cols 1..3: 6 7 [8→unseen] 11 12 13 16 17 18 (×0.01)
    assert r.n_window == 9
    assert r.n_available == 8
    assert r.mae_m == pytest.approx(0.01 * (6 + 7 + 11 + 12 + 13 + 16 + 17 + 18) / 8)


def test_neighbourhood_mae_window_clipped_at_the_corner() -> None:
    pred, truth = five_by_five()
    # p = 2 along the first axis, q = 1 across: rows 0..2, cols 3..4 (col 5 is off-grid)
    r = neighbourhood_mae(pred, truth, (0, 4), p=2, q=1)
    assert r.n_window == 6
    assert r.n_available == 5
    assert r.mae_m == pytest.approx(0.01 * (3 + 4 + 9 + 13 + 14) / 5)
    d = r.as_dict()
    assert d["impact_cell"] == [0, 4]
    assert (d["p"], d["q"]) == (2, 1)


def test_neighbourhood_mae_p_and_q_are_longitudinal_and_lateral() -> None:
    pred, truth = five_by_five()
    along = neighbourhood_mae(pred, truth, (2, 0), p=2, q=0)  # column 0, all rows
    assert along.mae_m == pytest.approx(0.01 * (0 + 5 + 10 + 15 + 20) / 5)
    across = neighbourhood_mae(pred, truth, (4, 2), p=0, q=2)  # row 4, all columns
    assert across.mae_m == pytest.approx(0.01 * (20 + 21 + 22 + 23 + 24) / 5)
    single = neighbourhood_mae(pred, truth, (4, 4), p=0, q=0)
    assert single.mae_m == pytest.approx(0.24)
    assert single.n_window == 1


def test_neighbourhood_mae_with_nothing_visible_is_nan() -> None:
    pred, truth = five_by_five()
    r = neighbourhood_mae(pred, truth, (1, 3), p=0, q=0)
    assert math.isnan(r.mae_m)
    assert r.n_available == 0
    assert r.n_window == 1
    assert r.as_dict()["mae_m"] is None


@pytest.mark.parametrize(
    ("cell", "p", "q", "field"),
    [
        ((5, 0), 1, 1, "impact_cell"),
        ((0, -1), 1, 1, "impact_cell"),
        (None, 1, 1, "impact_cell"),
        ((0.5, 1), 1, 1, "impact_cell"),
        ((0, 0), -1, 1, "p"),
        ((0, 0), 1, 1.5, "q"),
    ],
)
def test_neighbourhood_mae_rejects_bad_arguments(
    cell: object, p: object, q: object, field: str
) -> None:
    pred, truth = five_by_five()
    with pytest.raises(ValueError, match=field):
        neighbourhood_mae(pred, truth, cell, p, q)  # type: ignore[arg-type]


# -- stereo ---------------------------------------------------------------------------------


def test_d1_hand_example_on_both_sides_of_each_threshold() -> None:
    gt = np.array([[100.0, 100.0, 100.0, 40.0, 40.0, 80.0, 10.0, 50.0]])
    pred = np.array([[103.0, 104.0, 106.0, 42.0, 45.0, np.nan, 13.5, 0.0]])
    # |Δd|:            3      4      6     2     5     -     3.5   50
    # > 3 px:          no    yes    yes    no   yes    -     yes   yes
    # > 5 % d_gt:      no    no(4≤5) yes   no   yes    -     yes   yes
    # outlier:         no    no     yes    no   yes    -     yes   yes
    r = d1_all(pred, gt, None)
    assert (r.n_gt, r.n_estimated, r.n_outliers) == (8, 7, 4)
    assert r.d1 == pytest.approx(4 / 7)
    assert r.d1_with_missing == pytest.approx(5 / 8)
    assert r.density == pytest.approx(7 / 8)
    assert r.epe_px == pytest.approx((3 + 4 + 6 + 2 + 5 + 3.5 + 50) / 7)


def test_d1_respects_the_valid_mask_and_negative_means_missing() -> None:
    gt = np.array([[100.0, 100.0, 0.0]])
    pred = np.array([[110.0, -1.0, 50.0]])
    r = d1_all(pred, gt, np.array([[True, True, False]]))
    assert (r.n_gt, r.n_estimated, r.n_outliers) == (2, 1, 1)
    assert r.density == 0.5


def test_bad_2_hand_example() -> None:
    gt = np.array([[10.0, 10.0, 10.0, 10.0, 20.0, 30.0]])
    pred = np.array([[12.0, 12.5, 7.9, 8.0, np.inf, np.nan]])
    # |Δd|: 2 (not bad), 2.5 (bad), 2.1 (bad), 2 (not bad), invalid, invalid
    r = bad_n(pred, gt, None, 2.0)
    assert (r.n_gt, r.n_estimated, r.n_bad) == (6, 4, 2)
    assert r.bad == pytest.approx(2 / 4)
    assert r.invalid == pytest.approx(2 / 6)
    assert r.totbad == pytest.approx(4 / 6)
    assert r.avgerr_px == pytest.approx((2 + 2.5 + 2.1 + 2) / 4)
    assert bad_n(pred, gt, None, 0.5).n_bad == 4
    assert bad_n(pred, gt, None, 4.0).n_bad == 0


def test_stereo_metrics_with_nothing_to_score() -> None:
    nan = np.full((4, 6), np.nan)
    gt = np.full((4, 6), 20.0)
    d1 = d1_all(nan, gt, None)
    assert math.isnan(d1.d1)
    assert d1.density == 0.0
    assert d1.d1_with_missing == 1.0
    b = bad_n(nan, gt, None, 1.0)
    assert math.isnan(b.bad)
    assert b.invalid == 1.0
    assert b.totbad == 1.0
    d1 = d1_all(gt, nan, None)
    assert math.isnan(d1.d1)
    assert math.isnan(d1.d1_with_missing)
    assert d1.density == 0.0
    b = bad_n(gt, nan, None, 1.0)
    assert all(math.isnan(v) for v in (b.bad, b.invalid, b.totbad, b.avgerr_px))
    json.dumps(b.as_dict(), allow_nan=False)
    json.dumps(d1.as_dict(), allow_nan=False)


def test_stereo_metrics_reject_bad_inputs() -> None:
    gt = np.full((4, 6), 20.0)
    with pytest.raises(ValueError, match="disp_gt"):
        d1_all(gt, gt[:3], None)
    with pytest.raises(ValueError, match="valid"):
        bad_n(gt, gt, np.ones((4, 6)), 1.0)
    with pytest.raises(ValueError, match="disp_gt"):
        d1_all(gt, np.full((4, 6), np.nan), np.ones((4, 6), bool))
    for t in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="threshold_px"):
            bad_n(gt, gt, None, t)
