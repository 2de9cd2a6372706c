"""GNSS relative position of tractor and combine (seed section 5.1.1, Eq. 5.1-5.4).

Frames and conventions
----------------------
* Local level frame ``L`` (the world axes of seed Fig. 5.3): origin at a reference point on
  the ground, x north, y west, z up; metres. Fixes are simulated in this frame; the
  flat-Earth conversions :func:`geodetic_to_local` / :func:`local_to_geodetic`
  (equirectangular about the origin, radius ``EARTH_RADIUS_M``, as Eq. 3.12 and 5.2 assume)
  connect it with latitude/longitude at the edges.
* Headings are compass bearings θ, rad, clockwise from north (what the vehicles report and
  what Eq. 5.4's matrices take). Vehicle frames (combine ``C``, tractor ``T``): origin at
  the GNSS antenna on the ground, x forward, y left.

Equations
---------
* Eq. 5.1, first-order extrapolation of a fix to a common time t:
  ``p̂ = p + v (cos θ, −sin θ) (t − t_fix)`` in ``L`` (:func:`extrapolate_fix`), and the
  same in latitude/longitude (:func:`extrapolate_geodetic`).
* Eq. 5.2, relative vector ``(O_C O_T)_L = p̂_T − p̂_C`` (:func:`relative_vector`). In
  geodetic form (:func:`relative_vector_geodetic`) the printed equation lists
  ``(R Δφ cos λ_T, R Δλ)``, which are the (east, north) components; with the world axes
  of Fig. 5.3 (x north, y west), which Eq. 5.4's matrices need for compass bearings, the
  vector is ``(R Δλ, −R cos λ_T Δφ)`` (λ latitude, φ longitude). We implement the latter.
* Eq. 5.3/5.4, auger boot in the tractor frame (:func:`boot_in_tractor_frame`):
  ``(O_T A)_T = R_world,T (O_T O_C)_L + R_C,T (O_C A)_C`` with
  ``R_world,T = [[cos θ_T, −sin θ_T], [sin θ_T, cos θ_T]]`` and ``R_C,T`` the same matrix
  of θ_T − θ_C. Note ``(O_T O_C) = −(O_C O_T)``.

Noise model: each fix's horizontal position gets independent zero-mean Gaussian noise of
:data:`RTK_SIGMA_M` per axis, heading and speed their own (white; real RTK errors are
slowly correlated, which this model does not claim to reproduce).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from scenes.constants import EARTH_RADIUS_M

#: RTK horizontal position noise, m, one σ per horizontal axis. Seed section 2.2: both
#: machines use StarFire RTK "with a quarter-inch accuracy" (6.35 mm, which is Deere's
#: pass-to-pass figure); we take 1 cm per axis (chosen: in the 1-2 cm range usually given
#: for RTK horizontal accuracy, conservative against the quarter inch).
RTK_SIGMA_M = 0.01

#: Heading noise, rad, one σ (chosen: 0.1°; the seed gives no figure).
HEADING_SIGMA_RAD = math.radians(0.1)

#: Speed-over-ground noise, m/s, one σ (chosen: 2 cm/s; the seed gives no figure).
SPEED_SIGMA_MPS = 0.02

#: Fix rates, Hz (chosen, configurable: combine receiver 10 Hz, tractor 5 Hz).
COMBINE_FIX_RATE_HZ = 10.0
TRACTOR_FIX_RATE_HZ = 5.0

#: Slack, s, when deciding whether a poll time has reached a fix epoch, so loop times
#: accumulated in floating point (0.7999999999999999 for 0.8) still take the fix (chosen).
_EPOCH_EPS_S = 1e-9

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class AntennaState:
    """True state of a vehicle's GNSS antenna (on the ground) in the local frame ``L``.

    ``x_m`` north and ``y_m`` west, m; ``heading_rad`` compass bearing, rad;
    ``speed_mps`` speed over ground along the heading, m/s (negative = reversing).
    """

    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "heading_rad", "speed_mps"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))

    @property
    def position_m(self) -> FloatArray:
        """(2,) float64, (north, west) m."""
        return np.array([self.x_m, self.y_m])


@dataclass(frozen=True)
class GnssFix:
    """One GNSS fix: time ``t_s`` (s) and a (noisy) :class:`AntennaState`'s fields."""

    t_s: float
    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float

    def __post_init__(self) -> None:
        for name in ("t_s", "x_m", "y_m", "heading_rad", "speed_mps"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))

    @property
    def position_m(self) -> FloatArray:
        """(2,) float64, (north, west) m."""
        return np.array([self.x_m, self.y_m])


# -- pure functions ------------------------------------------------------------------------


def geodetic_to_local(
    lat_rad: npt.ArrayLike,
    lon_rad: npt.ArrayLike,
    origin_lat_rad: float,
    origin_lon_rad: float,
) -> FloatArray:
    """Latitude/longitude (rad, east longitude positive) to the local frame ``L``.

    Equirectangular about the origin: ``x = R (λ − λ₀)``, ``y = −R cos λ₀ (φ − φ₀)``.

    Returns
    -------
    (..., 2) float64, (north, west) m; ``...`` is the broadcast shape of the inputs.
    """
    lat = _finite_array("lat_rad", lat_rad)
    lon = _finite_array("lon_rad", lon_rad)
    lat0 = _finite("origin_lat_rad", origin_lat_rad)
    lon0 = _finite("origin_lon_rad", origin_lon_rad)
    x = EARTH_RADIUS_M * (lat - lat0)
    y = -EARTH_RADIUS_M * math.cos(lat0) * (lon - lon0)
    return np.stack(np.broadcast_arrays(x, y), axis=-1)


def local_to_geodetic(
    p_local_m: npt.ArrayLike, origin_lat_rad: float, origin_lon_rad: float
) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`geodetic_to_local`: ``(..., 2)`` (north, west) m -> (lat, lon) rad,
    each of shape ``(...)``."""
    p = _finite_array("p_local_m", p_local_m)
    if p.shape[-1:] != (2,):
        raise ValueError(f"`p_local_m` must have shape (..., 2), got {p.shape}")
    lat0 = _finite("origin_lat_rad", origin_lat_rad)
    lon0 = _finite("origin_lon_rad", origin_lon_rad)
    lat = lat0 + p[..., 0] / EARTH_RADIUS_M
    lon = lon0 - p[..., 1] / (EARTH_RADIUS_M * math.cos(lat0))
    return lat, lon


def extrapolate_fix(fix: GnssFix, t_s: float) -> FloatArray:
    """Eq. 5.1: the fix's position moved to time ``t_s`` (s) along its heading at its speed.

    Returns
    -------
    (2,) float64, (north, west) m in ``L``.
    """
    dt = _finite("t_s", t_s) - fix.t_s
    step = fix.speed_mps * dt
    return np.array(
        [fix.x_m + step * math.cos(fix.heading_rad), fix.y_m - step * math.sin(fix.heading_rad)]
    )


def extrapolate_geodetic(
    lat_rad: float, lon_rad: float, heading_rad: float, speed_mps: float, dt_s: float
) -> tuple[float, float]:
    """Eq. 5.1 in latitude/longitude (rad): ``λ + (v cos θ / R) dt``,
    ``φ + (v sin θ / (R cos λ)) dt`` for a fix ``dt_s`` (s) old."""
    lat = _finite("lat_rad", lat_rad)
    lon = _finite("lon_rad", lon_rad)
    heading = _finite("heading_rad", heading_rad)
    step = _finite("speed_mps", speed_mps) * _finite("dt_s", dt_s)
    return (
        lat + step * math.cos(heading) / EARTH_RADIUS_M,
        lon + step * math.sin(heading) / (EARTH_RADIUS_M * math.cos(lat)),
    )


def relative_vector(p_tractor_m: npt.ArrayLike, p_combine_m: npt.ArrayLike) -> FloatArray:
    """Eq. 5.2 in the local frame: ``(O_C O_T)_L = p_T − p_C``, ``(..., 2) float64`` m."""
    return _finite_array("p_tractor_m", p_tractor_m) - _finite_array("p_combine_m", p_combine_m)


def relative_vector_geodetic(
    lat_tractor_rad: float, lon_tractor_rad: float, lat_combine_rad: float, lon_combine_rad: float
) -> FloatArray:
    """Eq. 5.2 (axes corrected, see the module docstring): ``(O_C O_T)`` in (north, west) m,
    ``(2,) float64``, from latitudes/longitudes in rad."""
    lat_t = _finite("lat_tractor_rad", lat_tractor_rad)
    lon_t = _finite("lon_tractor_rad", lon_tractor_rad)
    lat_c = _finite("lat_combine_rad", lat_combine_rad)
    lon_c = _finite("lon_combine_rad", lon_combine_rad)
    return np.array(
        [EARTH_RADIUS_M * (lat_t - lat_c), -EARTH_RADIUS_M * math.cos(lat_t) * (lon_t - lon_c)]
    )


def rotation_world_to_vehicle(heading_rad: npt.ArrayLike) -> FloatArray:
    """Eq. 5.4 ``R_world,T``: maps (north, west) vectors into a vehicle frame of compass
    bearing ``heading_rad`` (rad, shape ``(...)``). Returns ``(..., 2, 2) float64``."""
    return _rotation(_finite_array("heading_rad", heading_rad))


def rotation_combine_to_tractor(
    heading_tractor_rad: npt.ArrayLike, heading_combine_rad: npt.ArrayLike
) -> FloatArray:
    """Eq. 5.4 ``R_C,T``: maps combine-frame vectors into the tractor frame,
    ``(..., 2, 2) float64``."""
    theta_t = _finite_array("heading_tractor_rad", heading_tractor_rad)
    theta_c = _finite_array("heading_combine_rad", heading_combine_rad)
    return _rotation(theta_t - theta_c)


def boot_in_tractor_frame(
    r_combine_tractor_m: npt.ArrayLike,
    boot_in_combine_m: npt.ArrayLike,
    heading_tractor_rad: npt.ArrayLike,
    heading_combine_rad: npt.ArrayLike,
) -> FloatArray:
    """Eq. 5.3: auger boot position in the tractor frame, ignoring cart articulation.

    Parameters
    ----------
    r_combine_tractor_m : (..., 2) float, m
        ``(O_C O_T)_L``, combine antenna to tractor antenna in (north, west) (Eq. 5.2).
    boot_in_combine_m : (..., 2) float, m
        ``(O_C A)_C``, the auger boot in the combine frame (x forward, y left).
    heading_tractor_rad, heading_combine_rad : float or (...) float, rad
        Compass bearings θ_T and θ_C.

    Returns
    -------
    (..., 2) float64, ``(O_T A)_T`` m (x forward, y left of the tractor).
    """
    r_ct = _finite_array("r_combine_tractor_m", r_combine_tractor_m)
    boot_c = _finite_array("boot_in_combine_m", boot_in_combine_m)
    for name, v in (("r_combine_tractor_m", r_ct), ("boot_in_combine_m", boot_c)):
        if v.shape[-1:] != (2,):
            raise ValueError(f"`{name}` must have shape (..., 2), got {v.shape}")
    theta_t = _finite_array("heading_tractor_rad", heading_tractor_rad)
    theta_c = _finite_array("heading_combine_rad", heading_combine_rad)
    r_world_t = _rotation(theta_t)
    r_c_t = _rotation(theta_t - theta_c)
    return np.einsum("...ij,...j->...i", r_world_t, -r_ct) + np.einsum(
        "...ij,...j->...i", r_c_t, boot_c
    )


# -- simulator ------------------------------------------------------------------------------


@dataclass(frozen=True)
class GnssReceiverConfig:
    """One receiver: fix rate (Hz, > 0), first epoch (s) and noise σ (all >= 0)."""

    rate_hz: float
    phase_s: float = 0.0
    sigma_position_m: float = RTK_SIGMA_M
    sigma_heading_rad: float = HEADING_SIGMA_RAD
    sigma_speed_mps: float = SPEED_SIGMA_MPS

    def __post_init__(self) -> None:
        names = ("rate_hz", "phase_s", "sigma_position_m", "sigma_heading_rad", "sigma_speed_mps")
        for name in names:
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        if self.rate_hz <= 0.0:
            raise ValueError(f"`rate_hz` must be > 0 Hz, got {self.rate_hz!r}")
        for name in ("sigma_position_m", "sigma_heading_rad", "sigma_speed_mps"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"`{name}` must be >= 0, got {getattr(self, name)!r}")


class GnssReceiver:
    """A receiver that takes fixes of a vehicle's true state at its own rate.

    Epochs are ``phase_s + j / rate_hz``. :meth:`poll` is called with the time and the true
    state at that time; at the first poll at or after an epoch it returns a fix stamped
    with the poll time (so poll at least at the fix rate, ideally on its epochs; an epoch
    passed between two polls is skipped, not queued).
    """

    def __init__(self, config: GnssReceiverConfig, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"`rng` must be a numpy.random.Generator, got {type(rng).__name__}")
        self._config = config
        self._rng = rng
        self._next_epoch = 0
        self._last_poll_s = -math.inf
        self._last_fix: GnssFix | None = None

    @property
    def config(self) -> GnssReceiverConfig:
        return self._config

    @property
    def last_fix(self) -> GnssFix | None:
        """The most recent fix, or ``None`` before the first."""
        return self._last_fix

    def poll(self, t_s: float, truth: AntennaState) -> GnssFix | None:
        """A new fix if ``t_s`` (s, non-decreasing between calls) reached an epoch."""
        t = _finite("t_s", t_s)
        if t < self._last_poll_s:
            raise ValueError(
                f"`t_s` must not decrease between polls: last {self._last_poll_s!r}, got {t_s!r}"
            )
        self._last_poll_s = t
        cfg = self._config
        epoch_s = cfg.phase_s + self._next_epoch / cfg.rate_hz
        if t < epoch_s - _EPOCH_EPS_S:
            return None
        self._next_epoch = math.floor((t - cfg.phase_s + _EPOCH_EPS_S) * cfg.rate_hz) + 1
        noise = self._rng.standard_normal(4)
        fix = GnssFix(
            t_s=t,
            x_m=truth.x_m + cfg.sigma_position_m * noise[0],
            y_m=truth.y_m + cfg.sigma_position_m * noise[1],
            heading_rad=truth.heading_rad + cfg.sigma_heading_rad * noise[2],
            speed_mps=truth.speed_mps + cfg.sigma_speed_mps * noise[3],
        )
        self._last_fix = fix
        return fix


@dataclass(frozen=True)
class GnssPairConfig:
    """The combine's and the tractor's receivers."""

    combine: GnssReceiverConfig = field(
        default_factory=lambda: GnssReceiverConfig(rate_hz=COMBINE_FIX_RATE_HZ)
    )
    tractor: GnssReceiverConfig = field(
        default_factory=lambda: GnssReceiverConfig(rate_hz=TRACTOR_FIX_RATE_HZ)
    )


class GnssPair:
    """Both vehicles' receivers and the AU controller's relative-position estimate.

    Parameters
    ----------
    rng : numpy.random.Generator
        Two independent child streams are spawned from it (combine, tractor), so one
        receiver's draws do not depend on the other's rate.
    config : GnssPairConfig
    """

    def __init__(self, rng: np.random.Generator, config: GnssPairConfig | None = None) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"`rng` must be a numpy.random.Generator, got {type(rng).__name__}")
        self._config = config if config is not None else GnssPairConfig()
        rng_combine, rng_tractor = rng.spawn(2)
        self.combine = GnssReceiver(self._config.combine, rng_combine)
        self.tractor = GnssReceiver(self._config.tractor, rng_tractor)

    @property
    def config(self) -> GnssPairConfig:
        return self._config

    def poll(
        self, t_s: float, combine: AntennaState, tractor: AntennaState
    ) -> tuple[GnssFix | None, GnssFix | None]:
        """Poll both receivers with the true states at ``t_s``; new fixes (or ``None``)."""
        return self.combine.poll(t_s, combine), self.tractor.poll(t_s, tractor)

    def _fixes(self) -> tuple[GnssFix, GnssFix]:
        fix_c, fix_t = self.combine.last_fix, self.tractor.last_fix
        if fix_c is None or fix_t is None:
            missing = [n for n, f in (("combine", fix_c), ("tractor", fix_t)) if f is None]
            raise RuntimeError(f"no GNSS fix yet from: {', '.join(missing)}; poll first")
        return fix_c, fix_t

    def relative_position(self, t_s: float) -> FloatArray:
        """Eq. 5.1 + 5.2: ``(O_C O_T)_L`` at ``t_s`` from the last fixes, (2,) float64 m."""
        fix_c, fix_t = self._fixes()
        return relative_vector(extrapolate_fix(fix_t, t_s), extrapolate_fix(fix_c, t_s))

    def tractor_heading_rad(self) -> float:
        """The last tractor fix's heading, rad (compass: clockwise from north)."""
        return float(self._fixes()[1].heading_rad)

    def boot_in_tractor(self, t_s: float, boot_in_combine_m: npt.ArrayLike) -> FloatArray:
        """Eq. 5.1-5.4: the auger boot ``(O_C A)_C`` (m, (2,)) in the tractor frame at
        ``t_s``, using the last fixes' headings. Returns (2,) float64 m."""
        fix_c, fix_t = self._fixes()
        return boot_in_tractor_frame(
            self.relative_position(t_s), boot_in_combine_m, fix_t.heading_rad, fix_c.heading_rad
        )


def _rotation(theta: FloatArray) -> FloatArray:
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def _finite(name: str, value: object) -> float:
    """``value`` as a finite float, else ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"`{name}` must be a finite real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return v


def _finite_array(name: str, value: npt.ArrayLike) -> FloatArray:
    """``value`` as a float64 array with every element finite, else ``ValueError``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"`{name}` must be an array of real numbers, got {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return arr
