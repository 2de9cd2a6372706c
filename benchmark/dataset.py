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

Frames/s per worker are also given in units of the machine yardstick
(:mod:`benchmark.yardstick`: raw ``StereoSGBM`` SGBM_3WAY on a 1280×720 pair, timed in the
same run, before and after the timed frames, best of both): a frame's seconds per worker
over the yardstick's, so the figure compares across machines and loads; the target is at
most :data:`UNITS_TARGET` units per frame.

It also records where a frame's time goes and how often the render side reuses work:

* the mesh cache's hit rate (``render.meshes.mesh_cache_stats``) over the timed frames, as
  the workers saw it;
* the per-frame cost split into scene build (``render.meshes.build_scene``: the LiDAR's and
  the stereo capture's scenes, made from one build of the frame's parts by
  ``render.meshes.shared_parts``), stereo capture (without its scene build), LiDAR scan,
  writing (PNG, ``.npz``, PCD, ``.npy``, text files) and the rest, measured under cProfile
  on :data:`PROFILED_FRAMES` more frames of the 1-worker pool (the profiler's own cost is
  in the figures; the frames/s figures above are measured without it), and the share of
  the frame spent outside capture and scan (target at most :data:`OUTSIDE_SHARE_TARGET`);
* the raycast of one LiDAR revolution on a new ``build_scene`` per frame, as the dataset
  casts it, with a new raycaster per frame (every triangle built again) and with one
  raycaster that reuses the geometry that did not change (``render.raycast``):
  :data:`SCAN_FRAMES` frames :data:`SCAN_SPACING_S` apart from :data:`SCAN_START_S`, each
  frame's best of :data:`SCAN_REPEATS` runs (:func:`scan_reuse`).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import json
import math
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
#: Target of a frame's seconds per worker over the yardstick's SGBM_3WAY seconds (the
#: dataset-throughput issue: 2.5 times faster than the 7.0 units measured before it).
UNITS_TARGET = 2.8
#: Target of the share of a frame's time outside capture and scan (same issue).
OUTSIDE_SHARE_TARGET = 0.2
#: Frames made under cProfile for the per-frame cost split (quick: 1).
PROFILED_FRAMES = 3
#: Stages of the cost split, and the functions a frame's writer calls that each one is.
STAGES = ("scene_build", "capture", "scan", "write", "other")
_STAGE_OF_CALL = {
    "build_scene": "scene_build",
    "capture": "capture",
    "scan": "scan",
    "write_png": "write",
    "write_npz": "write",
    "write_pcd": "write",
    "save": "write",
    "write_text": "write",
}
#: LiDAR revolutions timed for the raycaster's reuse: frames of the default scenario this
#: far apart from this time on (a 384-frame dataset's spacing, mid-unload), best of this
#: many runs (quick: 3 frames, one run).
SCAN_FRAMES = 6
SCAN_SPACING_S = 1.0
SCAN_START_S = 60.0
SCAN_REPEATS = 5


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


def _frame_with_cpu(job: DatasetJob, index: int) -> tuple[dict[str, Any], float, int, int]:
    """One frame, the CPU time its worker process spent on it, s, and the mesh-cache hits
    and misses it made in that process."""
    from grainsim.dataset_job import render_frame
    from render.meshes import mesh_cache_stats

    before = mesh_cache_stats()
    start = time.process_time()
    row = render_frame(job, index)
    cpu = time.process_time() - start
    after = mesh_cache_stats()
    return row, cpu, after.hits - before.hits, after.misses - before.misses


def _timed(
    executor: Any, out: Path, frames: int, workers: int, quick: bool
) -> tuple[float, float, str, tuple[int, int]]:
    """(frames per second, share of ``workers`` cores the workers got, output digest,
    mesh-cache (hits, misses)) of one run on a warmed executor into ``out``."""
    from grainsim.dataset_job import prepare_output, write_manifest

    job = _job(out, frames, QUICK_RESOLUTION if quick else RESOLUTION, quick)
    prepare_output(job, resume=False, overwrite=False)
    start = time.perf_counter()
    done = [r for _, r in executor.map(functools.partial(_frame_with_cpu, job), range(frames))]
    wall = time.perf_counter() - start
    write_manifest(Path(job.out), [row for row, *_ in done])
    cpu_share = sum(cpu for _, cpu, _, _ in done) / (workers * wall)
    cache = (sum(hits for *_, hits, _ in done), sum(misses for *_, misses in done))
    return frames / wall, cpu_share, _digest(Path(job.out)), cache


def _profiled_frame(job: DatasetJob, index: int) -> dict[str, float]:
    """Seconds frame ``index`` spent in each of :data:`STAGES` under cProfile, in the
    worker: the calls the frame's writer (``grainsim.dataset_frame._write_frame``) makes,
    by name (:data:`_STAGE_OF_CALL`), with the scene the stereo capture builds moved from
    capture to scene build; "other" is the rest of ``render_frame`` (drawing the world,
    the IPM message of the heightmap, the frame's folder)."""
    import cProfile
    import pstats

    from grainsim.dataset_job import render_frame

    profile = cProfile.Profile()
    profile.runcall(render_frame, job, index)
    stats: dict[tuple[str, int, str], Any] = pstats.Stats(profile).stats  # type: ignore[attr-defined]

    def keys(path: str, name: str) -> list[tuple[str, int, str]]:
        found = [k for k in stats if k[0].endswith(path) and k[2] == name]
        if not found:
            raise RuntimeError(
                f"profiled frame {index}: no call of {path}:{name} (the stages of a dataset "
                f"frame moved; update benchmark.dataset._STAGE_OF_CALL)"
            )
        return found

    (writer,) = keys("grainsim/dataset_frame.py", "_write_frame")
    (frame,) = keys("grainsim/dataset_frame.py", "render_frame")
    seconds = dict.fromkeys(STAGES, 0.0)
    for (_, _, name), (*_, callers) in stats.items():
        stage = _STAGE_OF_CALL.get(name)
        if stage is not None and writer in callers:
            seconds[stage] += callers[writer][3]
    for build in keys("render/meshes.py", "build_scene"):
        for capture in keys("sensors/capture.py", "capture"):
            inner = stats[build][4].get(capture)
            if inner is not None:
                seconds["capture"] -= inner[3]
                seconds["scene_build"] += inner[3]
    seconds["other"] = stats[frame][3] - sum(seconds.values())
    return seconds


def scan_reuse(quick: bool, threads: int = THREADS_PER_WORKER) -> dict[str, float]:
    """ms to cast one LiDAR revolution (the default scenario's LiDAR, every beam from its
    pose, ``Raycaster.cast`` as ``Lidar.scan`` calls it) on a new ``build_scene`` per frame
    culled to the LiDAR's views, as a dataset frame casts it: ``scan_rebuilt_ms`` with a new
    raycaster per frame (every triangle built again) and ``scan_reused_ms`` with one
    raycaster across the frames (the geometry that did not change is reused). Each figure
    is the mean over the frames after the first of each frame's best of
    :data:`SCAN_REPEATS` runs."""
    import numpy as np

    import scenes
    from render.meshes import build_scene
    from render.raycast import Raycaster
    from sensors.lidar import Lidar

    scenario = scenes.load_scenario("default")
    mount = scenario.lidars[0]
    if quick:
        mount = dataclasses.replace(mount, preset=QUICK_LIDAR)
    lidar = Lidar.from_mount_spec(mount)
    beams = lidar.spec.directions().reshape(-1, 3)
    frames = []
    for k in range(3 if quick else SCAN_FRAMES):
        world = scenario.world_at(SCAN_START_S + k * SCAN_SPACING_S)
        T = lidar.pose(world)
        rays = (np.broadcast_to(T[:3, 3], beams.shape), beams @ T[:3, :3].T)
        frames.append((rays, build_scene(world, lidar.virtual_cameras(world))))

    def cast(frame: Any, raycaster: Raycaster) -> float:
        (origins, directions), scene = frame
        start = time.perf_counter()
        raycaster.cast(origins, directions, scene)
        return time.perf_counter() - start

    cast(frames[0], Raycaster(nthreads=threads))  # loads Open3D
    best = {key: [math.inf] * len(frames) for key in ("scan_rebuilt_ms", "scan_reused_ms")}
    for _ in range(1 if quick else SCAN_REPEATS):
        rebuilt = [cast(frame, Raycaster(nthreads=threads)) for frame in frames]
        shared = Raycaster(nthreads=threads)
        reused = [cast(frame, shared) for frame in frames]
        for key, times in (("scan_rebuilt_ms", rebuilt), ("scan_reused_ms", reused)):
            best[key] = [min(b, t) for b, t in zip(best[key], times, strict=True)]
    return {key: 1e3 * sum(times[1:]) / (len(times) - 1) for key, times in best.items()}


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

    from benchmark import yardstick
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
    hits = misses = 0
    profiled: list[dict[str, float]] = []
    yardstick_repeats = yardstick.QUICK_REPEATS if quick else yardstick.REPEATS
    sgbm_ms = yardstick.measure(yardstick_repeats)["sgbm_3way_ms"]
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
                        fps, cpu_share, digest, cache = _timed(
                            executor, out, frames, workers, quick
                        )
                        if fps > best[key]:
                            best[key], share[key] = fps, cpu_share
                        digests.add(digest)
                        hits, misses = hits + cache[0], misses + cache[1]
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
                profiled = _profiled(one, tmp / "profiled", quick)
        finally:
            ray.shutdown()
    sgbm_ms = min(sgbm_ms, yardstick.measure(yardstick_repeats)["sgbm_3way_ms"])
    for key, figure in names.items():
        figures[figure] = best[key]
        figures[f"cpu_share_{key}"] = share[key]
    figures.update(ratios(figures))
    figures["yardstick_sgbm_3way_ms"] = sgbm_ms
    figures.update(yardstick_units(figures, sgbm_ms))
    figures["identical_bytes"] = len(digests) == 1
    figures["mesh_cache_hits"] = hits
    figures["mesh_cache_misses"] = misses
    figures["mesh_cache_hit_rate"] = hits / (hits + misses) if hits + misses else 0.0
    figures["profiled_frames"] = len(profiled)
    for stage in STAGES:
        figures[f"profiled_{stage}_ms"] = 1e3 * sum(p[stage] for p in profiled) / len(profiled)
    figures["outside_capture_scan_share"] = outside_share(
        {stage: figures[f"profiled_{stage}_ms"] for stage in STAGES}
    )
    if progress:
        progress("timing LiDAR revolutions on a new scene per frame")
    figures.update(scan_reuse(quick))
    return figures


def _profiled(executor: Any, out: Path, quick: bool) -> list[dict[str, float]]:
    """The cost split (:func:`_profiled_frame`) of :data:`PROFILED_FRAMES` frames made by
    ``executor`` (warmed) into ``out``."""
    from grainsim.dataset_job import prepare_output

    frames = 1 if quick else PROFILED_FRAMES
    job = _job(out, frames, QUICK_RESOLUTION if quick else RESOLUTION, quick)
    prepare_output(job, resume=False, overwrite=False)
    return [r for _, r in executor.map(functools.partial(_profiled_frame, job), range(frames))]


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


def yardstick_units(fps: dict[str, float], sgbm_ms: float) -> dict[str, float]:
    """A frame's seconds per worker in units of the yardstick's SGBM_3WAY time ``sgbm_ms``:
    ``units_per_frame_1_worker`` = 1 / (fps_1_worker · sgbm_s) and
    ``units_per_frame_2_workers`` = 2 / (fps_2_workers · sgbm_s)."""
    if not (math.isfinite(sgbm_ms) and sgbm_ms > 0.0):
        raise ValueError(
            f"the yardstick's SGBM time must be a positive number of ms, got {sgbm_ms!r}"
        )
    sgbm_s = 1e-3 * sgbm_ms
    return {
        "units_per_frame_1_worker": 1.0 / (fps["fps_1_worker"] * sgbm_s),
        "units_per_frame_2_workers": 2.0 / (fps["fps_2_workers"] * sgbm_s),
    }


def outside_share(stage_ms: dict[str, float]) -> float:
    """Share of a frame's time (the sum over :data:`STAGES`) spent outside capture and scan:
    scene build, writing and the rest."""
    total = sum(stage_ms[stage] for stage in STAGES)
    if not total > 0.0:
        raise ValueError(f"the stages of a frame must take some time, got {stage_ms!r}")
    return (total - stage_ms["capture"] - stage_ms["scan"]) / total


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    figures = run(bool(args.quick), reporter.progress)
    rows = [
        ["1 local worker", f"{figures['fps_1_worker']:.3f}", ""],
        ["2 local workers", f"{figures['fps_2_workers']:.3f}", ""],
        ["2 Ray workers (local Ray)", f"{figures['fps_2_ray']:.3f}", ""],
        [
            "yardstick units per frame and worker, 1 / 2 local workers (frame s / SGBM_3WAY s)",
            " / ".join(f"{figures[f'units_per_frame_{k}']:.2f}" for k in ("1_worker", "2_workers")),
            f"≤ {UNITS_TARGET}",
        ],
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
        [
            "mesh cache hit rate in the timed frames (hits / lookups)",
            f"{figures['mesh_cache_hit_rate']:.3f} ({figures['mesh_cache_hits']} / "
            f"{figures['mesh_cache_hits'] + figures['mesh_cache_misses']})",
            "",
        ],
        [
            "ms per frame under cProfile: " + " / ".join(s.replace("_", " ") for s in STAGES),
            " / ".join(f"{figures[f'profiled_{s}_ms']:.0f}" for s in STAGES),
            "",
        ],
        [
            "share of the frame outside capture and scan (scene build, write, other)",
            f"{figures['outside_capture_scan_share']:.2f}",
            f"≤ {OUTSIDE_SHARE_TARGET}",
        ],
        [
            "ms to raycast a LiDAR revolution, new scene per frame: rebuilt / reused",
            f"{figures['scan_rebuilt_ms']:.1f} / {figures['scan_reused_ms']:.1f}",
            "",
        ],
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
        f"uses one worker process of the same kind. Mesh cache: lookups of the vehicles' and "
        f"the auger's parts by the timed frames in all three configurations, after the "
        f"warm-up. Cost split: {figures['profiled_frames']} more frame(s) of the 1-worker "
        f"pool under cProfile (its overhead included); scene build counts both scenes of a "
        f"frame (the LiDAR's and the stereo capture's, made from one build of its parts), "
        f"capture is without its scene, write "
        f"is the PNG, .npz, PCD, .npy and text writers, other the rest (the world, the IPM "
        f"message). LiDAR revolution: the default scenario's LiDAR on a new build_scene per "
        f"frame, frames {SCAN_SPACING_S:g} s apart from {SCAN_START_S:g} s, "
        f"{THREADS_PER_WORKER} thread, mean over the frames after the first of each frame's "
        f"best of {SCAN_REPEATS} runs; rebuilt = a new raycaster per frame, reused = one raycaster "
        f"for all frames. Yardstick units: a frame's seconds per worker over the SGBM_3WAY "
        f"time of the machine yardstick, {figures['yardstick_sgbm_3way_ms']:.1f} ms in this "
        f"run (best of its timings before and after the frames). 1-minute load average at "
        f"the end: "
        f"{os.getloadavg()[0]:.2f} (other work on the machine lowers the 2-worker figures)."
    )
    reporter.write_results(args, "dataset", note, table)
    reporter.figures(figures)
    return 0
