"""``python -m benchmark realism``: what each of the field world's effects costs and what it
does to the reference IPM — the user's speed/accuracy trade for realism.

Ablation, on the ``field_dust`` preset's frames: the clean world (every field knob off),
then each effect alone — terrain, auger vibration, hitch articulation, motion blur (the
cheap ``velocity`` method), rising dust (with the lens dirt it leaves) — and all of them
together (``field_dust`` itself). Each variant runs its own timeline (the field changes
where the grain lands), and is sampled at :data:`FRAME_TIMES_S` (the auger pours from
t = 0). Per variant: ms per stereo pair of rendering and image formation
(``StereoCapturer.capture``, mean over the frames after the first, which builds the
scene), and the reference IPM's MAE over the seen cells, coverage, and ``not_ready``
share (:func:`ipm_eval.metrics.errors.heightmap_errors` against the true rim-relative
heightmap; MAE and coverage over the ``active`` frames).

Motion blur, exact against cheap: the same frames of the vibration-only variant with the
vehicles standing (:func:`still_vehicles`: the renderer's textures are anchored in the
world, so driving vehicles would smear the sub-frames with texture sliding over moving
surfaces) formed with ``subframes`` (:data:`EXACT_SUBFRAMES` renders), with ``velocity``
and without blur, the same random stream: mean absolute difference of the 8-bit images
over the frame and the ms of each; once with the preset's vibration and exposure, once
shaken harder over a longer fixed exposure (:func:`strong_shake`).

Dust sweep: the rising-dust variant with its emission scaled from 0 up by
:data:`SWEEP_FACTOR` a step until the reference IPM fails (``not_ready`` on at least
:data:`FAIL_NOT_READY` of the frames or MAE above :data:`FAIL_MAE_M`), one step past it;
per step the airborne density (mean over the frames of the plume's density at the IPM
camera and over the cart's opening up to 2 m above the rim), MAE and ``not_ready`` share,
as a table and a figure ``realism_dust.png`` next to the results file.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from benchmark.__main__ import Reporter

PRESET = "field_dust"
#: Frame times of every variant, s (the auger pours from 0 s; 120 s scenario).
FRAME_TIMES_S = (8.0, 22.0, 36.0, 50.0, 64.0, 78.0, 92.0, 106.0)
QUICK_FRAME_TIMES_S = (20.0, 60.0)
#: Sub-frames of the exact blur the cheap one is compared with.
EXACT_SUBFRAMES = 16
QUICK_EXACT_SUBFRAMES = 4
#: The strong-shake comparison: the preset's vibration amplitudes times this (at most the
#: 3° bound), over a fixed exposure of this many seconds.
STRONG_SHAKE = 4.0
STRONG_EXPOSURE_S = 0.02
#: The sweep's emission steps multiply by this; its first non-zero step is the preset's
#: emission divided by this twice.
SWEEP_FACTOR = 3.0
#: The sweep stops one step after the IPM fails, or after this many steps.
MAX_SWEEP_STEPS = 9
QUICK_MAX_SWEEP_STEPS = 3
#: The IPM has failed at a step where at least this share of frames is ``not_ready`` ...
FAIL_NOT_READY = 0.5
#: ... or where the MAE over the active frames exceeds this, m.
FAIL_MAE_M = 0.10
PLOT_NAME = "realism_dust.png"
DEFAULT_PLOT_DIR = Path("out/benchmark")
VARIANTS = ("clean", "terrain", "vibration", "articulation", "blur", "rising_dust", "all")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--plot-dir",
        type=Path,
        default=None,
        help="where realism_dust.png goes (default: next to --results, else out/benchmark)",
    )


def variants(field: Any) -> dict[str, Any]:
    """The ablation's scenarios from the ``field`` preset: each effect alone, none, all."""
    from scenes.field import ArticulationSpec, TerrainSpec, VibrationSpec
    from scenes.plume import RisingDustSpec

    cam = field.camera("ipm")
    still = dataclasses.replace(
        cam,
        imaging=dataclasses.replace(
            cam.imaging,
            motion_blur=dataclasses.replace(cam.imaging.motion_blur, method="off"),
        ),
    )
    others = tuple(c for c in field.cameras if c.name != "ipm")
    clean = dataclasses.replace(
        field,
        terrain=TerrainSpec(),
        articulation=ArticulationSpec(),
        vibration=VibrationSpec(),
        rising_dust=RisingDustSpec(),
        cameras=(still, *others),
    )
    return {
        "clean": clean,
        "terrain": dataclasses.replace(clean, terrain=field.terrain),
        "vibration": dataclasses.replace(clean, vibration=field.vibration),
        "articulation": dataclasses.replace(clean, articulation=field.articulation),
        "blur": dataclasses.replace(clean, cameras=field.cameras),
        "rising_dust": dataclasses.replace(clean, rising_dust=field.rising_dust),
        "all": field,
    }


def _sized(s: Any, quick: bool) -> Any:
    if not quick:
        return s
    from sensors.capture import sized

    cams = tuple(sized(c, 640, 360) if c.name == "ipm" else c for c in s.cameras)
    return dataclasses.replace(s, cameras=cams)


def _with_blur(s: Any, method: str, subframes: int) -> Any:
    cams = []
    for c in s.cameras:
        if c.name == "ipm":
            blur = dataclasses.replace(c.imaging.motion_blur, method=method, subframes=subframes)
            c = dataclasses.replace(c, imaging=dataclasses.replace(c.imaging, motion_blur=blur))
        cams.append(c)
    return dataclasses.replace(s, cameras=tuple(cams))


def air_density(world: Any, camera_xyz: np.ndarray) -> tuple[float, float]:
    """(at the camera, mean over the cart's opening up to 2 m above the rim) airborne dust
    density of ``world``'s plume, particles/m³ (0, 0 without one)."""
    plume = world.plume
    if plume is None:
        return 0.0, 0.0
    cart = world.cart
    xs = np.linspace(-0.5 * cart.length_m, 0.5 * cart.length_m, 9)
    ys = np.linspace(-0.5 * cart.width_m, 0.5 * cart.width_m, 5)
    zs = np.linspace(cart.rim_z_m, cart.rim_z_m + 2.0, 5)
    grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    T = np.asarray(world.T_world_cart, dtype=np.float64)
    points = grid @ T[:3, :3].T + T[:3, 3]
    at_camera = float(plume.density(np.asarray(camera_xyz, dtype=np.float64)[None], world.t_s)[0])
    return at_camera, float(np.mean(plume.density(points, world.t_s)))


def measure(s: Any, times: tuple[float, ...]) -> dict[str, Any]:
    """Capture and IPM figures of scenario ``s`` at ``times``."""
    from grainsim.evaluation import gnss_hint
    from ipm_eval.metrics.errors import heightmap_errors
    from ipm_eval.perception.ipm_output import IPMOutput
    from ipm_eval.perception.stereo_ipm import StereoIPM, StreamState
    from ipm_eval.perception.tracking_ipm import TrackingStereoIPM
    from scenes.world import Timeline
    from sensors.capture import StereoCapturer, frame_rng

    timeline = Timeline(s)
    capturer = StereoCapturer(s.camera("ipm"))
    ipm = StereoIPM()
    capture_ms, ipm_ms, maes, coverages, statuses, air = [], [], [], [], [], []
    lost = []
    for k, t in enumerate(times):
        world = timeline.world_at(t)
        start = time.perf_counter()
        cap = capturer.capture(world, frame_rng(s.seed, k))
        if k > 0:  # the first capture builds the scene's meshes; the others update them
            capture_ms.append(1000.0 * (time.perf_counter() - start))
        stream = StreamState(world.boot_world_m, world.exit_velocity_cart_mps, world.auger_on)
        start = time.perf_counter()
        res = ipm.analyse(
            cap.left, cap.right, cap.rig, world.T_world_cart, world.cart, t, stream=stream
        )
        ipm_ms.append(1000.0 * (time.perf_counter() - start))
        tracked = TrackingStereoIPM().analyse(
            cap.left, cap.right, cap.rig, gnss_hint(s, world, k), world.cart, t, stream=stream
        )
        lost.append(tracked.result.reason == "cart_lost")
        truth = IPMOutput.from_heightmap(world.grain, world.cart, "active", t).heights_m
        statuses.append(res.output.status)
        if res.output.status == "active":
            err = heightmap_errors(res.output.heights_m, truth)
            maes.append(err.mae_m)
            coverages.append(err.coverage)
        air.append(air_density(world, cap.rig.left.T_world_cam[:3, 3]))
    active = [m for m in maes if math.isfinite(m)]
    return {
        "capture_ms": float(np.mean(capture_ms)) if capture_ms else math.nan,
        "ipm_ms": float(np.mean(ipm_ms)),
        "mae_m": float(np.mean(active)) if active else None,
        "coverage": float(np.mean(coverages)) if coverages else 0.0,
        "not_ready_rate": sum(st != "active" for st in statuses) / len(statuses),
        "cart_lost_rate": sum(lost) / len(lost),
        "frames": len(times),
        "air_at_camera_per_m3": float(np.mean([a[0] for a in air])),
        "air_over_cart_per_m3": float(np.mean([a[1] for a in air])),
    }


def still_vehicles(s: Any) -> Any:
    """``s`` with the vehicles standing (ground speed 0): the renderer's procedural textures
    are anchored in the world, so with the vehicles driving, sub-frames would also smear
    texture sliding over the moving surfaces; standing, only the blur is left."""
    return dataclasses.replace(s, ground_speed_mps=0.0)


def strong_shake(s: Any) -> Any:
    """``s`` with the auger's modes :data:`STRONG_SHAKE` times stronger and a fixed
    exposure of :data:`STRONG_EXPOSURE_S`: a blur of several pixels."""
    modes = tuple(
        dataclasses.replace(m, amplitude_deg=min(3.0, STRONG_SHAKE * m.amplitude_deg))
        for m in s.vibration.modes
    )
    cams = []
    for c in s.cameras:
        if c.name == "ipm":
            exposure = dataclasses.replace(
                c.imaging.exposure, mode="fixed", exposure_s=STRONG_EXPOSURE_S
            )
            c = dataclasses.replace(c, imaging=dataclasses.replace(c.imaging, exposure=exposure))
        cams.append(c)
    return dataclasses.replace(
        s, vibration=dataclasses.replace(s.vibration, modes=modes), cameras=tuple(cams)
    )


def blur_error(s: Any, times: tuple[float, ...], subframes: int) -> dict[str, Any]:
    """The cheap blur against the exact one on the frames of ``s`` (same random streams)."""
    from scenes.world import Timeline
    from sensors.capture import StereoCapturer, frame_rng

    exact_s, cheap_s = _with_blur(s, "subframes", subframes), _with_blur(s, "velocity", 2)
    still_s = _with_blur(s, "off", 2)
    timeline = Timeline(s)
    out: dict[str, list[float]] = {"exact_ms": [], "cheap_ms": [], "still_ms": []}
    diffs, motion = [], []
    capturers = {
        name: StereoCapturer(sc.camera("ipm"))
        for name, sc in (("exact", exact_s), ("cheap", cheap_s), ("still", still_s))
    }
    for k, t in enumerate(times):
        world = timeline.world_at(t)
        images = {}
        for name, capturer in capturers.items():
            start = time.perf_counter()
            images[name] = capturer.capture(world, frame_rng(s.seed, k)).left.astype(np.float64)
            if k > 0:
                out[f"{name}_ms"].append(1000.0 * (time.perf_counter() - start))
        diffs.append(float(np.mean(np.abs(images["cheap"] - images["exact"]))))
        motion.append(float(np.mean(np.abs(images["still"] - images["exact"]))))
    return {
        "subframes": subframes,
        "cheap_vs_exact_mean_abs_dn": float(np.mean(diffs)),
        "still_vs_exact_mean_abs_dn": float(np.mean(motion)),
        **{k: float(np.mean(v)) if v else math.nan for k, v in out.items()},
    }


def dust_sweep(s: Any, times: tuple[float, ...], max_steps: int, reporter: Any) -> list[dict]:
    """The rising-dust variant ``s`` with its emission swept (module docstring)."""
    base = s.rising_dust.emission_per_m3
    steps = [0.0] + [base / SWEEP_FACTOR**2 * SWEEP_FACTOR**i for i in range(max_steps - 1)]
    rows: list[dict[str, Any]] = []
    failed_at = None
    for i, emission in enumerate(steps):
        variant = dataclasses.replace(
            s, rising_dust=dataclasses.replace(s.rising_dust, emission_per_m3=emission)
        )
        reporter.progress(f"dust sweep: emission {emission:g} per m³ ...")
        row = {"emission_per_m3": emission, **measure(variant, times)}
        mae = row["mae_m"]
        row["failed"] = row["not_ready_rate"] >= FAIL_NOT_READY or (
            mae is not None and mae > FAIL_MAE_M
        )
        rows.append(row)
        if row["failed"] and failed_at is None:
            failed_at = i
        if failed_at is not None and i > failed_at:
            break
    return rows


def run(quick: bool, reporter: Any) -> dict[str, Any]:
    from scenes.scenario import load_scenario

    field = _sized(load_scenario(PRESET), quick)
    times = QUICK_FRAME_TIMES_S if quick else FRAME_TIMES_S
    table = {}
    for name, s in variants(field).items():
        reporter.progress(f"variant {name} ...")
        table[name] = measure(s, times)
    reporter.progress("motion blur, exact against cheap ...")
    n_sub = QUICK_EXACT_SUBFRAMES if quick else EXACT_SUBFRAMES
    shaken = still_vehicles(variants(field)["vibration"])
    blur = {
        "preset": blur_error(shaken, times, n_sub),
        "strong": blur_error(strong_shake(shaken), times, n_sub),
    }
    sweep = dust_sweep(
        variants(field)["rising_dust"],
        times,
        QUICK_MAX_SWEEP_STEPS if quick else MAX_SWEEP_STEPS,
        reporter,
    )
    cam = field.camera("ipm")
    return {
        "preset": PRESET,
        "resolution": f"{cam.width_px}x{cam.height_px}",
        "frame_times_s": list(times),
        "variants": table,
        "blur": blur,
        "dust_sweep": sweep,
    }


def plot(sweep: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    density = [max(r["air_over_cart_per_m3"], 1e-3) for r in sweep]
    mae = [np.nan if r["mae_m"] is None else 100.0 * r["mae_m"] for r in sweep]
    not_ready = [100.0 * r["not_ready_rate"] for r in sweep]
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
    ax.semilogx(density, mae, "o-", color="tab:blue", label="MAE (active frames)")
    ax.set_xlabel("airborne dust over the cart, particles/m³ (mean over frames)")
    ax.set_ylabel("MAE, cm", color="tab:blue")
    ax2 = ax.twinx()
    ax2.semilogx(density, not_ready, "s--", color="tab:red", label="not_ready")
    ax2.set_ylabel("not_ready, % of frames", color="tab:red")
    ax2.set_ylim(-5, 105)
    ax.set_title(f"Reference IPM in rising dust ({PRESET})")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def _cm(value: float | None) -> str:
    return "-" if value is None else f"{100.0 * value:.2f}"


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    quick = bool(args.quick)
    figures = run(quick, reporter)
    plot_dir = args.plot_dir
    if plot_dir is None:
        plot_dir = args.results.parent if args.results is not None else DEFAULT_PLOT_DIR
    plot_path = plot_dir / PLOT_NAME
    plot(figures["dust_sweep"], plot_path)
    figures["plot"] = str(plot_path)
    rows = []
    for name in VARIANTS:
        r = figures["variants"][name]
        rows.append(
            [
                name,
                f"{r['capture_ms']:.0f}",
                f"{r['ipm_ms']:.0f}",
                _cm(r["mae_m"]),
                f"{r['coverage']:.2f}",
                f"{100 * r['not_ready_rate']:.0f} %",
                f"{100 * r['cart_lost_rate']:.0f} %",
            ]
        )
    table = reporter.table(
        (
            "variant",
            "render + image ms/pair",
            "IPM ms",
            "MAE cm",
            "coverage",
            "not_ready",
            "cart_lost, tracking IPM",
        ),
        rows,
    )
    sweep_rows = [
        [
            f"{r['emission_per_m3']:g}",
            f"{r['air_over_cart_per_m3']:.1f}",
            f"{r['air_at_camera_per_m3']:.1f}",
            _cm(r["mae_m"]),
            f"{r['coverage']:.2f}",
            f"{100 * r['not_ready_rate']:.0f} %",
            f"{100 * r['cart_lost_rate']:.0f} %",
            "yes" if r["failed"] else "no",
        ]
        for r in figures["dust_sweep"]
    ]
    sweep = reporter.table(
        (
            "emission /m³ grain",
            "air over cart /m³",
            "air at camera /m³",
            "MAE cm",
            "coverage",
            "not_ready",
            "cart_lost, tracking IPM",
            "failed",
        ),
        sweep_rows,
    )
    blur_lines = []
    for case, b in figures["blur"].items():
        what = (
            "the preset's vibration and exposure"
            if case == "preset"
            else f"vibration x{STRONG_SHAKE:g}, fixed {1000 * STRONG_EXPOSURE_S:g} ms exposure"
        )
        blur_lines.append(
            f"motion blur, vibration only, vehicles standing ({what}): velocity (cheap) "
            f"{b['cheap_ms']:.0f} ms per pair, subframes ({b['subframes']} renders, exact) "
            f"{b['exact_ms']:.0f} ms, no blur {b['still_ms']:.0f} ms; cheap against exact "
            f"{b['cheap_vs_exact_mean_abs_dn']:.2f} DN mean absolute difference of the left "
            f"8-bit image, no blur against exact {b['still_vs_exact_mean_abs_dn']:.2f} DN"
        )
    blur = "\n\n".join(blur_lines)
    reporter.line(table)
    reporter.line()
    reporter.line(blur)
    reporter.line()
    reporter.line(sweep)
    note = (
        f"Frames: `{PRESET}` at {figures['resolution']}, t = "
        f"{', '.join(f'{t:g}' for t in figures['frame_times_s'])} s of each variant's own "
        "timeline, seed 0. ms: mean over the frames after the first (one capture each; the "
        "first builds the scene's meshes, the others update them). MAE over the seen cells "
        "of the active frames and coverage against the true 5 cm rim-relative heightmap; "
        "not_ready: share of frames (IPM handed the true pose); cart_lost: share of the same "
        "frames the IPM that finds the cart itself (a fresh tracker per frame, from the GNSS "
        "hint of `grainsim evaluate-frames`) loses it. Dust "
        f"sweep: emission x{SWEEP_FACTOR:g} a step until not_ready >= {FAIL_NOT_READY:g} or "
        f"MAE > {100 * FAIL_MAE_M:g} cm, one step past; density is the plume's (particles/m³) "
        f"at the camera and over the cart's opening up to 2 m above the rim. Plot: "
        f"`{plot_path.name}`."
    )
    reporter.write_results(args, "realism", note, table, blur, sweep)
    reporter.figures(figures)
    return 0
