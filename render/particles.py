"""Particles: the grain stream from the auger boot and the dust cloud where it lands.

Each particle is a small octahedron (6 vertices, 8 faces). A part holds a fixed number of
particles (its capacity) so its face count never changes; particles not in use collapse
onto the boot point as zero-area triangles.

Randomness (docs/design.md, "Randomness and determinism"): every frame draws from
``default_rng(SeedSequence([world.seed, frame_index]))`` with ``frame_index =
round(world.t_s · 1000)`` (one index per millisecond), spawned into two child streams, the
first for the stream and the second for the dust, so neither depends on the other's
particle count and no global generator is touched.
"""

from __future__ import annotations

import math

import numpy as np

from scenes.constants import GRAVITY_MPS2
from scenes.world import WorldState

#: Stream particles alive at the combine's maximum flow (``combine.max_flow_m3s``); the
#: count is proportional to the flow and capped here (chosen: enough to read as a
#: continuous column from the IPM camera at 1280 × 720, cheap to draw).
STREAM_PARTICLES_AT_MAX_FLOW = 800
#: Size (vertex-to-vertex) of a stream particle, m (chosen: a clump of kernels, ~3 cm).
STREAM_PARTICLE_SIZE_M = 0.03
#: Radius of the stream's cross-section around the Eq. 3.2 trajectory, m (chosen: a
#: column a little narrower than the spout).
STREAM_RADIUS_M = 0.10
#: Dust particles are capped at this count per scene (chosen: 20,000 octahedra = 160,000
#: triangles; a 1.2 m cloud reaches it at a density of ~5,500 per m³).
DUST_MAX_PARTICLES = 20_000

#: Unit octahedron vertices (+x, −x, +y, −y, +z, −z) and its faces, counter-clockwise
#: seen from outside.
_OCTA_VERTICES = np.array(
    [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ]
)
_OCTA_FACES = np.array(
    [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
)


def frame_generators(world: WorldState) -> tuple[np.random.Generator, np.random.Generator]:
    """(stream, dust) generators of ``world``'s frame (see the module docstring)."""
    frame_index = round(world.t_s * 1000.0)
    stream_seq, dust_seq = np.random.SeedSequence([world.seed, frame_index]).spawn(2)
    return np.random.default_rng(stream_seq), np.random.default_rng(dust_seq)


def octahedra_faces(capacity: int) -> np.ndarray:
    """(8·capacity, 3) int64 faces of ``capacity`` octahedra stored 6 vertices apiece."""
    offsets = 6 * np.arange(capacity, dtype=np.int64)
    return (offsets[:, None, None] + _OCTA_FACES[None]).reshape(-1, 3)


def octahedra(
    centres_m: np.ndarray, size_m: float, capacity: int, rest_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and normals of ``capacity`` octahedra.

    centres_m: (n, 3) float, n <= capacity, world m; ``size_m`` vertex-to-vertex; the
    remaining capacity − n collapse onto ``rest_m`` (3,). Returns vertices and unit
    normals, both (6·capacity, 3) float64.
    """
    centres = np.asarray(centres_m, dtype=np.float64).reshape(-1, 3)
    n = len(centres)
    if n > capacity:
        raise ValueError(f"{n} particles exceed the part's capacity of {capacity}")
    all_centres = np.empty((capacity, 3))
    all_centres[:n] = centres
    all_centres[n:] = np.asarray(rest_m, dtype=np.float64)
    scale = np.zeros((capacity, 1, 1))
    scale[:n] = 0.5 * size_m
    vertices = all_centres[:, None, :] + scale * _OCTA_VERTICES[None]
    normals = np.broadcast_to(_OCTA_VERTICES[None], (capacity, 6, 3))
    return vertices.reshape(-1, 3), normals.reshape(-1, 3).copy()


def particle_centres(vertices: np.ndarray) -> np.ndarray:
    """Centres of the particles in use from a particle part's vertices ((6·c, 3) float):
    (n, 3) float64 m, collapsed (zero-size) particles left out."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 6, 3)
    extent = np.ptp(v, axis=1).max(axis=1)
    return v[extent > 0.0].mean(axis=1)


def _to_world(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def boot_cart_m(world: WorldState) -> np.ndarray:
    """(3,) float64 the boot point in the cart frame, m."""
    T = np.asarray(world.T_world_cart, dtype=np.float64)
    return T[:3, :3].T @ (np.asarray(world.boot_world_m, dtype=np.float64) - T[:3, 3])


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
    boot = boot_cart_m(world)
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


def trajectory_cart_m(world: WorldState, t_s: np.ndarray) -> np.ndarray:
    """(n, 3) float64 cart-frame points of Eq. 3.2 at times ``t_s`` (n,) s after leaving
    the boot: boot + v·t − ½·g·t²·ẑ."""
    t = np.asarray(t_s, dtype=np.float64)[:, None]
    v = np.asarray(world.exit_velocity_cart_mps, dtype=np.float64)
    p = boot_cart_m(world) + v * t
    p[:, 2] -= 0.5 * GRAVITY_MPS2 * t[:, 0] ** 2
    return p


def stream_count(world: WorldState) -> int:
    """Stream particles alive: ``STREAM_PARTICLES_AT_MAX_FLOW · flow / max_flow``, rounded,
    capped at :data:`STREAM_PARTICLES_AT_MAX_FLOW`; 0 with the auger off."""
    if not world.auger_on:
        return 0
    share = world.flow_m3s / world.combine.max_flow_m3s
    return min(STREAM_PARTICLES_AT_MAX_FLOW, round(STREAM_PARTICLES_AT_MAX_FLOW * share))


def stream_centres(world: WorldState, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) float64 world centres of the stream particles, m (n = :func:`stream_count`):
    stratified times along the fall from the boot to the impact point, each offset
    horizontally within :data:`STREAM_RADIUS_M` of the trajectory."""
    n = stream_count(world)
    if n == 0:
        return np.zeros((0, 3))
    t = stream_fall_time_s(world) * (np.arange(n) + rng.random(n)) / n
    p = trajectory_cart_m(world, t)
    r = STREAM_RADIUS_M * np.sqrt(rng.random(n))
    theta = 2.0 * math.pi * rng.random(n)
    p[:, 0] += r * np.cos(theta)
    p[:, 1] += r * np.sin(theta)
    return _to_world(np.asarray(world.T_world_cart, dtype=np.float64), p)


def dust_cloud_volume_m3(world: WorldState) -> float:
    """Volume of the dust cloud, m³: the half of the sphere of ``dust.cloud_radius_m`` that
    lies above the surface at the impact point, (2/3)·π·r³."""
    return 2.0 / 3.0 * math.pi * world.dust.cloud_radius_m**3


def dust_capacity(world: WorldState) -> int:
    """Dust particles while the auger pours: ``dust.density_per_m3`` × the cloud volume,
    rounded and capped at :data:`DUST_MAX_PARTICLES`."""
    n = round(world.dust.density_per_m3 * dust_cloud_volume_m3(world))
    return min(DUST_MAX_PARTICLES, n)


def dust_centres(world: WorldState, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) float64 world centres of the dust particles, m: uniform in the upper half of
    the sphere of ``dust.cloud_radius_m`` about :func:`impact_point_world`; n =
    :func:`dust_capacity` while the auger pours, else 0."""
    n = dust_capacity(world) if world.auger_on else 0
    if n == 0:
        return np.zeros((0, 3))
    direction = rng.standard_normal((n, 3))
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
    direction[:, 2] = np.abs(direction[:, 2])
    radius = world.dust.cloud_radius_m * np.cbrt(rng.random(n))
    return impact_point_world(world) + radius[:, None] * direction
