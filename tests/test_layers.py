"""The import rule of docs/design.md, read from the source: every ``import`` statement of
every module (module level, inside functions and under ``TYPE_CHECKING`` alike).

- A package imports only packages at or below it: ``scenes`` ← ``render`` ← ``sensors`` ←
  ``ipm_eval`` ← ``grainsim`` ← ``benchmark``.
- The controller and fusion modules of ``ipm_eval`` import neither ``render`` nor
  ``sensors``, directly or through another module of the project they import.

The checker runs on a tree given by its root, so the tests below also show it catching
each kind of violation in a scratch tree.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The packages, lowest first: each may import those before it and itself.
LAYERS = ("scenes", "render", "sensors", "ipm_eval", "grainsim", "benchmark")

#: Rooms of ``ipm_eval`` that consume heightmaps and vehicle state only (so they run with
#: ground-truth perception and nothing rendered), and the packages they must never reach.
HEADLESS_PACKAGES = ("ipm_eval.control", "ipm_eval.fusion")
HEADLESS_FORBIDDEN = ("render", "sensors")


def module_files(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of the layered packages."""
    found: dict[str, Path] = {}
    for package in LAYERS:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def imported_modules(path: Path, module: str, files: dict[str, Path]) -> set[str]:
    """The project modules the import statements of ``path`` load by name: for ``from P
    import N``, the module ``P.N`` when there is one, else ``P``; for ``import P.Q``, the
    longest of ``P.Q``, ``P`` that is a module. Relative imports are resolved against
    ``module``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_package = path.name == "__init__.py"

    def longest_module(name: str) -> str | None:
        parts = name.split(".")
        while parts and ".".join(parts) not in files:
            parts.pop()
        return ".".join(parts) if parts else None

    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                prefix = ".".join([*base, node.module] if node.module else base)
            else:
                prefix = node.module or ""
            names = [
                f"{prefix}.{alias.name}" if f"{prefix}.{alias.name}" in files else prefix
                for alias in node.names
            ]
        else:
            continue
        found.update(m for m in map(longest_module, names) if m is not None)
    return found


def project_imports(root: Path) -> dict[str, set[str]]:
    """Module -> the project modules its import statements name."""
    files = module_files(root)
    return {module: imported_modules(path, module, files) for module, path in files.items()}


def layer_of(module: str) -> int:
    return LAYERS.index(module.split(".")[0])


def upward_imports(root: Path) -> list[str]:
    """``importer -> imported`` for every import of a package above the importer's."""
    return sorted(
        f"{module} -> {target}"
        for module, targets in project_imports(root).items()
        for target in targets
        if layer_of(target) > layer_of(module)
    )


def with_parent_packages(module: str, files: dict[str, Path]) -> list[str]:
    """What importing ``module`` runs: each enclosing package's ``__init__``, outermost
    first, then the module itself."""
    parts = module.split(".")
    names = [".".join(parts[:i]) for i in range(1, len(parts) + 1)]
    return [name for name in names if name in files]


def headless_modules(root: Path) -> list[str]:
    """Every module of the headless rooms, their ``__init__`` files included."""
    return sorted(
        module
        for module in module_files(root)
        if any(module == p or module.startswith(p + ".") for p in HEADLESS_PACKAGES)
    )


def headless_violations(root: Path) -> list[str]:
    """``module -> ... -> forbidden`` chains from a headless module to ``render`` or
    ``sensors`` through the project's import statements, following what Python runs for
    each: importing ``a.b.c`` also runs ``a/__init__`` and ``a/b/__init__``."""
    files = module_files(root)
    imports = project_imports(root)

    def runs(target: str) -> list[str]:
        if target.split(".")[0] in HEADLESS_FORBIDDEN:
            return [target]  # the chain ends here: name the module the statement names
        return with_parent_packages(target, files)

    graph = {
        module: {m for target in targets for m in runs(target)}
        for module, targets in imports.items()
    }
    chains: list[str] = []
    for start in headless_modules(root):
        seen = {start}
        frontier: list[tuple[str, list[str]]] = [(start, [start])]
        while frontier:
            module, chain = frontier.pop()
            for target in sorted(graph.get(module, ())):
                if target.split(".")[0] in HEADLESS_FORBIDDEN:
                    chains.append(" -> ".join([*chain, target]))
                elif target not in seen:
                    seen.add(target)
                    frontier.append((target, [*chain, target]))
    return sorted(chains)


def test_no_package_imports_one_above_it() -> None:
    assert upward_imports(ROOT) == []


def test_controller_and_fusion_never_reach_render_or_sensors() -> None:
    assert headless_violations(ROOT) == []


def test_the_checker_sees_every_layered_module() -> None:
    files = module_files(ROOT)
    assert {"ipm_eval.control.movement", "ipm_eval.fusion.estimator"} <= set(headless_modules(ROOT))
    assert {m.split(".")[0] for m in files} == set(LAYERS)


def test_importing_control_and_fusion_loads_no_renderer() -> None:
    """The same rule at run time: a fresh interpreter that imports every headless module
    has loaded neither ``render`` nor ``sensors`` (nor OpenCV or OpenGL)."""
    modules = ", ".join(headless_modules(ROOT))
    code = (
        f"import {modules}\n"
        "import sys\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('render', 'sensors', 'cv2', 'OpenGL', 'open3d'))\n"
        "print(' '.join(bad))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == ""


def _scratch_tree(tmp_path: Path, sources: dict[str, str]) -> Path:
    for package in LAYERS:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("", encoding="utf-8")
    for rel, text in sources.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text, encoding="utf-8")
    return tmp_path


@pytest.mark.parametrize(
    ("rel", "text", "expected"),
    [
        ("scenes/world.py", "import render.raster\n", "scenes.world -> render.raster"),
        (
            "sensors/camera.py",
            "def f():\n    from ipm_eval.metrics.errors import x\n",
            "sensors.camera -> ipm_eval.metrics.errors",
        ),
        (
            "ipm_eval/loop/closed_loop.py",
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from grainsim import cli\n",
            "ipm_eval.loop.closed_loop -> grainsim.cli",
        ),
        ("render/raster.py", "from ..sensors import camera\n", "render.raster -> sensors.camera"),
    ],
)
def test_checker_catches_an_upward_import(tmp_path, rel, text, expected) -> None:
    sources = {
        "render/raster.py": "",
        "sensors/camera.py": "",
        "ipm_eval/metrics/errors.py": "x = 1\n",
        "grainsim/cli.py": "",
        "scenes/world.py": "",
        "ipm_eval/loop/closed_loop.py": "",
    }
    sources[rel] = text
    root = _scratch_tree(tmp_path, sources)
    assert upward_imports(root) == [expected]


def test_checker_follows_the_package_init_an_import_runs(tmp_path) -> None:
    root = _scratch_tree(
        tmp_path,
        {
            "ipm_eval/control/movement.py": "from ipm_eval.perception import message\n",
            "ipm_eval/perception/__init__.py": "from ipm_eval.perception import stereo\n",
            "ipm_eval/perception/message.py": "",
            "ipm_eval/perception/stereo.py": "import render.raster\n",
            "render/raster.py": "",
        },
    )
    assert headless_violations(root) == [
        "ipm_eval.control.movement -> ipm_eval.perception -> ipm_eval.perception.stereo"
        " -> render.raster"
    ]


def test_checker_catches_render_reached_through_another_module(tmp_path) -> None:
    root = _scratch_tree(
        tmp_path,
        {
            "ipm_eval/fusion/estimator.py": "from ipm_eval import helpers\n",
            "ipm_eval/helpers.py": "import sensors.stereo\n",
            "sensors/stereo.py": "",
            "ipm_eval/control/movement.py": "import numpy\nfrom scenes import specs\n",
            "scenes/specs.py": "",
        },
    )
    assert headless_violations(root) == [
        "ipm_eval.fusion.estimator -> ipm_eval.helpers -> sensors.stereo"
    ]
    assert upward_imports(root) == []
