"""``--rerun FILE.rrd`` writes a recording the rerun SDK opens, with the entities the
docs name."""

from __future__ import annotations

from pathlib import Path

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
