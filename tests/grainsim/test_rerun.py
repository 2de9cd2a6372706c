"""``--rerun FILE.rrd`` writes a recording the rerun SDK opens, with the entities the
docs name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from grainsim.cli import EXIT_BAD_INPUT, main


def _entities(path: Path) -> set[str]:
    from rerun.chunk import RrdReader

    return set(RrdReader(path).store().schema().entity_paths())


def test_render_recording_has_the_camera_image_depth_and_grain(tmp_path: Path) -> None:
    rrd = tmp_path / "render.rrd"
    assert (
        main(
            [
                "render",
                "default",
                "--camera",
                "ipm",
                "--time",
                "60",
                "--out",
                str(tmp_path / "out"),
                "--rerun",
                str(rrd),
            ]
        )
        == 0
    )
    assert _entities(rrd) >= {
        "/world/cart/grain",
        "/world/ipm",
        "/world/ipm/image",
        "/world/ipm/depth",
    }


def test_loop_recording_has_the_boot_ipm_grain_and_series(tmp_path: Path) -> None:
    rrd = tmp_path / "loop.rrd"
    status = main(
        [
            "loop",
            "scenario_a",
            "--perception",
            "ground_truth",
            "--duration",
            "3",
            "--out",
            str(tmp_path / "loop"),
            "--rerun",
            str(rrd),
            "--quiet",
        ]
    )
    assert status == 0
    assert _entities(rrd) >= {
        "/world/boot",
        "/world/cart/grain",
        "/ipm/heights",
        "/series/boot_x_m",
        "/series/flow_m3s",
    }


def test_rerun_needs_an_rrd_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    status = main(["render", "default", "--out", str(out), "--rerun", str(tmp_path / "x.txt")])
    assert status == EXIT_BAD_INPUT
    assert "--rerun" in capsys.readouterr().err
    assert not out.exists()


DATASET_SCENARIO = """
extends: default
duration_s: 10.0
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
#: The entities a dataset recording holds for the scenario above (rerun_log docstring).
DATASET_ENTITIES = {
    "/world/cart/grain",
    "/world/ipm",
    "/world/ipm/image",
    "/world/ipm/depth",
    "/world/lidar/benchmark",
    "/series/fill_volume_m3",
}


@pytest.fixture(scope="module")
def dataset_full(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A one-frame dataset made by the command line with ``--rerun-full``."""
    folder = tmp_path_factory.mktemp("rerun_dataset")
    scenario = folder / "tiny.yaml"
    scenario.write_text(DATASET_SCENARIO, encoding="utf-8")
    rrd = folder / "full.rrd"
    args = ["dataset", str(scenario), "--frames", "1", "--out", str(folder / "ds"), "--quiet"]
    assert main([*args, "--rerun", str(rrd), "--rerun-full"]) == 0
    return folder / "ds", rrd


def _recorded(path: Path) -> dict[str, object]:
    from grainsim.rerun_log import decoded_images, read_entities

    entities = read_entities(path)
    assert set(entities) == DATASET_ENTITIES
    ((t_depth, depth),) = decoded_images(entities["/world/ipm/depth"], "DepthImage")
    ((t_image, image),) = decoded_images(entities["/world/ipm/image"], "Image")
    (batch,) = entities["/world/lidar/benchmark"]
    points = np.asarray(batch.column("Points3D:positions").to_pylist()[0], dtype=np.float32)
    return {"t": (t_depth, t_image), "depth": depth, "image": image, "points": points}


def test_dataset_recording_holds_the_frames_depth_images_and_points(
    dataset_full: tuple[Path, Path], tmp_path: Path
) -> None:
    from grainsim.datasets import load
    from grainsim.rerun_log import IMAGE_DOWNSCALE, write_dataset_recording

    out, full_rrd = dataset_full
    (frame,) = load(out)
    sample, cloud = frame.stereo["ipm"], frame.lidar["benchmark"]
    depth_or_0 = np.where(np.isfinite(sample.depth_m), sample.depth_m, np.float32(0.0))
    T = cloud.T_world_lidar
    points_world = (cloud.xyz.astype(np.float64) @ T[:3, :3].T + T[:3, 3]).astype(np.float32)

    full = _recorded(full_rrd)
    # The timeline is stored in whole nanoseconds.
    np.testing.assert_allclose(full["t"], (frame.t_s, frame.t_s), rtol=0.0, atol=0.5e-9)
    np.testing.assert_array_equal(full["depth"], depth_or_0)
    np.testing.assert_array_equal(full["image"], sample.left)
    np.testing.assert_array_equal(full["points"], points_world)

    k = IMAGE_DOWNSCALE
    small = _recorded(write_dataset_recording(tmp_path / "small.rrd", out))
    np.testing.assert_array_equal(small["depth"], depth_or_0[::k, ::k])
    np.testing.assert_array_equal(small["image"], sample.left[::k, ::k])
    np.testing.assert_array_equal(small["points"], points_world)


def test_dataset_recording_reads_as_a_dataframe_with_the_catalog_extra(
    dataset_full: tuple[Path, Path],
) -> None:
    pytest.importorskip("datafusion", reason="the dataframe query needs rerun-sdk[catalog]")
    pytest.importorskip("pandas", reason="the dataframe query needs rerun-sdk[catalog]")
    from rerun.chunk import RrdReader

    _, rrd = dataset_full
    table = RrdReader(rrd).stream().collect().reader(index="t").to_pandas()
    assert len(table) == 1
    assert "/world/ipm/depth:DepthImage:buffer" in table.columns


def test_recorder_refuses_a_downscale_below_one(tmp_path: Path) -> None:
    from grainsim.rerun_log import Recorder

    with pytest.raises(ValueError, match="image_downscale must be an int >= 1, got 0"):
        Recorder(tmp_path / "x.rrd", image_downscale=0)
