"""Build the scene's meshes from a :class:`scenes.WorldState`, and update them in place.

:func:`build_scene` turns a world state into a :class:`render.geometry.SceneGeometry` (all
parts in the world frame); :func:`update_scene` moves it to another time of the same
scenario without rebuilding: vehicles move rigidly, the grain surface (Eq. 3.18) takes the
new heights, the particles are redrawn, and only parts whose arrays changed get a new
``version``. Vertex and face counts never change after the build.

Parts (names are stable; each carries a :class:`Label` and a key of ``MATERIALS``):

==================  ============  ===============================================================
name                label         what
==================  ============  ===============================================================
``ground.<k>``      GROUND        stubble ground tiles (k: slot of the tile window, see below)
``crop.<k>``        CROP          standing crop rows beside and ahead of the harvested strip
``cart``            CART          body: floor per ``cart.floor_z``, walls, rim lip (or user mesh)
``cart.wheels``     CART          two outboard tyres, ``wheel_diameter_m`` × ``wheel_width_m``
``cart.frame``      CART          axle and hitch tongue reaching ``hitch_length_m`` forward
``cart.tarp_bows``  CART          ``tarp_bows`` arcs across the top (only when > 0)
``grain``           GRAIN         the heightmap surface inside the cart (Eq. 3.18)
``combine``         COMBINE       body, grain tank, cab base, feeder house (or user mesh)
``combine.cab``     COMBINE       cab glass
``combine.header``  COMBINE       header of ``header_width_m`` in front
``combine.wheels``  COMBINE       tyres
``auger``           AUGER         tube from the pivot to the boot, and the boot's spout
``tractor``         TRACTOR       chassis, hood, fenders, drawbar (or user mesh)
``tractor.cab``     TRACTOR       cab glass
``tractor.wheels``  TRACTOR       tyres
``grain_stream``    GRAIN_STREAM  octahedra along Eq. 3.2 from the boot to the impact point
``dust``            DUST          octahedra around the impact point (only with density > 0)
``plume``           DUST          the rising dust's particles (only with ``rising_dust``)
==================  ============  ===============================================================

A vehicle whose spec names a mesh file is one part named after the vehicle (``cart``,
``combine``, ``tractor``) replacing all of its built-in parts; the auger stays built-in.

Ground and crop are a window of square tiles of :data:`TILE_M` that follows the combine:
tile slot (a, b) covers the world square whose corner is ((⌊x_c / P⌋ + a)·P,
(⌊y_c / P⌋ + b)·P), P = TILE_M, (x_c, y_c) the combine's position, so the tiles stay fixed
in the world (textures anchored in world space do not slide) and shift by whole tiles as
the combine drives on. The crop stands to the right of the strip the header cuts
(y < y_c − header_width/2) and ahead of the header within the strip; the combine is taken
to drive along +x. On the plane z = 0 (``world.terrain`` None) a tile is one square of two
triangles and a crop row one box.

On terrain each tile is a regular grid of n × n square cells whose vertices lie on
``terrain.height``, with unit normals from the terrain's exact gradient; n
(:func:`ground_cells`) is the fewest cells whose bound on the mesh's height error
(:func:`ground_error_bound_m`, from the terrain's curvature) meets
:data:`GROUND_TOLERANCE_M`, at most :data:`GROUND_MAX_CELLS`. Neighbouring tiles share
their edge vertices bit for bit. A crop row is then a closed solid of n segments along x:
its bottom lies on the terrain at every corner of the row's strip, its top
:data:`CROP_HEIGHT_M` above it. n depends on the terrain alone, so vertex counts stay
fixed; the terrain is part of what a scene is built for (a scene of another terrain is
built anew). A tile's arrays depend only on its world square and the terrain and are kept
per process (:data:`TERRAIN_TILE_CACHE_SIZE` tiles), as are those of a crop tile by which
of its rows stand, unless the header's front cuts one of them.

Vehicles come from a mesh cache kept per process (:func:`mesh_cache_stats`): a vehicle's
parts in its own frame, built and shaded (or read from the user's mesh file), are made once
per key and placed by the vehicle's pose in every :func:`build_scene`, so a frame that draws
a preset seen before does not build it again. The key is the frame and the frozen vehicle
spec, and for a user mesh also the file's absolute path, size and modification time; the
auger's parts are kept by its exact pivot and boot in the combine frame, so a cached part
has the bytes a build from nothing has. The cache holds :data:`MESH_CACHE_SIZE` entries and
drops the least recently used. Its arrays are read-only; a scene's parts get arrays of their
own (placed by pose, faces converted), which :func:`update_scene` and callers may write into.

One frame, several sensors: inside a :func:`shared_parts` block the builds of one world
(a LiDAR's views, then a stereo pair) work out each part and each culling box once and
cull each scene to its own cameras, so the frame costs one build of the parts any sensor
sees; every scene is the one a build of its own gives, byte for byte, with its own arrays.

Culling (with ``cameras``): a part is built only if its axis-aligned world bounding box,
enlarged by :data:`VIEW_MARGIN_M` (tiles: by one tile, for the window's shift, and on
terrain spanning the heights it can take there, :func:`terrain_range_m`), is not
wholly outside the view frustum of at least one camera. The frustum is the intersection of
five half-spaces (in front of the optical centre, and inside the four planes through the
optical centre and the outer edges of the image); a box is outside when all eight of its
corners violate the same half-space. The test never drops a visible box (any point inside
the frustum satisfies all five) but may keep a box that only grazes it. Culling is decided
once at :func:`build_scene`; rebuild if the cameras move relative to the vehicles by more
than the margin. ``cameras=None`` culls nothing; an empty sequence culls everything.

The module is longer than the project's ~600 lines because the parts, their updaters,
the culling boxes, the vehicle-mesh cache and the terrain's tiles share one convention for
a part (name, label, material, arrays it owns) that :func:`update_scene` relies on; the
meshes of each vehicle are built in :mod:`render.vehicles` and the particles in
:mod:`render.particles`.
"""

from __future__ import annotations

import copy
import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from render import particles, vehicles
from render.geometry import CameraLike, Label, MeshPart, SceneGeometry
from render.vehicles import LocalPart
from scenes.constants import GRAVITY_MPS2
from scenes.specs import MeshFileSpec
from scenes.world import WorldState

if TYPE_CHECKING:
    from scenes.field import Terrain

#: Crop row spacing, m: 30-inch rows, the usual US corn spacing (chosen).
CROP_ROW_SPACING_M = 0.762
#: Canopy width of one row and height of mature corn, m (chosen).
CROP_ROW_WIDTH_M = 0.5
CROP_HEIGHT_M = 2.4
#: Rows per tile; the tile side is a whole number of rows so each tile holds the same rows.
CROP_ROWS_PER_TILE = 26
#: Side of a ground / crop tile, m (26 rows of 0.762 m = 19.81 m).
TILE_M = CROP_ROWS_PER_TILE * CROP_ROW_SPACING_M
#: Tile window around the combine's tile: slots a in [−4, 4] along x and b in [−3, 3]
#: along y, about 178 m × 139 m (chosen: beyond it the IPM and chase cameras see sky).
TILE_SLOTS_X = range(-4, 5)
TILE_SLOTS_Y = range(-3, 4)
#: Grain thinner than this counts as none, m (chosen: below the depth resolution of any
#: camera here), and such vertices sink this far under the floor, m (chosen: more than
#: the floor's own sag between grain vertices across a slope break, slope · d / 4 ≈ 8 mm
#: for a 20° hopper side and d = 8.5 cm, so no sliver of grain pokes through).
EMPTY_GRAIN_M = 0.001
GRAIN_SINK_M = 0.01
#: Bounding boxes are enlarged by this for culling, m (chosen: covers the relative motion
#: of vehicles and their cameras between rebuilds, e.g. Machine Sync nudges).
VIEW_MARGIN_M = 1.0


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) pose to (n, 3) points (float64 m), element by element (no BLAS), so
    the same inputs give bit-identical outputs in every part and test."""
    T = np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    return p[:, 0:1] * R[:, 0] + p[:, 1:2] * R[:, 1] + p[:, 2:3] * R[:, 2] + t


def _rotate(T: np.ndarray, normals: np.ndarray) -> np.ndarray:
    R = np.asarray(T, dtype=np.float64)[:3, :3]
    n = np.asarray(normals, dtype=np.float64)
    return n[:, 0:1] * R[:, 0] + n[:, 1:2] * R[:, 1] + n[:, 2:3] * R[:, 2]


# -- culling --------------------------------------------------------------------------------


class _Frustum:
    """The five half-spaces of a camera's view in the world frame: ``normals @ p +
    offsets >= 0`` for every visible point p."""

    def __init__(self, camera: CameraLike) -> None:
        K = np.asarray(camera.K, dtype=np.float64)
        T = np.asarray(camera.T_world_cam, dtype=np.float64)
        if K.shape != (3, 3) or T.shape != (4, 4):
            raise ValueError(
                f"camera {camera!r}: expected K (3, 3) and T_world_cam (4, 4), got "
                f"{K.shape} and {T.shape}"
            )
        w, h = float(camera.width), float(camera.height)
        # Image rows of K: (u·z, v·z, z) = K @ p_cam; pixel edges at −0.5 and size − 0.5.
        rows = np.stack(
            [
                K[2],
                K[0] + 0.5 * K[2],
                (w - 0.5) * K[2] - K[0],
                K[1] + 0.5 * K[2],
                (h - 0.5) * K[2] - K[1],
            ]
        )
        R, t = T[:3, :3], T[:3, 3]
        self.normals = rows @ R.T
        self.offsets = -(self.normals @ t)

    def sees(self, box: np.ndarray) -> bool:
        return bool(self.sees_boxes(np.asarray(box, dtype=np.float64)[None])[0])

    def sees_boxes(self, boxes: np.ndarray) -> np.ndarray:
        """(n,) bool :meth:`sees` of each of ``boxes`` (n, 2, 3), one box at a time."""
        b = np.asarray(boxes, dtype=np.float64)
        corners = b[:, _CORNER_SELECT, _AXES]  # (n, 8, 3)
        side = corners @ self.normals.T + self.offsets  # one (8, 3) @ (3, 5) per box
        return ~np.any(np.all(side < 0.0, axis=1), axis=1)


def box_in_view(box_world_m: np.ndarray, camera: CameraLike) -> bool:
    """Whether a (2, 3) world box (min, max corners, m) may be seen by ``camera`` (the
    conservative test of the module docstring: False only if it is surely outside)."""
    return _Frustum(camera).sees(box_world_m)


def _box_of(points: np.ndarray, margin: float = 0.0) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p.min(axis=0) - margin, p.max(axis=0) + margin])


def _box_corners(lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


#: Index arrays picking a box's 8 corners from its (2, 3) (min, max) rows, in the order of
#: :func:`_box_corners`: corner k takes row ``_CORNER_SELECT[k, i]`` for axis i.
_CORNER_SELECT = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
_AXES = np.arange(3)


# -- the mesh cache -------------------------------------------------------------------------

#: Entries the mesh cache of a process keeps, least recently used dropped first (chosen:
#: one entry is a vehicle's local parts, built-in or the user's, or an auger's; 16 holds
#: every cart, combine and tractor preset with the augers of the combines several times
#: over, at well under 1 MB apiece).
MESH_CACHE_SIZE = 16


@dataclass(frozen=True)
class MeshCacheStats:
    """What the mesh cache of this process did since it was started or cleared: lookups
    that found their parts (``hits``) and that built them (``misses``), and the entries it
    holds now (``size``, at most ``capacity``)."""

    hits: int
    misses: int
    size: int
    capacity: int

    @property
    def hit_rate(self) -> float:
        """hits / (hits + misses); 0 before any lookup."""
        lookups = self.hits + self.misses
        return self.hits / lookups if lookups else 0.0


class _MeshCache:
    """Local parts by key, least recently used dropped first. The stored arrays are
    read-only: a part is built once and placed by pose (into new arrays) in every scene."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._entries: OrderedDict[Hashable, tuple[LocalPart, ...]] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: Hashable, build: Callable[[], list[LocalPart]]) -> tuple[LocalPart, ...]:
        """The parts stored under ``key``, made by ``build`` when missing."""
        with self._lock:
            parts = self._entries.get(key)
            if parts is not None:
                self._entries.move_to_end(key)
                self.hits += 1
                return parts
        parts = tuple(_frozen(part) for part in build())
        with self._lock:
            self.misses += 1
            self._entries[key] = parts
            self._entries.move_to_end(key)
            while len(self._entries) > self.capacity:
                self._entries.popitem(last=False)
        return parts

    def stats(self) -> MeshCacheStats:
        with self._lock:
            return MeshCacheStats(self.hits, self.misses, len(self._entries), self.capacity)

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
            self.hits = self.misses = 0


def _read_only(a: np.ndarray) -> np.ndarray:
    copy = np.array(a)
    copy.setflags(write=False)
    return copy


def _frozen(part: LocalPart) -> LocalPart:
    """``part`` with read-only copies of its arrays."""
    return replace(
        part,
        vertices=_read_only(part.vertices),
        faces=_read_only(part.faces),
        normals=_read_only(part.normals),
    )


_MESH_CACHE = _MeshCache(MESH_CACHE_SIZE)


def mesh_cache_stats() -> MeshCacheStats:
    """Hits, misses and size of this process's mesh cache (:func:`build_scene` looks up
    each vehicle and the auger there)."""
    return _MESH_CACHE.stats()


def clear_mesh_cache() -> None:
    """Empty this process's mesh cache and reset its counts."""
    _MESH_CACHE.clear()


def _vehicle_key(frame: str, spec: Hashable, mesh: MeshFileSpec, base_dir: Path | None) -> Any:
    """The cache key of a vehicle's parts: the frame and the spec, and for a user mesh the
    file's absolute path, size and modification time (a file rewritten in place is read
    again); None when the file cannot be found (not cached: building it raises)."""
    if not mesh.path:
        return (frame, spec)
    path = vehicles.mesh_file_path(mesh, base_dir)
    if not path.is_file():
        return None
    st = path.stat()
    return (frame, spec, str(path.resolve()), st.st_size, st.st_mtime_ns)


# -- one world's parts for several scenes ----------------------------------------------------


class _WorldParts:
    """What :func:`build_scene` works out for one world, each item at most once: culling
    boxes, the vehicles' parts and their placed arrays, and every part's arrays as its
    updater gives them. A build outside :func:`shared_parts` has one of its own; one shared
    by the builds of a block hands each scene copies of the arrays and of the updaters."""

    def __init__(self, world: WorldState, base_dir: Path | None, shared: bool) -> None:
        self.world = world
        self.base_dir = base_dir
        self.shared = shared
        self._memo: dict[Hashable, Any] = {}

    def get(self, key: Hashable, make: Callable[[], Any]) -> Any:
        """The item stored under ``key``, made by ``make`` when missing."""
        if key not in self._memo:
            self._memo[key] = make()
        return self._memo[key]


_SHARED: ContextVar[_WorldParts | None] = ContextVar("render_meshes_shared_parts", default=None)


@contextmanager
def shared_parts(world: WorldState, *, base_dir: Path | None = None) -> Iterator[None]:
    """Within the block, the :func:`build_scene` calls of ``world`` (this very object) with
    this ``base_dir`` work out each part once: a part a later build's cameras see that an
    earlier build of the block made is copied from it, not made again, so one frame's
    scenes for several sensors (a LiDAR's views, a stereo pair) cost one build of the parts
    any of them sees. Each scene is what :func:`build_scene` gives outside the block, byte
    for byte, with arrays and updaters of its own. ``world`` must not change in the block;
    builds of other worlds are not shared."""
    token = _SHARED.set(_WorldParts(world, base_dir, shared=True))
    try:
        yield
    finally:
        _SHARED.reset(token)


def _parts_for(world: WorldState, base_dir: Path | None) -> _WorldParts:
    """The block's parts of ``world`` (:func:`shared_parts`), or new ones for one build."""
    shared = _SHARED.get()
    if shared is not None and shared.world is world and shared.base_dir == base_dir:
        return shared
    return _WorldParts(world, base_dir, shared=False)


# -- updaters: world -> (vertices, normals) of one part ---------------------------------------

#: The auger is rebuilt when its pivot or boot moves this far in the combine frame, m
#: (chosen: far below a pixel at any range the cameras see it from; float64 rounding of
#: the frame change is ~1e-13 m).
AUGER_REBUILD_M = 1e-9

Arrays = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True, eq=False)
class _Rigid:
    """A part fixed in a vehicle frame (``frame``: "cart", "combine" or "tractor")."""

    frame: str
    vertices: np.ndarray
    normals: np.ndarray

    def __call__(self, world: WorldState) -> Arrays:
        T = getattr(world, f"T_world_{self.frame}")
        return transform_points(T, self.vertices), _rotate(T, self.normals)


class _Auger:
    """The auger tube and its spout. While the combine stands upright (its z axis is the
    world's, so the spout stays vertical) the auger is built in the combine frame and moved
    with it, rebuilt only when the pivot, the boot or the tube radius move in that frame
    (to :data:`AUGER_REBUILD_M`); otherwise it is built in the world frame.

    In the field world (a world whose motion carries a :class:`scenes.field.Field`) the
    tube and its spout are one rigid body hung on the combine: built once in the combine
    frame where it hangs still (the boot without the swing: the pour point; the spout
    along the combine's z) and moved with the combine, and, while the auger shakes, turned
    about the pivot by the smallest rotation that takes the still tube's axis to the shaken
    one (the swing is rigid, so the tube keeps its length; the turn about its own axis
    this leaves out is a product of the swing's angles, a fraction of a degree). It is
    rebuilt only when the pivot moves or the tube's length or radius change."""

    def __init__(self) -> None:
        self._key: tuple[float, ...] | None = None
        self._local: Arrays | None = None
        #: Faces of the last build (the same for every build: :func:`vehicles.shade`
        #: splits by topology and crease angles only).
        self.faces: np.ndarray | None = None
        #: The field world's build: (pivot, unit axis, length, radius) in the combine frame.
        self._rigid: tuple[np.ndarray, np.ndarray, float, float] | None = None

    def __call__(self, world: WorldState) -> Arrays:
        T = np.asarray(world.T_world_combine, dtype=np.float64)
        radius = float(world.combine.auger_tube_radius_m)
        pivot = np.asarray(world.auger_pivot_world_m, dtype=np.float64)
        boot = np.asarray(world.boot_world_m, dtype=np.float64)
        if world.motion is not None and world.motion.field is not None:
            # The still tube: the boot without the swing (where the grain pours).
            Tk = np.asarray(world.T_world_cart, dtype=np.float64)
            still = Tk[:3, :3] @ np.asarray(world.motion.pour_cart_m) + Tk[:3, 3]
            return self._swung(T, pivot, still, boot, radius)
        if not np.array_equal(T[:3, 2], [0.0, 0.0, 1.0]):
            part = vehicles.auger_part(pivot, boot, radius)
            self.faces = part.faces
            return part.vertices, part.normals
        R, t = T[:3, :3], T[:3, 3]
        pivot_local, boot_local = (pivot - t) @ R, (boot - t) @ R
        key = (*np.round(np.concatenate([pivot_local, boot_local]) / AUGER_REBUILD_M), radius)
        if key != self._key or self._local is None:
            # Cached by the exact local points: the same bytes as building it here.
            cache_key = ("auger", pivot_local.tobytes(), boot_local.tobytes(), radius)
            (part,) = _MESH_CACHE.get(
                cache_key, lambda: [vehicles.auger_part(pivot_local, boot_local, radius)]
            )
            self._key, self._local, self.faces = key, (part.vertices, part.normals), part.faces
        vertices, normals = self._local
        return transform_points(T, vertices), _rotate(T, normals)

    def _swung(
        self, T: np.ndarray, pivot: np.ndarray, still: np.ndarray, boot: np.ndarray, radius: float
    ) -> Arrays:
        R, t = T[:3, :3], T[:3, 3]
        pivot_local, still_local = (pivot - t) @ R, (still - t) @ R
        arm = (boot - t) @ R - pivot_local
        length = float(np.linalg.norm(arm))
        built = self._rigid
        if (
            built is None
            or self._local is None
            or np.max(np.abs(built[0] - pivot_local)) > AUGER_REBUILD_M
            or abs(built[2] - length) > AUGER_REBUILD_M
            or built[3] != radius
        ):
            part = vehicles.auger_part(pivot_local, still_local, radius)
            self._local, self.faces = (part.vertices, part.normals), part.faces
            axis = still_local - pivot_local
            self._rigid = built = (pivot_local.copy(), axis / np.linalg.norm(axis), length, radius)
            self._key = None
        vertices, normals = self._local
        Q = _rotation_between(built[1], arm / length)
        turned = (vertices - built[0]) @ Q.T + built[0]
        return transform_points(T, turned), _rotate(T, normals @ Q.T)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation taking unit ``a`` to unit ``b`` (identity when equal)."""
    v = np.cross(a, b)
    c = float(a @ b)
    s2 = float(v @ v)
    if s2 < 1e-30:
        return np.eye(3)
    V = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + V + V @ V * ((1.0 - c) / s2)


def _snap(world: WorldState) -> tuple[int, int]:
    xc, yc = np.asarray(world.T_world_combine, dtype=np.float64)[:2, 3]
    return math.floor(xc / TILE_M), math.floor(yc / TILE_M)


def _tile_origin(world: WorldState, a: int, b: int) -> tuple[float, float]:
    si, sj = _snap(world)
    return (si + a) * TILE_M, (sj + b) * TILE_M


@dataclass(frozen=True)
class _GroundTile:
    a: int
    b: int

    def __call__(self, world: WorldState) -> Arrays:
        x0, y0 = _tile_origin(world, self.a, self.b)
        x1, y1 = x0 + TILE_M, y0 + TILE_M
        v = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        return v, np.tile((0.0, 0.0, 1.0), (4, 1))


_GROUND_FACES = np.array([[0, 1, 2], [0, 2, 3]])


# -- terrain ----------------------------------------------------------------------------------

#: Largest height error allowed between the ground mesh and the terrain under it, m
#: (chosen: about the range noise of the OS0 LiDAR preset, 1.5 cm in ``sensors/lidar.py``;
#: it is a bound, the error of a typical field is a few times smaller).
GROUND_TOLERANCE_M = 0.02
#: Most cells along a side of a ground tile on terrain (chosen: 64 cells of 0.31 m keep the
#: tile window below 520k ground triangles; only fields with correlation lengths of a few
#: metres need more to meet :data:`GROUND_TOLERANCE_M`, and :func:`ground_error_bound_m`
#: then says how far the mesh may stray).
GROUND_MAX_CELLS = 64
#: Entries the terrain tile cache keeps, least recently used dropped first (chosen: a
#: window's ground tiles, crop grids and crop rows, at most 3 · 63, with room for those a
#: window moving on by a tile brings in; an entry holds 10-80 kB at 14 cells a side and
#: 0.1-0.35 MB at :data:`GROUND_MAX_CELLS`).
TERRAIN_TILE_CACHE_SIZE = 256
#: How far below its lower bound of the terrain the stream box's search aims each step, m
#: (chosen: ends the search in a few steps; the box is padded by more than this anyway).
_FALL_SLACK_M = 0.5
#: Steps the stream box's search may take (chosen: far more than it needs; on the
#: steepest and roughest terrain the bounds allow it took two, measured).
_FALL_STEPS = 64


def _terrain_key(terrain: Terrain | None) -> tuple[bytes, bytes, bytes, float] | None:
    """The content of ``terrain`` as a hashable key (None for the plane z = 0)."""
    if terrain is None:
        return None
    return (
        np.asarray(terrain.kx, dtype=np.float64).tobytes(),
        np.asarray(terrain.ky, dtype=np.float64).tobytes(),
        np.asarray(terrain.phase, dtype=np.float64).tobytes(),
        float(terrain.amp),
    )


def _modes(terrain: Terrain) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(kx, ky) of the cosines and the hillside's gradient (gx, gy): the layout of
    :class:`scenes.field.Terrain`, whose last wave vector holds the hillside."""
    kx = np.asarray(terrain.kx, dtype=np.float64)
    ky = np.asarray(terrain.ky, dtype=np.float64)
    return kx[:-1], ky[:-1], float(kx[-1]), float(ky[-1])


def terrain_curvature_bound(terrain: Terrain) -> float:
    """A bound on the terrain's curvature everywhere, 1/m: amp · Σ |k|² over the cosines,
    which no second derivative along any direction (the spectral norm of the Hessian,
    −amp · Σ cos(k·p + φ) k kᵀ; the hillside adds none) exceeds."""
    kx, ky, _, _ = _modes(terrain)
    return abs(float(terrain.amp)) * float(np.sum(kx * kx + ky * ky))


def ground_error_bound_m(terrain: Terrain, cells: int) -> float:
    """A bound on the height error of a ground tile of ``cells`` × ``cells`` square cells
    on ``terrain``, m: M · d² / 4, d = TILE_M / cells, M = :func:`terrain_curvature_bound`.

    Each cell is two right triangles with legs d; the mesh is the linear interpolant of
    the exact heights at their corners. At a point p of a triangle with corners p_i and
    barycentric weights λ_i, Taylor's theorem about p gives h(p_i) = h(p) + ∇h·(p_i − p)
    + ½ (p_i − p)ᵀ H(ξ_i) (p_i − p), and Σ λ_i (p_i − p) = 0, so the interpolant differs
    from h(p) by at most ½ M Σ λ_i |p_i − p|² = ½ M (Σ λ_i |p_i − c|² − |p − c|²) for any
    c, at most ½ M R² with c the centre of the smallest circle around the triangle,
    R = d / √2 (half its hypotenuse).
    """
    if int(cells) != cells or cells < 1:
        raise ValueError(f"cells must be a whole number >= 1, got {cells!r}")
    d = TILE_M / int(cells)
    return 0.25 * terrain_curvature_bound(terrain) * d * d


def ground_cells(terrain: Terrain) -> int:
    """Cells along each side of a ground tile on ``terrain``: the fewest whose
    :func:`ground_error_bound_m` is within :data:`GROUND_TOLERANCE_M` (1 for a plane), at
    most :data:`GROUND_MAX_CELLS`."""
    m = terrain_curvature_bound(terrain)
    cells = max(1, math.ceil(0.5 * TILE_M * math.sqrt(m / GROUND_TOLERANCE_M)))
    # The square root may round the count one short of the bound.
    while cells < GROUND_MAX_CELLS and ground_error_bound_m(terrain, cells) > GROUND_TOLERANCE_M:
        cells += 1
    return min(cells, GROUND_MAX_CELLS)


def terrain_range_m(
    terrain: Terrain, lo_xy: Sequence[float] | np.ndarray, hi_xy: Sequence[float] | np.ndarray
) -> tuple[float, float]:
    """(lowest, highest) bound of the terrain's height over the world rectangle from
    ``lo_xy`` to ``hi_xy`` (x, y) m: the hillside at the rectangle's corners, less and
    more the cosines' largest sum amp · n."""
    _, _, gx, gy = _modes(terrain)
    n = len(terrain.kx) - 1
    x = np.array([lo_xy[0], hi_xy[0]], dtype=np.float64)
    y = np.array([lo_xy[1], hi_xy[1]], dtype=np.float64)
    plane = gx * x[:, None] + gy * y[None, :]
    relief = abs(float(terrain.amp)) * n
    return float(plane.min()) - relief, float(plane.max()) + relief


def _unit_normals(gradient: np.ndarray) -> np.ndarray:
    """(..., 3) unit normals (−∂h/∂x, −∂h/∂y, 1) / |·| of (..., 2) gradients."""
    g = np.asarray(gradient, dtype=np.float64)
    n = np.concatenate([-g, np.ones((*g.shape[:-1], 1))], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _tile_edges(index: int, cells: int) -> np.ndarray:
    """(cells + 1,) world coordinates of the cell edges of tile ``index`` along one axis:
    the first and last are the tile's edges exactly as :func:`_tile_origin` places them,
    so neighbouring tiles share their edge vertices bit for bit."""
    return (index * cells + np.arange(cells + 1)) / cells * TILE_M


class _TileCache:
    """Arrays of terrain tiles by key, least recently used dropped first. The stored
    arrays are read-only; callers copy them into the scene's parts."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._entries: OrderedDict[Hashable, tuple[np.ndarray, ...]] = OrderedDict()
        self._lock = threading.Lock()

    def get(
        self, key: Hashable, build: Callable[[], tuple[np.ndarray, ...]]
    ) -> tuple[np.ndarray, ...]:
        """The arrays stored under ``key``, made by ``build`` when missing."""
        with self._lock:
            arrays = self._entries.get(key)
            if arrays is not None:
                self._entries.move_to_end(key)
                return arrays
        arrays = tuple(_read_only(a) for a in build())
        with self._lock:
            self._entries[key] = arrays
            self._entries.move_to_end(key)
            while len(self._entries) > self.capacity:
                self._entries.popitem(last=False)
        return arrays

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()


_TILE_CACHE = _TileCache(TERRAIN_TILE_CACHE_SIZE)


def terrain_ground_tile(terrain: Terrain, i: int, j: int, cells: int) -> Arrays:
    """The ground of world tile (i, j) (the square with corner (i·TILE_M, j·TILE_M)) on
    ``terrain``: (cells + 1)² vertices, vertex (p, q) at index p·(cells + 1) + q on the
    regular grid of the tile with z = ``terrain.height`` there, and unit normals from the
    terrain's exact gradient, (n, 3) float64 (faces: ``vehicles.grid_faces``)."""

    def build() -> tuple[np.ndarray, ...]:
        X, Y = np.meshgrid(_tile_edges(i, cells), _tile_edges(j, cells), indexing="ij")
        Z = terrain.height(X, Y)
        normals = _unit_normals(terrain.gradient(X, Y))
        return np.stack([X, Y, Z], axis=-1).reshape(-1, 3), normals.reshape(-1, 3)

    vertices, normals = _TILE_CACHE.get((_terrain_key(terrain), "ground", cells, i, j), build)
    return vertices, normals


@dataclass(frozen=True)
class _TerrainGroundTile:
    """Slot (a, b) of the tile window as :func:`terrain_ground_tile` (``cells`` a side)."""

    a: int
    b: int
    cells: int

    def __call__(self, world: WorldState) -> Arrays:
        assert world.terrain is not None  # the scene's specs hold the terrain
        si, sj = _snap(world)
        return terrain_ground_tile(world.terrain, si + self.a, sj + self.b, self.cells)


def _harvest_edges(world: WorldState) -> tuple[float, float, float]:
    """(y_right, y_left, x_header_front) world m: the strip the header cuts and where its
    front is (the combine is taken to drive along +x)."""
    c = world.combine
    front = 0.25 * c.length_m + vehicles.COMBINE_FEEDER_M + vehicles.COMBINE_HEADER_DEPTH_M
    x_front = transform_points(world.T_world_combine, np.array([[front, 0.0, 0.0]]))[0, 0]
    yc = float(np.asarray(world.T_world_combine, dtype=np.float64)[1, 3])
    return yc - 0.5 * c.header_width_m, yc + 0.5 * c.header_width_m, float(x_front)


def _box_template() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit cube with 4 vertices per side: selectors (24, 3) in {0, 1}, normals (24, 3),
    faces (12, 3), counter-clockwise seen from outside."""
    sel: list[list[float]] = []
    nrm: list[list[float]] = []
    faces: list[list[int]] = []
    for axis in range(3):
        u, w = (axis + 1) % 3, (axis + 2) % 3
        for sign in (1.0, 0.0):
            quad = [(0, 0), (1, 0), (1, 1), (0, 1)]
            if sign == 0.0:
                quad = quad[::-1]
            base = len(sel)
            for qu, qw in quad:
                s = [0.0, 0.0, 0.0]
                s[axis], s[u], s[w] = sign, qu, qw
                sel.append(s)
                n = [0.0, 0.0, 0.0]
                n[axis] = 1.0 if sign else -1.0
                nrm.append(n)
            faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return np.array(sel), np.array(nrm), np.array(faces)


_BOX_SEL, _BOX_NORMALS, _BOX_FACES = _box_template()


def boxes(lo: np.ndarray, hi: np.ndarray) -> Arrays:
    """Flat-shaded axis-aligned boxes from corners lo, hi (n, 3) m: vertices and normals
    (24·n, 3) float64 (faces from :func:`box_faces`)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    v = lo[:, None, :] + _BOX_SEL[None] * (hi - lo)[:, None, :]
    n = np.broadcast_to(_BOX_NORMALS[None], v.shape)
    return v.reshape(-1, 3), n.reshape(-1, 3).copy()


def box_faces(count: int) -> np.ndarray:
    """(12·count, 3) int64 faces of ``count`` boxes of :func:`boxes`."""
    return (24 * np.arange(count)[:, None, None] + _BOX_FACES[None]).reshape(-1, 3)


@dataclass(frozen=True)
class _CropTile:
    """The rows of one tile, clipped to the standing crop; rows with no crop collapse to a
    point on the ground."""

    a: int
    b: int

    def __call__(self, world: WorldState) -> Arrays:
        x0, y0 = _tile_origin(world, self.a, self.b)
        x1 = x0 + TILE_M
        y_right, y_left, x_front = _harvest_edges(world)
        lanes = y0 + CROP_ROW_SPACING_M * (np.arange(CROP_ROWS_PER_TILE) + 0.5)
        lo_x = np.where(lanes < y_right, x0, np.where(lanes < y_left, max(x0, x_front), x1))
        empty = lo_x >= x1
        half = 0.5 * CROP_ROW_WIDTH_M
        lo = np.stack([lo_x, lanes - half, np.zeros_like(lanes)], axis=1)
        hi = np.stack(
            [np.full_like(lanes, x1), lanes + half, np.full_like(lanes, CROP_HEIGHT_M)], 1
        )
        lo[empty] = np.stack([np.full(empty.sum(), x0), lanes[empty], np.zeros(empty.sum())], 1)
        hi[empty] = lo[empty]
        return boxes(lo, hi)


def _row_faces(segments: int) -> np.ndarray:
    """(8·segments + 4, 3) faces of one crop row on terrain (:func:`_crop_rows`' vertex
    layout), counter-clockwise seen from outside."""
    n = segments
    s = np.arange(n)
    top, bottom, side_a, side_b = (k * 2 * (n + 1) for k in range(4))
    start, end = 8 * (n + 1), 8 * (n + 1) + 4

    def quads(base: int) -> np.ndarray:
        """Two triangles per segment of a strip whose corner (s, c) is at base + 2·s + c,
        counter-clockwise seen from +z (top) or −y (the side at y_a)."""
        p00, p10 = base + 2 * s, base + 2 * (s + 1)
        p11, p01 = p10 + 1, p00 + 1
        return np.concatenate([np.stack([p00, p10, p11], 1), np.stack([p00, p11, p01], 1)])

    up, down = quads(top), quads(bottom)[:, [0, 2, 1]]
    a, b = quads(side_a), quads(side_b)[:, [0, 2, 1]]
    caps = np.array(
        [
            [start, start + 2, start + 1],
            [start, start + 3, start + 2],
            [end, end + 1, end + 2],
            [end, end + 2, end + 3],
        ]
    )
    return np.concatenate([up, down, a, b, caps]).astype(np.int64)


def crop_faces(rows: int, segments: int) -> np.ndarray:
    """(rows · (8·segments + 4), 3) int64 faces of ``rows`` crop rows on terrain of
    ``segments`` segments each (:func:`_crop_rows`)."""
    per_row = 8 * (segments + 1) + 8
    return (per_row * np.arange(rows)[:, None, None] + _row_faces(segments)[None]).reshape(-1, 3)


def _crop_rows(u: np.ndarray, y: np.ndarray, z: np.ndarray, normals: np.ndarray) -> Arrays:
    """Vertices and normals of crop rows standing on terrain, each a closed solid of
    vertical walls :data:`CROP_HEIGHT_M` high over a strip of the ground.

    ``u`` (R, n + 1): x of the strip's cross-sections; ``y`` (R, 2): its two long sides;
    ``z`` (R, 2, n + 1): the ground height under each corner; ``normals`` (R, 2, n + 1, 3):
    the ground's unit normal there. Per row, 8·(n + 1) + 8 vertices: the top (corner
    (s, side) at 2·s + side), the bottom, the two long walls (corner (s, level) at
    2·s + level, level 1 on top), the start and the end cap (four corners each: side 0 and
    side 1 on the ground, then side 1 and side 0 on top). The top and the bottom follow
    the ground (their normals are its normals, the bottom's turned down); walls and caps
    are vertical, flat shaded."""
    rows, n1 = u.shape
    top = z + CROP_HEIGHT_M
    ys = np.broadcast_to(y[:, :, None], z.shape)
    us = np.broadcast_to(u[:, None, :], z.shape)

    def corners(x: np.ndarray, yy: np.ndarray, zz: np.ndarray) -> np.ndarray:
        return np.stack([x, yy, zz], axis=-1)

    # Corners indexed (row, s, side) on the top and on the ground.
    upper = corners(us, ys, top).transpose(0, 2, 1, 3)
    lower = corners(us, ys, z).transpose(0, 2, 1, 3)
    wall = [np.stack([lower[:, :, side], upper[:, :, side]], axis=2) for side in (0, 1)]
    ends = [
        np.stack([lower[:, s, 0], lower[:, s, 1], upper[:, s, 1], upper[:, s, 0]], 1)
        for s in (0, n1 - 1)
    ]
    vertices = np.concatenate(
        [
            upper.reshape(rows, -1, 3),
            lower.reshape(rows, -1, 3),
            wall[0].reshape(rows, -1, 3),
            wall[1].reshape(rows, -1, 3),
            ends[0],
            ends[1],
        ],
        axis=1,
    )
    up = normals.transpose(0, 2, 1, 3).reshape(rows, -1, 3)

    def flat(direction: tuple[float, float, float], count: int) -> np.ndarray:
        return np.broadcast_to(np.array(direction), (rows, count, 3))

    walls = 2 * n1
    normal = np.concatenate(
        [
            up,
            -up,
            flat((0.0, -1.0, 0.0), walls),
            flat((0.0, 1.0, 0.0), walls),
            flat((-1.0, 0.0, 0.0), 4),
            flat((1.0, 0.0, 0.0), 4),
        ],
        axis=1,
    )
    return vertices.reshape(-1, 3), normal.reshape(-1, 3)


def terrain_crop_grid(terrain: Terrain, i: int, j: int, cells: int) -> tuple[np.ndarray, ...]:
    """The ground under the crop rows of world tile (i, j) on ``terrain``: heights
    (rows, 2, cells + 1) and unit normals (rows, 2, cells + 1, 3) at the cell edges along x
    (as the ground tile's) on both long sides of every row."""

    def build() -> tuple[np.ndarray, ...]:
        xs = _tile_edges(i, cells)
        y = _crop_sides(j * TILE_M)
        X = np.broadcast_to(xs[None, None, :], (*y.shape, cells + 1))
        Y = np.broadcast_to(y[:, :, None], X.shape)
        return terrain.height(X, Y), _unit_normals(terrain.gradient(X, Y))

    return _TILE_CACHE.get((_terrain_key(terrain), "crop", cells, i, j), build)


def _crop_lanes(y0: float) -> np.ndarray:
    """(rows,) y of the crop rows' centre lines of a tile whose edge is at ``y0``, m."""
    return y0 + CROP_ROW_SPACING_M * (np.arange(CROP_ROWS_PER_TILE) + 0.5)


def _crop_sides(y0: float) -> np.ndarray:
    """(rows, 2) y of both long sides of the crop rows of a tile whose edge is at ``y0``."""
    lanes = _crop_lanes(y0)
    half = 0.5 * CROP_ROW_WIDTH_M
    return np.stack([lanes - half, lanes + half], axis=1)


@dataclass(frozen=True)
class _TerrainCropTile:
    """The rows of one tile on terrain, clipped to the standing crop as :class:`_CropTile`
    clips them: each row a solid of ``cells`` segments (the ground tile's cells along x)
    whose bottom lies on the terrain at every corner and whose top is :data:`CROP_HEIGHT_M`
    above it; a segment before the row's start collapses onto it, and a row with no crop
    onto one point of the ground."""

    a: int
    b: int
    cells: int

    def __call__(self, world: WorldState) -> Arrays:
        terrain = world.terrain
        assert terrain is not None  # the scene's specs hold the terrain
        si, sj = _snap(world)
        i, j = si + self.a, sj + self.b
        x0, y0 = _tile_origin(world, self.a, self.b)
        x1 = x0 + TILE_M
        y_right, y_left, x_front = _harvest_edges(world)
        lanes = _crop_lanes(y0)
        lo_x = np.where(lanes < y_right, x0, np.where(lanes < y_left, max(x0, x_front), x1))
        cut = (lo_x > x0) & (lo_x < x1)
        empty = lo_x >= x1
        if not cut.any():
            # Only which rows stand changes such a tile: kept by that, in float32 (what a
            # part holds), and copied out (a part owns its arrays).
            key = (_terrain_key(terrain), "crop rows", self.cells, i, j, empty.tobytes())
            kept = _TILE_CACHE.get(
                key,
                lambda: tuple(a.astype(np.float32) for a in self._rows(terrain, i, j, lo_x)),
            )
            return np.array(kept[0]), np.array(kept[1])
        return self._rows(terrain, i, j, lo_x)

    def _rows(self, terrain: Terrain, i: int, j: int, lo_x: np.ndarray) -> Arrays:
        """The rows of world tile (i, j) standing from ``lo_x`` (rows,) to its far edge."""
        heights, normals = terrain_crop_grid(terrain, i, j, self.cells)
        xs = _tile_edges(i, self.cells)
        x0 = float(xs[0])
        x1 = x0 + TILE_M  # as the caller's lo_x has it (xs[-1] may differ in the last bit)
        y = _crop_sides(j * TILE_M)
        u = np.maximum(xs[None, :], lo_x[:, None])
        z, nrm = heights, normals
        cut = (lo_x > x0) & (lo_x < x1)
        if cut.any():
            z, nrm = np.array(heights), np.array(normals)
            x_cut = np.broadcast_to(lo_x[cut][:, None], (int(cut.sum()), 2))
            z_cut = terrain.height(x_cut, y[cut])
            n_cut = _unit_normals(terrain.gradient(x_cut, y[cut]))
            before = (xs[None, :] < lo_x[cut][:, None])[:, None, :]
            z[cut] = np.where(before, z_cut[:, :, None], z[cut])
            nrm[cut] = np.where(before[..., None], n_cut[:, :, None, :], nrm[cut])
        vertices, normal = _crop_rows(u, y, z, nrm)
        empty = lo_x >= x1
        if empty.any():
            per_row = vertices.reshape(CROP_ROWS_PER_TILE, -1, 3)
            point = np.stack([np.full(int(empty.sum()), x0), y[empty, 0], z[empty, 0, 0]], 1)
            per_row[empty] = point[:, None, :]
        return vertices, normal


def _crop_slot_possible(world: WorldState, a: int, b: int) -> bool:
    """Whether slot (a, b) can hold crop for any position of the combine within its tile."""
    y_right, y_left, x_front = _harvest_edges(world)
    xc, yc = np.asarray(world.T_world_combine, dtype=np.float64)[:2, 3]
    y_lo = yc + (b - 1) * TILE_M
    x_hi = xc + (a + 1) * TILE_M
    return y_lo < y_right or (y_lo < y_left and x_hi > x_front)


def grain_surface(world: WorldState) -> Arrays:
    """The grain surface of Eq. 3.18 in the world frame.

    One vertex per heightmap cell (i, j) at index i·ny + j, at the cell centre
    (x_i, y_j, h_ij) of the cart frame mapped by ``T_world_cart``; the first and last
    vertex rows/columns move onto the inner wall planes x = ±L/2, y = ±W/2 (and any cell
    centre beyond a wall onto it) so the surface meets the walls. Heights are clamped to
    no lower than ``cart.floor_z`` at the vertex; invalid cells take the floor height.
    Where that leaves less than :data:`EMPTY_GRAIN_M` of grain the vertex is sunk
    :data:`GRAIN_SINK_M` under the floor, hidden, so an empty floor shows (and is labelled)
    as the cart rather than flickering between the two coincident surfaces. Normals come from
    central differences of the cell-centre heights (one-sided at the edges), (−∂h/∂x,
    −∂h/∂y, 1) normalised, rotated into the world. Returns vertices and unit normals,
    (nx·ny, 3) float64.
    """
    hm, cart = world.grain, world.cart
    x, y = hm.cell_centres()
    half_l, half_w = 0.5 * cart.length_m, 0.5 * cart.width_m
    xv, yv = np.clip(x, -half_l, half_l), np.clip(y, -half_w, half_w)
    if len(xv) >= 2:
        xv[0], xv[-1] = -half_l, half_l
    if len(yv) >= 2:
        yv[0], yv[-1] = -half_w, half_w
    X, Y = np.meshgrid(xv, yv, indexing="ij")
    h = np.asarray(hm.z, dtype=np.float64)
    floor = cart.floor_z(X, Y)
    z = np.maximum(np.where(hm.valid, h, floor), floor)
    z = np.where(z - floor < EMPTY_GRAIN_M, floor - GRAIN_SINK_M, z)
    Xc, Yc = np.meshgrid(x, y, indexing="ij")
    floor_c = cart.floor_z(Xc, Yc)
    zc = np.maximum(np.where(hm.valid, h, floor_c), floor_c)
    gx = np.gradient(zc, x, axis=0) if len(x) >= 2 else np.zeros_like(zc)
    gy = np.gradient(zc, y, axis=1) if len(y) >= 2 else np.zeros_like(zc)
    n = np.stack([-gx, -gy, np.ones_like(zc)], axis=-1).reshape(-1, 3)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    points = np.stack([X, Y, z], axis=-1).reshape(-1, 3)
    return transform_points(world.T_world_cart, points), _rotate(world.T_world_cart, n)


class _Grain:
    def __call__(self, world: WorldState) -> Arrays:
        return grain_surface(world)


@dataclass(frozen=True)
class _Stream:
    capacity: int

    def __call__(self, world: WorldState) -> Arrays:
        rng, _ = particles.frame_generators(world)
        centres = particles.stream_centres(world, rng)
        return particles.octahedra(
            centres, particles.STREAM_PARTICLE_SIZE_M, self.capacity, world.boot_world_m
        )


@dataclass(frozen=True)
class _Dust:
    capacity: int

    def __call__(self, world: WorldState) -> Arrays:
        _, rng = particles.frame_generators(world)
        centres = particles.dust_centres(world, rng)
        return particles.octahedra(
            centres, world.dust.particle_size_m, self.capacity, world.boot_world_m
        )


@dataclass(frozen=True)
class _Plume:
    """The rising dust's particles (:func:`render.particles.plume_octahedra`)."""

    capacity: int

    def __call__(self, world: WorldState) -> Arrays:
        return particles.plume_octahedra(world, self.capacity)


# -- the scene --------------------------------------------------------------------------------


@dataclass(eq=False)
class MeshScene(SceneGeometry):
    """A :class:`SceneGeometry` made by :func:`build_scene`, with what :func:`update_scene`
    needs: the specs it was built for, the grain grid shape and one updater per part."""

    specs: tuple[object, ...] = ()
    grain_shape: tuple[int, int] = (0, 0)
    updaters: dict[str, Any] = field(default_factory=dict, repr=False)


def _specs(world: WorldState) -> tuple[object, ...]:
    return (
        world.cart,
        world.combine,
        world.tractor,
        world.dust,
        world.seed,
        _terrain_key(world.terrain),
        world.plume is not None,
    )


def _vehicle_parts(world: WorldState, base_dir: Path | None) -> list[tuple[str, LocalPart]]:
    """(frame, part) of every vehicle part in its own frame, built-in or the user's, from
    the mesh cache (read-only arrays)."""
    vehicle_specs: list[tuple[str, Any, Label, str, Callable[[Any], list[LocalPart]]]] = [
        ("cart", world.cart, Label.CART, "cart_paint", vehicles.cart_parts),
        ("combine", world.combine, Label.COMBINE, "combine_paint", vehicles.combine_parts),
        ("tractor", world.tractor, Label.TRACTOR, "tractor_paint", vehicles.tractor_parts),
    ]
    out: list[tuple[str, LocalPart]] = []
    for frame, spec, label, material, built_in in vehicle_specs:
        parts = _local_parts(frame, spec, label, material, built_in, base_dir)
        out += [(frame, part) for part in parts]
    return out


def _local_parts(
    frame: str,
    spec: Any,
    label: Label,
    material: str,
    built_in: Callable[[Any], list[LocalPart]],
    base_dir: Path | None,
) -> Sequence[LocalPart]:
    """The parts of one vehicle (``spec``, in ``frame``), the user's mesh when its spec
    names one, looked up in (or added to) the mesh cache."""
    mesh: MeshFileSpec = spec.mesh

    def build() -> list[LocalPart]:
        if mesh.path:
            return [vehicles.user_mesh_part(frame, mesh, base_dir, label, material)]
        return built_in(spec)

    key = _vehicle_key(frame, spec, mesh, base_dir)
    return build() if key is None else _MESH_CACHE.get(key, build)


def build_scene(
    world: WorldState,
    cameras: Sequence[CameraLike] | None = None,
    *,
    base_dir: Path | None = None,
) -> SceneGeometry:
    """All meshes of ``world`` in the world frame (parts and culling: module docstring).

    ``cameras``: camera-like objects (``K``, ``width``, ``height``, ``T_world_cam``); parts
    wholly outside all their views are not built. ``base_dir`` resolves relative
    user mesh paths (the scenario file's folder; the current directory when None).
    Raises ValueError if a user mesh file is missing or unreadable.

    Inside a :func:`shared_parts` block of ``world`` the parts an earlier build of the
    block made are copied, not made again (the scene is the same either way).
    """
    views = None if cameras is None else [_Frustum(c) for c in cameras]
    scene = MeshScene(specs=_specs(world), grain_shape=world.grain.shape)
    store = _parts_for(world, base_dir)

    def wanted(box: np.ndarray) -> bool:
        return views is None or any(v.sees(box) for v in views)

    def add(
        name: str,
        label: Label,
        material: str,
        faces: np.ndarray,
        updater: Any,
        arrays: Arrays | None = None,
    ) -> None:
        """Append a part; ``arrays``: ``updater(world)`` when the caller has it already."""
        if arrays is None:
            arrays = store.get(("arrays", name), partial(updater, world))
        vertices, normals = arrays
        if store.shared:  # the scene's own arrays and updater, not the block's
            vertices = np.array(vertices, dtype=np.float32)
            normals = np.array(normals, dtype=np.float32)
            updater = copy.copy(updater)
        scene.parts.append(MeshPart(name, label, material, vertices, faces, normals))
        scene.updaters[name] = updater

    terrain = world.terrain

    def tile_box(a: int, b: int, height: float) -> np.ndarray:
        x0, y0 = _tile_origin(world, a, b)
        lo_xy, hi_xy = (x0 - TILE_M, y0 - TILE_M), (x0 + 2 * TILE_M, y0 + 2 * TILE_M)
        z_lo, z_hi = (0.0, 0.0) if terrain is None else terrain_range_m(terrain, lo_xy, hi_xy)
        return np.array([[*lo_xy, z_lo], [*hi_xy, z_hi + height]])

    def tiles_wanted(tiles: Sequence[tuple[int, int]], height: float) -> list[bool]:
        """:func:`wanted` of each tile's box, all tiles at once for each camera."""
        boxes = store.get(
            ("tile_boxes", tuple(tiles), height),
            lambda: np.array([tile_box(a, b, height) for a, b in tiles]).reshape(-1, 2, 3),
        )
        if views is None:
            return [True] * len(tiles)
        seen = np.zeros(len(tiles), dtype=bool)
        for view in views:
            seen |= view.sees_boxes(boxes)
        return [bool(v) for v in seen]

    slots = [(a, b) for a in TILE_SLOTS_X for b in TILE_SLOTS_Y]
    crop_slots = store.get(
        ("crop_slots",), lambda: [(a, b) for a, b in slots if _crop_slot_possible(world, a, b)]
    )
    ground: Callable[[int, int], Any] = _GroundTile
    crop: Callable[[int, int], Any] = _CropTile
    ground_faces, crop_faces_ = _GROUND_FACES, box_faces(CROP_ROWS_PER_TILE)
    if terrain is not None:
        cells = ground_cells(terrain)
        ground = partial(_TerrainGroundTile, cells=cells)
        crop = partial(_TerrainCropTile, cells=cells)
        ground_faces = vehicles.grid_faces(cells + 1, cells + 1)
        crop_faces_ = crop_faces(CROP_ROWS_PER_TILE, cells)
    for k, ((a, b), seen) in enumerate(zip(slots, tiles_wanted(slots, 0.0), strict=True)):
        if seen:
            add(f"ground.{k}", Label.GROUND, "stubble", ground_faces, ground(a, b))
    crop_seen = tiles_wanted(crop_slots, CROP_HEIGHT_M)
    for k, ((a, b), seen) in enumerate(zip(crop_slots, crop_seen, strict=True)):
        if seen:
            add(f"crop.{k}", Label.CROP, "crop", crop_faces_, crop(a, b))

    # Draw order: field, cart parts, grain, combine parts, auger, tractor parts, particles.
    vehicle_parts = store.get(("vehicles",), partial(_vehicle_parts, world, base_dir))
    last_of = {frame: part for frame, part in vehicle_parts}
    for frame, part in vehicle_parts:
        rigid, arrays, box = store.get(("placed", part.name), partial(_placed, world, frame, part))
        if wanted(box):
            add(part.name, part.label, part.material, part.faces, rigid, arrays)
        if part is last_of.get(frame):
            extra = {"cart": _add_grain, "combine": _add_auger}.get(frame)
            if extra is not None:
                extra(world, store, wanted, add)
    _add_particles(world, store, wanted, add)
    return scene


def _placed(world: WorldState, frame: str, part: LocalPart) -> tuple[_Rigid, Arrays, np.ndarray]:
    """A vehicle part's updater, its arrays in ``world`` and its culling box."""
    rigid = _Rigid(frame, part.vertices, part.normals)
    arrays = rigid(world)
    return rigid, arrays, _box_of(arrays[0], VIEW_MARGIN_M)


def _grain_box(world: WorldState) -> np.ndarray:
    cart = world.cart
    top = max(cart.depth_m, float(np.nanmax(world.grain.z, initial=0.0)))
    corners = _box_corners(
        (-0.5 * cart.length_m, -0.5 * cart.width_m, 0.0),
        (0.5 * cart.length_m, 0.5 * cart.width_m, top),
    )
    return _box_of(transform_points(world.T_world_cart, corners), VIEW_MARGIN_M)


def _add_grain(world: WorldState, store: _WorldParts, wanted: Any, add: Any) -> None:
    if wanted(store.get(("box", "grain"), partial(_grain_box, world))):
        nx, ny = world.grain.shape
        add("grain", Label.GRAIN, "grain", vehicles.grid_faces(nx, ny), _Grain())


def _auger_box(world: WorldState) -> np.ndarray:
    """The box of the world-frame auger: the corners its faces use (shading only splits
    vertices, it never moves them)."""
    meshes = vehicles.auger_meshes(
        world.auger_pivot_world_m, world.boot_world_m, world.combine.auger_tube_radius_m
    )
    corners = np.concatenate([m.vertices[np.unique(m.faces)] for m in meshes])
    return _box_of(corners, VIEW_MARGIN_M)


def _made_auger(world: WorldState) -> tuple[_Auger, Arrays, np.ndarray]:
    auger = _Auger()
    arrays = auger(world)
    assert auger.faces is not None  # set by every call
    return auger, arrays, auger.faces


def _add_auger(world: WorldState, store: _WorldParts, wanted: Any, add: Any) -> None:
    if wanted(store.get(("box", "auger"), partial(_auger_box, world))):
        auger, arrays, faces = store.get(("auger",), partial(_made_auger, world))
        add("auger", Label.AUGER, "auger_paint", faces, auger, arrays)


def _stream_box(world: WorldState) -> np.ndarray:
    """World box of every stream the boot can pour: Eq. 3.2 from the boot down to the
    ground, widened by the stream radius and the particle size. On terrain the path is
    followed down to the cart frame's ground (z = −floor_height_m, where the stream ends
    beside the cart) and on until it lies below the terrain (:func:`_below_terrain_s`)."""
    boot = particles.boot_cart_m(world)
    vz = float(np.asarray(world.exit_velocity_cart_mps, dtype=np.float64)[2])
    T = np.asarray(world.T_world_cart, dtype=np.float64)
    g = GRAVITY_MPS2
    if world.terrain is None:
        drop = max(0.0, float(world.boot_world_m[2]))  # to the ground, world z = 0
    else:
        drop = max(0.0, float(boot[2]) + world.cart.floor_height_m)
    t_ground = (vz + math.sqrt(vz * vz + 2.0 * g * drop)) / g if drop > 0.0 else 0.0
    if world.terrain is not None:
        t_ground = _below_terrain_s(world, world.terrain, t_ground)
    path = particles.trajectory_cart_m(world, np.linspace(0.0, t_ground, 33))
    pad = particles.STREAM_RADIUS_M + particles.STREAM_PARTICLE_SIZE_M
    return _box_of(transform_points(T, np.vstack([path, boot])), pad + VIEW_MARGIN_M)


def _below_terrain_s(world: WorldState, terrain: Terrain, t_s: float) -> float:
    """A time, no earlier than ``t_s``, at which the stream's path (Eq. 3.2 in the cart
    frame, mapped into the world) lies below every height the terrain can take within the
    (x, y) box of the path so far (:func:`terrain_range_m`): each step aims
    :data:`_FALL_SLACK_M` below that bound, where the world height of the path, a
    parabola in t, reaches it."""
    T = np.asarray(world.T_world_cart, dtype=np.float64)
    up = T[2, :3]
    boot = particles.boot_cart_m(world)
    v = np.asarray(world.exit_velocity_cart_mps, dtype=np.float64)
    z0, rate, fall = float(up @ boot + T[2, 3]), float(up @ v), 0.5 * GRAVITY_MPS2 * float(up[2])
    if fall <= 0.0:
        raise ValueError(
            f"the cart's z axis points {up.tolist()} in the world: a cart on its side or "
            "upside down has no ground below its stream"
        )
    t = max(t_s, 0.0)
    for _ in range(_FALL_STEPS):
        path = transform_points(T, particles.trajectory_cart_m(world, np.linspace(0.0, t, 33)))
        lowest, _ = terrain_range_m(terrain, path[:, :2].min(axis=0), path[:, :2].max(axis=0))
        if path[-1, 2] <= lowest:
            return t
        # The later root of z0 + rate·t − fall·t² = lowest − slack (the path is above it now).
        depth = z0 - (lowest - _FALL_SLACK_M)
        t = (rate + math.sqrt(max(rate * rate + 4.0 * fall * depth, 0.0))) / (2.0 * fall)
    raise RuntimeError(
        f"the stream box found no time at which the stream lies below the terrain in "
        f"{_FALL_STEPS} steps"
    )


def _dust_box(world: WorldState) -> np.ndarray:
    """World box of the dust cloud wherever the stream lands in or next to the cart. It
    holds the impact point and the cart-frame box down to the cart's ground (where
    :func:`particles.surface_height_m` lands a stream beside the cart), both placed by
    ``T_world_cart``, so it stays conservative on terrain, where the cart tilts."""
    cart = world.cart
    r = world.dust.cloud_radius_m
    corners = _box_corners(
        (-0.5 * cart.length_m - r, -0.5 * cart.width_m - r, -cart.floor_height_m),
        (0.5 * cart.length_m + r, 0.5 * cart.width_m + r, cart.depth_m + r),
    )
    points = np.vstack(
        [transform_points(world.T_world_cart, corners), particles.impact_point_world(world)[None]]
    )
    return _box_of(points, r + VIEW_MARGIN_M)


def _add_particles(world: WorldState, store: _WorldParts, wanted: Any, add: Any) -> None:
    capacity = particles.STREAM_PARTICLES_AT_MAX_FLOW
    if wanted(store.get(("box", "grain_stream"), partial(_stream_box, world))):
        faces = particles.octahedra_faces(capacity)
        add("grain_stream", Label.GRAIN_STREAM, "grain", faces, _Stream(capacity))
    capacity = particles.dust_capacity(world)
    if capacity > 0 and wanted(store.get(("box", "dust"), partial(_dust_box, world))):
        add("dust", Label.DUST, "dust", particles.octahedra_faces(capacity), _Dust(capacity))
    capacity = particles.plume_capacity(world)
    box = store.get(("box", "plume"), partial(particles.plume_box, world))
    if capacity > 0 and box is not None and wanted(box):
        add("plume", Label.DUST, "dust", particles.octahedra_faces(capacity), _Plume(capacity))


def update_scene(scene: SceneGeometry, world: WorldState) -> None:
    """Move ``scene`` (from :func:`build_scene`) to ``world``, a time of the same scenario,
    in place: every part's vertices and normals are recomputed into the existing arrays;
    a part whose arrays changed gets ``version += 1``, the others keep theirs. Vertex and
    face counts never change (unused particles collapse onto the boot).

    Raises TypeError for a scene not made by :func:`build_scene` and ValueError when
    ``world`` has other vehicle, dust, seed or terrain settings, or another grain grid
    shape (rebuild the scene then).
    """
    if not isinstance(scene, MeshScene):
        raise TypeError(
            f"update_scene needs a scene made by build_scene, got {type(scene).__name__}"
        )
    if _specs(world) != scene.specs:
        raise ValueError(
            "update_scene: world has other cart/combine/tractor/dust/seed/terrain settings "
            "than the scene was built for; build a new scene with build_scene"
        )
    if world.grain.shape != scene.grain_shape:
        raise ValueError(
            f"update_scene: grain heightmap shape {world.grain.shape} differs from the "
            f"scene's {scene.grain_shape}; build a new scene with build_scene"
        )
    for part in scene.parts:
        updater = scene.updaters.get(part.name)
        if updater is None:
            continue
        vertices, normals = updater(world)
        vertices = np.asarray(vertices, dtype=np.float32)
        normals = np.asarray(normals, dtype=np.float32)
        if vertices.shape != part.vertices.shape:
            raise RuntimeError(
                f"mesh {part.name!r}: vertex count changed from {len(part.vertices)} to "
                f"{len(vertices)} on update"
            )
        if np.array_equal(vertices, part.vertices) and np.array_equal(normals, part.normals):
            continue
        part.vertices[...] = vertices
        part.normals[...] = normals
        part.version += 1
