"""Fusion of the grain fill model with camera perception (seed chapter 6).

The grain fill model (:class:`scenes.GrainFillModel`) is the predictor: it is stepped at
each perception update with the auger boot position in the cart frame and, while the auger
is on, the current flow estimate. Perception corrects it in three ways (seed Fig. 6.3):

1. **Initial profile** (section 6.2.1, :mod:`ipm_eval.fusion.profile`): the first active
   frame with at least one visible cell is completed with Eq. 6.1–6.4 and becomes the
   model's surface. Until the auger first turns on, each further active frame does the
   same (the seed takes the initial geometry from the reliable auger-off measurement).
2. **Overall height correction** (section 6.2.2): on every active frame after that, the
   mean difference Δh between the measured and the predicted heights over the visible
   cells (Eq. 6.6) drives a PD law (Eq. 6.5) whose volume ΔV_p is added to the model at
   the impact point, or removed from it.
3. **Flow-rate estimation** (section 6.2.3): once the boot has stayed within
   ``dwell_radius_m`` of one place with the auger on for ``dwell_s`` (seed: 10 s), each
   active frame fits the measured height growth around the impact location (Eq. 6.7–6.8),
   converts it to a flow with dH/dV from the model (Eq. 6.10), and blends it with the
   prior by the confidence r (Eq. 6.9). The estimate stays in use after the boot moves.

When the auger is off and the frame is active, the reported profile takes the measured
height where a cell is seen (seed section 6.2: the auger-off measurement is reliable).
:class:`ModelOnlyEstimator` is the seed's "grain fill model alone" baseline (section
6.3): initialised the same way, then predicting with the initial flow, never corrected.
Their settings are :class:`~ipm_eval.fusion.config.FusionConfig`; the Eq. 6.8-6.9 fit and
blend are in :mod:`ipm_eval.fusion.growth` (both importable from here too);
:class:`~ipm_eval.fusion.fusing.FusingPerception` runs a perception with both estimators
behind it.

Interpretations of the printed equations (the seed leaves these open):

- Eq. 6.5 ``ΔV_p = K_P Δh + K_d dΔh/dt`` is applied once per active frame with
  ``K_P = kp · A_visible · Δt_c`` and ``K_d = kd · A_visible · Δt_c``, where A_visible is
  the visible area (N_visible IPM cells × cell area, m²) and Δt_c the frame interval
  capped at one nominal period (a gap in perception does not make the next correction
  larger; a repeated time stamp corrects nothing). So ``kp`` is in 1/s and ``kd`` is
  dimensionless; when all grain lands in visible cells the mean height error obeys
  e' = (1 − kp Δt − kd) e + kd e_prev, stable and without sustained oscillation for
  kp Δt + 2 kd < 1 (checked by :class:`FusionConfig`). dΔh/dt is the backward
  difference to the previous active frame, and 0 after a gap of more than two nominal
  periods. Δh is measured minus predicted (Eq. 6.6: h_p is the perception's profile), so
  a positive Δh adds grain.
- Positive ΔV_p is poured at the model's impact point (as extra auger flow, Fig. 6.9);
  negative ΔV_p lowers the grain uniformly wherever the cart holds grain (exact volume,
  never below the floor), which keeps the surface's shape.
- Eq. 6.7 prints ``h = k_h t − h_ini``; the intercept sign does not matter for the fit
  (Eq. 6.8). h_impact is the mean measured height over the visible IPM cells within
  ``impact_window_cells`` = (p, q) of the impact cell fixed when the dwell began (the
  impact cell is the model's, from the boot position: Table 6.1, "inferred from GNSS").
- Eq. 6.10's "virtual unloading of ΔV" is done from a copy of the model taken when the
  dwell began: it is poured at the flow in use v_ref up to ``max_replay_points`` of the
  fit's sample times, its h_impact is interpolated linearly to every sample time, and the
  same line fit (same times, same weights) gives k_model; then dH/dV = k_model / v_ref.
  Because dH/dV depends on v_ref, the unloading is repeated at v_ref = k̂_h / (dH/dV)
  (``flow_iterations`` times in all). A single small ΔV at the current state would give
  the local slope of a growing cone (h ∝ V^(1/3)), smaller than the window average that
  Eq. 6.8 measures, and bias v_est high.
- The confidence of Eq. 6.9 is r = max(ρ, 0)² · n / (n + n₀), ρ the correlation
  coefficient of the fit and n its number of samples ("depends on the number of data
  points and the correlation coefficient"); n₀ = ``confidence_half_samples``. A fit with
  no time spread, no height variance or dH/dV <= 0 has r = 0 and leaves the prior. The
  prior v_ini of Eq. 6.9 is the flow in use when the dwell began (the initial estimate
  for the first dwell). v_est is clipped to ``flow_bounds`` × the initial estimate (so an
  initial flow of 0 keeps the flow at 0: give a prior).
- ``update``'s ``boot_xyz_cart_m`` and ``auger_on`` describe the interval since the
  previous update (zero-order hold, as :meth:`scenes.GrainFillModel.step` uses them).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ipm_eval.fusion.config import FusionConfig
from ipm_eval.fusion.growth import (
    MIN_DH_DV_M_PER_M3,
    GrowthFit,
    blend_flow,
    fit_growth_rate,
    flow_confidence,
)
from ipm_eval.fusion.profile import InitialProfile, initial_profile, ipm_floor_m
from ipm_eval.perception.ipm_output import IPMOutput, impact_cell_of
from scenes.fill_model import GrainFillModel
from scenes.heightmap import IPM_GRID_SHAPE, Heightmap
from scenes.specs import CartSpec, GrainSpec

__all__ = [
    "DEFAULT_EXIT_VELOCITY_MPS",
    "DERIVATIVE_MAX_GAP_PERIODS",
    "MIN_DH_DV_M_PER_M3",
    "FusionConfig",
    "FusionEstimate",
    "FusionEstimator",
    "GrowthFit",
    "ModelOnlyEstimator",
    "blend_flow",
    "fit_growth_rate",
    "flow_confidence",
]

#: Default exit velocity of the grain in the cart frame, m/s (seed section 3.1.3, S660:
#: 1.5 m/s toward the far rim and 2 m/s down; :meth:`scenes.CombineSpec.exit_velocity_cart_mps`).
DEFAULT_EXIT_VELOCITY_MPS = (0.0, 1.5, -2.0)
#: The height-correction derivative is dropped after a gap of this many nominal periods
#: (chosen).
DERIVATIVE_MAX_GAP_PERIODS = 2.0
#: Output resampling onto the IPM grid accepts any overlap (the model grid tiles the
#: interior to within half a model cell; chosen so no IPM cell is left without a value).
_OUTPUT_MIN_COVERAGE = 1e-6


@dataclass(frozen=True, eq=False)
class FusionEstimate:
    """What an estimator reports after one update.

    Attributes
    ----------
    t_s:
        Time of the update, s.
    heights_m:
        (32, 18) float64, the estimated profile on the IPM grid, m relative to the near
        rim (IPMOutput convention, not quantised); never NaN.
    heightmap:
        The predictor's surface, cart frame on the fill model's grid (z float32 m, all
        valid).
    flow_m3s:
        Flow estimate in use, m³/s (finite, within the configured bounds).
    flow_confidence:
        r of the estimate in use (Eq. 6.9), in [0, 1); 0 before any estimate.
    initialised:
        True once a perception frame has set the profile (before, the profile is the
        estimator's prior: an empty cart unless one was given).
    correction_m:
        Δh of Eq. 6.6 this update (measured minus predicted mean height), m; 0 when not
        computed.
    correction_m3:
        ΔV_p of Eq. 6.5 applied this update, m³ (negative: removed); 0 when none.
    impact_xy_m:
        The predictor's impact point for the boot position, cart frame, m.
    dwell_s:
        How long the boot has stayed at the current place with the auger on, s.
    """

    t_s: float
    heights_m: np.ndarray
    heightmap: Heightmap
    flow_m3s: float
    flow_confidence: float
    initialised: bool
    correction_m: float
    correction_m3: float
    impact_xy_m: tuple[float, float]
    dwell_s: float


@dataclass
class _Dwell:
    """Flow-estimation state while the boot stays at one place (internal)."""

    anchor_xyz_m: np.ndarray
    t_start_s: float
    prior_m3s: float
    window: tuple[slice, slice]
    snapshot: GrainFillModel
    t_samples: list[float] = field(default_factory=list)
    h_samples: list[float] = field(default_factory=list)


class _ModelEstimator:
    """The shared predictor: model, initial profile, stepping (internal base)."""

    _corrects = False

    def __init__(
        self,
        cart: CartSpec,
        grain: GrainSpec,
        initial_flow_m3s: float,
        config: FusionConfig | None = None,
        *,
        exit_velocity_mps: tuple[float, float, float] = DEFAULT_EXIT_VELOCITY_MPS,
        model_factory: Callable[[], GrainFillModel] | None = None,
        initial_heightmap: Heightmap | None = None,
    ) -> None:
        self.config = FusionConfig() if config is None else config
        if not isinstance(self.config, FusionConfig):
            raise ValueError(f"config must be a FusionConfig, got {type(config).__name__}")
        flow = _finite_float("initial_flow_m3s", initial_flow_m3s)
        if flow < 0.0:
            raise ValueError(f"initial_flow_m3s must be >= 0 m³/s, got {initial_flow_m3s!r}")
        self.cart = cart
        self.grain = grain
        if model_factory is None:
            self.model = GrainFillModel(
                cart,
                grain,
                cell_m=self.config.cell_m,
                jostle_sigma_m=self.config.jostle_sigma_m,
                exit_velocity_mps=exit_velocity_mps,
            )
        else:
            self.model = model_factory()
            if not isinstance(self.model, GrainFillModel):
                raise ValueError(
                    f"model_factory must return a GrainFillModel, got {type(self.model).__name__}"
                )
        if model_factory is None or initial_heightmap is not None:
            self.model.reset(initial_heightmap)
        self.initial_flow_m3s = flow
        self.flow_m3s = flow
        self.flow_confidence = 0.0
        self.initialised = False
        self.initial: InitialProfile | None = None
        self._auger_has_run = False
        self._t_prev: float | None = None
        self._floor_ipm = ipm_floor_m(cart)
        self._ipm_cell_area = (cart.length_m / IPM_GRID_SHAPE[0]) * (
            cart.width_m / IPM_GRID_SHAPE[1]
        )
        self._ipm_target = Heightmap.covering(cart.length_m, cart.width_m, IPM_GRID_SHAPE)
        lo, hi = self.config.flow_bounds
        self.flow_limits_m3s = (lo * flow, hi * flow)
        self.correction_total_m3 = 0.0
        self._dh_prev: tuple[float, float] | None = None
        self._dwell: _Dwell | None = None

    # -- profile conversions ---------------------------------------------------------------

    def predicted_ipm_m(self) -> np.ndarray:
        """(32, 18) float64: the predictor's surface on the IPM grid, m relative to the
        near rim; never NaN."""
        tgt = self._ipm_target
        grid = self.model.heightmap.resample(
            tgt.origin_xy_m, tgt.cell_xy_m, IPM_GRID_SHAPE, _OUTPUT_MIN_COVERAGE
        )
        z = grid.z.astype(np.float64) - self.cart.rim_z_m
        return np.where(grid.valid, z, self._floor_ipm)

    def _initialise(self, heights_m: np.ndarray) -> None:
        prof = initial_profile(heights_m, self.cart, self.grain)
        hm = Heightmap.covering(
            self.cart.length_m,
            self.cart.width_m,
            IPM_GRID_SHAPE,
            (prof.heights_m + self.cart.rim_z_m).astype(np.float32),
        )
        self.model.reset(hm)
        self.initial = prof
        self.initialised = True

    # -- the update ------------------------------------------------------------------------

    def update(
        self,
        t_s: float,
        observation: IPMOutput | None,
        boot_xyz_cart_m: tuple[float, float, float] | np.ndarray,
        auger_on: bool,
    ) -> FusionEstimate:
        """Advance to ``t_s`` and take in one perception frame.

        Parameters
        ----------
        t_s:
            Time, s; finite and not before the previous update (equal times predict
            nothing).
        observation:
            The IPM message at ``t_s``, or None when there is none. A ``not_ready``
            message, or one with no visible cell, only predicts.
        boot_xyz_cart_m:
            (3,) float, auger boot position in the cart frame over the interval since the
            previous update, m.
        auger_on:
            Whether grain flowed over that interval.

        Returns
        -------
        FusionEstimate
        """
        t = _finite_float("t_s", t_s)
        if self._t_prev is not None and t < self._t_prev:
            raise ValueError(
                f"t_s must not go back in time: previous update at {self._t_prev} s, got {t}"
            )
        boot = np.asarray(boot_xyz_cart_m, dtype=np.float64)
        if boot.shape != (3,) or not np.all(np.isfinite(boot)):
            raise ValueError(
                f"boot_xyz_cart_m must be three finite values in m, got {boot_xyz_cart_m!r}"
            )
        if observation is not None and not isinstance(observation, IPMOutput):
            raise ValueError(
                f"observation must be an IPMOutput or None, got {type(observation).__name__}"
            )
        on = bool(auger_on)
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        heights: np.ndarray | None = None
        if observation is not None and observation.status == "active":
            h = observation.heights_m.astype(np.float64)
            if np.isfinite(h).any():
                heights = h
        ran_before = self._auger_has_run
        if on:
            self._auger_has_run = True

        reinit = (
            heights is not None and not on and not ran_before and self.config.reinit_until_auger_on
        )
        correction_m = 0.0
        correction_m3 = 0.0
        if heights is not None and (not self.initialised or reinit):
            self._initialise(heights)
        else:
            if dt > 0.0 and on and self.flow_m3s > 0.0:
                self.model.step(_xyz(boot), self.flow_m3s, dt)
            if self._corrects and heights is not None and self.initialised:
                correction_m, correction_m3 = self._correct(t, dt, heights, boot)
        if self._corrects:
            self._track_flow(t, heights, boot, on)

        out = self.predicted_ipm_m()
        if heights is not None and not on and self._corrects:
            out = np.where(np.isfinite(heights), heights, out)
        return FusionEstimate(
            t,
            out,
            self.model.heightmap,
            float(self.flow_m3s),
            float(self.flow_confidence),
            self.initialised,
            float(correction_m),
            float(correction_m3),
            self.model.impact_point(_xyz(boot)),
            self._dwell_time(t),
        )

    # hooks of the fusion estimator
    def _correct(
        self, t: float, dt: float, heights: np.ndarray, boot: np.ndarray
    ) -> tuple[float, float]:
        return 0.0, 0.0

    def _track_flow(self, t: float, heights: np.ndarray | None, boot: np.ndarray, on: bool) -> None:
        return None

    def _dwell_time(self, t: float) -> float:
        return 0.0


class ModelOnlyEstimator(_ModelEstimator):
    """The "grain fill model alone" baseline of seed section 6.3.

    Initialises like :class:`FusionEstimator` (Eq. 6.1–6.4 from the first active frame
    with a visible cell, again on each active frame until the auger first turns on), then
    only predicts with the initial flow: no height correction, no flow estimation.

    Parameters
    ----------
    cart, grain:
        Specifications of the cart and the grain.
    initial_flow_m3s:
        The flow the model pours while the auger is on, m³/s, >= 0.
    config:
        :class:`FusionConfig`; only ``cell_m``, ``jostle_sigma_m`` and
        ``reinit_until_auger_on`` matter here.
    exit_velocity_mps:
        Grain velocity at the boot in the cart frame, m/s (see
        :class:`scenes.GrainFillModel`); ignored when ``model_factory`` is given.
    model_factory:
        Builds the predictor instead (e.g. ``scenario.fill_model``, whose initial fill is
        then the prior surface unless ``initial_heightmap`` is given).
    initial_heightmap:
        The prior surface before any frame (cart frame, any grid); None = empty cart (or
        the factory model's own state).

    Attributes
    ----------
    model:
        The predictor (:class:`scenes.GrainFillModel`).
    flow_limits_m3s:
        (lo, hi) bounds of the flow estimate, m³/s (``flow_bounds`` × initial flow).
    correction_total_m3:
        Net volume the height correction has added, m³ (0 for the model-only baseline).
    """


class FusionEstimator(_ModelEstimator):
    """Grain fill model fused with IPM frames (seed section 6.2); parameters as
    :class:`ModelOnlyEstimator`, with every field of ``config`` in use."""

    _corrects = True

    # -- Eq. 6.5–6.6 -----------------------------------------------------------------------

    def _correct(
        self, t: float, dt: float, heights: np.ndarray, boot: np.ndarray
    ) -> tuple[float, float]:
        cfg = self.config
        seen = np.isfinite(heights)
        n_visible = int(seen.sum())
        pred = self.predicted_ipm_m()
        dh = float(np.mean(heights[seen] - pred[seen]))
        derivative_step = 0.0
        if self._dh_prev is not None:
            t0, dh0 = self._dh_prev
            if 0.0 < t - t0 <= DERIVATIVE_MAX_GAP_PERIODS * cfg.period_s:
                derivative_step = dh - dh0
        self._dh_prev = (t, dh)
        dt_c = min(dt, cfg.period_s)  # 0 for a repeated time stamp: no P action twice
        area = n_visible * self._ipm_cell_area
        dv = area * (cfg.height_kp_per_s * dt_c * dh + cfg.height_kd * derivative_step)
        if dv > 0.0:
            self.model.pour(self.model.impact_point(_xyz(boot)), dv)
        elif dv < 0.0:
            dv = -self._remove(-dv)
        self.correction_total_m3 += dv
        return dh, dv

    def _remove(self, volume_m3: float) -> float:
        """Lower the grain uniformly where the cart holds grain, by exactly ``volume_m3``
        (or all the grain if there is less); returns the volume removed, m³."""
        hm = self.model.heightmap
        floor = self.model.floor.z.astype(np.float64)
        thick = np.maximum(hm.z.astype(np.float64) - floor, 0.0)
        area = self.model.cell_m**2
        total = float(thick.sum()) * area
        if total <= 0.0:
            return 0.0
        target = min(volume_m3, total) / area
        # Water-filling: the uniform lowering δ with Σ min(t, δ) = target.
        t_sorted = np.sort(thick.ravel())
        n = len(t_sorted)
        removed_below = np.cumsum(t_sorted) - t_sorted  # Σ of thinner cells at each cut
        capacity = removed_below + t_sorted * (n - np.arange(n))
        k = int(np.searchsorted(capacity, target))
        k = min(k, n - 1)
        delta = (target - removed_below[k]) / (n - k)
        new = floor + thick - np.minimum(thick, delta)
        self.model.reset(Heightmap(hm.origin_xy_m, hm.cell_xy_m, new.astype(np.float32), hm.valid))
        return float(np.sum(np.minimum(thick, delta))) * area

    # -- Eq. 6.7–6.10 ----------------------------------------------------------------------

    def _dwell_time(self, t: float) -> float:
        return 0.0 if self._dwell is None else t - self._dwell.t_start_s

    def _track_flow(self, t: float, heights: np.ndarray | None, boot: np.ndarray, on: bool) -> None:
        cfg = self.config
        dwell = self._dwell
        moved = dwell is not None and (
            math.hypot(*(boot[:2] - dwell.anchor_xyz_m[:2])) > cfg.dwell_radius_m
        )
        if not on or not self.initialised or moved:
            self._dwell = None
            if not on or not self.initialised:
                return
        if self._dwell is None:
            impact = self.model.impact_point(_xyz(boot))
            cell = impact_cell_of(impact, self.cart)
            if cell is None:
                cell = _nearest_ipm_cell(impact, self.cart)
            p, q = cfg.impact_window_cells
            window = (
                slice(max(0, cell[0] - p), min(IPM_GRID_SHAPE[0], cell[0] + p + 1)),
                slice(max(0, cell[1] - q), min(IPM_GRID_SHAPE[1], cell[1] + q + 1)),
            )
            self._dwell = _Dwell(boot.copy(), t, self.flow_m3s, window, copy.deepcopy(self.model))
        dwell = self._dwell
        if heights is None:
            return
        local = heights[dwell.window]
        if not np.isfinite(local).any():
            return
        dwell.t_samples.append(t)
        dwell.h_samples.append(float(np.nanmean(local)))
        if t - dwell.t_start_s < cfg.dwell_s or len(dwell.t_samples) < 3:
            return
        fit = fit_growth_rate(np.asarray(dwell.t_samples), np.asarray(dwell.h_samples))
        r = flow_confidence(fit, cfg.confidence_half_samples)
        if r <= 0.0:
            return
        lo, hi = self.flow_limits_m3s
        # dH/dV depends on the flow it is evaluated at (a growing cone is concave in V):
        # iterate v_ref ← k̂_h / (dH/dV)(v_ref) from the flow in use.
        v_ref = self.flow_m3s
        dh_dv = 0.0
        for _ in range(cfg.flow_iterations):
            dh_dv = self._dh_dv(dwell, v_ref)
            if not dh_dv > MIN_DH_DV_M_PER_M3:
                return
            v_ref = min(max(fit.slope_m_per_s / dh_dv, lo), hi)
        estimate = blend_flow(fit.slope_m_per_s, dh_dv, r, dwell.prior_m3s)
        self.flow_m3s = float(min(max(estimate, lo), hi))
        self.flow_confidence = float(r)

    def _dh_dv(self, dwell: _Dwell, flow_m3s: float) -> float:
        """dH/dV of Eq. 6.10 by virtual unloading at ``flow_m3s`` (the probe flow if that is
        0) from the dwell's snapshot, m/m³."""
        v_ref = flow_m3s if flow_m3s > 0.0 else self.config.probe_flow_m3s
        times = np.asarray(dwell.t_samples)
        idx = np.unique(
            np.round(np.linspace(0, len(times) - 1, self.config.max_replay_points)).astype(int)
        )
        virtual = copy.deepcopy(dwell.snapshot)
        boot = _xyz(dwell.anchor_xyz_m)
        t_prev = dwell.t_start_s
        t_fit: list[float] = []
        h_fit: list[float] = []
        tgt = self._ipm_target
        for i in idx:
            ti = float(times[i])
            if ti > t_prev:
                virtual.step(boot, v_ref, ti - t_prev)
                t_prev = ti
            grid = virtual.heightmap.resample(
                tgt.origin_xy_m, tgt.cell_xy_m, IPM_GRID_SHAPE, _OUTPUT_MIN_COVERAGE
            )
            local = grid.z[dwell.window].astype(np.float64)
            if np.isfinite(local).any():
                t_fit.append(ti)
                h_fit.append(float(np.nanmean(local)))
        if len(t_fit) < 2:
            return 0.0
        # The measured fit weights every sample; so does this one, between the knots.
        h_all = np.interp(times, np.asarray(t_fit), np.asarray(h_fit))
        fit = fit_growth_rate(times, h_all)
        return fit.slope_m_per_s / v_ref


def _finite_float(name: str, value: object) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _xyz(boot: np.ndarray) -> tuple[float, float, float]:
    return (float(boot[0]), float(boot[1]), float(boot[2]))


def _nearest_ipm_cell(xy: tuple[float, float], cart: CartSpec) -> tuple[int, int]:
    """The IPM cell nearest a cart-frame point outside the interior."""
    nx, ny = IPM_GRID_SHAPE
    i = int(np.clip(math.floor((xy[0] + 0.5 * cart.length_m) / cart.length_m * nx), 0, nx - 1))
    j = int(np.clip(math.floor((xy[1] + 0.5 * cart.width_m) / cart.width_m * ny), 0, ny - 1))
    return i, j
