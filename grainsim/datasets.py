"""Reading a ``grainsim dataset`` folder back for a training loop.

>>> import grainsim.datasets
>>> data = grainsim.datasets.load("out/dataset")      # doctest: +SKIP
>>> for frame in data:                                  # doctest: +SKIP
...     left = frame.stereo["ipm"].left                 # (H, W, 3) uint8
...     points = frame.lidar["benchmark"].xyz           # (n, 3) float32, m

:func:`load` reads the manifest; each frame's files are read when the frame is indexed,
so a dataset larger than memory iterates one frame at a time.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

import numpy as np

from grainsim.dataset_format import (
    DATASET_RECORD,
    FILE_COLUMN_PREFIX,
    HEIGHTMAP_FILE,
    MANIFEST,
    NO_IMPACT_CELL,
    camera_file,
    format_problem,
    kitti_decode,
    lidar_file,
    pose_key,
)
from grainsim.errors import shown
from scenes.heightmap import Heightmap
from sensors.stereo import StereoCamera

__all__ = ["Dataset", "Frame", "LidarSample", "StereoSample", "kitti_decode", "load"]

#: The camera files a frame is read from (the others hold the same data: ``depth.png``
#: the depth of ``depth.npy`` in KITTI coding, ``labels_colour.png`` a picture of the ids).
_READ_SUFFIXES = ("left.png", "right.png", "depth.npy", "disparity.png", "labels.png", "calib.json")


@dataclass(frozen=True, eq=False)
class StereoSample:
    """One stereo camera's share of a frame.

    Attributes
    ----------
    left, right:
        (H, W, 3) uint8 sRGB images.
    depth_m:
        (H, W) float32 ground-truth depth along the left optical axis, m; NaN = no hit.
    disparity_px:
        (H, W) float32 ground-truth left disparity, px, decoded from the KITTI PNG
        (1/256 px steps); NaN = invalid (no hit, or occluded in the right view).
    labels:
        (H, W) uint8 label ids of the left view (``labels_legend.json``), read from the
        8-bit grey ``CAM_labels.png``.
    rig:
        The rectified rig, posed in the frame's world.
    """

    left: np.ndarray
    right: np.ndarray
    depth_m: np.ndarray
    disparity_px: np.ndarray
    labels: np.ndarray
    rig: StereoCamera


@dataclass(frozen=True, eq=False)
class LidarSample:
    """One LiDAR's returns (only beams that returned).

    Attributes
    ----------
    xyz:
        (n, 3) float32 points in the LiDAR frame (x forward, y left, z up), m.
    range_m:
        (n,) float32 measured range, m.
    azimuth_rad, elevation_rad:
        (n,) float32 beam angles, rad.
    ring:
        (n,) uint16 channel index.
    label:
        (n,) uint8 label id of the surface hit.
    T_world_lidar:
        (4, 4) float64 pose, LiDAR frame → world, m.
    """

    xyz: np.ndarray
    range_m: np.ndarray
    azimuth_rad: np.ndarray
    elevation_rad: np.ndarray
    ring: np.ndarray
    label: np.ndarray
    T_world_lidar: np.ndarray


@dataclass(frozen=True, eq=False)
class Frame:
    """One frame of a dataset.

    Attributes
    ----------
    index, t_s:
        Frame index and scenario time, s.
    meta:
        The frame's manifest row (lighting, dust, poses as 16 row-major float64, fill
        volume, file paths relative to the dataset folder).
    stereo:
        Camera name → :class:`StereoSample` (empty without the stereo sensor).
    lidar:
        LiDAR name → :class:`LidarSample` (empty without the LiDAR sensor).
    heightmap:
        Ground-truth grain surface over the cart interior, cart frame, m.
    ipm_heights_m:
        (32, 18) float32 IPM grid: height above the near rim, m, 5 cm steps; NaN = not
        seen.
    ipm_impact_cell:
        (i, j) IPM cell where the stream lands, or None.
    """

    index: int
    t_s: float
    meta: dict[str, Any]
    stereo: dict[str, StereoSample]
    lidar: dict[str, LidarSample]
    heightmap: Heightmap
    ipm_heights_m: np.ndarray
    ipm_impact_cell: tuple[int, int] | None


#: PIL modes a label PNG may have: 8-bit grey (the ids, as written since dataset version
#: 2) and indexed (version 1, whose indices are the ids); both read as the ids.
_LABEL_PNG_MODES = ("L", "P")


def _rgb_png(path: Path) -> np.ndarray:
    """(H, W, 3) uint8 of an RGB PNG."""
    from PIL import Image

    with Image.open(path) as image:
        if image.mode != "RGB":
            raise ValueError(f"{shown(path)}: expected an RGB PNG, got mode {image.mode!r}")
        return np.asarray(image, dtype=np.uint8).copy()


def _label_png(path: Path) -> np.ndarray:
    """(H, W) uint8 label ids of a label PNG (pixel value = id)."""
    from PIL import Image

    with Image.open(path) as image:
        if image.mode not in _LABEL_PNG_MODES:
            raise ValueError(
                f"{shown(path)}: expected an 8-bit grey label PNG, got mode {image.mode!r}"
            )
        return np.asarray(image, dtype=np.uint8).copy()


def _kitti_png(path: Path) -> np.ndarray:
    """(H, W) uint16 values of a KITTI 16-bit grey PNG."""
    import cv2

    coded = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if coded is None or coded.dtype != np.uint16 or coded.ndim != 2:
        raise ValueError(f"{shown(path)}: expected a 16-bit grey PNG")
    return coded


class Dataset(Sequence[Frame]):
    """The frames of a dataset folder, read on indexing (see :func:`load`).

    Raises FileNotFoundError when the folder holds no finished dataset (no
    ``manifest.parquet``) and ValueError when its ``dataset.json`` is of another format.
    """

    def __init__(self, path: str | Path) -> None:
        import pyarrow.parquet as pq

        self.path = Path(path)
        manifest = self.path / MANIFEST
        if not manifest.is_file():
            raise FileNotFoundError(
                f"{shown(self.path)}: no {MANIFEST} (not a finished grainsim dataset; run "
                "`grainsim dataset ... --resume` to finish it)"
            )
        self.info = json.loads((self.path / DATASET_RECORD).read_text(encoding="utf-8"))
        problem = format_problem(self.info)
        if problem is not None:
            raise ValueError(f"{shown(self.path)}: not a grainsim dataset ({problem})")
        self.manifest = pq.read_table(manifest)
        self._rows = self.manifest.to_pylist()

    def __len__(self) -> int:
        return len(self._rows)

    @overload
    def __getitem__(self, k: int) -> Frame: ...

    @overload
    def __getitem__(self, k: slice) -> list[Frame]: ...

    def __getitem__(self, k: int | slice) -> Frame | list[Frame]:
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        if not -len(self) <= k < len(self):
            raise IndexError(f"frame index {k} out of range for {len(self)} frames")
        return self._frame(self._rows[k])

    def __iter__(self) -> Iterator[Frame]:
        for row in self._rows:
            yield self._frame(row)

    def _file(self, row: dict[str, Any], name: str) -> Path:
        return self.path / row[FILE_COLUMN_PREFIX + name]

    def _frame(self, row: dict[str, Any]) -> Frame:
        stereo = {}
        for cam in self.info["cameras"]:
            path = {x: self._file(row, camera_file(cam, x)) for x in _READ_SUFFIXES}
            stereo[cam] = StereoSample(
                left=_rgb_png(path["left.png"]),
                right=_rgb_png(path["right.png"]),
                depth_m=np.load(path["depth.npy"]),
                disparity_px=kitti_decode(_kitti_png(path["disparity.png"])),
                labels=_label_png(path["labels.png"]),
                rig=StereoCamera.from_json(path["calib.json"].read_text("utf-8")),
            )
        lidar = {}
        if self.info["lidars"]:
            from grainsim.pcd import read_pcd

            for name in self.info["lidars"]:
                f = read_pcd(self._file(row, lidar_file(name)))
                lidar[name] = LidarSample(
                    xyz=np.stack([f["x"], f["y"], f["z"]], axis=1),
                    range_m=f["range"],
                    azimuth_rad=f["azimuth"],
                    elevation_rad=f["elevation"],
                    ring=f["ring"],
                    label=f["label"],
                    T_world_lidar=np.asarray(row[pose_key(name)], dtype=np.float64).reshape(4, 4),
                )
        with np.load(self._file(row, HEIGHTMAP_FILE)) as h:
            heightmap = Heightmap(
                tuple(h["origin_xy_m"]),  # type: ignore[arg-type]
                tuple(h["cell_xy_m"]),  # type: ignore[arg-type]
                h["z"],
                h["valid"],
            )
            ipm = np.asarray(h["ipm_heights_m"])
            cell = tuple(int(v) for v in h["ipm_impact_cell"])
        return Frame(
            index=int(row["index"]),
            t_s=float(row["t_s"]),
            meta=row,
            stereo=stereo,
            lidar=lidar,
            heightmap=heightmap,
            ipm_heights_m=ipm,
            ipm_impact_cell=None if cell == NO_IMPACT_CELL else (cell[0], cell[1]),
        )


def load(path: str | Path) -> Dataset:
    """The frames of the dataset folder ``path`` (a sequence of :class:`Frame`)."""
    return Dataset(path)
