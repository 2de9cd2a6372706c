"""Motion blur over a camera's exposure: the scene integrated over the time the sensor
collects light, from the camera's motion relative to what it sees (the vehicles' speed
difference, the cart's swing on its hitch, the auger's vibration, pitch and roll on rough
ground). Two methods sit behind :class:`scenes.imaging.MotionBlurSpec`:

``subframes`` (exact as the count grows)
    The exposure [t − e/2, t + e/2] is cut into N equal slices and the scene is rendered
    at each slice's midpoint (:func:`subframe_offsets`, with
    :func:`scenes.world.world_after`); the blurred linear radiance is their mean
    (:func:`mean_radiance`). A point crossing the image at constant speed v px over the
    exposure is spread over N copies v/N px apart, so the error against the continuous
    blur falls as v/N (as (v/N)² on smooth texture). N renders. Each sub-frame is what the
    renderer draws at its instant, so the sub-frames also hold what it changes between
    instants beyond motion: the stream's and the dust's particles are drawn anew for each
    (:mod:`render.particles` seeds them per millisecond), and procedural textures are
    anchored in the world (:mod:`render.shaders`), so on the moving cart the grain's
    texture slides over its surface from one sub-frame to the next.

``velocity`` (cheap)
    One render at t and its depth and labels. Each pixel's point is moved over the
    exposure (:func:`image_motion`): it is back-projected with its depth into the camera
    frame at t, carried by the body its label belongs to (cart, grain and stream with the
    cart; combine with the combine; the auger with its tube, which swings about its pivot;
    the tractor with the tractor; ground, crop and dust stay in the world), and projected
    with the camera at t − e/2 and at t + e/2 (:class:`MotionFrame`). A pixel without
    depth (sky, or nothing hit) looks at a direction at infinity: only the camera's
    rotation moves it. The pixel's value is then the mean of ``taps`` bilinear samples of
    the one render along that image segment (:func:`blur_along`; fewer on a segment so
    short that they would lie closer than :data:`MAX_TAP_SPACING_PX`).

Approximations of ``velocity``, against the exact integral:

- a single layer: a pixel only ever shows what the render at t shows near it, so what a
  moving edge uncovers during the exposure (disocclusion) is filled with the nearest
  surface drawn at t, and a foreground edge does not smear over the background beside it;
- the motion field is taken as locally uniform: pixel p at time t' shows the point whose
  image at t' is p, taken as the point at 2p − u(t') at t (u(t') the image of p's own point
  at t'), which is exact for a uniform image motion;
- the segment is straight: each point's image moves linearly from u(t − e/2) to
  u(t + e/2), so a vibration whose period is near the exposure (a back-and-forth within
  one frame) is blurred along its chord;
- shading moves with the surface it lies on: a shadow cast by another body (the auger's,
  the stream's) and a specular highlight are carried with the grain or ground under them;
- the stream is carried with the cart and the dust stays in the world: their particles'
  own fall and drift are not followed;
- a point that lies behind the camera (or within :data:`MIN_FORWARD` of its image plane's
  horizon) at one end of the exposure is held at its pixel for that half;
- samples outside the image take the nearest border pixel.

Both methods keep the render's ground truth untouched: depth and labels are those of the
instant t. Everything here is float32 out, and no NaN leaves a function: radiance is
checked on the way in (NaN and negative values raise), and +inf is carried as
:data:`RADIANCE_CEILING`, which saturates every sensor as +inf does.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numba
import numpy as np

from render.geometry import Label
from scenes.world import WorldState
from sensors.camera import PinholeCamera
from sensors.exposure import check_radiance

#: Largest radiance the blur carries, renderer units (chosen: +inf is replaced by it so
#: that bilinear weights never meet inf · 0; it saturates any allowed sensor, since even
#: 1 photon per radiance-second over 1e-6 s makes 1e24 photons of it, and 64 taps of it
#: still sum well inside float32).
RADIANCE_CEILING = 1e30

#: A point or direction projects only while its camera-frame z is at least this fraction
#: of its distance (chosen: beyond 89.94° off the optical axis the image point lies more
#: than 1000 focal lengths out, far outside any allowed image, so holding it at its pixel
#: loses nothing a sample clamped to the border would keep).
MIN_FORWARD = 1e-3

#: Samples of the velocity blur lie no closer than this along a pixel's image motion, px,
#: so a segment shorter than ``taps`` times it gets fewer than ``taps`` samples (chosen:
#: half a pixel, the sampling interval that resolves the finest detail a pixel grid holds;
#: closer samples of the bilinear interpolant change the mean by far less than the
#: single-layer approximation errs, and the blur's cost then follows the motion: a still
#: pixel costs one sample).
MAX_TAP_SPACING_PX = 0.5

#: How many label ids a body-pose table has (one row per :class:`render.geometry.Label`).
LABEL_COUNT = len(Label)

#: The labels that move with the cart, the combine, the auger tube and the tractor; every
#: other label (sky, ground, crop, dust) stays in the world frame.
_CART_LABELS = (Label.CART, Label.GRAIN, Label.GRAIN_STREAM)
_COMBINE_LABELS = (Label.COMBINE,)
_AUGER_LABELS = (Label.AUGER,)
_TRACTOR_LABELS = (Label.TRACTOR,)

#: Sine of the angle between the auger tube and the combine's vertical below which the
#: tube's frame takes the combine's orientation (chosen: that of
#: sensors.mounts._VERTICAL_TUBE_SIN, where "underneath" stops being defined).
_VERTICAL_TUBE_SIN = 1e-6


def subframe_offsets(exposure_s: float, count: int) -> np.ndarray:
    """(count,) float64 times of the sub-frames relative to the frame time, s: the
    midpoints of ``count`` equal slices of [−e/2, e/2] for an exposure of ``exposure_s``
    (symmetric about 0, ``exposure_s / count`` apart)."""
    if not (math.isfinite(exposure_s) and exposure_s >= 0.0):
        raise ValueError(f"exposure_s must be a finite time >= 0 s, got {exposure_s!r}")
    if not (isinstance(count, int | np.integer) and count >= 1):
        raise ValueError(f"count must be a whole number of sub-frames >= 1, got {count!r}")
    k = np.arange(int(count), dtype=np.float64)
    return exposure_s * ((k + 0.5) / int(count) - 0.5)


class RadianceMean:
    """A running mean of linear radiance images of one shape (:func:`mean_radiance`):
    :meth:`add` each, then :meth:`mean`. Sums in float64 in the order added; each image is
    read at once, so it may be a renderer's readback buffer that the next render
    overwrites."""

    def __init__(self) -> None:
        self._total: np.ndarray | None = None
        self._count = 0

    def add(self, radiance: np.ndarray) -> None:
        """Add one (H, W, 3) image, renderer units (>= 0; +inf saturates and stays +inf;
        NaN raises)."""
        arr = check_radiance(radiance, "sub-frame radiance")
        if arr.ndim != 3 or arr.shape[2] != 3:
            raise ValueError(f"sub-frame radiance must have shape (H, W, 3), got {arr.shape}")
        if self._total is None:
            self._total = arr.astype(np.float64)
        elif arr.shape != self._total.shape:
            raise ValueError(
                f"sub-frames must share one shape, got {arr.shape} after {self._total.shape}"
            )
        else:
            self._total += arr
        self._count += 1

    def mean(self) -> np.ndarray:
        """(H, W, 3) float32 mean of the images added."""
        if self._total is None:
            raise ValueError("a radiance mean needs at least one sub-frame, got none")
        return (self._total / self._count).astype(np.float32)


def mean_radiance(frames: Iterable[np.ndarray]) -> np.ndarray:
    """(H, W, 3) float32 mean of the linear radiance images ``frames`` (all (H, W, 3),
    renderer units, >= 0; +inf saturates and stays +inf), summed in float64 in the order
    given. Each frame is read once, before the next is asked for, so ``frames`` may yield
    a renderer's readback buffer that the next render overwrites."""
    mean = RadianceMean()
    for frame in frames:
        mean.add(frame)
    return mean.mean()


def _auger_pose(world: WorldState) -> np.ndarray:
    """(4, 4) float64 pose of the auger tube: origin at the pivot, x along the tube to the
    boot, z the combine's up without its along-tube part, y = z × x (the frame an auger
    mount rides in; the combine's orientation if the tube is vertical)."""
    pivot = np.asarray(world.auger_pivot_world_m, dtype=np.float64)
    boot = np.asarray(world.boot_world_m, dtype=np.float64)
    T_combine = np.asarray(world.T_world_combine, dtype=np.float64)
    T = np.eye(4)
    T[:3, 3] = pivot
    length = float(np.linalg.norm(boot - pivot))
    if not length > 0.0:
        T[:3, :3] = T_combine[:3, :3]
        return T
    x = (boot - pivot) / length
    up = T_combine[:3, 2]
    z = up - x * float(x @ up)
    norm = float(np.linalg.norm(z))
    if norm < _VERTICAL_TUBE_SIN:
        T[:3, :3] = T_combine[:3, :3]
        return T
    z /= norm
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    return T


def body_poses(world: WorldState) -> np.ndarray:
    """(LABEL_COUNT, 4, 4) float64: row ``label`` is the pose (body → world) of the body a
    pixel of that :class:`render.geometry.Label` moves with in ``world`` — the cart for
    cart, grain and stream, the combine, the auger tube (:func:`_auger_pose`), the
    tractor, and the identity (the world) for sky, ground, crop and dust."""
    poses = np.tile(np.eye(4), (LABEL_COUNT, 1, 1))
    for labels, pose in (
        (_CART_LABELS, world.T_world_cart),
        (_COMBINE_LABELS, world.T_world_combine),
        (_AUGER_LABELS, _auger_pose(world)),
        (_TRACTOR_LABELS, world.T_world_tractor),
    ):
        for label in labels:
            poses[int(label)] = np.asarray(pose, dtype=np.float64)
    return poses


@dataclass(frozen=True, eq=False)
class MotionFrame:
    """A camera and the bodies of the scene at one instant of an exposure.

    Attributes
    ----------
    camera:
        The camera at that instant (its pose and intrinsics).
    body_poses:
        (LABEL_COUNT, 4, 4) float64, per label id the pose of the body its pixels move with
        (:func:`body_poses`).
    """

    camera: PinholeCamera
    body_poses: np.ndarray

    def __post_init__(self) -> None:
        poses = np.asarray(self.body_poses, dtype=np.float64)
        if poses.shape != (LABEL_COUNT, 4, 4) or not np.all(np.isfinite(poses)):
            raise ValueError(
                f"body_poses must be a finite ({LABEL_COUNT}, 4, 4) array of poses, got "
                f"shape {poses.shape}"
            )
        object.__setattr__(self, "body_poses", poses)

    @classmethod
    def of(cls, camera: PinholeCamera, world: WorldState) -> MotionFrame:
        """``camera`` with the bodies of ``world`` (the world the camera's pose is of)."""
        return cls(camera, body_poses(world))


def _intrinsics(camera: PinholeCamera) -> np.ndarray:
    return np.array([camera.fx, camera.fy, camera.cx, camera.cy, camera.skew])


def _check_frames(at: MotionFrame, start: MotionFrame, end: MotionFrame) -> tuple[int, int]:
    shape = (at.camera.height, at.camera.width)
    for name, frame in (("start", start), ("end", end)):
        if (frame.camera.height, frame.camera.width) != shape:
            raise ValueError(
                f"{name}.camera must have the image size of at.camera {shape[::-1]} px, got "
                f"{(frame.camera.width, frame.camera.height)}"
            )
    return shape


def _moves(at: MotionFrame, other: MotionFrame) -> np.ndarray:
    """(LABEL_COUNT, 3, 4) float64: per label, the map of a camera-frame point at ``at``
    to the camera frame of ``other`` after its body has moved from its pose at ``at`` to
    its pose at ``other``."""
    T_cam_world = other.camera.T_cam_world @ other.body_poses
    inverse = np.linalg.inv(at.body_poses) @ at.camera.T_world_cam
    return (T_cam_world @ inverse)[:, :3, :]


def _motion_inputs(
    depth_m: np.ndarray,
    labels: np.ndarray,
    at: MotionFrame,
    start: MotionFrame,
    end: MotionFrame,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The checked inputs of :func:`_motion_kernel`: depth (H, W) float32, labels (H, W)
    uint8, the intrinsics of ``at`` (5,), the per-label maps to the start and end camera
    frames (2, LABEL_COUNT, 3, 4) and the intrinsics of those cameras (2, 5)."""
    shape = _check_frames(at, start, end)
    depth = np.asarray(depth_m)
    if depth.shape != shape or depth.dtype.kind != "f":
        raise ValueError(
            f"depth_m must be a float {shape} array, got shape {depth.shape} dtype {depth.dtype}"
        )
    ids = np.asarray(labels)
    if ids.shape != shape or ids.dtype != np.uint8:
        raise ValueError(
            f"labels must be a uint8 {shape} array, got shape {ids.shape} dtype {ids.dtype}"
        )
    if ids.size and int(ids.max()) >= LABEL_COUNT:
        raise ValueError(f"labels must be Label ids 0 .. {LABEL_COUNT - 1}, got {int(ids.max())}")
    return (
        depth.astype(np.float32, copy=False),
        ids,
        _intrinsics(at.camera),
        np.stack([_moves(at, start), _moves(at, end)]),
        np.stack([_intrinsics(start.camera), _intrinsics(end.camera)]),
    )


def image_motion(
    depth_m: np.ndarray,
    labels: np.ndarray,
    at: MotionFrame,
    start: MotionFrame,
    end: MotionFrame,
) -> tuple[np.ndarray, np.ndarray]:
    """Where each pixel's point is at the start and at the end of the exposure.

    ``depth_m``: (H, W) float depth along the optical axis of ``at.camera``, m, NaN (or
    not > 0) where nothing was hit. ``labels``: (H, W) uint8
    :class:`render.geometry.Label` ids of the same render. ``at``: the camera and bodies
    of the render; ``start``, ``end``: those at the exposure's start and end (cameras of
    the same image size). Each pixel's point is carried by its label's body from ``at``
    to ``start`` and ``end`` and projected by that camera; a pixel without depth is a
    direction at infinity, turned by the camera's rotation alone; a point behind the
    camera (module docstring: :data:`MIN_FORWARD`) stays at its pixel. Returns
    (start_uv, end_uv), each (H, W, 2) float32 image coordinates (u, v), px, finite.
    """
    depth, ids, k_at, moves, k_to = _motion_inputs(depth_m, labels, at, start, end)
    ends = np.empty((2, *depth.shape, 2), dtype=np.float32)
    _motion_kernel(depth, ids, k_at, moves, k_to, ends)
    return ends[0], ends[1]


@numba.njit(cache=True, inline="always")
def _end_point(
    moves: np.ndarray,
    k_to: np.ndarray,
    end: int,
    depth: np.float32,
    label: np.uint8,
    x: float,
    y: float,
    u: int,
    v: int,
) -> tuple[np.float32, np.float32]:
    """Image point (u, v) at exposure end ``end`` (0 start, 1 end) of the pixel (u, v)
    whose ray in the render's camera is (x, y, 1): a point at ``depth`` moved by its
    label's map, or (no depth) a direction turned by the world's map without its
    translation; the pixel itself when the result lies behind the camera."""
    d = np.float64(depth)
    point = d > 0.0 and d < np.inf
    row = np.int64(label) if point else np.int64(0)
    scale = d if point else 1.0
    shift = 1.0 if point else 0.0
    A = moves[end, row]
    px = scale * (A[0, 0] * x + A[0, 1] * y + A[0, 2]) + shift * A[0, 3]
    py = scale * (A[1, 0] * x + A[1, 1] * y + A[1, 2]) + shift * A[1, 3]
    pz = scale * (A[2, 0] * x + A[2, 1] * y + A[2, 2]) + shift * A[2, 3]
    if pz > 0.0 and pz * pz >= MIN_FORWARD**2 * (px * px + py * py + pz * pz):
        xn, yn = px / pz, py / pz
        K = k_to[end]
        return np.float32(K[0] * xn + K[4] * yn + K[2]), np.float32(K[1] * yn + K[3])
    return np.float32(u), np.float32(v)


@numba.njit(cache=True, parallel=True, nogil=True)
def _motion_kernel(
    depth: np.ndarray,
    labels: np.ndarray,
    k_at: np.ndarray,
    moves: np.ndarray,
    k_to: np.ndarray,
    out: np.ndarray,
) -> None:
    """Fills ``out`` (2, H, W, 2) (start_uv, end_uv) for :func:`image_motion` with
    :func:`_end_point` of every pixel, ``k_at`` = (fx, fy, cx, cy, skew) of the render's
    camera. Rows run in parallel; every pixel depends on itself alone."""
    h, w = depth.shape
    fx, fy, cx, cy, skew = k_at[0], k_at[1], k_at[2], k_at[3], k_at[4]
    for v in numba.prange(h):
        y = (v - cy) / fy
        for u in range(w):
            x = (u - cx - skew * y) / fx
            for end in range(2):
                out[end, v, u, 0], out[end, v, u, 1] = _end_point(
                    moves, k_to, end, depth[v, u], labels[v, u], x, y, u, v
                )


def _carried(radiance: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 radiance checked (:func:`sensors.exposure.check_radiance`) with
    +inf carried as :data:`RADIANCE_CEILING` (a copy only then)."""
    arr = check_radiance(radiance)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"radiance must have shape (H, W, 3), got {arr.shape}")
    if arr.size and not math.isfinite(float(arr.max())):
        arr = np.minimum(arr, np.float32(RADIANCE_CEILING))
    return arr


def _check_taps(taps: int) -> int:
    if not (isinstance(taps, int | np.integer) and taps >= 1):
        raise ValueError(f"taps must be a whole number of samples >= 1, got {taps!r}")
    return int(taps)


def blur_along(
    radiance: np.ndarray, start_uv: np.ndarray, end_uv: np.ndarray, taps: int
) -> np.ndarray:
    """Each pixel's mean over the exposure from one image, along its image motion.

    ``radiance``: (H, W, 3) float linear radiance (>= 0; NaN raises, +inf is carried as
    :data:`RADIANCE_CEILING`). ``start_uv``, ``end_uv``: (H, W, 2) float image positions
    (u, v) of each pixel's point at the start and end of the exposure
    (:func:`image_motion`). Pixel p at the k-th of n instants, s_k = (k + 0.5) / n of the
    way through the exposure, shows the point at 2p − u(s_k) (module docstring),
    u(s) = (1 − s)·start + s·end; the result is the mean of the bilinear samples there,
    each sample clamped to the image (border pixels repeat). n is ``taps``, or fewer for
    a segment shorter than ``taps`` · :data:`MAX_TAP_SPACING_PX` (the fewest samples no
    further apart than that, at least one). Returns (H, W, 3) float32, finite.
    """
    arr = _carried(radiance)
    shape = arr.shape[:2]
    ends = []
    for name, uv in (("start_uv", start_uv), ("end_uv", end_uv)):
        a = np.asarray(uv)
        if a.shape != (*shape, 2) or a.dtype.kind != "f" or not np.all(np.isfinite(a)):
            raise ValueError(
                f"{name} must be a finite float ({shape[0]}, {shape[1]}, 2) array of px, "
                f"got shape {a.shape} dtype {a.dtype}"
            )
        ends.append(a.astype(np.float32, copy=False))
    out = np.empty_like(arr)
    _blur_kernel(arr, ends[0], ends[1], _check_taps(taps), out)
    return out


@numba.njit(cache=True, inline="always")
def _segment_mean(
    radiance: np.ndarray,
    u: int,
    v: int,
    u0: np.float32,
    v0: np.float32,
    u1: np.float32,
    v1: np.float32,
    taps: int,
    out: np.ndarray,
) -> tuple[int, int, int, int]:
    """Writes ``out[v, u]``: the mean of bilinear samples of ``radiance`` at 2p − u(s_k)
    (:func:`blur_along`), each clamped to the image, at most ``taps`` of them and no
    closer than :data:`MAX_TAP_SPACING_PX`. Returns the pixels the samples read: (first
    column, last column, first row, last row)."""
    h, w, _ = radiance.shape
    top_u, top_v = np.float32(w - 1), np.float32(h - 1)
    last_u, last_v = max(w - 2, 0), max(h - 2, 0)
    zero, one = np.float32(0.0), np.float32(1.0)
    # the sample at s runs from 2p − start (s = 0) to 2p − end (s = 1)
    au = np.float32(2 * u) - u0
    av = np.float32(2 * v) - v0
    du, dv = u0 - u1, v0 - v1
    length = math.sqrt(np.float64(du) * du + np.float64(dv) * dv)
    n = min(taps, max(1, math.ceil(length / MAX_TAP_SPACING_PX)))
    inv = np.float32(1.0 / n)
    r = g = b = zero
    lo_u, hi_u, lo_v, hi_v = w, -1, h, -1
    for k in range(n):
        s = (np.float32(k) + np.float32(0.5)) * inv
        su = min(max(au + s * du, zero), top_u)
        sv = min(max(av + s * dv, zero), top_v)
        iu, iv = min(int(su), last_u), min(int(sv), last_v)
        ju, jv = min(iu + 1, w - 1), min(iv + 1, h - 1)
        lo_u, hi_u = min(lo_u, iu), max(hi_u, ju)
        lo_v, hi_v = min(lo_v, iv), max(hi_v, jv)
        fu, fv = su - np.float32(iu), sv - np.float32(iv)
        w00, w01 = (one - fu) * (one - fv), fu * (one - fv)
        w10, w11 = (one - fu) * fv, fu * fv
        r += (
            w00 * radiance[iv, iu, 0]
            + w01 * radiance[iv, ju, 0]
            + w10 * radiance[jv, iu, 0]
            + w11 * radiance[jv, ju, 0]
        )
        g += (
            w00 * radiance[iv, iu, 1]
            + w01 * radiance[iv, ju, 1]
            + w10 * radiance[jv, iu, 1]
            + w11 * radiance[jv, ju, 1]
        )
        b += (
            w00 * radiance[iv, iu, 2]
            + w01 * radiance[iv, ju, 2]
            + w10 * radiance[jv, iu, 2]
            + w11 * radiance[jv, ju, 2]
        )
    out[v, u, 0], out[v, u, 1], out[v, u, 2] = r * inv, g * inv, b * inv
    return lo_u, hi_u, lo_v, hi_v


@numba.njit(cache=True, parallel=True, nogil=True)
def _blur_kernel(
    radiance: np.ndarray, start_uv: np.ndarray, end_uv: np.ndarray, taps: int, out: np.ndarray
) -> None:
    """Fills ``out`` for :func:`blur_along`. Rows run in parallel; every pixel depends on
    the input alone, so the result does not depend on the thread count."""
    h, w, _ = radiance.shape
    for v in numba.prange(h):
        for u in range(w):
            _segment_mean(
                radiance,
                u,
                v,
                start_uv[v, u, 0],
                start_uv[v, u, 1],
                end_uv[v, u, 0],
                end_uv[v, u, 1],
                taps,
                out,
            )


@numba.njit(cache=True, parallel=True, nogil=True)
def _velocity_kernel(
    radiance: np.ndarray,
    depth: np.ndarray,
    labels: np.ndarray,
    k_at: np.ndarray,
    moves: np.ndarray,
    k_to: np.ndarray,
    taps: int,
    region: np.ndarray,
    out: np.ndarray,
    reach: np.ndarray,
) -> None:
    """:func:`_motion_kernel` and :func:`_blur_kernel` in one pass (no image of motion in
    between; the same values), for the pixels of rows ``region[0]:region[1]`` and columns
    ``region[2]:region[3]`` (the others are left as they are). ``reach`` (H, 4) int64
    gets, per row, the first and last column and row the row's samples read."""
    fx, fy, cx, cy, skew = k_at[0], k_at[1], k_at[2], k_at[3], k_at[4]
    h, w = depth.shape
    for v in numba.prange(region[0], region[1]):
        y = (v - cy) / fy
        lo_u, hi_u, lo_v, hi_v = w, -1, h, -1
        for u in range(region[2], region[3]):
            x = (u - cx - skew * y) / fx
            d, label = depth[v, u], labels[v, u]
            u0, v0 = _end_point(moves, k_to, 0, d, label, x, y, u, v)
            u1, v1 = _end_point(moves, k_to, 1, d, label, x, y, u, v)
            a, b, c, e = _segment_mean(radiance, u, v, u0, v0, u1, v1, taps, out)
            lo_u, hi_u = min(lo_u, a), max(hi_u, b)
            lo_v, hi_v = min(lo_v, c), max(hi_v, e)
        reach[v, 0], reach[v, 1], reach[v, 2], reach[v, 3] = lo_u, hi_u, lo_v, hi_v


def velocity_blur(
    radiance: np.ndarray,
    depth_m: np.ndarray,
    labels: np.ndarray,
    at: MotionFrame,
    start: MotionFrame,
    end: MotionFrame,
    taps: int,
    region: tuple[slice, slice] | None = None,
) -> np.ndarray:
    """The ``velocity`` method: one render's linear radiance blurred along each pixel's
    image motion (:func:`velocity_blur_reading`, without the pixels it read)."""
    return velocity_blur_reading(radiance, depth_m, labels, at, start, end, taps, region)[0]


def velocity_blur_reading(
    radiance: np.ndarray,
    depth_m: np.ndarray,
    labels: np.ndarray,
    at: MotionFrame,
    start: MotionFrame,
    end: MotionFrame,
    taps: int,
    region: tuple[slice, slice] | None = None,
) -> tuple[np.ndarray, tuple[slice, slice]]:
    """The ``velocity`` method: one render's linear radiance blurred along each pixel's
    image motion over the exposure (:func:`image_motion`, then :func:`blur_along` in
    ``taps`` samples; approximations in the module docstring). ``radiance`` (H, W, 3),
    ``depth_m`` (H, W) and ``labels`` (H, W) are of the render of ``at``; ``start`` and
    ``end`` are the camera and bodies at the exposure's start and end. ``region``:
    (rows, columns) slices of the pixels to blur (None = all), the others are 0. Returns
    (H, W, 3) float32, bit for bit :func:`blur_along` of :func:`image_motion` (in the
    region), in one pass, and the bounding box (rows, columns) of the pixels of
    ``radiance`` its samples read: the rest of the image may hold anything."""
    depth, ids, k_at, moves, k_to = _motion_inputs(depth_m, labels, at, start, end)
    arr = _carried(radiance)
    if arr.shape[:2] != depth.shape:
        raise ValueError(
            f"radiance must have the image size of depth_m {depth.shape}, got {arr.shape[:2]}"
        )
    if region is None:
        out = np.empty_like(arr)
        bounds = np.array([0, depth.shape[0], 0, depth.shape[1]], dtype=np.int64)
    else:
        rows, cols = (range(*r.indices(n))[::1] for r, n in zip(region, depth.shape, strict=True))
        if rows.step != 1 or cols.step != 1 or not rows or not cols:
            raise ValueError(f"region must be two non-empty slices of step 1, got {region!r}")
        out = np.zeros_like(arr)
        bounds = np.array([rows.start, rows.stop, cols.start, cols.stop], dtype=np.int64)
    reach = np.empty((depth.shape[0], 4), dtype=np.int64)
    _velocity_kernel(arr, depth, ids, k_at, moves, k_to, _check_taps(taps), bounds, out, reach)
    used = reach[bounds[0] : bounds[1]]
    read = (
        slice(int(used[:, 2].min()), int(used[:, 3].max()) + 1),
        slice(int(used[:, 0].min()), int(used[:, 1].max()) + 1),
    )
    return out, read


__all__ = [
    "LABEL_COUNT",
    "MIN_FORWARD",
    "RADIANCE_CEILING",
    "MotionFrame",
    "RadianceMean",
    "blur_along",
    "body_poses",
    "image_motion",
    "mean_radiance",
    "subframe_offsets",
    "velocity_blur",
    "velocity_blur_reading",
]
