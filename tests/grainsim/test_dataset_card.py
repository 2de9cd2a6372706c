"""What a dataset states about itself: the ``dataset.json`` fields that rebuild the IPM
grid without the scenario (checked against :meth:`scenes.Heightmap.covering`), each
sensor's noise model, and the card's per-file conventions, each checked against the code
that makes them true."""

from __future__ import annotations

import json

import numpy as np
import pytest

from grainsim.dataset_format import card_files, geometry_record
from scenes import IPM_GRID_SHAPE, Heightmap, load_scenario
from sensors.camera import PinholeCamera


def rebuilt_centres(grid: dict) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres from the stored grid alone: origin + cell · index, checked to lie
    half a cell inside the stored edges."""
    nx, ny = grid["shape"]
    (x0, y0), (dx, dy) = grid["origin_xy_m"], grid["cell_xy_m"]
    x = x0 + dx * np.arange(nx)
    y = y0 + dy * np.arange(ny)
    x_min, x_max, y_min, y_max = grid["extent_m"]
    assert (x[0] - dx / 2, x[-1] + dx / 2) == pytest.approx((x_min, x_max), abs=1e-12)
    assert (y[0] - dy / 2, y[-1] + dy / 2) == pytest.approx((y_min, y_max), abs=1e-12)
    return x, y


@pytest.mark.parametrize("name", ["default", "scenario_a", "examples/quick.yaml"])
def test_the_ipm_grid_rebuilds_from_the_record_alone(name):
    s = load_scenario(name)
    cams = [c for c in s.cameras if c.baseline_m > 0]
    record = json.loads(json.dumps(geometry_record([s.cart], cams, s.lidars)))
    cart = record["carts"][s.cart.name]
    x, y = rebuilt_centres(cart["ipm_grid"])
    want = Heightmap.covering(s.cart.length_m, s.cart.width_m, IPM_GRID_SHAPE)
    want_x, want_y = want.cell_centres()
    np.testing.assert_array_equal(x, want_x)
    np.testing.assert_array_equal(y, want_y)
    grid = Heightmap.covering(cart["interior_length_m"], cart["interior_width_m"], (32, 18))
    np.testing.assert_array_equal(grid.cell_centres()[0], want_x)
    assert cart["rim_z_m"] == s.cart.rim_z_m == s.cart.depth_m
    assert cart["wall_thickness_m"] == s.cart.wall_thickness_m
    assert cart["ipm_grid"]["extent_m"][0] == -s.cart.length_m / 2
    assert cart["ipm_grid"]["extent_m"][2] == -s.cart.width_m / 2


def test_the_record_holds_every_cart_a_frame_may_have_and_each_sensors_noise():
    s = load_scenario("examples/quick.yaml")
    other = load_scenario("default").cart
    record = geometry_record([s.cart, other], [s.camera("ipm")], s.lidars)
    assert sorted(record["carts"]) == sorted({s.cart.name, other.name})
    noise = record["noise"]
    assert noise["ipm"]["shot_noise"] == s.camera("ipm").imaging.noise.shot_noise == "hybrid"
    assert noise["ipm"]["read_noise_e"] == s.camera("ipm").imaging.noise.read_noise_e
    (lidar,) = s.lidars
    assert noise[lidar.name]["range_noise_m"] > 0
    assert set(noise[lidar.name]) == {"range_noise_m", "range_noise_per_m", "dropout"}


def test_the_card_states_each_convention_the_code_implements():
    text = "\n".join(card_files(["ipm"], ["benchmark"]))
    for phrase in (
        "row-major",
        "`T_world_X` maps X coordinates to world coordinates",
        "OpenCV's",
        "cx = (W − 1)/2",
        "not the range to the camera centre",
        "centre of cell (0, 0)",
        "z = 0 at the lowest floor point",
        "near rim (nearest the combine) is the −y rim",
        "label uses the image legend",
        "ignore raindrops and lens dirt",
        "`ipm`",
        "`benchmark`",
    ):
        assert phrase in text, phrase
    assert "grainsim.dataset_job" not in text
    cam = PinholeCamera.from_hfov(96, 64, 90.0, np.eye(4))
    assert (cam.cx, cam.cy) == ((96 - 1) / 2, (64 - 1) / 2)
