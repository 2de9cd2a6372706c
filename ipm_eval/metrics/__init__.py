"""Scores of one frame against the truth, and the record helpers every output uses.

:mod:`~ipm_eval.metrics.errors` holds the heightmap errors, the Eq. 6.11 neighbourhood
MAE, KITTI's D1 and bad-N disparity scores and :func:`~ipm_eval.metrics.errors.confidently_wrong`
(one definition for ``score`` and ``evaluate-frames``); :mod:`~ipm_eval.metrics.tracking`
the error of a believed cart pose (:func:`~ipm_eval.metrics.tracking.rim_pose_error`) and
how a sequence of frames kept the cart; :mod:`~ipm_eval.metrics.records` rounds values for
JSON and CSV. Metrics import numpy only: every room may use them.
"""
