"""The field an unload happens in: terrain under the vehicles, the cart swinging on its
hitch, and the auger shaking while it runs (seed sections 5.2 and 6.1: the field tests
this simulator's clean world leaves out).

Each effect is a scenario knob; with all of them off :func:`scenes.world.compose_world`
places the vehicles as it always has (pure translations on the plane z = 0).

Terrain (``terrain``)
    A seeded, band-limited random field h(x, y) over the whole world: the sum of
    :data:`TERRAIN_MODES` (32) cosines with uniform random phases and wave vectors drawn from a
    two-dimensional Gaussian of variance 2/ℓ² per axis (ℓ = ``correlation_length_m``),
    scaled so that the field's standard deviation is ``roughness_m``. Its covariance is
    then roughness² · exp(−r²/ℓ²): a Gaussian spectrum, negligible beyond a few 1/ℓ
    (wave vectors beyond 3 standard deviations are drawn again, so the field is
    band-limited). It is evaluated exactly at any point (no grid). Each vehicle rests on
    it as a rigid body on three supports (:mod:`scenes.running_gear`): the tractor and
    the combine on the two wheels of their rigid axle and the pivot of the other, the
    cart on its two wheels and its hitch eye, which sits on the tractor's drawbar. The
    supports are points (a tyre's contact patch does not move as it tilts); the three
    heights are met to 1e-10 m by Newton's method (:mod:`scenes.field_kernel`). Grain,
    walls, rim and every sensor mounted on a vehicle move with it; the grain heightmap
    stays in the cart frame. The fill model pours at the boot's true place over the cart.

Articulation (``articulation``)
    The cart follows the tractor through the one-trailer kinematics, cart yaw rate
    = v / L · sin(tractor yaw − cart yaw), L the distance from the cart's axle to its
    hitch eye. Written over the distance travelled s = v·t it is dψc/ds = sin(ψt − ψc)/L,
    integrated once per scenario with RK4 (:data:`ARTICULATION_STEP_M`); v is the
    scenario's ground speed (Machine Sync's corrections, at most a few percent of it,
    change how fast the cart catches up, not where it goes). The tractor's driver
    weaves: its antenna's lateral offset is Σ a·sin(2π s/λ + φ) over three seeded
    components (wavelengths λ, λ/1.9, λ/3.7, amplitudes ``weave_m`` · (1, 0.5, 0.25)/1.146
    so the largest possible sum is about ``weave_m``) and its heading is the slope of that
    path. The cart starts aligned with the tractor. GNSS sees only the tractor
    (Eq. 5.1-5.4), so the swing is an offset nothing measures.

Vibration (``vibration``)
    While the auger pours, the tube swings rigidly about its pivot: ``modes`` of
    amplitude ``amplitude_deg`` and frequency ``frequency_hz`` with seeded phases,
    ``vertical`` ones about the horizontal axis across the tube (the boot bobs),
    ``lateral`` ones about the combine's vertical axis. Every mount on the tube moves
    with it (:func:`sensors.mounts.mount_pose` reads the tube from the world state). The
    seed gives no figures; the presets' values are chosen and say so. The fill model
    pours at the boot's place without the swing (a few centimetres at a few hertz, below
    the fill model's cell).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from scenes.running_gear import (
    HITCH_EYE_HEIGHT_M,
    cart_contacts,
    cart_hitch_eye,
    combine_contacts,
    tractor_contacts,
)
from scenes.specs import bounds

if TYPE_CHECKING:
    from scenes.scenario import Scenario

#: Cosines summed in the terrain field (chosen: enough for a Gaussian-looking field with
#: no visible periodicity over a field's width, cheap to evaluate at a few points).
TERRAIN_MODES = 32
#: Step of the articulation's RK4 over the distance travelled, m (chosen: 1/100 of the
#: shortest weave wavelength the bounds allow; the cart's yaw changes smoothly).
ARTICULATION_STEP_M = 0.05
#: Relative amplitudes and wavelengths of the weave's three components (chosen).
WEAVE_AMPLITUDES = (1.0, 0.5, 0.25)
WEAVE_WAVELENGTH_RATIOS = (1.0, 1.0 / 1.9, 1.0 / 3.7)
#: Spawn keys of the field's seeded draws (distinct from every frame's
#: ``SeedSequence([seed, frame])``, which has no spawn key).
_TERRAIN_KEY, _WEAVE_KEY, _VIBRATION_KEY = 1, 2, 3


@dataclass(frozen=True)
class TerrainSpec:
    """The ground's relief: standard deviation ``roughness_m`` of the random field,
    correlation length ``correlation_length_m``, ``seed`` of the draw, on a hillside of
    ``slope_deg`` rising toward ``slope_azimuth_deg`` (world frame, from +x toward +y).
    Both 0 = the flat plane z = 0 (today's world)."""

    roughness_m: float = field(default=0.0, metadata=bounds(0.0, 0.5, unit="m"))
    correlation_length_m: float = field(default=10.0, metadata=bounds(2.0, 500.0, unit="m"))
    seed: int = field(default=0, metadata=bounds(0, 2**32 - 1))
    slope_deg: float = field(default=0.0, metadata=bounds(0.0, 15.0, unit="deg"))
    slope_azimuth_deg: float = field(default=0.0, metadata=bounds(-360.0, 360.0, unit="deg"))

    @property
    def flat(self) -> bool:
        """True for the plane z = 0."""
        return self.roughness_m == 0.0 and self.slope_deg == 0.0


@dataclass(frozen=True)
class ArticulationSpec:
    """The cart on its hitch: ``enabled`` lets it swing (off = rigidly aligned with the
    tractor, today's world); the tractor weaves by about ``weave_m`` over
    ``weave_wavelength_m`` of travel (``seed`` draws the phases)."""

    enabled: bool = False
    weave_m: float = field(default=0.0, metadata=bounds(0.0, 3.0, unit="m"))
    weave_wavelength_m: float = field(default=60.0, metadata=bounds(20.0, 2000.0, unit="m"))
    seed: int = field(default=0, metadata=bounds(0, 2**32 - 1))


@dataclass(frozen=True)
class VibrationMode:
    """One swing of the auger tube about its pivot."""

    amplitude_deg: float = field(default=0.2, metadata=bounds(0.0, 3.0, unit="deg"))
    frequency_hz: float = field(default=3.0, metadata=bounds(0.1, 60.0, unit="Hz"))
    axis: Literal["vertical", "lateral"] = "vertical"


@dataclass(frozen=True)
class VibrationSpec:
    """The auger's swing while it pours: ``modes`` (none = still, today's world) and the
    ``seed`` of their phases."""

    modes: tuple[VibrationMode, ...] = ()
    seed: int = field(default=0, metadata=bounds(0, 2**32 - 1))


def _rng(seed: int, key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))


@dataclass(frozen=True, eq=False)
class Terrain:
    """The terrain field of a :class:`TerrainSpec` (module docstring): h(x, y) =
    ``amp`` · Σ cos(kx·x + ky·y + phase) over the modes + kx[-1]·x + ky[-1]·y. ``kx``,
    ``ky``, ``phase`` are (n + 1,) float64 (rad/m, rad): n modes, then the hillside's
    gradient (its phase is 0 and unused); ``amp`` is each cosine's amplitude, m."""

    kx: np.ndarray
    ky: np.ndarray
    phase: np.ndarray
    amp: float

    @classmethod
    def from_spec(cls, spec: TerrainSpec) -> Terrain:
        rng = _rng(spec.seed, _TERRAIN_KEY)
        sigma = math.sqrt(2.0) / spec.correlation_length_m
        k = rng.standard_normal((TERRAIN_MODES, 2))
        while True:
            far = np.hypot(k[:, 0], k[:, 1]) > 3.0
            if not far.any():
                break
            k[far] = rng.standard_normal((int(far.sum()), 2))
        phase = rng.uniform(0.0, 2.0 * math.pi, TERRAIN_MODES)
        amp = spec.roughness_m * math.sqrt(2.0 / TERRAIN_MODES)
        grade = math.tan(math.radians(spec.slope_deg))
        azimuth = math.radians(spec.slope_azimuth_deg)
        return cls(
            np.append(k[:, 0] * sigma, grade * math.cos(azimuth)),
            np.append(k[:, 1] * sigma, grade * math.sin(azimuth)),
            np.append(phase, 0.0),
            amp,
        )

    def height(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> np.ndarray:
        """Terrain height at world (x, y), m, the shape of the broadcast inputs."""
        x, y = np.broadcast_arrays(
            np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64)
        )
        from scenes import field_kernel as kernel

        flat = kernel.terrain_heights(
            self.kx,
            self.ky,
            self.phase,
            self.amp,
            np.ascontiguousarray(x).ravel(),
            np.ascontiguousarray(y).ravel(),
        )
        return flat.reshape(x.shape)

    def height_at(self, x_m: float, y_m: float) -> float:
        """Terrain height at one world point (x, y), m: :meth:`height` without the
        array's round trip (the same kernel, the same bits)."""
        from scenes import field_kernel as kernel

        return float(
            kernel.terrain_height(self.kx, self.ky, self.phase, self.amp, float(x_m), float(y_m))
        )

    def gradient(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> np.ndarray:
        """(..., 2) ∂h/∂x, ∂h/∂y at world (x, y), the shape of the broadcast inputs."""
        x, y = np.broadcast_arrays(
            np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64)
        )
        n = self.kx.size - 1
        a = x[..., None] * self.kx[:n] + y[..., None] * self.ky[:n] + self.phase[:n]
        s = np.sin(a)
        gx = -self.amp * (s @ self.kx[:n]) + self.kx[n]
        gy = -self.amp * (s @ self.ky[:n]) + self.ky[n]
        return np.stack([gx, gy], axis=-1)


@dataclass(frozen=True, eq=False)
class RestPose:
    """A vehicle at rest on the terrain: ``T`` (4, 4) vehicle → world, ``pitch_rad``
    (positive nose down), ``roll_rad`` (positive lifts the left side), both about the
    vehicle's heading ``yaw_rad``."""

    T: np.ndarray
    yaw_rad: float
    pitch_rad: float
    roll_rad: float


def pose_matrix(yaw: float, pitch: float, roll: float, origin: np.ndarray) -> np.ndarray:
    """(4, 4) float64 with rotation Rz(yaw)·Ry(pitch)·Rx(roll) and translation ``origin``."""
    T = np.eye(4)
    from scenes import field_kernel as kernel

    T[:3, :3] = kernel.rotation(float(yaw), float(pitch), float(roll))
    T[:3, 3] = origin
    return T


_FLAT = Terrain(np.zeros(1), np.zeros(1), np.zeros(1), 0.0)


def rest_on_ground(
    terrain: Terrain | None, contacts: np.ndarray, yaw_rad: float, x_m: float, y_m: float
) -> RestPose:
    """A body at heading ``yaw_rad`` whose origin is over world (``x_m``, ``y_m``), resting
    its three ``contacts`` (3, 3) (body frame, m) on ``terrain`` (None = the plane z = 0)."""
    t = _FLAT if terrain is None else terrain
    c = np.ascontiguousarray(contacts, dtype=np.float64)
    from scenes import field_kernel as kernel

    pitch, roll, oz, ok = kernel.rest_ground(t.kx, t.ky, t.phase, t.amp, c, yaw_rad, x_m, y_m)
    if not ok:
        raise ValueError("rest_on_ground: the supports found no resting pose on the terrain")
    return RestPose(
        pose_matrix(yaw_rad, pitch, roll, np.array([x_m, y_m, oz])), yaw_rad, pitch, roll
    )


def rest_hitched(
    terrain: Terrain | None,
    wheels: np.ndarray,
    eye: np.ndarray,
    drawbar_world_m: np.ndarray,
    yaw_rad: float,
) -> RestPose:
    """A trailer at heading ``yaw_rad`` with its hitch ``eye`` (3,) (body frame) on
    ``drawbar_world_m`` (3,) and its two ``wheels`` (2, 3) contacts on ``terrain``."""
    t = _FLAT if terrain is None else terrain
    w = np.ascontiguousarray(wheels, dtype=np.float64)
    e = np.ascontiguousarray(eye, dtype=np.float64)
    d = np.ascontiguousarray(drawbar_world_m, dtype=np.float64)
    from scenes import field_kernel as kernel

    pitch, roll, ok = kernel.rest_hitched(t.kx, t.ky, t.phase, t.amp, w, e, d, yaw_rad)
    if not ok:
        raise ValueError("rest_hitched: the supports found no resting pose on the terrain")
    R = kernel.rotation(yaw_rad, pitch, roll)
    return RestPose(pose_matrix(yaw_rad, pitch, roll, d - R @ e), yaw_rad, pitch, roll)


def steady_articulation_rad(hitch_length_m: float, radius_m: float) -> float:
    """The articulation a tractor on a circle of ``radius_m`` settles the cart at:
    asin(L / R) (from the one-trailer kinematics with both yaw rates v/R)."""
    return math.asin(hitch_length_m / radius_m)


def cart_yaw_rate(
    speed_mps: float, hitch_length_m: float, tractor_yaw: float, cart_yaw: float
) -> float:
    """The one-trailer kinematics: cart yaw rate v / L · sin(ψt − ψc), rad/s."""
    return speed_mps / hitch_length_m * math.sin(tractor_yaw - cart_yaw)


def articulation_length_m(scenario: Scenario) -> float:
    """Distance from the cart's axle (cart x = 0) to its hitch eye, m."""
    return float(cart_hitch_eye(scenario.cart)[0])


@dataclass(frozen=True, eq=False)
class FieldPoses:
    """Where the field puts everything at one time (see :class:`Field`)."""

    T_world_combine: np.ndarray
    T_world_tractor: np.ndarray
    T_world_cart: np.ndarray
    auger_pivot_world_m: np.ndarray
    boot_world_m: np.ndarray
    #: The boot's place over the cart without the auger's swing (what the fill model pours
    #: at), cart frame, m.
    boot_cart_m: tuple[float, float, float]
    tractor_yaw_rad: float
    cart_yaw_rad: float
    #: d(cart yaw)/dt, rad/s (for what moves during an exposure).
    cart_yaw_rate_rad_s: float


class Field:
    """The field effects of one scenario (module docstring): the terrain, the
    articulation integrated over the scenario's travel, the vibration's phases.
    Thread-safe: nothing changes after construction."""

    def __init__(self, scenario: Scenario) -> None:
        s = scenario
        self.scenario = s
        self.terrain = None if s.terrain.flat else Terrain.from_spec(s.terrain)
        art = s.articulation
        self.articulated = art.enabled
        self.hitch_length_m = articulation_length_m(s)
        rng = _rng(art.seed, _WEAVE_KEY)
        norm = sum(WEAVE_AMPLITUDES)
        self._weave_amps = np.array([art.weave_m * a / norm for a in WEAVE_AMPLITUDES])
        self._weave_lambdas = np.array(
            [art.weave_wavelength_m * r for r in WEAVE_WAVELENGTH_RATIOS]
        )
        self._weave_phases = rng.uniform(0.0, 2.0 * math.pi, len(WEAVE_AMPLITUDES))
        if not self.articulated:
            self._weave_amps[:] = 0.0
        # The table runs a second past both ends of the run, so that the poses a
        # moment before t = 0 or after the end (an exposure's sub-frames) are defined.
        self._s_end = s.ground_speed_mps * (s.duration_s + 1.0)
        from scenes import field_kernel as kernel

        self._yaw_table = kernel.cart_yaw_table(
            self._weave_amps,
            self._weave_lambdas,
            self._weave_phases,
            self.hitch_length_m,
            max(self._s_end, ARTICULATION_STEP_M),
            ARTICULATION_STEP_M,
        )
        vib = s.vibration
        vrng = _rng(vib.seed, _VIBRATION_KEY)
        self._modes = [
            (
                math.radians(m.amplitude_deg),
                2.0 * math.pi * m.frequency_hz,
                float(vrng.uniform(0.0, 2.0 * math.pi)),
                m.axis,
            )
            for m in vib.modes
        ]
        self._combine_contacts = combine_contacts(s.combine)
        self._tractor_contacts = tractor_contacts(s.tractor)
        self._cart_wheels = cart_contacts(s.cart)
        self._cart_eye = cart_hitch_eye(s.cart)
        # Where the hitch eye sits on the tractor in the aligned layout, tractor frame.
        self._drawbar_tractor = np.array(
            [self._cart_eye[0] - s.tractor.antenna_to_cart_centre_m, 0.0, HITCH_EYE_HEIGHT_M]
        )
        self._mode_amps = np.array([m[0] for m in self._modes], dtype=np.float64)
        self._mode_omegas = np.array([m[1] for m in self._modes], dtype=np.float64)
        self._mode_phases = np.array([m[2] for m in self._modes], dtype=np.float64)
        self._mode_vertical = np.array([m[3] == "vertical" for m in self._modes], dtype=bool)
        t = _FLAT if self.terrain is None else self.terrain
        # What field_kernel.field_state takes that stays the same all run, in its order.
        self._constants = (
            t.kx,
            t.ky,
            t.phase,
            t.amp,
            self._combine_contacts,
            self._tractor_contacts,
            self._cart_wheels,
            self._cart_eye,
            self._drawbar_tractor,
            self._weave_amps,
            self._weave_lambdas,
            self._weave_phases,
            self._yaw_table,
            ARTICULATION_STEP_M,
            self.hitch_length_m,
            self.articulated,
            self._mode_amps,
            self._mode_omegas,
            self._mode_phases,
            self._mode_vertical,
            float(s.ground_speed_mps),
        )

    @staticmethod
    def active(scenario: Scenario) -> bool:
        """True when any field effect is on (terrain, articulation or vibration)."""
        return (
            not scenario.terrain.flat
            or scenario.articulation.enabled
            or len(scenario.vibration.modes) > 0
        )

    def weave(self, s_m: float) -> tuple[float, float]:
        """(lateral offset m, heading rad) of the tractor after ``s_m`` of travel."""
        from scenes import field_kernel as kernel

        y, dy = kernel.weave_offset(self._weave_amps, self._weave_lambdas, self._weave_phases, s_m)
        return float(y), math.atan(dy)

    def cart_yaw(self, s_m: float) -> float:
        """The cart's yaw after ``s_m`` of travel, rad (0 without articulation): the RK4
        table read by cubic Hermite interpolation with the kinematics' own slope at the
        nodes (error O(step⁴), like the table's)."""
        if not self.articulated:
            return 0.0
        from scenes import field_kernel as kernel

        return float(
            kernel.cart_yaw_at(
                self._yaw_table,
                ARTICULATION_STEP_M,
                self._weave_amps,
                self._weave_lambdas,
                self._weave_phases,
                self.hitch_length_m,
                s_m,
            )
        )

    def vibration_angles(self, t_s: float) -> tuple[float, float]:
        """(vertical, lateral) swing of the auger at ``t_s`` while it pours, rad."""
        v = lat = 0.0
        for amp, omega, phase, axis in self._modes:
            a = amp * math.sin(omega * t_s + phase)
            if axis == "vertical":
                v += a
            else:
                lat += a
        return v, lat

    def poses(
        self,
        t_s: float,
        combine_xy_m: tuple[float, float],
        boot_combine_m: np.ndarray,
        pivot_combine_m: np.ndarray,
        tractor_xy_m: tuple[float, float],
        auger_on: bool,
    ) -> FieldPoses:
        """Every pose at ``t_s``: the combine's antenna over ``combine_xy_m``, the tractor's
        nominal antenna over ``tractor_xy_m`` (the aligned layout's), the boot and pivot
        at those combine-frame points (3,) m."""
        from scenes import field_kernel as kernel

        poses, points, tractor_yaw, cart_yaw, rate, ok = kernel.field_state(
            *self._constants,
            float(t_s),
            float(combine_xy_m[0]),
            float(combine_xy_m[1]),
            float(tractor_xy_m[0]),
            float(tractor_xy_m[1]),
            np.ascontiguousarray(boot_combine_m, dtype=np.float64),
            np.ascontiguousarray(pivot_combine_m, dtype=np.float64),
            bool(auger_on),
        )
        if not ok:
            raise ValueError(f"the vehicles found no resting pose on the terrain at {t_s:g} s")
        boot_cart = points[2]
        return FieldPoses(
            T_world_combine=poses[0],
            T_world_tractor=poses[1],
            T_world_cart=poses[2],
            auger_pivot_world_m=points[1],
            boot_world_m=points[0],
            boot_cart_m=(float(boot_cart[0]), float(boot_cart[1]), float(boot_cart[2])),
            tractor_yaw_rad=tractor_yaw,
            cart_yaw_rad=cart_yaw,
            cart_yaw_rate_rad_s=rate,
        )
