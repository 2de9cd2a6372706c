"""The README runs as written: every ``grainsim`` command of its ``sh`` blocks and every
``python`` block, in document order, in one scratch folder holding a copy of
``examples/`` (later blocks use what earlier ones wrote). ``make`` targets and benchmark
commands are left to CI and the benchmark tests."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
BLOCKS = re.findall(r"```(sh|python)\n(.*?)```", README.read_text(encoding="utf-8"), re.DOTALL)


def _steps() -> list[tuple[str, str]]:
    steps = []
    for kind, body in BLOCKS:
        if kind == "python":
            steps.append(("python", body))
            continue
        for line in body.splitlines():
            command = line.split("#", 1)[0].strip()
            if command.startswith("grainsim "):
                steps.append(("grainsim", command))
    return steps


STEPS = _steps()


def test_readme_has_commands_and_python_examples() -> None:
    kinds = [k for k, _ in STEPS]
    assert kinds.count("python") >= 3
    assert kinds.count("grainsim") >= 10


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    work = tmp_path_factory.mktemp("readme")
    shutil.copytree(ROOT / "examples", work / "examples")
    return work


@pytest.mark.parametrize(
    "index",
    range(len(STEPS)),
    ids=[f"{i}-{STEPS[i][1].split()[0][:20]}" for i in range(len(STEPS))],
)
def test_readme_step_runs(workdir: Path, index: int) -> None:
    kind, text = STEPS[index]
    if kind == "python":
        script = workdir / f"readme_block_{index}.py"
        script.write_text(text, encoding="utf-8")
        argv = [sys.executable, str(script)]
    else:
        argv = [sys.executable, "-m", "grainsim", *shlex.split(text)[1:]]
    done = subprocess.run(argv, capture_output=True, text=True, cwd=workdir, check=False)
    assert done.returncode == 0, f"{text}\n{done.stderr[-3000:]}"
