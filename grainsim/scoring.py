"""Scoring a user's own perception against a grainsim dataset (the library of
``grainsim score``, :mod:`grainsim.score_job`).

The user's perception reads the dataset's frames and writes one IPM message per frame into
a predictions folder; ``grainsim score --dataset DIR --predictions PRED_DIR`` scores every
frame against the dataset's ground truth and pools the figures, as KITTI's devkit does for
stereo.

Prediction files
----------------
``<frame_id>`` is the frame's folder name under ``DIR/frames/``: the frame index, six
digits, zero-padded (``000000``, ``000001``, ...; :func:`frame_id`,
:mod:`grainsim.dataset_format`). Per frame, in
``PRED_DIR``:

``<frame_id>.npz`` *or* ``<frame_id>.json`` (required; exactly one of the two)
    The IPM message in the formats of :meth:`ipm_eval.IPMOutput.to_npz` /
    :meth:`~ipm_eval.IPMOutput.to_json` (see :mod:`ipm_eval.perception.ipm_output`): ``heights_m``
    (32, 18) float32, m relative to the near rim, 5 cm steps (off-grid heights are
    quantised on read), NaN = not seen; ``mask`` (32, 18) bool, True where seen (it is
    authoritative); ``status`` ``"active"`` or ``"not_ready"``; ``timestamp_s`` float64,
    s; ``impact_cell`` (2,) int64 (i along the cart, j across it, j = 0 at the near rim)
    or empty (npz) / null (JSON) for none. Optionally the cart pose the perception
    believes, ``T_world_cart``: in the ``.npz`` a (4, 4) float member, in the ``.json``
    4 lists of 4 numbers (row-major; null or absent for none), mapping cart coordinates
    into the dataset's world frame (``p_world = T_world_cart @ p_cart``, the frame of the
    calibration's ``T_world_left``). It must be finite and rigid (rotation orthonormal to
    1e-6, determinant +1, bottom row (0, 0, 0, 1); translation within ±1e150 m), else the
    frame is malformed. ``IPMOutput.to_npz`` does not write it: add it with
    ``np.savez(path, **arrays, T_world_cart=T)`` or ``doc["T_world_cart"] = T.tolist()``.
``<frame_id>_disparity.png`` *or* ``<frame_id>_disparity.npy`` (optional)
    The left disparity of the dataset's stereo camera (``--camera``, default its first),
    at the camera's resolution: the PNG as KITTI uint16 (value = disparity · 256 px,
    0 = no estimate), the ``.npy`` as (H, W) float px (NaN, ±inf or negative = no
    estimate).

A frame whose IPM file is absent is *missing*; one that does not read back (or whose
disparity does not), or that has both an ``.npz`` and a ``.json``, is *malformed*. Only
regular files are read (symlinks followed), at most 1 MiB of ``.json``, 64 MiB of ``.npz``
and 8 bytes per ground-truth pixel (plus 1 MiB) of disparity; an ``.npz`` array, a ``.npy``
or a PNG only once its header declares the expected shape ((32, 18), or the ground
truth's (H, W)). A FIFO, a device, a larger file, JSON nested too deeply to parse, a
number out of range (a timestamp of 10**400) and a seen height that is not finite or
beyond ±1e150 m are malformed too (:mod:`grainsim.predictions`). Heights are compared in
float64, so a height float32 cannot hold (1e39 m) is a wrong height, not an unseen cell.
Missing and malformed files are listed by name with the reason and counted in the output
and on stderr, and never stop the run. Other
``.npz``/``.json``/``.png``/``.npy`` files that belong to no frame are listed as
*unmatched* (a misnamed file is the usual cause of a missing frame).

A reference predictor, end to end (``dataset_dir`` a grainsim dataset, ``pred_dir`` an
existing folder; this "perception" is the truth raised by 10 cm):

>>> import grainsim.datasets
>>> from grainsim.scoring import frame_id, score_predictions
>>> from ipm_eval import IPMOutput
>>> for frame in grainsim.datasets.load(dataset_dir):
...     heights_m = frame.ipm_heights_m + 0.1  # your perception's (32, 18) grid, m
...     message = IPMOutput(heights_m, frame.ipm_impact_cell, "active", frame.t_s)
...     message.to_npz(f"{pred_dir}/{frame_id(frame.index)}.npz")
>>> scores = score_predictions(dataset_dir, pred_dir)
>>> figures = scores.overall["mean_over_active_frames"]
>>> round(figures["mae_m"], 6), round(figures["bias_m"], 6), scores.overall["problems"]
(0.1, 0.1, {'ipm_missing': 0, 'ipm_malformed': 0, 'disparity_malformed': 0, 'unmatched': 0})
>>> paths = scores.write(f"{pred_dir}/scores.json")  # what the command line writes

or, from the shell, ``grainsim score --dataset DIR --predictions PRED_DIR``.

Figures
-------
Per frame (:func:`ipm_eval.heightmap_errors` against the dataset's IPM grid): MAE, bias,
RMSE, NMAD, coverage, share of cells with |error| > 15 cm; the Eq. 6.11 neighbourhood
MAE in a (2p+1) × (2q+1) window around the *true* impact cell (when the frame has one);
the distance between the predicted and the true impact cell, cells; when the prediction
gives a cart pose, its error against the frame's true cart pose (the manifest's
``T_world_cart``, :func:`ipm_eval.metrics.tracking.rim_pose_error`):
``rim_translation_error_m``, the distance of the predicted cart origin from the true one
in m, and ``rim_yaw_error_deg``, the turn about the true cart's z axis in degrees (NaN
without a pose); and, when a disparity
is supplied, its figures over all valid ground-truth pixels (``all``) and over the grain
pixels (``grain``, from ``labels_legend.json``):

``d1``
    KITTI's D1-all, the headline: the missing estimates are first filled by the KITTI
    devkit's background interpolation (:func:`interpolate_background`), then a pixel is
    an outlier when |d_est − d_gt| > 3 px and > 5 % of d_gt, counted over *every* valid
    ground-truth pixel (``n_outliers`` / ``n_gt``). A pixel the interpolation leaves
    empty (in a row without an estimate between two rows with one, or anywhere in an
    image without an estimate) counts as an outlier.
``density``
    The share of valid ground-truth pixels that have an estimate of their own, before
    interpolation (``n_estimated`` / ``n_gt``); KITTI reports it beside D1.
``d1_estimated``
    D1 over estimated pixels: the outliers among the pixels with an estimate of their
    own (``n_outliers_estimated`` / ``n_estimated``), no interpolation.
``d1_with_missing``
    Every missing estimate counted as an outlier, no interpolation.
``epe_px``, ``bad2``
    Mean |d_est − d_gt| and Middlebury bad-2 over estimated pixels.

A frame is
*confidently wrong* when it is ``active`` and its MAE is over 15 cm
(:func:`ipm_eval.metrics.confidently_wrong`, the verdict ``grainsim evaluate-frames`` gives
too: an MAE of exactly three 5 cm steps is not over).

Overall: the mean of each heightmap figure over the ``active`` frames (frames with no seen
cell have no MAE and are left out of the error means, not of the coverage mean); the
``not_ready`` rate over the frames with a readable IPM file; the confidently-wrong rate
over the same frames (as ``grainsim evaluate-frames``: active and wrong, per frame); the
disparity figures pooled the KITTI devkit's way (outlier and pixel counts summed over every
frame with a disparity, then divided); ``cart_pose``: the frames that gave a cart pose and
the mean of each pose error over them (whatever their status).

Output: ``FILE`` (default ``PRED_DIR/scores.json``) holds the overall figures, the problem
list and the per-frame table; ``FILE`` with suffix ``.csv`` holds the per-frame table
(NaN written as an empty cell in CSV, null in JSON). Neither holds a path, a clock or a
host name: the same inputs give the same bytes.

Bad input — a folder that is not a finished grainsim dataset, a missing predictions folder,
a bad p or q, a camera the dataset lacks — raises :class:`grainsim.errors.InputError`
naming the parameter, before anything is read beyond the first problem.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grainsim.dataset_format import (
    DATASET_RECORD,
    LEGEND,
    MANIFEST,
    MAX_RECORD_BYTES,
    SCORES_FORMAT,
    SCORES_VERSION,
    format_problem,
    frame_id,
    label_name,
    pose_key,
)
from grainsim.errors import InputError, shown
from grainsim.evaluation import DEFAULT_P, DEFAULT_Q
from grainsim.predictions import (
    DISPARITY_SUFFIXES,
    IPM_SUFFIXES,
    Problem,
    read_disparity_prediction,
    read_ipm_prediction,
    unmatched_files,
)
from grainsim.user_files import read_regular_file
from ipm_eval.metrics.records import csv_cell, json_ready
from render.geometry import Label

if TYPE_CHECKING:
    from grainsim.datasets import Dataset
    from ipm_eval import IPMOutput

__all__ = [
    "DISPARITY_SUFFIXES",
    "FRAME_COLUMNS",
    "IPM_SUFFIXES",
    "Problem",
    "Scores",
    "frame_id",
    "interpolate_background",
    "open_dataset",
    "read_disparity_prediction",
    "read_ipm_prediction",
    "score_disparity",
    "score_frame",
    "score_pose",
    "score_predictions",
    "summarise",
]

#: Middlebury bad-N threshold scored, px (bad-2, as ``grainsim evaluate-frames``).
BAD_N_THRESHOLD_PX = 2.0
#: Default name of the scores file in the predictions folder (and of its CSV).
DEFAULT_OUT_NAME = "scores.json"
#: Disparity regions scored: every valid ground-truth pixel, and the grain pixels.
DISPARITY_REGIONS = ("all", "grain")
#: Disparity figures per region (shares, px, then the counts pooled over frames).
_DISPARITY_FIGURES = ("d1", "density", "d1_estimated", "d1_with_missing", "epe_px", "bad2")
_DISPARITY_COUNTS = ("n_gt", "n_estimated", "n_outliers", "n_outliers_estimated", "n_bad2")

#: The per-frame table's columns, in order (the CSV header).
FRAME_COLUMNS: tuple[str, ...] = (
    "frame_id",
    "index",
    "t_s",
    "prediction",
    "file",
    "status",
    "timestamp_s",
    "mae_m",
    "bias_m",
    "rmse_m",
    "nmad_m",
    "coverage",
    "share_over_15cm",
    "n_cells",
    "n_truth_cells",
    "confidently_wrong",
    "true_impact_cell",
    "impact_cell",
    "impact_cell_error_cells",
    "neighbourhood_mae_m",
    "neighbourhood_n_available",
    "rim_translation_error_m",
    "rim_yaw_error_deg",
    "disparity",
    "disparity_file",
    *(f"{r}_{n}" for r in DISPARITY_REGIONS for n in _DISPARITY_FIGURES + _DISPARITY_COUNTS),
)


@dataclass(frozen=True)
class Scores:
    """What :func:`score_predictions` found.

    Attributes
    ----------
    overall:
        The overall figures (JSON-ready: NaN as None), including ``problems`` (counts).
    frames:
        One dict per dataset frame, keys :data:`FRAME_COLUMNS`, in frame order; floats
        NaN where a figure does not apply.
    problems:
        Every file not scored, in (frame, file) order, unmatched files last.
    dataset:
        What identifies the dataset (``dataset.json`` fields; no path).
    settings:
        p, q, the camera and the bad-N threshold.
    """

    overall: dict[str, Any]
    frames: list[dict[str, Any]]
    problems: list[Problem]
    dataset: dict[str, Any]
    settings: dict[str, Any]

    def to_json(self) -> str:
        """The scores file (deterministic text, NaN as null)."""
        doc = {
            "format": SCORES_FORMAT,
            "version": SCORES_VERSION,
            "dataset": self.dataset,
            "settings": self.settings,
            "overall": self.overall,
            "problems": [asdict(p) for p in self.problems],
            "frames": self.frames,
        }
        return json.dumps(json_ready(doc), indent=1, allow_nan=False) + "\n"

    def to_csv(self) -> str:
        """The per-frame table as CSV (NaN as an empty cell, impact cells as ``(i, j)``)."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(FRAME_COLUMNS)
        for row in self.frames:
            writer.writerow([csv_cell(row[c]) for c in FRAME_COLUMNS])
        return buffer.getvalue()

    def write(self, path: str | Path) -> tuple[Path, Path]:
        """Write the scores file ``path`` (``.json``) and the table next to it (``.csv``)."""
        json_path = Path(path)
        csv_path = json_path.with_suffix(".csv")
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(self.to_json(), encoding="utf-8")
        csv_path.write_text(self.to_csv(), encoding="utf-8")
        return json_path, csv_path


# -- the dataset ----------------------------------------------------------------------------


def open_dataset(dataset_dir: str | Path) -> Dataset:
    """The dataset at ``dataset_dir`` (:func:`grainsim.datasets.load`), or
    :class:`InputError` naming what is wrong when it is not a finished grainsim dataset."""
    from grainsim.datasets import load

    folder = Path(dataset_dir)
    where = shown(folder)
    if not folder.is_dir():
        raise InputError("dataset_dir", f" {where}: not a directory")
    meta = folder / DATASET_RECORD
    try:
        record = json.loads(read_regular_file(meta, MAX_RECORD_BYTES))
    except FileNotFoundError:
        raise InputError(
            "dataset_dir", f" {where}: not a grainsim dataset (no {DATASET_RECORD})"
        ) from None
    except (OSError, ValueError, RecursionError) as exc:
        raise InputError(
            "dataset_dir", f" {where}: {DATASET_RECORD} is unreadable ({exc})"
        ) from None
    problem = format_problem(record)
    if problem is not None:
        raise InputError("dataset_dir", f" {where}: not a grainsim dataset ({problem})")
    if not (folder / MANIFEST).is_file():
        raise InputError(
            "dataset_dir",
            f" {where}: not a finished grainsim dataset (no {MANIFEST}; run "
            "`grainsim dataset ... --resume` to finish it)",
        )
    try:
        return load(folder)
    except (OSError, ValueError, KeyError) as exc:
        raise InputError("dataset_dir", f" {where}: unreadable ({exc})") from None


# -- scoring --------------------------------------------------------------------------------


def _no_disparity() -> dict[str, Any]:
    """The disparity columns of a frame without a disparity: NaN figures, zero counts."""
    out: dict[str, Any] = {}
    for r in DISPARITY_REGIONS:
        out.update({f"{r}_{n}": math.nan for n in _DISPARITY_FIGURES})
        out.update({f"{r}_{n}": 0 for n in _DISPARITY_COUNTS})
    return out


def score_frame(
    message: IPMOutput,
    truth_m: np.ndarray,
    true_cell: tuple[int, int] | None,
    p: int,
    q: int,
    heights_m: np.ndarray | None = None,
) -> dict[str, Any]:
    """The IPM figures of one frame.

    message: the :class:`ipm_eval.IPMOutput` predicted. truth_m: (32, 18) float32
    ground-truth heights above the near rim, m, NaN = no truth. true_cell: the true impact
    cell or None. p, q: Eq. 6.11 half-window along and across the cart, cells.
    heights_m: the predicted heights in float64 (:class:`grainsim.predictions.IPMPrediction`,
    which keeps a height float32 cannot hold), m; default the message's.
    """
    from ipm_eval.metrics.errors import confidently_wrong, heightmap_errors, neighbourhood_mae

    predicted = message.heights_m if heights_m is None else heights_m
    err = heightmap_errors(predicted, truth_m)
    row: dict[str, Any] = {
        "status": message.status,
        "timestamp_s": message.timestamp_s,
        **asdict(err),
    }
    row["confidently_wrong"] = confidently_wrong(message.status, err.mae_m)
    cell = message.impact_cell
    row["impact_cell"] = cell
    row["impact_cell_error_cells"] = (
        math.hypot(cell[0] - true_cell[0], cell[1] - true_cell[1])
        if cell is not None and true_cell is not None
        else math.nan
    )
    if true_cell is not None:
        nb = neighbourhood_mae(predicted, truth_m, true_cell, p, q)
        row["neighbourhood_mae_m"] = nb.mae_m
        row["neighbourhood_n_available"] = nb.n_available
    else:
        row["neighbourhood_mae_m"] = math.nan
        row["neighbourhood_n_available"] = 0
    return row


def score_pose(T_world_cart: np.ndarray, T_world_cart_true: np.ndarray) -> dict[str, float]:
    """The cart pose figures of one frame: ``rim_translation_error_m`` (m) and
    ``rim_yaw_error_deg`` (deg) of the predicted (4, 4) world-frame pose against the true
    one (:func:`ipm_eval.metrics.tracking.rim_pose_error`)."""
    from ipm_eval.metrics.tracking import rim_pose_error

    moved, yaw = rim_pose_error(T_world_cart_true, T_world_cart)
    return {"rim_translation_error_m": moved, "rim_yaw_error_deg": yaw}


def _true_cart_pose(frame: Any, k: int, dataset_dir: str | Path) -> np.ndarray:
    """(4, 4) float64 the frame's true cart pose, world frame, m (the manifest row's
    ``T_world_cart``: 16 float64, row-major); InputError when the dataset lacks it."""
    key = pose_key("cart")
    values = frame.meta.get(key)
    if values is None or len(values) != 16:
        raise InputError(
            "dataset_dir",
            f" {shown(dataset_dir)}: frame {k}: the manifest has no true cart pose ({key}) to "
            "score a predicted T_world_cart against",
        )
    return np.asarray(values, dtype=np.float64).reshape(4, 4)


def interpolate_background(disparity_px: np.ndarray) -> np.ndarray:
    """The disparity with its missing estimates filled as the KITTI stereo devkit fills
    them before scoring (its background interpolation).

    disparity_px: (H, W) float, px; NaN, ±inf or negative = no estimate. Returns (H, W)
    float64, px: every estimate kept; in each row, a run of missing pixels with an estimate
    on both sides takes the smaller of those two disparities (the farther surface, since
    a hole in a disparity map is mostly background seen past an occluding edge), and the
    missing pixels before a row's first estimate or after its last take that estimate.
    Rows without any estimate then take, column by column, the nearest filled row above
    the image's first filled row or below its last; a row without an estimate between two
    filled rows stays NaN, as does every pixel of an image without an estimate.
    """
    d = np.array(disparity_px, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"disparity_px must be an (H, W) array, got shape {d.shape}")
    h, w = d.shape
    has = np.isfinite(d) & (np.nan_to_num(d, nan=-1.0) >= 0)
    d[~has] = np.nan
    if not has.any():
        return d
    columns = np.broadcast_to(np.arange(w), (h, w))
    rows = np.arange(h)[:, None]
    before = np.maximum.accumulate(np.where(has, columns, -1), axis=1)
    after = np.minimum.accumulate(np.where(has, columns, w)[:, ::-1], axis=1)[:, ::-1]
    left = np.where(before >= 0, d[rows, np.clip(before, 0, w - 1)], np.nan)
    right = np.where(after < w, d[rows, np.clip(after, 0, w - 1)], np.nan)
    filled = np.where(has, d, np.fmin(left, right))
    row_filled = np.flatnonzero(has.any(axis=1))
    first, last = int(row_filled[0]), int(row_filled[-1])
    filled[:first] = filled[first]
    filled[last + 1 :] = filled[last]
    return filled


def score_disparity(
    disparity_px: np.ndarray, truth_px: np.ndarray, grain: np.ndarray
) -> dict[str, Any]:
    """The disparity figures of one frame (see the module docstring), over all valid
    ground-truth pixels and the grain ones.

    disparity_px: (H, W) float predicted disparity, px, NaN = no estimate. truth_px: (H, W)
    float32 ground truth, px, NaN = invalid. grain: (H, W) bool, grain pixels.
    """
    from ipm_eval.metrics.errors import bad_n, d1_all

    filled = interpolate_background(disparity_px)
    out: dict[str, Any] = {}
    for region in DISPARITY_REGIONS:
        valid = np.isfinite(truth_px) & (np.nan_to_num(truth_px, nan=0.0) > 0)
        if region == "grain":
            valid &= grain
        own = d1_all(disparity_px, truth_px, valid)
        kitti = d1_all(filled, truth_px, valid)
        bad = bad_n(disparity_px, truth_px, valid, BAD_N_THRESHOLD_PX)
        out.update(
            {
                f"{region}_d1": kitti.d1_with_missing,
                f"{region}_density": own.density,
                f"{region}_d1_estimated": own.d1,
                f"{region}_d1_with_missing": own.d1_with_missing,
                f"{region}_epe_px": own.epe_px,
                f"{region}_bad2": bad.bad,
                f"{region}_n_gt": own.n_gt,
                f"{region}_n_estimated": own.n_estimated,
                f"{region}_n_outliers": kitti.n_outliers + kitti.n_gt - kitti.n_estimated,
                f"{region}_n_outliers_estimated": own.n_outliers,
                f"{region}_n_bad2": bad.n_bad,
            }
        )
    return out


def _grain_label(dataset_dir: Path) -> int | None:
    """The grain's label id in the dataset's legend (None when the legend names none)."""
    try:
        legend = json.loads(read_regular_file(dataset_dir / LEGEND, MAX_RECORD_BYTES))
    except (OSError, ValueError, RecursionError):
        return None
    grain = label_name(Label.GRAIN)
    ids = [int(k) for k, v in legend.items() if isinstance(v, dict) and v.get("name") == grain]
    return ids[0] if ids else None


def score_predictions(
    dataset_dir: str | Path,
    predictions_dir: str | Path,
    *,
    p: int = DEFAULT_P,
    q: int = DEFAULT_Q,
    camera: str | None = None,
    progress: bool = False,
    skip_names: Sequence[str] = (DEFAULT_OUT_NAME, Path(DEFAULT_OUT_NAME).stem + ".csv"),
) -> Scores:
    """Score the prediction files in ``predictions_dir`` against the dataset ``dataset_dir``.

    Parameters
    ----------
    p, q:
        Eq. 6.11 half-window along and across the cart, cells (non-negative).
    camera:
        The stereo camera a ``_disparity`` file belongs to (default: the dataset's first).
    progress:
        Show a progress bar on stderr.
    skip_names:
        Files of the predictions folder not to list as unmatched (the scores files).

    Raises :class:`InputError` naming the parameter (nothing read beyond the first
    problem) when the dataset is not a finished grainsim dataset, the predictions folder
    does not exist, p / q are not non-negative ints or the camera is not the dataset's.
    """
    from grainsim.progress import Progress

    for name, v in (("p", p), ("q", q)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise InputError(name, f" must be a non-negative integer (cells), got {v!r}")
    data = open_dataset(dataset_dir)
    pred_dir = Path(predictions_dir)
    if not pred_dir.is_dir():
        what = "does not exist" if not pred_dir.exists() else "is not a directory"
        raise InputError("predictions_dir", f" {shown(pred_dir)}: {what}")
    cameras = list(data.info.get("cameras", []))
    if camera is not None and camera not in cameras:
        have = ", ".join(cameras) if cameras else "none"
        raise InputError("camera", f" {camera!r}: not a stereo camera of the dataset (has: {have})")
    cam = camera if camera is not None else (cameras[0] if cameras else None)
    grain_id = _grain_label(Path(dataset_dir))

    frames: list[dict[str, Any]] = []
    problems: list[Problem] = []
    ids: list[str] = []
    with Progress(len(data), label="frames", enabled=progress) as bar:
        for k in range(len(data)):
            try:
                frame = data[k]
            except (OSError, ValueError, KeyError) as exc:
                raise InputError(
                    "dataset_dir",
                    f" {shown(dataset_dir)}: frame {k}: ground truth unreadable ({exc})",
                ) from None
            fid = frame_id(frame.index)
            ids.append(fid)
            row: dict[str, Any] = dict.fromkeys(FRAME_COLUMNS, math.nan)
            row.update(
                frame_id=fid,
                index=frame.index,
                t_s=frame.t_s,
                status="",
                n_cells=0,
                n_truth_cells=int(np.isfinite(frame.ipm_heights_m).sum()),
                confidently_wrong=None,
                true_impact_cell=frame.ipm_impact_cell,
                impact_cell=None,
                neighbourhood_n_available=0,
            )
            prediction, name, problem = read_ipm_prediction(pred_dir, fid)
            row["file"] = name
            row["prediction"] = "ok" if problem is None else problem.kind
            if problem is not None:
                problems.append(problem)
            if prediction is not None:
                row.update(
                    score_frame(
                        prediction.message,
                        frame.ipm_heights_m,
                        frame.ipm_impact_cell,
                        p,
                        q,
                        heights_m=prediction.heights_m,
                    )
                )
                if prediction.T_world_cart is not None:
                    row.update(
                        score_pose(prediction.T_world_cart, _true_cart_pose(frame, k, dataset_dir))
                    )
            sample = frame.stereo.get(cam) if cam is not None else None
            truth_px = None if sample is None else sample.disparity_px
            shape = None if truth_px is None else truth_px.shape
            disparity, name, problem = read_disparity_prediction(pred_dir, fid, shape)
            row.update(_no_disparity())
            row["disparity_file"] = name
            if problem is not None:
                problems.append(problem)
                row["disparity"] = "malformed"
            elif disparity is None:
                row["disparity"] = "none"
            else:
                assert sample is not None
                grain = (
                    sample.labels == grain_id
                    if grain_id is not None
                    else np.zeros(disparity.shape, dtype=bool)
                )
                row.update(score_disparity(disparity, sample.disparity_px, grain))
                row["disparity"] = "ok"
            frames.append(row)
            bar.advance()
    problems += unmatched_files(pred_dir, ids, set(skip_names))
    dataset = {
        k: data.info.get(k) for k in ("format", "scenario", "scenario_sha256", "seed", "frames")
    }
    settings = {"p": p, "q": q, "camera": cam, "bad_n_threshold_px": BAD_N_THRESHOLD_PX}
    return Scores(summarise(frames, problems), frames, problems, dataset, settings)


def _mean(values: Sequence[float]) -> float:
    finite = [float(v) for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def _share(part: float, whole: float) -> float:
    return part / whole if whole else math.nan


def summarise(frames: Sequence[dict[str, Any]], problems: Sequence[Problem]) -> dict[str, Any]:
    """The overall figures of a per-frame table (see the module docstring)."""
    scored = [r for r in frames if r["prediction"] == "ok"]
    active = [r for r in scored if r["status"] == "active"]
    wrong = sum(bool(r["confidently_wrong"]) for r in active)
    means = {
        key: _mean([r[key] for r in active])
        for key in (
            "mae_m",
            "bias_m",
            "rmse_m",
            "nmad_m",
            "coverage",
            "share_over_15cm",
            "neighbourhood_mae_m",
            "impact_cell_error_cells",
        )
    }
    posed = [r for r in scored if math.isfinite(r["rim_translation_error_m"])]
    cart_pose = {
        "frames": len(posed),
        "rim_translation_error_m": _mean([r["rim_translation_error_m"] for r in posed]),
        "rim_yaw_error_deg": _mean([r["rim_yaw_error_deg"] for r in posed]),
    }
    with_disp = [r for r in frames if r["disparity"] == "ok"]
    disparity: dict[str, Any] = {"frames": len(with_disp)}
    for region in DISPARITY_REGIONS:
        n_gt, n_est, n_out, n_out_est, n_bad = (
            sum(int(r[f"{region}_{c}"]) for r in with_disp) for c in _DISPARITY_COUNTS
        )
        err_sum = sum(
            r[f"{region}_epe_px"] * r[f"{region}_n_estimated"]
            for r in with_disp
            if r[f"{region}_n_estimated"]
        )
        disparity[region] = {
            "d1": _share(n_out, n_gt),
            "density": _share(n_est, n_gt) if n_gt else 0.0,
            "d1_estimated": _share(n_out_est, n_est),
            "d1_with_missing": _share(n_out_est + n_gt - n_est, n_gt),
            "epe_px": _share(err_sum, n_est),
            "bad2": _share(n_bad, n_est),
            "n_gt": n_gt,
            "n_estimated": n_est,
            "n_outliers": n_out,
            "n_outliers_estimated": n_out_est,
            "n_bad2": n_bad,
        }

    def count(kind: str, prediction: str) -> int:
        return sum(1 for pr in problems if pr.kind == kind and pr.prediction == prediction)

    return {
        "frames": len(frames),
        "scored_frames": len(scored),
        "active_frames": len(active),
        "not_ready_frames": len(scored) - len(active),
        "not_ready_rate": _share(len(scored) - len(active), len(scored)),
        "confidently_wrong_frames": wrong,
        "confidently_wrong_rate": _share(wrong, len(scored)),
        "mean_over_active_frames": means,
        "cart_pose": cart_pose,
        "disparity_pooled": disparity,
        "problems": {
            "ipm_missing": count("missing", "ipm"),
            "ipm_malformed": count("malformed", "ipm"),
            "disparity_malformed": count("malformed", "disparity"),
            "unmatched": count("unmatched", ""),
        },
    }
