"""Tests of open-loop unloads: the auger path and running a fill model along it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes import CartSpec, FloorSpec, GrainFillModel, GrainSpec
from scenes.constants import BUSHEL_M3
from scenes.unload import AugerPath, simulate_unload

PARKER = CartSpec(
    length_m=8.5,
    width_m=3.5,
    depth_m=1.85,
    floor=FloorSpec("hopper", 20.0, 0.0, 1.5, 0.0),
    jostle_sigma_m=0.02,
)
CORN = GrainSpec(name="corn", angle_of_repose_deg=23.0)
#: A 25 s unload: the boot sweeps from x = 3 m to x = -3 m over 20 s, pouring 2 s to 18 s.
SHORT = AugerPath(waypoints=((0.0, 3.0), (20.0, -3.0)), start_s=2.0, stop_s=18.0)
#: Boot height above the lowest floor point, m (S660, seed section 3.1.3).
BOOT_Z_M = 3.85


# -- AugerPath -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("t_s", "x_m"),
    [
        (-10.0, 2.5),  # before the first waypoint: held
        (0.0, 2.5),
        (125.0, 2.5),  # dwelling at the front
        (250.0, 2.5),
        (317.0, 2.5 - 6.0 * 67.0 / 134.0),  # half way back
        (384.0, -3.5),
        (1000.0, -3.5),  # after the last waypoint: held
    ],
)
def test_boot_position_interpolates_the_waypoints(t_s: float, x_m: float) -> None:
    path = AugerPath()
    x, y, z = path.boot_xyz_m(t_s, 3.85)
    assert x == pytest.approx(x_m, abs=1e-12)
    assert (y, z) == (path.boot_y_m, 3.85) == (-1.0, 3.85)
    assert path.boot_xy_m(t_s) == (x, y)


def test_flow_is_on_from_start_to_just_before_stop() -> None:
    flow = 3.8 * BUSHEL_M3
    assert SHORT.flow_m3s(1.999) == 0.0
    assert SHORT.flow_m3s(2.0) == flow
    assert SHORT.flow_m3s(17.999) == flow
    assert SHORT.flow_m3s(18.0) == 0.0
    assert AugerPath(flow_bu_s=0.0).flow_m3s(10.0) == 0.0


@pytest.mark.parametrize("waypoints", [(), ((0.0, 1.0), (5.0, 2.0), (4.0, 3.0))])
def test_waypoints_must_be_non_empty_and_in_time_order(
    waypoints: tuple[tuple[float, float], ...],
) -> None:
    with pytest.raises(ValueError, match="waypoints"):
        AugerPath(waypoints=waypoints)


# -- simulate_unload -----------------------------------------------------------------------


def test_unload_result_shapes_times_and_totals() -> None:
    """25 s at dt 0.5 s: 50 samples at the end of each step; cumulative poured never
    decreases, rises by flow·dt exactly during the pour window, is flat outside it, and
    totals flow × 16 s; in cart + spilled = poured at every step."""
    model = GrainFillModel(PARKER, CORN)
    dt = 0.5
    r = simulate_unload(model, SHORT, dt_s=dt, duration_s=25.0, boot_z_m=BOOT_Z_M)
    n = 50
    assert r.t_s.shape == r.poured_m3.shape == r.in_cart_m3.shape == r.spilled_m3.shape == (n,)
    assert r.impact_xy_m.shape == (n, 2)
    np.testing.assert_allclose(r.t_s, dt * np.arange(1, n + 1), rtol=0, atol=1e-12)
    flow = SHORT.flow_m3s(SHORT.start_s)
    step_start = r.t_s - dt
    pouring = (step_start >= SHORT.start_s) & (step_start < SHORT.stop_s)
    gained = np.diff(r.poured_m3, prepend=0.0)
    assert np.all(gained >= 0.0)
    np.testing.assert_allclose(gained[pouring], flow * dt, rtol=1e-9)
    np.testing.assert_array_equal(gained[~pouring], 0.0)
    assert r.poured_m3[-1] == pytest.approx(flow * 16.0, rel=1e-12)
    balance = np.abs(r.poured_m3 - r.in_cart_m3 - r.spilled_m3)
    assert np.all(balance <= 1e-6 * np.maximum(r.poured_m3, 1e-12))
    for name in ("t_s", "poured_m3", "in_cart_m3", "spilled_m3", "impact_xy_m"):
        assert np.all(np.isfinite(getattr(r, name))), name


def test_unload_is_the_step_loop_it_describes() -> None:
    """The result equals stepping a second model by hand at each step's start: the same
    surface bytes, the same series; the impact x follows the boot (no forward speed)."""
    dt = 0.5
    a = GrainFillModel(PARKER, CORN)
    r = simulate_unload(a, SHORT, dt_s=dt, duration_s=25.0, boot_z_m=BOOT_Z_M)
    b = GrainFillModel(PARKER, CORN)
    for k in range(50):
        t0 = k * dt
        res = b.step(SHORT.boot_xyz_m(t0, BOOT_Z_M), SHORT.flow_m3s(t0), dt)
        assert tuple(r.impact_xy_m[k]) == res.impact_xy_m, f"step {k}"
        assert r.poured_m3[k] == b.poured_m3, f"step {k}"
        assert r.in_cart_m3[k] == b.grain_volume_m3, f"step {k}"
        assert r.spilled_m3[k] == b.spilled_m3, f"step {k}"
        assert r.impact_xy_m[k, 0] == SHORT.boot_xyz_m(t0, BOOT_Z_M)[0], f"step {k}"
    assert a.surface_m.tobytes() == b.surface_m.tobytes()


def test_default_duration_runs_until_the_auger_stops() -> None:
    model = GrainFillModel(PARKER, CORN, cell_m=0.5)
    r = simulate_unload(model, SHORT, dt_s=1.0, boot_z_m=BOOT_Z_M)
    assert len(r.t_s) == 18
    assert r.t_s[-1] == pytest.approx(SHORT.stop_s)


@pytest.mark.parametrize("dt_s", [0.3, 0.7, 5.0])
def test_poured_volume_is_within_one_step_of_the_flow_window(dt_s: float) -> None:
    """With a time step that does not divide the pour window, each step pours at its
    start's flow, so the total is within one step's flow of flow × (stop - start)."""
    model = GrainFillModel(PARKER, CORN, cell_m=0.5)
    r = simulate_unload(model, SHORT, dt_s=dt_s, duration_s=30.0, boot_z_m=BOOT_Z_M)
    flow = SHORT.flow_m3s(SHORT.start_s)
    assert abs(r.poured_m3[-1] - flow * 16.0) <= flow * dt_s * (1 + 1e-9)
    assert np.all(np.diff(r.poured_m3) >= 0.0)


def test_zero_duration_gives_empty_series() -> None:
    model = GrainFillModel(PARKER, CORN)
    r = simulate_unload(model, SHORT, dt_s=0.2, duration_s=0.0, boot_z_m=BOOT_Z_M)
    assert r.t_s.shape == (0,)
    assert r.impact_xy_m.shape == (0, 2)
    assert model.poured_m3 == 0.0


@pytest.mark.parametrize("dt_s", [math.nan, math.inf, 0.0, -0.2])
def test_bad_time_step_raises_naming_it(dt_s: float) -> None:
    """A time step that is not a positive finite number is an error naming dt_s (not a
    ZeroDivisionError, nor an empty result)."""
    model = GrainFillModel(PARKER, CORN)
    with pytest.raises(ValueError, match="dt_s"):
        simulate_unload(model, SHORT, dt_s=dt_s, duration_s=10.0, boot_z_m=BOOT_Z_M)
