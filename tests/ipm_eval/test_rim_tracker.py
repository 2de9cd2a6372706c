"""The rim tracker: the cart's pose found from the IPM's own stereo points.

Synthetic cases put points on the known rim ring of a cart at a known pose (a few degrees
of pitch and roll), with grain heaped above the rim inside, the ground, the auger stream,
Gaussian noise and outliers. The rendered cases are the default scenario's IPM stereo camera
at 1280 × 720 on its own mount, where the long rims run along the baseline and the far one
is found by its edges in the image (:mod:`ipm_eval.perception.rim_edges`), and on a mount
near the boot that sees only the far rim.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ipm_eval.perception.rim_tracker import (
    ACQUIRE_RADIUS_M,
    JUMP_SLACK_M,
    MAX_RELATIVE_SPEED_MPS,
    PRIOR_OVERLAP,
    RimTracker,
    fit_rim,
    pose_difference,
    rim_points,
    rim_top_width_m,
    stereo_depth_noise_per_m,
)
from scenes.specs import CartSpec

#: Noise of the synthetic points, m.
NOISE_M = 0.01


def _pose(x: float, y: float, z: float, yaw_deg: float, pitch_deg=0.0, roll_deg=0.0):
    """(4, 4) Rz(yaw)·Ry(pitch)·Rx(roll) with translation (x, y, z)."""
    a, b, c = (math.radians(v) for v in (yaw_deg, pitch_deg, roll_deg))
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(c), -math.sin(c)], [0, math.sin(c), math.cos(c)]])
    T = np.eye(4)
    T[:3, :3] = Rz @ Ry @ Rx
    T[:3, 3] = (x, y, z)
    return T


#: The true pose: a camera 4.5 m above the near rim looking down at 40° (OpenCV axes: the
#: cart's x along the image's x), the cart pitched 2.5° and rolled −3°.
T_CAM_CART = (
    np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
    @ _pose(0.0, 0.0, 0.0, 0.0, 0.0, -40.0).T
    @ _pose(0.3, 4.0, -2.8, 0.0)
    @ _pose(0.0, 0.0, 0.0, 4.0, 2.5, -3.0)
)


def _cloud(
    cart: CartSpec,
    rng: np.random.Generator,
    sides=("-y", "+y", "-x", "+x"),
    n=6000,
    heap_above_rim_m=0.4,
):
    """Camera-frame points of the cart at :data:`T_CAM_CART`: the wall tops of ``sides``
    (uniform over the ring top, from ``n`` draws over its bounding box), heaped grain (a
    cone reaching ``heap_above_rim_m`` above the rim at the centre), the ground, a stream
    column, noise and outliers."""
    w = rim_top_width_m(cart)
    hx, hy, rim = 0.5 * cart.length_m, 0.5 * cart.width_m, cart.rim_z_m
    p = np.column_stack([rng.uniform(-hx - w, hx + w, 4 * n), rng.uniform(-hy - w, hy + w, 4 * n)])
    ring = ~((np.abs(p[:, 0]) < hx) & (np.abs(p[:, 1]) < hy))
    p = p[ring][:n]
    on = np.zeros(len(p), dtype=bool)
    corner = (np.abs(p[:, 0]) > hx) & (np.abs(p[:, 1]) > hy)
    for s in sides:
        axis, sign = (
            (1, -1) if s == "-y" else (1, 1) if s == "+y" else (0, -1) if s == "-x" else (0, 1)
        )
        half = hy if axis == 1 else hx
        on |= (sign * p[:, axis] > half) & ~corner
    rim_pts = np.column_stack([p[on], np.full(on.sum(), rim)])
    g = np.column_stack([rng.uniform(-hx, hx, 20000), rng.uniform(-hy, hy, 20000)])
    heap = rim + heap_above_rim_m - 0.35 * np.hypot(g[:, 0] / 2.0, g[:, 1])
    grain = np.column_stack([g, np.maximum(heap, 0.5)])
    ground_xy = np.column_stack([rng.uniform(-8, 8, 8000), rng.uniform(-5, 5, 8000)])
    ground = np.column_stack([ground_xy, np.full(8000, -cart.floor_height_m)])
    zs = rng.uniform(rim - 0.2, rim + 2.5, 1500)
    stream = np.column_stack([rng.normal(0.8, 0.1, 1500), rng.normal(0.6, 0.1, 1500), zs])
    cart_pts = np.concatenate([rim_pts, grain, ground, stream])
    cart_pts = cart_pts + rng.normal(0.0, NOISE_M, cart_pts.shape)
    outliers = np.column_stack(
        [rng.uniform(-6, 6, 600), rng.uniform(-4, 4, 600), rng.uniform(-1, 4, 600)]
    )
    cart_pts = np.concatenate([cart_pts, outliers])
    return cart_pts @ T_CAM_CART[:3, :3].T + T_CAM_CART[:3, 3]


def _errors(T_fit: np.ndarray, T_true: np.ndarray = T_CAM_CART) -> tuple[float, float, float]:
    """(translation m, yaw deg, tilt deg) of the fit against the truth, in the true cart
    frame: the origin's displacement, the rotation about z and the angle between the
    two rim planes' normals."""
    D = np.linalg.inv(T_true) @ T_fit
    yaw = math.degrees(math.atan2(D[1, 0], D[0, 0]))
    tilt = math.degrees(math.acos(min(1.0, D[2, 2])))
    return float(np.linalg.norm(D[:3, 3])), abs(yaw), tilt


@pytest.fixture(scope="module")
def cart() -> CartSpec:
    return CartSpec()


@pytest.fixture(scope="module")
def cloud(cart: CartSpec) -> np.ndarray:
    return _cloud(cart, np.random.default_rng(7))


# -- synthetic ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("dx", "dy", "yaw"),
    [
        (1.0, 0.0, 10.0),
        (-1.0, 0.0, -10.0),
        (0.0, 1.0, 10.0),
        (0.0, -1.0, -10.0),
        (1.0, -1.0, 10.0),
        (-1.0, 1.0, -10.0),
    ],
)
def test_acquire_recovers_the_pose_from_a_prior_off_by_1_m_and_10_deg(
    cart: CartSpec, cloud: np.ndarray, dx: float, dy: float, yaw: float
) -> None:
    """From a prior shifted and turned in the cart's rim plane (each sign): the fitted pose
    within 1 cm and 0.1° (the ~1500 points of a long side at 1 cm noise average to ~0.3 mm;
    the bound leaves room for the edge model's uniform ±5 cm spread across the wall top)."""
    prior = T_CAM_CART @ _pose(dx, dy, 0.15, yaw)
    fit = fit_rim(cloud, cart, prior, "acquire")
    assert (fit.ok, fit.reason) == (True, "ok"), fit
    assert fit.T_cam_cart is not None
    moved, yaw_err, tilt = _errors(fit.T_cam_cart)
    assert (moved < 0.01, yaw_err < 0.1, tilt < 0.1) == (True,) * 3, (moved, yaw_err, tilt)
    assert min(fit.side_inliers) > 150
    assert fit.rms_residual_m < 0.035  # ≤ the ±5 cm half-strip spread plus noise


def test_track_recovers_the_pose_from_a_small_offset(cart: CartSpec, cloud: np.ndarray) -> None:
    for offset in (_pose(0.12, -0.1, 0.05, 1.5, 0.5, -0.5), _pose(-0.12, 0.1, -0.05, -1.5)):
        fit = fit_rim(cloud, cart, T_CAM_CART @ offset, "track")
        assert fit.ok, fit
        assert fit.T_cam_cart is not None
        moved, yaw_err, tilt = _errors(fit.T_cam_cart)
        assert (moved < 0.01, yaw_err < 0.1, tilt < 0.1) == (True,) * 3, (moved, yaw_err, tilt)


def test_one_long_side_is_not_a_pose(cart: CartSpec) -> None:
    """The far wall top left out, grain below the rim (heaped to the rim near the unseen
    wall, its edge can stand in for the missing side: a known limit, in the module
    docstring)."""
    points = _cloud(cart, np.random.default_rng(8), sides=("-y", "-x", "+x"), heap_above_rim_m=-0.3)
    fit = fit_rim(points, cart, T_CAM_CART @ _pose(0.3, 0.2, 0.0, 3.0), "acquire")
    assert (fit.ok, fit.reason) == (False, "one_long_side")
    assert fit.side_inliers[1] < 30 < fit.side_inliers[0]


def test_long_sides_without_an_end_do_not_fix_x(cart: CartSpec) -> None:
    """Both long wall tops, no end, grain below the rim (x slides freely along the long
    sides, so grain heaped to the rim could stand in for an end: the same known limit)."""
    points = _cloud(cart, np.random.default_rng(9), sides=("-y", "+y"), heap_above_rim_m=-0.3)
    fit = fit_rim(points, cart, T_CAM_CART @ _pose(0.3, 0.2, 0.0, 3.0), "acquire")
    assert (fit.ok, fit.reason) == (False, "ends_not_seen")


def test_too_few_points_near_the_rim(cart: CartSpec) -> None:
    rng = np.random.default_rng(10)
    only_ground = _cloud(cart, rng)[-9000:-1500]  # the ground and part of the stream
    fit = fit_rim(only_ground[::10], cart, T_CAM_CART, "acquire")
    assert (fit.ok, fit.reason) == (False, "too_few_rim_points")
    assert fit.T_cam_cart is None
    fit = fit_rim(np.empty((0, 3)), cart, T_CAM_CART, "track")
    assert (fit.ok, fit.reason, fit.n_band_points) == (False, "too_few_rim_points", 0)


# -- the tracker ----------------------------------------------------------------------------


def test_tracker_tracks_loses_a_jump_and_reacquires(cart: CartSpec, cloud: np.ndarray) -> None:
    """acquire → track; a pose 0.15 m away 0.01 s later (faster than the vehicles can move
    apart, and within the track's reach, so the fit itself is good) → lost with no pose;
    consistent data again → track from the hint; the same move over 1 s is tracked;
    reset."""
    tracker = RimTracker()
    hint = T_CAM_CART @ _pose(0.8, -0.6, 0.1, -8.0)
    first = tracker.update(cloud, cart, hint, 0.1)
    assert (first.state, first.event) == ("track", "acquired")
    assert first.T_cam_cart is not None
    assert _errors(first.T_cam_cart)[0] < 0.01
    again = tracker.update(cloud, cart, None, 0.1)
    assert (again.state, again.event) == ("track", "tracked")
    jump, dt_s = 0.15, 0.01
    assert jump > MAX_RELATIVE_SPEED_MPS * dt_s + JUMP_SLACK_M
    shifted = cloud + T_CAM_CART[:3, :3] @ np.array([0.0, jump, 0.0])
    lost = tracker.update(shifted, cart, None, dt_s)
    assert (lost.state, lost.event, lost.T_cam_cart) == ("lost", "jump", None)
    assert lost.fit is not None
    assert lost.fit.ok
    back = tracker.update(cloud, cart, hint, 0.1)
    assert (back.state, back.event) == ("track", "acquired")
    assert back.T_cam_cart is not None
    assert _errors(back.T_cam_cart)[0] < 0.01
    # The same move over 1 s is within the limits: tracked.
    slow = tracker.update(shifted, cart, None, 1.0)
    assert (slow.state, slow.event) == ("track", "tracked")
    tracker.reset()
    assert tracker.state == "acquire"
    assert tracker.last_T_cam_cart is None
    none = tracker.update(cloud, cart, None, 0.1)
    assert (none.state, none.event, none.fit, none.T_cam_cart) == (
        "acquire",
        "no_prior",
        None,
        None,
    )


def test_tracker_loses_the_cart_when_the_rim_disappears(cart: CartSpec, cloud: np.ndarray) -> None:
    tracker = RimTracker()
    assert tracker.update(cloud, cart, T_CAM_CART, 0.1).state == "track"
    gone = tracker.update(np.empty((0, 3)), cart, T_CAM_CART, 0.1)
    assert (gone.state, gone.event, gone.T_cam_cart) == ("lost", "fit_failed", None)
    assert gone.fit is not None
    assert gone.fit.reason == "too_few_rim_points"
    still = tracker.update(np.empty((0, 3)), cart, T_CAM_CART, 0.1)
    assert (still.state, still.T_cam_cart) == ("lost", None)
    # Without a hint the last track seeds the re-acquisition.
    back = tracker.update(cloud, cart, None, 0.1)
    assert (back.state, back.event) == ("track", "acquired")


# -- points ---------------------------------------------------------------------------------


def test_rim_points_back_project_and_a_window_is_a_subset() -> None:
    from sensors.stereo import StereoCamera

    rig = StereoCamera.from_hfov(64, 48, np.eye(4))
    rng = np.random.default_rng(3)
    d = rng.uniform(2.0, 40.0, (48, 64)).astype(np.float32)
    d[5, 7] = np.nan
    d[6, 8] = -1.0
    p = rim_points(d, rig, stride=1)
    assert len(p) == 48 * 64 - 2
    v, u = np.nonzero(np.isfinite(d) & (d > 0))
    Z = rig.focal_px * rig.baseline_m / d[v, u].astype(np.float64)
    np.testing.assert_allclose(p[:, 2], Z, rtol=1e-12)
    np.testing.assert_allclose(p[:, 0], (u - rig.left.cx) * Z / rig.left.fx, rtol=1e-12)
    np.testing.assert_allclose(p[:, 1], (v - rig.left.cy) * Z / rig.left.fy, rtol=1e-12)
    raw = np.round(np.nan_to_num(d, nan=-1.0) * 16).astype(np.int16)
    np.testing.assert_allclose(
        rim_points(raw, rig, stride=1, scale=1 / 16)[:, 2],
        rig.focal_px * rig.baseline_m / (raw[v, u] / 16.0),
        rtol=1e-12,
    )
    full = rim_points(d, rig, stride=3)
    window = rim_points(d[10:40, 20:50], rig, window_origin_px=(10, 20), stride=3)
    full_set = {tuple(r) for r in np.round(full, 12)}
    assert len(window) > 0
    assert all(tuple(r) in full_set for r in np.round(window, 12))
    keep = np.zeros(d.shape, dtype=bool)
    keep[0, 0] = True
    assert rim_points(d, rig, stride=1, keep=keep).shape == (1, 3)
    assert len(rim_points(d, rig, stride=1, first_column=60)) == 48 * 4


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda c: fit_rim(np.zeros((5, 2)), c, T_CAM_CART, "acquire"), "points_cam must be"),
        (lambda c: fit_rim(np.zeros((5, 3)), c, np.eye(3), "acquire"), "T_cam_cart_prior must"),
        (lambda c: fit_rim(np.zeros((5, 3)), c, np.full((4, 4), np.nan), "track"), "finite"),
        (
            lambda c: fit_rim(np.zeros((5, 3)), c, T_CAM_CART, "search"),  # type: ignore[arg-type]
            "search must be",
        ),
        (lambda c: RimTracker().update(np.zeros((5, 3)), c, np.eye(4), math.inf), "dt_s must"),
        (lambda c: RimTracker().update(np.zeros(3), c, None, 0.1), "points_cam must be"),
        (lambda c: RimTracker().update(np.zeros((1, 3)), c, np.eye(2), 0.1), "hint_T_cam_cart"),
        (
            lambda c: rim_points(np.zeros(4), None, stride=1),  # type: ignore[arg-type]
            "disp_px must be a 2-D",
        ),
    ],
)
def test_bad_input_is_one_clear_error(cart: CartSpec, call, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call(cart)


def test_pose_difference_is_translation_and_yaw() -> None:
    moved, yaw = pose_difference(T_CAM_CART, T_CAM_CART @ _pose(0.3, 0.4, 0.0, -7.0))
    assert moved == pytest.approx(0.5, abs=1e-12)
    assert yaw == pytest.approx(7.0, abs=1e-9)


# -- on the renderer ------------------------------------------------------------------------

#: The boot-side mount: near the boot, tilted toward the far rim (the near rim below the
#: view, as seed Fig. 3.37 describes), along the tube and pitch.
BOOT_ALONG_TUBE = 0.9
BOOT_PITCH_DEG = 45.0


def _rendered(t_s: float, mount=None):
    """(cart, rig, camera-frame rim points, grey left image, true T_cam_cart) of the
    default scenario at ``t_s`` on its own IPM mount (or ``mount``)."""
    import scenes
    from ipm_eval.perception.disparity import MIN_TEXTURE_GREY, as_grey, blind_columns, textured
    from ipm_eval.perception.stereo_ipm import StereoIPM
    from tests.ipm_eval.test_stereo_ipm import _formed

    scenario = scenes.load_scenario("default")
    spec = scenario.camera("ipm")
    if mount is not None:
        spec = dataclasses.replace(spec, mount=mount)
    world, rig, left, right = _formed(scenario.world_at(t_s), spec)
    config = StereoIPM().config
    grey_left, grey_right = as_grey(left, "left"), as_grey(right, "right")
    raw = config.matcher().compute(grey_left, grey_right)
    keep = textured(grey_left, MIN_TEXTURE_GREY)
    points = rim_points(raw, rig, scale=1 / 16, first_column=blind_columns(config), keep=keep)
    truth = np.linalg.inv(rig.left.T_world_cam) @ world.T_world_cart
    return world.cart, rig, points, grey_left, truth


@pytest.fixture(scope="module")
def rendered():
    """The default unload at 120 s (a pile under the stream), on the default mount: the
    long rims run along the baseline."""
    return _rendered(120.0)


def test_rendered_rim_meets_the_pose_target_from_a_far_hint(rendered) -> None:
    """Both long rims and the front end in view on the default mount: the points alone
    cannot see the far rim (``one_long_side``); with the image's edges, from a hint 1 m
    and 10° off (in the cart's plane, with 10 cm of height error), translation within 2 cm
    and yaw within 0.5° (the issue's target; measured 0.4 cm and 0.02°), and tracking from
    there holds it."""
    cart, rig, points, grey, truth = rendered
    noise = stereo_depth_noise_per_m(rig)
    alone = fit_rim(points, cart, truth, "track", noise)
    assert (alone.ok, alone.reason) == (False, "one_long_side")
    for hint_offset in (_pose(1.0, 0.0, 0.1, 10.0), _pose(0.0, -1.0, -0.1, -10.0)):
        assert max(abs(hint_offset[0, 3]), abs(hint_offset[1, 3])) <= ACQUIRE_RADIUS_M
        fit = fit_rim(points, cart, truth @ hint_offset, "acquire", noise, grey, rig)
        assert fit.ok, fit
        assert fit.T_cam_cart is not None
        moved, yaw_err, tilt = _errors(fit.T_cam_cart, truth)
        assert (moved < 0.02, yaw_err < 0.5, tilt < 0.5) == (True,) * 3, (moved, yaw_err, tilt)
        assert fit.side_inliers[1] < 30  # the far rim: seen by its edges alone
        assert fit.edge_side_inliers[1] >= 20
        tracked = fit_rim(points, cart, fit.T_cam_cart, "track", noise, grey, rig)
        assert tracked.ok
        assert tracked.T_cam_cart is not None
        moved, yaw_err, _ = _errors(tracked.T_cam_cart, truth)
        assert (moved < 0.02, yaw_err < 0.5) == (True, True), (moved, yaw_err)
    tracker = RimTracker(noise)
    first = tracker.update(points, cart, truth @ _pose(1.0, 0.0, 0.1, 10.0), 0.2, grey, rig)
    assert (first.state, first.event) == ("track", "acquired")
    again = tracker.update(points, cart, None, 0.2, grey, rig)
    assert (again.state, again.event) == ("track", "tracked")


def test_boot_side_mount_sees_one_long_rim_and_reports_no_pose() -> None:
    """Near the boot only the far rim is in view: never an ``ok`` pose, from any hint."""
    import scenes

    spec = scenes.load_scenario("default").camera("ipm")
    mount = dataclasses.replace(spec.mount, along_tube=BOOT_ALONG_TUBE, pitch_deg=BOOT_PITCH_DEG)
    cart, rig, points, grey, truth = _rendered(0.0, mount)
    noise = stereo_depth_noise_per_m(rig)
    for hint_offset in (
        _pose(0.0, 0.0, 0.0, 0.0),
        _pose(1.0, 0.0, 0.1, 10.0),
        _pose(-0.7, 0.7, -0.1, -10.0),
    ):
        fit = fit_rim(points, cart, truth @ hint_offset, "acquire", noise, grey, rig)
        assert not fit.ok, fit
        assert fit.reason in ("one_long_side", "long_sides_not_seen", "ends_not_seen")


def test_image_and_rig_come_together(cart: CartSpec, cloud: np.ndarray) -> None:
    with pytest.raises(ValueError, match="left_grey and stereo must be given together"):
        fit_rim(cloud, cart, T_CAM_CART, "track", 0.0, np.zeros((4, 4), np.uint8), None)


def test_a_lost_frame_searches_from_the_hint_only_when_it_is_elsewhere(
    cart: CartSpec, cloud: np.ndarray, monkeypatch: pytest.MonkeyPatch
) -> None:
    """In ``lost`` the last track is searched from; the hint too only when it lies beyond
    PRIOR_OVERLAP of the search's range from it (one search then covers both)."""
    import ipm_eval.perception.rim_tracker as rim_tracker

    priors: list[np.ndarray] = []
    fit = rim_tracker.fit_rim

    def counting(points, cart_, prior, search, *args):  # type: ignore[no-untyped-def]
        priors.append(prior)
        return fit(points, cart_, prior, search, *args)

    near = T_CAM_CART @ _pose(0.5 * PRIOR_OVERLAP * ACQUIRE_RADIUS_M, 0.0, 0.0, 1.0)
    far = T_CAM_CART @ _pose(1.01 * PRIOR_OVERLAP * ACQUIRE_RADIUS_M, 0.0, 0.0, 1.0)
    for hint, searches in ((near, 1), (far, 2)):
        tracker = RimTracker()
        assert tracker.update(cloud, cart, T_CAM_CART, 0.1).state == "track"
        assert tracker.update(np.empty((0, 3)), cart, hint, 0.1).state == "lost"
        monkeypatch.setattr(rim_tracker, "fit_rim", counting)
        priors.clear()
        back = tracker.update(cloud, cart, hint, 0.1)
        monkeypatch.setattr(rim_tracker, "fit_rim", fit)
        assert (back.state, back.event) == ("track", "acquired")
        assert len(priors) == searches
        assert np.array_equal(priors[-1], hint) == (searches == 2)
