"""``python -m benchmark cli``: how fast the command line answers.

Wall time of ``grainsim --help``, ``grainsim presets`` and ``grainsim validate
examples/quick.yaml``, each a fresh ``python -m grainsim`` process as a user starts it
(interpreter start-up and imports included, output discarded), best and median of
:data:`RUNS` runs; the commands alternate within a round, so a change of load falls on
all of them. The target is :data:`TARGET_S` each. The interpreter alone (``python -c
pass``) is timed the same way as the floor no command can beat. The section's provenance
covers the modules those commands import (this process imports them too).
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from benchmark.__main__ import Reporter

#: The repository root, where the commands run (``examples/quick.yaml`` is relative to it).
ROOT = Path(__file__).resolve().parents[1]
#: The commands timed, name → the arguments after ``python -m grainsim``.
COMMANDS: dict[str, tuple[str, ...]] = {
    "--help": ("--help",),
    "presets": ("presets",),
    "validate": ("validate", "examples/quick.yaml"),
}
#: Target wall time of each command, s (chosen: a command that lists or checks should
#: answer within a second on the 2-core reference machine).
TARGET_S = 1.0
#: Rounds of all commands (chosen: enough for a stable median on a shared machine);
#: ``--quick`` runs :data:`QUICK_RUNS`.
RUNS = 9
QUICK_RUNS = 2
#: Modules the timed commands import; imported here so that the provenance digests them.
COMMAND_IMPORTS = ("grainsim.cli", "scenes.scenario")


def _wall_s(args: tuple[str, ...]) -> float:
    """Wall time of one ``python`` process with ``args``, s; raises when it fails."""
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, *args],
        cwd=ROOT,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - start


def run(quick: bool) -> dict[str, Any]:
    """Best and median wall time of each command (and of the bare interpreter), s."""
    runs = QUICK_RUNS if quick else RUNS
    jobs: dict[str, tuple[str, ...]] = {"python -c pass": ("-c", "pass")}
    jobs.update({name: ("-m", "grainsim", *args) for name, args in COMMANDS.items()})
    times: dict[str, list[float]] = {name: [] for name in jobs}
    for _ in range(runs):
        for name, args in jobs.items():
            times[name].append(_wall_s(args))
    for module in COMMAND_IMPORTS:
        importlib.import_module(module)
    rows = [
        {
            "command": name,
            "best_s": min(t),
            "median_s": statistics.median(t),
            "within_target": statistics.median(t) <= TARGET_S if name in COMMANDS else None,
        }
        for name, t in times.items()
    ]
    return {"runs": runs, "target_s": TARGET_S, "commands": rows}


def main(args: argparse.Namespace, reporter: Reporter) -> int:
    figures = run(bool(args.quick))
    table = reporter.table(
        ["command", "best s", "median s", f"median <= {TARGET_S:g} s"],
        [
            [
                r["command"] if r["command"] == "python -c pass" else f"grainsim {r['command']}",
                f"{r['best_s']:.3f}",
                f"{r['median_s']:.3f}",
                "-"
                if r["command"] == "python -c pass"
                else ("yes" if r["within_target"] else "no"),
            ]
            for r in figures["commands"]
        ],
    )
    reporter.line(table)
    note = (
        f"Each command a fresh `python -m grainsim` process from the repository root, "
        f"output discarded; best and median of {figures['runs']} runs, the commands "
        f"alternating. `validate` reads `examples/quick.yaml`. Target: {TARGET_S:g} s each."
    )
    reporter.write_results(args, "cli", note, table)
    reporter.figures(figures)
    return 0
