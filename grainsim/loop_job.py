"""``grainsim loop``: the closed unloading loop with a chosen perception, written out with
its figures and, if asked, a rerun recording.

:func:`prepare` checks the arguments against the scenario and makes the perception once —
a plug-in's factory is called exactly once per run, with the scenario as the run uses it
(after ``--duration`` and ``--resolution``) — and the command runs that object in an
:class:`ipm_eval.loop.closed_loop.ClosedLoop`.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
from typing import TYPE_CHECKING, Any

from grainsim.errors import UsageError, shown
from scenes import Scenario, ScenarioError, load_scenario

if TYPE_CHECKING:
    from ipm_eval.perception.sources import Perception


def prepare(
    scenario: Scenario,
    perception: str | None,
    duration_s: float | None = None,
    resolution: tuple[int, int] | None = None,
    *,
    allow_plugin: bool = False,
) -> tuple[Scenario, str, Perception]:
    """Check the arguments against the scenario before anything runs; returns the
    scenario with the overrides applied, the perception source and the perception made
    from it for that scenario (:func:`ipm_eval.perception.sources.make_perception`, whose
    one-line :class:`~ipm_eval.perception.sources.PerceptionError` becomes the usage
    error). ``resolution`` applies to the perception camera.

    A plug-in is code: it runs when ``perception`` names it (the user's command line) or
    when ``allow_plugin`` lets the scenario's ``perception.source`` name it; a scenario
    file alone never makes grainsim import and call a module (a ``UsageError`` says how
    to allow it)."""
    from ipm_eval.perception.sources import PerceptionError, make_perception
    from scenes.operation import PerceptionSpec
    from scenes.world import IMAGE_SIZE_RULE, image_size_allowed

    source = scenario.perception.source if perception is None else perception
    try:
        PerceptionSpec(source=source)
    except ValueError as exc:
        raise UsageError(f"--perception {source!r}: {exc}") from None
    if perception is None and source.startswith("plugin:") and not allow_plugin:
        raise UsageError(
            f"{scenario.source or scenario.name}: perception.source = {source!r} names code "
            f"to run; a plug-in runs only when given on the command line (--perception "
            f"{source}) or allowed with --allow-plugin"
        )
    if duration_s is not None:
        if not (math.isfinite(duration_s) and 0.0 < duration_s <= 1e6):
            raise UsageError(f"--duration {duration_s!r}: must be in (0, 1e6] s")
        scenario = dataclasses.replace(scenario, duration_s=duration_s)
    if resolution is not None:
        w, h = resolution
        if not image_size_allowed(w, h):
            raise UsageError(f"--resolution {w}x{h}: {IMAGE_SIZE_RULE}")
        name = scenario.perception.camera
        cams = tuple(
            dataclasses.replace(c, width_px=w, height_px=h) if c.name == name else c
            for c in scenario.cameras
        )
        scenario = dataclasses.replace(scenario, cameras=cams)
    try:
        ipm = make_perception(source, scenario)
    except PerceptionError as exc:
        raise UsageError(str(exc)) from None
    if "stereo" in ipm.sensors:
        spec = scenario.camera(scenario.perception.camera)
        if spec.baseline_m <= 0.0:
            raise ScenarioError(
                f"{scenario.source}: perception.camera = {spec.name!r}: not a stereo camera"
            )
    if "lidar" in ipm.sensors and scenario.perception.lidar not in {
        m.name for m in scenario.lidars
    }:
        raise ScenarioError(
            f"{scenario.source}: perception.lidar = {scenario.perception.lidar!r}: no such "
            f"LiDAR (lidars: {', '.join(m.name for m in scenario.lidars) or 'none'})"
        )
    return scenario, source, ipm


def summary_rows(metrics: dict[str, Any]) -> list[tuple[Any, ...]]:
    """The short table the command prints."""
    rows: list[tuple[Any, ...]] = []
    for f in metrics["fill"]:
        rows.append(
            (
                f"row {f['row']} edge height",
                f"{f['edge_height_m']:+.3f} m",
                f"target {f['target_m']:+.2f}",
            )
        )
    rows.append(("bushels loaded", f"{metrics['bushels_loaded']:.1f}", ""))
    rows.append(("spilled", f"{metrics['spilled_bu']:.2f} bu", ""))
    rows.append(("auto-stops", metrics["auto_stops"], ""))
    for name, stats in metrics["mae_m"].items():
        value = "-" if stats is None else f"{100 * stats['mean']:.2f} cm"
        extra = (
            ""
            if stats is None
            else f"max {100 * stats['max']:.1f}, final {100 * stats['final']:.1f}"
        )
        rows.append((f"MAE {name} (Eq. 6.11)", value, extra))
    tracking = metrics.get("tracking")
    if tracking is not None:
        rows.append(
            (
                "cart tracked",
                f"{100 * tracking['tracking_share']:.0f} % of frames",
                f"cart_lost {100 * tracking['cart_lost_rate']:.0f} %, "
                f"{tracking['lost_episodes']} lost episodes",
            )
        )
        moved, yaw = tracking["rim_translation_error_m"], tracking["rim_yaw_error_deg"]
        if moved is not None and yaw is not None:
            rows.append(
                (
                    "rim pose error",
                    f"{100 * moved['mean']:.2f} cm, {yaw['mean']:.2f}°",
                    f"max {100 * moved['max']:.1f} cm, {yaw['max']:.2f}°",
                )
            )
    rows.append(
        ("real-time factor", f"{metrics['realtime_factor']:.2f}", f"{metrics['wall_s']:.1f} s wall")
    )
    return rows


def _cmd(args: argparse.Namespace) -> int:
    from grainsim import report
    from grainsim.cli_args import mcap_file, output_dir, rerun_file, resolution
    from grainsim.progress import Progress
    from ipm_eval.loop.closed_loop import ClosedLoop

    out = output_dir(args.out)
    rrd = rerun_file(args.rerun)
    mcap_path = mcap_file(args.mcap)
    scenario, source, perception = prepare(
        load_scenario(args.scenario),
        args.perception,
        args.duration,
        resolution(args.resolution),
        allow_plugin=args.allow_plugin,
    )
    recorder = None
    if rrd is not None:
        from grainsim.rerun_log import Recorder

        recorder = Recorder(rrd)
    ticks = math.floor(scenario.duration_s * scenario.perception.rate_hz + 1e-9) + 1
    mcap = None
    try:
        with contextlib.ExitStack() as stack:
            if mcap_path is not None:
                from grainsim.mcap_export import LoopMcapRecorder

                mcap = stack.enter_context(LoopMcapRecorder(mcap_path, scenario))
            recorders = tuple(r for r in (recorder, mcap) if r is not None)
            tick_recorder: Any = recorders[0] if len(recorders) == 1 else None
            if len(recorders) > 1:
                from grainsim.mcap_export import TickRecorders

                tick_recorder = TickRecorders(recorders)
            with Progress(ticks, label="ticks", enabled=not args.quiet) as progress:
                loop = ClosedLoop(
                    scenario,
                    perception,
                    recorder=tick_recorder,
                    on_tick=lambda _t: progress.advance(),
                    perception_name=source,
                )
                result = loop.run()
    finally:
        if recorder is not None:
            recorder.close()
    written = result.write(out)
    if recorder is not None:
        written.append(recorder.path)
    if mcap is not None:
        written.append(mcap.path)
    report.table(("", "value", ""), summary_rows(result.metrics))
    report.info(f"wrote {len(written)} files: {', '.join(shown(p) for p in written)}")
    return 0


def add_parser(sub: Any) -> None:
    """Register ``loop`` on the CLI's subparsers."""
    p = sub.add_parser("loop", help="run the closed unloading loop with a perception source")
    p.add_argument("scenario", help="scenario file or preset (e.g. scenario_a)")
    p.add_argument(
        "--perception",
        default=None,
        help="ground_truth, lidar_benchmark, stereo, stereo+fusion, stereo_given_pose, "
        "stereo_given_pose+fusion or plugin:module:factory "
        "(default: the scenario's perception.source)",
    )
    p.add_argument(
        "--allow-plugin",
        action="store_true",
        help="let the scenario's perception.source name a plug-in (code to import and run)",
    )
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--rerun", default=None, help="also write a rerun recording (FILE.rrd)")
    p.add_argument(
        "--mcap", default=None, help="also write a ROS 2 MCAP recording of the run (FILE.mcap)"
    )
    p.add_argument("--duration", type=float, default=None, help="override the duration, s")
    p.add_argument("--resolution", default=None, help="camera WIDTHxHEIGHT override")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd)
