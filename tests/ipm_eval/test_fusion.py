"""Fusion of the grain fill model with IPM frames (seed chapter 6): initial profile
(Eq. 6.1–6.4), overall height correction (Eq. 6.5–6.6), flow-rate estimation
(Eq. 6.7–6.10), and the guards at the edges."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ipm_eval.fusion.estimator import (
    FusionConfig,
    FusionEstimator,
    GrowthFit,
    ModelOnlyEstimator,
    blend_flow,
    fit_growth_rate,
    flow_confidence,
)
from ipm_eval.fusion.profile import (
    find_peaks,
    initial_profile,
    ipm_cell_centres,
    ipm_floor_m,
    pile_envelope,
)
from ipm_eval.metrics.errors import neighbourhood_mae
from ipm_eval.perception.ipm_output import HEIGHT_STEP_M, IPMOutput, IPMStatus, impact_cell_of
from scenes import CartSpec, GrainFillModel, GrainSpec, Heightmap
from scenes.heightmap import IPM_GRID_SHAPE

#: Coarse predictor cell for speed, m (the fill model's grid at 2 × the seed's 8.5 cm).
CELL_M = 0.17
#: Perception period, s (5 Hz, seed section 5.2.1).
DT_S = 0.2
#: Worst quantisation error of one IPM height, m (half a 5 cm step).
Q_HALF_M = 0.5 * HEIGHT_STEP_M

CART = CartSpec(jostle_sigma_m=0.0)  # flat floor, 8.5 m × 3.5 m × 1.8 m
GRAIN = GrainSpec()  # shelled corn, 23°
CONFIG = FusionConfig(cell_m=CELL_M, jostle_sigma_m=0.0)
#: Boot over the near side: with a 0.5 m fill the stream lands about 0.85 m inside the
#: near rim (the IPM cell column j = 2).
BOOT_NEAR = (0.0, -2.0, 3.85)
#: Boot whose stream lands near the cart's centre line on a 0.8 m fill.
BOOT_CENTRE = (0.0, -0.9, 3.85)


def level_model(level_m: float, cell_m: float = CELL_M) -> GrainFillModel:
    model = GrainFillModel(CART, GRAIN, cell_m=cell_m, jostle_sigma_m=0.0)
    floor = model.floor
    model.reset(
        Heightmap(floor.origin_xy_m, floor.cell_xy_m, np.maximum(floor.z, level_m), floor.valid)
    )
    return model


def observe(
    surface: Heightmap, t_s: float, status: IPMStatus = "active", hide: np.ndarray | None = None
) -> IPMOutput:
    """A perfect IPM frame of ``surface`` with the cells in ``hide`` ((32, 18) bool) unseen."""
    frame = IPMOutput.from_heightmap(surface, CART, "active", t_s)
    h = frame.heights_m.astype(np.float64)
    if hide is not None:
        h[hide] = np.nan
    return IPMOutput(h, None, status, t_s)


def truth_ipm(surface: Heightmap) -> np.ndarray:
    """(32, 18) float64 rim-relative truth on the IPM grid, not quantised."""
    grid = surface.to_ipm_grid(CART.length_m, CART.width_m)
    return grid.z.astype(np.float64) - CART.rim_z_m


def far_half() -> np.ndarray:
    hide = np.zeros(IPM_GRID_SHAPE, dtype=bool)
    hide[:, 9:] = True
    return hide


def slope_error_bound(n: int, spacing_m: float) -> float:
    """Worst least-squares slope error of n equally spaced samples each off by at most
    half a quantisation step: (q/2) Σ|t − t̄| / Σ(t − t̄)²."""
    t = spacing_m * np.arange(n)
    d = t - t.mean()
    return Q_HALF_M * float(np.abs(d).sum() / np.dot(d, d))


# -- Eq. 6.1–6.4: initial profile ---------------------------------------------------------


def test_single_cone_recovers_peak_and_repose_angle():
    # A 2.5 m³ cone poured with the fill model (slope tan 23° by construction) at a
    # known point on the empty floor of a fine grid.
    apex_xy = (1.0, 0.0)
    truth = GrainFillModel(CART, GRAIN, cell_m=0.085, jostle_sigma_m=0.0)
    truth.pour(apex_xy, 2.5)
    frame = observe(truth.heightmap, 0.0)
    prof = initial_profile(frame.heights_m, CART, GRAIN)

    # The peak: the cell holding the apex, or a neighbour (the cell mean next to the apex
    # can tie with the apex cell after 5 cm quantisation).
    apex_cell = impact_cell_of(apex_xy, CART)
    assert apex_cell is not None
    assert len(prof.peaks) >= 1
    dist = np.abs(prof.peaks - np.array(apex_cell)).max(axis=1)
    assert dist.min() <= 1, f"peaks {prof.peaks.tolist()} miss the apex cell {apex_cell}"
    assert dist.max() <= 1, f"spurious peaks {prof.peaks.tolist()} (apex {apex_cell})"

    # The angle: the central cross-section runs from the apex to a side wall, 9 cells of
    # 0.194 m; the bound is the worst quantisation error of that fit plus one cell's
    # curvature at the apex (the apex cell's mean is below the cone: ≤ 0.5° here).
    alpha = math.radians(GRAIN.angle_of_repose_deg)
    dk = slope_error_bound(9, CART.width_m / 18)
    tol = dk / (1.0 + math.tan(alpha) ** 2) + math.radians(0.5)
    assert abs(prof.fitted_angle_rad - alpha) <= tol, (
        f"fitted {math.degrees(prof.fitted_angle_rad):.2f}° vs 23° ± {math.degrees(tol):.2f}°"
    )
    assert prof.piling_angle_rad <= alpha + 1e-12  # clipped to the angle of repose
    assert np.all(np.isfinite(prof.heights_m))


@settings(max_examples=25, deadline=None)
@given(
    row=st.integers(3, 28),
    apex_y=st.floats(-0.5, 0.5),
    alpha_deg=st.floats(12.0, 23.0),
)
def test_analytic_cone_angle_over_a_range(row, apex_y, alpha_deg):
    # An analytic cone sampled at the IPM cell centres, apex on row ``row``, tall enough
    # to stand above the floor everywhere: the far wall is at least 1.25 m (6.4 cells)
    # from the apex, so the fitted stretch holds at least 7 cells. Bound: the worst
    # quantisation error of a 7-point fit, plus 0.5° for the apex cell (which sits up to
    # half a cell off the apex, on the near flank).
    x, y = ipm_cell_centres(CART)
    tan_a = math.tan(math.radians(alpha_deg))
    h = -0.2 - np.hypot(x[:, None] - x[row], y[None, :] - apex_y) * tan_a
    prof = initial_profile(IPMOutput(h, None, "active", 0.0).heights_m, CART, GRAIN)
    dk = slope_error_bound(7, CART.width_m / 18)
    tol = dk / (1.0 + tan_a**2) + math.radians(0.5)
    assert abs(prof.fitted_angle_rad - math.radians(alpha_deg)) <= tol, (
        math.degrees(prof.fitted_angle_rad),
        math.degrees(tol),
    )
    assert np.abs(prof.peaks[:, 0] - row).max() <= 1


def test_single_cone_hidden_half_reconstructed():
    truth = GrainFillModel(CART, GRAIN, cell_m=0.085, jostle_sigma_m=0.0)
    truth.pour((0.0, -0.8), 2.0)
    hide = far_half()
    frame = observe(truth.heightmap, 0.0, hide=hide)
    prof = initial_profile(frame.heights_m, CART, GRAIN)
    err = prof.heights_m - truth_ipm(truth.heightmap)
    # Seen cells are the measurement (error = quantisation only).
    assert np.abs(err[~hide]).max() <= Q_HALF_M + 1e-6
    # Hidden cells: the cone from the quantised peak; peak height ± q/2 and the apex
    # position within a cell (half a cell diagonal times tan α) bound the error, plus the
    # angle error times the run (at most the cart width).
    half_diag = 0.5 * math.hypot(CART.length_m / 32, CART.width_m / 18)
    tan_a = math.tan(math.radians(GRAIN.angle_of_repose_deg))
    dtan = abs(math.tan(prof.piling_angle_rad) - tan_a)
    bound = Q_HALF_M + half_diag * tan_a + dtan * CART.width_m
    assert np.abs(err[hide]).max() <= bound, f"{np.abs(err[hide]).max():.3f} > {bound:.3f} m"


def test_two_piles_merge_per_eq_6_4():
    # Two analytic cones at 20° (below the 23° repose) on the IPM grid, far half hidden.
    x, y = ipm_cell_centres(CART)
    floor = ipm_floor_m(CART)
    tan_a = math.tan(math.radians(20.0))
    apexes = [(-2.4, -0.6, -0.3), (2.1, -0.7, -0.5)]  # x, y, height rel. to the rim (m)
    truth = floor.copy()
    for ax, ay, ah in apexes:
        truth = np.maximum(truth, ah - np.hypot(x[:, None] - ax, y[None, :] - ay) * tan_a)
    hide = far_half()
    h = truth.copy()
    h[hide] = np.nan
    frame = IPMOutput(h, None, "active", 0.0)
    prof = initial_profile(frame.heights_m, CART, GRAIN)

    # Peaks: each apex has a peak within one cell, and no peak is elsewhere.
    for ax, ay, _ in apexes:
        cell = np.array(impact_cell_of((ax, ay), CART))
        assert np.abs(prof.peaks - cell).max(axis=1).min() <= 1
    near = [
        np.abs(prof.peaks - np.array(impact_cell_of(a[:2], CART))).max(axis=1) <= 1 for a in apexes
    ]
    assert np.all(near[0] | near[1]), prof.peaks.tolist()

    # Eq. 6.4 exactly: the measurement where seen, the envelope of Eq. 6.2 elsewhere.
    seen = np.isfinite(frame.heights_m)
    np.testing.assert_array_equal(prof.heights_m[seen], frame.heights_m[seen])
    np.testing.assert_array_equal(prof.heights_m[~seen], prof.piles_m[~seen])
    peaks = prof.peaks
    expected = pile_envelope(
        frame.heights_m[peaks[:, 0], peaks[:, 1]].astype(np.float64),
        np.stack([x[peaks[:, 0]], y[peaks[:, 1]]], axis=1),
        math.tan(prof.piling_angle_rad),
        x,
        y,
        floor,
    )
    np.testing.assert_allclose(prof.piles_m, expected, atol=1e-12)
    # The merged hidden half follows the max of both cones (Eq. 6.2), within the bound of
    # the single-cone test.
    half_diag = 0.5 * math.hypot(CART.length_m / 32, CART.width_m / 18)
    dtan = abs(math.tan(prof.piling_angle_rad) - tan_a)
    bound = Q_HALF_M + half_diag * tan_a + dtan * CART.width_m
    err = np.abs(prof.heights_m - truth)[hide]
    assert err.max() <= bound, f"{err.max():.3f} > {bound:.3f} m"
    # Both cones shape the hidden half: the cell behind each apex is that cone's height.
    for ax, ay, ah in apexes:
        i = impact_cell_of((ax, ay), CART)
        assert i is not None
        j_far = 12
        want = ah - math.hypot(x[i[0]] - ax, y[j_far] - ay) * tan_a
        assert abs(prof.heights_m[i[0], j_far] - want) <= bound


def test_no_peak_gives_cart_floor_where_hidden():
    # A surface rising monotonically to the far wall, seen from j = 6 on, has no peak
    # off the grid edge; the hidden near part is left at the floor. The slope, 0.3, rises
    # 5.8 cm per 19.4 cm cell: more than one 5 cm step, so quantisation leaves no
    # plateau (a plateau's cells would be peaks).
    _, y = ipm_cell_centres(CART)
    h = np.broadcast_to(-1.5 + 0.3 * (y - y[0]), IPM_GRID_SHAPE).copy()
    h[:, :6] = np.nan
    assert len(find_peaks(h)) == 0
    prof = initial_profile(IPMOutput(h, None, "active", 0.0).heights_m, CART, GRAIN)
    np.testing.assert_allclose(prof.heights_m[:, :6], ipm_floor_m(CART)[:, :6])


# -- Eq. 6.5–6.6: overall height correction -----------------------------------------------


@settings(max_examples=6, deadline=None)
@given(steps=st.integers(-6, 3).filter(lambda k: k != 0))
def test_height_correction_of_constant_offset_converges(steps):
    # The model starts at 0.8 m; the cart then reads 0.8 m + k · 5 cm everywhere. No
    # auger flow: only Eq. 6.5 changes the model. With a = kp Δt = 0.1 and b = kd = 0.02
    # the error obeys e' = 0.88 e + 0.02 e_prev: roots 0.902 and −0.022, so after 75
    # frames it is below 0.902^75 ≈ 5e-4 of the offset and can flip sign by at most
    # ~2.5 % of the offset once (the small negative root).
    offset = steps * HEIGHT_STEP_M
    start = level_model(0.8)
    seen_true = level_model(0.8 + offset)
    est = FusionEstimator(CART, GRAIN, 0.0, CONFIG)
    est.update(0.0, observe(start.heightmap, 0.0), BOOT_CENTRE, False)
    v0 = est.model.grain_volume_m3
    dh, added = [], 0.0
    for k in range(1, 76):
        e = est.update(k * DT_S, observe(seen_true.heightmap, k * DT_S), BOOT_CENTRE, True)
        dh.append(e.correction_m)
        added += e.correction_m3
    dh_arr = np.asarray(dh)
    assert abs(dh_arr[0] - offset) < 0.01

    # The response lies between the ideal loop (loop gain g = 1: every corrected m³
    # changes the visible mean by 1 / A_visible) and one with g = 0.9 (the predictor's
    # grid reaches 3.5 cm past each side wall of the IPM grid, which is 2 % of the area).
    def envelope(g: float) -> np.ndarray:
        a, b = g * CONFIG.height_kp_per_s * DT_S, g * CONFIG.height_kd
        e = [offset, (1.0 - a) * offset]  # the first correction has no derivative yet
        while len(e) < len(dh_arr):
            e.append((1.0 - a - b) * e[-1] + b * e[-2])
        return np.abs(np.asarray(e))

    assert np.all(np.abs(dh_arr) >= envelope(1.0) - 2e-3), np.abs(dh_arr)[:10]
    assert np.all(np.abs(dh_arr) <= envelope(0.9) + 2e-3), np.abs(dh_arr)[:10]
    assert abs(dh_arr[-1]) <= 0.01 * abs(offset) + 2e-3, dh_arr[-5:]
    overshoot = float(np.max(-np.sign(offset) * dh_arr))
    assert overshoot <= 0.03 * abs(offset) + 1e-3, f"overshoot {overshoot:.4f} m"
    # Mass: the model changed by exactly the volume the correction fed it.
    assert est.model.grain_volume_m3 - v0 == pytest.approx(added, abs=1e-4)
    assert np.mean(est.predicted_ipm_m() - truth_ipm(seen_true.heightmap)) == pytest.approx(
        0.0, abs=0.01
    )


# -- the whole loop ------------------------------------------------------------------------


def run_unload(
    true_flow: float,
    est_flow: float,
    duration_s: float,
    truth_cell_m: float = 0.085,
    hide: np.ndarray | None = None,
    outage: tuple[float, float] | None = None,
    flip: bool = False,
):
    """Pour with the fill model at the true flow from BOOT_NEAR and feed perfect IPM frames
    of the truth to a fusion and a model-only estimator (both with ``est_flow``). One
    second of auger-off frames first. Returns per-frame rows (time since the auger
    started, the truth, the fusion estimate, the model-only estimate, the frame, the
    truth's impact point)."""
    truth = level_model(0.5, truth_cell_m)
    fusion = FusionEstimator(CART, GRAIN, est_flow, CONFIG)
    model_only = ModelOnlyEstimator(CART, GRAIN, est_flow, CONFIG)
    rows = []
    n_off = 5
    for k in range(n_off + round(duration_s / DT_S) + 1):
        t = k * DT_S
        on = k > n_off
        if on:
            truth.step(BOOT_NEAR, true_flow, DT_S)
        t_on = t - n_off * DT_S
        status: IPMStatus = "active"
        if outage is not None and outage[0] < t_on < outage[1]:
            status = "not_ready"
        if flip and k % 2:
            status = "not_ready"
        frame = observe(truth.heightmap, t, status, hide)
        f = fusion.update(t, frame, BOOT_NEAR, on)
        m = model_only.update(t, frame, BOOT_NEAR, on)
        rows.append((t_on, truth, f, m, frame, truth.impact_point(BOOT_NEAR)))
    return rows, truth, fusion, model_only


def expected_confidence(frames: list[IPMOutput], impact_xy_m: tuple[float, float]) -> float:
    """r of Eq. 6.9 recomputed from the frames of one dwell: ρ² n / (n + n₀) of the mean
    seen height in the impact window (``impact_window_cells`` around the cell of
    ``impact_xy_m``) against time, over the active frames."""
    cell = impact_cell_of(impact_xy_m, CART)
    assert cell is not None
    p, q = CONFIG.impact_window_cells
    window = (
        slice(max(cell[0] - p, 0), cell[0] + p + 1),
        slice(max(cell[1] - q, 0), cell[1] + q + 1),
    )
    active = [f for f in frames if f.status == "active" and f.mask[window].any()]
    t = np.array([f.timestamp_s for f in active])
    h = np.array([np.nanmean(f.heights_m[window].astype(np.float64)) for f in active])
    rho = float(np.corrcoef(t, h)[0, 1])
    n = len(active)
    return max(rho, 0.0) ** 2 * n / (n + CONFIG.confidence_half_samples)


def assert_flow_estimated(
    flow_m3s: float, confidence: float, expected_r: float, prior_m3s: float, q_m3s: float
) -> None:
    """The estimate carries the expected confidence r, above 0.7 (so the bound below is
    under half the prior's offset), and by Eq. 6.9 lies within (1 − r)·|prior − q| +
    r·0.05 q of q: the measurement term k̂_h / (dH/dV) is within 5 % of the true flow."""
    assert confidence == pytest.approx(expected_r, rel=1e-6)
    assert confidence > 0.7, confidence
    bound = (1.0 - confidence) * abs(prior_m3s - q_m3s) + confidence * 0.05 * q_m3s
    assert abs(flow_m3s - q_m3s) <= bound, (flow_m3s / q_m3s, bound / q_m3s)


def window_mae(pred: np.ndarray, truth: GrainFillModel) -> float:
    cell = impact_cell_of(truth.impact_point(BOOT_NEAR), CART)
    assert cell is not None
    return neighbourhood_mae(pred, truth_ipm(truth.heightmap), cell, 2, 2).mae_m


def test_perfect_observations_track_truth():
    q = 0.12  # m³/s (3.4 bu/s)
    prior = 0.85 * q
    rows, truth, fusion, _ = run_unload(q, prior, 20.0, truth_cell_m=CELL_M)
    last = rows[-1][2]
    err = last.heights_m - truth_ipm(truth.heightmap)
    assert last.initialised
    assert np.all(np.isfinite(last.heights_m))
    # Same physics and grid as the truth: what is left is quantisation (± 2.5 cm per cell,
    # in the initial profile and in the measurements the correction averages).
    assert np.abs(err).mean() < 0.02, np.abs(err).mean()
    assert window_mae(last.heights_m, truth) < 0.03
    assert fusion.model.grain_volume_m3 == pytest.approx(truth.grain_volume_m3, rel=0.01)
    # The flow starts 15 % low; one dwell from the first auger-on frame to the end, every
    # frame seen. The measurement term is 3.5 % low here (dH/dV after two fixed-point
    # iterations from the low prior, and 5 cm quantisation), within the 5 % bound.
    dwell = [r for r in rows if r[0] > 0.0]
    r_expected = expected_confidence([r[4] for r in dwell], dwell[0][5])
    assert_flow_estimated(last.flow_m3s, last.flow_confidence, r_expected, prior, q)


def test_biased_initial_flow_is_corrected():
    # +15 % initial flow, far half of the cart unseen, and perception lost from 20 s to
    # 30 s of unloading (after the 10 s dwell): the flow estimate must take over.
    q = 0.12
    rows, truth, fusion, _ = run_unload(q, 1.15 * q, 34.0, hide=far_half(), outage=(20.0, 30.0))
    flows = np.array([r[2].flow_m3s for r in rows])
    t_on = np.array([r[0] for r in rows])
    # Not used before the dwell is complete (seed 6.2.3: 10 s at one place).
    assert np.all(flows[t_on < CONFIG.dwell_s] == pytest.approx(1.15 * q))
    # Afterwards every estimate is nearer the truth than the prior, and it ends less than
    # half the initial bias off. What is left: (1 − r) ≈ 0.14 of the prior's 15 % (Eq. 6.9)
    # plus ~3 % from the predictor's coarser grid (its interior is 3.57 m wide, the
    # truth's 3.485 m, so the same volume rises less near the near wall).
    after = flows[t_on >= CONFIG.dwell_s + DT_S] / q
    assert len(after) > 0
    assert np.all(np.abs(after - 1.0) < 0.10), after.round(3)
    assert abs(after[-1] - 1.0) < 0.075, after.round(3)
    assert rows[-1][2].flow_confidence > 0.8
    mae_f = window_mae(rows[-1][2].heights_m, truth)
    mae_m = window_mae(rows[-1][3].heights_m, truth)
    assert mae_f < mae_m, (mae_f, mae_m)

    # Volume gained since the auger started: model-only overshoots by the 15 % bias,
    # fusion tracks the truth (each against its own grid's start volume).
    def gained(r0, r1, floor):
        return r1.heightmap.volume_m3(floor) - r0.heightmap.volume_m3(floor)

    start = rows[5]
    g_true = truth.grain_volume_m3 - level_model(0.5, truth.cell_m).grain_volume_m3
    floor = fusion.model.floor.z
    g_fusion = gained(start[2], rows[-1][2], floor)
    g_model = gained(start[3], rows[-1][3], floor)
    assert g_model / g_true == pytest.approx(1.15, abs=0.02)
    assert abs(g_fusion / g_true - 1.0) < 0.5 * abs(g_model / g_true - 1.0)


def test_model_only_never_corrects_and_conserves_mass():
    q = 0.1
    rows, _truth, _fusion, model_only = run_unload(0.8 * q, q, 10.0, truth_cell_m=CELL_M)
    assert all(r[3].correction_m3 == 0.0 and r[3].flow_m3s == q for r in rows)
    start = rows[5][3].heightmap.volume_m3(model_only.model.floor.z)
    end = rows[-1][3].heightmap.volume_m3(model_only.model.floor.z)
    # 10 s at q, nothing spilled (the cone stays inside), float32 surface rounding only.
    assert model_only.model.spilled_m3 == 0.0
    assert end - start == pytest.approx(q * 10.0, rel=1e-4)


def test_runs_are_deterministic():
    a = run_unload(0.12, 0.138, 12.0, hide=far_half())[0]
    b = run_unload(0.12, 0.138, 12.0, hide=far_half())[0]
    for step, (ra, rb) in enumerate(zip(a, b, strict=True)):
        assert np.array_equal(ra[2].heights_m, rb[2].heights_m), f"step {step}"
        assert ra[2].flow_m3s == rb[2].flow_m3s, f"step {step}"


# -- guards ---------------------------------------------------------------------------------


def assert_sane(e, est: FusionEstimator) -> None:
    assert e.heights_m.shape == IPM_GRID_SHAPE
    assert np.all(np.isfinite(e.heights_m))
    lo, hi = est.flow_limits_m3s
    assert math.isfinite(e.flow_m3s)
    assert lo <= e.flow_m3s <= hi
    assert math.isfinite(e.correction_m)
    assert math.isfinite(e.correction_m3)


def test_guard_active_frame_with_no_visible_cell():
    est = FusionEstimator(CART, GRAIN, 0.1, CONFIG)
    blank = IPMOutput(np.full(IPM_GRID_SHAPE, np.nan), None, "active", 0.0)
    e = est.update(0.0, blank, BOOT_NEAR, False)
    assert not e.initialised
    np.testing.assert_allclose(e.heights_m, -CART.depth_m)  # the empty cart, no NaN
    assert_sane(e, est)
    truth = level_model(0.5)
    est.update(0.2, observe(truth.heightmap, 0.2), BOOT_NEAR, False)
    for k in range(2, 80):
        t = k * DT_S
        blank = IPMOutput(np.full(IPM_GRID_SHAPE, np.nan), None, "active", t)
        e = est.update(t, blank, BOOT_NEAR, True)
        assert e.correction_m == 0.0
        assert_sane(e, est)
    assert e.initialised
    assert e.flow_m3s == 0.1


def test_guard_constant_time_vector_in_flow_fit():
    fit = fit_growth_rate(np.full(20, 3.0), np.linspace(0.0, 1.0, 20))
    assert fit == GrowthFit(0.0, 0.0, 20)
    assert flow_confidence(fit, 10.0) == 0.0
    assert blend_flow(fit.slope_m_per_s, 0.05, 0.0, 0.1) == 0.1
    assert fit_growth_rate(np.array([]), np.array([])) == GrowthFit(0.0, 0.0, 0)
    # Through the estimator: many frames at one time stamp pour nothing and fit nothing.
    est = FusionEstimator(CART, GRAIN, 0.1, CONFIG)
    truth = level_model(0.5)
    v0 = None
    for _ in range(60):
        e = est.update(5.0, observe(truth.heightmap, 5.0), BOOT_NEAR, True)
        v0 = est.model.grain_volume_m3 if v0 is None else v0
        assert_sane(e, est)
    assert e.flow_m3s == 0.1
    assert e.flow_confidence == 0.0
    assert est.model.grain_volume_m3 == pytest.approx(v0, abs=1e-3)
    with pytest.raises(ValueError, match="t_s must not go back"):
        est.update(4.0, None, BOOT_NEAR, True)


@pytest.mark.parametrize("case", ["spilling", "flat"])
def test_guard_no_height_change_while_pouring(case):
    # spilling: the boot stands off the cart, all grain lands outside (dH/dV = 0);
    # flat: the measurement shows no growth at all while the model pours (k_h = 0).
    boot = (0.0, -6.0, 3.85) if case == "spilling" else BOOT_NEAR
    truth = level_model(0.5)
    est = FusionEstimator(CART, GRAIN, 0.1, CONFIG)
    for k in range(100):
        t = k * DT_S
        e = est.update(t, observe(truth.heightmap, t), boot, k > 0)
        assert_sane(e, est)
    assert e.dwell_s >= CONFIG.dwell_s
    assert e.flow_m3s == 0.1
    assert e.flow_confidence == 0.0


@settings(max_examples=4, deadline=None)
@given(phase=st.integers(0, 1))
def test_guard_status_flipping_every_frame(phase):
    """Every other frame not ready: the flow estimate is fitted from the active frames
    alone (its confidence counts only them) and moves the 15 % high prior toward the true
    flow as Eq. 6.9 says."""
    q = 0.12
    prior = 1.15 * q
    truth = level_model(0.5)
    est = FusionEstimator(CART, GRAIN, prior, CONFIG)
    frames: list[IPMOutput] = []
    impact_xy = None
    for k in range(100):
        t = k * DT_S
        on = k > 2
        if on:
            truth.step(BOOT_NEAR, q, DT_S)
        status = "active" if (k + phase) % 2 == 0 else "not_ready"
        frame = observe(truth.heightmap, t, status)
        e = est.update(t, frame, BOOT_NEAR, on)
        assert_sane(e, est)
        if on:
            impact_xy = truth.impact_point(BOOT_NEAR) if impact_xy is None else impact_xy
            frames.append(frame)
    assert e.initialised
    assert impact_xy is not None
    # 48 or 49 active frames in the dwell; the measurement term is within 1.3 % of q.
    assert sum(f.status == "active" for f in frames) == 48 + phase
    assert_flow_estimated(
        e.flow_m3s, e.flow_confidence, expected_confidence(frames, impact_xy), prior, q
    )


def test_guard_none_and_not_ready_only_predict():
    est = FusionEstimator(CART, GRAIN, 0.1, CONFIG)
    truth = level_model(0.5)
    est.update(0.0, observe(truth.heightmap, 0.0), BOOT_NEAR, False)
    v0 = est.model.grain_volume_m3
    for k in range(1, 11):
        t = k * DT_S
        frame = None if k % 2 else observe(truth.heightmap, t, "not_ready")
        e = est.update(t, frame, BOOT_NEAR, True)
        assert e.correction_m3 == 0.0
        assert_sane(e, est)
    assert est.model.grain_volume_m3 - v0 == pytest.approx(0.1 * 10 * DT_S, rel=1e-4)


# -- configuration --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rate_hz": 0.0}, r"rate_hz must be in \(0.0, 100.0\] Hz, got 0.0"),
        ({"dwell_s": -1.0}, r"dwell_s must be in \(0.0, 600.0\] s, got -1.0"),
        ({"height_kp_per_s": -0.1}, r"height_kp_per_s must be in \[0.0, inf\] 1/s, got -0.1"),
        ({"height_kp_per_s": 5.0}, r"height_kp_per_s / rate_hz \+ 2 height_kd must be < 1"),
        ({"cell_m": 2.0}, r"cell_m must be in \[0.005, 1.0\] m, got 2.0"),
        ({"flow_bounds": (1.2, 2.0)}, r"flow_bounds must be \(lo, hi\), 0 < lo <= 1"),
        ({"impact_window_cells": (1, 9)}, r"impact_window_cells must be \(p, q\)"),
        ({"rate_hz": float("nan")}, r"rate_hz must be a finite number, got nan"),
    ],
)
def test_config_errors_name_parameter_range_and_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FusionConfig(**kwargs)


def test_estimator_rejects_bad_inputs():
    with pytest.raises(ValueError, match="initial_flow_m3s must be >= 0"):
        FusionEstimator(CART, GRAIN, -0.1, CONFIG)
    est = FusionEstimator(CART, GRAIN, 0.1, CONFIG)
    with pytest.raises(ValueError, match="boot_xyz_cart_m must be three finite"):
        est.update(0.0, None, (0.0, float("nan"), 3.0), True)
    with pytest.raises(ValueError, match="t_s must be finite"):
        est.update(float("inf"), None, BOOT_NEAR, True)


def test_model_factory_state_is_the_prior():
    est = FusionEstimator(CART, GRAIN, 0.1, CONFIG, model_factory=lambda: level_model(0.6))
    e = est.update(0.0, None, BOOT_NEAR, False)
    assert not e.initialised
    np.testing.assert_allclose(e.heights_m, 0.6 - CART.rim_z_m, atol=1e-6)


def test_auger_off_reports_seen_cells_directly():
    # Seed 6.2: with the auger off the measurement is used where seen; the predictor keeps
    # its own surface (no re-initialisation once the auger has run).
    truth = level_model(0.5)
    est = FusionEstimator(CART, GRAIN, 0.1, CONFIG)
    est.update(0.0, observe(truth.heightmap, 0.0), BOOT_NEAR, False)
    est.update(0.2, observe(truth.heightmap, 0.2), BOOT_NEAR, True)
    frame = observe(truth.heightmap, 0.4)
    h = frame.heights_m.astype(np.float64)
    h[:, 9:] = np.nan
    h[20, 4] += 0.3
    msg = IPMOutput(h, None, "active", 0.4)
    e = est.update(0.4, msg, BOOT_NEAR, False)
    seen = msg.mask
    np.testing.assert_array_equal(e.heights_m[seen], msg.heights_m[seen])
    np.testing.assert_allclose(e.heights_m[~seen], est.predicted_ipm_m()[~seen])
