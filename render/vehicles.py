"""Vehicle meshes in their own frames: the grain cart, the combine, the tractor, the auger.

Every builder returns :class:`LocalPart` objects whose vertices are in the vehicle's frame
(docs/design.md, "Frames": x forward, y left, z up; the cart frame is centred on the inner
floor's footprint with z = 0 at the lowest floor point; the combine and tractor frames sit
at the GNSS antenna projected to the ground). :mod:`render.meshes` moves them into the world
with the vehicle's pose. Solids are closed, wound counter-clockwise seen from outside
(outward normals), and shaded with normals split at creases so flat faces stay flat.

Dimensions the specs do not carry (cab sizes, wheel sizes of the combine and tractor, the
rim lip) are chosen to look right from the IPM camera; each constant says so.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from render.geometry import Label
from scenes.running_gear import (
    MIN_WALL_M,
    RIM_LIP_OUT_M,
    cart_hitch_eye,
    cart_wheel_centres,
    combine_wheels,
    tractor_wheels,
)
from scenes.specs import CartSpec, CombineSpec, MeshFileSpec, TractorSpec

#: Radius of the boot's downward spout, m (chosen: wider than the tube so it hides its end).
SPOUT_RADIUS_M = 0.22
#: The spout spans this far below / above the boot point (the stream's origin), m (chosen:
#: the bottom just covers the tube's end cap of radius 0.18 m).
SPOUT_BELOW_BOOT_M = 0.22
SPOUT_ABOVE_BOOT_M = 0.30
#: Facets around a round part (chosen: ~11° per facet, smooth-shaded).
ROUND_SECTIONS = 32
#: Edges sharper than this get split normals (hard edges), deg (chosen).
CREASE_DEG = 40.0

#: The cart's rim lip is this tall, m (chosen; how far it sticks out is
#: ``scenes.running_gear.RIM_LIP_OUT_M``).
RIM_LIP_HEIGHT_M = 0.08
#: The cart body's flat underside lies this far below the lowest floor point, m (chosen).
CART_BODY_BELOW_FLOOR_M = 0.15
#: Target spacing of the floor grid between the floor's slope breaks, m (chosen).
FLOOR_GRID_M = 0.25
#: Tarp bows rise this far above the rim at mid-span; their square tube is this wide, m
#: (chosen).
TARP_BOW_RISE_M = 0.45
TARP_BOW_TUBE_M = 0.05


@dataclass(frozen=True, eq=False)
class LocalPart:
    """One mesh in a vehicle's own frame (or the world frame for the auger).

    ``vertices``: (n, 3) float64 m; ``faces``: (m, 3) int64, counter-clockwise seen from
    outside; ``normals``: (n, 3) float64 unit vertex normals; ``closed``: True when the
    mesh is a closed solid (every edge shared by exactly two faces once coincident
    vertices are merged).
    """

    name: str
    label: Label
    material: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    closed: bool = True


# -- primitives ----------------------------------------------------------------------------


def shade(
    vertices: np.ndarray, faces: np.ndarray, crease_deg: float = CREASE_DEG
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Crease-aware vertex normals.

    vertices (n, 3) float m, faces (m, 3) int. Each face corner takes the area-weighted
    mean normal of the faces around its vertex that lie within ``crease_deg`` of its own
    face; corners of a vertex with the same set of such faces share one output vertex, so
    the split depends on the mesh's topology and crease angles only, never on rounding.
    Returns (vertices (k, 3) float64, faces (m, 3) int64, normals (k, 3) float64 unit).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    m = len(f)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    length = np.linalg.norm(cross, axis=1)
    unit = cross / np.where(length > 0.0, length, 1.0)[:, None]
    corner_v = f.ravel()
    corner_f = np.repeat(np.arange(m), 3)
    order = np.argsort(corner_v, kind="stable")
    sorted_v = corner_v[order]
    starts = np.flatnonzero(np.r_[True, sorted_v[1:] != sorted_v[:-1]])
    ends = np.r_[starts[1:], len(sorted_v)]
    cos_limit = math.cos(math.radians(crease_deg))
    corner_out = np.empty(3 * m, dtype=np.int64)
    out_v: list[np.ndarray] = []
    out_n: list[np.ndarray] = []
    count = 0
    for s, e in zip(starts, ends, strict=True):
        idx = order[s:e]
        fs = corner_f[idx]
        similar = (unit[fs] @ unit[fs].T) >= cos_limit
        if similar.all():  # a smooth vertex: one normal
            patterns, which = similar[:1], np.zeros(len(idx), dtype=np.int64)
        else:
            first: dict[bytes, int] = {}
            which = np.array([first.setdefault(r.tobytes(), k) for k, r in enumerate(similar)])
            keep, which = np.unique(which, return_inverse=True)
            patterns = similar[keep]
        sums = patterns.astype(np.float64) @ cross[fs]
        norm = np.linalg.norm(sums, axis=1)
        fallback = unit[fs[np.argmax(patterns, axis=1)]]
        normals = np.where(
            norm[:, None] > 0.0, sums / np.where(norm > 0, norm, 1)[:, None], fallback
        )
        normals[np.linalg.norm(normals, axis=1) == 0.0] = (0.0, 0.0, 1.0)
        corner_out[idx] = count + which.ravel()
        out_v.append(np.repeat(v[sorted_v[s]][None], len(patterns), axis=0))
        out_n.append(normals)
        count += len(patterns)
    return np.concatenate(out_v), corner_out.reshape(m, 3), np.concatenate(out_n)


def _solid(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return shade(mesh.vertices, mesh.faces)


def box(lo: ArrayLike, hi: ArrayLike) -> trimesh.Trimesh:
    """Axis-aligned closed box between corners ``lo`` and ``hi`` (3,) m."""
    return trimesh.creation.box(bounds=np.array([lo, hi], dtype=np.float64))


def beam(p0: ArrayLike, p1: ArrayLike, width_m: float, height_m: float) -> trimesh.Trimesh:
    """Closed box of cross-section ``width_m`` × ``height_m`` from point ``p0`` to ``p1``
    (3,) m; its width lies horizontal (perpendicular to the beam and to +z)."""
    a = np.asarray(p0, dtype=np.float64)
    b = np.asarray(p1, dtype=np.float64)
    axis = b - a
    length = float(np.linalg.norm(axis))
    x = axis / length
    y = np.cross((0.0, 0.0, 1.0), x)
    if np.linalg.norm(y) < 1e-9:
        y = np.array([0.0, 1.0, 0.0])
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, np.cross(x, y)], axis=1)
    T[:3, 3] = 0.5 * (a + b)
    return trimesh.creation.box(extents=(length, width_m, height_m), transform=T)


def rod(p0: ArrayLike, p1: ArrayLike, radius_m: float) -> trimesh.Trimesh:
    """Closed cylinder of ``radius_m`` from point ``p0`` to ``p1`` (3,) m."""
    return trimesh.creation.cylinder(
        radius=radius_m, sections=ROUND_SECTIONS, segment=np.array([p0, p1], dtype=np.float64)
    )


def wheel(centre: ArrayLike, diameter_m: float, width_m: float) -> trimesh.Trimesh:
    """A tyre: closed cylinder with its axle along y, centred at ``centre`` (3,) m."""
    c = np.asarray(centre, dtype=np.float64)
    half = np.array([0.0, 0.5 * width_m, 0.0])
    return rod(c - half, c + half, 0.5 * diameter_m)


def _part(name: str, label: Label, material: str, meshes: Sequence[trimesh.Trimesh]) -> LocalPart:
    """Shade each closed mesh on its own and concatenate them into one part."""
    vs, fs, ns, offset = [], [], [], 0
    for mesh in meshes:
        v, f, n = _solid(mesh)
        vs.append(v)
        fs.append(f + offset)
        ns.append(n)
        offset += len(v)
    return LocalPart(
        name, label, material, np.concatenate(vs), np.concatenate(fs), np.concatenate(ns)
    )


def rpy_matrix(rpy_deg: Sequence[float]) -> np.ndarray:
    """(3, 3) rotation: roll about x, then pitch about y, then yaw about z (deg)."""
    r, p, y = (math.radians(a) for a in rpy_deg)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ Ry @ Rx


# -- the grain cart ---------------------------------------------------------------------


def _floor_axis(half: float, breaks: Sequence[float]) -> np.ndarray:
    """Grid coordinates over [-half, half] (m): the slope breaks plus a regular fill."""
    n = max(2, math.ceil(2.0 * half / FLOOR_GRID_M) + 1)
    pts = np.concatenate([np.linspace(-half, half, n), [b for b in breaks if -half < b < half]])
    return np.unique(np.round(pts, 9))


def cart_body(cart: CartSpec) -> LocalPart:
    """The cart body as one closed solid, cart frame: the inner floor (vertices exactly on
    ``cart.floor_z``), inner walls up to the rim, a rim lip, outer walls and a flat
    underside. Built as a floor grid plus loops of equal vertex count lofted around it."""
    half_l, half_w = 0.5 * cart.length_m, 0.5 * cart.width_m
    wall = max(cart.wall_thickness_m, MIN_WALL_M)
    depth = cart.depth_m
    xs = _floor_axis(half_l, (-0.5 * cart.floor.trough_length_m, 0.5 * cart.floor.trough_length_m))
    ys = _floor_axis(half_w, (-0.5 * cart.floor.trough_width_m, 0.5 * cart.floor.trough_width_m))
    nx, ny = len(xs), len(ys)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    floor_v = np.stack([X.ravel(), Y.ravel(), cart.floor_z(X, Y).ravel()], axis=1)
    faces = [grid_faces(nx, ny)]
    # Boundary loop of the floor grid, counter-clockwise seen from above.
    idx = np.arange(nx * ny).reshape(nx, ny)
    loop = np.concatenate([idx[:-1, 0], idx[-1, :-1], idx[:0:-1, -1], idx[0, :0:-1]])
    base = floor_v[loop]
    on_x = np.isclose(np.abs(base[:, 0]), half_l)
    on_y = np.isclose(np.abs(base[:, 1]), half_w)
    out_dir = np.stack(
        [np.where(on_x, np.sign(base[:, 0]), 0.0), np.where(on_y, np.sign(base[:, 1]), 0.0)], axis=1
    )

    def ring(offset: float, z: float) -> np.ndarray:
        return np.column_stack([base[:, :2] + offset * out_dir, np.full(len(base), z)])

    lip = wall + RIM_LIP_OUT_M
    rim_low = depth - RIM_LIP_HEIGHT_M
    bottom = -CART_BODY_BELOW_FLOOR_M
    rings = [ring(0.0, depth), ring(lip, depth), ring(lip, rim_low), ring(wall, rim_low)]
    rings.append(ring(wall, bottom))
    vertices = [floor_v]
    loops = [loop]
    start = len(floor_v)
    for r in rings:
        vertices.append(r)
        loops.append(start + np.arange(len(r)))
        start += len(r)
    for a, b in itertools.pairwise(loops):
        a0, a1 = a, np.roll(a, -1)
        b0, b1 = b, np.roll(b, -1)
        faces.append(np.stack([a0, b0, b1], axis=1))
        faces.append(np.stack([a0, b1, a1], axis=1))
    centre = start
    vertices.append(np.array([[0.0, 0.0, bottom]]))
    last = loops[-1]
    faces.append(np.stack([np.full(len(last), centre), np.roll(last, -1), last], axis=1))
    v, f, n = shade(np.concatenate(vertices), np.concatenate(faces))
    return LocalPart("cart", Label.CART, "cart_paint", v, f, n)


def grid_faces(nx: int, ny: int) -> np.ndarray:
    """(2·(nx−1)·(ny−1), 3) int64 triangles of an nx × ny vertex grid (vertex (i, j) at
    index i·ny + j, i along x, j along y): per quad (i, j), (i+1, j), (i+1, j+1) and
    (i, j), (i+1, j+1), (i, j+1) — counter-clockwise seen from +z, split along the
    (i, j)–(i+1, j+1) diagonal as Eq. 3.18's edges."""
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    v00 = (i * ny + j).ravel()
    v10 = v00 + ny
    v11 = v10 + 1
    v01 = v00 + 1
    tri = np.stack([np.stack([v00, v10, v11], 1), np.stack([v00, v11, v01], 1)], axis=1)
    return tri.reshape(-1, 3).astype(np.int64)


def cart_parts(cart: CartSpec) -> list[LocalPart]:
    """All built-in cart parts, cart frame: ``cart`` (body), ``cart.wheels``, ``cart.frame``
    (axle and hitch tongue) and, with ``tarp_bows`` > 0, ``cart.tarp_bows``."""
    parts = [cart_body(cart)]
    centres = cart_wheel_centres(cart)
    parts.append(
        _part(
            "cart.wheels",
            Label.CART,
            "tyre",
            [wheel(c, cart.wheel_diameter_m, cart.wheel_width_m) for c in centres],
        )
    )
    wall = max(cart.wall_thickness_m, MIN_WALL_M)
    # Stub axles from each wheel to the body's outer wall (a through-axle would show
    # inside the cart where the wheel centre is above the floor).
    side = 0.5 * cart.width_m + wall
    frame = [
        rod(centres[0], np.array([0.0, -side, centres[0][2]]), 0.08),
        rod(np.array([0.0, side, centres[1][2]]), centres[1], 0.08),
    ]
    if cart.hitch_length_m > 0.0:
        front = 0.5 * cart.length_m + wall
        p0 = np.array([front - 0.3, 0.0, -CART_BODY_BELOW_FLOOR_M + 0.1])
        p1 = cart_hitch_eye(cart)
        frame.append(beam(p0, p1, 0.2, 0.2))
    parts.append(_part("cart.frame", Label.CART, "metal", frame))
    if cart.tarp_bows > 0:
        half_span = 0.5 * cart.width_m + wall
        phi = np.linspace(0.0, math.pi, 13)
        bows = []
        for k in range(cart.tarp_bows):
            x = cart.length_m * ((k + 0.5) / cart.tarp_bows - 0.5)
            pts = np.stack(
                [
                    np.full_like(phi, x),
                    half_span * np.cos(phi),
                    cart.depth_m + TARP_BOW_RISE_M * np.sin(phi),
                ],
                axis=1,
            )
            bows += [
                beam(a, b, TARP_BOW_TUBE_M, TARP_BOW_TUBE_M) for a, b in itertools.pairwise(pts)
            ]
        parts.append(_part("cart.tarp_bows", Label.CART, "metal", bows))
    return parts


# -- the combine ----------------------------------------------------------------------------

#: Combine layout as fractions of length L, width W and height H (chosen from S-series
#: photographs): the machine spans x from −0.75 L to +0.25 L around the antenna; the
#: feeder house sticks out 1.2 m and the header is 2.0 m deep.
COMBINE_FEEDER_M = 1.2
COMBINE_HEADER_DEPTH_M = 2.0
COMBINE_HEADER_Z_M = (0.1, 1.2)


def combine_parts(combine: CombineSpec) -> list[LocalPart]:
    """Built-in combine parts, combine frame: ``combine`` (separator body, grain tank,
    engine hood, cab base, feeder house), ``combine.cab`` (glass), ``combine.header``
    (``header_width_m`` wide, in front) and ``combine.wheels``."""
    L, W, H = combine.length_m, combine.width_m, combine.height_m
    rear, front = -0.75 * L, 0.25 * L
    body = [
        box((rear, -0.32 * W, 0.75), (0.05 * L, 0.32 * W, 0.68 * H)),
        box((-0.45 * L, -0.5 * W, 0.68 * H), (0.05 * L, 0.5 * W, 0.9 * H)),
        box((rear, -0.35 * W, 0.68 * H), (-0.45 * L, 0.35 * W, 0.78 * H)),
        box((0.05 * L, -0.3 * W, 0.75), (front, 0.3 * W, 0.55 * H)),
        box((front - 0.3, -0.6, 0.5), (front + COMBINE_FEEDER_M, 0.6, 1.5)),
    ]
    cab = [box((0.05 * L, -0.3 * W, 0.55 * H), (front, 0.3 * W, H))]
    x0 = front + COMBINE_FEEDER_M
    hw = 0.5 * combine.header_width_m
    z0, z1 = COMBINE_HEADER_Z_M
    header = [box((x0, -hw, z0), (x0 + COMBINE_HEADER_DEPTH_M, hw, z1))]
    wheels = [wheel(c, d, w) for c, d, w in combine_wheels(combine)]
    return [
        _part("combine", Label.COMBINE, "combine_paint", body),
        _part("combine.cab", Label.COMBINE, "glass", cab),
        _part("combine.header", Label.COMBINE, "combine_paint", header),
        _part("combine.wheels", Label.COMBINE, "tyre", wheels),
    ]


def auger_part(
    pivot_world_m: np.ndarray, boot_world_m: np.ndarray, tube_radius_m: float
) -> LocalPart:
    """The unloading auger in the world frame: a tube of ``tube_radius_m`` whose
    axis runs from the pivot to the boot point (3,) m, and the boot, a vertical spout
    around the boot point from :data:`SPOUT_BELOW_BOOT_M` below to
    :data:`SPOUT_ABOVE_BOOT_M` above it."""
    return _part(
        "auger",
        Label.AUGER,
        "auger_paint",
        auger_meshes(pivot_world_m, boot_world_m, tube_radius_m),
    )


def auger_meshes(
    pivot_m: np.ndarray, boot_m: np.ndarray, tube_radius_m: float
) -> list[trimesh.Trimesh]:
    """The two closed meshes :func:`auger_part` shades, unshaded: the tube from ``pivot_m``
    to ``boot_m`` and the spout around ``boot_m`` (3,) m, in the frame the points are in."""
    pivot = np.asarray(pivot_m, dtype=np.float64)
    boot = np.asarray(boot_m, dtype=np.float64)
    up = np.array([0.0, 0.0, 1.0])
    spout = rod(boot - SPOUT_BELOW_BOOT_M * up, boot + SPOUT_ABOVE_BOOT_M * up, SPOUT_RADIUS_M)
    return [rod(pivot, boot, tube_radius_m), spout]


# -- the tractor ----------------------------------------------------------------------------


def tractor_parts(tractor: TractorSpec) -> list[LocalPart]:
    """Built-in tractor parts, tractor frame (antenna above the rear axle):
    ``tractor`` (chassis, hood, fenders, drawbar), ``tractor.cab`` (glass) and
    ``tractor.wheels``. Proportions chosen after an 8R row-crop tractor."""
    L, W, H = tractor.length_m, tractor.width_m, tractor.height_m
    nose = 0.78 * L
    body = [
        box((-1.0, -0.18 * W, 0.55), (0.75 * L, 0.18 * W, 1.25)),
        box((0.45, -0.2 * W, 1.0), (nose, 0.2 * W, 0.58 * H)),
        box((-1.0, -0.45 * W, 1.1), (1.0, 0.45 * W, 1.35)),
        box((-1.3, -0.1, 0.45), (-0.6, 0.1, 0.65)),
    ]
    cab = [box((-0.85, -0.33 * W, 1.35), (0.85, 0.33 * W, H))]
    wheels = [wheel(c, d, w) for c, d, w in tractor_wheels(tractor)]
    return [
        _part("tractor", Label.TRACTOR, "tractor_paint", body),
        _part("tractor.cab", Label.TRACTOR, "glass", cab),
        _part("tractor.wheels", Label.TRACTOR, "tyre", wheels),
    ]


# -- user meshes ----------------------------------------------------------------------------


def mesh_file_path(spec: MeshFileSpec, base_dir: Path | None) -> Path:
    """Where the mesh file of ``spec`` is: ``spec.path``, resolved against ``base_dir``
    when relative (left relative to the current directory when ``base_dir`` is None)."""
    path = Path(spec.path)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    return path


def user_mesh_part(
    vehicle: str,
    spec: MeshFileSpec,
    base_dir: Path | None,
    label: Label,
    material: str,
) -> LocalPart:
    """The user's mesh file for ``vehicle`` (``"cart"``, ``"combine"``, ``"tractor"``) in
    the vehicle's frame: file coordinates (used as stored; glTF files are y-up) are scaled
    by ``spec.scale``, rotated by ``spec.rpy_deg`` (roll about x, then pitch about y, then
    yaw about z) and moved by ``spec.xyz_m``. A relative path resolves against
    ``base_dir`` (the current directory when None). Several geometries (e.g. a GLB scene)
    are concatenated with their scene transforms. Vertex normals are trimesh's smooth
    normals; the closedness of the user's mesh is not assumed.

    Raises ValueError naming the vehicle and the path when the file is missing, unreadable
    or has no triangles.
    """
    path = mesh_file_path(spec, base_dir)
    where = f"{vehicle}.mesh.path = {spec.path!r} (resolved to {str(path)!r})"
    if not path.is_file():
        raise ValueError(f"{where}: no such mesh file for the {vehicle}")
    try:
        mesh = trimesh.load_mesh(path)
    except Exception as exc:  # trimesh raises many types for malformed files
        raise ValueError(f"{where}: cannot read the {vehicle}'s mesh ({exc})") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{where}: the {vehicle}'s mesh file holds no triangles")
    R = rpy_matrix(spec.rpy_deg)
    vertices = (spec.scale * np.asarray(mesh.vertices, dtype=np.float64)) @ R.T
    vertices = vertices + np.asarray(spec.xyz_m, dtype=np.float64)
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64) @ R.T
    return LocalPart(
        vehicle,
        label,
        material,
        vertices,
        np.asarray(mesh.faces, dtype=np.int64),
        normals,
        closed=bool(mesh.is_watertight),
    )
