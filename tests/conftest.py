"""Test-wide settings.

Hypothesis draws its examples from a fixed seed (``derandomize``), so ``make test`` runs
the same cases on every machine and a red run is a change in the code or its
dependencies, never the draw. ``HYPOTHESIS_PROFILE=explore`` draws fresh examples each run
to look for new failures; a failure it finds is kept as an ``@example``.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))
