"""``grainsim render``: the files it writes, and bad input rejected before any output."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from grainsim.cli import EXIT_BAD_INPUT
from grainsim.dataset_format import RENDER_FILE_SUFFIXES, kitti_uint16
from render.geometry import LABEL_COLOURS, Label


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "grainsim", *args], capture_output=True, text=True, check=False
    )


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("render")
    result = run_cli("render", "default", "--camera", "chase", "--time", "100", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out, result.stdout


def test_render_writes_colour_depth_labels_and_legend(rendered: tuple[Path, str]) -> None:
    out, stdout = rendered
    stem = "chase_t0100.00"
    names = {p.name for p in out.iterdir()}
    expected = {f"{stem}_{suffix}" for suffix in RENDER_FILE_SUFFIXES}
    assert names == expected
    for name in expected:
        assert f"wrote {out / name}" in stdout
    with Image.open(out / f"{stem}_rgb.png") as rgb:
        assert (rgb.mode, rgb.size) == ("RGB", (1280, 720))
    depth = np.load(out / f"{stem}_depth.npy")
    assert depth.shape == (720, 1280)
    assert depth.dtype == np.float32
    # _depth.png means what it means in a dataset: KITTI uint16 of the same depth.
    coded = cv2.imread(str(out / f"{stem}_depth.png"), cv2.IMREAD_UNCHANGED)
    assert coded.dtype == np.uint16
    np.testing.assert_array_equal(coded, kitti_uint16(depth))
    with Image.open(out / f"{stem}_depth_colour.png") as picture:
        assert picture.mode == "RGB"
        assert not np.asarray(picture)[np.isnan(depth)].any()  # no hit is black
    # _labels.png holds the ids as grey values, read alike by OpenCV and PIL.
    labels = cv2.imread(str(out / f"{stem}_labels.png"), cv2.IMREAD_UNCHANGED)
    assert (labels.dtype, labels.shape) == (np.uint8, (720, 1280))
    with Image.open(out / f"{stem}_labels.png") as labels_png:
        assert labels_png.mode == "L"
        np.testing.assert_array_equal(np.asarray(labels_png), labels)
    # Sky exactly where there is no depth; the cart, grain and combine are in view.
    np.testing.assert_array_equal(labels == Label.SKY, np.isnan(depth))
    assert {Label.CART, Label.GRAIN, Label.COMBINE, Label.AUGER} <= set(np.unique(labels))
    with Image.open(out / f"{stem}_labels_colour.png") as picture:
        colours = np.asarray(picture)
    for label in Label:
        assert (colours[labels == int(label)] == LABEL_COLOURS[label]).all()
    legend = json.loads((out / f"{stem}_labels_legend.json").read_text(encoding="utf-8"))
    assert legend[str(int(Label.GRAIN))]["name"] == "grain"


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--camera", "chsae"), "did you mean 'chase'"),
        (("--time", "9999"), "--time 9999.0"),
        (("--time", "nan"), "--time nan"),
    ],
)
def test_bad_render_request_is_one_line_and_writes_nothing(
    tmp_path: Path, args: tuple[str, ...], fragment: str
) -> None:
    out = tmp_path / "out"
    result = run_cli("render", "default", *args, "--out", str(out))
    assert result.returncode == EXIT_BAD_INPUT
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert fragment in lines[0]
    assert not out.exists()
