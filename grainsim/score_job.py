"""``grainsim score``: a user's own perception scored against a grainsim dataset.

The command line of :mod:`grainsim.scoring` (the prediction files, the figures and the
scores file are described there): ``grainsim score --dataset DIR --predictions PRED_DIR``
writes ``PRED_DIR/scores.json`` and ``scores.csv`` (or ``--out FILE``), lists each file it
could not score on stderr (the first :data:`MAX_PROBLEM_LINES`) and ends with a table of
the overall figures. The library's names are importable from here too.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from grainsim.cli_args import options, output_file
from grainsim.dataset_format import DATASET_FORMAT, SCORES_FORMAT, SCORES_VERSION
from grainsim.errors import UsageError, shown
from grainsim.evaluation import DEFAULT_P, DEFAULT_Q
from grainsim.predictions import IPMPrediction, read_disparity_prediction, read_ipm_prediction
from grainsim.scoring import (
    BAD_N_THRESHOLD_PX,
    DEFAULT_OUT_NAME,
    DISPARITY_REGIONS,
    DISPARITY_SUFFIXES,
    FRAME_COLUMNS,
    IPM_SUFFIXES,
    Problem,
    Scores,
    frame_id,
    interpolate_background,
    open_dataset,
    score_disparity,
    score_frame,
    score_pose,
    score_predictions,
    summarise,
)

__all__ = [
    "BAD_N_THRESHOLD_PX",
    "DATASET_FORMAT",
    "DEFAULT_OUT_NAME",
    "DISPARITY_REGIONS",
    "DISPARITY_SUFFIXES",
    "FRAME_COLUMNS",
    "IPM_SUFFIXES",
    "MAX_PROBLEM_LINES",
    "SCORES_FORMAT",
    "SCORES_VERSION",
    "IPMPrediction",
    "Problem",
    "Scores",
    "add_parser",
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

#: Problem lines written to stderr before the rest are only counted (all are in the file).
MAX_PROBLEM_LINES = 20
#: The options of the command, by the parameter of the library they set.
_OPTIONS = {
    "dataset_dir": "--dataset",
    "predictions_dir": "--predictions",
    "p": "--p",
    "q": "--q",
    "camera": "--camera",
}


def _fmt(value: Any, scale: float = 1.0, unit: str = "") -> str:
    if not isinstance(value, float | int) or not math.isfinite(value):
        return "-"
    return f"{scale * value:.4g}{unit}"


def _cmd(args: argparse.Namespace) -> int:
    from grainsim import report

    pred_dir = Path(args.predictions)
    out = Path(args.out) if args.out is not None else pred_dir / DEFAULT_OUT_NAME
    if out.suffix != ".json":
        raise UsageError(f"--out {shown(out)}: must name a .json file (the table goes next to it)")
    if args.out is not None or pred_dir.is_dir():  # else --predictions is refused first
        output_file(out)
        output_file(out.with_suffix(".csv"))
    skip = {DEFAULT_OUT_NAME, Path(DEFAULT_OUT_NAME).stem + ".csv"}
    if out.parent.resolve() == pred_dir.resolve():
        skip |= {out.name, out.with_suffix(".csv").name}
    with options(**_OPTIONS):
        scores = score_predictions(
            args.dataset,
            pred_dir,
            p=args.p,
            q=args.q,
            camera=args.camera,
            progress=not args.quiet,
            skip_names=sorted(skip),
        )
    for k, problem in enumerate(scores.problems):
        if k == MAX_PROBLEM_LINES:
            report.warning(
                f"predictions: {len(scores.problems) - k} more problems "
                f"(all listed in {shown(out)})"
            )
            break
        report.warning(problem.line())
    o = scores.overall
    counts = o["problems"]
    if counts["ipm_missing"] or counts["ipm_malformed"] or counts["disparity_malformed"]:
        report.warning(
            f"predictions: {counts['ipm_missing']} missing and {counts['ipm_malformed']} "
            f"malformed IPM files, {counts['disparity_malformed']} malformed disparity files "
            f"(of {o['frames']} frames; not scored)"
        )
    m = o["mean_over_active_frames"]
    d = o["disparity_pooled"]["all"]
    pose = o["cart_pose"]
    report.table(
        ("figure", "value"),
        [
            ("frames scored / in dataset", f"{o['scored_frames']} / {o['frames']}"),
            ("active frames", o["active_frames"]),
            ("not_ready rate", _fmt(o["not_ready_rate"], 100, " %")),
            ("confidently wrong rate", _fmt(o["confidently_wrong_rate"], 100, " %")),
            ("MAE cm", _fmt(m["mae_m"], 100)),
            ("bias cm", _fmt(m["bias_m"], 100)),
            ("RMSE cm", _fmt(m["rmse_m"], 100)),
            ("NMAD cm", _fmt(m["nmad_m"], 100)),
            ("coverage", _fmt(m["coverage"], 100, " %")),
            ("share over 15 cm", _fmt(m["share_over_15cm"], 100, " %")),
            (f"Eq. 6.11 MAE cm (p={args.p}, q={args.q})", _fmt(m["neighbourhood_mae_m"], 100)),
            ("frames with a cart pose", pose["frames"]),
            ("cart pose translation error cm", _fmt(pose["rim_translation_error_m"], 100)),
            ("cart pose yaw error deg", _fmt(pose["rim_yaw_error_deg"])),
            ("frames with disparity", o["disparity_pooled"]["frames"]),
            ("D1-all (pooled, KITTI: missing interpolated)", _fmt(d["d1"], 100, " %")),
            ("disparity density", _fmt(d["density"], 100, " %")),
            ("D1 over estimated pixels", _fmt(d["d1_estimated"], 100, " %")),
            ("bad-2 over estimated pixels", _fmt(d["bad2"], 100, " %")),
        ],
    )
    for path in scores.write(out):
        report.info(f"wrote {shown(path)}")
    return 0


def add_parser(sub: Any) -> None:
    """Register ``grainsim score`` on the CLI's subparsers."""
    p = sub.add_parser(
        "score",
        help="score a user's IPM prediction files against a grainsim dataset",
        description=(
            "Score one IPM prediction per frame (PRED_DIR/<frame_id>.npz or .json, as "
            "ipm_eval.IPMOutput.to_npz / to_json write them; <frame_id> is the frame's "
            "folder name under DIR/frames, e.g. 000000), optionally with a disparity "
            "(<frame_id>_disparity.png, KITTI uint16, or .npy, float px) and a cart pose "
            "(T_world_cart in the IPM file), against the "
            "dataset's ground truth; `python -m pydoc grainsim.scoring` describes the files "
            "and every figure."
        ),
    )
    p.add_argument("--dataset", required=True, metavar="DIR", help="a grainsim dataset folder")
    p.add_argument(
        "--predictions", required=True, metavar="PRED_DIR", help="folder of prediction files"
    )
    p.add_argument(
        "--out", metavar="FILE", default=None, help="scores .json (default PRED_DIR/scores.json)"
    )
    p.add_argument("--p", type=int, default=DEFAULT_P, help="Eq. 6.11 half-window along x")
    p.add_argument("--q", type=int, default=DEFAULT_Q, help="Eq. 6.11 half-window across")
    p.add_argument(
        "--camera", default=None, help="stereo camera of the disparity files (default: first)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd)
