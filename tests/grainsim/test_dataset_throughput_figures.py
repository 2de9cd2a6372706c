"""The dataset benchmark's throughput figures against hand-computed values: frames in
units of the machine yardstick, and the share of a frame outside capture and scan."""

from __future__ import annotations

import pytest

from benchmark.dataset import STAGES, outside_share, yardstick_units


def test_yardstick_units_match_hand_computed_values() -> None:
    # 1 worker at 2.5 frames/s is 400 ms a frame; over an SGBM of 160 ms that is 2.5 units.
    # 2 workers at 4 frames/s give each worker 2 frames/s, 500 ms a frame: 3.125 units. A
    # missing factor 2, a swapped key or ms taken for s gives another value.
    got = yardstick_units({"fps_1_worker": 2.5, "fps_2_workers": 4.0}, 160.0)
    assert got == {
        "units_per_frame_1_worker": pytest.approx(2.5, rel=1e-12),
        "units_per_frame_2_workers": pytest.approx(3.125, rel=1e-12),
    }


@pytest.mark.parametrize("sgbm_ms", [0.0, -1.0, float("nan"), float("inf")])
def test_yardstick_units_refuse_a_yardstick_that_took_no_time(sgbm_ms: float) -> None:
    with pytest.raises(ValueError, match="SGBM time"):
        yardstick_units({"fps_1_worker": 1.0, "fps_2_workers": 2.0}, sgbm_ms)


def test_outside_share_matches_hand_computed_values() -> None:
    # 100 + 50 + 30 = 180 ms outside of 1000 ms: 0.18.
    stages = {"scene_build": 100.0, "capture": 600.0, "scan": 220.0, "write": 50.0, "other": 30.0}
    assert set(stages) == set(STAGES)
    assert outside_share(stages) == pytest.approx(0.18, rel=1e-12)


def test_outside_share_refuses_a_frame_that_took_no_time() -> None:
    with pytest.raises(ValueError, match="take some time"):
        outside_share(dict.fromkeys(STAGES, 0.0))
