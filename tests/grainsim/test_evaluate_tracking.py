"""``grainsim evaluate-frames --ipm tracked``: the reference IPM finds the cart from its
GNSS hint, as in the field. Every row of a run is derived again frame by frame (its own
capture, GNSS pair and fresh tracker, the pose error by the matrix formula in the world
frame); the summary's cart-lost rate and pose errors are the rows' counts and means; the
tracker's columns of one frame against analytic poses; ``given_pose`` leaves them empty."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from grainsim.evaluate_job import (
    GNSS_RNG_OFFSET,
    condition_camera,
    condition_world,
    gnss_hint,
    make_plan,
    run_evaluation,
    track_figures,
)
from ipm_eval.perception.rim_tracker import TrackResult
from scenes import load_scenario
from scenes.constants import BUSHEL_M3

#: The tracker's bounds on a rendered day frame (tests/ipm_eval/test_tracking_ipm.py).
TRACK_TRANSLATION_M = 0.02
TRACK_YAW_DEG = 0.5
#: CSV figures are rounded to 6 digits.
CSV_TOL = 1e-6


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def _value(cell: str) -> float:
    return math.nan if cell == "" else float(cell)


def _yaw_offset(x: float, y: float, yaw_deg: float) -> np.ndarray:
    a = math.radians(yaw_deg)
    T = np.eye(4)
    T[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    T[:2, 3] = (x, y)
    return T


@pytest.fixture(scope="module")
def tracked(tmp_path_factory: pytest.TempPathFactory):
    """The default scenario at 640 × 360: two fill states (96 s, 288 s), day with the
    auger off, the IPM finding the cart itself."""
    out = tmp_path_factory.mktemp("evaluate_tracked") / "run"
    plan = make_plan(
        load_scenario("default"),
        states=2,
        conditions=["day_auger_off"],
        resolution=(640, 360),
    )
    assert plan.ipm == "tracked"
    summary, _ = run_evaluation(plan, out)
    return plan, out, summary


def test_every_row_is_its_frame_tracked_again_from_its_own_gnss_hint(tracked) -> None:
    """Frame k again: the capture from frame_rng(seed, k), a GnssPair drawing from
    SeedSequence([seed, 20000 + k]) polled at the frame's time, a new TrackingStereoIPM;
    the CSV holds its state, status, reason and pose error (world-frame D = T⁻¹·T̂)."""
    from ipm_eval.loop.sensing import gnss_boot_x, gnss_cart_hint
    from ipm_eval.perception.stereo_ipm import StreamState
    from ipm_eval.perception.tracking_ipm import TrackingStereoIPM
    from scenes.gnss import GnssPair
    from scenes.world import Timeline
    from sensors.capture import StereoCapturer

    plan, out, _ = tracked
    s = plan.scenario
    condition = plan.conditions[0]
    base = Path(s.source).parent if s.source else None
    capturer = StereoCapturer(condition_camera(plan.camera, condition), base_dir=base)
    timeline = Timeline(s)
    rows = _csv_rows(out / "frames.csv")
    assert [int(r["frame"]) for r in rows] == [0, 1]
    posed = 0
    for r in rows:
        k, t_s = int(r["frame"]), float(r["t_s"])
        world = timeline.world_at(t_s)
        flow = world.flow_m3s if world.flow_m3s > 0.0 else s.unload.flow_bu_s * BUSHEL_M3
        cw = condition_world(world, condition, flow)
        rng = np.random.default_rng(np.random.SeedSequence([s.seed, k]))
        capture = capturer.capture(cw, rng, truth=("disparity", "labels"))
        gnss = GnssPair(np.random.default_rng(np.random.SeedSequence([s.seed, 20_000 + k])))
        gnss_boot_x(gnss, t_s, cw, s)
        hint = gnss_cart_hint(gnss, t_s, cw, s)
        stream = StreamState(cw.boot_world_m, cw.exit_velocity_cart_mps, cw.auger_on)
        again = TrackingStereoIPM().analyse(
            capture.left, capture.right, capture.rig, hint, cw.cart, t_s, stream=stream
        )
        assert again.track is not None
        assert r["track_state"] == again.track.state
        assert (r["status"], r["reason"]) == (again.result.output.status, again.result.reason)
        moved, yaw = _value(r["rim_translation_error_m"]), _value(r["rim_yaw_error_deg"])
        if again.T_world_cart is None:
            assert r["reason"] == "cart_lost"
            assert r["status"] == "not_ready"
            assert math.isnan(moved)
            assert math.isnan(yaw)
            assert (r["mae_m"], float(r["coverage"])) == ("", 0.0)
            continue
        posed += 1
        D = np.linalg.inv(cw.T_world_cart) @ again.T_world_cart
        assert moved == pytest.approx(float(np.linalg.norm(D[:3, 3])), abs=CSV_TOL)
        assert yaw == pytest.approx(abs(math.degrees(math.atan2(D[1, 0], D[0, 0]))), abs=CSV_TOL)
        assert moved < TRACK_TRANSLATION_M
        assert yaw < TRACK_YAW_DEG
        assert _value(r["mae_m"]) <= 0.05
    assert posed >= 1, "no frame tracked: the pose columns went untested"


def test_summary_counts_cart_lost_and_means_the_pose_errors_of_the_rows(tracked) -> None:
    _, out, summary = tracked
    rows = _csv_rows(out / "frames.csv")
    on_disk = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert on_disk["ipm_mode"] == summary["ipm_mode"] == "tracked"
    day = on_disk["ipm"]["day_auger_off"]
    lost = sum(r["reason"] == "cart_lost" for r in rows)
    assert day["cart_lost_rate"] == lost / len(rows)
    active = sum(r["status"] == "active" for r in rows)
    assert day["not_ready_rate"] == pytest.approx(1.0 - active / len(rows))
    for key in ("rim_translation_error_m", "rim_yaw_error_deg"):
        values = [float(r[key]) for r in rows if r[key] != ""]
        assert day[key] == pytest.approx(float(np.mean(values)), abs=CSV_TOL)


def test_given_pose_leaves_the_tracker_columns_empty(tmp_path: Path) -> None:
    plan = make_plan(
        load_scenario("default"),
        states=1,
        conditions=["day_auger_off"],
        resolution=(160, 90),
        ipm="given_pose",
    )
    summary, _ = run_evaluation(plan, tmp_path / "run")
    (row,) = _csv_rows(tmp_path / "run" / "frames.csv")
    assert (row["track_state"], row["rim_translation_error_m"], row["rim_yaw_error_deg"]) == (
        "",
        "",
        "",
    )
    assert summary["ipm_mode"] == "given_pose"
    day = summary["ipm"]["day_auger_off"]
    assert day["cart_lost_rate"] == 0.0
    assert day["rim_translation_error_m"] is None
    assert day["rim_yaw_error_deg"] is None


def test_track_columns_of_analytic_poses() -> None:
    T_true = _yaw_offset(4.0, -2.0, 30.0)
    T_true[2, 3] = 3.0
    step = TrackResult("track", None, T_true @ _yaw_offset(0.03, -0.04, -2.0), "acquired")
    figures = track_figures(step, T_true)
    assert figures["track_state"] == "track"
    assert figures["rim_translation_error_m"] == pytest.approx(0.05, abs=1e-12)
    assert figures["rim_yaw_error_deg"] == pytest.approx(2.0, abs=1e-12)
    lost = track_figures(TrackResult("lost", None, None, "fit_failed"), T_true)
    assert lost["track_state"] == "lost"
    assert math.isnan(lost["rim_translation_error_m"])
    assert math.isnan(lost["rim_yaw_error_deg"])
    unasked = track_figures(None, T_true)
    assert unasked["track_state"] == ""
    assert math.isnan(unasked["rim_yaw_error_deg"])


def test_gnss_hint_is_the_frames_own_seeded_pair() -> None:
    """Frame 3's hint is a GnssPair of SeedSequence([seed, 20003]) polled at the world's
    time; the next frame index draws other noise; both are within the receivers' noise of
    the aligned cart on the default scenario's level ground."""
    from ipm_eval.loop.sensing import gnss_boot_x, gnss_cart_hint
    from scenes.gnss import GnssPair

    s = load_scenario("default")
    world = s.world_at(96.0)
    a, c = gnss_hint(s, world, 3), gnss_hint(s, world, 4)
    gnss = GnssPair(np.random.default_rng(np.random.SeedSequence([s.seed, 20_003])))
    gnss_boot_x(gnss, 96.0, world, s)
    assert np.array_equal(a, gnss_cart_hint(gnss, 96.0, world, s))
    assert not np.array_equal(a, c)
    assert GNSS_RNG_OFFSET == 20_000
    for hint in (a, c):
        assert np.linalg.norm(hint[:2, 3] - world.T_world_cart[:2, 3]) < 0.5
