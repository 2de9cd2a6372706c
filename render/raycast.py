"""Exact raycasting of a :class:`~render.geometry.SceneGeometry` with Open3D.

The raycaster answers the same depth/label question as the rasterizer
(:mod:`render.raster`) from the same meshes, one ray per pixel centre (both are a
:class:`render.depth.DepthRenderer`), and casts arbitrary rays for the LiDAR reference
(:meth:`Raycaster.cast`; a :class:`render.depth.RayCastingRenderer`). It is the ground
truth the rasterizer is held to (``tests/render/test_raster_vs_raycast.py``,
``tests/render/test_depth_renderers.py``).

Open3D's ``RaycastingScene`` (Embree underneath) cannot update a mesh in place: a changed
mesh means building a new scene, a BVH over every triangle. The raycaster builds one
Open3D scene per :class:`SceneGeometry` on first use and rebuilds it only when a part's
``version`` changes or parts are added or removed (:attr:`Raycaster.builds` counts the
builds). Measured on the default scenario (about 100 parts, 29k triangles, 2 cores): a
rebuild, including Embree's BVH commit, takes ~12 ms against ~170 ms to cast a
1280 × 720 frame, so rebuilding per frame is cheap. Keeping the parts that change (grain,
stream) in a second Open3D scene and rebuilding only that was tried and did not pay off:
casting two scenes cost ~25-35 ms more per frame than the ~12 ms it saved, and as the
vehicles drive, nearly every part changes every frame anyway.

Precision: Open3D works in float32. World coordinates of the order of 100 m (the combine
drives along +x, ~180 m out after 100 s of the default scenario) have a float32 spacing
of 7.6e-6 m (1.5e-5 m from 128 m, 6e-5 m from 512 m), which would also limit ray origins
and hit distances. The raycaster therefore casts in a local frame whose origin is the
centre of the scene's bounding box rounded to whole metres, chosen again at every
rebuild: float32 vertices shifted by a whole number of metres stay (nearly always
exactly) the same points, and ray origins and hit distances within the scene keep
float32's ~6e-8 relative precision of *local* distances (~1e-6 m at 20 m). What remains
is the float32 quantisation of the mesh vertices themselves in the world frame (half a
spacing: ~4e-6 m at 100 m, ~8e-6 m at 200 m), which the rasterizer sees as well.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from render.geometry import CameraLike, Label, MeshPart, SceneGeometry

if TYPE_CHECKING:
    from render.depth import RayCastingRenderer

#: Outputs :meth:`Raycaster.render` can produce.
SUPPORTED_OUTPUTS: tuple[str, ...] = ("depth", "labels")

#: Open3D's geometry/primitive id for "no hit" (``RaycastingScene.INVALID_ID``).
_INVALID_ID = np.uint32(0xFFFFFFFF)


@dataclass(frozen=True, eq=False)
class RayHits:
    """First hits of n rays.

    Attributes
    ----------
    t:
        (n,) float32 ray parameter of the hit, in units of each direction's length (so
        metres for unit directions, depth along the optical axis for z = 1-scaled camera
        rays); ``inf`` where the ray hits nothing.
    label:
        (n,) uint8 :class:`~render.geometry.Label` of the hit part; ``Label.SKY`` where
        nothing is hit.
    part_index:
        (n,) int32 index into ``scene.parts`` of the hit part; -1 where nothing is hit.
    normal:
        (n, 3) float32 unit geometric (face) normal of the hit triangle, world frame,
        pointing to the side from which the face's vertices run counter-clockwise (the
        outside of a closed mesh); zeros where nothing is hit.
    """

    t: np.ndarray
    label: np.ndarray
    part_index: np.ndarray
    normal: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(n,) bool, True where the ray hit something."""
        return self.part_index >= 0


def _open3d() -> ModuleType:
    try:
        import open3d
    except ImportError as exc:  # pragma: no cover - open3d is a hard dependency
        raise ImportError(
            "render.raycast needs Open3D (open3d>=0.18) for its RaycastingScene, but it "
            f"could not be imported ({exc}); install it with `pip install 'open3d>=0.18'`"
        ) from exc
    return open3d


@dataclass(eq=False)
class _Built:
    """The Open3D scene built for one SceneGeometry, in a local frame."""

    #: (3,) float64 world position of the local frame's origin, whole metres.
    origin_world_m: np.ndarray
    #: The parts and their versions when built (references keep their ids unique).
    parts: list[MeshPart]
    versions: list[int]
    #: open3d.t.geometry.RaycastingScene, or None when there are no triangles.
    o3d_scene: Any
    #: (k,) int32 Open3D geometry id → index into ``parts`` (ids are 0, 1, ... in order).
    gid_to_part: np.ndarray

    def current(self, scene: SceneGeometry) -> bool:
        """True when ``scene`` still holds exactly these parts at these versions."""
        parts = scene.parts
        return len(parts) == len(self.parts) and all(
            p is q and p.version == v
            for p, q, v in zip(parts, self.parts, self.versions, strict=True)
        )


def _scene_origin(parts: Sequence[MeshPart]) -> np.ndarray:
    """(3,) float64 centre of the parts' bounding box rounded to whole metres."""
    boxes = [p.bounds() for p in parts if len(p.vertices)]
    if not boxes:
        return np.zeros(3)
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    return np.round(0.5 * (lo + hi))


def _check_rays(origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    for name, a in (("origins", o), ("directions", d)):
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"{name} must be an (n, 3) array of floats, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0])
            raise ValueError(f"{name} must be finite, got {a[bad].tolist()} at row {bad}")
    if o.shape != d.shape:
        raise ValueError(
            f"origins and directions must have the same shape (n, 3), got {o.shape} and {d.shape}"
        )
    # Open3D casts in float32: a direction must survive the conversion.
    with np.errstate(over="ignore", under="ignore"):
        d32 = d.astype(np.float32)
    zero = ~np.any(d32 != 0.0, axis=1)
    if np.any(zero):
        bad = int(np.flatnonzero(zero)[0])
        raise ValueError(
            f"directions must be non-zero vectors (in float32), got {d[bad].tolist()} at row {bad}"
        )
    if not np.all(np.isfinite(d32)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(d32), axis=1))[0])
        raise ValueError(
            f"directions must fit float32 (|component| < 3.4e38), got {d[bad].tolist()} at "
            f"row {bad}"
        )
    return o, d


class Raycaster:
    """Exact depth and labels by casting rays against the scene's triangle meshes.

    A :class:`render.depth.RayCastingRenderer`: interchangeable with
    ``render.raster.Rasterizer`` for ``"depth"`` and ``"labels"`` (both are a
    :class:`render.depth.DepthRenderer`), and it casts arbitrary rays (:meth:`cast`).

    Parameters
    ----------
    nthreads:
        Threads Open3D uses to build and cast (0 = all cores). Results do not depend on
        it: every ray is independent.

    Attributes
    ----------
    builds:
        Number of Open3D ``RaycastingScene`` objects built so far (a counter to check that
        rebuilds happen only when a part changes).
    """

    def __init__(self, nthreads: int = 0) -> None:
        if int(nthreads) != nthreads or nthreads < 0:
            raise ValueError(f"nthreads must be a whole number >= 0, got {nthreads!r}")
        self.nthreads = int(nthreads)
        self.builds = 0
        self._built: weakref.WeakKeyDictionary[SceneGeometry, _Built] = weakref.WeakKeyDictionary()

    # ------------------------------------------------------------------ public API

    def render(
        self,
        world: Any,
        camera: CameraLike,
        outputs: Sequence[str] | str = ("depth", "labels"),
        scene: SceneGeometry | None = None,
    ) -> dict[str, np.ndarray]:
        """Raycast one image, one ray through each pixel centre.

        Parameters
        ----------
        world:
            The :class:`scenes.WorldState` drawn; used only to build ``scene`` when it is
            not given (``render.meshes.build_scene(world, [camera])``).
        camera:
            Anything with ``K`` (3, 3), ``width``, ``height`` and ``T_world_cam`` (4, 4,
            camera optical frame → world), e.g. ``sensors.PinholeCamera``. Pixel (u, v)
            has its centre at integer coordinates; row v = 0 is the top of the image.
        outputs:
            Any of ``"depth"``, ``"labels"`` (or one of them as a string). ``"rgb"`` is the
            rasterizer's only: asking for it raises ValueError.
        scene:
            The meshes to cast against; pass the same scene as the rasterizer to compare.

        Returns
        -------
        dict with the requested keys:

        ``depth``: (H, W) float32, m along the optical axis (camera z) of the first hit;
        NaN where the ray hits nothing.
        ``labels``: (H, W) uint8 :class:`~render.geometry.Label` of the first hit;
        ``Label.SKY`` where nothing is hit.
        """
        requested = (outputs,) if isinstance(outputs, str) else tuple(outputs)
        unknown = [o for o in requested if o not in SUPPORTED_OUTPUTS]
        if unknown or not requested:
            raise ValueError(
                f"outputs must be a non-empty selection of {SUPPORTED_OUTPUTS} for the "
                f"raycaster (it has no colour: use render.raster.Rasterizer for 'rgb'), "
                f"got {requested!r}"
            )
        if scene is None:
            from render.meshes import build_scene

            scene = build_scene(world, [camera])
        width, height = int(camera.width), int(camera.height)
        built = self._current(scene)
        rays = _pixel_rays_local(camera, built.origin_world_m)
        t, part_index, _ = self._cast_local(built, rays, want_normals=False)
        out: dict[str, np.ndarray] = {}
        if "depth" in requested:
            depth = np.where(np.isfinite(t), t, np.float32(np.nan)).astype(np.float32)
            out["depth"] = depth.reshape(height, width)
        if "labels" in requested:
            out["labels"] = _labels_of(scene, part_index).reshape(height, width)
        return out

    def cast(self, origins: np.ndarray, directions: np.ndarray, scene: SceneGeometry) -> RayHits:
        """First hit of each ray ``origins[i] + t * directions[i]``, t >= 0.

        Parameters
        ----------
        origins:
            (n, 3) float, world frame, m; finite.
        directions:
            (n, 3) float, world frame; finite and non-zero, need not be unit length (``t``
            comes back in units of each direction's length).
        scene:
            The meshes to cast against.

        Raises
        ------
        ValueError
            Naming ``origins`` or ``directions`` when the shape is not (n, 3), a value is
            not finite, a direction is zero, or the two differ in length.
        """
        o, d = _check_rays(origins, directions)
        built = self._current(scene)
        rays = np.empty((len(o), 6), dtype=np.float32)
        rays[:, :3] = o - built.origin_world_m
        rays[:, 3:] = d
        t, part_index, normal = self._cast_local(built, rays, want_normals=True)
        assert normal is not None
        return RayHits(
            t=t, label=_labels_of(scene, part_index), part_index=part_index, normal=normal
        )

    # ------------------------------------------------------------------ internals

    def _cast_local(
        self, built: _Built, rays: np.ndarray, want_normals: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Cast ``rays`` (n, 6) float32 (origin in the local frame of ``built``, world
        direction).

        Returns t (n,) float32 (inf = none), part_index (n,) int32 (-1 = none) and, if
        asked, normal (n, 3) float32 (zeros = none).
        """
        n = len(rays)
        if built.o3d_scene is None:
            normal = np.zeros((n, 3), dtype=np.float32) if want_normals else None
            return np.full(n, np.inf, dtype=np.float32), np.full(n, -1, dtype=np.int32), normal
        o3d = _open3d()
        result = built.o3d_scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.nthreads)
        t = result["t_hit"].numpy()
        gid = result["geometry_ids"].numpy()
        hit = gid != _INVALID_ID
        # Map ids through a table with a trailing -1 for "none" (INVALID_ID → last entry).
        table = np.append(built.gid_to_part, np.int32(-1))
        part_index = table[np.where(hit, gid, len(built.gid_to_part)).astype(np.intp)]
        t = np.where(hit, t, np.float32(np.inf)).astype(np.float32, copy=False)
        normal = None
        if want_normals:
            nrm = result["primitive_normals"].numpy().astype(np.float64)
            length = np.linalg.norm(nrm, axis=1, keepdims=True)
            normal = np.where(hit[:, None], nrm / np.where(length > 0, length, 1.0), 0.0)
            normal = normal.astype(np.float32)
        return t, part_index, normal

    def _current(self, scene: SceneGeometry) -> _Built:
        """The Open3D scene for ``scene``, rebuilt if any part changed, came or went."""
        built = self._built.get(scene)
        if built is None or not built.current(scene):
            built = self._build(list(scene.parts))
            self._built[scene] = built
        return built

    def _build(self, parts: list[MeshPart]) -> _Built:
        """A new Open3D scene over ``parts`` (skipping empty meshes), in a local frame."""
        versions = [p.version for p in parts]
        origin = _scene_origin(parts)
        members = [i for i, p in enumerate(parts) if len(p.faces) and len(p.vertices)]
        if not members:
            return _Built(origin, parts, versions, None, np.zeros(0, dtype=np.int32))
        o3d = _open3d()
        o3d_scene = o3d.t.geometry.RaycastingScene(nthreads=self.nthreads)
        gid_to_part = np.empty(len(members), dtype=np.int32)
        for k, i in enumerate(members):
            p = parts[i]
            v = (p.vertices.astype(np.float64) - origin).astype(np.float32)
            gid = o3d_scene.add_triangles(
                o3d.core.Tensor.from_numpy(v), o3d.core.Tensor.from_numpy(p.faces)
            )
            if gid != k:  # pragma: no cover - Open3D numbers geometries 0, 1, ...
                raise RuntimeError(f"Open3D gave geometry id {gid} to the mesh added as #{k}")
            gid_to_part[k] = i
        self.builds += 1
        return _Built(origin, parts, versions, o3d_scene, gid_to_part)


def _pixel_rays_local(camera: CameraLike, origin_world_m: np.ndarray) -> np.ndarray:
    """(H*W, 6) float32 rays through pixel centres, row-major from the top-left pixel:
    origin (the camera centre, in the frame whose origin is ``origin_world_m``) and world
    direction R K⁻¹ (u, v, 1), whose camera-frame z is 1 so that the ray parameter of a
    hit is its depth along the optical axis."""
    K = np.asarray(camera.K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"camera.K must be a finite (3, 3) intrinsic matrix, got {K!r}")
    T = np.asarray(camera.T_world_cam, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"camera.T_world_cam must be a finite (4, 4) pose, got {T.shape}")
    width, height = int(camera.width), int(camera.height)
    if width < 1 or height < 1:
        raise ValueError(f"camera size must be positive, got {width} x {height} px")
    fx, skew, cx = K[0]
    fy, cy = K[1, 1], K[1, 2]
    y = ((np.arange(height, dtype=np.float64) - cy) / fy)[:, None]  # (H, 1)
    x = (np.arange(width, dtype=np.float64)[None, :] - cx - skew * y) / fx  # (H, W) or (1, W)
    R = T[:3, :3]
    rays = np.empty((height, width, 6), dtype=np.float32)
    rays[:, :, :3] = T[:3, 3] - origin_world_m
    for i in range(3):  # world direction = x R[:, 0] + y R[:, 1] + R[:, 2]
        rays[:, :, 3 + i] = x * R[i, 0] + y * R[i, 1] + R[i, 2]
    return rays.reshape(-1, 6)


def _labels_of(scene: SceneGeometry, part_index: np.ndarray) -> np.ndarray:
    """(n,) uint8 label of each part index; Label.SKY for -1."""
    lut = np.array([int(Label.SKY)] + [int(p.label) for p in scene.parts], dtype=np.uint8)
    return lut[part_index + 1]


if TYPE_CHECKING:
    # The ray-casting renderer's contract, checked by mypy.
    _RAY_CASTING_RENDERER: type[RayCastingRenderer] = Raycaster
