"""Stereo capture pieces: sunlight on the lens, the cart's metering region, per-frame
random streams, and a capture run twice."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import scenes
from render.lights import light_rig
from sensors.camera import PinholeCamera
from sensors.capture import StereoCapturer, cart_roi_mask, frame_rng, sized, sun_on_lens
from sensors.imaging import radiance_needed


def _pose_looking(direction: np.ndarray, position: np.ndarray) -> np.ndarray:
    """(4, 4) camera pose (OpenCV axes) whose optical axis points along ``direction``."""
    z = direction / np.linalg.norm(direction)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = position
    return T


def test_sun_on_lens_is_the_sun_times_the_cosine_to_the_axis() -> None:
    world = scenes.load_scenario("default").world_at(0.0)
    rig = light_rig(world)
    sun = np.asarray(rig.sun_rgb)
    to_sun = np.asarray(rig.sun_direction_world)
    assert sun.max() > 0.0
    facing = sun_on_lens(rig, _pose_looking(to_sun, np.zeros(3)))
    np.testing.assert_allclose(facing, sun, rtol=1e-12)
    assert np.all(sun_on_lens(rig, _pose_looking(-to_sun, np.zeros(3))) == 0.0)
    tilted = np.cross(to_sun, [0.0, 0.0, 1.0])
    tilted = to_sun + tilted / np.linalg.norm(tilted)  # 45° off the sun
    np.testing.assert_allclose(
        sun_on_lens(rig, _pose_looking(tilted, np.zeros(3))), sun * np.sqrt(0.5), rtol=1e-9
    )
    night = dataclasses.replace(world, lighting=scenes.scenario.section_preset("lighting", "night"))
    assert np.all(sun_on_lens(light_rig(night), _pose_looking(to_sun, np.zeros(3))) == 0.0)


def test_cart_region_from_straight_above_is_the_rim_rectangle() -> None:
    """A camera 10 m above the cart centre looking down: the region is the rim rectangle's
    projection (the floor's footprint lies inside it), and nothing behind the camera."""
    world = scenes.load_scenario("default").world_at(0.0)
    cart = world.cart
    centre = world.T_world_cart[:3, 3] + np.array([0.0, 0.0, cart.rim_z_m + 10.0])
    cam = PinholeCamera.from_hfov(640, 480, 90.0, _pose_looking(np.array([0, 0, -1.0]), centre))
    mask = cart_roi_mask(world, cam)
    assert mask is not None
    f = cam.fx
    expected = (f * cart.length_m / 10.0) * (f * cart.width_m / 10.0)
    assert mask.sum() == pytest.approx(expected, rel=0.03)
    assert mask[240, 320]
    behind = PinholeCamera.from_hfov(640, 480, 90.0, _pose_looking(np.array([0, 0, 1.0]), centre))
    assert cart_roi_mask(world, behind) is None


def test_frame_streams_depend_on_seed_and_frame_only() -> None:
    a = frame_rng(3, 7).random(4)
    assert np.array_equal(a, frame_rng(3, 7).random(4))
    assert not np.array_equal(a, frame_rng(3, 8).random(4))
    assert not np.array_equal(a, frame_rng(4, 7).random(4))
    with pytest.raises(ValueError, match="seed and frame"):
        frame_rng(-1, 0)


def test_capture_is_deterministic_and_renders_only_what_is_asked() -> None:
    s = scenes.load_scenario("default")
    spec = sized(s.camera("ipm"), 160, 90)
    world = s.world_at(60.0)
    plain = StereoCapturer(spec).capture(world, frame_rng(0, 0))
    assert plain.left.shape == (90, 160, 3)
    assert plain.depth_left_m is None
    assert plain.labels_left is None
    assert plain.disparity_px is None
    again = StereoCapturer(spec).capture(world, frame_rng(0, 0), truth=("disparity", "labels"))
    assert np.array_equal(plain.left, again.left), "run 2 differs from run 1"
    assert np.array_equal(plain.right, again.right), "run 2 differs from run 1"
    assert again.disparity_px is not None
    assert again.labels_left is not None
    with pytest.raises(ValueError, match="truth"):
        StereoCapturer(spec).capture(world, frame_rng(0, 0), truth=("normals",))
    with pytest.raises(ValueError, match="baseline"):
        StereoCapturer(s.camera("chase"))


@pytest.mark.parametrize("roi", ["full", "cart"])
def test_a_window_capture_forms_the_whole_captures_pixels(roi: str) -> None:
    """Scenario A's IPM pair at 320 × 180 with the IPM's window: both images equal the
    whole capture's inside it, at the same exposures, and are 0 outside; with the cart
    meter only the window and the meter's region are rendered (the truth layers say so),
    with the full-frame meter everything is."""
    from ipm_eval.perception.stereo_ipm import StereoIPM

    s = scenes.load_scenario("scenario_a")
    spec = sized(s.camera(s.perception.camera), 320, 180)
    exposure = dataclasses.replace(spec.imaging.exposure, roi=roi)
    spec = dataclasses.replace(spec, imaging=dataclasses.replace(spec.imaging, exposure=exposure))
    world = s.world_at(30.0)
    capturer = StereoCapturer(spec)
    window = StereoIPM().window(capturer.rig(world), world.T_world_cart, s.cart)
    assert window is not None
    truth = ("depth", "labels", "disparity")
    whole = capturer.capture(world, frame_rng(0, 4), truth)
    part = capturer.capture(world, frame_rng(0, 4), truth, window=window)
    assert whole.windows == (None, None)
    assert part.windows == (window, window)
    assert part.exposure_s == whole.exposure_s
    outside = np.ones(capturer.shape, bool)
    outside[window] = False
    for name in ("left", "right"):
        np.testing.assert_array_equal(getattr(part, name)[window], getattr(whole, name)[window])
        assert not getattr(part, name)[outside].any()
    assert part.depth_left_m is not None
    assert whole.depth_left_m is not None
    np.testing.assert_array_equal(part.depth_left_m[window], whole.depth_left_m[window])
    rendered = np.isfinite(part.depth_left_m) | (part.labels_left != 0)
    if roi == "full":  # the meter reads every pixel: all were rendered
        np.testing.assert_array_equal(part.depth_left_m, whole.depth_left_m)
    else:
        roi_mask = cart_roi_mask(world, capturer.rig(world).left)
        drawn = radiance_needed(spec.imaging, capturer.shape, window, roi_mask, raining=False)
        assert drawn is not None
        beyond = np.ones(capturer.shape, bool)
        beyond[drawn] = False
        assert beyond.mean() > 0.1
        assert not rendered[beyond].any(), "rendered beyond the window and the meter's box"
        np.testing.assert_array_equal(part.depth_left_m[drawn], whole.depth_left_m[drawn])
    with pytest.raises(ValueError, match="window"):
        capturer.capture(world, frame_rng(0, 4), window=(slice(0, 200), slice(0, 10)))
