"""The closed unloading loop: plant → world → sensors → perception → fusion → controller →
plant (seed chapters 4-6).

:class:`ClosedLoop` runs it one perception tick (``scenario.perception.rate_hz``, seed
5 Hz) at a time, in the manner of a Gymnasium environment: :meth:`ClosedLoop.reset`
starts a run and returns tick 0's :class:`TickRecord`, each :meth:`ClosedLoop.step`
returns the next tick's, :attr:`ClosedLoop.done` says when the last tick (the scenario's
duration) is recorded, and :meth:`ClosedLoop.run` does all of it and returns the
:class:`LoopResult`. :func:`run_loop` makes the perception from its name and runs it.

Tick k (t = k / rate):

1. The plant — the grain fill model and Machine Sync — is advanced from tick k − 1 in
   steps of the scenario's fill time step, with the auger as commanded at tick k − 1 and
   Machine Sync nudged as commanded then. Its state gives the world: the grain surface,
   the boot's place over the cart, the auger's flow.
2. GNSS (:class:`scenes.GnssPair`) measures the boot's position over the cart, as the
   unloading controller knows it (Eq. 5.1-5.4).
3. Only what the perception asks for is produced (:mod:`ipm_eval.perception.sources`): a formed
   stereo pair (only the window of it the perception reads, when it says), a LiDAR scan,
   or the truth; inside an outage window nothing is produced and the IPM reports
   ``not_ready``. Rendered sensors sense tick k + 1 in a worker thread while tick k is
   perceived and controlled, on the guess that the command stays
   (:mod:`ipm_eval.loop.sense_ahead`); a wrong guess is sensed again, so the run is the
   same as sensing after the control.
4. The perception answers with the IPM message. A perception that also estimates the whole
   profile (:class:`ipm_eval.fusion.fusing.EstimatingPerception`; ``stereo+fusion`` is the
   stereo IPM in a :class:`~ipm_eval.fusion.fusing.FusingPerception`: the fusion
   estimator of chapter 6 and a model-only predictor from the same start beside it) has
   taken the message in by then; inside an outage the loop gives it the ``not_ready``
   message. The camera-only estimate is the last ``active`` message, held through
   ``not_ready`` frames (what a controller without fusion knows); the Eq. 6.11 MAE of
   each source is taken every tick around the true impact cell.
5. The unloading controller (:class:`ipm_eval.control.unloading.UnloadingController`;
   by default the scenario's fill strategy and movement controls) gets the heights it
   knows — the fusion estimate once it is initialised, else the message's — and answers
   with the auger state and the Machine Sync nudges; the nudges go to Machine Sync at
   once, the auger runs so until tick k + 1.
6. The tick is recorded: the series row (:data:`SERIES_COLUMNS`), the recorder, the
   ``on_tick`` callback.

The run's :class:`LoopResult` holds the time series, the metrics and the seed, and writes
itself out (``metrics.json``, ``series.csv``, figures).

What stands alone is elsewhere: the run's result and metrics
(:mod:`ipm_eval.loop.result`), GNSS and the perception LiDAR (:mod:`ipm_eval.loop.sensing`),
the sense-ahead worker (:mod:`ipm_eval.loop.sense_ahead`), the controller
(:mod:`ipm_eval.control.unloading`) and fusion (:mod:`ipm_eval.fusion.fusing`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ipm_eval.control.unloading import (
    ScenarioUnloadingController,
    UnloadingCommand,
    UnloadingController,
    boot_geometry,
    strategy_config,
)
from ipm_eval.fusion.estimator import FusionEstimate
from ipm_eval.fusion.fusing import EstimatingPerception
from ipm_eval.loop.result import SERIES_COLUMNS, LoopResult, TickRecord, run_metrics
from ipm_eval.loop.sense_ahead import SenseAhead
from ipm_eval.loop.sensing import cart_lidar, gnss_boot_x, gnss_cart_hint
from ipm_eval.metrics.errors import neighbourhood_mae
from ipm_eval.metrics.tracking import rim_pose_error
from ipm_eval.perception.ipm_output import IPMOutput, impact_cell_of
from ipm_eval.perception.sources import (
    Perception,
    PerceptionFrame,
    check_perception,
    make_perception,
)
from scenes.constants import BUSHEL_M3
from scenes.field import Field
from scenes.gnss import GnssPair
from scenes.heightmap import IPM_GRID_SHAPE
from scenes.machine_sync import MachineSync
from scenes.plume import DustPlume
from scenes.scenario import Scenario
from scenes.world import compose_world
from sensors.calibration import calibrated_rig_for

__all__ = [
    "SERIES_COLUMNS",
    "ClosedLoop",
    "LoopResult",
    "TickRecord",
    "run_loop",
    "strategy_config",
]

#: Stages of a tick whose wall time ``metrics["stage_wall_s"]`` adds up, s.
STAGES = ("sensors", "perception", "fusion_and_control", "plant")


class ClosedLoop:
    """The closed loop of one scenario with one perception, steppable.

    Parameters
    ----------
    scenario:
        The scenario: plant, vehicles, sensors, controller settings, duration, seed.
    perception:
        A perception object (``sensors``, ``observe(frame)``,
        :mod:`ipm_eval.perception.sources`; :func:`~ipm_eval.perception.sources.make_perception`
        makes one from a name). It is reset (its ``reset()``, when it has one) at the start
        of every run. When it is an
        :class:`~ipm_eval.fusion.fusing.EstimatingPerception` its estimate drives the
        controller once initialised and is scored.
    controller:
        An :class:`~ipm_eval.control.unloading.UnloadingController` in place of the
        scenario's (:class:`~ipm_eval.control.unloading.ScenarioUnloadingController`);
        called once per tick, reset at the start of every run.
    recorder:
        An object with ``log_tick(t_s, world, obs, estimate, frame)`` (a rerun
        recording), or None.
    full_frames:
        Form every pixel of the stereo images even when the perception reads only a window
        of them (``stereo_window``) — the same result, slower; always so with a recorder,
        whose recording shows the images.
    sense_ahead:
        Sense tick k + 1 in a worker thread while tick k is perceived and controlled
        (:mod:`ipm_eval.loop.sense_ahead`) — the same result; False senses every tick after
        the last one's control. ``metrics["ticks_sensed_ahead"]`` counts the guesses kept.
    on_tick:
        Called with the time after every tick (progress), or None.
    perception_name:
        The name the result and its figures give the perception (default: its ``name``
        attribute, else its type's name).

    The worker thread of ``sense_ahead`` lives from :meth:`reset` to the last tick; a run
    left before its end stops it with :meth:`close` (or by using the loop as a context
    manager).
    """

    def __init__(
        self,
        scenario: Scenario,
        perception: Perception,
        controller: UnloadingController | None = None,
        *,
        recorder: Any | None = None,
        full_frames: bool = False,
        sense_ahead: bool = True,
        on_tick: Callable[[float], None] | None = None,
        perception_name: str | None = None,
    ) -> None:
        if isinstance(perception, str):
            raise ValueError(
                f"ClosedLoop: perception must be a perception object, got the name "
                f"{perception!r}; make one with make_perception(name, scenario) or use run_loop"
            )
        if perception_name is None:
            own = getattr(perception, "name", None)
            perception_name = own if isinstance(own, str) else type(perception).__name__
        self.perception = check_perception(perception, perception_name)
        self.perception_name = perception_name
        if controller is not None and not isinstance(controller, UnloadingController):
            raise ValueError(
                "ClosedLoop: controller must have reset() and update(t_s, heights_m, "
                "perception_ok, boot_x_measured_m, impact_cell, heights_from_fusion), got "
                f"{type(controller).__name__}"
            )
        self.scenario = scenario
        self.controller: UnloadingController = (
            ScenarioUnloadingController(scenario) if controller is None else controller
        )
        self.recorder = recorder
        self.full_frames = bool(full_frames)
        self.sense_ahead = bool(sense_ahead)
        self.on_tick = on_tick
        self._estimating = perception if isinstance(perception, EstimatingPerception) else None
        spec = scenario.perception
        #: Perception period, s.
        self.period_s = 1.0 / spec.rate_hz
        self._n_sub = max(1, round(self.period_s / scenario.fill.dt_s))
        self._dt_s = self.period_s / self._n_sub
        self._last_k = math.floor(scenario.duration_s / self.period_s + 1e-9)
        self._started = False
        self._done = False
        self._ahead: SenseAhead[_Tick] | None = None

    @property
    def ticks(self) -> int:
        """Ticks in a run: t = 0 to the scenario's duration, both included."""
        return self._last_k + 1

    @property
    def done(self) -> bool:
        """Whether the run's last tick is recorded (False before :meth:`reset`)."""
        return self._done

    @property
    def fuses(self) -> bool:
        """Whether the perception estimates the whole profile (an
        :class:`~ipm_eval.fusion.fusing.EstimatingPerception`)."""
        return self._estimating is not None

    # -- the run ---------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> TickRecord:
        """Start a run: the plant at the scenario's initial fill and Machine Sync at home,
        the controller and the perception reset, the GNSS noise and the series started
        again; then tick 0 is run and its record returned.

        ``seed``: the run's seed (the sensors' per-tick streams, the GNSS noise, the
        particles); None = ``scenario.seed``.
        """
        if seed is not None and (
            isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
        ):
            raise ValueError(
                f"ClosedLoop.reset: seed must be an integer >= 0 or None, got {seed!r}"
            )
        self.close()
        self._started = False
        s = self.scenario
        if seed is not None and int(seed) != s.seed:
            s = dataclasses.replace(s, seed=int(seed))
        self._s = s
        spec = s.perception
        model = s.fill_model()
        self._initial_m3 = model.grain_volume_m3
        self._geometry = boot_geometry(s)
        sync = MachineSync(s.controller.machine_sync, position_m=0.0)
        self.controller.reset()
        perception_reset = getattr(self.perception, "reset", None)
        if callable(perception_reset):
            perception_reset()
        self._gnss = GnssPair(np.random.default_rng(np.random.SeedSequence([s.seed, 1])))
        self._flow_m3s = s.unload.flow_bu_s * BUSHEL_M3
        self._boot_y = s.unload.boot_y_m
        self._boot_z = s.combine.boot_height_m
        self._field = Field(s) if Field.active(s) else None
        plume = DustPlume.of(s)

        self._capturer: Any = None
        self._lidar: Callable[[Any, np.random.Generator], np.ndarray] | None = None
        self._window_of: Callable[..., Any] | None = None
        sensors = self.perception.sensors
        if "stereo" in sensors:
            from sensors.capture import StereoCapturer

            base = Path(s.source).parent if s.source else None
            self._capturer = StereoCapturer(s.camera(spec.camera), base_dir=base)
            if not self.full_frames and self.recorder is None and "true_cart_pose" in sensors:
                self._window_of = getattr(self.perception, "stereo_window", None)
        if "lidar" in sensors:
            self._lidar = cart_lidar(s)
        self._truth_asked = "truth" in sensors
        self._pose_asked = "true_cart_pose" in sensors
        # loaded here, before the run's wall clock starts
        from ipm_eval.perception.stereo_ipm import StreamState
        from sensors.capture import frame_rng

        self._stream_state = StreamState
        self._frame_rng = frame_rng

        self._series: dict[str, list[Any]] = {c: [] for c in SERIES_COLUMNS}
        self._auger_on = False
        self._nudged = False
        self._auto_stops = 0
        self._last_obs: IPMOutput | None = None
        self._last_estimate: FusionEstimate | None = None
        self._last_model_only: FusionEstimate | None = None
        self._stage_s = dict.fromkeys(STAGES, 0.0)
        rendered = self._capturer is not None or self._lidar is not None
        self._ahead = (
            SenseAhead(self._next_tick, self._capturer) if (self.sense_ahead and rendered) else None
        )
        self._ticks_sensed_ahead = 0
        self._done = False
        self._wall_start = time.perf_counter()
        self._wall_s = math.nan
        self._k = 0
        self._tick = self._sense(0, _Plant(model, sync, plume), False)
        record = self._run_tick()
        self._started = True
        return record

    def step(self) -> TickRecord:
        """Run the next tick and return its record: the plant advanced one period under
        the last command, sensed, perceived (and fused), controlled and recorded."""
        if not self._started:
            raise RuntimeError("ClosedLoop.step: no run started; call reset() first")
        if self._done:
            raise RuntimeError(
                f"ClosedLoop.step: the run is over (tick {self._last_k} at "
                f"{self._last_k * self.period_s:g} s recorded); call reset() to start again"
            )
        tick = None
        if self._ahead is not None and self._ahead.pending:
            tick = self._ahead.take(self._auger_on, self._nudged)
        if tick is None:
            tick = self._next_tick(self._k + 1, self._tick.plant, self._auger_on)
        self._k += 1
        self._tick = tick
        return self._run_tick()

    def run(self) -> LoopResult:
        """The whole run: :meth:`reset` unless a run is under way (then it goes on from
        its last tick), :meth:`step` to the end, and the :class:`LoopResult`."""
        try:
            if not self._started or self._done:
                self.reset()
            while not self._done:
                self.step()
        finally:
            self.close()
        return self.result()

    def result(self) -> LoopResult:
        """The finished run's series, metrics and final profiles."""
        if not self._done:
            raise RuntimeError(
                "ClosedLoop.result: the run is not over; step() until done or call run()"
            )
        s, cart = self._s, self._s.cart
        model = self._tick.plant.model
        final_cell = impact_cell_of(model.impact_point(self._tick.boot), cart)
        column = 0.5 * (IPM_GRID_SHAPE[1] - 1) if final_cell is None else float(final_cell[1])
        metrics = run_metrics(
            s,
            model,
            self._initial_m3,
            self._series,
            self._auto_stops,
            column,
            self._wall_s,
            self.fuses,
        )
        metrics["stage_wall_s"] = dict(self._stage_s)
        metrics["ticks_sensed_ahead"] = self._ticks_sensed_ahead
        last_obs, est, base = self._last_obs, self._last_estimate, self._last_model_only
        profiles: dict[str, np.ndarray | None] = {
            "truth": IPMOutput.from_heightmap(model.heightmap, cart, "active", 0.0).heights_m,
            "camera": None if last_obs is None else np.asarray(last_obs.heights_m),
            "fusion": None if est is None else est.heights_m,
            "model_only": None if base is None else base.heights_m,
        }
        return LoopResult(s.name, self.perception_name, s.seed, self._series, metrics, profiles)

    def close(self) -> None:
        """Stop the sense-ahead worker (waiting for it). A run under way goes on without
        it, the same run."""
        if self._ahead is not None:
            self._ticks_sensed_ahead = self._ahead.kept
            self._ahead.close()
            self._ahead = None

    def __enter__(self) -> ClosedLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- one tick --------------------------------------------------------------------------

    def _sense(self, k: int, plant: _Plant, auger_on: bool, plant_s: float = 0.0) -> _Tick:
        """Tick ``k``'s world from the plant and what the sensors make of it."""
        frame_rng = self._frame_rng
        s, spec = self._s, self._s.perception
        t = k * self.period_s
        boot = (self._geometry.boot_x_cart_m(plant.sync.position_m), self._boot_y, self._boot_z)
        surface = plant.model.heightmap
        flow = self._flow_m3s if auger_on else 0.0
        if self._field is None and plant.plume is None:
            impact = plant.model.impact_point(boot)
            world = compose_world(s, t, surface, boot, flow, impact)
        else:
            world = compose_world(
                s,
                t,
                surface,
                boot,
                flow,
                plant.model.impact_point,
                field=self._field,
                plume=plant.plume,
                boot_rate_cart_mps=(plant.boot_rate_mps, 0.0, 0.0),
            )
            assert world.motion is not None  # compose_world sets it
            pour = world.motion.pour_cart_m
            plant.pour_offset_m = (pour[0] - boot[0], pour[1] - boot[1], pour[2] - boot[2])
            plant.world = world
            boot, impact = pour, world.impact_xy_m
        tick = _Tick(t, plant, boot, impact, surface, world, plant_s=plant_s)
        clock = time.perf_counter()
        if not spec.in_outage(t):
            capturer = self._capturer
            if capturer is not None:
                believed = calibrated_rig_for(capturer, world, s)
                window = None
                if self._window_of is not None:
                    window = self._window_of(believed, world.T_world_cart, s.cart)
                tick.stereo = capturer.capture(world, frame_rng(s.seed, k), window=window)
                tick.rig_calibrated = believed
            if self._lidar is not None:
                tick.lidar_points = self._lidar(world, frame_rng(s.seed, k))
        tick.sensors_s = time.perf_counter() - clock
        return tick

    def _tracking_of(self, tick: _Tick) -> tuple[str, tuple[float, float]]:
        """What the perception (or the one a fusing perception wraps) says of the tick just
        observed: its ``last_reason`` (empty when it has none) and, when it has a
        ``last_T_cam_cart``, that pose's error against the truth in the true left camera's
        frame (m, deg; NaN without a pose or a stereo capture)."""
        source = getattr(self.perception, "inner", self.perception)
        reason = getattr(source, "last_reason", None)
        T_cam_cart = getattr(source, "last_T_cam_cart", None)
        error = (math.nan, math.nan)
        if T_cam_cart is not None and tick.stereo is not None:
            T_true = np.linalg.inv(tick.stereo.rig.left.T_world_cam) @ tick.world.T_world_cart
            error = rim_pose_error(T_true, T_cam_cart)
        return ("" if reason is None else str(reason)), error

    def _next_tick(self, k: int, plant: _Plant, auger_on: bool) -> _Tick:
        """Tick ``k``: ``plant`` (tick k − 1's, nudged as commanded) advanced one period in
        place with the auger ``auger_on``, then sensed."""
        clock = time.perf_counter()
        flow = self._flow_m3s if auger_on else 0.0
        if self._field is None and plant.plume is None:
            for _ in range(self._n_sub):
                x = self._geometry.boot_x_cart_m(plant.sync.position_m)
                plant.model.step((x, self._boot_y, self._boot_z), flow, self._dt_s)
                plant.sync.step(self._dt_s)
            return self._sense(k, plant, auger_on, time.perf_counter() - clock)
        dx, dy, dz = plant.pour_offset_m
        x = x_start = self._geometry.boot_x_cart_m(plant.sync.position_m)
        source = plant.world
        if plant.plume is not None and source is not None and source.flow_m3s != flow:
            source = dataclasses.replace(source, flow_m3s=flow)
        for i in range(self._n_sub):
            if i > 0:  # the first step's is x_start: nothing moved the tractor since
                x = self._geometry.boot_x_cart_m(plant.sync.position_m)
            if plant.plume is not None and source is not None:
                plant.plume.emit((k - 1) * self.period_s + i * self._dt_s, self._dt_s, source)
            plant.model.step((x + dx, self._boot_y + dy, self._boot_z + dz), flow, self._dt_s)
            plant.sync.step(self._dt_s)
        x_end = self._geometry.boot_x_cart_m(plant.sync.position_m)
        plant.boot_rate_mps = (x_end - x_start) / self.period_s
        return self._sense(k, plant, auger_on, time.perf_counter() - clock)

    def _run_tick(self) -> TickRecord:
        """Perceive, fuse, control and record the sensed tick ``self._tick``."""
        k, tick, s = self._k, self._tick, self._s
        spec, cart = s.perception, s.cart
        t, world, boot, impact = tick.t, tick.world, tick.boot, tick.impact
        plant, model = tick.plant, tick.plant.model
        stage = self._stage_s
        stage["sensors"] += tick.sensors_s
        stage["plant"] += tick.plant_s
        truth_msg = IPMOutput.from_heightmap(tick.surface, cart, "active", t, impact)
        boot_x_measured = gnss_boot_x(self._gnss, t, world, s)
        auger_on = self._auger_on
        if self._ahead is not None and k < self._last_k:
            self._ahead.submit(k + 1, plant, auger_on)

        estimating = self._estimating
        frame = None
        fusion_s = 0.0
        ipm_reason, rim_error = "", (math.nan, math.nan)
        if spec.in_outage(t):
            ipm_reason = "outage"
            obs = IPMOutput.not_ready(t)
            if estimating is not None:
                estimating.fuse(t, obs, boot, auger_on)
                fusion_s = estimating.fusion_wall_s
        else:
            truth = self._truth_asked
            stereo = tick.stereo
            if stereo is not None:
                stereo = dataclasses.replace(stereo, rig=tick.rig_calibrated)
            frame = PerceptionFrame(
                t_s=t,
                cart=cart,
                stream=self._stream_state(
                    world.boot_world_m, world.exit_velocity_cart_mps, auger_on
                ),
                stereo=stereo,
                lidar_points_cart=tick.lidar_points,
                truth=tick.surface if truth else None,
                truth_impact_xy_m=impact if truth else None,
                truth_ipm=truth_msg if truth else None,
                boot_xyz_cart_m=boot,
                hint_T_world_cart=gnss_cart_hint(self._gnss, t, world, s),
                privileged_T_world_cart=world.T_world_cart if self._pose_asked else None,
            )
            clock = time.perf_counter()
            obs = self.perception.observe(frame)
            observe_s = time.perf_counter() - clock
            if estimating is not None:
                fusion_s = estimating.fusion_wall_s
            stage["perception"] += observe_s - fusion_s
            ipm_reason, rim_error = self._tracking_of(tick)
        ok = obs.status == "active"
        if ok:
            self._last_obs = obs

        clock = time.perf_counter()
        est = base = None
        if estimating is not None:
            est, base = estimating.estimate, estimating.model_only_estimate
            self._last_estimate, self._last_model_only = est, base
        heights: np.ndarray | None
        if est is not None and est.initialised:
            heights, fused = est.heights_m, True
        else:
            heights, fused = (obs.heights_m if ok else None), False
        command = self.controller.update(
            t, heights, ok or fused, boot_x_measured, obs.impact_cell, fused
        )
        if not isinstance(command, UnloadingCommand):
            raise ValueError(
                "ClosedLoop: the controller's update() must return an UnloadingCommand, got "
                f"{type(command).__name__}"
            )
        fill = command.fill
        if auger_on and not fill.auger_on and fill.reason == "perception_lost":
            self._auto_stops += 1
        self._auger_on = bool(fill.auger_on)
        self._nudged = bool(command.nudges)
        if command.nudges:
            plant.sync.nudge(command.nudges)
        stage["fusion_and_control"] += fusion_s + time.perf_counter() - clock

        truth_heights, cell = truth_msg.heights_m, truth_msg.impact_cell
        p_mae, q_mae = spec.mae_window
        mae = {"camera": math.nan, "model_only": math.nan, "fusion": math.nan}
        if cell is not None:
            if self._last_obs is not None:  # camera only: the last active message, held
                mae["camera"] = _nmae(self._last_obs.heights_m, truth_heights, cell, p_mae, q_mae)
            if est is not None and est.initialised and base is not None:
                mae["fusion"] = _nmae(est.heights_m, truth_heights, cell, p_mae, q_mae)
                mae["model_only"] = _nmae(base.heights_m, truth_heights, cell, p_mae, q_mae)
        record = TickRecord(
            k=k,
            t_s=t,
            status=obs.status,
            auger_on=self._auger_on,
            reason=fill.reason,
            row=fill.row,
            desired_x_m=fill.desired_x_cart_m,
            commanded_x_m=command.commanded_x_cart_m,
            nudges=command.nudges,
            boot_x_m=boot[0],
            boot_x_measured_m=boot_x_measured,
            mae_camera_m=mae["camera"],
            mae_model_only_m=mae["model_only"],
            mae_fusion_m=mae["fusion"],
            in_cart_bu=model.grain_volume_m3 / BUSHEL_M3,
            spilled_bu=model.spilled_m3 / BUSHEL_M3,
            observation=obs,
            command=command,
            ipm_reason=ipm_reason,
            rim_translation_error_m=rim_error[0],
            rim_yaw_error_deg=rim_error[1],
        )
        _append(self._series, **record.series_row())
        if self.recorder is not None:
            self.recorder.log_tick(t, world, obs, est, frame)
        if self.on_tick is not None:
            self.on_tick(t)
        if k == self._last_k:
            self.close()
            self._wall_s = time.perf_counter() - self._wall_start
            self._done = True
        return record


def run_loop(
    scenario: Scenario,
    perception: str | None = None,
    *,
    on_tick: Callable[[float], None] | None = None,
    recorder: Any | None = None,
    full_frames: bool = False,
    sense_ahead: bool = True,
) -> LoopResult:
    """Run the closed loop over the scenario's duration with the perception called
    ``perception`` (default ``scenario.perception.source``; made by
    :func:`~ipm_eval.perception.sources.make_perception`) and the scenario's controller.
    The keywords are :class:`ClosedLoop`'s; the result names the perception by its source.
    """
    source = scenario.perception.source if perception is None else perception
    loop = ClosedLoop(
        scenario,
        make_perception(source, scenario),
        recorder=recorder,
        full_frames=full_frames,
        sense_ahead=sense_ahead,
        on_tick=on_tick,
        perception_name=source,
    )
    return loop.run()


@dataclass
class _Plant:
    """The plant between ticks: the grain fill model and Machine Sync, and what the field
    world adds (None / zero without it): the dust plume raised so far, where the boot
    truly is over the cart relative to where Machine Sync puts it (``pour_offset_m``, as
    of the last tick sensed, held for the next period like the auger command), the world
    of that tick (the plume's source), and how fast Machine Sync moved the boot over the
    last period (``boot_rate_mps``, cart x)."""

    model: Any
    sync: MachineSync
    plume: Any = None
    pour_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    world: Any = None
    boot_rate_mps: float = 0.0

    def copy(self) -> _Plant:
        return _Plant(
            copy.deepcopy(self.model),
            copy.deepcopy(self.sync),
            copy.deepcopy(self.plume),
            self.pour_offset_m,
            self.world,
            self.boot_rate_mps,
        )


@dataclass(eq=False)
class _Tick:
    """One tick's plant, world and sensor data (``sensors_s``, ``plant_s``: the wall time
    spent sensing it and advancing the plant to it, s)."""

    t: float
    plant: _Plant
    boot: tuple[float, float, float]
    impact: Any
    surface: Any
    world: Any
    stereo: Any = None
    rig_calibrated: Any = None
    lidar_points: np.ndarray | None = None
    sensors_s: float = 0.0
    plant_s: float = 0.0


def _nmae(pred: np.ndarray, truth: np.ndarray, cell: tuple[int, int], p: int, q: int) -> float:
    return neighbourhood_mae(np.asarray(pred, dtype=np.float64), truth, cell, p, q).mae_m


def _append(series: dict[str, list[Any]], **values: Any) -> None:
    for key, value in values.items():
        series[key].append(value)
