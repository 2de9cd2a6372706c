"""Pinhole cameras (seed Eq. 3.15-3.17): intrinsics, pose, projection and back-projection.

Camera frame: OpenCV (x right, y down, z forward), origin at the optical centre. Pixel
centres sit at integer coordinates: the centre of the top-left pixel is (0, 0), so the
image spans [-0.5, W - 0.5] × [-0.5, H - 0.5] px.

A world point p projects (Eq. 3.15) through ``p_cam = T_cam_world · p`` and

    u = fx·x/z + skew·y/z + cx,    v = fy·y/z + cy,

which is OpenCV's pinhole model with ``K = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``.

Field of view (Eq. 3.17). The printed equation swaps u0 and v0 (it divides the vertical
principal-point coordinate by the horizontal focal length); with the seed's ideal camera
(principal point at the image centre, pixel edges at integers) it reads
``fov_x = 2·atan(u0 / fx)``, ``fov_y = 2·atan(v0 / fy)`` with u0 = W/2, v0 = H/2. In the
pixel-centre convention used here the half-width is ``cx + 0.5``; for an off-centre
principal point the two sides are added: ``fov_x = atan((cx + 0.5)/fx) + atan((W - 0.5 -
cx)/fx)`` (:attr:`PinholeCamera.hfov_deg`, :attr:`PinholeCamera.vfov_deg`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sensors.mounts import mount_pose

if TYPE_CHECKING:
    from scenes.world import CameraSpec, WorldState

#: Largest deviation from orthonormality accepted in a pose's rotation (|RᵀR - I|).
ROTATION_ATOL = 1e-6


def _check_pose(T_world_cam: np.ndarray, name: str = "T_world_cam") -> np.ndarray:
    """A read-only float64 copy of a rigid (4, 4) pose, or ValueError naming ``name``."""
    T = np.asarray(T_world_cam, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"{name} must be a finite (4, 4) pose, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=ROTATION_ATOL) or np.linalg.det(R) < 0:
        raise ValueError(f"{name} rotation must be orthonormal and right-handed, got\n{R}")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=1e-9):
        raise ValueError(f"{name} last row must be [0, 0, 0, 1], got {T[3]}")
    T = T.copy()
    T[3] = [0.0, 0.0, 0.0, 1.0]
    T.setflags(write=False)
    return T


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """An ideal pinhole camera.

    Attributes
    ----------
    fx, fy, cx, cy, skew:
        Intrinsics in pixels (Eq. 3.15: α_x, α_y, u0, v0, γ). Pixel centres sit at integer
        coordinates: the centre of the top-left pixel is (0, 0).
    width, height:
        Image size, px.
    T_world_cam:
        (4, 4) float64 pose, camera frame → world frame, m (read-only copy).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    T_world_cam: np.ndarray
    skew: float = 0.0

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive focal length in px, got {value!r}")
        for name in ("cx", "cy", "skew"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number of px, got {value!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive whole number of px, got {value!r}")
        object.__setattr__(self, "T_world_cam", _check_pose(self.T_world_cam))

    # -- constructors ------------------------------------------------------------------

    @classmethod
    def from_hfov(
        cls, width: int, height: int, hfov_deg: float, T_world_cam: np.ndarray
    ) -> PinholeCamera:
        """Square pixels, principal point at the image centre, horizontal field of view
        ``hfov_deg`` across the full width (Eq. 3.17: f = (W/2) / tan(fov_x / 2))."""
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg!r}")
        f = 0.5 * width / math.tan(math.radians(0.5 * hfov_deg))
        return cls(f, f, 0.5 * (width - 1), 0.5 * (height - 1), width, height, T_world_cam)

    @classmethod
    def from_focal_length(
        cls,
        width: int,
        height: int,
        focal_px: float,
        T_world_cam: np.ndarray,
        cx: float | None = None,
        cy: float | None = None,
    ) -> PinholeCamera:
        """Square pixels of focal length ``focal_px`` (px); the principal point defaults
        to the image centre ((W - 1)/2, (H - 1)/2) px."""
        cx = 0.5 * (width - 1) if cx is None else cx
        cy = 0.5 * (height - 1) if cy is None else cy
        return cls(focal_px, focal_px, cx, cy, width, height, T_world_cam)

    @classmethod
    def from_spec(cls, spec: CameraSpec, world: WorldState) -> PinholeCamera:
        """The camera a scenario's :class:`scenes.world.CameraSpec` describes, at its
        mount's pose in ``world`` (:func:`sensors.mounts.mount_pose`). For a stereo rig
        (``baseline_m`` > 0) this is the left camera."""
        return cls.from_hfov(
            spec.width_px, spec.height_px, spec.hfov_deg, mount_pose(spec.mount, world)
        )

    def with_pose(self, T_world_cam: np.ndarray) -> PinholeCamera:
        """The same intrinsics at another pose."""
        return PinholeCamera(
            self.fx, self.fy, self.cx, self.cy, self.width, self.height, T_world_cam, self.skew
        )

    # -- derived quantities ------------------------------------------------------------

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def T_cam_world(self) -> np.ndarray:
        """(4, 4) float64 inverse pose, world → camera."""
        R = self.T_world_cam[:3, :3]
        T = np.eye(4)
        T[:3, :3] = R.T
        T[:3, 3] = -R.T @ self.T_world_cam[:3, 3]
        return T

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view across the full width along the principal row (where
        the skew term vanishes), deg (Eq. 3.17, see the module docstring)."""
        left = math.atan((self.cx + 0.5) / self.fx)
        right = math.atan((self.width - 0.5 - self.cx) / self.fx)
        return math.degrees(left + right)

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view across the full height, deg (Eq. 3.17): the angle in the
        camera's y-z plane between the top and bottom image edges (skew does not change
        it)."""
        top = math.atan((self.cy + 0.5) / self.fy)
        bottom = math.atan((self.height - 0.5 - self.cy) / self.fy)
        return math.degrees(top + bottom)

    # -- projection --------------------------------------------------------------------

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points.

        points_world: (n, 3) float, m. Returns uv (n, 2) float64 px and depth (n,) float64
        m along the optical axis (points behind the camera get depth <= 0 and uv NaN).
        """
        p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        T = self.T_cam_world
        cam = p @ T[:3, :3].T + T[:3, 3]
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(z > 0, cam[:, 0] / z, np.nan)
            y = np.where(z > 0, cam[:, 1] / z, np.nan)
        uv = np.stack([self.fx * x + self.skew * y + self.cx, self.fy * y + self.cy], axis=1)
        return uv, z

    def back_project(self, uv: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """The world points that :meth:`project` maps to ``uv`` at ``depth_m``.

        uv: (n, 2) float px. depth_m: (n,) float, m along the optical axis (a scalar is
        broadcast). Returns (n, 3) float64 world points, m; NaN in, NaN out.
        """
        uv = np.asarray(uv, dtype=np.float64)
        if uv.ndim != 2 or uv.shape[1] != 2:
            raise ValueError(f"uv must be (n, 2) px, got shape {uv.shape}")
        depth = np.broadcast_to(np.asarray(depth_m, dtype=np.float64), (len(uv),))
        y = (uv[:, 1] - self.cy) / self.fy
        x = (uv[:, 0] - self.cx - self.skew * y) / self.fx
        cam = np.stack([x, y, np.ones_like(x)], axis=1) * depth[:, None]
        T = self.T_world_cam
        return cam @ T[:3, :3].T + T[:3, 3]

    def pixel_rays_cam(self) -> np.ndarray:
        """(H, W, 3) float64 ray directions through pixel centres, camera frame, scaled to
        z = 1 (so depth along the optical axis is the ray parameter)."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        y = (v - self.cy) / self.fy
        x = (u - self.cx - self.skew * y) / self.fx
        return np.stack([x, y, np.ones_like(x)], axis=-1)
