"""Every command with ``--out`` refuses an output it cannot write before any work, with one
line naming the option, the path and why; a ``--rerun`` path that is a directory or lies
under a file is refused the same way; a file name holding an ANSI escape or a newline is
printed quoted, never raw.

Tests run as root, where permission bits do not stop a write, so the unwritable places
are ones no user can write into: a path under a regular file, and ``/proc/self``, a
directory of the proc file system that refuses new entries even to root. Each command
runs without ``--quiet``: a progress bar on stderr would show that work had started.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from bounded import run

ROOT = Path(__file__).resolve().parents[2]
#: A directory that exists and that no process, root included, may create entries in.
UNWRITABLE_DIR = Path("/proc/self")
NEEDS_PROC = pytest.mark.skipif(
    not UNWRITABLE_DIR.is_dir() or os.access(UNWRITABLE_DIR, os.W_OK),
    reason="needs a Linux /proc/self that refuses new entries",
)


def tree(root: Path) -> dict[str, bytes | None]:
    """Every entry under ``root`` with its bytes (None for a directory)."""
    return {
        str(p.relative_to(root)): None if p.is_dir() else p.read_bytes()
        for p in sorted(root.rglob("*"))
    }


def refused(done: subprocess.CompletedProcess[str]) -> str:
    """The one error line of a refused command (exit status 2, nothing on stdout)."""
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == 2, done.stderr
    assert done.stdout == ""
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("grainsim: error: ")
    return lines[0]


@pytest.fixture
def work(tmp_path: Path) -> Path:
    shutil.copy(ROOT / "examples" / "quick.yaml", tmp_path / "quick.yaml")
    (tmp_path / "a_file").write_text("not a directory\n", encoding="utf-8")
    (tmp_path / "dir.rrd").mkdir()
    return tmp_path


#: Each command with ``--out`` (a directory), its other arguments small and valid.
COMMANDS = {
    "demo": ["demo", "quick.yaml"],
    "render": ["render", "quick.yaml", "--camera", "ipm"],
    "evaluate-frames": [
        "evaluate-frames",
        "quick.yaml",
        "--states",
        "1",
        "--conditions",
        "day_auger_off",
    ],
    "loop": ["loop", "quick.yaml", "--perception", "ground_truth"],
    "dataset": ["dataset", "quick.yaml", "--frames", "1"],
    "placement": ["placement", "quick.yaml", "--states", "1", "--conditions", "day_auger_off"],
}
#: The commands that also take ``--rerun FILE.rrd``.
RERUN_COMMANDS = ("render", "loop", "dataset", "placement")


@pytest.mark.parametrize(
    ("command", "out"),
    [*((c, "a_file/out") for c in sorted(COMMANDS)), ("loop", "a_file/deeper/out")],
)
def test_an_out_under_a_regular_file_is_refused_before_any_work(
    work: Path, command: str, out: str
) -> None:
    before = tree(work)
    line = refused(run(work, *COMMANDS[command], "--out", out))
    assert line == (
        f"grainsim: error: --out {out}: cannot make a directory there: a_file is not a directory"
    )
    assert tree(work) == before


@NEEDS_PROC
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_an_out_in_a_directory_nobody_may_write_into_is_refused_before_any_work(
    work: Path, command: str
) -> None:
    out = UNWRITABLE_DIR / "out"
    before = tree(work)
    line = refused(run(work, *COMMANDS[command], "--out", str(out)))
    assert line == (
        f"grainsim: error: --out {out}: cannot make a directory there: {UNWRITABLE_DIR} is not "
        "writable"
    )
    line = refused(run(work, *COMMANDS[command], "--out", str(UNWRITABLE_DIR)))
    assert line == f"grainsim: error: --out {UNWRITABLE_DIR}: directory is not writable"
    assert tree(work) == before


@pytest.mark.parametrize("command", RERUN_COMMANDS)
@pytest.mark.parametrize(
    ("rrd", "why"),
    [
        ("dir.rrd", "it is a directory"),
        ("a_file/view.rrd", "a_file is not a directory"),
    ],
)
def test_a_rerun_path_that_cannot_be_written_is_refused_before_the_outputs(
    work: Path, command: str, rrd: str, why: str
) -> None:
    before = tree(work)
    line = refused(run(work, *COMMANDS[command], "--out", "out", "--rerun", rrd))
    assert line == f"grainsim: error: --rerun {rrd}: cannot write a file there: {why}"
    assert tree(work) == before
    assert not (work / "out").exists()


def test_an_out_that_is_a_file_is_still_refused_as_before(work: Path) -> None:
    line = refused(run(work, *COMMANDS["loop"], "--out", "a_file"))
    assert line == "grainsim: error: --out a_file: exists and is not a directory"


#: Names holding an ANSI colour escape, a newline and a carriage return.
HOSTILE_NAMES = ["\x1b[31mred\x1b[0m", "two\nlines", "back\rspace"]


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_names_with_control_characters_are_quoted_in_messages(work: Path, name: str) -> None:
    scenario = work / f"{name}.yaml"
    shutil.copy(work / "quick.yaml", scenario)
    done = run(work, "validate", scenario.name)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0].startswith(f"{scenario.name!r}: ok: scenario 'quick'")
    assert all(line.isprintable() for line in done.stdout.splitlines())
    assert "\r" not in done.stdout

    (work / name).write_text("a file\n", encoding="utf-8")
    line = refused(run(work, *COMMANDS["loop"], "--out", name))
    assert line == f"grainsim: error: --out {name!r}: exists and is not a directory"
    line = refused(run(work, *COMMANDS["render"], "--out", f"{name}/out"))
    assert line == (
        f"grainsim: error: --out {name + '/out'!r}: cannot make a directory there: {name!r} is "
        "not a directory"
    )
    line = refused(run(work, *COMMANDS["dataset"], "--out", "out", "--rerun", name))
    assert line == f"grainsim: error: --rerun {name!r}: expected a .rrd file name"

    bad = work / f"{name}-bad.yaml"
    bad.write_text("cart: {lenght_m: 3}\n", encoding="utf-8")
    line = refused(run(work, "validate", bad.name))
    assert line.isprintable(), line
    assert "cart.lenght_m" in line


def test_a_written_path_with_control_characters_is_printed_quoted(work: Path) -> None:
    out = "out\x1b[2J\nhere"
    done = run(work, "render", "quick.yaml", "--camera", "ipm", "--out", out)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines, done.stderr
    assert all(line.isprintable() for line in lines), lines
    rgb = f"{out}/ipm_t0000.00_rgb.png"
    assert f"wrote {rgb!r}" in lines
    assert (work / rgb).is_file()
