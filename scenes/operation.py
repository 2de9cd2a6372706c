"""How a scenario is operated in the closed loop: the unloading controller's settings and
the perception that feeds it. Plain data; ``ipm_eval`` turns it into controllers."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from scenes.specs import bounds

#: Perception sources of the closed loop (``plugin:module:factory`` is also accepted).
PERCEPTION_SOURCES = (
    "ground_truth",
    "lidar_benchmark",
    "stereo",
    "stereo+fusion",
    "stereo_given_pose",
    "stereo_given_pose+fusion",
)


@dataclass(frozen=True)
class ControllerSpec:
    """The unloading controller (seed chapter 4, section 5.2.2).

    ``strategy``: F2B, B2F, F2B2F or M2B2F (middle-to-back-to-front, section 5.2.3).
    ``target_m``: desired fill level relative to the near rim (negative = below it).
    ``first_pass_drop_m``: the first pass of two-pass strategies fills to ``target_m``
    minus this. ``metric``: row fullness by ``mean`` height (Eq. 4.1) or ``edge`` height
    (Eq. 5.6-5.7). ``rows``: number of rows, or 0 to use ``row_length_m``.
    ``movement``: ``open_loop`` nudge handler or ``closed_loop`` H∞ (section 4.1.2).
    ``machine_sync``: the plant variant (scenes.machine_sync). ``travel_tolerance_rows``:
    the auger is off while the boot is farther than this many rows from the desired row
    (seed 5.2.3, scenario C: it is switched on once the boot has arrived); 0 = never off
    for travel. ``full_hysteresis_m``: a full row turns not full again only this far
    below the target (0 = Eq. 4.1 at every update). ``start_x_m``: the boot's
    cart-frame x when the loop starts; NaN = the scenario's first unload waypoint.
    """

    strategy: Literal["F2B", "B2F", "F2B2F", "M2B2F"] = "F2B"
    target_m: float = field(default=-0.3, metadata=bounds(-6.0, 2.0, unit="m"))
    first_pass_drop_m: float = field(default=0.25, metadata=bounds(0.0, 6.0, unit="m"))
    metric: Literal["mean", "edge"] = "edge"
    rows: int = field(default=9, metadata=bounds(0, 32))
    row_length_m: float = field(default=0.0, metadata=bounds(0.0, 30.0, unit="m"))
    movement: Literal["open_loop", "closed_loop"] = "closed_loop"
    machine_sync: Literal["ivt3", "pst1", "pst2"] = "ivt3"
    edge_margin_m: float = field(default=0.3, metadata=bounds(0.0, 15.0, unit="m"))
    perception_timeout_s: float = field(default=5.0, metadata=bounds(0.0, 3600.0, unit="s"))
    travel_tolerance_rows: float = field(default=1.0, metadata=bounds(0.0, 32.0))
    full_hysteresis_m: float = field(default=0.05, metadata=bounds(0.0, 6.0, unit="m"))
    start_x_m: float = math.nan

    def __post_init__(self) -> None:
        if self.rows == 0 and self.row_length_m <= 0.0:
            raise ValueError("rows = 0 needs row_length_m > 0 m (or give rows >= 3)")
        if 0 < self.rows < 3:
            raise ValueError(
                f"rows must be 0 or >= 3 (first and last are always full), got {self.rows}"
            )


@dataclass(frozen=True)
class PerceptionSpec:
    """The perception in the loop.

    ``source``: one of :data:`PERCEPTION_SOURCES` or ``plugin:module:factory``.
    ``camera`` / ``lidar``: the scenario sensors it uses. ``rate_hz``: perception and
    control rate (seed 5.2.1: 5 Hz). ``outages``: (start_s, end_s) windows in which the
    IPM reports ``not_ready`` whatever it sees. ``flow_estimate_bias``: relative error of
    the initial flow estimate fusion and the model-only predictor start from (section
    6.3.2: 0.15). ``mae_window``: (p, q) half-sizes of the Eq. 6.11 window, cells.
    """

    source: str = "stereo+fusion"
    camera: str = "ipm"
    lidar: str = "benchmark"
    rate_hz: float = field(default=5.0, metadata=bounds(0.1, 100.0, unit="Hz"))
    outages: tuple[tuple[float, float], ...] = ()
    flow_estimate_bias: float = field(default=0.0, metadata=bounds(-0.9, 5.0))
    mae_window: tuple[int, int] = (3, 3)

    def __post_init__(self) -> None:
        if self.source not in PERCEPTION_SOURCES and not _is_plugin(self.source):
            raise ValueError(
                f"source must be one of {', '.join(PERCEPTION_SOURCES)} or "
                f"plugin:module:factory, got {self.source!r}"
            )
        for start, end in self.outages:
            if not (math.isfinite(start) and math.isfinite(end) and 0.0 <= start < end):
                raise ValueError(
                    f"outages must be (start_s, end_s) with 0 <= start_s < end_s, got "
                    f"({start!r}, {end!r})"
                )
        p, q = self.mae_window
        if not (0 <= p <= 32 and 0 <= q <= 32):
            raise ValueError(
                f"mae_window must be two cell counts in [0, 32], got {self.mae_window}"
            )

    def in_outage(self, t_s: float) -> bool:
        """Whether ``t_s`` falls in an outage window (half-open [start, end))."""
        return any(start <= t_s < end for start, end in self.outages)


def _is_plugin(source: str) -> bool:
    parts = source.split(":")
    return len(parts) == 3 and parts[0] == "plugin" and all(parts[1:])
