"""Compiled inner loops of the grain fill model: one pour, and slope relaxation.

This module holds only the numeric kernels; :mod:`scenes.fill_model` owns the grid, the
inputs and the bookkeeping. The kernels work on a flattened row-major (NX, NY) grid that
includes a ring of ground cells around the cart interior.

The pour, for an offset x (Δh of Eq. 3.7) of the tended cone c_i:

- each cell's threshold is t_i = h_i − c_i; at offset x a cell of the region holds
  max(0, x − t_i) more grain, and the region must hold the poured volume V / d²;
- the region grows from the impact cell. Grain runs from a cell into a strictly lower
  neighbour at any offset; into a neighbour that is not lower only once the cell has
  been raised to that neighbour's height, i.e. from the offset x_e = h_q − c_p on (the
  corrected Eq. 3.5: ≤, but only from grain that is actually there). Ground cells stand
  at the pile's free continuation past the wall (see :func:`continue_past_wall`): grain
  leaves the cart only over the rim, passes on only to ground cells, and what ground
  cells take is spilled;
- offsets are visited in increasing order. Where opening an edge would at once bring
  in cells below the cone (a ridge with lower ground behind it), the volume cannot be
  held at a single offset: the near side is filled exactly to the ridge and the rest
  is poured again from the ridge cell, with its own cone. Edges that open at exactly the
  same offset are taken in the order they were found (depth-first, neighbours −x, +x,
  −y, +y), so on a mirror-symmetric surface two ridges reached at once are not treated
  alike: the first one found takes the re-pour.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Bound on re-pours from a ridge cell within one pour (each one fills a region up to
#: a ridge, so a handful is typical; the bound only guards against a logic error).
_MAX_SUBPOURS = 10_000
#: Bound on Newton iterations of the offset solve; each strictly shrinks the set of
#: cells below the waterline, so region size + 2 is enough.
_NEWTON_SLACK = 2


@numba.njit(cache=True)
def _cone(
    c: int,
    ny: int,
    x0: float,
    y0: float,
    cell: float,
    xi: float,
    yi: float,
    h0: float,
    tan_front: float,
    tan_back: float,
    dir_x: float,
    dir_y: float,
) -> float:
    """Tended cone (Eq. 3.1/3.3 with slope tan α) at flat cell ``c``.

    The back of the pile (the side the stream moves toward) is an elliptical half-cone:
    the drop is sqrt(tan_f² a² + tan_b² b²) with a across and b along the stream, so it
    falls at tan(λα) straight back, at tan α sideways, is continuous at the sides and
    never steeper than tan α anywhere.
    """
    i = c // ny
    dx = x0 + i * cell - xi
    dy = y0 + (c - i * ny) * cell - yi
    along = dx * dir_x + dy * dir_y
    if along > 0.0:
        across = -dx * dir_y + dy * dir_x
        drop = math.sqrt((tan_front * across) ** 2 + (tan_back * along) ** 2)
    else:
        drop = tan_front * math.sqrt(dx * dx + dy * dy)
    return h0 - drop


@numba.njit(cache=True)
def _solve_offset(threshold: np.ndarray, n: int, volume_cells: float, x_start: float) -> float:
    """Exact x with Σ max(0, x − t_i) = V / d² over ``threshold[:n]``.

    The left-hand side is convex, piecewise linear and increasing, so Newton's method
    started right of the root (``x_start`` must be) decreases monotonically and stops on
    the root's linear piece.
    """
    x = x_start
    for _ in range(n + _NEWTON_SLACK):
        count = 0
        total = 0.0
        for m in range(n):
            if threshold[m] < x:
                count += 1
                total += threshold[m]
        if count == 0:
            return x  # the volume is below the rounding of the lowest threshold
        x_new = (volume_cells + total) / count
        if x_new >= x:
            break
        x = x_new
    return x


@numba.njit(cache=True)
def _held(threshold: np.ndarray, n: int, x: float) -> float:
    """Σ max(0, x − t_i) over ``threshold[:n]`` (grain held at offset x, in cell units)."""
    total = 0.0
    for m in range(n):
        if threshold[m] < x:
            total += x - threshold[m]
    return total


@numba.njit(cache=True)
def _neighbours(p: int, n_cells: int, ny: int, out: np.ndarray) -> int:
    """Write the 4-neighbours of flat cell p into ``out``; return how many."""
    k = 0
    pj = p % ny
    if p >= ny:
        out[k] = p - ny
        k += 1
    if p + ny < n_cells:
        out[k] = p + ny
        k += 1
    if pj > 0:
        out[k] = p - 1
        k += 1
    if pj < ny - 1:
        out[k] = p + 1
        k += 1
    return k


@numba.njit(cache=True)
def _grow(
    stack: np.ndarray,
    n_stack: int,
    open_at: float,
    height: np.ndarray,
    interior: np.ndarray,
    ny: int,
    cone_args: tuple,
    in_region: np.ndarray,
    region: np.ndarray,
    threshold: np.ndarray,
    n_region: int,
    edge_q: np.ndarray,
    edge_x: np.ndarray,
    n_edges: int,
    nb: np.ndarray,
) -> tuple[int, int]:
    """Add the cells on ``stack`` and everything strictly downhill of them to the region;
    record their other neighbours as frontier edges opening at max(h_q − c_p, open_at).
    Ground cells pass grain on to ground cells only. Returns the new (n_region, n_edges).
    """
    x0, y0, cell, cx, cy, h0, tan_front, tan_back, dir_x, dir_y = cone_args
    n_cells = height.shape[0]
    while n_stack > 0:
        n_stack -= 1
        p = stack[n_stack]
        c_p = _cone(p, ny, x0, y0, cell, cx, cy, h0, tan_front, tan_back, dir_x, dir_y)
        region[n_region] = p
        threshold[n_region] = height[p] - c_p
        n_region += 1
        k = _neighbours(p, n_cells, ny, nb)
        for m in range(k):
            q = nb[m]
            if in_region[q] or (interior[q] and not interior[p]):
                continue  # grain that left the cart does not come back in
            if height[q] < height[p]:
                in_region[q] = True
                stack[n_stack] = q
                n_stack += 1
            else:
                edge_q[n_edges] = q
                edge_x[n_edges] = max(height[q] - c_p, open_at)
                n_edges += 1
    return n_region, n_edges


@numba.njit(cache=True)
def pour_kernel(
    height: np.ndarray,
    interior: np.ndarray,
    ny: int,
    x0: float,
    y0: float,
    cell: float,
    seed: int,
    xi: float,
    yi: float,
    tan_front: float,
    tan_back: float,
    dir_x: float,
    dir_y: float,
    volume_m3: float,
    work: tuple,
) -> tuple[np.ndarray, np.ndarray, float, int]:
    """Pour ``volume_m3`` of grain landing at (xi, yi) in interior cell ``seed``.

    Parameters
    ----------
    height:
        (NX·NY,) float64 surface per cell, m; ground cells hold the rim height and are
        never changed. Interior cells are updated in place.
    interior:
        (NX·NY,) bool, True for cart-interior cells, False for ground cells.
    work:
        Scratch arrays from :func:`make_work` for this grid (reused between pours; left
        clean on return).

    Returns
    -------
    touched:
        (n,) int64 flat indices of cells that received grain (ground cells included).
    added:
        (n,) float64 grain thickness each received, m (on ground cells: spilled).
    delta_h:
        The offset Δh of the first cone (Eq. 3.7), m; negative when grain runs off.
    subpours:
        How many cones the grain was poured as (1 unless it ran over a ridge).
    """
    in_region, region, threshold, gain, touched, edge_q, edge_x, stack, nb = work
    n_touched = 0

    remaining = volume_m3 / (cell * cell)
    s = seed
    cx, cy = xi, yi
    first_delta = 0.0
    subpours = 0
    for sub in range(_MAX_SUBPOURS):
        subpours = sub + 1
        cone_args = (x0, y0, cell, cx, cy, height[s], tan_front, tan_back, dir_x, dir_y)
        in_region[s] = True
        stack[0] = s
        n_region, n_edges = _grow(
            stack,
            1,
            -np.inf,
            height,
            interior,
            ny,
            cone_args,
            in_region,
            region,
            threshold,
            0,
            edge_q,
            edge_x,
            0,
            nb,
        )
        ridge = -1
        while True:
            t_min = threshold[0]
            for m in range(1, n_region):
                t_min = min(t_min, threshold[m])
            x = _solve_offset(threshold, n_region, remaining, t_min + remaining)
            # The lowest frontier edge that this offset would open (dropping stale ones).
            best = -1
            best_x = np.inf
            write = 0
            for m in range(n_edges):
                if in_region[edge_q[m]]:
                    continue
                edge_q[write] = edge_q[m]
                edge_x[write] = edge_x[m]
                if edge_x[m] < best_x:
                    best_x = edge_x[m]
                    best = write
                write += 1
            n_edges = write
            if best < 0 or not x > best_x:
                break
            q = edge_q[best]
            n_before = n_region
            held_before = _held(threshold, n_region, best_x)
            in_region[q] = True
            stack[0] = q
            n_region, n_edges = _grow(
                stack,
                1,
                best_x,
                height,
                interior,
                ny,
                cone_args,
                in_region,
                region,
                threshold,
                n_region,
                edge_q,
                edge_x,
                n_edges,
                nb,
            )
            held_new = _held(threshold[n_before:], n_region - n_before, best_x)
            if held_new > 0.0 and held_before + held_new >= remaining:
                # The new cells sit below the cone already: a ridge. Fill the near side
                # exactly to it and pour the rest from the ridge cell.
                x = best_x
                for m in range(n_before, n_region):
                    in_region[region[m]] = False
                n_region = n_before
                ridge = q
                break
        if sub == 0:
            first_delta = x
        held = 0.0
        for m in range(n_region):
            c = region[m]
            g = x - threshold[m]
            if g > 0.0:
                held += g
                if gain[c] == 0.0:
                    touched[n_touched] = c
                    n_touched += 1
                gain[c] += g
                if interior[c]:
                    height[c] += g
        for m in range(n_region):
            in_region[region[m]] = False
        remaining -= held
        if ridge < 0 or remaining <= 0.0:
            break
        s = ridge
        i = s // ny
        cx = x0 + i * cell
        cy = y0 + (s - i * ny) * cell
    added = np.empty(n_touched, dtype=np.float64)
    for m in range(n_touched):
        added[m] = gain[touched[m]]
        gain[touched[m]] = 0.0
    return touched[:n_touched].copy(), added, first_delta, subpours


def make_work(n_cells: int) -> tuple:
    """Scratch arrays for :func:`pour_kernel` on a grid of ``n_cells`` cells."""
    return (
        np.zeros(n_cells, dtype=np.bool_),
        np.empty(n_cells, dtype=np.int64),
        np.empty(n_cells, dtype=np.float64),
        np.zeros(n_cells, dtype=np.float64),
        np.empty(n_cells, dtype=np.int64),
        np.empty(4 * n_cells, dtype=np.int64),
        np.empty(4 * n_cells, dtype=np.float64),
        np.empty(n_cells, dtype=np.int64),
        np.empty(4, dtype=np.int64),
    )


@numba.njit(cache=True)
def continue_past_wall(
    height: np.ndarray,
    interior: np.ndarray,
    ny: int,
    rim_z: float,
    step: float,
    work: np.ndarray,
) -> None:
    """Set the ground cells to the pile's free continuation beyond the wall.

    A ground cell stands at max(rim, level of its highest neighbour − ``step``) with
    ``step`` = d·tan α: at the rim, except where grain heaped above the rim at the wall
    continues outward at repose. Pouring onto the pile then puts on a ground cell what
    that continuation would hold (and that is spilled): never a hollow under the cone,
    never a wall. (NX·NY,) ``height`` is updated in place on ground cells only; ``work``
    is (NX·NY,) int64 scratch.
    """
    n_cells = height.shape[0]
    nb = np.empty(4, dtype=np.int64)
    n_work = 0
    for c in range(n_cells):
        if not interior[c]:
            height[c] = rim_z
    for p in range(n_cells):
        if not interior[p] or height[p] - step <= rim_z:
            continue
        k = _neighbours(p, n_cells, ny, nb)
        for m in range(k):
            q = nb[m]
            if not interior[q] and height[p] - step > height[q]:
                height[q] = height[p] - step
                work[n_work] = q
                n_work += 1
    while n_work > 0:
        n_work -= 1
        p = work[n_work]
        k = _neighbours(p, n_cells, ny, nb)
        for m in range(k):
            q = nb[m]
            if not interior[q] and height[p] - step > height[q]:
                height[q] = height[p] - step
                work[n_work] = q
                n_work += 1


@numba.njit(cache=True)
def relax_slopes(
    height: np.ndarray,
    floor: np.ndarray,
    interior: np.ndarray,
    ny: int,
    max_drop: float,
    tolerance: float,
    queued: np.ndarray,
    work: np.ndarray,
) -> int:
    """Let grain standing steeper than repose slide, conserving mass.

    Between 4-neighbour interior cells, wherever the upper one holds grain and stands
    more than ``max_drop`` (= d·tan α) + ``tolerance`` above the lower, move grain down:
    half the excess (which leaves the pair exactly at ``max_drop``), but no more than the
    upper cell holds. A work list revisits only cells next to a move, until no pair
    exceeds the bound. ``queued`` ((n,) bool, all False) and ``work`` ((n,) int64) are
    scratch arrays, left all False. Returns the number of moves.
    """
    n_cells = height.shape[0]
    nb = np.empty(4, dtype=np.int64)
    nb2 = np.empty(4, dtype=np.int64)
    head = 0
    n_work = 0
    # Start from the cells of the pairs (right and down neighbours) that exceed the bound.
    for p in range(n_cells):
        if not interior[p]:
            continue
        for q in (p + 1, p + ny):
            if q >= n_cells or not interior[q] or (q == p + 1 and q % ny == 0):
                continue
            if abs(height[p] - height[q]) - max_drop > tolerance:
                for c in (p, q):
                    if not queued[c]:
                        queued[c] = True
                        work[n_work] = c
                        n_work += 1
    moves = 0
    while n_work > 0:
        p = work[head]
        head = head + 1 if head + 1 < n_cells else 0
        n_work -= 1
        queued[p] = False
        k = _neighbours(p, n_cells, ny, nb)
        for m in range(k):
            q = nb[m]
            if not interior[q]:
                continue
            upper, lower = (p, q) if height[p] >= height[q] else (q, p)
            excess = height[upper] - height[lower] - max_drop
            if excess <= tolerance:
                continue
            delta = min(0.5 * excess, height[upper] - floor[upper])
            if delta <= 0.0:
                continue
            height[upper] -= delta
            height[lower] += delta
            moves += 1
            for c in (upper, lower):
                k2 = _neighbours(c, n_cells, ny, nb2)
                for m2 in range(k2):
                    r = nb2[m2]
                    if interior[r] and not queued[r]:
                        queued[r] = True
                        work[(head + n_work) % n_cells] = r
                        n_work += 1
                if not queued[c]:
                    queued[c] = True
                    work[(head + n_work) % n_cells] = c
                    n_work += 1
    return moves
