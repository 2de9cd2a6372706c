"""Perception sources of the closed loop behind one interface.

A perception system gets a :class:`PerceptionFrame` every perception tick — the sensor
data it asked for plus the vehicle state the real IPM receives over Ethernet — and
answers with an :class:`~ipm_eval.perception.ipm_output.IPMOutput`. Its ``sensors`` attribute names
what the loop must produce for it (``"stereo"``, ``"lidar"``, ``"truth"``), so nothing
else is rendered: with ``ground_truth`` nothing is rendered at all.

A user's perception plugs in as ``plugin:module:factory``: ``factory(scenario)`` returns
an object with ``sensors`` and ``observe(frame) -> IPMOutput``. The example in
``ipm_eval/example_plugin.py`` is one.

A stereo perception that reads only part of the images may also have
``stereo_window(rig, T_world_cart, cart) -> (rows, columns) | None``: the slices of the
pixels it will read of both images of the frame (None = all). The loop then forms only
those (:meth:`sensors.capture.StereoCapturer.capture`), each pixel exactly as in the
whole image, so the answer is the same and the frame is cheaper.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from ipm_eval.perception.ipm_output import IPMOutput
from scenes.heightmap import Heightmap
from scenes.specs import CartSpec

if TYPE_CHECKING:
    from ipm_eval.perception.stereo_ipm import StreamState
    from scenes.scenario import Scenario
    from sensors.capture import StereoCapture
    from sensors.stereo import StereoCamera

#: What a perception may ask the loop for.
SENSOR_KINDS = ("stereo", "lidar", "truth")


@dataclass(frozen=True, eq=False)
class PerceptionFrame:
    """One perception tick's input.

    Attributes
    ----------
    t_s:
        Time, s.
    cart:
        The cart's geometry.
    T_world_cart:
        (4, 4) float64 cart pose from the vehicle state (GNSS), m.
    stream:
        The auger state (boot position, exit velocity, on/off).
    stereo:
        The formed stereo pair and its rig (None unless asked for).
    lidar_points_cart:
        (n, 3) float64 LiDAR points in the cart frame, m, no-return rows dropped (None
        unless asked for).
    truth:
        The true grain surface (cart frame) — only for ``ground_truth`` (None otherwise).
    truth_impact_xy_m:
        The true impact point, cart frame, m (with ``truth`` only).
    truth_ipm:
        The message a perfect IPM sends for ``truth`` (with ``truth`` only; None when the
        frame was made by hand).
    """

    t_s: float
    cart: CartSpec
    T_world_cart: np.ndarray
    stream: StreamState
    stereo: StereoCapture | None = None
    lidar_points_cart: np.ndarray | None = None
    truth: Heightmap | None = None
    truth_impact_xy_m: tuple[float, float] | None = None
    truth_ipm: IPMOutput | None = None


@runtime_checkable
class Perception(Protocol):
    """What the loop needs of a perception system."""

    sensors: tuple[str, ...]

    def observe(self, frame: PerceptionFrame) -> IPMOutput:
        """The IPM message of one frame."""
        ...


class GroundTruthPerception:
    """A perfect IPM: the true surface, quantised as the IPM sends it."""

    sensors: tuple[str, ...] = ("truth",)

    def observe(self, frame: PerceptionFrame) -> IPMOutput:
        if frame.truth_ipm is not None:
            return frame.truth_ipm
        if frame.truth is None:
            raise ValueError("ground-truth perception needs frame.truth")
        return IPMOutput.from_heightmap(
            frame.truth, frame.cart, "active", frame.t_s, frame.truth_impact_xy_m
        )


class StereoPerception:
    """The reference stereo-SGBM IPM (:class:`ipm_eval.perception.stereo_ipm.StereoIPM`)."""

    sensors: tuple[str, ...] = ("stereo",)

    def __init__(self, ipm: Any | None = None) -> None:
        from ipm_eval.perception.stereo_ipm import StereoIPM

        self.ipm = StereoIPM() if ipm is None else ipm

    def stereo_window(
        self, rig: StereoCamera, T_world_cart: np.ndarray, cart: CartSpec
    ) -> tuple[slice, slice] | None:
        """The pixels of both images the IPM reads (:meth:`StereoIPM.window`); None = all
        (also when the cart opening is out of view, where it reads none)."""
        window = getattr(self.ipm, "window", None)
        return None if window is None else window(rig, T_world_cart, cart)  # type: ignore[no-any-return]

    def observe(self, frame: PerceptionFrame) -> IPMOutput:
        cap = frame.stereo
        if cap is None:
            raise ValueError("stereo perception needs frame.stereo")
        return self.ipm.process(
            cap.left,
            cap.right,
            cap.rig,
            frame.T_world_cart,
            frame.cart,
            frame.t_s,
            stream=frame.stream,
        )


class LidarBenchmarkPerception:
    """The LiDAR benchmark pipeline (section 3.1.4) as an IPM: its filled heightmap on
    the IPM grid, the impact cell from the trajectory on that surface."""

    sensors: tuple[str, ...] = ("lidar",)

    def observe(self, frame: PerceptionFrame) -> IPMOutput:
        from ipm_eval.perception.lidar_benchmark import extract_heightmap
        from ipm_eval.perception.stereo_ipm import measured_impact_xy

        if frame.lidar_points_cart is None:
            raise ValueError("LiDAR perception needs frame.lidar_points_cart")
        out = extract_heightmap(frame.lidar_points_cart, np.eye(4), frame.cart)
        if not out.measured.any():
            return IPMOutput.not_ready(frame.t_s)
        grid = out.heightmap.to_ipm_grid(frame.cart.length_m, frame.cart.width_m)
        impact = None
        if frame.stream.auger_on:
            T_cart_world = np.linalg.inv(frame.T_world_cart)
            boot = T_cart_world @ np.append(frame.stream.boot_world_m, 1.0)
            impact = measured_impact_xy(
                grid, frame.cart, boot[:3], frame.stream.exit_velocity_cart_mps
            )
        return IPMOutput.from_heightmap(grid, frame.cart, "active", frame.t_s, impact)


class PerceptionError(ValueError):
    """A perception source that cannot be made; the message is one line."""


def make_perception(source: str, scenario: Scenario) -> Perception:
    """The perception called ``source`` (``ground_truth``, ``lidar_benchmark``,
    ``stereo``, ``stereo+fusion`` — the loop adds fusion — or ``plugin:module:factory``)."""
    if source == "ground_truth":
        return GroundTruthPerception()
    if source in ("stereo", "stereo+fusion"):
        return StereoPerception()
    if source == "lidar_benchmark":
        return LidarBenchmarkPerception()
    parts = source.split(":")
    if len(parts) != 3 or parts[0] != "plugin" or not all(parts[1:]):
        raise PerceptionError(
            f"perception {source!r}: expected ground_truth, lidar_benchmark, stereo, "
            "stereo+fusion or plugin:module:factory"
        )
    _, module_name, factory_name = parts
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise PerceptionError(
            f"perception {source!r}: cannot import module {module_name!r} ({exc})"
        ) from exc
    factory = getattr(module, factory_name, None)
    if not callable(factory):
        raise PerceptionError(
            f"perception {source!r}: module {module_name!r} has no callable {factory_name!r}"
        )
    try:
        perception = factory(scenario)
    except Exception as exc:  # a user's factory: report what it raised, as one line
        raise PerceptionError(
            f"perception {source!r}: {factory_name}(scenario) raised {type(exc).__name__}: {exc}"
        ) from exc
    sensors = getattr(perception, "sensors", None)
    if not callable(getattr(perception, "observe", None)) or sensors is None:
        raise PerceptionError(
            f"perception {source!r}: {factory_name}() must return an object with `sensors` "
            f"and `observe(frame)`, got {type(perception).__name__}"
        )
    unknown = sorted(set(sensors) - set(SENSOR_KINDS))
    if unknown:
        raise PerceptionError(
            f"perception {source!r}: unknown sensors {unknown}; allowed: {', '.join(SENSOR_KINDS)}"
        )
    return perception  # type: ignore[no-any-return]
