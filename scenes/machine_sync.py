"""Machine Sync relative-position plant (seed section 3.2, Eq. 3.13/3.14, section 3.2.3).

Machine Sync, the tractor and the combine are modelled together as one plant whose input
is the *commanded* relative position and whose output is the *actual* relative position
of the tractor (and so the cart) with respect to the combine along the travel direction,
in metres, positive = tractor further forward. Each plant variant has two second-order
transfer functions: ``"small"`` for commanded changes of at most
:data:`~scenes.constants.SMALL_NUDGE_LIMIT_M` and ``"large"`` for bigger ones.

How commands drive the plant
----------------------------
* The commanded position lives on the nudge grid: ``home_m + k * NUDGE_M`` for an integer
  ``k`` (``NUDGE_M`` = 6 in), ``home_m`` being the position set by :meth:`MachineSync.reset`.
  This is the counter of seed Eq. 5.5; :func:`commanded_location_estimate` is that equation.
* Every commanded change is a step added to the input of one of the two transfer
  functions; each keeps its own state and the output is ``home_m`` plus the sum of both
  outputs (superposition of step responses).
* Burst grouping (chosen; the seed says only that the dynamics depend on the nudge size):
  a burst opens at the first change after the previous burst has closed, and every change
  made no later than ``grouping_window_s`` (default 1.0 s) after the burst opened joins
  it. Each change acts from the moment it is made (no added latency), but all changes of
  a burst are routed to the plant that the burst's running total selects:
  ``|total| <= SMALL_NUDGE_LIMIT_M`` -> small plant, else large. When a new change moves
  the total across the limit, the burst's earlier changes are moved to the other plant's
  input at that instant (the states are continuous, so the output stays continuous).
  A burst that arrives in one call (``nudge(7)``, or ``command`` to a target seven nudges
  away) is therefore exactly one step of its whole size into the plant that size selects.
* ``disturbance_m`` in :meth:`MachineSync.step` is an input disturbance: it is added,
  held constant over the step, to the input of the *active* plant, the plant that the
  most recent burst was routed to (the small plant after a reset, the nominal plant of
  the seed's controller design, section 4.2). Both plants have unit DC gain, so a
  constant disturbance d shifts the settled position by d.

Discretisation is exact for piecewise-constant inputs (zero-order hold through the matrix
exponential of the augmented state-space matrix), so any time step is stable and steps of
different lengths land on the same trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from numbers import Integral, Real
from types import MappingProxyType
from typing import Literal

import numpy as np
import numpy.typing as npt
import scipy.linalg

from scenes.constants import NUDGE_M, SMALL_NUDGE_LIMIT_M

#: Default window, s, within which changes after the first of a burst are grouped with it
#: (chosen: a handful of 5 Hz controller ticks; no source gives one).
NUDGE_GROUPING_WINDOW_S = 1.0

#: Slack, s, when comparing a change's time with the end of the grouping window, so loop
#: times accumulated in floating point (5 × 0.2 = 1.0000000000000002) still join (chosen).
_TIME_EPS_S = 1e-9

TfCoefficients = tuple[tuple[float, float], tuple[float, float, float]]
"""``((b1, b0), (1.0, a1, a0))`` for G(s) = (b1 s + b0) / (s² + a1 s + a0)."""

#: Transfer functions of every plant variant as ``{plant: {"small"|"large": (num, den)}}``.
#:
#: ``ivt3``: IVT tractor, Machine Sync sensitivity 3 (the default), seed Eq. 3.14 (small)
#: and Eq. 3.13 (large). Step metrics: small 22.1 % overshoot, 2 % settling 16.35 s; large
#: 0.025 % overshoot (its poles are complex, ζ = 0.935), 5 % settling 5.97 s.
#:
#: The PST tractor (section 3.2.3) is described only in words and numbers, not equations.
#: Each PST plant keeps the IVT plant's shape for its nudge class, written as
#: G(s) = ωn² (1 + κ s / ωn) / (s² + 2 ζ ωn s + ωn²) with the IVT zero ratio κ (chosen:
#: small κ = 1.893, large κ = 0.0644); ζ was fitted to an overshoot and ωn to a settling
#: time (settling scales exactly as 1/ωn), and the result rounded to 4 significant digits:
#:
#: ``pst1`` (sensitivity 1)
#:   small: overshoot 50 % (reported: "the PST system has a 50% overshoot"); 2 % settling
#:   50 s (chosen: the seed says "much longer settling time than IVT"; 50 s is ~3 × the IVT
#:   16.35 s). ζ = 0.600, ωn = 0.146 rad/s.
#:   large: 5 % settling 11 s (reported: "about 11 seconds"); shape of IVT G_L kept (chosen:
#:   ζ = 0.935, overshoot 0.025 %), i.e. G_L slowed by 11 / 5.97. ωn = 0.382 rad/s.
#: ``pst2`` (sensitivity 2)
#:   small: 2 % settling 16.35 s, equal to IVT G_S (reported "similar settling time";
#:   equality chosen); overshoot 35 % (reported only as greater than IVT's; 35 % chosen,
#:   between IVT's 22 % and PST sensitivity 1's 50 %). ζ = 0.723, ωn = 0.295 rad/s.
#:   large: 5 % settling 5.97 s, equal to IVT G_L (reported "similar"; equality chosen);
#:   overshoot 10 % (reported only as greater than IVT's ~0 %; 10 % chosen). ζ = 0.591,
#:   ωn = 0.868 rad/s.
PLANT_COEFFICIENTS: MappingProxyType[str, MappingProxyType[str, TfCoefficients]] = MappingProxyType(
    {
        "ivt3": MappingProxyType(
            {
                "small": ((0.6049, 0.1021), (1.0, 0.5458, 0.1021)),
                "large": ((0.0453, 0.4942), (1.0, 1.315, 0.4942)),
            }
        ),
        "pst1": MappingProxyType(
            {
                "small": ((0.2764, 0.02131), (1.0, 0.1753, 0.02131)),
                "large": ((0.0246, 0.1457), (1.0, 0.714, 0.1457)),
            }
        ),
        "pst2": MappingProxyType(
            {
                "small": ((0.559, 0.08719), (1.0, 0.427, 0.08719)),
                "large": ((0.05591, 0.7527), (1.0, 1.026, 0.7527)),
            }
        ),
    }
)

PLANT_NAMES: tuple[str, ...] = tuple(PLANT_COEFFICIENTS)
"""Allowed plant names, the default first."""

Which = Literal["small", "large"]
_WHICH: tuple[Which, Which] = ("small", "large")
_SMALL, _LARGE = 0, 1

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class MachineSyncParams:
    """Parameters of one plant variant: the two transfer functions and the size limit.

    ``small`` and ``large`` are ``(num, den)`` as in :data:`PLANT_COEFFICIENTS`.
    """

    name: str
    small: TfCoefficients
    large: TfCoefficients
    small_limit_m: float = SMALL_NUDGE_LIMIT_M

    @classmethod
    def from_name(cls, plant: str) -> MachineSyncParams:
        """Parameters of a named variant; ``ValueError`` for an unknown name."""
        if plant not in PLANT_COEFFICIENTS:
            raise ValueError(f"`plant` must be one of {list(PLANT_NAMES)}, got {plant!r}")
        tfs = PLANT_COEFFICIENTS[plant]
        return cls(name=plant, small=tfs["small"], large=tfs["large"])

    def coefficients(self, which: Which) -> TfCoefficients:
        """``(num, den)`` of the ``"small"`` or ``"large"`` transfer function."""
        if which == "small":
            return self.small
        if which == "large":
            return self.large
        raise ValueError(f"`which` must be one of {list(_WHICH)}, got {which!r}")


def realise(
    num: tuple[float, float], den: tuple[float, float, float]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Controllable-canonical state-space realisation of (b1 s + b0) / (s² + a1 s + a0).

    Returns
    -------
    A : (2, 2) float64, 1/s.
    B : (2,) float64, input matrix (input in m).
    C : (2,) float64, output matrix; D = 0 (the transfer function is strictly proper).
    """
    b1, b0 = (float(v) for v in num)
    lead, a1, a0 = (float(v) for v in den)
    if lead != 1.0:
        raise ValueError(f"`den` must be monic (leading coefficient 1.0), got {den!r}")
    a = np.array([[0.0, 1.0], [-a0, -a1]])
    b = np.array([0.0, 1.0])
    c = np.array([b0, b1])
    return a, b, c


@lru_cache(maxsize=128)
def discretise(
    num: tuple[float, float], den: tuple[float, float, float], dt_s: float
) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of one transfer function over ``dt_s``.

    ``x[k+1] = Ad @ x[k] + Bd * u[k]`` for an input held at ``u[k]`` over the step, from
    ``expm([[A, B], [0, 0]] * dt_s)``. Results are cached per ``(num, den, dt_s)``.

    Returns
    -------
    Ad : (2, 2) float64, read-only.
    Bd : (2,) float64, read-only.
    """
    dt = _finite("dt_s", dt_s)
    if dt < 0.0:
        raise ValueError(f"`dt_s` must be >= 0 s, got {dt_s!r}")
    a, b, _ = realise(num, den)
    aug = np.zeros((3, 3))
    aug[:2, :2] = a * dt
    aug[:2, 2] = b * dt
    e = scipy.linalg.expm(aug)
    ad, bd = e[:2, :2].copy(), e[:2, 2].copy()
    ad.setflags(write=False)
    bd.setflags(write=False)
    return ad, bd


def machine_sync_update(
    x: FloatArray, u: FloatArray, dt_s: float, params: MachineSyncParams
) -> FloatArray:
    """State after ``dt_s`` with inputs held constant (exact, any ``dt_s`` >= 0).

    Parameters
    ----------
    x : (2, 2) float64
        Row 0 the small plant's state, row 1 the large plant's (controllable canonical
        coordinates of :func:`realise`, m and m/s-like).
    u : (2,) float64
        Inputs of the small and large plant, m (their routed commanded changes since the
        home point, plus any input disturbance).
    dt_s : float
        Step, s.
    params : MachineSyncParams

    Returns
    -------
    (2, 2) float64, the new state (a new array).
    """
    x_next = np.empty((2, 2))
    for i, which in enumerate(_WHICH):
        num, den = params.coefficients(which)
        ad, bd = discretise(num, den, float(dt_s))
        x_next[i] = ad @ x[i] + bd * u[i]
    return x_next


def machine_sync_output(x: FloatArray, params: MachineSyncParams) -> FloatArray:
    """Outputs of the small and large plant, ``(2,) float64`` m relative to the home point."""
    y = np.empty(2)
    for i, which in enumerate(_WHICH):
        _, _, c = realise(*params.coefficients(which))
        y[i] = c @ x[i]
    return y


def step_response(plant: str, which: Which, t_s: npt.ArrayLike) -> FloatArray:
    """Unit step response of one transfer function, evaluated exactly at ``t_s``.

    Uses the closed form of the 2 × 2 matrix exponential (Putzer / Cayley-Hamilton):
    ``y(t) = C A⁻¹ (e^{At} − I) B``; independent of the time grid.

    Parameters
    ----------
    plant : one of :data:`PLANT_NAMES`.
    which : ``"small"`` or ``"large"``.
    t_s : array_like of float, any shape, s, finite and >= 0 (time since the step).

    Returns
    -------
    float64 array of the shape of ``t_s``: output per metre of step, m/m.
    """
    num, den = MachineSyncParams.from_name(plant).coefficients(which)
    t = np.asarray(t_s, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        raise ValueError("`t_s` must be finite, got NaN or inf")
    if np.any(t < 0.0):
        raise ValueError(f"`t_s` must be >= 0 s, got a minimum of {float(t.min())!r}")
    a, b, c = realise(num, den)
    mu = 0.5 * np.trace(a)
    q = np.sqrt(complex(mu * mu - np.linalg.det(a)))
    # e^{At} = e^{mu t} (cosh(q t) I + sinh(q t)/q (A - mu I)), q = 0 -> sinh(q t)/q = t
    tt = t.astype(np.complex128)
    sinhc = tt if q == 0 else np.sinh(q * tt) / q
    # C A⁻¹ (e^{At} - I) B = C e^{At} A⁻¹ B - C A⁻¹ B  (A and e^{At} commute)
    a_inv_b = np.linalg.solve(a, b)
    c_a_inv_b = c @ a_inv_b
    c_m_a_inv_b = c @ (a - mu * np.eye(2)) @ a_inv_b
    y = np.exp(mu * tt) * (np.cosh(q * tt) * c_a_inv_b + sinhc * c_m_a_inv_b) - c_a_inv_b
    return np.ascontiguousarray(y.real)


def commanded_location_estimate(
    home_m: float, n_forward: int, n_backward: int, nudge_m: float = NUDGE_M
) -> float:
    """Seed Eq. 5.5: ``x_HP + d_nudge (N₊ − N₋)``, m."""
    return _finite("home_m", home_m) + _finite("nudge_m", nudge_m) * (
        _integer("n_forward", n_forward) - _integer("n_backward", n_backward)
    )


class MachineSync:
    """The Machine Sync plant of seed section 3.2 as a stateful simulator.

    Parameters
    ----------
    plant : ``"ivt3"`` (default: IVT tractor, sensitivity 3), ``"pst1"`` or ``"pst2"``
        (PST tractor at sensitivity 1 or 2, fitted; see :data:`PLANT_COEFFICIENTS`).
    grouping_window_s : float
        Burst grouping window, s, >= 0 (see the module docstring).
    position_m : float
        Initial relative position and home point, m.

    The state update is the pure function :func:`machine_sync_update`; this class holds
    the state, the nudge counters and the burst bookkeeping.
    """

    def __init__(
        self,
        plant: str = "ivt3",
        *,
        grouping_window_s: float = NUDGE_GROUPING_WINDOW_S,
        position_m: float = 0.0,
    ) -> None:
        self._params = MachineSyncParams.from_name(plant)
        window = _finite("grouping_window_s", grouping_window_s)
        if window < 0.0:
            raise ValueError(f"`grouping_window_s` must be >= 0 s, got {grouping_window_s!r}")
        self._window_s = window
        self.reset(position_m)

    def reset(self, position_m: float, *, time_s: float = 0.0) -> None:
        """Put the plant at rest at ``position_m`` (m), which becomes the home point and the
        commanded position; the clock restarts at ``time_s`` (s)."""
        self._home_m = _finite("position_m", position_m)
        self._time_s = _finite("time_s", time_s)
        self._x = np.zeros((2, 2))
        self._routed_nudges = [0, 0]  # nudges (of NUDGE_M) on the small and large input
        self._active = _SMALL
        self._burst_start_s: float | None = None
        self._burst_nudges = 0
        self._burst_plant = _SMALL

    # -- commands ---------------------------------------------------------------------

    def command(self, target_m: float) -> None:
        """Command the relative position ``target_m`` (m), snapped to the nearest point
        ``home_m + k * NUDGE_M`` (ties away from the home point)."""
        target = _finite("target_m", target_m)
        offset = (target - self._home_m) / NUDGE_M
        k = int(math.copysign(math.floor(abs(offset) + 0.5), offset))
        self._change(k - sum(self._routed_nudges))

    def nudge(self, n: int) -> None:
        """Send ``n`` nudges of ``NUDGE_M`` at once (positive = tractor forward)."""
        self._change(_integer("n", n))

    def _change(self, n_nudges: int) -> None:
        if n_nudges == 0:
            return
        if (
            self._burst_start_s is None
            or self._time_s - self._burst_start_s > self._window_s + _TIME_EPS_S
        ):
            self._burst_start_s = self._time_s
            self._burst_nudges = 0
        total = self._burst_nudges + n_nudges
        plant = _LARGE if abs(total) * NUDGE_M > self._params.small_limit_m else _SMALL
        self._routed_nudges[self._burst_plant] -= self._burst_nudges
        self._routed_nudges[plant] += total
        self._burst_nudges, self._burst_plant = total, plant
        self._active = plant

    # -- time -------------------------------------------------------------------------

    def step(self, dt_s: float, disturbance_m: float = 0.0) -> float:
        """Advance ``dt_s`` (s, finite, >= 0) and return the actual relative position, m.

        ``disturbance_m`` (m) is added to the active plant's input over this step.
        """
        dt = _finite("dt_s", dt_s)
        if dt < 0.0:
            raise ValueError(f"`dt_s` must be >= 0 s, got {dt_s!r}")
        d = _finite("disturbance_m", disturbance_m)
        u = np.array(self._routed_nudges, dtype=np.float64) * NUDGE_M
        u[self._active] += d
        self._x = machine_sync_update(self._x, u, dt, self._params)
        self._time_s += dt
        return self.position_m

    # -- read-outs --------------------------------------------------------------------

    @property
    def position_m(self) -> float:
        """Actual relative position, m."""
        return self._home_m + float(machine_sync_output(self._x, self._params).sum())

    @property
    def commanded_m(self) -> float:
        """Commanded relative position, m: ``home_m + k * NUDGE_M`` (seed Eq. 5.5)."""
        return self._home_m + sum(self._routed_nudges) * NUDGE_M

    @property
    def commanded_nudges(self) -> int:
        """Commanded position in nudges from the home point (the integer ``k``)."""
        return sum(self._routed_nudges)

    @property
    def home_m(self) -> float:
        """Home point set by :meth:`reset`, m."""
        return self._home_m

    @property
    def time_s(self) -> float:
        """Simulation time, s."""
        return self._time_s

    @property
    def active_plant(self) -> Which:
        """The transfer function the most recent burst was routed to."""
        return _WHICH[self._active]

    @property
    def params(self) -> MachineSyncParams:
        """The plant variant's parameters."""
        return self._params

    @property
    def state(self) -> FloatArray:
        """A copy of the state, (2, 2) float64 (rows: small plant, large plant)."""
        return self._x.copy()


def _finite(name: str, value: object) -> float:
    """``value`` as a finite float, else ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)):
        raise ValueError(f"`{name}` must be a finite real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return v


def _integer(name: str, value: object) -> int:
    """``value`` as an int (bool and non-integral numbers refused), naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (Integral, np.integer)):
        raise ValueError(f"`{name}` must be an integer, got {value!r}")
    return int(value)
