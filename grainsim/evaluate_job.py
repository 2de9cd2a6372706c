"""``grainsim evaluate-frames``: the reference IPM and the LiDAR benchmark pipeline scored
frame by frame against the ground truth, across a scenario's fill states and conditions.

The command line of :mod:`grainsim.evaluation` (the reference IPMs of ``--ipm``, the
conditions, the figures and the files written are described there). The library's names
are importable from here too.
"""

from __future__ import annotations

import argparse
from typing import Any

from grainsim.evaluation import (
    CONDITIONS,
    DEFAULT_IPM,
    DEFAULT_P,
    DEFAULT_Q,
    DEFAULT_STATES,
    DUSTY_AIR_PER_M3,
    DUSTY_LENS_PARTICLES,
    GNSS_RNG_OFFSET,
    IPM_MODES,
    RAIN_DROPS,
    Condition,
    EvaluationPlan,
    FrameRecord,
    check_conditions,
    check_ipm,
    check_states,
    condition_camera,
    condition_world,
    evaluate,
    fill_state_times,
    gnss_hint,
    ipm_figures,
    make_plan,
    run_evaluation,
    stereo_camera,
    summarise,
    track_figures,
)
from scenes import load_scenario

__all__ = [
    "CONDITIONS",
    "DEFAULT_IPM",
    "DEFAULT_P",
    "DEFAULT_Q",
    "DEFAULT_STATES",
    "DUSTY_AIR_PER_M3",
    "DUSTY_LENS_PARTICLES",
    "GNSS_RNG_OFFSET",
    "IPM_MODES",
    "RAIN_DROPS",
    "Condition",
    "EvaluationPlan",
    "FrameRecord",
    "add_parser",
    "check_conditions",
    "check_ipm",
    "check_states",
    "condition_camera",
    "condition_world",
    "evaluate",
    "fill_state_times",
    "gnss_hint",
    "ipm_figures",
    "make_plan",
    "run_evaluation",
    "stereo_camera",
    "summarise",
    "track_figures",
]

#: The options of the command, by the parameter of the library they set.
_OPTIONS = {
    "states": "--states",
    "conditions": "--conditions",
    "camera": "--camera",
    "lidar": "--lidar",
    "resolution": "--resolution",
    "p": "--p",
    "q": "--q",
    "ipm": "--ipm",
}


def _cmd(args: argparse.Namespace) -> int:
    from grainsim import report
    from grainsim.cli_args import options, output_dir, resolution
    from grainsim.errors import shown

    out = output_dir(args.out)
    conditions = None if args.conditions is None else args.conditions.split(",")
    scenario = load_scenario(args.scenario)
    with options(**_OPTIONS):
        plan = make_plan(
            scenario,
            states=args.states,
            conditions=conditions,
            camera=args.camera,
            lidar=args.lidar,
            resolution=resolution(args.resolution),
            p=args.p,
            q=args.q,
            ipm=args.ipm,
        )
    summary, written = run_evaluation(plan, out, quiet=args.quiet)
    rows = []
    for name, figures in summary["ipm"].items():
        if isinstance(figures, dict):
            rows.append(
                (
                    name,
                    figures["frames"],
                    _fmt_rate(figures["not_ready_rate"]),
                    _fmt_rate(figures["cart_lost_rate"]),
                    _fmt_cm(figures["mae_m"]),
                    _fmt_rate(figures["coverage"]),
                )
            )
    lid = summary["lidar_benchmark"]
    if lid["fill_states"]:
        rows.append(
            (
                "lidar_benchmark",
                lid["fill_states"],
                "-",
                "-",
                _fmt_cm(lid["mae_m"]),
                _fmt_rate(lid["coverage"]),
            )
        )
    report.info(f"reference IPM: {summary['ipm_mode']}")
    report.table(("source", "frames", "not ready", "cart lost", "MAE cm", "coverage"), rows)
    report.info(f"confidently wrong: {_fmt_rate(summary['ipm']['confidently_wrong_rate'])}")
    report.info(f"wrote {len(written)} files into {shown(out)}")
    return 0


def _fmt_cm(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.2f}"


def _fmt_rate(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def add_parser(sub: Any) -> None:
    """Register ``evaluate-frames`` on the CLI's subparsers."""
    p = sub.add_parser(
        "evaluate-frames",
        help="score the reference IPM and the LiDAR pipeline frame by frame",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    p.add_argument("scenario", help="scenario file or preset")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--states", type=int, default=DEFAULT_STATES, help="fill states (default 4)")
    p.add_argument(
        "--conditions",
        default=None,
        help=f"comma-separated conditions (default all: {','.join(CONDITIONS)})",
    )
    p.add_argument("--camera", default=None, help="stereo camera (default: the first one)")
    p.add_argument("--lidar", default=None, help="LiDAR (default: the scenario's first)")
    p.add_argument("--resolution", default=None, help="WIDTHxHEIGHT (default: the camera's)")
    p.add_argument("--p", type=int, default=DEFAULT_P, help="Eq. 6.11 half-window along x")
    p.add_argument("--q", type=int, default=DEFAULT_Q, help="Eq. 6.11 half-window across")
    add_ipm_argument(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd)


def add_ipm_argument(p: argparse.ArgumentParser) -> None:
    """``--ipm``: which reference IPM a command runs (:data:`grainsim.evaluation.IPM_MODES`;
    ``evaluate-frames`` and ``placement``)."""
    p.add_argument(
        "--ipm",
        default=DEFAULT_IPM,
        help=(
            f"reference IPM: {IPM_MODES[0]} (default; finds the cart from the GNSS hint, as "
            f"in the field) or {IPM_MODES[1]} (handed the true cart pose, privileged)"
        ),
    )
