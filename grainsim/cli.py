"""``grainsim`` command line.

The command line answers at once: building the parser imports no scenario code, renderer,
numba kernel or control library. The commands of :data:`COMMAND_MODULES` are listed by
name and help line; only the module of the command being run is imported and adds its
options, and every command imports what it computes with inside its function.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from grainsim import report
from grainsim.cli_args import options, output_dir, rerun_file
from grainsim.errors import EXIT_BAD_INPUT, InputError, UsageError, shown

#: Commands defined in their own module, name → (module, help line). The module's
#: ``add_parser(subparsers)`` registers the command with the same help line and sets
#: ``func``; it is imported only when its command runs (or :func:`build_parser` is asked
#: for every command), since importing it loads the scenario code and what the command
#: computes with.
COMMAND_MODULES: dict[str, tuple[str, str]] = {
    "evaluate-frames": (
        "grainsim.evaluate_job",
        "score the reference IPM and the LiDAR pipeline frame by frame",
    ),
    "dataset": (
        "grainsim.dataset_job",
        "labelled stereo/LiDAR frames sampled across a scenario's unload",
    ),
    "loop": ("grainsim.loop_job", "run the closed unloading loop with a perception source"),
    "score": (
        "grainsim.score_job",
        "score a user's IPM prediction files against a grainsim dataset",
    ),
    "placement": (
        "grainsim.placement_job",
        "camera placement study: candidate mounts ranked by what they see of the cart",
    ),
}


def _cmd_validate(args: argparse.Namespace) -> int:
    from scenes import load_scenario

    scenario = load_scenario(args.file)
    report.info(
        f"{shown(args.file)}: ok: scenario {scenario.name!r}, cart {scenario.cart.name}, "
        f"combine {scenario.combine.name}, tractor {scenario.tractor.name}, "
        f"grain {scenario.grain.name}, {scenario.duration_s:g} s"
    )
    return 0


def _cmd_presets(args: argparse.Namespace) -> int:
    from scenes.scenario import PRESET_SECTIONS, preset_names, preset_summary

    rows = [("scenario", name, preset_summary(None, name)) for name in preset_names()]
    for section in PRESET_SECTIONS:
        rows += [(section, name, preset_summary(section, name)) for name in preset_names(section)]
    report.table(("kind", "name", "summary"), rows)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from grainsim.demo import run_fill_demo, write_fill_demo
    from scenes import load_scenario

    scenario = load_scenario(args.scenario)
    out = output_dir(args.out)
    model, series, metrics = run_fill_demo(scenario)
    written = write_fill_demo(out, model, series, metrics)
    report.table(
        ("poured bu", "in cart bu", "spilled bu", "spill onset s", "mass error", "real-time ×"),
        [
            (
                round(metrics["poured_bu"], 1),
                round(metrics["in_cart_bu"], 1),
                round(metrics["spilled_bu"], 1),
                metrics["spill_onset_s"],
                f"{metrics['volume_error_rel']:.1e}",
                round(metrics["realtime_factor"], 1),
            )
        ],
    )
    for path in written:
        report.info(f"wrote {shown(path)}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from grainsim.render_job import make_request, render_still, write_still
    from scenes import load_scenario

    with options(t_s="--time"):
        request = make_request(load_scenario(args.scenario), args.camera, args.time)
    out = output_dir(args.out)
    rrd = rerun_file(args.rerun)
    camera, images = render_still(request)
    name = f"{request.camera.name}_t{request.t_s:07.2f}"
    written = write_still(out, name, images)
    if rrd is not None:
        from grainsim.rerun_log import Recorder, image_u8

        world = request.scenario.world_at(request.t_s)
        recorder = Recorder(rrd)
        try:
            recorder.set_time(request.t_s)
            recorder.heightmap("world/cart/grain", world.grain, world.T_world_cart, (230, 190, 60))
            recorder.camera(f"world/{request.camera.name}", camera, image_u8(images["rgb"]))
            recorder.depth(f"world/{request.camera.name}/depth", images["depth"])
        finally:
            recorder.close()
        written.append(recorder.path)
    for path in written:
        report.info(f"wrote {shown(path)}")
    return 0


def _command_named(argv: Sequence[str]) -> str | None:
    """The command ``argv`` runs: its first word that is not an option (the top-level
    parser has no option that takes a value), or None."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``grainsim`` parser. With ``argv``, only the command it runs gets its options
    (the others are listed by name and help line, their modules not imported); without,
    every command gets them."""
    parser = argparse.ArgumentParser(
        prog="grainsim",
        description="Synthetic perception data and IPM evaluation for automatic grain unloading.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("validate", help="check a scenario file")
    p.add_argument("file", help="scenario YAML file or scenario preset name")
    p.set_defaults(func=_cmd_validate)
    p = sub.add_parser("presets", help="list the presets, one line each")
    p.set_defaults(func=_cmd_presets)
    p = sub.add_parser("demo", help="run the grain fill model on a scenario's unload")
    p.add_argument("scenario", nargs="?", default="default", help="scenario file or preset")
    p.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    p.set_defaults(func=_cmd_demo)
    p = sub.add_parser("render", help="render what one of the scenario's cameras sees")
    p.add_argument("scenario", help="scenario file or preset")
    p.add_argument("--camera", default=None, help="camera name (default: the first camera)")
    p.add_argument("--time", type=float, default=0.0, help="scenario time, s (default 0)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--rerun", default=None, help="also write a rerun recording (FILE.rrd)")
    p.set_defaults(func=_cmd_render)
    running = None if argv is None else _command_named(argv)
    for name, (module, help_line) in COMMAND_MODULES.items():
        if argv is None or name == running:
            importlib.import_module(module).add_parser(sub)
        else:
            sub.add_parser(name, help=help_line)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``grainsim`` console script; returns the exit status."""
    words = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(words).parse_args(words)
    try:
        return int(args.func(args))
    except (UsageError, InputError) as exc:
        report.error(str(exc))
        return EXIT_BAD_INPUT
    except ValueError as exc:
        from scenes.scenario import ScenarioError  # loaded already by the code that raised

        if not isinstance(exc, ScenarioError):
            raise
        report.error(str(exc))
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
