"""Reading a folder of prediction files (the format is in :mod:`grainsim.scoring`): per
frame, the IPM message and the optional disparity, each read back or reported as a
:class:`Problem` (missing, malformed, or a file of no frame) that never stops a run.
"""

from __future__ import annotations

import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from grainsim.dataset_format import kitti_decode

if TYPE_CHECKING:
    from ipm_eval import IPMOutput

#: Suffixes of an IPM prediction file, in the order they are looked for.
IPM_SUFFIXES = (".npz", ".json")
#: Suffixes of a disparity prediction file (appended to ``<frame_id>_disparity``).
DISPARITY_SUFFIXES = (".png", ".npy")

_ZIP_MAGIC = b"PK\x03\x04"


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
        """One line for stderr."""
        return f"predictions: {self.file}: {self.kind}: {self.reason}"


def read_ipm_prediction(pred_dir: Path, fid: str) -> tuple[IPMOutput | None, str, Problem | None]:
    """The IPM message of frame ``fid`` in ``pred_dir``.

    Returns (message or None, file name or "", problem or None).
    """
    from ipm_eval import IPMOutput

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
            with path.open("rb") as f:
                if f.read(4) != _ZIP_MAGIC:
                    raise ValueError("not an .npz (zip) file")
            with zipfile.ZipFile(path):  # a broken archive fails here, file closed
                pass
            message = IPMOutput.from_npz(path)
        else:
            message = IPMOutput.from_json(path.read_bytes())
    except (OSError, ValueError, TypeError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        return None, name, Problem(fid, name, "malformed", "ipm", _one_line(exc))
    return message, name, None


def read_disparity_prediction(
    pred_dir: Path, fid: str, shape: tuple[int, int] | None
) -> tuple[np.ndarray | None, str, Problem | None]:
    """The predicted disparity of frame ``fid``, (H, W) float px, NaN = no estimate.

    ``shape``: the ground truth's (H, W), or None when the dataset holds no disparity.
    Returns (disparity or None, file name or "", problem or None); no file is no problem.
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
    try:
        if name.endswith(".png"):
            import cv2

            coded = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if coded is None or coded.dtype != np.uint16 or coded.ndim != 2:
                what = "unreadable" if coded is None else f"{coded.dtype} {coded.shape}"
                raise ValueError(f"expected a 16-bit grey KITTI PNG, got {what}")
            disparity = kitti_decode(coded).astype(np.float64)
        else:
            array = np.load(path, allow_pickle=False)
            if not isinstance(array, np.ndarray) or array.dtype.kind not in "fiu":
                raise ValueError("expected a float .npy array of disparities, px")
            disparity = array.astype(np.float64)
    except (OSError, ValueError, EOFError) as exc:
        return None, name, Problem(fid, name, "malformed", "disparity", _one_line(exc))
    if disparity.shape != shape:
        reason = f"shape {disparity.shape}, but the ground truth is {shape} (H, W)"
        return None, name, Problem(fid, name, "malformed", "disparity", reason)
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
