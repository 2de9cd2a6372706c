"""Compiled inner loop of the grain fill model: one pour on the cell grid.

This module holds only the numeric kernel; :mod:`scenes.fill_model` owns the grid, the
inputs and the bookkeeping. The kernel works on a flattened row-major (NX, NY) grid that
includes the ring of ground cells.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Bound on the outer fixed-point rounds (flowing region growth). Each round adds at least
#: one cell, so the loop ends by itself; the bound only guards against a logic error.
_MAX_ROUNDS = 1_000_000
#: Bound on the Newton iterations of the offset solve; each one strictly shrinks the set
#: of cells below the waterline, so n_cells + 2 is enough.
_NEWTON_SLACK = 2


@numba.njit(cache=True)
def _cone(
    i: int,
    j: int,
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
    """Height of the tended cone (Eq. 3.1/3.3 with the slope tan α) at cell (i, j)."""
    dx = x0 + i * cell - xi
    dy = y0 + j * cell - yi
    r = math.sqrt(dx * dx + dy * dy)
    slope = tan_back if dx * dir_x + dy * dir_y > 0.0 else tan_front
    return h0 - r * slope


@numba.njit(cache=True)
def _grow(
    level: np.ndarray,
    interior: np.ndarray,
    in_region: np.ndarray,
    members: np.ndarray,
    n_members: int,
    queue: np.ndarray,
    n_queue: int,
    ny: int,
    rim_z: float,
) -> int:
    """Grow the flowing region breadth-first from the cells in ``queue[:n_queue]``.

    A neighbour joins when it is not higher than the cell grain flows from (the corrected
    Eq. 3.5); crossing the cart wall, between an interior cell and a ground cell, also
    needs the source cell to reach the rim. Returns the new member count.
    """
    n_cells = level.shape[0]
    head = 0
    while head < n_queue:
        p = queue[head]
        head += 1
        lp = level[p]
        pi = p // ny
        pj = p - pi * ny
        for k in range(4):
            if k == 0:
                if pi == 0:
                    continue
                q = p - ny
            elif k == 1:
                if p + ny >= n_cells:
                    continue
                q = p + ny
            elif k == 2:
                if pj == 0:
                    continue
                q = p - 1
            else:
                if pj == ny - 1:
                    continue
                q = p + 1
            if in_region[q] or level[q] > lp:
                continue
            if interior[q] != interior[p] and lp < rim_z:
                continue
            in_region[q] = True
            members[n_members] = q
            n_members += 1
            queue[n_queue] = q
            n_queue += 1
    return n_members


@numba.njit(cache=True)
def _solve_offset(threshold: np.ndarray, n: int, volume_cells: float) -> float:
    """Exact Δh with Σ max(0, Δh − t_i) = V / d² over the region.

    ``threshold[:n]`` holds t_i = h_in − h_cone per region cell. The left-hand side is
    convex, piecewise linear and increasing, so Newton's method started right of the root
    decreases monotonically and stops exactly on the root's linear piece.
    """
    t_min = threshold[0]
    for m in range(1, n):
        t_min = min(t_min, threshold[m])
    x = t_min + volume_cells
    for _ in range(n + _NEWTON_SLACK):
        count = 0
        total = 0.0
        for m in range(n):
            if threshold[m] < x:
                count += 1
                total += threshold[m]
        x_new = (volume_cells + total) / count
        if x_new >= x:
            break
        x = x_new
    return x


@numba.njit(cache=True)
def pour_kernel(
    height: np.ndarray,
    interior: np.ndarray,
    ny: int,
    x0: float,
    y0: float,
    cell: float,
    rim_z: float,
    seed: int,
    xi: float,
    yi: float,
    tan_front: float,
    tan_back: float,
    dir_x: float,
    dir_y: float,
    volume_m3: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Pour ``volume_m3`` of grain landing at (xi, yi) on the flattened grid.

    Parameters
    ----------
    height:
        (NX·NY,) float64, surface height per cell, m; updated in place.
    interior:
        (NX·NY,) bool, True for cart-interior cells, False for ground cells.
    seed:
        Flat index of the cell containing the impact point.

    Returns
    -------
    members:
        (n,) int64 flat indices of the flowing region.
    added:
        (n,) float64 grain thickness each member received, m.
    delta_h:
        The cone offset Δh of Eq. 3.7, m (negative when grain runs off a slope).
    """
    n_cells = height.shape[0]
    h_in = height.copy()
    level = height.copy()
    in_region = np.zeros(n_cells, dtype=np.bool_)
    members = np.empty(n_cells, dtype=np.int64)
    queue = np.empty(n_cells, dtype=np.int64)
    cone = np.empty(n_cells, dtype=np.float64)
    threshold = np.empty(n_cells, dtype=np.float64)
    h0 = h_in[seed]

    in_region[seed] = True
    members[0] = seed
    queue[0] = seed
    n_members = _grow(level, interior, in_region, members, 1, queue, 1, ny, rim_z)
    volume_cells = volume_m3 / (cell * cell)
    delta_h = 0.0
    n_solved = 0
    for _ in range(_MAX_ROUNDS):
        for m in range(n_solved, n_members):
            c = members[m]
            ci = c // ny
            cone[m] = _cone(
                ci, c - ci * ny, x0, y0, cell, xi, yi, h0, tan_front, tan_back, dir_x, dir_y
            )
            threshold[m] = h_in[c] - cone[m]
        n_solved = n_members
        delta_h = _solve_offset(threshold, n_members, volume_cells)
        # Grain now stands at max(h_in, cone + Δh); let it flow on from the raised cells.
        n_queue = 0
        for m in range(n_members):
            c = members[m]
            raised = cone[m] + delta_h
            new_level = raised if raised > h_in[c] else h_in[c]
            if new_level > level[c]:
                queue[n_queue] = c
                n_queue += 1
            level[c] = new_level
        before = n_members
        n_members = _grow(level, interior, in_region, members, n_members, queue, n_queue, ny, rim_z)
        if n_members == before:
            break

    added = np.empty(n_members, dtype=np.float64)
    for m in range(n_members):
        c = members[m]
        gain = delta_h - threshold[m]
        if gain > 0.0:
            height[c] = h_in[c] + gain
            added[m] = gain
        else:
            added[m] = 0.0
    return members[:n_members].copy(), added, delta_h
