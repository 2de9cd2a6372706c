"""``grainsim dataset``: labelled frames sampled across a scenario's unload.

Frame k of N is drawn at a time in the k-th of N equal slots of the scenario's duration
(its place within the slot, and everything ``--randomize`` names, drawn from
``frame_rng(scenario seed, k)``), so a frame's content depends only on the command, never
on how many workers or which machines made it. Per frame, only what the chosen sensors
need is rendered and written into ``DIR/frames/NNNNNN/``:

=====================  ==============================================================
file                   content
=====================  ==============================================================
``CAM_left.png``       (H, W, 3) uint8 sRGB, the left image as the camera delivers it
``CAM_right.png``      the right image
``CAM_depth.npy``      (H, W) float32 depth along the left optical axis, m, NaN = none
``CAM_depth.png``      the same as KITTI uint16 PNG: value = depth·256 m, 0 = invalid
``CAM_disparity.png``  KITTI uint16 PNG: value = disparity·256 px, 0 = invalid
``CAM_labels.png``     indexed PNG, pixel value = label id (``labels_legend.json``)
``CAM_calib.json``     the rectified rig (:meth:`sensors.StereoCamera.to_json`)
``CAM_calib.txt``      KITTI calib text (with ``Tr_velo_to_cam`` of the first LiDAR)
``LIDAR.pcd``          binary PCD v0.7: x y z (m, LiDAR frame) range (m) azimuth
                       elevation (rad) ring (uint16) label (uint8), returns only
``heightmap.npz``      ground truth: ``z`` (nx, ny) float32 cart-frame height, m, NaN
                       = invalid; ``valid``; ``origin_xy_m``, ``cell_xy_m`` (2,) m (the
                       ``initial_fill: heightmap`` format); ``ipm_heights_m`` (32, 18)
                       float32 height above the near rim, m, 5 cm steps, NaN = not seen;
                       ``ipm_impact_cell`` (2,) int32, (-1, -1) = none
``frame.json``         the frame's manifest row
=====================  ==============================================================

A frame is written into a temporary folder and renamed into place, so a folder
``frames/NNNNNN`` is complete by construction; ``--resume`` skips those. At the end
``manifest.parquet`` (one row per frame) and the dataset card ``README.md`` (the only
file holding the wall-clock time) are written.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grainsim import report
from grainsim.cli_args import add_executor_arguments
from grainsim.dataset_frame import (
    LIDAR_METHODS,
    SENSORS,
    DatasetJob,
    frame_dir,
    legend_json,
    render_frame,
    stereo_cameras,
    worker_init,
)
from grainsim.errors import UsageError
from grainsim.randomize import RandomizeSpec, load_randomize, resolve_presets
from scenes import Scenario, load_scenario

#: Names a dataset folder holds (``--overwrite`` removes exactly these).
DATASET_ENTRIES = (
    "dataset.json",
    "frames",
    "manifest.parquet",
    "labels_legend.json",
    "README.md",
)

__all__ = [
    "DatasetJob",
    "DatasetResult",
    "add_parser",
    "plan_job",
    "prepare_output",
    "render_frame",
    "run_dataset",
    "worker_init",
    "write_card",
    "write_manifest",
    "write_rerun",
]


def plan_job(
    scenario: Scenario,
    frames: int,
    out: str | Path,
    *,
    randomize: RandomizeSpec | None = None,
    sensors: Sequence[str] | None = None,
    lidar_method: str = "raycast",
    threads: int = 0,
) -> DatasetJob:
    """Check the request (raises :class:`UsageError`, nothing written) and resolve the
    presets the randomisation draws."""
    if not (isinstance(frames, int) and frames >= 1):
        raise UsageError(f"--frames must be an integer >= 1, got {frames!r}")
    if lidar_method not in LIDAR_METHODS:
        raise UsageError(
            f"--lidar-method {lidar_method!r}: must be one of {', '.join(LIDAR_METHODS)}"
        )
    available = tuple(
        s
        for s, ok in (("stereo", bool(stereo_cameras(scenario))), ("lidar", bool(scenario.lidars)))
        if ok
    )
    if sensors is None:
        chosen = available
    else:
        chosen = tuple(dict.fromkeys(sensors))
        for s in chosen:
            if s not in SENSORS:
                raise UsageError(
                    f"--sensors {','.join(sensors)}: unknown sensor {s!r} "
                    f"(allowed: {', '.join(SENSORS)})"
                )
            if s not in available:
                what = "stereo camera (baseline_m > 0)" if s == "stereo" else "lidar"
                raise UsageError(
                    f"--sensors {s}: scenario {scenario.source or scenario.name} has no {what}"
                )
    if not chosen:
        raise UsageError(
            f"scenario {scenario.source or scenario.name}: no stereo camera and no lidar to record"
        )
    spec = RandomizeSpec() if randomize is None else randomize
    return DatasetJob(
        scenario=scenario,
        randomize=spec,
        presets=resolve_presets(spec, scenario),
        frames=frames,
        sensors=tuple(s for s in SENSORS if s in chosen),
        out=str(Path(out).resolve()),
        lidar_method=lidar_method,
        threads=threads,
    )


# -- the output folder ------------------------------------------------------------------------


def completed_frames(out: str | Path, frames: int) -> list[int]:
    """Indices < ``frames`` whose folder is in place (complete by construction)."""
    return [k for k in range(frames) if (frame_dir(out, k) / "frame.json").is_file()]


def prepare_output(job: DatasetJob, *, resume: bool, overwrite: bool) -> list[int]:
    """Make ``job.out`` ready; return the frames already complete (resume).

    Refuses (:class:`UsageError`) a path that is a file, a non-empty folder that is not
    a grainsim dataset, and a dataset folder without ``resume`` or ``overwrite`` (or,
    with ``resume``, one holding a different dataset).
    """
    out = Path(job.out)
    record = job.record()
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    existing = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if existing:
        meta = out / "dataset.json"
        if not meta.is_file():
            raise UsageError(
                f"--out {out}: not empty and holds no grainsim dataset (no dataset.json); "
                "choose a new or empty directory"
            )
        if not (resume or overwrite):
            raise UsageError(
                f"--out {out}: already holds a dataset; pass --resume to continue it or "
                "--overwrite to replace it"
            )
        if resume:
            try:
                old = json.loads(meta.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise UsageError(f"--resume: {meta}: unreadable ({exc})") from exc
            differs = sorted(k for k in set(old) | set(record) if old.get(k) != record.get(k))
            if differs:
                raise UsageError(
                    f"--resume: {out} holds a different dataset ({', '.join(differs)} "
                    "differ); use --overwrite to replace it"
                )
        else:
            for name in DATASET_ENTRIES:
                path = out / name
                if path.is_dir():
                    shutil.rmtree(path)
                elif path.exists():
                    path.unlink()
    frames = out / "frames"
    frames.mkdir(parents=True, exist_ok=True)
    for stale in frames.glob(".*"):  # temporary folders of frames killed mid-write
        shutil.rmtree(stale, ignore_errors=True)
    _write_atomic(out / "dataset.json", json.dumps(record, indent=2, sort_keys=True) + "\n")
    _write_atomic(out / "labels_legend.json", legend_json())
    return completed_frames(out, job.frames)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


# -- the manifest and the card ----------------------------------------------------------------


def write_manifest(out: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """``manifest.parquet``: one row per frame, columns in a fixed order with fixed types
    (poses as 16 float64, row-major ``T_world_*``; files as ``file_NAME`` paths relative
    to the dataset folder)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    flat = []
    for row in sorted(rows, key=lambda r: r["index"]):
        r = {k: v for k, v in row.items() if k != "files"}
        r.update({f"file_{k}": v for k, v in row["files"].items()})
        flat.append(r)
    keys = list(dict.fromkeys(k for r in flat for k in sorted(r)))
    first = ["index", "seed", "world_seed", "t_s"]
    keys = first + [k for k in keys if k not in first]

    def arrow_type(key: str) -> pa.DataType:
        sample = next(r[key] for r in flat if key in r)
        if isinstance(sample, bool):
            return pa.bool_()
        if isinstance(sample, int):
            return pa.int64()
        if isinstance(sample, float):
            return pa.float64()
        if isinstance(sample, list):
            return pa.list_(pa.float64())
        return pa.string()

    schema = pa.schema([(k, arrow_type(k)) for k in keys])
    table = pa.Table.from_pylist(flat, schema=schema)
    path = out / "manifest.parquet"
    tmp = out / f".manifest.{os.getpid()}.tmp"
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)
    return path


def write_card(out: Path, job: DatasetJob, rows: Sequence[dict[str, Any]], command: str) -> Path:
    """The dataset card ``README.md`` (the only file with the wall-clock time)."""
    s = job.scenario
    stamp = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    n_files = sum(len(r["files"]) for r in rows)
    size = sum(p.stat().st_size for p in (out / "frames").rglob("*") if p.is_file())
    spec_text = job.randomize.text.strip()
    randomize = (
        ["```yaml", spec_text, "```"]
        if spec_text
        else ["None: every frame uses the scenario's settings."]
    )
    points = [v for r in rows for k, v in r.items() if k.endswith("_points")]
    mean_points = f"{sum(points) / len(rows):.0f} per frame" if points else "no LiDAR"
    lighting = sorted({r["lighting"] for r in rows})
    lines = [
        f"# grainsim dataset: {s.name}",
        "",
        f"Generated {stamp} by `{command}`.",
        "",
        "| | |",
        "|---|---|",
        f"| scenario | {s.name} ({s.source or 'preset'}), seed {s.seed}, {s.duration_s:g} s |",
        f"| cart / combine | {', '.join(sorted({r['cart'] for r in rows}))} / "
        f"{', '.join(sorted({r['combine'] for r in rows}))} |",
        f"| frames | {len(rows)}, t = {min(r['t_s'] for r in rows):.2f}-"
        f"{max(r['t_s'] for r in rows):.2f} s |",
        f"| sensors | {', '.join(job.sensors)} |",
        f"| lighting | {', '.join(lighting)} |",
        f"| LiDAR returns | {mean_points} |",
        f"| files | {n_files} frame files, {size / 1e6:.1f} MB |",
        "",
        "## Randomisation",
        "",
        *randomize,
        "",
        "## Layout",
        "",
        "`frames/NNNNNN/` holds one frame (see `grainsim.dataset_job` for every file);",
        "`manifest.parquet` has one row per frame (time, lighting, dust, poses, fill volume,",
        "file paths); `labels_legend.json` maps label ids to names and colours.",
        "",
        "```python",
        "import grainsim.datasets",
        "",
        f"for frame in grainsim.datasets.load({str(out)!r}):",
        "    frame.t_s, frame.stereo, frame.lidar, frame.heightmap, frame.ipm_heights_m",
        "```",
        "",
    ]
    path = out / "README.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


# -- the job ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class DatasetResult:
    """What a run wrote: frames made now, frames found complete, the manifest and card."""

    made: int
    skipped: int
    manifest: Path
    card: Path
    wall_s: float


def run_dataset(
    job: DatasetJob,
    *,
    workers: int = 1,
    ray: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    quiet: bool = False,
    command: str = "grainsim dataset",
) -> DatasetResult:
    """Make every frame of ``job`` not yet complete, then the manifest and the card."""
    from grainsim.parallel import Executor, import_ray
    from grainsim.progress import Progress

    start = time.perf_counter()
    if ray is not None:
        import_ray()  # a missing Ray is bad input: say so before anything is written
    done = set(prepare_output(job, resume=resume, overwrite=overwrite))
    todo = [k for k in range(job.frames) if k not in done]
    executor = Executor(workers, ray=ray, initializer=worker_init, initargs=(job.threads,))
    with executor, Progress(job.frames, initial=len(done), enabled=not quiet) as progress:
        for _ in executor.map(functools.partial(render_frame, job), todo):
            progress.advance()
    out = Path(job.out)
    rows = [
        json.loads((frame_dir(out, k) / "frame.json").read_text(encoding="utf-8"))
        for k in range(job.frames)
    ]
    manifest = write_manifest(out, rows)
    card = write_card(out, job, rows, command)
    return DatasetResult(len(todo), len(done), manifest, card, time.perf_counter() - start)


def write_rerun(path: Path, out: Path) -> Path:
    """A rerun recording of a finished dataset: per frame (timeline ``t``, s), the grain
    surface, each stereo camera with its left image, each LiDAR's points in the world
    frame and the fill volume."""
    from grainsim.datasets import load
    from grainsim.rerun_log import Recorder

    recorder = Recorder(path, application_id="grainsim dataset")
    try:
        for frame in load(out):
            recorder.set_time(frame.t_s)
            T_world_cart = np.asarray(frame.meta["T_world_cart"], dtype=np.float64).reshape(4, 4)
            recorder.heightmap("world/cart/grain", frame.heightmap, T_world_cart, (230, 190, 60))
            for name, sample in frame.stereo.items():
                recorder.camera(f"world/{name}", sample.rig.left, sample.left)
            for name, cloud in frame.lidar.items():
                T = cloud.T_world_lidar
                recorder.points(
                    f"world/{name}", cloud.xyz.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
                )
            recorder.scalar("series/fill_volume_m3", float(frame.meta["fill_volume_m3"]))
    finally:
        recorder.close()
    return path


def _threads_per_worker(workers: int, ray: str | None) -> int:
    if ray is not None:
        return 1
    cores = (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    )
    return max(1, cores // workers)


def _cmd_dataset(args: argparse.Namespace) -> int:
    from grainsim.cli_args import executor_choice, rerun_file

    workers = executor_choice(args.workers, args.ray)
    rerun_file(args.rerun)
    scenario = load_scenario(args.scenario)
    spec = load_randomize(args.randomize)
    sensors = (
        None if args.sensors is None else [s.strip() for s in args.sensors.split(",") if s.strip()]
    )
    job = plan_job(
        scenario,
        args.frames,
        args.out,
        randomize=spec,
        sensors=sensors,
        lidar_method=args.lidar_method,
        threads=_threads_per_worker(workers, args.ray),
    )
    command = _command_text(args)
    result = run_dataset(
        job,
        workers=workers,
        ray=args.ray,
        resume=args.resume,
        overwrite=args.overwrite,
        quiet=args.quiet,
        command=command,
    )
    out = Path(job.out)
    rate = result.made / result.wall_s if result.wall_s > 0 else math.nan
    extra_rows: list[tuple[str, object, object]] = []
    if args.rerun is not None:
        extra_rows.append(("rerun recording", job.frames, write_rerun(Path(args.rerun), out)))
    report.table(
        ("wrote", "count", "path"),
        [
            ("frames made", result.made, out / "frames"),
            ("frames already complete", result.skipped, out / "frames"),
            ("manifest rows", job.frames, result.manifest),
            ("dataset card", 1, result.card),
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
    p.add_argument("--lidar-method", choices=LIDAR_METHODS, default="raycast")
    add_executor_arguments(p)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="skip frames already complete")
    mode.add_argument("--overwrite", action="store_true", help="replace a dataset in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--rerun", metavar="FILE.rrd", help="also write a rerun recording of the frames")
    p.set_defaults(func=_cmd_dataset)


def _command_text(args: argparse.Namespace) -> str:
    """The command line that makes this dataset (for the card)."""
    parts = ["grainsim dataset", str(args.scenario), f"--frames {args.frames}", f"--out {args.out}"]
    for flag, value in (
        ("--randomize", args.randomize),
        ("--sensors", args.sensors),
        ("--workers", args.workers),
        ("--ray", args.ray),
    ):
        if value is not None:
            parts.append(f"{flag} {value}")
    if args.lidar_method != "raycast":
        parts.append(f"--lidar-method {args.lidar_method}")
    return " ".join(parts)
