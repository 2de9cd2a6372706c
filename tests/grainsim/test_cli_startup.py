"""The command line answers at once: ``--help``, ``presets`` and ``validate`` load no
heavy library the command does not use; numba's threading layer is chosen before numba
loads, so no run warns about TBB; ``dataset --resolution`` and a camera override that
names only the keys it changes."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from grainsim.cli import COMMAND_MODULES, build_parser
from grainsim.dataset_job import at_resolution
from scenes import load_scenario

ROOT = Path(__file__).resolve().parents[2]
#: Libraries none of ``--help``, ``presets`` and ``validate`` computes with.
HEAVY = (
    "control",
    "scipy.signal",
    "open3d",
    "OpenGL",
    "cv2",
    "PIL",
    "pyarrow",
    "rerun",
    "matplotlib",
    "render",
    "sensors",
    "ipm_eval",
    "grainsim.evaluation",
    "grainsim.dataset_writer",
)
#: What building the parser alone (``grainsim --help``) must not load either: the
#: scenario code and the compiled kernels it brings.
HEAVY_FOR_HELP = (*HEAVY, "scenes", "numba", "llvmlite", "scipy", "yaml")

OVERRIDE = (
    "extends: scenario_a\nname: small\ncameras: [{name: ipm, width_px: 128, height_px: 72}]\n"
)


def loaded_after(code: str, heavy: tuple[str, ...]) -> list[str]:
    """The modules of ``heavy`` (or under them) loaded after running ``code`` in a fresh
    interpreter."""
    probe = (
        f"{code}\nimport sys\nheavy = {heavy!r}\n"
        "print(' '.join(sorted(m for m in sys.modules "
        "if any(m == h or m.startswith(h + '.') for h in heavy))))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return result.stdout.split()


def test_building_the_parser_loads_no_scenario_code_or_kernels():
    code = "from grainsim.cli import build_parser\nbuild_parser(['--help'])"
    assert loaded_after(code, HEAVY_FOR_HELP) == []


@pytest.mark.parametrize("argv", [["presets"], ["validate", "examples/quick.yaml"]])
def test_presets_and_validate_load_only_the_scenario_code(argv):
    code = (
        "import contextlib, io\nfrom grainsim.cli import main\n"
        f"with contextlib.redirect_stdout(io.StringIO()):\n    assert main({argv!r}) == 0"
    )
    assert loaded_after(code, HEAVY) == []


def test_each_lazily_listed_command_has_the_help_line_its_module_registers():
    full = build_parser()
    sub = next(a for a in full._actions if isinstance(a, argparse._SubParsersAction))
    registered = {a.dest: a.help for a in sub._choices_actions}
    for name, (_, help_line) in COMMAND_MODULES.items():
        assert registered[name] == help_line, name
    lazy = build_parser(["presets"])
    sub = next(a for a in lazy._actions if isinstance(a, argparse._SubParsersAction))
    assert [a.dest for a in sub._choices_actions] == list(registered)


PARALLEL_KERNEL = """
import grainsim, open3d, numba, numpy as np
@numba.njit(parallel=True)
def total(a):
    s = 0.0
    for i in numba.prange(a.size):
        s += a[i]
    return s
assert total(np.ones(64)) == 64.0
print(numba.threading_layer())
"""


def test_a_parallel_kernel_after_open3d_runs_without_the_tbb_warning():
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    result = subprocess.run(
        [sys.executable, "-W", "default", "-c", PARALLEL_KERNEL],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    assert "NumbaWarning" not in result.stderr, result.stderr
    assert result.stdout.strip() in ("omp", "workqueue")


def test_a_layer_the_user_chose_is_kept():
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["NUMBA_THREADING_LAYER"] = "workqueue"
    code = "import grainsim, os; print(os.environ.get('NUMBA_THREADING_LAYER_PRIORITY'))"
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True, env=env
    )
    assert result.stdout.strip() == "None"


def test_a_camera_entry_naming_a_base_camera_overrides_only_its_keys(tmp_path):
    path = tmp_path / "small.yaml"
    path.write_text(OVERRIDE, encoding="utf-8")
    base = load_scenario("scenario_a").camera("ipm")
    cam = load_scenario(path).camera("ipm")
    assert (cam.width_px, cam.height_px) == (128, 72)
    assert cam == type(base)(**{**base.__dict__, "width_px": 128, "height_px": 72})
    assert cam.mount == base.mount
    assert cam.baseline_m == base.baseline_m > 0
    assert cam.imaging == base.imaging
    assert [c.name for c in load_scenario(path).cameras] == ["ipm"]


def test_at_resolution_sets_every_cameras_size_and_nothing_else():
    s = load_scenario("default")
    t = at_resolution(s, (96, 64))
    assert [(c.width_px, c.height_px) for c in t.cameras] == [(96, 64)] * len(s.cameras)
    assert [c.hfov_deg for c in t.cameras] == [c.hfov_deg for c in s.cameras]
    assert at_resolution(s, None) is s


def test_dataset_resolution_bad_value_is_one_line(tmp_path):
    result = subprocess.run(
        [
            *(sys.executable, "-m", "grainsim", "dataset", "quick", "--frames", "1"),
            *("--out", str(tmp_path / "ds"), "--resolution", "96by64"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "grainsim: error: --resolution '96by64': expected WIDTHxHEIGHT, e.g. 1280x720"
    ]
    assert not (tmp_path / "ds").exists()


def test_dataset_of_the_override_at_a_resolution_warns_of_nothing(tmp_path):
    scenario = tmp_path / "small.yaml"
    scenario.write_text(OVERRIDE, encoding="utf-8")
    out = tmp_path / "ds"
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    result = subprocess.run(
        [
            *(sys.executable, "-W", "default", "-m", "grainsim", "dataset", str(scenario)),
            *("--frames", "1", "--out", str(out), "--quiet", "--resolution", "96x64"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
    )
    assert result.returncode == 0, result.stderr
    assert "Warning" not in result.stderr, result.stderr
    frame = out / "frames" / "000000"
    with Image.open(frame / "ipm_left.png") as left:
        assert left.size == (96, 64)
    assert np.load(frame / "ipm_depth.npy").shape == (64, 96)
    calib = json.loads((frame / "ipm_calib.json").read_text(encoding="utf-8"))
    assert calib["baseline_m"] == 0.2
    assert "--resolution 96x64" in (out / "README.md").read_text(encoding="utf-8")
