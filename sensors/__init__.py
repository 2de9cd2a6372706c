"""Cameras, stereo rig, LiDAR, image formation and lens effects."""

from sensors.camera import PinholeCamera

__all__ = ["PinholeCamera"]
