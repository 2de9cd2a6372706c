"""A straightforward second implementation of one grain pour (seed section 3.1.2).

:class:`StraightforwardFillModel` is the grain fill model with its compiled pour kernel
(:func:`scenes.fill_kernel.pour_kernel`) replaced by plain Python and numpy written from
the algorithm the kernel documents: the flowing region is grown with a
:class:`collections.deque`, its frontier is a :mod:`heapq` of edges by the offset at
which they open, each cone's heights over the whole grid are one numpy expression, and
the offset Δh of Eq. 3.7 is found by bisection. It is the peer the benchmark measures
the kernel's speed against and the reference the tests hold the kernel's answers to.

The algorithm, for a tended cone c (Eq. 3.3: slope tan α, an elliptical back half of
slope tan(λα) facing the stream) and an offset x, where a region cell of surface h holds
max(0, x − t) more grain with t = h − c:

- the region starts as the impact cell and every cell strictly downhill of it; a region
  cell p opens to a neighbour q that is not lower once grain stands on p at q's height,
  i.e. from x = h_q − c_p on (never before the offset at which p itself joined). Ground
  cells stand at the rim height, take grain (spilled) and pass it only to ground cells;
- x rises from below: solve x for the region, open the lowest edge if x exceeds it, grow,
  solve again. If an opened edge brings in cells already below the cone at its offset
  and together with the region they would hold all the grain at that offset (a ridge
  with lower ground behind), the near side is filled exactly to the ridge and the rest
  of the grain is poured again from the ridge cell, with a cone of its own.

Edges that open at the same offset are taken in the order they were found, growing
depth-first and visiting neighbours −x, +x, −y, +y; the kernel breaks such ties the same
way, and when two ridges open at once the tie decides which one the grain runs over.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import deque

import numpy as np

from scenes import GrainFillModel

#: The bisection stops once the bracket on Δh is this narrow, m.
BISECTION_TOL_M = 1e-13
#: Bound on cones per pour (each re-pour starts beyond a ridge; a guard, not a knob).
MAX_CONES = 10_000


class StraightforwardFillModel(GrainFillModel):
    """:class:`scenes.GrainFillModel` with a plain Python pour; every other behaviour
    (impact point, jostling and slope relaxation, spill bookkeeping) is the base class's."""

    def _pour_cells(
        self, flat: np.ndarray, seed: int, impact: tuple[float, float], volume_m3: float
    ) -> tuple[np.ndarray, np.ndarray, float, int]:
        """One pour on the flattened full grid ``flat`` ((NX·NY,) float64 m, interior
        cells updated in place, ground cells at the rim height) from interior flat cell
        ``seed``. Returns (touched (n,) int64 flat indices of cells that received grain,
        added (n,) float64 thickness each received in m — on ground cells, spilled —,
        the first cone's offset Δh in m, the number of cones poured)."""
        if not volume_m3 > 0.0:
            raise ValueError(f"volume_m3 must be > 0 m³ for a pour, got {volume_m3!r}")
        inside = self._interior_flat
        remaining = volume_m3 / self.cell_m**2  # m of grain over one cell
        gained: dict[int, float] = {}  # flat index -> thickness received, m
        apex_cell, apex_xy = seed, impact
        first_offset = 0.0
        for cone_count in range(1, MAX_CONES + 1):
            offset, cells, thresholds, ridge = self._one_cone(flat, apex_cell, apex_xy, remaining)
            if cone_count == 1:
                first_offset = offset
            gain = offset - thresholds
            wet = gain > 0.0
            wet_cells, wet_gain = cells[wet], gain[wet]
            for c, g in zip(wet_cells.tolist(), wet_gain.tolist(), strict=True):
                gained[c] = gained.get(c, 0.0) + g
            into_cart = inside[wet_cells]  # a cone's region holds each cell once
            flat[wet_cells[into_cart]] += wet_gain[into_cart]
            remaining -= float(np.sum(wet_gain))
            if ridge is None or remaining <= 0.0:
                break
            i, j = divmod(ridge, self._full_shape[1])
            apex_cell = ridge
            apex_xy = (self._x0 + i * self.cell_m, self._y0 + j * self.cell_m)
        else:
            raise RuntimeError(f"pour at {impact} did not settle within {MAX_CONES} cones")
        touched = np.fromiter(gained.keys(), dtype=np.int64, count=len(gained))
        added = np.fromiter(gained.values(), dtype=np.float64, count=len(gained))
        return touched, added, first_offset, cone_count

    def _one_cone(
        self, flat: np.ndarray, apex_cell: int, apex_xy: tuple[float, float], volume: float
    ) -> tuple[float, np.ndarray, np.ndarray, int | None]:
        """Pour ``volume`` (m over one cell) as one cone with its apex on ``apex_cell`` at
        ``apex_xy``. Returns (offset x m, region (n,) int64 flat indices, their thresholds
        (n,) float64 m, the ridge cell to pour the rest from or None)."""
        nxf, nyf = self._full_shape
        inside = self._interior_flat.tolist()
        level = flat.tolist()
        h0 = level[apex_cell]
        cone = self._cone_heights(apex_xy, h0).tolist()
        in_region = [False] * len(level)
        region: list[int] = []
        thresholds: list[float] = []
        frontier: list[tuple[float, int, int]] = []  # (opening offset, found order, cell)
        found = itertools.count()

        def add_downhill(start: int, joined_at: float) -> None:
            """Add ``start`` and every cell strictly downhill of it; push the edges to
            neighbours that are not lower."""
            in_region[start] = True
            pending = deque([start])
            while pending:
                p = pending.pop()  # depth-first: the order edges are found breaks ties
                cone_p = cone[p]
                region.append(p)
                thresholds.append(level[p] - cone_p)
                i, j = divmod(p, nyf)
                for q, exists in (
                    (p - nyf, i > 0),
                    (p + nyf, i < nxf - 1),
                    (p - 1, j > 0),
                    (p + 1, j < nyf - 1),
                ):
                    if not exists or in_region[q] or (inside[q] and not inside[p]):
                        continue  # off the grid, already in, or back into the cart
                    if level[q] < level[p]:
                        in_region[q] = True
                        pending.append(q)
                    else:
                        opens = max(level[q] - cone_p, joined_at)
                        heapq.heappush(frontier, (opens, next(found), q))

        add_downhill(apex_cell, -math.inf)
        while True:
            offset = _solve_offset_bisection(np.array(thresholds), volume)
            while frontier and in_region[frontier[0][2]]:
                heapq.heappop(frontier)
            if not frontier or not offset > frontier[0][0]:
                return offset, np.array(region), np.array(thresholds), None
            opens, _, q = heapq.heappop(frontier)
            n_before = len(region)
            held_before = _held(np.array(thresholds), opens)
            add_downhill(q, opens)
            held_new = _held(np.array(thresholds[n_before:]), opens)
            if held_new > 0.0 and held_before + held_new >= volume:
                # Lower ground behind a ridge: fill this side to the ridge, pour the rest
                # from the ridge cell.
                region, thresholds = region[:n_before], thresholds[:n_before]
                return opens, np.array(region), np.array(thresholds), q

    def _cone_heights(self, apex_xy: tuple[float, float], h0: float) -> np.ndarray:
        """Tended cone at the centre of every cell of the full grid, (NX·NY,) float64 m,
        flat order: apex ``h0`` at ``apex_xy``; in front (and beside) the drop is
        tan α · r, behind it (displacement along the stream) the elliptical back
        sqrt((tan α · across)² + (tan(λα) · along)²)."""
        nxf, nyf = self._full_shape
        xs = self._x0 + np.arange(nxf) * self.cell_m
        ys = self._y0 + np.arange(nyf) * self.cell_m
        dx = (xs - apex_xy[0])[:, None]
        dy = (ys - apex_xy[1])[None, :]
        ux, uy = self._stream_dir
        along = dx * ux + dy * uy
        across = -dx * uy + dy * ux
        back = np.sqrt((self._tan_front * across) ** 2 + (self._tan_back * along) ** 2)
        front = self._tan_front * np.sqrt(dx * dx + dy * dy)
        return (h0 - np.where(along > 0.0, back, front)).ravel()


def _held(threshold_m: np.ndarray, offset_m: float) -> float:
    """Σ max(0, x − t) over ``threshold_m`` ((n,) float64 m) at offset x, m."""
    return float(np.sum(np.maximum(offset_m - threshold_m, 0.0)))


def _solve_offset_bisection(threshold_m: np.ndarray, volume_cells_m: float) -> float:
    """Δh with Σ max(0, Δh − t) = V / d², by bisection.

    ``threshold_m``: (n,) float64, t = h − c per region cell, m. ``volume_cells_m``: the
    volume over the cell area, m (> 0). The sum is continuous and non-decreasing in Δh,
    −V/d² at min t and ≥ 0 from min t + V/d² on, so that brackets the root. Once the
    bracket [lo, hi] is narrower than :data:`BISECTION_TOL_M`, the cells with t < hi are
    the ones that take grain (a threshold inside the bracket would add one cell whose
    share is below the tolerance), and on that linear piece the balance
    Σ (Δh − t) = V / d² gives Δh in closed form. The bracket alone would leave Δh up to
    1e-13 m off, enough to break the exact ties ("strictly lower") a symmetric pour makes.
    """
    lo = float(np.min(threshold_m))
    step = volume_cells_m
    hi = lo + step
    while _held(threshold_m, hi) < volume_cells_m:  # rounding, or a step below float spacing
        step *= 2.0
        hi = lo + step
    while hi - lo > BISECTION_TOL_M:
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break  # the bracket is down to adjacent floats
        if _held(threshold_m, mid) < volume_cells_m:
            lo = mid
        else:
            hi = mid
    active = threshold_m[threshold_m < hi]
    if len(active) == 0:
        return hi  # the volume is below the float spacing at the lowest threshold
    return (volume_cells_m + math.fsum(active.tolist())) / len(active)
