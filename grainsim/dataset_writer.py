"""Writing a dataset (the library of ``grainsim dataset``, :mod:`grainsim.dataset_job`).

:func:`plan_job` checks a request, :func:`prepare_output` makes the output folder ready
(or refuses it), :func:`run_dataset` makes the frames
(:func:`grainsim.dataset_frame.render_frame` on the executors of :mod:`grainsim.parallel`)
and writes the manifest and the card. The names and codings of the files are those of
:mod:`grainsim.dataset_format`. Bad input raises :class:`grainsim.errors.InputError`
naming the parameter, before anything is written.

Frame k of N is drawn at a time in the k-th of N equal slots of the scenario's duration
(its place within the slot, and everything the randomisation names, drawn from
``frame_rng(scenario seed, k)``), so a frame's content depends only on the request, never
on how many workers or which machines made it. A frame is written into a temporary folder
and renamed into place, so a folder ``frames/NNNNNN`` is complete by construction; a
resumed run skips those. At the end ``manifest.parquet`` (one row per frame) and the
dataset card ``README.md`` (the only file holding the wall-clock time) are written.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grainsim.dataset_format import (
    CARD,
    DATASET_ENTRIES,
    DATASET_RECORD,
    DEFAULT_LIDAR_METHOD,
    FILE_COLUMN_PREFIX,
    FRAME_RECORD,
    FRAMES_DIR,
    LEGEND,
    LIDAR_METHODS,
    MANIFEST,
    SENSORS,
    frame_dir,
    legend_json,
    pose_key,
)
from grainsim.dataset_frame import DatasetJob, render_frame, stereo_cameras, worker_init
from grainsim.errors import InputError
from grainsim.randomize import RandomizeSpec, resolve_presets
from scenes import Scenario


def plan_job(
    scenario: Scenario,
    frames: int,
    out: str | Path,
    *,
    randomize: RandomizeSpec | None = None,
    sensors: Sequence[str] | None = None,
    lidar_method: str = DEFAULT_LIDAR_METHOD,
    threads: int = 0,
) -> DatasetJob:
    """Check the request (raises :class:`InputError` naming the parameter, nothing
    written) and resolve the presets the randomisation draws."""
    if not (isinstance(frames, int) and frames >= 1):
        raise InputError("frames", f" must be an integer >= 1, got {frames!r}")
    if lidar_method not in LIDAR_METHODS:
        raise InputError(
            "lidar_method", f" {lidar_method!r}: must be one of {', '.join(LIDAR_METHODS)}"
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
                raise InputError(
                    "sensors",
                    f" {','.join(sensors)}: unknown sensor {s!r} (allowed: {', '.join(SENSORS)})",
                )
            if s not in available:
                what = "stereo camera (baseline_m > 0)" if s == "stereo" else "lidar"
                raise InputError(
                    "sensors", f" {s}: scenario {scenario.source or scenario.name} has no {what}"
                )
    if not chosen:
        raise InputError(
            "",
            f"scenario {scenario.source or scenario.name}: no stereo camera and no lidar to record",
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
    return [k for k in range(frames) if (frame_dir(out, k) / FRAME_RECORD).is_file()]


def prepare_output(job: DatasetJob, *, resume: bool, overwrite: bool) -> list[int]:
    """Make ``job.out`` ready; return the frames already complete (resume).

    Refuses (:class:`InputError`) a path that is a file, a non-empty folder that is not
    a grainsim dataset, and a dataset folder without ``resume`` or ``overwrite`` (or,
    with ``resume``, one holding a different dataset).
    """
    out = Path(job.out)
    record = job.record()
    if out.exists() and not out.is_dir():
        raise InputError("out", f" {out}: exists and is not a directory")
    existing = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if existing:
        meta = out / DATASET_RECORD
        if not meta.is_file():
            raise InputError(
                "out",
                f" {out}: not empty and holds no grainsim dataset (no {DATASET_RECORD}); "
                "choose a new or empty directory",
            )
        if not (resume or overwrite):
            raise InputError(
                "out",
                f" {out}: already holds a dataset; pass ",
                "resume",
                " to continue it or ",
                "overwrite",
                " to replace it",
            )
        if resume:
            try:
                old = json.loads(meta.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise InputError("resume", f": {meta}: unreadable ({exc})") from exc
            differs = sorted(k for k in set(old) | set(record) if old.get(k) != record.get(k))
            if differs:
                raise InputError(
                    "resume",
                    f": {out} holds a different dataset ({', '.join(differs)} differ); use ",
                    "overwrite",
                    " to replace it",
                )
        else:
            for name in DATASET_ENTRIES:
                path = out / name
                if path.is_dir():
                    shutil.rmtree(path)
                elif path.exists():
                    path.unlink()
    frames = out / FRAMES_DIR
    frames.mkdir(parents=True, exist_ok=True)
    for stale in frames.glob(".*"):  # temporary folders of frames killed mid-write
        shutil.rmtree(stale, ignore_errors=True)
    _write_atomic(out / DATASET_RECORD, json.dumps(record, indent=2, sort_keys=True) + "\n")
    _write_atomic(out / LEGEND, legend_json())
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
        r.update({FILE_COLUMN_PREFIX + k: v for k, v in row["files"].items()})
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
    path = out / MANIFEST
    tmp = out / f".manifest.{os.getpid()}.tmp"
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)
    return path


def write_card(out: Path, job: DatasetJob, rows: Sequence[dict[str, Any]], command: str) -> Path:
    """The dataset card ``README.md`` (the only file with the wall-clock time)."""
    s = job.scenario
    stamp = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    n_files = sum(len(r["files"]) for r in rows)
    size = sum(p.stat().st_size for p in (out / FRAMES_DIR).rglob("*") if p.is_file())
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
    path = out / CARD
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
    """Make every frame of ``job`` not yet complete, then the manifest and the card.
    Raises :class:`InputError` (nothing written) when the output folder is refused
    (:func:`prepare_output`) or ``ray`` is asked for and Ray is missing."""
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
        json.loads((frame_dir(out, k) / FRAME_RECORD).read_text(encoding="utf-8"))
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
            T_world_cart = np.asarray(frame.meta[pose_key("cart")], dtype=np.float64).reshape(4, 4)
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
