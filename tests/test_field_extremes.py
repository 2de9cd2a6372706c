"""The field world at the edges of what a scenario may ask: the roughest terrain, the
strongest vibration, the longest exposure, the densest dust. Images, depth and labels stay
finite, and the reference IPM says ``not_ready`` rather than sending a confidently wrong
map."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ipm_eval.metrics.errors import confidently_wrong, heightmap_errors
from ipm_eval.perception.ipm_output import IPMOutput
from ipm_eval.perception.stereo_ipm import StereoIPM, StreamState
from scenes import Timeline, load_scenario
from scenes.field import ArticulationSpec, TerrainSpec, VibrationMode, VibrationSpec
from sensors.capture import StereoCapturer, frame_rng, sized


def _field_bounds(cls: type, name: str) -> tuple[float, float]:
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    lo, hi = f.metadata["bounds"][:2]
    return float(lo), float(hi)


def _extreme(method: str) -> object:
    from scenes.imaging import ExposureSpec, MotionBlurSpec
    from scenes.plume import RisingDustSpec

    s = load_scenario("field_dust")
    rough = _field_bounds(TerrainSpec, "roughness_m")[1]
    shortest = _field_bounds(TerrainSpec, "correlation_length_m")[0]
    amplitude = _field_bounds(VibrationMode, "amplitude_deg")[1]
    fastest = _field_bounds(VibrationMode, "frequency_hz")[1]
    longest = _field_bounds(ExposureSpec, "exposure_s")[1]
    densest = _field_bounds(RisingDustSpec, "emission_per_m3")[1]
    cam = sized(s.camera("ipm"), 96, 64)
    imaging = dataclasses.replace(
        cam.imaging,
        exposure=dataclasses.replace(cam.imaging.exposure, mode="fixed", exposure_s=longest),
        motion_blur=MotionBlurSpec(method=method, subframes=4),  # type: ignore[arg-type]
    )
    return dataclasses.replace(
        s,
        duration_s=12.0,
        terrain=TerrainSpec(roughness_m=rough, correlation_length_m=shortest, seed=5),
        articulation=ArticulationSpec(enabled=True, weave_m=3.0, weave_wavelength_m=20.0),
        vibration=VibrationSpec(
            modes=(
                VibrationMode(amplitude, fastest, "vertical"),
                VibrationMode(amplitude, 1.0, "lateral"),
            )
        ),
        rising_dust=dataclasses.replace(s.rising_dust, emission_per_m3=densest),
        cameras=(dataclasses.replace(cam, imaging=imaging),),
    )


@pytest.mark.parametrize("method", ["velocity", "subframes"])
def test_the_extremes_stay_finite_and_the_ipm_is_not_confidently_wrong(method: str) -> None:
    s = _extreme(method)
    world = Timeline(s).world_at(10.0)  # type: ignore[arg-type]
    for name in ("T_world_cart", "T_world_tractor", "T_world_combine"):
        assert np.all(np.isfinite(getattr(world, name)))
    capturer = StereoCapturer(s.camera("ipm"))  # type: ignore[attr-defined]
    cap = capturer.capture(world, frame_rng(0, 1), truth=("depth", "labels", "disparity"))
    for image in (cap.left, cap.right):
        assert image.dtype == np.uint8
    assert cap.depth_left_m is not None
    assert cap.labels_left is not None
    depth = cap.depth_left_m
    assert not np.any(np.isinf(depth))
    assert np.all(depth[np.isfinite(depth)] > 0)
    assert cap.labels_left.max() < 16
    res = StereoIPM().analyse(
        cap.left,
        cap.right,
        cap.rig,
        world.T_world_cart,
        world.cart,
        world.t_s,
        stream=StreamState(world.boot_world_m, world.exit_velocity_cart_mps, world.auger_on),
    )
    truth = IPMOutput.from_heightmap(world.grain, world.cart, "active", world.t_s).heights_m
    err = heightmap_errors(res.output.heights_m, truth)
    assert not confidently_wrong(res.output.status, err.mae_m)
    assert res.output.status == "not_ready"
