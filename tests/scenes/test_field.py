"""The field world: terrain riding, hitch articulation and auger vibration
(scenes/field.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import scenes
from scenes.field import (
    ArticulationSpec,
    Field,
    Terrain,
    TerrainSpec,
    VibrationMode,
    VibrationSpec,
    cart_yaw_rate,
    rest_hitched,
    rest_on_ground,
    steady_articulation_rad,
)
from scenes.running_gear import cart_contacts, cart_hitch_eye, combine_contacts

SCENARIO = scenes.load_scenario("scenario_a")


def _field(**changes: object) -> Field:
    return Field(dataclasses.replace(SCENARIO, **changes))  # type: ignore[arg-type]


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, -115.0])
@pytest.mark.parametrize(("slope_deg", "azimuth_deg"), [(5.0, 0.0), (8.0, 90.0), (12.0, 200.0)])
def test_vehicle_on_a_tilted_plane_reports_its_pitch_and_roll(
    yaw_deg: float, slope_deg: float, azimuth_deg: float
) -> None:
    terrain = Terrain.from_spec(TerrainSpec(slope_deg=slope_deg, slope_azimuth_deg=azimuth_deg))
    contacts = combine_contacts(SCENARIO.combine)
    pose = rest_on_ground(terrain, contacts, math.radians(yaw_deg), 3.0, -2.0)
    grade = math.tan(math.radians(slope_deg))
    az, yaw = math.radians(azimuth_deg), math.radians(yaw_deg)
    # The plane's upward normal is the body's z axis; the body's x axis is the heading
    # lifted onto the plane: rising along the heading by grade·cos(az − yaw).
    normal = np.array([-grade * math.cos(az), -grade * math.sin(az), 1.0])
    np.testing.assert_allclose(pose.T[:3, 2], normal / np.linalg.norm(normal), atol=1e-10)
    along = grade * math.cos(az - yaw)
    across = grade * math.sin(az - yaw)
    assert pose.pitch_rad == pytest.approx(-math.atan(along), abs=1e-10)
    # Roll lifts the left side by the plane's rise to the left of the heading.
    assert pose.roll_rad == pytest.approx(math.asin(across / math.hypot(1.0, grade)), abs=1e-10)
    world = contacts @ pose.T[:3, :3].T + pose.T[:3, 3]
    np.testing.assert_allclose(world[:, 2], terrain.height(world[:, 0], world[:, 1]), atol=1e-12)


def test_contacts_stay_on_rough_terrain_and_poses_are_rigid() -> None:
    terrain = Terrain.from_spec(TerrainSpec(roughness_m=0.5, correlation_length_m=2.0, seed=7))
    rng = np.random.default_rng(3)
    contacts = combine_contacts(SCENARIO.combine)
    wheels, eye = cart_contacts(SCENARIO.cart), cart_hitch_eye(SCENARIO.cart)
    for _ in range(50):
        x, y, yaw = rng.uniform(-200, 200), rng.uniform(-200, 200), rng.uniform(-3, 3)
        pose = rest_on_ground(terrain, contacts, yaw, x, y)
        R = pose.T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        w = contacts @ R.T + pose.T[:3, 3]
        np.testing.assert_allclose(w[:, 2], terrain.height(w[:, 0], w[:, 1]), atol=1e-9)
        np.testing.assert_allclose(pose.T[:2, 3], [x, y], atol=0)
        drawbar = np.array([x, y, float(terrain.height(x, y)) + 0.55])
        cart = rest_hitched(terrain, wheels, eye, drawbar, yaw)
        Tk = cart.T
        np.testing.assert_allclose(Tk[:3, :3] @ eye + Tk[:3, 3], drawbar, atol=1e-12)
        ww = wheels @ Tk[:3, :3].T + Tk[:3, 3]
        np.testing.assert_allclose(ww[:, 2], terrain.height(ww[:, 0], ww[:, 1]), atol=1e-9)


def test_terrain_statistics_match_the_spec() -> None:
    spec = TerrainSpec(roughness_m=0.2, correlation_length_m=6.0, seed=11)
    rng = np.random.default_rng(0)
    heights, lagged = [], []
    for seed in range(40):
        t = Terrain.from_spec(dataclasses.replace(spec, seed=seed))
        p = rng.uniform(-500, 500, (200, 2))
        heights.append(t.height(p[:, 0], p[:, 1]))
        lagged.append(t.height(p[:, 0] + spec.correlation_length_m, p[:, 1]))
    h, hl = np.concatenate(heights), np.concatenate(lagged)
    # Standard deviation roughness_m; correlation exp(-1) one correlation length apart.
    assert np.std(h) == pytest.approx(0.2, rel=0.06)
    assert np.corrcoef(h, hl)[0, 1] == pytest.approx(math.exp(-1.0), abs=0.06)


def test_terrain_gradient_matches_finite_differences() -> None:
    t = Terrain.from_spec(TerrainSpec(roughness_m=0.3, correlation_length_m=4.0, slope_deg=3.0))
    p = np.random.default_rng(1).uniform(-50, 50, (100, 2))
    e = 1e-5
    fd = np.stack(
        [
            (t.height(p[:, 0] + e, p[:, 1]) - t.height(p[:, 0] - e, p[:, 1])) / (2 * e),
            (t.height(p[:, 0], p[:, 1] + e) - t.height(p[:, 0], p[:, 1] - e)) / (2 * e),
        ],
        axis=1,
    )
    np.testing.assert_allclose(t.gradient(p[:, 0], p[:, 1]), fd, atol=1e-8)


def test_straight_path_keeps_the_cart_aligned() -> None:
    field = _field(articulation=ArticulationSpec(enabled=True, weave_m=0.0))
    aligned = dataclasses.replace(SCENARIO)
    for t in (0.0, 17.3, 119.0):
        w = scenes.compose_world(
            dataclasses.replace(SCENARIO, articulation=field.scenario.articulation),
            t,
            scenes.Timeline(aligned).world_at(0.0).grain,
            (1.0, -1.0, 3.85),
            0.0,
            (0.0, 0.0),
            field=field,
        )
        ref = scenes.compose_world(aligned, t, w.grain, (1.0, -1.0, 3.85), 0.0, (0.0, 0.0))
        for name in ("T_world_cart", "T_world_tractor", "T_world_combine"):
            np.testing.assert_allclose(getattr(w, name), getattr(ref, name), atol=1e-12)
        assert w.motion is not None
        np.testing.assert_allclose(w.motion.pour_cart_m, (1.0, -1.0, 3.85), atol=1e-12)


def test_constant_curvature_settles_at_the_steady_articulation() -> None:
    L, R, v = 6.8, 40.0, 2.0

    def rhs(t: float, y: np.ndarray) -> list[float]:
        return [cart_yaw_rate(v, L, v * t / R, float(y[0]))]

    sol = solve_ivp(rhs, (0.0, 200.0), [0.0], rtol=1e-10, atol=1e-12)
    articulation = v * sol.t[-1] / R - sol.y[0, -1]
    assert articulation == pytest.approx(steady_articulation_rad(L, R), abs=1e-8)


def test_weave_articulation_table_matches_an_independent_integration() -> None:
    field = _field(
        articulation=ArticulationSpec(enabled=True, weave_m=1.5, weave_wavelength_m=25.0, seed=4)
    )
    L = field.hitch_length_m

    def rhs(s: float, y: np.ndarray) -> list[float]:
        return [math.sin(field.weave(s)[1] - float(y[0])) / L]

    s_end = SCENARIO.ground_speed_mps * SCENARIO.duration_s
    ts = np.linspace(0.0, s_end, 41)
    sol = solve_ivp(rhs, (0.0, s_end), [field.weave(0.0)[1]], t_eval=ts, rtol=1e-11, atol=1e-13)
    table = np.array([field.cart_yaw(s) for s in ts])
    np.testing.assert_allclose(table, sol.y[0], atol=2e-7)
    # It does swing: the weave turns the tractor by degrees and the cart follows late.
    gap = [abs(field.weave(s)[1] - field.cart_yaw(s)) for s in ts]
    assert max(gap) > math.radians(0.5)


def test_articulation_offsets_the_cart_from_where_gnss_would_place_it() -> None:
    s = dataclasses.replace(
        SCENARIO, articulation=ArticulationSpec(enabled=True, weave_m=1.5, weave_wavelength_m=25.0)
    )
    field = Field(s)
    grain = scenes.Timeline(SCENARIO).world_at(0.0).grain
    offsets = []
    for t in np.linspace(0.0, s.duration_s, 25):
        w = scenes.compose_world(s, t, grain, (0.0, -1.0, 3.85), 0.0, (0.0, 0.0), field=field)
        assert w.motion is not None
        # In the tractor frame the cart sits where the aligned layout says only when the
        # articulation is zero.
        offsets.append(np.hypot(*(np.array(w.motion.pour_cart_m[:2]) - (0.0, -1.0))))
    assert max(offsets) > 0.05


def test_vibration_swings_the_boot_rigidly_only_while_pouring() -> None:
    modes = (VibrationMode(0.4, 3.1, "vertical"), VibrationMode(0.3, 1.7, "lateral"))
    s = dataclasses.replace(SCENARIO, vibration=VibrationSpec(modes=modes, seed=2))
    field = Field(s)
    grain = scenes.Timeline(SCENARIO).world_at(0.0).grain
    still = scenes.compose_world(SCENARIO, 5.0, grain, (0.0, -1.0, 3.85), 0.1, (0.0, 0.0))
    off = scenes.compose_world(s, 5.0, grain, (0.0, -1.0, 3.85), 0.0, (0.0, 0.0), field=field)
    np.testing.assert_allclose(off.boot_world_m, still.boot_world_m, atol=1e-12)
    arm0 = still.boot_world_m - still.auger_pivot_world_m
    angles = []
    for t in np.linspace(0.0, 10.0, 200):
        w = scenes.compose_world(s, t, grain, (0.0, -1.0, 3.85), 0.1, (0.0, 0.0), field=field)
        still_t = scenes.compose_world(SCENARIO, t, grain, (0.0, -1.0, 3.85), 0.1, (0.0, 0.0))
        arm = w.boot_world_m - w.auger_pivot_world_m
        assert np.linalg.norm(arm) == pytest.approx(np.linalg.norm(arm0), abs=1e-9)
        a0 = still_t.boot_world_m - still_t.auger_pivot_world_m
        cos = arm @ a0 / (np.linalg.norm(arm) * np.linalg.norm(a0))
        angles.append(math.degrees(math.acos(min(1.0, cos))))
        # The pour point is the boot without the swing.
        assert w.motion is not None
        np.testing.assert_allclose(w.motion.pour_cart_m, (0.0, -1.0, 3.85), atol=1e-9)
    assert max(angles) <= 0.7 + 1e-9
    assert max(angles) > 0.4


def test_world_after_moves_the_vehicles_by_their_speed() -> None:
    s = dataclasses.replace(SCENARIO, terrain=TerrainSpec(roughness_m=0.1, seed=1))
    w = scenes.Timeline(s).world_at(30.0)
    later = scenes.world_after(w, 0.01)
    dx = later.T_world_combine[0, 3] - w.T_world_combine[0, 3]
    assert dx == pytest.approx(0.01 * s.ground_speed_mps, rel=1e-9)
    assert later.grain is w.grain
    assert scenes.world_after(w, 0.0) is w
