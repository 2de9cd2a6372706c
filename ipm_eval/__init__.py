"""Perception under test and how it is scored: the IPM message, metrics, the stereo-SGBM
reference IPM, the LiDAR benchmark pipeline."""

from ipm_eval.ipm_output import (
    HEIGHT_STEP_M,
    IPM_STATUSES,
    IPMOutput,
    IPMStatus,
    impact_cell_of,
    quantise_heights,
)
from ipm_eval.lidar_benchmark import (
    GroundCalibration,
    HeightmapExtraction,
    benchmark_heightmap,
    calibrate_ground,
    extract_heightmap,
    interior_grid,
    rotation_onto_z,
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
from ipm_eval.stereo_ipm import SGBMConfig, StereoIPM, StereoIPMResult

__all__ = [
    "HEIGHT_STEP_M",
    "IPM_STATUSES",
    "BadNResult",
    "D1Result",
    "GroundCalibration",
    "HeightmapErrors",
    "HeightmapExtraction",
    "IPMOutput",
    "IPMStatus",
    "NeighbourhoodMAE",
    "SGBMConfig",
    "StereoIPM",
    "StereoIPMResult",
    "bad_n",
    "benchmark_heightmap",
    "calibrate_ground",
    "d1_all",
    "extract_heightmap",
    "height_error_map",
    "heightmap_errors",
    "impact_cell_of",
    "interior_grid",
    "neighbourhood_mae",
    "quantise_heights",
    "rotation_onto_z",
]
