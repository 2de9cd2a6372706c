"""The world and how it moves: specs, scenarios, the grain fill model, Machine Sync.

Public names are imported on first use (:mod:`scenes.exports`), so that reading a
scenario file loads neither the compiled kernels (numba) nor SciPy: ``grainsim validate``
and ``grainsim presets`` answer at once.
"""

from typing import TYPE_CHECKING

from scenes.exports import lazy_exports

#: Public name → the module that defines it, imported on first use (:mod:`scenes.exports`).
_EXPORTS = {
    "ArticulationSpec": "scenes.field",
    "TerrainSpec": "scenes.field",
    "VibrationMode": "scenes.field",
    "VibrationSpec": "scenes.field",
    "GrainFillModel": "scenes.fill_model",
    "PourResult": "scenes.fill_model",
    "AntennaState": "scenes.gnss",
    "GnssFix": "scenes.gnss",
    "GnssPair": "scenes.gnss",
    "GnssPairConfig": "scenes.gnss",
    "GnssReceiver": "scenes.gnss",
    "GnssReceiverConfig": "scenes.gnss",
    "boot_in_tractor_frame": "scenes.gnss",
    "extrapolate_fix": "scenes.gnss",
    "relative_vector": "scenes.gnss",
    "IPM_GRID_SHAPE": "scenes.heightmap",
    "Heightmap": "scenes.heightmap",
    "ExposureSpec": "scenes.imaging",
    "ImagingSpec": "scenes.imaging",
    "LensDustSpec": "scenes.imaging",
    "NoiseSpec": "scenes.imaging",
    "RainSpec": "scenes.imaging",
    "PLANT_COEFFICIENTS": "scenes.machine_sync",
    "PLANT_NAMES": "scenes.machine_sync",
    "MachineSync": "scenes.machine_sync",
    "MachineSyncParams": "scenes.machine_sync",
    "commanded_location_estimate": "scenes.machine_sync",
    "step_response": "scenes.machine_sync",
    "PERCEPTION_SOURCES": "scenes.operation",
    "ControllerSpec": "scenes.operation",
    "PerceptionSpec": "scenes.operation",
    "RisingDustSpec": "scenes.plume",
    "FillSettings": "scenes.scenario",
    "InitialFill": "scenes.scenario",
    "Scenario": "scenes.scenario",
    "ScenarioError": "scenes.scenario",
    "load_scenario": "scenes.scenario",
    "preset_names": "scenes.scenario",
    "CartSpec": "scenes.specs",
    "CombineSpec": "scenes.specs",
    "FloorSpec": "scenes.specs",
    "GrainSpec": "scenes.specs",
    "TractorSpec": "scenes.specs",
    "AugerPath": "scenes.unload",
    "UnloadResult": "scenes.unload",
    "simulate_unload": "scenes.unload",
    "CameraSpec": "scenes.world",
    "DustSpec": "scenes.world",
    "LidarMountSpec": "scenes.world",
    "LightingSpec": "scenes.world",
    "MountSpec": "scenes.world",
    "Timeline": "scenes.world",
    "WorldMotion": "scenes.world",
    "WorldState": "scenes.world",
    "compose_world": "scenes.world",
    "world_after": "scenes.world",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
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

if TYPE_CHECKING:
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
