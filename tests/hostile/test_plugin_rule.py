"""A scenario file never makes grainsim run code: ``perception.source: plugin:M:F`` in a
file is refused by ``grainsim loop`` unless the command line names the plug-in
(``--perception plugin:M:F``) or allows it (``--allow-plugin``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: A module that leaves a mark when imported and when its factory is called.
PLUGIN = """
from pathlib import Path
Path("imported.mark").write_text("imported")

def make(scenario):
    Path("called.mark").write_text("called")
    import ipm_eval.example_plugin as example
    return example.make(scenario)
"""


@pytest.fixture
def workdir(tmp_path: Path) -> Path:
    (tmp_path / "markplugin.py").write_text(PLUGIN, encoding="utf-8")
    (tmp_path / "scenario.yaml").write_text(
        f"extends: {ROOT / 'examples' / 'quick.yaml'}\nduration_s: 0.4\n"
        "perception: {source: 'plugin:markplugin:make'}\n",
        encoding="utf-8",
    )
    return tmp_path


def _loop(workdir: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "grainsim", "loop", "scenario.yaml", "--out", "out"]
    return subprocess.run(
        [*command, "--quiet", *extra],
        cwd=workdir,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_a_plugin_named_only_by_the_file_is_refused_and_never_imported(workdir: Path) -> None:
    result = _loop(workdir)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "perception.source = 'plugin:markplugin:make' names code to run" in lines[0]
    assert "--perception plugin:markplugin:make" in lines[0]
    assert "--allow-plugin" in lines[0]
    assert "Traceback" not in result.stderr
    assert not (workdir / "imported.mark").exists()
    assert not (workdir / "called.mark").exists()
    assert not (workdir / "out").exists()


@pytest.mark.parametrize("extra", [("--allow-plugin",), ("--perception", "plugin:markplugin:make")])
def test_the_command_line_runs_it(workdir: Path, extra: tuple[str, ...]) -> None:
    result = _loop(workdir, *extra)
    assert result.returncode == 0, result.stderr
    assert (workdir / "called.mark").read_text() == "called"
    assert (workdir / "out" / "metrics.json").is_file()
