"""Lens dirt that accumulates with the dust dose (sensors/lens_dust.py): the count at a
dose, the prefix property (a dirtier lens keeps every particle of a cleaner one), the
attenuation only growing, and no change at all when the lens gathers no dirt."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy import stats

import scenes
from scenes.imaging import LensDustSpec
from scenes.plume import DustPlume, RisingDustSpec
from scenes.world import Timeline
from sensors.lens_dust import (
    DIRT_BLOCK_PARTICLES,
    MAX_LENS_DIRT_PARTICLES,
    GatheringLens,
    LensDust,
    camera_dust_dose,
    combine_velocity_world_mps,
    dirt_particles,
    dirty_lens,
    lens_dirt_count,
    lens_dirt_seed,
    lens_particle_count,
)
from sensors.mounts import mount_pose

SHAPE = (64, 96)
SPEC = LensDustSpec(count=30, size_mm=0.3, opacity=0.7)
SEED = lens_dirt_seed(7, "ipm", 0)


def test_count_at_a_dose() -> None:
    for rate, dose in ((0.0, 1e9), (2.5, 0.0), (2.5, 3.3), (1e6, 1e6)):
        expected = min(MAX_LENS_DIRT_PARTICLES, int(np.floor(rate * dose + 0.5)))
        assert lens_dirt_count(rate, dose) == expected
        assert lens_particle_count(SPEC, rate, dose) == SPEC.count + expected
    doses = np.linspace(0.0, 1e3, 101)
    counts = [lens_dirt_count(3.7, d) for d in doses]
    assert counts == sorted(counts)
    assert counts[-1] == 3700
    assert lens_particle_count(SPEC, 0.0, 1e12) == SPEC.count
    for rate, dose in ((-1.0, 1.0), (1.0, -1.0), (float("nan"), 1.0), (1.0, float("inf"))):
        with pytest.raises(ValueError, match=">= 0"):
            lens_dirt_count(rate, dose)


def test_more_dirt_keeps_every_particle_of_less() -> None:
    big_c, big_r = dirt_particles(SPEC, SHAPE, 3 * DIRT_BLOCK_PARTICLES + 5, SEED)
    for n in (0, 1, DIRT_BLOCK_PARTICLES - 1, DIRT_BLOCK_PARTICLES, DIRT_BLOCK_PARTICLES + 1):
        c, r = dirt_particles(SPEC, SHAPE, n, SEED)
        np.testing.assert_array_equal(c, big_c[:n])
        np.testing.assert_array_equal(r, big_r[:n])
    # Another camera, another lens: other dirt; the same ones: the same bytes.
    other = dirt_particles(SPEC, SHAPE, 50, lens_dirt_seed(7, "ipm", 1))[0]
    assert not np.array_equal(other, big_c[:50])
    assert not np.array_equal(
        dirt_particles(SPEC, SHAPE, 50, lens_dirt_seed(7, "chase", 0))[0], big_c[:50]
    )
    again = dirt_particles(SPEC, SHAPE, 50, lens_dirt_seed(7, "ipm", 0))[0]
    assert again.tobytes() == big_c[:50].tobytes()


def test_dirt_is_the_lens_dust_of_its_spec() -> None:
    """Dirt is placed and sized as LensDust.sample places and sizes the spec's dust: the
    same distributions (two-sample Kolmogorov-Smirnov on the radius from the lens centre
    and on the particle radius)."""
    n = 20_000
    centres, radii = dirt_particles(SPEC, SHAPE, n, SEED)
    ref = LensDust.sample(dataclasses.replace(SPEC, count=n), SHAPE, np.random.default_rng(1))
    middle = np.array([0.5 * (SHAPE[1] - 1), 0.5 * (SHAPE[0] - 1)])
    for a, b in (
        (np.hypot(*(centres - middle).T), np.hypot(*(ref.centers_px - middle).T)),
        (radii, ref.radii_px),
    ):
        assert stats.ks_2samp(a, b).pvalue > 1e-3
    assert np.hypot(*(centres - middle).T).max() <= 0.5 * np.hypot(*SHAPE)


def test_no_dirt_is_todays_lens_exactly() -> None:
    base = LensDust.sample(SPEC, SHAPE, np.random.default_rng(3))
    again = LensDust.sample(SPEC, SHAPE, np.random.default_rng(3))
    assert dirty_lens(base, SPEC, SHAPE, lens_dirt_count(0.0, 123.0), SEED) is base
    assert dirty_lens(None, SPEC, SHAPE, 0, SEED) is None
    assert base.centers_px.tobytes() == again.centers_px.tobytes()
    assert base.attenuation().tobytes() == again.attenuation().tobytes()


def test_dirt_adds_to_the_lens_and_the_attenuation_only_grows() -> None:
    base = LensDust.sample(SPEC, SHAPE, np.random.default_rng(3))
    previous = base.attenuation()
    for count in (10, 200, 5000):
        lens = dirty_lens(base, SPEC, SHAPE, count, SEED)
        assert lens is not None
        assert len(lens.radii_px) == SPEC.count + count
        np.testing.assert_array_equal(lens.centers_px[: SPEC.count], base.centers_px)
        np.testing.assert_array_equal(lens.opacity[SPEC.count :], SPEC.opacity)
        assert lens.aperture_radius_px == base.aperture_radius_px
        att = lens.attenuation()
        assert np.all(np.isfinite(att))
        assert np.all(att >= previous - 1e-6)
        assert att.sum() > previous.sum()
        previous = att
    alone = dirty_lens(None, dataclasses.replace(SPEC, count=0), SHAPE, 200, SEED)
    assert alone is not None
    assert alone.aperture_radius_px == base.aperture_radius_px
    np.testing.assert_array_equal(
        alone.centers_px,
        dirty_lens(base, SPEC, SHAPE, 200, SEED).centers_px[SPEC.count :],  # type: ignore[union-attr]
    )


def test_the_most_dirt_stays_finite() -> None:
    assert lens_dirt_count(1e6, 1e300) == MAX_LENS_DIRT_PARTICLES
    lens = dirty_lens(None, LensDustSpec(), SHAPE, MAX_LENS_DIRT_PARTICLES, SEED)
    assert lens is not None
    att = lens.attenuation()
    assert np.all(np.isfinite(att))
    assert float(att.max()) <= 1.0
    out = lens.apply(np.ones((*SHAPE, 3), dtype=np.float32), 1.0)
    assert np.all(np.isfinite(out))
    with pytest.raises(ValueError, match="count must be"):
        dirt_particles(SPEC, SHAPE, MAX_LENS_DIRT_PARTICLES + 1, SEED)


def test_a_camera_riding_the_combine_gathers_dirt_as_the_dust_rises() -> None:
    """A Timeline with rising dust: the IPM camera's dose is the plume's dose along the
    combine's straight path, it only grows over the run, and so does the dirt."""
    base = scenes.load_scenario("scenario_a")
    rising = RisingDustSpec(emission_per_m3=5e4, lens_dirt_per_dose=1000.0, wind_mps=(0.5, 0.5))
    s = dataclasses.replace(base, duration_s=8.0, rising_dust=rising)
    timeline = Timeline(s)
    mount = s.camera("ipm").mount
    doses = []
    for t in np.linspace(0.0, 8.0, 9):
        world = timeline.world_at(float(t))
        np.testing.assert_array_equal(
            combine_velocity_world_mps(world), [s.ground_speed_mps, 0.0, 0.0]
        )
        position = mount_pose(mount, world)[:3, 3]
        dose = camera_dust_dose(world, position)
        assert world.plume is not None
        assert dose == world.plume.dose(position, np.array([s.ground_speed_mps, 0, 0]), world.t_s)
        doses.append(dose)
    assert doses[0] == 0.0
    assert doses[-1] > 0.0
    assert all(b >= a * (1.0 - 1e-9) for a, b in itertools.pairwise(doses))
    counts = [lens_dirt_count(rising.lens_dirt_per_dose, d) for d in doses]
    assert counts == sorted(counts)
    assert counts[-1] > 0
    # No plume, no dose; a world made by hand stands still.
    still = dataclasses.replace(world, plume=None, motion=None)
    assert camera_dust_dose(still, position) == 0.0
    np.testing.assert_array_equal(combine_velocity_world_mps(still), np.zeros(3))
    assert isinstance(world.plume, DustPlume)


def test_the_dirt_layer_is_the_fft_convolution_of_the_same_particles() -> None:
    """Dirt's attenuation (fixed-point scatter of the aperture disk, sensors/dirt_kernel.py)
    against the FFT convolution of the same particles as the lens's own dust: within
    float32 rounding, with big and small particles, near the edges and overlapping."""
    spec = dataclasses.replace(SPEC, size_mm=0.6, size_spread=0.8)
    base = LensDust.sample(spec, SHAPE, np.random.default_rng(5))
    lens = dirty_lens(base, spec, SHAPE, 400, SEED)
    assert lens is not None
    assert lens.dirt == 400
    assert lens.radii_px.min() < 1.0 < lens.radii_px.max()
    fft = dataclasses.replace(lens, dirt=0).attenuation()
    layer = lens.attenuation()
    assert fft.max() > 0.5
    np.testing.assert_allclose(layer, fft, rtol=0.0, atol=2e-6)


def test_dirt_added_a_few_at_a_time_is_the_same_bytes_as_at_once() -> None:
    base = LensDust.sample(SPEC, SHAPE, np.random.default_rng(3))
    once = dirty_lens(base, SPEC, SHAPE, 900, SEED)
    assert once is not None
    gathering = GatheringLens(base, SPEC, SHAPE, SEED)
    for count in (0, 1, 2, 50, 51, 400, 900):
        lens = gathering.at(count)
        scratch = dirty_lens(base, SPEC, SHAPE, count, SEED)
        assert lens is not None
        assert scratch is not None
        assert lens.attenuation().tobytes() == scratch.attenuation().tobytes()
    assert gathering.at(900).attenuation().tobytes() == once.attenuation().tobytes()  # type: ignore[union-attr]
    # Fewer than before (a capture discarded and redone): the same bytes again.
    assert (
        gathering.at(51).attenuation().tobytes()
        == dirty_lens(  # type: ignore[union-attr]
            base, SPEC, SHAPE, 51, SEED
        )
        .attenuation()
        .tobytes()
    )  # type: ignore[union-attr]
    assert gathering.at(0) is base
