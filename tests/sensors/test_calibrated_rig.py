"""The stereo rig as calibrated: the true rig bit for bit when nothing is off, the rig at
rest when only the auger shakes (the true rig is it swung about the pivot), and the rest
rig moved by exactly the scenario's offset when the calibration is off."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from scenes import load_scenario
from scenes.calibration import CalibrationErrorSpec, calibration_offset, world_at_rest
from scenes.field import Field
from sensors.calibration import calibrated_rig, calibrated_rig_for, rig_at_rest
from sensors.capture import StereoCapturer
from sensors.stereo import StereoCamera

#: The default unload, short, with the IPM camera small (nothing here is rendered).
STILL = """\
duration_s: 2.0
cameras:
  - {name: ipm, width_px: 96, height_px: 64}
"""
#: The same with the auger shaking in a vertical and a lateral mode.
SHAKING = (
    STILL
    + """\
vibration:
  modes:
    - {amplitude_deg: 0.8, frequency_hz: 3.0, axis: vertical}
    - {amplitude_deg: 0.5, frequency_hz: 7.0, axis: lateral}
"""
)
EXACT = CalibrationErrorSpec(0.0, 0.0)


def _scenario(tmp_path: Path, text: str, error: CalibrationErrorSpec, seed: int = 4):
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    return dataclasses.replace(load_scenario(path), calibration_error=error, seed=seed)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the unit ``axis``: v cos θ + (a × v) sin θ +
    a (a·v)(1 − cos θ) applied to the basis vectors."""
    c, s = math.cos(angle), math.sin(angle)
    cols = [v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1.0 - c) for v in np.eye(3)]
    return np.stack(cols, axis=1)


def _same_rig(a: StereoCamera, b: StereoCamera) -> None:
    """``a`` and ``b`` bit for bit: intrinsics, baseline and both poses."""
    for cam_a, cam_b in ((a.left, b.left), (a.right, b.right)):
        assert cam_a.T_world_cam.tobytes() == cam_b.T_world_cam.tobytes()
        keys = ("fx", "fy", "cx", "cy", "width", "height", "skew")
        assert [getattr(cam_a, k) for k in keys] == [getattr(cam_b, k) for k in keys]
    assert a.baseline_m == b.baseline_m


def _same_intrinsics_and_baseline(a: StereoCamera, b: StereoCamera) -> None:
    assert a.left.K.tobytes() == b.left.K.tobytes()
    assert (a.width, a.height, a.baseline_m) == (b.width, b.height, b.baseline_m)


@pytest.mark.parametrize("t_s", [0.0, 1.3])
def test_exact_calibration_of_a_still_auger_is_the_true_rig_bit_for_bit(tmp_path, t_s):
    s = _scenario(tmp_path, STILL, EXACT)
    world = s.world_at(t_s)
    assert world.auger_on
    capturer = StereoCapturer(s.camera("ipm"))
    true = capturer.rig(world)
    _same_rig(calibrated_rig_for(capturer, world, s), true)
    _same_rig(calibrated_rig_for(s.camera("ipm"), world, s), true)
    _same_rig(rig_at_rest(s.camera("ipm"), world), true)


def _swing_about_pivot(world, rest_world, t_s: float, scenario) -> np.ndarray:
    """(4, 4) the auger's swing at ``t_s`` as a rigid motion of the world: the field's
    vertical angle about arm × up, then its lateral angle about up, about the pivot."""
    vertical, lateral = Field(scenario).vibration_angles(t_s)
    pivot = np.asarray(world.auger_pivot_world_m)
    up = world.T_world_combine[:3, 2]
    arm = rest_world.boot_world_m - pivot
    across = np.cross(arm, up)
    Q = _rotation(up, lateral) @ _rotation(across / np.linalg.norm(across), vertical)
    S = np.eye(4)
    S[:3, :3] = Q
    S[:3, 3] = pivot - Q @ pivot
    return S


@pytest.mark.parametrize("t_s", [0.4, 1.3])
def test_exact_calibration_of_a_shaking_auger_is_the_rig_at_rest(tmp_path, t_s):
    """The true rig is the calibrated one moved by exactly the auger's swing (a rotation
    about the pivot), both cameras."""
    s = _scenario(tmp_path, SHAKING, EXACT)
    world = s.world_at(t_s)
    rest_world = world_at_rest(world)
    capturer = StereoCapturer(s.camera("ipm"))
    true = capturer.rig(world)
    cal = calibrated_rig_for(capturer, world, s)
    _same_rig(cal, capturer.rig(rest_world))
    _same_intrinsics_and_baseline(cal, true)
    S = _swing_about_pivot(world, rest_world, t_s, s)
    assert math.degrees(math.acos(min(1.0, 0.5 * (np.trace(S[:3, :3]) - 1.0)))) > 0.1
    for cam_cal, cam_true in ((cal.left, true.left), (cal.right, true.right)):
        np.testing.assert_allclose(
            S @ cam_cal.T_world_cam, cam_true.T_world_cam, rtol=0.0, atol=1e-12
        )
        moved = float(np.linalg.norm(cam_cal.T_world_cam[:3, 3] - cam_true.T_world_cam[:3, 3]))
        assert moved > 1e-3


@pytest.mark.parametrize("text", [STILL, SHAKING], ids=["still", "shaking"])
@pytest.mark.parametrize(
    "error",
    [CalibrationErrorSpec(), CalibrationErrorSpec(10.0, 1.0), CalibrationErrorSpec(3.0, 0.0)],
)
def test_calibrated_rig_is_the_rest_rig_moved_by_the_offset(tmp_path, text, error):
    s = _scenario(tmp_path, text, error, seed=17)
    world = s.world_at(1.3)
    rest = rig_at_rest(s.camera("ipm"), world)
    cal = calibrated_rig_for(s.camera("ipm"), world, s)
    offset = calibration_offset(error, 17, "stereo")
    np.testing.assert_allclose(
        np.linalg.inv(rest.left.T_world_cam) @ cal.left.T_world_cam, offset, rtol=0.0, atol=1e-12
    )
    # The right camera keeps the baseline along the calibrated left camera's +x.
    T_left_right = np.linalg.inv(cal.left.T_world_cam) @ cal.right.T_world_cam
    expected = np.eye(4)
    expected[0, 3] = s.camera("ipm").baseline_m
    np.testing.assert_allclose(T_left_right, expected, rtol=0.0, atol=1e-12)
    _same_intrinsics_and_baseline(cal, rest)
    assert np.isfinite(cal.left.T_world_cam).all()


def test_the_stereo_draw_is_not_the_lidar_draw(tmp_path):
    s = _scenario(tmp_path, STILL, CalibrationErrorSpec(), seed=17)
    world = s.world_at(0.0)
    rest = rig_at_rest(s.camera("ipm"), world)
    cal = calibrated_rig_for(s.camera("ipm"), world, s)
    E = np.linalg.inv(rest.left.T_world_cam) @ cal.left.T_world_cam
    assert not np.allclose(E, calibration_offset(s.calibration_error, 17, "lidar"), atol=1e-6)


def test_identity_offset_returns_the_rig_itself():
    rig = StereoCamera.from_hfov(96, 64, np.eye(4))
    assert calibrated_rig(rig, np.eye(4)) is rig


@pytest.mark.parametrize(
    ("offset", "message"),
    [
        (np.eye(3), r"^offset must be a \(4, 4\) rigid transform, got shape \(3, 3\)$"),
        (np.full((4, 4), np.nan), r"^offset must be a \(4, 4\) rigid transform of finite values$"),
        (np.diag([1.0, 1.0, 1.0, 2.0]), r"^offset's last row must be \(0, 0, 0, 1\)"),
        (np.diag([1.0, 1.0, 1.01, 1.0]), r"^offset's rotation block must be a rotation"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), r"^offset's rotation block must be a rotation"),
    ],
)
def test_bad_offset_is_one_clear_line(offset, message):
    rig = StereoCamera.from_hfov(96, 64, np.eye(4))
    with pytest.raises(ValueError, match=message):
        calibrated_rig(rig, offset)
