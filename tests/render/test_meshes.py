"""Scene meshes: the grain surface (Eq. 3.18), vehicles, particles, culling, updates."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from render import particles, vehicles
from render.geometry import Label
from render.meshes import (
    GRAIN_SINK_M,
    TILE_M,
    MeshScene,
    box_faces,
    box_in_view,
    boxes,
    build_scene,
    grain_surface,
    transform_points,
    update_scene,
)
from scenes import Heightmap, load_scenario
from scenes.constants import GRAVITY_MPS2
from scenes.specs import MeshFileSpec
from scenes.world import MountSpec, WorldState
from sensors.camera import PinholeCamera
from sensors.mounts import mount_pose

VEHICLE_PREFIXES = ("cart", "grain", "combine", "auger", "tractor")


def _with_grain(world: WorldState, z: np.ndarray) -> WorldState:
    hm = world.grain
    grain = Heightmap(hm.origin_xy_m, hm.cell_xy_m, z.astype(np.float32), np.isfinite(z))
    return dataclasses.replace(world, grain=grain)


def _cell_grid(world: WorldState) -> tuple[np.ndarray, np.ndarray]:
    x, y = world.grain.cell_centres()
    return np.meshgrid(x, y, indexing="ij")


def _pile(world: WorldState) -> np.ndarray:
    """(nx, ny) heights of a cone of grain (23° slopes, 1.2 m high) on the cart floor."""
    X, Y = _cell_grid(world)
    x, y = world.impact_xy_m
    cone = 1.2 - math.tan(math.radians(23.0)) * np.hypot(X - x, Y - y)
    return np.maximum(world.cart.floor_z(X, Y), cone)


def _landing(world: WorldState) -> tuple[float, float]:
    """Where Eq. 3.2 from the boot first meets ``world``'s surface, cart-frame (x, y) m."""
    t = np.linspace(0.0, 2.0, 20001)
    path = particles.trajectory_cart_m(world, t)
    surface = np.array([particles.surface_height_m(world, x, y) for x, y in path[:, :2]])
    k = int(np.flatnonzero(path[:, 2] <= surface)[0])
    return float(path[k, 0]), float(path[k, 1])


@pytest.fixture(scope="module")
def world() -> WorldState:
    """The default scenario at the start of the unload (auger pouring) with a pile of grain
    in the cart and the stream landing on it (set directly, so these tests do not depend
    on the fill model)."""
    w = load_scenario("default").world_at(0.0)
    assert w.auger_on
    w = _with_grain(w, _pile(w))
    return dataclasses.replace(w, impact_xy_m=_landing(w))


def _advance(world: WorldState, dt_s: float) -> WorldState:
    """``world`` ``dt_s`` later as the Timeline places it: every pose moved along x at the
    ground speed, the grain unchanged."""
    dx = np.array([load_scenario("default").ground_speed_mps * dt_s, 0.0, 0.0])

    def moved(T: np.ndarray) -> np.ndarray:
        T = T.copy()
        T[:3, 3] += dx
        return T

    return dataclasses.replace(
        world,
        t_s=world.t_s + dt_s,
        T_world_combine=moved(world.T_world_combine),
        T_world_cart=moved(world.T_world_cart),
        T_world_tractor=moved(world.T_world_tractor),
        auger_pivot_world_m=world.auger_pivot_world_m + dx,
        boot_world_m=world.boot_world_m + dx,
    )


def _to_cart(world: WorldState, points_world: np.ndarray) -> np.ndarray:
    return transform_points(np.linalg.inv(world.T_world_cart), points_world)


def _camera(
    world: WorldState, xyz: tuple[float, float, float], yaw: float, pitch: float, hfov=60.0
):
    mount = MountSpec(kind="world", xyz_m=xyz, yaw_deg=yaw, pitch_deg=pitch)
    return PinholeCamera.from_hfov(320, 240, hfov, mount_pose(mount, world))


# -- the grain surface (Eq. 3.18) -----------------------------------------------------------


def test_grain_vertices_are_the_heightmap_at_interior_cells(world):
    X, Y = _cell_grid(world)
    z = world.cart.floor_z(X, Y) + 0.3 + 0.2 * np.sin(X) * np.cos(2 * Y)
    w = _with_grain(world, z)
    part = build_scene(w).part("grain")
    nx, ny = w.grain.shape
    v = part.vertices.reshape(nx, ny, 3)
    t = w.T_world_cart[:3, 3]
    assert np.array_equal(w.T_world_cart[:3, :3], np.eye(3))
    h = w.grain.z.astype(np.float64)
    expected = np.stack([X + t[0], Y + t[1], h + t[2]], axis=-1).astype(np.float32)
    assert np.array_equal(v[1:-1, 1:-1], expected[1:-1, 1:-1])
    assert part.faces.shape == (2 * (nx - 1) * (ny - 1), 3)
    assert part.label is Label.GRAIN


def test_grain_edges_lie_on_the_inner_wall_planes(world):
    surface, _ = grain_surface(world)
    nx, ny = world.grain.shape
    p = _to_cart(world, surface).reshape(nx, ny, 3)
    half_l, half_w = 0.5 * world.cart.length_m, 0.5 * world.cart.width_m
    np.testing.assert_allclose(p[0, :, 0], -half_l, atol=1e-9)
    np.testing.assert_allclose(p[-1, :, 0], half_l, atol=1e-9)
    np.testing.assert_allclose(p[:, 0, 1], -half_w, atol=1e-9)
    np.testing.assert_allclose(p[:, -1, 1], half_w, atol=1e-9)
    assert np.all(np.abs(p[1:-1, :, 0]) < half_l)
    assert np.all(np.abs(p[:, 1:-1, 1]) < half_w)


def test_grain_normals_of_a_tilted_plane_are_the_analytic_normal(world):
    X, Y = _cell_grid(world)
    a, b = 0.1, -0.05
    w = _with_grain(world, 1.0 + a * X + b * Y)
    part = build_scene(w).part("grain")
    n = part.normals.astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    analytic = np.array([-a, -b, 1.0]) / math.sqrt(a * a + b * b + 1.0)
    np.testing.assert_allclose(n, np.broadcast_to(analytic, n.shape), atol=1e-5)
    # Faces are counter-clockwise seen from above: their normals agree with the vertex normals.
    tri = part.vertices[part.faces].astype(np.float64)
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(face_n @ analytic > 0.0)


def test_grain_follows_a_rotated_cart_pose(world):
    yaw = math.radians(30.0)
    T = world.T_world_cart.copy()
    T[:3, :3] = [
        [math.cos(yaw), -math.sin(yaw), 0.0],
        [math.sin(yaw), math.cos(yaw), 0.0],
        [0, 0, 1],
    ]
    w = dataclasses.replace(world, T_world_cart=T)
    X, Y = _cell_grid(w)
    v = build_scene(w).part("grain").vertices.reshape(*X.shape, 3)
    h = w.grain.z.astype(np.float64)
    cart = np.stack([X, Y, h], axis=-1)[1:-1, 1:-1].reshape(-1, 3)
    thick = (h - w.cart.floor_z(X, Y))[1:-1, 1:-1].ravel() >= 1e-3
    expected = (cart @ T[:3, :3].T + T[:3, 3])[thick]
    np.testing.assert_allclose(v[1:-1, 1:-1].reshape(-1, 3)[thick], expected, atol=2e-5)


def test_grain_never_below_the_floor_and_invalid_cells_take_the_floor(world):
    X, Y = _cell_grid(world)
    floor_c = world.cart.floor_z(X, Y)
    z = floor_c + 0.05
    z[::7, :] = -1.0  # below the floor: clamped to it
    z[3::11, 5] = np.nan  # invalid: the floor
    w = _with_grain(world, z)
    p = _to_cart(w, grain_surface(w)[0]).reshape(*X.shape, 3)
    floor_v = w.cart.floor_z(p[..., 0], p[..., 1])
    thickness = p[..., 2] - floor_v
    empty = ~np.isfinite(z) | (z < floor_c)
    interior = np.zeros_like(empty)
    interior[1:-1, 1:-1] = True
    # Empty cells (clamped or invalid) sit just under the floor, hidden by it ...
    np.testing.assert_allclose(thickness[empty & interior], -GRAIN_SINK_M, atol=1e-9)
    # ... and every cell with grain is on or above it.
    assert np.all(thickness[~empty] >= -1e-9)
    np.testing.assert_allclose(thickness[~empty & interior], 0.05, atol=1e-6)


# -- vehicles -----------------------------------------------------------------------------


def test_cart_floor_vertices_follow_the_hopper_floor(world):
    cart = world.cart
    assert cart.floor.kind == "hopper"
    part = build_scene(world).part("cart")
    p = _to_cart(world, part.vertices.astype(np.float64))
    half_l, half_w = 0.5 * cart.length_m, 0.5 * cart.width_m
    inside = (np.abs(p[:, 0]) < half_l - 1e-4) & (np.abs(p[:, 1]) < half_w - 1e-4)
    inside &= (p[:, 2] > -1e-4) & (p[:, 2] < cart.depth_m - 1e-4)  # not the underside
    floor = cart.floor_z(p[inside, 0], p[inside, 1])
    np.testing.assert_allclose(p[inside, 2], floor, atol=2e-5)
    assert np.any(floor < 1e-6)  # the trough ...
    assert np.any(floor > 0.25)  # ... and the slopes are meshed
    # Nothing of the body lies inside the grain space above the floor.
    solid_inside = inside & (p[:, 2] > cart.floor_z(p[:, 0], p[:, 1]) + 1e-4)
    assert not np.any(solid_inside)


def _vehicle_parts(world):
    tarp = dataclasses.replace(world.cart, tarp_bows=3)
    return (
        vehicles.cart_parts(tarp)
        + vehicles.combine_parts(world.combine)
        + vehicles.tractor_parts(world.tractor)
        + [
            vehicles.auger_part(
                world.auger_pivot_world_m, world.boot_world_m, world.combine.auger_tube_radius_m
            )
        ]
    )


def test_closed_parts_are_watertight_outward_solids(world):
    parts = _vehicle_parts(world)
    assert {p.name for p in parts} >= {"cart", "cart.wheels", "cart.tarp_bows", "combine.header"}
    for part in parts:
        mesh = trimesh.Trimesh(part.vertices, part.faces)
        assert mesh.is_watertight, part.name
        assert mesh.is_winding_consistent, part.name
        assert mesh.volume > 0.0, part.name
        np.testing.assert_allclose(np.linalg.norm(part.normals, axis=1), 1.0, atol=1e-9)
        # Vertex normals agree with the faces they shade (outward).
        tri_n = part.normals[part.faces].mean(axis=1)
        face_n = trimesh.Trimesh(part.vertices, part.faces, process=False).face_normals
        assert np.all(np.sum(tri_n * face_n, axis=1) > 0.0), part.name


def test_crop_boxes_and_particles_are_outward_solids():
    lo, hi = np.array([[0.0, 0.0, 0.0]]), np.array([[2.0, 0.5, 1.5]])
    v, n = boxes(lo, hi)
    box = trimesh.Trimesh(v, box_faces(1))
    assert box.is_watertight
    assert box.volume == pytest.approx(1.5)
    face_n = trimesh.Trimesh(v, box_faces(1), process=False).face_normals
    np.testing.assert_allclose(n[box_faces(1)].mean(axis=1), face_n, atol=1e-12)
    v, _ = particles.octahedra(np.zeros((1, 3)), 0.03, 1, np.zeros(3))
    octa = trimesh.Trimesh(v, particles.octahedra_faces(1))
    assert octa.is_watertight
    assert octa.volume == pytest.approx(4.0 / 3.0 * 0.015**3)


def test_cart_proportions_follow_the_spec(world):
    cart = world.cart
    parts = {p.name: p for p in vehicles.cart_parts(cart)}
    lo, hi = parts["cart"].vertices.min(axis=0), parts["cart"].vertices.max(axis=0)
    outer = cart.wall_thickness_m + vehicles.RIM_LIP_OUT_M
    np.testing.assert_allclose(hi[:2], [0.5 * cart.length_m + outer, 0.5 * cart.width_m + outer])
    np.testing.assert_allclose(lo[:2], -hi[:2])
    assert hi[2] == pytest.approx(cart.depth_m)
    wheels = parts["cart.wheels"].vertices
    assert wheels[:, 2].min() == pytest.approx(-cart.floor_height_m, abs=1e-9)  # on the ground
    assert np.ptp(wheels[:, 2]) == pytest.approx(cart.wheel_diameter_m, abs=1e-9)
    frame = parts["cart.frame"].vertices
    front = 0.5 * cart.length_m + cart.wall_thickness_m
    assert frame[:, 0].max() == pytest.approx(front + cart.hitch_length_m, abs=0.15)


def test_auger_tube_runs_from_pivot_to_boot(world):
    part = build_scene(world).part("auger")
    pivot, boot = world.auger_pivot_world_m, world.boot_world_m
    v = part.vertices.astype(np.float64)
    for end in (pivot, boot):  # the tube's cap centres
        assert np.min(np.linalg.norm(v - end, axis=1)) < 1e-5
    axis = (boot - pivot) / np.linalg.norm(boot - pivot)
    along = (v - pivot) @ axis
    radial = np.linalg.norm(v - pivot - along[:, None] * axis, axis=1)
    tube = along < np.linalg.norm(boot - pivot) - 1.0  # away from the spout
    np.testing.assert_allclose(radial[tube].max(), world.combine.auger_tube_radius_m, atol=1e-5)
    # The spout hangs around the boot, below and above it.
    spout = np.linalg.norm(v[:, :2] - boot[:2], axis=1) <= vehicles.SPOUT_RADIUS_M + 1e-5
    assert v[spout, 2].min() == pytest.approx(boot[2] - vehicles.SPOUT_BELOW_BOOT_M, abs=1e-5)


def test_scene_parts_have_their_labels_and_stable_names(world):
    scene = build_scene(world)
    names = scene.names()
    assert len(names) == len(set(names))
    for name in ["cart", "cart.wheels", "grain", "combine", "combine.header", "auger", "tractor"]:
        assert name in names
    assert "grain_stream" in names
    assert "dust" not in names  # the default dust density is 0
    assert any(n.startswith("ground.") for n in names)
    assert any(n.startswith("crop.") for n in names)
    expected = {
        "ground": Label.GROUND,
        "crop": Label.CROP,
        "cart": Label.CART,
        "combine": Label.COMBINE,
    }
    expected |= {"auger": Label.AUGER, "tractor": Label.TRACTOR, "grain_stream": Label.GRAIN_STREAM}
    for part in scene.parts:
        assert part.label is expected.get(part.name.split(".")[0], part.label), part.name
    # The crop stands only right of the harvested strip or ahead of the header.
    y_right = -0.5 * world.combine.header_width_m
    for part in scene.parts:
        if part.name.startswith("crop."):
            rows = part.vertices.reshape(-1, 24, 3)
            live = np.ptp(rows, axis=1).max(axis=1) > 0
            y = rows[live].mean(axis=1)[:, 1]
            x_min = rows[live].min(axis=1)[:, 0]
            ahead = x_min >= world.T_world_combine[0, 3] + 0.25 * world.combine.length_m
            assert np.all((y < y_right) | ahead), part.name
    assert build_scene(world).names() == names


# -- particles ------------------------------------------------------------------------------


def _stream(world):
    return particles.particle_centres(build_scene(world).part("grain_stream").vertices)


def test_stream_count_follows_the_flow(world):
    full = world.combine.max_flow_m3s
    counts = [
        len(_stream(dataclasses.replace(world, flow_m3s=f))) for f in (full, 0.5 * full, 0.1 * full)
    ]
    n = particles.STREAM_PARTICLES_AT_MAX_FLOW
    assert counts == [n, round(0.5 * n), round(0.1 * n)]
    off = dataclasses.replace(world, flow_m3s=0.0)
    part = build_scene(off).part("grain_stream")
    assert len(particles.particle_centres(part.vertices)) == 0
    np.testing.assert_allclose(
        part.vertices, np.broadcast_to(world.boot_world_m, part.vertices.shape), atol=1e-5
    )
    assert len(part.faces) == 8 * n


def test_stream_particles_follow_eq_3_2_from_boot_to_impact(world):
    centres = _stream(world)
    boot = world.boot_world_m
    impact = particles.impact_point_world(world)
    v = world.exit_velocity_cart_mps
    # Time of each particle from its height: z = z0 + vz·t − g·t²/2 (vz < 0 here).
    dz = boot[2] - centres[:, 2]
    t = (v[2] + np.sqrt(v[2] ** 2 + 2.0 * GRAVITY_MPS2 * dz)) / GRAVITY_MPS2
    on_path = boot[:2] + t[:, None] * v[:2]
    off = np.linalg.norm(centres[:, :2] - on_path, axis=1)
    assert off.max() <= particles.STREAM_RADIUS_M + 1e-4
    assert centres[:, 2].min() >= impact[2] - 1e-4
    assert centres[:, 2].max() <= boot[2] + 1e-4
    t_hit = particles.stream_fall_time_s(world)
    assert t.max() == pytest.approx(t_hit, rel=0.02)
    np.testing.assert_allclose(boot[:2] + t_hit * v[:2], impact[:2], atol=1e-9)


def test_dust_count_follows_density_within_the_cap_and_the_cloud(world):
    for density, expected in ((100.0, None), (1e5, particles.DUST_MAX_PARTICLES)):
        dust = dataclasses.replace(world.dust, density_per_m3=density)
        w = dataclasses.replace(world, dust=dust)
        volume = 2.0 / 3.0 * math.pi * dust.cloud_radius_m**3
        n = round(density * volume) if expected is None else expected
        part = build_scene(w).part("dust")
        assert part.label is Label.DUST
        centres = particles.particle_centres(part.vertices)
        assert len(centres) == n
        impact = particles.impact_point_world(w)
        assert np.linalg.norm(centres - impact, axis=1).max() <= dust.cloud_radius_m + 1e-4
        assert centres[:, 2].min() >= impact[2] - 1e-4
        size = np.ptp(part.vertices.reshape(-1, 6, 3)[:1], axis=1).max()
        assert size == pytest.approx(dust.particle_size_m, rel=1e-4)
    off = dataclasses.replace(w, flow_m3s=0.0)
    assert len(particles.particle_centres(build_scene(off).part("dust").vertices)) == 0


def test_same_world_gives_identical_bytes_and_frames_differ(world):
    dusty = dataclasses.replace(world, dust=dataclasses.replace(world.dust, density_per_m3=50.0))
    a, b = build_scene(dusty), build_scene(dusty)
    assert a.names() == b.names()
    for pa, pb in zip(a.parts, b.parts, strict=True):
        assert pa.vertices.tobytes() == pb.vertices.tobytes(), pa.name
        assert pa.normals.tobytes() == pb.normals.tobytes(), pa.name
        assert pa.faces.tobytes() == pb.faces.tobytes(), pa.name
    later = dataclasses.replace(dusty, t_s=dusty.t_s + 0.001)
    c = build_scene(later)
    assert c.part("grain_stream").vertices.tobytes() != a.part("grain_stream").vertices.tobytes()
    assert c.part("dust").vertices.tobytes() != a.part("dust").vertices.tobytes()


# -- update_scene ---------------------------------------------------------------------------


def test_update_changes_only_what_moved(world):
    w0 = _advance(world, 5.0)
    scene = build_scene(w0)
    arrays = {p.name: (p.vertices, p.normals, p.faces.copy()) for p in scene.parts}
    update_scene(scene, w0)
    assert all(p.version == 0 for p in scene.parts)

    # Only the grain changes: only the grain gets a new version.
    X, Y = _cell_grid(w0)
    z = w0.cart.floor_z(X, Y) + 0.4 + 0.1 * X
    w_grain = _with_grain(w0, z)
    update_scene(scene, w_grain)
    changed = {p.name for p in scene.parts if p.version}
    assert changed == {"grain"}
    grain = scene.part("grain")
    expected = grain_surface(w_grain)[0].astype(np.float32)
    assert np.array_equal(grain.vertices, expected)

    # Only the tractor moves.
    T = w_grain.T_world_tractor.copy()
    T[1, 3] += 0.1524
    update_scene(scene, dataclasses.replace(w_grain, T_world_tractor=T))
    changed = {p.name for p in scene.parts if p.version}
    assert changed == {"grain", "tractor", "tractor.cab", "tractor.wheels"}

    # A later time: vehicles, grain, stream move; ground tiles stay (same tile of the window).
    w1 = _with_grain(_advance(w0, 0.2), _pile(w0) + 0.01)
    before = {p.name: p.version for p in scene.parts}
    update_scene(scene, w1)
    bumped = {p.name for p in scene.parts if p.version > before[p.name]}
    assert {"cart", "combine", "auger", "tractor", "grain", "grain_stream"} <= bumped
    assert not any(n.startswith("ground.") for n in bumped)
    for p in scene.parts:
        v, n, f = arrays[p.name]
        assert p.vertices is v, p.name  # in place
        assert p.normals is n, p.name
        assert np.array_equal(p.faces, f), p.name
    np.testing.assert_allclose(
        scene.part("grain").vertices, grain_surface(w1)[0].astype(np.float32), atol=0
    )
    fresh = build_scene(w1)
    for p in fresh.parts:
        np.testing.assert_allclose(
            scene.part(p.name).vertices, p.vertices, atol=1e-4, err_msg=p.name
        )


def test_auger_moved_with_the_combine_equals_the_auger_built_in_place(world):
    """The auger is kept in the combine frame and moved with it; a boot that swings in
    that frame, or a combine that rolls (the spout stays vertical), rebuilds it."""
    scene = build_scene(world)

    def expected(w: WorldState) -> np.ndarray:
        r = w.combine.auger_tube_radius_m
        return vehicles.auger_part(w.auger_pivot_world_m, w.boot_world_m, r).vertices

    later = _advance(world, 3.0)
    swung = dataclasses.replace(later, boot_world_m=later.boot_world_m + np.array([0.3, -0.2, 0.1]))
    roll = np.eye(4)
    roll[:3, :3] = vehicles.rpy_matrix((4.0, 0.0, 0.0))
    rolled = dataclasses.replace(later, T_world_combine=later.T_world_combine @ roll)
    for w in (later, swung, rolled, later):
        update_scene(scene, w)
        auger = scene.part("auger")
        np.testing.assert_allclose(auger.vertices, expected(w), rtol=0, atol=1e-5)


def test_ground_window_follows_the_combine_by_whole_tiles(world):
    w0 = world
    scene = build_scene(w0)
    later = dataclasses.replace(w0, T_world_combine=w0.T_world_combine.copy())
    later.T_world_combine[0, 3] += 1.5 * TILE_M
    tile = scene.part("ground.0")
    before = tile.vertices.copy()
    update_scene(scene, later)
    np.testing.assert_allclose(
        tile.vertices - before, np.tile([TILE_M, 0.0, 0.0], (4, 1)), atol=1e-4
    )
    assert tile.version == 1


def test_update_rejects_another_scenario(world):
    scene = build_scene(world)
    assert isinstance(scene, MeshScene)
    other = dataclasses.replace(world, cart=dataclasses.replace(world.cart, depth_m=2.0))
    with pytest.raises(ValueError, match="build_scene"):
        update_scene(scene, other)
    from render.geometry import SceneGeometry

    with pytest.raises(TypeError):
        update_scene(SceneGeometry(list(scene.parts)), world)


# -- culling --------------------------------------------------------------------------------


def test_camera_over_the_cart_skips_tiles_behind_it(world):
    cart_xyz = world.T_world_cart[:3, 3]
    cam = _camera(world, (cart_xyz[0], cart_xyz[1], 14.0), 0.0, 90.0)
    scene = build_scene(world, [cam])
    names = set(scene.names())
    full = set(build_scene(world).names())
    assert {"cart", "grain"} <= names
    tiles = [n for n in full if n.startswith(("ground.", "crop."))]
    kept = [n for n in tiles if n in names]
    assert 0 < len(kept) < len(tiles) / 2
    # The slots two and more tiles behind the combine's (a <= -2: ground.0 .. ground.13)
    # are far behind the camera's footprint.
    assert not names & {f"ground.{k}" for k in range(14)}
    # Every tile left out is wholly outside the view, and lies far from the cart.
    whole = build_scene(world)
    for name in set(tiles) - names:
        assert not box_in_view(whole.part(name).bounds(), cam), name


def test_camera_looking_away_builds_no_vehicle_parts(world):
    cart_xyz = world.T_world_cart[:3, 3]
    # 30 m behind everything, looking backwards and up at the sky.
    cam = _camera(world, (cart_xyz[0] - 60.0, 0.0, 3.0), 180.0, -45.0)
    names = build_scene(world, [cam]).names()
    assert not [n for n in names if n.startswith(VEHICLE_PREFIXES)]
    assert build_scene(world, []).names() == []


@settings(max_examples=60, deadline=None)
@given(
    centre=st.tuples(*[st.floats(-30.0, 30.0)] * 3),
    size=st.tuples(*[st.floats(0.1, 8.0)] * 3),
    yaw=st.floats(-180.0, 180.0),
    pitch=st.floats(-80.0, 80.0),
)
def test_box_culling_is_conservative(world, centre, size, yaw, pitch):
    cam = _camera(world, (0.0, 0.0, 0.0), yaw, pitch, hfov=70.0)
    box = np.array([np.subtract(centre, size), np.add(centre, size)]) * 0.5
    rng = np.random.default_rng(0)
    points = box[0] + rng.random((400, 3)) * (box[1] - box[0])
    uv, depth = cam.project(points)
    seen = (depth > 0) & np.all((uv >= -0.5) & (uv <= [cam.width - 0.5, cam.height - 0.5]), axis=1)
    if np.any(seen):
        assert box_in_view(box, cam)


# -- user meshes ----------------------------------------------------------------------------


def test_user_obj_replaces_the_cart_body(world, tmp_path):
    # An asymmetric, off-centre slab, so every axis and sign of the pose shows.
    slab = trimesh.creation.box(extents=(2.0, 1.0, 0.5))
    slab.apply_translation((0.3, 0.2, 0.1))
    slab.export(tmp_path / "slab.obj")
    spec = MeshFileSpec(
        path="slab.obj", xyz_m=(1.0, 2.0, 3.0), rpy_deg=(90.0, 0.0, 90.0), scale=0.5
    )
    w = dataclasses.replace(world, cart=dataclasses.replace(world.cart, mesh=spec))
    scene = build_scene(w, base_dir=tmp_path)
    names = scene.names()
    assert "cart" in names
    assert "cart.wheels" not in names
    assert "cart.frame" not in names
    assert "grain" in names
    part = scene.part("cart")
    assert part.label is Label.CART
    local = _to_cart(w, part.vertices.astype(np.float64))
    # Roll 90° about x maps (x, y, z) to (x, −z, y); yaw 90° about z then to (z, x, y).
    loaded = np.asarray(trimesh.load_mesh(tmp_path / "slab.obj").vertices)
    expected = 0.5 * loaded[:, [2, 0, 1]] + (1.0, 2.0, 3.0)
    np.testing.assert_allclose(
        np.unique(local.round(5), axis=0), np.unique(expected.round(5), axis=0), atol=2e-5
    )
    np.testing.assert_allclose(local.min(axis=0), [0.925, 1.65, 2.85], atol=1e-5)
    np.testing.assert_allclose(local.max(axis=0), [1.175, 2.65, 3.35], atol=1e-5)


def test_user_mesh_with_absolute_path_replaces_the_tractor(world, tmp_path):
    slab = trimesh.creation.box(extents=(2.0, 1.0, 1.0))
    slab.export(tmp_path / "slab.stl")
    spec = MeshFileSpec(path=str(tmp_path / "slab.stl"), rpy_deg=(0.0, 0.0, 90.0))
    w = dataclasses.replace(world, tractor=dataclasses.replace(world.tractor, mesh=spec))
    scene = build_scene(w)
    assert [n for n in scene.names() if n.startswith("tractor")] == ["tractor"]
    local = transform_points(np.linalg.inv(w.T_world_tractor), scene.part("tractor").vertices)
    np.testing.assert_allclose(np.ptp(local, axis=0), [1.0, 2.0, 1.0], atol=1e-5)


def test_user_glb_with_several_geometries_is_concatenated(world, tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(extents=(1, 1, 1)), node_name="a")
    scene.add_geometry(
        trimesh.creation.box(extents=(1, 1, 1)),
        node_name="b",
        transform=trimesh.transformations.translation_matrix((0.0, 0.0, 3.0)),
    )
    scene.export(tmp_path / "two.glb")
    spec = MeshFileSpec(path="two.glb")
    w = dataclasses.replace(world, combine=dataclasses.replace(world.combine, mesh=spec))
    built = build_scene(w, base_dir=tmp_path)
    assert "combine.header" not in built.names()
    assert "auger" in built.names()
    part = built.part("combine")
    assert len(part.faces) == 24
    local = transform_points(np.linalg.inv(w.T_world_combine), part.vertices.astype(np.float64))
    np.testing.assert_allclose(local[:, 2].min(), -0.5, atol=1e-5)
    np.testing.assert_allclose(local[:, 2].max(), 3.5, atol=1e-5)


def test_missing_or_unreadable_mesh_file_names_path_and_vehicle(world, tmp_path):
    spec = MeshFileSpec(path="nowhere/cart.ply")
    w = dataclasses.replace(world, cart=dataclasses.replace(world.cart, mesh=spec))
    with pytest.raises(ValueError, match=r"cart.*nowhere/cart\.ply"):
        build_scene(w, base_dir=tmp_path)
    (tmp_path / "broken.stl").write_bytes(b"\x00garbage")
    spec = MeshFileSpec(path="broken.stl")
    w = dataclasses.replace(world, tractor=dataclasses.replace(world.tractor, mesh=spec))
    with pytest.raises(ValueError, match=r"tractor.*broken\.stl"):
        build_scene(w, base_dir=tmp_path)
