"""The LiDAR benchmark pipeline (seed section 3.1.4) against analytic answers and against
the true heightmap on the renderer.

Synthetic clouds are built in the cart (or ground) frame and moved into a tilted sensor
frame, so every step — transform, crop, binning, the cluster rule inside and the boundary
rule on the ring of cells over the walls, filling — is exercised. The renderer cases scan
the default scenario's cart-mounted OS0-64 ("benchmark" LiDAR) with 3 cm range noise and
tarp bows in the scene.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ipm_eval.perception.lidar_benchmark import (
    benchmark_heightmap,
    calibrate_ground,
    extract_heightmap,
    interior_grid,
    rotation_onto_z,
)
from scenes.specs import CartSpec

#: Target of the issue: MAE of the benchmark heightmap against the true one, m.
MAE_TARGET_M = 0.03
#: Range noise of the renderer cases, m (the issue).
RANGE_NOISE_M = 0.03


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def _apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


# -- ground calibration (Eq. 3.10) ----------------------------------------------------------


def _ground_scan(
    rng: np.random.Generator, n_true: np.ndarray, height_m: float, noise_m: float
) -> np.ndarray:
    """(n, 3) points in the sensor frame: flat ground ``height_m`` below the sensor along the
    unit normal ``n_true`` (sensor frame, pointing up), with Gaussian noise along it, and
    15 % clutter above the ground (posts, a vehicle)."""
    # An orthonormal basis (u, v) of the plane.
    u = np.cross(n_true, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n_true, u)
    m = 20000
    radius = np.sqrt(rng.random(m)) * 12.0
    phi = rng.random(m) * 2 * math.pi
    foot = -height_m * n_true
    ground = (
        foot
        + (radius * np.cos(phi))[:, None] * u
        + (radius * np.sin(phi))[:, None] * v
        + (noise_m * rng.standard_normal(m))[:, None] * n_true
    )
    k = 3000
    clutter = foot + rng.uniform(-6, 6, (k, 1)) * u + rng.uniform(-6, 6, (k, 1)) * v
    clutter = clutter + rng.uniform(0.3, 3.0, (k, 1)) * n_true
    return np.concatenate([ground, clutter])


@pytest.mark.parametrize(
    ("tilt_deg", "azimuth_deg"), [(0.0, 0.0), (12.0, 30.0), (65.0, -120.0), (120.0, 45.0)]
)
def test_calibration_recovers_the_tilt_and_height_of_a_noisy_plane(
    tilt_deg: float, azimuth_deg: float
) -> None:
    """A plane 2.9 m below the sensor, its normal tilted ``tilt_deg`` from the sensor's z
    (beyond 90°: the sensor looks up-side down), 1 cm noise, 15 % clutter."""
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    n_true = np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)])
    height = 2.9
    pts = _ground_scan(np.random.default_rng(7), n_true, height, 0.01)
    cal = calibrate_ground(pts)
    # Minimal rotation taking n_true onto +z: about n × z by the angle between them.
    axis = np.cross(n_true, [0.0, 0.0, 1.0])
    if np.linalg.norm(axis) < 1e-12:
        R_true = np.eye(3)
    else:
        R_true = Rotation.from_rotvec(axis / np.linalg.norm(axis) * t).as_matrix()
    assert _angle_deg(cal.R_ground_sensor, R_true) < 0.1
    assert abs(cal.height_m - height) < 0.005
    assert np.max(np.abs(cal.R_ground_sensor @ cal.normal_sensor - [0.0, 0.0, 1.0])) < 1e-9
    assert np.allclose(cal.R_ground_sensor.T @ cal.R_ground_sensor, np.eye(3), atol=1e-12)
    assert np.linalg.det(cal.R_ground_sensor) == pytest.approx(1.0, abs=1e-12)
    # The pose puts the ground at z = 0 and the sensor at its height.
    ground = pts[cal.inliers]
    assert abs(np.mean(_apply(cal.T_ground_sensor, ground)[:, 2])) < 0.005
    assert cal.T_ground_sensor[2, 3] == pytest.approx(cal.height_m)
    assert cal.inliers[:20000].mean() > 0.99
    assert cal.inliers[20000:].mean() < 0.05


def test_calibration_is_deterministic() -> None:
    pts = _ground_scan(np.random.default_rng(3), np.array([0.0, 0.0, 1.0]), 2.0, 0.02)
    a, b = calibrate_ground(pts, seed=5), calibrate_ground(pts, seed=5)
    assert np.array_equal(a.T_ground_sensor, b.T_ground_sensor), "run 2 differs from run 1"
    assert np.array_equal(a.inliers, b.inliers)


def test_rotation_onto_z_at_the_extremes() -> None:
    assert np.array_equal(rotation_onto_z(np.array([0.0, 0.0, 2.0])), np.eye(3))
    R = rotation_onto_z(np.array([0.0, 0.0, -1.0]))
    assert np.allclose(R @ [0.0, 0.0, -1.0], [0.0, 0.0, 1.0], atol=1e-15)
    n = np.array([1e-9, -1.0, -1e-7])
    assert np.allclose(rotation_onto_z(n) @ (n / np.linalg.norm(n)), [0, 0, 1], atol=1e-12)
    with pytest.raises(ValueError, match="normal"):
        rotation_onto_z(np.zeros(3))


def test_calibration_names_what_is_wrong() -> None:
    with pytest.raises(ValueError, match=r"points_sensor.*at least 3"):
        calibrate_ground(np.array([[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [np.nan, 0, 0]]))
    with pytest.raises(ValueError, match=r"points_sensor must be an \(n, 3\)"):
        calibrate_ground(np.zeros((10, 2)))
    cube = np.random.default_rng(0).uniform(-5, 5, (3000, 3))
    with pytest.raises(ValueError, match="no ground plane found"):
        calibrate_ground(cube, distance_threshold_m=0.01)


# -- heightmap extraction on synthetic clouds -----------------------------------------------

#: A small box cart: 4 m × 2 m, 1.5 m deep.
BOX = CartSpec(name="box", length_m=4.0, width_m=2.0, depth_m=1.5)
#: The sensor above the near (−y) wall, looking across and down; sensor → cart.
T_CART_SENSOR = _pose(
    Rotation.from_euler("zyx", [90.0, 60.0, 3.0], degrees=True).as_matrix(),
    np.array([0.0, -1.0, 2.6]),
)
CELL_M = 0.2
SURFACE_M = 0.6
SIGMA_M = 0.02
PER_CELL = 30
#: Noisy points on each boundary (ring) cell's share of the wall tops.
RIM_PER_CELL = 40


def _to_sensor(points_cart: np.ndarray) -> np.ndarray:
    return _apply(np.linalg.inv(T_CART_SENSOR), points_cart)


def _walled_cart_cloud(
    rng: np.random.Generator, cell_m: float = CELL_M
) -> tuple[np.ndarray, np.ndarray]:
    """Cart-frame points of BOX with walls ``BOX.wall_thickness_m`` thick:

    - a flat surface at SURFACE_M (noise SIGMA_M, PER_CELL per interior cell);
    - tarp-like points 0.3 m above the rim over a third of the interior cells not next
      to a wall;
    - the wall tops at the rim (noise SIGMA_M), RIM_PER_CELL on the part of each ring cell
      over them (all of a ring cell when ``cell_m`` < the wall thickness);
    - the far (+y) wall's inner face from the surface to the rim (1 µm outside the
      interior, so that rounding in the sensor round trip keeps it there) and its outer
      face from 0 to 0.1 m below the rim;
    - clutter outside the crop (ground below it, points beyond the front ring).

    Returns (points, tarp cells mask on the interior grid)."""
    grid = interior_grid(BOX, cell_m)
    nx, ny = grid.shape
    (cx, cy), (x0, y0) = grid.cell_xy_m, grid.origin_xy_m
    half_l, half_w, wall = 0.5 * BOX.length_m, 0.5 * BOX.width_m, BOX.wall_thickness_m
    parts = []
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    for dx, dy in rng.uniform(-0.49, 0.49, (PER_CELL, 2)):
        z = SURFACE_M + SIGMA_M * rng.standard_normal(i.size)
        parts.append(np.column_stack([x0 + (i.ravel() + dx) * cx, y0 + (j.ravel() + dy) * cy, z]))
    tarp = np.zeros((nx, ny), dtype=bool)
    tarp[1:-1, 1:-1] = rng.random((nx - 2, ny - 2)) < 1 / 3
    ti, tj = np.nonzero(tarp)
    for _ in range(10):
        d = rng.uniform(-0.49, 0.49, (len(ti), 2))
        z = BOX.rim_z_m + 0.3 + 0.01 * rng.standard_normal(len(ti))
        parts.append(np.column_stack([x0 + (ti + d[:, 0]) * cx, y0 + (tj + d[:, 1]) * cy, z]))
    # Wall tops: each ring cell's rectangle clipped to the walls' outer outline.
    for ei in range(nx + 2):
        for ej in range(ny + 2):
            if 0 < ei < nx + 1 and 0 < ej < ny + 1:
                continue
            xa, ya = -half_l + (ei - 1) * cx, -half_w + (ej - 1) * cy
            lo = np.maximum([xa, ya], [-half_l - wall, -half_w - wall])
            hi = np.minimum([xa + cx, ya + cy], [half_l + wall, half_w + wall])
            xy = rng.uniform(lo, hi, (RIM_PER_CELL, 2))
            z = BOX.rim_z_m + SIGMA_M * rng.standard_normal(RIM_PER_CELL)
            parts.append(np.column_stack([xy, z]))
    wall_z = np.linspace(SURFACE_M, BOX.rim_z_m, 21)
    outer_z = np.linspace(0.0, BOX.rim_z_m - 0.1, 15)
    for ii in range(nx):
        for xf in (-0.25, 0.25):
            x = x0 + (ii + xf) * cx
            for y, zs in ((half_w + 1e-6, wall_z), (half_w + wall + 1e-6, outer_z)):
                parts.append(np.column_stack([np.full_like(zs, x), np.full_like(zs, y), zs]))
    parts.append(rng.uniform([-8, -6, -1], [8, 6, 0], (2000, 3)) + np.array([0, 0, -0.3]))  # ground
    beyond = half_l + max(cx, wall) + 0.05
    parts.append(rng.uniform([beyond, -1, 0], [beyond + 1, 1, 2], (500, 3)))  # past the ring
    return np.concatenate(parts), tarp


@pytest.mark.parametrize("cell_m", [CELL_M, 0.04])
def test_ring_reads_the_wall_tops_and_the_interior_the_surface(cell_m: float) -> None:
    """The seed's boundary grids are the ring of cells over the walls: they read the wall
    top (the rim) within the noise, whether a cell is wider than the 5 cm wall (0.2 m:
    the ring also holds the far wall's faces, below the rim) or narrower (4 cm: the ring
    lies on the wall top). Every interior cell — those next to the far wall too — reads
    the surface, tarps dropped out."""
    points, tarp = _walled_cart_cloud(np.random.default_rng(11), cell_m)
    out = extract_heightmap(_to_sensor(points), T_CART_SENSOR, BOX, cell_m)
    hm, edged = out.heightmap, out.edged
    nx, ny = round(BOX.length_m / cell_m), round(BOX.width_m / cell_m)
    assert hm.shape == (nx, ny)
    assert edged.shape == out.boundary.shape == (nx + 2, ny + 2)
    assert np.allclose(
        edged.extent_m(),
        (-2.0 - cell_m, 2.0 + cell_m, -1.0 - cell_m, 1.0 + cell_m),
        atol=1e-12,
    )
    assert not out.boundary[1:-1, 1:-1].any()
    assert out.boundary.sum() == 2 * (nx + ny) + 4
    assert out.coverage == 1.0
    assert out.measured.all()
    assert hm.valid.all()
    assert edged.valid.all()
    assert np.array_equal(edged.z[1:-1, 1:-1], hm.z)
    # Interior cells: the mean of PER_CELL noisy surface points, tarps dropped out.
    z = hm.z.astype(np.float64)
    bound = 5.0 * SIGMA_M / math.sqrt(PER_CELL)
    assert np.max(np.abs(z - SURFACE_M)) < bound
    assert np.max(np.abs(z[:, -1] - SURFACE_M)) < bound  # next to the far wall
    assert tarp.sum() > 20
    # Ring cells: the mean of their highest 5 %, all on the noisy rim top (RIM_PER_CELL
    # of them against 42 inner-face points at most the rim and 30 outer-face points), so
    # a few σ above it: about 2 σ (the mean of the top 2 to 6 of 40 normal draws), < 4 σ
    # in every one of the ~300 ring cells of the 4 cm grid.
    ring = edged.z[out.boundary].astype(np.float64)
    assert np.all(ring > BOX.rim_z_m)
    assert np.all(ring < BOX.rim_z_m + 4.0 * SIGMA_M)
    # No edge rule: ring cells take their lowest cluster, and the interior is unchanged.
    flat = extract_heightmap(
        _to_sensor(points), T_CART_SENSOR, BOX, cell_m, boundary_top_share=None
    )
    assert np.array_equal(flat.heightmap.z, hm.z)
    assert np.array_equal(flat.measured, out.measured)
    # The far wall's faces below the rim form one cluster with its top when the ring
    # holds them (0.2 m cells), pulling the lowest-cluster mean far below the rim.
    far = flat.edged.z[1:-1, -1].astype(np.float64)
    if cell_m > BOX.wall_thickness_m:
        assert np.all(far < BOX.rim_z_m - 0.2)
    else:
        assert np.all(far < BOX.rim_z_m)  # inner face only, above the surface
        assert np.all(far > SURFACE_M)


def test_holes_next_to_a_wall_are_filled_from_the_interior_only() -> None:
    """Interior cells next to the far wall and in a corner lose their points: they are
    filled from the measured interior cells (the surface), not from the ring's rim 0.9 m
    above it, and the ring over them still reads the rim."""
    points, _ = _walled_cart_cloud(np.random.default_rng(5))
    grid = interior_grid(BOX, CELL_M)
    x, y = grid.cell_centres()
    holes = np.zeros(grid.shape, dtype=bool)
    holes[4:9, -1] = True
    holes[12:16, -2:] = True
    holes[:2, :2] = True
    drop = np.zeros(len(points), dtype=bool)
    for i, j in zip(*np.nonzero(holes), strict=True):
        drop |= (np.abs(points[:, 0] - x[i]) < 0.5 * CELL_M) & (
            np.abs(points[:, 1] - y[j]) < 0.5 * CELL_M
        )
    out = extract_heightmap(_to_sensor(points[~drop]), T_CART_SENSOR, BOX, CELL_M)
    assert np.array_equal(out.measured, ~holes)
    assert out.coverage == pytest.approx(1.0 - holes.mean())
    assert out.heightmap.valid.all()
    bound = 5.0 * SIGMA_M / math.sqrt(PER_CELL)
    assert np.max(np.abs(out.heightmap.z[holes] - SURFACE_M)) < bound
    assert np.all(np.abs(out.edged.z[5:10, -1] - BOX.rim_z_m) < 4.0 * SIGMA_M)


def test_a_cell_that_saw_only_a_bow_is_refilled() -> None:
    """Points only at rim + 0.3 m in a cell (the grain under the bow hidden): its lowest
    cluster is the bow; the neighbourhood check drops it and the fill restores the level."""
    points, _ = _walled_cart_cloud(np.random.default_rng(2))
    grid = interior_grid(BOX, CELL_M)
    x, y = grid.cell_centres()
    hidden = [(5, 4), (5, 5), (6, 4), (6, 5), (12, 2)]
    drop = np.zeros(len(points), dtype=bool)
    for i, j in hidden:
        drop |= (
            (np.abs(points[:, 0] - x[i]) <= 0.5 * CELL_M)
            & (np.abs(points[:, 1] - y[j]) <= 0.5 * CELL_M)
            & (points[:, 2] < BOX.rim_z_m)
        )
    bow = np.array(
        [[x[i] + d, y[j] - d, BOX.rim_z_m + 0.3] for i, j in hidden for d in (-0.05, 0.05)]
    )
    points = np.concatenate([points[~drop], bow])
    out = extract_heightmap(_to_sensor(points), T_CART_SENSOR, BOX, CELL_M)
    for i, j in hidden:
        assert not out.measured[i, j], (i, j)
        assert abs(out.heightmap.z[i, j] - SURFACE_M) < 0.02, (i, j)
    assert out.coverage == pytest.approx(1.0 - len(hidden) / out.measured.size)
    raw = extract_heightmap(
        _to_sensor(points), T_CART_SENSOR, BOX, CELL_M, neighbour_radius_cells=0
    )
    assert all(
        raw.heightmap.z[i, j] > BOX.rim_z_m for i, j in hidden
    )  # without the check the bow stays


def test_holes_in_a_linear_surface_are_filled_exactly() -> None:
    """z = 0.5 + 0.05 x + 0.1 y, noise-free, four points symmetric about each cell centre
    (so the cell mean is the centre value); holes inside the measured hull come back from
    the linear interpolation exactly, in float32. No point lies over the walls, so the
    ring is unmeasured: invalid, and left unfilled."""
    grid = interior_grid(BOX, CELL_M)
    x, y = grid.cell_centres()
    X, Y = np.meshgrid(x, y, indexing="ij")
    rng = np.random.default_rng(4)
    holes = np.zeros(grid.shape, dtype=bool)
    holes[2:-2, 2:-2] = rng.random((grid.shape[0] - 4, grid.shape[1] - 4)) < 0.3
    holes[8:12, 3:7] = True  # one large hole
    pts = []
    for sx, sy in [(1, 1), (1, -1), (-1, 1), (-1, -1)]:
        px = X[~holes] + sx * 0.3 * CELL_M
        py = Y[~holes] + sy * 0.3 * CELL_M
        pts.append(np.column_stack([px, py, 0.5 + 0.05 * px + 0.1 * py]))
    out = extract_heightmap(_to_sensor(np.concatenate(pts)), T_CART_SENSOR, BOX, CELL_M)
    assert np.array_equal(out.measured, ~holes)
    assert out.coverage == pytest.approx(1.0 - holes.mean())
    assert out.heightmap.valid.all()
    truth = 0.5 + 0.05 * X + 0.1 * Y
    assert np.max(np.abs(out.heightmap.z - truth)) < 2e-6
    assert not out.edged.valid[out.boundary].any()
    assert np.all(np.isnan(out.edged.z[out.boundary]))
    assert np.array_equal(out.edged.z[1:-1, 1:-1], out.heightmap.z)


def test_extremes_and_argument_errors() -> None:
    empty = extract_heightmap(np.zeros((0, 3)), T_CART_SENSOR, BOX, CELL_M)
    assert empty.coverage == 0.0
    assert not empty.heightmap.valid.any()
    assert not empty.edged.valid.any()
    one = _to_sensor(np.array([[0.1, 0.1, 0.7], [np.nan, 0.0, 0.0]]))
    single = extract_heightmap(one, T_CART_SENSOR, BOX, CELL_M)
    assert single.heightmap.valid.all()
    assert np.allclose(single.heightmap.z, 0.7)  # nearest everywhere
    # Crop: a point above rim + 1.5 m or beyond the ring (one cell past the front wall's
    # inner face) is dropped; one over the front wall lands in its ring cell only.
    far = np.array([[0.1, 0.1, BOX.rim_z_m + 1.6], [2.1, 0.1, 0.5], [2.3, 0.3, 0.5]])
    ringed = extract_heightmap(_to_sensor(far), T_CART_SENSOR, BOX, CELL_M)
    assert ringed.coverage == 0.0
    assert not ringed.heightmap.valid.any()
    assert np.array_equal(np.argwhere(ringed.edged.valid), [[21, 6]])
    assert ringed.edged.z[21, 6] == pytest.approx(0.5, abs=1e-6)
    with pytest.raises(ValueError, match="points_sensor"):
        extract_heightmap(np.zeros((4, 2)), T_CART_SENSOR, BOX)
    with pytest.raises(ValueError, match="T_cart_sensor"):
        extract_heightmap(np.zeros((4, 3)), np.eye(3), BOX)
    with pytest.raises(ValueError, match="cell_m"):
        extract_heightmap(np.zeros((4, 3)), T_CART_SENSOR, BOX, cell_m=0.0)
    with pytest.raises(ValueError, match="boundary_top_share"):
        extract_heightmap(np.zeros((4, 3)), T_CART_SENSOR, BOX, boundary_top_share=0.0)
    with pytest.raises(ValueError, match="cluster_gap_m"):
        extract_heightmap(np.zeros((4, 3)), T_CART_SENSOR, BOX, cluster_gap_m=-1.0)
    with pytest.raises(ValueError, match="neighbour_radius_cells"):
        extract_heightmap(np.zeros((4, 3)), T_CART_SENSOR, BOX, neighbour_radius_cells=-1)


# -- on the renderer: the default scenario's benchmark OS0-64 -------------------------------


def _world(tmp_path_factory: pytest.TempPathFactory, text: str, t_s: float):
    import scenes
    from render.meshes import build_scene

    path = Path(tmp_path_factory.mktemp("lidar_benchmark")) / "scenario.yaml"
    path.write_text(text)
    scenario = scenes.load_scenario(path)
    world = scenario.world_at(t_s)
    assert world.cart.tarp_bows == 4
    mount = dataclasses.replace(scenario.lidars[0], range_noise_m=RANGE_NOISE_M)
    assert mount.name == "benchmark"
    assert mount.preset == "ouster_os0_64"
    return world, mount, build_scene(world, None)


@pytest.fixture(scope="module")
def half_full(tmp_path_factory: pytest.TempPathFactory):
    """The Parker 1348 filled level to 0.9 m (about half), four tarp bows, auger off."""
    return _world(
        tmp_path_factory,
        "extends: default\nduration_s: 10.0\nunload: {start_s: 100.0}\n"
        "initial_fill: {kind: level, level_m: 0.9}\ncart: {tarp_bows: 4}\n",
        0.0,
    )


@pytest.fixture(scope="module")
def unloading(tmp_path_factory: pytest.TempPathFactory):
    """The default unload at 120 s: a pile under the front dwell, auger pouring, bows."""
    return _world(tmp_path_factory, "extends: default\ncart: {tarp_bows: 4}\n", 120.0)


def _errors(world, hm) -> np.ndarray:
    truth = world.grain.resample(hm.origin_xy_m, hm.cell_xy_m, hm.shape)
    assert truth.valid.all()
    return hm.z.astype(np.float64) - truth.z


@pytest.mark.parametrize("case", ["half_full", "unloading"])
def test_benchmark_heightmap_meets_the_mae_target(case: str, request) -> None:
    """MAE <= 3 cm against the true heightmap at 100 % coverage after filling, with the
    tarp bows in view and the seed's boundary rule (the default; measured 1.06 cm and
    2.25 cm, module docstring)."""
    world, mount, scene = request.getfixturevalue(case)
    hm, coverage = benchmark_heightmap(world, mount, rng=np.random.default_rng(0), scene=scene)
    assert hm.shape == (100, 41)
    assert hm.valid.all()  # 100 % after filling
    assert 0.6 < coverage < 1.0  # the OS0-64's rings leave holes at 8.5 cm (and the bows)
    mae = float(np.mean(np.abs(_errors(world, hm))))
    assert mae <= MAE_TARGET_M, f"{case}: MAE {mae * 100:.2f} cm"
    ipm = hm.to_ipm_grid(world.cart.length_m, world.cart.width_m)
    truth = world.grain.to_ipm_grid(world.cart.length_m, world.cart.width_m)
    assert ipm.valid.all()
    assert float(np.mean(np.abs(ipm.z - truth.z))) <= MAE_TARGET_M


@pytest.fixture(scope="module")
def heaped(tmp_path_factory: pytest.TempPathFactory):
    """The default unload at 300 s: heaped 0.6 m above the rim at the front, auger pouring."""
    return _world(tmp_path_factory, "extends: default\ncart: {tarp_bows: 4}\n", 300.0)


@pytest.fixture(scope="module")
def empty(tmp_path_factory: pytest.TempPathFactory):
    """The Parker 1348 empty (its hopper floor bare), four tarp bows, auger off."""
    return _world(
        tmp_path_factory,
        "extends: default\nduration_s: 10.0\nunload: {start_s: 100.0}\n"
        "initial_fill: {kind: empty}\ncart: {tarp_bows: 4}\n",
        0.0,
    )


def _scan(world, mount, scene, seed: int):
    """The benchmark LiDAR's cloud as :func:`benchmark_heightmap` takes it: (points_sensor,
    T_cart_sensor)."""
    from sensors.lidar import Lidar

    lidar = Lidar.from_mount_spec(mount)
    cloud = lidar.scan(world, rng=np.random.default_rng(seed), scene=scene)
    T_cart_sensor = np.linalg.inv(world.T_world_cart) @ lidar.pose(world)
    return cloud.xyz[cloud.valid], T_cart_sensor


def _ring_sides(edged) -> dict[str, np.ndarray]:
    """The ring cells of an edged grid along each wall (corners left out), float64 m."""
    z = edged.z.astype(np.float64)
    return {"rear": z[0, 1:-1], "front": z[-1, 1:-1], "near": z[1:-1, 0], "far": z[1:-1, -1]}


@pytest.mark.parametrize("seed", [0, 1])
def test_seed_boundary_rule_meets_the_mae_target_over_all_cells(half_full, seed: int) -> None:
    """The seed's top-5 % rule works on the ring over the walls, so it leaves the interior
    (every cell of the heightmap) to the lowest-cluster rule: the heightmap is the same
    with the rule off, and meets the target over all its cells."""
    world, mount, scene = half_full
    points, T_cart_sensor = _scan(world, mount, scene, seed)
    out = extract_heightmap(points, T_cart_sensor, world.cart)
    off = extract_heightmap(points, T_cart_sensor, world.cart, boundary_top_share=None)
    assert np.array_equal(out.heightmap.z, off.heightmap.z)
    mae = float(np.mean(np.abs(_errors(world, out.heightmap))))
    assert mae <= MAE_TARGET_M, f"seed {seed}: MAE {mae * 100:.2f} cm"
    # The rule is what puts the rim in the ring: off, the far ring reads the wall's face.
    rim = world.cart.rim_z_m
    assert np.nanmedian(_ring_sides(out.edged)["far"]) > rim - 0.1
    assert np.nanmedian(_ring_sides(off.edged)["far"]) < rim - 0.3


@pytest.mark.xfail(
    strict=True,
    reason="MAE target NOT met (measured 4.78 cm, seeds 0 and 1, either boundary rule: the "
    "ring does not touch the interior): heaped above the rim, the pile hides its own far "
    "side and the auger tube hides a strip from the one LiDAR; the filled holes (half the "
    "cells, 51 % measured) take the visible, higher slopes' heights",
)
def test_benchmark_heightmap_on_a_heaped_cart(heaped) -> None:
    world, mount, scene = heaped
    hm, _ = benchmark_heightmap(world, mount, rng=np.random.default_rng(0), scene=scene)
    assert float(np.mean(np.abs(_errors(world, hm)))) <= MAE_TARGET_M


def test_seed_boundary_rule_reads_the_rim_on_the_walls(half_full) -> None:
    """The edged heightmap's ring reads the rim over all four walls — the edge of Fig.
    3.8e, within the OS0-64's sampling (measured medians 2-6 cm off the rim: its 1.4°
    rings strike the far wall ~8 cm apart in height, and few rays hit the 5 cm wall top)
    — while the interior cells next to the walls read the grain 0.95 m below it (measured
    medians 1-6 cm off, highest at the far wall, whose face the 3 cm range noise scatters
    into them as one cluster with the grain) and the whole heightmap meets the target."""
    world, mount, scene = half_full
    points, T_cart_sensor = _scan(world, mount, scene, 0)
    out = extract_heightmap(points, T_cart_sensor, world.cart)
    rim = world.cart.rim_z_m
    for side, z in _ring_sides(out.edged).items():
        assert np.isfinite(z).mean() > 0.8, side  # the near side under the mount: 87 %
        assert abs(np.nanmedian(z) - rim) < 0.1, f"{side}: {np.nanmedian(z) - rim:+.3f} m"
    err = _errors(world, out.heightmap)
    for side, e in {"rear": err[0], "front": err[-1], "near": err[:, 0], "far": err[:, -1]}.items():
        assert np.median(np.abs(e)) < 0.1, f"{side}: {np.median(np.abs(e)):.3f} m"
    assert float(np.mean(np.abs(err))) <= MAE_TARGET_M


def test_edged_heightmap_of_an_empty_cart_shows_its_edge(empty) -> None:
    """Seed Fig. 3.8e: the processed heightmap of an empty cart reads the rim on the ring
    over the walls and the (hopper) floor inside, within the MAE target (measured 1.54 cm;
    the floor's slopes and the bows' shadows, filled)."""
    world, mount, scene = empty
    points, T_cart_sensor = _scan(world, mount, scene, 0)
    out = extract_heightmap(points, T_cart_sensor, world.cart)
    assert out.edged.shape == (102, 43)
    assert np.array_equal(out.edged.z[1:-1, 1:-1], out.heightmap.z)
    rim = world.cart.rim_z_m
    for side, z in _ring_sides(out.edged).items():
        assert np.isfinite(z).mean() > 0.8, side
        assert abs(np.nanmedian(z) - rim) < 0.1, f"{side}: {np.nanmedian(z) - rim:+.3f} m"
    # Inside: the floor itself (CartSpec.floor_z at the cell centres), 1.5 m below the rim
    # and more.
    floor = world.cart.floor_z(*np.meshgrid(*out.heightmap.cell_centres(), indexing="ij"))
    assert float(np.max(floor)) < rim - 1.4
    mae = float(np.mean(np.abs(out.heightmap.z - floor)))
    assert mae <= MAE_TARGET_M, f"MAE {mae * 100:.2f} cm against the floor"
    assert float(np.mean(np.abs(_errors(world, out.heightmap)))) <= MAE_TARGET_M


def test_benchmark_heightmap_is_deterministic(half_full) -> None:
    world, mount, scene = half_full
    a, ca = benchmark_heightmap(world, mount, rng=np.random.default_rng(9), scene=scene)
    b, cb = benchmark_heightmap(world, mount, rng=np.random.default_rng(9), scene=scene)
    assert np.array_equal(a.z, b.z), "run 2 differs from run 1"
    assert ca == cb, "run 2 differs from run 1"
