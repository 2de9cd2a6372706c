"""What a camera placement sees of the cart, from the renderer's ground truth, and how a
placement is scored (the measures of ``grainsim placement``).

Per frame (one fill state under one condition, seen by the left camera of the rig):

- **Cell visibility.** The true grain surface point of each IPM cell (32 × 18, the cell
  centre at the height of the surface the renderer draws there: the grain heightmap
  interpolated bilinearly between its cell centres, as the Eq. 3.18 mesh is, and never
  below the floor) is *visible* when it projects into the image, the rendered depth at its
  pixel matches the point's depth within :func:`depth_tolerance_m`, and the pixel is
  labelled grain or cart (the bare floor is drawn as the cart) and itself shows a surface
  point inside the cart's inner walls. Anything in front of the point — the near wall,
  the auger, the grain stream, dust — makes the depth shorter, the label different or the
  pixel's point fall outside the interior, so the cell counts as hidden.
- **Rims.** Each long rim (near: −y, nearest the combine; far: +y) is sampled at
  :data:`RIM_SAMPLES` points along the middle of its top face; the share of them visible
  (label cart, depth matching) is the rim's seen share, and a rim counts as visible when
  that share reaches :data:`RIM_VISIBLE_SHARE`.
- **Auger occlusion.** The share of the cart opening's pixels (rays crossing the rim
  rectangle, :meth:`ipm_eval.perception.stereo_ipm.StereoIPM.opening_mask`) labelled auger.

Per placement (over its frames), :func:`placement_score` combines them; the formula and
the reasons for it are in its docstring.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from render.geometry import Label
from render.vehicles import MIN_WALL_M, RIM_LIP_OUT_M
from scenes.heightmap import IPM_GRID_SHAPE, Heightmap
from scenes.specs import CartSpec
from scenes.world import WorldState
from sensors.camera import PinholeCamera

# -- constants (one place) ------------------------------------------------------------------

#: Depth match of a visible point: absolute part, m (chosen: above the float32 depth
#: buffer's error and the cm gap between the mesh's triangles and the bilinear surface).
DEPTH_TOL_ABS_M = 0.05
#: Depth match of a visible point: part proportional to the depth (chosen: the point is
#: looked up at its nearest pixel, up to 0.7 px off; on a surface seen at a grazing angle
#: θ that shifts the depth by ≈ 0.7·Z/(f·tan θ): 3 % of Z at f = 150 px (640 px wide,
#: 130° field of view) down to θ ≈ 9°; flatter views count as unseen, as SGBM cannot match
#: them either; next to a wall, where such a pixel may land on the wall, up to θ ≈ 12°).
DEPTH_TOL_REL = 0.03
#: Points sampled along each long rim (chosen: one per IPM cell along the cart).
RIM_SAMPLES = IPM_GRID_SHAPE[0]
#: A rim is visible when at least this share of its samples is seen (chosen: enough of the
#: edge to fit a line to it for cart tracking, seed section 3.3.4).
RIM_VISIBLE_SHARE = 0.5
#: A cell's pixel must see a surface point at least this far inside the inner walls, m
#: (chosen: above float32 depth noise, so the inner wall faces count as walls).
INTERIOR_INSET_M = 0.005
#: Grain thinner than this over the floor shows the floor (render.meshes.EMPTY_GRAIN_M).
EMPTY_GRAIN_M = 0.001
#: Labels a visible surface point may carry: grain, or the cart where the floor is bare.
SURFACE_LABELS = (Label.GRAIN, Label.CART)
#: MAE at which the accuracy factor of the score halves, m (the IPM's 5 cm output step,
#: seed section 5.2.1: an error of one step is as bad as seeing half the cells).
MAE_SCALE_M = 0.05
#: Score factor when no frame shows both rims (chosen: rims are what cart tracking and edge
#: detection lock on to, seed 3.3.4; the tracking IPM's frames that lost the cart already
#: cost their share through the not_ready rate, and one rim may still be enough for it, so
#: seeing one rim only halves the score instead of zeroing it; with the given_pose IPM this
#: factor is the only price of missing rims).
RIM_FLOOR = 0.5


def depth_tolerance_m(depth_m: np.ndarray) -> np.ndarray:
    """Depth match tolerance at ``depth_m`` (any shape float, m): DEPTH_TOL_ABS_M +
    DEPTH_TOL_REL · depth, m."""
    return DEPTH_TOL_ABS_M + DEPTH_TOL_REL * np.asarray(depth_m, dtype=np.float64)


def _bilinear(hm: Heightmap, z: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """``z`` ((nx, ny) float on ``hm``'s cell centres) interpolated bilinearly at cart-frame
    points ``x_m``, ``y_m`` (same-shape float, m), clamped to the outermost centres."""
    x, y = hm.cell_centres()

    def index(c: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if len(c) < 2:
            return np.zeros(q.shape, dtype=np.intp), np.zeros(q.shape)
        qc = np.clip(q, c[0], c[-1])
        i = np.clip(np.searchsorted(c, qc, side="right") - 1, 0, len(c) - 2)
        return i, (qc - c[i]) / (c[i + 1] - c[i])

    i, fx = index(x, np.asarray(x_m, dtype=np.float64))
    j, fy = index(y, np.asarray(y_m, dtype=np.float64))
    i1 = np.minimum(i + 1, len(x) - 1)
    j1 = np.minimum(j + 1, len(y) - 1)
    return (
        z[i, j] * (1 - fx) * (1 - fy)
        + z[i1, j] * fx * (1 - fy)
        + z[i, j1] * (1 - fx) * fy
        + z[i1, j1] * fx * fy
    )


def cell_surface_points_cart(world: WorldState) -> np.ndarray:
    """(32, 18, 3) float64 cart-frame true surface point of every IPM cell, m: the cell
    centre at the drawn surface height (grain heightmap interpolated bilinearly, the floor
    where the heightmap is invalid or the grain thinner than :data:`EMPTY_GRAIN_M`). Never
    NaN."""
    cart, hm = world.cart, world.grain
    nx, ny = IPM_GRID_SHAPE
    xc = (np.arange(nx) + 0.5) * cart.length_m / nx - 0.5 * cart.length_m
    yc = (np.arange(ny) + 0.5) * cart.width_m / ny - 0.5 * cart.width_m
    X, Y = np.meshgrid(xc, yc, indexing="ij")
    gx, gy = hm.cell_centres()
    GX, GY = np.meshgrid(gx, gy, indexing="ij")
    floor_grid = cart.floor_z(GX, GY)
    zg = np.maximum(np.where(hm.valid, np.asarray(hm.z, dtype=np.float64), floor_grid), floor_grid)
    floor = cart.floor_z(X, Y)
    z = np.maximum(_bilinear(hm, zg, X, Y), floor)
    z = np.where(z - floor < EMPTY_GRAIN_M, floor, z)
    return np.stack([X, Y, z], axis=-1)


def rim_points_cart(cart: CartSpec, side: int, n: int = RIM_SAMPLES) -> np.ndarray:
    """(n, 3) float64 cart-frame points along the middle of a long rim's top face, m:
    ``side`` −1 for the near rim (y < 0, nearest the combine), +1 for the far rim. The top
    face runs from the inner wall face out over the wall and the rim lip
    (:mod:`render.vehicles`)."""
    if side not in (-1, 1):
        raise ValueError(f"side must be -1 (near rim) or +1 (far rim), got {side!r}")
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    wall = max(cart.wall_thickness_m, MIN_WALL_M)
    y = side * (0.5 * cart.width_m + 0.5 * (wall + RIM_LIP_OUT_M))
    x = (np.arange(n) + 0.5) * cart.length_m / n - 0.5 * cart.length_m
    return np.stack([x, np.full(n, y), np.full(n, cart.rim_z_m)], axis=1)


def visible_points(
    points_world: np.ndarray,
    camera: PinholeCamera,
    depth_m: np.ndarray,
    labels: np.ndarray,
    allowed: Sequence[int] = SURFACE_LABELS,
    region: tuple[np.ndarray, tuple[float, float, float, float]] | None = None,
) -> np.ndarray:
    """Which surface points the camera sees unoccluded.

    points_world: (n, 3) float, m. camera: the camera that rendered ``depth_m`` ((H, W)
    float, m along the optical axis, NaN = no hit) and ``labels`` ((H, W) uint8
    :class:`render.Label`). A point is seen when it lies in front of the camera, its
    nearest pixel is in the image, that pixel's label is one of ``allowed`` and its depth
    is within :func:`depth_tolerance_m` of the point's. ``region`` = (T_frame_world (4, 4)
    float, (x_lo, x_hi, y_lo, y_hi) m) additionally requires the pixel's own surface point
    (back-projected at its depth) to lie in that xy box of that frame: a surface of the
    same label just in front of the point — the outside of the near wall, seen by a camera
    beside the cart, in front of a bare-floor cell behind it — is not the point.
    Returns (n,) bool.
    """
    H, W = camera.height, camera.width
    depth = np.asarray(depth_m)
    lab = np.asarray(labels)
    if depth.shape != (H, W) or lab.shape != (H, W):
        raise ValueError(
            f"depth_m and labels must be {H} × {W} px (the camera), got {depth.shape} and "
            f"{lab.shape}"
        )
    uv, z = camera.project(np.asarray(points_world, dtype=np.float64).reshape(-1, 3))
    seen = np.zeros(len(z), dtype=bool)
    front = z > 0.0
    if not front.any():
        return seen
    u = np.rint(uv[front, 0])
    v = np.rint(uv[front, 1])
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    idx = np.flatnonzero(front)[inside]
    ui, vi = u[inside].astype(np.intp), v[inside].astype(np.intp)
    d = depth[vi, ui].astype(np.float64)
    zi = z[idx]
    with np.errstate(invalid="ignore"):
        match = np.abs(d - zi) <= depth_tolerance_m(zi)
    ok = match & np.isin(lab[vi, ui], np.asarray(list(allowed), dtype=lab.dtype))
    if region is not None and ok.any():
        T, (x_lo, x_hi, y_lo, y_hi) = np.asarray(region[0], dtype=np.float64), region[1]
        hit = camera.back_project(np.stack([ui, vi], axis=1).astype(np.float64), d)
        q = hit @ T[:3, :3].T + T[:3, 3]
        with np.errstate(invalid="ignore"):
            ok &= (q[:, 0] > x_lo) & (q[:, 0] < x_hi) & (q[:, 1] > y_lo) & (q[:, 1] < y_hi)
    seen[idx] = ok
    return seen


def auger_occlusion(labels: np.ndarray, opening: np.ndarray) -> float:
    """Share of the cart opening's pixels labelled auger.

    labels: (H, W) uint8 :class:`render.Label` ids. opening: (H, W) bool, the pixels whose
    ray crosses the rim rectangle. Returns a share in [0, 1]; NaN when no pixel of the
    opening is in the image (nothing to occlude).
    """
    lab = np.asarray(labels)
    mask = np.asarray(opening, dtype=bool)
    if lab.shape != mask.shape:
        raise ValueError(f"labels and opening must have one shape, got {lab.shape}, {mask.shape}")
    n = int(mask.sum())
    if n == 0:
        return math.nan
    return int(np.count_nonzero(lab[mask] == Label.AUGER)) / n


@dataclass(frozen=True, eq=False)
class Visibility:
    """What one frame's left camera sees of the cart.

    Attributes
    ----------
    cells:
        (32, 18) bool, True where the cell's true surface point is seen (IPM grid: i along
        the cart, j across, j = 0 at the near rim).
    rim_near, rim_far:
        Seen share of the near (−y) and far (+y) long rim's samples, in [0, 1].
    auger_occlusion:
        Share of the cart opening's pixels labelled auger, [0, 1]; NaN when no opening
        pixel is in view.
    """

    cells: np.ndarray
    rim_near: float
    rim_far: float
    auger_occlusion: float

    @property
    def both_rims(self) -> bool:
        """Both long rims visible (each seen share ≥ :data:`RIM_VISIBLE_SHARE`)."""
        return self.rim_near >= RIM_VISIBLE_SHARE and self.rim_far >= RIM_VISIBLE_SHARE


def measure_visibility(
    world: WorldState,
    camera: PinholeCamera,
    depth_m: np.ndarray,
    labels: np.ndarray,
    opening: np.ndarray,
) -> Visibility:
    """The :class:`Visibility` of ``world``'s cart from ``camera`` given its rendered
    ``depth_m`` ((H, W) float32, m, NaN = no hit) and ``labels`` ((H, W) uint8) and the cart
    opening mask ``opening`` ((H, W) bool)."""
    T = np.asarray(world.T_world_cart, dtype=np.float64)

    def to_world(p: np.ndarray) -> np.ndarray:
        return p.reshape(-1, 3) @ T[:3, :3].T + T[:3, 3]

    hx = 0.5 * world.cart.length_m - INTERIOR_INSET_M
    hy = 0.5 * world.cart.width_m - INTERIOR_INSET_M
    interior = (np.linalg.inv(T), (-hx, hx, -hy, hy))
    cells = visible_points(
        to_world(cell_surface_points_cart(world)), camera, depth_m, labels, region=interior
    )
    rims = [
        float(
            visible_points(
                to_world(rim_points_cart(world.cart, side)), camera, depth_m, labels, (Label.CART,)
            ).mean()
        )
        for side in (-1, 1)
    ]
    return Visibility(
        cells=cells.reshape(IPM_GRID_SHAPE),
        rim_near=rims[0],
        rim_far=rims[1],
        auger_occlusion=auger_occlusion(labels, opening),
    )


def coverage_halves(
    cells: np.ndarray, valid: np.ndarray | None = None
) -> tuple[float, float, float]:
    """(all, near, far) share of the valid cells seen; near = the −y half (j < 9), far =
    the +y half. cells: (32, 18) bool or float in [0, 1]; valid: (32, 18) bool (default
    all). A half without valid cells gives NaN."""
    c = np.asarray(cells, dtype=np.float64)
    ok = np.ones(c.shape, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    half = c.shape[1] // 2

    def share(sel: np.ndarray) -> float:
        return float(c[sel].mean()) if sel.any() else math.nan

    near = ok.copy()
    near[:, half:] = False
    far = ok.copy()
    far[:, :half] = False
    return share(ok), share(near), share(far)


def placement_score(
    coverage_near: float,
    coverage_far: float,
    both_rims_visible: float,
    not_ready_rate: float,
    ipm_mae_m: float | None,
) -> float:
    """Score of a placement, in [0, 1] (higher is better)::

        score = sqrt(c_near · c_far) · (1 − r_not_ready) · (RIM_FLOOR + (1 − RIM_FLOOR) · R)
                · 1 / (1 + MAE / MAE_SCALE_M)

    - ``sqrt(c_near · c_far)``, the geometric mean of the near- and far-half coverage:
      the fill controller needs the profile across the whole cart (the seed's case for
      the auger is lateral coverage), so a view of one half only scores 0 however much of
      that half it sees, and balanced views beat lopsided ones of the same total.
    - ``1 − r_not_ready``: a ``not_ready`` frame gives the controller nothing. With the
      tracking IPM a frame whose rim was not found (reason ``cart_lost``) is a
      ``not_ready`` frame, so the cart_lost rate enters here and nowhere else.
    - ``R``, the share of frames with both long rims visible: rims are what cart tracking
      and edge detection lock on to (seed 3.3.4); without them the score halves.
    - the accuracy factor: the reference IPM's MAE over its active frames; one 5 cm output
      step of error halves the score. No active frame (MAE None or NaN) gives 0.

    All inputs are shares in [0, 1] (NaN coverage counts as 0) and MAE in m.
    """
    cn = 0.0 if not math.isfinite(coverage_near) else coverage_near
    cf = 0.0 if not math.isfinite(coverage_far) else coverage_far
    if ipm_mae_m is None or not math.isfinite(ipm_mae_m):
        return 0.0
    accuracy = 1.0 / (1.0 + ipm_mae_m / MAE_SCALE_M)
    rims = RIM_FLOOR + (1.0 - RIM_FLOOR) * both_rims_visible
    return math.sqrt(cn * cf) * (1.0 - not_ready_rate) * rims * accuracy


__all__ = [
    "Visibility",
    "auger_occlusion",
    "cell_surface_points_cart",
    "coverage_halves",
    "depth_tolerance_m",
    "measure_visibility",
    "placement_score",
    "rim_points_cart",
    "visible_points",
]
