"""Open-loop unloads: an auger path over time, and running a fill model along it."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from scenes.constants import BUSHEL_M3
from scenes.fill_model import GrainFillModel
from scenes.specs import SpecError, bounds


@dataclass(frozen=True)
class AugerPath:
    """Where the auger boot is over the cart and how much it pours, over time.

    ``waypoints`` are (t_s, x_m) pairs: the boot's cart-frame x, linearly interpolated in
    time and held constant beyond the ends. The boot stays at cart-frame ``boot_y_m``; its
    height is the combine's (``CombineSpec.boot_height_m``). The auger pours
    ``flow_bu_s`` from ``start_s`` to ``stop_s`` (``start_s`` <= ``stop_s``).
    """

    waypoints: tuple[tuple[float, float], ...] = ((0.0, 2.5), (250.0, 2.5), (384.0, -3.5))
    boot_y_m: float = field(default=-1.0, metadata=bounds(-10.0, 10.0, unit="m"))
    flow_bu_s: float = field(default=3.8, metadata=bounds(0.0, 50.0, unit="bu/s"))
    start_s: float = field(default=0.0, metadata=bounds(0.0, 1e6, unit="s"))
    stop_s: float = field(default=384.0, metadata=bounds(0.0, 1e6, unit="s"))

    def __post_init__(self) -> None:
        times = [w[0] for w in self.waypoints]
        if not self.waypoints or any(b < a for a, b in itertools.pairwise(times)):
            raise ValueError(
                f"waypoints must be a non-empty list of (t_s, x_m) with t_s non-decreasing, "
                f"got {self.waypoints!r}"
            )
        if self.start_s > self.stop_s:
            raise SpecError(
                "start_s",
                self.start_s,
                f"must not be after stop_s = {self.stop_s:g} s (the auger pours from "
                "start_s to stop_s)",
                related=("stop_s",),
            )

    def boot_xy_m(self, t_s: float) -> tuple[float, float]:
        """Cart-frame boot (x, y) at time ``t_s``, m."""
        ts = np.array([w[0] for w in self.waypoints])
        xs = np.array([w[1] for w in self.waypoints])
        return (float(np.interp(t_s, ts, xs)), self.boot_y_m)

    def boot_x_rate_mps(self, t_s: float) -> float:
        """d/dt of the boot's cart-frame x at ``t_s``, m/s (the slope of the waypoint
        segment ``t_s`` is in; 0 outside the waypoints and at a waypoint itself)."""
        w = self.waypoints
        for (t0, x0), (t1, x1) in itertools.pairwise(w):
            if t0 < t_s < t1:
                return (x1 - x0) / (t1 - t0)
        return 0.0

    def boot_xyz_m(self, t_s: float, boot_z_m: float) -> tuple[float, float, float]:
        """Cart-frame boot position at time ``t_s`` for a boot ``boot_z_m`` above the
        lowest floor point, m."""
        x, y = self.boot_xy_m(t_s)
        return (x, y, boot_z_m)

    def flow_m3s(self, t_s: float) -> float:
        """Auger flow at time ``t_s``, m³/s (the pour covers [start_s, stop_s))."""
        return self.flow_bu_s * BUSHEL_M3 if self.start_s <= t_s < self.stop_s else 0.0


@dataclass(frozen=True, eq=False)
class UnloadResult:
    """Time series of an open-loop unload.

    Attributes: ``t_s`` (n,) float64 s at the end of each step; ``poured_m3``,
    ``in_cart_m3`` and ``spilled_m3`` (n,) float64 cumulative m³; ``impact_xy_m``
    (n, 2) float64 cart-frame m.
    """

    t_s: np.ndarray
    poured_m3: np.ndarray
    in_cart_m3: np.ndarray
    spilled_m3: np.ndarray
    impact_xy_m: np.ndarray


def simulate_unload(
    model: GrainFillModel,
    path: AugerPath,
    dt_s: float,
    duration_s: float | None = None,
    *,
    boot_z_m: float,
) -> UnloadResult:
    """Step ``model`` along ``path`` with a fixed ``dt_s`` for ``duration_s`` (default:
    until the auger stops), the boot ``boot_z_m`` above the lowest floor point. Each step
    pours at the boot position and flow at its start."""
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be a finite time step > 0 s, got {dt_s!r}")
    end = path.stop_s if duration_s is None else duration_s
    if not (math.isfinite(end) and end >= 0.0):
        raise ValueError(f"duration_s must be finite and >= 0 s, got {duration_s!r}")
    n = max(0, round(end / dt_s))
    t = np.empty(n)
    poured = np.empty(n)
    in_cart = np.empty(n)
    spilled = np.empty(n)
    impact = np.empty((n, 2))
    for k in range(n):
        t0 = k * dt_s
        result = model.step(path.boot_xyz_m(t0, boot_z_m), path.flow_m3s(t0), dt_s)
        t[k] = t0 + dt_s
        poured[k] = model.poured_m3
        in_cart[k] = model.grain_volume_m3
        spilled[k] = model.spilled_m3
        impact[k] = result.impact_xy_m
    return UnloadResult(t, poured, in_cart, spilled, impact)
