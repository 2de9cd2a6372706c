"""Estimation: the fusion of IPM messages with the grain fill model (seed chapter 6).

:mod:`~ipm_eval.fusion.estimator` holds the estimator and the model-only predictor;
:mod:`~ipm_eval.fusion.fusing` the :class:`FusingPerception` that wraps any perception with
both (and the :class:`EstimatingPerception` protocol the loop asks for);
:mod:`~ipm_eval.fusion.config` their settings; :mod:`~ipm_eval.fusion.growth` the Eq.
6.8-6.9 flow fit; :mod:`~ipm_eval.fusion.profile` the longitudinal profile model they
predict with. Fusion consumes heightmaps and vehicle state only: it may import ``scenes``,
the IPM message of :mod:`ipm_eval.perception.ipm_output` and :mod:`ipm_eval.metrics`, never
``render`` or ``sensors`` (``tests/test_layers.py`` checks it).
"""
