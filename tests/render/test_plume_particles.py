"""Particles of the rising dust plume (render/particles.py): they sample the plume's
density field (moments of a puff, its reflection at the ground, its truncation to the
view box), the part's capacity never changes, optical depth is kept when the capacity
is exceeded, and without a plume nothing changes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

import scenes
from render import particles
from render.geometry import Label, MeshPart
from render.meshes import build_scene
from render.raster import Rasterizer
from scenes.constants import BUSHEL_M3
from scenes.plume import DustPlume, RisingDustSpec, impact_point_world, stream_fall_time_s
from scenes.world import Timeline, WorldState
from sensors.camera import PinholeCamera
from sensors.mounts import mount_pose

SCENARIO = dataclasses.replace(scenes.load_scenario("scenario_a"), duration_s=10.0)
WORLD = Timeline(SCENARIO).world_at(5.0)
P = 0.2
FALL = stream_fall_time_s(WORLD)
#: Standard errors a sample moment may miss by.
SE = 5.0


def _one_puff(count: int, world: WorldState = WORLD, **changes: object) -> WorldState:
    """``world`` 0.3 s after the release of the plume of one puff of ``count`` particles
    (the pour of [0, P) landing from ``world``)."""
    spec = RisingDustSpec(emission_per_m3=count / (world.flow_m3s * P), puff_interval_s=P)
    plume = DustPlume(dataclasses.replace(spec, **changes))  # type: ignore[arg-type]
    plume.emit(0.0, P, world)
    return dataclasses.replace(world, t_s=P + stream_fall_time_s(world) + 0.3, plume=plume)


def _draw(world: WorldState) -> np.ndarray:
    return particles.plume_centres(world, particles.plume_generator(world))


def _inside(points: np.ndarray, box: np.ndarray) -> bool:
    return bool(np.all((points >= box[0]) & (points <= box[1])))


def test_without_a_plume_nothing_changes() -> None:
    world = dataclasses.replace(WORLD, dust=dataclasses.replace(WORLD.dust, density_per_m3=800.0))
    assert world.plume is None
    assert particles.plume_capacity(world) == 0
    assert particles.plume_box(world) is None
    assert particles.plume_expected_count(world) == 0.0
    assert particles.plume_centres(world, particles.plume_generator(world)).shape == (0, 3)
    assert particles.plume_particle_size_m(world) == world.dust.particle_size_m
    # The plume draws from a stream of its own: the stream and dust particles of a world
    # with a plume are those of the same world without one, byte for byte.
    with_plume = dataclasses.replace(_one_puff(5000, world), t_s=world.t_s)
    assert len(_draw(with_plume)) == 5000
    a = particles.frame_generators(world)
    b = particles.frame_generators(with_plume)
    assert particles.stream_centres(world, a[0]).tobytes() == (
        particles.stream_centres(with_plume, b[0]).tobytes()
    )
    assert particles.dust_centres(world, a[1]).tobytes() == (
        particles.dust_centres(with_plume, b[1]).tobytes()
    )
    scene, scene_plume = build_scene(world), build_scene(with_plume)
    for name in ("grain_stream", "dust"):
        assert scene.part(name).vertices.tobytes() == scene_plume.part(name).vertices.tobytes()


def test_the_capacity_is_fixed_over_a_run() -> None:
    s = dataclasses.replace(SCENARIO, rising_dust=RisingDustSpec(emission_per_m3=2e4))
    timeline = Timeline(s)
    worlds = [timeline.world_at(t) for t in (0.0, 0.1, 2.0, 6.0, 10.0)]
    assert particles.plume_expected_count(worlds[0]) == 0.0
    assert particles.plume_expected_count(worlds[-1]) > 0.0
    assert {particles.plume_capacity(w) for w in worlds} == {particles.PLUME_MAX_PARTICLES}
    for w in worlds:
        v, n = particles.plume_octahedra(w, particles.PLUME_MAX_PARTICLES)
        assert v.shape == n.shape == (6 * particles.PLUME_MAX_PARTICLES, 3)
        assert np.all(np.isfinite(v))


def test_particles_have_the_puffs_mean_and_covariance() -> None:
    """One puff well inside the box and high above the ground: every particle is drawn,
    with the puff's mean and isotropic covariance σ²·I."""
    n = 15_000
    world = _one_puff(n, release_height_m=3.0, settling_mps=0.0)
    assert world.plume is not None
    (c,), (sigma,), _ = world.plume.airborne(world.t_s)
    assert c[2] > 8.0 * sigma  # the reflection is out of reach
    pts = _draw(world)
    assert len(pts) == n
    se_mean = sigma / math.sqrt(n)
    assert np.all(np.abs(pts.mean(axis=0) - c) < SE * se_mean)
    cov = np.cov(pts.T)
    diag_se, off_se = sigma**2 * math.sqrt(2.0 / n), sigma**2 / math.sqrt(n)
    assert np.all(np.abs(np.diag(cov) - sigma**2) < SE * diag_se)
    assert np.all(np.abs(cov[~np.eye(3, dtype=bool)]) < SE * off_se)
    box = particles.plume_box(world)
    assert box is not None
    assert _inside(pts, box)
    np.testing.assert_array_equal(pts, _draw(world))  # same world, same bytes


def test_particles_near_the_ground_are_its_reflection() -> None:
    """A puff on the ground beside the cart: heights follow the folded normal (mean
    σ√(2/π)e^(−μ²/2σ²) + μ(1 − 2Φ(−μ/σ))), none below the ground."""
    ground = dataclasses.replace(WORLD, impact_xy_m=(0.0, 0.5 * WORLD.cart.width_m + 1.0))
    n = 15_000
    world = _one_puff(n, ground, release_height_m=0.2, settling_mps=0.0)
    assert world.plume is not None
    (c,), (sigma,), _ = world.plume.airborne(world.t_s)
    assert impact_point_world(ground)[2] == pytest.approx(0.0, abs=1e-12)
    pts = _draw(world)
    assert len(pts) == n
    assert pts[:, 2].min() >= 0.0
    mu = c[2]
    folded = sigma * math.sqrt(2.0 / math.pi) * math.exp(-(mu**2) / (2 * sigma**2))
    folded += mu * (1.0 - 2.0 * stats.norm.cdf(-mu / sigma))
    folded_sd = math.sqrt(mu**2 + sigma**2 - folded**2)
    assert abs(pts[:, 2].mean() - folded) < SE * folded_sd / math.sqrt(n)
    assert np.all(np.abs(pts[:, :2].mean(axis=0) - c[:2]) < SE * sigma / math.sqrt(n))


def test_a_puff_leaving_the_box_is_drawn_truncated() -> None:
    """A puff blown to the edge of the view box: as many particles as its Gaussian puts
    inside (scipy's normal CDF), all inside, with the truncated normal's mean."""
    n = 20_000
    world = _one_puff(n, wind_mps=(0.0, 6.0), settling_mps=0.0, domain_radius_m=1000.0)
    box = particles._view_box(world)
    c = world.plume.airborne(world.t_s)[0][0]  # type: ignore[union-attr]
    # Move on until the centre sits just inside the box's +y face.
    t = world.t_s + (box[1, 1] - 0.3 - c[1]) / 6.0
    world = dataclasses.replace(world, t_s=t)
    assert world.plume is not None
    (c,), (sigma,), (count,) = world.plume.airborne(t)
    box = particles._view_box(world)
    cdf = stats.norm(loc=c[:2], scale=sigma).cdf
    share = cdf(box[1, :2]) - cdf(box[0, :2])
    expected = count * share[0] * share[1]
    assert 0.2 * count < expected < 0.9 * count
    assert particles.plume_expected_count(world) == pytest.approx(expected, rel=1e-9)
    pts = _draw(world)
    assert len(pts) == round(expected)
    plume_box = particles.plume_box(world)
    assert plume_box is not None
    assert _inside(pts, plume_box)
    a, b = (box[0, 1] - c[1]) / sigma, (box[1, 1] - c[1]) / sigma
    trunc = stats.truncnorm(a, b, loc=c[1], scale=sigma)
    assert abs(pts[:, 1].mean() - trunc.mean()) < SE * trunc.std() / math.sqrt(len(pts))


def test_more_than_the_capacity_is_drawn_larger() -> None:
    """Four times the capacity in view: capacity particles, each √(in view / capacity)
    larger, so drawn count × size² = count in view × mote size² (the projected area per
    unit volume); the growth stops at PLUME_MAX_PARTICLE_SIZE_M."""
    cap = particles.PLUME_MAX_PARTICLES
    world = _one_puff(4 * cap, release_height_m=3.0)
    base = world.dust.particle_size_m
    pts = _draw(world)
    assert len(pts) == cap == particles.plume_capacity(world)
    size = particles.plume_particle_size_m(world)
    in_view = particles.plume_expected_count(world)
    assert in_view == pytest.approx(4 * cap, rel=1e-9)
    assert cap * size**2 == pytest.approx(in_view * base**2, rel=1e-12)
    huge = _one_puff(10**9, release_height_m=3.0)
    assert particles.plume_particle_size_m(huge) == particles.PLUME_MAX_PARTICLE_SIZE_M


def test_the_densest_plume_renders_finite_images_depth_and_labels() -> None:
    """The highest emission at the highest flow, the thinnest puffs: particles, sizes and
    the box are finite, and a 96 × 64 render through the plume has no NaN or inf outside
    the sky's depth."""
    flow = 50.0 * BUSHEL_M3
    world = dataclasses.replace(WORLD, flow_m3s=flow)
    spec = RisingDustSpec(emission_per_m3=1e9, initial_sigma_m=0.01, diffusivity_m2_s=0.0)
    plume = DustPlume(spec)
    for k in range(10):
        plume.emit(k * P, P, world)
    world = dataclasses.replace(world, t_s=2.0 + FALL + 0.05, plume=plume)
    assert plume.airborne_total(world.t_s) > 1e9
    cap = particles.plume_capacity(world)
    vertices, normals = particles.plume_octahedra(world, cap)
    assert np.all(np.isfinite(vertices))
    assert np.all(np.isfinite(normals))
    box = particles.plume_box(world)
    assert box is not None
    assert np.all(np.isfinite(box))
    assert _inside(_draw(world), box)
    assert _inside(vertices, box)  # whole particles, the unused ones at the boot too
    assert particles.plume_particle_size_m(world) == particles.PLUME_MAX_PARTICLE_SIZE_M
    cam = PinholeCamera.from_hfov(96, 64, 100.0, mount_pose(SCENARIO.camera("ipm").mount, world))
    # The scene without a plume, and the plume's particles added as one part here.
    scene = build_scene(dataclasses.replace(world, plume=None), [cam])
    faces = particles.octahedra_faces(cap)
    scene.parts.append(MeshPart("plume", Label.DUST, "dust", vertices, faces, normals))
    out = Rasterizer().render(world, cam, ("rgb", "depth", "labels"), scene=scene)
    assert np.all(np.isfinite(out["rgb"]))
    assert np.any(out["labels"] == Label.DUST)
    np.testing.assert_array_equal(out["labels"] == Label.SKY, np.isnan(out["depth"]))
    assert np.all(np.isfinite(out["depth"][out["labels"] != Label.SKY]))


def test_the_plume_casts_no_shadow() -> None:
    """The plume's particles are drawn but cast no shadow: every pixel that does not show
    a dust particle is the same with and without them (the shadow map and its fit do not
    see them)."""
    world = _one_puff(20_000)
    cam = PinholeCamera.from_hfov(96, 64, 100.0, mount_pose(SCENARIO.camera("ipm").mount, world))
    with_plume = build_scene(world, [cam])
    assert "plume" in [p.name for p in with_plume.parts]
    without = build_scene(world, [cam])
    without.parts[:] = [p for p in without.parts if p.name != "plume"]
    raster = Rasterizer()
    a = raster.render(world, cam, ("rgb", "labels"), scene=with_plume)
    assert raster.last_frame is not None
    assert raster.last_frame.shadow_pass
    b = raster.render(world, cam, ("rgb", "labels"), scene=without)
    dust = a["labels"] == Label.DUST
    assert dust.sum() > 50
    assert not np.any(b["labels"] == Label.DUST)
    np.testing.assert_array_equal(a["rgb"][~dust], b["rgb"][~dust])
