"""The rasterizer and the raycaster as the same :class:`render.depth.DepthRenderer`.

Every test puts the same camera and the very same :class:`SceneGeometry` through both
renderers, called through the protocol alone, and holds them to the contract of
:mod:`render.depth`:

- where both hit, depths agree with each other (and with the analytic depth where there
  is one) to ``DEPTH_RTOL`` (1e-4) relative: the rasterizer interpolates camera z in
  float32, the raycaster is exact up to float32;
- labels, and which pixels are misses, agree at every pixel more than one pixel from a
  silhouette of either image (``_silhouettes``);
- both mark a miss the same way: depth NaN and ``Label.SKY``, and nowhere else.

Silhouette rule: a pixel is on a silhouette when a 4-neighbour has another label, when
exactly one of the two has a depth, or when the inverse depth bends there (second
difference along a row or a column above ``BEND_REL`` of the pixel's own inverse depth:
inverse depth is affine in (u, v) on a plane, so a bend is an edge or a crease). The
union of both images' silhouettes is dilated by one pixel (3 × 3).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from render.depth import DEPTH_OUTPUTS, DEPTH_RTOL, DepthRenderer, RayCastingRenderer
from render.geometry import Label, MeshPart, SceneGeometry
from render.meshes import build_scene
from render.raster import Rasterizer
from render.raycast import Raycaster
from scenes import load_scenario
from sensors.camera import PinholeCamera
from sensors.mounts import mount_pose

#: Second difference of inverse depth, relative to the pixel's inverse depth, taken as a
#: bend (chosen: float32 noise on a plane is below 1e-5; the default scene's depth
#: discontinuities within one label, 3 % over one pixel, are far above).
BEND_REL = 1e-2

#: Share of the pixels compared that must lie away from silhouettes (the views below are
#: mostly surfaces; the default scene keeps about 80 %).
MIN_KEPT = 0.5


@pytest.fixture(scope="module")
def renderers() -> dict[str, DepthRenderer]:
    return {"rasterizer": Rasterizer(), "raycaster": Raycaster()}


def _quad(corners, label: Label = Label.GROUND) -> MeshPart:
    corners = np.asarray(corners, dtype=np.float64)
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal /= np.linalg.norm(normal)
    return MeshPart(
        "quad", label, "metal", corners, np.array([[0, 1, 2], [0, 2, 3]]), np.tile(normal, (4, 1))
    )


def _box(lo, hi, label: Label) -> MeshPart:
    """A closed box with outward faces, flat-shaded (24 vertices)."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    vertices, faces, normals = [], [], []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for side, value in ((-1.0, lo[axis]), (1.0, hi[axis])):
            ring = [(lo[u], lo[v]), (hi[u], lo[v]), (hi[u], hi[v]), (lo[u], hi[v])]
            if side < 0:
                ring.reverse()
            base = len(vertices)
            for a, b in ring:
                p = np.empty(3)
                p[axis], p[u], p[v] = value, a, b
                vertices.append(p)
                n = np.zeros(3)
                n[axis] = side
                normals.append(n)
            faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return MeshPart(
        "box", label, "cart_paint", np.array(vertices), np.array(faces), np.array(normals)
    )


def _look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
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


def _answers(
    renderers: dict[str, DepthRenderer], scene: SceneGeometry, camera: PinholeCamera
) -> dict[str, dict[str, np.ndarray]]:
    return {
        name: renderer.render(None, camera, DEPTH_OUTPUTS, scene=scene)
        for name, renderer in renderers.items()
    }


def _silhouettes(depth: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(H, W) bool, True on a silhouette pixel of one image (module docstring)."""
    edge = np.zeros(depth.shape, dtype=bool)
    with np.errstate(divide="ignore"):
        inverse = 1.0 / depth.astype(np.float64)
    for axis in (0, 1):
        n = depth.shape[axis]
        first, second = [slice(None)] * 2, [slice(None)] * 2
        first[axis], second[axis] = slice(0, n - 1), slice(1, n)
        a, b = tuple(first), tuple(second)
        pair = (labels[a] != labels[b]) | (np.isfinite(depth[a]) != np.isfinite(depth[b]))
        edge[a] |= pair
        edge[b] |= pair
        before, centre, after = [slice(None)] * 2, [slice(None)] * 2, [slice(None)] * 2
        before[axis], centre[axis], after[axis] = slice(0, n - 2), slice(1, n - 1), slice(2, n)
        c = tuple(centre)
        with np.errstate(invalid="ignore"):
            bend = inverse[tuple(before)] - 2.0 * inverse[c] + inverse[tuple(after)]
            edge[c] |= np.abs(bend) > BEND_REL * inverse[c]
    return edge


def _away_from_silhouettes(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> np.ndarray:
    edge = _silhouettes(a["depth"], a["labels"]) | _silhouettes(b["depth"], b["labels"])
    return ~ndimage.binary_dilation(edge, structure=np.ones((3, 3), dtype=bool))


def _assert_same_answer(answers: dict[str, dict[str, np.ndarray]], where: str) -> np.ndarray:
    """Both renderers keep the contract and agree (module docstring); returns the pixels
    where both hit away from silhouettes."""
    a, b = answers["rasterizer"], answers["raycaster"]
    for name, image in answers.items():
        assert set(image) == set(DEPTH_OUTPUTS), f"{where}, {name}: {sorted(image)}"
        assert image["depth"].dtype == np.float32, f"{where}, {name}"
        assert image["labels"].dtype == np.uint8, f"{where}, {name}"
        assert image["depth"].shape == image["labels"].shape == a["depth"].shape
        miss = np.isnan(image["depth"])
        assert np.array_equal(miss, image["labels"] == Label.SKY), f"{where}, {name}: misses"
        assert np.all(image["depth"][~miss] > 0), f"{where}, {name}: depth <= 0"
    keep = _away_from_silhouettes(a, b)
    assert keep.mean() >= MIN_KEPT, f"{where}: only {keep.mean():.0%} away from silhouettes"
    hit_a, hit_b = np.isfinite(a["depth"]), np.isfinite(b["depth"])
    assert np.array_equal(hit_a[keep], hit_b[keep]), f"{where}: misses differ"
    assert np.array_equal(a["labels"][keep], b["labels"][keep]), f"{where}: labels differ"
    both = keep & hit_a & hit_b
    np.testing.assert_allclose(
        a["depth"][both], b["depth"][both], rtol=DEPTH_RTOL, atol=0.0, err_msg=where
    )
    return both


# -- the contract -----------------------------------------------------------------------------


def test_both_renderers_are_depth_renderers_and_only_the_raycaster_casts() -> None:
    assert isinstance(Rasterizer(), DepthRenderer)
    assert isinstance(Raycaster(), DepthRenderer)
    assert isinstance(Raycaster(), RayCastingRenderer)
    assert not isinstance(Rasterizer(), RayCastingRenderer)


@pytest.mark.parametrize("name", ["rasterizer", "raycaster"])
def test_outputs_are_the_asked_ones_in_fresh_arrays(renderers, name: str) -> None:
    renderer = renderers[name]
    camera = PinholeCamera.from_hfov(64, 48, 60.0, np.eye(4))
    near = SceneGeometry([_quad([[-9, -9, 2.0], [9, -9, 2.0], [9, 9, 2.0], [-9, 9, 2.0]])])
    far = SceneGeometry([_quad([[-9, -9, 5.0], [9, -9, 5.0], [9, 9, 5.0], [-9, 9, 5.0]])])
    for output in DEPTH_OUTPUTS:
        assert set(renderer.render(None, camera, (output,), scene=near)) == {output}
    first = renderer.render(None, camera, DEPTH_OUTPUTS, scene=near)
    renderer.render(None, camera, DEPTH_OUTPUTS, scene=far)
    np.testing.assert_array_equal(first["depth"], np.float32(2.0))
    with pytest.raises(ValueError, match="outputs"):
        renderer.render(None, camera, ("normals",), scene=near)


# -- planes and boxes at known distances ------------------------------------------------------


def test_plane_at_known_distance_and_the_sky_beside_it(renderers) -> None:
    """A fronto-parallel plane 7.5 m ahead covering the right part of a skewed camera's
    view with an off-centre principal point; the rest is sky."""
    z = 7.5
    camera = PinholeCamera(210.0, 190.0, 95.3, 61.8, 200, 120, np.eye(4), skew=4.0)
    scene = SceneGeometry([_quad([[-1.0, -30, z], [30, -30, z], [30, 30, z], [-1.0, 30, z]])])
    answers = _answers(renderers, scene, camera)
    both = _assert_same_answer(answers, "plane")
    for name, image in answers.items():
        np.testing.assert_allclose(image["depth"][both], z, rtol=DEPTH_RTOL, err_msg=name)
    # The plane's edge x = -1 m lies at u = cx + fx·x/z (+ skew·y/z, y = fy⁻¹(v − cy)·z).
    v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    y = (v - camera.cy) / camera.fy
    edge_u = camera.cx + camera.fx * (-1.0 / z) + camera.skew * y
    clear = np.abs(u - edge_u) > 1.0
    for name, image in answers.items():
        hit = np.isfinite(image["depth"])
        assert np.array_equal(hit[clear], (u > edge_u)[clear]), name
        assert np.all(image["labels"][clear & (u < edge_u)] == Label.SKY), name


def _ray_box(origin: np.ndarray, rays: np.ndarray, lo, hi) -> np.ndarray:
    """(...,) entry parameter of rays ``origin + t·rays`` into a box; inf for a miss."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (np.asarray(lo) - origin) / rays
        t1 = (np.asarray(hi) - origin) / rays
    enter, leave = np.minimum(t0, t1).max(axis=-1), np.maximum(t0, t1).min(axis=-1)
    return np.where((leave >= enter) & (enter > 0), enter, np.inf)


@pytest.mark.parametrize("x_m", [0.0, 180.0])
def test_box_on_a_tilted_view_of_the_ground_has_the_analytic_depth(renderers, x_m) -> None:
    """A cart-sized box on the ground seen obliquely from 12 m, near the world origin and
    180 m out (float32 world coordinates): both renderers give the analytic nearest of
    box and ground at every pixel away from silhouettes."""
    lo, hi = np.array([x_m - 2.0, -1.5, 0.0]), np.array([x_m + 2.0, 1.5, 2.4])
    s = 60.0
    ground = _quad([[x_m - s, -s, 0], [x_m + s, -s, 0], [x_m + s, s, 0], [x_m - s, s, 0]])
    scene = SceneGeometry([ground, _box(lo, hi, Label.CART)])
    T = _look_at((x_m - 9.0, -6.0, 5.0), (x_m, 0.0, 1.0))
    camera = PinholeCamera.from_hfov(240, 160, 70.0, T)
    answers = _answers(renderers, scene, camera)
    both = _assert_same_answer(answers, f"box at x = {x_m} m")

    origin = T[:3, 3]
    rays = camera.pixel_rays_cam() @ T[:3, :3].T  # z_cam = 1: t is depth
    t_box = _ray_box(origin, rays, lo, hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(rays[..., 2] < 0, -origin[2] / rays[..., 2], np.inf)
    expected = np.minimum(t_box, t_ground)
    label = np.where(t_box <= t_ground, int(Label.CART), int(Label.GROUND))
    for name, image in answers.items():
        np.testing.assert_allclose(
            image["depth"][both], expected[both], rtol=DEPTH_RTOL, err_msg=name
        )
        assert np.array_equal(image["labels"][both], label[both]), name
    seen = set(np.unique(answers["raycaster"]["labels"][both]).tolist())
    assert seen == {int(Label.GROUND), int(Label.CART)}


# -- the cart scene ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def default_world():
    scenario = load_scenario("default")
    return scenario, scenario.world_at(100.0)


@pytest.mark.parametrize("camera_name", ["ipm", "chase"])
def test_the_cart_scene_gets_the_same_answer_from_both(
    renderers, default_world, camera_name: str
) -> None:
    """The default scenario while the auger pours (cart, grain, stream, vehicles, sky),
    from its IPM and chase cameras at 480 × 270: depth to ``DEPTH_RTOL``, labels and
    misses equal away from silhouettes."""
    scenario, world = default_world
    spec = scenario.camera(camera_name)
    camera = PinholeCamera.from_hfov(480, 270, spec.hfov_deg, mount_pose(spec.mount, world))
    scene = build_scene(world, [camera])
    answers = _answers(renderers, scene, camera)
    both = _assert_same_answer(answers, camera_name)
    seen = set(np.unique(answers["raycaster"]["labels"][both]).tolist())
    assert {int(Label.CART), int(Label.GRAIN)} <= seen, seen
