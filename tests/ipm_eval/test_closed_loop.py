"""The steppable closed loop: ``grainsim loop``'s output pinned, the controller's command
after a scripted perception result, an injected controller, fusion as a wrapping
perception, reset and seeds, and a plug-in's factory called once per run.

Run as a script (``.venv/bin/python tests/ipm_eval/test_closed_loop.py``) it runs the
pinned commands and prints their digests in the form of :data:`PINNED_DIGESTS`.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import importlib
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from grainsim import loop_job
from ipm_eval.control.fill_strategy import FillCommand
from ipm_eval.control.unloading import UnloadingCommand
from ipm_eval.fusion.fusing import EstimatingPerception, FusingPerception
from ipm_eval.loop.closed_loop import ClosedLoop, TickRecord, run_loop
from ipm_eval.loop.sense_ahead import SenseAhead
from ipm_eval.perception.ipm_output import IPMOutput
from ipm_eval.perception.sources import (
    GivenPoseStereoPerception,
    GroundTruthPerception,
    PerceptionError,
    StereoPerception,
    make_perception,
)
from scenes import load_scenario
from scenes.constants import BUSHEL_M3

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "examples" / "quick.yaml"

#: Keys of ``metrics.json`` that hold wall-clock times (they differ from run to run).
TIMING_KEYS = ("wall_s", "realtime_factor", "stage_wall_s")

#: sha256 of ``series.csv`` and of ``metrics.json`` without :data:`TIMING_KEYS`
#: (:func:`metrics_digest`) of ``grainsim loop examples/quick.yaml --perception P``. They
#: pin the loop's output as it was when :class:`ClosedLoop` replaced the one-function loop
#: (the same bytes before and after); the stereo pin is of the IPM handed the true pose, as
#: the tracker needs more than the example's 320 × 180 pixels. When an output change is
#: deliberate, regenerate them with ``.venv/bin/python tests/ipm_eval/test_closed_loop.py``.
PINNED_DIGESTS = {
    "ground_truth": (
        "b6ded6a492f9c8ccb1e9d0ba6ac88852bcb9529d70c83d30cb3c77ccd8bb2c57",
        "5c66d093058e472b3944d66df1af8d691430963449776f2234b4fe1c9382f0f5",
    ),
    "stereo_given_pose+fusion": (
        "96db96061686ddcde40c157538eeadd2678c0a102df1650c42a4ae7f98ee7d5a",
        "6f777177a059556f09a11dddd79d9f8c04908434c3b9bcf1a7eec659129b0381",
    ),
}


def grainsim_loop(argv: list[str]) -> int:
    """``grainsim loop ARGV`` in this process, through the command's own parser."""
    parser = argparse.ArgumentParser(prog="grainsim")
    loop_job.add_parser(parser.add_subparsers())
    args = parser.parse_args(["loop", *argv])
    return int(args.func(args))


def metrics_digest(path: Path) -> str:
    """sha256 of ``metrics.json`` without its timing keys, as
    ``json.dumps(..., indent=2, sort_keys=True)``."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    kept = {k: v for k, v in doc.items() if k not in TIMING_KEYS}
    return hashlib.sha256(json.dumps(kept, indent=2, sort_keys=True).encode()).hexdigest()


def output_digests(perception: str, out: Path) -> tuple[str, str]:
    """Run ``grainsim loop examples/quick.yaml`` with ``perception`` into ``out``; the
    digests of its ``series.csv`` and ``metrics.json``."""
    argv = [str(QUICK), "--perception", perception, "--out", str(out), "--quiet"]
    assert grainsim_loop(argv) == 0
    series = hashlib.sha256((out / "series.csv").read_bytes()).hexdigest()
    return series, metrics_digest(out / "metrics.json")


def _scenario(duration_s: float, **controller: Any):
    """Scenario A (half-full Brandt 1020XR, the boot over the back row, B2F) with
    ground-truth perception for ``duration_s``."""
    s = load_scenario("scenario_a")
    s = dataclasses.replace(
        s,
        duration_s=duration_s,
        perception=dataclasses.replace(s.perception, source="ground_truth"),
    )
    if controller:
        s = dataclasses.replace(s, controller=dataclasses.replace(s.controller, **controller))
    return s


def _records(loop: ClosedLoop) -> list[TickRecord]:
    records = [loop.reset()]
    while not loop.done:
        records.append(loop.step())
    return records


@pytest.mark.parametrize("perception", list(PINNED_DIGESTS))
def test_grainsim_loop_output_is_pinned(perception: str, tmp_path: Path) -> None:
    assert output_digests(perception, tmp_path / "out") == PINNED_DIGESTS[perception]


class _LostAt:
    """The truth until ``t_lost_s``, then ``not_ready`` for good."""

    sensors = ("truth",)

    def __init__(self, t_lost_s: float) -> None:
        self.t_lost_s = t_lost_s

    def observe(self, frame: Any) -> IPMOutput:
        if frame.t_s >= self.t_lost_s - 1e-9:
            return IPMOutput.not_ready(frame.t_s)
        return frame.truth_ipm  # type: ignore[no-any-return]


def test_auger_stops_exactly_when_perception_has_been_lost_past_the_timeout() -> None:
    """FillController: without fusion the auger is off with ``perception_lost`` once
    t − t_last_ok > perception_timeout_s, and not before. The last active message is at
    9.8 s and the timeout 5.1 s, so tick 75 (15.0 s, 5.2 s after) is the first stopped
    one and tick 74 (14.8 s, 5.0 s after) still pours; the plant gets no grain after."""
    s = _scenario(17.0, perception_timeout_s=5.1)
    loop = ClosedLoop(s, _LostAt(10.0))
    records = _records(loop)
    assert [r.k for r in records] == list(range(loop.ticks))
    assert loop.ticks == 86
    k_stop = 75
    assert records[49].status == "active"
    assert all(r.status == "not_ready" for r in records[50:])
    assert all(r.reason != "perception_lost" for r in records[:k_stop])
    assert records[k_stop - 1].auger_on
    for r in records[k_stop:]:
        assert not r.auger_on, r
        assert r.reason == "perception_lost", r
    bushels = [r.in_cart_bu for r in records]
    assert bushels[k_stop] > bushels[k_stop - 1]  # poured over 14.8-15.0 s
    assert all(b == bushels[k_stop] for b in bushels[k_stop:])
    assert loop.result().metrics["auto_stops"] == 1


class _AugerOff:
    """An injected controller: the auger always off, the boot left where it is; every
    call kept."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1
        self.calls.clear()

    def update(
        self,
        t_s: float,
        heights_m: np.ndarray | None,
        perception_ok: bool,
        boot_x_measured_m: float,
        impact_cell: tuple[int, int] | None,
        heights_from_fusion: bool,
    ) -> UnloadingCommand:
        kept = None if heights_m is None else np.array(heights_m)
        self.calls.append(
            (t_s, kept, perception_ok, boot_x_measured_m, impact_cell, heights_from_fusion)
        )
        fill = FillCommand(
            auger_on=False,
            desired_x_cart_m=boot_x_measured_m,
            row=None,
            rows_full=(),
            row_heights_m=(),
            phase=1,
            extrapolated=False,
            reason="held",
        )
        return UnloadingCommand(fill)


def test_an_injected_controller_gets_what_the_loop_knows_and_drives_the_plant() -> None:
    s = _scenario(6.0)
    controller = _AugerOff()
    loop = ClosedLoop(s, GroundTruthPerception(), controller)
    records = _records(loop)
    assert controller.resets == 1
    assert len(controller.calls) == len(records) == loop.ticks == 31
    for r, (t, heights, ok, boot_x, cell, from_fusion) in zip(
        records, controller.calls, strict=True
    ):
        assert t == r.t_s
        np.testing.assert_array_equal(heights, r.observation.heights_m)
        assert ok is True
        assert boot_x == r.boot_x_measured_m
        assert cell == r.observation.impact_cell
        assert from_fusion is False
        assert r.reason == "held"
        assert not r.auger_on
        assert math.isnan(r.commanded_x_m)
    initial_bu = s.fill_model().grain_volume_m3 / BUSHEL_M3
    assert all(r.in_cart_bu == initial_bu for r in records)
    result = loop.result()
    assert result.metrics["bushels_loaded"] == 0.0
    assert set(result.series["auger_on"]) == {0}


def test_the_controller_gets_the_fusion_estimate_through_an_outage() -> None:
    """Fusion wraps the perception: from the first active frame on the controller gets
    the estimate as its heights (``heights_from_fusion``), also inside an outage, where
    the loop gives the estimators the ``not_ready`` message."""
    s = _scenario(4.0)
    s = dataclasses.replace(s, perception=dataclasses.replace(s.perception, outages=((2.0, 3.0),)))
    fusing = FusingPerception.from_scenario(GroundTruthPerception(), s)
    assert isinstance(fusing, EstimatingPerception)
    controller = _AugerOff()
    loop = ClosedLoop(s, fusing, controller)
    assert loop.fuses
    estimates = []
    records = [loop.reset()]
    estimates.append(fusing.estimate)
    while not loop.done:
        records.append(loop.step())
        estimates.append(fusing.estimate)
    assert [r.status for r in records].count("not_ready") == 5  # 2.0-2.8 s
    for r, est, call in zip(records, estimates, controller.calls, strict=True):
        assert est is not None
        assert est.t_s == r.t_s
        _, heights, ok, _, _, from_fusion = call
        assert from_fusion is True
        assert ok is True
        np.testing.assert_array_equal(heights, est.heights_m)
        assert math.isfinite(r.mae_fusion_m)
        assert math.isfinite(r.mae_model_only_m)
    assert loop.result().metrics["mae_m"]["fusion"] is not None


def test_stepping_is_the_run_and_reset_starts_it_again() -> None:
    s = _scenario(8.0)
    loop = ClosedLoop(s, make_perception("ground_truth", s))
    with pytest.raises(RuntimeError, match="reset"):
        loop.step()
    stepped = [r.series_row() for r in _records(loop)]
    with pytest.raises(RuntimeError, match="over"):
        loop.step()
    reference = run_loop(s, "ground_truth")
    for column, values in reference.series.items():
        assert [row[column] for row in stepped] == values, column
    again = loop.run()  # a finished loop runs again from reset
    assert again.series == reference.series
    assert again.perception == reference.perception == "ground_truth"
    first = loop.reset(seed=s.seed + 1)
    shifted = loop.run()  # goes on from tick 0 of the run reset with the other seed
    assert shifted.seed == s.seed + 1
    assert first.boot_x_m == reference.series["boot_x_m"][0]
    assert first.boot_x_measured_m != reference.series["boot_x_measured_m"][0]  # GNSS noise
    assert shifted.series["boot_x_measured_m"][0] == first.boot_x_measured_m
    loop.reset(seed=s.seed)
    assert loop.run().series == reference.series
    with pytest.raises(ValueError, match="seed"):
        loop.reset(seed=-1)


def test_stereo_fusion_is_the_stereo_ipm_in_a_fusing_perception() -> None:
    s = load_scenario("scenario_a")
    perception = make_perception("stereo+fusion", s)
    assert isinstance(perception, FusingPerception)
    assert isinstance(perception.inner, StereoPerception)
    assert perception.sensors == ("stereo",)
    given = make_perception("stereo_given_pose+fusion", s)
    assert isinstance(given, FusingPerception)
    assert isinstance(given.inner, GivenPoseStereoPerception)
    assert given.sensors == ("stereo", "true_cart_pose")
    assert perception.name == "stereo+fusion"
    assert isinstance(perception, EstimatingPerception)
    assert not isinstance(make_perception("stereo", s), EstimatingPerception)


def test_the_loop_takes_perception_objects_only() -> None:
    s = load_scenario("scenario_a")
    with pytest.raises(ValueError, match="make_perception"):
        ClosedLoop(s, "ground_truth")  # type: ignore[arg-type]
    with pytest.raises(PerceptionError, match="must be an object with"):
        ClosedLoop(s, object())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="controller must have"):
        ClosedLoop(s, GroundTruthPerception(), object())  # type: ignore[arg-type]


class _Lens:
    """A lens state that every capture moves on."""

    def __init__(self) -> None:
        self.state = 0
        self.restored: list[int] = []

    def lens_state(self) -> int:
        return self.state

    def restore_lens_state(self, state: int) -> None:
        self.restored.append(state)
        self.state = state


class _Plant(list):
    def copy(self) -> _Plant:
        return _Plant(self)


def test_sense_ahead_keeps_a_right_guess_and_puts_the_lens_back_after_a_wrong_one() -> None:
    lens = _Lens()

    def sense_next(k: int, plant: _Plant, auger_on: bool) -> tuple[int, bool, list[int]]:
        if k < 0:
            raise ValueError("no such tick")
        lens.state += 1
        plant.append(k)
        return k, auger_on, list(plant)

    plant = _Plant()
    ahead: SenseAhead[tuple[int, bool, list[int]]] = SenseAhead(sense_next, lens)
    try:
        ahead.submit(1, plant, True)
        assert ahead.take(True, nudged=False) == (1, True, [1])
        assert plant == []  # the guess advanced a copy
        assert lens.restored == []
        assert lens.state == 1
        ahead.submit(2, plant, True)
        assert ahead.take(False, nudged=False) is None  # the auger changed
        assert lens.restored == [1]
        ahead.submit(3, plant, False)
        assert ahead.take(False, nudged=True) is None  # a nudge
        assert lens.restored == [1, 1]
        assert lens.state == 1
        assert ahead.kept == 1
        ahead.submit(-1, plant, False)
        with pytest.raises(ValueError, match="no such tick"):
            ahead.take(False, nudged=False)
        with pytest.raises(RuntimeError, match="no guess"):
            ahead.take(False, nudged=False)
    finally:
        ahead.close()


COUNTING_PLUGIN = """
CALLS = []


class Truth:
    sensors = ("truth",)

    def observe(self, frame):
        return frame.truth_ipm


def make(scenario):
    CALLS.append(scenario.duration_s)
    return Truth()
"""


def test_grainsim_loop_calls_a_plugin_factory_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One ``grainsim loop`` run calls ``factory(scenario)`` exactly once, with the
    scenario as the run uses it (``--duration`` applied)."""
    name = "grainsim_counting_plugin"
    (tmp_path / f"{name}.py").write_text(COUNTING_PLUGIN, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        argv = [str(QUICK), "--perception", f"plugin:{name}:make", "--duration", "1"]
        assert grainsim_loop([*argv, "--out", str(tmp_path / "out"), "--quiet"]) == 0
        assert importlib.import_module(name).CALLS == [1.0]
    finally:
        sys.modules.pop(name, None)
    series = (tmp_path / "out" / "series.csv").read_text(encoding="utf-8")
    assert series.count("\n") == 7  # the header and ticks 0-5


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as scratch:
        for source in PINNED_DIGESTS:
            print(f'    "{source}": {output_digests(source, Path(scratch) / "out")!r},')
