"""Settings of the fusion estimator of seed chapter 6 (:mod:`ipm_eval.fusion.estimator`):
the Eq. 6.5 gains, the perception rate, the Eq. 6.7-6.10 dwell, window and flow-fit
settings, each checked against its allowed range."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from scenes.constants import FILL_CELL_M
from scenes.fill_model import CELL_RANGE_M


def _range_error(name: str, allowed: str, value: object) -> ValueError:
    return ValueError(f"FusionConfig.{name} must be {allowed}, got {value!r}")


@dataclass(frozen=True)
class FusionConfig:
    """Gains, rates and windows of the fusion estimator (see
    :mod:`ipm_eval.fusion.estimator` for how each is used).

    Attributes
    ----------
    rate_hz:
        Nominal perception rate, Hz, in (0, 100] (seed section 5.2.1: 5 Hz).
    cell_m:
        Grain fill model cell, m, within :data:`scenes.fill_model.CELL_RANGE_M` (seed
        section 3.1.3: 8.5 cm).
    jostle_sigma_m:
        Jostling of the predictor, m/√s, >= 0; None takes the cart's.
    height_kp_per_s:
        Proportional gain kp of Eq. 6.5, 1/s, >= 0 (chosen: errors decay with a 2 s time
        constant).
    height_kd:
        Derivative gain kd of Eq. 6.5, dimensionless, >= 0 (chosen). kp / rate_hz + 2 kd
        must be < 1: the loop is then stable, its dominant mode decays without changing
        sign, and the alternating mode (root ≈ −kd) is small.
    dwell_s:
        Time the auger must stay at one place before a flow estimate is used, s, in
        (0, 600] (seed section 6.2.3: 10 s).
    dwell_radius_m:
        Boot movement in the cart's xy plane that still counts as one place, m, in
        [0, 5] (chosen: two Machine Sync nudges, 2 × 0.1524 m).
    impact_window_cells:
        (p, q) half-size of the impact neighbourhood of Eq. 6.7 in IPM cells along and
        across the cart, each in [0, 8] (chosen: 3 × 3 cells).
    confidence_half_samples:
        n₀ of the confidence r (samples at which r is half of ρ²), > 0 (chosen: 2 s at
        5 Hz).
    max_replay_points:
        Most model samples in the virtual unloading of Eq. 6.10, in [3, 1000] (chosen:
        cost).
    flow_bounds:
        (lo, hi) factors on the initial flow that bound the estimate, 0 < lo <= 1 <= hi
        <= 10 (chosen: 0.5, 2).
    probe_flow_m3s:
        Flow used for the virtual unloading when the flow in use is 0, m³/s, > 0 (chosen:
        the S790's 3.8 bu/s, rounded).
    flow_iterations:
        Fixed-point iterations of dH/dV at the flow it yields, in [1, 10] (chosen: 2; each
        is one virtual unloading).
    reinit_until_auger_on:
        Re-run the initial profile estimation on each active frame until the auger first
        turns on.
    """

    rate_hz: float = 5.0
    cell_m: float = FILL_CELL_M
    jostle_sigma_m: float | None = None
    height_kp_per_s: float = 0.5
    height_kd: float = 0.02
    dwell_s: float = 10.0
    dwell_radius_m: float = 0.3048
    impact_window_cells: tuple[int, int] = (1, 1)
    confidence_half_samples: float = 10.0
    max_replay_points: int = 20
    flow_bounds: tuple[float, float] = (0.5, 2.0)
    probe_flow_m3s: float = 0.13
    flow_iterations: int = 2
    reinit_until_auger_on: bool = True

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("impact_window_cells", "flow_bounds", "jostle_sigma_m"):
                continue
            if f.name in ("reinit_until_auger_on",):
                if not isinstance(v, bool):
                    raise _range_error(f.name, "a bool", v)
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise _range_error(f.name, "a finite number", v)
        _in(self, "rate_hz", self.rate_hz, 0.0, 100.0, lo_open=True, unit="Hz")
        _in(self, "cell_m", self.cell_m, CELL_RANGE_M[0], CELL_RANGE_M[1], unit="m")
        if self.jostle_sigma_m is not None:
            js = self.jostle_sigma_m
            if isinstance(js, bool) or not isinstance(js, int | float) or not math.isfinite(js):
                raise _range_error("jostle_sigma_m", "None or a finite number", js)
            _in(self, "jostle_sigma_m", self.jostle_sigma_m, 0.0, 1.0, unit="m/√s")
        _in(self, "height_kp_per_s", self.height_kp_per_s, 0.0, math.inf, unit="1/s")
        _in(self, "height_kd", self.height_kd, 0.0, math.inf)
        loop = self.height_kp_per_s / self.rate_hz + 2.0 * self.height_kd
        if not loop < 1.0:
            raise _range_error(
                "height_kp_per_s / rate_hz + 2 height_kd", "< 1 (stable, no sign flips)", loop
            )
        _in(self, "dwell_s", self.dwell_s, 0.0, 600.0, lo_open=True, unit="s")
        _in(self, "dwell_radius_m", self.dwell_radius_m, 0.0, 5.0, unit="m")
        _in(self, "confidence_half_samples", self.confidence_half_samples, 0.0, 1e6, lo_open=True)
        if not isinstance(self.max_replay_points, int) or not 3 <= self.max_replay_points <= 1000:
            raise _range_error("max_replay_points", "an int in [3, 1000]", self.max_replay_points)
        if not isinstance(self.flow_iterations, int) or not 1 <= self.flow_iterations <= 10:
            raise _range_error("flow_iterations", "an int in [1, 10]", self.flow_iterations)
        _in(self, "probe_flow_m3s", self.probe_flow_m3s, 0.0, 10.0, lo_open=True, unit="m³/s")
        win = self.impact_window_cells
        if (
            not isinstance(win, tuple)
            or len(win) != 2
            or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 8 for c in win)
        ):
            raise _range_error("impact_window_cells", "(p, q), two ints in [0, 8] cells", win)
        fb = self.flow_bounds
        try:
            lo, hi = (float(b) for b in fb)
        except (TypeError, ValueError):
            raise _range_error("flow_bounds", "(lo, hi), 0 < lo <= 1 <= hi <= 10", fb) from None
        if not (0.0 < lo <= 1.0 <= hi <= 10.0):
            raise _range_error("flow_bounds", "(lo, hi), 0 < lo <= 1 <= hi <= 10", fb)

    @property
    def period_s(self) -> float:
        """Nominal perception period, s."""
        return 1.0 / self.rate_hz


def _in(
    cfg: FusionConfig,
    name: str,
    value: float,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    unit: str = "",
) -> None:
    ok = (lo < value if lo_open else lo <= value) and value <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise _range_error(name, f"in {left}{lo}, {hi}] {unit}".rstrip(), value)
