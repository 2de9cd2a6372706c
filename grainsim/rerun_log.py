"""Rerun recordings (``--rerun FILE.rrd``): meshes, cameras with their images and depth,
point clouds, heightmaps as surfaces, and time series, on one timeline ``t`` (scenario
seconds).

Entity paths, all in the world frame (m):

- ``world/cart/grain``: the true grain surface as a mesh (every command);
- ``world/<camera>``: a camera's pose and pinhole, its image under ``world/<camera>/image``
  and its depth (m along the optical axis, 0 = no hit) under ``world/<camera>/depth``
  (``render``: the rendered camera; ``dataset``: each stereo camera's left view; ``loop``:
  ``world/camera``, the perception camera, image only);
- ``world/lidar/<lidar>``: each LiDAR's returns (``dataset``); ``world/lidar``: the
  perception LiDAR's points (``loop``);
- ``world/boot``, ``ipm/heights`` (the IPM message as points over the cart, NaN cells
  dropped), ``fusion/heights`` and ``series/...`` (scalars) of the closed loop;
  ``series/fill_volume_m3`` of a dataset.

Images and depth are subsampled :data:`IMAGE_DOWNSCALE` times in each axis (every k-th
pixel from the top-left one, the pinhole scaled to match) unless a recorder is made with
``image_downscale=1`` (``grainsim dataset --rerun-full``).

A recording reads back with the installed SDK and pyarrow alone
(:func:`read_entities`: ``rerun.chunk.RrdReader``); its dataframe queries
(``ChunkStore.reader``) need the ``rerun-sdk[catalog]`` extra (datafusion, pandas).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

#: Every how many ticks heavy entities (meshes, images) are logged (chosen: once a second
#: at 5 Hz, so a two-minute run stays a few tens of MB).
HEAVY_EVERY = 5
#: Default subsampling of logged camera images and depth, per axis (chosen: 1280 × 720 →
#: 320 × 180, so a recording of a two-minute loop or a large dataset stays small).
IMAGE_DOWNSCALE = 4


#: Seconds per nanosecond: the recording stores timeline ``t`` as a duration in ns.
_S_PER_NS = 1e-9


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

    def __init__(
        self,
        path: Path,
        application_id: str = "grainsim",
        *,
        image_downscale: int = IMAGE_DOWNSCALE,
    ) -> None:
        if isinstance(image_downscale, bool) or not isinstance(image_downscale, int):
            raise ValueError(f"image_downscale must be an int >= 1, got {image_downscale!r}")
        if image_downscale < 1:
            raise ValueError(f"image_downscale must be an int >= 1, got {image_downscale}")
        rr = _rerun()
        self.rr = rr
        self.image_downscale = image_downscale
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
        """A pinhole camera at its pose, with its image (subsampled by
        ``image_downscale``: pixel (i, j) of the logged image is pixel (k·i, k·j), so with
        pixel centres at integer coordinates the intrinsics' first two rows divide by k)."""
        rr = self.rr
        T = np.asarray(camera.T_world_cam, dtype=np.float64)
        self.rec.log(path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        k = self.image_downscale
        K = np.asarray(camera.K, dtype=np.float64).copy()
        K[:2] /= k
        width, height = -(-camera.width // k), -(-camera.height // k)
        self.rec.log(path, rr.Pinhole(image_from_camera=K, width=width, height=height))
        if image is not None:
            self.rec.log(f"{path}/image", rr.Image(np.ascontiguousarray(image[::k, ::k])))

    def depth(self, path: str, depth_m: np.ndarray) -> None:
        """(H, W) float depth, m, NaN = no hit (logged as 0, rerun's "no depth"),
        subsampled like the images."""
        k = self.image_downscale
        d = np.asarray(depth_m, dtype=np.float32)[::k, ::k]
        d = np.where(np.isfinite(d) & (d > 0.0), d, np.float32(0.0))
        self.rec.log(path, self.rr.DepthImage(np.ascontiguousarray(d), meter=1.0))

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


# -- a dataset ---------------------------------------------------------------------------


def write_dataset_recording(
    path: Path, dataset_dir: Path, *, full_resolution: bool = False
) -> Path:
    """A rerun recording of the finished dataset in ``dataset_dir`` at ``path``: per frame
    (timeline ``t``, s) the grain surface ``world/cart/grain``, each stereo camera's left
    view ``world/<camera>`` with ``image`` and ``depth``, each LiDAR's returns in the world
    frame ``world/lidar/<lidar>`` and ``series/fill_volume_m3``. Images and depth are
    subsampled :data:`IMAGE_DOWNSCALE` times per axis unless ``full_resolution``."""
    from grainsim.dataset_format import pose_key
    from grainsim.datasets import load

    recorder = Recorder(
        path,
        application_id="grainsim dataset",
        image_downscale=1 if full_resolution else IMAGE_DOWNSCALE,
    )
    try:
        for frame in load(dataset_dir):
            recorder.set_time(frame.t_s)
            T_world_cart = np.asarray(frame.meta[pose_key("cart")], dtype=np.float64).reshape(4, 4)
            recorder.heightmap("world/cart/grain", frame.heightmap, T_world_cart, (230, 190, 60))
            for name, sample in frame.stereo.items():
                recorder.camera(f"world/{name}", sample.rig.left, sample.left)
                recorder.depth(f"world/{name}/depth", sample.depth_m)
            for name, cloud in frame.lidar.items():
                T = cloud.T_world_lidar
                recorder.points(
                    f"world/lidar/{name}", cloud.xyz.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
                )
            recorder.scalar("series/fill_volume_m3", float(frame.meta["fill_volume_m3"]))
    finally:
        recorder.close()
    return recorder.path


# -- reading a recording back ---------------------------------------------------------------


def read_entities(path: Path) -> dict[str, list[Any]]:
    """Entity path → the pyarrow record batches of its temporal chunks in the recording
    ``path``, in file order (``rerun.chunk.RrdReader``; needs no extra beyond the SDK and
    pyarrow). A batch has a column ``t`` (the timeline) and one per logged component,
    named ``Archetype:component`` (e.g. ``DepthImage:buffer``)."""
    rr = _rerun()
    found: dict[str, list[Any]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if not chunk.is_static:
            found.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return found


def decoded_images(batches: list[Any], archetype: str) -> list[tuple[float, np.ndarray]]:
    """(t s, image) of every row of ``batches`` (:func:`read_entities` of an image entity)
    logged as ``archetype`` (``Image`` or ``DepthImage``): (H, W) float32 for depth,
    (H, W, 3) uint8 for an RGB image. Times are the recording's nanoseconds in s."""
    out: list[tuple[float, np.ndarray]] = []
    for batch in batches:
        times = (batch.column("t").cast("int64").to_numpy() * _S_PER_NS).tolist()
        buffers = batch.column(f"{archetype}:buffer").to_pylist()
        formats = batch.column(f"{archetype}:format").to_pylist()
        for t, buffer, fmt in zip(times, buffers, formats, strict=True):
            if buffer is None:
                continue
            f = fmt[0]
            raw = np.asarray(buffer[0], dtype=np.uint8)
            image: np.ndarray
            if archetype == "DepthImage":
                image = raw.view(np.float32).reshape(f["height"], f["width"])
            else:
                image = raw.reshape(f["height"], f["width"], -1)
            out.append((t, image))
    return out
