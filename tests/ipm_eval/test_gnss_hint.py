"""The cart pose a real IPM receives (ipm_eval/loop/sensing.py ``gnss_cart_hint``): the
GNSS pair's relative position and the tractor's heading (Eq. 5.1-5.4), the cart where the
aligned layout puts it — the truth, within the receivers' noise, on level ground with
the cart aligned; off by the cart's swing when it swings on its hitch."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

import scenes
from ipm_eval.loop.sensing import gnss_boot_x, gnss_cart_hint
from scenes.field import ArticulationSpec
from scenes.gnss import HEADING_SIGMA_RAD, RTK_SIGMA_M, GnssPair


def _yaw(T: np.ndarray) -> float:
    return math.atan2(float(T[1, 0]), float(T[0, 0]))


def _hints(s: scenes.Scenario, times: np.ndarray) -> list[tuple[np.ndarray, scenes.WorldState]]:
    timeline = scenes.Timeline(s)
    gnss = GnssPair(np.random.default_rng(3))
    out = []
    for t in times:
        world = timeline.world_at(float(t))
        gnss_boot_x(gnss, float(t), world, s)
        out.append((gnss_cart_hint(gnss, float(t), world, s), world))
    return out


def test_on_level_ground_the_hint_is_the_cart_within_the_receivers_noise() -> None:
    s = dataclasses.replace(scenes.load_scenario("scenario_a"), duration_s=20.0)
    # Two receivers' noise, and the tractor's heading error over the antenna-to-cart arm.
    reach = 5.0 * (
        math.sqrt(2.0) * RTK_SIGMA_M + HEADING_SIGMA_RAD * s.tractor.antenna_to_cart_centre_m
    )
    for hint, world in _hints(s, np.arange(1.0, 20.0, 1.0)):
        assert np.allclose(hint[2, :3], [0.0, 0.0, 1.0])
        assert abs(hint[2, 3] - world.T_world_cart[2, 3]) < 1e-12
        assert np.linalg.norm(hint[:2, 3] - world.T_world_cart[:2, 3]) < reach
        assert abs(_yaw(hint) - _yaw(world.T_world_cart)) < 5.0 * HEADING_SIGMA_RAD


def test_the_hint_does_not_see_the_cart_swing_on_its_hitch() -> None:
    """With the tractor weaving, the hint's yaw follows the tractor's, not the cart's:
    the difference to the truth is the articulation angle, within the heading noise."""
    s = dataclasses.replace(
        scenes.load_scenario("scenario_a"),
        duration_s=60.0,
        articulation=ArticulationSpec(enabled=True, weave_m=0.5, weave_wavelength_m=30.0, seed=2),
    )
    swings = []
    for hint, world in _hints(s, np.arange(5.0, 60.0, 2.5)):
        swing = _yaw(world.T_world_cart) - _yaw(world.T_world_tractor)
        assert abs(_yaw(hint) - _yaw(world.T_world_tractor)) < 5.0 * HEADING_SIGMA_RAD
        assert abs((_yaw(world.T_world_cart) - _yaw(hint)) - swing) < 5.0 * HEADING_SIGMA_RAD
        swings.append(abs(swing))
    assert max(swings) > 10.0 * HEADING_SIGMA_RAD  # the swing is there to be missed
