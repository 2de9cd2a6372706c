"""Frame metrics: heightmap errors against ground truth, the neighbourhood MAE of seed
Eq. 6.11, the confidently-wrong verdict on a frame, and the stereo disparity metrics D1
(KITTI 2015) and bad-N (Middlebury v3).

All functions are pure and NaN-safe: inputs with nothing to score give NaN metrics (and
zero counts / coverage), never an exception or a numpy warning. Errors are prediction
minus truth (seed Eq. 6.12: e(x, y) = h(x, y) − h_benchmark(x, y)), so a positive bias
means the prediction is too high. Results are frozen dataclasses whose ``as_dict()`` is
JSON-ready (NaN written as None).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ipm_eval.metrics.records import json_ready

#: NMAD scale: 1.4826 · median|e − median e| estimates σ for normal errors (DEM accuracy
#: convention, Höhle & Höhle 2009).
NMAD_SCALE = 1.4826

#: Large-error threshold of ``share_over_15cm``, m (chosen: three IPM height steps).
LARGE_ERROR_M = 0.15

#: Slack on ``LARGE_ERROR_M`` and ``CONFIDENTLY_WRONG_MAE_M``, m. IPM heights are float32
#: multiples of 5 cm, so an error of exactly three steps arrives as 0.15000000596 m (0.15
#: over 0) or 0.14999999851 m (−0.10 over −0.25); 1 µm, above the half-ulp of two float32
#: heights up to 8 m (2 × 2.4e-7 m), keeps every one of them "not over 15 cm".
LARGE_ERROR_SLACK_M = 1e-6

#: MAE over which an ``active`` frame is confidently wrong, m (chosen: 15 cm, three IPM
#: height steps).
CONFIDENTLY_WRONG_MAE_M = 0.15

#: KITTI 2015 D1 outlier: |Δd| > 3 px and |Δd| > 5 % of the true disparity (devkit
#: ``disp_error``: ``E > tau(1) & E ./ abs(D_gt) > tau(2)``, tau = [3, 0.05]).
KITTI_D1_ABS_PX = 3.0
KITTI_D1_REL = 0.05


class _AsDict:
    def as_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict: NaN/inf → None, tuples → lists."""
        return json_ready(asdict(self))  # type: ignore[call-overload,no-any-return]


def _as_2d_pair(a: Any, b: Any, name_a: str, name_b: str) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"{name_a} must be a 2-D array, got shape {a.shape}")
    if b.shape != a.shape:
        raise ValueError(f"{name_b} must have the shape of {name_a} {a.shape}, got {b.shape}")
    return a, b


def _as_mask(mask: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    m = np.asarray(mask)
    if m.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {m.shape}")
    if m.dtype != bool:
        raise ValueError(f"{name} must be a bool array, got dtype {m.dtype}")
    return m


def height_error_map(pred_m: np.ndarray, truth_m: np.ndarray) -> np.ndarray:
    """Seed Eq. 6.12: e = h − h_benchmark per cell.

    pred_m, truth_m: (nx, ny) float, m, NaN = no value. Returns (nx, ny) float64, m, NaN
    where either is missing.
    """
    pred, truth = _as_2d_pair(pred_m, truth_m, "pred_m", "truth_m")
    return pred - truth


# -- heightmaps -----------------------------------------------------------------------------


@dataclass(frozen=True)
class HeightmapErrors(_AsDict):
    """Errors e = pred − truth over the cells both have a value for (the seen cells).

    mae_m, bias_m, rmse_m, nmad_m: m; NaN when no cell is seen. coverage: seen cells /
    truth cells, 0 when there are none. share_over_15cm: share of seen cells with
    |e| > 15 cm (NaN when none seen). n_cells: seen cells; n_truth_cells: truth cells.
    """

    mae_m: float
    bias_m: float
    rmse_m: float
    nmad_m: float
    coverage: float
    share_over_15cm: float
    n_cells: int
    n_truth_cells: int


def heightmap_errors(
    pred_m: np.ndarray, truth_m: np.ndarray, valid_truth: np.ndarray | None = None
) -> HeightmapErrors:
    """Error statistics of a predicted heightmap against the truth on the same grid.

    pred_m: (nx, ny) float, m, NaN = no prediction. truth_m: (nx, ny) float, m.
    valid_truth: (nx, ny) bool, cells where the truth counts; default: where truth_m is
    finite. truth_m must be finite wherever valid_truth is True.

    Coverage is the share of truth cells the prediction has a value for (ETH3D style:
    missing predictions lower coverage, they do not count as errors).
    """
    pred, truth = _as_2d_pair(pred_m, truth_m, "pred_m", "truth_m")
    if valid_truth is None:
        valid = np.isfinite(truth)
    else:
        valid = _as_mask(valid_truth, truth.shape, "valid_truth")
        if not np.all(np.isfinite(truth[valid])):
            raise ValueError("truth_m must be finite wherever valid_truth is True")
    seen = valid & np.isfinite(pred)
    n_truth = int(valid.sum())
    n = int(seen.sum())
    coverage = n / n_truth if n_truth else 0.0
    if n == 0:
        nan = float("nan")
        return HeightmapErrors(nan, nan, nan, nan, coverage, nan, 0, n_truth)
    e = pred[seen] - truth[seen]
    abs_e = np.abs(e)
    med = np.median(e)
    return HeightmapErrors(
        mae_m=float(abs_e.mean()),
        bias_m=float(e.mean()),
        rmse_m=float(np.sqrt(np.mean(e * e))),
        nmad_m=float(NMAD_SCALE * np.median(np.abs(e - med))),
        coverage=coverage,
        share_over_15cm=float(np.count_nonzero(abs_e > LARGE_ERROR_M + LARGE_ERROR_SLACK_M) / n),
        n_cells=n,
        n_truth_cells=n_truth,
    )


def confidently_wrong(status: str, mae_m: float) -> bool:
    """Whether a frame is *confidently wrong*: its IPM says ``active`` and its MAE
    (:attr:`HeightmapErrors.mae_m`) is over :data:`CONFIDENTLY_WRONG_MAE_M`, 15 cm.

    status: the IPM message's status. mae_m: m; NaN (no cell seen) is never wrong.

    The edge: an MAE of exactly three 5 cm steps is *not* confidently wrong. Float32
    heights make it arrive up to 5e-7 m either side of 0.15 (0.15000000596 m for 0.15 over
    0, 0.14999999851 m for −0.10 over −0.25; :data:`LARGE_ERROR_SLACK_M`), so "over" means
    more than 1 µm over, as for ``share_over_15cm``, and the verdict does not depend on
    which heights the steps lie between. One cell a step off moves an MAE over n seen
    cells by 0.05 / n m, over 80 µm for the 576 cells of the grid: three steps and one
    such step more is wrong, one less is not.
    """
    return status == "active" and bool(mae_m > CONFIDENTLY_WRONG_MAE_M + LARGE_ERROR_SLACK_M)


@dataclass(frozen=True)
class NeighbourhoodMAE(_AsDict):
    """Seed Eq. 6.11 around the auger.

    mae_m: m, NaN when no cell of the window is available. n_available: cells of the
    window where both prediction and truth have a value (the seed's N_available).
    n_window: cells of the window after clipping to the grid. impact_cell, p, q: inputs.
    """

    mae_m: float
    n_available: int
    n_window: int
    impact_cell: tuple[int, int]
    p: int
    q: int


def neighbourhood_mae(
    pred_m: np.ndarray, truth_m: np.ndarray, impact_cell: tuple[int, int], p: int, q: int
) -> NeighbourhoodMAE:
    """Mean absolute error in a (2p+1) × (2q+1) window around the auger (seed Eq. 6.11).

    MAE = Σ_{i=−p..p} Σ_{j=−q..q} |e(x_auger + w i, y_auger + w j)| / N_available, with e
    the error map of Eq. 6.12, w the grid cell width, p the half-size along the cart
    (longitudinal, first index) and q across it (lateral, second index); N_available is
    the number of visible cells. Here the window is clipped at the grid edges and only
    cells where both prediction and truth have a value enter the sum and N_available.

    pred_m, truth_m: (nx, ny) float, m, NaN = no value. impact_cell: (i, j) auger cell,
    inside the grid. p, q: non-negative ints, cells.
    """
    pred, truth = _as_2d_pair(pred_m, truth_m, "pred_m", "truth_m")
    for name, v in (("p", p), ("q", q)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ValueError(f"{name} must be a non-negative int (cells), got {v!r}")
    nx, ny = pred.shape
    try:
        i0, j0 = impact_cell
    except (TypeError, ValueError):
        raise ValueError(f"impact_cell must be (i, j), got {impact_cell!r}") from None
    if not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in (i0, j0)):
        raise ValueError(f"impact_cell must hold two ints, got {impact_cell!r}")
    if not (0 <= i0 < nx and 0 <= j0 < ny):
        raise ValueError(
            f"impact_cell must lie in the grid, 0 <= i < {nx} and 0 <= j < {ny}, got ({i0}, {j0})"
        )
    rows = slice(max(0, i0 - p), min(nx, i0 + p + 1))
    cols = slice(max(0, j0 - q), min(ny, j0 + q + 1))
    e = pred[rows, cols] - truth[rows, cols]
    ok = np.isfinite(e)
    n = int(ok.sum())
    mae = float(np.abs(e[ok]).sum() / n) if n else float("nan")
    return NeighbourhoodMAE(mae, n, int(e.size), (int(i0), int(j0)), int(p), int(q))


# -- stereo ---------------------------------------------------------------------------------


def _disparity_inputs(
    disp_pred: Any, disp_gt: Any, valid: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(|Δd| over GT pixels with an estimate, d_gt there, n_gt, has_estimate over GT)."""
    pred, gt = _as_2d_pair(disp_pred, disp_gt, "disp_pred", "disp_gt")
    if valid is None:
        gt_ok = np.isfinite(gt) & (gt > 0)
    else:
        gt_ok = _as_mask(valid, gt.shape, "valid")
        if not np.all(np.isfinite(gt[gt_ok])):
            raise ValueError("disp_gt must be finite wherever valid is True")
    has_est = np.isfinite(pred) & (np.nan_to_num(pred, nan=-1.0) >= 0)
    est = gt_ok & has_est
    err = np.abs(pred[est] - gt[est])
    return err, gt[est], gt_ok, has_est[gt_ok]


@dataclass(frozen=True)
class D1Result(_AsDict):
    """KITTI 2015 D1 over the valid ground-truth pixels.

    d1: outlier share among GT pixels that have an estimate. d1_with_missing: outliers
    plus missing estimates over all GT pixels (missing counted as outliers; KITTI instead
    interpolates them before scoring, which we do not). density: GT pixels with an
    estimate / GT pixels. epe_px: mean |Δd| over estimated GT pixels. Shares are NaN when
    their denominator is 0 (density then 0).
    """

    d1: float
    d1_with_missing: float
    density: float
    epe_px: float
    n_gt: int
    n_estimated: int
    n_outliers: int


def d1_all(disp_pred: np.ndarray, disp_gt: np.ndarray, valid: np.ndarray | None = None) -> D1Result:
    """KITTI D1: a pixel is an outlier if |Δd| > 3 px AND |Δd| > 5 % of d_gt.

    disp_pred: (H, W) float, px; NaN, ±inf or negative = no estimate. disp_gt: (H, W)
    float, px. valid: (H, W) bool, where the ground truth counts; default: where disp_gt
    is finite and > 0. For one image this is D1-all (all regions); pool counts over images
    for the KITTI figure.
    """
    err, gt, gt_ok, has_est = _disparity_inputs(disp_pred, disp_gt, valid)
    n_gt = int(gt_ok.sum())
    n_est = int(has_est.sum())
    n_out = int(np.count_nonzero((err > KITTI_D1_ABS_PX) & (err > KITTI_D1_REL * np.abs(gt))))
    nan = float("nan")
    return D1Result(
        d1=n_out / n_est if n_est else nan,
        d1_with_missing=(n_out + n_gt - n_est) / n_gt if n_gt else nan,
        density=n_est / n_gt if n_gt else 0.0,
        epe_px=float(err.mean()) if n_est else nan,
        n_gt=n_gt,
        n_estimated=n_est,
        n_outliers=n_out,
    )


@dataclass(frozen=True)
class BadNResult(_AsDict):
    """Middlebury v3 bad-T over the valid ground-truth pixels.

    bad: share of valid estimates with |Δd| > T. invalid: share of GT pixels without an
    estimate. totbad: (bad estimates + invalid) / GT pixels. avgerr_px: mean |Δd| over
    valid estimates. threshold_px: T. Shares NaN when their denominator is 0.
    """

    threshold_px: float
    bad: float
    invalid: float
    totbad: float
    avgerr_px: float
    n_gt: int
    n_estimated: int
    n_bad: int


def bad_n(
    disp_pred: np.ndarray,
    disp_gt: np.ndarray,
    valid: np.ndarray | None,
    threshold_px: float,
) -> BadNResult:
    """Middlebury bad-T: share of valid estimates with |Δd| > ``threshold_px``.

    disp_pred: (H, W) float, px; NaN, ±inf or negative = no estimate (counted in
    ``invalid`` and in ``totbad``, not in ``bad``). disp_gt: (H, W) float, px. valid:
    (H, W) bool or None (default: disp_gt finite and > 0). threshold_px: T > 0, px
    (Middlebury uses 0.5, 1, 2, 4).
    """
    t = float(threshold_px)
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"threshold_px must be a finite positive number of px, got {threshold_px}")
    err, _, gt_ok, has_est = _disparity_inputs(disp_pred, disp_gt, valid)
    n_gt = int(gt_ok.sum())
    n_est = int(has_est.sum())
    n_bad = int(np.count_nonzero(err > t))
    nan = float("nan")
    return BadNResult(
        threshold_px=t,
        bad=n_bad / n_est if n_est else nan,
        invalid=(n_gt - n_est) / n_gt if n_gt else nan,
        totbad=(n_bad + n_gt - n_est) / n_gt if n_gt else nan,
        avgerr_px=float(err.mean()) if n_est else nan,
        n_gt=n_gt,
        n_estimated=n_est,
        n_bad=n_bad,
    )
