"""The closed loop's record of a perception that tracks the cart: each tick's reason and
rim pose error in ``series.csv`` and the run's tracking figures in ``metrics.json``,
checked with a scripted perception whose believed pose is the truth moved by a known
offset and which loses the cart on a known schedule."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ipm_eval.loop.closed_loop import ClosedLoop
from ipm_eval.perception.ipm_output import IPMOutput
from scenes import load_scenario
from scenes.calibration import CalibrationErrorSpec

#: The scripted pose error: 5 cm along the cart, 3 cm across, 1° of yaw.
OFFSET_M = (0.05, 0.03)
OFFSET_DEG = 1.0
#: Ticks (by index) on which the scripted perception has lost the cart.
LOST_TICKS = {2, 3, 7}


class ScriptedTracker:
    """Active with the true heights, or ``cart_lost`` on :data:`LOST_TICKS`; believes the
    cart at the true pose times the offset (in the rig's frame: exact, since the scenario
    has no calibration error and no vibration)."""

    name = "scripted"
    sensors = ("stereo", "true_cart_pose", "truth")

    def reset(self) -> None:
        self.k = 0
        self.last_reason: str | None = None
        self.last_T_cam_cart: np.ndarray | None = None

    def observe(self, frame):  # type: ignore[no-untyped-def]
        k, self.k = self.k, self.k + 1
        if k in LOST_TICKS:
            self.last_reason, self.last_T_cam_cart = "cart_lost", None
            return IPMOutput.not_ready(frame.t_s)
        a = math.radians(OFFSET_DEG)
        D = np.eye(4)
        D[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
        D[:2, 3] = OFFSET_M
        T_cam_world = np.linalg.inv(frame.stereo.rig.left.T_world_cam)
        self.last_reason = "ok"
        self.last_T_cam_cart = T_cam_world @ frame.privileged_T_world_cart @ D
        return frame.truth_ipm


def test_the_loop_records_the_tracker_reason_pose_error_and_lost_episodes() -> None:
    s = load_scenario("scenario_a")
    cams = tuple(dataclasses.replace(c, width_px=320, height_px=180) for c in s.cameras)
    s = dataclasses.replace(
        s,
        duration_s=2.0,
        cameras=cams,
        calibration_error=CalibrationErrorSpec(rotation_deg=0.0, translation_m=0.0),
    )
    perception = ScriptedTracker()
    result = ClosedLoop(s, perception).run()
    series = result.series
    n = len(series["t_s"])
    assert n == 11
    expected_m = math.hypot(*OFFSET_M)
    for k in range(n):
        moved, yaw = series["rim_translation_error_m"][k], series["rim_yaw_error_deg"][k]
        if k in LOST_TICKS:
            assert series["ipm_reason"][k] == "cart_lost"
            assert math.isnan(moved)
            assert math.isnan(yaw)
        else:
            assert series["ipm_reason"][k] == "ok"
            assert abs(moved - expected_m) < 1e-9
            assert abs(yaw - OFFSET_DEG) < 1e-9
    tracking = result.metrics["tracking"]
    assert tracking["frames"] == n
    assert tracking["pose_frames"] == n - len(LOST_TICKS)
    assert tracking["cart_lost_rate"] == len(LOST_TICKS) / n
    assert tracking["lost_episodes"] == 2  # ticks 2-3 and tick 7
    np.testing.assert_allclose(tracking["lost_durations_s"], [0.4, 0.2], atol=1e-9)
    assert abs(tracking["rim_translation_error_m"]["mean"] - expected_m) < 1e-9


def test_a_perception_that_does_not_track_has_no_tracking_figures() -> None:
    s = dataclasses.replace(load_scenario("scenario_a"), duration_s=2.0)
    result = ClosedLoop(s, _truth()).run()
    assert result.metrics["tracking"] is None
    assert set(result.series["ipm_reason"]) == {""}


def _truth():  # type: ignore[no-untyped-def]
    from ipm_eval.perception.sources import GroundTruthPerception

    return GroundTruthPerception()
