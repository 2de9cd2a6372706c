"""The score's D1 headline is KITTI's: missing disparities filled by the devkit's
background interpolation, outliers counted over every valid ground-truth pixel, density
beside it, and the figure over estimated pixels named as such."""

from __future__ import annotations

import math

import numpy as np
import pytest

from grainsim.scoring import interpolate_background, score_disparity, summarise

NAN = math.nan


def devkit_loops(d: np.ndarray) -> np.ndarray:
    """A second implementation, written as the devkit's loops: per row, fill each gap
    between two estimates with the smaller of them, extend the first and last estimate to
    the row's ends; then per column, extend the first and last filled row upward and
    downward."""
    out = np.where(np.isfinite(d) & (np.nan_to_num(d, nan=-1.0) >= 0), d, -1.0).astype(float)
    h, w = out.shape
    for v in range(h):
        count = 0
        for u in range(w):
            if out[v, u] >= 0:
                if count >= 1:
                    u1, u2 = u - count, u - 1
                    if u1 > 0 and u2 < w - 1:
                        out[v, u1 : u2 + 1] = min(out[v, u1 - 1], out[v, u2 + 1])
                count = 0
            else:
                count += 1
        valid = np.flatnonzero(out[v] >= 0)
        if valid.size:
            out[v, : valid[0]] = out[v, valid[0]]
            out[v, valid[-1] + 1 :] = out[v, valid[-1]]
    for u in range(w):
        valid = np.flatnonzero(out[:, u] >= 0)
        if valid.size:
            out[: valid[0], u] = out[valid[0], u]
            out[valid[-1] + 1 :, u] = out[valid[-1], u]
    return np.where(out >= 0, out, np.nan)


def test_a_gap_takes_the_smaller_neighbour_and_the_ends_take_the_nearest():
    d = np.array([[NAN, 5.0, NAN, NAN, 9.0, NAN, 2.0, NAN]])
    expected = np.array([[5.0, 5.0, 5.0, 5.0, 9.0, 2.0, 2.0, 2.0]])
    np.testing.assert_array_equal(interpolate_background(d), expected)


def test_empty_rows_take_the_nearest_filled_row_at_the_top_and_bottom_only():
    d = np.array(
        [
            [NAN, NAN, NAN],
            [1.0, NAN, 3.0],
            [NAN, NAN, NAN],
            [NAN, 7.0, NAN],
            [NAN, NAN, NAN],
        ]
    )
    expected = np.array(
        [
            [1.0, 1.0, 3.0],
            [1.0, 1.0, 3.0],
            [NAN, NAN, NAN],
            [7.0, 7.0, 7.0],
            [7.0, 7.0, 7.0],
        ]
    )
    np.testing.assert_array_equal(interpolate_background(d), expected)


def test_negative_and_infinite_values_are_missing_zero_is_an_estimate():
    d = np.array([[4.0, -1.0, np.inf, 0.0, -np.inf, 6.0]])
    np.testing.assert_array_equal(
        interpolate_background(d), np.array([[4.0, 0.0, 0.0, 0.0, 0.0, 6.0]])
    )


def test_no_estimate_stays_empty_and_the_input_is_not_changed():
    d = np.full((3, 4), np.nan, dtype=np.float32)
    assert np.isnan(interpolate_background(d)).all()
    e = np.array([[NAN, 2.0]], dtype=np.float32)
    interpolate_background(e)
    assert np.isnan(e[0, 0])
    with pytest.raises(ValueError, match=r"disparity_px must be an \(H, W\) array"):
        interpolate_background(np.ones(3))


@pytest.mark.parametrize("seed", range(4))
def test_matches_the_devkits_loops_on_sparse_random_maps(seed):
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.0, 80.0, (23, 31))
    d[rng.random(d.shape) < 0.8] = np.nan
    d[rng.integers(0, 23, 4)] = np.nan  # whole rows missing
    d[rng.random(d.shape) < 0.02] = -1.0
    np.testing.assert_array_equal(interpolate_background(d), devkit_loops(d))


def ramp(h: int = 40, w: int = 60) -> np.ndarray:
    """A ground truth of 10-69 px growing along each row (float32)."""
    return np.broadcast_to(np.arange(10.0, 10.0 + w, dtype=np.float32), (h, w)).copy()


def test_a_hundred_correct_pixels_score_a_high_d1_at_their_density():
    truth = ramp()
    n = truth.size
    flat = np.full(n, np.nan)
    chosen = np.random.default_rng(1).choice(n, 100, replace=False)
    flat[chosen] = truth.ravel()[chosen]
    disparity = flat.reshape(truth.shape)
    row = score_disparity(disparity, truth, np.zeros(truth.shape, bool))
    filled = devkit_loops(disparity)
    err = np.abs(filled - truth)
    n_out = int(np.count_nonzero(~((err <= 3.0) | (err <= 0.05 * truth))))
    assert row["all_n_outliers"] == n_out
    assert row["all_d1"] == n_out / n
    assert row["all_d1"] > 0.5
    assert row["all_density"] == 100 / n
    assert (row["all_d1_estimated"], row["all_n_outliers_estimated"]) == (0.0, 0)
    assert row["all_d1_with_missing"] == (n - 100) / n


def test_a_full_correct_map_scores_zero_and_pooling_sums_the_counts():
    truth = ramp()
    grain = np.zeros(truth.shape, bool)
    grain[:, :30] = True
    perfect = score_disparity(truth.astype(np.float64), truth, grain)
    assert (perfect["all_d1"], perfect["all_density"], perfect["grain_d1"]) == (0.0, 1.0, 0.0)
    holes = truth.astype(np.float64)
    holes[:, 40] = np.nan  # filled with column 39's smaller value: 1 px off, no outlier
    holes[5, 1:59] = np.nan  # filled with 10 px at most 58 px off: 55 outliers (> 3 px)
    second = score_disparity(holes, truth, grain)
    rows = [{"prediction": "missing", "disparity": "ok", **r} for r in (perfect, second)]
    pooled = summarise(rows, [])["disparity_pooled"]["all"]
    assert second["all_n_outliers"] == 55
    assert pooled["n_outliers"] == 55
    assert pooled["d1"] == 55 / (2 * truth.size)
    assert pooled["density"] == (2 * truth.size - 40 - 57) / (2 * truth.size)
    assert pooled["d1_estimated"] == 0.0
