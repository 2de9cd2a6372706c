"""Tests of the grain fill model (seed section 3.1.2 with the corrections in docs/design.md).

Every test asserts an analytic answer, a conservation law or a bound. Conventions used
throughout:

* ``floor_m`` is the surface of a freshly built model with the same geometry (float64, full
  grid including the ground ring): the floor inside the cart, the ground outside.
* A cell *holds grain* when its surface is above ``floor_m``.
* The *free drop* of a state is the largest height drop from an interior cell holding grain
  to one of its interior 4-neighbours. A grain surface can rest against anything higher
  (a wall, a floor rising toward a wall, a higher column), so only the drop away from a
  grain cell is a free slope; the angle of repose bounds it by d·tan α (one cell step of
  the repose slope), up to float64 rounding. It is checked on states poured from an empty
  cart (a reset may set any surface).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scenes import CartSpec, FloorSpec, GrainFillModel, GrainSpec, Heightmap, PourResult
from scenes.constants import BUSHEL_M3, GRAVITY_MPS2, MASS_BALANCE_RTOL
from scenes.fill_model import RELAX_TOLERANCE_M
from scenes.unload import AugerPath, simulate_unload

#: Parker 1348-like cart with a hopper floor, as in the issue.
PARKER = CartSpec(
    length_m=8.5,
    width_m=3.5,
    depth_m=1.85,
    floor=FloorSpec("hopper", 20.0, 0.0, 1.5, 0.0),
    jostle_sigma_m=0.02,
)
#: The same interior with a flat floor and no jostling: analytic cones fit on it.
FLAT = CartSpec(length_m=8.5, width_m=3.5, depth_m=1.85)
#: A 1 m × 1 m cart for the 1 cm grid.
SMALL = CartSpec(length_m=1.0, width_m=1.0, depth_m=0.5)
CORN = GrainSpec(name="corn", angle_of_repose_deg=23.0)
#: S660 maximum flow, 3.8 bu/s, m³/s.
MAX_FLOW_M3S = 3.8 * BUSHEL_M3
#: Boot 3.85 m above the floor over the near half of the cart (seed section 3.1.3).
BOOT_XYZ_M = (0.0, -1.0, 3.85)
#: Boot height above the lowest floor point, m (S660, seed section 3.1.3).
BOOT_Z_M = 3.85
#: float64 rounding allowance on heights built from sums of a few hundred terms, m.
HEIGHT_TOL_M = 1e-9
#: Relative mass-balance tolerance over a whole unload (the issue's 1e-6).
MASS_RTOL = MASS_BALANCE_RTOL
#: One pour against the surface's gain: relative to the pour, and float64 rounding of the
#: surface integral of a full cart (~1e-16 of some 50 m³), m³.
POUR_BALANCE_RTOL = 1e-9
POUR_BALANCE_ATOL_M3 = 1e-12
ALPHAS_DEG = [1.0, 10.0, 23.0, 45.0, 89.0]


# -- helpers ------------------------------------------------------------------------------


def floor_of(model: GrainFillModel) -> np.ndarray:
    """(NX, NY) float64 full-grid surface of an empty model with ``model``'s geometry, m."""
    return GrainFillModel(model.cart, model.grain, model.cell_m, jostle_sigma_m=0.0).surface_m


def centre_cell(model: GrainFillModel) -> tuple[int, int, tuple[float, float]]:
    """Interior index (i, j) of a cell at the cart centre and its centre point (x, y) m."""
    x, y = model.heightmap.cell_centres()
    i, j = model.nx // 2, model.ny // 2
    return i, j, (float(x[i]), float(y[j]))


def max_free_drop_m(model: GrainFillModel, floor_m: np.ndarray) -> float:
    """Largest drop from an interior cell holding grain to an interior 4-neighbour, m."""
    inner = model.interior_slice
    h = model.surface_m[inner]
    grain = h > floor_m[inner]
    worst = -math.inf
    for axis in (0, 1):
        rise = np.diff(h, axis=axis)  # h[k + 1] - h[k] along the axis
        lo = [slice(None)] * 2
        hi = [slice(None)] * 2
        lo[axis] = slice(None, -1)
        hi[axis] = slice(1, None)
        from_lo = grain[tuple(lo)]  # grain at k: its drop toward k + 1 is -rise
        from_hi = grain[tuple(hi)]  # grain at k + 1: its drop toward k is rise
        if from_lo.any():
            worst = max(worst, float(np.max(-rise[from_lo])))
        if from_hi.any():
            worst = max(worst, float(np.max(rise[from_hi])))
    return worst


def repose_step_m(model: GrainFillModel) -> float:
    """d·tan α plus rounding and the slope relaxation's stopping tolerance: the bound on
    a free drop between neighbours, m."""
    step = model.cell_m * model.grain.tan_repose
    return step * (1.0 + 1e-9) + HEIGHT_TOL_M + RELAX_TOLERANCE_M


def assert_at_repose(model: GrainFillModel, floor_m: np.ndarray, where: str = "") -> None:
    """No free drop above one repose step d·tan α."""
    drop, bound = max_free_drop_m(model, floor_m), repose_step_m(model)
    assert drop <= bound, f"{where}: free drop {drop:.6g} m > d·tan α = {bound:.6g} m"


def assert_finite_state(model: GrainFillModel) -> None:
    hm = model.heightmap
    assert np.all(np.isfinite(hm.z)), "heightmap holds NaN or inf"
    assert np.all(hm.valid)
    assert np.all(np.isfinite(model.surface_m)), "surface holds NaN or inf"
    for name in ("grain_volume_m3", "poured_m3", "spilled_m3"):
        assert math.isfinite(getattr(model, name)), f"{name} is not finite"


def surface_volume_m3(model: GrainFillModel) -> float:
    """Grain in the cart integrated from the surface, independently of the model's books:
    Σ (surface − floor) d² over the interior cells, the floor from ``cart.floor_z`` at the
    cell centres, m³."""
    x, y = model.heightmap.cell_centres()
    floor_m = model.cart.floor_z(x[:, None], y[None, :])
    return float(np.sum(model.surface_m[model.interior_slice] - floor_m)) * model.cell_m**2


def assert_pour_result(result: PourResult, gained_m3: float) -> None:
    """Every field finite; poured = gained + spilled, with ``gained_m3`` the grain the
    surface gained over the cart floor (:func:`surface_volume_m3` after minus before);
    the in-cart share is that gain; spill cells sum to the spill; neither share is
    negative beyond the mass-balance tolerance (in cart is booked as poured - spilled, so
    when all of a small pour lands on deep ground cells the rounding of their added
    thickness can leave it at -1e-11 of the pour)."""
    scalars = (*result.impact_xy_m, result.poured_m3, result.in_cart_m3)
    scalars += (result.spilled_m3, result.delta_h_m)
    assert all(math.isfinite(v) for v in scalars), result
    assert np.all(np.isfinite(result.spill_xy_m))
    assert np.all(np.isfinite(result.spill_cell_m3))
    assert result.spill_xy_m.shape == (len(result.spill_cell_m3), 2)
    assert np.all(result.spill_cell_m3 > 0.0)
    scale = max(result.poured_m3, 1e-300)
    tol = POUR_BALANCE_RTOL * result.poured_m3 + POUR_BALANCE_ATOL_M3
    assert abs(result.poured_m3 - gained_m3 - result.spilled_m3) <= tol, (result, gained_m3)
    assert abs(result.in_cart_m3 - gained_m3) <= tol, (result.in_cart_m3, gained_m3)
    assert abs(float(np.sum(result.spill_cell_m3)) - result.spilled_m3) <= 1e-12 * scale
    assert result.spilled_m3 >= 0.0
    assert result.in_cart_m3 >= -MASS_RTOL * scale


def checked_pour(
    model: GrainFillModel, xy: tuple[float, float], volume_m3: float, duration_s: float = 0.0
) -> PourResult:
    """``model.pour`` with :func:`assert_pour_result` against the surface's gain."""
    before = surface_volume_m3(model)
    r = model.pour(xy, volume_m3, duration_s=duration_s)
    assert_pour_result(r, surface_volume_m3(model) - before)
    return r


def checked_step(
    model: GrainFillModel, auger_xyz_m: tuple[float, float, float], flow_m3s: float, dt_s: float
) -> PourResult:
    """``model.step`` with :func:`assert_pour_result` against the surface's gain."""
    before = surface_volume_m3(model)
    r = model.step(auger_xyz_m, flow_m3s, dt_s)
    assert_pour_result(r, surface_volume_m3(model) - before)
    return r


def assert_balance(model: GrainFillModel, initial_m3: float = 0.0) -> None:
    """Grain now in the cart + spilled = grain at the start + poured (relative 1e-6)."""
    lhs = model.grain_volume_m3 + model.spilled_m3
    rhs = initial_m3 + model.poured_m3
    assert abs(lhs - rhs) <= MASS_RTOL * max(rhs, 1e-12), (lhs, rhs)


def model_grid_heightmap(model: GrainFillModel, z: np.ndarray) -> Heightmap:
    """A heightmap on exactly the model's interior grid."""
    hm = model.heightmap
    return Heightmap(hm.origin_xy_m, hm.cell_xy_m, z.astype(np.float32), np.ones(z.shape, bool))


def analytic_cone_height_m(volume_m3: float, tan_alpha: float) -> float:
    """Peak of a cone at repose holding ``volume_m3``: V = π H³ / (3 tan² α)."""
    return (3.0 * volume_m3 * tan_alpha**2 / math.pi) ** (1.0 / 3.0)


def trajectory_time_s(z0: float, vz: float, z_surface: float) -> float:
    """Positive root of z_surface = z0 + vz t - g t² / 2 (Eq. 3.2 with gravity down)."""
    g = GRAVITY_MPS2
    return (vz + math.sqrt(vz * vz + 2.0 * g * (z0 - z_surface))) / g


# -- invariants over a whole unload --------------------------------------------------------


def test_unload_balances_volume_at_every_step_and_keeps_slopes_at_repose() -> None:
    """Reference unload into a Parker-like cart (hopper, jostling on, dt 0.2 s): at every
    step poured = in cart + spilled within 1e-6, and the final surface has no free drop
    steeper than one repose step (the 20° hopper floor is shallower than 23° corn)."""
    model = GrainFillModel(PARKER, CORN)
    result = simulate_unload(model, AugerPath(), dt_s=0.2, boot_z_m=BOOT_Z_M)
    err = np.abs(result.poured_m3 - result.in_cart_m3 - result.spilled_m3)
    bound = MASS_RTOL * np.maximum(result.poured_m3, 1e-12)
    bad = np.flatnonzero(err > bound)
    assert len(bad) == 0, f"mass balance broken first at step {bad[:1]}: {err[bad[:1]]}"
    assert result.poured_m3[-1] == pytest.approx(MAX_FLOW_M3S * 384.0, rel=1e-9)
    assert result.spilled_m3[-1] > 0.0  # the reference unload dwells until it spills
    assert_finite_state(model)
    assert_at_repose(model, floor_of(model))


def test_every_step_result_balances_and_matches_the_model() -> None:
    """Per step: the PourResult balances, and its in-cart share is exactly what the model's
    grain volume gained (the same number computed two ways)."""
    model = GrainFillModel(PARKER, CORN)
    path = AugerPath(waypoints=((0.0, 3.0), (60.0, 3.0), (120.0, -3.0)), stop_s=120.0)
    for k in range(240):
        before = model.grain_volume_m3
        r = checked_step(model, path.boot_xyz_m(0.5 * k, BOOT_Z_M), path.flow_m3s(0.5 * k), 0.5)
        gained = model.grain_volume_m3 - before
        assert gained == pytest.approx(r.in_cart_m3, rel=1e-9, abs=1e-12), f"step {k}"
        assert_balance(model)


def test_step_is_pour_at_the_impact_point() -> None:
    """step(auger, flow, dt) is exactly pour(impact_point(auger), flow·dt, dt)."""
    a = GrainFillModel(PARKER, CORN, jostle_sigma_m=0.3)
    b = GrainFillModel(PARKER, CORN, jostle_sigma_m=0.3)
    for k in range(30):
        auger = (2.0 - 0.1 * k, -1.0, 3.85)
        ra = a.step(auger, MAX_FLOW_M3S, 1.0)
        rb = b.pour(b.impact_point(auger), MAX_FLOW_M3S * 1.0, duration_s=1.0)
        assert ra.impact_xy_m == rb.impact_xy_m, f"step {k}"
        assert a.surface_m.tobytes() == b.surface_m.tobytes(), f"step {k}"


# -- the cone ----------------------------------------------------------------------------


@pytest.mark.parametrize("alpha_deg", ALPHAS_DEG)
def test_pour_on_flat_floor_forms_the_analytic_cone(alpha_deg: float) -> None:
    """V poured at a cell centre on a flat floor, far from the walls: the peak is within
    one cell step d·tan α of (3 V tan²α / π)^(1/3); every cell holds exactly
    max(0, Δh - r tan α) (the cone profile, r from the impact point); the footprint radius
    Δh / tan α is within one cell of the analytic R = H / tan α; the volume is V."""
    grain = GrainSpec(angle_of_repose_deg=alpha_deg)
    model = GrainFillModel(FLAT, grain)
    tan_a = grain.tan_repose
    radius_m = 1.0  # analytic footprint; the walls are 1.74 m from the centre
    volume = math.pi * radius_m**3 * tan_a / 3.0
    _, _, impact = centre_cell(model)
    r = checked_pour(model, impact, volume)
    assert r.spilled_m3 == 0.0
    d = model.cell_m
    height = analytic_cone_height_m(volume, tan_a)
    thickness = model.surface_m[model.interior_slice] - floor_of(model)[model.interior_slice]
    assert float(thickness.max()) == pytest.approx(r.delta_h_m, abs=HEIGHT_TOL_M)
    assert abs(r.delta_h_m - height) <= d * tan_a, (r.delta_h_m, height)
    x, y = model.heightmap.cell_centres()
    dist = np.hypot(x[:, None] - impact[0], y[None, :] - impact[1])
    expected = np.maximum(0.0, r.delta_h_m - dist * tan_a)
    np.testing.assert_allclose(thickness, expected, rtol=0.0, atol=HEIGHT_TOL_M * max(1, height))
    assert abs(r.delta_h_m / tan_a - radius_m) <= d
    assert float(np.sum(thickness)) * d * d == pytest.approx(volume, rel=1e-9)


@pytest.mark.parametrize(
    ("cart", "cell_m", "volume_m3"),
    [(SMALL, 0.01, 0.01), (FLAT, 0.5, 1.5)],
    ids=["1cm-small-cart", "50cm-full-cart"],
)
def test_cone_peak_at_cell_size_extremes(cart: CartSpec, cell_m: float, volume_m3: float) -> None:
    """At 1 cm and 50 cm cells the cone peak is still within d·tan α of the analytic one,
    and further pours elsewhere keep the balance and the free-drop bound."""
    model = GrainFillModel(cart, CORN, cell_m=cell_m)
    _, _, impact = centre_cell(model)
    r = model.pour(impact, volume_m3)
    height = analytic_cone_height_m(volume_m3, CORN.tan_repose)
    assert abs(r.delta_h_m - height) <= cell_m * CORN.tan_repose
    quarter = (0.25 * cart.length_m, 0.25 * cart.width_m)
    for xy in [(quarter[0], quarter[1]), (-quarter[0], 0.0), impact]:
        checked_pour(model, xy, volume_m3, duration_s=1.0)
    assert_balance(model)
    assert_finite_state(model)
    assert_at_repose(model, floor_of(model))


@pytest.mark.parametrize("alpha_deg", ALPHAS_DEG)
def test_no_free_drop_steeper_than_repose(alpha_deg: float) -> None:
    """Pours of random size at random points of a hopper cart (no jostling) never leave a
    free drop above d·tan α, whatever α (the hopper floor may be steeper than α: grain
    resting on it is not a free slope)."""
    grain = GrainSpec(angle_of_repose_deg=alpha_deg)
    model = GrainFillModel(PARKER, grain, jostle_sigma_m=0.0)
    floor_m = floor_of(model)
    rng = np.random.default_rng(7)
    for k in range(25):
        xy = (rng.uniform(-4.0, 4.0), rng.uniform(-1.6, 1.6))
        model.pour(xy, rng.uniform(0.0, 2.0))
        assert_at_repose(model, floor_m, f"pour {k}")
    assert_balance(model)


def test_back_pile_flank_has_no_step_steeper_than_repose() -> None:
    """With λ < 1 the back half of the cone is shallower; where the back half meets the
    front half (the line through the impact across the stream) the surface must still
    have no free drop above d·tan α."""
    grain = GrainSpec(angle_of_repose_deg=23.0, back_pile_lambda=0.5)
    model = GrainFillModel(FLAT, grain)
    _, _, impact = centre_cell(model)
    model.pour(impact, 0.3)
    assert_at_repose(model, floor_of(model))


@pytest.mark.parametrize("lam", [0.3, 0.6, 0.9, 1.0])
def test_back_pile_slope_is_tan_lambda_alpha(lam: float) -> None:
    """Eq. 3.3: with the default exit velocity (+y) the +y side of the cone falls by
    d·tan(λα) per cell and the -y and ±x sides by d·tan α (exactly, on a flat floor)."""
    grain = GrainSpec(angle_of_repose_deg=23.0, back_pile_lambda=lam)
    model = GrainFillModel(FLAT, grain)
    i0, j0, impact = centre_cell(model)
    model.pour(impact, 0.3)
    h = model.surface_m[model.interior_slice]
    d = model.cell_m
    tan_back = math.tan(lam * math.radians(23.0))
    tan_front = grain.tan_repose

    def slopes(profile: np.ndarray) -> np.ndarray:
        n = int(np.count_nonzero(profile > 0.0))  # flat floor: thickness = height
        assert n >= 4, "too few cells to measure a slope"
        return -np.diff(profile[:n]) / d

    np.testing.assert_allclose(slopes(h[i0, j0:]), tan_back, rtol=1e-9)
    np.testing.assert_allclose(slopes(h[i0, j0::-1]), tan_front, rtol=1e-9)
    np.testing.assert_allclose(slopes(h[i0:, j0]), tan_front, rtol=1e-9)
    np.testing.assert_allclose(slopes(h[i0::-1, j0]), tan_front, rtol=1e-9)


# -- Δh and the flowing region ------------------------------------------------------------


def test_grain_on_a_narrow_column_runs_down() -> None:
    """Grain landing on top of a one-cell column: Δh < 0, the column gains nothing, all the
    grain lands around it (volume conserved, nothing spilled)."""
    model = GrainFillModel(FLAT, CORN)
    i0, j0, impact = centre_cell(model)
    z = np.zeros((model.nx, model.ny))
    z[i0, j0] = 1.0
    model.reset(model_grid_heightmap(model, z))
    before = model.surface_m
    r = model.pour(impact, 0.01)
    assert r.delta_h_m < 0.0
    after = model.surface_m
    inner = model.interior_slice
    assert after[inner][i0, j0] == before[inner][i0, j0]
    assert r.spilled_m3 == 0.0
    assert (model.grain_volume_m3 - 1.0 * model.cell_m**2) == pytest.approx(0.01, rel=1e-9)
    assert np.all(after >= before)


def test_grain_on_a_slope_at_repose_runs_downhill() -> None:
    """A ramp falling along +x at exactly tan α, grain landing near the downhill edge of a
    cell: Δh < 0, the impact cell and every cell uphill of it gain nothing, the grain
    goes downhill and its volume is conserved."""
    model = GrainFillModel(FLAT, CORN)
    d = model.cell_m
    i0, _j0, (xc, yc) = centre_cell(model)
    i = np.arange(model.nx)[:, None]
    z = np.broadcast_to(np.maximum(0.0, (i0 + 20 - i) * d * CORN.tan_repose), (model.nx, model.ny))
    model.reset(model_grid_heightmap(model, z))
    before = model.surface_m[model.interior_slice]
    v0 = model.grain_volume_m3
    r = model.pour((xc + 0.45 * d, yc), 0.001)
    after = model.surface_m[model.interior_slice]
    assert r.delta_h_m < 0.0
    assert np.array_equal(after[: i0 + 1], before[: i0 + 1]), "grain stayed at or uphill"
    assert r.spilled_m3 == 0.0
    assert model.grain_volume_m3 - v0 == pytest.approx(0.001, rel=1e-6)


def test_grain_on_a_level_surface_does_not_run_to_a_distant_pit() -> None:
    """A small pour (free cone radius 0.28 m) on a level grain surface at 1 m with a
    trench 2 m away: level grain is at rest, so the grain forms the same cone as without
    the trench, bit for bit, and the trench stays empty."""
    model = GrainFillModel(FLAT, CORN)
    i0, _, impact = centre_cell(model)
    level = np.full((model.nx, model.ny), 1.0)
    model.reset(model_grid_heightmap(model, level))
    model.pour(impact, 0.01)
    no_pit = model.surface_m[model.interior_slice]
    i_pit = i0 + 24
    level[i_pit, :] = 0.0
    model.reset(model_grid_heightmap(model, level))
    r = model.pour(impact, 0.01)
    with_pit = model.surface_m[model.interior_slice]
    assert np.all(with_pit[i_pit] == 0.0), "grain ran 2 m across a level surface"
    keep = np.ones(model.nx, bool)
    keep[i_pit] = False
    np.testing.assert_array_equal(with_pit[keep], no_pit[keep])
    assert r.delta_h_m > 0.0


def test_a_higher_ridge_bounds_the_flowing_region_until_the_pile_tops_it() -> None:
    """A 0.4 m ridge across the whole cart 1 m from the impact: no grain reaches the far
    side while the pile on the near side stays below the ridge top, although a free cone
    of that volume would reach past it; once the pile tops the ridge grain flows over."""
    model = GrainFillModel(FLAT, CORN)
    d = model.cell_m
    i0, _, impact = centre_cell(model)
    i_ridge = i0 + 12
    ridge_z = 0.4
    z = np.zeros((model.nx, model.ny))
    z[i_ridge, :] = ridge_z
    model.reset(model_grid_heightmap(model, z))
    v0 = model.grain_volume_m3
    inner = model.interior_slice
    far0 = model.surface_m[inner][i_ridge + 1 :].copy()
    ridge0 = model.surface_m[inner][i_ridge].copy()  # 0.4 m rounded to float32
    blocked_beyond_reach = 0
    topped = False
    for k in range(60):
        r = model.pour(impact, 0.25)
        h = model.surface_m[inner]
        approach_top = float(h[i_ridge - 1].max())  # the cells grain reaches the ridge from
        ridge_gained = bool(np.any(h[i_ridge] > ridge0))
        far_changed = not np.array_equal(h[i_ridge + 1 :], far0)
        if not (approach_top >= ridge0.min() or ridge_gained):
            assert not far_changed, f"pour {k}: grain crossed a ridge it did not top"
            free_height = analytic_cone_height_m(model.poured_m3, CORN.tan_repose)
            if free_height / CORN.tan_repose > (i_ridge - i0 + 1) * d:
                blocked_beyond_reach += 1
        assert r.spilled_m3 == 0.0
        assert model.grain_volume_m3 - v0 == pytest.approx(model.poured_m3, rel=1e-9)
        if far_changed:
            topped = True
            assert bool(np.any(h[i_ridge + 1 :] > 0.0))
            break
    assert blocked_beyond_reach > 0, "the ridge never held back a cone that would pass it"
    assert topped, "the pile never topped the ridge"


# -- spilling ------------------------------------------------------------------------------


def _pour_at_far_rim_until_it_spills(model: GrainFillModel) -> list[PourResult]:
    """Pour 1 m³ at a time next to the +y wall until grain spills, then three more."""
    x, y = model.heightmap.cell_centres()
    impact = (float(x[model.nx // 2]), float(y[-1]))
    results: list[PourResult] = []
    extra = 3
    for _ in range(60):
        results.append(checked_pour(model, impact, 1.0))
        if model.spilled_m3 > 0.0:
            extra -= 1
            if extra < 0:
                break
    assert model.spilled_m3 > 0.0, "never spilled"
    return results


def test_long_pour_at_one_spot_spills_over_the_nearest_rim_only() -> None:
    """Pouring next to the +y wall until it spills: every spill cell is beyond the +y wall,
    the ground ring on the other three sides is untouched, the books balance."""
    model = GrainFillModel(FLAT, CORN)
    results = _pour_at_far_rim_until_it_spills(model)
    half_y = 0.5 * model.ny * model.cell_m
    for r in results:
        assert np.all(r.spill_xy_m[:, 1] > half_y), r.spill_xy_m
    # Spilled grain is left behind: the ground around the cart keeps its height.
    surface = model.surface_m
    outside = np.ones(surface.shape, dtype=bool)
    outside[model.interior_slice] = False
    assert np.all(surface[outside] == model.ground_z_m)
    assert_balance(model)


def test_spill_goes_over_the_rim_where_the_pile_meets_it() -> None:
    """The spill cells of the first spilling pour lie just outside the +y wall, within
    the cone's reach of the impact point along the wall (not around the cart)."""
    model = GrainFillModel(FLAT, CORN)
    results = _pour_at_far_rim_until_it_spills(model)
    spilling = [r for r in results if r.spilled_m3 > 0.0]
    assert spilling, "the pour never spilled"
    first = spilling[0]
    half_y = 0.5 * model.ny * model.cell_m
    assert np.all(first.spill_xy_m[:, 1] > half_y)
    assert np.all(np.abs(first.spill_xy_m[:, 0] - first.impact_xy_m[0]) < 0.5 * 8.5)


def test_overfull_cart_spills_and_loses_nothing() -> None:
    """A cart reset 0.3 m above its rim, grain landing next to the +y wall: the part of
    the cone past the wall spills, only over the +y rim, and the books balance; further
    pours of ten times the maximum flow for 1 s spill and balance."""
    model = GrainFillModel(FLAT, CORN)
    z = np.full((model.nx, model.ny), model.rim_z_m + 0.3)
    model.reset(model_grid_heightmap(model, z))
    v0 = model.grain_volume_m3
    assert v0 == pytest.approx((model.rim_z_m + 0.3) * 8.5 * model.ny * model.cell_m, rel=1e-6)
    x, y = model.heightmap.cell_centres()
    at_wall = (float(x[model.nx // 2]), float(y[-1]))
    r = checked_pour(model, at_wall, 0.2)
    assert 0.0 < r.spilled_m3 < 0.2
    assert np.all(r.spill_xy_m[:, 1] > 0.5 * model.ny * model.cell_m)
    assert model.grain_volume_m3 == pytest.approx(v0 + 0.2 - r.spilled_m3, abs=1e-9)
    for k in range(5):
        r = checked_pour(model, at_wall, 10 * MAX_FLOW_M3S * 1.0, duration_s=1.0)
        assert r.spilled_m3 > 0.0, f"pour {k}: an overfull cart kept everything"
        assert_balance(model, v0)
    assert_finite_state(model)


def test_impact_on_the_ground_ring_spills_everything() -> None:
    """Grain landing on the ground ring outside the +y wall: all spilled onto ring cells,
    the cart interior is bit-identical."""
    model = GrainFillModel(FLAT, CORN)
    inner = model.interior_slice
    before = model.surface_m[inner].tobytes()
    half_y = 0.5 * model.ny * model.cell_m
    r = checked_pour(model, (0.3, half_y + 0.5 * model.cell_m), 0.05, duration_s=1.0)
    assert r.spilled_m3 == pytest.approx(0.05, rel=1e-12)
    assert np.all(r.spill_xy_m[:, 1] > half_y)
    assert model.surface_m[inner].tobytes() == before
    assert model.spilled_m3 == pytest.approx(0.05, rel=1e-12)


@pytest.mark.parametrize("far", [20.0, 1e6, 1e308], ids=["20m", "1e6m", "1e308m"])
def test_impact_beyond_the_grid_spills_everything(far: float) -> None:
    """Grain landing beyond the grid, however far: all spilled, reported at the impact
    point, the grid bit-identical."""
    model = GrainFillModel(FLAT, CORN)
    before = model.surface_m.tobytes()
    r = checked_pour(model, (far, -far), 0.3, duration_s=2.0)
    assert r.spilled_m3 == 0.3
    assert r.in_cart_m3 == 0.0
    np.testing.assert_array_equal(r.spill_xy_m, [[far, -far]])
    assert model.surface_m.tobytes() == before
    assert_balance(model)


def test_boot_far_beyond_the_grid_spills_everything() -> None:
    """A boot 1e300 m away: the stream lands on the flat ground there and spills."""
    model = GrainFillModel(FLAT, CORN)
    r = model.step((1e300, 0.0, 3.85), MAX_FLOW_M3S, 1.0)
    assert r.impact_xy_m[0] == 1e300
    assert r.spilled_m3 == r.poured_m3
    assert_finite_state(model)


# -- jostling ------------------------------------------------------------------------------


@pytest.mark.parametrize(("cart", "cell_m"), [(FLAT, 0.085), (FLAT, 0.5), (PARKER, 0.085)])
def test_jostling_conserves_mass_against_a_wall(cart: CartSpec, cell_m: float) -> None:
    """A pile against the +y wall filtered with the largest σ (1 m/√s for 5 s: σ = 2.2 m,
    wider than the cart at 50 cm cells): no grain made or lost, nothing below the floor."""
    model = GrainFillModel(cart, CORN, cell_m=cell_m, jostle_sigma_m=1.0)
    floor_m = floor_of(model)
    x, y = model.heightmap.cell_centres()
    for k in range(3):
        checked_pour(model, (float(x[model.nx // 2]), float(y[-1])), 1.5, duration_s=5.0)
        assert model.grain_volume_m3 == pytest.approx(1.5 * (k + 1), rel=1e-9)
    assert np.all(model.surface_m >= floor_m)
    assert_finite_state(model)


def test_jostling_on_a_hopper_floor_keeps_free_slopes_at_repose() -> None:
    """One 5 s pour at the maximum flow into the Parker hopper (20° sides, shallower than
    23° corn) with the cart's own jostling (σ·√5 s = 4.5 cm, half a cell): the jostled
    surface has no free drop above d·tan α, as the unjostled one has none."""
    model = GrainFillModel(PARKER, CORN)
    floor_m = floor_of(model)
    for k in range(2):
        model.step(BOOT_XYZ_M, MAX_FLOW_M3S, 5.0)
        assert_at_repose(model, floor_m, f"step {k}")


def test_zero_jostle_is_the_pure_cone_pour() -> None:
    """σ = 0 (constructor override of the cart's σ) stepping for any dt is bit-identical to
    pouring the same volume with no duration, which is never jostled."""
    a = GrainFillModel(PARKER, CORN, jostle_sigma_m=0.0)
    b = GrainFillModel(PARKER, CORN)
    for k in range(20):
        auger = (1.0 - 0.1 * k, -1.0, 3.85)
        impact = b.impact_point(auger)
        a.step(auger, MAX_FLOW_M3S, 5.0)
        b.pour(impact, MAX_FLOW_M3S * 5.0, duration_s=0.0)
        assert a.surface_m.tobytes() == b.surface_m.tobytes(), f"step {k}"


def test_jostling_smooths_the_pile() -> None:
    """The same pour with and without jostling (flat floor, pile far from the walls): the
    same volume, a lower peak, and a max free drop no steeper than without."""
    plain = GrainFillModel(FLAT, CORN, jostle_sigma_m=0.0)
    shaken = GrainFillModel(FLAT, CORN, jostle_sigma_m=0.1)
    _, _, impact = centre_cell(plain)
    plain.pour(impact, 0.5, duration_s=4.0)
    shaken.pour(impact, 0.5, duration_s=4.0)
    assert shaken.grain_volume_m3 == pytest.approx(plain.grain_volume_m3, rel=1e-9)
    assert shaken.surface_m.max() < plain.surface_m.max()
    floor_m = floor_of(plain)
    assert max_free_drop_m(shaken, floor_m) <= max_free_drop_m(plain, floor_m) + HEIGHT_TOL_M


@pytest.mark.parametrize("n_steps", [1, 4, 100])
def test_jostle_spread_adds_sigma_squared_per_second(n_steps: int) -> None:
    """Jostling is a diffusion: filtered with σ·√τ per pour of duration τ, a column's
    thickness distribution gains variance σ²·T along each axis over T seconds however T
    is split into pours (the docstring's "does not depend on the time step"). The pours
    carry 1e-18 m³ so only the jostling moves grain, and the column is 1 mm, far below
    one repose step, so no grain slides. The discrete Gaussian adds variance exactly."""
    sigma, total_s = 0.15, 4.0
    model = GrainFillModel(FLAT, CORN, jostle_sigma_m=sigma)
    i0, j0, impact = centre_cell(model)
    z = np.zeros((model.nx, model.ny))
    z[i0, j0] = 1e-3
    model.reset(model_grid_heightmap(model, z))
    for _ in range(n_steps):
        model.pour(impact, 1e-18, duration_s=total_s / n_steps)
    t = model.surface_m[model.interior_slice]
    x, y = model.heightmap.cell_centres()
    mass = t.sum()
    var_x = float(np.sum(t * (x[:, None] - impact[0]) ** 2) / mass)
    var_y = float(np.sum(t * (y[None, :] - impact[1]) ** 2) / mass)
    expected = sigma**2 * total_s
    assert var_x == pytest.approx(expected, rel=1e-6), (var_x, expected)
    assert var_y == pytest.approx(expected, rel=1e-6), (var_y, expected)


# -- zero and tiny flow --------------------------------------------------------------------


@pytest.mark.parametrize("volume_m3", [5e-324, 1e-22])
def test_a_tiny_pour_is_accepted_and_balances(volume_m3: float) -> None:
    """A positive volume below the resolution of the cell heights (the impact off a cell
    centre, so the impact cell's cone offset is not 0) is a valid input: it pours, the
    books balance, nothing becomes NaN."""
    model = GrainFillModel(FLAT, CORN)
    checked_pour(model, (0.01, 0.02), volume_m3)
    assert model.poured_m3 == volume_m3
    assert_finite_state(model)


def test_zero_flow_changes_nothing() -> None:
    """No flow for 5 s (or a pour of nothing): bit-identical surface and counters."""
    model = GrainFillModel(PARKER, CORN, jostle_sigma_m=0.5)
    for k in range(5):
        model.step((1.0 - k, -1.0, 3.85), MAX_FLOW_M3S, 2.0)
    before = model.surface_m.tobytes()
    counters = (model.poured_m3, model.spilled_m3, model.grain_volume_m3)
    r = model.step(BOOT_XYZ_M, 0.0, 5.0)
    assert (r.poured_m3, r.in_cart_m3, r.spilled_m3, r.delta_h_m) == (0.0, 0.0, 0.0, 0.0)
    assert r.spill_xy_m.shape == (0, 2)
    assert len(r.spill_cell_m3) == 0
    r = model.pour((0.0, 0.0), 0.0, duration_s=5.0)
    assert r.poured_m3 == 0.0
    assert model.surface_m.tobytes() == before
    assert (model.poured_m3, model.spilled_m3, model.grain_volume_m3) == counters


# -- impact point (Eq. 3.2) ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("boot", "velocity"),
    [
        ((0.3, -1.0, 3.85), (0.0, 1.5, -2.0)),  # S660 stream
        ((-1.0, 0.2, 0.5), (0.4, -0.8, 1.0)),  # thrown upward first
        ((2.0, -0.5, 1.2), (0.0, 0.0, 0.0)),  # dropped straight down
        ((0.0, -1.6, 6.0), (-0.7, 2.5, -0.5)),  # high and fast
    ],
)
def test_impact_on_a_flat_empty_floor_is_analytic(
    boot: tuple[float, float, float], velocity: tuple[float, float, float]
) -> None:
    """Eq. 3.2 on a flat empty floor (z = 0): the impact is (x + vx t, y + vy t) with t the
    positive root of 0 = z + vz t - g t²/2, to 1e-9 m."""
    model = GrainFillModel(FLAT, CORN, exit_velocity_mps=velocity)
    t = trajectory_time_s(boot[2], velocity[2], 0.0)
    x_hit, y_hit = boot[0] + velocity[0] * t, boot[1] + velocity[1] * t
    assert abs(x_hit) < 4.0
    assert abs(y_hit) < 1.6
    ix, iy = model.impact_point(boot)
    assert ix == pytest.approx(x_hit, abs=1e-9)
    assert iy == pytest.approx(y_hit, abs=1e-9)


def test_impact_on_a_raised_flat_surface_is_analytic() -> None:
    """The same on a flat grain surface at 1.2 m: the root is taken against that height."""
    model = GrainFillModel(FLAT, CORN)
    model.reset(model_grid_heightmap(model, np.full((model.nx, model.ny), 1.2)))
    surface = float(np.float32(1.2))
    t = trajectory_time_s(3.85, -2.0, surface)
    ix, iy = model.impact_point(BOOT_XYZ_M)
    assert ix == 0.0
    assert iy == pytest.approx(-1.0 + 1.5 * t, abs=1e-9)


def test_stream_into_a_wall_taller_than_it_lands_on_the_approach_side() -> None:
    """A flat fast stream inside the cart meets the far (+y) wall below its rim: it lands
    inside, within one trajectory sample (a quarter cell) of the wall; pouring there
    spills nothing."""
    model = GrainFillModel(FLAT, CORN, exit_velocity_mps=(0.0, 5.0, 0.0))
    half_y = 0.5 * model.ny * model.cell_m
    boot = (0.0, 1.0, 1.5)
    t_wall = (half_y - boot[1]) / 5.0
    assert boot[2] - 0.5 * GRAVITY_MPS2 * t_wall**2 < model.rim_z_m  # meets the wall face
    ix, iy = model.impact_point(boot)
    assert ix == 0.0
    assert half_y - 0.25 * model.cell_m - 1e-12 <= iy <= half_y
    r = model.step(boot, MAX_FLOW_M3S, 1.0)
    assert r.spilled_m3 == 0.0


def test_stream_into_the_outside_of_a_wall_lands_outside_and_spills() -> None:
    """A boot outside the cart below the rim, aimed at the near wall: the stream stops at
    the wall's outer face and falls outside; all of it spills, the interior is unchanged."""
    model = GrainFillModel(FLAT, CORN, exit_velocity_mps=(0.0, 3.0, 0.0))
    half_y = 0.5 * model.ny * model.cell_m
    boot = (0.5, -half_y - 1.0, 1.0)
    ix, iy = model.impact_point(boot)
    assert ix == 0.5
    assert boot[1] < iy < -half_y - FLAT.wall_thickness_m
    inner = model.interior_slice
    before = model.surface_m[inner].tobytes()
    r = checked_step(model, boot, MAX_FLOW_M3S, 1.0)
    assert r.spilled_m3 == pytest.approx(r.poured_m3, rel=1e-12)
    assert model.surface_m[inner].tobytes() == before


def test_stream_over_the_far_rim_lands_on_the_ground_beyond() -> None:
    """A stream high enough to clear the far rim lands on the flat ground (z = -floor
    height) at the analytic point, beyond the grid, and is all spilled."""
    model = GrainFillModel(FLAT, CORN, exit_velocity_mps=(0.0, 6.0, 0.0))
    boot = (0.0, 1.0, 3.85)
    t = trajectory_time_s(boot[2], 0.0, model.ground_z_m)
    ix, iy = model.impact_point(boot)
    assert ix == 0.0
    assert iy == pytest.approx(boot[1] + 6.0 * t, abs=1e-9)
    r = model.step(boot, MAX_FLOW_M3S, 1.0)
    assert r.spilled_m3 == r.poured_m3
    np.testing.assert_array_equal(r.spill_xy_m, [[ix, iy]])


def test_boot_below_the_surface_lands_under_the_boot() -> None:
    """A boot buried in grain (surface 1.5 m, boot at 1.0 m) pours straight where it is."""
    model = GrainFillModel(FLAT, CORN)
    model.reset(model_grid_heightmap(model, np.full((model.nx, model.ny), 1.5)))
    assert model.impact_point((0.7, -0.4, 1.0)) == (0.7, -0.4)


# -- extremes ------------------------------------------------------------------------------


@pytest.mark.parametrize("dt_s", [0.01, 0.2, 5.0])
def test_time_step_extremes_pour_the_flow_times_the_time(dt_s: float) -> None:
    """10 s at the maximum flow into the middle of the cart at dt 0.01 s to 5 s: the cart
    holds exactly flow·10 s (nothing spills), finite, free drops at repose."""
    model = GrainFillModel(PARKER, CORN)
    for _ in range(round(10.0 / dt_s)):
        checked_step(model, BOOT_XYZ_M, MAX_FLOW_M3S, dt_s)
    assert model.poured_m3 == pytest.approx(MAX_FLOW_M3S * 10.0, rel=1e-9)
    assert model.grain_volume_m3 == pytest.approx(MAX_FLOW_M3S * 10.0, rel=1e-9)
    assert model.spilled_m3 == 0.0
    assert_finite_state(model)
    assert_at_repose(model, floor_of(model))


@pytest.mark.parametrize("flow_factor", [0.0, 1.0, 10.0])
def test_flow_extremes_balance(flow_factor: float) -> None:
    """No flow, the maximum and ten times the maximum, 30 s in 5 s steps along the cart."""
    model = GrainFillModel(PARKER, CORN)
    flow = flow_factor * MAX_FLOW_M3S
    for k in range(6):
        r = checked_step(model, (3.0 - k, -1.0, 3.85), flow, 5.0)
        assert r.poured_m3 == flow * 5.0
        assert_balance(model)
    assert model.poured_m3 == pytest.approx(flow * 30.0, rel=1e-12)
    assert_finite_state(model)
    assert_at_repose(model, floor_of(model))


def test_full_unload_on_a_50cm_grid() -> None:
    """The reference unload on the coarsest grid (0.5 m cells, dt 1 s) balances at every
    step and stays finite and at repose."""
    model = GrainFillModel(PARKER, CORN, cell_m=0.5)
    result = simulate_unload(model, AugerPath(), dt_s=1.0, boot_z_m=BOOT_Z_M)
    err = np.abs(result.poured_m3 - result.in_cart_m3 - result.spilled_m3)
    assert np.all(err <= MASS_RTOL * np.maximum(result.poured_m3, 1e-12))
    assert_finite_state(model)
    assert_at_repose(model, floor_of(model))


_NAN, _INF = math.nan, math.inf
_CALLS = {
    "impact_xy_m": lambda m, v: m.pour((v, 0.0), 0.1),
    "volume_m3": lambda m, v: m.pour((0.0, 0.0), v),
    "duration_s": lambda m, v: m.pour((0.0, 0.0), 0.1, duration_s=v),
    "auger_xyz_m": lambda m, v: m.step((0.0, -1.0, v), 0.1, 0.2),
    "flow_m3s": lambda m, v: m.step(BOOT_XYZ_M, v, 0.2),
    "dt_s": lambda m, v: m.step(BOOT_XYZ_M, 0.1, v),
}
_BAD_CALLS = [
    ("impact_xy_m", _NAN),
    ("impact_xy_m", _INF),
    ("impact_xy_m", -_INF),
    ("volume_m3", _NAN),
    ("volume_m3", _INF),
    ("volume_m3", -0.1),
    ("duration_s", _NAN),
    ("duration_s", _INF),
    ("duration_s", -1.0),
    ("auger_xyz_m", _NAN),
    ("auger_xyz_m", _INF),
    ("flow_m3s", _NAN),
    ("flow_m3s", _INF),
    ("flow_m3s", -0.1),
    ("dt_s", _NAN),
    ("dt_s", _INF),
    ("dt_s", -0.2),
    ("dt_s", 0.0),
]


@pytest.mark.parametrize(("name", "value"), _BAD_CALLS)
def test_bad_inputs_raise_naming_the_input_and_change_nothing(name: str, value: float) -> None:
    model = GrainFillModel(PARKER, CORN)
    model.step(BOOT_XYZ_M, MAX_FLOW_M3S, 2.0)
    before = model.surface_m.tobytes()
    counters = (model.poured_m3, model.spilled_m3)
    with pytest.raises(ValueError, match=name):
        _CALLS[name](model, value)
    assert model.surface_m.tobytes() == before
    assert (model.poured_m3, model.spilled_m3) == counters


@pytest.mark.parametrize("value", [_NAN, _INF, -_INF])
def test_impact_point_rejects_non_finite_boot(value: float) -> None:
    model = GrainFillModel(FLAT, CORN)
    with pytest.raises(ValueError, match="auger_xyz_m"):
        model.impact_point((value, 0.0, 3.0))


@pytest.mark.parametrize(
    ("name", "kwargs"),
    [
        ("cell_m", {"cell_m": _NAN}),
        ("cell_m", {"cell_m": _INF}),
        ("cell_m", {"cell_m": -0.085}),
        ("cell_m", {"cell_m": 0.0}),
        ("jostle_sigma_m", {"jostle_sigma_m": _NAN}),
        ("jostle_sigma_m", {"jostle_sigma_m": _INF}),
        ("jostle_sigma_m", {"jostle_sigma_m": -0.01}),
        ("exit_velocity_mps", {"exit_velocity_mps": (0.0, _NAN, -2.0)}),
        ("exit_velocity_mps", {"exit_velocity_mps": (0.0, 1.5, _INF)}),
        ("angle_of_repose_deg", {"grain": GrainSpec(angle_of_repose_deg=_NAN)}),
        ("angle_of_repose_deg", {"grain": GrainSpec(angle_of_repose_deg=0.5)}),
        ("angle_of_repose_deg", {"grain": GrainSpec(angle_of_repose_deg=90.0)}),
        ("back_pile_lambda", {"grain": GrainSpec(back_pile_lambda=0.0)}),
        ("back_pile_lambda", {"grain": GrainSpec(back_pile_lambda=_NAN)}),
    ],
)
def test_bad_construction_raises_naming_the_input(name: str, kwargs: dict[str, object]) -> None:
    args: dict[str, object] = {"cart": FLAT, "grain": CORN, **kwargs}
    with pytest.raises(ValueError, match=name):
        GrainFillModel(**args)  # type: ignore[arg-type]


# -- reset -------------------------------------------------------------------------------


def test_reset_none_empties_and_clears_counters() -> None:
    model = GrainFillModel(PARKER, CORN)
    _pour_at_far_rim_until_it_spills(model)
    model.reset()
    assert model.surface_m.tobytes() == floor_of(model).tobytes()  # ground ring too
    assert (model.poured_m3, model.spilled_m3, model.grain_volume_m3) == (0.0, 0.0, 0.0)


def test_reset_resamples_a_heightmap_on_another_grid_preserving_volume() -> None:
    """A smooth surface on a 37 × 23 grid tiling the model's interior: area-weighted
    resampling onto the model grid conserves its volume (float32 rounding)."""
    model = GrainFillModel(FLAT, CORN)
    length, width = model.nx * model.cell_m, model.ny * model.cell_m
    src = Heightmap.covering(length, width, (37, 23))
    x, y = src.cell_centres()
    z = 0.6 + 0.05 * x[:, None] - 0.1 * y[None, :] + 0.3 * np.exp(-(x[:, None] ** 2) - y**2)
    src = Heightmap.covering(length, width, (37, 23), z)
    model.pour((0.0, 0.0), 1.0)
    model.reset(src)
    assert model.grain_volume_m3 == pytest.approx(src.volume_m3(), rel=1e-6)
    assert (model.poured_m3, model.spilled_m3) == (0.0, 0.0)


def test_reset_on_the_model_grid_round_trips_and_clips_at_the_floor() -> None:
    """A heightmap on the model's own grid comes back bit-identical where it is above the
    hopper floor; below the floor or invalid it becomes the floor."""
    model = GrainFillModel(PARKER, CORN)
    floor = model.floor.z.astype(np.float64)
    rng = np.random.default_rng(3)
    z = rng.uniform(-0.5, 2.0, size=floor.shape)
    valid = rng.random(floor.shape) > 0.2
    hm = model.heightmap
    model.reset(Heightmap(hm.origin_xy_m, hm.cell_xy_m, z.astype(np.float32), valid))
    inner = model.surface_m[model.interior_slice]
    floor64 = floor_of(model)[model.interior_slice]
    z32 = z.astype(np.float32).astype(np.float64)
    expected = np.where(valid, np.maximum(z32, floor64), floor64)
    np.testing.assert_array_equal(inner, expected)


# -- determinism ---------------------------------------------------------------------------


def test_same_calls_give_bit_identical_heightmaps() -> None:
    def run() -> list[bytes]:
        model = GrainFillModel(PARKER, CORN, jostle_sigma_m=0.4)
        out = []
        for k in range(80):
            auger = (3.5 - 0.09 * k, -1.0 + 0.01 * k, 3.85)
            model.step(auger, MAX_FLOW_M3S * (1 + k % 3), 0.5 + (k % 4))
            out.append(model.surface_m.tobytes() + model.heightmap.z.tobytes())
        return out

    first, second = run(), run()
    for k, (a, b) in enumerate(zip(first, second, strict=True)):
        assert a == b, f"runs differ at step {k}"


# -- property ------------------------------------------------------------------------------

_pour = st.tuples(
    st.floats(-1.5, 1.5),  # x, m: the 2 m cart, its ground ring and beyond
    st.floats(-1.2, 1.2),  # y, m
    st.just(0.0) | st.floats(1e-9, 0.4),  # volume, m³ (tiny ones: test_a_tiny_pour_...)
    st.floats(0.0, 5.0),  # duration, s
)


@settings(
    max_examples=100,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    alpha_deg=st.floats(1.0, 89.0),
    lam=st.sampled_from([1.0, 1.0, 0.7]),
    sigma=st.sampled_from([0.0, 0.05, 0.5]),
    cell_m=st.sampled_from([0.05, 0.1, 0.25]),
    hopper=st.booleans(),
    pours=st.lists(_pour, min_size=1, max_size=12),
)
def test_random_pours_conserve_volume_stay_finite_and_at_repose(
    alpha_deg: float,
    lam: float,
    sigma: float,
    cell_m: float,
    hopper: bool,
    pours: list[tuple[float, float, float, float]],
) -> None:
    """Random pours anywhere (inside, on the ring, beyond the grid): each balances, the
    model stays finite, and without jostling on a hopper floor (where thickness smoothing
    may carry grain onto a floor steeper than α) the free drop stays within d·tan α.
    Jostling on a flat floor only lowers neighbour differences, so it is included."""
    floor = FloorSpec("hopper", 20.0, 10.0, 0.5, 1.0) if hopper else FloorSpec()
    cart = CartSpec(length_m=2.0, width_m=1.5, depth_m=0.6, floor=floor)
    grain = GrainSpec(angle_of_repose_deg=alpha_deg, back_pile_lambda=lam)
    model = GrainFillModel(cart, grain, cell_m=cell_m, jostle_sigma_m=0.0 if hopper else sigma)
    floor_m = floor_of(model)
    for k, (x, y, volume, duration) in enumerate(pours):
        before = model.grain_volume_m3
        r = checked_pour(model, (x, y), volume, duration_s=duration)
        assert model.grain_volume_m3 - before == pytest.approx(r.in_cart_m3, abs=1e-9), k
        assert_balance(model)
        assert_finite_state(model)
        if lam == 1.0:
            assert_at_repose(model, floor_m, f"pour {k}")
