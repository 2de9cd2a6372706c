"""``grainsim placement``: camera placement study — candidate mounts of the IPM stereo
camera on the auger tube and the combine body, scored over a scenario's fill states and
lighting conditions (seed section 3.3.4, made quantitative).

The command line of :mod:`grainsim.placement_study` (the candidates, the measures, the
reference IPMs of ``--ipm`` and the files written are described there; the ``--mounts`` file in
:mod:`grainsim.placement_spec`). The library's names are importable from here too.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from grainsim.cli_args import add_executor_arguments
from grainsim.errors import UsageError, shown
from grainsim.evaluate_job import add_ipm_argument
from grainsim.evaluation import CONDITIONS, DEFAULT_STATES
from grainsim.placement_spec import load_mounts
from grainsim.placement_study import (
    DEFAULT_CONDITIONS,
    MID_TUBE,
    THUMB_DOWNSCALE,
    FrameResult,
    FrameTask,
    PlacementPlan,
    PlacementResult,
    PlacementTask,
    aggregate,
    frame_tasks,
    make_plan,
    measure_frame,
    measure_placement,
    rank,
    run_study,
    share_text,
    summarise,
    write_rerun,
    write_study,
)
from scenes import load_scenario

__all__ = [
    "DEFAULT_CONDITIONS",
    "MID_TUBE",
    "THUMB_DOWNSCALE",
    "FrameResult",
    "FrameTask",
    "PlacementPlan",
    "PlacementResult",
    "PlacementTask",
    "add_parser",
    "aggregate",
    "frame_tasks",
    "make_plan",
    "measure_frame",
    "measure_placement",
    "rank",
    "run_study",
    "share_text",
    "summarise",
    "write_rerun",
    "write_study",
]

#: The options of the command, by the parameter of the library they set.
_OPTIONS = {
    "states": "--states",
    "conditions": "--conditions",
    "camera": "--camera",
    "resolution": "--resolution",
    "ipm": "--ipm",
    "ray": "--ray",
    "workers": "--workers",
}


def _cmd(args: argparse.Namespace) -> int:
    from grainsim import report
    from grainsim.cli_args import executor_choice, options, output_dir, rerun_file, resolution

    out = output_dir(args.out)
    rerun_file(args.rerun)
    workers = executor_choice(args.workers, args.ray)
    if args.top < 1:
        raise UsageError(f"--top {args.top}: must be an integer >= 1")
    with options(path="--mounts"):
        placements = None if args.mounts is None else load_mounts(args.mounts)
    scenario = load_scenario(args.scenario)
    with options(**_OPTIONS):
        plan = make_plan(
            scenario,
            placements,
            states=args.states,
            conditions=None if args.conditions is None else args.conditions.split(","),
            camera=args.camera,
            resolution=resolution(args.resolution),
            ipm=args.ipm,
        )
        if args.ray is not None:
            from grainsim.parallel import import_ray

            import_ray()  # a missing Ray is bad input: say so before anything is rendered
        ranked = run_study(plan, workers=workers, ray=args.ray, quiet=args.quiet)
    summary, written = write_study(plan, ranked, out)
    if args.rerun is not None:
        written.append(write_rerun(Path(args.rerun), plan, ranked))
    report.table(
        (
            "rank",
            "mount",
            "score",
            "coverage",
            "near",
            "far",
            "rims",
            "auger",
            "MAE cm",
            "not ready",
            "cart lost",
        ),
        [
            (
                r.row["rank"],
                r.row["mount"],
                f"{r.row['score']:.3f}",
                share_text(r.row["coverage"]),
                share_text(r.row["coverage_near"]),
                share_text(r.row["coverage_far"]),
                share_text(r.row["both_rims_visible"]),
                share_text(r.row["auger_occlusion"]),
                "-" if not math.isfinite(r.row["ipm_mae_m"]) else f"{100 * r.row['ipm_mae_m']:.2f}",
                share_text(r.row["not_ready_rate"]),
                share_text(r.row["cart_lost_rate"]),
            )
            for r in ranked[: args.top]
        ],
    )
    report.info(f"reference IPM: {summary['ipm_mode']}")
    for key in ("auger_beats_combine_body", "mid_tube_beats_boot"):
        value = summary[key]
        report.info(f"{key}: {'n/a' if value is None else str(value).lower()}")
    report.info(f"wrote {len(written)} files into {shown(out)}")
    return 0


def add_parser(sub: Any) -> None:
    """Register ``placement`` on the CLI's subparsers."""
    p = sub.add_parser(
        "placement",
        help="camera placement study: candidate mounts ranked by what they see of the cart",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    p.add_argument("scenario", help="scenario file or preset")
    p.add_argument("--mounts", metavar="SPEC", default=None, help="candidates YAML (default grid)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--states", type=int, default=DEFAULT_STATES, help="fill states (default 4)")
    p.add_argument(
        "--conditions",
        default=None,
        help=f"comma-separated conditions (default {','.join(DEFAULT_CONDITIONS)}; "
        f"allowed: {','.join(CONDITIONS)})",
    )
    p.add_argument("--camera", default=None, help="stereo camera (default: the first one)")
    p.add_argument("--resolution", default=None, help="WIDTHxHEIGHT (default: the camera's)")
    add_ipm_argument(p)
    add_executor_arguments(p)
    p.add_argument("--top", type=int, default=10, help="rows of the final table (default 10)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--rerun", metavar="FILE.rrd", help="also write a rerun recording")
    p.set_defaults(func=_cmd)
