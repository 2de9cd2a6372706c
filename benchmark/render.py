"""``python -m benchmark render``: cost of each output set, our rasterizer against peers.

The default scene at t = 100 s (auger pouring) seen by the scenario's IPM camera at
640×360, 1280×720 and 1920×1080 (same field of view), rendered by our OSMesa rasterizer
(colour+depth+labels with shadows, colour only, depth+labels), by the Open3D raycaster
(depth+labels) and by pyrender on OSMesa (colour+depth, and with its directional shadows)
on the same meshes, camera and resolution. pyrender runs in its own process
(:mod:`benchmark.render_peer`) at the same time in the run. Then the depth difference
between rasterizer and raycaster, and the resident-memory growth over 2,000 rasterized
frames of a moving scene in one process.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from benchmark.__main__ import Reporter

RESOLUTIONS = ((640, 360), (1280, 720), (1920, 1080))
QUICK_RESOLUTIONS = ((1280, 720),)
FRAMES = 10
QUICK_FRAMES = 2
MEMORY_FRAMES = 2000
QUICK_MEMORY_FRAMES = 60
#: Frames rendered before the memory baseline is read (buffers, shader caches).
MEMORY_WARMUP_FRAMES = 50
SCENE_TIME_S = 100.0
TARGET_RATIO_VS_PYRENDER = 0.5
TARGET_RSS_GROWTH_MB = 50.0
OUTPUT_SETS = (("rgb", "depth", "labels"), ("rgb",), ("depth", "labels"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--no-peer", action="store_true", help="skip pyrender (no install, no peer figures)"
    )


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="utf-8") as f:
        for row in f:
            if row.startswith("VmRSS:"):
                return float(row.split()[1]) / 1024.0
    raise RuntimeError("VmRSS not found in /proc/self/status")


def _timed(fn: Any, frames: int) -> float:
    fn()  # warm-up
    start = time.perf_counter()
    for _ in range(frames):
        fn()
    return 1000.0 * (time.perf_counter() - start) / frames


def _camera(scenario: Any, world: Any, size: tuple[int, int]) -> Any:
    from sensors.camera import PinholeCamera

    spec = dataclasses.replace(scenario.camera(None), width_px=size[0], height_px=size[1])
    return PinholeCamera.from_spec(spec, world)


def _peer(scene: Any, camera: Any, world: Any, frames: int, reporter: Reporter) -> dict:
    from benchmark.render_peer import ensure_pyrender, write_peer_scene

    ensure_pyrender()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scene.npz"
        write_peer_scene(path, scene, camera, world)
        done = subprocess.run(
            [sys.executable, "-m", "benchmark.render_peer", str(path), str(frames)],
            capture_output=True,
            text=True,
            check=False,
        )
    if done.returncode != 0:
        reporter.progress(done.stderr.strip().splitlines()[-1] if done.stderr else "failed")
        raise RuntimeError(f"pyrender peer failed (exit {done.returncode})")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _depth_diff_mm(a: np.ndarray, b: np.ndarray) -> float:
    both = np.isfinite(a) & np.isfinite(b)
    return float(np.median(np.abs(a[both] - b[both]))) * 1000.0 if both.any() else float("nan")


def run(quick: bool, peer: bool, reporter: Reporter) -> dict[str, Any]:
    import scenes
    from render.meshes import build_scene, update_scene
    from render.raster import Rasterizer
    from render.raycast import Raycaster

    scenario = scenes.load_scenario("default")
    timeline = scenes.Timeline(scenario)
    world = timeline.world_at(SCENE_TIME_S)
    raster = Rasterizer()
    raycaster = Raycaster()
    frames = QUICK_FRAMES if quick else FRAMES
    rows: list[dict[str, Any]] = []
    for size in QUICK_RESOLUTIONS if quick else RESOLUTIONS:
        camera = _camera(scenario, world, size)
        scene = build_scene(world, [camera])
        row: dict[str, Any] = {"resolution": f"{size[0]}x{size[1]}"}
        for outputs in OUTPUT_SETS:
            key = "ms_raster_" + "_".join(outputs)
            row[key] = _timed(
                lambda o=outputs, c=camera, g=scene: raster.render(world, c, o, scene=g), frames
            )
        row["ms_raycast_depth_labels"] = _timed(
            lambda c=camera, g=scene: raycaster.render(world, c, ("depth", "labels"), scene=g),
            frames,
        )
        ours = raster.render(world, camera, ("depth",), scene=scene)["depth"]
        exact = raycaster.render(world, camera, ("depth",), scene=scene)["depth"]
        row["depth_median_diff_mm"] = _depth_diff_mm(ours, exact)
        if peer:
            reporter.progress(f"pyrender at {row['resolution']} ...")
            figures = _peer(scene, camera, world, frames, reporter)
            row["ms_pyrender_rgb_depth"] = figures["ms_rgb_depth"]
            row["ms_pyrender_rgb_depth_shadows"] = figures["ms_rgb_depth_shadows"]
            row["ratio_vs_pyrender"] = (
                row["ms_raster_rgb_depth_labels"] / row["ms_pyrender_rgb_depth"]
            )
        rows.append(row)
        reporter.progress(f"{row['resolution']}: done")

    # Memory: a moving scene, re-uploading the grain and particles every frame.
    n_frames = QUICK_MEMORY_FRAMES if quick else MEMORY_FRAMES
    camera = _camera(scenario, world, (640, 360))
    scene = build_scene(world, [camera])
    times = np.linspace(SCENE_TIME_S, SCENE_TIME_S + 60.0, n_frames)
    baseline = None
    for k, t in enumerate(times):
        moving = timeline.world_at(float(t))
        update_scene(scene, moving)
        raster.render(moving, camera, ("rgb", "depth", "labels"), scene=scene)
        if k + 1 == MEMORY_WARMUP_FRAMES or (baseline is None and k + 1 == n_frames):
            baseline = _rss_mb()
    rss_growth = _rss_mb() - (baseline or 0.0)
    main_row = next(r for r in rows if r["resolution"] == "1280x720")
    return {
        "ms_720p_rgb_depth_labels": main_row["ms_raster_rgb_depth_labels"],
        "ratio_vs_pyrender_720p": main_row.get("ratio_vs_pyrender"),
        "depth_median_diff_mm": main_row["depth_median_diff_mm"],
        "rss_growth_mb_2000_frames": rss_growth,
        "memory_frames": n_frames,
        "resolutions": rows,
    }


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    figures = run(bool(args.quick), not args.no_peer, reporter)
    columns = [
        ("resolution", "resolution"),
        ("ms_raster_rgb_depth_labels", "ours rgb+depth+labels ms"),
        ("ms_raster_rgb", "ours rgb ms"),
        ("ms_raster_depth_labels", "ours depth+labels ms"),
        ("ms_raycast_depth_labels", "raycast depth+labels ms"),
        ("ms_pyrender_rgb_depth", "pyrender rgb+depth ms"),
        ("ms_pyrender_rgb_depth_shadows", "pyrender +shadows ms"),
        ("ratio_vs_pyrender", "ours / pyrender"),
        ("depth_median_diff_mm", "raster-raycast median mm"),
    ]
    table = reporter.table(
        [c[1] for c in columns],
        [[_fmt(r.get(c[0])) for c in columns] for r in figures["resolutions"]],
    )
    summary = (
        f"RSS growth over {figures['memory_frames']} frames (640x360, moving scene): "
        f"{figures['rss_growth_mb_2000_frames']:.1f} MB (target < {TARGET_RSS_GROWTH_MB:g} MB)\n"
        f"target: ours (with shadows) <= {TARGET_RATIO_VS_PYRENDER} x pyrender rgb+depth at 720p"
    )
    reporter.line(table)
    reporter.line(summary)
    reporter.write_results(args, "render", table, summary)
    reporter.figures(figures)
    return 0
