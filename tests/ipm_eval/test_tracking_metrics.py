"""The cart pose error and the tracking summary (ipm_eval/metrics/tracking.py) against
analytic answers: an estimate offset by a known translation and yaw scores exactly them,
in any common frame, either way round; pitch and roll are not yaw; hand-made sequences
give their episodes and shares."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ipm_eval.metrics.tracking import (
    RIGID_TOL,
    rigid_pose,
    rim_pose_error,
    tracking_summary,
)

#: Rounding of a pose composed and compared in float64, m and deg.
EXACT = 1e-12


def _rz(a_deg: float) -> np.ndarray:
    a = math.radians(a_deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def _ry(a_deg: float) -> np.ndarray:
    a = math.radians(a_deg)
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def _rx(a_deg: float) -> np.ndarray:
    a = math.radians(a_deg)
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def _pose(R: np.ndarray, t: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


#: A cart somewhere in the world, yawed, pitched and rolled.
T_TRUE = _pose(_rz(37.0) @ _ry(-4.0) @ _rx(2.5), (123.4, -5.6, 1.1))
#: A camera pose to move both poses into.
T_WORLD_CAM = _pose(_rz(-100.0) @ _rx(-118.0), (120.0, -1.0, 4.0))


def test_a_known_translation_and_yaw_is_the_error() -> None:
    offset = _pose(_rz(-3.0), (0.3, -0.4, 0.0))  # 0.5 m and 3° in the true cart's frame
    moved, yaw = rim_pose_error(T_TRUE, T_TRUE @ offset)
    assert moved == pytest.approx(0.5, abs=EXACT)
    assert yaw == pytest.approx(3.0, abs=EXACT)
    assert rim_pose_error(T_TRUE, T_TRUE) == pytest.approx((0.0, 0.0), abs=EXACT)


def test_the_error_is_the_same_in_the_camera_frame_and_symmetric() -> None:
    T_est = T_TRUE @ _pose(_rz(7.5), (0.1, 0.2, -0.05))
    in_world = rim_pose_error(T_TRUE, T_est)
    to_cam = np.linalg.inv(T_WORLD_CAM)
    in_cam = rim_pose_error(to_cam @ T_TRUE, to_cam @ T_est)
    assert in_cam == pytest.approx(in_world, abs=EXACT)
    assert rim_pose_error(T_est, T_TRUE) == pytest.approx(in_world, abs=EXACT)
    assert in_world == pytest.approx((math.sqrt(0.1**2 + 0.2**2 + 0.05**2), 7.5), abs=EXACT)


def test_pitch_and_roll_are_not_yaw() -> None:
    for R in (_ry(5.0), _rx(-8.0), _ry(3.0) @ _rx(4.0)):
        moved, yaw = rim_pose_error(T_TRUE, T_TRUE @ _pose(R, (0.0, 0.0, 0.0)))
        assert moved == pytest.approx(0.0, abs=EXACT)
        assert yaw == pytest.approx(0.0, abs=EXACT)


@given(
    yaw_deg=st.floats(-179.0, 179.0),
    pitch_deg=st.floats(-60.0, 60.0),
    roll_deg=st.floats(-60.0, 60.0),
    t=st.tuples(*(st.floats(-50.0, 50.0),) * 3),
)
def test_yaw_of_rz_ry_rx_is_its_z_angle(
    yaw_deg: float, pitch_deg: float, roll_deg: float, t: tuple[float, float, float]
) -> None:
    """D = Rz(ψ)·Ry(θ)·Rx(φ) has D[1, 0] = sin ψ cos θ and D[0, 0] = cos ψ cos θ: yaw |ψ|
    for |θ| < 90°, whatever the roll."""
    offset = _pose(_rz(yaw_deg) @ _ry(pitch_deg) @ _rx(roll_deg), t)
    moved, yaw = rim_pose_error(T_TRUE, T_TRUE @ offset)
    assert yaw == pytest.approx(abs(yaw_deg), abs=1e-9)
    assert moved == pytest.approx(math.sqrt(sum(v * v for v in t)), abs=1e-9)


def test_yaw_is_in_0_to_180() -> None:
    assert rim_pose_error(T_TRUE, T_TRUE @ _pose(_rz(180.0), (0, 0, 0)))[1] == pytest.approx(180.0)
    assert rim_pose_error(T_TRUE, T_TRUE @ _pose(_rz(190.0), (0, 0, 0)))[1] == pytest.approx(170.0)


@pytest.mark.parametrize(
    ("T", "match"),
    [
        (np.eye(3), r"^T_est must be a \(4, 4\) array of numbers, got float64 of shape \(3, 3\)$"),
        (np.full((4, 4), "a"), r"^T_est must be a \(4, 4\) array of numbers"),
        (np.where(np.eye(4) > 0, np.nan, 0.0), "^T_est must be finite"),
        (np.diag([1.0, 1.0, 1.0 + 10 * RIGID_TOL, 1.0]), "^T_est must be rigid: .* orthonormal"),
        (np.diag([1.0, -1.0, 1.0, 1.0]), "^T_est must be rigid: .* determinant"),
        (np.eye(4) + np.eye(4, k=-3), r"^T_est must have the bottom row \(0, 0, 0, 1\)"),
    ],
)
def test_bad_poses_are_one_line_errors_naming_the_argument(T: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match) as info:
        rim_pose_error(np.eye(4), T)
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match=match.replace("T_est", "T_true")):
        rim_pose_error(T, np.eye(4))


def test_rigid_pose_takes_a_float32_pose_and_far_poses_stay_finite() -> None:
    assert rigid_pose(T_TRUE.astype(np.float32), "T").dtype == np.float64
    far = rim_pose_error(_pose(np.eye(3), (1e300, 0, 0)), _pose(np.eye(3), (-1e300, 0, 0)))
    assert far == (2e300, 0.0)
    with pytest.raises(ValueError, match="too far apart"):
        rim_pose_error(_pose(np.eye(3), (1e308, 0, 0)), _pose(np.eye(3), (-1e308, 0, 0)))


def test_summary_of_a_hand_made_sequence() -> None:
    """Frames at uneven times: acquired at frame 2, lost at 4-5 (regained at 6), lost
    again at the last frame."""
    times = [0.0, 0.5, 1.5, 2.0, 3.0, 3.25, 4.0, 5.0]
    pose = [False, False, True, True, False, False, True, False]
    reasons = ["cart_lost", "out_of_view", "ok", "ok", "cart_lost", "cart_lost", "ok", "cart_lost"]
    s = tracking_summary(times, pose, reasons)
    assert (s.frames, s.pose_frames) == (8, 3)
    assert s.tracking_share == 3 / 8
    assert s.cart_lost_rate == 4 / 8
    assert s.time_to_first_pose_s == 1.5
    assert s.lost_episodes == 2
    assert s.lost_durations_s == (4.0 - 3.0, 0.0)
    assert s.last_episode_open is True


def test_summary_open_episode_lasts_to_the_last_frame() -> None:
    s = tracking_summary([1.0, 2.0, 3.0, 4.5], [True, False, False, False], ["ok"] + ["x"] * 3)
    assert (s.lost_episodes, s.lost_durations_s, s.last_episode_open) == (1, (2.5,), True)
    assert s.cart_lost_rate == 0.0
    assert s.time_to_first_pose_s == 0.0


def test_summary_edge_sequences() -> None:
    never = tracking_summary([0.0, 1.0], [False, False], ["cart_lost", "cart_lost"])
    assert (never.tracking_share, never.cart_lost_rate, never.lost_episodes) == (0.0, 1.0, 0)
    assert math.isnan(never.time_to_first_pose_s)
    assert never.as_dict()["time_to_first_pose_s"] is None
    always = tracking_summary([0.0, 1.0, 2.0], [True] * 3, ["ok"] * 3)
    assert (always.tracking_share, always.lost_episodes, always.last_episode_open) == (
        1.0,
        0,
        False,
    )
    empty = tracking_summary([], [], [])
    assert empty.frames == 0
    assert math.isnan(empty.tracking_share)
    assert math.isnan(empty.cart_lost_rate)
    assert empty.lost_durations_s == ()
    assert empty.as_dict()["lost_durations_s"] == []


@pytest.mark.parametrize(
    ("times", "pose", "reasons", "match"),
    [
        ([0.0, 1.0], [True], ["ok", "ok"], "of one length"),
        ([0.0, 0.0], [True, True], ["ok", "ok"], "strictly increasing"),
        ([0.0, math.nan], [True, True], ["ok", "ok"], "finite and strictly increasing"),
    ],
)
def test_summary_refuses_inconsistent_sequences(
    times: list[float], pose: list[bool], reasons: list[str], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        tracking_summary(times, pose, reasons)
