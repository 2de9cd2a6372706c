"""Perception under test and how it is scored: the IPM message, metrics, the LiDAR
benchmark pipeline."""

from ipm_eval.ipm_output import (
    HEIGHT_STEP_M,
    IPM_STATUSES,
    IPMOutput,
    IPMStatus,
    impact_cell_of,
    quantise_heights,
)
from ipm_eval.metrics import (
    BadNResult,
    D1Result,
    HeightmapErrors,
    NeighbourhoodMAE,
    bad_n,
    d1_all,
    height_error_map,
    heightmap_errors,
    neighbourhood_mae,
)

__all__ = [
    "HEIGHT_STEP_M",
    "IPM_STATUSES",
    "BadNResult",
    "D1Result",
    "HeightmapErrors",
    "IPMOutput",
    "IPMStatus",
    "NeighbourhoodMAE",
    "bad_n",
    "d1_all",
    "height_error_map",
    "heightmap_errors",
    "impact_cell_of",
    "neighbourhood_mae",
    "quantise_heights",
]
