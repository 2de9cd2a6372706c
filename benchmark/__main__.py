"""``python -m benchmark NAME``: run one benchmark and report what it measured.

Each benchmark is a module in this package registered in :data:`BENCHMARKS`. The module
provides ``main(args, reporter) -> int`` and, optionally, ``add_arguments(parser)`` for its
own options; every benchmark gets the common options ``--json``, ``--quick`` and
``--results PATH``. A benchmark never prints: it hands lines, its JSON figures and its
``RESULTS.md`` section to the :class:`Reporter`, the one place output leaves the package.
Adding a benchmark is one module and one line in :data:`BENCHMARKS`.

Every section :meth:`Reporter.write_results` writes ends with the machine yardstick
(:mod:`benchmark.yardstick`, timed in the same run) and the section's provenance: the git
commit and a digest of the source files the run executed (:mod:`benchmark.provenance`).
``python -m benchmark stale`` lists the sections whose sources have changed since.
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import json
import math
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from benchmark import provenance, yardstick

#: Registered benchmarks: subcommand -> (module, one-line help).
BENCHMARKS: dict[str, tuple[str, str]] = {
    "fill": (
        "benchmark.fill",
        "grain fill model: real-time factor, speedup over a straightforward peer, "
        "cell size / time step trade",
    ),
    "render": (
        "benchmark.render",
        "rasterizer, raycaster and pyrender per output set and resolution; memory growth",
    ),
    "lidar": (
        "benchmark.lidar",
        "one OS0-64 revolution by depth images (8-bit/float, nearest/bilinear, two "
        "resolutions) and by raycast: points/s and range error against raycast",
    ),
    "ipm": (
        "benchmark.ipm",
        "stereo IPM extractor: ms, MAE and coverage over resolutions, SGBM modes, "
        "numDisparities and block sizes; Pareto front and overhead vs raw SGBM",
    ),
    "loop": (
        "benchmark.loop",
        "closed-loop real-time factor: scenario_a with stereo+fusion at 1280x720 and with "
        "ground truth",
    ),
    "camera": (
        "benchmark.camera",
        "ms per stereo pair: rendering, image formation and lens effects",
    ),
    "dataset": ("benchmark.dataset", "dataset frames/s on 1 and 2 local workers and 2 Ray workers"),
    "cli": (
        "benchmark.cli",
        "wall time of grainsim --help, presets and validate FILE (best and median of runs)",
    ),
    "realism": (
        "benchmark.realism",
        "field world ablation on field_dust (cost per stereo pair, IPM MAE, coverage, "
        "not_ready), cheap vs exact motion blur, dust sweep to the IPM's failure",
    ),
}

#: The results file ``all`` rewrites by default.
DEFAULT_RESULTS = Path("benchmark/RESULTS.md")

#: Header of a results file created from scratch.
RESULTS_HEADER = (
    "# Benchmark results\n\n"
    "Each section is written by `python -m benchmark NAME --results benchmark/RESULTS.md`;\n"
    "edit the benchmark, not the numbers. `python -m benchmark stale` lists the sections\n"
    "measured on sources that have changed since.\n"
)


class Reporter:
    """Where benchmark output goes: human-readable lines and progress to ``out`` / ``err``,
    the figures as one JSON object on the last line of ``out`` in JSON mode, and a section
    of a markdown results file. ``started_s``: when the run began (Unix time, s; default
    now): a source file modified later is recorded as changed while the run went."""

    def __init__(
        self,
        json_mode: bool,
        out: TextIO | None = None,
        err: TextIO | None = None,
        started_s: float | None = None,
    ):
        self.json_mode = json_mode
        self._out = sys.stdout if out is None else out
        self._err = sys.stderr if err is None else err
        self._started_s = time.time() if started_s is None else started_s
        self._written: dict[str, Any] = {}

    def line(self, text: str = "") -> None:
        """One line (or several, newline-separated) of the human-readable report."""
        print(text, file=self._out, flush=True)

    def progress(self, text: str) -> None:
        """A progress note while a benchmark runs (stderr, so stdout stays parseable)."""
        print(text, file=self._err, flush=True)

    def figures(self, payload: dict[str, Any]) -> None:
        """In JSON mode, write ``payload`` as one JSON line; it must be the last output.
        After :meth:`write_results`, the line also holds the section's ``yardstick`` and
        ``provenance``."""
        if self.json_mode:
            payload = {**payload, **self._written}
            _check_finite(payload, "figures")
            self.line(json.dumps(payload, allow_nan=False, sort_keys=False))

    @staticmethod
    def table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
        """A markdown table (also readable as plain text) of already-formatted cells."""
        widths = [len(h) for h in headers]
        for row in rows:
            if len(row) != len(headers):
                raise ValueError(f"table row needs {len(headers)} cells, got {len(row)}: {row}")
            widths = [max(w, len(c)) for w, c in zip(widths, row, strict=True)]

        def fmt(cells: Sequence[str]) -> str:
            return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

        rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
        return "\n".join([fmt(headers), rule, *(fmt(r) for r in rows)])

    @staticmethod
    def machine() -> dict[str, str | int]:
        """The machine a benchmark ran on: UTC date, CPU model, cores, 1-minute load
        average now, library versions."""
        import numpy

        versions: dict[str, str] = {"numpy": numpy.__version__}
        try:
            import numba

            versions["numba"] = numba.__version__
        except ImportError:
            versions["numba"] = "not installed"
        return {
            "date_utc": datetime.datetime.now(datetime.UTC).date().isoformat(),
            "cpu": _cpu_model(),
            "cores": len(os.sched_getaffinity(0)),
            "load_avg_1m": f"{os.getloadavg()[0]:.2f}",
            "python": platform.python_version(),
            **versions,
        }

    def header(self, name: str, quick: bool) -> str:
        """The first line of a results section: the command that made it and the machine."""
        machine = ", ".join(f"{k} {v}" for k, v in self.machine().items())
        command = f"python -m benchmark {name}" + (" --quick" if quick else "")
        return f"`{command}` — {machine}"

    def write_results(self, args: argparse.Namespace, name: str, *parts: str) -> None:
        """With ``--results``, write the ``## name`` section: the :meth:`header` line,
        ``parts``, the machine yardstick timed now and the provenance of the run (its
        commit and the digest of the project files it imported), paragraphs apart. The
        section replaces the file's ``## name`` section, leaving every other one as it
        was; it is appended when absent, and the file is created with
        :data:`RESULTS_HEADER` when missing. Without ``--results``, nothing."""
        if args.results is None:
            return
        quick = bool(args.quick)
        header = self.header(name, quick)
        self.progress("timing the machine yardstick ...")
        measured = yardstick.measure(yardstick.QUICK_REPEATS if quick else yardstick.REPEATS)
        source = provenance.record(provenance.REPO_ROOT, sys.modules, self._started_s)
        if source.changed_in_run:
            self.progress(
                f"changed while the run went: {', '.join(source.changed_in_run)}; the "
                f"'## {name}' section will read as stale"
            )
        body = "\n\n".join(
            (header, *parts, yardstick.describe(measured), source.summary(), source.comment())
        )
        path = Path(args.results)
        text = path.read_text(encoding="utf-8") if path.exists() else RESULTS_HEADER
        section = f"## {name}\n\n{body.strip()}\n"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(provenance.replace_section(text, name, section), encoding="utf-8")
        self.progress(f"wrote the '## {name}' section of {path}")
        self._written = {
            "yardstick": measured,
            "provenance": {
                "commit": source.commit,
                "dirty": source.dirty,
                "sha256": source.digest,
                "files": sorted(source.files),
            },
        }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for row in f:
                if row.startswith("model name"):
                    return row.split(":", 1)[1].strip()
    except OSError:
        pass  # not Linux: fall back to what the platform module knows
    return platform.processor() or platform.machine() or "unknown"


def _check_finite(value: Any, where: str) -> None:
    """Raise if any float inside ``value`` (nested dicts/lists) is NaN or infinite."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"benchmark figure {where} must be finite, got {value!r}")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, f"{where}.{k}")
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            _check_finite(v, f"{where}[{i}]")


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The ``python -m benchmark`` parser, one subcommand per registered benchmark.

    Only the benchmark named in ``argv`` is imported (for its own options), so one
    benchmark's heavy or broken imports never get in the way of another.
    """
    chosen = next((a for a in argv if not a.startswith("-")), None)
    parser = argparse.ArgumentParser(prog="python -m benchmark", description=__doc__)
    commands = parser.add_subparsers(dest="benchmark", required=True, metavar="NAME")
    for name, (module_name, help_text) in BENCHMARKS.items():
        sub = commands.add_parser(name, help=help_text, description=help_text)
        sub.add_argument(
            "--json", action="store_true", help="end the output with one JSON line of figures"
        )
        sub.add_argument(
            "--quick", action="store_true", help="a shrunken run for smoke tests (seconds)"
        )
        sub.add_argument(
            "--results",
            type=Path,
            metavar="PATH",
            help=f"rewrite the '## {name}' section of this markdown file with the figures",
        )
        if name == chosen or chosen == "all":
            module = importlib.import_module(module_name)
            add_arguments = getattr(module, "add_arguments", None)
            if add_arguments is not None:
                add_arguments(sub)
            sub.set_defaults(_module=module)
    sub = commands.add_parser(
        "all",
        help="run every benchmark and rewrite its section of the results file",
        description="Run every benchmark, one after the other, each writing its section of "
        "--results (default benchmark/RESULTS.md). With --json the last line holds one "
        "object with every benchmark's figures by name.",
    )
    sub.add_argument("--json", action="store_true", help="end with one JSON line of figures")
    sub.add_argument("--quick", action="store_true", help="shrunken runs (smoke test)")
    sub.add_argument(
        "--results", type=Path, metavar="PATH", default=DEFAULT_RESULTS, help="results file"
    )
    sub = commands.add_parser(
        "stale",
        help="list the results sections whose measured sources have changed since",
        description="Read a results file and list, one line each, the sections whose "
        "recorded source files now hash differently (naming the files) and the sections "
        "that record no provenance. Imports nothing heavy; runs no benchmark.",
        epilog="Exit status: 0 when every section's recorded files hash as they did when it "
        "was measured (one line says so); 1 when any section is stale, records no "
        "provenance, or the file has no sections; 2 on a usage error or a results file "
        "that cannot be read.",
    )
    sub.add_argument(
        "--results",
        type=Path,
        metavar="PATH",
        default=provenance.REPO_ROOT / DEFAULT_RESULTS,
        help="results file (default: this repository's benchmark/RESULTS.md)",
    )
    sub.add_argument(
        "--root",
        type=Path,
        metavar="DIR",
        default=provenance.REPO_ROOT,
        help="the tree the recorded paths are relative to (default: this repository)",
    )
    return parser


def run_stale(args: argparse.Namespace, reporter: Reporter) -> int:
    """``stale``: one line per section whose sources changed or that records none; exit
    status as the subcommand's help says."""
    try:
        text = Path(args.results).read_text(encoding="utf-8")
    except OSError as error:
        reporter.progress(f"stale: cannot read the results file {args.results}: {error}")
        return 2
    count, findings = provenance.stale_sections(text, Path(args.root))
    if count == 0:
        reporter.line(f"{args.results}: no '## ' sections")
        return 1
    for finding in findings:
        reporter.line(finding.line())
    if not findings:
        reporter.line(f"{args.results}: every section is current ({count} checked)")
        return 0
    reporter.progress(f"{len(findings)} of {count} sections of {args.results} are stale")
    return 1


def run_all(argv: Sequence[str], args: argparse.Namespace, started_s: float) -> int:
    """Every registered benchmark in turn with the common options of ``all``; a failing
    one is reported and the others still run; the status is the worst. ``started_s``:
    when the run began (Unix time, s)."""
    import io

    outer = Reporter(json_mode=args.json, started_s=started_s)
    figures: dict[str, Any] = {}
    worst = 0
    for name in BENCHMARKS:
        sub_argv = [name] + (["--quick"] if args.quick else [])
        sub_argv += ["--results", str(args.results), "--json"]
        sub_args = build_parser(sub_argv).parse_args(sub_argv)
        buffer = io.StringIO()
        reporter = Reporter(json_mode=True, out=buffer, started_s=started_s)
        status = int(sub_args._module.main(sub_args, reporter))
        lines = buffer.getvalue().splitlines()
        human, last = lines[:-1], lines[-1] if lines else "{}"
        if not args.json:
            outer.line("\n".join([f"== {name} ==", *human]))
        figures[name] = json.loads(last) if status == 0 else {"status": status}
        worst = max(worst, status)
    outer.figures(figures)
    return worst


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default: the command line) and run the chosen benchmark; returns
    its exit status."""
    started_s = time.time()  # before the chosen benchmark's module is imported
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    if args.benchmark == "all":
        return run_all(argv, args, started_s)
    if args.benchmark == "stale":
        return run_stale(args, Reporter(json_mode=False))
    reporter = Reporter(json_mode=args.json, started_s=started_s)
    return int(args._module.main(args, reporter))


if __name__ == "__main__":
    sys.exit(main())
