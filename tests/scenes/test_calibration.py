"""The scenario's calibration error: its section in scenario files, the seeded offset it
draws per part (exact angle and length, the streams it draws from), and the world with
the auger at rest that a mount's calibration describes."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from scenes import ScenarioError, load_scenario
from scenes.calibration import (
    CALIBRATED_PARTS,
    DEFAULT_ROTATION_DEG,
    DEFAULT_TRANSLATION_M,
    CalibrationErrorSpec,
    calibration_offset,
    world_at_rest,
)
from scenes.field import Field
from scenes.field_kernel import swing

#: A short default unload with the auger shaking in a vertical and a lateral mode.
SHAKING = """\
duration_s: 2.0
vibration:
  modes:
    - {amplitude_deg: 0.8, frequency_hz: 3.0, axis: vertical}
    - {amplitude_deg: 0.5, frequency_hz: 7.0, axis: lateral}
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _angle_rad(R: np.ndarray) -> float:
    """The rotation angle of ``R``, well conditioned at every angle: atan2 of the sine
    (half the norm of R's skew part) and the cosine ((trace − 1)/2)."""
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return math.atan2(0.5 * float(np.linalg.norm(skew)), 0.5 * (float(np.trace(R)) - 1.0))


def _draws(seed: int, index: int) -> tuple[np.ndarray, np.ndarray]:
    """The axis and direction of part ``index`` drawn again from the stream the design
    notes give: two standard-normal triples of SeedSequence(seed, spawn_key=(5, index))."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(5, index)))
    a, d = rng.standard_normal(3), rng.standard_normal(3)
    return a / np.linalg.norm(a), d / np.linalg.norm(d)


# -- the scenario section -------------------------------------------------------------------


def test_default_error_is_the_documented_small_one():
    s = load_scenario("default")
    assert s.calibration_error == CalibrationErrorSpec(0.2, 0.01)
    assert (DEFAULT_ROTATION_DEG, DEFAULT_TRANSLATION_M) == (0.2, 0.01)
    assert not s.calibration_error.zero
    assert CalibrationErrorSpec(0.0, 0.0).zero


def test_section_is_read_and_the_other_key_keeps_its_default(tmp_path):
    s = load_scenario(write(tmp_path, "calibration_error: {rotation_deg: 1.5}\n"))
    assert s.calibration_error == CalibrationErrorSpec(1.5, DEFAULT_TRANSLATION_M)
    s = load_scenario(write(tmp_path, "calibration_error: {rotation_deg: 0, translation_m: 1}\n"))
    assert s.calibration_error == CalibrationErrorSpec(0.0, 1.0)
    assert s.calibration_error.zero is False
    assert isinstance(s.calibration_error.translation_m, float)


@pytest.mark.parametrize(
    ("text", "key", "fragment"),
    [
        ("calibration_error: {rotation_deg: 10.5}\n", "calibration_error.rotation_deg = 10.5",
         "[0, 10] deg"),
        ("calibration_error: {rotation_deg: -0.1}\n", "calibration_error.rotation_deg = -0.1",
         "[0, 10] deg"),
        ("calibration_error: {translation_m: 1.01}\n", "calibration_error.translation_m = 1.01",
         "[0, 1] m"),
        ("calibration_error: {translation_m: .nan}\n", "calibration_error.translation_m = nan",
         "finite"),
        ("calibration_error: {rotation_deg: '0.2'}\n", "calibration_error.rotation_deg = '0.2'",
         "must be a number"),
        ("calibration_error: {rotaton_deg: 0.2}\n", "calibration_error.rotaton_deg",
         "did you mean 'rotation_deg'"),
        ("calibration_error: 0.2\n", "calibration_error = 0.2", "mapping"),
    ],
)  # fmt: skip
def test_bad_values_name_file_key_value_and_allowed(tmp_path, text, key, fragment):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path)), message
    assert key in message, message
    assert fragment in message, message


# -- the offset -----------------------------------------------------------------------------


@pytest.mark.parametrize("part", CALIBRATED_PARTS)
@pytest.mark.parametrize(
    ("rotation_deg", "translation_m"), [(0.2, 0.01), (10.0, 1.0), (1e-9, 1e-12), (7.3, 0.0)]
)
@pytest.mark.parametrize("seed", [0, 3, 2**63 - 1])
def test_offset_is_rigid_with_the_exact_angle_and_length_along_the_drawn_axes(
    part, rotation_deg, translation_m, seed
):
    E = calibration_offset(CalibrationErrorSpec(rotation_deg, translation_m), seed, part)
    assert E.shape == (4, 4)
    assert E.dtype == np.float64
    assert np.isfinite(E).all()
    assert E[3].tolist() == [0.0, 0.0, 0.0, 1.0]
    R, t = E[:3, :3], E[:3, 3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0.0, atol=1e-15)
    assert np.linalg.det(R) > 0.0
    assert _angle_rad(R) == pytest.approx(math.radians(rotation_deg), rel=1e-12, abs=1e-18)
    assert float(np.linalg.norm(t)) == pytest.approx(translation_m, rel=1e-15, abs=0.0)
    axis, direction = _draws(seed, CALIBRATED_PARTS.index(part))
    # The rotation's axis is the drawn one (R fixes it), the translation along the other.
    np.testing.assert_allclose(R @ axis, axis, rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(t, translation_m * direction, rtol=0.0, atol=1e-16)
    if rotation_deg > 0.0:
        skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        np.testing.assert_allclose(skew / np.linalg.norm(skew), axis, rtol=0.0, atol=1e-6)


@pytest.mark.parametrize("part", CALIBRATED_PARTS)
def test_zero_error_is_exactly_the_identity(part):
    E = calibration_offset(CalibrationErrorSpec(0.0, 0.0), 5, part)
    assert E.tobytes() == np.eye(4).tobytes()
    # A zero rotation with a translation keeps the rotation block exactly the identity.
    E = calibration_offset(CalibrationErrorSpec(0.0, 0.5), 5, part)
    assert E[:3, :3].tobytes() == np.eye(3).tobytes()


def test_same_inputs_same_bytes_and_independent_draws():
    spec = CalibrationErrorSpec(0.2, 0.01)
    a = calibration_offset(spec, 11, "stereo")
    assert calibration_offset(spec, 11, "stereo").tobytes() == a.tobytes()
    lidar = calibration_offset(spec, 11, "lidar")
    other_seed = calibration_offset(spec, 12, "stereo")
    assert not np.allclose(a, lidar)
    assert not np.allclose(a, other_seed)
    # The draws do not depend on the sizes: the same axis and direction at every size.
    big = calibration_offset(CalibrationErrorSpec(4.0, 0.5), 11, "stereo")
    np.testing.assert_allclose(big[:3, 3] / 0.5, a[:3, 3] / 0.01, rtol=0.0, atol=1e-15)


@pytest.mark.parametrize(
    ("spec", "seed", "part", "message"),
    [
        (CalibrationErrorSpec(float("nan"), 0.0), 0, "stereo",
         r"^calibration_error\.rotation_deg must be a finite number in \[0, 10\] deg, got nan$"),
        (CalibrationErrorSpec(0.2, 2.0), 0, "stereo",
         r"^calibration_error\.translation_m must be a finite number in \[0, 1\] m, got 2\.0$"),
        (CalibrationErrorSpec(0.2, 0.01), 0, "camera",
         r"^part must be one of 'stereo', 'lidar', got 'camera'$"),
        (CalibrationErrorSpec(0.2, 0.01), -1, "lidar",
         r"^seed must be a non-negative integer, got -1$"),
        (CalibrationErrorSpec(0.2, 0.01), 1.5, "lidar",
         r"^seed must be a non-negative integer, got 1\.5$"),
    ],
)  # fmt: skip
def test_bad_input_is_one_clear_line(spec, seed, part, message):
    with pytest.raises(ValueError, match=message):
        calibration_offset(spec, seed, part)


# -- the auger at rest ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def shaking(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("calibration") / "shaking.yaml"
    path.write_text(SHAKING, encoding="utf-8")
    return load_scenario(path)


def test_a_world_that_does_not_swing_is_returned_as_it_is(shaking):
    still = load_scenario("default")
    still = dataclasses.replace(still, duration_s=2.0)
    world = still.world_at(1.0)
    assert world.auger_on
    assert world_at_rest(world) is world
    off = dataclasses.replace(shaking, unload=dataclasses.replace(shaking.unload, start_s=1.5))
    world = off.world_at(1.0)
    assert not world.auger_on
    assert world_at_rest(world) is world


@pytest.mark.parametrize("t_s", [0.4, 1.3])
def test_rest_world_takes_out_the_swing_and_nothing_else(shaking, t_s):
    world = shaking.world_at(t_s)
    rest = world_at_rest(world)
    assert world.auger_on
    # The boot at rest is the field's boot over the cart without the swing.
    pour = np.asarray(world.motion.pour_cart_m)
    T = world.T_world_cart
    np.testing.assert_allclose(rest.boot_world_m, T[:3, :3] @ pour + T[:3, 3], atol=1e-12)
    # Swinging it by the field's angles about the pivot gives the true boot.
    vertical, lateral = Field(shaking).vibration_angles(t_s)
    assert math.hypot(vertical, lateral) > math.radians(0.1)
    up = np.ascontiguousarray(world.T_world_combine[:3, 2])
    swung = swing(world.auger_pivot_world_m, rest.boot_world_m, up, vertical, lateral)
    np.testing.assert_allclose(swung, world.boot_world_m, rtol=0.0, atol=1e-12)
    assert float(np.linalg.norm(rest.boot_world_m - world.boot_world_m)) > 1e-3
    for name in ("T_world_combine", "T_world_tractor", "T_world_cart", "auger_pivot_world_m"):
        assert getattr(rest, name).tobytes() == getattr(world, name).tobytes(), name
    assert (rest.t_s, rest.flow_m3s, rest.grain, rest.motion) == (
        world.t_s,
        world.flow_m3s,
        world.grain,
        world.motion,
    )
