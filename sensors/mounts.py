"""Sensor mounts: where a sensor sits on the auger, a vehicle or the world, per frame.

All poses returned are ``T_world_sensor`` (4, 4) float64 with the camera's optical frame
(OpenCV: x right, y down, z forward).
"""

from __future__ import annotations

import math

import numpy as np

from scenes.world import MountSpec, WorldState

#: Radius of the unloading auger tube, m (chosen: a 14-inch tube).
AUGER_TUBE_RADIUS_M = 0.18

#: Optical frame in a body frame (x forward, y left, z up) looking along body +x:
#: columns are the body coordinates of the camera's x (right), y (down) and z (forward).
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def body_optical_rotation(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """(3, 3) rotation of an optical frame in a body frame, from yaw about +z, pitch about
    +y (positive looks down) and roll about the optical axis."""
    return (
        _rot_z(math.radians(yaw_deg))
        @ _rot_y(math.radians(pitch_deg))
        @ _rot_x(math.radians(roll_deg))
        @ R_BODY_OPTICAL
    )


def mount_pose(mount: MountSpec, world: WorldState) -> np.ndarray:
    """``T_world_sensor`` of a mount in ``world``."""
    T = np.eye(4)
    if mount.kind == "auger":
        pivot = np.asarray(world.auger_pivot_world_m, dtype=np.float64)
        boot = np.asarray(world.boot_world_m, dtype=np.float64)
        axis = (boot - pivot) / np.linalg.norm(boot - pivot)
        down = np.array([0.0, 0.0, -1.0]) - axis * (-axis[2])
        down /= np.linalg.norm(down)
        # Rotate the downward normal about the tube axis by the radial angle.
        phi = math.radians(mount.radial_deg)
        side = np.cross(axis, down)
        radial = math.cos(phi) * down + math.sin(phi) * side
        position = pivot + mount.along_tube * (boot - pivot) + AUGER_TUBE_RADIUS_M * radial
        # Image "up" points along the tube toward the boot (the cart's far side), so the
        # near rim is at the bottom of the image.
        z_cam = radial
        y_cam = -(axis - np.dot(axis, z_cam) * z_cam)
        y_cam /= np.linalg.norm(y_cam)
        x_cam = np.cross(y_cam, z_cam)
        R = np.stack([x_cam, y_cam, z_cam], axis=1)
        # Trims in the optical frame: pitch tilts the view toward the boot (image up),
        # yaw toward image right.
        trim = _rot_x(math.radians(mount.pitch_deg)) @ _rot_y(math.radians(mount.yaw_deg))
        T[:3, :3] = R @ trim
        T[:3, 3] = position
        return T
    parent = {
        "combine": world.T_world_combine,
        "cart": world.T_world_cart,
        "world": np.eye(4),
    }[mount.kind]
    local = np.eye(4)
    local[:3, :3] = body_optical_rotation(mount.yaw_deg, mount.pitch_deg, mount.roll_deg)
    local[:3, 3] = mount.xyz_m
    return np.asarray(parent, dtype=np.float64) @ local
