"""Scores of a perception that finds the cart itself: the error of the cart pose it
believes, and how a sequence of frames kept or lost the cart.

The seed's field IPM "lost track of the grain cart" when dust rose (section 6.1) and
reports ``not_ready`` while it has no cart (section 5.2.2);
:mod:`ipm_eval.perception.tracking_ipm` models that as frames with reason ``cart_lost``.
:func:`rim_pose_error` compares one believed pose with the truth; :func:`tracking_summary`
scores a run of frames: the share with a pose, the episodes without one after the cart
was first found, and the share of ``cart_lost`` frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ipm_eval.metrics.records import json_ready

#: Largest entry of |Rᵀ R − I| of a rigid pose's rotation, and largest deviation of its
#: bottom row from (0, 0, 0, 1) (chosen: 1e-6, far above the 1e-15 of poses composed in
#: float64 and the 1e-7 of one stored in float32, far below any real rotation error).
RIGID_TOL = 1e-6

#: The reason of a frame whose perception had no cart pose
#: (:mod:`ipm_eval.perception.tracking_ipm`).
CART_LOST_REASON = "cart_lost"


def rigid_pose(T: Any, name: str) -> np.ndarray:
    """``T`` as a (4, 4) float64 rigid pose; ValueError naming ``name`` unless it is a
    finite (4, 4) array whose rotation is orthonormal (|Rᵀ R − I| ≤ :data:`RIGID_TOL` in
    every entry) with determinant +1 and whose bottom row is (0, 0, 0, 1) within
    :data:`RIGID_TOL`."""
    a = np.asarray(T)
    if a.shape != (4, 4) or a.dtype.kind not in "fiu":
        raise ValueError(
            f"{name} must be a (4, 4) array of numbers, got {a.dtype} of shape {a.shape}"
        )
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()!r}")
    R = a[:3, :3]
    off = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if not off <= RIGID_TOL:
        raise ValueError(
            f"{name} must be rigid: its rotation is not orthonormal (|RᵀR − I| up to {off:.3g}, "
            f"allowed {RIGID_TOL:g})"
        )
    if not np.linalg.det(R) > 0.0:
        raise ValueError(f"{name} must be rigid: its rotation has determinant −1 (a reflection)")
    bottom = float(np.max(np.abs(a[3] - (0.0, 0.0, 0.0, 1.0))))
    if not bottom <= RIGID_TOL:
        raise ValueError(f"{name} must have the bottom row (0, 0, 0, 1), got {a[3].tolist()!r}")
    return a


def rim_pose_error(T_true: Any, T_est: Any) -> tuple[float, float]:
    """The error of an estimated cart pose: (translation m, yaw deg).

    T_true, T_est: (4, 4) rigid cart poses (:func:`rigid_pose`) in one common frame, the
    world or the camera's. With D = T_true⁻¹ · T_est, the estimate in the true cart's
    frame, the translation error is ‖D[:3, 3]‖ m and the yaw error
    |atan2(D[1, 0], D[0, 0])| in degrees, the turn about the true cart's z axis, in
    [0, 180]. D does not depend on the common frame (A·T_true and A·T_est give the same D),
    so a camera-frame pair scores as its world-frame pair. The translation error is
    symmetric in the two poses; the yaw error is when D's rotation is about z alone. A
    pure pitch or roll of the estimate gives yaw 0.

    Raises ValueError naming the argument when a pose is not a finite rigid (4, 4) pose,
    or when the poses are too far apart for their difference to be finite in float64.
    """
    a = rigid_pose(T_true, "T_true")
    b = rigid_pose(T_est, "T_est")
    R = a[:3, :3]
    with np.errstate(over="ignore", invalid="ignore"):
        dt = R.T @ (b[:3, 3] - a[:3, 3])
    if not np.all(np.isfinite(dt)):
        raise ValueError("T_true and T_est are too far apart to compare in float64")
    D_R = R.T @ b[:3, :3]
    translation = math.hypot(float(dt[0]), float(dt[1]), float(dt[2]))
    yaw = abs(math.degrees(math.atan2(float(D_R[1, 0]), float(D_R[0, 0]))))
    return translation, yaw


@dataclass(frozen=True)
class TrackingSummary:
    """How a sequence of frames kept the cart (:func:`tracking_summary`).

    frames: frames in the sequence. pose_frames: frames with a cart pose. tracking_share:
    pose_frames / frames (NaN without frames). cart_lost_rate: share of frames whose
    reason is ``cart_lost`` (NaN without frames). time_to_first_pose_s: time of the first
    frame with a pose minus the first frame's time, s (NaN when no frame has one).
    lost_episodes: episodes without a pose after the first pose, the open one included.
    lost_durations_s: each episode's duration, s, in order. last_episode_open: whether the
    sequence ends inside an episode (its duration is then a lower bound).
    """

    frames: int
    pose_frames: int
    tracking_share: float
    cart_lost_rate: float
    time_to_first_pose_s: float
    lost_episodes: int
    lost_durations_s: tuple[float, ...]
    last_episode_open: bool

    def as_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict: NaN → None, tuples → lists."""
        return json_ready(asdict(self))  # type: ignore[no-any-return]


def tracking_summary(
    times_s: Sequence[float], has_pose: Sequence[bool], reasons: Sequence[str]
) -> TrackingSummary:
    """Score a sequence of frames of a perception that tracks the cart.

    times_s: each frame's time, s, finite and strictly increasing. has_pose: whether the
    frame produced a cart pose; for :class:`ipm_eval.perception.tracking_ipm.TrackingStereoIPM`
    that is ``TrackedResult.T_world_cart is not None``, which holds exactly when its
    tracker's state after the frame is ``track``. reasons: each frame's reason
    (``StereoIPMResult.reason``: ``"ok"``, ``"cart_lost"``, ``"out_of_view"``, ...).

    Definitions (frames k = 0 … n−1 at times t_k):

    - tracking share: frames with a pose / n.
    - cart_lost_rate: frames whose reason is ``cart_lost`` / n.
    - a *lost episode* is a maximal run of consecutive frames without a pose that follows
      a frame with one: the frames before the first pose (the first acquisition, measured
      by ``time_to_first_pose_s``) are not an episode. An episode of frames a … b lasts
      t_{b+1} − t_a, from its first frame without a pose to the next frame with one. One
      still running at the last frame is counted, lasts t_{n−1} − t_a (at least that long;
      0 when only the last frame lost the cart) and sets ``last_episode_open``.

    A sequence without frames has NaN shares and no episode. Raises ValueError when the
    three sequences differ in length or the times are not finite and strictly increasing.
    """
    t = np.asarray(times_s, dtype=np.float64)
    pose = [bool(p) for p in has_pose]
    why = list(reasons)
    if t.ndim != 1 or not (len(t) == len(pose) == len(why)):
        raise ValueError(
            "times_s, has_pose and reasons must be 1-D and of one length, got "
            f"{t.shape}, {len(pose)} and {len(why)}"
        )
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise ValueError("times_s must be finite and strictly increasing, s")
    n = len(t)
    nan = math.nan
    first = next((k for k, p in enumerate(pose) if p), None)
    durations: list[float] = []
    open_end = False
    if first is not None:
        start: int | None = None
        for k in range(first + 1, n):
            if not pose[k] and start is None:
                start = k
            elif pose[k] and start is not None:
                durations.append(float(t[k] - t[start]))
                start = None
        if start is not None:
            durations.append(float(t[n - 1] - t[start]))
            open_end = True
    n_pose = sum(pose)
    return TrackingSummary(
        frames=n,
        pose_frames=n_pose,
        tracking_share=n_pose / n if n else nan,
        cart_lost_rate=sum(r == CART_LOST_REASON for r in why) / n if n else nan,
        time_to_first_pose_s=float(t[first] - t[0]) if first is not None else nan,
        lost_episodes=len(durations),
        lost_durations_s=tuple(durations),
        last_episode_open=open_end,
    )
