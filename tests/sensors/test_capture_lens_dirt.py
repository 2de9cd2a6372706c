"""A capture in rising dust: each lens gathers the dirt the rig's dose of airborne dust
says, and only gathers (the dirt of an earlier frame is still there later)."""

from __future__ import annotations

import dataclasses
import itertools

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
        # The rig's nominal path: where it was at t = 0, carried at the combine's speed.
        start = capturer.rig(Timeline(s).world_at(0.0))
        middle = 0.5 * (start.left.T_world_cam[:3, 3] + start.right.T_world_cam[:3, 3])
        middle = middle + np.array([s.ground_speed_mps * t, 0.0, 0.0])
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


def test_the_dirt_never_shrinks_on_rough_ground_under_a_shaking_auger() -> None:
    """The rig heaves with the terrain and shakes with the auger, but its dose is taken
    along one straight path, so the dirt count grows tick by tick and never falls."""
    s = _scenario()
    assert s.terrain.roughness_m > 0.0
    assert s.vibration.modes
    timeline = Timeline(s)
    capturer = StereoCapturer(s.camera("ipm"))
    counts = []
    for t in np.arange(30.0, 45.0, 0.2):
        world = timeline.world_at(float(t))
        lenses = capturer._with_dirt(world, capturer.rig(world), None)
        assert lenses is not None
        counts.append(0 if lenses[0] is None else lenses[0].dirt)
    assert counts[-1] > counts[0] > 0
    assert all(b >= a for a, b in itertools.pairwise(counts))


def test_without_rising_dust_the_lens_is_its_own() -> None:
    s = load_scenario("scenario_a")
    s = dataclasses.replace(s, cameras=tuple(sized(c, 96, 64) for c in s.cameras))
    world = Timeline(s).world_at(5.0)
    capturer = StereoCapturer(s.camera("ipm"))
    capturer.capture(world, frame_rng(0, 0))
    own = capturer._dust
    assert capturer._with_dirt(world, capturer.rig(world), own) is own
