"""``python -m benchmark ipm``: the reference stereo IPM's speed/accuracy trade.

A fixed frame set, rendered once per resolution (640×360, 960×540, 1280×720, same field
of view) with the default scenario's IPM stereo rig and formed with its imaging chain
(seed 0): the half-full cart (level 0.9 m, auger off; the recipe of
``tests/ipm_eval/test_stereo_ipm.py``) and the default unload at t = 120 s. For every
resolution, SGBM mode (SGBM, SGBM_3WAY, HH4), numDisparities (32, 64, 128 at 1280 px wide,
scaled with the width to the nearest multiple of 16) and block size (3, 5, 7):

* ms per frame of the whole extractor (:meth:`StereoIPM.process`, RGB pair in, message
  out); of the raw ``StereoSGBM.compute`` alone on the grey pair cut to the window the
  extractor runs SGBM on (:meth:`StereoIPM.window`: the same pixels, like for like); and
  of the raw compute on the whole grey pair. Each is the best of a few runs (the three
  alternating), averaged over the frames;
* MAE over the seen cells and coverage (:func:`heightmap_errors` against the true
  rim-relative 5 cm heightmap), averaged over the frames.

The Pareto front is over (ms, MAE), both minimised, among the settings whose mean coverage
is at least :data:`MIN_COVERAGE` (the IPM issue's coverage target: a setting that sees too
little is not a candidate however fast it is). The default is ``SGBMConfig()`` at
1280×720; ``overhead_vs_raw_sgbm_window`` is its extractor ms over the raw compute on its
window (target <= :data:`TARGET_OVERHEAD`: what the extractor adds to the matching it
cannot avoid), ``overhead_vs_raw_sgbm`` over the raw compute on the whole pair (no target:
below 1 it is what matching only the window saves). A plot ``ipm_pareto.png`` goes next to
the results file, or into ``--plot-dir`` (default ``out/benchmark``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from benchmark.__main__ import Reporter

RESOLUTIONS = ((640, 360), (960, 540), (1280, 720))
QUICK_RESOLUTIONS = ((640, 360),)
MODES = ("SGBM", "SGBM_3WAY", "HH4")
QUICK_MODES = ("SGBM_3WAY",)
#: numDisparities at :data:`REFERENCE_WIDTH_PX`; scaled with the image width (the same
#: depth range at every resolution).
NUM_DISPARITIES = (32, 64, 128)
BLOCK_SIZES = (3, 5, 7)
#: The quick run's settings besides the default: (numDisparities at the reference width,
#: block size).
QUICK_SETTINGS = ((64, 3),)
REFERENCE_WIDTH_PX = 1280
DEFAULT_RESOLUTION = (1280, 720)
#: Timed runs per (setting, frame) of the extractor and of the raw compute, alternating;
#: the figure is the best. One warm-up run of each before.
REPEATS = 5
QUICK_REPEATS = 1
#: Least mean coverage of a setting to be a Pareto candidate (the IPM issue's target).
MIN_COVERAGE = 0.6
#: Target: the extractor's total time over the raw ``StereoSGBM.compute`` time on the same
#: window of the pair (like for like).
TARGET_OVERHEAD = 1.25
#: Unload times of the frame set, s: a pile on the bare floor, and the cart heaped above
#: its rim near the camera (the nearest grain, so the largest disparities).
UNLOAD_TIMES_S = (120.0, 300.0)
HALF_FULL_SCENARIO = (
    "extends: default\nduration_s: 10.0\nunload: {start_s: 100.0}\n"
    "initial_fill: {kind: level, level_m: 0.9}\n"
)
#: The hint the tracking IPM starts from: the true cart pose moved by (x m, y m, yaw °) in
#: its own frame (the issue's 1 m and 10°).
TRACKING_HINT_OFFSET = (1.0, 0.0, 10.0)
#: The tracker's cost target: the tracking IPM at most this times the truth-fed one.
TARGET_TRACKING_OVERHEAD = 1.10
PLOT_NAME = "ipm_pareto.png"
DEFAULT_PLOT_DIR = Path("out/benchmark")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--plot-dir",
        type=Path,
        metavar="DIR",
        default=None,
        help=f"where {PLOT_NAME} goes (default: next to --results, else {DEFAULT_PLOT_DIR})",
    )


def scaled_disparities(nominal: int, width_px: int) -> int:
    """numDisparities ``nominal`` (at 1280 px wide) at ``width_px``: the nearest positive
    multiple of 16 to ``nominal · width / 1280``."""
    return max(16, 16 * round(nominal * width_px / REFERENCE_WIDTH_PX / 16))


@dataclasses.dataclass
class Frame:
    """One frame of the set at one resolution."""

    name: str
    world: Any
    rig: Any
    left: np.ndarray
    right: np.ndarray
    left_grey: np.ndarray
    right_grey: np.ndarray
    truth: np.ndarray


def _worlds(quick: bool) -> list[tuple[str, Any, Any]]:
    """(name, world, IPM camera spec) of each frame of the set."""
    import scenes

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "half_full.yaml"
        path.write_text(HALF_FULL_SCENARIO, encoding="utf-8")
        half = scenes.load_scenario(path)
        out = [("half_full", half.world_at(0.0), half.camera("ipm"))]
    if not quick:
        default = scenes.load_scenario("default")
        for t_s in UNLOAD_TIMES_S:
            out.append((f"unload_{t_s:.0f}s", default.world_at(t_s), default.camera("ipm")))
    return out


def _frames(worlds: list[tuple[str, Any, Any]], size: tuple[int, int]) -> list[Frame]:
    """Render and form each frame of the set at ``size`` (seed 0 per frame)."""
    import cv2

    from ipm_eval.perception.ipm_output import IPMOutput
    from render import Rasterizer, build_scene
    from sensors.imaging import form_image
    from sensors.stereo import StereoCamera

    raster = Rasterizer()
    frames = []
    for name, world, spec in worlds:
        sized = dataclasses.replace(spec, width_px=size[0], height_px=size[1])
        rig = StereoCamera.from_spec(sized, world)
        scene = build_scene(world, [rig.left, rig.right])
        rng = np.random.default_rng(0)
        left, right = (
            form_image(
                raster.render(world, cam, ("rgb",), scene=scene)["rgb"], sized.imaging, rng
            ).image
            for cam in (rig.left, rig.right)
        )
        truth = IPMOutput.from_heightmap(world.grain, world.cart, "active", 0.0).heights_m
        frames.append(
            Frame(
                name,
                world,
                rig,
                left,
                right,
                cv2.cvtColor(left, cv2.COLOR_RGB2GRAY),
                cv2.cvtColor(right, cv2.COLOR_RGB2GRAY),
                truth,
            )
        )
    return frames


def best_ms(calls: Sequence[Callable[[], Any]], repeats: int) -> list[float]:
    """Best ms of each of ``calls`` over ``repeats`` runs, after one warm-up run of each;
    the runs alternate, so a change in the machine's load hits all of them alike."""
    for call in calls:
        call()
    best = [math.inf] * len(calls)
    for _ in range(repeats):
        for k, call in enumerate(calls):
            start = time.perf_counter()
            call()
            best[k] = min(best[k], time.perf_counter() - start)
    return [1000.0 * b for b in best]


def _measure(frames: list[Frame], config: Any, repeats: int) -> dict[str, Any]:
    """Mean over the frames of: best extractor ms, best raw compute ms on the extractor's
    SGBM window and on the whole pair, the window's share of the image, MAE, coverage."""
    from ipm_eval.metrics.errors import heightmap_errors
    from ipm_eval.perception.stereo_ipm import StereoIPM

    ipm = StereoIPM(config)
    # One matcher per input size, as the extractor keeps its own: plain SGBM keeps a work
    # buffer between calls and reallocates it whenever the size changes.
    window_matcher, whole_matcher = config.new_matcher(), config.new_matcher()
    ms, raw_window, raw, share, mae, cov = [], [], [], [], [], []
    for f in frames:
        window = ipm.window(f.rig, f.world.T_world_cart, f.world.cart)
        if window is None:
            raise RuntimeError(
                f"frame {f.name!r}: the cart opening is out of view, so the extractor runs "
                "no SGBM to compare with; every frame of the set must see the cart"
            )
        left_window = np.ascontiguousarray(f.left_grey[window])
        right_window = np.ascontiguousarray(f.right_grey[window])

        def extract(f: Frame = f) -> Any:
            return ipm.process(f.left, f.right, f.rig, f.world.T_world_cart, f.world.cart, 0.0)

        def compute_window(left: np.ndarray = left_window, right: np.ndarray = right_window) -> Any:
            return window_matcher.compute(left, right)

        def compute(f: Frame = f) -> Any:
            return whole_matcher.compute(f.left_grey, f.right_grey)

        t_extract, t_window, t_raw = best_ms((extract, compute_window, compute), repeats)
        ms.append(t_extract)
        raw_window.append(t_window)
        raw.append(t_raw)
        share.append(left_window.size / f.left_grey.size)
        err = heightmap_errors(extract().heights_m, f.truth)
        mae.append(err.mae_m)
        cov.append(err.coverage)
    maes = [m for m in mae if math.isfinite(m)]
    return {
        "ms": float(np.mean(ms)),
        "ms_raw_sgbm_window": float(np.mean(raw_window)),
        "overhead_vs_raw_sgbm_window": float(np.mean(ms) / np.mean(raw_window)),
        "window_share": float(np.mean(share)),
        "window_share_per_frame": share,
        "ms_raw_sgbm": float(np.mean(raw)),
        "overhead_vs_raw_sgbm": float(np.mean(ms) / np.mean(raw)),
        # NaN (no cell seen on some frame) is reported as None: not a candidate.
        "mae_m": float(np.mean(maes)) if len(maes) == len(mae) else None,
        "coverage": float(np.mean(cov)),
        "mae_m_per_frame": [m if math.isfinite(m) else None for m in mae],
        "coverage_per_frame": cov,
    }


def tracking(frames: list[Frame], repeats: int) -> list[dict[str, Any]]:
    """The IPM that finds the cart itself (:class:`TrackingStereoIPM`) against the one
    handed the true pose, per frame at one resolution: ms of each (best of ``repeats``,
    tracking after it acquired from a hint :data:`TRACKING_HINT_OFFSET` off), the pose it
    believes against the truth, and its heights against the truth-fed IPM's."""
    from ipm_eval.perception.stereo_ipm import StereoIPM
    from ipm_eval.perception.tracking_ipm import TrackingStereoIPM

    dx, dy, yaw_deg = TRACKING_HINT_OFFSET
    a = math.radians(yaw_deg)
    offset = np.eye(4)
    offset[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    offset[:2, 3] = (dx, dy)
    rows = []
    for f in frames:
        cart, truth_pose = f.world.cart, f.world.T_world_cart
        hint = truth_pose @ offset
        truth_fed = StereoIPM()
        tracker = TrackingStereoIPM()
        clock = iter(range(1, 10**6))

        def fed(f: Frame = f, ipm: StereoIPM = truth_fed) -> Any:
            return ipm.process(f.left, f.right, f.rig, f.world.T_world_cart, f.world.cart, 0.0)

        def tracked(
            f: Frame = f,
            ipm: TrackingStereoIPM = tracker,
            hint: np.ndarray = hint,
            clock: Any = clock,
        ) -> Any:
            return ipm.analyse(f.left, f.right, f.rig, hint, f.world.cart, 0.2 * next(clock))

        first = tracker.analyse(f.left, f.right, f.rig, hint, cart, 0.0)
        ms_fed, ms_tracked = best_ms([fed, tracked], repeats)
        last = tracked()
        row: dict[str, Any] = {
            "frame": f.name,
            "ms_truth_fed": ms_fed,
            "ms_tracking": ms_tracked,
            "acquired": first.T_world_cart is not None,
            "state": last.track.state if last.track is not None else "out_of_view",
            "reason": last.result.reason,
        }
        if last.T_world_cart is not None:
            D = np.linalg.inv(truth_pose) @ last.T_world_cart
            reference = fed()
            out = last.result.output
            both = out.mask & reference.mask
            row |= {
                "pose_error_m": float(np.linalg.norm(D[:3, 3])),
                "yaw_error_deg": abs(math.degrees(math.atan2(D[1, 0], D[0, 0]))),
                "mae_vs_truth_fed_m": float(
                    np.abs(out.heights_m[both] - reference.heights_m[both]).mean()
                )
                if both.any()
                else None,
            }
        rows.append(row)
    return rows


def pareto_front(rows: list[dict[str, Any]], min_coverage: float) -> list[dict[str, Any]]:
    """The rows not dominated in (ms, mae_m) among those with coverage >= ``min_coverage``
    and a finite MAE; sorted by ms. A row is dominated when another is no worse in both
    and better in one."""
    cand = [r for r in rows if r["mae_m"] is not None and r["coverage"] >= min_coverage]
    front = []
    for r in cand:
        dominated = any(
            o["ms"] <= r["ms"]
            and o["mae_m"] <= r["mae_m"]
            and (o["ms"] < r["ms"] or o["mae_m"] < r["mae_m"])
            for o in cand
        )
        if not dominated:
            front.append(r)
    return sorted(front, key=lambda r: r["ms"])


def _key(row: dict[str, Any]) -> tuple:
    return (row["resolution"], row["mode"], row["num_disparities"], row["block_size"])


def run(quick: bool, reporter: Reporter) -> dict[str, Any]:
    import cv2

    from ipm_eval.perception.disparity import SGBMConfig

    worlds = _worlds(quick)
    repeats = QUICK_REPEATS if quick else REPEATS
    sizes = QUICK_RESOLUTIONS if quick else RESOLUTIONS
    modes = QUICK_MODES if quick else MODES
    base = SGBMConfig()
    settings = (
        list(dict.fromkeys([(base.num_disparities, base.block_size), *QUICK_SETTINGS]))
        if quick
        else [(nd, bs) for nd in NUM_DISPARITIES for bs in BLOCK_SIZES]
    )
    default_size = sizes[-1] if quick else DEFAULT_RESOLUTION
    default_key = (
        f"{default_size[0]}x{default_size[1]}",
        base.mode,
        scaled_disparities(base.num_disparities, default_size[0]),
        base.block_size,
    )
    rows: list[dict[str, Any]] = []
    for size in sizes:
        start = time.perf_counter()
        frames = _frames(worlds, size)
        reporter.progress(
            f"{size[0]}x{size[1]}: rendered {len(frames)} frames in "
            f"{time.perf_counter() - start:.1f} s"
        )
        for mode in modes:
            for nominal, bs in settings:
                nd = scaled_disparities(nominal, size[0])
                config = dataclasses.replace(base, mode=mode, num_disparities=nd, block_size=bs)
                row: dict[str, Any] = {
                    "resolution": f"{size[0]}x{size[1]}",
                    "mode": mode,
                    "num_disparities": nd,
                    "block_size": bs,
                    **_measure(frames, config, repeats),
                }
                rows.append(row)
                mae = "-" if row["mae_m"] is None else f"{100 * row['mae_m']:.2f} cm"
                reporter.progress(
                    f"  {mode} nd={nd} bs={bs}: {row['ms']:.1f} ms (raw on the window "
                    f"{row['ms_raw_sgbm_window']:.1f}, whole {row['ms_raw_sgbm']:.1f}), "
                    f"MAE {mae}, coverage {row['coverage']:.2f}"
                )
    track_rows = tracking(
        frames if sizes[-1] == default_size else _frames(worlds, default_size), repeats
    )
    front = pareto_front(rows, MIN_COVERAGE)
    front_keys = {_key(r) for r in front}
    for r in rows:
        r["on_pareto"] = _key(r) in front_keys
    default = dict(next(r for r in rows if _key(r) == default_key))
    return {
        "default": default,
        "overhead_vs_raw_sgbm_window": default["overhead_vs_raw_sgbm_window"],
        "target_overhead_vs_raw_sgbm_window": TARGET_OVERHEAD,
        "overhead_vs_raw_sgbm": default["overhead_vs_raw_sgbm"],
        "default_on_pareto": default["on_pareto"],
        "min_coverage": MIN_COVERAGE,
        "pareto": [
            {k: r[k] for k in ("resolution", "mode", "num_disparities", "block_size")}
            | {"ms": r["ms"], "mae_m": r["mae_m"], "coverage": r["coverage"]}
            for r in front
        ],
        "frames": [name for name, _, _ in worlds],
        "repeats": repeats,
        "opencv": cv2.__version__,
        "opencv_threads": cv2.getNumThreads(),
        "settings": rows,
        "tracking": track_rows,
        "tracking_resolution": f"{default_size[0]}x{default_size[1]}",
        "tracking_overhead": statistics.median(
            r["ms_tracking"] / r["ms_truth_fed"] for r in track_rows
        ),
        "target_tracking_overhead": TARGET_TRACKING_OVERHEAD,
    }


def plot(figures: dict[str, Any], path: Path) -> None:
    """ms against MAE of every setting, the Pareto front and the default, to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    markers = {"SGBM": "o", "SGBM_3WAY": "s", "HH4": "^"}
    rows = [r for r in figures["settings"] if r["mae_m"] is not None]
    resolutions = sorted({r["resolution"] for r in rows}, key=lambda s: int(s.split("x")[0]))
    shades = plt.cm.viridis(np.linspace(0, 0.85, len(resolutions)))
    colours = dict(zip(resolutions, shades, strict=True))
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for r in rows:
        hollow = r["coverage"] < figures["min_coverage"]
        c = colours[r["resolution"]]
        ax.scatter(
            r["ms"],
            100 * r["mae_m"],
            marker=markers.get(r["mode"], "x"),
            facecolors="none" if hollow else c,
            edgecolors=c,
            s=36,
        )
    front = figures["pareto"]
    ax.plot([r["ms"] for r in front], [100 * r["mae_m"] for r in front], "r-", lw=1, label="Pareto")
    d = figures["default"]
    if d["mae_m"] is not None:
        ax.scatter(d["ms"], 100 * d["mae_m"], marker="*", s=250, c="red", label="default")
    for res in resolutions:
        ax.scatter([], [], c=[colours[res]], marker="o", label=res)
    for mode, m in markers.items():
        ax.scatter([], [], c="grey", marker=m, label=mode)
    ax.set_xscale("log")
    ax.set_xlabel("extractor ms per frame (best of runs, mean over frames)")
    ax.set_ylabel("MAE over seen cells, cm")
    ax.set_title(f"stereo IPM: hollow = coverage < {figures['min_coverage']:g}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt_row(r: dict[str, Any]) -> list[str]:
    mae = "-" if r["mae_m"] is None else f"{100 * r['mae_m']:.2f}"
    return [
        r["resolution"],
        r["mode"],
        str(r["num_disparities"]),
        str(r["block_size"]),
        f"{r['ms']:.1f}",
        f"{r['ms_raw_sgbm_window']:.1f}",
        f"{r['overhead_vs_raw_sgbm_window']:.2f}",
        f"{r['ms_raw_sgbm']:.1f}",
        f"{r['overhead_vs_raw_sgbm']:.2f}",
        f"{100 * r['window_share']:.0f}",
        mae,
        f"{r['coverage']:.2f}",
        "yes" if r.get("on_pareto") else "",
    ]


HEADERS = (
    "resolution",
    "mode",
    "nd",
    "bs",
    "extractor ms",
    "raw SGBM window ms",
    "ratio window",
    "raw SGBM whole ms",
    "ratio whole",
    "window %",
    "MAE cm",
    "coverage",
    "Pareto",
)


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    quick = bool(args.quick)
    figures = run(quick, reporter)
    plot_dir = args.plot_dir
    if plot_dir is None:
        plot_dir = args.results.parent if args.results is not None else DEFAULT_PLOT_DIR
    plot_path = plot_dir / PLOT_NAME
    plot(figures, plot_path)
    reporter.progress(f"wrote {plot_path}")
    figures["plot"] = str(plot_path)

    table = reporter.table(HEADERS, [_fmt_row(r) for r in figures["settings"]])
    on_front = sorted((r for r in figures["settings"] if r["on_pareto"]), key=lambda r: r["ms"])
    front = reporter.table(HEADERS, [_fmt_row(r) for r in on_front])
    d = figures["default"]
    d_mae = "-" if d["mae_m"] is None else f"{100 * d['mae_m']:.2f} cm"
    summary = (
        f"default (SGBMConfig() at {d['resolution']}: {d['mode']}, nd {d['num_disparities']}, "
        f"bs {d['block_size']}): {d['ms']:.1f} ms, MAE {d_mae}, coverage {d['coverage']:.2f}; "
        f"on the Pareto front: {'yes' if d['on_pareto'] else 'no'}\n"
        "overhead, like for like (extractor / raw StereoSGBM.compute on the window the "
        f"extractor matches, {100 * d['window_share']:.0f} % of the frame): "
        f"{figures['overhead_vs_raw_sgbm_window']:.2f} (target <= {TARGET_OVERHEAD:g}: "
        f"{'met' if figures['overhead_vs_raw_sgbm_window'] <= TARGET_OVERHEAD else 'NOT met'})\n"
        "against raw StereoSGBM.compute on the whole frame: "
        f"{figures['overhead_vs_raw_sgbm']:.2f} (no target; below 1 is what matching only "
        "the window saves)"
    )
    reporter.line(table)
    reporter.line()
    reporter.line(f"Pareto front over (ms, MAE), coverage >= {MIN_COVERAGE:g}:")
    reporter.line(front)
    reporter.line()
    reporter.line(summary)
    note = (
        f"Frames: {', '.join(figures['frames'])} (default scenario's IPM stereo rig, "
        f"130°, 0.20 m, images formed with seed 0); OpenCV {figures['opencv']}, "
        f"{figures['opencv_threads']} threads. ms: best of {figures['repeats']} runs, "
        "mean over the frames; extractor = `StereoIPM.process` (RGB pair in); raw SGBM "
        "window = `StereoSGBM.compute` alone on the grey pair cut to the window the "
        "extractor runs SGBM on (`StereoIPM.window`: the cart opening's bounding box grown "
        "by the padding and the search range), ratio window = extractor / that, the "
        f"like-for-like figure the target (<= {TARGET_OVERHEAD:g}) applies to; raw SGBM "
        "whole = the compute on the whole grey pair, ratio whole = extractor / that; "
        "window % = the window's share of the frame. nd scaled with the width (32/64/128 "
        "at 1280 px). MAE over seen cells and coverage against the true 5 cm heightmap, "
        f"mean over the frames. Pareto over (ms, MAE) among coverage >= {MIN_COVERAGE:g}."
        f" Plot: `{plot_path.name}`."
    )
    tracking_table = reporter.table(
        (
            f"frame at {figures['tracking_resolution']}",
            "truth-fed ms",
            "tracking ms",
            "state",
            "pose error cm",
            "yaw error °",
            "heights vs truth-fed cm",
        ),
        [
            [
                r["frame"],
                f"{r['ms_truth_fed']:.0f}",
                f"{r['ms_tracking']:.0f}",
                r["state"] if r["state"] == "track" else f"{r['state']} ({r['reason']})",
                "-" if "pose_error_m" not in r else f"{100 * r['pose_error_m']:.2f}",
                "-" if "yaw_error_deg" not in r else f"{r['yaw_error_deg']:.3f}",
                "-"
                if r.get("mae_vs_truth_fed_m") is None
                else f"{100 * r['mae_vs_truth_fed_m']:.2f}",
            ]
            for r in figures["tracking"]
        ],
    )
    overhead = figures["tracking_overhead"]
    tracking_note = (
        "The IPM that finds the cart itself (`TrackingStereoIPM`: SGBM over the rim region, "
        "the rim tracker, heights from the pose it believes) against the IPM handed the true "
        f"pose, on the same frames: acquired from a hint {TRACKING_HINT_OFFSET[0]:g} m and "
        f"{TRACKING_HINT_OFFSET[2]:g}° off, then timed while tracking (best of "
        f"{figures['repeats']} runs). Median cost ratio {overhead:.2f} (target <= "
        f"{TARGET_TRACKING_OVERHEAD:g}: "
        f"{'met' if overhead <= TARGET_TRACKING_OVERHEAD else 'NOT met'})."
    )
    reporter.line()
    reporter.line(tracking_note)
    reporter.line(tracking_table)
    reporter.write_results(
        args,
        "ipm",
        note,
        table,
        f"Pareto front:\n\n{front}",
        summary,
        tracking_note,
        tracking_table,
    )
    reporter.figures(figures)
    return 0
