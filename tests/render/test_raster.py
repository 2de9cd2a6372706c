"""The OSMesa rasterizer against analytic answers (STYLE items 11-13).

Scenes are built here from trimesh primitives (not from ``render.meshes``), so every
expected depth, label and radiance is computed in closed form: ray-box and ray-plane
intersections through the pixel centres of ``sensors.PinholeCamera.pixel_rays_cam``,
Lambert's law with the :class:`render.lights.LightRig` numbers, and the spot-light and fog
formulas documented in :mod:`render.lights`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from render import gl_context
from render.geometry import MATERIALS, Label, MeshPart, SceneGeometry
from render.lights import LightRig, SpotLight, light_rig, rig_from_spec
from render.raster import NEAR_M, Rasterizer, clip_from_cam
from scenes import load_scenario
from scenes.world import LightingSpec
from sensors.camera import PinholeCamera

#: Relative depth tolerance of the issue (float32 interpolation of camera-frame z, plus
#: the rasterizer's 1/256-px vertex snapping on steep depth gradients).
DEPTH_RTOL = 1e-4

#: Relative radiance tolerance: float32 shading arithmetic.
RADIANCE_RTOL = 1e-3

REPO = Path(__file__).resolve().parents[2]


# --- helpers ---------------------------------------------------------------------------------


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) T_world_cam of an OpenCV camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = eye
    return T


def part_of(name: str, mesh: trimesh.Trimesh, label: Label, material: str) -> MeshPart:
    return MeshPart(name, label, material, mesh.vertices, mesh.faces, mesh.vertex_normals)


def box_part(name, lo, hi, label=Label.CART, material="cart_paint", inward=False) -> MeshPart:
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    mesh = trimesh.creation.box(extents=hi - lo)
    mesh.apply_translation(0.5 * (lo + hi))
    if inward:
        mesh.invert()
    return part_of(name, mesh, label, material)


def quad_part(name, corners, label=Label.GROUND, material="dust") -> MeshPart:
    """A two-triangle quad through 4 corners (4, 3) in order around its edge."""
    corners = np.asarray(corners, dtype=np.float64)
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal /= np.linalg.norm(normal)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return MeshPart(name, label, material, corners, faces, np.tile(normal, (4, 1)))


def ground_part(half=30.0, z=0.0, material="dust") -> MeshPart:
    c = [[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]]
    return quad_part("ground", c, Label.GROUND, material)


def rays_world(camera: PinholeCamera) -> np.ndarray:
    """(H, W, 3) world directions through pixel centres, scaled so z_cam = 1."""
    return camera.pixel_rays_cam() @ camera.T_world_cam[:3, :3].T


def ray_box(origin: np.ndarray, dirs: np.ndarray, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit parameters (...,) of rays origin + t·dirs through a box."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (np.asarray(lo) - origin) / dirs
        t1 = (np.asarray(hi) - origin) / dirs
    return np.minimum(t0, t1).max(axis=-1), np.maximum(t0, t1).min(axis=-1)


def test_views_share_one_shadow_map_and_each_meets_the_analytic_shadow(raster):
    """A pair 0.3 m apart in one call: one shadow map fitted to both, every view's ground
    reads the analytic shadow and lit values; depth and labels are each camera's own
    render's, bit for bit; without shadows the radiance is too."""
    lo, hi = np.array([-0.5, -0.5, 0.8]), np.array([0.5, 0.5, 1.6])
    scene = SceneGeometry([ground_part(), box_part("box", lo, hi)])
    rig = lighting("day", sun_azimuth_deg=200.0, sun_elevation_deg=40.0)
    cameras = [
        PinholeCamera.from_hfov(240, 180, 70.0, look_at((x, -2.5, 5.0), (x, 0.4, 0.0)))
        for x in (1.05, 1.35)
    ]
    views = raster.render_views(scene, cameras, [("rgb", "depth", "labels")] * 2, lights=rig)
    texel = raster.last_frame.shadow_texel_m
    assert 0 < texel < 0.01
    sun = rig.sun_direction_world
    ambient = rig.ambient(1.0)
    lit_value = albedo("dust") * (np.asarray(rig.sun_rgb) * sun[2] + ambient)
    shadow_value = albedo("dust") * ambient
    for camera, out in zip(cameras, views, strict=True):
        single = raster.render(scene, camera, lights=rig)
        np.testing.assert_array_equal(out["depth"], single["depth"])
        np.testing.assert_array_equal(out["labels"], single["labels"])
        points, _ = ground_hits(camera)
        margin = 4.0 * texel + 0.01
        sun_rays = np.broadcast_to(sun, points.shape)
        t_in, t_out = ray_box(points, sun_rays, lo + margin, hi - margin)
        shadowed = (out["labels"] == Label.GROUND) & (t_in <= t_out) & (t_out > 0)
        t_in, t_out = ray_box(points, sun_rays, lo - margin, hi + margin)
        lit = (out["labels"] == Label.GROUND) & ~((t_in <= t_out) & (t_out > 0))
        assert shadowed.sum() > 1000
        assert lit.sum() > 1000
        for mask, value in ((shadowed, shadow_value), (lit, lit_value)):
            expected = np.broadcast_to(value, (int(mask.sum()), 3))
            np.testing.assert_allclose(out["rgb"][mask], expected, rtol=RADIANCE_RTOL)
    no_shadows = dataclasses.replace(rig, shadows=False)
    views = raster.render_views(scene, cameras, [("rgb",)] * 2, lights=no_shadows)
    for camera, out in zip(cameras, views, strict=True):
        single = raster.render(scene, camera, ("rgb",), lights=no_shadows)
        np.testing.assert_array_equal(out["rgb"], single["rgb"])


@pytest.mark.parametrize("t_s", [20.0, 110.0])
def test_colour_alone_in_one_pass_equals_the_pre_pass_colour(raster, t_s):
    """Colour alone is one lit pass, nearest parts first, parts outside the view skipped;
    on scenario A's IPM view and a view of the vehicles from the field (some 70 parts:
    field tiles, crop, vehicles, grain, stream) it is the colour of the depth pre-pass
    path, bit for bit but for pixels where two parts lie within one step of the 24-bit
    depth buffer (0.6 mm at 22 m): the two paths resolve such ties differently (1 and 6
    pixels of the field view's 57,600 here, crop stalks against wheels and walls)."""
    from render.meshes import build_scene
    from sensors.stereo import StereoCamera

    s = load_scenario("scenario_a")
    world = s.world_at(t_s)
    ipm = s.camera(s.perception.camera)
    ipm = dataclasses.replace(ipm, width_px=320, height_px=180)
    cart = world.T_world_cart[:3, 3]
    field = PinholeCamera.from_hfov(
        320, 180, 90.0, look_at(cart + np.array([-12.0, -14.0, 6.0]), cart)
    )
    cameras = [StereoCamera.from_spec(ipm, world).left, field]
    scene = build_scene(world, cameras)
    for camera in cameras:
        alone = raster.render(world, camera, ("rgb",), scene=scene)["rgb"]
        with_depth = raster.render(world, camera, ("rgb", "depth"), scene=scene)["rgb"]
        differs = np.any(alone != with_depth, axis=2)
        assert differs.mean() <= 5e-4, int(differs.sum())


def test_a_window_renders_the_whole_images_pixels_bit_for_bit(raster):
    """Scenario A's IPM pair (shadows, textures, the stream) in windows at odd offsets,
    one pixel, the whole image: inside, every output equals the whole render's bytes (the
    shadow map is fitted to the whole views either way); outside, rgb 0, depth NaN,
    labels SKY; the other view, without a window, is its whole render."""
    from render.meshes import build_scene
    from sensors.stereo import StereoCamera

    s = load_scenario("scenario_a")
    world = s.world_at(30.0)
    ipm = dataclasses.replace(s.camera(s.perception.camera), width_px=320, height_px=180)
    rig = StereoCamera.from_spec(ipm, world)
    cameras = [rig.left, rig.right]
    scene = build_scene(world, cameras)
    for outputs in (("rgb",), ("rgb", "depth", "labels"), ("depth", "labels")):
        whole = raster.render_views(world, cameras, [outputs] * 2, scene=scene)
        for window in (
            (slice(37, 141), slice(61, 299)),
            (slice(90, 91), slice(5, 6)),
            (slice(None), slice(None)),
        ):
            part = raster.render_views(
                world, cameras, [outputs] * 2, scene=scene, windows=[window, None]
            )
            for name in outputs:
                np.testing.assert_array_equal(part[0][name][window], whole[0][name][window])
                np.testing.assert_array_equal(part[1][name], whole[1][name])
                outside = np.ones(part[0][name].shape[:2], dtype=bool)
                outside[window] = False
                empty = {"rgb": 0.0, "depth": np.nan, "labels": Label.SKY}[name]
                np.testing.assert_array_equal(
                    part[0][name][outside], np.full_like(part[0][name][outside], empty)
                )
    with pytest.raises(ValueError, match="window must be"):
        raster.render_views(world, cameras, scene=scene, windows=[(slice(0, 500), None), None])
    with pytest.raises(ValueError, match="windows: one per camera"):
        raster.render_views(world, cameras, scene=scene, windows=[None])


def test_parts_outside_the_view_are_dropped_and_the_rest_kept():
    """The view-volume test of whole parts: boxes behind the camera or beside the frustum
    go, boxes in view, around the camera or reaching from behind it into view stay."""
    from render.raster import _clip_filter

    camera = PinholeCamera.from_hfov(64, 48, 60.0, look_at((0.0, 0.0, 0.0), (10.0, 0.0, 0.0)))
    K, T = camera.K, camera.T_world_cam
    to_cam = np.eye(4)
    to_cam[:3, :3] = T[:3, :3].T
    clip = clip_from_cam(K, 64, 48, NEAR_M, 100.0) @ to_cam

    class Entry:
        def __init__(self, lo, hi):
            self.bounds = np.array([lo, hi], dtype=float)

    boxes = {
        "ahead": ((5, -1, -1), (6, 1, 1)),
        "behind": ((-6, -1, -1), (-5, 1, 1)),
        "beside": ((5, 20, -1), (6, 21, 1)),
        "around the camera": ((-1, -1, -1), (1, 1, 1)),
        "from behind into view": ((-5, -0.5, -0.5), (5, 0.5, 0.5)),
        "beyond the far plane": ((150, -1, -1), (160, 1, 1)),
        "above": ((5, -1, 30), (6, 1, 31)),
    }
    drawn = [(name, Entry(lo, hi)) for name, (lo, hi) in boxes.items()]
    kept = [name for name, _ in _clip_filter(clip, drawn, T[:3, 3])]  # type: ignore[arg-type]
    assert kept == ["ahead", "around the camera", "from behind into view"]


def test_render_views_checks_its_arguments(raster):
    scene = SceneGeometry([ground_part()])
    camera = PinholeCamera.from_hfov(32, 24, 70.0, look_at((0.0, -2.0, 3.0), (0.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match="one outputs sequence per camera"):
        raster.render_views(scene, [camera, camera], [("depth",)], lights=lighting("day"))
    with pytest.raises(ValueError, match="one or more cameras"):
        raster.render_views(scene, [], [], lights=lighting("day"))


def ground_hits(camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """World points (H, W, 3) where pixel rays meet z = 0, and their depth (H, W)."""
    d = rays_world(camera)
    c = camera.T_world_cam[:3, 3]
    with np.errstate(divide="ignore"):
        t = -c[2] / d[..., 2]
    return c + t[..., None] * d, t


def albedo(material: str) -> np.ndarray:
    return np.asarray(MATERIALS[material].albedo)


def lighting(kind: str, **overrides) -> LightRig:
    return rig_from_spec(dataclasses.replace(LightingSpec(kind=kind), **overrides))


@pytest.fixture(scope="module")
def raster() -> Iterator[Rasterizer]:
    r = Rasterizer()
    yield r
    r.close()


# --- geometry: depth, projection, labels -------------------------------------------------------

CAMERAS = {
    "hfov": lambda T: PinholeCamera.from_hfov(160, 120, 100.0, T),
    "skewed": lambda T: PinholeCamera(90.0, 110.0, 40.3, 33.7, 97, 61, T, skew=4.0),
}


@pytest.mark.parametrize("cam_name", sorted(CAMERAS))
def test_camera_inside_closed_box_sees_analytic_depth_everywhere(raster, cam_name):
    """Kubric's sphere test with a box: every pixel hits an inward face at the analytic
    ray-box exit depth, 150 m from the world origin (float32 world coordinates)."""
    lo, hi = np.array([148.0, -3.0, -0.5]), np.array([152.0, 0.5, 2.0])
    scene = SceneGeometry([box_part("room", lo, hi, Label.CART, "metal", inward=True)])
    R = (
        look_at((0, 0, 0), (1.0, 0.6, 0.4))[:3, :3]
        @ trimesh.transformations.rotation_matrix(0.3, (0, 0, 1))[:3, :3]
    )
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (149.3, -1.1, 0.7)
    camera = CAMERAS[cam_name](T)
    out = raster.render(scene, camera, ("depth", "labels"))
    _, t_exit = ray_box(T[:3, 3], rays_world(camera), lo, hi)
    assert np.all(np.isfinite(out["depth"])), "a pixel saw nothing from inside a closed box"
    assert np.all(out["labels"] == Label.CART)
    np.testing.assert_allclose(out["depth"], t_exit, rtol=DEPTH_RTOL)


def test_fronto_parallel_and_tilted_planes_give_analytic_depth(raster):
    camera = PinholeCamera(120.0, 125.0, 70.2, 41.9, 140, 90, np.eye(4), skew=-3.0)
    # Fronto-parallel plane z = 3.7 m covering the whole view.
    z = 3.7
    front = quad_part("front", [[-20, -20, z], [20, -20, z], [20, 20, z], [-20, 20, z]])
    depth = raster.render(SceneGeometry([front]), camera, ("depth",))["depth"]
    np.testing.assert_allclose(depth, z, rtol=1e-6)
    # Tilted plane n·X = c through (0, 0, 5) with normal (0.3, -0.5, -1) (camera frame).
    n = np.array([0.3, -0.5, -1.0])
    n /= np.linalg.norm(n)
    p0 = np.array([0.0, 0.0, 5.0])
    u = np.cross(n, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    corners = [p0 + 30 * (a * u + b * v) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    depth = raster.render(SceneGeometry([quad_part("tilted", corners)]), camera, ("depth",))
    expected = (n @ p0) / (camera.pixel_rays_cam() @ n)
    np.testing.assert_allclose(depth["depth"], expected, rtol=DEPTH_RTOL)


def test_points_land_in_the_pixel_camera_project_predicts(raster):
    """Square quads 0.98 px wide centred on random sub-pixel image points (offsets up to
    ±0.45 px from a pixel centre) cover exactly the pixel ``project`` rounds them to."""
    T = look_at((1.0, -2.0, 3.0), (4.0, 1.0, 0.5))
    camera = PinholeCamera(200.0, 180.0, 63.5, 47.2, 128, 96, T, skew=2.0)
    rng = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(np.arange(4, 124, 8), np.arange(4, 92, 8)), -1).reshape(-1, 2)
    centres_px = grid + rng.uniform(-0.45, 0.45, grid.shape)
    z = rng.uniform(2.0, 9.0, len(grid))
    K_inv = np.linalg.inv(camera.K)
    vertices, faces = [], []
    for k, ((u, v), zk) in enumerate(zip(centres_px, z, strict=True)):
        for du, dv in ((-0.49, -0.49), (0.49, -0.49), (0.49, 0.49), (-0.49, 0.49)):
            vertices.append(zk * (K_inv @ [u + du, v + dv, 1.0]))
        faces += [[4 * k, 4 * k + 1, 4 * k + 2], [4 * k, 4 * k + 2, 4 * k + 3]]
    vertices_world = np.asarray(vertices) @ T[:3, :3].T + T[:3, 3]
    points = SceneGeometry(
        [MeshPart("dots", Label.GRAIN, "grain", vertices_world, faces, np.zeros_like(vertices))]
    )
    out = raster.render(points, camera, ("depth", "labels"))
    centres_cam = z[:, None] * (np.c_[centres_px, np.ones(len(z))] @ K_inv.T)
    centres_world = centres_cam @ T[:3, :3].T + T[:3, 3]
    uv, depth = camera.project(centres_world)
    predicted = np.rint(uv).astype(int)
    covered = np.argwhere(out["labels"] == Label.GRAIN)[:, ::-1]  # (u, v)
    assert {tuple(p) for p in covered} == {tuple(p) for p in predicted}
    assert len(covered) == len(grid)
    np.testing.assert_allclose(out["depth"][predicted[:, 1], predicted[:, 0]], depth, rtol=1e-5)


def test_labels_and_depth_match_the_nearest_analytic_box(raster):
    boxes = [
        ((-0.5, -0.5, 0.0), (0.5, 0.5, 1.0), Label.CART),
        ((0.8, -1.2, 0.0), (1.6, -0.2, 2.2), Label.COMBINE),
        ((-1.5, 0.7, 0.0), (-0.3, 1.9, 0.5), Label.GRAIN),
        ((-0.2, -2.5, 0.3), (0.3, -1.5, 0.8), Label.TRACTOR),
        ((-6.0, -6.0, -0.2), (6.0, 6.0, 0.0), Label.GROUND),
    ]
    scene = SceneGeometry(
        [box_part(f"b{k}", lo, hi, label) for k, (lo, hi, label) in enumerate(boxes)]
    )
    camera = PinholeCamera.from_hfov(200, 150, 80.0, look_at((-3.0, -4.0, 3.0), (0.2, -0.3, 0.4)))
    out = raster.render(scene, camera, ("depth", "labels"))
    origin, dirs = camera.T_world_cam[:3, 3], rays_world(camera)
    best = np.full(dirs.shape[:2], np.inf)
    labels = np.zeros(dirs.shape[:2], dtype=np.uint8)
    for lo, hi, label in boxes:
        t_in, t_out = ray_box(origin, dirs, lo, hi)
        hit = (t_in <= t_out) & (t_in > NEAR_M) & (t_in < best)
        best[hit] = t_in[hit]
        labels[hit] = label
    # A pixel centre within the rasterizer's 1/256-px vertex snap of an edge may go either
    # way: only pixels next to an analytic label boundary may disagree.
    boundary = ndimage.morphological_gradient(labels, size=3) > 0
    wrong = out["labels"] != labels
    assert not np.any(wrong & ~boundary), f"{np.sum(wrong & ~boundary)} interior pixels wrong"
    assert wrong.mean() < 0.005
    inside = ~boundary & (labels != Label.SKY)
    np.testing.assert_allclose(out["depth"][inside], best[inside], rtol=DEPTH_RTOL)
    sky = labels == Label.SKY
    assert sky.any()
    assert np.all(np.isnan(out["depth"][sky & ~boundary]))


def test_sky_pixels_are_nan_depth_sky_label_and_sky_radiance(raster):
    """A camera looking straight up sees only sky: label SKY, depth NaN, and at the image
    centre (the zenith) the rig's zenith radiance (the sun is low and behind)."""
    camera = PinholeCamera(
        100.0, 100.0, 50.0, 40.0, 101, 81, look_at((0, 0, 2), (0, 0, 3), (1, 0, 0))
    )
    scene = SceneGeometry([ground_part()])
    rig = lighting("day", sun_azimuth_deg=0.0, sun_elevation_deg=10.0)
    out = raster.render(scene, camera, lights=rig)
    assert np.all(out["labels"] == Label.SKY)
    assert np.all(np.isnan(out["depth"]))
    np.testing.assert_allclose(out["rgb"][40, 50], rig.sky_zenith_rgb, rtol=RADIANCE_RTOL)
    assert np.all(np.isfinite(out["rgb"]))
    assert np.all(out["rgb"] > 0)


def test_outputs_subset_computes_only_what_was_asked(raster):
    scene = SceneGeometry([ground_part(material="soil"), box_part("cart", (0, 0, 0), (1, 1, 1))])
    camera = PinholeCamera.from_hfov(96, 64, 70.0, look_at((-3, -2, 2.5), (0.5, 0.5, 0.3)))
    rig = lighting("day")
    full = raster.render(scene, camera, lights=rig)
    assert sorted(full) == ["depth", "labels", "rgb"]
    assert raster.last_frame.program == "lit"
    assert raster.last_frame.shadow_pass
    only_depth = raster.render(scene, camera, ("depth",), lights=rig)
    assert list(only_depth) == ["depth"]
    frame = raster.last_frame
    assert (frame.program, frame.shadow_pass, frame.sky_pass, frame.lit_variants) == (
        "cheap",
        False,
        False,
        0,
    )
    assert only_depth["depth"].tobytes() == full["depth"].tobytes()
    labels = raster.render(scene, camera, ["labels"])["labels"]
    assert labels.tobytes() == full["labels"].tobytes()
    rgb = raster.render(scene, camera, ("rgb",), lights=rig)
    assert list(rgb) == ["rgb"]
    assert rgb["rgb"].tobytes() == full["rgb"].tobytes()
    with pytest.raises(ValueError, match=r"'rgb', 'depth', 'labels'.*'normals'"):
        raster.render(scene, camera, ("rgb", "normals"))
    with pytest.raises(ValueError, match="lights="):
        raster.render(scene, camera, ("rgb",))


def test_output_dtypes_shapes_and_row_zero_is_the_top(raster):
    """A ground plane seen by a level camera fills the lower half only: row 0 is sky."""
    camera = PinholeCamera.from_hfov(64, 48, 90.0, look_at((0, 0, 1.5), (10, 0, 1.5)))
    out = raster.render(SceneGeometry([ground_part()]), camera, lights=lighting("overcast_rain"))
    assert out["rgb"].shape == (48, 64, 3)
    assert out["rgb"].dtype == np.float32
    assert out["depth"].shape == (48, 64)
    assert out["depth"].dtype == np.float32
    assert out["labels"].shape == (48, 64)
    assert out["labels"].dtype == np.uint8
    assert np.all(out["labels"][0] == Label.SKY)
    assert np.all(out["labels"][-1] == Label.GROUND)


def test_default_scene_is_built_lazily_from_the_world(raster, monkeypatch):
    import render.meshes

    calls = []
    scene = SceneGeometry([ground_part()])

    def fake_build(world, cameras):
        calls.append((world, list(cameras)))
        return scene

    monkeypatch.setattr(render.meshes, "build_scene", fake_build)
    world = load_scenario("default").world_at(0.0)
    camera = PinholeCamera.from_hfov(32, 24, 90.0, look_at((0, 0, 2), (5, 0, 0)))
    out = raster.render(world, camera, ("rgb", "labels"))
    assert calls == [(world, [camera])]
    assert Label.GROUND in out["labels"]
    assert raster.last_frame.shadow_pass  # lit by the world's own (day) lighting
    ground = out["labels"] == Label.GROUND
    assert np.all(out["rgb"][ground] > 0)


# --- light ---------------------------------------------------------------------------------------


def test_lambert_plane_facing_the_sun_reads_albedo_times_sun_cos_plus_sky(raster):
    """A tilted plane in day light, shadow-mapped onto itself: no shadow acne, and exactly
    albedo · (sun · cos θ + hemispheric sky) on every pixel."""
    rig = lighting("day", sun_azimuth_deg=30.0, sun_elevation_deg=50.0, sun_radiance=1.3)
    n = np.array([0.4, 0.1, 1.0])
    n /= np.linalg.norm(n)
    u = np.cross(n, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    corners = [8.0 * (a * u + b * v) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    plane = quad_part("plane", corners, Label.GROUND, "dust")
    camera = PinholeCamera.from_hfov(120, 90, 60.0, look_at(3.0 * n + 1.0 * u, (0, 0, 0)))
    out = raster.render(SceneGeometry([plane]), camera, lights=rig)
    assert raster.last_frame.shadow_pass
    cos_theta = float(n @ rig.sun_direction_world)
    assert 0.5 < cos_theta < 1.0
    expected = albedo("dust") * (np.asarray(rig.sun_rgb) * cos_theta + rig.ambient(n[2]))
    on_plane = out["labels"] == Label.GROUND
    assert on_plane.all()
    np.testing.assert_allclose(
        out["rgb"][on_plane], np.broadcast_to(expected, (on_plane.sum(), 3)), rtol=RADIANCE_RTOL
    )


def test_box_shadow_darkens_exactly_the_analytic_shadow_region(raster):
    lo, hi = np.array([-0.5, -0.5, 0.8]), np.array([0.5, 0.5, 1.6])
    scene = SceneGeometry([ground_part(), box_part("box", lo, hi)])
    rig = lighting("day", sun_azimuth_deg=200.0, sun_elevation_deg=40.0)
    camera = PinholeCamera.from_hfov(240, 180, 70.0, look_at((1.2, -2.5, 5.0), (1.2, 0.4, 0.0)))
    out = raster.render(scene, camera, lights=rig)
    texel = raster.last_frame.shadow_texel_m
    assert 0 < texel < 0.01
    points, _ = ground_hits(camera)
    sun = rig.sun_direction_world
    margin = 4.0 * texel + 0.01  # PCF kernel, bias and pixel footprint
    t_in, t_out = ray_box(points, np.broadcast_to(sun, points.shape), lo + margin, hi - margin)
    surely_shadowed = (t_in <= t_out) & (t_out > 0)
    t_in, t_out = ray_box(points, np.broadcast_to(sun, points.shape), lo - margin, hi + margin)
    surely_lit = ~((t_in <= t_out) & (t_out > 0))
    ground = out["labels"] == Label.GROUND
    ambient = rig.ambient(1.0)
    lit_value = albedo("dust") * (np.asarray(rig.sun_rgb) * sun[2] + ambient)
    shadow_value = albedo("dust") * ambient
    shadowed, lit = ground & surely_shadowed, ground & surely_lit
    assert shadowed.sum() > 1000
    assert lit.sum() > 1000
    np.testing.assert_allclose(
        out["rgb"][shadowed], np.broadcast_to(shadow_value, (shadowed.sum(), 3)), rtol=RADIANCE_RTOL
    )
    np.testing.assert_allclose(
        out["rgb"][lit], np.broadcast_to(lit_value, (lit.sum(), 3)), rtol=RADIANCE_RTOL
    )


def _night_rig(spots: tuple[SpotLight, ...]) -> LightRig:
    return dataclasses.replace(lighting("night", sky_radiance=0.002), spots=spots)


def test_night_spot_light_lights_its_cone_with_inverse_square_falloff(raster):
    spot = SpotLight("lamp", (0.4, -0.3, 3.0), (0.15, 0.05, -1.0), (6.0, 5.5, 5.0), 30.0, 22.0)
    rig = _night_rig((spot,))
    camera = PinholeCamera.from_hfov(
        160, 160, 100.0, look_at((0.2, 0.0, 6.0), (0.2, 0.0, 0.0), (1, 0, 0))
    )
    out = raster.render(SceneGeometry([ground_part()]), camera, lights=rig)
    assert not raster.last_frame.shadow_pass
    points, _ = ground_hits(camera)
    ground = out["labels"] == Label.GROUND
    assert ground.all()
    normals = np.broadcast_to([0.0, 0.0, 1.0], points.shape).reshape(-1, 3)
    irradiance = spot.irradiance(points.reshape(-1, 3), normals).reshape(points.shape)
    expected = albedo("dust") * (irradiance + rig.ambient(1.0))
    np.testing.assert_allclose(out["rgb"], expected, rtol=RADIANCE_RTOL, atol=1e-6)
    to_point = points - spot.position_world_m
    angle = np.degrees(
        np.arccos(
            np.clip((to_point @ spot.direction_world) / np.linalg.norm(to_point, axis=-1), -1, 1)
        )
    )
    inside, outside = angle < spot.inner_half_angle_deg, angle > spot.cone_half_angle_deg
    assert inside.sum() > 500
    assert outside.sum() > 500
    assert out["rgb"][inside].mean() > 100 * out["rgb"][outside].mean()


def test_world_night_lamps_sit_on_the_vehicles():
    world = load_scenario("default").world_at(0.0)
    night = dataclasses.replace(world, lighting=LightingSpec(kind="night", lamp_radiance=6.0))
    rig = light_rig(night)
    assert not rig.has_sun
    assert len(rig.spots) == 7
    by_name = {s.name: s for s in rig.spots}
    auger = by_name["auger.light"]
    assert auger.position_world_m[2] > world.boot_world_m[2]
    np.testing.assert_allclose(auger.position_world_m[:2], world.boot_world_m[:2])
    np.testing.assert_allclose(auger.direction_world, [0.0, 0.0, -1.0])
    for name, T, forward in (
        ("combine.headlight_left", world.T_world_combine, 1.0),
        ("tractor.headlight_left", world.T_world_tractor, 1.0),
        ("tractor.work_light_left", world.T_world_tractor, -1.0),
    ):
        spot = by_name[name]
        local = np.linalg.inv(T) @ np.r_[spot.position_world_m, 1.0]
        assert forward * local[0] > 0, f"{name} is not on the vehicle's front/back"
        assert local[2] > 1.0, f"{name} sits lower than 1 m"
        assert forward * spot.direction_world[0] > 0.5, f"{name} does not point along x"
        assert spot.direction_world[2] < 0, f"{name} does not point down"
    assert light_rig(world).spots == ()  # the default (day) has no lamps


def test_overcast_fog_blends_toward_the_horizon_colour_with_distance(raster):
    rig = lighting("overcast_rain", fog_density_per_m=0.03)
    assert not rig.has_sun
    wall = quad_part("wall", [[40, -60, -50], [40, 60, -50], [40, 60, 50], [40, -60, 50]])
    camera = PinholeCamera.from_hfov(80, 60, 90.0, look_at((0, 0, 1), (10, 0, 1)))
    out = raster.render(SceneGeometry([wall]), camera, lights=rig)
    distance = out["depth"] * np.linalg.norm(camera.pixel_rays_cam(), axis=-1)
    transmit = np.exp(-rig.fog_density_per_m * distance)[..., None]
    surface = albedo("dust") * rig.ambient(0.0)
    expected = surface * transmit + np.asarray(rig.fog_rgb) * (1.0 - transmit)
    np.testing.assert_allclose(out["rgb"], expected, rtol=RADIANCE_RTOL)


def test_dusk_sun_is_far_brighter_than_the_sunlit_cart(raster):
    """dusk_dust: with the low sun in view, the sun disc reads over 50x a cart face lit
    square-on by the sun (the large dynamic range of seed Fig. 3.30)."""
    rig = lighting("dusk_dust", sun_azimuth_deg=90.0, sun_elevation_deg=6.0)
    cart = box_part("cart", (-1.0, 8.0, 0.0), (1.0, 10.0, 1.5))
    camera = PinholeCamera.from_hfov(160, 120, 60.0, look_at((0, 0, 1.5), (0, 10, 1.6)))
    out = raster.render(SceneGeometry([ground_part(), cart]), camera, lights=rig)
    sky = out["labels"] == Label.SKY
    lit_cart_face = albedo("cart_paint") * np.asarray(rig.sun_rgb) + rig.ambient(0.0)
    assert out["rgb"][sky].max() > 50 * lit_cart_face.max()
    # The cart's face toward the camera is in its own shadow: dark against the sun.
    cart_px = out["rgb"][out["labels"] == Label.CART]
    assert cart_px.max() < lit_cart_face.max()
    assert out["rgb"][sky].max() > 500 * np.median(cart_px)


def test_grain_texture_is_strong_and_world_anchored_for_stereo(raster):
    """Two rectified views 0.2 m apart of a grain plane 2.5 m away: disparity f·B/Z = 40 px
    exactly, so the right image is the left one shifted by 40 px; and the texture has
    strong contrast at the pixel scale."""
    f, B, Z = 500.0, 0.2, 2.5
    plane = quad_part(
        "grain", [[-5, -5, Z], [5, -5, Z], [5, 5, Z], [-5, 5, Z]], Label.GRAIN, "grain"
    )
    rig = lighting("overcast_rain", fog_density_per_m=0.0)
    T_right = np.eye(4)
    T_right[0, 3] = B
    left = raster.render(
        SceneGeometry([plane]),
        PinholeCamera(f, f, 159.5, 119.5, 320, 240, np.eye(4)),
        ("rgb",),
        lights=rig,
    )["rgb"]
    right = raster.render(
        SceneGeometry([plane]),
        PinholeCamera(f, f, 159.5, 119.5, 320, 240, T_right),
        ("rgb",),
        lights=rig,
    )["rgb"]
    d = round(f * B / Z)
    np.testing.assert_allclose(left[:, d:], right[:, :-d], rtol=RADIANCE_RTOL)
    grey = left.mean(axis=-1)
    assert grey.std() / grey.mean() > 0.25, "grain texture too weak for stereo matching"
    step = np.abs(np.diff(grey, axis=1)).mean() / grey.mean()
    assert step > 0.05, "grain texture has no detail at the pixel scale"


# --- determinism, caching, resources -------------------------------------------------------------


def determinism_frame() -> dict[str, np.ndarray]:
    """A textured, shadowed frame (also run in subprocesses by the determinism test)."""
    grain = trimesh.creation.icosphere(subdivisions=3, radius=0.8)
    grain.apply_translation((0.5, 0.8, 0.8))
    scene = SceneGeometry(
        [
            ground_part(material="soil"),
            box_part("cart", (-1, -1, 0), (0, 0, 1.2)),
            part_of("grain", grain, Label.GRAIN, "grain"),
        ]
    )
    camera = PinholeCamera.from_hfov(160, 120, 80.0, look_at((-3, -4, 3), (0.3, 0.3, 0.5)))
    with Rasterizer() as r:
        return r.render(scene, camera, lights=lighting("day"))


def frame_hash(frame: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(frame):
        h.update(name.encode())
        h.update(np.ascontiguousarray(frame[name]).tobytes())
    return h.hexdigest()


def test_same_inputs_give_identical_bytes_in_process_and_across_processes():
    first, second = determinism_frame(), determinism_frame()
    for name in first:
        assert first[name].tobytes() == second[name].tobytes(), f"{name} differs in process"
    expected = frame_hash(first)
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
        "import test_raster as t; print(t.frame_hash(t.determinism_frame()))"
    )
    for threads in ("1", "2"):
        env = dict(os.environ, PYTHONPATH=str(REPO), LP_NUM_THREADS=threads)
        done = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=REPO
        )
        assert done.returncode == 0, done.stderr
        got = done.stdout.strip().splitlines()[-1]
        assert got == expected, f"subprocess with LP_NUM_THREADS={threads}: {got} != {expected}"


def _live_gl_buffers(gl) -> int:
    return sum(bool(gl.glIsBuffer(name)) for name in range(1, 2000))


def test_200_frames_do_not_grow_gl_objects(raster):
    ground = ground_part()
    moving = box_part("moving", (0, 0, 0), (0.5, 0.5, 0.5), Label.GRAIN, "grain")
    camera = PinholeCamera.from_hfov(48, 32, 70.0, look_at((-2, -2, 2), (0, 0, 0)))
    scene = SceneGeometry([ground, moving])
    raster.render(scene, camera, lights=lighting("day"))
    counts = raster.gl_object_counts()
    gl = gl_context.get_context().gl
    buffers = _live_gl_buffers(gl)
    base = moving.vertices.copy()
    for k in range(200):
        moving.vertices[:] = base + np.float32(0.001 * k)
        moving.version += 1
        if k % 20 == 0:  # a part replaced by a new object: old buffers must be freed
            scene.parts[0] = ground_part(half=30.0 + k)
        outputs = ("rgb", "depth", "labels") if k % 10 == 0 else ("depth", "labels")
        raster.render(scene, camera, outputs, lights=lighting("day"))
        assert raster.last_frame.uploads == (2 if k % 20 == 0 else 1), f"frame {k}"
    assert raster.gl_object_counts() == counts
    assert _live_gl_buffers(gl) == buffers


def test_version_bump_uploads_changed_vertices(raster):
    quad = quad_part("quad", [[-9, -9, 2.0], [9, -9, 2.0], [9, 9, 2.0], [-9, 9, 2.0]])
    scene = SceneGeometry([quad])
    camera = PinholeCamera.from_hfov(32, 24, 60.0, np.eye(4))
    assert np.allclose(raster.render(scene, camera, ("depth",))["depth"], 2.0)
    quad.vertices[:, 2] = 3.0  # changed in place without a version bump: not seen
    assert np.allclose(raster.render(scene, camera, ("depth",))["depth"], 2.0)
    assert raster.last_frame.uploads == 0
    quad.version += 1
    assert np.allclose(raster.render(scene, camera, ("depth",))["depth"], 3.0)
    assert raster.last_frame.uploads == 1


def test_projection_maps_pixel_centres_to_window_centres():
    K = np.array([[150.0, 3.0, 40.2], [0.0, 140.0, 30.7], [0.0, 0.0, 1.0]])
    P = clip_from_cam(K, 81, 61, 0.05, 100.0)
    x_cam = np.array([0.3, -0.2, 4.0])
    u, v, _ = K @ (x_cam / x_cam[2])
    clip = P @ np.r_[x_cam, 1.0]
    ndc = clip[:3] / clip[3]
    np.testing.assert_allclose([(ndc[0] + 1) * 81 / 2, (ndc[1] + 1) * 61 / 2], [u + 0.5, v + 0.5])
    for z, ndc_z in ((0.05, -1.0), (100.0, 1.0)):
        c = P @ np.array([0.0, 0.0, z, 1.0])
        assert math.isclose(c[2] / c[3], ndc_z, abs_tol=1e-12)


def test_missing_osmesa_names_the_debian_package(monkeypatch):
    def no_osmesa():
        raise OSError("libOSMesa.so.8: cannot open shared object file: No such file or directory")

    monkeypatch.setattr(gl_context, "_CONTEXT", None)
    monkeypatch.setattr(gl_context, "_load_osmesa", no_osmesa)
    with pytest.raises(gl_context.OSMesaUnavailableError) as info:
        gl_context.get_context()
    message = str(info.value)
    assert "libosmesa6" in message
    assert "apt-get install libosmesa6" in message
    assert "cannot open shared object file" in message


def test_one_pass_draws_the_colour_only_render_and_the_nearest_depth_and_labels(raster):
    """Scenario A's IPM pair in one lit pass: rgb bit for bit the colour-only render's;
    depth and labels those of the depth pre-pass but where two surfaces lie within one
    depth-buffer step (a few pixels of the image at most); windows as in the whole."""
    from render.meshes import build_scene
    from sensors.stereo import StereoCamera

    s = load_scenario("scenario_a")
    world = s.world_at(30.0)
    ipm = dataclasses.replace(s.camera(s.perception.camera), width_px=320, height_px=180)
    rig = StereoCamera.from_spec(ipm, world)
    cameras = [rig.left, rig.right]
    scene = build_scene(world, cameras)
    everything = ("rgb", "depth", "labels")
    one = raster.render_views(world, cameras, [everything] * 2, scene=scene, one_pass=True)
    colour = raster.render_views(world, cameras, [("rgb",)] * 2, scene=scene)
    two = raster.render_views(world, cameras, [everything] * 2, scene=scene)
    for a, c, b in zip(one, colour, two, strict=True):
        np.testing.assert_array_equal(a["rgb"], c["rgb"])
        same_depth = (a["depth"] == b["depth"]) | (np.isnan(a["depth"]) & np.isnan(b["depth"]))
        assert same_depth.mean() > 0.999
        assert (a["labels"] == b["labels"]).mean() > 0.999
        close = np.abs(a["depth"] - b["depth"]) <= 1e-3 * np.nan_to_num(b["depth"], nan=1.0)
        assert np.all(same_depth | close)
    window = (slice(37, 141), slice(61, 299))
    part = raster.render_views(
        world, cameras, [everything] * 2, scene=scene, windows=[window, None], one_pass=True
    )
    for name in everything:
        np.testing.assert_array_equal(part[0][name][window], one[0][name][window])
