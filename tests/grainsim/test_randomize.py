"""Randomisation specs: strict one-line errors, draws inside the ranges, the same draw
from the same frame stream, and the draw applied to the scenario."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from grainsim.errors import InputError
from grainsim.randomize import apply, draw, load_randomize, parse_randomize, resolve_presets
from scenes import load_scenario
from sensors.capture import frame_rng

FULL = """
lighting:
  presets: [day, night]
  sun_azimuth_deg: [10, 20]
  sun_elevation_deg: 30
dust: {density_per_m3: [100, 200]}
lens_dirt: {count: [5, 7], size_mm: [0.1, 0.2]}
rain: {count: [1, 3]}
cart: [parker_1348, brandt_1020xr]
combine: [s790]
initial_fill: {level_m: [0.2, 0.4]}
camera_mount: {along_tube: 0.05, pitch_deg: 2.0, xyz_m: 0.01}
"""


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("default")


def spec_file(tmp_path, text):
    path = tmp_path / "rand.yaml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("text", "key", "value", "allowed"),
    [
        (
            "lightning: {presets: [day]}\n",
            "lightning",
            "{'presets': ['day']}",
            "did you mean 'lighting'?",
        ),
        (
            "lighting: {presets: [noon]}\n",
            "lighting.presets",
            "['noon']",
            "allowed: day, dusk_dust, night, overcast_rain",
        ),
        (
            "lighting: {sun_elevation_deg: [10, 95]}\n",
            "lighting.sun_elevation_deg",
            "[10, 95]",
            "in [-90, 90] deg",
        ),
        (
            "lighting: {sun_azimuth: [0, 1]}\n",
            "lighting.sun_azimuth",
            "[0, 1]",
            "did you mean 'sun_azimuth_deg'?",
        ),
        ("dust: {density_per_m3: [5, 1]}\n", "dust.density_per_m3", "[5, 1]", "lo <= hi"),
        ("dust: {density_per_m3: -1}\n", "dust.density_per_m3", "-1", "in [0, 100000]"),
        ("lens_dirt: {count: [0, 2.5]}\n", "lens_dirt.count", "[0, 2.5]", "list of integers"),
        ("rain: {count: [1, 2, 3]}\n", "rain.count", "[1, 2, 3]", "a [lo, hi] list"),
        (
            "cart: [parker_1348, brandt]\n",
            "cart",
            "['parker_1348', 'brandt']",
            "did you mean 'brandt_1020xr'?",
        ),
        ("combine: []\n", "combine", "[]", "non-empty list of combine presets"),
        (
            "initial_fill: {level_m: [0, true]}\n",
            "initial_fill.level_m",
            "[0, True]",
            "must be a number",
        ),
        ("camera_mount: {pitch_deg: 31}\n", "camera_mount.pitch_deg", "31", "in [0, 30]"),
        ("camera_mount: {tilt_deg: 1}\n", "camera_mount.tilt_deg", "1", "unknown key"),
        ("dust: 5\n", "dust", "5", "expected a mapping of density_per_m3"),
        ("- day\n", "<top level>", "['day']", "expected a mapping"),
    ],
)
def test_bad_spec_is_one_line_naming_file_key_value_allowed(tmp_path, text, key, value, allowed):
    path = spec_file(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_randomize(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {key} = {value}: ")
    assert allowed in message


def test_unreadable_and_invalid_yaml(tmp_path):
    missing = tmp_path / "missing.yaml"
    with pytest.raises(InputError, match=r"^path .*missing\.yaml: cannot read file") as info:
        load_randomize(missing)
    assert info.value.worded({"path": "--randomize"}).startswith(f"--randomize {missing}: ")
    with pytest.raises(InputError, match=r"not valid YAML at line 2, column 1"):
        load_randomize(spec_file(tmp_path, "a: [\n"))


def test_empty_spec_draws_the_scenario(scenario):
    spec = parse_randomize({})
    frame = draw(spec, scenario, resolve_presets(spec, scenario), frame_rng(0, 0))
    s = apply(spec, scenario, resolve_presets(spec, scenario), frame)
    assert dataclasses.replace(s, dust=scenario.dust, lighting=scenario.lighting) == scenario
    assert s.lighting == scenario.lighting
    assert s.dust == scenario.dust


def test_draws_stay_in_range_and_repeat_per_frame_stream(tmp_path, scenario):
    spec = load_randomize(spec_file(tmp_path, FULL))
    presets = resolve_presets(spec, scenario)
    assert sorted(presets.cart) == ["brandt_1020xr", "parker_1348"]
    assert presets.cart["brandt_1020xr"].name == "Brandt 1020XR"
    carts, lights = set(), set()
    for k in range(40):
        frame = draw(spec, scenario, presets, frame_rng(7, k))
        assert frame == draw(spec, scenario, presets, frame_rng(7, k)), f"frame {k}"
        s = apply(spec, scenario, presets, frame)
        assert 10.0 <= s.lighting.sun_azimuth_deg <= 20.0
        assert s.lighting.sun_elevation_deg == 30.0
        assert 100.0 <= s.dust.density_per_m3 <= 200.0
        assert s.combine.name == "John Deere S790"
        assert s.initial_fill.kind == "level"
        assert 0.2 <= s.initial_fill.level_m <= 0.4
        for cam, base in zip(s.cameras, scenario.cameras, strict=True):
            assert 5 <= cam.imaging.dust.count <= 7
            assert 0.1 <= cam.imaging.dust.size_mm <= 0.2
            assert 1 <= cam.imaging.rain.count <= 3
            assert abs(cam.mount.pitch_deg - base.mount.pitch_deg) <= 2.0
            assert np.all(np.abs(np.subtract(cam.mount.xyz_m, base.mount.xyz_m)) <= 0.01)
            assert cam.mount.yaw_deg == base.mount.yaw_deg  # not jittered
        carts.add(s.cart.name)
        lights.add(s.lighting.kind)
    assert carts == {"Parker 1348", "Brandt 1020XR"}
    assert lights == {"day", "night"}
    assert draw(spec, scenario, presets, frame_rng(7, 0)) != draw(
        spec, scenario, presets, frame_rng(7, 1)
    )


def test_fixed_value_is_used_exactly(scenario):
    spec = parse_randomize({"dust": {"density_per_m3": 250}})
    frame = draw(spec, scenario, resolve_presets(spec, scenario), frame_rng(0, 3))
    assert frame.dust.density_per_m3 == 250.0
