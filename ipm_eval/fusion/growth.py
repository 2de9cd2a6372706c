"""The flow-rate fit of seed section 6.2.3: the first-order fit of the impact
neighbourhood's height growth (Eq. 6.8), its confidence r and the blend of the fitted flow
with the prior (Eq. 6.9). How the estimator uses them, and how r is defined where the seed
leaves it open, is in :mod:`ipm_eval.fusion.estimator`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: dH/dV at or below this is treated as zero (no height change per volume), m/m³ (chosen:
#: 1 µm per m³ is far below any pile's response).
MIN_DH_DV_M_PER_M3 = 1e-6


@dataclass(frozen=True)
class GrowthFit:
    """A first-order fit h = k t + c of the impact-neighbourhood height (seed Eq. 6.8).

    Attributes
    ----------
    slope_m_per_s:
        k̂_h, m/s; 0 when the fit is degenerate.
    correlation:
        Pearson ρ of (t, h) in [−1, 1]; 0 when either has no spread.
    n:
        Samples used (finite pairs).
    """

    slope_m_per_s: float
    correlation: float
    n: int


def fit_growth_rate(t_s: np.ndarray, h_m: np.ndarray) -> GrowthFit:
    """Least-squares growth rate of Eq. 6.8.

    t_s: (n,) float, s. h_m: (n,) float, m; pairs with a non-finite value are dropped.
    Fewer than 2 pairs, all times equal, or all heights equal give slope 0 (and ρ 0 where
    it is undefined): never NaN, never an exception.
    """
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    h = np.asarray(h_m, dtype=np.float64).reshape(-1)
    if t.shape != h.shape:
        raise ValueError(f"t_s and h_m must have the same length, got {t.shape} and {h.shape}")
    ok = np.isfinite(t) & np.isfinite(h)
    t, h = t[ok], h[ok]
    n = len(t)
    if n < 2:
        return GrowthFit(0.0, 0.0, n)
    dt = t - t.mean()
    dh = h - h.mean()
    stt = float(np.dot(dt, dt))
    shh = float(np.dot(dh, dh))
    if not stt > 0.0:
        return GrowthFit(0.0, 0.0, n)
    sth = float(np.dot(dt, dh))
    slope = sth / stt
    rho = sth / math.sqrt(stt * shh) if shh > 0.0 else 0.0
    return GrowthFit(slope, max(-1.0, min(1.0, rho)), n)


def flow_confidence(fit: GrowthFit, half_samples: float) -> float:
    """r of Eq. 6.9: max(ρ, 0)² · n / (n + n₀), in [0, 1) (see the module docstring of
    :mod:`ipm_eval.fusion.estimator`)."""
    if fit.n == 0:
        return 0.0
    return max(fit.correlation, 0.0) ** 2 * fit.n / (fit.n + half_samples)


def blend_flow(
    slope_m_per_s: float, dh_dv_m_per_m3: float, confidence: float, prior_m3s: float
) -> float:
    """v_est = r k̂_h / (dH/dV) + (1 − r) v_ini (seed Eq. 6.9), m³/s.

    A dH/dV at or below :data:`MIN_DH_DV_M_PER_M3`, or non-finite inputs, return the
    prior unchanged (no information about the flow).
    """
    r = float(confidence)
    if not (
        math.isfinite(slope_m_per_s)
        and math.isfinite(dh_dv_m_per_m3)
        and math.isfinite(r)
        and dh_dv_m_per_m3 > MIN_DH_DV_M_PER_M3
    ):
        return prior_m3s
    r = min(max(r, 0.0), 1.0)
    return r * slope_m_per_s / dh_dv_m_per_m3 + (1.0 - r) * prior_m3s
