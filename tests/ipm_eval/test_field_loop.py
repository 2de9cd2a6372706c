"""The closed loop in the field world: the plant pours where the boot truly is over a
swinging, tilting cart; sensing ahead and copying the plant keep the run the same; the
controller's GNSS sees only the tractor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ipm_eval.loop.closed_loop import ClosedLoop, run_loop
from ipm_eval.perception.sources import GroundTruthPerception
from scenes import load_scenario
from scenes.field import ArticulationSpec, TerrainSpec, VibrationMode, VibrationSpec
from sensors.capture import sized

QUICK_FIELD = dataclasses.replace(
    load_scenario("scenario_a"),
    duration_s=6.0,
    terrain=TerrainSpec(roughness_m=0.3, correlation_length_m=3.0, seed=3),
    articulation=ArticulationSpec(enabled=True, weave_m=1.5, weave_wavelength_m=20.0, seed=2),
    vibration=VibrationSpec(modes=(VibrationMode(0.5, 3.0),)),
)


def _small(s):  # type: ignore[no-untyped-def]
    return dataclasses.replace(s, cameras=tuple(sized(c, 96, 64) for c in s.cameras))


def test_the_plant_pours_at_the_boots_true_place_over_the_cart() -> None:
    field = run_loop(QUICK_FIELD, "ground_truth")
    clean = run_loop(
        dataclasses.replace(
            QUICK_FIELD,
            terrain=TerrainSpec(),
            articulation=ArticulationSpec(),
            vibration=VibrationSpec(),
        ),
        "ground_truth",
    )
    # Where the plant pours (boot_x_m) moves with the field; Machine Sync's commands and the
    # GNSS measurement see the tractor only.
    fx = np.array(field.series["boot_x_m"])
    cx = np.array(clean.series["boot_x_m"])
    assert np.max(np.abs(fx - cx)) > 1e-3
    # Every bushel the auger poured is in the cart or spilled: the field moves where the
    # grain goes, not how much (each tick's auger state runs until the next tick).
    period = 1.0 / QUICK_FIELD.perception.rate_hz
    for run in (field, clean):
        on = np.array(run.series["auger_on"][:-1], dtype=float)
        poured = QUICK_FIELD.unload.flow_bu_s * period * on.sum()
        total = run.series["in_cart_bu"][-1] + run.series["spilled_bu"][-1]
        assert total - run.series["in_cart_bu"][0] == pytest.approx(poured, abs=1e-6)


class _TruthWithCameras(GroundTruthPerception):
    """The truth, with the stereo pair rendered beside it (so the loop senses ahead)."""

    sensors = ("truth", "stereo")


@pytest.mark.slow
def test_sensing_ahead_gives_the_same_field_run() -> None:
    s = _small(QUICK_FIELD)
    ahead = ClosedLoop(s, _TruthWithCameras(), sense_ahead=True).run()
    after = ClosedLoop(s, _TruthWithCameras(), sense_ahead=False).run()
    assert sum(ahead.series["auger_on"]) > 10
    assert ahead.series == after.series
    # The grain itself (the plant's copy carries where the boot truly pours).
    np.testing.assert_array_equal(ahead.profiles["truth"], after.profiles["truth"])
    assert ahead.metrics["ticks_sensed_ahead"] > 0


def test_a_field_run_is_deterministic() -> None:
    a = run_loop(QUICK_FIELD, "ground_truth")
    b = run_loop(QUICK_FIELD, "ground_truth")
    assert a.series == b.series
