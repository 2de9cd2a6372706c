"""Movement controls: nudge handler, Eq. 5.5 estimator, open- and closed-loop controllers
run against the MachineSync simulator with nudge quantisation at 5 Hz."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ipm_eval.control.movement import (
    BootGeometry,
    ClosedLoopMovement,
    CommandedLocationEstimator,
    MovementController,
    OpenLoopMovement,
    nudges_toward,
)
from scenes.constants import NUDGE_M
from scenes.machine_sync import MachineSync

DT_S = 0.2  # 5 Hz, seed section 5.2.1


def run_loop(
    controller: MovementController,
    geometry: BootGeometry,
    target_p_m: float,
    *,
    plant: str = "ivt3",
    disturbance_m: float = 0.0,
    duration_s: float = 60.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop with the simulator; returns time (s) and Machine Sync position (m)."""
    ms = MachineSync(plant, position_m=geometry.p_home_m)
    ts, ys = [], []
    for k in range(round(duration_s / DT_S) + 1):
        t = k * DT_S
        p = ms.position_m
        ts.append(t)
        ys.append(p)
        n = controller.step(t, geometry.boot_x_cart_m(target_p_m), geometry.boot_x_cart_m(p))
        if n:
            ms.nudge(n)
        assert ms.commanded_m == pytest.approx(controller.commanded_m, abs=1e-12), f"t={t}"
        ms.step(DT_S, disturbance_m=disturbance_m)
    return np.array(ts), np.array(ys)


def settling_time(t: np.ndarray, y: np.ndarray, final: float, band: float) -> float:
    outside = np.nonzero(np.abs(y - final) > band)[0]
    return 0.0 if outside.size == 0 else float(t[min(outside[-1] + 1, t.size - 1)])


GEOMETRY = BootGeometry(x_boot_home_cart_m=1.0, p_home_m=0.5)
GRID_0_8 = 0.5 + 5 * NUDGE_M  # the nudge-grid point nearest home + 0.8 m (0.762 m)


# -- geometry, estimator, nudge handler ------------------------------------------------------


@given(st.floats(-10.0, 10.0), st.floats(-5.0, 5.0), st.floats(-5.0, 5.0))
def test_boot_geometry_round_trip(p_m: float, x_home: float, p_home: float) -> None:
    g = BootGeometry(x_home, p_home)
    assert g.position_m(g.boot_x_cart_m(p_m)) == pytest.approx(p_m, abs=1e-9)
    # cart forward by d → boot back in the cart by d
    assert g.boot_x_cart_m(p_home + 0.3) == pytest.approx(x_home - 0.3, abs=1e-12)


def test_estimator_is_eq_5_5_and_matches_machine_sync() -> None:
    est = CommandedLocationEstimator(home_m=0.0)
    ms = MachineSync(position_m=0.0)
    est.calibrate_home(ms.position_m)
    for n in (3, -1, 2, -7, 4):
        est.record(n)
        ms.nudge(n)
    assert est.counts == (9, 8)
    assert est.estimate_m == pytest.approx(0.0 + NUDGE_M * (9 - 8), abs=1e-12)
    assert est.estimate_m == pytest.approx(ms.commanded_m, abs=1e-12)
    est.calibrate_home(2.0)
    assert est.estimate_m == 2.0
    assert est.counts == (0, 0)


@given(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0))
def test_nudge_handler_gets_as_close_as_possible(target_m: float, commanded_m: float) -> None:
    n = nudges_toward(target_m, commanded_m)
    best = abs(target_m - (commanded_m + n * NUDGE_M))
    assert best <= 0.5 * NUDGE_M + 1e-9
    for other in (n - 1, n + 1):
        assert best <= abs(target_m - (commanded_m + other * NUDGE_M)) + 1e-9


def test_bad_parameters_are_named() -> None:
    with pytest.raises(ValueError, match="nudge_m"):
        CommandedLocationEstimator(nudge_m=0.0)
    with pytest.raises(ValueError, match="rate_hz"):
        ClosedLoopMovement(GEOMETRY, rate_hz=-5.0)
    with pytest.raises(ValueError, match="method"):
        ClosedLoopMovement(GEOMETRY, method="euler")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="hysteresis_nudges"):
        ClosedLoopMovement(GEOMETRY, hysteresis_nudges=2.0)
    with pytest.raises(ValueError, match="deadband_m"):
        ClosedLoopMovement(GEOMETRY, deadband_m=-1.0)
    with pytest.raises(ValueError, match="x_boot_home_cart_m"):
        BootGeometry(math.nan, 0.0)
    with pytest.raises(ValueError, match="desired_x_cart_m"):
        OpenLoopMovement(GEOMETRY).step(0.0, math.inf, 0.0)


# -- open loop -------------------------------------------------------------------------------


def test_open_loop_commands_the_nearest_grid_point_at_once() -> None:
    ctrl = OpenLoopMovement(GEOMETRY)
    desired_x = GEOMETRY.boot_x_cart_m(0.5 + 0.8)
    assert ctrl.step(0.0, desired_x, 0.0) == 5  # 0.8 m / 0.1524 = 5.25 → 5
    assert ctrl.commanded_m == pytest.approx(GRID_0_8)
    assert ctrl.step(0.2, desired_x, 123.0) == 0  # actual position ignored


def test_open_loop_in_the_simulator() -> None:
    """Open loop reaches the grid point with G_S's own overshoot; a 0.2 m disturbance
    stays (seed Fig. 4.7)."""
    _, y = run_loop(OpenLoopMovement(GEOMETRY), GEOMETRY, 0.5 + 0.8)
    assert y[-1] == pytest.approx(GRID_0_8, abs=1e-3)
    assert y.max() - GRID_0_8 > 0.1  # 22 % overshoot of a 0.762 m move
    _, yd = run_loop(OpenLoopMovement(GEOMETRY), GEOMETRY, 0.5, disturbance_m=0.2)
    assert yd[-1] - 0.5 == pytest.approx(0.2, abs=1e-3)


# -- closed loop -----------------------------------------------------------------------------


def test_closed_loop_runs_at_the_control_rate() -> None:
    ctrl = ClosedLoopMovement(GEOMETRY)
    desired_x = GEOMETRY.boot_x_cart_m(0.5 + 0.8)
    actual_x = GEOMETRY.boot_x_cart_m(0.5)
    assert ctrl.step(0.0, desired_x, actual_x) != 0
    assert ctrl.step(0.1, desired_x, actual_x) == 0  # between ticks: nothing
    before = ctrl.commanded_m
    ctrl.step(0.2, desired_x, actual_x)
    assert ctrl.commanded_m >= before


def test_closed_loop_step_small_plant_in_the_simulator() -> None:
    """0.8 m step → nudge grid point 0.762 m: settles within 5 % of the step (0.04 m)
    without overshoot beyond 5 %, and ends within half a nudge of the reference."""
    t, y = run_loop(ClosedLoopMovement(GEOMETRY), GEOMETRY, 0.5 + 0.8, duration_s=90.0)
    assert settling_time(t, y, GRID_0_8, 0.04) <= 12.0
    assert y.max() - (0.5 + 0.8) <= 0.05 * 0.8
    assert y[-1] == pytest.approx(GRID_0_8, abs=1e-3)
    assert np.ptp(y[t >= 70.0]) < 1e-3  # nudging has stopped: no toggling between points
    _, y_open = run_loop(OpenLoopMovement(GEOMETRY), GEOMETRY, 0.5 + 0.8)
    assert y.max() - GRID_0_8 < 0.25 * (y_open.max() - GRID_0_8)  # far less overshoot


def test_closed_loop_rejects_a_disturbance_in_the_simulator() -> None:
    """0.2 m input disturbance: the error returns within half a nudge (the best the grid
    allows: 0.2 m = 1.31 nudges) well within the seed's 13 s, and stays there."""
    t, y = run_loop(ClosedLoopMovement(GEOMETRY), GEOMETRY, 0.5, disturbance_m=0.2)
    assert settling_time(t, y - 0.5, 0.0, 0.5 * NUDGE_M) <= 16.0
    assert abs(y[-1] - 0.5) == pytest.approx(0.2 - NUDGE_M, abs=2e-3)
    assert np.ptp(y[t >= 40.0]) < 1e-3  # no limit cycle


def test_closed_loop_large_step_in_the_simulator() -> None:
    """3 m step (Machine Sync routes the first burst to G_L): the seed's Fig. 4.8a gives
    about 4 % overshoot on the linear G_L loop (the shipped design: 4.7 %, test_hinf);
    through the 6-inch nudges it is 6.0 % (1.2 nudges of this 20-nudge move) and settles
    to 5 % in 12.8 s (measured), bounded here at 6.5 % and 13 s. The zero-steady-state
    design costs this: the earlier one stopped 2.8 % short and stayed under 5 %."""
    target = 0.5 + 20 * NUDGE_M  # 3.048 m, on the grid
    t, y = run_loop(ClosedLoopMovement(GEOMETRY), GEOMETRY, target)
    move = target - 0.5
    assert (y.max() - target) / move <= 0.065
    assert settling_time(t, y, target, 0.05 * move) <= 13.0
    assert y[-1] == pytest.approx(target, abs=1e-3)


@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_both_discretisations_are_stable(method: str) -> None:
    ctrl = ClosedLoopMovement(GEOMETRY, method=method)  # type: ignore[arg-type]
    _, y = run_loop(ctrl, GEOMETRY, 0.5 + 0.8, duration_s=40.0)
    assert abs(y[-1] - (0.5 + 0.8)) <= 0.5 * NUDGE_M


def test_run_twice_is_identical() -> None:
    _, y1 = run_loop(ClosedLoopMovement(GEOMETRY), GEOMETRY, 1.7, duration_s=20.0)
    _, y2 = run_loop(ClosedLoopMovement(GEOMETRY), GEOMETRY, 1.7, duration_s=20.0)
    np.testing.assert_array_equal(y1, y2)
