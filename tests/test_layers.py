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
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The packages, lowest first: each may import those before it and itself.
LAYERS = ("scenes", "render", "sensors", "ipm_eval", "grainsim", "benchmark")

#: Modules that consume heightmaps and vehicle state only (so they run with ground-truth
#: perception and nothing rendered), and the packages they must never reach.
HEADLESS_MODULES = (
    "ipm_eval.fill_strategy",
    "ipm_eval.movement",
    "ipm_eval.hinf",
    "ipm_eval.fusion",
    "ipm_eval.fusion_profile",
)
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


def headless_violations(root: Path) -> list[str]:
    """``module -> ... -> forbidden`` chains from a headless module to ``render`` or
    ``sensors`` through the project's import statements (package ``__init__`` files are
    not followed implicitly: only the modules a statement names)."""
    graph = project_imports(root)
    chains: list[str] = []
    for start in HEADLESS_MODULES:
        if start not in graph:
            continue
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
    for module in HEADLESS_MODULES:
        assert module in files
    assert {m.split(".")[0] for m in files} == set(LAYERS)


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
            "def f():\n    from ipm_eval.metrics import x\n",
            "sensors.camera -> ipm_eval.metrics",
        ),
        (
            "ipm_eval/loop.py",
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from grainsim import cli\n",
            "ipm_eval.loop -> grainsim.cli",
        ),
        ("render/raster.py", "from ..sensors import camera\n", "render.raster -> sensors.camera"),
    ],
)
def test_checker_catches_an_upward_import(tmp_path, rel, text, expected) -> None:
    sources = {
        "render/raster.py": "",
        "sensors/camera.py": "",
        "ipm_eval/metrics.py": "x = 1\n",
        "grainsim/cli.py": "",
        "scenes/world.py": "",
        "ipm_eval/loop.py": "",
    }
    sources[rel] = text
    root = _scratch_tree(tmp_path, sources)
    assert upward_imports(root) == [expected]


def test_checker_catches_render_reached_through_another_module(tmp_path) -> None:
    root = _scratch_tree(
        tmp_path,
        {
            "ipm_eval/fusion.py": "from ipm_eval import helpers\n",
            "ipm_eval/helpers.py": "import sensors.stereo\n",
            "sensors/stereo.py": "",
            "ipm_eval/movement.py": "import numpy\nfrom scenes import specs\n",
            "scenes/specs.py": "",
        },
    )
    assert headless_violations(root) == ["ipm_eval.fusion -> ipm_eval.helpers -> sensors.stereo"]
    assert upward_imports(root) == []
