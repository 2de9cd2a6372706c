"""The field world's per-tick step, made cheaper, gives the same bits: the closed loop of
``field_dust`` with ground-truth perception pinned (series, final grain, every tick's
poses and dust plume), the one-call field state against its public pieces, the scalar
terrain height against the array one, and the plume's one-part moment match against the
general one.

Run as a script (``.venv/bin/python tests/ipm_eval/test_field_loop_pinned.py``) it runs
the pinned loop and prints its digests in the form of :data:`PINNED`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from typing import Any

import numpy as np
import pytest

from ipm_eval.loop.closed_loop import ClosedLoop
from ipm_eval.perception.sources import make_perception
from scenes import field_kernel as kernel
from scenes import load_scenario
from scenes.field import (
    ArticulationSpec,
    Field,
    Terrain,
    TerrainSpec,
    VibrationMode,
    VibrationSpec,
    cart_yaw_rate,
)
from scenes.plume import _one_part_moments, _Pending, _pour_moments

#: Seconds of ``field_dust`` the pinned loop runs (chosen: 100 ticks, the auger pouring
#: and the plume releasing puffs throughout, well under a second of looping).
PINNED_DURATION_S = 20.0

#: The series columns the pin covers: the loop's plant, control and scoring columns as
#: they were when pinned (columns added later are left out, so that adding one does not
#: move the pin).
PINNED_SERIES_COLUMNS = (
    "t_s",
    "boot_x_m",
    "boot_x_measured_m",
    "desired_x_m",
    "commanded_x_m",
    "auger_on",
    "reason",
    "row",
    "status",
    "mae_camera_m",
    "mae_model_only_m",
    "mae_fusion_m",
    "in_cart_bu",
    "spilled_bu",
)

#: sha256 digests of the ``field_dust`` ground-truth loop over :data:`PINNED_DURATION_S`
#: (:func:`loop_digests`), as the loop gave them before the field's per-tick step was
#: made cheaper. When an output change is deliberate, regenerate them by running this file.
PINNED = {
    "series": "0ccb1ffc443f58fbae5cc0e8af26b33b93ac36aaaa20bb4b392a96b412486512",
    "truth": "b8e8e0c6f5a686a84dcd25b8ce127ee7e3c990772795079280dcd2be662b8e69",
    "grain": "128354b72d8f0300a7bcad111a39a71d689ae765bb88ba360d203c4c69126e13",
    "world": "fbe84a8bb03657065bb43cb5e92e30154a0ad0be8321b5cb408a74da6c6a33f2",
}


class _WorldDigest:
    """A recorder that hashes every tick's poses, pour point, impact and dust plume."""

    def __init__(self) -> None:
        self.sha = hashlib.sha256()
        self.last: Any = None

    def log_tick(self, t_s: float, world: Any, obs: Any, estimate: Any, frame: Any) -> None:
        self.last = world
        for a in (
            world.T_world_combine,
            world.T_world_tractor,
            world.T_world_cart,
            world.auger_pivot_world_m,
            world.boot_world_m,
        ):
            self.sha.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        self.sha.update(repr((world.impact_xy_m, world.motion.pour_cart_m)).encode())
        plume = world.plume
        for a in plume.airborne_puffs(t_s):
            self.sha.update(np.ascontiguousarray(a).tobytes())
        counts = (plume.emitted(t_s), plume.settled(t_s), plume.left(t_s), plume.puff_count)
        self.sha.update(repr(counts).encode())


def loop_digests() -> dict[str, str]:
    """Run ``field_dust`` with ground-truth perception for :data:`PINNED_DURATION_S`; the
    sha256 of its series (``json.dumps(series, sort_keys=True)`` over
    :data:`PINNED_SERIES_COLUMNS`), of its final IPM truth
    profile, of the final grain heightmap (heights and mask) and of every tick's world."""
    s = dataclasses.replace(load_scenario("field_dust"), duration_s=PINNED_DURATION_S)
    recorder = _WorldDigest()
    loop = ClosedLoop(
        s, make_perception("ground_truth", s), recorder=recorder, perception_name="ground_truth"
    )
    result = loop.run()
    grain = recorder.last.grain
    series = {name: result.series[name] for name in PINNED_SERIES_COLUMNS}
    return {
        "series": hashlib.sha256(json.dumps(series, sort_keys=True).encode()).hexdigest(),
        "truth": hashlib.sha256(
            np.ascontiguousarray(result.profiles["truth"]).tobytes()
        ).hexdigest(),
        "grain": hashlib.sha256(grain.z.tobytes() + grain.valid.tobytes()).hexdigest(),
        "world": recorder.sha.hexdigest(),
    }


def test_field_dust_ground_truth_loop_is_pinned() -> None:
    assert loop_digests() == PINNED


def _bits(value: object) -> bytes:
    return np.asarray(value, dtype=np.float64).tobytes()


@pytest.mark.parametrize("variant", ["field_dust", "rough_hillside", "rigid_hitch", "still"])
def test_one_call_field_state_is_its_public_pieces(variant: str) -> None:
    s = load_scenario("field_dust")
    if variant == "rough_hillside":
        terrain = TerrainSpec(
            roughness_m=0.5, correlation_length_m=2.0, seed=7, slope_deg=12.0, slope_azimuth_deg=200
        )
        modes = (VibrationMode(3.0, 60.0, "lateral"), VibrationMode(1.0, 0.1, "vertical"))
        s = dataclasses.replace(s, terrain=terrain, vibration=VibrationSpec(modes=modes, seed=4))
    elif variant == "rigid_hitch":
        s = dataclasses.replace(s, articulation=ArticulationSpec())
    elif variant == "still":
        s = dataclasses.replace(s, vibration=VibrationSpec())
    field = Field(s)
    rng = np.random.default_rng(11)
    for _ in range(40):
        t = float(rng.uniform(-1.0, s.duration_s + 1.0))
        combine_xy = (s.ground_speed_mps * t, 0.0)
        tractor_xy = (combine_xy[0] + float(rng.uniform(-3.0, 3.0)), float(rng.uniform(5.0, 8.0)))
        boot, pivot = rng.uniform(-2.0, 8.0, 3), rng.uniform(-2.0, 4.0, 3)
        auger_on = bool(rng.integers(2))
        poses = field.poses(t, combine_xy, boot, pivot, tractor_xy, auger_on)
        travelled = s.ground_speed_mps * t
        lateral_m, tractor_yaw = field.weave(travelled)
        cart_yaw = field.cart_yaw(travelled) if s.articulation.enabled else tractor_yaw
        assert _bits(poses.tractor_yaw_rad) == _bits(tractor_yaw)
        assert _bits(poses.cart_yaw_rad) == _bits(cart_yaw)
        rate = 0.0
        if s.articulation.enabled:
            rate = cart_yaw_rate(s.ground_speed_mps, field.hitch_length_m, tractor_yaw, cart_yaw)
        assert _bits(poses.cart_yaw_rate_rad_s) == _bits(rate)
        t_ = field.terrain
        assert t_ is not None
        rest, points, ok = kernel.field_poses(
            t_.kx,
            t_.ky,
            t_.phase,
            t_.amp,
            field._combine_contacts,
            field._tractor_contacts,
            field._cart_wheels,
            field._cart_eye,
            field._drawbar_tractor,
            np.array(combine_xy),
            np.array((tractor_xy[0], tractor_xy[1] + lateral_m)),
            tractor_yaw,
            cart_yaw,
            boot,
            pivot,
        )
        assert ok
        assert _bits(poses.T_world_combine) == _bits(rest[0])
        assert _bits(poses.T_world_tractor) == _bits(rest[1])
        assert _bits(poses.T_world_cart) == _bits(rest[2])
        assert _bits(poses.auger_pivot_world_m) == _bits(points[1])
        assert _bits(poses.boot_cart_m) == _bits(points[2])
        expected_boot = points[0]
        if auger_on and s.vibration.modes:
            vertical, lateral = field.vibration_angles(t)
            up = np.ascontiguousarray(rest[0][:3, 2])
            expected_boot = kernel.swing(points[1], points[0], up, vertical, lateral)
        assert _bits(poses.boot_world_m) == _bits(expected_boot)


def test_height_at_one_point_is_the_array_height() -> None:
    rng = np.random.default_rng(5)
    for seed in range(4):
        spec = TerrainSpec(
            roughness_m=0.3, correlation_length_m=3.0, seed=seed, slope_deg=5.0 * seed
        )
        terrain = Terrain.from_spec(spec)
        x, y = rng.uniform(-500.0, 500.0, 50), rng.uniform(-50.0, 50.0, 50)
        many = terrain.height(x, y)
        one = [terrain.height_at(a, b) for a, b in zip(x, y, strict=True)]
        assert _bits(one) == _bits(many)


def test_one_part_moment_match_is_the_general_one() -> None:
    s = load_scenario("field_dust")
    rng = np.random.default_rng(9)
    specs = [
        s.rising_dust,
        dataclasses.replace(s.rising_dust, wind_mps=(0.0, 0.0), settling_mps=0.0),
        dataclasses.replace(s.rising_dust, diffusivity_m2_s=0.0, wind_mps=(-40.0, 0.0)),
    ]
    for spec in specs:
        for _ in range(200):
            point = rng.uniform(-200.0, 200.0, 3)
            # Signed zeros and a pour landing after the release (age clipped to 0).
            point[rng.random(3) < 0.2] = -0.0
            release = float(rng.uniform(0.2, 100.0))
            land = release + float(rng.choice([-rng.uniform(0.0, 3.0), 0.0, 1.0]))
            ground = float(rng.choice([rng.uniform(-2.0, 2.0), 0.0, -0.0]))
            pend = _Pending(3, [float(rng.uniform(1e-3, 1e6))], [land], [point], [0.5], [ground])
            c1, v1, g1 = _one_part_moments(spec, release, pend)
            c2, v2, g2 = _pour_moments(spec, release, pend)
            assert c1.dtype == c2.dtype
            assert c1.shape == c2.shape
            assert _bits(c1) == _bits(c2)
            assert _bits(v1) == _bits(v2)
            assert _bits(g1) == _bits(g2)
            assert math.isfinite(v1)


if __name__ == "__main__":
    print("PINNED = {")
    for key, digest in loop_digests().items():
        print(f'    "{key}": "{digest}",')
    print("}")
