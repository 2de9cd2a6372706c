"""Registry contract: a scenario with each vehicle, grain and lighting preset renders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from grainsim.render_job import camera_in_world
from render import Label, Rasterizer, build_scene
from scenes import load_scenario, preset_names
from scenes.scenario import PRESET_SECTIONS

PRESETS = [(section, name) for section in PRESET_SECTIONS for name in preset_names(section)]


@pytest.mark.parametrize(("section", "name"), PRESETS)
def test_preset_scene_renders_with_the_cart_in_view(
    tmp_path: Path, section: str, name: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(f"{section}: {name}\n", encoding="utf-8")
    scenario = load_scenario(path)
    world = scenario.world_at(5.0)
    spec = scenario.camera("chase")
    camera = camera_in_world(spec, world)
    small = camera.__class__.from_hfov(160, 90, spec.hfov_deg, camera.T_world_cam)
    scene = build_scene(world, [small])
    images = Rasterizer().render(world, small, ("rgb", "depth", "labels"), scene=scene)
    labels, depth, rgb = images["labels"], images["depth"], images["rgb"]
    assert np.any(labels == Label.CART), "the cart is not in the chase camera's view"
    np.testing.assert_array_equal(labels == Label.SKY, np.isnan(depth))
    assert np.all(np.isfinite(rgb))
    assert np.all(rgb >= 0.0)
