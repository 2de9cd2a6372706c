"""The grain fill model (seed section 3.1.2), with the corrections of docs/design.md
("Corrections to the seed's equations").

Per pour, grain landing at an impact point forms the tended cone of Eq. 3.1/3.3, whose
free slope is tan α (the printed r / tan α is a typo), with an elliptical back half of
slope tan(λα) facing the stream. It may only reach the flowing region grown from the
impact cell: into strictly lower neighbours, and into neighbours not higher than grain
actually standing there (Eq. 3.5 with ≤). The offset Δh of Eq. 3.7 is solved exactly so
that the added thickness times the cell area d² equals the poured volume; Δh may be
negative (grain running off a column or a slope at repose). Where the solution would
carry grain over a ridge onto lower ground, the near side is filled to the ridge and
the rest poured from the ridge. Grain leaves the cart only over the rim, into a ring of
ground cells, where it is spilled and reported with its location and left behind (the
cart moves on). Jostling (Eq. 3.8) filters grain thickness with the discrete Gaussian
kernel and reflecting walls, which conserves mass and adds variance σ²·τ exactly for a
pour of duration τ; grain left steeper than repose by it slides down.

The model is a plant in the python-control sense: :meth:`GrainFillModel.step` maps (state,
input, dt) to the next state and returns what happened. See :mod:`scenes.fill_kernel`
for the compiled loops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.constants import FILL_CELL_M
from scenes.heightmap import Heightmap
from scenes.specs import CartSpec, GrainSpec
from scenes.trajectory import stream_impact

#: Allowed grid cell sizes, m (issue range 1 cm to 50 cm, with margin).
CELL_RANGE_M = (0.005, 1.0)
#: Jostling below this σ in cells is a no-op (the Gaussian is narrower than 1/1000 cell).
_MIN_JOSTLE_SIGMA_CELLS = 1e-3
#: Discrete Gaussian taps smaller than this are dropped (relative to the sum, 1).
_JOSTLE_TAP_CUTOFF = 1e-15
#: Jostle kernels kept per model (one per distinct σ·√τ; steps usually share one).
_JOSTLE_CACHE_SIZE = 8
#: Slope relaxation after jostling stops when no pair of cells stands more than this
#: above the repose bound d·tan α, m (a micrometre: far below any height that matters).
RELAX_TOLERANCE_M = 1e-6


@dataclass(frozen=True, eq=False)
class PourResult:
    """What one pour did.

    Attributes
    ----------
    impact_xy_m:
        Cart-frame impact point, m.
    poured_m3, in_cart_m3, spilled_m3:
        Volume poured, volume that stayed in the cart, volume that reached the ground
        ring or fell outside the grid (m³); poured = in_cart + spilled.
    delta_h_m:
        The cone offset Δh of Eq. 3.7, m (0 when nothing was poured or it all fell outside).
    subpours:
        How many cones the grain was poured as (more than 1 when it ran over a ridge).
    spill_xy_m:
        (k, 2) float64, cart-frame centres of ground cells that received grain, m (or the
        impact point itself when the grain missed the grid).
    spill_cell_m3:
        (k,) float64, volume each of those received, m³.
    """

    impact_xy_m: tuple[float, float]
    poured_m3: float
    in_cart_m3: float
    spilled_m3: float
    delta_h_m: float
    spill_xy_m: np.ndarray
    spill_cell_m3: np.ndarray
    subpours: int = 0


def _finite(name: str, value: object, shape: tuple[int, ...] | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _scalar(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _non_negative(name: str, value: float) -> float:
    v = _scalar(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def grid_size(length_m: float, width_m: float, cell_m: float) -> tuple[int, int, int]:
    """(nx, ny, ring) of the model's grid for a cart interior of ``length_m`` × ``width_m``
    at cell size ``cell_m``: nx × ny cells over the interior and a ring of ``ring`` ground
    cells around it, wide enough for the cone of any heap the walls can hold (at most half
    the narrower side times tan α above the rim) to fall below the rim within it, so the
    overhang of a cone past the wall is all spilled. The arrays are (nx + 2·ring,
    ny + 2·ring)."""
    nx = max(1, round(length_m / cell_m))
    ny = max(1, round(width_m / cell_m))
    return nx, ny, math.ceil(0.5 * min(nx, ny)) + 2


class GrainFillModel:
    """Grain piling in a cart on a square grid of cells.

    Parameters
    ----------
    cart, grain:
        Specifications; the cart's interior is tiled by round(L / d) × round(W / d) cells
        of exactly ``cell_m`` (so the modelled interior differs from the spec by less than
        half a cell on each axis).
    cell_m:
        Grid cell size d, m, within :data:`CELL_RANGE_M`.
    jostle_sigma_m:
        Jostling strength: the σ (m) of the Gaussian the grain thickness is filtered with
        per second of pouring; a pour of duration τ is filtered with σ·√τ, so the result
        does not depend on the time step. ``None`` takes ``cart.jostle_sigma_m``; 0 is off.
    exit_velocity_mps:
        Grain velocity leaving the auger boot in the cart frame, (vx, vy, vz) m/s, for the
        trajectory of Eq. 3.2. Default: 1.5 m/s toward the far rim and 2 m/s down (S660,
        seed section 3.1.3).
    """

    def __init__(
        self,
        cart: CartSpec,
        grain: GrainSpec,
        cell_m: float = FILL_CELL_M,
        jostle_sigma_m: float | None = None,
        exit_velocity_mps: tuple[float, float, float] = (0.0, 1.5, -2.0),
    ) -> None:
        d = _scalar("cell_m", cell_m)
        if not CELL_RANGE_M[0] <= d <= CELL_RANGE_M[1]:
            raise ValueError(
                f"cell_m must be in [{CELL_RANGE_M[0]}, {CELL_RANGE_M[1]}] m, got {cell_m!r}"
            )
        sigma = cart.jostle_sigma_m if jostle_sigma_m is None else jostle_sigma_m
        self._jostle_sigma_m = _non_negative("jostle_sigma_m", sigma)
        self._exit_velocity = _finite("exit_velocity_mps", exit_velocity_mps, (3,))
        if not 1.0 <= grain.angle_of_repose_deg <= 89.0:
            raise ValueError(
                "grain.angle_of_repose_deg must be in [1, 89] deg, "
                f"got {grain.angle_of_repose_deg!r}"
            )
        if not 0.0 < grain.back_pile_lambda <= 1.0:
            raise ValueError(
                f"grain.back_pile_lambda must be in (0, 1], got {grain.back_pile_lambda!r}"
            )
        self.cart = cart
        self.grain = grain
        self.cell_m = d
        alpha = math.radians(grain.angle_of_repose_deg)
        self._tan_front = math.tan(alpha)
        self._tan_back = math.tan(grain.back_pile_lambda * alpha)
        # Horizontal direction of the stream: the back of the pile (Eq. 3.3) faces it.
        vx, vy = float(self._exit_velocity[0]), float(self._exit_velocity[1])
        speed = math.hypot(vx, vy)
        self._stream_dir = (vx / speed, vy / speed) if speed > 0.0 else (0.0, 0.0)

        self.nx, self.ny, k = grid_size(cart.length_m, cart.width_m, d)
        self._ring = k
        self._full_shape = (self.nx + 2 * k, self.ny + 2 * k)
        self._x0 = -(0.5 * self.nx + k) * d + 0.5 * d
        self._y0 = -(0.5 * self.ny + k) * d + 0.5 * d
        self.rim_z_m = cart.rim_z_m
        self.ground_z_m = -cart.floor_height_m
        self._half_inner = (0.5 * self.nx * d, 0.5 * self.ny * d)
        self._wall_m = cart.wall_thickness_m

        interior = np.zeros(self._full_shape, dtype=bool)
        interior[k : k + self.nx, k : k + self.ny] = True
        self._interior = interior
        self._interior_flat = interior.ravel()
        xs, ys = self._full_centres()
        # Ground cells stand at the rim height for the pour (grain reaches them only over
        # the rim) and keep it: grain that lands there is spilled and left behind.
        base = np.full(self._full_shape, self.rim_z_m)
        base[k : k + self.nx, k : k + self.ny] = cart.floor_z(
            xs[k : k + self.nx, None], ys[None, k : k + self.ny]
        )
        self._base = base
        self._floor_flat = base.ravel().copy()
        self._height = base.copy()
        self._poured_m3 = 0.0
        self._spilled_m3 = 0.0
        self._jostle_weights: dict[float, np.ndarray] = {}
        from scenes.fill_kernel import make_work

        self._work = make_work(self._interior_flat.size)
        self._relax_queued = np.zeros(self._interior_flat.size, dtype=bool)
        self._relax_work = np.empty(self._interior_flat.size, dtype=np.int64)
        self._continue_past_wall()

    # -- grid geometry -------------------------------------------------------------------

    def _full_centres(self) -> tuple[np.ndarray, np.ndarray]:
        nxf, nyf = self._full_shape
        return (
            self._x0 + self.cell_m * np.arange(nxf),
            self._y0 + self.cell_m * np.arange(nyf),
        )

    @property
    def interior_slice(self) -> tuple[slice, slice]:
        """Index of the cart interior inside the full grid (interior plus ground ring)."""
        k = self._ring
        return (slice(k, k + self.nx), slice(k, k + self.ny))

    @property
    def floor(self) -> Heightmap:
        """The inner floor h_cart on the interior grid."""
        return self._interior_heightmap(self._base)

    def _interior_heightmap(self, full: np.ndarray) -> Heightmap:
        d = self.cell_m
        origin = (self._x0 + self._ring * d, self._y0 + self._ring * d)
        z = full[self.interior_slice].astype(np.float32)
        return Heightmap(origin, (d, d), z, np.ones(z.shape, dtype=bool))

    # -- state -----------------------------------------------------------------------------

    @property
    def heightmap(self) -> Heightmap:
        """Grain surface over the cart interior, cart frame, m (the floor where empty)."""
        return self._interior_heightmap(self._height)

    @property
    def surface_m(self) -> np.ndarray:
        """(NX, NY) float64 copy of the surface on the full grid: the interior, and the
        ground ring at ground height (spilled grain is not kept)."""
        return np.where(self._interior, self._height, self.ground_z_m)

    @property
    def grain_volume_m3(self) -> float:
        """Grain in the cart, m³."""
        thickness = self._height[self.interior_slice] - self._base[self.interior_slice]
        return float(np.sum(thickness) * self.cell_m**2)

    @property
    def spilled_m3(self) -> float:
        """Cumulative spilled grain since the last reset, m³."""
        return self._spilled_m3

    @property
    def poured_m3(self) -> float:
        """Cumulative poured grain since the last reset, m³."""
        return self._poured_m3

    def reset(self, heightmap: Heightmap | None = None) -> None:
        """Empty the cart, or set its surface from ``heightmap`` (any grid over the cart
        frame; resampled area-weighted onto the model grid, floor where it has no value,
        never below the floor). Clears the ground ring and the cumulative counters."""
        self._height = self._base.copy()
        if heightmap is not None:
            d = self.cell_m
            origin = (self._x0 + self._ring * d, self._y0 + self._ring * d)
            if (
                heightmap.shape == (self.nx, self.ny)
                and np.allclose(heightmap.origin_xy_m, origin, atol=1e-9)
                and np.allclose(heightmap.cell_xy_m, (d, d), atol=1e-12)
            ):
                grid = heightmap
            else:
                grid = heightmap.resample(origin, (d, d), (self.nx, self.ny))
            floor = self._base[self.interior_slice]
            z = np.where(grid.valid, grid.z.astype(np.float64), floor)
            self._height[self.interior_slice] = np.maximum(z, floor)
        self._continue_past_wall()
        self._poured_m3 = 0.0
        self._spilled_m3 = 0.0

    # -- dynamics --------------------------------------------------------------------------

    def pour(
        self, impact_xy_m: tuple[float, float], volume_m3: float, duration_s: float = 0.0
    ) -> PourResult:
        """Add ``volume_m3`` of grain landing at cart-frame ``impact_xy_m``.

        ``duration_s`` is the time over which that grain arrived; it sets the jostling
        (σ·√duration). Grain landing outside the cart interior is all spilled.
        """
        xy = _finite("impact_xy_m", impact_xy_m, (2,))
        volume = _non_negative("volume_m3", volume_m3)
        duration = _non_negative("duration_s", duration_s)
        impact = (float(xy[0]), float(xy[1]))
        if volume == 0.0:
            return PourResult(impact, 0.0, 0.0, 0.0, 0.0, np.zeros((0, 2)), np.zeros(0))
        self._poured_m3 += volume
        cell = self._cell_of(impact)
        if cell is None or not self._interior[cell]:
            self._spilled_m3 += volume
            self._jostle_for(duration)
            self._continue_past_wall()
            return PourResult(
                impact, volume, 0.0, volume, 0.0, np.array([impact]), np.array([volume]), 0
            )
        seed = cell[0] * self._full_shape[1] + cell[1]
        touched, added, delta_h, subpours = self._pour_cells(
            self._height.ravel(), seed, impact, volume
        )
        ground = ~self._interior_flat[touched]
        held = float(np.sum(added))
        # Book exactly the poured volume, split as the kernel split it.
        share = volume / (held * self.cell_m**2) if held > 0.0 else 0.0
        spill_cell_m3 = added[ground] * self.cell_m**2 * share
        spilled = float(np.sum(spill_cell_m3))
        self._spilled_m3 += spilled
        self._jostle_for(duration)
        self._continue_past_wall()
        xs, ys = self._full_centres()
        ii, jj = np.divmod(touched[ground], self._full_shape[1])
        spill_xy = np.stack([xs[ii], ys[jj]], axis=1) if len(ii) else np.zeros((0, 2))
        return PourResult(
            impact,
            volume,
            volume - spilled,
            spilled,
            float(delta_h),
            spill_xy,
            spill_cell_m3,
            int(subpours),
        )

    def step(
        self, auger_xyz_m: tuple[float, float, float], flow_m3s: float, dt_s: float
    ) -> PourResult:
        """Advance by ``dt_s`` with the auger boot at cart-frame ``auger_xyz_m`` pouring
        ``flow_m3s``: find where the stream (Eq. 3.2) first meets the surface, pour there."""
        auger = _finite("auger_xyz_m", auger_xyz_m, (3,))
        flow = _non_negative("flow_m3s", flow_m3s)
        dt = _scalar("dt_s", dt_s)
        if dt <= 0.0:
            raise ValueError(f"dt_s must be > 0 s, got {dt_s!r}")
        impact = self._impact_point(auger)
        if flow == 0.0:
            return PourResult(impact, 0.0, 0.0, 0.0, 0.0, np.zeros((0, 2)), np.zeros(0))
        return self.pour(impact, flow * dt, duration_s=dt)

    def impact_point(
        self, auger_xyz_m: tuple[float, float, float] | np.ndarray
    ) -> tuple[float, float]:
        """Where the grain stream from the boot first meets the surface (Eq. 3.2), cart-frame
        (x, y) m. Walls stop the stream at rim height; the grain then lands on the side it
        came from. Past the grid the ground is flat at the ground height."""
        return self._impact_point(_finite("auger_xyz_m", auger_xyz_m, (3,)))

    def _impact_point(self, a: np.ndarray) -> tuple[float, float]:
        return stream_impact(a, self._exit_velocity, self._surface_at, self.cell_m, self.ground_z_m)

    # -- helpers ---------------------------------------------------------------------------

    def _pour_cells(
        self, flat: np.ndarray, seed: int, impact: tuple[float, float], volume_m3: float
    ) -> tuple[np.ndarray, np.ndarray, float, int]:
        """One pour on the flattened full grid ``flat`` ((NX·NY,) float64 m, interior
        cells updated in place, ground cells at the rim height) from interior flat cell
        ``seed``. Returns (touched (n,) int64 flat indices of cells that received grain,
        added (n,) float64 thickness each received in m — on ground cells, spilled —,
        the first cone's offset Δh in m, the number of cones poured)."""
        from scenes.fill_kernel import pour_kernel

        return pour_kernel(
            flat,
            self._interior_flat,
            self._full_shape[1],
            self._x0,
            self._y0,
            self.cell_m,
            seed,
            impact[0],
            impact[1],
            self._tan_front,
            self._tan_back,
            self._stream_dir[0],
            self._stream_dir[1],
            volume_m3,
            self._work,
        )

    def _cell_of(self, xy: tuple[float, float]) -> tuple[int, int] | None:
        fi = (xy[0] - self._x0) / self.cell_m + 0.5
        fj = (xy[1] - self._y0) / self.cell_m + 0.5
        nxf, nyf = self._full_shape
        if 0.0 <= fi < nxf and 0.0 <= fj < nyf:
            return (math.floor(fi), math.floor(fj))
        return None

    def _surface_at(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Surface height under points: interior cells, wall tops at the rim, the ground
        everywhere else."""
        fi = (x - self._x0) / self.cell_m + 0.5
        fj = (y - self._y0) / self.cell_m + 0.5
        nxf, nyf = self._full_shape
        inside = (fi >= 0.0) & (fi < nxf) & (fj >= 0.0) & (fj < nyf)
        surface = np.full(x.shape, self.ground_z_m)
        i = fi[inside].astype(np.int64)
        j = fj[inside].astype(np.int64)
        surface[inside] = np.where(self._interior[i, j], self._height[i, j], self.ground_z_m)
        hx, hy = self._half_inner
        w = self._wall_m
        ax, ay = np.abs(x), np.abs(y)
        in_wall = (ax <= hx + w) & (ay <= hy + w) & ((ax > hx) | (ay > hy))
        surface[in_wall] = np.maximum(surface[in_wall], self.rim_z_m)
        return surface, in_wall

    def _continue_past_wall(self) -> None:
        from scenes.fill_kernel import continue_past_wall

        continue_past_wall(
            self._height.ravel(),
            self._interior_flat,
            self._full_shape[1],
            self.rim_z_m,
            self.cell_m * self._tan_front,
            self._relax_work,
        )

    def _jostle_for(self, duration_s: float) -> None:
        if duration_s > 0.0:
            self._jostle(self._jostle_sigma_m * math.sqrt(duration_s))

    def _jostle(self, sigma_m: float) -> None:
        from scipy import ndimage

        from scenes.fill_kernel import relax_slopes

        sigma_cells = sigma_m / self.cell_m
        if sigma_cells < _MIN_JOSTLE_SIGMA_CELLS:
            return
        weights = self._jostle_weights.get(sigma_cells)
        if weights is None:
            weights = discrete_gaussian(sigma_cells)
            if len(self._jostle_weights) >= _JOSTLE_CACHE_SIZE:
                self._jostle_weights.pop(next(iter(self._jostle_weights)))
            self._jostle_weights[sigma_cells] = weights
        inner = self.interior_slice
        thickness = self._height[inner] - self._base[inner]
        # Half-sample reflection makes the filter matrix symmetric with unit row sums, so
        # its columns also sum to one: no grain is lost or made at the walls.
        smoothed = ndimage.correlate1d(thickness, weights, axis=0, mode="reflect")
        smoothed = ndimage.correlate1d(smoothed, weights, axis=1, mode="reflect")
        self._height[inner] = self._base[inner] + np.maximum(smoothed, 0.0)
        # Thickness smoothing over a sloped floor can leave grain steeper than repose at
        # the floor's kinks; let it slide (mass-conserving).
        relax_slopes(
            self._height.ravel(),
            self._floor_flat,
            self._interior_flat,
            self._full_shape[1],
            self.cell_m * self._tan_front,
            RELAX_TOLERANCE_M,
            self._relax_queued,
            self._relax_work,
        )


def discrete_gaussian(sigma_cells: float) -> np.ndarray:
    """Taps of the discrete Gaussian kernel T(n, t) = e^(-t) I_n(t) with t = σ² (cells²):
    the discrete analogue of Eq. 3.9, whose variance is exactly σ² and which composes
    exactly (T(t1) * T(t2) = T(t1 + t2)). Separable: filter x, then y."""
    from scipy import special

    t = sigma_cells * sigma_cells
    radius = max(1, math.ceil(8.0 * sigma_cells + 8.0))
    n = np.arange(-radius, radius + 1)
    taps = special.ive(np.abs(n), t)
    taps = taps[taps >= _JOSTLE_TAP_CUTOFF * taps.max()]
    return taps / taps.sum()
