"""What renderers draw: labelled triangle meshes with materials, in the world frame.

Both the rasterizer and the raycaster consume a :class:`SceneGeometry`; neither imports
the other. Meshes are built by :mod:`render.meshes` from a :class:`scenes.WorldState`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Protocol

import numpy as np


class CameraLike(Protocol):
    """What renderers read from a camera (duck-typed; ``sensors.PinholeCamera`` is one).

    ``K``: (3, 3) float intrinsics, px, pixel centres at integer coordinates.
    ``width``, ``height``: image size, px. ``T_world_cam``: (4, 4) float pose, camera
    (OpenCV optical frame: x right, y down, z forward) → world, m.
    """

    @property
    def K(self) -> np.ndarray: ...

    @property
    def width(self) -> int: ...

    @property
    def height(self) -> int: ...

    @property
    def T_world_cam(self) -> np.ndarray: ...


class Label(IntEnum):
    """Semantic class of every pixel of a label image (uint8)."""

    SKY = 0
    GROUND = 1
    CROP = 2
    CART = 3
    GRAIN = 4
    COMBINE = 5
    AUGER = 6
    TRACTOR = 7
    GRAIN_STREAM = 8
    DUST = 9


#: Label colours for indexed PNGs and legends (sRGB 8-bit).
LABEL_COLOURS: dict[Label, tuple[int, int, int]] = {
    Label.SKY: (135, 190, 235),
    Label.GROUND: (120, 85, 55),
    Label.CROP: (60, 140, 50),
    Label.CART: (200, 40, 40),
    Label.GRAIN: (240, 200, 60),
    Label.COMBINE: (60, 160, 60),
    Label.AUGER: (250, 130, 20),
    Label.TRACTOR: (40, 110, 200),
    Label.GRAIN_STREAM: (255, 240, 150),
    Label.DUST: (210, 210, 200),
}


@dataclass(frozen=True)
class Material:
    """Surface appearance (linear reflectance).

    ``albedo``: diffuse reflectance per channel (0-1, linear). ``specular``: strength of a
    Blinn-Phong highlight with exponent ``shininess``. ``texture``: a procedural pattern
    evaluated in world coordinates (so every view sees the same detail): ``"grain"``,
    ``"soil"``, ``"crop"`` or ``""`` for none; ``texture_scale_m`` is its feature size.
    """

    albedo: tuple[float, float, float]
    specular: float = 0.0
    shininess: float = 16.0
    texture: str = ""
    texture_scale_m: float = 0.02


MATERIALS: dict[str, Material] = {
    # Shelled corn is a saturated yellow-orange; kernels ~8-12 mm (feature size chosen).
    "grain": Material((0.62, 0.42, 0.10), specular=0.05, texture="grain", texture_scale_m=0.01),
    "cart_paint": Material((0.45, 0.04, 0.03), specular=0.35, shininess=40.0),
    "combine_paint": Material((0.10, 0.30, 0.06), specular=0.35, shininess=40.0),
    "tractor_paint": Material((0.10, 0.30, 0.06), specular=0.35, shininess=40.0),
    "metal": Material((0.35, 0.35, 0.35), specular=0.5, shininess=60.0),
    "auger_paint": Material((0.55, 0.45, 0.05), specular=0.35, shininess=40.0),
    "tyre": Material((0.03, 0.03, 0.03), specular=0.05),
    "glass": Material((0.05, 0.07, 0.08), specular=0.9, shininess=120.0),
    "soil": Material((0.20, 0.14, 0.09), texture="soil", texture_scale_m=0.05),
    "stubble": Material((0.45, 0.38, 0.22), texture="crop", texture_scale_m=0.03),
    "crop": Material((0.40, 0.33, 0.15), texture="crop", texture_scale_m=0.05),
    "dust": Material((0.55, 0.50, 0.42)),
}


@dataclass(eq=False)
class MeshPart:
    """One labelled mesh.

    Attributes
    ----------
    name:
        Unique within a scene, e.g. ``"cart"``, ``"grain"``, ``"combine.cab"``.
    label, material:
        Its :class:`Label` and a key of :data:`MATERIALS`.
    vertices:
        (n, 3) float32 world-frame positions, m.
    faces:
        (m, 3) uint32 vertex indices, counter-clockwise seen from outside.
    normals:
        (n, 3) float32 unit vertex normals, world frame.
    version:
        Incremented whenever ``vertices``/``normals`` change in place, so a renderer knows
        to upload them again (faces never change after construction).
    """

    name: str
    label: Label
    material: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    version: int = 0

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.uint32)
        self.normals = np.ascontiguousarray(self.normals, dtype=np.float32)
        n = len(self.vertices)
        if self.vertices.shape != (n, 3) or self.normals.shape != (n, 3):
            raise ValueError(
                f"mesh {self.name!r}: vertices and normals must be (n, 3), got "
                f"{self.vertices.shape} and {self.normals.shape}"
            )
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise ValueError(f"mesh {self.name!r}: faces must be (m, 3), got {self.faces.shape}")
        if len(self.faces) and int(self.faces.max()) >= n:
            raise ValueError(f"mesh {self.name!r}: a face index exceeds the {n} vertices")
        if self.material not in MATERIALS:
            raise ValueError(
                f"mesh {self.name!r}: unknown material {self.material!r} "
                f"(allowed: {', '.join(MATERIALS)})"
            )

    def bounds(self) -> np.ndarray:
        """(2, 3) float64 axis-aligned bounding box (min, max), m."""
        if len(self.vertices) == 0:
            return np.zeros((2, 3))
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)]).astype(np.float64)


@dataclass(eq=False)
class SceneGeometry:
    """All meshes of one scene. ``parts`` keeps a stable order (draw order, label ids)."""

    parts: list[MeshPart] = field(default_factory=list)

    def part(self, name: str) -> MeshPart:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(f"no mesh named {name!r} (have: {', '.join(p.name for p in self.parts)})")

    def names(self) -> list[str]:
        return [p.name for p in self.parts]


def image_window(window: tuple[slice, slice], shape: tuple[int, int]) -> tuple[slice, slice]:
    """``window`` ((rows, columns) slices) checked against an image of ``shape`` (H, W):
    the same window with explicit, non-empty bounds inside the image (steps of 1);
    ValueError naming what is wrong otherwise."""
    try:
        rows, cols = window
        bounds = [(s.start, s.stop, s.step) for s in (rows, cols)]
    except (TypeError, ValueError, AttributeError) as err:
        raise ValueError(f"window must be (rows, columns) slices, got {window!r}") from err
    out = []
    for (start, stop, step), size, name in zip(bounds, shape, ("rows", "columns"), strict=True):
        start = 0 if start is None else start
        stop = size if stop is None else stop
        if (
            step not in (None, 1)
            or not all(isinstance(x, int | np.integer) for x in (start, stop))
            or not 0 <= start < stop <= size
        ):
            raise ValueError(
                f"window {name} must be a slice within 0 .. {size} with start < stop and "
                f"step 1, got {window!r}"
            )
        out.append(slice(int(start), int(stop)))
    return out[0], out[1]
