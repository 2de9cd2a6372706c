"""Estimation: the fusion of IPM messages with the grain fill model (seed chapter 6).

:mod:`~ipm_eval.fusion.estimator` holds the estimator, the model-only predictor and the
:class:`FusingPerception` that wraps any perception with the estimator;
:mod:`~ipm_eval.fusion.profile` the longitudinal profile model they predict with. Fusion
consumes heightmaps and vehicle state only: it may import ``scenes``, the IPM message of
:mod:`ipm_eval.perception.ipm_output` and :mod:`ipm_eval.metrics`, never ``render`` or
``sensors`` (``tests/test_layers.py`` checks it).
"""
