"""The rectified stereo rig: geometry, calibration files, ground-truth disparity and
occlusion against analytic scenes rendered by both renderers."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator

import cv2
import numpy as np
import pytest
import trimesh

from render import Label, MeshPart, Rasterizer, Raycaster, SceneGeometry
from scenes import load_scenario
from sensors.camera import PinholeCamera
from sensors.stereo import (
    IPM_BASELINE_M,
    IPM_HFOV_DEG,
    StereoCamera,
    disparity_from_depth,
    parse_kitti_calib,
)

#: Relative depth agreement of a rendered plane with its analytic depth (the rasterizer
#: is held to 1e-4 in tests/render; the raycaster is float32-exact).
DEPTH_RTOL = 1e-4


# -- helpers ---------------------------------------------------------------------------------


def rotated(rotvec, xyz) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rotvec, dtype=np.float64))[0]
    T[:3, 3] = xyz
    return T


def box_part(name: str, lo, hi, label: Label, material: str) -> MeshPart:
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    mesh = trimesh.creation.box(extents=hi - lo)
    mesh.apply_translation(0.5 * (lo + hi))
    return MeshPart(name, label, material, mesh.vertices, mesh.faces, mesh.vertex_normals)


def plane_part(point, normal, size: float = 200.0) -> MeshPart:
    """A square of side ``size`` m through ``point`` with unit ``normal``."""
    n = np.asarray(normal, dtype=np.float64)
    a = np.cross(n, [0.0, 1.0, 0.0] if abs(n[1]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    h = 0.5 * size
    corners = np.asarray(point) + np.array([-a - b, a - b, a + b, -a + b]) * h
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return MeshPart("plane", Label.GROUND, "soil", corners, faces, np.tile(n, (4, 1)))


@pytest.fixture(scope="module")
def raster() -> Iterator[Rasterizer]:
    r = Rasterizer()
    yield r
    r.close()


@pytest.fixture(scope="module")
def raycast() -> Raycaster:
    return Raycaster()


@pytest.fixture(params=["raster", "raycast"])
def depth_of(request, raster, raycast):
    """``depth_of(scene, camera)``: (H, W) float32 depth from either renderer."""
    if request.param == "raster":
        return lambda scene, camera: raster.render(scene, camera, ("depth",))["depth"]
    return lambda scene, camera: raycast.render(None, camera, ("depth",), scene=scene)["depth"]


def render_pair(depth_of, scene: SceneGeometry, stereo: StereoCamera):
    return depth_of(scene, stereo.left), depth_of(scene, stereo.right)


def out_of_right_view(disparity: np.ndarray) -> np.ndarray:
    """Left pixels whose right-image column u − d falls left of the image (< −0.5)."""
    u = np.arange(disparity.shape[1])[None, :]
    return np.isfinite(disparity) & (u - disparity.astype(np.float64) < -0.5)


# -- geometry ----------------------------------------------------------------------------------


def test_right_camera_is_the_left_one_shifted_along_its_x():
    T = rotated([0.4, -0.3, 1.1], [3.0, -1.0, 2.0])
    stereo = StereoCamera(PinholeCamera.from_focal_length(640, 480, 500.0, T), 0.25)
    right = stereo.right
    np.testing.assert_array_equal(right.K, stereo.left.K)
    np.testing.assert_array_equal(right.T_world_cam[:3, :3], T[:3, :3])
    np.testing.assert_allclose(right.T_world_cam[:3, 3], T[:3, 3] + 0.25 * T[:3, 0], atol=1e-15)
    np.testing.assert_allclose(
        stereo.left.T_cam_world @ right.T_world_cam, stereo.T_left_right, rtol=0.0, atol=1e-12
    )

    rng = np.random.default_rng(0)
    cam = np.column_stack([rng.uniform(-3, 3, (200, 2)), rng.uniform(0.5, 40.0, 200)])
    points = cam @ T[:3, :3].T + T[:3, 3]
    uv_left, z_left = stereo.left.project(points)
    uv_right, z_right = right.project(points)
    np.testing.assert_allclose(z_right, z_left, rtol=1e-12)
    np.testing.assert_allclose(uv_right[:, 1], uv_left[:, 1], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(uv_left[:, 0] - uv_right[:, 0], 500.0 * 0.25 / cam[:, 2], rtol=1e-12)
    np.testing.assert_allclose(stereo.disparity_px(cam[:, 2]), 125.0 / cam[:, 2], rtol=1e-15)


def test_ipm_defaults():
    stereo = StereoCamera.from_hfov(1280, 720, np.eye(4))
    assert (IPM_BASELINE_M, IPM_HFOV_DEG) == (0.20, 130.0)
    assert stereo.baseline_m == 0.20
    assert stereo.left.hfov_deg == pytest.approx(130.0, rel=1e-12)
    assert stereo.right.hfov_deg == pytest.approx(130.0, rel=1e-12)
    assert StereoCamera(stereo.left).baseline_m == IPM_BASELINE_M


def test_projection_matrices_follow_kitti():
    """P2 = K[I|0], P3 = K[I|(−B, 0, 0)]: P3 maps left-camera coordinates to the right
    image, and P3[0, 3] = −f·B as in KITTI's files."""
    T = rotated([0.1, 0.2, -0.3], [1.0, 2.0, 3.0])
    stereo = StereoCamera(PinholeCamera(700.0, 700.0, 600.5, 170.25, 1242, 375, T), 0.54)
    P2, P3 = stereo.P2, stereo.P3
    assert P2.shape == P3.shape == (3, 4)
    assert P3[0, 3] == -700.0 * 0.54
    np.testing.assert_array_equal(P3[1:, 3], [0.0, 0.0])
    np.testing.assert_array_equal(P2[:, :3], stereo.left.K)
    rng = np.random.default_rng(1)
    cam = np.column_stack([rng.uniform(-4, 4, (50, 2)), rng.uniform(1.0, 60.0, 50)])
    points = cam @ T[:3, :3].T + T[:3, 3]
    h = np.column_stack([cam, np.ones(50)])
    for P, camera in ((P2, stereo.left), (P3, stereo.right)):
        x = h @ P.T
        np.testing.assert_allclose(x[:, :2] / x[:, 2:], camera.project(points)[0], atol=1e-9)


@pytest.mark.parametrize(
    ("cx", "cy", "rtol"),
    [
        (639.5, 359.5, 0.0),
        # cv2 finds the rectified principal point from float32 image corners.
        (600.3, 301.7, 1.2e-7),
    ],
)
def test_q_matches_cv2_stereo_rectify(cx, cy, rtol):
    left = PinholeCamera(298.5, 298.5, cx, cy, 1280, 720, np.eye(4))
    stereo = StereoCamera(left, 0.2)
    D = np.zeros(5)
    # OpenCV's T maps left-camera points into the right camera: X_r = X_l − (B, 0, 0).
    R1, R2, P1, P2, Q, *_ = cv2.stereoRectify(
        left.K, D, left.K, D, (1280, 720), np.eye(3), np.array([[-0.2], [0.0], [0.0]])
    )
    np.testing.assert_array_equal(R1, np.eye(3))
    np.testing.assert_array_equal(R2, np.eye(3))
    np.testing.assert_allclose(P1, stereo.P2, rtol=rtol, atol=0.0)
    np.testing.assert_allclose(P2, stereo.P3, rtol=rtol, atol=0.0)
    np.testing.assert_allclose(Q, stereo.Q, rtol=rtol, atol=0.0)


def test_q_reprojects_a_disparity_map_to_the_left_points():
    stereo = StereoCamera(PinholeCamera.from_focal_length(96, 64, 80.0, np.eye(4)), 0.2)
    v, u = np.mgrid[0:64, 0:96].astype(np.float64)
    z = 2.0 + 0.01 * u + 0.02 * v
    disparity = (stereo.focal_px * stereo.baseline_m / z).astype(np.float32)
    points = cv2.reprojectImageTo3D(disparity, stereo.Q)
    uv = np.column_stack([u.ravel(), v.ravel()])
    expected = stereo.left.back_project(uv, z.ravel()).reshape(64, 96, 3)
    np.testing.assert_allclose(points, expected, rtol=1e-6)


def test_rig_needs_square_pixels_no_skew_and_a_baseline():
    square = PinholeCamera.from_focal_length(64, 48, 100.0, np.eye(4))
    with pytest.raises(ValueError, match=r"square pixels .*fx=100.0, fy=101.0"):
        StereoCamera(PinholeCamera(100.0, 101.0, 31.5, 23.5, 64, 48, np.eye(4)))
    with pytest.raises(ValueError, match="no skew"):
        StereoCamera(PinholeCamera(100.0, 100.0, 31.5, 23.5, 64, 48, np.eye(4), skew=1.0))
    for baseline in (0.0, -0.2, math.nan):
        with pytest.raises(ValueError, match="baseline_m must be a positive"):
            StereoCamera(square, baseline)
    with pytest.raises(TypeError, match="left must be a PinholeCamera"):
        StereoCamera("left", 0.2)  # type: ignore[arg-type]


def test_from_spec_builds_the_scenario_rig():
    scenario = load_scenario("default")
    world = scenario.world_at(0.0)
    spec = scenario.camera("ipm")
    stereo = StereoCamera.from_spec(spec, world)
    assert stereo.baseline_m == spec.baseline_m == 0.20
    assert stereo.left.hfov_deg == pytest.approx(130.0)
    np.testing.assert_array_equal(
        stereo.left.T_world_cam, PinholeCamera.from_spec(spec, world).T_world_cam
    )
    moved = stereo.with_pose(np.eye(4))
    np.testing.assert_array_equal(moved.right.T_world_cam[:3, 3], [0.2, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"spec.baseline_m of camera 'chase' must be > 0"):
        StereoCamera.from_spec(scenario.camera("chase"), world)


# -- calibration files ---------------------------------------------------------------------------


def _rig() -> StereoCamera:
    T = rotated([0.3, -1.2, 0.7], [12.345678901234567, -0.1, 3.3])
    return StereoCamera(PinholeCamera(298.4562, 298.4562, 640.1, 359.7, 1280, 720, T), 0.2)


def test_json_round_trip_is_exact():
    stereo = _rig()
    text = stereo.to_json()
    data = json.loads(text)
    assert data["format"] == "grainsim.stereo_calibration"
    assert data["version"] == 1
    assert data["P3"][0][3] == -298.4562 * 0.2
    again = StereoCamera.from_json(text)
    for name in ("fx", "fy", "cx", "cy", "width", "height", "skew"):
        assert getattr(again.left, name) == getattr(stereo.left, name), name
    assert again.baseline_m == stereo.baseline_m
    np.testing.assert_array_equal(again.left.T_world_cam, stereo.left.T_world_cam)
    for name in ("P2", "P3", "Q"):
        np.testing.assert_array_equal(getattr(again, name), getattr(stereo, name))
    assert again.to_json() == text


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"P3": [[1.0] * 4] * 3}, "calibration P3 does not match"),
        ({"K": np.eye(3).tolist()}, "calibration K does not match"),
        ({"format": "kitti"}, "calibration format must be"),
        ({"version": 2}, "calibration version must be 1"),
        ({"baseline_m": 0.0}, "baseline_m must be a positive"),
        ({"colour": "red"}, "unknown keys colour"),
    ],
)
def test_json_that_does_not_add_up_is_rejected(change, message):
    data = _rig().to_dict()
    if "baseline_m" in change:
        for key in ("P3", "Q"):
            data.pop(key)
    data.update(change)
    with pytest.raises(ValueError, match=message):
        StereoCamera.from_dict(data)
    data = _rig().to_dict()
    del data["fx"]
    with pytest.raises(ValueError, match="calibration is missing fx"):
        StereoCamera.from_dict(data)


def test_kitti_calib_text():
    stereo = _rig()
    text = stereo.kitti_calib_text()
    lines = text.splitlines()
    assert [line.split(":")[0] for line in lines] == ["P0", "P1", "P2", "P3", "R0_rect"]
    assert all(len(line.split()) == 13 for line in lines[:4])
    assert len(lines[4].split()) == 10
    assert lines[2].split()[1] == "2.984562000000e+02"  # KITTI's %.12e
    calib = parse_kitti_calib(text)
    for key, expected in (("P0", stereo.P2), ("P1", stereo.P3), ("P2", stereo.P2)):
        np.testing.assert_allclose(calib[key], expected, rtol=1e-12)
    np.testing.assert_allclose(calib["P3"], stereo.P3, rtol=1e-12)
    np.testing.assert_array_equal(calib["R0_rect"], np.eye(3))
    again = StereoCamera.from_kitti_calib(text, 1280, 720, stereo.left.T_world_cam)
    assert again.baseline_m == pytest.approx(0.2, rel=1e-12)
    np.testing.assert_allclose(again.left.K, stereo.left.K, rtol=1e-12)

    T_left_velo = rotated([1.2, -1.2, 1.2], [0.1, -0.2, -0.3])
    with_lidar = parse_kitti_calib(stereo.kitti_calib_text(T_left_velo))
    np.testing.assert_allclose(with_lidar["Tr_velo_to_cam"], T_left_velo[:3], rtol=1e-12)


def test_kitti_calib_of_a_real_kitti_file():
    """KITTI object calib 000000 (cam 2/3 offset from cam 0): baseline from P2 and P3."""
    text = (
        "P0: 7.070493e+02 0.0 6.040814e+02 0.0 0.0 7.070493e+02 1.805066e+02 0.0 0.0 0.0 1.0 "
        "0.0\n"
        "P1: 7.070493e+02 0.0 6.040814e+02 -3.797842e+02 0.0 7.070493e+02 1.805066e+02 0.0 "
        "0.0 0.0 1.0 0.0\n"
        "P2: 7.070493e+02 0.0 6.040814e+02 4.575831e+01 0.0 7.070493e+02 1.805066e+02 "
        "-3.454157e-01 0.0 0.0 1.0 4.981016e-03\n"
        "P3: 7.070493e+02 0.0 6.040814e+02 -3.341081e+02 0.0 7.070493e+02 1.805066e+02 "
        "2.330660e+00 0.0 0.0 1.0 3.201153e-03\n"
        "R0_rect: 9.999128e-01 1.009263e-02 -8.511932e-03 -1.012729e-02 9.999406e-01 "
        "-4.037671e-03 8.470675e-03 4.123522e-03 9.999556e-01\n"
    )
    stereo = StereoCamera.from_kitti_calib(text, 1242, 375)
    assert stereo.baseline_m == pytest.approx((45.75831 + 334.1081) / 707.0493)
    assert stereo.baseline_m == pytest.approx(0.537, abs=0.001)
    with pytest.raises(ValueError, match="no P3 line"):
        StereoCamera.from_kitti_calib(text.replace("P3:", "PX:"), 1242, 375)
    with pytest.raises(ValueError, match="R0_rect must have 9 numbers"):
        parse_kitti_calib("R0_rect: 1 0 0\n")
    with pytest.raises(ValueError, match="line 1 has no 'key:'"):
        parse_kitti_calib("P0 1 2 3\n")


# -- disparity and occlusion -----------------------------------------------------------------


def test_fronto_parallel_plane_has_disparity_fb_over_z_and_no_occlusion(depth_of):
    """A plane at Z = 4 m facing the rig: d = f·B/Z = 20 px at every pixel; the only
    pixels the right camera misses are the 20 leftmost columns, outside its image."""
    stereo = StereoCamera(PinholeCamera.from_focal_length(160, 90, 400.0, np.eye(4)), 0.2)
    scene = SceneGeometry([plane_part((0.0, 0.0, 4.0), (0.0, 0.0, -1.0))])
    depth_left, depth_right = render_pair(depth_of, scene, stereo)
    disparity, occluded = disparity_from_depth(depth_left, depth_right, stereo)
    assert disparity.dtype == np.float32
    assert occluded.dtype == np.bool_
    np.testing.assert_allclose(disparity, 20.0, rtol=DEPTH_RTOL)
    expected = np.zeros((90, 160), dtype=bool)
    expected[:, :20] = True
    np.testing.assert_array_equal(occluded, expected)


@pytest.mark.parametrize(
    ("normal", "stand_off"),
    [((0.8, 0.0, -0.6), 3.0), ((-0.8, 0.0, -0.6), 3.0), ((0.3, -0.9, -0.3), 1.5)],
)
def test_slanted_plane_has_analytic_disparity_and_no_occlusion(depth_of, normal, stand_off):
    """A plane tilted 53° (either way) or 72° from facing the rig: disparity f·B/Z at every pixel
    with Z from the ray-plane intersection, and no occlusion — inverse depth interpolates
    exactly along rows however steep the disparity gradient."""
    T = rotated([0.05, -0.1, 0.02], [0.3, 0.2, -0.1])
    stereo = StereoCamera(PinholeCamera.from_focal_length(200, 120, 180.0, T), 0.3)
    n_cam = np.asarray(normal) / np.linalg.norm(normal)
    point_cam = -stand_off * n_cam
    to_world = T[:3, :3]
    scene = SceneGeometry(
        [plane_part(to_world @ point_cam + T[:3, 3], to_world @ n_cam, size=400.0)]
    )
    depth_left, depth_right = render_pair(depth_of, scene, stereo)
    rays = stereo.left.pixel_rays_cam()
    with np.errstate(divide="ignore"):
        z = (point_cam @ n_cam) / (rays @ n_cam)
    z = np.where(z > 0, z, np.nan)
    disparity, occluded = disparity_from_depth(depth_left, depth_right, stereo)
    expected = stereo.focal_px * stereo.baseline_m / z
    seen = np.isfinite(expected) & (z < 150.0)
    assert seen.mean() > 0.5
    np.testing.assert_allclose(disparity[seen], expected[seen], rtol=DEPTH_RTOL)
    assert np.ptp(disparity[seen]) > 5.0, "the plane should be steep in disparity"
    np.testing.assert_array_equal(occluded, out_of_right_view(disparity))


@pytest.mark.parametrize(
    ("f", "z_box", "z_wall", "edge_u"),
    [
        # Aligned: d_box = 40 px, d_wall = 20 px and the box edge on a pixel boundary, so
        # the right image is sampled exactly at pixel centres.
        (400.0, 2.0, 4.0, 100.5),
        # Unaligned: d_box = 45.48 px, d_wall = 18.70 px, strip 26.78 px.
        (391.3, 1.7207, 4.1839, 93.77),
    ],
)
def test_box_in_front_of_a_wall_occludes_a_strip_of_known_width(depth_of, f, z_box, z_wall, edge_u):
    """A box face at Z_box in front of a wall at Z_wall, its left edge at left-image
    column ``edge_u``. The right camera, B to the right, sees the box shifted left by
    d_box = f·B/Z_box and the wall by only d_wall = f·B/Z_wall, so the box covers the wall
    points the left camera sees in the strip

        edge_u − w ≤ u < edge_u,   w = d_box − d_wall = f·B·(1/Z_box − 1/Z_wall) px

    (a wall point at left column u is at right column u − d_wall; it is hidden when that
    is right of the box edge's right column edge_u − d_box). The box's own left face is
    seen by neither camera (its edge is left of both optical centres).

    With pixel sampling: the wall pixel u is occluded when its right column u − d_wall is
    at or beyond the midpoint between the last right-image column the box leaves free,
    ceil(edge_u − d_box) − 1, and the first it covers (the documented rule). Everything
    right of the box and the box itself is seen by both cameras."""
    W, H, B = 240, 120, 0.2
    stereo = StereoCamera(PinholeCamera.from_focal_length(W, H, f, np.eye(4)), B)
    cx, cy = stereo.left.cx, stereo.left.cy
    x_edge = (edge_u - cx) * z_box / f
    y_half = 40.0 * z_box / f  # box rows: cy ± 40 px
    assert x_edge < 0.0
    scene = SceneGeometry(
        [
            box_part("wall", (-50, -50, z_wall), (50, 50, z_wall + 0.5), Label.GROUND, "soil"),
            box_part(
                "box", (x_edge, -y_half, z_box), (1.0, y_half, z_box + 0.1), Label.CART, "metal"
            ),
        ]
    )
    depth_left, depth_right = render_pair(depth_of, scene, stereo)
    disparity, occluded = disparity_from_depth(depth_left, depth_right, stereo)

    d_box, d_wall = f * B / z_box, f * B / z_wall
    width = d_box - d_wall
    box_right_edge_u = cx + f * 1.0 / z_box
    box_cols = (np.arange(W) > edge_u) & (np.arange(W) < box_right_edge_u)
    first_covered = math.ceil(edge_u - d_box)
    first_hidden = math.ceil(first_covered - 0.5 + d_wall)
    last_wall = math.ceil(edge_u) - 1
    # The prediction is not on a knife edge of float32 rounding.
    for x in (edge_u, edge_u - d_box, first_covered - 0.5 + d_wall):
        assert abs(x - round(x)) > 0.02
    expected_row = out_of_right_view(np.full((1, W), d_wall, dtype=np.float32))[0]
    expected_row[first_hidden : last_wall + 1] = True
    assert abs(expected_row[first_hidden : last_wall + 1].sum() - width) <= 1.0

    rows = np.abs(np.arange(H) - cy) < 39.0  # well inside the box's rows
    clear = np.abs(np.arange(H) - cy) > 41.0  # well outside them
    for v in np.flatnonzero(rows):
        np.testing.assert_array_equal(occluded[v], expected_row, err_msg=f"row {v}")
        np.testing.assert_allclose(disparity[v, box_cols], d_box, rtol=DEPTH_RTOL)
    for v in np.flatnonzero(clear):
        np.testing.assert_array_equal(occluded[v], out_of_right_view(disparity[v : v + 1])[0])
        np.testing.assert_allclose(disparity[v], d_wall, rtol=DEPTH_RTOL)


def test_disparity_and_occlusion_without_rendering():
    """Hand-made maps: no depth gives NaN disparity and no occlusion; nothing in the right
    map (sky) hides nothing; a near object in the right map hides the left point."""
    stereo = StereoCamera(PinholeCamera.from_focal_length(8, 2, 10.0, np.eye(4)), 0.2)
    left = np.full((2, 8), 1.0)  # d = 2 px everywhere
    left[0, 5] = np.nan
    left[1, 6] = -1.0
    right = np.full((2, 8), np.nan)
    right[1, 3] = 0.5  # seen at right column 3 (d = 4): nearer than left pixel 5's point
    disparity, occluded = disparity_from_depth(left, right, stereo)
    assert np.isnan(disparity[0, 5])
    assert np.isnan(disparity[1, 6])
    np.testing.assert_array_equal(disparity[0, [0, 1, 2, 3, 4, 6, 7]], 2.0)
    # Columns 0, 1 fall outside the right image (u − 2 < −0.5); row 1 column 5 maps onto
    # right column 3 exactly, where something nearer is; columns 4 and 6 map onto right
    # columns 2 and 4, which see nothing.
    expected = np.zeros((2, 8), dtype=bool)
    expected[:, :2] = True
    expected[1, 5] = True
    np.testing.assert_array_equal(occluded, expected)


def test_depth_step_tolerance():
    """A left point 0.4 % behind the right map's surface (a quantised depth) is occluded
    at the default tolerance and seen once the depth step covers it."""
    stereo = StereoCamera(PinholeCamera.from_focal_length(16, 1, 100.0, np.eye(4)), 0.2)
    left = np.full((1, 16), 2.008)
    right = np.full((1, 16), 2.0)
    _, occluded = disparity_from_depth(left, right, stereo)
    assert occluded[0, 10:].all()
    _, occluded = disparity_from_depth(left, right, stereo, depth_atol_m=0.005)
    assert not occluded[0, 10:].any()
    _, occluded = disparity_from_depth(left, right, stereo, depth_rtol=0.003)
    assert not occluded[0, 10:].any()


def test_disparity_arguments_are_checked():
    stereo = StereoCamera(PinholeCamera.from_focal_length(8, 4, 10.0, np.eye(4)), 0.2)
    good = np.ones((4, 8))
    with pytest.raises(ValueError, match=r"depth_right_m must be \(H, W\) = \(4, 8\)"):
        disparity_from_depth(good, np.ones((8, 4)), stereo)
    with pytest.raises(ValueError, match="depth_rtol must be finite and >= 0"):
        disparity_from_depth(good, good, stereo, depth_rtol=-1.0)
    with pytest.raises(ValueError, match="depth_atol_m must be finite and >= 0"):
        disparity_from_depth(good, good, stereo, depth_atol_m=math.nan)
