"""The LiDAR against analytic answers: planes, grazing rays, noise statistics, presets,
mount frames, the renderer object choosing the method, and the grain fill benchmark
placement of seed section 3.1.4.

Scenes are built here from quads (not from ``render.meshes``) except for the placement
test (the empty Brandt 1020XR of the scenario presets) and the cross-check on the default
scene. Tolerances: Open3D casts in float32 (1e-5 relative, ``tests/render/test_raycast``);
the rasterizer's float32 depth carries 1e-4 relative (``tests/render/test_raster``).
"""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from render.depth import DEPTH_RTOL
from render.geometry import Label, MeshPart, SceneGeometry
from render.raster import Rasterizer
from render.raycast import Raycaster
from scenes.world import LidarMountSpec, MountSpec
from sensors.depth_codec import DepthImageOptions
from sensors.lidar import (
    LIDAR_PRESETS,
    R_OPTICAL_LIDAR,
    Lidar,
    LidarSpec,
    PointCloud,
    lidar_preset,
)
from sensors.mounts import mount_pose

OS0_64 = lidar_preset("ouster_os0_64")
#: Range tolerance of the plane tests (the issue: <= 1 mm without noise), m.
PLANE_TOL_M = 1e-3
#: Relative depth tolerance of the rasterizer (float32 depth interpolation).
RASTER_RTOL = 1e-4

FLOAT_BILINEAR = DepthImageOptions(encoding="float", sampling="bilinear")
FLOAT_NEAREST = DepthImageOptions(encoding="float", sampling="nearest")
#: 8-bit packing with α = 100 m, so that no depth in these scenes is lost at α.
WIDE_8BIT = DepthImageOptions(encoding="8bit", sampling="bilinear", alpha_m=100.0, beta_m=1.0)


@pytest.fixture(scope="module")
def rasterizer() -> Rasterizer:
    return Rasterizer()


@pytest.fixture(scope="module")
def raycaster() -> Raycaster:
    return Raycaster()


def _quad(corners: np.ndarray, label: Label = Label.CART) -> MeshPart:
    corners = np.asarray(corners, dtype=np.float64)
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal /= np.linalg.norm(normal)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return MeshPart("quad", label, "metal", corners, faces, np.tile(normal, (4, 1)))


def _rotation(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    y, p, r = (math.radians(a) for a in (yaw_deg, pitch_deg, roll_deg))
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    return rz @ ry @ rx


def _pose(R: np.ndarray, t: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def _scan(lidar: Lidar, method: str, scene: SceneGeometry, options=None, **kwargs) -> PointCloud:
    return lidar.scan(None, method, scene=scene, options=options, **kwargs)  # type: ignore[arg-type]


# -- a plane in front ---------------------------------------------------------------------

#: Distance of the plane from the LiDAR along its +x, m.
PLANE_D = 4.0
PLANE_POSE = _pose(_rotation(20.0, 10.0, 5.0), (0.3, -0.2, 1.1))


def _plane_scene(distance: float = PLANE_D, half_size: float = 400.0) -> SceneGeometry:
    """A square facing the LiDAR of PLANE_POSE, ``distance`` along its +x."""
    R, t = PLANE_POSE[:3, :3], PLANE_POSE[:3, 3]
    x, y, z = R[:, 0], R[:, 1], R[:, 2]
    c = t + distance * x
    s = half_size
    corners = [c - s * y - s * z, c - s * y + s * z, c + s * y + s * z, c + s * y - s * z]
    return SceneGeometry([_quad(np.array(corners))])


def _plane_ranges(spec: LidarSpec, distance: float = PLANE_D) -> np.ndarray:
    """(n,) true range of every beam to the plane (NaN away from it)."""
    d = spec.directions().reshape(-1, 3)
    with np.errstate(divide="ignore"):
        return np.where(d[:, 0] > 1e-9, distance / d[:, 0], np.nan)


def _in_limits(spec: LidarSpec, r: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return (r >= spec.min_range_m) & (r <= spec.max_range_m)


def _near_limits(spec: LidarSpec, r: np.ndarray, margin: float) -> np.ndarray:
    """True for ranges within a relative ``margin`` of either range limit."""
    with np.errstate(invalid="ignore"):
        return (np.abs(r / spec.min_range_m - 1) < margin) | (
            np.abs(r / spec.max_range_m - 1) < margin
        )


@pytest.mark.parametrize(
    ("method", "options", "tol_m"),
    [
        ("raycast", None, PLANE_TOL_M),
        ("depth_images", FLOAT_BILINEAR, PLANE_TOL_M),
        # Per pixel the packing is within β/510 in depth; range = depth / cos, cos >= 1/2.
        ("depth_images", WIDE_8BIT, 1.0 / 255 + PLANE_TOL_M),
    ],
    ids=["raycast", "depth_float_bilinear", "depth_8bit_bilinear"],
)
def test_plane_returns_the_plane_with_rings_at_the_spec_angles(
    method: str, options, tol_m: float, rasterizer: Rasterizer, raycaster: Raycaster
) -> None:
    lidar = Lidar(OS0_64, PLANE_POSE)
    cloud = _scan(
        lidar,
        method,
        _plane_scene(),
        options,
        ideal=True,
        rasterizer=rasterizer,
        raycaster=raycaster,
    )
    expected = _plane_ranges(OS0_64)
    should = _in_limits(OS0_64, expected)
    edge = _near_limits(OS0_64, expected, 1e-4)
    assert np.array_equal(cloud.valid[~edge], should[~edge])
    v = cloud.valid
    assert v.sum() > 0.4 * len(cloud)
    assert np.max(np.abs(cloud.range_m[v] - expected[v])) <= tol_m
    # The points lie on the plane x = D of the LiDAR frame ...
    assert np.max(np.abs(cloud.xyz[v, 0] - PLANE_D)) <= tol_m
    # ... along their beams: rings at the spec's elevations, columns at its azimuths.
    xyz = cloud.xyz[v].astype(np.float64)
    elevation = np.arcsin(xyz[:, 2] / np.linalg.norm(xyz, axis=1))
    azimuth = np.arctan2(xyz[:, 1], xyz[:, 0])
    assert np.max(np.abs(elevation - OS0_64.elevation_rad()[cloud.ring[v]])) < 1e-5
    assert np.max(np.abs(azimuth - cloud.azimuth_rad[v])) < 1e-5
    assert np.all(cloud.label[v] == Label.CART)
    # The plane in the world frame.
    world = cloud.to_world(PLANE_POSE)[v]
    normal = PLANE_POSE[:3, 0]
    assert np.max(np.abs((world - PLANE_POSE[:3, 3]) @ normal - PLANE_D)) <= tol_m


def test_plane_nearest_sampling_returns_pixel_points_on_the_plane(
    rasterizer: Rasterizer,
) -> None:
    """The seed's nearest-pixel resampling: each point is the nearest pixel's
    back-projection (Eq. 3.24), on the plane, within half a pixel's diagonal of its beam."""
    lidar = Lidar(OS0_64, PLANE_POSE)
    cloud = _scan(
        lidar, "depth_images", _plane_scene(), FLOAT_NEAREST, ideal=True, rasterizer=rasterizer
    )
    expected = _plane_ranges(OS0_64)
    edge = _near_limits(OS0_64, expected, 0.3)  # the pixel's range differs from the beam's
    should = _in_limits(OS0_64, expected)
    assert np.array_equal(cloud.valid[~edge], should[~edge])
    v = cloud.valid
    xyz = cloud.xyz[v].astype(np.float64)
    assert np.max(np.abs(xyz[:, 0] - PLANE_D)) <= RASTER_RTOL * np.max(cloud.range_m[v])
    beams = OS0_64.directions().reshape(-1, 3)[v]
    off = np.arccos(np.clip(np.sum(beams * xyz, axis=1) / np.linalg.norm(xyz, axis=1), -1, 1))
    f = FLOAT_NEAREST.px_per_deg * 180.0 / math.pi
    assert np.max(off) <= math.hypot(0.5, 0.5) / f + 1e-6


# -- grazing rays -------------------------------------------------------------------------

GROUND_H = 1.0
#: Rings: horizontal, just below (ground at 1.1 km), 1° (57 m), 10°, 45° down.
GRAZING = LidarSpec(
    "grazing", (0.0, -0.05, -1.0, -10.0, -45.0), 720, min_range_m=0.5, max_range_m=100.0
)


@pytest.mark.parametrize(
    ("method", "options"),
    [
        ("raycast", None),
        ("depth_images", FLOAT_BILINEAR),
        ("depth_images", FLOAT_NEAREST),
        ("depth_images", WIDE_8BIT),
    ],
    ids=["raycast", "depth_float_bilinear", "depth_float_nearest", "depth_8bit_bilinear"],
)
def test_grazing_rays_do_not_blow_up(
    method: str, options, rasterizer: Rasterizer, raycaster: Raycaster
) -> None:
    s = 2000.0
    ground = _quad(np.array([[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]]), Label.GROUND)
    lidar = Lidar(GRAZING, _pose(np.eye(3), (0.0, 0.0, GROUND_H)))
    cloud = _scan(
        lidar,
        method,
        SceneGeometry([ground]),
        options,
        ideal=True,
        rasterizer=rasterizer,
        raycaster=raycaster,
    )
    v = cloud.valid
    assert np.all(np.isfinite(cloud.xyz[v]))
    assert np.all(np.isnan(cloud.xyz[~v]))
    assert np.all(cloud.range_m[v] <= GRAZING.max_range_m)
    rings = cloud.ring.reshape(cloud.shape)[:, 0]
    assert rings.tolist() == [0, 1, 2, 3, 4]
    per_ring = v.reshape(cloud.shape)
    # Parallel to the ground, and hitting it beyond max range: no returns at all.
    assert not per_ring[0].any()
    assert not per_ring[1].any()
    assert per_ring[2:].all()
    # Every return lies on the ground (8-bit: to within its range quantisation, below).
    packed = method == "depth_images" and options.encoding == "8bit"
    assert np.max(np.abs(cloud.xyz[v, 2] + GROUND_H)) <= (2.0 / 255 if packed else 1e-3)
    if method == "depth_images" and options.sampling == "nearest":
        return  # points at the pixels' angles: the range is not the beam's
    expected = GROUND_H / np.sin(-GRAZING.elevation_rad())[cloud.ring[v]]
    err = np.abs(cloud.range_m[v] - expected)
    if method == "raycast":
        assert np.max(err / expected) < 1e-5
    elif options.encoding == "float":
        assert np.max(err / expected) < RASTER_RTOL
    else:
        # β/510 per pixel, amplified by the depth ratio across a pixel at 1° and 1/cos.
        assert np.max(err) <= 2.0 / 255


# -- noise and dropout -------------------------------------------------------------------


NOISY = OS0_64.with_range_noise(0.01, 0.004)


def test_noise_sigma_bias_and_dropout_are_recovered(raycaster: Raycaster) -> None:
    from dataclasses import replace

    spec = replace(NOISY, range_bias_m=0.003, dropout=0.2)
    lidar = Lidar(spec, PLANE_POSE)
    scene = _plane_scene()
    clean = _scan(lidar, "raycast", scene, ideal=True, raycaster=raycaster)
    noisy = _scan(lidar, "raycast", scene, rng=np.random.default_rng(1234), raycaster=raycaster)
    n_clean = int(clean.valid.sum())
    both = clean.valid & noisy.valid
    assert not np.any(noisy.valid & ~clean.valid)
    dropped = 1.0 - both.sum() / n_clean
    assert abs(dropped - 0.2) < 4.0 * math.sqrt(0.2 * 0.8 / n_clean)
    r = clean.range_m[both].astype(np.float64)
    residual = noisy.range_m[both].astype(np.float64) - r
    z = (residual - spec.range_bias_m) / spec.sigma_m(r)
    n = len(z)
    assert abs(z.mean()) < 4.0 / math.sqrt(n)
    assert abs(z.std() - 1.0) < 4.0 / math.sqrt(2.0 * n)
    assert abs(np.mean(np.abs(z) < 1.0) - 0.6827) < 4.0 * math.sqrt(0.22 / n)
    # σ(d) = a + b·d: the spread at near and far ranges, each against its own σ.
    for lo, hi in ((4.0, 6.0), (10.0, 16.0), (25.0, 50.0)):
        band = (r >= lo) & (r < hi)
        rms = np.sqrt(np.mean((residual[band] - spec.range_bias_m) ** 2))
        spread = rms / np.sqrt(np.mean(spec.sigma_m(r[band]) ** 2))
        assert abs(spread - 1.0) < 4.0 / math.sqrt(2.0 * band.sum()), (lo, hi)
    # Noise is along the ray: the noisy point is on its beam.
    xyz = noisy.xyz[both].astype(np.float64)
    beams = spec.directions().reshape(-1, 3)[both]
    assert np.max(np.abs(xyz / np.linalg.norm(xyz, axis=1, keepdims=True) - beams)) < 1e-6


@pytest.mark.parametrize("method", ["raycast", "depth_images"])
def test_noisy_scans_are_deterministic(
    method: str, rasterizer: Rasterizer, raycaster: Raycaster
) -> None:
    from dataclasses import replace

    lidar = Lidar(replace(NOISY, dropout=0.1), PLANE_POSE)
    scene = _plane_scene()
    clouds = [
        _scan(
            lidar,
            method,
            scene,
            rng=np.random.default_rng(7),
            rasterizer=rasterizer,
            raycaster=raycaster,
        )
        for _ in range(2)
    ]
    for name in ("xyz", "range_m", "label", "valid"):
        a, b = getattr(clouds[0], name), getattr(clouds[1], name)
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f"{method}: {name}"


# -- the renderer object chooses the method -----------------------------------------------

CLOUD_FIELDS = ("xyz", "range_m", "azimuth_rad", "elevation_rad", "ring", "label", "valid")


def _same_bytes(a: PointCloud, b: PointCloud) -> bool:
    return a.shape == b.shape and all(
        getattr(a, f).dtype == getattr(b, f).dtype
        and getattr(a, f).tobytes() == getattr(b, f).tobytes()
        for f in CLOUD_FIELDS
    )


@pytest.mark.parametrize("method", ["raycast", "depth_images"])
def test_a_renderer_object_scans_as_its_method_name_does(
    method: str, rasterizer: Rasterizer, raycaster: Raycaster
) -> None:
    """``renderer=`` a Raycaster is the ``"raycast"`` scan and a Rasterizer the
    ``"depth_images"`` scan, bit for bit and with the same noise from the same rng state,
    whether the method is also named, the renderer passed by its old keyword, or the
    LiDAR's own."""
    from dataclasses import replace

    lidar = Lidar(replace(NOISY, dropout=0.1), PLANE_POSE)
    scene = _plane_scene()
    fresh = Raycaster() if method == "raycast" else Rasterizer()

    def scan(*args, **kwargs) -> PointCloud:
        return lidar.scan(None, *args, rng=np.random.default_rng(7), scene=scene, **kwargs)

    by_name = scan(method, rasterizer=rasterizer, raycaster=raycaster)
    by_object = scan(renderer=fresh)
    assert _same_bytes(by_name, by_object)
    assert by_name.valid.sum() > 0.25 * len(by_name)
    assert _same_bytes(by_name, scan(method, renderer=fresh))
    assert _same_bytes(by_name, scan(method))
    if isinstance(fresh, Raycaster):
        assert fresh.builds == 1
    else:
        assert fresh.last_frame is not None
        assert fresh.last_frame.outputs == ("depth", "labels")


def test_depth_images_rendered_by_the_raycaster_are_exact_images(
    rasterizer: Rasterizer, raycaster: Raycaster
) -> None:
    """``"depth_images"`` given a Raycaster: the seed's steps 2-4 on exact depth images.
    On the plane they return the plane, and the rasterizer's depth-image scan agrees with
    them to its depth precision (``render.depth.DEPTH_RTOL``)."""
    lidar = Lidar(OS0_64, PLANE_POSE)
    scene = _plane_scene()
    exact = lidar.scan(
        None, "depth_images", renderer=raycaster, ideal=True, scene=scene, options=FLOAT_BILINEAR
    )
    raster = lidar.scan(None, renderer=rasterizer, ideal=True, scene=scene, options=FLOAT_BILINEAR)
    expected = _plane_ranges(OS0_64)
    edge = _near_limits(OS0_64, expected, 1e-4)
    assert np.array_equal(exact.valid[~edge], raster.valid[~edge])
    v = exact.valid & raster.valid
    assert v.sum() > 0.4 * len(exact)
    assert np.max(np.abs(exact.range_m[v] - expected[v])) <= PLANE_TOL_M
    np.testing.assert_allclose(raster.range_m[v], exact.range_m[v], rtol=DEPTH_RTOL)
    assert np.array_equal(exact.label[v], raster.label[v])


def test_renderer_arguments_are_checked(rasterizer: Rasterizer, raycaster: Raycaster) -> None:
    lidar = Lidar(OS0_64, PLANE_POSE)
    scene = _plane_scene()
    with pytest.raises(ValueError, match="method='raycast' needs a renderer that casts rays"):
        lidar.scan(None, "raycast", renderer=rasterizer, ideal=True, scene=scene)
    with pytest.raises(ValueError, match="not both"):
        lidar.scan(None, renderer=raycaster, raycaster=raycaster, ideal=True, scene=scene)
    with pytest.raises(TypeError, match="DepthRenderer"):
        lidar.scan(None, renderer=object(), ideal=True, scene=scene)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="did you mean 'raycast'"):
        lidar.scan(None, "raycats", ideal=True, scene=scene)  # type: ignore[arg-type]


def test_ideal_skips_noise_and_rng_is_required_otherwise(raycaster: Raycaster) -> None:
    scene = _plane_scene()
    clean = _scan(
        Lidar(OS0_64.with_range_noise(0.0), PLANE_POSE), "raycast", scene, raycaster=raycaster
    )
    ideal = _scan(Lidar(NOISY, PLANE_POSE), "raycast", scene, ideal=True, raycaster=raycaster)
    assert np.array_equal(clean.range_m, ideal.range_m, equal_nan=True)
    with pytest.raises(ValueError, match=r"rng must be a numpy\.random\.Generator"):
        _scan(Lidar(NOISY, PLANE_POSE), "raycast", scene, raycaster=raycaster)


# -- the point cloud, presets, specs, mounts, cameras -------------------------------------


def test_point_cloud_fields(raycaster: Raycaster) -> None:
    cloud = _scan(
        Lidar(OS0_64, PLANE_POSE), "raycast", _plane_scene(), ideal=True, raycaster=raycaster
    )
    n = OS0_64.points_per_revolution
    assert len(cloud) == n == 65536
    assert cloud.shape == (64, 1024)
    for name, dtype, shape in [
        ("xyz", np.float32, (n, 3)),
        ("range_m", np.float32, (n,)),
        ("azimuth_rad", np.float32, (n,)),
        ("elevation_rad", np.float32, (n,)),
        ("ring", np.uint16, (n,)),
        ("label", np.uint8, (n,)),
        ("valid", np.bool_, (n,)),
    ]:
        array = getattr(cloud, name)
        assert array.dtype == dtype, name
        assert array.shape == shape, name
    # Ring-major order: a (channels, columns) range image.
    assert np.array_equal(cloud.ring.reshape(cloud.shape)[:, 0], np.arange(64))
    assert np.allclose(cloud.azimuth_rad.reshape(cloud.shape)[0], OS0_64.azimuth_rad())
    assert np.all(np.isnan(cloud.range_m[~cloud.valid]))
    assert np.all(cloud.label[~cloud.valid] == Label.SKY)
    with pytest.raises(ValueError, match="T_world_sensor"):
        cloud.to_world(np.eye(3))


@pytest.mark.parametrize("name", sorted(LIDAR_PRESETS))
def test_presets(name: str) -> None:
    """Vendor patterns: uniform beams over the published vertical field of view."""
    channels, fov_deg, columns = {
        "ouster_os0_64": (64, 90.0, 1024),
        "ouster_os0_128": (128, 90.0, 1024),
        "velodyne_vlp16": (16, 30.0, 1800),
    }[name]
    spec = lidar_preset(name)
    assert spec.channels == channels
    assert spec.azimuth_samples == columns
    assert spec.hfov_deg == 360.0
    assert spec.rate_hz == 10.0
    elev = np.asarray(spec.elevation_deg)
    assert elev[0] == pytest.approx(fov_deg / 2)
    assert elev[-1] == pytest.approx(-fov_deg / 2)
    assert np.allclose(np.diff(elev), -fov_deg / (channels - 1), atol=1e-9)
    assert spec.points_per_second == channels * columns * 10
    d = spec.directions()
    assert d.shape == (channels, columns, 3)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0)
    az = spec.azimuth_rad()
    assert np.allclose(np.diff(az), 2 * math.pi / columns)
    assert az[0] > -math.pi
    assert az[-1] < math.pi
    assert spec.has_errors
    assert 0 < spec.min_range_m < spec.max_range_m


def test_unknown_preset() -> None:
    with pytest.raises(ValueError, match="preset must be one of"):
        lidar_preset("ouster_os9")


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"elevation_deg": ()}, "elevation_deg"),
        ({"elevation_deg": (10.0, 95.0)}, "elevation_deg"),
        ({"azimuth_samples": 0}, "azimuth_samples"),
        ({"azimuth_samples": 10.5}, "azimuth_samples"),
        ({"hfov_deg": 0.0}, "hfov_deg"),
        ({"hfov_deg": 361.0}, "hfov_deg"),
        ({"min_range_m": -1.0}, "min_range_m"),
        ({"max_range_m": 0.2}, "max_range_m"),
        ({"range_noise_m": -0.1}, "range_noise_m"),
        ({"range_noise_per_m": float("nan")}, "range_noise_per_m"),
        ({"dropout": 1.0}, "dropout"),
        ({"rate_hz": 0.0}, "rate_hz"),
    ],
)
def test_spec_rejects_bad_values(kwargs: dict, name: str) -> None:
    base = {"name": "x", "elevation_deg": (0.0,), "azimuth_samples": 8}
    with pytest.raises(ValueError, match=name):
        LidarSpec(**{**base, **kwargs})


def test_from_mount_spec_overrides_noise() -> None:
    entry = LidarMountSpec(name="l", preset="velodyne_vlp16", range_noise_m=0.05)
    lidar = Lidar.from_mount_spec(entry)
    assert lidar.spec.range_noise_m == 0.05
    assert lidar.spec.range_noise_per_m == 0.0
    kept = Lidar.from_mount_spec(LidarMountSpec(preset="ouster_os0_64"))
    assert kept.spec == OS0_64
    with pytest.raises(ValueError, match="preset"):
        Lidar.from_mount_spec(LidarMountSpec(preset="nope"))


def test_lidar_frame_is_the_mount_optical_frame_turned_to_x_forward() -> None:
    world = types.SimpleNamespace(T_world_combine=np.eye(4), T_world_cart=np.eye(4))
    mount = MountSpec(kind="world", xyz_m=(1.0, 2.0, 3.0), yaw_deg=30.0, pitch_deg=20.0)
    T = Lidar(OS0_64, mount).pose(world)  # type: ignore[arg-type]
    optical = mount_pose(mount, world)  # type: ignore[arg-type]
    assert np.allclose(T[:3, 0], optical[:3, 2])  # LiDAR x = optical axis
    assert np.allclose(T[:3, 1], -optical[:3, 0])  # LiDAR y = left = −x_optical
    assert np.allclose(T[:3, 2], -optical[:3, 1])  # LiDAR z = up = −y_optical
    assert np.allclose(T[:3, 3], (1.0, 2.0, 3.0))
    assert np.allclose(optical[:3, :3] @ R_OPTICAL_LIDAR, T[:3, :3])
    # An unrotated mount: the LiDAR's axes are the parent frame's.
    level = Lidar(OS0_64, MountSpec(kind="world")).pose(world)  # type: ignore[arg-type]
    assert np.allclose(level[:3, :3], np.eye(3))
    with pytest.raises(ValueError, match="mount must be"):
        Lidar(OS0_64, np.eye(3))


@pytest.mark.parametrize(("hfov_deg", "cameras"), [(360.0, 4), (200.0, 3), (60.0, 1)])
def test_virtual_cameras_cover_every_beam(hfov_deg: float, cameras: int) -> None:
    from dataclasses import replace

    spec = replace(OS0_64, hfov_deg=hfov_deg, azimuth_samples=256)
    T = PLANE_POSE
    cams = Lidar(spec, T).virtual_cameras(None)
    assert len(cams) == cameras
    points = T[:3, 3] + 5.0 * spec.directions().reshape(-1, 3) @ T[:3, :3].T
    inside = np.zeros(len(points), dtype=bool)
    for cam in cams:
        # Optical axes level in the LiDAR frame: image rows run along elevation.
        assert abs(float(cam.T_world_cam[:3, 2] @ T[:3, 2])) < 1e-12
        uv, depth = cam.project(points)
        with np.errstate(invalid="ignore"):
            inside |= (
                (depth > 0)
                & (uv[:, 0] >= 1.0 - 1e-9)
                & (uv[:, 0] <= cam.width - 2.0 + 1e-9)
                & (uv[:, 1] >= 1.0 - 1e-9)
                & (uv[:, 1] <= cam.height - 2.0 + 1e-9)
            )
    assert inside.all()


def test_depth_images_refuse_steep_beams_that_raycast_handles(raycaster: Raycaster) -> None:
    steep = LidarSpec("steep", (0.0, -85.0), 64)
    lidar = Lidar(steep, _pose(np.eye(3), (0.0, 0.0, 1.0)))
    s = 50.0
    scene = SceneGeometry([_quad(np.array([[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]]))])
    with pytest.raises(ValueError, match="method='raycast'"):
        _scan(lidar, "depth_images", scene, ideal=True)
    cloud = _scan(lidar, "raycast", scene, ideal=True, raycaster=raycaster)
    assert cloud.valid.reshape(cloud.shape)[1].all()


def test_bad_arguments_are_named() -> None:
    lidar = Lidar(OS0_64, PLANE_POSE)
    with pytest.raises(ValueError, match="method must be one of"):
        _scan(lidar, "pathtrace", _plane_scene(), ideal=True)
    with pytest.raises(ValueError, match="scene"):
        lidar.scan(None, "raycast", ideal=True)
    with pytest.raises(ValueError, match="sampling"):
        DepthImageOptions(sampling="cubic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="px_per_deg"):
        DepthImageOptions(px_per_deg=0.0)
    with pytest.raises(ValueError, match="px_per_deg"):
        lidar.virtual_cameras(None, DepthImageOptions(px_per_deg=200.0))


# -- the grain fill benchmark placement (seed section 3.1.4) ------------------------------

#: Seed section 3.1.4: 1.12 m above the cart's rim, viewing angle 65°.
ABOVE_RIM_M = 1.12
VIEW_PITCH_DEG = 65.0


@pytest.fixture(scope="module")
def empty_brandt(tmp_path_factory: pytest.TempPathFactory):
    import scenes
    from render.meshes import build_scene

    path = tmp_path_factory.mktemp("brandt") / "empty_brandt.yaml"
    path.write_text(
        "extends: default\ncart: brandt_1020xr\nduration_s: 10.0\nunload: {start_s: 100.0}\n"
    )
    world = scenes.load_scenario(path).world_at(0.0)
    assert world.cart.name == "Brandt 1020XR"
    assert world.flow_m3s == 0.0
    return world, build_scene(world, None)


def _cell_counts(world, lidar: Lidar, cloud: PointCloud, shape: tuple[int, int]) -> np.ndarray:
    """Returns from inside the cart (below the rim) per cell of a grid of ``shape`` over the
    cart interior."""
    cart = world.cart
    T_cart_world = np.linalg.inv(world.T_world_cart)
    p = cloud.to_world(lidar.pose(world))[cloud.valid]
    p = p @ T_cart_world[:3, :3].T + T_cart_world[:3, 3]
    nx, ny = shape
    ix = np.floor((p[:, 0] / cart.length_m + 0.5) * nx).astype(int)
    iy = np.floor((p[:, 1] / cart.width_m + 0.5) * ny).astype(int)
    inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny) & (p[:, 2] <= cart.depth_m)
    counts = np.zeros(shape, dtype=int)
    np.add.at(counts, (ix[inside], iy[inside]), 1)
    return counts


@pytest.mark.parametrize(
    ("preset", "shape"),
    [
        ("ouster_os0_64", (39, 19)),  # 16.9 × 17.4 cm cells
        ("ouster_os0_64", (32, 18)),  # the IPM grid
        ("ouster_os0_128", (77, 38)),  # the fill model's 8.5 cm cells
    ],
)
def test_benchmark_placement_sees_every_interior_cell(
    empty_brandt, raycaster: Raycaster, preset: str, shape: tuple[int, int]
) -> None:
    """The LiDAR above the inner face of the cart's near side wall, 1.12 m above the rim,
    looking across at 65° below the horizon: one revolution puts a return in every cell.

    The seed gives the height and the angle, not the lateral position; directly above the
    wall nothing of the interior is hidden. The OS0-64's rings (1.43° apart) reach the far
    floor about 17 cm apart, so its grid is 17 cm (and the 32 × 18 IPM grid); the
    fill model's 8.5 cm cells need the OS0-128's 0.71°.
    """
    world, scene = empty_brandt
    cart = world.cart
    mount = MountSpec(
        kind="cart",
        xyz_m=(0.0, -0.5 * cart.width_m, cart.depth_m + ABOVE_RIM_M),
        yaw_deg=90.0,
        pitch_deg=VIEW_PITCH_DEG,
    )
    lidar = Lidar(lidar_preset(preset), mount)
    cloud = lidar.scan(world, "raycast", ideal=True, scene=scene, raycaster=raycaster)
    counts = _cell_counts(world, lidar, cloud, shape)
    empty = np.argwhere(counts == 0)
    assert len(empty) == 0, f"{len(empty)} of {counts.size} cells without a return: {empty[:8]}"


def test_a_mount_outside_the_wall_hides_a_strip_along_it(
    empty_brandt, raycaster: Raycaster
) -> None:
    """0.25 m outside the inner face (as ``default.yaml`` puts its LiDAR) the near wall
    hides the floor within 0.25 · depth / 1.12 = 0.38 m of it, and nothing else."""
    world, scene = empty_brandt
    cart = world.cart
    offset = 0.25
    mount = MountSpec(
        kind="cart",
        xyz_m=(0.0, -0.5 * cart.width_m - offset, cart.depth_m + ABOVE_RIM_M),
        yaw_deg=90.0,
        pitch_deg=VIEW_PITCH_DEG,
    )
    lidar = Lidar(OS0_64, mount)
    cloud = lidar.scan(world, "raycast", ideal=True, scene=scene, raycaster=raycaster)
    shape = (32, 18)
    empty = np.argwhere(_cell_counts(world, lidar, cloud, shape) == 0)
    strip_m = offset * cart.depth_m / ABOVE_RIM_M
    cell_y = cart.width_m / shape[1]
    assert len(empty) > 0
    # Every empty cell starts within the hidden strip along the near (−y) wall.
    assert np.all(empty[:, 1] * cell_y < strip_m)


# -- depth images held to the raycast on the default scene --------------------------------


def test_depth_images_agree_with_raycast_on_the_default_scene() -> None:
    """The quick benchmark run: every method's figures, and the depth-image methods held
    to the exact raycast on the default scene (auger pouring into the Parker 1348)."""
    from benchmark import lidar as bench

    figures = bench.run(quick=True)
    assert figures["points_per_revolution"] == 65536
    assert figures["points_per_s_best"] == max(m["points_per_s"] for m in figures["methods"])
    by_name = {m["name"]: m for m in figures["methods"]}
    assert set(by_name) == {"raycast"} | {
        f"depth_images {e} {s} 3px/deg" for e in ("8bit", "float") for s in ("nearest", "bilinear")
    }
    for m in figures["methods"]:
        assert math.isfinite(m["points_per_s"]), m["name"]
        assert m["points_per_s"] > 0, m["name"]
    exact = by_name["depth_images float bilinear 3px/deg"]
    assert exact["median_err_m"] < 1e-3
    assert exact["returns_vs_raycast"] > 0.99
    packed = by_name["depth_images 8bit bilinear 3px/deg"]
    assert packed["median_err_m"] < 1.0 / 255
    # α = 10 m: everything the cart LiDAR sees beyond 10 m of depth is lost.
    assert 0.5 < packed["returns_vs_raycast"] < 0.99
