"""``grainsim dataset`` never deletes what a grainsim dataset did not write, and two runs
on one folder do not race: ``--overwrite`` refuses a folder whose ``dataset.json`` is not a
grainsim record of a known format (naming the file) and one holding a file of the user's
where the dataset's files are, removing nothing; it keeps the user's files next to the
dataset; a run holds a lock on the folder, so a second run (``--resume`` or not) is refused
with one line naming the first one's pid and leaves its temporary frames alone; the lock
file is not part of the dataset.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from bounded import TIMEOUT_S, child_env, run

from grainsim.dataset_format import DATASET_ENTRIES, DATASET_FORMAT, DATASET_VERSION, LOCK_FILE
from grainsim.dataset_writer import output_lock, plan_job, run_dataset
from grainsim.datasets import load
from scenes import load_scenario

FRAMES = 2
SCENARIO = """
extends: default
duration_s: 10.0
unload:
  waypoints: [[0.0, 2.5], [10.0, 2.0]]
  stop_s: 10
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 32
    height_px: 18
    hfov_deg: 130.0
    baseline_m: 0.20
lidars: []
"""


def tree(root: Path) -> dict[str, Any]:
    """Every entry under ``root``: a file's bytes, a symlink's target, or its kind (a FIFO is
    never opened; symlinks are not followed)."""
    out: dict[str, Any] = {}
    for p in sorted(root.rglob("*")):
        mode = p.lstat().st_mode
        if stat.S_ISLNK(mode):
            out[str(p.relative_to(root))] = ("symlink", os.readlink(p))
        elif stat.S_ISREG(mode):
            out[str(p.relative_to(root))] = p.read_bytes()
        else:
            out[str(p.relative_to(root))] = stat.S_IFMT(mode)
    return out


def refused(done: subprocess.CompletedProcess[str]) -> str:
    """The one error line of a refused command (exit status 2, nothing on stdout)."""
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == 2, done.stderr
    assert done.stdout == ""
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("grainsim: error: ")
    return lines[0]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("hostile_dataset")
    (folder / "tiny.yaml").write_text(SCENARIO, encoding="utf-8")
    job = plan_job(load_scenario(folder / "tiny.yaml"), FRAMES, folder / "ds")
    run_dataset(job, quiet=True)
    return Path(job.out)


@pytest.fixture
def work(tmp_path: Path, reference: Path) -> Path:
    (tmp_path / "tiny.yaml").write_text(SCENARIO, encoding="utf-8")
    shutil.copytree(reference, tmp_path / "ds")
    return tmp_path


def dataset_args(*extra: str, frames: int = FRAMES) -> list[str]:
    return ["dataset", "tiny.yaml", "--frames", str(frames), "--out", "ds", "--quiet", *extra]


def test_a_finished_dataset_holds_the_listed_entries_and_no_lock_file(reference: Path) -> None:
    assert sorted(p.name for p in reference.iterdir()) == sorted(DATASET_ENTRIES)
    assert not (reference / LOCK_FILE).exists()


#: A ``dataset.json`` that no grainsim dataset writes, and what the refusal says of it.
NOT_A_RECORD = {
    "other JSON": ('{"name": "x"}', "dataset.json format must be 'grainsim.dataset', got None"),
    "another tag": ('{"format": "kitti"}', "format must be 'grainsim.dataset', got 'kitti'"),
    "a list": ("[1, 2]", "format must be 'grainsim.dataset', got 'list'"),
    "a newer version": (
        json.dumps({"format": DATASET_FORMAT, "version": 99, "cameras": [], "lidars": []}),
        f"dataset.json version must be {DATASET_VERSION}, got 99",
    ),
    "no camera list": (
        json.dumps({"format": DATASET_FORMAT, "version": DATASET_VERSION}),
        "dataset.json cameras and lidars must be lists of names",
    ),
    "not JSON": ("{", "unreadable: Expecting property name"),
    "nested too deep": ("[" * 100_000 + "]" * 100_000, "unreadable: maximum recursion depth"),
}


@pytest.mark.parametrize("case", sorted(NOT_A_RECORD))
@pytest.mark.parametrize("mode", ["--overwrite", "--resume"])
def test_a_folder_whose_record_is_not_a_grainsim_one_is_refused_and_untouched(
    tmp_path: Path, case: str, mode: str
) -> None:
    text, reason = NOT_A_RECORD[case]
    (tmp_path / "tiny.yaml").write_text(SCENARIO, encoding="utf-8")
    folder = tmp_path / "ds"
    (folder / "frames" / "000000").mkdir(parents=True)
    (folder / "frames" / "000000" / "frame.json").write_text("{}", encoding="utf-8")
    (folder / "frames" / "mine.txt").write_text("mine\n", encoding="utf-8")
    (folder / "README.md").write_text("# my project\n", encoding="utf-8")
    (folder / "dataset.json").write_text(text, encoding="utf-8")
    before = tree(tmp_path)
    line = refused(run(tmp_path, *dataset_args(mode)))
    record = folder.resolve() / "dataset.json"
    assert line.startswith(
        f"grainsim: error: --out {folder.resolve()}: not empty and holds no grainsim dataset "
        f"({record}: "
    )
    assert reason in line
    assert line.endswith("); choose a new or empty directory")
    assert tree(tmp_path) == before


@pytest.mark.parametrize("kind", ["fifo", "dev_zero"])
def test_a_record_that_is_not_a_regular_file_is_refused_without_hanging(
    tmp_path: Path, kind: str
) -> None:
    (tmp_path / "tiny.yaml").write_text(SCENARIO, encoding="utf-8")
    folder = tmp_path / "ds"
    folder.mkdir()
    (folder / "README.md").write_text("# my project\n", encoding="utf-8")
    if kind == "fifo":
        os.mkfifo(folder / "dataset.json")
    else:
        (folder / "dataset.json").symlink_to("/dev/zero")
    before = tree(tmp_path)
    line = refused(run(tmp_path, *dataset_args("--overwrite")))
    assert "holds no grainsim dataset" in line
    assert "dataset.json" in line
    assert tree(tmp_path) == before


def _intrude(folder: Path, outside: Path, case: str) -> Path:
    """Put something of the user's where ``--overwrite`` would delete; return its path."""
    frames = folder / "frames"
    if case == "a file in frames":
        path = frames / "notes.txt"
        path.write_text("mine\n", encoding="utf-8")
    elif case == "a file in a frame":
        path = frames / "000000" / "annotation.json"
        path.write_text("{}", encoding="utf-8")
    elif case == "a folder in a frame":
        path = frames / "000001" / "extra"
        path.mkdir()
        (path / "mine.txt").write_text("mine\n", encoding="utf-8")
    elif case == "a frame that is a symlink":
        path = frames / "000001"
        shutil.rmtree(path)
        path.symlink_to(outside, target_is_directory=True)
    elif case == "frames is a symlink":
        path = frames
        shutil.rmtree(path)
        path.symlink_to(outside, target_is_directory=True)
    elif case == "the card is a folder":
        path = folder / "README.md"
        path.unlink()
        path.mkdir()
        (path / "mine.txt").write_text("mine\n", encoding="utf-8")
    else:
        raise AssertionError(case)
    return path


INTRUSIONS = [
    "a file in frames",
    "a file in a frame",
    "a folder in a frame",
    "a frame that is a symlink",
    "frames is a symlink",
    "the card is a folder",
]


@pytest.mark.parametrize("case", INTRUSIONS)
def test_overwrite_refuses_files_a_dataset_does_not_write_and_removes_nothing(
    work: Path, tmp_path_factory: pytest.TempPathFactory, case: str
) -> None:
    outside = tmp_path_factory.mktemp("outside")
    (outside / "precious.txt").write_text("keep me\n", encoding="utf-8")
    path = _intrude(work / "ds", outside, case)
    before, kept = tree(work), tree(outside)
    line = refused(run(work, *dataset_args("--overwrite", frames=1)))
    shown = work.resolve() / path.relative_to(work)
    assert line.startswith(
        f"grainsim: error: --out {(work / 'ds').resolve()}: {shown} is not what a grainsim "
        "dataset writes ("
    )
    assert line.endswith("), and only a dataset's own files are removed: move it away first")
    assert tree(work) == before
    assert tree(outside) == kept


def test_overwrite_replaces_the_dataset_and_keeps_the_users_other_files(work: Path) -> None:
    notes = work / "ds" / "notes.txt"
    notes.write_text("my notes\n", encoding="utf-8")
    done = run(work, *dataset_args("--overwrite", frames=1))
    assert done.returncode == 0, done.stderr
    assert notes.read_text(encoding="utf-8") == "my notes\n"
    names = sorted(p.name for p in (work / "ds").iterdir())
    assert names == sorted([*DATASET_ENTRIES, "notes.txt"])
    assert [p.name for p in (work / "ds" / "frames").iterdir()] == ["000000"]
    assert len(load(work / "ds")) == 1


@pytest.mark.parametrize("mode", ["--resume", "--overwrite", None])
def test_a_run_on_a_folder_another_run_holds_is_refused_naming_its_pid(
    work: Path, mode: str | None
) -> None:
    folder = work / "ds"
    temporary = folder / "frames" / ".000001-inprogress"
    temporary.mkdir()
    (temporary / "frame.json").write_text("{}", encoding="utf-8")  # a frame being written
    with output_lock(folder) as lock:
        assert lock == folder / LOCK_FILE
        assert lock.read_text(encoding="ascii") == f"{os.getpid()}\n"
        before = tree(work)
        line = refused(run(work, *dataset_args(*([mode] if mode else []))))
        assert line == (
            f"grainsim: error: --out {folder.resolve()}: another grainsim dataset run "
            f"(pid {os.getpid()}) is writing this folder; wait for it to end"
        )
        assert tree(work) == before
    assert not (folder / LOCK_FILE).exists()
    assert temporary.is_dir()


def test_resume_while_a_real_run_writes_is_refused_and_the_run_finishes(tmp_path: Path) -> None:
    (tmp_path / "tiny.yaml").write_text(SCENARIO, encoding="utf-8")
    frames = 24
    first = subprocess.Popen(
        [sys.executable, "-m", "grainsim", *dataset_args(frames=frames)],
        cwd=tmp_path,
        env=child_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        lock = tmp_path / "ds" / LOCK_FILE
        deadline = time.monotonic() + TIMEOUT_S
        while not (lock.is_file() and lock.read_text(encoding="ascii").strip()):
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline, "the first run took no lock"
            time.sleep(0.02)
        second = run(tmp_path, *dataset_args("--resume", frames=frames))
        running = first.poll() is None
        _, err = first.communicate(timeout=10 * TIMEOUT_S)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert f"(pid {first.pid}) is writing this folder" in refused(second)
    assert running, f"the first run ended before the second one was refused:\n{err}"
    assert first.returncode == 0, err
    folder = tmp_path / "ds"
    assert sorted(p.name for p in folder.iterdir()) == sorted(DATASET_ENTRIES)
    assert len(load(folder)) == frames
