"""The loop's LiDAR points as the cart-mounted pipeline believes them: with an exact
calibration the bytes of the true mapping, with an error the true points moved by
exactly the scenario's LiDAR offset (recovered by Kabsch's method)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ipm_eval.loop.sensing import cart_lidar
from scenes import load_scenario
from scenes.calibration import CalibrationErrorSpec, calibration_offset

SEED = 23
RNG_SEED = 5


@pytest.fixture(scope="module")
def scene():
    """The default scenario's world at 1 s, its benchmark LiDAR's scan (points in the
    LiDAR frame) and the LiDAR's true pose in the cart frame, by the mapping the loop
    used before calibration errors were modelled."""
    from render.meshes import build_scene
    from render.raycast import Raycaster
    from sensors.lidar import Lidar

    s = dataclasses.replace(load_scenario("default"), duration_s=2.0, seed=SEED)
    world = s.world_at(1.0)
    mount = {m.name: m for m in s.lidars}[s.perception.lidar]
    lidar = Lidar.from_mount_spec(mount)
    cloud = lidar.scan(
        world,
        "raycast",
        rng=np.random.default_rng(RNG_SEED),
        scene=build_scene(world),
        raycaster=Raycaster(),
    )
    T_cart_lidar = np.linalg.inv(world.T_world_cart) @ lidar.pose(world)
    return s, world, cloud.xyz[cloud.valid], T_cart_lidar


def _true_points(points_lidar: np.ndarray, T: np.ndarray) -> np.ndarray:
    return np.asarray(points_lidar @ T[:3, :3].T + T[:3, 3], dtype=np.float64)


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(4, 4) the rigid transform M minimising Σ |M a_i − b_i|² (Kabsch's method)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = cb - R @ ca
    return M


def test_exact_calibration_gives_the_true_points_byte_for_byte(scene):
    s, world, points_lidar, T_cart_lidar = scene
    exact = dataclasses.replace(s, calibration_error=CalibrationErrorSpec(0.0, 0.0))
    got = cart_lidar(exact)(world, np.random.default_rng(RNG_SEED))
    expected = _true_points(points_lidar, T_cart_lidar)
    assert len(expected) > 10_000
    assert got.dtype == np.float64
    assert got.shape == expected.shape
    assert got.tobytes() == expected.tobytes()


@pytest.mark.parametrize(
    "error",
    [CalibrationErrorSpec(), CalibrationErrorSpec(10.0, 1.0), CalibrationErrorSpec(2.0, 0.0)],
)
def test_the_lidar_offset_is_recovered_from_true_and_believed_points(scene, error):
    s, world, points_lidar, T_cart_lidar = scene
    got = cart_lidar(dataclasses.replace(s, calibration_error=error))(
        world, np.random.default_rng(RNG_SEED)
    )
    true = _true_points(points_lidar, T_cart_lidar)
    assert got.shape == true.shape
    # believed = T_cart_lidar E T_cart_lidar⁻¹ true: take the LiDAR's pose back out of M.
    M = _kabsch(true, got)
    recovered = np.linalg.inv(T_cart_lidar) @ M @ T_cart_lidar
    offset = calibration_offset(error, SEED, "lidar")
    np.testing.assert_allclose(recovered, offset, rtol=0.0, atol=1e-9)
    assert not np.allclose(offset, calibration_offset(error, SEED, "stereo"), atol=1e-6)
    # Every point is moved rigidly: the residual is rounding only.
    residual = got - (true @ M[:3, :3].T + M[:3, 3])
    assert float(np.max(np.abs(residual))) < 1e-9
