"""The rising dust plume (scenes/plume.py): emission against rate × time, the exact
bookkeeping emitted = airborne + settled + left, the density integrating to the airborne
count, transport and the closed-form settle and leave ages, and the dose against closed
forms and adaptive quadrature."""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math

import numpy as np
import pytest
from scipy import integrate, special

import scenes
from render import particles
from scenes import plume as plume_module
from scenes.constants import BUSHEL_M3
from scenes.plume import (
    DOSE_RELATIVE_ERROR,
    MAX_PUFFS,
    DustPlume,
    RisingDustSpec,
    impact_point_world,
    stream_fall_time_s,
)
from scenes.specs import SpecError
from scenes.world import Timeline, WorldState

SCENARIO = scenes.load_scenario("scenario_a")
#: Pour time of the short Timeline runs, s.
SHORT_S = 6.0


def _world(t_s: float = 5.0, **changes: object) -> WorldState:
    """A world of scenario A (the auger pouring), with ``changes`` made to it."""
    world = Timeline(dataclasses.replace(SCENARIO, duration_s=10.0)).world_at(t_s)
    return dataclasses.replace(world, **changes)  # type: ignore[arg-type]


WORLD = _world()
#: A world whose stream lands on the ground beside the cart (world z = 0).
GROUND_WORLD = _world(impact_xy_m=(0.0, 0.5 * SCENARIO.cart.width_m + 1.0))


def _pour(plume: DustPlume, world: WorldState, t_end_s: float, dt_s: float) -> None:
    """Emit constant steps of ``dt_s`` from 0 to ``t_end_s`` from ``world``."""
    for k in range(round(t_end_s / dt_s)):
        plume.emit(k * dt_s, dt_s, world)


def _spec(**changes: object) -> RisingDustSpec:
    return dataclasses.replace(RisingDustSpec(emission_per_m3=1e4), **changes)  # type: ignore[arg-type]


def test_no_plume_without_emission_and_too_many_puffs_refused() -> None:
    assert DustPlume.of(SCENARIO) is None
    fine = dataclasses.replace(SCENARIO, rising_dust=_spec())
    assert isinstance(DustPlume.of(fine), DustPlume)
    many = dataclasses.replace(
        SCENARIO, duration_s=1e5, unload=dataclasses.replace(SCENARIO.unload, stop_s=1e5)
    )
    many = dataclasses.replace(many, rising_dust=_spec(puff_interval_s=0.01))
    assert MAX_PUFFS < 1e5 / 0.01
    with pytest.raises(ValueError, match="puff_interval_s"):
        DustPlume.of(many)


def test_wind_must_be_finite_and_bounded() -> None:
    for wind in ((41.0, 0.0), (math.nan, 0.0), (0.0, math.inf)):
        with pytest.raises(SpecError, match="wind_mps"):
            RisingDustSpec(wind_mps=wind)
    assert RisingDustSpec(wind_mps=(24.0, -32.0)).wind_mps == (24.0, -32.0)


def test_the_fall_time_has_one_definition() -> None:
    assert particles.stream_fall_time_s is stream_fall_time_s
    assert particles.impact_point_world is impact_point_world
    assert particles.surface_height_m is plume_module.surface_height_m


@pytest.mark.parametrize("dt_s", [0.05, 0.2, 0.5])
def test_emitted_is_rate_times_the_pour_that_has_landed(dt_s: float) -> None:
    """Constant flow from t = 0: puff k (pour [kP, (k+1)P)) is released at (k+1)P + fall,
    so at each release emitted = rate × (t − fall), and nothing in between."""
    P = 0.2
    flow = WORLD.flow_m3s
    spec = _spec(emission_per_m3=1000.0 / (flow * P), puff_interval_s=P)
    rate = spec.emission_per_m3 * flow
    plume = DustPlume(spec)
    _pour(plume, WORLD, 3.0, dt_s)
    fall = stream_fall_time_s(WORLD)
    assert fall > 0.1
    assert plume.emitted(fall - 1e-9) == 0
    for k in range(15):
        t = (k + 1) * P + fall
        assert plume.emitted(t) == pytest.approx(rate * (t - fall), rel=1e-12)
        assert plume.emitted(t - 1e-9) == 1000 * k


def test_whole_particles_follow_the_real_emission() -> None:
    """A rate that is no whole number per puff: emitted stays within half a particle of
    rate × (t − fall) at every release."""
    P, flow = 0.2, WORLD.flow_m3s
    spec = _spec(emission_per_m3=1234.567, puff_interval_s=P)
    plume = DustPlume(spec)
    _pour(plume, WORLD, 4.0, 0.2)
    fall = stream_fall_time_s(WORLD)
    for k in range(19):
        t = (k + 1) * P + fall
        assert abs(plume.emitted(t) - spec.emission_per_m3 * flow * (k + 1) * P) <= 0.5


def test_zero_flow_emits_nothing() -> None:
    plume = DustPlume(_spec())
    _pour(plume, dataclasses.replace(WORLD, flow_m3s=0.0), 5.0, 0.2)
    assert plume.puff_count == 0
    assert plume.emitted(1e6) == plume.airborne_total(5.0) == 0
    assert plume.density(np.array([impact_point_world(WORLD)]), 5.0).tolist() == [0.0]
    assert plume.dose(impact_point_world(WORLD), np.zeros(3), 5.0) == 0.0


def test_nothing_airborne_before_the_auger_starts_or_its_grain_lands() -> None:
    start = 2.0
    s = dataclasses.replace(
        SCENARIO,
        duration_s=start + SHORT_S,
        unload=dataclasses.replace(SCENARIO.unload, start_s=start),
        rising_dust=_spec(),
    )
    timeline = Timeline(s)
    world = timeline.world_at(start + SHORT_S)
    plume = world.plume
    assert plume is not None
    assert plume.puff_count > 0
    landed = start + stream_fall_time_s(timeline.world_at(start))
    for t in np.linspace(0.0, landed - 1e-6, 9):
        assert plume.emitted(t) == plume.airborne_total(t) == 0
        assert plume.airborne(t)[0].shape == (0, 3)
        assert plume.density(np.array([impact_point_world(world)]), t)[0] == 0.0
    assert plume.airborne_total(start + SHORT_S) > 0


def test_puff_is_the_moment_match_of_its_pour() -> None:
    """Four steps of 0.05 s make puff 0: it is released at P + fall, its centre is the
    landing point carried for the mean age P/2, σ0² the spec's plus 2K·P/2 plus a third
    of the spread of its parts' centres."""
    P, dt = 0.2, 0.05
    spec = _spec(wind_mps=(2.0, -1.0), settling_mps=0.3, diffusivity_m2_s=0.5, puff_interval_s=P)
    plume = DustPlume(spec)
    _pour(plume, WORLD, P, dt)
    assert plume.puff_count == 1
    release = P + stream_fall_time_s(WORLD)
    centres, sigmas, counts = plume.airborne(release)
    drift = np.array([2.0, -1.0, -0.3])
    ages = P - dt * (np.arange(4) + 0.5)
    landing = impact_point_world(WORLD) + np.array([0.0, 0.0, spec.release_height_m])
    np.testing.assert_allclose(centres[0], landing + ages.mean() * drift, atol=1e-12)
    spread = np.var(ages) * float(drift @ drift) / 3.0
    expected = spec.initial_sigma_m**2 + 2.0 * spec.diffusivity_m2_s * ages.mean() + spread
    assert sigmas[0] ** 2 == pytest.approx(expected, rel=1e-12)
    assert counts.tolist() == [round(spec.emission_per_m3 * WORLD.flow_m3s * P)]
    assert plume.airborne(release - 1e-9)[0].shape == (0, 3)


def test_puffs_ride_the_wind_sink_and_spread() -> None:
    spec = _spec(wind_mps=(1.5, 0.7), settling_mps=0.1, diffusivity_m2_s=0.4)
    plume = DustPlume(spec)
    _pour(plume, WORLD, 2.0, 0.2)
    t1, t2 = 3.0, 4.5
    c1, s1, n1 = plume.airborne(t1)
    c2, s2, n2 = plume.airborne(t2)
    assert len(c1) == len(c2) == plume.puff_count
    np.testing.assert_allclose(c2 - c1, np.tile([1.5 * 1.5, 0.7 * 1.5, -0.1 * 1.5], (len(c1), 1)))
    np.testing.assert_allclose(s2**2 - s1**2, 2.0 * 0.4 * 1.5)
    centroid = lambda c, n: (n[:, None] * c).sum(axis=0) / n.sum()  # noqa: E731
    np.testing.assert_allclose(
        centroid(c2, n2) - centroid(c1, n1), [1.5 * 1.5, 0.7 * 1.5, -0.1 * 1.5], atol=1e-12
    )


def test_settled_and_left_at_their_closed_form_ages() -> None:
    P = 0.2
    fall = stream_fall_time_s(WORLD)
    release = P + fall
    # Settling, no wind: settles when the centre reaches the ground z = 0.
    plume = DustPlume(_spec(settling_mps=0.5, puff_interval_s=P))
    _pour(plume, WORLD, P, P)
    (c,), _, (n,) = plume.airborne(release)
    age = c[2] / 0.5
    assert plume.airborne_total(release + age - 1e-7) == n
    assert (plume.settled(release + age), plume.left(release + age)) == (n, 0)
    assert plume.airborne_total(release + age) == 0
    # Wind, no settling: leaves once it has drifted domain_radius_m.
    plume = DustPlume(_spec(settling_mps=0.0, wind_mps=(3.0, 4.0), domain_radius_m=10.0))
    _pour(plume, WORLD, P, P)
    n = plume.emitted(release)
    assert plume.airborne_total(release + 2.0 - 1e-7) == n
    assert (plume.settled(release + 2.0), plume.left(release + 2.0)) == (0, n)
    # Both: the earlier one wins.
    plume = DustPlume(_spec(settling_mps=0.5, wind_mps=(3.0, 4.0), domain_radius_m=5.0))
    _pour(plume, WORLD, P, P)
    (c,), _, (n,) = plume.airborne(release)
    assert c[2] / 0.5 > 1.0  # leaving (age 1 s) comes first
    assert (plume.settled(release + 1.0), plume.left(release + 1.0)) == (0, n)


def test_bookkeeping_is_exact_over_a_run() -> None:
    """Steps landing alternately in the cart (high: these puffs leave first) and on the
    ground beside it (low: these settle first): every particle is airborne, settled or
    gone, at every time."""
    spec = _spec(wind_mps=(1.0, 2.0), settling_mps=0.4, domain_radius_m=6.0)
    plume = DustPlume(spec)
    for k in range(40):
        plume.emit(k * 0.2, 0.2, WORLD if k % 2 else GROUND_WORLD)
    last = 0
    for t in np.linspace(0.0, 14.0, 281):
        e = plume.emitted(t)
        assert e == plume.airborne_total(t) + plume.settled(t) + plume.left(t)
        assert e >= last
        last = e
    assert plume.settled(7.0) > 0
    assert plume.left(7.0) > 0
    assert plume.airborne_total(7.0) > 0
    assert plume.airborne_total(14.0) == 0
    assert plume.settled(14.0) + plume.left(14.0) == plume.emitted(14.0) > 0


def test_a_timeline_raises_its_plume_as_it_pours() -> None:
    """The plume a Timeline's world holds has emitted rate × (t − fall), give or take one
    puff (the grain surface barely moves in a few seconds, nor does the fall time)."""
    s = dataclasses.replace(SCENARIO, duration_s=SHORT_S, rising_dust=_spec())
    timeline = Timeline(s)
    plume = timeline.world_at(SHORT_S).plume
    assert plume is not None
    assert timeline.world_at(1.0).plume is not plume  # an earlier time replays
    rate = s.rising_dust.emission_per_m3 * s.unload.flow_m3s(0.0)
    fall = stream_fall_time_s(timeline.world_at(0.0))
    P = s.rising_dust.puff_interval_s
    assert abs(plume.emitted(SHORT_S) - rate * (SHORT_S - fall)) <= rate * P + 0.5


def test_density_integrates_to_the_airborne_count() -> None:
    """Midpoint sums over z >= 0 of the reflected Gaussians (spectrally accurate for cells
    under σ/2) equal the airborne count; puffs lying on the ground are included."""
    plume = DustPlume(_spec(release_height_m=0.0, wind_mps=(1.0, 0.0), settling_mps=0.0))
    _pour(plume, GROUND_WORLD, 1.0, 0.2)
    t = 1.0 + stream_fall_time_s(GROUND_WORLD) + 0.1
    centres, sigmas, counts = plume.airborne(t)
    assert len(counts) == 5
    np.testing.assert_allclose(centres[:, 2], 0.0, atol=1e-12)
    h = 0.5 * sigmas.min()
    reach = 8.0 * sigmas.max()
    axes = []
    for i in range(3):
        lo = 0.0 if i == 2 else centres[:, i].min() - reach
        hi = centres[:, i].max() + reach
        axes.append(lo + h * (np.arange(math.ceil((hi - lo) / h)) + 0.5))
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    total = plume.density(grid, t).sum() * h**3
    assert total == pytest.approx(plume.airborne_total(t), rel=1e-9)
    assert plume.density(np.array([[centres[0, 0], centres[0, 1], -0.01]]), t)[0] == 0.0


def test_a_world_reads_its_time_while_the_plume_grows_and_copies_are_independent() -> None:
    plume = DustPlume(_spec(wind_mps=(0.5, 0.0)))
    _pour(plume, WORLD, 2.0, 0.2)
    t = 2.0
    points = impact_point_world(WORLD) + np.random.default_rng(0).normal(0.0, 1.0, (50, 3))
    before = (plume.density(points, t), plume.airborne(t), plume.emitted(t))
    dose = plume.dose(points[0], np.array([1.0, 0.0, 0.0]), t)
    twin = copy.deepcopy(plume)
    for k in range(10, 30):
        plume.emit(k * 0.2, 0.2, WORLD)
    after = (plume.density(points, t), plume.airborne(t), plume.emitted(t))
    np.testing.assert_array_equal(before[0], after[0])
    for a, b in zip(before[1], after[1], strict=True):
        np.testing.assert_array_equal(a, b)
    assert before[2] == after[2]
    assert plume.dose(points[0], np.array([1.0, 0.0, 0.0]), t) == dose
    assert twin.puff_count < plume.puff_count
    np.testing.assert_array_equal(twin.density(points, t), before[0])
    with pytest.raises(ValueError, match="before the end of the last step"):
        plume.emit(1.0, 0.2, WORLD)


def test_dose_against_the_closed_form_without_spread() -> None:
    """K = 0, a puff high above the ground (its image out of reach): the dose along a
    line is N (2πσ²)^(−3/2) e^(−b²/2σ²) σ √(π/2)/|e| [erf(...) − erf(...)]."""
    spec = _spec(release_height_m=10.0, diffusivity_m2_s=0.0, settling_mps=0.0)
    spec = dataclasses.replace(spec, wind_mps=(1.0, 0.5), domain_radius_m=1000.0)
    plume = DustPlume(spec)
    _pour(plume, WORLD, 0.2, 0.2)
    release = 0.2 + stream_fall_time_s(WORLD)
    (c0,), (sigma,), (n,) = plume.airborne(release)
    drift = np.array([1.0, 0.5, 0.0])
    for v, miss, t in (
        (np.array([2.0, 0.0, 0.0]), np.array([0.0, 0.3, 0.1]), release + 3.0),
        (np.array([-1.0, 2.0, 0.0]), np.array([0.5, 0.0, -0.4]), release + 0.7),
        (np.array([0.0, 0.0, 0.0]), np.array([0.2, 0.2, 0.0]), release + 5.0),
    ):
        a_close = 1.5  # the path passes c(a_close) + miss at age a_close
        p = c0 + drift * a_close + miss + v * (t - release - a_close)
        d0, e = p - v * (t - release) - c0, v - drift
        span = t - release
        C = float(e @ e)
        a_star = -float(d0 @ e) / C
        b2 = float(d0 @ d0) - C * a_star**2
        peak = n / (2.0 * math.pi * sigma**2) ** 1.5 * math.exp(-b2 / (2.0 * sigma**2))
        k = math.sqrt(C / 2.0) / sigma
        width = sigma * math.sqrt(math.pi / 2.0) / math.sqrt(C)
        exact = peak * width * (special.erf(k * (span - a_star)) - special.erf(-k * a_star))
        assert plume.dose(p, v, t) == pytest.approx(exact, rel=DOSE_RELATIVE_ERROR)
    # Riding with the puff: the density at a fixed offset for the whole life.
    offset = np.array([0.3, -0.2, 0.1])
    t = release + 4.0
    p = c0 + drift * 4.0 + offset
    exact = n / (2.0 * math.pi * sigma**2) ** 1.5 * math.exp(-(offset @ offset) / (2 * sigma**2))
    assert plume.dose(p, drift, t) == pytest.approx(exact * 4.0, rel=1e-12)
    assert plume.dose(p, drift, release - 1e-9) == 0.0


def test_dose_against_adaptive_quadrature_of_the_density() -> None:
    """Spreading, settling, reflected puffs; paths through their cores just after the
    release (where the spread grows fastest), later, and past them: the dose matches
    scipy's adaptive quadrature of :meth:`DustPlume.density` along the path within
    DOSE_RELATIVE_ERROR."""
    rng = np.random.default_rng(5)
    for diffusivity, settling, sigma0, radius in (
        (0.3, 0.05, 0.4, 15.0),
        (100.0, 1.0, 0.01, 15.0),
        (5.0, 0.0, 3.0, 15.0),
        (0.01, 0.0, 0.1, 200.0),
    ):
        spec = _spec(
            diffusivity_m2_s=diffusivity,
            settling_mps=settling,
            initial_sigma_m=sigma0,
            release_height_m=0.3,
            wind_mps=(float(rng.normal(0, 2)), float(rng.normal(0, 2))),
            domain_radius_m=radius,
        )
        plume = DustPlume(spec)
        _pour(plume, GROUND_WORLD, 0.4, 0.2)
        fall = stream_fall_time_s(GROUND_WORLD)
        drift = np.array([*spec.wind_mps, -settling])
        # Where the integrand jumps or turns fast: each puff's release and end of life.
        events, lives = [], []
        for release in (0.2 + fall, 0.4 + fall):
            z = plume.airborne(release)[0][-1, 2]
            life = min(
                z / settling if settling > 0.0 else math.inf, radius / math.hypot(*spec.wind_mps)
            )
            events += [release, release + life]
            lives.append(life)
        release = events[0]
        (c0, *_), (sigma_0, *_), _ = plume.airborne(release)
        for share, miss in ((1e-4, 0.5), (0.3, 0.2), (0.8, 2.0)):
            age = share * min(lives[0], 60.0)
            sigma = math.sqrt(sigma_0**2 + 2.0 * diffusivity * age)
            v = np.append(rng.normal(0.0, 2.0, 2), 0.0)
            side = np.array([-(v - drift)[1], (v - drift)[0], 0.0])
            side *= miss * sigma / np.linalg.norm(side)
            t = release + age + float(rng.uniform(0.5, 4.0))
            p = c0 + drift * age + side + v * (t - release - age)

            def f(
                tau: float,
                p: np.ndarray = p,
                v: np.ndarray = v,
                t: float = t,
                plume: DustPlume = plume,
            ) -> float:
                return float(plume.density((p + v * (tau - t))[None], tau)[0])

            passage = sigma / float(np.linalg.norm(v - drift))
            near = [e + np.geomspace(1e-8, 10.0, 40) for e in events[::2]]
            core = release + age + passage * np.linspace(-8.0, 8.0, 33)
            # Each jump inside a sliver of 2e-11 s left out (at most 1e-11 of the total).
            jumps = np.concatenate([np.array(events) - 1e-11, np.array(events) + 1e-11])
            cuts = np.unique(np.concatenate([jumps, *near, core, [t]]))
            cuts = cuts[(cuts >= events[0]) & (cuts <= t)]
            ref = sum(
                integrate.quad(f, a, b, epsabs=0.0, epsrel=1e-11, limit=200)[0]
                for a, b in itertools.pairwise(cuts)
                if b - a > 3e-11
            )
            assert ref > 0.0
            assert plume.dose(p, v, t) == pytest.approx(ref, rel=DOSE_RELATIVE_ERROR)


def test_extremes_stay_finite() -> None:
    """The highest emission and flow, the thinnest, fastest-spreading, fastest-settling
    puffs in the strongest wind: counts, densities and doses stay finite."""
    flow = 50.0 * BUSHEL_M3
    world = dataclasses.replace(WORLD, flow_m3s=flow)
    for spec in (
        RisingDustSpec(
            emission_per_m3=1e9,
            wind_mps=(40.0, 0.0),
            initial_sigma_m=0.01,
            diffusivity_m2_s=100.0,
            settling_mps=10.0,
            puff_interval_s=0.01,
            domain_radius_m=1000.0,
        ),
        RisingDustSpec(
            emission_per_m3=1e9,
            initial_sigma_m=0.01,
            diffusivity_m2_s=0.0,
            settling_mps=0.0,
            puff_interval_s=10.0,
            release_height_m=10.0,
        ),
    ):
        plume = DustPlume(spec)
        _pour(plume, world, 20.0, 0.5)
        t = 20.0
        centres, sigmas, _ = plume.airborne(t)
        assert plume.emitted(t) > 1e9
        assert np.all(np.isfinite(centres))
        assert np.all(np.isfinite(sigmas))
        probe = np.concatenate([centres, impact_point_world(world)[None]])
        density = plume.density(probe, t)
        assert np.all(np.isfinite(density))
        assert density.max() > 0.0
        dose = plume.dose(impact_point_world(world), np.array([10.0, 0.0, 0.0]), t)
        assert math.isfinite(dose)
        assert dose >= 0.0
