"""Perception under test and how it is scored, in five rooms:

- :mod:`ipm_eval.perception` — the IPM message, the reference stereo IPM, the LiDAR
  benchmark pipeline, the built-in perception sources and plug-in loading;
- :mod:`ipm_eval.fusion` — the chapter 6 estimator that turns IPM messages into a full
  fill profile, and its profile model;
- :mod:`ipm_eval.control` — the fill strategy, the movement controllers and the H∞ design;
- :mod:`ipm_eval.loop` — the steppable closed loop and its figures;
- :mod:`ipm_eval.metrics` — per-frame errors and the record helpers every output uses.

The package itself imports only the IPM message (numpy and ``scenes``), the one type
every perception answers with, so ``from ipm_eval import IPMOutput`` works and
``import ipm_eval.control`` loads no renderer. ``docs/design.md`` states which room may
import which.
"""

from ipm_eval.perception.ipm_output import HEIGHT_STEP_M, IPMOutput, IPMStatus

__all__ = ["HEIGHT_STEP_M", "IPMOutput", "IPMStatus"]
