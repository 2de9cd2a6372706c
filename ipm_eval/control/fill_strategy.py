"""Fill strategy: where the auger boot should be and whether the auger runs (seed 4.1.1,
5.2.2, 5.2.3).

The cart's inside length is split into R equal rows along x (``n_rows``, or
``row_length_m`` → R = round(L / row length)); IPM cell i (32 along x, i = 0 at the back,
x = −L/2) belongs to the row holding its centre. Each row's fullness metric is

* ``"mean"``: the mean seen height of the row (Eq. 4.1), or
* ``"edge"``: the estimated grain height next to the near rim (Eq. 5.6-5.7),
  ``h_edge,i = mean_j (h_ij − ĥ_j)`` with ``ĥ_j = (j_impact − |j − j_impact|) d tan θ``,
  over the row's seen cells; j is the 0-based column (j = 0 the column along the near rim,
  so ĥ_0 = 0 and h_edge is the height predicted for that column), d = W / 18.

A row is full when its metric is strictly above the target (Eq. 4.1), and once full it
stays full until its metric falls ``full_hysteresis_m`` below the target: without it an
estimate that settles at the target (a row the boot has left is not seen being filled any
more) flips the row full / not full from one update to the next and sends the boot back
and forth, the auger off while it travels. The first and last rows are always full
(Eq. 4.1, against spillage over the end walls), so no strategy sends the boot to them and
they are not filled to the target: an end row holds the grain that runs into it off its
neighbour's pile. Grain at rest is nowhere steeper than its angle of repose, so on the true
surface, rows seen in full, an end row ends no lower than its neighbour's metric less
tan θ times the distance between the two rows' centres (0.25 m for 0.6 m rows of corn at
23°). Strategies (seed 4.1.1, 5.2.3):

* ``"F2B"``: first not-full row from the front (+x); ``"B2F"``: from the back.
* ``"F2B2F"``: F2B with the lower ``first_pass_target_m``, then B2F with the target.
* ``"M2B2F"``: from the middle row toward the back with the lower first-pass target,
  then B2F with the target (scenario B: −0.55 m then −0.3 m).

A two-pass strategy switches pass when no row is left in the first pass, and never goes
back. The desired boot x is the centre of the chosen row. The auger is off when the cart is
full, when the boot is within ``edge_margin_m`` of the front or back wall, before the first
valid perception, and when perception has been lost for more than
``perception_timeout_s`` — unless the caller's heights come from fusion, which keeps
estimating through the loss.

Sensor down time (Eq. 5.8): while perception is lost, each row's metric is extrapolated
from its last valid value at the rate it had over the last ``rate_window_s`` of valid
updates (the time average of its rate: (h_last − h_first) / (t_last − t_first)).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np

from scenes.heightmap import IPM_GRID_SHAPE
from scenes.specs import CartSpec

Strategy = Literal["F2B", "B2F", "F2B2F", "M2B2F"]
Metric = Literal["mean", "edge"]
STRATEGIES: tuple[str, ...] = ("F2B", "B2F", "F2B2F", "M2B2F")
METRICS: tuple[str, ...] = ("mean", "edge")

#: Default first-pass target below the final target, m (seed 5.2.3 scenario B: −0.55 m
#: first pass for a −0.3 m target).
FIRST_PASS_DROP_M = 0.25

#: A full row turns not full again only this far below its target, m (chosen: one IPM
#: height step, ipm_eval.perception.ipm_output.HEIGHT_STEP_M).
FULL_HYSTERESIS_M = 0.05

#: Allowed targets, m relative to the near rim (chosen: a cart is at most 6 m deep, see
#: CartSpec.depth_m, and grain heaped 2 m above the rim is beyond any cart).
TARGET_RANGE_M = (-6.0, 2.0)


@dataclass(frozen=True)
class FillStrategyConfig:
    """Operator settings of the fill strategy.

    Attributes
    ----------
    strategy : ``"F2B"``, ``"B2F"``, ``"F2B2F"`` or ``"M2B2F"``.
    target_m : desired fill level h_des, m relative to the near rim (−0.3 in 5.2.3).
    first_pass_target_m : first-pass level of F2B2F / M2B2F, m, <= ``target_m``;
        None = ``target_m − 0.25`` (seed 5.2.3).
    metric : ``"mean"`` (Eq. 4.1) or ``"edge"`` (Eq. 5.6-5.7).
    n_rows : number of rows R, >= 3 (seed 4.2: 9); or None when ``row_length_m`` is set.
    row_length_m : nominal row length, m (seed 5.2.3: 0.6); R = round(L / row length).
    edge_margin_m : auger off when the boot is closer than this to the front or back
        wall, m, >= 0 (chosen default: 0.3 m, half a 0.6 m row).
    perception_timeout_s : auger off after perception has been lost this long, s, > 0
        (chosen default: 5 s).
    rate_window_s : window of the Eq. 5.8 rate average, s, > 0 (chosen default: 5 s).
    angle_of_repose_deg : θ of Eq. 5.7, deg, in (0, 89] (shelled corn: 23°).
    default_impact_column : j_impact used before any impact cell is reported
        (chosen: 8.5, the centre of 18 columns; the boot is kept centred, seed 4.1.1).
    travel_tolerance_rows : auger off while the boot is more than this many row lengths
        from the desired row's centre (seed 5.2.3, scenario C: the auger is switched on
        once the boot has reached the row); a move to the next row keeps it on. None =
        the auger pours while travelling (default; the closed loop's scenarios set 1).
    full_hysteresis_m : a full row turns not full again only below target − this, m,
        >= 0 (chosen default: 0.05 m, one IPM height step; 0 = Eq. 4.1 at every update).
    """

    strategy: Strategy = "F2B"
    target_m: float = -0.3
    first_pass_target_m: float | None = None
    metric: Metric = "edge"
    n_rows: int | None = 9
    row_length_m: float | None = None
    edge_margin_m: float = 0.3
    perception_timeout_s: float = 5.0
    rate_window_s: float = 5.0
    angle_of_repose_deg: float = 23.0
    default_impact_column: float = 8.5
    travel_tolerance_rows: float | None = None
    full_hysteresis_m: float = FULL_HYSTERESIS_M

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"`strategy` must be one of {STRATEGIES}, got {self.strategy!r}")
        if self.metric not in METRICS:
            raise ValueError(f"`metric` must be one of {METRICS}, got {self.metric!r}")
        lo, hi = TARGET_RANGE_M
        _check_range("target_m", self.target_m, lo, hi)
        if self.first_pass_target_m is not None:
            _check_range("first_pass_target_m", self.first_pass_target_m, lo, self.target_m)
        if (self.n_rows is None) == (self.row_length_m is None):
            raise ValueError(
                "exactly one of `n_rows` and `row_length_m` must be set, got "
                f"n_rows={self.n_rows!r}, row_length_m={self.row_length_m!r}"
            )
        if self.n_rows is not None and (
            isinstance(self.n_rows, bool) or not isinstance(self.n_rows, int) or self.n_rows < 3
        ):
            raise ValueError(f"`n_rows` must be an integer >= 3, got {self.n_rows!r}")
        if self.row_length_m is not None:
            _check_range("row_length_m", self.row_length_m, 0.05, 30.0)
        _check_range("edge_margin_m", self.edge_margin_m, 0.0, 15.0)
        _check_range("perception_timeout_s", self.perception_timeout_s, 0.0, 3600.0, lo_open=True)
        _check_range("rate_window_s", self.rate_window_s, 0.0, 3600.0, lo_open=True)
        if self.travel_tolerance_rows is not None:
            _check_range("travel_tolerance_rows", self.travel_tolerance_rows, 0.0, 32.0)
        _check_range("full_hysteresis_m", self.full_hysteresis_m, 0.0, 6.0)
        _check_range("angle_of_repose_deg", self.angle_of_repose_deg, 0.0, 89.0, lo_open=True)
        _check_range(
            "default_impact_column", self.default_impact_column, 0.0, IPM_GRID_SHAPE[1] - 1
        )

    @property
    def first_pass_m(self) -> float:
        """First-pass target, m."""
        if self.first_pass_target_m is not None:
            return float(self.first_pass_target_m)
        return self.target_m - FIRST_PASS_DROP_M

    def rows_for(self, cart: CartSpec) -> int:
        """Number of rows R for ``cart`` (>= 3)."""
        if self.n_rows is not None:
            return self.n_rows
        assert self.row_length_m is not None
        r = max(3, round(cart.length_m / self.row_length_m))
        if r > IPM_GRID_SHAPE[0]:
            raise ValueError(
                f"`row_length_m` gives {r} rows for a {cart.length_m} m cart; at most "
                f"{IPM_GRID_SHAPE[0]} (one IPM cell each) are allowed, got {self.row_length_m!r}"
            )
        return r


@dataclass(frozen=True)
class FillCommand:
    """The fill strategy's output at one update.

    Attributes
    ----------
    auger_on : run the auger.
    desired_x_cart_m : desired boot x in the cart frame, m (centre of ``row``; when the
        cart is full, the last desired x, or the boot's x if there never was one).
    row : chosen row (0 = back), None when the cart is full.
    rows_full : (R,) fullness per row (True = full), back to front, against the current
        pass's target.
    row_heights_m : (R,) the fullness metric per row, m relative to the near rim
        (Eq. 4.1 mean or Eq. 5.6 edge height; extrapolated by Eq. 5.8 during a loss); NaN
        for a row never seen.
    phase : 1 = first pass, 2 = second pass (single-pass strategies: always 1).
    extrapolated : the metrics came from Eq. 5.8, not from this update's heights.
    reason : ``"filling"``, ``"cart_full"``, ``"near_edge"``, ``"travelling"`` or
        ``"perception_lost"``.
    """

    auger_on: bool
    desired_x_cart_m: float
    row: int | None
    rows_full: tuple[bool, ...]
    row_heights_m: tuple[float, ...]
    phase: int
    extrapolated: bool
    reason: str


def row_of_cells(n_rows: int, n_cells: int = IPM_GRID_SHAPE[0]) -> np.ndarray:
    """(n_cells,) int64: the row holding each IPM cell's centre (0 = back)."""
    return np.floor((np.arange(n_cells) + 0.5) * n_rows / n_cells).astype(np.int64)


def shape_heights(impact_column: float, cell_width_m: float, tan_repose: float) -> np.ndarray:
    """Eq. 5.7: (18,) float64, theoretical height of column j above the edge column, m."""
    j = np.arange(IPM_GRID_SHAPE[1], dtype=np.float64)
    return (impact_column - np.abs(j - impact_column)) * cell_width_m * tan_repose


def row_metrics(
    heights_m: np.ndarray,
    n_rows: int,
    metric: Metric,
    *,
    impact_column: float,
    cell_width_m: float,
    tan_repose: float,
) -> np.ndarray:
    """Fullness metric per row.

    Parameters
    ----------
    heights_m : (32, 18) float, m relative to the near rim, NaN = unseen (IPMOutput).
    n_rows : R.
    metric : ``"mean"`` (Eq. 4.1) or ``"edge"`` (Eq. 5.6 with Eq. 5.7 shape).
    impact_column, cell_width_m, tan_repose : j_impact, d (m) and tan θ of Eq. 5.7.

    Returns
    -------
    (R,) float64, m; NaN for a row with no seen cell.
    """
    h = np.asarray(heights_m, dtype=np.float64)
    if h.shape != IPM_GRID_SHAPE:
        raise ValueError(f"`heights_m` must have shape {IPM_GRID_SHAPE}, got {h.shape}")
    if metric == "edge":
        h = h - shape_heights(impact_column, cell_width_m, tan_repose)[None, :]
    rows = row_of_cells(n_rows)
    seen = np.isfinite(h)
    sums = np.zeros(n_rows)
    counts = np.zeros(n_rows)
    np.add.at(sums, rows, np.where(seen, h, 0.0).sum(axis=1))
    np.add.at(counts, rows, seen.sum(axis=1))
    out = np.full(n_rows, np.nan)
    np.divide(sums, counts, out=out, where=counts > 0)
    return out


class FillController:
    """The fill strategy as a stateful controller, updated at the perception rate.

    Parameters
    ----------
    config : FillStrategyConfig
    cart : CartSpec (inside length and width; the IPM grid tiles the interior).
    """

    def __init__(self, config: FillStrategyConfig, cart: CartSpec) -> None:
        self.config = config
        self.cart = cart
        self.n_rows = config.rows_for(cart)
        self._tan = math.tan(math.radians(config.angle_of_repose_deg))
        self._cell_w_m = cart.width_m / IPM_GRID_SHAPE[1]
        self.reset()

    def reset(self) -> None:
        """Forget all history (pass, rates, last perception)."""
        self._phase = 1
        self._impact_column = self.config.default_impact_column
        self._metrics = np.full(self.n_rows, np.nan)
        self._history: list[deque[tuple[float, float]]] = [deque() for _ in range(self.n_rows)]
        self._t_last_ok: float | None = None
        self._t_loss0: float | None = None
        self._metrics_at_loss = self._metrics.copy()
        self._rates = np.zeros(self.n_rows)
        self._desired_x_m: float | None = None
        self._was_full: dict[float, np.ndarray] = {}

    def row_centre_x_m(self, row: int) -> float:
        """Cart-frame x of a row's centre, m."""
        length = self.cart.length_m
        return -0.5 * length + (row + 0.5) * length / self.n_rows

    def update(
        self,
        t_s: float,
        heights_m: np.ndarray | None,
        perception_ok: bool,
        boot_x_cart_m: float,
        impact_cell: tuple[int, int] | None = None,
        heights_from_fusion: bool = False,
    ) -> FillCommand:
        """One update.

        Parameters
        ----------
        t_s : time, s (non-decreasing).
        heights_m : (32, 18) float, m relative to the near rim, NaN = unseen (IPMOutput
            convention, i = 0 at the back); ignored when perception is lost, unless
            ``heights_from_fusion``; may be None then.
        perception_ok : the perception status is ``active``.
        boot_x_cart_m : the boot's current x in the cart frame, m.
        impact_cell : (i, j) IPM impact cell, or None (keeps the last j).
        heights_from_fusion : the heights are a fusion estimate that stays valid through a
            perception loss (no Eq. 5.8 extrapolation and no perception-loss stop).
        """
        t = float(t_s)
        if not math.isfinite(t):
            raise ValueError(f"`t_s` must be finite, got {t_s!r}")
        boot_x = float(boot_x_cart_m)
        if not math.isfinite(boot_x):
            raise ValueError(f"`boot_x_cart_m` must be finite, got {boot_x_cart_m!r}")
        if impact_cell is not None and not 0 <= impact_cell[1] < IPM_GRID_SHAPE[1]:
            raise ValueError(
                f"`impact_cell` column must be in [0, {IPM_GRID_SHAPE[1]}), got {impact_cell!r}"
            )
        use_heights = perception_ok or heights_from_fusion
        if use_heights:
            if heights_m is None:
                raise ValueError("`heights_m` must be given when perception is ok or fused")
            if impact_cell is not None:
                self._impact_column = float(impact_cell[1])
            measured = row_metrics(
                heights_m,
                self.n_rows,
                self.config.metric,
                impact_column=self._impact_column,
                cell_width_m=self._cell_w_m,
                tan_repose=self._tan,
            )
            seen = np.isfinite(measured)
            self._metrics = np.where(seen, measured, self._metrics)
            if perception_ok:
                self._record(t, measured)
                self._t_last_ok = t
            self._t_loss0 = None
            extrapolated = False
        else:
            if self._t_loss0 is None:  # Eq. 5.8: t0 = last valid step
                self._t_loss0 = t if self._t_last_ok is None else self._t_last_ok
                self._metrics_at_loss = self._metrics.copy()
                self._rates = self._estimated_rates()
            self._metrics = self._metrics_at_loss + self._rates * (t - self._t_loss0)
            extrapolated = True

        full_final = self._full(self.config.target_m)
        row = self._choose(full_final)
        if row is not None:
            self._desired_x_m = self.row_centre_x_m(row)
        desired = boot_x if self._desired_x_m is None else self._desired_x_m
        rows_full = (
            full_final
            if self._phase == 2 or not self._two_pass
            else self._full(self.config.first_pass_m)
        )

        half = 0.5 * self.cart.length_m
        never_seen = self._t_last_ok is None and not heights_from_fusion
        if row is None:
            reason = "cart_full"
        elif never_seen or (
            not heights_from_fusion
            and self._t_last_ok is not None
            and t - self._t_last_ok > self.config.perception_timeout_s
        ):
            reason = "perception_lost"
        elif abs(boot_x) > half - self.config.edge_margin_m:
            reason = "near_edge"
        elif self.config.travel_tolerance_rows is not None and abs(boot_x - desired) > (
            self.config.travel_tolerance_rows * self.cart.length_m / self.n_rows
        ):
            reason = "travelling"
        else:
            reason = "filling"
        return FillCommand(
            auger_on=reason == "filling",
            desired_x_cart_m=desired,
            row=row,
            rows_full=tuple(bool(v) for v in rows_full),
            row_heights_m=tuple(float(v) for v in self._metrics),
            phase=self._phase,
            extrapolated=extrapolated,
            reason=reason,
        )

    # -- internals ----------------------------------------------------------------------

    @property
    def _two_pass(self) -> bool:
        return self.config.strategy in ("F2B2F", "M2B2F")

    def _full(self, target_m: float) -> np.ndarray:
        """(R,) bool, Eq. 4.1 (NaN, never seen, is not full) with the hysteresis of rows
        found full before at this target; first and last always full. The same for every
        call within an update."""
        was = self._was_full.get(target_m)
        with np.errstate(invalid="ignore"):
            full = self._metrics > target_m
            if was is not None:
                full |= was & (self._metrics > target_m - self.config.full_hysteresis_m)
        self._was_full[target_m] = full.copy()
        full[0] = full[-1] = True
        return full

    def _choose(self, full_final: np.ndarray) -> int | None:
        r = self.n_rows
        front_to_back = list(range(r - 1, -1, -1))
        back_to_front = list(range(r))
        strategy = self.config.strategy
        if strategy == "F2B":
            return _first_not_full(full_final, front_to_back)
        if strategy == "B2F":
            return _first_not_full(full_final, back_to_front)
        if self._phase == 1:
            first = front_to_back if strategy == "F2B2F" else list(range(r // 2, -1, -1))
            row = _first_not_full(self._full(self.config.first_pass_m), first)
            if row is not None:
                return row
            self._phase = 2
        return _first_not_full(full_final, back_to_front)

    def _record(self, t: float, measured: np.ndarray) -> None:
        window = self.config.rate_window_s
        for i, hist in enumerate(self._history):
            if math.isfinite(measured[i]):
                hist.append((t, float(measured[i])))
            while hist and hist[0][0] < t - window:
                hist.popleft()

    def _estimated_rates(self) -> np.ndarray:
        """(R,) float64, m/s: each row's time-averaged rate over the window (0 if unknown)."""
        rates = np.zeros(self.n_rows)
        for i, hist in enumerate(self._history):
            if len(hist) >= 2 and hist[-1][0] > hist[0][0]:
                (t0, h0), (t1, h1) = hist[0], hist[-1]
                rates[i] = (h1 - h0) / (t1 - t0)
        return rates


def _first_not_full(full: np.ndarray, order: list[int]) -> int | None:
    for i in order:
        if not full[i]:
            return i
    return None


def _check_range(name: str, value: object, lo: float, hi: float, *, lo_open: bool = False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not (math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi):
        bracket = "(" if lo_open else "["
        raise ValueError(f"`{name}` must be a number in {bracket}{lo}, {hi}], got {value!r}")
