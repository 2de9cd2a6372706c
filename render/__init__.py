"""Meshes of the unloading scene and offscreen rendering of a world state.

``Rasterizer`` (OpenGL on OSMesa) and ``Raycaster`` (Open3D) answer the same depth and
label question for the same :class:`SceneGeometry`, the :class:`DepthRenderer` contract
of :mod:`render.depth`; neither imports the other. Only the raycaster casts arbitrary
rays (:class:`RayCastingRenderer`).
"""

from typing import TYPE_CHECKING

from scenes.exports import lazy_exports

#: Public name → the module that defines it, imported on first use (:mod:`scenes.exports`).
_EXPORTS = {
    "DEPTH_OUTPUTS": "render.depth",
    "DEPTH_RTOL": "render.depth",
    "DepthRenderer": "render.depth",
    "RayCastingRenderer": "render.depth",
    "LABEL_COLOURS": "render.geometry",
    "MATERIALS": "render.geometry",
    "CameraLike": "render.geometry",
    "Label": "render.geometry",
    "Material": "render.geometry",
    "MeshPart": "render.geometry",
    "SceneGeometry": "render.geometry",
    "LightRig": "render.lights",
    "light_rig": "render.lights",
    "MeshScene": "render.meshes",
    "box_in_view": "render.meshes",
    "build_scene": "render.meshes",
    "update_scene": "render.meshes",
    "Rasterizer": "render.raster",
    "Raycaster": "render.raycast",
    "RayHits": "render.raycast",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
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

if TYPE_CHECKING:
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
