"""A perception with fusion behind it (seed chapter 6, Fig. 6.3).

:class:`FusingPerception` wraps any perception — an object with ``sensors`` and
``observe(frame) -> IPMOutput`` (:mod:`ipm_eval.perception.sources`) — and takes each of
its messages into the :class:`~ipm_eval.fusion.estimator.FusionEstimator` and, beside it
from the same start, the :class:`~ipm_eval.fusion.estimator.ModelOnlyEstimator` (the
seed's "grain fill model alone", section 6.3). It is itself such a perception: it asks
for the inner one's sensors and answers with the inner one's message, unchanged; the two
estimates are attributes. :class:`EstimatingPerception` is what the closed loop asks of
a perception to use its estimate for the controller and to score it (Eq. 6.11).

The wrapper reads the frame by attribute only (``t_s``, ``boot_xyz_cart_m``,
``stream.auger_on``), so fusion imports nothing that renders.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from ipm_eval.fusion.config import FusionConfig
from ipm_eval.fusion.estimator import (
    DEFAULT_EXIT_VELOCITY_MPS,
    FusionEstimate,
    FusionEstimator,
    ModelOnlyEstimator,
)
from ipm_eval.perception.ipm_output import IPMOutput
from scenes.constants import BUSHEL_M3
from scenes.specs import CartSpec, GrainSpec

if TYPE_CHECKING:
    from scenes.scenario import Scenario


@runtime_checkable
class EstimatingPerception(Protocol):
    """What the closed loop asks of a perception that also estimates the whole profile.

    After each ``observe(frame)`` (and each :meth:`fuse` the loop calls for a tick without
    a frame), ``estimate`` is the estimate at that tick and ``model_only_estimate`` the
    baseline's (None when there is none); ``fusion_wall_s`` is the wall time the last
    update spent in the estimators, s (the loop counts it as fusion, not perception).
    """

    @property
    def estimate(self) -> FusionEstimate | None:
        """The latest fused estimate (None before the first update)."""
        ...

    @property
    def model_only_estimate(self) -> FusionEstimate | None:
        """The latest model-only estimate (None before the first update, or never)."""
        ...

    @property
    def fusion_wall_s(self) -> float:
        """Wall time of the last update in the estimators, s."""
        ...

    def fuse(
        self,
        t_s: float,
        observation: IPMOutput,
        boot_xyz_cart_m: tuple[float, float, float],
        auger_on: bool,
    ) -> FusionEstimate:
        """Take one message into the estimators without running the perception: the
        loop's call for a tick inside an outage, where the message is ``not_ready``."""
        ...


class FusingPerception:
    """A perception followed by the fusion estimator and the model-only predictor.

    Parameters
    ----------
    inner:
        The perception whose messages are fused (``sensors``, ``observe(frame)``).
    cart, grain:
        Specifications of the cart and the grain.
    initial_flow_m3s:
        The flow estimate both estimators start from, m³/s, >= 0.
    exit_velocity_mps:
        Grain velocity at the boot in the cart frame, m/s.
    config:
        :class:`~ipm_eval.fusion.config.FusionConfig` of both (None = the defaults).

    Attributes
    ----------
    inner:
        The wrapped perception.
    sensors:
        What the inner perception asks for.
    name:
        The inner perception's ``name`` (or its type's) with ``+fusion``.
    estimate, model_only_estimate:
        The latest :class:`~ipm_eval.fusion.estimator.FusionEstimate` of each (None
        before the first frame).
    fusion_wall_s:
        Wall time of the last update in the estimators, s.
    """

    def __init__(
        self,
        inner: Any,
        cart: CartSpec,
        grain: GrainSpec,
        initial_flow_m3s: float,
        *,
        exit_velocity_mps: tuple[float, float, float] = DEFAULT_EXIT_VELOCITY_MPS,
        config: FusionConfig | None = None,
    ) -> None:
        if not callable(getattr(inner, "observe", None)) or getattr(inner, "sensors", None) is None:
            raise ValueError(
                "FusingPerception: inner must be a perception with `sensors` and "
                f"`observe(frame)`, got {type(inner).__name__}"
            )
        self.inner = inner
        self.sensors: tuple[str, ...] = tuple(inner.sensors)
        self.cart = cart
        self.grain = grain
        self.initial_flow_m3s = initial_flow_m3s
        self.exit_velocity_mps = exit_velocity_mps
        self.config = config
        inner_name = getattr(inner, "name", None)
        self.name = f"{inner_name if isinstance(inner_name, str) else type(inner).__name__}+fusion"
        self._start()

    @classmethod
    def from_scenario(cls, inner: Any, scenario: Scenario) -> FusingPerception:
        """Fusion as the closed loop runs it for ``scenario``: the initial flow estimate is
        the unload's flow × (1 + ``perception.flow_estimate_bias``) (seed section 6.3.2),
        the grain leaves the boot at the combine's exit velocity, default settings."""
        flow_m3s = scenario.unload.flow_bu_s * BUSHEL_M3
        flow0 = flow_m3s * (1.0 + scenario.perception.flow_estimate_bias)
        exit_v = np.array(scenario.combine.exit_velocity_cart_mps())
        velocity = (float(exit_v[0]), float(exit_v[1]), float(exit_v[2]))
        return cls(inner, scenario.cart, scenario.grain, flow0, exit_velocity_mps=velocity)

    def _start(self) -> None:
        kwargs: dict[str, Any] = {"exit_velocity_mps": self.exit_velocity_mps}
        flow0 = self.initial_flow_m3s
        self.fusion = FusionEstimator(self.cart, self.grain, flow0, self.config, **kwargs)
        self.model_only = ModelOnlyEstimator(self.cart, self.grain, flow0, self.config, **kwargs)
        self.estimate: FusionEstimate | None = None
        self.model_only_estimate: FusionEstimate | None = None
        self.fusion_wall_s = 0.0

    def reset(self) -> None:
        """Start again: fresh estimators from the initial flow, and the inner perception's
        ``reset()`` when it has one."""
        self._start()
        inner_reset = getattr(self.inner, "reset", None)
        if callable(inner_reset):
            inner_reset()

    def stereo_window(self, rig: Any, T_world_cart: np.ndarray, cart: CartSpec) -> Any:
        """The inner perception's ``stereo_window``; None (all pixels) when it has none."""
        window = getattr(self.inner, "stereo_window", None)
        return None if window is None else window(rig, T_world_cart, cart)

    def observe(self, frame: Any) -> IPMOutput:
        """The inner perception's message for ``frame``, after taking it into both
        estimators at ``frame.t_s`` with the boot at ``frame.boot_xyz_cart_m`` and the
        auger as ``frame.stream.auger_on`` over the interval since the last frame."""
        observation = self.inner.observe(frame)
        boot = getattr(frame, "boot_xyz_cart_m", None)
        if boot is None:
            raise ValueError(
                "FusingPerception needs frame.boot_xyz_cart_m (the auger boot in the cart "
                "frame, m); the closed loop sets it"
            )
        self.fuse(frame.t_s, observation, boot, frame.stream.auger_on)
        return observation

    def fuse(
        self,
        t_s: float,
        observation: IPMOutput,
        boot_xyz_cart_m: tuple[float, float, float],
        auger_on: bool,
    ) -> FusionEstimate:
        """Take ``observation`` into both estimators (see
        :meth:`~ipm_eval.fusion.estimator.FusionEstimator.update`); returns the fused
        estimate."""
        clock = time.perf_counter()
        self.estimate = self.fusion.update(t_s, observation, np.array(boot_xyz_cart_m), auger_on)
        self.model_only_estimate = self.model_only.update(
            t_s, observation, np.array(boot_xyz_cart_m), auger_on
        )
        self.fusion_wall_s = time.perf_counter() - clock
        return self.estimate
