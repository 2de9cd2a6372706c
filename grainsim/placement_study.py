"""Camera placement study — candidate mounts of the IPM stereo camera on the auger tube
and the combine body, scored over a scenario's fill states and lighting conditions (seed
section 3.3.4, made quantitative; the library of ``grainsim placement``,
:mod:`grainsim.placement_job`).

Each candidate replaces the mount of the scenario's stereo camera (its field of view,
baseline and imaging stay). Every (candidate, fill state, condition) is one stereo frame:
the renderer's depth and labels give what the left camera sees of the cart
(:mod:`grainsim.placement`: cell coverage, near/far halves, rims, auger occlusion) and the
reference IPM is scored against the true heights. Fill states and conditions are those of
``evaluate-frames`` (:func:`grainsim.evaluation.fill_state_times`,
:data:`grainsim.evaluation.CONDITIONS`); a frame's noise stream depends on its fill state
and condition only, so all candidates see the same noise draws (common random numbers
make the comparison fairer).

Which reference IPM scores the candidates (``ipm``, ``--ipm``, one of
:data:`grainsim.evaluation.IPM_MODES`, as for ``evaluate-frames``):

``tracked`` (the default)
    :class:`ipm_eval.perception.tracking_ipm.TrackingStereoIPM`, which finds the cart's rim
    in the candidate's own images from the GNSS cart hint
    (:func:`grainsim.evaluation.gnss_hint`). Every frame gets a fresh tracker that acquires
    from its hint. The hint of a (fill state, condition) is drawn once, with the index its
    frame has in ``evaluate-frames`` (state × conditions + condition), and every candidate
    gets that same hint: the GNSS error is a common random number too. A frame whose rim
    is not found is ``not_ready`` with reason ``cart_lost``; this is how a mount that sees
    one rim only (next to the boot, seed Fig. 3.37: "the camera can only see the farther
    edge of the grain cart") pays for it in the IPM's own output.
``given_pose``
    :class:`ipm_eval.perception.stereo_ipm.StereoIPM` handed the cart's true pose
    (privileged): the heights alone are measured.

Per candidate, ``cart_lost_rate`` is the share of its frames with reason ``cart_lost`` (0
with ``given_pose``), and ``rim_translation_error_m`` / ``rim_yaw_error_deg`` the mean
error of the tracked cart pose against the truth over its frames with a pose
(:func:`grainsim.evaluation.track_figures`; NaN, an empty CSV cell and null in JSON,
without one and with ``given_pose``). A ``cart_lost`` frame is a ``not_ready`` frame, so
it enters the score through the not_ready rate as every other ``not_ready`` frame does
(:func:`grainsim.placement.placement_score`); the score has no separate term for it.

Candidates (:func:`grainsim.placement_spec.load_mounts`: ``--mounts SPEC``, a YAML file
with any of these sections, their union):

``grid``
    ``{auger: {along_tube: [...], radial_deg: [...], pitch_deg: [...], yaw_deg: [...],
    roll_deg: [...]}, combine: {xyz_m: [[x, y, z], ...], yaw_deg: [...], pitch_deg: [...],
    roll_deg: [...]}}``: every combination per kind (a scalar is a one-value list; missing
    parameters take the :class:`scenes.world.MountSpec` default).
``random``
    ``{n: 20, seed: 1, kind: auger, ranges: {along_tube: [lo, hi], ...}}``: ``n`` mounts
    drawn uniformly in the ranges (for ``kind: combine``, ``xyz_m: [[lo, hi] × 3]``).
``mounts``
    an explicit list of :class:`scenes.world.MountSpec` mappings, each with an optional
    ``name``.

Without candidates (``placements=None``; no ``--mounts``) the study is
:data:`grainsim.placement_spec.DEFAULT_GRID` plus
:data:`grainsim.placement_spec.DEFAULT_COMBINE_MOUNTS`.

Outputs: ``placements.csv`` (ranked best first), ``summary.json`` (the seed's two
conclusions tested on the numbers), ``figures/rankNNN_<mount>.png`` (the view and the
coverage heat map of each candidate), ``figures/scores.png``. CSV and JSON hold no
timings: the same command writes the same bytes.

Bad arguments raise :class:`grainsim.errors.InputError` naming the parameter (or
:class:`scenes.ScenarioError` for a camera the scenario lacks) before anything is rendered
or written.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import re
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grainsim.evaluation import (
    DEFAULT_IPM,
    DEFAULT_STATES,
    Condition,
    check_conditions,
    check_ipm,
    check_states,
    condition_camera,
    condition_world,
    fill_state_times,
    gnss_hint,
    stereo_camera,
)
from grainsim.placement_spec import Placement, check_placements, default_placements
from ipm_eval.metrics.records import csv_cell, json_ready
from ipm_eval.metrics.tracking import CART_LOST_REASON
from scenes import Scenario
from scenes.world import CameraSpec, Timeline, WorldState

#: Conditions of the study by default (chosen: daylight with the auger off and on; the
#: stream's occlusion differs between them, the light does not).
DEFAULT_CONDITIONS = ("day_auger_off", "day_auger_on")
#: Along-tube range counted as "the middle of the tube" for the seed's second conclusion
#: (chosen: the middle half; the quarter at each end is "near the pivot" / "near the boot").
MID_TUBE = (0.25, 0.75)
#: Image thumbnails kept for the figures: this factor smaller than the render (chosen).
THUMB_DOWNSCALE = 2


# -- the plan ------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlacementPlan:
    """What one study renders (validated before anything is rendered or written)."""

    scenario: Scenario
    camera: CameraSpec
    placements: tuple[Placement, ...]
    times_s: tuple[float, ...]
    conditions: tuple[Condition, ...]
    ipm: str = DEFAULT_IPM

    @property
    def frames(self) -> int:
        return len(self.placements) * len(self.times_s) * len(self.conditions)


def make_plan(
    scenario: Scenario,
    placements: Sequence[Placement] | None = None,
    *,
    states: int = DEFAULT_STATES,
    conditions: Sequence[str] | None = None,
    camera: str | None = None,
    resolution: tuple[int, int] | None = None,
    ipm: str = DEFAULT_IPM,
) -> PlacementPlan:
    """Check the arguments against the scenario; raise
    :class:`grainsim.errors.InputError` naming the bad one. ``ipm``: the reference IPM
    that scores the candidates, one of :data:`grainsim.evaluation.IPM_MODES` (module
    docstring)."""
    check_states(states)
    check_ipm(ipm)
    chosen_conditions = check_conditions(conditions, DEFAULT_CONDITIONS)
    spec = stereo_camera(scenario, camera, resolution)
    chosen = default_placements() if placements is None else list(placements)
    check_placements(chosen, "placements")
    return PlacementPlan(
        scenario,
        spec,
        tuple(chosen),
        fill_state_times(scenario, states),
        chosen_conditions,
        ipm,
    )


# -- one frame (runs in a worker) ------------------------------------------------------------


@dataclass(frozen=True)
class FrameTask:
    """One stereo frame of a study: a candidate's camera on a conditioned world.

    ipm: the reference IPM (:data:`grainsim.evaluation.IPM_MODES`). hint_T_world_cart:
    (4, 4) float64 GNSS cart hint of the frame's (fill state, condition), world frame, m,
    for ``tracked``; None for ``given_pose``.
    """

    placement: int
    state: int
    condition: str
    camera: CameraSpec
    world: WorldState
    truth_m: np.ndarray
    rng_index: int
    seed: int
    base_dir: str | None
    keep_image: bool
    ipm: str = DEFAULT_IPM
    hint_T_world_cart: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class FrameResult:
    """What one frame measured.

    cells: (32, 18) bool seen cells. rim_near, rim_far: seen rim shares. auger_occlusion:
    share, NaN when no opening is in view. status, reason: the IPM's. mae_m: its MAE over
    the cells it reported, m (NaN when none). track_state, rim_translation_error_m,
    rim_yaw_error_deg: the tracker's state after the frame and the error of its cart pose
    (:func:`grainsim.evaluation.track_figures`: "" and NaN when the tracker was not asked
    or, for the errors, found no pose). thumbnail: (H/2, W/2, 3) uint8 left image or None;
    T_world_left: (4, 4) float64 left camera pose.
    """

    placement: int
    state: int
    condition: str
    cells: np.ndarray
    rim_near: float
    rim_far: float
    auger_occlusion: float
    status: str
    reason: str
    mae_m: float
    track_state: str
    rim_translation_error_m: float
    rim_yaw_error_deg: float
    thumbnail: np.ndarray | None
    T_world_left: np.ndarray


#: The rasterizer (and its OpenGL context) of this process, made on first use.
_RASTER: list[Any] = []


def _raster() -> Any:
    from render.raster import Rasterizer

    if not _RASTER:
        _RASTER.append(Rasterizer())
    return _RASTER[0]


@dataclass(frozen=True)
class PlacementTask:
    """One candidate's frames (a work item: its capturers — the scene meshes culled to its
    view at its first frame — live and die with it, so what a frame renders does not depend
    on which worker ran which frames before)."""

    placement: int
    frames: tuple[FrameTask, ...]


def measure_placement(task: PlacementTask) -> list[FrameResult]:
    """:func:`measure_frame` over the candidate's frames, in order, one capturer per
    condition."""
    capturers: dict[str, Any] = {}
    return [measure_frame(frame, capturers) for frame in task.frames]


def measure_frame(task: FrameTask, capturers: dict[str, Any] | None = None) -> FrameResult:
    """Render ``task``'s frame with depth and labels, measure what it sees and run the IPM
    of ``task.ipm``: for ``tracked`` a fresh
    :class:`~ipm_eval.perception.tracking_ipm.TrackingStereoIPM` from the frame's GNSS
    hint, for ``given_pose`` :class:`~ipm_eval.perception.stereo_ipm.StereoIPM` with the
    true cart pose. ``capturers``: this candidate's stereo capturers by condition, reused
    and filled in."""
    from grainsim.evaluation import track_figures
    from grainsim.placement import measure_visibility
    from ipm_eval.metrics.errors import heightmap_errors
    from ipm_eval.perception.rim_tracker import TrackResult
    from ipm_eval.perception.stereo_ipm import StereoIPM, StreamState
    from ipm_eval.perception.tracking_ipm import TrackingStereoIPM
    from sensors.capture import StereoCapturer, frame_rng

    check_ipm(task.ipm)
    hint = task.hint_T_world_cart
    if task.ipm == "tracked" and hint is None:
        raise ValueError("hint_T_world_cart must be a (4, 4) cart pose when ipm is 'tracked'")

    capturers = {} if capturers is None else capturers
    capturer = capturers.get(task.condition)
    if capturer is None:
        capturer = StereoCapturer(
            task.camera,
            base_dir=None if task.base_dir is None else Path(task.base_dir),
            raster=_raster(),
        )
        capturers[task.condition] = capturer
    w = task.world
    cap = capturer.capture(w, frame_rng(task.seed, task.rng_index), truth=("depth", "labels"))
    assert cap.depth_left_m is not None
    assert cap.labels_left is not None
    T_cart_left = np.linalg.inv(np.asarray(w.T_world_cart)) @ cap.rig.left.T_world_cam
    opening = StereoIPM.opening_mask(cap.rig, T_cart_left, w.cart)
    vis = measure_visibility(w, cap.rig.left, cap.depth_left_m, cap.labels_left, opening)
    stream = StreamState(w.boot_world_m, w.exit_velocity_cart_mps, w.auger_on)
    track: TrackResult | None = None
    if hint is not None and task.ipm == "tracked":
        tracked = TrackingStereoIPM().analyse(
            cap.left, cap.right, cap.rig, hint, w.cart, w.t_s, stream=stream
        )
        res, track = tracked.result, tracked.track
    else:
        res = StereoIPM().analyse(
            cap.left, cap.right, cap.rig, w.T_world_cart, w.cart, w.t_s, stream=stream
        )
    pose = track_figures(track, np.linalg.inv(cap.rig.left.T_world_cam) @ w.T_world_cart)
    mae = heightmap_errors(res.output.heights_m, task.truth_m).mae_m
    k = THUMB_DOWNSCALE
    return FrameResult(
        placement=task.placement,
        state=task.state,
        condition=task.condition,
        cells=vis.cells,
        rim_near=vis.rim_near,
        rim_far=vis.rim_far,
        auger_occlusion=vis.auger_occlusion,
        status=res.output.status,
        reason=res.reason,
        mae_m=float(mae),
        track_state=pose["track_state"],
        rim_translation_error_m=float(pose["rim_translation_error_m"]),
        rim_yaw_error_deg=float(pose["rim_yaw_error_deg"]),
        thumbnail=np.ascontiguousarray(cap.left[::k, ::k]) if task.keep_image else None,
        T_world_left=np.asarray(cap.rig.left.T_world_cam, dtype=np.float64),
    )


def frame_tasks(plan: PlacementPlan) -> Iterator[FrameTask]:
    """The plan's frames, candidate by candidate, then fill state, then condition. The
    conditioned worlds, and with ``tracked`` their GNSS hints
    (:func:`grainsim.evaluation.gnss_hint` at index state × conditions + condition, the
    frame's index in ``evaluate-frames``), are made once here (the fill model runs in this
    process), so every candidate gets the same world and hint at a (fill state,
    condition)."""
    from ipm_eval.perception.ipm_output import IPMOutput

    s = plan.scenario
    base = str(Path(s.source).parent) if s.source else None
    timeline = Timeline(s)
    nominal_flow = max(s.unload.flow_m3s(t) for t in np.linspace(0.0, s.duration_s, 65))
    n_cond = len(plan.conditions)
    worlds: list[list[tuple[WorldState, np.ndarray, np.ndarray | None]]] = []
    for k, t_s in enumerate(plan.times_s):
        world = timeline.world_at(t_s)
        truth = IPMOutput.from_heightmap(world.grain, world.cart, "active", t_s).heights_m
        flow = world.flow_m3s if world.flow_m3s > 0.0 else nominal_flow
        row = []
        for c, condition in enumerate(plan.conditions):
            cw = condition_world(world, condition, flow)
            hint = gnss_hint(s, cw, k * n_cond + c) if plan.ipm == "tracked" else None
            row.append((cw, truth, hint))
        worlds.append(row)
    for p, placement in enumerate(plan.placements):
        spec = dataclasses.replace(plan.camera, mount=placement.mount)
        for k in range(len(plan.times_s)):
            for c, condition in enumerate(plan.conditions):
                world, truth, hint = worlds[k][c]
                yield FrameTask(
                    placement=p,
                    state=k,
                    condition=condition.name,
                    camera=condition_camera(spec, condition),
                    world=world,
                    truth_m=truth,
                    rng_index=k * n_cond + c,
                    seed=s.seed,
                    base_dir=base,
                    keep_image=k == 0 and c == 0,
                    ipm=plan.ipm,
                    hint_T_world_cart=hint,
                )


# -- aggregation ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PlacementResult:
    """A candidate's measures over its frames: ``row`` (the CSV's columns), the coverage
    map (32, 18) float64 share of frames each cell was seen in, and its view (thumbnail of
    the first frame, (H/2, W/2, 3) uint8, or None) and left camera pose (4, 4)."""

    placement: Placement
    row: dict[str, Any]
    coverage_map: np.ndarray
    thumbnail: np.ndarray | None
    T_world_left: np.ndarray


def _nanmean(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def aggregate(placement: Placement, frames: Sequence[FrameResult]) -> PlacementResult:
    """The candidate's row: means over its frames of coverage (all / near / far halves of
    the IPM grid), rims, auger occlusion; the IPM's MAE over its active frames, its
    not_ready rate (``cart_lost`` frames included) and its ``cart_lost`` rate; the mean rim
    pose errors over its frames with a tracked pose (NaN without one);
    :func:`grainsim.placement.placement_score`, into which ``cart_lost`` frames enter
    through the not_ready rate (module docstring)."""
    from grainsim.placement import RIM_VISIBLE_SHARE, coverage_halves, placement_score

    halves = np.array([coverage_halves(f.cells) for f in frames])
    cov, near, far = (float(v) for v in halves.mean(axis=0))
    both = float(
        np.mean(
            [f.rim_near >= RIM_VISIBLE_SHARE and f.rim_far >= RIM_VISIBLE_SHARE for f in frames]
        )
    )
    active = [f for f in frames if f.status == "active"]
    not_ready = 1.0 - len(active) / len(frames)
    mae = _nanmean([f.mae_m for f in active])
    cart_lost = sum(f.reason == CART_LOST_REASON for f in frames) / len(frames)
    m = placement.mount
    row: dict[str, Any] = {
        "rank": 0,
        "mount": placement.name,
        "family": placement.family,
        "kind": m.kind,
        "along_tube": m.along_tube if m.kind == "auger" else math.nan,
        "radial_deg": m.radial_deg if m.kind == "auger" else math.nan,
        "xyz_m": "" if m.kind == "auger" else " ".join(f"{v:g}" for v in m.xyz_m),
        "yaw_deg": m.yaw_deg,
        "pitch_deg": m.pitch_deg,
        "roll_deg": m.roll_deg,
        "frames": len(frames),
        "coverage": cov,
        "coverage_near": near,
        "coverage_far": far,
        "both_rims_visible": both,
        "rim_near_seen": float(np.mean([f.rim_near for f in frames])),
        "rim_far_seen": float(np.mean([f.rim_far for f in frames])),
        "auger_occlusion": _nanmean([f.auger_occlusion for f in frames]),
        "ipm_mae_m": mae,
        "not_ready_rate": not_ready,
        "not_ready_reasons": " ".join(
            f"{reason}:{n}"
            for reason, n in sorted(
                Counter(f.reason for f in frames if f.status != "active").items()
            )
        ),
        "cart_lost_rate": cart_lost,
        "rim_translation_error_m": _nanmean([f.rim_translation_error_m for f in frames]),
        "rim_yaw_error_deg": _nanmean([f.rim_yaw_error_deg for f in frames]),
        "score": placement_score(near, far, both, not_ready, mae),
    }
    first = next((f for f in frames if f.thumbnail is not None), frames[0])
    coverage_map = np.mean([f.cells.astype(np.float64) for f in frames], axis=0)
    return PlacementResult(placement, row, coverage_map, first.thumbnail, first.T_world_left)


def rank(results: Sequence[PlacementResult]) -> list[PlacementResult]:
    """Best first: by score (rounded as written), ties in candidate order; sets ``rank``."""
    order = sorted(range(len(results)), key=lambda k: (-round(results[k].row["score"], 6), k))
    ranked = [results[k] for k in order]
    for r, res in enumerate(ranked, start=1):
        res.row["rank"] = r
    return ranked


def _entry(res: PlacementResult | None) -> dict[str, Any] | None:
    if res is None:
        return None
    r = res.row
    return {
        "mount": r["mount"],
        "along_tube": r["along_tube"],
        "score": r["score"],
        "coverage": r["coverage"],
        "coverage_near": r["coverage_near"],
        "coverage_far": r["coverage_far"],
        "both_rims_visible": r["both_rims_visible"],
        "ipm_mae_m": r["ipm_mae_m"],
        "not_ready_rate": r["not_ready_rate"],
        "cart_lost_rate": r["cart_lost_rate"],
        "rim_translation_error_m": r["rim_translation_error_m"],
        "rim_yaw_error_deg": r["rim_yaw_error_deg"],
    }


def _best(results: Sequence[PlacementResult]) -> PlacementResult | None:
    return results[0] if results else None  # callers pass ranked lists


def summarise(plan: PlacementPlan, ranked: Sequence[PlacementResult]) -> dict[str, Any]:
    """``summary.json``: the study (``ipm_mode``: the reference IPM that scored it), the top
    candidates, and the seed's two conclusions
    (section 3.3.4) tested on the scores — ``auger_beats_combine_body``: the best auger
    candidate scores higher than the best combine-body candidate; ``mid_tube_beats_boot``:
    the best candidate with along_tube in :data:`MID_TUBE` scores higher than the best
    candidate at the largest along_tube studied (which must lie beyond the middle). Each
    is null when the study holds no candidate of one side."""
    from grainsim import placement as measures

    auger = [r for r in ranked if r.placement.mount.kind == "auger"]
    combine = [r for r in ranked if r.placement.mount.kind == "combine"]
    lo, hi = MID_TUBE
    mid = [r for r in auger if lo <= r.placement.mount.along_tube <= hi]
    boot_t = max((r.placement.mount.along_tube for r in auger), default=math.nan)
    boot = [r for r in auger if r.placement.mount.along_tube == boot_t and boot_t > hi]

    def beats(a: PlacementResult | None, b: PlacementResult | None) -> bool | None:
        if a is None or b is None:
            return None
        return bool(round(a.row["score"], 6) > round(b.row["score"], 6))

    best_auger, best_combine = _best(auger), _best(combine)
    best_mid, best_boot = _best(mid), _best(boot)
    return {
        "scenario": plan.scenario.name,
        "ipm_mode": plan.ipm,
        "camera": plan.camera.name,
        "resolution_px": [plan.camera.width_px, plan.camera.height_px],
        "fill_states_s": list(plan.times_s),
        "conditions": [c.name for c in plan.conditions],
        "placements": len(ranked),
        "frames": plan.frames,
        "score_formula": (
            "sqrt(coverage_near * coverage_far) * (1 - not_ready_rate) * "
            f"({measures.RIM_FLOOR:g} + {1 - measures.RIM_FLOOR:g} * both_rims_visible) / "
            f"(1 + ipm_mae_m / {measures.MAE_SCALE_M:g} m); 0 without an active frame; "
            "not_ready_rate includes the cart_lost frames"
        ),
        "top": [_entry(r) for r in ranked[:5]],
        "auger_beats_combine_body": beats(best_auger, best_combine),
        "auger_vs_combine_body": {
            "best_auger": _entry(best_auger),
            "best_combine_body": _entry(best_combine),
        },
        "mid_tube_beats_boot": beats(best_mid, best_boot),
        "mid_tube_vs_boot": {
            "middle_along_tube": list(MID_TUBE),
            "boot_along_tube": None if not boot else boot_t,
            "best_mid_tube": _entry(best_mid),
            "best_nearest_boot": _entry(best_boot),
        },
    }


# -- the run -------------------------------------------------------------------------------


def run_study(
    plan: PlacementPlan,
    *,
    workers: int = 1,
    ray: str | None = None,
    quiet: bool = True,
) -> list[PlacementResult]:
    """Render and measure every frame of ``plan`` (``workers`` local processes or Ray);
    returns the candidates ranked best first. Raises :class:`grainsim.errors.InputError`
    for a bad ``workers`` or a missing Ray before anything is rendered."""
    from grainsim.dataset_frame import worker_init
    from grainsim.parallel import Executor
    from grainsim.progress import Progress

    threads = 1 if ray is not None else max(1, _cores() // workers)
    frames: list[list[FrameTask]] = [[] for _ in plan.placements]
    for task in frame_tasks(plan):
        frames[task.placement].append(task)
    items = [PlacementTask(k, tuple(f)) for k, f in enumerate(frames)]
    results: list[list[FrameResult]] = [[] for _ in plan.placements]
    executor = Executor(workers, ray=ray, initializer=worker_init, initargs=(threads,))
    with executor, Progress(plan.frames, label="frames", enabled=not quiet) as progress:
        for k, measured in executor.map(measure_placement, items):
            results[k] = measured
            progress.advance(len(measured))
    return rank([aggregate(p, f) for p, f in zip(plan.placements, results, strict=True)])


def _cores() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", name).strip("_")


def _figure(path: Path, res: PlacementResult) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = res.row
    fig, axes = plt.subplots(
        1, 2, figsize=(11.0, 4.4), constrained_layout=True, width_ratios=(1.6, 1.0)
    )
    if res.thumbnail is not None:
        axes[0].imshow(res.thumbnail)
    axes[0].set_axis_off()
    axes[0].set_title("left image, first fill state")
    # Rows: across the cart (j, near rim at the bottom); columns: along it (i).
    im = axes[1].imshow(
        res.coverage_map.T, origin="lower", aspect="auto", vmin=0.0, vmax=1.0, cmap="viridis"
    )
    axes[1].set_xlabel("cell along the cart (x, back → front)")
    axes[1].set_ylabel("cell across (y, near rim = 0)")
    axes[1].axhline(8.5, color="w", lw=0.8, ls="--")
    axes[1].set_title("share of frames each cell is seen")
    fig.colorbar(im, ax=axes[1], shrink=0.85)
    mae = "n/a" if not math.isfinite(r["ipm_mae_m"]) else f"{100 * r['ipm_mae_m']:.1f} cm"
    fig.suptitle(
        f"#{r['rank']} {r['mount']}: score {r['score']:.3f}, coverage {r['coverage']:.0%} "
        f"(near {r['coverage_near']:.0%}, far {r['coverage_far']:.0%}), both rims "
        f"{r['both_rims_visible']:.0%}, auger {share_text(r['auger_occlusion'])}, IPM MAE {mae}, "
        f"not ready {r['not_ready_rate']:.0%} (cart lost {r['cart_lost_rate']:.0%})",
        fontsize=9,
    )
    fig.savefig(path, dpi=80, metadata={"Software": None})
    plt.close(fig)


def _scores_figure(path: Path, ranked: Sequence[PlacementResult]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r.row["mount"] for r in ranked]
    scores = [r.row["score"] for r in ranked]
    colours = ["tab:orange" if r.placement.mount.kind == "auger" else "tab:green" for r in ranked]
    fig, ax = plt.subplots(figsize=(8.0, 0.22 * len(ranked) + 1.2), constrained_layout=True)
    ax.barh(range(len(ranked)), scores, color=colours)
    ax.set_yticks(range(len(ranked)), names, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("score (orange: auger, green: combine body)")
    fig.savefig(path, dpi=80, metadata={"Software": None})
    plt.close(fig)


def share_text(v: float) -> str:
    """A share as a whole percentage (``"42%"``), ``"n/a"`` for NaN."""
    return "n/a" if not math.isfinite(v) else f"{v:.0%}"


def write_study(
    plan: PlacementPlan, ranked: Sequence[PlacementResult], out: Path
) -> tuple[dict[str, Any], list[Path]]:
    """Write ``placements.csv``, ``summary.json`` and the figures into ``out``; returns
    (summary, paths written)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    written = []
    path = out / "placements.csv"
    rows = [r.row for r in ranked]
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: csv_cell(v, 6) for k, v in row.items()})
    written.append(path)
    summary = summarise(plan, ranked)
    path = out / "summary.json"
    path.write_text(
        json.dumps(json_ready(summary, 6), indent=2, sort_keys=True) + "\n", encoding="utf-8"
    )
    written.append(path)
    for res in ranked:
        path = out / "figures" / f"rank{res.row['rank']:03d}_{_slug(res.row['mount'])}.png"
        _figure(path, res)
        written.append(path)
    path = out / "figures" / "scores.png"
    _scores_figure(path, ranked)
    written.append(path)
    return summary, written


def write_rerun(path: Path, plan: PlacementPlan, ranked: Sequence[PlacementResult]) -> Path:
    """A rerun recording: on timeline ``t`` (one second per rank), each candidate's left
    camera pose and view over the first fill state's grain surface."""
    from grainsim.rerun_log import Recorder
    from sensors.camera import PinholeCamera

    world = Timeline(plan.scenario).world_at(plan.times_s[0])
    T_cart = np.asarray(world.T_world_cart, dtype=np.float64)
    recorder = Recorder(path, application_id="grainsim placement")
    try:
        recorder.set_time(0.0)
        recorder.heightmap("world/cart/grain", world.grain, T_cart, (230, 190, 60))
        for res in ranked:
            recorder.set_time(float(res.row["rank"]))
            cam = PinholeCamera.from_hfov(
                plan.camera.width_px, plan.camera.height_px, plan.camera.hfov_deg, res.T_world_left
            )
            image = None
            if res.thumbnail is not None:  # back to full size for the recorder's downscale
                image = np.repeat(np.repeat(res.thumbnail, THUMB_DOWNSCALE, 0), THUMB_DOWNSCALE, 1)
            recorder.camera("world/camera", cam, image)
            recorder.scalar("series/score", float(res.row["score"]))
    finally:
        recorder.close()
    return path
