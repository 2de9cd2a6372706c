"""``python -m benchmark fill``: the quick run yields its figures, in-process and as a CLI.

These tests check the figures exist, are finite and that the mass balance holds; they never
assert a speed (a slow machine is not a failure: benchmarks measure, tests assert).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from benchmark import fill
from benchmark.fill import met

REPO = Path(__file__).resolve().parents[2]
KEYS = ("realtime_factor", "speedup_vs_straightforward", "volume_error_rel")


def check_figures(figures: dict) -> None:
    for key in KEYS:
        assert key in figures, f"figure {key!r} missing; got {sorted(figures)}"
        assert math.isfinite(figures[key]), f"{key} = {figures[key]!r}"
    assert figures["realtime_factor"] > 0.0
    assert figures["speedup_vs_straightforward"] > 0.0
    assert figures["volume_error_rel"] <= 1e-6
    assert figures["max_abs_dz_vs_straightforward_m"] <= 1e-9
    assert figures["knobs"], "the knob table is empty"
    for row in figures["knobs"]:
        for key in ("cell_m", "dt_s", "wall_s", "realtime_factor", "ipm_mae_m", "spilled_bu"):
            assert math.isfinite(row[key]), f"knob {row['cell_m']} m / {row['dt_s']} s: {key}"
        assert row["volume_error_rel"] <= 1e-6


def test_met_names_the_shortfall():
    assert met(20.0, 20.0, at_least=True) == "yes"
    assert met(17.0, 20.0, at_least=True) == "no: 15 % short"
    assert met(1e-7, 1e-6, at_least=False) == "yes"
    assert met(3e-6, 1e-6, at_least=False) == "no: 3.0× over"


def test_quick_run_figures():
    figures = fill.run(quick=True)
    check_figures(figures)
    # Both models are timed the same way: the same number of runs, the best of each.
    assert len(figures["straightforward_wall_s_runs"]) == len(figures["wall_s_runs"])
    assert figures["straightforward_wall_s"] == min(figures["straightforward_wall_s_runs"])
    assert figures["wall_s"] == min(figures["wall_s_runs"])
    assert figures["quick"] is True
    assert figures["poured_m3"] > 0.0
    ref = figures["knob_reference"]
    [ref_row] = [k for k in figures["knobs"] if (k["cell_m"], k["dt_s"]) == tuple(ref.values())]
    assert ref_row["ipm_mae_m"] == 0.0


@pytest.mark.slow
def test_cli_quick_json_and_results_section(tmp_path):
    results = tmp_path / "RESULTS.md"
    results.write_text("# Results\n\n## fill\n\nold figures\n\n## render\n\nkept\n")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, "-m", "benchmark", "fill", "--quick", "--json", "--results", str(results)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    check_figures(figures)
    assert figures["machine"]["cores"] >= 1
    text = results.read_text()
    assert "old figures" not in text
    assert "## render\n\nkept\n" in text
    assert text.count("## fill") == 1
    assert "real-time factor" in text
    assert "Yardstick (this run" in text
    assert "<!-- provenance commit=" in text
