"""A capture in rising dust: each lens gathers the dirt the rig's dose of airborne dust
says, and only gathers (the dirt of an earlier frame is still there later)."""

from __future__ import annotations

import dataclasses

import numpy as np

from scenes import Timeline, load_scenario
from sensors.capture import StereoCapturer, frame_rng, sized
from sensors.lens_dust import camera_dust_dose, lens_dirt_count


def _scenario():  # type: ignore[no-untyped-def]
    s = load_scenario("field_dust")
    return dataclasses.replace(s, cameras=tuple(sized(c, 96, 64) for c in s.cameras))


def test_lens_dirt_follows_the_dose_and_only_accumulates() -> None:
    s = _scenario()
    timeline = Timeline(s)
    capturer = StereoCapturer(s.camera("ipm"))
    rate = s.rising_dust.lens_dirt_per_dose
    previous = None
    for k, t in enumerate((5.0, 40.0, 90.0)):
        world = timeline.world_at(t)
        capturer.capture(world, frame_rng(s.seed, k))
        rig = capturer.rig(world)
        lenses = capturer._with_dirt(world, rig, capturer._dust)
        assert lenses is not None
        middle = 0.5 * (rig.left.T_world_cam[:3, 3] + rig.right.T_world_cam[:3, 3])
        dose = camera_dust_dose(world, middle)
        expected = s.camera("ipm").imaging.dust.count + lens_dirt_count(rate, dose)
        for i in range(2):
            lens = lenses[i]
            assert (0 if lens is None else len(lens.radii_px)) == expected
            if previous is not None and previous[i] is not None:
                assert lens is not None
                n = len(previous[i].radii_px)
                np.testing.assert_array_equal(lens.centers_px[:n], previous[i].centers_px)
        previous = lenses
    assert previous is not None
    assert previous[0] is not None
    assert len(previous[0].radii_px) > 100


def test_without_rising_dust_the_lens_is_its_own() -> None:
    s = load_scenario("scenario_a")
    s = dataclasses.replace(s, cameras=tuple(sized(c, 96, 64) for c in s.cameras))
    world = Timeline(s).world_at(5.0)
    capturer = StereoCapturer(s.camera("ipm"))
    capturer.capture(world, frame_rng(0, 0))
    own = capturer._dust
    assert capturer._with_dirt(world, capturer.rig(world), own) is own
