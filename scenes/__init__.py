"""The world and how it moves: specs, scenarios, the grain fill model, Machine Sync."""

from scenes.fill_model import GrainFillModel, PourResult
from scenes.heightmap import IPM_GRID_SHAPE, Heightmap
from scenes.specs import CartSpec, CombineSpec, FloorSpec, GrainSpec, TractorSpec

__all__ = [
    "IPM_GRID_SHAPE",
    "CartSpec",
    "CombineSpec",
    "FloorSpec",
    "GrainFillModel",
    "GrainSpec",
    "Heightmap",
    "PourResult",
    "TractorSpec",
]
