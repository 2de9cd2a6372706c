"""GNSS relative position: Eq. 5.1-5.4, noise statistics, determinism, conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes.constants import EARTH_RADIUS_M
from scenes.gnss import (
    RTK_SIGMA_M,
    AntennaState,
    GnssFix,
    GnssPair,
    GnssPairConfig,
    GnssReceiver,
    GnssReceiverConfig,
    boot_in_tractor_frame,
    extrapolate_fix,
    extrapolate_geodetic,
    geodetic_to_local,
    local_to_geodetic,
    relative_vector,
    relative_vector_geodetic,
    rotation_combine_to_tractor,
    rotation_world_to_vehicle,
)

# Ames, Iowa.
LAT0 = math.radians(42.03)
LON0 = math.radians(-93.62)


class ConstantVelocity:
    """Straight-line truth in the local frame (x north, y west), compass heading."""

    def __init__(self, x0: float, y0: float, heading: float, speed: float) -> None:
        self.x0, self.y0, self.heading, self.speed = x0, y0, heading, speed

    def position(self, t: float) -> np.ndarray:
        s = self.speed * t
        return np.array(
            [self.x0 + s * math.cos(self.heading), self.y0 - s * math.sin(self.heading)]
        )

    def __call__(self, t: float) -> AntennaState:
        x, y = self.position(t)
        return AntennaState(x, y, self.heading, self.speed)


def axes(heading: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward and left unit vectors of a vehicle in (north, west), by construction:
    a compass bearing turns clockwise from north, i.e. towards east = -west."""
    forward = np.array([math.cos(heading), -math.sin(heading)])
    left = np.array([-forward[1], forward[0]])  # forward turned 90° counter-clockwise
    return forward, left


def boot_by_geometry(p_c, p_t, heading_c, heading_t, boot_c) -> np.ndarray:
    """Second implementation of Eq. 5.3: boot to world, then project on the tractor axes."""
    fc, lc = axes(heading_c)
    ft, lt = axes(heading_t)
    boot_world = p_c + boot_c[0] * fc + boot_c[1] * lc
    d = boot_world - p_t
    return np.array([d @ ft, d @ lt])


def noiseless(rate_hz: float, phase_s: float = 0.0) -> GnssReceiverConfig:
    return GnssReceiverConfig(
        rate_hz=rate_hz,
        phase_s=phase_s,
        sigma_position_m=0.0,
        sigma_heading_rad=0.0,
        sigma_speed_mps=0.0,
    )


# -- Eq. 5.3 / 5.4 ------------------------------------------------------------------------


def test_rotation_matrices_follow_compass_bearings() -> None:
    # North seen from a vehicle heading east lies on its left.
    np.testing.assert_allclose(
        rotation_world_to_vehicle(math.pi / 2) @ [1.0, 0.0], [0.0, 1.0], atol=1e-15
    )
    # A vehicle heading north-west (bearing -45°) has north ahead-right.
    h = math.radians(-45.0)
    np.testing.assert_allclose(
        rotation_world_to_vehicle(h) @ [1.0, 0.0], [math.sqrt(0.5), -math.sqrt(0.5)], atol=1e-15
    )
    # R_C,T = R_world,T R_world,C^T.
    tt, tc = 0.4, -0.25
    np.testing.assert_allclose(
        rotation_combine_to_tractor(tt, tc),
        rotation_world_to_vehicle(tt) @ rotation_world_to_vehicle(tc).T,
        atol=1e-15,
    )


def test_boot_in_tractor_frame_hand_cases() -> None:
    # Combine at the origin heading north, boot 1 m ahead and 6 m left: boot at
    # (north 1, west 6). Tractor antenna at (-2, 5).
    r_ct = np.array([-2.0, 5.0])
    boot_c = np.array([1.0, 6.0])
    # Tractor heading east (90°): its forward is -west, its left is north. Boot minus
    # tractor = (3, 1) -> forward -1, left 3.
    np.testing.assert_allclose(
        boot_in_tractor_frame(r_ct, boot_c, math.pi / 2, 0.0), [-1.0, 3.0], atol=1e-12
    )
    # Tractor heading 30°: forward (cos30, -sin30), left (sin30, cos30) in (north, west).
    s3 = math.sqrt(3.0)
    np.testing.assert_allclose(
        boot_in_tractor_frame(r_ct, boot_c, math.radians(30.0), 0.0),
        [3 * s3 / 2 - 0.5, 1.5 + s3 / 2],
        atol=1e-12,
    )
    # Both vehicles heading 30°, same geometry turned with them: the answer does not move.
    rot = np.array([[math.cos(-math.pi / 6), -math.sin(-math.pi / 6)],
                    [math.sin(-math.pi / 6), math.cos(-math.pi / 6)]])  # fmt: skip
    np.testing.assert_allclose(
        boot_in_tractor_frame(rot @ r_ct, boot_c, math.radians(120.0), math.radians(30.0)),
        [-1.0, 3.0],
        atol=1e-12,
    )


def test_boot_in_tractor_frame_broadcasts_and_matches_geometry() -> None:
    rng = np.random.default_rng(3)
    n = 200
    p_c = rng.uniform(-50, 50, (n, 2))
    p_t = p_c + rng.uniform(-10, 10, (n, 2))
    heading_c = rng.uniform(-math.pi, math.pi, n)
    heading_t = heading_c + rng.uniform(-0.5, 0.5, n)
    boot_c = rng.uniform(-8, 8, (n, 2))
    got = boot_in_tractor_frame(p_t - p_c, boot_c, heading_t, heading_c)
    assert got.shape == (n, 2)
    want = np.array(
        [boot_by_geometry(p_c[i], p_t[i], heading_c[i], heading_t[i], boot_c[i]) for i in range(n)]
    )
    np.testing.assert_allclose(got, want, atol=1e-11)


# -- Eq. 5.1 / 5.2 ------------------------------------------------------------------------


def test_noiseless_estimate_is_exact_between_fixes() -> None:
    combine = ConstantVelocity(10.0, -3.0, 0.05, 2.2)
    tractor = ConstantVelocity(8.0, 4.0, 0.08, 2.25)
    boot_c = np.array([-0.4, 6.3])
    config = GnssPairConfig(combine=noiseless(10.0), tractor=noiseless(5.0, phase_s=0.037))
    pair = GnssPair(np.random.default_rng(0), config)
    rng = np.random.default_rng(1)
    dt = 0.01
    n_checked = 0
    for k in range(1000):
        t = k * dt
        pair.poll(t, combine(t), tractor(t))
        if pair.tractor.last_fix is None:
            continue
        # Fixes are up to 0.2 s old; query between this poll and the next and beyond.
        for t_q in (t + dt * rng.uniform(), t + 0.3 * rng.uniform()):
            want = tractor.position(t_q) - combine.position(t_q)
            np.testing.assert_allclose(pair.relative_position(t_q), want, rtol=0, atol=1e-9)
            boot_want = boot_by_geometry(
                combine.position(t_q), tractor.position(t_q), 0.05, 0.08, boot_c
            )
            np.testing.assert_allclose(
                pair.boot_in_tractor(t_q, boot_c), boot_want, rtol=0, atol=1e-9
            )
            n_checked += 1
    assert n_checked > 1900
    # The fixes really were stale: the last tractor fix is older than the last poll.
    assert pair.tractor.last_fix is not None
    assert pair.tractor.last_fix.t_s < 9.99


def test_extrapolate_fix_is_first_order_along_the_heading() -> None:
    fix = GnssFix(t_s=2.0, x_m=1.0, y_m=2.0, heading_rad=math.pi / 2, speed_mps=3.0)
    np.testing.assert_allclose(extrapolate_fix(fix, 2.5), [1.0, 0.5], atol=1e-15)  # east
    np.testing.assert_allclose(extrapolate_fix(fix, 1.0), [1.0, 5.0], atol=1e-15)  # backward
    np.testing.assert_allclose(relative_vector([1.0, 5.0], [0.5, -1.0]), [0.5, 6.0])


def test_receivers_fire_at_their_own_rates() -> None:
    pair = GnssPair(np.random.default_rng(0))  # defaults: combine 10 Hz, tractor 5 Hz
    truth = AntennaState(0.0, 0.0, 0.0, 2.0)
    times_c, times_t = [], []
    t = 0.0
    for _ in range(1000):  # time accumulated in floating point, as a loop would
        fix_c, fix_t = pair.poll(t, truth, truth)
        if fix_c is not None:
            times_c.append(fix_c.t_s)
        if fix_t is not None:
            times_t.append(fix_t.t_s)
        t += 0.01
    assert len(times_c) == 100
    assert len(times_t) == 50
    np.testing.assert_allclose(times_c, np.arange(100) * 0.1, atol=1e-9)
    np.testing.assert_allclose(times_t, np.arange(50) * 0.2, atol=1e-9)


# -- noise ----------------------------------------------------------------------------------


def test_fix_noise_matches_the_configured_sigmas() -> None:
    sigma_p, sigma_h, sigma_v = 0.012, 0.003, 0.04
    config = GnssReceiverConfig(
        rate_hz=10.0, sigma_position_m=sigma_p, sigma_heading_rad=sigma_h, sigma_speed_mps=sigma_v
    )
    receiver = GnssReceiver(config, np.random.default_rng(11))
    truth = AntennaState(5.0, -2.0, 0.3, 2.5)
    n = 20_000
    fixes = [receiver.poll(0.1 * k, truth) for k in range(n)]
    assert all(f is not None for f in fixes)
    err = np.array(
        [[f.x_m - 5.0, f.y_m + 2.0, f.heading_rad - 0.3, f.speed_mps - 2.5] for f in fixes]
    )
    sigmas = np.array([sigma_p, sigma_p, sigma_h, sigma_v])
    # Sample std of n normals has relative sd 1/sqrt(2n) = 0.5 %; allow 3 %.
    np.testing.assert_allclose(err.std(axis=0), sigmas, rtol=0.03)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * sigmas / math.sqrt(n))
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 4 / math.sqrt(n)


def test_relative_position_noise_is_the_two_receivers_combined() -> None:
    def only_position(rate: float) -> GnssReceiverConfig:
        return GnssReceiverConfig(
            rate_hz=rate, sigma_position_m=RTK_SIGMA_M, sigma_heading_rad=0.0, sigma_speed_mps=0.0
        )

    pair = GnssPair(
        np.random.default_rng(5), GnssPairConfig(only_position(5.0), only_position(5.0))
    )
    combine = ConstantVelocity(0.0, 0.0, 0.1, 2.0)
    tractor = ConstantVelocity(-1.0, 6.0, 0.1, 2.0)
    errors = []
    for k in range(20_000):
        t = 0.2 * k
        pair.poll(t, combine(t), tractor(t))
        t_q = t + 0.1  # between fixes; speed and heading are exact so no extra error
        errors.append(pair.relative_position(t_q) - (tractor.position(t_q) - combine.position(t_q)))
    np.testing.assert_allclose(np.std(errors, axis=0), RTK_SIGMA_M * math.sqrt(2.0), rtol=0.03)


def test_same_seed_same_fixes() -> None:
    def run(seed: int) -> list[tuple]:
        pair = GnssPair(np.random.default_rng(seed))
        combine = ConstantVelocity(0.0, 0.0, 0.2, 2.0)
        tractor = ConstantVelocity(0.0, 6.0, 0.25, 2.1)
        out = []
        for k in range(500):
            t = 0.02 * k
            out.append(pair.poll(t, combine(t), tractor(t)))
        return out

    first, second, other = run(42), run(42), run(43)
    for k, (a, b) in enumerate(zip(first, second, strict=True)):
        assert a == b, f"poll {k}: {a} != {b}"
    assert first != other


# -- geodetic forms ------------------------------------------------------------------------


def test_local_geodetic_round_trip() -> None:
    rng = np.random.default_rng(2)
    p = rng.uniform(-2000, 2000, (100, 2))
    lat, lon = local_to_geodetic(p, LAT0, LON0)
    np.testing.assert_allclose(geodetic_to_local(lat, lon, LAT0, LON0), p, rtol=0, atol=1e-8)
    # 1 m north is 1 / R rad of latitude; 1 m west lowers the longitude by 1 / (R cos lat).
    lat1, lon1 = local_to_geodetic([1.0, 1.0], LAT0, LON0)
    assert float(lat1 - LAT0) == pytest.approx(1.0 / EARTH_RADIUS_M, rel=1e-9)
    assert float(lon1 - LON0) == pytest.approx(-1.0 / (EARTH_RADIUS_M * math.cos(LAT0)), rel=1e-9)


def test_geodetic_eq_5_2_matches_local_difference_within_flat_earth_bound() -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        p_c = rng.uniform(-300, 300, 2)
        p_t = p_c + rng.uniform(-10, 10, 2)
        (lat_t, lat_c), (lon_t, lon_c) = local_to_geodetic(np.array([p_t, p_c]), LAT0, LON0)
        got = relative_vector_geodetic(float(lat_t), float(lon_t), float(lat_c), float(lon_c))
        want = p_t - p_c
        # Eq. 5.2 takes cos of the tractor latitude where the local frame uses the origin's:
        # |error| <= |dy| |cos lat0 - cos lat_T| / cos lat0 <= |dy| |dlat| (tan lat0 + |dlat|).
        dlat = abs(float(lat_t) - LAT0)
        bound = abs(want[1]) * dlat * (math.tan(LAT0) + dlat) + 1e-9
        assert abs(got[0] - want[0]) < 1e-8
        assert abs(got[1] - want[1]) <= bound
    # At the origin's latitude the two agree exactly.
    (lat_t, lat_c), (lon_t, lon_c) = local_to_geodetic(
        np.array([[0.0, 6.0], [0.0, 0.0]]), LAT0, LON0
    )
    got = relative_vector_geodetic(float(lat_t), float(lon_t), float(lat_c), float(lon_c))
    np.testing.assert_allclose(got, [0.0, 6.0], atol=1e-8)


def test_geodetic_eq_5_1_matches_local_extrapolation() -> None:
    fix = GnssFix(t_s=0.0, x_m=120.0, y_m=-40.0, heading_rad=0.7, speed_mps=2.5)
    lat, lon = local_to_geodetic(fix.position_m, LAT0, LON0)
    lat2, lon2 = extrapolate_geodetic(float(lat), float(lon), 0.7, 2.5, 0.2)
    got = geodetic_to_local(lat2, lon2, LAT0, LON0)
    want = extrapolate_fix(fix, 0.2)
    # 0.5 m of travel; cos(lat) vs cos(lat0) differ by 120 m / R · tan(lat0) ≈ 2e-5.
    np.testing.assert_allclose(got, want, rtol=0, atol=0.5 * 3e-5)


# -- errors ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: AntennaState(math.nan, 0.0, 0.0, 1.0), "x_m"),
        (lambda: AntennaState(0.0, 0.0, math.inf, 1.0), "heading_rad"),
        (lambda: GnssFix(math.nan, 0.0, 0.0, 0.0, 1.0), "t_s"),
        (lambda: GnssFix(0.0, 0.0, 0.0, 0.0, -math.inf), "speed_mps"),
        (lambda: extrapolate_fix(GnssFix(0.0, 0.0, 0.0, 0.0, 1.0), math.nan), "t_s"),
        (lambda: extrapolate_geodetic(0.7, 0.1, 0.0, 2.0, math.inf), "dt_s"),
        (lambda: relative_vector([0.0, math.nan], [0.0, 0.0]), "p_tractor_m"),
        (lambda: relative_vector_geodetic(0.7, 0.1, math.nan, 0.1), "lat_combine_rad"),
        (lambda: boot_in_tractor_frame([0.0, 1.0], [math.inf, 0.0], 0.0, 0.0), "boot_in_combine_m"),
        (
            lambda: boot_in_tractor_frame([0.0, 1.0, 2.0], [1.0, 0.0], 0.0, 0.0),
            "r_combine_tractor_m",
        ),
        (
            lambda: boot_in_tractor_frame([0.0, 1.0], [1.0, 0.0], math.nan, 0.0),
            "heading_tractor_rad",
        ),
        (lambda: geodetic_to_local(math.nan, 0.0, LAT0, LON0), "lat_rad"),
        (lambda: local_to_geodetic([0.0, 1.0], math.inf, LON0), "origin_lat_rad"),
        (lambda: GnssReceiverConfig(rate_hz=0.0), "rate_hz"),
        (lambda: GnssReceiverConfig(rate_hz=math.nan), "rate_hz"),
        (lambda: GnssReceiverConfig(rate_hz=5.0, sigma_position_m=-0.01), "sigma_position_m"),
        (lambda: GnssPair(np.random), "rng"),  # type: ignore[arg-type]
    ],
)
def test_bad_inputs_name_the_argument(call, name: str) -> None:
    with pytest.raises(ValueError, match=rf"`{name}`"):
        call()


def test_polls_must_not_go_back_in_time_and_estimates_need_fixes() -> None:
    pair = GnssPair(np.random.default_rng(0))
    truth = AntennaState(0.0, 0.0, 0.0, 1.0)
    with pytest.raises(RuntimeError, match="combine, tractor"):
        pair.relative_position(0.0)
    pair.poll(1.0, truth, truth)
    with pytest.raises(ValueError, match=r"`t_s`.*decrease"):
        pair.poll(0.5, truth, truth)
    with pytest.raises(ValueError, match="`t_s`"):
        pair.relative_position(math.nan)
