"""Machine Sync plant: step metrics, exact discretisation, superposition, nudge handling."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from scenes.constants import NUDGE_M, SMALL_NUDGE_LIMIT_M
from scenes.machine_sync import (
    NUDGE_GROUPING_WINDOW_S,
    PLANT_COEFFICIENTS,
    PLANT_NAMES,
    MachineSync,
    MachineSyncParams,
    commanded_location_estimate,
    discretise,
    realise,
    step_response,
)

# -- independent references -------------------------------------------------------------


def analytic_step(plant: str, which: str, t: np.ndarray) -> np.ndarray:
    """Unit step response by partial fractions of (b1 s + b0) / (s (s - p1)(s - p2)),
    zero for t < 0. Independent of the library's state-space code."""
    (b1, b0), (_, a1, a0) = PLANT_COEFFICIENTS[plant][which]
    p1, p2 = np.roots([1.0, a1, a0]).astype(complex)
    assert abs(p1 - p2) > 1e-6, "partial fractions below assume distinct poles"
    r1 = (b1 * p1 + b0) / (p1 * (p1 - p2))
    r2 = (b1 * p2 + b0) / (p2 * (p2 - p1))
    tc = np.maximum(t, 0.0)
    y = (b0 / a0 + r1 * np.exp(p1 * tc) + r2 * np.exp(p2 * tc)).real
    return np.where(t >= 0.0, y, 0.0)


def step_metrics(t: np.ndarray, y: np.ndarray, band: float) -> tuple[float, float]:
    """(overshoot as a fraction of the final value 1, settling time into ±band)."""
    overshoot = float(y.max() - 1.0)
    outside = np.nonzero(np.abs(y - 1.0) > band)[0]
    assert outside[-1] < len(t) - 1, "horizon too short to settle"
    return overshoot, float(t[outside[-1] + 1])


def simulate_unit_step(plant: str, which: str, dt: float, horizon: float) -> tuple:
    """Step response measured on the simulator: 1 nudge (small) or 7 nudges (large)."""
    n = 1 if which == "small" else 7
    ms = MachineSync(plant)
    ms.reset(0.0)
    ms.nudge(n)
    steps = round(horizon / dt)
    y = np.array([0.0] + [ms.step(dt) for _ in range(steps)]) / (n * NUDGE_M)
    return np.arange(steps + 1) * dt, y


# -- IVT step metrics -------------------------------------------------------------------


def test_small_nudge_plant_overshoot_and_settling() -> None:
    t, y = simulate_unit_step("ivt3", "small", dt=0.01, horizon=60.0)
    overshoot, settle_2 = step_metrics(t, y, 0.02)
    # Seed: ~20 % overshoot, 18 s settling; REFERENCE (python-control): 22 %, 16.4 s.
    assert 0.215 < overshoot < 0.225, overshoot
    assert 16.0 <= settle_2 <= 18.0, settle_2
    # The same figures from the closed form on a 10× finer grid.
    tf = np.arange(0.0, 60.0, 1e-3)
    os_ref, ts_ref = step_metrics(tf, analytic_step("ivt3", "small", tf), 0.02)
    assert overshoot == pytest.approx(os_ref, abs=1e-5)
    assert settle_2 == pytest.approx(ts_ref, abs=0.011)


def test_large_nudge_plant_is_practically_overdamped() -> None:
    t, y = simulate_unit_step("ivt3", "large", dt=0.01, horizon=40.0)
    overshoot, settle_2 = step_metrics(t, y, 0.02)
    _, settle_5 = step_metrics(t, y, 0.05)
    # Its poles are complex (zeta = 0.935) so it peaks 0.025 % above the target: no
    # overshoot to any practical resolution. Seed: six-second settling; REFERENCE 7.2 s (2 %).
    assert overshoot < 5e-4, overshoot
    assert 6.0 <= settle_2 <= 7.2, settle_2
    assert 5.5 <= settle_5 <= 6.5, settle_5
    # Monotone up to the 98 % point.
    rising = y[: int(np.argmax(y >= 0.98)) + 1]
    assert np.all(np.diff(rising) >= 0.0)


# -- PST fits (section 3.2.3) -------------------------------------------------------------

_FINE_T = np.arange(0.0, 300.0, 1e-3)


def _metrics(plant: str, which: str, band: float) -> tuple[float, float]:
    return step_metrics(_FINE_T, step_response(plant, which, _FINE_T), band)


def test_pst1_small_fit() -> None:
    overshoot, settle_2 = _metrics("pst1", "small", 0.02)
    _, ivt_settle_2 = _metrics("ivt3", "small", 0.02)
    assert overshoot == pytest.approx(0.50, abs=0.01)  # reported: 50 %
    assert settle_2 == pytest.approx(50.0, rel=0.02)  # chosen: "much longer" than IVT
    assert settle_2 > 2.5 * ivt_settle_2


def test_pst1_large_fit() -> None:
    overshoot, settle_5 = _metrics("pst1", "large", 0.05)
    ivt_overshoot, ivt_settle_5 = _metrics("ivt3", "large", 0.05)
    assert settle_5 == pytest.approx(11.0, rel=0.02)  # reported: about 11 s (5 %)
    assert overshoot == pytest.approx(ivt_overshoot, abs=1e-4)  # chosen: IVT shape
    assert settle_5 > 1.5 * ivt_settle_5


def test_pst2_fits() -> None:
    for which, band, overshoot_target in (("small", 0.02, 0.35), ("large", 0.05, 0.10)):
        overshoot, settle = _metrics("pst2", which, band)
        ivt_overshoot, ivt_settle = _metrics("ivt3", which, band)
        assert settle == pytest.approx(ivt_settle, rel=0.02), which  # reported: similar
        assert overshoot > ivt_overshoot + 0.05, which  # reported: greater than IVT
        assert overshoot == pytest.approx(overshoot_target, abs=0.01), which  # chosen


def test_every_plant_has_unit_dc_gain_and_stable_poles() -> None:
    for plant in PLANT_NAMES:
        for which in ("small", "large"):
            (_, b0), (lead, a1, a0) = PLANT_COEFFICIENTS[plant][which]
            assert lead == 1.0
            assert b0 == a0, (plant, which)
            assert np.all(np.roots([1.0, a1, a0]).real < 0.0), (plant, which)


# -- exact discretisation ----------------------------------------------------------------


@pytest.mark.parametrize("plant", PLANT_NAMES)
@pytest.mark.parametrize("which", ["small", "large"])
def test_step_response_matches_partial_fractions_and_scipy(plant: str, which: str) -> None:
    t = np.linspace(0.0, 120.0, 2401)
    y = step_response(plant, which, t)
    np.testing.assert_allclose(y, analytic_step(plant, which, t), rtol=0, atol=1e-12)
    num, den = PLANT_COEFFICIENTS[plant][which]
    _, y_scipy = scipy.signal.step((num, den), T=t)
    np.testing.assert_allclose(y, y_scipy, rtol=0, atol=1e-10)


@pytest.mark.parametrize("dt", np.logspace(-4, 3, 15).tolist())
def test_discretised_input_response_is_exact_at_any_dt(dt: float) -> None:
    for plant in PLANT_NAMES:
        for which in ("small", "large"):
            num, den = PLANT_COEFFICIENTS[plant][which]
            ad, bd = discretise(num, den, dt)
            _, _, c = realise(num, den)
            assert float(c @ bd) == pytest.approx(
                float(analytic_step(plant, which, np.array([dt]))[0]), abs=1e-12
            )
            assert max(abs(np.linalg.eigvals(ad))) < 1.0


def _trajectory(dt: float, horizon: float, record_every_s: float) -> np.ndarray:
    ms = MachineSync()
    ms.reset(1.5)
    ms.nudge(3)  # small
    out = [ms.position_m]
    for k in range(round(horizon / dt)):
        if abs(k * dt - 20.0) < 1e-9:
            ms.command(1.5 - 12 * NUDGE_M)  # large
        if abs(k * dt - 45.0) < 1e-9:
            ms.nudge(-2)
        y = ms.step(dt, disturbance_m=0.05)
        t_next = (k + 1) * dt
        if abs(t_next / record_every_s - round(t_next / record_every_s)) < 1e-9:
            out.append(y)
    return np.array(out)


def test_coarse_and_fine_steps_land_on_the_same_trajectory() -> None:
    fine = _trajectory(0.01, 80.0, 1.0)
    coarse = _trajectory(1.0, 80.0, 1.0)
    assert fine.shape == coarse.shape == (81,)
    np.testing.assert_allclose(fine, coarse, rtol=0, atol=1e-9)


def test_huge_step_is_finite_and_settles_on_the_target() -> None:
    ms = MachineSync()
    ms.reset(-2.0)
    ms.nudge(9)
    for _ in range(3):
        y = ms.step(1000.0)
        assert math.isfinite(y)
        assert y == pytest.approx(ms.commanded_m, abs=1e-9)
    ms.nudge(-1)
    assert ms.step(1000.0, disturbance_m=0.2) == pytest.approx(ms.commanded_m + 0.2, abs=1e-9)


def test_zero_dt_changes_nothing() -> None:
    ms = MachineSync()
    ms.nudge(2)
    ms.step(3.0)
    before = ms.state
    assert ms.step(0.0) == ms.position_m
    np.testing.assert_array_equal(ms.state, before)
    assert ms.time_s == 3.0


# -- superposition of step responses ------------------------------------------------------


def reference_run(
    events: list[tuple[int, int, float]], dt: float, n_steps: int, window: float
) -> np.ndarray:
    """Second implementation: build each plant's piecewise-constant input on the grid
    from the grouping rule, then superpose analytic step responses of its changes.

    ``events``: (grid index, nudges, disturbance from then on), in time order.
    """
    t_grid = np.arange(n_steps + 1) * dt
    # Bursts: index of the opening event for each event.
    burst_of: list[int] = []
    for i, (k, n, _) in enumerate(events):
        if n == 0:
            burst_of.append(-1)
            continue
        open_ids = [j for j in range(i) if burst_of[j] == j]
        last_open = open_ids[-1] if open_ids else None
        if last_open is not None and (k - events[last_open][0]) * dt <= window + 1e-9:
            burst_of.append(last_open)
        else:
            burst_of.append(i)

    def plant_of(total: int) -> int:
        return 1 if abs(total) * NUDGE_M > SMALL_NUDGE_LIMIT_M else 0

    inputs = np.zeros((2, n_steps + 1))  # input held over [t_k, t_k+1), small/large
    for k in range(n_steps + 1):
        done = [i for i, e in enumerate(events) if e[0] <= k]
        running: dict[int, int] = {}
        for i in done:
            if events[i][1] != 0:
                running[burst_of[i]] = running.get(burst_of[i], 0) + events[i][1]
        for total in running.values():
            inputs[plant_of(total), k] += total * NUDGE_M
        changes = [i for i in done if events[i][1] != 0]
        active = plant_of(running[burst_of[changes[-1]]]) if changes else 0
        inputs[active, k] += events[done[-1]][2] if done else 0.0
    y = np.zeros(n_steps + 1)
    for p, which in enumerate(("small", "large")):
        du = np.diff(inputs[p], prepend=0.0)
        for k in np.nonzero(du)[0]:
            y += du[k] * analytic_step("ivt3", which, t_grid - t_grid[k])
    return y


@settings(max_examples=40, deadline=None, database=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 30),  # gap to the previous event, in 0.1 s steps
            st.integers(-9, 9),  # nudges (0 = disturbance change only)
            st.sampled_from([0.0, 0.2, -0.2, 0.35]),
            st.booleans(),  # send as command(target) instead of nudge(n)
        ),
        min_size=1,
        max_size=14,
    )
)
def test_random_nudges_match_superposed_step_responses(events_in: list) -> None:
    dt = 0.1
    home = 0.7
    events: list[tuple[int, int, float]] = []
    k = 0
    for gap, n, d, _ in events_in:
        k += gap
        events.append((k, n, d))
    n_steps = k + 400
    ms = MachineSync()
    ms.reset(home)
    out = [ms.position_m]
    i = 0
    d = 0.0
    for step in range(n_steps):
        while i < len(events) and events[i][0] == step:
            _, n, d = events[i]
            if events_in[i][3]:
                ms.command(ms.commanded_m + n * NUDGE_M + 0.3 * NUDGE_M)
            else:
                ms.nudge(n)
            i += 1
        out.append(ms.step(dt, disturbance_m=d))
    expected = home + reference_run(events, dt, n_steps, NUDGE_GROUPING_WINDOW_S)
    np.testing.assert_allclose(np.array(out), expected, rtol=0, atol=1e-9)
    assert ms.commanded_nudges == sum(n for _, n, _ in events)


# -- nudge grid, grouping, reset -----------------------------------------------------------


def test_command_snaps_to_the_nudge_grid_of_the_home_point() -> None:
    ms = MachineSync()
    ms.reset(2.0)
    cases = [
        (2.0 + 3 * NUDGE_M + 0.07, 3),
        (2.0 + 0.08, 1),  # 0.52 nudge -> 1
        (2.0 - 0.07, 0),  # -0.46 nudge -> 0
        (2.0 + 0.5 * NUDGE_M, 1),  # ties away from the home point
        (2.0 - 0.5 * NUDGE_M, -1),
        (2.0 - 20 * NUDGE_M - 0.076, -20),
    ]
    for target, k in cases:
        ms.command(target)
        assert ms.commanded_nudges == k, target
        assert ms.commanded_m == pytest.approx(2.0 + k * NUDGE_M, abs=1e-12), target
        assert abs(ms.commanded_m - target) <= NUDGE_M / 2 + 1e-12


def test_commanded_position_is_the_eq_5_5_counter() -> None:
    rng = np.random.default_rng(7)
    ms = MachineSync(position_m=-1.3)
    n_fwd = n_back = 0
    for n in rng.integers(-3, 4, size=60):
        ms.nudge(int(n))
        n_fwd += max(int(n), 0)
        n_back += max(-int(n), 0)
        ms.step(0.4)
        assert ms.commanded_m == pytest.approx(
            commanded_location_estimate(-1.3, n_fwd, n_back), abs=1e-12
        )


def test_one_call_burst_is_one_step_of_its_whole_size() -> None:
    t = np.arange(1, 301) * 0.1
    for n, which in ((7, "large"), (-7, "large"), (6, "small"), (-6, "small")):
        ms = MachineSync()
        ms.nudge(n)
        assert ms.active_plant == which
        y = np.array([ms.step(0.1) for _ in t])
        np.testing.assert_allclose(y, n * NUDGE_M * analytic_step("ivt3", which, t), atol=1e-12)
    ms = MachineSync()
    ms.command(3.0)  # 20 nudges, one change
    assert ms.active_plant == "large"
    y = np.array([ms.step(0.1) for _ in t])
    np.testing.assert_allclose(y, 20 * NUDGE_M * analytic_step("ivt3", "large", t), atol=1e-12)


def test_spread_burst_is_rerouted_when_its_total_crosses_one_metre() -> None:
    ms = MachineSync()
    for i in range(7):
        ms.nudge(1)
        assert ms.active_plant == ("small" if i < 6 else "large"), i
        if i < 6:
            ms.step(0.1)
    # t = 0.6: six nudges (0.914 m) acted on G_S from 0, 0.1, ..., 0.5 s; at 0.6 s the
    # seventh makes the burst 1.067 m, so all seven move to G_L.
    t = 0.6 + np.arange(1, 201) * 0.1
    y = np.array([ms.step(0.1) for _ in t])
    expected = NUDGE_M * (
        sum(analytic_step("ivt3", "small", t - 0.1 * j) for j in range(6))
        - 6 * analytic_step("ivt3", "small", t - 0.6)
        + 7 * analytic_step("ivt3", "large", t - 0.6)
    )
    np.testing.assert_allclose(y, expected, atol=1e-12)


def test_burst_falls_back_to_small_when_its_total_shrinks() -> None:
    ms = MachineSync()
    ms.nudge(7)
    ms.step(0.5)
    ms.nudge(-2)  # same burst: total 5 nudges = 0.762 m
    assert ms.active_plant == "small"
    t = 0.5 + np.arange(1, 101) * 0.1
    y = np.array([ms.step(0.1) for _ in t])
    expected = NUDGE_M * (
        7 * analytic_step("ivt3", "large", t)
        - 7 * analytic_step("ivt3", "large", t - 0.5)
        + 5 * analytic_step("ivt3", "small", t - 0.5)
    )
    np.testing.assert_allclose(y, expected, atol=1e-12)


def test_grouping_window_edges() -> None:
    # A change exactly at the window's end (time accumulated as 5 × 0.2 s) joins the burst.
    ms = MachineSync()
    ms.nudge(4)
    for _ in range(5):
        ms.step(0.2)
    ms.nudge(3)
    assert ms.active_plant == "large"
    # Just after the window: a new burst of 3 nudges, small, although 7 are commanded.
    ms = MachineSync()
    ms.nudge(4)
    for _ in range(6):
        ms.step(0.2)
    ms.nudge(3)
    assert ms.active_plant == "small"
    assert ms.commanded_nudges == 7
    # Window 0: only changes at the same instant group.
    ms = MachineSync(grouping_window_s=0.0)
    ms.nudge(4)
    ms.nudge(3)
    assert ms.active_plant == "large"
    ms.step(0.01)
    ms.nudge(1)
    assert ms.active_plant == "small"


def test_disturbance_settles_as_an_offset_on_the_active_plant() -> None:
    t = np.arange(1, 401) * 0.1
    ms = MachineSync()
    y = np.array([ms.step(0.1, disturbance_m=0.2) for _ in t])
    np.testing.assert_allclose(y, 0.2 * analytic_step("ivt3", "small", t), atol=1e-12)
    ms.nudge(10)
    ms.step(0.1, disturbance_m=0.2)  # disturbance now on G_L
    assert ms.active_plant == "large"
    assert ms.step(1000.0, disturbance_m=0.2) == pytest.approx(10 * NUDGE_M + 0.2, abs=1e-9)


def test_reset_puts_the_plant_at_rest() -> None:
    ms = MachineSync("pst2")
    ms.nudge(8)
    ms.step(3.3, disturbance_m=0.1)
    ms.reset(3.25)
    assert (ms.position_m, ms.commanded_m, ms.home_m, ms.time_s) == (3.25, 3.25, 3.25, 0.0)
    assert ms.active_plant == "small"
    np.testing.assert_array_equal(ms.state, np.zeros((2, 2)))
    for _ in range(50):
        assert ms.step(0.7) == 3.25
    assert ms.time_s == pytest.approx(35.0)
    ms.nudge(1)  # first change after reset opens a new burst at the new clock
    assert ms.active_plant == "small"


def test_same_inputs_give_identical_outputs() -> None:
    def run() -> list[float]:
        ms = MachineSync("pst1")
        out = []
        for step in range(300):
            if step % 37 == 0:
                ms.nudge((-1) ** step * (step % 9))
            out.append(ms.step(0.13, disturbance_m=0.01 * (step % 5)))
        return out

    first, second = run(), run()
    for step, (a, b) in enumerate(zip(first, second, strict=True)):
        assert a == b, f"step {step}: {a!r} != {b!r}"


# -- errors ----------------------------------------------------------------------------------


def test_unknown_plant_names_the_value_and_the_choices() -> None:
    with pytest.raises(ValueError, match=r"`plant`.*ivt3.*pst1.*pst2.*'cvt'"):
        MachineSync("cvt")
    with pytest.raises(ValueError, match=r"`plant`.*'cvt'"):
        step_response("cvt", "small", [0.0])
    with pytest.raises(ValueError, match=r"`which`.*'medium'"):
        step_response("ivt3", "medium", [0.0])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda ms: ms.step(math.nan), "dt_s"),
        (lambda ms: ms.step(math.inf), "dt_s"),
        (lambda ms: ms.step(-0.1), "dt_s"),
        (lambda ms: ms.step("0.1"), "dt_s"),
        (lambda ms: ms.step(0.1, disturbance_m=math.nan), "disturbance_m"),
        (lambda ms: ms.step(0.1, disturbance_m=-math.inf), "disturbance_m"),
        (lambda ms: ms.command(math.nan), "target_m"),
        (lambda ms: ms.command(math.inf), "target_m"),
        (lambda ms: ms.nudge(1.5), "n"),
        (lambda ms: ms.nudge(True), "n"),
        (lambda ms: ms.nudge(math.nan), "n"),
        (lambda ms: ms.reset(math.nan), "position_m"),
        (lambda ms: ms.reset(0.0, time_s=math.inf), "time_s"),
        (lambda ms: MachineSync(grouping_window_s=-1.0), "grouping_window_s"),
        (lambda ms: MachineSync(grouping_window_s=math.nan), "grouping_window_s"),
        (lambda ms: step_response("ivt3", "small", [0.0, math.nan]), "t_s"),
        (lambda ms: step_response("ivt3", "small", [-1.0]), "t_s"),
        (lambda ms: commanded_location_estimate(0.0, 1.0, 0), "n_forward"),
    ],
)
def test_bad_inputs_name_the_argument(call, name: str) -> None:
    ms = MachineSync()
    with pytest.raises(ValueError, match=rf"`{name}`"):
        call(ms)
    # A refused call leaves the plant untouched.
    assert (ms.position_m, ms.commanded_m, ms.time_s) == (0.0, 0.0, 0.0)


def test_params_from_name_matches_the_table() -> None:
    for plant in PLANT_NAMES:
        params = MachineSyncParams.from_name(plant)
        assert params.small == PLANT_COEFFICIENTS[plant]["small"]
        assert params.large == PLANT_COEFFICIENTS[plant]["large"]
    assert PLANT_NAMES[0] == "ivt3"
