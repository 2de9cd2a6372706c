"""Provenance of results sections and ``python -m benchmark stale``: a section written now
is current, editing or deleting one of its files makes it stale naming that file, and a
section without provenance is reported. Files are edited only in temporary trees."""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import math
import os
import shutil
import subprocess
import sys
from importlib.machinery import ModuleSpec
from pathlib import Path
from types import ModuleType

import pytest

import benchmark.__main__ as bm
from benchmark import provenance
from benchmark.provenance import Provenance

SOURCES = {
    "scenes/__init__.py": "from scenes.cone import height\n",
    "scenes/cone.py": "def height(r):\n    return 1.0 - 0.42 * r\n",
    "scenes/presets/default.yaml": "cell_m: 0.085\n",
    "benchmark/__init__.py": "",
    "benchmark/__main__.py": "print('run')\n",
    "other/tool.py": "x = 1\n",
}


def _tree(root: Path) -> dict[str, ModuleType]:
    """Write :data:`SOURCES` under ``root``; return the modules a run would have loaded:
    the project's, one outside the project packages, one outside the tree, and the
    ``__main__`` of ``python -m benchmark``."""
    for rel, text in SOURCES.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text, encoding="utf-8")
    modules = {}
    for name, rel in (
        ("scenes", "scenes/__init__.py"),
        ("scenes.cone", "scenes/cone.py"),
        ("benchmark", "benchmark/__init__.py"),
        ("other.tool", "other/tool.py"),
    ):
        modules[name] = ModuleType(name)
        modules[name].__file__ = str(root / rel)
    outside = ModuleType("scenes.elsewhere")
    outside.__file__ = str(root.parent / "site-packages" / "scenes" / "elsewhere.py")
    modules["scenes.elsewhere"] = outside
    main = ModuleType("__main__")
    main.__file__ = str(root / "benchmark/__main__.py")
    main.__spec__ = ModuleSpec("benchmark.__main__", None)
    modules["__main__"] = main
    return modules


def _results(*sections: tuple[str, str]) -> str:
    text = bm.RESULTS_HEADER
    for name, body in sections:
        text = provenance.replace_section(text, name, f"## {name}\n\n{body}\n")
    return text


def test_records_the_project_modules_and_package_data_under_the_root(tmp_path: Path) -> None:
    modules = _tree(tmp_path)
    files = provenance.project_files(tmp_path, modules)
    assert files == [
        "benchmark/__init__.py",
        "benchmark/__main__.py",
        "scenes/__init__.py",
        "scenes/cone.py",
        "scenes/presets/default.yaml",
    ]


def test_digest_is_sha256_over_paths_and_file_hashes_in_path_order(tmp_path: Path) -> None:
    _tree(tmp_path)
    files = ["scenes/cone.py", "benchmark/__init__.py"]
    expected = hashlib.sha256()
    for rel in sorted(files):
        expected.update(rel.encode() + b"\0")
        data = SOURCES[rel].encode()
        expected.update(hashlib.sha256(data).hexdigest().encode() + b"\n")
    hashes = provenance.file_hashes(tmp_path, files)
    assert provenance.combined_digest(hashes) == expected.hexdigest()


def test_comment_round_trips() -> None:
    p = Provenance("a" * 40, "no", "b" * 64, {"scenes/cone.py": "0123456789ab", "x/y.py": "c" * 12})
    assert Provenance.parse(f"figures\n\n{p.comment()}\n") == p
    assert Provenance.parse("figures without provenance\n") is None
    nothing = Provenance("unknown", "unknown", "d" * 64, {})
    assert Provenance.parse(nothing.comment()) == nothing


def test_a_section_written_now_is_current_and_an_edit_makes_it_stale(tmp_path: Path) -> None:
    modules = _tree(tmp_path)
    recorded = provenance.record(tmp_path, modules)
    text = _results(("fill", f"figures\n\n{recorded.summary()}\n\n{recorded.comment()}"))
    assert provenance.stale_sections(text, tmp_path) == (1, [])

    (tmp_path / "scenes/cone.py").write_text("def height(r):\n    return 1.0 - 0.43 * r\n")
    (tmp_path / "other/tool.py").write_text("x = 2\n")  # not recorded: changes nothing
    count, [finding] = provenance.stale_sections(text, tmp_path)
    assert count == 1
    assert (finding.section, finding.changed, finding.gone) == ("fill", ("scenes/cone.py",), ())
    assert finding.line() == "fill: stale, 1 of 5 files changed: scenes/cone.py"

    (tmp_path / "scenes/presets/default.yaml").unlink()
    _, [finding] = provenance.stale_sections(text, tmp_path)
    assert finding.gone == ("scenes/presets/default.yaml",)
    assert "1 gone: scenes/presets/default.yaml" in finding.line()


def test_a_file_modified_during_the_run_keeps_the_section_stale(tmp_path: Path) -> None:
    modules = _tree(tmp_path)
    started_s = 1_000_000.0
    for rel in SOURCES:
        os.utime(tmp_path / rel, (started_s - 60.0, started_s - 60.0))
    os.utime(tmp_path / "scenes/cone.py", (started_s + 5.0, started_s + 5.0))
    recorded = provenance.record(tmp_path, modules, started_s)
    assert recorded.changed_in_run == ["scenes/cone.py"]
    assert recorded.files["scenes/cone.py"] == provenance.CHANGED_IN_RUN
    assert "1 of them changed while it ran (scenes/cone.py)" in recorded.summary()
    text = _results(("fill", recorded.comment()))
    _, [finding] = provenance.stale_sections(text, tmp_path)
    assert finding.line() == "fill: stale, 1 changed while it ran: scenes/cone.py"


def test_a_section_without_provenance_is_reported(tmp_path: Path) -> None:
    modules = _tree(tmp_path)
    recorded = provenance.record(tmp_path, modules)
    text = _results(("old", "figures from before"), ("new", recorded.comment()))
    count, findings = provenance.stale_sections(text, tmp_path)
    assert count == 2
    assert [(f.section, f.recorded) for f in findings] == [("old", False)]
    assert findings[0].line().startswith("old: no provenance recorded")


def test_subsections_belong_to_their_section() -> None:
    text = _results(("fill", "a\n\n### Knobs\n\nb"), ("ipm", "c"))
    assert [name for name, _ in provenance.sections(text)] == ["fill", "ipm"]
    assert "### Knobs" in provenance.sections(text)[0][1]


def test_git_state_of_this_checkout() -> None:
    if not (provenance.REPO_ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    commit, dirty = provenance.git_state(provenance.REPO_ROOT, ["benchmark/provenance.py"])
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=provenance.REPO_ROOT, capture_output=True, text=True
    ).stdout.strip()
    assert commit == head
    assert dirty in ("yes", "no")


def test_write_results_then_stale_on_a_copy_of_the_tree(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A section written by the Reporter holds the yardstick and the provenance of this
    process's modules; ``stale`` finds it current against a copy of the files it names,
    and stale naming the one file edited in the copy."""
    results = tmp_path / "RESULTS.md"
    results.write_text(_results(("kept", "older figures")), encoding="utf-8")
    out = io.StringIO()
    reporter = bm.Reporter(json_mode=True, out=out)
    reporter.write_results(argparse.Namespace(results=results, quick=True), "probe", "figures")
    reporter.figures({"figure": 1.0})
    text = results.read_text(encoding="utf-8")
    [(_, body)] = [s for s in provenance.sections(text) if s[0] == "probe"]
    recorded = Provenance.parse(body)
    assert recorded is not None
    assert "benchmark/provenance.py" in recorded.files
    assert "benchmark/yardstick.py" in recorded.files
    figures = json.loads(out.getvalue().splitlines()[-1])
    assert figures["figure"] == 1.0
    assert figures["provenance"]["sha256"] == recorded.digest
    assert figures["provenance"]["files"] == sorted(recorded.files)
    for key in ("sgbm_3way_ms", "sgbm_ms", "numpy_matmul_ms", "numpy_fft_ms"):
        assert math.isfinite(figures["yardstick"][key]), key
        assert figures["yardstick"][key] > 0.0, key
    assert f"SGBM_3WAY {figures['yardstick']['sgbm_3way_ms']:.1f} ms" in body

    tree = tmp_path / "tree"
    for rel in recorded.files:
        (tree / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(provenance.REPO_ROOT / rel, tree / rel)
    argv = ["stale", "--results", str(results), "--root", str(tree)]
    assert bm.main(argv) == 1  # "kept" has no provenance
    assert capsys.readouterr().out.splitlines() == [
        "kept: no provenance recorded (measured before sections kept it)"
    ]

    results.write_text(provenance.replace_section(text, "kept", ""), encoding="utf-8")
    assert bm.main(argv) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"{results}: every section is current (1 checked)"
    ]

    with (tree / "benchmark/yardstick.py").open("a", encoding="utf-8") as f:
        f.write("\n")
    assert bm.main(argv) == 1
    [line] = capsys.readouterr().out.splitlines()
    assert line == f"probe: stale, 1 of {len(recorded.files)} files changed: benchmark/yardstick.py"


def test_stale_cli_exit_status_without_a_results_file(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "benchmark", "stale", "--results", str(tmp_path / "none.md")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 2
    assert "cannot read the results file" in done.stderr
