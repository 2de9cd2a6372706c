"""Pinhole cameras (seed Eq. 3.15-3.17): intrinsics, pose, projection and rays.

Camera frame: OpenCV (x right, y down, z forward), origin at the optical centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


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
        (4, 4) float64 pose, camera frame → world frame, m.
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
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive whole number of px, got {value!r}")
        T = np.asarray(self.T_world_cam, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"T_world_cam must be a finite (4, 4) pose, got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError("T_world_cam rotation must be orthonormal and right-handed")
        T = T.copy()
        T.setflags(write=False)
        object.__setattr__(self, "T_world_cam", T)

    @classmethod
    def from_hfov(
        cls, width: int, height: int, hfov_deg: float, T_world_cam: np.ndarray
    ) -> PinholeCamera:
        """Square pixels, principal point at the image centre, horizontal field of view
        ``hfov_deg`` across the full width (Eq. 3.17)."""
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg!r}")
        f = 0.5 * width / math.tan(math.radians(0.5 * hfov_deg))
        return cls(f, f, 0.5 * (width - 1), 0.5 * (height - 1), width, height, T_world_cam)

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
        """Horizontal field of view across the full width, deg."""
        return math.degrees(2.0 * math.atan(0.5 * self.width / self.fx))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view across the full height, deg."""
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.fy))

    def with_pose(self, T_world_cam: np.ndarray) -> PinholeCamera:
        """The same intrinsics at another pose."""
        return PinholeCamera(
            self.fx, self.fy, self.cx, self.cy, self.width, self.height, T_world_cam, self.skew
        )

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

    def pixel_rays_cam(self) -> np.ndarray:
        """(H, W, 3) float64 ray directions through pixel centres, camera frame, scaled to
        z = 1 (so depth along the optical axis is the ray parameter)."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        y = (v - self.cy) / self.fy
        x = (u - self.cx - self.skew * y) / self.fx
        return np.stack([x, y, np.ones_like(x)], axis=-1)
