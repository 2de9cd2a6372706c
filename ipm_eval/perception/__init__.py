"""The perception under test: what it receives and what it answers.

:mod:`~ipm_eval.perception.ipm_output` is the IPM message (seed section 5.2.1) every
perception answers with; :mod:`~ipm_eval.perception.sources` the per-tick
:class:`PerceptionFrame`, the :class:`Perception` protocol, the built-in sources and the
loading of a user's plug-in; :mod:`~ipm_eval.perception.stereo_ipm` the reference
stereo-SGBM IPM, with its cart-independent disparity steps in
:mod:`~ipm_eval.perception.disparity` and its compiled loops in
:mod:`~ipm_eval.perception.stereo_kernel`; :mod:`~ipm_eval.perception.lidar_benchmark` the
LiDAR benchmark pipeline. Modules here may import ``scenes``, ``render``, ``sensors`` and
:mod:`ipm_eval.metrics` (and, inside ``make_perception`` only,
:mod:`ipm_eval.fusion.fusing` for ``stereo+fusion``); this ``__init__`` imports nothing, so
importing the message does not load the renderer.
"""
