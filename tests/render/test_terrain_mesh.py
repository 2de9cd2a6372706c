"""The ground and the standing crop on terrain: ground vertices on ``terrain.height`` with
the analytic gradient's normals, the mesh within its derived error bound (checked by
interpolating the mesh and by casting rays and a LiDAR scan at it), crop rows standing on
the terrain over the flat crop's footprint, updates as the tile window moves, culling
boxes that stay conservative, and the flat world (no terrain) exactly as the flat tile
code draws it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh

from render import meshes, particles, vehicles
from render.geometry import Label, SceneGeometry
from render.meshes import (
    CROP_HEIGHT_M,
    CROP_ROW_SPACING_M,
    CROP_ROW_WIDTH_M,
    CROP_ROWS_PER_TILE,
    GROUND_MAX_CELLS,
    GROUND_TOLERANCE_M,
    TILE_M,
    TILE_SLOTS_X,
    TILE_SLOTS_Y,
    box_faces,
    box_in_view,
    boxes,
    build_scene,
    clear_mesh_cache,
    ground_cells,
    ground_error_bound_m,
    mesh_cache_stats,
    update_scene,
)
from render.raycast import Raycaster
from scenes import load_scenario
from scenes.field import Terrain, TerrainSpec
from scenes.world import MountSpec, WorldState, world_after
from sensors.camera import PinholeCamera
from sensors.lidar import Lidar, lidar_preset
from sensors.mounts import mount_pose

#: A rough field on a gentle hillside (chosen: rough enough that a flat or misplaced mesh
#: misses the terrain by decimetres, smooth enough for a test-sized mesh).
TERRAIN = TerrainSpec(
    roughness_m=0.3, correlation_length_m=8.0, seed=3, slope_deg=4.0, slope_azimuth_deg=30.0
)
#: A steep hillside falling away toward the cart (+y), so that the ground beside the cart
#: lies metres below the world plane z = 0.
HILLSIDE = TerrainSpec(roughness_m=0.1, slope_deg=15.0, slope_azimuth_deg=-90.0)
#: float32 rounding of world coordinates near 100 m and of hit distances, m (a few
#: float32 spacings; far below the mesh's error bound).
FLOAT32_M = 1e-4
#: Time to shift the window: the combine drives on by more than a tile at the default
#: ground speed (1.788 m/s · 12 s = 21.5 m > TILE_M = 19.8 m).
SHIFT_S = 12.0


def _with_terrain(spec: TerrainSpec):
    return dataclasses.replace(load_scenario("default"), terrain=spec)


@pytest.fixture(scope="module")
def scenario():
    return _with_terrain(TERRAIN)


@pytest.fixture(scope="module")
def world(scenario) -> WorldState:
    w = scenario.world_at(2.0)
    assert w.terrain is not None
    assert w.auger_on
    return w


@pytest.fixture(scope="module")
def scene(world) -> SceneGeometry:
    return build_scene(world)


@pytest.fixture(scope="module")
def cells(world) -> int:
    return ground_cells(world.terrain)


def _slots() -> list[tuple[int, int]]:
    return [(a, b) for a in TILE_SLOTS_X for b in TILE_SLOTS_Y]


def _snap(world: WorldState) -> tuple[int, int]:
    xc, yc = np.asarray(world.T_world_combine, dtype=np.float64)[:2, 3]
    return math.floor(xc / TILE_M), math.floor(yc / TILE_M)


def _analytic(terrain: Terrain, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
    """Height and gradient of ``terrain`` written out from its documented form: amp · Σ
    cos(kx·x + ky·y + φ) over the modes, plus the hillside kx[-1]·x + ky[-1]·y."""
    kx, ky, ph = terrain.kx[:-1], terrain.ky[:-1], terrain.phase[:-1]
    a = x[..., None] * kx + y[..., None] * ky + ph
    h = terrain.amp * np.cos(a).sum(-1) + terrain.kx[-1] * x + terrain.ky[-1] * y
    gx = -terrain.amp * (np.sin(a) * kx).sum(-1) + terrain.kx[-1]
    gy = -terrain.amp * (np.sin(a) * ky).sum(-1) + terrain.ky[-1]
    return h, gx, gy


def _terrain(world: WorldState) -> Terrain:
    assert world.terrain is not None
    return world.terrain


def _camera(world: WorldState, xyz, yaw: float, pitch: float, size=(96, 64), hfov=70.0):
    mount = MountSpec(kind="world", xyz_m=tuple(xyz), yaw_deg=yaw, pitch_deg=pitch)
    return PinholeCamera.from_hfov(size[0], size[1], hfov, mount_pose(mount, world))


def _ground_camera(world: WorldState):
    """A camera 3 m over the stubble the combine has left behind it, looking back and
    down (away from the vehicles)."""
    xc, yc = world.T_world_combine[:2, 3]
    x, y = xc - 8.0, yc + 2.0
    z = float(_terrain(world).height(x, y)) + 3.0
    return _camera(world, (x, y, z), 160.0, 30.0)


def _stubble_lidar_pose(world: WorldState) -> np.ndarray:
    """(4, 4) an upright LiDAR 2.5 m over the stubble behind the combine."""
    xc, yc = world.T_world_combine[:2, 3]
    x, y = xc - 10.0, yc + 3.0
    T = np.eye(4)
    T[:3, 3] = (x, y, float(_terrain(world).height(x, y)) + 2.5)
    return T


# -- the flat world is the flat tile code path ------------------------------------------------


def _flat_reference(world: WorldState) -> dict[str, tuple[np.ndarray, ...]]:
    """Ground and crop of the plane z = 0, written out as the flat tile code draws them:
    (vertices, normals, faces) float64/int64 by part name."""
    T = np.asarray(world.T_world_combine, dtype=np.float64)
    si, sj = _snap(world)
    c = world.combine
    front = 0.25 * c.length_m + vehicles.COMBINE_FEEDER_M + vehicles.COMBINE_HEADER_DEPTH_M
    x_front = float((T[:3, :3] @ [front, 0.0, 0.0] + T[:3, 3])[0])
    yc = float(T[1, 3])
    y_right, y_left = yc - 0.5 * c.header_width_m, yc + 0.5 * c.header_width_m
    out: dict[str, tuple[np.ndarray, ...]] = {}
    slots = _slots()
    for k, (a, b) in enumerate(slots):
        x0, y0 = (si + a) * TILE_M, (sj + b) * TILE_M
        x1, y1 = x0 + TILE_M, y0 + TILE_M
        v = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        out[f"ground.{k}"] = (v, np.tile((0.0, 0.0, 1.0), (4, 1)), np.array([[0, 1, 2], [0, 2, 3]]))
    crop_slots = [
        (a, b)
        for a, b in slots
        if yc + (b - 1) * TILE_M < y_right
        or (yc + (b - 1) * TILE_M < y_left and float(T[0, 3]) + (a + 1) * TILE_M > x_front)
    ]
    for k, (a, b) in enumerate(crop_slots):
        x0, y0 = (si + a) * TILE_M, (sj + b) * TILE_M
        x1 = x0 + TILE_M
        lanes = y0 + CROP_ROW_SPACING_M * (np.arange(CROP_ROWS_PER_TILE) + 0.5)
        lo_x = np.where(lanes < y_right, x0, np.where(lanes < y_left, max(x0, x_front), x1))
        empty = lo_x >= x1
        half = 0.5 * CROP_ROW_WIDTH_M
        lo = np.stack([lo_x, lanes - half, np.zeros_like(lanes)], axis=1)
        hi = np.stack(
            [np.full_like(lanes, x1), lanes + half, np.full_like(lanes, CROP_HEIGHT_M)], 1
        )
        lo[empty] = np.stack([np.full(empty.sum(), x0), lanes[empty], np.zeros(empty.sum())], 1)
        hi[empty] = lo[empty]
        out[f"crop.{k}"] = (*boxes(lo, hi), box_faces(CROP_ROWS_PER_TILE))
    return out


def _assert_flat_parts(scene: SceneGeometry, world: WorldState) -> int:
    reference = _flat_reference(world)
    compared = 0
    for part in scene.parts:
        if not part.name.startswith(("ground.", "crop.")):
            continue
        v, n, f = reference[part.name]
        assert part.vertices.tobytes() == v.astype(np.float32).tobytes(), part.name
        assert part.normals.tobytes() == n.astype(np.float32).tobytes(), part.name
        assert part.faces.tobytes() == f.astype(np.uint32).tobytes(), part.name
        compared += 1
    return compared


def test_flat_world_draws_the_flat_tile_code_path_byte_for_byte(world):
    flat = load_scenario("default").world_at(0.0)
    assert flat.terrain is None
    scene = build_scene(flat)
    assert _assert_flat_parts(scene, flat) == len(_slots()) + sum(
        n.startswith("crop.") for n in scene.names()
    )
    # Culled to a view, and updated as the combine drives on by more than a tile.
    cam = _camera(flat, (flat.T_world_cart[0, 3] - 8.0, -6.0, 6.0), 30.0, 25.0)
    assert _assert_flat_parts(build_scene(flat, [cam]), flat) > 0
    moved = world_after(flat, SHIFT_S)
    assert _snap(moved) != _snap(flat)
    update_scene(scene, moved)
    assert _assert_flat_parts(scene, moved) > 0
    # Vehicles tilted by the field with the terrain taken away: still the flat tiles.
    tilted = dataclasses.replace(world, terrain=None)
    assert _assert_flat_parts(build_scene(tilted), tilted) > 0


def test_flat_world_uses_the_mesh_cache_as_before_and_no_terrain_tiles():
    flat = load_scenario("default").world_at(0.0)
    clear_mesh_cache()
    meshes._TILE_CACHE.clear()
    build_scene(flat)
    build_scene(flat)
    stats = mesh_cache_stats()
    # cart, combine, tractor and the auger: made once, then found.
    assert (stats.misses, stats.hits, stats.size) == (4, 4, 4)
    assert len(meshes._TILE_CACHE._entries) == 0


# -- the ground on terrain ------------------------------------------------------------------


def _ground_parts(scene: SceneGeometry) -> list:
    return [p for p in scene.parts if p.name.startswith("ground.")]


def test_ground_vertices_lie_on_the_terrain_on_each_tiles_regular_grid(world, scene, cells):
    assert 1 < cells < GROUND_MAX_CELLS
    si, sj = _snap(world)
    terrain = world.terrain
    parts = _ground_parts(scene)
    assert len(parts) == len(_slots())
    heights = []
    for part, (a, b) in zip(parts, _slots(), strict=True):
        n1 = cells + 1
        assert part.vertices.shape == (n1 * n1, 3)
        assert part.faces.tobytes() == vehicles.grid_faces(n1, n1).astype(np.uint32).tobytes()
        v = part.vertices.astype(np.float64).reshape(n1, n1, 3)
        # The grid spans the tile of the slot with square cells of TILE_M / cells.
        x = (si + a) * TILE_M + TILE_M * np.arange(n1) / cells
        y = (sj + b) * TILE_M + TILE_M * np.arange(n1) / cells
        np.testing.assert_allclose(v[:, :, 0], np.broadcast_to(x[:, None], (n1, n1)), atol=3e-5)
        np.testing.assert_allclose(v[:, :, 1], np.broadcast_to(y[None, :], (n1, n1)), atol=3e-5)
        # z is the terrain at the vertex: exactly (float32 of the float64 height) ...
        X, Y = np.meshgrid(
            meshes._tile_edges(si + a, cells), meshes._tile_edges(sj + b, cells), indexing="ij"
        )
        want = terrain.height(X, Y).astype(np.float32)
        assert part.vertices[:, 2].tobytes() == want.ravel().tobytes(), part.name
        # ... and the analytic field at the stored (x, y) to float32 rounding.
        h, _, _ = _analytic(terrain, v[:, :, 0], v[:, :, 1])
        assert np.abs(v[:, :, 2] - h).max() < FLOAT32_M
        heights.append(h)
    relief = np.ptp(np.concatenate([h.ravel() for h in heights]))
    assert relief > 1.0, "the terrain under the window is not flat"


def test_neighbouring_tiles_share_their_edge_vertices_exactly(scene, cells):
    n1 = cells + 1
    by_slot = dict(zip(_slots(), _ground_parts(scene), strict=True))
    pairs = 0
    for (a, b), part in by_slot.items():
        grid = part.vertices.reshape(n1, n1, 3)
        if (a + 1, b) in by_slot:
            other = by_slot[(a + 1, b)].vertices.reshape(n1, n1, 3)
            assert grid[-1].tobytes() == other[0].tobytes()
            pairs += 1
        if (a, b + 1) in by_slot:
            other = by_slot[(a, b + 1)].vertices.reshape(n1, n1, 3)
            assert grid[:, -1].tobytes() == other[:, 0].tobytes()
            pairs += 1
    assert pairs == 8 * 7 + 9 * 6


def test_ground_normals_are_the_unit_normals_of_the_analytic_gradient(world, scene):
    for part in _ground_parts(scene)[::5]:
        v = part.vertices.astype(np.float64)
        _, gx, gy = _analytic(world.terrain, v[:, 0], v[:, 1])
        want = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
        want /= np.linalg.norm(want, axis=1, keepdims=True)
        np.testing.assert_allclose(part.normals, want, atol=2e-6)
        assert np.abs(np.arccos(np.clip(want[:, 2], -1, 1))).max() > math.radians(2.0)


def _mesh_height(part, cells: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Height of a ground tile's triangles at (x, y) inside it, by barycentric weights on
    the triangle of ``vehicles.grid_faces`` that holds the point."""
    n1 = cells + 1
    v = part.vertices.astype(np.float64).reshape(n1, n1, 3)
    x0, y0 = v[0, 0, 0], v[0, 0, 1]
    d = TILE_M / cells
    fu, fv = (x - x0) / d, (y - y0) / d
    i = np.clip(np.floor(fu).astype(int), 0, cells - 1)
    j = np.clip(np.floor(fv).astype(int), 0, cells - 1)
    s, t = fu - i, fv - j
    z00, z10 = v[i, j, 2], v[i + 1, j, 2]
    z11, z01 = v[i + 1, j + 1, 2], v[i, j + 1, 2]
    # Quad split along (i, j)-(i+1, j+1): below the diagonal (s >= t) the triangle
    # (00, 10, 11), above it (00, 11, 01).
    lower = z00 + s * (z10 - z00) + t * (z11 - z10)
    upper = z00 + t * (z01 - z00) + s * (z11 - z01)
    return np.where(s >= t, lower, upper)


def test_ground_mesh_stays_within_its_error_bound_of_the_terrain(world, scene, cells):
    terrain = world.terrain
    bound = ground_error_bound_m(terrain, cells)
    assert bound <= GROUND_TOLERANCE_M
    # The fewest cells that meet the tolerance.
    assert ground_error_bound_m(terrain, cells - 1) > GROUND_TOLERANCE_M
    rng = np.random.default_rng(7)
    worst = 0.0
    for part in _ground_parts(scene)[::4]:
        lo = part.vertices.min(axis=0).astype(np.float64)
        x = lo[0] + TILE_M * rng.random(4000)
        y = lo[1] + TILE_M * rng.random(4000)
        err = np.abs(_mesh_height(part, cells, x, y) - terrain.height(x, y))
        worst = max(worst, float(err.max()))
    assert worst <= bound + FLOAT32_M
    assert worst > 0.1 * bound, "the bound is not vacuous: the mesh does stray from the terrain"


def _pixel_directions(cam) -> np.ndarray:
    """(H·W, 3) world directions through the pixel centres, row-major, scaled to camera
    z = 1 (a ray parameter is then a depth)."""
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    pixels = np.stack([u.ravel(), v.ravel(), np.ones(u.size)]).astype(np.float64)
    return (cam.T_world_cam[:3, :3] @ np.linalg.solve(cam.K, pixels)).T


def _ground_hits(origin: np.ndarray, directions: np.ndarray, t: np.ndarray):
    return origin + t[:, None] * directions


def test_raycast_depth_at_ground_pixels_meets_the_terrain_along_the_ray(world, scene, cells):
    cam = _ground_camera(world)
    out = Raycaster(nthreads=1).render(world, cam, scene=scene)
    ground = out["labels"] == Label.GROUND
    assert ground.mean() > 0.5
    T = cam.T_world_cam
    directions = _pixel_directions(cam)[ground.ravel()]
    depth = out["depth"][ground].astype(np.float64)
    points = _ground_hits(T[:3, 3], directions, depth)
    bound = ground_error_bound_m(world.terrain, cells)
    h, _, _ = _analytic(world.terrain, points[:, 0], points[:, 1])
    assert np.abs(points[:, 2] - h).max() <= bound + FLOAT32_M
    assert np.ptp(h) > 0.3, "the view holds relief"
    # Before its hit every ray runs above the terrain (less the bound): the first hit.
    for share in (0.25, 0.5, 0.9, 0.99):
        p = _ground_hits(T[:3, 3], directions, share * depth)
        hp, _, _ = _analytic(world.terrain, p[:, 0], p[:, 1])
        assert np.all(p[:, 2] >= hp - bound - FLOAT32_M), share


def test_lidar_scan_hits_the_ground_at_the_terrain_height(world, scene, cells):
    T = _stubble_lidar_pose(world)
    lidar = Lidar(lidar_preset("ouster_os0_64"), T)
    cloud = lidar.scan(world, "raycast", ideal=True, scene=scene)
    ground = cloud.valid & (cloud.label == Label.GROUND)
    assert ground.sum() > 5000
    p = cloud.xyz[ground].astype(np.float64) @ T[:3, :3].T + T[:3, 3]
    h, _, _ = _analytic(world.terrain, p[:, 0], p[:, 1])
    bound = ground_error_bound_m(world.terrain, cells)
    assert np.abs(p[:, 2] - h).max() <= bound + FLOAT32_M
    # A flat plane through the LiDAR's foot would miss most of these returns by far more.
    assert np.abs(p[:, 2] - (T[2, 3] - 2.5)).max() > 10 * bound


def test_rasterizer_draws_the_same_ground_as_the_raycaster(world, scene):
    from render.raster import Rasterizer

    cam = _ground_camera(world)
    ray = Raycaster(nthreads=1).render(world, cam, scene=scene)
    ras = Rasterizer().render(world, cam, ("depth", "labels"), scene=scene)
    same = (ray["labels"] == Label.GROUND) & (ras["labels"] == Label.GROUND)
    assert same.mean() > 0.5
    diff = np.abs(ray["depth"][same] - ras["depth"][same])
    assert np.median(diff) < 1e-3
    assert np.percentile(diff, 99) < 1e-2


# -- the crop on terrain --------------------------------------------------------------------


def _rows(part, cells: int) -> np.ndarray:
    return part.vertices.astype(np.float64).reshape(CROP_ROWS_PER_TILE, 8 * (cells + 1) + 8, 3)


def test_crop_rows_stand_on_the_terrain_over_the_flat_crops_footprint(world, scene, cells):
    terrain = world.terrain
    flat = build_scene(dataclasses.replace(world, terrain=None))
    crop = [p for p in scene.parts if p.name.startswith("crop.")]
    assert [p.name for p in crop] == [n for n in flat.names() if n.startswith("crop.")]
    n1 = cells + 1
    _, _, x_front = meshes._harvest_edges(world)
    rows_seen = cut_rows = 0
    for part in crop:
        rows = _rows(part, cells)
        row_normals = part.normals.astype(np.float64).reshape(rows.shape)
        boxes_flat = flat.part(part.name).vertices.astype(np.float64).reshape(-1, 24, 3)
        for row, normals, box in zip(rows, row_normals, boxes_flat, strict=True):
            if np.ptp(box, axis=0).max() == 0.0:  # no crop: one point on the ground
                assert np.ptp(row, axis=0).max() == 0.0
                h, _, _ = _analytic(terrain, row[:1, 0], row[:1, 1])
                assert abs(row[0, 2] - h[0]) < FLOAT32_M
                continue
            rows_seen += 1
            top, bottom = row[: 2 * n1], row[2 * n1 : 4 * n1]
            # The bottom on the terrain at every corner, the top CROP_HEIGHT_M above it.
            h, _, _ = _analytic(terrain, bottom[:, 0], bottom[:, 1])
            assert np.abs(bottom[:, 2] - h).max() < FLOAT32_M
            np.testing.assert_allclose(top[:, :2], bottom[:, :2], atol=0.0)
            np.testing.assert_allclose(top[:, 2] - bottom[:, 2], CROP_HEIGHT_M, atol=FLOAT32_M)
            # Top and bottom shaded with the terrain's normal (the bottom's turned down).
            _, gx, gy = _analytic(terrain, bottom[:, 0], bottom[:, 1])
            up = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
            up /= np.linalg.norm(up, axis=1, keepdims=True)
            np.testing.assert_allclose(normals[: 2 * n1], up, atol=2e-6)
            np.testing.assert_allclose(normals[2 * n1 : 4 * n1], -up, atol=2e-6)
            # The same footprint (x, y) as the flat crop's box.
            for axis in (0, 1):
                assert row[:, axis].min() == box[:, axis].min()
                assert row[:, axis].max() == box[:, axis].max()
            cut_rows += bool(row[:, 0].min() == np.float32(x_front))
    assert rows_seen > 100
    assert cut_rows > 0, "some rows start at the header's front, between cell edges"


def test_crop_rows_are_closed_outward_solids(scene, cells):
    part = next(p for p in scene.parts if p.name.startswith("crop."))
    per_row = 8 * (cells + 1) + 8
    faces = meshes._row_faces(cells)
    for row in _rows(part, cells)[:3]:
        if np.ptp(row, axis=0).max() == 0.0:
            continue
        mesh = trimesh.Trimesh(row, faces, process=True)
        assert mesh.is_watertight
        assert mesh.is_winding_consistent
        assert mesh.volume > 0.0
        footprint = np.ptp(row[:, 0]) * CROP_ROW_WIDTH_M
        assert mesh.volume == pytest.approx(footprint * CROP_HEIGHT_M, rel=1e-3)
    assert len(part.vertices) == CROP_ROWS_PER_TILE * per_row


# -- updates, specs, culling -----------------------------------------------------------------


def _part_bytes(scene: SceneGeometry, prefix: tuple[str, ...]) -> dict[str, tuple[bytes, ...]]:
    return {
        p.name: (p.vertices.tobytes(), p.normals.tobytes(), p.faces.tobytes())
        for p in scene.parts
        if p.name.startswith(prefix)
    }


def test_update_as_the_window_moves_puts_the_tiles_on_the_terrain_there(world, monkeypatch):
    scene = build_scene(world)
    counts = {p.name: (len(p.vertices), len(p.faces)) for p in scene.parts}
    versions = {p.name: p.version for p in scene.parts}
    # Two tiles on, the header has passed wholly over tiles that stood ahead of it.
    for k in (1, 2):
        moved = world_after(world, k * SHIFT_S)
        assert _snap(moved) != _snap(world)
        update_scene(scene, moved)
        assert {p.name: (len(p.vertices), len(p.faces)) for p in scene.parts} == counts
        # The updated tiles are those a scene built from nothing at the new place has.
        with monkeypatch.context() as m:
            m.setattr(meshes, "_TILE_CACHE", meshes._TileCache(meshes.TERRAIN_TILE_CACHE_SIZE))
            fresh = build_scene(moved)
        assert fresh.names() == scene.names()
        want = _part_bytes(fresh, ("ground.", "crop."))
        assert _part_bytes(scene, ("ground.", "crop.")) == want
        assert all(p.version == versions[p.name] + k for p in _ground_parts(scene))
    si, _sj = _snap(moved)
    part = scene.part(f"ground.{_slots().index((0, 0))}")
    v = part.vertices.astype(np.float64)
    assert v[:, 0].min() == pytest.approx(si * TILE_M, abs=1e-5)
    h, _, _ = _analytic(moved.terrain, v[:, 0], v[:, 1])
    assert np.abs(v[:, 2] - h).max() < FLOAT32_M
    # Within the tile the ground stays as it is: same arrays, same version.
    later = world_after(moved, 0.5)
    assert _snap(later) == _snap(moved)
    before = {p.name: p.version for p in _ground_parts(scene)}
    update_scene(scene, later)
    assert {p.name: p.version for p in _ground_parts(scene)} == before


def test_update_takes_the_same_terrain_rebuilt_and_refuses_another(world):
    scene = build_scene(world)
    same = Terrain(
        world.terrain.kx.copy(),
        world.terrain.ky.copy(),
        world.terrain.phase.copy(),
        world.terrain.amp,
    )
    update_scene(scene, dataclasses.replace(world, terrain=same))
    other = Terrain.from_spec(dataclasses.replace(TERRAIN, seed=4))
    with pytest.raises(ValueError, match="terrain"):
        update_scene(scene, dataclasses.replace(world, terrain=other))
    with pytest.raises(ValueError, match="terrain"):
        update_scene(scene, dataclasses.replace(world, terrain=None))


def test_culled_tiles_are_wholly_outside_the_view_on_terrain(world, scene):
    cam = _ground_camera(world)
    culled = set(build_scene(world, [cam]).names())
    tiles = [n for n in scene.names() if n.startswith(("ground.", "crop."))]
    kept = [n for n in tiles if n in culled]
    assert 0 < len(kept) < len(tiles)
    for name in set(tiles) - culled:
        assert not box_in_view(scene.part(name).bounds(), cam), name


def _contains(box: np.ndarray, points: np.ndarray) -> bool:
    return bool(np.all(points >= box[0]) and np.all(points <= box[1]))


def _path_to_the_terrain(world: WorldState) -> np.ndarray:
    """Eq. 3.2 from the boot (cart frame, mapped into the world), sampled every 0.1 ms
    until it lies below the terrain: (n, 3) world m."""
    T = world.T_world_cart
    t = np.linspace(0.0, 4.0, 40001)
    path = particles.trajectory_cart_m(world, t) @ T[:3, :3].T + T[:3, 3]
    below = np.flatnonzero(path[:, 2] < _terrain(world).height(path[:, 0], path[:, 1]))
    return path[: int(below[0]) + 1]


def _raised(world: WorldState, dz_m: float) -> WorldState:
    """``world`` with the cart, the combine's auger and the boot ``dz_m`` higher (the
    terrain left where it is): a stream with metres more to fall beside the cart."""
    up = np.array([0.0, 0.0, dz_m])
    T = world.T_world_cart.copy()
    T[:3, 3] += up
    return dataclasses.replace(
        world,
        T_world_cart=T,
        boot_world_m=world.boot_world_m + up,
        auger_pivot_world_m=world.auger_pivot_world_m + up,
    )


def test_stream_box_reaches_the_terrain_below_the_world_plane_and_the_carts_ground():
    scenario = _with_terrain(HILLSIDE)
    world = scenario.world_at(0.0)
    assert world.auger_on
    for w in (world, _raised(world, 3.0)):
        down = _path_to_the_terrain(w)
        assert down[-1, 2] < -1.0, "the stream meets the ground below z = 0"
        box = meshes._stream_box(w)
        assert _contains(box, down)
        assert _contains(box, particles.stream_centres(w, np.random.default_rng(1)))


def test_dust_box_holds_the_dust_on_a_hillside():
    scenario = _with_terrain(HILLSIDE)
    scenario = dataclasses.replace(
        scenario, dust=dataclasses.replace(scenario.dust, density_per_m3=200.0)
    )
    world = scenario.world_at(0.0)
    # In the cart, and spilled 4 m beyond its far wall (onto the cart's ground there).
    beside = (0.0, 0.5 * world.cart.width_m + 4.0)
    for w in (world, dataclasses.replace(world, impact_xy_m=beside)):
        box = meshes._dust_box(w)
        for seed in range(3):
            dust = particles.dust_centres(w, np.random.default_rng(seed))
            assert len(dust) == particles.dust_capacity(w) > 0
            assert _contains(box, dust)


def test_tile_edges_meet_their_neighbours_and_the_window_bit_for_bit():
    for cells in range(1, GROUND_MAX_CELLS + 1):
        for i in range(-60, 60):
            edges = meshes._tile_edges(i, cells)
            assert edges[0] == i * TILE_M
            assert edges[-1] == meshes._tile_edges(i + 1, cells)[0] == (i + 1) * TILE_M
            assert np.all(np.diff(edges) > 0.0)


# -- limits ---------------------------------------------------------------------------------


def test_a_bare_hillside_is_one_exact_cell_per_tile():
    terrain = Terrain.from_spec(TerrainSpec(slope_deg=10.0, slope_azimuth_deg=45.0))
    assert ground_cells(terrain) == 1
    assert ground_error_bound_m(terrain, 1) == 0.0
    world = _with_terrain(TerrainSpec(slope_deg=10.0, slope_azimuth_deg=45.0)).world_at(0.0)
    scene = build_scene(world)
    for part in _ground_parts(scene):
        v = part.vertices.astype(np.float64)
        assert len(v) == 4
        h, _, _ = _analytic(world.terrain, v[:, 0], v[:, 1])
        assert np.abs(v[:, 2] - h).max() < FLOAT32_M


def test_roughest_shortest_steepest_terrain_caps_the_cells_and_stays_finite():
    spec = TerrainSpec(
        roughness_m=0.5, correlation_length_m=2.0, seed=11, slope_deg=15.0, slope_azimuth_deg=-360.0
    )
    terrain = Terrain.from_spec(spec)
    assert ground_cells(terrain) == GROUND_MAX_CELLS
    assert GROUND_TOLERANCE_M < ground_error_bound_m(terrain, GROUND_MAX_CELLS) < 1.0
    vertices, normals = meshes.terrain_ground_tile(terrain, 3, -2, GROUND_MAX_CELLS)
    assert np.isfinite(vertices).all()
    assert np.isfinite(normals).all()
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    with pytest.raises(ValueError, match="cells"):
        ground_error_bound_m(terrain, 0)


# -- the raycaster's reuse by content --------------------------------------------------------


def test_raycaster_reuses_unchanged_terrain_tiles_and_casts_what_a_fresh_one_casts(world):
    cam = _ground_camera(world)
    directions = _pixel_directions(cam)
    origins = np.broadcast_to(cam.T_world_cam[:3, 3], directions.shape)
    shared = Raycaster(nthreads=1)
    worlds = [world, world, world_after(world, 0.5), world_after(world, 1.0)]
    builds = []
    for w in worlds:
        scene = build_scene(w, [cam])  # a new scene every frame
        got = shared.cast(origins, directions, scene)
        builds.append(shared.builds)
        want = Raycaster(nthreads=1).cast(origins, directions, scene)
        for name in ("t", "label", "part_index", "normal"):
            assert getattr(got, name).tobytes() == getattr(want, name).tobytes(), name
    # The same content again builds nothing; a frame later the unchanged ground and crop
    # get a layer of their own, and the next frame casts that layer again.
    assert builds[1] == builds[0]
    assert builds[2] - builds[1] == 2
    assert builds[3] - builds[2] == 1
