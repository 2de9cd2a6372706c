"""Control: what the unloading controller decides from the perceived fill.

:mod:`~ipm_eval.control.fill_strategy` picks the row and switches the auger (seed chapter 4
strategies, Eq. 4.1 / 5.6 metrics); :mod:`~ipm_eval.control.movement` moves the cart under
the boot through Machine Sync nudges, open loop or with the H∞ controller of
:mod:`~ipm_eval.control.hinf` (shipped as ``data/hinf_small_nudge.json``);
:mod:`~ipm_eval.control.unloading` joins them into the :class:`UnloadingController` the
closed loop calls every tick (the protocol, the command, and the scenario's controller).
Their settings are :class:`scenes.operation.ControllerSpec`, which lives with the scenario
schema because ``scenes`` validates every scenario file. Control may import ``scenes`` and
the IPM message only, never ``render`` or ``sensors`` (``tests/test_layers.py`` checks it).
"""
