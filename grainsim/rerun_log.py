"""Rerun recordings (``--rerun FILE.rrd``): meshes, cameras with their images, point clouds,
heightmaps as surfaces, and time series, on one timeline ``t`` (scenario seconds).

Entity paths: ``world/cart/grain`` (the true grain surface as a mesh), ``world/boot``
(the auger boot), ``world/camera`` (pinhole and pose of the perception camera, its left
image under ``world/camera/image``), ``world/lidar`` (points), ``ipm/heights`` (the IPM
message as a surface over the cart, NaN cells dropped), ``series/...`` (scalars).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

#: Every how many ticks heavy entities (meshes, images) are logged (chosen: once a second
#: at 5 Hz, so a two-minute run stays a few tens of MB).
HEAVY_EVERY = 5
#: Image downscale factor for logged camera images (chosen: 1280 × 720 → 320 × 180).
IMAGE_DOWNSCALE = 4


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as exc:  # a core dependency; this names it if it is missing
        raise RuntimeError(
            f"--rerun needs the rerun SDK ({exc}); install it with: pip install rerun-sdk"
        ) from exc
    return rr


def surface_mesh(
    x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, T_world_frame: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a height field: vertices (nx·ny, 3) float32 m in the world frame and
    triangle indices (2·(nx−1)·(ny−1), 3) uint32; quads with a NaN corner are dropped.
    x_m (nx,), y_m (ny,) cell centres and z_m (nx, ny) heights, m, in the frame that
    T_world_frame (4, 4) places."""
    nx, ny = z_m.shape
    X, Y = np.meshgrid(x_m, y_m, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), np.nan_to_num(z_m.ravel())], axis=1)
    pts = pts @ T_world_frame[:3, :3].T + T_world_frame[:3, 3]
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    finite = np.isfinite(z_m)
    ok = (finite[:-1, :-1] & finite[1:, :-1] & finite[1:, 1:] & finite[:-1, 1:]).ravel()
    tris = np.concatenate([np.stack([a, b, c], 1)[ok], np.stack([a, c, d], 1)[ok]])
    return pts.astype(np.float32), tris.astype(np.uint32)


def image_u8(rgb_linear: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 sRGB of a linear radiance image (auto-exposed), for logging."""
    from grainsim.images import linear_to_srgb8

    return linear_to_srgb8(rgb_linear)


class Recorder:
    """A rerun recording written to ``path`` as it is logged."""

    def __init__(self, path: Path, application_id: str = "grainsim") -> None:
        rr = _rerun()
        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(application_id)
        self.rec.save(str(self.path))
        self._ticks = 0

    def close(self) -> None:
        """Flush and close the file."""
        self.rec.disconnect()

    def set_time(self, t_s: float) -> None:
        self.rec.set_time("t", duration=float(t_s))

    def scalar(self, path: str, value: float) -> None:
        if np.isfinite(value):
            self.rec.log(path, self.rr.Scalars([float(value)]))

    def heightmap(self, path: str, hm: Any, T_world_cart: np.ndarray, colour: Any) -> None:
        """A :class:`scenes.Heightmap` (cart frame) as a surface mesh."""
        x, y = hm.cell_centres()
        z = np.where(hm.valid, hm.z, np.nan)
        verts, tris = surface_mesh(x, y, z, T_world_cart)
        if len(tris):
            self.rec.log(
                path,
                self.rr.Mesh3D(vertex_positions=verts, triangle_indices=tris, albedo_factor=colour),
            )

    def ipm(self, path: str, heights_m: np.ndarray, cart: Any, T_world_cart: np.ndarray) -> None:
        """An IPM message's heights (rim-relative) as points over the cart."""
        nx, ny = heights_m.shape
        x = (np.arange(nx) + 0.5) * cart.length_m / nx - 0.5 * cart.length_m
        y = (np.arange(ny) + 0.5) * cart.width_m / ny - 0.5 * cart.width_m
        X, Y = np.meshgrid(x, y, indexing="ij")
        seen = np.isfinite(heights_m)
        pts = np.stack([X[seen], Y[seen], heights_m[seen] + cart.rim_z_m], axis=1)
        pts = pts @ T_world_cart[:3, :3].T + T_world_cart[:3, 3]
        self.rec.log(path, self.rr.Points3D(pts, radii=0.04, colors=(255, 120, 0)))

    def camera(self, path: str, camera: Any, image: np.ndarray | None) -> None:
        """A pinhole camera at its pose, with its image (downscaled)."""
        rr = self.rr
        T = np.asarray(camera.T_world_cam, dtype=np.float64)
        self.rec.log(path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        k = IMAGE_DOWNSCALE
        K = np.asarray(camera.K, dtype=np.float64).copy()
        K[:2] /= k
        size = (camera.width // k, camera.height // k)
        self.rec.log(path, rr.Pinhole(image_from_camera=K, width=size[0], height=size[1]))
        if image is not None:
            self.rec.log(f"{path}/image", rr.Image(np.ascontiguousarray(image[::k, ::k])))

    def depth(self, path: str, depth_m: np.ndarray) -> None:
        """(H, W) float depth, m, NaN = no hit, downscaled like the images."""
        k = IMAGE_DOWNSCALE
        d = np.nan_to_num(np.asarray(depth_m, dtype=np.float32)[::k, ::k], nan=0.0)
        self.rec.log(path, self.rr.DepthImage(d, meter=1.0))

    def points(self, path: str, points_world: np.ndarray) -> None:
        self.rec.log(path, self.rr.Points3D(points_world, radii=0.01))

    # -- the closed loop -----------------------------------------------------------------

    def log_tick(self, t_s: float, world: Any, obs: Any, estimate: Any, extra: Any = None) -> None:
        """One closed-loop tick: the boot, the IPM message, the fused profile and (every
        :data:`HEAVY_EVERY` ticks) the grain mesh and the camera image."""
        self.set_time(t_s)
        heavy = self._ticks % HEAVY_EVERY == 0
        self._ticks += 1
        T = np.asarray(world.T_world_cart, dtype=np.float64)
        self.rec.log("world/boot", self.rr.Points3D([world.boot_world_m], radii=0.1))
        if heavy:
            self.heightmap("world/cart/grain", world.grain, T, (230, 190, 60))
            if extra is not None and getattr(extra, "stereo", None) is not None:
                cap = extra.stereo
                self.camera("world/camera", cap.rig.left, cap.left)
            if extra is not None and getattr(extra, "lidar_points_cart", None) is not None:
                p = extra.lidar_points_cart
                self.points("world/lidar", p @ T[:3, :3].T + T[:3, 3])
        if obs is not None and obs.status == "active":
            self.ipm("ipm/heights", np.asarray(obs.heights_m, dtype=np.float64), world.cart, T)
        if estimate is not None and getattr(estimate, "initialised", False):
            self.ipm("fusion/heights", estimate.heights_m, world.cart, T)
        self.scalar(
            "series/boot_x_m", float(np.linalg.inv(T)[0] @ np.append(world.boot_world_m, 1.0))
        )
        self.scalar("series/flow_m3s", float(world.flow_m3s))
