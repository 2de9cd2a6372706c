"""``grainsim placement`` with the tracking IPM: the per-candidate cart_lost rate and rim
pose errors, a frame recomputed by hand, the common GNSS hint of every candidate, and the
``--ipm`` option. Rendering runs at 640 × 360, the smallest size at which the rim tracker
of the default scenario keeps the cart from a mid-tube mount."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from grainsim.cli import EXIT_BAD_INPUT, main
from grainsim.errors import InputError
from grainsim.evaluation import gnss_hint
from grainsim.placement import MAE_SCALE_M, RIM_FLOOR, RIM_VISIBLE_SHARE, coverage_halves
from grainsim.placement_spec import Placement, load_mounts
from grainsim.placement_study import (
    FrameResult,
    FrameTask,
    PlacementPlan,
    aggregate,
    frame_tasks,
    make_plan,
    measure_frame,
    rank,
    summarise,
)
from scenes import load_scenario
from scenes.world import MountSpec

#: Mid-tube first, then next to the boot looking flat (seed Fig. 3.37's view).
MOUNTS_YAML = (
    "mounts:\n"
    "  - {kind: auger, along_tube: 0.5, pitch_deg: 24}\n"
    "  - {kind: auger, along_tube: 0.9, pitch_deg: 12}\n"
)
MID, BOOT = "auger t0.50 r+0 p+24", "auger t0.90 r+0 p+12"
STUDY = ["--states", "1", "--conditions", "day_auger_off", "--resolution", "640x360"]


def _mounts(directory: Path) -> Path:
    path = directory / "mounts.yaml"
    path.write_text(MOUNTS_YAML, encoding="utf-8")
    return path


def _plan(placements: list[Placement], ipm: str) -> PlacementPlan:
    return make_plan(
        load_scenario("default"),
        placements,
        states=1,
        conditions=["day_auger_off"],
        resolution=(640, 360),
        ipm=ipm,
    )


@pytest.fixture(scope="module")
def tracked(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[PlacementPlan, list[FrameTask], list[FrameResult]]:
    plan = _plan(load_mounts(_mounts(tmp_path_factory.mktemp("mounts"))), "tracked")
    tasks = list(frame_tasks(plan))
    return plan, tasks, [measure_frame(t) for t in tasks]


@pytest.fixture(scope="module")
def given_pose_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("given_pose")
    out = root / "out"
    args = ["placement", "default", "--mounts", str(_mounts(root)), "--out", str(out)]
    assert main([*args, *STUDY, "--ipm", "given_pose", "--quiet"]) == 0
    return out


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as f:
        return {r["mount"]: r for r in csv.DictReader(f)}


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


# -- per frame -----------------------------------------------------------------------------


def test_tracked_frame_equals_a_fresh_tracking_ipm_on_the_same_capture_and_hint(
    tracked: tuple[PlacementPlan, list[FrameTask], list[FrameResult]],
) -> None:
    from ipm_eval.metrics.errors import heightmap_errors
    from ipm_eval.perception.ipm_output import IPMOutput
    from ipm_eval.perception.stereo_ipm import StreamState
    from ipm_eval.perception.tracking_ipm import TrackingStereoIPM
    from sensors.capture import StereoCapturer, frame_rng

    plan, tasks, frames = tracked
    names = [c.name for c in plan.conditions]
    posed = []
    for task, frame in zip(tasks, frames, strict=True):
        w = task.world
        index = task.state * len(names) + names.index(task.condition)
        hint = gnss_hint(plan.scenario, w, index)
        assert task.hint_T_world_cart is not None
        assert np.array_equal(task.hint_T_world_cart, hint)
        base = None if task.base_dir is None else Path(task.base_dir)
        cap = StereoCapturer(task.camera, base_dir=base).capture(
            w, frame_rng(plan.scenario.seed, index), truth=("depth", "labels")
        )
        stream = StreamState(w.boot_world_m, w.exit_velocity_cart_mps, w.auger_on)
        got = TrackingStereoIPM().analyse(
            cap.left, cap.right, cap.rig, hint, w.cart, w.t_s, stream=stream
        )
        assert (frame.status, frame.reason) == (got.result.output.status, got.result.reason)
        assert frame.track_state == ("" if got.track is None else got.track.state)
        truth = IPMOutput.from_heightmap(w.grain, w.cart, "active", w.t_s).heights_m
        assert _same(frame.mae_m, heightmap_errors(got.result.output.heights_m, truth).mae_m)
        if got.T_world_cart is None:
            assert frame.reason == "cart_lost"
            assert math.isnan(frame.rim_translation_error_m)
            assert math.isnan(frame.rim_yaw_error_deg)
            continue
        # The error in the world frame, from the believed world pose: the camera-frame
        # error the study reports does not depend on the common frame.
        D = np.linalg.inv(w.T_world_cart) @ got.T_world_cart
        assert frame.rim_translation_error_m == pytest.approx(
            float(np.linalg.norm(D[:3, 3])), abs=1e-9
        )
        yaw_deg = abs(math.degrees(math.atan2(D[1, 0], D[0, 0])))
        assert frame.rim_yaw_error_deg == pytest.approx(yaw_deg, abs=1e-7)
        posed.append(frame.placement)
    assert posed == [0]  # both branches ran: the mid-tube mount tracks, the boot's loses


def test_every_candidate_gets_the_same_gnss_hint_at_a_fill_state_and_condition() -> None:
    scenario = load_scenario("default")
    placements = [
        Placement(f"t{a}", MountSpec("auger", along_tube=a, pitch_deg=24.0))
        for a in (0.3, 0.6, 0.9)
    ]
    conditions = ["day_auger_off", "day_auger_on"]
    plan = make_plan(scenario, placements, states=2, conditions=conditions)
    tasks = list(frame_tasks(plan))
    assert len(tasks) == 3 * 2 * 2
    hints: dict[tuple[int, str], np.ndarray] = {}
    for task in tasks:
        key = (task.state, task.condition)
        assert task.hint_T_world_cart is not None
        if key not in hints:
            hints[key] = task.hint_T_world_cart
            index = task.state * len(conditions) + conditions.index(task.condition)
            assert np.array_equal(hints[key], gnss_hint(scenario, task.world, index))
            # A hint, not the truth.
            assert not np.allclose(hints[key], task.world.T_world_cart, rtol=0.0, atol=1e-6)
        assert np.array_equal(task.hint_T_world_cart, hints[key])
    assert len(hints) == 4
    # Each (fill state, condition) draws its own GNSS noise.
    drawn = list(hints.values())
    assert all(not np.array_equal(a, b) for k, a in enumerate(drawn) for b in drawn[k + 1 :])
    assert all(t.hint_T_world_cart is None for t in frame_tasks(_given(plan)))


def _given(plan: PlacementPlan) -> PlacementPlan:
    return make_plan(
        plan.scenario,
        list(plan.placements),
        states=len(plan.times_s),
        conditions=[c.name for c in plan.conditions],
        ipm="given_pose",
    )


# -- per candidate -------------------------------------------------------------------------


def _frame(reason: str, mae_m: float, pose: tuple[float, float] | None, k: int) -> FrameResult:
    cells = np.zeros((32, 18), dtype=bool)
    cells[: 8 * (k + 1), : 4 + 3 * k] = True
    cells[:, 17 - k :] = True
    return FrameResult(
        placement=0,
        state=k,
        condition="day_auger_off",
        cells=cells,
        rim_near=0.2 * (k + 1),
        rim_far=1.0 - 0.1 * k,
        auger_occlusion=0.1,
        status="active" if reason == "ok" else "not_ready",
        reason=reason,
        mae_m=mae_m,
        track_state="" if reason == "out_of_view" else ("track" if pose else "lost"),
        rim_translation_error_m=math.nan if pose is None else pose[0],
        rim_yaw_error_deg=math.nan if pose is None else pose[1],
        thumbnail=None,
        T_world_left=np.eye(4),
    )


def test_cart_lost_frames_enter_the_score_as_not_ready_frames() -> None:
    frames = [
        _frame("ok", 0.02, (0.03, 0.5), 0),
        _frame("cart_lost", math.nan, None, 1),
        _frame("out_of_view", math.nan, None, 2),
        _frame("ok", 0.04, (0.05, 1.5), 3),
    ]
    placement = Placement("p", MountSpec("auger", along_tube=0.5))
    row = aggregate(placement, frames).row
    assert row["cart_lost_rate"] == 0.25
    assert row["not_ready_rate"] == 0.5
    assert row["not_ready_reasons"] == "cart_lost:1 out_of_view:1"
    assert row["rim_translation_error_m"] == pytest.approx(0.04, abs=1e-15)
    assert row["rim_yaw_error_deg"] == pytest.approx(1.0, abs=1e-15)
    assert row["ipm_mae_m"] == pytest.approx(0.03, abs=1e-15)
    # The score, written out: a cart_lost frame costs its share of (1 - not_ready), no more.
    near = np.mean([coverage_halves(f.cells)[1] for f in frames])
    far = np.mean([coverage_halves(f.cells)[2] for f in frames])
    both = np.mean(
        [f.rim_near >= RIM_VISIBLE_SHARE and f.rim_far >= RIM_VISIBLE_SHARE for f in frames]
    )
    assert 0.0 < both < 1.0
    expected = (
        math.sqrt(near * far)
        * (1 - 0.5)
        * (RIM_FLOOR + (1 - RIM_FLOOR) * both)
        / (1 + 0.03 / MAE_SCALE_M)
    )
    assert row["score"] == pytest.approx(expected, rel=1e-12)
    # No frame with a pose: NaN errors, not a mean over nothing.
    lost = aggregate(placement, [frames[1], frames[2]]).row
    assert lost["cart_lost_rate"] == 0.5
    assert math.isnan(lost["rim_translation_error_m"])
    assert math.isnan(lost["rim_yaw_error_deg"])
    assert lost["score"] == 0.0


def test_tracked_study_rows_summary_and_the_boot_mount_that_loses_the_cart(
    tracked: tuple[PlacementPlan, list[FrameTask], list[FrameResult]], given_pose_run: Path
) -> None:
    plan, _, frames = tracked
    ranked = rank([aggregate(p, [f]) for p, f in zip(plan.placements, frames, strict=True)])
    rows = {r.row["mount"]: r.row for r in ranked}
    for frame, placement in zip(frames, plan.placements, strict=True):
        row = rows[placement.name]
        assert row["cart_lost_rate"] == float(frame.reason == "cart_lost")
        assert row["not_ready_rate"] >= row["cart_lost_rate"]
        assert _same(row["rim_translation_error_m"], frame.rim_translation_error_m)
    summary = summarise(plan, ranked)
    assert summary["ipm_mode"] == "tracked"
    assert {e["mount"]: e["cart_lost_rate"] for e in summary["top"]} == {
        m: r["cart_lost_rate"] for m, r in rows.items()
    }
    # Seed Fig. 3.37: next to the boot the tracker loses the cart (score 0, last), while
    # the truth-posed IPM ranks the same view first; the mid-tube view keeps the cart.
    assert rows[BOOT]["cart_lost_rate"] == 1.0
    assert rows[BOOT]["score"] == 0.0
    assert rows[MID]["cart_lost_rate"] == 0.0
    assert rows[MID]["score"] > 0.0
    assert 0.0 < rows[MID]["rim_translation_error_m"] < 0.5
    assert summary["mid_tube_beats_boot"] is True
    given = _rows(given_pose_run / "placements.csv")
    assert given[BOOT]["rank"] == "1"
    assert float(given[BOOT]["score"]) > float(given[MID]["score"])
    for r in given.values():
        assert float(r["cart_lost_rate"]) == 0.0
        assert r["rim_translation_error_m"] == r["rim_yaw_error_deg"] == ""
    # What the camera sees (the renderer's ground truth) does not depend on the IPM: the
    # same frame has the same coverage in both modes.
    assert float(given[MID]["coverage"]) == pytest.approx(rows[MID]["coverage"], abs=1e-6)
    given_summary = json.loads((given_pose_run / "summary.json").read_text(encoding="utf-8"))
    assert given_summary["ipm_mode"] == "given_pose"
    assert given_summary["mid_tube_beats_boot"] is False


# -- the option ----------------------------------------------------------------------------


def test_bad_ipm_is_rejected_with_one_line_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    status = main(["placement", "default", "--out", str(out), "--ipm", "truth", "--quiet"])
    assert status == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert err == [
        "grainsim: error: --ipm 'truth': unknown reference IPM; allowed: tracked, given_pose"
    ]
    assert captured.out == ""
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match=r"^ipm 'truth': unknown reference IPM; allowed: "):
        make_plan(load_scenario("default"), ipm="truth")
