"""Scenario files: composition, presets, and one-line errors naming file, key and value."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from scenes import FloorSpec, ScenarioError, load_scenario, preset_names
from scenes.constants import BUSHEL_M3
from scenes.scenario import PRESET_SECTIONS


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_default_scenario_is_the_seed_reference_unload():
    s = load_scenario("default")
    assert (s.cart.length_m, s.cart.width_m) == (8.5, 3.5)  # seed 3.1.3
    assert s.combine.boot_height_m == 3.85
    assert (s.combine.exit_speed_lateral_mps, s.combine.exit_speed_down_mps) == (1.5, 2.0)
    assert s.combine.max_flow_bu_s == 3.8
    assert s.grain.angle_of_repose_deg == 23.0
    assert s.grain.bulk_density_kg_m3 == 721.0
    assert (s.fill.cell_m, s.fill.dt_s) == (0.085, 0.2)
    assert s.duration_s == 384.0
    assert s.unload.flow_bu_s == 3.8
    assert s.tractor.machine_sync_plant == "ivt3"
    assert dataclasses.is_dataclass(s)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "x"  # type: ignore[misc]


def test_flat_box_cart_from_the_issue(tmp_path):
    path = write(tmp_path, "cart: {length_m: 8.5, width_m: 3.5, depth_m: 2.0, floor: flat}\n")
    s = load_scenario(path)
    assert s.cart.floor == FloorSpec(kind="flat")
    assert (s.cart.length_m, s.cart.width_m, s.cart.depth_m) == (8.5, 3.5, 2.0)
    # Sections the file does not name come from the default scenario.
    default = load_scenario("default")
    assert s.combine == default.combine
    assert s.grain == default.grain
    assert s.unload == default.unload
    # The floor really is flat: the fill model's floor is zero everywhere.
    assert float(np.max(np.abs(s.fill_model().floor.z))) == 0.0


def test_preset_with_overrides_and_untouched_fields(tmp_path):
    path = write(tmp_path, "cart: {preset: brandt_1020xr, depth_m: 2.2}\ngrain: soybeans\n")
    s = load_scenario(path)
    brandt = load_scenario(write(tmp_path, "cart: brandt_1020xr\n", "b.yaml")).cart
    assert s.cart == dataclasses.replace(brandt, depth_m=2.2)
    assert s.grain.name == "soybeans"
    assert s.grain.angle_of_repose_deg == 25.0


def test_extends_chain(tmp_path):
    write(tmp_path, "grain: wheat\nseed: 7\n", "base.yaml")
    path = write(tmp_path, "extends: base.yaml\nseed: 9\n")
    s = load_scenario(path)
    assert (s.grain.name, s.seed) == ("wheat", 9)


def test_circular_extends_is_an_error(tmp_path):
    write(tmp_path, "extends: b.yaml\n", "a.yaml")
    write(tmp_path, "extends: a.yaml\n", "b.yaml")
    with pytest.raises(ScenarioError, match="circular"):
        load_scenario(tmp_path / "a.yaml")


@pytest.mark.parametrize(
    ("text", "key", "fragment"),
    [
        ("cart: {length_m: -3}\n", "cart.length_m = -3", "[0.5, 30] m"),
        ("cart: {lenght_m: 3}\n", "cart.lenght_m = 3", "did you mean 'length_m'"),
        ("cart: brandt_1020x\n", "cart = 'brandt_1020x'", "did you mean 'brandt_1020xr'"),
        ("grain: {angle_of_repose_deg: 95}\n", "grain.angle_of_repose_deg = 95", "[1, 89] deg"),
        ("grain: {angle_of_repose_deg: .nan}\n", "grain.angle_of_repose_deg = nan", "finite"),
        ("cart: {floor: {kind: bowl}}\n", "cart.floor.kind = 'bowl'", "flat, hopper"),
        ("seed: 1.5\n", "seed = 1.5", "integer"),
        ("seed: true\n", "seed = True", "number"),
        ("fill: {dt_s: 0}\n", "fill.dt_s = 0", "[0.001, 10] s"),
        ("unload: {waypoints: [[0, 1], [5]]}\n", "unload.waypoints[1] = [5]", "2 values"),
        ("unload: {waypoints: [[5, 1], [0, 2]]}\n", "unload", "non-decreasing"),
        ("dwell: 3\n", "dwell = 3", "unknown key"),
        ("cart: 3\n", "cart = 3", "mapping"),
        ("terrain: {roughnes_m: 0.1}\n", "terrain.roughnes_m", "did you mean 'roughness_m'"),
        ("terrain: {roughness_m: 0.6}\n", "terrain.roughness_m = 0.6", "[0, 0.5] m"),
        ("terrain: {slope_deg: -1.0}\n", "terrain.slope_deg = -1", "[0, 15] deg"),
        ("articulation: {enabled: 1}\n", "articulation.enabled = 1", "true or false"),
        ("articulation: {weave_m: 4.0}\n", "articulation.weave_m = 4", "[0, 3] m"),
        (
            "vibration: {modes: [{amplitude_deg: 0.2, frequency_hz: 100.0}]}\n",
            "vibration.modes[0].frequency_hz = 100",
            "[0.1, 60] Hz",
        ),
        ("vibration: {modes: [{axis: up}]}\n", "vibration.modes[0].axis = 'up'", "vertical"),
        (
            "vibration: {modes: [" + ", ".join(["{amplitude_deg: 0.1}"] * 17) + "]}\n",
            "vibration.modes = '17 modes'",
            "at most 16 modes",
        ),
        ("rising_dust: {emision_per_m3: 1.0}\n", "rising_dust.emision_per_m3", "did you mean"),
        (
            "cameras: [{name: ipm, imaging: {motion_blur: {method: smear}}}]\n",
            "cameras[0].imaging.motion_blur.method = 'smear'",
            "off, subframes, velocity",
        ),
    ],
)
def test_bad_values_name_file_key_value_and_allowed(tmp_path, text, key, fragment):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path)), message
    assert key in message, message
    assert fragment in message, message


def test_error_in_a_preset_names_the_preset_file_when_it_set_the_value(tmp_path):
    # The override is fine; the message for a bad override names the user's file.
    path = write(tmp_path, "cart: {preset: parker_1348, width_m: 99}\n")
    with pytest.raises(ScenarioError, match=r"s\.yaml: cart\.width_m = 99"):
        load_scenario(path)


def test_yaml_syntax_error_names_line(tmp_path):
    path = write(tmp_path, "cart: [1, 2\n")
    with pytest.raises(ScenarioError, match=r"not valid YAML at line 2"):
        load_scenario(path)


def test_missing_file_and_unknown_preset(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")
    with pytest.raises(ScenarioError, match="did you mean 'default'"):
        load_scenario("defualt")


def test_initial_fill_level_and_heightmap(tmp_path):
    s = load_scenario(write(tmp_path, "initial_fill: {kind: level, level_m: 0.5}\n"))
    model = s.fill_model()
    floor = model.floor
    expected = np.sum(np.maximum(0.5 - floor.z.astype(np.float64), 0.0)) * model.cell_m**2
    assert math.isclose(model.grain_volume_m3, expected, rel_tol=1e-6)

    z = np.full((10, 4), 0.7, dtype=np.float32)
    np.savez(tmp_path / "hm.npz", z=z, origin_xy_m=[-3.825, -1.3125], cell_xy_m=[0.85, 0.875])
    s = load_scenario(
        write(tmp_path, "cart: {floor: flat}\ninitial_fill: {kind: heightmap, path: hm.npz}\n")
    )
    model = s.fill_model()
    # The file covers the spec's 8.5 m x 3.5 m; the model tiles round(L/d) x round(W/d) cells.
    modelled_area = model.nx * model.cell_m * model.ny * model.cell_m
    assert math.isclose(model.grain_volume_m3, 0.7 * modelled_area, rel_tol=1e-6)


def test_initial_fill_unreadable_heightmap_is_refused_when_loading(tmp_path):
    with pytest.raises(ScenarioError, match=r"s\.yaml: initial_fill\.path = 'missing\.npz'"):
        load_scenario(write(tmp_path, "initial_fill: {kind: heightmap, path: missing.npz}\n"))


def test_heightmap_removed_after_loading_is_a_scenario_error(tmp_path):
    z = np.full((10, 4), 0.7, dtype=np.float32)
    np.savez(tmp_path / "hm.npz", z=z, origin_xy_m=[-3.825, -1.3125], cell_xy_m=[0.85, 0.875])
    s = load_scenario(write(tmp_path, "initial_fill: {kind: heightmap, path: hm.npz}\n"))
    (tmp_path / "hm.npz").unlink()
    with pytest.raises(ScenarioError, match=r"initial_fill\.path = 'hm\.npz': no such file"):
        s.fill_model()


ALL_SPEC_PRESETS = [
    (section, name) for section in PRESET_SECTIONS for name in preset_names(section)
]


@pytest.mark.parametrize(("section", "name"), ALL_SPEC_PRESETS)
def test_every_spec_preset_loads_and_pours(tmp_path, section, name):
    """Registry contract: each preset validates, and a scenario using it runs a few steps
    of the fill model with its mass balance intact."""
    s = load_scenario(write(tmp_path, f"{section}: {name}\n"))
    model = s.fill_model()
    flow = s.combine.max_flow_m3s
    for k in range(10):
        model.step((0.0, -1.0, s.cart.depth_m + 2.0), flow, 0.5)
        poured = flow * 0.5 * (k + 1)
        assert math.isclose(model.poured_m3, poured, rel_tol=1e-12)
        assert math.isclose(model.grain_volume_m3 + model.spilled_m3, poured, rel_tol=1e-9)


@pytest.mark.parametrize("name", preset_names())
def test_every_scenario_preset_loads(name):
    s = load_scenario(name)
    assert s.source.endswith(f"{name}.yaml")
    assert s.duration_s > 0


@pytest.mark.parametrize("name", preset_names("cart"))
def test_cart_presets_hold_their_capacity_class(tmp_path, name):
    """Chosen interiors hold their designated class: struck volume within 15 %."""
    cart = load_scenario(write(tmp_path, f"cart: {name}\n")).cart
    x, y = np.meshgrid(
        np.linspace(-cart.length_m / 2, cart.length_m / 2, 401),
        np.linspace(-cart.width_m / 2, cart.width_m / 2, 201),
        indexing="ij",
    )
    struck_m3 = float(np.mean(cart.depth_m - cart.floor_z(x, y))) * cart.length_m * cart.width_m
    assert abs(struck_m3 / BUSHEL_M3 / cart.capacity_bu - 1.0) < 0.15, struck_m3 / BUSHEL_M3


def test_source_is_not_a_file_key(tmp_path) -> None:
    """``source`` records where a scenario came from; a file cannot set it."""
    import pytest

    from scenes import ScenarioError, load_scenario

    path = tmp_path / "s.yaml"
    path.write_text("extends: default\nsource: elsewhere.yaml\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"source = 'elsewhere\.yaml': unknown key"):
        load_scenario(path)
    assert load_scenario("default").source.endswith("default.yaml")


EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
#: Example files that are not scenarios, and the option that reads each.
EXAMPLES_NOT_SCENARIOS = {"mounts.yaml": "placement --mounts", "randomize.yaml": "--randomize"}


@pytest.mark.parametrize(
    "name",
    sorted(p.name for p in EXAMPLES.glob("*.yaml") if p.name not in EXAMPLES_NOT_SCENARIOS),
)
def test_every_example_scenario_loads(name: str) -> None:
    s = load_scenario(EXAMPLES / name)
    assert s.source == str(EXAMPLES / name)
    assert set(EXAMPLES_NOT_SCENARIOS) <= {p.name for p in EXAMPLES.glob("*.yaml")}


def test_extends_path_is_relative_to_the_file_naming_it_never_the_cwd(tmp_path, monkeypatch):
    (tmp_path / "sub").mkdir()
    write(tmp_path, "seed: 1\n", "base.yaml")  # a decoy in the working folder
    write(tmp_path / "sub", "seed: 2\n", "base.yaml")
    path = write(tmp_path / "sub", "extends: base.yaml\n")
    monkeypatch.chdir(tmp_path)
    assert load_scenario(path).seed == 2
    assert load_scenario(Path("sub") / "s.yaml").seed == 2
    # Preset names still name presets, from any file.
    s = load_scenario(write(tmp_path / "sub", "extends: scenario_a\n", "a.yaml"))
    assert s.cart == load_scenario("scenario_a").cart
