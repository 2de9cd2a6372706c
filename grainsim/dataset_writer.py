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

A run holds a lock on the output folder from before it looks at the folder until the card
is written (:func:`output_lock`), so a second run on the same folder is refused instead of
deleting the first one's temporary frames; ``overwrite`` removes only what a grainsim
dataset of the known format writes (:func:`prepare_output`).
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import json
import os
import re
import shutil
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from grainsim.dataset_format import (
    CARD,
    DATASET_ENTRIES,
    DATASET_RECORD,
    DATASET_VERSION,
    DEFAULT_LIDAR_METHOD,
    FILE_COLUMN_PREFIX,
    FRAME_RECORD,
    FRAMES_DIR,
    LEGEND,
    LIDAR_METHODS,
    LOCK_FILE,
    MANIFEST,
    MAX_RECORD_BYTES,
    SENSORS,
    card_files,
    format_problem,
    frame_dir,
    frame_files,
    legend_json,
)
from grainsim.dataset_frame import DatasetJob, render_frame, stereo_cameras, worker_init
from grainsim.errors import InputError, shown
from grainsim.randomize import RandomizeSpec, resolve_presets
from grainsim.user_files import read_regular_file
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
                source = shown(scenario.source or scenario.name)
                raise InputError("sensors", f" {s}: scenario {source} has no {what}")
    if not chosen:
        raise InputError(
            "",
            f"scenario {shown(scenario.source or scenario.name)}: no stereo camera and no lidar "
            "to record",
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

#: A frame's folder under ``frames/`` (:func:`grainsim.dataset_format.frame_id`) and the
#: temporary folder a frame is written into before it is renamed into place.
_FRAME_DIR = re.compile(r"\d{6}")
_TEMPORARY_FRAME_DIR = re.compile(r"\.\d{6}-.+")


def completed_frames(out: str | Path, frames: int) -> list[int]:
    """Indices < ``frames`` whose folder is in place (complete by construction)."""
    return [k for k in range(frames) if (frame_dir(out, k) / FRAME_RECORD).is_file()]


def _same_file(fd: int, path: Path) -> bool:
    try:
        on_disk = os.stat(path, follow_symlinks=False)
    except FileNotFoundError:
        return False
    held = os.fstat(fd)
    return (held.st_dev, held.st_ino) == (on_disk.st_dev, on_disk.st_ino)


@contextlib.contextmanager
def output_lock(out: str | Path) -> Iterator[Path]:
    """Hold the lock of the dataset folder ``out`` (made when missing) for the block.

    The lock is an ``fcntl.flock`` on :data:`~grainsim.dataset_format.LOCK_FILE` in the
    folder, which holds the holder's pid; a second run on the same folder, of any mode, is
    refused (:class:`InputError` naming that pid) before it looks at the folder, so it can
    neither delete the first run's temporary frames nor write into its dataset. The lock
    file is not part of the dataset: it is removed when the block ends, and the system
    drops the lock of a run that was killed.
    """
    folder = Path(out)
    where = shown(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError("out", f" {where}: exists and is not a directory")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_FILE
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
        except OSError as exc:
            raise InputError(
                "out", f" {where}: cannot open the lock file {LOCK_FILE} ({exc.strerror})"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            os.close(fd)
            pid = holder if holder.isdigit() else "unknown"
            raise InputError(
                "out",
                f" {where}: another grainsim dataset run (pid {pid}) is writing this folder; "
                "wait for it to end",
            ) from None
        if _same_file(fd, path):
            break
        os.close(fd)  # its holder removed the file between our open and our lock: again
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield path
    finally:
        if _same_file(fd, path):
            path.unlink()
        os.close(fd)


def _dataset_record(out: Path) -> dict[str, Any]:
    """The ``dataset.json`` of the non-empty folder ``out``, or :class:`InputError` naming
    the file when it is not the record of a grainsim dataset of a known format and
    version (then nothing in ``out`` is a dataset's to replace)."""
    meta = out / DATASET_RECORD

    def refused(why: str) -> InputError:
        return InputError(
            "out",
            f" {shown(out)}: not empty and holds no grainsim dataset ({why}); choose a new or "
            "empty directory",
        )

    if not os.path.lexists(meta):
        raise refused(f"no {DATASET_RECORD}")
    try:
        if meta.is_symlink():
            raise ValueError("a symlink, which a dataset never writes")
        record = json.loads(read_regular_file(meta, MAX_RECORD_BYTES))
    except (OSError, ValueError, RecursionError) as exc:
        raise refused(f"{shown(meta)}: unreadable: {exc}") from None
    problem = format_problem(record)
    if problem is None and record.get("version") != DATASET_VERSION:
        got = record.get("version")
        problem = f"{DATASET_RECORD} version must be {DATASET_VERSION}, got {got!r}"
    if problem is None and not all(
        isinstance(names, list) and all(isinstance(n, str) for n in names)
        for names in (record.get("cameras"), record.get("lidars"))
    ):
        problem = f"{DATASET_RECORD} cameras and lidars must be lists of names"
    if problem is not None:
        raise refused(f"{shown(meta)}: {problem}")
    return dict(record)


def _not_the_datasets(out: Path, path: Path, why: str) -> InputError:
    return InputError(
        "out",
        f" {shown(out)}: {shown(path)} is not what a grainsim dataset writes ({why}), and "
        "only a dataset's own files are removed: move it away first",
    )


def _frame_folder(out: Path, folder: Path, names: set[str]) -> Path:
    """``folder`` (a frame's or a temporary one), checked to hold only regular files of
    ``names``; :class:`InputError` naming the first entry that is anything else."""
    if folder.is_symlink() or not folder.is_dir():
        raise _not_the_datasets(out, folder, "a frame folder must be a directory")
    for entry in sorted(folder.iterdir()):
        if entry.is_symlink() or not entry.is_file():
            raise _not_the_datasets(out, entry, "a frame holds regular files only")
        if entry.name not in names:
            raise _not_the_datasets(out, entry, "no file of this dataset's frames")
    return folder


def _temporary_frames(out: Path, names: set[str]) -> list[Path]:
    """The temporary folders of frames killed mid-write under ``out/frames``, each checked
    by :func:`_frame_folder`."""
    frames = out / FRAMES_DIR
    if frames.is_symlink() or not frames.is_dir():
        return []
    return [
        _frame_folder(out, entry, names)
        for entry in sorted(frames.iterdir())
        if _TEMPORARY_FRAME_DIR.fullmatch(entry.name)
    ]


def _dataset_entries(out: Path, record: dict[str, Any]) -> list[Path]:
    """What ``overwrite`` removes: the :data:`DATASET_ENTRIES` in ``out``, each checked to
    be what a dataset of ``record`` writes (regular files; ``frames/`` holding only frame
    folders and temporary frame folders, each holding only the frame files the record's
    cameras and LiDARs give). :class:`InputError` naming the first entry that is not; then
    nothing is removed."""
    names = {*frame_files(record["cameras"], record["lidars"]), FRAME_RECORD}
    found = []
    for name in DATASET_ENTRIES:
        path = out / name
        if not os.path.lexists(path):
            continue
        if name == FRAMES_DIR:
            if path.is_symlink() or not path.is_dir():
                raise _not_the_datasets(out, path, f"{FRAMES_DIR} must be a directory")
            for entry in sorted(path.iterdir()):
                if not (
                    _FRAME_DIR.fullmatch(entry.name) or _TEMPORARY_FRAME_DIR.fullmatch(entry.name)
                ):
                    raise _not_the_datasets(out, entry, "not a frame folder")
                _frame_folder(out, entry, names)
        elif path.is_symlink() or not path.is_file():
            raise _not_the_datasets(out, path, "must be a regular file")
        found.append(path)
    return found


def prepare_output(job: DatasetJob, *, resume: bool, overwrite: bool) -> list[int]:
    """Make ``job.out`` ready; return the frames already complete (resume).

    Refuses (:class:`InputError`) a path that is a file, a non-empty folder that is not
    a grainsim dataset (its ``dataset.json`` missing, or not of the format and version
    of :mod:`grainsim.dataset_format`), and a dataset folder without ``resume`` or
    ``overwrite`` (or, with ``resume``, one holding a different dataset). ``overwrite``
    removes the :data:`DATASET_ENTRIES` only, and only when each is what such a dataset
    writes (:func:`_dataset_entries`; a file of the user's in ``frames/`` is refused,
    nothing removed); ``resume`` removes only temporary frame folders. The lock file of
    :func:`output_lock` is not counted as content.
    """
    out = Path(job.out)
    where = shown(out)
    record = job.record()
    if out.exists() and not out.is_dir():
        raise InputError("out", f" {where}: exists and is not a directory")
    existing = sorted(p.name for p in out.iterdir() if p.name != LOCK_FILE) if out.is_dir() else []
    stale: list[Path] = []
    if existing:
        old = _dataset_record(out)
        if not (resume or overwrite):
            raise InputError(
                "out",
                f" {where}: already holds a dataset; pass ",
                "resume",
                " to continue it or ",
                "overwrite",
                " to replace it",
            )
        if resume:
            differs = sorted(k for k in set(old) | set(record) if old.get(k) != record.get(k))
            if differs:
                raise InputError(
                    "resume",
                    f": {where} holds a different dataset ({', '.join(differs)} differ); use ",
                    "overwrite",
                    " to replace it",
                )
            names = {*frame_files(old["cameras"], old["lidars"]), FRAME_RECORD}
            stale = _temporary_frames(out, names)
        else:
            for path in _dataset_entries(out, old):
                if path.is_dir():
                    shutil.rmtree(path)
                else:
                    path.unlink()
    frames = out / FRAMES_DIR
    frames.mkdir(parents=True, exist_ok=True)
    for folder in stale:  # temporary folders of frames killed mid-write
        shutil.rmtree(folder)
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
        *card_files(job.record()["cameras"], job.record()["lidars"]),
        "",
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
    """Make every frame of ``job`` not yet complete, then the manifest and the card, holding
    the folder's lock (:func:`output_lock`) throughout. Raises :class:`InputError` (nothing
    written) when the output folder is refused (:func:`prepare_output`), another run holds
    its lock, or ``ray`` is asked for and Ray is missing."""
    from grainsim.parallel import Executor, import_ray
    from grainsim.progress import Progress

    start = time.perf_counter()
    if ray is not None:
        import_ray()  # a missing Ray is bad input: say so before anything is written
    out = Path(job.out)
    with output_lock(out):
        done = set(prepare_output(job, resume=resume, overwrite=overwrite))
        todo = [k for k in range(job.frames) if k not in done]
        executor = Executor(workers, ray=ray, initializer=worker_init, initargs=(job.threads,))
        with executor, Progress(job.frames, initial=len(done), enabled=not quiet) as progress:
            for _ in executor.map(functools.partial(render_frame, job), todo):
                progress.advance()
        rows = [
            json.loads((frame_dir(out, k) / FRAME_RECORD).read_text(encoding="utf-8"))
            for k in range(job.frames)
        ]
        manifest = write_manifest(out, rows)
        card = write_card(out, job, rows, command)
    return DatasetResult(len(todo), len(done), manifest, card, time.perf_counter() - start)
