"""The Open3D raycaster against analytic answers (no rasterizer needed).

Tolerances: Open3D casts in float32, in a local frame centred on the scene (whole metres),
so a hit distance of a few metres carries ~1e-7 relative rounding from the ray origin and
direction and a few ulp from Embree's intersection arithmetic. ``REL_TOL`` = 1e-5 is
about 100 float32 ulp, far below any modelling error, far above the rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import example, given, settings
from hypothesis import strategies as st

from render.geometry import Label, MeshPart, SceneGeometry
from render.raycast import SUPPORTED_OUTPUTS, Raycaster, RayHits
from sensors.camera import PinholeCamera

#: Relative depth tolerance of a float32 cast (see the module docstring).
REL_TOL = 1e-5


def _part(
    name: str, mesh: trimesh.Trimesh, label: Label = Label.CART, material: str = "metal"
) -> MeshPart:
    return MeshPart(
        name=name,
        label=label,
        material=material,
        vertices=mesh.vertices,
        faces=mesh.faces,
        normals=mesh.vertex_normals,
    )


def _quad(corners: np.ndarray, name: str = "plane", label: Label = Label.GROUND) -> MeshPart:
    """Two triangles over four corners (4, 3) given counter-clockwise."""
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal = normal / np.linalg.norm(normal)
    return MeshPart(name, label, "soil", corners, faces, np.tile(normal, (4, 1)))


def _rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def _world_rays(camera: PinholeCamera) -> np.ndarray:
    """(H, W, 3) float64 world directions, camera z = 1."""
    return camera.pixel_rays_cam() @ camera.T_world_cam[:3, :3].T


def test_camera_inside_closed_box_sees_analytic_depth_everywhere() -> None:
    # Box corners on whole metres so its float32 vertices are exact, 200 m from the world
    # origin (where the combine is after ~2 min) to exercise the local casting frame.
    centre = np.array([200.0, -3.0, 1.0])
    extents = np.array([4.0, 3.0, 2.0])
    box = trimesh.creation.box(extents=extents, transform=_pose(np.eye(3), centre))
    box.invert()  # faces point inward, towards the camera
    scene = SceneGeometry([_part("box", box, Label.CART)])
    T = _pose(_rotation(0.4, 0.3, -0.2), centre + np.array([0.7, -0.4, 0.3]))
    camera = PinholeCamera.from_hfov(160, 120, 120.0, T)

    out = Raycaster().render(None, camera, scene=scene)

    d = _world_rays(camera)
    o = T[:3, 3]
    lo, hi = centre - 0.5 * extents, centre + 0.5 * extents
    with np.errstate(divide="ignore"):
        t_axes = np.where(d > 0, (hi - o) / d, (lo - o) / d)
    t_axes = np.where(d == 0, np.inf, t_axes)
    expected = t_axes.min(axis=-1)
    assert out["depth"].dtype == np.float32
    assert out["depth"].shape == (120, 160)
    np.testing.assert_allclose(out["depth"], expected, rtol=REL_TOL, atol=0)
    assert out["labels"].dtype == np.uint8
    assert np.all(out["labels"] == Label.CART)


def test_camera_inside_box_normals_face_the_camera() -> None:
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    box.invert()
    scene = SceneGeometry([_part("box", box)])
    rng = np.random.default_rng(3)
    d = rng.normal(size=(500, 3))
    o = rng.uniform(-0.5, 0.5, size=(500, 3))
    hits = Raycaster().cast(o, d, scene)
    assert np.all(hits.hit)
    cos = np.sum(hits.normal * d, axis=1) / np.linalg.norm(d, axis=1)
    assert np.all(cos < 0), "inward faces must have normals against the ray"
    np.testing.assert_allclose(np.linalg.norm(hits.normal, axis=1), 1.0, atol=1e-6)
    # The hit is on the wall the normal belongs to.
    p = o + hits.t[:, None] * d
    wall = np.argmax(np.abs(hits.normal), axis=1)
    np.testing.assert_allclose(np.abs(p[np.arange(500), wall]), 1.0, atol=1e-5)


def test_plane_at_known_distance_fills_the_image_with_that_depth() -> None:
    distance = 7.25
    # Camera looks along world +y from (30, 40, 2); plane y = 40 + distance.
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # x→x, y→-z, z→y
    o = np.array([30.0, 40.0, 2.0])
    camera = PinholeCamera.from_hfov(96, 64, 90.0, _pose(R, o))
    half = 50.0
    y = o[1] + distance
    corners = np.array(
        [
            [o[0] - half, y, -half],
            [o[0] + half, y, -half],
            [o[0] + half, y, half],
            [o[0] - half, y, half],
        ]
    )
    scene = SceneGeometry([_quad(corners[::-1].copy(), label=Label.GROUND)])

    out = Raycaster().render(None, camera, scene=scene)

    np.testing.assert_allclose(out["depth"], distance, rtol=REL_TOL, atol=0)
    assert np.all(out["labels"] == Label.GROUND)


@settings(max_examples=25, deadline=None)
@example(yaw=0.5, pitch=1.0, roll=0.0, tilt=0.5, azimuth=0.5, distance=0.5)
@given(
    yaw=st.floats(-math.pi, math.pi),
    pitch=st.floats(-1.2, 1.2),
    roll=st.floats(-math.pi, math.pi),
    tilt=st.floats(0.0, 0.6),
    azimuth=st.floats(-math.pi, math.pi),
    distance=st.floats(0.5, 40.0),
)
def test_tilted_plane_gives_analytic_per_pixel_depth(
    yaw: float, pitch: float, roll: float, tilt: float, azimuth: float, distance: float
) -> None:
    R = _rotation(yaw, pitch, roll)
    o = np.array([150.0, -20.0, 3.0])
    camera = PinholeCamera.from_hfov(64, 48, 80.0, _pose(R, o))
    # Plane through the point `distance` along the optical axis, its normal tilted from the
    # axis by `tilt` rad. The corner rays are 46° off the axis, so up to 34° of tilt the
    # plane meets every ray within ~5.1 `distance`; it is 12 `distance` wide each way
    # (kept small: float32 vertices far out would move the plane by their rounding).
    z_axis, x_axis, y_axis = R[:, 2], R[:, 0], R[:, 1]
    n = -(
        math.cos(tilt) * z_axis
        + math.sin(tilt) * (math.cos(azimuth) * x_axis + math.sin(azimuth) * y_axis)
    )
    p0 = o + distance * z_axis
    u = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    half = 12.0 * distance
    corners = np.array(
        [p0 + half * (a * u + b * w) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    )
    scene = SceneGeometry([_quad(corners)])

    out = Raycaster().render(None, camera, scene=scene)

    d = _world_rays(camera)
    denom = d @ n
    expected = np.where(denom < 0, ((p0 - o) @ n) / np.where(denom < 0, denom, 1.0), np.nan)
    hit = np.isfinite(expected) & (expected > 0)
    assert np.all(hit), "the plane spans the view by construction"
    # The quad's vertices are float32 in the world frame: each coordinate is off by up to
    # half its spacing (7.6e-6 m at 150 m), so the surface sits up to √3 times that from the
    # exact plane, and a ray meeting it at incidence θ reads up to that / cos θ farther or
    # nearer (a convex combination of the vertices moves no more than they do).
    vertex_error_m = math.sqrt(3.0) * 0.5 * float(np.spacing(np.float32(np.abs(corners).max())))
    cos_incidence = np.abs(denom) / np.linalg.norm(d, axis=-1)
    bound = REL_TOL * expected + vertex_error_m / cos_incidence
    err = np.abs(out["depth"] - expected)
    assert np.all(err <= bound), f"worst excess {np.max(err - bound):.3e} m"


def test_hit_points_project_back_onto_their_pixel_centres() -> None:
    """The ray of pixel (u, v) goes through the pixel centre at integer (u, v), row 0 on
    top: hit points project back there with the camera's own ``project``."""
    rng = np.random.default_rng(11)
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=3.0)
    sphere.apply_translation([120.0, 8.0, 2.0])
    scene = SceneGeometry([_part("s", sphere)])
    R = _rotation(0.1, 0.2, 0.05)
    T = _pose(R, np.array([120.0, 8.0, 2.0]) - 9.0 * R[:, 2])
    camera = PinholeCamera(210.0, 190.0, 40.3, 33.7, 80, 60, T, skew=1.5)
    depth = Raycaster().render(None, camera, outputs=("depth",), scene=scene)["depth"]
    v, u = np.nonzero(np.isfinite(depth))
    assert len(u) > 500
    pick = rng.choice(len(u), 300, replace=False)
    u, v = u[pick], v[pick]
    d = _world_rays(camera)[v, u]
    points = T[:3, 3] + depth[v, u, None].astype(np.float64) * d
    uv, z = camera.project(points)
    np.testing.assert_allclose(uv[:, 0], u, atol=1e-3)
    np.testing.assert_allclose(uv[:, 1], v, atol=1e-3)
    np.testing.assert_allclose(z, depth[v, u], rtol=1e-6)


def _ray_sphere(o: np.ndarray, d: np.ndarray, c: np.ndarray, r: float) -> np.ndarray:
    """(n,) float64 first t >= 0 of o + t d on the sphere |x - c| = r; inf if none."""
    oc = o - c
    a = np.sum(d * d, axis=1)
    b = np.sum(oc * d, axis=1)
    cc = np.sum(oc * oc, axis=1) - r * r
    disc = b * b - a * cc
    sq = np.sqrt(np.maximum(disc, 0.0))
    t0 = (-b - sq) / a
    t1 = (-b + sq) / a
    t = np.where(t0 >= 0, t0, t1)
    return np.where((disc >= 0) & (t >= 0), t, np.inf)


def test_cast_against_icosphere_matches_analytic_sphere_within_chord_error() -> None:
    radius = 2.0
    centre = np.array([85.0, -12.0, 3.0])
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    mesh.apply_translation(centre)
    scene = SceneGeometry([_part("sphere", mesh, Label.GRAIN)])
    # The mesh's vertices lie on the sphere; every face is a chord plane at least
    # radius - sagitta from the centre, sagitta = r - sqrt(r² - ρ²) for the largest
    # triangle circumradius ρ. So every mesh hit lies between the inner and outer spheres.
    tri = mesh.triangles
    a = np.linalg.norm(tri[:, 1] - tri[:, 2], axis=1)
    b = np.linalg.norm(tri[:, 0] - tri[:, 2], axis=1)
    c = np.linalg.norm(tri[:, 0] - tri[:, 1], axis=1)
    circumradius = a * b * c / (4.0 * mesh.area_faces)
    sagitta = radius - math.sqrt(radius**2 - float(circumradius.max()) ** 2)
    assert 0 < sagitta < 0.01 * radius
    r_inner = radius - sagitta

    rng = np.random.default_rng(7)
    n = 20000
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    origins = centre + rng.uniform(3.0, 30.0, size=(n, 1)) * u
    aim = centre + rng.uniform(-1.5, 1.5, size=(n, 3)) * radius  # about half miss
    directions = (aim - origins) * rng.uniform(0.2, 5.0, size=(n, 1))  # not unit length

    hits = Raycaster().cast(origins, directions, scene)

    assert isinstance(hits, RayHits)
    assert hits.t.dtype == np.float32
    assert hits.t.shape == (n,)
    assert hits.label.dtype == np.uint8
    assert hits.part_index.dtype == np.int32
    assert hits.normal.dtype == np.float32
    assert hits.normal.shape == (n, 3)
    t_outer = _ray_sphere(origins, directions, centre, radius)
    t_inner = _ray_sphere(origins, directions, centre, r_inner)
    length = np.linalg.norm(directions, axis=1)
    slack = 1e-5 * np.maximum(t_outer, 1.0)  # float32 rounding, in units of |d|
    inner = np.isfinite(t_inner)
    outer_miss = ~np.isfinite(t_outer)
    assert inner.sum() > 0.2 * n
    assert outer_miss.sum() > 0.2 * n
    assert np.all(np.isfinite(hits.t[inner]))
    assert np.all(hits.t[inner] >= t_outer[inner] - slack[inner])
    assert np.all(hits.t[inner] <= t_inner[inner] + slack[inner])
    assert np.all(np.isinf(hits.t[outer_miss]))
    assert np.all(hits.part_index[outer_miss] == -1)
    assert np.all(hits.label[outer_miss] == Label.SKY)
    assert np.all(hits.normal[outer_miss] == 0)
    # Hit points lie on the mesh shell, and face normals are outward and near-radial.
    got = np.isfinite(hits.t)
    p = origins[got] + hits.t[got, None].astype(np.float64) * directions[got]
    rho = np.linalg.norm(p - centre, axis=1)
    assert np.all(rho >= r_inner - 1e-4)
    assert np.all(rho <= radius + 1e-4)
    radial = (p - centre) / rho[:, None]
    max_angle = math.asin(float(circumradius.max()) / radius)
    assert np.all(np.sum(hits.normal[got] * radial, axis=1) >= math.cos(max_angle) - 1e-5)
    assert np.all(hits.label[got] == Label.GRAIN)
    assert np.all(hits.part_index[got] == 0)
    assert np.all(length > 0)


def test_labels_and_part_indices_are_those_of_the_hit_part() -> None:
    labels = [Label.CART, Label.GRAIN, Label.TRACTOR, Label.DUST]
    parts = []
    for k, label in enumerate(labels):
        m = trimesh.creation.icosphere(subdivisions=2, radius=0.8)
        m.apply_translation([3.0 * k, 0.0, 0.0])
        parts.append(_part(f"p{k}", m, label))
    parts.append(_quad(np.array([[-5, -5, -1], [15, -5, -1], [15, 5, -1], [-5, 5, -1.0]])))
    scene = SceneGeometry(parts)
    rng = np.random.default_rng(5)
    n = 4000
    origins = np.column_stack([rng.uniform(-2, 11, n), rng.uniform(-2, 2, n), np.full(n, 5.0)])
    directions = np.column_stack([rng.normal(0, 0.1, n), rng.normal(0, 0.1, n), -np.ones(n)])

    hits = Raycaster().cast(origins, directions, scene)

    assert set(np.unique(hits.part_index)) >= {0, 1, 2, 3, 4}
    expected = np.array([int(p.label) for p in parts] + [int(Label.SKY)], np.uint8)
    np.testing.assert_array_equal(hits.label, expected[hits.part_index])
    # Which sphere (or the ground) was hit follows from where the hit point is.
    p = origins + hits.t[:, None].astype(np.float64) * directions
    on_ground = np.abs(p[:, 2] + 1.0) < 1e-4
    hit = hits.part_index >= 0
    assert np.all((hits.part_index[hit] == 4) == on_ground[hit])
    sphere = hit & ~on_ground
    k = np.rint(p[sphere, 0] / 3.0).astype(int)
    np.testing.assert_array_equal(hits.part_index[sphere], k)


def test_grazing_rays_give_no_nan_or_negative_t() -> None:
    scene = SceneGeometry(
        [_quad(np.array([[-1e3, -1e3, 0.0], [1e3, -1e3, 0.0], [1e3, 1e3, 0.0], [-1e3, 1e3, 0.0]]))]
    )
    eps = np.concatenate([[0.0, -0.0], -np.logspace(-12, -1, 60), np.logspace(-12, -1, 30)])
    heights = np.array([0.0, 1e-9, 1e-4, 0.5])
    e, h = (a.ravel() for a in np.meshgrid(eps, heights))
    angle = np.linspace(0.0, 2 * np.pi, len(e), endpoint=False)
    origins = np.column_stack([np.zeros_like(e), np.zeros_like(e), h])
    directions = np.column_stack([np.cos(angle), np.sin(angle), e])

    hits = Raycaster().cast(origins, directions, scene)

    assert not np.any(np.isnan(hits.t))
    assert np.all(hits.t >= 0)
    assert not np.any(np.isnan(hits.normal))
    got = np.isfinite(hits.t)
    # Where a grazing ray does hit, it hits the plane.
    p = origins[got] + hits.t[got, None].astype(np.float64) * directions[got]
    assert np.all(np.abs(p[:, 2]) < 1e-3)
    assert np.all(np.linalg.norm(p[:, :2], axis=1) <= 1.5e3)
    # Descending rays that reach the plane well inside it must hit it.
    reach = (e < 0) & (h > 0) & (h / np.maximum(-e, 1e-300) < 500.0)
    assert reach.sum() > 20
    assert np.all(got[reach])
    np.testing.assert_allclose(hits.t[reach], h[reach] / -e[reach], rtol=1e-4)


@pytest.mark.parametrize(
    ("origins", "directions", "name"),
    [
        (np.zeros((3, 2)), np.ones((3, 3)), "origins"),
        (np.zeros((3, 3)), np.ones(3), "directions"),
        (np.full((2, 3), np.nan), np.ones((2, 3)), "origins"),
        (np.zeros((2, 3)), np.array([[1.0, 0.0, np.inf], [1.0, 0.0, 0.0]]), "directions"),
        (np.zeros((2, 3)), np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), "directions"),
        (np.zeros((2, 3)), np.ones((3, 3)), "origins and directions"),
        (np.zeros((1, 3)), np.array([[1e-50, 0.0, 0.0]]), "directions"),
        (np.zeros((1, 3)), np.array([[1e39, 0.0, 0.0]]), "directions"),
    ],
)
def test_bad_rays_raise_value_error_naming_the_argument(
    origins: np.ndarray, directions: np.ndarray, name: str
) -> None:
    scene = SceneGeometry([_part("s", trimesh.creation.icosphere(subdivisions=1))])
    with pytest.raises(ValueError, match=name):
        Raycaster().cast(origins, directions, scene)


def test_render_refuses_rgb_and_names_what_it_supports() -> None:
    camera = PinholeCamera.from_hfov(8, 8, 60.0, np.eye(4))
    scene = SceneGeometry([])
    for outputs in (("rgb",), ("depth", "rgb"), (), "rgb"):
        with pytest.raises(ValueError, match="depth") as info:
            Raycaster().render(None, camera, outputs=outputs, scene=scene)
        assert all(o in str(info.value) for o in SUPPORTED_OUTPUTS)
    with pytest.raises(ValueError, match="nthreads"):
        Raycaster(nthreads=-1)


def test_empty_scene_is_all_sky() -> None:
    camera = PinholeCamera.from_hfov(16, 12, 60.0, np.eye(4))
    out = Raycaster().render(None, camera, scene=SceneGeometry([]))
    assert np.all(np.isnan(out["depth"]))
    assert np.all(out["labels"] == Label.SKY)
    hits = Raycaster().cast(np.zeros((2, 3)), np.ones((2, 3)), SceneGeometry([]))
    assert np.all(np.isinf(hits.t))
    assert np.all(hits.part_index == -1)


def _moving_scene() -> tuple[SceneGeometry, MeshPart, MeshPart]:
    ground = _quad(np.array([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0.0]]))
    grain = _quad(
        np.array([[-1, -1, 1.0], [1, -1, 1.0], [1, 1, 1.0], [-1, 1, 1.0]]), "grain", Label.GRAIN
    )
    return SceneGeometry([ground, grain]), ground, grain


def _down(n: int = 1) -> tuple[np.ndarray, np.ndarray]:
    return np.tile([0.0, 0.0, 10.0], (n, 1)), np.tile([0.0, 0.0, -1.0], (n, 1))


def test_rebuilds_only_when_a_version_changes_or_parts_come_and_go() -> None:
    scene, _ground, grain = _moving_scene()
    rc = Raycaster()
    camera = PinholeCamera.from_hfov(8, 8, 60.0, _pose(np.diag([1.0, -1.0, -1.0]), [0, 0, 10]))
    o, d = _down()

    assert rc.cast(o, d, scene).t[0] == pytest.approx(9.0)
    assert rc.builds == 1
    rc.render(None, camera, scene=scene)
    rc.cast(o, d, scene)
    assert rc.builds == 1, "nothing changed: no rebuild"

    # The grain rises in place: the new surface is seen after one rebuild.
    grain.vertices[:, 2] += 0.5
    assert rc.cast(o, d, scene).t[0] == pytest.approx(9.0), "version not bumped: no rebuild"
    assert rc.builds == 1
    grain.version += 1
    assert rc.cast(o, d, scene).t[0] == pytest.approx(8.5)
    assert rc.builds == 2
    rc.render(None, camera, scene=scene)
    assert rc.builds == 2

    # A part added, then removed.
    box = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    box.apply_translation([0.0, 0.0, 5.0])
    scene.parts.append(_part("box", box, Label.DUST))
    hits = rc.cast(o, d, scene)
    assert hits.t[0] == pytest.approx(4.75)
    assert hits.label[0] == Label.DUST
    assert hits.part_index[0] == 2
    assert rc.builds == 3
    scene.parts.pop()
    assert rc.cast(o, d, scene).t[0] == pytest.approx(8.5)
    assert rc.builds == 4

    # Part indices follow the scene's order.
    scene.parts.reverse()
    hits = rc.cast(o, d, scene)
    assert hits.part_index[0] == 0
    assert hits.label[0] == Label.GRAIN

    # Another SceneGeometry has its own Open3D scene; the first one's is kept.
    builds = rc.builds
    other, _, _ = _moving_scene()
    rc.cast(o, d, other)
    rc.cast(o, d, scene)
    assert rc.builds == builds + 1


def test_removing_a_part_is_seen() -> None:
    scene, _ground, grain = _moving_scene()
    rc = Raycaster()
    o, d = _down()
    assert rc.cast(o, d, scene).part_index[0] == 1
    scene.parts.remove(grain)
    hits = rc.cast(o, d, scene)
    assert hits.part_index[0] == 0
    assert hits.t[0] == pytest.approx(10.0)
    assert rc.builds == 2


def test_identical_inputs_give_identical_bytes() -> None:
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=2.0)
    mesh.apply_translation([40.0, 0.0, 1.0])
    box = trimesh.creation.box(extents=(30.0, 30.0, 30.0))
    box.apply_translation([40.0, 0.0, 1.0])
    box.invert()
    R = _rotation(0.0, 0.1, 0.0)
    camera = PinholeCamera.from_hfov(
        320,
        240,
        100.0,
        _pose(
            R @ np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]), [32.0, 0.5, 1.5]
        ),
    )
    rng = np.random.default_rng(0)
    o = rng.uniform(30, 50, size=(5000, 3))
    d = rng.normal(size=(5000, 3))

    runs = []
    for nthreads in (0, 0, 1):
        scene = SceneGeometry([_part("s", mesh, Label.GRAIN), _part("b", box, Label.CART)])
        rc = Raycaster(nthreads=nthreads)
        out = rc.render(None, camera, scene=scene)
        hits = rc.cast(o, d, scene)
        runs.append(
            [
                out["depth"].tobytes(),
                out["labels"].tobytes(),
                hits.t.tobytes(),
                hits.label.tobytes(),
                hits.part_index.tobytes(),
                hits.normal.tobytes(),
            ]
        )
    for k, run in enumerate(runs[1:], start=1):
        for name, a, b in zip(
            ("depth", "labels", "t", "label", "part", "normal"), runs[0], run, strict=True
        ):
            assert a == b, f"run {k}: {name} differs from run 0"


def test_scene_drifting_far_is_recentred_and_stays_exact() -> None:
    """Vehicles drive hundreds of metres: the local casting frame follows at every rebuild
    and hits stay exact."""
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    part = _part("box", box)
    scene = SceneGeometry([part])
    rc = Raycaster()
    # Along x, where a float32 origin at 700 m would be off by up to 3e-5 m.
    o, d = np.array([[-5.123, 0.2, 0.1]]), np.array([[1.0, 0.0, 0.0]])
    assert rc.cast(o, d, scene).t[0] == pytest.approx(4.123, abs=1e-6)
    for shift in (10.0, 300.0, 700.0):
        part.vertices[:, 0] = box.vertices[:, 0] + shift
        part.version += 1
        o[0, 0] = shift - 5.123
        assert rc.cast(o, d, scene).t[0] == pytest.approx(4.123, abs=1e-6), shift
    assert rc.builds == 4


def test_render_returns_what_was_asked_and_matches_cast_on_the_pixel_rays() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    sphere.apply_translation([60.0, 2.0, 1.0])
    scene = SceneGeometry([_part("s", sphere, Label.GRAIN)])
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # looks along +x
    camera = PinholeCamera.from_hfov(48, 32, 40.0, _pose(R, [56.0, 2.0, 1.0]))
    rc = Raycaster()
    assert set(rc.render(None, camera, outputs="labels", scene=scene)) == {"labels"}
    assert set(rc.render(None, camera, outputs=("depth",), scene=scene)) == {"depth"}
    out = rc.render(None, camera, scene=scene)
    d = _world_rays(camera).reshape(-1, 3)
    hits = rc.cast(np.broadcast_to(camera.T_world_cam[:3, 3], d.shape), d, scene)
    expected_depth = np.where(hits.hit, hits.t, np.nan).reshape(32, 48)
    np.testing.assert_array_equal(out["depth"], expected_depth)
    np.testing.assert_array_equal(out["labels"], hits.label.reshape(32, 48))
    assert 0.1 < np.mean(out["labels"] == Label.GRAIN) < 0.9


# -- reuse of unchanged geometry across scenes -----------------------------------------------


def _field_and_box(box_x_m: float) -> SceneGeometry:
    """A new scene: an inward sphere of 5120 triangles (enough to be kept, KEEP_MIN_TRIANGLES)
    around a small box at ``box_x_m``; the sphere fixes the local frame's origin."""
    field = trimesh.creation.icosphere(subdivisions=4, radius=20.0)
    field.invert()
    field.apply_translation([100.0, 0.0, 0.0])
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    box.apply_translation([100.0 + box_x_m, 0.0, 0.0])
    return SceneGeometry([_part("field", field, Label.GROUND), _part("box", box, Label.CART)])


def _assert_casts_like_a_fresh_raycaster(
    rc: Raycaster, o: np.ndarray, d: np.ndarray, scene: SceneGeometry
) -> None:
    got, want = rc.cast(o, d, scene), Raycaster().cast(o, d, scene)
    for name in ("t", "label", "part_index", "normal"):
        assert getattr(got, name).tobytes() == getattr(want, name).tobytes(), name


def test_geometry_unchanged_between_scenes_is_built_once() -> None:
    rng = np.random.default_rng(3)
    d = rng.normal(size=(2000, 3))
    o = np.tile([98.0, 0.3, 0.2], (2000, 1))
    rc = Raycaster()
    _assert_casts_like_a_fresh_raycaster(rc, o, d, _field_and_box(0.0))
    assert rc.builds == 1
    # The field did not change: it gets a layer of its own, then only the box is built.
    for k, x in enumerate((1.0, 2.0, 3.0)):
        scene = _field_and_box(x)
        _assert_casts_like_a_fresh_raycaster(rc, o, d, scene)
        assert rc.builds == 3 + k
        assert [layer.triangles for layer, _ in rc._built[scene].layers] == [5120, 12]
        assert rc.cast(o, d, scene).hit.all()
    # Part indices follow each scene's order, whichever layer a part is in.
    swapped = _field_and_box(3.0)
    swapped.parts.reverse()
    _assert_casts_like_a_fresh_raycaster(rc, o, d, swapped)
    # A scene holding only kept geometry builds nothing.
    builds = rc.builds
    field_only = _field_and_box(0.0)
    field_only.parts.pop()
    _assert_casts_like_a_fresh_raycaster(rc, o, d, field_only)
    assert rc.builds == builds


def test_many_rays_are_cast_against_one_scene() -> None:
    # 5120 kept triangles against 120,000 rays: a second cast would cost more than
    # building them again (SPLIT_TRIANGLES_PER_RAY).
    rng = np.random.default_rng(4)
    d = rng.normal(size=(120_000, 3))
    o = np.tile([98.0, 0.3, 0.2], (len(d), 1))
    rc = Raycaster()
    rc.cast(o[:10], d[:10], _field_and_box(0.0))
    rc.cast(o[:10], d[:10], _field_and_box(1.0))
    scene = _field_and_box(2.0)
    _assert_casts_like_a_fresh_raycaster(rc, o, d, scene)
    assert len(rc._built[scene].layers) == 1


def test_a_moved_local_frame_builds_everything_again() -> None:
    rng = np.random.default_rng(5)
    d = rng.normal(size=(500, 3))
    o = np.tile([98.0, 0.3, 0.2], (500, 1))
    rc = Raycaster()
    rc.cast(o, d, _field_and_box(0.0))
    rc.cast(o, d, _field_and_box(1.0))
    builds = rc.builds
    # The box far out moves the scene's centre, so the field's float32 vertices change.
    far = _field_and_box(40.0)
    _assert_casts_like_a_fresh_raycaster(rc, o, d, far)
    assert rc.builds == builds + 1
    assert len(rc._built[far].layers) == 1
