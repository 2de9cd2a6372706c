"""The rasterizer and the raycaster answer the same depth/label question (STYLE item 4).

Both draw the default scenario while the auger pours, from its cameras at 1280 × 720, on
the very same :class:`~render.geometry.SceneGeometry`, and must agree away from
silhouettes. The raycaster is exact up to float32, so a disagreement is the rasterizer's
(or a pixel-convention mismatch between the two).

Silhouette rule (``_silhouette_mask``): in each of the two images, a pair of 4-neighbour
pixels is an *edge* when their labels differ, when exactly one of them has a depth
(NaN = nothing hit), or when both have depths z1, z2 with |z1 - z2| > ``DEPTH_JUMP_REL`` ·
min(z1, z2). Both pixels of every edge pair in either image are silhouette pixels, and
the union is dilated by one pixel (3 × 3): so a pixel is excluded when it lies within
two pixels of a label change or a depth discontinuity in either image.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from render.geometry import Label, SceneGeometry
from render.meshes import EMPTY_GRAIN_M, build_scene
from render.raster import Rasterizer
from render.raycast import Raycaster
from scenes import load_scenario
from sensors.camera import PinholeCamera
from sensors.mounts import mount_pose

#: Time into the default scenario at which to compare: the auger pours onto a pile.
T_S = 100.0

#: Relative depth jump between 4-neighbours taken as a discontinuity (chosen: a smooth
#: surface seen at 1280 px changes by far less between neighbours except near grazing).
DEPTH_JUMP_REL = 0.05

#: Agreement required by the issue: |depth difference| median and 99th percentile, m,
#: and the share of non-silhouette pixels with equal labels.
MEDIAN_TOL_M = 1e-3
P99_TOL_M = 1e-2
LABEL_AGREEMENT = 0.99

#: Grain mesh height at heightmap cell centres vs the heightmap, m.
HEIGHT_TOL_M = 1e-4


def _silhouette_mask(
    depth_a: np.ndarray, labels_a: np.ndarray, depth_b: np.ndarray, labels_b: np.ndarray
) -> np.ndarray:
    """(H, W) bool, True within two pixels of a silhouette of either image (module
    docstring)."""
    edge = np.zeros(depth_a.shape, dtype=bool)
    for depth, labels in ((depth_a, labels_a), (depth_b, labels_b)):
        for axis in (0, 1):
            n = depth.shape[axis]
            first = [slice(None), slice(None)]
            second = [slice(None), slice(None)]
            first[axis] = slice(0, n - 1)
            second[axis] = slice(1, n)
            z1, z2 = depth[tuple(first)], depth[tuple(second)]
            l1, l2 = labels[tuple(first)], labels[tuple(second)]
            f1, f2 = np.isfinite(z1), np.isfinite(z2)
            with np.errstate(invalid="ignore"):
                jump = f1 & f2 & (np.abs(z1 - z2) > DEPTH_JUMP_REL * np.minimum(z1, z2))
            pair = (l1 != l2) | (f1 != f2) | jump
            edge[tuple(first)] |= pair
            edge[tuple(second)] |= pair
    return ndimage.binary_dilation(edge, structure=np.ones((3, 3), dtype=bool))


def _camera(scenario, world, name: str) -> PinholeCamera:
    spec = scenario.camera(name)
    T = mount_pose(spec.mount, world)
    return PinholeCamera.from_hfov(spec.width_px, spec.height_px, spec.hfov_deg, T)


@pytest.fixture(scope="module")
def default_scene():
    scenario = load_scenario("default")
    world = scenario.world_at(T_S)
    cameras = {spec.name: _camera(scenario, world, spec.name) for spec in scenario.cameras[:2]}
    scene = build_scene(world, list(cameras.values()))
    return world, cameras, scene


@pytest.fixture(scope="module")
def renders(default_scene):
    world, cameras, scene = default_scene
    raster, ray = Rasterizer(), Raycaster()
    out = {}
    for name, camera in cameras.items():
        a = raster.render(world, camera, outputs=("depth", "labels"), scene=scene)
        b = ray.render(world, camera, outputs=("depth", "labels"), scene=scene)
        out[name] = (a, b)
    return out


def agreement(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, float]:
    """Median and 99th percentile of |depth a - depth b| (m) over non-silhouette pixels
    where both hit something, the share of non-silhouette pixels with equal labels, the
    share where exactly one of the two hit something, and the share kept."""
    keep = ~_silhouette_mask(a["depth"], a["labels"], b["depth"], b["labels"])
    both = keep & np.isfinite(a["depth"]) & np.isfinite(b["depth"])
    diff = np.abs(a["depth"][both].astype(np.float64) - b["depth"][both])
    return {
        "median_m": float(np.median(diff)),
        "p99_m": float(np.percentile(diff, 99)),
        "labels": float(np.mean(a["labels"][keep] == b["labels"][keep])),
        "one_hit": float(np.mean(np.isfinite(a["depth"][keep]) != np.isfinite(b["depth"][keep]))),
        "kept": float(np.mean(keep)),
        "compared": float(np.mean(both)),
    }


@pytest.mark.parametrize("camera_name", ["ipm", "chase"])
def test_rasterizer_and_raycaster_agree_away_from_silhouettes(renders, camera_name) -> None:
    a, b = renders[camera_name]
    for image in (a, b):
        assert image["depth"].shape == (720, 1280)
        assert image["depth"].dtype == np.float32
        assert image["labels"].shape == (720, 1280)
        assert image["labels"].dtype == np.uint8
    stats = agreement(a, b)
    where = f"{camera_name} at t = {T_S} s: {stats}"
    assert stats["compared"] > 0.5, f"too few pixels compared, {where}"
    assert stats["median_m"] <= MEDIAN_TOL_M, where
    assert stats["p99_m"] <= P99_TOL_M, where
    assert stats["labels"] >= LABEL_AGREEMENT, where
    assert stats["one_hit"] <= 1.0 - LABEL_AGREEMENT, where


def test_both_see_the_grain_and_the_cart_from_the_ipm_camera(renders) -> None:
    for image in renders["ipm"]:
        present = set(np.unique(image["labels"]).tolist())
        assert {int(Label.GRAIN), int(Label.CART)} <= present, present


def test_silhouette_rule_marks_label_and_depth_edges() -> None:
    depth = np.full((8, 10), 5.0, dtype=np.float32)
    labels = np.full((8, 10), int(Label.GROUND), dtype=np.uint8)
    depth[:, 7:] = 5.1  # a 2 % step: smooth enough, not an edge
    flat = _silhouette_mask(depth, labels, depth, labels)
    assert not flat.any()
    depth[4:, :] = 6.0  # a 20 % step between rows 3 and 4
    labels_b = labels.copy()
    labels_b[:, 2] = int(Label.CART)  # a one-pixel-wide stripe in the other image
    mask = _silhouette_mask(depth, labels, depth, labels_b)
    assert mask[2:6, :].all()
    assert mask[:, :5].all()
    assert not mask[:2, 5:].any()
    assert not mask[6:, 5:].any()


def test_grain_mesh_height_equals_heightmap_at_cell_centres(default_scene) -> None:
    world, _, scene = default_scene
    grain = [p for p in scene.parts if p.label == Label.GRAIN]
    assert len(grain) == 1, [p.name for p in grain]
    hm = world.grain
    x, y = hm.cell_centres()
    # Interior cells: holding grain (render.meshes sinks the surface under an empty floor,
    # less than EMPTY_GRAIN_M thick) with all eight neighbours holding grain too, away
    # from the walls (the outer vertex rows sit on the wall planes, not at cell centres).
    X, Y = np.meshgrid(x, y, indexing="ij")
    with np.errstate(invalid="ignore"):
        holds = hm.valid & (hm.z - world.cart.floor_z(X, Y) >= EMPTY_GRAIN_M)
    interior = ndimage.binary_erosion(holds, structure=np.ones((3, 3), bool), border_value=0)
    i, j = np.nonzero(interior)
    assert len(i) > 100
    z_top = float(np.nanmax(hm.z)) + 2.0
    points_cart = np.column_stack([x[i], y[j], np.full(len(i), z_top), np.ones(len(i))])
    T = world.T_world_cart
    origins_world = (points_cart @ T.T)[:, :3]
    down_world = np.broadcast_to(T[:3, :3] @ np.array([0.0, 0.0, -1.0]), origins_world.shape)

    hits = Raycaster().cast(origins_world, down_world, SceneGeometry(grain))

    assert np.all(hits.hit)
    height_cart = z_top - hits.t.astype(np.float64)
    err = np.abs(height_cart - hm.z[i, j])
    assert err.max() <= HEIGHT_TOL_M, (
        f"worst cell ({i[err.argmax()]}, {j[err.argmax()]}): mesh {height_cart[err.argmax()]}"
        f" m vs heightmap {hm.z[i, j][err.argmax()]} m"
    )


def test_raycaster_is_deterministic_on_the_default_scene(default_scene, renders) -> None:
    world, cameras, scene = default_scene
    for name, camera in cameras.items():
        first = renders[name][1]
        again = Raycaster(nthreads=1).render(world, camera, scene=scene)
        for key in ("depth", "labels"):
            assert first[key].tobytes() == again[key].tobytes(), f"{name}: {key} differs"
