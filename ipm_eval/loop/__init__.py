"""The closed unloading loop that scores a perception by what it does (seed chapters 4-6).

:mod:`~ipm_eval.loop.closed_loop` holds :class:`ClosedLoop` (``reset`` / ``step`` /
``run``); :mod:`~ipm_eval.loop.result` the per-tick record, :class:`LoopResult` and the
run's metrics; :mod:`~ipm_eval.loop.sensing` GNSS and the perception LiDAR;
:mod:`~ipm_eval.loop.sense_ahead` the worker that senses the next tick while this one is
controlled; :mod:`~ipm_eval.loop.figures` the run's plots. The loop is the one room that
may import every other room of ``ipm_eval`` besides ``scenes``, ``render`` and ``sensors``.
"""
