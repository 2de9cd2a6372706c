"""The compiled pour kernel against the straightforward second implementation.

Every case pours on two models built alike, one pouring through ``scenes.fill_kernel``
and one through ``benchmark.fill_reference.StraightforwardFillModel``. Before each pour
both ``_pour_cells`` see the same surface and must put grain on the same cells, the same
thickness on each within 1e-9 m, with the same first offset Δh and number of cones; after
it the two models' surfaces must agree within 1e-9 m and their spilled volumes within
1e-9 m³. Each case also checks that it
exercises what it is named after (grain crossed the ridge, grain spilled, ...).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from benchmark.fill_reference import StraightforwardFillModel, _solve_offset_bisection
from scenes import CartSpec, FloorSpec, GrainFillModel, GrainSpec, Heightmap, PourResult

#: Agreement required between the two implementations: surface m, spilled m³.
HEIGHT_TOL_M = 1e-9
VOLUME_TOL_M3 = 1e-9
CELL_M = 0.1


def small_cart(**overrides: object) -> CartSpec:
    """A 2 m × 1 m cart (20 × 10 cells of 0.1 m), no jostling unless asked."""
    fields: dict[str, object] = {
        "length_m": 2.0,
        "width_m": 1.0,
        "depth_m": 0.6,
        "jostle_sigma_m": 0.0,
    }
    fields.update(overrides)
    return CartSpec(**fields)  # type: ignore[arg-type]


def twins(
    cart: CartSpec, grain: GrainSpec | None = None, surface: np.ndarray | None = None
) -> tuple[GrainFillModel, StraightforwardFillModel]:
    """The kernel model and the straightforward one, both holding ``surface`` ((nx, ny)
    m over the interior) when given."""
    grain = GrainSpec() if grain is None else grain
    fast = GrainFillModel(cart, grain, cell_m=CELL_M)
    ref = StraightforwardFillModel(cart, grain, cell_m=CELL_M)
    if surface is not None:
        floor = fast.floor
        hm = Heightmap(floor.origin_xy_m, floor.cell_xy_m, surface, np.ones(surface.shape, bool))
        fast.reset(hm)
        ref.reset(hm)
    return fast, ref


def assert_same_state(fast: GrainFillModel, ref: GrainFillModel, what: str) -> None:
    dz = np.abs(fast.surface_m - ref.surface_m)
    worst = np.unravel_index(np.argmax(dz), dz.shape)
    assert dz.max() <= HEIGHT_TOL_M, f"{what}: surfaces differ by {dz.max():.3e} m at {worst}"
    assert abs(fast.spilled_m3 - ref.spilled_m3) <= VOLUME_TOL_M3, (
        f"{what}: spilled {fast.spilled_m3!r} m³ (kernel) vs {ref.spilled_m3!r} m³"
    )
    assert fast.poured_m3 == ref.poured_m3, what


def assert_same_cells(
    fast: GrainFillModel, ref: GrainFillModel, impact: tuple[float, float], volume_m3: float
) -> None:
    """Both ``_pour_cells`` on the kernel model's current surface: the same cells receive
    the same grain, with the same first offset Δh and number of cones."""
    cell = fast._cell_of(impact)
    if cell is None or not fast._interior[cell]:
        return  # outside the cart: the base class spills it without pouring
    seed = cell[0] * fast._full_shape[1] + cell[1]
    flat_fast = fast._height.ravel().copy()
    flat_ref = flat_fast.copy()
    t_fast, add_fast, dh_fast, n_fast = fast._pour_cells(flat_fast, seed, impact, volume_m3)
    t_ref, add_ref, dh_ref, n_ref = ref._pour_cells(flat_ref, seed, impact, volume_m3)
    what = f"pour of {volume_m3} m³ at {impact}"
    assert set(t_fast.tolist()) == set(t_ref.tolist()), (
        f"{what}: cells receiving grain differ in "
        f"{sorted(set(t_fast.tolist()) ^ set(t_ref.tolist()))}"
    )
    gain_fast = dict(zip(t_fast.tolist(), add_fast.tolist(), strict=True))
    gain_ref = dict(zip(t_ref.tolist(), add_ref.tolist(), strict=True))
    worst = max(abs(gain_fast[c] - gain_ref[c]) for c in gain_fast)
    assert worst <= HEIGHT_TOL_M, f"{what}: added thickness differs by {worst:.3e} m"
    assert abs(dh_fast - dh_ref) <= HEIGHT_TOL_M, f"{what}: Δh {dh_fast} vs {dh_ref}"
    assert n_fast == n_ref, f"{what}: {n_fast} cones (kernel) vs {n_ref}"
    assert np.max(np.abs(flat_fast - flat_ref)) <= HEIGHT_TOL_M, what


def pour_both(
    fast: GrainFillModel,
    ref: GrainFillModel,
    impact: tuple[float, float],
    volume_m3: float,
    duration_s: float = 0.0,
) -> tuple[PourResult, PourResult]:
    assert_same_cells(fast, ref, impact, volume_m3)
    r_fast = fast.pour(impact, volume_m3, duration_s)
    r_ref = ref.pour(impact, volume_m3, duration_s)
    what = f"after pouring {volume_m3} m³ at {impact}"
    assert_same_state(fast, ref, what)
    assert abs(r_fast.delta_h_m - r_ref.delta_h_m) <= HEIGHT_TOL_M, what
    assert abs(r_fast.spilled_m3 - r_ref.spilled_m3) <= VOLUME_TOL_M3, what
    assert r_fast.subpours == r_ref.subpours, what
    return r_fast, r_ref


def thickness(model: GrainFillModel) -> np.ndarray:
    """(nx, ny) grain thickness over the interior, m."""
    inner = model.interior_slice
    return model.surface_m[inner] - model._base[inner]


def test_flat_floor():
    fast, ref = twins(small_cart())
    for k in range(6):
        pour_both(fast, ref, (0.02 * k - 0.3, 0.05), 0.004)
    assert fast.grain_volume_m3 == pytest.approx(0.024, rel=1e-12)
    assert ref.grain_volume_m3 == pytest.approx(0.024, rel=1e-9)


def test_hopper_floor():
    cart = small_cart(floor=FloorSpec("hopper", 30.0, 15.0, 0.2, 0.6))
    fast, ref = twins(cart)
    for impact in [(0.0, 0.3), (0.6, -0.35), (-0.7, 0.0), (0.0, 0.3), (0.25, -0.1)]:
        pour_both(fast, ref, impact, 0.01)
    assert fast.spilled_m3 == 0.0
    # Grain poured on the sloped sides ran down into the trough.
    assert thickness(fast)[:, 4:6].sum() > 0.0


def test_pile_against_a_wall():
    fast, ref = twins(small_cart())
    for _ in range(8):
        pour_both(fast, ref, (0.96, 0.0), 0.01)
    t = thickness(fast)
    # The pile leans on the front wall: thickest in the wall column, none spilled.
    assert np.unravel_index(np.argmax(t), t.shape)[0] == t.shape[0] - 1
    assert fast.spilled_m3 == 0.0


def test_pour_that_spills_over_the_rim():
    fast, ref = twins(small_cart(depth_m=0.15))
    results = [pour_both(fast, ref, (0.93, 0.1), 0.01) for _ in range(6)]
    assert fast.spilled_m3 > 0.002, "the case is meant to spill"
    assert fast.poured_m3 == pytest.approx(fast.grain_volume_m3 + fast.spilled_m3, rel=1e-12)
    # Spilled grain lies on the ground ring outside the walls, centred near the pour.
    xy = np.concatenate([r[0].spill_xy_m for r in results])
    m3 = np.concatenate([r[0].spill_cell_m3 for r in results])
    assert np.all((np.abs(xy[:, 0]) > 1.0) | (np.abs(xy[:, 1]) > 0.5))
    assert np.average(xy[:, 0], weights=m3) > 0.8


def test_spilled_grain_does_not_come_back_into_the_cart():
    """A bulkhead above the rim splits the cart; grain heaped over the rim of the full
    part next to it spills onto the ground ring, which runs on past the empty part's wall,
    and stays there."""
    surface = np.zeros((20, 10), np.float32)
    surface[:10] = 0.24  # the back part nearly full
    surface[10] = 0.5  # the bulkhead, higher than the 0.25 m rim
    fast, ref = twins(small_cart(depth_m=0.25), surface=surface)
    for _ in range(12):
        pour_both(fast, ref, (-0.1, 0.42), 0.004)
    assert fast.spilled_m3 > 0.01, "the case is meant to spill"
    assert np.all(thickness(fast)[11:] == 0.0), "grain came back in over the front part's wall"


def test_cart_full_to_the_rim():
    """A surface exactly at the rim (0.5 m is exact in float32), level with the ground
    cells: grain heaps above it and spills once the heap reaches over a wall."""
    fast, ref = twins(small_cart(depth_m=0.5), surface=np.full((20, 10), 0.5, np.float32))
    assert fast.surface_m[fast.interior_slice].max() == fast.rim_z_m
    results = [pour_both(fast, ref, (0.0, 0.0), 0.01)]
    assert results[0][0].spilled_m3 == 0.0, "a heap in the middle stays in the cart"
    results += [pour_both(fast, ref, (0.85, -0.3), 0.02) for _ in range(4)]
    assert fast.spilled_m3 > 0.0
    assert fast.poured_m3 == pytest.approx(fast.grain_volume_m3 - 0.5 * 2.0 + fast.spilled_m3)


def test_ridge_the_grain_must_flow_over():
    surface = np.zeros((20, 10), np.float32)
    surface[10:12, :] = 0.12  # a ridge across the cart at x = 0.05 .. 0.15 m
    fast, ref = twins(small_cart(), surface=surface)
    for _ in range(15):
        pour_both(fast, ref, (-0.5, 0.0), 0.02)
    added = thickness(fast) - surface
    assert added[:10].sum() > 0.0
    assert added[12:].sum() > 0.0, "grain should have flowed over the ridge"


def test_pour_over_a_ridge_onto_lower_ground():
    """A near side just below a ridge, lower ground behind it: the near side is filled to
    the ridge and the rest poured again from the ridge as a second cone."""
    i = np.arange(20)[:, None]
    j = np.arange(10)[None, :]
    far = 0.01 - 0.0005 * (i - 11) - 0.0002 * j  # falls away from the ridge everywhere
    surface = np.where(i < 10, 0.1, np.where(i == 10, 0.12, far)).astype(np.float32)
    fast, ref = twins(small_cart(), surface=surface)
    results = [pour_both(fast, ref, (-0.07, 0.03), 0.0005) for _ in range(4)]
    assert results[0][0].subpours == 2
    added = thickness(fast) - surface
    assert added[11:].sum() > 0.0, "the second cone lands beyond the ridge"


def test_pour_on_a_slope_at_repose():
    tan_a = math.tan(math.radians(23.0))
    x = -0.95 + CELL_M * np.arange(20)
    surface = np.repeat((0.05 + (x + 1.0) * tan_a)[:, None], 10, axis=1).astype(np.float32)
    fast, ref = twins(small_cart(depth_m=1.2), surface=surface)
    for impact in [(0.5, 0.0), (0.52, 0.13), (0.2, -0.3), (0.5, 0.0)]:
        pour_both(fast, ref, impact, 0.003)
    added = thickness(fast) - surface
    # The grain ran down the slope: more of it below the pours than above.
    assert added[:8].sum() > added[13:].sum() > 0.0


def test_back_pile_lambda_below_one():
    grain = GrainSpec(back_pile_lambda=0.5)
    fast, ref = twins(small_cart(jostle_sigma_m=0.01), grain)
    for _ in range(3):
        assert_same_cells(fast, ref, fast.impact_point((0.0, -0.45, 1.5)), 0.01)
        r_fast = fast.step((0.0, -0.45, 1.5), 0.02, 0.5)
        r_ref = ref.step((0.0, -0.45, 1.5), 0.02, 0.5)
        assert r_fast.impact_xy_m == pytest.approx(r_ref.impact_xy_m, abs=1e-12)
        assert_same_state(fast, ref, f"step at impact {r_fast.impact_xy_m}")


def test_back_pile_slope_is_tan_lambda_alpha():
    """On a flat floor the pile's back (+y, the stream direction) falls at tan(λα)."""
    grain = GrainSpec(back_pile_lambda=0.5)
    big = small_cart(length_m=3.0, width_m=3.0)
    fast = GrainFillModel(big, grain, cell_m=CELL_M)
    ref = StraightforwardFillModel(big, grain, cell_m=CELL_M)
    for model in (fast, ref):
        model.pour((0.05, 0.05), 0.02)  # impact on a cell centre
        z = model.heightmap.z.astype(np.float64)
        i, j = 15, 15
        back = -np.diff(z[i, j : j + 4]) / CELL_M
        front = np.diff(z[i, j - 2 : j + 1]) / CELL_M  # the toe is one cell closer
        assert back == pytest.approx(math.tan(0.5 * math.radians(23.0)), abs=1e-5)
        assert front == pytest.approx(math.tan(math.radians(23.0)), abs=1e-5)
    assert_same_state(fast, ref, "single pour on a flat floor")


def test_bisection_matches_exact_offset():
    t = np.array([0.3, -0.1, 0.05, 0.2, 0.0])
    for v in (1e-6, 0.02, 0.4, 5.0):
        dh = _solve_offset_bisection(t, v)
        assert np.sum(np.maximum(dh - t, 0.0)) == pytest.approx(v, rel=1e-10, abs=1e-12)


pour_strategy = st.tuples(
    st.floats(-1.3, 1.3),  # x m: the interior is |x| <= 1, the ground ring to 1.2
    st.floats(-0.8, 0.8),  # y m: the interior is |y| <= 0.5, the ground ring to 0.7
    st.floats(1e-4, 0.05),  # volume m³
)


@settings(max_examples=40, deadline=None, database=None)
@example(  # edges found after the region grew open no earlier than where they were found
    pours=[(0.0, -0.001953125, 0.0001)],
    repose_deg=12.0,
    back_lambda=0.25,
    hopper=False,
    depth_m=0.5,
)
@given(
    pours=st.lists(pour_strategy, min_size=1, max_size=4),
    repose_deg=st.floats(10.0, 45.0),
    back_lambda=st.floats(0.2, 1.0),
    hopper=st.booleans(),
    depth_m=st.floats(0.1, 0.8),
)
def test_random_pours_agree(pours, repose_deg, back_lambda, hopper, depth_m):
    floor = FloorSpec("hopper", 25.0, 10.0, 0.3, 1.0) if hopper else FloorSpec()
    cart = small_cart(depth_m=depth_m, floor=floor)
    fast, ref = twins(cart, GrainSpec(angle_of_repose_deg=repose_deg, back_pile_lambda=back_lambda))
    for x, y, volume in pours:
        pour_both(fast, ref, (x, y), volume)
    balance = fast.grain_volume_m3 + fast.spilled_m3
    assert balance == pytest.approx(fast.poured_m3, rel=1e-9)


@settings(max_examples=40, deadline=None, database=None)
@given(
    # Levels that float32 (the heightmap's dtype) holds exactly, so ties stay ties.
    surface=hnp.arrays(np.float32, (20, 10), elements=st.sampled_from([0.0, 0.0625, 0.125, 0.25])),
    pours=st.lists(
        st.tuples(st.floats(-0.99, 0.99), st.floats(-0.49, 0.49), st.floats(1e-5, 0.01)),
        min_size=1,
        max_size=3,
    ),
    back_lambda=st.floats(0.3, 1.0),
)
def test_random_terraced_surfaces_agree(surface, pours, back_lambda):
    """Surfaces of a few exact levels: many ties ("strictly lower" or level), ridges and
    basins, so pours open edges at equal offsets and run over ridges as further cones."""
    fast, ref = twins(small_cart(depth_m=0.3), GrainSpec(back_pile_lambda=back_lambda), surface)
    for x, y, volume in pours:
        pour_both(fast, ref, (x, y), volume)
