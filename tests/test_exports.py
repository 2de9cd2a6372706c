"""Package exports loaded on first use (:mod:`scenes.exports`): ``render`` and
``sensors`` list every public name once with its module, type checkers see the same
names, each resolves to its module's object, and importing a light module of either
package (or the command line) loads no OpenGL, Open3D or OpenCV."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAZY_PACKAGES = ("scenes", "render", "sensors")
#: Modules a light import must not load (the renderers, OpenCV, Open3D, and the SciPy
#: signal processing the lens and image-formation modules use: ~1.5 s of start-up).
HEAVY = (
    "OpenGL",
    "open3d",
    "cv2",
    "trimesh",
    "scipy.signal",
    "render.raster",
    "render.raycast",
    "sensors.imaging",
    "sensors.lens_dust",
)


def _type_checking_names(package: str) -> dict[str, str]:
    """name → module of the ``from M import N`` statements under ``if TYPE_CHECKING:``."""
    tree = ast.parse((ROOT / package / "__init__.py").read_text(encoding="utf-8"))
    found: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for stmt in node.body:
                assert isinstance(stmt, ast.ImportFrom)
                found.update({alias.name: str(stmt.module) for alias in stmt.names})
    return found


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_each_name_is_listed_once_with_its_module(package: str) -> None:
    module = importlib.import_module(package)
    assert sorted(module._EXPORTS) == sorted(module.__all__)
    assert _type_checking_names(package) == module._EXPORTS


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_each_name_resolves_to_its_modules_object(package: str) -> None:
    module = importlib.import_module(package)
    for name, where in module._EXPORTS.items():
        assert getattr(module, name) is getattr(importlib.import_module(where), name)
    assert set(module.__all__) <= set(dir(module))
    with pytest.raises(AttributeError, match=f"module '{package}' has no attribute 'nope'"):
        _ = module.nope


@pytest.mark.parametrize(
    "statement",
    [
        "import grainsim.cli",
        "import grainsim.dataset_format",
        "from sensors.lidar import METHODS",
        "from render.geometry import Label",
    ],
)
def test_light_imports_load_no_renderer(statement: str) -> None:
    code = (
        f"{statement}\nimport sys\n"
        f"heavy = {HEAVY!r}\n"
        "loaded = (m for m in sys.modules if m in heavy or m.split('.')[0] in heavy)\n"
        "print(' '.join(sorted(loaded)))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == ""
