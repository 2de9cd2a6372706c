"""The LiDAR benchmark pipeline of seed section 3.1.4: point cloud → ground-truth heightmap.

Steps, as in the seed:

1. **Ground calibration** (:func:`calibrate_ground`, Eq. 3.10). A scan of flat ground from
   the benchmark placement; Open3D's RANSAC (``segment_plane``) finds the ground plane, a
   least-squares fit over its inliers refines it, and ``R_LW`` is the minimal rotation
   (Rodrigues) taking the plane normal, oriented toward the sensor, onto +z. With the
   sensor's height above the plane this is the pose ``T_ground_sensor``.
2. **Crop** (:func:`extract_heightmap`) to the cart interior prism in the cart frame and
   the ring of cells over its walls (step 3): |x| <= L/2 + one cell, |y| <= W/2 + one
   cell, z in [:data:`CROP_BELOW_FLOOR_M` below the lowest floor point,
   :data:`CROP_ABOVE_RIM_M` above the rim] — below the floor is nothing but noise; above
   it, a heaped load (grain may stand above the rim) and the tarp bows, which step 3 drops.
3. **Binning** (Eq. 3.11) on :func:`edged_grid`: the square-ish cells of
   :func:`interior_grid` tiling the interior, plus one ring of cells of the same size just
   outside it, over the walls. *Boundary cells* (the seed's boundary grids: the ring,
   which holds the wall and whose value is the edge) take the mean of the highest
   ``boundary_top_share`` (5 %) of their points, so the wall's face below the edge does
   not pull them down. *Interior cells* — every cell of the interior grid, those next to
   the walls too — take the mean of their lowest z cluster: a cell's sorted z values are
   split at the first gap wider than ``cluster_gap_m``, and only the points below it
   count — tarps, bows and brackets above the surface drop out. An interior cell that saw
   only a bow (its lowest cluster more than ``cluster_gap_m`` above every measured
   interior cell within :data:`NEIGHBOUR_RADIUS_CELLS`) counts as a hole (not in the seed).
4. **Hole filling**: empty interior cells (occluded by bows and brackets, or never hit)
   are interpolated linearly (``scipy.interpolate.griddata`` "linear" on the measured
   interior cell centres — the seed's bi-linear interpolation on an irregular set of
   known cells) and, outside the measured cells' convex hull, take the nearest measured
   interior cell. The ring takes no part: its rim values would pull the grain up, and
   its unmeasured cells stay empty.

Frames: ``points_sensor`` are in the LiDAR frame (:mod:`sensors.lidar`: x forward, y
left, z up), ``T_cart_sensor`` maps them into the cart frame (z = 0 at the lowest floor
point, :class:`scenes.specs.CartSpec`). The output :class:`scenes.heightmap.Heightmap` is
in the cart frame; ``.to_ipm_grid(L, W)`` puts it on the 32 × 18 IPM grid.

Two heightmaps come out (:class:`HeightmapExtraction`): ``heightmap``, the interior grain
heightmap a grain fill model's is compared with (what :func:`benchmark_heightmap`
returns), and ``edged``, the interior plus the ring — the seed's Fig. 3.8e picture, whose
ring reads the rim. The ring is one cell wide, starting at the walls' inner faces: with
cells wider than the wall (5 cm against the 8.5 cm default) it holds the whole wall top
and a strip outside it, below the rim; with narrower cells, only wall top. Either way
its highest points are the rim, and the grid stays regular. ``boundary_top_share=None``
turns the edge rule off: ring cells take their lowest cluster too (the wall's face with
its top, for a wall seen from inside). Ring cells under a bow's end or the auger tube
can read those (the seed's rule keeps whatever is highest).

Measured (``tests/ipm_eval/test_lidar_benchmark.py`` and the same calls in a script;
default scenario's OS0-64 "benchmark" LiDAR, 3 cm range noise, four tarp bows, 8.5 cm
cells, the seed's rule, range-noise seeds 0 / 1; MAE of ``heightmap`` against the true
heightmap, 100 % filled; the interior heightmap is the same with
``boundary_top_share=None``):

- Parker 1348 level at 0.9 m: 1.06 / 1.02 cm (0.52 cm on the IPM grid). The interior
  cells next to the walls: 2.9-3.6 cm (the far wall's face, scattered into them by the
  range noise, is one cluster with the grain); the rest: 0.9 cm.
- The default unload at 120 s: 2.25 / 2.28 cm.
- At 300 s, heaped 0.6 m above the rim: 4.8 cm (the pile and the auger hide half the
  cells from the one LiDAR).
- The empty cart, against its floor: 1.5 cm.

Before filling the OS0-64 measures 79 %, 69 %, 51 % and 80 % of the interior cells. The
ring reads the rim within 2-6 cm (medians per wall: the OS0-64's 1.4° rings strike the
far wall ~8 cm apart in height and 5 % of the far ring's points lie on the wall top, so
its top 5 % is mostly the face's highest points); 95 % of its cells are measured (87 %
on the near side, under the mount).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from scenes.heightmap import Heightmap

if TYPE_CHECKING:
    from render.geometry import SceneGeometry
    from render.raycast import Raycaster
    from scenes.specs import CartSpec
    from scenes.world import LidarMountSpec, WorldState
    from sensors.lidar import Method

# -- tolerances and constants (one place) --------------------------------------------------

#: RANSAC inlier distance of the ground fit, m: 3 σ of the OS0's 1.5 cm base range noise
#: (sensors.lidar._OS0) — chosen; a grass or stubble field needs more.
GROUND_DISTANCE_THRESHOLD_M = 0.05
#: RANSAC iterations (Open3D's default is 100; 1000 is cheap for one calibration scan).
GROUND_RANSAC_ITERATIONS = 1000
#: Points drawn per RANSAC hypothesis: three define a plane.
GROUND_RANSAC_N = 3
#: Least-squares refinements of the RANSAC inlier set, at most (it settles in 2-3).
REFINE_ITERATIONS = 10
#: A plane needs at least this share of the points as inliers to count as found.
GROUND_MIN_INLIER_SHARE = 0.2

#: Crop below the lowest floor point, m (chosen: a few σ of range noise below the floor).
CROP_BELOW_FLOOR_M = 0.2
#: Crop above the rim, m (chosen: heaped loads and the tarp bows, 0.45 m, stay inside and
#: are sorted out by the cluster rule; the LiDAR itself, 1.12 m above the rim, is above).
CROP_ABOVE_RIM_M = 1.5

#: The fill model's cell, m (seed: 8.5 cm).
DEFAULT_CELL_M = 0.085
#: Seed section 3.1.4: boundary cells average their highest 5 % of points.
BOUNDARY_TOP_SHARE = 0.05
#: Gap in a cell's sorted z values that separates the surface from what is above it, m.
#: Chosen 0.15 m: wider than the spread of the surface's own points in a cell — 5 σ of the
#: 3 cm range noise, plus the rise of a 23° repose slope over a 12 cm cell diagonal
#: (5 cm) — and narrower than the clearance of a tarp bow (5 cm tube, 0.45 m rise) or a
#: bracket over the grain in all but a cart heaped to its bows.
CLUSTER_GAP_M = 0.15
#: A cell whose lowest cluster stands more than ``cluster_gap_m`` above every measured
#: interior cell within this many cells of it saw only a bow or bracket (the grain below
#: was hidden), and is refilled. Not in the seed (chosen): 2 cells reach past a bow's
#: shadow on the OS0-64 benchmark placement, and a 23° repose slope rises 10 cm over them.
NEIGHBOUR_RADIUS_CELLS = 2


# -- ground calibration ---------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GroundCalibration:
    """The LiDAR pose over flat ground (seed Eq. 3.10).

    Attributes
    ----------
    normal_sensor:
        (3,) float64 unit normal of the ground plane, LiDAR frame, pointing toward the
        sensor (up).
    offset_m:
        Plane offset d of n·p + d = 0 in the LiDAR frame, m; equals ``height_m``.
    R_ground_sensor:
        (3, 3) float64 rotation ``R_LW`` with ``R_LW @ normal_sensor = [0, 0, 1]``: the
        smallest rotation doing so (Rodrigues about normal × z), so yaw is left as mounted.
    height_m:
        Sensor height above the plane, m (> 0).
    T_ground_sensor:
        (4, 4) float64 pose LiDAR frame → ground frame (rotation ``R_LW``, origin on the
        plane below the sensor, z up, ground at z = 0).
    inliers:
        (n,) bool, True for the points RANSAC took as ground.
    """

    normal_sensor: np.ndarray
    offset_m: float
    R_ground_sensor: np.ndarray
    height_m: float
    T_ground_sensor: np.ndarray
    inliers: np.ndarray


def rotation_onto_z(normal: np.ndarray) -> np.ndarray:
    """(3, 3) float64 minimal rotation R with R @ n̂ = [0, 0, 1] (Rodrigues), for a (3,)
    nonzero ``normal`` (any length). A normal along −z turns by π about x."""
    n = np.asarray(normal, dtype=np.float64).reshape(-1)
    norm = float(np.linalg.norm(n)) if n.shape == (3,) else 0.0
    if not (math.isfinite(norm) and norm > 0.0):
        raise ValueError(f"normal must be a finite nonzero (3,) vector, got {normal!r}")
    n = n / norm
    c = float(n[2])
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.array([n[1], -n[0], 0.0])  # n × z
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _lsq_plane(q: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane (unit normal n, offset d: n·x + d = 0) of (m, 3) points."""
    centre = q.mean(axis=0)
    _, s, vt = np.linalg.svd(q - centre, full_matrices=False)
    if s[1] <= 1e-9 * max(s[0], 1e-300):
        raise ValueError("points_sensor: no ground plane found: the inliers are collinear")
    n = vt[2] / np.linalg.norm(vt[2])
    return n, -float(n @ centre)


def calibrate_ground(
    points_sensor: np.ndarray,
    *,
    distance_threshold_m: float = GROUND_DISTANCE_THRESHOLD_M,
    ransac_n: int = GROUND_RANSAC_N,
    num_iterations: int = GROUND_RANSAC_ITERATIONS,
    seed: int = 0,
) -> GroundCalibration:
    """Calibrate the LiDAR's tilt and height from a scan of flat ground (Eq. 3.10).

    Parameters
    ----------
    points_sensor:
        (n, 3) float points in the LiDAR frame, m; rows with a NaN are dropped. The ground
        must be the dominant plane (at least :data:`GROUND_MIN_INLIER_SHARE` of them).
    distance_threshold_m, ransac_n, num_iterations:
        Open3D ``segment_plane`` arguments.
    seed:
        Seeds Open3D's RANSAC. Open3D draws from one process-wide generator
        (``open3d.utility.random.seed``); it is reseeded with ``seed`` on every call, so
        the same points give the same calibration.

    The RANSAC plane is refined by a least-squares (SVD) fit over its inliers.
    """
    import open3d as o3d

    p = np.asarray(points_sensor, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points_sensor must be an (n, 3) array, got shape {p.shape}")
    finite = np.all(np.isfinite(p), axis=1)
    p = p[finite]
    if len(p) < max(3, ransac_n):
        raise ValueError(
            f"points_sensor must hold at least {max(3, ransac_n)} finite points to fit a "
            f"plane, got {len(p)}"
        )
    o3d.utility.random.seed(int(seed))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    _, found = cloud.segment_plane(float(distance_threshold_m), int(ransac_n), int(num_iterations))
    idx = np.asarray(found, dtype=np.int64)
    if len(idx) < max(3, GROUND_MIN_INLIER_SHARE * len(p)):
        raise ValueError(
            f"points_sensor: no ground plane found: {len(idx)} of {len(p)} points within "
            f"distance_threshold_m={distance_threshold_m} of the best RANSAC plane, need at "
            f"least {GROUND_MIN_INLIER_SHARE:.0%}"
        )
    # Refine: least-squares plane of the inliers, then the inliers of that plane, until
    # the set stops changing. Open3D's RANSAC runs its iterations on several threads, so
    # its pick can differ between runs; the refined set does not.
    chosen = np.zeros(len(p), dtype=bool)
    chosen[idx] = True
    for _ in range(REFINE_ITERATIONS):
        n, d = _lsq_plane(p[chosen])
        again = np.abs(p @ n + d) <= distance_threshold_m
        if np.array_equal(again, chosen) or again.sum() < 3:
            break
        chosen = again
    idx = np.flatnonzero(chosen)
    if d < 0.0:  # orient toward the sensor (the origin): n·0 + d > 0
        n, d = -n, -d
    R = rotation_onto_z(n)
    T = np.eye(4)
    T[:3, :3] = R
    T[2, 3] = d
    inliers = np.zeros(len(finite), dtype=bool)
    inliers[np.flatnonzero(finite)[idx]] = True
    return GroundCalibration(n, d, R, d, T, inliers)


# -- heightmap extraction -------------------------------------------------------------------


class HeightmapExtraction(NamedTuple):
    """What :func:`extract_heightmap` returns.

    Attributes
    ----------
    heightmap:
        The filled grain heightmap on :func:`interior_grid`, cart frame, m (valid
        everywhere once any interior cell is measured; NaN/invalid before that).
    coverage:
        Share in [0, 1] of the interior cells with a measurement before filling.
    measured:
        (nx, ny) bool on ``heightmap``'s grid, True for interior cells with a measurement.
    boundary:
        (nx + 2, ny + 2) bool on ``edged``'s grid, True for the boundary ring (the cells
        over the walls), False for the interior cells.
    edged:
        The seed's Fig. 3.8e picture on :func:`edged_grid`, cart frame, m: the interior
        cells of ``heightmap`` plus the boundary ring, whose cells hold the edge (the rim)
        and are NaN/invalid where nothing was measured (the ring is not filled).
    """

    heightmap: Heightmap
    coverage: float
    measured: np.ndarray
    boundary: np.ndarray
    edged: Heightmap


def interior_grid(cart: CartSpec, cell_m: float) -> Heightmap:
    """An empty grid tiling the cart interior with round(L/cell) × round(W/cell) cells
    (each within half a cell of ``cell_m``, m)."""
    if not (math.isfinite(cell_m) and cell_m > 0.0):
        raise ValueError(f"cell_m must be a positive length in m, got {cell_m!r}")
    shape = (max(1, round(cart.length_m / cell_m)), max(1, round(cart.width_m / cell_m)))
    return Heightmap.covering(cart.length_m, cart.width_m, shape)


def edged_grid(cart: CartSpec, cell_m: float) -> Heightmap:
    """An empty (nx + 2, ny + 2) grid: :func:`interior_grid` (cells [1:-1, 1:-1]) plus one
    ring of cells of the same size just outside the interior, over the walls (the
    seed's boundary grids). The ring starts at the walls' inner faces, so it lies on the
    wall tops whatever ``cell_m``: a cell at least as wide as the wall
    (``cart.wall_thickness_m``, 5 cm, against the default 8.5 cm cell) holds all of the
    wall top and a strip outside it, below the rim; a narrower one holds only wall top."""
    grid = interior_grid(cart, cell_m)
    nx, ny = grid.shape
    (ox, oy), (cx, cy) = grid.origin_xy_m, grid.cell_xy_m
    shape = (nx + 2, ny + 2)
    return Heightmap(
        (ox - cx, oy - cy), (cx, cy), np.full(shape, np.nan, np.float32), np.zeros(shape, bool)
    )


def extract_heightmap(
    points_sensor: np.ndarray,
    T_cart_sensor: np.ndarray,
    cart: CartSpec,
    cell_m: float = DEFAULT_CELL_M,
    boundary_top_share: float | None = BOUNDARY_TOP_SHARE,
    cluster_gap_m: float = CLUSTER_GAP_M,
    neighbour_radius_cells: int = NEIGHBOUR_RADIUS_CELLS,
) -> HeightmapExtraction:
    """The ground-truth heightmap of a cart from one point cloud (module docstring, 2-4).

    Parameters
    ----------
    points_sensor:
        (n, 3) float points, LiDAR frame, m; rows with a NaN (no return) are dropped.
    T_cart_sensor:
        (4, 4) float pose LiDAR frame → cart frame.
    cart:
        The cart (interior length, width, rim height).
    cell_m:
        Cell size, m (the grids are :func:`interior_grid` and :func:`edged_grid`).
    boundary_top_share:
        Share in (0, 1] of a ring cell's highest points it averages; None: ring cells
        take their lowest cluster like interior ones (no edge rule).
    cluster_gap_m:
        A gap (m, > 0) in a cell's sorted z values that ends its lowest cluster.
    neighbour_radius_cells:
        Window half-width (cells, >= 0; 0 disables) of the bow-only check.
    """
    p = np.asarray(points_sensor, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points_sensor must be an (n, 3) array, got shape {p.shape}")
    T = np.asarray(T_cart_sensor, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"T_cart_sensor must be a finite (4, 4) pose, got shape {T.shape}")
    if boundary_top_share is not None and not 0.0 < boundary_top_share <= 1.0:
        raise ValueError(
            f"boundary_top_share must be in (0, 1] or None, got {boundary_top_share!r}"
        )
    if not (math.isfinite(cluster_gap_m) and cluster_gap_m > 0.0):
        raise ValueError(f"cluster_gap_m must be a positive length in m, got {cluster_gap_m!r}")
    if int(neighbour_radius_cells) != neighbour_radius_cells or neighbour_radius_cells < 0:
        raise ValueError(
            f"neighbour_radius_cells must be a whole number >= 0, got {neighbour_radius_cells!r}"
        )
    grid = interior_grid(cart, cell_m)
    edged = edged_grid(cart, cell_m)
    mx, my = edged.shape
    (cx, cy), (L, W) = edged.cell_xy_m, (cart.length_m, cart.width_m)

    p = p[np.all(np.isfinite(p), axis=1)]
    q = p @ T[:3, :3].T + T[:3, 3]
    # Crop to the interior and the ring over the walls (one cell beyond each inner face).
    keep = (np.abs(q[:, 0]) <= 0.5 * L + cx) & (np.abs(q[:, 1]) <= 0.5 * W + cy)
    keep &= (q[:, 2] >= -CROP_BELOW_FLOOR_M) & (q[:, 2] <= cart.rim_z_m + CROP_ABOVE_RIM_M)
    q = q[keep]
    ix = np.clip(np.floor((q[:, 0] + 0.5 * L + cx) / cx).astype(np.int64), 0, mx - 1)
    iy = np.clip(np.floor((q[:, 1] + 0.5 * W + cy) / cy).astype(np.int64), 0, my - 1)
    cell = ix * my + iy
    z = q[:, 2]

    boundary = np.ones((mx, my), dtype=bool)
    boundary[1:-1, 1:-1] = False
    z_flat = np.full(mx * my, np.nan)
    if len(z):
        order = np.lexsort((z, cell))
        cell, z = cell[order], z[order]
        counts = np.bincount(cell, minlength=mx * my)
        start = np.concatenate(([0], np.cumsum(counts)[:-1]))
        rank = np.arange(len(z)) - start[cell]  # 0 = lowest in its cell
        # Lowest cluster: no gap wider than cluster_gap_m below the point in its cell.
        gap = np.zeros(len(z), dtype=bool)
        gap[1:] = (cell[1:] == cell[:-1]) & (np.diff(z) > cluster_gap_m)
        gaps_below = np.cumsum(gap)
        gaps_below -= gaps_below[start[cell]]
        use = gaps_below == 0
        if boundary_top_share is not None:
            k = np.ceil(boundary_top_share * counts - 1e-9).astype(np.int64)
            top = rank >= counts[cell] - np.maximum(k[cell], 1)
            use = np.where(boundary.reshape(-1)[cell], top, use)
        n_use = np.bincount(cell[use], minlength=mx * my)
        s_use = np.bincount(cell[use], weights=z[use], minlength=mx * my)
        has = n_use > 0
        z_flat[has] = s_use[has] / n_use[has]
    z_edged = z_flat.reshape(mx, my)
    z_cell = z_edged[1:-1, 1:-1].copy()
    if neighbour_radius_cells > 0:
        from scipy.ndimage import minimum_filter

        low = np.where(np.isfinite(z_cell), z_cell, np.inf)
        ref = minimum_filter(low, size=2 * int(neighbour_radius_cells) + 1, mode="nearest")
        with np.errstate(invalid="ignore"):
            hidden = np.isfinite(ref) & (z_cell > ref + cluster_gap_m)
        z_cell[hidden] = np.nan
    measured = np.isfinite(z_cell)
    filled = _fill_holes(z_cell, measured, grid)  # interior cells only: the rim stays out
    heightmap = Heightmap(grid.origin_xy_m, grid.cell_xy_m, filled, np.isfinite(filled))
    z_edged[1:-1, 1:-1] = filled
    edged = Heightmap(edged.origin_xy_m, edged.cell_xy_m, z_edged, np.isfinite(z_edged))
    return HeightmapExtraction(heightmap, float(measured.mean()), measured, boundary, edged)


def _fill_holes(z: np.ndarray, measured: np.ndarray, grid: Heightmap) -> np.ndarray:
    """(nx, ny) float64 ``z`` with unmeasured cells interpolated linearly over the measured
    cell centres, nearest measured cell outside their convex hull (all NaN if none)."""
    if measured.all() or not measured.any():
        return z.copy()
    from scipy.interpolate import griddata
    from scipy.spatial import QhullError

    x, y = grid.cell_centres()
    X, Y = np.meshgrid(x, y, indexing="ij")
    known = np.column_stack([X[measured], Y[measured]])
    holes = np.column_stack([X[~measured], Y[~measured]])
    values = z[measured]
    try:
        lin: np.ndarray = griddata(known, values, holes, method="linear")
    except (QhullError, ValueError):  # fewer than 3 cells, or all on one line
        lin = np.full(len(holes), np.nan)
    outside = ~np.isfinite(lin)
    if outside.any():
        lin[outside] = griddata(known, values, holes[outside], method="nearest")
    out = z.copy()
    out[~measured] = lin
    return out


# -- on the renderer ------------------------------------------------------------------------


def benchmark_heightmap(
    world: WorldState,
    lidar_mount: LidarMountSpec,
    cart: CartSpec | None = None,
    rng: np.random.Generator | None = None,
    cell_m: float = DEFAULT_CELL_M,
    method: Method = "raycast",
    *,
    scene: SceneGeometry | None = None,
    raycaster: Raycaster | None = None,
    boundary_top_share: float | None = BOUNDARY_TOP_SHARE,
    cluster_gap_m: float = CLUSTER_GAP_M,
) -> tuple[Heightmap, float]:
    """Scan ``world`` with the scenario's benchmark LiDAR and extract its heightmap.

    The LiDAR is :meth:`sensors.lidar.Lidar.from_mount_spec` of ``lidar_mount`` (its
    ``range_noise_m`` sets the noise), its pose in the cart frame taken from the world
    (``T_world_cart⁻¹ · T_world_lidar``), as a calibrated rig would know it.

    Parameters
    ----------
    world:
        The world to scan.
    lidar_mount:
        A scenario ``lidars:`` entry.
    cart:
        The cart whose interior is cropped; default ``world.cart``.
    rng:
        Draws range noise and dropout (None: a clean scan).
    cell_m, boundary_top_share, cluster_gap_m:
        As :func:`extract_heightmap`.
    method, scene, raycaster:
        As :meth:`sensors.lidar.Lidar.scan`.

    Returns
    -------
    (heightmap, coverage): the filled interior grain heightmap (``extract_heightmap(...)
    .heightmap``, cart frame, m) and the share of interior cells measured before filling.
    The boundary rule reaches only the ring of the edged heightmap, which is not returned
    here (call :func:`extract_heightmap` for it).
    """
    from sensors.lidar import Lidar

    cart = world.cart if cart is None else cart
    lidar = Lidar.from_mount_spec(lidar_mount)
    cloud = lidar.scan(world, method, rng=rng, ideal=rng is None, scene=scene, raycaster=raycaster)
    T_cart_sensor = np.linalg.inv(world.T_world_cart) @ lidar.pose(world)
    out = extract_heightmap(
        cloud.xyz[cloud.valid],
        T_cart_sensor,
        cart,
        cell_m,
        boundary_top_share=boundary_top_share,
        cluster_gap_m=cluster_gap_m,
    )
    return out.heightmap, out.coverage
