"""Fill strategy against the seed's definitions (Eq. 4.1, 5.6-5.8, sections 4.1.1, 5.2.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ipm_eval.control.fill_strategy import (
    FillController,
    FillStrategyConfig,
    row_metrics,
    row_of_cells,
    shape_heights,
)
from scenes.specs import CartSpec

CART = CartSpec(length_m=8.5, width_m=3.5)  # Parker 1348 inside
NX, NY = 32, 18
TAN23 = math.tan(math.radians(23.0))


def rows_grid(row_values: list[float], n_rows: int) -> np.ndarray:
    """(32, 18) heights with every cell of row r at row_values[r]."""
    rows = row_of_cells(n_rows)
    return np.repeat(np.asarray(row_values, float)[rows][:, None], NY, axis=1)


def cone_heights(edge_m: float, j_impact: float, d_m: float, tan_repose: float) -> np.ndarray:
    """(32, 18) heights of a heap poured along column ``j_impact``: across the cart each line
    falls ``tan_repose`` per metre either side of its crest at y = j_impact · d, and stands
    at ``edge_m`` in the near-rim column (j = 0, y = 0)."""
    y_m = d_m * np.arange(NY)
    crest_m = edge_m + j_impact * d_m * tan_repose
    return np.tile(crest_m - np.abs(y_m - j_impact * d_m) * tan_repose, (NX, 1))


def controller(**kw: object) -> FillController:
    cfg = dict(metric="mean", n_rows=9, target_m=-0.3)
    cfg.update(kw)
    return FillController(FillStrategyConfig(**cfg), CART)  # type: ignore[arg-type]


# -- rows and metrics ------------------------------------------------------------------------


@given(st.integers(3, 32))
def test_rows_partition_the_cells_in_order(n_rows: int) -> None:
    rows = row_of_cells(n_rows)
    assert rows[0] == 0
    assert rows[-1] == n_rows - 1
    assert np.all(np.diff(rows) >= 0)
    assert set(rows.tolist()) == set(range(n_rows))


def test_three_rows_and_eq_5_7_shape_by_hand() -> None:
    """Small cases worked on paper.

    Rows: cell i lies in row floor((i + 0.5) · 3 / 32); (i + 0.5) · 3 < 32 holds up to
    i = 10 and (i + 0.5) · 3 < 64 up to i = 20, so 11, 10 and 11 cells.

    Eq. 5.7 with d = 0.2 m, tan θ = 0.25 (d tan θ = 0.05 m per column):
    j_impact = 8.5 gives 0.05 · (8.5 − |j − 8.5|) = 0.05 · min(j, 17 − j): 0 at both rims,
    0.40 m under the crest (j = 8, 9). j_impact = 2 gives 0.05 · (2 − |j − 2|): 0, 0.05,
    0.10, 0.05, 0 for j = 0..4, then 0.05 m lower per column down to 0.05 · (2 − 15) =
    −0.65 m at j = 17.
    """
    np.testing.assert_array_equal(row_of_cells(3), [0] * 11 + [1] * 10 + [2] * 11)
    centred = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
    np.testing.assert_allclose(shape_heights(8.5, 0.2, 0.25), centred + centred[::-1], atol=1e-12)
    off_centre = [0.0, 0.05, 0.1, 0.05, 0.0] + [-0.05 * k for k in range(1, 14)]
    np.testing.assert_allclose(shape_heights(2.0, 0.2, 0.25), off_centre, atol=1e-12)


def test_edge_metric_by_hand() -> None:
    """Eq. 5.6 on partly seen rows, d = 0.2 m, tan θ = 0.25, j_impact = 8.5 (the shape
    above: 0.05 · min(j, 17 − j)). Of 9 rows, row 0 holds cells 0-3 and row 4 cells 14-17
    (centres (i + 0.5) · 9 / 32 are 0.98 at i = 3, 4.08 at i = 14, 4.92 at i = 17).

    * row 1, flat at −0.5 m, all seen: mean ĥ = 0.05 · 2 · (0 + 1 + ... + 8) / 18 =
      0.05 · 72 / 18 = 0.2, so h_edge = −0.5 − 0.2 = −0.7 (its mean metric is −0.5);
    * row 4, columns 0-3 seen at −0.30, −0.25, −0.20, −0.15 (a flank rising 5 cm a
      column from the rim): h − ĥ = −0.3 each, h_edge = −0.3 (mean metric −0.225);
    * row 0, one cell seen, column 9 at 0.0: h_edge = 0.0 − 0.4 = −0.4.
    """
    h = np.full((NX, NY), np.nan)
    h[4:7, :] = -0.5  # row 1: cells 4-6
    h[14:18, :4] = [-0.3, -0.25, -0.2, -0.15]
    h[2, 9] = 0.0
    kw = {"impact_column": 8.5, "cell_width_m": 0.2, "tan_repose": 0.25}
    edge = row_metrics(h, 9, "edge", **kw)
    mean = row_metrics(h, 9, "mean", **kw)
    np.testing.assert_allclose(edge[[0, 1, 4]], [-0.4, -0.7, -0.3], atol=1e-12)
    np.testing.assert_allclose(mean[[0, 1, 4]], [0.0, -0.5, -0.225], atol=1e-12)
    assert np.isnan(edge[[2, 3, 5, 6, 7, 8]]).all()


def test_controller_edge_metric_by_hand() -> None:
    """A 3.6 m wide cart (d = 0.2 m), tan θ = 0.25, grain flat at −0.5 m everywhere.
    With the impact in column 2, ĥ_j = 0.05 · (2 − |j − 2|) sums to 0.05 · (0 + 1 + 2 + 1
    + 0 + (−1 − 2 − ... − 13)) = 0.05 · (4 − 91) = −4.35 over 18 columns, so h_edge =
    −0.5 + 4.35 / 18 = −0.258333 m; with no impact cell yet, the default centre column
    8.5 gives mean ĥ = 0.2 and h_edge = −0.7 m."""
    cart = CartSpec(length_m=8.5, width_m=3.6)
    cfg = FillStrategyConfig(metric="edge", angle_of_repose_deg=math.degrees(math.atan(0.25)))
    flat = np.full((NX, NY), -0.5)
    told = FillController(cfg, cart).update(0.0, flat, True, 0.0, impact_cell=(16, 2))
    np.testing.assert_allclose(told.row_heights_m, -0.5 + 4.35 / 18, atol=1e-12)
    default = FillController(cfg, cart).update(0.0, flat, True, 0.0)
    np.testing.assert_allclose(default.row_heights_m, -0.7, atol=1e-12)


@pytest.mark.parametrize(
    ("window_s", "lost_at_s", "expected_m"),
    [
        # window 2 s at t = 3 s keeps t = 1, 2, 3: rate (−0.6 + 0.9) / 2 = 0.15 m/s;
        # at 5 s: −0.6 + 0.15 · 2 = −0.3
        (2.0, 5.0, -0.3),
        # window 5 s keeps all four: rate (−0.6 + 1.0) / 3 = 0.4 / 3 m/s; at 6 s: −0.6 + 0.4
        (5.0, 6.0, -0.2),
    ],
)
def test_eq_5_8_rate_by_hand(window_s: float, lost_at_s: float, expected_m: float) -> None:
    """Row 4 reads −1.0, −0.9, −0.9, −0.6 m at t = 0, 1, 2, 3 s, then perception is lost.
    Eq. 5.8 extrapolates from −0.6 m at the window's time-averaged rate (the last step's
    0.3 m/s would give 0.0 m and +0.3 m)."""
    c = controller(rate_window_s=window_s, perception_timeout_s=1e3)
    for t_s, h_m in enumerate([-1.0, -0.9, -0.9, -0.6]):
        heights = [-1.0] * 9
        heights[4] = h_m
        c.update(float(t_s), rows_grid(heights, 9), True, 0.0)
    cmd = c.update(lost_at_s, None, False, 0.0)
    assert cmd.extrapolated
    assert cmd.row_heights_m[4] == pytest.approx(expected_m, abs=1e-12)
    assert cmd.row_heights_m[3] == -1.0


def test_row_length_gives_the_row_count() -> None:
    cfg = FillStrategyConfig(n_rows=None, row_length_m=0.6)
    assert cfg.rows_for(CART) == round(8.5 / 0.6)  # 14 rows of 0.607 m
    c = FillController(cfg, CART)
    assert c.row_centre_x_m(0) == pytest.approx(-4.25 + 8.5 / 14 / 2)


def test_mean_metric_is_eq_4_1_and_ignores_unseen_cells() -> None:
    h = rows_grid([-1.0] * 9, 9)
    rows = row_of_cells(9)
    cells = np.nonzero(rows == 4)[0]
    h[cells, :] = -0.5
    h[cells[0], :9] = np.nan  # half of one line unseen
    h[cells[0], 9:] = -0.2
    seen = np.concatenate([np.full(9, -0.2), np.full(NY * (len(cells) - 1), -0.5)])
    m = row_metrics(h, 9, "mean", impact_column=8.5, cell_width_m=0.1, tan_repose=TAN23)
    assert m[4] == pytest.approx(seen.mean(), abs=1e-12)
    assert m[0] == -1.0


def test_unseen_row_is_nan() -> None:
    h = rows_grid([-1.0] * 9, 9)
    h[row_of_cells(9) == 2] = np.nan
    m = row_metrics(h, 9, "mean", impact_column=8.5, cell_width_m=0.1, tan_repose=TAN23)
    assert math.isnan(m[2])


@given(
    st.integers(0, NY - 1),
    st.floats(-1.5, 0.5),
    st.floats(5.0, 40.0),
    st.integers(0, 2**32 - 1),
)
def test_edge_metric_is_exact_on_a_cone_pile(
    j_impact: int, edge_m: float, repose_deg: float, seed: int
) -> None:
    """A heap whose near-rim column is at h_edge, partly unseen → Eq. 5.6 gives h_edge."""
    d = CART.width_m / NY
    tan = math.tan(math.radians(repose_deg))
    h = cone_heights(edge_m, j_impact, d, tan)
    rng = np.random.default_rng(seed)
    hide = rng.random(h.shape) < 0.5
    hide[:, j_impact] = False  # keep one cell per line
    h[hide] = np.nan
    m = row_metrics(h, 9, "edge", impact_column=j_impact, cell_width_m=d, tan_repose=tan)
    np.testing.assert_allclose(m, edge_m, atol=1e-12)


def test_edge_metric_through_the_controller_uses_impact_column() -> None:
    d = CART.width_m / NY
    h = cone_heights(-0.4, 5, d, TAN23)
    c = controller(metric="edge")
    cmd = c.update(0.0, h, True, 0.0, impact_cell=(16, 5))
    np.testing.assert_allclose(cmd.row_heights_m, -0.4, atol=1e-12)
    # without the impact cell the default centre column 8.5 is used, and is wrong here
    other = controller(metric="edge").update(0.0, h, True, 0.0, impact_cell=None)
    assert np.all(np.abs(np.asarray(other.row_heights_m) + 0.4) > 0.05)


# -- strategies ------------------------------------------------------------------------------


@given(st.lists(st.booleans(), min_size=9, max_size=9))
def test_first_and_last_rows_always_full_and_eq_4_1(full: list[bool]) -> None:
    heights = [-0.2 if f else -0.4 for f in full]  # strictly above / below −0.3
    cmd = controller().update(0.0, rows_grid(heights, 9), True, 0.0)
    expected = list(full)
    expected[0] = expected[-1] = True
    assert list(cmd.rows_full) == expected


@pytest.mark.parametrize("strategy", ["F2B", "B2F", "F2B2F", "M2B2F"])
def test_empty_end_rows_are_never_chosen(strategy: str) -> None:
    """The end rows 2 m below the target, the inner ones above it: the cart is full."""
    heights = [-2.3] + [-0.2] * 7 + [-2.3]
    cmd = controller(strategy=strategy).update(0.0, rows_grid(heights, 9), True, 0.0)
    assert (cmd.row, cmd.reason, cmd.auger_on) == (None, "cart_full", False)


def test_exactly_at_target_is_not_full() -> None:
    cmd = controller().update(0.0, rows_grid([-0.3] * 9, 9), True, 0.0)
    assert cmd.rows_full[1:-1] == (False,) * 7  # Eq. 4.1 uses a strict ">"


@pytest.mark.parametrize("hysteresis_m", [0.0, 0.05])
def test_a_row_at_the_target_stays_full_within_the_hysteresis(hysteresis_m: float) -> None:
    """B2F, row 1 filled to 1 mm above the target, then its estimate flickers 1 mm around
    it: with the hysteresis the boot stays on row 2; with none (Eq. 4.1 at every update)
    it is sent back to row 1 at every dip. A real drop beyond the hysteresis unmarks the
    row."""
    c = controller(strategy="B2F", full_hysteresis_m=hysteresis_m)
    heights = [-1.0] * 9
    heights[1] = -0.299
    assert c.update(0.0, rows_grid(heights, 9), True, 0.0).row == 2
    rows = []
    for k, h in enumerate([-0.301, -0.299, -0.3005, -0.2995, -0.34]):
        heights[1] = h
        rows.append(c.update(0.2 * (k + 1), rows_grid(heights, 9), True, 0.0).row)
    if hysteresis_m > 0.0:
        assert rows == [2, 2, 2, 2, 2]
    else:
        assert rows == [1, 2, 1, 2, 1]
    heights[1] = -0.36  # 6 cm below: not full whatever the hysteresis
    assert c.update(2.0, rows_grid(heights, 9), True, 0.0).row == 1


def test_f2b_and_b2f_pick_the_first_not_full_row() -> None:
    heights = [-1, -0.2, -0.4, -0.2, -0.4, -0.4, -0.2, -0.2, -1]
    f2b = controller(strategy="F2B").update(0.0, rows_grid(heights, 9), True, 0.0)
    b2f = controller(strategy="B2F").update(0.0, rows_grid(heights, 9), True, 0.0)
    assert f2b.row == 5
    assert b2f.row == 2
    assert f2b.desired_x_cart_m == pytest.approx(-4.25 + 5.5 * 8.5 / 9)
    assert f2b.auger_on
    assert f2b.reason == "filling"


def drive(c: FillController, fill: np.ndarray, steps: int, gain: float = 0.05) -> list[int]:
    """Pour into the chosen row each update; return the sequence of chosen rows."""
    visited: list[int] = []
    for k in range(steps):
        cmd = c.update(0.2 * k, rows_grid(list(fill), c.n_rows), True, cmd_x(c, visited))
        if cmd.row is None:
            break
        if not visited or visited[-1] != cmd.row:
            visited.append(cmd.row)
        fill[cmd.row] += gain
    return visited


def cmd_x(c: FillController, visited: list[int]) -> float:
    return 0.0 if not visited else c.row_centre_x_m(visited[-1])


def test_f2b2f_order() -> None:
    c = controller(strategy="F2B2F", first_pass_target_m=-0.55)
    fill = np.full(9, -1.0)
    visited = drive(c, fill, 600)
    # first pass front → back at −0.55 m, top-off back → front at −0.3 m (row 1 is
    # still the current row when the second pass starts)
    assert visited == [7, 6, 5, 4, 3, 2, 1, 2, 3, 4, 5, 6, 7]
    assert np.all(fill[1:8] > -0.3)


def test_m2b2f_order_and_thresholds() -> None:
    """Scenario B (5.2.3): middle → back at −0.55 m, then back → front at −0.3 m."""
    c = controller(strategy="M2B2F", first_pass_target_m=-0.55)
    fill = np.full(9, -1.0)
    visited = drive(c, fill, 600)
    assert visited == [4, 3, 2, 1, 2, 3, 4, 5, 6, 7]
    assert np.all(fill[1:8] > -0.3)
    cmd = c.update(1e3, rows_grid(list(fill), 9), True, 0.0)
    assert cmd.reason == "cart_full"
    assert not cmd.auger_on
    assert cmd.row is None
    assert cmd.phase == 2


def test_default_first_pass_is_target_minus_quarter_metre() -> None:
    assert FillStrategyConfig(target_m=-0.3).first_pass_m == pytest.approx(-0.55)


# -- auger off -------------------------------------------------------------------------------


def test_auger_off_near_an_edge() -> None:
    c = controller(edge_margin_m=0.3)
    h = rows_grid([-1.0] * 9, 9)
    assert c.update(0.0, h, True, 4.25 - 0.31).auger_on
    cmd = c.update(0.2, h, True, 4.25 - 0.29)
    assert not cmd.auger_on
    assert cmd.reason == "near_edge"
    assert not c.update(0.4, h, True, -4.25 + 0.1).auger_on


def test_auger_off_when_full() -> None:
    cmd = controller().update(0.0, rows_grid([0.1] * 9, 9), True, 0.0)
    assert cmd.reason == "cart_full"
    assert not cmd.auger_on
    assert cmd.desired_x_cart_m == 0.0  # never had a row: stays where the boot is


def test_auger_off_after_perception_loss_unless_fused() -> None:
    h = rows_grid([-1.0] * 9, 9)
    for fused in (False, True):
        c = controller(perception_timeout_s=5.0)
        c.update(0.0, h, True, 0.0)
        assert c.update(5.0, h if fused else None, False, 0.0, heights_from_fusion=fused).auger_on
        late = c.update(5.2, h if fused else None, False, 0.0, heights_from_fusion=fused)
        assert late.auger_on == fused
        assert late.reason == ("filling" if fused else "perception_lost")
        back = c.update(5.4, h, True, 0.0)
        assert back.auger_on


# -- down time -------------------------------------------------------------------------------


@given(st.floats(0.001, 0.1), st.floats(0.1, 20.0))
def test_eq_5_8_extrapolation_is_exact_on_a_ramp(rate_mps: float, lost_s: float) -> None:
    c = controller(metric="edge", rate_window_s=5.0, perception_timeout_s=1e3)
    d = CART.width_m / NY
    shape = cone_heights(0.0, 8.5, d, TAN23)
    t_last = 0.0
    for k in range(40):  # 8 s ramp in row 4 at 5 Hz
        t_last = 0.2 * k
        edge = np.full(9, -1.0)
        edge[4] = -1.0 + rate_mps * t_last
        h = rows_grid(list(edge), 9) + shape
        c.update(t_last, h, True, 0.0)
    cmd = c.update(t_last + lost_s, None, False, 0.0)
    assert cmd.extrapolated
    assert cmd.row_heights_m[4] == pytest.approx(-1.0 + rate_mps * (t_last + lost_s), abs=1e-9)
    assert cmd.row_heights_m[3] == pytest.approx(-1.0, abs=1e-12)


def test_extrapolated_row_becomes_full_during_the_loss() -> None:
    c = controller(strategy="F2B", perception_timeout_s=1e3)
    for k in range(25):  # row 7 rises 0.1 m/s from −0.8 m to −0.32 m at 4.8 s
        heights = [-1.0] * 9
        heights[7] = -0.8 + 0.1 * 0.2 * k
        c.update(0.2 * k, rows_grid(heights, 9), True, 0.0)
    assert c.update(4.9, None, False, 0.0).row == 7  # extrapolated −0.31: not yet full
    assert c.update(5.2, None, False, 0.0).row == 6  # −0.28 > −0.3: moved on


# -- config ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"strategy": "zigzag"}, "strategy"),
        ({"metric": "max"}, "metric"),
        ({"target_m": math.nan}, "target_m"),
        ({"target_m": 5.0}, "target_m"),
        ({"first_pass_target_m": 0.0}, "first_pass_target_m"),
        ({"n_rows": 2}, "n_rows"),
        ({"n_rows": None}, "n_rows"),
        ({"n_rows": 9, "row_length_m": 0.6}, "row_length_m"),
        ({"n_rows": None, "row_length_m": -1.0}, "row_length_m"),
        ({"edge_margin_m": -0.1}, "edge_margin_m"),
        ({"perception_timeout_s": 0.0}, "perception_timeout_s"),
        ({"rate_window_s": -1.0}, "rate_window_s"),
        ({"angle_of_repose_deg": 90.0}, "angle_of_repose_deg"),
        ({"default_impact_column": 18.0}, "default_impact_column"),
        ({"full_hysteresis_m": -0.01}, "full_hysteresis_m"),
    ],
)
def test_bad_config_names_the_parameter(kw: dict[str, object], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        FillStrategyConfig(**kw)  # type: ignore[arg-type]


def test_bad_heights_shape() -> None:
    with pytest.raises(ValueError, match="heights_m"):
        controller().update(0.0, np.zeros((18, 32)), True, 0.0)


def test_bad_update_arguments() -> None:
    h = rows_grid([-1.0] * 9, 9)
    with pytest.raises(ValueError, match="boot_x_cart_m"):
        controller().update(0.0, h, True, math.nan)
    with pytest.raises(ValueError, match="impact_cell"):
        controller().update(0.0, h, True, 0.0, impact_cell=(3, 18))
    with pytest.raises(ValueError, match="heights_m"):
        controller().update(0.0, None, True, 0.0)


def test_auger_off_before_the_first_valid_perception() -> None:
    c = controller()
    cmd = c.update(0.0, None, False, 0.0)
    assert not cmd.auger_on
    assert cmd.reason == "perception_lost"
    assert c.update(0.2, rows_grid([-1.0] * 9, 9), True, 0.0).auger_on


def test_auger_off_while_travelling_to_a_row_more_than_the_tolerance_away() -> None:
    """With a one-row travel tolerance the auger waits until the boot is within a row
    length of the desired row's centre; at exactly one row length it pours."""
    cfg = FillStrategyConfig(strategy="F2B", n_rows=9, travel_tolerance_rows=1.0)
    ctrl = FillController(cfg, CART)
    heights = rows_grid([-1.0] * 9, 9)
    row_len = CART.length_m / 9
    first = ctrl.update(0.0, heights, True, 0.0)
    assert first.reason == "travelling"
    assert not first.auger_on
    near = ctrl.update(0.2, heights, True, first.desired_x_cart_m - row_len)
    assert near.auger_on
    assert near.reason == "filling"
    with pytest.raises(ValueError, match="travel_tolerance_rows"):
        FillStrategyConfig(travel_tolerance_rows=-1.0)
