"""The grainsim command line: validate, presets, demo; bad input is one line, exit 2."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from grainsim.cli import EXIT_BAD_INPUT, main
from grainsim.cli_args import options
from grainsim.errors import InputError, UsageError
from scenes import preset_names
from scenes.scenario import PRESET_SECTIONS


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "grainsim", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        check=False,
    )


def test_validate_ok(capsys):
    assert main(["validate", "default"]) == 0
    out = capsys.readouterr().out
    assert "ok" in out
    assert "Parker 1348" in out


def test_validate_bad_file_is_one_line_exit_2_no_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("cart: {lenght_m: 3}\n", encoding="utf-8")
    result = run_cli("validate", str(bad))
    assert result.returncode == EXIT_BAD_INPUT
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert str(bad) in lines[0]
    assert "cart.lenght_m" in lines[0]
    assert "did you mean 'length_m'" in lines[0]
    assert "Traceback" not in result.stderr


def test_presets_one_line_each(capsys):
    assert main(["presets"]) == 0
    lines = capsys.readouterr().out.splitlines()[2:]  # header and rule
    expected = len(preset_names()) + sum(len(preset_names(s)) for s in PRESET_SECTIONS)
    assert len(lines) == expected
    names = {line.split()[1] for line in lines}
    assert {"parker_1348", "brandt_1020xr", "s660", "s790", "8345r_ivt", "8r340_pst"} <= names
    assert {"corn", "soybeans", "wheat", "default"} <= names


def test_demo_writes_metrics_and_figure(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert (out / "heightmap.png").stat().st_size > 10_000
    # 3.8 bu/s for 384 s is 1,459.2 bu (seed section 3.1.3).
    assert metrics["poured_bu"] == pytest.approx(3.8 * 384, rel=1e-9)
    assert metrics["in_cart_bu"] + metrics["spilled_bu"] == pytest.approx(
        metrics["poured_bu"], rel=1e-6
    )
    assert metrics["volume_error_rel"] <= 1e-6
    # The long dwell at the front spills (seed Fig. 3.6: spillage from about 230 s).
    assert metrics["spilled_bu"] > 0
    assert 150.0 <= metrics["spill_onset_s"] <= 250.0
    assert "wrote" in capsys.readouterr().out


def test_demo_with_bad_scenario_creates_nothing(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("grain: {angle_of_repose_deg: 95}\n", encoding="utf-8")
    out = tmp_path / "out"
    result = run_cli("demo", str(bad), "--out", str(out))
    assert result.returncode == EXIT_BAD_INPUT
    assert len(result.stderr.splitlines()) == 1
    assert not out.exists()


def test_input_error_names_parameters_and_a_command_names_its_options_instead():
    exc = InputError("out", " x: holds a dataset; pass ", "resume", " to continue it")
    assert str(exc) == "out x: holds a dataset; pass resume to continue it"
    worded = "--out x: holds a dataset; pass --resume to continue it"
    assert exc.worded({"out": "--out", "resume": "--resume"}) == worded
    assert exc.worded({}) == str(exc)
    again = pickle.loads(pickle.dumps(exc))  # errors cross process pools
    assert (type(again), again.args) == (InputError, exc.args)
    with pytest.raises(UsageError) as info, options(out="--out"):
        raise exc
    assert str(info.value) == "--out x: holds a dataset; pass resume to continue it"
    assert info.value.__cause__ is exc
    with pytest.raises(TypeError, match="pairs"):
        InputError("p", " must be >= 0", "q")


def test_render_time_outside_the_scenario_names_the_option(capsys, tmp_path):
    out = tmp_path / "out"
    assert main(["render", "default", "--time", "-1", "--out", str(out)]) == EXIT_BAD_INPUT
    line = "grainsim: error: --time -1.0: must be within the scenario's [0, 384] s"
    assert capsys.readouterr().err.splitlines() == [line]
    assert not out.exists()
