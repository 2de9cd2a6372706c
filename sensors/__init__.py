"""Cameras, stereo rig, LiDAR, image formation and lens effects."""

import os

import numba

# The compiled passes (sensors.sensor_kernel, sensors.exposure) run on numba's threads:
# OpenMP, else numba's work queue — not TBB, whose older release that Open3D loads into
# the process numba refuses with a warning (unless the user chose a layer). Set before any
# of them is compiled, since the package runs before its modules.
if not {"NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"} & set(os.environ):
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]  # type: ignore[attr-defined]

from typing import TYPE_CHECKING

from scenes.exports import lazy_exports

#: Public name → the module that defines it, imported on first use (:mod:`scenes.exports`).
_EXPORTS = {
    "PinholeCamera": "sensors.camera",
    "DepthImageOptions": "sensors.depth_codec",
    "decode_depth": "sensors.depth_codec",
    "encode_depth": "sensors.depth_codec",
    "exposure_time": "sensors.exposure",
    "metered_luminance": "sensors.exposure",
    "srgb_oetf": "sensors.exposure",
    "tone_lut": "sensors.exposure",
    "tone_map": "sensors.exposure",
    "ImageResult": "sensors.imaging",
    "form_image": "sensors.imaging",
    "LensDust": "sensors.lens_dust",
    "LIDAR_PRESETS": "sensors.lidar",
    "Lidar": "sensors.lidar",
    "LidarSpec": "sensors.lidar",
    "PointCloud": "sensors.lidar",
    "lidar_preset": "sensors.lidar",
    "auger_axis": "sensors.mounts",
    "local_pose": "sensors.mounts",
    "mount_pose": "sensors.mounts",
    "digitize": "sensors.noise",
    "expected_electrons": "sensors.noise",
    "gain_dn_per_e": "sensors.noise",
    "sample_electrons": "sensors.noise",
    "sensor_dn": "sensors.noise",
    "Raindrops": "sensors.rain",
    "IPM_BASELINE_M": "sensors.stereo",
    "IPM_HFOV_DEG": "sensors.stereo",
    "StereoCamera": "sensors.stereo",
    "disparity_from_depth": "sensors.stereo",
    "parse_kitti_calib": "sensors.stereo",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = [
    "IPM_BASELINE_M",
    "IPM_HFOV_DEG",
    "LIDAR_PRESETS",
    "DepthImageOptions",
    "ImageResult",
    "LensDust",
    "Lidar",
    "LidarSpec",
    "PinholeCamera",
    "PointCloud",
    "Raindrops",
    "StereoCamera",
    "auger_axis",
    "decode_depth",
    "digitize",
    "disparity_from_depth",
    "encode_depth",
    "expected_electrons",
    "exposure_time",
    "form_image",
    "gain_dn_per_e",
    "lidar_preset",
    "local_pose",
    "metered_luminance",
    "mount_pose",
    "parse_kitti_calib",
    "sample_electrons",
    "sensor_dn",
    "srgb_oetf",
    "tone_lut",
    "tone_map",
]

if TYPE_CHECKING:
    from sensors.camera import PinholeCamera
    from sensors.depth_codec import DepthImageOptions, decode_depth, encode_depth
    from sensors.exposure import exposure_time, metered_luminance, srgb_oetf, tone_lut, tone_map
    from sensors.imaging import ImageResult, form_image
    from sensors.lens_dust import LensDust
    from sensors.lidar import LIDAR_PRESETS, Lidar, LidarSpec, PointCloud, lidar_preset
    from sensors.mounts import auger_axis, local_pose, mount_pose
    from sensors.noise import (
        digitize,
        expected_electrons,
        gain_dn_per_e,
        sample_electrons,
        sensor_dn,
    )
    from sensors.rain import Raindrops
    from sensors.stereo import (
        IPM_BASELINE_M,
        IPM_HFOV_DEG,
        StereoCamera,
        disparity_from_depth,
        parse_kitti_calib,
    )
