"""The cart's rim found in the IPM's own stereo points: its pose in the camera frame.

The reference IPM (:mod:`ipm_eval.perception.stereo_ipm`) is handed the cart's true pose.
A field IPM is not: it must find the rim in its own data, seeded by a GNSS hint (which
knows nothing of the cart's articulation, pitch or roll, and may be off by about 1 m and
10°) and by the previous frame's track. The seed's field IPM "lost track of the grain
cart" when dust rose (section 6.1), and near the auger boot the camera sees only the far
edge of the cart (section 3.3.4, Fig. 3.37); both appear here as fits that fail with a
stated reason rather than as a wrong pose.

**The model.** The rim is the top of the four walls, a flat rectangular ring at
``z = cart.rim_z_m`` in the cart frame (docs/design.md, "Frames"): the interior
``|x| ≤ L/2``, ``|y| ≤ W/2``, and the wall top :func:`rim_top_width_m` wide outside it (the
built cart's wall and the rim lip of :mod:`scenes.running_gear`). A point on the long
side ``±y`` has a residual across the wall (first to the wall top's centre line
``W/2 + w/2``, in the last stage its distance from the strip ``W/2 ≤ ±y ≤ W/2 + w``, 0 on
it: the strip model fits both a wall top seen all over and a painted one SGBM measures
only at its two edges) and ``z − rim`` in height; a point on the end ``±x`` the same
with x.

**The fit** (:func:`fit_rim`):

1. Points are moved into the prior's cart frame; those within a height band of the rim
   plane and near the ring (:func:`ring_band_points`) are kept. The band is wide when
   acquiring (:data:`ACQUIRE_BAND_M`: the hint's pitch and roll are unknown) and narrow
   when tracking (:data:`TRACK_BAND_M`). The ground lies ``floor_height_m + rim_z_m``
   below the rim and never enters; grain, the auger stream and dust enter only where they
   stand at rim height.
2. ``acquire`` only: a coarse search over yaw (:data:`ACQUIRE_YAW_RANGE_DEG` in steps of
   :data:`ACQUIRE_YAW_STEP_DEG`) and offset (:data:`ACQUIRE_RADIUS_M`), each yaw one FFT
   cross-correlation of a :data:`COARSE_CELL_M` raster of the band points with the ring:
   +1 on the wall tops grown by :data:`COARSE_TOLERANCE_M`, −:data:`GUARD_WEIGHT` on a
   :data:`GUARD_WIDTH_M` strip outside (nothing stands at rim height just outside the
   cart), 0 inside (grain may stand anywhere there). A ring shifted onto grain heaped to
   the rim scores its guard strip too, so the true rim wins.
3. Robust Gauss-Newton on the six pose parameters over the wall-top points, each point
   weighted by its noise (``σ² = POINT_SIGMA_M² + (depth_noise_per_m · Z²)²``, the stereo
   depth noise growing with the square of the depth Z) and by Huber's weight, with gates
   shrinking over :data:`GATES_M` (track starts at :data:`TRACK_FIRST_GATE`). Points more
   than :data:`MAX_INSIDE_M` inside the interior never enter (grain at rim height). With
   the image the stages before :data:`EDGE_LED_POINTS_FROM_STAGE` run on the rim's edges
   alone, and the points join from it: once grain is heaped to the rim, points at rim
   height inside the walls outnumber the wall tops' and would drag a wide-gated fit onto
   the grain, while the edges of the wall tops against the ground stay where they are.

**What the data must show** (the reason of a :class:`RimFit`):

- ``too_few_rim_points``: fewer than :data:`MIN_RIM_POINTS` inliers on the wall tops.
- ``long_sides_not_seen``: neither long side has :data:`MIN_SIDE_INLIERS` inliers.
- ``one_long_side``: only one has; the pose across the cart is not determined (the one
  side seen could be either).
- ``ends_not_seen``: neither end wall has :data:`MIN_SIDE_INLIERS` inliers; x along the
  cart is not determined. The ends of the long sides do not count: where a long side's
  points stop may be the edge of the view, of the valid disparities or of the dust, not
  the corner.
- ``residual``: the noise-weighted RMS residual of the wall-top points exceeds
  :data:`MAX_RMS_RESIDUAL_M`, judged whenever :data:`MIN_SIDE_INLIERS` of them are
  inliers: the points there are must agree with the edges (with grain heaped over the
  rim, the edges alone fitted a cart 0.4 m off whose 70 wall-top points read 8 cm).

With both long sides and an end in view every one of the six parameters is determined:
yaw, y, height, pitch and roll from the long sides, x from the end.

**A known limit.** Without the image the side counts say which wall tops have points,
not that the points are wall tops: with a side missing from the view and grain heaped to
rim height near that wall, the grain's edge can stand in for it and the fit can be ``ok``
and wrong (on synthetic points with one long side left out: 26 cm and 3.3° off).

**Stereo geometry.** Long rims parallel to the stereo baseline are edges along the
epipolar lines and give SGBM nothing to match: with the default scenario's auger mount
(the cart's x along the left camera's x) the far long rim reads the ground's disparity
and the points alone report ``one_long_side``. Given the left image, :func:`fit_rim` also
fits the rim's edges in it (:mod:`ipm_eval.perception.rim_edges`): the coarse search adds
the image's strong edges laid on the prior's rim plane and refines its best
:data:`ACQUIRE_EDGE_CANDIDATES` candidates (the one with the most edge inliers wins), the
Gauss-Newton adds the edge residuals to the points', a side whose edges are found counts
as seen, and a side whose edges are in view but not found does not, whatever its points.

:class:`RimTracker` holds the state between frames (``acquire``, ``track``, ``lost``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numba
import numpy as np

from ipm_eval.perception.rim_edges import (
    EDGE_SIGMAS_PX,
    EDGES,
    NEAREST_FROM_STAGE,
    SEARCH_RANGES_PX,
    EdgeEquations,
    RimImage,
    camera_above_rim,
    edge_normal_equations,
    edge_polarity,
    edge_samples,
    rim_plane_edge_points,
    search_edges,
)
from scenes.running_gear import RIM_LIP_OUT_M, cart_wall_m
from scenes.specs import CartSpec
from sensors.stereo import StereoCamera

# -- constants ------------------------------------------------------------------------------

#: Default pixel stride of :func:`rim_points` along rows and columns. Chosen 2: a wall top
#: 10 cm wide spans ≥ 4 px up to 7 m (f ≈ 298 px), so every second pixel keeps ≥ 2 samples
#: across it, at a quarter of the cost.
RIM_POINT_STRIDE_PX = 2
#: Disparity noise assumed by :func:`stereo_depth_noise_per_m`, px. Chosen: SGBM's
#: sub-pixel error on the rendered grain (the IPM's ±0.25 px, ``stereo_ipm.WALL_MARGIN_M``).
DISPARITY_SIGMA_PX = 0.25
#: Noise floor of a point, m (chosen: half the 5 cm wall thickness, SGBM's sub-pixel
#: error at the edges of a wall top 3–5 m away).
POINT_SIGMA_M = 0.025
#: Half-height of the band about the prior's rim plane kept when acquiring, m. Chosen: a
#: hint with 5° of unknown pitch is 0.37 m off at the cart's 4.25 m half-length, plus
#: ~0.1 m of height error; still far above the ground 2.75 m below.
ACQUIRE_BAND_M = 0.5
#: The same when tracking, m. Chosen: twice the widest tracking gate, so a track that
#: moved within the jump limits keeps its wall tops.
TRACK_BAND_M = 0.3
#: Offsets searched when acquiring, ± m in x and y (chosen: the hint's ~1 m, plus 0.2 m).
ACQUIRE_RADIUS_M = 1.2
#: Yaws searched when acquiring, ± deg, and their step. Chosen: the hint's ~10° plus 2°;
#: 1° moves the cart's ends by 7 cm, within the coarse tolerance.
ACQUIRE_YAW_RANGE_DEG = 12.0
ACQUIRE_YAW_STEP_DEG = 1.0
#: Raster cell of the coarse search, m (chosen: half the wall top's 10 cm).
COARSE_CELL_M = 0.05
#: The wall tops are grown by this on both sides for the coarse score, m (chosen: the
#: search's half-cell and half-step errors plus the near points' noise).
COARSE_TOLERANCE_M = 0.1
#: Width of the penalised strip outside the grown wall tops, m, and its weight. Chosen:
#: as wide as the grown wall top, half its weight, so a ring slid onto heaped grain gains
#: nothing, while the far rim's points scattered outward along their rays cost little.
GUARD_WIDTH_M = 0.3
GUARD_WEIGHT = 0.5
#: Lateral gates of the Gauss-Newton stages, m (chosen: the first holds the coarse
#: search's error, 3.5 cm of a half step plus the cart's 7 cm per degree at its ends;
#: the last is 3× the noise floor).
GATES_M = (0.30, 0.20, 0.12, 0.075)
#: Height gates of the same stages, m (chosen: the first holds the acquire band's pitch
#: and roll; later ones follow the lateral gates once the rim plane is fitted).
HEIGHT_GATES_M = (0.5, 0.25, 0.12, 0.075)
#: Stage at which tracking starts (chosen: the 0.2 m gate holds a jump-limit move).
TRACK_FIRST_GATE = 1
#: A point's gate is at least this many of its own σ, and at most :data:`MAX_GATE_M`
#: (chosen: 3σ keeps the far rim's depth-noisy points; the cap keeps the ground out).
GATE_SIGMAS = 3.0
MAX_GATE_M = 0.3
#: Points more than this inside the interior's edge are left out of every stage, m.
#: Chosen: grain heaped to rim height stands anywhere inside the walls, and a ridge of it
#: 0.3–0.7 m inside the near wall outnumbers the wall top's points ten to one (measured on
#: scenario A at 38–45 s); 0.15 m holds the coarse search's ~0.1 m error of a wall top.
MAX_INSIDE_M = 0.15
#: With the image, the stages before this one run on the rim's edges alone, and the points
#: join from it (chosen: its 0.12 m gates keep grain that the coarse pose put on a wall
#: top out, while the points still fix the rim plane's height, pitch and roll).
EDGE_LED_POINTS_FROM_STAGE = 2
#: Gauss-Newton iterations per stage and the step that ends a stage, m or rad (chosen:
#: the fit is nearly linear once the points are assigned, measured 2–4 iterations a
#: stage; 0.1 mm and 0.006° are far below the fit's noise).
ITERATIONS_PER_STAGE = 5
CONVERGED_STEP = 1e-4
#: Huber's constant, in units of a point's σ (the usual 1.345 for 95 % efficiency).
HUBER_K = 1.345
#: Ridge added to the normal equations, relative to their largest diagonal entry
#: (chosen: keeps an undetermined parameter at the prior without biasing determined ones).
RIDGE = 1e-9
#: Least inliers on the wall tops for a fit, and on one side for it to count as seen.
#: Chosen: a wall top 10 cm wide at 5 m spans 6 px, so 30 points at stride 2 are ~0.5 m
#: of it; fewer would be a fragment the auger or a dust puff can fake.
MIN_RIM_POINTS = 100
MIN_SIDE_INLIERS = 30
#: Largest noise-weighted RMS residual of a good fit, m. Chosen: 2.5× the noise floor;
#: measured 1.6–2.2 cm on clean rendered frames and 2.5 cm on synthetic points with 2 cm
#: noise; a ring fitted to the wrong structure reads ≥ 5 cm.
MAX_RMS_RESIDUAL_M = 0.0625
#: What the vehicles can do between two frames: relative speed of the cart to the camera
#: (m/s) and yaw rate (deg/s). Chosen: Machine Sync holds the cart within a few tenths of
#: a m/s of the combine; 3 m/s also covers the auger's swing (a 1°/s swing moves a cart
#: 5 m away by 9 cm/s). A yaw rate of 30 °/s is beyond a towed cart's (the one-trailer
#: kinematics at 3 m/s over a 6 m tow give < 30 °/s for any weave).
MAX_RELATIVE_SPEED_MPS = 3.0
MAX_YAW_RATE_DEG_S = 30.0
#: Slack of the jump test for the fit's own noise, m and deg (chosen: 5× the rendered
#: frames' translation error of ~1 cm, 5× their 0.2° yaw error).
JUMP_SLACK_M = 0.05
JUMP_SLACK_DEG = 1.0
#: In ``lost``, the hint's own search is skipped when it lies within this share of the
#: search's offset and yaw range of the last track (chosen: a half leaves the hint's
#: neighbourhood to half the radius inside the last track's search, and halves the cost
#: of a lost frame, two full searches, when the two agree).
PRIOR_OVERLAP = 0.5
#: Margin of :func:`rim_region_cart` beyond the wall tops when tracking, m. Chosen: the
#: points join the edge-led fit at the 0.12 m gate of stage
#: :data:`EDGE_LED_POINTS_FROM_STAGE`, plus 3 cm of the cart's move between two frames
#: (Machine Sync holds it within a few tenths of a m/s). A larger move leaves the region's
#: rim without points on one side and the edges carry the fit; every 0.1 m more is ~10 %
#: more SGBM window at 1280 × 720.
TRACK_REGION_MARGIN_M = 0.15
#: Candidates of the coarse search refined when acquiring with the image, and how far apart
#: they must be, m or deg. Chosen: the ring slid along the cart onto the spout or the grain
#: can outscore the true pose on the coarse raster (with a full cart the true pose ranked
#: 5th to 8th among the peaks on scenario A); refined, the edges tell them apart (the fit
#: with the most edge inliers wins), at ~15 ms a candidate. 0.5 m and 4° separate the
#: coarse search's distinct peaks from its neighbouring cells.
ACQUIRE_EDGE_CANDIDATES = 8
CANDIDATE_SEPARATION_M = 0.5
CANDIDATE_SEPARATION_DEG = 4.0
#: Weight of one edge pixel laid on the rim plane in the coarse search, against 1 for a
#: stereo point (chosen: a visible rim edge gives 1–2 Canny pixels per image column, a wall
#: top 3–6 stereo points per column at stride 2, so edges count about as much as points).
EDGE_COARSE_WEIGHT = 1.0
#: Least edge inliers (:mod:`ipm_eval.perception.rim_edges`) on the found edges of a side
#: for it to count as seen, and on all sides for a fit. Chosen: 20 samples are 160 px of a
#: projected edge, ~1.5 m of a rim 6 m away.
MIN_SIDE_EDGE_INLIERS = 20
MIN_EDGE_INLIERS = 60
#: Largest RMS distance of the edge inliers from their predictions in a good fit, px.
#: Chosen: the inliers lie within ``rim_edges.EDGE_INLIER_PX`` (1.5 px), so edges found at
#: random in that window read 0.87 px; a fitted rim's measured 0.3–0.5 px.
MAX_EDGE_RMS_PX = 0.7

#: Why a fit is or is not usable (module docstring).
FitReason = Literal[
    "ok",
    "too_few_rim_points",
    "long_sides_not_seen",
    "one_long_side",
    "ends_not_seen",
    "residual",
    "edge_residual",
]
#: The search of :func:`fit_rim`: the coarse search and refinement, or refinement only.
Search = Literal["acquire", "track"]
#: The states of :class:`RimTracker`.
TrackState = Literal["acquire", "track", "lost"]
#: What one :meth:`RimTracker.update` did.
TrackEvent = Literal["acquired", "tracked", "fit_failed", "jump", "no_prior"]

#: Side indices of :attr:`RimFit.side_inliers`: the long sides −y (near) and +y (far), the
#: ends −x (back) and +x (front).
SIDES = ("-y", "+y", "-x", "+x")


def rim_top_width_m(cart: CartSpec) -> float:
    """Width of the wall top outside the interior, m: the built wall
    (:func:`scenes.running_gear.cart_wall_m`) and its rim lip."""
    return cart_wall_m(cart) + RIM_LIP_OUT_M


def rim_region_cart(cart: CartSpec, margin_m: float = TRACK_REGION_MARGIN_M) -> np.ndarray:
    """(4, 3) float64 cart-frame corners (m) of the rectangle at rim height whose pixels
    :func:`fit_rim` reads: the wall tops' outer edge grown by ``margin_m`` (use
    ``ACQUIRE_RADIUS_M + margin_m`` when acquiring). Its projection, filled, is the mask
    SGBM needs disparities over; the interior inset by the same margin may be left out."""
    if not (math.isfinite(margin_m) and margin_m >= 0.0):
        raise ValueError(f"margin_m must be a finite value >= 0 m, got {margin_m!r}")
    hx = 0.5 * cart.length_m + rim_top_width_m(cart) + margin_m
    hy = 0.5 * cart.width_m + rim_top_width_m(cart) + margin_m
    z = cart.rim_z_m
    return np.array([[hx, hy, z], [-hx, hy, z], [-hx, -hy, z], [hx, -hy, z]])


def stereo_depth_noise_per_m(
    stereo: StereoCamera, disparity_sigma_px: float = DISPARITY_SIGMA_PX
) -> float:
    """The depth noise coefficient of ``stereo``: σ_Z = coefficient · Z², with
    coefficient = σ_d / (f·B), 1/m, for a disparity noise of ``disparity_sigma_px``."""
    if not (math.isfinite(disparity_sigma_px) and disparity_sigma_px >= 0.0):
        raise ValueError(f"disparity_sigma_px must be >= 0 px, got {disparity_sigma_px!r}")
    return disparity_sigma_px / (stereo.focal_px * stereo.baseline_m)


# -- points ---------------------------------------------------------------------------------


@numba.njit(cache=True)
def _disparity_points(
    disp: np.ndarray,
    keep: np.ndarray,
    use_keep: bool,
    intrinsics: np.ndarray,
    scale: float,
    row0: int,
    column0: int,
    first_column: int,
    stride: int,
) -> np.ndarray:
    H, W = disp.shape
    fx, fy, cx, cy, fB = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3], intrinsics[4]
    out = np.empty(((H + stride - 1) // stride * ((W + stride - 1) // stride), 3))
    n = 0
    u_start = max(0, first_column - column0)
    u_start += (-(u_start + column0)) % stride  # same image columns whatever the window
    v_start = (-row0) % stride
    for v in range(v_start, H, stride):
        for u in range(u_start, W, stride):
            if use_keep and not keep[v, u]:
                continue
            d = disp[v, u] * scale
            if not d > 0.0:  # NaN fails too
                continue
            z = fB / d
            out[n, 0] = (u + column0 - cx) * z / fx
            out[n, 1] = (v + row0 - cy) * z / fy
            out[n, 2] = z
            n += 1
    return out[:n].copy()


def rim_points(
    disp_px: np.ndarray,
    stereo: StereoCamera,
    window_origin_px: tuple[int, int] = (0, 0),
    scale: float = 1.0,
    stride: int = RIM_POINT_STRIDE_PX,
    first_column: int = 0,
    keep: np.ndarray | None = None,
) -> np.ndarray:
    """Left-camera-frame points (OpenCV axes) of a disparity image, every ``stride``-th row
    and column.

    disp_px: (H, W) disparity in units of 1/``scale`` px: float32 px with NaN invalid
    (scale 1), or SGBM's raw int16 with scale 1/16; values ≤ 0 (SGBM's invalid among them)
    are invalid. It is the whole image or a window of it whose first pixel is
    ``window_origin_px`` (row, column). The pixels sampled are the image's rows and
    columns divisible by ``stride``, so a window gives a subset of the whole image's
    points. first_column: image columns left of it are skipped (SGBM's blind strip,
    :func:`ipm_eval.perception.disparity.blind_columns`). keep: optional bool array of
    ``disp_px``'s shape, the pixels to use: the texture filter
    (:func:`ipm_eval.perception.disparity.textured`), without which a painted wall's face
    carries the disparity SGBM propagates from its rim edge and reads as a slope running
    down and away from the rim. Returns (n, 3) float64 m:
    X = (u − cx)·Z/fx, Y = (v − cy)·Z/fy, Z = f·B/d, in row-major pixel order.
    """
    d = np.asarray(disp_px)
    if d.ndim != 2:
        raise ValueError(f"disp_px must be a 2-D (H, W) disparity array, got shape {d.shape}")
    if d.dtype.kind not in "iuf":
        raise ValueError(f"disp_px must be a numeric array, got dtype {d.dtype}")
    if not (isinstance(stride, int | np.integer) and stride >= 1):
        raise ValueError(f"stride must be an integer >= 1 px, got {stride!r}")
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"scale must be a finite value > 0, got {scale!r}")
    row0, column0 = (int(window_origin_px[0]), int(window_origin_px[1]))
    if row0 < 0 or column0 < 0:
        raise ValueError(f"window_origin_px must be >= 0, got {window_origin_px!r}")
    if keep is None:
        mask, use_keep = np.ones((1, 1), dtype=np.bool_), False
    else:
        mask, use_keep = np.ascontiguousarray(keep, dtype=np.bool_), True
        if mask.shape != d.shape:
            raise ValueError(f"keep must have disp_px's shape {d.shape}, got {mask.shape}")
    cam = stereo.left
    intrinsics = np.array([cam.fx, cam.fy, cam.cx, cam.cy, stereo.focal_px * stereo.baseline_m])
    return _disparity_points(
        np.ascontiguousarray(d),
        mask,
        use_keep,
        intrinsics,
        float(scale),
        row0,
        column0,
        int(first_column),
        int(stride),
    )


@numba.njit(cache=True)
def _ring_band(
    points: np.ndarray, T_cart_cam: np.ndarray, box: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    n = points.shape[0]
    out = np.empty((n, 3))
    depth = np.empty(n)
    k = 0
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        pz = T_cart_cam[2, 0] * x + T_cart_cam[2, 1] * y + T_cart_cam[2, 2] * z + T_cart_cam[2, 3]
        if abs(pz - box[4]) > box[5]:
            continue
        px = T_cart_cam[0, 0] * x + T_cart_cam[0, 1] * y + T_cart_cam[0, 2] * z + T_cart_cam[0, 3]
        ax = abs(px)
        if ax > box[0]:
            continue
        py = T_cart_cam[1, 0] * x + T_cart_cam[1, 1] * y + T_cart_cam[1, 2] * z + T_cart_cam[1, 3]
        ay = abs(py)
        if ay > box[1] or (ax < box[2] and ay < box[3]):
            continue
        out[k, 0] = px
        out[k, 1] = py
        out[k, 2] = pz
        depth[k] = z
        k += 1
    return out[:k].copy(), depth[:k].copy()


def ring_band_points(
    points_cam: np.ndarray,
    cart: CartSpec,
    T_cam_cart: np.ndarray,
    band_m: float,
    margin_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The points near the rim of the cart at ``T_cam_cart``, in its cart frame.

    Kept: within ``band_m`` of the rim plane, inside the wall tops' outer edge grown by
    ``margin_m`` and outside the interior shrunk by it. Returns ((k, 3) float64 cart-frame
    points, m; (k,) float64 their camera-frame depth Z, m).
    """
    pts = _check_points(points_cam)
    T = _check_pose(T_cam_cart, "T_cam_cart")
    w = rim_top_width_m(cart)
    hx, hy = 0.5 * cart.length_m, 0.5 * cart.width_m
    box = np.array(
        [
            hx + w + margin_m,
            hy + w + margin_m,
            hx - margin_m,
            hy - margin_m,
            cart.rim_z_m,
            band_m,
        ]
    )
    return _ring_band(pts, _inverse(T), box)


# -- the fit --------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RimFit:
    """One fit of the rim (:func:`fit_rim`).

    T_cam_cart: (4, 4) float64 cart pose in the left camera frame (m), None when no
    points were near the rim. ok: the pose is determined and the residual small (reason
    ``"ok"``); else reason says why not (module docstring). n_inliers: points on the wall
    tops within the last gate. rms_residual_m: noise-weighted RMS of their residuals, m
    (NaN when there are none). side_inliers: (4,) int inliers on each side of
    :data:`SIDES` (−y, +y, −x, +x). n_band_points: points within the band before the fit.
    coarse_score: the coarse search's best score (NaN for ``track``). iterations:
    Gauss-Newton iterations run. With the image (:mod:`ipm_eval.perception.rim_edges`):
    edge_side_inliers: (4,) int edge inliers on the found edges of each side;
    n_edge_inliers: all edge inliers; edge_rms_px: their RMS distance from the prediction,
    px (NaN when there are none); n_edge_samples: the edge samples in the image;
    edge_sides_missed: (4,) bool the sides whose edges were in view and not found
    (:meth:`~ipm_eval.perception.rim_edges.EdgeEquations.sides_missed`), which do not count
    as seen whatever their points.
    """

    T_cam_cart: np.ndarray | None
    ok: bool
    reason: FitReason
    n_inliers: int
    rms_residual_m: float
    side_inliers: tuple[int, int, int, int]
    n_band_points: int
    coarse_score: float = math.nan
    iterations: int = 0
    edge_side_inliers: tuple[int, int, int, int] = (0, 0, 0, 0)
    n_edge_inliers: int = 0
    edge_rms_px: float = math.nan
    n_edge_samples: int = 0
    edge_sides_missed: tuple[bool, bool, bool, bool] = (False, False, False, False)


def fit_rim(
    points_cam: np.ndarray,
    cart: CartSpec,
    T_cam_cart_prior: np.ndarray,
    search: Search,
    depth_noise_per_m: float = 0.0,
    left_grey: np.ndarray | None = None,
    stereo: StereoCamera | None = None,
) -> RimFit:
    """Fit the cart's rim ring to left-camera-frame points and, given the left image, to
    the rim's edges in it (module docstring).

    points_cam: (n, 3) float m, OpenCV axes (:func:`rim_points`). T_cam_cart_prior: (4, 4)
    float prior cart pose in the camera frame, m: the GNSS hint (``acquire``: within
    :data:`ACQUIRE_RADIUS_M` and :data:`ACQUIRE_YAW_RANGE_DEG`, any pitch and roll the
    band holds) or the previous estimate (``track``: within the first tracking gate).
    depth_noise_per_m: σ_Z / Z², 1/m (:func:`stereo_depth_noise_per_m`); 0 weighs every
    point by the floor :data:`POINT_SIGMA_M` alone. left_grey: (H, W) uint8 grey left
    image of ``stereo`` (the rectified rig the points come from); both or neither. With
    them the edges are used whenever the prior puts the camera above the rim plane
    (:func:`~ipm_eval.perception.rim_edges.camera_above_rim`).
    """
    pts = _check_points(points_cam)
    T_prior = _check_pose(T_cam_cart_prior, "T_cam_cart_prior")
    if search not in ("acquire", "track"):
        raise ValueError(f"search must be 'acquire' or 'track', got {search!r}")
    if not (math.isfinite(depth_noise_per_m) and depth_noise_per_m >= 0.0):
        raise ValueError(
            f"depth_noise_per_m must be a finite value >= 0, got {depth_noise_per_m!r}"
        )
    if (left_grey is None) != (stereo is None):
        raise ValueError(
            "left_grey and stereo must be given together (the left image and its rig), "
            f"got left_grey {'None' if left_grey is None else 'set'} and stereo "
            f"{'None' if stereo is None else 'set'}"
        )
    image = None
    if left_grey is not None and stereo is not None:
        image = RimImage.from_rig(left_grey, stereo)
        if not camera_above_rim(T_prior, cart):
            image = None
    acquire = search == "acquire"
    band = ACQUIRE_BAND_M if acquire else TRACK_BAND_M
    first = 0 if acquire else TRACK_FIRST_GATE
    margin = (ACQUIRE_RADIUS_M if acquire else 0.0) + GATES_M[first]
    q, depth = ring_band_points(pts, cart, T_prior, band, margin)
    n_band = len(q)
    if n_band < MIN_RIM_POINTS and image is None:
        return RimFit(None, False, "too_few_rim_points", 0, math.nan, (0, 0, 0, 0), n_band)
    sigma = np.sqrt(POINT_SIGMA_M**2 + (depth_noise_per_m * depth * depth) ** 2)
    if not acquire:
        return _fit_from(q, sigma, T_prior, math.nan, cart, first, image, n_band)
    weights = np.ones(n_band)
    coarse = q
    if image is not None:
        on_plane, _ = ring_band_points(
            rim_plane_edge_points(image, T_prior, cart), cart, T_prior, band, margin
        )
        coarse = np.concatenate([q, on_plane])
        weights = np.concatenate([weights, np.full(len(on_plane), EDGE_COARSE_WEIGHT)])
    if not len(coarse):
        return _fit_from(q, sigma, T_prior, math.nan, cart, first, image, n_band)
    candidates = _coarse_search(
        coarse, cart, weights, 1 if image is None else ACQUIRE_EDGE_CANDIDATES
    )
    fits = [
        _fit_from(_apply(_inverse(D), q), sigma, T_prior @ D, score, cart, first, image, n_band)
        for D, score in candidates
    ]
    return max(fits, key=lambda f: (f.ok, f.n_edge_inliers, f.n_inliers))


def _fit_from(
    q: np.ndarray,
    sigma: np.ndarray,
    T: np.ndarray,
    score: float,
    cart: CartSpec,
    first: int,
    image: RimImage | None,
    n_band: int,
) -> RimFit:
    """The fit refined from the pose ``T`` (the band points ``q`` in its cart frame, their
    σ ``sigma``), from stage ``first``, with the image's edges when ``image`` is set."""
    edge_term = None if image is None else _EdgeTerm(image, T, cart)
    if edge_term is None:
        E, iterations = _refine(q, sigma, cart, first)
    else:
        joined = max(first, EDGE_LED_POINTS_FROM_STAGE)
        E, led = _refine(q[:0], sigma[:0], cart, first, edge_term, stop_stage=joined)
        E, iterations = _refine(q, sigma, cart, joined, edge_term, E)
        iterations += led
    last = len(GATES_M) - 1
    _, _, counts, sum_wr2, sum_w = _accumulate(
        q,
        sigma,
        _inverse(E),
        _geometry(cart),
        GATES_M[last],
        HEIGHT_GATES_M[last],
        True,
    )
    T = T @ E
    sides = (int(counts[0]), int(counts[1]), int(counts[2]), int(counts[3]))
    n_in = int(counts.sum())
    rms = math.sqrt(sum_wr2 / sum_w) if sum_w > 0.0 else math.nan
    if edge_term is None:
        reason = _reason(n_in, sides, rms)
        return RimFit(T, reason == "ok", reason, n_in, rms, sides, n_band, score, iterations)
    eq = edge_term.equations(E, last)
    edge_sides = eq.side_inliers()
    edge_rms = math.sqrt(eq.sum_r2_px2 / eq.n_inliers) if eq.n_inliers else math.nan
    missed = eq.sides_missed()
    reason = _reason(n_in, sides, rms, edge_sides, eq.n_inliers, edge_rms, missed)
    return RimFit(
        T,
        reason == "ok",
        reason,
        n_in,
        rms,
        sides,
        n_band,
        score,
        iterations,
        edge_sides,
        eq.n_inliers,
        edge_rms,
        int(eq.edge_samples.sum()),
        missed,
    )


def _reason(
    n_inliers: int,
    sides: tuple[int, int, int, int],
    rms: float,
    edge_sides: tuple[int, int, int, int] = (0, 0, 0, 0),
    n_edge_inliers: int = 0,
    edge_rms_px: float = math.nan,
    missed: tuple[bool, bool, bool, bool] = (False, False, False, False),
) -> FitReason:
    if n_inliers < MIN_RIM_POINTS and n_edge_inliers < MIN_EDGE_INLIERS:
        return "too_few_rim_points"
    seen = [
        (s >= MIN_SIDE_INLIERS or e >= MIN_SIDE_EDGE_INLIERS) and not m
        for s, e, m in zip(sides, edge_sides, missed, strict=True)
    ]
    if not (seen[0] or seen[1]):
        return "long_sides_not_seen"
    if not (seen[0] and seen[1]):
        return "one_long_side"
    if not (seen[2] or seen[3]):
        return "ends_not_seen"
    if n_inliers >= MIN_SIDE_INLIERS and not rms <= MAX_RMS_RESIDUAL_M:
        return "residual"
    if n_edge_inliers >= MIN_EDGE_INLIERS and not edge_rms_px <= MAX_EDGE_RMS_PX:
        return "edge_residual"
    return "ok"


@dataclass
class _EdgeTerm:
    """The rim's edges in the image for one fit: the image, the pose ``T`` whose offset E
    the Gauss-Newton refines (the fit being ``T @ E``) and the edges' polarity, measured
    at the first stage (:mod:`ipm_eval.perception.rim_edges`)."""

    image: RimImage
    T: np.ndarray
    cart: CartSpec
    polarity: np.ndarray | None = None

    def equations(self, E: np.ndarray, stage: int) -> EdgeEquations:
        """The edge normal equations at the pose ``T @ E`` with the search of ``stage``."""
        M = self.T @ E
        samples = edge_samples(self.image, M, self.cart)
        range_px = SEARCH_RANGES_PX[stage]
        if self.polarity is None:
            _, signed, found = search_edges(
                self.image, samples, range_px, np.zeros(len(EDGES)), False
            )
            self.polarity = edge_polarity(samples, signed, found)
        offset, _, found = search_edges(
            self.image, samples, range_px, self.polarity, stage >= NEAREST_FROM_STAGE
        )
        return edge_normal_equations(
            samples, offset, found, M, self.image, range_px, EDGE_SIGMAS_PX[stage]
        )


def _coarse_search(
    q: np.ndarray, cart: CartSpec, weights: np.ndarray | None = None, n_candidates: int = 1
) -> list[tuple[np.ndarray, float]]:
    """The best (yaw, x, y) offsets of the ring against the band points ``q`` (prior cart
    frame), each point counted with its weight (default 1): up to ``n_candidates`` of
    (the (4, 4) float64 offset D, the candidate being ``T_prior @ D``; its score), best
    first, each at least :data:`CANDIDATE_SEPARATION_M` or :data:`CANDIDATE_SEPARATION_DEG`
    from the better ones."""
    from scipy.signal import fftconvolve

    c = COARSE_CELL_M
    w = rim_top_width_m(cart)
    hx, hy = 0.5 * cart.length_m, 0.5 * cart.width_m
    reach = w + COARSE_TOLERANCE_M + GUARD_WIDTH_M
    kx, ky = math.ceil((hx + reach) / c), math.ceil((hy + reach) / c)
    X = np.arange(-kx, kx + 1) * c
    Y = np.arange(-ky, ky + 1) * c
    ax, ay = np.abs(X)[:, None], np.abs(Y)[None, :]
    outer = (ax <= hx + w + COARSE_TOLERANCE_M) & (ay <= hy + w + COARSE_TOLERANCE_M)
    inner = (ax < hx - COARSE_TOLERANCE_M) & (ay < hy - COARSE_TOLERANCE_M)
    guard = (ax <= hx + reach) & (ay <= hy + reach) & ~outer
    kernel = np.where(outer & ~inner, 1.0, 0.0) - GUARD_WEIGHT * guard
    flipped = kernel[::-1, ::-1]
    r = math.ceil(ACQUIRE_RADIUS_M / c)
    ax_cells, ay_cells = kx + r, ky + r
    n_yaw = round(ACQUIRE_YAW_RANGE_DEG / ACQUIRE_YAW_STEP_DEG)
    peaks: list[tuple[float, float, float, float]] = []
    suppress = math.ceil(CANDIDATE_SEPARATION_M / c)
    for k in range(-n_yaw, n_yaw + 1):
        theta = math.radians(k * ACQUIRE_YAW_STEP_DEG)
        ct, st = math.cos(theta), math.sin(theta)
        # p' = Rz(−θ) p; the score at offset t' is Σ kernel(p' − t').
        xr = ct * q[:, 0] + st * q[:, 1]
        yr = -st * q[:, 0] + ct * q[:, 1]
        i = np.rint(xr / c).astype(np.int64) + ax_cells
        j = np.rint(yr / c).astype(np.int64) + ay_cells
        keep = (i >= 0) & (i <= 2 * ax_cells) & (j >= 0) & (j <= 2 * ay_cells)
        raster = np.zeros((2 * ax_cells + 1, 2 * ay_cells + 1))
        np.add.at(raster, (i[keep], j[keep]), 1.0 if weights is None else weights[keep])
        scores = fftconvolve(raster, flipped, mode="valid")
        for _ in range(n_candidates):
            a, b = np.unravel_index(int(np.argmax(scores)), scores.shape)
            if not np.isfinite(scores[a, b]):
                break
            ox, oy = float(a - r) * c, float(b - r) * c
            peaks.append((float(scores[a, b]), theta, ct * ox - st * oy, st * ox + ct * oy))
            scores[
                max(a - suppress, 0) : a + suppress + 1, max(b - suppress, 0) : b + suppress + 1
            ] = -math.inf
    peaks.sort(key=lambda p: -p[0])  # stable: among equal scores the first yaw, then row
    chosen: list[tuple[float, float, float, float]] = []
    for p in peaks:
        if all(
            math.hypot(p[2] - o[2], p[3] - o[3]) >= CANDIDATE_SEPARATION_M
            or abs(math.degrees(p[1] - o[1])) >= CANDIDATE_SEPARATION_DEG
            for o in chosen
        ):
            chosen.append(p)
        if len(chosen) == n_candidates:
            break
    out = []
    for score, theta, tx, ty in chosen:
        D = np.eye(4)
        ct, st = math.cos(theta), math.sin(theta)
        D[:2, :2] = [[ct, -st], [st, ct]]
        D[:2, 3] = (tx, ty)
        out.append((D, score))
    return out


@numba.njit(cache=True)
def _accumulate(
    q0: np.ndarray,
    sigma: np.ndarray,
    E_inv: np.ndarray,
    geometry: np.ndarray,
    gate_m: float,
    gate_z_m: float,
    on_strip: bool,
    max_inside_m: float = math.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """One pass of the Gauss-Newton over the points ``q0`` (cart frame of the pose before
    the offset E), moved by ``E_inv``: the normal equations (H (6, 6), g (6,)) of the
    perturbation T ← T @ exp(ξ), ξ = (t, ω) (a point moves to q − t − ω × q), the inliers
    per side (5,: :data:`SIDES` and the corners), Σ w r² and Σ w of the inliers' residuals
    with the noise weights w = 1/σ².

    geometry: (4,) float64 L/2, W/2, wall-top width, rim height, m. A point belongs to the
    nearest side (to the centre line of its wall top); points in the corner squares to
    none. Its lateral residual is to that centre line or, with ``on_strip``, its distance
    from the wall top (0 on it; such a point adds nothing to the lateral fit), and its
    height residual to the rim plane. It is an
    inlier within its gates: ``gate_m`` / ``gate_z_m`` or :data:`GATE_SIGMAS` of its σ
    when larger, at most :data:`MAX_GATE_M` (or the height gate when larger). Points more
    than ``max_inside_m`` inside the interior are left out (grain at rim height).
    """
    hx, hy, w, rim = geometry[0], geometry[1], geometry[2], geometry[3]
    H = np.zeros((6, 6))
    g = np.zeros(6)
    counts = np.zeros(5, dtype=np.int64)
    sum_wr2 = 0.0
    sum_w = 0.0
    J = np.empty(6)
    Jz = np.empty(6)
    for i in range(q0.shape[0]):
        x0, y0, z0 = q0[i, 0], q0[i, 1], q0[i, 2]
        x = E_inv[0, 0] * x0 + E_inv[0, 1] * y0 + E_inv[0, 2] * z0 + E_inv[0, 3]
        y = E_inv[1, 0] * x0 + E_inv[1, 1] * y0 + E_inv[1, 2] * z0 + E_inv[1, 3]
        z = E_inv[2, 0] * x0 + E_inv[2, 1] * y0 + E_inv[2, 2] * z0 + E_inv[2, 3]
        ax, ay = abs(x), abs(y)
        if ax > hx and ay > hy:
            continue
        long_side = abs(ay - hy - 0.5 * w) <= abs(ax - hx - 0.5 * w)
        a = ay if long_side else ax
        inner = hy if long_side else hx
        if a < inner - max_inside_m:
            continue
        if not on_strip:
            r = a - inner - 0.5 * w
        elif a < inner:
            r = a - inner
        elif a > inner + w:
            r = a - inner - w
        else:
            r = 0.0
        rz = z - rim
        s = sigma[i]
        spread = GATE_SIGMAS * s
        gate = min(max(gate_m, spread), MAX_GATE_M)
        gate_z = min(max(gate_z_m, spread), max(MAX_GATE_M, gate_z_m))
        if abs(r) > gate or abs(rz) > gate_z:
            continue
        if long_side:
            side = 0 if y < 0.0 else 1
            sign = -1.0 if y < 0.0 else 1.0
            # d q_y / dξ = (0, −1, 0, z, 0, −x)
            J[0], J[1], J[2], J[3], J[4], J[5] = 0.0, -sign, 0.0, sign * z, 0.0, -sign * x
        else:
            side = 2 if x < 0.0 else 3
            sign = -1.0 if x < 0.0 else 1.0
            # d q_x / dξ = (−1, 0, 0, 0, −z, y)
            J[0], J[1], J[2], J[3], J[4], J[5] = -sign, 0.0, 0.0, 0.0, -sign * z, sign * y
        # d q_z / dξ = (0, 0, −1, −y, x, 0)
        Jz[0], Jz[1], Jz[2], Jz[3], Jz[4], Jz[5] = 0.0, 0.0, -1.0, -y, x, 0.0
        counts[side] += 1
        w_noise = 1.0 / (s * s)
        sum_wr2 += w_noise * (r * r + rz * rz)
        sum_w += 2.0 * w_noise
        u = abs(r) / s
        w_lat = (
            w_noise * (1.0 if u <= HUBER_K else HUBER_K / u) if r != 0.0 or not on_strip else 0.0
        )
        u = abs(rz) / s
        w_z = w_noise * (1.0 if u <= HUBER_K else HUBER_K / u)
        for j in range(6):
            g[j] += w_lat * r * J[j] + w_z * rz * Jz[j]
            for k in range(j, 6):
                H[j, k] += w_lat * J[j] * J[k] + w_z * Jz[j] * Jz[k]
    for j in range(6):
        for k in range(j):
            H[j, k] = H[k, j]
    return H, g, counts, sum_wr2, sum_w


def _geometry(cart: CartSpec) -> np.ndarray:
    return np.array([0.5 * cart.length_m, 0.5 * cart.width_m, rim_top_width_m(cart), cart.rim_z_m])


def _refine(
    q0: np.ndarray,
    sigma: np.ndarray,
    cart: CartSpec,
    first_stage: int,
    edges: _EdgeTerm | None = None,
    start: np.ndarray | None = None,
    stop_stage: int = len(GATES_M),
) -> tuple[np.ndarray, int]:
    """Robust Gauss-Newton: the (4, 4) offset E of the pose (the fit being ``T @ E``) that
    brings the points ``q0`` (cart frame of T) onto the wall tops and, with ``edges``, the
    rim's edges onto those found in the image, and the iterations run. The stages before
    the last fit the wall tops' centre lines (one minimum, within a few cm of the strips);
    the last fits the strips themselves. Each stage searches the edges within its range of
    ``rim_edges.SEARCH_RANGES_PX``. start: the offset to start from (default identity);
    stop_stage: the stages run are ``first_stage`` to ``stop_stage − 1``."""
    geometry = _geometry(cart)
    E = np.eye(4) if start is None else start
    iterations = 0
    last = len(GATES_M) - 1
    for stage in range(first_stage, stop_stage):
        for _ in range(ITERATIONS_PER_STAGE):
            H, g, counts, _, _ = _accumulate(
                q0,
                sigma,
                _inverse(E),
                geometry,
                GATES_M[stage],
                HEIGHT_GATES_M[stage],
                stage == last,
                MAX_INSIDE_M,
            )
            used = int(counts[:4].sum())
            if edges is not None:
                eq = edges.equations(E, stage)
                H, g = H + eq.H, g + eq.g
                used += eq.n_inliers
            if used < 6:
                return E, iterations
            H = H + RIDGE * max(float(np.max(np.diag(H))), 1e-300) * np.eye(6)
            xi = -np.linalg.solve(H, g)
            iterations += 1
            E = E @ _exp(xi)
            if np.max(np.abs(xi)) < CONVERGED_STEP:
                break
    return E, iterations


def _exp(xi: np.ndarray) -> np.ndarray:
    """The rigid transform of ξ = (t, ω): rotation by Rodrigues' formula, then t."""
    T = np.eye(4)
    w = xi[3:]
    angle = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if angle < 1e-12:
        R = np.eye(3) + K
    else:
        R = np.eye(3) + math.sin(angle) / angle * K + (1.0 - math.cos(angle)) / angle**2 * K @ K
    T[:3, :3] = R
    T[:3, 3] = xi[:3]
    return T


def _apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def _inverse(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _check_points(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(
            f"points_cam must be an (n, 3) array of camera-frame points, got shape {p.shape}"
        )
    return np.ascontiguousarray(p)


def _check_pose(T: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(T, dtype=np.float64)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite (4, 4) pose, got shape {a.shape}")
    return np.ascontiguousarray(a)


def pose_difference(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(translation m, yaw deg) between two cart poses in one camera frame: the cart
    origin's displacement and the rotation about the cart's z axis of ``T_a⁻¹ T_b``."""
    D = _inverse(_check_pose(T_a, "T_a")) @ _check_pose(T_b, "T_b")
    yaw = math.degrees(math.atan2(D[1, 0], D[0, 0]))
    return float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3])), abs(yaw)


# -- the tracker ----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TrackResult:
    """One :meth:`RimTracker.update`: the state after it, the fit (None when there was no
    prior to fit from), the pose the tracker reports (None unless the state is
    ``track``) and what happened (:data:`TrackEvent`)."""

    state: TrackState
    fit: RimFit | None
    T_cam_cart: np.ndarray | None
    event: TrackEvent


@dataclass
class RimTracker:
    """The rim's pose from frame to frame.

    Rules of :meth:`update`:

    - It starts in ``acquire``: the prior is the hint, and the fit searches widely
      (:func:`fit_rim` ``"acquire"``). A good fit moves to ``track`` (event
      ``acquired``); a failed one stays in ``acquire``.
    - In ``track`` the prior is the previous estimate (the hint is not used) and the fit
      is cheap (``"track"``). A failed fit moves to ``lost`` (event ``fit_failed``); a good
      fit whose pose moved from the track by more than the vehicles can in ``dt_s``
      (:data:`MAX_RELATIVE_SPEED_MPS` · dt + :data:`JUMP_SLACK_M` of translation, or
      :data:`MAX_YAW_RATE_DEG_S` · dt + :data:`JUMP_SLACK_DEG` of yaw) is rejected and
      moves to ``lost`` (event ``jump``); otherwise it stays in ``track`` (``tracked``).
    - In ``lost`` each frame re-acquires from the last track and from the hint (when
      either exists; the hint's search only when it lies farther than
      :data:`PRIOR_OVERLAP` of the search's range from the last track), keeping the good
      fit with the most inliers; a good fit moves to ``track`` (``acquired``).
    - Without a hint and a last track there is nothing to fit from: event ``no_prior``,
      the state is kept.
    - The reported pose is the fit's only in ``track``; otherwise None (the IPM reports
      ``not_ready``, reason ``cart_lost``).

    :meth:`reset` forgets the track and returns to ``acquire``.
    depth_noise_per_m: as for :func:`fit_rim`.
    """

    depth_noise_per_m: float = 0.0
    state: TrackState = field(default="acquire", init=False)
    last_T_cam_cart: np.ndarray | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.depth_noise_per_m) and self.depth_noise_per_m >= 0.0):
            raise ValueError(
                f"depth_noise_per_m must be a finite value >= 0, got {self.depth_noise_per_m!r}"
            )

    def reset(self) -> None:
        """Forget the track: state ``acquire``, no last pose."""
        self.state = "acquire"
        self.last_T_cam_cart = None

    def update(
        self,
        points_cam: np.ndarray,
        cart: CartSpec,
        hint_T_cam_cart: np.ndarray | None,
        dt_s: float,
        left_grey: np.ndarray | None = None,
        stereo: StereoCamera | None = None,
    ) -> TrackResult:
        """One frame (class docstring). points_cam: (n, 3) float m, left camera frame.
        hint_T_cam_cart: (4, 4) float GNSS hint of the cart pose in the camera frame, m,
        or None. dt_s: time since the previous frame, s (>= 0). left_grey, stereo: the
        frame's (H, W) uint8 grey left image and its rig, for the rim's edges (both or
        neither, as for :func:`fit_rim`)."""
        pts = _check_points(points_cam)
        hint = None if hint_T_cam_cart is None else _check_pose(hint_T_cam_cart, "hint_T_cam_cart")
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be a finite time >= 0 s, got {dt_s!r}")
        if self.state == "track":
            assert self.last_T_cam_cart is not None
            fit = fit_rim(
                pts,
                cart,
                self.last_T_cam_cart,
                "track",
                self.depth_noise_per_m,
                left_grey,
                stereo,
            )
            if not fit.ok or fit.T_cam_cart is None:
                self.state = "lost"
                return TrackResult("lost", fit, None, "fit_failed")
            moved_m, yaw_deg = pose_difference(self.last_T_cam_cart, fit.T_cam_cart)
            if (
                moved_m > MAX_RELATIVE_SPEED_MPS * dt_s + JUMP_SLACK_M
                or yaw_deg > MAX_YAW_RATE_DEG_S * dt_s + JUMP_SLACK_DEG
            ):
                self.state = "lost"
                return TrackResult("lost", fit, None, "jump")
            self.last_T_cam_cart = fit.T_cam_cart
            return TrackResult("track", fit, fit.T_cam_cart, "tracked")
        priors = [T for T in (self.last_T_cam_cart, hint) if T is not None]
        if len(priors) == 2:
            moved_m, yaw_deg = pose_difference(priors[0], priors[1])
            if moved_m <= PRIOR_OVERLAP * ACQUIRE_RADIUS_M and (
                yaw_deg <= PRIOR_OVERLAP * ACQUIRE_YAW_RANGE_DEG
            ):
                priors = priors[:1]  # the last track's search covers the hint's
        if not priors:
            return TrackResult(self.state, None, None, "no_prior")
        fits = [
            fit_rim(pts, cart, T, "acquire", self.depth_noise_per_m, left_grey, stereo)
            for T in priors
        ]
        good = [f for f in fits if f.ok and f.T_cam_cart is not None]
        if not good:
            return TrackResult(self.state, fits[0], None, "fit_failed")
        best = max(good, key=lambda f: f.n_inliers)
        self.state = "track"
        self.last_T_cam_cart = best.T_cam_cart
        return TrackResult("track", best, best.T_cam_cart, "acquired")
