"""Reading a folder of prediction files (the format is in :mod:`grainsim.scoring`): per
frame, the IPM message (with the cart pose the perception believes, when it gives one) and
the optional disparity, each read back or reported as a :class:`Problem` (missing,
malformed, or a file of no frame) that never stops a run.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grainsim.dataset_format import kitti_decode
from grainsim.errors import shown
from grainsim.user_files import MIB, read_regular_file
from scenes.heightmap import IPM_GRID_SHAPE

if TYPE_CHECKING:
    from ipm_eval import IPMOutput

#: Suffixes of an IPM prediction file, in the order they are looked for.
IPM_SUFFIXES = (".npz", ".json")
#: Suffixes of a disparity prediction file (appended to ``<frame_id>_disparity``).
DISPARITY_SUFFIXES = (".png", ".npy")

#: Largest IPM ``.json`` file read, bytes (chosen: a message is about 10 kB of JSON; 1 MiB
#: leaves room for any indentation). A larger file is malformed.
MAX_JSON_BYTES = MIB
#: Largest IPM ``.npz`` file read, bytes (chosen: a message is a few kB; 64 MiB leaves room
#: for extra arrays a perception stores alongside). A larger file is malformed.
MAX_NPZ_BYTES = 64 * MIB
#: The arrays of an IPM ``.npz`` that are read, and the most bytes each may declare in its
#: ``.npy`` header (chosen: the grid in float64, the largest legitimate member); the grid
#: arrays must declare the shape of the grid itself. Checked before an array is read.
NPZ_MEMBERS = ("heights_m", "mask", "status", "timestamp_s", "impact_cell", "T_world_cart")
#: Shape of the optional cart pose, in the ``.npz`` and as nested lists in the ``.json``.
POSE_SHAPE = (4, 4)
MAX_NPZ_MEMBER_BYTES = IPM_GRID_SHAPE[0] * IPM_GRID_SHAPE[1] * 8
#: Largest disparity file read: this many bytes per ground-truth pixel (a float64 ``.npy``)
#: plus :data:`DISPARITY_SLACK_BYTES` (chosen: headers, and PNG coding that grows a little).
MAX_DISPARITY_BYTES_PER_PX = 8
DISPARITY_SLACK_BYTES = MIB
#: Largest predicted height read, m, either side of the rim (chosen: the squares of the
#: errors of all 576 cells still sum to a finite float64, so every figure of a frame is
#: finite). Heights are compared in float64: one that float32 cannot hold (3.4e38 m and
#: over) is a wrong height, not an unseen cell.
MAX_HEIGHT_M = 1e150
#: Largest coordinate of a predicted cart pose's translation read, m (chosen as
#: :data:`MAX_HEIGHT_M`: its difference from the true pose, turned into the true cart's
#: frame, and that vector's length stay finite in float64).
MAX_POSE_TRANSLATION_M = 1e150

_ZIP_MAGIC = b"PK\x03\x04"
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class Problem:
    """A prediction file that was not scored.

    ``kind``: ``"missing"``, ``"malformed"`` or ``"unmatched"`` (a file of no frame).
    ``prediction``: ``"ipm"``, ``"disparity"`` or ``""`` (unmatched). ``frame_id`` is
    empty for unmatched files; ``file`` is the name in the predictions folder (for a
    missing frame, the names looked for).
    """

    frame_id: str
    file: str
    kind: str
    prediction: str
    reason: str

    def line(self) -> str:
        """One line for stderr (the name quoted when it holds control characters)."""
        return f"predictions: {shown(self.file)}: {self.kind}: {self.reason}"


@dataclass(frozen=True, eq=False)
class IPMPrediction:
    """An IPM prediction file read back: the message, and its heights in float64.

    ``heights_m``: (32, 18) float64, m relative to the near rim, NaN = not seen; the
    message's float32 heights, except where a seen height is too large for float32 (the
    message holds inf there), which hold the file's height quantised in float64.
    ``T_world_cart``: (4, 4) float64 rigid cart pose the perception believes, world frame,
    m (:func:`checked_pose`), or None when the file gives none.
    """

    message: IPMOutput
    heights_m: np.ndarray
    T_world_cart: np.ndarray | None = None


def checked_pose(value: Any) -> np.ndarray:
    """A predicted cart pose as (4, 4) float64; ValueError naming ``T_world_cart`` unless
    it is finite and rigid (:func:`ipm_eval.metrics.tracking.rigid_pose`: rotation
    orthonormal to 1e-6, determinant +1, bottom row (0, 0, 0, 1)) with every translation
    coordinate within ±:data:`MAX_POSE_TRANSLATION_M` m."""
    from ipm_eval.metrics.tracking import rigid_pose

    pose = rigid_pose(value, "IPM T_world_cart")
    if not np.all(np.abs(pose[:3, 3]) <= MAX_POSE_TRANSLATION_M):
        raise ValueError(
            f"IPM T_world_cart translation must be within ±{MAX_POSE_TRANSLATION_M:g} m, got "
            f"{pose[:3, 3].tolist()!r}"
        )
    return pose


def _json_pose(value: Any) -> np.ndarray | None:
    """The ``T_world_cart`` of an IPM JSON document: None when absent or null, else 4 lists
    of 4 numbers read as :func:`checked_pose`."""
    if value is None:
        return None
    rows, cols = POSE_SHAPE
    if not (
        isinstance(value, list)
        and len(value) == rows
        and all(isinstance(r, list) and len(r) == cols for r in value)
        and all(isinstance(v, int | float) and not isinstance(v, bool) for r in value for v in r)
    ):
        raise ValueError(
            f"IPM JSON T_world_cart must be {rows} lists of {cols} numbers (a row-major pose) "
            f"or null, got {_summary(value)}"
        )
    return checked_pose(np.array(value, dtype=np.float64))


def _summary(value: Any) -> str:
    """What a JSON value is, briefly: its type, and its length for a list."""
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return type(value).__name__


def _quantised_f64(heights_m: np.ndarray) -> np.ndarray:
    """Heights on the 5 cm grid as :func:`ipm_eval.perception.ipm_output.quantise_heights`
    rounds them, kept in float64."""
    from ipm_eval.perception.ipm_output import HEIGHT_STEP_M, QUANT_TIE_TOL_STEPS

    r = np.asarray(heights_m, dtype=np.float64) / HEIGHT_STEP_M
    k = np.sign(r) * np.floor(np.abs(r) + 0.5 + QUANT_TIE_TOL_STEPS)
    return k * HEIGHT_STEP_M + 0.0


def _checked_heights(message: IPMOutput, raw_m: np.ndarray) -> np.ndarray:
    """The float64 heights of :class:`IPMPrediction`; ValueError naming the first cell
    seen whose height is beyond :data:`MAX_HEIGHT_M`."""
    heights = message.heights_m.astype(np.float64)
    seen = ~np.isnan(heights)
    raw = np.where(seen, np.asarray(raw_m, dtype=np.float64), 0.0)
    beyond = seen & ~(np.abs(raw) <= MAX_HEIGHT_M)
    if np.any(beyond):
        i, j = np.argwhere(beyond)[0]
        raise ValueError(
            f"IPM heights_m must be within ±{MAX_HEIGHT_M:g} m where the mask is true, got "
            f"{float(raw[i, j])!r} m at cell ({i}, {j})"
        )
    overflowed = np.isinf(heights)
    heights[overflowed] = _quantised_f64(raw[overflowed])
    return heights


def _read_json(data: bytes) -> IPMPrediction:
    from ipm_eval import IPMOutput

    try:
        doc = json.loads(data)
    except json.JSONDecodeError as exc:
        raise ValueError(f"IPM JSON text is not valid JSON: {exc}") from None
    except RecursionError:
        raise ValueError("IPM JSON text nests arrays or objects too deeply to parse") from None
    with np.errstate(over="ignore"):  # float32 inf for |h| >= 3.4e38 m: _checked_heights
        message = IPMOutput.from_dict(doc)
    raw = np.array(
        [[math.nan if v is None else v for v in row] for row in doc["heights_m"]],
        dtype=np.float64,
    )
    pose = _json_pose(doc.get("T_world_cart"))
    return IPMPrediction(message, _checked_heights(message, raw), pose)


def _npy_header(member: Any) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """The shape and dtype an ``.npy`` stream declares (nothing more is read)."""
    version = np.lib.format.read_magic(member)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(member)
    elif version == (2, 0):
        shape, _, dtype = np.lib.format.read_array_header_2_0(member)
    else:
        raise ValueError(f".npy format version {version[0]}.{version[1]} is not read (1.0, 2.0)")
    if any(n < 0 for n in shape):
        raise ValueError(f".npy header declares a negative shape {tuple(shape)}")
    return tuple(shape), dtype


def _check_npz_members(data: bytes) -> None:
    """ValueError when an array of :data:`NPZ_MEMBERS` declares more than it may: a grid
    array a shape other than the grid's, any of them more than
    :data:`MAX_NPZ_MEMBER_BYTES`. Only the ``.npy`` headers are read."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        names = set(archive.namelist())
        for key in NPZ_MEMBERS:
            if f"{key}.npy" not in names:
                continue
            with archive.open(f"{key}.npy") as member:
                shape, dtype = _npy_header(member)
            if key in ("heights_m", "mask") and shape != IPM_GRID_SHAPE:
                raise ValueError(
                    f"IPM npz {key} must have shape {IPM_GRID_SHAPE}, got {shape} (declared)"
                )
            if key == "T_world_cart" and shape != POSE_SHAPE:
                raise ValueError(
                    f"IPM npz T_world_cart must have shape {POSE_SHAPE}, got {shape} (declared)"
                )
            nbytes = math.prod(shape) * dtype.itemsize
            if nbytes > MAX_NPZ_MEMBER_BYTES:
                raise ValueError(
                    f"IPM npz {key} declares a {dtype} array of shape {shape} ({nbytes} bytes); "
                    f"at most {MAX_NPZ_MEMBER_BYTES} bytes are read"
                )


def _read_npz(path: Path, data: bytes) -> IPMPrediction:
    from ipm_eval import IPMOutput

    if data[:4] != _ZIP_MAGIC:
        raise ValueError("not an .npz (zip) file")
    _check_npz_members(data)
    with np.errstate(over="ignore"):  # float32 inf for |h| >= 3.4e38 m: _checked_heights
        message = IPMOutput.from_npz(path)
    with np.load(io.BytesIO(data), allow_pickle=False) as arrays:
        raw = np.asarray(arrays["heights_m"])
        given = np.asarray(arrays["T_world_cart"]) if "T_world_cart" in arrays else None
    pose = None if given is None else checked_pose(given)
    return IPMPrediction(message, _checked_heights(message, raw), pose)


def read_ipm_prediction(
    pred_dir: Path, fid: str
) -> tuple[IPMPrediction | None, str, Problem | None]:
    """The IPM message of frame ``fid`` in ``pred_dir``.

    Returns (prediction or None, file name or "", problem or None). Only a regular file of
    at most :data:`MAX_NPZ_BYTES` (``.npz``) or :data:`MAX_JSON_BYTES` (``.json``) is read,
    an ``.npz`` array only once its header declares what :data:`NPZ_MEMBERS` allows; any
    other file, and one that does not parse (nested too deeply, a number out of range, a
    seen height that is not finite or beyond :data:`MAX_HEIGHT_M`, a ``T_world_cart``
    that :func:`checked_pose` refuses), is malformed.
    """
    present = [fid + s for s in IPM_SUFFIXES if (pred_dir / (fid + s)).exists()]
    if not present:
        names = " or ".join(fid + s for s in IPM_SUFFIXES)
        return None, "", Problem(fid, names, "missing", "ipm", "no prediction file")
    if len(present) > 1:
        reason = f"both {' and '.join(present)} exist; keep one"
        return None, present[0], Problem(fid, present[0], "malformed", "ipm", reason)
    name = present[0]
    path = pred_dir / name
    try:
        if name.endswith(".npz"):
            prediction = _read_npz(path, read_regular_file(path, MAX_NPZ_BYTES))
        else:
            prediction = _read_json(read_regular_file(path, MAX_JSON_BYTES))
    except (
        OSError,
        ValueError,
        TypeError,
        KeyError,
        EOFError,
        OverflowError,
        RecursionError,
        zipfile.BadZipFile,
    ) as exc:
        return None, name, Problem(fid, name, "malformed", "ipm", _one_line(exc))
    return prediction, name, None


def _read_disparity_png(data: bytes, shape: tuple[int, int]) -> np.ndarray:
    import cv2

    if data[:8] != _PNG_MAGIC or data[12:16] != b"IHDR":
        raise ValueError("expected a 16-bit grey KITTI PNG, got a file that is not a PNG")
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if (height, width) != shape:
        raise ValueError(f"shape {(height, width)}, but the ground truth is {shape} (H, W)")
    coded = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if coded is None or coded.dtype != np.uint16 or coded.ndim != 2:
        what = "unreadable" if coded is None else f"{coded.dtype} {coded.shape}"
        raise ValueError(f"expected a 16-bit grey KITTI PNG, got {what}")
    return kitti_decode(coded).astype(np.float64)


def _read_disparity_npy(data: bytes, shape: tuple[int, int]) -> np.ndarray:
    stream = io.BytesIO(data)
    try:
        declared, dtype = _npy_header(stream)
    except ValueError:
        raise ValueError("expected a float .npy array of disparities, px") from None
    if dtype.kind not in "fiu" or dtype.itemsize > MAX_DISPARITY_BYTES_PER_PX:
        raise ValueError("expected a float .npy array of disparities, px")
    if declared != shape:
        raise ValueError(f"shape {declared}, but the ground truth is {shape} (H, W)")
    stream.seek(0)
    array = np.lib.format.read_array(stream, allow_pickle=False)
    return np.asarray(array).astype(np.float64)


def read_disparity_prediction(
    pred_dir: Path, fid: str, shape: tuple[int, int] | None
) -> tuple[np.ndarray | None, str, Problem | None]:
    """The predicted disparity of frame ``fid``, (H, W) float px, NaN = no estimate.

    ``shape``: the ground truth's (H, W), or None when the dataset holds no disparity.
    Returns (disparity or None, file name or "", problem or None); no file is no problem.
    Only a regular file of at most :data:`MAX_DISPARITY_BYTES_PER_PX` bytes per pixel of
    ``shape`` (plus :data:`DISPARITY_SLACK_BYTES`) is read, and an image or array only once
    its header declares ``shape``.
    """
    stem = f"{fid}_disparity"
    present = [stem + s for s in DISPARITY_SUFFIXES if (pred_dir / (stem + s)).exists()]
    if not present:
        return None, "", None
    name = present[0]
    if len(present) > 1:
        reason = f"both {' and '.join(present)} exist; keep one"
        return None, name, Problem(fid, name, "malformed", "disparity", reason)
    if shape is None:
        reason = "the dataset holds no ground-truth disparity (no stereo camera)"
        return None, name, Problem(fid, name, "malformed", "disparity", reason)
    path = pred_dir / name
    limit = shape[0] * shape[1] * MAX_DISPARITY_BYTES_PER_PX + DISPARITY_SLACK_BYTES
    try:
        data = read_regular_file(path, limit)
        if name.endswith(".png"):
            disparity = _read_disparity_png(data, shape)
        else:
            disparity = _read_disparity_npy(data, shape)
    except (OSError, ValueError, EOFError) as exc:
        return None, name, Problem(fid, name, "malformed", "disparity", _one_line(exc))
    return disparity, name, None


def unmatched_files(pred_dir: Path, frame_ids: Sequence[str], skip: set[str]) -> list[Problem]:
    """The files of ``pred_dir`` with a prediction suffix that belong to none of the frames
    ``frame_ids`` (hidden files and the names in ``skip`` left out), in name order."""
    expected = {fid + s for fid in frame_ids for s in IPM_SUFFIXES}
    expected |= {f"{fid}_disparity{s}" for fid in frame_ids for s in DISPARITY_SUFFIXES}
    suffixes = set(IPM_SUFFIXES) | set(DISPARITY_SUFFIXES)
    return [
        Problem("", p.name, "unmatched", "", "belongs to no frame of the dataset (ignored)")
        for p in sorted(pred_dir.iterdir(), key=lambda p: p.name)
        if p.suffix in suffixes
        and not p.name.startswith(".")
        and p.name not in expected
        and p.name not in skip
    ]


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
