"""The mesh cache of build_scene and the raycaster's reuse of unchanged geometry: both give
the bytes a build or a cast from nothing gives."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
import trimesh

from render import meshes
from render.geometry import SceneGeometry
from render.meshes import (
    MESH_CACHE_SIZE,
    build_scene,
    clear_mesh_cache,
    mesh_cache_stats,
    update_scene,
)
from render.raycast import Raycaster
from scenes import Heightmap, load_scenario
from scenes.specs import MeshFileSpec
from scenes.world import WorldState
from sensors.lidar import Lidar

#: Lookups one build_scene of a world makes with nothing culled: cart, combine, tractor,
#: auger.
LOOKUPS_PER_BUILD = 4


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("default")


@pytest.fixture(scope="module")
def world(scenario) -> WorldState:
    return scenario.world_at(0.0)


@pytest.fixture
def uncached(monkeypatch):
    """Builds with a cache that keeps nothing: every part is made from nothing."""

    def build(*args, **kwargs):
        with monkeypatch.context() as m:
            m.setattr(meshes, "_MESH_CACHE", meshes._MeshCache(0))
            return build_scene(*args, **kwargs)

    return build


def _snapshot(scene: SceneGeometry) -> list[tuple]:
    return [
        (
            p.name,
            p.label,
            p.material,
            p.version,
            p.vertices.dtype.str,
            p.vertices.tobytes(),
            p.normals.dtype.str,
            p.normals.tobytes(),
            p.faces.dtype.str,
            p.faces.tobytes(),
        )
        for p in scene.parts
    ]


def _assert_same_scene(a: SceneGeometry, b: SceneGeometry) -> None:
    assert a.names() == b.names()
    for pa, pb in zip(_snapshot(a), _snapshot(b), strict=True):
        assert pa == pb, f"part {pa[0]!r} differs"


def _with_cart_mesh(world: WorldState, path: str) -> WorldState:
    spec = MeshFileSpec(path=path, xyz_m=(0.5, -0.2, 0.3), rpy_deg=(0.0, 0.0, 30.0), scale=1.5)
    return dataclasses.replace(world, cart=dataclasses.replace(world.cart, mesh=spec))


def _wider_cart(world: WorldState) -> WorldState:
    cart = dataclasses.replace(world.cart, width_m=world.cart.width_m + 0.2)
    return dataclasses.replace(world, cart=cart)


# -- build_scene ----------------------------------------------------------------------------


def test_cached_build_equals_a_build_from_nothing(world, uncached, tmp_path):
    trimesh.creation.box(extents=(2.0, 1.0, 0.5)).export(tmp_path / "slab.obj")
    worlds = [
        (world, None),
        (load_scenario("scenario_a").world_at(10.0), None),  # other vehicle presets
        (_with_cart_mesh(world, "slab.obj"), tmp_path),
        (_wider_cart(world), None),
    ]
    clear_mesh_cache()
    for k, (w, base_dir) in enumerate(worlds):
        reference = uncached(w, base_dir=base_dir)
        for _ in range(2):  # what the cache holds from other worlds, then a hit on all
            _assert_same_scene(build_scene(w, base_dir=base_dir), reference)
        assert mesh_cache_stats().hits >= (k + 1) * LOOKUPS_PER_BUILD


def test_hits_on_the_same_spec_and_misses_on_another(world):
    clear_mesh_cache()
    build_scene(world)
    assert mesh_cache_stats().hits == 0
    assert mesh_cache_stats().misses == LOOKUPS_PER_BUILD
    build_scene(dataclasses.replace(world, t_s=1.0))
    stats = mesh_cache_stats()
    assert (stats.hits, stats.misses) == (LOOKUPS_PER_BUILD, LOOKUPS_PER_BUILD)
    assert stats.hit_rate == pytest.approx(0.5)
    # Another cart: only the cart is built (combine, tractor and auger are found).
    build_scene(_wider_cart(world))
    stats = mesh_cache_stats()
    assert (stats.hits, stats.misses) == (2 * LOOKUPS_PER_BUILD - 1, LOOKUPS_PER_BUILD + 1)
    assert stats.size == LOOKUPS_PER_BUILD + 1


def test_cache_keeps_at_most_its_size_and_drops_the_least_recently_used(world):
    clear_mesh_cache()
    tractors = [
        dataclasses.replace(world.tractor, length_m=world.tractor.length_m + 0.01 * k)
        for k in range(MESH_CACHE_SIZE)
    ]
    # With every part culled only the three vehicles are looked up.
    for tractor in tractors:
        build_scene(dataclasses.replace(world, tractor=tractor), [])
    stats = mesh_cache_stats()
    assert stats.size == stats.capacity == MESH_CACHE_SIZE
    assert stats.misses == 2 + MESH_CACHE_SIZE  # cart, combine, every tractor
    # The cart and combine were used by every build; the first tractor is the oldest entry.
    build_scene(dataclasses.replace(world, tractor=tractors[0]), [])
    assert mesh_cache_stats().misses == 2 + MESH_CACHE_SIZE + 1
    assert mesh_cache_stats().size == MESH_CACHE_SIZE
    build_scene(dataclasses.replace(world, tractor=tractors[-1]), [])
    assert mesh_cache_stats().misses == 2 + MESH_CACHE_SIZE + 1


def test_a_built_scene_owns_its_arrays(world, scenario, uncached):
    reference = uncached(world)
    scene = build_scene(world)
    for part in scene.parts:
        assert part.vertices.flags.writeable, part.name
        assert part.normals.flags.writeable, part.name
        part.vertices[...] = 7.0
        part.normals[...] = 0.0
        part.faces[...] = 0
    _assert_same_scene(build_scene(world), reference)
    # update_scene writes into the parts' arrays in place.
    moved = build_scene(world)
    update_scene(moved, scenario.world_at(30.0))
    assert moved.part("combine").version == 1
    _assert_same_scene(build_scene(world), reference)


def test_a_user_mesh_rewritten_in_place_is_read_again(world, tmp_path):
    path = tmp_path / "body.obj"
    trimesh.creation.box(extents=(2.0, 1.0, 0.5)).export(path)
    w = _with_cart_mesh(world, str(path))
    first = build_scene(w).part("cart")
    assert len(first.faces) == 12
    trimesh.creation.icosphere(subdivisions=1).export(path)
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))
    second = build_scene(w).part("cart")
    assert len(second.faces) == 80


# -- the raycaster's reuse ------------------------------------------------------------------


def _lidar_rays(lidar: Lidar, world: WorldState) -> tuple[np.ndarray, np.ndarray]:
    T = lidar.pose(world)
    directions = lidar.spec.directions().reshape(-1, 3) @ T[:3, :3].T
    return np.broadcast_to(T[:3, 3], directions.shape), directions


def _raised_grain(world: WorldState, dz_m: float) -> WorldState:
    hm = world.grain
    x, y = hm.cell_centres()
    X, Y = np.meshgrid(x, y, indexing="ij")
    z = np.maximum(world.cart.floor_z(X, Y), 0.6 + dz_m - 0.3 * np.hypot(X, Y))
    grain = Heightmap(hm.origin_xy_m, hm.cell_xy_m, z.astype(np.float32), np.isfinite(z))
    return dataclasses.replace(world, grain=grain)


def test_reusing_raycaster_casts_what_a_fresh_one_casts(scenario):
    lidar = Lidar.from_mount_spec(scenario.lidars[0])
    w61 = scenario.world_at(61.0)
    worlds = [
        scenario.world_at(60.0),
        scenario.world_at(60.5),
        w61,
        _wider_cart(w61),  # another vehicle spec
        _raised_grain(w61, 0.0),  # the grain surface moves
        _raised_grain(w61, 0.4),
        scenario.world_at(120.0),  # the field window shifted: nothing to reuse
        w61,
    ]
    shared = Raycaster(nthreads=1)
    split = 0
    for k, w in enumerate(worlds):
        scene = build_scene(w, lidar.virtual_cameras(w))  # a new scene every frame
        o, d = _lidar_rays(lidar, w)
        builds = shared.builds
        got = shared.cast(o, d, scene)
        split += len(shared._built[scene].layers) > 1
        fresh = Raycaster(nthreads=1)
        want = fresh.cast(o, d, scene)
        assert fresh.builds == 1
        for name in ("t", "label", "part_index", "normal"):
            a, b = getattr(got, name), getattr(want, name)
            assert a.dtype == b.dtype, f"world {k}: {name}"
            assert a.tobytes() == b.tobytes(), f"world {k}: {name}"
        if k in (2, 3):
            assert shared.builds == builds + 1, f"world {k}: the unchanged field is reused"
    assert split >= 5, "the unchanged field was never cast from a layer of its own"


def test_reusing_raycaster_renders_what_a_fresh_one_renders(scenario):
    from sensors.capture import StereoCapturer, sized

    shared = Raycaster(nthreads=1)
    capturer = StereoCapturer(sized(scenario.camera("ipm"), 320, 180))
    for t_s in (60.0, 60.5, 61.0):
        w = scenario.world_at(t_s)
        camera = capturer.rig(w).left
        scene = build_scene(w)
        got = shared.render(w, camera, scene=scene)
        want = Raycaster(nthreads=1).render(w, camera, scene=scene)
        for name in ("depth", "labels"):
            assert got[name].tobytes() == want[name].tobytes(), f"t = {t_s}: {name}"
    assert len(shared._built[scene].layers) == 2, "the unchanged field has a layer of its own"
