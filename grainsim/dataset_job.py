"""``grainsim dataset``: labelled frames sampled across a scenario's unload.

The command line of :mod:`grainsim.dataset_writer`, which makes the frames (see it for how
frames are drawn, written and resumed); the files of a dataset folder are listed in
:mod:`grainsim.dataset_format`. The library's names are importable from here too.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from grainsim import report
from grainsim.cli_args import add_executor_arguments, options
from grainsim.dataset_format import (
    DATASET_ENTRIES,
    DEFAULT_LIDAR_METHOD,
    FRAMES_DIR,
    LIDAR_METHODS,
)
from grainsim.dataset_frame import DatasetJob, render_frame, worker_init
from grainsim.dataset_writer import (
    DatasetResult,
    completed_frames,
    output_lock,
    plan_job,
    prepare_output,
    run_dataset,
    write_card,
    write_manifest,
)
from grainsim.errors import shown
from grainsim.randomize import load_randomize
from scenes import load_scenario

if TYPE_CHECKING:
    from scenes import Scenario

__all__ = [
    "DATASET_ENTRIES",
    "DatasetJob",
    "DatasetResult",
    "add_parser",
    "at_resolution",
    "completed_frames",
    "output_lock",
    "plan_job",
    "prepare_output",
    "render_frame",
    "run_dataset",
    "worker_init",
    "write_card",
    "write_manifest",
]

#: The options of the command, by the parameter of the library they set.
_OPTIONS = {
    "frames": "--frames",
    "sensors": "--sensors",
    "lidar_method": "--lidar-method",
    "out": "--out",
    "resume": "--resume",
    "overwrite": "--overwrite",
    "ray": "--ray",
    "workers": "--workers",
}


def _threads_per_worker(workers: int, ray: str | None) -> int:
    if ray is not None:
        return 1
    cores = (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    )
    return max(1, cores // workers)


def at_resolution(scenario: Scenario, size: tuple[int, int] | None) -> Scenario:
    """``scenario`` with every camera at ``size`` = (width, height) px (its field of view
    and everything else kept); None leaves the scenario as it is."""
    if size is None:
        return scenario
    w, h = size
    cameras = tuple(dataclasses.replace(c, width_px=w, height_px=h) for c in scenario.cameras)
    return dataclasses.replace(scenario, cameras=cameras)


def _cmd_dataset(args: argparse.Namespace) -> int:
    from grainsim.cli_args import executor_choice, mcap_file, output_dir, rerun_file, resolution

    workers = executor_choice(args.workers, args.ray)
    output_dir(args.out)
    rerun_file(args.rerun)
    mcap = mcap_file(args.mcap)
    size = resolution(args.resolution)
    scenario = at_resolution(load_scenario(args.scenario), size)
    with options(path="--randomize"):
        spec = load_randomize(args.randomize)
    sensors = (
        None if args.sensors is None else [s.strip() for s in args.sensors.split(",") if s.strip()]
    )
    with options(**_OPTIONS):
        job = plan_job(
            scenario,
            args.frames,
            args.out,
            randomize=spec,
            sensors=sensors,
            lidar_method=args.lidar_method,
            threads=_threads_per_worker(workers, args.ray),
        )
        result = run_dataset(
            job,
            workers=workers,
            ray=args.ray,
            resume=args.resume,
            overwrite=args.overwrite,
            quiet=args.quiet,
            command=_command_text(args),
        )
    out = Path(job.out)
    rate = result.made / result.wall_s if result.wall_s > 0 else math.nan
    extra_rows: list[tuple[str, object, object]] = []
    if args.rerun is not None:
        from grainsim.rerun_log import write_dataset_recording

        rrd = write_dataset_recording(Path(args.rerun), out, full_resolution=args.rerun_full)
        extra_rows.append(("rerun recording", job.frames, shown(rrd)))
    if mcap is not None:
        from grainsim.mcap_export import write_dataset_mcap

        with options(dataset_dir="--out", out_path="--mcap"):
            written = write_dataset_mcap(out, mcap)
        extra_rows.append(("MCAP recording (ROS 2)", written.messages, shown(written.path)))
    report.table(
        ("wrote", "count", "path"),
        [
            ("frames made", result.made, shown(out / FRAMES_DIR)),
            ("frames already complete", result.skipped, shown(out / FRAMES_DIR)),
            ("manifest rows", job.frames, shown(result.manifest)),
            ("dataset card", 1, shown(result.card)),
            *extra_rows,
            ("frames per second", round(rate, 3), ""),
        ],
    )
    return 0


def add_parser(subparsers: Any) -> None:
    """Register ``grainsim dataset``."""
    p = subparsers.add_parser(
        "dataset", help="labelled stereo/LiDAR frames sampled across a scenario's unload"
    )
    p.add_argument("scenario", help="scenario file or preset")
    p.add_argument("--frames", type=int, required=True, help="number of frames")
    p.add_argument("--out", required=True, help="output directory (new, empty or --resume)")
    p.add_argument("--randomize", metavar="SPEC", help="randomisation YAML file")
    p.add_argument(
        "--sensors",
        help="comma-separated: stereo, lidar (default: every sensor the scenario has)",
    )
    p.add_argument("--lidar-method", choices=LIDAR_METHODS, default=DEFAULT_LIDAR_METHOD)
    p.add_argument(
        "--resolution", default=None, help="WIDTHxHEIGHT of every camera (default: each one's)"
    )
    add_executor_arguments(p)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="skip frames already complete")
    mode.add_argument("--overwrite", action="store_true", help="replace a dataset in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--rerun", metavar="FILE.rrd", help="also write a rerun recording of the frames")
    p.add_argument(
        "--rerun-full",
        action="store_true",
        help="log the recording's images and depth at full resolution (default: 4x subsampled)",
    )
    p.add_argument(
        "--mcap", metavar="FILE.mcap", help="also write a ROS 2 MCAP recording of the frames"
    )
    p.set_defaults(func=_cmd_dataset)


def _command_text(args: argparse.Namespace) -> str:
    """The command line that makes this dataset (for the card)."""
    parts = ["grainsim dataset", str(args.scenario), f"--frames {args.frames}", f"--out {args.out}"]
    for flag, value in (
        ("--randomize", args.randomize),
        ("--sensors", args.sensors),
        ("--resolution", args.resolution),
        ("--workers", args.workers),
        ("--ray", args.ray),
    ):
        if value is not None:
            parts.append(f"{flag} {value}")
    if args.lidar_method != DEFAULT_LIDAR_METHOD:
        parts.append(f"--lidar-method {args.lidar_method}")
    return " ".join(parts)
