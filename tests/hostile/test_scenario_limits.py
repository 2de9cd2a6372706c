"""The limits that refuse hostile scenario files leave ordinary ones alone: each limit
lets its boundary value through and refuses the next, and YAML's anchors, aliases and
merge keys in ordinary use still load."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scenes import AugerPath, CameraSpec, LidarMountSpec, ScenarioError, load_scenario
from scenes.scenario import (
    FLOOR_TOLERANCE_M,
    HEAP_MARGIN_M,
    MAX_EXTENDS_CHAIN,
    MAX_FILL_CELLS,
    MAX_FILL_STEPS,
    MAX_NESTING_DEPTH,
    MAX_SCENARIO_BYTES,
    MIN_FILL_DT_S,
)
from scenes.specs import SpecError
from scenes.world import MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE_PX


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def load_text(folder: Path, text: str):
    return load_scenario(write(folder, "s.yaml", text))


def test_camera_pixels_up_to_4k_uhd_load_and_one_row_more_is_refused(tmp_path: Path) -> None:
    side = MAX_IMAGE_SIDE_PX
    rows = MAX_IMAGE_PIXELS // side
    for width, height in ((3840, 2160), (side, rows)):
        text = f"cameras:\n  - {{name: c, width_px: {width}, height_px: {height}}}\n"
        assert load_text(tmp_path, text).cameras[0].width_px == width
    text = f"cameras:\n  - {{name: c, width_px: {side}, height_px: {rows + 1}}}\n"
    with pytest.raises(ScenarioError, match=r"cameras\[0\] \(c\): width_px × height_px"):
        load_text(tmp_path, text)


@pytest.mark.parametrize("name", ["a", "A-b_9", "_x", "x" * 64, "ipm-left_2"])
def test_identifier_names_load(tmp_path: Path, name: str) -> None:
    s = load_text(tmp_path, f"cameras:\n  - name: {name}\nlidars:\n  - name: {name}\n")
    # A camera and a LiDAR may share a name: the rule is per list.
    assert (s.cameras[0].name, s.lidars[0].name) == (name, name)


@pytest.mark.parametrize("name", ["", "a.b", "a b", "-a", "ä", "x" * 65, "a/b", "a\\b"])
def test_specs_refuse_other_names_when_built_in_code(name: str) -> None:
    with pytest.raises(SpecError, match=r"name = .*1-64 characters"):
        CameraSpec(name=name)
    with pytest.raises(ValueError, match=r"name = .*1-64 characters"):
        LidarMountSpec(name=name)


def test_auger_path_refuses_a_start_after_its_stop_when_built_in_code() -> None:
    assert AugerPath(start_s=5.0, stop_s=5.0).flow_m3s(5.0) == 0.0
    with pytest.raises(SpecError, match=r"start_s = 6\.0: must not be after stop_s = 5 s"):
        AugerPath(start_s=6.0, stop_s=5.0)


def test_fill_steps_up_to_the_limit_load(tmp_path: Path) -> None:
    duration = MAX_FILL_STEPS * MIN_FILL_DT_S
    s = load_text(tmp_path, f"duration_s: {duration!r}\nfill: {{dt_s: {MIN_FILL_DT_S!r}}}\n")
    assert s.duration_s / s.fill.dt_s == MAX_FILL_STEPS
    with pytest.raises(ScenarioError, match=r"fill\.dt_s = 0\.001: .* fill steps: at most"):
        load_text(tmp_path, f"duration_s: {duration + 0.01!r}\nfill: {{dt_s: 0.001}}\n")


def test_too_many_steps_name_the_file_that_set_the_newer_value(tmp_path: Path) -> None:
    write(tmp_path, "base.yaml", "fill: {dt_s: 0.001}\n")
    path = write(tmp_path, "s.yaml", "extends: base.yaml\nduration_s: 100000\n")
    with pytest.raises(ScenarioError, match=r"^.*/s\.yaml: fill\.dt_s = 0\.001: "):
        load_scenario(path)


def test_a_level_fill_up_to_the_rim_loads(tmp_path: Path) -> None:
    s = load_text(tmp_path, "cart: brandt_1020xr\ninitial_fill: {kind: level, level_m: 1.7}\n")
    assert s.initial_fill.level_m == s.cart.rim_z_m
    with pytest.raises(ScenarioError, match=r"initial_fill\.level_m = 1\.701: above the"):
        load_text(tmp_path, "cart: brandt_1020xr\ninitial_fill: {kind: level, level_m: 1.701}\n")


def _heightmap(folder: Path, z: np.ndarray) -> Path:
    np.savez(folder / "hm.npz", z=z, origin_xy_m=[-3.825, -1.3125], cell_xy_m=[0.85, 0.875])
    return write(folder, "s.yaml", "initial_fill: {kind: heightmap, path: hm.npz}\n")


def test_heightmap_within_floor_tolerance_and_heap_margin_loads_and_fills(tmp_path: Path) -> None:
    rim = 1.85  # the default cart, Parker 1348
    z = np.full((10, 4), 0.7)
    z[0, 0] = -FLOOR_TOLERANCE_M
    z[1, 1] = rim + HEAP_MARGIN_M
    z[2, 2] = np.nan  # a cell without a value takes the floor
    s = load_scenario(_heightmap(tmp_path, z))
    assert s.fill_model().grain_volume_m3 > 0.0
    z[1, 1] = rim + HEAP_MARGIN_M + 0.01
    with pytest.raises(ScenarioError, match=r"heights up to 3\.36 m; at most 3\.35 m"):
        load_scenario(_heightmap(tmp_path, z))
    z[1, 1] = 0.7
    z[0, 0] = -2 * FLOOR_TOLERANCE_M
    with pytest.raises(ScenarioError, match=r"heights down to -0\.02 m"):
        load_scenario(_heightmap(tmp_path, z))


def _nested(levels: int) -> str:
    """A ``description`` whose value nests lists so that its innermost value is at
    ``levels`` (the document is level 1, ``description``'s value level 2)."""
    inner = levels - 2
    return "description: " + "[" * inner + "1" + "]" * inner + "\n"


def test_nesting_up_to_the_limit_is_read_and_one_level_more_refused(tmp_path: Path) -> None:
    # At the limit the YAML is read and the schema speaks: a description is a string.
    with pytest.raises(ScenarioError, match=r"description = \[\[.*must be a string"):
        load_text(tmp_path, _nested(MAX_NESTING_DEPTH))
    with pytest.raises(ScenarioError, match=r"nested deeper than 32 levels"):
        load_text(tmp_path, _nested(MAX_NESTING_DEPTH + 1))


def test_extends_chain_up_to_the_limit_loads(tmp_path: Path) -> None:
    # The chain ends in the default preset, which counts as one of its files.
    n = MAX_EXTENDS_CHAIN - 1
    for i in range(n - 1):
        write(tmp_path, f"c{i}.yaml", f"extends: c{i + 1}.yaml\n")
    write(tmp_path, f"c{n - 1}.yaml", "seed: 11\n")
    assert load_scenario(tmp_path / "c0.yaml").seed == 11
    write(tmp_path, f"c{n - 1}.yaml", f"extends: c{n}.yaml\n")
    write(tmp_path, f"c{n}.yaml", "seed: 12\n")
    with pytest.raises(ScenarioError, match=r"longer than 16 files"):
        load_scenario(tmp_path / "c0.yaml")


def test_anchors_aliases_and_merge_keys_in_ordinary_use_load(tmp_path: Path) -> None:
    text = (
        "cameras:\n"
        "  - &cam {name: left, width_px: 640, height_px: 360, hfov_deg: 90.0}\n"
        "  - {<<: *cam, name: right}\n"
        "  - <<: *cam\n"
        "    name: top\n"
        "    width_px: 320\n"
    )
    s = load_text(tmp_path, text)
    assert [(c.name, c.width_px, c.height_px) for c in s.cameras] == [
        ("left", 640, 360),
        ("right", 640, 360),
        ("top", 320, 360),
    ]


def test_the_byte_limit_counts_the_files_a_scenario_extends(tmp_path: Path) -> None:
    over = write(tmp_path, "over.yaml", "#" * MAX_SCENARIO_BYTES + "\n")
    with pytest.raises(ScenarioError, match=r"over\.yaml: larger than 262,144 bytes"):
        load_scenario(over)
    # Fits alone, but not with the default preset it extends.
    alone = write(tmp_path, "alone.yaml", "#" * (MAX_SCENARIO_BYTES - 100) + "\n")
    with pytest.raises(ScenarioError, match=r"alone\.yaml: the scenario and the files it"):
        load_scenario(alone)


def test_crlf_files_load_as_their_lf_twins(tmp_path: Path) -> None:
    text = "seed: 4\ndescription: |\n  two\n  lines\ncart: {depth_m: 2.0}\n"
    lf = load_scenario(write(tmp_path, "lf.yaml", text))
    crlf = load_scenario(write(tmp_path, "crlf.yaml", text.replace("\n", "\r\n")))
    assert (crlf.seed, crlf.description, crlf.cart) == (lf.seed, lf.description, lf.cart)


def test_the_finest_cell_in_the_default_cart_loads_and_a_bigger_grid_is_refused(
    tmp_path: Path,
) -> None:
    """5 mm cells in the default 8.5 × 3.5 m cart: 2404 × 1404 = 3,375,216 cells with the
    ground ring, within the limit; the same cells in a 12 m cart pass it."""
    from scenes.fill_model import GrainFillModel, grid_size

    s = load_text(tmp_path, "fill: {cell_m: 0.005}\n")
    nx, ny, ring = grid_size(s.cart.length_m, s.cart.width_m, s.fill.cell_m)
    assert (nx + 2 * ring, ny + 2 * ring) == (2404, 1404)
    assert (nx + 2 * ring) * (ny + 2 * ring) <= MAX_FILL_CELLS
    model = GrainFillModel(s.cart, s.grain, cell_m=s.fill.cell_m)
    assert (model.nx, model.ny) == (nx, ny)
    with pytest.raises(ScenarioError, match=r"fill\.cell_m = 0\.005: a 12 × 3\.5 m .* 4,000,000"):
        load_text(tmp_path, "fill: {cell_m: 0.005}\ncart: {length_m: 12.0}\n")
