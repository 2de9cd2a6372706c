"""The reference IPM and the LiDAR benchmark pipeline scored frame by frame against the
ground truth, across a scenario's fill states and conditions (the library of ``grainsim
evaluate-frames``, :mod:`grainsim.evaluate_job`).

A *fill state* is the scenario's world at one time of its unload (grain fill model state
and vehicle poses). A *condition* puts a light and weather on it (:data:`CONDITIONS`): the
lighting preset, whether the auger pours, airborne dust, dust on the lens, raindrops.
Every (fill state, condition) pair is one stereo frame; the LiDAR pipeline, which does
not depend on the light, runs once per fill state.

Which reference IPM runs (:data:`IPM_MODES`, ``--ipm``):

``tracked`` (the default)
    The IPM as it works in the field (:class:`ipm_eval.perception.tracking_ipm.TrackingStereoIPM`):
    it finds the cart's rim in its own images, starting from the cart pose the GNSS pair
    gives (:func:`ipm_eval.loop.sensing.gnss_cart_hint`, after
    :func:`~ipm_eval.loop.sensing.gnss_boot_x` polled a fresh
    :class:`scenes.gnss.GnssPair` at the frame's time; the pair's noise is drawn from
    ``frame_rng(seed, GNSS_RNG_OFFSET + frame)``, :func:`gnss_hint`). Frames are
    independent fill states, so every frame gets a fresh tracker and acquires from its
    hint. A frame whose rim is not found is ``not_ready`` with reason ``cart_lost``.
``given_pose``
    The IPM handed the cart's true pose (:class:`ipm_eval.perception.stereo_ipm.StereoIPM`):
    privileged, no field IPM knows it; it measures the heights alone.

Per frame the stereo IPM is scored on the IPM grid (:func:`ipm_eval.heightmap_errors`,
the Eq. 6.11 window around the impact cell) and on the grain pixels against the true
disparity (KITTI D1, Middlebury bad-2). A frame is *confidently wrong* when the IPM says
``active`` and its MAE is over 15 cm (:func:`ipm_eval.metrics.confidently_wrong`, the
verdict ``grainsim score`` gives too: an MAE of exactly three 5 cm steps is not over).
With ``tracked``, the tracker's state after the frame (``track_state``: ``acquire``,
``track`` or ``lost``; empty when it was not asked, the rim being out of view) and the
error of its cart-in-camera pose against the true one
(:func:`ipm_eval.metrics.tracking.rim_pose_error`: ``rim_translation_error_m``,
``rim_yaw_error_deg``, NaN without a pose) are in the frame's row; with ``given_pose``
they are empty. A ``cart_lost`` frame is ``not_ready`` and counts as every ``not_ready``
frame does.

Outputs: ``frames.csv`` (one row per stereo frame), ``lidar.csv`` (one row per fill
state), ``figures/frame_NNNN_<condition>.png`` (truth, estimate and error maps),
``summary.json`` (:func:`summarise`), and ``timing.json`` (the IPM's wall time per frame:
the only file that differs between two runs of the same command).

Bad arguments raise :class:`grainsim.errors.InputError` naming the parameter (or
:class:`scenes.ScenarioError` for a camera the scenario lacks) before anything is
rendered.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grainsim.errors import InputError
from ipm_eval.metrics.records import csv_cell, json_ready
from ipm_eval.metrics.tracking import CART_LOST_REASON
from scenes import Scenario
from scenes.constants import BUSHEL_M3
from scenes.world import (
    IMAGE_SIZE_RULE,
    CameraSpec,
    LidarMountSpec,
    Timeline,
    WorldState,
    image_size_allowed,
)

if TYPE_CHECKING:
    from ipm_eval.perception.ipm_output import IPMOutput
    from ipm_eval.perception.rim_tracker import TrackResult

#: Eq. 6.11 window half-sizes around the impact cell, cells (chosen: ±3 along the cart,
#: ±3 across, about 0.8 m × 0.6 m on the IPM grid of a Parker 1348).
DEFAULT_P, DEFAULT_Q = 3, 3
#: Fill states sampled by default, spread over the unload.
DEFAULT_STATES = 4
#: Airborne dust of the dusty conditions, particles per m³ (chosen: dense enough that the
#: stream's landing point is veiled, as in seed Fig. 5.8).
DUSTY_AIR_PER_M3 = 3000.0
#: Dust particles on each lens in the dusty conditions (chosen).
DUSTY_LENS_PARTICLES = 3000
#: Raindrops on each lens in the rain condition (chosen).
RAIN_DROPS = 20
#: The reference IPMs ``evaluate-frames`` can run (module docstring), the default first.
IPM_MODES = ("tracked", "given_pose")
DEFAULT_IPM = IPM_MODES[0]
#: Offset of the GNSS noise streams in ``frame_rng(seed, k)``: frame k's pair draws from
#: ``GNSS_RNG_OFFSET + k`` (chosen: apart from the captures' k < 6,000, at most 1,000
#: states of 6 conditions, and the LiDAR's 10,000 + state).
GNSS_RNG_OFFSET = 20_000


@dataclass(frozen=True)
class Condition:
    """Light and weather put on a fill state."""

    name: str
    lighting: str
    auger_on: bool
    air_dust_per_m3: float = 0.0
    lens_dust: int = 0
    raindrops: int = 0


#: The conditions, by name (the summary's keys).
CONDITIONS: dict[str, Condition] = {
    c.name: c
    for c in (
        Condition("day_auger_off", "day", False),
        Condition("day_auger_on", "day", True),
        Condition("dust_auger_on", "day", True, DUSTY_AIR_PER_M3, DUSTY_LENS_PARTICLES),
        Condition("dusk_dust", "dusk_dust", True, DUSTY_AIR_PER_M3, DUSTY_LENS_PARTICLES),
        Condition("overcast_rain", "overcast_rain", True, raindrops=RAIN_DROPS),
        Condition("night", "night", True),
    )
}


@dataclass(frozen=True)
class EvaluationPlan:
    """What one run evaluates (validated before anything is rendered)."""

    scenario: Scenario
    camera: CameraSpec
    lidar: LidarMountSpec | None
    times_s: tuple[float, ...]
    conditions: tuple[Condition, ...]
    p: int = DEFAULT_P
    q: int = DEFAULT_Q
    ipm: str = DEFAULT_IPM


def fill_state_times(scenario: Scenario, n: int) -> tuple[float, ...]:
    """``n`` times spread evenly over the scenario's unload (the middles of ``n`` equal
    slices of [start, stop] clipped to the duration), s."""
    start = max(0.0, scenario.unload.start_s)
    stop = min(scenario.duration_s, scenario.unload.stop_s)
    if stop <= start:
        start, stop = 0.0, scenario.duration_s
    return tuple(round(start + (k + 0.5) * (stop - start) / n, 3) for k in range(n))


def check_states(states: int) -> int:
    """``states``: an integer in [1, 1000]."""
    if isinstance(states, bool) or not (isinstance(states, int) and 1 <= states <= 1000):
        raise InputError("states", f" {states!r}: must be an integer in [1, 1000]")
    return states


def check_conditions(
    conditions: Sequence[str] | None, default: Sequence[str]
) -> tuple[Condition, ...]:
    """``conditions``: known names of :data:`CONDITIONS`, each once (``default`` when
    None)."""
    names = list(default) if conditions is None else list(conditions)
    unknown = [c for c in names if c not in CONDITIONS]
    if unknown or not names or len(set(names)) != len(names):
        raise InputError(
            "conditions",
            f" {','.join(names)!r}: unknown or repeated condition(s) {unknown}; "
            f"allowed: {', '.join(CONDITIONS)}",
        )
    return tuple(CONDITIONS[c] for c in names)


def check_ipm(ipm: str) -> str:
    """``ipm``: one of :data:`IPM_MODES`."""
    if ipm not in IPM_MODES:
        raise InputError("ipm", f" {ipm!r}: unknown reference IPM; allowed: {', '.join(IPM_MODES)}")
    return ipm


def stereo_camera(
    scenario: Scenario, camera: str | None, resolution: tuple[int, int] | None
) -> CameraSpec:
    """``camera`` (default: the scenario's first stereo camera) at ``resolution``
    (width, height) px (default: the camera's)."""
    if camera is None:
        stereo = [c for c in scenario.cameras if c.baseline_m > 0.0]
        if not stereo:
            raise InputError("", "the scenario has no stereo camera (a camera with baseline_m > 0)")
        spec = stereo[0]
    else:
        spec = scenario.camera(camera)
        if spec.baseline_m <= 0.0:
            raise InputError("camera", f" {camera!r}: not a stereo camera (baseline_m is 0)")
    if resolution is not None:
        w, h = resolution
        if not image_size_allowed(w, h):
            raise InputError("resolution", f" {w}x{h}: {IMAGE_SIZE_RULE}")
        spec = dataclasses.replace(spec, width_px=w, height_px=h)
    return spec


def make_plan(
    scenario: Scenario,
    *,
    states: int = DEFAULT_STATES,
    conditions: Sequence[str] | None = None,
    camera: str | None = None,
    lidar: str | None = None,
    resolution: tuple[int, int] | None = None,
    p: int = DEFAULT_P,
    q: int = DEFAULT_Q,
    ipm: str = DEFAULT_IPM,
) -> EvaluationPlan:
    """Check the arguments against the scenario; raise :class:`InputError` naming the bad
    one. ``ipm``: the reference IPM, one of :data:`IPM_MODES` (module docstring)."""
    check_states(states)
    check_ipm(ipm)
    chosen = check_conditions(conditions, list(CONDITIONS))
    for name, v in (("p", p), ("q", q)):
        if not (isinstance(v, int) and 0 <= v <= 32):
            raise InputError(name, f" {v!r}: must be an integer in [0, 32] cells")
    spec = stereo_camera(scenario, camera, resolution)
    mount = None
    if lidar is not None or scenario.lidars:
        by_name = {m.name: m for m in scenario.lidars}
        if lidar is not None and lidar not in by_name:
            allowed = ", ".join(by_name) or "none in this scenario"
            raise InputError("lidar", f" {lidar!r}: unknown LiDAR (allowed: {allowed})")
        mount = by_name[lidar] if lidar is not None else scenario.lidars[0]
    return EvaluationPlan(
        scenario,
        spec,
        mount,
        fill_state_times(scenario, states),
        chosen,
        p,
        q,
        ipm,
    )


def condition_world(world: WorldState, condition: Condition, flow_m3s: float) -> WorldState:
    """``world`` under ``condition``: its lighting preset, airborne dust, and the auger on
    at ``flow_m3s`` (m³/s) or off."""
    from scenes.scenario import section_preset

    return dataclasses.replace(
        world,
        lighting=section_preset("lighting", condition.lighting),
        dust=dataclasses.replace(world.dust, density_per_m3=condition.air_dust_per_m3),
        flow_m3s=flow_m3s if condition.auger_on else 0.0,
    )


def condition_camera(spec: CameraSpec, condition: Condition) -> CameraSpec:
    """``spec`` with the condition's lens dust and raindrops."""
    imaging = spec.imaging
    imaging = dataclasses.replace(
        imaging,
        dust=dataclasses.replace(imaging.dust, count=condition.lens_dust),
        rain=dataclasses.replace(imaging.rain, count=condition.raindrops),
    )
    return dataclasses.replace(spec, imaging=imaging)


@dataclass
class FrameRecord:
    """One evaluated stereo frame (the CSV's columns) and its arrays for the figures."""

    row: dict[str, Any]
    truth_m: np.ndarray
    estimate_m: np.ndarray
    ipm_ms: float


def ipm_figures(
    out: IPMOutput,
    truth_m: np.ndarray,
    truth_cell: tuple[int, int] | None,
    p: int,
    q: int,
) -> dict[str, Any]:
    """The IPM grid's columns of one frame in ``frames.csv``, and its verdict.

    out: the IPM message. truth_m: (32, 18) float32 true heights above the near rim, m,
    NaN = no truth. truth_cell: the true impact cell, or None (the Eq. 6.11 window is then
    around the IPM's own impact cell, and NaN when it has none). p, q: the Eq. 6.11
    half-window along and across the cart, cells. Returns ``mae_m`` ... ``share_over_15cm``
    (:func:`ipm_eval.heightmap_errors`), ``neighbourhood_mae_m``, ``impact_cell`` and
    ``true_impact_cell`` (as text, "" for none) and ``confidently_wrong``.
    """
    from ipm_eval.metrics.errors import confidently_wrong, heightmap_errors, neighbourhood_mae

    err = heightmap_errors(out.heights_m, truth_m)
    window = truth_cell or out.impact_cell
    nb = (
        neighbourhood_mae(out.heights_m, truth_m, window, p, q).mae_m
        if window is not None
        else math.nan
    )
    return {
        "mae_m": err.mae_m,
        "bias_m": err.bias_m,
        "rmse_m": err.rmse_m,
        "nmad_m": err.nmad_m,
        "coverage": err.coverage,
        "share_over_15cm": err.share_over_15cm,
        "neighbourhood_mae_m": nb,
        "impact_cell": "" if out.impact_cell is None else f"{out.impact_cell}",
        "true_impact_cell": "" if truth_cell is None else f"{truth_cell}",
        "confidently_wrong": confidently_wrong(out.status, err.mae_m),
    }


def gnss_hint(scenario: Scenario, world: WorldState, index: int) -> np.ndarray:
    """(4, 4) float64 the cart pose the GNSS pair gives for stereo frame ``index`` of
    ``world`` (world frame, m): a fresh :class:`scenes.gnss.GnssPair` drawing from
    ``frame_rng(scenario.seed, GNSS_RNG_OFFSET + index)``, polled once at the world's time
    (:func:`ipm_eval.loop.sensing.gnss_boot_x`), then
    :func:`ipm_eval.loop.sensing.gnss_cart_hint`."""
    from ipm_eval.loop.sensing import gnss_boot_x, gnss_cart_hint
    from scenes.gnss import GnssPair
    from sensors.capture import frame_rng

    gnss = GnssPair(frame_rng(scenario.seed, GNSS_RNG_OFFSET + index))
    gnss_boot_x(gnss, world.t_s, world, scenario)
    return gnss_cart_hint(gnss, world.t_s, world, scenario)


def track_figures(track: TrackResult | None, T_cam_cart_true: np.ndarray) -> dict[str, Any]:
    """The tracker's columns of one frame in ``frames.csv``.

    track: the tracker's step of the frame (``TrackedResult.track``), None when it was not
    asked (rim out of view, or the ``given_pose`` IPM). T_cam_cart_true: (4, 4) true cart
    pose in the left camera's frame, m (inv(rig.left.T_world_cam) @ T_world_cart).
    Returns ``track_state`` (the state after the step, "" without one) and
    ``rim_translation_error_m``, ``rim_yaw_error_deg`` of the tracked pose
    (:func:`ipm_eval.metrics.tracking.rim_pose_error`), NaN without a pose.
    """
    from ipm_eval.metrics.tracking import rim_pose_error

    moved = yaw = math.nan
    if track is not None and track.T_cam_cart is not None:
        moved, yaw = rim_pose_error(T_cam_cart_true, track.T_cam_cart)
    return {
        "track_state": "" if track is None else track.state,
        "rim_translation_error_m": moved,
        "rim_yaw_error_deg": yaw,
    }


def evaluate(plan: EvaluationPlan) -> Iterator[FrameRecord | dict[str, Any]]:
    """Run the plan: yields one :class:`FrameRecord` per stereo frame and, once per fill
    state with a LiDAR, a dict of the LiDAR pipeline's figures (key ``"lidar"``)."""
    from ipm_eval.metrics.errors import bad_n, d1_all, heightmap_errors
    from ipm_eval.perception.ipm_output import IPMOutput
    from ipm_eval.perception.lidar_benchmark import benchmark_heightmap
    from ipm_eval.perception.stereo_ipm import StereoIPM, StreamState
    from ipm_eval.perception.tracking_ipm import TrackingStereoIPM
    from render.geometry import Label
    from sensors.capture import StereoCapturer, frame_rng

    s = plan.scenario
    base = Path(s.source).parent if s.source else None
    timeline = Timeline(s)
    ipm = StereoIPM()
    capturers = {
        c.name: StereoCapturer(condition_camera(plan.camera, c), base_dir=base)
        for c in plan.conditions
    }
    nominal_flow = s.unload.flow_bu_s * BUSHEL_M3  # the auger's flow while it pours
    index = 0
    for k, t_s in enumerate(plan.times_s):
        world = timeline.world_at(t_s)
        truth = IPMOutput.from_heightmap(world.grain, world.cart, "active", t_s).heights_m
        truth_cell = IPMOutput.from_heightmap(
            world.grain, world.cart, "active", t_s, world.impact_xy_m
        ).impact_cell
        if plan.lidar is not None:
            hm, measured = benchmark_heightmap(world, plan.lidar, rng=frame_rng(s.seed, 10_000 + k))
            est = IPMOutput.from_heightmap(hm, world.cart, "active", t_s).heights_m
            err = heightmap_errors(est, truth)
            yield {
                "lidar": {
                    "t_s": t_s,
                    "mae_m": err.mae_m,
                    "coverage": err.coverage,
                    "measured_coverage": measured,
                    "share_over_15cm": err.share_over_15cm,
                }
            }
        for condition in plan.conditions:
            flow = world.flow_m3s if world.flow_m3s > 0.0 else nominal_flow
            cw = condition_world(world, condition, flow)
            capture = capturers[condition.name].capture(
                cw, frame_rng(s.seed, index), truth=("disparity", "labels")
            )
            stream = StreamState(cw.boot_world_m, cw.exit_velocity_cart_mps, cw.auger_on)
            track: TrackResult | None = None
            if plan.ipm == "tracked":
                hint = gnss_hint(s, cw, index)
                start = time.perf_counter()
                tracked = TrackingStereoIPM(ipm).analyse(
                    capture.left, capture.right, capture.rig, hint, cw.cart, t_s, stream=stream
                )
                ms = 1000.0 * (time.perf_counter() - start)
                res, track = tracked.result, tracked.track
            else:
                start = time.perf_counter()
                res = ipm.analyse(
                    capture.left,
                    capture.right,
                    capture.rig,
                    cw.T_world_cart,
                    cw.cart,
                    t_s,
                    stream=stream,
                )
                ms = 1000.0 * (time.perf_counter() - start)
            T_cam_cart_true = np.linalg.inv(capture.rig.left.T_world_cam) @ cw.T_world_cart
            pose = track_figures(track, T_cam_cart_true)
            out = res.output
            figures = ipm_figures(out, truth, truth_cell, plan.p, plan.q)
            row: dict[str, Any] = {
                "frame": index,
                "t_s": t_s,
                "condition": condition.name,
                "lighting": condition.lighting,
                "auger_on": cw.auger_on,
                "status": out.status,
                "reason": res.reason,
                "valid_share": round(res.valid_share, 6),
                **pose,
                **{k: v for k, v in figures.items() if k != "confidently_wrong"},
                "d1": math.nan,
                "bad2": math.nan,
                "confidently_wrong": figures["confidently_wrong"],
            }
            if res.disparity_px is not None and capture.disparity_px is not None:
                assert capture.labels_left is not None
                grain = (capture.labels_left == Label.GRAIN) & np.isfinite(capture.disparity_px)
                row["d1"] = d1_all(res.disparity_px, capture.disparity_px, grain).d1
                row["bad2"] = bad_n(res.disparity_px, capture.disparity_px, grain, 2.0).bad
            yield FrameRecord(row, truth, out.heights_m, ms)
            index += 1


def _mean(values: Sequence[float]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else None


def summarise(
    rows: Sequence[dict[str, Any]],
    lidar: Sequence[dict[str, Any]],
    ipm_mode: str = DEFAULT_IPM,
) -> dict[str, Any]:
    """``summary.json``: the reference IPM run (``ipm_mode``, :data:`IPM_MODES`); per
    condition the mean MAE and coverage over its ``active`` frames, its ``not_ready``
    rate, its ``cart_lost`` rate (frames with reason ``cart_lost`` over its frames, 0 for
    ``given_pose``) and the mean rim pose errors over its frames with a tracked pose; the
    confidently-wrong rate over all frames, and the LiDAR pipeline's mean MAE and
    coverage. Means over no frame are null."""
    ipm: dict[str, Any] = {}
    for name in dict.fromkeys(r["condition"] for r in rows):
        mine = [r for r in rows if r["condition"] == name]
        active = [r for r in mine if r["status"] == "active"]
        ipm[name] = {
            "cart_lost_rate": sum(r["reason"] == CART_LOST_REASON for r in mine) / len(mine),
            "rim_translation_error_m": _mean([r["rim_translation_error_m"] for r in mine]),
            "rim_yaw_error_deg": _mean([r["rim_yaw_error_deg"] for r in mine]),
            "frames": len(mine),
            "active_frames": len(active),
            "not_ready_rate": 1.0 - len(active) / len(mine),
            "mae_m": _mean([r["mae_m"] for r in active]),
            "coverage": _mean([r["coverage"] for r in active]),
            "neighbourhood_mae_m": _mean([r["neighbourhood_mae_m"] for r in active]),
            "share_over_15cm": _mean([r["share_over_15cm"] for r in active]),
            "d1": _mean([r["d1"] for r in active]),
            "bad2": _mean([r["bad2"] for r in active]),
        }
    ipm["confidently_wrong_rate"] = (
        sum(r["confidently_wrong"] for r in rows) / len(rows) if rows else None
    )
    ipm["frames"] = len(rows)
    summary: dict[str, Any] = {"ipm": ipm, "ipm_mode": ipm_mode}
    summary["lidar_benchmark"] = {
        "fill_states": len(lidar),
        "mae_m": _mean([x["mae_m"] for x in lidar]),
        "coverage": _mean([x["coverage"] for x in lidar]),
        "measured_coverage": _mean([x["measured_coverage"] for x in lidar]),
    }
    return summary


def _error_figure(path: Path, record: FrameRecord) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = record.row
    err = record.estimate_m - record.truth_m
    fig, axes = plt.subplots(1, 3, figsize=(10.5, 5.2), constrained_layout=True)
    lo = float(np.nanmin(record.truth_m)) if np.isfinite(record.truth_m).any() else -1.0
    for ax, data, title, kw in (
        (axes[0], record.truth_m, "truth, m from rim", {"vmin": lo, "vmax": 0.5}),
        (axes[1], record.estimate_m, "IPM, m from rim", {"vmin": lo, "vmax": 0.5}),
        (axes[2], err, "error, m", {"vmin": -0.2, "vmax": 0.2, "cmap": "RdBu_r"}),
    ):
        im = ax.imshow(data, origin="lower", aspect="auto", **kw)
        ax.set_title(title)
        ax.set_xlabel("cell across (y)")
        ax.set_ylabel("cell along (x)")
        fig.colorbar(im, ax=ax, shrink=0.8)
    mae = "n/a" if not math.isfinite(r["mae_m"]) else f"{100 * r['mae_m']:.1f} cm"
    fig.suptitle(
        f"frame {r['frame']}: t = {r['t_s']:g} s, {r['condition']}, {r['status']} "
        f"({r['reason']}), MAE {mae}, coverage {r['coverage']:.0%}"
    )
    fig.savefig(path, dpi=80, metadata={"Software": None})
    plt.close(fig)


def _write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """One CSV row per dict (the first dict's keys are the columns)."""
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: csv_cell(v, 6) for k, v in row.items()})
    return path


def run_evaluation(
    plan: EvaluationPlan, out: Path, *, quiet: bool = True
) -> tuple[dict[str, Any], list[Path]]:
    """Evaluate ``plan`` and write ``frames.csv``, ``lidar.csv``, ``summary.json`` and one
    error-map figure per frame under ``figures/`` into ``out``. Returns (summary, paths)."""
    from grainsim.progress import Progress

    records: list[FrameRecord] = []
    lidar: list[dict[str, Any]] = []
    total = len(plan.times_s) * len(plan.conditions)
    with Progress(total, label="frames", enabled=not quiet) as progress:
        for item in evaluate(plan):
            if isinstance(item, FrameRecord):
                records.append(item)
                progress.advance()
            else:
                lidar.append(item["lidar"])
    rows = [r.row for r in records]
    summary = summarise(rows, lidar, plan.ipm)
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    written = []
    written.append(_write_csv(out / "frames.csv", rows))
    if lidar:
        written.append(_write_csv(out / "lidar.csv", lidar))
    for record in records:
        r = record.row
        path = out / "figures" / f"frame_{r['frame']:04d}_{r['condition']}.png"
        _error_figure(path, record)
        written.append(path)
    timing_path = out / "timing.json"
    ms = [r.ipm_ms for r in records]
    timing = {"ipm_ms_mean": float(np.mean(ms)), "ipm_ms_max": float(np.max(ms))}
    timing_path.write_text(json.dumps(timing, indent=2) + "\n", encoding="utf-8")
    written.append(timing_path)
    summary_path = out / "summary.json"
    summary_path.write_text(
        json.dumps(json_ready(summary), indent=2, sort_keys=True) + "\n", encoding="utf-8"
    )
    written.append(summary_path)
    return summary, written
