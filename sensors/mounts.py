"""Sensor mounts: where a sensor sits on the auger, a vehicle or the world, per frame.

:func:`mount_pose` returns ``T_world_sensor`` (4, 4) float64, by default of the sensor's
optical frame (OpenCV: x right, y down, z forward); ``frame="body"`` gives the sensor's
body frame (x forward along the optical axis, y left, z up — the LiDAR frame of
docs/design.md, "Frames").

Mount kinds (:class:`scenes.world.MountSpec`):

``auger``
    On the surface of the unloading auger tube (radius ``CombineSpec.auger_tube_radius_m``), at
    ``along_tube`` ∈ [0, 1] of the way from the pivot to the boot, turned ``radial_deg``
    around the tube from underneath. "Underneath" is the tube normal closest to the
    combine's down (−z of ``T_world_combine``), so the camera follows the combine when it
    pitches or rolls as well as when the auger swings; positive ``radial_deg`` turns it
    right-handedly about the pivot → boot axis (for an auger reaching out to the
    combine's left: from underneath toward the rear). For zero trims the optical axis is
    the outward tube normal there and image up points along the tube toward the boot (so
    the cart's near rim is at the bottom of the image). The trims act in the optical
    frame, in this order: ``pitch_deg`` about camera x (positive tilts the view toward the
    boot, image up), ``yaw_deg`` about camera y (toward image right), ``roll_deg`` about the
    optical axis (positive turns camera x toward camera y: clockwise seen from behind).
``combine``, ``cart``, ``world``
    ``T_world_parent @ local`` with ``local`` from :func:`local_pose`: at ``xyz_m`` in the
    parent frame (x forward, y left, z up), the optical axis along the parent's +x turned
    by yaw about +z, pitch about +y (positive looks down) and roll about the optical axis
    (same sense as for the auger).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from scenes.world import MountSpec, WorldState

#: Optical frame in a body frame (x forward, y left, z up) looking along body +x:
#: columns are the body coordinates of the camera's x (right), y (down) and z (forward).
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

#: The tube axis may not lie closer than this (sine of the angle) to the combine's
#: vertical: "underneath" is undefined for a vertical tube.
_VERTICAL_TUBE_SIN = 1e-6

MountFrame = Literal["optical", "body"]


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


def local_pose(mount: MountSpec) -> np.ndarray:
    """(4, 4) float64 ``T_parent_optical`` of a ``combine``, ``cart`` or ``world`` mount:
    position ``xyz_m`` (m) and :func:`body_optical_rotation` of its yaw, pitch, roll."""
    if mount.kind == "auger":
        raise ValueError("local_pose: an auger mount has no fixed local pose; use mount_pose")
    T = np.eye(4)
    T[:3, :3] = body_optical_rotation(mount.yaw_deg, mount.pitch_deg, mount.roll_deg)
    T[:3, 3] = mount.xyz_m
    return T


def auger_axis(world: WorldState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The auger tube of ``world``: pivot (3,) m, unit axis pivot → boot (3,), and the
    unit tube normal "underneath" (3,) (the combine's down with its along-tube part
    removed), all float64 in the world frame."""
    pivot = np.asarray(world.auger_pivot_world_m, dtype=np.float64)
    boot = np.asarray(world.boot_world_m, dtype=np.float64)
    length = float(np.linalg.norm(boot - pivot))
    if not length > 0.0:
        raise ValueError(f"world auger pivot and boot coincide at {pivot.tolist()} m")
    axis = (boot - pivot) / length
    combine_down = -np.asarray(world.T_world_combine, dtype=np.float64)[:3, 2]
    down = combine_down - axis * float(axis @ combine_down)
    norm = float(np.linalg.norm(down))
    if norm < _VERTICAL_TUBE_SIN:
        raise ValueError(
            "world auger tube is vertical in the combine frame, so the radial angle of an "
            f"auger mount is undefined (pivot {pivot.tolist()}, boot {boot.tolist()} m)"
        )
    return pivot, axis, down / norm


def _auger_pose(mount: MountSpec, world: WorldState) -> np.ndarray:
    pivot, axis, down = auger_axis(world)
    boot = np.asarray(world.boot_world_m, dtype=np.float64)
    # Rotate the downward normal right-handedly about the tube axis by the radial angle.
    phi = math.radians(mount.radial_deg)
    radial = math.cos(phi) * down + math.sin(phi) * np.cross(axis, down)
    radius = world.combine.auger_tube_radius_m
    position = pivot + mount.along_tube * (boot - pivot) + radius * radial
    # Optical axis outward along the normal, image up (−y) along the tube toward the boot.
    z_cam = radial
    y_cam = -axis
    x_cam = np.cross(y_cam, z_cam)
    R = np.stack([x_cam, y_cam, z_cam], axis=1)
    trim = (
        _rot_x(math.radians(mount.pitch_deg))
        @ _rot_y(math.radians(mount.yaw_deg))
        @ _rot_z(math.radians(mount.roll_deg))
    )
    T = np.eye(4)
    T[:3, :3] = R @ trim
    T[:3, 3] = position
    return T


def mount_pose(mount: MountSpec, world: WorldState, frame: MountFrame = "optical") -> np.ndarray:
    """``T_world_sensor`` (4, 4) float64 of a mount in ``world`` (see the module docstring).

    ``frame``: ``"optical"`` (OpenCV camera frame, default) or ``"body"`` (x forward along
    the optical axis, y left, z up).
    """
    if mount.kind == "auger":
        T = _auger_pose(mount, world)
    else:
        parents = {
            "combine": world.T_world_combine,
            "cart": world.T_world_cart,
            "world": np.eye(4),
        }
        if mount.kind not in parents:
            raise ValueError(
                f"mount.kind must be one of 'auger', {', '.join(map(repr, parents))}; "
                f"got {mount.kind!r}"
            )
        T = np.asarray(parents[mount.kind], dtype=np.float64) @ local_pose(mount)
    if frame == "optical":
        return T
    if frame == "body":
        T_optical_body = np.eye(4)
        T_optical_body[:3, :3] = R_BODY_OPTICAL.T
        return T @ T_optical_body
    raise ValueError(f"frame must be 'optical' or 'body', got {frame!r}")
