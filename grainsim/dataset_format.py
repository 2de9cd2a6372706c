"""The dataset contract: what a ``grainsim dataset`` folder holds and how its files are
named and coded. The writer (:mod:`grainsim.dataset_frame`, :mod:`grainsim.dataset_writer`),
the loader (:mod:`grainsim.datasets`) and the scorer (:mod:`grainsim.scoring`) take every
name, tag and scale from here.

A dataset folder ``DIR`` holds :data:`DATASET_ENTRIES`: ``dataset.json`` (what identifies
the dataset, ``format`` :data:`DATASET_FORMAT`, ``version`` :data:`DATASET_VERSION`),
``frames/``, ``manifest.parquet`` (one row per frame), ``labels_legend.json`` (label id →
name and colour, :func:`legend_json`) and the dataset card ``README.md``; while a run
writes, also its lock file :data:`LOCK_FILE`, which is not part of the dataset and is
removed when the run ends. Frame k is the folder ``frames/NNNNNN`` (:func:`frame_id`: six
digits, zero-padded); per frame, only what the chosen sensors need is written:

=========================  ==========================================================
file                       content
=========================  ==========================================================
``CAM_left.png``           (H, W, 3) uint8 sRGB, the left image as the camera delivers it
``CAM_right.png``          the right image
``CAM_depth.npy``          (H, W) float32 depth along the left optical axis, m, NaN = none
``CAM_depth.png``          the same as KITTI uint16 PNG: value = depth·256 m, 0 = invalid
``CAM_disparity.png``      KITTI uint16 PNG: value = disparity·256 px, 0 = invalid (the
                           only disparity file: ``kitti_decode`` gives float32 px)
``CAM_labels.png``         8-bit grey PNG, pixel value = label id (``labels_legend.json``),
                           as Cityscapes' ``labelIds``: OpenCV and PIL read the ids
``CAM_labels_colour.png``  (H, W, 3) uint8 RGB picture of the labels in the legend's
                           colours, for viewing (:func:`label_colours`)
``CAM_calib.json``         the rectified rig (:meth:`sensors.StereoCamera.to_json`)
``CAM_calib.txt``          KITTI calib text (with ``Tr_velo_to_cam`` of the first LiDAR)
``LIDAR.pcd``              binary PCD v0.7: x y z (m, LiDAR frame) range (m) azimuth
                           elevation (rad) ring (uint16) label (uint8), returns only
``heightmap.npz``          ground truth: ``z`` (nx, ny) float32 cart-frame height, m, NaN
                           = invalid; ``valid``; ``origin_xy_m``, ``cell_xy_m`` (2,) m (the
                           ``initial_fill: heightmap`` format); ``ipm_heights_m`` (32, 18)
                           float32 height above the near rim, m, 5 cm steps, NaN = not
                           seen; ``ipm_impact_cell`` (2,) int32, (-1, -1) = none
``frame.json``             the frame's manifest row
=========================  ==========================================================

``CAM`` is a stereo camera's name (:func:`camera_file`), ``LIDAR`` a LiDAR's
(:func:`lidar_file`). The manifest names a frame's files in columns ``file_NAME``
(:data:`FILE_COLUMN_PREFIX`, paths relative to ``DIR``) and its poses in columns
``T_world_NAME`` (:func:`pose_key`: 16 float64, row-major).

A file name means one thing in every command: ``grainsim render`` writes
``<camera>_t<T>_depth.png`` as the same KITTI uint16 depth and ``_labels.png`` as the
same grey ids (:data:`RENDER_FILE_SUFFIXES`); its pictures for viewing end in
``_colour.png``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from render.geometry import LABEL_COLOURS, Label
from sensors.lidar import METHODS

#: Format tag and version of ``dataset.json``.
DATASET_FORMAT = "grainsim.dataset"
DATASET_VERSION = 2
#: Format tag and version of the scores file ``grainsim score`` writes (3: the cart pose
#: errors of a prediction that gives its own pose, per frame and in ``overall.cart_pose``).
SCORES_FORMAT = "grainsim.scores"
SCORES_VERSION = 3

#: Names at the top of a dataset folder.
DATASET_RECORD = "dataset.json"
FRAMES_DIR = "frames"
MANIFEST = "manifest.parquet"
LEGEND = "labels_legend.json"
CARD = "README.md"
#: Names a dataset folder holds (``--overwrite`` removes exactly these).
DATASET_ENTRIES = (DATASET_RECORD, FRAMES_DIR, MANIFEST, LEGEND, CARD)
#: Largest ``dataset.json`` and ``labels_legend.json`` a reader reads, bytes (chosen: both
#: are a few kB; 1 MiB).
MAX_RECORD_BYTES = 1 << 20
#: The lock file a run holds in the dataset folder while it writes (holding the run's pid);
#: not part of the dataset: the run removes it when it ends.
LOCK_FILE = ".grainsim-dataset.lock"

#: A frame's manifest row, in its folder.
FRAME_RECORD = "frame.json"
#: A frame's ground-truth heightmap and IPM grid, and the arrays it holds.
HEIGHTMAP_FILE = "heightmap.npz"
HEIGHTMAP_ARRAYS = ("z", "valid", "origin_xy_m", "cell_xy_m", "ipm_heights_m", "ipm_impact_cell")
#: ``ipm_impact_cell`` of a frame whose stream lands in no cell.
NO_IMPACT_CELL = (-1, -1)
#: A stereo camera's files in a frame: ``CAM_<suffix>`` (see the module docstring).
CAMERA_FILE_SUFFIXES = (
    "left.png",
    "right.png",
    "depth.npy",
    "depth.png",
    "disparity.png",
    "labels.png",
    "labels_colour.png",
    "calib.json",
    "calib.txt",
)
#: ``grainsim render``'s files of one still: ``<camera>_t<T>_<suffix>``. ``depth.png`` and
#: ``labels.png`` are coded as a dataset's files of the same suffix; ``depth_colour.png``
#: (false-colour depth) and ``labels_colour.png`` are pictures for viewing.
RENDER_FILE_SUFFIXES = (
    "rgb.png",
    "depth.npy",
    "depth.png",
    "depth_colour.png",
    "labels.png",
    "labels_colour.png",
    "labels_legend.json",
)
#: The fields of a LiDAR's PCD file, in order.
LIDAR_FIELDS = ("x", "y", "z", "range", "azimuth", "elevation", "ring", "label")
#: Prefix of the manifest columns holding a frame's file paths.
FILE_COLUMN_PREFIX = "file_"

#: Sensors a dataset can hold, in the order a dataset lists them.
SENSORS = ("stereo", "lidar")
#: The LiDAR scan method a dataset uses unless asked otherwise.
DEFAULT_LIDAR_METHOD = "raycast"
#: LiDAR scan methods (:data:`sensors.lidar.METHODS`), the default first.
LIDAR_METHODS: tuple[str, ...] = (
    DEFAULT_LIDAR_METHOD,
    *(m for m in METHODS if m != DEFAULT_LIDAR_METHOD),
)

#: KITTI's 16-bit PNG scale: stored value = quantity · 256 (0 = invalid).
KITTI_SCALE = 256.0


def frame_id(index: int) -> str:
    """The folder name of frame ``index`` under ``frames/`` (six digits, e.g. ``000042``);
    prediction files of the frame start with it too."""
    return f"{index:06d}"


def frame_dir(out: str | Path, index: int) -> Path:
    """The folder of frame ``index`` in the dataset folder ``out``."""
    return Path(out) / FRAMES_DIR / frame_id(index)


def frame_path(index: int, name: str) -> str:
    """The path of file ``name`` of frame ``index``, relative to the dataset folder (as the
    manifest and ``frame.json`` list it)."""
    return f"{FRAMES_DIR}/{frame_id(index)}/{name}"


def camera_file(camera: str, suffix: str) -> str:
    """The file name of stereo camera ``camera``'s ``suffix`` (one of
    :data:`CAMERA_FILE_SUFFIXES`), e.g. ``ipm_left.png``."""
    if suffix not in CAMERA_FILE_SUFFIXES:
        raise ValueError(f"suffix must be one of {', '.join(CAMERA_FILE_SUFFIXES)}, got {suffix!r}")
    return f"{camera}_{suffix}"


def lidar_file(lidar: str) -> str:
    """The file name of LiDAR ``lidar``'s point cloud, e.g. ``benchmark.pcd``."""
    return f"{lidar}.pcd"


def frame_files(cameras: Sequence[str], lidars: Sequence[str]) -> tuple[str, ...]:
    """The names of every file of a frame but ``frame.json``, sorted, for a dataset of
    these stereo cameras and LiDARs (``dataset.json``'s ``cameras`` and ``lidars``)."""
    names = [HEIGHTMAP_FILE, *(lidar_file(name) for name in lidars)]
    names += [camera_file(cam, suffix) for cam in cameras for suffix in CAMERA_FILE_SUFFIXES]
    return tuple(sorted(names))


def pose_key(name: str) -> str:
    """The manifest column (and ``frame.json`` key) of the pose of ``name`` in the world:
    16 float64, row-major ``T_world_<name>``."""
    return f"T_world_{name}"


def format_problem(record: Any) -> str | None:
    """Why a parsed ``dataset.json`` is not of :data:`DATASET_FORMAT`, or None."""
    if isinstance(record, dict) and record.get("format") == DATASET_FORMAT:
        return None
    got = record.get("format") if isinstance(record, dict) else type(record).__name__
    return f"{DATASET_RECORD} format must be {DATASET_FORMAT!r}, got {got!r}"


# -- codings --------------------------------------------------------------------------------


def kitti_uint16(values: np.ndarray) -> np.ndarray:
    """(H, W) float → (H, W) uint16 KITTI encoding: round(value·256), 0 where the value
    is NaN, <= 0 or too large for 16 bits; a valid value that would round to 0 is 1."""
    v = np.asarray(values, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(v) & (v > 0.0) & (v * KITTI_SCALE < 65535.5)
    coded = np.zeros(v.shape, dtype=np.uint16)
    coded[ok] = np.clip(np.round(v[ok] * KITTI_SCALE), 1, 65535).astype(np.uint16)
    return coded


def kitti_decode(coded: np.ndarray) -> np.ndarray:
    """(H, W) uint16 KITTI PNG values → (H, W) float32 quantity (value / 256; NaN where 0)."""
    out = coded.astype(np.float32) / np.float32(KITTI_SCALE)
    out[coded == 0] = np.nan
    return out


def label_name(label: Label) -> str:
    """The name of a label in the legend, e.g. ``grain``."""
    return label.name.lower()


def label_palette() -> np.ndarray:
    """(256, 3) uint8 colour of each label id (:data:`render.geometry.LABEL_COLOURS`),
    black for ids no label has."""
    palette = np.zeros((256, 3), dtype=np.uint8)
    for label, colour in LABEL_COLOURS.items():
        palette[int(label)] = colour
    return palette


def label_colours(labels: np.ndarray) -> np.ndarray:
    """(H, W) label ids → (H, W, 3) uint8 RGB picture in the legend's colours (the
    ``_labels_colour.png`` files)."""
    ids = np.asarray(labels)
    if ids.ndim != 2 or not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"labels must be (H, W) integer ids, got {ids.dtype} {ids.shape}")
    if ids.size and (ids.min() < 0 or ids.max() > 255):
        raise ValueError(f"label ids must be in [0, 255], got [{ids.min()}, {ids.max()}]")
    return label_palette()[ids.astype(np.uint8)]


def legend() -> dict[str, dict[str, Any]]:
    """Label id (as text) → ``{"name": ..., "rgb": [r, g, b]}`` for every label."""
    return {
        str(int(label)): {"name": label_name(label), "rgb": list(LABEL_COLOURS[label])}
        for label in Label
    }


def legend_json() -> str:
    """The text of ``labels_legend.json`` (and of every label legend grainsim writes)."""
    return json.dumps(legend(), indent=2) + "\n"


# -- what dataset.json and the card state about the geometry --------------------------------

#: How the IPM grid's indices run, as ``dataset.json`` states it
#: (:data:`scenes.heightmap.IPM_GRID_SHAPE`, :meth:`scenes.Heightmap.covering`).
IPM_GRID_AXES = (
    "cart frame; i along +x from the back (x = -L/2), j along +y from the near rim "
    "(y = -W/2); origin_xy_m is the centre of cell (0, 0)"
)


def cart_geometry(cart: Any) -> dict[str, Any]:
    """What rebuilds a cart's IPM grid (``dataset.json`` ``carts[name]``): the interior,
    rim and wall of the :class:`scenes.CartSpec` ``cart`` and its IPM grid's shape, cell
    size, cell (0, 0) centre and edges, m in the cart frame."""
    from scenes.heightmap import IPM_GRID_SHAPE, Heightmap

    grid = Heightmap.covering(cart.length_m, cart.width_m, IPM_GRID_SHAPE)
    return {
        "interior_length_m": cart.length_m,
        "interior_width_m": cart.width_m,
        "rim_z_m": cart.rim_z_m,
        "wall_thickness_m": cart.wall_thickness_m,
        "floor_height_m": cart.floor_height_m,
        "ipm_grid": {
            "shape": list(IPM_GRID_SHAPE),
            "cell_xy_m": list(grid.cell_xy_m),
            "origin_xy_m": list(grid.origin_xy_m),
            "extent_m": list(grid.extent_m()),
            "axes": IPM_GRID_AXES,
        },
    }


def sensor_noise(cameras: Sequence[Any], lidars: Sequence[Any]) -> dict[str, Any]:
    """Each sensor's noise model (``dataset.json`` ``noise``): a stereo camera's
    :class:`scenes.NoiseSpec` fields, a LiDAR's range noise (σ = range_noise_m +
    range_noise_per_m · range, m) and dropout probability as its preset resolves them."""
    import dataclasses

    from sensors.lidar import Lidar

    out: dict[str, Any] = {c.name: dataclasses.asdict(c.imaging.noise) for c in cameras}
    for mount in lidars:
        spec = Lidar.from_mount_spec(mount).spec
        out[mount.name] = {
            "range_noise_m": spec.range_noise_m,
            "range_noise_per_m": spec.range_noise_per_m,
            "dropout": spec.dropout,
        }
    return out


def card_files(cameras: Sequence[str], lidars: Sequence[str]) -> list[str]:
    """The dataset card's section on the files (Markdown lines): per file its dtype,
    units, invalid values and conventions, for a dataset of these stereo cameras and
    LiDARs."""
    cams = ", ".join(f"`{c}`" for c in cameras) or "none"
    lids = ", ".join(f"`{li}`" for li in lidars) or "none"
    return [
        "## Files",
        "",
        f"Stereo cameras: {cams}; LiDARs: {lids}. `frames/NNNNNN/` (six digits) holds frame",
        "NNNNNN; `CAM` below is a stereo camera's name, `LIDAR` a LiDAR's.",
        "",
        "| file | dtype, shape | units, invalid | conventions |",
        "|---|---|---|---|",
        "| `CAM_left.png`, `CAM_right.png` | uint8 (H, W, 3) sRGB | as the camera delivers it, "
        "raindrops and lens dirt included | rectified pair, same intrinsics |",
        "| `CAM_depth.npy` | float32 (H, W) | m; NaN = nothing hit | depth along the left "
        "optical axis (camera z), not the range to the camera centre |",
        "| `CAM_depth.png` | uint16 (H, W) | KITTI: value = depth · 256 m, 0 = invalid | "
        "the same depth; read with `cv2.IMREAD_UNCHANGED` |",
        "| `CAM_disparity.png` | uint16 (H, W) | KITTI: value = disparity · 256 px, "
        "0 = invalid (no hit, or not seen by the right camera) | left disparity f·B/Z; the "
        "only disparity file (value / 256 gives px) |",
        "| `CAM_labels.png` | uint8 (H, W), 8-bit grey PNG | pixel value = label id "
        "(`labels_legend.json`), as Cityscapes' `labelIds`: `cv2.imread(p, "
        "cv2.IMREAD_UNCHANGED)` and PIL return the ids | of the left view |",
        "| `CAM_labels_colour.png` | uint8 (H, W, 3) RGB | the labels in the legend's colours "
        "| for viewing only; read the ids from `CAM_labels.png` |",
        "| `CAM_calib.json` | JSON | intrinsics px, baseline m, `T_world_left` nested 4 × 4 | "
        "the rectified rig |",
        "| `CAM_calib.txt` | KITTI calib text | P0-P3 3 × 4 row-major, `Tr_velo_to_cam` "
        "(first LiDAR → left camera) m | P3[0, 3] = −f·B, all in the left camera's frame |",
        "| `LIDAR.pcd` | binary PCD v0.7 | x y z, range m (LiDAR frame); azimuth, elevation "
        "rad; ring uint16; label uint8; returns only | label uses the image legend |",
        "| `heightmap.npz` | `z` float32 (nx, ny), `valid` bool, `origin_xy_m`, `cell_xy_m` "
        "float64 (2,) | m, cart frame; NaN where not `valid` | i along x, j along y; "
        "`origin_xy_m` is the centre of cell (0, 0) |",
        "| `heightmap.npz` IPM | `ipm_heights_m` float32 (32, 18), `ipm_impact_cell` "
        "int32 (2,) | m relative to the rim (z − rim_z_m), 5 cm steps, NaN = not seen; "
        "(−1, −1) = no impact cell | grid in `dataset.json` `carts[cart].ipm_grid` |",
        "| `frame.json` | JSON | the frame's manifest row | poses as below |",
        "",
        "Conventions:",
        "",
        "- Poses `T_world_X` are 16 float64 in row-major order (`np.reshape(v, (4, 4))`); "
        "`T_world_X` maps X coordinates to world coordinates, `p_world = T @ p_X`.",
        "- World: x along the travel direction, y left, z up. Camera frames are OpenCV's "
        "(x right, y down, z forward); a LiDAR's frame has x forward, y left, z up.",
        "- Pixel centres sit at integer coordinates: the top-left pixel's centre is (0, 0) "
        "and the default principal point is cx = (W − 1)/2, cy = (H − 1)/2.",
        "- Cart frame: origin at the centre of the inner floor's footprint, z = 0 at the "
        "lowest floor point, x forward, y left, z up; the rim is at `rim_z_m`. The cart "
        "runs on the combine's left, so the near rim (nearest the combine) is the −y rim.",
        "- Labels and depth are the scene's geometry: they ignore raindrops and lens dirt, "
        "which only the images show.",
        "- `dataset.json` holds each cart's interior, rim, wall and IPM grid (`carts`, by the "
        "manifest's `cart` name) and each sensor's noise model (`noise`).",
        "",
    ]


def geometry_record(
    carts: Sequence[Any], cameras: Sequence[Any], lidars: Sequence[Any]
) -> dict[str, Any]:
    """The ``dataset.json`` fields that rebuild the IPM grid and describe the sensors'
    noise: ``carts`` (cart name → :func:`cart_geometry`, for every cart a frame may have)
    and ``noise`` (:func:`sensor_noise` of the recorded stereo cameras and LiDARs)."""
    return {
        "carts": {cart.name: cart_geometry(cart) for cart in carts},
        "noise": sensor_noise(cameras, lidars),
    }
