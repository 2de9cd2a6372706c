"""Particles: the grain stream from the auger boot, the dust cloud where it lands and the
rising dust plume (:mod:`scenes.plume`).

Each particle is a small octahedron (6 vertices, 8 faces). A part holds a fixed number of
particles (its capacity) so its face count never changes; particles not in use collapse
onto the boot point as zero-area triangles.

Randomness (docs/design.md, "Randomness and determinism"): every frame draws from
``default_rng(SeedSequence([world.seed, frame_index]))`` with ``frame_index =
round(world.t_s · 1000)`` (one index per millisecond), spawned into child streams, the
first for the stream, the second for the dust and the third for the plume
(:func:`plume_generator`), so none depends on another's particle count and no global
generator is touched.

The plume's particles are drawn from the same density field the lens model reads
(:meth:`scenes.plume.DustPlume.density`): at ``world.t_s`` each airborne puff is its
reflected Gaussian, and the particles drawn are those of the field inside the plume's
view box (:func:`plume_box`: the cart's box widened by :data:`PLUME_VIEW_MARGIN_M`; dust
farther out is not drawn). Puff j holds N_j·f_j of them on average, f_j the share of its
Gaussian inside the box (exact, per axis); round(Σ N_j·f_j) particles are spread over the
puffs by a multinomial draw, each placed by its puff's Gaussian truncated to the box
(inverse-CDF sampling) and reflected at its ground. When more are in the box than the
part holds (:data:`PLUME_MAX_PARTICLES`), that many are drawn and every particle grows
by √(in box / drawn), which keeps the projected area per unit volume, so the optical
depth along every ray, in expectation (up to :data:`PLUME_MAX_PARTICLE_SIZE_M`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

from scenes.constants import GRAVITY_MPS2
from scenes.plume import impact_point_world as impact_point_world
from scenes.plume import stream_fall_time_s as stream_fall_time_s
from scenes.plume import surface_height_m as surface_height_m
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
#: Plume particles a scene with rising dust holds, whatever the time (chosen: as many as
#: the dust cloud's cap, 160,000 triangles).
PLUME_MAX_PARTICLES = 20_000
#: How far beyond the cart's box (its interior from the ground to the rim) plume
#: particles are drawn, m (chosen: the IPM camera on the auger, 3-5 m above the cart with
#: a 90° field of view, sees the ground a few metres beyond the walls; dust farther out is
#: outside its view or far behind what it measures).
PLUME_VIEW_MARGIN_M = 8.0
#: Largest a plume particle grows to keep the optical depth, m (chosen: five times the
#: default mote; larger ones, a metre from the lens, read as blocks across the image
#: rather than as haze. Denser dust than this keeps is drawn thinner than its field: the
#: lens dirt and the benchmark's densities read the field itself).
PLUME_MAX_PARTICLE_SIZE_M = 0.06
#: Spawn index of the plume's stream among a frame's children (after the stream's and
#: the dust's).
_PLUME_CHILD = 2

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


def _frame_key(world: WorldState) -> list[int]:
    """The entropy of ``world``'s frame: [seed, round(t_s · 1000)], and for a time before
    0 (an exposure's first sub-frames at t = 0) [seed, −index, 1], distinct from every
    later frame's."""
    frame_index = round(world.t_s * 1000.0)
    if frame_index >= 0:
        return [world.seed, frame_index]
    return [world.seed, -frame_index, 1]


def frame_generators(world: WorldState) -> tuple[np.random.Generator, np.random.Generator]:
    """(stream, dust) generators of ``world``'s frame (see the module docstring)."""
    stream_seq, dust_seq = np.random.SeedSequence(_frame_key(world)).spawn(2)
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


# -- the rising dust plume ------------------------------------------------------------------


def plume_generator(world: WorldState) -> np.random.Generator:
    """The plume's generator of ``world``'s frame: the third child of the frame's
    ``SeedSequence`` (the first two are :func:`frame_generators`')."""
    seq = np.random.SeedSequence(_frame_key(world), spawn_key=(_PLUME_CHILD,))
    return np.random.default_rng(seq)


def plume_capacity(world: WorldState) -> int:
    """Plume particles a scene of ``world`` holds: :data:`PLUME_MAX_PARTICLES` with rising
    dust (at every time, so a scene built once is updated every frame), 0 without."""
    return 0 if world.plume is None else PLUME_MAX_PARTICLES


def _view_box(world: WorldState) -> np.ndarray:
    """(2, 3) world box of the cart (ground to rim) widened by the view margin; its
    bottom is not a limit (particles lie above their puff's ground)."""
    cart = world.cart
    hx, hy = 0.5 * cart.length_m, 0.5 * cart.width_m
    corners = np.array(
        [
            [x, y, z]
            for x in (-hx, hx)
            for y in (-hy, hy)
            for z in (-cart.floor_height_m, cart.depth_m)
        ]
    )
    pts = _to_world(np.asarray(world.T_world_cart, dtype=np.float64), corners)
    m = PLUME_VIEW_MARGIN_M
    return np.array([pts.min(axis=0) - [m, m, 0.0], pts.max(axis=0) + m])


def _share(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Φ(hi) − Φ(lo) for standardised bounds lo <= hi, from the nearer tail."""
    upper = lo > 0.0
    a = np.where(upper, -hi, lo)
    b = np.where(upper, -lo, hi)
    return np.maximum(special.ndtr(b) - special.ndtr(a), 0.0)


def _truncated_normal(lo: np.ndarray, hi: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Standard normal values truncated to [lo, hi] by the inverse CDF at ``u`` in [0, 1),
    sampled from the nearer tail (so far tails keep their precision)."""
    upper = lo > 0.0
    a = np.where(upper, -hi, lo)
    b = np.where(upper, -lo, hi)
    pa, pb = special.ndtr(a), special.ndtr(b)
    x = np.clip(special.ndtri(pa + u * (pb - pa)), a, b)
    return np.where(upper, -x, x)


def _plume_in_view(
    world: WorldState,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Airborne puffs at ``world.t_s`` with dust in the view box: centres (k, 3), sigmas
    (k,), grounds (k,), standardised bounds lo, hi (k, 3) (z: the unfolded interval
    [2·ground − top, top]), expected particles in the box (k,), and the view box."""
    assert world.plume is not None  # callers check
    box = _view_box(world)
    centres, sigmas, counts, ground = world.plume.airborne_puffs(world.t_s)
    top = box[1, 2]
    lo = np.empty_like(centres)
    hi = np.empty_like(centres)
    lo[:, :2] = (box[0, :2] - centres[:, :2]) / sigmas[:, None]
    hi[:, :2] = (box[1, :2] - centres[:, :2]) / sigmas[:, None]
    lo[:, 2] = (2.0 * ground - top - centres[:, 2]) / sigmas
    hi[:, 2] = (top - centres[:, 2]) / sigmas
    above = ground < top
    lo[:, 2] = np.where(above, lo[:, 2], hi[:, 2])
    expected = counts * np.prod(_share(lo, hi), axis=1)
    keep = expected > 0.0
    return centres[keep], sigmas[keep], ground[keep], lo[keep], hi[keep], expected[keep], box


def plume_expected_count(world: WorldState) -> float:
    """Particles of the plume's density field inside its view box at ``world.t_s`` (0
    without a plume)."""
    if world.plume is None:
        return 0.0
    return float(_plume_in_view(world)[5].sum())


def plume_particle_size_m(world: WorldState) -> float:
    """Size (vertex-to-vertex) of the plume's particles at ``world.t_s``, m: the dust's
    ``particle_size_m``, grown by √(in box / capacity) when the box holds more than the
    capacity (module docstring), to at most :data:`PLUME_MAX_PARTICLE_SIZE_M`."""
    base = float(world.dust.particle_size_m)
    if world.plume is None:
        return base
    ratio = plume_expected_count(world) / PLUME_MAX_PARTICLES
    return max(base, min(PLUME_MAX_PARTICLE_SIZE_M, base * math.sqrt(max(1.0, ratio))))


def plume_centres(world: WorldState, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) float64 world centres of the plume's particles at ``world.t_s``, m (module
    docstring): n = min(capacity, round(particles in the box)), (0, 3) without a plume.
    ``rng``: :func:`plume_generator`'s."""
    if world.plume is None:
        return np.zeros((0, 3))
    centres, sigmas, ground, lo, hi, expected, box = _plume_in_view(world)
    total = float(expected.sum())
    n = min(PLUME_MAX_PARTICLES, math.floor(total + 0.5))
    if n == 0:
        return np.zeros((0, 3))
    per_puff = rng.multinomial(n, expected / total)
    idx = np.repeat(np.arange(len(expected)), per_puff)
    x = _truncated_normal(lo[idx], hi[idx], rng.random((n, 3)))
    p = centres[idx] + sigmas[idx, None] * x
    g = ground[idx]
    p[:, 2] = g + np.abs(p[:, 2] - g)
    p[:, :2] = np.clip(p[:, :2], box[0, :2], box[1, :2])
    p[:, 2] = np.minimum(p[:, 2], box[1, 2])
    return p


def plume_box(world: WorldState) -> np.ndarray | None:
    """(2, 3) float64 world box (min, max corners) holding every plume particle that can
    be drawn at ``world.t_s``, whole, m (None without a plume): the view box, its bottom
    at the lowest ground of a puff in view (the cart's ground when none is), widened by
    half of :data:`PLUME_MAX_PARTICLE_SIZE_M`."""
    if world.plume is None:
        return None
    box = _view_box(world)
    ground = _plume_in_view(world)[2]
    box[0, 2] = min([box[0, 2], *ground.tolist()])
    half = 0.5 * max(PLUME_MAX_PARTICLE_SIZE_M, float(world.dust.particle_size_m))
    return box + np.array([[-half], [half]])


def plume_octahedra(world: WorldState, capacity: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and normals ((6·capacity, 3) float64) of the plume's particles at
    ``world.t_s`` (:func:`plume_centres` from :func:`plume_generator`, of
    :func:`plume_particle_size_m`), the unused ones collapsed onto the boot."""
    centres = plume_centres(world, plume_generator(world))
    return octahedra(centres, plume_particle_size_m(world), capacity, world.boot_world_m)
