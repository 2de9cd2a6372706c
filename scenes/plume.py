"""Dust that rises with the unload: emitted where the stream lands, carried by the wind,
spreading and settling (seed section 3.3.2; section 6.1: the IPM lost the cart when dust
rose after the auger started). The scenario key is ``rising_dust``
(:class:`RisingDustSpec`); :class:`DustPlume` holds the dust an unload has raised.

The model is a Gaussian puff model, the discrete form of the advection-diffusion
equation with a constant wind, a constant eddy diffusivity and a settling speed:

Units
    Dust is counted in rendered dust particles, each one a mote of
    ``dust.particle_size_m`` (:class:`scenes.world.DustSpec`), so an emission is
    particles per m³ of grain, a density particles per m³ and a dose particles·s/m³.

Emission (``emission_per_m3``, ``puff_interval_s``, ``release_height_m``)
    Grain pouring at a flow Q (m³/s) raises ``emission_per_m3`` · Q particles per second,
    released when that grain lands: the pour at time τ lands at τ + the stream's fall
    time (:func:`stream_fall_time_s`, Eq. 3.2) at the impact point
    (:func:`impact_point_world`), raised by ``release_height_m``. The pour is grouped
    into puffs on a fixed grid of pour time: puff k holds the dust of the pour in
    [k·P, (k + 1)·P), P = ``puff_interval_s``, and is released at (k + 1)·P plus the
    longest fall time of its pour, once every grain of it has landed. Each fill step's
    pour (:meth:`DustPlume.emit`) lands at the impact point of that step's world (an
    error of at most the ground speed times the fill step). At release the puff is the
    moment match of its pour: every part of it, landed at its own time and place and
    carried and spread as below until the release, gives the puff's mean (its centre)
    and the mean of its variances plus a third of the squared spread of its centres (its
    initial variance σ0², at least ``initial_sigma_m``²: the trace of the covariance is
    kept). Counts are whole particles: puff k holds round(E_k) − round(E_{k−1}) of the
    running real emission E, so the count emitted by any release is the real emission
    rounded; a puff of no particle is not kept. Zero flow emits nothing, so nothing is
    airborne before the auger starts or before its first grain lands.

Transport (``wind_mps``, ``settling_mps``, ``diffusivity_m2_s``)
    A puff released at time t_j at c_j moves with the horizontal wind w = ``wind_mps``
    and sinks at ``settling_mps`` v_s: its centre at age a = t − t_j is
    c_j + (w_x·a, w_y·a, −v_s·a). It spreads isotropically with the eddy diffusivity K =
    ``diffusivity_m2_s``: σ² = σ0² + 2·K·a. Its density is N_j times the Gaussian of
    that centre and variance, reflected at its ground (the image source of a ground that
    neither absorbs nor emits: the density integrates to N_j above the ground and is 0
    below). A puff's ground is the level plane through the terrain under its release
    point (the world's ground z = 0 without terrain); the terrain's slope and relief
    along the drift are not followed.

Settling and leaving (``settling_mps``, ``domain_radius_m``)
    A puff settles, all of it at once, when its centre reaches its ground: at age
    (c_j,z − ground_j) / v_s (never with v_s = 0). It has left the scene when it has
    drifted ``domain_radius_m`` R horizontally from its release point: at age R / |w|
    (never without wind). It is airborne from its release until the earlier of the two
    (settled on a tie). Both ages are closed forms, so the plume at any time t follows
    from the list of released puffs: every query takes t and ignores the puffs released
    after it, and emitted(t) = airborne_total(t) + settled(t) + left(t) exactly (integer
    counts).

Dose at the lens (``lens_dirt_per_dose``)
    :meth:`DustPlume.dose` integrates the density along a camera's straight path over
    [0, t] (where the path runs below a puff's ground that puff adds nothing). Per puff
    and per image the integrand is a Gaussian in time around the closest approach of
    the path to the moving centre, of width σ / (relative speed), changing besides on
    the time the spread takes to double, σ0² / (2K), from the release. It is integrated
    by Gauss-Legendre (:data:`DOSE_NODES_PER_PANEL` nodes a panel) on the panels cut by
    three geometric sequences of :data:`DOSE_PANELS_PER_SIDE` steps each: from the
    closest approach toward both ends of the puff's life, starting at the width above,
    and from the release toward the end, starting at the doubling time. Against
    adaptive quadrature to 1e-11 (paths through the cores of thin, fast-spreading,
    settling and reflected puffs and past them, ``tests/scenes/test_plume.py``) the
    relative error stays below :data:`DOSE_RELATIVE_ERROR`. A query visits every puff
    released by t (about 0.1 ms a puff). ``lens_dirt_per_dose`` turns the dose into
    particles stuck to a lens (:mod:`sensors.lens_dust`).

Not modelled: the vehicles' wake, buoyancy, a gusty or sheared wind, dry deposition
other than settling, and dust that drifts back into the scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from scenes.constants import GRAVITY_MPS2
from scenes.specs import SpecError, bounds

if TYPE_CHECKING:
    from scenes.scenario import Scenario
    from scenes.world import WorldState

# -- constants ---------------------------------------------------------------------------

#: Fastest wind a scenario may set, m/s (chosen: 40 m/s is a storm; harvest stops far
#: below it, and it keeps every puff position finite over the longest scenario).
MAX_WIND_MPS = 40.0
#: Most puffs one scenario's pour may raise, pour time / ``puff_interval_s`` (chosen: a
#: puff takes 65 bytes, 65 MB here, and one dose query visits every puff released).
MAX_PUFFS = 1_000_000
#: Steps of each geometric sequence of panels in :meth:`DustPlume.dose` (chosen: growing
#: from the passage time to a life 10⁷ times longer, the first panel is under two passage
#: times wide; with 12 the measured error reached 5e-7, with 16 it is below 1e-8).
DOSE_PANELS_PER_SIDE = 16
#: Gauss-Legendre nodes per panel (chosen: exact for polynomials of degree 15; with
#: :data:`DOSE_PANELS_PER_SIDE` the error stays below :data:`DOSE_RELATIVE_ERROR`).
DOSE_NODES_PER_PANEL = 8
#: Largest relative error of :meth:`DustPlume.dose` measured against adaptive quadrature
#: (``tests/scenes/test_plume.py`` checks it).
DOSE_RELATIVE_ERROR = 1e-6
#: Most (point × puff) or (node × puff) pairs evaluated at once, a memory bound (chosen:
#: a few tens of MB of float64 temporaries).
_BATCH_PAIRS = 1_000_000
#: Tolerance on the puff grid of pour time, in puff intervals (chosen: far above the
#: rounding of t = k · dt over the longest scenario, far below any step).
_GRID_TOLERANCE = 1e-9
#: Initial storage of a plume, puffs (chosen: a minute of pour at the default interval;
#: it doubles when full).
_INITIAL_PUFFS = 256


@dataclass(frozen=True)
class RisingDustSpec:
    """Airborne dust raised by the grain landing (0 ``emission_per_m3`` = none, today's
    world). Units: dust is counted in rendered dust particles (each one a mote of
    ``dust.particle_size_m``), so densities are particles per m³. The model:
    :mod:`scenes.plume`.

    ``emission_per_m3``: particles raised per m³ of grain that lands; ``wind_mps``:
    the wind, world (x along travel, y left), m/s, at most :data:`MAX_WIND_MPS`;
    ``release_height_m``: how far above the impact point a puff starts;
    ``initial_sigma_m``: a puff's spread when released; ``diffusivity_m2_s``: how fast it
    spreads (σ² grows by 2·K per second); ``settling_mps``: how fast it sinks;
    ``puff_interval_s``: one puff per this much time of pouring; ``domain_radius_m``: a
    puff that has drifted this far (horizontally) from where it was released has left
    the scene; ``lens_dirt_per_dose``: particles stuck to each lens per unit of dust dose
    at the camera (particles·s/m³; 0 = the lens stays as its ``imaging.dust`` says).
    """

    emission_per_m3: float = field(default=0.0, metadata=bounds(0.0, 1e9, unit="1/m³"))
    wind_mps: tuple[float, float] = (0.0, 0.0)
    release_height_m: float = field(default=0.5, metadata=bounds(0.0, 10.0, unit="m"))
    initial_sigma_m: float = field(default=0.4, metadata=bounds(0.01, 10.0, unit="m"))
    diffusivity_m2_s: float = field(default=0.3, metadata=bounds(0.0, 100.0, unit="m²/s"))
    settling_mps: float = field(default=0.05, metadata=bounds(0.0, 10.0, unit="m/s"))
    puff_interval_s: float = field(default=0.2, metadata=bounds(0.01, 10.0, unit="s"))
    domain_radius_m: float = field(default=30.0, metadata=bounds(1.0, 1000.0, unit="m"))
    lens_dirt_per_dose: float = field(default=0.0, metadata=bounds(0.0, 1e6, unit="m³/s"))

    def __post_init__(self) -> None:
        wind = tuple(self.wind_mps)
        finite = len(wind) == 2 and all(
            isinstance(w, int | float) and math.isfinite(w) for w in wind
        )
        if not (finite and math.hypot(*wind) <= MAX_WIND_MPS):
            raise SpecError(
                "wind_mps",
                self.wind_mps,
                f"must be two finite numbers (x, y) m/s of speed at most {MAX_WIND_MPS:g} m/s",
            )


# -- where the stream lands ---------------------------------------------------------------


def _to_world(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def surface_height_m(world: WorldState, x_m: float, y_m: float) -> float:
    """Height of what the stream lands on at cart-frame (x, y), m: the grain heightmap's
    nearest cell inside the cart (the floor where invalid, never below it), the ground
    (z = −floor_height_m) outside the inner walls."""
    cart = world.cart
    if abs(x_m) > 0.5 * cart.length_m or abs(y_m) > 0.5 * cart.width_m:
        return -cart.floor_height_m
    floor = float(cart.floor_z(np.asarray(x_m), np.asarray(y_m)))
    hm = world.grain
    nx, ny = hm.shape
    i = min(max(round((x_m - hm.origin_xy_m[0]) / hm.cell_xy_m[0]), 0), nx - 1)
    j = min(max(round((y_m - hm.origin_xy_m[1]) / hm.cell_xy_m[1]), 0), ny - 1)
    if not hm.valid[i, j]:
        return floor
    return max(float(hm.z[i, j]), floor)


def impact_point_world(world: WorldState) -> np.ndarray:
    """(3,) float64 world point where the stream meets the surface, m: ``impact_xy_m`` at
    :func:`surface_height_m`."""
    x, y = world.impact_xy_m
    p = np.array([x, y, surface_height_m(world, x, y)])
    return _to_world(np.asarray(world.T_world_cart, dtype=np.float64), p[None])[0]


def stream_fall_time_s(world: WorldState) -> float:
    """Time from the boot to the impact point along Eq. 3.2, s: from the horizontal
    distance to ``impact_xy_m`` when the stream moves sideways, else from the drop to the
    surface under the boot."""
    boot = world.boot_cart_m
    v = np.asarray(world.exit_velocity_cart_mps, dtype=np.float64)
    speed2 = float(v[0] ** 2 + v[1] ** 2)
    if speed2 > 1e-12:
        d = np.asarray(world.impact_xy_m, dtype=np.float64) - boot[:2]
        return max(0.0, float(d @ v[:2]) / speed2)
    drop = boot[2] - surface_height_m(world, float(boot[0]), float(boot[1]))
    if drop <= 0.0:
        return 0.0
    vz = float(v[2])
    return (vz + math.sqrt(vz * vz + 2.0 * GRAVITY_MPS2 * drop)) / GRAVITY_MPS2


# -- the plume ----------------------------------------------------------------------------


@dataclass
class _Pending:
    """The pour of puff ``index`` so far, one entry per fill step's part of it."""

    index: int
    counts: list[float]
    land_s: list[float]
    points: list[np.ndarray]
    fall_s: list[float]
    ground_m: list[float]


def _pour_moments(
    spec: RisingDustSpec, release_s: float, pend: _Pending
) -> tuple[np.ndarray, float, float]:
    """The moment match of a puff's pour at its release ``release_s`` (module docstring):
    its centre (3,) world m, its initial variance m² and its ground height m."""
    counts = np.array(pend.counts)
    age = np.maximum(release_s - np.array(pend.land_s), 0.0)
    drift = np.array([spec.wind_mps[0], spec.wind_mps[1], -spec.settling_mps])
    centres = np.array(pend.points) + age[:, None] * drift
    weights = counts / counts.sum()
    centre = weights @ centres
    spread = np.sum((centres - centre) ** 2, axis=1) / 3.0
    var0 = float(weights @ (spec.initial_sigma_m**2 + 2.0 * spec.diffusivity_m2_s * age + spread))
    ground = float(weights @ np.array(pend.ground_m))
    return centre, var0, ground


def _one_part_moments(
    spec: RisingDustSpec, release_s: float, pend: _Pending
) -> tuple[np.ndarray, float, float]:
    """:func:`_pour_moments` of a pour of one part (one fill step per puff, the common
    case), in scalars: the part's weight is exactly 1 and its spread 0, and each weighted
    sum is the one term plus 0.0, as numpy's sums give it (a −0.0 becomes +0.0)."""
    age = max(release_s - pend.land_s[0], 0.0)
    drift = (spec.wind_mps[0], spec.wind_mps[1], -spec.settling_mps)
    point = pend.points[0]
    centre = np.array([float(point[i]) + age * drift[i] + 0.0 for i in range(3)])
    var0 = spec.initial_sigma_m**2 + 2.0 * spec.diffusivity_m2_s * age + 0.0
    return centre, var0, pend.ground_m[0] + 0.0


def _finite_time(name: str, value: float) -> float:
    t = float(value)
    if not math.isfinite(t):
        raise ValueError(f"{name} must be a finite time in s, got {value!r}")
    return t


class DustPlume:
    """The dust an unload has raised: an append-only list of released puffs (module
    docstring). :meth:`emit` adds the dust of one fill step's pour; every query takes a
    time t and reads the puffs released by then, so a world at t may hold a plume that
    is extended later. Survives :func:`copy.deepcopy`.

    Stored per puff: release time, centre at release (world, m), σ0² (m²), ground height
    (world z, m), whole particle count, the age it stops being airborne (s, inf =
    never) and whether it then settles (else it leaves).
    """

    def __init__(self, spec: RisingDustSpec) -> None:
        if not spec.emission_per_m3 > 0.0:
            raise ValueError(
                f"rising_dust.emission_per_m3 must be > 0 for a plume, got {spec.emission_per_m3!r}"
            )
        self.spec = spec
        self._n = 0
        self._release_s = np.zeros(_INITIAL_PUFFS)
        self._origin_m = np.zeros((_INITIAL_PUFFS, 3))
        self._var0_m2 = np.zeros(_INITIAL_PUFFS)
        self._ground_m = np.zeros(_INITIAL_PUFFS)
        self._count = np.zeros(_INITIAL_PUFFS, dtype=np.int64)
        self._life_s = np.zeros(_INITIAL_PUFFS)
        self._settles = np.zeros(_INITIAL_PUFFS, dtype=bool)
        self._pending: _Pending | None = None
        self._emitted_real = 0.0
        self._emitted_whole = 0
        self._end_s = 0.0

    @classmethod
    def of(cls, scenario: Scenario) -> DustPlume | None:
        """The empty plume of ``scenario``'s ``rising_dust`` (None when its
        ``emission_per_m3`` is 0). Raises ValueError when its pour would raise more than
        :data:`MAX_PUFFS` puffs."""
        spec = scenario.rising_dust
        if spec.emission_per_m3 <= 0.0:
            return None
        unload = scenario.unload
        pour_s = max(0.0, min(unload.stop_s, scenario.duration_s) - unload.start_s)
        puffs = pour_s / spec.puff_interval_s
        if puffs > MAX_PUFFS:
            raise ValueError(
                f"rising_dust.puff_interval_s = {spec.puff_interval_s!r}: a pour of "
                f"{pour_s:g} s raises {puffs:,.0f} puffs, at most {MAX_PUFFS:,} (raise "
                "rising_dust.puff_interval_s or shorten the pour)"
            )
        return cls(spec)

    # -- emission --------------------------------------------------------------------------

    def emit(self, t0_s: float, dt_s: float, world: WorldState) -> None:
        """Add the dust of the grain poured at ``world.flow_m3s`` during [t0_s, t0_s +
        dt_s) (``world``: the world at t0_s): emission_per_m3 × flow × dt_s particles,
        landing at the stream's impact point one fall time later, grouped into puffs
        (module docstring). Steps come in time order, each starting no earlier than the
        last one ended. Zero flow emits nothing (it still completes the puff before)."""
        t0 = _finite_time("t0_s", t0_s)
        dt = _finite_time("dt_s", dt_s)
        if not (t0 >= 0.0 and dt > 0.0):
            raise ValueError(f"emit needs t0_s >= 0 s and dt_s > 0 s, got {t0_s!r}, {dt_s!r}")
        P = self.spec.puff_interval_s
        if t0 < self._end_s - _GRID_TOLERANCE * P:
            raise ValueError(
                f"emit: t0_s = {t0:g} s is before the end of the last step emitted, "
                f"{self._end_s:g} s (steps come in time order)"
            )
        self._complete_until(t0)
        flow = float(world.flow_m3s)
        if not math.isfinite(flow) or flow < 0.0:
            raise ValueError(f"world.flow_m3s must be finite and >= 0 m³/s, got {flow!r}")
        end = t0 + dt
        if flow > 0.0:
            fall = stream_fall_time_s(world)
            point = impact_point_world(world)
            point[2] += self.spec.release_height_m
            terrain = world.terrain
            ground = 0.0 if terrain is None else terrain.height_at(point[0], point[1])
            rate = self.spec.emission_per_m3 * flow
            a = t0
            k = math.floor(a / P + _GRID_TOLERANCE)
            while True:
                k_end = (k + 1) * P
                b = end if k_end >= end - _GRID_TOLERANCE * P else k_end
                if self._pending is not None and self._pending.index != k:
                    self._complete()
                if self._pending is None:
                    self._pending = _Pending(k, [], [], [], [], [])
                pend = self._pending
                pend.counts.append(rate * (b - a))
                pend.land_s.append(0.5 * (a + b) + fall)
                pend.points.append(point)
                pend.fall_s.append(fall)
                pend.ground_m.append(ground)
                if b >= end:
                    break
                a, k = b, k + 1
        self._end_s = max(self._end_s, end)
        self._complete_until(end)

    def _complete_until(self, t_s: float) -> None:
        """Release the pending puff when its pour interval has ended by ``t_s``."""
        pend = self._pending
        P = self.spec.puff_interval_s
        if pend is not None and (pend.index + 1) * P <= t_s + _GRID_TOLERANCE * P:
            self._complete()

    def _complete(self) -> None:
        """Release the pending puff: the moment match of its pour (module docstring)."""
        pend = self._pending
        assert pend is not None  # only called with a pending puff
        self._pending = None
        spec = self.spec
        for c in pend.counts:
            self._emitted_real += c
        whole = math.floor(self._emitted_real + 0.5)
        n = whole - self._emitted_whole
        self._emitted_whole = whole
        if n <= 0:
            return
        release = (pend.index + 1) * spec.puff_interval_s + max(pend.fall_s)
        moments = _one_part_moments if len(pend.counts) == 1 else _pour_moments
        centre, var0, ground = moments(spec, release, pend)
        height = float(centre[2]) - ground
        settle_age = max(height, 0.0) / spec.settling_mps if spec.settling_mps > 0.0 else math.inf
        wind = math.hypot(spec.wind_mps[0], spec.wind_mps[1])
        leave_age = spec.domain_radius_m / wind if wind > 0.0 else math.inf
        self._append(
            release, centre, var0, ground, n, min(settle_age, leave_age), settle_age <= leave_age
        )

    def _append(
        self,
        release_s: float,
        centre_m: np.ndarray,
        var0_m2: float,
        ground_m: float,
        count: int,
        life_s: float,
        settles: bool,
    ) -> None:
        if self._n == len(self._release_s):
            grow = 2 * len(self._release_s)
            for name in (
                "_release_s",
                "_origin_m",
                "_var0_m2",
                "_ground_m",
                "_count",
                "_life_s",
                "_settles",
            ):
                old = getattr(self, name)
                new = np.zeros((grow, *old.shape[1:]), dtype=old.dtype)
                new[: self._n] = old[: self._n]
                setattr(self, name, new)
        i = self._n
        self._release_s[i] = release_s
        self._origin_m[i] = centre_m
        self._var0_m2[i] = var0_m2
        self._ground_m[i] = ground_m
        self._count[i] = count
        self._life_s[i] = life_s
        self._settles[i] = settles
        self._n += 1

    # -- the state at a time ---------------------------------------------------------------

    @property
    def puff_count(self) -> int:
        """Puffs released so far (at any time)."""
        return self._n

    def _released(self, t: float) -> np.ndarray:
        return self._release_s[: self._n] <= t

    def _airborne(self, t: float) -> np.ndarray:
        rel = self._release_s[: self._n]
        return (rel <= t) & (t - rel < self._life_s[: self._n])

    def _state(self, t: float, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres (k, 3) m and variances (k,) m² at ``t`` of the puffs ``sel``."""
        spec = self.spec
        age = t - self._release_s[: self._n][sel]
        drift = np.array([spec.wind_mps[0], spec.wind_mps[1], -spec.settling_mps])
        centres = self._origin_m[: self._n][sel] + age[:, None] * drift
        var = self._var0_m2[: self._n][sel] + 2.0 * spec.diffusivity_m2_s * age
        return centres, var

    def airborne(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The puffs airborne at ``t_s``: centres (k, 3) float64 world m, sigmas (k,)
        float64 m and particle counts (k,) int64 (release order)."""
        centres, sigmas, counts, _ = self.airborne_puffs(t_s)
        return centres, sigmas, counts

    def airborne_puffs(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`airborne` and each puff's ground height (k,) float64 world z, m (where
        it reflects)."""
        t = _finite_time("t_s", t_s)
        sel = self._airborne(t)
        centres, var = self._state(t, sel)
        return (
            centres,
            np.sqrt(var),
            self._count[: self._n][sel].copy(),
            self._ground_m[: self._n][sel].copy(),
        )

    def density(self, points_world: np.ndarray, t_s: float) -> np.ndarray:
        """(n,) float64 airborne dust density at ``points_world`` ((n, 3) world m) at
        ``t_s``, particles/m³: the sum of the airborne puffs' reflected Gaussians (0
        below a puff's ground)."""
        t = _finite_time("t_s", t_s)
        pts = np.asarray(points_world, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
            raise ValueError(
                f"points_world must be (n, 3) finite world points, m, got shape {pts.shape}"
            )
        sel = self._airborne(t)
        centres, var = self._state(t, sel)
        counts = self._count[: self._n][sel].astype(np.float64)
        ground = self._ground_m[: self._n][sel]
        out = np.zeros(len(pts))
        k = len(counts)
        if k == 0 or len(pts) == 0:
            return out
        norm = counts / (2.0 * math.pi * var) ** 1.5
        image_z = 2.0 * ground - centres[:, 2]
        step = max(1, _BATCH_PAIRS // k)
        for s in range(0, len(pts), step):
            p = pts[s : s + step]
            dxy = (p[:, None, 0] - centres[None, :, 0]) ** 2 + (
                p[:, None, 1] - centres[None, :, 1]
            ) ** 2
            dz = (p[:, None, 2] - centres[None, :, 2]) ** 2
            dzi = (p[:, None, 2] - image_z[None, :]) ** 2
            g = np.exp(-(dxy + dz) / (2.0 * var)) + np.exp(-(dxy + dzi) / (2.0 * var))
            g = np.where(p[:, None, 2] >= ground[None, :], g, 0.0)
            out[s : s + step] = g @ norm
        return out

    def dose(self, point_world: np.ndarray, velocity_mps: np.ndarray, t_s: float) -> float:
        """Dust dose at a point moving in a straight line, particles·s/m³: ∫₀ᵗ
        density(point + velocity·(τ − t), τ) dτ, ``point_world`` (3,) world m where it is
        at ``t_s``, ``velocity_mps`` (3,) its velocity (a camera riding the combine: the
        combine's). Quadrature and its error: module docstring."""
        t = _finite_time("t_s", t_s)
        p = np.asarray(point_world, dtype=np.float64).reshape(-1)
        v = np.asarray(velocity_mps, dtype=np.float64).reshape(-1)
        if (
            p.shape != (3,)
            or v.shape != (3,)
            or not (np.all(np.isfinite(p)) and np.all(np.isfinite(v)))
        ):
            raise ValueError(
                f"point_world and velocity_mps must be finite (3,) vectors, got shapes "
                f"{p.shape} and {v.shape}"
            )
        spec = self.spec
        sel = self._released(t)
        rel = self._release_s[: self._n][sel]
        span = np.minimum(self._life_s[: self._n][sel], t - rel)
        live = span > 0.0
        if not live.any():
            return 0.0
        rel, span = rel[live], span[live]
        origin = self._origin_m[: self._n][sel][live]
        var0 = self._var0_m2[: self._n][sel][live]
        ground = self._ground_m[: self._n][sel][live]
        counts = self._count[: self._n][sel][live].astype(np.float64)
        drift = np.array([spec.wind_mps[0], spec.wind_mps[1], -spec.settling_mps])
        image = origin.copy()
        image[:, 2] = 2.0 * ground - origin[:, 2]
        image_drift = drift * np.array([1.0, 1.0, -1.0])
        # The path relative to a centre over the puff's age a: d(a) = d0 + e·a.
        start = p + v * (rel - t)[:, None]
        above = (start[:, 2] >= ground, v[2], ground - start[:, 2])
        total = 0.0
        for o, u in ((origin, drift), (image, image_drift)):
            d0, e = start - o, v - u
            total += _path_dose(
                np.einsum("ij,ij->i", d0, d0),
                d0 @ e,
                float(e @ e),
                var0,
                spec.diffusivity_m2_s,
                span,
                counts,
                above,
            )
        return float(total)

    # -- bookkeeping -----------------------------------------------------------------------

    def emitted(self, t_s: float) -> int:
        """Particles released by ``t_s``."""
        t = _finite_time("t_s", t_s)
        return int(self._count[: self._n][self._released(t)].sum())

    def airborne_total(self, t_s: float) -> int:
        """Particles airborne at ``t_s``."""
        t = _finite_time("t_s", t_s)
        return int(self._count[: self._n][self._airborne(t)].sum())

    def _ended(self, t: float, settled: bool) -> int:
        rel = self._release_s[: self._n]
        ended = (rel <= t) & (t - rel >= self._life_s[: self._n])
        fate = self._settles[: self._n] if settled else ~self._settles[: self._n]
        return int(self._count[: self._n][ended & fate].sum())

    def settled(self, t_s: float) -> int:
        """Particles settled on the ground by ``t_s``."""
        return self._ended(_finite_time("t_s", t_s), True)

    def left(self, t_s: float) -> int:
        """Particles that drifted out of the scene by ``t_s``."""
        return self._ended(_finite_time("t_s", t_s), False)


def _gauss_legendre() -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(DOSE_NODES_PER_PANEL)
    return 0.5 * (x + 1.0), 0.5 * w


_GL_NODES, _GL_WEIGHTS = _gauss_legendre()


def _path_dose(
    r2_0: np.ndarray,
    r2_1: np.ndarray,
    r2_2: float,
    var0: np.ndarray,
    diffusivity: float,
    span: np.ndarray,
    counts: np.ndarray,
    above: tuple[np.ndarray, float, np.ndarray],
) -> float:
    """Σ_j N_j ∫₀^span_j (2π s_j(a))^(−3/2) exp(−r_j(a)² / (2 s_j(a))) da with r_j(a)² =
    r2_0_j + 2·r2_1_j·a + r2_2·a² and s_j = var0_j + 2·K·a, on the panels of the module
    docstring. ``above``: (path above ground at a = 0, its vertical speed, the height it
    must climb to be above); the integrand is 0 where the path is below its ground."""
    tiny = 1e-12 * np.maximum(span, 1.0)
    closest = np.clip(-r2_1 / r2_2, 0.0, span) if r2_2 > 0.0 else np.zeros_like(span)
    s_close = var0 + 2.0 * diffusivity * closest
    width = span.copy()
    if r2_2 > 0.0:
        width = np.minimum(width, np.sqrt(s_close / r2_2))
    if diffusivity > 0.0:
        width = np.minimum(width, s_close / (2.0 * diffusivity))
        # The spread's own time scale from the release: σ² doubles in var0 / (2K).
        growth = np.minimum(var0 / (2.0 * diffusivity), span)
    else:
        growth = span.copy()
    width, growth = np.maximum(width, tiny), np.maximum(growth, tiny)
    m = np.arange(DOSE_PANELS_PER_SIDE + 1) / DOSE_PANELS_PER_SIDE
    nodes_per = (3 * DOSE_PANELS_PER_SIDE + 2) * DOSE_NODES_PER_PANEL
    step = max(1, _BATCH_PAIRS // nodes_per)
    up0, vz, climb = above
    total = 0.0
    for s in range(0, len(span), step):
        sl = slice(s, s + step)
        edges = []
        for origin, scale, reach, sign in (
            (closest[sl], width[sl], span[sl] - closest[sl], 1.0),
            (closest[sl], width[sl], closest[sl], -1.0),
            (np.zeros_like(span[sl]), growth[sl], span[sl], 1.0),
        ):
            w0 = scale[:, None]
            grow = w0 * (np.power(1.0 + reach[:, None] / w0, m[None, :]) - 1.0)
            edges.append(origin[:, None] + sign * np.minimum(grow, reach[:, None]))
        cuts = np.sort(np.concatenate(edges, axis=1), axis=1)
        length = np.diff(cuts, axis=1)
        a = (cuts[:, :-1, None] + length[:, :, None] * _GL_NODES).reshape(len(length), -1)
        wts = (length[:, :, None] * _GL_WEIGHTS).reshape(a.shape)
        var = var0[sl, None] + 2.0 * diffusivity * a
        r2 = r2_0[sl, None] + a * (2.0 * r2_1[sl, None] + r2_2 * a)
        f = np.exp(-0.5 * np.maximum(r2, 0.0) / var) / (2.0 * math.pi * var) ** 1.5
        if vz == 0.0:
            f *= up0[sl, None]
        else:
            f = np.where(vz * a >= climb[sl, None], f, 0.0)
        total += float(counts[sl] @ np.einsum("ij,ij->i", f, wts))
    return total
