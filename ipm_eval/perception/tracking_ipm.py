"""The reference IPM that finds the cart itself: the rim tracker of
:mod:`ipm_eval.perception.rim_tracker` in front of :class:`StereoIPM`.

A real IPM is never told where the cart is. :class:`TrackingStereoIPM` gets what it
would get: the formed pair, the rig as calibrated and a hint of the cart's pose (the GNSS
relative position of seed Eq. 5.1–5.4, which knows nothing of the cart's articulation,
pitch or roll). Each frame:

1. **Region.** The rim rectangle grown by the tracker's margin
   (:func:`~ipm_eval.perception.rim_tracker.rim_region_cart`: wider while acquiring) at
   the pose it expects — the last track's, else the hint's — projected into the left
   image; SGBM's window for it (:func:`~ipm_eval.perception.disparity.sgbm_window`).
2. **Disparity** over that window, once: the tracker and the heightmap both read it.
3. **Track.** The textured pixels' points and the left image's edges go to
   :meth:`RimTracker.update <ipm_eval.perception.rim_tracker.RimTracker.update>`, which
   acquires, tracks or loses the rim (its rules are in its docstring).
4. **Heights.** With a pose, :meth:`StereoIPM.analyse` runs with the cart pose the IPM
   now believes — the rig's calibrated pose times the tracked cart-in-camera pose — on
   the disparity already computed: opening, crop and rim-relative heights all follow the
   estimate, so an error in it is an error in the heights, as in the field. Without one
   the frame is ``not_ready`` with reason ``cart_lost``.

The rim region not in view at all (no pixel of it in front of the camera) is
``out_of_view`` as for the truth-fed IPM, and the tracker is not asked.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ipm_eval.perception.disparity import (
    as_grey,
    blind_columns,
    check_u8,
    sgbm_window,
    textured,
)
from ipm_eval.perception.ipm_output import IPM_GRID_SHAPE, IPMOutput
from ipm_eval.perception.rim_tracker import (
    ACQUIRE_RADIUS_M,
    TRACK_REGION_MARGIN_M,
    RimTracker,
    TrackResult,
    rim_points,
    rim_top_width_m,
    stereo_depth_noise_per_m,
)
from ipm_eval.perception.stereo_ipm import StereoIPM, StereoIPMResult, StreamState
from scenes.specs import CartSpec
from sensors.stereo import StereoCamera

#: Time between frames assumed for the first frame's jump test, s (chosen: the loop's
#: 5 Hz perception rate; the first frame acquires, so no jump is tested on it).
FIRST_FRAME_DT_S = 0.2


@dataclass(frozen=True, eq=False)
class TrackedResult:
    """One frame of :meth:`TrackingStereoIPM.analyse`.

    result: the IPM's answer (reason ``cart_lost`` when the tracker has no pose). track:
    the tracker's step (None when the rim region was out of view and it was not asked).
    T_world_cart: (4, 4) float64 cart pose the IPM believes, m (the calibrated rig's pose
    times the tracked pose); None without a track.
    """

    result: StereoIPMResult
    track: TrackResult | None
    T_world_cart: np.ndarray | None


class TrackingStereoIPM:
    """The reference IPM with its own cart tracking (module docstring). Keeps the track
    between frames: call :meth:`reset` at the start of a run."""

    def __init__(self, ipm: StereoIPM | None = None, tracker: RimTracker | None = None) -> None:
        self.ipm = StereoIPM() if ipm is None else ipm
        self._tracker = tracker
        self._last_t_s: float | None = None

    @property
    def state(self) -> str:
        """The tracker's state: ``acquire``, ``track`` or ``lost``."""
        return "acquire" if self._tracker is None else self._tracker.state

    def reset(self) -> None:
        """Forget the track (the next frame acquires from its hint)."""
        if self._tracker is not None:
            self._tracker.reset()
        self._last_t_s = None

    def process(
        self,
        left_u8: np.ndarray,
        right_u8: np.ndarray,
        stereo: StereoCamera,
        hint_T_world_cart: np.ndarray,
        cart: CartSpec,
        timestamp_s: float,
        stream: StreamState | None = None,
    ) -> IPMOutput:
        """The IPM message of one pair (:meth:`analyse` without diagnostics)."""
        return self.analyse(
            left_u8, right_u8, stereo, hint_T_world_cart, cart, timestamp_s, stream
        ).result.output

    def analyse(
        self,
        left_u8: np.ndarray,
        right_u8: np.ndarray,
        stereo: StereoCamera,
        hint_T_world_cart: np.ndarray,
        cart: CartSpec,
        timestamp_s: float,
        stream: StreamState | None = None,
    ) -> TrackedResult:
        """One frame (module docstring). left_u8, right_u8: the pair as for
        :meth:`StereoIPM.process`. stereo: the rig as calibrated. hint_T_world_cart: (4, 4)
        float hint of the cart pose, world frame, m (never the truth). timestamp_s: s,
        increasing from frame to frame. stream: the auger state, as for
        :meth:`StereoIPM.process`."""
        hint = np.asarray(hint_T_world_cart, dtype=np.float64)
        if hint.shape != (4, 4) or not np.all(np.isfinite(hint)):
            raise ValueError(
                f"hint_T_world_cart must be a finite (4, 4) pose, got shape {hint.shape}"
            )
        if not math.isfinite(timestamp_s):
            raise ValueError(f"timestamp_s must be finite, got {timestamp_s!r}")
        if self._tracker is None:
            self._tracker = RimTracker(stereo_depth_noise_per_m(stereo))
        dt = FIRST_FRAME_DT_S if self._last_t_s is None else timestamp_s - self._last_t_s
        if not dt > 0.0:
            raise ValueError(
                f"timestamp_s must increase from frame to frame, got {timestamp_s!r} after "
                f"{self._last_t_s!r} (reset() between runs)"
            )
        self._last_t_s = timestamp_s
        T_world_left = stereo.left.T_world_cam
        hint_cam = np.linalg.inv(T_world_left) @ hint
        tracking = self._tracker.state == "track" and self._tracker.last_T_cam_cart is not None
        expected = self._tracker.last_T_cam_cart if tracking else hint_cam
        margin = TRACK_REGION_MARGIN_M + (0.0 if tracking else ACQUIRE_RADIUS_M)
        grown = dataclasses.replace(
            cart,
            length_m=cart.length_m + 2.0 * (rim_top_width_m(cart) + margin),
            width_m=cart.width_m + 2.0 * (rim_top_width_m(cart) + margin),
        )
        T_cart_left = np.linalg.inv(expected)  # type: ignore[arg-type]
        window = sgbm_window(self.ipm.opening_mask(stereo, T_cart_left, grown), self.ipm.config)
        empty = IPMOutput(np.full(IPM_GRID_SHAPE, np.nan), None, "not_ready", timestamp_s)
        if window is None:
            return TrackedResult(StereoIPMResult(empty, "out_of_view", 0.0, 0), None, None)
        left_u8, right_u8 = check_u8(left_u8, "left_u8"), check_u8(right_u8, "right_u8")
        grey_left = as_grey(left_u8, "left_u8")
        left, right = grey_left[window], as_grey(right_u8[window], "right_u8")
        raw = self.ipm.config.matcher().compute(left, right)
        keep = np.zeros(grey_left.shape, dtype=bool)
        keep[window] = textured(left, self.ipm.min_texture_grey)
        points = rim_points(
            raw,
            stereo,
            (window[0].start, window[1].start),
            scale=1.0 / 16.0,
            first_column=blind_columns(self.ipm.config),
            keep=keep[window],
        )
        track = self._tracker.update(points, cart, hint_cam, dt, grey_left, stereo)
        if track.T_cam_cart is None:
            return TrackedResult(StereoIPMResult(empty, "cart_lost", 0.0, 0), track, None)
        believed = T_world_left @ track.T_cam_cart
        # The heightmap reads the tracker's disparity where its window holds the IPM's
        # (always, but where the fit moved the cart to the region's edge).
        result = self.ipm.analyse(
            left_u8,
            right_u8,
            stereo,
            believed,
            cart,
            timestamp_s,
            stream=stream,
            disparity=(raw, window),
        )
        return TrackedResult(result, track, believed)
