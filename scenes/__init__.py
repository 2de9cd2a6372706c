"""The world and how it moves: specs, scenarios, the grain fill model, Machine Sync."""

from scenes.field import ArticulationSpec, TerrainSpec, VibrationMode, VibrationSpec
from scenes.fill_model import GrainFillModel, PourResult
from scenes.gnss import (
    AntennaState,
    GnssFix,
    GnssPair,
    GnssPairConfig,
    GnssReceiver,
    GnssReceiverConfig,
    boot_in_tractor_frame,
    extrapolate_fix,
    relative_vector,
)
from scenes.heightmap import IPM_GRID_SHAPE, Heightmap
from scenes.imaging import ExposureSpec, ImagingSpec, LensDustSpec, NoiseSpec, RainSpec
from scenes.machine_sync import (
    PLANT_COEFFICIENTS,
    PLANT_NAMES,
    MachineSync,
    MachineSyncParams,
    commanded_location_estimate,
    step_response,
)
from scenes.operation import PERCEPTION_SOURCES, ControllerSpec, PerceptionSpec
from scenes.plume import RisingDustSpec
from scenes.scenario import (
    FillSettings,
    InitialFill,
    Scenario,
    ScenarioError,
    load_scenario,
    preset_names,
)
from scenes.specs import CartSpec, CombineSpec, FloorSpec, GrainSpec, TractorSpec
from scenes.unload import AugerPath, UnloadResult, simulate_unload
from scenes.world import (
    CameraSpec,
    DustSpec,
    LidarMountSpec,
    LightingSpec,
    MountSpec,
    Timeline,
    WorldMotion,
    WorldState,
    compose_world,
    world_after,
)

__all__ = [
    "IPM_GRID_SHAPE",
    "PERCEPTION_SOURCES",
    "PLANT_COEFFICIENTS",
    "PLANT_NAMES",
    "AntennaState",
    "ArticulationSpec",
    "AugerPath",
    "CameraSpec",
    "CartSpec",
    "CombineSpec",
    "ControllerSpec",
    "DustSpec",
    "ExposureSpec",
    "FillSettings",
    "FloorSpec",
    "GnssFix",
    "GnssPair",
    "GnssPairConfig",
    "GnssReceiver",
    "GnssReceiverConfig",
    "GrainFillModel",
    "GrainSpec",
    "Heightmap",
    "ImagingSpec",
    "InitialFill",
    "LensDustSpec",
    "LidarMountSpec",
    "LightingSpec",
    "MachineSync",
    "MachineSyncParams",
    "MountSpec",
    "NoiseSpec",
    "PerceptionSpec",
    "PourResult",
    "RainSpec",
    "RisingDustSpec",
    "Scenario",
    "ScenarioError",
    "TerrainSpec",
    "Timeline",
    "TractorSpec",
    "UnloadResult",
    "VibrationMode",
    "VibrationSpec",
    "WorldMotion",
    "WorldState",
    "boot_in_tractor_frame",
    "commanded_location_estimate",
    "compose_world",
    "extrapolate_fix",
    "load_scenario",
    "preset_names",
    "relative_vector",
    "simulate_unload",
    "step_response",
    "world_after",
]
