"""MCAP export (:mod:`grainsim.mcap_export`): a two-frame dataset and a three-tick loop run
read back with the ``mcap`` reader and the ROS 2 decoder, every message decoded and
compared bit for bit to the dataset's files and the loop's own data; the same dataset
gives the same bytes; bad input is one error with nothing left behind."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from grainsim import mcap_export
from grainsim.dataset_writer import plan_job, run_dataset
from grainsim.datasets import load
from grainsim.errors import InputError
from grainsim.mcap_export import (
    LoopMcapRecorder,
    TickRecorders,
    write_dataset_mcap,
)
from scenes import load_scenario

FRAMES = 2
SCENARIO = """
extends: default
duration_s: 10.0
unload:
  waypoints: [[0.0, 2.5], [10.0, 0.0]]
  stop_s: 10
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 96
    height_px: 64
    hfov_deg: 130.0
    baseline_m: 0.20
lidars:
  - name: benchmark
    preset: velodyne_vlp16
    mount: {kind: cart, xyz_m: [0.0, -1.75, 2.97], yaw_deg: 90.0, pitch_deg: 65.0}
"""
#: PointField datatype → numpy dtype (sensor_msgs/PointField constants), little-endian.
FIELD_DTYPES = {2: "<u1", 4: "<u2", 7: "<f4", 8: "<f8"}
#: Image encoding → (numpy dtype, channels).
ENCODINGS = {"rgb8": ("u1", 3), "mono8": ("u1", 1), "32FC1": ("<f4", 1)}


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("inputs") / "tiny.yaml"
    path.write_text(SCENARIO, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def dataset(scenario_file, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dataset") / "ds"
    job = plan_job(load_scenario(scenario_file), FRAMES, out, sensors=("stereo", "lidar"))
    run_dataset(job, quiet=True)
    return out


@pytest.fixture(scope="module")
def exported(dataset, tmp_path_factory) -> tuple[Path, Any]:
    path = tmp_path_factory.mktemp("mcap") / "ds.mcap"
    return path, write_dataset_mcap(dataset, path)


def read_all(path: Path) -> list[tuple[str, str, int, Any]]:
    """(topic, schema name, log time, decoded message) of every message, in file order."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        out = []
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert schema is not None
            out.append((channel.topic, schema.name, message.log_time, decoded))
        return out


def image(msg: Any) -> np.ndarray:
    """The array of a decoded sensor_msgs/Image, from its own encoding and step."""
    dtype, channels = ENCODINGS[msg.encoding]
    assert msg.is_bigendian == 0
    assert msg.step == msg.width * channels * np.dtype(dtype).itemsize
    a = np.frombuffer(bytes(msg.data), dtype=dtype)
    shape = (msg.height, msg.width, channels) if channels > 1 else (msg.height, msg.width)
    return a.reshape(shape)


def cloud(msg: Any) -> dict[str, np.ndarray]:
    """Field name → (n,) array of a decoded sensor_msgs/PointCloud2, from its fields."""
    assert msg.height == 1
    assert not msg.is_bigendian
    assert msg.row_step == msg.point_step * msg.width
    dtype = np.dtype(
        {
            "names": [f.name for f in msg.fields],
            "formats": [FIELD_DTYPES[f.datatype] for f in msg.fields],
            "offsets": [f.offset for f in msg.fields],
            "itemsize": msg.point_step,
        }
    )
    assert all(f.count == 1 for f in msg.fields)
    packed = np.frombuffer(bytes(msg.data), dtype=dtype)
    return {name: packed[name].copy() for name in dtype.names or ()}


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def rotation(q: Any) -> np.ndarray:
    """The rotation matrix of a geometry_msgs/Quaternion (the textbook formula)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def check_transform(tf: Any, T: np.ndarray, t_ns: int) -> None:
    """A decoded TransformStamped against the (4, 4) pose it should carry."""
    assert (tf.header.stamp.sec, tf.header.stamp.nanosec) == divmod(t_ns, 10**9)
    tr = tf.transform.translation
    assert (tr.x, tr.y, tr.z) == tuple(float(v) for v in T[:3, 3])
    q = tf.transform.rotation
    assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, rel_tol=0, abs_tol=1e-15)
    assert q.w >= 0.0
    np.testing.assert_allclose(rotation(q), T[:3, :3], rtol=0, atol=1e-15 * 8)


def stamp(t_s: float) -> int:
    return round(t_s * 1e9)


def test_every_dataset_message_decodes_to_the_datasets_arrays(dataset, exported):
    path, summary = exported
    data = load(dataset)
    info = json.loads((dataset / "dataset.json").read_text(encoding="utf-8"))
    cams, lidars = info["cameras"], info["lidars"]
    assert cams == ["ipm"]
    assert lidars == ["benchmark"]
    messages = read_all(path)
    by_time: dict[int, dict[str, tuple[str, Any]]] = {}
    for topic, schema, t, msg in messages:
        assert topic not in by_time.setdefault(t, {})  # one message per topic per frame
        by_time[t][topic] = (schema, msg)
    log_times = [t for _, _, t, _ in messages]
    assert log_times == sorted(log_times)
    assert sorted(by_time) == [stamp(f.t_s) for f in data]

    expected_topics = {"/tf", "/cart/truth_surface", "/ipm/truth_heights"}
    expected_topics |= {f"/lidar/{li}/points" for li in lidars}
    for cam in cams:
        expected_topics |= {f"/{cam}/{s}/{w}" for s in ("left", "right") for w in ("image_raw",)}
        expected_topics |= {f"/{cam}/{s}/camera_info" for s in ("left", "right")}
        expected_topics |= {f"/{cam}/left/{w}" for w in ("depth", "disparity", "labels")}
    assert set(summary.topics) == expected_topics
    assert summary.channels == len(expected_topics) == 3 + 7 * len(cams) + len(lidars)
    assert summary.topics == dict.fromkeys(sorted(expected_topics), FRAMES)
    assert summary.messages == len(messages) == len(expected_topics) * FRAMES
    assert summary.frames == FRAMES

    for frame in data:
        t = stamp(frame.t_s)
        got = by_time[t]
        for topic, (_, msg) in got.items():
            if topic != "/tf":
                assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(t, 10**9)

        schema, tf = got["/tf"]
        assert schema == "tf2_msgs/msg/TFMessage"
        pose = {
            name: np.asarray(frame.meta[f"T_world_{name}"], dtype=np.float64).reshape(4, 4)
            for name in ("combine", "tractor", "cart", "ipm_left", "benchmark")
        }
        want = {("world", n): T for n, T in pose.items()}
        rig = frame.stereo["ipm"].rig
        T_left_right = np.eye(4)
        T_left_right[0, 3] = rig.baseline_m
        want[("ipm_left", "ipm_right")] = T_left_right
        assert len(tf.transforms) == len(want)
        for transform in tf.transforms:
            check_transform(
                transform, want[(transform.header.frame_id, transform.child_frame_id)], t
            )

        sample = frame.stereo["ipm"]
        for side, array in (("left", sample.left), ("right", sample.right)):
            schema, msg = got[f"/ipm/{side}/image_raw"]
            assert (schema, msg.encoding, msg.header.frame_id) == (
                "sensor_msgs/msg/Image",
                "rgb8",
                f"ipm_{side}",
            )
            assert same_bits(image(msg), array)
        for topic, array, encoding in (
            ("/ipm/left/depth", np.load(dataset / frame.meta["file_ipm_depth.npy"]), "32FC1"),
            ("/ipm/left/disparity", sample.disparity_px, "32FC1"),
            ("/ipm/left/labels", sample.labels, "mono8"),
        ):
            _, msg = got[topic]
            assert (msg.encoding, msg.header.frame_id) == (encoding, "ipm_left")
            assert same_bits(image(msg), array)

        calib = json.loads((dataset / frame.meta["file_ipm_calib.json"]).read_text("utf-8"))
        fx, fy, cx, cy, B = (calib[k] for k in ("fx", "fy", "cx", "cy", "baseline_m"))
        for side, P_key in (("left", "P2"), ("right", "P3")):
            schema, info_msg = got[f"/ipm/{side}/camera_info"]
            assert schema == "sensor_msgs/msg/CameraInfo"
            assert (info_msg.width, info_msg.height) == (calib["width"], calib["height"])
            assert info_msg.header.frame_id == f"ipm_{side}"
            assert list(info_msg.k) == [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
            assert list(info_msg.k) == [v for row in calib["K"] for v in row]
            assert list(info_msg.r) == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
            assert list(info_msg.p) == [v for row in calib[P_key] for v in row]
            assert list(info_msg.d) == [0.0] * 5
            assert info_msg.p[3] == (0.0 if side == "left" else -fx * B)

        schema, msg = got["/lidar/benchmark/points"]
        assert (schema, msg.header.frame_id) == ("sensor_msgs/msg/PointCloud2", "benchmark")
        from grainsim.pcd import read_pcd

        pcd = read_pcd(dataset / frame.meta["file_benchmark.pcd"])
        fields = cloud(msg)
        assert list(fields) == ["x", "y", "z", "range", "azimuth", "elevation", "ring", "label"]
        assert msg.width == len(pcd["x"]) == frame.meta["benchmark_points"] > 0
        for name, values in pcd.items():
            assert same_bits(fields[name], values), name
        assert msg.is_dense

        _, msg = got["/cart/truth_surface"]
        assert msg.header.frame_id == "cart"
        with np.load(dataset / frame.meta["file_heightmap.npz"]) as h:
            z, valid = h["z"], h["valid"]
            (x0, y0), (dx, dy) = h["origin_xy_m"], h["cell_xy_m"]
            ipm = h["ipm_heights_m"]
        surface = cloud(msg)
        i, j = np.nonzero(valid)
        assert msg.width == int(valid.sum()) > 0
        assert same_bits(surface["z"], z[valid])
        assert same_bits(surface["x"], (x0 + i * dx).astype(np.float32))
        assert same_bits(surface["y"], (y0 + j * dy).astype(np.float32))

        _, msg = got["/ipm/truth_heights"]
        assert (msg.encoding, msg.header.frame_id, msg.height, msg.width) == (
            "32FC1",
            "cart",
            32,
            18,
        )
        assert same_bits(image(msg), ipm)
        assert same_bits(image(msg), frame.ipm_heights_m)


def test_the_same_dataset_gives_the_same_bytes_and_replaces_an_old_file(
    dataset, exported, tmp_path
):
    path, _ = exported
    again = tmp_path / "again.mcap"
    again.write_bytes(b"an older recording")
    summary = write_dataset_mcap(dataset, again)
    assert summary.path == again
    assert hashlib.sha256(again.read_bytes()).digest() == hashlib.sha256(path.read_bytes()).digest()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again.mcap"]


def _not_a_dataset(tmp: Path) -> list[tuple[Path, str]]:
    empty = tmp / "empty"
    empty.mkdir()
    other = tmp / "other"
    other.mkdir()
    (other / "dataset.json").write_text('{"format": "something.else"}', encoding="utf-8")
    return [
        (tmp / "missing", "not a directory"),
        (empty, "no dataset.json"),
        (other, "format must be 'grainsim.dataset', got 'something.else'"),
    ]


def test_bad_input_is_one_error_and_leaves_nothing(dataset, tmp_path):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    cases = _not_a_dataset(tmp_path)
    unfinished = tmp_path / "unfinished"
    shutil.copytree(dataset, unfinished)
    (unfinished / "manifest.parquet").unlink()
    cases.append((unfinished, "no manifest.parquet"))
    for folder, why in cases:
        with pytest.raises(InputError, match=r"^dataset_dir ") as err:
            write_dataset_mcap(folder, out_dir / "x.mcap")
        assert why in str(err.value)
        assert "\n" not in str(err.value)
    with pytest.raises(InputError, match=r"^out_path .*is a directory"):
        write_dataset_mcap(dataset, out_dir)
    assert list(out_dir.iterdir()) == []


def test_a_failure_while_writing_leaves_the_old_file_and_no_partial_one(
    dataset, tmp_path, monkeypatch
):
    out = tmp_path / "ds.mcap"
    out.write_bytes(b"an older recording")
    calls = []

    def failing(*args: Any, **kwargs: Any) -> Any:
        calls.append(args)
        if len(calls) > 1:
            raise OSError("disk full")
        return real(*args, **kwargs)

    real = mcap_export.point_cloud_message
    monkeypatch.setattr(mcap_export, "point_cloud_message", failing)
    with pytest.raises(OSError, match="disk full"):
        write_dataset_mcap(dataset, out)
    assert out.read_bytes() == b"an older recording"
    assert [p.name for p in tmp_path.iterdir()] == ["ds.mcap"]


class _TruthPerception:
    """A perception that asks for every sensor and answers with the true IPM message."""

    sensors = ("stereo", "lidar", "truth")

    def observe(self, frame: Any) -> Any:
        return frame.truth_ipm


class _Keep:
    """A recorder that keeps copies of what each tick gave."""

    def __init__(self, lidar: Any) -> None:
        self.lidar = lidar
        self.ticks: list[dict[str, Any]] = []

    def log_tick(self, t_s: float, world: Any, obs: Any, estimate: Any, extra: Any = None) -> None:
        self.ticks.append(
            {
                "t_s": t_s,
                "poses": {
                    v: np.array(getattr(world, f"T_world_{v}"))
                    for v in ("combine", "tractor", "cart")
                },
                "z": np.array(world.grain.z, dtype=np.float32),
                "valid": np.array(world.grain.valid),
                "obs": np.array(obs.heights_m, dtype=np.float32),
                "truth": np.array(extra.truth_ipm.heights_m, dtype=np.float32),
                "stereo": extra.stereo,
                "points": np.array(extra.lidar_points_cart),
                "lidar_pose": np.array(self.lidar.pose(world)),
            }
        )


def test_loop_recording_holds_every_tick(scenario_file, tmp_path):
    from ipm_eval.loop.closed_loop import ClosedLoop
    from sensors.lidar import Lidar

    s = dataclasses.replace(load_scenario(scenario_file), duration_s=0.4)
    keep = _Keep(Lidar.from_mount_spec(s.lidars[0]))
    path = tmp_path / "loop.mcap"
    with LoopMcapRecorder(path, s, image_every=2) as rec:
        ClosedLoop(s, _TruthPerception(), recorder=TickRecorders((rec, keep))).run()
    assert rec.summary is not None
    ticks = keep.ticks
    assert [stamp(k["t_s"]) for k in ticks] == [0, 200_000_000, 400_000_000]
    with_images = {"/ipm/left/image_raw", "/ipm/right/image_raw"}
    with_images |= {"/ipm/left/camera_info", "/ipm/right/camera_info"}
    every = {"/tf", "/ipm/heights", "/ipm/truth_heights", "/cart/truth_surface"}
    every |= {"/lidar/benchmark/points"}
    assert rec.summary.topics == {
        **dict.fromkeys(every, 3),
        **dict.fromkeys(with_images, 2),
    }
    got: dict[tuple[int, str], Any] = {}
    for topic, _, t, msg in read_all(path):
        assert (t, topic) not in got
        got[(t, topic)] = msg
    assert len(got) == rec.summary.messages

    for k, tick in enumerate(ticks):
        t = stamp(tick["t_s"])
        tf = {(x.header.frame_id, x.child_frame_id): x for x in got[(t, "/tf")].transforms}
        rig = tick["stereo"].rig
        assert set(tf) == {
            ("world", "combine"),
            ("world", "tractor"),
            ("world", "cart"),
            ("world", "ipm_left"),
            ("ipm_left", "ipm_right"),
            ("world", "benchmark"),
        }
        for v, T in tick["poses"].items():
            check_transform(tf[("world", v)], T, t)
        check_transform(tf[("world", "ipm_left")], rig.left.T_world_cam, t)
        check_transform(tf[("ipm_left", "ipm_right")], rig.T_left_right, t)
        check_transform(tf[("world", "benchmark")], tick["lidar_pose"], t)
        assert same_bits(image(got[(t, "/ipm/truth_heights")]), tick["truth"])
        assert same_bits(image(got[(t, "/ipm/heights")]), tick["obs"])
        surface = cloud(got[(t, "/cart/truth_surface")])
        assert same_bits(surface["z"], tick["z"][tick["valid"]])
        points = cloud(got[(t, "/lidar/benchmark/points")])
        assert got[(t, "/lidar/benchmark/points")].header.frame_id == "cart"
        assert same_bits(np.stack([points[a] for a in "xyz"], axis=1), tick["points"])
        if k % 2 == 0:
            for side in ("left", "right"):
                msg = got[(t, f"/ipm/{side}/image_raw")]
                assert same_bits(image(msg), getattr(tick["stereo"], side))
                info = got[(t, f"/ipm/{side}/camera_info")]
                P = rig.P2 if side == "left" else rig.P3
                assert list(info.p) == [float(v) for v in np.asarray(P).ravel()]
        else:
            assert (t, "/ipm/left/image_raw") not in got
