"""The stereo rig as calibrated: where a perception believes the rig is, as opposed to
where it is (docs/calibration.md).

The rig's extrinsic calibration describes the left camera's pose on its mount with the
auger at rest (:func:`scenes.calibration.world_at_rest`: no vibration swing), off by the
scenario's seeded offset ``E`` (:func:`scenes.calibration.calibration_offset`, part
``"stereo"``): the calibrated left camera is at ``T_world_left_at_rest @ E``, the right
camera keeps its baseline along the left camera's +x, and the intrinsics are the true
ones. With zero error and the auger still, the calibrated rig is the true rig, bit for
bit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from scenes.calibration import calibration_offset, world_at_rest
from scenes.world import CameraSpec, WorldState
from sensors.stereo import StereoCamera

if TYPE_CHECKING:
    from scenes.scenario import Scenario
    from sensors.capture import StereoCapturer

#: Largest deviation of an offset's rotation block from orthonormal, max |RᵀR − I|
#: (chosen: far above the rounding of a drawn rotation, about 1e-16, far below any
#: scaling or shear a wrong matrix would carry).
ORTHONORMAL_TOLERANCE = 1e-9


def _check_offset(offset: np.ndarray) -> np.ndarray:
    """``offset`` as (4, 4) float64; ValueError (one line) unless it is a finite rigid
    transform."""
    E = np.asarray(offset, dtype=np.float64)
    if E.shape != (4, 4):
        raise ValueError(f"offset must be a (4, 4) rigid transform, got shape {E.shape}")
    if not np.isfinite(E).all():
        raise ValueError("offset must be a (4, 4) rigid transform of finite values")
    if not np.array_equal(E[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"offset's last row must be (0, 0, 0, 1), got {E[3].tolist()}")
    R = E[:3, :3]
    deviation = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if deviation > ORTHONORMAL_TOLERANCE or np.linalg.det(R) <= 0.0:
        raise ValueError(
            f"offset's rotation block must be a rotation (orthonormal within "
            f"{ORTHONORMAL_TOLERANCE:g}, determinant +1), got max |RᵀR − I| = {deviation:.3g}"
        )
    return E


def calibrated_rig(rig_at_rest: StereoCamera, offset: np.ndarray) -> StereoCamera:
    """The rig its calibration describes: ``rig_at_rest`` (the true rig with the auger at
    rest) with its left camera at ``T_world_left @ offset`` ((4, 4) rigid, the calibrated
    left frame in the true one), the same baseline and intrinsics. An identity offset
    returns ``rig_at_rest`` itself."""
    E = _check_offset(offset)
    if np.array_equal(E, np.eye(4)):
        return rig_at_rest
    return rig_at_rest.with_pose(rig_at_rest.left.T_world_cam @ E)


def rig_at_rest(spec: CameraSpec, world: WorldState) -> StereoCamera:
    """The true rig of the stereo camera ``spec`` in ``world`` with the auger at rest (the
    pose the mount's calibration describes; the world's own rig when nothing swings)."""
    return StereoCamera.from_spec(spec, world_at_rest(world))


def calibrated_rig_for(
    camera: CameraSpec | StereoCapturer, world: WorldState, scenario: Scenario
) -> StereoCamera:
    """The rig as calibrated for ``camera`` (a stereo :class:`scenes.world.CameraSpec`, or
    the :class:`sensors.capture.StereoCapturer` of one) in ``world``: its rest pose off by
    ``scenario``'s ``calibration_error`` drawn for part ``"stereo"`` from the scenario's
    seed. The rig a perception is told about, where ``capturer.rig(world)`` is the rig the
    images were taken with."""
    spec = camera if isinstance(camera, CameraSpec) else camera.spec
    offset = calibration_offset(scenario.calibration_error, scenario.seed, "stereo")
    return calibrated_rig(rig_at_rest(spec, world), offset)
