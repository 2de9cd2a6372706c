"""What the sensors' calibration gets wrong: a seeded rigid error between where a sensor
is and where its calibration says it is (the scenario's ``calibration_error`` section;
docs/calibration.md).

A real IPM is given its rig's extrinsic calibration, never the rig's true pose, and the
cart-mounted benchmark LiDAR is calibrated against the cart (seed section 3.1.3; its ground
calibration is Eq. 3.10 of section 3.1.4). Each calibration is off by a small rigid
transform, the *offset* :math:`E`: a sensor whose true pose in its parent frame is
``T_parent_sensor`` is believed to be at ``T_parent_sensor @ E``, so :math:`E` is the
calibrated sensor frame expressed in the true one.

:func:`calibration_offset` draws :math:`E` for one calibrated part of a scenario: a
rotation of exactly ``rotation_deg`` about a seeded unit axis, and a translation of length
exactly ``translation_m`` along a seeded unit direction (the sensor frame's axes, m). The
two parts :data:`CALIBRATED_PARTS` draw from independent streams of the scenario seed.

A stereo rig on the auger is calibrated with the tube at rest: :func:`world_at_rest` is a
world with the vibration's swing taken out of the auger, which the calibrated rig is
placed in (:mod:`sensors.calibration`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from scenes.specs import bounds
from scenes.world import WorldState, compose_world

#: The parts whose calibration is off, each with a draw of its own: the stereo rig's
#: extrinsics (left camera pose) and the benchmark LiDAR's pose in the cart frame.
CALIBRATED_PARTS = ("stereo", "lidar")
#: Default rotation error of a calibration, degrees (chosen: a target-based extrinsic
#: calibration of a camera or LiDAR to its vehicle frame is good to a few tenths of a
#: degree; 0.2° moves a point by 0.7-2.8 cm at the 2-8 m the sensors see the cart from,
#: below the IPM's 5 cm height step, so the default error is present without dominating).
DEFAULT_ROTATION_DEG = 0.2
#: Default translation error of a calibration, m (chosen: about a centimetre is what such
#: a calibration locates a sensor's optical centre to; also below the 5 cm height step).
DEFAULT_TRANSLATION_M = 0.01
#: Largest rotation error a scenario may ask for, degrees (chosen: beyond 10° the sensor
#: is mounted wrongly rather than calibrated badly).
MAX_ROTATION_DEG = 10.0
#: Largest translation error a scenario may ask for, m (chosen: a metre is more than the
#: size of any mount bracket; beyond it the calibration names another place).
MAX_TRANSLATION_M = 1.0
#: Spawn key of the calibration draws, followed by the part's index in
#: :data:`CALIBRATED_PARTS` (distinct from the field's keys 1-3 and the lens dirt's 4,
#: and from every frame's ``SeedSequence([seed, frame])``, which has no spawn key).
_CALIBRATION_KEY = 5
#: Shortest standard-normal draw normalised to a unit vector (chosen: far below any
#: draw's length in practice; a shorter one is drawn again, so no direction is 0/0).
_MIN_DRAW_NORM = 1e-12


@dataclass(frozen=True)
class CalibrationErrorSpec:
    """How far each sensor's calibration is off: a rotation of ``rotation_deg`` about a
    seeded axis and a translation of ``translation_m`` along a seeded direction, drawn per
    part (:func:`calibration_offset`). Both 0 = perfectly calibrated sensors."""

    rotation_deg: float = field(
        default=DEFAULT_ROTATION_DEG, metadata=bounds(0.0, MAX_ROTATION_DEG, unit="deg")
    )
    translation_m: float = field(
        default=DEFAULT_TRANSLATION_M, metadata=bounds(0.0, MAX_TRANSLATION_M, unit="m")
    )

    @property
    def zero(self) -> bool:
        """True when the calibration is exact (its offset is the identity)."""
        return self.rotation_deg == 0.0 and self.translation_m == 0.0


def _check_spec(spec: CalibrationErrorSpec) -> None:
    """ValueError (one line) when a field of ``spec`` is not a finite number within the
    bounds its metadata declares."""
    for f in dataclasses.fields(CalibrationErrorSpec):
        value = getattr(spec, f.name)
        lo, hi, _ = f.metadata["bounds"]
        ok = (
            isinstance(value, int | float)
            and not isinstance(value, bool)
            and math.isfinite(value)
            and lo <= value <= hi
        )
        if not ok:
            raise ValueError(
                f"calibration_error.{f.name} must be a finite number in [{lo:g}, {hi:g}] "
                f"{f.metadata['unit']}, got {value!r}"
            )


def calibration_rng(seed: int, part: str) -> np.random.Generator:
    """The generator of ``part``'s calibration draw for scenario ``seed``:
    ``default_rng(SeedSequence(seed, spawn_key=(5, index of part)))``."""
    if part not in CALIBRATED_PARTS:
        raise ValueError(
            f"part must be one of {', '.join(map(repr, CALIBRATED_PARTS))}, got {part!r}"
        )
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    key = (_CALIBRATION_KEY, CALIBRATED_PARTS.index(part))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=key))


def _unit_vector(rng: np.random.Generator) -> np.ndarray:
    """A direction uniform on the sphere, (3,) float64."""
    while True:
        v = rng.standard_normal(3)
        norm = float(np.linalg.norm(v))
        if norm >= _MIN_DRAW_NORM:
            return v / norm


def rotation_about(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """(3, 3) float64 right-handed rotation by ``angle_rad`` about the unit ``axis`` (3,)
    (Rodrigues: I + sin θ K + (1 − cos θ) K², K the cross-product matrix of the axis)."""
    x, y, z = (float(a) for a in axis)
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1.0 - math.cos(angle_rad)) * (K @ K)


def calibration_offset(spec: CalibrationErrorSpec, seed: int, part: str) -> np.ndarray:
    """(4, 4) float64 offset ``E`` of ``part``'s calibration (module docstring) for scenario
    ``seed``: rotation by exactly ``spec.rotation_deg`` about a unit axis, then translation
    of norm ``spec.translation_m`` along a unit direction, both drawn (in that order, always
    both) from :func:`calibration_rng`. Zero error gives exactly ``np.eye(4)``; the same
    inputs give the same bytes. ``part`` is one of :data:`CALIBRATED_PARTS`."""
    _check_spec(spec)
    rng = calibration_rng(seed, part)
    axis = _unit_vector(rng)
    direction = _unit_vector(rng)
    E = np.eye(4)
    if spec.rotation_deg != 0.0:
        E[:3, :3] = rotation_about(axis, math.radians(spec.rotation_deg))
    if spec.translation_m != 0.0:
        E[:3, 3] = spec.translation_m * direction
    return E


def world_at_rest(world: WorldState) -> WorldState:
    """``world`` with the auger tube at rest: the boot where it would be without the
    vibration's swing (what a mount's calibration describes), everything else the same.

    A world without a swing (no vibration modes, the auger off, or made by hand without
    :class:`scenes.world.WorldMotion`) is returned as it is. Otherwise the world is
    composed again from what it was composed from with the auger off, which takes the
    swing and nothing else out of the poses; only ``boot_world_m`` is taken from it."""
    m = world.motion
    if m is None or m.field is None or not world.auger_on or not m.scenario.vibration.modes:
        return world
    still = compose_world(
        m.scenario,
        world.t_s,
        world.grain,
        m.boot_cart_m,
        0.0,
        world.impact_xy_m,
        field=m.field,
        plume=world.plume,
        boot_rate_cart_mps=m.boot_rate_cart_mps,
    )
    return dataclasses.replace(world, boot_world_m=still.boot_world_m)
