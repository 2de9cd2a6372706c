"""Exact raycasting of a :class:`~render.geometry.SceneGeometry` with Open3D.

The raycaster answers the same depth/label question as the rasterizer
(:mod:`render.raster`) from the same meshes, one ray per pixel centre (both are a
:class:`render.depth.DepthRenderer`), and casts arbitrary rays for the LiDAR reference
(:meth:`Raycaster.cast`; a :class:`render.depth.RayCastingRenderer`). It is the ground
truth the rasterizer is held to (``tests/render/test_raster_vs_raycast.py``,
``tests/render/test_depth_renderers.py``).

Open3D's ``RaycastingScene`` (Embree underneath) cannot update, move or remove a mesh: a
changed mesh means building a new scene, a BVH over its triangles. The raycaster casts a
:class:`SceneGeometry` against one or two *layers* (Open3D scenes) and keeps the recent
layers (:data:`KEPT_LAYERS`) by content: each part's geometry is named by a digest of its
vertex and face arrays, so a new SceneGeometry (a dataset frame builds one per frame) finds
what was built for the geometry it shares with the scenes before it. When a scene is cast
that is not as it was at its last cast (a part's ``version`` changed, parts came or went,
or it is new):

1. a kept layer in the same local frame (below) whose geometry is all in the scene is cast
   again; one that does not cover the whole scene only when it holds at least
   :data:`SPLIT_TRIANGLES_PER_RAY` triangles per ray cast;
2. otherwise the parts whose geometry was in the last scene assembled in this local frame
   (the ground and crop tiles while the combine stays within a tile) get a layer of their
   own when they hold :data:`KEEP_MIN_TRIANGLES` and that many triangles per ray;
3. the rest is built into one layer.

A ray keeps its nearest hit over the layers (an exact tie goes to the earlier layer).
Every layer holds the parts' float32 vertices in the scene's local frame, as one scene of
all parts would, so a ray meets the same triangles at the same ``t``: the hits are the
bytes a new Raycaster gives (``tests/render/test_mesh_cache.py``). :attr:`Raycaster.builds`
counts the Open3D scenes built.

Measured for one OS0-64 revolution (65,536 beams) on the default scenario as a dataset
casts it, a new ``build_scene`` per frame culled to the LiDAR's views (117 parts, 31k
triangles), frames 1 s apart from 60 s, 1 thread, on a shared 2-core machine
(``python -m benchmark dataset``, figures ``scan_rebuilt_ms`` and ``scan_reused_ms``, from
``benchmark.dataset.scan_reuse``): building every triangle again each frame (a new
Raycaster per frame) ~44 ms, keeping the ground and crop
(12k triangles) ~42 ms, with a spread of ±5 ms between runs. A frame's cast is ~22 ms of
that, its build ~22 ms; the kept layer saves ~8 ms of build and its second cast costs
~3 ms, and the rest of the scene moves every frame. The first cast in a process also
imports Open3D (~3 s), which is not a rebuild. Measured while choosing, and not taken: one
Open3D scene per vehicle frame with the rays moved into it (five casts, ~100 ms, and not
the same bytes: the vertices round differently in another frame), and all parts
concatenated into one Open3D mesh (within 5% of a rebuild). For the 12k kept triangles the
second cast paid at 65,536 rays (~51 against ~59 ms) and lost at 230,400 (~141 against
~121 ms) and 921,600 (~577 against ~464 ms), hence :data:`SPLIT_TRIANGLES_PER_RAY` (with these
12k triangles, an image of 640 × 360 pixels casts against one layer).

Precision: Open3D works in float32. World coordinates of the order of 100 m (the combine
drives along +x, ~180 m out after 100 s of the default scenario) have a float32 spacing
of 7.6e-6 m (1.5e-5 m from 128 m, 6e-5 m from 512 m), which would also limit ray origins
and hit distances. The raycaster therefore casts in a local frame whose origin is the
centre of the scene's bounding box rounded to whole metres, chosen again for every
scene: float32 vertices shifted by a whole number of metres stay (nearly always
exactly) the same points, and ray origins and hit distances within the scene keep
float32's ~6e-8 relative precision of *local* distances (~1e-6 m at 20 m). What remains
is the float32 quantisation of the mesh vertices themselves in the world frame (half a
spacing: ~4e-6 m at 100 m, ~8e-6 m at 200 m), which the rasterizer sees as well.
"""

from __future__ import annotations

import hashlib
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

#: Layers (Open3D scenes) a raycaster keeps for reuse, and local frames whose last parts it
#: remembers (chosen: a static and a moving layer for each of two views).
KEPT_LAYERS = 4
#: Only layers of at least this many triangles are kept, and geometry is split off into a
#: layer of its own only when it holds this many (chosen: below it a build costs less than
#: hashing and casting a second scene; the tests' small scenes stay one layer).
KEEP_MIN_TRIANGLES = 4096
#: A layer that does not cover the whole scene is cast as well only when it holds at least
#: this many triangles per ray cast, else its geometry is built again into one scene
#: (measured, module docstring: a kept layer saves building its triangles and costs one
#: more cast of every ray; 0.19 triangles per ray paid, 0.05 did not).
SPLIT_TRIANGLES_PER_RAY = 0.1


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
class _Layer:
    """One Open3D scene over the geometry of some parts, in a local frame."""

    #: (3,) float64 world position of the local frame's origin, whole metres.
    origin_world_m: np.ndarray
    #: Content digest (:func:`_digest`) of each geometry, in the order of their Open3D ids
    #: (0, 1, ...).
    digests: tuple[bytes, ...]
    triangles: int
    #: open3d.t.geometry.RaycastingScene.
    o3d_scene: Any


@dataclass(eq=False)
class _Built:
    """What is cast for one SceneGeometry: its layers, in a local frame."""

    #: (3,) float64 world position of the local frame's origin, whole metres.
    origin_world_m: np.ndarray
    #: The parts and their versions when built (references keep their ids unique).
    parts: list[MeshPart]
    versions: list[int]
    #: Each layer with its (k,) int32 table from Open3D geometry id to index into ``parts``.
    layers: list[tuple[_Layer, np.ndarray]]

    def current(self, scene: SceneGeometry) -> bool:
        """True when ``scene`` still holds exactly these parts at these versions."""
        parts = scene.parts
        return len(parts) == len(self.parts) and all(
            p is q and p.version == v
            for p, q, v in zip(parts, self.parts, self.versions, strict=True)
        )


def _digest(part: MeshPart) -> bytes:
    """16-byte digest of a part's geometry: its vertex and face arrays (their dtypes,
    shapes and bytes). With the local frame's origin it fixes the Open3D geometry."""
    h = hashlib.blake2b(digest_size=16)
    for a in (part.vertices, part.faces):
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.data)
    return h.digest()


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
        #: Layers kept for reuse, least recently used first.
        self._kept: list[_Layer] = []
        #: Digests of the parts last assembled in each local frame (origin bytes), oldest
        #: first.
        self._seen: dict[bytes, frozenset[bytes]] = {}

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
        built = self._current(scene, width * height)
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
        built = self._current(scene, len(o))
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
        direction) against every layer of ``built``; each ray keeps its nearest hit (an
        exact tie goes to the earlier layer).

        Returns t (n,) float32 (inf = none), part_index (n,) int32 (-1 = none) and, if
        asked, normal (n, 3) float32 (zeros = none).
        """
        n = len(rays)
        t_best = np.full(n, np.inf, dtype=np.float32)
        part_index = np.full(n, -1, dtype=np.int32)
        raw_normal = np.zeros((n, 3), dtype=np.float32) if want_normals else None
        if built.layers:
            o3d = _open3d()
            tensor = o3d.core.Tensor.from_numpy(rays)
        for layer, table in built.layers:
            result = layer.o3d_scene.cast_rays(tensor, nthreads=self.nthreads)
            t = result["t_hit"].numpy()
            gid = result["geometry_ids"].numpy()
            closer = (gid != _INVALID_ID) & (t < t_best)
            t_best[closer] = t[closer]
            part_index[closer] = table[gid[closer].astype(np.intp)]
            if raw_normal is not None:
                raw_normal[closer] = result["primitive_normals"].numpy()[closer]
        normal = None
        if raw_normal is not None:
            hit = part_index >= 0
            nrm = raw_normal.astype(np.float64)
            length = np.linalg.norm(nrm, axis=1, keepdims=True)
            normal = np.where(hit[:, None], nrm / np.where(length > 0, length, 1.0), 0.0)
            normal = normal.astype(np.float32)
        return t_best, part_index, normal

    def _current(self, scene: SceneGeometry, rays: int) -> _Built:
        """The layers for ``scene``, assembled again if any part changed, came or went;
        ``rays``: how many rays the caller casts (it decides whether splitting pays)."""
        built = self._built.get(scene)
        if built is None or not built.current(scene):
            built = self._assemble(list(scene.parts), rays)
            self._built[scene] = built
        return built

    def _assemble(self, parts: list[MeshPart], rays: int) -> _Built:
        """Layers over ``parts`` (skipping empty meshes) in their local frame, reusing kept
        layers and splitting off unchanged geometry as the module docstring says."""
        versions = [p.version for p in parts]
        origin = _scene_origin(parts)
        members = [i for i, p in enumerate(parts) if len(p.faces) and len(p.vertices)]
        digests = {i: _digest(parts[i]) for i in members}
        free: dict[bytes, list[int]] = {}
        for i in members:
            free.setdefault(digests[i], []).append(i)
        left = len(members)
        layers: list[tuple[_Layer, np.ndarray]] = []
        kept = [layer for layer in self._kept if np.array_equal(layer.origin_world_m, origin)]
        for layer in sorted(kept, key=lambda layer: -layer.triangles):
            if not _covers(free, layer.digests):
                continue
            if len(layer.digests) < left and layer.triangles < SPLIT_TRIANGLES_PER_RAY * rays:
                continue  # a second cast would cost more than building it again
            table = np.array([free[d].pop(0) for d in layer.digests], dtype=np.int32)
            layers.append((layer, table))
            left -= len(layer.digests)
            self._kept.remove(layer)
            self._kept.append(layer)
        rest = sorted(i for indices in free.values() for i in indices)
        if rest and not layers:
            seen = self._seen.get(origin.tobytes(), frozenset())
            unchanged = [i for i in rest if digests[i] in seen]
            triangles = sum(len(parts[i].faces) for i in unchanged)
            if (
                len(unchanged) < len(rest)
                and triangles >= KEEP_MIN_TRIANGLES
                and triangles >= SPLIT_TRIANGLES_PER_RAY * rays
            ):
                layers.append(self._layer(parts, unchanged, origin, digests))
                rest = [i for i in rest if digests[i] not in seen]
        if rest:
            layers.append(self._layer(parts, rest, origin, digests))
        self._seen.pop(origin.tobytes(), None)
        self._seen[origin.tobytes()] = frozenset(digests.values())
        while len(self._seen) > KEPT_LAYERS:
            self._seen.pop(next(iter(self._seen)))
        return _Built(origin, parts, versions, layers)

    def _layer(
        self,
        parts: list[MeshPart],
        indices: list[int],
        origin: np.ndarray,
        digests: dict[int, bytes],
    ) -> tuple[_Layer, np.ndarray]:
        """A new Open3D scene over ``parts[indices]`` in the local frame at ``origin``, and
        its id → part table; kept for reuse when it holds :data:`KEEP_MIN_TRIANGLES`."""
        o3d = _open3d()
        o3d_scene = o3d.t.geometry.RaycastingScene(nthreads=self.nthreads)
        for k, i in enumerate(indices):
            p = parts[i]
            v = (p.vertices.astype(np.float64) - origin).astype(np.float32)
            gid = o3d_scene.add_triangles(
                o3d.core.Tensor.from_numpy(v), o3d.core.Tensor.from_numpy(p.faces)
            )
            if gid != k:  # pragma: no cover - Open3D numbers geometries 0, 1, ...
                raise RuntimeError(f"Open3D gave geometry id {gid} to the mesh added as #{k}")
        self.builds += 1
        triangles = sum(len(parts[i].faces) for i in indices)
        layer = _Layer(origin, tuple(digests[i] for i in indices), triangles, o3d_scene)
        if triangles >= KEEP_MIN_TRIANGLES:
            self._kept.append(layer)
            while len(self._kept) > KEPT_LAYERS:
                self._kept.pop(0)
        return layer, np.array(indices, dtype=np.int32)


def _covers(free: dict[bytes, list[int]], digests: tuple[bytes, ...]) -> bool:
    """Whether the parts not yet placed (``free``: digest → part indices) hold every
    geometry of ``digests`` (as often as it occurs there)."""
    need: dict[bytes, int] = {}
    for d in digests:
        need[d] = need.get(d, 0) + 1
    return all(len(free.get(d, ())) >= count for d, count in need.items())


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
