"""The closed unloading loop: plant → world → sensors → perception → fusion → controller →
plant (seed chapters 4-6).

Every perception tick (``scenario.perception.rate_hz``, seed 5 Hz):

1. The plant's state gives the world: the grain fill model's surface, Machine Sync's
   relative position (so the boot's place over the cart), the auger's flow.
2. GNSS (:class:`scenes.GnssPair`) measures the boot's position over the cart, as the
   unloading controller knows it (Eq. 5.1-5.4).
3. Only what the perception asks for is produced (:mod:`ipm_eval.perception.sources`): a formed
   stereo pair (only the window of it the perception reads, when it says), a LiDAR scan,
   or the truth; inside an outage window nothing is produced and the IPM reports
   ``not_ready``. Rendered sensors sense the next tick in a worker thread while this one
   is perceived and controlled, on the guess that the command stays; a wrong guess is
   sensed again, so the run is the same as sensing after the control.
4. With ``stereo+fusion`` the fusion estimator (chapter 6) turns the message into a full
   profile; a model-only predictor from the same start runs beside it for comparison.
   The camera-only estimate is the last ``active`` message, held through ``not_ready``
   frames (what a controller without fusion knows); the Eq. 6.11 MAE of each source is
   taken every tick around the true impact cell.
5. The fill strategy picks the row and the auger state; the movement controller sends
   nudges to Machine Sync.
6. The plant advances to the next tick in steps of the scenario's fill time step.

The run's :class:`LoopResult` holds the time series, the metrics and the seed, and writes
itself out (``metrics.json``, ``series.csv``, figures).
"""

from __future__ import annotations

import copy
import csv
import json
import math
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ipm_eval.control.fill_strategy import FillController, FillStrategyConfig, row_metrics
from ipm_eval.control.movement import BootGeometry, ClosedLoopMovement, OpenLoopMovement
from ipm_eval.metrics.errors import neighbourhood_mae
from ipm_eval.metrics.records import csv_cell, json_ready
from ipm_eval.perception.ipm_output import IPMOutput, impact_cell_of
from ipm_eval.perception.sources import Perception, PerceptionFrame, make_perception
from scenes.constants import BUSHEL_M3
from scenes.gnss import AntennaState, GnssPair
from scenes.heightmap import IPM_GRID_SHAPE
from scenes.machine_sync import MachineSync
from scenes.scenario import Scenario
from scenes.world import compose_world

#: Columns of ``series.csv`` (one row per perception tick).
SERIES_COLUMNS = (
    "t_s",
    "boot_x_m",
    "boot_x_measured_m",
    "desired_x_m",
    "commanded_x_m",
    "auger_on",
    "reason",
    "row",
    "status",
    "mae_camera_m",
    "mae_model_only_m",
    "mae_fusion_m",
    "in_cart_bu",
    "spilled_bu",
)


@dataclass
class LoopResult:
    """One closed-loop run: ``series`` (column → list, :data:`SERIES_COLUMNS`),
    ``metrics`` (what ``metrics.json`` holds), the seed, and the final profiles for the
    figures ((32, 18) m rim-relative: truth, camera, fusion, model-only; None where a
    source was not run)."""

    scenario: str
    perception: str
    seed: int
    series: dict[str, list[Any]]
    metrics: dict[str, Any]
    profiles: dict[str, np.ndarray | None] = field(default_factory=dict)

    def write(self, out: Path) -> list[Path]:
        """Write ``metrics.json``, ``series.csv`` and the figures into ``out``."""
        out.mkdir(parents=True, exist_ok=True)
        written = []
        path = out / "metrics.json"
        path.write_text(json.dumps(json_ready(self.metrics), indent=2) + "\n", encoding="utf-8")
        written.append(path)
        path = out / "series.csv"
        with path.open("w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(SERIES_COLUMNS)
            n = len(self.series["t_s"])
            for k in range(n):
                writer.writerow([csv_cell(self.series[c][k], 6) for c in SERIES_COLUMNS])
        written.append(path)
        from ipm_eval.loop.figures import write_figures

        written += write_figures(out, self)
        return written


def _stats(values: list[float]) -> dict[str, float] | None:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return None
    return {"mean": float(np.mean(finite)), "max": float(np.max(finite)), "final": finite[-1]}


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


def run_loop(
    scenario: Scenario,
    perception: str | None = None,
    *,
    on_tick: Callable[[float], None] | None = None,
    recorder: Any | None = None,
    full_frames: bool = False,
    sense_ahead: bool = True,
) -> LoopResult:
    """Run the closed loop over the scenario's duration.

    ``perception``: the source (default ``scenario.perception.source``). ``on_tick``: called
    with the time after every tick (progress). ``recorder``: an object with
    ``log_tick(t_s, world, obs, estimate, frame)`` (a rerun recording), or None.
    ``full_frames``: form every pixel of the stereo images even when the perception
    reads only a window of them (``stereo_window``, :mod:`ipm_eval.perception.sources`) — the
    same result, slower; always so with a recorder, whose recording shows the images.
    ``sense_ahead``: render and sense tick k + 1 in a worker thread while tick k is
    perceived and controlled, on the guess that the command stays (dropped when it does
    not) — the same result; False senses every tick after the last one's control.
    ``metrics["ticks_sensed_ahead"]`` counts the guesses kept.
    """
    source = scenario.perception.source if perception is None else perception
    fused = source == "stereo+fusion"
    ipm: Perception = make_perception(source, scenario)
    spec = scenario.perception
    s = scenario
    cart, combine, grain = s.cart, s.combine, s.grain
    period = 1.0 / spec.rate_hz
    n_sub = max(1, round(period / s.fill.dt_s))
    dt = period / n_sub
    n_ticks = math.floor(s.duration_s / period + 1e-9)
    p_mae, q_mae = spec.mae_window

    model = s.fill_model()
    initial_m3 = model.grain_volume_m3
    start_x = s.controller.start_x_m
    if not math.isfinite(start_x):
        start_x = s.unload.waypoints[0][1]
    geometry = BootGeometry(x_boot_home_cart_m=start_x, p_home_m=0.0)
    sync = MachineSync(s.controller.machine_sync, position_m=0.0)
    controller = FillController(strategy_config(s), cart)
    movement = (
        ClosedLoopMovement(geometry, rate_hz=spec.rate_hz)
        if s.controller.movement == "closed_loop"
        else OpenLoopMovement(geometry)
    )
    rng = np.random.default_rng(np.random.SeedSequence([s.seed, 1]))
    gnss = GnssPair(rng)
    flow_m3s = s.unload.flow_bu_s * BUSHEL_M3
    boot_y = s.unload.boot_y_m
    boot_z = combine.boot_height_m
    exit_v = np.array(combine.exit_velocity_cart_mps())

    fusion = model_only = None
    if fused:
        from ipm_eval.fusion.estimator import FusionEstimator, ModelOnlyEstimator

        flow0 = flow_m3s * (1.0 + spec.flow_estimate_bias)
        kwargs: dict[str, Any] = {"exit_velocity_mps": tuple(float(v) for v in exit_v)}
        fusion = FusionEstimator(cart, grain, flow0, **kwargs)
        model_only = ModelOnlyEstimator(cart, grain, flow0, **kwargs)

    capturer = lidar = None
    window_of = None
    if "stereo" in ipm.sensors:
        from sensors.capture import StereoCapturer

        base = Path(s.source).parent if s.source else None
        capturer = StereoCapturer(s.camera(spec.camera), base_dir=base)
        if not full_frames and recorder is None:
            window_of = getattr(ipm, "stereo_window", None)
    if "lidar" in ipm.sensors:
        lidar = _lidar(s)

    series: dict[str, list[Any]] = {c: [] for c in SERIES_COLUMNS}
    auger_on = False
    auto_stops = 0
    ahead_kept = 0
    last_obs: IPMOutput | None = None
    last_fused = last_model = None
    stage_s = dict.fromkeys(("sensors", "perception", "fusion_and_control", "plant"), 0.0)
    from ipm_eval.perception.stereo_ipm import StreamState
    from sensors.capture import frame_rng

    def sense(k: int, plant: _Plant, auger_on: bool, plant_s: float = 0.0) -> _Tick:
        """Tick ``k``'s world from the plant and what the sensors make of it."""
        t = k * period
        boot = (geometry.boot_x_cart_m(plant.sync.position_m), boot_y, boot_z)
        impact = plant.model.impact_point(boot)
        surface = plant.model.heightmap
        world = compose_world(s, t, surface, boot, flow_m3s if auger_on else 0.0, impact)
        tick = _Tick(t, plant, boot, impact, surface, world, plant_s=plant_s)
        clock = time.perf_counter()
        if not spec.in_outage(t):
            if capturer is not None:
                window = None
                if window_of is not None:
                    window = window_of(capturer.rig(world), world.T_world_cart, cart)
                tick.stereo = capturer.capture(world, frame_rng(s.seed, k), window=window)
            if lidar is not None:
                tick.lidar_points = lidar(world, frame_rng(s.seed, k))
        tick.sensors_s = time.perf_counter() - clock
        return tick

    def next_tick(k: int, plant: _Plant, auger_on: bool) -> _Tick:
        """Tick ``k``: ``plant`` (tick k − 1's, nudged as commanded) advanced one period in
        place with the auger ``auger_on``, then sensed."""
        clock = time.perf_counter()
        for _ in range(n_sub):
            x = geometry.boot_x_cart_m(plant.sync.position_m)
            plant.model.step((x, boot_y, boot_z), flow_m3s if auger_on else 0.0, dt)
            plant.sync.step(dt)
        return sense(k, plant, auger_on, time.perf_counter() - clock)

    # Rendered sensors take most of a tick; they sense tick k + 1 in a worker while tick k
    # is perceived and controlled, from a copy of the plant advanced as if the command
    # stays (the auger as it was, no nudge: ~97 % of the presets' ticks). When it does not,
    # the guess is dropped and tick k + 1 is sensed again from the true plant: the run is
    # the same either way.
    rendered = capturer is not None or lidar is not None
    workers = ThreadPoolExecutor(1) if sense_ahead and rendered else None
    wall_start = time.perf_counter()
    tick = sense(0, _Plant(model, sync), auger_on)
    try:
        for k in range(n_ticks + 1):
            t, world, boot, impact = tick.t, tick.world, tick.boot, tick.impact
            surface, plant = tick.surface, tick.plant
            model = plant.model
            stage_s["sensors"] += tick.sensors_s
            stage_s["plant"] += tick.plant_s
            boot_x = boot[0]
            truth_msg = IPMOutput.from_heightmap(surface, cart, "active", t, impact)
            boot_x_measured = _gnss_boot_x(gnss, t, world, s)
            stream = StreamState(world.boot_world_m, world.exit_velocity_cart_mps, auger_on)
            guess: tuple[Future[_Tick], bool, Any] | None = None
            if workers is not None and k < n_ticks:
                lens = None if capturer is None else capturer.lens_state()
                # on a copy: the command may still change the true plant
                guess = (workers.submit(next_tick, k + 1, plant.copy(), auger_on), auger_on, lens)
            frame = None
            if spec.in_outage(t):
                obs = IPMOutput.not_ready(t)
            else:
                frame = PerceptionFrame(
                    t_s=t,
                    cart=cart,
                    T_world_cart=world.T_world_cart,
                    stream=stream,
                    stereo=tick.stereo,
                    lidar_points_cart=tick.lidar_points,
                    truth=surface if "truth" in ipm.sensors else None,
                    truth_impact_xy_m=impact if "truth" in ipm.sensors else None,
                    truth_ipm=truth_msg if "truth" in ipm.sensors else None,
                )
                clock = time.perf_counter()
                obs = ipm.observe(frame)
                stage_s["perception"] += time.perf_counter() - clock
            if obs.status == "active":
                last_obs = obs
            ok = obs.status == "active"
            clock = time.perf_counter()

            if fusion is not None and model_only is not None:
                est = fusion.update(t, obs, np.array(boot), auger_on)
                base_est = model_only.update(t, obs, np.array(boot), auger_on)
                last_fused, last_model = est, base_est
                heights = est.heights_m if est.initialised else (obs.heights_m if ok else None)
                command = controller.update(
                    t,
                    heights,
                    ok or est.initialised,
                    boot_x_measured,
                    obs.impact_cell,
                    heights_from_fusion=est.initialised,
                )
            else:
                command = controller.update(
                    t, obs.heights_m if ok else None, ok, boot_x_measured, obs.impact_cell
                )
            if auger_on and not command.auger_on and command.reason == "perception_lost":
                auto_stops += 1
            auger_on = command.auger_on
            nudges = movement.step(t, command.desired_x_cart_m, boot_x_measured)
            if nudges:
                plant.sync.nudge(nudges)
            stage_s["fusion_and_control"] += time.perf_counter() - clock

            truth = truth_msg.heights_m
            cell = truth_msg.impact_cell
            mae = {"camera": math.nan, "model_only": math.nan, "fusion": math.nan}
            if cell is not None:
                if last_obs is not None:  # camera only: the last active message, held
                    mae["camera"] = _nmae(last_obs.heights_m, truth, cell, p_mae, q_mae)
                if last_fused is not None and last_fused.initialised and last_model is not None:
                    mae["fusion"] = _nmae(last_fused.heights_m, truth, cell, p_mae, q_mae)
                    mae["model_only"] = _nmae(last_model.heights_m, truth, cell, p_mae, q_mae)
            _append(
                series,
                t_s=round(t, 6),
                boot_x_m=boot_x,
                boot_x_measured_m=boot_x_measured,
                desired_x_m=command.desired_x_cart_m,
                commanded_x_m=geometry.boot_x_cart_m(movement.commanded_m),
                auger_on=int(auger_on),
                reason=command.reason,
                row="" if command.row is None else command.row,
                status=obs.status,
                mae_camera_m=mae["camera"],
                mae_model_only_m=mae["model_only"],
                mae_fusion_m=mae["fusion"],
                in_cart_bu=model.grain_volume_m3 / BUSHEL_M3,
                spilled_bu=model.spilled_m3 / BUSHEL_M3,
            )
            if recorder is not None:
                recorder.log_tick(t, world, obs, last_fused, frame)
            if on_tick is not None:
                on_tick(t)
            if k == n_ticks:
                break
            if guess is not None:
                job, kept_auger, lens = guess
                sensed = job.result()
                if auger_on == kept_auger and not nudges:
                    tick = sensed
                    ahead_kept += 1
                    continue
                if capturer is not None:
                    capturer.restore_lens_state(lens)
            tick = next_tick(k + 1, plant, auger_on)
    finally:
        if workers is not None:
            workers.shutdown(wait=True)
    wall_s = time.perf_counter() - wall_start

    final_cell = impact_cell_of(model.impact_point((boot_x, boot_y, boot_z)), cart)
    column = 0.5 * (IPM_GRID_SHAPE[1] - 1) if final_cell is None else float(final_cell[1])
    metrics = _metrics(s, model, initial_m3, series, auto_stops, column, wall_s, fused)
    metrics["stage_wall_s"] = stage_s
    metrics["ticks_sensed_ahead"] = ahead_kept
    profiles: dict[str, np.ndarray | None] = {
        "truth": IPMOutput.from_heightmap(model.heightmap, cart, "active", 0.0).heights_m,
        "camera": None if last_obs is None else np.asarray(last_obs.heights_m),
        "fusion": None if last_fused is None else last_fused.heights_m,
        "model_only": None if last_model is None else last_model.heights_m,
    }
    return LoopResult(s.name, source, s.seed, series, metrics, profiles)


@dataclass
class _Plant:
    """The plant between ticks: the grain fill model and Machine Sync."""

    model: Any
    sync: MachineSync

    def copy(self) -> _Plant:
        return _Plant(copy.deepcopy(self.model), copy.deepcopy(self.sync))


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
    lidar_points: np.ndarray | None = None
    sensors_s: float = 0.0
    plant_s: float = 0.0


def _nmae(pred: np.ndarray, truth: np.ndarray, cell: tuple[int, int], p: int, q: int) -> float:
    return neighbourhood_mae(np.asarray(pred, dtype=np.float64), truth, cell, p, q).mae_m


def _append(series: dict[str, list[Any]], **values: Any) -> None:
    for key, value in values.items():
        series[key].append(value)


def _gnss_boot_x(gnss: GnssPair, t_s: float, world: Any, scenario: Scenario) -> float:
    """The boot's cart-frame x as the controller measures it: both antennas' fixes (world
    x north, y west; heading 0 = north = the travel direction), Eq. 5.1-5.4."""
    speed = scenario.ground_speed_mps
    combine = AntennaState(
        float(world.T_world_combine[0, 3]), float(world.T_world_combine[1, 3]), 0.0, speed
    )
    tractor = AntennaState(
        float(world.T_world_tractor[0, 3]), float(world.T_world_tractor[1, 3]), 0.0, speed
    )
    gnss.poll(t_s, combine, tractor)
    boot_in_combine = (scenario.combine.boot_forward_m, scenario.combine.auger_reach_m)
    boot_tractor = gnss.boot_in_tractor(t_s, boot_in_combine)
    return float(boot_tractor[0] + scenario.tractor.antenna_to_cart_centre_m)


def _lidar(scenario: Scenario) -> Callable[[Any, np.random.Generator], np.ndarray]:
    """A function world, rng → the scenario's perception LiDAR's points in the cart frame
    ((n, 3) float64 m, returns only)."""
    from render.meshes import build_scene, update_scene
    from render.raycast import Raycaster
    from sensors.lidar import Lidar

    name = scenario.perception.lidar
    mounts = {m.name: m for m in scenario.lidars}
    if name not in mounts:
        raise ValueError(
            f"perception.lidar {name!r}: no such LiDAR (lidars: {', '.join(mounts) or 'none'})"
        )
    lidar = Lidar.from_mount_spec(mounts[name])
    raycaster = Raycaster()
    meshes: list[Any] = []

    def scan(world: Any, rng: np.random.Generator) -> np.ndarray:
        if meshes:
            update_scene(meshes[0], world)
        else:
            meshes.append(build_scene(world))
        cloud = lidar.scan(world, "raycast", rng=rng, scene=meshes[0], raycaster=raycaster)
        T = np.linalg.inv(world.T_world_cart) @ lidar.pose(world)
        p = cloud.xyz[cloud.valid]
        return np.asarray(p @ T[:3, :3].T + T[:3, 3], dtype=np.float64)

    return scan


def _metrics(
    s: Scenario,
    model: Any,
    initial_m3: float,
    series: dict[str, list[Any]],
    auto_stops: int,
    impact_column: float,
    wall_s: float,
    fused: bool,
) -> dict[str, Any]:
    cart = s.cart
    config = strategy_config(s)
    n_rows = config.rows_for(cart)
    truth = model.heightmap.to_ipm_grid(cart.length_m, cart.width_m)
    rel = np.where(truth.valid, truth.z.astype(np.float64) - cart.rim_z_m, np.nan)
    tan = math.tan(math.radians(s.grain.angle_of_repose_deg))
    cell_w = cart.width_m / IPM_GRID_SHAPE[1]
    edge = row_metrics(
        rel, n_rows, "edge", impact_column=impact_column, cell_width_m=cell_w, tan_repose=tan
    )
    duration = float(series["t_s"][-1]) if series["t_s"] else 0.0
    mae = {
        "camera": _stats(series["mae_camera_m"]),
        "model_only": _stats(series["mae_model_only_m"]) if fused else None,
        "fusion": _stats(series["mae_fusion_m"]) if fused else None,
    }
    return {
        "scenario": s.name,
        "seed": s.seed,
        "strategy": s.controller.strategy,
        "movement": s.controller.movement,
        "fill": [
            {"row": i, "edge_height_m": float(edge[i]), "target_m": s.controller.target_m}
            for i in range(n_rows)
        ],
        "bushels_loaded": (model.grain_volume_m3 - initial_m3) / BUSHEL_M3,
        "spilled_bu": model.spilled_m3 / BUSHEL_M3,
        "auto_stops": auto_stops,
        "duration_s": duration,
        "wall_s": wall_s,
        "realtime_factor": duration / wall_s if wall_s > 0 else math.inf,
        "mae_m": mae,
        "not_ready_share": float(np.mean([st != "active" for st in series["status"]])),
    }
