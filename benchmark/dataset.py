"""``python -m benchmark dataset``: dataset frames per second on 1 and 2 local workers and
2 Ray workers, on the same frames.

Each configuration makes the same frames of the default scenario (the IPM stereo rig at
640×360 with depth, disparity and labels, plus the OS0-64 benchmark LiDAR by raycast, and
the ground-truth heightmap) into its own folder, with one rendering thread per worker so
the figure is the pool's scaling, not the libraries' internal threads. Workers are started
and warmed up (a frame per worker, into a scratch folder) before the clock starts; the three
configurations are then timed in turn, :data:`REPEATS` times, and each figure is the best
run (other work on a shared machine only ever slows a run down). The peer is two
independent processes making every other frame, timed in the same turns. All folders must hold
the same bytes; the benchmark says whether they do. ``--quick``: 2 frames at 160×90 of the
first 20 s, a 16-beam LiDAR, one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import json
import os
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from benchmark.__main__ import Reporter
    from grainsim.dataset_frame import DatasetJob

FRAMES = 12
QUICK_FRAMES = 2
RESOLUTION = (640, 360)
QUICK_RESOLUTION = (160, 90)
QUICK_DURATION_S = 20.0
QUICK_LIDAR = "velodyne_vlp16"
#: Timed runs per configuration (best counts).
REPEATS = 3
#: Threads per worker for the software rasterizer and the raycaster.
THREADS_PER_WORKER = 1
#: Target of fps_2_workers / (2 · fps_1_worker).
SCALING_TARGET = 0.8


def _job(out: Path, frames: int, resolution: tuple[int, int], quick: bool) -> DatasetJob:
    import scenes
    from grainsim.dataset_job import plan_job
    from sensors.capture import sized

    scenario = scenes.load_scenario("default")
    ipm = sized(scenario.camera("ipm"), *resolution)
    scenario = dataclasses.replace(scenario, cameras=(ipm,))
    if quick:  # the first QUICK_DURATION_S of the unload, a 16-beam LiDAR
        lidars = tuple(dataclasses.replace(li, preset=QUICK_LIDAR) for li in scenario.lidars)
        scenario = dataclasses.replace(scenario, duration_s=QUICK_DURATION_S, lidars=lidars)
    return plan_job(scenario, frames, out, threads=THREADS_PER_WORKER)


def _digest(folder: Path) -> str:
    """sha256 over every file's relative path and bytes, except the dataset card."""
    h = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file() and p.name != "README.md"):
        h.update(str(path.relative_to(folder)).encode())
        h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def _warm(executor: Any, tmp: Path, name: str, workers: int, quick: bool) -> None:
    """Start the workers and make one frame each (into a scratch folder)."""
    from grainsim.dataset_job import prepare_output, render_frame

    res = QUICK_RESOLUTION if quick else RESOLUTION
    warm = _job(tmp / f"{name}-warmup", workers, res, quick)
    prepare_output(warm, resume=False, overwrite=False)
    list(executor.map(functools.partial(render_frame, warm), range(warm.frames)))


def _frame_with_cpu(job: DatasetJob, index: int) -> tuple[dict[str, Any], float]:
    """One frame and the CPU time its worker process spent on it, s."""
    from grainsim.dataset_job import render_frame

    start = time.process_time()
    row = render_frame(job, index)
    return row, time.process_time() - start


def _timed(
    executor: Any, out: Path, frames: int, workers: int, quick: bool
) -> tuple[float, float, str]:
    """(frames per second, share of ``workers`` cores the workers got, output digest) of
    one run on a warmed executor into ``out``."""
    from grainsim.dataset_job import prepare_output, write_manifest

    job = _job(out, frames, QUICK_RESOLUTION if quick else RESOLUTION, quick)
    prepare_output(job, resume=False, overwrite=False)
    start = time.perf_counter()
    done = [r for _, r in executor.map(functools.partial(_frame_with_cpu, job), range(frames))]
    wall = time.perf_counter() - start
    write_manifest(Path(job.out), [row for row, _ in done])
    cpu_share = sum(cpu for _, cpu in done) / (workers * wall)
    return frames / wall, cpu_share, _digest(Path(job.out))


_PEER_SCRIPT = """
import json, sys, time
from pathlib import Path
from grainsim.dataset_job import prepare_output, render_frame, worker_init
worker_init({threads})
from benchmark.dataset import _job
warm = _job(Path(sys.argv[1]) / "warm", 1, {res}, {quick})
prepare_output(warm, resume=False, overwrite=False)
render_frame(warm, 0)
job = _job(Path(sys.argv[1]) / "frames", {frames}, {res}, {quick})
(Path(job.out) / "frames").mkdir(parents=True, exist_ok=True)
print("ready", flush=True)
sys.stdin.readline()
start, cpu = time.perf_counter(), time.process_time()
for k in range(int(sys.argv[2]), {frames}, 2):
    render_frame(job, k)
print(json.dumps([time.perf_counter() - start, time.process_time() - cpu]), flush=True)
"""


def _independent_processes(tmp: Path, frames: int, quick: bool) -> tuple[float, float]:
    """The peer: two separate Python processes (no pool, no shared queue) each making every
    other frame, started together once both are warm. (frames per second, CPU share)."""
    import subprocess
    import sys

    res = QUICK_RESOLUTION if quick else RESOLUTION
    script = _PEER_SCRIPT.format(threads=THREADS_PER_WORKER, res=res, quick=quick, frames=frames)
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", script, str(tmp / f"peer{k}"), str(k)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for k in range(2)
    ]
    for proc in procs:
        assert proc.stdout is not None
        if proc.stdout.readline().strip() != "ready":
            raise RuntimeError("a peer process failed to start")
    for proc in procs:
        assert proc.stdin is not None
        proc.stdin.write("go\n")
        proc.stdin.flush()
    results = []
    for proc in procs:
        out, _ = proc.communicate()
        results.append(json.loads(out.strip().splitlines()[-1]))
    wall = max(r[0] for r in results)
    return frames / wall, sum(r[1] for r in results) / (2 * wall)


def run(quick: bool, progress: Any = None) -> dict[str, Any]:
    """Warm all three executors, then time them in turn ``REPEATS`` times (interleaved,
    so a burst of other load on the machine hits all three); each figure is the best."""
    import ray

    from grainsim.dataset_job import worker_init
    from grainsim.parallel import Executor

    frames = QUICK_FRAMES if quick else FRAMES
    repeats = 1 if quick else REPEATS
    res = QUICK_RESOLUTION if quick else RESOLUTION
    init = (THREADS_PER_WORKER,)
    figures: dict[str, Any] = {
        "frames": frames,
        "resolution": f"{res[0]}x{res[1]}",
        "repeats": repeats,
    }
    names = {
        "1_worker": "fps_1_worker",
        "2_workers": "fps_2_workers",
        "2_ray": "fps_2_ray",
        "2_processes": "fps_2_processes",
    }
    best = dict.fromkeys(names, 0.0)
    share = dict.fromkeys(names, 0.0)
    digests: set[str] = set()
    with tempfile.TemporaryDirectory(prefix="grainsim-bench-dataset-") as name:
        tmp = Path(name)
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        try:
            with (
                Executor(1, in_process=False, initializer=worker_init, initargs=init) as one,
                Executor(2, initializer=worker_init, initargs=init) as two,
                Executor(ray="auto", initializer=worker_init, initargs=init) as on_ray,
            ):
                executors = {"1_worker": (one, 1), "2_workers": (two, 2), "2_ray": (on_ray, 2)}
                for key, (executor, workers) in executors.items():
                    _warm(executor, tmp, key, workers, quick)
                for rep in range(repeats):
                    for key, (executor, workers) in executors.items():
                        out = tmp / f"{key}-{rep}"
                        fps, cpu_share, digest = _timed(executor, out, frames, workers, quick)
                        if fps > best[key]:
                            best[key], share[key] = fps, cpu_share
                        digests.add(digest)
                        if progress:
                            progress(
                                f"run {rep + 1}/{repeats}, {key}: {fps:.3f} frames/s, "
                                f"workers got {cpu_share:.0%} of {workers} core(s)"
                            )
                    fps, cpu_share = _independent_processes(tmp / f"peer-{rep}", frames, quick)
                    if fps > best["2_processes"]:
                        best["2_processes"], share["2_processes"] = fps, cpu_share
                    if progress:
                        progress(
                            f"run {rep + 1}/{repeats}, 2 independent processes: {fps:.3f} "
                            f"frames/s, they got {cpu_share:.0%} of 2 cores"
                        )
        finally:
            ray.shutdown()
    for key, figure in names.items():
        figures[figure] = best[key]
        figures[f"cpu_share_{key}"] = share[key]
    figures.update(ratios(figures))
    figures["identical_bytes"] = len(digests) == 1
    return figures


def ratios(fps: dict[str, float]) -> dict[str, float]:
    """The ratios the benchmark reports from its frames/s figures (``fps_1_worker``,
    ``fps_2_workers``, ``fps_2_ray``, ``fps_2_processes``): ``scaling_efficiency`` =
    fps_2_workers / (2 · fps_1_worker) (1 = two workers make twice the frames of one),
    ``ray_vs_local`` = fps_2_ray / fps_2_workers and ``pool_vs_processes`` =
    fps_2_workers / fps_2_processes."""
    return {
        "scaling_efficiency": fps["fps_2_workers"] / (2.0 * fps["fps_1_worker"]),
        "ray_vs_local": fps["fps_2_ray"] / fps["fps_2_workers"],
        "pool_vs_processes": fps["fps_2_workers"] / fps["fps_2_processes"],
    }


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    figures = run(bool(args.quick), reporter.progress)
    rows = [
        ["1 local worker", f"{figures['fps_1_worker']:.3f}", ""],
        ["2 local workers", f"{figures['fps_2_workers']:.3f}", ""],
        ["2 Ray workers (local Ray)", f"{figures['fps_2_ray']:.3f}", ""],
        [
            "scaling efficiency fps_2 / (2 · fps_1)",
            f"{figures['scaling_efficiency']:.3f}",
            f"≥ {SCALING_TARGET}",
        ],
        ["Ray / local, 2 workers", f"{figures['ray_vs_local']:.3f}", ""],
        ["peer: 2 independent processes", f"{figures['fps_2_processes']:.3f}", ""],
        ["2 local workers / 2 independent processes", f"{figures['pool_vs_processes']:.3f}", ""],
        [
            "CPU the workers got (1 / 2 / Ray / peer), share of their cores",
            " / ".join(
                f"{figures[f'cpu_share_{k}']:.2f}"
                for k in ("1_worker", "2_workers", "2_ray", "2_processes")
            ),
            "",
        ],
        ["same bytes in all three", "yes" if figures["identical_bytes"] else "NO", "yes"],
    ]
    table = reporter.table(["figure", "frames/s or ratio", "target"], rows)
    reporter.line(table)
    note = (
        f"{figures['frames']} frames of the default scenario: IPM stereo rig at "
        f"{figures['resolution']} (images, depth, disparity, labels), OS0-64 LiDAR by "
        f"raycast, ground-truth heightmap; {THREADS_PER_WORKER} rendering thread per "
        "worker; workers warmed up before timing; the three configurations are timed in "
        f"turn {figures['repeats']} times and each figure is the best. CPU share = worker "
        f"CPU time / (workers × wall time) of that run: below 1, other work on the machine "
        f"took the cores. Peer: two separate Python processes (no pool) each making every "
        f"other frame, timed in the same turns: the scaling a pool could reach on the "
        f"machine as it was. The 1-worker run "
        f"uses one worker process of the same kind. 1-minute load average at the end: "
        f"{os.getloadavg()[0]:.2f} (other work on the machine lowers the 2-worker figures)."
    )
    reporter.write_results(args, "dataset", note, table)
    reporter.figures(figures)
    return 0
