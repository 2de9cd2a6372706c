"""``python -m benchmark lidar``: one OS0-64 revolution by depth images and by raycasting.

The default scenario at t = 100 s (auger pouring into the Parker 1348) seen by its
``benchmark`` LiDAR (an Ouster OS0-64 on the cart, seed section 3.1.4; 64 × 1024 =
65,536 beams). The scene's meshes are built once (nothing culled) and shared. Each method
scans it clean (``ideal=True``: the figures are the methods', not the noise's), the
method chosen by the renderer the scan is given (``sensors.lidar``):

* ``raycast``: a ``render.raycast.Raycaster``, every beam cast exactly; the reference the
  others are held to.
* ``depth_images``: a ``render.raster.Rasterizer``, the seed's four steps, for each of
  8-bit colour-packed (Eq. 3.20-3.22, α = 10 m) and float depth, nearest and bilinear
  sampling, at two virtual-camera resolutions (:data:`PX_PER_DEG`).

Figures per method: points per second (beams / wall time of one warm scan, best of
:data:`REPEATS`), and the range error against ``raycast`` over the beams both return
(median and 95th percentile, m), with the share of raycast returns the method also
returns (8-bit packing loses every depth beyond α; silhouettes differ by a pixel).

Peer: CARLA's CPU ray-cast LiDAR manages about 250 k rays/s on a desktop i7 (the figure
quoted in the issue; CARLA is not run here). Target: >= 1 M points/s for the fastest
method on 2 cores.
"""

from __future__ import annotations

import argparse
import time
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from benchmark.__main__ import Reporter
    from render.depth import DepthRenderer

#: The scene: the default scenario at this time, s (auger pouring, as ``benchmark render``).
SCENE_TIME_S = 100.0
#: The scenario's LiDAR used.
LIDAR_NAME = "benchmark"
#: Virtual-camera pixel densities at the image centre, px/deg: about 1 and 2 pixels per
#: OS0-64 azimuth step (1024 / 360° = 2.84 columns per degree).
PX_PER_DEG = (3.0, 6.0)
QUICK_PX_PER_DEG = (3.0,)
#: Timed scans per method (after one warm-up); the fastest counts.
REPEATS = 5
QUICK_REPEATS = 1
#: The issue's target for the fastest method, points/s.
TARGET_POINTS_PER_S = 1.0e6
#: CARLA's CPU LiDAR, rays/s on a desktop i7 (quoted in the issue, not measured here).
CARLA_RAYS_PER_S = 2.5e5


def _best_time(fn: Any, repeats: int) -> tuple[float, Any]:
    """(best wall time of ``repeats`` calls after one warm-up, s; the last result)."""
    result = fn()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def _errors(cloud: Any, reference: Any) -> dict[str, float]:
    both = cloud.valid & reference.valid
    err = np.abs(cloud.range_m[both].astype(np.float64) - reference.range_m[both])
    returned = int(reference.valid.sum())
    return {
        "median_err_m": float(np.median(err)) if err.size else 0.0,
        "p95_err_m": float(np.percentile(err, 95)) if err.size else 0.0,
        "returns_vs_raycast": float(both.sum()) / returned if returned else 0.0,
    }


def run(quick: bool = False, reporter: Reporter | None = None) -> dict[str, Any]:
    """Measure every method; returns the JSON figures (module docstring)."""
    import scenes
    from render.meshes import build_scene
    from render.raster import Rasterizer
    from render.raycast import Raycaster
    from sensors.lidar import DepthImageOptions, Lidar

    scenario = scenes.load_scenario("default")
    world = scenario.world_at(SCENE_TIME_S)
    spec_entry = next(entry for entry in scenario.lidars if entry.name == LIDAR_NAME)
    lidar = Lidar.from_mount_spec(spec_entry)
    start = time.perf_counter()
    scene = build_scene(world, None)
    build_s = time.perf_counter() - start
    raycaster, rasterizer = Raycaster(), Rasterizer()
    repeats = QUICK_REPEATS if quick else REPEATS
    n_points = lidar.spec.points_per_revolution

    def scan(renderer: DepthRenderer, options: Any = None) -> Any:
        return lidar.scan(world, renderer=renderer, ideal=True, scene=scene, options=options)

    seconds, reference = _best_time(lambda: scan(raycaster), repeats)
    methods: list[dict[str, Any]] = [
        {
            "name": "raycast",
            "points_per_s": n_points / seconds,
            "ms_per_scan": 1000.0 * seconds,
            "median_err_m": 0.0,
            "p95_err_m": 0.0,
            "returns_vs_raycast": 1.0,
            "returns": int(reference.valid.sum()),
        }
    ]
    for px_per_deg in QUICK_PX_PER_DEG if quick else PX_PER_DEG:
        for encoding in ("8bit", "float"):
            for sampling in ("nearest", "bilinear"):
                options = DepthImageOptions(
                    encoding=encoding, sampling=sampling, px_per_deg=px_per_deg
                )
                seconds, cloud = _best_time(lambda o=options: scan(rasterizer, o), repeats)
                cameras = lidar.virtual_cameras(world, options)
                pixels = sum(c.width * c.height for c in cameras)
                methods.append(
                    {
                        "name": f"depth_images {encoding} {sampling} {px_per_deg:g}px/deg",
                        "points_per_s": n_points / seconds,
                        "ms_per_scan": 1000.0 * seconds,
                        **_errors(cloud, reference),
                        "returns": int(cloud.valid.sum()),
                        "cameras": len(cameras),
                        "pixels": pixels,
                    }
                )
                if reporter is not None:
                    reporter.progress(f"{methods[-1]['name']}: done")
    best = max(methods, key=lambda m: m["points_per_s"])
    return {
        "points_per_s_best": best["points_per_s"],
        "best_method": best["name"],
        "points_per_revolution": n_points,
        "lidar": lidar.spec.name,
        "scene_time_s": SCENE_TIME_S,
        "scene_build_ms": 1000.0 * build_s,
        "target_points_per_s": TARGET_POINTS_PER_S,
        "carla_rays_per_s": CARLA_RAYS_PER_S,
        "methods": methods,
    }


def _table(figures: dict[str, Any], reporter: Reporter) -> str:
    rows = [
        [
            m["name"],
            f"{m['points_per_s'] / 1e6:.2f}",
            f"{m['ms_per_scan']:.1f}",
            f"{1000.0 * m['median_err_m']:.2f}",
            f"{1000.0 * m['p95_err_m']:.1f}",
            f"{100.0 * m['returns_vs_raycast']:.1f}",
            f"{m.get('pixels', 0) / 1e6:.2f}" if "pixels" in m else "-",
        ]
        for m in figures["methods"]
    ]
    return reporter.table(
        [
            "method",
            "M points/s",
            "ms/scan",
            "median err mm",
            "p95 err mm",
            "% of raycast returns",
            "Mpx rendered",
        ],
        rows,
    )


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    figures = run(quick=bool(args.quick), reporter=reporter)
    table = _table(figures, reporter)
    summary = (
        f"{figures['lidar']}, {figures['points_per_revolution']} beams, default scene at "
        f"t = {figures['scene_time_s']:g} s (meshes built once: "
        f"{figures['scene_build_ms']:.0f} ms).\n"
        f"fastest: {figures['best_method']} at {figures['points_per_s_best'] / 1e6:.2f} M "
        f"points/s (target >= {TARGET_POINTS_PER_S / 1e6:g} M; "
        f"{figures['points_per_s_best'] / CARLA_RAYS_PER_S:.1f}x CARLA's quoted "
        f"{CARLA_RAYS_PER_S / 1e3:g} k rays/s, not measured here)"
    )
    reporter.line(table)
    reporter.line(summary)
    reporter.write_results(args, "lidar", table, summary)
    reporter.figures(figures)
    return 0
