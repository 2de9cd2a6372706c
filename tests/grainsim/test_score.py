"""``grainsim score``: a user's IPM prediction files scored against a dataset made by the
real ``grainsim dataset`` command — perfect and offset predictions against their analytic
figures, D1 pooled over frames as KITTI's devkit pools counts, missing and corrupt files
listed and counted, bad input refused with nothing written, the same bytes twice."""

from __future__ import annotations

import csv
import doctest
import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

import grainsim.datasets
import grainsim.score_job
import grainsim.scoring
from grainsim.cli import main
from grainsim.dataset_format import DATASET_FORMAT
from grainsim.errors import EXIT_BAD_INPUT, InputError
from grainsim.evaluate_job import DEFAULT_P, DEFAULT_Q, ipm_figures
from grainsim.score_job import FRAME_COLUMNS, frame_id, score_predictions
from ipm_eval import IPMOutput

FRAMES = 3
SCENARIO = """
extends: default
duration_s: 30.0
unload:
  waypoints: [[0.0, 2.5], [30.0, 0.0]]
  stop_s: 30
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 160
    height_px: 90
    hfov_deg: 130.0
    baseline_m: 0.20
"""
#: float32 5 cm steps make an exact 10 cm offset arrive as 0.1 ± 1e-7 m.
STEP_TOL_M = 1e-6


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("score_dataset")
    scenario = folder / "small.yaml"
    scenario.write_text(SCENARIO, encoding="utf-8")
    out = folder / "ds"
    args = ["dataset", str(scenario), "--frames", str(FRAMES), "--out", str(out)]
    assert main([*args, "--sensors", "stereo", "--quiet"]) == 0, "grainsim dataset failed"
    return out


@pytest.fixture(scope="module")
def frames(dataset) -> list[grainsim.datasets.Frame]:
    return list(grainsim.datasets.load(dataset))


def write_ipm(pred: Path, frame: Any, offset_m: float = 0.0, fmt: str = "npz") -> Path:
    """The reference predictor: the truth (raised by ``offset_m``) as an IPM file."""
    message = IPMOutput(
        frame.ipm_heights_m.astype(np.float64) + offset_m,
        frame.ipm_impact_cell,
        "active",
        frame.t_s,
    )
    path = pred / f"{frame_id(frame.index)}.{fmt}"
    if fmt == "npz":
        message.to_npz(path)
    else:
        path.write_text(message.to_json(), encoding="utf-8")
    return path


def write_kitti(path: Path, disparity_px: np.ndarray) -> None:
    """(H, W) px, NaN = none → KITTI uint16 PNG (the values are multiples of 1/256 px)."""
    coded = np.where(np.isfinite(disparity_px), disparity_px * 256.0, 0.0)
    assert np.all(coded == np.round(coded)), "test disparities must be on the 1/256 px grid"
    assert cv2.imwrite(str(path), coded.astype(np.uint16))


def score(capsys, dataset: Path, pred: Path, *extra: str) -> tuple[int, dict[str, Any], str]:
    capsys.readouterr()
    rc = main(["score", "--dataset", str(dataset), "--predictions", str(pred), "--quiet", *extra])
    err = capsys.readouterr().err
    out = pred / "scores.json"
    doc = json.loads(out.read_text(encoding="utf-8")) if out.is_file() else {}
    return rc, doc, err


def test_dataset_layout_is_what_the_scorer_assumes(dataset, frames):
    record = json.loads((dataset / "dataset.json").read_text(encoding="utf-8"))
    assert record["format"] == DATASET_FORMAT
    for frame in frames:
        folder = Path(frame.meta["file_heightmap.npz"]).parent
        assert folder.name == frame_id(frame.index), folder
    assert frame_id(7) == "000007"
    assert all(f.ipm_impact_cell is not None for f in frames), "need true impact cells"


def test_perfect_predictions_score_zero_with_the_truths_coverage(dataset, frames, tmp_path, capsys):
    pred = tmp_path / "pred"
    pred.mkdir()
    for frame in frames:
        write_ipm(pred, frame)
        write_kitti(
            pred / f"{frame_id(frame.index)}_disparity.png", frame.stereo["ipm"].disparity_px
        )
    rc, doc, err = score(capsys, dataset, pred)
    assert rc == 0
    assert err == ""
    assert len(doc["frames"]) == FRAMES
    for frame, row in zip(frames, doc["frames"], strict=True):
        n_truth = int(np.isfinite(frame.ipm_heights_m).sum())
        assert n_truth > 0
        assert row["prediction"] == "ok"
        assert (row["mae_m"], row["bias_m"], row["rmse_m"], row["nmad_m"]) == (0, 0, 0, 0)
        assert row["share_over_15cm"] == 0
        assert (row["coverage"], row["n_cells"], row["n_truth_cells"]) == (1.0, n_truth, n_truth)
        assert row["true_impact_cell"] == list(frame.ipm_impact_cell)
        assert row["impact_cell"] == row["true_impact_cell"]
        assert row["impact_cell_error_cells"] == 0
        assert row["neighbourhood_mae_m"] == 0
        assert row["neighbourhood_n_available"] > 0
        assert row["confidently_wrong"] is False
        n_disp = int(np.isfinite(frame.stereo["ipm"].disparity_px).sum())
        assert (row["all_n_gt"], row["all_n_estimated"]) == (n_disp, n_disp)
        assert (row["all_d1"], row["all_bad2"], row["all_epe_px"]) == (0, 0, 0)
    o = doc["overall"]
    assert (o["frames"], o["scored_frames"], o["active_frames"]) == (FRAMES, FRAMES, FRAMES)
    assert o["not_ready_rate"] == 0
    assert o["confidently_wrong_rate"] == 0
    m = o["mean_over_active_frames"]
    assert m["mae_m"] == 0
    assert m["bias_m"] == 0
    assert m["coverage"] == 1.0
    assert o["disparity_pooled"]["frames"] == FRAMES
    pooled = o["disparity_pooled"]["all"]
    assert (pooled["d1"], pooled["d1_with_missing"], pooled["density"]) == (0, 0, 1.0)
    assert pooled["n_gt"] == sum(r["all_n_gt"] for r in doc["frames"])
    assert o["problems"] == {
        "ipm_missing": 0,
        "ipm_malformed": 0,
        "disparity_malformed": 0,
        "unmatched": 0,
    }
    assert doc["problems"] == []


def test_constant_offset_gives_mae_and_bias_of_the_offset_in_npz_and_json(
    dataset, frames, tmp_path, capsys
):
    pred = tmp_path / "pred"
    pred.mkdir()
    for frame, fmt in zip(frames, ("npz", "json", "npz"), strict=True):
        write_ipm(pred, frame, +0.1, fmt)
    rc, doc, _ = score(capsys, dataset, pred)
    assert rc == 0
    assert [r["file"] for r in doc["frames"]] == ["000000.npz", "000001.json", "000002.npz"]
    for row in doc["frames"]:
        for key in ("mae_m", "bias_m", "rmse_m", "neighbourhood_mae_m"):
            assert row[key] == pytest.approx(0.1, abs=STEP_TOL_M), (row["frame_id"], key)
        assert row["nmad_m"] == pytest.approx(0.0, abs=STEP_TOL_M)
        assert row["share_over_15cm"] == 0
        assert row["coverage"] == 1.0
    m = doc["overall"]["mean_over_active_frames"]
    assert m["mae_m"] == pytest.approx(0.1, abs=STEP_TOL_M)
    assert m["bias_m"] == pytest.approx(+0.1, abs=STEP_TOL_M)
    assert doc["overall"]["confidently_wrong_rate"] == 0
    # a negative offset: the bias takes the sign of prediction − truth, the MAE does not
    write_ipm(pred, frames[0], -0.1)
    _, doc, _ = score(capsys, dataset, pred)
    assert doc["frames"][0]["bias_m"] == pytest.approx(-0.1, abs=STEP_TOL_M)
    assert doc["frames"][0]["mae_m"] == pytest.approx(0.1, abs=STEP_TOL_M)


def test_not_ready_rate_and_confidently_wrong_over_active_frames(dataset, frames, tmp_path, capsys):
    pred = tmp_path / "pred"
    pred.mkdir()
    write_ipm(pred, frames[0], +0.2)  # MAE 20 cm: confidently wrong
    write_ipm(pred, frames[1], +0.15)  # exactly three steps: not over 15 cm
    IPMOutput.not_ready(frames[2].t_s).to_npz(pred / "000002.npz")
    rc, doc, _ = score(capsys, dataset, pred)
    assert rc == 0
    rows = doc["frames"]
    assert [r["confidently_wrong"] for r in rows] == [True, False, False]
    assert rows[1]["mae_m"] == pytest.approx(0.15, abs=STEP_TOL_M)
    assert rows[1]["share_over_15cm"] == 0
    assert rows[2]["status"] == "not_ready"
    assert rows[2]["coverage"] == 0.0
    assert rows[2]["mae_m"] is None
    assert rows[2]["impact_cell"] is None
    o = doc["overall"]
    assert (o["active_frames"], o["not_ready_frames"]) == (2, 1)
    assert o["not_ready_rate"] == pytest.approx(1 / 3)
    assert (o["confidently_wrong_frames"], o["confidently_wrong_rate"]) == (1, 1 / 3)
    m = o["mean_over_active_frames"]
    assert m["mae_m"] == pytest.approx((0.2 + 0.15) / 2, abs=STEP_TOL_M)
    assert m["coverage"] == 1.0  # the not_ready frame's 0 does not enter the active mean


def test_three_steps_edge_gives_the_verdicts_of_evaluate_frames(dataset, frames, tmp_path, capsys):
    """Frames read three 5 cm steps high, then one seen cell a step higher or lower: MAE
    0.15, 0.15 + 0.05 / n and 0.15 − 0.05 / n m over n seen cells. Only the one above three
    steps is confidently wrong, and ``evaluate-frames`` scores the same messages alike."""
    pred = tmp_path / "pred"
    pred.mkdir()
    messages = []
    for frame, extra in zip(frames, (0, +1, -1), strict=True):
        heights = frame.ipm_heights_m.astype(np.float64) + 0.15
        i, j = np.argwhere(np.isfinite(heights))[0]
        heights[i, j] += extra * 0.05
        message = IPMOutput(heights, frame.ipm_impact_cell, "active", frame.t_s)
        message.to_npz(pred / f"{frame_id(frame.index)}.npz")
        messages.append(message)
    rc, doc, _ = score(capsys, dataset, pred)
    assert rc == 0
    rows = doc["frames"]
    assert [r["confidently_wrong"] for r in rows] == [False, True, False]
    for frame, message, row, extra in zip(frames, messages, rows, (0, +1, -1), strict=True):
        expected_m = 0.15 + extra * 0.05 / row["n_cells"]
        assert row["mae_m"] == pytest.approx(expected_m, abs=STEP_TOL_M), row["frame_id"]
        figures = ipm_figures(
            message, frame.ipm_heights_m, frame.ipm_impact_cell, DEFAULT_P, DEFAULT_Q
        )
        assert figures["confidently_wrong"] is row["confidently_wrong"], row["frame_id"]


def test_d1_and_bad2_pool_counts_over_frames_as_kitti_does(dataset, frames, tmp_path, capsys):
    pred = tmp_path / "pred"
    pred.mkdir()
    for frame in frames:
        write_ipm(pred, frame)
    truth0 = frames[0].stereo["ipm"].disparity_px.astype(np.float64)
    ok = np.isfinite(truth0)
    flat = np.flatnonzero(ok & (np.nan_to_num(truth0) < 60.0))
    assert flat.size > 300
    far, near, gone = flat[0::7], flat[1::7], flat[2::7]
    disp0 = truth0.copy().ravel()
    disp0[far] += 4.0  # > 3 px and > 5 % of d < 60 px: a D1 outlier and bad-2
    disp0[near] += 1.0  # neither
    disp0[gone] = np.nan  # no estimate
    write_kitti(pred / "000000_disparity.png", disp0.reshape(truth0.shape))
    np.save(pred / "000001_disparity.npy", frames[1].stereo["ipm"].disparity_px)  # exact
    rc, doc, _ = score(capsys, dataset, pred)
    assert rc == 0
    r0, r1, r2 = doc["frames"]
    n_gt0, n_gt1 = int(ok.sum()), int(np.isfinite(frames[1].stereo["ipm"].disparity_px).sum())
    assert (r0["all_n_gt"], r0["all_n_estimated"]) == (n_gt0, n_gt0 - gone.size)
    assert (r0["all_n_outliers_estimated"], r0["all_n_bad2"]) == (far.size, far.size)
    assert r0["all_d1_estimated"] == far.size / (n_gt0 - gone.size)
    assert r0["all_d1_with_missing"] == (far.size + gone.size) / n_gt0
    filled = grainsim.scoring.interpolate_background(disp0.reshape(truth0.shape))[ok]
    err = np.abs(filled - truth0[ok])
    n_out0 = int(np.count_nonzero((err > 3.0) & (err > 0.05 * truth0[ok])))
    assert far.size <= r0["all_n_outliers"] == n_out0 <= far.size + gone.size
    assert r0["all_d1"] == n_out0 / n_gt0
    assert r0["all_epe_px"] == pytest.approx((4 * far.size + near.size) / (n_gt0 - gone.size))
    assert (r1["all_d1"], r1["all_n_gt"], r1["disparity"]) == (0, n_gt1, "ok")
    assert (r2["disparity"], r2["all_d1"]) == ("none", None)
    pooled = doc["overall"]["disparity_pooled"]
    assert pooled["frames"] == 2
    n_est = n_gt0 - gone.size + n_gt1
    assert pooled["all"]["d1_estimated"] == far.size / n_est
    assert pooled["all"]["d1"] == n_out0 / (n_gt0 + n_gt1)
    assert pooled["all"]["bad2"] == far.size / n_est
    assert pooled["all"]["density"] == n_est / (n_gt0 + n_gt1)
    assert pooled["all"]["d1"] != pytest.approx((r0["all_d1"] + r1["all_d1"]) / 2)
    legend = json.loads((dataset / "labels_legend.json").read_text(encoding="utf-8"))
    grain_id = next(int(k) for k, v in legend.items() if v["name"] == "grain")
    grain0 = ok & (frames[0].stereo["ipm"].labels == grain_id)
    assert r0["grain_n_gt"] == int(grain0.sum()) > 0
    in_grain = grain0.ravel()
    assert r0["grain_n_outliers_estimated"] == int(in_grain[far].sum())


CORRUPTIONS = {
    "garbage": ("000002.npz", lambda p, f: p.write_bytes(b"not an npz" * 20), "not an .npz"),
    "truncated": (
        "000002.npz",
        lambda p, f: (write_ipm(p.parent, f), p.write_bytes(p.read_bytes()[:100])),
        "",
    ),
    "no_status": (
        "000002.npz",
        lambda p, f: np.savez(p, heights_m=f.ipm_heights_m, mask=np.isfinite(f.ipm_heights_m)),
        "status",
    ),
    "bad_json": ("000002.json", lambda p, f: p.write_text("{heights", "utf-8"), "not valid JSON"),
    "wrong_shape": (
        "000002.json",
        lambda p, f: p.write_text(
            json.dumps({"heights_m": [[0.0] * 18] * 31, "mask": [[True] * 18] * 31,
                        "status": "active", "timestamp_s": 0.0}),
            "utf-8",
        ),
        "mask",
    ),
    "both_formats": (
        "000002.npz",
        lambda p, f: (write_ipm(p.parent, f), write_ipm(p.parent, f, fmt="json")),
        "keep one",
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_missing_and_malformed_files_are_listed_counted_and_do_not_stop_the_run(
    case, dataset, frames, tmp_path, capsys
):
    pred = tmp_path / "pred"
    pred.mkdir()
    write_ipm(pred, frames[0])
    np.save(pred / "000000_disparity.npy", np.zeros((4, 4), np.float32))  # wrong shape
    name, corrupt, reason = CORRUPTIONS[case]
    corrupt(pred / name, frames[2])
    (pred / "2.npz").write_bytes(b"")  # misnamed: matches no frame
    rc, doc, err = score(capsys, dataset, pred)
    assert rc == 0
    rows = doc["frames"]
    assert [r["prediction"] for r in rows] == ["ok", "missing", "malformed"]
    assert rows[0]["mae_m"] == 0
    assert rows[0]["disparity"] == "malformed"
    assert rows[1]["mae_m"] is None
    assert rows[2]["mae_m"] is None
    assert doc["overall"]["problems"] == {
        "ipm_missing": 1,
        "ipm_malformed": 1,
        "disparity_malformed": 1,
        "unmatched": 1,
    }
    assert doc["overall"]["scored_frames"] == 1
    listed = [(p["frame_id"], p["file"], p["kind"]) for p in doc["problems"]]
    assert listed == [
        ("000000", "000000_disparity.npy", "malformed"),
        ("000001", "000001.npz or 000001.json", "missing"),
        ("000002", name, "malformed"),
        ("", "2.npz", "unmatched"),
    ]
    assert reason in doc["problems"][2]["reason"]
    assert "ground truth is (90, 160)" in doc["problems"][0]["reason"]
    for _, file, kind in listed:
        assert f"{file}: {kind}" in err
    assert "1 missing and 1 malformed IPM files, 1 malformed disparity files" in err


def test_output_is_the_same_bytes_twice_and_the_csv_is_the_json_table(
    dataset, frames, tmp_path, capsys
):
    pred = tmp_path / "pred"
    pred.mkdir()
    for frame, offset in zip(frames, (0.05, -0.3, 0.0), strict=True):
        write_ipm(pred, frame, offset)
    np.save(pred / "000001_disparity.npy", frames[1].stereo["ipm"].disparity_px + 0.5)
    rc, _, _ = score(capsys, dataset, pred)
    assert rc == 0
    first = {n: (pred / n).read_bytes() for n in ("scores.json", "scores.csv")}
    other = tmp_path / "elsewhere" / "run.json"
    assert score(capsys, dataset, pred)[0] == 0
    assert score(capsys, dataset, pred, "--out", str(other))[0] == 0
    for name, data in first.items():
        assert (pred / name).read_bytes() == data, f"second run changed {name}"
    assert other.read_bytes() == first["scores.json"], "--out changed the scores file"
    assert other.with_suffix(".csv").read_bytes() == first["scores.csv"]
    doc = json.loads(first["scores.json"])
    with (pred / "scores.csv").open(encoding="utf-8", newline="") as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == list(FRAME_COLUMNS)
    assert len(table) == len(doc["frames"]) == FRAMES
    for row, rec in zip(table, doc["frames"], strict=True):
        for key in ("mae_m", "bias_m", "coverage", "all_d1", "neighbourhood_mae_m"):
            value = rec[key]
            assert row[key] == ("" if value is None else repr(float(value))), key
    assert doc["frames"][1]["confidently_wrong"] is True


def test_docstring_reference_predictor_runs(dataset, tmp_path):
    pred = tmp_path / "pred"
    pred.mkdir()
    tests = doctest.DocTestFinder().find(grainsim.scoring, "scoring")
    module_doc = next(t for t in tests if t.name == "scoring")
    assert module_doc.examples, "the module docstring lost its example"
    module_doc.globs.update(dataset_dir=str(dataset), pred_dir=str(pred))
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    result = runner.run(module_doc, out=lambda s: pytest.fail(s))
    assert result.failed == 0
    assert result.attempted >= 8
    assert sorted(p.name for p in pred.iterdir()) == [
        "000000.npz",
        "000001.npz",
        "000002.npz",
        "scores.csv",
        "scores.json",
    ]


def test_library_call_matches_the_command(dataset, frames, tmp_path, capsys):
    pred = tmp_path / "pred"
    pred.mkdir()
    write_ipm(pred, frames[0], 0.05)
    scores = score_predictions(dataset, pred, p=1, q=2)
    assert scores.settings == {"p": 1, "q": 2, "camera": "ipm", "bad_n_threshold_px": 2.0}
    assert scores.frames[0]["neighbourhood_n_available"] <= 3 * 5
    rc, doc, _ = score(capsys, dataset, pred, "--p", "1", "--q", "2")
    assert rc == 0
    assert (pred / "scores.json").read_text(encoding="utf-8") == scores.to_json()
    assert math.isclose(doc["frames"][0]["mae_m"], 0.05, abs_tol=STEP_TOL_M)


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _not_a_dataset(tmp: Path, kind: str) -> Path:
    path = tmp / "notds"
    if kind == "missing":
        return path
    if kind == "file":
        path.write_text("x", encoding="utf-8")
        return path
    path.mkdir()
    if kind == "other_format":
        (path / "dataset.json").write_text('{"format": "kitti"}', encoding="utf-8")
    elif kind == "unfinished":
        (path / "dataset.json").write_text(f'{{"format": "{DATASET_FORMAT}"}}', encoding="utf-8")
    elif kind == "bad_json":
        (path / "dataset.json").write_text("{", encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("missing", "not a directory"),
        ("file", "not a directory"),
        ("empty", "not a grainsim dataset (no dataset.json)"),
        ("other_format", "format must be 'grainsim.dataset', got 'kitti'"),
        ("unfinished", "no manifest.parquet"),
        ("bad_json", "dataset.json is unreadable"),
    ],
)
def test_not_a_dataset_is_one_line_exit_2_nothing_written(kind, message, frames, tmp_path, capsys):
    pred = tmp_path / "pred"
    pred.mkdir()
    write_ipm(pred, frames[0])
    ds = _not_a_dataset(tmp_path, kind)
    before = _tree(tmp_path)
    rc, _, err = score(capsys, ds, pred)
    assert rc == EXIT_BAD_INPUT
    assert err.count("\n") == 1
    assert err.startswith("grainsim: error: --dataset")
    assert message in err
    assert _tree(tmp_path) == before


@pytest.mark.parametrize(
    ("setup", "extra", "message"),
    [
        ("missing", (), "--predictions"),
        ("file", (), "is not a directory"),
        ("ok", ("--p", "-1"), "--p must be a non-negative integer"),
        ("ok", ("--camera", "front"), "--camera 'front': not a stereo camera"),
        ("ok", ("--out", "@scores.txt"), "must name a .json file"),
        ("ok", ("--out", "@pred"), "must name a .json file"),
        ("ok", ("--out", "@dir.json"), "cannot write a file there"),
        ("ok", ("--out", "@a_file/scores.json"), "cannot write a file there"),
    ],
)
def test_bad_predictions_or_options_are_one_line_exit_2_nothing_written(
    setup, extra, message, dataset, frames, tmp_path, capsys
):
    pred = tmp_path / "pred"
    if setup == "file":
        pred.write_text("x", encoding="utf-8")
    elif setup == "ok":
        pred.mkdir()
        write_ipm(pred, frames[0])
        (tmp_path / "dir.json").mkdir()
        (tmp_path / "a_file").write_text("x", encoding="utf-8")
    extra = tuple(str(tmp_path / v[1:]) if v.startswith("@") else v for v in extra)
    before = _tree(tmp_path)
    capsys.readouterr()
    rc = main(["score", "--dataset", str(dataset), "--predictions", str(pred), "--quiet", *extra])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT
    assert err.count("\n") == 1
    assert err.startswith("grainsim: error:")
    assert message in err
    assert _tree(tmp_path) == before


def test_stdout_summary_and_stderr_problem_lines_are_capped(dataset, frames, tmp_path, capsys):
    pred = tmp_path / "pred"
    pred.mkdir()
    for frame in frames:
        write_ipm(pred, frame, 0.05)
    n_stray = grainsim.score_job.MAX_PROBLEM_LINES + 5
    for k in range(n_stray):
        (pred / f"frame{k:02d}.json").write_text("{}", encoding="utf-8")
    capsys.readouterr()
    assert main(["score", "--dataset", str(dataset), "--predictions", str(pred), "--quiet"]) == 0
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == grainsim.score_job.MAX_PROBLEM_LINES + 1
    assert lines[-1].endswith(f"5 more problems (all listed in {pred / 'scores.json'})")
    doc = json.loads((pred / "scores.json").read_text(encoding="utf-8"))
    assert doc["overall"]["problems"]["unmatched"] == n_stray
    assert len(doc["problems"]) == n_stray
    out_lines = captured.out.splitlines()
    width = len(out_lines[1].split()[0])  # the table's dashes under its first column
    table = {
        line[:width].strip(): line[width:].strip()
        for line in out_lines[2:]
        if not line.startswith("wrote")
    }
    assert table["frames scored / in dataset"] == f"{FRAMES} / {FRAMES}"
    assert table["MAE cm"] == "5"
    assert f"wrote {pred / 'scores.json'}" in captured.out
    assert f"wrote {pred / 'scores.csv'}" in captured.out


def test_frame_without_a_true_impact_cell_has_no_eq_6_11_figure(frames):
    truth = frames[0].ipm_heights_m
    message = IPMOutput(truth.astype(np.float64) + 0.05, (3, 4), "active", 0.0)
    row = grainsim.score_job.score_frame(message, truth, None, 3, 3)
    assert math.isnan(row["neighbourhood_mae_m"])
    assert row["neighbourhood_n_available"] == 0
    assert math.isnan(row["impact_cell_error_cells"])
    assert row["impact_cell"] == (3, 4)
    assert row["mae_m"] == pytest.approx(0.05, abs=STEP_TOL_M)
    row = grainsim.score_job.score_frame(message, truth, (0, 0), 3, 3)
    assert row["impact_cell_error_cells"] == 5.0  # hypot(3, 4)
    assert row["neighbourhood_n_available"] == 4 * 4  # window clipped at the corner


def test_library_errors_name_the_parameter_and_the_command_its_option(dataset, tmp_path, capsys):
    nowhere = tmp_path / "nowhere"
    cases = [
        ({"p": -1}, "p must be a non-negative integer (cells), got -1"),
        ({"q": True}, "q must be a non-negative integer (cells), got True"),
        ({"camera": "front"}, "camera 'front': not a stereo camera of the dataset (has: ipm)"),
        ({"predictions_dir": nowhere}, f"predictions_dir {nowhere}: does not exist"),
        ({"dataset_dir": nowhere}, f"dataset_dir {nowhere}: not a directory"),
    ]
    for kwargs, message in cases:
        call = {"dataset_dir": dataset, "predictions_dir": tmp_path, **kwargs}
        with pytest.raises(InputError) as info:
            score_predictions(**call)
        assert str(info.value) == message
    assert (
        main(["score", "--dataset", str(nowhere), "--predictions", str(tmp_path)]) == EXIT_BAD_INPUT
    )
    assert capsys.readouterr().err == f"grainsim: error: --dataset {nowhere}: not a directory\n"


# -- the cart pose a prediction may carry ---------------------------------------------------


def _true_pose(frame: Any) -> np.ndarray:
    return np.asarray(frame.meta["T_world_cart"], dtype=np.float64).reshape(4, 4)


def _offset(x: float, y: float, yaw_deg: float) -> np.ndarray:
    a = math.radians(yaw_deg)
    T = np.eye(4)
    T[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    T[:2, 3] = (x, y)
    return T


def _pitch(deg: float) -> np.ndarray:
    a = math.radians(deg)
    T = np.eye(4)
    T[[0, 0, 2, 2], [0, 2, 0, 2]] = (math.cos(a), math.sin(a), -math.sin(a), math.cos(a))
    return T


def write_posed(pred: Path, frame: Any, T_world_cart: Any, fmt: str = "npz") -> Path:
    """The truth as an IPM file carrying ``T_world_cart`` (written as given: the ``.npz``
    member ``T_world_cart``, the ``.json`` key ``"T_world_cart"``)."""
    path = write_ipm(pred, frame, 0.0, fmt)
    if fmt == "npz":
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        np.savez(path, **arrays, T_world_cart=T_world_cart)
    else:
        doc = json.loads(path.read_text(encoding="utf-8"))
        given = isinstance(T_world_cart, list | str)
        doc["T_world_cart"] = T_world_cart if given else np.asarray(T_world_cart).tolist()
        path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def test_dataset_holds_each_frames_true_cart_pose(dataset, frames):
    """The manifest's ``T_world_cart`` is the cart pose of the scenario's world at the
    frame's time."""
    from scenes import load_scenario

    scenario = load_scenario(str(dataset.parent / "small.yaml"))
    for frame in frames:
        assert np.array_equal(_true_pose(frame), scenario.world_at(frame.t_s).T_world_cart)


def test_a_pose_read_back_is_the_pose_written_in_npz_and_json(frames, tmp_path):
    from grainsim.predictions import read_ipm_prediction

    T = _true_pose(frames[0]) @ _offset(0.123456789, -0.987654321, 1.234567)
    for fmt in ("npz", "json"):
        pred = tmp_path / fmt
        pred.mkdir()
        write_posed(pred, frames[0], T, fmt)
        prediction, _, problem = read_ipm_prediction(pred, frame_id(frames[0].index))
        assert problem is None
        assert prediction is not None
        assert np.array_equal(prediction.T_world_cart, T), fmt
        write_ipm(pred, frames[0], 0.0, fmt)  # no pose
        prediction, _, _ = read_ipm_prediction(pred, frame_id(frames[0].index))
        assert prediction is not None
        assert prediction.T_world_cart is None


def test_a_known_pose_offset_is_the_frames_pose_error(dataset, frames, tmp_path, capsys):
    """Frame 0 (npz) 0.5 m and 3° off, frame 1 (json) the truth pitched 4° (no yaw),
    frame 2 without a pose."""
    pred = tmp_path / "pred"
    pred.mkdir()
    write_posed(pred, frames[0], _true_pose(frames[0]) @ _offset(0.3, -0.4, -3.0), "npz")
    write_posed(pred, frames[1], _true_pose(frames[1]) @ _pitch(4.0), "json")
    write_ipm(pred, frames[2])
    rc, doc, err = score(capsys, dataset, pred)
    assert rc == 0
    assert err == ""
    rows = doc["frames"]
    assert rows[0]["rim_translation_error_m"] == pytest.approx(0.5, abs=1e-9)
    assert rows[0]["rim_yaw_error_deg"] == pytest.approx(3.0, abs=1e-9)
    assert rows[1]["rim_translation_error_m"] == pytest.approx(0.0, abs=1e-9)
    assert rows[1]["rim_yaw_error_deg"] == pytest.approx(0.0, abs=1e-9)
    assert rows[2]["rim_translation_error_m"] is None
    assert rows[2]["rim_yaw_error_deg"] is None
    pose = doc["overall"]["cart_pose"]
    assert pose["frames"] == 2
    assert pose["rim_translation_error_m"] == pytest.approx(0.25, abs=1e-9)
    assert pose["rim_yaw_error_deg"] == pytest.approx(1.5, abs=1e-9)
    with (pred / "scores.csv").open(encoding="utf-8", newline="") as f:
        table = list(csv.DictReader(f))
    assert float(table[0]["rim_translation_error_m"]) == rows[0]["rim_translation_error_m"]
    assert table[2]["rim_yaw_error_deg"] == ""


def test_without_any_pose_the_pose_summary_is_empty(dataset, frames, tmp_path, capsys):
    pred = tmp_path / "pred"
    pred.mkdir()
    write_ipm(pred, frames[0])
    _, doc, _ = score(capsys, dataset, pred)
    assert doc["overall"]["cart_pose"] == {
        "frames": 0,
        "rim_translation_error_m": None,
        "rim_yaw_error_deg": None,
    }


_REFLECTED = np.diag([1.0, -1.0, 1.0, 1.0])
_SCALED = np.diag([1.0, 1.0, 1.0 + 1e-5, 1.0])
_NAN = np.where(np.eye(4) > 0, np.nan, 0.0)
_FAR = np.eye(4)
_FAR[0, 3] = 1e151
#: case → (format, pose as written, words of the reason).
BAD_POSES: dict[str, tuple[str, Any, str]] = {
    "npz_shape": ("npz", np.eye(4)[:3], "T_world_cart must have shape (4, 4), got (3, 4)"),
    "npz_bool": ("npz", np.eye(4, dtype=bool), "T_world_cart must be a (4, 4) array of numbers"),
    "npz_nan": ("npz", _NAN, "T_world_cart must be finite"),
    "npz_reflection": ("npz", _REFLECTED, "determinant"),
    "npz_scaled": ("npz", _SCALED, "not orthonormal"),
    "npz_far": ("npz", _FAR, "translation must be within ±1e+150 m"),
    "json_rows": ("json", [[1.0, 0.0, 0.0, 0.0]] * 3, "4 lists of 4 numbers"),
    "json_text": ("json", "identity", "4 lists of 4 numbers"),
    "json_bool": ("json", [[True, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "numbers"),
    "json_scaled": ("json", _SCALED, "not orthonormal"),
    "json_far": ("json", _FAR, "translation must be within ±1e+150 m"),
    "json_bottom": ("json", np.eye(4) + np.eye(4, k=-3), "bottom row (0, 0, 0, 1)"),
}


@pytest.mark.parametrize("case", sorted(BAD_POSES))
def test_a_bad_pose_makes_the_frame_malformed(case, dataset, frames, tmp_path, capsys):
    fmt, T, reason = BAD_POSES[case]
    pred = tmp_path / "pred"
    pred.mkdir()
    for frame in frames[:2]:
        write_posed(pred, frame, _true_pose(frame))
    path = write_posed(pred, frames[2], T, fmt)
    rc, doc, err = score(capsys, dataset, pred)
    assert rc == 0
    assert [r["prediction"] for r in doc["frames"]] == ["ok", "ok", "malformed"]
    assert doc["frames"][2]["mae_m"] is None
    (problem,) = doc["problems"]
    assert (problem["file"], problem["kind"], problem["prediction"]) == (
        path.name,
        "malformed",
        "ipm",
    )
    assert reason in problem["reason"], problem["reason"]
    assert "T_world_cart" in problem["reason"]
    assert f"{path.name}: malformed" in err
    assert doc["overall"]["cart_pose"]["frames"] == 2
    assert doc["overall"]["cart_pose"]["rim_translation_error_m"] == pytest.approx(0, abs=1e-9)
