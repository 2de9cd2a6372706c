"""``grainsim score`` on hostile prediction files: a FIFO, a symlink to ``/dev/zero``, a file
over the size cap, JSON nested 200,000 deep, a timestamp of 10**400, an ``.npz`` or
``.npy`` whose header declares a 10^6 × 10^6 array, a PNG that claims 100,000 × 100,000
pixels, heights float32 cannot hold. Each becomes one listed malformed file (or, for a
height of 1e39 m, a confidently wrong frame) and the run ends normally, under a memory
limit and a timeout; names with control characters are printed quoted; an ``--out`` that
cannot be written is refused before any frame is scored.
"""

from __future__ import annotations

import json
import os
import stat
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bounded import run

import grainsim.datasets
from grainsim.dataset_writer import plan_job, run_dataset
from grainsim.predictions import MAX_HEIGHT_M, MAX_JSON_BYTES, MAX_NPZ_BYTES
from ipm_eval import IPMOutput
from scenes import load_scenario

FRAMES = 6
SCENARIO = """
extends: default
duration_s: 12.0
unload:
  waypoints: [[0.0, 2.5], [12.0, 2.0]]
  stop_s: 12
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 64
    height_px: 36
    hfov_deg: 130.0
    baseline_m: 0.20
lidars: []
"""
HUGE = 1_000_000


def tree(root: Path) -> dict[str, Any]:
    """Every entry under ``root``: a file's bytes, a symlink's target, or its kind (a FIFO is
    never opened)."""
    out: dict[str, Any] = {}
    for p in sorted(root.rglob("*")):
        mode = p.lstat().st_mode
        if stat.S_ISLNK(mode):
            out[str(p.relative_to(root))] = ("symlink", os.readlink(p))
        elif stat.S_ISREG(mode):
            out[str(p.relative_to(root))] = p.read_bytes()
        else:
            out[str(p.relative_to(root))] = stat.S_IFMT(mode)
    return out


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("hostile_score")
    scenario = folder / "tiny.yaml"
    scenario.write_text(SCENARIO, encoding="utf-8")
    job = plan_job(load_scenario(scenario), FRAMES, folder / "ds")
    run_dataset(job, quiet=True)
    return Path(job.out)


@pytest.fixture(scope="module")
def frames(dataset: Path) -> list[grainsim.datasets.Frame]:
    return list(grainsim.datasets.load(dataset))


def message(frame: grainsim.datasets.Frame) -> IPMOutput:
    return IPMOutput(frame.ipm_heights_m, frame.ipm_impact_cell, "active", frame.t_s)


def cell_array(good: IPMOutput) -> np.ndarray:
    """The ``impact_cell`` array of :meth:`IPMOutput.to_npz`."""
    cell = good.impact_cell
    return np.zeros(0, np.int64) if cell is None else np.array(cell, dtype=np.int64)


def seen_cell(frame: grainsim.datasets.Frame) -> tuple[int, int]:
    i, j = np.argwhere(np.isfinite(frame.ipm_heights_m))[0]
    return int(i), int(j)


def npz_declaring(path: Path, frame: grainsim.datasets.Frame, key: str, header: dict) -> None:
    """An IPM ``.npz`` of ``frame`` whose member ``key`` declares ``header`` (shape, dtype)
    and holds only a few bytes of data."""
    good = message(frame)
    arrays = {
        "heights_m": good.heights_m,
        "mask": good.mask,
        "status": np.array(good.status),
        "timestamp_s": np.array(good.timestamp_s),
        "impact_cell": cell_array(good),
    }
    with zipfile.ZipFile(path, "w") as archive:
        for name, array in arrays.items():
            with archive.open(f"{name}.npy", "w") as member:
                if name == key:
                    np.lib.format.write_array_header_1_0(member, header)
                    member.write(b"\0" * 64)
                else:
                    np.lib.format.write_array(member, array, allow_pickle=False)


def png_claiming(path: Path, width: int, height: int) -> None:
    """A PNG signature and a 16-bit grey IHDR of ``width`` × ``height`` pixels, no image data."""
    ihdr = struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    crc = struct.pack(">I", zlib.crc32(chunk))
    end = b"IEND"
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + struct.pack(">I", len(ihdr))
        + chunk
        + crc
        + struct.pack(">I", 0)
        + end
        + struct.pack(">I", zlib.crc32(end))
    )


def npy_declaring(path: Path, shape: tuple[int, ...]) -> None:
    with path.open("wb") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f4", "fortran_order": False, "shape": shape}
        )
        f.write(b"\0" * 64)


def score(work: Path, dataset: Path, pred: Path, *extra: str) -> tuple[dict[str, Any], list[str]]:
    """Run ``grainsim score`` (exit status 0 expected); the scores file and stderr lines.
    Nothing but the scores files is written."""
    before = tree(work)
    done = run(work, "score", "--dataset", str(dataset), "--predictions", str(pred), *extra)
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    assert all(line.startswith("grainsim: warning: ") for line in lines), lines
    assert all(line.isprintable() for line in done.stdout.splitlines())
    after = tree(work)
    written = {k for k in after if k not in before or after[k] != before[k]}
    relative = pred.relative_to(work)
    assert written <= {str(relative / "scores.json"), str(relative / "scores.csv")}, written
    doc = json.loads((pred / "scores.json").read_text(encoding="utf-8"))
    return doc, lines


def reasons(doc: dict[str, Any]) -> dict[str, str]:
    return {p["file"]: p["reason"] for p in doc["problems"] if p["kind"] == "malformed"}


@pytest.fixture
def work(tmp_path: Path) -> Path:
    (tmp_path / "pred").mkdir()
    (tmp_path / "a_file").write_text("not a directory\n", encoding="utf-8")
    return tmp_path


def test_fifos_devices_and_files_over_the_cap_are_listed_and_the_run_ends(
    work: Path, dataset: Path, frames: list[grainsim.datasets.Frame]
) -> None:
    pred = work / "pred"
    os.mkfifo(pred / "000000.json")
    os.mkfifo(pred / "000000_disparity.png")
    (pred / "000001.npz").symlink_to("/dev/zero")
    (pred / "000002.json").symlink_to("/dev/zero")
    with (pred / "000003.npz").open("wb") as f:  # sparse: a zip header, then a hole
        f.write(b"PK\x03\x04")
        f.truncate(MAX_NPZ_BYTES + 1)
    padded = json.dumps(message(frames[4]).to_dict()) + " " * MAX_JSON_BYTES
    (pred / "000004.json").write_text(padded, encoding="utf-8")
    message(frames[5]).to_npz(pred / "000005.npz")
    (pred / "000005_disparity.npy").symlink_to("/dev/zero")
    doc, lines = score(work, dataset, pred, "--quiet")
    assert [r["prediction"] for r in doc["frames"]] == ["malformed"] * 5 + ["ok"]
    assert doc["frames"][5]["mae_m"] == 0
    assert [r["disparity"] for r in doc["frames"]] == ["malformed"] + ["none"] * 4 + ["malformed"]
    why = reasons(doc)
    assert why["000000.json"] == "not a regular file (a FIFO); only regular files are read"
    assert why["000000_disparity.png"] == why["000000.json"]
    device = "not a regular file (a character device); only regular files are read"
    assert why["000001.npz"] == why["000002.json"] == why["000005_disparity.npy"] == device
    assert why["000003.npz"] == f"{MAX_NPZ_BYTES + 1} bytes, larger than the 64 MiB read at most"
    assert why["000004.json"] == f"{len(padded)} bytes, larger than the 1 MiB read at most"
    for name, reason in why.items():
        assert f"grainsim: warning: predictions: {name}: malformed: {reason}" in lines


def test_nesting_huge_numbers_and_huge_declared_arrays_are_listed_and_the_run_ends(
    work: Path, dataset: Path, frames: list[grainsim.datasets.Frame]
) -> None:
    pred = work / "pred"
    depth = 200_000
    (pred / "000000.json").write_text("[" * depth + "]" * depth, encoding="utf-8")
    doc1 = message(frames[1]).to_dict()
    doc1["timestamp_s"] = 10**400
    (pred / "000001.json").write_text(json.dumps(doc1), encoding="utf-8")
    big = {"descr": "<f4", "fortran_order": False, "shape": (HUGE, HUGE)}
    npz_declaring(pred / "000002.npz", frames[2], "heights_m", big)
    many = {"descr": "<f8", "fortran_order": False, "shape": (HUGE, HUGE)}
    npz_declaring(pred / "000003.npz", frames[3], "timestamp_s", many)
    doc4 = message(frames[4]).to_dict()
    i, j = seen_cell(frames[4])
    doc4["heights_m"][i][j] = 10**400
    (pred / "000004.json").write_text(json.dumps(doc4), encoding="utf-8")
    message(frames[5]).to_npz(pred / "000005.npz")
    npy_declaring(pred / "000001_disparity.npy", (HUGE, HUGE))
    png_claiming(pred / "000005_disparity.png", 100_000, 100_000)
    doc, lines = score(work, dataset, pred, "--quiet")
    assert [r["prediction"] for r in doc["frames"]] == ["malformed"] * 5 + ["ok"]
    why = reasons(doc)
    assert why["000000.json"] == "IPM JSON text nests arrays or objects too deeply to parse"
    assert why["000001.json"] == "int too large to convert to float"
    assert why["000002.npz"] == (
        f"IPM npz heights_m must have shape (32, 18), got {(HUGE, HUGE)} (declared)"
    )
    assert why["000003.npz"] == (
        f"IPM npz timestamp_s declares a float64 array of shape {(HUGE, HUGE)} "
        "(8000000000000 bytes); at most 4608 bytes are read"
    )
    assert why["000004.json"] == "int too large to convert to float"
    assert why["000001_disparity.npy"] == (
        f"shape {(HUGE, HUGE)}, but the ground truth is (36, 64) (H, W)"
    )
    assert why["000005_disparity.png"] == (
        "shape (100000, 100000), but the ground truth is (36, 64) (H, W)"
    )
    assert len(lines) == len(why) + 1  # and the counts


def test_heights_float32_cannot_hold_are_wrong_heights_and_non_finite_ones_malformed(
    work: Path, dataset: Path, frames: list[grainsim.datasets.Frame]
) -> None:
    pred = work / "pred"
    cells = [seen_cell(f) for f in frames]
    for k, literal in ((0, "1e39"), (1, "1e6"), (3, "1e400"), (5, "1e200")):
        doc = message(frames[k]).to_dict()
        i, j = cells[k]
        doc["heights_m"][i][j] = "HEIGHT"
        text = json.dumps(doc).replace('"HEIGHT"', literal)
        (pred / f"{frame_name(k)}.json").write_text(text, encoding="utf-8")
    for k, dtype, value in ((2, np.float64, 1e39), (4, np.float32, np.inf)):
        good = message(frames[k])
        heights = good.heights_m.astype(dtype)
        heights[cells[k]] = value
        np.savez(
            pred / f"{frame_name(k)}.npz",
            heights_m=heights,
            mask=good.mask,
            status=np.array("active"),
            timestamp_s=np.array(good.timestamp_s),
            impact_cell=cell_array(good),
        )
    doc, _ = score(work, dataset, pred, "--quiet")
    rows = doc["frames"]
    assert [r["prediction"] for r in rows] == [
        "ok",
        "ok",
        "ok",
        "malformed",
        "malformed",
        "malformed",
    ]
    for k, value in ((0, 1e39), (1, 1e6), (2, 1e39)):
        row, frame = rows[k], frames[k]
        n = int(np.isfinite(frame.ipm_heights_m).sum())
        truth = float(frame.ipm_heights_m[cells[k]])
        assert (row["n_cells"], row["n_truth_cells"], row["coverage"]) == (n, n, 1.0), k
        assert row["mae_m"] == pytest.approx((value - truth) / n, rel=1e-12), k
        assert row["bias_m"] == pytest.approx((value - truth) / n, rel=1e-12), k
        assert row["confidently_wrong"] is True, k
    assert doc["overall"]["confidently_wrong_frames"] == 3
    why = reasons(doc)
    assert why["000003.json"].startswith(
        "IPM mask is true at 1 cells whose heights_m is not finite"
    )
    i, j = cells[4]
    assert why["000004.npz"] == (
        f"IPM mask is true at 1 cells whose heights_m is not finite (first: cell ({i}, {j}))"
    )
    i, j = cells[5]
    assert why["000005.json"] == (
        f"IPM heights_m must be within ±{MAX_HEIGHT_M:g} m where the mask is true, got 1e+200 m "
        f"at cell ({i}, {j})"
    )


def frame_name(k: int) -> str:
    return f"{k:06d}"


@pytest.mark.parametrize("name", ["\x1b[31mred\x1b[0m.json", "two\nlines.npz", "bell\x07.png"])
def test_file_names_with_control_characters_are_printed_quoted(
    work: Path, dataset: Path, frames: list[grainsim.datasets.Frame], name: str
) -> None:
    pred = work / "pred\x1b[2J"
    pred.mkdir()
    for frame in frames[:4]:
        message(frame).to_npz(pred / f"{frame_name(frame.index)}.npz")
    np.savez(pred / "000004.npz", heights_m=frames[4].ipm_heights_m)  # no mask: malformed
    (pred / name).write_text("{}", encoding="utf-8")
    doc, lines = score(work, dataset, pred, "--quiet")
    problems = {p["file"]: p for p in doc["problems"]}
    assert problems[name]["kind"] == "unmatched"  # the file keeps its name in the scores
    assert f"grainsim: warning: predictions: {name!r}: unmatched: " in "\n".join(lines)
    assert all(line.isprintable() for line in lines), lines
    assert len(lines) == len(doc["problems"]) + 1  # one line each, and the counts
    assert problems["000004.npz"]["kind"] == "malformed"


def test_an_out_that_cannot_be_written_is_refused_before_any_frame_is_scored(
    work: Path, dataset: Path, frames: list[grainsim.datasets.Frame]
) -> None:
    pred = work / "pred"
    message(frames[0]).to_npz(pred / "000000.npz")
    (work / "table.csv").mkdir()
    cases = [
        ("a_file/scores.json", "--out a_file/scores.json: cannot write a file there: a_file is "
         "not a directory"),
        ("table.json", "--out table.csv: cannot write a file there: it is a directory"),
    ]  # fmt: skip
    if Path("/proc/self").is_dir() and not os.access("/proc/self", os.W_OK):
        cases.append(
            (
                "/proc/self/scores.json",
                "--out /proc/self/scores.json: cannot write a file there: /proc/self is not "
                "writable",
            )
        )
    before = tree(work)
    for out, message_text in cases:
        # no --quiet: a progress bar would show that scoring had started
        done = run(work, "score", "--dataset", str(dataset), "--predictions", "pred", "--out", out)
        assert "Traceback" not in done.stderr, done.stderr
        assert done.returncode == 2, done.stderr
        assert done.stderr.splitlines() == [f"grainsim: error: {message_text}"]
        assert done.stdout == ""
    assert tree(work) == before
