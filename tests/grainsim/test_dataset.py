"""``grainsim dataset``: layout and manifest, loading back, the same bytes on 1 or 2
workers and on Ray, resuming after SIGKILL, refusing bad input with nothing written."""

from __future__ import annotations

import hashlib
import json
import operator
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from grainsim.cli import main
from grainsim.errors import EXIT_BAD_INPUT

FRAMES = 4
DURATION_S = 30.0
SCENARIO = f"""
extends: default
duration_s: {DURATION_S}
unload:
  waypoints: [[0.0, 2.5], [30.0, 0.0]]
  stop_s: 30
cameras:
  - name: ipm
    mount: {{kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}}
    width_px: 320
    height_px: 180
    hfov_deg: 130.0
    baseline_m: 0.20
lidars:
  - name: benchmark
    preset: velodyne_vlp16
    mount: {{kind: cart, xyz_m: [0.0, -1.75, 2.97], yaw_deg: 90.0, pitch_deg: 65.0}}
"""
RANDOMIZE = """
lighting: {presets: [day, dusk_dust, overcast_rain], sun_azimuth_deg: [0, 360]}
dust: {density_per_m3: [0, 2000]}
lens_dirt: {count: [0, 500]}
rain: {count: [0, 3]}
cart: [parker_1348, brandt_1020xr]
initial_fill: {level_m: [0.0, 0.6]}
camera_mount: {along_tube: 0.03, pitch_deg: 1.0}
"""


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("inputs")
    scenario, spec = folder / "small.yaml", folder / "rand.yaml"
    scenario.write_text(SCENARIO, encoding="utf-8")
    spec.write_text(RANDOMIZE, encoding="utf-8")
    return scenario, spec


def command(inputs: tuple[Path, Path], out: Path, *extra: str) -> list[str]:
    scenario, spec = inputs
    return [
        "dataset",
        str(scenario),
        "--frames",
        str(FRAMES),
        "--out",
        str(out),
        "--randomize",
        str(spec),
        "--quiet",
        *extra,
    ]


def digests(folder: Path) -> dict[str, str]:
    """sha256 of every file but the dataset card, by path relative to ``folder``."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != "README.md"
    }


@pytest.fixture(scope="module")
def reference(inputs, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reference") / "ds"
    assert main(command(inputs, out, "--workers", "1")) == 0
    return out


def test_layout_manifest_and_card(reference):
    import pyarrow.parquet as pq

    rows = pq.read_table(reference / "manifest.parquet").to_pylist()
    assert [r["index"] for r in rows] == list(range(FRAMES))
    for k, row in enumerate(rows):
        slot = DURATION_S / FRAMES
        assert k * slot <= row["t_s"] <= (k + 1) * slot, k
        assert row["seed"] == 0
        assert row["cart"] in ("Parker 1348", "Brandt 1020XR")
        assert row["lighting"] in ("day", "dusk_dust", "overcast_rain")
        assert 0.0 <= row["dust_density_per_m3"] <= 2000.0
        assert len(row["T_world_cart"]) == 16
        assert row["fill_volume_m3"] > 0.0
        frame = json.loads((reference / f"frames/{k:06d}/frame.json").read_text("utf-8"))
        files = {name for key, name in row.items() if key.startswith("file_")}
        assert files == {f"frames/{k:06d}/{n}" for n in frame["files"]}
        listed = {p.name for p in (reference / f"frames/{k:06d}").iterdir()}
        assert listed == {*frame["files"], "frame.json"}
        assert set(frame["files"]) == {
            "benchmark.pcd",
            "heightmap.npz",
            *(
                f"ipm_{n}"
                for n in (
                    "left.png",
                    "right.png",
                    "depth.npy",
                    "depth.png",
                    "disparity.png",
                    "labels.png",
                    "labels_colour.png",
                    "calib.json",
                    "calib.txt",
                )
            ),
        }
    top = sorted(p.name for p in reference.iterdir())
    assert top == ["README.md", "dataset.json", "frames", "labels_legend.json", "manifest.parquet"]
    assert sorted(p.name for p in (reference / "frames").iterdir()) == [
        f"{k:06d}" for k in range(FRAMES)
    ]
    card = (reference / "README.md").read_text("utf-8")
    assert f"| frames | {FRAMES}," in card
    assert "initial_fill: {level_m: [0.0, 0.6]}" in card
    assert " UTC " in card


def test_load_gives_frames_back_as_arrays(reference):
    import open3d as o3d
    from PIL import Image

    from grainsim.datasets import load

    data = load(reference)
    assert len(data) == FRAMES
    frames = list(data)
    assert [f.index for f in frames] == list(range(FRAMES))
    f = data[-1]
    ipm = f.stereo["ipm"]
    folder = reference / f"frames/{FRAMES - 1:06d}"
    np.testing.assert_array_equal(ipm.left, np.asarray(Image.open(folder / "ipm_left.png")))
    assert ipm.left.shape == (180, 320, 3)
    assert ipm.right.dtype == np.uint8
    assert ipm.depth_m.dtype == np.float32
    assert ipm.labels.shape == (180, 320)
    # disparity (1/256 px steps) is f·B/Z of the stored depth wherever it is valid
    valid = np.isfinite(ipm.disparity_px)
    assert valid.mean() > 0.5
    expected = ipm.rig.left.fx * ipm.rig.baseline_m / ipm.depth_m[valid].astype(np.float64)
    assert np.max(np.abs(ipm.disparity_px[valid] - expected)) <= 0.5 / 256 + 1e-4
    # the depth PNG decodes to the depth within its 1/256 m step
    depth_png = f.meta["file_ipm_depth.png"]
    from grainsim.datasets import _kitti_png, kitti_decode

    decoded = kitti_decode(_kitti_png(reference / depth_png))
    ok = np.isfinite(decoded)
    assert np.max(np.abs(decoded[ok] - ipm.depth_m[ok])) <= 0.5 / 256 + 1e-4
    lidar = f.lidar["benchmark"]
    assert len(lidar.xyz) == f.meta["benchmark_points"] > 0
    np.testing.assert_allclose(np.linalg.norm(lidar.xyz, axis=1), lidar.range_m, rtol=1e-5)
    assert set(np.unique(lidar.ring)) <= set(range(16))
    o3d_points = np.asarray(o3d.io.read_point_cloud(str(folder / "benchmark.pcd")).points)
    np.testing.assert_array_equal(o3d_points, lidar.xyz.astype(np.float64))
    assert f.ipm_heights_m.shape == (32, 18)
    assert f.heightmap.valid.any()
    assert abs(f.t_s - f.meta["t_s"]) == 0.0


def test_two_workers_write_the_same_bytes(reference, inputs, tmp_path):
    out = tmp_path / "two"
    assert main(command(inputs, out, "--workers", "2")) == 0
    assert digests(out) == digests(reference)


def test_ray_writes_the_same_bytes(reference, inputs, tmp_path):
    ray = pytest.importorskip("ray")
    from grainsim.parallel import Executor

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        with Executor(ray="auto") as ex:
            assert ex.backend == "ray"
            assert list(ex.map(operator.neg, range(5), ordered=True)) == [(k, -k) for k in range(5)]
        out = tmp_path / "ray"
        assert main(command(inputs, out, "--ray", "auto")) == 0
        assert ray.is_initialized()  # the caller's Ray is left running
    finally:
        ray.shutdown()
    assert digests(out) == digests(reference)


def test_sigkill_mid_run_then_resume_gives_the_same_bytes(reference, inputs, tmp_path, capsys):
    out = tmp_path / "killed"
    run = subprocess.Popen(
        [sys.executable, "-m", "grainsim", *command(inputs, out, "--workers", "1")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120.0
        while not (out / "frames/000001").exists():
            assert run.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline, "no frame appeared within 120 s"
            time.sleep(0.02)
    finally:
        os.killpg(run.pid, signal.SIGKILL)
        run.wait()
    assert not (out / "manifest.parquet").exists(), "the run finished before the kill"
    for folder in (out / "frames").iterdir():
        if folder.name.startswith("."):
            continue  # a temporary frame: not counted
        row = json.loads((folder / "frame.json").read_text("utf-8"))
        assert {p.name for p in folder.iterdir()} == {*row["files"], "frame.json"}
        for name in row["files"]:
            ref = reference / "frames" / folder.name / name
            assert (folder / name).read_bytes() == ref.read_bytes(), (folder.name, name)
    capsys.readouterr()
    assert main(command(inputs, out)) == EXIT_BAD_INPUT
    assert "pass --resume" in capsys.readouterr().err
    assert main(command(inputs, out, "--resume")) == 0
    table = capsys.readouterr().out
    skipped = int(table.split("frames already complete")[1].split()[0])
    assert skipped >= 2
    assert digests(out) == digests(reference)


def test_resume_of_a_complete_dataset_rewrites_the_same_bytes_and_records_rerun(
    reference, inputs, tmp_path, capsys
):
    copy = tmp_path / "copy"
    shutil.copytree(reference, copy)
    rrd = tmp_path / "frames.rrd"
    assert main(command(inputs, copy, "--resume", "--rerun", str(rrd))) == 0
    table = capsys.readouterr().out
    assert "frames made              0" in table
    assert f"rerun recording          {FRAMES}      {rrd}" in table
    assert digests(copy) == digests(reference)
    assert rrd.read_bytes()[:4] == b"RRF2"  # rerun's file magic


def one_error_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("grainsim: error: ")
    return lines[0]


def test_existing_dataset_is_refused_and_untouched(reference, inputs, capsys):
    before = digests(reference)
    assert main(command(inputs, reference)) == EXIT_BAD_INPUT
    line = one_error_line(capsys)
    assert f"--out {reference}: already holds a dataset" in line
    scenario, spec = inputs
    other = ["dataset", str(scenario), "--frames", "5", "--out", str(reference), "--resume"]
    assert main([*other, "--randomize", str(spec), "--quiet"]) == EXIT_BAD_INPUT
    line = one_error_line(capsys)
    assert "holds a different dataset (frames differ)" in line
    assert digests(reference) == before


def test_bad_randomize_spec_exit_2_nothing_created(inputs, tmp_path, capsys):
    scenario, _ = inputs
    bad = tmp_path / "bad.yaml"
    bad.write_text("rain: {count: [0, 3]}\nlens_dirt: {cuont: 4}\n", encoding="utf-8")
    out = tmp_path / "never"
    args = ["dataset", str(scenario), "--frames", "2", "--out", str(out), "--randomize", str(bad)]
    assert main(args) == EXIT_BAD_INPUT
    line = one_error_line(capsys)
    assert line == (
        f"grainsim: error: {bad}: lens_dirt.cuont = 4: unknown key (allowed: count, size_mm); "
        "did you mean 'count'?"
    )
    assert not out.exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--sensors", "stereo,radar"], "unknown sensor 'radar' (allowed: stereo, lidar)"),
        (["--frames", "0"], "--frames must be an integer >= 1, got 0"),
        (["--workers", "2", "--ray", "auto"], "--workers and --ray exclude each other"),
    ],
)
def test_bad_arguments_exit_2_nothing_created(inputs, tmp_path, capsys, extra, message):
    scenario, _ = inputs
    out = tmp_path / "never"
    args = ["dataset", str(scenario), "--frames", "2", "--out", str(out), *extra]
    assert main(args) == EXIT_BAD_INPUT
    assert message in one_error_line(capsys)
    assert not out.exists()


def test_missing_ray_is_one_line_with_the_install_hint(inputs, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    out = tmp_path / "never"
    assert main(command(inputs, out, "--ray", "auto")) == EXIT_BAD_INPUT
    line = one_error_line(capsys)
    assert "Ray is not installed" in line
    assert "pip install 'grainsim[ray]'" in line
    assert not out.exists()


def test_non_dataset_folder_is_refused_even_with_overwrite(inputs, tmp_path, capsys):
    scenario, _ = inputs
    (tmp_path / "notes.txt").write_text("mine\n", encoding="utf-8")
    args = ["dataset", str(scenario), "--frames", "1", "--out", str(tmp_path), "--overwrite"]
    assert main(args) == EXIT_BAD_INPUT
    assert "holds no grainsim dataset" in one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_lidar_only_writes_no_images_and_overwrite_replaces(inputs, tmp_path, capsys):
    scenario, _ = inputs
    out = tmp_path / "lidar"
    base = ["dataset", str(scenario), "--out", str(out), "--sensors", "lidar"]
    assert main([*base, "--frames", "1", "--quiet"]) == 0
    capsys.readouterr()
    assert main([*base, "--frames", "2", "--overwrite"]) == 0
    captured = capsys.readouterr()
    assert "frames 2/2 [########################] 100%" in captured.err  # the progress bar
    assert "frames made              2" in captured.out
    for k in range(2):
        names = {p.name for p in (out / f"frames/{k:06d}").iterdir()}
        assert names == {"benchmark.pcd", "heightmap.npz", "frame.json"}
    assert json.loads((out / "dataset.json").read_text("utf-8"))["frames"] == 2
    shutil.rmtree(out)


def test_a_frame_that_fails_leaves_no_folder(inputs, tmp_path, monkeypatch):
    import grainsim.dataset_frame

    def disk_full(path, arrays):
        path.write_bytes(b"half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(grainsim.dataset_frame, "write_npz", disk_full)
    out = tmp_path / "failed"
    with pytest.raises(OSError, match="No space left"):
        main(command(inputs, out))
    assert list((out / "frames").iterdir()) == []


def test_load_refuses_an_unfinished_dataset(tmp_path):
    from grainsim.datasets import load

    with pytest.raises(FileNotFoundError, match=r"no manifest\.parquet"):
        load(tmp_path)
