"""The reference IPM that tracks the cart itself (ipm_eval/perception/tracking_ipm.py),
on a rendered day frame of the default unload on its own IPM mount: from a hint 1 m and
10° off it acquires the rim, the pose it believes is within the issue's 2 cm and 0.5°,
and its heights stay within 1 cm MAE of the truth-fed IPM on the same frame; a hint the
rim cannot be found from is ``cart_lost``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipm_eval.perception.stereo_ipm import StereoIPM
from ipm_eval.perception.tracking_ipm import TrackingStereoIPM


def _offset(x: float, y: float, yaw_deg: float) -> np.ndarray:
    a = math.radians(yaw_deg)
    T = np.eye(4)
    T[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    T[:2, 3] = (x, y)
    return T


def _pose_error(T_believed: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(translation m, yaw deg) of the believed cart pose in the true cart's frame."""
    D = np.linalg.inv(T_true) @ T_believed
    return float(np.linalg.norm(D[:3, 3])), abs(math.degrees(math.atan2(D[1, 0], D[0, 0])))


@pytest.fixture(scope="module")
def frame():
    """(world, rig, left, right) of the default unload at 120 s, a pile under the stream."""
    import scenes
    from tests.ipm_eval.test_stereo_ipm import _formed

    scenario = scenes.load_scenario("default")
    return _formed(scenario.world_at(120.0), scenario.camera("ipm"))


def test_acquires_from_a_far_hint_and_measures_as_the_truth_fed_ipm(frame) -> None:
    world, rig, left, right = frame
    truth_fed = StereoIPM().process(left, right, rig, world.T_world_cart, world.cart, 0.0)
    assert truth_fed.status == "active"
    for hint_offset in (_offset(1.0, 0.0, 10.0), _offset(0.0, -1.0, -10.0)):
        ipm = TrackingStereoIPM()
        hint = world.T_world_cart @ hint_offset
        for k in range(2):  # acquire, then track
            tracked = ipm.analyse(left, right, rig, hint, world.cart, 0.2 * k)
            assert tracked.track is not None
            assert tracked.track.state == "track", tracked.track
            assert tracked.T_world_cart is not None
            moved, yaw = _pose_error(tracked.T_world_cart, world.T_world_cart)
            assert moved < 0.02
            assert yaw < 0.5
            out = tracked.result.output
            assert out.status == "active"
            both = out.mask & truth_fed.mask
            assert both.sum() >= 0.9 * truth_fed.mask.sum()
            mae = np.abs(out.heights_m[both] - truth_fed.heights_m[both]).mean()
            assert mae <= 0.01


def test_a_hint_the_rim_cannot_be_found_from_is_cart_lost(frame) -> None:
    world, rig, left, right = frame
    ipm = TrackingStereoIPM()
    hint = world.T_world_cart @ _offset(2.5, 2.0, 35.0)
    tracked = ipm.analyse(left, right, rig, hint, world.cart, 0.0)
    assert tracked.result.reason in ("cart_lost", "out_of_view")
    assert tracked.result.output.status == "not_ready"
    assert tracked.T_world_cart is None
    assert np.all(np.isnan(tracked.result.output.heights_m))


def test_reset_and_time_are_checked(frame) -> None:
    world, rig, left, right = frame
    ipm = TrackingStereoIPM()
    ipm.analyse(left, right, rig, world.T_world_cart, world.cart, 1.0)
    assert ipm.state == "track"
    with pytest.raises(ValueError, match="timestamp_s must increase"):
        ipm.analyse(left, right, rig, world.T_world_cart, world.cart, 1.0)
    ipm.reset()
    assert ipm.state == "acquire"
    ipm.analyse(left, right, rig, world.T_world_cart, world.cart, 0.0)
    with pytest.raises(ValueError, match="finite"):
        ipm.analyse(left, right, rig, np.full((4, 4), np.nan), world.cart, 2.0)


def test_the_stereo_source_never_reads_the_true_pose(frame) -> None:
    """The ``stereo`` source answers the same whatever privileged pose the frame carries
    (the true one, garbage or none): it reads only the hint; it does not ask for the
    pose, and only the ``*_given_pose`` sources do."""
    import scenes
    from ipm_eval.perception.sources import PerceptionFrame, make_perception
    from ipm_eval.perception.stereo_ipm import StreamState
    from sensors.capture import StereoCapture

    world, rig, left, right = frame
    cap = StereoCapture(rig=rig, left=left, right=right, exposure_s=(0.004, 0.004))
    stream = StreamState(world.boot_world_m, world.exit_velocity_cart_mps, False)
    hint = world.T_world_cart @ _offset(0.5, -0.3, 4.0)
    scenario = scenes.load_scenario("default")
    answers = []
    for told in (world.T_world_cart, np.full((4, 4), np.nan), None):
        source = make_perception("stereo", scenario)
        assert "true_cart_pose" not in source.sensors
        frame_in = PerceptionFrame(
            t_s=1.0, cart=world.cart, stream=stream, stereo=cap, hint_T_world_cart=hint,
            privileged_T_world_cart=told,
        )  # fmt: skip
        answers.append(source.observe(frame_in))
    assert answers[0].status == "active"
    for other in answers[1:]:
        np.testing.assert_array_equal(answers[0].heights_m, other.heights_m)
    assert "true_cart_pose" in make_perception("stereo_given_pose", scenario).sensors
    no_hint = PerceptionFrame(t_s=1.0, cart=world.cart, stream=stream, stereo=cap)
    with pytest.raises(ValueError, match="hint_T_world_cart"):
        make_perception("stereo", scenario).observe(no_hint)
    with pytest.raises(ValueError, match="privileged_T_world_cart"):
        make_perception("stereo_given_pose", scenario).observe(no_hint)


def test_grain_heaped_to_the_rim_does_not_pull_the_rim_onto_it() -> None:
    """The default unload at 150 s: grain stands at rim height in a ridge inside the near
    wall and outnumbers the wall top's points. From the true pose and from a hint 1 m and
    10° off the rim is still acquired within 2 cm and 0.5° (a fit led by the points from
    the start is dragged onto the ridge and fails)."""
    import scenes
    from tests.ipm_eval.test_stereo_ipm import _formed

    scenario = scenes.load_scenario("default")
    world, rig, left, right = _formed(scenario.world_at(150.0), scenario.camera("ipm"))
    for hint_offset in (np.eye(4), _offset(1.0, 0.0, 10.0)):
        hint = world.T_world_cart @ hint_offset
        tracked = TrackingStereoIPM().analyse(left, right, rig, hint, world.cart, 0.0)
        assert tracked.T_world_cart is not None, tracked.track
        moved, yaw = _pose_error(tracked.T_world_cart, world.T_world_cart)
        assert moved < 0.02
        assert yaw < 0.5


def test_the_rising_dust_hides_the_rim_and_nothing_else_does() -> None:
    """``field_dust`` after the auger starts (12 and 24 s): with the dust the unload raises
    the IPM loses the cart (``cart_lost``) even from the true pose; the same worlds without
    the dust plume (and the lens dirt it deposits) keep the rim within 2 cm and 0.5°."""
    import dataclasses

    import scenes
    from scenes.world import Timeline
    from sensors.capture import StereoCapturer, frame_rng

    scenario = scenes.load_scenario("field_dust")
    timeline = Timeline(scenario)
    spec = scenario.camera(scenario.perception.camera)
    capturers = {"dust": StereoCapturer(spec), "clean": StereoCapturer(spec)}
    for t in (12.0, 24.0):
        dusty = timeline.world_at(t)
        assert dusty.auger_on
        assert dusty.plume is not None
        for label, world in (("dust", dusty), ("clean", dataclasses.replace(dusty, plume=None))):
            cap = capturers[label].capture(world, frame_rng(scenario.seed, round(10 * t)))
            tracked = TrackingStereoIPM().analyse(
                cap.left, cap.right, cap.rig, world.T_world_cart, world.cart, t
            )
            if label == "dust":
                assert tracked.result.reason == "cart_lost", (t, tracked.track)
                continue
            assert tracked.T_world_cart is not None, (t, tracked.track)
            moved, yaw = _pose_error(tracked.T_world_cart, world.T_world_cart)
            assert moved < 0.02
            assert yaw < 0.5


def test_no_confident_pose_where_the_points_disagree_with_the_edges() -> None:
    """The default unload at 240 s, grain heaped over the rim, day, from its GNSS hint (the
    frame of ``grainsim evaluate-frames default``): the rim's edges fit a cart 0.4 m off,
    and the few wall-top points left (about 70) disagree by 8 cm RMS. The IPM says
    ``cart_lost`` rather than give that pose."""
    import scenes
    from grainsim.evaluation import gnss_hint
    from sensors.capture import StereoCapturer, frame_rng

    scenario = scenes.load_scenario("default")
    world = scenario.world_at(240.0)
    index = 2 * 6  # the third fill state's first condition, day with the auger off
    cap = StereoCapturer(scenario.camera("ipm")).capture(world, frame_rng(scenario.seed, index))
    hint = gnss_hint(scenario, world, index)
    tracked = TrackingStereoIPM().analyse(cap.left, cap.right, cap.rig, hint, world.cart, 240.0)
    assert tracked.track is not None
    if tracked.T_world_cart is not None:
        moved, _ = _pose_error(tracked.T_world_cart, world.T_world_cart)
        assert moved < 0.05, (moved, tracked.track.fit)
    else:
        assert tracked.result.reason == "cart_lost"
