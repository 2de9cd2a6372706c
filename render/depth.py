"""The depth question every renderer answers, as a protocol.

:class:`DepthRenderer` is what :class:`render.raster.Rasterizer` (OpenGL on OSMesa) and
:class:`render.raycast.Raycaster` (Open3D) have in common: depth along the optical axis
and the label of the first surface, for every pixel of a pinhole camera's view of a
:class:`~render.geometry.SceneGeometry`. Code that needs depth images takes a
``DepthRenderer`` and works with either (the LiDAR's depth-image scan,
:mod:`sensors.lidar`). :class:`RayCastingRenderer` adds the first hits of arbitrary rays,
which only the raycaster casts (the LiDAR's exact scan).

The contract of ``render(world, camera, outputs, *, scene=None)``
-----------------------------------------------------------------

``camera``
    Anything with ``K``, ``width``, ``height`` and ``T_world_cam``
    (:class:`~render.geometry.CameraLike`, e.g. ``sensors.PinholeCamera``): OpenCV's
    pinhole intrinsics and camera frame (x right, y down, z forward), camera → world.
``outputs``
    A non-empty selection of :data:`DEPTH_OUTPUTS`. A renderer may offer more (the
    rasterizer's ``"rgb"``) and raises ValueError for an output it does not have.
``scene``
    The meshes, used as they are (pass the same object to compare renderers or to reuse
    one across frames). None builds them from ``world`` with
    ``render.meshes.build_scene(world, [camera])``; ``world`` (a ``scenes.WorldState``)
    is needed for nothing else in these outputs and may be None when ``scene`` is given.

It returns a dict with exactly the asked keys, fresh arrays the caller may keep:

``depth``
    (H, W) float32, m along the optical axis (camera z, not the distance to the camera
    centre) of the first surface on the ray through the pixel's centre; NaN where the
    ray hits nothing.
``labels``
    (H, W) uint8 :class:`~render.geometry.Label` of that surface; ``Label.SKY`` where
    the ray hits nothing.

Pixel (u, v) is answered along the ray through the image point (u, v): pixel centres sit
at integer coordinates, column u = 0 is the left and row v = 0 the top of the image.

Where the two renderers may differ within the contract
------------------------------------------------------

* Precision. The raycaster intersects each ray exactly, in float32 about a local origin
  (about 1e-6 m at 20 m, :mod:`render.raycast`). The rasterizer interpolates camera z
  from the triangle's vertices in float32 (:mod:`render.raster`), so its error grows with
  the depths the triangle spans, not only with the pixel's; either keeps
  :data:`DEPTH_RTOL` of the exact depth (``tests/render/test_depth_renderers.py``).
* Near surfaces. The rasterizer clips surfaces nearer than its near plane
  (``render.raster.NEAR_M``, 0.05 m along the axis); the raycaster sees them.
* Silhouettes. A pixel whose centre lies on or within float32 rounding of a triangle's
  edge may be covered by one renderer and not the other (OpenGL's fill rule against
  Embree's), so depth, label and hit-or-miss agree away from edges, not on them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from render.geometry import CameraLike, SceneGeometry
    from render.raycast import RayHits
    from scenes.world import WorldState

#: The outputs every :class:`DepthRenderer` produces.
DEPTH_OUTPUTS: tuple[str, ...] = ("depth", "labels")

#: Relative precision of ``depth`` where a renderer hits, against the exact depth: the
#: rasterizer's, the coarser of the two. Measured on a plane seen from 1-60 m at 10-90°:
#: at most 5e-6 with quads up to 20 m across, 3.6e-5 with quads 800 m across seen from
#: 1 m at 10°; on the default scenario's cameras away from silhouettes, 6e-6. Chosen
#: 1e-4 (the rasterizer's tests' bound, ``tests/render/test_raster.py``).
DEPTH_RTOL = 1e-4


@runtime_checkable
class DepthRenderer(Protocol):
    """Depth and labels of a pinhole camera's view of a scene (module docstring)."""

    def render(
        self,
        world: WorldState | None,
        camera: CameraLike,
        outputs: Sequence[str],
        *,
        scene: SceneGeometry | None = None,
    ) -> dict[str, np.ndarray]:
        """One image of ``outputs`` (a selection of :data:`DEPTH_OUTPUTS`) of ``scene``
        seen by ``camera``: ``depth`` (H, W) float32 m along the optical axis, NaN where
        nothing is hit; ``labels`` (H, W) uint8, ``Label.SKY`` where nothing is hit."""
        ...


@runtime_checkable
class RayCastingRenderer(DepthRenderer, Protocol):
    """A :class:`DepthRenderer` that also casts arbitrary rays."""

    def cast(self, origins: np.ndarray, directions: np.ndarray, scene: SceneGeometry) -> RayHits:
        """First hit of each ray ``origins[i] + t · directions[i]``, t >= 0 ((n, 3) world
        frame arrays; ``t`` in units of each direction's length, ``inf`` where nothing is
        hit), as :class:`render.raycast.RayHits`."""
        ...
