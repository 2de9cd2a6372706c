"""Perception sources of the closed loop behind one interface.

A perception system gets a :class:`PerceptionFrame` every perception tick — the sensor
data it asked for plus the vehicle state the real IPM receives over Ethernet — and
answers with an :class:`~ipm_eval.perception.ipm_output.IPMOutput`. Its ``sensors`` attribute names
what the loop must produce for it (``"stereo"``, ``"lidar"``, ``"truth"``,
``"true_cart_pose"``), so nothing else is rendered: with ``ground_truth`` nothing is
rendered at all.

What a real IPM receives, a frame holds: the formed images (or the cart-mounted LiDAR's
points), the time, the auger state, the rig *as calibrated* (the mount's pose with the
auger at rest and the scenario's seeded ``calibration_error``, docs/calibration.md; never
the true camera pose) and the GNSS hint of the cart's pose (``hint_T_world_cart``, seed
Eq. 5.1–5.4: it knows nothing of the cart's swing on its hitch, pitch or roll). The
truth is privileged: the true surface only for ``"truth"`` (the ``ground_truth`` source)
and the true cart pose (``privileged_T_world_cart``) only for ``"true_cart_pose"`` (the
``*_given_pose`` sources, which measure the heightmap alone with the cart's pose handed
over).

:func:`make_perception` makes a source from its name. ``stereo+fusion`` is the reference
stereo IPM (which finds the cart itself) wrapped in
:class:`ipm_eval.fusion.fusing.FusingPerception`, which runs the
fusion estimator (and the model-only predictor) behind it; the loop uses its estimate
because the object offers one (:class:`~ipm_eval.fusion.fusing.EstimatingPerception`),
not because of its name.

A user's perception plugs in as ``plugin:module:factory``: ``factory(scenario)`` returns
an object with ``sensors`` and ``observe(frame) -> IPMOutput``. The example in
``ipm_eval/example_plugin.py`` is one. The factory is called once per
:func:`make_perception` call, and ``grainsim loop`` calls that once per run: the same
object perceives every tick. It may also have:

* ``reset()``: called by the loop (:meth:`ipm_eval.loop.closed_loop.ClosedLoop.reset`) at
  the start of every run, so a perception that keeps state between frames starts again;
* ``name``: what a :class:`~ipm_eval.loop.closed_loop.ClosedLoop` not told otherwise calls
  the perception in its result and figures (``grainsim loop`` and ``run_loop`` use the
  source string);
* ``stereo_window(rig, T_world_cart, cart) -> (rows, columns) | None`` (a stereo
  perception handed the true cart pose, ``"true_cart_pose"``, that reads only part of the
  images): the slices of the pixels it will read of both images of the frame (None =
  all), given the rig as calibrated and the true pose. The loop then forms only those
  (:meth:`sensors.capture.StereoCapturer.capture`), each pixel exactly as in the whole
  image, so the answer is the same and the frame is cheaper.

:func:`check_perception` is the one test of that contract, for made and given objects.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable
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
SENSOR_KINDS = ("stereo", "lidar", "truth", "true_cart_pose")


@dataclass(frozen=True, eq=False)
class PerceptionFrame:
    """One perception tick's input.

    Attributes
    ----------
    t_s:
        Time, s.
    cart:
        The cart's geometry (its spec, as the operator enters it).
    stream:
        The auger state (boot position, exit velocity, on/off).
    stereo:
        The formed stereo pair and its rig as calibrated (None unless asked for): the
        images are formed by the true rig, ``stereo.rig`` is the mount's pose with the
        auger at rest times the scenario's calibration error
        (:func:`sensors.calibration.calibrated_rig_for`).
    lidar_points_cart:
        (n, 3) float64 LiDAR points in the cart frame as the cart-mounted pipeline's
        calibration has it (its calibration error applied), m, no-return rows dropped (None
        unless asked for).
    truth:
        The true grain surface (cart frame) — only for ``ground_truth`` (None otherwise).
    truth_impact_xy_m:
        The true impact point, cart frame, m (with ``truth`` only).
    truth_ipm:
        The message a perfect IPM sends for ``truth`` (with ``truth`` only; None when the
        frame was made by hand).
    boot_xyz_cart_m:
        The auger boot in the cart frame, m, as the loop's plant has it (what fusion steps
        its model with); None when the frame was made by hand.
    hint_T_world_cart:
        (4, 4) float64 the cart pose the GNSS pair gives (Eq. 5.1-5.4,
        :func:`ipm_eval.loop.sensing.gnss_cart_hint`): what a real IPM receives; it knows
        nothing of the cart's swing on its hitch, pitch, roll or heave. None when the frame
        was made by hand.
    privileged_T_world_cart:
        (4, 4) float64 the cart's true pose, m — privileged: no real IPM is told it. Only
        for a perception whose ``sensors`` name ``"true_cart_pose"`` (None otherwise).
    """

    t_s: float
    cart: CartSpec
    stream: StreamState
    stereo: StereoCapture | None = None
    lidar_points_cart: np.ndarray | None = None
    truth: Heightmap | None = None
    truth_impact_xy_m: tuple[float, float] | None = None
    truth_ipm: IPMOutput | None = None
    boot_xyz_cart_m: tuple[float, float, float] | None = None
    hint_T_world_cart: np.ndarray | None = None
    privileged_T_world_cart: np.ndarray | None = None


@runtime_checkable
class Perception(Protocol):
    """What the loop needs of a perception system."""

    sensors: tuple[str, ...]

    def observe(self, frame: PerceptionFrame) -> IPMOutput:
        """The IPM message of one frame."""
        ...


class GroundTruthPerception:
    """A perfect IPM: the true surface, quantised as the IPM sends it."""

    name = "ground_truth"
    sensors: tuple[str, ...] = ("truth",)

    def observe(self, frame: PerceptionFrame) -> IPMOutput:
        if frame.truth_ipm is not None:
            return frame.truth_ipm
        if frame.truth is None:
            raise ValueError("ground-truth perception needs frame.truth")
        return IPMOutput.from_heightmap(
            frame.truth, frame.cart, "active", frame.t_s, frame.truth_impact_xy_m
        )


class GivenPoseStereoPerception:
    """The reference stereo-SGBM IPM (:class:`ipm_eval.perception.stereo_ipm.StereoIPM`)
    handed the cart's true pose — privileged (``"true_cart_pose"``): its errors are the
    heightmap's alone, with no error of finding the cart."""

    name = "stereo_given_pose"
    sensors: tuple[str, ...] = ("stereo", "true_cart_pose")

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
        if frame.privileged_T_world_cart is None:
            raise ValueError(
                "stereo_given_pose perception needs frame.privileged_T_world_cart (it asks "
                "for 'true_cart_pose')"
            )
        return self.ipm.process(
            cap.left,
            cap.right,
            cap.rig,
            frame.privileged_T_world_cart,
            frame.cart,
            frame.t_s,
            stream=frame.stream,
        )


class StereoPerception:
    """The reference stereo IPM as in the field: it finds the cart itself from the GNSS
    hint (:class:`ipm_eval.perception.tracking_ipm.TrackingStereoIPM`), never handed the
    true pose; ``not_ready`` (reason ``cart_lost``) when its tracker has no pose."""

    name = "stereo"
    sensors: tuple[str, ...] = ("stereo",)

    def __init__(self) -> None:
        from ipm_eval.perception.tracking_ipm import TrackingStereoIPM

        self.ipm = TrackingStereoIPM()
        #: The last frame's result (its tracker state and believed pose), for diagnostics.
        self.last: Any = None

    def reset(self) -> None:
        """Forget the track (a new run)."""
        self.ipm.reset()
        self.last = None

    @property
    def last_reason(self) -> str | None:
        """The last frame's reason (``ok``, ``cart_lost``, ``out_of_view``, ...); None before
        the first."""
        return None if self.last is None else str(self.last.result.reason)

    @property
    def last_T_cam_cart(self) -> np.ndarray | None:
        """(4, 4) float64 the cart pose in the left camera's frame behind the last answer,
        m; None without a track."""
        if self.last is None or self.last.T_world_cart is None or self.last.track is None:
            return None
        return self.last.track.T_cam_cart  # type: ignore[no-any-return]

    def observe(self, frame: PerceptionFrame) -> IPMOutput:
        cap = frame.stereo
        if cap is None:
            raise ValueError("stereo perception needs frame.stereo")
        if frame.hint_T_world_cart is None:
            raise ValueError("stereo perception needs frame.hint_T_world_cart")
        self.last = self.ipm.analyse(
            cap.left,
            cap.right,
            cap.rig,
            frame.hint_T_world_cart,
            frame.cart,
            frame.t_s,
            stream=frame.stream,
        )
        return self.last.result.output  # type: ignore[no-any-return]


class LidarBenchmarkPerception:
    """The LiDAR benchmark pipeline (section 3.1.4) as an IPM: its filled heightmap on
    the IPM grid, the impact cell from the trajectory on that surface. It rides the cart,
    calibrated against it, so its points are in the cart frame; the boot's place in that
    frame comes from the GNSS hint, as for the stereo IPM."""

    name = "lidar_benchmark"
    sensors: tuple[str, ...] = ("lidar",)

    def observe(self, frame: PerceptionFrame) -> IPMOutput:
        from ipm_eval.perception.lidar_benchmark import extract_heightmap
        from ipm_eval.perception.stereo_ipm import measured_impact_xy

        if frame.lidar_points_cart is None:
            raise ValueError("LiDAR perception needs frame.lidar_points_cart")
        if frame.stream.auger_on and frame.hint_T_world_cart is None:
            raise ValueError("LiDAR perception needs frame.hint_T_world_cart while the auger pours")
        out = extract_heightmap(frame.lidar_points_cart, np.eye(4), frame.cart)
        if not out.measured.any():
            return IPMOutput.not_ready(frame.t_s)
        grid = out.heightmap.to_ipm_grid(frame.cart.length_m, frame.cart.width_m)
        impact = None
        if frame.stream.auger_on:
            assert frame.hint_T_world_cart is not None  # checked above
            T_cart_world = np.linalg.inv(frame.hint_T_world_cart)
            boot = T_cart_world @ np.append(frame.stream.boot_world_m, 1.0)
            impact = measured_impact_xy(
                grid, frame.cart, boot[:3], frame.stream.exit_velocity_cart_mps
            )
        return IPMOutput.from_heightmap(grid, frame.cart, "active", frame.t_s, impact)


class PerceptionError(ValueError):
    """A perception source that cannot be made; the message is one line."""


def make_perception(source: str, scenario: Scenario) -> Perception:
    """The perception called ``source``: ``ground_truth``, ``lidar_benchmark``, ``stereo``
    (:class:`StereoPerception`, which finds the cart itself), ``stereo_given_pose``
    (:class:`GivenPoseStereoPerception`, privileged), ``stereo+fusion`` or
    ``stereo_given_pose+fusion`` (that stereo IPM in a
    :class:`~ipm_eval.fusion.fusing.FusingPerception` for ``scenario``) or
    ``plugin:module:factory`` (``factory(scenario)``, called once here). Raises
    :class:`PerceptionError` with a one-line message for anything else."""
    if source == "ground_truth":
        return GroundTruthPerception()
    stereo: dict[str, Callable[[], Perception]] = {
        "stereo": StereoPerception,
        "stereo_given_pose": GivenPoseStereoPerception,
    }
    base, _, fused = source.partition("+")
    if base in stereo and fused in ("", "fusion"):
        if not fused:
            return stereo[base]()
        from ipm_eval.fusion.fusing import FusingPerception

        return FusingPerception.from_scenario(stereo[base](), scenario)
    if source == "lidar_benchmark":
        return LidarBenchmarkPerception()
    module_name, factory_name = parse_plugin(source)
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
    return check_perception(perception, source, made_by=factory_name)


def parse_plugin(source: str) -> tuple[str, str]:
    """(module, factory) of ``plugin:module:factory``; :class:`PerceptionError` for any
    other source that is not a built-in one."""
    parts = source.split(":")
    if len(parts) != 3 or parts[0] != "plugin" or not all(parts[1:]):
        raise PerceptionError(
            f"perception {source!r}: expected ground_truth, lidar_benchmark, stereo, "
            "stereo+fusion, stereo_given_pose, stereo_given_pose+fusion or "
            "plugin:module:factory"
        )
    return parts[1], parts[2]


def check_perception(perception: object, source: str, made_by: str | None = None) -> Perception:
    """``perception`` itself when it has what the loop needs — ``sensors`` naming only
    :data:`SENSOR_KINDS` and a callable ``observe`` — else :class:`PerceptionError` naming
    ``source`` (and ``made_by``, the factory that returned it)."""
    what = "must be" if made_by is None else f"{made_by}() must return"
    sensors = getattr(perception, "sensors", None)
    if not callable(getattr(perception, "observe", None)) or sensors is None:
        raise PerceptionError(
            f"perception {source!r}: {what} an object with `sensors` and `observe(frame)`, "
            f"got {type(perception).__name__}"
        )
    if isinstance(sensors, str) or not isinstance(sensors, Iterable):
        raise PerceptionError(
            f"perception {source!r}: `sensors` must be a tuple of any of "
            f"{', '.join(SENSOR_KINDS)}, got {sensors!r}"
        )
    unknown = sorted(set(sensors) - set(SENSOR_KINDS))
    if unknown:
        raise PerceptionError(
            f"perception {source!r}: unknown sensors {unknown}; allowed: {', '.join(SENSOR_KINDS)}"
        )
    return perception  # type: ignore[return-value]
