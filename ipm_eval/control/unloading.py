"""The unloading controller of the closed loop: what it is told every perception tick and
what it answers (seed chapters 4-5).

An :class:`UnloadingController` is updated once per perception tick with the time, the
heights it knows (the perception's message, or the fusion estimate), whether perception
is ok, the boot's cart-frame x as GNSS measures it (Eq. 5.1-5.4) and the impact cell; it
answers with an :class:`UnloadingCommand`: the fill command (auger on or off, why, the
row and the desired boot x) and the Machine Sync nudges to send now. The closed loop
(:class:`ipm_eval.loop.closed_loop.ClosedLoop`) applies both to the plant: the auger runs
as commanded until the next tick, the nudges go to Machine Sync at once.

:class:`ScenarioUnloadingController` is the controller the scenario describes: the fill
strategy (:class:`~ipm_eval.control.fill_strategy.FillController`) picks the row and
switches the auger, and the movement controls (:mod:`ipm_eval.control.movement`, open
loop or H∞) turn the desired boot x into nudges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ipm_eval.control.fill_strategy import FillCommand, FillController, FillStrategyConfig
from ipm_eval.control.movement import (
    BootGeometry,
    ClosedLoopMovement,
    MovementController,
    OpenLoopMovement,
)

if TYPE_CHECKING:
    from scenes.scenario import Scenario


@dataclass(frozen=True)
class UnloadingCommand:
    """What an unloading controller answers at one tick.

    Attributes
    ----------
    fill:
        The fill command: ``auger_on``, ``reason``, ``row`` and ``desired_x_cart_m``
        (:class:`~ipm_eval.control.fill_strategy.FillCommand`).
    nudges:
        Machine Sync nudges to send now, + = tractor forward (0: none).
    commanded_x_cart_m:
        The boot x, cart frame, m, at the position the movement controls believe they
        have commanded (Eq. 5.5); NaN when the controller does not estimate it.
    """

    fill: FillCommand
    nudges: int = 0
    commanded_x_cart_m: float = math.nan

    @property
    def auger_on(self) -> bool:
        """Whether the auger runs until the next tick."""
        return self.fill.auger_on


@runtime_checkable
class UnloadingController(Protocol):
    """What the closed loop needs of an unloading controller."""

    def reset(self) -> None:
        """Forget everything: the loop calls it at the start of every run."""
        ...

    def update(
        self,
        t_s: float,
        heights_m: np.ndarray | None,
        perception_ok: bool,
        boot_x_measured_m: float,
        impact_cell: tuple[int, int] | None,
        heights_from_fusion: bool,
    ) -> UnloadingCommand:
        """One perception tick.

        Parameters
        ----------
        t_s:
            Time, s (non-decreasing, one call per tick).
        heights_m:
            (32, 18) float, m relative to the near rim, NaN = unseen (IPMOutput
            convention): the fusion estimate once it is initialised, else the message's
            heights when perception is ok; None when the loop knows none.
        perception_ok:
            The message is ``active``, or the heights come from fusion.
        boot_x_measured_m:
            The boot's cart-frame x as GNSS measures it, m.
        impact_cell:
            (i, j) impact cell of this tick's message, or None.
        heights_from_fusion:
            The heights are a fusion estimate, valid through a perception loss.
        """
        ...


def strategy_config(scenario: Scenario) -> FillStrategyConfig:
    """The fill strategy's settings from the scenario's ``controller`` section."""
    c = scenario.controller
    return FillStrategyConfig(
        strategy=c.strategy,
        target_m=c.target_m,
        first_pass_target_m=c.target_m - c.first_pass_drop_m,
        metric=c.metric,
        edge_margin_m=c.edge_margin_m,
        perception_timeout_s=c.perception_timeout_s,
        travel_tolerance_rows=c.travel_tolerance_rows or None,
        full_hysteresis_m=c.full_hysteresis_m,
        angle_of_repose_deg=scenario.grain.angle_of_repose_deg,
        n_rows=c.rows if c.rows else None,
        row_length_m=None if c.rows else c.row_length_m,
    )


def boot_geometry(scenario: Scenario) -> BootGeometry:
    """Where the boot is in the cart for a Machine Sync position: home (position 0) at
    ``controller.start_x_m``, or at the unload path's first waypoint when that is not
    finite."""
    start_x = scenario.controller.start_x_m
    if not math.isfinite(start_x):
        start_x = scenario.unload.waypoints[0][1]
    return BootGeometry(x_boot_home_cart_m=start_x, p_home_m=0.0)


class ScenarioUnloadingController:
    """The scenario's unloading controller: the fill strategy of ``scenario.controller``
    and its movement controls (``open_loop`` nudge handler, or ``closed_loop`` H∞ at the
    perception rate), from the boot's home given by :func:`boot_geometry`.

    Attributes
    ----------
    fill:
        The fill strategy (:class:`~ipm_eval.control.fill_strategy.FillController`).
    movement:
        The movement controller.
    geometry:
        The boot geometry the movement controls work in.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.geometry = boot_geometry(scenario)
        self.reset()

    def reset(self) -> None:
        """A fresh fill strategy and movement controller: no history, no nudges counted."""
        s = self.scenario
        self.fill = FillController(strategy_config(s), s.cart)
        self.movement: MovementController = (
            ClosedLoopMovement(self.geometry, rate_hz=s.perception.rate_hz)
            if s.controller.movement == "closed_loop"
            else OpenLoopMovement(self.geometry)
        )

    def update(
        self,
        t_s: float,
        heights_m: np.ndarray | None,
        perception_ok: bool,
        boot_x_measured_m: float,
        impact_cell: tuple[int, int] | None,
        heights_from_fusion: bool,
    ) -> UnloadingCommand:
        """The fill strategy's command, then the nudges toward its desired boot x from the
        measured one (see :class:`UnloadingController`)."""
        command = self.fill.update(
            t_s,
            heights_m,
            perception_ok,
            boot_x_measured_m,
            impact_cell,
            heights_from_fusion=heights_from_fusion,
        )
        nudges = self.movement.step(t_s, command.desired_x_cart_m, boot_x_measured_m)
        commanded_x = self.geometry.boot_x_cart_m(self.movement.commanded_m)
        return UnloadingCommand(command, nudges, commanded_x)
