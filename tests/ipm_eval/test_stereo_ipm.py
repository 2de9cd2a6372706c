"""The reference stereo IPM against the true heightmap on the renderer, and at the extremes.

The renderer cases are the default scenario's IPM stereo camera (on the auger, 1280 × 720,
130° HFOV, 0.20 m baseline, day lighting), images formed with the camera's imaging chain
(shot and read noise): the Parker 1348 filled level to 0.9 m (auger off), and the default
unload at 120 s (a pile on the bare floor under the pouring stream).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ipm_eval.metrics.errors import heightmap_errors
from ipm_eval.perception.disparity import (
    SGBMConfig,
    disparity_from_raw,
    disparity_px,
    sgbm_window,
)
from ipm_eval.perception.ipm_output import HEIGHT_STEP_M, IPMOutput
from ipm_eval.perception.stereo_ipm import StereoIPM, StereoIPMResult
from scenes.heightmap import IPM_GRID_SHAPE

#: The issue's targets: MAE over seen cells, m, and coverage of the cart's cells.
MAE_TARGET_M = 0.05
COVERAGE_TARGET = 0.60


# -- without the renderer -------------------------------------------------------------------


def test_sgbm_recovers_a_known_shift_of_a_random_texture() -> None:
    """A random texture and its copy shifted by 21 px: the disparity is 21 px wherever it
    is valid (to SGBM's 1/16 px), and nothing is valid in the leftmost 64 columns."""
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (120, 400), dtype=np.uint8)
    left = texture[:, :-21]  # left pixel u sees what right pixel u − 21 sees
    right = texture[:, 21:]
    config = SGBMConfig()
    d = disparity_px(np.ascontiguousarray(left), np.ascontiguousarray(right), config)
    assert np.isnan(d[:, : config.num_disparities]).all()
    valid = np.isfinite(d)
    assert valid[:, config.num_disparities + 5 : -5].mean() > 0.95
    err = np.abs(d[valid] - 21.0)
    assert np.median(err) <= 1.0 / 16.0  # SGBM's output step
    assert np.mean(err <= 0.25) > 0.99  # its parabola sub-pixel fit on an integer shift


def test_sgbm_on_the_opening_window_matches_the_whole_image() -> None:
    """The window holds the mask's box, its pad, and the search range to its left: a known
    shift is recovered inside the mask from the window alone."""
    rng = np.random.default_rng(1)
    texture = rng.integers(0, 256, (240, 660), dtype=np.uint8)
    left = np.ascontiguousarray(texture[:, :-21])
    right = np.ascontiguousarray(texture[:, 21:])
    config = SGBMConfig()
    mask = np.zeros(left.shape, dtype=bool)
    mask[100:150, 300:420] = True
    window = sgbm_window(mask, config, pad_rows_px=16, pad_columns_px=8)
    assert window == (slice(84, 166), slice(300 - 8 - config.num_disparities, 428))
    raw = config.matcher().compute(left[window], right[window])
    d = disparity_from_raw(raw, config)
    err = np.abs(d[mask[window]] - 21.0)
    assert np.mean(err <= 0.25) > 0.99
    near_edge = np.zeros_like(mask)
    near_edge[10:20, 5:30] = True  # clipped to the image: the same blind strip as before
    assert sgbm_window(near_edge, config, 16, 16) == (slice(0, 36), slice(0, 46))
    assert sgbm_window(np.zeros_like(mask), config) is None


def test_cell_statistic_ignores_a_stream_above_the_surface() -> None:
    """A flat surface at 1.00 m with ±3 cm noise under a stream that makes up 70 % of the
    points of the cells it falls through (1.1–3.0 m): every cell reads the surface within
    half an output step (the band keeps the stream's lowest 0.2 m: +0.7 cm expected)."""
    from scenes.specs import CartSpec

    cart = CartSpec()
    rng = np.random.default_rng(1)
    n = 200000
    surface = np.column_stack(
        [
            rng.uniform(-0.5 * cart.length_m, 0.5 * cart.length_m, n),
            rng.uniform(-0.5 * cart.width_m, 0.5 * cart.width_m, n),
            1.0 + rng.uniform(-0.03, 0.03, n),
        ]
    )
    # Stream: a 0.5 m wide column at x ∈ [0, 0.5], y ∈ [0, 0.5]; 70 % of those cells' points.
    in_column = (surface[:, 0] >= 0) & (surface[:, 0] < 0.5) & (surface[:, 1] >= 0)
    in_column &= surface[:, 1] < 0.5
    m = int(in_column.sum() * 7 / 3)
    stream = np.column_stack(
        [rng.uniform(0.0, 0.5, m), rng.uniform(0.0, 0.5, m), rng.uniform(1.1, 3.0, m)]
    )
    hm = StereoIPM().cell_heights(np.concatenate([surface, stream]), cart)
    assert hm.valid.all()
    assert np.nanmax(np.abs(hm.z - 1.0)) < 0.5 * 0.05
    quiet = np.ones(hm.shape, dtype=bool)
    quiet[15:19, 9:12] = False  # the cells the stream falls through, and their neighbours
    assert np.nanmax(np.abs(hm.z[quiet] - 1.0)) < 0.01


# -- on the renderer -------------------------------------------------------------------------


def _frame(scenario, t_s: float):
    """(world, stereo rig, left image, right image) of ``scenario`` at ``t_s``."""
    world = scenario.world_at(t_s)
    spec = scenario.camera("ipm")
    assert (spec.width_px, spec.height_px, spec.baseline_m) == (1280, 720, 0.20)
    assert scenario.lighting.kind == "day"
    return _formed(world, spec)


def _formed(world, spec):
    """(world, stereo rig, left image, right image) of camera ``spec`` in ``world``."""
    from render import Rasterizer, build_scene
    from sensors.imaging import form_image
    from sensors.stereo import StereoCamera

    rig = StereoCamera.from_spec(spec, world)
    scene = build_scene(world, [rig.left, rig.right])
    raster = Rasterizer()
    rng = np.random.default_rng(0)
    images = [
        form_image(raster.render(world, cam, ("rgb",), scene=scene)["rgb"], spec.imaging, rng)
        for cam in (rig.left, rig.right)
    ]
    return world, rig, images[0].image, images[1].image


@pytest.fixture(scope="module")
def half_full(tmp_path_factory: pytest.TempPathFactory):
    """The half-full cart (level 0.9 m), auger off."""
    import scenes

    path = Path(tmp_path_factory.mktemp("stereo_ipm")) / "scenario.yaml"
    path.write_text(
        "extends: default\nduration_s: 10.0\nunload: {start_s: 100.0}\n"
        "initial_fill: {kind: level, level_m: 0.9}\n"
    )
    return _frame(scenes.load_scenario(path), 0.0)


@pytest.fixture(scope="module")
def unloading():
    """The default unload at 120 s: the stream pours onto a pile on the bare floor."""
    import scenes

    frame = _frame(scenes.load_scenario("default"), 120.0)
    assert frame[0].flow_m3s > 0.0
    return frame


def _truth(world) -> np.ndarray:
    """The true heightmap as the IPM would send it: (32, 18) m, rim-relative, 5 cm steps."""
    return IPMOutput.from_heightmap(world.grain, world.cart, "active", 0.0).heights_m


def _process(ipm: StereoIPM, world, rig, left, right, T_world_cart=None) -> IPMOutput:
    T = world.T_world_cart if T_world_cart is None else T_world_cart
    return ipm.process(left, right, rig, T, world.cart, 1.5)


def _analyse(ipm: StereoIPM, world, rig, left, right, T_world_cart=None) -> StereoIPMResult:
    T = world.T_world_cart if T_world_cart is None else T_world_cart
    return ipm.analyse(left, right, rig, T, world.cart, 1.5)


def _assert_no_stray_nan(out: IPMOutput) -> None:
    assert out.heights_m.shape == IPM_GRID_SHAPE
    assert np.array_equal(out.mask, np.isfinite(out.heights_m))
    assert not np.any(np.isinf(out.heights_m))


def test_half_full_cart_meets_the_mae_and_coverage_targets(half_full) -> None:
    world, rig, left, right = half_full
    out = _process(StereoIPM(), world, rig, left, right)
    assert out.status == "active"
    assert out.timestamp_s == 1.5
    _assert_no_stray_nan(out)
    err = heightmap_errors(out.heights_m, _truth(world))
    assert err.n_truth_cells == 32 * 18
    assert err.mae_m <= MAE_TARGET_M, f"MAE {err.mae_m * 100:.2f} cm"
    assert err.coverage >= COVERAGE_TARGET, f"coverage {err.coverage:.3f}"
    # Strong form of the same: the surface is flat at 0.9 m, the median cell exact.
    assert np.median(np.abs(out.heights_m[out.mask] - (0.9 - world.cart.rim_z_m))) < 1e-6
    assert err.share_over_15cm <= 0.05


def test_unloading_frame_meets_the_mae_target(unloading) -> None:
    """With the stream pouring: MAE within the target over the seen cells; the grain stream
    (above the pile) does not lift them. Coverage here is what a texture-based matcher can
    give — the bare painted floor behind the pile has no texture and the back of the cart
    is outside the image — measured 0.557 (not the half-full case's 60 % target)."""
    world, rig, left, right = unloading
    res = _analyse(StereoIPM(), world, rig, left, right)
    assert res.reason == "ok"
    _assert_no_stray_nan(res.output)
    err = heightmap_errors(res.output.heights_m, _truth(world))
    assert err.mae_m <= MAE_TARGET_M, f"MAE {err.mae_m * 100:.2f} cm"
    assert err.coverage >= 0.5, f"coverage {err.coverage:.3f}"
    assert err.share_over_15cm <= 0.05


def _hidden_behind_near_wall(world, rig, truth_m: np.ndarray) -> np.ndarray:
    """(32, 18) bool: the cells whose whole footprint on the true surface (raised by half
    an output step) is out of sight of a camera of the rig, the line of sight passing
    under the near wall's inner top edge (y = −W/2, z = rim) that the camera looks over."""
    cart = world.cart
    y_wall, rim = -0.5 * cart.width_m, cart.rim_z_m
    y_far_edge = y_wall + cart.width_m / IPM_GRID_SHAPE[1] * np.arange(1, IPM_GRID_SHAPE[1] + 1)
    surface_z = truth_m + rim + 0.5 * HEIGHT_STEP_M
    T_cart_world = np.linalg.inv(world.T_world_cart)
    hidden = np.zeros(IPM_GRID_SHAPE, dtype=bool)
    for cam in (rig.left, rig.right):
        _, cy, cz = (T_cart_world @ cam.T_world_cam)[:3, 3]
        assert cy < y_wall, cy  # outside the near wall
        assert cz > rim, cz  # above the rim
        # Where the line of sight through the edge meets the height surface_z.
        y_shadow = cy + (cz - surface_z) / (cz - rim) * (y_wall - cy)
        hidden |= y_far_edge[None, :] <= y_shadow
    return hidden


def test_hidden_strip_behind_the_near_wall_is_unseen_not_guessed(half_full) -> None:
    """The camera looks over the near wall (y = −W/2): the cells wholly in the wall's
    shadow, from the rig and wall geometry, are NaN (a point matched on the wall's outside
    is not read as grain below the surface), while next to the shadow the IPM sees and
    reads the surface."""
    world, rig, left, right = half_full
    out = _process(StereoIPM(), world, rig, left, right)
    truth = _truth(world)
    hidden = _hidden_behind_near_wall(world, rig, truth)
    # Level 0.9 m seen from 3.2 m: the shadow ends 0.48 m in, two whole columns.
    assert hidden.sum() >= 2 * IPM_GRID_SHAPE[0], hidden.sum(axis=0)
    assert not out.mask[hidden].any(), np.argwhere(out.mask & hidden).tolist()
    # The two columns beyond the shadow are seen in most rows, at the true level.
    j_next = int(np.flatnonzero(hidden.any(axis=0)).max()) + 1
    beside = np.zeros(IPM_GRID_SHAPE, dtype=bool)
    beside[:, j_next : j_next + 2] = True
    assert out.mask[beside].mean() >= 0.6, out.mask[beside].sum(axis=0)
    seen = beside & out.mask
    assert np.abs(out.heights_m[seen] - truth[seen]).max() <= HEIGHT_STEP_M + 1e-6


def test_extraction_is_deterministic(half_full) -> None:
    world, rig, left, right = half_full
    a = _process(StereoIPM(), world, rig, left, right)
    b = _process(StereoIPM(), world, rig, left, right)
    assert np.array_equal(a.heights_m, b.heights_m, equal_nan=True), "run 2 differs from run 1"


def test_all_black_images_are_not_ready(half_full) -> None:
    world, rig, left, _ = half_full
    black = np.zeros_like(left)
    res = _analyse(StereoIPM(), world, rig, black, black)
    out = res.output
    assert res.reason == "dark"
    assert out.status == "not_ready"
    _assert_no_stray_nan(out)
    assert not out.mask.any()


def test_saturated_images_are_not_ready(half_full) -> None:
    world, rig, left, _ = half_full
    white = np.full_like(left, 255)
    res = _analyse(StereoIPM(), world, rig, white, white)
    out = res.output
    assert res.reason == "saturated"
    assert out.status == "not_ready"
    _assert_no_stray_nan(out)


def test_textureless_pair_is_not_ready(half_full) -> None:
    world, rig, left, _ = half_full
    grey = np.full_like(left, 128)
    res = _analyse(StereoIPM(), world, rig, grey, grey)
    out = res.output
    assert res.reason == "few_valid_disparities"
    assert res.valid_share == 0.0
    assert out.status == "not_ready"
    _assert_no_stray_nan(out)
    assert not out.mask.any()


def test_all_invalid_disparity_is_not_ready(half_full) -> None:
    """The right image is the left one shifted 400 px (far beyond numDisparities = 64):
    no pixel can match within the search range."""
    world, rig, left, _ = half_full
    shifted = np.zeros_like(left)
    shifted[:, :-400] = left[:, 400:]
    ipm = StereoIPM()
    res = _analyse(ipm, world, rig, left, shifted)
    out = res.output
    assert res.reason == "few_valid_disparities"
    assert res.valid_share < 0.25 * ipm.min_valid_share  # measured 0.036: stray matches
    assert out.status == "not_ready"
    _assert_no_stray_nan(out)
    # And a pair where SGBM gives nothing at all: a zero-contrast right image.
    d = disparity_px(left[..., 1].copy(), np.zeros_like(left[..., 1]), ipm.config)
    assert np.isnan(d[:, : ipm.config.num_disparities]).all()


def test_cart_out_of_view_is_not_ready(half_full) -> None:
    world, rig, left, right = half_full
    T = world.T_world_cart.copy()
    T[0, 3] += 100.0
    res = _analyse(StereoIPM(), world, rig, left, right, T_world_cart=T)
    out = res.output
    assert res.reason == "out_of_view"
    assert out.status == "not_ready"
    _assert_no_stray_nan(out)
    assert not out.mask.any()


def test_the_ipm_reads_only_its_window(unloading) -> None:
    """With every pixel outside ``StereoIPM.window`` replaced by noise the message is the
    same bytes (the stream-lit unloading frame, and with a pose error, which moves the
    window); out of view the window is None."""
    world, rig, left, right = unloading
    ipm = StereoIPM()
    err = np.eye(4)
    err[:3, 3] = (0.3, -0.2, 0.1)
    rng = np.random.default_rng(3)
    for pose_error in (None, err):
        args = (rig, world.T_world_cart, world.cart, 1.5, pose_error)
        window = ipm.window(rig, world.T_world_cart, world.cart, pose_error)
        assert window is not None
        noisy = []
        for image in (left, right):
            other = rng.integers(0, 256, image.shape, dtype=np.uint8)
            other[window] = image[window]
            noisy.append(other)
        a, b = ipm.analyse(left, right, *args), ipm.analyse(*noisy, *args)
        assert a.output.status == "active"
        np.testing.assert_array_equal(a.output.heights_m, b.output.heights_m)
        assert (a.valid_share, a.n_points) == (b.valid_share, b.n_points)
    T = world.T_world_cart.copy()
    T[0, 3] += 100.0
    assert ipm.window(rig, T, world.cart) is None


def test_pose_error_shifts_the_heights(half_full) -> None:
    """A 20 cm vertical error in the believed cart pose reads the surface 20 cm low."""
    world, rig, left, right = half_full
    ipm = StereoIPM()
    base = _process(ipm, world, rig, left, right)
    err = np.eye(4)
    err[2, 3] = 0.2
    out = ipm.process(left, right, rig, world.T_world_cart, world.cart, 1.5, pose_error=err)
    both = base.mask & out.mask
    assert both.sum() > 0.5 * base.mask.sum()
    assert np.median(out.heights_m[both] - base.heights_m[both]) == pytest.approx(-0.2, abs=1e-6)


def test_arguments_are_checked(half_full) -> None:
    world, rig, left, right = half_full
    with pytest.raises(ValueError, match="num_disparities"):
        SGBMConfig(num_disparities=40)
    with pytest.raises(ValueError, match="block_size"):
        SGBMConfig(block_size=4)
    with pytest.raises(ValueError, match="mode"):
        SGBMConfig(mode="BM")
    with pytest.raises(ValueError, match="min_points_per_cell"):
        StereoIPM(min_points_per_cell=0)
    with pytest.raises(ValueError, match="left_u8"):
        StereoIPM().process(left.astype(np.float32), right, rig, world.T_world_cart, world.cart, 0)
    with pytest.raises(ValueError, match="left_u8 and right_u8"):
        StereoIPM().process(left[:10], right, rig, world.T_world_cart, world.cart, 0)
    with pytest.raises(ValueError, match="T_world_cart"):
        StereoIPM().process(left, right, rig, np.eye(3), world.cart, 0)


# -- the compiled steps against plain numpy ---------------------------------------------------


def test_opening_polygon_matches_the_per_pixel_rays_up_to_its_outline(unloading) -> None:
    """The filled projection of the rim rectangle and the per-pixel ray test agree except
    on pixels within two pixels of the outline (the rasterised polygon's corners)."""
    from ipm_eval.perception.stereo_ipm import _opening_by_rays

    world, rig, _, _ = unloading
    T = np.linalg.inv(world.T_world_cart) @ rig.left.T_world_cam
    fast = StereoIPM.opening_mask(rig, T, world.cart)
    exact = _opening_by_rays(rig, T, world.cart)
    assert exact.sum() > 0.2 * exact.size
    differ = fast != exact
    # A differing pixel always has a neighbour of the other kind (it is on the outline).
    from scipy.ndimage import binary_dilation, binary_erosion

    outline = binary_dilation(exact, iterations=2) & ~binary_erosion(exact, iterations=2)
    assert not np.any(differ & ~outline)
    assert differ.sum() <= 2 * outline.sum()


def test_prism_points_equal_the_numpy_back_projection() -> None:
    from ipm_eval.perception.stereo_kernel import prism_points

    rng = np.random.default_rng(3)
    H, W = 40, 60
    disp = rng.uniform(-2.0, 40.0, (H, W)).astype(np.float32)
    disp[rng.random((H, W)) < 0.1] = np.nan
    keep = rng.random((H, W)) < 0.8
    fx, fy, cx, cy, fB = 300.0, 310.0, 29.5, 19.5, 60.0
    a = np.radians(30.0)
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    T[:3, 3] = [0.1, -0.2, 3.0]
    box = np.array([-1.0, 1.0, -1.5, 1.5, 0.0, 6.0])
    got, n_valid = prism_points(disp, keep, np.array([fx, fy, cx, cy, fB]), T, box)
    v, u = np.nonzero(keep & (np.nan_to_num(disp, nan=-1.0) > 0))
    assert n_valid == len(v)
    z = fB / disp[v, u].astype(np.float64)
    cam = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1)
    p = cam @ T[:3, :3].T + T[:3, 3]
    inside = (p[:, 0] >= box[0]) & (p[:, 0] <= box[1]) & (p[:, 1] >= box[2]) & (p[:, 1] <= box[3])
    inside &= (p[:, 2] >= box[4]) & (p[:, 2] <= box[5])
    assert 0 < inside.sum() < len(p)
    np.testing.assert_allclose(got, p[inside], rtol=0, atol=1e-12)
    # SGBM's int16 fixed point (1/16 px) and its blind strip give the same points.
    raw = np.where(np.isfinite(disp), np.round(disp * 16), -16).astype(np.int16)
    fixed, _ = prism_points(raw, keep, np.array([fx, fy, cx, cy, fB]), T, box, 1 / 16, 7)
    d = raw.astype(np.float64) / 16
    v, u = np.nonzero(keep & (d > 0) & (np.arange(W)[None, :] >= 7))
    z = fB / d[v, u]
    p = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1) @ T[:3, :3].T + T[:3, 3]
    inside = np.all((p >= box[0::2]) & (p <= box[1::2]), axis=1)
    np.testing.assert_allclose(fixed, p[inside], rtol=0, atol=1e-12)
    # A window of the image (its first pixel at row 5, column 4) gives the points of the
    # whole image whose pixels it holds, the blind strip counted in image columns.
    rows, cols = slice(5, 33), slice(4, 50)
    only = np.zeros_like(keep)
    only[rows, cols] = keep[rows, cols]
    whole, n_whole = prism_points(raw, only, np.array([fx, fy, cx, cy, fB]), T, box, 1 / 16, 7)
    part, n_part = prism_points(
        np.ascontiguousarray(raw[rows, cols]),
        np.ascontiguousarray(keep[rows, cols]),
        np.array([fx, fy, cx, cy, fB]),
        T,
        box,
        1 / 16,
        7,
        5,
        4,
    )
    assert n_part == n_whole
    np.testing.assert_array_equal(part, whole)


def test_banded_cell_median_equals_a_sort_per_cell() -> None:
    from ipm_eval.perception.stereo_kernel import banded_cell_median

    rng = np.random.default_rng(4)
    n_cells = 50
    cell = rng.integers(0, n_cells, 3000).astype(np.int64)
    z = rng.normal(1.0, 0.2, 3000) + (rng.random(3000) < 0.3) * rng.uniform(0.5, 2.0, 3000)
    got = banded_cell_median(cell, z, n_cells, 20, 0.1, 0.3)
    for c in range(n_cells):
        values = np.sort(z[cell == c])
        if len(values) < 20:
            assert np.isnan(got[c])
            continue
        anchor = values[int(np.floor(0.1 * (len(values) - 1)))]
        assert got[c] == np.median(values[values <= anchor + 0.3]), c


def test_impact_cell_from_the_vehicle_state_matches_the_truth(unloading) -> None:
    """With the auger state, the impact cell is where the trajectory meets the measured
    surface: the true impact's cell (the fill model's, on its own surface)."""
    from ipm_eval.perception.ipm_output import impact_cell_of
    from ipm_eval.perception.stereo_ipm import StreamState

    world, rig, left, right = unloading
    stream = StreamState(world.boot_world_m, world.exit_velocity_cart_mps, True)
    out = StereoIPM().process(left, right, rig, world.T_world_cart, world.cart, 0.0, stream=stream)
    assert out.impact_cell == impact_cell_of(world.impact_xy_m, world.cart)
    off = StreamState(world.boot_world_m, world.exit_velocity_cart_mps, False)
    assert (
        StereoIPM()
        .process(left, right, rig, world.T_world_cart, world.cart, 0.0, stream=off)
        .impact_cell
        is None
    )


def test_empty_cart_is_not_ready() -> None:
    """An empty cart with the auger off: nothing but the painted floor and walls, which the
    texture filter drops, so too few valid disparities."""
    import dataclasses

    import scenes
    from sensors.capture import StereoCapturer, frame_rng

    s = scenes.load_scenario("default")
    world = dataclasses.replace(s.world_at(0.0), flow_m3s=0.0)
    assert float(world.grain.z.max()) <= world.cart.depth_m  # no grain above the floor
    cap = StereoCapturer(s.camera("ipm")).capture(world, frame_rng(0, 0))
    res = StereoIPM().analyse(cap.left, cap.right, cap.rig, world.T_world_cart, world.cart, 0.0)
    assert res.reason == "few_valid_disparities"
    assert res.output.status == "not_ready"
    _assert_no_stray_nan(res.output)


# -- images narrower than SGBM's search range ------------------------------------------------


def _frame_at(width_px: int, height_px: int):
    """The default scenario's first frame with the IPM camera at ``width_px`` × ``height_px``."""
    import dataclasses

    import scenes

    s = scenes.load_scenario("default")
    cams = [
        dataclasses.replace(c, width_px=width_px, height_px=height_px) if c.name == "ipm" else c
        for c in s.cameras
    ]
    s = dataclasses.replace(s, cameras=cams)
    world = s.world_at(0.0)
    spec = s.camera("ipm")
    assert (spec.width_px, spec.height_px) == (width_px, height_px)
    return _formed(world, spec)


@pytest.mark.parametrize("width_px", [8, 64, 128])
def test_images_no_wider_than_the_search_range_are_not_ready(width_px: int) -> None:
    """OpenCV's SGBM fails to allocate on images no wider than min_disparity +
    num_disparities (128 px by default): the IPM says so instead of crashing."""
    world, rig, left, right = _frame_at(width_px, max(2, width_px * 9 // 16))
    res = _analyse(StereoIPM(), world, rig, left, right)
    assert res.reason == "narrower_than_search_range"
    assert res.output.status == "not_ready"
    _assert_no_stray_nan(res.output)


def test_the_narrowest_matchable_image_runs() -> None:
    """One column wider than the search range, SGBM runs (whatever it finds there)."""
    world, rig, left, right = _frame_at(129, 72)
    res = _analyse(StereoIPM(), world, rig, left, right)
    assert res.reason != "narrower_than_search_range"
    _assert_no_stray_nan(res.output)


def test_disparity_of_a_too_narrow_pair_is_a_clear_error() -> None:
    grey = np.zeros((72, 128), dtype=np.uint8)
    with pytest.raises(ValueError, match=r"128 px wide: SGBM needs more than .* = 128 px"):
        disparity_px(grey, grey, SGBMConfig())
    assert disparity_px(
        np.zeros((72, 129), np.uint8), np.zeros((72, 129), np.uint8), SGBMConfig()
    ).shape == (72, 129)


def test_an_opening_within_the_blind_columns_has_no_valid_disparity(half_full) -> None:
    """A cart 9.75 m behind where it is shows its opening only in the leftmost 30 columns,
    all of which SGBM cannot match: no valid disparity (as on the whole image), no crash on
    a window narrower than the search range."""
    world, rig, left, right = half_full
    T = world.T_world_cart.copy()
    T[0, 3] -= 9.75
    ipm = StereoIPM()
    window = ipm.window(rig, T, world.cart)
    assert window is not None
    assert (window[1].start, window[1].stop <= 128) == (0, True)
    res = _analyse(ipm, world, rig, left, right, T_world_cart=T)
    assert (res.reason, res.valid_share, res.output.status) == (
        "few_valid_disparities",
        0.0,
        "not_ready",
    )
    _assert_no_stray_nan(res.output)


def test_a_given_disparity_is_read_only_where_it_holds_the_window(half_full) -> None:
    """A disparity whose window does not hold the IPM's is not read (SGBM matches this
    frame itself: the same answer as without one); one of the wrong shape is refused."""
    world, rig, left, right = half_full
    ipm = StereoIPM()
    plain = _analyse(ipm, world, rig, left, right)
    corner = (np.zeros((1, 1), dtype=np.int16), (slice(0, 1), slice(0, 1)))
    given = ipm.analyse(left, right, rig, world.T_world_cart, world.cart, 1.5, disparity=corner)
    np.testing.assert_array_equal(given.output.heights_m, plain.output.heights_m)
    wrong = (np.zeros((2, 2), dtype=np.int16), (slice(0, 1), slice(0, 1)))
    with pytest.raises(ValueError, match="must have that window's shape"):
        ipm.analyse(left, right, rig, world.T_world_cart, world.cart, 1.5, disparity=wrong)
