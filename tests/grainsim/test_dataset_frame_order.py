"""Dataset frames do not depend on the order a worker makes them in: frames made last to
first by one worker, whose timeline (kept between its frames) then makes each earlier
world from one of its checkpoints, hold the same bytes, file for file, as the frames
made first to last by a fresh worker (the field world with rising dust, the stereo rig at
96 × 64)."""

from __future__ import annotations

from pathlib import Path

import pytest

from grainsim import dataset_frame
from grainsim.dataset_format import FRAME_RECORD, frame_files
from grainsim.dataset_frame import frame_time_s, render_frame
from grainsim.dataset_job import plan_job, prepare_output
from grainsim.randomize import draw
from scenes import load_scenario
from sensors.capture import frame_rng

SCENARIO = """\
extends: field_dust
name: frame_order
duration_s: 20.0
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 96
    height_px: 64
    hfov_deg: 130.0
    baseline_m: 0.20
    imaging:
      noise: {shot_noise: hybrid}
rising_dust: {lens_dirt_per_dose: 0.0}
"""
#: Frames of the dataset: 20 s in two slots of 10 s; the first frame's world comes after
#: the timeline's first checkpoint (every 25 steps of 0.2 s, 5 s; asserted below).
FRAMES = 2


def _frames(out: Path) -> dict[str, bytes]:
    """Every file of the frames, by its path under the dataset folder."""
    return {
        str(p.relative_to(out)): p.read_bytes()
        for p in sorted((out / "frames").rglob("*"))
        if p.is_file()
    }


def _make(
    scenario_path: Path, out: Path, order: list[int], monkeypatch: pytest.MonkeyPatch
) -> dataset_frame._WorkerState:
    """Make the frames in ``order`` with a fresh worker state; return that state."""
    state = dataset_frame._WorkerState()
    monkeypatch.setattr(dataset_frame, "_STATE", state)
    job = plan_job(load_scenario(str(scenario_path)), FRAMES, out, sensors=["stereo"])
    prepare_output(job, resume=False, overwrite=False)
    for k in order:
        render_frame(job, k)
    return state


def test_frames_made_last_to_first_equal_frames_made_in_order(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "scenario.yaml"
    path.write_text(SCENARIO, encoding="utf-8")
    in_order = tmp_path / "in_order"
    _make(path, in_order, list(range(FRAMES)), monkeypatch)
    reversed_ = tmp_path / "reversed"
    state = _make(path, reversed_, list(reversed(range(FRAMES))), monkeypatch)
    want = _frames(in_order)
    names = [*frame_files(["ipm"], []), FRAME_RECORD]
    assert set(want) == {f"frames/{k:06d}/{name}" for k in range(FRAMES) for name in names}
    assert _frames(reversed_) == want
    # The first frame came from a checkpoint: the one timeline holds one before its time.
    (timeline,) = state.timelines.values()
    sc = timeline.scenario
    job = plan_job(sc, FRAMES, tmp_path / "unused", sensors=["stereo"])
    first = draw(job.randomize, sc, job.presets, frame_rng(sc.seed, 0).spawn(3)[0])
    first_steps = frame_time_s(sc, FRAMES, 0, first.time_fraction) / sc.fill.dt_s
    assert min(timeline.checkpoint_steps) <= first_steps
