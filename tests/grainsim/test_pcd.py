"""PCD v0.7 writer/reader: exact round trips, and Open3D reads the same coordinates."""

from __future__ import annotations

import numpy as np
import pytest

from grainsim.pcd import read_pcd, write_pcd


def cloud(n: int = 257, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    xyz = rng.normal(scale=20.0, size=(n, 3)).astype(np.float32)
    return {
        "x": xyz[:, 0],
        "y": xyz[:, 1],
        "z": xyz[:, 2],
        "range": np.linalg.norm(xyz, axis=1).astype(np.float32),
        "azimuth": rng.uniform(-np.pi, np.pi, n).astype(np.float32),
        "ring": rng.integers(0, 128, n).astype(np.uint16),
        "label": rng.integers(0, 10, n).astype(np.uint8),
    }


@pytest.mark.parametrize("data", ["binary", "ascii"])
def test_round_trip_is_exact(tmp_path, data):
    fields = cloud()
    path = write_pcd(tmp_path / f"c_{data}.pcd", fields, data=data)
    back = read_pcd(path)
    assert list(back) == list(fields)
    for name, values in fields.items():
        assert back[name].dtype == values.dtype, name
        np.testing.assert_array_equal(back[name], values, err_msg=name)


@pytest.mark.parametrize("data", ["binary", "ascii"])
def test_open3d_reads_the_coordinates(tmp_path, data):
    import open3d as o3d

    fields = cloud()
    path = write_pcd(tmp_path / "c.pcd", fields, data=data)
    points = np.asarray(o3d.io.read_point_cloud(str(path)).points)
    expected = np.stack([fields["x"], fields["y"], fields["z"]], axis=1).astype(np.float64)
    np.testing.assert_array_equal(points, expected)


def test_header_and_bytes_are_stable(tmp_path):
    fields = cloud(5)
    a = write_pcd(tmp_path / "a.pcd", fields).read_bytes()
    b = write_pcd(tmp_path / "b.pcd", fields).read_bytes()
    assert a == b
    header = a.split(b"DATA binary\n", 1)[0].decode("ascii").splitlines()
    assert header[1:9] == [
        "VERSION 0.7",
        "FIELDS x y z range azimuth ring label",
        "SIZE 4 4 4 4 4 2 1",
        "TYPE F F F F F U U",
        "COUNT 1 1 1 1 1 1 1",
        "WIDTH 5",
        "HEIGHT 1",
        "VIEWPOINT 0.0 0.0 0.0 1.0 0.0 0.0 0.0",
    ]
    record = 5 * 4 + 2 + 1
    assert len(a) == len(a.split(b"DATA binary\n", 1)[0]) + len(b"DATA binary\n") + 5 * record


def test_empty_cloud_round_trips(tmp_path):
    fields = {k: v[:0] for k, v in cloud().items()}
    back = read_pcd(write_pcd(tmp_path / "e.pcd", fields))
    assert all(len(v) == 0 for v in back.values())


def test_bad_fields_are_refused(tmp_path):
    fields = cloud(3)
    with pytest.raises(ValueError, match="must start with x, y, z"):
        write_pcd(tmp_path / "a.pcd", {"y": fields["y"], "x": fields["x"], "z": fields["z"]})
    with pytest.raises(ValueError, match="dtype int64"):
        write_pcd(tmp_path / "a.pcd", {**fields, "ring": np.arange(3)})
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        write_pcd(tmp_path / "a.pcd", {**fields, "label": np.zeros(4, np.uint8)})
