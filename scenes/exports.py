"""Package exports loaded on first use.

``render`` and ``sensors`` export their public names from ``__init__.py``, but importing
one of their light modules (``sensors.lidar`` for its method names, ``render.geometry``
for the label ids) must not load OpenGL, Open3D or SciPy's signal processing for every
other name: a command line that only validates a file would start seconds later. A
package lists each name with the module that defines it; :func:`lazy_exports` gives the
module-level ``__getattr__`` and ``__dir__`` (PEP 562) that import the module when the
name is first read. Type checkers see the same names through ``TYPE_CHECKING`` imports.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` whose public names are ``exports``
    (name → the module that defines it). A name is imported on first read and kept in
    the package's namespace; an unknown name raises AttributeError as usual."""
    namespace = importlib.import_module(package).__dict__

    def getattr_(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def dir_() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return getattr_, dir_
