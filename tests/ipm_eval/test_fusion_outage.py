"""Seed section 6.3.3 in the closed loop: the ``fusion_outage`` preset (F2B top-off, the
camera lost from 34 s to 54 s, the initial flow estimate 15 % high), run with the stereo
IPM at the preset's 1280 × 720 with fusion, and without fusion up to 45 s (past the
perception-loss timeout). At 640 × 360 the camera's own error (3-5 cm) is too large for
fusion to beat the model-only predictor: measured 3.57 cm against 2.93 cm."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ipm_eval.loop.closed_loop import run_loop
from scenes import load_scenario

pytestmark = pytest.mark.slow

#: The run without fusion stops here: 11 s into the outage (timeout 5 s).
STEREO_ONLY_DURATION_S = 45.0


@pytest.fixture(scope="module")
def runs() -> dict:
    s = load_scenario("fusion_outage")
    assert s.camera("ipm").width_px == 1280
    short = dataclasses.replace(s, duration_s=STEREO_ONLY_DURATION_S)
    return {"stereo+fusion": run_loop(s, "stereo+fusion"), "stereo": run_loop(short, "stereo")}


def test_fusion_beats_camera_only_and_model_only_over_the_run(runs: dict) -> None:
    mae = runs["stereo+fusion"].metrics["mae_m"]
    assert mae["fusion"]["mean"] < mae["camera"]["mean"], mae
    assert mae["fusion"]["mean"] < mae["model_only"]["mean"], mae


def test_fusion_rides_through_the_outage_where_the_camera_alone_stops(runs: dict) -> None:
    assert runs["stereo+fusion"].metrics["auto_stops"] == 0
    assert runs["stereo"].metrics["auto_stops"] >= 1
    t = np.array(runs["stereo"].series["t_s"])
    on = np.array(runs["stereo"].series["auger_on"])
    # Without fusion the auger is off from the 5 s timeout on, while the outage lasts.
    late = (t > 34.0 + 5.0 + 0.2) & (t < 54.0)
    assert late.any()
    assert not on[late].any()


def test_model_only_error_at_least_doubles_within_20_s(runs: dict) -> None:
    """Section 6.3.2: the model alone, started from a 15 % high flow estimate, drifts."""
    series = runs["stereo+fusion"].series
    t = np.array(series["t_s"])
    e = np.array(series["mae_model_only_m"], dtype=float)
    # From some time in the first half of the run with at least 1 cm of error, the error
    # reaches twice that within the next 20 s.
    growth = [
        np.nanmax(e[(t >= t[i]) & (t <= t[i] + 20.0)]) / e[i]
        for i in range(len(t))
        if t[i] <= 0.5 * t[-1] and np.isfinite(e[i]) and e[i] >= 0.01
    ]
    assert growth
    assert max(growth) >= 2.0, max(growth)
