"""The dataset contract of :mod:`grainsim.dataset_format`: a tiny dataset written by the
library holds exactly the names the module lists, coded as it says; the loader and the
scorer refuse a folder of another format naming the module's tag; the label palette and
legend and the LiDAR methods come from the renderer and the sensor."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

import grainsim.dataset_format as fmt
from grainsim.dataset_writer import plan_job, run_dataset
from grainsim.datasets import load
from grainsim.errors import InputError
from grainsim.pcd import read_pcd
from grainsim.scoring import open_dataset
from render.geometry import LABEL_COLOURS, Label
from scenes import load_scenario
from sensors.lidar import METHODS

SCENARIO = """
extends: default
duration_s: 10.0
unload:
  waypoints: [[0.0, 2.5], [10.0, 2.0]]
  stop_s: 10
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 64
    height_px: 36
    hfov_deg: 130.0
    baseline_m: 0.20
lidars:
  - name: benchmark
    preset: velodyne_vlp16
    mount: {kind: cart, xyz_m: [0.0, -1.75, 2.97], yaw_deg: 90.0, pitch_deg: 65.0}
"""


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("format")
    scenario = folder / "tiny.yaml"
    scenario.write_text(SCENARIO, encoding="utf-8")
    job = plan_job(load_scenario(scenario), 2, folder / "ds")
    run_dataset(job, quiet=True)
    return Path(job.out)


def test_the_dataset_holds_exactly_the_names_the_module_lists(dataset: Path) -> None:
    assert sorted(p.name for p in dataset.iterdir()) == sorted(fmt.DATASET_ENTRIES)
    record = json.loads((dataset / fmt.DATASET_RECORD).read_text(encoding="utf-8"))
    assert (record["format"], record["version"]) == (fmt.DATASET_FORMAT, fmt.DATASET_VERSION)
    assert (record["cameras"], record["lidars"]) == (["ipm"], ["benchmark"])
    assert record["sensors"] == list(fmt.SENSORS)
    assert record["lidar_method"] == fmt.DEFAULT_LIDAR_METHOD
    frames = dataset / fmt.FRAMES_DIR
    assert sorted(p.name for p in frames.iterdir()) == [fmt.frame_id(0), fmt.frame_id(1)]
    expected = fmt.frame_files(record["cameras"], record["lidars"])
    assert len(expected) == 1 + 1 + len(fmt.CAMERA_FILE_SUFFIXES)
    for k in range(2):
        folder = fmt.frame_dir(dataset, k)
        assert sorted(p.name for p in folder.iterdir()) == sorted([*expected, fmt.FRAME_RECORD])
        row = json.loads((folder / fmt.FRAME_RECORD).read_text(encoding="utf-8"))
        assert row["files"] == {name: fmt.frame_path(k, name) for name in expected}
        for name in ("cart", "combine", "tractor", "benchmark", "ipm_left"):
            assert len(row[fmt.pose_key(name)]) == 16
    import pyarrow.parquet as pq

    columns = pq.read_table(dataset / fmt.MANIFEST).column_names
    files = sorted(c for c in columns if c.startswith(fmt.FILE_COLUMN_PREFIX))
    assert files == sorted(fmt.FILE_COLUMN_PREFIX + name for name in expected)


def test_the_files_are_coded_as_the_module_says(dataset: Path) -> None:
    assert (dataset / fmt.LEGEND).read_text(encoding="utf-8") == fmt.legend_json()
    folder = fmt.frame_dir(dataset, 0)
    with np.load(folder / fmt.HEIGHTMAP_FILE) as h:
        assert list(h.keys()) == list(fmt.HEIGHTMAP_ARRAYS)
    assert tuple(read_pcd(folder / fmt.lidar_file("benchmark"))) == fmt.LIDAR_FIELDS
    labels_png = folder / fmt.camera_file("ipm", "labels.png")
    with Image.open(labels_png) as labels:
        assert labels.mode == "L"
        ids_pil = np.asarray(labels)
    # Cityscapes-style labelIds: OpenCV and PIL both return the ids, which the loader gives.
    ids_cv2 = cv2.imread(str(labels_png), cv2.IMREAD_UNCHANGED)
    frame = load(dataset)[0]
    ids = frame.stereo["ipm"].labels
    assert (ids_cv2.dtype, ids_cv2.shape) == (np.uint8, (36, 64))
    np.testing.assert_array_equal(ids_cv2, ids)
    np.testing.assert_array_equal(ids_pil, ids)
    assert {int(Label.CART), int(Label.GRAIN)} <= set(np.unique(ids).tolist())
    with Image.open(folder / fmt.camera_file("ipm", "labels_colour.png")) as picture:
        assert picture.mode == "RGB"
        colours = np.asarray(picture)
    for label, colour in LABEL_COLOURS.items():
        assert (colours[ids == int(label)] == colour).all()
    depth = np.load(folder / fmt.camera_file("ipm", "depth.npy"))
    coded = cv2.imread(str(folder / fmt.camera_file("ipm", "depth.png")), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(coded, fmt.kitti_uint16(depth))
    np.testing.assert_array_equal(frame.stereo["ipm"].depth_m, depth)
    assert set(frame.lidar) == {"benchmark"}


def test_loader_and_scorer_refuse_another_format_naming_the_tag(
    dataset: Path, tmp_path: Path
) -> None:
    other = tmp_path / "other"
    shutil.copytree(dataset, other)
    record = json.loads((other / fmt.DATASET_RECORD).read_text(encoding="utf-8"))
    record["format"] = "kitti"
    (other / fmt.DATASET_RECORD).write_text(json.dumps(record), encoding="utf-8")
    problem = f"{fmt.DATASET_RECORD} format must be {fmt.DATASET_FORMAT!r}, got 'kitti'"
    with pytest.raises(ValueError, match="not a grainsim dataset") as info:
        load(other)
    assert str(info.value) == f"{other}: not a grainsim dataset ({problem})"
    with pytest.raises(InputError) as refused:
        open_dataset(other)
    assert str(refused.value) == f"dataset_dir {other}: not a grainsim dataset ({problem})"
    assert len(load(dataset)) == 2


def test_kitti_coding_round_trips_within_half_a_step() -> None:
    values = np.array([[0.0, -1.0, np.nan, np.inf], [1e-4, 0.5, 12.3456, 255.99]])
    coded = fmt.kitti_uint16(values)
    assert coded.dtype == np.uint16
    assert coded[0].tolist() == [0, 0, 0, 0]
    assert coded[1, 0] == 1  # a valid value that would round to 0 stays valid
    decoded = fmt.kitti_decode(coded)
    assert np.isnan(decoded[0]).all()
    ok = values[1, 1:]
    assert np.max(np.abs(decoded[1, 1:] - ok)) <= 0.5 / fmt.KITTI_SCALE
    assert fmt.kitti_uint16(np.array([300.0]))[0] == 0  # beyond 16 bits: invalid


def test_palette_legend_and_lidar_methods_come_from_the_renderer_and_the_sensor() -> None:
    palette = fmt.label_palette()
    assert palette.shape == (256, 3)
    for label, colour in LABEL_COLOURS.items():
        assert tuple(palette[int(label)]) == colour
    assert not palette[len(Label) :].any()
    legend = json.loads(fmt.legend_json())
    assert legend == {
        str(int(label)): {"name": label.name.lower(), "rgb": list(LABEL_COLOURS[label])}
        for label in Label
    }
    assert legend[str(int(Label.GRAIN))]["name"] == fmt.label_name(Label.GRAIN) == "grain"
    assert sorted(fmt.LIDAR_METHODS) == sorted(METHODS)
    assert fmt.LIDAR_METHODS[0] == fmt.DEFAULT_LIDAR_METHOD


def test_camera_file_refuses_a_file_the_format_does_not_have() -> None:
    assert fmt.camera_file("ipm", "left.png") == "ipm_left.png"
    with pytest.raises(ValueError, match=r"suffix must be one of left\.png, .*got 'top\.png'"):
        fmt.camera_file("ipm", "top.png")


def test_library_refuses_bad_requests_naming_the_parameter(dataset: Path) -> None:
    scenario = load_scenario("default")
    cases = [
        ({"frames": 0}, "frames must be an integer >= 1, got 0"),
        ({"lidar_method": "sonar"}, "lidar_method 'sonar': must be one of raycast, depth_images"),
        ({"sensors": ["radar"]}, "sensors radar: unknown sensor 'radar' (allowed: stereo, lidar)"),
    ]
    for kwargs, message in cases:
        call = {"frames": 1, **kwargs}
        with pytest.raises(InputError) as info:
            plan_job(scenario, out=dataset.parent / "never", **call)
        assert str(info.value) == message
    job = plan_job(scenario, 3, dataset)
    with pytest.raises(InputError) as info:
        run_dataset(job, quiet=True)
    assert str(info.value) == (
        f"out {dataset}: already holds a dataset; pass resume to continue it or overwrite to "
        "replace it"
    )
    options = {"out": "--out", "resume": "--resume", "overwrite": "--overwrite"}
    assert info.value.worded(options) == (
        f"--out {dataset}: already holds a dataset; pass --resume to continue it or "
        "--overwrite to replace it"
    )
    assert not (dataset.parent / "never").exists()
