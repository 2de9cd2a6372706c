"""The world at an instant: vehicle poses, the grain surface, the stream, light and dust.

:class:`WorldState` is passive data that every renderer and sensor reads; nothing here
knows how it is drawn. :class:`Timeline` produces it for any time of a scenario by
running the plants (the grain fill model along the scenario's unload).

Placement (world frame W: x along travel, y left, z up, ground z = 0): the combine's GNSS
antenna moves along the x axis at the scenario's ground speed. The auger boot sits
``auger_reach_m`` to the combine's left and ``boot_forward_m`` ahead of the antenna, and
``boot_height_m`` above the cart's lowest floor point. The cart runs on the combine's left
so that the boot is at the unload path's cart-frame (x, y); the tractor's antenna is
``antenna_to_cart_centre_m`` ahead of the cart's centre.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from scenes.heightmap import Heightmap
from scenes.imaging import ImagingSpec
from scenes.specs import CartSpec, CombineSpec, SpecError, TractorSpec, bounds

if TYPE_CHECKING:
    from scenes.field import Field, Terrain
    from scenes.fill_model import GrainFillModel
    from scenes.plume import DustPlume
    from scenes.scenario import Scenario

LightingKind = Literal["day", "overcast_rain", "night", "dusk_dust"]

#: What a camera or LiDAR name may be: 1 to 64 ASCII letters, digits, ``_`` and ``-``,
#: not starting with ``-``. Chosen: names become file names and column names of datasets
#: and rerun entity paths, so they hold no path separator, no dot and nothing a shell or
#: a command line reads as an option.
SENSOR_NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,63}")
#: The allowed names in words, for error messages.
SENSOR_NAME_RULE = "1-64 characters of A-Z, a-z, 0-9, _ and -, not starting with -"
#: Largest camera image side, px (chosen: 4096, the widest DCI 4K frame).
MAX_IMAGE_SIDE_PX = 4096
#: Largest camera image, px (chosen: 3840 × 2160, 4K UHD; one still of a 8192 × 8192
#: camera needs 11.5 GB, one of 4K UHD about 1.4 GB).
MAX_IMAGE_PIXELS = 3840 * 2160
#: Smallest camera image side, px.
MIN_IMAGE_SIDE_PX = 8
#: The allowed image sizes in words, for error messages.
IMAGE_SIZE_RULE = (
    f"width and height must be in [{MIN_IMAGE_SIDE_PX}, {MAX_IMAGE_SIDE_PX}] px and "
    f"width × height at most {MAX_IMAGE_PIXELS:,} px (3840 × 2160)"
)
#: Fewest fill steps between two checkpoints a :class:`Timeline` keeps (chosen: 25 steps
#: of the default 0.2 s are 5 s of unload, about 13 ms of stepping at the default cart's
#: 0.085 m cells, against well under 1 ms to copy the plants).
MIN_CHECKPOINT_STEPS = 25
#: Most bytes of arrays a :class:`Timeline`'s checkpoints hold together; their spacing
#: doubles from :data:`MIN_CHECKPOINT_STEPS` until checkpoints over the whole scenario fit
#: (chosen: the default 384 s unload then keeps one every 100 steps, 19 of about 1.8 MB,
#: so that a time asked out of order replays at most 20 s; a dataset worker keeps four
#: timelines, 160 MB at most).
CHECKPOINT_BUDGET_BYTES = 40_000_000
#: Levels of containers :func:`_array_bytes` looks into for arrays (chosen: the deepest
#: arrays of a checkpoint, the points of the plume's pending puff, are in a list in the
#: puff in the plume in the checkpoint's pair, four levels down).
_ARRAY_BYTES_DEPTH = 4


def image_size_allowed(width_px: int, height_px: int) -> bool:
    """True for a camera image size within :data:`IMAGE_SIZE_RULE`."""
    sides = (MIN_IMAGE_SIDE_PX <= width_px <= MAX_IMAGE_SIDE_PX) and (
        MIN_IMAGE_SIDE_PX <= height_px <= MAX_IMAGE_SIDE_PX
    )
    return sides and width_px * height_px <= MAX_IMAGE_PIXELS


def check_sensor_name(name: str) -> None:
    """Raise :class:`SpecError` unless ``name`` matches :data:`SENSOR_NAME_PATTERN`."""
    if not (isinstance(name, str) and SENSOR_NAME_PATTERN.fullmatch(name)):
        raise SpecError("name", name, f"must be {SENSOR_NAME_RULE}")


@dataclass(frozen=True)
class LightingSpec:
    """Light of the scene; every parameter is continuous.

    ``kind`` picks the light model: ``day`` (sun with shadows plus sky ambient),
    ``overcast_rain`` (diffuse sky only, distance fog), ``night`` (no sun: the combine's
    headlights, the auger light and the tractor's lights as spot lights), ``dusk_dust``
    (a low sun, placed by ``sun_azimuth_deg``, far brighter than the lit cart). Radiances
    are relative linear units (a white diffuse surface facing a sun of 1.0 reads 1.0).
    Sun azimuth is measured in the world frame from +x (travel) toward +y (left).
    """

    kind: LightingKind = "day"
    sun_azimuth_deg: float = field(default=135.0, metadata=bounds(-360.0, 360.0, unit="deg"))
    sun_elevation_deg: float = field(default=45.0, metadata=bounds(-90.0, 90.0, unit="deg"))
    sun_radiance: float = field(default=1.0, metadata=bounds(0.0, 1e4))
    sky_radiance: float = field(default=0.25, metadata=bounds(0.0, 1e3))
    fog_density_per_m: float = field(default=0.0, metadata=bounds(0.0, 1.0, unit="1/m"))
    lamp_radiance: float = field(default=0.0, metadata=bounds(0.0, 1e4))
    lamp_cone_deg: float = field(default=35.0, metadata=bounds(1.0, 89.0, unit="deg"))

    def sun_direction_world(self) -> np.ndarray:
        """(3,) float64 unit vector from the scene toward the sun, world frame."""
        az = math.radians(self.sun_azimuth_deg)
        el = math.radians(self.sun_elevation_deg)
        return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


@dataclass(frozen=True)
class DustSpec:
    """Airborne dust raised where the stream lands (only while the auger pours)."""

    density_per_m3: float = field(default=0.0, metadata=bounds(0.0, 1e5, unit="1/m³"))
    cloud_radius_m: float = field(default=1.2, metadata=bounds(0.05, 10.0, unit="m"))
    particle_size_m: float = field(default=0.012, metadata=bounds(1e-4, 0.2, unit="m"))


@dataclass(frozen=True)
class MountSpec:
    """Where a sensor sits.

    ``auger``: on the unloading auger tube, ``along_tube`` from the pivot (0) to the boot
    (1), ``radial_deg`` around the tube (0 = underneath), looking along the tube's downward
    normal ("underneath" is the combine's down; image up toward the boot), then trimmed
    by ``pitch_deg`` (positive tilts the view toward the boot), ``yaw_deg`` (toward image
    right) and ``roll_deg`` (about the optical axis). ``combine``, ``cart``, ``world``:
    at ``xyz_m`` in that frame with yaw/pitch/roll ``yaw_deg``, ``pitch_deg``, ``roll_deg``
    of the optical axis from that frame's +x (pitch positive looks down).
    """

    kind: Literal["auger", "combine", "cart", "world"] = "auger"
    along_tube: float = field(default=0.6, metadata=bounds(0.0, 1.0))
    radial_deg: float = field(default=0.0, metadata=bounds(-180.0, 180.0, unit="deg"))
    xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = field(default=0.0, metadata=bounds(-360.0, 360.0, unit="deg"))
    pitch_deg: float = field(default=0.0, metadata=bounds(-90.0, 90.0, unit="deg"))
    roll_deg: float = field(default=0.0, metadata=bounds(-180.0, 180.0, unit="deg"))


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera (or the left camera of a stereo rig when ``baseline_m`` > 0).

    ``name`` follows :data:`SENSOR_NAME_PATTERN`. A scenario file's cameras have unique
    names and at most :data:`MAX_IMAGE_PIXELS` pixels each (checked by the scenario
    loader).
    """

    name: str = "camera"
    mount: MountSpec = field(default_factory=MountSpec)
    width_px: int = field(default=1280, metadata=bounds(8, MAX_IMAGE_SIDE_PX, unit="px"))
    height_px: int = field(default=720, metadata=bounds(8, MAX_IMAGE_SIDE_PX, unit="px"))
    hfov_deg: float = field(default=90.0, metadata=bounds(1.0, 170.0, unit="deg"))
    baseline_m: float = field(default=0.0, metadata=bounds(0.0, 2.0, unit="m"))
    imaging: ImagingSpec = field(default_factory=ImagingSpec)

    def __post_init__(self) -> None:
        check_sensor_name(self.name)


@dataclass(frozen=True)
class LidarMountSpec:
    """A LiDAR in the scene: a ``sensors`` LiDAR preset at a mount, with optional
    overrides of its range noise (``range_noise_m`` < 0 keeps the preset's). ``name``
    follows :data:`SENSOR_NAME_PATTERN`; a scenario file's LiDARs have unique names."""

    name: str = "lidar"
    preset: str = "ouster_os0_64"
    mount: MountSpec = field(default_factory=MountSpec)
    range_noise_m: float = field(default=-1.0, metadata=bounds(-1.0, 10.0, unit="m"))

    def __post_init__(self) -> None:
        check_sensor_name(self.name)


@dataclass(frozen=True, eq=False)
class WorldState:
    """Everything needed to draw time ``t_s``.

    Attributes
    ----------
    T_world_combine, T_world_tractor, T_world_cart:
        (4, 4) float64 poses (frame → world), m.
    auger_pivot_world_m, boot_world_m:
        (3,) float64 ends of the unloading auger tube in the world frame, m.
    grain:
        Grain surface over the cart interior (cart frame, m).
    flow_m3s:
        Auger flow, m³/s (0 = auger off).
    exit_velocity_cart_mps:
        (3,) float64 grain velocity leaving the boot, cart frame, m/s.
    impact_xy_m:
        Where the stream meets the surface, cart frame, m.
    seed:
        Seed for anything drawn at random in this frame (stream and dust particles).
    terrain:
        The ground's relief (:class:`scenes.field.Terrain`), None = the plane z = 0.
    plume:
        The dust the unload has raised (:class:`scenes.plume.DustPlume`, read at ``t_s``),
        None = no rising dust.
    motion:
        What the world was composed from, so that :func:`world_after` can compose it a
        moment later (None for a world made by hand: it then stands still).
    """

    t_s: float
    cart: CartSpec
    combine: CombineSpec
    tractor: TractorSpec
    T_world_combine: np.ndarray
    T_world_tractor: np.ndarray
    T_world_cart: np.ndarray
    auger_pivot_world_m: np.ndarray
    boot_world_m: np.ndarray
    grain: Heightmap
    flow_m3s: float
    exit_velocity_cart_mps: np.ndarray
    impact_xy_m: tuple[float, float]
    lighting: LightingSpec
    dust: DustSpec
    seed: int
    terrain: Terrain | None = None
    plume: DustPlume | None = None
    motion: WorldMotion | None = None

    @property
    def auger_on(self) -> bool:
        return self.flow_m3s > 0.0

    @property
    def boot_cart_m(self) -> np.ndarray:
        """(3,) float64 the boot point in the cart frame, m (with the auger's swing)."""
        T = np.asarray(self.T_world_cart, dtype=np.float64)
        return T[:3, :3].T @ (np.asarray(self.boot_world_m, dtype=np.float64) - T[:3, 3])


@dataclass(frozen=True, eq=False)
class WorldMotion:
    """What :func:`compose_world` composed a world from: the scenario, the boot's place
    over the cart as the plant set it (``boot_cart_m``, cart frame, m) and how fast the
    plant moves it (``boot_rate_cart_mps``, m/s), and the scenario's
    :class:`scenes.field.Field` (None when the field is off)."""

    scenario: Scenario
    boot_cart_m: tuple[float, float, float]
    boot_rate_cart_mps: tuple[float, float, float]
    field: Field | None
    #: The boot's true place over the cart, without the auger's swing: where the grain
    #: pours (``boot_cart_m`` itself unless the field moves the cart), cart frame, m.
    pour_cart_m: tuple[float, float, float]


def world_after(world: WorldState, dt_s: float) -> WorldState:
    """``world`` ``dt_s`` seconds later (or earlier, for dt_s < 0) as far as motion goes:
    the vehicles driven on, the boot moved at the plant's rate, the cart swung and the
    auger shaken as the field says; the grain, the flow, the stream's impact and the
    plume read at the new time stay those of ``world`` (an exposure is milliseconds). A
    world made without :class:`WorldMotion` is returned unchanged."""
    m = world.motion
    if m is None or dt_s == 0.0:
        return world
    boot = tuple(b + r * dt_s for b, r in zip(m.boot_cart_m, m.boot_rate_cart_mps, strict=True))
    return compose_world(
        m.scenario,
        world.t_s + dt_s,
        world.grain,
        (boot[0], boot[1], boot[2]),
        world.flow_m3s,
        world.impact_xy_m,
        field=m.field,
        plume=world.plume,
        boot_rate_cart_mps=m.boot_rate_cart_mps,
    )


def _array_bytes(value: object, depth: int) -> int:
    """Bytes of the numpy arrays in ``value``, looking ``depth`` levels into tuples, lists,
    dicts and objects' attributes."""
    if isinstance(value, np.ndarray):
        return int(value.nbytes)
    if depth <= 0:
        return 0
    if isinstance(value, dict):
        items: list[object] = list(value.values())
    elif isinstance(value, (tuple, list)):
        items = list(value)
    elif hasattr(value, "__dict__"):
        items = list(vars(value).values())
    else:
        return 0
    return sum(_array_bytes(item, depth - 1) for item in items)


def translation(xyz: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """(4, 4) float64 pure translation."""
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


class Timeline:
    """World states of a scenario over time, driven by the grain fill model (and, with
    rising dust, the dust plume it raises).

    Times may be asked in any order. While it steps, the timeline keeps copies of its
    plants (checkpoints) every few steps, at most :data:`CHECKPOINT_BUDGET_BYTES` of them
    (thinned evenly past it); a time is made from the latest state at hand at or before
    it (the current one, a checkpoint, or t = 0), so an earlier time than the last one
    replays from a checkpoint instead of from t = 0. The plants are deterministic and a
    checkpoint is an exact copy, so the answer does not depend on the order the times
    were asked in.
    """

    def __init__(self, scenario: Scenario) -> None:
        from scenes.field import Field

        self.scenario = scenario
        self.field = Field(scenario) if Field.active(scenario) else None
        self._model: GrainFillModel | None = None
        self._plume: DustPlume | None = None
        self._steps = 0
        self._checkpoint_steps = MIN_CHECKPOINT_STEPS
        self._checkpoints: dict[int, tuple[tuple[GrainFillModel, DustPlume | None], int]] = {}

    def _restart(self) -> None:
        from scenes.plume import DustPlume

        self._model = self.scenario.fill_model()
        self._plume = DustPlume.of(self.scenario)
        self._steps = 0

    def _resume(self, target_steps: int) -> GrainFillModel:
        """The fill model at the latest state at hand at or before ``target_steps`` steps:
        the current one, a copy of the latest checkpoint, or a new one at t = 0."""
        kept = max((k for k in self._checkpoints if k <= target_steps), default=-1)
        current = self._steps if self._model is not None and self._steps <= target_steps else -1
        if kept > current:
            plants, _ = self._checkpoints[kept]
            self._model, self._plume = copy.deepcopy(plants)
            self._steps = kept
        elif current < 0:
            self._restart()
        assert self._model is not None  # set by one of the branches or before
        return self._model

    def _checkpoint(self) -> None:
        """Keep a copy of the plants at the current step. While checkpoints of this size
        at the current spacing over the whole scenario would pass
        :data:`CHECKPOINT_BUDGET_BYTES`, the spacing doubles, keeping the checkpoints at
        its multiples: each one kept was at most the budget over the number the spacing
        gives, so together they are within it."""
        assert self._model is not None  # checkpoints are taken while stepping it
        plants = copy.deepcopy((self._model, self._plume))
        size = _array_bytes(plants, _ARRAY_BYTES_DEPTH)
        self._checkpoints[self._steps] = (plants, size)
        last = self._steps_at(self.scenario.duration_s)
        while (last // self._checkpoint_steps) * size > CHECKPOINT_BUDGET_BYTES:
            self._checkpoint_steps *= 2
        self._checkpoints = {
            k: v for k, v in self._checkpoints.items() if k % self._checkpoint_steps == 0
        }

    def _steps_at(self, t_s: float) -> int:
        """Fill steps made by ``t_s``."""
        return math.floor(t_s / self.scenario.fill.dt_s + 1e-9)

    @property
    def checkpoint_steps(self) -> tuple[int, ...]:
        """The step counts of the checkpoints kept, in increasing order."""
        return tuple(sorted(self._checkpoints))

    def world_at(self, t_s: float) -> WorldState:
        """The world at ``t_s`` seconds (0 <= t_s <= duration)."""
        s = self.scenario
        if not (math.isfinite(t_s) and 0.0 <= t_s <= s.duration_s):
            raise ValueError(f"t_s must be in [0, {s.duration_s:g}] s, got {t_s!r}")
        dt = s.fill.dt_s
        target_steps = self._steps_at(t_s)
        model = self._resume(target_steps)
        while self._steps < target_steps:
            t0 = self._steps * dt
            boot, flow = self._boot_cart(t0), s.unload.flow_m3s(t0)
            if self.field is not None or self._plume is not None:
                world = self._state(t0, model)
                if self._plume is not None:
                    self._plume.emit(t0, dt, world)
                assert world.motion is not None  # compose_world sets it
                boot = world.motion.pour_cart_m
            model.step(boot, flow, dt)
            self._steps += 1
            if self._steps % self._checkpoint_steps == 0 and self._steps not in self._checkpoints:
                self._checkpoint()
        return self._state(t_s, model)

    def _boot_cart(self, t_s: float) -> tuple[float, float, float]:
        x, y = self.scenario.unload.boot_xy_m(t_s)
        return (x, y, self.scenario.combine.boot_height_m)

    def _state(self, t_s: float, model: GrainFillModel) -> WorldState:
        boot_cart = self._boot_cart(t_s)
        flow = self.scenario.unload.flow_m3s(t_s)
        if self.field is None and self._plume is None:
            return compose_world(
                self.scenario, t_s, model.heightmap, boot_cart, flow, model.impact_point(boot_cart)
            )
        return compose_world(
            self.scenario,
            t_s,
            model.heightmap,
            boot_cart,
            flow,
            model.impact_point,
            field=self.field,
            plume=self._plume,
            boot_rate_cart_mps=(self.scenario.unload.boot_x_rate_mps(t_s), 0.0, 0.0),
        )


def compose_world(
    scenario: Scenario,
    t_s: float,
    grain: Heightmap,
    boot_cart_m: tuple[float, float, float],
    flow_m3s: float,
    impact_xy_m: tuple[float, float] | Callable[[tuple[float, float, float]], tuple[float, float]],
    *,
    field: Field | None = None,
    plume: DustPlume | None = None,
    boot_rate_cart_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> WorldState:
    """The world of ``scenario`` at ``t_s`` with the auger boot at ``boot_cart_m`` (cart
    frame, m; z above the lowest floor point): the combine drives at the scenario's ground
    speed, the cart is placed under the boot, the tractor ahead of the cart. ``grain``: the
    surface (cart frame); ``flow_m3s``: the auger's flow (0 = off); ``impact_xy_m``: where
    the stream lands (cart frame, m), or a function of the boot's place over the cart that
    says (the fill model's ``impact_point``).

    ``field``: the scenario's :class:`scenes.field.Field` when any of its effects is on
    (made here when None and the scenario needs one). The vehicles then ride the terrain,
    the cart swings on its hitch and the auger shakes: ``boot_cart_m`` places the tractor
    as in the aligned layout, the cart follows it, and the boot's true place over the cart
    (``motion.pour_cart_m``) is where the grain goes and what a function ``impact_xy_m``
    is asked. ``plume``: the dust raised so far; ``boot_rate_cart_mps``: how fast the
    plant moves the boot over the cart (for :func:`world_after`)."""
    s = scenario
    combine, cart, tractor = s.combine, s.cart, s.tractor
    if field is None:
        from scenes.field import Field

        if Field.active(s):
            field = Field(s)
    T_world_combine = translation((s.ground_speed_mps * t_s, 0.0, 0.0))
    boot_combine = np.array(
        [
            combine.boot_forward_m,
            combine.auger_reach_m,
            cart.floor_height_m + combine.boot_height_m,
        ]
    )
    boot_world = T_world_combine[:3, :3] @ boot_combine + T_world_combine[:3, 3]
    cart_origin = boot_world - np.array(
        [boot_cart_m[0], boot_cart_m[1], boot_world[2] - cart.floor_height_m]
    )
    T_world_cart = translation(cart_origin)
    T_world_tractor = translation(
        (cart_origin[0] + tractor.antenna_to_cart_centre_m, cart_origin[1], 0.0)
    )
    pivot_combine = np.array(
        [combine.boot_forward_m, 0.5 * combine.width_m, 0.8 * combine.height_m]
    )
    pivot_world = T_world_combine[:3, :3] @ pivot_combine + T_world_combine[:3, 3]
    pour = (float(boot_cart_m[0]), float(boot_cart_m[1]), float(boot_cart_m[2]))
    if field is not None:
        poses = field.poses(
            t_s,
            (float(T_world_combine[0, 3]), float(T_world_combine[1, 3])),
            boot_combine,
            pivot_combine,
            (float(T_world_tractor[0, 3]), float(T_world_tractor[1, 3])),
            flow_m3s > 0.0,
        )
        T_world_combine, T_world_tractor = poses.T_world_combine, poses.T_world_tractor
        T_world_cart = poses.T_world_cart
        pivot_world, boot_world = poses.auger_pivot_world_m, poses.boot_world_m
        pour = poses.boot_cart_m
    impact = impact_xy_m(pour) if callable(impact_xy_m) else impact_xy_m
    return WorldState(
        t_s=float(t_s),
        cart=cart,
        combine=combine,
        tractor=tractor,
        T_world_combine=T_world_combine,
        T_world_tractor=T_world_tractor,
        T_world_cart=T_world_cart,
        auger_pivot_world_m=pivot_world,
        boot_world_m=boot_world,
        grain=grain,
        flow_m3s=float(flow_m3s),
        exit_velocity_cart_mps=np.array(combine.exit_velocity_cart_mps()),
        impact_xy_m=impact,
        lighting=s.lighting,
        dust=s.dust,
        seed=s.seed,
        terrain=None if field is None else field.terrain,
        plume=plume,
        motion=WorldMotion(
            s,
            (float(boot_cart_m[0]), float(boot_cart_m[1]), float(boot_cart_m[2])),
            boot_rate_cart_mps,
            field,
            pour,
        ),
    )
