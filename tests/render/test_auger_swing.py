"""The auger in the field world: one rigid body on the combine, turned about its pivot as
it shakes, never rebuilt for the swing."""

from __future__ import annotations

import dataclasses

import numpy as np

from render import vehicles
from render.meshes import build_scene, update_scene
from scenes import Timeline, load_scenario
from scenes.field import Field, TerrainSpec, VibrationMode, VibrationSpec


def _auger(scene):  # type: ignore[no-untyped-def]
    (part,) = [p for p in scene.parts if p.name == "auger"]
    return part


def _turn(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def test_the_shaken_auger_is_the_still_one_swung_about_the_pivot() -> None:
    modes = (VibrationMode(2.0, 3.0), VibrationMode(1.5, 1.1, "lateral"))
    still = dataclasses.replace(
        load_scenario("scenario_a"),
        terrain=TerrainSpec(roughness_m=0.1, correlation_length_m=5.0, seed=2),
    )
    shaken = dataclasses.replace(still, vibration=VibrationSpec(modes=modes))
    timeline, still_line = Timeline(shaken), Timeline(still)
    scene = build_scene(timeline.world_at(5.0))
    faces = _auger(scene).faces.copy()
    field = Field(shaken)
    for t in (5.1, 5.23, 6.0):
        w, w_still = timeline.world_at(t), still_line.world_at(t)
        update_scene(scene, w)
        part = _auger(scene)
        np.testing.assert_array_equal(part.faces, faces)
        # The still auger at this instant, swung as the field swings the boot: the
        # vertical turn about the axis across the tube, then the lateral one about the
        # combine's up.
        pivot = w_still.auger_pivot_world_m
        up = w_still.T_world_combine[:3, 2]
        vertical, lateral = field.vibration_angles(t)
        across = np.cross(w_still.boot_world_m - pivot, up)
        M = _turn(up, lateral) @ _turn(across, vertical)
        np.testing.assert_allclose(
            pivot + M @ (w_still.boot_world_m - pivot), w.boot_world_m, atol=1e-9
        )
        T = w_still.T_world_combine
        R, o = T[:3, :3], T[:3, 3]
        fresh = vehicles.auger_part(
            (pivot - o) @ R, (w_still.boot_world_m - o) @ R, w.combine.auger_tube_radius_m
        )
        # Every vertex keeps its place along the tube and its distance from the axis (what
        # any rotation taking the still axis to the shaken one about the pivot keeps,
        # whatever its turn about the tube); float32 vertices.
        still_world = fresh.vertices @ R.T + o
        ours = part.vertices.astype(np.float64)
        for points, tip in ((still_world, w_still.boot_world_m), (ours, w.boot_world_m)):
            axis = (tip - pivot) / np.linalg.norm(tip - pivot)
            d = points - pivot
            along = d @ axis
            off = np.linalg.norm(d - np.outer(along, axis), axis=1)
            if points is still_world:
                along_still, off_still = along, off
        np.testing.assert_allclose(along, along_still, atol=2e-5)
        np.testing.assert_allclose(off, off_still, atol=2e-5)
