"""Perception under test and how it is scored: the IPM message, metrics, the stereo-SGBM
reference IPM, the LiDAR benchmark pipeline; the fusion estimator, the unloading
controller and the closed loop that scores perception by what it does."""

from ipm_eval.fill_strategy import (
    METRICS,
    STRATEGIES,
    FillCommand,
    FillController,
    FillStrategyConfig,
    row_metrics,
)
from ipm_eval.fusion import FusionConfig, FusionEstimate, FusionEstimator, ModelOnlyEstimator
from ipm_eval.hinf import SynthesisError, hinf_controller, synthesise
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
from ipm_eval.loop import LoopResult, run_loop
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
from ipm_eval.movement import BootGeometry, ClosedLoopMovement, OpenLoopMovement
from ipm_eval.perception import (
    Perception,
    PerceptionError,
    PerceptionFrame,
    make_perception,
)
from ipm_eval.stereo_ipm import SGBMConfig, StereoIPM, StereoIPMResult, StreamState

__all__ = [
    "HEIGHT_STEP_M",
    "IPM_STATUSES",
    "METRICS",
    "STRATEGIES",
    "BadNResult",
    "BootGeometry",
    "ClosedLoopMovement",
    "D1Result",
    "FillCommand",
    "FillController",
    "FillStrategyConfig",
    "FusionConfig",
    "FusionEstimate",
    "FusionEstimator",
    "GroundCalibration",
    "HeightmapErrors",
    "HeightmapExtraction",
    "IPMOutput",
    "IPMStatus",
    "LoopResult",
    "ModelOnlyEstimator",
    "NeighbourhoodMAE",
    "OpenLoopMovement",
    "Perception",
    "PerceptionError",
    "PerceptionFrame",
    "SGBMConfig",
    "StereoIPM",
    "StereoIPMResult",
    "StreamState",
    "SynthesisError",
    "bad_n",
    "benchmark_heightmap",
    "calibrate_ground",
    "d1_all",
    "extract_heightmap",
    "height_error_map",
    "heightmap_errors",
    "hinf_controller",
    "impact_cell_of",
    "interior_grid",
    "make_perception",
    "neighbourhood_mae",
    "quantise_heights",
    "rotation_onto_z",
    "row_metrics",
    "run_loop",
    "synthesise",
]
