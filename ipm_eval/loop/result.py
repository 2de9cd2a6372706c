"""What a closed-loop run leaves: each tick's record, the per-tick series, the run's
metrics, the final profiles, and how they are written (``metrics.json``, ``series.csv``,
the figures of :mod:`ipm_eval.loop.figures`)."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ipm_eval.control.fill_strategy import row_metrics
from ipm_eval.control.unloading import UnloadingCommand, strategy_config
from ipm_eval.metrics.records import csv_cell, json_ready
from ipm_eval.perception.ipm_output import IPMOutput
from scenes.constants import BUSHEL_M3
from scenes.heightmap import IPM_GRID_SHAPE
from scenes.scenario import Scenario

#: Columns of ``series.csv`` (one row per perception tick).
SERIES_COLUMNS = (
    "t_s",
    "boot_x_m",
    "boot_x_measured_m",
    "desired_x_m",
    "commanded_x_m",
    "auger_on",
    "reason",
    "row",
    "status",
    "mae_camera_m",
    "mae_model_only_m",
    "mae_fusion_m",
    "in_cart_bu",
    "spilled_bu",
    "ipm_reason",
    "rim_translation_error_m",
    "rim_yaw_error_deg",
)


@dataclass
class LoopResult:
    """One closed-loop run: ``series`` (column → list, :data:`SERIES_COLUMNS`),
    ``metrics`` (what ``metrics.json`` holds), the seed, and the final profiles for the
    figures ((32, 18) m rim-relative: truth, camera, fusion, model-only; None where a
    source was not run)."""

    scenario: str
    perception: str
    seed: int
    series: dict[str, list[Any]]
    metrics: dict[str, Any]
    profiles: dict[str, np.ndarray | None] = field(default_factory=dict)

    def write(self, out: Path) -> list[Path]:
        """Write ``metrics.json``, ``series.csv`` and the figures into ``out``."""
        out.mkdir(parents=True, exist_ok=True)
        written = []
        path = out / "metrics.json"
        path.write_text(json.dumps(json_ready(self.metrics), indent=2) + "\n", encoding="utf-8")
        written.append(path)
        path = out / "series.csv"
        with path.open("w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(SERIES_COLUMNS)
            n = len(self.series["t_s"])
            for k in range(n):
                writer.writerow([csv_cell(self.series[c][k], 6) for c in SERIES_COLUMNS])
        written.append(path)
        from ipm_eval.loop.figures import write_figures

        written += write_figures(out, self)
        return written


def _stats(values: list[float]) -> dict[str, float] | None:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return None
    return {"mean": float(np.mean(finite)), "max": float(np.max(finite)), "final": finite[-1]}


def run_metrics(
    s: Scenario,
    model: Any,
    initial_m3: float,
    series: dict[str, list[Any]],
    auto_stops: int,
    impact_column: float,
    wall_s: float,
    fused: bool,
) -> dict[str, Any]:
    cart = s.cart
    config = strategy_config(s)
    n_rows = config.rows_for(cart)
    truth = model.heightmap.to_ipm_grid(cart.length_m, cart.width_m)
    rel = np.where(truth.valid, truth.z.astype(np.float64) - cart.rim_z_m, np.nan)
    tan = math.tan(math.radians(s.grain.angle_of_repose_deg))
    cell_w = cart.width_m / IPM_GRID_SHAPE[1]
    edge = row_metrics(
        rel, n_rows, "edge", impact_column=impact_column, cell_width_m=cell_w, tan_repose=tan
    )
    duration = float(series["t_s"][-1]) if series["t_s"] else 0.0
    mae = {
        "camera": _stats(series["mae_camera_m"]),
        "model_only": _stats(series["mae_model_only_m"]) if fused else None,
        "fusion": _stats(series["mae_fusion_m"]) if fused else None,
    }
    return {
        "scenario": s.name,
        "seed": s.seed,
        "strategy": s.controller.strategy,
        "movement": s.controller.movement,
        "fill": [
            {"row": i, "edge_height_m": float(edge[i]), "target_m": s.controller.target_m}
            for i in range(n_rows)
        ],
        "bushels_loaded": (model.grain_volume_m3 - initial_m3) / BUSHEL_M3,
        "spilled_bu": model.spilled_m3 / BUSHEL_M3,
        "auto_stops": auto_stops,
        "duration_s": duration,
        "wall_s": wall_s,
        "realtime_factor": duration / wall_s if wall_s > 0 else math.inf,
        "mae_m": mae,
        "not_ready_share": float(np.mean([st != "active" for st in series["status"]])),
        "tracking": tracking_metrics(series),
    }


def tracking_metrics(series: dict[str, list[Any]]) -> dict[str, Any] | None:
    """How a perception that tracks the cart kept it over a run (None for one that does
    not: no tick has a rim pose error and none was ``cart_lost``): over the ticks outside
    scheduled outages, :func:`ipm_eval.metrics.tracking.tracking_summary` (tracking share,
    ``cart_lost`` rate, time to the first pose, lost episodes and their durations) and the
    rim pose error's mean and max over the ticks with a pose."""
    from ipm_eval.metrics.tracking import tracking_summary

    keep = [k for k, why in enumerate(series["ipm_reason"]) if why != "outage"]
    moved = np.asarray([series["rim_translation_error_m"][k] for k in keep], dtype=np.float64)
    yaw = np.asarray([series["rim_yaw_error_deg"][k] for k in keep], dtype=np.float64)
    reasons = [series["ipm_reason"][k] for k in keep]
    has_pose = np.isfinite(moved)
    if not has_pose.any() and "cart_lost" not in reasons:
        return None
    summary = tracking_summary([series["t_s"][k] for k in keep], list(has_pose), reasons)
    out = dataclasses.asdict(summary)
    out["lost_durations_s"] = list(summary.lost_durations_s)
    out["rim_translation_error_m"] = _stats(list(moved[has_pose]))
    out["rim_yaw_error_deg"] = _stats(list(yaw[has_pose]))
    return out


@dataclass(frozen=True, eq=False)
class TickRecord:
    """One perception tick of the loop, as :meth:`ClosedLoop.reset` and
    :meth:`ClosedLoop.step` return it.

    Attributes
    ----------
    k:
        Tick index (0 at t = 0).
    t_s:
        Time, s (k / rate).
    status:
        The IPM message's status, ``"active"`` or ``"not_ready"``.
    auger_on:
        The auger as commanded at this tick: it runs so until the next one.
    reason:
        Why (the fill command's ``reason``: ``"filling"``, ``"cart_full"``,
        ``"near_edge"``, ``"travelling"``, ``"perception_lost"``, or an injected
        controller's own).
    row:
        The row the boot is sent to (0 = back); None when the cart is full.
    desired_x_m:
        The desired boot x, cart frame, m.
    commanded_x_m:
        The boot x at the position the movement controls believe they commanded, cart
        frame, m (NaN when the controller does not say).
    nudges:
        Machine Sync nudges sent at this tick, + = tractor forward.
    boot_x_m:
        The boot's true x, cart frame, m.
    boot_x_measured_m:
        The boot's x as GNSS measures it, cart frame, m (what the controller got).
    mae_camera_m, mae_model_only_m, mae_fusion_m:
        Eq. 6.11 MAE around the true impact cell of the last active message, the
        model-only predictor and the fusion estimate, m; NaN where there is none.
    in_cart_bu, spilled_bu:
        Grain in the cart and spilled so far, bu (before the plant advances).
    ipm_reason:
        Why the perception answered as it did, when it says (a perception with
        ``last_reason``: the reference stereo IPM's ``ok``, ``cart_lost``, ``out_of_view``,
        ...); ``outage`` in a scheduled outage; empty otherwise.
    rim_translation_error_m, rim_yaw_error_deg:
        The error of the cart pose the perception believes (one with ``last_T_cam_cart``,
        the tracking stereo IPM) against the true cart pose in the true left camera's
        frame (:func:`ipm_eval.metrics.tracking.rim_pose_error`); NaN without a pose.
    observation:
        The IPM message of the tick.
    command:
        The controller's answer.
    """

    k: int
    t_s: float
    status: str
    auger_on: bool
    reason: str
    row: int | None
    desired_x_m: float
    commanded_x_m: float
    nudges: int
    boot_x_m: float
    boot_x_measured_m: float
    mae_camera_m: float
    mae_model_only_m: float
    mae_fusion_m: float
    in_cart_bu: float
    spilled_bu: float
    observation: IPMOutput
    command: UnloadingCommand
    ipm_reason: str = ""
    rim_translation_error_m: float = math.nan
    rim_yaw_error_deg: float = math.nan

    def series_row(self) -> dict[str, Any]:
        """The tick's row of ``series.csv`` (column → value, :data:`SERIES_COLUMNS`)."""
        return {
            "t_s": round(self.t_s, 6),
            "boot_x_m": self.boot_x_m,
            "boot_x_measured_m": self.boot_x_measured_m,
            "desired_x_m": self.desired_x_m,
            "commanded_x_m": self.commanded_x_m,
            "auger_on": int(self.auger_on),
            "reason": self.reason,
            "row": "" if self.row is None else self.row,
            "status": self.status,
            "mae_camera_m": self.mae_camera_m,
            "mae_model_only_m": self.mae_model_only_m,
            "mae_fusion_m": self.mae_fusion_m,
            "in_cart_bu": self.in_cart_bu,
            "spilled_bu": self.spilled_bu,
            "ipm_reason": self.ipm_reason,
            "rim_translation_error_m": self.rim_translation_error_m,
            "rim_yaw_error_deg": self.rim_yaw_error_deg,
        }
