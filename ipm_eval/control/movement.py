"""Movement controls: from a desired boot position in the cart to Machine Sync nudges
(seed sections 4.1.2 and 5.1.1).

Coordinates
-----------
``p``: the Machine Sync relative position, m, + = tractor (and cart) further forward
relative to the combine (:class:`scenes.machine_sync.MachineSync`). ``x``: the auger boot's
x in the cart frame, m, + = toward the cart's front. When the cart moves forward the boot
moves backward in it::

    x_boot = x_boot_home − (p − p_home)        (BootGeometry)

Two movement controllers share one interface (:class:`MovementController`):
``step(t_s, desired_x_cart_m, actual_x_cart_m) -> int``, the nudges to send now
(+ = tractor forward), so a closed loop can swap them.

* :class:`OpenLoopMovement` (Fig. 4.1): the nudge handler commands nudges so that the
  commanded position — estimated by counting nudges from the home point, Eq. 5.5 — is as
  close as possible to the desired one; the measured position is not used.
* :class:`ClosedLoopMovement` (Fig. 4.2): the H∞ controller of :mod:`ipm_eval.control.hinf`,
  discretised with Tustin's method (bilinear; it keeps the controller's stability and its
  frequency response near the crossover) at the control rate (default 5 Hz), acts on the
  tracking error; its output u, the adjusted desired location, goes through the same
  nudge handler.

Nudge quantisation (the seed calls it "negligible"; with G_S's 22 % overshoot per nudge it
is not, so three measures were chosen and measured in tests/ipm_eval/test_movement.py):

* the reference is snapped to the nudge grid ``home + k · nudge``, the positions Machine
  Sync can actually hold (its DC gain is 1), so the error can reach zero;
* while |e| <= ``deadband_m`` (half a nudge: a grid point is always that close) and the
  measured position moves slower than ``rest_speed_mps``, the controller is held (state
  and output frozen), instead of integrating an error no nudge can remove; without the
  hold it limit-cycles between neighbouring grid points (e.g. under a 0.2 m disturbance,
  which leaves 0.048 m at the best grid point);
* the output quantiser has hysteresis: u must be ``0.5 + hysteresis_nudges`` nudges from
  the commanded position before a nudge is sent, so a u that creeps slowly between two
  grid points (K follows G_S's slow zero at −0.17 rad/s) does not toggle between them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol

import control as ct
import numpy as np

from ipm_eval.control.hinf import hinf_controller
from scenes.constants import NUDGE_M
from scenes.machine_sync import commanded_location_estimate

#: Default control rate of the closed-loop movement controller, Hz (seed section 5.2.1:
#: perception and control run at 5 Hz).
CONTROL_RATE_HZ = 5.0

#: Slack, s, so that loop times accumulated in floating point still hit a tick (chosen).
_TICK_EPS_S = 1e-9

DiscretisationMethod = Literal["tustin", "zoh"]


@dataclass(frozen=True)
class BootGeometry:
    """Where the boot is in the cart when Machine Sync is at a given position.

    Attributes
    ----------
    x_boot_home_cart_m : boot x in the cart frame at the home point, m.
    p_home_m : Machine Sync relative position at the home point, m.
    """

    x_boot_home_cart_m: float = 0.0
    p_home_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x_boot_home_cart_m", "p_home_m"):
            _finite(name, getattr(self, name))

    def boot_x_cart_m(self, p_m: float) -> float:
        """Boot x in the cart frame, m, at Machine Sync position ``p_m`` (m)."""
        return self.x_boot_home_cart_m - (p_m - self.p_home_m)

    def position_m(self, x_boot_cart_m: float) -> float:
        """Machine Sync position, m, that puts the boot at ``x_boot_cart_m`` (m)."""
        return self.p_home_m + (self.x_boot_home_cart_m - x_boot_cart_m)


class CommandedLocationEstimator:
    """Seed Eq. 5.5: the commanded position counted from the home point.

    ``x̂_CMD = x_HP + d_nudge (N₊ − N₋)``. Until :meth:`calibrate_home` is called the home
    point is ``home_m`` (seed 5.1.1: the operator clicks when the tractor reaches it and the
    controller records the current relative location).
    """

    def __init__(self, home_m: float = 0.0, nudge_m: float = NUDGE_M) -> None:
        self._nudge_m = _positive("nudge_m", nudge_m)
        self.calibrate_home(home_m)

    def calibrate_home(self, position_m: float) -> None:
        """Record ``position_m`` (m) as the home point and restart the counters."""
        self._home_m = _finite("position_m", position_m)
        self._n_forward = 0
        self._n_backward = 0

    def record(self, nudges: int) -> None:
        """Count ``nudges`` sent to Machine Sync (+ forward, − backward)."""
        if nudges > 0:
            self._n_forward += int(nudges)
        else:
            self._n_backward += -int(nudges)

    @property
    def home_m(self) -> float:
        """Home point, m."""
        return self._home_m

    @property
    def counts(self) -> tuple[int, int]:
        """(N₊, N₋)."""
        return self._n_forward, self._n_backward

    @property
    def estimate_m(self) -> float:
        """Estimated commanded position, m (Eq. 5.5)."""
        return commanded_location_estimate(
            self._home_m, self._n_forward, self._n_backward, self._nudge_m
        )


def nudges_toward(target_m: float, commanded_m: float, nudge_m: float = NUDGE_M) -> int:
    """The nudge handler: nudges that bring the commanded position closest to the target.

    ``round((target − commanded) / nudge)``, halves away from zero; 0 when the commanded
    position is already within half a nudge. Positions in m.
    """
    offset = (_finite("target_m", target_m) - _finite("commanded_m", commanded_m)) / _positive(
        "nudge_m", nudge_m
    )
    return int(math.copysign(math.floor(abs(offset) + 0.5), offset))


class MovementController(Protocol):
    """What a closed loop needs from a movement controller."""

    def step(self, t_s: float, desired_x_cart_m: float, actual_x_cart_m: float) -> int:
        """Nudges to send at time ``t_s`` (s), + = tractor forward; boot positions in the
        cart frame, m."""
        ...

    @property
    def commanded_m(self) -> float:
        """The controller's estimate of Machine Sync's commanded position, m."""
        ...


class OpenLoopMovement:
    """Open-loop movement controls (Fig. 4.1): nudge handler + Eq. 5.5 estimator.

    Parameters
    ----------
    geometry : BootGeometry
    nudge_m : float, m (> 0).
    """

    def __init__(self, geometry: BootGeometry, nudge_m: float = NUDGE_M) -> None:
        self.geometry = geometry
        self._nudge_m = _positive("nudge_m", nudge_m)
        self.estimator = CommandedLocationEstimator(geometry.p_home_m, nudge_m)

    def step(self, t_s: float, desired_x_cart_m: float, actual_x_cart_m: float) -> int:
        """Nudges that put the commanded position nearest the desired boot position
        (``t_s`` and ``actual_x_cart_m`` are unused: open loop)."""
        target_m = self.geometry.position_m(_finite("desired_x_cart_m", desired_x_cart_m))
        n = nudges_toward(target_m, self.estimator.estimate_m, self._nudge_m)
        self.estimator.record(n)
        return n

    @property
    def commanded_m(self) -> float:
        return self.estimator.estimate_m


class ClosedLoopMovement:
    """Closed-loop movement controls (Fig. 4.2): discretised H∞ controller + nudge handler.

    The controller runs on deviations from the commanded position at the first tick (a
    bumpless start: Machine Sync is assumed at rest there, and G has unit DC gain), so
    u = u₀ + K(e) with e = r − y in Machine Sync coordinates.

    Parameters
    ----------
    geometry : BootGeometry
    controller : continuous SISO ``control.StateSpace`` K (default: the shipped H∞ design
        :func:`ipm_eval.control.hinf.hinf_controller`).
    rate_hz : control rate, Hz (> 0). Calls of :meth:`step` between ticks return 0.
    method : ``"tustin"`` (default) or ``"zoh"`` discretisation of K.
    deadband_m : the controller is held while |e| <= this, m, >= 0 (default half a nudge).
    nudge_m : float, m (> 0).
    snap_reference : snap the reference to the nudge grid (default True).
    rest_speed_mps : the hold applies only while |Δy| / dt <= this, m/s, >= 0 (chosen
        default 0.01 m/s: settled within a 1 cm per second drift).
    hysteresis_nudges : extra quantiser threshold in nudges, in [0, 1] (chosen default 0.1:
        the smallest tried that stops the toggling in the 0.8 m step test).
    """

    def __init__(
        self,
        geometry: BootGeometry,
        controller: ct.StateSpace | None = None,
        *,
        rate_hz: float = CONTROL_RATE_HZ,
        method: DiscretisationMethod = "tustin",
        deadband_m: float = 0.5 * NUDGE_M,
        nudge_m: float = NUDGE_M,
        snap_reference: bool = True,
        rest_speed_mps: float = 0.01,
        hysteresis_nudges: float = 0.1,
    ) -> None:
        self._hysteresis = _finite("hysteresis_nudges", hysteresis_nudges)
        if not 0.0 <= self._hysteresis <= 1.0:
            raise ValueError(f"`hysteresis_nudges` must be in [0, 1], got {hysteresis_nudges!r}")
        self._rest_speed_mps = _finite("rest_speed_mps", rest_speed_mps)
        if self._rest_speed_mps < 0.0:
            raise ValueError(f"`rest_speed_mps` must be >= 0 m/s, got {rest_speed_mps!r}")
        self._y_prev_m: float | None = None
        self.geometry = geometry
        self._snap = bool(snap_reference)
        self._dt_s = 1.0 / _positive("rate_hz", rate_hz)
        if method not in ("tustin", "zoh"):
            raise ValueError(f"`method` must be 'tustin' or 'zoh', got {method!r}")
        self._deadband_m = _finite("deadband_m", deadband_m)
        if self._deadband_m < 0.0:
            raise ValueError(f"`deadband_m` must be >= 0 m, got {deadband_m!r}")
        self._nudge_m = _positive("nudge_m", nudge_m)
        k = hinf_controller() if controller is None else controller
        if k.ninputs != 1 or k.noutputs != 1:
            raise ValueError(f"`controller` must be SISO, got {k.ninputs} in, {k.noutputs} out")
        kd = ct.c2d(ct.ss(k), self._dt_s, method=method)
        self._ad = np.asarray(kd.A, float)
        self._bd = np.asarray(kd.B, float)[:, 0]
        self._cd = np.asarray(kd.C, float)[0]
        self._dd = float(np.asarray(kd.D, float)[0, 0])
        self.estimator = CommandedLocationEstimator(geometry.p_home_m, nudge_m)
        self._x = np.zeros(self._ad.shape[0])
        self._u0_m: float | None = None
        self._next_tick_s: float | None = None
        self.last_u_m = math.nan

    @property
    def dt_s(self) -> float:
        """Control period, s."""
        return self._dt_s

    @property
    def commanded_m(self) -> float:
        return self.estimator.estimate_m

    def reset(self) -> None:
        """Forget the controller state; the next tick is a fresh bumpless start."""
        self._x = np.zeros_like(self._x)
        self._u0_m = None
        self._next_tick_s = None
        self._y_prev_m = None

    def step(self, t_s: float, desired_x_cart_m: float, actual_x_cart_m: float) -> int:
        """Nudges to send now; runs the controller only on a control tick."""
        t = _finite("t_s", t_s)
        if self._next_tick_s is not None and t < self._next_tick_s - _TICK_EPS_S:
            return 0
        if self._next_tick_s is None:
            self._next_tick_s = t
        while self._next_tick_s <= t + _TICK_EPS_S:  # skip ticks missed by a slow caller
            self._next_tick_s += self._dt_s
        r_m = self.geometry.position_m(_finite("desired_x_cart_m", desired_x_cart_m))
        y_m = self.geometry.position_m(_finite("actual_x_cart_m", actual_x_cart_m))
        if self._u0_m is None:
            self._u0_m = self.estimator.estimate_m
        if self._snap:
            r_m = self.estimator.home_m + self._nudge_m * nudges_toward(
                r_m, self.estimator.home_m, self._nudge_m
            )
        e_m = r_m - y_m
        speed_mps = math.inf if self._y_prev_m is None else abs(y_m - self._y_prev_m) / self._dt_s
        self._y_prev_m = y_m
        if abs(e_m) > self._deadband_m or speed_mps > self._rest_speed_mps:
            u_m = self._u0_m + float(self._cd @ self._x) + self._dd * e_m
            self._x = self._ad @ self._x + self._bd * e_m
        else:  # held: output as if e = 0, state frozen
            u_m = self._u0_m + float(self._cd @ self._x)
        self.last_u_m = u_m
        offset_m = u_m - self.estimator.estimate_m
        if abs(offset_m) <= (0.5 + self._hysteresis) * self._nudge_m:
            return 0
        n = nudges_toward(u_m, self.estimator.estimate_m, self._nudge_m)
        self.estimator.record(n)
        return n


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool):
        raise ValueError(f"`{name}` must be a finite real number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be a finite real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return v


def _positive(name: str, value: float) -> float:
    v = _finite(name, value)
    if v <= 0.0:
        raise ValueError(f"`{name}` must be > 0, got {value!r}")
    return v
