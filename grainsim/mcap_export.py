"""ROS 2 recordings without a ROS install: a ``grainsim dataset`` folder or a closed-loop
run written as one MCAP file with ROS 2 message encoding (CDR), which Foxglove opens and
``ros2 bag play`` replays (``docs/ros2.md``).

:func:`write_dataset_mcap` reads a finished dataset (:mod:`grainsim.datasets`) and writes
every frame's sensor data, poses and ground truth; :class:`LoopMcapRecorder` is a
closed-loop recorder (``log_tick``, as :class:`ipm_eval.loop.closed_loop.ClosedLoop`
calls it) that writes each tick. Both write with ``mcap`` and ``mcap-ros2-support``
(``pip install 'grainsim[ros]'``), from the message definitions in :data:`SCHEMAS`.

Topics (``CAM`` a stereo camera's name, ``LIDAR`` a LiDAR's; the frame id in brackets):

- ``/tf`` (``tf2_msgs/TFMessage``): ``world`` → ``combine``, ``tractor``, ``cart``,
  ``CAM_left``, ``LIDAR``, and ``CAM_left`` → ``CAM_right``.
- ``/CAM/left/image_raw``, ``/CAM/right/image_raw`` (``sensor_msgs/Image``, rgb8)
  [``CAM_left``, ``CAM_right``].
- ``/CAM/left/camera_info``, ``/CAM/right/camera_info`` (``sensor_msgs/CameraInfo``): K,
  R = I, no distortion, P of the rectified pair (P[0, 3] = −fx·B for the right camera).
- ``/CAM/left/depth`` (32FC1 depth along the optical axis, m, NaN = no hit),
  ``/CAM/left/disparity`` (32FC1, px, NaN = invalid), ``/CAM/left/labels`` (mono8 label
  ids) [``CAM_left``]; dataset only.
- ``/lidar/LIDAR/points`` (``sensor_msgs/PointCloud2``): in a dataset x y z range azimuth
  elevation (float32), ring (uint16), label (uint8) [``LIDAR``]; in a loop run the
  perception LiDAR's x y z (float64) [``cart``].
- ``/cart/truth_surface`` (``sensor_msgs/PointCloud2``): x y z (float32) of every valid
  cell centre of the true grain heightmap [``cart``].
- ``/ipm/truth_heights`` (``sensor_msgs/Image``, 32FC1): the IPM grid of the truth; in a
  loop run also ``/ipm/heights`` (the IPM message) and ``/fusion/heights`` (the fused
  profile) [``cart``].

An IPM grid image has row i = the grid's x index (from the back, x = −L/2) and column j =
its y index (from the near rim, y = −W/2), value = height relative to the rim, m (NaN =
not seen), so image (row, column) is cart (x, y) (``docs/design.md``, "The IPM grid").

Stamps are the simulation clock: a message of time t_s (the frame's ``t_s``, the tick's
time) has header stamp and log time round(t_s · 1e9) ns, so the recording starts at the
Unix epoch. Messages are written in order of log time; within one time in the order of
the table. The file's bytes depend only on what it records: every time in it is the
simulation's, and the writer's header names the library versions.

A file is written under a temporary name beside the output and renamed into place when
complete, so a failed export leaves no partial file; an existing regular file is
replaced, as the other recordings grainsim writes (``--rerun``) are.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from grainsim.dataset_format import (
    DATASET_RECORD,
    MANIFEST,
    MAX_RECORD_BYTES,
    format_problem,
    pose_key,
)
from grainsim.errors import InputError, shown

# -- message definitions ----------------------------------------------------------------------

_TIME = """\
int32 sec
uint32 nanosec
"""
_HEADER = """\
builtin_interfaces/Time stamp
string frame_id
"""
_IMAGE = """\
std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
"""
_REGION_OF_INTEREST = """\
uint32 x_offset
uint32 y_offset
uint32 height
uint32 width
bool do_rectify
"""
_CAMERA_INFO = """\
std_msgs/Header header
uint32 height
uint32 width
string distortion_model
float64[] d
float64[9] k
float64[9] r
float64[12] p
uint32 binning_x
uint32 binning_y
sensor_msgs/RegionOfInterest roi
"""
_POINT_FIELD = """\
uint8 INT8    = 1
uint8 UINT8   = 2
uint8 INT16   = 3
uint8 UINT16  = 4
uint8 INT32   = 5
uint8 UINT32  = 6
uint8 FLOAT32 = 7
uint8 FLOAT64 = 8
string name
uint32 offset
uint8 datatype
uint32 count
"""
_POINT_CLOUD2 = """\
std_msgs/Header header
uint32 height
uint32 width
sensor_msgs/PointField[] fields
bool is_bigendian
uint32 point_step
uint32 row_step
uint8[] data
bool is_dense
"""
_VECTOR3 = """\
float64 x
float64 y
float64 z
"""
_QUATERNION = """\
float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""
_TRANSFORM = """\
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
"""
_TRANSFORM_STAMPED = """\
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
"""
_TF_MESSAGE = """\
geometry_msgs/TransformStamped[] transforms
"""

#: The separator line between a message definition and each of its dependencies in the
#: concatenated ``ros2msg`` schema text (as ``ros2 bag record`` writes it).
_SEPARATOR = "=" * 80


def _schema(text: str, *dependencies: tuple[str, str]) -> str:
    parts = [text]
    for name, dependency in dependencies:
        parts.append(f"{_SEPARATOR}\nMSG: {name}\n{dependency}")
    return "\n".join(parts)


_DEP_TIME = ("builtin_interfaces/Time", _TIME)
_DEP_HEADER = ("std_msgs/Header", _HEADER)

#: ROS 2 type name → its schema: the ``.msg`` definition followed by every type it uses.
SCHEMAS: dict[str, str] = {
    "sensor_msgs/msg/Image": _schema(_IMAGE, _DEP_HEADER, _DEP_TIME),
    "sensor_msgs/msg/CameraInfo": _schema(
        _CAMERA_INFO,
        _DEP_HEADER,
        _DEP_TIME,
        ("sensor_msgs/RegionOfInterest", _REGION_OF_INTEREST),
    ),
    "sensor_msgs/msg/PointCloud2": _schema(
        _POINT_CLOUD2, _DEP_HEADER, _DEP_TIME, ("sensor_msgs/PointField", _POINT_FIELD)
    ),
    "tf2_msgs/msg/TFMessage": _schema(
        _TF_MESSAGE,
        ("geometry_msgs/TransformStamped", _TRANSFORM_STAMPED),
        _DEP_HEADER,
        _DEP_TIME,
        ("geometry_msgs/Transform", _TRANSFORM),
        ("geometry_msgs/Vector3", _VECTOR3),
        ("geometry_msgs/Quaternion", _QUATERNION),
    ),
}

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

#: ``sensor_msgs/PointField`` datatype codes by numpy dtype.
POINT_FIELD_TYPES = {
    np.dtype(np.int8): 1,
    np.dtype(np.uint8): 2,
    np.dtype(np.int16): 3,
    np.dtype(np.uint16): 4,
    np.dtype(np.int32): 5,
    np.dtype(np.uint32): 6,
    np.dtype(np.float32): 7,
    np.dtype(np.float64): 8,
}

# -- frames and topics ------------------------------------------------------------------------

#: The root frame of ``/tf``.
WORLD_FRAME = "world"
#: The vehicles' frames, each posed in the world (``docs/design.md``, "Frames").
VEHICLE_FRAMES = ("combine", "tractor", "cart")
TF_TOPIC = "/tf"
TRUTH_SURFACE_TOPIC = "/cart/truth_surface"
IPM_TRUTH_TOPIC = "/ipm/truth_heights"
IPM_TOPIC = "/ipm/heights"
FUSION_TOPIC = "/fusion/heights"
#: The CameraInfo distortion model: the images are rectified and distortion-free, so the
#: coefficients are all zero (chosen: the model ROS's image pipeline expects for that).
DISTORTION_MODEL = "plumb_bob"
_ZERO_DISTORTION = (0.0, 0.0, 0.0, 0.0, 0.0)
#: Every how many loop ticks the loop recording holds the camera images and camera info
#: (chosen: once a second at the seed's 5 Hz, as the rerun recording logs them, so a
#: two-minute run at 1280 × 720 stays under a gigabyte).
LOOP_IMAGE_EVERY = 5
#: Nanoseconds per second (message stamps and log times).
_NS_PER_S = 1_000_000_000


def camera_frame(camera: str, side: str) -> str:
    """The frame id of stereo camera ``camera``'s ``side`` (``left`` / ``right``) optical
    frame (OpenCV axes: x right, y down, z forward), e.g. ``ipm_left``; the dataset names
    the left one's pose ``T_world_ipm_left``."""
    return f"{camera}_{side}"


def camera_topic(camera: str, side: str, what: str) -> str:
    """``/CAM/SIDE/WHAT``, e.g. ``/ipm/left/image_raw``."""
    return f"/{camera}/{side}/{what}"


def lidar_topic(lidar: str) -> str:
    """The point-cloud topic of LiDAR ``lidar``, e.g. ``/lidar/benchmark/points``."""
    return f"/lidar/{lidar}/points"


@dataclass(frozen=True)
class McapSummary:
    """What an export wrote: the file, the frames (dataset frames or loop ticks) and the
    message count per topic."""

    path: Path
    frames: int
    topics: dict[str, int]

    @property
    def messages(self) -> int:
        """Messages in the file."""
        return sum(self.topics.values())

    @property
    def channels(self) -> int:
        """Channels (topics) in the file."""
        return len(self.topics)


# -- message builders -------------------------------------------------------------------------


def stamp_ns(t_s: float) -> int:
    """The stamp of simulation time ``t_s`` (s, finite and >= 0), ns."""
    if not (math.isfinite(t_s) and t_s >= 0.0):
        raise ValueError(f"t_s must be a finite time >= 0 s, got {t_s!r}")
    return round(t_s * _NS_PER_S)


def _header(t_ns: int, frame_id: str) -> dict[str, Any]:
    sec, nanosec = divmod(t_ns, _NS_PER_S)
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame_id}


def image_message(t_ns: int, frame_id: str, image: np.ndarray) -> dict[str, Any]:
    """A ``sensor_msgs/Image`` of (H, W, 3) uint8 (rgb8), (H, W) uint8 (mono8) or (H, W)
    float32 (32FC1), little-endian, rows packed."""
    a = np.asarray(image)
    if a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3:
        encoding, channels = "rgb8", 3
    elif a.dtype == np.uint8 and a.ndim == 2:
        encoding, channels = "mono8", 1
    elif a.dtype == np.float32 and a.ndim == 2:
        encoding, channels = "32FC1", 1
    else:
        raise ValueError(
            "image must be (H, W, 3) uint8, (H, W) uint8 or (H, W) float32, got "
            f"{a.shape} {a.dtype}"
        )
    height, width = a.shape[:2]
    data = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<")).tobytes()
    return {
        "header": _header(t_ns, frame_id),
        "height": height,
        "width": width,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": width * channels * a.dtype.itemsize,
        "data": data,
    }


def camera_info_message(t_ns: int, frame_id: str, rig: Any, side: str) -> dict[str, Any]:
    """A ``sensor_msgs/CameraInfo`` of a rectified rig's (:class:`sensors.StereoCamera`)
    ``side`` camera: K of the left camera (both share it), R = I, and P = the rig's
    ``P2`` (left) or ``P3`` (right: P[0, 3] = −fx·B), all row-major."""
    left = rig.left
    K = np.array(
        [[left.fx, left.skew, left.cx], [0.0, left.fy, left.cy], [0.0, 0.0, 1.0]],
        dtype=np.float64,
    )
    P = np.asarray(rig.P2 if side == "left" else rig.P3, dtype=np.float64)
    return {
        "header": _header(t_ns, frame_id),
        "height": int(left.height),
        "width": int(left.width),
        "distortion_model": DISTORTION_MODEL,
        "d": list(_ZERO_DISTORTION),
        "k": [float(v) for v in K.ravel()],
        "r": [float(v) for v in np.eye(3).ravel()],
        "p": [float(v) for v in P.ravel()],
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def point_cloud_message(
    t_ns: int, frame_id: str, fields: Sequence[tuple[str, np.ndarray]]
) -> dict[str, Any]:
    """A ``sensor_msgs/PointCloud2`` of n points (height 1, width n), little-endian, the
    fields packed in the order given (each (n,) of a dtype of :data:`POINT_FIELD_TYPES`),
    each point padded to a multiple of 4 bytes; dense when every float is finite."""
    arrays = [(name, np.asarray(values)) for name, values in fields]
    n = len(arrays[0][1]) if arrays else 0
    for name, values in arrays:
        if values.ndim != 1 or len(values) != n or values.dtype not in POINT_FIELD_TYPES:
            raise ValueError(
                f"point field {name!r} must be ({n},) of one of "
                f"{', '.join(str(d) for d in POINT_FIELD_TYPES)}, got {values.shape} "
                f"{values.dtype}"
            )
    offsets, offset = [], 0
    for _, values in arrays:
        size = values.dtype.itemsize
        offset = -(-offset // size) * size  # each field at a multiple of its own size
        offsets.append(offset)
        offset += size
    step = -(-offset // 4) * 4
    dtype = np.dtype(
        {
            "names": [name for name, _ in arrays],
            "formats": [values.dtype.newbyteorder("<") for _, values in arrays],
            "offsets": offsets,
            "itemsize": step,
        }
    )
    packed = np.zeros(n, dtype=dtype)
    for name, values in arrays:
        packed[name] = values
    dense = all(bool(np.isfinite(v).all()) for _, v in arrays if v.dtype.kind == "f")
    return {
        "header": _header(t_ns, frame_id),
        "height": 1,
        "width": n,
        "fields": [
            {"name": name, "offset": off, "datatype": POINT_FIELD_TYPES[values.dtype], "count": 1}
            for (name, values), off in zip(arrays, offsets, strict=True)
        ],
        "is_bigendian": False,
        "point_step": step,
        "row_step": step * n,
        "data": packed.tobytes(),
        "is_dense": dense,
    }


def quaternion_xyzw(R: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w), w >= 0, of a (3, 3) rotation matrix (Shepperd's
    method: the largest of the four squared components is taken first, so no division is
    by a small number)."""
    m = np.asarray(R, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    candidates = (trace, m[0, 0], m[1, 1], m[2, 2])
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4)
    elif k == 1:
        s = 2.0 * math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
        q = (s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif k == 2:
        s = 2.0 * math.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
        q = ((m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s)
    norm = math.sqrt(sum(v * v for v in q))
    sign = -1.0 if q[3] < 0.0 else 1.0
    x, y, z, w = (float(sign * v / norm) + 0.0 for v in q)  # + 0.0: no negative zeros
    return x, y, z, w


def transform_stamped(t_ns: int, parent: str, child: str, T: np.ndarray) -> dict[str, Any]:
    """A ``geometry_msgs/TransformStamped`` of the pose ``T`` (4, 4) = ``T_parent_child``,
    which maps child coordinates into the parent frame (what tf2 calls the transform from
    ``parent`` to ``child``)."""
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4) or not np.isfinite(M).all():
        raise ValueError(f"pose {parent} -> {child} must be a finite (4, 4) matrix, got {M.shape}")
    x, y, z, w = quaternion_xyzw(M[:3, :3])
    return {
        "header": _header(t_ns, parent),
        "child_frame_id": child,
        "transform": {
            "translation": {"x": float(M[0, 3]), "y": float(M[1, 3]), "z": float(M[2, 3])},
            "rotation": {"x": x, "y": y, "z": z, "w": w},
        },
    }


def tf_message(t_ns: int, transforms: Sequence[tuple[str, str, np.ndarray]]) -> dict[str, Any]:
    """A ``tf2_msgs/TFMessage`` of (parent, child, T_parent_child) transforms."""
    return {"transforms": [transform_stamped(t_ns, p, c, T) for p, c, T in transforms]}


def surface_fields(heightmap: Any) -> list[tuple[str, np.ndarray]]:
    """The x, y, z (float32, cart frame, m) of every valid cell centre of a
    :class:`scenes.Heightmap`, in row-major (i along x, j along y) order."""
    z = np.asarray(heightmap.z)
    valid = np.asarray(heightmap.valid, dtype=bool) & np.isfinite(z)
    i, j = np.nonzero(valid)
    (x0, y0), (dx, dy) = heightmap.origin_xy_m, heightmap.cell_xy_m
    return [
        ("x", (x0 + i * dx).astype(np.float32)),
        ("y", (y0 + j * dy).astype(np.float32)),
        ("z", z[valid].astype(np.float32)),
    ]


# -- the file ---------------------------------------------------------------------------------


def _mcap() -> tuple[Any, Any]:
    try:
        from mcap_ros2.writer import Writer
    except ImportError as exc:
        raise RuntimeError(
            f"MCAP export needs mcap and mcap-ros2-support ({exc}); install them with: "
            "pip install 'grainsim[ros]'"
        ) from exc
    from mcap.writer import CompressionType

    return Writer, CompressionType


def _check_output(out_path: Path) -> Path:
    """``out_path`` as a file to write (an existing regular file is replaced), or
    :class:`InputError`."""
    if out_path.is_dir():
        raise InputError("out_path", f" {shown(out_path)}: is a directory; name an .mcap file")
    if out_path.exists() and not out_path.is_file():
        raise InputError(
            "out_path", f" {shown(out_path)}: exists and is not a regular file; name an .mcap file"
        )
    for parent in out_path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(
                    "out_path", f" {shown(out_path)}: {shown(parent)} is not a directory"
                )
            break
    return out_path


class _Recording:
    """An MCAP file being written under a temporary name: schemas registered once,
    messages appended in order of log time, renamed into place by :meth:`finish` or
    removed by :meth:`discard`."""

    def __init__(self, out_path: Path) -> None:
        Writer, CompressionType = _mcap()
        self.path = _check_output(Path(out_path))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        self._file: IO[bytes] | None = self._tmp.open("wb")
        try:
            self._writer = Writer(self._file, compression=CompressionType.ZSTD)
            self._schemas = {
                name: self._writer.register_msgdef(name, text) for name, text in SCHEMAS.items()
            }
        except BaseException:
            self.discard()
            raise
        self._last_ns = 0
        self.topics: Counter[str] = Counter()

    def write(self, topic: str, type_name: str, message: dict[str, Any], t_ns: int) -> None:
        if t_ns < self._last_ns:
            raise ValueError(
                f"{topic}: messages must come in order of time, got {t_ns} ns after "
                f"{self._last_ns} ns"
            )
        self._last_ns = t_ns
        self._writer.write_message(
            topic,
            self._schemas[type_name],
            message,
            log_time=t_ns,
            publish_time=t_ns,
            sequence=self.topics[topic],
        )
        self.topics[topic] += 1

    def finish(self, frames: int) -> McapSummary:
        assert self._file is not None
        try:
            self._writer.finish()
            self._file.close()
            self._file = None
            os.replace(self._tmp, self.path)
        except BaseException:
            self.discard()
            raise
        return McapSummary(self.path, frames, dict(sorted(self.topics.items())))

    def discard(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        self._tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def _recording(out_path: Path) -> Iterator[_Recording]:
    rec = _Recording(out_path)
    try:
        yield rec
    except BaseException:
        rec.discard()
        raise


# -- a dataset --------------------------------------------------------------------------------


def _open_dataset(dataset_dir: Path) -> Any:
    """The finished dataset in ``dataset_dir`` (:func:`grainsim.datasets.load`), or
    :class:`InputError` naming what is missing."""
    import json

    from grainsim.datasets import load
    from grainsim.user_files import read_regular_file

    where = shown(dataset_dir)
    if not dataset_dir.is_dir():
        raise InputError("dataset_dir", f" {where}: not a directory holding a grainsim dataset")
    record = dataset_dir / DATASET_RECORD
    if not record.is_file():
        raise InputError(
            "dataset_dir", f" {where}: no {DATASET_RECORD}; not a grainsim dataset folder"
        )
    try:
        info = json.loads(read_regular_file(record, MAX_RECORD_BYTES))
    except (OSError, ValueError, RecursionError) as exc:
        raise InputError(
            "dataset_dir", f" {where}: {DATASET_RECORD} is unreadable: {exc}"
        ) from None
    problem = format_problem(info)
    if problem is not None:
        raise InputError("dataset_dir", f" {where}: not a grainsim dataset ({problem})")
    if not (dataset_dir / MANIFEST).is_file():
        raise InputError(
            "dataset_dir",
            f" {where}: no {MANIFEST}: the dataset is not finished (run `grainsim dataset ... "
            "--resume` to finish it)",
        )
    return load(dataset_dir)


def _pose(row: dict[str, Any], name: str) -> np.ndarray:
    return np.asarray(row[pose_key(name)], dtype=np.float64).reshape(4, 4)


def write_dataset_mcap(dataset_dir: Path, out_path: Path) -> McapSummary:
    """Write the finished dataset in ``dataset_dir`` as the MCAP file ``out_path`` (the
    topics of the module docstring; per frame, at its ``t_s``: ``/tf``, each stereo
    camera's images, camera info, depth, disparity and labels, each LiDAR's points, the
    true grain surface and the IPM grid of the truth).

    Raises :class:`InputError` (nothing written) when ``dataset_dir`` holds no finished
    grainsim dataset or ``out_path`` is a directory or not a regular file; an error while
    writing removes the partial file and is raised.
    """
    data = _open_dataset(Path(dataset_dir))
    cameras = list(data.info["cameras"])
    lidars = list(data.info["lidars"])
    times = data.manifest.column("t_s").to_pylist()
    indices = data.manifest.column("index").to_pylist()
    rows = sorted(range(len(data)), key=lambda k: (float(times[k]), int(indices[k])))
    with _recording(Path(out_path)) as rec:
        for k in rows:
            frame = data[k]
            t = stamp_ns(frame.t_s)
            transforms = [(WORLD_FRAME, v, _pose(frame.meta, v)) for v in VEHICLE_FRAMES]
            for cam in cameras:
                rig = frame.stereo[cam].rig
                left, right = camera_frame(cam, "left"), camera_frame(cam, "right")
                transforms.append((WORLD_FRAME, left, _pose(frame.meta, left)))
                transforms.append((left, right, rig.T_left_right))
            transforms += [(WORLD_FRAME, li, frame.lidar[li].T_world_lidar) for li in lidars]
            rec.write(TF_TOPIC, TF_MESSAGE, tf_message(t, transforms), t)
            for cam in cameras:
                _write_stereo(rec, t, cam, frame.stereo[cam])
            for li in lidars:
                cloud = frame.lidar[li]
                fields = [
                    ("x", cloud.xyz[:, 0]),
                    ("y", cloud.xyz[:, 1]),
                    ("z", cloud.xyz[:, 2]),
                    ("range", cloud.range_m),
                    ("azimuth", cloud.azimuth_rad),
                    ("elevation", cloud.elevation_rad),
                    ("ring", cloud.ring),
                    ("label", cloud.label),
                ]
                rec.write(lidar_topic(li), POINT_CLOUD2, point_cloud_message(t, li, fields), t)
            surface = point_cloud_message(t, "cart", surface_fields(frame.heightmap))
            rec.write(TRUTH_SURFACE_TOPIC, POINT_CLOUD2, surface, t)
            heights = np.asarray(frame.ipm_heights_m, dtype=np.float32)
            rec.write(IPM_TRUTH_TOPIC, IMAGE, image_message(t, "cart", heights), t)
        return rec.finish(len(rows))


def _write_stereo(rec: _Recording, t: int, cam: str, sample: Any) -> None:
    left, right = camera_frame(cam, "left"), camera_frame(cam, "right")
    rec.write(camera_topic(cam, "left", "image_raw"), IMAGE, image_message(t, left, sample.left), t)
    rec.write(
        camera_topic(cam, "right", "image_raw"), IMAGE, image_message(t, right, sample.right), t
    )
    info_left = camera_info_message(t, left, sample.rig, "left")
    info_right = camera_info_message(t, right, sample.rig, "right")
    rec.write(camera_topic(cam, "left", "camera_info"), CAMERA_INFO, info_left, t)
    rec.write(camera_topic(cam, "right", "camera_info"), CAMERA_INFO, info_right, t)
    for what, image in (
        ("depth", np.asarray(sample.depth_m, dtype=np.float32)),
        ("disparity", np.asarray(sample.disparity_px, dtype=np.float32)),
        ("labels", np.asarray(sample.labels, dtype=np.uint8)),
    ):
        rec.write(camera_topic(cam, "left", what), IMAGE, image_message(t, left, image), t)


# -- a closed-loop run ------------------------------------------------------------------------


class LoopMcapRecorder:
    """A closed-loop recorder (``recorder=`` of
    :class:`ipm_eval.loop.closed_loop.ClosedLoop`) writing the MCAP file ``out_path``.

    Per tick, at its time: ``/tf`` (the combine, tractor and cart in the world, every
    stereo camera of the scenario with its right camera, every LiDAR), ``/ipm/heights``
    (the IPM message's grid; NaN when ``not_ready``), ``/ipm/truth_heights`` (the grid of
    the true surface), ``/fusion/heights`` (once the fused estimate is initialised),
    ``/cart/truth_surface``; the perception camera's images and camera info on every
    :data:`LOOP_IMAGE_EVERY`-th tick it was formed (``image_every``), and the perception
    LiDAR's points (cart frame, x y z float64) whenever scanned. The loop forms no depth,
    disparity or labels, so none are recorded.

    Use it as a context manager: leaving the block normally finishes the file
    (:meth:`close`), an exception removes it (:meth:`discard`).
    """

    def __init__(self, out_path: Path, scenario: Any, image_every: int = LOOP_IMAGE_EVERY) -> None:
        if isinstance(image_every, bool) or not isinstance(image_every, int) or image_every < 1:
            raise InputError("image_every", f" must be an integer >= 1, got {image_every!r}")
        from sensors.lidar import Lidar

        self.scenario = scenario
        self.image_every = image_every
        self._camera = scenario.perception.camera
        self._lidar = scenario.perception.lidar
        self._stereo_specs = [c for c in scenario.cameras if c.baseline_m > 0.0]
        self._lidars = [(m.name, Lidar.from_mount_spec(m)) for m in scenario.lidars]
        self._rec: _Recording | None = _Recording(Path(out_path))
        self.path = self._rec.path
        self._ticks = 0
        self.summary: McapSummary | None = None

    def log_tick(self, t_s: float, world: Any, obs: Any, estimate: Any, extra: Any = None) -> None:
        """Record one tick (the signature :class:`~ipm_eval.loop.closed_loop.ClosedLoop`
        calls): ``world`` the tick's :class:`scenes.WorldState`, ``obs`` the IPM message,
        ``estimate`` the fused estimate or None, ``extra`` the perception frame or None
        (inside an outage)."""
        from ipm_eval.perception.ipm_output import IPMOutput
        from sensors.stereo import StereoCamera

        rec = self._rec
        if rec is None:
            raise RuntimeError("LoopMcapRecorder.log_tick: the recording is closed")
        t = stamp_ns(t_s)
        tick = self._ticks
        self._ticks += 1
        stereo = None if extra is None else getattr(extra, "stereo", None)
        transforms = [
            (WORLD_FRAME, v, np.asarray(getattr(world, f"T_world_{v}"), dtype=np.float64))
            for v in VEHICLE_FRAMES
        ]
        for spec in self._stereo_specs:
            rig = (
                stereo.rig
                if stereo is not None and spec.name == self._camera
                else StereoCamera.from_spec(spec, world)
            )
            left, right = camera_frame(spec.name, "left"), camera_frame(spec.name, "right")
            transforms.append((WORLD_FRAME, left, rig.left.T_world_cam))
            transforms.append((left, right, rig.T_left_right))
        transforms += [(WORLD_FRAME, name, lidar.pose(world)) for name, lidar in self._lidars]
        rec.write(TF_TOPIC, TF_MESSAGE, tf_message(t, transforms), t)
        if stereo is not None and tick % self.image_every == 0:
            cam = self._camera
            left, right = camera_frame(cam, "left"), camera_frame(cam, "right")
            for side, frame_id, image in (
                ("left", left, stereo.left),
                ("right", right, stereo.right),
            ):
                msg = image_message(t, frame_id, np.asarray(image, dtype=np.uint8))
                rec.write(camera_topic(cam, side, "image_raw"), IMAGE, msg, t)
            for side, frame_id in (("left", left), ("right", right)):
                info = camera_info_message(t, frame_id, stereo.rig, side)
                rec.write(camera_topic(cam, side, "camera_info"), CAMERA_INFO, info, t)
        points = None if extra is None else getattr(extra, "lidar_points_cart", None)
        if points is not None:
            p = np.asarray(points, dtype=np.float64)
            fields = [("x", p[:, 0]), ("y", p[:, 1]), ("z", p[:, 2])]
            cloud = point_cloud_message(t, "cart", fields)
            rec.write(lidar_topic(self._lidar), POINT_CLOUD2, cloud, t)
        surface = point_cloud_message(t, "cart", surface_fields(world.grain))
        rec.write(TRUTH_SURFACE_TOPIC, POINT_CLOUD2, surface, t)
        truth = IPMOutput.from_heightmap(world.grain, world.cart, "active", t_s, world.impact_xy_m)
        rec.write(
            IPM_TRUTH_TOPIC,
            IMAGE,
            image_message(t, "cart", np.asarray(truth.heights_m, dtype=np.float32)),
            t,
        )
        if obs is not None:
            heights = np.asarray(obs.heights_m, dtype=np.float32)
            rec.write(IPM_TOPIC, IMAGE, image_message(t, "cart", heights), t)
        if estimate is not None and getattr(estimate, "initialised", False):
            fused = np.asarray(estimate.heights_m, dtype=np.float32)
            rec.write(FUSION_TOPIC, IMAGE, image_message(t, "cart", fused), t)

    def close(self) -> McapSummary:
        """Finish the file and move it into place; returns (and keeps in ``summary``) what
        it holds. Closing twice returns the same summary."""
        if self._rec is not None:
            self.summary = self._rec.finish(self._ticks)
            self._rec = None
        assert self.summary is not None
        return self.summary

    def discard(self) -> None:
        """Drop the file being written (a failed run); nothing is left at ``out_path``."""
        if self._rec is not None:
            self._rec.discard()
            self._rec = None

    def __enter__(self) -> LoopMcapRecorder:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()


@dataclass(frozen=True)
class TickRecorders:
    """Several closed-loop recorders as one (``--rerun`` and ``--mcap`` together): each
    tick goes to each, in order."""

    recorders: tuple[Any, ...]

    def log_tick(self, t_s: float, world: Any, obs: Any, estimate: Any, extra: Any = None) -> None:
        """Pass the tick to every recorder."""
        for recorder in self.recorders:
            recorder.log_tick(t_s, world, obs, estimate, extra)


__all__ = [
    "CAMERA_INFO",
    "IMAGE",
    "LOOP_IMAGE_EVERY",
    "POINT_CLOUD2",
    "SCHEMAS",
    "TF_MESSAGE",
    "LoopMcapRecorder",
    "McapSummary",
    "TickRecorders",
    "camera_frame",
    "camera_topic",
    "lidar_topic",
    "write_dataset_mcap",
]
