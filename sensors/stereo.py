"""A rectified stereo pair, its calibration files and ground-truth disparity.

:class:`StereoCamera` is two identical pinhole cameras with parallel optical axes, the
right one ``baseline_m`` along the left camera's +x axis (the IPM of seed section 5.2.1:
20 cm baseline, 130° horizontal field of view). Rows are epipolar lines: a point at depth
Z (m along the optical axis, the same in both cameras) seen at left pixel (u, v) appears
at right pixel (u − d, v) with disparity d = f·B/Z px, and back-projects as
X = (u − cx)·Z/f, Y = (v − cy)·Z/f (OpenCV documentation, ``cv::reprojectImageTo3D``).

Calibration is written the way KITTI does (P2/P3 3×4 projection matrices of the
rectified left/right cameras in the left camera's frame, P3[0, 3] = −f·B) and as JSON;
:attr:`StereoCamera.Q` is the disparity-to-depth matrix ``cv2.stereoRectify`` returns for
such a pair (for ``cv2.reprojectImageTo3D``).

:func:`disparity_from_depth` turns rendered depth maps of both cameras into the
ground-truth disparity of the left image and the mask of left pixels the right camera
cannot see (KITTI's ``disp_occ`` is the disparity; its ``disp_noc`` is the disparity where
the mask is False).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sensors.camera import PinholeCamera

if TYPE_CHECKING:
    from scenes.world import CameraSpec, WorldState

#: IPM stereo camera, seed section 5.2.1: baseline, m.
IPM_BASELINE_M = 0.20
#: IPM stereo camera, seed section 5.2.1: horizontal field of view, deg.
IPM_HFOV_DEG = 130.0

#: Relative depth error of a rendered depth map that occlusion tests forgive (chosen: 10×
#: the 1e-4 the rasterizer is held to against exact ray casts — float32 interpolation of
#: camera z plus its 1/256-px vertex snapping, tests/render/test_raster.py DEPTH_RTOL).
OCCLUSION_DEPTH_RTOL = 1e-3

#: Slack in the sampled right-image position, px, times the local disparity step (chosen:
#: 4× the rasterizer's 1/256-px sub-pixel precision).
OCCLUSION_POSITION_PX = 1.0 / 64.0

#: Format tag and version of :meth:`StereoCamera.to_json`.
CALIBRATION_FORMAT = "grainsim.stereo_calibration"
CALIBRATION_VERSION = 1

#: Agreement required between the matrices stored in a calibration file and those its
#: intrinsics and baseline give (relative to the largest entry).
_CALIBRATION_RTOL = 1e-9

#: Keys of a KITTI calibration text and their matrix shapes.
_KITTI_SHAPES = {"P": (3, 4), "R0_rect": (3, 3), "Tr_": (3, 4)}


def _translation(xyz: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


@dataclass(frozen=True, eq=False)
class StereoCamera:
    """A rectified stereo pair.

    Attributes
    ----------
    left:
        The left camera: square pixels (``fx == fy``) and no skew, as rectification gives.
    baseline_m:
        Distance from the left to the right optical centre along the left camera's +x, m.

    The right camera (:attr:`right`) has the left one's intrinsics and orientation.
    """

    left: PinholeCamera
    baseline_m: float = IPM_BASELINE_M

    def __post_init__(self) -> None:
        if not isinstance(self.left, PinholeCamera):
            raise TypeError(f"left must be a PinholeCamera, got {type(self.left).__name__}")
        if not (math.isfinite(self.baseline_m) and self.baseline_m > 0.0):
            raise ValueError(
                f"baseline_m must be a positive distance in m, got {self.baseline_m!r}"
            )
        if self.left.fx != self.left.fy:
            raise ValueError(
                f"left must have square pixels for a rectified pair (fx == fy), got "
                f"fx={self.left.fx!r}, fy={self.left.fy!r}"
            )
        if self.left.skew != 0.0:
            raise ValueError(f"left must have no skew for a rectified pair, got {self.left.skew!r}")

    # -- constructors ------------------------------------------------------------------

    @classmethod
    def from_hfov(
        cls,
        width: int,
        height: int,
        T_world_left: np.ndarray,
        hfov_deg: float = IPM_HFOV_DEG,
        baseline_m: float = IPM_BASELINE_M,
    ) -> StereoCamera:
        """A pair of ``width`` × ``height`` px cameras with ``hfov_deg`` horizontal field of
        view (default: the IPM's 130° and 0.20 m baseline), left camera at
        ``T_world_left`` ((4, 4) float, m)."""
        return cls(PinholeCamera.from_hfov(width, height, hfov_deg, T_world_left), baseline_m)

    @classmethod
    def from_spec(cls, spec: CameraSpec, world: WorldState) -> StereoCamera:
        """The stereo rig of a scenario camera with ``baseline_m`` > 0, left camera at its
        mount's pose in ``world``."""
        if not spec.baseline_m > 0.0:
            raise ValueError(
                f"spec.baseline_m of camera {spec.name!r} must be > 0 m for a stereo rig, "
                f"got {spec.baseline_m!r}"
            )
        return cls(PinholeCamera.from_spec(spec, world), spec.baseline_m)

    def with_pose(self, T_world_left: np.ndarray) -> StereoCamera:
        """The same rig with its left camera at ``T_world_left``."""
        return StereoCamera(self.left.with_pose(T_world_left), self.baseline_m)

    # -- geometry ----------------------------------------------------------------------

    @property
    def focal_px(self) -> float:
        """Focal length f = fx = fy, px."""
        return self.left.fx

    @property
    def width(self) -> int:
        return self.left.width

    @property
    def height(self) -> int:
        return self.left.height

    @property
    def T_left_right(self) -> np.ndarray:
        """(4, 4) float64 pose of the right camera in the left camera's frame, m."""
        return _translation((self.baseline_m, 0.0, 0.0))

    @property
    def right(self) -> PinholeCamera:
        """The right camera: the left one moved ``baseline_m`` along its own +x."""
        return self.left.with_pose(self.left.T_world_cam @ self.T_left_right)

    @property
    def P2(self) -> np.ndarray:
        """(3, 4) float64 KITTI projection of the left camera, left-camera coordinates →
        pixels: ``K [I | 0]``."""
        return np.hstack([self.left.K, np.zeros((3, 1))])

    @property
    def P3(self) -> np.ndarray:
        """(3, 4) float64 KITTI projection of the right camera, left-camera coordinates →
        right pixels: ``K [I | (−B, 0, 0)]``, so P3[0, 3] = −f·B (px·m)."""
        P = self.P2
        P[0, 3] = -self.focal_px * self.baseline_m
        return P

    @property
    def Q(self) -> np.ndarray:
        """(4, 4) float64 reprojection matrix of ``cv2.stereoRectify`` for this pair:
        ``Q @ (u, v, d, 1) = (X, Y, Z, W)`` with the left-camera point (X, Y, Z)/W, m."""
        cx, cy, f = self.left.cx, self.left.cy, self.focal_px
        return np.array(
            [
                [1.0, 0.0, 0.0, -cx],
                [0.0, 1.0, 0.0, -cy],
                [0.0, 0.0, 0.0, f],
                [0.0, 0.0, 1.0 / self.baseline_m, 0.0],
            ]
        )

    def disparity_px(self, depth_m: np.ndarray) -> np.ndarray:
        """Disparity f·B/Z px of depths ``depth_m`` (any shape, m along the optical axis),
        float64; NaN where the depth is not finite and positive."""
        z = np.asarray(depth_m, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.isfinite(z) & (z > 0.0), self.focal_px * self.baseline_m / z, np.nan)

    # -- calibration files -------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The calibration as plain JSON types: ``format``, ``version``, ``width``,
        ``height`` (px), ``fx``, ``fy``, ``cx``, ``cy`` (px), ``baseline_m`` (m),
        ``T_world_left`` (4 × 4, m), ``K`` (3 × 3), ``P2``, ``P3`` (3 × 4), ``Q`` (4 × 4)."""
        left = self.left
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "width": int(left.width),
            "height": int(left.height),
            "fx": float(left.fx),
            "fy": float(left.fy),
            "cx": float(left.cx),
            "cy": float(left.cy),
            "baseline_m": float(self.baseline_m),
            "T_world_left": left.T_world_cam.tolist(),
            "K": left.K.tolist(),
            "P2": self.P2.tolist(),
            "P3": self.P3.tolist(),
            "Q": self.Q.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StereoCamera:
        """Inverse of :meth:`to_dict`. The stored ``K``, ``P2``, ``P3`` and ``Q`` (each
        optional) must agree with the intrinsics and baseline."""
        if data.get("format") != CALIBRATION_FORMAT:
            raise ValueError(
                f"calibration format must be {CALIBRATION_FORMAT!r}, got {data.get('format')!r}"
            )
        if data.get("version") != CALIBRATION_VERSION:
            raise ValueError(
                f"calibration version must be {CALIBRATION_VERSION}, got {data.get('version')!r}"
            )
        required = ("width", "height", "fx", "fy", "cx", "cy", "baseline_m", "T_world_left")
        missing = [k for k in required if k not in data]
        if missing:
            raise ValueError(f"calibration is missing {', '.join(missing)}")
        known = {"format", "version", *required, "K", "P2", "P3", "Q"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(
                f"calibration has unknown keys {', '.join(unknown)} (known: {', '.join(known)})"
            )
        left = PinholeCamera(
            float(data["fx"]),
            float(data["fy"]),
            float(data["cx"]),
            float(data["cy"]),
            int(data["width"]),
            int(data["height"]),
            np.asarray(data["T_world_left"], dtype=np.float64),
        )
        stereo = cls(left, float(data["baseline_m"]))
        for key in ("K", "P2", "P3", "Q"):
            if key not in data:
                continue
            stored = np.asarray(data[key], dtype=np.float64)
            expected = left.K if key == "K" else getattr(stereo, key)
            scale = float(np.abs(expected).max())
            if stored.shape != expected.shape or not np.allclose(
                stored, expected, rtol=0.0, atol=_CALIBRATION_RTOL * scale
            ):
                raise ValueError(
                    f"calibration {key} does not match its intrinsics and baseline: stored\n"
                    f"{stored}\nexpected\n{expected}"
                )
        return stereo

    def to_json(self, indent: int | None = 2) -> str:
        """:meth:`to_dict` as JSON text (floats written exactly: the round trip through
        :meth:`from_json` is bit-identical)."""
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_json(cls, text: str) -> StereoCamera:
        """Inverse of :meth:`to_json`."""
        return cls.from_dict(json.loads(text))

    def kitti_calib_text(self, T_left_velo: np.ndarray | None = None) -> str:
        """A KITTI object-detection style ``calib`` text.

        Lines ``P0:`` … ``P3:`` (3 × 4, row-major) and ``R0_rect:`` (identity 3 × 3: the
        pair is already rectified), then ``Tr_velo_to_cam:`` (3 × 4, LiDAR → left camera,
        m) when ``T_left_velo`` ((4, 4) float) is given. The rig has one pair, so P0/P1
        (KITTI's grey cameras) repeat P2/P3; every matrix is in the left camera's frame.
        Numbers are written like KITTI's files (``%.12e``).
        """

        def line(key: str, M: np.ndarray) -> str:
            return f"{key}: " + " ".join(f"{x:.12e}" for x in np.asarray(M).ravel()) + "\n"

        P2, P3 = self.P2, self.P3
        text = line("P0", P2) + line("P1", P3) + line("P2", P2) + line("P3", P3)
        text += line("R0_rect", np.eye(3))
        if T_left_velo is not None:
            T = np.asarray(T_left_velo, dtype=np.float64)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                raise ValueError(f"T_left_velo must be a finite (4, 4) pose, got {T.shape}")
            text += line("Tr_velo_to_cam", T[:3])
        return text

    @classmethod
    def from_kitti_calib(
        cls, text: str, width: int, height: int, T_world_left: np.ndarray | None = None
    ) -> StereoCamera:
        """The pair of a KITTI calibration text (its ``P2`` and ``P3``), ``width`` ×
        ``height`` px, left camera at ``T_world_left`` (default: the world frame).

        Baseline B = (P2[0, 3] − P3[0, 3]) / f, m (KITTI's P2 may itself be offset from the
        reference camera)."""
        calib = parse_kitti_calib(text)
        for key in ("P2", "P3"):
            if key not in calib:
                raise ValueError(f"KITTI calibration text has no {key} line")
        P2, P3 = calib["P2"], calib["P3"]
        if not np.array_equal(P2[:, :3], P3[:, :3]):
            raise ValueError(f"KITTI P2 and P3 must share one K (rectified), got\n{P2}\n{P3}")
        f = float(P2[0, 0])
        baseline = (float(P2[0, 3]) - float(P3[0, 3])) / f
        T = np.eye(4) if T_world_left is None else T_world_left
        left = PinholeCamera(
            f, float(P2[1, 1]), float(P2[0, 2]), float(P2[1, 2]), width, height, T, float(P2[0, 1])
        )
        return cls(left, baseline)


def parse_kitti_calib(text: str) -> dict[str, np.ndarray]:
    """The matrices of a KITTI ``calib`` text: ``P0``-``P3`` and ``Tr_*`` as (3, 4),
    ``R0_rect`` as (3, 3), anything else flat; float64."""
    out: dict[str, np.ndarray] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip():
            continue
        key, sep, values = raw.partition(":")
        if not sep:
            raise ValueError(f"KITTI calibration line {number} has no 'key:': {raw!r}")
        try:
            flat = np.array([float(x) for x in values.split()], dtype=np.float64)
        except ValueError as err:
            raise ValueError(f"KITTI calibration line {number} ({key}): {err}") from err
        key = key.strip()
        shape = next((s for prefix, s in _KITTI_SHAPES.items() if key.startswith(prefix)), None)
        if shape is not None:
            if flat.size != shape[0] * shape[1]:
                raise ValueError(
                    f"KITTI calibration {key} must have {shape[0] * shape[1]} numbers, "
                    f"got {flat.size}"
                )
            flat = flat.reshape(shape)
        out[key] = flat
    return out


def disparity_from_depth(
    depth_left_m: np.ndarray,
    depth_right_m: np.ndarray,
    stereo: StereoCamera,
    *,
    depth_rtol: float = OCCLUSION_DEPTH_RTOL,
    depth_atol_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth disparity of the left image and its occlusion mask.

    Parameters
    ----------
    depth_left_m, depth_right_m:
        (H, W) float depth maps of ``stereo.left`` and ``stereo.right``, m along the optical
        axis, NaN (or <= 0) where nothing was hit — e.g. ``render.Rasterizer().render(...,
        outputs=("depth",))["depth"]``.
    stereo:
        The rig both maps were rendered with.
    depth_rtol, depth_atol_m:
        Precision step of the depth maps: depths are trusted to ΔZ = depth_rtol·Z +
        depth_atol_m (m). Raise ``depth_atol_m`` to the quantisation step of quantised
        depth (e.g. 0.001 for millimetre PNGs).

    Returns
    -------
    disparity_px:
        (H, W) float32, d = f·B/Z px for every left pixel with a depth, NaN elsewhere.
    occluded:
        (H, W) bool, True where the right camera cannot see the left pixel's 3-D point:
        it falls outside the right image (u − d < −0.5) or something nearer covers it.
        False where the left pixel has no depth.

    Occlusion test. The left point at (u, v) with disparity d appears in the right image at
    (u_r, v) = (u − d, v) with the same depth (the cameras differ by a shift along x). The
    right map is compared there in disparity (inverse depth) d_r = f·B/Z_r (0 where the
    right map has nothing), which is linear along a row on any plane, so linear
    interpolation between the pixel centres k ≤ u_r < k + 1 is exact on planar surfaces
    (in the half pixel −0.5 ≤ u_r < 0 it extrapolates from columns 0 and 1). Depth
    precision ΔZ converts to a disparity step tol = 2·f·B·ΔZ/Z² (both maps carry it). With
    Δ = d_r[k + 1] − d_r[k] and n the pixel centre nearest u_r, the point is occluded when
    the right view is nearer than it both

    1. at the interpolated position: d_r(u_r) − d > tol + OCCLUSION_POSITION_PX·|Δ|, and
    2. at the nearest pixel centre, lowered by as much as the interpolated profile
       changes between n and u_r: d_r[n] − |u_r − n|·|Δ| − d > tol.

    Where both samples lie on the point's own surface (1) fails, interpolation being exact
    on planes; where both lie on a nearer surface the gap is far above tol and both hold.
    Across a silhouette edge between the two pixel centres, (1) alone would put the edge
    at the background sample; with (2) it sits at their midpoint (u_r − k = 1/2), the
    unbiased guess given that the rendered edge lies anywhere between them. The width of a
    strip occluded by an edge is then right to within a pixel.
    """
    H, W = stereo.height, stereo.width
    z_left = np.asarray(depth_left_m, dtype=np.float64)
    z_right = np.asarray(depth_right_m, dtype=np.float64)
    for name, z in (("depth_left_m", z_left), ("depth_right_m", z_right)):
        if z.shape != (H, W):
            raise ValueError(f"{name} must be (H, W) = ({H}, {W}) like the rig, got {z.shape}")
    if not (math.isfinite(depth_rtol) and depth_rtol >= 0.0):
        raise ValueError(f"depth_rtol must be finite and >= 0, got {depth_rtol!r}")
    if not (math.isfinite(depth_atol_m) and depth_atol_m >= 0.0):
        raise ValueError(f"depth_atol_m must be finite and >= 0 m, got {depth_atol_m!r}")

    fB = stereo.focal_px * stereo.baseline_m
    d = stereo.disparity_px(z_left)
    has_depth = np.isfinite(d)
    d_right = np.nan_to_num(stereo.disparity_px(z_right), nan=0.0)

    u_right = np.arange(W, dtype=np.float64)[None, :] - d
    in_view = has_depth & (u_right >= -0.5)
    u_s = np.where(in_view, u_right, 0.0)
    k = np.clip(np.floor(u_s), 0, max(W - 2, 0)).astype(np.intp)
    alpha = u_s - k
    a = np.take_along_axis(d_right, k, axis=1)
    b = np.take_along_axis(d_right, np.minimum(k + 1, W - 1), axis=1)
    step = np.abs(b - a)
    d_interp = a + alpha * (b - a)
    to_b = alpha >= 0.5
    d_nearest = np.where(to_b, b, a)
    off_nearest = np.abs(np.where(to_b, 1.0 - alpha, alpha))

    d0 = np.where(has_depth, d, 0.0)
    tol = 2.0 * (depth_rtol * d0 + depth_atol_m * d0 * d0 / fB)
    nearer_interp = d_interp - d0 > tol + OCCLUSION_POSITION_PX * step
    nearer_nearest = d_nearest - off_nearest * step - d0 > tol
    occluded = has_depth & (~in_view | (nearer_interp & nearer_nearest))
    return d.astype(np.float32), occluded
