"""One build of a world's parts for several sensors (``render.meshes.shared_parts``): each
scene is the scene a build of its own gives, byte for byte, each makes a part the block
already made by copying it, and the scenes stay independent of each other."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from render import meshes
from render.geometry import SceneGeometry
from render.meshes import build_scene, clear_mesh_cache, mesh_cache_stats, shared_parts
from render.raster import Rasterizer
from scenes import load_scenario
from scenes.imaging import MotionBlurSpec
from scenes.world import WorldState
from sensors.capture import StereoCapturer, frame_rng, sized
from sensors.lidar import Lidar
from sensors.stereo import StereoCamera

#: Vehicles a build looks up in the mesh cache: cart, combine, tractor (the auger is
#: looked up only when it is built outside the field world).
VEHICLES = 3


def _snapshot(scene: SceneGeometry) -> list[tuple]:
    return [
        (
            *(p.name, p.label, p.material, p.version),
            *(p.vertices.dtype.str, p.vertices.tobytes(), p.normals.dtype.str),
            *(p.normals.tobytes(), p.faces.dtype.str, p.faces.tobytes()),
        )
        for p in scene.parts
    ]


def _views(world: WorldState, scenario_name: str) -> list[list]:
    """The camera sets of a dataset frame: the LiDAR's views and the IPM stereo pair."""
    s = load_scenario(scenario_name)
    lidar = Lidar.from_mount_spec(s.lidars[0])
    rig = StereoCamera.from_spec(sized(s.camera("ipm"), 96, 64), world)
    return [lidar.virtual_cameras(world), [rig.left, rig.right]]


@pytest.fixture(
    scope="module", params=[("default", 60.0), ("field_dust", 12.0)], ids=["plain", "field"]
)
def frame(request) -> tuple[WorldState, list[list], WorldState]:
    """A world, its dataset frame's camera sets and the same scenario a second later."""
    name, t_s = request.param
    scenario = load_scenario(name)
    world = scenario.world_at(t_s)
    return world, _views(world, name), scenario.world_at(t_s + 1.0)


def test_each_shared_scene_is_the_scene_built_alone(frame) -> None:
    world, views, _ = frame
    alone = [_snapshot(build_scene(world, cameras)) for cameras in [*views, None]]
    with shared_parts(world):
        shared = [_snapshot(build_scene(world, cameras)) for cameras in [*views, None]]
    assert [len(s) for s in alone] == [len(s) for s in shared]
    assert len(alone[0]) != len(alone[1])  # the sensors see different parts
    assert shared == alone


def test_a_part_is_made_once_in_the_block(frame, monkeypatch) -> None:
    world, views, _ = frame
    calls = {"grain": 0, "auger_box": 0}
    grain_surface, auger_box = meshes.grain_surface, meshes._auger_box

    def counted_grain(w: WorldState):
        calls["grain"] += 1
        return grain_surface(w)

    def counted_auger_box(w: WorldState):
        calls["auger_box"] += 1
        return auger_box(w)

    monkeypatch.setattr(meshes, "grain_surface", counted_grain)
    monkeypatch.setattr(meshes, "_auger_box", counted_auger_box)
    scenes_alone = [build_scene(world, cameras) for cameras in views]
    assert all("grain" in s.names() for s in scenes_alone)
    assert calls == {"grain": len(views), "auger_box": len(views)}
    clear_mesh_cache()
    with shared_parts(world):
        for cameras in views:
            build_scene(world, cameras)
    assert calls == {"grain": len(views) + 1, "auger_box": len(views) + 1}
    stats = mesh_cache_stats()
    field_world = world.motion is not None and world.motion.field is not None
    assert stats.hits + stats.misses == VEHICLES + (0 if field_world else 1)


def test_shared_scenes_own_their_arrays_and_updaters(frame) -> None:
    world, views, moved = frame
    later = dataclasses.replace(world, t_s=world.t_s)  # another object: not shared
    alone = _snapshot(build_scene(world, views[1]))
    moved_alone = build_scene(world, views[1])
    meshes.update_scene(moved_alone, moved)
    with shared_parts(world):
        first = build_scene(world, views[1])
        for part in first.parts:
            part.vertices[...] = 7.0
            part.normals[...] = 0.0
        assert _snapshot(build_scene(world, views[1])) == alone
        meshes.update_scene(first, moved)
        assert _snapshot(build_scene(world, views[1])) == alone
        assert _snapshot(build_scene(later, views[1])) == alone
    # The block's first scene moved as a scene of its own moves.
    assert [(p.name, p.vertices.tobytes()) for p in first.parts] == [
        (p.name, p.vertices.tobytes()) for p in moved_alone.parts
    ]


def test_another_world_in_the_block_is_built_for_itself(frame) -> None:
    world, views, other = frame
    with shared_parts(world):
        build_scene(world, views[0])
        inside = _snapshot(build_scene(other, None))
    assert inside == _snapshot(build_scene(other, None))


@pytest.mark.parametrize("method", ["subframes", "velocity"])
def test_a_blurred_capture_on_a_shared_build_is_the_capture_alone(method: str) -> None:
    s = load_scenario("field_dust")
    spec = sized(s.camera("ipm"), 96, 64)
    blur = MotionBlurSpec(method=method, subframes=3, taps=5)  # type: ignore[arg-type]
    spec = dataclasses.replace(spec, imaging=dataclasses.replace(spec.imaging, motion_blur=blur))
    world = s.world_at(12.0)
    lidar = Lidar.from_mount_spec(s.lidars[0])
    raster = Rasterizer()
    truth = ("depth", "labels", "disparity")
    alone = StereoCapturer(spec, raster=raster).capture(world, frame_rng(1, 2), truth=truth)
    with shared_parts(world):
        build_scene(world, lidar.virtual_cameras(world))
        shared = StereoCapturer(spec, raster=raster).capture(world, frame_rng(1, 2), truth=truth)
    for name in ("left", "right", "depth_left_m", "labels_left", "disparity_px"):
        a, b = getattr(alone, name), getattr(shared, name)
        assert a.dtype == b.dtype, name
        assert np.array_equal(a, b, equal_nan=True), name
