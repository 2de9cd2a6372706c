"""Meshes of the unloading scene and offscreen rendering of a world state.

``Rasterizer`` (OpenGL on OSMesa) and ``Raycaster`` (Open3D) answer the same depth and
label question for the same :class:`SceneGeometry`; neither imports the other.
"""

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
    "LABEL_COLOURS",
    "MATERIALS",
    "CameraLike",
    "Label",
    "LightRig",
    "Material",
    "MeshPart",
    "MeshScene",
    "Rasterizer",
    "RayHits",
    "Raycaster",
    "SceneGeometry",
    "box_in_view",
    "build_scene",
    "light_rig",
    "update_scene",
]
