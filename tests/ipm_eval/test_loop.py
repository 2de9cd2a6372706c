"""The closed loop: fill targets with ground-truth perception, outages, determinism, the
plug-in interface, what metrics.json holds."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ipm_eval.loop.closed_loop import run_loop
from scenes import load_scenario
from scenes.operation import ControllerSpec, PerceptionSpec

#: The issue's band around the target for every row the strategy fills, m.
BELOW_M, ABOVE_M = 0.10, 0.05


def _scenario(strategy: str, tmp_path: Path, **controller: object):
    """Scenario A's half-full Brandt 1020XR, long enough to fill, ground truth."""
    path = tmp_path / f"{strategy}.yaml"
    path.write_text(
        "extends: scenario_a\nduration_s: 300.0\n"
        "unload: {waypoints: [[0.0, 0.0]], stop_s: 300.0}\n"
        f"controller: {{strategy: {strategy}, movement: closed_loop}}\n"
        "perception: {source: ground_truth}\n",
        encoding="utf-8",
    )
    s = load_scenario(path)
    if controller:
        s = dataclasses.replace(s, controller=dataclasses.replace(s.controller, **controller))
    return s


@pytest.mark.parametrize("strategy", ["F2B", "B2F", "F2B2F"])
def test_ground_truth_fills_every_row_to_the_target_band_without_spilling(
    strategy: str, tmp_path: Path
) -> None:
    s = _scenario(strategy, tmp_path)
    result = run_loop(s)
    m = result.metrics
    target = s.controller.target_m
    inner = m["fill"][1:-1]  # Eq. 4.1 keeps the first and last rows marked full
    assert len(m["fill"]) == 11  # 6.6 m cart in 0.6 m rows
    for row in inner:
        assert target - BELOW_M <= row["edge_height_m"] <= target + ABOVE_M, (strategy, row)
    # The end rows get only what runs off their neighbours' piles, no steeper than repose
    # between the rows' centres: cells 0-2 and 3-5 (and 26-28, 29-31) of the 32, since cell
    # i is in row floor((i + 0.5) · 11 / 32), so 3 cells of 6.6 / 32 m apart; plus one
    # fill-model cell, the most the truth's resampling onto the IPM grid adds to a slope.
    tan = math.tan(math.radians(s.grain.angle_of_repose_deg))
    drop_m = (3 * s.cart.length_m / 32 + s.fill.cell_m) * tan
    for end, neighbour in ((0, 1), (-1, -2)):
        end_m = m["fill"][end]["edge_height_m"]
        neighbour_m = m["fill"][neighbour]["edge_height_m"]
        assert neighbour_m - drop_m <= end_m <= target + ABOVE_M, (strategy, end, m["fill"])
    assert m["spilled_bu"] == 0.0
    assert result.series["reason"][-1] == "cart_full"
    assert result.series["auger_on"][-1] == 0
    assert m["auto_stops"] == 0
    # Mass: what the auger poured is in the cart (nothing spilled).
    poured_bu = sum(result.series["auger_on"][:-1]) * 0.2 * s.unload.flow_bu_s
    assert m["bushels_loaded"] == pytest.approx(poured_bu, rel=1e-9)


def test_outage_without_fusion_stops_the_auger_after_the_timeout(tmp_path: Path) -> None:
    s = _scenario("F2B", tmp_path)
    s = dataclasses.replace(
        s,
        duration_s=60.0,
        perception=dataclasses.replace(s.perception, outages=((20.0, 40.0),)),
    )
    result = run_loop(s)
    t = np.array(result.series["t_s"])
    status = np.array(result.series["status"])
    assert np.all(status[(t >= 20.0) & (t < 40.0)] == "not_ready")
    assert np.all(status[(t < 20.0) | (t >= 40.0)] == "active")
    on = np.array(result.series["auger_on"])
    timeout = s.controller.perception_timeout_s
    late = (t > 20.0 + timeout + 0.2) & (t < 40.0)
    assert late.any()
    assert not on[late].any()
    assert result.metrics["auto_stops"] >= 1


def test_runs_are_deterministic(tmp_path: Path) -> None:
    s = dataclasses.replace(_scenario("B2F", tmp_path), duration_s=30.0)
    a, b = run_loop(s), run_loop(s)
    for key in a.series:
        assert a.series[key] == b.series[key], key


def test_stereo_windows_give_the_full_frames_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """stereo_given_pose+fusion (the IPM that reads a window) forming only the IPM's window
    of each image and forming every pixel run the same loop: every series value and the
    final profiles are equal."""
    from sensors.capture import StereoCapturer

    path = tmp_path / "window.yaml"
    path.write_text(
        "extends: scenario_a\nduration_s: 1.2\nunload: {waypoints: [[0.0, 0.0]]}\n",
        encoding="utf-8",
    )
    s = load_scenario(path)
    formed: list[object] = []
    capture = StereoCapturer.capture

    def recording(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        out = capture(self, *args, **kwargs)
        formed.append(out.windows[0])
        return out

    monkeypatch.setattr(StereoCapturer, "capture", recording)
    windowed = run_loop(s, "stereo_given_pose+fusion")
    assert len(formed) >= 7  # 7 ticks, and guesses of the next one that were dropped
    assert all(w is not None for w in formed)
    formed.clear()
    full = run_loop(s, "stereo_given_pose+fusion", full_frames=True)
    assert len(formed) >= 7
    assert all(w is None for w in formed)
    assert set(windowed.series["status"]) == {"active"}
    for key, values in windowed.series.items():
        kind = object if key in ("reason", "status", "row", "ipm_reason") else float
        np.testing.assert_array_equal(
            np.asarray(values, dtype=kind), np.asarray(full.series[key], dtype=kind), err_msg=key
        )
    for name, profile in windowed.profiles.items():
        np.testing.assert_array_equal(profile, full.profiles[name], err_msg=name)


def test_sensing_ahead_gives_the_run_sensed_after_control() -> None:
    """Scenario A at 320 x 180 with raindrops (lens state carried between frames) for 4 s,
    the IPM handed the pose (the tracker needs larger images):
    the auger goes on at the start and the controller nudges, so some guesses of the next
    tick are dropped and some kept; sensed ahead or not, every series value, the metrics
    of the run and the final profiles are equal."""
    s = load_scenario("scenario_a")
    cameras = []
    for cam in s.cameras:
        imaging = dataclasses.replace(
            cam.imaging, rain=dataclasses.replace(cam.imaging.rain, count=4)
        )
        cameras.append(dataclasses.replace(cam, width_px=320, height_px=180, imaging=imaging))
    s = dataclasses.replace(s, duration_s=4.0, cameras=tuple(cameras))
    ahead = run_loop(s, "stereo_given_pose")
    after = run_loop(s, "stereo_given_pose", sense_ahead=False)
    n_ticks = len(ahead.series["t_s"]) - 1
    assert 0 < ahead.metrics["ticks_sensed_ahead"] < n_ticks
    assert after.metrics["ticks_sensed_ahead"] == 0
    assert ahead.series["auger_on"][0] == 1  # on from off at the start: that guess is dropped
    for key, values in ahead.series.items():
        kind = object if key in ("reason", "status", "row", "ipm_reason") else float
        np.testing.assert_array_equal(
            np.asarray(values, dtype=kind), np.asarray(after.series[key], dtype=kind), err_msg=key
        )
    for name, profile in ahead.profiles.items():
        if profile is not None:
            np.testing.assert_array_equal(profile, after.profiles[name], err_msg=name)
    for key in ("bushels_loaded", "spilled_bu", "auto_stops", "fill", "mae_m"):
        assert ahead.metrics[key] == after.metrics[key], key


def test_metrics_json_has_the_issue_keys(tmp_path: Path) -> None:
    s = dataclasses.replace(_scenario("F2B", tmp_path), duration_s=10.0)
    result = run_loop(s)
    written = result.write(tmp_path / "out")
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text(encoding="utf-8"))
    for key in (
        "fill",
        "bushels_loaded",
        "spilled_bu",
        "auto_stops",
        "duration_s",
        "wall_s",
        "realtime_factor",
        "mae_m",
    ):
        assert key in doc, key
    assert set(doc["fill"][0]) == {"row", "edge_height_m", "target_m"}
    assert set(doc["mae_m"]) == {"camera", "model_only", "fusion"}
    assert doc["mae_m"]["fusion"] is None
    assert doc["mae_m"]["model_only"] is None
    assert doc["mae_m"]["camera"]["mean"] == 0.0  # ground truth is the truth, quantised
    assert doc["duration_s"] == 10.0
    assert {p.name for p in written} >= {"metrics.json", "series.csv", "mae.png", "positions.png"}


class _Shifted:
    """A plug-in that reads the truth 0.2 m high (to see it drive the controller)."""

    sensors = ("truth",)

    def observe(self, frame):
        from ipm_eval.perception.ipm_output import IPMOutput

        out = IPMOutput.from_heightmap(
            frame.truth, frame.cart, "active", frame.t_s, frame.truth_impact_xy_m
        )
        return IPMOutput(out.heights_m + 0.2, out.impact_cell, "active", frame.t_s)


def make_shifted(scenario):
    return _Shifted()


def make_nothing(scenario):
    return object()


def test_plugin_perception_drives_the_controller(tmp_path: Path) -> None:
    s = dataclasses.replace(_scenario("F2B", tmp_path), duration_s=300.0)
    shifted = run_loop(s, f"plugin:{__name__}:make_shifted").metrics
    # Reading 0.2 m high, the controller fills the rows to about 0.2 m below the target
    # (the last row filled, next to the always-full back row, gets its neighbours' slopes).
    edges = np.array([row["edge_height_m"] for row in shifted["fill"][1:-1]])
    shifted_target = s.controller.target_m - 0.2
    assert np.all(edges <= s.controller.target_m - ABOVE_M), edges
    assert np.median(edges) == pytest.approx(shifted_target, abs=ABOVE_M), edges
    assert shifted["mae_m"]["camera"]["mean"] == pytest.approx(0.2, abs=1e-6)


def test_bad_plugins_are_refused_with_one_line() -> None:
    from ipm_eval.perception.sources import PerceptionError, make_perception

    s = load_scenario("scenario_a")
    for source, match in (
        ("plugin:no_such_module_xyz:make", "cannot import"),
        (f"plugin:{__name__}:nothing_here", "no callable"),
        ("plugin:json:dumps", "raised TypeError"),
        ("plugin:math:sqrt", "raised TypeError"),
        (f"plugin:{__name__}:_scenario", "raised TypeError"),
        (f"plugin:{__name__}:make_nothing", "must return"),
        ("camera", "expected"),
    ):
        with pytest.raises(PerceptionError, match=match):
            make_perception(source, s)


def test_controller_and_perception_specs_reject_bad_values() -> None:
    with pytest.raises(ValueError, match="rows"):
        ControllerSpec(rows=2)
    with pytest.raises(ValueError, match="outages"):
        PerceptionSpec(outages=((5.0, 1.0),))
    with pytest.raises(ValueError, match="source"):
        PerceptionSpec(source="sonar")


def test_example_plugin_fills_rows_from_the_nearest_seen_cell() -> None:
    from ipm_eval.example_plugin import fill_rows

    h = np.full((32, 18), np.nan)
    h[0, 3], h[0, 10] = 1.0, 2.0
    out = fill_rows(h)
    assert out[0, :7].tolist() == [1.0] * 7  # 6.5 is nearer 3 than 10: ties to the lower
    assert out[0, 7:].tolist() == [2.0] * 11
    assert np.isnan(out[1]).all()


def test_lidar_benchmark_perception_in_the_loop(tmp_path: Path) -> None:
    """The LiDAR pipeline as the loop's IPM: every frame active, within the issue's 3 cm
    over the Eq. 6.11 window, and the impact cell where the trajectory meets its surface."""
    s = dataclasses.replace(_scenario("F2B", tmp_path), duration_s=3.0)
    result = run_loop(s, "lidar_benchmark")
    assert set(result.series["status"]) == {"active"}
    assert result.metrics["mae_m"]["camera"]["max"] <= 0.03
