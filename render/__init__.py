"""Meshes of the unloading scene and offscreen rendering of a world state.

``Rasterizer`` (OpenGL on OSMesa) and ``Raycaster`` (Open3D) answer the same depth and
label question for the same :class:`SceneGeometry`, the :class:`DepthRenderer` contract
of :mod:`render.depth`; neither imports the other. Only the raycaster casts arbitrary
rays (:class:`RayCastingRenderer`).
"""

from render.depth import DEPTH_OUTPUTS, DEPTH_RTOL, DepthRenderer, RayCastingRenderer
from render.geometry import (
    LABEL_COLOURS,
    MATERIALS,
    CameraLike,
    Label,
    Material,
    MeshPart,
    SceneGeometry,
)
from render.lights import LightRig, light_rig
from render.meshes import MeshScene, box_in_view, build_scene, update_scene
from render.raster import Rasterizer
from render.raycast import Raycaster, RayHits

__all__ = [
    "DEPTH_OUTPUTS",
    "DEPTH_RTOL",
    "LABEL_COLOURS",
    "MATERIALS",
    "CameraLike",
    "DepthRenderer",
    "Label",
    "LightRig",
    "Material",
    "MeshPart",
    "MeshScene",
    "Rasterizer",
    "RayCastingRenderer",
    "RayHits",
    "Raycaster",
    "SceneGeometry",
    "box_in_view",
    "build_scene",
    "light_rig",
    "update_scene",
]
