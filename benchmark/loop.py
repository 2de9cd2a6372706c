"""``python -m benchmark loop``: real-time factor of the closed loop.

Scenario A (half-full Brandt 1020XR, back to front, day) with ``stereo+fusion`` at
1280 × 720 — every tick renders the IPM stereo pair, forms both images with the shot
noise the scenario's camera asks for (``hybrid`` in ``scenario_a``: exact Poisson in the
dark, Gaussian elsewhere; read from the scenario and reported), runs the reference IPM,
fusion, the model-only predictor, the controller and the plant — and with
``ground_truth`` (nothing rendered). Each run's wall time is split by stage
(``metrics.stage_wall_s``). The stereo run is made twice and the ground-truth one five
times; the best run is the figure, reported with the median of the runs and every run.
Peer: the seed's fusion alone ran at about 15× real time in MATLAB (Table 6.2); the
ground-truth loop runs fusion's predictor, the controller and the plant. Targets:
``rtf_stereo_fusion_720p`` >= 1.0 on 2 cores, ``rtf_ground_truth`` >= 200.

The field world: :data:`FIELD_PRESET` (``field_dust``: scenario A on rough ground, the
cart swinging on its hitch, the auger shaking, the cheap motion blur, heavy rising dust)
runs beside it in the same process, interleaved with the clean runs — stereo+fusion as
often as the clean stereo run, ground truth as often as the clean ground truth. With its
knobs off it is scenario A itself (checked before the runs), so the ratios are what
realism costs: the field stereo run's wall time over the clean one's (target <=
:data:`TARGET_FIELD_WALL_RATIO`) and the field ground-truth loop's speed over the clean one's
(target >= :data:`TARGET_FIELD_GT_SPEED_RATIO`: it renders nothing, so the field's poses
and plume must cost next to nothing).

Peers, each the same run (the same result, :func:`ipm_eval.loop.closed_loop.run_loop`) over the
first :data:`PEER_DURATION_S` s, in the same process, :data:`PEER_ROUNDS` interleaved
rounds, the best (and the median) of each: the default, every pixel formed
(``full_frames``), every tick sensed after the last one's control (``sense_ahead`` off),
and both — what the IPM's window and sensing ahead each buy.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from benchmark.__main__ import Reporter

SCENARIO = "scenario_a"
#: Simulated seconds of the stereo run (quick: a short piece).
STEREO_DURATION_S = 120.0
QUICK_STEREO_DURATION_S = 4.0
#: Runs of each; the figure is the best run (the machine is shared: its speed changes by
#: a fifth from one minute to the next), every run is reported.
GROUND_TRUTH_REPEATS = 5
STEREO_REPEATS = 2
#: Simulated seconds of each peer run (quick: the quick stereo run's), and rounds of all
#: peers (interleaved, so the machine's drift falls on all alike; the best run counts).
PEER_DURATION_S = 20.0
PEER_ROUNDS = 3
#: The peers: name → (full_frames, sense_ahead) of run_loop.
PEERS: dict[str, tuple[bool, bool]] = {
    "default": (False, True),
    "full_frames": (True, True),
    "sensed_after_control": (False, False),
    "full_frames_sensed_after_control": (True, False),
}
TARGET_RTF_STEREO = 1.0
TARGET_RTF_GROUND_TRUTH = 200.0
#: The field world's preset: ``scenario_a`` with every realism knob on (terrain,
#: articulation, vibration, the cheap motion blur, heavy rising dust); with them off it is
#: ``scenario_a`` itself, the clean run above.
FIELD_PRESET = "field_dust"
#: Targets: the field run's wall time at most this times the clean run's (stereo+fusion),
#: and the field ground-truth loop at least this times the clean one's speed.
TARGET_FIELD_WALL_RATIO = 1.2
TARGET_FIELD_GT_SPEED_RATIO = 0.9
#: The loop fed the true cart pose, timed beside the tracking one (``stereo+fusion``) in
#: the same run, and the peer whose window and sense-ahead variants are compared (the IPM
#: handed the pose is the one that reads a window).
GIVEN_POSE_PEER = "stereo_given_pose+fusion"


def run(quick: bool) -> dict[str, Any]:
    from ipm_eval.loop.closed_loop import run_loop
    from scenes import load_scenario

    s = load_scenario(SCENARIO)
    cam = s.camera(s.perception.camera)
    assert (cam.width_px, cam.height_px) == (1280, 720)
    shot_noise = cam.imaging.noise.shot_noise if cam.imaging.noise.enabled else "off"
    field = load_scenario(FIELD_PRESET)
    _check_field_is_scenario_a_with_knobs(field, s)
    for warm in (s, field):  # the compiled code, before any timed run
        run_loop(dataclasses.replace(warm, duration_s=1.0), "ground_truth")
    gt, field_gt = [], []
    for _ in range(1 if quick else GROUND_TRUTH_REPEATS):  # interleaved: the same drift
        gt.append(run_loop(s, "ground_truth").metrics)
        field_gt.append(run_loop(field, "ground_truth").metrics)
    best_gt = max(gt, key=lambda m: m["realtime_factor"])
    best_field_gt = max(field_gt, key=lambda m: m["realtime_factor"])
    duration = QUICK_STEREO_DURATION_S if quick else STEREO_DURATION_S
    runs, field_runs, given_runs = [], [], []
    for _ in range(1 if quick else STEREO_REPEATS):
        runs.append(run_loop(dataclasses.replace(s, duration_s=duration), "stereo+fusion").metrics)
        given_runs.append(
            run_loop(dataclasses.replace(s, duration_s=duration), GIVEN_POSE_PEER).metrics
        )
        field_runs.append(
            run_loop(dataclasses.replace(field, duration_s=duration), "stereo+fusion").metrics
        )
    stereo = max(runs, key=lambda m: m["realtime_factor"])
    given = max(given_runs, key=lambda m: m["realtime_factor"])
    # the field's camera-only loop, once: what fusion saves when the IPM loses the cart
    field_camera = run_loop(dataclasses.replace(field, duration_s=duration), "stereo").metrics
    field_stereo = max(field_runs, key=lambda m: m["realtime_factor"])
    ticks = round(duration * s.perception.rate_hz) + 1
    per_tick_ms = {k: 1000.0 * v / ticks for k, v in stereo["stage_wall_s"].items()}
    peer_s = dataclasses.replace(
        s, duration_s=QUICK_STEREO_DURATION_S if quick else PEER_DURATION_S
    )
    peer_runs: dict[str, list[float]] = {name: [] for name in PEERS}
    for _ in range(1 if quick else PEER_ROUNDS):
        for name, (full, ahead) in PEERS.items():
            run = run_loop(peer_s, GIVEN_POSE_PEER, full_frames=full, sense_ahead=ahead)
            peer_runs[name].append(run.metrics["realtime_factor"])
    stereo_runs = [m["realtime_factor"] for m in runs]
    gt_runs = [m["realtime_factor"] for m in gt]
    return {
        "scenario": SCENARIO,
        "field_preset": FIELD_PRESET,
        "rtf_field_stereo_fusion_720p": field_stereo["realtime_factor"],
        "rtf_field_stereo_fusion_720p_runs": [m["realtime_factor"] for m in field_runs],
        "rtf_field_ground_truth": best_field_gt["realtime_factor"],
        "rtf_field_ground_truth_runs": [m["realtime_factor"] for m in field_gt],
        "field_wall_ratio": field_stereo["wall_s"] / stereo["wall_s"],
        "field_gt_speed_ratio": best_field_gt["realtime_factor"] / best_gt["realtime_factor"],
        "field_stereo_ms_per_tick": {
            k: 1000.0 * v / ticks for k, v in field_stereo["stage_wall_s"].items()
        },
        "field_mae_m": field_stereo["mae_m"],
        "field_auto_stops": field_stereo["auto_stops"],
        "field_tracking": field_stereo["tracking"],
        "field_camera_only_mae_m": field_camera["mae_m"],
        "field_camera_only_auto_stops": field_camera["auto_stops"],
        "field_camera_only_tracking": field_camera["tracking"],
        "tracking": stereo["tracking"],
        "mae_m": stereo["mae_m"],
        "auto_stops": stereo["auto_stops"],
        "rtf_given_pose": given["realtime_factor"],
        "rtf_given_pose_runs": [m["realtime_factor"] for m in given_runs],
        "given_pose_mae_m": given["mae_m"],
        "given_pose_auto_stops": given["auto_stops"],
        "tracking_wall_ratio": stereo["wall_s"] / given["wall_s"],
        "target_field_wall_ratio": TARGET_FIELD_WALL_RATIO,
        "target_field_gt_speed_ratio": TARGET_FIELD_GT_SPEED_RATIO,
        "shot_noise": shot_noise,
        "rtf_stereo_fusion_720p": stereo["realtime_factor"],
        "rtf_ground_truth": best_gt["realtime_factor"],
        "rtf_stereo_fusion_720p_median": statistics.median(stereo_runs),
        "rtf_ground_truth_median": statistics.median(gt_runs),
        "rtf_stereo_fusion_720p_runs": stereo_runs,
        "rtf_ground_truth_runs": gt_runs,
        "stereo_duration_s": duration,
        "stereo_wall_s": stereo["wall_s"],
        "stereo_ms_per_tick": per_tick_ms,
        "stereo_ticks_sensed_ahead": stereo["ticks_sensed_ahead"],
        "stereo_ticks": ticks,
        "peer_duration_s": peer_s.duration_s,
        "rtf_peers": {name: max(v) for name, v in peer_runs.items()},
        "rtf_peers_median": {name: statistics.median(v) for name, v in peer_runs.items()},
        "rtf_peers_runs": peer_runs,
        "ground_truth_wall_s": best_gt["wall_s"],
        "target_rtf_stereo_fusion_720p": TARGET_RTF_STEREO,
        "target_rtf_ground_truth": TARGET_RTF_GROUND_TRUTH,
        "seed_fusion_rtf_matlab": 15.0,
    }


def _mae(mae_m: dict[str, Any], stops: int) -> str:
    """``camera X cm / fusion Y cm, N auto-stops`` of a run's metrics."""

    def cm(key: str) -> str:
        value = mae_m.get(key, {}).get("mean") if isinstance(mae_m.get(key), dict) else None
        return "n/a" if value is None else f"{100.0 * value:.1f} cm"

    return f"camera {cm('camera')} / fusion {cm('fusion')}, {stops} auto-stops"


def _max_cm(mae_m: dict[str, Any], key: str) -> str:
    """The run's largest Eq. 6.11 MAE of ``key``, cm, or n/a."""
    stats = mae_m.get(key)
    return "n/a" if not isinstance(stats, dict) else f"{100.0 * stats['max']:.1f} cm"


def _tracked(tracking: dict[str, Any] | None) -> str:
    """``X % / Y % / N`` of a run's tracking figures, or n/a."""
    if tracking is None:
        return "n/a"
    return (
        f"{100 * tracking['tracking_share']:.0f} % / {100 * tracking['cart_lost_rate']:.0f} % "
        f"/ {tracking['lost_episodes']}"
    )


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    figures = run(args.quick)
    ms = figures["stereo_ms_per_tick"]
    shot = figures["shot_noise"]
    lines = [
        f"{SCENARIO}, stereo+fusion at 1280x720, {shot} shot noise: real-time factor "
        f"{figures['rtf_stereo_fusion_720p']:.2f} (target >= {TARGET_RTF_STEREO:g}) over "
        f"{figures['stereo_duration_s']:g} s simulated in {figures['stereo_wall_s']:.1f} s "
        f"(best of runs at {_factors(figures['rtf_stereo_fusion_720p_runs'])}; median "
        f"{figures['rtf_stereo_fusion_720p_median']:.2f})",
        "  per tick: " + ", ".join(f"{k} {v:.0f} ms" for k, v in ms.items()),
        f"{SCENARIO}, ground_truth: real-time factor {figures['rtf_ground_truth']:.0f}, "
        f"median {figures['rtf_ground_truth_median']:.0f} "
        f"(target >= {TARGET_RTF_GROUND_TRUTH:g}; the seed's fusion alone: about 15 in MATLAB)",
        f"{FIELD_PRESET} (the same scenario with every realism knob on), stereo+fusion: "
        f"real-time factor {figures['rtf_field_stereo_fusion_720p']:.2f}; wall time "
        f"{figures['field_wall_ratio']:.2f}x the clean run's (target <= "
        f"{TARGET_FIELD_WALL_RATIO:g}: "
        f"{_met(figures['field_wall_ratio'] <= TARGET_FIELD_WALL_RATIO)})",
        f"{FIELD_PRESET}, ground_truth: real-time factor "
        f"{figures['rtf_field_ground_truth']:.0f}, {figures['field_gt_speed_ratio']:.2f}x the "
        f"clean run's speed (target >= {TARGET_FIELD_GT_SPEED_RATIO:g}: "
        f"{_met(figures['field_gt_speed_ratio'] >= TARGET_FIELD_GT_SPEED_RATIO)})",
    ]
    for line in lines:
        reporter.line(line)
    rows = [
        [
            f"stereo+fusion, 1280x720, {shot} shot noise",
            f"{figures['rtf_stereo_fusion_720p']:.2f}",
            f"{figures['rtf_stereo_fusion_720p_median']:.2f}",
            str(len(figures["rtf_stereo_fusion_720p_runs"])),
            f"{TARGET_RTF_STEREO:g}",
        ],
        [
            f"{GIVEN_POSE_PEER} (handed the true cart pose), 1280x720",
            f"{figures['rtf_given_pose']:.2f}",
            f"{statistics.median(figures['rtf_given_pose_runs']):.2f}",
            str(len(figures["rtf_given_pose_runs"])),
            f"tracking's wall: {figures['tracking_wall_ratio']:.2f}x",
        ],
        [
            "ground_truth",
            f"{figures['rtf_ground_truth']:.0f}",
            f"{figures['rtf_ground_truth_median']:.0f}",
            str(len(figures["rtf_ground_truth_runs"])),
            f"{TARGET_RTF_GROUND_TRUTH:g}",
        ],
        [
            f"{FIELD_PRESET}: stereo+fusion, 1280x720, velocity blur",
            f"{figures['rtf_field_stereo_fusion_720p']:.2f}",
            f"{statistics.median(figures['rtf_field_stereo_fusion_720p_runs']):.2f}",
            str(len(figures["rtf_field_stereo_fusion_720p_runs"])),
            f"wall <= {TARGET_FIELD_WALL_RATIO:g}x clean: {figures['field_wall_ratio']:.2f}x",
        ],
        [
            f"{FIELD_PRESET}: ground_truth",
            f"{figures['rtf_field_ground_truth']:.0f}",
            f"{statistics.median(figures['rtf_field_ground_truth_runs']):.0f}",
            str(len(figures["rtf_field_ground_truth_runs"])),
            f">= {TARGET_FIELD_GT_SPEED_RATIO:g}x clean: {figures['field_gt_speed_ratio']:.2f}x",
        ],
    ]
    table = reporter.table(
        ["perception", "real-time factor, best run", "median of runs", "runs", "target"], rows
    )
    peers, medians = figures["rtf_peers"], figures["rtf_peers_median"]
    peer_rows = [
        [
            name.replace("_", " "),
            f"{rtf:.2f}",
            f"{medians[name]:.2f}",
            f"{peers['default'] / rtf:.2f}",
        ]
        for name, rtf in peers.items()
    ]
    peer_header = f"{GIVEN_POSE_PEER} ({shot}) over the first {figures['peer_duration_s']:g} s"
    peer_table = reporter.table(
        [peer_header, "real-time factor, best run", "median of runs", "default's speed-up (best)"],
        peer_rows,
    )
    reporter.line(
        "peers over the first {:g} s: ".format(figures["peer_duration_s"])
        + ", ".join(f"{name} {rtf:.2f}" for name, rtf in peers.items())
    )
    note = (
        "Per stereo+fusion tick (ms): "
        + ", ".join(f"{k} {v:.0f}" for k, v in ms.items())
        + " (the best run; a tick is sensed while the one before is perceived, so the "
        f"stages overlap). Stereo: {figures['stereo_duration_s']:g} s simulated, "
        f"runs at {_factors(figures['rtf_stereo_fusion_720p_runs'])}; ground truth: "
        f"the full {SCENARIO}, runs at {_factors(figures['rtf_ground_truth_runs'])}. "
        f"{figures['stereo_ticks_sensed_ahead']} of {figures['stereo_ticks'] - 1} ticks were "
        "sensed while the tick before was perceived and controlled (the others again after "
        "the control changed). The figure is the best run (the machine is shared), the "
        f"median next to it; images formed with `{shot}` shot noise (the scenario's camera). "
        "stereo+fusion finds the cart itself (the tracking IPM); "
        f"{GIVEN_POSE_PEER} is the same loop handed the true cart pose, run in turn with it. "
        "Eq. 6.11 MAE (camera / fusion, mean) and auto-stops of the best runs: tracking "
        + _mae(figures["mae_m"], figures["auto_stops"])
        + "; handed the pose "
        + _mae(figures["given_pose_mae_m"], figures["given_pose_auto_stops"])
        + f"; {FIELD_PRESET} tracking "
        + _mae(figures["field_mae_m"], figures["field_auto_stops"])
        + ", camera only (`stereo`, one run) "
        + _mae(figures["field_camera_only_mae_m"], figures["field_camera_only_auto_stops"])
        + ". Largest Eq. 6.11 MAE over the run, camera only against fusion, "
        f"{FIELD_PRESET}: {_max_cm(figures['field_camera_only_mae_m'], 'camera')} against "
        f"{_max_cm(figures['field_mae_m'], 'fusion')} (the seed's field test: about 0.1 m "
        "between them). Cart tracked (share of frames, cart_lost share, lost episodes): "
        + "; ".join(
            f"{what} {_tracked(figures[key])}"
            for what, key in (
                (SCENARIO, "tracking"),
                (f"{FIELD_PRESET} with fusion", "field_tracking"),
                (f"{FIELD_PRESET} camera only", "field_camera_only_tracking"),
            )
        )
        + "."
    )
    reporter.write_results(args, "loop", table, note, peer_table)
    reporter.figures(figures)
    return 0


def _check_field_is_scenario_a_with_knobs(field: Any, clean: Any) -> None:
    """The field preset is the clean scenario plus the realism knobs and nothing else."""
    from benchmark.realism import variants

    off = variants(field)["clean"]
    keep = ("name", "description", "source")
    a = dataclasses.replace(off, **{k: getattr(clean, k) for k in keep})
    if a != clean:
        raise RuntimeError(
            f"{FIELD_PRESET} with its realism knobs off differs from {SCENARIO}: the field "
            "run would not be comparable with the clean one"
        )


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def _factors(values: list[float]) -> str:
    return " / ".join(f"{v:.2f}" for v in values)
