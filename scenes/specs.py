"""Vehicle and grain specifications: plain frozen dataclasses.

Every numeric field carries its allowed range in the dataclass metadata (``bounds``),
which the scenario loader enforces and reports. Lengths are metres, angles are degrees
at this edge (scenario files) and radians inside the physics.
"""

from __future__ import annotations

import math
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from scenes.constants import BUSHEL_M3


class SpecError(ValueError):
    """A spec refuses the value of one of its fields.

    ``key`` names the field, ``value`` is what it holds and ``allowed`` says what the
    field may hold; ``related`` names the other fields of the same spec the rule compares
    it with. The message is one line: ``key = value: allowed``.
    """

    def __init__(self, key: str, value: Any, allowed: str, related: tuple[str, ...] = ()) -> None:
        super().__init__(f"{key} = {value!r}: {allowed}")
        self.key = key
        self.value = value
        self.allowed = allowed
        self.related = related


def bounds(lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> Any:
    """Dataclass field metadata: the closed (or left-open) interval a value must lie in."""
    return {"bounds": (lo, hi, lo_open), "unit": unit}


@dataclass(frozen=True)
class FloorSpec:
    """Shape of the cart's inner floor.

    ``flat``: the floor is the plane z = 0 of the cart frame.
    ``hopper``: a trough along the cart's centre line, ``trough_width_m`` wide, from which
    the floor rises toward the side walls at ``side_slope_deg`` and toward the front and
    back walls at ``end_slope_deg`` beyond a central length ``trough_length_m``.
    """

    kind: Literal["flat", "hopper"] = "flat"
    side_slope_deg: float = field(default=0.0, metadata=bounds(0.0, 60.0, unit="deg"))
    end_slope_deg: float = field(default=0.0, metadata=bounds(0.0, 60.0, unit="deg"))
    trough_width_m: float = field(default=0.0, metadata=bounds(0.0, 20.0, unit="m"))
    trough_length_m: float = field(default=0.0, metadata=bounds(0.0, 40.0, unit="m"))


@dataclass(frozen=True)
class MeshFileSpec:
    """A user's own mesh (OBJ/STL/PLY/GLB) replacing a vehicle's built-in geometry.

    ``path`` (empty = use the built-in mesh) is relative to the scenario file; loading
    a scenario checks that it names a mesh file with triangles (:func:`check_mesh_file`).
    The file's coordinates are scaled by ``scale``, rotated by roll/pitch/yaw about x/y/z
    (applied in that order) and then moved by ``xyz_m``, into the vehicle's own frame.
    """

    path: str = ""
    xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = field(default=1.0, metadata=bounds(1e-6, 1e6))


def file_problem(path: Path) -> str:
    """Why ``path`` is not a regular file ("" when it is): ``no such file``, ``not a
    regular file``, or the system's reason it cannot be looked up (a name too long, no
    permission, a NUL character)."""
    try:
        mode = path.stat().st_mode
    except (FileNotFoundError, NotADirectoryError):
        return "no such file"
    except OSError as exc:
        return f"cannot look it up ({exc.strerror})"
    except ValueError as exc:  # os.stat's answer to a path holding a NUL character
        return f"not a path ({exc})"
    return "" if stat.S_ISREG(mode) else "not a regular file"


def check_mesh_file(path: Path) -> None:
    """Raise ValueError (one line) unless ``path`` is a readable regular file holding a
    triangle mesh as the renderer loads it (``trimesh.load_mesh``; trimesh is imported
    only when a scenario names a mesh file)."""
    problem = file_problem(path)
    if problem:
        raise ValueError(problem)
    try:
        with path.open("rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise ValueError(f"cannot read it ({exc.strerror})") from exc
    import trimesh

    try:
        mesh = trimesh.load_mesh(path)
    except Exception as exc:  # trimesh raises many types for malformed files
        reason = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise ValueError(f"not a mesh file trimesh can read ({reason})") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError("the mesh file holds no triangles")


@dataclass(frozen=True)
class CartSpec:
    """A grain cart. Interior dimensions; the cart frame is centred on the inner floor's
    footprint with z = 0 at the lowest floor point (docs/design.md, "Frames")."""

    name: str = "custom cart"
    length_m: float = field(default=8.5, metadata=bounds(0.5, 30.0, unit="m"))
    width_m: float = field(default=3.5, metadata=bounds(0.5, 10.0, unit="m"))
    depth_m: float = field(default=1.8, metadata=bounds(0.1, 6.0, unit="m"))
    floor: FloorSpec = field(default_factory=FloorSpec)
    wall_thickness_m: float = field(default=0.05, metadata=bounds(0.0, 0.5, unit="m"))
    floor_height_m: float = field(default=0.9, metadata=bounds(0.0, 3.0, unit="m"))
    jostle_sigma_m: float = field(default=0.0, metadata=bounds(0.0, 1.0, unit="m/sqrt(s)"))
    capacity_bu: float = field(default=0.0, metadata=bounds(0.0, 10000.0, unit="bu"))
    wheel_diameter_m: float = field(default=1.9, metadata=bounds(0.2, 4.0, unit="m"))
    wheel_width_m: float = field(default=0.75, metadata=bounds(0.05, 2.0, unit="m"))
    hitch_length_m: float = field(default=2.5, metadata=bounds(0.0, 10.0, unit="m"))
    tarp_bows: int = field(default=0, metadata=bounds(0, 20))
    mesh: MeshFileSpec = field(default_factory=MeshFileSpec)

    @property
    def rim_z_m(self) -> float:
        """Rim height in the cart frame, m."""
        return self.depth_m

    def floor_z(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Inner floor height at cart-frame points.

        x_m, y_m: broadcastable float arrays, m. Returns float64 m, clipped to the rim
        height (a floor never rises above its own rim).
        """
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        z = np.zeros(np.broadcast(x, y).shape)
        if self.floor.kind == "hopper":
            side = math.tan(math.radians(self.floor.side_slope_deg))
            end = math.tan(math.radians(self.floor.end_slope_deg))
            z = z + side * np.maximum(0.0, np.abs(y) - 0.5 * self.floor.trough_width_m)
            z = z + end * np.maximum(0.0, np.abs(x) - 0.5 * self.floor.trough_length_m)
        return np.minimum(z, self.depth_m)


@dataclass(frozen=True)
class CombineSpec:
    """A combine harvester's unloading geometry and grain stream."""

    name: str = "custom combine"
    boot_height_m: float = field(default=3.85, metadata=bounds(0.5, 10.0, unit="m"))
    exit_speed_lateral_mps: float = field(default=1.5, metadata=bounds(0.0, 20.0, unit="m/s"))
    exit_speed_down_mps: float = field(default=2.0, metadata=bounds(-20.0, 20.0, unit="m/s"))
    max_flow_bu_s: float = field(default=3.8, metadata=bounds(0.0, 20.0, lo_open=True, unit="bu/s"))
    auger_reach_m: float = field(default=7.0, metadata=bounds(1.0, 20.0, unit="m"))
    boot_forward_m: float = field(default=-1.0, metadata=bounds(-10.0, 10.0, unit="m"))
    length_m: float = field(default=9.5, metadata=bounds(2.0, 30.0, unit="m"))
    width_m: float = field(default=3.5, metadata=bounds(1.0, 10.0, unit="m"))
    height_m: float = field(default=4.0, metadata=bounds(1.0, 10.0, unit="m"))
    header_width_m: float = field(default=9.1, metadata=bounds(1.0, 20.0, unit="m"))
    # Chosen: a 14-inch unloading auger tube. The rendered tube and auger-mounted sensors
    # both read it, so a camera on the tube sits on its surface.
    auger_tube_radius_m: float = field(default=0.18, metadata=bounds(0.02, 1.0, unit="m"))
    mesh: MeshFileSpec = field(default_factory=MeshFileSpec)

    @property
    def max_flow_m3s(self) -> float:
        """Maximum auger flow, m³/s."""
        return self.max_flow_bu_s * BUSHEL_M3

    def exit_velocity_cart_mps(self) -> tuple[float, float, float]:
        """Grain velocity leaving the boot in the cart frame (m/s): the cart runs on the
        combine's left, so the lateral component points to the cart's far (+y) rim."""
        return (0.0, self.exit_speed_lateral_mps, -self.exit_speed_down_mps)


@dataclass(frozen=True)
class TractorSpec:
    """A tractor and how it tows the cart."""

    name: str = "custom tractor"
    transmission: Literal["ivt", "pst"] = "ivt"
    machine_sync_plant: Literal["ivt3", "pst1", "pst2"] = "ivt3"
    antenna_to_cart_centre_m: float = field(default=7.5, metadata=bounds(1.0, 30.0, unit="m"))
    length_m: float = field(default=6.0, metadata=bounds(2.0, 15.0, unit="m"))
    width_m: float = field(default=2.6, metadata=bounds(1.0, 6.0, unit="m"))
    height_m: float = field(default=3.4, metadata=bounds(1.0, 6.0, unit="m"))
    mesh: MeshFileSpec = field(default_factory=MeshFileSpec)


@dataclass(frozen=True)
class GrainSpec:
    """A grain's bulk properties."""

    name: str = "custom grain"
    angle_of_repose_deg: float = field(default=23.0, metadata=bounds(1.0, 89.0, unit="deg"))
    bulk_density_kg_m3: float = field(default=721.0, metadata=bounds(100.0, 2000.0, unit="kg/m³"))
    back_pile_lambda: float = field(default=1.0, metadata=bounds(0.05, 1.0, unit=""))

    @property
    def tan_repose(self) -> float:
        """Slope of a free grain surface at rest, tan α."""
        return math.tan(math.radians(self.angle_of_repose_deg))
