"""Sensor mounts: on the auger tube, on the vehicles, in the world; following the world."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from scenes import Timeline, load_scenario
from scenes.world import MountSpec, WorldState
from sensors.mounts import (
    R_BODY_OPTICAL,
    auger_axis,
    body_optical_rotation,
    local_pose,
    mount_pose,
)

ATOL = 1e-12


@pytest.fixture(scope="module")
def world() -> WorldState:
    return load_scenario("default").world_at(0.0)


def tube(world: WorldState) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    pivot = np.asarray(world.auger_pivot_world_m, dtype=np.float64)
    boot = np.asarray(world.boot_world_m, dtype=np.float64)
    length = float(np.linalg.norm(boot - pivot))
    return pivot, boot, (boot - pivot) / length, length


def rotation_about(axis: np.ndarray, angle_deg: float) -> np.ndarray:
    return Rotation.from_rotvec(math.radians(angle_deg) * axis).as_matrix()


def assert_rigid(T: np.ndarray) -> None:
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0.0, atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])


# -- on the auger tube -----------------------------------------------------------------------


@pytest.mark.parametrize("along", [0.0, 0.25, 0.7, 1.0])
@pytest.mark.parametrize("radial", [-180.0, -90.0, -30.0, 0.0, 45.0, 90.0, 180.0])
def test_auger_mount_sits_on_the_tube_surface_looking_outward(world, along, radial):
    pivot, boot, axis, _ = tube(world)
    T = mount_pose(MountSpec(kind="auger", along_tube=along, radial_deg=radial), world)
    assert_rigid(T)
    on_axis = pivot + along * (boot - pivot)
    offset = T[:3, 3] - on_axis
    radius = world.combine.auger_tube_radius_m
    assert np.linalg.norm(offset) == pytest.approx(radius, abs=ATOL)
    assert offset @ axis == pytest.approx(0.0, abs=ATOL)
    # Zero trims: the optical axis is the outward radial direction, image up the tube axis
    # toward the boot.
    np.testing.assert_allclose(T[:3, 2], offset / radius, rtol=0.0, atol=ATOL)
    np.testing.assert_allclose(-T[:3, 1], axis, rtol=0.0, atol=ATOL)


def test_auger_radial_angle_is_measured_from_underneath(world):
    """The default auger reaches out along +y (the combine's left) and is level across x,
    so underneath is straight down (combine level), 90° (right-handed about pivot → boot)
    is the rear (−x) and 180° is on top."""
    _, _, axis, _ = tube(world)
    assert abs(axis[0]) < 1e-12
    assert axis[1] > 0
    _, _, down = auger_axis(world)
    expected_down = np.array([0.0, 0.0, -1.0]) - axis * -axis[2]
    np.testing.assert_allclose(down, expected_down / np.linalg.norm(expected_down), atol=ATOL)

    def view(radial: float) -> np.ndarray:
        return mount_pose(MountSpec(kind="auger", radial_deg=radial), world)[:3, 2]

    assert view(0.0)[2] < -0.9
    np.testing.assert_allclose(view(90.0), [-1.0, 0.0, 0.0], atol=ATOL)
    np.testing.assert_allclose(view(180.0), -view(0.0), atol=ATOL)
    np.testing.assert_allclose(view(-90.0), [1.0, 0.0, 0.0], atol=ATOL)


@pytest.mark.parametrize(("start", "turn"), [(0.0, 30.0), (-60.0, 150.0), (170.0, -340.0)])
def test_changing_the_radial_angle_rotates_the_camera_about_the_tube(world, start, turn):
    pivot, _, axis, _ = tube(world)
    a = mount_pose(MountSpec(kind="auger", radial_deg=start, pitch_deg=20, yaw_deg=-10), world)
    b = mount_pose(
        MountSpec(kind="auger", radial_deg=start + turn, pitch_deg=20, yaw_deg=-10), world
    )
    R = rotation_about(axis, turn)
    np.testing.assert_allclose(b[:3, :3], R @ a[:3, :3], rtol=0.0, atol=ATOL)
    np.testing.assert_allclose(b[:3, 3] - pivot, R @ (a[:3, 3] - pivot), rtol=0.0, atol=ATOL)


@pytest.mark.parametrize("pitch", [-90.0, -20.0, 0.0, 24.0, 90.0])
@pytest.mark.parametrize("yaw", [-45.0, 0.0, 30.0])
def test_auger_trims_tilt_toward_the_boot_and_image_right(world, pitch, yaw):
    base = mount_pose(MountSpec(kind="auger", radial_deg=20.0), world)
    radial, x_right, up = base[:3, 2], base[:3, 0], -base[:3, 1]
    T = mount_pose(MountSpec(kind="auger", radial_deg=20.0, pitch_deg=pitch, yaw_deg=yaw), world)
    assert_rigid(T)
    np.testing.assert_array_equal(T[:3, 3], base[:3, 3])
    p, y = math.radians(pitch), math.radians(yaw)
    expected = math.cos(p) * math.cos(y) * radial + math.sin(p) * math.cos(y) * up
    expected += math.sin(y) * x_right
    np.testing.assert_allclose(T[:3, 2], expected, rtol=0.0, atol=ATOL)
    # Pitch turns about the image's x axis, so image right stays perpendicular to the
    # plane of radial and tube axis when there is no yaw.
    if yaw == 0.0:
        np.testing.assert_allclose(T[:3, 0], x_right, rtol=0.0, atol=ATOL)
        assert -T[:3, 1] @ up == pytest.approx(math.cos(p), abs=ATOL)


def test_auger_roll_turns_about_the_optical_axis(world):
    base = mount_pose(MountSpec(kind="auger", pitch_deg=24.0), world)
    rolled = mount_pose(MountSpec(kind="auger", pitch_deg=24.0, roll_deg=30.0), world)
    np.testing.assert_allclose(rolled[:3, 2], base[:3, 2], rtol=0.0, atol=ATOL)
    np.testing.assert_allclose(rolled[:3, :3], base[:3, :3] @ rotation_about(np.eye(3)[2], 30.0))


def test_preset_ipm_camera_looks_down_into_the_cart(world):
    """The default scenario's IPM camera (along 0.7, pitch 24° toward the boot) looks
    downward and outward, and the cart centre is in front of it."""
    spec = load_scenario("default").camera("ipm")
    T = mount_pose(spec.mount, world)
    assert T[2, 2] < -0.5
    centre = world.T_world_cart[:3, 3] + np.array([0.0, 0.0, 0.5])
    assert (np.linalg.inv(T) @ np.append(centre, 1.0))[2] > 0.0


# -- vehicles and the world -----------------------------------------------------------------


@pytest.mark.parametrize("kind", ["combine", "cart", "world"])
@pytest.mark.parametrize(
    ("yaw", "pitch", "roll"), [(0.0, 0.0, 0.0), (14.0, 28.0, 0.0), (-120.0, -45.0, 60.0)]
)
def test_vehicle_mounts_compose_parent_and_local(world, kind, yaw, pitch, roll):
    mount = MountSpec(kind=kind, xyz_m=(1.5, -2.0, 3.25), yaw_deg=yaw, pitch_deg=pitch)
    mount = dataclasses.replace(mount, roll_deg=roll)
    parent = {"combine": world.T_world_combine, "cart": world.T_world_cart, "world": np.eye(4)}
    T = mount_pose(mount, world)
    assert_rigid(T)
    np.testing.assert_allclose(T, parent[kind] @ local_pose(mount), rtol=0.0, atol=ATOL)
    local = local_pose(mount)
    np.testing.assert_array_equal(local[:3, 3], [1.5, -2.0, 3.25])
    y, p = math.radians(yaw), math.radians(pitch)
    forward = [math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), -math.sin(p)]
    np.testing.assert_allclose(local[:3, 2], forward, rtol=0.0, atol=ATOL)
    if roll == 0.0:
        # No roll: image right is horizontal in the parent frame, image down has a
        # downward component.
        assert local[2, 0] == pytest.approx(0.0, abs=ATOL)
        assert local[2, 1] <= 0.0


def test_zero_angles_look_along_the_parent_x_axis():
    np.testing.assert_array_equal(body_optical_rotation(0.0, 0.0, 0.0), R_BODY_OPTICAL)
    assert_rigid(local_pose(MountSpec(kind="combine")))
    with pytest.raises(ValueError, match="auger mount has no fixed local pose"):
        local_pose(MountSpec(kind="auger"))


@pytest.mark.parametrize("kind", ["auger", "combine", "cart", "world"])
def test_body_frame_is_x_forward_y_left_z_up(world, kind):
    mount = MountSpec(kind=kind, xyz_m=(0.5, 1.0, 2.0), yaw_deg=30.0, pitch_deg=15.0)
    optical = mount_pose(mount, world)
    body = mount_pose(mount, world, frame="body")
    assert_rigid(body)
    np.testing.assert_array_equal(body[:3, 3], optical[:3, 3])
    np.testing.assert_allclose(body[:3, 0], optical[:3, 2], atol=ATOL)
    np.testing.assert_allclose(body[:3, 1], -optical[:3, 0], atol=ATOL)
    np.testing.assert_allclose(body[:3, 2], -optical[:3, 1], atol=ATOL)


@given(
    kind=st.sampled_from(["auger", "combine", "cart", "world"]),
    along=st.floats(0.0, 1.0),
    radial=st.floats(-180.0, 180.0),
    yaw=st.floats(-360.0, 360.0),
    pitch=st.floats(-90.0, 90.0),
    roll=st.floats(-180.0, 180.0),
)
@settings(max_examples=200, deadline=None)
def test_every_mount_pose_is_a_rigid_transform(world, kind, along, radial, yaw, pitch, roll):
    mount = MountSpec(kind, along, radial, (1.0, 2.0, 3.0), yaw, pitch, roll)
    assert_rigid(mount_pose(mount, world))
    assert_rigid(mount_pose(mount, world, frame="body"))


# -- following the world ----------------------------------------------------------------------

MOUNTS = {
    "auger": MountSpec(kind="auger", along_tube=0.7, radial_deg=15.0, pitch_deg=24.0),
    "auger_tip": MountSpec(kind="auger", along_tube=1.0, radial_deg=-90.0, yaw_deg=10.0),
    "combine": MountSpec(kind="combine", xyz_m=(-14.0, 3.5, 9.0), yaw_deg=14.0, pitch_deg=28.0),
    "cart": MountSpec(kind="cart", xyz_m=(4.0, 0.0, 5.0), pitch_deg=60.0, roll_deg=5.0),
}


def test_mounts_move_rigidly_with_their_vehicle_along_the_timeline():
    """Two times of the default scenario (the combine drives on at 1.788 m/s): each mount
    moves with the vehicle it is on (auger mounts with the combine that carries the
    auger), a world mount stays put."""
    scenario = load_scenario("default")
    timeline = Timeline(scenario)
    w0, w1 = timeline.world_at(0.0), timeline.world_at(3.0)
    moved = w1.T_world_combine[:3, 3] - w0.T_world_combine[:3, 3]
    assert moved[0] == pytest.approx(3.0 * scenario.ground_speed_mps)
    for name, mount in MOUNTS.items():
        parent = w0.T_world_cart if mount.kind == "cart" else w0.T_world_combine
        parent1 = w1.T_world_cart if mount.kind == "cart" else w1.T_world_combine
        G = parent1 @ np.linalg.inv(parent)
        np.testing.assert_allclose(
            mount_pose(mount, w1), G @ mount_pose(mount, w0), rtol=0.0, atol=1e-9, err_msg=name
        )
    fixed = MountSpec(kind="world", xyz_m=(3.0, 4.0, 5.0), yaw_deg=90.0)
    np.testing.assert_array_equal(mount_pose(fixed, w1), mount_pose(fixed, w0))


def _moved_world(world: WorldState, G: np.ndarray) -> WorldState:
    """``world`` with every vehicle and the auger moved by the rigid transform ``G``."""

    def point(p: np.ndarray) -> np.ndarray:
        return G[:3, :3] @ np.asarray(p, dtype=np.float64) + G[:3, 3]

    return dataclasses.replace(
        world,
        T_world_combine=G @ world.T_world_combine,
        T_world_cart=G @ world.T_world_cart,
        T_world_tractor=G @ world.T_world_tractor,
        auger_pivot_world_m=point(world.auger_pivot_world_m),
        boot_world_m=point(world.boot_world_m),
    )


@pytest.mark.parametrize("seed", range(4))
def test_mounts_follow_any_rigid_motion_of_the_machines(world, seed):
    """Turning and tilting the whole machine (a headland turn, a slope) carries every
    vehicle mount and every auger mount with it: "underneath" is the combine's down."""
    rng = np.random.default_rng(seed)
    G = np.eye(4)
    G[:3, :3] = Rotation.from_rotvec(rng.uniform(-0.6, 0.6, 3)).as_matrix()
    G[:3, 3] = rng.uniform(-50.0, 50.0, 3)
    moved = _moved_world(world, G)
    for name, mount in MOUNTS.items():
        np.testing.assert_allclose(
            mount_pose(mount, moved), G @ mount_pose(mount, world), atol=1e-9, err_msg=name
        )


def test_auger_mount_follows_the_auger_when_it_swings(world):
    """Swinging the auger about the combine's vertical through the pivot swings the
    camera with it."""
    pivot, boot, _, _ = tube(world)
    R = rotation_about(np.array([0.0, 0.0, 1.0]), -35.0)
    swung = dataclasses.replace(world, boot_world_m=pivot + R @ (boot - pivot))
    G = np.eye(4)
    G[:3, :3] = R
    G[:3, 3] = pivot - R @ pivot
    for name in ("auger", "auger_tip"):
        np.testing.assert_allclose(
            mount_pose(MOUNTS[name], swung), G @ mount_pose(MOUNTS[name], world), atol=1e-12
        )


# -- errors -------------------------------------------------------------------------------


def test_bad_mounts_and_worlds_are_named(world):
    with pytest.raises(ValueError, match=r"mount\.kind must be one of"):
        mount_pose(MountSpec(kind="roof"), world)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="frame must be 'optical' or 'body'"):
        mount_pose(MountSpec(kind="world"), world, frame="lidar")  # type: ignore[arg-type]
    pivot = np.asarray(world.auger_pivot_world_m)
    with pytest.raises(ValueError, match="pivot and boot coincide"):
        mount_pose(MountSpec(), dataclasses.replace(world, boot_world_m=pivot.copy()))
    vertical = dataclasses.replace(world, boot_world_m=pivot + np.array([0.0, 0.0, 3.0]))
    with pytest.raises(ValueError, match="auger tube is vertical"):
        mount_pose(MountSpec(), vertical)
