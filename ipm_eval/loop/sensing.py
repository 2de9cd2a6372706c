"""What the loop measures besides the perception's own sensors: the boot's position by
GNSS as the unloading controller knows it (Eq. 5.1-5.4), and the perception LiDAR's scan
in the cart frame."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from scenes.gnss import AntennaState, GnssPair
from scenes.scenario import Scenario


def _heading_rad(T_world_vehicle: np.ndarray) -> float:
    """Compass bearing of a vehicle's x axis: clockwise from world +x (north), so the
    negative of its yaw toward +y (west); +0.0 for a vehicle facing north."""
    return 0.0 - math.atan2(float(T_world_vehicle[1, 0]), float(T_world_vehicle[0, 0]))


def gnss_boot_x(gnss: GnssPair, t_s: float, world: Any, scenario: Scenario) -> float:
    """The boot's cart-frame x as the controller measures it: both antennas' fixes (world
    x north, y west; heading 0 = north = the travel direction), Eq. 5.1-5.4. Only the
    tractor and the combine carry antennas: the cart is taken to be where the aligned
    layout puts it behind the tractor (``antenna_to_cart_centre_m``), so a cart swung on
    its hitch or tilted on rough ground is an offset this does not see."""
    speed = scenario.ground_speed_mps
    combine = AntennaState(
        float(world.T_world_combine[0, 3]),
        float(world.T_world_combine[1, 3]),
        _heading_rad(world.T_world_combine),
        speed,
    )
    tractor = AntennaState(
        float(world.T_world_tractor[0, 3]),
        float(world.T_world_tractor[1, 3]),
        _heading_rad(world.T_world_tractor),
        speed,
    )
    gnss.poll(t_s, combine, tractor)
    boot_in_combine = (scenario.combine.boot_forward_m, scenario.combine.auger_reach_m)
    boot_tractor = gnss.boot_in_tractor(t_s, boot_in_combine)
    return float(boot_tractor[0] + scenario.tractor.antenna_to_cart_centre_m)


def gnss_cart_hint(gnss: GnssPair, t_s: float, world: Any, scenario: Scenario) -> np.ndarray:
    """(4, 4) float64 the cart pose the GNSS pair gives, world frame, m: the combine where
    it is (the IPM rides it), the tractor at the relative position of Eq. 5.1-5.2 from the
    last fixes with the tractor fix's heading, and the cart where the aligned layout puts
    it behind the tractor (``antenna_to_cart_centre_m``) on level ground, its floor
    ``floor_height_m`` up. Only a hint: it knows nothing of the cart's swing on its hitch,
    its pitch, roll or heave. Uses the fixes of the last :func:`gnss_boot_x` poll."""
    relative = gnss.relative_position(t_s)
    yaw = -gnss.tractor_heading_rad()
    c, s_ = math.cos(yaw), math.sin(yaw)
    tractor_xy = np.asarray(world.T_world_combine[:2, 3], dtype=np.float64) + relative
    back = scenario.tractor.antenna_to_cart_centre_m
    T = np.eye(4)
    T[:2, :2] = [[c, -s_], [s_, c]]
    T[:2, 3] = tractor_xy - back * np.array([c, s_])
    T[2, 3] = scenario.cart.floor_height_m
    return T


def cart_lidar(scenario: Scenario) -> Callable[[Any, np.random.Generator], np.ndarray]:
    """A function world, rng → the scenario's perception LiDAR's points in the cart frame
    as the cart-mounted pipeline believes them ((n, 3) float64 m, returns only): the
    LiDAR's own points mapped with its calibrated pose ``T_cart_lidar @ E``, ``E`` the
    scenario's ``calibration_error`` drawn for part ``"lidar"``
    (:func:`scenes.calibration.calibration_offset`; docs/calibration.md). Zero error maps
    them with the true ``T_cart_lidar``."""
    from render.meshes import build_scene, update_scene
    from render.raycast import Raycaster
    from scenes.calibration import calibration_offset
    from sensors.lidar import Lidar

    name = scenario.perception.lidar
    mounts = {m.name: m for m in scenario.lidars}
    if name not in mounts:
        raise ValueError(
            f"perception.lidar {name!r}: no such LiDAR (lidars: {', '.join(mounts) or 'none'})"
        )
    lidar = Lidar.from_mount_spec(mounts[name])
    error = scenario.calibration_error
    offset = None if error.zero else calibration_offset(error, scenario.seed, "lidar")
    raycaster = Raycaster()
    meshes: list[Any] = []

    def scan(world: Any, rng: np.random.Generator) -> np.ndarray:
        if meshes:
            update_scene(meshes[0], world)
        else:
            meshes.append(build_scene(world))
        cloud = lidar.scan(world, "raycast", rng=rng, scene=meshes[0], raycaster=raycaster)
        T = np.linalg.inv(world.T_world_cart) @ lidar.pose(world)
        if offset is not None:
            T = T @ offset
        p = cloud.xyz[cloud.valid]
        return np.asarray(p @ T[:3, :3].T + T[:3, 3], dtype=np.float64)

    return scan
