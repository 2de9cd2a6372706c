"""Where the grain stream meets a surface (seed Eq. 3.2): a ballistic path from the auger
boot, sampled finely enough to resolve the surface's cells, refined inside the last step.

The grain fill model asks it of its own surface; the reference IPM asks it of the surface
it measured. Both hand in a ``surface_at`` function, so the trajectory logic is one.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from scenes.constants import GRAVITY_MPS2

#: Trajectory samples per surface cell of horizontal travel (chosen: a quarter cell, so the
#: stream cannot step over a cell it would hit).
SAMPLES_PER_CELL = 4

#: ``surface_at(x, y) -> (surface_z, in_wall)``: (n,) float64 surface height, m, and (n,)
#: bool "this point is on a wall top" for (n,) float64 cart-frame points, m.
SurfaceFn = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def stream_impact(
    boot_xyz_m: np.ndarray,
    exit_velocity_mps: tuple[float, float, float] | np.ndarray,
    surface_at: SurfaceFn,
    cell_m: float,
    ground_z_m: float,
) -> tuple[float, float]:
    """Cart-frame (x, y), m, where the stream leaving ``boot_xyz_m`` ((3,) float m) with
    ``exit_velocity_mps`` ((3,) m/s, z up) first meets ``surface_at``. The stream falls no
    lower than ``ground_z_m``; one stopped by a wall top lands on the side it came from.
    ``cell_m``: the surface's resolution, m (> 0)."""
    a = np.asarray(boot_xyz_m, dtype=np.float64)
    vx, vy, vz = (float(v) for v in exit_velocity_mps)
    g = GRAVITY_MPS2
    drop = a[2] - ground_z_m
    if drop <= 0.0:
        return (float(a[0]), float(a[1]))
    t_end = (vz + math.sqrt(vz * vz + 2.0 * g * drop)) / g
    speed = math.hypot(vx, vy)
    n = max(2, math.ceil(speed * t_end * SAMPLES_PER_CELL / cell_m) + 1)
    t = np.linspace(0.0, t_end, n)
    x = a[0] + vx * t
    y = a[1] + vy * t
    z = a[2] + vz * t - 0.5 * g * t * t
    surface, in_wall = surface_at(x, y)
    below = np.flatnonzero(z <= surface)
    hit = int(below[0]) if len(below) else n - 1
    if hit == 0:
        return (float(x[0]), float(y[0]))
    if in_wall[hit]:
        before = np.flatnonzero(~in_wall[:hit])
        k = int(before[-1]) if len(before) else 0
        return (float(x[k]), float(y[k]))
    # Refine inside the last interval: z(t) = the surface height of the hit sample.
    h = surface[hit]
    disc = vz * vz + 2.0 * g * (a[2] - h)
    t_hit = (vz + math.sqrt(max(disc, 0.0))) / g
    t_hit = min(max(t_hit, t[hit - 1]), t[hit])
    return (float(a[0] + vx * t_hit), float(a[1] + vy * t_hit))
