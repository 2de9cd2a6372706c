"""An example of a user's perception in the closed loop: ``--perception
plugin:ipm_eval.example_plugin:make``.

A plug-in is any importable module with a factory ``make(scenario)`` that returns an
object with

* ``sensors``: what the loop must produce for it each tick — any of ``"stereo"`` (a
  formed, rectified stereo pair: ``frame.stereo.left`` / ``.right`` uint8 RGB and
  ``frame.stereo.rig`` with ``K``, baseline and pose) and ``"lidar"`` (``frame.
  lidar_points_cart``, (n, 3) m);
* ``observe(frame) -> IPMOutput``: the 32 × 18 message (heights m relative to the near
  rim, NaN where unseen, impact cell, status ``active`` / ``not_ready``, timestamp).

``frame`` also carries what the real IPM receives over Ethernet: ``t_s``, ``cart``,
``stream`` (boot position, exit velocity, auger on) and ``hint_T_world_cart``, the cart
pose the GNSS pair gives (seed Eq. 5.1-5.4; blind to the cart's swing on its hitch, its
pitch and roll). ``frame.stereo.rig`` is the rig as calibrated (the mount with the auger
at rest and the scenario's ``calibration_error``), not the true camera pose. The true cart
pose is privileged: a plug-in gets it (``frame.privileged_T_world_cart``) only by naming
``"true_cart_pose"`` in its ``sensors``, which no real IPM could.
``grainsim loop`` calls the factory once per run, with the scenario as the run uses it;
the optional ``reset()``, ``name`` and ``stereo_window`` are in
:mod:`ipm_eval.perception.sources`.

This one runs the reference stereo IPM, which finds the cart itself from the hint
(:class:`ipm_eval.perception.sources.StereoPerception`; its rim tracker needs images of
640 × 360 or more), and fills each unseen cell with the nearest seen cell of its row (a
user's post-processing), so the controller sees whole rows. It keeps the track between
frames, so it passes the loop's ``reset()`` on.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ipm_eval.perception.ipm_output import IPMOutput
from ipm_eval.perception.sources import PerceptionFrame, StereoPerception


class RowFilledStereo:
    """The reference stereo IPM with unseen cells filled along their row."""

    sensors: tuple[str, ...] = ("stereo",)

    def __init__(self) -> None:
        self._stereo = StereoPerception()

    def reset(self) -> None:
        """A new run: forget the track."""
        self._stereo.reset()

    def observe(self, frame: PerceptionFrame) -> IPMOutput:
        out = self._stereo.observe(frame)
        if out.status != "active":
            return out
        return IPMOutput(fill_rows(out.heights_m), out.impact_cell, out.status, out.timestamp_s)


def fill_rows(heights_m: np.ndarray) -> np.ndarray:
    """(32, 18) float heights with each NaN replaced by the nearest finite cell of its row
    (i fixed, along j; ties to the lower j); rows with no finite cell stay NaN."""
    h = np.asarray(heights_m, dtype=np.float64).copy()
    for i in range(h.shape[0]):
        seen = np.flatnonzero(np.isfinite(h[i]))
        if len(seen) == 0 or len(seen) == h.shape[1]:
            continue
        j = np.arange(h.shape[1])
        nearest = seen[np.argmin(np.abs(j[:, None] - seen[None, :]), axis=1)]
        h[i] = h[i, nearest]
    return h


def make(scenario: Any) -> RowFilledStereo:
    """The factory the loop calls with the scenario."""
    return RowFilledStereo()
