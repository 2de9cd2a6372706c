"""The reference IPM: rectified stereo pair → OpenCV StereoSGBM → cart-frame heightmap.

Pipeline of :meth:`StereoIPM.process`:

1. **Image checks.** The left image's grey levels over the cart's opening (the pixels whose
   ray crosses the rim rectangle, from the vehicle state) must not be too dark (mean below
   :attr:`StereoIPM.dark_mean_grey`) nor saturated (the :attr:`StereoIPM.saturated_percentile`
   percentile at or above :attr:`StereoIPM.saturated_grey`); no opening in view means the
   cart is out of view. Each gives status ``not_ready`` and an empty grid.
2. **Disparity.** ``cv2.StereoSGBM`` on the grey pair with :class:`SGBMConfig`, over the
   window SGBM needs for the opening (``sgbm_window`` of
   :mod:`ipm_eval.perception.disparity`: the opening's bounding box grown by
   ``SGBM_WINDOW_PAD_ROWS_PX`` and ``SGBM_WINDOW_PAD_COLUMNS_PX``, and to the left by the
   search range); pixels outside it get no disparity. The left-right consistency check is
   OpenCV's own ``disp12MaxDiff``: SGBM derives the right-image disparity from the same
   aggregated cost volume (the minimum over the left pixels mapping to each right pixel)
   and invalidates a left pixel whose right match disagrees by more than
   ``disp12_max_diff`` px — the same test as matching the flipped pair, at no second
   matching pass. Disparities on untextured pixels (grey-level standard deviation under
   ``min_texture_grey`` in a ``TEXTURE_WINDOW_PX`` square: painted walls and floor) are
   dropped: SGBM fills them with what its smoothness term propagates.
3. **Points.** Z = f·B/d, X = (u − cx)·Z/f, Y = (v − cy)·Z/f in the left camera frame
   (OpenCV axes), then into the cart frame with ``T_cart_world @ T_world_left``.
4. **Crop** to the cart's interior prism: |x| ≤ L/2 − ``margin_m``, |y| ≤ W/2 − ``margin_m``,
   floor − :data:`CROP_BELOW_FLOOR_M` ≤ z ≤ rim + :data:`CROP_ABOVE_RIM_M`, and only points
   whose pixel's ray crosses the rim rectangle (a point "seen through" a wall was matched
   on the wall's outside: it would read below the grain behind the near wall). The margin
   (default :data:`WALL_MARGIN_M`) keeps the walls' inner faces, whose points scatter along
   the viewing rays by the disparity noise, out of the edge cells. Walls, rim, auger, grain
   stream and dust are kept out by this geometry and by the cell statistic only — never by
   renderer labels.
5. **Cell statistic** on the 32 × 18 IPM grid: the median of a cell's points no higher than
   ``upper_band_m`` above the cell's ``low_percentile`` percentile (see
   :data:`LOW_PERCENTILE`), when at least ``min_points_per_cell`` points fall in the cell.
   The falling stream and dust stand above the pile: they can make up most of a cell's
   points without lifting its low percentile, and the band drops them; the median of what
   is left is unbiased for the symmetric disparity noise on the surface itself (a plain low
   percentile would read low by about one noise σ).
6. The grid is a cart-frame :class:`Heightmap`; :meth:`IPMOutput.from_heightmap` makes it
   rim-relative and quantises it to 5 cm.

Status ``not_ready`` also when the share of the opening's pixels with a valid disparity
is below ``min_valid_share`` (textureless, all-invalid disparity), when no cell is seen,
and when SGBM's window is no wider than the columns it cannot match (reason
``narrower_than_search_range``: images of 128 px or less with the default 128
disparities, where OpenCV's SGBM fails to allocate). The call never raises on such
images, and heights are finite exactly where the mask is True.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from ipm_eval.perception.disparity import (
    MIN_TEXTURE_GREY,
    SGBMConfig,
    as_grey,
    blind_columns,
    check_u8,
    disparity_from_raw,
    matchable,
    sgbm_window,
    textured_within,
)
from ipm_eval.perception.ipm_output import IPMOutput, IPMStatus
from ipm_eval.perception.stereo_kernel import banded_cell_median, prism_points
from scenes.heightmap import IPM_GRID_SHAPE, Heightmap
from scenes.specs import CartSpec
from scenes.trajectory import stream_impact
from sensors.stereo import StereoCamera

# -- constants (one place) ------------------------------------------------------------------

#: Crop below the lowest floor point, m (the brief: floor − 0.1).
CROP_BELOW_FLOOR_M = 0.1
#: Crop above the rim, m (the brief: rim + 1.5; heaped loads stay inside).
CROP_ABOVE_RIM_M = 1.5
#: Inset of the crop from the interior walls, m. Chosen: the wall's inner face scatters
#: along the viewing ray by ΔZ ≈ Z²/(f·B)·Δd; at the far wall (Z ≈ 5 m, f ≈ 298 px,
#: B = 0.2 m) a 0.25 px disparity error moves it ≈ 10 cm, mostly toward the camera, so 10 cm
#: keeps most wall points out while losing only a half of a 0.19 m wide edge cell.
#: Measured MAE with margin 0 / 0.10 m: half full 0.92 / 0.42 cm, unload 60 s 5.40 / 3.41 cm.
WALL_MARGIN_M = 0.10
#: Low percentile of a cell's z that anchors the surface. Chosen 10: robust to a stream,
#: dust or wall share of up to 90 % of a cell's points (cells along the far wall can hold
#: 60–80 % points of its rim edge, z ≈ rim, pulled inside the margin by edge fattening).
#: Measured MAE, half full / unload 60 s / 120 s / 200 s: 10th percentile 0.42 / 3.41 /
#: 3.27 / 1.48 cm; 25th 0.42 / 3.47 / 3.27 / 1.49 cm; plain median of all points 1.04 /
#: 4.22 / 3.93 / 1.51 cm.
LOW_PERCENTILE = 10.0
#: Points more than this above the anchor are dropped before the median, m. Chosen: wider
#: than the surface's own spread in a cell (disparity noise of ±0.25 px at 5 m range is
#: ±10 cm in depth, ≈ ±5 cm in height at the camera's ~30° depression; a 23° repose slope
#: rises 10 cm across a 27 cm cell), narrower than the stream's height over the pile.
UPPER_BAND_M = 0.30
#: Least points a cell needs to be seen (chosen: a 27 × 19 cm cell at 5 m holds ~100 px).
MIN_POINTS_PER_CELL = 20
#: Least share of the cart opening's pixels with a valid disparity for status active.
#: Measured on the default unload (textured grain, painted floor and walls that the texture
#: filter drops): 0.27 at 60 s (a pile on the bare floor), 0.37 at 120 s, 0.60 half full;
#: a flat grey pair 0, a pair shifted 400 px (beyond the search range) 0.036. Chosen 0.2.
MIN_VALID_SHARE = 0.2
#: Fixed-point bits of the opening polygon's vertices (cv2.fillConvexPoly ``shift``).
POLYGON_SHIFT = 8
POLYGON_SUBPIXELS = 1 << POLYGON_SHIFT
#: Mean grey level (0–255) of the opening at or below which the image is too dark.
DARK_MEAN_GREY = 12.0
#: Percentile of the opening's grey levels tested for saturation, and its limit.
SATURATED_PERCENTILE = 50.0
SATURATED_GREY = 250.0


def _believed_poses(
    stereo: StereoCamera, T_world_cart: np.ndarray, pose_error: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """The cart pose the IPM believes (``T_world_cart @ pose_error``) and its left camera
    in that cart's frame, both (4, 4) float64 m."""
    T_world_cart = _check_pose(T_world_cart, "T_world_cart")
    if pose_error is not None:
        T_world_cart = T_world_cart @ _check_pose(pose_error, "pose_error")
    return T_world_cart, np.linalg.inv(T_world_cart) @ stereo.left.T_world_cam


def _inner(
    disparity: tuple[np.ndarray, tuple[slice, slice]], window: tuple[slice, slice]
) -> np.ndarray | None:
    """The part of a disparity computed over a window (``disparity``: the raw array and
    its (rows, columns) slices) that covers ``window``; None when it does not hold it."""
    raw, (rows, cols) = disparity
    if raw.shape != (rows.stop - rows.start, cols.stop - cols.start):
        raise ValueError(
            f"disparity of window {(rows, cols)!r} must have that window's shape, got {raw.shape}"
        )
    inner_rows, inner_cols = window
    if not (
        rows.start <= inner_rows.start
        and inner_rows.stop <= rows.stop
        and cols.start <= inner_cols.start
        and inner_cols.stop <= cols.stop
    ):
        return None
    return raw[
        inner_rows.start - rows.start : inner_rows.stop - rows.start,
        inner_cols.start - cols.start : inner_cols.stop - cols.start,
    ]


def _check_pose(T: np.ndarray, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"{name} must be a finite (4, 4) pose, got shape {T.shape}")
    return T


@dataclass(frozen=True)
class StereoIPM:
    """The reference IPM extractor (module docstring). All thresholds are documented at
    the module constants they default to."""

    config: SGBMConfig = field(default_factory=SGBMConfig)
    margin_m: float = WALL_MARGIN_M
    low_percentile: float = LOW_PERCENTILE
    upper_band_m: float = UPPER_BAND_M
    min_points_per_cell: int = MIN_POINTS_PER_CELL
    min_valid_share: float = MIN_VALID_SHARE
    dark_mean_grey: float = DARK_MEAN_GREY
    saturated_percentile: float = SATURATED_PERCENTILE
    saturated_grey: float = SATURATED_GREY
    min_texture_grey: float = MIN_TEXTURE_GREY

    def __post_init__(self) -> None:
        if not isinstance(self.config, SGBMConfig):
            raise TypeError(f"config must be an SGBMConfig, got {type(self.config).__name__}")
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0.0):
            raise ValueError(f"margin_m must be >= 0 m, got {self.margin_m!r}")
        if not 0.0 <= self.low_percentile <= 100.0:
            raise ValueError(f"low_percentile must be in [0, 100], got {self.low_percentile!r}")
        if not (math.isfinite(self.upper_band_m) and self.upper_band_m > 0.0):
            raise ValueError(f"upper_band_m must be > 0 m, got {self.upper_band_m!r}")
        if self.min_points_per_cell < 1:
            raise ValueError(f"min_points_per_cell must be >= 1, got {self.min_points_per_cell}")
        if not 0.0 <= self.min_valid_share <= 1.0:
            raise ValueError(f"min_valid_share must be in [0, 1], got {self.min_valid_share!r}")

    # -- steps ---------------------------------------------------------------------------

    @staticmethod
    def opening_mask(stereo: StereoCamera, T_cart_left: np.ndarray, cart: CartSpec) -> np.ndarray:
        """(H, W) bool: left pixels whose ray crosses the cart's rim rectangle (|x| ≤ L/2,
        |y| ≤ W/2 at z = rim, cart frame) in front of the camera. T_cart_left: (4, 4)
        float pose, m. Meant for a camera above the rim, as the IPM's on the auger is.

        With the camera above the rim plane and the rectangle's four corners in front of
        it, the rays that cross the rectangle are exactly the pixels inside its projection,
        a convex quadrilateral, which is filled directly (1/256 px vertex precision); in
        any other pose every pixel's ray is intersected with the plane.
        """
        cam = stereo.left
        c = T_cart_left[:3, 3]
        hx, hy, rim = 0.5 * cart.length_m, 0.5 * cart.width_m, cart.rim_z_m
        corners = np.array([[hx, hy, rim], [-hx, hy, rim], [-hx, -hy, rim], [hx, -hy, rim]])
        T_left_cart = np.linalg.inv(T_cart_left)
        corners_cam = corners @ T_left_cart[:3, :3].T + T_left_cart[:3, 3]
        if c[2] > rim and np.all(corners_cam[:, 2] > 1e-6):
            uv = corners_cam[:, :2] / corners_cam[:, 2:3]
            uv = uv * np.array([cam.fx, cam.fy]) + np.array([cam.cx, cam.cy])
            if np.all(np.abs(uv) < 1e6):  # within cv2's fixed-point range
                mask = np.zeros((cam.height, cam.width), dtype=np.uint8)
                points = np.round(uv * POLYGON_SUBPIXELS).astype(np.int32)
                cv2.fillConvexPoly(mask, points, 1, lineType=cv2.LINE_8, shift=POLYGON_SHIFT)
                return mask.view(bool)
        return _opening_by_rays(stereo, T_cart_left, cart)

    def cart_points(
        self,
        disp_px: np.ndarray,
        keep: np.ndarray,
        stereo: StereoCamera,
        T_cart_left: np.ndarray,
        cart: CartSpec,
        scale: float = 1.0,
        origin_px: tuple[int, int] = (0, 0),
    ) -> tuple[np.ndarray, int]:
        """Cart-frame points of the valid disparities of the ``keep`` pixels that lie in
        the interior prism (module docstring, step 4), and the count of valid kept pixels.

        disp_px: (H, W) disparity in units of 1/``scale`` px (float32 px, NaN = invalid;
        or SGBM's raw int16 with scale 1/16), of the whole image or of a window of it whose
        first pixel is ``origin_px`` (row, column). keep: the same shape, bool, the pixels
        whose ray crosses the rim rectangle and that pass the texture filter (a point seen
        through a wall was matched on the wall's outside). Returns ((n, 3) float64 m,
        count).
        """
        cam = stereo.left
        intrinsics = np.array([cam.fx, cam.fy, cam.cx, cam.cy, stereo.focal_px * stereo.baseline_m])
        hx = 0.5 * cart.length_m - self.margin_m
        hy = 0.5 * cart.width_m - self.margin_m
        box = np.array([-hx, hx, -hy, hy, -CROP_BELOW_FLOOR_M, cart.rim_z_m + CROP_ABOVE_RIM_M])
        p, n_valid = prism_points(
            np.ascontiguousarray(disp_px),
            np.ascontiguousarray(keep, dtype=np.bool_),
            intrinsics,
            np.ascontiguousarray(T_cart_left, dtype=np.float64),
            box,
            scale,
            blind_columns(self.config),
            int(origin_px[0]),
            int(origin_px[1]),
        )
        if cart.floor.kind != "flat" and len(p):
            p = p[p[:, 2] >= cart.floor_z(p[:, 0], p[:, 1]) - CROP_BELOW_FLOOR_M]
        return p, n_valid

    def cell_heights(self, points_cart: np.ndarray, cart: CartSpec) -> Heightmap:
        """The IPM-grid cart-frame heightmap of cropped points (step 5): (32, 18) z, m.
        points_cart: (n, 3) float m, cart frame; points outside the grid go to its edge
        cells."""
        grid = Heightmap.covering(cart.length_m, cart.width_m, IPM_GRID_SHAPE)
        nx, ny = IPM_GRID_SHAPE
        p = np.asarray(points_cart, dtype=np.float64).reshape(-1, 3)
        i = np.floor((p[:, 0] + 0.5 * cart.length_m) / grid.cell_xy_m[0])
        j = np.floor((p[:, 1] + 0.5 * cart.width_m) / grid.cell_xy_m[1])
        cell = np.clip(i.astype(np.int64), 0, nx - 1) * ny + np.clip(j.astype(np.int64), 0, ny - 1)
        flat = banded_cell_median(
            cell,
            np.ascontiguousarray(p[:, 2]),
            nx * ny,
            self.min_points_per_cell,
            self.low_percentile / 100.0,
            self.upper_band_m,
        )
        z = flat.reshape(IPM_GRID_SHAPE)
        return Heightmap(grid.origin_xy_m, grid.cell_xy_m, z.astype(np.float32), np.isfinite(z))

    # -- the message ---------------------------------------------------------------------

    def process(
        self,
        left_u8: np.ndarray,
        right_u8: np.ndarray,
        stereo: StereoCamera,
        T_world_cart: np.ndarray,
        cart: CartSpec,
        timestamp_s: float,
        pose_error: np.ndarray | None = None,
        stream: StreamState | None = None,
    ) -> IPMOutput:
        """The IPM message of one rectified pair (:meth:`analyse` without diagnostics).

        left_u8, right_u8: (H, W, 3) RGB or (H, W) grey uint8 images of ``stereo.left`` /
        ``stereo.right`` (``stereo.width`` × ``stereo.height``). T_world_cart: (4, 4) float
        cart pose from the vehicle state, m. pose_error: optional (4, 4) rigid error applied
        as ``T_world_cart @ pose_error`` (the pose the IPM believes). timestamp_s: s.
        stream: the auger state from the vehicle state; with it (and the auger on) the
        impact cell is where the grain trajectory meets the measured surface.

        Returns heights (32, 18) relative to the rim, NaN where unseen; status ``active``
        or ``not_ready`` (module docstring).
        """
        return self.analyse(
            left_u8, right_u8, stereo, T_world_cart, cart, timestamp_s, pose_error, stream
        ).output

    def window(
        self,
        stereo: StereoCamera,
        T_world_cart: np.ndarray,
        cart: CartSpec,
        pose_error: np.ndarray | None = None,
    ) -> tuple[slice, slice] | None:
        """(rows, columns) slices of the pixels of both images :meth:`analyse` reads for
        this rig and cart pose (the arguments are those of :meth:`process`): SGBM's window
        around the cart opening (:func:`~ipm_eval.perception.disparity.sgbm_window`); None
        when the opening is out of view (then no pixel is read)."""
        _, T_cart_left = _believed_poses(stereo, T_world_cart, pose_error)
        return sgbm_window(self.opening_mask(stereo, T_cart_left, cart), self.config)

    def analyse(
        self,
        left_u8: np.ndarray,
        right_u8: np.ndarray,
        stereo: StereoCamera,
        T_world_cart: np.ndarray,
        cart: CartSpec,
        timestamp_s: float,
        pose_error: np.ndarray | None = None,
        stream: StreamState | None = None,
        disparity: tuple[np.ndarray, tuple[slice, slice]] | None = None,
    ) -> StereoIPMResult:
        """As :meth:`process`, with the disparity and the reason for the status.

        ``disparity``: SGBM's raw int16 disparity of this pair already computed over a
        window ((rows, columns) slices), e.g. by a cart tracker that matched a wider
        region; when that window holds :meth:`window`'s it is read instead of matching
        again, else SGBM runs on this one's."""
        shape = (stereo.height, stereo.width)
        left_u8, right_u8 = check_u8(left_u8, "left_u8"), check_u8(right_u8, "right_u8")
        if left_u8.shape[:2] != shape or right_u8.shape[:2] != shape:
            raise ValueError(
                f"left_u8 and right_u8 must be {shape[0]} × {shape[1]} px (the stereo rig), "
                f"got {left_u8.shape[:2]} and {right_u8.shape[:2]}"
            )
        T_world_cart, T_cart_left = _believed_poses(stereo, T_world_cart, pose_error)
        empty = IPMOutput(np.full(IPM_GRID_SHAPE, np.nan), None, "not_ready", timestamp_s)

        opening = self.opening_mask(stereo, T_cart_left, cart)
        window = sgbm_window(opening, self.config)
        if window is None:
            return StereoIPMResult(empty, "out_of_view", 0.0, 0)
        if not matchable(stereo.width, self.config):
            return StereoIPMResult(empty, "narrower_than_search_range", 0.0, 0)
        if not matchable(window[1].stop - window[1].start, self.config):
            # Only when the window starts at the image's left edge (else it spans the blind
            # columns and more), so every pixel of the opening lies in the columns SGBM
            # cannot match: no valid disparity, as on the whole image.
            return StereoIPMResult(empty, "few_valid_disparities", 0.0, 0)
        # Everything below reads only the window (SGBM's, which holds the opening and the
        # texture filter's reach): the grey pair, the opening, the disparity.
        left = as_grey(left_u8[window], "left_u8")
        right = as_grey(right_u8[window], "right_u8")
        opening = opening[window]
        n_open = int(opening.sum())
        grey = left[opening].astype(np.float64)
        if grey.mean() <= self.dark_mean_grey:
            return StereoIPMResult(empty, "dark", 0.0, 0)
        if np.percentile(grey, self.saturated_percentile) >= self.saturated_grey:
            return StereoIPMResult(empty, "saturated", 0.0, 0)

        raw = None if disparity is None else _inner(disparity, window)
        if raw is None:
            raw = self.config.matcher().compute(left, right)
        keep = textured_within(left, opening, self.min_texture_grey)
        min_raw = self.config.min_disparity * 16
        if min_raw > 0:
            keep &= raw >= min_raw
        origin = (window[0].start, window[1].start)
        points, n_valid = self.cart_points(raw, keep, stereo, T_cart_left, cart, 1.0 / 16.0, origin)
        share = n_valid / n_open
        hm = self.cell_heights(points, cart)
        reason: Reason = "ok"
        if share < self.min_valid_share:
            reason = "few_valid_disparities"
        elif not hm.valid.any():
            reason = "no_cell_seen"
        status: IPMStatus = "active" if reason == "ok" else "not_ready"
        impact = None
        if stream is not None and stream.auger_on and status == "active":
            boot_cart = np.linalg.inv(T_world_cart) @ np.append(stream.boot_world_m, 1.0)
            impact = measured_impact_xy(hm, cart, boot_cart[:3], stream.exit_velocity_cart_mps)
        out = IPMOutput.from_heightmap(hm, cart, status, timestamp_s, impact, min_coverage=1.0)
        lazy = _LazyDisparity(raw, keep, self.config, window, shape)
        return StereoIPMResult(out, reason, share, len(points), lazy)


@dataclass(frozen=True)
class StreamState:
    """The auger state the IPM receives with the vehicle state (section 5.2.1).

    boot_world_m: (3,) float64 auger boot position, world frame, m. exit_velocity_cart_mps:
    (3,) float64 grain velocity leaving the boot, cart frame, m/s. auger_on: whether grain
    flows.
    """

    boot_world_m: np.ndarray
    exit_velocity_cart_mps: np.ndarray
    auger_on: bool = True


def measured_impact_xy(
    hm: Heightmap, cart: CartSpec, boot_cart_m: np.ndarray, exit_velocity_cart_mps: np.ndarray
) -> tuple[float, float]:
    """Cart-frame (x, y), m, where the grain trajectory from ``boot_cart_m`` ((3,) m) meets
    the measured surface ``hm`` (IPM grid, cart frame). Unseen cells take the height of the
    nearest seen cell (the floor when none is seen); wall tops stop the stream at the rim;
    the ground lies ``cart.floor_height_m`` below the floor."""
    from scipy.ndimage import distance_transform_edt

    if hm.valid.any():
        _, (ii, jj) = distance_transform_edt(~hm.valid, return_indices=True)
        z = np.asarray(hm.z, dtype=np.float64)[ii, jj]
    else:
        xc, yc = hm.cell_centres()
        z = cart.floor_z(xc[:, None], yc[None, :])
    nx, ny = hm.shape
    hx, hy = 0.5 * cart.length_m, 0.5 * cart.width_m
    ground = -cart.floor_height_m
    wall = max(cart.wall_thickness_m, 1e-3)

    def surface_at(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i = np.floor((x + hx) / hm.cell_xy_m[0]).astype(np.int64)
        j = np.floor((y + hy) / hm.cell_xy_m[1]).astype(np.int64)
        inside = (np.abs(x) <= hx) & (np.abs(y) <= hy)
        surface = np.full(x.shape, ground)
        surface[inside] = z[np.clip(i[inside], 0, nx - 1), np.clip(j[inside], 0, ny - 1)]
        ax, ay = np.abs(x), np.abs(y)
        in_wall = (ax <= hx + wall) & (ay <= hy + wall) & ~inside
        surface[in_wall] = cart.rim_z_m
        return surface, in_wall

    cell = min(hm.cell_xy_m)
    return stream_impact(boot_cart_m, exit_velocity_cart_mps, surface_at, cell, ground)


def _opening_by_rays(stereo: StereoCamera, T_cart_left: np.ndarray, cart: CartSpec) -> np.ndarray:
    """:meth:`StereoIPM.opening_mask` by intersecting every pixel's ray with the rim plane."""
    cam = stereo.left
    u = np.arange(cam.width, dtype=np.float64)
    v = np.arange(cam.height, dtype=np.float64)
    R, c = T_cart_left[:3, :3], T_cart_left[:3, 3]
    # Ray direction in the cart frame: R @ ((u − cx)/f, (v − cy)/f, 1).
    du = (u - cam.cx) / cam.fx
    dv = (v - cam.cy) / cam.fy
    dz = R[2, 0] * du[None, :] + R[2, 1] * dv[:, None] + R[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (cart.rim_z_m - c[2]) / dz
        x = c[0] + t * (R[0, 0] * du[None, :] + R[0, 1] * dv[:, None] + R[0, 2])
        y = c[1] + t * (R[1, 0] * du[None, :] + R[1, 1] * dv[:, None] + R[1, 2])
        inside = (t > 0.0) & (np.abs(x) <= 0.5 * cart.length_m)
        inside &= np.abs(y) <= 0.5 * cart.width_m
    return inside & np.isfinite(t)


#: Why a frame got its status.
Reason = Literal[
    "ok",
    "cart_lost",
    "out_of_view",
    "narrower_than_search_range",
    "dark",
    "saturated",
    "few_valid_disparities",
    "no_cell_seen",
]


@dataclass(frozen=True, eq=False)
class StereoIPMResult:
    """One frame of :meth:`StereoIPM.analyse`.

    output: the IPM message. reason: ``"ok"`` (status active) or why it is ``not_ready``.
    valid_share: share of the cart opening's pixels with a valid disparity (0 when SGBM did
    not run). n_points: cropped cart-frame points. disparity_px: (H, W) float32 left
    disparity, px, NaN = invalid; None when SGBM did not run.
    """

    output: IPMOutput
    reason: Reason
    valid_share: float
    n_points: int
    _disparity: _LazyDisparity | None = field(default=None, repr=False)

    @property
    def disparity_px(self) -> np.ndarray | None:
        """(H, W) float32 left disparity over the used pixels (cart opening, textured),
        px, NaN elsewhere and where invalid; None when SGBM did not run. Made on first
        use."""
        return None if self._disparity is None else self._disparity.get()


class _LazyDisparity:
    """SGBM's raw output over a window of the image, converted to the whole image's float
    px only when asked for."""

    def __init__(
        self,
        raw: np.ndarray,
        keep: np.ndarray,
        config: SGBMConfig,
        window: tuple[slice, slice],
        shape: tuple[int, int],
    ) -> None:
        self._raw, self._keep, self._config = raw, keep, config
        self._window, self._shape = window, shape
        self._value: np.ndarray | None = None

    def get(self) -> np.ndarray:
        if self._value is None:
            full = np.full(self._shape, (self._config.min_disparity - 1) * 16, dtype=np.int16)
            full[self._window] = np.where(self._keep, self._raw, full[self._window])
            self._value = disparity_from_raw(full, self._config)
        return self._value
