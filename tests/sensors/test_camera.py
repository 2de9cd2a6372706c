"""Pinhole cameras (seed Eq. 3.15-3.17) against OpenCV and closed-form geometry."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenes import load_scenario
from sensors.camera import PinholeCamera
from sensors.mounts import mount_pose

#: Agreement with OpenCV's projection required by the issue, px.
CV2_ATOL_PX = 1e-9

SEEDS = range(6)


def random_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random OpenCV extrinsic (rvec, tvec: world → camera) and its T_world_cam."""
    rvec = rng.uniform(-math.pi, math.pi, 3) / math.sqrt(3.0)
    tvec = rng.uniform(-20.0, 20.0, 3)
    R_cam_world, _ = cv2.Rodrigues(rvec)
    T_cam_world = np.eye(4)
    T_cam_world[:3, :3] = R_cam_world
    T_cam_world[:3, 3] = tvec
    T_world_cam = np.eye(4)
    T_world_cam[:3, :3] = R_cam_world.T
    T_world_cam[:3, 3] = -R_cam_world.T @ tvec
    return rvec, tvec, T_world_cam


def random_camera(rng: np.random.Generator, T_world_cam: np.ndarray, skew: float) -> PinholeCamera:
    width, height = int(rng.integers(64, 2049)), int(rng.integers(48, 1537))
    return PinholeCamera(
        fx=float(rng.uniform(100.0, 3000.0)),
        fy=float(rng.uniform(100.0, 3000.0)),
        cx=float(rng.uniform(0.3, 0.7) * width),
        cy=float(rng.uniform(0.3, 0.7) * height),
        width=width,
        height=height,
        T_world_cam=T_world_cam,
        skew=skew,
    )


def points_in_front(
    rng: np.random.Generator, camera: PinholeCamera, n: int = 500
) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) world points 0.3-80 m in front of ``camera`` within and beyond its view,
    and their camera-frame coordinates."""
    z = rng.uniform(0.3, 80.0, n)
    xy = rng.uniform(-2.0, 2.0, (n, 2)) * z[:, None]
    cam = np.column_stack([xy, z])
    T = camera.T_world_cam
    return cam @ T[:3, :3].T + T[:3, 3], cam


# -- OpenCV agreement ---------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_project_matches_cv2_project_points(seed):
    rng = np.random.default_rng(seed)
    rvec, tvec, T = random_pose(rng)
    camera = random_camera(rng, T, skew=0.0)
    points, cam = points_in_front(rng, camera)
    uv, depth = camera.project(points)
    expected, _ = cv2.projectPoints(points, rvec, tvec, camera.K, None)
    np.testing.assert_allclose(uv, expected.reshape(-1, 2), rtol=0.0, atol=CV2_ATOL_PX)
    np.testing.assert_allclose(depth, cam[:, 2], rtol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_project_with_skew_matches_cv2(seed):
    """``cv2.projectPoints`` (OpenCV 5.1) reads fx, fy, cx, cy from K and ignores K[0, 1].
    A skewed K factors exactly as a pixel shear times a skew-free K,
    ``K = [[1, s/fy, 0], [0, 1, 0], [0, 0, 1]] · [[fx, 0, cx − s·cy/fy], [0, fy, cy], [0,
    0, 1]]``, so OpenCV projects with the skew-free factor and the shear is applied to its
    pixels. The plain call with the skewed K is checked too: it misses exactly skew·y/z."""
    rng = np.random.default_rng(100 + seed)
    rvec, tvec, T = random_pose(rng)
    skew = float(rng.uniform(-40.0, 40.0))
    camera = random_camera(rng, T, skew=skew)
    points, cam = points_in_front(rng, camera)
    uv, _ = camera.project(points)

    fx, fy, cx, cy = camera.fx, camera.fy, camera.cx, camera.cy
    K_free = np.array([[fx, 0.0, cx - skew * cy / fy], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    shear = np.array([[1.0, skew / fy, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(shear @ K_free, camera.K, rtol=1e-15, atol=1e-12)
    free, _ = cv2.projectPoints(points, rvec, tvec, K_free, None)
    expected = free.reshape(-1, 2) @ shear[:2, :2].T
    np.testing.assert_allclose(uv, expected, rtol=0.0, atol=CV2_ATOL_PX)

    plain, _ = cv2.projectPoints(points, rvec, tvec, camera.K, None)
    plain = plain.reshape(-1, 2)
    y_over_z = (plain[:, 1] - cy) / fy
    np.testing.assert_allclose(
        uv - plain,
        np.column_stack([skew * y_over_z, np.zeros(len(uv))]),
        rtol=0.0,
        atol=CV2_ATOL_PX,
        err_msg="cv2.projectPoints now applies K[0, 1]: compare with it directly",
    )
    np.testing.assert_allclose(y_over_z, cam[:, 1] / cam[:, 2], rtol=0.0, atol=1e-12)


def test_points_behind_the_camera_have_no_pixel():
    camera = PinholeCamera.from_hfov(64, 48, 90.0, np.eye(4))
    uv, depth = camera.project(np.array([[0.1, 0.2, -1.0], [0.0, 0.0, 0.0], [0.1, 0.1, 1.0]]))
    assert np.isnan(uv[:2]).all()
    assert np.isfinite(uv[2]).all()
    np.testing.assert_array_equal(depth, [-1.0, 0.0, 1.0])


# -- back-projection ----------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_back_project_inverts_project(seed):
    rng = np.random.default_rng(200 + seed)
    _, _, T = random_pose(rng)
    camera = random_camera(rng, T, skew=float(rng.uniform(-30.0, 30.0)))
    points, _ = points_in_front(rng, camera)
    uv, depth = camera.project(points)
    np.testing.assert_allclose(camera.back_project(uv, depth), points, rtol=0.0, atol=1e-9)
    # And the other way round: pixels → points → the same pixels.
    uv = rng.uniform(-0.5, [camera.width - 0.5, camera.height - 0.5], (300, 2))
    depth = rng.uniform(0.1, 100.0, 300)
    uv_again, depth_again = camera.project(camera.back_project(uv, depth))
    np.testing.assert_allclose(uv_again, uv, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(depth_again, depth, rtol=1e-12)


@given(
    fx=st.floats(1.0, 1e5),
    fy=st.floats(1.0, 1e5),
    skew=st.floats(-1e3, 1e3),
    u=st.floats(-1e4, 1e4),
    v=st.floats(-1e4, 1e4),
    depth=st.floats(1e-3, 1e4),
)
@settings(max_examples=200, deadline=None)
def test_back_project_round_trip_over_ranges(fx, fy, skew, u, v, depth):
    camera = PinholeCamera(fx, fy, 31.5, 23.5, 64, 48, np.eye(4), skew=skew)
    point = camera.back_project(np.array([[u, v]]), np.array([depth]))
    uv, z = camera.project(point)
    np.testing.assert_allclose(uv[0], [u, v], rtol=1e-9, atol=1e-9 * (1.0 + abs(skew)))
    np.testing.assert_allclose(z, [depth], rtol=1e-12)


def test_back_project_agrees_with_pixel_rays():
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.array([0.3, -0.2, 0.5]))[0]
    T[:3, 3] = [1.0, -2.0, 3.0]
    camera = PinholeCamera(120.0, 135.0, 40.2, 29.6, 81, 61, T, skew=2.5)
    v, u = np.mgrid[0 : camera.height, 0 : camera.width]
    uv = np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)
    rays = camera.pixel_rays_cam().reshape(-1, 3)
    expected = rays @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(camera.back_project(uv, 1.0), expected, rtol=0.0, atol=1e-12)


def test_back_project_names_a_bad_uv():
    camera = PinholeCamera.from_hfov(64, 48, 90.0, np.eye(4))
    with pytest.raises(ValueError, match=r"uv must be \(n, 2\)"):
        camera.back_project(np.zeros((4, 3)), np.ones(4))


# -- field of view (Eq. 3.17) -----------------------------------------------------------------


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))


@pytest.mark.parametrize("hfov", [1.0, 45.0, 90.0, 130.0, 170.0])
@pytest.mark.parametrize(("width", "height"), [(1280, 720), (640, 480), (97, 61), (8, 8)])
def test_field_of_view_from_intrinsics(hfov, width, height):
    """Eq. 3.17 (u0, v0 the half-size with pixel edges at integers, i.e. cx + 0.5 here):
    from_hfov's camera reports its field of view back, the vertical one is 2·atan(v0/fy),
    and both equal the angle between the rays through opposite image edges."""
    camera = PinholeCamera.from_hfov(width, height, hfov, np.eye(4))
    u0, v0 = camera.cx + 0.5, camera.cy + 0.5
    assert u0 == width / 2
    assert v0 == height / 2
    assert camera.hfov_deg == pytest.approx(hfov, rel=1e-12)
    assert camera.hfov_deg == pytest.approx(math.degrees(2.0 * math.atan(u0 / camera.fx)), 1e-12)
    assert camera.vfov_deg == pytest.approx(math.degrees(2.0 * math.atan(v0 / camera.fy)), 1e-12)
    edges = camera.back_project(
        np.array(
            [
                [-0.5, camera.cy],
                [width - 0.5, camera.cy],
                [camera.cx, -0.5],
                [camera.cx, height - 0.5],
            ]
        ),
        1.0,
    )
    assert _angle_deg(edges[0], edges[1]) == pytest.approx(hfov, rel=1e-9)
    assert _angle_deg(edges[2], edges[3]) == pytest.approx(camera.vfov_deg, rel=1e-9)


def test_field_of_view_of_an_off_centre_skewed_camera():
    """With the principal point off centre the two sides add; skew leaves the vertical
    field of view alone (it is the angle in the camera's y-z plane) and the horizontal
    one is measured along the principal row."""
    camera = PinholeCamera(300.0, 280.0, 100.0, 30.0, 320, 200, np.eye(4), skew=12.0)
    ends = camera.back_project(np.array([[-0.5, camera.cy], [319.5, camera.cy]]), 1.0)
    assert camera.hfov_deg == pytest.approx(_angle_deg(ends[0], ends[1]), rel=1e-12)
    top, bottom = camera.back_project(np.array([[10.0, -0.5], [250.0, 199.5]]), 1.0)
    vertical = math.degrees(math.atan2(-top[1], 1.0) + math.atan2(bottom[1], 1.0))
    assert camera.vfov_deg == pytest.approx(vertical, rel=1e-12)
    assert camera.hfov_deg == pytest.approx(
        math.degrees(math.atan(100.5 / 300.0) + math.atan(219.5 / 300.0)), rel=1e-12
    )


def test_from_focal_length():
    camera = PinholeCamera.from_focal_length(640, 480, 500.0, np.eye(4))
    assert (camera.fx, camera.fy, camera.cx, camera.cy, camera.skew) == (
        500.0,
        500.0,
        319.5,
        239.5,
        0.0,
    )
    assert camera.hfov_deg == pytest.approx(math.degrees(2.0 * math.atan(320.0 / 500.0)))
    offset = PinholeCamera.from_focal_length(640, 480, 500.0, np.eye(4), cx=300.25, cy=250.0)
    assert (offset.cx, offset.cy) == (300.25, 250.0)
    same = PinholeCamera.from_hfov(640, 480, camera.hfov_deg, np.eye(4))
    assert same.fx == pytest.approx(500.0, rel=1e-12)


# -- scenario cameras -----------------------------------------------------------------------


def test_from_spec_puts_the_scenario_camera_on_its_mount():
    scenario = load_scenario("default")
    world = scenario.world_at(0.0)
    for spec in scenario.cameras:
        camera = PinholeCamera.from_spec(spec, world)
        assert (camera.width, camera.height) == (spec.width_px, spec.height_px)
        assert camera.hfov_deg == pytest.approx(spec.hfov_deg, rel=1e-12)
        assert camera.fx == camera.fy
        np.testing.assert_array_equal(camera.T_world_cam, mount_pose(spec.mount, world))
    assert PinholeCamera.from_spec(scenario.camera("ipm"), world).hfov_deg == pytest.approx(130.0)


# -- validation ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fx": 0.0}, "fx must be a positive focal length"),
        ({"fy": math.nan}, "fy must be a positive focal length"),
        ({"cx": math.inf}, "cx must be a finite"),
        ({"skew": math.nan}, "skew must be a finite"),
        ({"width": 0}, "width must be a positive whole number"),
        ({"height": 2.5}, "height must be a positive whole number"),
        ({"T_world_cam": np.eye(3)}, r"T_world_cam must be a finite \(4, 4\) pose"),
        ({"T_world_cam": np.diag([1.0, 1.0, -1.0, 1.0])}, "orthonormal and right-handed"),
        ({"T_world_cam": np.diag([2.0, 1.0, 1.0, 1.0])}, "orthonormal and right-handed"),
        ({"T_world_cam": np.diag([1.0, 1.0, 1.0, 2.0])}, "last row"),
    ],
)
def test_invalid_intrinsics_and_poses_name_the_argument(kwargs, message):
    args = {"fx": 100.0, "fy": 100.0, "cx": 31.5, "cy": 23.5, "width": 64, "height": 48}
    args["T_world_cam"] = np.eye(4)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        PinholeCamera(**args)


def test_pose_is_a_read_only_copy():
    T = np.eye(4)
    camera = PinholeCamera.from_hfov(64, 48, 90.0, T)
    T[0, 3] = 5.0
    assert camera.T_world_cam[0, 3] == 0.0
    with pytest.raises(ValueError, match="read-only"):
        camera.T_world_cam[0, 3] = 1.0
    moved = camera.with_pose(T)
    assert moved.T_world_cam[0, 3] == 5.0
    np.testing.assert_array_equal(moved.K, camera.K)


@pytest.mark.parametrize("hfov", [0.0, 180.0, -10.0])
def test_from_hfov_rejects_impossible_fields_of_view(hfov):
    with pytest.raises(ValueError, match="hfov_deg must be in"):
        PinholeCamera.from_hfov(64, 48, hfov, np.eye(4))
