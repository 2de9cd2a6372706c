"""``grainsim evaluate-frames``: argument checks, the summary's arithmetic, and a run on the
renderer holding the IPM issue's dust and night targets."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from grainsim.cli import EXIT_BAD_INPUT, main
from grainsim.errors import InputError
from grainsim.evaluate_job import (
    CONDITIONS,
    fill_state_times,
    ipm_figures,
    make_plan,
    run_evaluation,
    summarise,
)
from grainsim.score_job import score_frame
from ipm_eval.metrics.errors import confidently_wrong
from ipm_eval.perception.ipm_output import HEIGHT_STEP_M, IPMOutput
from scenes import load_scenario

#: The issue's bounds on the dusty and night frames.
DUST_NIGHT_MAE_M = 0.15
CONFIDENTLY_WRONG_RATE = 0.05


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def test_fill_states_are_the_middles_of_equal_slices_of_the_unload() -> None:
    s = load_scenario("default")  # unload 0 → 384 s
    assert fill_state_times(s, 4) == (48.0, 144.0, 240.0, 336.0)
    assert fill_state_times(s, 1) == (192.0,)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"states": 0}, "^states 0: must be an integer in"),
        ({"conditions": ["day", "night"]}, "^conditions 'day,night': unknown or repeated"),
        ({"conditions": ["night", "night"]}, "unknown or repeated condition"),
        ({"camera": "chase"}, "^camera 'chase': not a stereo camera"),
        ({"camera": "nope"}, "nope"),
        ({"lidar": "roof"}, "^lidar 'roof': unknown LiDAR"),
        ({"p": -1}, "^p -1: must be an integer in"),
        ({"resolution": (4, 720)}, "^resolution 4x720: "),
        ({"ipm": "oracle"}, "^ipm 'oracle': unknown reference IPM; allowed: tracked, given_pose$"),
    ],
)
def test_bad_arguments_name_the_parameter_without_option_names(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match) as info:
        make_plan(load_scenario("default"), **kwargs)
    assert isinstance(info.value, InputError) or type(info.value).__name__ == "ScenarioError"
    assert "--" not in str(info.value)


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["--states", "0"], "grainsim: error: --states 0: must be an integer in [1, 1000]"),
        (["--p", "40"], "grainsim: error: --p 40: must be an integer in [0, 32] cells"),
        (
            ["--resolution", "8x9000"],
            "grainsim: error: --resolution 8x9000: width and height must be in [8, 4096] px "
            "and width × height at most 8,294,400 px (3840 × 2160)",
        ),
        (
            ["--lidar", "roof"],
            "grainsim: error: --lidar 'roof': unknown LiDAR (allowed: benchmark)",
        ),
        (
            ["--ipm", "oracle"],
            "grainsim: error: --ipm 'oracle': unknown reference IPM; allowed: tracked, given_pose",
        ),
    ],
)
def test_cli_names_the_option_of_a_bad_argument(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], line: str
) -> None:
    out = tmp_path / "out"
    assert main(["evaluate-frames", "default", "--out", str(out), *args]) == EXIT_BAD_INPUT
    assert capsys.readouterr().err.splitlines() == [line]
    assert not out.exists()


def test_cli_bad_input_exits_2_with_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    status = main(["evaluate-frames", "default", "--out", str(out), "--conditions", "noon"])
    assert status == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "noon" in err[0]
    assert "day_auger_off" in err[0]
    assert not out.exists()


def _row(
    condition: str,
    status: str,
    mae: float,
    coverage: float = 0.5,
    reason: str = "ok",
    pose_error: tuple[float, float] = (math.nan, math.nan),
) -> dict:
    nan = math.nan
    return {
        "condition": condition,
        "status": status,
        "reason": reason,
        "rim_translation_error_m": pose_error[0],
        "rim_yaw_error_deg": pose_error[1],
        "mae_m": mae,
        "coverage": coverage,
        "neighbourhood_mae_m": nan,
        "share_over_15cm": nan,
        "d1": nan,
        "bad2": nan,
        "confidently_wrong": confidently_wrong(status, mae),
    }


def test_summary_means_over_active_frames_and_counts_confidently_wrong() -> None:
    rows = [
        _row("night", "active", 0.02, 0.4),
        _row("night", "active", 0.20, 0.6),  # confidently wrong
        _row("night", "not_ready", math.nan, 0.0),
        _row("day_auger_off", "active", 0.01, 0.7),
    ]
    lidar = [
        {"mae_m": 0.01, "coverage": 1.0, "measured_coverage": 0.8},
        {"mae_m": 0.03, "coverage": 1.0, "measured_coverage": 0.6},
    ]
    s = summarise(rows, lidar)
    night = s["ipm"]["night"]
    assert night["frames"] == 3
    assert night["active_frames"] == 2
    assert night["not_ready_rate"] == pytest.approx(1 / 3)
    assert night["mae_m"] == pytest.approx(0.11)
    assert night["coverage"] == pytest.approx(0.5)
    assert night["d1"] is None
    assert s["ipm"]["confidently_wrong_rate"] == pytest.approx(0.25)
    assert s["lidar_benchmark"]["mae_m"] == pytest.approx(0.02)
    assert s["lidar_benchmark"]["measured_coverage"] == pytest.approx(0.7)
    assert night["cart_lost_rate"] == 0.0
    assert night["rim_translation_error_m"] is None
    assert night["rim_yaw_error_deg"] is None
    assert s["ipm_mode"] == "tracked"


def test_summary_cart_lost_rate_and_pose_errors_over_frames_with_a_pose() -> None:
    """Five dust frames: two tracked (errors 1 cm / 0.2° and 3 cm / 0.4°), two lost
    (``cart_lost``, not_ready), one out of view; the lost frames count as not_ready."""
    rows = [
        _row("dust_auger_on", "active", 0.02, pose_error=(0.01, 0.2)),
        _row("dust_auger_on", "not_ready", math.nan, 0.0, reason="cart_lost"),
        _row("dust_auger_on", "active", 0.04, pose_error=(0.03, 0.4)),
        _row("dust_auger_on", "not_ready", math.nan, 0.0, reason="out_of_view"),
        _row("dust_auger_on", "not_ready", math.nan, 0.0, reason="cart_lost"),
    ]
    dust = summarise(rows, [], "tracked")["ipm"]["dust_auger_on"]
    assert dust["cart_lost_rate"] == 2 / 5
    assert dust["not_ready_rate"] == pytest.approx(3 / 5)
    assert dust["rim_translation_error_m"] == pytest.approx(0.02)
    assert dust["rim_yaw_error_deg"] == pytest.approx(0.3)
    assert dust["mae_m"] == pytest.approx(0.03)
    assert summarise(rows, [], "given_pose")["ipm_mode"] == "given_pose"


def test_confidently_wrong_is_active_and_over_15_cm_beyond_float32_rounding() -> None:
    assert not confidently_wrong("active", 0.15)
    assert not confidently_wrong("active", 0.15 + 1e-6)  # the slack itself: not over
    assert confidently_wrong("active", 0.15 + 2e-6)
    assert not confidently_wrong("active", 0.15 - 2e-6)
    assert not confidently_wrong("active", math.nan)  # nothing seen
    assert not confidently_wrong("not_ready", 1.0)


def _three_steps_frame(truth_steps: int, extra_steps: int) -> tuple[np.ndarray, IPMOutput]:
    """Truth float32(k · 0.05) m in every cell, k = ``truth_steps``; the IPM reads k + 3
    steps everywhere, and k + 3 + ``extra_steps`` in cell (0, 0)."""
    truth_m = np.full((32, 18), np.float32(truth_steps * HEIGHT_STEP_M))
    steps = np.full((32, 18), truth_steps + 3)
    steps[0, 0] += extra_steps
    return truth_m, IPMOutput(steps * HEIGHT_STEP_M, (16, 9), "active", 0.0)


@pytest.mark.parametrize(
    ("truth_steps", "lands"),
    [(0, "over"), (-5, "under")],  # 0.15 over 0 → 0.15000000596; −0.10 over −0.25 → 0.1499999985
)
def test_an_mae_of_three_steps_is_not_confidently_wrong_for_score_and_evaluate(
    truth_steps: int, lands: str
) -> None:
    """Exactly three 5 cm steps, wherever float32 puts the MAE, is not confidently wrong,
    from ``grainsim score``'s frame scorer and from ``evaluate-frames``'s; one cell a step
    further off (MAE 0.15 + 0.05 / 576 m) is, one cell a step nearer is not."""
    for extra, wrong in ((0, False), (+1, True), (-1, False)):
        truth_m, message = _three_steps_frame(truth_steps, extra)
        scored = score_frame(message, truth_m, (16, 9), 3, 3)
        evaluated = ipm_figures(message, truth_m, (16, 9), 3, 3)
        assert scored["mae_m"] == evaluated["mae_m"]
        assert scored["mae_m"] == pytest.approx(0.15 + extra * HEIGHT_STEP_M / 576, abs=1e-6)
        if extra == 0:
            assert (scored["mae_m"] > 0.15) == (lands == "over"), scored["mae_m"]
        assert scored["confidently_wrong"] is evaluated["confidently_wrong"] is wrong, extra


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """The default scenario at 1280 × 720: two fill states × day (auger off), dust (auger
    on, dusty air and lens) and night (auger on), the IPM handed the true cart pose (its
    heights alone; tests/grainsim/test_evaluate_tracking.py runs the IPM that finds the
    cart)."""
    out = tmp_path_factory.mktemp("evaluate") / "run"
    plan = make_plan(
        load_scenario("default"),
        states=2,
        conditions=["day_auger_off", "dust_auger_on", "night"],
        ipm="given_pose",
    )
    assert (plan.camera.width_px, plan.camera.height_px) == (1280, 720)
    summary, _ = run_evaluation(plan, out)
    return out, summary


def test_outputs_and_summary_keys(evaluated: tuple[Path, dict]) -> None:
    out, summary = evaluated
    rows = _csv_rows(out / "frames.csv")
    assert len(rows) == 6
    assert {r["condition"] for r in rows} == {"day_auger_off", "dust_auger_on", "night"}
    assert len(list((out / "figures").glob("frame_*.png"))) == 6
    assert len(_csv_rows(out / "lidar.csv")) == 2
    on_disk = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    for key in (
        "ipm.day_auger_off.mae_m",
        "ipm.day_auger_off.coverage",
        "ipm.dust_auger_on.mae_m",
        "ipm.night.mae_m",
        "ipm.confidently_wrong_rate",
        "lidar_benchmark.mae_m",
        "lidar_benchmark.coverage",
    ):
        node = on_disk
        for part in key.split("."):
            node = node[part]
        assert isinstance(node, float), key
    assert on_disk["lidar_benchmark"]["coverage"] == 1.0
    assert summary["ipm"]["frames"] == 6


def test_dust_and_night_frames_are_within_15_cm_or_not_ready(
    evaluated: tuple[Path, dict],
) -> None:
    out, summary = evaluated
    rows = _csv_rows(out / "frames.csv")
    for r in rows:
        if r["condition"] in ("dust_auger_on", "night"):
            assert r["status"] == "not_ready" or float(r["mae_m"]) <= DUST_NIGHT_MAE_M, r
    assert summary["ipm"]["confidently_wrong_rate"] <= CONFIDENTLY_WRONG_RATE


def test_day_auger_off_meets_the_mae_target(evaluated: tuple[Path, dict]) -> None:
    _, summary = evaluated
    day = summary["ipm"]["day_auger_off"]
    assert day["not_ready_rate"] == 0.0
    assert day["mae_m"] <= 0.05


def test_every_condition_is_known_to_the_lighting_presets() -> None:
    from scenes.scenario import section_preset

    for c in CONDITIONS.values():
        assert section_preset("lighting", c.lighting).kind == c.lighting


def test_same_command_same_bytes(tmp_path: Path) -> None:
    """Two runs write the same frames.csv, lidar.csv and summary.json (timing.json is the
    one file allowed to differ)."""
    plan = make_plan(
        load_scenario("default"),
        states=1,
        conditions=["day_auger_on"],
        resolution=(320, 180),
    )
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        run_evaluation(plan, out)
    for name in ("frames.csv", "lidar.csv", "summary.json"):
        a, b = ((o / name).read_bytes() for o in outs)
        assert a == b, f"{name}: run 2 differs from run 1"
