"""The world and how it moves: specs, scenarios, the grain fill model, Machine Sync."""

from scenes.fill_model import GrainFillModel, PourResult
from scenes.heightmap import IPM_GRID_SHAPE, Heightmap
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

__all__ = [
    "IPM_GRID_SHAPE",
    "AugerPath",
    "CartSpec",
    "CombineSpec",
    "FillSettings",
    "FloorSpec",
    "GrainFillModel",
    "GrainSpec",
    "Heightmap",
    "InitialFill",
    "PourResult",
    "Scenario",
    "ScenarioError",
    "TractorSpec",
    "UnloadResult",
    "load_scenario",
    "preset_names",
    "simulate_unload",
]
