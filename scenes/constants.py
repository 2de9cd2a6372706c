"""Physical constants, unit conversions and tolerances, each with its source."""

from __future__ import annotations

#: Standard gravity, m/s² (CGPM 1901). Used by the grain trajectory of Eq. 3.2.
GRAVITY_MPS2 = 9.80665

#: One US bushel in m³ (NIST Handbook 44: 2150.42 in³).
BUSHEL_M3 = 0.0352391

#: Machine Sync nudge step, m: six inches (seed section 3.2, "the smallest nudge of
#: Machine Sync is 6 inches").
NUDGE_M = 0.1524

#: Commanded changes up to this size follow the small-nudge plant G_S, larger ones G_L
#: (seed Eq. 3.13/3.14, threshold of one metre).
SMALL_NUDGE_LIMIT_M = 1.0

#: Mean Earth radius, m (IUGG), for the flat-Earth GNSS conversions of Eq. 3.12 and 5.2.
EARTH_RADIUS_M = 6_371_008.8

#: Default grid cell of the grain fill model, m (seed section 3.1.3: 8.5 cm).
FILL_CELL_M = 0.085

#: Relative tolerance of the fill model's mass balance over a whole unload (issue target).
MASS_BALANCE_RTOL = 1e-6


def bushels_to_m3(bushels: float) -> float:
    """Convert US bushels to m³."""
    return bushels * BUSHEL_M3


def m3_to_bushels(volume_m3: float) -> float:
    """Convert m³ to US bushels."""
    return volume_m3 / BUSHEL_M3
