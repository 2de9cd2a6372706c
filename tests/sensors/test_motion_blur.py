"""Motion blur over the exposure (sensors.motion_blur) and in the stereo capture: the
velocity method and the sub-frame mean against the analytic box blur of a fronto-parallel
plane, each piece against a second implementation, the two methods against each other on
a rendered scene, off meaning off, and the longest exposure under the strongest
vibration."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest

import scenes
from render.geometry import Label
from render.raster import Rasterizer
from scenes.field import VibrationMode, VibrationSpec
from scenes.imaging import MotionBlurSpec
from scenes.world import CameraSpec, WorldState, translation, world_after
from sensors.camera import PinholeCamera
from sensors.capture import StereoCapturer, frame_rng, sized
from sensors.imaging import form_image
from sensors.motion_blur import (
    LABEL_COUNT,
    MAX_TAP_SPACING_PX,
    RADIANCE_CEILING,
    MotionFrame,
    blur_along,
    body_poses,
    image_motion,
    mean_radiance,
    subframe_offsets,
    velocity_blur,
)

#: The synthetic plane's image: W × H px, a camera of this field of view, the plane this
#: far along the optical axis.
PLANE_W_PX, PLANE_H_PX, PLANE_HFOV_DEG, PLANE_DEPTH_M = 256, 8, 60.0, 4.0
#: The texture: mean, amplitude and period (px) of a cosine across the image.
MEAN, AMPLITUDE, PERIOD_PX = 0.5, 0.4, 32.0
#: The blur the plane gets over the exposure, px.
BLUR_PX = 12.0

#: The rendered scene of the agreement tests: a 96 × 64 IPM pair of the default scenario
#: 5 s into the unload, with a 40° field of view (so the auger's swing moves the image by
#: pixels) and the auger swinging in both axes.
SCENE_T_S = 5.0
SCENE_HFOV_DEG = 40.0
SCENE_MODES = (VibrationMode(3.0, 5.0, "vertical"), VibrationMode(3.0, 4.0, "lateral"))
#: Fixed exposure of the agreement tests, s (a tenth of the fastest swing's period, so the
#: image motion is close to straight over it).
SCENE_EXPOSURE_S = 0.02
#: Radiance at which the 8-bit image of the agreement tests saturates (noise off, linear
#: tone): one 8-bit step is this / 255 of radiance.
FULL_SCALE_RADIANCE = 0.5


def _identity_poses() -> np.ndarray:
    return np.tile(np.eye(4), (LABEL_COUNT, 1, 1))


def _plane_camera(T_world_cam: np.ndarray | None = None) -> PinholeCamera:
    """The plane's camera, at the world origin looking along +z unless posed."""
    pose = np.eye(4) if T_world_cam is None else T_world_cam
    return PinholeCamera.from_hfov(PLANE_W_PX, PLANE_H_PX, PLANE_HFOV_DEG, pose)


def _cosine(u: np.ndarray) -> np.ndarray:
    """The plane's radiance at image column ``u`` (px) of the camera at t."""
    return MEAN + AMPLITUDE * np.cos(2.0 * math.pi * u / PERIOD_PX)


def _image(columns: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 image whose column j holds ``columns[j]`` in every row and
    channel."""
    return np.broadcast_to(
        np.asarray(columns, dtype=np.float32)[None, :, None], (PLANE_H_PX, PLANE_W_PX, 3)
    ).copy()


def _box_blurred_cosine(u: np.ndarray, width_px: float) -> np.ndarray:
    """The analytic box blur of width ``width_px`` of :func:`_cosine`."""
    return MEAN + AMPLITUDE * np.sinc(width_px / PERIOD_PX) * np.cos(2.0 * math.pi * u / PERIOD_PX)


def _cosine_bound(spacing_px: float) -> float:
    """Largest error of a mean of bilinear samples ``spacing_px`` apart (midpoints) of the
    cosine against its box blur: the midpoint rule errs by at most h²/24 · max|f''|, each
    linearly interpolated sample by at most 1/8 · max|f''| (pixel spacing 1), plus float32
    rounding."""
    curvature = AMPLITUDE * (2.0 * math.pi / PERIOD_PX) ** 2
    return curvature * (spacing_px**2 / 24.0 + 1.0 / 8.0) + 1e-5


def _interior(width_px: float) -> slice:
    margin = math.ceil(0.5 * width_px) + 2
    return slice(margin, PLANE_W_PX - margin)


def _sliding_plane(shift_m: float) -> tuple[MotionFrame, MotionFrame, MotionFrame]:
    """The camera at t (identity pose) and at the start and end of an exposure over which
    it slides ``shift_m`` along its +x, past a world-fixed plane."""
    poses = _identity_poses()
    return (
        MotionFrame(_plane_camera(), poses),
        MotionFrame(_plane_camera(translation((-0.5 * shift_m, 0.0, 0.0))), poses),
        MotionFrame(_plane_camera(translation((0.5 * shift_m, 0.0, 0.0))), poses),
    )


def _plane_shift_m(blur_px: float) -> float:
    return blur_px * PLANE_DEPTH_M / _plane_camera().fx


def _plane_depth() -> np.ndarray:
    return np.full((PLANE_H_PX, PLANE_W_PX), PLANE_DEPTH_M, dtype=np.float32)


def _labels(label: Label) -> np.ndarray:
    return np.full((PLANE_H_PX, PLANE_W_PX), int(label), dtype=np.uint8)


# -- the velocity method against the analytic box blur --------------------------------


def test_a_sliding_camera_moves_a_plane_by_f_b_over_z() -> None:
    at, start, end = _sliding_plane(_plane_shift_m(BLUR_PX))
    start_uv, end_uv = image_motion(_plane_depth(), _labels(Label.GROUND), at, start, end)
    v, u = np.mgrid[0:PLANE_H_PX, 0:PLANE_W_PX].astype(np.float64)
    # The camera moves right, so the plane moves left: from u + v/2 to u − v/2.
    np.testing.assert_allclose(start_uv[..., 0], u + 0.5 * BLUR_PX, atol=1e-3)
    np.testing.assert_allclose(end_uv[..., 0], u - 0.5 * BLUR_PX, atol=1e-3)
    np.testing.assert_allclose(start_uv[..., 1], v, atol=1e-3)
    np.testing.assert_allclose(end_uv[..., 1], v, atol=1e-3)


@pytest.mark.parametrize("mover", ["camera", "cart"])
def test_velocity_blur_of_a_moving_plane_is_the_analytic_box_blur(mover: str) -> None:
    """A cosine on a fronto-parallel plane moving BLUR_PX px over the exposure, once by
    the camera sliding past the world-fixed ground, once by the cart carrying it past a
    still camera: away from the borders the result is the cosine's box blur (amplitude
    times sinc(v/P)) within the bound of the samples' spacing and interpolation."""
    shift = _plane_shift_m(BLUR_PX)
    if mover == "camera":
        at, start, end = _sliding_plane(shift)
        label = Label.GROUND
    else:
        cart = int(Label.CART)
        frames = []
        for x in (0.0, 0.5 * shift, -0.5 * shift):
            poses = _identity_poses()
            poses[cart] = translation((x, 0.0, 0.0))
            frames.append(MotionFrame(_plane_camera(), poses))
        at, start, end = frames
        label = Label.CART
    u = np.arange(PLANE_W_PX, dtype=np.float64)
    taps = 9
    blurred = velocity_blur(
        _image(_cosine(u)), _plane_depth(), _labels(label), at, start, end, taps
    )
    inside = _interior(BLUR_PX)
    expected = _box_blurred_cosine(u, BLUR_PX)
    error = np.abs(blurred[:, inside, :] - expected[None, inside, None]).max()
    assert error <= _cosine_bound(BLUR_PX / taps)
    # the blur is far larger than the bound: the test sees it
    assert np.abs(_cosine(u) - expected)[inside].max() > 10 * _cosine_bound(BLUR_PX / taps)


def test_a_short_motion_gets_samples_half_a_pixel_apart() -> None:
    """2 px of motion with 64 taps allowed: 4 samples (MAX_TAP_SPACING_PX apart), within
    the bound of that spacing."""
    blur_px, taps = 2.0, 64
    at, start, end = _sliding_plane(_plane_shift_m(blur_px))
    u = np.arange(PLANE_W_PX, dtype=np.float64)
    blurred = velocity_blur(
        _image(_cosine(u)), _plane_depth(), _labels(Label.GROUND), at, start, end, taps
    )
    inside = _interior(blur_px)
    error = np.abs(blurred[:, inside, 0] - _box_blurred_cosine(u, blur_px)[inside]).max()
    assert error <= _cosine_bound(MAX_TAP_SPACING_PX)


def test_a_body_that_does_not_move_keeps_its_pixels_exactly() -> None:
    """Only the cart moves; the ground-labelled plane keeps every value bit for bit."""
    shift = _plane_shift_m(BLUR_PX)
    frames = []
    for x in (0.0, 0.5 * shift, -0.5 * shift):
        poses = _identity_poses()
        poses[int(Label.CART)] = translation((x, 0.0, 0.0))
        frames.append(MotionFrame(_plane_camera(), poses))
    image = _image(_cosine(np.arange(PLANE_W_PX, dtype=np.float64)))
    at, start, end = frames
    out = velocity_blur(image, _plane_depth(), _labels(Label.GROUND), at, start, end, 9)
    np.testing.assert_array_equal(out, image)


def _rot_y(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    T = np.eye(4)
    T[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    return T


def test_the_sky_turns_with_the_camera_and_ignores_its_travel() -> None:
    """No depth: a direction at infinity. A camera that yaws by ±φ/2 and travels 100 m
    moves the centre pixel's sky to cx ∓ f·tan(φ/2) (the image shifts against the turn);
    the travel alone moves nothing."""
    phi = math.radians(4.0)
    poses = _identity_poses()
    cam = _plane_camera()
    far = translation((100.0, 0.0, 0.0))
    at = MotionFrame(cam, poses)
    start = MotionFrame(_plane_camera(far @ _rot_y(-0.5 * phi)), poses)
    end = MotionFrame(_plane_camera(far @ _rot_y(0.5 * phi)), poses)
    sky = np.full((PLANE_H_PX, PLANE_W_PX), np.nan, dtype=np.float32)
    start_uv, end_uv = image_motion(sky, _labels(Label.SKY), at, start, end)
    centre = (round(cam.cy), round(cam.cx))  # cx = (W − 1)/2 lies between two columns
    u = float(centre[1])
    expected = cam.cx + cam.fx * math.tan(math.atan((u - cam.cx) / cam.fx) + 0.5 * phi)
    assert start_uv[centre][0] == pytest.approx(expected, abs=1e-3)
    expected = cam.cx + cam.fx * math.tan(math.atan((u - cam.cx) / cam.fx) - 0.5 * phi)
    assert end_uv[centre][0] == pytest.approx(expected, abs=1e-3)
    travel = MotionFrame(_plane_camera(far), poses)
    start_uv, end_uv = image_motion(sky, _labels(Label.SKY), at, travel, travel)
    v, uu = np.mgrid[0:PLANE_H_PX, 0:PLANE_W_PX].astype(np.float64)
    np.testing.assert_allclose(start_uv[..., 0], uu, atol=1e-3)
    np.testing.assert_allclose(end_uv[..., 1], v, atol=1e-3)


def test_a_point_that_ends_behind_the_camera_stays_at_its_pixel() -> None:
    """The camera drives 2 m forward through a plane 1 m ahead: at the end every point is
    behind it, so the end stays at the pixel; the start projects as usual."""
    poses = _identity_poses()
    depth = np.full((PLANE_H_PX, PLANE_W_PX), 1.0, dtype=np.float32)
    at = MotionFrame(_plane_camera(), poses)
    start = MotionFrame(_plane_camera(translation((0.0, 0.0, -0.5))), poses)
    end = MotionFrame(_plane_camera(translation((0.0, 0.0, 2.0))), poses)
    start_uv, end_uv = image_motion(depth, _labels(Label.GROUND), at, start, end)
    v, u = np.mgrid[0:PLANE_H_PX, 0:PLANE_W_PX].astype(np.float64)
    np.testing.assert_array_equal(end_uv[..., 0], u)
    np.testing.assert_array_equal(end_uv[..., 1], v)
    cam = at.camera
    np.testing.assert_allclose(start_uv[..., 0], cam.cx + (u - cam.cx) / 1.5, atol=1e-3)
    out = velocity_blur(_image(_cosine(u[0])), depth, _labels(Label.GROUND), at, start, end, 9)
    assert np.all(np.isfinite(out))


# -- each piece against a second implementation ----------------------------------------


def _reference_blur(
    radiance: np.ndarray, start_uv: np.ndarray, end_uv: np.ndarray, taps: int
) -> np.ndarray:
    """blur_along in float64, one pixel at a time."""
    h, w, _ = radiance.shape
    img = radiance.astype(np.float64)
    out = np.zeros_like(img)
    for v in range(h):
        for u in range(w):
            p = np.array([u, v], dtype=np.float64)
            a, b = start_uv[v, u].astype(np.float64), end_uv[v, u].astype(np.float64)
            n = int(min(taps, max(1, math.ceil(np.linalg.norm(b - a) / MAX_TAP_SPACING_PX))))
            for k in range(n):
                s = (k + 0.5) / n
                q = 2.0 * p - ((1.0 - s) * a + s * b)
                x, y = np.clip(q[0], 0.0, w - 1.0), np.clip(q[1], 0.0, h - 1.0)
                i, j = min(int(x), w - 2), min(int(y), h - 2)
                fx, fy = x - i, y - j
                out[v, u] += (
                    (1 - fx) * (1 - fy) * img[j, i]
                    + fx * (1 - fy) * img[j, i + 1]
                    + (1 - fx) * fy * img[j + 1, i]
                    + fx * fy * img[j + 1, i + 1]
                ) / n
    return out


def test_blur_along_is_the_per_pixel_reference_with_border_clamping() -> None:
    rng = np.random.default_rng(7)
    h, w = 12, 17
    radiance = rng.random((h, w, 3), dtype=np.float32)
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    centre = np.stack([u, v], axis=-1)
    half = rng.normal(0.0, 4.0, (h, w, 2)).astype(np.float32)  # reaches past every border
    start, end = centre - half, centre + half + rng.normal(0.0, 1.0, (h, w, 2)).astype(np.float32)
    for taps in (1, 5, 64):
        np.testing.assert_allclose(
            blur_along(radiance, start, end, taps),
            _reference_blur(radiance, start, end, taps),
            rtol=1e-5,
            atol=1e-6,
        )


def test_image_motion_is_projecting_the_moved_points() -> None:
    """Random depths, labels, body poses and cameras: each end point is the pixel's
    back-projected point moved by its label's body and projected by PinholeCamera."""
    rng = np.random.default_rng(3)
    h, w = 10, 14

    def pose() -> np.ndarray:
        angles = rng.normal(0.0, 0.05, 3)
        T = _rot_y(angles[0])
        c, s = math.cos(angles[1]), math.sin(angles[1])
        T[:3, :3] = T[:3, :3] @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        T[:3, 3] = rng.normal(0.0, 0.1, 3)
        return T

    def frame() -> MotionFrame:
        poses = np.stack([pose() for _ in range(LABEL_COUNT)])
        return MotionFrame(PinholeCamera.from_hfov(w, h, 70.0, pose()), poses)

    at, start, end = frame(), frame(), frame()
    depth = rng.uniform(3.0, 8.0, (h, w)).astype(np.float32)
    labels = rng.integers(1, LABEL_COUNT, (h, w)).astype(np.uint8)
    got = image_motion(depth, labels, at, start, end)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    points = at.camera.back_project(uv, depth.ravel().astype(np.float64))
    ids = labels.ravel()
    for there, uv_got in zip((start, end), got, strict=True):
        moved = np.empty_like(points)
        for k, (p, label) in enumerate(zip(points, ids, strict=True)):
            M = there.body_poses[label] @ np.linalg.inv(at.body_poses[label])
            moved[k] = M[:3, :3] @ p + M[:3, 3]
        expected, z = there.camera.project(moved)
        assert np.all(z > 0.0)
        np.testing.assert_allclose(uv_got.reshape(-1, 2), expected, atol=2e-3)


def test_velocity_blur_is_blur_along_of_image_motion() -> None:
    rng = np.random.default_rng(5)
    at, start, end = _sliding_plane(_plane_shift_m(7.3))
    depth = rng.uniform(2.0, 6.0, (PLANE_H_PX, PLANE_W_PX)).astype(np.float32)
    depth[:, :10] = np.nan
    radiance = rng.random((PLANE_H_PX, PLANE_W_PX, 3), dtype=np.float32)
    labels = _labels(Label.CROP)
    uv = image_motion(depth, labels, at, start, end)
    np.testing.assert_array_equal(
        velocity_blur(radiance, depth, labels, at, start, end, 9), blur_along(radiance, *uv, 9)
    )


def test_a_region_of_the_velocity_blur_is_the_whole_blurs_pixels() -> None:
    rng = np.random.default_rng(6)
    at, start, end = _sliding_plane(_plane_shift_m(7.3))
    depth = rng.uniform(2.0, 6.0, (PLANE_H_PX, PLANE_W_PX)).astype(np.float32)
    radiance = rng.random((PLANE_H_PX, PLANE_W_PX, 3), dtype=np.float32)
    labels = _labels(Label.CROP)
    whole = velocity_blur(radiance, depth, labels, at, start, end, 9)
    region = (slice(1, PLANE_H_PX - 1), slice(11, 40))
    part = velocity_blur(radiance, depth, labels, at, start, end, 9, region)
    np.testing.assert_array_equal(part[region], whole[region])
    outside = np.ones(part.shape[:2], dtype=bool)
    outside[region] = False
    assert not part[outside].any()
    with pytest.raises(ValueError, match="region must be"):
        velocity_blur(radiance, depth, labels, at, start, end, 9, (slice(5, 5), slice(0, 9)))


def test_body_poses_follow_each_labels_body() -> None:
    world = scenes.load_scenario("default").world_at(0.0)
    poses = body_poses(world)
    assert poses.shape == (LABEL_COUNT, 4, 4)
    for label in (Label.CART, Label.GRAIN, Label.GRAIN_STREAM):
        np.testing.assert_array_equal(poses[label], world.T_world_cart)
    np.testing.assert_array_equal(poses[Label.COMBINE], world.T_world_combine)
    np.testing.assert_array_equal(poses[Label.TRACTOR], world.T_world_tractor)
    for label in (Label.SKY, Label.GROUND, Label.CROP, Label.DUST):
        np.testing.assert_array_equal(poses[label], np.eye(4))
    auger = poses[Label.AUGER]
    np.testing.assert_allclose(auger[:3, 3], world.auger_pivot_world_m)
    along = world.boot_world_m - world.auger_pivot_world_m
    np.testing.assert_allclose(auger[:3, 0], along / np.linalg.norm(along), atol=1e-12)
    np.testing.assert_allclose(auger[:3, :3].T @ auger[:3, :3], np.eye(3), atol=1e-12)


# -- the sub-frame mean ----------------------------------------------------------------


def test_subframe_offsets_are_the_midpoints_of_equal_slices() -> None:
    offsets = subframe_offsets(0.02, 8)
    np.testing.assert_allclose(offsets, -0.01 + 0.0025 * (np.arange(8) + 0.5), atol=1e-15)
    np.testing.assert_allclose(offsets, -offsets[::-1], atol=1e-15)
    assert subframe_offsets(0.5, 1).tolist() == [0.0]
    with pytest.raises(ValueError, match="count"):
        subframe_offsets(0.01, 0)
    with pytest.raises(ValueError, match="exposure_s"):
        subframe_offsets(math.inf, 4)


def _subframe_mean(texture: Callable[[np.ndarray], np.ndarray], count: int) -> np.ndarray:
    """Mean of the plane's exact images at the sub-frame offsets of one exposure over
    which it moves BLUR_PX px (image at offset δ: the texture at u + v·δ/e)."""
    u = np.arange(PLANE_W_PX, dtype=np.float64)
    frames = (_image(texture(u + BLUR_PX * d)) for d in subframe_offsets(1.0, count))
    return mean_radiance(frames)[0, :, 0].astype(np.float64)


def test_the_subframe_mean_converges_to_the_box_blur() -> None:
    """The cosine: error at most (v/N)²/24 · max|f''| (midpoint rule). A step edge of
    height 1: a ramp of width v, missed by at most 1/(2N) (half a sub-frame)."""
    u = np.arange(PLANE_W_PX, dtype=np.float64)
    inside = _interior(BLUR_PX)
    expected = _box_blurred_cosine(u, BLUR_PX)[inside]
    curvature = AMPLITUDE * (2.0 * math.pi / PERIOD_PX) ** 2
    edge = PLANE_W_PX / 2 + 0.3

    def step(x: np.ndarray) -> np.ndarray:
        return (x >= edge).astype(np.float64)

    ramp = np.clip((u - edge) / BLUR_PX + 0.5, 0.0, 1.0)
    step_errors = []
    for count in (2, 8, 32):
        error = np.abs(_subframe_mean(_cosine, count)[inside] - expected).max()
        assert error <= curvature * (BLUR_PX / count) ** 2 / 24.0 + 1e-6
        step_error = np.abs(_subframe_mean(step, count) - ramp).max()
        assert step_error <= 0.5 / count + 1e-6
        step_errors.append(step_error)
    assert step_errors[0] > step_errors[1] > step_errors[2]


def test_mean_radiance_keeps_infinity_and_refuses_nan() -> None:
    a = np.zeros((2, 3, 3), dtype=np.float32)
    b = a.copy()
    b[0, 0, 0] = np.inf
    assert np.isinf(mean_radiance([a, b])[0, 0, 0])
    with pytest.raises(ValueError, match="NaN"):
        mean_radiance([a, np.full_like(a, np.nan)])
    with pytest.raises(ValueError, match="shape"):
        mean_radiance([a, np.zeros((3, 3, 3), dtype=np.float32)])
    with pytest.raises(ValueError, match="at least one"):
        mean_radiance([])


def test_infinite_radiance_blurs_to_a_finite_saturating_value() -> None:
    at, start, end = _sliding_plane(_plane_shift_m(BLUR_PX))
    image = _image(_cosine(np.arange(PLANE_W_PX, dtype=np.float64)))
    image[:, 100:110] = np.inf
    out = velocity_blur(image, _plane_depth(), _labels(Label.GROUND), at, start, end, 64)
    assert np.all(np.isfinite(out))
    assert out.max() >= RADIANCE_CEILING / 64
    with pytest.raises(ValueError, match="NaN"):
        velocity_blur(
            np.full_like(image, np.nan), _plane_depth(), _labels(Label.GROUND), at, start, end, 9
        )
    with pytest.raises(ValueError, match="labels"):
        image_motion(_plane_depth(), _labels(Label.GROUND) + 200, at, start, end)


# -- in the capture --------------------------------------------------------------------


@pytest.fixture(scope="module")
def scene_world() -> tuple[CameraSpec, WorldState]:
    s = scenes.load_scenario("default")
    s = dataclasses.replace(s, vibration=VibrationSpec(modes=SCENE_MODES, seed=1))
    spec = dataclasses.replace(sized(s.camera("ipm"), 96, 64), hfov_deg=SCENE_HFOV_DEG)
    return spec, scenes.Timeline(s).world_at(SCENE_T_S)


@pytest.fixture(scope="module")
def raster() -> Rasterizer:
    return Rasterizer()


def _with(spec: CameraSpec, blur: MotionBlurSpec, **exposure: object) -> CameraSpec:
    imaging = dataclasses.replace(
        spec.imaging,
        motion_blur=blur,
        exposure=dataclasses.replace(spec.imaging.exposure, **exposure),  # type: ignore[arg-type]
    )
    return dataclasses.replace(spec, imaging=imaging)


def _linear(spec: CameraSpec) -> CameraSpec:
    """Noise off, linear tone, fixed SCENE_EXPOSURE_S, saturating at FULL_SCALE_RADIANCE:
    the 8-bit image is 255 · radiance / FULL_SCALE_RADIANCE, rounded."""
    noise = spec.imaging.noise
    noise = dataclasses.replace(
        noise,
        enabled=False,
        dark_current_e_s=0.0,
        photons_per_radiance_s=noise.full_well_e
        / (noise.quantum_efficiency * SCENE_EXPOSURE_S * FULL_SCALE_RADIANCE),
    )
    exposure = dataclasses.replace(
        spec.imaging.exposure, mode="fixed", exposure_s=SCENE_EXPOSURE_S, tone="linear"
    )
    imaging = dataclasses.replace(spec.imaging, noise=noise, exposure=exposure)
    return dataclasses.replace(spec, imaging=imaging)


def test_off_is_the_still_instant_byte_for_byte(
    scene_world: tuple[CameraSpec, WorldState], raster: Rasterizer
) -> None:
    """``off`` with other counts set is the default capture, and both are the instant's
    render formed as is."""
    spec, world = scene_world
    plain = StereoCapturer(spec, raster=raster).capture(world, frame_rng(0, 1), ("depth",))
    off = _with(spec, MotionBlurSpec(method="off", subframes=3, taps=2))
    knob = StereoCapturer(off, raster=raster).capture(world, frame_rng(0, 1), ("depth",))
    for name in ("left", "right", "depth_left_m", "depth_right_m"):
        np.testing.assert_array_equal(getattr(knob, name), getattr(plain, name))
    rig = StereoCapturer(spec).rig(world)
    outputs = [["rgb", "depth"], ["rgb", "depth"]]  # as the capture asked
    renders = raster.render_views(world, [rig.left, rig.right], outputs)
    rng = frame_rng(0, 1)
    for name, rendered in zip(("left", "right"), renders, strict=True):
        formed = form_image(rendered["rgb"], spec.imaging, rng)
        np.testing.assert_array_equal(getattr(plain, name), formed.image)


def test_the_two_methods_agree_and_both_blur(
    scene_world: tuple[CameraSpec, WorldState], raster: Rasterizer
) -> None:
    """The auger swinging 3° at 5 Hz and 4 Hz moves this view by about 6 px over 20 ms.
    Both methods change the still image by more than 6 8-bit steps on average (one step
    is FULL_SCALE_RADIANCE / 255 = 0.002 of radiance; measured 7.9 for both), and the
    velocity method is within 4 steps (0.008 of radiance; measured 3.5) of the sub-frames
    and closer to them than half the blur. What remains is mostly what one image cannot
    know: the grain's procedural texture has detail finer than a pixel at 96 × 64, which
    each sub-frame samples afresh and the velocity method can only interpolate, and the
    stream's particles and their shadow, drawn anew for each sub-frame and carried with
    the cart by the velocity method. The ground truth stays the instant's."""
    spec, world = scene_world
    spec = _linear(spec)
    truth = ("depth", "labels", "disparity")
    images = {}
    for method in ("off", "subframes", "velocity"):
        blurred = _with(spec, MotionBlurSpec(method=method, subframes=6, taps=9))  # type: ignore[arg-type]
        cap = StereoCapturer(blurred, raster=raster).capture(world, frame_rng(0, 2), truth)
        images[method] = cap
        assert cap.exposure_s == (SCENE_EXPOSURE_S, SCENE_EXPOSURE_S)
    still = images["off"]
    for method in ("subframes", "velocity"):
        for name in ("depth_left_m", "depth_right_m", "labels_left", "disparity_px"):
            np.testing.assert_array_equal(getattr(images[method], name), getattr(still, name))

    def mean_step(a: str, b: str) -> float:
        return float(
            np.mean(
                [
                    np.abs(
                        getattr(images[a], view).astype(float)
                        - getattr(images[b], view).astype(float)
                    ).mean()
                    for view in ("left", "right")
                ]
            )
        )

    blur_sub, blur_vel, gap = (
        mean_step("subframes", "off"),
        mean_step("velocity", "off"),
        mean_step("velocity", "subframes"),
    )
    assert blur_sub > 6.0
    assert blur_vel > 6.0
    assert gap < 4.0
    assert gap < 0.5 * blur_sub


def test_auto_exposure_is_metered_on_the_still_instant(
    scene_world: tuple[CameraSpec, WorldState], raster: Rasterizer
) -> None:
    """Both methods expose for the time the meter picks on the instant's render (with
    depth and labels, as the velocity method renders it: a colour-only render differs in
    the few pixels where two surfaces lie within one depth-buffer step)."""
    spec, world = scene_world
    spec = _with(spec, MotionBlurSpec(), mode="auto", roi="cart")
    truth = ("depth", "labels")
    still = StereoCapturer(spec, raster=raster).capture(world, frame_rng(0, 3), truth)
    for method in ("subframes", "velocity"):
        blur = MotionBlurSpec(method=method, subframes=2, taps=9)  # type: ignore[arg-type]
        capturer = StereoCapturer(_with(spec, blur), raster=raster)
        cap = capturer.capture(world, frame_rng(0, 3), truth)
        assert cap.exposure_s == still.exposure_s
        assert not np.array_equal(cap.left, still.left)


def test_a_window_forms_the_whole_blurred_captures_pixels(
    scene_world: tuple[CameraSpec, WorldState], raster: Rasterizer
) -> None:
    spec, world = scene_world
    spec = _with(spec, MotionBlurSpec(method="velocity"), mode="auto", roi="cart")
    noise = dataclasses.replace(spec.imaging.noise, shot_noise="hybrid")
    spec = dataclasses.replace(spec, imaging=dataclasses.replace(spec.imaging, noise=noise))
    window = (slice(20, 50), slice(10, 70))
    capturer = StereoCapturer(spec, raster=raster)
    whole = capturer.capture(world, frame_rng(0, 4), ("depth",))
    part = capturer.capture(world, frame_rng(0, 4), ("depth",), window=window)
    assert part.windows == (window, window)
    assert part.exposure_s == whole.exposure_s
    for name in ("left", "right"):
        np.testing.assert_array_equal(getattr(part, name)[window], getattr(whole, name)[window])
    np.testing.assert_array_equal(part.depth_left_m, whole.depth_left_m)
    # Without truth layers the window's render is limited too (and drawn in one pass);
    # these blurs stay inside it.
    whole = StereoCapturer(spec, raster=raster).capture(world, frame_rng(0, 4))
    lean = StereoCapturer(spec, raster=raster)
    part = lean.capture(world, frame_rng(0, 4), window=window)
    assert lean.velocity_rerenders == 0
    for name in ("left", "right"):
        np.testing.assert_array_equal(getattr(part, name)[window], getattr(whole, name)[window])


def test_a_blur_that_reads_past_its_window_is_rendered_whole(
    shaking: scenes.Scenario, raster: Rasterizer, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With no margin around the window, the blur's samples read past it: the view is
    rendered again whole, and the window still gets the whole capture's pixels."""
    import sensors.capture

    monkeypatch.setattr(sensors.capture, "VELOCITY_WINDOW_MARGIN_PX", 0)
    spec = _with(
        sized(shaking.camera("ipm"), 96, 64),
        MotionBlurSpec(method="velocity", taps=64),
        mode="fixed",
        exposure_s=1.0 / 120.0,
    )
    noise = dataclasses.replace(spec.imaging.noise, shot_noise="hybrid")
    spec = dataclasses.replace(spec, imaging=dataclasses.replace(spec.imaging, noise=noise))
    world = scenes.Timeline(shaking).world_at(0.5)
    window = (slice(20, 40), slice(30, 60))
    whole = StereoCapturer(spec, raster=raster).capture(world, frame_rng(0, 6))
    capturer = StereoCapturer(spec, raster=raster)
    part = capturer.capture(world, frame_rng(0, 6), window=window)
    assert capturer.velocity_rerenders == 1
    for name in ("left", "right"):
        np.testing.assert_array_equal(getattr(part, name)[window], getattr(whole, name)[window])


#: The extreme captures: the methods at 1 s exposures, fixed and at the auto clamp, and
#: the time of the frame (the velocity method's exposure reaches before t = 0; sub-frames
#: render there, which the particles' seeding does not allow, so they start later).
EXTREMES = [
    (MotionBlurSpec(method="velocity", taps=64), {"mode": "fixed", "exposure_s": 1.0}, 0.2),
    (
        MotionBlurSpec(method="velocity", taps=64),
        {"mode": "auto", "max_exposure_s": 1.0, "min_exposure_s": 1.0},
        0.2,
    ),
    (MotionBlurSpec(method="subframes", subframes=2), {"mode": "fixed", "exposure_s": 1.0}, 5.0),
]


@pytest.fixture(scope="module")
def shaking() -> scenes.Scenario:
    """The default scenario with every vibration mode at its largest amplitude and
    frequency."""
    modes = (VibrationMode(3.0, 60.0, "vertical"), VibrationMode(3.0, 60.0, "lateral"))
    s = scenes.load_scenario("default")
    return dataclasses.replace(s, vibration=VibrationSpec(modes=modes))


@pytest.mark.parametrize(("blur", "exposure", "t_s"), EXTREMES)
def test_the_longest_exposure_under_the_strongest_vibration_stays_finite(
    shaking: scenes.Scenario,
    raster: Rasterizer,
    blur: MotionBlurSpec,
    exposure: dict[str, object],
    t_s: float,
) -> None:
    """The captures form (a NaN radiance would raise), at 1 s, and depth is finite or NaN
    only where nothing was hit."""
    spec = _with(sized(shaking.camera("ipm"), 96, 64), blur, **exposure)
    world = scenes.Timeline(shaking).world_at(t_s)
    truth = ("depth", "labels", "disparity")
    cap = StereoCapturer(spec, raster=raster).capture(world, frame_rng(0, 5), truth)
    assert cap.exposure_s == (1.0, 1.0)
    assert cap.depth_left_m is not None
    assert cap.labels_left is not None
    assert not np.isinf(cap.depth_left_m).any()
    np.testing.assert_array_equal(np.isnan(cap.depth_left_m), cap.labels_left == int(Label.SKY))


def test_the_velocity_blur_of_the_longest_exposure_is_finite(
    shaking: scenes.Scenario, raster: Rasterizer
) -> None:
    spec = sized(shaking.camera("ipm"), 96, 64)
    world = scenes.Timeline(shaking).world_at(0.2)
    rig = StereoCapturer(spec).rig(world)
    rendered = raster.render(world, rig.left)
    ends = []
    for dt in (-0.5, 0.5):
        moved = world_after(world, dt)
        ends.append(MotionFrame.of(StereoCapturer(spec).rig(moved).left, moved))
    out = velocity_blur(
        rendered["rgb"],
        rendered["depth"],
        rendered["labels"],
        MotionFrame.of(rig.left, world),
        ends[0],
        ends[1],
        64,
    )
    assert out.dtype == np.float32
    assert np.all(np.isfinite(out))
    start_uv, end_uv = image_motion(
        rendered["depth"], rendered["labels"], MotionFrame.of(rig.left, world), *ends
    )
    assert np.hypot(*(end_uv - start_uv).reshape(-1, 2).T).max() > 10.0  # it did move
